"""What the mirror-symmetric policy costs: PPO's network work per training step, plain
against mirror-symmetric, in the same run.

``ppo.mirror_symmetric`` (:mod:`earthworm_gym.integrations.mirror`) evaluates the actor
and the critic on every observation and on its mirror image, so the network's share of a
training step doubles while the physics' does not. This times, on one torch thread, the two
things a training step spends on the network, for Command-v0's observation (41 columns),
its 12 actions and the shipped config's sizes (``configs/ppo_command.yaml``):

* the rollout: one ``policy(obs)`` call (actions, values, log-probabilities) for 64 robots;
* the update: ``evaluate_actions`` and a backward pass on a 2048-step minibatch (PPO does
  ``n_epochs * n_steps * num_envs / batch_size`` = 40 of them per 8192-step rollout).

and prints milliseconds per call and per 8192 training steps for both policies, with the
ratio. The physics of those 8192 steps is timed too (the native vector env, 64 robots, 128
steps of the pink-noise actions), so the whole step's expected slowdown is printed.

    python benchmarks/mirror_policy.py [--repeats 20]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

import earthworm_gym  # noqa: F401
from earthworm_gym.integrations.colored_noise import ColoredNoisePolicy, powerlaw_noise
from earthworm_gym.integrations.mirror import MirrorSymmetricPolicy

N_ENVS, N_STEPS, BATCH, EPOCHS = 64, 128, 2048, 10
KWARGS = {"dt": 0.1, "gait_clock_period": 0.8}


def _policies(env: gym.Env) -> dict[str, ColoredNoisePolicy]:
    robots = env.unwrapped.robots
    perm, sign = robots.observation_mirror()
    common = dict(net_arch=[64, 64], activation_fn=torch.nn.Tanh, log_std_init=-0.5,
                  noise_beta=1.0, noise_steps=1000)
    lr = lambda _: 3e-4  # noqa: E731
    return {"plain": ColoredNoisePolicy(env.observation_space, env.action_space, lr, **common),
            "mirror": MirrorSymmetricPolicy(env.observation_space, env.action_space, lr,
                                            obs_mirror_perm=perm.tolist(),
                                            obs_mirror_sign=sign.tolist(),
                                            action_mirror_perm=robots.action_mirror().tolist(),
                                            **common)}


def _best_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats {args.repeats}: must be >= 1")
    torch.set_num_threads(1)
    env = gym.make("earthworm_gym/Command-v0", **KWARGS)
    rng = np.random.default_rng(0)
    obs_roll = torch.as_tensor(rng.normal(size=(N_ENVS, 41)), dtype=torch.float32)
    obs_batch = torch.as_tensor(rng.normal(size=(BATCH, 41)), dtype=torch.float32)
    act_batch = torch.as_tensor(rng.uniform(-1, 1, size=(BATCH, 12)), dtype=torch.float32)
    updates = EPOCHS * N_STEPS * N_ENVS // BATCH
    per_rollout = {}
    for name, policy in _policies(env).items():
        def rollout(policy: ColoredNoisePolicy = policy) -> None:
            with torch.no_grad():
                policy(obs_roll)

        def update(policy: ColoredNoisePolicy = policy) -> None:
            values, log_prob, _ = policy.evaluate_actions(obs_batch, act_batch)
            (values.mean() + log_prob.mean()).backward()
            policy.optimizer.step()
            policy.optimizer.zero_grad()

        r, u = _best_ms(rollout, args.repeats), _best_ms(update, args.repeats)
        per_rollout[name] = N_STEPS * r + updates * u
        print(f"{name:6s}: rollout call {r:.3f} ms, update minibatch {u:.2f} ms; per 8192 steps "
              f"{per_rollout[name]:.0f} ms of network")

    venv = gym.make_vec("earthworm_gym/Command-v0", num_envs=N_ENVS,
                        vectorization_mode="vector_entry_point", **KWARGS)  # the native batch
    venv.reset(seed=0)
    actions = np.clip(powerlaw_noise(1.0, N_ENVS * 12, N_STEPS, rng), -1, 1)
    actions = actions.reshape(N_ENVS, 12, N_STEPS).transpose(2, 0, 1).astype(np.float32)

    def physics() -> None:
        for t in range(N_STEPS):
            venv.step(actions[t])

    p = _best_ms(physics, max(1, args.repeats // 5))
    print(f"physics: {p:.0f} ms per 8192 steps (64 robots x 128 steps)")
    plain, mirror = p + per_rollout["plain"], p + per_rollout["mirror"]
    print(f"network ratio mirror / plain: {per_rollout['mirror'] / per_rollout['plain']:.2f}; "
          f"whole training step (physics + network, no evaluations): {mirror / plain:.2f}")


if __name__ == "__main__":
    main()
