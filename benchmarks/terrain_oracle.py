"""What could feedback gain on uneven floors? A model-predictive oracle against the square wave.

    python benchmarks/terrain_oracle.py [--floors 0-19] [--families] [--horizon 16] [--average 8]
        [--refine N]

Issue 23 item 4 asks learned control to beat the best open-loop gait on StraightTerrain-v0's
floors by 5 % (IQM) and on gaps by 10 %. This script measures how much any feedback could
gain there, with a controller that knows everything: at each control step (0.1 s) it
simulates, from the robot's true state on the true floor, every per-segment pattern of
full-stroke commands (contract or relax each segment, left = right: 2^n first actions), each
continued by the per-segment stroke-complete rule (a segment reverses when its actuators
are within 10 % of the end of their stroke: the square wave's closed-loop form, which on
flat ground plays the 0.8 s square wave exactly), ``--horizon`` steps ahead, and plays the
first action of the pattern whose centre of mass, averaged over the horizon's last
``--average`` steps, gets furthest along the goal. It is an oracle (it reads the floor and
the state through the simulator), so it is not a baseline a policy could match; being
greedy over a short horizon, it is not the optimum either: a lower bound on what feedback
with full knowledge gains.

The candidates run as one native vector environment of 2^n robots, each given the real
robot's state at every step (``vec.set_state(j, real.get_state())``, docs/environments.md,
"Saving and restoring a state"). The copy is checked at every step, bit for bit, or the
script stops: after its first step, the candidate the oracle plays must equal the real robot
after its step, and another candidate (in turn) a deep copy of the real environment stepped
with its pattern: the observation, the forward distance, and the body, actuator-plan,
friction warm-start and target arrays.

Floors: ``--floors`` StraightTerrain-v0 episodes (its reset seeds, 0-19 its evaluation
floors); ``--families`` also Straight-v0 on the floor families of
``benchmarks/robustness.py --terrain`` at their strongest severities (stripes across 0.9,
patches 0.9, gaps 0.2 and 0.3 m), its episode seeds 0-7, and the flat floor. 30 s
episodes; speed = centre of mass along the goal / 30 s, the tasks' metric. ``--refine N``
also runs a local search of N candidates over each episode's whole action sequence from the
oracle's (:func:`refine`).
"""

from __future__ import annotations

import argparse
import copy
import itertools
import time
from typing import Any

import gymnasium as gym
import numpy as np
from robustness import TERRAINS  # benchmarks/robustness.py, beside this script

import earthworm_gym  # noqa: F401  (registers the ids)
from earthworm_gym import RobotParams

EPISODE_STEPS = 300  # 30 s at the registered 0.1 s control period
REVERSE_AT = 0.1  # the stroke-complete rule reverses within this fraction of the stroke's end
#: benchmarks/robustness.py's floors (TERRAINS), at their strongest severities
FAMILIES = {
    "flat": None,
    "patches 0.9": TERRAINS["patches"][2](0.9),
    "stripes across 0.9": TERRAINS["stripes across"][2](0.9),
    "gap 0.2 m": TERRAINS["gap (width, m)"][2](0.2),
    "gap 0.3 m": TERRAINS["gap (width, m)"][2](0.3),
}


def stroke_rule(s: np.ndarray, command: np.ndarray, params: RobotParams) -> np.ndarray:
    """The per-segment stroke-complete rule: commands (K, n) in {-1, +1} (-1 contract) ->
    the next ones, given actuator lengths ``s`` (K, 2n) m: a contracting segment relaxes
    once both its actuators are within ``REVERSE_AT`` of the stroke of ``l_min``, a relaxing
    one contracts once both are within it of ``l_max``."""
    seg = s.reshape(len(s), -1, 2)
    lo = params.length_contracted + REVERSE_AT * params.stroke
    hi = params.length_relaxed - REVERSE_AT * params.stroke
    out = command.copy()
    out[(command < 0) & (seg.max(axis=2) <= lo)] = 1.0
    out[(command > 0) & (seg.min(axis=2) >= hi)] = -1.0
    return out


#: The float64 state compared, besides the observation, between a candidate and its replay.
CHECKED_STATE = ("body", "plan", "contact", "targets")


