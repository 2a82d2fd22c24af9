"""Environment throughput: earthworm_gym/Straight-v0 against Gymnasium's MuJoCo Swimmer-v5.

    python benchmarks/bench_env.py [--rounds 3] [--seconds 1] [--sizes 1 16 256 1024] [--threads T]
                                   [--model dynamic|kinematic] [--physics-dt H]
                                   [--actions uniform gaussian pink held policy]

Swimmer-v5 needs MuJoCo: ``pip install "earthworm-gym[bench]"`` (or ``pip install
mujoco``); without it only our environments are measured.

Measured, in one run (nothing is asserted; the numbers are printed):

* single environment, ``gym.make(id)`` (with its default wrappers, ``TimeLimit``
  included): steps per second of ``env.step``, resetting on the end of an episode (the
  resets are in the time);
* vector environment: env-steps per second (``num_envs`` x vector steps per second) of
  our native vector environment (``gym.make_vec(id, N,
  vectorization_mode="vector_entry_point")``, all robots in one parallel Numba call)
  against ``gym.make_vec("Swimmer-v5", N, vectorization_mode="sync")`` (N MuJoCo
  environments stepped one after the other); both autoreset.

Actions: "random" draws a new uniform action in the action space every step from a
generator with a fixed seed (drawn before timing); for our environments "gait" also
plays the rectilinear ``GaitPolicy`` (its clock restarting with each episode; the robots
of a vector environment start together, so they move in step). Random targets every
0.1 s keep the plates slipping and the friction solver re-solving its active set far
more often than a gait does, so they are the slow case.

``--actions KIND [KIND ...]`` replaces these two by action kinds of
``benchmarks/action_kinds.py`` (uniform, gaussian, pink, held, policy: one shared,
seeded definition, in action units [-1, 1], drawn before timing; ``uniform`` is always
measured). Our environments play each kind from a table of one Straight-v0 episode
(:data:`KIND_ROWS` control steps, a series per robot), cycled, and every measurement
covers whole cycles of it (more than ``--seconds`` where a cycle takes longer: N = 256
takes seconds per measurement, N = 1024 tens), since held postures and a policy's
episode do not cost the same at every step (the start, from rest, differs). Swimmer-v5
plays ``uniform`` (its action space is [-1, 1] too). Printed per kind: env-steps per
second, the ratio to ``uniform`` and the ratio to Swimmer-v5's uniform, all in the same
run; Swimmer-v5's measurements then last as long as our ``uniform`` ones of the same
size (alike lengths meet alike interruptions on a shared machine). The ``policy`` kind
replays the shipped Straight policy's recorded actions open loop: the replay is timed,
not the network.

The machine may be shared and noisy: every measurement runs ``--rounds`` times, the
measured settings alternating within each round, and the best round of each is
reported. Each measurement runs about ``--seconds`` s (the step count is calibrated in
a warm-up, which also compiles the Numba kernels); N = 1024 Swimmer-sync is slow, so it
takes fewer steps. The ratio is ours / Swimmer (> 1: ours is faster), per env-step. Note
that a step is 0.1 s of simulated time for ours (40 physics steps of 2.5 ms) and 0.04 s
for Swimmer-v5 (frame_skip 4 of 0.01 s).

The Numba thread count (the vector environment's parallelism; the single environment
always runs its kernels on the calling thread) is numba's default (all cores) unless
``--threads`` is given. When other processes keep the cores busy, every parallel call
waits for descheduled worker threads (milliseconds per call), which can make the vector
environment slower on all cores than on one: the printed load average tells, and
``--threads 1`` measures the single-core throughput. ``--model kinematic`` measures our
environments on the kinematic model (docs/model.md, "Kinematic model") instead of the
dynamic default. ``--physics-dt H`` runs our environments with the physics step H s
instead of the default robot's: the speed side of the accuracy trade-off that
``benchmarks/validate_integrators.py`` measures. The default run takes minutes (N = 1024
Swimmer-sync alone takes seconds to build).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import shlex
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numba
import numpy as np
from action_kinds import REFERENCE_KIND, action_series, add_actions_argument, record_policy_actions, resolve_kinds

import earthworm_gym  # noqa: F401  (registers the ids)
from earthworm_gym import RobotParams
from earthworm_gym.policies import preset_policy

OURS = "earthworm_gym/Straight-v0"
SWIMMER = "Swimmer-v5"

#: Rows of an ``--actions`` table: one episode of Straight-v0 (its registered
#: ``max_episode_steps``, 300), so that the cycled table and the episodes keep in step.
KIND_ROWS = gym.spec(OURS).max_episode_steps


def have_mujoco() -> bool:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass
class Case:
    """One measured setting: an environment, its actions and the best time per env-step."""

    label: str
    env_id: str
    num_envs: int  # 0: single gym.make environment
    actions: str  # "random", "gait" or an action kind of action_kinds.py
    env: object = None
    table: np.ndarray | None = None  # (K, [N,] action_dim) actions, cycled
    k: int = 0  # next action row
    steps: int = 0  # steps per measurement (calibrated)
    per_step: float = math.nan  # s per step in the calibration probe
    best: float = math.inf  # s per env-step

    @property
    def vector(self) -> bool:
        return self.num_envs > 0

    @property
    def batch(self) -> int:
        return max(1, self.num_envs)


def make_case(case: Case, seed: int, model: str, params: RobotParams,
              recorded: np.ndarray | None = None) -> None:
    """Build the environment and its action table (not timed); ``recorded``: the
    ``policy`` kind's episode (``action_kinds.record_policy_actions``)."""
    rng = np.random.default_rng(seed)
    kwargs = {"model": model, "params": params} if case.env_id == OURS else {}
    if case.vector:
        mode = "vector_entry_point" if case.env_id == OURS else "sync"
        env = gym.make_vec(case.env_id, num_envs=case.num_envs, vectorization_mode=mode,
                           **kwargs)
        space = env.single_action_space
    else:
        env = gym.make(case.env_id, **kwargs)
        space = env.action_space
    env.reset(seed=seed)
    shape = space.shape
    if case.actions == "random":
        rows = 256 if case.num_envs <= 16 else 16
        lead = (rows, case.num_envs) if case.vector else (rows,)
        case.table = rng.uniform(space.low, space.high, lead + shape).astype(space.dtype)
    elif case.actions != "gait":
        if not (np.all(space.low == -1.0) and np.all(space.high == 1.0)):
            raise ValueError(f"{case.env_id}: the action kinds are in [-1, 1], its action space "
                             f"is [{space.low}, {space.high}]")
        series = action_series(case.actions, KIND_ROWS, case.batch, shape[0], seed, recorded)
        case.table = np.ascontiguousarray(series if case.vector else series[:, 0],
                                          dtype=space.dtype)
    else:
        # the rectilinear GaitPolicy: the action of gait clock k at the k-th step of an
        # episode. Episodes last 300 steps, 10 gait periods, and every robot of a vector
        # environment starts together, so the step counter modulo the period is the clock.
        base = env.unwrapped
        policy = preset_policy("rectilinear", base.params, base.dt)
        assert 300 % policy.period_steps == 0
        table = policy.actions_at(np.arange(policy.period_steps))
        if case.vector:
            table = np.ascontiguousarray(
                np.broadcast_to(table[:, None, :], (len(table), case.num_envs, table.shape[1])))
        case.table = table
    case.env = env


