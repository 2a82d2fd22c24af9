"""CMA-ES over open-loop gaits: the optimised baseline beside the presets and the grid search.

    python -m agents.optimize_gait --task straight [--evaluations 600] [--seed 0]
    python -m agents.optimize_gait --task turn --out agents/data/optimized_gaits/turn.json
    python -m agents.optimize_gait --task straight --terrain straight_terrain --floors 32
    python -m agents.optimize_gait --task straight --terrain straight_terrain --floor-seed 3
    python -m agents.optimize_gait --task straight --fault 7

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

``--terrain straight_terrain`` (straight only, dynamic model): the same episode on
StraightTerrain-v0's floors instead of the flat one, each drawn as that environment's
reset draws it (:func:`terrain_floor`: the seeded generator gives the start heading, then
the field of :data:`earthworm_gym.envs.registration.STRAIGHT_TERRAIN`). The objective is
the mean, over the floors, of the centre of mass's speed along the start heading (the goal
direction) over ``episode_s`` (mm/s; no drift penalty: a drift costs speed along the
goal):

* the robust open-loop baseline: ``floors`` = M floors seeded ``floor_seeds_from ..
  floor_seeds_from + M - 1`` (default 1000 .., which must lie past the evaluation floors
  0 .. :data:`EVALUATION_FLOORS` - 1 that ``agents.evaluate --task straight_terrain``
  runs, so that the gait is judged on floors it was not optimised on);
* the per-floor bound (``--floor-seed S``): the one floor seeded S, usually an evaluation
  floor. What it finds knows the floor it runs on, so over the evaluation floors it bounds
  what an open-loop gait of this family can do (up to the optimiser's own shortfall); it
  is an oracle, not a baseline a policy could match without seeing the floor.

``--fault K`` (straight only, flat floor, dynamic model): the per-fault bound of the
failing-actuator evaluation. The episode is StraightFault-v0's with the held-out fault K
fixed (:func:`earthworm_gym.faults.held_out_faults`, K from 0; the evaluation's
:func:`agents.evaluate.faults.fault_metrics`, episode seeded 0, 30 s): maximise the speed
along the goal line less 100 mm/s per unit of lateral drift, as on the flat floor. The
environment is rotation invariant, so one episode stands for the evaluation's two (their
start headings differ). Like the per-floor bound it knows the fault: an oracle over
open-loop gaits, not a baseline.

CMA-ES (the ``cma`` package, ``pip install earthworm-gym[optimize]``) starts from the
best phase gait of the grid search (``--start grid``, the default: the search refines the
grid's best in the broader space, and never ends below it) or from :data:`START`
(``--start wave``: a one-wave travelling gait; for turn, with the right side idle), with
step size ``sigma0`` in the unit-scaled coordinates of :func:`decode`, population
``popsize``, and stops after ``evaluations`` candidates. It is seeded (``cma``'s seed is
``seed + 1``: its 0 means "from the clock"), and each simulation is deterministic, so a
run repeats exactly, with any number of worker ``processes`` (each generation's candidates
are simulated in parallel; the results do not depend on it). A run is not resumable: it is
meant to be cheap (a 30 s episode takes 5 to 30 ms, so a generation of 16 candidates on 32
floors about 8 s with 2 processes). The result (the best gait, its metrics, the start's, the budget and
the best fitness after every generation) is written as JSON; the committed results in
``agents/data/optimized_gaits/`` are :mod:`agents.evaluate`'s ``cmaes`` baselines
(``straight_terrain.json``, the robust gait: StraightTerrain-v0's ``cmaes_terrain``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents import gait_search as gs
from earthworm_gym import checks
from earthworm_gym.gaits import PhaseGait, SegmentGait
from earthworm_gym.params import RobotParams
from earthworm_gym.simulate import simulate
from earthworm_gym.terrain import FrictionField, terrain_from_spec

__all__ = ["EVALUATION_FLOORS", "KINDS", "PERIOD_RANGE", "START", "TERRAINS", "Args", "decode",
           "evaluate", "fitness", "load_result", "optimize", "optimization_floors",
           "result_path", "straight_episode", "terrain_episodes", "terrain_floor"]

KINDS = ("straight", "turn")
#: Floors of the straight objective: ``flat`` (Straight-v0's uniform floor) or
#: ``straight_terrain`` (StraightTerrain-v0's random floors, :func:`terrain_floor`).
TERRAINS = ("flat", "straight_terrain")
#: The registered environment whose floors ``straight_terrain`` draws.
TERRAIN_ENV_ID = "earthworm_gym/StraightTerrain-v0"
#: StraightTerrain-v0's evaluation floors are its episodes seeded 0 .. EVALUATION_FLOORS - 1
#: (``agents.evaluate --task straight_terrain --episodes 20``, docs/results_over_seeds);
#: the robust objective's floors must be seeded past them.
EVALUATION_FLOORS = 20
#: Default seed of the first of the robust objective's floors (disjoint from the above).
FIRST_OPTIMIZATION_FLOOR = 1000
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
    terrain: str = "flat"  # straight: flat or straight_terrain (TERRAINS)
    floors: int = 32  # straight_terrain: M floors of the robust objective
    floor_seeds_from: int = FIRST_OPTIMIZATION_FLOOR  # straight_terrain: their first seed
    floor_seed: int | None = None  # straight_terrain: optimise on this one floor instead
    fault: int | None = None  # straight: optimise on held-out fault K (held_out_faults)
    processes: int = 1  # worker processes simulating each generation (results unchanged)
    out: str | None = None  # JSON result (default: runs/optimized_gait_<task>.json)

    def __post_init__(self) -> None:
        checks.one_of("task", self.task, KINDS)
        self.evaluations = checks.integer("evaluations", self.evaluations, low=1)
        self.popsize = checks.integer("popsize", self.popsize, low=2)
        self.sigma0 = checks.positive("sigma0", self.sigma0)
        self.seed = checks.integer("seed", self.seed, low=0)
        self.periods = checks.integer("periods", self.periods, low=1)
        self.settle_periods = checks.integer("settle_periods", self.settle_periods, low=0)
        checks.one_of("model", self.model, ("dynamic", "kinematic"))
        checks.one_of("start", self.start, ("grid", "wave"))
        self.dt = checks.positive("dt", self.dt)
        self.episode_s = checks.positive("episode_s", self.episode_s)
        checks.one_of("terrain", self.terrain, TERRAINS)
        self.floors = checks.integer("floors", self.floors, low=1)
        self.floor_seeds_from = checks.integer("floor_seeds_from", self.floor_seeds_from, low=0)
        if self.floor_seeds_from < EVALUATION_FLOORS:
            raise ValueError(f"floor_seeds_from = {self.floor_seeds_from}: must be >= "
                             f"{EVALUATION_FLOORS}, past the evaluation floors (seeds 0 .. "
                             f"{EVALUATION_FLOORS - 1})")
        if self.floor_seed is not None:
            self.floor_seed = checks.integer("floor_seed", self.floor_seed, low=0)
        self.processes = checks.integer("processes", self.processes, low=1)
        if self.terrain != "flat":
            if self.task != "straight":
                raise ValueError(f"terrain = {self.terrain!r} needs task = 'straight' "
                                 f"(got {self.task!r})")
            if self.model != "dynamic":
                raise ValueError(f"terrain = {self.terrain!r} needs model = 'dynamic' (got "
                                 f"{self.model!r}): a floor scales friction forces")
        elif self.floor_seed is not None:
            raise ValueError(f"floor_seed = {self.floor_seed}: needs terrain = "
                             "'straight_terrain' (a floor of it)")
        if self.fault is not None:
            self.fault = checks.integer("fault", self.fault, low=0)
            if self.task != "straight" or self.terrain != "flat" or self.model != "dynamic":
                raise ValueError(f"fault = {self.fault}: needs task = 'straight', terrain = "
                                 "'flat' and model = 'dynamic' (StraightFault-v0's episode)")

    @property
    def floor_seeds(self) -> tuple[int, ...]:
        """Seeds of the objective's floors (empty: the flat floor)."""
        if self.terrain == "flat":
            return ()
        if self.floor_seed is not None:
            return (self.floor_seed,)
        return tuple(range(self.floor_seeds_from, self.floor_seeds_from + self.floors))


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
    ranked = gs.search(params, args.task, args.model, top=None, dt_control=args.dt,
                       processes=args.processes)
    if args.task == "turn":
        ranked = [r for r in ranked if r["heading_rate_deg_s"] > 0.0]
    best = next(r for r in ranked if isinstance(r["gait"], PhaseGait))
    return encode(phase_as_segment_gait(best["gait"]))


