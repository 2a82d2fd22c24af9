"""Physics invariants of the dynamic model, the kinematic model and the actuator model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthworm_gym import RobotParams, gaits, metrics, simulate
from earthworm_gym.params import P_XI_N, P_XI_TN, P_XI_TP
from earthworm_gym.physics.actuator import actuator_state
from earthworm_gym.physics.friction import STATUS_NAMES
from earthworm_gym.physics.kinematics import (
    head_frame_shape,
    inertia_and_shape_momentum,
    plate_angles,
)
from earthworm_gym.physics.terrain import flat_floor
from earthworm_gym.simulate import Trajectory

P = RobotParams.default()
PRESETS = ("rectilinear", "circular_left", "circular_right", "sidewinding")


def shape_functions(params, s, sd):
    n = params.n_segments
    cb, sb, bd, beta = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
    q, qd = np.empty((n + 1, 2)), np.empty((n + 1, 2))
    head_frame_shape(s, sd, params.plate_radius, cb, sb, bd, q, qd)
    plate_angles(s, params.plate_radius, beta)
    np.testing.assert_allclose(cb, np.cos(beta), rtol=0, atol=1e-15)  # rotations stay exact
    np.testing.assert_allclose(sb, np.sin(beta), rtol=0, atol=1e-15)
    return beta, bd, q, qd


def random_shape(rng, params):
    return rng.uniform(params.length_contracted, params.length_relaxed, 2 * params.n_segments)


# ----------------------------------------------------------------------------- kinematics
@pytest.mark.parametrize("seed", range(5))
def test_shape_derivatives_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    s = random_shape(rng, P)
    sd = rng.normal(size=s.shape) * P.actuator_speed
    beta, bd, q, qd = shape_functions(P, s, sd)
    h = 1e-6
    bp, _, qp, _ = shape_functions(P, s + h * sd, np.zeros_like(sd))
    bm, _, qm, _ = shape_functions(P, s - h * sd, np.zeros_like(sd))
    np.testing.assert_allclose(bd, (bp - bm) / (2 * h), rtol=0, atol=1e-8)
    np.testing.assert_allclose(qd, (qp - qm) / (2 * h), rtol=0, atol=1e-9)
    # the inertia's rate too: d/dt I(s) = 2 m sum q . q_dot
    inertia_p, _ = inertia_and_shape_momentum(qp, qd, bd, P.plate_mass, P.inertia)
    inertia_m, _ = inertia_and_shape_momentum(qm, qd, bd, P.plate_mass, P.inertia)
    assert (inertia_p - inertia_m) / (2 * h) == pytest.approx(
        2 * P.plate_mass * float(np.sum(q * qd)), abs=1e-10)


@pytest.mark.parametrize("seed", range(5))
def test_trapezoids_close(seed):
    """Plates keep length 2r, and the actuator attachment points are a_j, b_j apart on
    parallel lines: every segment is the isosceles trapezoid of docs/model.md ("Body
    kinematics")."""
    rng = np.random.default_rng(100 + seed)
    s = random_shape(rng, P)
    beta, _, q, _ = shape_functions(P, s, np.zeros_like(s))
    r = P.plate_radius
    nrm = np.stack([-np.sin(beta), np.cos(beta)], axis=1)
    left = q + r * nrm
    right = q - r * nrm
    np.testing.assert_allclose(np.linalg.norm(left - right, axis=1), 2 * r, atol=1e-15)
    da = left[:-1] - left[1:]
    db = right[:-1] - right[1:]
    np.testing.assert_allclose(np.linalg.norm(da, axis=1), s[0::2], atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(db, axis=1), s[1::2], atol=1e-14)
    cross = da[:, 0] * db[:, 1] - da[:, 1] * db[:, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-15)
    # sign convention (departure from eq. 1.c): a shorter right side turns the front plate right
    bent = np.full_like(s, P.length_relaxed)
    bent[1] = P.length_contracted
    beta_b, _, _, _ = shape_functions(P, bent, np.zeros_like(s))
    assert beta_b[1] > 0.0  # rear plate rotated ccw = front plate cw relative to it


# ----------------------------------------------------------------------------- actuators
def test_actuator_profile_limits_and_arrival():
    vmax, amax = P.actuator_speed, P.actuator_accel
    for x0, v0, target in [(0.1, 0.0, 0.07), (0.07, 0.0, 0.1), (0.09, 0.05, 0.091),
                           (0.08, -0.08, 0.1), (0.1, 0.0, 0.0995)]:
        ts = np.linspace(0, 1.0, 20001)
        xs = np.array([actuator_state(x0, v0, target, t, vmax, amax) for t in ts])
        assert np.all(np.abs(xs[:, 1]) <= vmax + 1e-15)
        assert np.all(np.abs(xs[:, 2]) <= amax)
        assert xs[-1, 0] == target and xs[-1, 1] == 0.0
        # the velocity is the derivative of the length, the acceleration that of the velocity
        dt = ts[1] - ts[0]
        np.testing.assert_allclose(np.diff(xs[:, 0]) / dt, 0.5 * (xs[1:, 1] + xs[:-1, 1]),
                                   atol=2 * amax * dt)
        assert np.max(np.abs(np.diff(xs[:, 1]))) <= amax * dt * (1 + 1e-9)


def test_actuator_time_optimal_full_stroke():
    """From rest over the full stroke: accelerate to v_max, cruise, brake -- exact duration."""
    vmax, amax, d = P.actuator_speed, P.actuator_accel, P.stroke
    t_total = d / vmax + vmax / amax
    x_before = actuator_state(P.length_relaxed, 0.0, P.length_contracted, t_total - 1e-9, vmax, amax)
    x_after = actuator_state(P.length_relaxed, 0.0, P.length_contracted, t_total, vmax, amax)
    assert x_before[1] < 0.0
    assert x_after[0] == pytest.approx(P.length_contracted, abs=1e-15)
    assert x_after[1] == pytest.approx(0.0, abs=1e-12)


# ----------------------------------------------------------------------------- conservation
def frictionless(params):
    ph = params.to_array()
    ph[[P_XI_TP, P_XI_TN, P_XI_N]] = 0.0
    return ph


@pytest.mark.parametrize("name", PRESETS)
def test_no_friction_conserves_momentum(name):
    g = gaits.preset(name, P)
    tr = simulate(P, g.targets(P, 0.1, 20), 0.1, _phys=frictionless(P))
    assert np.max(np.linalg.norm(tr.com_xy - tr.com_xy[0], axis=1)) < 1e-9
    assert np.max(np.abs(tr.angular_momentum())) < 1e-12
    assert np.all(tr.dissipation == 0.0)


def test_rest_with_constant_actuators_is_exactly_still():
    tg = np.full((50, P.n_segments, 2), P.length_relaxed)
    tr = simulate(P, tg, 0.1, initial_pose=(0.3, -0.2, 0.7))
    assert np.all(tr.plate_xy == tr.plate_xy[0])
    assert np.all(tr.plate_heading == tr.plate_heading[0])
    assert np.all(tr.com_velocity == 0.0) and np.all(tr.angular_velocity == 0.0)


def test_stopped_robot_comes_to_rest_and_stays_exactly_still():
    g = gaits.preset("circular_left", P)
    moving = g.targets(P, 0.1, 2)
    hold = np.repeat(moving[-1:], 30, axis=0)  # freeze the last command: actuators settle
    tr = simulate(P, np.concatenate([moving, hold]), 0.1)
    moving_idx = np.flatnonzero((tr.com_velocity != 0).any(axis=1) | (tr.angular_velocity != 0))
    assert moving_idx.size > 10  # it did move
    first = moving_idx[-1] + 1  # first record of the final rest
    assert tr.time[first] < tr.time[-1] - 1.0  # at rest well before the end ...
    assert np.all(tr.plate_xy[first:] == tr.plate_xy[first])  # ... and exactly still after
    assert np.all(tr.lengths[first:] == tr.lengths[first])
    assert tr.smoothed_steps == 0


@pytest.mark.parametrize("seed", range(3))
def test_held_posture_with_drifting_targets_is_solved_exactly(seed):
    """A robot holding a random posture while its targets drift by 1.5e-9 m per control
    step (a deterministic policy that has learned to stand; each change re-plans the
    actuators, whose shape rates are then about 1e-8 m/s, below the friction smoothing
    speed): every friction solve must end exact, none on an inexact iterate."""
    rng = np.random.default_rng(seed)
    lo, hi = P.length_contracted, P.length_relaxed
    posture = rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo), (1, P.n_segments, 2))
    drift = 1.5e-9 * rng.standard_normal((150, P.n_segments, 2))
    tr = simulate(P, posture + drift, 0.1)
    assert tr.smoothed_steps == 0
    assert np.all(np.isfinite(tr.plate_xy))


