"""Command-v0's energy frontier: what a policy held at a commanded forward speed costs.

For every target speed of the hand-designed frontier (``benchmarks/energy_frontier.py``,
its table kept in :data:`FRONTIER_PATH`: 10 % to 100 % of the fastest straight gait's
speed), each policy runs :data:`EPISODES` episodes of Command-v0 with the command fixed to
that speed and a zero yaw rate (``reset(options={"command": (v, 0)})``; a target above the
task's ``max_forward_speed`` is commanded at that limit), from rest. Measured over the
last :data:`MEASURE_S` s of each :data:`HOLD_S` s episode, with ``benchmarks/command_gaits``'
definitions: the forward speed of the body ``v`` (the mean of the steps' body forward
speeds, m/s), its yaw rate, the friction power ``P`` (the steps' dissipation over the time,
W) and the cost of transport ``P / (m g v)`` (not reported for a policy slower than
:data:`STALL_FRACTION` of its command: it has stalled). Beside each policy's cost the table gives the
frontier's at the target's band (the lowest-cost hand-designed straight gait within 5 % of
the target speed) and the ratio of the two (below 1: below the frontier). A policy need
not run at its command, and the frontier's cost rises with speed, so the table also
compares it where it does run: :func:`frontier_at_speed`, the cheapest alternation of two
frontier gaits (rest among them) at the policy's measured speed, and the ratio to that.

:func:`command_frontier` returns the rows; :func:`format_frontier_markdown` the table;
:func:`plot_frontier` draws cost of transport against measured speed: every hand-designed
gait's frontier point, and each policy's points; :func:`frontier_report` does all three for
learned zips and the controller (what ``python -m agents.evaluate --task command`` runs).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluate.rollouts import Policy, run_episodes
from earthworm_gym import checks
from earthworm_gym.params import RobotParams

__all__ = ["EPISODES", "FRONTIER_PATH", "HOLD_S", "MEASURE_S", "STALL_FRACTION", "command_frontier",
           "draw_frontier", "format_frontier_markdown", "frontier_at_speed", "frontier_bands",
           "frontier_report",
           "hand_frontier", "plot_frontier", "steady_measures", "time_sharing_power"]

#: The hand-designed frontier's table (written by ``benchmarks/energy_frontier.py --out``).
FRONTIER_PATH = Path(__file__).resolve().parents[1] / "data" / "energy_frontier.json"
#: Episode length (s) of a held command, and the final part of it that is measured (s).
HOLD_S = 60.0
MEASURE_S = 40.0
#: Episodes per policy and speed (seeds ``seed .. seed + EPISODES - 1``).
EPISODES = 2
#: A policy slower than this fraction of its command has stalled there: its cost of
#: transport (energy over a distance it hardly covers) is not reported.
STALL_FRACTION = 0.5


def hand_frontier(path: str | Path = FRONTIER_PATH) -> list[dict[str, Any]]:
    """The hand-designed frontier's rows: ``share``, ``target_speed`` (m/s), ``gait`` (its
    ``label``, ``forward_speed``, ``cost_of_transport``, ..., and ``definition``, the gait
    itself for :func:`earthworm_gym.gaits.gait_from_dict`), ``cmaes_cost_of_transport``,
    ``time_sharing_cost_of_transport`` (two gaits alternated at the target speed,
    :func:`time_sharing_power`)."""
    p = Path(path)
    if not p.exists():
        raise ValueError(f"frontier table {str(p)!r} does not exist (write it with "
                         "python benchmarks/energy_frontier.py --cmaes 600 --out ...)")
    return json.loads(checks.existing_file("frontier table", p).read_text())


def frontier_bands(table: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The rows of a frontier table that have a hand-designed gait (a band without one has
    no frontier to compare with)."""
    return [b for b in table if b["gait"]]


def draw_frontier(ax: Any, bands: Sequence[Mapping[str, Any]], fmt: str, **style: Any) -> None:
    """Plot the frontier gaits of ``bands`` (rows with a gait) on ``ax``: cost of transport
    against their measured forward speed (mm/s), with matplotlib's ``fmt`` and ``style``."""
    ax.plot([1e3 * b["gait"]["forward_speed"] for b in bands],
            [b["gait"]["cost_of_transport"] for b in bands], fmt, **style)


