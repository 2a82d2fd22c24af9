"""Grid search over the hand-designed gaits (the discrete and phase gaits of docs/model.md, Gaits).

"A learned policy beats the hand-designed gaits" is measured against the best gait of
both hand-designed families, not against one preset:

- :class:`~earthworm_gym.gaits.DiscreteGait` waves (Zhan et al.'s ``{n2, n3, n1 | nP}``)
  over the number of contracted segments, ``nP`` and the gait-step duration;
- :class:`~earthworm_gym.gaits.PhaseGait` square waves over the period, the phase lag
  between neighbouring segments, the per-side amplitudes and the duty cycle.

Usage::

    python -m agents.gait_search [--kind straight|turn|both] [--model dynamic|kinematic]
                                 [--top 10] [--processes 2]

API: :func:`straight_candidates`, :func:`turn_candidates`, :func:`evaluate_gait`,
:func:`evaluate_candidates`, :func:`rank`, :func:`search`, :func:`best_straight`,
:func:`best_turn`; :func:`gait_to_dict` and :func:`gait_from_dict` (gaits as JSON).

Conventions.

- Every gait runs ``settle_periods + periods`` periods from rest on the control grid
  ``dt_control`` (default :data:`DT_CONTROL` = 0.1 s, the registered environments'
  control period) and is measured over the last ``periods`` whole periods (GAITS.md
  section 4, :mod:`earthworm_gym.metrics`).
- The grids keep only gaits whose every switching instant (gait steps, phase lags,
  the end of the contracted part of the period) is a multiple of ``dt_control``, so a
  gait is exactly what its label says, and a policy that replays
  ``gait.target_at(k * dt_control)`` at the same control period reproduces it. A finer
  ``dt_control`` (``--dt 0.05``) admits more gaits (0.05, 0.15, 0.25 and 0.75 s steps,
  more lags), which a policy acting every 0.1 s cannot express.
- The search is deterministic: the candidates come in a fixed order, each simulation
  is independent and deterministic, ties keep the candidate order; the numbers are
  identical for any number of processes.
- Turning candidates bend left (state ``'2'``, ``amplitude_left > amplitude_right``);
  ``gait.mirror()`` is the right-turning twin (same numbers, opposite heading rate;
  the model is left-right symmetric to rounding).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import time
from collections.abc import Iterable, Sequence
from fractions import Fraction
from itertools import product
from typing import Any

import numpy as np

from earthworm_gym import checks, metrics
from earthworm_gym.gaits import (  # gait_to_dict, gait_from_dict: re-exported here
    DiscreteGait,
    Gait,
    PhaseGait,
    TableGait,
    gait_from_dict,
    gait_to_dict,
)
from earthworm_gym.params import RobotParams
from earthworm_gym.simulate import simulate

__all__ = [
    "gait_from_dict",
    "gait_to_dict",
    "DT_CONTROL",
    "KINDS",
    "MODELS",
    "best_straight",
    "best_turn",
    "evaluate_candidates",
    "evaluate_gait",
    "format_table",
    "gait_label",
    "is_straight",
    "rank",
    "search",
    "straight_candidates",
    "turn_candidates",
]

#: Control period (s) at which the gaits are sampled and simulated: the registered
#: environments' default, so that a policy acting at that period can replay any candidate.
DT_CONTROL = 0.1
#: Search kinds and the models a search may use (the explicit validation model is too slow).
KINDS = ("straight", "turn")
MODELS = ("dynamic", "kinematic")

#: Discrete gait-step durations (s); only those on the control grid are kept (at
#: dt_control = 0.1: 0.1, 0.2, 0.3, 0.4, 0.5, 1.0). With the defaults a full stroke takes
#: stroke / v_max + v_max / a_max = 0.415 s; shorter steps give partial strokes.
STEP_DURATIONS = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.75, 1.0)
#: Wave speeds nP (segments per gait step) tried for the discrete gaits.
WAVE_STEPS = (1, 2)
#: Phase-gait periods (s), denser where the fastest gaits are (the servo needs 0.415 s
#: per full stroke). Only the (period, lag, duty) triples on the control grid are kept.
PHASE_PERIODS = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.2, 1.5, 1.8, 2.4, 3.0, 3.6,
                 4.8, 6.0)
#: Phase lags are ``k * period / (LAG_DIVISIONS_PER_SEGMENT * n)``, k = 0 .. 2n - 1: a
#: resolution of half a segment's share of the period, all the way round (lag is taken
#: modulo the period: k < n is a head-to-tail wave, k > n a tail-to-head one).
LAG_DIVISIONS_PER_SEGMENT = 2
DUTIES = (0.25, 0.5, 0.75)
#: Equal per-side amplitudes (fractions of the stroke) of the straight phase gaits.
STRAIGHT_AMPLITUDES = (0.5, 0.75, 1.0)
#: (left, right) amplitudes of the turning phase gaits: bend left, one side full or off.
TURN_AMPLITUDES = ((1.0, 0.0), (1.0, 0.25), (1.0, 0.5), (1.0, 0.75),
                   (0.75, 0.0), (0.5, 0.0), (0.25, 0.0))

#: The small grid of ``coarse=True`` (tests, quick looks).
COARSE_STEP_DURATIONS = (0.25, 0.5)
COARSE_PHASE_PERIODS = (1.2, 3.0)
COARSE_DUTIES = (0.5,)
COARSE_STRAIGHT_AMPLITUDES = (1.0,)
COARSE_TURN_AMPLITUDES = ((1.0, 0.0),)

#: Straight-gait filter: |lateral drift| below this fraction of the distance travelled ...
STRAIGHT_MAX_DRIFT = 0.02
#: ... and |heading change| below this many degrees per period, moving forward.
STRAIGHT_MAX_HEADING_DEG = 2.0
#: The circle fit gives the turning radius only when the heading changes by at least this
#: many degrees over the measured periods (else the radius is ``inf``).
RADIUS_MIN_HEADING_DEG = 1.0

_GRID_EPS = 1e-9


# ---------------------------------------------------------------------------- candidates
def _on_grid(x: float, dt: float) -> bool:
    """Whether ``x`` (s) is a whole number of control intervals ``dt``."""
    q = x / dt
    return abs(q - round(q)) <= _GRID_EPS * max(1.0, abs(q))


def _check_dt(dt_control: float) -> float:
    if isinstance(dt_control, bool) or not isinstance(dt_control, (int, float)) or not (
            math.isfinite(dt_control) and dt_control > 0):
        raise ValueError(f"dt_control = {dt_control!r} s: must be a finite number > 0")
    return float(dt_control)


def _dedupe(params: RobotParams, gaits: Iterable[Gait], dt: float) -> list[Gait]:
    """Drop gaits whose one-period target table (and period) repeats an earlier one's."""
    seen: set[tuple[int, bytes]] = set()
    out = []
    for g in gaits:
        period = g.period_for(params)
        table = g.targets(params, dt, 1)
        key = (round(period / dt), np.ascontiguousarray(table).tobytes())
        if key not in seen:
            seen.add(key)
            out.append(g)
    return out


