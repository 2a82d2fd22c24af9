"""The stroke-complete rule (earthworm_gym.policies.StrokeCompleteController) and PPO started
from it by behaviour cloning (agents/clone_gait.py)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml

from agents import clone_gait, train
from earthworm_gym import RobotParams
from earthworm_gym.gaits import PhaseGait
from earthworm_gym.policies import GaitPolicy, StrokeCompleteController

ROOT = Path(__file__).resolve().parent.parent
P = RobotParams.default()


def _straight(steps: int):
    return gym.make("earthworm_gym/Straight-v0", max_episode_steps=steps).unwrapped


def test_the_rule_reads_the_robot_as_an_independent_computation_on_its_state_does():
    """Each step's command equals the rule computed from the robot's own float64 actuator
    lengths and rates (m, m/s) with the parameters' limits, not from the observation."""
    env = _straight(120)
    obs, _ = env.reset(seed=3)
    rule = StrokeCompleteController(env.observation_names, lo=0.2, hi=0.3)
    lmin, stroke = P.length_contracted, P.stroke
    for _ in range(120):
        s, rate = env.robots.s[0].ravel(), env.robots.sdot[0].mean()
        if rate < 0.0:
            expect = 1.0 if s.max() <= lmin + 0.2 * stroke else -1.0
        elif rate > 0.0:
            expect = -1.0 if s.min() >= lmin + 0.7 * stroke else 1.0
        else:
            expect = -1.0 if s.mean() > lmin + 0.5 * stroke else 1.0
        action, state = rule.predict(obs)
        assert state is None
        np.testing.assert_array_equal(action, np.full(2 * P.n_segments, expect, np.float32))
        obs, *_ = env.step(action)


def test_on_flat_ground_the_rule_plays_the_square_wave_bit_for_bit():
    """4 steps contracting, 4 relaxing from rest: the 0.8 s phase gait of every segment
    together, the same trajectory to the last bit (145.63 mm/s over 30 s)."""
    env = _straight(300)
    obs, _ = env.reset(seed=0)
    rule = StrokeCompleteController(env.observation_names)
    commands = []
    for _ in range(300):
        action, _ = rule.predict(obs)
        commands.append(action[0])
        obs, *_, info = env.step(action)
    assert commands[:16] == [-1.0] * 4 + [1.0] * 4 + [-1.0] * 4 + [1.0] * 4
    ref = _straight(300)
    ref_obs, _ = ref.reset(seed=0)
    gait = GaitPolicy(PhaseGait(period=0.8, lag=0.0, n_segments=P.n_segments), P, 0.1)
    state = None
    for _ in range(300):
        action, state = gait.predict(ref_obs, state)
        ref_obs, *_, ref_info = ref.step(action)
    assert info["forward_distance"] == ref_info["forward_distance"]
    np.testing.assert_array_equal(obs, ref_obs)
    assert 1e3 * info["forward_distance"] / 30.0 == pytest.approx(145.63, abs=0.01)


def test_the_rule_checks_its_arguments():
    names = _straight(10).observation_names
    for kw, field in (({"lo": 0.0}, "lo = 0.0"), ({"hi": 1.0}, "hi = 1.0"),
                      ({"lo": float("nan")}, "lo = nan")):
        with pytest.raises(ValueError, match=field):
            StrokeCompleteController(names, **kw)
    with pytest.raises(ValueError, match="observation_names"):
        StrokeCompleteController(["bend_1", "yaw_rate"])
    with pytest.raises(ValueError, match="critic_steps"):
        clone_gait.CloneArgs(critic_steps=-1)
    with pytest.raises(ValueError, match="rounds"):
        clone_gait.CloneArgs(rounds=0)
    with pytest.raises(ValueError, match="hi = 0.0"):
        clone_gait.CloneArgs(hi=0.0)
    assert StrokeCompleteController(names, lo=np.float32(0.5)).lo == 0.5


def _tiny_config(tmp_path: Path) -> train.TrainConfig:
    cfg = yaml.safe_load((ROOT / "configs" / "ppo_straight_demo.yaml").read_text())
    cfg["env"].update(num_envs=4, max_episode_steps=20)
    cfg["ppo"].update(n_steps=32, batch_size=64, n_epochs=1, net_arch=[16, 16])
    cfg["train"].update(eval_episodes=2, seed=3, init_from=None)
    path = tmp_path / "demo.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return train.load_config(path)


TINY = clone_gait.CloneArgs(rounds=2, steps_per_round=40, epochs=20, batch_size=64,
                            learning_rate=3e-3, critic_steps=0)


def _weights(path: Path) -> dict[str, torch.Tensor]:
    from stable_baselines3 import PPO

    return PPO.load(path, device="cpu").policy.state_dict()


