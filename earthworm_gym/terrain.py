"""Terrain: friction fields under the robot, fixed or drawn per episode.

A :class:`FrictionField` is a factor ``f(x, y) >= 0`` on the floor. It scales all three
friction coefficients (xi_tp, xi_tn, xi_n) of a plate by the factor at the plate's centre,
re-read at every physics step. ``f = 1`` is the robot's nominal floor, ``f < 1`` a
slippery patch, ``f > 1`` a grippy one and ``f = 0`` a gap: a plate over it has no
support and feels no friction (docs/terrain.md). The field is bilinear between the nodes
of a grid (rows along y, columns along x) and a constant ``outside`` it.

Fixed fields::

    FrictionField.uniform(0.5)                     # every coefficient halved everywhere
    FrictionField.from_array(factors, cell_size=0.05, origin=(-1.0, -1.0), outside=1.0)
    FrictionField.patches(seed=0, density=1.0)     # one draw of a generator below

Generators draw a new field from a NumPy generator (:meth:`TerrainGenerator.sample`);
given as an environment's ``terrain``, one is drawn per robot and episode from the
robot's seeded generator (domain randomisation). The environments keep each robot's draw
(:meth:`TerrainGenerator.draw`, a :class:`FieldDraw`) as the kernels read it, a header of
:data:`~earthworm_gym.physics.terrain.GEOM_SIZE` numbers from which the node factors are
computed (patches add 4 numbers a disc and a table of the discs by region), never as a
grid: at 256 robots the default gaps take 29 kB instead of 740 MB, patches 2.6 MB instead
of 119 MB (docs/terrain.md, "Memory"). Each generator covers the square of
half-size ``half_size`` m around the start (the robot's head plate starts at the origin)
on a grid of ``cell_size`` m, with ``background`` outside it; directions are relative to
the robot's start heading: ``orientation="across"`` puts bands across its path,
``"along"`` along it, ``"random"`` at a uniform angle.

Ranges are ``(low, high)`` pairs drawn uniformly.

| generator | what | parameters |
|---|---|---|
| :class:`Patches` | random discs | ``density`` (discs per m^2), ``radius`` (m), ``factor`` |
| :class:`Stripes` | alternating bands | ``width`` (m), ``factors`` (the two bands' factors), ``orientation`` |
| :class:`Gradient` | a linear ramp | ``factor`` (at the start, at ``length`` m ahead), ``length``, ``orientation`` |
| :class:`Gap` | one band of factor 0 | ``width`` (m), ``distance`` (m, to its near edge) |
| :class:`Mixture` | one of several generators per draw | ``generators``, ``weights`` |

:func:`terrain_from_spec` reads the same from a string or a dict (YAML configs):
``"patches"``, ``{"kind": "gap", "width": [0.1, 0.2]}``,
``{"kind": "mixture", "of": ["patches", "stripes"]}``.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from . import checks
from .physics.terrain import (
    G_CELL,
    G_COS,
    G_INV_CELL,
    G_KIND,
    G_NODES,
    G_OUTSIDE,
    G_P0,
    G_SIN,
    G_X0,
    G_Y0,
    GEOM_SIZE,
    KIND_GAP,
    KIND_GRADIENT,
    KIND_PATCHES,
    KIND_STRIPES,
    PATCH_COLUMNS,
    patch_bins,
    patch_payload,
    sample_points,
)

__all__ = [
    "FieldDraw",
    "FrictionField",
    "Gap",
    "Gradient",
    "Mixture",
    "Patches",
    "Stripes",
    "TerrainGenerator",
    "terrain_from_spec",
    "terrain_model_error",
]

ORIENTATIONS = ("across", "along", "random")
#: The models a terrain runs on: a friction field scales friction forces, which only the
#: dynamic model has.
TERRAIN_MODELS = ("dynamic",)


def terrain_model_error(model: str, terrain: Any) -> str | None:
    """Why ``model`` cannot run on ``terrain`` (any non-None terrain or terrain spec), as
    the message of the ``ValueError`` that refuses it; None: it can (or no terrain)."""
    if terrain is None or model in TERRAIN_MODELS:
        return None
    return (f"terrain needs model = 'dynamic' (got {model!r}): a friction field scales "
            "friction forces, which only the dynamic model has")


def _factor_array(name: str, factors: Any) -> np.ndarray:
    """``factors`` as a read-only C-contiguous float64 2-D array of finite values >= 0."""
    try:
        arr = np.array(factors, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 2-D array of numbers, got {type(factors).__name__}") \
            from None
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{name} must be a non-empty 2-D array (rows along y, columns along x), "
                         f"got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        j, i = map(int, np.argwhere(bad)[0])
        raise ValueError(f"{name} has a NaN or infinite value ({arr[j, i]}) at row {j}, "
                         f"column {i}: factors must be finite and >= 0")
    if (arr < 0.0).any():
        j, i = map(int, np.argwhere(arr < 0.0)[0])
        raise ValueError(f"{name} has a negative value ({arr[j, i]}) at row {j}, column {i}: "
                         "factors must be finite and >= 0")
    arr = np.ascontiguousarray(arr)
    arr.flags.writeable = False
    return arr


@dataclasses.dataclass(frozen=True, eq=False)
class FrictionField:
    """A friction factor on the floor, bilinear on a grid.

    Parameters
    ----------
    factors : (ny, nx) finite, >= 0: the factor at node (j, i), which lies at
        ``(origin[0] + i * cell_size, origin[1] + j * cell_size)`` (m).
    cell_size : node spacing, m, > 0.
    origin : world position of node (0, 0), m.
    outside : the factor outside the nodes' rectangle, finite, >= 0.

    Calling the field, ``field(x, y)``, gives the factors at points (m; arrays broadcast),
    with the kernels' own lookup.
    """

    factors: np.ndarray
    cell_size: float
    origin: tuple[float, float] = (0.0, 0.0)
    outside: float = 1.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "factors", _factor_array("FrictionField.factors", self.factors))
        set_(self, "cell_size", checks.positive("FrictionField.cell_size", self.cell_size))
        try:
            x0, y0 = self.origin
        except (TypeError, ValueError):
            raise ValueError(f"FrictionField.origin = {self.origin!r}: must be a pair (x0, y0) "
                             "of finite numbers, m") from None
        set_(self, "origin", (checks.finite_real("FrictionField.origin[0]", x0),
                              checks.finite_real("FrictionField.origin[1]", y0)))
        set_(self, "outside", checks.non_negative("FrictionField.outside", self.outside))
        geom = np.zeros(GEOM_SIZE)
        geom[G_X0], geom[G_Y0] = self.origin
        geom[G_CELL] = self.cell_size
        geom[G_OUTSIDE] = self.outside
        geom[G_INV_CELL] = 1.0 / self.cell_size
        geom.flags.writeable = False
        set_(self, "geom", geom)

    # ----------------------------------------------------------------- constructors
    @classmethod
    def uniform(cls, factor: float) -> FrictionField:
        """The factor ``factor`` (>= 0) everywhere: the floor's coefficients times it."""
        c = checks.non_negative("factor", factor)
        return cls(np.full((1, 1), c), 1.0, (0.0, 0.0), c)

    @classmethod
    def from_array(cls, factors: Any, cell_size: float, origin: Sequence[float] = (0.0, 0.0),
                   outside: float = 1.0) -> FrictionField:
        """A field from its node values (see the class docstring for the layout)."""
        return cls(factors, cell_size, tuple(origin), outside)

    @classmethod
    def patches(cls, seed: int | None = None, **kwargs: Any) -> FrictionField:
        """One draw of :class:`Patches` (keyword arguments) from ``default_rng(seed)``."""
        return Patches(**kwargs).sample(np.random.default_rng(seed))

    @classmethod
    def stripes(cls, seed: int | None = None, **kwargs: Any) -> FrictionField:
        """One draw of :class:`Stripes` (keyword arguments) from ``default_rng(seed)``."""
        return Stripes(**kwargs).sample(np.random.default_rng(seed))

    @classmethod
    def gradient(cls, seed: int | None = None, **kwargs: Any) -> FrictionField:
        """One draw of :class:`Gradient` (keyword arguments) from ``default_rng(seed)``."""
        return Gradient(**kwargs).sample(np.random.default_rng(seed))

    @classmethod
    def gap(cls, seed: int | None = None, **kwargs: Any) -> FrictionField:
        """One draw of :class:`Gap` (keyword arguments) from ``default_rng(seed)``."""
        return Gap(**kwargs).sample(np.random.default_rng(seed))

    # ----------------------------------------------------------------- queries
    @property
    def grid(self) -> np.ndarray:
        """The node factors, (ny, nx) (read-only; the kernels' ``grid``)."""
        return self.factors

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the nodes' rectangle, m."""
        ny, nx = self.factors.shape
        x0, y0 = self.origin
        return (x0, x0 + (nx - 1) * self.cell_size, y0, y0 + (ny - 1) * self.cell_size)

    def __call__(self, x: Any, y: Any) -> np.ndarray:
        xb, yb = np.broadcast_arrays(np.asarray(x, dtype=np.float64),
                                     np.asarray(y, dtype=np.float64))
        out = np.empty(xb.size)
        sample_points(self.factors, self.geom, np.ascontiguousarray(xb).ravel(),
                      np.ascontiguousarray(yb).ravel(), out)
        return out.reshape(xb.shape)

    def __repr__(self) -> str:
        ny, nx = self.factors.shape
        return (f"FrictionField({ny} x {nx} nodes, cell_size={self.cell_size}, "
                f"origin={self.origin}, outside={self.outside}, "
                f"factors in [{self.factors.min():.3g}, {self.factors.max():.3g}])")


