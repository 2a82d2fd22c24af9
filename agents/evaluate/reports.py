"""The evaluations' reports: JSON-safe values, the JSON result and its command line, the
markdown of :func:`~agents.evaluate.evaluate_task` and of
:func:`~agents.evaluate.evaluate_runs`, and the files written."""

from __future__ import annotations

import json
import math
import shlex
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluate.metrics import (
    CHANGE_CI_MIN_EPISODES,
    PHYSICS_DT_CHECK_FACTOR,
    PHYSICS_DT_TOLERANCE,
)
from agents.tasks import TaskSpec, task_spec

__all__ = ["CHECK_FORMAT", "Log", "command_line", "finish_report", "fmt", "format_markdown",
           "format_runs_markdown", "json_result", "json_safe", "physics_dt_lines",
           "report_paths", "write_report"]

#: Where an evaluation writes its progress messages (``print`` by default).
Log = Callable[[str], Any]


def json_safe(x: Any) -> Any:
    """JSON-safe copy: non-finite floats -> None, numpy scalars/arrays -> Python, paths ->
    strings, mappings -> dicts with string keys, tuples -> lists."""
    if isinstance(x, Mapping):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, Path):
        return str(x)
    return x


def fmt(x: float | None, spec: str) -> str:
    """``x`` formatted with ``spec``, ``-`` when undefined (None or not finite)."""
    return "-" if x is None or not math.isfinite(x) else format(x, spec)


def command_line(command: str | None) -> str:
    """``command``, or this process's ``python -m agents.evaluate`` command line."""
    if command is not None:
        return command
    return " ".join(shlex.quote(a)
                    for a in [sys.executable, "-m", "agents.evaluate", *sys.argv[1:]])


def json_result(fields: Mapping[str, Any], command: str | None) -> dict[str, Any]:
    """The JSON result of an evaluation: ``fields``, then ``files`` (empty until
    :func:`finish_report`) and ``command`` (:func:`command_line`), made JSON-safe."""
    return json_safe({**fields, "files": {}, "command": command_line(command)})


def report_paths(out: Path, stem: str) -> dict[str, Path]:
    """The report files ``<out>/<stem>.md`` and ``.json``, by name."""
    return {"markdown": out / f"{stem}.md", "json": out / f"{stem}.json"}


def _cell(mean: float | None, std: float | None, n_valid: int, n: int, spec: str) -> str:
    """``mean ± std``, with ``(n=k)`` when only k of the n episodes define it; ``-`` if none."""
    if mean is None or not math.isfinite(mean):
        return "-"
    s = f"{mean:{spec}} ± {std:{spec}}"
    return s if n_valid == n else f"{s} (n={n_valid})"


#: Format of the headline values in the physics-step check (more digits than the tables:
#: the changes it judges are small).
CHECK_FORMAT = ".4g"


def _percent(rel: float | None, diverging: bool) -> str:
    """A relative change in %; an undefined one that diverges: defined at one factor only."""
    if rel is None or not math.isfinite(rel):
        return "defined at one factor only" if diverging else "-"
    return format(100 * rel, ".3f")


def _signed_cell(c: Mapping[str, Any]) -> str:
    """``+1.23 [-0.40, +2.90] undecided``: a check row's signed change of the mean (%),
    its interval and verdict (``-`` where the row predates them or none is defined)."""
    signed, ci = c.get("signed_change"), c.get("signed_change_ci")
    if signed is None or not math.isfinite(signed):
        return "-"
    lo, hi = ci if ci is not None else (None, None)  # JSON keeps NaN and inf as None
    finite = all(x is not None and math.isfinite(x) for x in (lo, hi))
    interval = f" [{100 * lo:+.2f}, {100 * hi:+.2f}]" if finite else ""
    return f"{100 * signed:+.2f}{interval} {c.get('mean_verdict', '')}".rstrip()