@pytest.mark.parametrize("seed", range(2))
def test_random_targets_are_solved_exactly(seed):
    """Random actuator targets, a new one every control step (what an untrained policy
    commands): every physics step's friction solve ends exact."""
    rng = np.random.default_rng(100 + seed)
    lo, hi = P.length_contracted, P.length_relaxed
    tr = simulate(P, rng.uniform(lo, hi, (400, P.n_segments, 2)), 0.1)
    assert tr.smoothed_steps == 0


# ----------------------------------------------------------------------------- two plates
def two_plate_cycle(xi_tp, xi_tn, cycles=3):
    params = RobotParams.default(n_segments=1, xi_tp=xi_tp, xi_tn=xi_tn, actuator_speed=0.02,
                                 actuator_accel=0.5)
    half = 3.0  # s per half-cycle: far longer than the 1.5 s stroke
    dt = 0.1
    k = round(half / dt)
    one = np.concatenate([np.full((k, 1, 2), params.length_contracted),
                          np.full((k, 1, 2), params.length_relaxed)])
    tr = simulate(params, np.tile(one, (cycles, 1, 1)), dt, record_every=params.substeps(dt))
    return params, tr, k


def test_two_plate_robot_advances_by_the_stroke():
    params, tr, k = two_plate_cycle(0.15, 0.60)
    per_cycle = np.diff(tr.head_xy[:: 2 * k, 0])  # one record per control step
    assert per_cycle.shape == (3,)
    np.testing.assert_allclose(per_cycle, params.stroke, rtol=0.01)
    assert np.all(np.abs(tr.head_xy[:, 1]) < 1e-15) and np.all(tr.head_heading == 0.0)


