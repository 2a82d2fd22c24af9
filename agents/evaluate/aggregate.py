"""Aggregates over training seeds as the field reports them, in numpy.

The definitions follow Agarwal et al. 2021, "Deep Reinforcement Learning at the Edge of
the Statistical Precipice" (NeurIPS), and its library ``rliable`` (``rliable.metrics``,
``rliable.library``), without depending on it; Henderson et al. 2018, "Deep
Reinforcement Learning that Matters" (AAAI), for why several seeds and intervals.

Scores are arranged as rliable arranges them: an array ``(n_runs, n_tasks)`` where
``scores[i, j]`` is run ``i``'s score on task ``j`` (a task is a stratum of the
bootstrap); a 1-D array ``(n_runs,)`` is one task.

* :func:`iqm`: the interquartile mean, rliable's ``aggregate_iqm`` =
  ``scipy.stats.trim_mean(scores, 0.25, axis=None)``: of the ``n`` flattened scores,
  sorted, drop ``floor(n / 4)`` from each end and average the rest (n = 8: the 3rd to the
  6th; n < 4: nothing is dropped, the mean).
* :func:`bootstrap_ci`: the stratified bootstrap percentile interval of a statistic
  (rliable's ``get_interval_estimates`` with ``method='percentile'``): ``reps`` resamples,
  each drawing ``n_runs`` runs with replacement *within each task* independently, the
  statistic of each, and the ``(1 - confidence) / 2`` and ``(1 + confidence) / 2``
  quantiles of those (linear interpolation). ``resample='runs'`` draws whole rows
  instead (the same runs for every column): for columns that are not independent runs,
  e.g. the evaluation episodes of the same trained policies.
* :func:`probability_of_improvement`: rliable's ``probability_of_improvement``: per task
  ``j``, ``P(X_j > Y_j) = U_j / (n m)`` with ``U_j`` the Mann-Whitney U statistic of the
  ``n`` scores of X against the ``m`` of Y, ``U_j = sum_{a, b} [x_a > y_b] + 1/2 [x_a =
  y_b]`` (ties count one half), averaged over the tasks.
  :func:`probability_of_improvement_ci`: its bootstrap interval, X and Y resampled
  independently (rliable's ``StratifiedIndependentBootstrap``).
* :func:`aggregate`: of one task's per-seed values, the mean, median, IQM with its
  bootstrap interval, min and max; :func:`iqm_band`: the IQM of learning curves at each
  point of a common grid, with a pointwise band.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from earthworm_gym import checks

__all__ = ["RESAMPLING", "aggregate", "bootstrap_ci", "iqm", "iqm_band",
           "probability_of_improvement", "probability_of_improvement_ci"]

#: How :func:`bootstrap_ci` resamples runs: ``strata`` within each task (column)
#: independently, as rliable; ``runs`` whole rows (the same runs for every column).
RESAMPLING = ("strata", "runs")

Rng = np.random.Generator | int | None


def _as_scores(scores: Any, name: str = "scores") -> np.ndarray:
    """``scores`` as a float64 array of shape (n_runs,) or (n_runs, n_tasks), n_runs >= 1,
    every value finite (``ValueError`` otherwise)."""
    a = np.asarray(scores, dtype=np.float64)
    if a.ndim not in (1, 2) or a.shape[0] == 0 or a.size == 0:
        raise ValueError(f"{name}: expected a non-empty array (n_runs,) or (n_runs, n_tasks), "
                         f"got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: {int(np.sum(~np.isfinite(a)))} value(s) are not finite "
                         "(drop undefined values first)")
    return a


def _check_confidence(confidence: float) -> float:
    """``confidence`` in (0, 1)."""
    c = float(confidence)
    if not 0.0 < c < 1.0:
        raise ValueError(f"confidence = {confidence!r}: must be in (0, 1)")
    return c


def _check_reps(reps: int) -> int:
    """``reps`` an integer >= 1."""
    if isinstance(reps, bool) or int(reps) != reps or reps < 1:
        raise ValueError(f"reps = {reps!r}: must be an integer >= 1")
    return int(reps)


def iqm(scores: Any, axis: int | None = None) -> float | np.ndarray:
    """Interquartile mean: the mean of the middle 50 % (rliable's convention).

    Parameters
    ----------
    scores : array of finite values; with ``axis=None`` any shape, flattened (rliable's
        ``(n_runs, n_tasks)`` scores: the IQM over all runs and tasks together).
    axis : trim along this axis instead, keeping the others (e.g. ``(reps, n, G)``
        resampled curves, ``axis=1``: an IQM per rep and grid point).

    Returns
    -------
    float or ndarray
        ``scipy.stats.trim_mean(scores, 0.25, axis)``: with ``n`` values along the axis,
        sorted, ``floor(n / 4)`` are dropped at each end and the rest averaged. A float
        for ``axis=None``.
    """
    a = np.asarray(scores, dtype=np.float64)
    if axis is None:
        a, axis = a.ravel(), 0
    n = a.shape[axis] if a.ndim else 0
    if n == 0:
        raise ValueError("iqm: no scores")
    if not np.isfinite(a).all():
        raise ValueError("iqm: scores contain values that are not finite")
    cut = n // 4  # = int(0.25 * n), scipy's lowercut
    middle = np.take(np.sort(a, axis=axis), np.arange(cut, n - cut), axis=axis)
    out = np.mean(middle, axis=axis)
    return float(out) if np.ndim(out) == 0 else out


def _resample_indices(rng: np.random.Generator, reps: int, n: int, n_tasks: int,
                      resample: str) -> np.ndarray:
    """(reps, n, n_tasks) run indices drawn with replacement: independent per column
    (``strata``) or the same for every column (``runs``)."""
    checks.one_of("resample", resample, RESAMPLING)
    if resample == "strata":
        return rng.integers(0, n, size=(reps, n, n_tasks))
    return np.repeat(rng.integers(0, n, size=(reps, n, 1)), n_tasks, axis=2)


def _percentile_interval(stats: np.ndarray, confidence: float) -> tuple[float, float]:
    """The ``(1 -+ confidence) / 2`` quantiles of the bootstrap statistics (reps,)."""
    lo, hi = np.percentile(stats, [50.0 * (1.0 - confidence), 50.0 * (1.0 + confidence)])
    return float(lo), float(hi)


def bootstrap_ci(scores: Any, statistic: Callable[[np.ndarray], Any], reps: int = 2000,
                 confidence: float = 0.95, rng: Rng = None, *, resample: str = "strata",
                 batched: bool = False) -> tuple[float, float]:
    """Stratified bootstrap percentile confidence interval of ``statistic(scores)``.

    Parameters
    ----------
    scores : (n_runs,) or (n_runs, n_tasks) finite values.
    statistic : function of an array shaped like ``scores`` to a number (e.g. :func:`iqm`,
        ``np.mean``).
    reps : bootstrap resamples (rliable's default is 50000 for final numbers; 2000 gives
        the interval's ends to about 1 % of its width).
    confidence : coverage of the interval, in (0, 1).
    rng : a ``numpy.random.Generator`` or a seed (None: fresh entropy).
    resample : ``'strata'``: each resample draws ``n_runs`` rows with replacement within
        each task (column) independently (rliable); ``'runs'``: whole rows, the same for
        every column. The same for a 1-D ``scores``.
    batched : ``statistic`` takes all resamples at once, an array ``(reps, *scores.shape)``,
        and returns ``(reps,)`` (e.g. ``lambda r: iqm(r, axis=1)`` for 1-D scores): the
        same interval for the same ``rng``, without a Python call per resample.

    Returns
    -------
    (low, high)
        The ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles of the
        statistic over the resamples. With one run the interval is the point itself.
    """
    a = _as_scores(scores)
    reps, confidence = _check_reps(reps), _check_confidence(confidence)
    gen = np.random.default_rng(rng)
    a2 = a.reshape(a.shape[0], -1)
    n, n_tasks = a2.shape
    idx = _resample_indices(gen, reps, n, n_tasks, resample)
    resampled = a2[idx, np.arange(n_tasks)]  # (reps, n, n_tasks)
    resampled = resampled.reshape(reps, *a.shape)
    if batched:
        stats = np.asarray(statistic(resampled), dtype=np.float64).reshape(-1)
        if stats.shape != (reps,):
            raise ValueError(f"batched statistic returned shape {stats.shape}, expected ({reps},)")
    else:
        stats = np.array([float(statistic(r)) for r in resampled])
    return _percentile_interval(stats, confidence)


def _improvement(x: np.ndarray, y: np.ndarray) -> float:
    """Mean over tasks of ``U_j / (n m)`` for scores x (n, T), y (m, T)."""
    gt = x[:, None, :] > y[None, :, :]  # (n, m, T)
    eq = x[:, None, :] == y[None, :, :]
    return float(np.mean(np.mean(gt + 0.5 * eq, axis=(0, 1))))


def _paired_tasks(x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
    """x (n, T) and y (m, T) as 2-D arrays (1-D inputs: one task); ``+-inf`` allowed (an
    outcome worse or better than any number), NaN not."""
    xa, ya = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    xa = xa[:, None] if xa.ndim == 1 else xa
    ya = ya[:, None] if ya.ndim == 1 else ya
    for name, a in (("x", xa), ("y", ya)):
        if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] == 0:
            raise ValueError(f"{name}: expected a non-empty array (n_runs,) or (n_runs, "
                             f"n_tasks), got shape {np.shape(x if name == 'x' else y)}")
        if np.isnan(a).any():
            raise ValueError(f"{name}: contains NaN (map undefined outcomes to -inf or +inf)")
    if xa.shape[1] != ya.shape[1]:
        raise ValueError(f"x has {xa.shape[1]} tasks, y has {ya.shape[1]}")
    return xa, ya


def probability_of_improvement(x: Any, y: Any) -> float:
    """P(X > Y): the probability that a run of X scores higher than a run of Y on a task
    drawn uniformly (rliable's ``probability_of_improvement``).

    Parameters
    ----------
    x : (n,) or (n, T) scores of X, higher is better (negate a lower-is-better metric);
        ``-inf`` / ``+inf`` stand for outcomes worse / better than any number (a failure).
    y : (m,) or (m, T) scores of Y, the same tasks.

    Returns
    -------
    float
        ``(1/T) sum_j U_j / (n m)``, ``U_j = sum_{a,b} [x_aj > y_bj] + 1/2 [x_aj = y_bj]``
        (the Mann-Whitney U statistic of X's runs against Y's on task j, ties one half):
        0.5 for identical samples, 1.0 when every X beats every Y, 0.0 when none does.
    """
    xa, ya = _paired_tasks(x, y)
    return _improvement(xa, ya)


def probability_of_improvement_ci(x: Any, y: Any, reps: int = 2000, confidence: float = 0.95,
                                  rng: Rng = None, *, resample: str = "strata"
                                  ) -> tuple[float, float]:
    """Bootstrap percentile interval of :func:`probability_of_improvement`.

    X's runs and Y's runs are resampled independently, each as :func:`bootstrap_ci`
    resamples (``'strata'``: within each task, rliable's
    ``StratifiedIndependentBootstrap``; ``'runs'``: whole rows, for tasks that are the
    evaluation episodes of the same runs). Returns ``(low, high)``.
    """
    xa, ya = _paired_tasks(x, y)
    reps, confidence = _check_reps(reps), _check_confidence(confidence)
    gen = np.random.default_rng(rng)
    cols = np.arange(xa.shape[1])
    ix = _resample_indices(gen, reps, xa.shape[0], xa.shape[1], resample)
    iy = _resample_indices(gen, reps, ya.shape[0], ya.shape[1], resample)
    stats = np.array([_improvement(xa[ix[r], cols], ya[iy[r], cols]) for r in range(reps)])
    return _percentile_interval(stats, confidence)


def aggregate(per_seed: Any, reps: int = 2000, confidence: float = 0.95, rng: Rng = None
              ) -> dict[str, Any]:
    """Aggregates of one task's per-seed values (e.g. each training seed's mean headline
    metric over the evaluation episodes).

    Parameters
    ----------
    per_seed : (N,) values, one per seed; NaN (undefined for that seed) are left out and
        counted.
    reps, confidence, rng : of the IQM's :func:`bootstrap_ci` (stratified, one stratum:
        the seeds resampled with replacement).

    Returns
    -------
    dict
        ``n`` (seeds with a value), ``n_undefined``, ``mean``, ``median``, ``iqm``,
        ``iqm_ci`` (``[low, high]``), ``min``, ``max``, ``confidence``, ``reps``; NaN when
        no seed has a value.
    """
    v = np.asarray(per_seed, dtype=np.float64).ravel()
    ok = v[np.isfinite(v)]
    out: dict[str, Any] = {"n": int(ok.size), "n_undefined": int(v.size - ok.size),
                           "confidence": _check_confidence(confidence), "reps": _check_reps(reps)}
    if ok.size == 0:
        nan = math.nan
        return {**out, "mean": nan, "median": nan, "iqm": nan, "iqm_ci": [nan, nan],
                "min": nan, "max": nan}
    lo, hi = bootstrap_ci(ok, lambda r: iqm(r, axis=1), reps, confidence, rng, batched=True)
    return {**out, "mean": float(np.mean(ok)), "median": float(np.median(ok)),
            "iqm": iqm(ok), "iqm_ci": [lo, hi], "min": float(np.min(ok)),
            "max": float(np.max(ok))}


def iqm_band(curves: Any, reps: int = 2000, confidence: float = 0.95, rng: Rng = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IQM across seeds of curves on a common grid, with a pointwise bootstrap band.

    Parameters
    ----------
    curves : (N, G) finite values: N seeds' curves at the same G grid points.
    reps, confidence, rng : as :func:`bootstrap_ci`; each resample draws N seeds with
        replacement and uses them at every grid point (whole curves).

    Returns
    -------
    (iqm, low, high)
        (G,) each: the IQM over the seeds at each point, and the percentile interval of
        the resampled IQMs there.
    """
    c = _as_scores(curves, "curves")
    if c.ndim != 2:
        raise ValueError(f"curves: expected (N seeds, G points), got shape {c.shape}")
    reps, confidence = _check_reps(reps), _check_confidence(confidence)
    gen = np.random.default_rng(rng)
    idx = gen.integers(0, c.shape[0], size=(reps, c.shape[0]))
    stats = iqm(c[idx], axis=1)  # (reps, G)
    lo, hi = np.percentile(stats, [50.0 * (1.0 - confidence), 50.0 * (1.0 + confidence)],
                           axis=0)
    return np.asarray(iqm(c, axis=0)), lo, hi
