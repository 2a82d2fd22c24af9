"""agents.evaluate.aggregate (IQM, stratified bootstrap intervals, probability of improvement)
and ``python -m agents.evaluate --runs`` on two tiny runs of agents.train."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents import evaluate as ev
from agents import run_folder
from agents.evaluate import runs as ev_runs
from agents.evaluate import seeds as ev_seeds
from agents.evaluate.aggregate import (
    aggregate,
    bootstrap_ci,
    iqm,
    iqm_band,
    probability_of_improvement,
    probability_of_improvement_ci,
)
from agents.tasks import task_spec
from earthworm_gym import pretrained

STEPS = 30  # control steps per evaluation episode in these tests
K = 2  # evaluation episodes


def _quiet(*args, **kwargs) -> None:
    pass


# ----------------------------------------------------------------------------- IQM
def test_iqm_of_known_lists() -> None:
    assert iqm(np.arange(1, 9)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert iqm([8, 1, 7, 2, 6, 3, 5, 4]) == pytest.approx(4.5)  # order does not matter
    # outliers at both ends are dropped: sorted [-1000, 1, 2, 3, 4, 5, 6, 1e6] -> 2..5
    assert iqm([1e6, 1, 2, 3, 4, 5, 6, -1000]) == pytest.approx(3.5)
    assert iqm([1, 2, 3, 4, 100]) == pytest.approx(3.0)  # n = 5: floor(5/4) = 1 cut each end
    assert iqm([1, 2, 10]) == pytest.approx(13 / 3)  # n < 4: nothing cut, the mean
    assert iqm([7.0]) == 7.0
    # rliable's (n_runs, n_tasks) scores: the IQM over all of them together
    assert iqm(np.arange(1, 9).reshape(4, 2)) == pytest.approx(4.5)
    # along an axis: one IQM per column
    np.testing.assert_allclose(iqm(np.c_[np.arange(1, 9), 10 * np.arange(1, 9)], axis=0),
                               [4.5, 45.0])
    with pytest.raises(ValueError, match="no scores"):
        iqm([])
    with pytest.raises(ValueError, match="not finite"):
        iqm([1.0, math.nan])


def test_iqm_equals_scipy_trim_mean() -> None:
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(0)
    for n in range(1, 40):
        x = rng.standard_cauchy(n)
        assert iqm(x) == pytest.approx(stats.trim_mean(x, 0.25), rel=1e-12, abs=1e-12)
    x = rng.normal(size=(7, 3))
    assert iqm(x) == pytest.approx(stats.trim_mean(x, 0.25, axis=None), rel=1e-12)


def test_iqm_matches_a_sort_and_slice_reference() -> None:
    """Independent of scipy: sort, drop int(0.25 n) at each end, average."""
    rng = np.random.default_rng(1)
    for n in range(1, 30):
        x = rng.exponential(size=n)
        cut = int(0.25 * n)
        assert iqm(x) == pytest.approx(float(np.mean(sorted(x)[cut:n - cut])), rel=1e-12)


# ----------------------------------------------------------------------------- bootstrap
def test_bootstrap_interval_shrinks_with_more_samples() -> None:
    rng = np.random.default_rng(2)
    widths = []
    for n in (10, 100, 1000):
        lo, hi = bootstrap_ci(rng.normal(0.0, 1.0, n), iqm, reps=500, rng=3)
        assert lo <= hi
        widths.append(hi - lo)
    assert widths[0] > widths[1] > widths[2] > 0
    # the width scales about as 1 / sqrt(n): a factor sqrt(10) ~ 3.2 per step, give or take
    assert 2.0 < widths[0] / widths[1] < 5.0 and 2.0 < widths[1] / widths[2] < 5.0


def test_bootstrap_interval_covers_the_mean_about_95_percent() -> None:
    """200 seeded repetitions of n = 30 normal samples; the 95 % percentile interval of the
    mean (and of the IQM, the same for a symmetric distribution) should contain it in
    about 95 % of them.

    Tolerance: the percentile bootstrap of a mean of n = 30 normal samples covers about
    P(|t_29| < 1.96 sqrt(29/30)) = 93.6 % (the bootstrap uses the plug-in variance and
    normal quantiles), and 200 repetitions add a binomial standard deviation of
    sqrt(0.95 * 0.05 / 200) = 1.5 %; [88 %, 98.5 %] is 3.5 standard deviations around
    93.6 % (the test is seeded, so it is deterministic; the range says what it checks).
    """
    rng = np.random.default_rng(4)
    mu, n, reps = 5.0, 30, 1000
    hits = {"mean": 0, "iqm": 0}
    widths = []
    stats = {"mean": lambda r: np.mean(r, axis=1), "iqm": lambda r: iqm(r, axis=1)}
    for _ in range(200):
        x = rng.normal(mu, 2.0, n)
        for name, stat in stats.items():
            lo, hi = bootstrap_ci(x, stat, reps=reps, rng=rng, batched=True)
            hits[name] += lo <= mu <= hi
            if name == "mean":
                widths.append(hi - lo)
    for name, h in hits.items():
        assert 0.88 <= h / 200 <= 0.985, (name, h)
    # the mean's interval is about 2 * 1.96 * sigma / sqrt(n) wide
    assert np.mean(widths) == pytest.approx(2 * 1.96 * 2.0 / math.sqrt(n), rel=0.1)


def test_bootstrap_is_stratified_and_reproducible() -> None:
    rng = np.random.default_rng(5)
    col = rng.normal(size=12)
    scores = np.c_[col, col]  # two tasks with the same runs' scores
    # strata: each task resampled on its own, so the columns come apart
    gap = lambda s: float(np.max(np.abs(s[:, 0] - s[:, 1])))  # noqa: E731
    assert bootstrap_ci(scores, gap, reps=200, rng=0)[1] > 0
    # runs: whole rows, the columns stay equal in every resample
    assert bootstrap_ci(scores, gap, reps=200, rng=0, resample="runs") == (0.0, 0.0)
    # a task's values never leak into another's
    two = np.c_[np.zeros(6), np.ones(6)]
    assert bootstrap_ci(two, lambda s: float(np.mean(s[:, 1])), reps=100, rng=0) == (1.0, 1.0)
    # same seed, same interval; batched, the same again; one run: the point itself
    assert bootstrap_ci(col, iqm, rng=7) == bootstrap_ci(col, iqm, rng=7)
    assert bootstrap_ci(col, lambda r: iqm(r, axis=1), rng=7, batched=True) == pytest.approx(
        bootstrap_ci(col, iqm, rng=7), rel=1e-12)
    assert bootstrap_ci(scores, lambda r: iqm(r.reshape(len(r), -1), axis=1), reps=300, rng=2,
                        batched=True) == pytest.approx(bootstrap_ci(scores, iqm, reps=300, rng=2))
    assert bootstrap_ci([3.0], iqm, rng=0) == (3.0, 3.0)
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_ci(col, iqm, confidence=1.5)
    with pytest.raises(ValueError, match="resample"):
        bootstrap_ci(col, iqm, resample="tasks")
    with pytest.raises(ValueError, match="not finite"):
        bootstrap_ci([1.0, math.nan], iqm)


# ----------------------------------------------------------------------------- improvement
def test_probability_of_improvement() -> None:
    rng = np.random.default_rng(6)
    x = rng.integers(0, 4, 15).astype(float)  # with many ties
    assert probability_of_improvement(x, x) == 0.5
    assert probability_of_improvement(x, x.copy()[::-1]) == 0.5
    assert probability_of_improvement([5, 6, 7], [1, 2]) == 1.0
    assert probability_of_improvement([1, 2], [5, 6, 7]) == 0.0
    # by hand: x = 1, 2, 2, 4 against y = 2, 3: 1 loses both; each 2 ties one (1/2) and
    # loses one; 4 wins both: U = 0 + 1/2 + 1/2 + 2 = 3, over n m = 8 pairs
    assert probability_of_improvement([1, 2, 2, 4], [2, 3]) == pytest.approx(3 / 8)
    # tasks are averaged: task 1 disjoint (1.0), task 2 the case above (3/8)
    xs = np.array([[10, 1], [11, 2], [12, 2], [13, 4]], dtype=float)
    ys = np.array([[0, 2], [1, 3]], dtype=float)
    assert probability_of_improvement(xs, ys) == pytest.approx((1.0 + 3 / 8) / 2)
    # -inf (a failure) loses to any number and ties another failure
    assert probability_of_improvement([-np.inf, 5.0], [-np.inf]) == pytest.approx(0.75)
    with pytest.raises(ValueError, match="NaN"):
        probability_of_improvement([1.0, math.nan], [1.0])
    with pytest.raises(ValueError, match="tasks"):
        probability_of_improvement(np.ones((2, 2)), np.ones((2, 3)))


def test_probability_of_improvement_equals_mann_whitney() -> None:
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(7)
    x, y = rng.integers(0, 6, 9).astype(float), rng.integers(0, 6, 7).astype(float)
    u = stats.mannwhitneyu(x, y, alternative="greater").statistic
    assert probability_of_improvement(x, y) == pytest.approx(u / (9 * 7), rel=1e-12)


def test_probability_of_improvement_interval() -> None:
    assert probability_of_improvement_ci([5, 6, 7], [1, 2], reps=200, rng=0) == (1.0, 1.0)
    rng = np.random.default_rng(8)
    x, y = rng.normal(0.5, 1, 20), rng.normal(0, 1, 20)
    p = probability_of_improvement(x, y)
    lo, hi = probability_of_improvement_ci(x, y, reps=500, rng=1)
    assert 0.0 <= lo < p < hi <= 1.0
    xs = np.c_[x, x + 0.1]  # whole runs resampled: the same rows for both columns
    lo_r, hi_r = probability_of_improvement_ci(xs, np.c_[y, y], reps=500, rng=1,
                                               resample="runs")
    assert lo_r < probability_of_improvement(xs, np.c_[y, y]) < hi_r


# ----------------------------------------------------------------------------- aggregate
def test_aggregate_of_per_seed_values() -> None:
    a = aggregate([3, 1, 2, 8, 7, 4, 6, 5, math.nan], reps=500, rng=0)
    assert (a["n"], a["n_undefined"]) == (8, 1)
    assert a["mean"] == pytest.approx(4.5) and a["median"] == pytest.approx(4.5)
    assert a["iqm"] == pytest.approx(4.5) and (a["min"], a["max"]) == (1.0, 8.0)
    lo, hi = a["iqm_ci"]
    assert 1.0 <= lo < 4.5 < hi <= 8.0
    assert a["confidence"] == 0.95 and a["reps"] == 500
    none = aggregate([math.nan, math.nan])
    assert none["n"] == 0 and none["n_undefined"] == 2 and math.isnan(none["iqm"])


def test_iqm_band_of_curves() -> None:
    rng = np.random.default_rng(9)
    curves = rng.normal(size=(6, 5)) + np.arange(5)
    mid, lo, hi = iqm_band(curves, reps=300, rng=0)
    np.testing.assert_allclose(mid, [iqm(curves[:, j]) for j in range(5)])
    assert mid.shape == lo.shape == hi.shape == (5,)
    assert np.all(lo <= mid + 1e-12) and np.all(mid <= hi + 1e-12)


def test_improvement_over_baselines_lower_is_better_with_failures() -> None:
    """Turn (time to goal, lower is better): a failed episode (NaN) loses to any success and
    ties another failure; the best baseline has the most successes, then the best mean."""
    spec = task_spec("turn")
    nan = math.nan

    def row(name: str, times: list[float]) -> dict:
        per = {k: [1.0] * len(times) for k in spec.metric_keys}
        per["time_to_goal_s"] = times
        ok = [t for t in times if not math.isnan(t)]
        return {"policy": name, "label": name, "episodes": len(times), "per_episode": per,
                "mean": {k: float(np.mean(ok)) if k == "time_to_goal_s" and ok else 1.0
                         for k in spec.metric_keys},
                "n_valid": {k: len(ok) if k == "time_to_goal_s" else len(times)
                            for k in spec.metric_keys}}

    seeds = [row("learned", [1.0, nan]), row("learned", [0.4, 2.0])]
    lucky, steady = row("lucky", [0.5, nan]), row("steady", [2.0, 1.5])
    agg = ev_seeds._model_aggregates(spec, "dynamic", seeds, [lucky, steady], 200, 0.95,
                                     np.random.default_rng(0))
    assert agg["best_baseline"] == "steady"  # 2 successes beat a faster single one
    p = {b["policy"]: b for b in agg["baselines"]}
    # steady: run 1 wins episode 0 (1 < 2), fails 1; run 2 wins 0 (0.4 < 2), loses 1 (2 > 1.5)
    assert p["steady"]["p_improvement"] == pytest.approx(0.5)
    assert p["steady"]["p_improvement_per_seed"] == pytest.approx([0.5, 0.5])
    # lucky: run 1 loses 0 (1 > 0.5), ties the failures of 1; run 2 wins both
    assert p["lucky"]["p_improvement"] == pytest.approx(0.625)
    assert [r["p_beats_best_baseline"] for r in seeds] == pytest.approx([0.5, 0.5])
    assert p["lucky"]["iqm"] == 0.5 and p["lucky"]["n_valid"] == 1
    assert agg["metrics"]["time_to_goal_s"]["iqm"] == pytest.approx(np.mean([1.0, 1.2]))


# ----------------------------------------------------------------------------- --runs
@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory, tiny_straight_config: Path) -> Path:
    """Two runs of agents.train (training seeds 0 and 1), 256 steps each, on a tiny
    Straight config with a gait clock, in one folder as a sweep writes them."""
    from agents.train import load_config, train

    sweep = tmp_path_factory.mktemp("runs") / "sweep"
    for s in (0, 1):
        train(load_config(tiny_straight_config, {"train": {"seed": s}}), sweep / f"s{s}")
    (sweep / "_tune").mkdir()  # Ray Tune's records: not a run, ignored
    return sweep


def _per_seed_table(md: str, model: str) -> list[list[str]]:
    lines = md.splitlines()
    start = lines.index(f"## {model} model")
    head = next(i for i in range(start, len(lines)) if lines[i].startswith("| run | seed |"))
    rows = []
    for ln in lines[head + 2:]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip().strip("|").split("|")])
    return rows


def test_runs_end_to_end(tiny_runs, tmp_path, capsys) -> None:
    out = tmp_path / "out"
    status = ev.main(["--task", "straight", "--runs", str(tiny_runs), "--episodes", str(K),
                      "--max-episode-steps", str(STEPS), "--no-search", "--out", str(out),
                      "--bootstrap-reps", "300"])
    assert status == 0
    for name in ("runs_straight.md", "runs_straight.json", "learning_curves_straight.png",
                 "intervals_straight.png"):
        assert (out / name).is_file(), name
    res = json.loads((out / "runs_straight.json").read_text())  # strict JSON
    spec = task_spec("straight")
    key = spec.headline[0]
    rows = res["per_seed"]
    assert [(r["run"], r["seed"], r["model"]) for r in rows] == [("s0", 0, "dynamic"),
                                                                 ("s1", 1, "dynamic")]
    assert res["seeds"] == [0, 1] and res["episodes"] == K
    for r in rows:
        assert len(r["per_episode"][key]) == K and r["steps"] == [STEPS] * K
        assert r["mean"][key] == pytest.approx(np.mean(r["per_episode"][key]))
        assert r["period_s"] == 3.0  # the gait clock of the config
    assert [b["policy"] for b in res["baselines"]] == ["rectilinear", "sidewinding", "cmaes",
                                                       "table"]
    assert res["config_differences"] == {}

    agg = res["aggregates"]["dynamic"]
    values = [r["mean"][key] for r in rows]
    a = agg["metrics"][key]
    assert a["iqm"] == pytest.approx(iqm(values), rel=1e-12)
    assert a["mean"] == pytest.approx(np.mean(values)) and a["n"] == 2
    assert min(values) - 1e-12 <= a["iqm_ci"][0] <= a["iqm_ci"][1] <= max(values) + 1e-12
    assert set(agg["metrics"]) == set(spec.metric_keys)

    # probability of improvement: per episode, paired by episode seed, higher is better
    best = agg["best_baseline"]
    base = {b["policy"]: b for b in res["baselines"]}
    assert best == max(base, key=lambda n: base[n]["mean"][key])
    y = np.array(base[best]["per_episode"][key])
    x = np.array([r["per_episode"][key] for r in rows])
    by_hand = np.mean((x > y) + 0.5 * (x == y))
    b_best = next(b for b in agg["baselines"] if b["policy"] == best)
    assert b_best["p_improvement"] == pytest.approx(by_hand)
    assert [r["p_beats_best_baseline"] for r in rows] == pytest.approx(
        list(np.mean((x > y) + 0.5 * (x == y), axis=1)))
    lo, hi = b_best["p_improvement_ci"]
    assert 0.0 <= lo <= b_best["p_improvement"] <= hi <= 1.0

    # the per-seed table holds the JSON's rows
    md = (out / "runs_straight.md").read_text()
    table = _per_seed_table(md, "dynamic")
    fmts = {k: f for k, _, f in spec.metrics}
    assert [c[:2] for c in table] == [["s0", "0"], ["s1", "1"]]
    for cells, r in zip(table, rows, strict=True):
        assert cells[2] == format(r["mean"][key], fmts[key])
        assert len(cells) == 3 + len(spec.metrics)
    assert "| **speed (mm/s)** | 2 |" in md
    assert "# straight: results over 2 training seeds" in capsys.readouterr().out

    # learning curves from evaluations.csv: two evaluations per run
    curves = res["learning_curves"]
    assert curves["metric"] == "speed_mm_s" and [len(c["wall_s"]) for c in curves["runs"]] == [2, 2]


def test_runs_evaluate_as_the_single_policy_path(tiny_runs) -> None:
    """A run's per-seed row is what ``--policy RUN/best_model.zip`` gives, and the
    baselines are the same; run folders given one by one keep their order."""
    res = ev.evaluate_runs("straight", [tiny_runs / "s1", tiny_runs / "s0"], K, search=False,
                           max_episode_steps=STEPS, reps=100, log=_quiet, command="test")
    assert [r["run"] for r in res["per_seed"]] == ["s1", "s0"]
    single = ev.evaluate_task("straight", tiny_runs / "s1" / "best_model.zip", K, search=False,
                              max_episode_steps=STEPS, log=_quiet, command="test")
    learned = ev.json_safe(single["rows"][0])
    assert res["per_seed"][0]["per_episode"] == learned["per_episode"]
    assert [b["per_episode"] for b in res["baselines"]] == [
        ev.json_safe(r)["per_episode"] for r in single["rows"][1:]]
    assert res["files"] == {}


def test_runs_check_physics_dt_checks_every_seed(tiny_runs, tmp_path) -> None:
    """``--runs --check-physics-dt``: one check row per run, on the evaluation's episodes,
    its factor-1 values the run's per-seed row, its factor-4 values the single-policy
    check's; the report holds the per-seed table."""
    out = tmp_path / "out"
    assert ev.main(["--task", "straight", "--runs", str(tiny_runs), "--episodes", str(K),
                    "--max-episode-steps", str(STEPS), "--no-search", "--out", str(out),
                    "--seed", "20000", "--bootstrap-reps", "50", "--check-physics-dt"]) == 0
    res = json.loads((out / "runs_straight.json").read_text())
    key = task_spec("straight").headline[0]
    check = res["physics_dt_check"]
    assert [(c["run"], c["seed"], c["model"]) for c in check] == [("s0", 0, "dynamic"),
                                                                  ("s1", 1, "dynamic")]
    for c, row in zip(check, res["per_seed"], strict=True):
        assert [e["seed"] for e in c["episodes"]] == [20000, 20001]
        assert [e["factor_1"] for e in c["episodes"]] == row["per_episode"][key]
        assert c["factor_1"] == pytest.approx(row["mean"][key])
    single = ev.evaluate_task("straight", tiny_runs / "s1" / "best_model.zip", K, seed=20000,
                              search=False, max_episode_steps=STEPS, check_physics_dt=True,
                              log=_quiet, command="test")
    assert ev.json_safe(single["physics_dt_check"][0])["episodes"] == check[1]["episodes"]
    md = (out / "runs_straight.md").read_text()
    assert "## physics_dt check" in md and "reset seeds 20000..20001" in md
    assert "| s1 | 1 | dynamic |" in md
    assert ev.main(["--task", "straight", "--runs", str(tiny_runs), "--episodes", "1",
                    "--max-episode-steps", "4", "--no-search", "--bootstrap-reps", "20",
                    "--out", str(tmp_path / "plain")]) == 0
    plain = json.loads((tmp_path / "plain" / "runs_straight.json").read_text())
    assert plain["physics_dt_check"] is None


