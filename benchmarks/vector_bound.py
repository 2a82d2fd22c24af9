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

``--statuses`` instead counts how the friction solve ended (its stages,
``earthworm_gym.physics.friction.STATUS_NAMES``), step by step, for 256 robots with a new
uniformly random target every 0.1 s (100 control intervals) at each physics step H (s),
on the package as installed (``Trajectory.friction_endings``). A step that the warm start
does not settle costs many times one that it does (Newton, then the polish), so the
share of warm starts tells how much a longer physics step can gain with random actions.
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
                            z, ws.code, ws.lam, ws.solver, rare)"""
FREE = """    z[0] = zstar[0]  # vector_bound.py: the frictionless minimiser, no solve
    z[1] = zstar[1]
    z[2] = zstar[2]
    status = 0  # STATUS_WARM"""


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


def statuses(hs: list[str], robots: int = 256, intervals: int = 100) -> None:
    """Count the friction solve's endings per physics step H (s): ``robots`` robots, each
    with a new uniformly random target every 0.1 s for ``intervals`` intervals (seed =
    robot index), through :func:`earthworm_gym.simulate` (``Trajectory.friction_endings``)."""
    import numpy as np
    from friction_fallbacks import count_endings

    from earthworm_gym import RobotParams
    from earthworm_gym.physics.friction import STATUS_NAMES

    print(f"friction-solve endings, {robots} robots, a random target every 0.1 s, "
          f"{intervals} intervals\n")
    print("| physics step (ms) | steps | " + " | ".join(STATUS_NAMES) + " |")
    print("|---|---|" + "---|" * len(STATUS_NAMES))
    for h in map(float, hs):
        p = RobotParams.default(physics_dt=h)
        counts = count_endings(p, (
            np.random.default_rng(robot).uniform(
                p.length_contracted, p.length_relaxed, (intervals, p.n_segments, 2))
            for robot in range(robots)))
        steps = sum(counts.values())
        print(f"| {1e3 * 0.1 / p.substeps(0.1):g} | {steps:,} | "
              + " | ".join(f"{100 * c / steps:.2f} %" for c in counts.values()) + " |",
              flush=True)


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
