"""What could feedback gain with a failing actuator? A model-predictive oracle on the held-out faults.

    python benchmarks/fault_oracle.py [--faults 0-35] [--seed 0] [--horizon 16] [--average 8]
        [--lateral-weight 0.5] [--out DIR]

Issue 23 item 5 asks learned control to reach 1.2 times the best open-loop gait's speed
along the goal line on the 36 held-out faults of ``agents.evaluate.faults`` (each actuator
in turn stuck relaxed, stuck contracted and at half speed), with the lateral drift under
5 %. The fastest of the fifteen policies evaluated there first (five baselines, ten learned
seeds), taken fault by fault, reaches 1.126 times. This script asks how much an oracle
reaches, one that knows the fault, the state and the model: at each control step (0.1 s)
it simulates, from the robot's true state, candidate first actions, each continued by the
per-actuator stroke-complete rule (an actuator reverses when it is within 10 % of the end
of its stroke; a stuck one never does), ``--horizon`` steps ahead, and plays the first
action of the candidate that scores best. The candidates, full-stroke commands (+1 relax,
-1 contract):

* the rule's own next command, and it with any one or two actuators reversed (1 + 2n +
  n(2n - 1): 79 for six segments): one-sided corrections, the steering a fault needs;
* every per-segment pattern with left = right (2^n: 64): the terrain oracle's set
  (``terrain_oracle.py``).

Score, over the horizon's last ``--average`` steps: the mean distance of the centre of mass
along the goal line, minus ``--lateral-weight`` times the |offset| it is headed for, the mean
lateral offset plus ``--lookahead-bl`` body lengths times the sine of the mean heading error
(head heading minus goal direction; pure pursuit of the line, as the heading-feedback
baseline steers). With weight 0 it races along the line and veers (the drift bar is 5 %);
scoring the present offset alone instead of where the heading leads still let it veer (20 %
drift on ``a3 stuck 1`` at weight 0.5). Being greedy over a short horizon it is a lower
bound on what feedback with full knowledge gains, not the optimum; it reads the simulator,
so no policy could match it by observation alone.

The candidates run as one native vector environment, each given the real robot's state at
every step; as in ``terrain_oracle.py``, the played candidate must equal the real robot
after its step bit for bit, and another candidate (in turn) a deep copy of the real
environment, or the script stops. Each fault runs one 30 s episode seeded ``--seed``
(``agents.evaluate.faults``'s first episode: the same start heading), beside the 0.8 s
square wave open loop and the heading-feedback baseline on the same episode; the oracle's
actions are also replayed open loop at a quarter of the physics step.
"""

from __future__ import annotations

import argparse
import copy
import itertools
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from terrain_oracle import (  # beside this script
    CHECKED_STATE,
    REVERSE_AT,
    _check_replay,
    _seeds,
    replay_speed,
)

import earthworm_gym  # noqa: F401  (registers the ids)
from agents.evaluate.faults import EPISODE_STEPS, _policies, fault_kwargs, fault_metrics
from earthworm_gym import RobotParams
from earthworm_gym.faults import ActuatorFault, held_out_faults

ENV_ID = "earthworm_gym/StraightFault-v0"


def actuator_rule(s: np.ndarray, command: np.ndarray, params: RobotParams) -> np.ndarray:
    """The per-actuator stroke-complete rule: commands (K, 2n) in {-1, +1} (-1 contract) ->
    the next ones, given actuator lengths ``s`` (K, 2n) m: a contracting actuator relaxes once
    it is within ``REVERSE_AT`` of the stroke of ``l_min``, a relaxing one contracts once
    within it of ``l_max``; a stuck actuator keeps its command."""
    lo = params.length_contracted + REVERSE_AT * params.stroke
    hi = params.length_relaxed - REVERSE_AT * params.stroke
    out = command.copy()
    out[(command < 0) & (s <= lo)] = 1.0
    out[(command > 0) & (s >= hi)] = -1.0
    return out