def fitness(result: dict[str, Any], task: str, terrain: str = "flat") -> float:
    """The value CMA-ES minimises, from :func:`evaluate`'s result: straight on the flat
    floor (sound or with a fault), minus (speed mm/s - DRIFT_PENALTY |lateral drift|); on
    ``straight_terrain``,
    minus the mean speed over the floors (mm/s); turn, minus the heading rate (deg/s)."""
    if task == "straight" and terrain != "flat":
        return -result["speed_mm_s"]
    if task == "straight":
        return -(result["speed_mm_s"] - DRIFT_PENALTY * abs(result["lateral_drift"]))
    return -result["heading_rate_deg_s"]


def straight_episode(params: RobotParams, gait: SegmentGait, model: str, dt: float,
                     episode_s: float, terrain: FrictionField | None = None,
                     heading: float = 0.0) -> dict[str, Any]:
    """One Straight episode of ``gait`` from rest, head at the origin facing ``heading``
    (rad), on ``terrain`` (None: the flat floor): ``speed_mm_s`` (centre of mass along the
    heading over ``episode_s`` s, mm/s), ``lateral_drift`` (sideways / forward
    displacement), ``smoothed_steps``."""
    steps = max(1, round(episode_s / dt))
    targets = gait._targets_at(np.arange(steps) * dt, params)
    tr = simulate(params, targets, dt, model=model, record_every=params.substeps(dt) * steps,
                  initial_pose=(0.0, 0.0, heading), terrain=terrain)
    dx, dy = tr.com_xy[-1] - tr.com_xy[0]
    c, s = math.cos(heading), math.sin(heading)  # exactly 1, 0 at heading 0
    forward, sideways = dx * c + dy * s, dy * c - dx * s
    return {"gait": gait, "period": gait.period, "speed_mm_s": 1e3 * forward / (steps * dt),
            "lateral_drift": sideways / forward if forward != 0.0 else 0.0,
            "smoothed_steps": tr.smoothed_steps}


