"""Results over training seeds: ``python -m agents.evaluate --task T --runs DIR [DIR ...]``.

Every run's best model is evaluated on the same episodes as the hand-designed baselines,
and the per-seed results are aggregated as Agarwal et al. 2021 recommend
(:mod:`agents.evaluate.aggregate`).

Runs. A DIR with a ``config.yaml`` is one run (a folder written by ``agents.train``); any
other DIR is a sweep folder (``agents.sweep``), whose subfolders with a ``config.yaml``
are its runs (in name order, ``s2`` before ``s10``; ``_tune/`` and other folders are
ignored). Each run needs ``config.yaml`` (for this task), ``best_model.zip``,
``best_vecnormalize.pkl`` and ``evaluations.csv``; in a folder of ``agents.sweep``
(``sweep.json``) every trial must be finished (``done.json``): a seed left out silently
would bias the aggregate. Missing files, a folder that is neither, a run of another
task, a run given twice, or runs whose evaluation environments differ in what defines an
episode (robot, control period, task arguments; the observation and reward arguments of
:data:`NOT_EPISODE_KWARGS` may differ) raise ``ValueError`` naming the path.

Evaluation. As :func:`~agents.evaluate.evaluate_task` with ``--policy
RUN/best_model.zip``: each run's policy with its ``best_vecnormalize.pkl`` and the
environment arguments of its ``config.yaml`` (without the domain randomisation), K
episodes seeded ``seed .. seed + K - 1``; the baselines once, in the first run's
environment, on the same episodes. A run's value of a metric ("per seed") is its mean
over the K episodes (episodes where it is undefined left out; undefined when no episode
defines it).

Aggregates, per model, over the N runs (their training seeds): for every metric of the
task, :func:`~agents.evaluate.aggregate.aggregate` of the per-seed values (mean, median,
IQM, min, max; the 95 % percentile interval of the IQM from a stratified bootstrap over
the seeds, one stratum: the task); seeds without a value are left out and counted.

Probability of improvement, per evaluation episode (not per seed), paired by episode
seed: ``P = (1 / (N K)) sum_{i, j} ([s(x_ij) > s(y_j)] + 1/2 [s(x_ij) = s(y_j)])`` over
runs i and episodes j, with ``x_ij`` run i's headline metric on episode j, ``y_j`` the
baseline's on the same episode, ``s(v) = v`` (higher is better) or ``-v`` (lower is
better), and an undefined value (the episode failed: no goal reached) worse than any
defined one, two undefined a tie. This is rliable's probability of improvement with the K
episodes as its tasks (Mann-Whitney U / (N * 1) per episode, averaged) and equals the
mean over the runs of each run's share of episodes it wins (the per-seed column). Its
interval: a bootstrap over the runs, whole runs resampled (their K episodes together,
since they come from one policy); the baselines are deterministic. Reported against
every baseline; "the best baseline" is the one with the most episodes defining the
headline metric (Turn, Waypoint: successes), then the best mean of it.

Learning curves: each run's training metric (``evaluations.csv``) against wall-clock
minutes, linearly interpolated on 100 points between the latest first evaluation and the
earliest last one (the span every run covers), with the IQM across runs and its pointwise
bootstrap band (whole curves resampled).

Outputs in ``--out``: ``runs_<task>.md``, ``runs_<task>.json``,
``learning_curves_<task>.png``, ``intervals_<task>.png``.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import re
import shlex
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.evaluate.aggregate import (
    aggregate,
    iqm,
    iqm_band,
    probability_of_improvement,
    probability_of_improvement_ci,
)
from agents.evaluate.baselines import Baseline
from agents.evaluate.evaluation import _check_models, _policies, _run_all, _Setup
from agents.evaluate.learned import LearnedPolicy, load_learned_policy
from agents.evaluate.plots import plot_intervals, plot_learning_curves
from agents.evaluate.reports import fmt, json_safe, write_report
from agents.evaluate.rollouts import observation_names
from agents.tasks import TaskSpec, task_spec
from earthworm_gym import checks
from earthworm_gym.params import RobotParams

__all__ = ["NOT_EPISODE_KWARGS", "RUN_FILES", "evaluate_runs", "find_runs",
           "format_runs_markdown"]

#: Files a run folder must hold.
RUN_FILES = ("config.yaml", "best_model.zip", "best_vecnormalize.pkl", "evaluations.csv")
#: ``agents.sweep``'s state file in a sweep folder and finished-trial marker
#: (``agents.sweep.STATE_FILE``, ``DONE_MARKER``; not imported, so that evaluating does
#: not depend on the sweep module).
SWEEP_STATE_FILE = "sweep.json"
SWEEP_DONE_MARKER = "done.json"
#: Environment arguments that change only what a policy observes or is rewarded, not the
#: episodes or their metrics: runs may differ in them and still share the baselines.
NOT_EPISODE_KWARGS = ("gait_clock_period", "include_pose", "ctrl_cost_weight",
                      "forward_reward_weight", "lateral_cost_weight", "heading_reward_weight",
                      "success_bonus", "progress_reward_weight", "reach_bonus",
                      "render_width", "render_height", "trail_length")
#: Points of the common wall-clock grid of the learning curves.
CURVE_POINTS = 100

Log = Callable[[str], Any]


@dataclasses.dataclass
class _Run:
    """One run folder: ``path``, its table ``label``, training ``seed``, resolved
    ``config`` (sections) and the rows of its ``evaluations.csv`` (``timesteps`` steps,
    ``wall_s`` s, ``values`` of the training metric), each (E,)."""

    path: Path
    label: str
    seed: int
    config: dict[str, dict[str, Any]]
    timesteps: np.ndarray
    wall_s: np.ndarray
    values: np.ndarray


# ----------------------------------------------------------------------------- finding runs
def _natural_key(path: Path) -> list[Any]:
    """Sort key: digits compared as numbers (``s2`` before ``s10``)."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def _check_run(run: Path) -> None:
    """``ValueError`` naming ``run`` and the files it lacks."""
    missing = [f for f in RUN_FILES if not (run / f).is_file()]
    if missing:
        raise ValueError(f"run folder {str(run)!r} has no {', '.join(missing)} (a run "
                         "written by agents.train holds them all)")


