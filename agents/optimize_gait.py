"""CMA-ES over open-loop gaits: the optimised baseline beside the presets and the grid search.

    python -m agents.optimize_gait --task straight [--evaluations 600] [--seed 0]
    python -m agents.optimize_gait --task turn --out agents/data/optimized_gaits/turn.json

The search space is :class:`earthworm_gym.gaits.SegmentGait`, broader than the grid of
:mod:`agents.gait_search`: a square wave per segment with its own phase and duty cycle,
an amplitude per side and the period (2n + 3 numbers; 15 for n = 6). Each candidate runs
on the chosen model (default: dynamic) from rest for ``settle_periods + periods`` periods
on the 0.1 s control grid:

* ``straight``: one Straight-v0 episode (``episode_s`` = 30 s from rest, as
  ``agents.evaluate`` measures it): maximise the centre of mass's speed along the initial
  heading (mm/s), less 100 mm/s per unit of lateral drift (sideways / forward distance:
  1 % costs 1 mm/s). A gait's phase at the episode's end counts, as it does there;
* ``turn``: measured over the last ``periods`` whole periods after ``settle_periods``
  (:func:`agents.gait_search.evaluate_gait`): maximise the heading rate to the left
  (deg/s; the plates' headings advance together over whole periods, so this is the body's
  rate as Turn-v1 scores it).

CMA-ES (the ``cma`` package, ``pip install earthworm-gym[optimize]``) starts from the
best phase gait of the grid search (``--start grid``, the default: the search refines the
grid's best in the broader space, and never ends below it) or from :data:`START`
(``--start wave``: a one-wave travelling gait; for turn, with the right side idle), with
step size ``sigma0`` in the unit-scaled coordinates of :func:`decode`, population
``popsize``, and stops after ``evaluations`` candidates. It is seeded (``cma``'s seed is
``seed + 1``: its 0 means "from the clock"), and each simulation is deterministic, so a
run repeats exactly. The result (the best gait, its metrics, the start's, the budget and
the best fitness after every generation) is written as JSON; the committed results in
``agents/data/optimized_gaits/`` are :mod:`agents.evaluate`'s ``cmaes`` baselines.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents import gait_search as gs
from earthworm_gym import checks
from earthworm_gym.gaits import PhaseGait, SegmentGait
from earthworm_gym.params import RobotParams
from earthworm_gym.simulate import simulate

__all__ = ["KINDS", "PERIOD_RANGE", "START", "Args", "decode", "fitness", "optimize",
           "result_path", "load_result", "evaluate", "straight_episode"]

KINDS = ("straight", "turn")
#: Period range of the search, s: from 4 control steps to 3 s.
PERIOD_RANGE = (0.4, 3.0)
#: Duty range: at least one control step contracted and relaxed at the shortest period.
DUTY_RANGE = (0.05, 0.95)
#: Lateral drift penalty of the straight fitness, mm/s per unit drift.
DRIFT_PENALTY = 100.0
#: Start of the search (see :func:`start_gait`): period (s), wave lag (fraction of the
#: period between neighbours), duty, amplitudes left and right.
START = {"straight": (1.5, 1.0 / 6.0, 0.5, 1.0, 1.0), "turn": (1.5, 1.0 / 6.0, 0.5, 1.0, 0.0)}
#: Where the committed results live (agents' package data).
RESULTS_DIR = Path(__file__).resolve().parent / "data" / "optimized_gaits"


@dataclasses.dataclass
class Args:
    """Arguments of one optimisation (the command line's, typed)."""

    task: str = "straight"  # straight or turn
    evaluations: int = 600  # candidate gaits simulated in all (the budget)
    popsize: int = 12  # candidates per CMA-ES generation
    sigma0: float = 0.2  # initial step size, in the unit coordinates of decode()
    seed: int = 0
    periods: int = 6  # turn: measured periods per candidate
    settle_periods: int = 1  # turn: periods run first and not measured
    episode_s: float = 30.0  # straight: the episode, s (Straight-v0's 300 steps of 0.1 s)
    model: str = "dynamic"
    start: str = "grid"  # grid (the grid search's best phase gait) or wave (START)
    dt: float = gs.DT_CONTROL  # control period, s
    out: str | None = None  # JSON result (default: runs/optimized_gait_<task>.json)

    def __post_init__(self) -> None:
        if self.task not in KINDS:
            raise ValueError(f"task = {self.task!r}: must be one of {KINDS}")
        self.evaluations = checks.integer("evaluations", self.evaluations, low=1)
        self.popsize = checks.integer("popsize", self.popsize, low=2)
        self.sigma0 = checks.positive("sigma0", self.sigma0)
        self.seed = checks.integer("seed", self.seed, low=0)
        self.periods = checks.integer("periods", self.periods, low=1)
        self.settle_periods = checks.integer("settle_periods", self.settle_periods, low=0)
        if self.model not in ("dynamic", "kinematic"):
            raise ValueError(f"model = {self.model!r}: must be 'dynamic' or 'kinematic'")
        if self.start not in ("grid", "wave"):
            raise ValueError(f"start = {self.start!r}: must be 'grid' or 'wave'")
        self.dt = checks.positive("dt", self.dt)
        self.episode_s = checks.positive("episode_s", self.episode_s)


# ----------------------------------------------------------------------------- space
def decode(x: np.ndarray, n: int, dt: float = gs.DT_CONTROL) -> SegmentGait:
    """The gait of unit coordinates ``x`` (2n + 3,): period, n phases, n duties, the two
    amplitudes. Period, duties and amplitudes map linearly from [0, 1] to their ranges
    (values outside are clipped), the period then rounded to a whole number of control
    periods ``dt`` (so that the gait sampled every ``dt``, as a policy replays it, repeats
    exactly every period); phases are fractions of the period, taken modulo 1."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape != (2 * n + 3,) or not np.isfinite(x).all():
        raise ValueError(f"x must be {2 * n + 3} finite numbers, got shape {x.shape}")
    u = np.clip(x, 0.0, 1.0)
    lo, hi = PERIOD_RANGE
    dlo, dhi = DUTY_RANGE
    period = dt * max(1, round((lo + (hi - lo) * u[0]) / dt))
    return SegmentGait(
        period=float(period),
        phases=tuple(float(v) for v in np.mod(x[1:1 + n], 1.0)),
        duties=tuple(float(dlo + (dhi - dlo) * v) for v in u[1 + n:1 + 2 * n]),
        amplitude_left=float(u[1 + 2 * n]),
        amplitude_right=float(u[2 + 2 * n]),
    )


def encode(gait: SegmentGait) -> np.ndarray:
    """Unit coordinates of ``gait`` (the inverse of :func:`decode` inside the ranges)."""
    lo, hi = PERIOD_RANGE
    dlo, dhi = DUTY_RANGE
    return np.clip(np.array([(gait.period - lo) / (hi - lo), *gait.phases,
                             *((d - dlo) / (dhi - dlo) for d in gait.duties),
                             gait.amplitude_left, gait.amplitude_right]), -1.0, 2.0)


def phase_as_segment_gait(gait: PhaseGait) -> SegmentGait:
    """A :class:`PhaseGait` as the :class:`SegmentGait` with the same targets."""
    n = gait.n_segments
    return SegmentGait(gait.period, tuple(i * gait.lag / gait.period for i in range(n)),
                       (gait.duty,) * n, gait.amplitude_left, gait.amplitude_right)


def start_point(task: str, n: int) -> np.ndarray:
    """Unit coordinates of :data:`START` for ``task``."""
    period, lag, duty, left, right = START[task]
    n_lag = tuple(i * lag for i in range(n))
    return encode(SegmentGait(period, n_lag, (duty,) * n, left, right))


def grid_start(params: RobotParams, args: Args) -> np.ndarray:
    """Unit coordinates of the grid search's best phase gait for ``args.task`` (its
    straight ranking, or its fastest left turn)."""
    ranked = gs.search(params, args.task, args.model, top=None, dt_control=args.dt)
    if args.task == "turn":
        ranked = [r for r in ranked if r["heading_rate_deg_s"] > 0.0]
    best = next(r for r in ranked if isinstance(r["gait"], PhaseGait))
    return encode(phase_as_segment_gait(best["gait"]))


def fitness(result: dict[str, Any], task: str) -> float:
    """The value CMA-ES minimises, from :func:`evaluate`'s result."""
    if task == "straight":
        return -(result["speed_mm_s"] - DRIFT_PENALTY * abs(result["lateral_drift"]))
    return -result["heading_rate_deg_s"]