def _fake_run(folder: Path, config: dict | None = None,
              files: tuple[str, ...] = run_folder.RUN_FILES) -> Path:
    folder.mkdir(parents=True)
    for f in files:
        (folder / f).write_text("")
    if config is not None:
        (folder / "config.yaml").write_text(yaml.safe_dump(config))
    return folder


def test_find_runs_and_bad_folders(tmp_path) -> None:
    sweep = tmp_path / "sweep"
    for name in ("s10", "s2", "s1"):
        _fake_run(sweep / name)
    (sweep / "_tune").mkdir()
    assert [r.path.name for r in ev.find_runs([sweep])] == ["s1", "s2", "s10"]
    assert [r.path for r in ev.find_runs([sweep / "s2", sweep / "s1"])] == [sweep / "s2", sweep / "s1"]
    with pytest.raises(ValueError, match="given twice"):
        ev.find_runs([sweep, sweep / "s1"])
    empty = tmp_path / "empty"
    (empty / "sub").mkdir(parents=True)
    with pytest.raises(ValueError, match=f"'{empty}' is neither a run folder"):
        ev.find_runs([empty])
    with pytest.raises(ValueError, match="is not a folder"):
        ev.find_runs([tmp_path / "missing"])
    partial = _fake_run(tmp_path / "partial", files=("config.yaml", "evaluations.csv"))
    with pytest.raises(ValueError, match=f"'{partial}' has no best_model.zip, best_vecnormalize"):
        ev.find_runs([partial])
    # a folder of agents.sweep: every trial must have finished
    (sweep / run_folder.SWEEP_STATE_FILE).write_text("{}")
    for name in ("s1", "s2"):
        (sweep / name / run_folder.DONE_MARKER).write_text("{}")
    with pytest.raises(ValueError, match="trial\\(s\\) s10 not finished"):
        ev.find_runs([sweep])
    (sweep / "s10" / run_folder.DONE_MARKER).write_text("{}")
    assert len(ev.find_runs([sweep])) == 3