def steady_measures(steps_v: np.ndarray, steps_w: np.ndarray, dissipation: np.ndarray,
                    dt: float, params: RobotParams) -> dict[str, float]:
    """Speed (m/s), yaw rate (rad/s), power (W) and cost of transport of measured steps:
    the steps' body forward speeds ``steps_v`` (T,), yaw rates ``steps_w`` (T,) and
    friction energies ``dissipation`` (T,) J, ``dt`` s apart."""
    v = float(np.mean(steps_v))
    power = float(np.sum(dissipation)) / (len(dissipation) * dt)
    weight = params.total_mass * params.gravity
    return {"forward_speed": v, "yaw_rate": float(np.mean(steps_w)), "power": power,
            "cost_of_transport": power / (weight * v) if v > 0 else math.inf}


def time_sharing_power(speeds: Sequence[float], powers: Sequence[float],
                       targets: Sequence[float]) -> np.ndarray:
    """The least mean power (W) at each target speed (m/s) of alternating gaits of measured
    forward ``speeds`` (m/s) and friction ``powers`` (W), rest (0 m/s, 0 W) among them:
    spending the share a of the time in one gait and 1 - a in another averages both speed
    and power, so the least power at v is the lower convex hull of the points (v_i, P_i)
    at v (transitions between gaits taken as free: an idealisation, a bound from below for
    a controller that switches gaits). ``inf`` above the fastest gait. Divided by ``m g v``
    it is the cost of transport of the cheapest alternation."""
    least: dict[float, float] = {0.0: 0.0}  # the least power of each speed
    for v, q in zip(speeds, powers, strict=True):
        if v > 0:
            least[float(v)] = min(float(q), least.get(float(v), math.inf))
    pts = sorted(least.items())
    hull: list[tuple[float, float]] = []  # the lower hull, left to right (monotone chain)
    for pt in pts:
        while len(hull) >= 2 and ((hull[-1][0] - hull[-2][0]) * (pt[1] - hull[-2][1])
                                  - (hull[-1][1] - hull[-2][1]) * (pt[0] - hull[-2][0])) <= 0:
            hull.pop()
        hull.append(pt)
    hv, hp = np.array([h[0] for h in hull]), np.array([h[1] for h in hull])
    t = np.asarray(targets, dtype=np.float64)
    return np.where(t <= hv[-1], np.interp(t, hv, hp), np.inf)


def frontier_at_speed(table: Sequence[Mapping[str, Any]], speeds: Sequence[float],
                      params: RobotParams) -> np.ndarray:
    """The hand-designed cost of transport at each of ``speeds`` (m/s): the frontier gaits
    of ``table`` (its rows with a gait, at their own measured speeds and powers) alternated
    two at a time, rest among them (:func:`time_sharing_power`), over ``m g v``. A frontier
    gait's own speed gives at most its own cost; NaN at or below 0 and above the fastest
    frontier gait (nothing hand-designed reaches it)."""
    bands = frontier_bands(table)
    v = np.asarray(speeds, dtype=np.float64)
    power = time_sharing_power([b["gait"]["forward_speed"] for b in bands],
                               [b["gait"]["power"] for b in bands], np.maximum(v, 0.0))
    weight = params.total_mass * params.gravity
    with np.errstate(divide="ignore", invalid="ignore"):
        cot = power / (weight * v)
    return np.where((v > 0) & np.isfinite(power), cot, np.nan)


