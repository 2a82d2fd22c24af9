"""The exact friction solve against an independent dual solution (earthworm_gym/physics/friction.py).

The step problem ``min_z 1/2 |z - z*|^2 + sum_k D_k(A_k z + b_k)`` is strongly convex, so
its minimiser is unique. Its dual is the box-constrained QP
``max_{-lo <= lam <= hi} -1/2 |A^T lam|^2 + lam . (A z* + b)`` with ``z = z* - A^T lam``,
solved here by accelerated projected gradient in numpy: a different algorithm from the
kernel's active-set method. Problems include the rank-deficient sticking sets of a
straight robot (identical tangential rows) and warm starts from a neighbouring problem.
"""

from __future__ import annotations

import numpy as np
import pytest

from earthworm_gym.physics.friction import (
    CODE_BACKWARD,
    CODE_FORWARD,
    CODE_FREE,
    CODE_STICK,
    CODE_UNKNOWN,
    DIRECT_MIN_GRAM,
    STATUS_SMOOTHED,
    STATUS_WARM,
    ZSCALE_FLOOR,
    _active_set,
    _project_few,
    make_solver_scratch,
    solve_friction,
)


def dual_solution(A, b, hi, lo, zstar, iters=8_000):
    """z from the dual box QP by FISTA with projection (float64, converged to rounding)."""
    Q = A @ A.T
    c = A @ zstar + b
    step = 1.0 / np.linalg.eigvalsh(Q).max()
    lam = np.zeros(len(b))
    y = lam.copy()
    t = 1.0
    for _ in range(iters):
        new = np.clip(y + step * (c - Q @ y), -lo, hi)
        t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        y = new + (t - 1.0) / t_new * (new - lam)
        lam, t = new, t_new
    return zstar - A.T @ lam


def objective(z, A, b, hi, lo, zstar):
    u = A @ z + b
    return 0.5 * np.sum((z - zstar) ** 2) + np.sum(np.where(u > 0, hi * u, -lo * u))


SPEEDS = (3e-5, 1e-4, 3e-4, 1e-2)
STEP_WEIGHT = 0.0025 * 0.15 * 9.81  # h m g (N s) of the default robot


def plate_rows(qx, qy, ang, sI):
    """The robot's scaled friction rows for plate offsets (qx, qy) and directions ang
    (N,): tangential row 2i and normal row 2i + 1, as physics/dynamics.py builds them."""
    sM = np.sqrt(len(qx) * 0.15)
    c, s = np.cos(ang), np.sin(ang)
    A = np.empty((2 * len(qx), 3))
    A[0::2] = np.stack([c / sM, s / sM, (qx * s - qy * c) / sI], axis=1)
    A[1::2] = np.stack([-s / sM, c / sM, (qx * c + qy * s) / sI], axis=1)
    return A


def coulomb_bounds(npl):
    """hi, lo (2 npl,): the step's friction work per unit speed of each row (J s/m)."""
    return (np.tile([STEP_WEIGHT * 0.15, STEP_WEIGHT * 0.5], npl),
            np.tile([STEP_WEIGHT * 0.6, STEP_WEIGHT * 0.5], npl))


def random_problem(rng, straight: bool, speed: float):
    """Rows like the robot's: tangential/normal pairs per plate, scaled; a straight body
    has identical tangential rows (rank-deficient when they all stick). ``speed`` (m/s)
    sets the shape-driven speeds against the step's friction capacity (~1e-4 m/s): small
    speeds make most rows stick, large ones most rows slide."""
    npl = 7
    sI = np.sqrt(rng.uniform(0.02, 0.05))
    qx = np.linspace(0.3, -0.3, npl) + (0 if straight else rng.normal(0, 0.02, npl))
    qy = np.zeros(npl) if straight else rng.normal(0, 0.02, npl)
    ang = np.zeros(npl) if straight else rng.normal(0, 0.2, npl)
    A = plate_rows(qx, qy, ang, sI)
    b = rng.normal(0, speed, 2 * npl)
    # plates whose offset does not change in the step (b = 0): these can all stick at
    # once with the body at rest, as anchors do, which makes large sticking sets
    still = np.repeat(rng.random(npl) < 0.6, 2)
    b[still] = 0.0
    hi, lo = coulomb_bounds(npl)
    zstar = rng.normal(0, speed, 3) * rng.choice([0.01, 1.0])
    return A, b, hi, lo, zstar


