"""A training run's folder: what :mod:`agents.train` writes, :mod:`agents.sweep` reports and
:mod:`agents.evaluate` reads, in one place (layout: ``docs/sweeps.md``, "The run folder").

A run folder holds ``config.yaml`` (the resolved :class:`~agents.config.TrainConfig`),
``evaluations.csv`` (one row per evaluation, :func:`evaluation_columns`), the best model so
far (``best_model.zip``, ``best_vecnormalize.pkl``), the final one (``final_model.zip``,
``final_vecnormalize.pkl``), ``checkpoints/`` (``ppo_<N>_steps.zip`` with
``ppo_vecnormalize_<N>_steps.pkl``, and ``best_<N>_steps.zip`` with
``best_vecnormalize_<N>_steps.pkl``, the best model so far at step N, which a resume from
that checkpoint restores, so that ``best_model.zip`` stays the best of the rows the resumed
log keeps) and ``tb/``. A fine-tuned run (a config with a
``finetune`` stage) keeps its first stage in ``stage1/``, a run folder of its own, and is
itself a run initialised from ``stage1/``'s best model: its log starts with the first stage's
rows, so that one ``evaluations.csv`` covers the whole training.

A shipped task folder (``earthworm_gym/pretrained/<task>``) is read as runs too
(:func:`shipped_seed_runs`): each ``seeds/s<k>/`` (``model.zip``, ``vecnormalize.pkl``) is a
run of the folder's ``config.yaml`` with ``train.seed = k``; the folder's ``evaluations.csv``
is the log of the seed its ``config.yaml`` names.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
import shutil
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from agents.tasks import task_for_env_id
from earthworm_gym import checks

if TYPE_CHECKING:
    from agents.config import TrainConfig
    from agents.tasks import TaskSpec

__all__ = ["BEST_MODEL", "BEST_VECNORMALIZE", "CHECKPOINTS", "CONFIG", "DONE_MARKER",
           "EVALUATIONS", "FINAL_MODEL", "FINAL_VECNORMALIZE", "FIRST_STAGE", "RUN_FILES",
           "SWEEP_STATE_FILE", "Checkpoint", "Evaluation", "EvaluationLog", "RunFolder",
           "RunSource", "Score", "best_score", "best_so_far", "crossing_threshold",
           "evaluation_columns", "first_crossing", "model_steps", "shipped_seed_runs"]

CONFIG = "config.yaml"
EVALUATIONS = "evaluations.csv"
BEST_MODEL = "best_model.zip"
BEST_VECNORMALIZE = "best_vecnormalize.pkl"
FINAL_MODEL = "final_model.zip"
FINAL_VECNORMALIZE = "final_vecnormalize.pkl"
CHECKPOINTS = "checkpoints"
TENSORBOARD = "tb"
#: the first stage of a fine-tuned run, a run folder inside it
FIRST_STAGE = "stage1"
#: the files a finished run holds for evaluation
RUN_FILES = (CONFIG, BEST_MODEL, BEST_VECNORMALIZE, EVALUATIONS)
#: a sweep trial's marker in its run folder, written once its training finished
DONE_MARKER = "done.json"
#: a sweep folder's state file (``agents.sweep``)
SWEEP_STATE_FILE = "sweep.json"
#: a shipped task folder's seeds (``earthworm_gym.pretrained.seed_paths``)
SHIPPED_SEEDS = "seeds"
SHIPPED_MODEL = "model.zip"
SHIPPED_VECNORMALIZE = "vecnormalize.pkl"

_CHECKPOINT = re.compile(r"ppo_(\d+)_steps\.zip")


# ----------------------------------------------------------------------------- evaluations.csv
def evaluation_columns(metric: str) -> list[str]:
    """The columns of ``evaluations.csv`` for a task whose training metric is ``metric``:
    steps, wall seconds, mean undiscounted return, mean metric, mean episode length (s)."""
    return ["timesteps", "wall_s", "mean_reward", metric, "mean_episode_s"]


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """One evaluation: ``timesteps`` (steps), ``wall_s`` (s since the run began),
    ``mean_reward``, ``metric`` (the task's training metric) and ``mean_episode_s`` (s),
    means over the evaluation episodes. Read from a log, the values are the logged
    (rounded) ones."""

    timesteps: int
    wall_s: float
    mean_reward: float
    metric: float
    mean_episode_s: float

    def cells(self) -> list[Any]:
        """The row as written (wall to 0.1 s, means to 5 decimals, episode to 0.01 s)."""
        return [self.timesteps, f"{self.wall_s:.1f}", f"{self.mean_reward:.5f}",
                f"{self.metric:.5f}", f"{self.mean_episode_s:.2f}"]


class EvaluationLog:
    """A run's ``evaluations.csv`` for the training metric ``metric`` (its column name)."""

    def __init__(self, path: Path, metric: str) -> None:
        self.path = Path(path)
        self.metric = metric
        self.columns = evaluation_columns(metric)

    def start(self) -> None:
        """Write the header if the file does not exist yet."""
        if not self.path.exists():
            with self.path.open("w", newline="") as fh:
                csv.writer(fh).writerow(self.columns)

    def append(self, evaluation: Evaluation) -> None:
        """Add one row."""
        with self.path.open("a", newline="") as fh:
            csv.writer(fh).writerow(evaluation.cells())

    def read(self, strict: bool = True) -> list[Evaluation]:
        """The logged evaluations, in order ([] without a file).

        ``strict``: the columns must be :attr:`columns` (``ValueError`` naming the file
        otherwise, e.g. a run begun by an older ``agents.train``); else only ``timesteps``,
        ``wall_s`` and the metric are needed (others read as NaN) and unreadable rows (one
        being written) are skipped."""
        if not self.path.is_file():
            return []
        with self.path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            rows = list(reader)
        columns = reader.fieldnames or []
        if strict and columns != self.columns:
            raise ValueError(f"{self.path}: columns {columns}, expected {self.columns}; resume "
                             "runs with the train.py version that began them")
        if not {"timesteps", "wall_s", self.metric} <= set(columns):
            raise ValueError(f"{str(self.path)!r}: columns {columns}, expected timesteps, wall_s "
                             f"and the task's training metric {self.metric!r}")
        out = []
        for r in rows:
            try:
                out.append(Evaluation(int(r["timesteps"]), float(r["wall_s"]),
                                      float(r.get("mean_reward") or math.nan), float(r[self.metric]),
                                      float(r.get("mean_episode_s") or math.nan)))
            except (TypeError, ValueError):
                if strict:
                    raise ValueError(f"{str(self.path)!r}: unreadable row {r}") from None
        return out

    def keep_until(self, steps: int) -> None:
        """Drop the rows logged after ``steps`` (a resumed run runs those steps again)."""
        if not self.path.exists():
            return
        lines = self.path.read_text().splitlines(keepends=True)
        kept = lines[:1] + [ln for ln in lines[1:] if int(ln.split(",", 1)[0]) <= steps]
        self.path.write_text("".join(kept))

    def last_wall(self) -> float:
        """The wall seconds of the last row (0 without one)."""
        rows = self.read(strict=False)
        return rows[-1].wall_s if rows else 0.0


# ----------------------------------------------------------------------------- best so far
#: an evaluation's rank: a tuple, larger is better
Score = Callable[[Evaluation], tuple[float, ...]]

#: the orderings ``train.best_by`` names (:func:`best_score`)
BEST_BY = ("reward", "task")


def best_score(best_by: str, env_id: str) -> Score:
    """The ordering of ``train.best_by``: "reward", the mean return; "task", the task's
    training metric (``agents.tasks``), then, for a task that ranks by episode length
    (success ends an episode), the shorter mean episode."""
    if checks.one_of("best_by", best_by, BEST_BY) == "reward":
        return lambda e: (e.mean_reward,)
    if not task_for_env_id(env_id).rank_by_episode_length:
        return lambda e: (e.metric,)
    return lambda e: (e.metric, -e.mean_episode_s)


def best_so_far(evaluations: Sequence[Evaluation], score: Score) -> tuple[float, ...]:
    """The best ``score`` of ``evaluations`` (``(-inf,)`` without one)."""
    return max((score(e) for e in evaluations), default=(-math.inf,))


def crossing_threshold(spec: TaskSpec) -> float | None:
    """The level of ``spec``'s training metric whose first crossing reports give (the
    task's ``threshold``, on the metric's scale; None: the task sets none)."""
    threshold = getattr(spec, "threshold", None)
    return None if threshold is None else float(threshold)


def first_crossing(evaluations: Sequence[Evaluation], threshold: float | None
                   ) -> Evaluation | None:
    """The first evaluation whose metric reaches ``threshold`` (None: none, or no threshold)."""
    if threshold is None:
        return None
    return next((e for e in evaluations if e.metric >= threshold), None)


# ----------------------------------------------------------------------------- the folder
@dataclasses.dataclass(frozen=True)
class Checkpoint:
    """A checkpoint: its step count, model zip and normalisation statistics, and the copies
    of the run's best model so far and its statistics at that step (``best_model``,
    ``best_vecnormalize``: absent where the run had no best model yet, or was begun by an
    ``agents.train`` that kept none), which a resume from it restores
    (:meth:`RunFolder.restore_best`). The names pair each zip with its statistics as
    ``agents.evaluate --policy`` does (``<x>_<N>_steps.zip`` <->
    ``<x>_vecnormalize_<N>_steps.pkl``)."""

    steps: int
    model: Path
    vecnormalize: Path
    best_model: Path
    best_vecnormalize: Path

    def has_best(self) -> bool:
        """Whether both copies of the best model so far exist."""
        return self.best_model.is_file() and self.best_vecnormalize.is_file()


def model_steps(path: Path) -> int | None:
    """The step count saved in a stable-baselines3 model zip (None if unreadable)."""
    try:
        with zipfile.ZipFile(path) as zf:
            return int(json.loads(zf.read("data"))["num_timesteps"])
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


@dataclasses.dataclass(frozen=True)
class RunFolder:
    """The files of the run in folder ``path`` (none of them need exist)."""

    path: Path

    @property
    def config(self) -> Path:
        return self.path / CONFIG

    @property
    def evaluations(self) -> Path:
        return self.path / EVALUATIONS

    @property
    def best_model(self) -> Path:
        return self.path / BEST_MODEL

    @property
    def best_vecnormalize(self) -> Path:
        return self.path / BEST_VECNORMALIZE

    @property
    def final_model(self) -> Path:
        return self.path / FINAL_MODEL

    @property
    def final_vecnormalize(self) -> Path:
        return self.path / FINAL_VECNORMALIZE

    @property
    def checkpoint_dir(self) -> Path:
        return self.path / CHECKPOINTS

    @property
    def tensorboard(self) -> Path:
        return self.path / TENSORBOARD

    @property
    def first_stage(self) -> RunFolder:
        """The first stage of a fine-tuned run (``stage1/``)."""
        return RunFolder(self.path / FIRST_STAGE)

    def final_steps(self) -> int | None:
        """The step count of its final model (None: none saved, its training has not ended)."""
        return model_steps(self.final_model)

    def log(self, metric: str) -> EvaluationLog:
        """Its ``evaluations.csv`` for the training metric ``metric``."""
        return EvaluationLog(self.evaluations, metric)

    def checkpoint(self, steps: int) -> Checkpoint:
        """The files of its checkpoint at ``steps`` (none of them need exist)."""
        d = self.checkpoint_dir
        return Checkpoint(steps, d / f"ppo_{steps}_steps.zip", d / f"ppo_vecnormalize_{steps}_steps.pkl",
                          d / f"best_{steps}_steps.zip", d / f"best_vecnormalize_{steps}_steps.pkl")

    def checkpoints(self) -> list[Checkpoint]:
        """Its checkpoints (those with a model zip), by step count."""
        found = []
        for p in self.checkpoint_dir.glob("ppo_*_steps.zip"):
            m = _CHECKPOINT.fullmatch(p.name)
            if m:
                found.append(self.checkpoint(int(m.group(1))))
        return sorted(found, key=lambda c: c.steps)

    def last_checkpoint(self) -> Checkpoint | None:
        """The checkpoint with the most steps (None without one)."""
        found = self.checkpoints()
        return found[-1] if found else None

    def resumable(self) -> bool:
        """Something to resume from: a checkpoint of the run, or a first stage
        (``stage1/``) with a checkpoint or finished."""
        stage = self.first_stage
        return bool(self.checkpoints() or stage.checkpoints()) or stage.final_steps() is not None

    def save(self, model: Any, venv: Any, best: bool) -> None:
        """Save ``model`` (SB3) and ``venv``'s statistics (``VecNormalize``) as the best
        model so far (``best``) or as the final one."""
        model.save(self.best_model if best else self.final_model)
        venv.save(str(self.best_vecnormalize if best else self.final_vecnormalize))

    def keep_best(self, steps: int) -> None:
        """Copy the best model so far and its statistics beside the checkpoint at ``steps``
        (nothing while there is no best model yet): the best model of the evaluations up to
        that step, which a resume from the checkpoint restores."""
        if not (self.best_model.is_file() and self.best_vecnormalize.is_file()):
            return
        ckpt = self.checkpoint(steps)
        ckpt.best_model.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(self.best_model, ckpt.best_model)
        shutil.copyfile(self.best_vecnormalize, ckpt.best_vecnormalize)

    def restore_best(self, checkpoint: Checkpoint) -> None:
        """Make the best model the one of ``checkpoint``'s step, for a resume that keeps the
        evaluations up to that step (:meth:`EvaluationLog.keep_until`): its copies
        (:meth:`keep_best`) where it has them; without them, a best model saved after the
        checkpoint (by an evaluation whose row the resume drops) is removed and an earlier
        one kept (it is the best of the kept rows: a later row that beat it would have
        replaced it)."""
        if checkpoint.has_best():
            shutil.copyfile(checkpoint.best_model, self.best_model)
            shutil.copyfile(checkpoint.best_vecnormalize, self.best_vecnormalize)
            return
        steps = model_steps(self.best_model)
        if steps is not None and steps > checkpoint.steps:
            self.best_model.unlink()
            self.best_vecnormalize.unlink(missing_ok=True)

    def start_from(self, source: RunFolder) -> None:
        """Begin this run where the finished run ``source`` ended: its log and its best
        model and statistics become this run's (copies), replacing any of a previous attempt."""
        self.path.mkdir(parents=True, exist_ok=True)
        for src, dst in ((source.evaluations, self.evaluations), (source.best_model, self.best_model),
                         (source.best_vecnormalize, self.best_vecnormalize)):
            shutil.copyfile(src, dst)

    def load_config(self) -> TrainConfig:
        """Its validated ``config.yaml``."""
        from agents.config import TrainConfig

        return TrainConfig.from_yaml(self.config)


# ----------------------------------------------------------------------------- runs to evaluate
@dataclasses.dataclass(frozen=True)
class RunSource:
    """A run as evaluation reads it: ``path`` (its folder), ``config`` (its ``config.yaml``;
    ``seed`` replaces its ``train.seed`` where not None), its best ``model`` with its
    ``vecnormalize`` statistics, and its ``evaluations`` log (None: none kept)."""

    path: Path
    config: Path
    model: Path
    vecnormalize: Path
    evaluations: Path | None
    seed: int | None = None

    @classmethod
    def of_run(cls, folder: Path) -> RunSource:
        """A run folder written by ``agents.train``."""
        run = RunFolder(folder)
        return cls(folder, run.config, run.best_model, run.best_vecnormalize, run.evaluations)

    def missing(self) -> list[str]:
        """The names of the files it lacks."""
        files = [self.config, self.model, self.vecnormalize]
        return [p.name for p in files + ([self.evaluations] if self.evaluations else [])
                if not p.is_file()]

    def load_config(self) -> TrainConfig:
        """Its validated config, with :attr:`seed` as ``train.seed`` where set."""
        from agents.config import TrainConfig

        return TrainConfig.from_yaml(self.config, None if self.seed is None
                                     else {"train": {"seed": self.seed}})


def shipped_seed_runs(folder: Path) -> list[RunSource] | None:
    """The seeds of a shipped task folder as runs (``seeds/s<k>``, by k), or None if
    ``folder`` is not one (no ``config.yaml`` with a ``seeds/`` folder of ``s<k>`` runs)."""
    config = folder / CONFIG
    seeds = folder / SHIPPED_SEEDS
    if not (config.is_file() and seeds.is_dir()):
        return None
    found = []
    for d in seeds.iterdir():
        m = re.fullmatch(r"s(\d+)", d.name)
        if m and (d / SHIPPED_MODEL).is_file():
            found.append((int(m.group(1)), d))
    if not found:
        return None
    from agents.config import TrainConfig

    logged = TrainConfig.from_yaml(config).train.seed  # the seed whose log the folder keeps
    log = folder / EVALUATIONS
    return [RunSource(d, config, d / SHIPPED_MODEL, d / SHIPPED_VECNORMALIZE,
                      log if k == logged and log.is_file() else None, k)
            for k, d in sorted(found)]
