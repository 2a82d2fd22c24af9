"""Time stepping: the dynamic model, the kinematic model and the explicit validation integrator.

Per-robot state on plain arrays (no Python objects in the hot loop):

* ``body`` (6,): centre of mass x, y (m), head heading theta_1 (rad), centre-of-mass
  velocity vx, vy (m/s), head angular velocity w (rad/s) -- the coordinates of
  docs/model.md ("Equations of motion");
* ``plan`` (2n, PLAN_SIZE): the actuator plans of :mod:`.actuator`;
* ``p`` (N_PARAMS,): the packed :class:`earthworm_gym.RobotParams` row.

Departure from the paper (docs/model.md, "Departures from the paper"; stated here too
because the kernels implement it): the paper eliminates the actuator forces through
``(D1 D2)^-1`` in eqs. (8)-(9) and (13), but D1 D2 is n x 2n and has no inverse, so those
equations cannot be implemented as written. The actuator and trapezoid forces are
internal (they come in equal and opposite pairs, ``e^T D2 = 0``) and drop out of the
whole-body balances; with the shape prescribed by ideal displacement actuators, the exact
equations of motion are Newton-Euler for the whole robot -- linear momentum
``M dv_c/dt = sum F_i`` and angular momentum about the centre of mass
``d/dt (I(s) w + k(s, sdot)) = sum rho_i x F_i`` -- which is what (8)-(13) stand for.

Batched entry point: :func:`step_batch` advances B robots by one control interval
and writes their observables (:func:`observe_batch`'s outputs) in one call, in
parallel over robots (``numba.prange``). Each robot's arithmetic is
independent of the others and of the thread count, so results are bit-identical
for any batch size and any number of threads.

Speed and compile time: one robot's control interval (:func:`_advance_dynamic`) is
compiled once and called by both the parallel and the serial kernel, and only what is in
use is compiled: each model has its own kernels (:data:`STEP_KERNELS`) and the flat floor
is ``grids = None`` (:func:`.terrain.robot_floor`), so a first step on the flat floor
compiles neither the kinematic model nor the field lookup. Nor the friction solve's rare
stages (:func:`.friction.solve_friction`, ``rare=None``): a robot whose control interval
needs one is put back and deferred, and :func:`finish_deferred` runs the interval again with
the whole solve, compiled on its first use (results are the whole solve's, bit for bit).
:func:`rollout` calls the per-step functions itself. :func:`dynamic_step` and :func:`kinematic_step` are inlined
into their callers by LLVM (``forceinline=True``), so that passing the named
:data:`Workspace` costs nothing at run time, and each is compiled once. Numba's own
IR-level inlining (``inline="always"``) copies the callee's IR into every caller, at a
cost that grows with the square of the callee's size, and each compiled caller links and
re-optimises the machine code of all its callees; so it is kept for the small
:func:`stack_workspace` (its stack reservations must be made in the caller's frame) and
for the friction solve's entry (:func:`.friction.solve_friction`, one caller), and the
fallback stages of the solve are ordinary calls. The kernels take the workspace from
their own stack (:mod:`.stack`) rather than the heap: the compiler can then prove the
scratch arrays distinct and keeps the step's values in registers, with bit-identical
results. :func:`make_workspace` (heap) is for calling the per-step functions directly.
``benchmarks/compile_times.py`` and
``benchmarks/bench_physics.py`` measure both (docs/performance.md).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from ..params import (
    MAX_SEGMENTS,
    P_A_MAX,
    P_GRAVITY,
    P_INERTIA,
    P_KIN_FRACTION,
    P_KIN_W_ANCHOR,
    P_KIN_W_FORMING,
    P_KIN_W_FREE,
    P_L_MAX,
    P_L_MIN,
    P_MASS,
    P_MAX_ITER,
    P_RADIUS,
    P_SMOOTHING,
    P_TOL,
    P_V_MAX,
    P_XI_N,
    P_XI_TN,
    P_XI_TP,
)
from .actuator import PLAN_TARGET, advance, set_targets, shape_at
from .friction import (
    CODE_UNKNOWN,
    STATUS_DEFERRED,
    STATUS_SMOOTHED,
    SolverScratch,
    solve_friction,
)
from .kinematics import head_frame_shape, inertia_and_shape_momentum, plate_angles
from .stack import stack_matrix, stack_plans, stack_vector
from .terrain import G_CELL, GEOM_SIZE, field_factor, field_fits, robot_floor

#: the two models (:data:`STEP_KERNELS`: the environments' kernels of each)
MODELS = ("dynamic", "kinematic")

BODY_SIZE = 6

#: Scratch and carried state of one robot's physics step, by name (n segments, N = n + 1
#: plates, K = 2N friction rows). Shape: ``s0, sd0`` (2n,) actuator lengths (m) and rates
#: (m/s) at t; ``s1, sd1`` the same at t + h; ``sm, sdm`` at mid-step (kinematic model);
#: ``cb, sb, bd`` (N,) cos, sin and rate (rad/s) of the plate angles beta at the step's end;
#: ``q, qd`` (N, 2) plate offsets (m) and their rates (m/s) in the head frame at the step's
#: end; ``cb0, sb0, q0`` the same at its start; ``momentum`` (3,) (valid flag, I (kg m^2),
#: k (kg m^2/s)) at its start, cached from the previous step; ``seg_weight`` (n,) the
#: kinematic model's segment weights; ``normal`` (3, 3) its normal matrix. The friction
#: problem (:mod:`.friction`): ``rows`` (K, 3) scaled rows A, ``speed0`` (K,) their speeds b
#: at z = 0 (m/s), ``hi, lo`` (K,) friction work per unit speed (J s/m), ``zstar, z`` (3,)
#: frictionless target and solution; ``code, lam`` (K,) the active set and multipliers,
#: carried from step to step (the warm start); ``solver`` the solver's own scratch
#: (:class:`.friction.SolverScratch`).
Workspace = namedtuple("Workspace", (
    "s0", "sd0", "s1", "sd1", "sm", "sdm", "cb", "sb", "bd", "q", "qd", "cb0", "sb0", "q0",
    "momentum", "seg_weight", "normal", "rows", "speed0", "hi", "lo", "zstar", "z", "code",
    "lam", "solver"))


@njit(cache=True, error_model="numpy")
def make_workspace(n: int) -> Workspace:
    """:data:`Workspace` of one robot with n segments on the heap: for calling
    :func:`dynamic_step` or :func:`kinematic_step` directly (the kernels use
    :func:`stack_workspace`, the same arrays on their stack)."""
    npl = n + 1
    K = 2 * npl
    return Workspace(
        np.empty(2 * n), np.empty(2 * n), np.empty(2 * n), np.empty(2 * n),
        np.empty(2 * n), np.empty(2 * n),
        np.empty(npl), np.empty(npl), np.empty(npl), np.empty((npl, 2)), np.empty((npl, 2)),
        np.empty(npl), np.empty(npl), np.empty((npl, 2)),
        np.zeros(3), np.empty(n), np.empty((3, 3)),
        np.empty((K, 3)), np.empty(K), np.empty(K), np.empty(K), np.empty(3), np.empty(3),
        np.full(K, CODE_UNKNOWN), np.zeros(K),
        SolverScratch(np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)),
                      np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3),
                      np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3),
                      np.empty(3), np.empty(3), np.empty(K), np.empty(K)),
    )


@njit(cache=True, error_model="numpy", inline="always")
def stack_workspace(n: int) -> Workspace:
    """:func:`make_workspace` on the calling kernel's stack (:mod:`.stack`): the same
    arrays, shapes and initial values. Inlined by Numba (its reservations must be made in
    the frame of the function that uses the arrays); n must be at most MAX_SEGMENTS
    (:func:`check_segments`). Provably distinct scratch arrays let the compiler keep the
    step's values in registers; the results are bit-identical to the heap workspace's."""
    npl = n + 1
    K = 2 * npl
    code = stack_vector((K,))
    lam = stack_vector((K,))
    for k in range(K):
        code[k] = CODE_UNKNOWN
        lam[k] = 0.0
    momentum = stack_vector((3,))
    for i in range(3):
        momentum[i] = 0.0
    return Workspace(
        stack_vector((2 * n,)), stack_vector((2 * n,)), stack_vector((2 * n,)),
        stack_vector((2 * n,)), stack_vector((2 * n,)), stack_vector((2 * n,)),
        stack_vector((npl,)), stack_vector((npl,)), stack_vector((npl,)),
        stack_matrix((npl, 2)), stack_matrix((npl, 2)),
        stack_vector((npl,)), stack_vector((npl,)), stack_matrix((npl, 2)),
        momentum, stack_vector((n,)), stack_matrix((3, 3)),
        stack_matrix((K, 3)), stack_vector((K,)), stack_vector((K,)), stack_vector((K,)),
        stack_vector((3,)), stack_vector((3,)), code, lam,
        SolverScratch(stack_matrix((3, 3)), stack_matrix((3, 3)), stack_matrix((3, 3)),
                      stack_vector((3,)), stack_vector((3,)), stack_vector((3,)),
                      stack_vector((3,)), stack_vector((3,)), stack_vector((3,)),
                      stack_vector((3,)), stack_vector((3,)), stack_vector((3,)),
                      stack_vector((3,)), stack_vector((3,)), stack_vector((3,)),
                      stack_vector((K,)), stack_vector((K,))),
    )


# a constant string: Numba raises only compile-time messages
_SEGMENTS_ERROR = (f"n_segments (from the plan's 2n rows) must be in [1, {MAX_SEGMENTS}] "
                   "(earthworm_gym.params.MAX_SEGMENTS, the kernels' stack room)")


_FLOOR_ERROR = ("floor arrays: grids (F, ny, nx), geoms (F, GEOM_SIZE) and field_of (B,) "
                "with every entry in [0, F), and each field's header within its grid "
                "(terrain.field_fits), expected (earthworm_gym.physics.terrain)")


@njit(cache=True, error_model="numpy")
def check_floor(grids, geoms, field_of, num_robots: int) -> None:
    """Refuse floor arrays whose shapes or field indices do not match (the kernels index
    them without bounds checks); ``grids`` None is the flat floor (nothing to check)."""
    if grids is None:
        return
    F = grids.shape[0]
    if geoms.shape[0] != F or geoms.shape[1] != GEOM_SIZE or field_of.shape[0] != num_robots:
        raise ValueError(_FLOOR_ERROR)
    for b in range(num_robots):
        if field_of[b] < 0 or field_of[b] >= F:
            raise ValueError(_FLOOR_ERROR)
    for f in range(F):
        if not field_fits(grids[f], geoms[f]):
            raise ValueError(_FLOOR_ERROR)


_STEPS_ERROR = ("physics steps: h (B,) > 0 s and n_sub (B,) >= 1, one per robot, expected "
                "(earthworm_gym.physics.dynamics.step_batch)")


@njit(cache=True, error_model="numpy")
def check_physics_steps(h, n_sub, num_robots: int) -> None:
    """Refuse per-robot physics steps of the wrong length or out of range (the kernels
    index them without bounds checks)."""
    if h.shape[0] != num_robots or n_sub.shape[0] != num_robots:
        raise ValueError(_STEPS_ERROR)
    for b in range(num_robots):
        if not h[b] > 0.0 or n_sub[b] < 1:
            raise ValueError(_STEPS_ERROR)


@njit(cache=True, error_model="numpy")
def check_segments(n: int) -> None:
    """Refuse robots with more segments than the kernels' stack workspace holds."""
    if n < 1 or n > MAX_SEGMENTS:
        raise ValueError(_SEGMENTS_ERROR)


