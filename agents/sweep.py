"""Sweeps of :mod:`agents.train`'s training over seeds and hyperparameters, on Ray Tune.

    python -m agents.sweep CONFIG --seeds 0 1 2 3 4 [--set ppo.learning_rate=1e-4,3e-4 ...]
                           [--total-timesteps N] [--max-concurrent K] [--address ADDR] [--out DIR]
    python -m agents.sweep --resume DIR [--max-concurrent K] [--address ADDR]

One trial per seed and combination of the ``--set`` values (a grid: each ``--set
section.key=V1,V2,...`` takes a comma-separated list, each value read as a YAML scalar or
flow list, e.g. ``ppo.net_arch=[64,64],[128,128]``; ``section.key.sub`` sets one entry of
a mapping key such as ``env.kwargs.dt``). Every trial's config is loaded and validated
before Ray starts, so a bad key or value fails at once with the config's own message.
The sweep sets ``train.seed`` (from ``--seeds``), ``train.torch_threads: 1``,
``train.physics_threads: 1`` and ``train.progress_bar: false``; ``--set`` of those keys is
refused (but for the sweep's own value). ``--total-timesteps N`` sets ``train.total_timesteps`` (a ``finetune`` stage
has its own length: ``--set finetune.total_timesteps=0`` drops it).

Each trial runs ``agents.train.train`` in its own Ray worker process (1 CPU), writing
exactly what a run of ``agents.train`` writes into ``DIR/<trial name>/`` (names such as
``s0_lr1e-4``: the seed, then an abbreviation of each ``--set`` key given several
values and the value as typed), plus ``train.log`` (the run's output), ``done.json`` once it finished (its total
steps and wall seconds) or ``error.txt`` (the traceback) if it failed. At most
``--max-concurrent`` trials run at once (default: the CPUs of the Ray cluster).

The sweep folder DIR (default ``runs/sweep_<config name>``) also holds ``sweep.json`` (the
command and every trial with its resolved config), ``trials.csv`` and ``summary.md`` (one
row per trial: its seed and ``--set`` values, status done / running / failed / pending,
the best task training metric of its evaluations, the steps and wall seconds of its first
evaluation reaching the task's threshold, its total steps and wall seconds; the summary
adds the mean, median, min and max of the best metric, and per combination of values),
rewritten as trials start and finish, and ``_tune/`` (Ray Tune's own records).

Resuming: ``--resume DIR`` continues an interrupted sweep from ``sweep.json`` alone:
finished trials (``done.json``) are not rerun, failed and unfinished ones run again, from
their last checkpoint (``train(cfg, out, resume=True)``) where they have one, else from
the start.

Ray: by default a local Ray instance on this machine (started and stopped by the sweep;
an instance already started in this process is used as is). On a cluster, with the
project installed (``pip install -e '.[train,sweep]'``, the same Python and Ray versions)
on every node and DIR on a filesystem that every node mounts at the same path::

    ray start --head --port=6379              # on the head machine
    ray start --address=HEAD:6379             # on each other machine
    python -m agents.sweep CONFIG --seeds 0 1 2 --address HEAD:6379 --out /shared/sweep

(``--address auto`` on a machine of the cluster finds it; ``ray stop`` on each machine
ends it.) Ray Tune is an optional dependency: ``pip install earthworm-gym[sweep]``.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import csv
import dataclasses
import io
import itertools
import json
import logging
import os
import re
import shlex
import shutil
import signal
import socket
import statistics
import sys
import threading
import time
import traceback
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from agents.config import TrainConfig
from agents.run_folder import (
    DONE_MARKER,
    SWEEP_STATE_FILE,
    Evaluation,
    RunFolder,
    crossing_threshold,
    first_crossing,
    model_steps,
)
from agents.tasks import task_for_env_id
from earthworm_gym.yaml_files import EXPONENT_FLOAT, load_yaml, parse_yaml

__all__ = ["ERROR_FILE", "FORCED", "LOG_FILE", "REPORT_EVERY_S", "Sweep", "SweepError",
           "Trial", "main", "parse_set", "plan_sweep", "resume_sweep", "run_sweep", "run_trial",
           "trial_rows", "trial_status", "write_reports"]

# The sweep's state in DIR, SWEEP_STATE_FILE (the command and the trials with their resolved
# configs), and a trial's DONE_MARKER ({"steps", "wall_s", "finished"}, written once its
# training finished) are named by agents.run_folder, which evaluation reads them through.
#: in a trial's folder: the traceback of its last failed attempt
ERROR_FILE = "error.txt"
#: in a trial's folder: the output of its training (all attempts)
LOG_FILE = "train.log"
#: Ray Tune's own records in DIR (one experiment per start or resume)
TUNE_DIR = "_tune"
#: config keys the sweep sets for every trial: one thread each for torch and the physics
#: (trials are packed one per CPU) and no progress bar (no terminal in a Ray worker)
FORCED: dict[str, Any] = {"train.torch_threads": 1, "train.physics_threads": 1, "train.progress_bar": False}
#: seconds between rewrites of trials.csv and summary.md while trials run (and at each start and end)
REPORT_EVERY_S = 30.0
_STATE_VERSION = 1
_RAY_MISSING = ("Ray Tune is not installed: pip install earthworm-gym[sweep] "
                "(or pip install 'ray[tune]>=2.9')")


class SweepError(ValueError):
    """A bad sweep argument or folder; the message names the argument and what is allowed."""


@dataclasses.dataclass(frozen=True)
class Trial:
    """One training run of the sweep.

    Attributes
    ----------
    name : its folder in the sweep folder, e.g. ``s0_lr1e-4``.
    seed : ``train.seed``.
    params : ``--set`` key -> this trial's value (parsed), in the order given.
    config : the resolved, validated training config as plain sections
        (``TrainConfig.to_dict()``, as ``sweep.json`` keeps it).
    """

    name: str
    seed: int
    params: dict[str, Any]
    config: dict[str, dict[str, Any]]


@dataclasses.dataclass
class Sweep:
    """A sweep's plan and record, as saved in ``DIR/sweep.json``.

    Attributes
    ----------
    config_path : the training config file (absolute).
    seeds : ``--seeds``.
    sets : ``--set`` key -> its values as typed, in the order given.
    total_timesteps : ``--total-timesteps`` (None: the config's).
    command : the command line that started it.
    resumes : the command lines that resumed it, in order.
    trials : every trial, combination by combination, seeds inner.
    """

    config_path: str
    seeds: list[int]
    sets: dict[str, list[str]]
    total_timesteps: int | None
    command: str
    resumes: list[str]
    trials: list[Trial]

    @property
    def keys(self) -> list[str]:
        """The ``--set`` keys, in the order given."""
        return list(self.sets)

    @property
    def env_id(self) -> str:
        """The environment id of the trials (the same for all: ``env.id`` cannot be swept
        across tasks, see :func:`plan_sweep`)."""
        return self.trials[0].config["env"]["id"]

    def to_json(self) -> dict[str, Any]:
        """The JSON document of ``sweep.json``."""
        return {"version": _STATE_VERSION, **dataclasses.asdict(self)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any], source: str) -> Sweep:
        """The sweep of a ``sweep.json`` document (``SweepError`` naming ``source`` if malformed)."""
        try:
            if data["version"] != _STATE_VERSION:
                raise SweepError(f"{source}: version {data['version']!r}, this agents.sweep reads "
                                 f"version {_STATE_VERSION}")
            fields = {f.name for f in dataclasses.fields(cls)}
            kwargs = {k: data[k] for k in fields}
            kwargs["trials"] = [Trial(**t) for t in data["trials"]]
            return cls(**kwargs)
        except (KeyError, TypeError) as exc:
            raise SweepError(f"{source}: not a sweep state file ({exc!r})") from None


# ----------------------------------------------------------------------------- --set parsing
def _split_values(text: str) -> list[str]:
    """``text`` split at the commas outside brackets, braces and quotes ("[1,2],3" -> ["[1,2]", "3"])."""
    parts, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts]


def _parse_value(token: str) -> Any:
    """A ``--set`` value: the YAML scalar or flow collection ``token``, read as the config
    files are (:func:`earthworm_gym.yaml_files.parse_yaml`: ``1e-4`` is a float), and a
    number quoted as a string (``'1e-4'``) taken as the float it is too."""
    value = parse_yaml(token, f"value {token!r}")
    if isinstance(value, str) and EXPONENT_FLOAT.fullmatch(value):
        return float(value)
    return value


def parse_set(option: str) -> tuple[str, list[str], list[Any]]:
    """(key, values as typed, parsed values) of one ``--set KEY=V1,V2,...``.

    Raises :class:`SweepError` naming the option for a missing ``=``, a key that is not
    ``section.key[.sub...]``, ``train.seed`` (``--seeds``), a key of :data:`FORCED` with
    another value than the sweep's, an empty value, a value YAML cannot read, or a value
    given twice.
    """
    key, sep, text = option.partition("=")
    key = key.strip()
    if not sep:
        raise SweepError(f"--set {option!r}: expected KEY=VALUE[,VALUE...] with KEY section.key "
                         "(e.g. ppo.learning_rate=1e-4,3e-4)")
    parts = key.split(".")
    if len(parts) < 2 or not all(re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", p) for p in parts):
        raise SweepError(f"--set {option!r}: the key must be section.key (e.g. ppo.learning_rate, "
                         f"sections {sorted(TrainConfig.sections())}), or section.key.entry for an "
                         "entry of a mapping (e.g. env.kwargs.dt)")
    if key == "train.seed":
        raise SweepError("--set train.seed: not sweepable, set by --seeds")
    tokens = _split_values(text)
    values = []
    for token in tokens:
        if token == "":
            raise SweepError(f"--set {option!r}: an empty value (values are separated by commas)")
        try:
            values.append(_parse_value(token))
        except ValueError as exc:
            raise SweepError(f"--set {key}: {exc}") from None
    if key in FORCED and any(v != FORCED[key] or type(v) is not type(FORCED[key]) for v in values):
        raise SweepError(f"--set {key}: not sweepable, forced to {json.dumps(FORCED[key])} by the sweep")
    for i, v in enumerate(values):
        if any(v == w and type(v) is type(w) for w in values[:i]):
            raise SweepError(f"--set {key}: value {tokens[i]!r} given twice")
    return key, tokens, values


def _overrides(raw: Mapping[str, Any], params: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """The ``TrainConfig.from_yaml`` overrides (section -> key -> value) of ``params`` (dotted key ->
    value); a ``section.key.sub...`` entry changes a copy of the file's mapping ``section.key``."""
    out: dict[str, dict[str, Any]] = {}
    for dotted, value in params.items():
        section, key, *sub = dotted.split(".")
        target = out.setdefault(section, {})
        if not sub:
            target[key] = value
            continue
        if key not in target:  # a copy of the file's mapping (absent: an empty one)
            base = raw.get(section) if isinstance(raw.get(section), Mapping) else {}
            target[key] = copy.deepcopy(base.get(key) or {})
        node = target[key]
        for i, part in enumerate(sub):
            if not isinstance(node, dict):
                where = ".".join([section, key, *sub[:i]])
                raise SweepError(f"--set {dotted}: {where} is not a mapping in the config "
                                 f"(it is {node!r}); set {where} itself")
            if i == len(sub) - 1:
                node[part] = value
            else:
                node = node.setdefault(part, {})
    return out


# ----------------------------------------------------------------------------- trial names
def _abbreviations(keys: Sequence[str]) -> dict[str, str]:
    """Short, distinct name parts of the ``--set`` keys: a key's word if it has one
    (``gamma``), else its words' initials (``learning_rate`` -> ``lr``); where keys share
    one, the section's initial in front (``plr``, ``flr``), then the words' first three
    letters (``evaeve``, ``evaepi``), then the whole key (``train-eval_every``)."""
    def candidates(key: str) -> list[str]:
        section, *rest = key.split(".")
        words = rest[-1].split("_")
        short = words[0] if len(words) == 1 else "".join(w[:1] for w in words)
        return [short, section[:1] + short, "".join(w[:3] for w in words), key.replace(".", "-")]

    level = dict.fromkeys(keys, 0)
    while True:
        names = {k: candidates(k)[level[k]] for k in keys}
        clash = [k for k in keys if list(names.values()).count(names[k]) > 1 and level[k] < 3]
        if not clash:
            return names
        for k in clash:
            level[k] += 1


def _name_part(token: str) -> str:
    """A typed value as part of a folder name: runs of characters other than letters,
    digits and ``.+-`` become one ``-`` between the others (``[64,64]`` -> ``64-64``)."""
    return "-".join(p for p in re.split(r"[^A-Za-z0-9.+-]+", token) if p) or "x"


# ----------------------------------------------------------------------------- planning
def plan_sweep(config_path: str | Path, seeds: Sequence[int], sets: Sequence[str] = (),
               total_timesteps: int | None = None, command: str = "") -> Sweep:
    """The sweep's trials, every config loaded and validated (nothing is built or written).

    ``sets``: the ``--set`` options (:func:`parse_set`). Raises :class:`SweepError` for a
    bad option, seed or value, naming it; for a config that does not validate, with the
    config's own message after the trial that has it."""
    path = Path(config_path).resolve()
    if not path.is_file():
        raise SweepError(f"CONFIG {str(config_path)!r}: no such file")
    if not seeds:
        raise SweepError("--seeds: give at least one seed (integers >= 0)")
    for i, s in enumerate(seeds):
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise SweepError(f"--seeds: {s!r} is not an integer >= 0")
        if s in seeds[:i]:
            raise SweepError(f"--seeds: seed {s} given twice")
    if total_timesteps is not None and total_timesteps <= 0:
        raise SweepError(f"--total-timesteps {total_timesteps}: must be > 0")
    parsed: dict[str, tuple[list[str], list[Any]]] = {}
    for option in sets:
        key, tokens, values = parse_set(option)
        if key in parsed:
            raise SweepError(f"--set {key}: given twice (give its values as one comma-separated list)")
        for other in parsed:
            if key.startswith(other + ".") or other.startswith(key + "."):
                raise SweepError(f"--set {key} and --set {other}: one is inside the other; set one")
        parsed[key] = (tokens, values)
    if "train.total_timesteps" in parsed and total_timesteps is not None:
        raise SweepError("--total-timesteps and --set train.total_timesteps: give one")
    if "env.id" in parsed:
        raise SweepError("--set env.id: not sweepable (a sweep is of one task; sweep each task apart)")
    try:
        raw = load_yaml("CONFIG", path) or {}
    except ValueError as exc:
        raise SweepError(str(exc)) from None
    if not isinstance(raw, dict):
        raise SweepError(f"CONFIG {str(config_path)!r}: must be a mapping of sections "
                         f"{sorted(TrainConfig.sections())}")
    keys = list(parsed)
    swept = [k for k in keys if len(parsed[k][1]) > 1]  # in the names; one value: a setting
    abbr = _abbreviations(swept)
    combos = list(itertools.product(*(range(len(parsed[k][1])) for k in keys)))
    forced = {"train": {k.split(".", 1)[1]: v for k, v in FORCED.items()}}
    if total_timesteps is not None:
        forced["train"]["total_timesteps"] = total_timesteps
    trials = []
    for combo in combos:
        params = {k: parsed[k][1][i] for k, i in zip(keys, combo, strict=True)}
        suffix = "".join(f"_{abbr[k]}{_name_part(parsed[k][0][i])}"
                         for k, i in zip(keys, combo, strict=True) if k in abbr)
        overrides = _overrides(raw, params)
        for seed in seeds:
            ov = {**overrides, "train": {**overrides.get("train", {}), **forced["train"], "seed": seed}}
            name = f"s{seed}{suffix}"
            try:
                cfg = TrainConfig.from_yaml(path, ov).to_dict()
            except ValueError as exc:
                given = " ".join(f"{k}={parsed[k][0][i]}" for k, i in zip(keys, combo, strict=True))
                raise SweepError(f"trial {name} (seed {seed}{', ' + given if given else ''}): {exc}") from None
            trials.append(Trial(name=name, seed=seed, params=params, config=cfg))
    names = [t.name for t in trials]
    if len(set(names)) < len(names):  # values that differ only in characters a name drops
        trials = [dataclasses.replace(t, name=f"s{t.seed}_c{i // len(seeds)}") for i, t in enumerate(trials)]
    task_for_env_id(trials[0].config["env"]["id"])  # a registered task (ValueError otherwise)
    return Sweep(config_path=str(path), seeds=list(seeds), sets={k: v[0] for k, v in parsed.items()},
                 total_timesteps=total_timesteps, command=command, resumes=[], trials=trials)


# ----------------------------------------------------------------------------- one trial
def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file, so readers never see half of it."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def run_trial(config: Mapping[str, Mapping[str, Any]], out: Path) -> dict[str, Any]:
    """Run one trial's training (``config``: plain sections) into the run folder ``out`` as
    ``agents.train.train`` does; returns its ``done.json`` record ({"steps", "wall_s",
    "finished"}).

    A trial already done is not run again. One with a checkpoint continues from it
    (``train(config, out, resume=True)``); one without starts afresh in an emptied ``out``.
    The output goes to ``out/train.log``; a failure leaves its traceback in
    ``out/error.txt`` and is raised. ``wall_s``: the training's wall seconds over all its
    attempts (an interrupted attempt counted to its last evaluation, as ``evaluations.csv``).
    """
    from agents.train import train

    done = out / DONE_MARKER
    if done.is_file():
        return json.loads(done.read_text())
    run = RunFolder(out)
    resume = run.resumable()
    if out.exists() and not resume:  # an attempt stopped before its first checkpoint
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / ERROR_FILE).unlink(missing_ok=True)
    with (out / LOG_FILE).open("a", buffering=1) as log, \
            contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        print(f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} agents.sweep: "
              f"{'resuming from the last checkpoint' if resume else 'starting'}")
        start = time.perf_counter()
        try:
            cfg = TrainConfig.from_dict(config, source=str(out))
            metric = task_for_env_id(cfg.env.id).training_metric[0]
            rows = _evaluations(run, metric) if resume else []
            prior_wall = rows[-1].wall_s if rows else 0.0
            train(cfg, out, resume=resume)
        except BaseException:
            text = traceback.format_exc()
            print(text)
            _write_atomic(out / ERROR_FILE, text)
            raise
    steps = model_steps(run.final_model)
    if steps is None:
        rows = _evaluations(run, metric)
        steps = rows[-1].timesteps if rows else 0
    record = {"steps": steps, "wall_s": round(prior_wall + time.perf_counter() - start, 1),
              "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}
    _write_atomic(done, json.dumps(record) + "\n")
    return record


def _evaluations(run: RunFolder, metric: str) -> list[Evaluation]:
    """The evaluations logged so far by a trial's run (of its first stage while that runs;
    rows being written skipped)."""
    log = run.log(metric)
    if not log.path.is_file():
        log = run.first_stage.log(metric)
    try:
        return log.read(strict=False)
    except ValueError:  # a log without the metric's column (another task's): none
        return []


def _tune_trial(config: dict[str, Any], trials: dict[str, dict[str, Any]], sweep_dir: str,
                cwd: str) -> dict[str, Any]:
    """Ray Tune's function trainable: the trial ``config["trial"]`` of ``trials`` (name ->
    resolved training config), run from the driver's working directory ``cwd`` (where it
    exists: relative paths in the config, e.g. ``robot.config``, read as in the driver)."""
    if Path(cwd).is_dir():
        os.chdir(cwd)  # Tune starts a trial in its own records' folder
    name = config["trial"]
    return run_trial(trials[name], Path(sweep_dir) / name)


def _tune_dirname(trial: Any) -> str:
    """Ray Tune's folder name of a trial: the sweep's trial name."""
    return str(trial.config["trial"])


# ----------------------------------------------------------------------------- reports
def trial_status(sweep_dir: Path, name: str, running: Iterable[str] = (),
                 failed: Iterable[str] = ()) -> str:
    """``done`` (``done.json``), ``running`` (in ``running``), ``failed`` (``error.txt``,
    or in ``failed``) or ``pending``."""
    out = sweep_dir / name
    if (out / DONE_MARKER).is_file():
        return "done"
    if name in set(running):
        return "running"
    if name in set(failed) or (out / ERROR_FILE).is_file():
        return "failed"
    return "pending"


def _task_metric_and_threshold(env_id: str) -> tuple[str, float | None]:
    """The task's training metric (``evaluations.csv`` column) and its threshold (None: none)."""
    spec = task_for_env_id(env_id)
    return spec.training_metric[0], crossing_threshold(spec)


def _format(value: Any) -> str:
    """A parameter value as written in trials.csv: strings as they are, else JSON (true, null, [64, 64])."""
    return value if isinstance(value, str) else json.dumps(value)


def trial_rows(sweep: Sweep, sweep_dir: Path, running: Iterable[str] = (),
               failed: Iterable[str] = ()) -> tuple[list[str], list[dict[str, str]]]:
    """(columns, rows) of ``trials.csv``: trial, seed, one column per ``--set`` key, status,
    ``best_<metric>``, ``steps_to_threshold``, ``wall_s_to_threshold``, ``total_steps``,
    ``total_wall_s``. Unfinished trials give their values so far; empty cells: none yet
    (or no threshold for the task)."""
    metric, threshold = _task_metric_and_threshold(sweep.env_id)
    columns = ["trial", "seed", *sweep.keys, "status", f"best_{metric}", "steps_to_threshold",
               "wall_s_to_threshold", "total_steps", "total_wall_s"]
    running, failed = set(running), set(failed)
    rows = []
    for t in sweep.trials:
        out = sweep_dir / t.name
        evals = _evaluations(RunFolder(out), metric)
        status = trial_status(sweep_dir, t.name, running, failed)
        row = {"trial": t.name, "seed": str(t.seed), **{k: _format(t.params[k]) for k in sweep.keys},
               "status": status, f"best_{metric}": "", "steps_to_threshold": "",
               "wall_s_to_threshold": "", "total_steps": "", "total_wall_s": ""}
        if evals:
            row[f"best_{metric}"] = f"{max(e.metric for e in evals):.5g}"
            row["total_steps"], row["total_wall_s"] = str(evals[-1].timesteps), f"{evals[-1].wall_s:.1f}"
            first = first_crossing(evals, threshold)
            if first is not None:
                row["steps_to_threshold"], row["wall_s_to_threshold"] = str(first.timesteps), f"{first.wall_s:.1f}"
        if status == "done":
            with contextlib.suppress(OSError, ValueError, KeyError):
                record = json.loads((out / DONE_MARKER).read_text())
                row["total_steps"], row["total_wall_s"] = str(record["steps"]), f"{record['wall_s']:.1f}"
        rows.append(row)
    return columns, rows


def _stats(values: Sequence[float]) -> str:
    """``mean m, median m, min a, max b (n)`` of ``values``."""
    if not values:
        return "no values yet"
    return (f"mean {statistics.fmean(values):.5g}, median {statistics.median(values):.5g}, "
            f"min {min(values):.5g}, max {max(values):.5g} (n = {len(values)})")


def _md_table(columns: Sequence[str], rows: Iterable[Mapping[str, str]]) -> list[str]:
    def cell(s: str) -> str:
        return s.replace("|", "\\|")

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(r[c]) for c in columns) + " |" for r in rows]
    return lines


