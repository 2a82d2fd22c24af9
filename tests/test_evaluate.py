"""agents.evaluate: every column for the learned policy and every baseline, JSON == markdown,
an independent check of a preset's speed, argument errors. Short episodes, no grid search."""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import earthworm_gym  # noqa: F401
from agents import evaluate as ev
from agents.tasks import task_spec
from earthworm_gym import RobotParams
from earthworm_gym.gaits import DiscreteGait, PhaseGait, preset
from earthworm_gym.policies import targets_to_action

P = RobotParams.default()
STEPS = 30  # control steps per episode in these tests
K = 2  # episodes


def _quiet(*args, **kwargs) -> None:
    pass


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def trained_straight(tmp_path_factory, tiny_straight_config: Path) -> Path:
    """A PPO trained 256 steps by agents.train on a tiny Straight config with a gait clock."""
    from agents.train import load_config, train

    out = tmp_path_factory.mktemp("straight_policy") / "run"
    train(load_config(tiny_straight_config), out)
    assert (out / "best_model.zip").is_file() and (out / "best_vecnormalize.pkl").is_file()
    return out / "best_model.zip"


def _untrained(task: str, folder: Path) -> Path:
    """An untrained PPO + VecNormalize saved as model.zip / vecnormalize.pkl (no config)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from earthworm_gym.integrations.sb3 import SB3VecEnvAdapter

    venv = gym.make_vec(task_spec(task).env_id, num_envs=1, vectorization_mode="vector_entry_point",
                        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    env = VecNormalize(SB3VecEnvAdapter(venv))
    env.reset()
    for _ in range(5):  # some statistics
        env.step(np.zeros((1, 12), dtype=np.float32))
    model = PPO("MlpPolicy", env, n_steps=8, batch_size=8, seed=0, device="cpu",
                policy_kwargs={"net_arch": [8]})
    folder.mkdir(parents=True, exist_ok=True)
    model.save(folder / "model.zip")
    env.save(str(folder / "vecnormalize.pkl"))
    env.close()
    return folder / "model.zip"


def _fake_search_cache(out: Path, model: str, dt: float = 0.1) -> None:
    """Cache files for the straight search so that evaluate does not run the grid."""
    disc = DiscreteGait("111000", 2, 0.3)
    phase = PhaseGait(0.8, 0.0, 1.0, 1.0, 0.5, 6)
    results = {
        "discrete": {"label": "discrete 111000 nP=2 step=0.3s (T=0.9s)", "family": "discrete",
                     "speed_mm_s": 77.0, "gait": ev.gait_to_dict(disc)},
        "phase": {"label": "phase T=0.8s lag=0s", "family": "phase", "speed_mm_s": 145.0,
                  "gait": ev.gait_to_dict(phase)},
    }
    payload = {"kind": "straight", "model": model, "dt_control": dt, "params": P.to_dict(),
               "results": results}
    out.mkdir(parents=True, exist_ok=True)
    (out / f"gait_search_straight_{model}.json").write_text(json.dumps(payload))


@pytest.fixture(scope="module")
def straight_result(trained_straight, tmp_path_factory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("eval_straight")
    _fake_search_cache(out, "dynamic")
    res = ev.evaluate_task("straight", trained_straight, K, "dynamic", seed=3, out_dir=out,
                           max_episode_steps=STEPS, log=_quiet, command="test")
    return res, out


# ----------------------------------------------------------------------------- helpers
def _table(md: str) -> tuple[list[str], list[list[str]]]:
    lines = [ln for ln in md.splitlines() if ln.startswith("| policy | model | gait")]
    assert len(lines) == 1
    start = md.splitlines().index(lines[0])
    rows = []
    for ln in md.splitlines()[start + 2:]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip().strip("|").replace("\\|", "/").split("|")])
    header = [c.strip() for c in lines[0].strip().strip("|").split("|")]
    return header, rows


def _check_columns(res: dict, names: list[str]) -> None:
    task = res["task"]
    keys = [k for k, _, _ in task_spec(task).metrics]
    assert [r["policy"] for r in res["rows"]] == names
    for r in res["rows"]:
        for k in keys:
            assert k in r["mean"] and k in r["std"] and k in r["n_valid"], (r["policy"], k)
            assert len(r["per_episode"][k]) == r["episodes"] == K
        assert len(r["steps"]) == K


def _check_markdown_matches_json(res: dict, out: Path, stem: str) -> None:
    md = (out / f"{stem}.md").read_text()
    data = json.loads((out / f"{stem}.json").read_text())  # strict JSON: no NaN
    assert data["rows"] == res["rows"]
    header, rows = _table(md)
    cols = task_spec(data["task"]).metrics
    assert header == ["policy", "model", "gait"] + [h for _, h, _ in cols]
    assert len(rows) == len(data["rows"])
    for cells, row in zip(rows, data["rows"], strict=True):
        assert len(cells) == len(header)
        assert cells[0] == row["policy"] and cells[1] == row["model"]
        for cell, (key, _, fmt) in zip(cells[3:], cols, strict=True):
            mean, std = row["mean"][key], row["std"][key]
            if mean is None:
                assert cell == "-"
                continue
            text = cell.split(" (n=")[0]
            m, s = text.split(" ± ")
            assert m == format(mean, fmt) and s == format(std, fmt), (row["policy"], key, cell)
            assert float(m) == pytest.approx(mean, abs=1.01 * 10 ** -int(fmt[1:-1]) / 2)
            if row["n_valid"][key] < row["episodes"]:
                assert cell.endswith(f"(n={row['n_valid'][key]})")


# ----------------------------------------------------------------------------- tests
def test_straight_every_column_learned_and_baselines(straight_result) -> None:
    res, out = straight_result
    _check_columns(res, ["learned", "rectilinear", "sidewinding", "search_discrete",
                         "search_phase", "cmaes", "table"])
    assert res["seeds"] == [3, 4] and res["max_episode_steps"] == STEPS
    rows = {r["policy"]: r for r in res["rows"]}
    # the learned policy got its training observation layout (gait clock) and a period
    assert res["env_kwargs"]["gait_clock_period"] == 3.0
    assert rows["learned"]["period_s"] == 3.0
    assert res["learned"]["vecnormalize"].endswith("best_vecnormalize.pkl")
    assert res["learned"]["config"].endswith("config.yaml")
    for r in res["rows"]:
        assert all(r["n_valid"][k] == K for k in ("speed_mm_s", "speed_bl_per_s")), r["policy"]
        assert r["period_s"] is not None
        assert r["n_valid"]["speed_bl_per_period"] == K
        assert all(n == STEPS for n in r["steps"])
    # the cached search gaits were rebuilt and used
    assert rows["search_phase"]["label"].startswith("search: phase T=0.8s")
    # the committed CMA-ES gait: its label names the budget and the seed
    assert rows["cmaes"]["label"].startswith("CMA-ES: straight (3000 evaluations, seed 0")
    assert rows["rectilinear"]["mean"]["speed_mm_s"] > 10
    for name in ("markdown", "json", "trajectories", "headline"):
        assert Path(res["files"][name]).is_file()


def test_straight_json_matches_markdown(straight_result) -> None:
    res, out = straight_result
    _check_markdown_matches_json(res, out, "straight_dynamic")
    data = json.loads((out / "straight_dynamic.json").read_text())
    assert data["command"] == "test" and data["seeds"] == [3, 4]


def test_rectilinear_speed_matches_env_infos(straight_result) -> None:
    res, _ = straight_result
    row = next(r for r in res["rows"] if r["policy"] == "rectilinear")
    gait = preset("rectilinear", P)
    for i, seed in enumerate(res["seeds"]):
        env = gym.make("earthworm_gym/Straight-v0", max_episode_steps=STEPS)
        _, info0 = env.reset(seed=seed)
        energy, truncated, k = 0.0, False, 0
        while not truncated:
            action = targets_to_action(gait.target_at(k * 0.1, P), P)
            _, _, _, truncated, info = env.step(action)
            energy += info["dissipation"]
            k += 1
        env.close()
        T = STEPS * 0.1
        speed = 1e3 * info["forward_distance"] / T
        assert row["per_episode"]["speed_mm_s"][i] == pytest.approx(speed, rel=1e-12)
        assert row["per_episode"]["speed_bl_per_period"][i] == pytest.approx(
            speed * 1e-3 * 3.0 / 0.6, rel=1e-12)
        drift = 100 * abs(info["lateral_offset"]) / info["forward_distance"]
        assert row["per_episode"]["lateral_drift_pct"][i] == pytest.approx(drift, rel=1e-9,
                                                                          abs=1e-12)
        disp = math.hypot(info["com_x"] - info0["com_x"], info["com_y"] - info0["com_y"])
        cot = energy / (P.total_mass * P.gravity * disp)
        assert row["per_episode"]["cost_of_transport"][i] == pytest.approx(cot, rel=1e-12)


def test_turn_and_waypoint_untrained_policy(tmp_path) -> None:
    for task, steps, overrides in (
        ("turn", 20, {"turn_range_deg": (1.0, 2.0), "success_hold_time": 0.5}),
        ("waypoint", 80, {"waypoint_distance_range": (0.06, 0.08),
                          "waypoint_angle_range_deg": (0.0, 0.0)}),
    ):
        policy = _untrained(task, tmp_path / f"{task}_policy")
        out = tmp_path / f"eval_{task}"
        res = ev.evaluate_task(task, policy, K, "dynamic", out_dir=out, search=False,
                               max_episode_steps=steps, env_overrides=overrides,
                               check_physics_dt=task == "waypoint", video=task == "turn",
                               log=_quiet, command="test")
        names = ["learned"] + (["circular_left", "cmaes_turn", "table_turn"] if task == "turn"
                               else ["presets", "cmaes", "table"])
        _check_columns(res, names)
        _check_markdown_matches_json(res, out, f"{task}_dynamic")
        assert res["learned"]["vecnormalize"].endswith("vecnormalize.pkl")
        assert res["learned"]["config"] is None
        base = res["rows"][1]
        if task == "turn":  # a 1-2 degree target: the controller holds still and succeeds
            assert base["mean"]["success_rate"] == 1.0
            assert base["n_valid"]["time_to_goal_s"] == K
            assert all(t == pytest.approx(0.5) for t in base["per_episode"]["time_to_goal_s"])
            assert Path(res["files"]["video"]).is_file()
        else:
            assert base["mean"]["success_rate"] == 1.0  # straight ahead: rectilinear
            assert base["n_valid"]["time_per_waypoint_s"] == K
            assert all(r >= 1.0 - 1e-9 for r in base["per_episode"]["path_ratio"])
            check = res["physics_dt_check"]
            assert [(c["policy"], c["model"]) for c in check] == [
                ("learned", "dynamic"), ("presets", "dynamic"), ("cmaes", "dynamic"),
                ("table", "dynamic")]
            assert "physics_dt check" in (out / "waypoint_dynamic.md").read_text()
        assert Path(res["files"]["trajectories"]).is_file()


def test_cli_baselines_only_kinematic(tmp_path, capsys) -> None:
    status = ev.main(["--task", "straight", "--episodes", "1", "--model", "kinematic",
                      "--no-search", "--max-episode-steps", "10", "--out", str(tmp_path),
                      "--policy", str(_untrained("straight", tmp_path / "p"))])
    assert status == 0  # the console script's exit status
    res = json.loads((tmp_path / "straight_kinematic.json").read_text())
    assert [r["policy"] for r in res["rows"]] == ["learned", "rectilinear", "sidewinding",
                                                  "cmaes", "table"]
    assert (tmp_path / "straight_kinematic.md").is_file()
    printed = capsys.readouterr().out
    assert "| rectilinear | kinematic |" in printed


def test_cli_both_models_on_terrain_reports_kinematic_not_applicable(tmp_path, capsys) -> None:
    """``--model both`` on a terrain task runs the dynamic model and reports the kinematic
    rows as not applicable, with the reason (a terrain needs the dynamic model); the
    kinematic model alone is an error naming it."""
    status = ev.main(["--task", "straight_terrain", "--episodes", "1", "--model", "both",
                      "--no-search", "--max-episode-steps", "3", "--out", str(tmp_path),
                      "--policy", str(_untrained("straight_terrain", tmp_path / "p"))])
    assert status == 0
    res = json.loads((tmp_path / "straight_terrain_both.json").read_text())
    assert res["models"] == ["dynamic"] and {r["model"] for r in res["rows"]} == {"dynamic"}
    reason = res["not_applicable"]["kinematic"]
    assert "terrain needs model = 'dynamic'" in reason
    table = (tmp_path / "straight_terrain_both.md").read_text()
    assert f"| every policy | kinematic | not applicable: {reason} |" in table
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        ev.main(["--task", "straight_terrain", "--model", "kinematic", "--no-search"])
    assert exc.value.code == 2
    assert "terrain needs model = 'dynamic' (got 'kinematic')" in capsys.readouterr().err


@pytest.mark.parametrize("argv, words", [
    (["--task", "crawl"], ["--task", "crawl"]),
    (["--task", "straight", "--episodes", "0"], ["--episodes", "0"]),
    (["--task", "straight", "--episodes", "two"], ["--episodes", "two"]),
    (["--task", "straight", "--model", "exact"], ["--model", "exact"]),
    (["--task", "straight", "--physics-dt-factor", "-1"], ["--physics-dt-factor"]),
    (["--task", "straight", "--policy", "/nonexistent/policy.zip"],
     ["/nonexistent/policy.zip", "does not exist"]),
])
def test_bad_arguments(argv, words, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        ev.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, (w, err)


def test_bad_arguments_api(tmp_path) -> None:
    with pytest.raises(ValueError, match="task = 'crawl'"):
        ev.evaluate_task("crawl")
    with pytest.raises(ValueError, match="episodes = 0"):
        ev.evaluate_task("straight", episodes=0)
    with pytest.raises(ValueError, match="model = 'exact'"):
        ev.evaluate_task("straight", model="exact")
    with pytest.raises(ValueError, match="does not exist"):
        ev.evaluate_task("turn", tmp_path / "missing.zip", log=_quiet)


def test_action_cycle_of_closed_loop_gaits() -> None:
    """The cycle of a repeating action sequence is its period (not a multiple), whatever
    its start transient and shape; aperiodic, drifting or constant actions have none."""
    rng = np.random.default_rng(3)
    for period in (2, 5, 6, 8, 11):
        cycle = rng.uniform(-1.0, 1.0, (period, 12))
        seq = np.vstack([rng.uniform(-1, 1, (40, 12)), np.tile(cycle, (300 // period, 1))])
        assert ev.action_cycle(seq, 0.1) == pytest.approx(0.1 * period, abs=1e-12)
    square = np.repeat(np.tile([-1.0, -1.0, -1.0, 1.0, 1.0, 1.0], 50)[:, None], 12, axis=1)
    assert ev.action_cycle(square, 0.1) == pytest.approx(0.6, abs=1e-12)
    square[-20:] = np.nan  # steps after the episode's end
    assert ev.action_cycle(square, 0.05) == pytest.approx(0.3, abs=1e-12)
    assert math.isnan(ev.action_cycle(rng.uniform(-1, 1, (300, 12)), 0.1))
    assert math.isnan(ev.action_cycle(np.cumsum(rng.normal(size=(300, 12)), axis=0), 0.1))
    assert math.isnan(ev.action_cycle(np.ones((300, 12)), 0.1))


def test_vecnormalize_pairing() -> None:
    assert ev.vecnormalize_path("a/best_model.zip") == Path("a/best_vecnormalize.pkl")
    assert ev.vecnormalize_path("a/final_model.zip") == Path("a/final_vecnormalize.pkl")
    assert ev.vecnormalize_path("a/model.zip") == Path("a/vecnormalize.pkl")
    assert ev.vecnormalize_path("c/ppo_1000_steps.zip") == Path("c/ppo_vecnormalize_1000_steps.pkl")
    assert ev.default_policy_path("turn").parts[-3:] == ("pretrained", "turn", "model.zip")


def test_gait_roundtrip_and_search_cache(tmp_path, monkeypatch) -> None:
    from agents import gait_search as gs
    from earthworm_gym.gaits import TableGait

    for g in (DiscreteGait("210000", 1, 0.5), PhaseGait(1.2, 0.2, 1.0, 0.25, 0.75, 6),
              TableGait(0.8, ((1.0, 0.0) * 6, (0.0, 0.5) * 6))):
        assert ev.gait_from_dict(json.loads(json.dumps(ev.gait_to_dict(g)))) == g
    calls = []
    disc, phase = DiscreteGait("111000", 1, 0.2), PhaseGait(1.2, 0.2)

    def fake_search(params, kind, model, top=None, **kw):
        calls.append((kind, model, kw["dt_control"]))
        return [{"label": "d", "family": "discrete", "speed_mm_s": 2.0, "gait": disc},
                {"label": "p", "family": "phase", "speed_mm_s": 1.0, "gait": phase}]

    monkeypatch.setattr(gs, "search", fake_search)
    a = ev.searched_gaits("straight", "kinematic", P, 0.1, tmp_path, log=_quiet)
    b = ev.searched_gaits("straight", "kinematic", P, 0.1, tmp_path, log=_quiet)
    assert len(calls) == 1 and (tmp_path / "gait_search_straight_kinematic.json").is_file()
    assert a["discrete"]["gait"] == b["discrete"]["gait"] == disc
    assert b["phase"]["gait"] == phase
    ev.searched_gaits("straight", "kinematic", P, 0.2, tmp_path, log=_quiet)  # other dt
    assert len(calls) == 2


def test_registry_is_implemented() -> None:
    """Every metric, controller, search result and preset the task registry names exists,
    and the preset baselines come out in the registry's order."""
    from agents import optimize_gait
    from agents.evaluate.baselines import _CONTROLLERS, SEARCH_RESULTS
    from agents.evaluate.metrics import METRIC_FUNCTIONS
    from agents.tasks import CONTROLLERS, TASKS

    assert set(_CONTROLLERS) == set(CONTROLLERS)
    for spec in TASKS.values():
        assert set(spec.metric_keys) <= set(METRIC_FUNCTIONS), spec.name
        assert spec.headline[0] in spec.metric_keys
        assert set(spec.search_kinds) <= set(SEARCH_RESULTS)
        found = {n for kind in spec.search_kinds for n in SEARCH_RESULTS[kind]}
        if "straight" in spec.search_kinds:
            found.add("straight")  # the faster straight family
        for b in spec.baselines:
            if b.searched:
                assert set(b.gaits) <= found, (spec.name, b.name)
            elif b.optimized:
                assert all(optimize_gait.load_result(name) is not None for name in b.gaits)
            else:
                for name in b.gaits:
                    preset(name, P)
        names = ev.observation_names(spec.name, {})
        got = [b.name for b in ev.baseline_policies(spec.name, P, 0.1, names)]
        assert got == [b.name for b in spec.baselines if not b.searched]


