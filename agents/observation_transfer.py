"""Start a policy on a wider observation from one trained on a narrower one.

A run initialised from another (``train.init_from``) whose environment observes more
columns (an option that adds sensors: ``gait_clock_period``, Command-v0's
``error_integral_time``) cannot load the source's network as it is. Here the new network
takes the source's weights with every column matched by name, and zero weights on the
columns the source did not see, so that it starts as the source policy: the same actions
and values on every observation, whatever the new columns hold (a function-preserving
widening, as in Net2Net, Chen et al., ICLR 2016). The observation statistics of the
columns the source saw are carried over; those of the new columns are measured on the
source policy's own steps (:func:`calibrate_new_columns`): carried-over counts of millions
of steps would otherwise hold them at a placeholder for the whole run.

Used by :mod:`agents.train`; the functions work on plain SB3 objects.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["calibrate_new_columns", "column_map", "widen_normalization", "widen_policy"]


def column_map(old_names: Sequence[str], new_names: Sequence[str]) -> np.ndarray:
    """Index in ``new_names`` of each of ``old_names`` (int64, in the old order).

    Raises ``ValueError`` naming the source's columns the new observation lacks, or
    repeated names."""
    old, new = list(old_names), list(new_names)
    for label, names in (("source", old), ("new", new)):
        if len(set(names)) != len(names):
            raise ValueError(f"the {label} observation repeats column names: {names}")
    missing = [c for c in old if c not in new]
    if missing:
        raise ValueError(f"the new observation lacks the source's columns {missing}: a "
                         "policy can only be widened to more columns")
    return np.array([new.index(c) for c in old], dtype=np.int64)


def widen_policy(source: Any, target: Any, columns: np.ndarray) -> None:
    """Copy the weights of SB3 model ``source`` into ``target`` (the same architecture on
    a wider observation): tensors of equal shape as they are; every weight matrix that
    reads the observation (input width: the source's observation size, the target's)
    with the source's columns at ``columns`` and zeros elsewhere.

    Raises ``ValueError`` if a tensor is missing or differs in any other way."""
    import torch

    n_old = int(source.observation_space.shape[0])
    n_new = int(target.observation_space.shape[0])
    if len(columns) != n_old:
        raise ValueError(f"columns: {len(columns)} entries for a source observation of {n_old}")
    src = source.policy.state_dict()
    dst = target.policy.state_dict()
    if set(src) != set(dst):
        raise ValueError(f"the networks differ: {sorted(set(src) ^ set(dst))}")
    out = {}
    for key, value in src.items():
        shape = dst[key].shape
        if value.shape == shape:
            out[key] = value.clone()
        elif (value.dim() == 2 and value.shape[1] == n_old and shape[1] == n_new
              and value.shape[0] == shape[0]):
            wide = torch.zeros(shape, dtype=value.dtype)
            wide[:, torch.as_tensor(columns)] = value
            out[key] = wide
        else:
            raise ValueError(f"{key}: source {tuple(value.shape)}, target {tuple(shape)}")
    target.policy.load_state_dict(out)


def widen_normalization(source: Any, target: Any, columns: np.ndarray) -> None:
    """Carry ``VecNormalize`` statistics from ``source`` to ``target`` (a wider
    observation): the observation mean and variance of the source's columns at
    ``columns``, 0 and 1 on the others, the count and the return statistics as they are."""
    if source.norm_obs:
        mean = np.zeros(target.obs_rms.mean.shape)
        var = np.ones(target.obs_rms.var.shape)
        mean[columns] = source.obs_rms.mean
        var[columns] = source.obs_rms.var
        target.obs_rms.mean, target.obs_rms.var = mean, var
        target.obs_rms.count = source.obs_rms.count
    target.ret_rms = source.ret_rms


def calibrate_new_columns(env: Any, model: Any, columns: np.ndarray, steps: int) -> None:
    """Set the observation mean and variance of the columns not in ``columns`` from
    ``steps`` steps of ``model`` (deterministic actions) on the vector environment under
    ``env`` (a ``VecNormalize``, whose statistics are not updated otherwise): the new
    sensors' scale on the policy's own motion. Steps ``env.venv`` (its episodes go on)."""
    if not env.norm_obs:
        return
    if steps < 1:
        raise ValueError(f"steps = {steps!r}: must be >= 1")
    new = np.setdiff1d(np.arange(env.obs_rms.mean.shape[0]), columns)
    if not len(new):
        return
    venv = env.venv
    obs = venv.reset()
    seen = []
    for _ in range(steps):
        seen.append(obs[:, new].astype(np.float64))
        action, _ = model.predict(env.normalize_obs(obs), deterministic=True)
        obs, _, _, _ = venv.step(action)
    x = np.concatenate(seen)
    env.obs_rms.mean[new] = x.mean(axis=0)
    env.obs_rms.var[new] = np.maximum(x.var(axis=0), 1e-8)
