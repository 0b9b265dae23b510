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
    r = real_array(value)
    if r is None:
        raise ConfigError(f"{where} = {shown(value)}: must be a number or {N} numbers (one per joint)")
    a = np.atleast_1d(r).ravel()
    if a.size == 1:
        a = np.full(N, a[0])
    if a.size != N:
        raise ConfigError(f"{where} = {shown(value)}: give one value or {N} (one per joint)")
    bad = ~(np.isfinite(a) | ((a == np.inf) if allow_inf else False)) | ((a < 0) if allow_zero else (a <= 0))
    if bad.any():
        what = "finite or inf" if allow_inf else "finite"
        raise ConfigError(f"{where} = {a.tolist()}: must be {what} and {'>= 0' if allow_zero else '> 0'}")
    return a


def real_array(value: Any) -> NDArray[np.float64] | None:
    """``value`` as a float array if it is real numbers (any shape), else None: not None, a string,
    a bool, complex, ragged or an integer too large for a float."""
    if value is None or isinstance(value, (str, bytes, bool, np.bool_)):
        return None
    try:
        raw = np.asarray(value)
        if raw.dtype.kind not in "iuf":  # complex, bool, strings, objects (ragged lists)
            return None
        return np.asarray(raw, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return None


def inertias(where: str, value: Any) -> NDArray[np.float64]:
    """``value`` as nominal inertias: a finite (N,) float array > 0, kg m^2, N >= 1 (one number: N = 1)."""
    r = real_array(value)
    if r is None:
        raise ConfigError(f"{where} = {shown(value)}: must be numbers, one per joint (kg m^2)")
    a = np.atleast_1d(r)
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


def count(where: str, value: Any, *, least: int = 1, most: float = math.inf, unit: str = "") -> int:
    """An integer from ``least`` (default 1) to ``most`` (numpy's integers too; not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not least <= value <= most:
        span = f">= {least}" if most == math.inf else f"from {least} to {most:.0e}"
        raise ConfigError(
            f"{where} = {shown(value)}: must be an integer {span}{f' ({unit})' if unit else ''}"
        )
    return int(value)


def finite_real(where: str, name: str, v: Any, *, allow_zero: bool = False) -> None:
    """``where.name`` must be a finite real number > 0 (or >= 0)."""
    if not is_number(v) or not math.isfinite(as_float(v)):
        raise ConfigError(f"{where}.{name} = {shown(v)}: must be a finite real number")
    if (v < 0) if allow_zero else (v <= 0):
        raise ConfigError(f"{where}.{name} = {v!r}: must be {'>= 0' if allow_zero else '> 0'}")


def positive(name: str, value: Any, unit: str) -> float:
    """A finite number > 0 in ``unit``, as a float."""
    if not is_number(value) or not math.isfinite(as_float(value)) or value <= 0:
        raise ConfigError(f"{name} = {shown(value)}: must be a finite number > 0 ({unit})")
    return float(value)


def vector(
    name: str, v: Any, n: int, *, default: float = 0.0, broadcast: bool = False
) -> NDArray[np.float64]:
    """``v`` as a finite, C-contiguous (n,) float array; None gives ``default`` everywhere, and
    with ``broadcast`` one number stands for all n."""
    if v is None:
        return np.full(n, default)
    r = real_array(v)
    if r is None:
        raise ConfigError(f"{name} = {shown(v)}: must be {n} real numbers")
    a = r
    if broadcast and a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ConfigError(f"{name}: shape {a.shape}, expected ({n},)")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} = {a.tolist()}: all entries must be finite")
    return np.ascontiguousarray(a)


def is_number(v: Any) -> bool:
    """A real number (an int or float, numpy's too; not a bool), finite or not."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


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


def observer_for(observer: Any, N: int, against: str) -> Any:
    """``observer`` if it is one (``initial_state()`` and ``step()``) built for ``N`` joints (its
    ``P0``, where it has one), else a one-line ConfigError; ``against`` names what has N joints."""
    if not all(callable(getattr(observer, m, None)) for m in ("initial_state", "step")):
        raise ConfigError(
            f"observer = {shown(observer)}: give an observer with initial_state() and step() "
            "(flexarm.observers: ESO(P0, dt), SMO, ...)"
        )
    joints = np.size(getattr(observer, "P0", np.zeros(N)))
    if joints != N:
        raise ConfigError(
            f"observer {getattr(observer, 'name', type(observer).__name__)!r}: built for {joints} "
            f"joint(s) (P0), {against} {N}; build it with one nominal inertia per joint"
        )
    return observer