def command_frontier(policies: Mapping[str, tuple[Policy, Mapping[str, Any]]],
                     params: RobotParams, seed: int = 0, episodes: int = EPISODES,
                     frontier: Sequence[Mapping[str, Any]] | None = None,
                     max_forward_speed: float = 0.14, log: Any = print
                     ) -> list[dict[str, Any]]:
    """Per policy (``label -> (policy, environment arguments)``) and target speed of the
    hand-designed frontier: the command held, the measured speed, yaw rate, power and cost
    of transport (means over the episodes), the frontier's cost at that band and the
    ratio of the two (``frontier_cost_of_transport``, ``ratio``), and the frontier's cost
    at the measured speed (:func:`frontier_at_speed` over the bands of ``frontier``) and the
    ratio to it (``frontier_at_measured_cost_of_transport``, ``ratio_at_measured``; NaN
    above the fastest band's gait or for a stalled policy)."""
    table = frontier_bands(hand_frontier() if frontier is None else frontier)
    rows = []
    for label, (policy, env_kwargs) in policies.items():
        dt = float(env_kwargs.get("dt", 0.1))
        steps = round(HOLD_S / dt)
        measured = round(MEASURE_S / dt)
        for band in table:
            command = min(float(band["target_speed"]), max_forward_speed)
            ro = run_episodes(policy, "command", env_kwargs, episodes, seed, steps,
                              options={"command": (command, 0.0)})
            per = []
            for i in range(episodes):
                n = int(ro.steps[i])
                rows_i = slice(n - measured + 1, n + 1)
                per.append(steady_measures(ro.data["body_forward_speed"][rows_i, i],
                                           ro.data["body_yaw_rate"][rows_i, i],
                                           ro.data["dissipation"][rows_i, i], dt, params))
            m = {k: float(np.mean([p[k] for p in per])) for k in per[0]}
            stalled = m["forward_speed"] < STALL_FRACTION * command
            if stalled:
                m["cost_of_transport"] = math.nan
            hand = float(band["gait"]["cost_of_transport"])
            there = float(frontier_at_speed(table, [m["forward_speed"]], params)[0])
            rows.append({"policy": label, "episodes": episodes, "share": float(band["share"]),
                         "target_speed": float(band["target_speed"]), "command": command,
                         **m, "stalled": stalled, "frontier_cost_of_transport": hand,
                         "frontier_gait": band["gait"]["label"],
                         "ratio": m["cost_of_transport"] / hand,
                         "frontier_at_measured_cost_of_transport": there,
                         "ratio_at_measured": m["cost_of_transport"] / there})
            log(f"  frontier {label}: command {1e3 * command:.1f} mm/s -> "
                f"{1e3 * m['forward_speed']:.1f} mm/s, CoT {m['cost_of_transport']:.3f} "
                f"(hand-designed {hand:.3f}){' stalled' if stalled else ''}")
    return rows


