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

from collections.abc import Callable
from typing import Any

import numpy as np

from .composite import CompositeController
from .eso import ESO
from .smo import SMO, paper_gains
from .super_twisting import SuperTwistingObserver


def _smo(P0: Any, dt: float) -> SMO:
    """The SMO with the paper's gains a1, a2 on two joints (the defaults otherwise)."""
    if np.size(P0) == 2:
        g = paper_gains()
        return SMO(P0=P0, dt=dt, a1=g["a1"], a2=g["a2"])
    return SMO(P0=P0, dt=dt)


#: Every observer by name, built with its default tuning from the nominal hub
#: inertias P0 (kg m^2, one per joint) and the sample period dt (s). The contract
#: tests take their cases from here: a new observer added here is checked.
REGISTRY: dict[str, Callable[[Any, float], Any]] = {
    "eso": lambda P0, dt: ESO(P0=P0, dt=dt),
    "smo": _smo,
    "super-twisting": lambda P0, dt: SuperTwistingObserver(P0=P0, dt=dt),
}

__all__ = ["ESO", "REGISTRY", "SMO", "CompositeController", "SuperTwistingObserver"]