def straight_episode(params: RobotParams, gait: SegmentGait, model: str, dt: float,
                     episode_s: float) -> dict[str, Any]:
    """One Straight episode of ``gait`` from rest (heading 0): ``speed_mm_s`` (centre of mass
    along x over ``episode_s``), ``lateral_drift`` (y / x displacement), ``smoothed_steps``."""
    steps = max(1, round(episode_s / dt))
    targets = gait._targets_at(np.arange(steps) * dt, params)
    tr = simulate(params, targets, dt, model=model, record_every=params.substeps(dt) * steps)
    dx, dy = tr.com_xy[-1] - tr.com_xy[0]
    return {"gait": gait, "period": gait.period, "speed_mm_s": 1e3 * dx / (steps * dt),
            "lateral_drift": dy / dx if dx != 0.0 else 0.0,
            "smoothed_steps": tr.smoothed_steps}


def evaluate(params: RobotParams, gait: SegmentGait, args: Args) -> dict[str, Any]:
    """The measurements of ``gait`` that :func:`fitness` reads (see the module docstring)."""
    if args.task == "straight":
        return straight_episode(params, gait, args.model, args.dt, args.episode_s)
    return gs.evaluate_gait(params, gait, args.model, args.periods, args.settle_periods, args.dt)



def _summary(result: dict[str, Any], task: str) -> dict[str, Any]:
    keys = (("period", "speed_mm_s", "lateral_drift", "smoothed_steps") if task == "straight"
            else ("period", "speed_mm_s", "forward_speed", "lateral_drift", "heading_rate_deg_s",
                  "heading_change_per_period_deg", "cost_of_transport", "smoothed_steps"))
    out = {k: result[k] for k in keys}
    out["fitness"] = fitness(result, task)
    out["gait"] = gs.gait_to_dict(result["gait"])
    return out


