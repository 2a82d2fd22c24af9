"""Checks shared by the test modules (importable as ``helpers``: pytest puts this folder,
which has no ``__init__.py``, on ``sys.path`` in its default ``prepend`` import mode)."""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np


def reset_alongside(vec: gym.vector.VectorEnv, singles: Sequence[gym.Env],
                    seed: int) -> list[dict]:
    """Reset ``vec`` with ``seed`` and single env i with ``seed + i``, asserting that they
    agree: observations, and every info key with its ``_key`` mask. Returns the single
    envs' reset infos."""
    obs, infos = vec.reset(seed=seed)
    out = []
    for i, env in enumerate(singles):
        o, info = env.reset(seed=seed + i)
        assert np.array_equal(obs[i], o)
        for key, value in info.items():
            assert infos[key][i] == value and infos[f"_{key}"][i], key
        out.append(info)
    return out


def step_alongside(vec: gym.vector.VectorEnv, singles: Sequence[gym.Env], limit: int,
                   steps: int) -> dict[str, int]:
    """Step the vector env ``vec`` (``AutoresetMode.SAME_STEP``, episodes cut at
    ``limit`` steps) and ``singles`` (one single env per robot, reset as ``vec`` was) with
    the same random actions (uniform in [-1.1, 1.1], generator seed 0) for ``steps``
    steps, asserting that they agree step for step: rewards, terminations, truncations,
    the final observations and infos of ended episodes (each single env then reset),
    observations and infos (with their ``_key`` masks).

    Returns
    -------
    dict
        Episodes ended by ``terminated`` and by ``truncated`` (over all robots).
    """
    elapsed = np.zeros(len(singles), dtype=int)
    rng = np.random.default_rng(0)
    ends = {"terminated": 0, "truncated": 0}
    for _ in range(steps):
        actions = rng.uniform(-1.1, 1.1, vec.action_space.shape)
        obs, rewards, terminated, truncated, infos = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, te, tr, info = env.step(actions[i])
            elapsed[i] += 1
            tr = tr or elapsed[i] >= limit
            assert rewards[i] == r and terminated[i] == te and truncated[i] == tr
            if te or tr:
                ends["terminated" if te else "truncated"] += 1
                assert infos["_final_obs"][i] and np.array_equal(infos["final_obs"][i], o)
                for key, value in info.items():
                    assert infos["final_info"][key][i] == value, key
                o, info = env.reset()
                elapsed[i] = 0
            elif "_final_obs" in infos:
                assert not infos["_final_obs"][i] and infos["final_obs"][i] is None
            assert np.array_equal(obs[i], o)
            for key, value in info.items():
                assert infos[key][i] == value and infos[f"_{key}"][i], key
    return ends
