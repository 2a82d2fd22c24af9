"""Actuator model (docs/model.md, "Actuator model"): a time-optimal position servo,
evaluated exactly.

Each actuator holds a *plan*: the length ``x0`` and velocity ``v0`` at the moment the
current target was set, the time ``tau`` since then, and the ``target``. From
(x0, v0) it follows the time-optimal profile to the target under the limits
|v| <= v_max and |a| <= a_max and arrives at rest: accelerate at a_max, cruise at
most at v_max, decelerate at a_max. The profile is piecewise quadratic in time,
so length, velocity and acceleration are evaluated in closed form at any instant;
nothing is integrated. A new target re-plans from the current length and velocity.

Plan layout, one row per actuator (the phase data are computed once per re-plan so
that evaluating the profile, three times per physics step, is branches and products):
``(x0, v0, tau, target, sig, u0, vp, t1, t2, t3, x1, x2)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

PLAN_X0 = 0  # m, length when the plan was made
PLAN_V0 = 1  # m/s, velocity then
PLAN_TAU = 2  # s, time since then
PLAN_TARGET = 3  # m
PLAN_SIG = 4  # +-1, sign of the first acceleration
PLAN_U0 = 5  # m/s, v0 along sig
PLAN_VP = 6  # m/s, peak speed
PLAN_T1 = 7  # s, end of the acceleration phase
PLAN_T2 = 8  # s, duration of the cruise
PLAN_T3 = 9  # s, duration of the braking
PLAN_X1 = 10  # m, length at the end of the acceleration
PLAN_X2 = 11  # m, length at the end of the cruise
PLAN_SIZE = 12


@njit(cache=True, error_model="numpy")
def make_plan(row, x0: float, v0: float, target: float, v_max: float, a_max: float) -> None:
    """Write the time-optimal plan from (x0 m, v0 m/s) to ``target`` (m) into ``row``.

    The first phase accelerates with sign ``sig`` toward the side of the target
    that lies beyond the stopping point (an actuator moving too fast toward a
    near target first stops, then comes back). With exact arithmetic the length
    stays between the start, the stopping point and the target, hence inside
    [l_min, l_max] whenever the targets are.
    """
    d = target - x0
    stop = v0 * abs(v0) / (2.0 * a_max)  # signed displacement of a full-brake stop
    sig = 1.0 if d - stop > 0.0 else -1.0
    u0 = sig * v0  # initial speed along sig (negative: moving away)
    dist = sig * d
    vp2 = a_max * dist + 0.5 * u0 * u0
    vp = math.sqrt(vp2) if vp2 > 0.0 else 0.0
    if vp > v_max:
        vp = v_max
        t1 = (vp - u0) / a_max
        cruise = dist - (vp * vp - u0 * u0) / (2.0 * a_max) - vp * vp / (2.0 * a_max)
        t2 = cruise / vp
    else:
        t1 = (vp - u0) / a_max
        t2 = 0.0
    x1 = x0 + sig * (u0 * t1 + 0.5 * a_max * t1 * t1)
    row[PLAN_X0] = x0
    row[PLAN_V0] = v0
    row[PLAN_TAU] = 0.0
    row[PLAN_TARGET] = target
    row[PLAN_SIG] = sig
    row[PLAN_U0] = u0
    row[PLAN_VP] = vp
    row[PLAN_T1] = t1
    row[PLAN_T2] = t2
    row[PLAN_T3] = vp / a_max
    row[PLAN_X1] = x1
    row[PLAN_X2] = x1 + sig * vp * t2


@njit(cache=True, error_model="numpy")
def plan_state(row, tau: float, a_max: float) -> tuple[float, float, float]:
    """Length (m), velocity (m/s) and acceleration (m/s^2) ``tau`` s into the plan ``row``."""
    sig = row[PLAN_SIG]
    t1 = row[PLAN_T1]
    if tau <= t1:
        u0 = row[PLAN_U0]
        return (row[PLAN_X0] + sig * (u0 * tau + 0.5 * a_max * tau * tau),
                sig * (u0 + a_max * tau), sig * a_max)
    vp = row[PLAN_VP]
    t12 = t1 + row[PLAN_T2]
    if tau <= t12:
        return row[PLAN_X1] + sig * vp * (tau - t1), sig * vp, 0.0
    tt = tau - t12
    if tt < row[PLAN_T3]:
        return (row[PLAN_X2] + sig * (vp * tt - 0.5 * a_max * tt * tt), sig * (vp - a_max * tt),
                -sig * a_max)
    return row[PLAN_TARGET], 0.0, 0.0


@njit(cache=True, error_model="numpy")
def actuator_state(x0: float, v0: float, target: float, tau: float, v_max: float,
                   a_max: float) -> tuple[float, float, float]:
    """Length, velocity and acceleration ``tau`` s after planning from (x0, v0) to target."""
    row = np.empty(PLAN_SIZE)
    make_plan(row, x0, v0, target, v_max, a_max)
    return plan_state(row, tau, a_max)


@njit(cache=True, error_model="numpy")
def plans_at_rest(plan, length: float) -> None:
    """Every actuator at rest at ``length`` (m), holding it as its target."""
    for k in range(plan.shape[0]):
        make_plan(plan[k], length, 0.0, length, 1.0, 1.0)


@njit(cache=True, error_model="numpy")
def set_targets(plan, targets, v_max: float, a_max: float, speed) -> None:
    """Re-plan every actuator whose target changed; ``targets`` is (2n,) in metres.

    ``speed`` (2n,): each actuator's speed limit as a fraction of ``v_max`` (1 for a sound
    actuator, less for one slowed by a fault; ``earthworm_gym.faults``). An unchanged
    target keeps its plan: the time-optimal profile from any point of itself is itself,
    and keeping it keeps a robot at rest exactly at rest.
    """
    for k in range(plan.shape[0]):
        if targets[k] != plan[k, PLAN_TARGET]:
            x, v, _ = plan_state(plan[k], plan[k, PLAN_TAU], a_max)
            make_plan(plan[k], x, v, targets[k], v_max * speed[k], a_max)


@njit(cache=True, error_model="numpy")
def shape_at(plan, dt: float, a_max: float, s, sdot) -> None:
    """Write the shape s (2n,) and its rate sdot (2n,) at ``dt`` s after the plan's now."""
    for k in range(plan.shape[0]):
        x, v, _ = plan_state(plan[k], plan[k, PLAN_TAU] + dt, a_max)
        s[k] = x
        sdot[k] = v


