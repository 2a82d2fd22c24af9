"""Exact implicit Coulomb friction for one momentum step (MODEL.md sections 4 and 6.4).

In scaled velocities ``z = (sqrt(M) V, sqrt(I) w)`` each step solves

    minimise  F(z) = 1/2 |z - z*|^2 + sum_k D_k(A_k . z + b_k)

with one row k per plate and direction (tangential, normal): ``u_k = A_k . z + b_k``
is the plate's sliding speed (m/s) along that direction at the end of the step,
and ``D_k(u) = hi_k max(u, 0) + lo_k max(-u, 0)`` with hi_k, lo_k = h m g xi (J s/m
times m/s = J: the friction work of the step). The optimality condition of F is the
Coulomb law with its set-valued static branch, so sticking plates stick exactly.

Method (the one MODEL.md names as known to work):
1. semismooth Newton on the Huber-smoothed D (smoothing speed ``eps``), with an
   exact line search: along a line the derivative of the smoothed F is monotone
   and piecewise linear, so its root is found by bisection over the kinks and one
   linear interpolation (Armijo backtracking stalls on such functions);
2. an active-set polish on the unsmoothed problem: the rows inside the smoothing
   zone are held at u = 0 exactly, the others slide at their Coulomb bound, and
   the polished point is accepted only if it satisfies the KKT conditions (sliding
   rows keep their sign, multipliers of the sticking rows stay within their
   Coulomb bounds). Sticking sets are often rank-deficient (a straight robot has
   identical tangential rows); the projection uses a rank-revealing eigen
   decomposition. If the KKT check fails the smoothed solution is returned
   (it creeps by at most ``eps``) and the status says so.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

STATUS_EXACT = 0
STATUS_SMOOTHED = 1


@njit(cache=True)
def _dpsi(u: float, hi: float, lo: float, eps: float) -> float:
    """Derivative of the Huber-smoothed D at speed u (J s/m)."""
    if u >= 0.0:
        return hi if u >= eps else hi * u / eps
    return -lo if u <= -eps else lo * u / eps


@njit(cache=True)
def _ddpsi(u: float, hi: float, lo: float, eps: float) -> float:
    if u >= 0.0:
        return hi / eps if u < eps else 0.0
    return lo / eps if u > -eps else 0.0


@njit(cache=True)
def _line_slope(alpha: float, z, d, zstar, A, b, hi, lo, eps) -> float:
    """d/dalpha of the smoothed F at z + alpha d."""
    val = 0.0
    for j in range(3):
        val += d[j] * (z[j] + alpha * d[j] - zstar[j])
    for k in range(A.shape[0]):
        c = A[k, 0] * d[0] + A[k, 1] * d[1] + A[k, 2] * d[2]
        if c != 0.0:
            u = A[k, 0] * z[0] + A[k, 1] * z[1] + A[k, 2] * z[2] + b[k] + alpha * c
            val += c * _dpsi(u, hi[k], lo[k], eps)
    return val


@njit(cache=True)
def _exact_line_search(z, d, zstar, A, b, hi, lo, eps, brk) -> float:
    """Root of the monotone piecewise-linear slope along d (alpha > 0)."""
    nb = 0
    for k in range(A.shape[0]):
        c = A[k, 0] * d[0] + A[k, 1] * d[1] + A[k, 2] * d[2]
        if c == 0.0:
            continue
        u = A[k, 0] * z[0] + A[k, 1] * z[1] + A[k, 2] * z[2] + b[k]
        for target in (-eps, 0.0, eps):
            a = (target - u) / c
            if a > 0.0:
                brk[nb] = a
                nb += 1
    kinks = np.sort(brk[:nb])
    # bisection over the kinks for the last kink with negative slope
    lo_i = -1  # index of the last kink known to have slope < 0 (-1: alpha = 0)
    hi_i = nb  # first kink known to have slope >= 0 (nb: beyond all)
    while hi_i - lo_i > 1:
        mid = (lo_i + hi_i) // 2
        if _line_slope(kinks[mid], z, d, zstar, A, b, hi, lo, eps) < 0.0:
            lo_i = mid
        else:
            hi_i = mid
    a0 = 0.0 if lo_i < 0 else kinks[lo_i]
    if hi_i < nb:
        a1 = kinks[hi_i]
    else:
        a1 = a0 + 1.0  # slope is linear beyond the last kink
    s0 = _line_slope(a0, z, d, zstar, A, b, hi, lo, eps)
    s1 = _line_slope(a1, z, d, zstar, A, b, hi, lo, eps)
    if s1 <= s0:  # flat (rounding): take the segment's end
        return a1
    return a0 - s0 * (a1 - a0) / (s1 - s0)


@njit(cache=True)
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


@njit(cache=True)
def _eigh3(G, vals, vecs) -> None:
    """Eigen decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations.

    vecs[:, i] is the unit eigenvector of vals[i]. Converges to rounding in a few sweeps.
    """
    a = G.copy()
    for i in range(3):
        for j in range(3):
            vecs[i, j] = 1.0 if i == j else 0.0
    for _sweep in range(12):
        off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
        scale = a[0, 0] * a[0, 0] + a[1, 1] * a[1, 1] + a[2, 2] * a[2, 2]
        if off <= 1e-32 * scale or off == 0.0:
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


@njit(cache=True)
def _polish(z_s, zstar, A, b, hi, lo, eps, tol, z_out, lam) -> bool:
    """Active-set polish of the smoothed minimiser z_s; True if KKT holds exactly."""
    K = A.shape[0]
    zf = zstar.copy()  # free target: z* minus the pushes of the sliding rows
    G = np.zeros((3, 3))
    Ab = np.zeros(3)
    w = np.zeros(3)  # G^+ (z_s - z): maps the polish shift to multiplier corrections
    nstick = 0
    for k in range(K):
        u = A[k, 0] * z_s[0] + A[k, 1] * z_s[1] + A[k, 2] * z_s[2] + b[k]
        if hi[k] == 0.0 and lo[k] == 0.0:
            lam[k] = np.nan  # no friction on this row: neither sticks nor pushes
            continue
        if -eps < u < eps:
            lam[k] = _dpsi(u, hi[k], lo[k], eps)  # smoothed multiplier, in [-lo, hi]
            nstick += 1
            for i in range(3):
                Ab[i] += A[k, i] * b[k]
                for j in range(3):
                    G[i, j] += A[k, i] * A[k, j]
        else:
            lam[k] = np.inf if u > 0.0 else -np.inf  # marks a sliding row
            push = hi[k] if u > 0.0 else -lo[k]
            for i in range(3):
                zf[i] -= push * A[k, i]
    if nstick == 0:
        for i in range(3):
            z_out[i] = zf[i]
    else:
        vals = np.empty(3)
        vecs = np.empty((3, 3))
        _eigh3(G, vals, vecs)
        vmax = max(vals[0], max(vals[1], vals[2]))
        rank = 0
        for i in range(3):
            if vals[i] > 1e-10 * vmax:
                rank += 1
        # z = -G^+ A^T b (min-norm point of the sticking plane) + null-space part of zf
        for i in range(3):
            z_out[i] = 0.0
        for e in range(3):
            if vals[e] > 1e-10 * vmax:
                coef = -(vecs[0, e] * Ab[0] + vecs[1, e] * Ab[1] + vecs[2, e] * Ab[2]) / vals[e]
            elif rank < 3:
                coef = vecs[0, e] * zf[0] + vecs[1, e] * zf[1] + vecs[2, e] * zf[2]
            else:
                coef = 0.0
            for i in range(3):
                z_out[i] += coef * vecs[i, e]
        # multipliers: lam_S + delta with A_S^T delta = z_s - z (min-norm delta)
        dz = np.empty(3)
        for i in range(3):
            dz[i] = z_s[i] - z_out[i]
        for e in range(3):
            if vals[e] > 1e-10 * vmax:
                coef = (vecs[0, e] * dz[0] + vecs[1, e] * dz[1] + vecs[2, e] * dz[2]) / vals[e]
                for i in range(3):
                    w[i] += coef * vecs[i, e]
    # KKT check on the unsmoothed problem
    zscale = 1e-300
    for i in range(3):
        zscale = max(zscale, abs(z_out[i]), abs(zstar[i]))
    for k in range(K):
        lk = lam[k]
        if np.isnan(lk):
            continue
        u = A[k, 0] * z_out[0] + A[k, 1] * z_out[1] + A[k, 2] * z_out[2] + b[k]
        arow = abs(A[k, 0]) + abs(A[k, 1]) + abs(A[k, 2])
        utol = tol * (arow * zscale + abs(b[k])) + 1e-300
        if np.isinf(lk):
            if (lk > 0.0 and u < -utol) or (lk < 0.0 and u > utol):
                return False  # a sliding row reversed: wrong active set
        else:
            if abs(u) > utol:
                return False  # inconsistent sticking rows
            mu = lk + A[k, 0] * w[0] + A[k, 1] * w[1] + A[k, 2] * w[2]
            btol = tol * (hi[k] + lo[k])
            if mu > hi[k] + btol or mu < -lo[k] - btol:
                return False  # static friction would exceed its Coulomb bound
    return True


@njit(cache=True)
def solve_friction(A, b, hi, lo, zstar, eps: float, max_iter: int, tol: float, z, lam, brk) -> int:
    """Minimise F(z) (see module docstring). Writes z (3,); returns a STATUS_* code.

    Parameters
    ----------
    A : (K, 3) scaled rows; b : (K,) speeds (m/s) at z = 0.
    hi, lo : (K,) friction work per unit forward / backward speed (J s/m), >= 0.
    zstar : (3,) frictionless target. eps : smoothing speed (m/s).
    lam : (K,) workspace; brk : (3K,) workspace.
    """
    H = np.empty((3, 3))
    g = np.empty(3)
    d = np.empty(3)
    zt = np.empty(3)
    for i in range(3):
        z[i] = zstar[i]
    for _it in range(max_iter):
        for i in range(3):
            g[i] = z[i] - zstar[i]
            for j in range(3):
                H[i, j] = 1.0 if i == j else 0.0
        for k in range(A.shape[0]):
            u = A[k, 0] * z[0] + A[k, 1] * z[1] + A[k, 2] * z[2] + b[k]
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
            u0 = A[k, 0] * z[0] + A[k, 1] * z[1] + A[k, 2] * z[2] + b[k]
            u1 = u0 + A[k, 0] * d[0] + A[k, 1] * d[1] + A[k, 2] * d[2]
            if _zone(u0, eps) != _zone(u1, eps):
                same = False
                break
        if same:
            for i in range(3):
                z[i] += d[i]
            break
        alpha = _exact_line_search(z, d, zstar, A, b, hi, lo, eps, brk)
        for i in range(3):
            zt[i] = z[i] + alpha * d[i]
        moved = False
        for i in range(3):
            if zt[i] != z[i]:
                moved = True
            z[i] = zt[i]
        if not moved:
            break
    for i in range(3):
        zt[i] = z[i]
    if _polish(zt, zstar, A, b, hi, lo, eps, tol, z, lam):
        return STATUS_EXACT
    for i in range(3):
        z[i] = zt[i]
    return STATUS_SMOOTHED


@njit(cache=True)
def _zone(u: float, eps: float) -> int:
    if u <= -eps:
        return 0
    if u < 0.0:
        return 1
    if u < eps:
        return 2
    return 3
