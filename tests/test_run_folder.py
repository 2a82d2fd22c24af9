"""agents.run_folder: the evaluations.csv schema, threshold crossings, shipped task folders
as runs, and agents.plot_learning_curves reading run folders through it."""

from __future__ import annotations

import csv
import shutil

import pytest

from agents import plot_learning_curves
from agents.run_folder import (
    Evaluation,
    EvaluationLog,
    RunSource,
    evaluation_columns,
    first_crossing,
    shipped_seed_runs,
)
from earthworm_gym import pretrained


def test_evaluation_log_writes_reads_and_trims(tmp_path) -> None:
    log = EvaluationLog(tmp_path / "evaluations.csv", "success_rate")
    log.start()
    assert log.read() == [] and log.last_wall() == 0.0
    rows = [Evaluation(96, 1.24, 0.123456, 0.5, 2.0), Evaluation(192, 2.5, -1.0, 1.0, 1.554)]
    for e in rows:
        log.append(e)
    log.start()  # an existing log keeps its rows
    with log.path.open(newline="") as fh:
        assert list(csv.reader(fh)) == [
            ["timesteps", "wall_s", "mean_reward", "success_rate", "mean_episode_s"],
            ["96", "1.2", "0.12346", "0.50000", "2.00"],  # wall to 0.1 s, means to 5 decimals
            ["192", "2.5", "-1.00000", "1.00000", "1.55"]]
    assert log.read() == [Evaluation(96, 1.2, 0.12346, 0.5, 2.0), Evaluation(192, 2.5, -1.0, 1.0, 1.55)]
    assert log.last_wall() == 2.5
    log.keep_until(100)  # a resume from the checkpoint at 96 steps
    assert [e.timesteps for e in log.read()] == [96]


def test_evaluation_log_refuses_other_columns_when_strict(tmp_path) -> None:
    path = tmp_path / "evaluations.csv"
    path.write_text("timesteps,wall_s,speed_mm_s\n8,0.5,3.0\n")
    with pytest.raises(ValueError, match="columns .* expected .*mean_reward"):
        EvaluationLog(path, "speed_mm_s").read()
    (e,) = EvaluationLog(path, "speed_mm_s").read(strict=False)  # evaluation reads what it needs
    assert (e.timesteps, e.wall_s, e.metric) == (8, 0.5, 3.0)
    with pytest.raises(ValueError, match="training metric 'success_rate'"):
        EvaluationLog(path, "success_rate").read(strict=False)


def test_first_crossing() -> None:
    rows = [Evaluation(k, float(k), 0.0, m, 1.0) for k, m in ((1, 0.5), (2, 0.95), (3, 1.0))]
    assert first_crossing(rows, 0.95) is rows[1]
    assert first_crossing(rows, 1.5) is None and first_crossing(rows, None) is None


@pytest.mark.parametrize("task", [t for t in pretrained.TASKS if pretrained.seed_paths(t)])
def test_every_shipped_folder_with_seeds_is_runs(task) -> None:
    """Each shipped seed is a run of the folder's config; the folder's log is the seed its
    config names, the one shipped as the default policy (the same files)."""
    folder = pretrained.policy_dir(task)
    runs = shipped_seed_runs(folder)
    assert runs is not None
    assert [r.path.name for r in runs] == list(pretrained.seed_paths(task))
    assert all(r.missing() == [] for r in runs)
    (logged,) = [r for r in runs if r.evaluations is not None]
    assert logged.seed == logged.load_config().train.seed
    assert logged.evaluations == folder / "evaluations.csv"
    assert logged.model.read_bytes() == pretrained.model_path(task).read_bytes()
    assert logged.vecnormalize.read_bytes() == (folder / "vecnormalize.pkl").read_bytes()


