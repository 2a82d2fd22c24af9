"""Actuator faults: an actuator stuck at a length, or slowed to a fraction of its speed.

A fault hits one segment's left actuator, its right actuator, or both (``side``), for a
whole episode:

* ``stuck``: the actuator ignores its commands and holds the length of the command
  ``value`` in [-1, 1] (the actions' encoding: -1 fully contracted, +1 relaxed). The robot
  starts relaxed, so an actuator stuck short reaches its length in the first control
  step, under its usual speed and acceleration limits, and stays there;
* ``slow``: the actuator's speed limit is ``value`` in (0, 1] times ``v_max`` (a weak
  motor, or one fighting a damaged transmission); its acceleration limit is unchanged.

The environments take them through their ``actuator_faults`` keyword (a fixed
:class:`ActuatorFault` for every episode, or a :class:`FaultGenerator` drawn per episode
and robot from the robot's seeded generator), and ``reset(options={"actuator_fault":
...})`` fixes one episode's fault (an evaluation replays held-out faults so). The policy
is not told: it observes the actuator lengths and rates, where a fault shows.
``info`` reports the fault (:data:`INFO_COLUMNS`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from . import checks

__all__ = ["FAULT_KINDS", "FAULT_SIDES", "INFO_COLUMNS", "ActuatorFault", "FaultGenerator",
           "held_out_faults", "fault_from_spec", "faults_from_spec"]

#: Sides a fault hits; ``info["fault_side"]`` is the index + 1 (0: no fault).
FAULT_SIDES = ("left", "right", "both")
#: Kinds of fault; ``info["fault_kind"]`` is the index + 1 (0: no fault).
FAULT_KINDS = ("stuck", "slow")
#: The info keys of a faulted environment, with their types: the segment (1..n, 0: no
#: fault), side and kind codes (above), and the value (the stuck command, or the speed
#: fraction; 0 with no fault).
INFO_COLUMNS = (("fault_segment", int), ("fault_side", int), ("fault_kind", int),
                ("fault_value", float))


@dataclasses.dataclass(frozen=True)
class ActuatorFault:
    """One episode's fault (validated on construction; :meth:`check_segments` against a
    robot).

    Attributes
    ----------
    segment : the segment, 1 (at the head) to n.
    side : ``"left"`` (actuator a_j), ``"right"`` (b_j) or ``"both"``.
    kind : ``"stuck"`` or ``"slow"``.
    value : ``stuck``: the held command in [-1, 1]; ``slow``: the speed fraction in (0, 1].
    """

    segment: int
    side: str
    kind: str
    value: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "segment", checks.integer("fault segment", self.segment,
                                                           low=1))
        checks.one_of("fault side", self.side, FAULT_SIDES)
        checks.one_of("fault kind", self.kind, FAULT_KINDS)
        if self.kind == "stuck":
            value = checks.real_in("stuck fault value (the held command)", self.value,
                                   -1.0, 1.0)
        else:
            value = checks.finite_real("slow fault value (the speed fraction)", self.value)
            if not 0.0 < value <= 1.0:
                raise ValueError(f"slow fault value (the speed fraction) = {self.value!r}: "
                                 "must be in (0, 1]")
        object.__setattr__(self, "value", value)

    def check_segments(self, n_segments: int) -> ActuatorFault:
        """Itself, if the robot of ``n_segments`` has its segment; else ``ValueError``."""
        if self.segment > n_segments:
            raise ValueError(f"fault segment = {self.segment}: must be in [1, {n_segments}] "
                             "(the robot's segments)")
        return self

    @property
    def actuators(self) -> tuple[int, ...]:
        """Indices of the faulted actuators in the action order (a_1, b_1, ..., a_n, b_n)."""
        left = 2 * (self.segment - 1)
        return {"left": (left,), "right": (left + 1,), "both": (left, left + 1)}[self.side]

    @property
    def info_values(self) -> tuple[int, int, int, float]:
        """Its :data:`INFO_COLUMNS` values."""
        return (self.segment, FAULT_SIDES.index(self.side) + 1,
                FAULT_KINDS.index(self.kind) + 1, self.value)

    @property
    def label(self) -> str:
        """A short name, e.g. ``a3 stuck -1`` or ``a3+b3 slow 0.5``."""
        names = {"left": f"a{self.segment}", "right": f"b{self.segment}",
                 "both": f"a{self.segment}+b{self.segment}"}[self.side]
        return f"{names} {self.kind} {self.value:g}"


def _items(name: str, value: Any) -> tuple[Any, ...]:
    """``value``, a list or tuple (not a string), as a tuple."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ValueError(f"{name} = {value!r}: must be a list")
    return tuple(value)