def test_policies_of_several_folders_keep_apart_as_the_tables_label_them(tmp_path) -> None:
    """labelled_policy_zips: runs of the same name in two folders get ``parent/name`` (the
    tables' labels), a unique name stays bare, a model zip is its stem; two labels that
    still coincide, or one run given twice, are refused."""
    from agents.evaluate.runs import labelled_policy_zips, policy_zips

    for sweep, names in (("a", ("s0", "s1")), ("b", ("s0",))):
        for name in names:
            _fake_run(tmp_path / sweep / name)
    zip_path = tmp_path / "other" / "model.zip"
    zip_path.parent.mkdir()
    zip_path.write_text("")
    zips = labelled_policy_zips([tmp_path / "a", tmp_path / "b", zip_path])
    assert zips == {"a/s0": tmp_path / "a" / "s0" / "best_model.zip",
                    "s1": tmp_path / "a" / "s1" / "best_model.zip",
                    "b/s0": tmp_path / "b" / "s0" / "best_model.zip", "model": zip_path}
    assert policy_zips(tmp_path / "a") == {"s0": tmp_path / "a" / "s0" / "best_model.zip",
                                              "s1": tmp_path / "a" / "s1" / "best_model.zip"}
    _fake_run(tmp_path / "c" / "a" / "s0")  # parent a again: a/s0 twice
    with pytest.raises(ValueError, match="two have the same label"):
        labelled_policy_zips([tmp_path / "a", tmp_path / "c" / "a"])
    with pytest.raises(ValueError, match="given twice"):
        labelled_policy_zips([tmp_path / "a", tmp_path / "a" / "s1"])


