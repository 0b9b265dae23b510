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


# ------------------------------------------------------------------ current amplifier
RIGID_J = 0.05
RIGID = Arm(links=(Link(length=0.3, mass=0.1, flexural_rigidity=1.0, modes=0),), hubs=(Hub(inertia=RIGID_J),))
RIGID_JT = RIGID_J + 0.1 * 0.3**2 / 3  # hub plus the rod about its end, kg m^2


class PythonOpenLoop:
    """open_loop(1) stepped from Python: the same commands through the Python loop."""

    n_inputs = 1
    name = "python-open-loop"

    def initial_state(self):
        return np.zeros(0)

    def step(self, state, measurement, reference):
        return np.array(reference, dtype=float), state


def _open(drive, u, *, controller=None, **kw):
    kw.setdefault("sample_rate", 500.0)
    return simulate(
        RIGID,
        controller=controller or open_loop(1),
        drives=(drive,),
        sensors=Sensors.ideal(1),
        duration=(u.shape[0] - 1) / kw["sample_rate"],
        reference=u,
        **kw,
    )


def test_amplifier_lag_step_response_is_the_sampled_first_order_closed_form():
    # a current step of 0.5 A commanded at t = 0, one sample of delay, gain 0.95, lag T = 1 ms:
    # i(t_k) = 0.95 * 0.5 * (1 - exp(-(k - 1) Ts / T)) for k >= 1, 0 before
    Ts, T, g, u0 = 1 / 500, 1e-3, 0.95, 0.5
    u = np.full((101, 1), u0)
    drive = Drive(ktg=1.0, current_gain=g, current_lag=T, current_delay=1)
    res = _open(drive, u, substeps=40)
    k = np.arange(101)
    i_exact = np.where(k >= 1, g * u0 * (1 - np.exp(-(k - 1) * Ts / T)), 0.0)
    np.testing.assert_allclose(res.current[:, 0], i_exact, rtol=1e-13, atol=1e-16)
    np.testing.assert_array_equal(res.current_command[:, 0], u[:, 0])
    np.testing.assert_array_equal(res.torque, res.current)  # ktg = 1
    # the plant feels the lag within each sample: J theta'' = i(t), with tau = t - Ts,
    # theta = (g u0 / J)(tau^2 / 2 - T tau + T^2 (1 - exp(-tau / T))); RK4 on this quadrature is
    # Simpson's rule, error ~ h^4 / 2880 |i''''| t / J = 2e-12 rad here
    tau = np.clip(res.t - Ts, 0.0, None)
    theta = g * u0 / RIGID_JT * (tau**2 / 2 - T * tau + T**2 * (1 - np.exp(-tau / T)))
    np.testing.assert_allclose(res.q[:, 0], theta, rtol=0, atol=1e-10)


def test_amplifier_delay_is_an_exact_shift_and_adds_to_the_computation_delay():
    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, (201, 1))
    base = _open(Drive(ktg=1.0), u)
    for d in (1, 3):
        res = _open(Drive(ktg=1.0, current_delay=d), u)
        np.testing.assert_array_equal(res.current[d:], base.current[:-d])
        np.testing.assert_array_equal(res.current[:d], 0.0)
        np.testing.assert_array_equal(res.q[d:], base.q[:-d])  # the whole motion, shifted
    three = _open(Drive(ktg=1.0, current_delay=3), u)
    two_plus_one = _open(Drive(ktg=1.0, current_delay=2), u, delay=True)
    np.testing.assert_array_equal(two_plus_one.current, three.current)
    assert two_plus_one.config["drives"][0]["current_delay"] == 2


def test_amplifier_gain_scales_the_command_before_the_current_limit():
    rng = np.random.default_rng(2)
    u = rng.uniform(-2, 2, (201, 1))
    res = _open(Drive(ktg=0.8, current_limit=0.7, current_gain=0.5), u)
    applied = np.clip(0.5 * u[:, 0], -0.7, 0.7)
    np.testing.assert_array_equal(res.current[:, 0], applied)
    np.testing.assert_array_equal(res.torque[:, 0], 0.8 * applied)
    assert np.abs(res.current).max() == 0.7  # the limit is on the applied current


def test_amplifier_python_loop_equals_the_compiled_loop():
    rng = np.random.default_rng(3)
    u = rng.uniform(-1, 1, (201, 1))
    drive = Drive(ktg=1.3, current_limit=0.8, current_gain=0.93, current_lag=7e-4, current_delay=2)
    a = _open(drive, u, substeps=4)
    b = _open(drive, u, substeps=4, controller=PythonOpenLoop())
    for name in ("current", "torque", "q", "qd", "work", "joint_torque"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)


def test_amplifier_fields_are_validated_in_one_line():
    for kw, msg in (
        ({"current_gain": 0.0}, r"^drive.current_gain = 0.0: must be > 0$"),
        ({"current_lag": -1e-3}, r"^drive.current_lag = -0.001: must be >= 0$"),
        ({"current_delay": 1.5}, r"^drive.current_delay = 1.5: must be an integer >= 0 \(samples\)$"),
        ({"current_delay": -1}, r"^drive.current_delay = -1: must be an integer >= 0 \(samples\)$"),
    ):
        with pytest.raises(ConfigError, match=msg):
            Drive(ktg=1.0, **kw)
    assert dataclasses.replace(Drive(ktg=1.0), current_delay=np.int64(2)).current_delay == 2


def test_scenario_drives_section_sets_the_amplifier():
    from flexarm.scenario import load_scenario

    sc = load_scenario("paper").with_values(
        "drives", current_gain=[0.98, 0.94], current_lag_s=1e-3, current_delay_samples=[1, 0]
    )
    d1, d2 = sc.build().drives
    assert (d1.current_gain, d1.current_lag, d1.current_delay) == (0.98, 1e-3, 1)
    assert (d2.current_gain, d2.current_lag, d2.current_delay) == (0.94, 1e-3, 0)
    assert isinstance(d1.current_delay, int)
    with pytest.raises(ConfigError, match=r"drives.current_delay_samples = 0.5: must be integers >= 0"):
        load_scenario("paper").with_values("drives", current_delay_samples=0.5)
