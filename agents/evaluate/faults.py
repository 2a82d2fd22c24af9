"""Learned control against open-loop and feedback gaits on held-out actuator faults.

    python -m agents.evaluate.faults --runs runs/straight_fault_s0 ... [--episodes 2]
                                     [--seed 0] [--out eval_out/faults] [--plot PNG]
    python -m agents.evaluate.faults --tune-feedback [--out DIR]

The faults (:func:`earthworm_gym.faults.held_out_faults`): each actuator in turn stuck
relaxed (+1), stuck contracted (-1) and at half its speed, 36 for the six-segment robot,
and the sound robot. Each is a fixed ``actuator_faults`` of StraightFault-v0 (the training
draws stuck commands and speed fractions from continuous ranges; these exact faults are
never drawn), run for the registered 30 s on ``--episodes`` robots seeded ``seed ..``
(start headings). Per policy and fault: the speed along the goal line (mm/s, the centre
of mass past the start line / T) and the lateral drift (%, |offset| / distance, at the
end), as ``agents.evaluate`` defines them.

Policies, on the same episodes:

* open-loop gaits: the CMA-ES straight gait (the 0.8 s square wave, which the grid search
  also finds best), the robust CMA-ES gait of StraightTerrain-v0 and the presets
  ``rectilinear`` and ``sidewinding``; the *best open-loop gait* is the one with the
  highest mean speed over the faults (chosen on the held-out faults themselves: the
  baseline's best chance);
* the heading-feedback baseline (:class:`earthworm_gym.policies.HeadingFeedbackController`)
  on the CMA-ES straight gait, its gain and look-ahead chosen by ``--tune-feedback`` on the
  training distribution (StraightFault-v0's generator, episodes seeded from
  :data:`TUNE_SEED`, not the held-out faults), recorded in :data:`FEEDBACK`;
* each learned run's ``best_model.zip`` (or a shipped seed's ``model.zip``).

Outputs in ``--out``: ``faults.json`` (every policy, fault and episode) and ``faults.md``
(the per-fault table, the per-seed table with each seed's mean speed over the faults and
worst drift, the IQM over seeds with its bootstrap interval, the ratios to the best
open-loop gait and to the feedback baseline); with ``--plot``, a picture of the paths of the
best gait open loop, the feedback baseline and each learned policy on the sound robot and
three stuck faults (:data:`PLOT_FAULTS`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents import optimize_gait, residual
from agents.evaluate.aggregate import aggregate
from agents.evaluate.learned import OBSERVATION_KWARGS, load_learned_policy
from agents.evaluate.rollouts import run_episodes
from agents.evaluate.runs import labelled_policy_zips
from earthworm_gym import gaits
from earthworm_gym.faults import ActuatorFault, held_out_faults
from earthworm_gym.params import RobotParams
from earthworm_gym.policies import GaitPolicy, HeadingFeedbackController

__all__ = ["FEEDBACK", "PLOT_FAULTS", "TASK", "TUNE_SEED", "evaluate_faults", "fault_kwargs",
           "fault_metrics", "fault_paths", "learned_policies", "main", "per_fault_metrics",
           "plot_faults", "policy_summary", "tune_feedback"]

TASK = "straight_fault"
#: The feedback baseline's gain (per rad) and look-ahead (body lengths), from
#: ``--tune-feedback`` (docs/results.md, "Failing actuators").
FEEDBACK = {"gain": 4.0, "lookahead_bl": 2.0}
#: First seed of the tuning episodes (the held-out evaluation uses 0 ..).
TUNE_SEED = 50_000
TUNE_GRID = {"gain": (1.0, 2.0, 4.0, 8.0, 16.0), "lookahead_bl": (0.5, 1.0, 2.0, 4.0)}
EPISODE_STEPS = 300  # the registered 30 s


def fault_kwargs(fault: ActuatorFault | None) -> dict[str, Any]:
    """StraightFault-v0's arguments for one fixed fault (None: the sound robot)."""
    return {"actuator_faults": {"probability": 0.0} if fault is None else
            {"segment": fault.segment, "side": fault.side, "kind": fault.kind,
             "value": fault.value}}