# ----------------------------------------------------------------------------- physics step
def _check_of(v1: list[float], v4: list[float], seeds: list[int] | None = None) -> dict:
    seeds = list(range(100, 100 + len(v1))) if seeds is None else seeds
    (c,) = ev.physics_dt_check({("p", "dynamic"): v1}, {("p", "dynamic"): v4}, seeds)
    return c


def test_relative_change_cases() -> None:
    assert ev.relative_change(2.0, 2.1) == pytest.approx(0.05)
    assert ev.relative_change(-2.0, -1.9) == pytest.approx(0.05)
    assert ev.relative_change(0.0, 0.0) == 0.0
    assert ev.relative_change(0.0, 1e-9) == math.inf
    assert ev.relative_change(3.0, math.nan) == math.inf  # reached the goal at one factor only
    assert ev.relative_change(math.nan, 3.0) == math.inf
    assert math.isnan(ev.relative_change(math.nan, math.nan))  # failed at both


def test_one_diverging_episode_fails_the_episode_rule_though_the_mean_passes() -> None:
    tol = ev.PHYSICS_DT_TOLERANCE
    n = 10
    v1 = [1.0] * n
    v4 = [1.0] * n
    v4[3] = 1.0 + 5 * tol  # one episode far off: the mean moves by 5 tol / n = tol / 2
    c = _check_of(v1, v4)
    assert c["relative_change"] == pytest.approx(tol / 2)
    assert c["ok_mean"] is True
    assert c["diverging_episodes"] == 1 and c["ok_episodes"] is False and c["ok"] is False
    assert [e["diverging"] for e in c["episodes"]] == [i == 3 for i in range(n)]
    assert c["worst_episode"]["seed"] == 103
    assert c["worst_relative_change"] == pytest.approx(5 * tol)
    assert [e["seed"] for e in c["episodes"]] == list(range(100, 100 + n))
    assert [e["factor_4"] for e in c["episodes"]] == v4

    # every episode just below the tolerance passes both rules; at it, an episode diverges
    below = _check_of([1.0, 1.0], [1.0 + 0.99 * tol, 1.0 - 0.99 * tol])
    assert below["ok"] is True and below["diverging_episodes"] == 0
    at = _check_of([1.0, 1.0], [1.0, 1.0 + tol])
    assert at["diverging_episodes"] == 1 and at["ok"] is False