def candidates(rule_next: np.ndarray, n: int) -> np.ndarray:
    """The candidate first actions (K, 2n) of the module's list, the rule's own next command
    first. Duplicates are kept (a symmetric command is also a per-segment pattern), so that
    K is the same at every step."""
    rows = [rule_next]
    for k in range(1, 3):
        for flip in itertools.combinations(range(2 * n), k):
            row = rule_next.copy()
            row[list(flip)] *= -1.0
            rows.append(row)
    rows += [np.repeat(p, 2) for p in itertools.product([-1.0, 1.0], repeat=n)]
    return np.array(rows)


class FaultTeacher:
    """The oracle's choice from a robot's state (see the module): ``choose`` simulates every
    candidate from ``real``'s state and returns the candidates, the best one's index and
    what each gave after its first step (for the replay checks)."""

    def __init__(self, kwargs: dict[str, Any], n: int, horizon: int = 16, average: int = 8,
                 lateral_weight: float = 0.5, lookahead: float = 1.2) -> None:
        self.horizon, self.average = horizon, average
        self.lateral_weight, self.lookahead = lateral_weight, lookahead
        self.K = len(candidates(-np.ones(2 * n), n))
        # no time limit on the candidates: their steps count on from the real robot's
        self.vec = gym.make_vec(ENV_ID, num_envs=self.K, vectorization_mode="vector_entry_point",
                                max_episode_steps=10 ** 9, **kwargs).unwrapped
        self.vec.reset(seed=[0] * self.K)

    def close(self) -> None:
        self.vec.close()

    def choose(self, real: Any, command: np.ndarray | None
               ) -> tuple[np.ndarray, int, dict[str, np.ndarray]]:
        """``command``: the last action played (2n,), None at the episode's start (the
        square wave's first stroke, contract, is then the rule's next command)."""
        vec, params = self.vec, real.robots.params
        n = params.n_segments
        rule_next = -np.ones(2 * n) if command is None else \
            actuator_rule(real.robots.s[:1], command[None], params)[0]
        first_actions = candidates(rule_next, n)
        state = real.get_state()
        for j in range(self.K):
            vec.set_state(j, state)
        cmd = first_actions.copy()
        along, offset, heading = np.zeros(self.K), np.zeros(self.K), np.zeros(self.K)
        for j in range(self.horizon):
            if j > 0:
                cmd = actuator_rule(vec.robots.s, cmd, params)
            obs, *_, cinfo = vec.step(cmd.astype(np.float32))
            if j == 0:
                first = {"obs": obs.copy(), "forward_distance": cinfo["forward_distance"].copy(),
                         **{name: getattr(vec.robots, name).copy() for name in CHECKED_STATE}}
            if j >= self.horizon - self.average:
                along += cinfo["forward_distance"]
                offset += cinfo["lateral_offset"]
                heading += np.angle(np.exp(1j * (cinfo["head_heading"] - cinfo["goal_direction"])))
        # the offset pursued: where the averaged heading leads, ``lookahead`` further on
        aim = offset / self.average + self.lookahead * np.sin(heading / self.average)
        score = along / self.average - self.lateral_weight * np.abs(aim)
        return first_actions, int(np.argmax(score)), first


