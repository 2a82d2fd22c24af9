"""Evaluate a learned policy against the hand-designed gaits on one earthworm_gym task.

    python -m agents.evaluate --task straight|turn|waypoint [--policy PATH] [--episodes K]
                              [--model dynamic|kinematic|both] [--out DIR] [--video]
                              [--seed S] [--physics-dt-factor F] [--check-physics-dt]
                              [--no-search] [--max-episode-steps L] [--processes P]
                              [--refresh-search]

What runs. The learned policy (an SB3 PPO ``.zip``; default
``agents/pretrained/<task>/model.zip``) and the hand-designed baselines are run on the
SAME episodes: the native vector environment with ``K`` robots, one episode each,
seeded ``S, S + 1, ..., S + K - 1`` (start heading, turn target, waypoints come from the
environment's own seeding), the SAME episode length (``--max-episode-steps``, default the
registered limit: 300 / 600 / 1000 steps) and the SAME environment arguments: those of
the ``config.yaml`` beside the policy (so that the learned policy sees exactly its
training observation layout, control period and robot), minus the domain randomisation
(``randomize_friction``, ``randomize_mass``, ``randomize_actuator_speed``: evaluation is on
the nominal robot) and with
``model`` set to the model evaluated. Observations of the learned policy are normalised
with the ``VecNormalize`` statistics saved beside it (``best_model.zip`` <->
``best_vecnormalize.pkl``, ``final_model.zip`` <-> ``final_vecnormalize.pkl``,
``model.zip`` <-> ``vecnormalize.pkl``, ``ppo_N_steps.zip`` <->
``ppo_vecnormalize_N_steps.pkl``), frozen (``training=False``, ``norm_reward=False``).
Actions are deterministic.

Baselines (``earthworm_gym.policies``):

* straight: ``GaitPolicy`` of the presets ``rectilinear`` and ``sidewinding``, and of the
  fastest grid-searched straight gait of each family (``search_discrete``,
  ``search_phase``: :func:`agents.gait_search.search`, kind ``straight``);
* turn: ``TurnController`` with ``circular_left`` and with the fastest grid-searched
  turning gait (``search_turn``: :func:`agents.gait_search.best_turn`, left);
* waypoint: ``WaypointController`` with ``rectilinear`` + ``circular_left``
  (``presets``) and with the fastest searched straight gait (either family) + the
  fastest searched turning gait (``search``).

The search runs on the model being evaluated, with the evaluated robot at
``physics_dt`` factor 1 and the environment's control period; its result is cached in
``<out>/gait_search_<kind>_<model>.json`` (gait parameters, rebuilt into ``Gait``
objects; re-run when the robot, the control period or the model differ, or with
``--refresh-search``). ``--no-search`` keeps the presets only.

Metrics, per episode, then mean and (population, ddof = 0) std over the episodes;
undefined values (NaN, JSON ``null``, ``-`` in the table) are left out of the mean and
std, and a cell shows ``(n=k)`` when only k episodes have the value. ``T`` is the
episode time (steps * dt, s), ``L_b = params.body_length`` (m).

* straight: ``speed_mm_s`` = 1000 * forward_distance(end) / T (forward_distance: centre
  of mass past the start line along the initial heading, m); ``speed_bl_per_period`` =
  speed * period / L_b for gaits with a period (the learned policy: its
  ``gait_clock_period``, if any; else the cycle of its actions, :func:`action_cycle`,
  per episode, undefined when they do not repeat); ``speed_bl_per_s`` = speed / L_b;
  ``lateral_drift_pct`` = 100 * |lateral_offset(end)| / forward_distance(end)
  (undefined unless the robot moved forward); ``cost_of_transport`` = sum of the steps'
  ``dissipation`` (J) / (total weight m_total g (N) * net displacement of the centre of
  mass over the episode (m)), dimensionless.
* turn: ``success_rate`` (1 if ``is_success`` at the episode end, else 0);
  ``time_to_goal_s`` = T of successful episodes (the episode terminates on success);
  ``turning_radius_m``: radius of the least-squares (Kasa) circle through the head plate
  positions sampled every control step of the episode
  (:func:`earthworm_gym.metrics.fit_circle`), undefined when the heading changed by less
  than 1 degree; ``final_heading_error_deg`` = |wrapped heading error| at the end.
* waypoint: ``success_rate`` (all waypoints reached); ``waypoints_reached``;
  ``time_per_waypoint_s`` = T / waypoints reached; ``path_ratio`` = length of the head
  path (polyline through the head positions at every control step) up to the step the
  last reached waypoint was reached, divided by the polyline start -> waypoint 1 -> ...
  -> last reached waypoint (for a successful episode: over all waypoints).

Headline metrics: straight ``speed_mm_s`` (higher is better), turn ``time_to_goal_s``,
waypoint ``time_per_waypoint_s`` (lower is better).

Outputs in ``--out`` (default ``eval_out``), ``<m>`` the ``--model`` argument:
``<task>_<m>.md`` (the table, also printed), ``<task>_<m>.json`` (everything: rows with
per-episode values, means, stds, the command line, seeds, environment arguments),
``<task>_<m>_trajectories.png`` (head paths of every policy for the first seed, in the
start frame: x along the initial heading, y to its left; waypoints / target heading /
goal axis drawn), ``<task>_<m>_headline.png`` (bar chart of the headline metric per
policy and model, std error bars), with ``--video`` ``<task>_<model>_video.mp4`` (or
``.gif`` without ffmpeg): one rendered episode (first seed, first model) of the learned
policy (of the first baseline if there is none).

``--physics-dt-factor F`` runs the robot with ``physics_dt / F``. ``--check-physics-dt``
also evaluates the headline metric at factors 1 and 4 for every policy and model and
reports the relative change ``|m_4 - m_1| / |m_1|``, which must stay below
:data:`PHYSICS_DT_TOLERANCE` (2 %): a policy must not live on integration error.

API: :func:`evaluate_task` (returns the JSON dict), :func:`run_episodes`,
:func:`episode_metrics`, :func:`summarize`, :func:`load_learned_policy`,
:func:`baseline_policies`, :func:`searched_gaits`, :func:`format_markdown`,
:func:`gait_to_dict`, :func:`gait_from_dict`, :func:`main`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import pickle
import re
import shlex
import sys
import time
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

import earthworm_gym  # noqa: F401  (registers the environments)
from earthworm_gym import metrics
from earthworm_gym.gaits import DiscreteGait, Gait, PhaseGait, preset
from earthworm_gym.params import RobotParams
from earthworm_gym.policies import GaitPolicy, TurnController, WaypointController

__all__ = [
    "ENV_IDS",
    "HEADLINE",
    "METRICS",
    "MODELS",
    "PHYSICS_DT_TOLERANCE",
    "TASKS",
    "Baseline",
    "LearnedPolicy",
    "Rollout",
    "baseline_policies",
    "default_policy_path",
    "episode_metrics",
    "evaluate_task",
    "format_markdown",
    "gait_from_dict",
    "gait_to_dict",
    "load_learned_policy",
    "main",
    "run_episodes",
    "searched_gaits",
    "summarize",
    "vecnormalize_path",
]

TASKS = ("straight", "turn", "waypoint")
MODELS = ("dynamic", "kinematic")
ENV_IDS = {
    "straight": "earthworm_gym/Straight-v0",
    "turn": "earthworm_gym/Turn-v0",
    "waypoint": "earthworm_gym/Waypoint-v0",
}
#: Repository root (agents/ is a top-level folder of it).
REPO_ROOT = Path(__file__).resolve().parent.parent
PRETRAINED_DIR = REPO_ROOT / "agents" / "pretrained"
#: Largest allowed relative change of a headline metric between physics_dt factors 1 and 4.
PHYSICS_DT_TOLERANCE = 0.02
#: Heading change (deg) below which the turning radius is undefined.
RADIUS_MIN_HEADING_DEG = 1.0
#: Environment arguments not carried over from a training config (evaluation is nominal).
DROPPED_ENV_KWARGS = ("randomize_friction", "randomize_mass", "randomize_actuator_speed",
                      "render_mode", "model")

#: task -> [(metric key, table header, format)], in table order.
METRICS: dict[str, list[tuple[str, str, str]]] = {
    "straight": [
        ("speed_mm_s", "speed (mm/s)", ".2f"),
        ("speed_bl_per_period", "speed (BL/period)", ".4f"),
        ("speed_bl_per_s", "speed (BL/s)", ".4f"),
        ("lateral_drift_pct", "lateral drift (%)", ".2f"),
        ("cost_of_transport", "CoT", ".3f"),
    ],
    "turn": [
        ("success_rate", "success rate", ".2f"),
        ("time_to_goal_s", "time to goal (s)", ".1f"),
        ("turning_radius_m", "turning radius (m)", ".3f"),
        ("final_heading_error_deg", "final heading error (deg)", ".2f"),
    ],
    "waypoint": [
        ("success_rate", "success rate", ".2f"),
        ("waypoints_reached", "waypoints reached", ".2f"),
        ("time_per_waypoint_s", "time per waypoint (s)", ".1f"),
        ("path_ratio", "path / straight-line", ".3f"),
    ],
}
#: task -> (metric key, label, higher is better)
HEADLINE: dict[str, tuple[str, str, bool]] = {
    "straight": ("speed_mm_s", "speed (mm/s)", True),
    "turn": ("time_to_goal_s", "time to goal (s)", False),
    "waypoint": ("time_per_waypoint_s", "time per waypoint (s)", False),
}
#: info keys recorded per step (those the task's info has).
_RECORDED = ("head_x", "head_y", "head_heading", "com_x", "com_y", "forward_distance",
             "lateral_offset", "dissipation", "is_success", "waypoints_reached",
             "heading_error", "target_heading")


class Policy(Protocol):
    """SB3's ``predict``: observations (N, D) -> (actions (N, 2n), state)."""

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, Any]: ...


