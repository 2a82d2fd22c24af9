"""Numba kernels of the environment layer: observation, reward and info of B robots.

After the physics kernel (``earthworm_gym.physics.dynamics.step_batch``) and the task's
own kernel (which writes its reward terms, goal columns and state info, see
:class:`earthworm_gym.envs.core.Task`), :func:`assemble` writes in one call what an
environment returns: the float32 observations, the rewards and the info values of the
robots ``rows``: one compiled call instead of a dozen small numpy calls on (1,)-shaped
arrays, each of which would cost more than its arithmetic. The arithmetic and its order
are those of the numpy formulas in the docstrings, so the values agree with numpy bit for
bit where numpy's float64 sin and cos are libm's (numpy uses SVML on AVX-512 hosts).
No Gymnasium here, no Python objects: plain arrays and scalars.

Layouts (n segments, N = n + 1 plates, T task reward terms, m goal columns, K task info
values):

* observation (D,): actuator lengths (2n), rates (2n), bends (n), head velocity (3),
  goal (m), then the gait clock (2, if any) and the pose (4, if any); the table is in
  :data:`earthworm_gym.envs.base.COMMON_DOC`;
* info (10 + T + K,): ``reward_ctrl``, the T task terms, the pose (head x, y,
  heading, centre-of-mass x, y, vx, vy, head yaw rate), ``dissipation``, the K task values.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["INFO_POSE", "assemble"]

#: Pose part of the info, in its order (columns 1 + T .. 8 + T of the info row).
INFO_POSE = ("head_x", "head_y", "head_heading", "com_x", "com_y", "com_vx", "com_vy",
             "yaw_rate")


@njit(cache=True, error_model="numpy")
def assemble(rows, s, sdot, beta, head, body, dissipation, change_sq, global_step: int,
             episode_start, terms, goal, task_info, scales, clock_factor: float,
             has_clock: bool, has_pose: bool, obs, info, reward) -> None:
    """Observations, rewards and infos of robots ``rows`` after a step (or a reset).

    Parameters
    ----------
    rows : (k,) int64 robot indices; output row r is robot ``rows[r]``.
    s, sdot : (B, 2n) actuator lengths (m) and rates (m/s). beta : (B, N) plate heading
        offsets from the head (rad). head : (B, 6) head x, y (m), heading (rad), forward,
        lateral velocity (m/s), yaw rate (rad/s). body : (B, 6) centre of mass x, y (m),
        heading (rad), vx, vy (m/s), yaw rate (rad/s). dissipation : (B,) J.
    change_sq : (B,) squared command change of the step (``command_targets``).
    global_step, episode_start : robot i's episode time is
        ``(global_step - episode_start[i])`` control steps.
    terms : (B, T) the task's reward terms. goal : (B, m) the task's goal columns.
    task_info : (B, K) the task's info values.
    scales : (5,) length scale 2 / stroke (1/m), length offset, 1 / v_max (s/m),
        1 / body length (1/m), control-cost factor ``-ctrl_cost_weight / (8 n)``.
    clock_factor : 2 pi dt / T (rad per control step) of the gait clock, if ``has_clock``.
    has_clock, has_pose : whether the observation ends with the clock and the pose.
    obs : (k, D) float32 out. info : (k, 10 + T + K) float64 out. reward : (k,) out:
        ``reward_ctrl`` plus the task terms, summed in that order.
    """
    length_scale, length_offset = scales[0], scales[1]
    inv_v_max, inv_body_length, ctrl_factor = scales[2], scales[3], scales[4]
    n2 = s.shape[1]
    n = n2 // 2
    n_terms = terms.shape[1]
    m = goal.shape[1]
    # the layout is written without bounds checks: check it (a few integer compares)
    B = s.shape[0]
    n_rows = rows.shape[0]
    if (obs.shape[1] != 5 * n + 3 + m + 2 * has_clock + 4 * has_pose
            or info.shape[1] != 10 + n_terms + task_info.shape[1]
            or obs.shape[0] != n_rows or info.shape[0] != n_rows or reward.shape[0] != n_rows
            or terms.shape[0] != B or goal.shape[0] != B or task_info.shape[0] != B):
        raise ValueError("assemble: array shapes do not match the observation / info layout")
    for r in range(n_rows):
        if rows[r] < 0 or rows[r] >= B:
            raise ValueError("assemble: robot index out of range")
    for r in range(n_rows):
        i = rows[r]
        # observation: computed in float64, then rounded to float32 (as numpy's astype).
        # Lengths and rates need no clip: the actuator model keeps them in their limits up
        # to float64 rounding, which the float32 rounding removes.
        for k in range(n2):
            obs[r, k] = s[i, k] * length_scale + length_offset
            obs[r, n2 + k] = sdot[i, k] * inv_v_max
        for j in range(n):  # bend of segment j: theta_j - theta_{j+1} (> 0 bends left)
            obs[r, 2 * n2 + j] = beta[i, j] - beta[i, j + 1]
        c = 5 * n
        obs[r, c] = head[i, 3] * inv_body_length
        obs[r, c + 1] = head[i, 4] * inv_body_length
        obs[r, c + 2] = head[i, 5]
        c += 3
        for j in range(m):
            obs[r, c + j] = goal[i, j]
        c += m
        if has_clock:
            phase = float(global_step - episode_start[i]) * clock_factor
            obs[r, c] = math.sin(phase)
            obs[r, c + 1] = math.cos(phase)
            c += 2
        if has_pose:
            obs[r, c] = head[i, 0]
            obs[r, c + 1] = head[i, 1]
            obs[r, c + 2] = math.sin(head[i, 2])
            obs[r, c + 3] = math.cos(head[i, 2])
        # reward and info
        ctrl = change_sq[i] * ctrl_factor
        total = ctrl
        info[r, 0] = ctrl
        for t in range(n_terms):
            total = total + terms[i, t]
            info[r, 1 + t] = terms[i, t]
        reward[r] = total
        c = 1 + n_terms
        info[r, c] = head[i, 0]
        info[r, c + 1] = head[i, 1]
        info[r, c + 2] = head[i, 2]
        info[r, c + 3] = body[i, 0]
        info[r, c + 4] = body[i, 1]
        info[r, c + 5] = body[i, 3]
        info[r, c + 6] = body[i, 4]
        info[r, c + 7] = head[i, 5]
        info[r, c + 8] = dissipation[i]
        c += 9
        for j in range(task_info.shape[1]):
            info[r, c + j] = task_info[i, j]