@njit(cache=True, error_model="numpy", forceinline=True)
def dynamic_step(p, body, plan, h: float, ws, grid, geom, rare) -> tuple[float, int]:
    """One semi-implicit momentum step of length h (s) with implicit friction (docs/model.md,
    "Time integration"), on the floor ``grid, geom`` (:mod:`.terrain`): each plate's three
    friction coefficients times the field's factor at its centre at the start of the step
    (``None, None``: the flat floor, compiled without the lookup).

    ``ws``: the robot's :data:`Workspace`. Returns the friction energy dissipated in the
    step (J) and how the friction solve ended (:data:`.friction.STATUS_NAMES`; only
    ``STATUS_SMOOTHED`` is inexact). ``rare``: ``True`` for the whole friction solve;
    ``None`` compiles the step without the solve's rare stages (the kernels' fast path:
    :func:`.friction.solve_friction`), and a step that needs them returns
    ``STATUS_DEFERRED`` with ``body``, ``plan`` and ``ws`` part-way through it: the caller
    discards them.
    """
    s0, sd0, s1, sd1 = ws.s0, ws.sd0, ws.s1, ws.sd1
    cb, sb, bd, q, qd, cb0, sb0, q0 = ws.cb, ws.sb, ws.bd, ws.q, ws.qd, ws.cb0, ws.sb0, ws.q0
    A, bb, hi, lo, zstar, z = ws.rows, ws.speed0, ws.hi, ws.lo, ws.zstar, ws.z
    cache = ws.momentum
    m = p[P_MASS]
    r = p[P_RADIUS]
    J = p[P_INERTIA]
    amax = p[P_A_MAX]
    npl = cb.shape[0]
    M = npl * m
    # 1. actuators and shape at t (cached from the last step, whose end is this start,
    # bit for bit) and at t + h; angular momentum terms I and k at both
    if cache[0] != 1.0:
        shape_at(plan, 0.0, amax, s0, sd0)
        head_frame_shape(s0, sd0, r, cb0, sb0, bd, q0, qd)
        cache[1], cache[2] = inertia_and_shape_momentum(q0, qd, bd, m, J)
    I0 = cache[1]
    k0 = cache[2]
    shape_at(plan, h, amax, s1, sd1)
    head_frame_shape(s1, sd1, r, cb, sb, bd, q, qd)
    I1, k1 = inertia_and_shape_momentum(q, qd, bd, m, J)
    # 2. frictionless targets, in the mid-step head frame (the metric is rotation invariant)
    thm = body[2] + 0.5 * h * body[5]
    c = math.cos(thm)
    sn = math.sin(thm)
    sM = math.sqrt(M)
    sI = math.sqrt(I1)
    iM = 1.0 / sM
    iI = 1.0 / sI
    zstar[0] = sM * (c * body[3] + sn * body[4])
    zstar[1] = sM * (-sn * body[3] + c * body[4])
    zstar[2] = (I0 * body[5] + k0 - k1) * iI
    # 3. Sliding speeds over the step, affine in z: tangential row 2i, normal row 2i+1.
    # The rows use the mid-step geometry -- plate offsets (q(s) + q(s+)) / 2, directions
    # bisecting beta(s) and beta(s+), frame theta_1 + h w / 2 -- and the secant shape rate
    # (q(s+) - q(s)) / h, so a row's u = 0 means exactly that the plate's frame-relative
    # displacement over the step is zero, and the displacement it predicts matches the
    # exact c+ + R(theta+) q(s+) - c - R(theta) q(s) to second order. (The geometry at t
    # with the shape rate at t + h would be consistent only to first order and would let
    # an anchored plate creep whenever an actuator accelerates: positions would advance by
    # h v_c+ while the shape advances by its exact increment.) Momentum keeps the exact
    # rates: k(s, sdot) and k(s+, sdot+).
    W = h * m * p[P_GRAVITY]
    ih = 1.0 / h
    for i in range(npl):
        tx = cb0[i] + cb[i]
        ty = sb0[i] + sb[i]
        inv = 1.0 / math.sqrt(tx * tx + ty * ty)
        ci = tx * inv
        si = ty * inv
        qx = 0.5 * (q0[i, 0] + q[i, 0])
        qy = 0.5 * (q0[i, 1] + q[i, 1])
        qdx = (q[i, 0] - q0[i, 0]) * ih
        qdy = (q[i, 1] - q0[i, 1]) * ih
        kt = 2 * i
        A[kt, 0] = ci * iM
        A[kt, 1] = si * iM
        A[kt, 2] = (qx * si - qy * ci) * iI
        bb[kt] = ci * qdx + si * qdy
        hi[kt] = W * p[P_XI_TP]
        lo[kt] = W * p[P_XI_TN]
        kn = kt + 1
        A[kn, 0] = -si * iM
        A[kn, 1] = ci * iM
        A[kn, 2] = (qx * ci + qy * si) * iI
        bb[kn] = -si * qdx + ci * qdy
        hi[kn] = W * p[P_XI_N]
        lo[kn] = W * p[P_XI_N]
    if geom is not None and geom[G_CELL] > 0.0:  # on a friction field: plate i's bounds
        # times the factor at its centre at the start of the step (a field of ones leaves
        # them bit for bit; None, the flat floor, compiles without the lookup)
        c0 = math.cos(body[2])
        s0 = math.sin(body[2])
        for i in range(npl):
            f = field_factor(grid, geom, body[0] + c0 * q0[i, 0] - s0 * q0[i, 1],
                             body[1] + s0 * q0[i, 0] + c0 * q0[i, 1])
            hi[2 * i] *= f
            lo[2 * i] *= f
            hi[2 * i + 1] *= f
            lo[2 * i + 1] *= f
    # the end of this step is the start of the next
    cache[0] = 1.0
    cache[1] = I1
    cache[2] = k1
    for i in range(npl):
        cb0[i] = cb[i]
        sb0[i] = sb[i]
        q0[i, 0] = q[i, 0]
        q0[i, 1] = q[i, 1]
    # 4. the convex friction step
    status = solve_friction(A, bb, hi, lo, zstar, p[P_SMOOTHING], int(p[P_MAX_ITER]), p[P_TOL],
                            z, ws.code, ws.lam, ws.solver, rare)
    if status == STATUS_DEFERRED:
        return 0.0, status
    diss = 0.0
    for k in range(A.shape[0]):
        u = A[k, 0] * z[0] + A[k, 1] * z[1] + A[k, 2] * z[2] + bb[k]
        diss += hi[k] * u if u > 0.0 else -lo[k] * u
    # 5. positions
    vbx = z[0] * iM
    vby = z[1] * iM
    w = z[2] * iI
    vx = c * vbx - sn * vby
    vy = sn * vbx + c * vby
    body[0] += h * vx
    body[1] += h * vy
    body[2] += h * w
    body[3] = vx
    body[4] = vy
    body[5] = w
    advance(plan, h)
    return diss, status