def kernel_solve(A, b, hi, lo, zstar, code=None, lam=None):
    K = len(b)
    z = np.empty(3)
    code = np.full(K, CODE_UNKNOWN) if code is None else code.copy()
    lam = np.zeros(K) if lam is None else lam.copy()
    status = solve_friction(A, b, hi, lo, zstar, 1e-7, 50, 1e-9, z, code, lam,
                            make_solver_scratch(), True)
    return z, status, code, lam


@pytest.mark.parametrize("straight", [False, True])
@pytest.mark.parametrize("seed", range(8))
def test_solution_matches_the_dual_and_is_exact(seed, straight):
    rng = np.random.default_rng(seed)
    A, b, hi, lo, zstar = random_problem(rng, straight, SPEEDS[seed % len(SPEEDS)])
    z, status, code, lam = kernel_solve(A, b, hi, lo, zstar)
    assert status != STATUS_SMOOTHED
    zd = dual_solution(A, b, hi, lo, zstar)
    scale = np.abs(zstar).max()
    np.testing.assert_allclose(z, zd, rtol=0, atol=1e-9 * scale)
    assert objective(z, A, b, hi, lo, zstar) <= objective(zd, A, b, hi, lo, zstar) + 1e-15
    # static friction is exact: sticking rows have zero speed to rounding, and their
    # multipliers lie within the Coulomb bounds
    stick = code == CODE_STICK
    u = A @ z + b
    assert np.all(np.abs(u[stick]) < 1e-12)
    assert np.all(lam[stick] <= hi[stick] * (1 + 1e-9)) and np.all(lam[stick] >= -lo[stick] * (1 + 1e-9))
    # and z* - z is the friction impulse A^T lam
    np.testing.assert_allclose(zstar - z, A.T @ lam, rtol=0, atol=1e-9 * scale)


@pytest.mark.parametrize("straight", [False, True])
def test_warm_start_from_a_neighbouring_problem_gives_the_same_solution(straight):
    rng = np.random.default_rng(42)
    A, b, hi, lo, zstar = random_problem(rng, straight, 3e-4)
    _, _, code, lam = kernel_solve(A, b, hi, lo, zstar)
    for _ in range(8):  # a sequence of slightly different problems, warm-started in turn
        b2 = b + rng.normal(0, 3e-5, len(b))
        z2 = zstar + rng.normal(0, 3e-5, 3)
        warm, status, code, lam = kernel_solve(A, b2, hi, lo, z2, code, lam)
        cold, _, _, _ = kernel_solve(A, b2, hi, lo, z2)
        assert status != STATUS_SMOOTHED
        np.testing.assert_allclose(warm, cold, rtol=0, atol=1e-12 * np.abs(z2).max())
        np.testing.assert_allclose(warm, dual_solution(A, b2, hi, lo, z2), rtol=0,
                                   atol=1e-9 * np.abs(z2).max())



