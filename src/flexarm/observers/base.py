"""The observer contract, and the one registration that makes an observer known everywhere.

A disturbance observer works per joint in torque units on the nominal model
P0 theta'' = tau + d (docs/design.md, section 4) and estimates d (N m) once
per sample from what the rig measures. It satisfies :class:`Observer`.

Adding an observer
------------------
1. Write one module in ``flexarm/observers/`` (its name not starting with an
   underscore): it is imported by the package, so nothing else needs editing.
2. The observer is a frozen dataclass whose first two fields are ``P0``
   ((N,) nominal hub inertias, kg m^2) and ``dt`` (the sample period, s),
   followed by its own options with defaults, and a ``name`` field. Bad
   options raise a one-line :class:`~flexarm.errors.ConfigError` naming the
   option (use :mod:`flexarm._checks`: ``inertias`` for ``P0``, which every
   observer checks alike; the registry's tests feed each kind bad ones).
3. ``initial_state()`` returns the state (any array; for a compiled step,
   an array (rows, N)); ``step(state, theta, theta_dot, tau) -> (d_hat,
   new_state)`` takes the measured hub angles theta (N,) rad, their filtered
   rates theta_dot (N,) rad/s (ignore them if the observer needs no rate)
   and the torque tau (N,) N m applied over the previous sample, and
   returns the estimate d_hat (N,) N m. No hidden mutation: everything it
   remembers is in the state.
4. Optionally, a compiled step beside the Python one, in the same module: a
   numba ``cfunc`` of signature :data:`OBSERVER_STEP` computing the same
   numbers, with ``kernel_data() -> (par, state)`` on the class giving its
   parameters and initial state as C-contiguous float arrays (rows, N).
   Composite loops (:class:`~flexarm.observers.CompositeController`) with
   this observer then run fully compiled. Check the two against each other
   to round-off in the observer's test (:func:`compiled_series` runs the
   compiled step open loop).
5. Optionally, ``diagnostics(result, disturbance) -> dict``: whatever the
   observer can say about a run (:class:`~flexarm.results.SimulationResult`;
   ``disturbance`` the true lumped disturbance (K+1, N) N m, or None).
6. Register it with :func:`register` as a class decorator: the kind's name,
   the documentation of every option (meaning, unit, default; the scenario
   reference page is made from it), the compiled step and the name of its
   auxiliary signal. This one call fills :data:`REGISTRY`,
   :data:`OPTION_DOCS` and the compiled dispatch (:func:`compiled_step`);
   the contract tests (``tests/test_observers.py``, ``tests/test_study.py``)
   take their cases from the registry, so the new observer is checked there.
7. Write its test with a physical fact (convergence to a known disturbance
   on a known double integrator, its error order in dt, ...) and compiled
   equal to Python.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple, Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._observer_abi import OBSERVER_STEP, run_observer
from ..errors import ConfigError, unknown_choice

__all__ = [
    "OBSERVER_STEP",
    "OPTION_DOCS",
    "REGISTRY",
    "CompiledStep",
    "Observer",
    "build_observer",
    "compiled_series",
    "compiled_step",
    "option_names",
    "register",
]

FloatArray = NDArray[np.float64]


@runtime_checkable
class Observer(Protocol):
    """A disturbance observer (see the module docstring for the rules)."""

    name: str
    dt: float

    def initial_state(self) -> Any: ...

    def step(
        self, state: Any, theta: ArrayLike, theta_dot: ArrayLike, tau: ArrayLike
    ) -> tuple[FloatArray, Any]: ...


class CompiledStep(NamedTuple):
    """An observer's compiled step with its data, as the compiled loop takes them."""

    step: Any  # numba cfunc of signature OBSERVER_STEP
    par: FloatArray  # (rows, N) parameters
    state: FloatArray  # (rows, N) initial state
    aux_name: str  # name of the auxiliary signal it records


class _Kind(NamedTuple):
    cls: type
    builder: Callable[..., Any]
    compiled: Any
    aux_name: str


_KINDS: dict[str, _Kind] = {}

#: Every observer by kind: a builder (P0, dt, **options) -> observer, from the nominal hub
#: inertias P0 (kg m^2, one per joint), the sample period dt (s) and the observer's own options
#: (its dataclass fields). Filled by :func:`register`.
REGISTRY: dict[str, Callable[..., Any]] = {}

#: Every option of every observer kind: meaning, unit and default. Filled by :func:`register`.
OPTION_DOCS: dict[str, dict[str, str]] = {}

T = TypeVar("T", bound=type)