def test_two_plate_robot_with_isotropic_friction_does_not_advance():
    _, tr, _ = two_plate_cycle(0.4, 0.4)
    assert np.max(np.abs(tr.com_xy[:, 0] - tr.com_xy[0, 0])) < 1e-12


def test_two_plate_robot_reversed_friction_goes_backwards():
    params, tr, k = two_plate_cycle(0.60, 0.15)
    disp = tr.head_xy[-1, 0] - tr.head_xy[0, 0]
    assert disp == pytest.approx(-3 * params.stroke, rel=0.01)


def test_static_friction_anchors_exactly():
    """While the segment contracts the rear plate is pulled forward and the front one
    must stick; while it extends the front plate is pushed forward and the rear sticks."""
    params, tr, k = two_plate_cycle(0.15, 0.60, cycles=2)
    for c in range(2):
        a = 2 * k * c
        front = tr.plate_xy[a:a + k + 1, 0, 0]
        rear = tr.plate_xy[a + k:a + 2 * k + 1, 1, 0]
        assert np.ptp(front) < 1e-9  # front anchored during contraction
        assert np.ptp(rear) < 1e-9  # rear anchored during extension
    assert tr.smoothed_steps == 0


# ----------------------------------------------------------------------------- integrators
@pytest.mark.parametrize("model", ["dynamic", "kinematic"])
def test_batched_control_intervals_equal_one_rollout_bit_for_bit(model):
    """step_batch, called once per control interval with the friction state carried over,
    gives exactly the trajectory simulate() computes in one rollout, for every robot of a
    batch with different targets and its own physics step (the warm start survives the
    interval boundaries; a robot's step is its own, as randomize_physics_dt draws it)."""
    from earthworm_gym.physics.dynamics import STEP_KERNELS, finish_deferred, make_contact_state
    from earthworm_gym.simulate import relaxed_state

    step_batch = STEP_KERNELS[model][0]
    rng = np.random.default_rng(7)
    T, B, n = 25, 3, P.n_segments
    targets = rng.uniform(P.length_contracted, P.length_relaxed, (B, T, n, 2))
    targets[0] = gaits.preset("circular_left", P).targets(P, 0.1, 3)[:T]
    n_sub = np.array([P.substeps(0.1), 2 * P.substeps(0.1), P.substeps(0.1) + 17])
    body0, plan0 = relaxed_state(P)
    body, plan = np.tile(body0, (B, 1)), np.tile(plan0, (B, 1, 1))
    phys = np.tile(P.to_array(), (B, 1))
    contact = make_contact_state(B, n)
    diss, bad = np.zeros(B), np.zeros(B, dtype=np.int64)
    s, sdot, beta = np.empty((B, 2 * n)), np.empty((B, 2 * n)), np.empty((B, n + 1))
    plate_xy, head = np.empty((B, n + 1, 2)), np.empty((B, 6))
    states = np.empty((T, B, 6))
    plates = np.empty((T, B, n + 1, 2))
    deferred = np.zeros(B, dtype=np.int64)
    for t in range(T):
        args = (phys, body, plan, np.ascontiguousarray(targets[:, t].reshape(B, 2 * n)),
                np.ones((B, 2 * n)), 0.1 / n_sub, n_sub, diss, bad, contact, s, sdot, beta,
                plate_xy, head, *flat_floor(B), deferred)
        if step_batch(*args):
            finish_deferred(*args)
        states[t] = body
        plates[t] = plate_xy
    for i in range(B):
        p_i = P.replace(physics_dt=0.1 / n_sub[i])  # whose substeps(0.1) is n_sub[i]
        assert p_i.substeps(0.1) == n_sub[i]
        tr = simulate(p_i, targets[i], 0.1, model=model, record_every=int(n_sub[i]))
        np.testing.assert_array_equal(tr.com_xy[1:], states[:, i, 0:2])
        np.testing.assert_array_equal(tr.com_velocity[1:], states[:, i, 3:5])
        # the observables step_batch writes are those of the recorded states
        np.testing.assert_array_equal(tr.plate_xy[1:], plates[:, i])