# ----------------------------------------------------------------------------- helpers
def _check_task(task: Any) -> str:
    if task not in TASKS:
        raise ValueError(f"task = {task!r}: must be one of {TASKS}")
    return task


def _check_models(model: Any) -> tuple[str, ...]:
    if model == "both":
        return MODELS
    if model not in MODELS:
        raise ValueError(f"model = {model!r}: must be one of {MODELS + ('both',)}")
    return (model,)


def _check_int(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} = {value!r}: must be an integer >= {low}")
    return int(value)


def _check_factor(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(float(value)) or value <= 0:
        raise ValueError(f"physics_dt_factor = {value!r}: must be a finite number > 0")
    return float(value)


def _nan_to_none(x: Any) -> Any:
    """JSON-safe copy: non-finite floats -> None, numpy scalars/arrays -> Python."""
    if isinstance(x, Mapping):
        return {str(k): _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_nan_to_none(v) for v in x]
    if isinstance(x, np.ndarray):
        return _nan_to_none(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, Path):
        return str(x)
    return x


# ----------------------------------------------------------------------------- gaits
def gait_to_dict(gait: Gait) -> dict[str, Any]:
    """A JSON-able description of a :class:`DiscreteGait` or :class:`PhaseGait`."""
    if isinstance(gait, (DiscreteGait, PhaseGait)):
        return {"type": type(gait).__name__, **dataclasses.asdict(gait)}
    raise ValueError(f"gait = {gait!r}: only DiscreteGait and PhaseGait serialise")


def gait_from_dict(data: Mapping[str, Any]) -> Gait:
    """Inverse of :func:`gait_to_dict`."""
    fields = {k: v for k, v in data.items() if k != "type"}
    kind = data.get("type")
    if kind == "DiscreteGait":
        return DiscreteGait(**fields)
    if kind == "PhaseGait":
        return PhaseGait(**fields)
    raise ValueError(f"gait type {kind!r}: must be 'DiscreteGait' or 'PhaseGait'")


def _search_entry(result: Mapping[str, Any]) -> dict[str, Any]:
    keys = ("label", "family", "period", "speed_mm_s", "body_lengths_per_period",
            "lateral_drift", "heading_rate_deg_s", "heading_change_per_period_deg",
            "turning_radius", "cost_of_transport")
    out = {k: result[k] for k in keys if k in result}
    out["gait"] = gait_to_dict(result["gait"])
    return out


def searched_gaits(kind: str, model: str, params: RobotParams, dt: float,
                   cache_dir: str | Path | None, *, processes: int = 1,
                   refresh: bool = False, log: Any = print) -> dict[str, dict[str, Any]]:
    """The grid-searched gaits of ``kind`` on ``model``, from the cache if it is valid.

    Parameters
    ----------
    kind : ``'straight'``: ``{'discrete': ..., 'phase': ...}`` the fastest straight gait of
        each family (a family with no straight gait is missing); ``'turn'``:
        ``{'turn': ...}`` the fastest turning gait, bending left.
    model : ``'dynamic'`` or ``'kinematic'``.
    params, dt : the robot and the control period (s) of the search.
    cache_dir : folder of ``gait_search_<kind>_<model>.json`` (``None``: no cache).
    processes : worker processes of the search. refresh : ignore an existing cache.

    Returns
    -------
    dict
        name -> search result summary (``label``, ``speed_mm_s``, ``heading_rate_deg_s``,
        ...) with ``gait`` the rebuilt :class:`Gait` object.
    """
    from agents import gait_search as gs

    if kind not in ("straight", "turn"):
        raise ValueError(f"kind = {kind!r}: must be 'straight' or 'turn'")
    path = None if cache_dir is None else Path(cache_dir) / f"gait_search_{kind}_{model}.json"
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
    if kind == "straight":
        ranked = gs.search(params, "straight", model, top=None, dt_control=dt,
                           processes=processes)
        results = {}
        for family in ("discrete", "phase"):
            best = next((r for r in ranked if r["family"] == family), None)
            if best is not None:
                results[family] = best
    else:
        results = {"turn": gs.best_turn(params, model, direction="left", dt_control=dt,
                                        processes=processes)}
    elapsed = time.perf_counter() - t0
    log(f"gait search ({kind}, {model}) done in {elapsed:.0f} s: "
        + "; ".join(f"{k}: {r['label']}" for k, r in results.items()))
    entries = {name: _search_entry(r) for name, r in results.items()}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {**key, "search_seconds": elapsed, "results": entries}
        path.write_text(json.dumps(_nan_to_none(payload), indent=1, allow_nan=False))
    return {name: {**entries[name], "gait": results[name]["gait"]} for name in results}


# ----------------------------------------------------------------------------- policies
@dataclasses.dataclass
class Baseline:
    """A policy to evaluate: ``name`` (table key), ``label`` (what it is), ``policy``
    (with SB3's ``predict``) and ``period`` (s, the gait period of an open-loop gait,
    else ``None``)."""

    name: str
    label: str
    policy: Any
    period: float | None = None


class LearnedPolicy:
    """An SB3 model behind frozen ``VecNormalize`` observation statistics.

    ``normalizer``: an unpickled ``VecNormalize`` (``None``: observations as they are);
    its ``normalize_obs`` is applied to the (N, D) float32 observations before
    ``model.predict``. Actions are (N, 2n) float32.
    """

    def __init__(self, model: Any, normalizer: Any | None) -> None:
        self.model = model
        self.normalizer = normalizer

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float32)
        if self.normalizer is not None:
            obs = self.normalizer.normalize_obs(obs)
        return self.model.predict(obs, state=state, episode_start=episode_start,
                                  deterministic=deterministic)