@pytest.mark.parametrize("seed", range(8))
def test_a_row_set_free_over_a_gap_is_not_kept_once_it_has_friction(seed):
    """A warm start from a step over a gap: the rows of the plates that were over it are
    free (no friction, ``CODE_FREE``), and now they have friction again. The solve must not
    accept them as free: it gives the cold solve's solution, the dual's, with no free row.
    Seeds 6 and 7 leave one plate's gap (two free rows), which the warm start's repairs
    settle themselves; wider ones may leave that to the polish."""
    rng = np.random.default_rng(100 + seed)
    A, b, hi, lo, zstar = random_problem(rng, seed % 2 == 0, SPEEDS[seed % len(SPEEDS)])
    over = np.repeat(rng.random(7) < 0.5, 2) if seed < 6 else np.zeros(14, dtype=bool)
    over[2 * (seed % 7):2 * (seed % 7) + 2] = True  # the plates that were over the gap
    gap_hi, gap_lo = np.where(over, 0.0, hi), np.where(over, 0.0, lo)
    _, _, code, lam = kernel_solve(A, b, gap_hi, gap_lo, zstar)
    assert np.all(code[over] == CODE_FREE)
    warm, status, code, lam = kernel_solve(A, b, hi, lo, zstar, code, lam)
    cold, _, _, _ = kernel_solve(A, b, hi, lo, zstar)
    assert status != STATUS_SMOOTHED and not np.any(code == CODE_FREE)
    if seed >= 6:
        assert status == STATUS_WARM
    scale = np.abs(zstar).max()
    np.testing.assert_allclose(warm, cold, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(warm, dual_solution(A, b, hi, lo, zstar), rtol=0,
                               atol=1e-9 * scale)
    # and back over the gap, from that active set: the rows without friction push nothing
    # (whatever their code), and the solution is the dual's
    again, status, _, _ = kernel_solve(A, b, gap_hi, gap_lo, zstar, code, lam)
    assert status != STATUS_SMOOTHED
    np.testing.assert_allclose(again, dual_solution(A, b, gap_hi, gap_lo, zstar), rtol=0,
                               atol=1e-9 * scale)


def test_small_independent_sticking_sets_match_the_dual():
    """A bent body that sticks on one to three rows of different directions (the sets
    that the kernel solves directly from their Gram system, ``_project_few``): the
    solution must still be the dual's, exactly static."""
    rng = np.random.default_rng(7)
    seen = {1: 0, 2: 0, 3: 0}
    for speed in (1e-3, 1e-2):
        for _ in range(24):
            A, b, hi, lo, zstar = random_problem(rng, False, speed)
            z, status, code, lam = kernel_solve(A, b, hi, lo, zstar)
            stick = code == CODE_STICK
            if int(stick.sum()) not in seen:
                continue
            seen[int(stick.sum())] += 1
            assert status != STATUS_SMOOTHED
            scale = np.abs(zstar).max()
            np.testing.assert_allclose(z, dual_solution(A, b, hi, lo, zstar), rtol=0, atol=1e-9 * scale)
            assert np.all(np.abs((A @ z + b)[stick]) < 1e-12)
            assert np.all(lam[stick] <= hi[stick] * (1 + 1e-9)) and np.all(lam[stick] >= -lo[stick] * (1 + 1e-9))
            np.testing.assert_allclose(zstar - z, A.T @ lam, rtol=0, atol=1e-9 * scale)
    assert min(seen.values()) >= 3, seen


def _rows(rng, spread: float):
    """The robot's friction rows for plate directions spread by ``spread`` rad: a small
    spread makes the tangential rows nearly parallel (a nearly straight body)."""
    npl = 7
    sI = np.sqrt(rng.uniform(0.02, 0.05))
    qx = np.linspace(0.3, -0.3, npl) + rng.normal(0, 0.02, npl)
    return plate_rows(qx, rng.normal(0, 0.1 * spread, npl), rng.normal(0, spread, npl), sI)


def test_direct_projection_equals_the_least_norm_solution():
    """``_project_few`` against numpy: z = zf - A_S^T mu with (A_S A_S^T) mu = A_S zf + b_S,
    and it declines (returns False) sets whose normalised Gram determinant is at most
    DIRECT_MIN_GRAM, including exactly dependent rows."""
    rng = np.random.default_rng(3)
    declined = accepted = 0
    for trial in range(300):
        A = _rows(rng, rng.choice([1e-3, 1e-2, 0.2]))
        b = rng.normal(0, 1e-3, len(A))
        zf = rng.normal(0, 1e-2, 3)
        S = np.sort(rng.choice(len(A), rng.integers(1, 4), replace=False))
        if trial % 10 == 0 and len(S) > 1:
            A[S[1]] = A[S[0]]  # exactly dependent
        code = np.full(len(A), CODE_FORWARD)
        code[S] = CODE_STICK
        z, mu = np.full(3, np.nan), np.full(3, np.nan)
        ok = _project_few(A, b, code, zf, z, mu)
        G = A[S] @ A[S].T
        normalised = np.linalg.det(G) / np.prod(np.diag(G))
        if len(S) > 1 and normalised <= DIRECT_MIN_GRAM:
            assert not ok
            declined += 1
            continue
        assert ok
        accepted += 1
        mu_ref = np.linalg.solve(G, A[S] @ zf + b[S])
        z_ref = zf - A[S].T @ mu_ref
        np.testing.assert_allclose(mu[: len(S)], mu_ref, rtol=1e-9, atol=1e-14)
        # the cofactor solve loses up to -log10(DIRECT_MIN_GRAM) = 4 digits
        np.testing.assert_allclose(z, z_ref, rtol=0, atol=1e-11 * max(np.abs(zf).max(), np.abs(z_ref).max()))
        assert np.all(np.abs(A[S] @ z + b[S]) < 1e-13)
    assert declined >= 20 and accepted >= 100, (declined, accepted)


def test_a_known_active_set_is_accepted_at_any_conditioning():
    """Problems built around a known solution (z, one to three sticking tangential rows
    with multipliers inside their bounds, the other rows sliding): ``_active_set`` must
    accept that set and return z, whether the sticking rows are well separated or nearly
    parallel (normalised Gram determinants down to 1e-9), i.e. on the direct path and on
    the rank-revealing one. A direct path that took nearly dependent sets (a threshold of
    1e-8 instead of DIRECT_MIN_GRAM) would reject about a third of the 3-row sets near 1e-8."""
    rng = np.random.default_rng(11)
    conditioning = []
    for _ in range(1500):
        A = _rows(rng, rng.choice([3e-3, 1e-2, 3e-2, 0.2]))
        K = len(A)
        hi, lo = coulomb_bounds(K // 2)
        zs = rng.choice([1e-4, 1e-6])
        S = rng.choice(np.arange(0, K, 2), rng.integers(1, 4), replace=False)
        G = A[S] @ A[S].T
        normalised = np.linalg.det(G) / np.prod(np.diag(G))
        if normalised <= 1e-9:  # numerically dependent: the multipliers are not determined
            continue
        code = rng.choice([CODE_FORWARD, CODE_BACKWARD], K)
        code[S] = CODE_STICK
        z_true = rng.normal(0, zs, 3)
        lam = np.where(code == CODE_FORWARD, hi, -lo)
        lam[S] = rng.uniform(-0.9 * lo[S], 0.9 * hi[S])
        margin = np.abs(rng.normal(0, zs, K)) + 1e-3 * zs
        b = -(A @ z_true) + np.where(code == CODE_FORWARD, margin, -margin)
        b[S] = -(A[S] @ z_true)
        zstar = z_true + A.T @ lam
        z, scratch = np.empty(3), make_solver_scratch()
        ok = _active_set(zstar, A, b, hi, lo, code.copy(), rng.uniform(-lo, hi), 1e-9, z,
                         scratch, ZSCALE_FLOOR)
        assert ok, scratch.fix
        np.testing.assert_allclose(z, z_true, rtol=0, atol=1e-7 * max(np.abs(z_true).max(), np.abs(zstar).max()))
        if len(S) > 1:
            conditioning.append(normalised)
    conditioning = np.array(conditioning)
    # both paths were exercised, and the range where a lower threshold fails
    assert np.sum(conditioning > DIRECT_MIN_GRAM) >= 200
    assert np.sum((conditioning > 1e-8) & (conditioning < 1e-6)) >= 50


def kkt_violation(z, lam, code, A, b, hi, lo, zstar):
    """Largest violation of the optimality conditions of F, relative to the problem's
    scales: stationarity z - z* + A^T lam = 0, and lam in the subdifferential of D_k at
    u_k (lam = hi for u > 0, -lo for u < 0, within [-lo, hi] for u = 0). They are
    sufficient for a convex F: a different check from the dual's iterate."""
    u = A @ z + b
    speed = np.abs(A).sum(axis=1) * max(np.abs(z).max(), np.abs(zstar).max()) + np.abs(b).max()
    pushes = np.abs(A.T) @ (hi + lo)
    worst = [np.max(np.abs(z - zstar + A.T @ lam) / pushes)]
    stick = code == CODE_STICK
    worst.append(np.max(np.abs(u[stick]) / speed[stick], initial=0.0))
    fwd, bwd = code == CODE_FORWARD, code == CODE_BACKWARD
    worst.append(np.max(np.maximum(-u[fwd], 0) / speed[fwd], initial=0.0))
    worst.append(np.max(np.maximum(u[bwd], 0) / speed[bwd], initial=0.0))
    worst.append(np.max(np.abs(lam[fwd] - hi[fwd]) / hi[fwd], initial=0.0))
    worst.append(np.max(np.abs(lam[bwd] + lo[bwd]) / lo[bwd], initial=0.0))
    bound = hi + lo
    worst.append(np.max(np.maximum(lam[stick] - hi[stick], 0) / bound[stick], initial=0.0))
    worst.append(np.max(np.maximum(-lo[stick] - lam[stick], 0) / bound[stick], initial=0.0))
    return max(worst)


@pytest.mark.parametrize("straight", [False, True])
def test_near_rest_problems_are_solved_exactly(straight):
    """A robot holding its posture while its targets drift: shape-driven speeds of
    1e-8 m/s, below the smoothing speed (1e-7 m/s), and hardly any momentum. The first
    smoothing cannot tell sliding rows from sticking ones there; the solve must still
    end exact, which takes the finer second smoothing."""
    rng = np.random.default_rng(11)
    for _ in range(20):
        A, b, hi, lo, zstar = random_problem(rng, straight, 1e-8)
        zstar *= 1e-3
        z, status, code, lam = kernel_solve(A, b, hi, lo, zstar)
        assert status != STATUS_SMOOTHED
        assert kkt_violation(z, lam, code, A, b, hi, lo, zstar) < 1e-9
        zd = dual_solution(A, b, hi, lo, zstar)
        assert objective(z, A, b, hi, lo, zstar) <= objective(zd, A, b, hi, lo, zstar) * (1 + 1e-12)


@pytest.mark.parametrize("noise", [1e-10, 1e-8, 1e-6, 1e-4, 1e-3, None])
def test_held_postures_end_every_step_exactly(noise):
    """Held postures (a random constant target per actuator plus Gaussian command noise of
    ``noise`` m every 0.1 s; None: uniformly random targets) over 20 robots x 20 s: every
    physics step's friction solve ends on an exact, KKT-checked solution, and the endings
    add up to the steps taken. The seeds include postures whose rows slide at 1e-12 m/s,
    which the solver resolved only through its last stage (STATUS_REPAIRED); before that
    stage, robot 8 at 1e-10 m ended on the smoothed fallback."""
    from earthworm_gym import RobotParams, simulate
    from earthworm_gym.physics.friction import STATUS_NAMES

    p = RobotParams.default()
    n, lo, hi, T = p.n_segments, p.length_contracted, p.length_relaxed, 200
    endings = dict.fromkeys(STATUS_NAMES, 0)
    for robot in range(20):
        rng = np.random.default_rng(robot)
        if noise is None:
            targets = rng.uniform(lo, hi, (T, n, 2))
        else:
            posture = rng.uniform(lo, hi, (1, n, 2))
            targets = np.clip(posture + noise * rng.standard_normal((T, n, 2)), lo, hi)
        traj = simulate(p, targets, 0.1, model="dynamic", record_every=p.substeps(0.1))
        for name, count in traj.friction_endings.items():
            endings[name] += count
    assert sum(endings.values()) == 20 * T * p.substeps(0.1)
    assert endings["smoothed"] == 0, endings