def test_kernels_by_model_and_floor_agree_bit_for_bit():
    """Each model has its own kernels (STEP_KERNELS, one argument list, so that the
    environments swap them) and the flat floor may be ``grids = geoms = None`` (compiled
    without the field lookup): the serial and parallel kernel of each model, on the flat
    floor passed either way, give the same bits; the kinematic kernels leave the friction
    solver's state as it was and report no inexact step."""
    import inspect

    from earthworm_gym.physics.dynamics import STEP_KERNELS, make_contact_state
    from earthworm_gym.simulate import relaxed_state

    signatures = {str(inspect.signature(k.py_func)) for pair in STEP_KERNELS.values() for k in pair}
    assert len(signatures) == 1
    rng = np.random.default_rng(3)
    B, n, T = 3, P.n_segments, 6
    targets = rng.uniform(P.length_contracted, P.length_relaxed, (T, B, 2 * n))
    body0, plan0 = relaxed_state(P)
    for model, kernels in STEP_KERNELS.items():
        runs = []
        for kernel in kernels:
            for floor in (flat_floor(B), (None, None, np.zeros(B, dtype=np.int64))):
                body, plan = np.tile(body0, (B, 1)), np.tile(plan0, (B, 1, 1))
                contact = make_contact_state(B, n)
                contact0 = contact.copy()
                diss, bad = np.zeros(B), np.full(B, -1, dtype=np.int64)
                obs = (np.empty((B, 2 * n)), np.empty((B, 2 * n)), np.empty((B, n + 1)),
                       np.empty((B, n + 1, 2)), np.empty((B, 6)))
                deferred = np.full(B, -1, dtype=np.int64)
                for t in range(T):
                    count = kernel(np.tile(P.to_array(), (B, 1)), body, plan, targets[t],
                                   np.ones((B, 2 * n)), np.full(B, 0.1 / 40), np.full(B, 40),
                                   diss, bad, contact, *obs, *floor, deferred)
                    assert count == 0 and (deferred == 0).all()  # no rare friction case
                assert (bad == 0).all()
                if model == "kinematic":
                    np.testing.assert_array_equal(contact, contact0)
                runs.append((body, plan, contact, diss, *obs))
        for other in runs[1:]:
            for a, b in zip(runs[0], other, strict=True):
                np.testing.assert_array_equal(a, b)
        assert np.abs(runs[0][0][:, :2]).max() > 1e-4  # the robots moved


def test_rare_friction_cases_deferred_to_the_whole_solve_bit_for_bit():
    """The step kernels and rollout are compiled without the friction solve's rare stages
    (dual Gauss-Seidel, repaired polishes, the smoothed last resort): a robot whose interval
    needs one is put back as it was and deferred, and finish_deferred runs its interval
    with the whole solve. The result must be that of the whole solve for every robot, bit
    for bit, in the serial and the parallel kernel, and in simulate(). Drive: the held
    posture of seed 8 with 1e-10 m of command noise, which reaches the repaired stage
    (test_friction.py), beside two robots on random targets that do not."""
    from earthworm_gym.physics.dynamics import (
        STEP_KERNELS,
        finish_deferred,
        make_contact_state,
        rollout,
    )
    from earthworm_gym.physics.friction import STATUS_NAMES
    from earthworm_gym.simulate import relaxed_state

    n, lo, hi, T, B = P.n_segments, P.length_contracted, P.length_relaxed, 200, 3
    rng = np.random.default_rng(8)
    posture = rng.uniform(lo, hi, (1, n, 2))
    held = np.clip(posture + 1e-10 * rng.standard_normal((T, n, 2)), lo, hi)
    rng = np.random.default_rng(0)
    targets = np.stack([rng.uniform(lo, hi, (T, n, 2)), held, rng.uniform(lo, hi, (T, n, 2))],
                       axis=1).reshape(T, B, 2 * n)
    n_sub = P.substeps(0.1)
    body0, plan0 = relaxed_state(P)
    floor = (None, None, np.zeros(B, dtype=np.int64))

    def run(kernel):
        body, plan = np.tile(body0, (B, 1)), np.tile(plan0, (B, 1, 1))
        out = (np.zeros(B), np.zeros(B, dtype=np.int64), make_contact_state(B, n),
               np.empty((B, 2 * n)), np.empty((B, 2 * n)), np.empty((B, n + 1)),
               np.empty((B, n + 1, 2)), np.empty((B, 6)))
        deferred = np.zeros(B, dtype=np.int64)
        trace, met = [], np.zeros(B, dtype=np.int64)
        for t in range(T):
            args = (np.tile(P.to_array(), (B, 1)), body, plan, targets[t], np.ones((B, 2 * n)),
                    np.full(B, 0.1 / n_sub), np.full(B, n_sub), *out, *floor, deferred)
            if kernel is None:  # the whole solve for every robot: finish_deferred alone
                deferred[:] = 1
                finish_deferred(*args)
            else:
                count = kernel(*args)
                assert count == deferred.sum()
                met += deferred
                kept, body_before = deferred == 0, body.copy()
                if count:  # it completes the deferred robots and leaves the others alone
                    finish_deferred(*args)
                    assert (deferred == 0).all()
                    assert np.array_equal(body_before[kept], body[kept])
                    assert not np.array_equal(body_before[~kept], body[~kept])
            trace.append(np.concatenate([body.ravel(), plan.ravel(),
                                         *(np.asarray(a, float).ravel() for a in out)]))
        return np.array(trace), met

    whole, _ = run(None)
    for kernel in STEP_KERNELS["dynamic"]:
        fast, met = run(kernel)
        assert met[1] > 0 and met[0] == met[2] == 0  # the held robot alone was deferred
        np.testing.assert_array_equal(fast, whole)
    # simulate(): the rollout stops at the rare case and simulate() runs it again, whole
    p = P.to_array()
    endings = np.zeros(len(STATUS_NAMES), dtype=np.int64)
    recs = [np.empty((T + 1, 6)), np.empty((T + 1, 2 * n)), np.empty((T + 1, 2 * n)),
            np.empty(T + 1)]
    body, plan = body0.copy(), plan0.copy()
    assert rollout(p, body, plan, held.reshape(T, 2 * n), 0.1 / n_sub, n_sub, n_sub, *recs,
                   None, None, endings, None)
    body, plan = body0.copy(), plan0.copy()
    assert not rollout(p, body, plan, held.reshape(T, 2 * n), 0.1 / n_sub, n_sub, n_sub,
                       *recs, None, None, endings, True)
    assert endings[STATUS_NAMES.index("repaired")] > 0
    tr = simulate(P, held, 0.1, model="dynamic", record_every=n_sub)
    np.testing.assert_array_equal(tr.com_xy, recs[0][:, :2])
    np.testing.assert_array_equal(tr.com_xy[1:], whole[:, 6 + 0:6 + 2])
    assert tr.friction_endings == dict(zip(STATUS_NAMES, endings.tolist(), strict=True))