def default_policy_path(task: str) -> Path:
    """``agents/pretrained/<task>/model.zip`` of the repository."""
    return PRETRAINED_DIR / _check_task(task) / "model.zip"


def vecnormalize_path(policy_path: str | Path) -> Path:
    """The ``VecNormalize`` file paired with a policy zip (see the module docstring)."""
    p = Path(policy_path)
    stem = p.stem
    m = re.fullmatch(r"(.+)_(\d+)_steps", stem)
    if stem == "model":
        name = "vecnormalize.pkl"
    elif stem.endswith("_model"):
        name = stem[: -len("model")] + "vecnormalize.pkl"
    elif m:
        name = f"{m.group(1)}_vecnormalize_{m.group(2)}_steps.pkl"
    else:
        name = f"{stem}_vecnormalize.pkl"
    return p.with_name(name)


def _config_path(policy_path: Path) -> Path | None:
    for folder in (policy_path.parent, policy_path.parent.parent):
        if (folder / "config.yaml").is_file():
            return folder / "config.yaml"
        if policy_path.parent.name != "checkpoints":
            break
    return None


def load_learned_policy(task: str, policy_path: str | Path, log: Any = print
                        ) -> tuple[LearnedPolicy, dict[str, Any], dict[str, Any]]:
    """Load a PPO zip, its ``VecNormalize`` statistics and its training config.

    Returns
    -------
    (policy, env_kwargs, info)
        ``env_kwargs``: environment arguments from the ``config.yaml`` beside the policy
        (with ``params`` the :class:`RobotParams`, without :data:`DROPPED_ENV_KWARGS`;
        ``{}`` without a config); ``info``: ``path``, ``vecnormalize`` (path or None),
        ``config`` (path or None), ``trained_model``, ``dropped_env_kwargs``,
        ``max_episode_steps`` of the training config.

    Raises ``ValueError`` if the zip is missing or the config is for another task.
    """
    from stable_baselines3 import PPO

    path = Path(policy_path)
    if not path.is_file():
        raise ValueError(f"policy {str(path)!r} does not exist")
    info: dict[str, Any] = {"path": str(path), "vecnormalize": None, "config": None,
                            "trained_model": None, "dropped_env_kwargs": {},
                            "max_episode_steps": None}
    env_kwargs: dict[str, Any] = {}
    cfg_path = _config_path(path)
    if cfg_path is not None:
        from agents.train import load_config, robot_params

        cfg = load_config(cfg_path)
        if cfg["env"]["id"] != ENV_IDS[task]:
            raise ValueError(f"policy config {str(cfg_path)!r} is for {cfg['env']['id']!r}, "
                             f"not {ENV_IDS[task]!r} (task {task!r})")
        env_kwargs = dict(cfg["env"]["kwargs"])
        info["trained_model"] = env_kwargs.get("model", "dynamic")
        info["dropped_env_kwargs"] = {k: env_kwargs.pop(k) for k in DROPPED_ENV_KWARGS
                                      if k in env_kwargs}
        env_kwargs["params"] = robot_params(cfg)
        info["config"] = str(cfg_path)
        info["max_episode_steps"] = cfg["env"]["max_episode_steps"]
    else:
        log(f"note: no config.yaml beside {path}: default environment arguments")
    normalizer = None
    vn_path = vecnormalize_path(path)
    if vn_path.is_file():
        with vn_path.open("rb") as fh:
            normalizer = pickle.load(fh)
        normalizer.training = False
        normalizer.norm_reward = False
        info["vecnormalize"] = str(vn_path)
    else:
        warnings.warn(f"no VecNormalize statistics {str(vn_path)!r} beside the policy: "
                      "observations are NOT normalised", stacklevel=2)
    model = PPO.load(path, device="cpu")
    return LearnedPolicy(model, normalizer), env_kwargs, info


def _observation_names(task: str, env_kwargs: Mapping[str, Any]) -> tuple[str, ...]:
    env = gym.make_vec(ENV_IDS[task], num_envs=1, vectorization_mode="vector_entry_point",
                       **env_kwargs)
    try:
        return tuple(env.unwrapped.observation_names)
    finally:
        env.close()


def _label(gait: Gait, params: RobotParams) -> str:
    from agents.gait_search import gait_label

    return gait_label(gait, params)