def run(case: Case, steps: int) -> float:
    """Wall time of ``steps`` steps (vector steps for a vector environment)."""
    env, table = case.env, case.table
    rows = len(table)
    k = case.k
    if case.vector:
        step = env.step
        t0 = time.perf_counter()
        for _ in range(steps):
            step(table[k % rows])
            k += 1
        elapsed = time.perf_counter() - t0
    else:
        step, reset = env.step, env.reset
        t0 = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = step(table[k % rows])
            k += 1
            if terminated or truncated:
                reset()
        elapsed = time.perf_counter() - t0
    case.k = k
    return elapsed


def calibrate(case: Case, seconds: float, min_steps: int, whole_cycles: bool = False) -> None:
    """Warm up (compiles the kernels) and choose the step count for ``seconds`` s; with
    ``whole_cycles``, rounded up to whole cycles of the action table."""
    big = case.batch >= 256
    run(case, 2 if big else 20)
    probe = 4 if big else 50
    case.per_step = run(case, probe) / probe
    case.steps = max(min_steps, int(seconds / case.per_step))
    if whole_cycles:
        rows = len(case.table)
        case.steps = rows * math.ceil(case.steps / rows)


def _load() -> str:
    """1-minute load average (other processes compete for the cores), or "n/a"."""
    try:
        return f"{os.getloadavg()[0]:.2f}"
    except (AttributeError, OSError):
        return "n/a"