# --------------------------------------------------------------------------- generators
def _factor_pair(name: str, value: Any) -> tuple[float, float]:
    """``value`` as a pair of factors, each finite and >= 0 (in either order)."""
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: must be a pair of factors >= 0") from None
    return checks.non_negative(f"{name}[0]", a), checks.non_negative(f"{name}[1]", b)


def _orientation(name: str, value: Any) -> str:
    return checks.one_of(name, value, ORIENTATIONS)


@dataclasses.dataclass(frozen=True, eq=False)
class FieldDraw:
    """One draw of a :class:`TerrainGenerator`, as the kernels read it.

    ``geom`` (GEOM_SIZE,) is the field's header and ``payload`` (R,) what its kind reads
    beyond it (:mod:`earthworm_gym.physics.terrain`; one unread number for stripes,
    gradients and gaps, the discs and their table for patches). The node factors are
    computed from them, equal bit for bit to the grid of :meth:`field`, which builds the
    :class:`FrictionField` (its ``(ny, nx)`` grid) only when asked. ``draw(x, y)`` gives
    the factors at points (m; arrays broadcast) without building it.
    """

    generator: TerrainGenerator
    values: tuple[Any, ...]
    geom: np.ndarray
    payload: np.ndarray

    def field(self) -> FrictionField:
        """The drawn field with its grid (:meth:`TerrainGenerator.sample`'s result)."""
        return self.generator._field(self.generator._grid(self.values))

    def __call__(self, x: Any, y: Any) -> np.ndarray:
        xb, yb = np.broadcast_arrays(np.asarray(x, dtype=np.float64),
                                     np.asarray(y, dtype=np.float64))
        out = np.empty(xb.size)
        sample_points(self.payload[:, None], self.geom, np.ascontiguousarray(xb).ravel(),
                      np.ascontiguousarray(yb).ravel(), out)
        return out.reshape(xb.shape)

    @property
    def nbytes(self) -> int:
        """Bytes of ``geom`` and ``payload``: what a robot's field costs the kernels."""
        return self.geom.nbytes + self.payload.nbytes


