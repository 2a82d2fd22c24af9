"""Friction fields: the lookup, the three identities, bad input, seeded resampling."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from helpers import step_alongside

from earthworm_gym import RobotParams, gaits, simulate
from earthworm_gym.envs import StraightEnv
from earthworm_gym.params import P_INERTIA
from earthworm_gym.physics.dynamics import dynamic_step, make_workspace
from earthworm_gym.physics.kinematics import head_frame_shape, inertia_and_shape_momentum
from earthworm_gym.simulate import relaxed_state
from earthworm_gym.terrain import (
    FrictionField,
    Gap,
    Gradient,
    Mixture,
    Patches,
    Stripes,
    terrain_from_spec,
)

P = RobotParams.default()


def _preset_targets(name: str = "rectilinear", seconds: float = 6.0) -> np.ndarray:
    return gaits.preset(name, P).targets(P, 0.1, seconds)


# ----------------------------------------------------------------------------- lookup
def test_bilinear_lookup_matches_hand_computed_values():
    # nodes at x = 1, 1.5, 2 and y = -1, -0.5: rows along y, columns along x
    f = FrictionField.from_array([[0.0, 1.0, 2.0], [4.0, 5.0, 8.0]], cell_size=0.5,
                                 origin=(1.0, -1.0), outside=0.7)
    assert f.extent == (1.0, 2.0, -1.0, -0.5)
    corners = f(np.array([1.0, 1.5, 2.0, 1.0, 2.0]), np.array([-1.0, -1.0, -1.0, -0.5, -0.5]))
    np.testing.assert_array_equal(corners, [0.0, 1.0, 2.0, 4.0, 8.0])
    # cell centres: the mean of the four corners
    centres = f(np.array([1.25, 1.75]), np.array([-0.75, -0.75]))
    np.testing.assert_allclose(centres, [(0 + 1 + 4 + 5) / 4, (1 + 2 + 5 + 8) / 4], rtol=0, atol=1e-15)
    # along an edge: linear; a quarter of the way from node (0, 0) to node (1, 0) in y
    assert f(1.0, -0.875) == pytest.approx(0.0 + 0.25 * 4.0, abs=1e-15)
    # outside the nodes' rectangle (also just past an edge, and NaN)
    out = f(np.array([0.99, 2.01, 1.5, 1.5, np.nan]), np.array([-0.75, -0.75, -1.01, -0.49, 0.0]))
    np.testing.assert_array_equal(out, [0.7] * 5)


def test_equal_nodes_give_exactly_their_value():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-2.0, 2.0, (2, 1000))
    for c in (1.0, 0.37, 2.5):
        f = FrictionField.from_array(np.full((9, 7), c), 0.5, origin=(-1.5, -2.0), outside=c)
        assert np.all(f(x, y) == c)
    assert np.all(FrictionField.uniform(0.3)(x, y) == 0.3)


# ----------------------------------------------------------------------------- identities
def test_field_of_ones_is_bit_identical_to_the_flat_floor():
    targets = _preset_targets("circular_left")
    ones = FrictionField.from_array(np.ones((41, 41)), 0.05, origin=(-1.0, -1.0))
    flat = simulate(P, targets, 0.1)
    field = simulate(P, targets, 0.1, terrain=ones)
    assert abs(flat.com_xy[-1] - flat.com_xy[0]).max() > 0.05  # it crawled, on the grid
    for name in ("com_xy", "com_velocity", "angular_velocity", "plate_xy", "dissipation"):
        np.testing.assert_array_equal(getattr(field, name), getattr(flat, name), err_msg=name)


def test_uniform_field_equals_scaled_coefficients():
    targets = _preset_targets("rectilinear")
    for c in (0.5, 1.7):
        scaled = P.replace(xi_tp=P.xi_tp * c, xi_tn=P.xi_tn * c, xi_n=P.xi_n * c)
        a = simulate(P, targets, 0.1, terrain=FrictionField.uniform(c))
        b = simulate(scaled, targets, 0.1)
        np.testing.assert_allclose(a.com_xy, b.com_xy, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.dissipation, b.dissipation, rtol=1e-9, atol=1e-12)
        assert not np.array_equal(a.com_xy, simulate(P, targets, 0.1).com_xy)  # c matters


def test_robot_over_a_gap_moves_freely():
    """Over a gap (factor 0) no plate has friction: a sliding robot keeps its velocity (free
    motion), where on the floor it stops; an actuated one keeps its centre of mass and its
    zero angular momentum (internal forces only)."""
    n = P.n_segments
    h = P.physics_dt
    p = P.to_array()
    gap = FrictionField.uniform(0.0)
    floor = FrictionField.uniform(1.0)
    for field, moves in ((gap, True), (floor, False)):
        body, plan = relaxed_state(P)
        body[3], body[4] = 0.05, -0.02  # sliding at 5.4 cm/s
        ws = make_workspace(n)
        for _ in range(400):  # 1 s
            dynamic_step(p, body, plan, h, ws, np.array(field.grid), np.array(field.geom))
        if moves:
            np.testing.assert_allclose(body[3:5], [0.05, -0.02], rtol=0, atol=1e-15)
            np.testing.assert_allclose(body[:2], relaxed_state(P)[0][:2] + [0.05, -0.02],
                                       rtol=0, atol=1e-12)
        else:
            np.testing.assert_array_equal(body[3:5], [0.0, 0.0])
    # actuated over the gap: the centre of mass stays, the angular momentum stays 0
    traj = simulate(P, _preset_targets("circular_left", 3.0), 0.1, terrain=gap)
    np.testing.assert_allclose(traj.com_xy - traj.com_xy[0], 0.0, rtol=0, atol=1e-15)
    assert np.ptp(traj.head_heading) > 0.01  # the shape changed the plates' headings
    cb, sb, bd = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
    q, qd = np.empty((n + 1, 2)), np.empty((n + 1, 2))
    for k in range(0, len(traj.time), 37):
        head_frame_shape(traj.lengths[k].ravel(), traj.length_rates[k].ravel(), P.plate_radius,
                         cb, sb, bd, q, qd)
        inertia, shape_momentum = inertia_and_shape_momentum(q, qd, bd, P.plate_mass,
                                                             p[P_INERTIA])
        assert abs(inertia * traj.angular_velocity[k] + shape_momentum) < 1e-15


def test_gap_band_under_some_plates_only():
    """A gap band under the robot: the plates over it read factor 0 in info, the others 1."""
    field = FrictionField.from_array(np.where(np.abs(np.arange(-100, 101) * 0.01 + 0.3) < 0.06,
                                              0.0, 1.0)[None, :].repeat(3, axis=0),
                                     0.01, origin=(-1.0, -0.01))
    env = gym.make("earthworm_gym/Straight-v0", terrain=field, start_heading=0.0)
    _, info = env.reset(seed=0)
    factors = np.array([info[f"friction_factor_{i}"] for i in range(1, P.n_segments + 2)])
    xs = env.unwrapped._robots.plate_xy[0, :, 0]
    np.testing.assert_array_equal(factors, np.where(np.abs(xs + 0.3) < 0.05, 0.0, 1.0))
    assert (factors == 0.0).any() and (factors == 1.0).any()
    env.close()


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("factors, cell, match", [
    ([[1.0, -0.1]], 0.1, "negative value"),
    ([[1.0, np.nan]], 0.1, "NaN or infinite"),
    ([[np.inf, 1.0]], 0.1, "NaN or infinite"),
    ([1.0, 2.0], 0.1, "2-D"),
    (np.ones((2, 2, 2)), 0.1, "2-D"),
    (np.ones((0, 3)), 0.1, "non-empty"),
    ([["a", "b"]], 0.1, "array of numbers"),
    ([[1.0]], 0.0, "cell_size .*must be > 0"),
    ([[1.0]], -1.0, "cell_size .*must be > 0"),
    ([[1.0]], np.nan, "cell_size .*must be finite"),
])
def test_bad_fields_raise_naming_the_problem(factors, cell, match):
    with pytest.raises(ValueError, match=match):
        FrictionField.from_array(factors, cell)


def test_bad_terrain_arguments_raise_and_leave_environments_usable():
    env = gym.make("earthworm_gym/Straight-v0", terrain="patches")
    env.reset(seed=1)
    for bad, match in [
        ("lava", "kind = 'lava'"),
        ({"kind": "patches", "densty": 1.0}, r"unknown patches argument\(s\) \['densty'\]"),
        ({"kind": "patches", "radius": (0.0, 0.1)}, "Patches.radius"),
        ({"kind": "stripes", "orientation": "diagonal"}, "Stripes.orientation"),
        ({"kind": "mixture", "of": []}, "mixture needs 'of'"),
        (3.0, "terrain must be None, a FrictionField"),
    ]:
        with pytest.raises(ValueError, match=match):
            gym.make("earthworm_gym/Straight-v0", terrain=bad)
    with pytest.raises(ValueError, match="terrain needs model = 'dynamic'"):
        gym.make("earthworm_gym/Straight-v0", terrain="gap", model="kinematic")
    with pytest.raises(ValueError, match="terrain must be a FrictionField or None"):
        simulate(P, _preset_targets(seconds=1.0), 0.1, terrain=Patches())
    obs, reward, *_ = env.step(env.action_space.sample())  # the first one still steps
    assert np.isfinite(obs).all() and np.isfinite(reward)
    env.close()


def test_mixture_needs_one_grid():
    with pytest.raises(ValueError, match="share half_size and cell_size"):
        Mixture(generators=(Patches(), Stripes(cell_size=0.1)))


# ----------------------------------------------------------------------------- generators
def test_generators_are_seeded_and_shaped_as_declared():
    for gen in (Patches(), Stripes(), Gradient(orientation="random"),
                Gap(half_size=2.0),
                terrain_from_spec({"kind": "mixture", "of": ["patches", "stripes"]})):
        a = gen.sample(np.random.default_rng(5), 0.3)
        b = gen.sample(np.random.default_rng(5), 0.3)
        c = gen.sample(np.random.default_rng(6), 0.3)
        assert a.grid.shape == gen.grid_shape
        np.testing.assert_array_equal(a.grid, b.grid)
        assert not np.array_equal(a.grid, c.grid), gen
        assert a.grid.min() >= 0.0 and np.isfinite(a.grid).all()


def test_generators_put_their_features_where_they_say():
    heading = 0.4
    u = np.array([np.cos(heading), np.sin(heading)])
    v = np.array([-u[1], u[0]])
    # a gap across the path: zero on its band ahead, background elsewhere along the path
    gap = Gap(width=(0.2, 0.2), distance=(1.0, 1.0), cell_size=0.01, half_size=2.0)
    field = gap.sample(np.random.default_rng(0), heading)
    s = np.array([0.5, 1.05, 1.15, 1.5])
    np.testing.assert_array_equal(field(s * u[0] + 0.3 * v[0], s * u[1] + 0.3 * v[1]),
                                  [1.0, 0.0, 0.0, 1.0])
    # a gradient along the path: factor[0] at the start, factor[1] from `length` on
    grad = Gradient(factor=(1.0, 0.2), length=2.0).sample(np.random.default_rng(0), heading)
    np.testing.assert_allclose(grad(np.array([0.0, 1.0, 3.0]) * u[0], np.array([0.0, 1.0, 3.0])
                                    * u[1]), [1.0, 0.6, 0.2], atol=1e-12)
    # stripes across a path along x: constant along each band (in y), alternating along x
    st = Stripes(width=0.5, factors=(0.3, 1.5)).sample(np.random.default_rng(0), 0.0)
    side = np.linspace(-1.0, 1.0, 9)
    for x0 in (0.13, 0.61, 1.37):
        assert np.ptp(st(np.full_like(side, x0), side)) == 0.0
    ahead = st(np.linspace(0.0, 3.0, 3001), np.zeros(3001))
    assert ahead.min() == 0.3 and ahead.max() == 1.5
    assert 0.4 < (ahead == 0.3).mean() < 0.6
    # patches: every disc's factor is inside its range, the background elsewhere
    pa = Patches(density=2.0, factor=(0.2, 0.5)).sample(np.random.default_rng(0))
    vals = np.unique(pa.grid)
    assert vals.max() == 1.0 and ((vals == 1.0) | ((vals >= 0.2) & (vals <= 0.5))).all()
    assert 0.05 < (pa.grid < 1.0).mean() < 0.6


# ----------------------------------------------------------------------------- environments
def test_seeded_terrain_resampling_is_repeatable_and_vector_equals_single():
    """Each robot draws its field per episode from its own seeded generator: the vector
    environment equals single environments seeded s, s + 1, ... through time-limit resets
    (observations, rewards, infos with the factors under the plates), and reruns repeat."""
    kw = {"terrain": {"kind": "mixture", "of": ["patches", "stripes"]}}
    n, limit = 3, 10
    fields = []
    for _ in range(2):
        vec = gym.make_vec("earthworm_gym/Straight-v0", n, vectorization_mode="vector_entry_point",
                           max_episode_steps=limit, autoreset_mode=AutoresetMode.SAME_STEP, **kw)
        singles = [StraightEnv(**kw) for _ in range(n)]
        obs, infos = vec.reset(seed=7)
        for i, env in enumerate(singles):
            o, info = env.reset(seed=7 + i)
            assert np.array_equal(obs[i], o)
            assert infos["friction_factor_1"][i] == info["friction_factor_1"]
        ends = step_alongside(vec, singles, limit, steps=25)
        assert ends["truncated"] == 2 * n  # two resets each: new fields drawn
        fields.append([f.grid.copy() for f in vec.unwrapped._robots.floor_fields])
        for i, env in enumerate(singles):
            np.testing.assert_array_equal(env._robots.floor_fields[0].grid, fields[-1][i])
            env.close()
        vec.close()
    for a, b in zip(*fields, strict=True):
        np.testing.assert_array_equal(a, b)
    assert len({f.tobytes() for f in fields[0]}) == n  # each robot its own draw


def test_terrain_changes_the_motion_and_shows_in_info_and_render():
    pytest.importorskip("pygame")
    env = gym.make("earthworm_gym/Straight-v0", terrain=FrictionField.uniform(0.0),
                   render_mode="rgb_array", start_heading=0.0)
    env.reset(seed=0)
    for _ in range(5):
        _, _, _, _, info = env.step(-np.ones(2 * P.n_segments))
    assert all(info[f"friction_factor_{i}"] == 0.0 for i in range(1, P.n_segments + 2))
    frame = env.render()
    env.close()
    flat = gym.make("earthworm_gym/Straight-v0", render_mode="rgb_array", start_heading=0.0)
    flat.reset(seed=0)
    for _ in range(5):
        flat.step(-np.ones(2 * P.n_segments))
    flat_frame = flat.render()
    flat.close()
    # the gap's colour fills the background where the flat floor shows its own
    assert (frame[5, 5] == (60, 60, 60)).all() and not (flat_frame[5, 5] == (60, 60, 60)).all()