def oracle_episode(fault: ActuatorFault | None, seed: int, horizon: int, average: int,
                   lateral_weight: float, lookahead: float) -> dict[str, Any]:
    """The oracle's 30 s episode on ``fault``: speed along the line (mm/s), drift (%), and
    its actions (EPISODE_STEPS, 2n)."""
    kwargs = fault_kwargs(fault)
    real = gym.make(ENV_ID, **kwargs).unwrapped
    real.reset(seed=seed)
    teacher = FaultTeacher(kwargs, real.robots.params.n_segments, horizon, average,
                           lateral_weight, lookahead)
    played = np.empty((EPISODE_STEPS, real.action_space.shape[0]), dtype=np.float32)
    info: dict[str, Any] = {}
    command = None
    for k in range(EPISODE_STEPS):
        check = copy.deepcopy(real)  # the independent replay of candidate k mod K
        first_actions, b, first = teacher.choose(real, command)
        other = k % teacher.K
        check_obs, *_, check_info = check.step(first_actions[other].astype(np.float32))
        _check_replay(first, other, check_obs, check_info, check.robots, "a deep copy of it")
        command = first_actions[b]
        played[k] = command
        real_obs, *_, info = real.step(played[k])
        _check_replay(first, b, real_obs, info, real.robots, "the real robot")
    teacher.close()
    distance = info["forward_distance"]
    return {"speed_mm_s": 1e3 * distance / (EPISODE_STEPS * real.dt),
            "lateral_drift_pct": 100.0 * abs(info["lateral_offset"]) / distance,
            "actions": played}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--faults", default="0-35",
                    help="indices into held_out_faults (0-35), A-B; 'sound' for the sound robot")
    ap.add_argument("--seed", type=int, default=0, help="the episode's reset seed")
    ap.add_argument("--horizon", type=int, default=16, help="control steps simulated ahead")
    ap.add_argument("--average", type=int, default=8,
                    help="score: averaged over the horizon's last this many steps")
    ap.add_argument("--lateral-weight", type=float, default=0.5,
                    help="score: distance along the line minus this times the |offset| headed for")
    ap.add_argument("--lookahead-bl", type=float, default=2.0,
                    help="score: the offset pursued this many body lengths ahead")
    ap.add_argument("--out", type=Path, default=None, help="write fault_oracle.json here")
    args = ap.parse_args()
    if not 1 <= args.average <= args.horizon:
        raise SystemExit(f"--average must be in [1, --horizon = {args.horizon}], got {args.average}")
    if not args.lookahead_bl >= 0.0:
        raise SystemExit(f"--lookahead-bl must be >= 0, got {args.lookahead_bl}")
    if not args.lateral_weight >= 0.0:
        raise SystemExit(f"--lateral-weight must be >= 0, got {args.lateral_weight}")
    faults = held_out_faults(RobotParams.default().n_segments)
    chosen: list[ActuatorFault | None] = [None] if args.faults == "sound" else \
        [faults[i] for i in _seeds(args.faults)]
    baselines = _policies({}, RobotParams.default())
    print(f"horizon {args.horizon} steps, score over the last {args.average}, lateral weight "
          f"{args.lateral_weight:g}, look-ahead {args.lookahead_bl:g} BL, episode seed {args.seed}\n")
    print("| fault | square wave (mm/s) | heading feedback (mm/s) | oracle (mm/s) | oracle drift (%) "
          "| oracle / square wave | its actions at a quarter step (mm/s) | wall s |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    for fault in chosen:
        t0 = time.perf_counter()
        base = {name: fault_metrics(baselines[name][0], fault_kwargs(fault), 1, args.seed)
                for name in ("cmaes", "heading_feedback")}
        result = oracle_episode(fault, args.seed, args.horizon, args.average, args.lateral_weight,
                                args.lookahead_bl * RobotParams.default().body_length)
        quarter = replay_speed(ENV_ID, args.seed, fault_kwargs(fault), result["actions"], 0.25)
        sq, fb = base["cmaes"]["speed_mm_s"][0], base["heading_feedback"]["speed_mm_s"][0]
        rows.append({"fault": "sound" if fault is None else fault.label, "square_wave": sq,
                     "heading_feedback": fb, "oracle": result["speed_mm_s"],
                     "oracle_drift_pct": result["lateral_drift_pct"], "quarter_step": quarter})
        print(f"| {rows[-1]['fault']} | {sq:.2f} | {fb:.2f} | {result['speed_mm_s']:.2f} | "
              f"{result['lateral_drift_pct']:.2f} | {result['speed_mm_s'] / sq:.4f} | "
              f"{quarter:.2f} | {time.perf_counter() - t0:.0f} |", flush=True)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        path = args.out / "fault_oracle.json"
        path.write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()},
                                    "rows": rows}, indent=1))
        print(f"\nwrote {path}")
    sq, fb, mpc = (np.array([r[k] for r in rows]) for k in ("square_wave", "heading_feedback", "oracle"))
    print(f"\nmeans over {len(rows)} faults: square wave {sq.mean():.2f}, heading feedback "
          f"{fb.mean():.2f}, oracle {mpc.mean():.2f} mm/s ({mpc.mean() / sq.mean():.4f} of the "
          f"square wave, {mpc.mean() / fb.mean():.4f} of the feedback); oracle drift >= 5 % on "
          f"{sum(r['oracle_drift_pct'] >= 5.0 for r in rows)} faults")


if __name__ == "__main__":
    main()