def _discrete(params: RobotParams, strings: Sequence[str], durations: Sequence[float],
              wave_steps: Sequence[int], dt: float) -> list[Gait]:
    n = params.n_segments
    out: list[Gait] = []
    for s, n_p, d in product(strings, wave_steps, durations):
        if n_p % n == 0 or not _on_grid(d, dt):
            continue  # nP = 0 mod n never moves the wave
        out.append(DiscreteGait(s, n_p, float(d)))
    return out


def _phase(params: RobotParams, periods: Sequence[float], amplitudes: Sequence[tuple],
           duties: Sequence[float], lag_steps: Sequence[int], dt: float) -> list[Gait]:
    n = params.n_segments
    div = LAG_DIVISIONS_PER_SEGMENT * n
    out: list[Gait] = []
    for period, k, (a_left, a_right), duty in product(periods, lag_steps, amplitudes, duties):
        lag = k * period / div
        if not (_on_grid(period, dt) and _on_grid(lag, dt) and _on_grid(duty * period, dt)):
            continue
        out.append(PhaseGait(float(period), lag, float(a_left), float(a_right), float(duty), n))
    return out


def straight_candidates(params: RobotParams, coarse: bool = False,
                        dt_control: float = DT_CONTROL) -> list[Gait]:
    """Hand-designed straight gaits of both families, in a fixed order.

    Discrete waves ``'1' * K + '0' * (n - K)``, K = 1 .. n-1, nP in :data:`WAVE_STEPS`,
    step durations :data:`STEP_DURATIONS`; then phase gaits with equal amplitudes
    :data:`STRAIGHT_AMPLITUDES`, periods :data:`PHASE_PERIODS`, lags
    ``k * period / (2 n)`` for k = 0 .. 2n-1 and duties :data:`DUTIES`. Only gaits on the
    ``dt_control`` grid are kept, and a gait whose target table repeats an earlier one's
    is dropped. ``coarse=True`` gives a small grid (nP = 1, two durations, two periods,
    lags ``k * period / n``, amplitude 1, duty 0.5).
    """
    dt = _check_dt(dt_control)
    n = params.n_segments
    strings = ["1" * k + "0" * (n - k) for k in range(1, n)]
    if coarse:
        disc = _discrete(params, strings, COARSE_STEP_DURATIONS, (1,), dt)
        lags = range(0, LAG_DIVISIONS_PER_SEGMENT * n, LAG_DIVISIONS_PER_SEGMENT)
        phase = _phase(params, COARSE_PHASE_PERIODS, [(a, a) for a in COARSE_STRAIGHT_AMPLITUDES],
                       COARSE_DUTIES, lags, dt)
    else:
        disc = _discrete(params, strings, STEP_DURATIONS, WAVE_STEPS, dt)
        phase = _phase(params, PHASE_PERIODS, [(a, a) for a in STRAIGHT_AMPLITUDES], DUTIES,
                       range(LAG_DIVISIONS_PER_SEGMENT * n), dt)
    return _dedupe(params, disc + phase, dt)


