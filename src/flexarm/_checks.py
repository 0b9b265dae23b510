"""Validators shared across flexarm: one-line ConfigErrors naming the field, the value and what is allowed."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError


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


def finite_real(where: str, name: str, v: Any, *, allow_zero: bool = False) -> None:
    """``where.name`` must be a finite real number > 0 (or >= 0)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{where}.{name} = {v!r}: must be a finite real number")
    if (v < 0) if allow_zero else (v <= 0):
        raise ConfigError(f"{where}.{name} = {v!r}: must be {'>= 0' if allow_zero else '> 0'}")


def positive(name: str, value: Any, unit: str) -> float:
    """A finite number > 0 in ``unit``, as a float."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ConfigError(f"{name} = {value!r}: must be a finite number > 0 ({unit})")
    return float(value)


def vector(name: str, v: Any, n: int) -> NDArray[np.float64]:
    """``v`` as a finite (n,) float array; None gives zeros."""
    if v is None:
        return np.zeros(n)
    a = np.asarray(v, dtype=float)
    if a.shape != (n,):
        raise ConfigError(f"{name}: shape {a.shape}, expected ({n},)")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} = {a.tolist()}: all entries must be finite")
    return a
