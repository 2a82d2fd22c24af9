"""The evaluation's report: JSON-safe values, the markdown table, and the files written."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluate.metrics import PHYSICS_DT_TOLERANCE
from agents.tasks import task_spec

__all__ = ["fmt", "format_markdown", "json_safe", "write_report"]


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


def _cell(mean: float | None, std: float | None, n_valid: int, n: int, spec: str) -> str:
    """``mean ± std``, with ``(n=k)`` when only k of the n episodes define it; ``-`` if none."""
    if mean is None or not math.isfinite(mean):
        return "-"
    s = f"{mean:{spec}} ± {std:{spec}}"
    return s if n_valid == n else f"{s} (n={n_valid})"


def format_markdown(result: Mapping[str, Any]) -> str:
    """The markdown report of an :func:`~agents.evaluate.evaluate_task` result: a header,
    the metrics table (one row per policy and model, cells ``mean ± std``) and, if run, the
    physics-dt check table."""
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
    check = result.get("physics_dt_check")
    if check:
        label = spec.headline[1]
        lines += ["", f"## physics_dt check: {label} at physics_dt factor 1 and 4 "
                  f"(tolerance {100 * PHYSICS_DT_TOLERANCE:g} %)", "",
                  "| policy | model | factor 1 | factor 4 | relative change (%) | ok |",
                  "|---|---|---|---|---|---|"]
        for c in check:
            rel = c["relative_change"]
            lines.append(
                f"| {c['policy']} | {c['model']} | {fmt(c['factor_1'], '.4g')} "
                f"| {fmt(c['factor_4'], '.4g')} | {fmt(None if rel is None else 100 * rel, '.3f')} "
                f"| {'yes' if c['ok'] else 'NO'} |")
    return "\n".join(lines) + "\n"


def write_report(result: Mapping[str, Any], markdown: str) -> None:
    """Write ``markdown`` and ``result`` (strict JSON, no NaN) to the files named in
    ``result["files"]["markdown"]`` and ``["json"]``."""
    Path(result["files"]["markdown"]).write_text(markdown)
    Path(result["files"]["json"]).write_text(json.dumps(result, indent=1, allow_nan=False) + "\n")