#: The payload of the kinds whose nodes come from the header alone.
_NO_PAYLOAD = np.zeros(1)
_NO_PAYLOAD.flags.writeable = False


@dataclasses.dataclass(frozen=True)
class TerrainGenerator(abc.ABC):
    """A seeded source of :class:`FrictionField` s on a fixed grid around the start.

    ``half_size`` (m, > 0) and ``cell_size`` (m, > 0) fix the grid: ``2 half_size /
    cell_size + 1`` nodes a side (:attr:`grid_shape`), node (0, 0) at ``(-half_size,
    -half_size)``; ``background`` (>= 0) is the factor of the floor around and outside
    the features.

    Subclasses implement :meth:`draw` (the random draws, and the draw's header for the
    kernels) and :meth:`_grid` (the node factors of a draw).
    """

    kind: ClassVar[str] = ""
    half_size: float = 6.0
    cell_size: float = 0.05
    background: float = 1.0

    def __post_init__(self) -> None:
        name = type(self).__name__
        set_ = object.__setattr__
        set_(self, "half_size", checks.positive(f"{name}.half_size", self.half_size))
        set_(self, "cell_size", checks.positive(f"{name}.cell_size", self.cell_size))
        set_(self, "background", checks.non_negative(f"{name}.background", self.background))
        nodes = round(2.0 * self.half_size / self.cell_size) + 1
        if nodes > 4001:
            raise ValueError(f"{name}: 2 half_size / cell_size + 1 = {nodes} nodes a side; at "
                             "most 4001 (make cell_size larger or half_size smaller)")
        self._check()

    def _check(self) -> None:  # noqa: B027  (optional hook: most subclasses have fields)
        """Validate the subclass's own fields."""

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(ny, nx) of every field drawn."""
        nodes = round(2.0 * self.half_size / self.cell_size) + 1
        return nodes, nodes

    def _nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """World x (1, nx) and y (ny, 1) of the nodes, m."""
        ny, nx = self.grid_shape
        x = -self.half_size + self.cell_size * np.arange(nx)
        y = -self.half_size + self.cell_size * np.arange(ny)
        return x[None, :], y[:, None]

    def _field(self, factors: np.ndarray) -> FrictionField:
        return FrictionField(factors, self.cell_size, (-self.half_size, -self.half_size),
                             self.background)

    def _header(self, kind: int, angle: float | None = None, *params: float) -> np.ndarray:
        """The kernels' header of a draw of ``kind`` (``earthworm_gym.physics.terrain``):
        this generator's lattice, the band normal's ``angle`` (rad; its cos and sin) and
        the kind's ``params`` (``G_P0`` ...)."""
        geom = np.zeros(GEOM_SIZE)
        geom[G_X0] = geom[G_Y0] = -self.half_size
        geom[G_CELL] = self.cell_size
        geom[G_OUTSIDE] = self.background
        geom[G_INV_CELL] = 1.0 / self.cell_size
        geom[G_KIND] = kind
        geom[G_NODES] = self.grid_shape[0]
        if angle is not None:
            geom[G_COS], geom[G_SIN] = math.cos(angle), math.sin(angle)
        geom[G_P0:G_P0 + len(params)] = params
        geom.flags.writeable = False
        return geom

    def _direction(self, rng: np.random.Generator, orientation: str, heading: float) -> float:
        """The unit normal's angle (rad) of bands with ``orientation`` to ``heading``."""
        if orientation == "random":
            return float(rng.uniform(-math.pi, math.pi))
        return heading if orientation == "across" else heading + 0.5 * math.pi

    def sample(self, rng: np.random.Generator, heading: float = 0.0) -> FrictionField:
        """A new field from ``rng``, for a robot starting at the origin with start heading
        ``heading`` rad (the reference of ``orientation``): :meth:`draw`'s field."""
        return self.draw(rng, heading).field()

    @abc.abstractmethod
    def draw(self, rng: np.random.Generator, heading: float = 0.0) -> FieldDraw:
        """A new field from ``rng`` as :meth:`sample` draws it (the same draws from
        ``rng``), as the kernels read it: its header and payload, no grid."""

    @abc.abstractmethod
    def _grid(self, values: tuple[Any, ...]) -> np.ndarray:
        """The (ny, nx) node factors of the draw of ``values`` (:attr:`FieldDraw.values`)."""


