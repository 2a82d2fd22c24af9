"""The action kinds of the throughput benchmarks: one shared, seeded definition of each.

``benchmarks/bench_physics.py`` and ``benchmarks/bench_env.py`` take ``--actions KIND
[KIND ...]``; both draw every series here, before timing, in action units: the
environments' action space [-1, 1], -1 an actuator fully contracted, +1 relaxed
(``bench_physics.py`` maps the same series to actuator target lengths with the
environments' own mapping, :func:`earthworm_gym.physics.actuator.command_targets`).
A series is ``(steps, robots, dim)``: one action per control step (0.1 s) per robot.

* ``uniform``: U(-1, 1), independently every control step and dimension;
* ``gaussian``: clip(N(0, 1)) every step: what PPO's exploration plays around a zero mean
  with standard deviation 1;
* ``pink``: pink (1/f) noise, one sequence per robot and dimension, from
  :func:`earthworm_gym.integrations.colored_noise.powerlaw_noise` (beta = 1, the shipped
  Straight policy's exploration noise; unit standard deviation over the sequence, the
  longest correlation time the series' length), clipped;
* ``held``: a held posture with drift: a constant U(-1, 1) posture per robot plus a
  Gaussian random walk of :data:`HELD_DRIFT_STEP` action units (standard deviation) per
  control step, clipped to [-1, 1] step by step: what a deterministic policy early in
  training plays;
* ``policy``: the recorded deterministic actions of the shipped Straight policy
  (``earthworm_gym/pretrained/straight/``, loaded with its ``VecNormalize`` statistics by
  ``agents.evaluate.load_learned_policy``): one episode recorded closed loop before timing
  (:func:`record_policy_actions`), then replayed open loop, robot i starting
  :data:`POLICY_PHASE_STEP` i control steps into it (cyclically), so that robots differ.
  The replay is timed, not the policy: its network's cost is not in the figures.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np

from earthworm_gym import checks

#: The kinds ``--actions`` accepts, in the order the tables print them.
ACTION_KINDS = ("uniform", "gaussian", "pink", "held", "policy")

#: The kind every other is compared with (a ratio measured in the same run).
REFERENCE_KIND = "uniform"

#: Spectral exponent of the ``pink`` kind: 1/f noise (the shipped Straight policy was
#: trained with ``ppo.noise_beta: 1.0``).
PINK_BETA = 1.0

#: Standard deviation of the ``held`` kind's drift per control step, action units: slow
#: (a 30 s episode drifts about 0.17), as a deterministic policy early in training.
HELD_DRIFT_STEP = 0.01

#: The shipped policy the ``policy`` kind replays (an ``agents.tasks`` name).
POLICY_TASK = "straight"

#: Control steps recorded for the ``policy`` kind: one episode of
#: earthworm_gym/Straight-v0 (its registered ``max_episode_steps``, 30 s).
POLICY_STEPS = 300

#: Robot i replays the recorded episode from control step POLICY_PHASE_STEP * i on
#: (cyclically); bench_physics.py shifts its gait tables the same way. Identical robots
#: would let the branch predictor learn one robot's pattern from the others.
POLICY_PHASE_STEP = 7

#: The fewest steps a series can have (``powerlaw_noise`` needs 4).
MIN_STEPS = 4


def add_actions_argument(ap: argparse.ArgumentParser, extra_help: str = "") -> None:
    """Add ``--actions KIND [KIND ...]`` (default None: the script's behaviour without it)."""
    ap.add_argument("--actions", nargs="+", choices=ACTION_KINDS, default=None, metavar="KIND",
                    help=f"action kinds to compare, of {', '.join(ACTION_KINDS)} "
                         f"(several allowed; '{REFERENCE_KIND}' is always measured, the "
                         f"reference of the ratios): 'held' is a random constant posture "
                         f"plus a Gaussian random walk of {HELD_DRIFT_STEP:g} action units "
                         f"per control step; see benchmarks/action_kinds.py" + extra_help)


def resolve_kinds(kinds: Sequence[str]) -> list[str]:
    """The kinds to measure: ``kinds`` without repeats, :data:`REFERENCE_KIND` included,
    in :data:`ACTION_KINDS` order."""
    wanted = set(kinds) | {REFERENCE_KIND}
    return [k for k in ACTION_KINDS if k in wanted]


def record_policy_actions(seed: int = 0, steps: int = POLICY_STEPS) -> np.ndarray:
    """One episode's deterministic actions ``(T, dim)`` float64, T <= ``steps``, of the
    shipped :data:`POLICY_TASK` policy, closed loop on its training environment settings
    (one robot, reset with ``seed``), as ``agents.evaluate`` loads and runs it."""
    import gymnasium as gym

    import earthworm_gym  # noqa: F401  (registers the environments)
    from agents.evaluate import default_policy_path, load_learned_policy
    from agents.tasks import task_spec

    policy, env_kwargs, _ = load_learned_policy(POLICY_TASK, default_policy_path(POLICY_TASK),
                                                log=lambda *a: None)
    env = gym.make_vec(task_spec(POLICY_TASK).env_id, num_envs=1,
                       vectorization_mode="vector_entry_point", **env_kwargs)
    obs, _ = env.reset(seed=seed)
    taken = []
    for t in range(steps):
        action, _ = policy.predict(obs, None, np.array([t == 0]), deterministic=True)
        taken.append(np.asarray(action[0], dtype=np.float64))
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated[0] or truncated[0]:
            break
    env.close()
    return np.clip(np.array(taken), -1.0, 1.0)


def action_series(kind: str, steps: int, robots: int, dim: int, seed: int,
                  recorded: np.ndarray | None = None) -> np.ndarray:
    """``(steps, robots, dim)`` float64 actions in [-1, 1] of ``kind`` (module docstring).

    ``seed`` seeds the draw (each call its own generator: the same arguments give the
    same series); ``recorded`` is the ``policy`` kind's episode ``(T, dim)``
    (:func:`record_policy_actions`), required for it and ignored otherwise.
    Raises ``ValueError`` for an unknown kind, ``steps < MIN_STEPS``, ``robots < 1``,
    ``dim < 1``, or a missing or mis-shaped ``recorded``.
    """
    checks.one_of("action kind", kind, ACTION_KINDS)
    if steps < MIN_STEPS or robots < 1 or dim < 1:
        raise ValueError(f"need steps >= {MIN_STEPS}, robots >= 1 and dim >= 1, got "
                         f"{steps}, {robots}, {dim}")
    rng = np.random.default_rng(seed)
    shape = (steps, robots, dim)
    if kind == "uniform":
        return rng.uniform(-1.0, 1.0, shape)
    if kind == "gaussian":
        return np.clip(rng.standard_normal(shape), -1.0, 1.0)
    if kind == "pink":
        from earthworm_gym.integrations.colored_noise import powerlaw_noise

        x = powerlaw_noise(PINK_BETA, robots * dim, steps, rng)  # (robots * dim, steps)
        return np.clip(np.ascontiguousarray(x.reshape(robots, dim, steps).transpose(2, 0, 1)),
                       -1.0, 1.0)
    if kind == "held":
        out = np.empty(shape)
        out[0] = rng.uniform(-1.0, 1.0, (robots, dim))
        drift = HELD_DRIFT_STEP * rng.standard_normal(shape)
        for t in range(1, steps):
            out[t] = np.clip(out[t - 1] + drift[t], -1.0, 1.0)
        return out
    # policy
    if recorded is None or recorded.ndim != 2 or recorded.shape[1] != dim or len(recorded) < 1:
        raise ValueError(f"the 'policy' kind needs the recorded episode (T, {dim}), got "
                         f"{None if recorded is None else recorded.shape}")
    rows = (np.arange(steps)[:, None] + POLICY_PHASE_STEP * np.arange(robots)[None, :]) \
        % len(recorded)
    return np.ascontiguousarray(recorded[rows])
