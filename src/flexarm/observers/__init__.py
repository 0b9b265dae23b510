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

from ..errors import unknown_choice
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
    return REGISTRY[kind](P0, dt, **opts)


__all__ = [
    "ESO",
    "REGISTRY",
    "SMO",
    "CompositeController",
    "SuperTwistingObserver",
    "build_observer",
    "option_names",
]