@dataclasses.dataclass(frozen=True)
class FaultGenerator:
    """Faults drawn per episode and robot: with probability ``probability`` one fault,
    its segment uniform over the robot's segments (or over ``segments``), side and kind
    with equal odds among ``sides`` and ``kinds``, the stuck command uniform in
    ``stuck_range`` and the speed fraction uniform in ``slow_range``.

    Draws from the robot's generator, in this order: ``random()`` (whether a fault), and
    only then the segment (``integers``), the side, the kind and the value.
    """

    probability: float = 0.8
    sides: tuple[str, ...] = FAULT_SIDES
    kinds: tuple[str, ...] = FAULT_KINDS
    stuck_range: tuple[float, float] = (-1.0, 1.0)
    slow_range: tuple[float, float] = (0.2, 0.8)
    segments: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "probability", checks.real_in("actuator_faults probability",
                                                 self.probability, 0.0, 1.0))
        for name, allowed in (("sides", FAULT_SIDES), ("kinds", FAULT_KINDS)):
            values = _items(f"actuator_faults {name}", getattr(self, name))
            if not values or any(v not in allowed for v in values) or \
                    len(set(values)) != len(values):
                raise ValueError(f"actuator_faults {name} = {getattr(self, name)!r}: must be "
                                 f"distinct values among {allowed}")
            set_(self, name, values)
        set_(self, "stuck_range", checks.real_range(
            "actuator_faults stuck_range", self.stuck_range, lo_bound=-1.0, hi_bound=1.0))
        set_(self, "slow_range", checks.real_range(
            "actuator_faults slow_range", self.slow_range, positive_low=True, hi_bound=1.0))
        if self.segments is not None:
            segs = tuple(checks.integer("actuator_faults segments", s, low=1)
                         for s in _items("actuator_faults segments", self.segments))
            if not segs or len(set(segs)) != len(segs):
                raise ValueError(f"actuator_faults segments = {self.segments!r}: must be "
                                 "distinct segment numbers (1 = head)")
            set_(self, "segments", segs)

    def check_segments(self, n_segments: int) -> FaultGenerator:
        """Itself, if the robot of ``n_segments`` has every segment it may draw."""
        if self.segments is not None and max(self.segments) > n_segments:
            raise ValueError(f"actuator_faults segments = {self.segments}: must be in "
                             f"[1, {n_segments}] (the robot's segments)")
        return self

    def draw(self, rng: np.random.Generator, n_segments: int) -> ActuatorFault | None:
        """One episode's fault (None: the robot is sound this episode)."""
        if not rng.random() < self.probability:
            return None
        segments = self.segments or tuple(range(1, n_segments + 1))
        segment = segments[int(rng.integers(len(segments)))]
        side = self.sides[int(rng.integers(len(self.sides)))]
        kind = self.kinds[int(rng.integers(len(self.kinds)))]
        lo, hi = self.stuck_range if kind == "stuck" else self.slow_range
        return ActuatorFault(segment, side, kind, float(rng.uniform(lo, hi)))


def fault_from_spec(name: str, spec: Any) -> ActuatorFault | None:
    """One fault from ``spec``: None (no fault), an :class:`ActuatorFault` or a dict of its
    fields (``segment``, ``side``, ``kind``, ``value``). ``name`` names the input in errors."""
    if spec is None or isinstance(spec, ActuatorFault):
        return spec
    if isinstance(spec, Mapping):
        fields = {f.name for f in dataclasses.fields(ActuatorFault)}
        if set(spec) != fields:
            raise ValueError(f"{name} = {dict(spec)!r}: needs exactly the keys "
                             f"{sorted(fields)}")
        return ActuatorFault(**dict(spec))
    raise ValueError(f"{name} must be None, an ActuatorFault or a dict with the keys "
                     f"segment, side, kind, value; got {type(spec).__name__}")


def faults_from_spec(spec: Any) -> ActuatorFault | FaultGenerator | None:
    """The ``actuator_faults`` option: None (sound actuators), a fixed fault (an
    :class:`ActuatorFault` or a dict of its fields), or a generator (a
    :class:`FaultGenerator`, a dict of its fields, or ``"default"`` for its defaults)."""
    if spec is None or isinstance(spec, (ActuatorFault, FaultGenerator)):
        return spec
    if isinstance(spec, str) and spec == "default":
        return FaultGenerator()
    if isinstance(spec, Mapping):
        if "segment" in spec:
            return fault_from_spec("actuator_faults", spec)
        fields = {f.name for f in dataclasses.fields(FaultGenerator)}
        unknown = sorted(set(spec) - fields)
        if unknown:
            raise ValueError(f"actuator_faults has unknown key(s) {unknown}; allowed: "
                             f"{sorted(fields)} (a generator) or segment, side, kind, value "
                             "(one fixed fault)")
        return FaultGenerator(**{k: (tuple(v) if isinstance(v, list) else v)
                                 for k, v in spec.items()})
    raise ValueError("actuator_faults must be None, 'default', an ActuatorFault, a "
                     f"FaultGenerator or a dict; got {type(spec).__name__}")


def held_out_faults(n_segments: int, slow_fraction: float = 0.5,
                    sides: Sequence[str] = ("left", "right")) -> tuple[ActuatorFault, ...]:
    """The evaluation's faults: each actuator in turn (segment 1 to n, left then right)
    stuck relaxed (+1), stuck contracted (-1) and at ``slow_fraction`` of its speed."""
    out = []
    for segment in range(1, n_segments + 1):
        for side in sides:
            out += [ActuatorFault(segment, side, "stuck", 1.0),
                    ActuatorFault(segment, side, "stuck", -1.0),
                    ActuatorFault(segment, side, "slow", slow_fraction)]
    return tuple(out)