def write_reports(sweep: Sweep, sweep_dir: Path, running: Iterable[str] = (),
                  failed: Iterable[str] = ()) -> None:
    """Rewrite ``DIR/trials.csv`` and ``DIR/summary.md`` from the trials' folders."""
    columns, rows = trial_rows(sweep, sweep_dir, running, failed)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    _write_atomic(sweep_dir / "trials.csv", buf.getvalue())

    metric, threshold = _task_metric_and_threshold(sweep.env_id)
    best = f"best_{metric}"
    counts = {s: sum(r["status"] == s for r in rows) for s in ("done", "running", "failed", "pending")}
    values = [float(r[best]) for r in rows if r[best]]
    reached = sum(bool(r["steps_to_threshold"]) for r in rows)
    lines = [f"# Sweep {sweep_dir.name}", "",
             f"- config: `{sweep.config_path}`",
             f"- task: `{sweep.env_id}`, training metric `{metric}`, threshold "
             + ("none set for the task" if threshold is None else f"{threshold:g} (reached by {reached} trials)"),
             f"- trials: {len(rows)} (" + ", ".join(f"{n} {s}" for s, n in counts.items()) + ")",
             f"- {best} over trials: {_stats(values)}",
             f"- updated {time.strftime('%Y-%m-%d %H:%M:%S')}", "",
             "Made by:", "", "```", sweep.command, *sweep.resumes, "```", ""]
    swept = [k for k in sweep.keys if len(sweep.sets[k]) > 1]
    if swept:  # several combinations: the best metric of each, over its seeds
        lines += [f"## {best} by combination (over seeds)", ""]
        combos: dict[tuple[str, ...], list[float]] = {}
        for r in rows:
            values_of = combos.setdefault(tuple(r[k] for k in swept), [])
            if r[best]:
                values_of.append(float(r[best]))
        lines += _md_table([*swept, f"{best} over seeds"],
                           [{**dict(zip(swept, k, strict=True)), f"{best} over seeds": _stats(v)}
                            for k, v in combos.items()])
        lines.append("")
    lines += ["## Trials", "", *_md_table(columns, rows), ""]
    _write_atomic(sweep_dir / "summary.md", "\n".join(lines))