def episode_speed(env: Any, seed: int, actions: np.ndarray) -> float:
    """Speed (mm/s) of ``actions`` (T, 2n) played open loop from ``env``'s reset with
    ``seed``: the centre of mass along the goal / (T dt)."""
    env.reset(seed=seed)
    info: dict[str, Any] = {}
    for a in actions:
        *_, info = env.step(a)
    return 1e3 * info["forward_distance"] / (len(actions) * env.dt)


def square_wave_speed(env_id: str, seed: int, kwargs: dict[str, Any]) -> float:
    """Speed (mm/s) of the 0.8 s square wave (every actuator 4 steps contracted, 4 relaxed)."""
    env = gym.make(env_id, **kwargs).unwrapped
    wave = np.where(np.arange(EPISODE_STEPS) % 8 < 4, -1.0, 1.0).astype(np.float32)
    return episode_speed(env, seed, np.repeat(wave[:, None], env.action_space.shape[0], axis=1))


def oracle_actions(env_id: str, seed: int, kwargs: dict[str, Any], horizon: int,
                   average: int) -> tuple[float, np.ndarray]:
    """Speed (mm/s) of the oracle on episode ``seed`` of ``env_id`` (see the module), and
    the actions it played (EPISODE_STEPS, 2n)."""
    real = gym.make(env_id, **kwargs).unwrapped
    real.reset(seed=seed)
    params = real.robots.params
    n = params.n_segments
    patterns = np.array(list(itertools.product([-1.0, 1.0], repeat=n)))
    K = len(patterns)
    # no time limit on the candidates: their steps count on from the real robot's
    vec = gym.make_vec(env_id, num_envs=K, vectorization_mode="vector_entry_point",
                       max_episode_steps=10 ** 9, **kwargs).unwrapped
    vec.reset(seed=[seed] * K)
    info: dict[str, Any] = {}
    played = np.empty((EPISODE_STEPS, 2 * n), dtype=np.float32)
    for k in range(EPISODE_STEPS):
        check = copy.deepcopy(real)  # the independent replay of candidate k mod K
        state = real.get_state()
        for j in range(K):
            vec.set_state(j, state)
        command = patterns.copy()
        score = np.zeros(K)
        for j in range(horizon):
            if j > 0:
                command = stroke_rule(vec.robots.s, command, params)
            obs, *_, cinfo = vec.step(np.repeat(command, 2, axis=1).astype(np.float32))
            if j == 0:  # what each candidate's first step gave, to check its replays
                first = {"obs": obs.copy(), "forward_distance": cinfo["forward_distance"].copy(),
                         **{name: getattr(vec.robots, name).copy() for name in CHECKED_STATE}}
            if j >= horizon - average:
                score += cinfo["forward_distance"]
        other = k % K
        check_obs, *_, check_info = check.step(np.repeat(patterns[other], 2).astype(np.float32))
        _check_replay(first, other, check_obs, check_info, check.robots, "a deep copy of it")
        b = int(np.argmax(score))
        played[k] = np.repeat(patterns[b], 2)
        real_obs, *_, info = real.step(played[k])
        _check_replay(first, b, real_obs, info, real.robots, "the real robot")
    return 1e3 * info["forward_distance"] / (EPISODE_STEPS * real.dt), played


def _check_replay(first: dict[str, np.ndarray], row: int, obs: np.ndarray, info: dict,
                  robots: Any, what: str) -> None:
    """Raise unless ``robots`` (one robot) after its step equals candidate ``row`` after its
    first step, bit for bit: observation, forward distance and :data:`CHECKED_STATE`."""
    same = np.array_equal(obs, first["obs"][row]) and \
        info["forward_distance"] == first["forward_distance"][row] and \
        all(np.array_equal(getattr(robots, k)[0], first[k][row]) for k in CHECKED_STATE)
    if not same:
        raise RuntimeError(f"candidate {row} does not replay {what}: set_state misses part "
                           "of the state")


def replay_speed(env_id: str, seed: int, kwargs: dict[str, Any], actions: np.ndarray,
                 physics_dt_factor: float) -> float:
    """Speed (mm/s) of ``actions`` replayed open loop on episode ``seed`` with the physics
    step times ``physics_dt_factor``."""
    params = RobotParams.default()
    params = params.replace(physics_dt=params.physics_dt * physics_dt_factor)
    return episode_speed(gym.make(env_id, params=params, **kwargs).unwrapped, seed, actions)


