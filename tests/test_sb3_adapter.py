"""SB3VecEnvAdapter: a SAME_STEP Gymnasium vector env behaves exactly like SB3's DummyVecEnv."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

from earthworm_gym.integrations.sb3 import SB3VecEnvAdapter

N_ENVS = 3
MAX_STEPS = 20
THETA_LIMIT = 12 * 2 * math.pi / 360  # CartPole's termination thresholds
X_LIMIT = 2.4


def make_cartpole(max_episode_steps: int | None = MAX_STEPS, **kwargs) -> gym.Env:
    return gym.make("CartPole-v1", max_episode_steps=max_episode_steps, **kwargs)


class InfoWrapper(gym.Wrapper):
    """Adds step infos (``is_success``, a reward term) and a reset-only info key."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        info["reset_marker"] = 7
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["is_success"] = bool(truncated and not terminated)
        info["r_upright"] = float(np.cos(obs[2]))
        if terminated:
            info["fell"] = True  # a key present in some envs' infos only
        return obs, reward, terminated, truncated, info


def make_info_cartpole() -> gym.Env:
    return InfoWrapper(make_cartpole())


def make_pair(env_fn=make_cartpole, n: int = N_ENVS):
    adapter = SB3VecEnvAdapter(
        SyncVectorEnv([env_fn] * n, autoreset_mode=AutoresetMode.SAME_STEP)
    )
    dummy = DummyVecEnv([env_fn] * n)
    return adapter, dummy


def assert_info_equal(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if key == "terminal_observation":
            assert a[key].dtype == b[key].dtype
            np.testing.assert_array_equal(a[key], b[key])
        else:
            assert a[key] == b[key], key
            assert type(a[key]) is type(b[key]), key


def run_both(adapter, dummy, n_steps: int = 300, seed: int = 123):
    """Step both with the same seeds and actions; return the adapter's per-step results."""
    assert adapter.seed(seed) == dummy.seed(seed)
    obs_a, obs_d = adapter.reset(), dummy.reset()
    assert obs_a.dtype == obs_d.dtype and obs_a.shape == (N_ENVS, 4)
    np.testing.assert_array_equal(obs_a, obs_d)
    for ra, rd in zip(adapter.reset_infos, dummy.reset_infos, strict=True):
        assert ra == rd
    rng = np.random.default_rng(0)
    history = []
    for _ in range(n_steps):
        actions = rng.integers(0, 2, size=N_ENVS)
        obs_a, rew_a, done_a, infos_a = adapter.step(actions)
        obs_d, rew_d, done_d, infos_d = dummy.step(actions)
        np.testing.assert_array_equal(obs_a, obs_d)
        assert obs_a.dtype == obs_d.dtype
        np.testing.assert_array_equal(rew_a, rew_d)
        assert rew_a.dtype == np.float32 and rew_a.shape == (N_ENVS,)
        np.testing.assert_array_equal(done_a, done_d)
        assert done_a.dtype == np.bool_ and done_a.shape == (N_ENVS,)
        assert len(infos_a) == N_ENVS
        for ia, id_ in zip(infos_a, infos_d, strict=True):
            assert_info_equal(ia, id_)
        for i in np.flatnonzero(done_a):
            assert adapter.reset_infos[i] == dummy.reset_infos[i]
        history.append((done_a, infos_a))
    return history


def test_matches_dummy_vec_env_through_episode_ends() -> None:
    adapter, dummy = make_pair()
    history = run_both(adapter, dummy)
    lengths = np.zeros(N_ENVS, dtype=int)
    n_trunc = n_term = 0
    for dones, infos in history:
        lengths += 1
        for i in range(N_ENVS):
            assert ("terminal_observation" in infos[i]) == bool(dones[i])
            if dones[i]:
                truncated = infos[i]["TimeLimit.truncated"]
                # CartPole terminates when the pole falls; the time limit truncates at 20.
                x, _, theta, _ = infos[i]["terminal_observation"]
                fell = abs(theta) > THETA_LIMIT or abs(x) > X_LIMIT
                assert truncated == (lengths[i] == MAX_STEPS and not fell)
                assert fell or lengths[i] == MAX_STEPS
                n_trunc += truncated
                n_term += not truncated
                lengths[i] = 0
            else:
                assert infos[i]["TimeLimit.truncated"] is False
    assert n_trunc >= 3 and n_term >= 3, (n_trunc, n_term)
    adapter.close()
    dummy.close()


def test_infos_use_final_info_for_done_envs() -> None:
    adapter, dummy = make_pair(make_info_cartpole)
    history = run_both(adapter, dummy, n_steps=120, seed=7)  # also compares whole info dicts
    n_done = 0
    for dones, infos in history:
        for i in range(N_ENVS):
            assert "reset_marker" not in infos[i]
            assert isinstance(infos[i]["r_upright"], float)
            if dones[i]:
                n_done += 1
                assert infos[i]["is_success"] == infos[i]["TimeLimit.truncated"]
                assert infos[i].get("fell", False) == (not infos[i]["TimeLimit.truncated"])
                assert adapter.reset_infos[i] == {"reset_marker": 7}
            else:
                assert "fell" not in infos[i]
    assert n_done > 5


def test_seeds_and_options_used_once() -> None:
    adapter, dummy = make_pair()
    adapter.seed(5)
    dummy.seed(5)
    opts = [{"low": -0.01, "high": 0.01}, {}, {"low": 0.02, "high": 0.03}]
    adapter.set_options(opts)
    dummy.set_options(opts)
    obs_a, obs_d = adapter.reset(), dummy.reset()
    np.testing.assert_array_equal(obs_a, obs_d)
    assert np.all(np.abs(obs_a[0]) <= 0.01) and np.all(obs_a[2] >= 0.02)
    assert adapter._seeds == [None] * N_ENVS and adapter._options == [{}] * N_ENVS
    # Same options for all envs: a single vector reset.
    adapter.seed(9)
    dummy.seed(9)
    adapter.set_options({"low": -0.001, "high": 0.001})
    dummy.set_options({"low": -0.001, "high": 0.001})
    np.testing.assert_array_equal(adapter.reset(), dummy.reset())
    # Without new seeds the next reset is not a replay of the seeded one.
    adapter.seed(9)
    first = adapter.reset()
    assert not np.array_equal(adapter.reset(), first)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED])