def fmt_rate(x: float) -> str:
    return f"{x:,.0f}" if x >= 100 else f"{x:.1f}"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (best is kept)")
    ap.add_argument("--seconds", type=float, default=1.0,
                    help="approximate wall time of one measurement, s")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 256, 1024],
                    help="num_envs of the vector environments")
    ap.add_argument("--threads", type=int, default=None,
                    help="numba threads (default: numba's, i.e. all cores)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-swimmer", action="store_true", help="skip Swimmer-v5")
    ap.add_argument("--model", choices=["dynamic", "kinematic"], default="dynamic",
                    help="our environments' model (default: dynamic)")
    ap.add_argument("--physics-dt", type=float, default=None, metavar="H",
                    help="our environments' physics step, s (default: the default robot's)")
    add_actions_argument(ap, " (default: 'random' and the rectilinear gait, as described above)")
    args = ap.parse_args(argv)
    params = RobotParams.default()
    if args.physics_dt is not None:
        try:
            params = params.replace(physics_dt=args.physics_dt)  # validated: in (0, 0.1]
        except ValueError as err:
            ap.error(f"--physics-dt: {err}")
    if args.rounds < 1 or args.seconds <= 0 or any(n < 1 for n in args.sizes):
        ap.error("--rounds and --sizes must be >= 1, --seconds > 0")
    if args.threads is not None and not 1 <= args.threads <= numba.config.NUMBA_NUM_THREADS:
        ap.error(f"--threads: must be in [1, {numba.config.NUMBA_NUM_THREADS}], got {args.threads}")
    if args.threads is not None:
        numba.set_num_threads(args.threads)
    swimmer = not args.no_swimmer and have_mujoco()
    if not args.no_swimmer and not swimmer:
        print('MuJoCo is not installed: pip install "earthworm-gym[bench]" to compare with '
              "Swimmer-v5; measuring earthworm_gym only.\n", file=sys.stderr)

    kinds = None if args.actions is None else resolve_kinds(args.actions)
    ours_actions = ["random", "gait"] if kinds is None else kinds
    swimmer_actions = "random" if kinds is None else REFERENCE_KIND
    cases: list[Case] = []
    for n in [0, *args.sizes]:
        for actions in ours_actions:
            cases.append(Case("ours", OURS, n, actions))
        if swimmer:
            cases.append(Case("swimmer", SWIMMER, n, swimmer_actions))

    load0 = _load()
    t_start = time.perf_counter()
    recorded = record_policy_actions(args.seed) if kinds is not None and "policy" in kinds else None
    for case in cases:
        make_case(case, args.seed, args.model, params, recorded)
    # ours first: with --actions, Swimmer-v5 then measures as long as our uniform case of
    # its size, whose whole cycles can take longer than --seconds (on a shared machine a
    # long measurement meets more interruptions than a short one: alike lengths compare)
    for case in sorted(cases, key=lambda c: c.env_id != OURS):
        # N = 1024 Swimmer-sync is slow per vector step: fewer steps
        seconds = args.seconds * (0.6 if case.env_id == SWIMMER and case.batch >= 1024 else 1)
        if kinds is not None and case.env_id == SWIMMER:
            ref = next(c for c in cases if c.env_id == OURS and c.num_envs == case.num_envs
                       and c.actions == REFERENCE_KIND)
            seconds = max(seconds, ref.steps * ref.per_step)
        calibrate(case, seconds, min_steps=5 if case.batch >= 256 else 20,
                  whole_cycles=kinds is not None and case.env_id == OURS)
    for _ in range(args.rounds):
        for case in cases:
            elapsed = run(case, case.steps)
            case.best = min(case.best, elapsed / (case.steps * case.batch))
    total = time.perf_counter() - t_start
    for case in cases:
        case.env.close()

    def rate(label: str, n: int, actions: str) -> float:
        for c in cases:
            if c.label == label and c.num_envs == n and c.actions == actions:
                return 1.0 / c.best
        return math.nan

    command = "python benchmarks/bench_env.py" + (
        " " + shlex.join(sys.argv[1:] if argv is None else argv)
        if (sys.argv[1:] if argv is None else argv) else "")
    print(f"command: {command}")
    print(f"machine: {platform.machine()}, {os.cpu_count()} logical cores; numba threads "
          f"{numba.get_num_threads()}; python {platform.python_version()}, numpy "
          f"{np.__version__}, numba {numba.__version__}, gymnasium {gym.__version__}"
          + (f", mujoco {__import__('mujoco').__version__}" if swimmer else ""))
    print(f"our model: {args.model}, physics step {params.physics_dt * 1e3:g} ms; best of {args.rounds} "
          f"interleaved rounds, ~{args.seconds:g} s per measurement; "
          f"total {total:.0f} s; load average at start {load0}, at end {_load()}\n")
    if kinds is not None:
        print_kinds(kinds, args.sizes, swimmer, rate)
    else:
        print_default(args.sizes, swimmer, rate)
    print("\n(env-)steps per second" + ("; ratio = ours / Swimmer-v5 random"
                                         if swimmer and kinds is None else "")
          + ". Steps per measurement: "
          + ", ".join(f"{c.label}{'' if c.vector else ' single'}"
                      f"{'/' + str(c.num_envs) if c.vector else ''} {c.actions} {c.steps}"
                      for c in cases))


