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

from .composite import CompositeController
from .eso import ESO
from .smo import SMO
from .super_twisting import SuperTwistingObserver

__all__ = ["ESO", "SMO", "CompositeController", "SuperTwistingObserver"]