def find_runs(dirs: Sequence[str | Path]) -> list[Path]:
    """The run folders of ``dirs``: a run folder itself, or a sweep folder's runs.

    Parameters
    ----------
    dirs : folders; one with a ``config.yaml`` is a run, any other a sweep folder whose
        subfolders with a ``config.yaml`` are its runs (natural name order).

    Returns
    -------
    list of Path
        The runs, in the order given, each holding :data:`RUN_FILES`.

    Raises ``ValueError`` naming the path: not a folder, neither a run nor a sweep folder,
    a run lacking a file, an unfinished trial of an ``agents.sweep`` folder (no
    ``done.json``), the same run twice.
    """
    if not dirs:
        raise ValueError("no run folders given")
    runs: list[Path] = []
    seen: dict[Path, Path] = {}
    for d in map(Path, dirs):
        if not d.is_dir():
            raise ValueError(f"runs: {str(d)!r} is not a folder")
        if (d / "config.yaml").is_file():
            found = [d]
        else:
            found = sorted((p for p in d.iterdir() if p.is_dir() and (p / "config.yaml").is_file()),
                           key=_natural_key)
            if not found:
                raise ValueError(f"{str(d)!r} is neither a run folder (no config.yaml) nor a "
                                 "sweep folder (no subfolder with a config.yaml)")
            if (d / SWEEP_STATE_FILE).is_file():
                unfinished = [p.name for p in found if not (p / SWEEP_DONE_MARKER).is_file()]
                if unfinished:
                    raise ValueError(
                        f"sweep folder {str(d)!r}: trial(s) {', '.join(unfinished)} not finished "
                        f"(no {SWEEP_DONE_MARKER}); resume the sweep, or pass the finished run "
                        "folders one by one")
        for run in found:
            _check_run(run)
            key = run.resolve()
            if key in seen:
                raise ValueError(f"run {str(run)!r} given twice (also as {str(seen[key])!r})")
            seen[key] = run
            runs.append(run)
    return runs


def _labels(runs: Sequence[Path]) -> list[str]:
    """Table labels: the folder names, ``parent/name`` where names repeat."""
    names = [r.name for r in runs]
    return [f"{r.parent.name}/{r.name}" if names.count(r.name) > 1 else r.name for r in runs]


