"""The rig's optional physical elements in the hardware layer, each against its oracle.

Gauge calibration scale (a static deflection read through the scale), current
amplifier (gain, first-order lag, delay: the sampled closed forms), LuGre hub
friction (its steady state, presliding spring, and that it never does positive
work over a cycle). Each element off is today's model exactly (the rest of the
suite, and ``flexarm reproduce``, run with them off).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flexarm import Arm, ArmModel, ConfigError, Hub, Link, Payload, simulate
from flexarm.control import open_loop
from flexarm.hardware import Drive, Hardware, Sensors
from flexarm.measurement import MeasurementLayout


def one_link(modes=1):
    return Arm(
        links=(Link(length=0.4, mass=0.3, flexural_rigidity=5.0, modes=modes, damping_ratio=0.02),),
        hubs=(Hub(inertia=0.02),),
        payload=Payload(mass=0.05, inertia=1e-5),
    )


LAY = MeasurementLayout(1)


# ------------------------------------------------------------------ gauge scale
def _deflected(sensors, seed=0):
    # the arm released at rest from a static tip deflection (q0), open loop at zero current: the motion
    # is the same whatever the sensors read, so the readings can be compared sample by sample
    model = ArmModel(one_link(modes=2))
    return model, simulate(
        model,
        controller=open_loop(1),
        drives=(Drive(ktg=1.0),),
        sensors=sensors,
        duration=0.2,
        q0=[0.0, 0.01, -0.002],
        seed=seed,
    )


def test_gauge_scale_multiplies_a_static_deflection_reading_exactly():
    model, base = _deflected(Sensors.ideal(1))
    C, _ = model.output_matrix(("gauge_deflection_angle",))
    alpha0 = float(C[0] @ [0.0, 0.01, -0.002])
    assert base.measurement[0, LAY.deflection[0]] == pytest.approx(alpha0, rel=1e-15)
    for s in (2.0, 0.5):  # powers of two: s x is exact, so the reading is s times, bit for bit
        _, res = _deflected(dataclasses.replace(Sensors.ideal(1), gauge_scale=(s,)))
        np.testing.assert_array_equal(res.q, base.q)
        np.testing.assert_array_equal(res["measured_alpha1"], s * base["measured_alpha1"])
        np.testing.assert_array_equal(res["measured_alpha1_dot"], s * base["measured_alpha1_dot"])
        np.testing.assert_array_equal(res["measured_theta1"], base["measured_theta1"])
    _, res = _deflected(dataclasses.replace(Sensors.ideal(1), gauge_scale=(0.87,)))
    a = base["measured_alpha1"]  # round-off of a sum of terms: relative to the signal's size
    np.testing.assert_allclose(res["measured_alpha1"], 0.87 * a, rtol=0, atol=1e-15 * np.abs(a).max())


def test_gauge_noise_and_encoder_quantisation_still_apply_with_a_gauge_scale():
    q = 1e-4
    noisy = Sensors(encoder_resolution=(q,), gauge_noise=(1e-5,))
    model, one = _deflected(noisy, seed=3)
    _, two = _deflected(dataclasses.replace(noisy, gauge_scale=(2.0,)), seed=3)
    C, _ = model.output_matrix(("gauge_deflection_angle",))
    true = one.q @ C[0]
    noise = one["measured_alpha1"] - true  # the same seed: the same noise samples, added after the scale
    assert np.std(noise) == pytest.approx(1e-5, rel=0.2)
    np.testing.assert_allclose(
        two["measured_alpha1"], 2.0 * true + noise, rtol=0, atol=1e-15 * np.abs(true).max()
    )
    theta = two["measured_theta1"]
    np.testing.assert_array_equal(theta, q * np.floor(two.q[:, 0] / q + 0.5))
    assert two.config["sensors"]["gauge_scale"] == (2.0,)


def test_gauge_scale_is_validated_in_one_line():
    with pytest.raises(ConfigError, match=r"^sensors.gauge_scale\[1\] = -1.0: must be > 0$"):
        Sensors(gauge_scale=(1.0, -1.0))
    with pytest.raises(ConfigError, match=r"sensors.gauge_scale = 2.0: give a sequence of numbers"):
        Sensors(gauge_scale=2.0)
    with pytest.raises(ConfigError, match=r"Hardware.sensors.gauge_scale: 3 entries for 1 drives"):
        Hardware((Drive(ktg=1.0),), Sensors((0.0,), (0.0,), gauge_scale=(1.0, 1.0, 1.0)))
    with pytest.raises(ConfigError, match=r"sensors.gauge_scale = \(1.0, 1.0\): 2 entries for 1 joints"):
        _deflected(Sensors((0.0,), (0.0,), gauge_scale=(1.0, 1.0)))


def test_scenario_sensors_section_sets_the_gauge_scale():
    from flexarm.scenario import load_scenario

    sc = load_scenario("paper")
    assert sc.build().sensors.gauge_scale == ()
    assert sc.with_values("sensors", gauge_scale=[0.9, 1.1]).build().sensors.gauge_scale == (0.9, 1.1)
    with pytest.raises(ConfigError, match=r"sensors.gauge_scale = \[0.9, -1\]: must be numbers > 0"):
        sc.with_values("sensors", gauge_scale=[0.9, -1])