def test_shipped_folder_runs_and_what_is_not_one(tmp_path) -> None:
    folder = pretrained.policy_dir("turn")
    runs = shipped_seed_runs(folder)
    assert runs is not None and [r.seed for r in runs] == [0, 1, 2, 3, 4]
    # a copy without seed 3's statistics: the run names the file it lacks
    copy = tmp_path / "turn"
    shutil.copytree(folder, copy)
    (copy / "seeds" / "s3" / "vecnormalize.pkl").unlink()
    assert [r.missing() for r in shipped_seed_runs(copy)] == [[], [], [], ["vecnormalize.pkl"], []]
    shutil.rmtree(copy / "seeds")
    assert shipped_seed_runs(copy) is None  # the default policy alone is not a seed folder
    assert shipped_seed_runs(pretrained.policy_dir("turn_v0")) is None  # no seeds shipped
    run = RunSource.of_run(tmp_path / "empty")
    assert run.missing() == ["config.yaml", "best_model.zip", "best_vecnormalize.pkl",
                             "evaluations.csv"]


def test_plot_learning_curves_reads_the_run_folder(tmp_path, capsys) -> None:
    """The shipped Turn-v1 log, read through agents.run_folder: every row, and the first
    crossing of the threshold printed as the CSV has it."""
    folder = pretrained.policy_dir("turn")
    task, metric, rows = plot_learning_curves.read_run(folder)
    assert (task, metric) == ("turn", "success_rate")
    with (folder / "evaluations.csv").open(newline="") as fh:
        raw = list(csv.DictReader(fh))
    assert list(raw[0]) == evaluation_columns(metric)
    assert [e.timesteps for e in rows] == [int(r["timesteps"]) for r in raw]
    hit = next(r for r in raw if float(r["success_rate"]) >= 0.95)
    out = tmp_path / "curves.png"
    plot_learning_curves.main([str(folder), "--threshold", "turn=0.95", "--out", str(out)])
    assert out.is_file()
    assert (f"turn: success_rate >= 0.95 first at {hit['timesteps']} steps, "
            f"{float(hit['wall_s']) / 60:.1f} min wall clock") in capsys.readouterr().out
    with pytest.raises(ValueError, match="evaluations.csv' does not exist"):
        plot_learning_curves.read_run(tmp_path)


def _fake_model(path, steps: int) -> None:
    """A zip that reads as a stable-baselines3 model saved at ``steps`` (``model_steps``)."""
    import json
    import zipfile

    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("data", json.dumps({"num_timesteps": steps}))


def test_checkpoints_keep_and_restore_the_best_model(tmp_path) -> None:
    """A checkpoint's copy of the best model is restored; without one (no best model yet
    at its step, or a run begun before checkpoints kept one), a best model saved after the
    checkpoint is removed and an earlier one kept."""
    from agents.run_folder import RunFolder, model_steps

    run = RunFolder(tmp_path)
    run.keep_best(32)  # no best model yet: nothing kept
    assert not run.checkpoint(32).has_best()
    _fake_model(run.best_model, 64)
    run.best_vecnormalize.write_bytes(b"stats at 64")
    run.keep_best(96)
    assert run.checkpoint(96).has_best()
    _fake_model(run.best_model, 160)  # a later evaluation's best
    run.best_vecnormalize.write_bytes(b"stats at 160")
    run.restore_best(run.checkpoint(96))
    assert model_steps(run.best_model) == 64 and run.best_vecnormalize.read_bytes() == b"stats at 64"
    run.restore_best(run.checkpoint(128))  # no copy; the best model (64) is older: kept
    assert model_steps(run.best_model) == 64
    run.restore_best(run.checkpoint(32))  # no copy; the best model (64) is newer: removed
    assert not run.best_model.exists() and not run.best_vecnormalize.exists()
    # the copies are not checkpoints; agents.evaluate pairs them as they are paired here
    _fake_model(run.checkpoint(96).model, 96)
    assert [c.steps for c in run.checkpoints()] == [96]
    from agents.evaluate import vecnormalize_path

    for c in (run.checkpoint(96), run.checkpoint(7)):
        assert vecnormalize_path(c.model) == c.vecnormalize
        assert vecnormalize_path(c.best_model) == c.best_vecnormalize