def setting_name(n: int, swimmer: bool) -> str:
    """The table's setting column for ``num_envs`` ``n`` (0: the single environment)."""
    return "single `gym.make`" if n == 0 else (
        "vector (ours native, Swimmer sync)" if swimmer else "vector (native)")


def print_kinds(kinds: list[str], sizes: list[int], swimmer: bool,
                rate: Callable[[str, int, str], float]) -> None:
    """The ``--actions`` table: per setting and kind, env-steps per second, the ratio to
    ``uniform`` and (with Swimmer-v5) to Swimmer-v5's uniform."""
    header = ["setting", "num_envs", "actions", f"{OURS} env-steps/s", f"/ {REFERENCE_KIND}"]
    if swimmer:
        header += [f"{SWIMMER} {REFERENCE_KIND} env-steps/s", f"ours / {SWIMMER}"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for n in [0, *sizes]:
        ref = rate("ours", n, REFERENCE_KIND)
        sw = rate("swimmer", n, REFERENCE_KIND) if swimmer else math.nan
        for kind in kinds:
            ours = rate("ours", n, kind)
            # cost per env-step relative to uniform: the inverse ratio of the rates
            row = [setting_name(n, swimmer), "1" if n == 0 else str(n), kind, fmt_rate(ours),
                   f"{ref / ours:.2f}"]
            if swimmer:
                row += [fmt_rate(sw), f"{ours / sw:.2f}"]
            print("| " + " | ".join(row) + " |")
    print(f"\n/ {REFERENCE_KIND}: time per env-step relative to {REFERENCE_KIND} actions (> 1: "
          f"costlier); ours / {SWIMMER}: env-steps per second relative to {SWIMMER} with "
          f"{REFERENCE_KIND} actions (> 1: ours is faster).")


def print_default(sizes: list[int], swimmer: bool, rate: Callable[[str, int, str], float]) -> None:
    """The default table: random and gait actions, against Swimmer-v5 random."""
    header = ["setting", "num_envs", f"{OURS} random", f"{OURS} gait"]
    if swimmer:
        header += [f"{SWIMMER} random", "ratio random", "ratio gait"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for n in [0, *sizes]:
        ours_r, ours_g = rate("ours", n, "random"), rate("ours", n, "gait")
        row = [setting_name(n, swimmer), "1" if n == 0 else str(n), fmt_rate(ours_r), fmt_rate(ours_g)]
        if swimmer:
            sw = rate("swimmer", n, "random")
            row += [fmt_rate(sw), f"{ours_r / sw:.2f}", f"{ours_g / sw:.2f}"]
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