def test_rejects_other_autoreset_modes(mode: AutoresetMode) -> None:
    venv = SyncVectorEnv([make_cartpole] * 2, autoreset_mode=mode)
    with pytest.raises(ValueError, match=rf"SAME_STEP.*{mode.value}|{mode.value}.*SAME_STEP"):
        SB3VecEnvAdapter(venv)
    venv.close()


def test_rejects_missing_autoreset_mode() -> None:
    venv = SyncVectorEnv([make_cartpole] * 2, autoreset_mode=AutoresetMode.SAME_STEP)
    venv.metadata = {k: v for k, v in venv.metadata.items() if k != "autoreset_mode"}
    with pytest.raises(ValueError, match="autoreset_mode"):
        SB3VecEnvAdapter(venv)
    venv.close()


def test_spaces_and_attribute_access() -> None:
    adapter, _ = make_pair()
    assert adapter.num_envs == N_ENVS
    assert adapter.observation_space == gym.spaces.Box(
        adapter.observation_space.low, adapter.observation_space.high, (4,), np.float32
    )
    assert adapter.action_space == gym.spaces.Discrete(2)
    assert adapter.render_mode is None
    assert adapter.get_attr("render_mode") == [None] * N_ENVS
    adapter.seed(11)
    adapter.reset()
    # Per-env tuple property of the vector env is indexed.
    assert adapter.get_attr("np_random_seed") == [11, 12, 13]
    assert adapter.get_attr("np_random_seed", indices=[2]) == [13]
    # A sub-env attribute is reached through SyncVectorEnv.get_attr / set_attr.
    assert adapter.get_attr("gravity") == [9.8] * N_ENVS
    adapter.set_attr("gravity", 5.0, indices=[1])
    assert adapter.get_attr("gravity") == [9.8, 5.0, 9.8]
    adapter.set_attr("gravity", 1.0)
    assert adapter.get_attr("gravity", indices=1) == [1.0]
    assert adapter.has_attr("gravity") and not adapter.has_attr("no_such_attribute")
    with pytest.raises(AttributeError, match="no_such_attribute"):
        adapter.get_attr("no_such_attribute")
    # Methods: the vector env's own, then the sub-envs' through SyncVectorEnv.call.
    with pytest.warns(UserWarning, match="render"):
        assert adapter.env_method("render") == [None] * N_ENVS
    assert adapter.env_method("get_wrapper_attr", "gravity", indices=[0, 2]) == [1.0, 1.0]
    with pytest.raises(AttributeError, match="no_such_method"):
        adapter.env_method("no_such_method")
    assert adapter.env_is_wrapped(gym.Wrapper) == [False] * N_ENVS
    adapter.close()


def test_vector_record_episode_statistics_reaches_done_infos() -> None:
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    venv = RecordEpisodeStatistics(
        SyncVectorEnv([make_cartpole] * N_ENVS, autoreset_mode=AutoresetMode.SAME_STEP)
    )
    adapter = SB3VecEnvAdapter(venv)
    adapter.seed(3)
    adapter.reset()
    # Attributes are found through the vector wrapper chain and the sub-envs.
    assert adapter.get_attr("np_random_seed") == [3, 4, 5]
    assert adapter.get_attr("gravity") == [9.8] * N_ENVS
    lengths = np.zeros(N_ENVS, dtype=int)
    n_done = 0
    for _ in range(80):
        _, _, dones, infos = adapter.step(np.ones(N_ENVS, dtype=np.int64))
        lengths += 1
        for i in range(N_ENVS):
            assert ("episode" in infos[i]) == bool(dones[i])
            if dones[i]:
                n_done += 1
                assert infos[i]["episode"]["l"] == lengths[i]
                assert infos[i]["episode"]["r"] == float(lengths[i])
                assert "episode" not in adapter.reset_infos[i]
                lengths[i] = 0
    assert n_done >= N_ENVS
    adapter.close()