def refine(env_id: str, seed: int, kwargs: dict[str, Any], actions: np.ndarray,
           iterations: int) -> float:
    """Speed (mm/s) after a (1+1) local search over the whole episode's action sequence,
    from ``actions`` (the oracle's): each candidate reverses the commands of 1 to 6 random
    segments (left = right) over 1 to 8 consecutive control steps, kept if faster. An
    estimate of how far the oracle is from the best sequence near its own."""
    env = gym.make(env_id, **kwargs).unwrapped
    n = env.robots.n_segments

    def speed(seq: np.ndarray) -> float:  # per-segment commands (T, n), left = right
        return episode_speed(env, seed, np.repeat(seq, 2, axis=1).astype(np.float32))

    rng = np.random.default_rng(0)
    best_seq = actions[:, ::2].astype(np.float64)
    best = speed(best_seq)
    for _ in range(iterations):
        cand = best_seq.copy()
        k, width = rng.integers(0, len(cand)), rng.integers(1, 9)
        cand[k:k + width, rng.integers(0, n, rng.integers(1, n + 1))] *= -1.0
        value = speed(cand)
        if value > best:
            best, best_seq = value, cand
    return best


def _seeds(text: str) -> list[int]:
    if text == "none":
        return []
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--floors", default="0-19", help="StraightTerrain-v0 reset seeds, A-B, or none")
    ap.add_argument("--families", action="store_true",
                    help="also the floor families of robustness.py (episode seeds 0-7)")
    ap.add_argument("--horizon", type=int, default=16, help="control steps simulated ahead")
    ap.add_argument("--average", type=int, default=8,
                    help="score: the mean progress over the horizon's last this many steps")
    ap.add_argument("--refine", type=int, default=0, metavar="N",
                    help="also search N candidates around each episode's oracle sequence")
    args = ap.parse_args()
    if args.refine < 0:
        raise SystemExit(f"--refine must be >= 0, got {args.refine}")
    if not 1 <= args.average <= args.horizon:
        raise SystemExit(f"--average must be in [1, --horizon = {args.horizon}], got {args.average}")
    cases = [("StraightTerrain-v0", "earthworm_gym/StraightTerrain-v0", s, {})
             for s in _seeds(args.floors)]
    if args.families:
        cases += [(name, "earthworm_gym/Straight-v0", s, {"terrain": spec})
                  for name, spec in FAMILIES.items() for s in (range(1) if spec is None else range(8))]
    print(f"horizon {args.horizon} steps, score averaged over the last {args.average}\n")
    print("| floors | seed | square wave (mm/s) | oracle (mm/s) | oracle / square wave | "
          "its actions at a quarter physics step (mm/s) | wall s |")
    print("|---|---|---|---|---|---|---|")
    by_family: dict[str, list[tuple[float, float]]] = {}
    for name, env_id, seed, kwargs in cases:
        t0 = time.perf_counter()
        sq = square_wave_speed(env_id, seed, kwargs)
        mpc, actions = oracle_actions(env_id, seed, kwargs, args.horizon, args.average)
        quarter = replay_speed(env_id, seed, kwargs, actions, 0.25)
        by_family.setdefault(name, []).append((sq, mpc, quarter))
        refined = ""
        if args.refine:
            best = refine(env_id, seed, kwargs, actions, args.refine)
            refined = f" (searched around it: {best:.2f}, {best / sq:.4f})"
        print(f"| {name} | {seed} | {sq:.2f} | {mpc:.2f}{refined} | {mpc / sq:.4f} | "
              f"{quarter:.2f} | {time.perf_counter() - t0:.0f} |", flush=True)
    print("\n| floors | episodes | square wave, mean | oracle, mean | ratio of means | "
          "episodes the oracle is faster | its actions at a quarter step, mean | episodes "
          "changing by more than 2 % |")
    print("|---|---|---|---|---|---|---|---|")
    for name, rows in by_family.items():
        sq, mpc, quarter = np.array(rows).T
        moved = int((np.abs(quarter / mpc - 1.0) > 0.02).sum())
        print(f"| {name} | {len(rows)} | {sq.mean():.2f} | {mpc.mean():.2f} | "
              f"{mpc.mean() / sq.mean():.4f} | {int((mpc > sq).sum())} | {quarter.mean():.2f} | "
              f"{moved} |")


if __name__ == "__main__":
    main()
