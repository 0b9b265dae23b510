"""Checks of observer options shared by the observers: one-line ConfigErrors naming the option."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError


def per_joint(where: str, value: Any, N: int, *, allow_zero: bool = False) -> NDArray[np.float64]:
    """``value`` as a finite (N,) float array, > 0 (or >= 0): one number for all joints, or N."""
    try:
        a = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise ConfigError(f"{where} = {value!r}: must be a number or {N} numbers (one per joint)") from None
    if a.size == 1:
        a = np.full(N, a[0])
    if a.size != N:
        raise ConfigError(f"{where} = {value!r}: give one value or {N} (one per joint)")
    bad = ~np.isfinite(a) | ((a < 0) if allow_zero else (a <= 0))
    if bad.any():
        raise ConfigError(f"{where} = {a.tolist()}: must be finite and {'>= 0' if allow_zero else '> 0'}")
    return a


def scalar(where: str, value: Any, *, allow_zero: bool = False) -> float:
    """A finite number > 0 (or >= 0)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConfigError(f"{where} = {value!r}: must be a number")
    v = float(value)
    if not math.isfinite(v) or (v < 0 if allow_zero else v <= 0):
        raise ConfigError(f"{where} = {value!r}: must be finite and {'>= 0' if allow_zero else '> 0'}")
    return v


def count(where: str, value: Any) -> int:
    """An integer >= 1."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{where} = {value!r}: must be an integer >= 1")
    return int(value)