# ----------------------------------------------------------------------------- running
def _import_ray() -> Any:
    """The ``ray`` module with Ray Tune (``SweepError`` telling how to install it if missing)."""
    try:
        import ray
        import ray.tune  # noqa: F401
    except ImportError:
        raise SweepError(_RAY_MISSING) from None
    return ray


def _check_address(address: str | None, timeout_s: float = 5.0) -> None:
    """``SweepError`` if ``address`` is ``HOST:PORT`` and nothing accepts a connection
    there within ``timeout_s`` (Ray itself retries for minutes); ``auto``, ``ray://``
    addresses and None are left to Ray."""
    if address is None or address == "auto" or "://" in address:
        return
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise SweepError(f"--address {address!r}: must be HOST:PORT (e.g. 10.0.0.1:6379, the head "
                         "node's `ray start --head` port) or auto")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise SweepError(f"--address {address}: no Ray cluster reachable there ({exc}); start one "
                         "with `ray start --head --port=PORT` (python -m agents.sweep --help)") from None


def _start_ray(address: str | None) -> bool:
    """Connect to Ray: the cluster at ``address``, else a new local instance (no dashboard,
    warnings only, workers' output not forwarded: each trial has its train.log). Returns
    whether this call started the connection (and so should shut it down); an instance
    already started in this process is used as is."""
    ray = _import_ray()
    if ray.is_initialized():
        return False
    _check_address(address)
    kwargs: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False}
    if address is None:  # "local": a new instance even when a cluster runs on this machine
        kwargs.update(address="local", include_dashboard=False)
    else:
        kwargs["address"] = address
    try:
        ray.init(**kwargs)
    except ConnectionError as exc:  # e.g. auto and no cluster on this machine
        raise SweepError(f"--address {address}: {exc}") from None
    return True