def format_frontier_markdown(rows: Sequence[Mapping[str, Any]], command: str | None = None
                             ) -> str:
    """The frontier rows as a markdown table, one line per policy and speed."""
    lines = ["# Command-v0: cost of transport at held forward speeds", ""]
    if command:
        lines += [f"- command: `{command}`"]
    episodes = rows[0]["episodes"] if rows else EPISODES
    # the bands are shares of the fastest straight gait's speed, which the frontier fixes
    top = f"{1e3 * rows[0]['target_speed'] / rows[0]['share']:.1f} mm/s" if rows else "-"
    lines += [f"- each policy: {episodes} episodes of {HOLD_S:g} s per speed with the command "
              f"fixed (yaw rate 0), measured over the last {MEASURE_S:g} s; the hand-designed "
              "frontier: the lowest cost of transport of the straight gaits within 5 % of "
              "the target (benchmarks/energy_frontier.py); at the measured speed: the "
              "cheapest alternation of two frontier gaits (rest among them) at the speed the "
              "policy ran (`-`: above the fastest frontier gait)", "",
              f"| policy | target (share of {top}) | command (mm/s) | measured (mm/s) | "
              "yaw rate (deg/s) | power (mW) | cost of transport | hand-designed frontier | "
              "ratio | frontier at the measured speed | ratio there |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]

    def num(x: float | None, f: str) -> str:  # None: a NaN of a JSON-loaded row
        return format(x, f) if x is not None and math.isfinite(x) else "-"

    for r in rows:
        there = r.get("frontier_at_measured_cost_of_transport", math.nan)
        lines.append(f"| {r['policy']} | {1e3 * r['target_speed']:.1f} ({100 * r['share']:.0f} %) "
                     f"| {1e3 * r['command']:.1f} | {1e3 * r['forward_speed']:.1f} | "
                     f"{math.degrees(r['yaw_rate']):+.2f} | {1e3 * r['power']:.1f} | "
                     + (f"stalled | {r['frontier_cost_of_transport']:.3f} | - | - | - |"
                        if r["stalled"]
                        else f"{r['cost_of_transport']:.3f} | "
                             f"{r['frontier_cost_of_transport']:.3f} | {r['ratio']:.2f} | "
                             f"{num(there, '.3f')} | "
                             f"{num(r.get('ratio_at_measured', math.nan), '.2f')} |"))
    return "\n".join(lines) + "\n"


def plot_frontier(rows: Sequence[Mapping[str, Any]], path: str | Path,
                  frontier: Sequence[Mapping[str, Any]] | None = None) -> Path:
    """Cost of transport against measured forward speed: the hand-designed frontier (its
    gaits' measured speeds) and every policy's points, to ``path`` (PNG)."""
    from agents.evaluate.plots import _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    draw_frontier(ax, frontier_bands(hand_frontier() if frontier is None else frontier),
                  "k-o", lw=2, ms=4, label="hand-designed frontier")
    labels = list(dict.fromkeys(r["policy"] for r in rows))
    for k, label in enumerate(labels):
        mine = [r for r in rows if r["policy"] == label and math.isfinite(r["cost_of_transport"])]
        ax.plot([1e3 * r["forward_speed"] for r in mine], [r["cost_of_transport"] for r in mine],
                "s--" if "Controller" in label else "o:", ms=4, lw=1,
                color=f"C{k}", label=label)
    ax.set_xlabel("measured forward speed of the body (mm/s)")
    ax.set_ylabel("cost of transport P / (m g v)")
    ax.set_title("Command-v0: cost of transport at held speeds")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def frontier_report(task: str, policy_zips: Mapping[str, Path], out_dir: str | Path,
                    seed: int = 0, command: str | None = None,
                    frontier: Sequence[Mapping[str, Any]] | None = None, log: Any = print
                    ) -> dict[str, Any]:
    """:func:`command_frontier` of the learned policies ``policy_zips`` (label -> zip,
    each with its statistics and config) and of the hand-designed
    :class:`~earthworm_gym.policies.CommandController` (``frontier``: the bands, default
    :func:`hand_frontier`'s), written to ``<out>/frontier_<task>.md``, ``.json`` and
    ``.png``; returns the JSON."""
    from agents.evaluate.learned import load_learned_policy
    from agents.evaluate.reports import json_safe
    from agents.evaluate.rollouts import observation_names
    from earthworm_gym.envs.command import COMMAND_REGION
    from earthworm_gym.policies import CommandController

    params = RobotParams.default()
    policies: dict[str, tuple[Policy, Mapping[str, Any]]] = {}
    for label, path in policy_zips.items():
        policy, env_kwargs, _ = load_learned_policy(task, path, log=log)
        policies[f"learned {label}"] = (policy, env_kwargs)
    policies[CommandController.__name__] = (
        CommandController(params, 0.1, observation_names(task, {})), {})
    bands = hand_frontier() if frontier is None else list(frontier)
    log(f"energy frontier of {task}: {len(policies)} policies x {len(bands)} speeds")
    rows = command_frontier(policies, params, seed=seed, frontier=bands,
                            max_forward_speed=COMMAND_REGION["max_forward_speed"], log=log)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = out / f"frontier_{task}"
    md = format_frontier_markdown(rows, command)
    stem.with_suffix(".md").write_text(md)
    result = {"rows": rows, "command": command, "files": [str(stem.with_suffix(s))
                                                          for s in (".md", ".json", ".png")]}
    stem.with_suffix(".json").write_text(json.dumps(json_safe(result), indent=1, allow_nan=False))
    plot_frontier(rows, stem.with_suffix(".png"), bands)
    log(md)
    return result