def baseline_policies(task: str, params: RobotParams, dt: float,
                      observation_names: Sequence[str],
                      searched: Mapping[str, Mapping[str, Any]] | None = None
                      ) -> list[Baseline]:
    """The hand-designed baselines of ``task`` (see the module docstring).

    ``searched``: :func:`searched_gaits` results by name (``discrete``, ``phase``,
    ``turn``); ``None`` or missing names: presets only.
    """
    _check_task(task)
    searched = searched or {}

    def gait_baseline(name: str, label: str, gait: Gait) -> Baseline:
        return Baseline(name, label, GaitPolicy(gait, params, dt), gait.period_for(params))

    out: list[Baseline] = []
    if task == "straight":
        for name in ("rectilinear", "sidewinding"):
            g = preset(name, params)
            out.append(gait_baseline(name, f"preset {name}: {_label(g, params)}", g))
        for family in ("discrete", "phase"):
            if family in searched:
                s = searched[family]
                out.append(gait_baseline(f"search_{family}", f"search: {s['label']}",
                                         s["gait"]))
    elif task == "turn":
        g = preset("circular_left", params)
        out.append(Baseline("circular_left",
                            f"TurnController(preset circular_left: {_label(g, params)})",
                            TurnController(g, params, dt, observation_names)))
        if "turn" in searched:
            s = searched["turn"]
            out.append(Baseline("search_turn", f"TurnController(search: {s['label']})",
                                TurnController(s["gait"], params, dt, observation_names)))
    else:
        rect, circ = preset("rectilinear", params), preset("circular_left", params)
        out.append(Baseline("presets", "WaypointController(preset rectilinear + "
                            "circular_left)",
                            WaypointController(rect, circ, params, dt, observation_names)))
        straight = [searched[f] for f in ("discrete", "phase") if f in searched]
        if straight and "turn" in searched:
            best = max(straight, key=lambda s: s["speed_mm_s"])
            turn = searched["turn"]
            out.append(Baseline(
                "search", f"WaypointController(search: {best['label']} + {turn['label']})",
                WaypointController(best["gait"], turn["gait"], params, dt, observation_names)))
    return out


# ----------------------------------------------------------------------------- rollouts
@dataclasses.dataclass
class Rollout:
    """One episode per robot of a vector environment.

    ``steps`` (K,) int: length of each episode (control steps); ``dt`` s;
    ``data[key]`` (L + 1, K) float64: row 0 the reset info, row t the info after step t
    (the episode's last step from ``final_info``), NaN after the episode's end; keys of
    :data:`_RECORDED` that the task has (``dissipation`` row 0 is 0);
    ``waypoints`` (K, W, 2) m or ``None``; ``seeds`` (K,); ``actions`` (L, K, 2n) the
    policy's actions of step t + 1 in row t (NaN after the episode's end).
    """

    steps: np.ndarray
    dt: float
    data: dict[str, np.ndarray]
    seeds: list[int]
    waypoints: np.ndarray | None = None
    actions: np.ndarray | None = None

    def last(self, key: str) -> np.ndarray:
        """(K,) value of ``key`` after each episode's last step."""
        return self.data[key][self.steps, np.arange(len(self.steps))]


def run_episodes(policy: Policy, task: str, env_kwargs: Mapping[str, Any], episodes: int,
                 seed: int, max_episode_steps: int) -> Rollout:
    """Run one episode on each of ``episodes`` robots seeded ``seed .. seed + K - 1``.

    The native vector environment of ``task`` is built with ``env_kwargs`` (which carry
    ``model``, ``params``, ``dt``, ...) and ``max_episode_steps``; ``policy.predict`` gets
    the (K, D) observations, its recurrent state and ``episode_start``, deterministic.
    Robots whose episode ended keep running (autoreset) unrecorded until all have ended.
    """
    _check_task(task)
    K = _check_int("episodes", episodes, 1)
    L = _check_int("max_episode_steps", max_episode_steps, 1)
    env = gym.make_vec(ENV_IDS[task], num_envs=K, vectorization_mode="vector_entry_point",
                       max_episode_steps=L, **env_kwargs)
    try:
        dt = float(env.unwrapped.dt)
        obs, info = env.reset(seed=int(seed))
        keys = [k for k in _RECORDED if k in info or k == "dissipation"]
        data = {k: np.full((L + 1, K), np.nan) for k in keys}
        for k in keys:
            data[k][0] = info[k] if k in info else 0.0
        task_obj = env.unwrapped.task
        waypoints = task_obj.waypoints.copy() if hasattr(task_obj, "waypoints") else None
        steps = np.zeros(K, dtype=np.int64)
        active = np.ones(K, dtype=bool)
        actions = np.full((L, K, env.single_action_space.shape[0]), np.nan)
        state = None
        episode_start = np.ones(K, dtype=bool)
        t = 0
        while active.any():
            if t >= L:  # pragma: no cover  (the env truncates at L)
                raise RuntimeError("the environment did not truncate at max_episode_steps")
            action, state = policy.predict(obs, state, episode_start, deterministic=True)
            actions[t, active] = np.asarray(action, dtype=np.float64)[active]
            obs, _, terminated, truncated, info = env.step(action)
            t += 1
            done = terminated | truncated
            final = info.get("final_info", {})
            for k in keys:
                row = np.asarray(info[k], dtype=np.float64) if k in info else np.full(K, np.nan)
                if done.any():
                    row = np.where(done, np.asarray(final[k], dtype=np.float64), row)
                data[k][t, active] = row[active]
            ended = active & done
            steps[ended] = t
            active &= ~done
            episode_start = done
    finally:
        env.close()
    return Rollout(steps, dt, data, [int(seed) + i for i in range(K)], waypoints, actions)


