"""Disturbance observers, one per module, and the composite controller that uses them.

* :mod:`.eso`: extended state observer (the paper's baseline, ref. [14]).
* :mod:`.smo`: the paper's sliding mode observer (eqs. 13-15, consistent form of DESIGN section 4).
* :mod:`.super_twisting`: a second-order sliding mode observer that needs no velocity.
* :mod:`.composite`: SFC plus an observer's estimate (paper eq. 22), on the controller interface.

Every observer works per joint in torque units on the nominal model
P0 theta'' = tau + d and has ``initial_state()`` and
``step(state, theta, theta_dot, tau) -> (d_hat, new_state)`` at the sample
period ``dt``.
"""

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..errors import ConfigError, unknown_choice
from .composite import CompositeController
from .eso import ESO
from .smo import SMO, paper_gains
from .super_twisting import SuperTwistingObserver


def _smo(P0: Any, dt: float, **options: Any) -> SMO:
    """The SMO, with the paper's gains a1, a2 on two joints unless given."""
    if np.size(P0) == 2:
        for k, v in paper_gains().items():
            options.setdefault(k, v)
    return SMO(P0=P0, dt=dt, **options)


#: Every observer by name: a builder (P0, dt, **options) -> observer, from the
#: nominal hub inertias P0 (kg m^2, one per joint), the sample period dt (s)
#: and the observer's own options (its dataclass fields). The contract tests
#: take their cases from here: a new observer added here is checked.
REGISTRY: dict[str, Callable[..., Any]] = {
    "eso": lambda P0, dt, **o: ESO(P0=P0, dt=dt, **o),
    "smo": _smo,
    "super-twisting": lambda P0, dt, **o: SuperTwistingObserver(P0=P0, dt=dt, **o),
}
_CLASSES: dict[str, type] = {"eso": ESO, "smo": SMO, "super-twisting": SuperTwistingObserver}

#: Every option of every observer: meaning, unit and default (the scenario reference page is made
#: from this; a test checks that it names every option the classes take).
OPTION_DOCS: dict[str, dict[str, str]] = {
    "eso": {
        "bandwidth": "w0, rad/s: beta = (3 w0, 3 w0^2, w0^3), all poles at -w0 (default 30)",
        "betas": "gains [[beta1...], [beta2...], [beta3...]], 1/s, 1/s^2, 1/s^3 (instead of bandwidth)",
    },
    "smo": {
        "a1": "switching gain per joint, N m; sliding needs a1 > sup|d| (default: the paper's 0.72, 0.24)",
        "a2": "power-rate gain per joint, N m (default: the paper's 0.8, 0.42)",
        "K": "linear gain per joint, N m s/rad (default P0 * bandwidth)",
        "bandwidth": "w0 of the linear part, rad/s, used when K is not given (default 30)",
        "p": "exponent d1/d2 in (0, 1) (default 0.5)",
        "filter_time": "time constant of the low-pass on the equivalent injection, s (0: none; default 0.01)",
        "boundary_layer": "phi of sat(S/phi) in place of sgn(S), rad/s (0: sgn; default 0)",
        "substeps": "Euler steps per sample for the observer state (default 10)",
    },
    "super-twisting": {
        "L": "bound on |d'|/P0 per joint, rad/s^3 (default 200)",
        "substeps": "Euler steps per sample (default 1; more makes it chase the sample staircase)",
        "gains": "Levant's differentiator gains (l0, l1, l2) (default 1.1, 1.5, 2)",
    },
}


def option_names(kind: str) -> list[str]:
    """The options an observer ``kind`` takes (besides P0 and dt)."""
    return [
        f.name
        for f in dataclasses.fields(_CLASSES[kind])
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


__all__ = [
    "ESO",
    "OPTION_DOCS",
    "REGISTRY",
    "SMO",
    "CompositeController",
    "SuperTwistingObserver",
    "build_observer",
    "option_names",
]
