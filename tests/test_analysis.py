"""The linear sampled-loop analysis against the nonlinear simulator."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.signal

from flexarm import ArmModel, preset, simulate
from flexarm.analysis import sampled_loop
from flexarm.control import paper_sfc_gains
from flexarm.hardware import Drive, Sensors
from flexarm.presets import identified_drives, preset_sensors
from flexarm.rig import load_record

# the sampled loop is a matrix exponential and its eigenvalues (LAPACK)
pytestmark = pytest.mark.blas

GAINS = [load_record().meta["controller"]["K1"], load_record().meta["controller"]["K2"]]
IDEAL = Sensors(encoder_resolution=(0.0, 0.0), gauge_noise=(0.0, 0.0))


#: the identified rig's own sensors: ideal encoders and its gauges (calibration scales, Quanser's chain)
RIG = IDEAL.with_gauges_of(preset_sensors("quanser-2dsfl-identified"))
#: the identified rig's gauges: its calibration scales, Quanser's 2 Hz low-pass (by Tustin here)
GAUGES = replace(
    IDEAL.with_gauges_of(preset_sensors("quanser-2dsfl-identified")),
    discretisation="tustin",
    gauge_rate="differentiator",
)
#: Quanser's controller chain: its filters by forward Euler, the gauge rates from its 2 Hz low-pass
QUANSER_CHAIN = replace(
    GAUGES, gauge_cutoff_hz=(2.0, 2.0), gauge_damping=0.9, discretisation="euler", gauge_rate="lowpass"
)


@pytest.mark.parametrize(
    "name, sensors",
    [
        ("quanser-2dsfl", IDEAL),
        ("quanser-2dsfl-identified", IDEAL),
        ("quanser-2dsfl-identified", GAUGES),
        ("quanser-2dsfl-identified", QUANSER_CHAIN),
    ],
    ids=["plain", "identified", "identified-gauges", "quanser-chain"],
)
def test_sampled_loop_predicts_the_simulator(name, sensors):
    # a tiny perturbation stays linear: the simulator's samples equal the discrete loop's powers.
    # About q = 0 as an equilibrium: the identified rig's cable preload (a constant force, which
    # moves the equilibrium) is taken off; its stiffness stays in the linearisation.
    arm = preset(name).with_modes(1)
    arm = replace(arm, hubs=tuple(replace(h, cable_preload=0.0) for h in arm.hubs))
    model = ArmModel(arm)
    drives = tuple(
        Drive(ktg=d.ktg, current_limit=1e9, viscous_friction=d.viscous_friction)
        for d in (identified_drives() if "identified" in name else (Drive(8.925), Drive(0.87)))
    )
    loop = sampled_loop(model, GAINS, drives, sensors)
    n = model.n_coordinates
    q0 = np.zeros(n)
    q0[2:] = 1e-7  # m, the modal coordinates
    res = simulate(
        model,
        controller=__import__("flexarm.control", fromlist=["x"]).state_feedback(GAINS),
        drives=drives,
        sensors=sensors,
        duration=0.2,
        q0=q0,
        substeps=20,
    )
    rows, _ = model.output_matrix(("hub_angle", "gauge_deflection_angle"))
    rows[2:] *= sensors.gauge_scales(2)[:, None]
    b = sensors.velocity_filter(500.0)[0]
    rb, _, _ = sensors.gauge_rate_filter(2, 500.0)  # the velocity filter's rows unless from the low-pass
    z0 = []
    for c in range(4):  # every filter at rest on the first reading (the low-pass: output = input)
        u0 = rows[c] @ q0  # a low-pass at rest reads what goes in, so either input is this
        fb = b if c < 2 else rb[c - 2]
        z0 += [(fb[1] + fb[2]) * u0, fb[2] * u0]
    if sensors.gauge_cutoff_hz:
        gb, ga = sensors.gauge_filter(2, 500.0)
        for i in range(2):
            g0 = rows[2 + i] @ q0
            z0 += list(scipy.signal.lfilter_zi(gb[i], ga[i]) * g0)  # scipy's state at rest, output = input
    x = np.concatenate([q0, np.zeros(n), z0])
    for k in range(1, res.t.size):
        x = loop.Ad @ x
        scale = np.abs(res.q[k]).max() + 1e-30
        assert np.abs(x[:n] - res.q[k]).max() < 1e-6 * scale + 1e-15, k


def test_rig_gains_are_unstable_on_the_plain_preset_and_stable_on_the_identified_rig():
    plain = sampled_loop(
        ArmModel(preset("quanser-2dsfl").with_modes(2)), GAINS, (Drive(8.925), Drive(0.87)), IDEAL
    )
    assert plain.spectral_radius > 1
    freqs = [f for f, _ in plain.unstable_modes()]
    assert any(30 < f < 45 for f in freqs)  # the velocity loop near the 40 Hz filter
    # the identified rig through its own sensors (Quanser's chain: the deflection rate from the 2 Hz
    # low-pass) is stable; through ideal ones (the rate from the 40 Hz differentiator) the deflection
    # rate gains reach link 1's second mode (63 Hz with the hubs held), which goes unstable
    model = ArmModel(preset("quanser-2dsfl-identified").with_modes(2))
    ident = sampled_loop(model, GAINS, identified_drives(), RIG)
    assert ident.spectral_radius < 1
    ideal = sampled_loop(model, GAINS, identified_drives(), IDEAL)
    assert ideal.spectral_radius > 1 and all(55 < f < 75 for f, _ in ideal.unstable_modes())


def test_paper_sfc_gains_stabilise_the_identified_rig_with_negative_feedback():
    # eq. 23 printed as u = G x is unstable; u = -G (x - x_d), Quanser's convention, is stable
    model = ArmModel(preset("quanser-2dsfl-identified").with_modes(2))
    G = np.array(paper_sfc_gains())
    neg = sampled_loop(model, G, identified_drives(), RIG).spectral_radius
    pos = sampled_loop(model, -G, identified_drives(), RIG).spectral_radius
    assert neg < 1 < pos