def fault_metrics(policy: Any, env_kwargs: Mapping[str, Any], episodes: int, seed: int,
                  steps: int = EPISODE_STEPS) -> dict[str, list[float]]:
    """``speed_mm_s`` and ``lateral_drift_pct`` of each of ``episodes`` episodes (lists)."""
    ro = run_episodes(policy, TASK, env_kwargs, episodes, seed, steps)
    distance = ro.last("forward_distance")
    offset = ro.last("lateral_offset")
    speed = 1e3 * distance / (ro.steps * ro.dt)
    with np.errstate(divide="ignore", invalid="ignore"):
        drift = np.where(distance > 0, 100.0 * np.abs(offset) / distance, np.nan)
    return {"speed_mm_s": speed.tolist(), "lateral_drift_pct": drift.tolist()}


def _open_loop_gaits(params: RobotParams) -> dict[str, gaits.Gait]:
    out = {}
    for name, key in (("straight", "cmaes"), ("straight_terrain", "cmaes_terrain"),
                      ("straight_table", "table")):
        result = optimize_gait.load_result(name)
        if result is not None and result["best"]["gait_object"].n_segments == params.n_segments:
            out[key] = result["best"]["gait_object"]
    for name in ("rectilinear", "sidewinding"):
        out[name] = gaits.preset(name, params)
    return out


def _names(params: RobotParams) -> tuple[str, ...]:
    from agents.evaluate.rollouts import observation_names

    return observation_names(TASK, {"params": params})


def tune_feedback(episodes: int = 32, params: RobotParams | None = None,
                  log: Any = print) -> list[dict[str, Any]]:
    """The feedback baseline's grid (:data:`TUNE_GRID`) on StraightFault-v0's own fault
    distribution, episodes seeded ``TUNE_SEED ..``: mean speed along the line, mean and
    worst drift per setting, best first: the fastest of those whose every episode drifts
    under 5 % (the bar the learned policies face), then the others by speed."""
    params = params or RobotParams.default()
    gait = _open_loop_gaits(params)["cmaes"]
    names = _names(params)
    rows = []
    for gain in TUNE_GRID["gain"]:
        for look in TUNE_GRID["lookahead_bl"]:
            pol = HeadingFeedbackController(gait, params, 0.1, names, gain=gain,
                                            lookahead_bl=look)
            m = fault_metrics(pol, {"params": params}, episodes, TUNE_SEED)
            rows.append({"gain": gain, "lookahead_bl": look,
                         "speed_mm_s": float(np.mean(m["speed_mm_s"])),
                         "lateral_drift_pct": float(np.nanmean(m["lateral_drift_pct"])),
                         "worst_drift_pct": float(np.nanmax(m["lateral_drift_pct"]))})
            log(f"gain {gain:g} lookahead {look:g}: {rows[-1]['speed_mm_s']:.2f} mm/s, "
                f"drift {rows[-1]['lateral_drift_pct']:.2f} % (worst "
                f"{rows[-1]['worst_drift_pct']:.2f} %)")
    return sorted(rows, key=lambda r: (r["worst_drift_pct"] >= 5.0, -r["speed_mm_s"]))




def _policies(learned: Mapping[str, Any], params: RobotParams
              ) -> dict[str, tuple[Any, dict[str, Any]]]:
    """The open-loop gaits, the heading-feedback baseline and ``learned``, by name: each
    ``(policy, observation kwargs)``. A ``learned`` value is a policy or such a pair."""
    policies: dict[str, tuple[Any, dict[str, Any]]] = {
        name: (GaitPolicy(g, params, 0.1), {}) for name, g in _open_loop_gaits(params).items()}
    policies["heading_feedback"] = (residual.CONTROLLERS["heading_feedback"](
        params, 0.1, _names(params)), {})  # with FEEDBACK, as a residual policy learns on it
    for name, value in learned.items():
        policies[name] = (value[0], dict(value[1])) if isinstance(value, tuple) else (value, {})
    return policies