def terrain_floor(seed: int, env_id: str = TERRAIN_ENV_ID) -> tuple[FrictionField, float]:
    """The floor and start heading (rad) of ``env_id``'s episode seeded ``seed``, drawn as
    its reset draws them with the registered arguments: the generator
    ``gymnasium.utils.seeding.np_random(seed)`` gives the start heading (uniform in
    [-pi, pi)), then the field of the registered ``terrain`` (relative to that heading).
    Valid for an environment without domain randomisation, whose draws would come first."""
    import gymnasium as gym
    from gymnasium.utils import seeding

    seed = checks.integer("seed", seed, low=0)
    kwargs = gym.spec(env_id).kwargs
    unsupported = set(kwargs) - {"terrain"}
    if unsupported:
        raise ValueError(f"env id {env_id!r}: registered with {sorted(unsupported)}, which "
                         "change the draws before the floor; only 'terrain' is supported")
    generator = terrain_from_spec(kwargs["terrain"])
    if generator is None or isinstance(generator, FrictionField):
        raise ValueError(f"env id {env_id!r}: its terrain is not a generator")
    rng, _ = seeding.np_random(seed)
    heading = float(rng.uniform(-math.pi, math.pi))
    return generator.sample(rng, heading), heading


def fault_episode(params: RobotParams, gait: SegmentGait, fault: int, dt: float,
                  episode_s: float) -> dict[str, Any]:
    """``gait`` open loop on StraightFault-v0 with held-out fault ``fault`` (an index of
    :func:`earthworm_gym.faults.held_out_faults`), one episode seeded 0, measured as the
    failing-actuator evaluation measures it (:func:`agents.evaluate.faults.fault_metrics`):
    ``speed_mm_s`` along the goal line, ``lateral_drift`` (|offset| / distance, a fraction).
    (No ``smoothed_steps``: the environment does not count them over an episode.)
    """
    from agents.evaluate import faults as evaluation  # it imports this module
    from earthworm_gym.faults import held_out_faults
    from earthworm_gym.policies import GaitPolicy

    held_out = held_out_faults(params.n_segments)
    if not 0 <= fault < len(held_out):
        raise ValueError(f"fault = {fault}: must be in [0, {len(held_out) - 1}] "
                         "(earthworm_gym.faults.held_out_faults)")
    kwargs = {**evaluation.fault_kwargs(held_out[fault]), "params": params}
    m = evaluation.fault_metrics(GaitPolicy(gait, params, dt), kwargs, 1, 0,
                                 max(1, round(episode_s / dt)))
    return {"gait": gait, "period": gait.period, "speed_mm_s": m["speed_mm_s"][0],
            "lateral_drift": m["lateral_drift_pct"][0] / 100.0, "fault": held_out[fault].label}


def optimization_floors(args: Args) -> list[tuple[FrictionField, float]]:
    """:func:`terrain_floor` of each of ``args.floor_seeds`` (empty for the flat floor)."""
    return [terrain_floor(seed) for seed in args.floor_seeds]


