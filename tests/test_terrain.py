"""Friction fields: the lookup, the three identities, bad input, seeded resampling, draws
computed on the fly (bit for bit their grids) and the floor's memory."""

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
from earthworm_gym.physics.friction import CODE_FREE
from earthworm_gym.physics.kinematics import head_frame_shape, inertia_and_shape_momentum
from earthworm_gym.physics.terrain import (
    G_INV_CELL,
    G_KIND,
    G_NODES,
    G_P0,
    G_P1,
    GEOM_SIZE,
    field_fits,
    node_factors,
)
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
            dynamic_step(p, body, plan, h, ws, np.array(field.grid), np.array(field.geom),
                         True)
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


@pytest.mark.parametrize("width, seed", [(0.2, 0), (0.3, 0), (0.3, 6)])
def test_plates_regain_friction_after_a_gap(width, seed):
    """The square wave across a gap band: no friction row stays free (``CODE_FREE``, no
    friction) once its plate is off the gap, and beyond it the robot crawls at its
    flat-floor speed (the gap's last 10 s against the flat floor's, within 1 %). The warm
    start once carried the free rows off the gap: the robot then slid on frictionless
    plates for the rest of the episode, at 110-116 mm/s instead of about 142. (A row's code
    is from the start of the control period's last physics step, the factor in info from
    its end: a plate counts as off the gap when it was at the previous step's end too.)"""
    spec = {"kind": "gap", "width": (width, width), "distance": (0.3, 0.6),
            "orientation": "across"}
    n = P.n_segments
    speeds = []
    for terrain in (spec, None):
        env = gym.make("earthworm_gym/Straight-v0", terrain=terrain).unwrapped
        _, info = env.reset(seed=seed)
        distance, crossed = [], 0
        previous = np.zeros(n + 1)
        for k in range(300):
            *_, info = env.step(np.full(2 * n, -1.0 if k % 8 < 4 else 1.0, dtype=np.float32))
            distance.append(info["forward_distance"])
            if terrain is None:
                continue
            factors = np.array([info[f"friction_factor_{i}"] for i in range(1, n + 2)])
            codes = env.robots.contact[0, :2 * (n + 1)]
            crossed += bool(np.any(factors == 0.0))
            off_gap = np.repeat((factors > 0.0) & (previous > 0.0), 2)
            assert not np.any((codes == CODE_FREE) & off_gap), k
            previous = factors
        assert terrain is None or crossed > 0  # the robot did cross the gap
        speeds.append((distance[-1] - distance[199]) / 10.0)
    assert abs(speeds[0] / speeds[1] - 1.0) < 0.01, speeds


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


#: the generators whose draws the kernels compute on the fly, each kind and orientation,
#: dense and sparse patches, coarse and fine lattices, a background other than 1
DRAWN = (Patches(), Patches(density=3.0, radius=(0.02, 0.6), half_size=2.0, cell_size=0.03),
         Patches(density=0.2, radius=(0.3, 1.5), half_size=1.0, cell_size=0.11, background=0.6),
         Stripes(), Stripes(width=0.17, orientation="random", half_size=2.0, cell_size=0.013),
         Gradient(), Gradient(orientation="along", factor=(0.2, 1.7), background=0.4),
         Gap(), Gap(orientation="random", width=(0.05, 0.3), half_size=1.5),
         terrain_from_spec({"kind": "mixture", "of": ["patches", "stripes"]}))


