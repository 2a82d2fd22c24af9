"""The hand-designed baselines of a task and the cached gait search that feeds them.

A task's baselines are listed in the registry (:attr:`agents.tasks.TaskSpec.baselines`);
this module turns each :class:`~agents.tasks.BaselineSpec` into a policy with SB3's
``predict`` (``earthworm_gym.policies``). Searched gaits come from
:mod:`agents.gait_search`, cached as JSON (gait parameters, rebuilt into ``Gait`` objects by
:func:`agents.gait_search.gait_from_dict`).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from agents import gait_search as gs
from agents import optimize_gait
from agents.evaluate.reports import json_safe
from agents.gait_search import gait_from_dict, gait_to_dict
from agents.tasks import BaselineSpec, task_spec
from earthworm_gym import checks
from earthworm_gym.gaits import Gait, preset
from earthworm_gym.params import RobotParams
from earthworm_gym.policies import (
    CommandController,
    GaitPolicy,
    HeadingFeedbackController,
    TurnController,
    WaypointController,
)

__all__ = ["SEARCH_RESULTS", "Baseline", "baseline_policies", "gait_from_dict", "gait_to_dict",
           "search_cache_path", "searched_gaits"]

#: search kind -> the names :func:`searched_gaits` returns for it: the fastest straight gait
#: of each family; the fastest gait turning left.
SEARCH_RESULTS = {"straight": ("discrete", "phase"), "turn": ("turn",)}
#: Result fields kept in the cache and in the evaluation's JSON (besides ``gait``).
_SEARCH_FIELDS = ("label", "family", "period", "speed_mm_s", "body_lengths_per_period",
                  "lateral_drift", "heading_rate_deg_s", "heading_change_per_period_deg",
                  "turning_radius", "cost_of_transport")


@dataclasses.dataclass
class Baseline:
    """A policy to evaluate: ``name`` (table key), ``label`` (what it is), ``policy``
    (with SB3's ``predict``) and ``period`` (s, the gait period of an open-loop gait,
    else ``None``)."""

    name: str
    label: str
    policy: Any
    period: float | None = None


# ----------------------------------------------------------------------------- gaits
def _search_entry(result: Mapping[str, Any]) -> dict[str, Any]:
    out = {k: result[k] for k in _SEARCH_FIELDS if k in result}
    out["gait"] = gait_to_dict(result["gait"])
    return out


# ----------------------------------------------------------------------------- search
def _search_straight(params: RobotParams, model: str, dt: float, processes: int
                     ) -> dict[str, dict[str, Any]]:
    ranked = gs.search(params, "straight", model, top=None, dt_control=dt, processes=processes)
    results = {}
    for family in SEARCH_RESULTS["straight"]:
        best = next((r for r in ranked if r["family"] == family), None)
        if best is not None:
            results[family] = best
    return results


def _search_turn(params: RobotParams, model: str, dt: float, processes: int
                 ) -> dict[str, dict[str, Any]]:
    return {"turn": gs.best_turn(params, model, direction="left", dt_control=dt,
                                 processes=processes)}


_SEARCHES: dict[str, Callable[[RobotParams, str, float, int], dict[str, dict[str, Any]]]] = {
    "straight": _search_straight,
    "turn": _search_turn,
}


def search_cache_path(cache_dir: str | Path, kind: str, model: str) -> Path:
    """``<cache_dir>/gait_search_<kind>_<model>.json``."""
    return Path(cache_dir) / f"gait_search_{kind}_{model}.json"


def searched_gaits(kind: str, model: str, params: RobotParams, dt: float,
                   cache_dir: str | Path | None, *, processes: int = 1,
                   refresh: bool = False, log: Callable[[str], Any] = print
                   ) -> dict[str, dict[str, Any]]:
    """The grid-searched gaits of ``kind`` on ``model``, from the cache if it is valid.

    Parameters
    ----------
    kind : ``'straight'``: ``{'discrete': ..., 'phase': ...}`` the fastest straight gait of
        each family (a family with no straight gait is missing); ``'turn'``:
        ``{'turn': ...}`` the fastest turning gait, bending left.
    model : ``'dynamic'`` or ``'kinematic'``.
    params, dt : the robot and the control period (s) of the search.
    cache_dir : folder of :func:`search_cache_path` (``None``: no cache). The cache is
        used when its robot, control period and model are those asked for.
    processes : worker processes of the search. refresh : ignore an existing cache.

    Returns
    -------
    dict
        name -> search result summary (``label``, ``speed_mm_s``, ``heading_rate_deg_s``,
        ...) with ``gait`` the rebuilt :class:`Gait` object.
    """
    checks.one_of("kind", kind, _SEARCHES)
    path = None if cache_dir is None else search_cache_path(cache_dir, kind, model)
    key = {"kind": kind, "model": model, "dt_control": float(dt), "params": params.to_dict()}
    if path is not None and path.is_file() and not refresh:
        try:
            cached = json.loads(path.read_text())
            if all(cached.get(k) == v for k, v in key.items()):
                out = {}
                for name, entry in cached["results"].items():
                    out[name] = {**entry, "gait": gait_from_dict(entry["gait"])}
                log(f"gait search ({kind}, {model}): cached in {path}")
                return out
            log(f"gait search cache {path} is for another robot/dt/model: searching again")
        except (ValueError, KeyError, TypeError) as exc:
            log(f"gait search cache {path} unreadable ({exc}): searching again")
    t0 = time.perf_counter()
    log(f"gait search ({kind}, {model} model, dt = {dt:g} s): this takes about a minute ...")
    results = _SEARCHES[kind](params, model, dt, processes)
    elapsed = time.perf_counter() - t0
    log(f"gait search ({kind}, {model}) done in {elapsed:.0f} s: "
        + "; ".join(f"{k}: {r['label']}" for k, r in results.items()))
    entries = {name: _search_entry(r) for name, r in results.items()}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {**key, "search_seconds": elapsed, "results": entries}
        path.write_text(json.dumps(json_safe(payload), indent=1, allow_nan=False))
    return {name: {**entries[name], "gait": results[name]["gait"]} for name in results}


# ----------------------------------------------------------------------------- baselines
def _searched_gait(name: str, searched: Mapping[str, Mapping[str, Any]]
                   ) -> Mapping[str, Any] | None:
    """The search result ``name`` (``straight``: the faster family), or None if missing."""
    if name == "straight":
        found = [searched[f] for f in SEARCH_RESULTS["straight"] if f in searched]
        return max(found, key=lambda s: s["speed_mm_s"]) if found else None
    return searched.get(name)


def _gait_policy(gaits: Sequence[Gait], params: RobotParams, dt: float,
                 observation_names: Sequence[str]) -> tuple[Any, float | None]:
    return GaitPolicy(gaits[0], params, dt), gaits[0].period_for(params)


def _turn_controller(gaits: Sequence[Gait], params: RobotParams, dt: float,
                     observation_names: Sequence[str], **options: float
                     ) -> tuple[Any, float | None]:
    return TurnController(gaits[0], params, dt, observation_names, **options), None


def _waypoint_controller(gaits: Sequence[Gait], params: RobotParams, dt: float,
                         observation_names: Sequence[str]) -> tuple[Any, float | None]:
    return WaypointController(gaits[0], gaits[1], params, dt, observation_names), None


def _heading_controller(gaits: Sequence[Gait], params: RobotParams, dt: float,
                        observation_names: Sequence[str]) -> tuple[Any, float | None]:
    return (HeadingFeedbackController(gaits[0], params, dt, observation_names),
            gaits[0].period_for(params))


def _command_controller(gaits: Sequence[Gait], params: RobotParams, dt: float,
                        observation_names: Sequence[str]) -> tuple[Any, float | None]:
    return CommandController(params, dt, observation_names), None


#: controller (:data:`agents.tasks.CONTROLLERS`) -> (the class name its labels are wrapped
#: in, none for the bare gait; ``(gaits, params, dt, observation_names) -> (policy, period
#: s or None)``).
_CONTROLLERS: dict[str, tuple[str | None, Callable[..., tuple[Any, float | None]]]] = {
    "gait": (None, _gait_policy),
    "turn": (TurnController.__name__, _turn_controller),
    "waypoint": (WaypointController.__name__, _waypoint_controller),
    "heading": (HeadingFeedbackController.__name__, _heading_controller),
    "command": (CommandController.__name__, _command_controller),
}


def _floors_label(result: Mapping[str, Any]) -> str:
    """`` on M <env id> floors`` for a CMA-ES result optimised off the flat floor, else ''."""
    seeds = result.get("floor_seeds")
    if not seeds:
        return ""
    return f" on {len(seeds)} {result['env_id'].split('/')[-1]} floor{'s' * (len(seeds) > 1)}"


def _baseline(spec: BaselineSpec, params: RobotParams, dt: float,
              observation_names: Sequence[str], searched: Mapping[str, Mapping[str, Any]]
              ) -> Baseline | None:
    """The :class:`Baseline` of ``spec``, or None when a searched gait it needs is missing."""
    if spec.searched:
        found = [_searched_gait(name, searched) for name in spec.gaits]
        if any(s is None for s in found):
            return None
        gaits = [s["gait"] for s in found]
        inner = "search: " + " + ".join(s["label"] for s in found)
    elif spec.optimized:
        results = [optimize_gait.load_result(name) for name in spec.gaits]
        if any(r is None or r["best"]["gait_object"].n_segments != params.n_segments
               for r in results):
            return None
        gaits = [r["best"]["gait_object"] for r in results]
        methods = [r.get("method", "CMA-ES") for r in results]  # CMA-ES results say none
        parts = [f"{r['task']}{_floors_label(r)} ({r['evaluations']} evaluations"
                 + ("" if r["seed"] is None else f", seed {r['seed']}")  # None: deterministic
                 + f", period {r['best']['period']:.2f} s)" for r in results]
        if len(set(methods)) == 1:
            inner = f"{methods[0]}: " + " + ".join(parts)
        else:
            inner = " + ".join(f"{m}: {part}" for m, part in zip(methods, parts, strict=True))
    elif not spec.gaits:  # the controller brings its own gaits (CommandController's library)
        gaits, inner = [], "gait library"
    else:
        gaits = [preset(name, params) for name in spec.gaits]
        inner = "preset " + " + ".join(spec.gaits)
        if len(gaits) == 1:
            inner += f": {gs.gait_label(gaits[0], params)}"
    wrapper, build = _CONTROLLERS[spec.controller]
    policy, period = build(gaits, params, dt, observation_names, **dict(spec.options))
    if spec.options:  # BaselineSpec checks they are the turn controller's
        inner += "; " + ", ".join(f"{k} {v:g}" for k, v in spec.options)
    label = inner if wrapper is None else f"{wrapper}({inner})"
    return Baseline(spec.name, label, policy, period)


def baseline_policies(task: str, params: RobotParams, dt: float,
                      observation_names: Sequence[str],
                      searched: Mapping[str, Mapping[str, Any]] | None = None
                      ) -> list[Baseline]:
    """The hand-designed baselines of ``task`` (:attr:`agents.tasks.TaskSpec.baselines`),
    in table order, for the robot ``params`` at the control period ``dt`` (s).

    ``observation_names``: the environment's observation columns (the closed-loop
    controllers read them). ``searched``: :func:`searched_gaits` results by name
    (``discrete``, ``phase``, ``turn``); ``None`` or missing names: the baselines that need
    them are left out.
    """
    spec = task_spec(task)
    searched = searched or {}
    out = [_baseline(b, params, dt, observation_names, searched) for b in spec.baselines]
    return [b for b in out if b is not None]