def _save_state(sweep: Sweep, sweep_dir: Path) -> None:
    _write_atomic(sweep_dir / SWEEP_STATE_FILE, json.dumps(sweep.to_json(), indent=1) + "\n")


def run_sweep(sweep: Sweep, sweep_dir: Path, max_concurrent: int | None = None,
              address: str | None = None) -> dict[str, str]:
    """Run the sweep's trials that are not done, on Ray Tune; returns trial name -> status.

    ``max_concurrent`` None: the Ray cluster's CPUs. Ray is started (and stopped) only if
    some trial is left to run, before anything is written (a Ray that cannot start leaves
    no sweep folder behind); then ``sweep.json`` is written, and ``trials.csv`` and
    ``summary.md`` at the start, as trials start and end, and at the end.
    """
    sweep_dir = sweep_dir.resolve()
    todo = [t for t in sweep.trials if trial_status(sweep_dir, t.name) != "done"]
    started = _start_ray(address) if todo else False
    try:
        sweep_dir.mkdir(parents=True, exist_ok=True)
        _save_state(sweep, sweep_dir)
        for t in todo:  # to run again: no longer failed
            (sweep_dir / t.name / ERROR_FILE).unlink(missing_ok=True)
        write_reports(sweep, sweep_dir)
        try:
            if todo:
                _fit(sweep, sweep_dir, todo, max_concurrent)
        finally:  # also when stopped: the trials left unfinished show as pending
            write_reports(sweep, sweep_dir)
    finally:
        if started:
            import ray

            ray.shutdown()
    return {t.name: trial_status(sweep_dir, t.name) for t in sweep.trials}