def fault_paths(policy: Any, fault: ActuatorFault | None, seed: int = 0,
                steps: int = EPISODE_STEPS, params: RobotParams | None = None,
                observation_kwargs: Mapping[str, Any] | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """One episode's path of the centre of mass in the goal frame: ``(forward, lateral)``,
    each ``(steps + 1,)`` in m (the distance past the start line and the signed offset
    from it, the columns the speed and the drift are read from), robot seeded ``seed``."""
    params = params or RobotParams.default()
    kwargs = {**(observation_kwargs or {}), "params": params, **fault_kwargs(fault)}
    ro = run_episodes(policy, TASK, kwargs, 1, seed, steps)
    return ro.data["forward_distance"][:, 0].copy(), ro.data["lateral_offset"][:, 0].copy()


#: The faults drawn by ``--plot``: the sound robot, the one-sided stuck faults of the
#: third segment's left actuator, which make open-loop gaits veer most, and the fourth
#: segment's right one stuck relaxed, on which learned seeds have stalled (results.md).
PLOT_FAULTS = (None, ActuatorFault(3, "left", "stuck", 1.0),
               ActuatorFault(3, "left", "stuck", -1.0), ActuatorFault(4, "right", "stuck", 1.0))


def plot_faults(learned: Mapping[str, Any], path: str | Path, seed: int = 0,
                params: RobotParams | None = None,
                faults: Sequence[ActuatorFault | None] = PLOT_FAULTS) -> Path:
    """The centre of mass's path in the goal frame (top: lateral offset against the
    distance along the line, m; bottom: that distance against time, s, where a stall
    shows) of the best straight gait open loop, the heading-feedback baseline and each
    learned policy, one column per fault; written to ``path`` (PNG)."""
    from agents.evaluate.plots import _pyplot

    params = params or RobotParams.default()
    policies = _policies(learned, params)
    shown = ["cmaes", "heading_feedback", *learned]
    plt = _pyplot()
    fig, axes = plt.subplots(2, len(faults), figsize=(4.2 * len(faults), 6.6), squeeze=False)
    style = {"cmaes": dict(color="k", lw=2), "heading_feedback": dict(color="C3", lw=2)}
    palette = [plt.cm.tab20(k) for k in range(20) if k not in (6, 7)]  # no red: the feedback's
    for col, fault in enumerate(faults):
        top, bottom = axes[0][col], axes[1][col]
        for i, name in enumerate(shown):
            policy, obs_kwargs = policies[name]
            fwd, lat = fault_paths(policy, fault, seed, params=params,
                                   observation_kwargs=obs_kwargs)
            st = style.get(name, dict(lw=1, alpha=0.85, color=palette[(i - 2) % len(palette)]))
            top.plot(fwd, lat, label=name, **st)
            bottom.plot(0.1 * np.arange(len(fwd)), fwd, **st)
        top.set_title("sound" if fault is None else fault.label)
        top.set_xlabel("along the line (m)")
        top.axhline(0.0, color="0.7", lw=0.5)
        bottom.set_xlabel("time (s)")
    axes[0][0].set_ylabel("lateral offset (m)")
    axes[1][0].set_ylabel("along the line (m)")
    axes[0][-1].legend(fontsize=7, loc="best")
    fig.suptitle(f"StraightFault-v0, 30 s from rest (seed {seed})")
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def per_fault_metrics(policy: Any, obs_kwargs: Mapping[str, Any], params: RobotParams,
                      episodes: int = 2, seed: int = 0) -> dict[str, dict[str, list[float]]]:
    """:func:`fault_metrics` of ``policy`` (its observation arguments ``obs_kwargs``) on the
    sound robot (``"sound"``) and on every held-out fault (by its label), robot ``params``."""
    faults: list[ActuatorFault | None] = [None, *held_out_faults(params.n_segments)]
    return {"sound" if f is None else f.label: fault_metrics(
        policy, {**obs_kwargs, "params": params, **fault_kwargs(f)}, episodes, seed)
        for f in faults}


def evaluate_faults(learned: Mapping[str, Any], episodes: int = 2, seed: int = 0,
                    params: RobotParams | None = None, log: Any = print) -> dict[str, Any]:
    """Every policy on the sound robot and on every held-out fault.

    ``learned``: ``{name: policy}`` (``predict`` as SB3's) or ``{name: (policy, kwargs)}``
    with the observation arguments it was trained with
    (:data:`agents.evaluate.learned.OBSERVATION_KWARGS`). Returns ``faults`` (labels),
    ``results[policy][fault label] = {speed_mm_s: [...], lateral_drift_pct: [...]}``,
    ``open_loop`` and ``feedback`` (the baseline names) and ``learned`` (their names).
    """
    params = params or RobotParams.default()
    policies = _policies(learned, params)
    open_loop = [name for name in policies
                 if name not in learned and name != "heading_feedback"]
    labels = ["sound", *(f.label for f in held_out_faults(params.n_segments))]
    results: dict[str, dict[str, Any]] = {}
    for name, (pol, obs_kwargs) in policies.items():
        results[name] = per_fault_metrics(pol, obs_kwargs, params, episodes, seed)
        speeds = [np.mean(results[name][lb]["speed_mm_s"]) for lb in labels[1:]]
        log(f"{name}: mean speed over the faults {np.mean(speeds):.2f} mm/s")
    return {"faults": labels, "results": results, "open_loop": open_loop,
            "feedback": "heading_feedback", "learned": list(learned), "episodes": episodes,
            "seed": seed, "feedback_settings": dict(FEEDBACK)}


def policy_summary(per_fault: Mapping[str, Mapping[str, Sequence[float]]],
                   labels: Sequence[str]) -> dict[str, float | int]:
    """One policy's ``{fault label: fault_metrics}`` (with ``sound``) summarised over the
    faults ``labels``: the sound robot's speed, the mean and the worst fault's speed (each
    fault's the mean of its episodes, mm/s), the worst drift and the faults drifting 5 % or
    more (each fault's drift the worse of its episodes, %)."""
    speeds = np.array([np.mean(per_fault[lb]["speed_mm_s"]) for lb in labels])
    drifts = np.array([np.nanmax(per_fault[lb]["lateral_drift_pct"]) for lb in labels])
    return {"sound_speed_mm_s": float(np.mean(per_fault["sound"]["speed_mm_s"])),
            "mean_speed_mm_s": float(np.mean(speeds)), "worst_speed_mm_s": float(np.min(speeds)),
            "worst_drift_pct": float(np.max(drifts)),
            "faults_over_5pct": int(np.sum(drifts >= 5.0))}


def summarize(report: Mapping[str, Any], reps: int = 2000) -> dict[str, Any]:
    """Per policy: mean speed over the faults (of the episode means), worst fault's speed,
    worst drift; the best open-loop gait; per learned seed the share of faults on which it
    is faster than the best open-loop gait and than the feedback baseline (P(beat), paired
    by fault, ties 1/2); the learned seeds' IQM with its interval, the ratios to the best
    open-loop gait and to the feedback baseline and the mean P(beat) over the seeds."""
    labels = report["faults"][1:]
    out: dict[str, Any] = {"policies": {name: policy_summary(per_fault, labels)
                                        for name, per_fault in report["results"].items()}}
    pol = out["policies"]
    best = max(report["open_loop"], key=lambda n: pol[n]["mean_speed_mm_s"])
    out["best_open_loop"] = best
    learned = report["learned"]

    def p_beat(name: str, other: str) -> float:
        """Share of the faults on which ``name`` is faster than ``other`` (ties 1/2),
        paired by fault, each fault's speed the mean of its episodes."""
        a = np.array([np.mean(report["results"][name][lb]["speed_mm_s"]) for lb in labels])
        b = np.array([np.mean(report["results"][other][lb]["speed_mm_s"]) for lb in labels])
        return float(np.mean((a > b) + 0.5 * (a == b)))

    for n in learned:
        pol[n]["p_beat_open_loop"] = p_beat(n, best)
        pol[n]["p_beat_feedback"] = p_beat(n, report["feedback"])
    if learned:
        per_seed = [pol[n]["mean_speed_mm_s"] for n in learned]
        agg = aggregate(per_seed, reps=reps, rng=np.random.default_rng(0))
        out["learned_aggregate"] = agg
        out["iqm_over_best_open_loop"] = agg["iqm"] / pol[best]["mean_speed_mm_s"]
        out["iqm_over_feedback"] = agg["iqm"] / pol[report["feedback"]]["mean_speed_mm_s"]
        out["p_beat_open_loop"] = float(np.mean([pol[n]["p_beat_open_loop"] for n in learned]))
        out["p_beat_feedback"] = float(np.mean([pol[n]["p_beat_feedback"] for n in learned]))
    return out


def markdown(report: Mapping[str, Any], summary: Mapping[str, Any]) -> str:
    names = list(report["results"])
    lines = [f"# StraightFault-v0: held-out actuator faults ({report['episodes']} episodes "
             f"each, seeds {report['seed']}..; 30 s)", "",
             "Speed along the goal line (mm/s) / worst lateral drift (%) per fault.", "",
             "| fault | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for label in report["faults"]:
        cells = []
        for n in names:
            m = report["results"][n][label]
            cells.append(f"{np.mean(m['speed_mm_s']):.1f} / "
                         f"{np.nanmax(m['lateral_drift_pct']):.1f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += ["", "| policy | sound (mm/s) | mean over faults (mm/s) | worst fault (mm/s) | "
              "worst drift (%) | faults with drift >= 5 % | P(beat best open loop) | "
              "P(beat feedback) |", "|---|---|---|---|---|---|---|---|"]
    for n in names:
        p = summary["policies"][n]
        beats = (f"{p['p_beat_open_loop']:.2f} | {p['p_beat_feedback']:.2f}"
                 if "p_beat_feedback" in p else "- | -")
        lines.append(f"| {n} | {p['sound_speed_mm_s']:.2f} | {p['mean_speed_mm_s']:.2f} | "
                     f"{p['worst_speed_mm_s']:.2f} | {p['worst_drift_pct']:.2f} | "
                     f"{p['faults_over_5pct']} | {beats} |")
    lines += ["", f"Best open-loop gait on the faults: `{summary['best_open_loop']}`."]
    if "learned_aggregate" in summary:
        a = summary["learned_aggregate"]
        lines += [f"Learned, {a['n']} seeds: IQM {a['iqm']:.2f} mm/s (95 % bootstrap interval "
                  f"{a['iqm_ci'][0]:.2f} to {a['iqm_ci'][1]:.2f}), "
                  f"{summary['iqm_over_best_open_loop']:.3f} x the best open-loop gait, "
                  f"{summary['iqm_over_feedback']:.3f} x the heading-feedback baseline; "
                  f"P(beat) over the faults {summary['p_beat_open_loop']:.2f} against the best "
                  f"open-loop gait and {summary['p_beat_feedback']:.2f} against the feedback "
                  "(paired by fault, ties 1/2, averaged over the seeds)."]
    return "\n".join(lines) + "\n"


def learned_policies(sources: Sequence[str | Path], params: RobotParams | None = None
                     ) -> dict[str, tuple[Any, dict[str, Any]]]:
    """The policies of ``sources`` (:func:`agents.evaluate.runs.labelled_policy_zips`: run
    folders' best models, a sweep's or a shipped task's seeds, model zips) as ``{name: (policy,
    observation kwargs)}`` for :func:`evaluate_faults`. Raises ``ValueError`` for a run
    trained on another robot or control period than the evaluation's (its episodes would
    not be the baselines')."""
    params = params or RobotParams.default()
    out = {}
    for name, model in labelled_policy_zips(sources).items():
        policy, kwargs, _ = load_learned_policy(TASK, model)
        if kwargs.get("params", params) != params or float(kwargs.get("dt", 0.1)) != 0.1:
            raise ValueError(f"run {str(model)!r}: trained on another robot or control "
                             "period than the fault evaluation's (the default robot, "
                             "dt = 0.1 s)")
        out[name] = (policy, {k: kwargs[k] for k in OBSERVATION_KWARGS if k in kwargs})
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", nargs="*", default=[],
                    help="run folders (best_model.zip), sweep or shipped task folders (their "
                         "seeds) or model zips of StraightFault-v0")
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="eval_out/faults")
    ap.add_argument("--plot", type=Path,
                    help="also draw each policy's path on a few faults (PNG)")
    ap.add_argument("--tune-feedback", action="store_true",
                    help="grid-search the feedback baseline's gain and look-ahead")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.tune_feedback:
        rows = tune_feedback()
        (out / "feedback_tuning.json").write_text(json.dumps(rows, indent=1))
        print(f"best: {rows[0]}")
        return 0
    learned = learned_policies(args.runs)
    report = evaluate_faults(learned, args.episodes, args.seed)
    summary = summarize(report)
    (out / "faults.json").write_text(json.dumps({**report, "summary": summary}, indent=1,
                                                default=float))
    text = markdown(report, summary)
    (out / "faults.md").write_text(text)
    print(text)
    if args.plot is not None:
        print(f"paths: {plot_faults(learned, args.plot, args.seed)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
