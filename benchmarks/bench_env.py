"""Environment throughput: earthworm_gym/Straight-v0 against Gymnasium's MuJoCo Swimmer-v5.

    python benchmarks/bench_env.py [--rounds 3] [--seconds 1] [--sizes 1 16 256 1024] [--threads T]
                                   [--model dynamic|kinematic] [--physics-dt H]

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
from dataclasses import dataclass

import gymnasium as gym
import numba
import numpy as np

import earthworm_gym  # noqa: F401  (registers the ids)
from earthworm_gym import RobotParams
from earthworm_gym.policies import preset_policy

OURS = "earthworm_gym/Straight-v0"
SWIMMER = "Swimmer-v5"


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
    actions: str  # "random" or "gait"
    env: object = None
    table: np.ndarray | None = None  # (K, [N,] action_dim) actions, cycled
    k: int = 0  # next action row
    steps: int = 0  # steps per measurement (calibrated)
    best: float = math.inf  # s per env-step

    @property
    def vector(self) -> bool:
        return self.num_envs > 0

    @property
    def batch(self) -> int:
        return max(1, self.num_envs)


def make_case(case: Case, seed: int, model: str, params: RobotParams) -> None:
    """Build the environment and its action table (not timed)."""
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


def calibrate(case: Case, seconds: float, min_steps: int) -> None:
    """Warm up (compiles the kernels) and choose the step count for ``seconds`` s."""
    big = case.batch >= 256
    run(case, 2 if big else 20)
    probe = 4 if big else 50
    per_step = run(case, probe) / probe
    case.steps = max(min_steps, int(seconds / per_step))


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
    args = ap.parse_args(argv)
    params = RobotParams.default()
    if args.physics_dt is not None:
        try:
            params = params.replace(physics_dt=args.physics_dt)  # validated: in (0, 0.1]
        except ValueError as err:
            ap.error(f"--physics-dt: {err}")
    if args.rounds < 1 or args.seconds <= 0 or any(n < 1 for n in args.sizes):
        ap.error("--rounds and --sizes must be >= 1, --seconds > 0")
    if args.threads is not None:
        numba.set_num_threads(args.threads)
    swimmer = not args.no_swimmer and have_mujoco()
    if not args.no_swimmer and not swimmer:
        print('MuJoCo is not installed: pip install "earthworm-gym[bench]" to compare with '
              "Swimmer-v5; measuring earthworm_gym only.\n", file=sys.stderr)

    cases: list[Case] = []
    for n in [0, *args.sizes]:
        cases.append(Case("ours", OURS, n, "random"))
        cases.append(Case("ours", OURS, n, "gait"))
        if swimmer:
            cases.append(Case("swimmer", SWIMMER, n, "random"))

    load0 = _load()
    t_start = time.perf_counter()
    for case in cases:
        make_case(case, args.seed, args.model, params)
    for case in cases:
        # N = 1024 Swimmer-sync is slow per vector step: fewer steps
        seconds = args.seconds * (0.6 if case.env_id == SWIMMER and case.batch >= 1024 else 1)
        calibrate(case, seconds, min_steps=5 if case.batch >= 256 else 20)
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
    header = ["setting", "num_envs", f"{OURS} random", f"{OURS} gait"]
    if swimmer:
        header += [f"{SWIMMER} random", "ratio random", "ratio gait"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for n in [0, *args.sizes]:
        ours_r, ours_g = rate("ours", n, "random"), rate("ours", n, "gait")
        setting = "single `gym.make`" if n == 0 else (
            "vector (ours native, Swimmer sync)" if swimmer else "vector (native)")
        row = [setting, "1" if n == 0 else str(n), fmt_rate(ours_r), fmt_rate(ours_g)]
        if swimmer:
            sw = rate("swimmer", n, "random")
            row += [fmt_rate(sw), f"{ours_r / sw:.2f}", f"{ours_g / sw:.2f}"]
        print("| " + " | ".join(row) + " |")
    print("\n(env-)steps per second" + ("; ratio = ours / Swimmer-v5 random" if swimmer else "")
          + ". Steps per measurement: "
          + ", ".join(f"{c.label}{'' if c.vector else ' single'}"
                      f"{'/' + str(c.num_envs) if c.vector else ''} {c.actions} {c.steps}"
                      for c in cases))


if __name__ == "__main__":
    main()