def _turn_strings(n: int, coarse: bool) -> list[str]:
    """Left-bending discrete waves: one contiguous block of '1'/'2' with at least one '2'."""
    if coarse:
        heads = ["2" + "1" * k for k in range(0, min(3, n))]
        heads += ["1" * k + "2" for k in range(1, min(3, n))]
    else:
        heads = []
        for length in range(1, n):
            for digits in product("12", repeat=length):
                if "2" in digits:
                    heads.append("".join(digits))
    return [h + "0" * (n - len(h)) for h in heads if len(h) < n]


def turn_candidates(params: RobotParams, coarse: bool = False,
                    dt_control: float = DT_CONTROL) -> list[Gait]:
    """Hand-designed left-turning gaits of both families, in a fixed order.

    Discrete circular waves: every head-to-tail block of length 1 .. n-1 of '1'
    (contracted) and '2' (left-bent) digits with at least one '2', padded with '0'
    (for example '210000', '120000', '222000'); nP in :data:`WAVE_STEPS`, step
    durations :data:`STEP_DURATIONS`. Then phase gaits with the unequal amplitudes
    :data:`TURN_AMPLITUDES` (left > right: bends left) over the straight grid's
    periods, lags and duties. ``gait.mirror()`` turns the other way. ``coarse=True``:
    '2' + '1' * K and '1' * K + '2' for K < 3, nP = 1, and the coarse phase grid.
    """
    dt = _check_dt(dt_control)
    n = params.n_segments
    strings = _turn_strings(n, coarse)
    if coarse:
        disc = _discrete(params, strings, COARSE_STEP_DURATIONS, (1,), dt)
        lags = range(0, LAG_DIVISIONS_PER_SEGMENT * n, LAG_DIVISIONS_PER_SEGMENT)
        phase = _phase(params, COARSE_PHASE_PERIODS, COARSE_TURN_AMPLITUDES, COARSE_DUTIES,
                       lags, dt)
    else:
        disc = _discrete(params, strings, STEP_DURATIONS, WAVE_STEPS, dt)
        phase = _phase(params, PHASE_PERIODS, TURN_AMPLITUDES, DUTIES,
                       range(LAG_DIVISIONS_PER_SEGMENT * n), dt)
    return _dedupe(params, disc + phase, dt)


# ---------------------------------------------------------------------------- evaluation
def gait_label(gait: Gait, params: RobotParams) -> str:
    """Short description of a gait: family and parameters."""
    if isinstance(gait, DiscreteGait):
        d = gait.duration_for(params)
        return (f"discrete {gait.states} nP={gait.n_p} step={d:g}s "
                f"(T={gait.period_for(params):g}s)")
    if isinstance(gait, PhaseGait):
        frac = Fraction(gait.lag / gait.period).limit_denominator(1000)
        return (f"phase T={gait.period:g}s lag={gait.lag:.4g}s ({frac}T) "
                f"A={gait.amplitude_left:g}/{gait.amplitude_right:g} duty={gait.duty:g}")
    if isinstance(gait, TableGait):  # the largest contraction, when short of the full stroke
        top = max(max(row) for row in gait.contraction)
        return (f"table of {len(gait.contraction)} steps (T={gait.period:g}s)"
                + (f" A={top:g}" if top < 1.0 else ""))
    return repr(gait)