def _read_evaluations(path: Path, metric: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(timesteps, wall_s, ``metric``) of the rows of an ``evaluations.csv``, each (E,)."""
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    cols = reader.fieldnames or []
    if "timesteps" not in cols or "wall_s" not in cols or metric not in cols:
        raise ValueError(f"{str(path)!r}: columns {cols}, expected timesteps, wall_s and the "
                         f"task's training metric {metric!r}")
    try:
        data = np.array([[float(r["timesteps"]), float(r["wall_s"]), float(r[metric])]
                         for r in rows], dtype=np.float64).reshape(-1, 3)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{str(path)!r}: unreadable row ({exc})") from None
    return data[:, 0], data[:, 1], data[:, 2]


def _read_run(spec: TaskSpec, path: Path, label: str) -> _Run:
    """The config and learning curve of the run ``path``; ``ValueError`` naming it when
    its config is for another task."""
    from agents.train import load_config

    cfg = load_config(path / "config.yaml")
    if cfg["env"]["id"] != spec.env_id:
        raise ValueError(f"run {str(path)!r} is for {cfg['env']['id']!r}, not {spec.env_id!r} "
                         f"(task {spec.name!r}): evaluate each task's runs separately")
    steps, wall, values = _read_evaluations(path / "evaluations.csv", spec.training_metric[0])
    return _Run(path, label, int(cfg["train"]["seed"]), cfg, steps, wall, values)


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a.b.c": value}`` of nested mappings."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping) and v:
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _config_differences(runs: Sequence[_Run]) -> dict[str, list[Any]]:
    """Config keys (``section.key``) whose values differ between the runs, besides
    ``train.seed``: ``{key: [value of each run]}`` (None where a run lacks the key)."""
    flat = [json_safe(_flatten(r.config)) for r in runs]
    keys = sorted(set().union(*flat) - {"train.seed"})
    return {k: [f.get(k) for f in flat] for k in keys
            if any(f.get(k) != flat[0].get(k) for f in flat)}


def _episode_env(env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """What defines a run's evaluation episodes: its environment arguments (robot
    included) without :data:`NOT_EPISODE_KWARGS`, JSON-safe for comparison."""
    out = {k: v for k, v in env_kwargs.items() if k not in NOT_EPISODE_KWARGS}
    p = out.get("params")
    out["params"] = (p if p is not None else RobotParams.default()).to_dict()
    return json_safe(out)


# ----------------------------------------------------------------------------- evaluation
def _setup(spec: TaskSpec, models: tuple[str, ...], episodes: int, seed: int,
           max_episode_steps: int, env_kwargs: Mapping[str, Any]) -> _Setup:
    """The evaluation setup of one run's environment arguments (``params`` split off)."""
    kw = dict(env_kwargs)
    params = kw.pop("params", None) or RobotParams.default()
    return _Setup(spec, models, episodes, seed, max_episode_steps, kw, params)


def _check_observations(learned: LearnedPolicy, path: Path, names: Sequence[str]) -> None:
    """``ValueError`` unless the policy takes the environment's observations."""
    want = tuple(learned.model.observation_space.shape)
    if want != (len(names),):
        raise ValueError(f"policy {str(path)!r} takes observations of shape {want}, its "
                         f"config's environment gives ({len(names)},)")


def _ordered(values: Sequence[float | None], higher_is_better: bool) -> np.ndarray:
    """Per-episode headline values as "higher is better" scores: negated when lower is
    better, undefined (NaN, None: the episode failed) -> -inf, worse than any value."""
    v = np.array([math.nan if x is None else x for x in values], dtype=np.float64)
    s = v if higher_is_better else -v
    return np.where(np.isfinite(s), s, -np.inf)


def _best_baseline(rows: Sequence[Mapping[str, Any]], key: str, higher: bool
                   ) -> str | None:
    """The baseline with the most episodes defining ``key``, then the best mean of it
    (None when none defines it)."""
    ranked = [(r["n_valid"][key], r["mean"][key] if higher else -r["mean"][key], r["policy"])
              for r in rows if r["n_valid"][key] > 0]
    return max(ranked)[2] if ranked else None