@pytest.mark.parametrize("model", ["dynamic", "kinematic"])
def test_stack_workspace_kernels_equal_heap_workspace_steps_bit_for_bit(model):
    """The kernels keep their scratch arrays on the stack (physics/stack.py) so that the
    compiler can tell them apart; that must change no bit. Reference: the public per-step
    functions called one by one from Python with make_workspace's heap arrays (not
    inlined into any kernel), on random targets, with a robot of 3 segments (a shape the
    6-segment tests do not cover) and one of 6."""
    from earthworm_gym.physics.actuator import set_targets
    from earthworm_gym.physics.dynamics import (
        dynamic_step,
        kinematic_step,
        make_workspace,
        rollout,
        rollout_kinematic,
    )
    from earthworm_gym.simulate import relaxed_state

    rng = np.random.default_rng(11)
    for params in (P.replace(n_segments=3), P):
        n, T = params.n_segments, 12
        n_sub = params.substeps(0.1)
        h = 0.1 / n_sub
        targets = rng.uniform(params.length_contracted, params.length_relaxed, (T, 2 * n))
        p = params.to_array()
        body, plan = relaxed_state(params, (0.0, 0.0, 0.4))
        ws = make_workspace(n)
        grids, geoms, _ = flat_floor()
        ref = np.empty((T, 6))
        for t in range(T):
            set_targets(plan, targets[t], params.actuator_speed, params.actuator_accel,
                        np.ones(2 * n))
            for _ in range(n_sub):
                if model == "dynamic":
                    dynamic_step(p, body, plan, h, ws, grids[0], geoms[0], True)
                else:
                    kinematic_step(p, body, plan, h, ws)
            ref[t] = body
        body, plan = relaxed_state(params, (0.0, 0.0, 0.4))
        rec = np.empty((T + 1, 6))
        rec_s, rec_sd, rec_diss = np.empty((T + 1, 2 * n)), np.empty((T + 1, 2 * n)), np.empty(T + 1)
        if model == "dynamic":
            assert not rollout(p, body, plan, targets, h, n_sub, n_sub, rec, rec_s, rec_sd,
                               rec_diss, grids[0], geoms[0],
                               np.zeros(len(STATUS_NAMES), dtype=np.int64), None)
        else:
            rollout_kinematic(p, body, plan, targets, h, n_sub, n_sub, rec, rec_s, rec_sd,
                              rec_diss)
        np.testing.assert_array_equal(rec[1:], ref)
        assert np.abs(ref[-1, :2]).max() > 1e-3  # it moved: the comparison is not of rest states


