"""How fast could the environments be with a friction solve that costs nothing?

    python benchmarks/vector_bound.py [bench_env.py arguments, default: --sizes 256]
    python benchmarks/vector_bound.py --bench bench_physics.py [its arguments]
    python benchmarks/vector_bound.py --statuses [H ...]   (default H: 0.0025 0.005 0.01)

An upper bound on the throughput of ``benchmarks/bench_env.py``: it copies the
installed ``earthworm_gym`` package (with its data) to a temporary directory, replaces the
friction solve of the dynamic step (``solve_friction`` in ``physics/dynamics.py``) by its
frictionless answer ``z = z*`` (the minimiser when every Coulomb bound is zero: no
iteration, no KKT check), and runs ``bench_env.py`` on that copy in a subprocess, after
running it on the package as installed. Everything else of a step is kept: actuator
profiles, shape kinematics, the friction rows, momentum, positions, observations,
rewards and infos. The patched robots do not crawl (nothing pushes on the ground), but
every step costs what a real one costs minus the solve, so no friction solver, however
clever, can make the real environment faster than the patched one at the same physics
step. The two tables are printed one after the other; the ratio to Swimmer-v5 in each
is measured in its own run. ``--bench SCRIPT`` runs another script of ``benchmarks/``
the same way (``bench_physics.py --gait random``: the cost of a physics step without
its friction solve). The copy compiles its kernels from scratch (minutes); nothing of
the installed package is modified.

``--statuses`` instead counts how the friction solve ended, step by step, for 256
robots with a new uniformly random target every 0.1 s (100 control intervals, seed 0)
at each physics step H (s): a copy whose dynamic step reports its solver status
(warm start, first, second or third polish attempt, smoothed fallback) in place of the
smoothed-step flag. A step that the warm start does not settle costs many times one
that it does (Newton, then the polish), so the share of warm starts tells how much a
longer physics step can gain with random actions.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import earthworm_gym

SOLVE = """    status = solve_friction(A, bb, hi, lo, zstar, p[P_SMOOTHING], int(p[P_MAX_ITER]), p[P_TOL],
                            z, code, lam, H3, G3, v3)"""
FREE = """    z[0] = zstar[0]  # vector_bound.py: the frictionless minimiser, no solve
    z[1] = zstar[1]
    z[2] = zstar[2]
    status = 0"""


def patched_copy(dest: Path, old: str = SOLVE, new: str = FREE) -> Path:
    """Copy the package to ``dest`` with ``old`` of its dynamic step replaced by ``new``
    (by default: the friction solve by z = z*); returns the copy's root."""
    src = Path(earthworm_gym.__file__).parent
    root = dest / "earthworm_gym"
    # the package data (data/robot.yaml, the default robot) comes with it
    shutil.copytree(src, root, ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    dyn = root / "physics" / "dynamics.py"
    text = dyn.read_text()
    if text.count(old) != 1:
        raise RuntimeError(f"{dyn}: the code to replace was not found exactly once; "
                           "update benchmarks/vector_bound.py")
    dyn.write_text(text.replace(old, new))
    return dest


STATUS_FLAG = "    smoothed = 1 if status == STATUS_SMOOTHED else 0"
STATUS_CODE = "    smoothed = 0 if status == 0 else 100 ** (status - 1)  # vector_bound.py --statuses"

COUNT = """
import sys
import numpy as np
from earthworm_gym import RobotParams
from earthworm_gym.physics.dynamics import MODELS, make_contact_state, step_batch
from earthworm_gym.physics.terrain import flat_floor
from earthworm_gym.simulate import relaxed_state

B, T = 256, 100
for h in map(float, sys.argv[1:]):
    p = RobotParams.default(physics_dt=h)
    n = p.n_segments
    n_sub = p.substeps(0.1)
    targets = np.random.default_rng(0).uniform(p.length_contracted, p.length_relaxed,
                                                (T, B, 2 * n))
    body0, plan0 = relaxed_state(p)
    phys, body, plan = np.tile(p.to_array(), (B, 1)), np.tile(body0, (B, 1)), np.tile(plan0, (B, 1, 1))
    diss, code = np.zeros(B), np.zeros(B, dtype=np.int64)
    contact = make_contact_state(B, n)
    obs = (np.empty((B, 2 * n)), np.empty((B, 2 * n)), np.empty((B, n + 1)),
           np.empty((B, n + 1, 2)), np.empty((B, 6)))
    counts = np.zeros(4, dtype=np.int64)  # statuses 1-4; at most n_sub < 100 per interval
    for t in range(T):
        step_batch(phys, body, plan, targets[t], 0.1 / n_sub, n_sub, MODELS["dynamic"], diss,
                   code, contact, *obs, *flat_floor(B))
        counts += [((code // 100 ** i) % 100).sum() for i in range(4)]
    steps = T * B * n_sub
    cold = counts.sum()
    print(f"| {1e3 * 0.1 / n_sub:g} | {steps:,} | {100 * (steps - cold) / steps:.2f} % | "
          + " | ".join(f"{c:,}" for c in counts) + " |", flush=True)
"""


def statuses(hs: list[str]) -> None:
    with tempfile.TemporaryDirectory(prefix="earthworm_status_") as tmp:
        root = patched_copy(Path(tmp), STATUS_FLAG, STATUS_CODE)
        script = root / "count_statuses.py"
        script.write_text(COUNT)
        print("friction-solve endings, 256 robots, a random target every 0.1 s, 100 intervals\n")
        print("| physics step (ms) | steps | warm start | first polish | second | "
              "Gauss-Seidel | smoothed |")
        print("|---|---|---|---|---|---|---|")
        run(script, hs, str(root))


def run(bench: Path, args: list[str], pythonpath: str | None) -> None:
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
    subprocess.run([sys.executable, str(bench), *args], env=env, check=True)


def main() -> None:
    if sys.argv[1:2] in (["-h"], ["--help"]):
        print(__doc__)
        return
    if sys.argv[1:2] == ["--statuses"]:
        statuses(sys.argv[2:] or ["0.0025", "0.005", "0.01"])
        return
    args = sys.argv[1:]
    script = "bench_env.py"
    if args[:1] == ["--bench"]:
        if len(args) < 2 or not Path(__file__).with_name(args[1]).is_file():
            raise SystemExit("--bench: give a script of benchmarks/, e.g. bench_physics.py")
        script, args = args[1], args[2:]
    elif not args:
        args = ["--sizes", "256"]
    bench = Path(__file__).with_name(script)
    print("## The package as installed\n", flush=True)
    run(bench, args, None)
    with tempfile.TemporaryDirectory(prefix="earthworm_bound_") as tmp:
        root = patched_copy(Path(tmp))
        print("\n## Friction solve replaced by z = z* (an upper bound)\n", flush=True)
        run(bench, args, str(root))


if __name__ == "__main__":
    main()