def physics_dt_lines(result: Mapping[str, Any]) -> list[str]:
    """The markdown of ``result["physics_dt_check"]`` (no lines when absent): per policy
    (run) and model the headline at physics_dt factors 1 and 4, the relative change of the
    mean, its signed value with its paired-bootstrap interval and verdict, the worst
    episode, the diverging episodes and both rules; then every diverging episode, then
    every episode (with its length in control steps at both factors where
    the check holds it: :func:`~agents.evaluate.quarter_step_check`)."""
    check = result.get("physics_dt_check")
    if not check:
        return []
    spec = task_spec(result["task"])
    label, f = spec.headline[1], CHECK_FORMAT
    tol = f"{100 * PHYSICS_DT_TOLERANCE:g} %"
    seeded = "seed" in check[0]
    head = "| run | seed | model |" if seeded else "| policy | model |"
    def who(c: Mapping[str, Any]) -> str:
        return (f"| {c['run']} | {c['seed']} | {c['model']} |" if seeded
                else f"| {c['policy']} | {c['model']} |")
    n_ep = len(check[0]["episodes"])
    seeds = [e["seed"] for e in check[0]["episodes"]]
    lines = ["", f"## physics_dt check: {label} at physics_dt factor 1 and "
             f"{PHYSICS_DT_CHECK_FACTOR:g} (tolerance {tol})", "",
             f"- {n_ep} episodes (reset seeds {seeds[0]}..{seeds[-1]}), the same at both "
             "factors; change = |m_4 - m_1| / |m_1|; an episode diverges when its change is "
             f"not below {tol} (or it defines the metric at one factor only); "
             "ok: the mean's change is below it and no episode diverges; the signed change "
             "of the mean with its 95 % interval (paired bootstrap over the episodes): "
             f"within (inside +-{tol}), beyond (outside), undecided (straddling a bound, "
             f"under {CHANGE_CI_MIN_EPISODES} episodes, or an episode defined at one factor "
             "only: more episodes needed); it is over the episodes defined at both factors",
             "",
             head + " factor 1 (mean) | factor 4 (mean) | change of the mean (%) "
             "| signed change [95 % CI] (%) "
             "| worst episode (%) | diverging episodes | mean ok | episodes ok | ok |",
             "|" + "---|" * (head.count("|") - 1 + 9)]
    for c in check:
        w = c["worst_episode"]
        worst = "-" if w is None else (f"{_percent(w['relative_change'], w['diverging'])} "
                                       f"(seed {w['seed']})")
        lines.append(
            f"{who(c)} {fmt(c['factor_1'], f)} | {fmt(c['factor_4'], f)} "
            f"| {_percent(c['relative_change'], False)} | {_signed_cell(c)} | {worst} "
            f"| {c['diverging_episodes']} of {len(c['episodes'])} "
            f"| {'yes' if c['ok_mean'] else 'NO'} | {'yes' if c['ok_episodes'] else 'NO'} "
            f"| {'yes' if c['ok'] else '**NO**'} |")
    ep_head = head + " episode seed | factor 1 | factor 4 | change (%) | steps at 1 | steps at 4 |"
    ep_rule = "|" + "---|" * (ep_head.count("|") - 1)
    def episode_rows(diverging_only: bool) -> list[str]:
        return [f"{who(c)} {e['seed']} | {fmt(e['factor_1'], f)} | {fmt(e['factor_4'], f)} "
                f"| {_percent(e['relative_change'], e['diverging'])} "
                f"| {e.get('steps_factor_1', '-')} | {e.get('steps_factor_4', '-')} |"
                for c in check for e in c["episodes"] if e["diverging"] or not diverging_only]
    div = episode_rows(True)
    lines += ["", "### Diverging episodes", ""]
    lines += [ep_head, ep_rule, *div] if div else ["None."]
    lines += ["", "### Every episode", "", ep_head, ep_rule, *episode_rows(False)]
    return lines