def register(
    kind: str,
    options: Mapping[str, str],
    *,
    compiled: Any = None,
    aux_name: str = "aux",
    builder: Callable[..., Any] | None = None,
) -> Callable[[T], T]:
    """Class decorator: make observer class ``kind`` known to the registry, docs and compiled loop.

    Parameters
    ----------
    kind : str
        The name scenarios use (``kind = "eso"``).
    options : mapping of str to str
        Every option (dataclass field besides P0, dt, name): meaning, unit, default.
    compiled : numba cfunc, optional
        The compiled step (signature :data:`OBSERVER_STEP`); the class then needs
        ``kernel_data() -> (par, state)``.
    aux_name : str
        Name under which the compiled loop records the step's auxiliary output.
    builder : callable (P0, dt, **options) -> observer, optional
        Default: the class itself.
    """

    def deco(cls: T) -> T:
        if kind in _KINDS and _KINDS[kind].cls is not cls:
            raise ConfigError(f"observer kind {kind!r}: registered twice ({_KINDS[kind].cls.__name__})")
        if compiled is not None and not hasattr(cls, "kernel_data"):
            raise ConfigError(f"observer kind {kind!r}: a compiled step needs {cls.__name__}.kernel_data()")
        build = builder or (lambda P0, dt, **o: cls(P0=P0, dt=dt, **o))
        _KINDS[kind] = _Kind(cls, build, compiled, aux_name)
        REGISTRY[kind] = build
        OPTION_DOCS[kind] = dict(options)
        return cls

    return deco


def option_names(kind: str) -> list[str]:
    """The options an observer ``kind`` takes (besides P0 and dt)."""
    if kind not in _KINDS:
        raise unknown_choice("observer kind", kind, REGISTRY)
    return [
        f.name
        for f in dataclasses.fields(_KINDS[kind].cls)
        if f.init and f.name not in ("P0", "dt", "name") and not f.name.startswith("_")
    ]


def build_observer(
    kind: str, P0: Any, dt: float, options: Mapping[str, Any] | None = None, where: str = ""
) -> Any:
    """The observer ``kind`` of :data:`REGISTRY` with ``options``; one-line errors for unknown names."""
    where = where or "observer"
    if kind not in REGISTRY:
        raise unknown_choice(f"{where} kind", kind, REGISTRY)
    opts = dict(options or {})
    valid = option_names(kind)
    for key in opts:
        if key not in valid:
            raise unknown_choice(f"{where} option of {kind!r}:", key, valid)
    try:
        return REGISTRY[kind](P0, dt, **opts)
    except ConfigError as exc:  # name the table the option came from
        raise ConfigError(f"{where}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where} ({kind}): {exc}") from None


def compiled_step(observer: object) -> CompiledStep | None:
    """The compiled step of ``observer`` with its data, if its class registered one, else None."""
    for entry in _KINDS.values():
        if type(observer) is entry.cls and entry.compiled is not None:
            par, st = observer.kernel_data()  # type: ignore[attr-defined]
            return CompiledStep(
                entry.compiled,
                np.ascontiguousarray(par, dtype=float),
                np.ascontiguousarray(st, dtype=float),
                entry.aux_name,
            )
    return None


def compiled_series(
    observer: object, theta: ArrayLike, theta_dot: ArrayLike, tau: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Run ``observer``'s compiled step over series (K, N) of its inputs ((K,) for one joint):
    (d_hat N m, aux), (K, N) each."""
    cs = compiled_step(observer)
    if cs is None:
        raise ConfigError(f"observer {type(observer).__name__}: has no compiled step")
    N = cs.par.shape[-1]
    arrays: list[FloatArray] = []
    for label, a in (("theta", theta), ("theta_dot", theta_dot), ("tau", tau)):
        try:
            x = np.asarray(a, dtype=float)
            x = np.ascontiguousarray(x.reshape(-1, 1) if x.ndim == 1 and N == 1 else np.atleast_2d(x))
        except (TypeError, ValueError, OverflowError):
            raise ConfigError(f"compiled_series: {label} must be real numbers, (K, {N})") from None
        if x.ndim != 2 or x.shape[1] != N or (arrays and x.shape != arrays[0].shape):
            first = f", as theta's {arrays[0].shape}" if arrays else ""
            raise ConfigError(
                f"compiled_series: {label} has shape {x.shape}; need (K, {N}) for this observer's {N} "
                f"joint(s){first}"
            )
        arrays.append(x)
    dh, aux = run_observer(cs.step, cs.par, cs.state, *arrays)
    return np.asarray(dh), np.asarray(aux)
