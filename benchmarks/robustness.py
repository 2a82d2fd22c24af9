"""How do the Straight gaits cope with a robot that is not the one they were made for?

    python benchmarks/robustness.py [--learned straight straight_terrain] [--factors 0.8 0.9 1.0 1.1 1.2]
    python benchmarks/robustness.py --terrain [--learned ...] [--episodes 8] [--plot docs/robustness_terrain.png]

The pretrained Straight policies were trained on the nominal robot, on the flat floor
(``straight``) or on random terrain (``straight_terrain``, StraightTerrain-v0), and the
hand-designed gaits were searched on it. This script runs each of them, unchanged, on robots whose
actuator speed limit v_max, friction coefficients (xi_tp, xi_tn and xi_n together), backward
friction alone (the bristles' anisotropy xi_tn / xi_tp) or plate mass (with J) are
multiplied by each factor, and prints the speed (mm/s) of one
30 s Straight episode, measured as ``agents.evaluate`` measures it. Nothing in Straight's
dynamics is random (the start heading does not matter), so one episode per cell is exact.

Policies: the learned policies, every seed of each (``--learned``: a shipped task, whose
``seeds/`` are used, else its one policy; or a run folder, a sweep folder of runs, or a
policy zip; the first one's ``config.yaml`` gives the environment arguments of every row),
reported per seed and as the interquartile mean over seeds with the seeds' range; the
best grid-searched phase gait and discrete wave of ``agents.evaluate`` (from its search
cache, by default ``eval_out/`` in the current directory as ``agents.evaluate --out``
leaves it, or a fresh search of about a minute), and the paper's
rectilinear preset, all with the environment arguments of the learned policy's config, as
``agents.evaluate`` runs them. An open-loop gait's timing is fixed; a closed-loop policy
sees its actuators (whether it uses that is what the table shows).

``--terrain``: the same policies, plus the CMA-ES gait of ``agents.optimize_gait``, on the
terrain generators of :mod:`earthworm_gym.terrain` at rising severity (:data:`TERRAINS`;
the last is StraightTerrain-v0's own mixture of patches and stripes, the terrain-trained
policy's training floors),
each cell the mean speed over ``--episodes`` episodes (seeds 0, 1, ...: every robot draws
its own field, the same for every policy), with the spread over episodes; the flat
floor is severity 0. ``--plot`` draws the curves of speed against severity.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents import evaluate as ev
from agents.evaluate.aggregate import iqm
from agents.evaluate.learned import OBSERVATION_KWARGS
from agents.evaluate.runs import policy_zips
from agents.tasks import task_for_env_id
from agents.train import load_config
from earthworm_gym import RobotParams, pretrained
from earthworm_gym.envs.registration import STRAIGHT_TERRAIN

EPISODE_S = 30.0  # s, the registered Straight-v0 episode
#: parameter name -> RobotParams fields scaled together
SCALED = {
    "actuator speed": ("actuator_speed",),
    "friction": ("xi_tp", "xi_tn", "xi_n"),
    "friction ratio (backward / forward)": ("xi_tn",),
    "plate mass": ("plate_mass",),
}


_FACTORS = "severity s (factors 1 -+ s)"
#: terrain study: name -> (severities, what a severity is, severity -> the env's terrain
#: spec; None: flat)
TERRAINS = {
    "patches": ((0.0, 0.3, 0.6, 0.9), _FACTORS, lambda s: None if s == 0 else {
        "kind": "patches", "density": 1.0, "factor": (1.0 - s, 1.0 + s)}),
    "stripes across": ((0.0, 0.3, 0.6, 0.9), _FACTORS, lambda s: None if s == 0 else {
        "kind": "stripes", "width": 0.3, "factors": (1.0 - s, 1.0 + s), "orientation": "across"}),
    "gap (width, m)": ((0.0, 0.1, 0.2, 0.3), "band width (m)", lambda w: None if w == 0 else {
        "kind": "gap", "width": (w, w), "distance": (0.3, 0.6), "orientation": "across"}),
    # StraightTerrain-v0's own floors (1: its mixture of patches and stripes)
    "StraightTerrain-v0": ((0.0, 1.0), "0: flat, 1: the task's floors",
                           lambda s: None if s == 0 else STRAIGHT_TERRAIN),
}

#: a row of the tables: label -> {seed label: (policy, the observation arguments its
#: training config adds, such as a gait clock)} (one entry for a hand-designed gait)
Rows = dict[str, dict[str, tuple[Any, dict[str, Any]]]]


def learned_rows(sources: list[str]) -> tuple[Rows, dict[str, Any], list[str]]:
    """The learned policies of ``--learned``: each source's seeds, loaded.

    A source is a shipped task (``earthworm_gym.pretrained.TASKS``: every seed of
    ``seeds/``, else the default policy), a run folder, a sweep folder of runs (each run's
    ``best_model.zip``) or a policy zip. Returns (rows, env_kwargs of the first source's
    first policy without its observation arguments, one line per source saying what was
    loaded)."""
    rows: Rows = {}
    env_kwargs: dict[str, Any] | None = None
    lines = []
    for source in sources:
        if source in pretrained.TASKS:
            task = source
            zips = {run: model for run, (model, _) in pretrained.seed_paths(task).items()}
            zips = zips or {"default": pretrained.model_path(task)}
            label = f"learned: {task} (shipped)"
        else:
            path = Path(source)
            zips = policy_zips(path)
            first = next(iter(zips.values()))
            cfg = ev.policy_config_path(first)
            if cfg is None:
                raise SystemExit(f"--learned {source!r}: no config.yaml beside {str(first)!r}")
            task = task_for_env_id(load_config(cfg).env.id).name
            label = f"learned: {path.name} ({task})"
        policies = {}
        for run, zip_path in zips.items():
            policy, kw, _ = ev.load_learned_policy(task, zip_path, log=lambda *a: None)
            policies[run] = (policy, {k: kw[k] for k in OBSERVATION_KWARGS if k in kw})
            if env_kwargs is None:  # the episodes' arguments, without observation extras
                env_kwargs = {k: v for k, v in kw.items() if k not in OBSERVATION_KWARGS}
        rows[label] = policies
        lines.append(f"{label}: {len(policies)} seed(s) ({', '.join(policies)}) from {source}")
    assert env_kwargs is not None
    return rows, env_kwargs, lines


def cell(per_seed: dict[str, float], spread: float | None = None) -> str:
    """A table cell: a gait's value (with its spread over episodes), or a learned row's
    interquartile mean over seeds [min, max]."""
    v = np.array(list(per_seed.values()))
    if len(v) == 1:
        return f"{v[0]:.1f}" + ("" if spread is None else f" ± {spread:.1f}")
    return f"{iqm(v):.1f} [{v.min():.1f}, {v.max():.1f}]"


def print_tables(title: str, columns: list[str], rows: Rows,
                 values: dict[str, dict[str, list[tuple[float, float | None]]]]) -> None:
    """The table of every row (IQM over seeds for a learned row), then the per-seed table of
    the learned rows. ``values[label][seed]``: (value, spread) per column."""
    print(f"{title}\n")
    print("| policy | " + " | ".join(columns) + " |")
    print("|---|" + "---|" * len(columns))
    for label in rows:
        per_col = [{seed: values[label][seed][c][0] for seed in rows[label]} for c in range(len(columns))]
        spreads = [values[label][next(iter(rows[label]))][c][1] for c in range(len(columns))]
        print(f"| {label} | " + " | ".join(cell(pc, sp) for pc, sp in zip(per_col, spreads, strict=True))
              + " |")
    multi = [label for label in rows if len(rows[label]) > 1]
    if multi:
        print("\nper seed:\n")
        print("| policy | seed | " + " | ".join(columns) + " |")
        print("|---|---|" + "---|" * len(columns))
        for label in multi:
            for seed in rows[label]:
                print(f"| {label.split(' (')[0]} | {seed} | "
                      + " | ".join(f"{v:.1f}" for v, _ in values[label][seed]) + " |")
    print(flush=True)


def terrain_study(rows: Rows, env_kwargs: dict[str, Any], params: RobotParams,
                  episodes: int, plot: Path | None) -> None:
    """Print mean speed (mm/s) over episodes per policy, terrain and severity: a gait's
    +- std over episodes, a learned row's IQM [min, max] over its seeds' means."""
    dt = float(env_kwargs.get("dt", 0.1))
    steps = int(round(EPISODE_S / dt))
    curves: dict[str, dict[str, list[float]]] = {}
    flat: dict[tuple[str, str], tuple[float, float]] = {}  # the flat floor, run once
    for name, (severities, severity, spec) in TERRAINS.items():
        values: dict[str, dict[str, list[tuple[float, float | None]]]] = {}
        for label, policies in rows.items():
            for seed, (policy, observed) in policies.items():
                out = values.setdefault(label, {}).setdefault(seed, [])
                for sev in severities:
                    if spec(sev) is None and (label, seed) in flat:
                        out.append(flat[label, seed])
                        continue
                    kw = {**env_kwargs, **observed, "params": params, "terrain": spec(sev)}
                    ro = ev.run_episodes(policy, "straight", kw, episodes, 0, steps)
                    v = ev.episode_metrics("straight", ro, params)["speed_mm_s"]
                    out.append((float(v.mean()), float(v.std())))
                    if spec(sev) is None:
                        flat[label, seed] = out[-1]
            curves.setdefault(name, {})[label] = [
                float(iqm(np.array([values[label][seed][i][0] for seed in policies])))
                for i in range(len(severities))]
        print_tables(f"**{name}** (severity: {severity})",
                     [f"{s:g}" for s in severities], rows, values)
    if plot is not None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(1, len(TERRAINS), figsize=(4.2 * len(TERRAINS), 3.6),
                                 sharey=True)
        for ax, (name, (severities, severity, _)) in zip(axes, TERRAINS.items(), strict=True):
            for label, means in curves[name].items():
                ax.plot(severities, means, marker="o", label=label.split(" (")[0][:32])
            ax.set_title(name)
            ax.set_xlabel(severity)
            ax.grid(alpha=0.3)
        axes[0].set_ylabel(f"speed over {EPISODE_S:g} s (mm/s)")
        axes[0].legend(fontsize=7)
        fig.tight_layout()
        plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(plot, dpi=120)
        print(f"curves -> {plot}")


def scaled(params: RobotParams, fields: tuple[str, ...], factor: float) -> RobotParams:
    """``params`` with ``fields`` multiplied by ``factor`` (the plate inertia follows the
    mass when it is derived from it, ``plate_inertia: null``)."""
    return params.replace(**{f: getattr(params, f) * factor for f in fields})


def speed_mm_s(policy: ev.Policy, env_kwargs: dict[str, Any], params: RobotParams) -> float:
    """Speed (mm/s) of one ``EPISODE_S`` Straight episode (seed 0) of ``policy`` on ``params``."""
    dt = float(env_kwargs.get("dt", 0.1))
    steps = int(round(EPISODE_S / dt))
    ro = ev.run_episodes(policy, "straight", {**env_kwargs, "params": params}, 1, 0, steps)
    return float(ev.episode_metrics("straight", ro, params)["speed_mm_s"][0])


def default_learned() -> list[str]:
    """The shipped Straight policies: flat-trained, and terrain-trained where shipped."""
    return [t for t in ("straight", "straight_terrain") if t in pretrained.TASKS]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--learned", nargs="+", default=None, metavar="SOURCE",
                    help="shipped tasks, run or sweep folders, or policy zips (default: "
                         f"{' '.join(default_learned())})")
    ap.add_argument("--factors", type=float, nargs="+", default=[0.8, 0.9, 1.0, 1.1, 1.2])
    ap.add_argument("--cache", type=Path, default=Path("eval_out"),
                    help="folder of agents.evaluate's gait-search cache (default eval_out)")
    ap.add_argument("--terrain", action="store_true",
                    help="the terrain study instead of the robot-parameter tables")
    ap.add_argument("--episodes", type=int, default=8, help="episodes per terrain cell")
    ap.add_argument("--plot", type=Path, default=None, help="terrain curves PNG")
    args = ap.parse_args()
    if args.episodes < 1:
        raise SystemExit(f"--episodes: {args.episodes!r} must be >= 1")
    for f in args.factors:
        if not f > 0:
            raise SystemExit(f"--factors: {f!r} must be > 0")
    t0 = time.perf_counter()
    rows, env_kwargs, loaded = learned_rows(args.learned or default_learned())
    nominal = env_kwargs.pop("params")
    dt = float(env_kwargs.get("dt", 0.1))
    searched = ev.searched_gaits("straight", "dynamic", nominal, dt, args.cache,
                                 log=lambda m: print(m, file=sys.stderr))
    names = ev.observation_names("straight", {**env_kwargs, "params": nominal})
    rows.update({b.label: {"-": (b.policy, {})}
                 for b in ev.baseline_policies("straight", nominal, dt, names, searched)
                 if b.name != "sidewinding"})
    print("\n".join(loaded) + "\n")
    if args.terrain:
        print(f"dynamic model; speed (mm/s) over {EPISODE_S:g} s Straight episodes, mean over "
              f"{args.episodes} episodes (seeds 0-{args.episodes - 1}; a gait's ± std over them; "
              "a learned row's interquartile mean over its seeds [min, max])\n")
        terrain_study(rows, env_kwargs, nominal, args.episodes, args.plot)
        print(f"({time.perf_counter() - t0:.0f} s)")
        return

    print(f"dynamic model; speed (mm/s) over one {EPISODE_S:g} s Straight episode; gaits "
          "searched on the nominal robot; a learned row's interquartile mean over its seeds "
          "[min, max]\n")
    for what, fields in SCALED.items():
        values = {label: {seed: [(speed_mm_s(policy, {**env_kwargs, **observed},
                                             scaled(nominal, fields, f)), None)
                                 for f in args.factors]
                          for seed, (policy, observed) in policies.items()}
                  for label, policies in rows.items()}
        print_tables(f"**{what}** x factor ({', '.join(fields)})",
                     [f"x {f:g}" for f in args.factors], rows, values)
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