def test_an_episode_defined_at_one_factor_only_diverges() -> None:
    c = _check_of([4.0, math.nan, None, 5.0], [4.0, 4.0, None, math.nan])
    assert [e["diverging"] for e in c["episodes"]] == [False, True, False, True]
    assert c["undefined_episodes"] == 1  # failed at both: no change, not diverging
    assert c["diverging_episodes"] == 2 and c["ok"] is False
    assert c["worst_relative_change"] == math.inf
    assert c["factor_1"] == pytest.approx(4.5) and c["factor_4"] == pytest.approx(4.0)
    # the markdown lists the two diverging episodes
    res = ev.json_safe({"task": "waypoint", "physics_dt_check": [c]})
    md = "\n".join(ev.physics_dt_lines(res))
    div = md[md.index("### Diverging episodes"):md.index("### Every episode")]
    assert div.count("| p | dynamic | 10") == 2 and "defined at one factor only" in div
    assert "| p | dynamic | 4.5 | 4 |" in md and "| 2 of 4 |" in md and "**NO**" in md


def test_the_mean_change_interval_decides_only_what_the_episodes_can_tell() -> None:
    """The signed change of the mean and its paired-bootstrap interval: every episode moved
    by the same factor gives that factor and a zero-width interval (within or beyond the
    tolerance); episodes that move by +-30 % give an interval straddling it (undecided)
    though the mean does not move; an episode defined at one factor only is left out."""
    tol = ev.PHYSICS_DT_TOLERANCE
    base = [2.0, 3.0, 5.0, 4.0, 6.0] * 2  # ten episodes: the fewest given a verdict
    small = _check_of(base, [1.01 * x for x in base])
    assert small["signed_change"] == pytest.approx(0.01)
    assert small["signed_change_ci"] == pytest.approx((0.01, 0.01))
    assert small["mean_verdict"] == "within"
    large = _check_of(base, [0.97 * x for x in base])
    assert large["signed_change"] == pytest.approx(-0.03) and large["mean_verdict"] == "beyond"
    few = _check_of(base[:9], [0.97 * x for x in base[:9]])  # as clear, on nine episodes
    assert few["signed_change_ci"] == pytest.approx((-0.03, -0.03))
    assert few["mean_verdict"] == "undecided"
    noisy = _check_of([1.0] * 10, [1.3, 0.7] * 5)
    assert noisy["signed_change"] == pytest.approx(0.0, abs=1e-15) and noisy["ok_mean"] is True
    lo, hi = noisy["signed_change_ci"]
    assert lo < -tol and hi > tol and noisy["mean_verdict"] == "undecided"
    # the interval's ends are percentiles of the paired resamples: inside the extremes
    assert -0.3 <= lo and hi <= 0.3
    partial = _check_of([1.0, math.nan, 1.0], [1.01, 1.0, 1.01])
    assert partial["signed_change"] == pytest.approx(0.01)
    assert math.isnan(_check_of([1.0], [1.01])["signed_change_ci"][0])  # one pair: no interval
    assert _check_of([math.nan], [1.0])["mean_verdict"] == "undefined"
    # resamples whose factor-1 mean is 0 leave no interval; a goal met at one factor only
    # (an episode the interval leaves out) leaves the verdict open however clear the rest
    zeros = _check_of([0.0] * 9 + [1.0], [0.1] * 9 + [1.0])
    assert zeros["mean_verdict"] == "undefined" and not math.isfinite(zeros["signed_change_ci"][1])
    lost = _check_of(base + [3.0], [1.01 * x for x in base] + [math.nan])
    assert lost["signed_change"] == pytest.approx(0.01) and lost["mean_verdict"] == "undecided"
    assert "| +90.00 undefined |" in "\n".join(ev.physics_dt_lines(json.loads(json.dumps(
        ev.json_safe({"task": "straight", "physics_dt_check": [zeros]})))))
    md = "\n".join(ev.physics_dt_lines(ev.json_safe({"task": "straight",
                                                      "physics_dt_check": [small, noisy]})))
    assert "| +1.00 [+1.00, +1.00] within |" in md
    assert f"| +0.00 [{100 * lo:+.2f}, {100 * hi:+.2f}] undecided |" in md


