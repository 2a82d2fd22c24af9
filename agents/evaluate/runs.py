"""Finding and loading the runs of ``python -m agents.evaluate --task T --runs DIR [DIR ...]``
(evaluated and aggregated over their training seeds by :mod:`agents.evaluate.seeds`).

Runs (layouts: :mod:`agents.run_folder`). A DIR with a ``config.yaml`` and a
``best_model.zip`` is one run (a folder written by ``agents.train``); a shipped task folder
(``earthworm_gym/pretrained/<task>``: ``config.yaml`` and ``seeds/s<k>/``) is the runs of its
seeds; any other DIR is a sweep folder (``agents.sweep``), whose subfolders with a
``config.yaml`` are its runs (in name order, ``s2`` before ``s10``; ``_tune/`` and other
folders are ignored). Each run needs its config, its best model with its statistics and,
but for a shipped seed whose log the folder does not keep, its ``evaluations.csv``; in a
folder of ``agents.sweep`` (``sweep.json``) every trial must be finished (``done.json``): a
seed left out silently would bias the aggregate. Missing files, a folder that is none of
these, a run of another task, a run given twice, or runs whose evaluation environments
differ in what defines an episode (robot, control period, task arguments; the observation
and reward arguments of :data:`NOT_EPISODE_KWARGS` may differ) raise ``ValueError`` naming
the path.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluate.learned import OBSERVATION_KWARGS, LearnedPolicy, load_learned_policy
from agents.evaluate.reports import Log, json_safe
from agents.evaluate.rollouts import observation_names
from agents.run_folder import (
    CONFIG,
    DONE_MARKER,
    SWEEP_STATE_FILE,
    Evaluation,
    EvaluationLog,
    RunSource,
    shipped_seed_runs,
)
from agents.tasks import TaskSpec
from earthworm_gym.params import RobotParams

__all__ = ["NOT_EPISODE_KWARGS", "LoadedRun", "Run", "config_differences", "find_runs",
           "labelled_policy_zips", "load_runs", "policy_zips"]

#: Environment arguments that change only what a policy observes or is rewarded, not the
#: episodes or their metrics: runs may differ in them and still share the baselines.
NOT_EPISODE_KWARGS = (*OBSERVATION_KWARGS, "ctrl_cost_weight",
                      "forward_reward_weight", "lateral_cost_weight", "heading_reward_weight",
                      "success_bonus", "progress_reward_weight", "reach_bonus",
                      "render_width", "render_height", "trail_length")


@dataclasses.dataclass
class Run:
    """One run: ``path`` (its folder), its table ``label``, training ``seed``, resolved
    ``config`` (sections), its best ``model`` zip and the rows of its ``evaluations.csv``
    (``timesteps`` steps, ``wall_s`` s, ``values`` of the training metric), each (E,), and
    as ``evaluations``; E = 0 for a shipped seed whose log is not kept."""

    path: Path
    label: str
    seed: int
    config: dict[str, dict[str, Any]]
    timesteps: np.ndarray
    wall_s: np.ndarray
    values: np.ndarray
    model: Path
    evaluations: list[Evaluation]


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


def _check_run(run: RunSource) -> None:
    """``ValueError`` naming ``run`` and the files it lacks."""
    missing = run.missing()
    if missing:
        raise ValueError(f"run folder {str(run.path)!r} has no {', '.join(missing)} (a run "
                         "written by agents.train holds them all)")


def policy_zips(source: str | Path) -> dict[str, Path]:
    """The policy zips ``source`` names, by run name: a model zip itself (by its stem), or
    the best models of the runs :func:`find_runs` finds in a folder (a run, a sweep
    folder's runs, a shipped task folder's seeds)."""
    return labelled_policy_zips([source])


def labelled_policy_zips(sources: Sequence[str | Path]) -> dict[str, Path]:
    """The policy zips of every source (as :func:`policy_zips`), in order, labelled as the
    tables label runs (:func:`_labels`): the run name, ``parent/name`` where names repeat
    across the sources. ``ValueError`` where a policy is given twice or two labels still
    coincide."""
    named: list[tuple[str, Path, Path]] = []  # (run name, its folder, zip)
    for path in map(Path, sources):
        named += ([(path.stem, path.parent, path)] if path.is_file() else
                  [(r.path.name, r.path.parent, r.model) for r in find_runs([path])])
    zips = [z.resolve() for *_, z in named]
    twice = sorted({str(z) for z in zips if zips.count(z) > 1})
    if twice:
        raise ValueError(f"policies {twice} given twice")
    labels = _repeat_labels([(name, folder) for name, folder, _ in named])
    if len(set(labels)) < len(labels):
        raise ValueError(f"policies {labels}: two have the same label (pass the folders apart)")
    return dict(zip(labels, (z for *_, z in named), strict=True))


def find_runs(dirs: Sequence[str | Path]) -> list[RunSource]:
    """The runs of ``dirs``: a run folder itself, a shipped task folder's seeds, or a sweep
    folder's runs.

    Parameters
    ----------
    dirs : folders; one with a ``config.yaml`` and a ``best_model.zip`` is a run, a shipped
        task folder (``config.yaml``, ``seeds/s<k>/model.zip``) the runs of its seeds (by k),
        any other a sweep folder whose subfolders with a ``config.yaml`` are its runs
        (natural name order).

    Returns
    -------
    list of RunSource
        The runs, in the order given, each with its files (:data:`agents.run_folder.RUN_FILES`).

    Raises ``ValueError`` naming the path: not a folder, none of these, a run lacking a
    file, an unfinished trial of an ``agents.sweep`` folder (no ``done.json``), the same
    run twice.
    """
    if not dirs:
        raise ValueError("no run folders given")
    runs: list[RunSource] = []
    seen: dict[Path, Path] = {}
    for d in map(Path, dirs):
        if not d.is_dir():
            raise ValueError(f"runs: {str(d)!r} is not a folder")
        shipped = shipped_seed_runs(d)
        if shipped is not None:
            found = shipped
        elif (d / CONFIG).is_file():
            found = [RunSource.of_run(d)]
        else:
            folders = sorted((p for p in d.iterdir() if p.is_dir() and (p / CONFIG).is_file()),
                             key=_natural_key)
            if not folders:
                raise ValueError(f"{str(d)!r} is neither a run folder (no config.yaml) nor a "
                                 "sweep folder (no subfolder with a config.yaml) nor a shipped "
                                 "task folder (config.yaml and seeds/s<k>/model.zip)")
            if (d / SWEEP_STATE_FILE).is_file():
                unfinished = [p.name for p in folders if not (p / DONE_MARKER).is_file()]
                if unfinished:
                    raise ValueError(
                        f"sweep folder {str(d)!r}: trial(s) {', '.join(unfinished)} not finished "
                        f"(no {DONE_MARKER}); resume the sweep, or pass the finished run "
                        "folders one by one")
            found = [RunSource.of_run(p) for p in folders]
        for run in found:
            _check_run(run)
            key = run.path.resolve()
            if key in seen:
                raise ValueError(f"run {str(run.path)!r} given twice (also as {str(seen[key])!r})")
            seen[key] = run.path
            runs.append(run)
    return runs


def _labels(runs: Sequence[RunSource]) -> list[str]:
    """Table labels: the folder names, ``parent/name`` where names repeat."""
    return _repeat_labels([(r.path.name, r.path.parent) for r in runs])


def _repeat_labels(named: Sequence[tuple[str, Path]]) -> list[str]:
    """``name`` of each ``(name, parent folder)``, ``parent/name`` where names repeat."""
    names = [name for name, _ in named]
    return [f"{parent.name}/{name}" if names.count(name) > 1 else name for name, parent in named]


def _read_run(spec: TaskSpec, source: RunSource, label: str) -> Run:
    """The config and learning curve of the run ``source``; ``ValueError`` naming it when
    its config is for another task."""
    cfg = source.load_config()
    if cfg.env.id != spec.env_id:
        raise ValueError(f"run {str(source.path)!r} is for {cfg.env.id!r}, not {spec.env_id!r} "
                         f"(task {spec.name!r}): evaluate each task's runs separately")
    evals = [] if source.evaluations is None else \
        EvaluationLog(source.evaluations, spec.training_metric[0]).read(strict=False)
    data = np.array([[e.timesteps, e.wall_s, e.metric] for e in evals],
                    dtype=np.float64).reshape(-1, 3)
    return Run(source.path, label, cfg.train.seed, cfg.to_dict(), data[:, 0], data[:, 1],
               data[:, 2], source.model, evals)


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
        raise ValueError(f"policy {str(loaded.run.model)!r} takes "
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
        learned, env_kwargs, info = load_learned_policy(spec.name, r.model, log=log)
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
