"""The shipped pretrained policies: they load, beat the paper's preset, and do not live on
integration error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agents import train
from agents.tasks import task_spec
from earthworm_gym import gaits, pretrained
from earthworm_gym.policies import GaitPolicy

#: The repository checkout (for the committed training configs).
ROOT = Path(__file__).resolve().parent.parent
STEPS = 120  # 12 s: four periods of the learned gait's cycle are long passed


def straight_speed(policy, physics_dt_factor: float = 1.0, seeds: int = 2) -> np.ndarray:
    """Centre-of-mass speed along the goal (mm/s) of ``seeds`` episodes of STEPS steps."""
    from stable_baselines3.common.vec_env import VecNormalize

    path = pretrained.policy_dir("straight") / "config.yaml"
    params = train.load_config(path).robot.params()
    cfg = train.load_config(path, {"robot": {"overrides": {"physics_dt": params.physics_dt / physics_dt_factor}},
                                   "env": {"max_episode_steps": STEPS + 1}})
    venv = train.make_vec_env(cfg, seeds, seed=0)
    if policy == "learned":
        from stable_baselines3 import PPO

        venv = VecNormalize.load(str(pretrained.vecnormalize_path("straight")), venv)
        venv.training = False
        venv.norm_reward = False
        model = PPO.load(pretrained.model_path("straight"), device="cpu")
        act = lambda obs, state, start: (model.predict(obs, deterministic=True)[0], None)  # noqa: E731
    else:
        act = lambda obs, state, start: policy.predict(obs, state, start)  # noqa: E731
    obs = venv.reset()
    state, start = None, np.ones(seeds, dtype=bool)
    for _ in range(STEPS):
        action, state = act(obs, state, start)
        obs, _, _, infos = venv.step(action)
        start = np.zeros(seeds, dtype=bool)
    venv.close()
    return np.array([1e3 * info["forward_distance"] / (STEPS * 0.1) for info in infos])


@pytest.fixture(scope="module")
def learned_speed() -> np.ndarray:
    return straight_speed("learned")


@pytest.mark.parametrize("task", pretrained.TASKS)
def test_pretrained_files_are_shipped(task):
    folder = pretrained.policy_dir(task)
    for name in ("model.zip", "vecnormalize.pkl", "config.yaml", "TRAINING.md", "evaluations.csv"):
        assert (folder / name).is_file(), name
    assert train.load_config(folder / "config.yaml").env.id == task_spec(task).env_id


#: the committed config of a shipped policy where it is not ``configs/ppo_<task>.yaml``:
#: Command's is run 2 of its mirror-symmetric chain charged for the excess energy
#: (ppo_command_mirror_excess_scratch, then ppo_command_mirror_excess_scratch_sharp from
#: run 1's best model with narrower tracking sigmas)
SHIPPED_CONFIGS = {"command": "ppo_command_mirror_excess_scratch_sharp.yaml"}


@pytest.mark.parametrize("task", pretrained.TASKS)
def test_pretrained_policies_come_from_the_committed_configs(task):
    """The resolved config saved beside each policy is the committed config, key for key
    (the step budget included; TRAINING.md gives the command), but for the seed of a policy
    chosen from a sweep (the median seed) and the progress bar, which a sweep turns off."""
    shipped = train.load_config(pretrained.policy_dir(task) / "config.yaml")
    name = SHIPPED_CONFIGS.get(task, f"ppo_{task}.yaml")
    committed = train.load_config(ROOT / "configs" / name, {"train": {
        "seed": shipped.train.seed, "progress_bar": shipped.train.progress_bar}})
    assert shipped == committed


def test_pretrained_straight_beats_the_rectilinear_preset(learned_speed):
    params = train.load_config(pretrained.policy_dir("straight") / "config.yaml").robot.params()
    preset = straight_speed(GaitPolicy(gaits.preset("rectilinear", params), params, 0.1))
    assert np.all(preset > 30.0)  # the preset itself crawls (38 mm/s in steady state)
    assert np.all(learned_speed > 2.0 * preset)


def test_pretrained_straight_does_not_live_on_integration_error(learned_speed):
    quarter = straight_speed("learned", physics_dt_factor=4.0)
    np.testing.assert_allclose(quarter, learned_speed, rtol=0.02)


#: tasks shipping every seed of a sweep -> their per-seed report in docs/results_over_seeds/
SEED_REPORTS = {"straight": "straight.md", "straight_fault": "straight_fault.md",
                "straight_terrain": "straight_terrain.md",
                "turn": "turn_v1.md", "waypoint": "waypoint.md", "command": "command_excess.md"}


@pytest.mark.parametrize("task", [t for t in SEED_REPORTS if t in pretrained.TASKS])
def test_every_seed_is_shipped_and_the_default_is_the_median(task):
    """A task trained over seeds ships its five seeds' best models; the default policy is
    byte for byte the seed with the median headline metric of the committed per-seed
    results (first table, third column), every seed loads with plain PPO.load and acts,
    and the evaluation finds a shipped seed's training config above its seeds/ folder."""
    from stable_baselines3 import PPO

    from agents.evaluate import policy_config_path

    seeds = pretrained.seed_paths(task)
    assert list(seeds) == ["s0", "s1", "s2", "s3", "s4"]
    table = (ROOT / "docs" / "results_over_seeds" / SEED_REPORTS[task]).read_text()
    rows = [line.split("|")[1:4] for line in table.splitlines()
            if line.startswith("| s") and line.count("|") > 5]
    values = {run.strip(): float(v) for run, _, v in rows[:5]}
    assert set(values) == set(seeds)
    median = sorted(values, key=lambda r: (values[r], r))[2]
    model, vecnorm = seeds[median]
    assert model.read_bytes() == pretrained.model_path(task).read_bytes()
    assert vecnorm.read_bytes() == pretrained.vecnormalize_path(task).read_bytes()
    assert policy_config_path(seeds["s3"][0]) == pretrained.policy_dir(task) / "config.yaml"
    obs = np.zeros((1, PPO.load(model, device="cpu").observation_space.shape[0]), np.float32)
    actions = []
    for run, (path, stats) in seeds.items():
        assert stats.is_file(), run
        action, _ = PPO.load(path, device="cpu").predict(obs, deterministic=True)
        assert action.shape == (1, 12) and np.isfinite(action).all()
        actions.append(action)
    assert len({a.tobytes() for a in actions}) == len(seeds)  # five different policies