def test_physics_dt_check_refuses_mismatched_episodes() -> None:
    with pytest.raises(ValueError, match="3 values at factor 1 and 2 at factor 4.*episode seed"):
        ev.physics_dt_check({("p", "m"): [1, 2, 3]}, {("p", "m"): [1, 2]}, [0, 1, 2])
    with pytest.raises(ValueError, match="has no values at factor 4"):
        ev.physics_dt_check({("p", "m"): [1]}, {("q", "m"): [1]}, [0])


def test_check_physics_dt_per_episode_equals_the_episodes_run_directly(tmp_path) -> None:
    """The check's episodes are the evaluation's episodes (same reset seeds) run at
    physics_dt factors 1 and 4: its values equal those episodes run directly."""
    policy = _untrained("straight", tmp_path / "p")
    seed = 20_000
    res = ev.evaluate_task("straight", policy, K, "dynamic", seed=seed, search=False,
                           max_episode_steps=STEPS, check_physics_dt=True, log=_quiet,
                           command="test")
    check = res["physics_dt_check"]
    assert [(c["policy"], c["model"]) for c in check] == [
        (r["policy"], r["model"]) for r in res["rows"]]
    c = check[0]
    assert c["policy"] == "learned" and [e["seed"] for e in c["episodes"]] == [seed, seed + 1]
    learned, kw, _ = ev.load_learned_policy("straight", policy, log=_quiet)
    key = task_spec("straight").headline[0]
    for f, field in ((1.0, "factor_1"), (ev.PHYSICS_DT_CHECK_FACTOR, "factor_4")):
        p = P.replace(physics_dt=P.physics_dt / f)
        ro = ev.run_episodes(learned, "straight", {**kw, "params": p, "model": "dynamic"},
                             K, seed, STEPS)  # robot i seeded seed + i
        direct = ev.episode_metrics("straight", ro, p)[key]
        assert ro.seeds == [e["seed"] for e in c["episodes"]]
        assert [e[field] for e in c["episodes"]] == pytest.approx(list(direct), rel=1e-12)
    assert c["episodes"][0]["factor_1"] == res["rows"][0]["per_episode"][key][0]
    assert c["factor_4"] != c["factor_1"]  # the quarter step changes the episode
    for e in c["episodes"]:
        assert e["relative_change"] == pytest.approx(
            abs(e["factor_4"] - e["factor_1"]) / abs(e["factor_1"]))
        assert e["diverging"] == (e["relative_change"] >= ev.PHYSICS_DT_TOLERANCE)
    assert c["ok"] == (c["ok_mean"] and c["diverging_episodes"] == 0)
    assert all(e["steps_factor_1"] == e["steps_factor_4"] == STEPS for e in c["episodes"])


