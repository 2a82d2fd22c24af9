""":func:`evaluate_task`: the learned policy and the hand-designed baselines of a task, on
the same episodes, with the report files; and what the evaluation over training seeds
(:mod:`agents.evaluate.seeds`) shares with it: the checked arguments
(:func:`check_arguments`), the setup of the episodes (:class:`EvaluationSetup`), the policies of each model
(:func:`policies_by_model`) and running them all (:func:`run_all`).

A model the task's environment cannot run (the kinematic model on a terrain: a friction
field needs the dynamic model) is left out of ``--model both`` and reported as not
applicable, with the reason (:func:`split_models`); asked for alone, it is an error."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.evaluate.baselines import Baseline, baseline_policies, gait_to_dict, searched_gaits
from agents.evaluate.learned import LearnedPolicy, default_policy_path, load_learned_policy
from agents.evaluate.metrics import (
    PHYSICS_DT_CHECK_FACTOR,
    episode_metrics,
    physics_dt_check,
    summarize,
)
from agents.evaluate.plots import plot_headline, plot_trajectories, record_video
from agents.evaluate.reports import (
    Log,
    finish_report,
    fmt,
    format_markdown,
    json_result,
    report_paths,
)
from agents.evaluate.rollouts import Rollout, action_cycle, observation_names, run_episodes
from agents.tasks import TaskSpec, task_spec
from earthworm_gym import checks
from earthworm_gym.params import RobotParams
from earthworm_gym.terrain import terrain_model_error

__all__ = ["MODELS", "EvaluationSetup", "check_arguments", "evaluate_task", "policies_by_model",
           "quarter_step_check", "run_all", "split_models"]

#: Models an evaluation may run (``--model both``: all of them).
MODELS = ("dynamic", "kinematic")


def _check_models(model: Any) -> tuple[str, ...]:
    """The models of ``model`` (one of :data:`MODELS` or ``'both'``)."""
    if model == "both":
        return MODELS
    return (checks.one_of("model", model, MODELS + ("both",)),)


def split_models(spec: TaskSpec, models: Sequence[str], env_kwargs: Mapping[str, Any]
                 ) -> tuple[tuple[str, ...], dict[str, str]]:
    """``(the models of models that spec's environment runs, {model: why not} for the
    others)``, the environment built with ``env_kwargs`` over its registered keyword
    arguments (a terrain runs on the dynamic model only). ``ValueError`` with the reasons
    if it runs none of them."""
    kwargs = {**gym.spec(spec.env_id).kwargs, **env_kwargs}
    reasons = {m: error for m in models
               if (error := terrain_model_error(m, kwargs.get("terrain"))) is not None}
    runnable = tuple(m for m in models if m not in reasons)
    if not runnable:
        raise ValueError(f"task {spec.name!r}: " + "; ".join(reasons.values()))
    return runnable, reasons


def check_arguments(task: str, model: str, episodes: int, seed: int, physics_dt_factor: float,
                    max_episode_steps: int | None
                    ) -> tuple[TaskSpec, tuple[str, ...], int, int, float, int]:
    """The checked arguments of an evaluation: (the task's spec, the models of ``model``
    its registered environment runs (:func:`split_models`), episodes >= 1, seed >= 0,
    physics_dt_factor > 0, max_episode_steps >= 1, None: the registered limit of the
    task). ``ValueError`` naming the first that is not."""
    spec = task_spec(task)
    models, _ = split_models(spec, _check_models(model), {})
    episodes = checks.integer("episodes", episodes, 1)
    seed = checks.integer("seed", seed, 0)
    factor = checks.positive("physics_dt_factor", physics_dt_factor)
    if max_episode_steps is None:
        max_episode_steps = int(gym.spec(spec.env_id).max_episode_steps)
    max_episode_steps = checks.integer("max_episode_steps", max_episode_steps, 1)
    return spec, models, episodes, seed, factor, max_episode_steps


@dataclasses.dataclass
class EvaluationSetup:
    """What every run of an evaluation shares: the task, its episodes, the environment
    arguments (without ``params`` and ``model``) and the nominal robot."""

    spec: TaskSpec
    models: tuple[str, ...]
    episodes: int
    seed: int
    max_episode_steps: int
    env_kwargs: dict[str, Any]
    params: RobotParams

    @classmethod
    def from_env_kwargs(cls, spec: TaskSpec, models: tuple[str, ...], episodes: int, seed: int,
                        max_episode_steps: int, env_kwargs: Mapping[str, Any]
                        ) -> EvaluationSetup:
        """The setup of environment arguments that may hold ``params`` (split off; the
        default robot where absent or None)."""
        kw = dict(env_kwargs)
        params = kw.pop("params", None) or RobotParams.default()
        return cls(spec, models, episodes, seed, max_episode_steps, kw, params)

    def kwargs_for(self, model: str, factor: float) -> dict[str, Any]:
        """Environment arguments of ``model`` with the robot at ``physics_dt / factor``."""
        p = self.params if factor == 1.0 else self.params.replace(
            physics_dt=self.params.physics_dt / factor)
        return {**self.env_kwargs, "params": p, "model": model}

    def episode_fields(self, factor: float) -> dict[str, Any]:
        """The result's description of the episodes, the robot at ``physics_dt /
        factor``: ``task``, ``models``, ``episodes``, ``seeds``, ``max_episode_steps``,
        ``dt`` (s), ``physics_dt`` (s), ``physics_dt_factor``, ``env_kwargs``,
        ``robot_params``."""
        return {
            "task": self.spec.name,
            "models": list(self.models),
            "episodes": self.episodes,
            "seeds": [self.seed + i for i in range(self.episodes)],
            "max_episode_steps": self.max_episode_steps,
            "dt": float(self.env_kwargs.get("dt", 0.1)),
            "physics_dt": self.params.physics_dt / factor,
            "physics_dt_factor": factor,
            "env_kwargs": dict(self.env_kwargs),
            "robot_params": self.params.to_dict(),
        }

    def metric_fields(self, search_info: dict[str, dict[str, Any]] | None) -> dict[str, Any]:
        """The result's ``search`` (``search_info``: the searched gaits per model, None
        without the search), ``metrics`` (key -> header) and ``headline``."""
        key, label, higher = self.spec.headline
        return {
            "search": search_info,
            "metrics": {k: h for k, h, _ in self.spec.metrics},
            "headline": {"key": key, "label": label, "higher_is_better": higher},
        }


def _learned_policy(task: str, policy_path: str | Path | None, log: Log
                    ) -> tuple[LearnedPolicy | None, Path | None, dict[str, Any],
                               dict[str, Any] | None]:
    """(policy, its path, environment arguments of its config, info); the default
    pretrained policy when ``policy_path`` is None (none if it is missing)."""
    if policy_path is None:
        default = default_policy_path(task)
        if not default.is_file():
            log(f"no learned policy: {default} does not exist (train one with agents.train "
                "and pass --policy); evaluating the hand-designed baselines only")
            return None, None, {}, None
        policy_path = default
    learned, env_kwargs, info = load_learned_policy(task, policy_path, log=log)
    return learned, Path(policy_path), env_kwargs, info


def policies_by_model(setup: EvaluationSetup, learned: LearnedPolicy | None,
                      policy_path: Path | None, obs_names: Sequence[str], search: bool,
                      out: Path | None, processes: int, refresh_search: bool, log: Log
                      ) -> tuple[dict[str, list[Baseline]], dict[str, dict[str, Any]] | None]:
    """The policies per model (learned first, then the baselines) and the searched gaits
    per model (JSON-able; None without ``search``)."""
    dt = float(setup.env_kwargs.get("dt", 0.1))
    search_info: dict[str, dict[str, Any]] = {}
    policies: dict[str, list[Baseline]] = {}
    for m in setup.models:
        searched: dict[str, dict[str, Any]] = {}
        if search:
            for kind in setup.spec.search_kinds:
                searched.update(searched_gaits(kind, m, setup.params, dt, out,
                                               processes=processes, refresh=refresh_search,
                                               log=log))
            search_info[m] = {k: {kk: vv for kk, vv in v.items() if kk != "gait"}
                              | {"gait": gait_to_dict(v["gait"])} for k, v in searched.items()}
        lst = []
        if learned is not None:
            period = setup.env_kwargs.get("gait_clock_period")
            lst.append(Baseline("learned", f"PPO {policy_path.name}", learned, period))
        lst += baseline_policies(setup.spec.name, setup.params, dt, obs_names, searched)
        policies[m] = lst
    return policies, search_info if search else None


def run_all(setup: EvaluationSetup, policies: Mapping[str, Sequence[Baseline]], factor: float,
            log: Log) -> tuple[list[dict[str, Any]], dict[tuple[str, str], Rollout]]:
    """Every policy on every model with the robot at ``physics_dt / factor``: the result
    rows and the rollouts by ``(policy, model)``."""
    spec, K = setup.spec, setup.episodes
    key, label, _ = spec.headline
    rows, rollouts = [], {}
    for m in setup.models:
        kw = setup.kwargs_for(m, factor)
        for b in policies[m]:
            t0 = time.perf_counter()
            ro = run_episodes(b.policy, spec.name, kw, K, setup.seed, setup.max_episode_steps)
            period: float | np.ndarray | None = b.period
            period_s = b.period
            if period is None and b.name == "learned" and spec.period_metrics:
                # a closed-loop gait's cycle, measured from its actions per episode
                period = np.array([action_cycle(ro.actions[:, i], ro.dt) for i in range(K)])
                period_s = None if np.isnan(period).all() else float(np.nanmean(period))
            per = episode_metrics(spec.name, ro, kw["params"], period)
            s = summarize(per)
            rows.append({"policy": b.name, "model": m, "label": b.label,
                         "period_s": period_s, "episodes": K, **s,
                         "per_episode": {k: v.tolist() for k, v in per.items()},
                         "steps": ro.steps.tolist(),
                         "runtime_s": time.perf_counter() - t0})
            rollouts[(b.name, m)] = ro
            log(f"  {spec.name} {m:9s} {b.name:16s} {label} = {fmt(s['mean'][key], '.4g')}"
                f"  ({rows[-1]['runtime_s']:.1f} s)")
    return rows, rollouts


def _headline_episodes(spec: TaskSpec, rows: Sequence[Mapping[str, Any]]
                       ) -> dict[tuple[str, str], list[float]]:
    """``{(policy, model): the headline metric of every episode}``."""
    key = spec.headline[0]
    return {(r["policy"], r["model"]): list(r["per_episode"][key]) for r in rows}


def quarter_step_check(setup: EvaluationSetup, policies: Mapping[str, Sequence[Baseline]],
                       rows: Sequence[Mapping[str, Any]], factor: float, log: Log
                       ) -> list[dict[str, Any]]:
    """:func:`~agents.evaluate.metrics.physics_dt_check` of ``policies``: their headline
    metric per episode at physics_dt factors 1 and
    :data:`~agents.evaluate.metrics.PHYSICS_DT_CHECK_FACTOR`, on the episodes of ``setup``.

    ``rows``: the rows of :func:`run_all` of the same ``policies`` at ``factor``, reused
    when ``factor`` is 1 or the check factor; the other factors are run here. Each
    episode dict also holds ``steps_factor_1`` and ``steps_factor_4``: its length in
    control steps at each factor (a headline that is a time changes by at least one
    control step, ``dt``, when it changes).
    """
    by_factor, steps = {}, {}
    for f in (1.0, PHYSICS_DT_CHECK_FACTOR):
        f_rows = rows if f == factor else None
        if f_rows is None:
            log(f"physics_dt check: factor {f:g}")
            f_rows = run_all(setup, policies, f, log)[0]
        by_factor[f] = _headline_episodes(setup.spec, f_rows)
        steps[f] = {(r["policy"], r["model"]): list(r["steps"]) for r in f_rows}
    check = physics_dt_check(by_factor[1.0], by_factor[PHYSICS_DT_CHECK_FACTOR],
                             [setup.seed + i for i in range(setup.episodes)])
    for c in check:  # the episode lengths: a change of one control step is the resolution
        for i, e in enumerate(c["episodes"]):
            e["steps_factor_1"] = int(steps[1.0][(c["policy"], c["model"])][i])
            e["steps_factor_4"] = int(steps[PHYSICS_DT_CHECK_FACTOR][(c["policy"], c["model"])][i])
    return check


def evaluate_task(task: str, policy_path: str | Path | None = None, episodes: int = 8,
                  model: str = "dynamic", *, seed: int = 0, out_dir: str | Path | None = None,
                  search: bool = True, physics_dt_factor: float = 1.0,
                  check_physics_dt: bool = False, video: bool = False,
                  max_episode_steps: int | None = None,
                  env_overrides: Mapping[str, Any] | None = None, processes: int = 1,
                  refresh_search: bool = False, plots: bool = True,
                  command: str | None = None, baselines: bool = True,
                  log: Log = print) -> dict[str, Any]:
    """Evaluate the learned policy and the hand-designed baselines on ``task``.

    Parameters
    ----------
    task : a task of :data:`agents.tasks.TASKS` (``'straight'``, ``'turn'``, ``'waypoint'``).
    policy_path : SB3 PPO zip; ``None``: :func:`default_policy_path` if it exists, else
        the baselines only (with a message). A path given that does not exist raises.
    episodes : K >= 1 episodes, seeds ``seed .. seed + K - 1``.
    model : ``'dynamic'``, ``'kinematic'`` or ``'both'`` (the models the environment runs:
        a model it cannot run is reported in ``not_applicable``, an error if asked alone).
    out_dir : folder for the report files and the search cache (``None``: none written).
    search : add the grid-searched baselines (cached in ``out_dir``).
    physics_dt_factor : the robot runs with ``physics_dt / factor``.
    check_physics_dt : also compare the headline metric at physics_dt factors 1 and 4, of
        the mean and of every episode (:func:`quarter_step_check`).
    video : render one episode of the learned policy (needs ``out_dir``).
    max_episode_steps : episode length in control steps (default: the registered limit).
    env_overrides : environment arguments applied after the policy's config (e.g. a
        shorter ``turn_range_deg``); may hold ``params`` overrides as a dict.
    processes : worker processes of the gait search. refresh_search : ignore the cache.
    plots : write the PNGs (with ``out_dir``). command : recorded command line.
    baselines : run the hand-designed baselines too (False: the learned policy alone, for
        a caller that needs only its rows, such as :mod:`agents.select_model`).

    Returns
    -------
    dict
        The JSON written to ``<out>/<task>_<model>.json``: ``task``, ``models`` (those
        run), ``not_applicable`` (model -> why the environment cannot run it),
        ``episodes``, ``seeds``, ``max_episode_steps``, ``dt`` (s), ``physics_dt`` (s),
        ``physics_dt_factor``, ``env_kwargs``, ``learned`` (policy info or None),
        ``search`` (searched gaits per model), ``metrics`` (key -> header), ``headline``,
        ``rows`` (per policy and model: ``policy``, ``model``, ``label``, ``period_s``,
        ``episodes``, ``mean``, ``std``, ``n_valid``, ``per_episode``, ``steps``,
        ``runtime_s``), ``physics_dt_check`` (list or None: per policy and model
        :func:`~agents.evaluate.metrics.physics_dt_check`), ``files``, ``command``,
        ``runtime_s``. Non-finite numbers are ``None``.
    """
    t_start = time.perf_counter()
    spec, models, episodes, seed, factor, max_episode_steps = check_arguments(
        task, model, episodes, seed, physics_dt_factor, max_episode_steps)
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)

    # --- the learned policy and the environment arguments
    learned, policy_path, env_kwargs, learned_info = _learned_policy(task, policy_path, log)
    overrides = dict(env_overrides or {})
    base_params = env_kwargs.pop("params", None) or RobotParams.default()
    if "params" in overrides:
        p = overrides.pop("params")
        base_params = p if isinstance(p, RobotParams) else base_params.replace(**dict(p))
    env_kwargs.update(overrides)
    models, not_applicable = split_models(spec, _check_models(model), env_kwargs)
    for m, reason in not_applicable.items():
        log(f"model {m!r} not applicable to {task}: {reason}")
    setup = EvaluationSetup(spec, models, episodes, seed, max_episode_steps, env_kwargs,
                            base_params)

    obs_names = observation_names(task, setup.kwargs_for(models[0], 1.0))
    if learned is not None:
        want = learned.model.observation_space.shape
        if tuple(want) != (len(obs_names),):
            raise ValueError(
                f"policy {str(policy_path)!r} takes observations of shape {want}, the "
                f"environment gives ({len(obs_names)},): evaluate it with its config.yaml")

    policies, search_info = policies_by_model(setup, learned, policy_path, obs_names, search,
                                              out, processes, refresh_search, log)
    if not baselines:
        if learned is None:
            raise ValueError("baselines = False needs a learned policy (policy_path)")
        policies = {m: [b for b in lst if b.name == "learned"] for m, lst in policies.items()}
    log(f"evaluating {task}: {episodes} episodes x {max_episode_steps} steps, models {models}, "
        f"physics_dt factor {factor:g}")
    rows, rollouts = run_all(setup, policies, factor, log)

    check = (quarter_step_check(setup, policies, rows, factor, log) if check_physics_dt
             else None)

    result = json_result({**setup.episode_fields(factor), "not_applicable": not_applicable,
                          "learned": learned_info,
                          **setup.metric_fields(search_info), "rows": rows,
                          "physics_dt_check": check}, command)
    files = None
    if out is not None:
        stem = f"{task}_{model}"
        files = report_paths(out, stem)
        if plots:
            files["trajectories"] = out / f"{stem}_trajectories.png"
            files["headline"] = out / f"{stem}_headline.png"
            plot_trajectories(result, rollouts, files["trajectories"])
            plot_headline(result, files["headline"])
        if video:
            b = policies[models[0]][0]
            if learned is None:
                log(f"video: no learned policy, rendering the baseline {b.name!r} instead")
            files["video"] = record_video(task, b.policy, setup.kwargs_for(models[0], factor),
                                          seed, max_episode_steps,
                                          out / f"{task}_{models[0]}_video.mp4")
    return finish_report(result, files, format_markdown, t_start, log)