def test_pretrained_straight_fault_holds_the_line_where_the_open_loop_gait_veers():
    """The shipped residual policy, loaded as the evaluation loads it (the controller added
    back), on a held-out one-sided fault: it keeps its drift under 5 % and is faster along
    the line than the best open-loop gait, which veers off it."""
    from agents.evaluate import load_learned_policy
    from agents.evaluate.faults import _open_loop_gaits, fault_metrics, learned_policies
    from earthworm_gym import RobotParams
    from earthworm_gym.faults import ActuatorFault
    from earthworm_gym.wrappers import ResidualPolicy

    params = RobotParams.default()
    policy, _, info = load_learned_policy("straight_fault", pretrained.model_path("straight_fault"))
    assert isinstance(policy, ResidualPolicy) and info["residual"]["controller"] == "heading_feedback"
    (full, obs_kwargs), = learned_policies([pretrained.model_path("straight_fault")]).values()
    fault = {"actuator_faults": ActuatorFault(3, "left", "stuck", -1.0), "params": params}
    learned = fault_metrics(full, {**obs_kwargs, **fault}, 1, 0, steps=200)
    open_loop = fault_metrics(GaitPolicy(_open_loop_gaits(params)["cmaes"], params, 0.1),
                              fault, 1, 0, steps=200)
    assert learned["lateral_drift_pct"][0] < 5.0 < open_loop["lateral_drift_pct"][0]
    assert learned["speed_mm_s"][0] > open_loop["speed_mm_s"][0]


def test_pretrained_command_follows_a_schedule_and_holds_still():
    """The shipped Command-v0 policy, loaded as the evaluation loads it, on a schedule of a
    straight command, a turn and a hold: the window means track their targets once the
    window has caught up, and the robot stays put while held."""
    from agents.evaluate import load_learned_policy
    from agents.evaluate.metrics import episode_metrics
    from agents.evaluate.rollouts import run_episodes

    policy, kwargs, info = load_learned_policy("command", pretrained.model_path("command"))
    assert kwargs["gait_clock_period"] == 0.8 and info["residual"] is None
    schedule = [(0.0, 0.08, 0.0), (10.0, 0.06, 0.1), (20.0, 0.0, 0.0)]
    ro = run_episodes(policy, "command", kwargs, 1, 0, 300, options={"schedule": schedule})
    d = ro.data
    for lo, hi in ((50, 100), (150, 200)):  # 2.6 s and more after each change
        err_v = d["mean_forward_speed"][lo:hi, 0] - d["target_forward_speed"][lo:hi, 0]
        err_w = d["mean_yaw_rate"][lo:hi, 0] - d["target_yaw_rate"][lo:hi, 0]
        assert np.sqrt(np.mean(err_v ** 2)) < 0.012 and np.sqrt(np.mean(err_w ** 2)) < np.radians(1.5)
    m = episode_metrics("command", ro, kwargs["params"])
    assert m["hold_drift_mm_s"][0] < 5.0


