"""Disturbance observers, one per module, and the composite controller that uses them.

* :mod:`.base`: the :class:`~.base.Observer` contract, the rules for adding
  one, and :func:`~.base.register`, which fills :data:`REGISTRY`,
  :data:`OPTION_DOCS` and the compiled dispatch.
* :mod:`.eso`: extended state observer (the paper's baseline, ref. [14]).
* :mod:`.smo`: the paper's sliding mode observer (eqs. 13-15, consistent form of docs/design.md, section 4).
* :mod:`.super_twisting`: a second-order sliding mode observer that needs no velocity.
* :mod:`.levant`: Levant's third-order differentiator, which also estimates d'.
* :mod:`.composite`: SFC plus an observer's estimate (paper eq. 22), on the controller interface.

Every observer works per joint in torque units on the nominal model
P0 theta'' = tau + d and has ``initial_state()`` and
``step(state, theta, theta_dot, tau) -> (d_hat, new_state)`` at the sample
period ``dt``. Every public module of this package is imported here, so an
observer in a new module registers itself without any edit to this file.
"""

import importlib
import pkgutil

from .base import (
    OBSERVER_STEP,
    OPTION_DOCS,
    REGISTRY,
    Observer,
    build_observer,
    compiled_series,
    compiled_step,
    option_names,
    register,
)
from .composite import CompositeController
from .eso import ESO
from .levant import LevantObserver
from .smo import SMO, paper_gains
from .super_twisting import SuperTwistingObserver

for _m in pkgutil.iter_modules(__path__):
    if not _m.name.startswith("_"):
        importlib.import_module(f"{__name__}.{_m.name}")

__all__ = [
    "ESO",
    "OBSERVER_STEP",
    "OPTION_DOCS",
    "REGISTRY",
    "SMO",
    "CompositeController",
    "LevantObserver",
    "Observer",
    "SuperTwistingObserver",
    "build_observer",
    "compiled_series",
    "compiled_step",
    "option_names",
    "paper_gains",
    "register",
]