@dataclasses.dataclass(frozen=True)
class Patches(TerrainGenerator):
    """Random discs: a Poisson number (mean ``density`` times the area) of discs, centres
    uniform on the grid, radii uniform in ``radius`` (m), factors uniform in ``factor``;
    where discs overlap, the later one's factor."""

    kind: ClassVar[str] = "patches"
    density: float = 1.0
    radius: tuple[float, float] = (0.05, 0.25)
    factor: tuple[float, float] = (0.2, 2.0)

    def _check(self) -> None:
        set_ = object.__setattr__
        set_(self, "density", checks.non_negative("Patches.density", self.density))
        set_(self, "radius", checks.real_range("Patches.radius", self.radius, positive_low=True))
        set_(self, "factor", checks.real_range("Patches.factor", self.factor, lo_bound=0.0))

    def draw(self, rng: np.random.Generator, heading: float = 0.0) -> FieldDraw:
        L = self.half_size
        count = int(rng.poisson(self.density * (2.0 * L) ** 2))
        centres = rng.uniform(-L, L, size=(count, 2))
        radii = rng.uniform(*self.radius, size=count)
        factors = rng.uniform(*self.factor, size=count)
        return self.of_discs(np.column_stack([centres, radii, factors]))

    def of_discs(self, discs: Any) -> FieldDraw:
        """The draw of given ``discs`` (K, 4): centre x, y (m), radius (m), factor, in draw
        order (a later disc covers an earlier one), on this generator's lattice."""
        discs = np.asarray(discs, dtype=np.float64).reshape(-1, PATCH_COLUMNS)
        ranges = self._ranges(discs)
        covering = ranges[:, 0] >= 0  # the discs that cover a node (no other shows)
        discs, ranges = discs[covering], ranges[covering]
        nodes = self.grid_shape[0]
        header = self._header(KIND_PATCHES, None, discs.shape[0], patch_bins(nodes))
        payload = patch_payload(discs, ranges, nodes)
        payload.flags.writeable = False
        # the draw's values are the payload's discs (a view: no second copy)
        return FieldDraw(self, (payload[:discs.size].reshape(discs.shape),), header, payload)

    def _ranges(self, discs: np.ndarray) -> np.ndarray:
        """Each disc's node index ranges ``(i0, i1, j0, j1)`` (K, 4) int64, inclusive and
        within the lattice; a row of -1: the disc covers no node's index range."""
        L, h, n = self.half_size, self.cell_size, self.grid_shape[0]
        out = np.full((discs.shape[0], 4), -1, dtype=np.int64)
        for k, (cx, cy, r, _) in enumerate(discs):
            i0 = max(int(math.ceil((cx - r + L) / h)), 0)
            i1 = min(int(math.floor((cx + r + L) / h)), n - 1)
            j0 = max(int(math.ceil((cy - r + L) / h)), 0)
            j1 = min(int(math.floor((cy + r + L) / h)), n - 1)
            if i0 <= i1 and j0 <= j1:
                out[k] = i0, i1, j0, j1
        return out

    def _grid(self, values: tuple[Any, ...]) -> np.ndarray:
        (discs,) = values
        L, h = self.half_size, self.cell_size
        grid = np.full(self.grid_shape, self.background)
        for (cx, cy, r, f), (i0, i1, j0, j1) in zip(discs, self._ranges(discs), strict=True):
            if i0 < 0:
                continue
            xs = -L + h * np.arange(i0, i1 + 1)
            ys = -L + h * np.arange(j0, j1 + 1)
            inside = (xs[None, :] - cx) ** 2 + (ys[:, None] - cy) ** 2 <= r * r
            grid[j0:j1 + 1, i0:i1 + 1][inside] = f
        return grid


