"""Friction fields in the kernels: the bilinear lookup and its array layout.

A field is a factor ``f >= 0`` that scales all three friction coefficients of a plate at
its centre (:class:`earthworm_gym.terrain.FrictionField` builds and validates it),
bilinear between the nodes of a square lattice: node (j, i) lies at
``(x0 + i cell, y0 + j cell)`` (rows along y, columns along x). In the kernels it is two
plain arrays:

* ``geom`` (GEOM_SIZE,), the field's header: ``x0, y0`` (m), ``cell`` (m), the factor
  ``outside`` the nodes' rectangle, ``1 / cell`` (1/m), the ``kind`` of field and the
  kind's parameters. ``cell = 0`` marks the flat floor: no lookup, factor 1.
* ``grid``, what the kind reads beyond its header:

  - :data:`KIND_GRID`: ``grid`` (ny, nx) holds the node factors (a fixed field);
  - :data:`KIND_STRIPES`, :data:`KIND_GRADIENT`, :data:`KIND_GAP`: the node factors are
    computed from the header (``nodes`` a side; the band normal's ``cos``, ``sin``;
    the parameters :data:`G_P0` ...), ``grid`` is not read;
  - :data:`KIND_PATCHES`: ``grid[:, 0]`` holds the discs and a table of the discs over
    each bin of :data:`PATCH_BIN` x :data:`PATCH_BIN` nodes (:func:`patch_payload`).

  The drawn kinds (a :class:`earthworm_gym.terrain.TerrainGenerator`'s fields) give
  exactly the node factors of the generator's grid (``FrictionField.grid``) without
  storing it: a robot's field costs its header plus, for patches, 4 numbers a disc
  and the bin table, however fine the lattice.

Batched kernels take a stack of fields ``grids`` (F, R, C), ``geoms`` (F, GEOM_SIZE)
and the field of each robot, ``field_of`` (B,) int64; ``grids = geoms = None`` is the flat
floor for every robot, a distinct type to Numba, so that the kernels compiled for it hold
no field lookup (:func:`robot_floor`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import overload

__all__ = ["GEOM_SIZE", "G_CELL", "G_COS", "G_INV_CELL", "G_KIND", "G_NODES", "G_OUTSIDE",
           "G_P0", "G_P1", "G_P2", "G_P3", "G_SIN", "G_X0", "G_Y0", "KIND_GAP", "KIND_GRADIENT",
           "KIND_GRID", "KIND_PATCHES", "KIND_STRIPES", "PATCH_BIN", "PATCH_COLUMNS",
           "field_factor", "field_fits", "flat_floor", "node_factors", "patch_bins", "patch_payload", "plate_factors",
           "robot_floor", "sample_points"]

G_X0 = 0
G_Y0 = 1
G_CELL = 2
G_OUTSIDE = 3
G_INV_CELL = 4
G_KIND = 5
#: drawn kinds: the nodes a side of the square lattice
G_NODES = 6
#: stripes, gradient, gap: cos and sin of the band normal's angle
G_COS = 7
G_SIN = 8
#: the kind's parameters: stripes (offset m, width m, factor of even bands, of odd
#: bands); gradient (length m, factor at 0, at length); gap (near edge m, width m);
#: patches (discs, bins a side)
G_P0 = 9
G_P1 = 10
G_P2 = 11
G_P3 = 12
GEOM_SIZE = 13

KIND_GRID = 0
KIND_STRIPES = 1
KIND_GRADIENT = 2
KIND_GAP = 3
KIND_PATCHES = 4

#: nodes a side of a patches field's bins (the discs over a node are looked up in its bin;
#: at the default 5 cm cells a bin is 0.8 m square and lists about one disc: smaller bins
#: list fewer discs and cost a longer table)
PATCH_BIN = 16
#: numbers per disc in a patches payload: centre x, y (m), radius (m), factor
PATCH_COLUMNS = 4


def flat_floor(num_robots: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(grids, geoms, field_of)`` of ``num_robots`` robots on one flat floor (factor 1
    everywhere, no lookup): the batched kernels' floor arguments."""
    grids = np.ones((1, 1, 1))
    geoms = np.zeros((1, GEOM_SIZE))
    geoms[0, G_OUTSIDE] = 1.0
    return grids, geoms, np.zeros(num_robots, dtype=np.int64)