def _family(gait: Gait) -> str:
    if isinstance(gait, DiscreteGait):
        return "discrete"
    if isinstance(gait, PhaseGait):
        return "phase"
    return type(gait).__name__


def _check_model(model: str) -> None:
    checks.one_of("model", model, MODELS)


def _check_kind(kind: str) -> None:
    checks.one_of("kind", kind, KINDS)


def _check_periods(periods: Any, settle_periods: Any) -> None:
    if isinstance(periods, bool) or not isinstance(periods, (int, np.integer)) or periods < 2:
        raise ValueError(f"periods = {periods!r}: must be an integer >= 2")
    if isinstance(settle_periods, bool) or not isinstance(
            settle_periods, (int, np.integer)) or settle_periods < 0:
        raise ValueError(f"settle_periods = {settle_periods!r}: must be an integer >= 0")


def evaluate_gait(params: RobotParams, gait: Gait, model: str = "dynamic", periods: int = 4,
                  settle_periods: int = 1, dt_control: float = DT_CONTROL) -> dict[str, Any]:
    """Simulate ``gait`` for ``settle_periods + periods`` periods from rest and measure it.

    The measurement window is the ``periods`` whole periods after settling, sampled
    once per period (:func:`earthworm_gym.metrics.period_samples`); the head plate is
    measured.

    Returns
    -------
    dict
        ``label`` (str), ``family`` ('discrete' | 'phase'), ``model``, ``dt_control`` s,
        ``period`` s, ``gait`` (the Gait);
        ``speed`` m/s (net head displacement / time), ``speed_mm_s``,
        ``forward_speed`` m/s (the displacement along the initial heading / time),
        ``displacement_per_period`` m, ``body_lengths_per_period``
        (speed * period / (n * l_max));
        ``lateral_drift``: head displacement perpendicular to the initial heading
        divided by the distance (signed, left positive; 0 if the head does not move);
        ``heading_change_per_period`` rad and ``_deg``; ``heading_rate`` rad/s and
        ``heading_rate_deg_s`` (counter-clockwise positive);
        ``cost_of_transport`` (:func:`earthworm_gym.metrics.cost_of_transport` over the
        window); ``turning_radius`` m (:func:`earthworm_gym.metrics.circle_radius` when the
        heading changes by >= :data:`RADIUS_MIN_HEADING_DEG` over the window, else inf);
        ``smoothed_steps`` (solver diagnostic of the simulation).
    """
    _check_model(model)
    _check_periods(periods, settle_periods)
    dt = _check_dt(dt_control)
    if not isinstance(gait, Gait):
        raise ValueError(f"gait = {gait!r}: must be a earthworm_gym.gaits.Gait")
    period = gait.period_for(params)
    targets = gait.targets(params, dt, settle_periods + periods)
    tr = simulate(params, targets, dt, model=model, record_every=params.substeps(dt))

    idx = metrics.period_samples(tr, period, settle_periods)
    i0, i1 = int(idx[0]), int(idx[-1])
    elapsed = float(tr.time[i1] - tr.time[i0])
    d = tr.head_xy[i1] - tr.head_xy[i0]
    distance = float(np.hypot(d[0], d[1]))
    psi0 = float(tr.head_heading[0])
    u = np.array([math.cos(psi0), math.sin(psi0)])
    forward = float(u @ d)
    lateral = float(u[0] * d[1] - u[1] * d[0])
    dpsi = float(tr.head_heading[i1] - tr.head_heading[i0])
    n_meas = len(idx) - 1
    speed = metrics.average_velocity(tr, period, settle_periods)
    if abs(dpsi) >= math.radians(RADIUS_MIN_HEADING_DEG):
        radius = metrics.circle_radius(tr, period, settle_periods)
    else:
        radius = math.inf
    return {
        "label": gait_label(gait, params),
        "family": _family(gait),
        "model": model,
        "dt_control": dt,
        "period": float(period),
        "speed": speed,
        "speed_mm_s": 1e3 * speed,
        "forward_speed": forward / elapsed,
        "displacement_per_period": distance / n_meas,
        "body_lengths_per_period": speed * period / params.body_length,
        "lateral_drift": lateral / distance if distance > 0 else 0.0,
        "heading_change_per_period": dpsi / n_meas,
        "heading_change_per_period_deg": math.degrees(dpsi / n_meas),
        "heading_rate": dpsi / elapsed,
        "heading_rate_deg_s": math.degrees(dpsi / elapsed),
        "cost_of_transport": metrics.cost_of_transport(tr, settle_periods, period),
        "turning_radius": float(radius),
        "smoothed_steps": int(tr.smoothed_steps),
        "gait": gait,
    }