# ----------------------------------------------------------------------------- Command-v0
def _command_rollout() -> ev.Rollout:
    """One 100-step episode (dt = 0.1 s) by hand: commands (0.1, 0) for steps 1-40, hold
    (0, 0) for steps 41-70, (0.05, 0.1) for steps 71-100; the measured means equal the
    targets except where set below; the centre of mass moves 1 mm a step along x but for
    the hold, where it moves 10 mm over its first 24 steps and 3 mm after them."""
    from agents.evaluate.rollouts import RECORDED

    L = 100
    data = {k: np.zeros((L + 1, 1)) for k in RECORDED}
    cmd = np.zeros((L + 1, 2))  # row t: the command in force during step t + 1
    cmd[:40] = (0.1, 0.0)
    cmd[40:70] = (0.0, 0.0)
    cmd[70:] = (0.05, 0.1)
    data["command_forward_speed"][:, 0], data["command_yaw_rate"][:, 0] = cmd.T
    target = np.zeros((L + 1, 2))
    target[1:] = cmd[:L]  # a window of one step: the target is the step's command
    data["target_forward_speed"][:, 0], data["target_yaw_rate"][:, 0] = target.T
    mean = target.copy()
    mean[1:6, 0] -= 0.05         # speed off by 50 mm/s for the first 5 steps: settles at 0.5 s
    mean[71:81, 1] += 0.02       # yaw rate off by 0.02 rad/s (> the band) for 10 steps: 1.0 s
    mean[95, 0] += 0.01          # inside the band: no effect on settling
    data["mean_forward_speed"][:, 0], data["mean_yaw_rate"][:, 0] = mean.T
    x = np.zeros(L + 1)
    for t in range(1, L + 1):
        if t <= 40 or t > 70:
            x[t] = x[t - 1] + 1e-3
        elif t <= 64:
            x[t] = x[t - 1] + 10e-3 / 24
        else:
            x[t] = x[t - 1] + 0.5e-3
    data["com_x"][:, 0] = x
    data["dissipation"][1:, 0] = 2e-3
    return ev.Rollout(np.array([L]), 0.1, data, [0])