def action_cycle(actions: np.ndarray, dt: float, min_correlation: float = 0.95) -> float:
    """The cycle (s) of a closed-loop gait from one episode's actions ``(T, 2n)``.

    The smallest lag (control steps, at most a third of the window) at which the
    normalised autocorrelation ``r`` of the mean-free actions over the episode's second
    half (past the start transient) has a local maximum of at least ``min_correlation``,
    times ``dt``. A deterministic policy that has settled into a limit cycle repeats its
    actions exactly (``r = 1`` at its cycle); a slowly drifting, aperiodic signal has
    ``r`` near 1 at small lags but falling, which the local maximum excludes. NaN when no
    lag qualifies (no periodic gait), or the actions do not vary.
    """
    a = np.asarray(actions, dtype=np.float64)
    a = a[~np.isnan(a).any(axis=1)]
    a = a[len(a) // 2:]
    a = a - a.mean(axis=0)
    m = len(a)
    energy = float(np.sum(a * a))
    if m < 6 or energy <= 0.0:
        return math.nan
    r = np.array([1.0] + [float(np.sum(a[:-lag] * a[lag:])) / energy * m / (m - lag)
                          for lag in range(1, m // 3 + 2)])
    for lag in range(1, m // 3 + 1):
        if r[lag] >= min_correlation and r[lag] >= r[lag - 1] and r[lag] >= r[lag + 1]:
            return round(lag * dt, 12)
    return math.nan


def _radius(xy: np.ndarray, dt: float) -> float:
    """Least-squares circle radius (m) through head positions (k, 2) sampled every dt s."""
    traj = SimpleNamespace(time=np.arange(len(xy)) * dt, head_xy=xy)
    return float(metrics.fit_circle(traj, dt, 0).radius)


def episode_metrics(task: str, rollout: Rollout, params: RobotParams,
                    period: float | np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per-episode metrics ``{key: (K,) float64}`` of :data:`METRICS` ``[task]`` plus
    ``episode_time_s`` (see the module docstring for the definitions and units).

    ``period``: the gait period (s) for ``speed_bl_per_period``, one for all episodes or
    ``(K,)`` per episode (``None``: NaN).
    """
    _check_task(task)
    d, n, dt = rollout.data, rollout.steps, rollout.dt
    K = len(n)
    cols = np.arange(K)
    T = n * dt
    out: dict[str, np.ndarray] = {"episode_time_s": T.astype(np.float64)}
    L_b = params.body_length
    if task == "straight":
        fd, lat = rollout.last("forward_distance"), rollout.last("lateral_offset")
        speed = fd / T
        out["speed_mm_s"] = 1e3 * speed
        out["speed_bl_per_period"] = (speed * np.asarray(period, dtype=np.float64) / L_b
                                      if period is not None else np.full(K, np.nan))
        out["speed_bl_per_s"] = speed / L_b
        with np.errstate(divide="ignore", invalid="ignore"):
            out["lateral_drift_pct"] = np.where(fd > 0, 100.0 * np.abs(lat) / fd, np.nan)
        energy = np.array([np.sum(d["dissipation"][1:n[i] + 1, i]) for i in cols])
        disp = np.hypot(rollout.last("com_x") - d["com_x"][0],
                        rollout.last("com_y") - d["com_y"][0])
        weight = params.total_mass * params.gravity
        with np.errstate(divide="ignore", invalid="ignore"):
            out["cost_of_transport"] = np.where(disp > 0, energy / (weight * disp), np.nan)
    elif task == "turn":
        success = rollout.last("is_success") > 0.5
        out["success_rate"] = success.astype(np.float64)
        out["time_to_goal_s"] = np.where(success, T, np.nan)
        radius = np.full(K, np.nan)
        for i in cols:
            dpsi = d["head_heading"][n[i], i] - d["head_heading"][0, i]
            if n[i] >= 2 and abs(math.degrees(dpsi)) >= RADIUS_MIN_HEADING_DEG:
                xy = np.stack([d["head_x"][:n[i] + 1, i], d["head_y"][:n[i] + 1, i]], axis=1)
                r = _radius(xy, dt)
                radius[i] = r if math.isfinite(r) else np.nan
        out["turning_radius_m"] = radius
        out["final_heading_error_deg"] = np.degrees(np.abs(rollout.last("heading_error")))
    else:
        reached = rollout.last("waypoints_reached").astype(np.int64)
        out["success_rate"] = (rollout.last("is_success") > 0.5).astype(np.float64)
        out["waypoints_reached"] = reached.astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            out["time_per_waypoint_s"] = np.where(reached > 0, T / reached, np.nan)
        ratio = np.full(K, np.nan)
        for i in cols:
            r = int(reached[i])
            if r == 0 or rollout.waypoints is None:
                continue
            wr = d["waypoints_reached"][:n[i] + 1, i]
            s_last = int(np.argmax(wr >= r))  # the step the last reached waypoint was hit
            xy = np.stack([d["head_x"][:s_last + 1, i], d["head_y"][:s_last + 1, i]], axis=1)
            path = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
            pts = np.vstack([xy[:1], rollout.waypoints[i, :r]])
            straight = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
            ratio[i] = path / straight if straight > 0 else np.nan
        out["path_ratio"] = ratio
    return out


def summarize(per_episode: Mapping[str, np.ndarray]) -> dict[str, dict[str, float | int]]:
    """``{"mean": {k: ...}, "std": {k: ...}, "n_valid": {k: ...}}`` over the episodes,
    ignoring NaN (population std, ddof = 0; NaN when no episode has a value)."""
    mean, std, n_valid = {}, {}, {}
    for k, v in per_episode.items():
        v = np.asarray(v, dtype=np.float64)
        ok = np.isfinite(v)
        n_valid[k] = int(ok.sum())
        mean[k] = float(np.mean(v[ok])) if ok.any() else math.nan
        std[k] = float(np.std(v[ok])) if ok.any() else math.nan
    return {"mean": mean, "std": std, "n_valid": n_valid}


# ----------------------------------------------------------------------------- report
def _cell(mean: float | None, std: float | None, n_valid: int, n: int, fmt: str) -> str:
    if mean is None or not math.isfinite(mean):
        return "-"
    s = f"{mean:{fmt}} ± {std:{fmt}}"
    return s if n_valid == n else f"{s} (n={n_valid})"


def format_markdown(result: Mapping[str, Any]) -> str:
    """The markdown report of an :func:`evaluate_task` result: a header, the metrics
    table (one row per policy and model, cells ``mean ± std``) and, if run, the
    physics-dt check table."""
    task = result["task"]
    cols = METRICS[task]
    lines = [
        f"# {task} evaluation",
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
        key, label, _ = HEADLINE[task]
        lines += ["", f"## physics_dt check: {label} at physics_dt factor 1 and 4 "
                  f"(tolerance {100 * PHYSICS_DT_TOLERANCE:g} %)", "",
                  "| policy | model | factor 1 | factor 4 | relative change (%) | ok |",
                  "|---|---|---|---|---|---|"]
        for c in check:
            rel = c["relative_change"]
            lines.append(
                f"| {c['policy']} | {c['model']} | {_fmt(c['factor_1'], '.4g')} "
                f"| {_fmt(c['factor_4'], '.4g')} | {_fmt(None if rel is None else 100 * rel, '.3f')} "
                f"| {'yes' if c['ok'] else 'NO'} |")
    return "\n".join(lines) + "\n"


def _fmt(x: float | None, spec: str) -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, spec)


def _start_frame(x: np.ndarray, y: np.ndarray, x0: float, y0: float, psi0: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    c, s = math.cos(psi0), math.sin(psi0)
    dx, dy = x - x0, y - y0
    return c * dx + s * dy, -s * dx + c * dy


def plot_trajectories(result: Mapping[str, Any], rollouts: Mapping[tuple[str, str], Rollout],
                      path: Path) -> None:
    """Head paths of every policy for the first seed, one column per model.

    Top row: the paths in the start frame (x along the initial heading, y to its left,
    m), with the goal axis (straight), the target heading (turn) or the waypoints and
    their reach circles (waypoint). Bottom row against time (s): the forward
    displacement of the head (straight), its heading change (turn, deg) or the
    waypoints reached (waypoint).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    task, models = result["task"], result["models"]
    fig, axes = plt.subplots(2, len(models), figsize=(6.6 * len(models), 9.0), squeeze=False,
                             gridspec_kw={"height_ratios": [3, 2]})
    names = list(dict.fromkeys(r["policy"] for r in result["rows"]))
    colours = {n: f"C{i}" for i, n in enumerate(names)}
    styles = ["--", "-.", ":", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1))]
    labels = {(r["policy"], r["model"]): r["label"] for r in result["rows"]}
    for j, model in enumerate(models):
        ax, ax_t = axes[0, j], axes[1, j]
        ref = None
        for k, name in enumerate(names):
            ro = rollouts.get((name, model))
            if ro is None:
                continue
            n = int(ro.steps[0])
            d = ro.data
            x0, y0, psi0 = d["head_x"][0, 0], d["head_y"][0, 0], d["head_heading"][0, 0]
            x, y = _start_frame(d["head_x"][:n + 1, 0], d["head_y"][:n + 1, 0], x0, y0, psi0)
            t = np.arange(n + 1) * ro.dt
            learned = name == "learned"
            style = {"color": colours[name], "lw": 2.2 if learned else 1.4,
                     "ls": "-" if learned else styles[k % len(styles)]}
            ax.plot(x, y, label=f"{name}: {labels[(name, model)]}"[:110], **style)
            ax.plot(x[-1], y[-1], "o", color=colours[name], ms=4)
            if task == "straight":
                ax_t.plot(t, x, **style)
            elif task == "turn":
                ax_t.plot(t, np.degrees(d["head_heading"][:n + 1, 0] - psi0), **style)
            else:
                ax_t.step(t, d["waypoints_reached"][:n + 1, 0], where="post", **style)
            if ref is None:
                ref = (ro, x0, y0, psi0)
        ax.plot(0, 0, "k^", ms=8, label="start (head)")
        if ref is not None:
            ro, x0, y0, psi0 = ref
            if task == "straight":
                ax.axhline(0.0, color="0.6", lw=0.8, zorder=0)
                ax_t.set_ylabel("head displacement along the start heading (m)")
            elif task == "turn":
                target = float(ro.data["target_heading"][0, 0] - psi0)
                r = 0.15
                ax.annotate("", xy=(r * math.cos(target), r * math.sin(target)), xytext=(0, 0),
                            arrowprops={"arrowstyle": "->", "color": "green", "lw": 1.5})
                ax.plot([], [], color="green",
                        label=f"target heading ({math.degrees(target):+.0f} deg)")
                ax_t.axhline(math.degrees(target), color="green", lw=1.0)
                ax_t.set_ylabel("head heading change (deg)")
            else:
                if ro.waypoints is not None:
                    wx, wy = _start_frame(ro.waypoints[0, :, 0], ro.waypoints[0, :, 1],
                                          x0, y0, psi0)
                    ax.plot(wx, wy, "g*", ms=12, label="waypoints")
                    radius = result["env_kwargs"].get("reach_radius", 0.05)
                    for k, (a, b) in enumerate(zip(wx, wy, strict=True)):
                        ax.add_patch(plt.Circle((a, b), radius, color="green", fill=False,
                                                lw=0.8))
                        ax.annotate(str(k + 1), (a, b), textcoords="offset points",
                                    xytext=(6, 6))
                ax_t.set_ylabel("waypoints reached")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("forward of the start heading (m)")
        ax.set_ylabel("left of the start heading (m)")
        ax.set_title(f"{task}: head paths, seed {result['seeds'][0]}, {model} model")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=1)
        ax_t.set_xlabel("time (s)")
        ax_t.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_headline(result: Mapping[str, Any], path: Path) -> None:
    """Bar chart of the headline metric (mean, std error bars) per policy and model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    task, models = result["task"], result["models"]
    key, label, higher = HEADLINE[task]
    names = list(dict.fromkeys(r["policy"] for r in result["rows"]))
    rows = {(r["policy"], r["model"]): r for r in result["rows"]}
    width = 0.8 / len(models)
    fig, ax = plt.subplots(figsize=(max(7.0, 1.6 + 1.4 * len(names)), 4.4))
    for j, model in enumerate(models):
        xs, means, stds = [], [], []
        for i, name in enumerate(names):
            r = rows.get((name, model))
            m = None if r is None else r["mean"][key]
            x = i + (j - (len(models) - 1) / 2) * width
            if m is None or not math.isfinite(m):
                ax.text(x, 0, "n/a", ha="center", va="bottom", fontsize=8)
                continue
            xs.append(x)
            means.append(m)
            stds.append(r["std"][key] or 0.0)
            if r["n_valid"][key] < r["episodes"]:
                ax.text(x, m, f"n={r['n_valid'][key]}/{r['episodes']}", ha="center",
                        va="bottom", fontsize=7)
        ax.bar(xs, means, width, yerr=stds, capsize=3, label=f"{model} model", color=f"C{j}")
    ax.set_xticks(range(len(names)), names, rotation=20, ha="right")
    ax.set_ylabel(label)
    ax.set_title(f"{task}: {label} ({'higher' if higher else 'lower'} is better), "
                 f"{result['episodes']} episodes", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def record_video(task: str, policy: Policy, env_kwargs: Mapping[str, Any], seed: int,
                 max_episode_steps: int, path: Path) -> Path:
    """Render one episode (``rgb_array`` frames of a single env) to ``path`` (.mp4 with
    ffmpeg, else a .gif beside it); returns the file written."""
    env = gym.make(ENV_IDS[task], render_mode="rgb_array",
                   max_episode_steps=max_episode_steps, **env_kwargs)
    try:
        obs, _ = env.reset(seed=int(seed))
        frames = [env.render()]
        state, start = None, np.ones(1, dtype=bool)
        done = False
        while not done:
            action, state = policy.predict(obs[None, :], state, start, deterministic=True)
            start = np.zeros(1, dtype=bool)
            obs, _, terminated, truncated, _ = env.step(action[0])
            frames.append(env.render())
            done = terminated or truncated
        fps = float(env.metadata.get("render_fps", 10))
    finally:
        env.close()
    import imageio.v2 as imageio

    try:
        import imageio_ffmpeg  # noqa: F401

        imageio.mimwrite(path, frames, fps=fps, macro_block_size=1)
        return path
    except (ImportError, RuntimeError, ValueError):
        gif = path.with_suffix(".gif")
        import imageio.v3 as iio

        iio.imwrite(gif, frames, duration=1000.0 / fps, loop=0)
        return gif


# ----------------------------------------------------------------------------- main API
def _headline_means(task: str, rows: Sequence[Mapping[str, Any]]) -> dict[tuple[str, str], float]:
    key = HEADLINE[task][0]
    return {(r["policy"], r["model"]): r["mean"][key] for r in rows}


def evaluate_task(task: str, policy_path: str | Path | None = None, episodes: int = 8,
                  model: str = "dynamic", *, seed: int = 0, out_dir: str | Path | None = None,
                  search: bool = True, physics_dt_factor: float = 1.0,
                  check_physics_dt: bool = False, video: bool = False,
                  max_episode_steps: int | None = None,
                  env_overrides: Mapping[str, Any] | None = None, processes: int = 1,
                  refresh_search: bool = False, plots: bool = True,
                  command: str | None = None, log: Any = print) -> dict[str, Any]:
    """Evaluate the learned policy and the hand-designed baselines on ``task``.

    Parameters
    ----------
    task : ``'straight'``, ``'turn'`` or ``'waypoint'``.
    policy_path : SB3 PPO zip; ``None``: :func:`default_policy_path` if it exists, else
        the baselines only (with a message). A path given that does not exist raises.
    episodes : K >= 1 episodes, seeds ``seed .. seed + K - 1``.
    model : ``'dynamic'``, ``'kinematic'`` or ``'both'``.
    out_dir : folder for the report files and the search cache (``None``: none written).
    search : add the grid-searched baselines (cached in ``out_dir``).
    physics_dt_factor : the robot runs with ``physics_dt / factor``.
    check_physics_dt : also compare the headline metric at factors 1 and 4.
    video : render one episode of the learned policy (needs ``out_dir``).
    max_episode_steps : episode length in control steps (default: the registered limit).
    env_overrides : environment arguments applied after the policy's config (e.g. a
        shorter ``turn_range_deg``); may hold ``params`` overrides as a dict.
    processes : worker processes of the gait search. refresh_search : ignore the cache.
    plots : write the PNGs (with ``out_dir``). command : recorded command line.

    Returns
    -------
    dict
        The JSON written to ``<out>/<task>_<model>.json``: ``task``, ``models``,
        ``episodes``, ``seeds``, ``max_episode_steps``, ``dt`` (s), ``physics_dt`` (s),
        ``physics_dt_factor``, ``env_kwargs``, ``learned`` (policy info or None),
        ``search`` (searched gaits per model), ``metrics`` (key -> header), ``headline``,
        ``rows`` (per policy and model: ``policy``, ``model``, ``label``, ``period_s``,
        ``episodes``, ``mean``, ``std``, ``n_valid``, ``per_episode``, ``steps``,
        ``runtime_s``), ``physics_dt_check`` (list or None), ``files``, ``command``,
        ``runtime_s``. Non-finite numbers are ``None``.
    """
    t_start = time.perf_counter()
    _check_task(task)
    models = _check_models(model)
    episodes = _check_int("episodes", episodes, 1)
    seed = _check_int("seed", seed, 0)
    factor = _check_factor(physics_dt_factor)
    if max_episode_steps is not None:
        max_episode_steps = _check_int("max_episode_steps", max_episode_steps, 1)
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)

    # --- the learned policy and the environment arguments
    learned = None
    learned_info = None
    env_kwargs: dict[str, Any] = {}
    if policy_path is None:
        default = default_policy_path(task)
        if default.is_file():
            policy_path = default
        else:
            log(f"no learned policy: {default} does not exist (train one with agents/train.py "
                "and copy model.zip, vecnormalize.pkl and config.yaml there, or pass "
                "--policy); evaluating the hand-designed baselines only")
    if policy_path is not None:
        learned, env_kwargs, learned_info = load_learned_policy(task, policy_path, log=log)
    overrides = dict(env_overrides or {})
    base_params = env_kwargs.pop("params", None) or RobotParams.default()
    if "params" in overrides:
        p = overrides.pop("params")
        base_params = p if isinstance(p, RobotParams) else base_params.replace(**dict(p))
    env_kwargs.update(overrides)
    dt = float(env_kwargs.get("dt", 0.1))
    if max_episode_steps is None:
        max_episode_steps = int(gym.spec(ENV_IDS[task]).max_episode_steps)

    def kwargs_for(m: str, f: float) -> dict[str, Any]:
        p = base_params if f == 1.0 else base_params.replace(physics_dt=base_params.physics_dt / f)
        return {**env_kwargs, "params": p, "model": m}

    obs_names = _observation_names(task, kwargs_for(models[0], 1.0))
    if learned is not None:
        want = learned.model.observation_space.shape
        if tuple(want) != (len(obs_names),):
            raise ValueError(
                f"policy {str(policy_path)!r} takes observations of shape {want}, the "
                f"environment gives ({len(obs_names)},): evaluate it with its config.yaml")

    # --- baselines per model (the search on each model)
    search_info: dict[str, dict[str, Any]] = {}
    policies: dict[str, list[Baseline]] = {}
    for m in models:
        searched: dict[str, dict[str, Any]] = {}
        if search:
            kinds = {"straight": ("straight",), "turn": ("turn",),
                     "waypoint": ("straight", "turn")}[task]
            for kind in kinds:
                searched.update(searched_gaits(kind, m, base_params, dt, out,
                                               processes=processes, refresh=refresh_search,
                                               log=log))
            search_info[m] = {k: {kk: vv for kk, vv in v.items() if kk != "gait"}
                              | {"gait": gait_to_dict(v["gait"])} for k, v in searched.items()}
        lst = []
        if learned is not None:
            period = env_kwargs.get("gait_clock_period")
            lst.append(Baseline("learned", f"PPO {Path(policy_path).name}", learned, period))
        lst += baseline_policies(task, base_params, dt, obs_names, searched)
        policies[m] = lst

    # --- rollouts
    def run_all(f: float) -> tuple[list[dict[str, Any]], dict[tuple[str, str], Rollout]]:
        rows, rollouts = [], {}
        for m in models:
            kw = kwargs_for(m, f)
            for b in policies[m]:
                t0 = time.perf_counter()
                ro = run_episodes(b.policy, task, kw, episodes, seed, max_episode_steps)
                period: float | np.ndarray | None = b.period
                period_s = b.period
                if period is None and b.name == "learned" and task == "straight":
                    # a closed-loop gait's cycle, measured from its actions per episode
                    period = np.array([action_cycle(ro.actions[:, i], ro.dt)
                                       for i in range(episodes)])
                    period_s = None if np.isnan(period).all() else float(np.nanmean(period))
                per = episode_metrics(task, ro, kw["params"], period)
                s = summarize(per)
                rows.append({"policy": b.name, "model": m, "label": b.label,
                             "period_s": period_s, "episodes": episodes, **s,
                             "per_episode": {k: v.tolist() for k, v in per.items()},
                             "steps": ro.steps.tolist(),
                             "runtime_s": time.perf_counter() - t0})
                rollouts[(b.name, m)] = ro
                log(f"  {task} {m:9s} {b.name:16s} "
                    f"{HEADLINE[task][1]} = {_fmt(s['mean'][HEADLINE[task][0]], '.4g')}"
                    f"  ({rows[-1]['runtime_s']:.1f} s)")
        return rows, rollouts

    log(f"evaluating {task}: {episodes} episodes x {max_episode_steps} steps, models {models}, "
        f"physics_dt factor {factor:g}")
    rows, rollouts = run_all(factor)

    check = None
    if check_physics_dt:
        by_factor = {}
        for f in (1.0, 4.0):
            if f == factor:
                by_factor[f] = _headline_means(task, rows)
            else:
                log(f"physics_dt check: factor {f:g}")
                by_factor[f] = _headline_means(task, run_all(f)[0])
        check = []
        for (name, m), m1 in by_factor[1.0].items():
            m4 = by_factor[4.0][(name, m)]
            rel = (abs(m4 - m1) / abs(m1) if math.isfinite(m1) and math.isfinite(m4) and m1 != 0
                   else math.nan)
            check.append({"policy": name, "model": m, "factor_1": m1, "factor_4": m4,
                          "relative_change": rel,
                          "ok": bool(math.isfinite(rel) and rel < PHYSICS_DT_TOLERANCE)})

    result: dict[str, Any] = {
        "task": task,
        "models": list(models),
        "episodes": episodes,
        "seeds": [seed + i for i in range(episodes)],
        "max_episode_steps": max_episode_steps,
        "dt": dt,
        "physics_dt": base_params.physics_dt / factor,
        "physics_dt_factor": factor,
        "env_kwargs": {k: v for k, v in env_kwargs.items()},
        "robot_params": base_params.to_dict(),
        "learned": learned_info,
        "search": search_info if search else None,
        "metrics": {k: h for k, h, _ in METRICS[task]},
        "headline": {"key": HEADLINE[task][0], "label": HEADLINE[task][1],
                     "higher_is_better": HEADLINE[task][2]},
        "rows": rows,
        "physics_dt_check": check,
        "files": {},
        "command": command if command is not None else " ".join(
            shlex.quote(a) for a in [sys.executable, "-m", "agents.evaluate", *sys.argv[1:]]),
    }
    result = _nan_to_none(result)
    # back to NaN for the in-memory numbers used by the report
    if out is not None:
        stem = f"{task}_{model}"
        files = {"markdown": out / f"{stem}.md", "json": out / f"{stem}.json"}
        if plots:
            files["trajectories"] = out / f"{stem}_trajectories.png"
            files["headline"] = out / f"{stem}_headline.png"
            plot_trajectories(result, rollouts, files["trajectories"])
            plot_headline(result, files["headline"])
        if video:
            b = policies[models[0]][0]
            if learned is None:
                log(f"video: no learned policy, rendering the baseline {b.name!r} instead")
            files["video"] = record_video(task, b.policy, kwargs_for(models[0], factor), seed,
                                          max_episode_steps,
                                          out / f"{task}_{models[0]}_video.mp4")
        result["files"] = {k: str(v) for k, v in files.items()}
    result["runtime_s"] = time.perf_counter() - t_start
    md = format_markdown(result)
    if out is not None:
        Path(result["files"]["markdown"]).write_text(md)
        Path(result["files"]["json"]).write_text(
            json.dumps(result, indent=1, allow_nan=False) + "\n")
    log("\n" + md)
    return result


def _int_at_least(low: int):
    """argparse type: an integer >= ``low``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"{text!r}: must be >= {low}")
        return v
    return parse


_positive_int = _int_at_least(1)
_nonneg_int = _int_at_least(0)


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0")
    return v


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Command line entry point (see the module docstring); returns the result dict."""
    ap = argparse.ArgumentParser(
        prog="python -m agents.evaluate",
        description="Evaluate a learned policy against the hand-designed gaits.")
    ap.add_argument("--task", required=True, choices=TASKS)
    ap.add_argument("--policy", type=Path, default=None,
                    help="SB3 PPO zip (default agents/pretrained/<task>/model.zip if present)")
    ap.add_argument("--episodes", type=_positive_int, default=8,
                    help="episodes (parallel robots), seeds seed..seed+K-1 (default 8)")
    ap.add_argument("--model", choices=(*MODELS, "both"), default="dynamic")
    ap.add_argument("--out", type=Path, default=Path("eval_out"), help="output folder")
    ap.add_argument("--video", action="store_true", help="render one episode to MP4/GIF")
    ap.add_argument("--seed", type=_nonneg_int, default=0)
    ap.add_argument("--physics-dt-factor", type=_positive_float, default=1.0,
                    help="evaluate with physics_dt / F")
    ap.add_argument("--check-physics-dt", action="store_true",
                    help="compare the headline metric at physics_dt factors 1 and 4 (< 2 %%)")
    ap.add_argument("--no-search", action="store_true", help="preset baselines only")
    ap.add_argument("--max-episode-steps", type=_positive_int, default=None,
                    help="episode length (default: the registered limit of the task)")
    ap.add_argument("--processes", type=_positive_int, default=min(2, os.cpu_count() or 1),
                    help="worker processes of the gait search")
    ap.add_argument("--refresh-search", action="store_true",
                    help="re-run the gait search even if cached")
    args = ap.parse_args(argv)
    argv_list = sys.argv[1:] if argv is None else list(argv)
    command = " ".join(shlex.quote(a) for a in ["python", "-m", "agents.evaluate", *argv_list])
    try:
        return evaluate_task(
            args.task, args.policy, args.episodes, args.model, seed=args.seed,
            out_dir=args.out, search=not args.no_search,
            physics_dt_factor=args.physics_dt_factor, check_physics_dt=args.check_physics_dt,
            video=args.video, max_episode_steps=args.max_episode_steps,
            processes=args.processes, refresh_search=args.refresh_search, command=command)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
