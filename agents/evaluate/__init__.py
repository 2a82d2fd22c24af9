"""Evaluate a learned policy against the hand-designed gaits on one earthworm_gym task.

    python -m agents.evaluate --task straight|turn|waypoint [--policy PATH] [--episodes K]
                              [--model dynamic|kinematic|both] [--out DIR] [--video]
                              [--seed S] [--physics-dt-factor F] [--check-physics-dt]
                              [--no-search] [--max-episode-steps L] [--processes P]
                              [--refresh-search]
    python -m agents.evaluate --task T --runs DIR [DIR ...] [--episodes K] [--model M]
                              [--out DIR] [--seed S] [--no-search] [--bootstrap-reps B] ...

What runs. The learned policy (an SB3 PPO ``.zip``; default the shipped pretrained
policy, ``earthworm_gym.pretrained.model_path(task)``) and the hand-designed baselines
are run on the SAME episodes: the native vector environment with ``K`` robots, one
episode each, seeded ``S, S + 1, ..., S + K - 1`` (start heading, turn target, waypoints
come from the environment's own seeding), the SAME episode length
(``--max-episode-steps``, default the registered limit: 300 / 600 / 1000 steps) and the
SAME environment arguments: those of the ``config.yaml`` beside the policy (so that the
learned policy sees exactly its training observation layout, control period and robot),
minus the domain randomisation (``randomize_friction``, ``randomize_mass``,
``randomize_actuator_speed``, ``randomize_physics_dt``: evaluation is on the nominal robot
and step) and with ``model`` set
to the model evaluated (``--model both``: each model the environment runs; the
kinematic model on a terrain task is reported as not applicable, with the reason, since a
friction field needs the dynamic model). Observations of the learned policy are normalised with the
``VecNormalize`` statistics saved beside it (``best_model.zip`` <->
``best_vecnormalize.pkl``, ``final_model.zip`` <-> ``final_vecnormalize.pkl``,
``model.zip`` <-> ``vecnormalize.pkl``, ``ppo_N_steps.zip`` <->
``ppo_vecnormalize_N_steps.pkl``), frozen (``training=False``, ``norm_reward=False``).
Actions are deterministic.

Baselines (``earthworm_gym.policies``; listed per task in the registry,
:attr:`agents.tasks.TaskSpec.baselines`):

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

Metrics (:attr:`agents.tasks.TaskSpec.metrics`), per episode, then mean and (population,
ddof = 0) std over the episodes; undefined values (NaN, JSON ``null``, ``-`` in the
table) are left out of the mean and std, and a cell shows ``(n=k)`` when only k episodes
have the value. ``T`` is the episode time (steps * dt, s), ``L_b = params.body_length``
(m).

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
* command: ``speed_rms_error_mm_s``, ``yaw_rate_rms_error_deg_s`` = RMS over the steps of
  the window-averaged forward speed (yaw rate) after each step minus its target, the
  command's mean over the same window (docs/environments.md, "Command-v0");
  ``settle_time_s`` = mean over the episode's commands of the time until both averaged
  speeds stay within 14 mm/s and 1 deg/s of their targets to the command's end (a command
  that never settles counts its whole duration); ``energy_per_metre_j_m`` = the steps'
  dissipation (J) / the centre of mass's path length (m); ``hold_drift_mm_s`` = the centre
  of mass's displacement during zero commands, from one window (2.4 s) after the command
  to its end, over that time (undefined without such a hold).

Headline metrics (:attr:`agents.tasks.TaskSpec.headline`): straight ``speed_mm_s``
(higher is better), turn ``time_to_goal_s``, waypoint ``time_per_waypoint_s``, command
``speed_rms_error_mm_s`` (lower is better).

Outputs in ``--out`` (default ``eval_out`` in the current directory), ``<m>`` the
``--model`` argument: ``<task>_<m>.md`` (the table, also printed), ``<task>_<m>.json``
(everything: rows with per-episode values, means, stds, the command line, seeds,
environment arguments), ``<task>_<m>_trajectories.png`` (head paths of every policy for
the first seed, in the start frame: x along the initial heading, y to its left;
waypoints / target heading / goal axis drawn), ``<task>_<m>_headline.png`` (bar chart of
the headline metric per policy and model, std error bars), with ``--video``
``<task>_<model>_video.mp4`` (or ``.gif`` without ffmpeg): one rendered episode (first
seed, first model) of the learned policy (of the first baseline if there is none).

``--physics-dt-factor F`` runs the robot with ``physics_dt / F``. ``--check-physics-dt``
also runs the same episodes (the same reset seeds) at factors 1 and 4
(:data:`PHYSICS_DT_CHECK_FACTOR`) for every policy and model (with ``--runs``: every run's
best model) and reports the relative change ``|m_4 - m_1| / |m_1|`` of the headline
metric, of its mean over the episodes and of every episode
(:func:`quarter_step_check`, :func:`physics_dt_check`). Both must stay below
:data:`PHYSICS_DT_TOLERANCE` (2 %): a policy must not live on integration error. An
episode whose change is not below it (or that defines the metric at one factor only: it
reaches its goal at one step and not at the other) diverges; a policy passes when the
change of its mean is below the tolerance and no episode diverges. The report lists per
policy the change of the mean, the worst episode, the number of diverging episodes and
both rules, then the diverging episodes and every episode. The shipped policies were
selected on the training evaluations (reset seeds ``train.seed + 10000 + i``,
:data:`agents.train.EVAL_SEED_OFFSET`) and the shipped seed of a task on the default
evaluation seeds 0..19; ``--seed 20000`` checks them on episodes neither saw
(``docs/results.md``, "Sensitivity to the physics step").

Results over seeds (``--runs``, :mod:`agents.evaluate.seeds`): every run's
``best_model.zip`` (run folders of ``agents.train``; a sweep folder of ``agents.sweep``
stands for its runs, a shipped task folder ``earthworm_gym/pretrained/<task>`` for its
``seeds/s<k>/model.zip``) and the baselines on the same episodes as above; per model a per-seed
table (each run's mean of every metric over the episodes), the mean, median, IQM and the
95 % stratified bootstrap interval of the IQM over the seeds, and the probability that the
learned policy beats each baseline (per episode, paired by episode seed; for a "lower is
better" headline, beating means lower; a failed episode loses). Outputs
``runs_<task>.md``, ``runs_<task>.json``, ``learning_curves_<task>.png`` (training metric
against wall-clock minutes, the IQM across seeds with its band, the task's threshold) and
``intervals_<task>.png``. The statistics (:mod:`agents.evaluate.aggregate`): :func:`iqm`,
:func:`bootstrap_ci`, :func:`probability_of_improvement`,
:func:`probability_of_improvement_ci`, :func:`aggregate`, :func:`iqm_band`, as defined by
Agarwal et al. 2021 (rliable).

API: :func:`evaluate_task` (returns the JSON dict), :func:`run_episodes`,
:func:`action_cycle`, :func:`episode_metrics`, :func:`summarize`,
:func:`load_learned_policy`, :func:`baseline_policies`, :func:`searched_gaits`,
:func:`format_markdown`, :func:`gait_to_dict`, :func:`gait_from_dict`, :func:`run` (the
command line, returning the result) and :func:`main` (the command line, exit status).
Modules: ``rollouts`` (episodes on the vector environment), ``learned`` (loading a
policy), ``baselines`` (hand-designed baselines, gait-search cache), ``metrics``,
``reports`` (the JSON and markdown of both evaluations, the files written),
``plots`` (figures, video), ``evaluation`` (:func:`evaluate_task`, and the setup and runs
of policies that the evaluation over seeds shares), ``aggregate`` (statistics over seeds),
``runs`` (finding and loading run folders: :func:`find_runs`), ``seeds``
(:func:`evaluate_runs`: the per-seed results and their aggregates), ``cli``.
"""