def _model_aggregates(spec: TaskSpec, model: str, seed_rows: Sequence[Mapping[str, Any]],
                      base_rows: Sequence[Mapping[str, Any]], reps: int, confidence: float,
                      rng: np.random.Generator) -> dict[str, Any]:
    """Aggregates over the runs of one model; sets each seed row's
    ``p_beats_best_baseline``."""
    key, _, higher = spec.headline
    metrics = {k: aggregate([r["mean"][k] for r in seed_rows], reps, confidence, rng)
               for k in spec.metric_keys}
    x = np.stack([_ordered(r["per_episode"][key], higher) for r in seed_rows])  # (N, K)
    best = _best_baseline(base_rows, key, higher)
    baselines = []
    for b in base_rows:
        y = _ordered(b["per_episode"][key], higher)[None, :]  # (1, K)
        v = np.asarray(b["per_episode"][key], dtype=np.float64)
        ok = v[np.isfinite(v)]
        p = probability_of_improvement(x, y)
        ci = probability_of_improvement_ci(x, y, reps, confidence, rng, resample="runs")
        per_seed = [probability_of_improvement(x[i:i + 1], y) for i in range(len(x))]
        baselines.append({"policy": b["policy"], "label": b["label"], "mean": b["mean"][key],
                          "iqm": iqm(ok) if ok.size else math.nan,
                          "n_valid": b["n_valid"][key], "episodes": b["episodes"],
                          "p_improvement": p, "p_improvement_ci": list(ci),
                          "p_improvement_per_seed": per_seed})
        if b["policy"] == best:
            for r, ps in zip(seed_rows, per_seed, strict=True):
                r["p_beats_best_baseline"] = ps
    return {"model": model, "metrics": metrics, "best_baseline": best, "baselines": baselines}


def _curves(spec: TaskSpec, runs: Sequence[_Run], reps: int, confidence: float,
            rng: np.random.Generator) -> dict[str, Any]:
    """The learning curves of the runs, with the IQM and its band on the common grid
    (``grid_min`` etc. None when the runs' spans do not overlap)."""
    metric = spec.training_metric[0]
    threshold = getattr(spec, "threshold", None)
    per_run = []
    for r in runs:
        reach = np.flatnonzero(r.values >= threshold) if threshold is not None else []
        first = int(reach[0]) if len(reach) else None
        per_run.append({"run": r.label, "seed": r.seed, "timesteps": r.timesteps,
                        "wall_s": r.wall_s, "values": r.values,
                        "best": float(np.max(r.values)) if r.values.size else math.nan,
                        "steps_to_threshold": None if first is None else int(r.timesteps[first]),
                        "wall_s_to_threshold": None if first is None else r.wall_s[first]})
    out: dict[str, Any] = {"metric": metric, "threshold": threshold, "runs": per_run,
                           "grid_min": None, "iqm": None, "low": None, "high": None}
    if any(r.wall_s.size == 0 for r in runs):
        return out
    t_lo = max(float(r.wall_s[0]) for r in runs)
    t_hi = min(float(r.wall_s[-1]) for r in runs)
    if t_hi < t_lo:
        return out
    grid = np.linspace(t_lo, t_hi, CURVE_POINTS if t_hi > t_lo else 1)
    curves = np.stack([np.interp(grid, r.wall_s, r.values) for r in runs])
    mid, lo, hi = iqm_band(curves, reps, confidence, rng)
    out.update(grid_min=grid / 60.0, iqm=mid, low=lo, high=hi)
    return out


