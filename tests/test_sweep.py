"""agents/sweep.py: --set parsing and validation, trial names, reports, and a tiny sweep on local Ray."""

from __future__ import annotations

import csv
import json
import logging
import re
import subprocess
import sys
import types
from pathlib import Path

import pytest
import yaml

from agents import run_folder, sweep

ROOT = Path(__file__).resolve().parent.parent
TURN = ROOT / "configs" / "ppo_turn.yaml"
#: a tiny Turn run: 4 robots, 64-step rollouts, two evaluations and checkpoints in 512 steps
TINY = ["--total-timesteps", "512", "--set", "env.num_envs=4", "--set", "ppo.n_steps=64",
        "--set", "ppo.batch_size=64", "--set", "train.eval_every=256", "--set", "train.eval_episodes=2",
        "--set", "train.checkpoint_every=256", "--set", "finetune.total_timesteps=0",
        "--set", "train.progress_bar=false"]
RUN_FILES = ("config.yaml", "evaluations.csv", "best_model.zip", "best_vecnormalize.pkl",
             "final_model.zip", "final_vecnormalize.pkl")


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


# ----------------------------------------------------------------------------- without Ray
def test_set_values_are_yaml_scalars_split_at_top_level_commas():
    assert sweep.parse_set("ppo.learning_rate=1e-4,3e-4")[2] == [1e-4, 3e-4]  # floats, not strings
    key, tokens, values = sweep.parse_set("ppo.net_arch=[64,64],[128, 128]")
    assert key == "ppo.net_arch" and tokens == ["[64,64]", "[128, 128]"]
    assert values == [[64, 64], [128, 128]]
    assert sweep.parse_set("ppo.target_kl=null,0.01")[2] == [None, 0.01]
    assert sweep.parse_set("train.best_by=reward,task")[2] == ["reward", "task"]
    assert sweep.parse_set("ppo.use_sde=true,false")[2] == [True, False]
    assert sweep.parse_set("env.kwargs.dt=0.05")[2] == [0.05]
    assert sweep.parse_set("train.progress_bar=false")[2] == [False]  # the sweep's own value


@pytest.mark.parametrize("option, match", [
    ("ppo.learning_rate", "expected KEY=VALUE"),
    ("learning_rate=1e-4", "the key must be section.key"),
    ("train.seed=1,2", "train.seed: not sweepable, set by --seeds"),
    ("train.physics_threads=2", "train.physics_threads: not sweepable, forced to 1"),
    ("train.progress_bar=true,false", "train.progress_bar: not sweepable, forced to false"),
    ("ppo.gamma=0.9,,0.99", "an empty value"),
    ("ppo.gamma=0.9,0.90", "value '0.90' given twice"),
    ("ppo.net_arch=[64", "ppo.net_arch: value '\\[64' is not valid YAML"),
])
def test_bad_set_options_are_named(option, match):
    with pytest.raises(sweep.SweepError, match=match):
        sweep.parse_set(option)


def test_plan_names_trials_and_resolves_their_configs():
    plan = sweep.plan_sweep(TURN, [0, 1], ["ppo.learning_rate=1e-4,3e-4", "env.num_envs=4",
                                           "env.kwargs.dt=0.05", "ppo.batch_size=64"],
                            total_timesteps=512)
    # combinations outer, seeds inner; one-value keys are settings, not in the names
    assert [t.name for t in plan.trials] == ["s0_lr1e-4", "s1_lr1e-4", "s0_lr3e-4", "s1_lr3e-4"]
    assert plan.keys == ["ppo.learning_rate", "env.num_envs", "env.kwargs.dt", "ppo.batch_size"]
    file_kwargs = yaml.safe_load(TURN.read_text())["env"]["kwargs"]
    for t in plan.trials:
        c = t.config
        assert c["train"]["seed"] == t.seed and c["train"]["total_timesteps"] == 512
        assert c["ppo"]["learning_rate"] == t.params["ppo.learning_rate"]
        assert (c["train"]["torch_threads"], c["train"]["physics_threads"], c["train"]["progress_bar"]) == (1, 1, False)
        assert c["env"]["kwargs"] == {**file_kwargs, "dt": 0.05}  # one entry of the mapping changed
    assert sweep.Sweep.from_json(json.loads(json.dumps(plan.to_json())), "x") == plan
    # keys sharing an abbreviation get distinct name parts
    two = sweep.plan_sweep(TURN, [3], ["ppo.learning_rate=1e-4,3e-4", "finetune.learning_rate=1e-5,2e-5"])
    assert two.trials[0].name == "s3_plr1e-4_flr1e-5"