from agents.evaluate.aggregate import (
    aggregate,
    bootstrap_ci,
    iqm,
    iqm_band,
    probability_of_improvement,
    probability_of_improvement_ci,
)
from agents.evaluate.baselines import (
    Baseline,
    baseline_policies,
    gait_from_dict,
    gait_to_dict,
    search_cache_path,
    searched_gaits,
)
from agents.evaluate.cli import main, run
from agents.evaluate.evaluation import MODELS, evaluate_task, quarter_step_check
from agents.evaluate.learned import (
    DROPPED_ENV_KWARGS,
    LearnedPolicy,
    default_policy_path,
    load_learned_policy,
    policy_config_path,
    vecnormalize_path,
)
from agents.evaluate.metrics import (
    PHYSICS_DT_CHECK_FACTOR,
    PHYSICS_DT_TOLERANCE,
    RADIUS_MIN_HEADING_DEG,
    episode_metrics,
    physics_dt_check,
    relative_change,
    summarize,
)
from agents.evaluate.plots import (
    plot_headline,
    plot_intervals,
    plot_learning_curves,
    plot_trajectories,
    record_video,
)
from agents.evaluate.reports import (
    format_markdown,
    format_runs_markdown,
    json_safe,
    physics_dt_lines,
)
from agents.evaluate.rollouts import Policy, Rollout, action_cycle, observation_names, run_episodes
from agents.evaluate.runs import find_runs
from agents.evaluate.seeds import evaluate_runs

__all__ = [
    "DROPPED_ENV_KWARGS",
    "MODELS",
    "PHYSICS_DT_CHECK_FACTOR",
    "PHYSICS_DT_TOLERANCE",
    "RADIUS_MIN_HEADING_DEG",
    "Baseline",
    "LearnedPolicy",
    "Policy",
    "Rollout",
    "action_cycle",
    "aggregate",
    "baseline_policies",
    "bootstrap_ci",
    "default_policy_path",
    "episode_metrics",
    "evaluate_runs",
    "evaluate_task",
    "find_runs",
    "format_markdown",
    "format_runs_markdown",
    "gait_from_dict",
    "gait_to_dict",
    "iqm",
    "iqm_band",
    "json_safe",
    "load_learned_policy",
    "main",
    "observation_names",
    "physics_dt_check",
    "physics_dt_lines",
    "quarter_step_check",
    "relative_change",
    "plot_headline",
    "policy_config_path",
    "plot_intervals",
    "plot_learning_curves",
    "plot_trajectories",
    "probability_of_improvement",
    "probability_of_improvement_ci",
    "record_video",
    "run",
    "run_episodes",
    "search_cache_path",
    "searched_gaits",
    "summarize",
    "vecnormalize_path",
]