@njit(cache=True, error_model="numpy")
def _solve3(N, rhs, out) -> None:
    """out = N^-1 rhs for a symmetric positive definite 3x3 (Cramer's rule)."""
    a, b, c = N[0, 0], N[0, 1], N[0, 2]
    d, e, f = N[1, 1], N[1, 2], N[2, 2]
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    det = a * c00 + b * c01 + c * c02
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    out[0] = (c00 * rhs[0] + c01 * rhs[1] + c02 * rhs[2]) / det
    out[1] = (c01 * rhs[0] + c11 * rhs[1] + c12 * rhs[2]) / det
    out[2] = (c02 * rhs[0] + c12 * rhs[1] + c22 * rhs[2]) / det


@njit(cache=True, error_model="numpy", forceinline=True)
def kinematic_step(p, body, plan, h: float, ws) -> float:
    """One midpoint step of the kinematic model (docs/model.md, "Kinematic model").

    The rigid velocity minimises the weighted squared speeds of the plates'
    actuator attachment points; the weights mark anchors.
    Returns the friction energy the plates' sliding would dissipate (J), for the
    cost of transport: the kinematic model itself has no forces. ``ws``: the robot's
    :data:`Workspace`.
    """
    sm, sdm, cb, sb, bd, q, qd = ws.sm, ws.sdm, ws.cb, ws.sb, ws.bd, ws.q, ws.qd
    zstar, z = ws.zstar, ws.z
    m = p[P_MASS]
    r = p[P_RADIUS]
    lmin = p[P_L_MIN]
    thresh = lmin + p[P_KIN_FRACTION] * (p[P_L_MAX] - lmin)
    npl = cb.shape[0]
    n = npl - 1
    shape_at(plan, 0.5 * h, p[P_A_MAX], sm, sdm)
    head_frame_shape(sm, sdm, r, cb, sb, bd, q, qd)
    seg_w = ws.seg_weight
    for j in range(n):
        commanded = plan[2 * j, PLAN_TARGET] <= thresh and plan[2 * j + 1, PLAN_TARGET] <= thresh
        contracted = sm[2 * j] <= thresh and sm[2 * j + 1] <= thresh
        if commanded and contracted:
            seg_w[j] = p[P_KIN_W_ANCHOR]
        elif commanded:
            seg_w[j] = p[P_KIN_W_FORMING]
        else:
            seg_w[j] = p[P_KIN_W_FREE]
    N = ws.normal
    for i in range(3):
        zstar[i] = 0.0
        for j in range(3):
            N[i, j] = 0.0
    for i in range(npl):
        wt = seg_w[0] if i == 0 else (seg_w[n - 1] if i == n else max(seg_w[i - 1], seg_w[i]))
        ex = cb[i]
        ey = sb[i]
        for sgn in (1.0, -1.0):  # left and right attachment points
            px = q[i, 0] - sgn * r * ey
            py = q[i, 1] + sgn * r * ex
            pdx = qd[i, 0] - sgn * r * bd[i] * ex
            pdy = qd[i, 1] - sgn * r * bd[i] * ey
            # point velocity = (Vx - w py + pdx, Vy + w px + pdy)
            N[0, 0] += wt
            N[1, 1] += wt
            N[0, 2] -= wt * py
            N[1, 2] += wt * px
            N[2, 2] += wt * (px * px + py * py)
            zstar[0] -= wt * pdx
            zstar[1] -= wt * pdy
            zstar[2] -= wt * (-py * pdx + px * pdy)
    N[2, 0] = N[0, 2]
    N[2, 1] = N[1, 2]
    N[1, 0] = 0.0
    _solve3(N, zstar, z)
    w = z[2]
    thm = body[2] + 0.5 * h * w
    c = math.cos(thm)
    sn = math.sin(thm)
    vx = c * z[0] - sn * z[1]
    vy = sn * z[0] + c * z[1]
    diss = 0.0
    mgh = m * p[P_GRAVITY] * h
    for i in range(npl):
        ex = cb[i]
        ey = sb[i]
        ux = z[0] - w * q[i, 1] + qd[i, 0]
        uy = z[1] + w * q[i, 0] + qd[i, 1]
        ut = ex * ux + ey * uy
        un = -ey * ux + ex * uy
        diss += mgh * ((p[P_XI_TP] * ut if ut > 0.0 else -p[P_XI_TN] * ut) + p[P_XI_N] * abs(un))
    body[0] += h * vx
    body[1] += h * vy
    body[2] += h * w
    body[3] = vx
    body[4] = vy
    body[5] = w
    advance(plan, h)
    return diss