def test_rgb_array_rendering() -> None:
    pytest.importorskip("pygame")
    adapter = SB3VecEnvAdapter(
        SyncVectorEnv(
            [lambda: make_cartpole(render_mode="rgb_array")] * N_ENVS,
            autoreset_mode=AutoresetMode.SAME_STEP,
        )
    )
    adapter.reset()
    images = adapter.get_images()
    assert len(images) == N_ENVS and images[0].shape == (400, 600, 3)
    tiled = adapter.render()
    assert tiled.shape == (2 * 400, 2 * 600, 3) and tiled.dtype == np.uint8
    adapter.close()


def test_vec_normalize_wraps_adapter() -> None:
    adapter, _ = make_pair()
    env = VecNormalize(adapter)
    env.seed(0)
    obs = env.reset()
    rng = np.random.default_rng(1)
    n_done = 0
    for _ in range(60):
        obs, rew, dones, infos = env.step(rng.integers(0, 2, size=N_ENVS))
        assert obs.shape == (N_ENVS, 4) and np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
        for i in np.flatnonzero(dones):
            n_done += 1
            assert np.all(np.isfinite(infos[i]["terminal_observation"]))
    assert n_done > 0
    assert env.obs_rms.count > 60 * N_ENVS
    env.close()


def test_ppo_learns_through_vec_monitor() -> None:
    n = 4  # n_steps * n_envs = 256: exactly one rollout
    adapter = SB3VecEnvAdapter(
        SyncVectorEnv([make_cartpole] * n, autoreset_mode=AutoresetMode.SAME_STEP)
    )
    env = VecNormalize(VecMonitor(adapter))
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps == 256
    assert len(model.ep_info_buffer) > 0
    assert all(1 <= ep["l"] <= MAX_STEPS for ep in model.ep_info_buffer)
    buf = model.rollout_buffer
    assert buf.full
    for name in ("observations", "actions", "rewards", "values", "log_probs", "returns",
                 "advantages"):
        assert np.all(np.isfinite(getattr(buf, name))), name
    env.close()


def _reference_unbatch(infos: dict, i: int, n: int) -> dict:
    """Env ``i``'s entries, element by element (the adapter splits column by column)."""
    out = {}
    for key, value in infos.items():
        if key.startswith("_") and key[1:] in infos:
            continue
        mask = infos.get(f"_{key}")
        if mask is not None and not mask[i]:
            continue
        if isinstance(value, dict):
            out[key] = _reference_unbatch(value, i, n)
        elif isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == n:
            out[key] = value[i].item() if value.ndim == 1 else value[i].copy()
        elif isinstance(value, (list, tuple)) and len(value) == n:
            out[key] = value[i]
        else:
            out[key] = value
    return out


def test_unbatch_infos_equals_element_by_element_split() -> None:
    from earthworm_gym.integrations.sb3 import _unbatch_infos

    n = 5
    rng = np.random.default_rng(3)
    mask = np.array([True, False, True, False, False])
    infos = {
        "r_forward": rng.normal(size=n),  # float64
        "x_head": rng.normal(size=n).astype(np.float32),
        "is_success": rng.random(n) < 0.5,
        "step": np.arange(n, dtype=np.int64),
        "plate_xy": rng.normal(size=(n, 7, 2)),  # rows, copied
        "label": ["a", "b", "c", "d", "e"],
        "dt": 0.1,  # not per env: shared
        "fell": np.array([1.0, 0.0, 2.0, 0.0, 0.0]), "_fell": mask,
        "episode": {"r": rng.normal(size=n), "_r": mask, "l": np.full(n, 7)}, "_episode": mask,
    }
    split = _unbatch_infos(infos, n)
    for i in range(n):
        ref = _reference_unbatch(infos, i, n)
        assert list(split[i]) == list(ref)  # same keys in the same order
        for key, value in ref.items():
            got = split[i][key]
            assert type(got) is type(value), key
            if isinstance(value, np.ndarray):
                np.testing.assert_array_equal(got, value)
                assert not np.shares_memory(got, infos[key])
            else:
                assert got == value, key
    assert "fell" in split[0] and "fell" not in split[1]
    assert split[2]["episode"] == {"r": infos["episode"]["r"][2], "l": 7}