# ----------------------------------------------------------------------------- search
def optimize(args: Args, params: RobotParams | None = None, log: Any = print) -> dict[str, Any]:
    """Run CMA-ES as ``args`` says; returns the result (see the module docstring)."""
    try:
        import cma
    except ImportError:
        raise SystemExit("agents.optimize_gait needs the cma package: "
                         "pip install earthworm-gym[optimize]") from None
    params = RobotParams.default() if params is None else params
    n = params.n_segments
    t0 = time.perf_counter()
    x0 = start_point(args.task, n) if args.start == "wave" else grid_start(params, args)
    start = evaluate(params, decode(x0, n, args.dt), args)
    lower = [0.0] + [-1.0] * n + [0.0] * (n + 2)
    upper = [1.0] + [2.0] * n + [1.0] * (n + 2)
    es = cma.CMAEvolutionStrategy(x0, args.sigma0, {
        "seed": args.seed + 1, "popsize": args.popsize, "bounds": [lower, upper],
        "verbose": -9, "maxfevals": args.evaluations})
    best_f, best_x, best_result = fitness(start, args.task), x0, start
    history = []
    evaluations = 0
    while evaluations < args.evaluations:
        xs = es.ask()[: args.evaluations - evaluations]
        results = [evaluate(params, decode(x, n, args.dt), args) for x in xs]
        fs = [fitness(r, args.task) for r in results]
        evaluations += len(xs)
        if len(xs) == es.popsize:
            es.tell(xs, fs)
        for x, f, r in zip(xs, fs, results, strict=True):
            if f < best_f:  # ties keep the earlier candidate
                best_f, best_x, best_result = f, np.array(x), r
        history.append([evaluations, best_f])
        log(f"{evaluations:5d} evaluations: best fitness {best_f:.3f}")
    return {
        "task": args.task, "model": args.model, "dt": args.dt, "seed": args.seed,
        "evaluations": evaluations, "popsize": args.popsize, "sigma0": args.sigma0,
        "start_from": args.start,
        "periods": args.periods, "settle_periods": args.settle_periods,
        "episode_s": args.episode_s,
        "fitness": ("-(episode speed mm/s - 100 |lateral drift|)" if args.task == "straight"
                    else "-(heading rate, deg/s, to the left)"),
        "start": _summary(start, args.task),
        "best": _summary(best_result, args.task),
        "best_x": [float(v) for v in best_x],
        "history": history,
        "wall_s": round(time.perf_counter() - t0, 1),
        "cma_version": cma.__version__,
    }


def result_path(task: str, results_dir: str | Path | None = None) -> Path:
    """The committed result of ``task``: ``agents/data/optimized_gaits/<task>.json``."""
    return Path(RESULTS_DIR if results_dir is None else results_dir) / f"{task}.json"


def load_result(task: str, results_dir: str | Path | None = None) -> dict[str, Any] | None:
    """The committed result of ``task`` (its ``best.gait`` rebuilt as a
    :class:`SegmentGait` in ``best["gait_object"]``), or None if there is none."""
    path = result_path(task, results_dir)
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    data["best"]["gait_object"] = gs.gait_from_dict(data["best"]["gait"])
    return data


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m agents.optimize_gait",
                                 description=__doc__.split("\n\n")[0])
    defaults = Args()
    for f in dataclasses.fields(Args):
        kind = {"int": int, "float": float}.get(str(f.type), str)
        ap.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=getattr(defaults, f.name))
    ns = ap.parse_args(argv)
    try:
        args = Args(**vars(ns))
    except ValueError as exc:
        ap.error(str(exc))
    result = optimize(args)
    out = Path(args.out or f"runs/optimized_gait_{args.task}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    s, b = result["start"], result["best"]
    key = "speed_mm_s" if args.task == "straight" else "heading_rate_deg_s"
    print(f"start: {key} {s[key]:.2f} (period {s['period']:.2f} s); best after "
          f"{result['evaluations']} evaluations: {key} {b[key]:.2f} (period {b['period']:.2f} s, "
          f"lateral drift {b['lateral_drift']:+.5f}); {result['wall_s']} s -> {out}")


if __name__ == "__main__":
    main()