def test_a_shipped_task_folder_is_the_runs_of_its_seeds() -> None:
    """``--runs earthworm_gym/pretrained/turn``: the five shipped seeds, each a run of the
    folder's config with its own training seed; the folder's evaluation log is the seed
    its config names (the others' logs are not shipped)."""
    folder = pretrained.policy_dir("turn")
    runs = ev.find_runs([folder])
    assert [r.path.name for r in runs] == ["s0", "s1", "s2", "s3", "s4"]
    assert [r.seed for r in runs] == [0, 1, 2, 3, 4]
    assert [r.evaluations for r in runs] == [folder / "evaluations.csv"] + [None] * 4
    for r in runs:
        assert (r.model, r.vecnormalize) == pretrained.seed_paths("turn")[r.path.name]
        assert r.load_config().train.seed == r.seed
        assert r.load_config().env.id == task_spec("turn").env_id
    seed0 = ev_runs._read_run(task_spec("turn"), runs[0], "s0")
    assert len(seed0.evaluations) == seed0.timesteps.size == 50  # its training log
    assert ev_runs._read_run(task_spec("turn"), runs[1], "s1").timesteps.size == 0


def test_runs_cli_aggregates_the_shipped_turn_seeds(tmp_path) -> None:
    """``--runs earthworm_gym/pretrained/turn`` evaluates every shipped seed's own model
    (its per-seed row equals ``--policy seeds/s<k>/model.zip``, episode for episode) and
    aggregates them; the learning curves hold the one shipped log."""
    out = tmp_path / "out"
    status = ev.main(["--task", "turn", "--runs", str(pretrained.policy_dir("turn")),
                      "--episodes", "1", "--max-episode-steps", str(STEPS), "--no-search",
                      "--out", str(out), "--bootstrap-reps", "100", "--processes", "1"])
    assert status == 0
    res = json.loads((out / "runs_turn.json").read_text())
    seeds = pretrained.seed_paths("turn")
    assert [(r["run"], r["seed"]) for r in res["per_seed"]] == [(f"s{k}", k) for k in range(5)]
    assert [r["learned"]["path"] for r in res["runs"]] == [str(m) for m, _ in seeds.values()]
    assert [r["learned"]["vecnormalize"] for r in res["runs"]] == [str(v) for _, v in seeds.values()]
    # each seed's row is its model evaluated on its own, on the same episode
    for row in res["per_seed"]:
        single = ev.evaluate_task("turn", seeds[row["run"]][0], 1, search=False,
                                  max_episode_steps=STEPS, log=_quiet, command="test")
        assert row["per_episode"] == ev.json_safe(single["rows"][0])["per_episode"], row["run"]
    # ... and the seeds' models differ (a row read from the wrong model would show)
    heading = [r["per_episode"]["final_heading_error_deg"][0] for r in res["per_seed"]]
    assert len(set(heading)) == 5, heading
    agg = res["aggregates"]["dynamic"]["metrics"]["final_heading_error_deg"]
    assert agg["n"] == 5 and agg["iqm"] == pytest.approx(iqm(heading), rel=1e-12)
    # success is defined on every episode (30 steps are too short for a time to goal)
    assert res["aggregates"]["dynamic"]["metrics"]["success_rate"]["n"] == 5
    curves = res["learning_curves"]  # seed 0's shipped log: 50 evaluations
    assert [len(c["wall_s"]) for c in curves["runs"]] == [50, 0, 0, 0, 0]
    md = (out / "runs_turn.md").read_text()
    assert [c[:2] for c in _per_seed_table(md, "dynamic")] == [[f"s{k}", str(k)] for k in range(5)]
    first = next(i for i, r in enumerate(curves["runs"][0]["values"]) if r >= 0.95)
    assert curves["runs"][0]["steps_to_threshold"] == curves["runs"][0]["timesteps"][first]
    assert f"| s0 | 0 | 1 | {curves['runs'][0]['timesteps'][first]:g} |" in md
    assert all(f"| s{k} | {k} | no log | | |" in md for k in range(1, 5))


