"""Exact implicit Coulomb friction for one momentum step (docs/model.md, "Friction and its
solve").

In scaled velocities ``z = (sqrt(M) V, sqrt(I) w)`` each step solves

    minimise  F(z) = 1/2 |z - z*|^2 + sum_k D_k(A_k . z + b_k)

with one row k per plate and direction (tangential, normal): ``u_k = A_k . z + b_k``
is the plate's sliding speed (m/s) along that direction at the end of the step,
and ``D_k(u) = hi_k max(u, 0) + lo_k max(-u, 0)`` with hi_k, lo_k = h m g xi (J s/m
times m/s = J: the friction work of the step). The optimality condition of F is the
Coulomb law with its set-valued static branch, so sticking plates stick exactly.

Method. Every candidate is an *active set* (each row sticks, u = 0, or slides at its
Coulomb bound) solved exactly and accepted only if it passes the KKT conditions of the
unsmoothed problem (sliding rows keep their sign, the multipliers of the sticking rows
stay within their Coulomb bounds). Sticking sets are often rank-deficient (a straight
robot has identical tangential rows); the projection uses a rank-revealing eigen
decomposition, and speeds are compared at rounding level of the problem's own scale.
One to three independent sticking rows (the common case of a bent body) skip the eigen
decomposition: their multipliers are unique and come from the small Gram system.
1. Warm start: the previous step's active set, repaired one violation at a time (a
   primal active-set method); time stepping mostly keeps its active set, so most steps
   end here, with no iteration.
2. Otherwise: semismooth Newton on the Huber-smoothed D
   (smoothing speed ``eps``) with an exact line search (along a line the derivative of
   the smoothed F is monotone and piecewise linear: safeguarded Newton on it lands on
   the root; Armijo backtracking stalls on such functions), then an active-set polish
   from the rows inside the smoothing zone (and a zone ten times wider).
3. Near rest, where the true sliding speeds lie below eps (a robot holding its posture
   while its targets drift): the same Newton and polish with a smoothing
   ``FINE_SMOOTHING`` times finer, from the first smoothed minimiser.
4. Rarely (nearly parallel rows, where the smoothed minimiser differs from the exact
   one by far more than eps): projected Gauss-Seidel on the dual, whose multipliers
   give the active set.
5. Last: the polish of the finer minimiser, and of minimisers at two smoothings finer
   again, each followed by the warm start's repairs (rows sliding slower than even the
   finer smoothing speed, 1e-12 m/s in held postures, make the polish stick one row too
   many).
Stages 4 and 5 and the last resort are compiled apart (:func:`_rare_stages`): the kernels'
fast path runs stages 1 to 3 only and defers the few steps that need more to a kernel with
the whole solve (:func:`earthworm_gym.physics.dynamics.finish_deferred`).
If no candidate passes, the last Gauss-Seidel iterate is returned (close to the exact
solution, but not on it) and the status says so; tests assert that this does not happen
in the presets, in held postures nor under random actions
(``benchmarks/friction_fallbacks.py`` and ``benchmarks/vector_bound.py --statuses``
count the endings).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from ..params import MAX_SEGMENTS
from .noinline import out_of_line

#: How :func:`solve_friction` ended, one name per stage. Every status but
#: ``STATUS_SMOOTHED`` is an exact solution (its active set passed the KKT check).
STATUS_WARM = 0  # the previous step's active set, repaired
STATUS_POLISH = 1  # polish of the smoothed minimiser: rows inside the smoothing zone stick
STATUS_POLISH_WIDE = 2  # the same with a zone ten times wider
STATUS_FINE = 3  # polish of the minimiser at the finer smoothing (near rest)
STATUS_DUAL = 4  # the active set of projected Gauss-Seidel on the dual
STATUS_REPAIRED = 5  # a polish at the finer smoothings, repaired one violation at a time
STATUS_SMOOTHED = 6  # inexact: no candidate passed; the last Gauss-Seidel iterate
STATUS_NAMES = ("warm", "polish", "polish_wide", "fine", "dual", "repaired", "smoothed")
#: Not an ending: a solve called with ``rare=None`` (the kernels' fast path, compiled
#: without stages 4-6, which few steps in a million reach) stops where they would begin;
#: the kernel then runs the robot's control interval again with the whole solve
#: (:func:`earthworm_gym.physics.dynamics.finish_deferred`). Never counted.
STATUS_DEFERRED = len(STATUS_NAMES)

#: The solver's scratch, by name (each (3,) unless said): ``gram`` (3, 3) the sticking
#: rows' Gram matrix A_S^T A_S, ``vecs`` (3, 3) its eigenvectors, ``hessian`` (3, 3)
#: Newton's; the active-set check's ``zf`` (z* minus the sliding pushes), ``ab``
#: (A_S^T b_S), ``w`` (multiplier correction), ``vals`` (eigenvalues, or the direct
#: multipliers), ``rho``, ``fix`` (row, code, multiplier of the proposed repair); Newton's
#: ``grad``, ``step`` and ``trial``; the candidates ``z_smooth`` (smoothed minimiser),
#: ``z_fine`` (at the finer smoothing) and ``z_dual`` (the Gauss-Seidel iterate); per row
#: (K,) or longer, Newton's ``row_speed`` (u_k at its iterate, m/s) and ``row_slope``
#: (A_k . d along its direction).
SolverScratch = namedtuple("SolverScratch", (
    "gram", "vecs", "hessian", "zf", "ab", "w", "vals", "rho", "fix", "grad", "step", "trial",
    "z_smooth", "z_fine", "z_dual", "row_speed", "row_slope"))


def make_solver_scratch(rows: int = 2 * (MAX_SEGMENTS + 1)) -> SolverScratch:
    """A :data:`SolverScratch` of heap arrays for problems of up to ``rows`` friction rows
    (default: the most the kernels allow), for calling the solver from Python."""
    return SolverScratch(*(np.empty((3, 3)) for _ in range(3)),
                         *(np.empty(3) for _ in range(len(SolverScratch._fields) - 5)),
                         np.empty(rows), np.empty(rows))


@njit(cache=True, error_model="numpy")
def _dpsi(u: float, hi: float, lo: float, eps: float) -> float:
    """Derivative of the Huber-smoothed D at speed u (J s/m)."""
    if u >= 0.0:
        return hi if u >= eps else hi * u / eps
    return -lo if u <= -eps else lo * u / eps


@njit(cache=True, error_model="numpy")
def _ddpsi(u: float, hi: float, lo: float, eps: float) -> float:
    if u >= 0.0:
        return hi / eps if u < eps else 0.0
    return lo / eps if u > -eps else 0.0


@njit(cache=True, error_model="numpy")
def _line_slope(alpha: float, z, d, zstar, speed, slope, hi, lo, eps) -> float:
    """d/dalpha of the smoothed F at z + alpha d; ``speed[k]`` = A_k . z + b_k and
    ``slope[k]`` = A_k . d (computed once per line search)."""
    val = 0.0
    for j in range(3):
        val += d[j] * (z[j] + alpha * d[j] - zstar[j])
    for k in range(hi.shape[0]):
        c = slope[k]
        if c != 0.0:
            u = speed[k] + alpha * c
            val += c * _dpsi(u, hi[k], lo[k], eps)
    return val


@njit(cache=True, error_model="numpy")
def _line_curvature(alpha: float, d, speed, slope, hi, lo, eps) -> float:
    """d^2/dalpha^2 of the smoothed F at z + alpha d (right-sided at kinks); > 0.
    ``speed``, ``slope``: as for :func:`_line_slope`."""
    val = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    for k in range(hi.shape[0]):
        c = slope[k]
        if c != 0.0:
            u = speed[k] + alpha * c
            if c < 0.0:
                u -= 1e-300  # right-sided: the side toward which alpha grows
            val += c * c * _ddpsi(u, hi[k], lo[k], eps)
    return val


@njit(cache=True, error_model="numpy")
def _exact_line_search(z, d, zstar, A, hi, lo, eps, speed, slope) -> float:
    """Root alpha > 0 of the monotone piecewise-linear slope of F along d.

    Safeguarded Newton on the slope: on a linear piece one Newton step lands on the
    root, so it ends after a few pieces; bisection keeps it inside the bracket.
    ``speed`` (K,): the rows' speeds A_k . z + b_k at z (given); ``slope`` (K,) receives
    A_k . d. Each trial alpha then costs one multiply-add per row, with the same
    arithmetic as forming A_k . (z + alpha d) + b_k term by term in that order.
    """
    for k in range(hi.shape[0]):
        slope[k] = A[k, 0] * d[0] + A[k, 1] * d[1] + A[k, 2] * d[2]
    s0 = _line_slope(0.0, z, d, zstar, speed, slope, hi, lo, eps)
    lo_a = 0.0
    hi_a = -1.0  # no upper bracket yet
    a = 1.0
    for _ in range(100):
        sa = _line_slope(a, z, d, zstar, speed, slope, hi, lo, eps)
        if sa == 0.0 or abs(sa) <= 1e-13 * abs(s0):
            return a
        if sa > 0.0:
            hi_a = a
        else:
            lo_a = a
        if hi_a > 0.0 and hi_a - lo_a <= 1e-15 * hi_a:
            return hi_a
        cur = _line_curvature(a, d, speed, slope, hi, lo, eps)
        a_new = a - sa / cur
        if hi_a > 0.0:
            if not (lo_a < a_new < hi_a):
                a_new = 0.5 * (lo_a + hi_a)
        elif a_new <= lo_a:
            a_new = 2.0 * lo_a
        a = a_new
    return a


@njit(cache=True, error_model="numpy")
def _solve3_spd(H, g, out) -> None:
    """out = H^-1 g for a symmetric positive definite 3x3 H (Cholesky)."""
    l00 = math.sqrt(H[0, 0])
    l10 = H[1, 0] / l00
    l20 = H[2, 0] / l00
    l11 = math.sqrt(H[1, 1] - l10 * l10)
    l21 = (H[2, 1] - l20 * l10) / l11
    l22 = math.sqrt(H[2, 2] - l20 * l20 - l21 * l21)
    y0 = g[0] / l00
    y1 = (g[1] - l10 * y0) / l11
    y2 = (g[2] - l20 * y0 - l21 * y1) / l22
    out[2] = y2 / l22
    out[1] = (y1 - l21 * out[2]) / l11
    out[0] = (y0 - l10 * out[1] - l20 * out[2]) / l00


@njit(cache=True, error_model="numpy")
def _eigh3(a, vals, vecs) -> None:
    """Eigen decomposition of a symmetric 3x3 matrix ``a`` (overwritten) by cyclic Jacobi
    rotations. vecs[:, i] is the unit eigenvector of vals[i]; a few sweeps reach rounding.
    """
    for i in range(3):
        for j in range(3):
            vecs[i, j] = 1.0 if i == j else 0.0
    for _sweep in range(8):
        off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
        scale = a[0, 0] * a[0, 0] + a[1, 1] * a[1, 1] + a[2, 2] * a[2, 2]
        if off <= 1e-28 * scale:  # off-diagonal 1e-14 of the diagonal: rounding level
            break
        for p in range(2):
            for qq in range(p + 1, 3):
                apq = a[p, qq]
                if apq == 0.0:
                    continue
                theta = (a[qq, qq] - a[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(3):  # A <- A J
                    akp = a[k, p]
                    akq = a[k, qq]
                    a[k, p] = c * akp - s * akq
                    a[k, qq] = s * akp + c * akq
                for k in range(3):  # A <- J^T A
                    apk = a[p, k]
                    aqk = a[qq, k]
                    a[p, k] = c * apk - s * aqk
                    a[qq, k] = s * apk + c * aqk
                for k in range(3):
                    vkp = vecs[k, p]
                    vkq = vecs[k, qq]
                    vecs[k, p] = c * vkp - s * vkq
                    vecs[k, qq] = s * vkp + c * vkq
    for i in range(3):
        vals[i] = a[i, i]


CODE_STICK = 0.0
CODE_FORWARD = 1.0  # sliding with u > 0: pushed by -hi
CODE_BACKWARD = -1.0  # sliding with u < 0: pushed by +lo
CODE_FREE = 2.0  # a row without friction
CODE_UNKNOWN = 9.0  # no active set to warm-start from

#: Smallest normalised Gram determinant of 2 or 3 sticking rows solved directly
#: (:func:`_project_few`); nearer-dependent sets take the rank-revealing path. Below about
#: 1e-6 the direct solve loses enough digits to reject correct sets that the rank-revealing
#: path accepts (about a third of the 3-row sets in [1e-8, 1e-7)); 1e-4 keeps a margin
#: (tests/test_friction.py).
DIRECT_MIN_GRAM = 1e-4

#: Ratio of the second, finer smoothing speed to ``friction_smoothing`` (solve_friction):
#: held postures whose sliding speeds lie below the first (1e-7 m/s) were all resolved
#: at 1e-12 m/s (744 of 744 captured steps; 720 at 1e-11, 504 at 1e-10), and the
#: smoothed Newton steps stay well conditioned there (curvature hi / eps ~ 5e8).
FINE_SMOOTHING = 1e-5

#: The floor of the KKT check's speed scale (:func:`_active_set`'s ``zfloor``) in every
#: stage but the last: far below any physical speed, far above the denormal range (whose
#: arithmetic is a hundred times slower).
ZSCALE_FLOOR = 1e-20

#: The warm start (``STATUS_WARM``): at most this many tries of the previous step's active
#: set, each failed one repaired at its worst KKT violation before the next.
WARM_TRIES = 6

#: The last stage (``STATUS_REPAIRED``): at most this many repairs of each polish (the warm
#: start's repair, one violation at a time), at the finer smoothing and at
#: ``REPAIR_LEVELS - 1`` smoothings each ``REPAIR_REFINE`` times finer again. A held
#: posture can have rows sliding at 1e-12 m/s, inside the finer zone: the polish then
#: sticks one row too many, which the KKT check rejects and one repair lets slide.
MAX_REPAIRS = 6
REPAIR_LEVELS = 3
REPAIR_REFINE = 1e-3


@njit(cache=True, error_model="numpy", forceinline=True)
def _project_few(A, b, code, zf, z_out, mu) -> bool:
    """Sticking sets (the rows with ``code == CODE_STICK``) of one to three rows of full
    row rank, solved directly.

    z = zf - A_S^T mu with A_S z + b_S = 0, so mu solves the nstick x nstick Gram system
    (A_S A_S^T) mu = A_S zf + b_S; mu (3,) receives the multipliers in row order. This is
    the solution of the rank-revealing path below when the rows are independent (the
    multipliers are then unique), without its eigen decomposition, which dominates the
    step when the active set changes often (a bent body sticks on 1-3 rows of different
    directions). Returns False, writing nothing useful, when the rows are nearly
    dependent: the normalised Gram determinant det(G) / prod(G_ii) (the squared sine of
    the angle between two rows; for three, the squared volume spanned by their unit
    vectors) is at most DIRECT_MIN_GRAM. The cofactor solve loses about -log10 of it in
    digits while its z must pass the KKT check's 1e-9 relative speed tolerance, so nearly
    dependent sets go to the rank-revealing path, which takes z from b and stays accurate.
    """
    i0 = -1
    i1 = -1
    i2 = -1
    nstick = 0
    for k in range(A.shape[0]):
        if code[k] == CODE_STICK:
            nstick += 1
            if i0 < 0:
                i0 = k
            elif i1 < 0:
                i1 = k
            else:
                i2 = k
    if nstick == 0 or nstick > 3:
        return False
    g00 = A[i0, 0] * A[i0, 0] + A[i0, 1] * A[i0, 1] + A[i0, 2] * A[i0, 2]
    r0 = A[i0, 0] * zf[0] + A[i0, 1] * zf[1] + A[i0, 2] * zf[2] + b[i0]
    if nstick == 1:
        if g00 == 0.0:
            return False
        mu[0] = r0 / g00
    else:
        g11 = A[i1, 0] * A[i1, 0] + A[i1, 1] * A[i1, 1] + A[i1, 2] * A[i1, 2]
        g01 = A[i0, 0] * A[i1, 0] + A[i0, 1] * A[i1, 1] + A[i0, 2] * A[i1, 2]
        r1 = A[i1, 0] * zf[0] + A[i1, 1] * zf[1] + A[i1, 2] * zf[2] + b[i1]
        if nstick == 2:
            det = g00 * g11 - g01 * g01
            if not det > DIRECT_MIN_GRAM * g00 * g11:
                return False
            mu[0] = (g11 * r0 - g01 * r1) / det
            mu[1] = (g00 * r1 - g01 * r0) / det
        else:
            g22 = A[i2, 0] * A[i2, 0] + A[i2, 1] * A[i2, 1] + A[i2, 2] * A[i2, 2]
            g02 = A[i0, 0] * A[i2, 0] + A[i0, 1] * A[i2, 1] + A[i0, 2] * A[i2, 2]
            g12 = A[i1, 0] * A[i2, 0] + A[i1, 1] * A[i2, 1] + A[i1, 2] * A[i2, 2]
            r2 = A[i2, 0] * zf[0] + A[i2, 1] * zf[1] + A[i2, 2] * zf[2] + b[i2]
            c00 = g11 * g22 - g12 * g12
            c01 = g02 * g12 - g01 * g22
            c02 = g01 * g12 - g02 * g11
            det = g00 * c00 + g01 * c01 + g02 * c02
            if not det > DIRECT_MIN_GRAM * g00 * g11 * g22:
                return False
            c11 = g00 * g22 - g02 * g02
            c12 = g01 * g02 - g00 * g12
            c22 = g00 * g11 - g01 * g01
            mu[0] = (c00 * r0 + c01 * r1 + c02 * r2) / det
            mu[1] = (c01 * r0 + c11 * r1 + c12 * r2) / det
            mu[2] = (c02 * r0 + c12 * r1 + c22 * r2) / det
    for i in range(3):
        z_out[i] = zf[i] - mu[0] * A[i0, i]
        if nstick > 1:
            z_out[i] -= mu[1] * A[i1, i]
        if nstick > 2:
            z_out[i] -= mu[2] * A[i2, i]
    return True


@njit(cache=True, error_model="numpy", forceinline=True)
def _project_rank_revealing(A, code, lam, G, vecs, zf, Ab, vals, rho, w, z_out) -> None:
    """Sticking sets of any rank: z and the multiplier correction w by eigen decomposition.

    z = -G^+ A_S^T b_S (the min-norm point of the sticking set) plus the null-space part
    of zf, with G = A_S^T A_S (overwritten) and Ab = A_S^T b_S given; w = G^+ rho with
    rho = zf - z - A_S^T lam_S, so the multipliers nearest the reference lam_S are
    lam_k + A_k . w. vals, rho (3,) scratch. Inlined by LLVM (``forceinline``): a straight
    body takes this path in most steps.
    """
    K = A.shape[0]
    _eigh3(G, vals, vecs)
    vmax = max(vals[0], max(vals[1], vals[2]))
    rank = 0
    for i in range(3):
        if vals[i] > 1e-10 * vmax:
            rank += 1
    for i in range(3):
        z_out[i] = 0.0
        w[i] = 0.0
    for e in range(3):
        if vals[e] > 1e-10 * vmax:
            coef = -(vecs[0, e] * Ab[0] + vecs[1, e] * Ab[1] + vecs[2, e] * Ab[2]) / vals[e]
        elif rank < 3:
            coef = vecs[0, e] * zf[0] + vecs[1, e] * zf[1] + vecs[2, e] * zf[2]
        else:
            coef = 0.0
        for i in range(3):
            z_out[i] += coef * vecs[i, e]
    # multipliers mu_S with A_S^T mu_S = zf - z, nearest to the reference lam_S
    for i in range(3):
        rho[i] = zf[i] - z_out[i]
    for k in range(K):
        if code[k] == CODE_STICK:
            for i in range(3):
                rho[i] -= lam[k] * A[k, i]
    for e in range(3):
        if vals[e] > 1e-10 * vmax:
            coef = (vecs[0, e] * rho[0] + vecs[1, e] * rho[1] + vecs[2, e] * rho[2]) / vals[e]
            for i in range(3):
                w[i] += coef * vecs[i, e]


# inlined by LLVM into every caller (``forceinline``): it runs in every physics step
@njit(cache=True, error_model="numpy", forceinline=True)
def _active_set(zstar, A, b, hi, lo, code, lam, tol, z_out, scratch, zfloor) -> bool:
    """Solve F for a guessed active set and check its KKT conditions exactly.

    ``code[k]`` says whether row k sticks (u = 0) or slides at its Coulomb bound;
    ``lam[k]`` holds, for sticking rows, a reference multiplier (J s/m, within its
    bounds). The sticking rows define an affine set, possibly rank-deficient; z is
    the point of it nearest (in the scaled metric) to z* minus the sliding pushes.
    The multipliers of a rank-deficient set are not unique: the candidate nearest to
    the reference is checked against the Coulomb bounds (a sufficient test). On
    success ``lam`` holds the multipliers of the solution and True is returned; on
    failure ``scratch.fix`` (3,) proposes the repair of the worst violation: (row, new
    code, new reference multiplier), one step of a primal active-set method.
    ``scratch``: :data:`SolverScratch` (this routine writes ``gram, vecs, zf, ab, w, vals,
    rho, fix``). ``zfloor``: the least speed scale of the check (:data:`ZSCALE_FLOOR`; the
    last stage passes the friction pushes' scale, because z = zf - A_S^T mu cancels pushes
    far larger than z when a body barely moves, and z carries their rounding).
    """
    # Scalars rather than the scratch arrays for what the row loops accumulate:
    # they stay in registers. The arithmetic, and its order, is that of the array form, so
    # results are bit-identical to it (G is symmetric: its products commute exactly).
    K = A.shape[0]
    zf = scratch.zf  # z* minus the pushes of the sliding rows (written for the callees)
    Ab = scratch.ab
    w = scratch.w
    vals = scratch.vals
    rho = scratch.rho
    G = scratch.gram
    fix = scratch.fix
    zf0 = zstar[0]
    zf1 = zstar[1]
    zf2 = zstar[2]
    ab0 = ab1 = ab2 = 0.0
    g00 = g01 = g02 = g11 = g12 = g22 = 0.0
    nstick = 0
    for k in range(K):
        ck = code[k]
        a0 = A[k, 0]
        a1 = A[k, 1]
        a2 = A[k, 2]
        if ck == CODE_STICK:
            nstick += 1
            bk = b[k]
            ab0 += a0 * bk
            ab1 += a1 * bk
            ab2 += a2 * bk
            g00 += a0 * a0
            g01 += a0 * a1
            g02 += a0 * a2
            g11 += a1 * a1
            g12 += a1 * a2
            g22 += a2 * a2
        elif ck == CODE_FORWARD:
            hk = hi[k]
            zf0 -= hk * a0
            zf1 -= hk * a1
            zf2 -= hk * a2
        elif ck == CODE_BACKWARD:
            lk = lo[k]
            zf0 += lk * a0
            zf1 += lk * a1
            zf2 += lk * a2
    zf[0] = zf0
    zf[1] = zf1
    zf[2] = zf2
    w0 = w1 = w2 = 0.0
    # one to three independent sticking rows: their multipliers (in vals) are unique
    direct = 0 < nstick <= 3 and _project_few(A, b, code, zf, z_out, vals)
    if nstick == 0:
        z_out[0] = zf0
        z_out[1] = zf1
        z_out[2] = zf2
    elif not direct:
        G[0, 0] = g00
        G[0, 1] = g01
        G[0, 2] = g02
        G[1, 0] = g01
        G[1, 1] = g11
        G[1, 2] = g12
        G[2, 0] = g02
        G[2, 1] = g12
        G[2, 2] = g22
        Ab[0] = ab0
        Ab[1] = ab1
        Ab[2] = ab2
        _project_rank_revealing(A, code, lam, G, scratch.vecs, zf, Ab, vals, rho, w, z_out)
        w0 = w[0]
        w1 = w[1]
        w2 = w[2]
    z0 = z_out[0]
    z1 = z_out[1]
    z2 = z_out[2]
    # KKT conditions of the unsmoothed problem. Speeds are compared with the problem's own
    # speed scale: |z| and the largest shape-driven speed |b| (b comes from
    # (q(s+) - q(s)) / h and carries rounding of order 1e-16 |q| / h, so rows that are
    # geometrically identical differ by that much), and at least zfloor.
    zscale = max(zfloor, abs(z0), abs(zstar[0]))
    zscale = max(zscale, abs(z1), abs(zstar[1]))
    zscale = max(zscale, abs(z2), abs(zstar[2]))
    bscale = 0.0
    for k in range(K):
        bscale = max(bscale, abs(b[k]))
    worst = 0.0  # largest relative violation; fix = (row, new code, new reference lam)
    fix_row = -1
    fix_code = 0.0
    fix_lam = 0.0
    j = 0  # sticking rows seen (index into vals on the direct path)
    for k in range(K):
        ck = code[k]
        if ck == CODE_FREE and hi[k] == 0.0 and lo[k] == 0.0:
            continue
        a0 = A[k, 0]
        a1 = A[k, 1]
        a2 = A[k, 2]
        u = a0 * z0 + a1 * z1 + a2 * z2 + b[k]
        uscale = (abs(a0) + abs(a1) + abs(a2)) * zscale + bscale
        if ck == CODE_FREE:
            # a row set free where its plate had no friction (over a gap), which has
            # friction now (the warm start carried the set off the gap): never a solution,
            # and repaired first, to slide as its speed without a force says or to stick
            worst = math.inf
            fix_row = k
            if u > tol * uscale:
                fix_code, fix_lam = CODE_FORWARD, hi[k]
            elif u < -tol * uscale:
                fix_code, fix_lam = CODE_BACKWARD, -lo[k]
            else:
                fix_code, fix_lam = CODE_STICK, 0.0
            continue
        if ck == CODE_FORWARD:
            if u < -tol * uscale and -u / uscale > worst:  # a sliding row reversed
                worst = -u / uscale
                fix_row, fix_code, fix_lam = k, CODE_STICK, hi[k]
        elif ck == CODE_BACKWARD:
            if u > tol * uscale and u / uscale > worst:
                worst = u / uscale
                fix_row, fix_code, fix_lam = k, CODE_STICK, -lo[k]
        else:
            if ck == CODE_STICK:
                j += 1
            if abs(u) > tol * uscale:  # inconsistent sticking rows: let this one slide
                if abs(u) / uscale > worst:
                    worst = abs(u) / uscale
                    if u > 0.0:
                        fix_row, fix_code, fix_lam = k, CODE_FORWARD, hi[k]
                    else:
                        fix_row, fix_code, fix_lam = k, CODE_BACKWARD, -lo[k]
                continue
            mu = vals[j - 1] if direct else lam[k] + a0 * w0 + a1 * w1 + a2 * w2
            hk = hi[k]
            lk = lo[k]
            bound = hk + lk
            if mu > hk + tol * bound and (mu - hk) / bound > worst:
                worst = (mu - hk) / bound  # static friction beyond its Coulomb bound
                fix_row, fix_code, fix_lam = k, CODE_FORWARD, hk
            elif mu < -lk - tol * bound and (-lk - mu) / bound > worst:
                worst = (-lk - mu) / bound
                fix_row, fix_code, fix_lam = k, CODE_BACKWARD, -lk
    if worst > 0.0:
        fix[0] = fix_row
        fix[1] = fix_code
        fix[2] = fix_lam
        return False
    j = 0
    for k in range(K):  # accepted: keep the multipliers as the next reference
        ck = code[k]
        if ck == CODE_STICK:
            j += 1
            lam[k] = vals[j - 1] if direct else lam[k] + A[k, 0] * w0 + A[k, 1] * w1 + A[k, 2] * w2
        elif ck == CODE_FORWARD:
            lam[k] = hi[k]
        elif ck == CODE_BACKWARD:
            lam[k] = -lo[k]
    return True


@njit(cache=True, error_model="numpy")
def _polish(z_s, zstar, A, b, hi, lo, eps, width, tol, z_out, code, lam, scratch, zfloor) -> bool:
    """Active set from the smoothed minimiser z_s: rows with |u| < width stick (with
    their smoothed multipliers as reference), the others slide at their bound."""
    out_of_line()
    for k in range(A.shape[0]):
        if hi[k] == 0.0 and lo[k] == 0.0:
            code[k] = CODE_FREE
            continue
        u = A[k, 0] * z_s[0] + A[k, 1] * z_s[1] + A[k, 2] * z_s[2] + b[k]
        if -width < u < width:
            code[k] = CODE_STICK
            lam[k] = _dpsi(u, hi[k], lo[k], eps)
        else:
            code[k] = CODE_FORWARD if u > 0.0 else CODE_BACKWARD
    return _active_set(zstar, A, b, hi, lo, code, lam, tol, z_out, scratch, zfloor)


@njit(cache=True, error_model="numpy")
def _dual_pgs(zstar, A, b, hi, lo, tol, z, code, lam, scratch) -> bool:
    """Projected Gauss-Seidel on the dual of F, then the exact active-set check.

    Dual: multipliers lam_k in [-lo_k, hi_k], z = z* - sum lam_k A_k; each update
    sets one multiplier to its best value given the others. Warm-started at 0. The last
    iterate is kept in ``scratch.z_dual`` (the solver's answer when no candidate passes).
    """
    out_of_line()
    K = A.shape[0]
    for i in range(3):
        z[i] = zstar[i]
    for k in range(K):
        lam[k] = 0.0
    for _sweep in range(3000):  # bounded: a rare fallback must not stall a batch
        change = 0.0
        for k in range(K):
            nrm = A[k, 0] * A[k, 0] + A[k, 1] * A[k, 1] + A[k, 2] * A[k, 2]
            if nrm == 0.0 or (hi[k] == 0.0 and lo[k] == 0.0):
                continue
            u = A[k, 0] * z[0] + A[k, 1] * z[1] + A[k, 2] * z[2] + b[k]
            new = min(hi[k], max(-lo[k], lam[k] + u / nrm))
            dl = new - lam[k]
            if dl != 0.0:
                lam[k] = new
                for i in range(3):
                    z[i] -= dl * A[k, i]
                change = max(change, abs(dl) / (hi[k] + lo[k]))
        if change < 1e-16:
            break
    # multipliers within 1e-6 of a bound count as sliding at it (PGS approaches bounds slowly)
    for k in range(K):
        margin = 1e-6 * (hi[k] + lo[k])
        if hi[k] == 0.0 and lo[k] == 0.0:
            code[k] = CODE_FREE
        elif lam[k] >= hi[k] - margin:
            code[k] = CODE_FORWARD
        elif lam[k] <= -lo[k] + margin:
            code[k] = CODE_BACKWARD
        else:
            code[k] = CODE_STICK
    z_dual = scratch.z_dual
    for i in range(3):
        z_dual[i] = z[i]
    return _active_set(zstar, A, b, hi, lo, code, lam, tol, z, scratch, ZSCALE_FLOOR)


@njit(cache=True, error_model="numpy", inline="always")
def solve_friction(A, b, hi, lo, zstar, eps: float, max_iter: int, tol: float, z, code, lam,
                   scratch, rare) -> int:
    """Minimise F(z) (see module docstring). Writes z (3,); returns the stage that ended
    it: ``STATUS_WARM``, ``STATUS_POLISH``, ``STATUS_POLISH_WIDE``, ``STATUS_FINE``,
    ``STATUS_DUAL`` or ``STATUS_REPAIRED`` (exact), ``STATUS_SMOOTHED`` (inexact, the last
    resort).

    ``code`` and ``lam`` (K,) carry the active set and multipliers from the previous
    step (``code[0] = CODE_UNKNOWN`` for none) and are updated: time stepping
    mostly keeps its active set, so the exact KKT check of the previous one usually
    settles the step without any Newton iteration.

    Parameters
    ----------
    A : (K, 3) scaled rows; b : (K,) speeds (m/s) at z = 0.
    hi, lo : (K,) friction work per unit forward / backward speed (J s/m), >= 0.
    zstar : (3,) frictionless target. eps : smoothing speed (m/s).
    scratch : :data:`SolverScratch`.
    rare : ``True`` runs every stage; ``None`` (the kernels' fast path) compiles without
        stages 4 to 6 and returns ``STATUS_DEFERRED`` where they would begin, with ``z``,
        ``code`` and ``lam`` not a solution (:func:`_rare_stages`).
    """
    if code[0] != CODE_UNKNOWN:
        # the previous step's active set, repaired one violation at a time
        fix = scratch.fix
        for _repair in range(WARM_TRIES):
            if _active_set(zstar, A, b, hi, lo, code, lam, tol, z, scratch, ZSCALE_FLOOR):
                return STATUS_WARM
            k = int(fix[0])
            code[k] = fix[1]
            lam[k] = fix[2]
    z_smooth = scratch.z_smooth
    for i in range(3):
        z[i] = zstar[i]
    _smoothed_newton(A, b, hi, lo, zstar, eps, max_iter, z, scratch.hessian, scratch.grad,
                     scratch.step, scratch.trial, scratch.row_speed, scratch.row_slope)
    for i in range(3):
        z_smooth[i] = z[i]
    # The smoothing zone decides the active set; a truly sticking row can sit a few eps
    # outside it when many rows share a direction (static indeterminacy), so a wider
    # zone gets a second chance. Each candidate must pass the KKT check.
    if _polish(z_smooth, zstar, A, b, hi, lo, eps, eps, tol, z, code, lam, scratch,
               ZSCALE_FLOOR):
        return STATUS_POLISH
    if _polish(z_smooth, zstar, A, b, hi, lo, eps, eps * 10.0, tol, z, code, lam, scratch,
               ZSCALE_FLOOR):
        return STATUS_POLISH_WIDE
    # Near rest the true sliding speeds can lie below eps (a robot holding its posture
    # while its targets drift re-plans shape rates of 1e-8 m/s): the smoothed minimiser
    # then blurs rows that slide and rows that stick, and the polish cannot read the set.
    # A smoothing FINE_SMOOTHING times finer, from the smoothed minimiser, resolves it;
    # without it such steps reach Gauss-Seidel, which is slow and often fails there.
    fine = eps * FINE_SMOOTHING
    for i in range(3):
        z[i] = z_smooth[i]
    _smoothed_newton(A, b, hi, lo, zstar, fine, max_iter, z, scratch.hessian, scratch.grad,
                     scratch.step, scratch.trial, scratch.row_speed, scratch.row_slope)
    z_fine = scratch.z_fine
    for i in range(3):
        z_fine[i] = z[i]
    if _polish(z_fine, zstar, A, b, hi, lo, fine, fine, tol, z, code, lam, scratch,
               ZSCALE_FLOOR):
        return STATUS_FINE
    return _rare_stages(rare, zstar, A, b, hi, lo, fine, max_iter, tol, z, code, lam, scratch)


@njit(cache=True, error_model="numpy")
def _rare_stages(rare, zstar, A, b, hi, lo, fine: float, max_iter: int, tol: float, z, code,
                 lam, scratch) -> int:
    """Stages 4 to 6 of :func:`solve_friction` (a few steps in a million reach them), after
    the finer smoothing's polish failed: its minimiser in ``scratch.z_fine``, ``fine`` its
    smoothing speed (m/s). ``rare=None`` compiles to ``return STATUS_DEFERRED`` (Numba
    prunes the branch for a ``None`` argument), so that the kernels' fast path compiles
    none of this code; ``rare=True`` runs the stages."""
    if rare is None:
        return STATUS_DEFERRED
    z_fine = scratch.z_fine
    # Rare (well under 1 % of steps): nearly parallel rows make the smoothed minimiser
    # differ from the exact one by far more than eps. Projected Gauss-Seidel on the
    # dual (box-constrained multipliers) is slow but exact in the limit; its
    # multipliers give the active set, which must again pass the KKT check.
    if _dual_pgs(zstar, A, b, hi, lo, tol, z, code, lam, scratch):
        return STATUS_DUAL
    # Last: the polish of the finer minimiser, and of minimisers at smoothings finer again,
    # each repaired like the warm start (rows sliding slower than the smoothing speed make
    # the polish stick one row too many). It runs only where every stage above failed, so
    # the steps those stages settle are unchanged by it.
    push = 0.0  # the largest component of the summed friction pushes, sum_k max(hi, lo) |A_k|
    for i in range(3):
        total = 0.0
        for k in range(A.shape[0]):
            total += max(hi[k], lo[k]) * abs(A[k, i])
        push = max(push, total)
    width = fine
    for level in range(REPAIR_LEVELS):
        if level > 0:
            width *= REPAIR_REFINE
            for i in range(3):
                z[i] = z_fine[i]
            _smoothed_newton(A, b, hi, lo, zstar, width, max_iter, z, scratch.hessian,
                             scratch.grad, scratch.step, scratch.trial, scratch.row_speed,
                             scratch.row_slope)
            for i in range(3):
                z_fine[i] = z[i]
        if _repaired_polish(z_fine, zstar, A, b, hi, lo, width, tol, z, code, lam, scratch,
                            push):
            return STATUS_REPAIRED
    for i in range(3):
        z[i] = scratch.z_dual[i]
    code[0] = CODE_UNKNOWN
    return STATUS_SMOOTHED


@njit(cache=True, error_model="numpy")
def _repaired_polish(z_s, zstar, A, b, hi, lo, width, tol, z_out, code, lam, scratch,
                     push) -> bool:
    """:func:`_polish` of z_s at smoothing and zone ``width``, then at most
    :data:`MAX_REPAIRS` repairs of the worst KKT violation (``scratch.fix``). The KKT
    check compares speeds with the friction pushes' scale ``push`` too (see
    :func:`_active_set`'s ``zfloor``)."""
    out_of_line()
    if _polish(z_s, zstar, A, b, hi, lo, width, width, tol, z_out, code, lam, scratch, push):
        return True
    fix = scratch.fix
    for _repair in range(MAX_REPAIRS):
        k = int(fix[0])
        code[k] = fix[1]
        lam[k] = fix[2]
        if _active_set(zstar, A, b, hi, lo, code, lam, tol, z_out, scratch, push):
            return True
    return False


@njit(cache=True, error_model="numpy")
def _smoothed_newton(A, b, hi, lo, zstar, eps: float, max_iter: int, z, H, g, d, zt, speed,
                     slope) -> None:
    """Minimise the Huber-smoothed F from z (overwritten): semismooth Newton steps, each a
    full step when it stays in the same smoothing zones, else an exact line search.
    H (3, 3), g, d, zt (3,), speed, slope (K,): scratch."""
    out_of_line()
    for _it in range(max_iter):
        for i in range(3):
            g[i] = z[i] - zstar[i]
            for j in range(3):
                H[i, j] = 1.0 if i == j else 0.0
        for k in range(A.shape[0]):
            u = A[k, 0] * z[0] + A[k, 1] * z[1] + A[k, 2] * z[2] + b[k]
            speed[k] = u
            dp = _dpsi(u, hi[k], lo[k], eps)
            ddp = _ddpsi(u, hi[k], lo[k], eps)
            for i in range(3):
                g[i] += dp * A[k, i]
                if ddp != 0.0:
                    for j in range(3):
                        H[i, j] += ddp * A[k, i] * A[k, j]
        _solve3_spd(H, g, d)
        dmax = 0.0
        for i in range(3):
            d[i] = -d[i]
            dmax = max(dmax, abs(d[i]))
        if dmax == 0.0:
            break
        # full Newton step if it stays in the same smoothing zones (the model is then exact)
        same = True
        for k in range(A.shape[0]):
            u0 = speed[k]
            u1 = u0 + A[k, 0] * d[0] + A[k, 1] * d[1] + A[k, 2] * d[2]
            if _zone(u0, eps) != _zone(u1, eps):
                same = False
                break
        if same:
            for i in range(3):
                z[i] += d[i]
            break
        alpha = _exact_line_search(z, d, zstar, A, hi, lo, eps, speed, slope)
        for i in range(3):
            zt[i] = z[i] + alpha * d[i]
        moved = False
        for i in range(3):
            if zt[i] != z[i]:
                moved = True
            z[i] = zt[i]
        if not moved:
            break


@njit(cache=True, error_model="numpy")
def _zone(u: float, eps: float) -> int:
    if u <= -eps:
        return 0
    if u < 0.0:
        return 1
    if u < eps:
        return 2
    return 3
