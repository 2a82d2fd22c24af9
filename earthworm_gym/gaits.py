"""Hand-designed gaits: actuator target histories (docs/model.md, "Gaits").

Conventions (docs/model.md, "Conventions"): ``n`` segments, segment ``i`` (0 = head) joins
plate ``i`` to ``i + 1`` with a left actuator ``a_i`` and a right one ``b_i``. A target
array has shape ``(n, 2)`` (one instant) or ``(T, n, 2)`` (a table), float64, with
``[..., 0]`` the left and ``[..., 1]`` the right target length in metres, always inside
``[params.length_contracted, params.length_relaxed]``. A table row is held for
``dt_control`` seconds; the actuator model (docs/model.md, "Actuator model") turns the
steps into smooth length histories.

Two families:

- :class:`DiscreteGait`: Zhan et al.'s ``{n2, n3, n1 | nP}`` gaits, a head-to-tail state
  string of digits 0-3 rotated ``nP`` places toward the tail at each gait step.
- :class:`PhaseGait`: every segment follows the same square-wave contraction with a
  fixed phase lag between neighbours and per-side amplitudes.

and, broader than both (the space ``agents.optimize_gait`` searches with CMA-ES):

- :class:`SegmentGait`: a square wave per segment, each with its own phase and duty
  cycle, per-side amplitudes and one period.

and, broadest, any periodic table on a time grid:

- :class:`TableGait`: one row of per-actuator contractions per step of the period, left
  and right free (``benchmarks/straight_ceiling.py --actuators`` searches these).

A discrete gait's step duration may be left unset (``state_duration=None``); it is then
taken from ``params.gait_state_duration`` wherever ``params`` is passed, and
:attr:`DiscreteGait.period` raises until it is resolved (use :meth:`Gait.period_for`,
:meth:`DiscreteGait.from_params` or :func:`preset` with ``params``).
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from earthworm_gym.checks import finite_real, integer, one_of, positive, real_in
from earthworm_gym.params import RobotParams

__all__ = ["GAIT_TYPES", "PRESETS", "DiscreteGait", "Gait", "PhaseGait", "SegmentGait", "TableGait",
           "gait_from_dict", "gait_to_dict", "preset"]

# Sampling at k * dt_control lands exactly on step / phase boundaries in exact
# arithmetic; this relative slack keeps float rounding (3 * 0.1 = 0.30000000000000004,
# or 0.2999...) from picking the previous step.
_EPS = 1e-9

_STATE_LENGTHS = {  # digit -> (left is contracted, right is contracted)
    "0": (False, False),
    "1": (True, True),
    "2": (True, False),
    "3": (False, True),
}


class Gait(abc.ABC):
    """A periodic hand-designed gait for a robot of :attr:`n_segments` segments."""

    #: Number of segments n the gait drives.
    n_segments: int
    #: Gait period in s (a :class:`DiscreteGait` without ``state_duration`` raises).
    period: float

    @abc.abstractmethod
    def mirror(self) -> Gait:
        """The same gait with left and right swapped."""

    @abc.abstractmethod
    def _targets_at(self, t: np.ndarray, params: RobotParams) -> np.ndarray:
        """Targets ``(len(t), n, 2)`` in m at the times ``t`` (s); inputs already checked."""

    def period_for(self, params: RobotParams) -> float:
        """Gait period in s for a robot with ``params`` (equals :attr:`period` when set)."""
        self._check_params(params)
        return self.period

    def target_at(self, t: float, params: RobotParams) -> np.ndarray:
        """Target lengths commanded at time ``t``.

        Parameters
        ----------
        t : float
            Time in s (any finite real; the gait is periodic, t = 0 starts a period).
        params : RobotParams
            Robot whose ``n_segments`` must equal the gait's; gives ``l_min``, ``l_max``.

        Returns
        -------
        np.ndarray, shape (n, 2), float64
            ``[:, 0]`` left, ``[:, 1]`` right target length in m.
        """
        t = finite_real("t", t)
        self._check_params(params)
        return self._targets_at(np.array([t]), params)[0]

    def targets(self, params: RobotParams, dt_control: float, n_periods: float) -> np.ndarray:
        """Target table for ``n_periods`` periods at the control interval ``dt_control``.

        Row ``k`` is :meth:`target_at` sampled at the *start* of its control interval,
        ``t = k * dt_control``, and is held for ``dt_control`` s. The table has
        ``T = round(n_periods * period / dt_control)`` rows.

        Parameters
        ----------
        params : RobotParams
            Robot; ``params.n_segments`` must equal the gait's.
        dt_control : float
            Control interval in s, finite and > 0.
        n_periods : float
            Number of gait periods, finite and > 0.

        Returns
        -------
        np.ndarray, shape (T, n, 2), float64
            Target lengths in m within ``[length_contracted, length_relaxed]``.
        """
        dt = positive("dt_control", dt_control)
        n_per = positive("n_periods", n_periods)
        period = self.period_for(params)
        rows = round(n_per * period / dt)
        if rows < 1:
            raise ValueError(
                f"n_periods * period / dt_control = {n_per * period / dt!r}: must be >= 0.5 so "
                "that the table has at least one row"
            )
        return self._targets_at(np.arange(rows) * dt, params)

    def _check_params(self, params: RobotParams) -> None:
        if not isinstance(params, RobotParams):
            raise ValueError(f"params = {params!r}: must be a RobotParams")
        if params.n_segments != self.n_segments:
            raise ValueError(
                f"params.n_segments = {params.n_segments}: must equal the gait's n_segments "
                f"= {self.n_segments}"
            )


@dataclasses.dataclass(frozen=True)
class DiscreteGait(Gait):
    """Zhan et al.'s discrete gait ``{n2, n3, n1 | nP}`` (docs/model.md, "Gaits").

    Parameters
    ----------
    states : str
        Initial state string ``S0``, head to tail, one digit per segment: ``'0'`` relaxed
        (a = b = l_max), ``'1'`` contracted (a = b = l_min), ``'2'`` left-contracted
        (a = l_min, b = l_max, bends left), ``'3'`` right-contracted (a = l_max, b = l_min).
    n_p : int
        Places the wave moves toward the tail per gait step (any integer; negative runs
        it toward the head). At step ``j`` segment ``i`` is in state ``S0[(i - j*nP) mod n]``.
    state_duration : float or None
        Dwell per gait step in s; ``None`` takes ``params.gait_state_duration`` wherever
        ``params`` is given (then :attr:`period` raises; use :meth:`period_for`).
    """

    states: str
    n_p: int = 1
    state_duration: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.states, str) or not self.states:
            raise ValueError(f"DiscreteGait.states = {self.states!r}: must be a non-empty string")
        bad = sorted(set(self.states) - set(_STATE_LENGTHS))
        if bad:
            raise ValueError(
                f"DiscreteGait.states = {self.states!r}: has {bad}; allowed digits are "
                "'0', '1', '2', '3'"
            )
        object.__setattr__(self, "n_p", integer("DiscreteGait.n_p", self.n_p))
        if self.state_duration is not None:
            object.__setattr__(
                self, "state_duration",
                positive("DiscreteGait.state_duration", self.state_duration),
            )

    @classmethod
    def from_params(cls, states: str, params: RobotParams, n_p: int = 1) -> DiscreteGait:
        """A gait whose step duration is ``params.gait_state_duration`` (resolved now)."""
        gait = cls(states, n_p, params.gait_state_duration)
        gait._check_params(params)
        return gait

    # ------------------------------------------------------------------ structure
    @property
    def n_segments(self) -> int:  # type: ignore[override]
        return len(self.states)

    @property
    def n1(self) -> int:
        """Number of contracted (anchoring) segments."""
        return self.states.count("1")

    @property
    def n2(self) -> int:
        """Number of left-contracted (left-bent) segments."""
        return self.states.count("2")

    @property
    def n3(self) -> int:
        """Number of right-contracted (right-bent) segments."""
        return self.states.count("3")

    @property
    def family(self) -> str:
        """``'rectilinear'`` (n2 = n3 = 0), ``'sidewinding'`` (n2 = n3 > 0) or ``'circular'``."""
        if self.n2 == self.n3:
            return "rectilinear" if self.n2 == 0 else "sidewinding"
        return "circular"

    @property
    def steps_per_period(self) -> int:
        """Gait steps in one period: n / gcd(n, nP)."""
        return self.n_segments // math.gcd(self.n_segments, self.n_p)

    def state_string(self, step: int) -> str:
        """State string (head to tail) at gait step ``step``: S0 rotated step*nP toward the tail."""
        n = self.n_segments
        return "".join(self.states[(i - step * self.n_p) % n] for i in range(n))

    # ------------------------------------------------------------------ timing
    @property
    def period(self) -> float:  # type: ignore[override]
        """Gait period in s: steps_per_period * state_duration."""
        if self.state_duration is None:
            raise ValueError(
                "DiscreteGait.state_duration is None: pass state_duration, build with "
                "DiscreteGait.from_params(...), or use period_for(params)"
            )
        return self.steps_per_period * self.state_duration

    def duration_for(self, params: RobotParams) -> float:
        """Step duration in s: :attr:`state_duration`, else ``params.gait_state_duration``."""
        if self.state_duration is not None:
            return self.state_duration
        return float(params.gait_state_duration)

    def period_for(self, params: RobotParams) -> float:
        self._check_params(params)
        return self.steps_per_period * self.duration_for(params)

    def mirror(self) -> DiscreteGait:
        return dataclasses.replace(self, states=self.states.translate(str.maketrans("23", "32")))

    def _targets_at(self, t: np.ndarray, params: RobotParams) -> np.ndarray:
        n = self.n_segments
        step = np.floor(t / self.duration_for(params) + _EPS).astype(np.int64)
        digits = np.array([int(c) for c in self.states])
        idx = (np.arange(n)[None, :] - step[:, None] * self.n_p) % n
        s = digits[idx]  # (T, n) state of each segment at each time
        left = (s == 1) | (s == 2)
        right = (s == 1) | (s == 3)
        contracted = np.stack([left, right], axis=-1)
        return np.where(contracted, params.length_contracted, params.length_relaxed).astype(
            np.float64
        )


@dataclasses.dataclass(frozen=True)
class PhaseGait(Gait):
    """Phase-coordinated square-wave gait (docs/model.md, "Gaits"; Fang et al. 2015).

    Every segment follows the contraction ``c(t)`` in {0, 1}: 1 for the first
    ``duty * period`` of each period, else 0. Segment ``i`` (0 = head) follows
    ``c(t - i * lag)``; its targets are ``l_max - c * amplitude_left * stroke`` (left)
    and ``l_max - c * amplitude_right * stroke`` (right).

    Parameters
    ----------
    period : float
        Period in s, > 0.
    lag : float
        Phase lag between neighbouring segments in s (any finite real, taken modulo
        ``period``); 0 contracts all segments together, ``period / n`` runs one wave.
    amplitude_left, amplitude_right : float
        Fractions of the stroke in [0, 1]; equal values go straight, unequal ones bend.
    duty : float
        Contracted fraction of the period, in (0, 1).
    n_segments : int
        Number of segments n >= 1 (must match ``params.n_segments``).
    """

    period: float
    lag: float
    amplitude_left: float = 1.0
    amplitude_right: float = 1.0
    duty: float = 0.5
    n_segments: int = 6

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "period", positive("PhaseGait.period", self.period))
        set_(self, "lag", finite_real("PhaseGait.lag", self.lag))
        for name in ("amplitude_left", "amplitude_right"):
            set_(self, name, real_in(f"PhaseGait.{name}", getattr(self, name), 0.0, 1.0))
        duty = finite_real("PhaseGait.duty", self.duty)
        if not 0.0 < duty < 1.0:
            raise ValueError(f"PhaseGait.duty = {duty!r}: must be in (0, 1)")
        set_(self, "duty", duty)
        set_(self, "n_segments", integer("PhaseGait.n_segments", self.n_segments, low=1))

    def mirror(self) -> PhaseGait:
        return dataclasses.replace(
            self, amplitude_left=self.amplitude_right, amplitude_right=self.amplitude_left
        )

    def contraction(self, t: np.ndarray | float) -> np.ndarray:
        """``c(t)`` in {0., 1.} for the head segment at times ``t`` (s), same shape as ``t``."""
        phase = np.mod(np.asarray(t, dtype=np.float64) / self.period + _EPS, 1.0)
        return (phase < self.duty).astype(np.float64)

    def _targets_at(self, t: np.ndarray, params: RobotParams) -> np.ndarray:
        c = self.contraction(t[:, None] - np.arange(self.n_segments)[None, :] * self.lag)
        amp = np.array([self.amplitude_left, self.amplitude_right])
        out = params.length_relaxed - c[..., None] * amp * params.stroke
        # Amplitudes <= 1 keep this >= l_min up to rounding; clip so the contract is exact.
        return np.clip(out, params.length_contracted, params.length_relaxed)


@dataclasses.dataclass(frozen=True)
class SegmentGait(Gait):
    """A square-wave gait with a phase and a duty cycle per segment.

    Segment ``i`` (0 = head) is contracted while ``(t / period - phases[i]) mod 1 <
    duties[i]``; its targets are then ``l_max - amplitude_left * stroke`` (left) and
    ``l_max - amplitude_right * stroke`` (right), else ``l_max``. A :class:`PhaseGait`
    is the case ``phases[i] = i * lag / period`` with one duty.

    Parameters
    ----------
    period : s, > 0.
    phases : (n,) fractions of the period (any finite reals, taken modulo 1).
    duties : (n,) contracted fractions of the period, each in [0, 1].
    amplitude_left, amplitude_right : fractions of the stroke in [0, 1].
    """

    period: float
    phases: tuple[float, ...]
    duties: tuple[float, ...]
    amplitude_left: float = 1.0
    amplitude_right: float = 1.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "period", positive("SegmentGait.period", self.period))
        phases = tuple(finite_real(f"SegmentGait.phases[{i}]", v)
                       for i, v in enumerate(self.phases))
        duties = tuple(real_in(f"SegmentGait.duties[{i}]", v, 0.0, 1.0)
                       for i, v in enumerate(self.duties))
        if not phases or len(phases) != len(duties):
            raise ValueError(f"SegmentGait: phases ({len(phases)}) and duties ({len(duties)}) "
                             "need one entry per segment, at least one")
        set_(self, "phases", phases)
        set_(self, "duties", duties)
        for name in ("amplitude_left", "amplitude_right"):
            set_(self, name, real_in(f"SegmentGait.{name}", getattr(self, name), 0.0, 1.0))

    @property
    def n_segments(self) -> int:  # type: ignore[override]
        return len(self.phases)

    def mirror(self) -> SegmentGait:
        return dataclasses.replace(
            self, amplitude_left=self.amplitude_right, amplitude_right=self.amplitude_left
        )

    def _targets_at(self, t: np.ndarray, params: RobotParams) -> np.ndarray:
        phase = np.mod(t[:, None] / self.period - np.array(self.phases)[None, :] + _EPS, 1.0)
        c = (phase < np.array(self.duties)[None, :]).astype(np.float64)
        amp = np.array([self.amplitude_left, self.amplitude_right])
        out = params.length_relaxed - c[..., None] * amp * params.stroke
        return np.clip(out, params.length_contracted, params.length_relaxed)


@dataclasses.dataclass(frozen=True)
class TableGait(Gait):
    """A periodic table of contractions: row ``k`` of ``contraction`` holds during
    ``[k, k + 1) period / L`` of each period (L rows).

    ``contraction[k][2i]`` and ``contraction[k][2i + 1]`` are segment ``i``'s left and right
    actuator contractions as fractions of the stroke (0 relaxed, 1 fully contracted):
    targets ``l_max - c stroke``. Every :class:`SegmentGait` whose phase boundaries lie on
    the rows' grid is such a table; unlike it, a table may time a segment's left and right
    actuators differently.

    Parameters
    ----------
    period : s, > 0.
    contraction : L >= 1 rows of 2n entries (a1 b1 a2 b2 ..), each in [0, 1].
    """

    period: float
    contraction: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "period", positive("TableGait.period", self.period))
        try:
            rows = tuple(tuple(row) for row in self.contraction)
        except TypeError:
            raise ValueError(f"TableGait.contraction = {self.contraction!r}: must be a sequence "
                             "of rows, each a sequence of 2n contractions in [0, 1]") from None
        width = len(rows[0]) if rows else 0
        if width == 0 or width % 2 or any(len(row) != width for row in rows):
            raise ValueError("TableGait.contraction: needs at least one row, every row of the "
                             f"same even length 2n (a1 b1 .. an bn), got row lengths "
                             f"{[len(row) for row in rows]}")
        set_(self, "contraction", tuple(
            tuple(real_in(f"TableGait.contraction[{k}][{j}]", v, 0.0, 1.0)
                  for j, v in enumerate(row)) for k, row in enumerate(rows)))

    @property
    def n_segments(self) -> int:  # type: ignore[override]
        return len(self.contraction[0]) // 2

    def mirror(self) -> TableGait:
        c = np.array(self.contraction)
        c = c.reshape(len(c), -1, 2)[:, :, ::-1].reshape(len(c), -1)
        return dataclasses.replace(self, contraction=tuple(map(tuple, c.tolist())))

    def _targets_at(self, t: np.ndarray, params: RobotParams) -> np.ndarray:
        c = np.array(self.contraction)
        row = np.floor(np.mod(t / self.period + _EPS, 1.0) * len(c)).astype(np.int64)
        out = params.length_relaxed - c[np.minimum(row, len(c) - 1)].reshape(
            len(t), -1, 2) * params.stroke
        return np.clip(out, params.length_contracted, params.length_relaxed)


#: The gait classes that serialise (:func:`gait_to_dict`), by their ``type`` name.
GAIT_TYPES: dict[str, type[Gait]] = {cls.__name__: cls for cls in
                                     (DiscreteGait, PhaseGait, SegmentGait, TableGait)}


def gait_to_dict(gait: Gait) -> dict[str, Any]:
    """A JSON-able description of a gait of :data:`GAIT_TYPES`: ``type`` and its fields."""
    if GAIT_TYPES.get(type(gait).__name__) is not type(gait):
        raise ValueError(f"gait = {gait!r}: only {', '.join(GAIT_TYPES)} serialise")
    return {"type": type(gait).__name__, **dataclasses.asdict(gait)}


def gait_from_dict(data: Mapping[str, Any]) -> Gait:
    """Inverse of :func:`gait_to_dict` (JSON lists read back as tuples)."""
    if not isinstance(data, Mapping):
        raise ValueError(f"gait = {data!r}: must be a mapping with 'type' (gait_to_dict's)")
    kind = GAIT_TYPES[one_of("gait type", data.get("type"), sorted(GAIT_TYPES))]
    return kind(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()
                   if k != "type"})


#: Preset name -> (head of the state string, nP); the string is padded with '0' to n.
#: For n = 6: rectilinear {0,0,2|1} "110000", circular_left {1,0,1|1} "210000",
#: circular_right {0,1,1|1} "310000", sidewinding {1,1,3|1} "311120".
#: Sidewinding uses "311120": on the dynamic model it settles to a nearly straight path
#: sloped to the body axis, while the kinematic model slopes and turns it (the disagreement
#: the paper reports); docs/model.md (Gaits) gives the measured slopes and heading changes
#: of it and of the other candidates (python -m earthworm_gym.paper --search-sidewinding).
PRESETS: dict[str, tuple[str, int]] = {
    "rectilinear": ("11", 1),
    "circular_left": ("21", 1),
    "circular_right": ("31", 1),
    "sidewinding": ("31112", 1),
}


def preset(
    name: str, params: RobotParams | None = None, n_segments: int | None = None
) -> DiscreteGait:
    """A preset discrete gait of :data:`PRESETS`.

    Parameters
    ----------
    name : str
        One of ``PRESETS`` (rectilinear, circular_left, circular_right, sidewinding).
    params : RobotParams, optional
        If given, the gait gets ``params.n_segments`` segments and the step duration
        ``params.gait_state_duration`` (resolved now). Without it the step duration is
        left to be taken from the ``params`` of later calls.
    n_segments : int, optional
        Number of segments when ``params`` is not given (default 6).

    Returns
    -------
    DiscreteGait
        State string ``head + '0' * (n - len(head))``.
    """
    one_of("gait preset", name, sorted(PRESETS))
    if params is not None and not isinstance(params, RobotParams):
        raise ValueError(f"params = {params!r}: must be a RobotParams or None (the number of "
                         "segments alone: n_segments=...)")
    if params is not None:
        if n_segments is not None and n_segments != params.n_segments:
            raise ValueError(
                f"n_segments = {n_segments!r}: must equal params.n_segments = "
                f"{params.n_segments} (or be omitted)"
            )
        n = params.n_segments
    else:
        n = integer("n_segments", 6 if n_segments is None else n_segments)
    head, n_p = PRESETS[name]
    if n < len(head):
        raise ValueError(
            f"n_segments = {n}: preset {name!r} ({head!r}) needs n_segments >= {len(head)}"
        )
    duration = None if params is None else params.gait_state_duration
    return DiscreteGait(head + "0" * (n - len(head)), n_p, duration)
