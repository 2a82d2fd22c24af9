"""Speed of the native vector environment under each Numba threading layer.

    python benchmarks/threading_layers.py [--num-envs 256] [--rounds 3] [--seconds 5]

Each measurement is a fresh process with ``NUMBA_THREADING_LAYER`` set (``workqueue``, the
layer ``earthworm_gym`` selects when TBB is absent; ``omp``, Numba's default on Linux, which
is not fork-safe; ``tbb`` if the ``tbb`` package is installed): Straight-v0 with
``num_envs`` robots on random actions, all cores. Rounds are interleaved and the best of
each layer is kept; the table gives robot-steps per second and the ratio to ``omp``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import json, sys, time
import numpy as np
import gymnasium as gym
import numba
import earthworm_gym  # noqa: F401
n, seconds = int(sys.argv[1]), float(sys.argv[2])
env = gym.make_vec("earthworm_gym/Straight-v0", n, vectorization_mode="vector_entry_point")
env.reset(seed=0)
actions = np.random.default_rng(0).uniform(-1, 1, (64, n, 12))
for a in actions[:8]:
    env.step(a)  # compiled and warm
steps, t0 = 0, time.perf_counter()
while time.perf_counter() - t0 < seconds:
    env.step(actions[steps % 64])
    steps += 1
elapsed = time.perf_counter() - t0
print(json.dumps({"layer": numba.threading_layer(), "threads": numba.get_num_threads(),
                  "robot_steps_per_s": steps * n / elapsed}))
"""


def measure(layer: str, num_envs: int, seconds: float) -> dict | None:
    env = {**os.environ, "NUMBA_THREADING_LAYER": layer}
    proc = subprocess.run([sys.executable, "-c", CHILD, str(num_envs), str(seconds)], env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        return None
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--num-envs", type=int, default=256)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    layers = ["omp", "workqueue", "tbb"]
    best: dict[str, dict] = {}
    for _ in range(args.rounds):
        for layer in layers:
            result = measure(layer, args.num_envs, args.seconds)
            if result is None:
                continue
            if layer not in best or result["robot_steps_per_s"] > best[layer]["robot_steps_per_s"]:
                best[layer] = result
    ref = best.get("omp", {}).get("robot_steps_per_s")
    print(f"Straight-v0, {args.num_envs} robots, random actions, best of {args.rounds} rounds")
    print("| layer | threads | robot-steps/s | / omp |")
    print("|---|---|---|---|")
    for layer in layers:
        if layer not in best:
            print(f"| {layer} | - | not available | - |")
            continue
        r = best[layer]
        ratio = f"{r['robot_steps_per_s'] / ref:.3f}" if ref else "-"
        print(f"| {r['layer']} | {r['threads']} | {r['robot_steps_per_s']:,.0f} | {ratio} |")


if __name__ == "__main__":
    main()
