"""Finding and loading the runs of ``python -m agents.evaluate --task T --runs DIR [DIR ...]``
(evaluated and aggregated over their training seeds by :mod:`agents.evaluate.seeds`).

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
"""

from __future__ import annotations

import csv
import dataclasses
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluate.learned import LearnedPolicy, load_learned_policy
from agents.evaluate.reports import Log, json_safe
from agents.evaluate.rollouts import observation_names
from agents.tasks import TaskSpec
from earthworm_gym.params import RobotParams

__all__ = ["NOT_EPISODE_KWARGS", "RUN_FILES", "LoadedRun", "Run", "config_differences",
           "find_runs", "load_runs"]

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


@dataclasses.dataclass
class Run:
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


@dataclasses.dataclass
class LoadedRun:
    """A run with its best model: the ``learned`` policy (``best_model.zip`` and
    ``best_vecnormalize.pkl``), the environment arguments of its config (``env_kwargs``,
    ``params`` included when it sets the robot) and the loading ``info`` of
    :func:`~agents.evaluate.load_learned_policy`."""

    run: Run
    learned: LearnedPolicy
    env_kwargs: dict[str, Any]
    info: dict[str, Any]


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


def _read_run(spec: TaskSpec, path: Path, label: str) -> Run:
    """The config and learning curve of the run ``path``; ``ValueError`` naming it when
    its config is for another task."""
    from agents.train import load_config

    cfg = load_config(path / "config.yaml")
    if cfg["env"]["id"] != spec.env_id:
        raise ValueError(f"run {str(path)!r} is for {cfg['env']['id']!r}, not {spec.env_id!r} "
                         f"(task {spec.name!r}): evaluate each task's runs separately")
    steps, wall, values = _read_evaluations(path / "evaluations.csv", spec.training_metric[0])
    return Run(path, label, int(cfg["train"]["seed"]), cfg, steps, wall, values)


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a.b.c": value}`` of nested mappings."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping) and v:
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def config_differences(runs: Sequence[Run]) -> dict[str, list[Any]]:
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


# ----------------------------------------------------------------------------- loading
def _check_observations(loaded: LoadedRun, spec: TaskSpec, model: str) -> None:
    """``ValueError`` unless the run's policy takes the observations of its config's
    environment on ``model`` (the default robot where the config sets none)."""
    kw = dict(loaded.env_kwargs)
    params = kw.pop("params", None) or RobotParams.default()
    names = observation_names(spec.name, {**kw, "params": params, "model": model})
    want = tuple(loaded.learned.model.observation_space.shape)
    if want != (len(names),):
        raise ValueError(f"policy {str(loaded.run.path / 'best_model.zip')!r} takes "
                         f"observations of shape {want}, its config's environment gives "
                         f"({len(names)},)")


def load_runs(spec: TaskSpec, run_dirs: Sequence[str | Path], model: str,
              log: Log = print) -> list[LoadedRun]:
    """The runs of ``run_dirs`` (:func:`find_runs`) with their best models, every one
    checked before anything runs.

    Parameters
    ----------
    spec : the task evaluated. run_dirs : run folders and sweep folders.
    model : the model of the environment whose observations each policy must take (the
        first model evaluated).
    log : progress messages of the loading.

    Returns
    -------
    list of LoadedRun
        In the order of :func:`find_runs`.

    Raises ``ValueError`` naming the path: as :func:`find_runs`, a run of another task, a
    policy whose observations are not its config's environment's, runs whose episodes
    differ (:data:`NOT_EPISODE_KWARGS` aside).
    """
    paths = find_runs(run_dirs)
    runs = [_read_run(spec, p, lab) for p, lab in zip(paths, _labels(paths), strict=True)]
    loaded = []
    for r in runs:
        learned, env_kwargs, info = load_learned_policy(spec.name, r.path / "best_model.zip",
                                                        log=log)
        loaded.append(LoadedRun(r, learned, env_kwargs, info))
        _check_observations(loaded[-1], spec, model)
    first_env = _episode_env(loaded[0].env_kwargs)
    for lr in loaded[1:]:
        env = _episode_env(lr.env_kwargs)
        if env != first_env:
            diff = sorted(k for k in set(env) | set(first_env) if env.get(k) != first_env.get(k))
            raise ValueError(f"run {str(lr.run.path)!r} is evaluated on another environment "
                             f"than {str(runs[0].path)!r} (differing: {', '.join(diff)}): runs "
                             "of different environments do not share baselines; evaluate them "
                             "separately")
    return loaded