def test_command_metrics_against_hand_computed_values() -> None:
    from agents.evaluate.metrics import command_intervals, episode_metrics

    ro = _command_rollout()
    assert command_intervals(ro, 0) == [(0, 40, 0.1, 0.0), (40, 70, 0.0, 0.0),
                                        (70, 100, 0.05, 0.1)]
    m = episode_metrics("command", ro, P)
    rms_v = math.sqrt((5 * 0.05 ** 2 + 0.01 ** 2) / 100)
    assert m["speed_rms_error_mm_s"][0] == pytest.approx(1e3 * rms_v, rel=1e-12)
    assert m["yaw_rate_rms_error_deg_s"][0] == pytest.approx(
        math.degrees(math.sqrt(10 * 0.02 ** 2 / 100)), rel=1e-12)
    # settling: 0.5 s, 0 s (the hold is on target at once), 1.0 s
    assert m["settle_time_s"][0] == pytest.approx((0.5 + 0.0 + 1.0) / 3, rel=1e-12)
    # 0.2 J over a path of 40 + 10 + 3 + 30 mm
    assert m["energy_per_metre_j_m"][0] == pytest.approx(0.2 / 0.083, rel=1e-9)
    # the hold drifts 3 mm over its last 0.6 s (the first window, 2.4 s, excluded)
    assert m["hold_drift_mm_s"][0] == pytest.approx(3.0 / 0.6, rel=1e-9)