@njit(cache=True, error_model="numpy")
def patch_bins(nodes: int) -> int:
    """Bins a side of a patches field of ``nodes`` nodes a side (``G_P1`` of its header)."""
    return -(-nodes // PATCH_BIN)


def patch_payload(discs: np.ndarray, ranges: np.ndarray, nodes: int) -> np.ndarray:
    """The ``grid[:, 0]`` of a :data:`KIND_PATCHES` field, (R,) float64.

    ``discs`` (K, :data:`PATCH_COLUMNS`) are the discs that cover a node, in draw order (a
    later disc covers an earlier one), ``ranges`` (K, 4) int their node index ranges
    ``i0, i1, j0, j1`` (inclusive, within the lattice of ``nodes`` a side). The payload is
    the discs (row-major), then for each of the ``nb x nb`` bins (``nb =``
    :func:`patch_bins`, row-major) the start of its list (``nb * nb + 1`` offsets into the
    lists, the last one their end), then the lists: the indices of the discs whose node
    ranges reach into the bin, latest first.
    """
    nb = patch_bins(nodes)
    lists: list[list[int]] = [[] for _ in range(nb * nb)]
    for k in range(discs.shape[0] - 1, -1, -1):
        i0, i1, j0, j1 = (int(v) for v in ranges[k])
        for bj in range(j0 // PATCH_BIN, j1 // PATCH_BIN + 1):
            for bi in range(i0 // PATCH_BIN, i1 // PATCH_BIN + 1):
                lists[bj * nb + bi].append(k)
    offsets = np.cumsum([0] + [len(entry) for entry in lists])
    entries = [k for entry in lists for k in entry]
    return np.concatenate([np.asarray(discs, dtype=np.float64).ravel(),
                           offsets.astype(np.float64), np.asarray(entries, dtype=np.float64)])


@njit(cache=True, error_model="numpy")
def field_fits(grid, geom) -> bool:
    """Whether a field's header keeps the lookup within its ``grid`` (the kernels index
    it without bounds checks): the flat floor; a stored grid of at least one node; a drawn
    kind with at least one node a side; for patches, a payload as long as its header and
    bin table say (:func:`patch_payload` builds one)."""
    if geom[G_CELL] <= 0.0:
        return True
    kind = geom[G_KIND]
    if kind == KIND_GRID:
        return grid.shape[0] >= 1 and grid.shape[1] >= 1
    if not (geom[G_NODES] >= 1.0 and kind in (KIND_STRIPES, KIND_GRADIENT, KIND_GAP,
                                               KIND_PATCHES)):
        return False
    if kind != KIND_PATCHES:
        return True
    count = geom[G_P0]
    nb = int(geom[G_P1])
    if not (count >= 0.0 and nb == patch_bins(int(geom[G_NODES])) and grid.shape[1] >= 1):
        return False
    lists = PATCH_COLUMNS * int(count) + nb * nb + 1
    return lists <= grid.shape[0] and lists + grid[lists - 1, 0] <= grid.shape[0]


@njit(cache=True, error_model="numpy", inline="always")
def _in_range(centre: float, radius: float, origin: float, cell: float, k: int) -> bool:
    """Whether node index k lies in a disc's index range along one axis,
    ``ceil((centre - radius - origin) / cell) <= k <= floor((centre + radius - origin) /
    cell)`` (centre, radius, the lattice's origin and cell in m): with ``origin =
    -half_size`` the generator's own range, whose clipping to the lattice is moot (k
    lies on it). A node just within the radius can lie outside it (rounding); the grid
    leaves such a node uncovered, and so does the lookup."""
    return (math.ceil((centre - radius - origin) / cell) <= k
            and k <= math.floor((centre + radius - origin) / cell))


@njit(cache=True, error_model="numpy", inline="always")
def _covers(grid, d: int, x0: float, y0: float, cell: float, j: int, i: int) -> bool:
    """Whether the disc at row ``d`` of a patches payload covers node (j, i) of the
    lattice from ``(x0, y0)`` (m) in steps of ``cell`` (m): the node is within its radius
    and its index ranges."""
    cx = grid[d, 0]
    cy = grid[d + 1, 0]
    r = grid[d + 2, 0]
    dx = x0 + cell * i - cx
    dy = y0 + cell * j - cy
    return (dx * dx + dy * dy <= r * r and _in_range(cx, r, x0, cell, i)
            and _in_range(cy, r, y0, cell, j))


@njit(cache=True, error_model="numpy", inline="always")
def _bin_list(grid, geom, j: int, i: int) -> tuple[int, int, int]:
    """The list of the discs over node (j, i)'s bin in a patches payload: the payload
    index of its entries (disc indices, latest first), the first entry and the end."""
    nb = int(geom[G_P1])
    offsets = PATCH_COLUMNS * int(geom[G_P0])
    b = (j // PATCH_BIN) * nb + i // PATCH_BIN
    return offsets + nb * nb + 1, int(grid[offsets + b, 0]), int(grid[offsets + b + 1, 0])


@njit(cache=True, error_model="numpy", inline="always")
def _patches_node(grid, geom, j: int, i: int) -> float:
    """Node (j, i) of a patches field: the factor of the latest disc that covers it, else
    ``outside``."""
    lists, first, end = _bin_list(grid, geom, j, i)
    for e in range(first, end):
        d = PATCH_COLUMNS * int(grid[lists + e, 0])
        if _covers(grid, d, geom[G_X0], geom[G_Y0], geom[G_CELL], j, i):
            return grid[d + 3, 0]
    return geom[G_OUTSIDE]


@njit(cache=True, error_model="numpy", inline="always")
def _patches_corners(grid, geom, j: int, i: int, j1: int, i1: int
                     ) -> tuple[float, float, float, float]:
    """Nodes (j, i), (j, i1), (j1, i), (j1, i1) of a patches field, as
    :func:`_patches_node` gives them: from one pass over their bin's discs where the four
    share a bin (most cells), else node by node."""
    if i // PATCH_BIN != i1 // PATCH_BIN or j // PATCH_BIN != j1 // PATCH_BIN:
        return _corners_node_by_node(grid, geom, j, i, j1, i1)
    x0 = geom[G_X0]
    y0 = geom[G_Y0]
    cell = geom[G_CELL]
    g00 = g01 = g10 = g11 = geom[G_OUTSIDE]
    open00 = open01 = open10 = open11 = True  # no disc has covered the node yet
    lists, first, end = _bin_list(grid, geom, j, i)
    for e in range(first, end):
        d = PATCH_COLUMNS * int(grid[lists + e, 0])
        f = grid[d + 3, 0]
        if open00 and _covers(grid, d, x0, y0, cell, j, i):
            g00, open00 = f, False
        if open01 and _covers(grid, d, x0, y0, cell, j, i1):
            g01, open01 = f, False
        if open10 and _covers(grid, d, x0, y0, cell, j1, i):
            g10, open10 = f, False
        if open11 and _covers(grid, d, x0, y0, cell, j1, i1):
            g11, open11 = f, False
        if not (open00 or open01 or open10 or open11):
            break
    return g00, g01, g10, g11


@njit(cache=True, error_model="numpy", inline="always")
def _band_node(geom, kind: float, j: int, i: int) -> float:
    """Node (j, i) of a field of bands (stripes, a gradient, a gap: the header alone),
    with the arithmetic of its generator's grid (``earthworm_gym.terrain``), bit for bit."""
    x = geom[G_X0] + geom[G_CELL] * i
    y = geom[G_Y0] + geom[G_CELL] * j
    s = x * geom[G_COS] + y * geom[G_SIN]
    if kind == KIND_STRIPES:  # the band's parity: n & 1 is Python's n % 2, and cheaper
        band = int(math.floor((s + geom[G_P0]) / geom[G_P1])) & 1
        return geom[G_P2] if band == 0 else geom[G_P3]
    if kind == KIND_GRADIENT:
        t = min(max(s / geom[G_P0], 0.0), 1.0)
        return geom[G_P1] + t * (geom[G_P2] - geom[G_P1])
    # KIND_GAP: no support (factor 0) on the band
    return 0.0 if s >= geom[G_P0] and s <= geom[G_P0] + geom[G_P1] else geom[G_OUTSIDE]


@njit(cache=True, error_model="numpy", inline="always")
def _drawn_node(grid, geom, j: int, i: int) -> float:
    """Node (j, i) of a drawn field (kinds other than :data:`KIND_GRID`)."""
    kind = geom[G_KIND]
    if kind == KIND_PATCHES:
        return _patches_node(grid, geom, j, i)
    return _band_node(geom, kind, j, i)


@njit(cache=True, error_model="numpy", inline="always")
def _corners_node_by_node(grid, geom, j: int, i: int, j1: int, i1: int
                          ) -> tuple[float, float, float, float]:
    """Nodes (j, i), (j, i1), (j1, i), (j1, i1) of a drawn field, one :func:`_drawn_node`
    each, in a loop: the kernels that inline the lookup hold one copy of the node code (a
    call per node would cost more than the node)."""
    g00 = g01 = g10 = g11 = 0.0
    for corner in range(4):
        g = _drawn_node(grid, geom, j1 if corner >= 2 else j, i1 if corner % 2 else i)
        if corner == 0:
            g00 = g
        elif corner == 1:
            g01 = g
        elif corner == 2:
            g10 = g
        else:
            g11 = g
    return g00, g01, g10, g11


@njit(cache=True, error_model="numpy", forceinline=True)
def field_factor(grid, geom, x: float, y: float) -> float:
    """The field's factor at world point (x, y) m: bilinear between the four nodes around
    it (stored, :data:`KIND_GRID`, or computed, the drawn kinds), ``geom[G_OUTSIDE]``
    outside the nodes' rectangle, 1 on the flat floor.

    Written as two nested linear blends, ``a + t (b - a)``, so that four equal nodes give
    exactly their value (a field of ones gives exactly 1: the flat floor bit for bit).
    """
    if geom[G_CELL] <= 0.0:
        return 1.0
    kind = geom[G_KIND]
    if kind == KIND_GRID:
        ny = grid.shape[0]
        nx = grid.shape[1]
    else:
        ny = nx = int(geom[G_NODES])
    u = (x - geom[G_X0]) * geom[G_INV_CELL]
    v = (y - geom[G_Y0]) * geom[G_INV_CELL]
    if not (u >= 0.0 and v >= 0.0 and u <= nx - 1 and v <= ny - 1):  # NaN: outside
        return geom[G_OUTSIDE]
    i = min(int(math.floor(u)), max(nx - 2, 0))
    j = min(int(math.floor(v)), max(ny - 2, 0))
    tx = u - i
    ty = v - j
    i1 = min(i + 1, nx - 1)
    j1 = min(j + 1, ny - 1)
    if kind == KIND_GRID:
        g00, g01, g10, g11 = grid[j, i], grid[j, i1], grid[j1, i], grid[j1, i1]
    elif kind == KIND_PATCHES:
        g00, g01, g10, g11 = _patches_corners(grid, geom, j, i, j1, i1)
    else:
        g00, g01, g10, g11 = _corners_node_by_node(grid, geom, j, i, j1, i1)
    a = g00 + tx * (g01 - g00)
    b = g10 + tx * (g11 - g10)
    return a + ty * (b - a)


def robot_floor(grids, geoms, field_of, b: int):
    """Robot b's floor in the kernels: ``(grids[f], geoms[f])`` with ``f = field_of[b]``,
    or ``(None, None)`` when ``grids`` is None (the flat floor for every robot).

    Compiled by type (an ``overload``): for ``None`` the result is ``None`` at compile
    time, so the step compiled for the flat floor skips the field lookup without compiling
    it (``benchmarks/compile_times.py``); the arithmetic of either floor is unchanged.
    """
    if grids is None:
        return None, None
    return grids[field_of[b]], geoms[field_of[b]]


@overload(robot_floor)
def _robot_floor_by_type(grids, geoms, field_of, b):
    if isinstance(grids, types.NoneType):
        return lambda grids, geoms, field_of, b: (None, None)
    return lambda grids, geoms, field_of, b: (grids[field_of[b]], geoms[field_of[b]])


@njit(cache=True, error_model="numpy")
def plate_factors(grids, geoms, field_of, plate_xy, out) -> None:
    """Field factors under the plates of B robots: ``out[b, i]`` at ``plate_xy[b, i]``
    (B, N, 2) m, in robot b's field ``field_of[b]``."""
    for b in range(plate_xy.shape[0]):
        f = field_of[b]
        for i in range(plate_xy.shape[1]):
            out[b, i] = field_factor(grids[f], geoms[f], plate_xy[b, i, 0], plate_xy[b, i, 1])


@njit(cache=True, error_model="numpy")
def sample_points(grid, geom, x, y, out) -> None:
    """``out[k] = field_factor(grid, geom, x[k], y[k])`` for flat arrays x, y (m)."""
    for k in range(x.shape[0]):
        out[k] = field_factor(grid, geom, x[k], y[k])


@njit(cache=True, error_model="numpy")
def node_factors(grid, geom, out) -> None:
    """``out[j, i]``: the factor at node (j, i) of the field (``out`` (ny, nx), the
    lattice of a drawn field or the shape of a stored grid)."""
    drawn = geom[G_KIND] != KIND_GRID
    for j in range(out.shape[0]):
        for i in range(out.shape[1]):
            out[j, i] = _drawn_node(grid, geom, j, i) if drawn else grid[j, i]