def _bilinear_on_grid(field: FrictionField, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The lookup on an explicit grid, in NumPy, with the kernels' arithmetic before the
    fields were computed on the fly (``physics.terrain.field_factor`` on a stored grid):
    the reference the on-the-fly nodes must reproduce bit for bit."""
    grid, geom = field.grid, field.geom
    ny, nx = grid.shape
    x0, y0 = field.origin
    u = (x - x0) * (1.0 / field.cell_size)
    v = (y - y0) * (1.0 / field.cell_size)
    assert geom[G_INV_CELL] == 1.0 / field.cell_size  # the header's 1 / cell, as read
    inside = (u >= 0.0) & (v >= 0.0) & (u <= nx - 1) & (v <= ny - 1)
    ui, vi = np.where(inside, u, 0.0), np.where(inside, v, 0.0)
    i = np.minimum(np.floor(ui).astype(np.int64), max(nx - 2, 0))
    j = np.minimum(np.floor(vi).astype(np.int64), max(ny - 2, 0))
    tx, ty = ui - i, vi - j
    i1, j1 = np.minimum(i + 1, nx - 1), np.minimum(j + 1, ny - 1)
    a = grid[j, i] + tx * (grid[j, i1] - grid[j, i])
    b = grid[j1, i] + tx * (grid[j1, i1] - grid[j1, i])
    return np.where(inside, a + ty * (b - a), field.outside)


def _probe_points(gen, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Points over and around the lattice: uniform ones, the nodes themselves, points
    along the edges and just outside them (m)."""
    rng = np.random.default_rng(seed)
    L, h = gen.half_size, gen.cell_size
    x, y = rng.uniform(-1.2 * L, 1.2 * L, (2, 20_000))
    nodes = -L + h * rng.integers(0, gen.grid_shape[0], (2, 2000))
    edge = np.full(500, L)
    along = rng.uniform(-L, L, 500)
    xs = np.concatenate([x, nodes[0], edge, -edge, along, along, edge + 1e-9])
    ys = np.concatenate([y, nodes[1], along, along, edge, -edge, along])
    return xs, ys


@pytest.mark.parametrize("gen", DRAWN, ids=lambda g: type(g).__name__)
def test_a_draw_computes_its_grid_bit_for_bit(gen):
    """The kernels' factors of a draw (its header and payload, no grid) equal, bit for
    bit, the bilinear lookup on the explicit grid of the same draw (``sample``'s field,
    ``FrictionField.grid``) at many points, and its nodes equal that grid."""
    featured = 0
    for seed in range(4):
        draw = gen.draw(np.random.default_rng(seed), 0.7 * seed)
        field = gen.sample(np.random.default_rng(seed), 0.7 * seed)
        assert draw.nbytes < 64_000
        nodes = np.empty(field.grid.shape)
        node_factors(draw.payload[:, None], draw.geom, nodes)
        assert np.array_equal(nodes, field.grid)
        assert np.array_equal(draw.field().grid, field.grid)
        x, y = _probe_points(gen, seed + 10)
        on_the_fly = draw(x, y)
        assert np.array_equal(on_the_fly, _bilinear_on_grid(field, x, y))
        assert np.array_equal(on_the_fly, field(x, y))
        featured += len(np.unique(on_the_fly)) > 2  # features, not only the background
    assert featured >= 2


#: Discs of the default Patches lattice (5 cm cells from -6 m) whose edge passes through
#: node (NODE_ROW, i) so closely that the node is within the radius but outside the
#: disc's node index range (rounding): the grid leaves it the background.
EDGE_DISCS = ((18, -4.887345952159945, 0.21265404784005448),
              (121, 0.2458993121968004, 0.19589931219679968),
              (86, -1.8143738782151886, 0.11437387821518843))
NODE_ROW = 100


def test_patches_keep_the_grids_node_ranges_at_a_discs_edge():
    gen = Patches()
    L, h = gen.half_size, gen.cell_size
    y = -L + h * NODE_ROW
    discs = [(cx, y, r, 0.5) for _, cx, r in EDGE_DISCS]
    draw = gen.of_discs(discs)
    grid = draw.field().grid
    nodes = np.empty(gen.grid_shape)
    node_factors(draw.payload[:, None], draw.geom, nodes)
    assert np.array_equal(nodes, grid)
    for i, cx, r in EDGE_DISCS:
        x = -L + h * i
        assert (x - cx) ** 2 <= r * r  # within the radius ...
        assert grid[NODE_ROW, i] == gen.background  # ... outside the range: not covered
        assert (grid[NODE_ROW] == 0.5).any()  # the disc covers its other nodes
        probe = np.array([x, x + 0.3 * h, x - 0.3 * h])
        assert np.array_equal(draw(probe, np.full(3, y)), _bilinear_on_grid(draw.field(), probe, np.full(3, y)))


def test_a_header_that_reads_past_its_payload_is_refused():
    """The kernels index a draw's payload as its header says, without bounds checks: the
    step refuses a header whose discs or bin table do not fit (field_fits)."""
    env = StraightEnv(terrain=Patches())
    env.reset(seed=0)
    robots = env._robots
    good = robots.geoms.copy()
    assert field_fits(robots.grids[0], robots.geoms[0])
    for column, change in ((G_P0, 1000.0), (G_P1, 1.0), (G_KIND, 9.0), (G_NODES, 100.0)):
        robots.geoms[:] = good
        robots.geoms[0, column] += change
        assert not field_fits(robots.grids[0], robots.geoms[0])
        with pytest.raises(ValueError, match="field_fits"):
            env.step(np.zeros(2 * P.n_segments))
    robots.geoms[:] = good
    env.step(np.zeros(2 * P.n_segments))
    env.close()


#: A terrain generator's floor: the vector environment's ``grids`` and ``geoms`` (the
#: kernels' floor arrays) take at most this many bytes a robot with every built-in
#: generator (defaults). A robot's draw is a header of GEOM_SIZE numbers (104 bytes);
#: patches add 4 numbers a disc (the default draws about 144 on its 12 m square) and the
#: table of the discs by bin, about 9 kB; every robot's row is as long as the longest
#: draw. A grid per robot took 2.9 MB a robot with the gap (601 x 601 nodes), 740 MB at
#: 256 robots, and 0.46 MB with the others (241 x 241 nodes), 119 MB at 256.
FLOOR_BYTES_PER_ROBOT = 12_000
#: ... and with the kinds computed from the header alone (gap, stripes, gradient): the
#: header and one unread payload number
HEADER_BYTES_PER_ROBOT = (GEOM_SIZE + 1) * 8


@pytest.mark.parametrize("terrain", ["gap", "stripes", "gradient", "patches", "StraightTerrain-v0"])
def test_terrain_memory_at_256_robots_stays_within_its_bound(terrain):
    """256 robots on a generator's draws: the floor arrays stay within their bound (no
    grid per robot), and the factors under every robot's plates are those of the explicit
    grid of its draw."""
    B = 256
    if terrain == "StraightTerrain-v0":
        vec = gym.make_vec("earthworm_gym/StraightTerrain-v0", B,
                           vectorization_mode="vector_entry_point")
    else:
        vec = gym.make_vec("earthworm_gym/Straight-v0", B, vectorization_mode="vector_entry_point",
                           terrain=terrain)
    vec.reset(seed=0)
    robots = vec.unwrapped._robots
    used = robots.grids.nbytes + robots.geoms.nbytes
    bound = HEADER_BYTES_PER_ROBOT if terrain in ("gap", "stripes", "gradient") \
        else FLOOR_BYTES_PER_ROBOT
    assert used <= B * bound, (used, B * bound)
    gens = getattr(robots.terrain, "generators", (robots.terrain,))
    grid_bytes = 8 * min(int(np.prod(g.grid_shape)) for g in gens)
    assert used * 30 < B * grid_bytes  # a grid per robot: 30 times more at least
    rng = np.random.default_rng(0)
    for _ in range(5):
        _, _, _, _, infos = vec.step(rng.uniform(-1.0, 1.0, (B, 2 * P.n_segments)))
    factors = np.stack([infos[f"friction_factor_{k}"] for k in range(1, P.n_segments + 2)], 1)
    for i in range(0, B, 17):
        field = robots.floor_of(i).field()
        xy = robots.plate_xy[i]
        assert np.array_equal(robots.plate_friction[i], _bilinear_on_grid(field, xy[:, 0], xy[:, 1]))
        assert np.array_equal(factors[i], robots.plate_friction[i])
    vec.close()


#: draws whose features lie under the plates from the first steps
UNDER_THE_PLATES = (Patches(density=40.0, radius=(0.01, 0.05)), Stripes(width=0.04),
                    Gradient(length=0.1, factor=(1.0, 0.1), orientation="random"),
                    Gap(width=(0.02, 0.04), distance=(0.01, 0.02)))


@pytest.mark.parametrize("gen", UNDER_THE_PLATES, ids=lambda g: type(g).__name__)
def test_a_drawn_floor_moves_the_robot_as_its_explicit_grid_does(gen):
    """An environment on a generator (each episode's draw computed on the fly in the
    dynamics kernels) steps bit for bit as one on the explicit grid of the same draw."""
    drawn = StraightEnv(terrain=gen)
    obs_a, _ = drawn.reset(seed=3)
    explicit = StraightEnv(terrain=drawn._robots.floor_of(0).field())
    obs_b, _ = explicit.reset(seed=3)
    assert np.array_equal(obs_a, obs_b)
    rng = np.random.default_rng(1)
    seen = set()
    for _ in range(30):
        action = rng.uniform(-1.0, 1.0, 2 * P.n_segments)
        obs_a, reward_a, *_, info_a = drawn.step(action)
        obs_b, reward_b, *_, info_b = explicit.step(action)
        assert np.array_equal(obs_a, obs_b) and reward_a == reward_b
        assert info_a.keys() == info_b.keys()
        assert all(np.array_equal(info_a[key], info_b[key]) for key in info_a)
        seen.update(info_a[f"friction_factor_{k}"] for k in range(1, P.n_segments + 2))
    assert len(seen) > 3  # the plates met the features
    drawn.close()
    explicit.close()


# ----------------------------------------------------------------------------- environments
@pytest.mark.parametrize("extra", [{}, {"observe_floor": True, "observation_history": 2}])
def test_seeded_terrain_resampling_is_repeatable_and_vector_equals_single(extra):
    """Each robot draws its field per episode from its own seeded generator: the vector
    environment equals single environments seeded s, s + 1, ... through time-limit resets
    (observations, rewards, infos with the factors under the plates), and reruns repeat;
    also with the floor observed (``observe_floor``) over a history of frames."""
    kw = {"terrain": {"kind": "mixture", "of": ["patches", "stripes"]}, **extra}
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
        robots = vec.unwrapped._robots
        fields.append([robots.floor_of(i).field().grid for i in range(n)])
        for i, env in enumerate(singles):
            np.testing.assert_array_equal(env._robots.floor_of(0).field().grid, fields[-1][i])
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


# ----------------------------------------------------------------------------- observe_floor
def test_observe_floor_adds_the_factors_under_the_plates():
    """``observe_floor=True``: the observation ends with the factor under each plate (the
    info's ``friction_factor_*`` as float32), at the reset and every step; every other
    column is the plain environment's, bit for bit; on the flat floor the factors are 1."""
    n = P.n_segments
    plain = gym.make("earthworm_gym/StraightTerrain-v0")
    sensed = gym.make("earthworm_gym/StraightTerrain-v0", observe_floor=True)
    names = sensed.unwrapped.observation_names
    assert names[-(n + 1):] == tuple(f"floor_{i}" for i in range(1, n + 2))
    assert sensed.observation_space.shape == (plain.observation_space.shape[0] + n + 1,)
    assert np.all(sensed.observation_space.low[-(n + 1):] == 0.0)
    rng = np.random.default_rng(4)
    (o0, i0), (o1, i1) = plain.reset(seed=5), sensed.reset(seed=5)
    factors_seen = set()
    for _ in range(40):
        floor = np.array([i1[f"friction_factor_{k}"] for k in range(1, n + 2)], np.float32)
        np.testing.assert_array_equal(o1[-(n + 1):], floor)
        np.testing.assert_array_equal(o1[:-(n + 1)], o0)
        assert sensed.observation_space.contains(o1)
        factors_seen.update(floor.tolist())
        action = rng.uniform(-1, 1, plain.action_space.shape).astype(np.float32)
        o0, r0, *_, i0 = plain.step(action)
        o1, r1, *_, i1 = sensed.step(action)
        assert r0 == r1
    assert len(factors_seen) > 1  # the floor did vary under the plates
    flat = gym.make("earthworm_gym/Straight-v0", observe_floor=True)
    obs, _ = flat.reset(seed=0)
    np.testing.assert_array_equal(obs[-(n + 1):], np.ones(n + 1, np.float32))
    obs, *_ = flat.step(flat.action_space.sample())
    np.testing.assert_array_equal(obs[-(n + 1):], np.ones(n + 1, np.float32))


@pytest.mark.parametrize("field", ["observe_floor", "include_pose"])
@pytest.mark.parametrize("value", ["yes", 1, None])
def test_observation_switches_must_be_bools(field, value):
    with pytest.raises(ValueError, match=f"{field} = .*must be True or False"):
        StraightEnv(**{field: value})