def test_pretrained_command_seeds_are_mirror_symmetric():
    """Every shipped Command-v0 seed is a MirrorSymmetricPolicy, and the default one, under
    a straight command from the start heading drawn at reset, crawls with the body's yaw
    rate zero to rounding at every step (a left-right asymmetric policy turns: the plain
    chain shipped before reaches 0.026 rad/s here)."""
    from stable_baselines3 import PPO

    from agents.evaluate import load_learned_policy
    from agents.evaluate.rollouts import run_episodes
    from earthworm_gym.integrations.mirror import MirrorSymmetricPolicy

    for run, (path, _) in pretrained.seed_paths("command").items():
        assert isinstance(PPO.load(path, device="cpu").policy, MirrorSymmetricPolicy), run
    policy, kwargs, _ = load_learned_policy("command", pretrained.model_path("command"))
    ro = run_episodes(policy, "command", kwargs, 2, 7, 150, options={"schedule": [(0.0, 0.06, 0.0)]})
    assert np.abs(ro.data["mean_yaw_rate"]).max() <= 1e-9
    assert np.all(ro.data["mean_forward_speed"][-1] > 0.045)  # it crawls: 60 mm/s commanded


def _demonstration_gait(name: str, params):
    """The open-loop gait a demonstration recipe started from, and how close its seeds keep
    to its speed over STEPS steps from rest (relative)."""
    import json

    from earthworm_gym.gaits import PhaseGait, gait_from_dict

    if name == "from_demonstration":  # the stroke-complete rule: the square wave exactly
        return PhaseGait(period=0.8, lag=0.0, n_segments=params.n_segments), 1e-9
    path = ROOT / "agents" / "data" / "optimized_gaits" / "straight_table.json"
    return gait_from_dict(json.loads(path.read_text())["best"]["gait"]), 0.01


@pytest.mark.parametrize(("name", "config", "report"), [
    ("from_demonstration", "ppo_straight_demo.yaml", "straight_demo.md"),
    ("from_table", "ppo_straight_table_demo.yaml", "straight_table_demo.md")])
def test_straight_from_a_demonstration_ships_five_seeds_that_play_its_gait(name, config, report):
    """pretrained/straight/from_demonstration (configs/ppo_straight_demo.yaml, the
    stroke-complete rule) and from_table (configs/ppo_straight_table_demo.yaml, the straight
    table): five seeds, the default byte for byte the median of the committed table, its
    config the committed one; each seed, driven through its saved statistics, crawls as the
    gait it was cloned from over 12 s (the square wave to float rounding; the table within
    1 %, from rest: docs/results_over_seeds/), and within 2 % of its own speed at a quarter
    of the physics step."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    folder = pretrained.policy_dir("straight") / name
    seeds = {d.name: d for d in sorted((folder / "seeds").iterdir())}
    assert list(seeds) == ["s0", "s1", "s2", "s3", "s4"]
    shipped = train.load_config(folder / "config.yaml")
    assert shipped == train.load_config(ROOT / "configs" / config, {"train": {
        "seed": shipped.train.seed}})
    assert (folder / "model.zip").read_bytes() == (seeds[f"s{shipped.train.seed}"] / "model.zip").read_bytes()
    table = (ROOT / "docs" / "results_over_seeds" / report).read_text()
    rows = [line.split("|")[1:4] for line in table.splitlines()
            if line.startswith("| s") and line.count("|") > 5][:5]
    values = {run.strip(): float(v) for run, _, v in rows}
    assert sorted(values, key=lambda r: (values[r], r))[2] == f"s{shipped.train.seed}"

    params = shipped.robot.params()
    gait, rel = _demonstration_gait(name, params)
    wave = straight_speed(GaitPolicy(gait, params, 0.1), seeds=1)
    for run, d in seeds.items():
        speed = {}
        for factor in (1.0, 4.0):
            cfg = train.load_config(folder / "config.yaml", {
                "robot": {"overrides": {"physics_dt": params.physics_dt / factor}},
                "env": {"max_episode_steps": STEPS + 1}})
            venv = VecNormalize.load(str(d / "vecnormalize.pkl"), train.make_vec_env(cfg, 1, 0))
            venv.training = venv.norm_reward = False
            model = PPO.load(d / "model.zip", device="cpu")
            obs = venv.reset()
            for _ in range(STEPS):
                obs, _, _, infos = venv.step(model.predict(obs, deterministic=True)[0])
            speed[factor] = 1e3 * infos[0]["forward_distance"] / (STEPS * 0.1)
        assert speed[1.0] == pytest.approx(wave[0], rel=rel), run
        assert speed[4.0] == pytest.approx(speed[1.0], rel=0.02), run  # 0.3 % here