def terrain_episodes(params: RobotParams, gait: SegmentGait, model: str, dt: float,
                     episode_s: float, floors: Sequence[tuple[FrictionField, float]]
                     ) -> dict[str, Any]:
    """:func:`straight_episode` of ``gait`` on each ``(field, heading)`` of ``floors``:
    ``speed_mm_s`` the mean of their speeds (mm/s), ``floor_speeds_mm_s`` each one's,
    ``lateral_drift`` the mean of their absolute drifts, ``smoothed_steps`` their sum."""
    if not floors:
        raise ValueError("floors must hold at least one (field, heading)")
    runs = [straight_episode(params, gait, model, dt, episode_s, field, heading)
            for field, heading in floors]
    speeds = [r["speed_mm_s"] for r in runs]
    return {"gait": gait, "period": gait.period, "speed_mm_s": float(np.mean(speeds)),
            "floor_speeds_mm_s": [float(v) for v in speeds],
            "lateral_drift": float(np.mean([abs(r["lateral_drift"]) for r in runs])),
            "smoothed_steps": int(sum(r["smoothed_steps"] for r in runs))}


def evaluate(params: RobotParams, gait: SegmentGait, args: Args,
             floors: Sequence[tuple[FrictionField, float]] | None = None) -> dict[str, Any]:
    """The measurements of ``gait`` that :func:`fitness` reads (see the module docstring).
    ``floors``: :func:`optimization_floors` of ``args``, if already drawn."""
    if args.terrain != "flat":
        floors = optimization_floors(args) if floors is None else floors
        return terrain_episodes(params, gait, args.model, args.dt, args.episode_s, floors)
    if args.fault is not None:
        return fault_episode(params, gait, args.fault, args.dt, args.episode_s)
    if args.task == "straight":
        return straight_episode(params, gait, args.model, args.dt, args.episode_s)
    return gs.evaluate_gait(params, gait, args.model, args.periods, args.settle_periods, args.dt)



def _summary(result: dict[str, Any], task: str, terrain: str = "flat") -> dict[str, Any]:
    keys = (("period", "speed_mm_s", "lateral_drift", "smoothed_steps") if task == "straight"
            else ("period", "speed_mm_s", "forward_speed", "lateral_drift", "heading_rate_deg_s",
                  "heading_change_per_period_deg", "cost_of_transport", "smoothed_steps"))
    if terrain != "flat":
        keys += ("floor_speeds_mm_s",)
    out = {k: result[k] for k in keys if k in result}  # a fault episode has no smoothed_steps
    out["fitness"] = fitness(result, task, terrain)
    out["gait"] = gs.gait_to_dict(result["gait"])
    return out


# ----------------------------------------------------------------------------- search
# What the worker processes evaluate: set in the parent before the fork, read by the children.
_JOB: dict[str, Any] = {}


def _evaluate_x(x: np.ndarray) -> dict[str, Any]:
    j = _JOB
    return evaluate(j["params"], decode(x, j["params"].n_segments, j["args"].dt), j["args"],
                    j["floors"])


