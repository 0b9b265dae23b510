"""SFC with and without disturbance observers on the rig-identified Quanser arm.

Run: ``python examples/observers_on_the_identified_rig.py``. Truth plant: the
``quanser-2dsfl-identified`` preset (2 modes per link, identified damping and
friction) carrying a payload 50 % heavier than nominal, under sinusoidal
disturbance torques (0.5 N m at 0.5 Hz on joint 1, 0.05 N m at 0.7 Hz on
joint 2). The controllers know only the 1-mode nominal design model: the
paper's SFC gains (Table I, in the negative-feedback convention) alone and
composed with the ESO, the paper's SMO and the super-twisting observer.
References: 20 deg, 0.1 Hz sinusoids on both joints (the paper's), 10 s.

The paper's calibrated study itself is ``flexarm reproduce`` (``flexarm.paper``); this is its parts at work.
"""

from __future__ import annotations

import numpy as np

from flexarm import ArmModel, preset, simulate
from flexarm.control import paper_sfc_gains, state_feedback
from flexarm.observers import ESO, SMO, CompositeController, SuperTwistingObserver
from flexarm.presets import preset_hardware
from flexarm.signals import Sinusoid
from flexarm.variants import vary


def main() -> dict[str, np.ndarray]:
    arm = preset("quanser-2dsfl-identified")
    plant = ArmModel(vary(arm, payload_mass=1.5)[0])  # a 1.5 x heavier payload than the design's
    design = ArmModel(arm.with_modes(1))
    P0 = np.diag(design.reduced_hub_dynamics(design.configuration([0.0, 0.0]))[0]).copy()  # kg m^2
    hw = preset_hardware("quanser-2dsfl-identified")  # the identified drives and sensors (Quanser's chain)
    drives, sensors = hw.drives, hw.sensors
    ktg, limit = [d.ktg for d in drives], [d.current_limit for d in drives]
    G, dt = paper_sfc_gains(), 1 / 500
    controllers = {
        "SFC": state_feedback(G),
        "SFC+ESO": CompositeController(G, ESO(P0=P0, dt=dt, bandwidth=30.0), ktg, limit),
        "SFC+SMO": CompositeController(
            G,
            # the injection filtered at 0.02 s, as in the paper scenario: at the default 0.01 s it
            # can pump link 2's lightly damped mode (docs/design.md, section 5)
            SMO(P0=P0, dt=dt, a1=[0.72, 0.24], a2=[0.8, 0.42], K=0.05, boundary_layer=0.05, filter_time=0.02),
            ktg,
            limit,
        ),
        "SFC+super-twisting": CompositeController(G, SuperTwistingObserver(P0=P0, dt=dt, L=50.0), ktg, limit),
    }
    ref = [Sinusoid(np.radians(20), 0.1), Sinusoid(np.radians(20), 0.1)]
    dist = [Sinusoid(0.5, 0.5), Sinusoid(0.05, 0.7)]
    out = {}
    print(f"{'controller':<20}{'hub RMSE link 1':>17}{'link 2':>9}  (deg)   rms current (A)")
    for name, ctrl in controllers.items():
        res = simulate(
            plant,
            controller=ctrl,
            drives=drives,
            sensors=sensors,
            duration=10.0,
            reference=ref,
            disturbance=dist,
            seed=0,
        )
        rmse = np.degrees(np.sqrt(np.mean((res.q[:, :2] - res.reference) ** 2, axis=0)))
        cur = np.sqrt(np.mean(res.current**2, axis=0))
        print(f"{name:<20}{rmse[0]:>17.3f}{rmse[1]:>9.3f}          {cur[0]:.3f} {cur[1]:.3f}")
        out[name] = rmse
    return out


if __name__ == "__main__":
    main()