@dataclasses.dataclass(frozen=True)
class Stripes(TerrainGenerator):
    """Bands of width ``width`` (m) with factors alternating between ``factors[0]`` and
    ``factors[1]``, oriented by ``orientation`` to the start heading, at a random offset."""

    kind: ClassVar[str] = "stripes"
    width: float = 0.3
    factors: tuple[float, float] = (0.3, 1.5)
    orientation: str = "across"

    def _check(self) -> None:
        set_ = object.__setattr__
        set_(self, "width", checks.positive("Stripes.width", self.width))
        set_(self, "factors", _factor_pair("Stripes.factors", self.factors))
        _orientation("Stripes.orientation", self.orientation)

    def draw(self, rng: np.random.Generator, heading: float = 0.0) -> FieldDraw:
        angle = self._direction(rng, self.orientation, heading)
        offset = rng.uniform(0.0, 2.0 * self.width)
        header = self._header(KIND_STRIPES, angle, offset, self.width, *self.factors)
        return FieldDraw(self, (angle, offset), header, _NO_PAYLOAD)

    def _grid(self, values: tuple[Any, ...]) -> np.ndarray:
        angle, offset = values
        x, y = self._nodes()
        s = x * math.cos(angle) + y * math.sin(angle) + offset
        band = np.floor(s / self.width).astype(np.int64) % 2
        return np.where(band == 0, self.factors[0], self.factors[1])