def make_contact_state(batch: int, n: int) -> np.ndarray:
    """Friction solver state of ``batch`` robots with ``n`` segments, as after a reset.

    Row layout ``(code_k..., lam_k...)`` over the K = 2 (n + 1) friction rows: the active
    set and multipliers of the last step, which warm-start the next one
    (:mod:`.friction`). ``CODE_UNKNOWN`` means none (a robot just placed at rest).
    """
    K = 2 * (n + 1)
    out = np.zeros((batch, 2 * K))
    out[:, :K] = CODE_UNKNOWN
    return out


@njit(cache=True, parallel=True, error_model="numpy")
def step_batch(phys, body, plan, targets, speed, h, n_sub, dissipation, smoothed_steps, contact,
               s, sdot, beta, plate_xy, head, grids, geoms, field_of, deferred) -> int:
    """Advance B robots by one control interval on the dynamic model: robot b by
    ``n_sub[b]`` physics steps of ``h[b]`` s (one step for all, or each robot its own: the
    physics step randomised). :func:`step_batch_kinematic` is the kinematic model's
    (:data:`STEP_KERNELS`).

    Parameters
    ----------
    phys : (B, N_PARAMS) packed parameters, one row per robot (domain randomisation).
    h : (B,) float64 physics step of each robot (s). n_sub : (B,) int64 its steps per
        control interval (``h[b] * n_sub[b]`` the control period).
    body : (B, 6) in/out robot states. plan : (B, 2n, 12) in/out actuator plans.
    targets : (B, 2n) actuator targets (m) held over the interval.
    speed : (B, 2n) each actuator's speed limit as a fraction of the row's v_max (1: sound).
    dissipation : (B,) out: friction energy of the interval (J).
    smoothed_steps : (B,) out: steps whose friction solve ended on an inexact solution,
        its last resort (a diagnostic: no known drive gets there,
        benchmarks/friction_fallbacks.py).
    contact : (B, 2K) in/out friction solver state (:func:`make_contact_state`). Carrying
        it from one call to the next keeps the warm start across control intervals: the
        trajectory is then bit-identical to one :func:`rollout` over the same targets,
        and the first step of an interval does not pay for a cold solve.
    s, sdot, beta, plate_xy, head : out: the observables at the end of the interval, as
        :func:`observe_batch` writes them (computed in the same call, which saves the
        environments a second parallel kernel call per control step).
    grids, geoms, field_of : the floors (:mod:`.terrain`): robot b on field
        ``field_of[b]`` of the stack ``grids`` (F, ny, nx), ``geoms`` (F, GEOM_SIZE);
        ``grids = geoms = None`` for the flat floor everywhere (compiled without the
        field lookup; ``terrain.flat_floor()``'s arrays give the same numbers).
    deferred : (B,) int64 out: 1 for a robot whose interval met a step that needs the
        friction solve's rare stages (a few steps in a million), which this kernel is
        compiled without: that robot is left as it was before the call (its outputs
        unwritten), for :func:`finish_deferred` to run the interval with the whole solve.
        0 for the others.

    Returns the number of deferred robots: call ``finish_deferred`` with the same
    arguments when it is not 0 (the results are then those of the whole solve, bit for
    bit, whichever robots deferred).
    """
    check_segments(plan.shape[1] // 2)
    check_floor(grids, geoms, field_of, body.shape[0])
    check_physics_steps(h, n_sub, body.shape[0])
    for bi in prange(body.shape[0]):
        # the index as int64 (prange's is unsigned): step_serial's signature, one compile
        deferred[bi] = _advance_dynamic(np.int64(bi), phys, body, plan, targets, speed, h,
                                        n_sub, dissipation, smoothed_steps, contact, s,
                                        sdot, beta, plate_xy, head, grids, geoms, field_of,
                                        None)
    count = 0
    for bi in range(body.shape[0]):
        count += deferred[bi]
    return count


@njit(cache=True, error_model="numpy")
def step_serial(phys, body, plan, targets, speed, h, n_sub, dissipation, smoothed_steps,
                contact, s, sdot, beta, plate_xy, head, grids, geoms, field_of,
                deferred) -> int:
    """:func:`step_batch` on the calling thread, robot after robot: the same arguments and
    bit-identical results, without the parallel launch. For one robot (the single
    environment) it saves the launch and the thread-mask calls around it
    (``benchmarks/bench_single_step.py`` measures the single environment's step)."""
    check_segments(plan.shape[1] // 2)
    check_floor(grids, geoms, field_of, body.shape[0])
    check_physics_steps(h, n_sub, body.shape[0])
    count = 0
    for bi in range(body.shape[0]):
        d = _advance_dynamic(bi, phys, body, plan, targets, speed, h, n_sub, dissipation,
                             smoothed_steps, contact, s, sdot, beta, plate_xy, head, grids,
                             geoms, field_of, None)
        deferred[bi] = d
        count += d
    return count


@njit(cache=True, error_model="numpy")
def finish_deferred(phys, body, plan, targets, speed, h, n_sub, dissipation, smoothed_steps,
                    contact, s, sdot, beta, plate_xy, head, grids, geoms, field_of,
                    deferred) -> None:
    """The control interval of every robot with ``deferred[b] = 1`` (the robots a call of
    :func:`step_batch` or :func:`step_serial` with these arguments left as they were),
    with the whole friction solve; resets ``deferred``. Compiled on its first use only:
    few runs ever need it (a one-time wait of some seconds, then cached)."""
    for bi in range(body.shape[0]):
        if deferred[bi] != 0:
            _advance_dynamic(bi, phys, body, plan, targets, speed, h, n_sub, dissipation,
                             smoothed_steps, contact, s, sdot, beta, plate_xy, head, grids,
                             geoms, field_of, True)
            deferred[bi] = 0


@njit(cache=True, error_model="numpy")
def _advance_dynamic(bi: int, phys, body, plan, targets, speed, h, n_sub, dissipation,
                     smoothed_steps, contact, s, sdot, beta, plate_xy, head, grids, geoms,
                     field_of, rare) -> int:
    """Robot ``bi`` of :func:`step_batch`: one control interval, then its observables.
    Compiled once for both :func:`step_batch` and :func:`step_serial` (one call per robot
    and control interval; the physics steps are inlined into it by LLVM) with
    ``rare=None``, and once with ``rare=True`` for :func:`finish_deferred`.

    ``rare=None``: the friction solve without its rare stages. A step that needs them
    (``STATUS_DEFERRED``) puts the robot back as it was at the start of the interval
    (``body``, ``plan``; ``contact`` and the outputs are written only at the end) and
    returns 1; else 0."""
    if rare is None:  # the start of the interval, to go back to (150 floats, on the stack)
        body_start = stack_vector((BODY_SIZE,))
        plan_start = stack_plans((plan.shape[1], plan.shape[2]))
        for i in range(BODY_SIZE):
            body_start[i] = body[bi, i]
        for j in range(plan.shape[1]):
            for c in range(plan.shape[2]):
                plan_start[j, c] = plan[bi, j, c]
    ws = stack_workspace(plan.shape[1] // 2)
    code = ws.code
    lam = ws.lam
    K = code.shape[0]
    for k in range(K):
        code[k] = contact[bi, k]
        lam[k] = contact[bi, K + k]
    set_targets(plan[bi], targets[bi], phys[bi, P_V_MAX], phys[bi, P_A_MAX], speed[bi])
    e = 0.0
    bad = 0
    grid, geom = robot_floor(grids, geoms, field_of, bi)
    p = phys[bi]
    body_b = body[bi]
    plan_b = plan[bi]
    h_b = h[bi]
    for _ in range(n_sub[bi]):
        de, status = dynamic_step(p, body_b, plan_b, h_b, ws, grid, geom, rare)
        if status == STATUS_DEFERRED:
            if rare is None:  # (always: only the fast path defers)
                for i in range(BODY_SIZE):
                    body[bi, i] = body_start[i]
                for j in range(plan.shape[1]):
                    for c in range(plan.shape[2]):
                        plan[bi, j, c] = plan_start[j, c]
            return 1
        e += de
        if status == STATUS_SMOOTHED:
            bad += 1
    for k in range(K):
        contact[bi, k] = code[k]
        contact[bi, K + k] = lam[k]
    dissipation[bi] = e
    smoothed_steps[bi] = bad
    _observe_robot(phys[bi], body[bi], plan[bi], s[bi], sdot[bi], beta[bi], plate_xy[bi],
                   head[bi])
    return 0


@njit(cache=True, error_model="numpy")
def _advance_kinematic(bi: int, phys, body, plan, targets, speed, h, n_sub, dissipation,
                       smoothed_steps, s, sdot, beta, plate_xy, head) -> None:
    """:func:`_advance_dynamic` on the kinematic model: no friction forces, so no solver
    state and no floor."""
    ws = stack_workspace(plan.shape[1] // 2)
    set_targets(plan[bi], targets[bi], phys[bi, P_V_MAX], phys[bi, P_A_MAX], speed[bi])
    e = 0.0
    p = phys[bi]
    body_b = body[bi]
    plan_b = plan[bi]
    h_b = h[bi]
    for _ in range(n_sub[bi]):
        e += kinematic_step(p, body_b, plan_b, h_b, ws)
    dissipation[bi] = e
    smoothed_steps[bi] = 0
    _observe_robot(phys[bi], body[bi], plan[bi], s[bi], sdot[bi], beta[bi], plate_xy[bi],
                   head[bi])


@njit(cache=True, parallel=True, error_model="numpy")
def step_batch_kinematic(phys, body, plan, targets, speed, h, n_sub, dissipation,
                         smoothed_steps, contact, s, sdot, beta, plate_xy, head, grids, geoms,
                         field_of, deferred) -> int:
    """:func:`step_batch` on the kinematic model, with the same arguments: no friction
    forces, so ``contact`` and the floor are not read, ``smoothed_steps`` is 0 and no robot
    is deferred (``deferred`` 0, returns 0). A kernel of its own, so that the dynamic
    kernels hold none of its code and a first dynamic step does not wait for it
    (``benchmarks/compile_times.py``)."""
    check_segments(plan.shape[1] // 2)
    check_physics_steps(h, n_sub, body.shape[0])
    for bi in prange(body.shape[0]):
        _advance_kinematic(np.int64(bi), phys, body, plan, targets, speed, h, n_sub,
                           dissipation, smoothed_steps, s, sdot, beta, plate_xy, head)
        deferred[bi] = 0
    return 0


@njit(cache=True, error_model="numpy")
def step_serial_kinematic(phys, body, plan, targets, speed, h, n_sub, dissipation,
                          smoothed_steps, contact, s, sdot, beta, plate_xy, head, grids,
                          geoms, field_of, deferred) -> int:
    """:func:`step_batch_kinematic` on the calling thread (as :func:`step_serial`)."""
    check_segments(plan.shape[1] // 2)
    check_physics_steps(h, n_sub, body.shape[0])
    for bi in range(body.shape[0]):
        _advance_kinematic(bi, phys, body, plan, targets, speed, h, n_sub, dissipation,
                           smoothed_steps, s, sdot, beta, plate_xy, head)
        deferred[bi] = 0
    return 0


#: the kernels by model, parallel and serial: ``STEP_KERNELS[model][serial]``, with one
#: argument list (a kernel compiles only its model's code). When a call returns a count
#: of deferred robots (only the dynamic model's can), :func:`finish_deferred` with the
#: same arguments completes them.
STEP_KERNELS = {"dynamic": (step_batch, step_serial),
                "kinematic": (step_batch_kinematic, step_serial_kinematic)}


@njit(cache=True, error_model="numpy")
def rollout(p, body, plan, targets, h: float, n_sub: int, record_every: int,
            rec_body, rec_s, rec_sd, rec_diss, grid, geom, endings, rare) -> bool:
    """Run one robot on the dynamic model through ``targets`` (T, 2n) on the floor
    ``grid, geom`` (:mod:`.terrain`; ``None, None`` for the flat floor), recording every
    ``record_every`` steps (:func:`rollout_kinematic` is the kinematic model's).

    Records (including the initial state) go to rec_body (K, 6), rec_s and rec_sd (K, 2n)
    actuator lengths (m) and rates (m/s), and rec_diss (K,) cumulative dissipation (J).
    ``endings`` (len(STATUS_NAMES),) int64 out: the steps per friction-solve ending
    (:data:`.friction.STATUS_NAMES`).

    ``rare``: ``True`` for the whole friction solve. ``None`` compiles the rollout without
    the solve's rare stages (:func:`dynamic_step`): at a step that needs them it stops and
    returns True, its state and records part-way, and the caller runs it again from the
    start with ``rare=True`` (``earthworm_gym.simulate`` does). Else returns False.
    """
    n = plan.shape[0] // 2
    check_segments(n)
    ws = stack_workspace(n)
    speed = np.ones(2 * n)  # sound actuators
    s = np.empty(2 * n)
    sd = np.empty(2 * n)
    vmax = p[P_V_MAX]
    amax = p[P_A_MAX]
    # record indices as int64 throughout (a constant would compile its own literal copy)
    _record(plan, amax, body, 0.0, s, sd, rec_body, rec_s, rec_sd, rec_diss, np.int64(0))
    kk = np.int64(1)
    step = 0
    e = 0.0
    endings[:] = 0
    for t in range(targets.shape[0]):
        set_targets(plan, targets[t], vmax, amax, speed)
        for _ in range(n_sub):
            de, status = dynamic_step(p, body, plan, h, ws, grid, geom, rare)
            if status == STATUS_DEFERRED:
                return True
            e += de
            endings[status] += 1
            step += 1
            if step % record_every == 0:
                _record(plan, amax, body, e, s, sd, rec_body, rec_s, rec_sd, rec_diss, kk)
                kk += 1


@njit(cache=True, error_model="numpy")
def rollout_kinematic(p, body, plan, targets, h: float, n_sub: int, record_every: int,
                      rec_body, rec_s, rec_sd, rec_diss) -> None:
    """:func:`rollout` on the kinematic model (no friction forces: no floor, no solve),
    a kernel of its own so that neither model compiles the other's code."""
    n = plan.shape[0] // 2
    check_segments(n)
    ws = stack_workspace(n)
    speed = np.ones(2 * n)  # sound actuators
    s = np.empty(2 * n)
    sd = np.empty(2 * n)
    vmax = p[P_V_MAX]
    amax = p[P_A_MAX]
    # record indices as int64 throughout (a constant would compile its own literal copy)
    _record(plan, amax, body, 0.0, s, sd, rec_body, rec_s, rec_sd, rec_diss, np.int64(0))
    kk = np.int64(1)
    step = 0
    e = 0.0
    for t in range(targets.shape[0]):
        set_targets(plan, targets[t], vmax, amax, speed)
        for _ in range(n_sub):
            e += kinematic_step(p, body, plan, h, ws)
            step += 1
            if step % record_every == 0:
                _record(plan, amax, body, e, s, sd, rec_body, rec_s, rec_sd, rec_diss, kk)
                kk += 1


@njit(cache=True, error_model="numpy")
def _record(plan, amax: float, body, e: float, s, sd, rec_body, rec_s, rec_sd, rec_diss,
            k: int) -> None:
    """Record k of a rollout: the body state, the actuator lengths and rates (into the
    scratch ``s, sd`` (2n,) first) and the cumulative dissipation ``e`` (J). Copied element
    by element: a slice assignment would compile Numba's shape-mismatch error path (string
    formatting, about 2 s of a first ``simulate()``)."""
    shape_at(plan, 0.0, amax, s, sd)
    for i in range(body.shape[0]):
        rec_body[k, i] = body[i]
    for i in range(s.shape[0]):
        rec_s[k, i] = s[i]
        rec_sd[k, i] = sd[i]
    rec_diss[k] = e


# --------------------------------------------------------------------------- validation
@njit(cache=True, error_model="numpy")
def _explicit_rhs(p, plan, dt: float, y, eps: float, ws, dy) -> None:
    """Right-hand side of the smoothed-friction ODE in (c, theta_1, v_c, L, E)."""
    s0, sd0, cb, sb, bd, q, qd = ws.s0, ws.sd0, ws.cb, ws.sb, ws.bd, ws.q, ws.qd
    m = p[P_MASS]
    g = p[P_GRAVITY]
    npl = cb.shape[0]
    shape_at(plan, dt, p[P_A_MAX], s0, sd0)
    head_frame_shape(s0, sd0, p[P_RADIUS], cb, sb, bd, q, qd)
    inertia, k = inertia_and_shape_momentum(q, qd, bd, m, p[P_INERTIA])
    w = (y[5] - k) / inertia
    c = math.cos(y[2])
    sn = math.sin(y[2])
    vbx = c * y[3] + sn * y[4]
    vby = -sn * y[3] + c * y[4]
    fx = 0.0
    fy = 0.0
    torque = 0.0
    power = 0.0
    for i in range(npl):
        ex = cb[i]
        ey = sb[i]
        ux = vbx - w * q[i, 1] + qd[i, 0]
        uy = vby + w * q[i, 0] + qd[i, 1]
        ut = ex * ux + ey * uy
        un = -ey * ux + ex * uy
        xit = p[P_XI_TP] if ut > 0.0 else p[P_XI_TN]
        ft = -m * g * xit * math.tanh(ut / eps)
        fn = -m * g * p[P_XI_N] * math.tanh(un / eps)
        fbx = ft * ex - fn * ey
        fby = ft * ey + fn * ex
        fx += fbx
        fy += fby
        torque += q[i, 0] * fby - q[i, 1] * fbx
        power += ft * ut + fn * un
    M = npl * m
    dy[0] = y[3]
    dy[1] = y[4]
    dy[2] = w
    dy[3] = (c * fx - sn * fy) / M
    dy[4] = (sn * fx + c * fy) / M
    dy[5] = torque
    dy[6] = -power


@njit(cache=True, error_model="numpy")
def explicit_rollout(p, y, plan, targets, h: float, n_sub: int, eps: float, record_every: int,
                     rec_y) -> None:
    """Validation integrator: classical RK4 on (c, theta_1, v_c, L, E), friction sign
    smoothed as tanh(u / eps). ``y`` (7,) is updated in place; records go to rec_y (K, 7).

    It creeps at speeds of order eps and needs h well below eps / (g xi_max); use it
    only to cross-check :func:`dynamic_step`.
    """
    n = plan.shape[0] // 2
    check_segments(n)
    ws = stack_workspace(n)
    speed = np.ones(2 * n)  # sound actuators
    k1 = np.empty(7)
    k2 = np.empty(7)
    k3 = np.empty(7)
    k4 = np.empty(7)
    yt = np.empty(7)
    rec_y[0] = y
    kk = 1
    step = 0
    for t in range(targets.shape[0]):
        set_targets(plan, targets[t], p[P_V_MAX], p[P_A_MAX], speed)
        for _ in range(n_sub):
            _explicit_rhs(p, plan, 0.0, y, eps, ws, k1)
            for i in range(7):
                yt[i] = y[i] + 0.5 * h * k1[i]
            _explicit_rhs(p, plan, 0.5 * h, yt, eps, ws, k2)
            for i in range(7):
                yt[i] = y[i] + 0.5 * h * k2[i]
            _explicit_rhs(p, plan, 0.5 * h, yt, eps, ws, k3)
            for i in range(7):
                yt[i] = y[i] + h * k3[i]
            _explicit_rhs(p, plan, h, yt, eps, ws, k4)
            for i in range(7):
                y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            advance(plan, h)
            step += 1
            if step % record_every == 0:
                rec_y[kk] = y
                kk += 1


@njit(cache=True, error_model="numpy")
def records_to_plates(p, rec_body, rec_s, plate_xy, plate_heading) -> None:
    """Plate centres (K, N, 2) and headings (K, N) from recorded states and shapes."""
    n = rec_s.shape[1] // 2
    npl = n + 1
    cb = np.empty(npl)
    sb = np.empty(npl)
    bd = np.empty(npl)
    beta = np.empty(npl)
    q = np.empty((npl, 2))
    qd = np.empty((npl, 2))
    zero = np.zeros(2 * n)
    for kk in range(rec_body.shape[0]):
        head_frame_shape(rec_s[kk], zero, p[P_RADIUS], cb, sb, bd, q, qd)
        plate_angles(rec_s[kk], p[P_RADIUS], beta)
        th = rec_body[kk, 2]
        c = math.cos(th)
        sn = math.sin(th)
        for i in range(npl):
            plate_xy[kk, i, 0] = rec_body[kk, 0] + c * q[i, 0] - sn * q[i, 1]
            plate_xy[kk, i, 1] = rec_body[kk, 1] + sn * q[i, 0] + c * q[i, 1]
            plate_heading[kk, i] = th + beta[i]


@njit(cache=True, error_model="numpy")
def _observe_robot(p, body, plan, s, sdot, beta, plate_xy, head) -> None:
    """:func:`observe_batch` for one robot (rows of its arrays)."""
    npl = plan.shape[0] // 2 + 1
    cb = stack_vector((npl,))
    sb = stack_vector((npl,))
    bd = stack_vector((npl,))
    q = stack_matrix((npl, 2))
    qd = stack_matrix((npl, 2))
    shape_at(plan, 0.0, p[P_A_MAX], s, sdot)
    head_frame_shape(s, sdot, p[P_RADIUS], cb, sb, bd, q, qd)
    plate_angles(s, p[P_RADIUS], beta)
    th = body[2]
    c = math.cos(th)
    sn = math.sin(th)
    for i in range(npl):
        plate_xy[i, 0] = body[0] + c * q[i, 0] - sn * q[i, 1]
        plate_xy[i, 1] = body[1] + sn * q[i, 0] + c * q[i, 1]
    w = body[5]
    # head velocity in the head frame: R^T v_c + w q_1^perp + q_dot_1
    head[0] = plate_xy[0, 0]
    head[1] = plate_xy[0, 1]
    head[2] = th
    head[3] = c * body[3] + sn * body[4] - w * q[0, 1] + qd[0, 0]
    head[4] = -sn * body[3] + c * body[4] + w * q[0, 0] + qd[0, 1]
    head[5] = w + bd[0]


@njit(cache=True, error_model="numpy")
def observe_batch(phys, body, plan, s, sdot, beta, plate_xy, head) -> None:
    """Observable kinematics of B robots at the plans' current instant.

    Writes s, sdot (B, 2n) actuator lengths (m) and rates (m/s); beta (B, N) plate
    heading offsets from the head (rad); plate_xy (B, N, 2) world plate centres (m);
    head (B, 6): head x, y (m), heading (rad), and the head plate's velocity in its
    own frame: forward, lateral (m/s) and yaw rate (rad/s).

    On the calling thread, robot after robot: the environments call it only at resets
    (the step kernels write the same observables), where a robot costs about a
    microsecond, less than a parallel launch, and a kernel fewer to compile.
    """
    check_segments(plan.shape[1] // 2)
    for bi in range(body.shape[0]):
        _observe_robot(phys[bi], body[bi], plan[bi], s[bi], sdot[bi], beta[bi], plate_xy[bi],
                       head[bi])
