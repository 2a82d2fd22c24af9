"""Cold-cache compile times: what a new user waits for on the first call of each kernel.

``python benchmarks/compile_times.py`` runs, in a fresh Python process with an empty
temporary ``NUMBA_CACHE_DIR`` (so nothing compiled before is reused), the calls a new user
makes first, in order, and prints the wall time of each:

1. ``import earthworm_gym``;
2. ``gym.make("earthworm_gym/Straight-v0")``, ``reset(seed=0)`` and one ``step``;
3. a native vector environment (4 robots): ``reset`` and one ``step``;
4. ``simulate()`` of the rectilinear preset on the dynamic model;
5. the other tasks' first reset and step (Turn-v1, Waypoint-v0);
6. the friction solve's rare stages, compiled apart on their first use (a few physics
   steps in a million need them; few runs ever do): ``finish_deferred`` forced on one
   robot of a single environment;
7. the same calls again in a second fresh process that shares the first one's cache
   (the warm start: loading cached machine code).

Each call's wall time and CPU time (the CPU time is what to compare on a busy machine).
Then, per compiled dispatcher, the compile time from Numba's ``numba:compile`` events, in
CPU seconds, inclusive and exclusive of the callees compiled for it, and, for the top-level
kernels, Numba's pipeline stages (``dispatcher.get_metadata(sig)["pipeline_times"]``) that
take over 0.5 s. ``--keep-cache DIR`` uses (and keeps) DIR instead of a temporary folder.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap

_CHILD = textwrap.dedent(r"""
    import json, sys, time, warnings
    warnings.simplefilter("ignore")
    from numba.core import event

    # per dispatcher: inclusive and exclusive (less the callees compiled for it) compile
    # time, in CPU seconds of this process (robust to other load on the machine)
    compiles = {}
    class Listener(event.Listener):
        def __init__(self):
            self.stack = []
        def on_start(self, ev):
            self.stack.append([time.process_time(), 0.0])
        def on_end(self, ev):
            d = ev.data["dispatcher"]
            start, children = self.stack.pop()
            incl = time.process_time() - start
            if self.stack:
                self.stack[-1][1] += incl
            name = f"{d.py_func.__module__}.{d.py_func.__qualname__}"
            t = compiles.setdefault(name, [0.0, 0.0, 0])
            t[0] += incl
            t[1] += incl - children
            t[2] += 1
    event.register("numba:compile", Listener())

    stages = []
    def timed(label, fn):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        stages.append((label, time.perf_counter() - t0, time.process_time() - c0))
        return out

    timed("import earthworm_gym", lambda: __import__("earthworm_gym"))
    import gymnasium as gym
    import numpy as np
    from earthworm_gym import RobotParams, gaits, simulate

    def single(env_id):
        env = gym.make(env_id)
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()

    def vector():
        vec = gym.make_vec("earthworm_gym/Straight-v0", num_envs=4,
                           vectorization_mode="vector_entry_point")
        vec.reset(seed=0)
        vec.step(np.zeros((4, 12)))
        vec.close()

    def sim():
        params = RobotParams.default()
        gait = gaits.preset("rectilinear", params)
        simulate(params, gait.targets(params, dt_control=0.1, n_periods=1), 0.1, model="dynamic")

    timed("Straight-v0: first reset and step", lambda: single("earthworm_gym/Straight-v0"))
    timed("vector env (4 robots): first reset and step", vector)
    timed("simulate(): first call (dynamic)", sim)
    timed("Turn-v1: first reset and step", lambda: single("earthworm_gym/Turn-v1"))
    timed("Waypoint-v0: first reset and step", lambda: single("earthworm_gym/Waypoint-v0"))

    def rare():
        from earthworm_gym.physics.dynamics import finish_deferred
        env = gym.make("earthworm_gym/Straight-v0")
        env.reset(seed=0)
        args = env.unwrapped.robots.kernel_args()
        args[-1][:] = 1  # deferred: as if the step had met a rare friction case
        finish_deferred(*args)
        env.close()

    timed("rare friction stages: first finish_deferred", rare)

    pipelines = {}
    from earthworm_gym.physics import dynamics
    for name in ("step_serial", "step_batch", "rollout", "finish_deferred"):
        disp = getattr(dynamics, name)
        for sig in disp.signatures:
            try:
                times = disp.get_metadata(sig).get("pipeline_times", {})
            except (KeyError, AttributeError):  # loaded from the cache: not compiled here
                continue
            flat = {}
            for pipeline, passes in times.items():
                for pass_name, t in passes.items():
                    total = getattr(t, "run", 0.0) + getattr(t, "init", 0.0) + getattr(t, "finalize", 0.0)
                    if total > 0.5:
                        flat[f"{pipeline}: {pass_name.split('_', 1)[-1]}"] = total
            pipelines[name] = flat
    json.dump({"stages": stages, "compiles": compiles, "pipelines": pipelines}, sys.stdout)
""")


def _run(cache_dir: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True,
                         text=True)
    if out.returncode:
        raise SystemExit(f"the measuring process failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--keep-cache", default=None, help="cache folder to use and keep")
    ap.add_argument("--top", type=int, default=25, help="dispatchers to list (slowest first)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cache = args.keep_cache or tmp
        cold = _run(cache)
        warm = _run(cache)
    print("first calls (s)                                  cold wall  cold CPU  warm wall")
    for (label, t_cold, c_cold), (_, t_warm, _) in zip(cold["stages"], warm["stages"], strict=True):
        print(f"  {label:<46} {t_cold:8.2f}  {c_cold:8.2f}  {t_warm:8.2f}")
    print(f"  {'total':<46} {sum(s[1] for s in cold['stages']):8.2f}  "
          f"{sum(s[2] for s in cold['stages']):8.2f}  {sum(s[1] for s in warm['stages']):8.2f}")
    print(f"\ncompile time per dispatcher, CPU s (inclusive of the callees compiled for it; "
          f"exclusive of them; signatures); total exclusive "
          f"{sum(t[1] for t in cold['compiles'].values()):.2f} s")
    for name, (incl, excl, nsig) in sorted(cold["compiles"].items(),
                                           key=lambda kv: -kv[1][1])[:args.top]:
        print(f"  {incl:7.2f}  {excl:7.2f}  {nsig:3d}  {name}")
    for name, stages in cold["pipelines"].items():
        if stages:
            print(f"\npipeline stages over 0.5 s of dynamics.{name} (s)")
            for stage, t in sorted(stages.items(), key=lambda kv: -kv[1]):
                print(f"  {t:7.2f}  {stage}")


if __name__ == "__main__":
    main()
