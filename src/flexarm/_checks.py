"""Validators shared across flexarm: one-line ConfigErrors naming the field, the value and what is allowed."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError, shown


def per_joint(
    where: str, value: Any, N: int, *, allow_zero: bool = False, allow_inf: bool = False
) -> NDArray[np.float64]:
    """``value`` as a finite (N,) float array, > 0 (or >= 0): one number for all joints, or N.

    With ``allow_inf`` an entry may also be +inf (a limit that is not there)."""
    bad = ConfigError(f"{where} = {shown(value)}: must be a number or {N} numbers (one per joint)")
    if value is None or isinstance(value, (str, bytes, bool)) or np.iscomplexobj(value):
        raise bad
    try:
        a = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    except (TypeError, ValueError, OverflowError):
        raise bad from None
    if a.size == 1:
        a = np.full(N, a[0])
    if a.size != N:
        raise ConfigError(f"{where} = {value!r}: give one value or {N} (one per joint)")
    bad = ~(np.isfinite(a) | ((a == np.inf) if allow_inf else False)) | ((a < 0) if allow_zero else (a <= 0))
    if bad.any():
        what = "finite or inf" if allow_inf else "finite"
        raise ConfigError(f"{where} = {a.tolist()}: must be {what} and {'>= 0' if allow_zero else '> 0'}")
    return a


def inertias(where: str, value: Any) -> NDArray[np.float64]:
    """``value`` as nominal inertias: a finite (N,) float array > 0, kg m^2, N >= 1 (one number: N = 1)."""
    bad = ConfigError(f"{where} = {shown(value)}: must be numbers, one per joint (kg m^2)")
    if value is None or isinstance(value, (str, bytes, bool)) or np.iscomplexobj(value):
        raise bad
    try:
        a = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError, OverflowError):
        raise bad from None
    if a.ndim != 1 or a.size == 0:
        raise ConfigError(f"{where}: shape {a.shape}; need one inertia per joint, (N,) with N >= 1 (kg m^2)")
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ConfigError(f"{where} = {a.tolist()}: must be finite and > 0 (kg m^2)")
    return a


def scalar(where: str, value: Any, *, allow_zero: bool = False) -> float:
    """A finite number > 0 (or >= 0)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConfigError(f"{where} = {shown(value)}: must be a number")
    v = as_float(value)
    if not math.isfinite(v) or (v < 0 if allow_zero else v <= 0):
        raise ConfigError(f"{where} = {shown(value)}: must be finite and {'>= 0' if allow_zero else '> 0'}")
    return v


def count(where: str, value: Any) -> int:
    """An integer >= 1."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{where} = {value!r}: must be an integer >= 1")
    return int(value)


def finite_real(where: str, name: str, v: Any, *, allow_zero: bool = False) -> None:
    """``where.name`` must be a finite real number > 0 (or >= 0)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(as_float(v)):
        raise ConfigError(f"{where}.{name} = {shown(v)}: must be a finite real number")
    if (v < 0) if allow_zero else (v <= 0):
        raise ConfigError(f"{where}.{name} = {v!r}: must be {'>= 0' if allow_zero else '> 0'}")


def positive(name: str, value: Any, unit: str) -> float:
    """A finite number > 0 in ``unit``, as a float."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(as_float(value))
        or value <= 0
    ):
        raise ConfigError(f"{name} = {shown(value)}: must be a finite number > 0 ({unit})")
    return float(value)


def vector(
    name: str, v: Any, n: int, *, default: float = 0.0, broadcast: bool = False
) -> NDArray[np.float64]:
    """``v`` as a finite, C-contiguous (n,) float array; None gives ``default`` everywhere, and
    with ``broadcast`` one number stands for all n."""
    if v is None:
        return np.full(n, default)
    if isinstance(v, (str, bytes, bool)) or np.iscomplexobj(v):
        raise ConfigError(f"{name} = {shown(v)}: must be {n} real numbers")
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{name} = {shown(v)}: must be {n} real numbers") from None
    if broadcast and a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ConfigError(f"{name}: shape {a.shape}, expected ({n},)")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} = {a.tolist()}: all entries must be finite")
    return np.ascontiguousarray(a)


def is_number(v: Any) -> bool:
    """A real number (int or float, not bool), finite or not."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def is_finite_number(v: Any) -> bool:
    """A finite real number (int or float, not bool)."""
    return is_number(v) and math.isfinite(as_float(v))


def is_count(v: Any) -> bool:
    """An integer >= 1 (not bool)."""
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def as_float(v: Any) -> float:
    """A number as a float; an int too large for one is +-inf."""
    try:
        return float(v)
    except OverflowError:
        return math.inf if v > 0 else -math.inf


def finite(where: str, **values: Any) -> None:
    """Each ``where.key = value`` must be a finite real number (any sign)."""
    for k, v in values.items():
        if not is_finite_number(v):
            raise ConfigError(f"{where}.{k} = {shown(v)}: must be a finite real number")


def real(
    where: str,
    name: str,
    value: object,
    *,
    positive: bool = False,
    nonneg: bool = False,
    limits: tuple[float, float, str] | None = None,
) -> float:
    """``where.name`` as a float, finite, > 0 or >= 0 if asked, within ``limits`` (lo, hi, unit).

    A non-negative value within limits may also be exactly 0.
    """
    if not is_number(value):
        raise ConfigError(f"{where}.{name} = {shown(value)}: must be a real number")
    x = as_float(value)
    if not math.isfinite(x):
        raise ConfigError(f"{where}.{name} = {shown(value)}: must be finite")
    if positive and not x > 0:
        raise ConfigError(f"{where}.{name} = {shown(value)}: must be > 0")
    if nonneg and not x >= 0:
        raise ConfigError(f"{where}.{name} = {shown(value)}: must be >= 0")
    if limits is not None:
        lo, hi, unit = limits
        if not (lo <= x <= hi or (nonneg and x == 0.0)):
            zero = "0 or " if nonneg and lo > 0 else ""
            raise ConfigError(
                f"{where}.{name} = {shown(value)}: must be {zero}between {lo:g} and {hi:g} {unit}"
            )
    return x