def test_runs_of_another_task_or_environment_are_refused(tiny_runs, tmp_path) -> None:
    cfg = yaml.safe_load((tiny_runs / "s0" / "config.yaml").read_text())
    turn = _fake_run(tmp_path / "turn_run", {**cfg, "env": {**cfg["env"],
                                                            "id": "earthworm_gym/Waypoint-v0"}})
    with pytest.raises(ValueError, match=f"run '{turn}' is for 'earthworm_gym/Waypoint-v0'"):
        ev.evaluate_runs("straight", [tiny_runs / "s0", turn], K, search=False, log=_quiet)
    other = tmp_path / "dt"
    shutil.copytree(tiny_runs / "s1", other)
    cfg["env"]["kwargs"]["dt"] = 0.05
    (other / "config.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(ValueError, match=f"run '{other}' is evaluated on another environment"
                                         ".*differing: dt"):
        ev.evaluate_runs("straight", [tiny_runs / "s0", other], K, search=False, log=_quiet)


@pytest.mark.parametrize("extra, words", [
    (["--policy", "x.zip"], ["--runs", "--policy"]),
    (["--video"], ["--video"]),
])
def test_runs_cli_refuses_single_policy_options(extra, words, tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        ev.main(["--task", "straight", "--runs", str(tmp_path), *extra])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err


def test_runs_cli_bad_folder(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        ev.main(["--task", "straight", "--runs", str(tmp_path / "nowhere")])
    assert exc.value.code == 2
    assert "nowhere" in capsys.readouterr().err