# Arguments of the worker processes: set in the parent before the fork, read by the children.
_JOB: dict[str, Any] = {}


def _evaluate_index(i: int) -> dict[str, Any]:
    j = _JOB
    return evaluate_gait(j["params"], j["gaits"][i], j["model"], j["periods"],
                         j["settle_periods"], j["dt_control"])


def evaluate_candidates(params: RobotParams, candidates: Sequence[Gait],
                        model: str = "dynamic", periods: int = 4, settle_periods: int = 1,
                        dt_control: float = DT_CONTROL, processes: int = 1
                        ) -> list[dict[str, Any]]:
    """:func:`evaluate_gait` of every candidate, in the candidates' order.

    ``processes > 1`` uses a pool of forked worker processes (where the platform has the
    fork start method; else it runs serially). The results do not depend on it.
    """
    _check_model(model)
    _check_periods(periods, settle_periods)
    dt = _check_dt(dt_control)
    if isinstance(processes, bool) or not isinstance(processes, int) or processes < 1:
        raise ValueError(f"processes = {processes!r}: must be an integer >= 1")
    gaits = list(candidates)
    if not gaits:
        return []
    # The first evaluation in the parent compiles (or loads) the Numba kernels before any fork.
    first = evaluate_gait(params, gaits[0], model, periods, settle_periods, dt)
    rest = range(1, len(gaits))
    if processes == 1 or len(gaits) < 4 * processes or \
            "fork" not in multiprocessing.get_all_start_methods():
        return [first] + [evaluate_gait(params, gaits[i], model, periods, settle_periods, dt)
                          for i in rest]
    _JOB.update(params=params, gaits=gaits, model=model, periods=periods,
                settle_periods=settle_periods, dt_control=dt)
    try:
        with multiprocessing.get_context("fork").Pool(processes) as pool:
            out = pool.map(_evaluate_index, rest, chunksize=4)
    finally:
        _JOB.clear()
    # Results crossed a pickle: give back the caller's own Gait objects.
    for i, r in zip(rest, out, strict=True):
        r["gait"] = gaits[i]
    return [first] + out


def is_straight(result: dict[str, Any]) -> bool:
    """The straight-gait filter: forward, |drift| < 2 % of distance, |turn| < 2 deg/period."""
    return (result["forward_speed"] > 0.0
            and abs(result["lateral_drift"]) < STRAIGHT_MAX_DRIFT
            and abs(result["heading_change_per_period_deg"]) < STRAIGHT_MAX_HEADING_DEG)


def rank(results: Iterable[dict[str, Any]], kind: str, top: int | None = None
         ) -> list[dict[str, Any]]:
    """Best first. ``straight``: the gaits passing :func:`is_straight`, by speed;
    ``turn``: all gaits by |heading rate|. Ties keep the input order; ``top=None``: all."""
    _check_kind(kind)
    results = list(results)
    if kind == "straight":
        ranked = sorted((r for r in results if is_straight(r)), key=lambda r: -r["speed"])
    else:
        ranked = sorted(results, key=lambda r: -abs(r["heading_rate"]))
    return ranked if top is None else ranked[:top]


def search(params: RobotParams, kind: str = "straight", model: str = "dynamic",
           top: int | None = 10, periods: int = 4, *, settle_periods: int = 1,
           dt_control: float = DT_CONTROL, coarse: bool = False,
           candidates: Sequence[Gait] | None = None, processes: int = 1
           ) -> list[dict[str, Any]]:
    """Evaluate a grid of hand-designed gaits and return the ``top`` best, best first.

    Parameters
    ----------
    params : the robot.
    kind : ``'straight'`` (fastest among the gaits going straight, see :func:`is_straight`)
        or ``'turn'`` (largest |heading rate|).
    model : ``'dynamic'`` or ``'kinematic'``.
    top : number of results (``None``: every ranked gait).
    periods, settle_periods, dt_control : as in :func:`evaluate_gait`.
    coarse : use the small grid of :func:`straight_candidates` / :func:`turn_candidates`.
    candidates : explicit gaits to search instead of the grid.
    processes : worker processes (1: serial); the results do not depend on it.

    Returns
    -------
    list of dict
        :func:`evaluate_gait` results (each with the ``gait`` object), best first.
    """
    _check_kind(kind)
    _check_model(model)
    if candidates is None:
        make = straight_candidates if kind == "straight" else turn_candidates
        candidates = make(params, coarse=coarse, dt_control=dt_control)
    results = evaluate_candidates(params, candidates, model, periods, settle_periods,
                                  dt_control, processes)
    return rank(results, kind, top)