def test_command_controller_scores_on_the_target() -> None:
    """The evaluation's tracking errors are those of the window means against the
    targets the environment reports, recomputed here from the recorded infos."""
    from agents.evaluate.metrics import episode_metrics
    from agents.evaluate.rollouts import observation_names, run_episodes
    from earthworm_gym.policies import CommandController

    ctl = CommandController(P, 0.1, observation_names("command", {}))
    ro = run_episodes(ctl, "command", {}, 2, 7, 120)
    m = episode_metrics("command", ro, P)
    d = ro.data
    for i in range(2):
        err = d["mean_forward_speed"][1:121, i] - d["target_forward_speed"][1:121, i]
        assert m["speed_rms_error_mm_s"][i] == pytest.approx(
            1e3 * math.sqrt(np.mean(err ** 2)), rel=1e-12)
        assert 0 < m["speed_rms_error_mm_s"][i] < 30 and 0 < m["settle_time_s"][i] < 12
    assert np.all(m["energy_per_metre_j_m"] > 0)


def test_the_committed_frontier_gaits_replay_to_their_measured_speed_and_cost() -> None:
    """Each band of agents/data/energy_frontier.json carries its gait's definition
    (gait_to_dict): replayed on the dynamic model with benchmarks/command_gaits.py's
    measure (settle 2.4 s of whole periods, then at least 4.8 s and 3 periods), it gives
    the table's speed, yaw rate and cost of transport to rounding."""
    from agents.evaluate.frontier import hand_frontier
    from earthworm_gym.envs.command import body_step_velocities
    from earthworm_gym.gaits import gait_from_dict
    from earthworm_gym.simulate import simulate

    bands = [b for b in hand_frontier() if b["gait"]]
    assert len(bands) >= 8
    weight = P.total_mass * P.gravity
    for band in bands:
        row = band["gait"]
        gait = gait_from_dict(row["definition"])
        period = gait.period_for(P)
        assert period == pytest.approx(row["period"], rel=1e-12)
        steps, settle = round(period / 0.1), max(1, math.ceil(2.4 / period - 1e-9))
        periods = max(3, math.ceil(4.8 / period - 1e-9))
        tr = simulate(P, gait.targets(P, 0.1, settle + periods), 0.1,
                      record_every=P.substeps(0.1))
        v, w = body_step_velocities(tr.com_xy, tr.plate_heading.mean(axis=1), 0.1)
        a, b = steps * settle, steps * (settle + periods)
        speed = float(v[a:b].mean())
        power = float((tr.dissipation[b] - tr.dissipation[a]) / (periods * period))
        assert speed == pytest.approx(row["forward_speed"], rel=1e-9), row["label"]
        assert float(w[a:b].mean()) == pytest.approx(row["yaw_rate"], rel=1e-6, abs=1e-12)
        assert power / (weight * speed) == pytest.approx(row["cost_of_transport"], rel=1e-9)


def test_frontier_of_a_held_command_against_an_independent_measure() -> None:
    """command_frontier holds the command and measures the last 40 s of a 60 s episode: the
    same speed and power as the recorded infos give, and the CoT formula P / (m g v)."""
    from agents.evaluate.frontier import command_frontier, format_frontier_markdown, hand_frontier, steady_measures
    from agents.evaluate.rollouts import observation_names, run_episodes
    from earthworm_gym.policies import CommandController

    table = [b for b in hand_frontier() if b["gait"]]
    assert len(table) >= 8 and [b["share"] for b in table] == sorted(b["share"] for b in table)
    assert all(b["gait"]["cost_of_transport"] >= 0.15 - 1e-9 for b in table)  # xi_min floor
    ctl = CommandController(P, 0.1, observation_names("command", {}))
    band = dict(table[4])
    rows = command_frontier({"c": (ctl, {})}, P, seed=3, episodes=1, frontier=[band],
                            log=_quiet)
    assert len(rows) == 1 and rows[0]["command"] == band["target_speed"]
    ro = run_episodes(ctl, "command", {}, 1, 3, 600, options={"command": (band["target_speed"], 0.0)})
    v = ro.data["body_forward_speed"][201:, 0]
    e = ro.data["dissipation"][201:, 0]
    assert len(v) == 400
    m = steady_measures(v, ro.data["body_yaw_rate"][201:, 0], e, 0.1, P)
    assert rows[0]["forward_speed"] == m["forward_speed"] == pytest.approx(np.mean(v))
    assert m["power"] == pytest.approx(np.sum(e) / 40.0)
    assert rows[0]["cost_of_transport"] == pytest.approx(
        m["power"] / (P.total_mass * P.gravity * m["forward_speed"]))
    assert rows[0]["ratio"] == pytest.approx(rows[0]["cost_of_transport"]
                                             / band["gait"]["cost_of_transport"])
    # the table names the speed the bands are shares of: the top band's (share 1)
    assert table[-1]["share"] == 1.0
    assert f"target (share of {1e3 * table[-1]['target_speed']:.1f} mm/s)" in \
        format_frontier_markdown(rows)
    # the controller holds the commanded speed within 2 % and goes straight
    assert abs(rows[0]["forward_speed"] / band["target_speed"] - 1) < 0.02
    assert abs(rows[0]["yaw_rate"]) < 1e-3
    # where the policy ran: the cheapest alternation of two frontier gaits, by brute force
    from agents.evaluate.frontier import frontier_at_speed
    weight = P.total_mass * P.gravity
    pts = [(0.0, 0.0)] + [(b["gait"]["forward_speed"], b["gait"]["power"]) for b in table]

    def brute(v: float) -> float:
        best = math.inf
        for vi, qi in pts:
            for vj, qj in pts:
                if vi <= v <= vj and vj > vi:
                    a = (vj - v) / (vj - vi)
                    best = min(best, a * qi + (1 - a) * qj)
                elif vi == v:
                    best = min(best, qi)
        return best / (weight * v) if math.isfinite(best) else math.nan

    fastest = max(v for v, _ in pts)
    for v in (0.004, 0.031, rows[0]["forward_speed"], 0.097, table[3]["gait"]["forward_speed"]):
        assert frontier_at_speed(table, [v], P)[0] == pytest.approx(brute(v), rel=1e-12)
    g = table[3]["gait"]
    assert frontier_at_speed(table, [g["forward_speed"]], P)[0] <= g["cost_of_transport"] + 1e-12
    assert np.isnan(frontier_at_speed(table, [0.0, 1.01 * fastest], P)).all()
    # the row's value: over the bands given, the measured speed's (finite below the fastest)
    whole = command_frontier({"c": (ctl, {})}, P, seed=3, episodes=1, frontier=table[:6],
                             log=_quiet)[4]
    assert whole["forward_speed"] == rows[0]["forward_speed"]  # the same episode
    assert math.isfinite(whole["frontier_at_measured_cost_of_transport"])
    assert whole["frontier_at_measured_cost_of_transport"] == pytest.approx(
        frontier_at_speed(table[:6], [whole["forward_speed"]], P)[0], rel=1e-15)
    assert whole["ratio_at_measured"] == pytest.approx(
        whole["cost_of_transport"] / whole["frontier_at_measured_cost_of_transport"])
    assert math.isnan(rows[0]["frontier_at_measured_cost_of_transport"])  # above band 4's gait
    # a policy that stays relaxed has stalled: no cost of transport is reported for it
    class Relaxed:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.ones((len(obs), 12), np.float32), None

    still = command_frontier({"r": (Relaxed(), {})}, P, episodes=1, frontier=[band], log=_quiet)
    assert still[0]["stalled"] and math.isnan(still[0]["cost_of_transport"])
    assert not rows[0]["stalled"]
    # a commanded speed above the task's limit is held at the limit
    fast = command_frontier({"c": (ctl, {})}, P, episodes=1, frontier=[dict(table[-1])],
                            max_forward_speed=0.14, log=_quiet)
    assert fast[0]["command"] == 0.14 < table[-1]["target_speed"]