def test_cloning_fits_the_rule_and_repeats_with_its_seed(tmp_path):
    """A tiny clone (320 states, a 16 x 16 network) fits the rule better than the untrained
    network on states of the rule it was not fitted on, and two clones with the same seed
    save the same weights and statistics."""
    import pickle

    from stable_baselines3.common.vec_env import VecNormalize

    cfg = _tiny_config(tmp_path)
    report = clone_gait.clone(cfg, tmp_path / "a", TINY)
    clone_gait.clone(cfg, tmp_path / "b", TINY)
    wa, wb = _weights(tmp_path / "a" / "model.zip"), _weights(tmp_path / "b" / "model.zip")
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k
    with open(tmp_path / "a" / "vecnormalize.pkl", "rb") as fa, \
            open(tmp_path / "b" / "vecnormalize.pkl", "rb") as fb:
        ra, rb = pickle.load(fa), pickle.load(fb)
    assert isinstance(ra, VecNormalize)
    np.testing.assert_array_equal(ra.obs_rms.mean, rb.obs_rms.mean)
    # the untrained network of the same seed on states of the rule: about half the signs
    fresh = train.build_ppo(cfg, train.make_vec_env(cfg, 4, 3), 3, tmp_path)  # the clone's start
    env = train.make_vec_env(cfg, 4, 0)
    obs = env.reset()
    rule = StrokeCompleteController(_straight(1).observation_names).actions
    states = []
    for _ in range(40):
        states.append(obs)
        obs, *_ = env.step(rule(obs))
    raw = np.concatenate(states)
    labels = rule(raw)
    norm = torch.as_tensor(ra.normalize_obs(raw), dtype=torch.float32)
    from stable_baselines3 import PPO

    cloned = PPO.load(tmp_path / "a" / "model.zip", device="cpu")
    with torch.no_grad():
        agree_cloned = np.mean(np.sign(clone_gait._policy_mean(cloned, norm).numpy()) == labels)
        agree_fresh = np.mean(np.sign(clone_gait._policy_mean(fresh, norm).numpy()) == labels)
    assert agree_cloned >= agree_fresh + 0.15  # 0.80 against 0.59 on these states
    assert report["sign_agreement"] > 0.9     # on the clone's own last round: 0.97


def test_the_critic_is_fitted_with_the_policy_frozen(tmp_path):
    """With critic steps the saved policy network (and its log std) and observation
    statistics are those cloned without them, to the bit; the value network has moved."""
    import pickle

    cfg = _tiny_config(tmp_path)
    clone_gait.clone(cfg, tmp_path / "no_critic", TINY)
    clone_gait.clone(cfg, tmp_path / "critic", dataclasses.replace(TINY, critic_steps=128))
    w0, w1 = _weights(tmp_path / "no_critic" / "model.zip"), _weights(tmp_path / "critic" / "model.zip")
    actor = [k for k in w0 if k.startswith(("mlp_extractor.policy_net", "action_net")) or k == "log_std"]
    critic = [k for k in w0 if k.startswith(("mlp_extractor.value_net", "value_net"))]
    assert actor and critic
    for k in actor:
        assert torch.equal(w0[k], w1[k]), k
    assert any(not torch.equal(w0[k], w1[k]) for k in critic)
    stats = []
    for run in ("no_critic", "critic"):
        with open(tmp_path / run / "vecnormalize.pkl", "rb") as fh:
            stats.append(pickle.load(fh).obs_rms)
    for field in ("mean", "var", "count"):
        np.testing.assert_array_equal(getattr(stats[0], field), getattr(stats[1], field))
    # the clone's folder is a policy folder: its config.yaml is the config it was fitted in
    assert train.load_config(tmp_path / "critic" / "config.yaml") == cfg


def test_the_rule_reads_the_newest_frame_of_an_observation_history():
    """With observation_history = 3 the rule reads the newest frame's columns: the same
    commands as on the plain observation, step for step."""
    plain = gym.make("earthworm_gym/Straight-v0", max_episode_steps=40).unwrapped
    stacked = gym.make("earthworm_gym/Straight-v0", max_episode_steps=40,
                       observation_history=3).unwrapped
    obs, _ = plain.reset(seed=1)
    obs_h, _ = stacked.reset(seed=1)
    rule = StrokeCompleteController(plain.observation_names)
    rule_h = StrokeCompleteController(stacked.observation_names)
    for _ in range(40):
        action, _ = rule.predict(obs)
        action_h, _ = rule_h.predict(obs_h)
        assert action_h.shape == (2 * P.n_segments,)
        np.testing.assert_array_equal(action, action_h)
        obs, *_ = plain.step(action)
        obs_h, *_ = stacked.step(action_h)


