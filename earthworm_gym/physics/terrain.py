"""Friction fields in the kernels: the bilinear lookup and its array layout.

A field is a grid of factors ``f >= 0`` that scale all three friction coefficients of a
plate at its centre (:class:`earthworm_gym.terrain.FrictionField` builds and validates
it). In the kernels it is two plain arrays:

* ``grid`` (ny, nx): the factor at node (j, i), which lies at
  ``(x0 + i cell, y0 + j cell)`` (rows along y, columns along x);
* ``geom`` (GEOM_SIZE,): ``x0, y0`` (m), ``cell`` (m), the factor ``outside`` the
  nodes' rectangle and ``1 / cell`` (1/m). ``cell = 0`` marks the flat floor: no lookup,
  factor 1.

Batched kernels take a stack of fields ``grids`` (F, ny, nx), ``geoms`` (F, GEOM_SIZE)
and the field of each robot, ``field_of`` (B,) int64.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["GEOM_SIZE", "G_CELL", "G_INV_CELL", "G_OUTSIDE", "G_X0", "G_Y0", "field_factor", "flat_floor",
           "plate_factors"]

G_X0 = 0
G_Y0 = 1
G_CELL = 2
G_OUTSIDE = 3
G_INV_CELL = 4
GEOM_SIZE = 5


def flat_floor(num_robots: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(grids, geoms, field_of)`` of ``num_robots`` robots on one flat floor (factor 1
    everywhere, no lookup): the batched kernels' floor arguments."""
    grids = np.ones((1, 1, 1))
    geoms = np.zeros((1, GEOM_SIZE))
    geoms[0, G_OUTSIDE] = 1.0
    return grids, geoms, np.zeros(num_robots, dtype=np.int64)


@njit(cache=True, error_model="numpy", inline="always")
def field_factor(grid, geom, x: float, y: float) -> float:
    """The field's factor at world point (x, y) m: bilinear between the four nodes around
    it, ``geom[G_OUTSIDE]`` outside the nodes' rectangle, 1 on the flat floor.

    Written as two nested linear blends, ``a + t (b - a)``, so that four equal nodes give
    exactly their value (a field of ones gives exactly 1: the flat floor bit for bit).
    """
    if geom[G_CELL] <= 0.0:
        return 1.0
    ny = grid.shape[0]
    nx = grid.shape[1]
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
    a = grid[j, i] + tx * (grid[j, i1] - grid[j, i])
    b = grid[j1, i] + tx * (grid[j1, i1] - grid[j1, i])
    return a + ty * (b - a)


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
