"""Stable-Baselines3 adapter for native Gymnasium vector environments.

Stable-Baselines3 (SB3) cannot take a :class:`gymnasium.vector.VectorEnv` directly: it wants
its own :class:`~stable_baselines3.common.vec_env.VecEnv` API (4-tuple steps, per-env spaces,
a list of per-env info dicts, ``terminal_observation`` / ``TimeLimit.truncated`` info keys).
:class:`SB3VecEnvAdapter` makes that translation for vector envs that autoreset in the *same*
step (``metadata["autoreset_mode"] == AutoresetMode.SAME_STEP``), which is the semantics SB3's
own ``DummyVecEnv`` / ``SubprocVecEnv`` have. Over Gymnasium's ``SyncVectorEnv`` of ``n``
copies of an env it reproduces ``DummyVecEnv`` of the same ``n`` envs bit for bit (same seeds,
same actions -> same observations, rewards, dones and terminal observations).

Usage::

    env = VecMonitor(make_sb3_vec_env("earthworm_gym/Straight-v0", 64, seed=0))
    PPO("MlpPolicy", env).learn(100_000)   # VecMonitor gives PPO its ``info["episode"]``

:func:`make_sb3_vec_env` builds the native vector environment in the SAME_STEP mode the
adapter needs (the environments' default is Gymnasium's NEXT_STEP).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator, Sequence
from copy import deepcopy
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

__all__ = ["SB3VecEnvAdapter", "make_sb3_vec_env"]

# Keys of a SAME_STEP vector info dict that describe the episodes which ended in this step.
_FINAL_KEYS = frozenset({"final_obs", "_final_obs", "final_info", "_final_info"})
# Keys that Gymnasium's *vector* wrappers write at the top level of the info dict (not in
# ``final_info``) for the sub-envs whose episode just ended, e.g.
# ``gymnasium.wrappers.vector.RecordEpisodeStatistics``. For a done env they belong to the
# step (episode) info, not to the reset info.
_TOP_LEVEL_EPISODE_KEYS = ("episode",)

_MISSING = object()


class SB3VecEnvAdapter(VecEnv):
    """Present a SAME_STEP-autoresetting Gymnasium ``VectorEnv`` as an SB3 ``VecEnv``.

    :param venv: a :class:`gymnasium.vector.VectorEnv` (or vector wrapper) whose
        ``metadata["autoreset_mode"]`` is ``AutoresetMode.SAME_STEP``: when a sub-env
        terminates or truncates, ``step`` returns the first observation of its next episode,
        with the last one in ``infos["final_obs"][i]`` (masked by ``infos["_final_obs"]``) and
        the last step's info in ``infos["final_info"]`` (masked by ``infos["_final_info"]``).
    :raises ValueError: if the autoreset mode is missing or is ``NEXT_STEP`` / ``DISABLED``.

    Spaces: ``observation_space`` / ``action_space`` are the vector env's
    ``single_observation_space`` / ``single_action_space`` (SB3 wants the per-env spaces).

    Shapes (``n = num_envs``, ``obs_shape = single_observation_space.shape``):

    * ``reset() -> obs``: ``(n, *obs_shape)`` array (dict / tuple of such arrays for Dict /
      Tuple spaces). The per-env reset infos go to ``self.reset_infos`` (list of ``n`` dicts).
      Seeds stored by :meth:`seed` and options stored by :meth:`set_options` are used by this
      reset only, then cleared (as in SB3's ``DummyVecEnv``). Equal options for all envs take
      one ``venv.reset(seed=seeds, options=...)``; differing per-env options need a vector env
      that supports Gymnasium's partial reset (``options["reset_mask"]``, as ``SyncVectorEnv``
      does): all envs are reset with the most common options, then the others are reset again
      with theirs (unseeded envs thus draw one extra reset from their RNG).
    * ``step_async(actions)``: ``actions`` is ``(n, *action_shape)`` (``(n,)`` for Discrete).
    * ``step_wait() -> (obs, rewards, dones, infos)``: ``obs`` as for ``reset`` (for a done env
      it is already the first observation of the next episode); ``rewards`` ``(n,) float32``;
      ``dones`` ``(n,) bool`` = ``terminated | truncated``; ``infos`` a list of ``n`` dicts.

    Info contract (``infos[i]``), mirroring ``DummyVecEnv``:

    * Gymnasium's batched dict-of-arrays infos (each ``key`` paired with a boolean mask
      ``_key``) are split per env: ``infos[i]`` holds only the keys whose mask is true for
      env ``i``; nested dicts are split recursively. A key without a mask is kept for every
      env, indexed if it is an array / list / tuple of length ``n``. Numpy scalars become
      Python scalars (``.item()``); array entries are copied.
    * Not done: ``infos[i]`` is env ``i``'s step info.
    * Done: ``infos[i]`` is env ``i``'s ``final_info`` (the info of the episode's last step:
      ``is_success``, last reward terms, ...), plus the top-level ``"episode"`` statistics of a
      Gymnasium vector ``RecordEpisodeStatistics`` wrapper if present;
      ``infos[i]["terminal_observation"]`` is the episode's last observation
      (``infos["final_obs"][i]``); the top-level (reset) info of env ``i`` goes to
      ``self.reset_infos[i]``.
    * Always: ``infos[i]["TimeLimit.truncated"] = truncated[i] and not terminated[i]``, so that
      on-policy algorithms bootstrap truncated episodes from ``terminal_observation``.

    Attribute / method access (:meth:`get_attr`, :meth:`set_attr`, :meth:`env_method`) looks
    first at the vector env and the vector wrappers around it (outermost first); an array /
    list / tuple of length ``n`` found there is per-env and is indexed, anything else is the
    same for every env. If no level has the name, the sub-envs are reached through the
    ``get_attr`` / ``set_attr`` / ``call`` helpers of Gymnasium's ``SyncVectorEnv`` /
    ``AsyncVectorEnv`` (``call`` runs on every sub-env; ``indices`` selects the results).
    """

    def __init__(self, venv: VectorEnv) -> None:
        metadata = getattr(venv, "metadata", None)
        mode = metadata.get("autoreset_mode", _MISSING) if isinstance(metadata, dict) else _MISSING
        if mode is _MISSING:
            raise ValueError(
                f"SB3VecEnvAdapter requires a vector env with metadata['autoreset_mode'] = "
                f"AutoresetMode.SAME_STEP, but {venv!r} has no 'autoreset_mode' in its metadata."
            )
        try:
            mode_enum = mode if isinstance(mode, AutoresetMode) else AutoresetMode(mode)
        except ValueError:
            mode_enum = None
        if mode_enum is not AutoresetMode.SAME_STEP:
            raise ValueError(
                f"SB3VecEnvAdapter requires autoreset_mode AutoresetMode.SAME_STEP (the "
                f"autoreset semantics of SB3's VecEnv), but {venv!r} has autoreset_mode "
                f"{mode!r}. Build the vector env with autoreset_mode=AutoresetMode.SAME_STEP."
            )
        for name in ("num_envs", "single_observation_space", "single_action_space"):
            if not hasattr(venv, name):
                raise ValueError(f"SB3VecEnvAdapter: the vector env {venv!r} has no {name!r}.")

        self.venv = venv
        self.actions: Any = None
        # Calls get_attr("render_mode") and sets render_mode, reset_infos, _seeds, _options.
        super().__init__(
            int(venv.num_envs), venv.single_observation_space, venv.single_action_space
        )
        sb3_render_modes = self.metadata["render_modes"]
        self.metadata = dict(metadata)
        self.metadata.setdefault("render_modes", sb3_render_modes)

    # ------------------------------------------------------------------ reset / step
    def reset(self) -> VecEnvObs:
        """Reset every sub-env (with the stored seeds / options) and return ``(n, ...)`` obs."""
        n = self.num_envs
        seeds = list(self._seeds)
        seed_arg = seeds if any(s is not None for s in seeds) else None
        groups = _group_options(self._options)
        if len(groups) == 1:
            opts = groups[0][0]
            obs, infos = self.venv.reset(seed=seed_arg, options=deepcopy(opts) or None)
            self.reset_infos = _unbatch_infos(infos, n)
        else:
            # Per-env options differ: reset all envs with the options of the largest group
            # (a partial reset needs every env reset once), then re-reset the other groups
            # with their options through Gymnasium's ``options["reset_mask"]``. Re-seeding
            # makes the seeded result identical to resetting each env once.
            groups.sort(key=lambda g: -int(g[1].sum()))
            obs, infos = self.venv.reset(seed=seed_arg, options=deepcopy(groups[0][0]) or None)
            self.reset_infos = _unbatch_infos(infos, n)
            for opts, mask in groups[1:]:
                group_obs, infos = self.venv.reset(
                    seed=seed_arg, options={**deepcopy(opts), "reset_mask": mask}
                )
                obs = _merge_obs(obs, group_obs, mask)
                group_infos = _unbatch_infos(infos, n)
                for i in np.flatnonzero(mask).tolist():
                    self.reset_infos[i] = group_infos[i]
        # Seeds and options are only used once.
        self._reset_seeds()
        self._reset_options()
        return _copy_obs(obs)

    def step_async(self, actions: np.ndarray) -> None:
        """Store ``actions`` (``(n, *action_shape)``) for the next :meth:`step_wait`."""
        if not isinstance(actions, (dict, tuple)):
            actions = np.asarray(actions)
        self.actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step the vector env; return ``(obs, rewards float32, dones bool, infos)``."""
        n = self.num_envs
        obs, rewards, terminated, truncated, infos = self.venv.step(self.actions)
        if not isinstance(infos, dict):
            raise TypeError(
                f"SB3VecEnvAdapter expects the vector env's step infos to be a dict of "
                f"arrays, got {type(infos).__name__}."
            )
        terminated = np.asarray(terminated, dtype=bool).reshape(n)
        truncated = np.asarray(truncated, dtype=bool).reshape(n)
        dones = np.logical_or(terminated, truncated)
        rewards = np.asarray(rewards, dtype=np.float32).reshape(n).copy()

        top = {k: v for k, v in infos.items() if k not in _FINAL_KEYS}
        out = _unbatch_infos(top, n)
        if dones.any():
            final_obs = infos.get("final_obs")
            final_obs_mask = infos.get("_final_obs")
            final_info = infos.get("final_info", {})
            final_info_mask = infos.get("_final_info")
            finals = _unbatch_infos(final_info, n)
            for i in np.flatnonzero(dones).tolist():
                if final_obs is None or (final_obs_mask is not None and not final_obs_mask[i]):
                    raise RuntimeError(
                        f"SB3VecEnvAdapter: sub-env {i} is done but the vector env's infos "
                        f"have no 'final_obs' for it; is it really a SAME_STEP autoreset env?"
                    )
                # env i's step info is its final info; what the vector env reports for it
                # at top level belongs to the reset (SB3 keeps it in ``reset_infos``)
                info = finals[i] if final_info_mask is None or final_info_mask[i] else {}
                top_i = out[i]
                for key in _TOP_LEVEL_EPISODE_KEYS:
                    if key in top_i and key not in info:
                        info[key] = top_i.pop(key)
                self.reset_infos[i] = top_i
                info["terminal_observation"] = final_obs[i]
                out[i] = info
        timelimit = (truncated & ~terminated).tolist()
        for info, cut in zip(out, timelimit, strict=True):
            info["TimeLimit.truncated"] = cut
        return _copy_obs(obs), rewards, dones, out

    def close(self) -> None:
        """Close the vector env."""
        self.venv.close()

    # ------------------------------------------------------------------ rendering
    def get_images(self) -> Sequence[np.ndarray | None]:
        """Per-env RGB frames from ``venv.render()`` (``render_mode`` must be ``rgb_array``)."""
        if self.render_mode != "rgb_array":
            warnings.warn(
                f"The render mode is {self.render_mode}, but this method assumes it is "
                f"`rgb_array` to obtain images.",
                stacklevel=2,
            )
            return [None for _ in range(self.num_envs)]
        frames = self.venv.render()
        if frames is None:
            return [None for _ in range(self.num_envs)]
        if isinstance(frames, np.ndarray) and frames.ndim == 3:
            return [frames]  # the vector env already renders one (tiled) image
        return list(frames)

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """Tile the per-env frames (``rgb_array``) or let the vector env show them (``human``)."""
        return super().render(mode=mode)

    # ------------------------------------------------------------------ seeding
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Store seeds ``seed, seed + 1, ...`` for the next :meth:`reset` (SB3 semantics)."""
        return super().seed(seed)

    # ------------------------------------------------------------------ attributes
    def _levels(self) -> Iterator[Any]:
        """The vector env and the vector envs it wraps, outermost first."""
        level: Any = self.venv
        seen: set[int] = set()
        while level is not None and id(level) not in seen:
            seen.add(id(level))
            yield level
            level = level.env if isinstance(level, VectorWrapper) else None

    def _find(self, name: str) -> tuple[Any, Any]:
        for level in self._levels():
            try:
                return level, getattr(level, name)
            except AttributeError:
                continue
        return None, _MISSING

    def _find_helper(self, helper: str) -> Any:
        for level in self._levels():
            fn = getattr(level, helper, None)
            if callable(fn):
                return fn
        return None

    def _is_per_env(self, value: Any) -> bool:
        n = self.num_envs
        if isinstance(value, np.ndarray):
            return value.ndim >= 1 and value.shape[0] == n
        return isinstance(value, (list, tuple)) and len(value) == n

    def _distribute(self, value: Any, indices: VecEnvIndices) -> list[Any]:
        idx = list(self._get_indices(indices))
        if self._is_per_env(value):
            return [value[i] for i in idx]
        return [value for _ in idx]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Return ``attr_name`` for each env in ``indices`` (see the class docstring)."""
        _, value = self._find(attr_name)
        if value is _MISSING:
            getter = self._find_helper("get_attr")
            if getter is None:
                raise AttributeError(
                    f"Neither the vector env {self.venv!r} nor its sub-envs have an attribute "
                    f"{attr_name!r}."
                )
            value = tuple(getter(attr_name))
        return self._distribute(value, indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set ``attr_name`` to ``value`` for each env in ``indices`` (see the class docstring).

        A per-env array / list attribute of the vector env is assigned in place at ``indices``;
        a shared attribute of the vector env can only be set for all envs at once; otherwise
        the attribute is set on the sub-envs through the vector env's ``set_attr``.
        """
        idx = list(self._get_indices(indices))
        all_envs = sorted(set(idx)) == list(range(self.num_envs))
        level, current = self._find(attr_name)
        if current is not _MISSING:
            if isinstance(current, (np.ndarray, list)) and self._is_per_env(current):
                for i in idx:
                    current[i] = value
            elif isinstance(current, tuple) and self._is_per_env(current):
                new = list(current)
                for i in idx:
                    new[i] = value
                setattr(level, attr_name, tuple(new))
            elif all_envs:
                setattr(level, attr_name, value)
            else:
                raise ValueError(
                    f"{attr_name!r} is a single attribute of the vector env shared by all "
                    f"sub-envs; it cannot be set for the subset {idx}."
                )
            return
        setter = self._find_helper("set_attr")
        if setter is None:
            raise AttributeError(
                f"Neither the vector env {self.venv!r} nor its sub-envs have an attribute "
                f"{attr_name!r}, and the vector env has no set_attr to set it on its sub-envs."
            )
        if all_envs:
            values = [value for _ in range(self.num_envs)]
        else:
            values = list(self._find_helper("get_attr")(attr_name))
            for i in idx:
                values[i] = value
        setter(attr_name, values)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        """Call ``method_name`` and return its result for each env in ``indices``.

        The vector env's own method is called once (its result is split per env if it is an
        array / list / tuple of length ``n``); failing that, the sub-envs' method through the
        vector env's ``call``.
        """
        _, method = self._find(method_name)
        if method is not _MISSING:
            if not callable(method):
                raise AttributeError(
                    f"{method_name!r} of the vector env {self.venv!r} is not a method."
                )
            return self._distribute(method(*method_args, **method_kwargs), indices)
        call = self._find_helper("call")
        if call is None:
            raise AttributeError(
                f"The vector env {self.venv!r} has no method {method_name!r} (and no `call` "
                f"to reach its sub-envs)."
            )
        return self._distribute(tuple(call(method_name, *method_args, **method_kwargs)), indices)

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """Always ``False``: the sub-envs are not reachable as ``gymnasium.Env`` objects."""
        return [False for _ in self._get_indices(indices)]


# ---------------------------------------------------------------------- helpers
def make_sb3_vec_env(env_id: str, num_envs: int, seed: int | None = None,
                     **kwargs: Any) -> SB3VecEnvAdapter:
    """The native vector environment of ``env_id`` with ``num_envs`` robots, autoresetting in
    the same step, behind :class:`SB3VecEnvAdapter`; ``kwargs`` go to ``gym.make_vec``
    (environment arguments, ``max_episode_steps``). ``seed`` seeds the first reset (robot
    i gets ``seed + i``), as SB3's ``make_vec_env`` does."""
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    adapter = SB3VecEnvAdapter(venv)
    if seed is not None:
        adapter.seed(seed)
    return adapter