def best_straight(params: RobotParams, model: str = "dynamic", **kwargs: Any) -> dict[str, Any]:
    """The fastest straight hand-designed gait's :func:`evaluate_gait` dict (``search`` kwargs)."""
    best = search(params, "straight", model, top=1, **kwargs)
    if not best:
        raise ValueError("no candidate gait goes straight")
    return best[0]


def best_turn(params: RobotParams, model: str = "dynamic", direction: str | None = None,
              **kwargs: Any) -> dict[str, Any]:
    """The fastest turning hand-designed gait's :func:`evaluate_gait` dict.

    ``direction``: ``None`` (as found), ``'left'`` (counter-clockwise, heading rate > 0)
    or ``'right'``; if the best gait turns the other way its mirror is evaluated and
    returned instead.
    """
    checks.one_of("direction", direction, (None, "left", "right"))
    best = search(params, "turn", model, top=1, **kwargs)
    if not best:
        raise ValueError("no candidate gaits")
    r = best[0]
    if direction is not None and (r["heading_rate"] > 0) != (direction == "left"):
        keep = {k: kwargs[k] for k in ("periods", "settle_periods", "dt_control") if k in kwargs}
        r = evaluate_gait(params, r["gait"].mirror(), model, **keep)
    return r


# ---------------------------------------------------------------------------- CLI
def _fmt(x: float, spec: str) -> str:
    return "inf" if math.isinf(x) else format(x, spec)


def format_table(results: Sequence[dict[str, Any]], kind: str) -> str:
    """Markdown table of ranked :func:`evaluate_gait` results."""
    _check_kind(kind)
    head = ("| # | gait | speed (mm/s) | BL/period | drift (%) | heading (deg/period) "
            "| heading rate (deg/s) | radius (m) | CoT |")
    lines = [head, "|" + "---|" * 9]
    for i, r in enumerate(results, 1):
        lines.append(
            f"| {i} | {r['label']} | {r['speed_mm_s']:.2f} | {r['body_lengths_per_period']:.4f} "
            f"| {100 * r['lateral_drift']:.2f} | {r['heading_change_per_period_deg']:.3f} "
            f"| {r['heading_rate_deg_s']:.3f} | {_fmt(r['turning_radius'], '.3f')} "
            f"| {_fmt(r['cost_of_transport'], '.2f')} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="Grid search over the hand-designed gaits.")
    ap.add_argument("--kind", choices=("straight", "turn", "both"), default="both")
    ap.add_argument("--model", choices=MODELS, default="dynamic")
    ap.add_argument("--top", type=int, default=10)
    ap.add_argument("--periods", type=int, default=4, help="measured periods (>= 2)")
    ap.add_argument("--settle-periods", type=int, default=1)
    ap.add_argument("--dt", type=float, default=DT_CONTROL, help="control period (s)")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--coarse", action="store_true", help="small grid")
    args = ap.parse_args(argv)
    if args.top < 1:
        ap.error(f"--top = {args.top}: must be >= 1")
    params = RobotParams.default()
    kinds = KINDS if args.kind == "both" else (args.kind,)
    total = 0.0
    for kind in kinds:
        make = straight_candidates if kind == "straight" else turn_candidates
        cands = make(params, coarse=args.coarse, dt_control=args.dt)
        n_disc = sum(isinstance(g, DiscreteGait) for g in cands)
        t0 = time.perf_counter()
        results = evaluate_candidates(params, cands, args.model, args.periods,
                                      args.settle_periods, args.dt, args.processes)
        ranked = rank(results, kind)
        elapsed = time.perf_counter() - t0
        total += elapsed
        print(f"\n## {kind}, {args.model} model: {len(cands)} gaits ({n_disc} discrete, "
              f"{len(cands) - n_disc} phase), dt_control = {args.dt:g} s, "
              f"{args.settle_periods} + {args.periods} periods; "
              + (f"{len(ranked)} go straight; " if kind == "straight" else "")
              + f"{elapsed:.1f} s with {args.processes} process(es)\n")
        print(format_table(ranked[:args.top], kind))
    print(f"\ntotal search time {total:.1f} s")


if __name__ == "__main__":
    main()