@pytest.mark.parametrize("sets, match", [
    (["ppo.learning_rat=1e-4,3e-4"], "unknown key ppo.learning_rat"),
    (["ppo.gamma=0.9,1.5"], r"ppo.gamma = 1.5: must be in \(0, 1\]"),
    (["optimizer.lr=1"], "unknown section 'optimizer'"),
    (["ppo.batch_size=64,99999", "env.num_envs=4"], r"ppo.batch_size = 99999: must be <= n_steps \* num_envs"),
    (["env.kwargs.dt=0.1,-0.1"], "dt = -0.1"),
    (["train.torch_threads=2"], "train.torch_threads: not sweepable"),
])
def test_bad_keys_and_values_fail_before_ray_starts(tmp_path, monkeypatch, capsys, sets, match):
    def no_ray(*args, **kwargs):
        raise AssertionError("Ray was started")

    monkeypatch.setattr(sweep, "_start_ray", no_ray)
    monkeypatch.setattr(sweep, "_import_ray", no_ray)
    out = tmp_path / "sweep"
    argv = [str(TURN), "--seeds", "0", "--out", str(out)]
    for s in sets:
        argv += ["--set", s]
    with pytest.raises(SystemExit) as info:
        sweep.main(argv)
    assert info.value.code == 2
    assert re.search(match, capsys.readouterr().err)
    assert not out.exists()


def test_bad_folders_and_options_are_named(tmp_path, capsys):
    with pytest.raises(SystemExit):
        sweep.main(["--resume", str(tmp_path / "nope")])
    assert "no such folder" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sweep.main(["--resume", str(tmp_path)])
    assert "no sweep.json in it" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sweep.main(["--resume", str(tmp_path), "--seeds", "1"])
    assert "--resume takes only --max-concurrent and --address" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sweep.main([str(TURN), "--seeds", "0", "0"])
    assert "seed 0 given twice" in capsys.readouterr().err