@dataclasses.dataclass(frozen=True)
class Gradient(TerrainGenerator):
    """A linear ramp from ``factor[0]`` at the start to ``factor[1]`` at ``length`` m along
    the direction given by ``orientation``, constant beyond both ends."""

    kind: ClassVar[str] = "gradient"
    factor: tuple[float, float] = (1.0, 0.3)
    length: float = 3.0
    orientation: str = "across"

    def _check(self) -> None:
        set_ = object.__setattr__
        set_(self, "factor", _factor_pair("Gradient.factor", self.factor))
        set_(self, "length", checks.positive("Gradient.length", self.length))
        _orientation("Gradient.orientation", self.orientation)

    def draw(self, rng: np.random.Generator, heading: float = 0.0) -> FieldDraw:
        angle = self._direction(rng, self.orientation, heading)
        header = self._header(KIND_GRADIENT, angle, self.length, *self.factor)
        return FieldDraw(self, (angle,), header, _NO_PAYLOAD)

    def _grid(self, values: tuple[Any, ...]) -> np.ndarray:
        (angle,) = values
        x, y = self._nodes()
        t = np.clip((x * math.cos(angle) + y * math.sin(angle)) / self.length, 0.0, 1.0)
        f0, f1 = self.factor
        return f0 + t * (f1 - f0)


@dataclasses.dataclass(frozen=True)
class Gap(TerrainGenerator):
    """One band of factor 0 (no support), of width uniform in ``width`` (m), its near edge
    at a distance uniform in ``distance`` (m) from the start along the direction given by
    ``orientation``. Use a ``cell_size`` well below the width: the factor ramps linearly
    over one cell at each edge (default 1 cm, on a 6 m square)."""

    kind: ClassVar[str] = "gap"
    half_size: float = 3.0
    cell_size: float = 0.01
    width: tuple[float, float] = (0.1, 0.2)
    distance: tuple[float, float] = (0.5, 1.5)
    orientation: str = "across"

    def _check(self) -> None:
        set_ = object.__setattr__
        set_(self, "width", checks.real_range("Gap.width", self.width, positive_low=True))
        set_(self, "distance", checks.real_range("Gap.distance", self.distance))
        _orientation("Gap.orientation", self.orientation)

    def draw(self, rng: np.random.Generator, heading: float = 0.0) -> FieldDraw:
        angle = self._direction(rng, self.orientation, heading)
        width = rng.uniform(*self.width)
        near = rng.uniform(*self.distance)
        header = self._header(KIND_GAP, angle, near, width)
        return FieldDraw(self, (angle, width, near), header, _NO_PAYLOAD)

    def _grid(self, values: tuple[Any, ...]) -> np.ndarray:
        angle, width, near = values
        x, y = self._nodes()
        s = x * math.cos(angle) + y * math.sin(angle)
        return np.where((s >= near) & (s <= near + width), 0.0, self.background)