def test_cli_command_writes_the_frontier_of_every_policy(tmp_path) -> None:
    """The frontier of a learned zip (one band: its policy runs at batch 1) and, through
    the command line, of the controller at every band."""
    from agents.evaluate.frontier import frontier_report, hand_frontier

    bands = [b for b in hand_frontier() if b["gait"]]
    zip_path = _untrained("command", tmp_path / "p")
    res = frontier_report("command", {"model": zip_path}, tmp_path / "one", frontier=bands[:1],
                          log=_quiet)
    assert [r["policy"] for r in res["rows"]] == ["learned model", "CommandController"]
    # without --policy: the shipped policy if there is one, and the controller
    res = ev.run(["--task", "command", "--episodes", "1", "--max-episode-steps", "20",
                  "--out", str(tmp_path / "all")])
    rows = res["frontier"]["rows"][-len(bands):]
    assert [r["policy"] for r in rows] == ["CommandController"] * len(bands)
    assert [r["share"] for r in rows] == [b["share"] for b in bands]
    for suffix in (".md", ".json", ".png"):
        assert (tmp_path / "all" / f"frontier_command{suffix}").is_file()
    # the file holds the rows as written, a stalled policy's undefined cost as null
    assert json.loads((tmp_path / "all" / "frontier_command.json").read_text())["rows"] \
        == ev.json_safe(res["frontier"]["rows"])
    assert not any(r["stalled"] for r in rows)  # the controller holds every speed
    none = ev.run(["--task", "command", "--episodes", "1", "--max-episode-steps", "20",
                   "--out", str(tmp_path / "q"), "--no-frontier"])
    assert "frontier" not in none


def test_time_sharing_power_is_the_least_mean_power_of_any_two_gaits() -> None:
    """Against a brute force over every pair of gaits (rest included): the least power of
    spending shares a, 1 - a of the time in two gaits whose mean speed is the target; a
    single gait at its own speed costs its own power at most; inf above the fastest."""
    from agents.evaluate.frontier import time_sharing_power

    rng = np.random.default_rng(0)
    v = rng.uniform(0.01, 0.15, 40)
    q = 0.15 * 10.0 * v * rng.uniform(1.0, 2.0, 40)  # CoT 0.15-0.30 at a weight of 10 N
    targets = np.linspace(0.005, 0.15, 60)
    got = time_sharing_power(v, q, targets)
    pv, pq = np.append(v, 0.0), np.append(q, 0.0)
    for t, g in zip(targets, got, strict=True):
        best = math.inf
        for i in range(len(pv)):
            for j in range(len(pv)):
                if pv[i] <= t <= pv[j] and pv[j] > pv[i]:
                    a = (pv[j] - t) / (pv[j] - pv[i])
                    best = min(best, a * pq[i] + (1 - a) * pq[j])
        assert g == pytest.approx(best, rel=1e-12) if math.isfinite(best) else g == math.inf
    assert np.all(time_sharing_power(v, q, v) <= q * (1 + 1e-12))
    assert time_sharing_power(v, q, [v.max() * 1.01])[0] == math.inf
