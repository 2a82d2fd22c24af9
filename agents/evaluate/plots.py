"""Figures of an evaluation (head paths, headline bars), the rendered video, and the
figures of an evaluation over training seeds (learning curves, interval chart).

What the trajectory figure draws for a task's goal follows the goal kind of its registry
entry (``Evaluation.goal``, :attr:`agents.tasks.TaskSpec.goal`), drawn as
:data:`GOAL_PLOTS` says: ``axis`` (the start heading), ``heading`` (the target heading),
``waypoints`` (the waypoints and their reach circles) or ``command`` (the commanded and
the measured forward speed against time). A new task names one of these
kinds; nothing here changes.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.evaluate.rollouts import Policy, Rollout
from agents.tasks import task_spec

__all__ = ["GOAL_PLOTS", "GoalPlot", "plot_headline", "plot_intervals", "plot_learning_curves",
           "plot_trajectories", "record_video"]


def _pyplot() -> Any:
    """``matplotlib.pyplot`` on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _start_frame(x: np.ndarray, y: np.ndarray, x0: float, y0: float, psi0: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Positions (m) in the start frame: x along the heading ``psi0`` (rad) from
    ``(x0, y0)``, y to its left."""
    c, s = math.cos(psi0), math.sin(psi0)
    dx, dy = x - x0, y - y0
    return c * dx + s * dy, -s * dx + c * dy


def _axis_progress(ax_t: Any, t: np.ndarray, x: np.ndarray, data: Mapping[str, np.ndarray],
                   n: int, psi0: float, style: Mapping[str, Any]) -> None:
    ax_t.plot(t, x, **style)


def _axis_goal(ax: Any, ax_t: Any, ro: Rollout, x0: float, y0: float, psi0: float,
               env_kwargs: Mapping[str, Any], plt: Any) -> None:
    ax.axhline(0.0, color="0.6", lw=0.8, zorder=0)


def _heading_progress(ax_t: Any, t: np.ndarray, x: np.ndarray,
                      data: Mapping[str, np.ndarray], n: int, psi0: float,
                      style: Mapping[str, Any]) -> None:
    ax_t.plot(t, np.degrees(data["head_heading"][:n + 1, 0] - psi0), **style)


def _heading_goal(ax: Any, ax_t: Any, ro: Rollout, x0: float, y0: float, psi0: float,
                  env_kwargs: Mapping[str, Any], plt: Any) -> None:
    target = float(ro.data["target_heading"][0, 0] - psi0)
    r = 0.15
    ax.annotate("", xy=(r * math.cos(target), r * math.sin(target)), xytext=(0, 0),
                arrowprops={"arrowstyle": "->", "color": "green", "lw": 1.5})
    ax.plot([], [], color="green", label=f"target heading ({math.degrees(target):+.0f} deg)")
    ax_t.axhline(math.degrees(target), color="green", lw=1.0)


def _waypoints_progress(ax_t: Any, t: np.ndarray, x: np.ndarray,
                        data: Mapping[str, np.ndarray], n: int, psi0: float,
                        style: Mapping[str, Any]) -> None:
    ax_t.step(t, data["waypoints_reached"][:n + 1, 0], where="post", **style)


def _waypoints_goal(ax: Any, ax_t: Any, ro: Rollout, x0: float, y0: float, psi0: float,
                    env_kwargs: Mapping[str, Any], plt: Any) -> None:
    if ro.waypoints is not None:
        wx, wy = _start_frame(ro.waypoints[0, :, 0], ro.waypoints[0, :, 1], x0, y0, psi0)
        ax.plot(wx, wy, "g*", ms=12, label="waypoints")
        radius = env_kwargs.get("reach_radius", 0.05)
        for k, (a, b) in enumerate(zip(wx, wy, strict=True)):
            ax.add_patch(plt.Circle((a, b), radius, color="green", fill=False, lw=0.8))
            ax.annotate(str(k + 1), (a, b), textcoords="offset points", xytext=(6, 6))


def _command_progress(ax_t: Any, t: np.ndarray, x: np.ndarray,
                      data: Mapping[str, np.ndarray], n: int, psi0: float,
                      style: Mapping[str, Any]) -> None:
    ax_t.plot(t, 1e3 * data["mean_forward_speed"][:n + 1, 0], **style)


def _command_goal(ax: Any, ax_t: Any, ro: Rollout, x0: float, y0: float, psi0: float,
                  env_kwargs: Mapping[str, Any], plt: Any) -> None:
    n = int(ro.steps[0])
    t = np.arange(n + 1) * ro.dt
    ax_t.step(t, 1e3 * ro.data["command_forward_speed"][:n + 1, 0], where="post",
              color="green", lw=1.0, label="commanded")


@dataclasses.dataclass(frozen=True)
class GoalPlot:
    """How the trajectory figure draws one kind of goal
    (:data:`earthworm_gym.envs.registration.GOALS`, a task's ``Evaluation.goal``).

    ``progress(ax_t, t, x, data, n, psi0, style)``: one policy's curve on the bottom
    panel against time ``t`` (s), first episode, ``n`` steps (``x`` the head's
    displacement along the start heading, m; ``data`` the rollout's; ``psi0`` the start
    heading, rad). ``goal(ax, ax_t, rollout, x0, y0, psi0, env_kwargs, plt)``: the goal of
    the first episode on the path panel ``ax`` (start frame) and on ``ax_t``.
    ``ylabel``: the bottom panel's y label.
    """

    progress: Callable[..., None]
    goal: Callable[..., None]
    ylabel: str


#: goal kind (each of :data:`earthworm_gym.envs.registration.GOALS`) -> how it is drawn:
#: the head's displacement along the start heading and the start heading's axis
#: (``axis``), the heading change and the target heading (``heading``), the waypoints
#: reached and the waypoints with their reach circles (``waypoints``).
GOAL_PLOTS: dict[str, GoalPlot] = {
    "axis": GoalPlot(_axis_progress, _axis_goal,
                     "head displacement along the start heading (m)"),
    "heading": GoalPlot(_heading_progress, _heading_goal, "head heading change (deg)"),
    "waypoints": GoalPlot(_waypoints_progress, _waypoints_goal, "waypoints reached"),
    "command": GoalPlot(_command_progress, _command_goal,
                        "forward speed, window mean (mm/s)"),
}


def plot_trajectories(result: Mapping[str, Any], rollouts: Mapping[tuple[str, str], Rollout],
                      path: Path) -> None:
    """Head paths of every policy for the first seed, one column per model.

    Top row: the paths in the start frame (x along the initial heading, y to its left,
    m), with the task's goal drawn. Bottom row against time (s): the progress toward it
    (see :class:`GoalPlot`). ``rollouts``: ``{(policy, model): Rollout}``.
    """
    plt = _pyplot()
    task, models = result["task"], result["models"]
    goal = GOAL_PLOTS[task_spec(task).goal]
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
            goal.progress(ax_t, t, x, d, n, psi0, style)
            if ref is None:
                ref = (ro, x0, y0, psi0)
        ax.plot(0, 0, "k^", ms=8, label="start (head)")
        if ref is not None:
            goal.goal(ax, ax_t, *ref, result["env_kwargs"], plt)
            ax_t.set_ylabel(goal.ylabel)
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
    plt = _pyplot()
    task, models = result["task"], result["models"]
    key, label, higher = task_spec(task).headline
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
    env = gym.make(task_spec(task).env_id, render_mode="rgb_array",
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


def plot_learning_curves(result: Mapping[str, Any], path: Path) -> None:
    """Every run's training metric against wall-clock minutes, with the IQM across runs.

    ``result``: an :func:`~agents.evaluate.seeds.evaluate_runs` result; its
    ``learning_curves`` hold each run's ``wall_s`` (s) and ``values`` (the task's training
    metric, from ``evaluations.csv``), drawn as thin lines, and on the common grid
    ``grid_min`` (min) the ``iqm`` with its bootstrap band ``low`` .. ``high`` (absent when
    the runs' spans do not overlap). The task's threshold is a dashed line.
    """
    plt = _pyplot()
    curves = result["learning_curves"]
    conf = 100 * result["bootstrap"]["confidence"]
    fig, ax = plt.subplots(figsize=(7.5, 4.6))
    for i, run in enumerate(curves["runs"]):
        t = np.asarray(run["wall_s"], dtype=np.float64) / 60.0
        v = np.array([np.nan if x is None else x for x in run["values"]], dtype=np.float64)
        ax.plot(t, v, color="0.55", lw=0.8, alpha=0.8,
                label="each seed" if i == 0 else None)
    if curves["grid_min"] is not None:
        g = np.asarray(curves["grid_min"], dtype=np.float64)
        ax.fill_between(g, curves["low"], curves["high"], color="C0", alpha=0.25, lw=0,
                        label=f"{conf:g} % bootstrap band")
        ax.plot(g, curves["iqm"], color="C0", lw=2.2, label="IQM across seeds")
    else:
        ax.text(0.5, 0.5, "the runs' time spans do not overlap: no IQM", ha="center",
                transform=ax.transAxes, fontsize=8, color="0.4")
    if curves["threshold"] is not None:
        ax.axhline(curves["threshold"], color="C3", ls="--", lw=1.2,
                   label=f"threshold {curves['threshold']:g}")
    ax.set_xlabel("wall-clock time (min)")
    headers = {k: h for k, h, _ in task_spec(result["task"]).metrics}
    ax.set_ylabel(headers.get(curves["metric"], curves["metric"]))
    ax.set_title(f"{result['task']}: training metric of {len(curves['runs'])} seeds",
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_intervals(result: Mapping[str, Any], path: Path) -> None:
    """Interval chart of the headline metric, one panel per model.

    Top row: the learned policies over seeds: the IQM (diamond) and its bootstrap
    interval (bar), the mean (cross) and each seed's value (dots). Below, each baseline:
    its mean (circle) and IQM (diamond) over the episodes. ``result``: an
    :func:`~agents.evaluate.seeds.evaluate_runs` result.
    """
    plt = _pyplot()
    spec = task_spec(result["task"])
    key, label, higher = spec.headline
    models = result["models"]
    conf = 100 * result["bootstrap"]["confidence"]
    n_rows = 1 + max(len(result["aggregates"][m]["baselines"]) for m in models)
    fig, axes = plt.subplots(1, len(models), figsize=(6.4 * len(models), 1.8 + 0.55 * n_rows),
                             squeeze=False)
    for ax, m in zip(axes[0], models, strict=True):
        agg = result["aggregates"][m]
        a = agg["metrics"][key]
        total = a["n"] + a["n_undefined"]
        names = [f"learned ({a['n']} seeds)" if a["n"] == total
                 else f"learned ({a['n']} of {total} seeds)"]
        if a["iqm"] is not None:
            lo, hi = a["iqm_ci"]
            ax.plot([lo, hi], [0, 0], color="C0", lw=6, alpha=0.45, solid_capstyle="butt",
                    label=f"IQM {conf:g} % CI")
            ax.plot(a["iqm"], 0, "D", color="C0", ms=7, label="IQM")
            ax.plot(a["mean"], 0, "x", color="k", ms=7, label="mean")
        per_seed = [r["mean"][key] for r in result["per_seed"] if r["model"] == m]
        vals = [v for v in per_seed if v is not None]
        ax.plot(vals, np.zeros(len(vals)) + 0.22, ".", color="C0", ms=5, label="each seed")
        for i, b in enumerate(agg["baselines"], start=1):
            names.append(b["policy"] + (" (best)" if b["policy"] == agg["best_baseline"] else ""))
            if b["mean"] is not None:
                ax.plot(b["mean"], i, "o", color="C1", ms=6,
                        label="baseline mean (episodes)" if i == 1 else None)
            if b["iqm"] is not None:
                ax.plot(b["iqm"], i, "D", mfc="none", color="C1", ms=7,
                        label="baseline IQM (episodes)" if i == 1 else None)
        threshold = result["learning_curves"]["threshold"]
        if threshold is not None and spec.training_metric[0] == key:
            ax.axvline(threshold, color="C3", ls="--", lw=1.0, label=f"threshold {threshold:g}")
        ax.set_yticks(range(len(names)), names)
        ax.set_ylim(len(names) - 0.5, -0.5)
        ax.set_xlabel(f"{label} ({'higher' if higher else 'lower'} is better)")
        ax.set_title(f"{result['task']}, {m} model: {result['episodes']} episodes", fontsize=10)
        ax.grid(axis="x", alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")  # the legends sit below the axes
    plt.close(fig)