def test_the_command_line_refuses_bad_thresholds_before_writing(tmp_path, capsys):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        clone_gait.main([str(ROOT / "configs" / "ppo_straight_demo.yaml"), "--out", str(out),
                         "--lo", "1.5"])
    assert exc.value.code == 2
    assert "lo = 1.5: must be a fraction of the stroke in (0, 1)" in capsys.readouterr().err
    assert not out.exists()


def test_a_residual_config_is_refused(tmp_path):
    cfg = train.load_config(ROOT / "configs" / "ppo_straight_fault.yaml")
    assert cfg.env.residual is not None
    with pytest.raises(ValueError, match="env.residual"):
        clone_gait.clone(cfg, tmp_path / "never", TINY)
    assert not (tmp_path / "never").exists()


def _table_rule(rows=None):
    import json

    from earthworm_gym.gaits import TableGait, gait_from_dict

    cfg = train.load_config(ROOT / "configs" / "ppo_straight_table_demo.yaml")
    if rows is None:
        path = ROOT / "agents" / "data" / "optimized_gaits" / "straight_table.json"
        gait = gait_from_dict(json.loads(path.read_text())["best"]["gait"])
    else:
        gait = TableGait(period=0.8, contraction=rows)
    return clone_gait.NearestPhaseRule(cfg, gait), gait


def test_the_nearest_phase_rule_falls_into_the_tables_cycle_and_plays_it():
    """The straight table made a rule of the observation: each recorded phase maps to its
    own row, and played closed loop from rest it plays the table's rows in their cyclic
    order from its first step, starting at the second row, so it goes the table's speed less
    a little of its start."""
    rule, gait = _table_rule()
    assert rule.orbit.shape == (8, 4 * P.n_segments) and rule.table.shape == (8, 2 * P.n_segments)
    # the rows are the open-loop gait's actions (independently: GaitPolicy of the gait)
    table = GaitPolicy(gait, P, 0.1).actions_at(np.arange(8))
    names = _straight(1).observation_names
    obs = np.zeros((8, len(names)))
    cols = [i for i, c in enumerate(names) if c.startswith(("length_", "rate_"))]
    obs[:, cols] = rule.orbit
    np.testing.assert_array_equal(rule.table, table)
    np.testing.assert_array_equal(rule(obs), table)
    env = _straight(300)
    ob, _ = env.reset(seed=0)
    played = []
    for _ in range(300):
        action = rule(ob[None])[0]
        played.append(action)
        ob, *_, info = env.step(action)
    played = np.array(played)
    phase = [int(np.flatnonzero((table == a).all(axis=1))[0]) for a in played]
    assert phase[0] == 1
    assert all((b - a) % 8 == 1 for a, b in zip(phase, phase[1:], strict=False))
    speed = 1e3 * info["forward_distance"] / 30.0
    assert 149.0 < speed < 149.9  # the open-loop table: 149.89 from the same rest


def test_the_nearest_phase_rule_refuses_a_gait_whose_phases_it_cannot_tell_apart():
    with pytest.raises(ValueError, match="same actuator lengths and rates"):
        _table_rule([[1.0] * 12] * 8)  # held contracted: every phase the same state


def _table_json(tmp_path, name, period, rows):
    import json

    path = tmp_path / name
    path.write_text(json.dumps({"best": {"gait": {"type": "TableGait", "period": period,
                                                    "contraction": rows}}}))
    return path


@pytest.mark.parametrize(("make", "extra", "message"), [
    (lambda d: d / "nope.json", [], "nope.json': no such file"),
    (lambda d: (d / "bare.json").write_text('{"gait": {}}') and d / "bare.json", [],
     "not a gait optimisation's result"),
    (lambda d: _table_json(d, "four.json", 0.8, [[1.0] * 8, [0.0] * 8]), [],
     "gait: 4 segments, the config's robot has 6"),
    (lambda d: _table_json(d, "odd.json", 0.75, [[1.0] * 12, [0.0] * 12]), [],
     "is not a whole number of control steps"),
    (lambda d: _table_json(d, "ok.json", 0.8, [[1.0] * 12, [0.0] * 12]), ["--lo", "0.2"],
     "which a gait's rule (gait) does not use"),
])
def test_the_command_line_refuses_a_bad_gait_before_writing(tmp_path, capsys, make, extra,
                                                             message):
    """A missing or malformed gait file, a gait of another robot or of a period off the
    control grid, and thresholds the gait's rule ignores: exit 2 naming the field, and
    nothing written."""
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        clone_gait.main([str(ROOT / "configs" / "ppo_straight_table_demo.yaml"), "--out",
                         str(out), "--gait", str(make(tmp_path)), *extra])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