def format_markdown(result: Mapping[str, Any]) -> str:
    """The markdown report of an :func:`~agents.evaluate.evaluate_task` result: a header,
    the metrics table (one row per policy and model, cells ``mean ± std``; one row per
    model not applicable to the task, with the reason) and, if run, the physics-dt check
    table."""
    spec = task_spec(result["task"])
    cols = spec.metrics
    lines = [
        f"# {spec.name} evaluation",
        "",
        f"- command: `{result['command']}`",
        f"- episodes: {result['episodes']} (seeds {result['seeds'][0]}..{result['seeds'][-1]}), "
        f"{result['max_episode_steps']} steps of dt = {result['dt']:g} s "
        f"({result['max_episode_steps'] * result['dt']:g} s); "
        f"physics_dt = {result['physics_dt']:g} s (factor {result['physics_dt_factor']:g})",
        f"- learned policy: {result['learned']['path'] if result['learned'] else 'none'}",
        "- cells: mean ± std over episodes (population std); `-`: undefined; (n=k): only k "
        "episodes define it",
        "",
        "| policy | model | gait | " + " | ".join(h for _, h, _ in cols) + " |",
        "|" + "---|" * (3 + len(cols)),
    ]
    for row in result["rows"]:
        cells = [_cell(row["mean"][k], row["std"][k], row["n_valid"][k], row["episodes"], f)
                 for k, _, f in cols]
        label = row["label"].replace("|", "\\|")
        lines.append(f"| {row['policy']} | {row['model']} | {label} | "
                     + " | ".join(cells) + " |")
    for model, reason in result["not_applicable"].items():
        lines.append(f"| every policy | {model} | not applicable: {reason.replace('|', '/')} | "
                     + " | ".join("-" for _ in cols) + " |")
    lines += physics_dt_lines(result)
    return "\n".join(lines) + "\n"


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
    """The markdown report of an :func:`~agents.evaluate.evaluate_runs` result: the setup, then per model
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
    lines += physics_dt_lines(result)
    curves = result["learning_curves"]
    thr = curves["threshold"]
    lines += ["", "## Training", "",
              f"Training metric `{curves['metric']}` (evaluations.csv); threshold "
              + ("none set for the task" if thr is None else f"{thr:g}") + ".", "",
              "| run | seed | best | steps to threshold | wall min to threshold |",
              "|---|---|---|---|---|"]
    for c in curves["runs"]:
        if not len(c["wall_s"]):  # a shipped seed whose log the folder does not keep
            lines.append(f"| {c['run']} | {c['seed']} | no log | | |")
            continue
        w = c["wall_s_to_threshold"]
        lines.append(f"| {c['run']} | {c['seed']} | {fmt(c['best'], '.4g')} "
                     f"| {c['steps_to_threshold'] if c['steps_to_threshold'] is not None else '-'} "
                     f"| {'-' if w is None else format(w / 60.0, '.1f')} |")
    files = result.get("files") or {}
    if files:
        lines += ["", "Files: " + ", ".join(f"`{Path(v).name}`" for v in files.values())]
    return "\n".join(lines) + "\n"


def write_report(result: Mapping[str, Any], markdown: str) -> None:
    """Write ``markdown`` and ``result`` (strict JSON, no NaN) to the files named in
    ``result["files"]["markdown"]`` and ``["json"]``."""
    Path(result["files"]["markdown"]).write_text(markdown)
    Path(result["files"]["json"]).write_text(json.dumps(result, indent=1, allow_nan=False) + "\n")


def finish_report(result: dict[str, Any], files: Mapping[str, Path] | None,
                  markdown: Callable[[Mapping[str, Any]], str], t_start: float,
                  log: Log) -> dict[str, Any]:
    """Complete ``result`` (of :func:`json_result`) and report it: its ``files`` (None:
    nothing written) and ``runtime_s`` since ``t_start`` (``time.perf_counter``); the
    markdown of ``markdown(result)`` logged and, with ``files``, written with the JSON
    (:func:`write_report`). Returns ``result``."""
    if files is not None:
        result["files"] = {k: str(v) for k, v in files.items()}
    result["runtime_s"] = time.perf_counter() - t_start
    md = markdown(result)
    if files is not None:
        write_report(result, md)
    log("\n" + md)
    return result