@dataclasses.dataclass(frozen=True)
class Mixture(TerrainGenerator):
    """Each draw, one of ``generators`` (chosen with probabilities ``weights``, default
    equal), which must share one grid (half_size and cell_size)."""

    kind: ClassVar[str] = "mixture"
    generators: tuple[TerrainGenerator, ...] = ()
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        gens = tuple(self.generators)
        if not gens or not all(isinstance(g, TerrainGenerator) and not isinstance(g, Mixture)
                               for g in gens):
            raise ValueError("Mixture.generators must be a non-empty sequence of generators "
                             "(Patches, Stripes, Gradient, Gap)")
        first = gens[0]
        for g in gens[1:]:
            if (g.half_size, g.cell_size) != (first.half_size, first.cell_size):
                raise ValueError("Mixture.generators must share half_size and cell_size, got "
                                 f"{(first.half_size, first.cell_size)} and "
                                 f"{(g.half_size, g.cell_size)}")
        object.__setattr__(self, "generators", gens)
        object.__setattr__(self, "half_size", first.half_size)
        object.__setattr__(self, "cell_size", first.cell_size)
        object.__setattr__(self, "background", first.background)
        if self.weights is None:
            p = np.full(len(gens), 1.0 / len(gens))
        else:
            w = [checks.non_negative(f"Mixture.weights[{k}]", v) for k, v in
                 enumerate(self.weights)]
            if len(w) != len(gens) or sum(w) <= 0.0:
                raise ValueError(f"Mixture.weights = {self.weights!r}: must be {len(gens)} "
                                 "factors >= 0 with a positive sum")
            p = np.array(w) / sum(w)
            object.__setattr__(self, "weights", tuple(w))
        object.__setattr__(self, "_p", p)

    def draw(self, rng: np.random.Generator, heading: float = 0.0) -> FieldDraw:
        """The draw of one of :attr:`generators` (its own :class:`FieldDraw`)."""
        k = int(rng.choice(len(self.generators), p=self._p))
        return self.generators[k].draw(rng, heading)

    def _grid(self, values: tuple[Any, ...]) -> np.ndarray:
        raise NotImplementedError("a Mixture's draws are its generators' (FieldDraw.generator)")


GENERATORS: dict[str, type[TerrainGenerator]] = {
    g.kind: g for g in (Patches, Stripes, Gradient, Gap)}


def terrain_from_spec(spec: Any, name: str = "terrain") -> FrictionField | TerrainGenerator | None:
    """A terrain from an environment's ``terrain`` argument.

    ``None`` (the flat floor), a :class:`FrictionField` or a :class:`TerrainGenerator` are
    returned as they are; a string names a generator with its defaults (``"patches"``,
    ``"stripes"``, ``"gradient"``, ``"gap"``); a dict is ``{"kind": name, **arguments}``,
    or ``{"kind": "mixture", "of": [spec, ...], "weights": [...]}``. Anything else, or
    an unknown kind or argument, raises ``ValueError`` naming it.
    """
    if spec is None or isinstance(spec, (FrictionField, TerrainGenerator)):
        return spec
    kinds = sorted(GENERATORS) + ["mixture"]
    if isinstance(spec, str):
        spec = {"kind": spec}
    if not isinstance(spec, Mapping):
        raise ValueError(f"{name} must be None, a FrictionField, a TerrainGenerator, a kind "
                         f"name or a dict with 'kind', got {type(spec).__name__}")
    args = dict(spec)
    kind = checks.one_of(f"{name}.kind", args.pop("kind", None), kinds)
    if kind == "mixture":
        parts = args.pop("of", None)
        if not isinstance(parts, Sequence) or isinstance(parts, str) or not parts:
            raise ValueError(f"{name}: a mixture needs 'of', a non-empty list of terrain specs")
        gens = [terrain_from_spec(p, f"{name}.of[{k}]") for k, p in enumerate(parts)]
        weights = args.pop("weights", None)
        if args:
            raise ValueError(f"{name}: unknown mixture key(s) {sorted(args)}; allowed: "
                             "kind, of, weights")
        return Mixture(generators=tuple(gens), weights=None if weights is None
                       else tuple(weights))
    cls = GENERATORS[kind]
    allowed = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(args) - set(allowed))
    if unknown:
        raise ValueError(f"{name}: unknown {kind} argument(s) {unknown}; allowed: {allowed}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in args.items()})
