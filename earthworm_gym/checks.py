"""Value checks shared by the package, its agents and its benchmarks.

Each check takes the name of the field it checks (as the user wrote it: ``"dt"``,
``"RobotParams.plate_mass"``, ``"ppo.gamma"``) and the value, and returns the value
converted (``float`` or ``int``) or raises ``ValueError`` whose message names the field, the
value and what is allowed. A bool is never a number here, though Python counts it as one.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "boolean",
    "existing_file",
    "finite_real",
    "integer",
    "is_integer",
    "is_real",
    "non_negative",
    "one_of",
    "positive",
    "real_in",
    "real_range",
    "seed",
]

_REAL_TYPES = (int, float, np.integer, np.floating)
_INT_TYPES = (int, np.integer)


def is_real(value: Any) -> bool:
    """True for an int or float (Python or NumPy), False for a bool or anything else."""
    return isinstance(value, _REAL_TYPES) and not isinstance(value, (bool, np.bool_))


def is_integer(value: Any) -> bool:
    """True for an int (Python or NumPy), False for a bool or anything else."""
    return isinstance(value, _INT_TYPES) and not isinstance(value, (bool, np.bool_))


def boolean(name: str, value: Any) -> bool:
    """``value`` as a bool: True or False (Python or NumPy), nothing else."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} = {value!r}: must be True or False")
    return bool(value)


def finite_real(name: str, value: Any) -> float:
    """``value`` as a finite float."""
    if not is_real(value):
        raise ValueError(f"{name} = {value!r}: must be a finite real number")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} = {value!r}: must be finite")
    return v


def positive(name: str, value: Any) -> float:
    """``value`` as a finite float > 0."""
    v = finite_real(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} = {value!r}: must be > 0")
    return v


def non_negative(name: str, value: Any) -> float:
    """``value`` as a finite float >= 0."""
    v = finite_real(name, value)
    if v < 0.0:
        raise ValueError(f"{name} = {value!r}: must be >= 0")
    return v


def real_in(name: str, value: Any, low: float, high: float) -> float:
    """``value`` as a finite float in ``[low, high]``."""
    v = finite_real(name, value)
    if not low <= v <= high:
        raise ValueError(f"{name} = {value!r}: must be in [{low}, {high}]")
    return v


def one_of(name: str, value: Any, choices: Iterable[Any]) -> Any:
    """``value`` itself when it equals one of ``choices`` (names, usually); the message lists
    them. An unhashable value is refused as any other, not with ``TypeError``."""
    allowed = list(choices)
    try:  # an array is no name, though a one-element one compares equal to it
        known = not isinstance(value, np.ndarray) and bool(value in allowed)
    except (TypeError, ValueError):  # a value whose == gives no truth value
        known = False
    if not known:
        raise ValueError(f"{name} = {value!r}: must be one of {allowed}")
    return value


def integer(name: str, value: Any, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int in ``[low, high]`` (either bound may be None: unbounded)."""
    if not is_integer(value):
        raise ValueError(f"{name} = {value!r}: must be an integer")
    v = int(value)
    if low is not None and high is not None and not low <= v <= high:
        raise ValueError(f"{name} = {value!r}: must be an integer in [{low}, {high}]")
    if low is not None and v < low:
        raise ValueError(f"{name} = {value!r}: must be an integer >= {low}")
    if high is not None and v > high:
        raise ValueError(f"{name} = {value!r}: must be an integer <= {high}")
    return v


def seed(name: str, value: Any) -> int | None:
    """``value`` as a random seed: None (fresh entropy) or an int >= 0, returned as a Python
    int (Gymnasium's ``np_random`` takes Python ints only; a NumPy int is converted)."""
    if value is None:
        return None
    return integer(name, value, low=0)


def existing_file(name: str, path: Any) -> Path:
    """``path`` (a str or path) as a :class:`~pathlib.Path` of a file that exists; the
    message says which of "does not exist" and "is a folder, not a file" holds."""
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"{name} = {path!r}: must be a file path")
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{name} {str(p)!r} is a folder, not a file")
    if not p.is_file():
        raise ValueError(f"{name} {str(p)!r} does not exist")
    return p


def real_range(name: str, value: Any, *, positive_low: bool = False,
               lo_bound: float = -math.inf, hi_bound: float = math.inf) -> tuple[float, float]:
    """``value`` as a pair ``(low, high)`` of finite floats, ``low <= high``, inside
    ``[lo_bound, hi_bound]`` (and ``low > 0`` with ``positive_low``)."""
    try:
        lo_raw, hi_raw = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: must be a pair (low, high)") from None
    lo = finite_real(f"{name}[0]", lo_raw)
    hi = finite_real(f"{name}[1]", hi_raw)
    if lo > hi:
        raise ValueError(f"{name} = {value!r}: low must be <= high")
    if positive_low and lo <= 0.0:
        raise ValueError(f"{name} = {value!r}: low must be > 0")
    if lo < lo_bound or hi > hi_bound:
        raise ValueError(f"{name} = {value!r}: must lie inside [{lo_bound}, {hi_bound}]")
    return lo, hi