def test_more_segments_than_the_kernels_hold_raise():
    from earthworm_gym.params import MAX_SEGMENTS
    from earthworm_gym.physics.dynamics import make_contact_state, step_batch

    assert P.replace(n_segments=MAX_SEGMENTS).n_segments == MAX_SEGMENTS
    with pytest.raises(ValueError, match=f"n_segments = {MAX_SEGMENTS + 1}: must be in "
                                         rf"\[1, {MAX_SEGMENTS}\]"):
        P.replace(n_segments=MAX_SEGMENTS + 1)
    # the kernels check the arrays they are given: no write beyond the stack workspace
    B, n = 1, MAX_SEGMENTS + 1
    with pytest.raises(ValueError, match=rf"\[1, {MAX_SEGMENTS}\] \(earthworm_gym.params.MAX_SEGMENTS"):
        step_batch(np.tile(P.to_array(), (B, 1)), np.zeros((B, 6)), np.zeros((B, 2 * n, 12)),
                   np.zeros((B, 2 * n)), np.ones((B, 2 * n)), np.full(B, 0.0025),
                   np.ones(B, dtype=np.int64), np.zeros(B),
                   np.zeros(B, dtype=np.int64), make_contact_state(B, n), np.empty((B, 2 * n)),
                   np.empty((B, 2 * n)), np.empty((B, n + 1)), np.empty((B, n + 1, 2)),
                   np.empty((B, 6)), *flat_floor(B), np.zeros(B, dtype=np.int64))
    # and the per-robot physics steps: one per robot, each > 0 s and >= 1 step
    B, n = 2, P.n_segments
    for h, n_sub in ((np.full(1, 0.0025), np.ones(1, dtype=np.int64)),
                     (np.array([0.0025, 0.0]), np.ones(2, dtype=np.int64)),
                     (np.full(2, 0.0025), np.array([1, 0]))):
        with pytest.raises(ValueError, match=r"physics steps: h \(B,\) > 0 s and n_sub"):
            step_batch(np.tile(P.to_array(), (B, 1)), np.zeros((B, 6)),
                       np.zeros((B, 2 * n, 12)), np.zeros((B, 2 * n)), np.ones((B, 2 * n)),
                       h, n_sub, np.zeros(B), np.zeros(B, dtype=np.int64),
                       make_contact_state(B, n), np.empty((B, 2 * n)), np.empty((B, 2 * n)),
                       np.empty((B, n + 1)), np.empty((B, n + 1, 2)), np.empty((B, 6)),
                       *flat_floor(B), np.zeros(B, dtype=np.int64))


@pytest.mark.parametrize("name", ["rectilinear", "circular_left"])
def test_default_and_explicit_integrators_agree(name):
    g = gaits.preset(name, P)
    tg = g.targets(P, 0.5, 5)
    d = simulate(P, tg, 0.5)
    e = simulate(P, tg, 0.5, model="explicit", validation_eps=1e-4)
    disp_d = d.head_xy[-1] - d.head_xy[0]
    disp_e = e.head_xy[-1] - e.head_xy[0]
    assert np.linalg.norm(disp_d - disp_e) < 0.01 * np.linalg.norm(disp_d)


@pytest.mark.parametrize("name", PRESETS)
def test_halving_the_step_changes_per_period_displacement_below_half_percent(name):
    g = gaits.preset(name, P)
    fine = P.replace(physics_dt=P.physics_dt / 2)
    out = []
    for params in (P, fine):
        tr = simulate(params, g.targets(params, 0.1, 8), 0.1, record_every=1)
        out.append(metrics.per_period(tr, g.period)["mean_displacement"])
    assert abs(out[1] - out[0]) < 0.005 * abs(out[1])