class _Terminated(SystemExit):
    """The sweep's process got SIGTERM or SIGHUP; ``code``: 128 + the signal's number."""


@contextlib.contextmanager
def _signals_stop(received: list[int]) -> Iterator[None]:
    """While open (in the main thread), SIGTERM and SIGHUP (a closed terminal or session)
    append their number to ``received`` instead of ending the process, for the caller to
    stop its trials and clean up (an exception raised in the handler would surface inside
    Ray's wait as a plain ``SystemExit(1)``); a second signal gets the previous handler.
    SIGINT stays Ray Tune's own (it stops the trials and returns)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    names = [n for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n)]
    previous: dict[str, Any] = {}

    def record(signum: int, frame: Any) -> None:
        received.append(signum)
        for n, handler in previous.items():
            signal.signal(getattr(signal, n), handler)

    previous.update({n: signal.signal(getattr(signal, n), record) for n in names})
    try:
        yield
    finally:
        for n, handler in previous.items():
            signal.signal(getattr(signal, n), handler)


def _fit(sweep: Sweep, sweep_dir: Path, todo: Sequence[Trial], max_concurrent: int | None) -> None:
    """Ray Tune's run of the trials ``todo`` (1 CPU each), reports rewritten as they start and end."""
    import ray
    from ray import tune

    running: set[str] = set()
    failed: set[str] = set()

    last_write = [time.monotonic()]

    def event(name: str, what: str) -> None:
        write_reports(sweep, sweep_dir, running, failed)
        last_write[0] = time.monotonic()
        done = sum(trial_status(sweep_dir, t.name) == "done" for t in sweep.trials)
        print(f"[{time.strftime('%H:%M:%S')}] {name}: {what} ({done}/{len(sweep.trials)} done, "
              f"{len(running)} running, {len(failed)} failed)", flush=True)

    received: list[int] = []  # SIGTERM / SIGHUP numbers

    class StopOnSignal(tune.Stopper):
        """Stops every trial once the process got SIGTERM or SIGHUP (Tune asks every step)."""

        def __call__(self, trial_id: str, result: dict) -> bool:
            return False

        def stop_all(self) -> bool:
            return bool(received)

    class Reports(tune.Callback):
        """Rewrites trials.csv and summary.md as trials start and end, with a line on the console."""

        def on_trial_start(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
            running.add(trial.config["trial"])
            event(trial.config["trial"], "started")

        def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
            running.discard(trial.config["trial"])
            event(trial.config["trial"], "done")

        def on_step_end(self, iteration: int, trials: list, **info: Any) -> None:
            if time.monotonic() - last_write[0] > REPORT_EVERY_S:  # the running trials' progress
                write_reports(sweep, sweep_dir, running, failed)
                last_write[0] = time.monotonic()

        def on_trial_error(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
            name = trial.config["trial"]
            running.discard(name)
            failed.add(name)
            error = sweep_dir / name / ERROR_FILE
            if not error.is_file():  # the process died before writing it (killed, node lost)
                error.parent.mkdir(parents=True, exist_ok=True)
                _write_atomic(error, f"the trial's Ray worker failed: {getattr(trial, 'error_file', '')}\n")
            event(name, f"FAILED, see {error}")

    if max_concurrent is None:
        max_concurrent = max(int(ray.cluster_resources().get("CPU", 1)), 1)
    trainable = tune.with_resources(
        tune.with_parameters(_tune_trial, trials={t.name: t.config for t in todo},
                             sweep_dir=str(sweep_dir), cwd=os.getcwd()),
        {"cpu": 1})
    tune_dir = sweep_dir / TUNE_DIR
    attempt = len(list(tune_dir.glob("attempt*"))) if tune_dir.is_dir() else 0
    tuner = tune.Tuner(
        trainable,
        param_space={"trial": tune.grid_search([t.name for t in todo])},
        tune_config=tune.TuneConfig(max_concurrent_trials=max_concurrent, reuse_actors=False,
                                    trial_name_creator=_tune_dirname, trial_dirname_creator=_tune_dirname),
        run_config=tune.RunConfig(name=f"attempt{attempt}", storage_path=str(tune_dir), verbose=0,
                                  failure_config=tune.FailureConfig(max_failures=0),
                                  callbacks=[Reports()], stop=StopOnSignal()),
    )
    print(f"{len(todo)} trials to run, at most {max_concurrent} at once; progress in "
          f"{sweep_dir / 'trials.csv'}", flush=True)
    # Tune's default console output prints a banner whatever the verbosity; its older
    # output (read from this variable when fit starts) is silent at verbose 0
    previous = os.environ.get("RAY_AIR_NEW_OUTPUT")
    os.environ["RAY_AIR_NEW_OUTPUT"] = "0"
    try:
        with _signals_stop(received):
            tuner.fit()
    finally:
        if previous is None:
            os.environ.pop("RAY_AIR_NEW_OUTPUT", None)
        else:
            os.environ["RAY_AIR_NEW_OUTPUT"] = previous
    if received:
        raise _Terminated(128 + received[0])


def resume_sweep(sweep_dir: Path, command: str = "", max_concurrent: int | None = None,
                 address: str | None = None) -> dict[str, str]:
    """Continue the sweep in ``sweep_dir`` (:func:`run_sweep` of its ``sweep.json``): done
    trials are kept, the others run (from their last checkpoint where they have one).
    Raises :class:`SweepError` for a folder without a sweep, or a stored config that no
    longer validates."""
    state = sweep_dir / SWEEP_STATE_FILE
    if not sweep_dir.is_dir():
        raise SweepError(f"--resume {str(sweep_dir)!r}: no such folder")
    if not state.is_file():
        raise SweepError(f"--resume {str(sweep_dir)!r}: no {SWEEP_STATE_FILE} in it (not a sweep folder)")
    try:
        sweep = Sweep.from_json(json.loads(state.read_text()), str(state))
    except json.JSONDecodeError as exc:
        raise SweepError(f"{state}: not valid JSON ({exc})") from None
    for t in sweep.trials:
        if trial_status(sweep_dir, t.name) != "done":
            try:
                TrainConfig.from_dict(t.config, source=f"{state} trial {t.name}")
            except ValueError as exc:
                raise SweepError(str(exc)) from None
    if command:
        sweep.resumes.append(command)
    return run_sweep(sweep, sweep_dir, max_concurrent, address)


# ----------------------------------------------------------------------------- command line
def _check_out(out: Path) -> None:
    """``SweepError`` if ``out`` holds a sweep or other files already."""
    if (out / SWEEP_STATE_FILE).is_file():
        raise SweepError(f"--out {str(out)!r}: holds a sweep already; continue it with --resume "
                         f"{str(out)!r}, or give another --out")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise SweepError(f"--out {str(out)!r}: exists and is not an empty folder")


def main(argv: Sequence[str] | None = None) -> None:
    """The command line (module docstring). Exits 0 when every trial is done, 1 when some
    failed or are left unfinished, 2 for bad arguments (before Ray starts)."""
    ap = argparse.ArgumentParser(prog="python -m agents.sweep", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("config", nargs="?", type=Path, help="training config (configs/ppo_*.yaml)")
    ap.add_argument("--seeds", type=int, nargs="+", help="train.seed of the trials (integers >= 0)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=V1,V2,...",
                    help="sweep a config key (section.key) over comma-separated YAML values; repeatable")
    ap.add_argument("--total-timesteps", type=int, help="train.total_timesteps of every trial")
    ap.add_argument("--max-concurrent", type=int, help="trials at once (default: the Ray cluster's CPUs)")
    ap.add_argument("--address", help="an existing Ray cluster (HEAD:6379, or auto); default: a local instance")
    ap.add_argument("--out", type=Path, help="sweep folder (default runs/sweep_<config name>)")
    ap.add_argument("--resume", type=Path, metavar="DIR", help="continue the sweep in DIR")
    args = ap.parse_args(argv)
    command = shlex.join(["python", "-m", "agents.sweep", *(sys.argv[1:] if argv is None else argv)])
    if args.max_concurrent is not None and args.max_concurrent < 1:
        ap.error(f"--max-concurrent {args.max_concurrent}: must be >= 1")
    try:
        if args.resume is not None:
            given = [o for o, v in (("CONFIG", args.config), ("--seeds", args.seeds), ("--set", args.sets),
                                    ("--total-timesteps", args.total_timesteps), ("--out", args.out)) if v]
            if given:
                ap.error(f"--resume takes only --max-concurrent and --address (not {', '.join(given)}): "
                         "the sweep's own settings are in its sweep.json")
            _import_ray()
            _check_address(args.address)
            statuses = resume_sweep(args.resume, command, args.max_concurrent, args.address)
            sweep_dir = args.resume
        else:
            if args.config is None:
                ap.error("a config file (or --resume DIR) is required")
            if not args.seeds:
                ap.error("--seeds is required (e.g. --seeds 0 1 2)")
            sweep = plan_sweep(args.config, args.seeds, args.sets, args.total_timesteps, command)
            stage2 = max(t.config["finetune"]["total_timesteps"] for t in sweep.trials)
            if args.total_timesteps is not None and stage2 > 0:
                print(f"note: --total-timesteps sets the first stage; finetune.total_timesteps = {stage2} "
                      "adds a second (--set finetune.total_timesteps=0 drops it)", file=sys.stderr)
            sweep_dir = args.out or Path("runs") / f"sweep_{args.config.stem}"
            _check_out(sweep_dir)
            _import_ray()
            _check_address(args.address)
            statuses = run_sweep(sweep, sweep_dir, args.max_concurrent, args.address)
    except SweepError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    except _Terminated as exc:
        where = args.resume or args.out or Path("runs") / f"sweep_{args.config.stem}"
        print(f"stopped by a signal; continue with: python -m agents.sweep --resume "
              f"{shlex.quote(str(where))}", file=sys.stderr)
        raise SystemExit(exc.code) from None
    left = {s: [n for n, st in statuses.items() if st == s] for s in ("failed", "pending", "running")}
    done = sum(st == "done" for st in statuses.values())
    print(f"{done}/{len(statuses)} trials done -> {sweep_dir / 'trials.csv'}, {sweep_dir / 'summary.md'}")
    if left["failed"]:
        print(f"failed: {', '.join(left['failed'])} (see {sweep_dir}/<trial>/{ERROR_FILE})", file=sys.stderr)
    if left["failed"] or left["pending"] or left["running"]:
        print(f"continue with: python -m agents.sweep --resume {shlex.quote(str(sweep_dir))}", file=sys.stderr)
        raise SystemExit(1)


if __name__ == "__main__":
    main()