def evaluate_runs(task: str, run_dirs: Sequence[str | Path], episodes: int = 8,
                  model: str = "dynamic", *, seed: int = 0, out_dir: str | Path | None = None,
                  search: bool = True, physics_dt_factor: float = 1.0,
                  max_episode_steps: int | None = None, processes: int = 1,
                  refresh_search: bool = False, plots: bool = True, reps: int = 2000,
                  confidence: float = 0.95, bootstrap_seed: int = 0,
                  command: str | None = None, log: Log = print) -> dict[str, Any]:
    """Evaluate every run's best model and the baselines of ``task``; aggregate over seeds.

    Parameters
    ----------
    task : a task of :data:`agents.tasks.TASKS`.
    run_dirs : run folders and sweep folders (:func:`find_runs`).
    episodes : K >= 1 evaluation episodes, seeds ``seed .. seed + K - 1``.
    model : ``'dynamic'``, ``'kinematic'`` or ``'both'`` (aggregates per model).
    out_dir : folder of the report files and the gait-search cache (None: none written).
    search, physics_dt_factor, max_episode_steps, processes, refresh_search : as
        :func:`~agents.evaluate.evaluate_task`.
    plots : write the two PNGs (with ``out_dir``).
    reps, confidence, bootstrap_seed : the bootstrap intervals (resamples, coverage, seed
        of their generator).
    command : recorded command line. log : progress messages.

    Returns
    -------
    dict
        The JSON written to ``<out>/runs_<task>.json``: ``task``, ``models``,
        ``episodes``, ``seeds`` (evaluation episodes), ``max_episode_steps``, ``dt`` (s),
        ``physics_dt`` (s), ``physics_dt_factor``, ``env_kwargs`` (the baselines'),
        ``robot_params``, ``search``, ``metrics``, ``headline``, ``bootstrap``
        (``reps``, ``confidence``, ``seed``), ``runs`` (``run``, ``path``, ``seed``,
        ``config``, ``learned``: the loading info of
        :func:`~agents.evaluate.load_learned_policy`), ``config_differences`` (config
        keys other than ``train.seed`` whose values differ between the runs), ``baselines`` (rows as
        :func:`~agents.evaluate.evaluate_task`'s), ``per_seed`` (one row per run and model:
        ``run``, ``path``, ``seed``, ``model``, ``mean``, ``std``, ``n_valid``,
        ``per_episode``, ``steps``, ``period_s``, ``p_beats_best_baseline``),
        ``aggregates`` (per model: ``metrics`` key -> :func:`aggregate`,
        ``best_baseline``, ``baselines`` with ``mean``, ``iqm`` over episodes and
        ``p_improvement`` with its interval), ``learning_curves``, ``files``,
        ``command``, ``runtime_s``. Non-finite numbers are ``None``.
    """
    t_start = time.perf_counter()
    spec = task_spec(task)
    models = _check_models(model)
    episodes = checks.integer("episodes", episodes, 1)
    seed = checks.integer("seed", seed, 0)
    factor = checks.positive("physics_dt_factor", physics_dt_factor)
    if max_episode_steps is None:
        max_episode_steps = int(gym.spec(spec.env_id).max_episode_steps)
    max_episode_steps = checks.integer("max_episode_steps", max_episode_steps, 1)
    out = None if out_dir is None else Path(out_dir)

    # --- every run checked before anything runs
    paths = find_runs(run_dirs)
    runs = [_read_run(spec, p, lab) for p, lab in zip(paths, _labels(paths), strict=True)]
    loaded = []
    for r in runs:
        learned, env_kwargs, info = load_learned_policy(task, r.path / "best_model.zip", log=log)
        setup = _setup(spec, models, episodes, seed, max_episode_steps, env_kwargs)
        _check_observations(learned, r.path / "best_model.zip",
                            observation_names(task, setup.kwargs_for(models[0], 1.0)))
        loaded.append((learned, env_kwargs, info))
    first_env = _episode_env(loaded[0][1])
    for r, (_, kw, _) in zip(runs[1:], loaded[1:], strict=True):
        env = _episode_env(kw)
        if env != first_env:
            diff = sorted(k for k in set(env) | set(first_env) if env.get(k) != first_env.get(k))
            raise ValueError(f"run {str(r.path)!r} is evaluated on another environment than "
                             f"{str(runs[0].path)!r} (differing: {', '.join(diff)}): runs of "
                             "different environments do not share baselines; evaluate them "
                             "separately")
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)

    # --- the baselines, once, in the first run's environment
    base = _setup(spec, models, episodes, seed, max_episode_steps, loaded[0][1])
    names0 = observation_names(task, base.kwargs_for(models[0], 1.0))
    policies, search_info = _policies(base, None, None, names0, search, out, processes,
                                      refresh_search, log)
    log(f"evaluating {len(runs)} runs of {task} and {len(policies[models[0]])} baselines: "
        f"{episodes} episodes x {max_episode_steps} steps, models {models}")
    base_rows, _ = _run_all(base, policies, factor, log)

    # --- every run's best model on the same episodes
    seed_rows = []
    for r, (learned, env_kwargs, _) in zip(runs, loaded, strict=True):
        setup = _setup(spec, models, episodes, seed, max_episode_steps, env_kwargs)
        period = setup.env_kwargs.get("gait_clock_period")
        b = Baseline("learned", f"PPO {r.label}/best_model.zip", learned, period)
        log(f"run {r.label} (training seed {r.seed}):")
        rows, _ = _run_all(setup, {m: [b] for m in models}, factor, log)
        for row in rows:
            seed_rows.append({"run": r.label, "path": str(r.path), "seed": r.seed, **row,
                              "p_beats_best_baseline": math.nan})

    # --- aggregates
    rng = np.random.default_rng(bootstrap_seed)
    aggregates = {m: _model_aggregates(spec, m, [s for s in seed_rows if s["model"] == m],
                                       [b for b in base_rows if b["model"] == m],
                                       reps, confidence, rng) for m in models}
    curves = _curves(spec, runs, reps, confidence, rng)

    key, label, higher = spec.headline
    result: dict[str, Any] = {
        "task": task,
        "models": list(models),
        "episodes": episodes,
        "seeds": [seed + i for i in range(episodes)],
        "max_episode_steps": max_episode_steps,
        "dt": float(base.env_kwargs.get("dt", 0.1)),
        "physics_dt": base.params.physics_dt / factor,
        "physics_dt_factor": factor,
        "env_kwargs": dict(base.env_kwargs),
        "robot_params": base.params.to_dict(),
        "search": search_info if search else None,
        "metrics": {k: h for k, h, _ in spec.metrics},
        "headline": {"key": key, "label": label, "higher_is_better": higher},
        "bootstrap": {"reps": reps, "confidence": confidence, "seed": bootstrap_seed,
                      "method": "percentile"},
        "runs": [{"run": r.label, "path": str(r.path), "seed": r.seed, "config": r.config,
                  "learned": info} for r, (_, _, info) in zip(runs, loaded, strict=True)],
        "config_differences": _config_differences(runs),
        "baselines": base_rows,
        "per_seed": seed_rows,
        "aggregates": aggregates,
        "learning_curves": curves,
        "files": {},
        "command": command if command is not None else " ".join(
            shlex.quote(a) for a in [sys.executable, "-m", "agents.evaluate", *sys.argv[1:]]),
    }
    result = json_safe(result)
    if out is not None:
        files = {"markdown": out / f"runs_{task}.md", "json": out / f"runs_{task}.json"}
        if plots:
            files["learning_curves"] = out / f"learning_curves_{task}.png"
            files["intervals"] = out / f"intervals_{task}.png"
            plot_learning_curves(result, files["learning_curves"])
            plot_intervals(result, files["intervals"])
        result["files"] = {k: str(v) for k, v in files.items()}
    result["runtime_s"] = time.perf_counter() - t_start
    md = format_runs_markdown(result)
    if out is not None:
        write_report(result, md)
    log("\n" + md)
    return result