# ----------------------------------------------------------------------------- symmetry
@pytest.mark.parametrize("model", ["dynamic", "kinematic"])
def test_circular_right_mirrors_circular_left(model):
    left = simulate(P, gaits.preset("circular_left", P).targets(P, 0.1, 6), 0.1, model=model)
    right = simulate(P, gaits.preset("circular_right", P).targets(P, 0.1, 6), 0.1, model=model)
    np.testing.assert_allclose(right.plate_xy[..., 0], left.plate_xy[..., 0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(right.plate_xy[..., 1], -left.plate_xy[..., 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(right.plate_heading, -left.plate_heading, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", ["circular_left", "sidewinding"])
def test_motion_does_not_depend_on_the_plate_mass(name):
    """Every plate has the same mass m, Coulomb friction is proportional to m g and the
    inertia (M = N m, J = m r^2 / 3) to m, so m cancels from the equations of motion: a
    heavier robot moves the same way, only the friction work scales with m."""
    targets = gaits.preset(name, P).targets(P, 0.1, 3)
    light = simulate(P, targets, 0.1)
    heavy = simulate(P.replace(plate_mass=3.7 * P.plate_mass), targets, 0.1)
    np.testing.assert_allclose(heavy.plate_xy, light.plate_xy, rtol=0, atol=1e-12)
    np.testing.assert_allclose(heavy.plate_heading, light.plate_heading, rtol=0, atol=1e-12)
    np.testing.assert_allclose(heavy.dissipation, 3.7 * light.dissipation, rtol=1e-9, atol=1e-15)
    # ... and a mass that does not scale the rotational inertia does change the motion
    other = simulate(P.replace(plate_mass=3.7 * P.plate_mass, plate_inertia=P.inertia), targets, 0.1)
    assert np.max(np.abs(other.plate_heading - light.plate_heading)) > 1e-6


@pytest.mark.parametrize("model", ["dynamic", "kinematic"])
@pytest.mark.parametrize("name", ["circular_left", "sidewinding"])
def test_scaling_every_length_and_gravity_scales_the_motion(name, model):
    """Dimensional analysis: with time kept, multiplying every length of the robot (plate
    radius, actuator limits), the actuator speed and acceleration limits, gravity and the
    smoothing speed by one factor k multiplies every trajectory by k, leaves the angles
    alone and multiplies the friction work (m g xi x distance) by k^2. A constant with
    hidden units in a kernel would break it."""
    k = 2.5
    big = P.replace(plate_radius=k * P.plate_radius, length_relaxed=k * P.length_relaxed,
                    length_contracted=k * P.length_contracted, actuator_speed=k * P.actuator_speed,
                    actuator_accel=k * P.actuator_accel, gravity=k * P.gravity,
                    friction_smoothing=k * P.friction_smoothing)
    small = simulate(P, gaits.preset(name, P).targets(P, 0.1, 3), 0.1, model=model)
    large = simulate(big, gaits.preset(name, big).targets(big, 0.1, 3), 0.1, model=model)
    np.testing.assert_allclose(large.plate_xy, k * small.plate_xy, rtol=0, atol=1e-11)
    np.testing.assert_allclose(large.plate_heading, small.plate_heading, rtol=0, atol=1e-11)
    np.testing.assert_allclose(large.dissipation, k**2 * small.dissipation, rtol=1e-10, atol=1e-15)
    assert np.max(np.abs(small.plate_xy[-1] - small.plate_xy[0])) > 0.05  # it did move


@pytest.mark.parametrize("model", ["dynamic", "kinematic"])
def test_rectilinear_moves_straight(model):
    tr = simulate(P, gaits.preset("rectilinear", P).targets(P, 0.1, 5), 0.1, model=model)
    assert np.max(np.abs(tr.plate_xy[..., 1])) < 1e-15
    assert np.max(np.abs(tr.plate_heading)) < 1e-15
    assert tr.head_xy[-1, 0] - tr.head_xy[0, 0] > 0.1


def test_kinematic_model_turns_about_one_bend_angle_per_period():
    """docs/model.md ("Kinematic model"): the kinematic model turns {1,0,1|1} by about
    (n2 - n3) theta_0 per period, several times more than the dynamic model."""
    g = gaits.preset("circular_left", P)
    theta0 = 2 * math.asin(P.stroke / (4 * P.plate_radius))
    kin = simulate(P, g.targets(P, 0.1, 6), 0.1, model="kinematic")
    dyn = simulate(P, g.targets(P, 0.1, 6), 0.1)
    dk = metrics.heading_change_per_period(kin, g.period)
    dd = metrics.heading_change_per_period(dyn, g.period)
    assert dk == pytest.approx(theta0, rel=0.1)
    assert dk > 2.5 * dd > 0


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "field, value",
    [("n_segments", 0), ("plate_radius", 0.0), ("plate_radius", -0.1), ("plate_mass", 0.0),
     ("plate_inertia", -1.0), ("xi_tp", 0.0), ("xi_tn", -0.1), ("xi_n", 0.0), ("gravity", 0.0),
     ("actuator_speed", 0.0), ("actuator_accel", -2.0), ("length_relaxed", float("nan")),
     ("length_contracted", float("inf")), ("gait_state_duration", 0.0), ("physics_dt", 0.0),
     ("n_segments", 2.5)],
)
def test_invalid_parameters_raise(field, value):
    with pytest.raises(ValueError, match=field):
        P.replace(**{field: value})


def test_invalid_stroke_and_limits_raise():
    with pytest.raises(ValueError, match="length_contracted"):
        P.replace(length_contracted=0.1, length_relaxed=0.1)
    with pytest.raises(ValueError, match="4 \\* plate_radius"):
        P.replace(plate_radius=0.0075)  # stroke 0.03 m = 4 r
    with pytest.raises(ValueError, match="unknown"):
        P.replace(plate_size=1.0)


def test_a_robot_file_may_leave_a_field_to_its_override(tmp_path):
    """from_yaml's overrides may give a field the file lacks (it is a field, not unknown);
    without it the field is named missing; a key that is no field is named unknown, as
    any key type is."""
    import yaml

    data = P.to_dict()
    del data["plate_mass"]
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    assert RobotParams.from_yaml(path, plate_mass=P.plate_mass) == P
    with pytest.raises(ValueError, match=r"missing robot parameter\(s\) \['plate_mass'\]"):
        RobotParams.from_yaml(path)
    with pytest.raises(ValueError, match=r"unknown robot parameter override\(s\) \['plate_size'\]"):
        RobotParams.from_yaml(path, plate_size=0.1)
    with pytest.raises(ValueError, match=r"unknown robot parameter\(s\) \[1\]"):
        RobotParams.from_dict({**P.to_dict(), 1: 0.5})


@pytest.mark.parametrize(
    "targets, match",
    [(np.full((5, 6), 0.08), "shape"), (np.full((5, 5, 2), 0.08), "shape"),
     (np.full((0, 6, 2), 0.08), "shape"), (np.full((5, 6, 2), np.nan), "NaN"),
     (np.full((5, 6, 2), 0.101), "length_contracted, length_relaxed"),
     (np.full((5, 6, 2), 0.069), "length_contracted, length_relaxed")],
)
def test_malformed_targets_raise(targets, match):
    with pytest.raises(ValueError, match=match):
        simulate(P, targets, 0.1)


def test_bad_simulate_arguments_raise():
    tg = np.full((3, 6, 2), 0.09)
    with pytest.raises(ValueError, match="dt_control"):
        simulate(P, tg, 0.0)
    with pytest.raises(ValueError, match="model"):
        simulate(P, tg, 0.1, model="quasi-static")
    with pytest.raises(ValueError, match="record_every"):
        simulate(P, tg, 0.1, record_every=0)
    with pytest.raises(ValueError, match="initial_pose"):
        simulate(P, tg, 0.1, initial_pose=(0.0, float("nan"), 0.0))


def _friction_test_run(which: str) -> tuple[RobotParams, Trajectory]:
    """The default robot driven for the friction-energy tests, every physics step recorded:
    the rectilinear preset, the 0.8 s square wave, or random targets (which turn it)."""
    params = RobotParams.default()
    dt = 0.1
    if which == "rectilinear":
        targets = gaits.preset("rectilinear", params).targets(params, dt, 3)
    elif which == "square_wave":
        g = gaits.SegmentGait(period=0.8, phases=(0.0,) * params.n_segments,
                              duties=(0.5,) * params.n_segments)
        targets = g.targets(params, dt, 12)
    else:
        rng = np.random.default_rng(5)
        targets = rng.uniform(params.length_contracted, params.length_contracted + params.stroke,
                              (90, params.n_segments, 2))
    return params, simulate(params, targets, dt, record_every=1)


@pytest.mark.parametrize("which", ["rectilinear", "square_wave", "random"])
def test_friction_energy_splits_by_the_direction_plates_slide(which):
    """Coulomb friction in each plate's frame: the recorded friction energy equals
    ``m g (xi_tp f + xi_tn b + xi_n s)`` summed over the plates and physics steps, with
    ``f``, ``b``, ``s`` the step's forward, backward and sideways slide in the plate's frame
    at the step's start (what benchmarks/command_slip.py reports). Exact for the straight
    gaits, whose plates do not turn; within 1e-3 for random targets, whose do a little.
    ``Trajectory.plate_slides`` gives the slides."""
    params, tr = _friction_test_run(which)
    along, across = tr.plate_slides()  # (K-1, N) m each
    d = np.diff(tr.plate_xy, axis=0)  # the same displacements in the world frame
    assert np.allclose(np.hypot(along, across), np.linalg.norm(d, axis=2), rtol=0, atol=1e-15)
    split = params.plate_mass * params.gravity * (
        params.xi_tp * np.clip(along, 0.0, None).sum()
        + params.xi_tn * np.clip(-along, 0.0, None).sum() + params.xi_n * np.abs(across).sum())
    energy = tr.dissipation[-1] - tr.dissipation[0]
    assert energy > 0.01  # J: the plates slid
    assert split == pytest.approx(energy, rel=1e-3 if which == "random" else 1e-9)
    if which != "random":
        assert np.abs(across).max() < 1e-12  # straight: nothing slides sideways


@pytest.mark.parametrize("which", ["rectilinear", "square_wave", "random"])
def test_friction_work_bounds_the_cost_of_transport_below(which):
    """Sliding plate i dissipates at least xi_min W_i per metre it slides (xi_min the
    smallest of the forward, backward and lateral coefficients), and a sticking plate does
    not move, so the friction energy is at least xi_min sum_i W_i |path_i| >= xi_min M g
    |centre-of-mass displacement|: no gait, learned or hand-designed, has a cost of
    transport under xi_min (0.15, the forward coefficient: docs/results.md, "The energy
    frontier"). Checked on the recorded plate paths too (the tighter bound)."""
    params, tr = _friction_test_run(which)
    xi_min = params.xi_min
    assert xi_min == min(params.xi_tp, params.xi_tn, params.xi_n)
    weight = params.plate_mass * params.gravity  # every plate alike
    paths = np.linalg.norm(np.diff(tr.plate_xy, axis=0), axis=2).sum(axis=0)  # (N,) m
    energy = tr.dissipation[-1] - tr.dissipation[0]
    assert energy >= xi_min * weight * float(paths.sum()) * (1 - 1e-6)
    displacement = np.linalg.norm(tr.com_xy[-1] - tr.com_xy[0])
    assert displacement > 1e-3  # every one of these gaits moves the robot
    assert energy / (params.total_mass * params.gravity * displacement) >= xi_min