def _unbatch_infos(infos: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """Split a Gymnasium vector info dict (``key`` + ``_key`` mask) into ``n`` per-env dicts,
    column by column (one ``tolist`` per numeric array; its cost: ``docs/performance.md``).

    Per-env entries are Python scalars for 1-D numeric arrays and copied rows for wider
    ones; a value that is not per-env is shared.
    """
    out: list[dict[str, Any]] = [{} for _ in range(n)]
    for key, value in infos.items():
        if key.startswith("_") and key[1:] in infos:
            continue  # a mask
        if isinstance(value, dict):
            column: list[Any] | None = _unbatch_infos(value, n)
        elif isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == n:
            if value.ndim == 1 and value.dtype.kind in "biufc":
                column = value.tolist()  # Python scalars, as ``value[i].item()``
            else:
                column = [_scalar(v) for v in value]
        elif isinstance(value, (list, tuple)) and len(value) == n:
            column = [_scalar(v) for v in value]
        else:
            column = None  # one value for every env
        mask = infos.get(f"_{key}")
        rows = range(n) if mask is None else np.flatnonzero(np.asarray(mask)).tolist()
        for i in rows:
            out[i][key] = value if column is None else column[i]
    return out


def _scalar(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.copy()
    return value


def _copy_obs(obs: Any) -> Any:
    if isinstance(obs, dict):
        return {k: _copy_obs(v) for k, v in obs.items()}
    if isinstance(obs, tuple):
        return tuple(_copy_obs(v) for v in obs)
    return np.array(obs, copy=True)


def _merge_obs(dst: Any, src: Any, mask: np.ndarray) -> Any:
    """``dst`` with the rows of ``src`` where ``mask`` is true."""
    if isinstance(dst, dict):
        return {k: _merge_obs(dst[k], src[k], mask) for k in dst}
    if isinstance(dst, tuple):
        return tuple(_merge_obs(d, s, mask) for d, s in zip(dst, src, strict=True))
    out = np.array(dst, copy=True)
    out[mask] = np.asarray(src)[mask]
    return out


def _same(a: Any, b: Any) -> bool:
    if a is b:
        return True
    try:
        return bool(a == b)
    except Exception:  # e.g. dicts holding arrays
        return False


def _group_options(options: list[dict[str, Any]]) -> list[tuple[dict[str, Any], np.ndarray]]:
    """Group env indices with equal reset options: ``[(options, bool mask), ...]``."""
    groups: list[tuple[dict[str, Any], np.ndarray]] = []
    for i, opts in enumerate(options):
        for g_opts, mask in groups:
            if _same(opts, g_opts):
                mask[i] = True
                break
        else:
            mask = np.zeros(len(options), dtype=bool)
            mask[i] = True
            groups.append((opts, mask))
    return groups
