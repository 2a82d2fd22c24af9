"""Actuator model (MODEL.md section 5): a time-optimal position servo, evaluated exactly.

Each actuator holds a *plan*: the length ``x0`` and velocity ``v0`` at the moment the
current target was set, the time ``tau`` since then, and the ``target``. From
(x0, v0) it follows the time-optimal profile to the target under the limits
|v| <= v_max and |a| <= a_max and arrives at rest: accelerate at a_max, cruise at
most at v_max, decelerate at a_max. The profile is piecewise quadratic in time,
so length, velocity and acceleration are evaluated in closed form at any instant;
nothing is integrated. A new target re-plans from the current length and velocity.

Plan layout, one row per actuator: ``plan[k] = (x0, v0, tau, target)``.
"""

from __future__ import annotations

import math

from numba import njit

PLAN_X0 = 0
PLAN_V0 = 1
PLAN_TAU = 2
PLAN_TARGET = 3
PLAN_SIZE = 4


@njit(cache=True)
def actuator_state(x0: float, v0: float, target: float, tau: float, v_max: float,
                   a_max: float) -> tuple[float, float, float]:
    """Length (m), velocity (m/s) and acceleration (m/s^2) at ``tau`` s into a plan.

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
    t3 = vp / a_max
    if tau <= t1:
        return (x0 + sig * (u0 * tau + 0.5 * a_max * tau * tau),
                sig * (u0 + a_max * tau), sig * a_max)
    x1 = x0 + sig * (u0 * t1 + 0.5 * a_max * t1 * t1)
    if tau <= t1 + t2:
        return x1 + sig * vp * (tau - t1), sig * vp, 0.0
    tt = tau - t1 - t2
    if tt < t3:
        x2 = x1 + sig * vp * t2
        return x2 + sig * (vp * tt - 0.5 * a_max * tt * tt), sig * (vp - a_max * tt), -sig * a_max
    return target, 0.0, 0.0


@njit(cache=True)
def set_targets(plan, targets, v_max: float, a_max: float) -> None:
    """Re-plan every actuator whose target changed; ``targets`` is (2n,) in metres.

    An unchanged target keeps its plan: the time-optimal profile from any point of
    itself is itself, and keeping it keeps a robot at rest exactly at rest.
    """
    for k in range(plan.shape[0]):
        if targets[k] != plan[k, PLAN_TARGET]:
            x, v, _ = actuator_state(plan[k, PLAN_X0], plan[k, PLAN_V0], plan[k, PLAN_TARGET],
                                     plan[k, PLAN_TAU], v_max, a_max)
            plan[k, PLAN_X0] = x
            plan[k, PLAN_V0] = v
            plan[k, PLAN_TAU] = 0.0
            plan[k, PLAN_TARGET] = targets[k]


@njit(cache=True)
def shape_at(plan, dt: float, v_max: float, a_max: float, s, sdot) -> None:
    """Write the shape s (2n,) and its rate sdot (2n,) at ``dt`` s after the plan's now."""
    for k in range(plan.shape[0]):
        x, v, _ = actuator_state(plan[k, PLAN_X0], plan[k, PLAN_V0], plan[k, PLAN_TARGET],
                                 plan[k, PLAN_TAU] + dt, v_max, a_max)
        s[k] = x
        sdot[k] = v


@njit(cache=True)
def advance(plan, dt: float) -> None:
    """Move every plan's clock forward by ``dt`` s."""
    for k in range(plan.shape[0]):
        plan[k, PLAN_TAU] += dt