def test_module_works_without_ray_and_says_how_to_install_it(tmp_path):
    code = ("import sys; sys.modules['ray'] = None\n"  # import ray -> ImportError
            "import agents.sweep\n"
            f"agents.sweep.main([{str(TURN)!r}, '--seeds', '0', '--out', {str(tmp_path / 's')!r}])\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    assert "pip install earthworm-gym[sweep]" in out.stderr
    assert not (tmp_path / "s").exists()


def test_reports_take_best_metric_threshold_and_status_from_the_trial_folders(tmp_path, monkeypatch):
    plan = sweep.plan_sweep(TURN, [0, 1, 2], ["ppo.learning_rate=1e-4"])
    spec = sweep.task_for_env_id(plan.env_id)
    monkeypatch.setattr(sweep, "task_for_env_id", lambda env_id: types.SimpleNamespace(
        training_metric=spec.training_metric, threshold=0.5))
    header = "timesteps,wall_s,mean_reward,success_rate,mean_episode_s\n"
    a, b = tmp_path / "s0", tmp_path / "s1"  # one value: not in the names
    for d in (a, b):
        d.mkdir()
    (a / "evaluations.csv").write_text(header + "100,1.5,0.1,0.25,30\n200,3.0,0.2,0.75,20\n300,4.5,0.3,0.5,25\n")
    (a / run_folder.DONE_MARKER).write_text(json.dumps({"steps": 320, "wall_s": 5.25, "finished": "x"}))
    (b / "evaluations.csv").write_text(header + "100,2.0,0.1,0.0,30\n")
    (b / sweep.ERROR_FILE).write_text("Traceback ...")
    sweep.write_reports(plan, tmp_path)
    rows = read_csv(tmp_path / "trials.csv")
    assert list(rows[0]) == ["trial", "seed", "ppo.learning_rate", "status", "best_success_rate",
                             "steps_to_threshold", "wall_s_to_threshold", "total_steps", "total_wall_s"]
    assert rows[0] == {"trial": "s0", "seed": "0", "ppo.learning_rate": "0.0001", "status": "done",
                       "best_success_rate": "0.75", "steps_to_threshold": "200", "wall_s_to_threshold": "3.0",
                       "total_steps": "320", "total_wall_s": "5.2"}
    assert (rows[1]["status"], rows[1]["best_success_rate"], rows[1]["steps_to_threshold"]) == ("failed", "0", "")
    assert rows[2]["status"] == "pending" and rows[2]["best_success_rate"] == ""
    summary = (tmp_path / "summary.md").read_text()
    assert "threshold 0.5 (reached by 1 trials)" in summary
    assert "mean 0.375, median 0.375, min 0, max 0.75 (n = 2)" in summary
    assert "| s0 | 0 | 0.0001 | done | 0.75 | 200 | 3.0 | 320 | 5.2 |" in summary
    columns, running = sweep.trial_rows(plan, tmp_path, running={"s2"})
    assert running[2]["status"] == "running"


def test_a_failed_trial_leaves_its_traceback(tmp_path):
    with pytest.raises(ValueError, match="missing required key"):
        sweep.run_trial({"env": {"id": "earthworm_gym/Turn-v0"}}, tmp_path / "t")
    assert "missing required key train.total_timesteps" in (tmp_path / "t" / sweep.ERROR_FILE).read_text()
    assert sweep.trial_status(tmp_path, "t") == "failed"


# ----------------------------------------------------------------------------- on local Ray
@pytest.fixture(scope="module")
def local_ray():
    """One local Ray instance (2 CPUs) for this module's sweeps, shut down at the end."""
    ray = pytest.importorskip("ray")
    pytest.importorskip("ray.tune")
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_tiny_sweep_runs_each_seed_and_resume_skips_finished_trials(tmp_path, local_ray):
    out = tmp_path / "sweep"
    sweep.main([str(TURN), "--seeds", "0", "1", *TINY, "--out", str(out)])
    rows = read_csv(out / "trials.csv")
    assert [(r["trial"], r["seed"], r["status"]) for r in rows] == [("s0", "0", "done"), ("s1", "1", "done")]
    assert {"env.num_envs", "ppo.n_steps", "best_success_rate", "steps_to_threshold", "wall_s_to_threshold",
            "total_steps", "total_wall_s"} <= set(rows[0])
    for r in rows:
        trial = out / r["trial"]
        for name in RUN_FILES:  # what agents.train writes for a run
            assert (trial / name).is_file(), (r["trial"], name)
        assert list((trial / "checkpoints").glob("ppo_*_steps.zip"))
        cfg = yaml.safe_load((trial / "config.yaml").read_text())
        assert cfg["train"]["seed"] == int(r["seed"]) and cfg["env"]["num_envs"] == 4
        assert (cfg["train"]["torch_threads"], cfg["train"]["physics_threads"]) == (1, 1)
        evals = read_csv(trial / "evaluations.csv")
        assert [e["timesteps"] for e in evals] == ["256", "512"]
        assert float(r["best_success_rate"]) == max(float(e["success_rate"]) for e in evals)
        assert r["total_steps"] == "512" and float(r["total_wall_s"]) > 0
    summary = (out / "summary.md").read_text()
    assert "python -m agents.sweep" in summary and "| s1 | 1 |" in summary and "median" in summary
    state = json.loads((out / run_folder.SWEEP_STATE_FILE).read_text())
    assert [t["name"] for t in state["trials"]] == ["s0", "s1"]

    # resuming a finished sweep runs nothing
    files = sorted(p for p in out.glob("s*/**/*") if p.is_file())
    mtimes = {p: p.stat().st_mtime_ns for p in files}
    sweep.main(["--resume", str(out)])
    assert {p: p.stat().st_mtime_ns for p in files} == mtimes
    assert not list((out / sweep.TUNE_DIR).glob("attempt1"))  # no Tune run at all

    # an unfinished trial continues from its own checkpoints; the finished one is left alone
    (out / "s1" / run_folder.DONE_MARKER).unlink()
    (out / "s1" / "final_model.zip").unlink()
    s0 = {p: m for p, m in mtimes.items() if p.relative_to(out).parts[0] == "s0"}
    sweep.main(["--resume", str(out)])
    assert {p: p.stat().st_mtime_ns for p in s0} == s0
    log = (out / "s1" / sweep.LOG_FILE).read_text()
    assert "resuming from" in log and "ppo_512_steps.zip" in log
    assert (out / "s1" / "final_model.zip").is_file()
    assert [r["status"] for r in read_csv(out / "trials.csv")] == ["done", "done"]
    assert "python -m agents.sweep --resume" in (out / "summary.md").read_text()