@njit(cache=True, error_model="numpy")
def advance(plan, dt: float) -> None:
    """Move every plan's clock forward by ``dt`` s."""
    for k in range(plan.shape[0]):
        plan[k, PLAN_TAU] += dt


@njit(cache=True, error_model="numpy")
def command_targets(actions, last_action, clipped, targets, change_sq, l_min: float,
                    l_max: float) -> bool:
    """Actuator targets of B robots from normalised commands (one call per control step).

    Parameters
    ----------
    actions : (B, 2n) commands; -1 fully contracted, +1 relaxed.
    last_action : (B, 2n) the clipped commands of the previous step.
    clipped : (B, 2n) out: ``actions`` clipped to [-1, 1].
    targets : (B, 2n) out: ``l_max - (1 - u) (l_max - l_min) / 2`` (m) of the clipped
        command ``u``, at least ``l_min`` (exactly ``l_max`` at +1).
    change_sq : (B,) out: ``sum_k (u_k - last_k)^2``, for the control cost.

    Returns False, having written nothing, if any command is NaN or infinite (the
    caller raises; checking here saves the environments a numpy pass per step).
    """
    for b in range(actions.shape[0]):
        for k in range(actions.shape[1]):
            if not math.isfinite(actions[b, k]):
                return False
    half_stroke = 0.5 * (l_max - l_min)
    for b in range(actions.shape[0]):
        acc = 0.0
        for k in range(actions.shape[1]):
            u = actions[b, k]
            if u < -1.0:
                u = -1.0
            elif u > 1.0:
                u = 1.0
            clipped[b, k] = u
            t = l_max - (1.0 - u) * half_stroke
            targets[b, k] = t if t > l_min else l_min
            d = u - last_action[b, k]
            acc += d * d
        change_sq[b] = acc
    return True