def _evaluate_all(xs: Sequence[np.ndarray], params: RobotParams, args: Args,
                  floors: Sequence[tuple[FrictionField, float]]) -> list[dict[str, Any]]:
    """:func:`evaluate` of the gait of every unit point of ``xs``, in order; in
    ``args.processes`` forked workers where the platform forks (the results do not depend
    on it: every simulation is deterministic)."""
    if args.processes == 1 or len(xs) < 2 * args.processes or \
            "fork" not in multiprocessing.get_all_start_methods():
        return [evaluate(params, decode(x, params.n_segments, args.dt), args, floors)
                for x in xs]
    _JOB.update(params=params, args=args, floors=floors)
    try:
        with multiprocessing.get_context("fork").Pool(args.processes) as pool:
            return pool.map(_evaluate_x, list(xs))
    finally:
        _JOB.clear()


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
    floors = optimization_floors(args)
    x0 = start_point(args.task, n) if args.start == "wave" else grid_start(params, args)
    start = evaluate(params, decode(x0, n, args.dt), args, floors)
    lower = [0.0] + [-1.0] * n + [0.0] * (n + 2)
    upper = [1.0] + [2.0] * n + [1.0] * (n + 2)
    es = cma.CMAEvolutionStrategy(x0, args.sigma0, {
        "seed": args.seed + 1, "popsize": args.popsize, "bounds": [lower, upper],
        "verbose": -9, "maxfevals": args.evaluations})
    best_f, best_x, best_result = fitness(start, args.task, args.terrain), x0, start
    history = []
    evaluations = 0
    while evaluations < args.evaluations:
        xs = es.ask()[: args.evaluations - evaluations]
        results = _evaluate_all(xs, params, args, floors)
        fs = [fitness(r, args.task, args.terrain) for r in results]
        evaluations += len(xs)
        if len(xs) == es.popsize:
            es.tell(xs, fs)
        for x, f, r in zip(xs, fs, results, strict=True):
            if f < best_f:  # ties keep the earlier candidate
                best_f, best_x, best_result = f, np.array(x), r
        history.append([evaluations, best_f])
        log(f"{evaluations:5d} evaluations: best fitness {best_f:.3f} "
            f"({time.perf_counter() - t0:.0f} s)")
    if args.task != "straight":
        objective = "-(heading rate, deg/s, to the left)"
    elif args.fault is not None:
        objective = ("-(StraightFault-v0 episode speed along the goal line mm/s - 100 "
                     "|lateral drift|), one held-out fault")
    elif args.terrain == "flat":
        objective = "-(episode speed mm/s - 100 |lateral drift|)"
    else:
        objective = (f"-(mean over {len(floors)} {TERRAIN_ENV_ID} floor(s) of the episode "
                     "speed along the start heading, mm/s)")
    out = {
        "task": args.task, "model": args.model, "dt": args.dt, "seed": args.seed,
        "evaluations": evaluations, "popsize": args.popsize, "sigma0": args.sigma0,
        "start_from": args.start,
        "periods": args.periods, "settle_periods": args.settle_periods,
        "episode_s": args.episode_s,
        "fitness": objective,
    }
    if args.terrain != "flat":
        out.update(terrain=args.terrain, env_id=TERRAIN_ENV_ID,
                   floor_seeds=list(args.floor_seeds),
                   floors_are=("one floor: the per-floor bound (an oracle)"
                               if args.floor_seed is not None else
                               "the robust objective's floors, disjoint from the evaluation "
                               f"floors 0..{EVALUATION_FLOORS - 1}"))
    if args.fault is not None:
        out.update(fault_index=args.fault, fault=start["fault"],
                   fault_is="one held-out fault: the per-fault bound (an oracle)")
    out.update({
        "start": _summary(start, args.task, args.terrain),
        "best": _summary(best_result, args.task, args.terrain),
        "best_x": [float(v) for v in best_x],
        "history": history,
        "wall_s": round(time.perf_counter() - t0, 1),
        "processes": args.processes,
        "cma_version": cma.__version__,
    })
    return out


def result_path(name: str, results_dir: str | Path | None = None) -> Path:
    """The committed result ``name``: ``agents/data/optimized_gaits/<name>.json``
    (``straight``, ``turn``: the flat-floor tasks; ``straight_terrain``: the robust
    StraightTerrain-v0 gait)."""
    return Path(RESULTS_DIR if results_dir is None else results_dir) / f"{name}.json"


def default_out(args: Args) -> Path:
    """Where :func:`main` writes a result without ``--out``: ``runs/optimized_gait_<task>``
    with ``_<terrain>`` and ``_floor<S>`` appended off the flat floor, ``_fault<K>`` with a
    fault, ``.json``."""
    stem = f"optimized_gait_{args.task}"
    if args.terrain != "flat":
        stem += f"_{args.terrain}"
        if args.floor_seed is not None:
            stem += f"_floor{args.floor_seed}"
    if args.fault is not None:
        stem += f"_fault{args.fault}"
    return Path("runs") / f"{stem}.json"


def load_result(name: str, results_dir: str | Path | None = None) -> dict[str, Any] | None:
    """The committed result ``name`` (:func:`result_path`; its ``best.gait`` rebuilt, a
    :class:`SegmentGait` for a CMA-ES result, a :class:`TableGait` for ``straight_table``,
    in ``best["gait_object"]``), or None if there is none."""
    path = result_path(name, results_dir)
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
        kind = {"int": int, "int | None": int, "float": float}.get(str(f.type), str)
        ap.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=getattr(defaults, f.name))
    ns = ap.parse_args(argv)
    try:
        args = Args(**vars(ns))
    except ValueError as exc:
        ap.error(str(exc))
    result = optimize(args)
    out = Path(args.out) if args.out else default_out(args)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    s, b = result["start"], result["best"]
    key = "speed_mm_s" if args.task == "straight" else "heading_rate_deg_s"
    print(f"start: {key} {s[key]:.2f} (period {s['period']:.2f} s); best after "
          f"{result['evaluations']} evaluations: {key} {b[key]:.2f} (period {b['period']:.2f} s, "
          f"lateral drift {b['lateral_drift']:+.5f}); {result['wall_s']} s -> {out}")


if __name__ == "__main__":
    main()