# ----------------------------------------------------------------------------- markdown
def _seed_cell(row: Mapping[str, Any], key: str, spec: str) -> str:
    """A run's mean of ``key`` over the episodes, with ``(n=k)`` when only k define it."""
    m = row["mean"][key]
    if m is None:
        return "-"
    s = format(m, spec)
    return s if row["n_valid"][key] == row["episodes"] else f"{s} (n={row['n_valid'][key]})"


def _seed_columns(spec: TaskSpec) -> list[tuple[str, str, str]]:
    """Per-seed table columns: the headline, the success rate (if any), the others."""
    key = spec.headline[0]
    first = [m for m in spec.metrics if m[0] == key]
    success = [m for m in spec.metrics if m[0] == "success_rate" and m[0] != key]
    rest = [m for m in spec.metrics if m[0] not in (key, "success_rate")]
    return first + success + rest


def format_runs_markdown(result: Mapping[str, Any]) -> str:
    """The markdown report of an :func:`evaluate_runs` result: the setup, then per model
    the per-seed table, the aggregates over seeds and the baselines with the probability
    that the learned policies beat each."""
    spec = task_spec(result["task"])
    key, label, higher = spec.headline
    cols = _seed_columns(spec)
    fmts = {k: f for k, _, f in spec.metrics}
    boot = result["bootstrap"]
    conf = f"{100 * boot['confidence']:g} %"
    n_runs = len(result["runs"])
    lines = [
        f"# {spec.name}: results over {n_runs} training seeds",
        "",
        f"- command: `{result['command']}`",
        f"- runs: {n_runs} ({', '.join(r['run'] for r in result['runs'])}); training seeds "
        f"{', '.join(str(r['seed']) for r in result['runs'])}; each run's best_model.zip",
        f"- episodes: {result['episodes']} (seeds {result['seeds'][0]}..{result['seeds'][-1]}), "
        f"{result['max_episode_steps']} steps of dt = {result['dt']:g} s; physics_dt = "
        f"{result['physics_dt']:g} s (factor {result['physics_dt_factor']:g}); the baselines "
        "on the same episodes",
        f"- headline: {label} ({'higher' if higher else 'lower'} is better); a seed's value is "
        "its mean over the episodes; `-`: undefined, (n=k): only k episodes or seeds define it",
        f"- IQM: mean of the middle 50 % of the seeds (25 % trimmed, rliable); CI: {conf} "
        f"percentile interval, stratified bootstrap over the seeds ({boot['reps']} resamples, "
        f"seed {boot['seed']})",
        "- P(beat): probability that the learned policy beats the baseline on an episode, "
        "paired by episode seed, over every run and episode (ties 1/2, a failed episode "
        "worse than any success); its CI resamples whole runs",
    ]
    diff = result.get("config_differences") or {}
    if diff:
        lines.append("- note: the runs' configs differ in more than the seed ("
                     + ", ".join(f"`{k}`" for k in diff) + "): the aggregate mixes them")
    for m in result["models"]:
        agg = result["aggregates"][m]
        rows = [r for r in result["per_seed"] if r["model"] == m]
        best = agg["best_baseline"]
        lines += ["", f"## {m} model", "", "### Per seed", "",
                  "| run | seed | " + " | ".join(h for _, h, _ in cols)
                  + f" | P(beat {best or 'best baseline'}) |",
                  "|" + "---|" * (3 + len(cols))]
        for r in rows:
            cells = [_seed_cell(r, k, f) for k, _, f in cols]
            lines.append(f"| {r['run']} | {r['seed']} | " + " | ".join(cells)
                         + f" | {fmt(r['p_beats_best_baseline'], '.2f')} |")
        lines += ["", f"### Over seeds ({len(rows)} runs)", "",
                  f"| metric | seeds | mean | median | IQM | IQM {conf} CI | min | max |",
                  "|---|---|---|---|---|---|---|---|"]
        for k, h, f in cols:
            a = agg["metrics"][k]
            n = f"{a['n']}" + (f" (of {a['n'] + a['n_undefined']})" if a["n_undefined"] else "")
            lo, hi = a["iqm_ci"]
            ci = "-" if lo is None else f"[{format(lo, f)}, {format(hi, f)}]"
            name = f"**{h}**" if k == key else h
            lines.append(f"| {name} | {n} | {fmt(a['mean'], f)} | {fmt(a['median'], f)} "
                         f"| {fmt(a['iqm'], f)} | {ci} | {fmt(a['min'], f)} "
                         f"| {fmt(a['max'], f)} |")
        f = fmts[key]
        lines += ["", f"### Against the baselines: {label}", "",
                  f"| baseline | gait | mean over episodes | IQM over episodes "
                  f"| P(learned beats it) | {conf} CI |", "|---|---|---|---|---|---|"]
        for b in agg["baselines"]:
            n = "" if b["n_valid"] == b["episodes"] else f" (n={b['n_valid']})"
            lo, hi = b["p_improvement_ci"]
            name = f"**{b['policy']}** (best)" if b["policy"] == best else b["policy"]
            gait = b["label"].replace("|", "\\|")
            lines.append(f"| {name} | {gait} "
                         f"| {fmt(b['mean'], f)}{n} | {fmt(b['iqm'], f)}{n} "
                         f"| {fmt(b['p_improvement'], '.3f')} "
                         f"| [{fmt(lo, '.3f')}, {fmt(hi, '.3f')}] |")
        if not agg["baselines"]:
            lines.append("| (none) | | | | | |")
    curves = result["learning_curves"]
    thr = curves["threshold"]
    lines += ["", "## Training", "",
              f"Training metric `{curves['metric']}` (evaluations.csv); threshold "
              + ("none set for the task" if thr is None else f"{thr:g}") + ".", "",
              "| run | seed | best | steps to threshold | wall min to threshold |",
              "|---|---|---|---|---|"]
    for c in curves["runs"]:
        w = c["wall_s_to_threshold"]
        lines.append(f"| {c['run']} | {c['seed']} | {fmt(c['best'], '.4g')} "
                     f"| {c['steps_to_threshold'] if c['steps_to_threshold'] is not None else '-'} "
                     f"| {'-' if w is None else format(w / 60.0, '.1f')} |")
    files = result.get("files") or {}
    if files:
        lines += ["", "Files: " + ", ".join(f"`{Path(v).name}`" for v in files.values())]
    return "\n".join(lines) + "\n"
