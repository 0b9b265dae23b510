"""The rig's optional physical elements in the hardware layer, each against its oracle.

Gauge calibration scale (a static deflection read through the scale), current
amplifier (gain, first-order lag, delay: the sampled closed forms), LuGre hub
friction (its steady state, presliding spring, holding between F_c and F_s, and
that it never does positive work over a cycle) and its elasto-plastic variant
(the frozen-rate bristle step against an ODE solver, a linear spring below
breakaway, no drift under an oscillating load where LuGre drifts), drive compliance (the
two-inertia resonance); the Python loop equals the compiled one with them on,
and the rig replay takes them. Each element off is today's model exactly (the
rest of the suite, and ``flexarm reproduce``, run with them off).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from flexarm import Arm, ArmModel, ConfigError, Hub, Link, Payload, simulate
from flexarm import preset as preset_arm
from flexarm.control import open_loop
from flexarm.hardware import Drive, Hardware, Sensors
from flexarm.measurement import MeasurementLayout
from flexarm.simulate import default_substeps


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


# ------------------------------------------------------------------ gauge low-pass
@pytest.mark.parametrize("damping", [None, 0.9])
def test_gauge_low_pass_is_scipys_tustin_filter_of_the_unfiltered_reading(damping):
    # open loop at zero current the motion does not depend on what the sensors read: the filtered
    # reading must be the unfiltered one through the filter, here scipy's bilinear transform of the
    # continuous low-pass run by scipy's lfilter from rest at the first value (a second implementation)
    from scipy.signal import bilinear, lfilter, lfilter_zi

    fc, fs = 7.0, 500.0  # fs: the simulation's default sample rate
    _, base = _deflected(Sensors.ideal(1))
    _, res = _deflected(dataclasses.replace(Sensors.ideal(1), gauge_cutoff_hz=(fc,), gauge_damping=damping))
    np.testing.assert_array_equal(res.q, base.q)
    wc = 2 * np.pi * fc
    num, den = ([wc], [1.0, wc]) if damping is None else ([wc * wc], [1.0, 2 * damping * wc, wc * wc])
    b, a = bilinear(num, den, fs)
    x = base["measured_alpha1"]
    want, _ = lfilter(b, a, x, zi=lfilter_zi(b, a) * x[0])
    got = res["measured_alpha1"]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(x).max())
    assert got[0] == pytest.approx(x[0], rel=1e-12)  # started at rest: no transient from 0
    # the filter lags and attenuates the ringing it sees (a non-trivial filter, not an identity)
    assert np.abs(got - x).max() > 0.05 * np.abs(x).max()
    assert res.config["sensors"]["gauge_cutoff_hz"] == (fc,)


def test_gauge_low_pass_reaches_the_controller():
    # in closed loop on a law that feeds the gauge back, the command is the law applied to the
    # filtered reading the run records (the scipy test above shows that reading is the filter's):
    # the controller sees the filtered channel, as the rig's controller sees its recorded gauges
    from flexarm.control import state_feedback

    G = np.array([[2.0, -8.0, 0.2, -0.05]])  # A/rad, A s/rad over [theta, alpha, theta', alpha']
    runs = {}
    for fc in (0.0, 7.0):
        sensors = dataclasses.replace(Sensors.ideal(1), gauge_cutoff_hz=(fc,), gauge_damping=0.9)
        runs[fc] = res = simulate(
            ArmModel(one_link(modes=2)),
            controller=state_feedback(G),
            drives=(Drive(ktg=1.0),),
            sensors=sensors,
            duration=0.5,
            q0=[0.0, 0.01, -0.002],
        )
        np.testing.assert_allclose(res.current_command[:, 0], -res.measurement @ G[0], rtol=0, atol=1e-12)
    # and it changes the motion: the law acts on a lagging deflection
    assert np.abs(runs[7.0].q - runs[0.0].q).max() > 1e-2 * np.abs(runs[0.0].q).max()


def test_gauge_noise_is_added_after_the_low_pass():
    # the same seed, the same noise samples: the noisy filtered reading is the clean filtered one
    # plus the noise the unfiltered run shows
    model, one = _deflected(Sensors((0.0,), (1e-5,)), seed=5)
    _, two = _deflected(Sensors((0.0,), (1e-5,), gauge_cutoff_hz=(7.0,)), seed=5)
    _, clean = _deflected(Sensors((0.0,), (0.0,), gauge_cutoff_hz=(7.0,)), seed=5)
    C, _ = model.output_matrix(("gauge_deflection_angle",))
    noise = one["measured_alpha1"] - one.q @ C[0]
    assert np.std(noise) == pytest.approx(1e-5, rel=0.2)
    np.testing.assert_allclose(two["measured_alpha1"], clean["measured_alpha1"] + noise, rtol=0, atol=1e-15)


def test_identified_presets_carry_quansers_gauge_chain_and_a_record_takes_it():
    from flexarm.presets import IDENTIFIED_RIGS, identified_values, preset_sensors
    from flexarm.rig import load_record
    from flexarm.validate import rig_sensors

    values = identified_values()["values"]
    for name in IDENTIFIED_RIGS:
        s = preset_sensors(name)
        # Quanser's chain (docs/design.md), not fitted: its 2 Hz low-pass of damping 0.9 by forward
        # Euler, the deflection rate from it, the bias removal over a record's leading zeros
        assert not any(k.startswith("gauge_filter_time_constant") for k in values)
        assert s.gauge_cutoff_hz == (2.0, 2.0) and s.gauge_damping == 0.9
        assert (s.discretisation, s.gauge_rate, s.gauge_bias_removal) == ("euler", "lowpass", True)
        rec = rig_sensors(load_record())
        took = rec.with_gauges_of(s)
        for k in Sensors.GAUGE_ELEMENTS:
            assert getattr(took, k) == getattr(s, k)
        assert took.encoder_resolution == rec.encoder_resolution  # the record's own encoders kept
        assert took.velocity_cutoff_hz == rec.velocity_cutoff_hz


def test_gauge_low_pass_far_above_the_sampling_tends_to_no_filter():
    # an analog filter may sit above the Nyquist frequency (250 Hz here): Tustin keeps it stable and,
    # as the cut-off grows, the reading tends to the unfiltered one, its error falling as 1 / wc (the
    # filter's lag 2 zeta / wc times the signal's rate): ten times per decade
    _, base = _deflected(Sensors.ideal(1))
    x = base["measured_alpha1"]
    errs = []
    for fc in (600.0, 6e3, 6e4):
        _, res = _deflected(dataclasses.replace(Sensors.ideal(1), gauge_cutoff_hz=(fc,), gauge_damping=0.9))
        assert np.all(np.isfinite(res["measured_alpha1"]))
        errs.append(np.abs(res["measured_alpha1"] - x).max() / np.abs(x).max())
    assert errs[1] / errs[0] == pytest.approx(0.1, rel=0.02), errs  # measured 0.0995 .. 0.1006
    assert errs[2] / errs[1] == pytest.approx(0.1, rel=0.02), errs


def test_gauge_low_pass_is_validated_in_one_line():
    with pytest.raises(ConfigError, match=r"^sensors.gauge_cutoff_hz\[0\] = -3.0: must be >= 0$"):
        Sensors(gauge_cutoff_hz=(-3.0, 1.0))
    with pytest.raises(ConfigError, match=r"^sensors.gauge_damping = 0.0: must be > 0$"):
        Sensors(gauge_damping=0.0)
    with pytest.raises(ConfigError, match=r"^sensors.gauge_cutoff_hz = \(1.0, 1.0\): 2 entries for 1 joints"):
        _deflected(Sensors((0.0,), (0.0,), gauge_cutoff_hz=(1.0, 1.0)))
    with pytest.raises(ConfigError, match=r"Hardware.sensors.gauge_cutoff_hz: 2 entries for 1 drives"):
        Hardware((Drive(ktg=1.0),), Sensors((0.0,), (0.0,), gauge_cutoff_hz=(1.0, 1.0)))


# ------------------------------------------------------------------ a gauge not live yet
def test_a_gauge_not_live_yet_reads_exactly_zero_and_the_filtered_reading_after():
    # open loop, so the motion is the same whatever the gauge reads: before its live time the channel
    # is exactly 0 (and so its rate); from the first live sample on it is the reading of a gauge live
    # all along, because the low-pass behind it ran on through the dead samples
    filt = dataclasses.replace(Sensors.ideal(1), gauge_cutoff_hz=(7.0,), gauge_damping=0.9)
    _, live = _deflected(filt)
    _, dead = _deflected(dataclasses.replace(filt, gauge_zero_until_s=(0.05,)))
    k0 = int(np.argmax(dead.t >= 0.05 - 1e-12))
    assert k0 == 25  # 0.05 s at 500 Hz: samples 0..24 read 0
    np.testing.assert_array_equal(dead.q, live.q)
    assert np.all(dead["measured_alpha1"][:k0] == 0.0) and np.all(dead["measured_alpha1_dot"][:k0] == 0.0)
    assert np.abs(live["measured_alpha1"][:k0]).min() > 0  # the live gauge reads the deflection there
    np.testing.assert_array_equal(dead["measured_alpha1"][k0:], live["measured_alpha1"][k0:])
    np.testing.assert_array_equal(dead["measured_theta1"], live["measured_theta1"])
    assert dead.config["sensors"]["gauge_zero_until_s"] == (0.05,)
    _, zero = _deflected(dataclasses.replace(filt, gauge_zero_until_s=(0.0,)))
    np.testing.assert_array_equal(zero.measurement, live.measurement)  # 0: live from the start
    _, never = _deflected(dataclasses.replace(filt, gauge_zero_until_s=(1e20,)))  # past int64's samples
    assert np.all(never["measured_alpha1"] == 0.0)


def test_a_controller_that_feeds_the_gauge_back_sees_the_zeros_of_a_gauge_not_live_yet():
    from flexarm.control import state_feedback

    G = np.array([[2.0, -8.0, 0.2, -0.05]])  # A/rad, A s/rad over [theta, alpha, theta', alpha']
    kw = dict(controller=state_feedback(G), drives=(Drive(ktg=1.0),), duration=0.5, q0=[0.0, 0.01, -0.002])
    model = ArmModel(one_link(modes=2))
    live = simulate(model, sensors=Sensors.ideal(1), **kw)
    dead = simulate(model, sensors=dataclasses.replace(Sensors.ideal(1), gauge_zero_until_s=(0.1,)), **kw)
    np.testing.assert_allclose(dead.current_command[:, 0], -dead.measurement @ G[0], rtol=0, atol=1e-12)
    assert np.all(dead["measured_alpha1"][:50] == 0.0) and dead["measured_alpha1"][50] != 0.0
    assert np.abs(dead.q - live.q).max() > 1e-2 * np.abs(live.q).max()  # the law acted on the zeros


def test_a_gauge_not_live_yet_is_validated_in_one_line():
    with pytest.raises(ConfigError, match=r"^sensors.gauge_zero_until_s\[1\] = -1.0: must be >= 0$"):
        Sensors(gauge_zero_until_s=(0.0, -1.0))
    with pytest.raises(ConfigError, match=r"gauge_zero_until_s = \(1.0, 1.0\): 2 entries for 1 joints"):
        _deflected(Sensors((0.0,), (0.0,), gauge_zero_until_s=(1.0, 1.0)))


# ------------------------------------------------------------------ Quanser's controller chain
QUANSER_CHAIN = dataclasses.replace(
    Sensors.ideal(1), gauge_cutoff_hz=(7.0,), gauge_damping=0.9, discretisation="euler", gauge_rate="lowpass"
)


def test_euler_filters_are_scipys_forward_euler_and_the_gauge_rate_is_the_low_passs_derivative():
    # open loop: the readings through Quanser's chain against scipy's forward-Euler discretisation
    # (cont2discrete 'euler') of each continuous filter, run by lfilter from rest: the 40 Hz
    # differentiator on the hub angle, the low-pass on the gauge, and the gauge's rate the low-pass's
    # derivative wc^2 s / (s^2 + 2 zeta wc s + wc^2) on the unfiltered gauge
    from scipy.signal import cont2discrete, lfilter, lfilter_zi

    fs = 500.0
    _, base = _deflected(Sensors.ideal(1))
    _, res = _deflected(QUANSER_CHAIN)
    np.testing.assert_array_equal(res.q, base.q)

    def euler(num, den, x, at_rest_output):
        b, a, _ = cont2discrete((num, den), 1 / fs, method="euler")
        b = np.ravel(b)
        if at_rest_output:  # a low-pass at rest reads its input
            zi = lfilter_zi(b, a) * x[0]
        else:  # a differentiator at rest on a constant input reads 0
            zi = np.array([(b[1] + b[2]) * x[0], b[2] * x[0]])
        return lfilter(b, a, x, zi=zi)[0]

    wv, wg = 2 * np.pi * 40.0, 2 * np.pi * 7.0
    den_v, den_g = [1.0, 2 * 0.9 * wv, wv * wv], [1.0, 2 * 0.9 * wg, wg * wg]
    theta, alpha = base["measured_theta1"], base["measured_alpha1"]
    scale = np.abs(alpha).max()
    np.testing.assert_allclose(
        res["measured_theta1_dot"], euler([wv * wv, 0.0], den_v, theta, False), atol=1e-9
    )
    np.testing.assert_allclose(
        res["measured_alpha1"], euler([wg * wg], den_g, alpha, True), atol=1e-12 * scale
    )
    rate = euler([wg * wg, 0.0], den_g, alpha, False)
    np.testing.assert_allclose(res["measured_alpha1_dot"], rate, atol=1e-9 * np.abs(rate).max())
    # under Euler the rate is the filtered reading's forward difference, and differs from Tustin's chain
    np.testing.assert_allclose(
        rate[:-1], np.diff(res["measured_alpha1"]) * fs, atol=1e-9 * np.abs(rate).max()
    )
    _, tustin = _deflected(
        dataclasses.replace(QUANSER_CHAIN, discretisation="tustin", gauge_rate="differentiator")
    )
    assert np.abs(tustin["measured_alpha1_dot"] - rate).max() > 0.01 * np.abs(rate).max()


def test_gauge_bias_removal_feeds_the_filters_zero_then_the_reading_less_its_window_mean():
    # QUARC's Bias Removal: over the window the filters get 0 while the software averages the gauge;
    # after it, the gauge less that average. Against lfilter on that input sequence built by hand
    from scipy.signal import cont2discrete, lfilter

    fs, k0 = 500.0, 10
    _, base = _deflected(Sensors.ideal(1))
    _, res = _deflected(
        dataclasses.replace(QUANSER_CHAIN, gauge_zero_until_s=(k0 / fs,), gauge_bias_removal=True)
    )
    np.testing.assert_array_equal(res.q, base.q)
    g = base["measured_alpha1"]
    u = np.where(np.arange(g.size) < k0, 0.0, g - g[:k0].mean())
    wg = 2 * np.pi * 7.0
    b, a, _ = cont2discrete(([wg * wg], [1.0, 1.8 * wg, wg * wg]), 1 / fs, method="euler")
    want = lfilter(np.ravel(b), a, u)
    np.testing.assert_allclose(res["measured_alpha1"], want, rtol=0, atol=1e-12 * np.abs(g).max())
    # the Euler low-pass reads exactly 0 two samples past the window, and the window's mean stays off
    assert np.all(res["measured_alpha1"][: k0 + 2] == 0.0) and res["measured_alpha1"][k0 + 2] != 0.0
    assert abs(g[:k0].mean()) > 0.1 * np.abs(g).max()  # the released arm moves in the window
    # a gauge offset is subtracted before the filters: the reading of (gauge - offset)
    _, off = _deflected(dataclasses.replace(QUANSER_CHAIN, gauge_offset=(0.002,)))
    b, a, _ = cont2discrete(([wg * wg], [1.0, 1.8 * wg, wg * wg]), 1 / fs, method="euler")
    from scipy.signal import lfilter_zi

    x = g - 0.002
    np.testing.assert_allclose(
        off["measured_alpha1"],
        lfilter(np.ravel(b), a, x, zi=lfilter_zi(np.ravel(b), a) * x[0])[0],
        atol=1e-12,
    )


def test_quanser_chain_fields_are_validated_in_one_line():
    with pytest.raises(ConfigError, match=r"^unknown sensors.discretisation 'zoh'; valid: euler, tustin$"):
        Sensors(discretisation="zoh")
    with pytest.raises(
        ConfigError, match=r"^unknown sensors.gauge_rate 'lowpas' \(did you mean 'lowpass'\?\)"
    ):
        Sensors(gauge_rate="lowpas")
    with pytest.raises(ConfigError, match=r"^sensors.gauge_bias_removal = 1: must be true or false$"):
        Sensors(gauge_bias_removal=1)
    with pytest.raises(
        ConfigError, match=r"^sensors.gauge_offset\[0\] = nan: must be a finite number \(rad\)$"
    ):
        Sensors(gauge_offset=(float("nan"), 0.0))
    with pytest.raises(
        ConfigError, match=r"^sensors.velocity_cutoff_hz = 200.0: its euler filter at 500.0 Hz is unstable"
    ):
        _deflected(dataclasses.replace(Sensors.ideal(1), velocity_cutoff_hz=200.0, discretisation="euler"))


def test_a_replay_of_quansers_2011_record_starts_as_the_rig_did():
    # the 2011 record's gauges read exactly 0 until 1.004 / 0.204 s: Quanser's bias windows of 1 /
    # 0.2 s and its Euler low-pass's two samples. The 2011 rig's replay through Quanser's chain
    # (docs/design.md) feeds its filters 0 over the windows and the deflection less the window's
    # mean after: it starts reading on the rig's sample, and its first readings rise as the rig's
    # (0.00108, 0.00320, 0.00632 deg ...). A replay from the second half gets the first second's
    # bias as an offset.
    from flexarm.identify import packaged_records
    from flexarm.presets import preset, preset_hardware
    from flexarm.validate import replay, rig_sensors

    rec = packaged_records()[1]
    name = "quanser-2dsfl-identified-2011"
    hw = preset_hardware(name)
    sens = dataclasses.replace(
        rig_sensors(rec).with_gauges_of(hw.sensors),
        gauge_cutoff_hz=(2.0, 2.0),
        gauge_damping=0.9,
        discretisation="euler",
        gauge_rate="lowpass",
        gauge_bias_removal=True,
    )
    res = replay(rec, preset(name), drives=hw.drives, sensors=sens, window=slice(0, 600))
    lay = MeasurementLayout(2)
    a = res.measurement[:, lay.deflection]
    assert res.config["sensors"]["gauge_zero_until_s"] == (1.0, 0.2)
    assert [int(np.argmax(a[:, j] != 0)) for j in range(2)] == list(rec.gauge_dead_samples())
    # the shape of the rise is the filter's step response on the rig's step: its ratios to 1 %
    # (measured 0.3 %); its size is the fit's deflection at 1 s less the window's mean (the packaged
    # fit, made before this chain was known, 8 % low; a refit with it, 1 %)
    got, rig = a[502:506, 0], rec.deflection_angle[502:506, 0]
    np.testing.assert_allclose(got[1:] / got[:-1], rig[1:] / rig[:-1], rtol=0.01)
    np.testing.assert_allclose(got, rig, rtol=0.1)
    # A replay from the second half gets the bias as an offset: the mean reading over each window
    # of the replay from the record's start, which the controller ran through (here with the
    # 2022 record's full-state gains, so the deflection it fed back during the windows was the
    # rig's zeros, not the deflection); a replay starting between the two windows keeps the
    # rest of gauge 1's window and gauge 2's offset
    from flexarm.identify import packaged_records as _pr

    K = _pr()[0].meta["controller"]
    fsf = dataclasses.replace(
        rec, meta={**rec.meta, "controller": {**rec.meta["controller"], "K1": K["K1"], "K2": K["K2"]}}
    )
    whole = replay(fsf, preset(name), drives=hw.drives, sensors=sens, window=slice(0, 600))
    C, _ = ArmModel(preset(name)).output_matrix(("gauge_deflection_angle",))
    raw = whole.q @ (C * np.array(sens.gauge_scale)[:, None]).T
    means = (raw[:500, 0].mean(), raw[:100, 1].mean())
    half = replay(fsf, preset(name), drives=hw.drives, sensors=sens, window=slice(4910, 5000))
    assert half.config["sensors"]["gauge_zero_until_s"] == (0.0, 0.0)
    assert half.config["sensors"]["gauge_offset"] == pytest.approx(means, rel=1e-12)
    between = replay(fsf, preset(name), drives=hw.drives, sensors=sens, window=slice(300, 320))
    assert between.config["sensors"]["gauge_zero_until_s"] == (0.4, 0.0)
    assert between.config["sensors"]["gauge_offset"] == pytest.approx((0.0, means[1]), rel=1e-12)
    # the controller saw zeros in the windows: without the bias removal the means differ
    live = replay(
        fsf,
        preset(name),
        drives=hw.drives,
        sensors=dataclasses.replace(sens, gauge_bias_removal=False, gauge_zero_until_s=(0.0, 0.0)),
        window=slice(0, 600),
    )
    raw_live = live.q @ (C * np.array(sens.gauge_scale)[:, None]).T
    assert abs(raw_live[:100, 1].mean() - means[1]) > 0.01 * abs(means[1])


def test_scenario_sensors_section_sets_the_gauge_scale():
    from flexarm.scenario import load_scenario

    sc = load_scenario("paper")
    from flexarm.presets import preset_sensors

    # by default, the plant preset's own (the identified rig's gauge scales)
    assert sc.build().sensors.gauge_scale == preset_sensors(sc.data["plant"]["preset"]).gauge_scale
    assert sc.with_values("sensors", gauge_scale=[0.9, 1.1]).build().sensors.gauge_scale == (0.9, 1.1)
    with pytest.raises(ConfigError, match=r"sensors.gauge_scale = \[0.9, -1\]: must be numbers > 0"):
        sc.with_values("sensors", gauge_scale=[0.9, -1])


def test_scenario_sensors_section_sets_the_gauge_low_pass():
    from flexarm.presets import preset_sensors
    from flexarm.scenario import load_scenario

    sc = load_scenario("paper")
    own = preset_sensors(sc.data["plant"]["preset"])
    assert sc.build().sensors.gauge_cutoff_hz == own.gauge_cutoff_hz and own.gauge_cutoff_hz
    s = sc.with_values("sensors", gauge_cutoff_hz=[5.0, 6.0]).build().sensors
    assert s.gauge_cutoff_hz == (5.0, 6.0) and s.gauge_damping == own.gauge_damping  # the preset's form
    assert sc.with_values("sensors", gauge_cutoff_hz=0).build().sensors.gauge_cutoff_hz == (0.0, 0.0)
    assert sc.with_values("sensors", gauge_damping=0).build().sensors.gauge_damping is None  # first order
    with pytest.raises(ConfigError, match=r"sensors.gauge_cutoff_hz = -1: must be numbers >= 0"):
        sc.with_values("sensors", gauge_cutoff_hz=-1)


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
        (
            {"current_delay": 1.5},
            r"^drive.current_delay = 1.5: must be an integer from 0 to 1e\+09 \(samples\)$",
        ),
        (
            {"current_delay": -1},
            r"^drive.current_delay = -1: must be an integer from 0 to 1e\+09 \(samples\)$",
        ),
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


# ------------------------------------------------------------------ LuGre hub friction
LUGRE = dict(
    friction_law="lugre",
    coulomb_friction=0.3,
    static_friction=0.45,
    stribeck_velocity=0.02,
    bristle_stiffness=1e3,
    bristle_damping=2.0,
    viscous_friction=0.05,
)


# the elasto-plastic law on LUGRE's hub: z_ba = 0.8 F_c / sigma0 = 2.4e-4 rad, elastic while the
# bristle holds less than 0.24 N m
EP = {**LUGRE, "friction_law": "elastoplastic", "elastic_fraction": 0.8}


def _g(v, fc=0.3, fs=0.45, vs=0.02):
    return fc + (fs - fc) * np.exp(-((v / vs) ** 2))


# substeps None: simulate's default (flexarm.simulate.default_substeps), here and below
@pytest.mark.parametrize("law", [LUGRE, EP], ids=["lugre", "elastoplastic"])
@pytest.mark.parametrize("substeps", [4, None])
def test_bristle_steady_state_at_constant_velocity_is_the_stribeck_curve(substeps, law):
    # a hub of J = 1e6 kg m^2 (the largest an arm may have) launched at v0 nearly keeps its rate:
    # |dv/dt| <= F_max / J = 5e-7 rad/s^2 with F_max = F_s + sigma2 0.5 < 0.5 N m, so v moves by
    # < 1.5e-6 rad/s in 3 s. The bristle settles at rate sigma0 |v| / g >= 11 /s (after 3 s the start
    # is gone to e^-33) and then lags the slowly moving steady state z_ss(v) = g(v) sgn(v) / sigma0 by
    # |dz_ss/dv| |dv/dt| / rate <= (max|g'| / sigma0) 5e-7 / 11 = 2.9e-10 rad (max|g'| =
    # (F_s - F_c) (2 / v_s) max(x e^-x^2) = 6.43 N m s/rad), i.e. sigma0 2.9e-10 = 2.9e-7 N m in F
    # (sigma1 z' adds 2 x 3.2e-9): F = F_ss(v) = (F_c + (F_s - F_c) exp(-(v / v_s)^2)) sgn(v) + sigma2 v
    # at the final rate, to those bounds. The elasto-plastic law slides as LuGre: alpha = 1 from z_ss on,
    # and alpha' = 0 there, so near z_ss its bristle relaxes at the same rate sigma0 |v| / g
    J = 1e6
    big = Arm(links=(Link(length=0.3, mass=0.1, flexural_rigidity=1.0, modes=0),), hubs=(Hub(inertia=J),))
    drive = Drive(ktg=1.0, **law)
    g_slope = (0.45 - 0.3) * (2 / 0.02) * np.sqrt(0.5) * np.exp(-0.5)  # max |g'|, at v = v_s / sqrt(2)
    z_lag = g_slope / 1e3 * (0.5 / J) / 11.0
    for v0 in (-0.2, -0.01, 0.005, 0.02, 0.05, 0.5):
        res = simulate(
            big,
            controller=open_loop(1),
            drives=(drive,),
            sensors=Sensors.ideal(1),
            duration=3.0,
            qd0=[v0],
            substeps=substeps,
        )
        v = res.qd[-1, 0]
        assert abs(v - v0) < 0.5 / J * 3.0
        f_ss = _g(v) * np.sign(v) + 0.05 * v
        assert -res.joint_torque[-1, 0] == pytest.approx(f_ss, abs=1e3 * z_lag + 2.0 * 1e-8)
        assert res.friction_state[-1, 0] == pytest.approx(_g(v) * np.sign(v) / 1e3, abs=z_lag)


def _ramped_hold(drive, tau, substeps):
    """6 s on RIGID from rest: the torque tau (N m) ramped on over 4 s and held, against the friction."""
    return simulate(RIGID, controller=open_loop(1), drives=(drive,), sensors=Sensors.ideal(1), duration=6.0,
                    disturbance=[lambda t: tau * np.clip(t / 4.0, 0.0, 1.0)], substeps=substeps)  # fmt: skip


@pytest.mark.parametrize("substeps", [4, None])
def test_lugre_presliding_is_a_spring_of_stiffness_sigma0(substeps):
    # a torque tau below breakaway, ramped slowly onto a hub at rest and held: the hub comes to rest
    # deflected, held by the bristles alone (F = sigma0 z = tau). For monotone loading at |v| << v_s,
    # dz/dtheta = 1 - sigma0 z / F_s, so theta = -(F_s / sigma0) ln(1 - tau / F_s): sigma0 theta -> tau
    # for small tau (the spring), the curve bending towards breakaway
    # sigma1 = 40 N m s/rad: the hub on its bristle spring is overdamped, so its motion is monotone
    drive = Drive(ktg=1.0, **{**LUGRE, "stribeck_velocity": 1.0, "bristle_damping": 40.0})
    for frac in (1e-3, 0.3, 0.6):
        tau = frac * 0.45
        res = _ramped_hold(drive, tau, substeps)
        theta = res.q[-1, 0]
        expected = -(0.45 / 1e3) * np.log(1 - tau / 0.45)
        # the curve holds along any monotone path with g = F_s: here (v / v_s)^2 < 1e-8 moves g by
        # < 1e-9, and the settling after the ramp (slowest rate >= 25 /s, 2 s) leaves e^-50
        assert theta == pytest.approx(expected, rel=1e-8)
        assert 1e3 * res.friction_state[-1, 0] == pytest.approx(tau, rel=1e-9)  # F = sigma0 z = tau
        assert abs(res.qd[-1, 0]) < 1e-9
    assert 1e3 * expected / tau > 1.5  # near breakaway the spring softens: not a linear law


@pytest.mark.parametrize("substeps", [4, None])
def test_lugre_holds_a_torque_between_coulomb_and_static_friction_where_tanh_slides(substeps):
    # 0.4 N m, ramped on over 1 s and held, on a hub with F_c = 0.3, F_s = 0.45 N m: LuGre sticks
    # (presliding only: about -(F_s / sigma0) ln(1 - 0.4 / F_s) = 1e-3 rad, a little more because g dips
    # below F_s while the hub creeps during the ramp), the tanh-Coulomb hub (same F_c)
    # creeps through its viscous region and slides away. (Applied as a step, the torque's dynamic
    # overshoot on the bristle spring would break the LuGre hub away too: a physical fact, not tested.)
    kw = dict(
        controller=open_loop(1),
        sensors=Sensors.ideal(1),
        duration=3.0,
        disturbance=[lambda t: 0.4 * np.clip(t, 0.0, 1.0)],
        substeps=substeps,
    )
    stick = simulate(RIGID, drives=(Drive(ktg=1.0, **LUGRE),), **kw)
    slide = simulate(RIGID, drives=(Drive(ktg=1.0, viscous_friction=0.05, coulomb_friction=0.3),), **kw)
    assert np.abs(stick.q[:, 0]).max() < 1.5e-3
    held = np.ptp(stick.q[-500:, 0])  # the last second of holding: settled to 1e-4 of the deflection
    assert held < 1e-4 * stick.q[-1, 0]
    assert slide.q[-1, 0] > 1.0


def _stick_slip(drive, substeps=None):
    """4 s of 1 Hz pulses of current on RIGID, +-0.5 N m while |sin| > 0.9, else 0: the hub slides, then
    is stopped and held by ``drive``'s friction at zero torque."""
    sn = np.sin(2 * np.pi * np.arange(2001) / 500)
    u = (0.5 * np.sign(sn) * (np.abs(sn) > 0.9))[:, None]
    return simulate(RIGID, controller=open_loop(1), drives=(drive,), sensors=Sensors.ideal(1), reference=u,
                    duration=4.0, substeps=substeps)  # fmt: skip


@pytest.mark.parametrize("substeps", [8, None])
def test_lugre_friction_never_does_positive_work_over_a_cycle(substeps):
    # stick-slip under 1 Hz pulses of current, +-0.5 N m while |sin| > 0.9, else 0 (the hub slides, then
    # is stopped and held by friction at zero torque), on a LuGre hub: the energy balance holds
    # (work in - work against friction = kinetic energy gained), and when sigma1 |v| <= 4 g(v)
    # (flexarm.hardware's docstring derives it) the work against friction minus the bristles' stored energy
    # sigma0 z^2 / 2 never decreases: friction can give back only what its bristles hold, so over a
    # cycle it never does positive work on the hub
    drive = Drive(ktg=1.0, **{**LUGRE, "bristle_damping": 1.0})
    res = _stick_slip(drive, substeps)
    v = res.qd[:, 0]
    assert 1.0 * np.abs(v).max() <= 4 * 0.3  # the passivity condition holds on this run
    stuck = np.abs(v) < 1e-3
    assert 0.1 < stuck.mean() < 0.9  # it sticks and slips
    E = 0.5 * RIGID_JT * v**2
    balance = res.work[:, 0] - res.work[:, 1] - (E - E[0])
    if substeps is not None:
        assert np.abs(balance).max() < 1e-7 * res.work[-1, 1]
    else:
        # at the default step (h = 2 ms here: 1 substep) the balance is off by RK4's truncation error on
        # the hub, not by the bristle accounting: that error falls as h^4 (2^4 = 16-fold per halving,
        # order > 3.5 asserted) where a bias in how the bristles' work is counted would not fall at all
        half = _stick_slip(drive, 2 * res.substeps)
        Eh = 0.5 * RIGID_JT * half.qd[:, 0] ** 2
        finer = np.abs(half.work[:, 0] - half.work[:, 1] - (Eh - Eh[0])).max()
        assert np.abs(balance).max() > 2**3.5 * finer
    dissipated = res.work[:, 1] - 0.5 * 1e3 * res.friction_state[:, 0] ** 2
    assert np.diff(dissipated).min() > -1e-12 * res.work[-1, 1]
    per_cycle = res.work[::500, 1]
    assert np.all(np.diff(per_cycle) > 0)


def test_lugre_breaks_away_at_the_static_friction_on_a_slow_ramp_where_tanh_slides_at_coulomb():
    # a torque ramped at tau' = 0.01 N m/s onto a hub at rest, at the default substeps. Quasi-statically
    # (J theta'', sigma1 z', sigma2 v neglected) the hub is held on its bristles, tau = sigma0 z, and
    # z' = tau' / sigma0 = v (1 - tau / g(v)), i.e. tau = g(v) (1 - tau' / (sigma0 v)): a branch that exists
    # only up to its fold tau* = max_v g(v) (1 - tau' / (sigma0 v)) (-> F_s as tau' -> 0). So the hub
    # sticks below tau* (creeping at |v| << v_s) and breaks away between tau* and F_s (bristles at most
    # g / sigma0 <= F_s / sigma0 cannot hold more); the tanh hub (same F_c) slides before F_c
    rate, fc, fs, vs, s0 = 0.01, 0.3, 0.45, 0.02, 1e3
    u = np.linspace(1e-3, 1.0, 200_001)  # v / v_s
    g = fc + (fs - fc) * np.exp(-(u**2))
    fold = np.max(g * (1 - rate / (s0 * vs * u)))
    assert 0.99 * fs < fold < fs
    kw = dict(
        controller=open_loop(1), sensors=Sensors.ideal(1), duration=50.0, disturbance=[lambda t: rate * t]
    )
    lugre = simulate(RIGID, drives=(Drive(ktg=1.0, **LUGRE),), **kw)
    tanh = simulate(RIGID, drives=(Drive(ktg=1.0, viscous_friction=0.05, coulomb_friction=fc),), **kw)
    assert lugre.substeps == default_substeps(ArmModel(RIGID), 500.0, drives=(Drive(ktg=1.0, **LUGRE),))
    tau = rate * lugre.t
    v = lugre.qd[:, 0]
    slid = np.argmax(v > vs)  # the first sample sliding
    assert fold <= tau[slid] <= fs
    assert np.abs(v[tau < fold]).max() < 0.1 * vs  # stuck: creeping on the bristles
    assert np.abs(lugre.q[tau < fold, 0]).max() < -(fs / s0) * np.log(1 - fold / fs)  # presliding only
    assert lugre.q[-1, 0] > 1.0
    assert tau[np.argmax(tanh.qd[:, 0] > vs)] < fc


# ------------------------------------------------------------------ elasto-plastic bristles


def _ep_alpha(y, zba, zmax):
    """Dupont, Hayward, Armstrong and Altpeter (2002), eq. 9, written here from the paper, in y = z sgn(v)."""
    if y <= zba:
        return 0.0
    if y >= zmax:
        return 1.0
    return 0.5 * np.sin(np.pi * (y - (zmax + zba) / 2) / (zmax - zba)) + 0.5


@pytest.mark.parametrize("kb", [0.0, 0.8])
@pytest.mark.parametrize("v", [-0.5, -0.003, 0.01, 0.2, 3.0])
def test_elastoplastic_bristle_step_is_the_frozen_rate_ode_solution(v, kb):
    # the kernel's one-step bristle update against scipy's Radau on dz/dt = v (1 - alpha z / z_ss(v))
    # at the same frozen rate, from bristles unloading (z0 against v), inside the elastic range,
    # in the ramp, at and above z_ss, over steps that end in each regime: exact in the elastic
    # and sliding parts; on the ramp its slices (flexarm._simkernel.EP_SLICES) are sized for an
    # error below 1e-3 of the ramp's width z_ss - z_ba (at most 6e-4 measured on this grid)
    from scipy.integrate import solve_ivp

    from flexarm._simkernel import bristle

    fc, fs, vs, s0 = 0.3, 0.45, 0.02, 1e3
    g = fc + (fs - fc) * np.exp(-((v / vs) ** 2))
    zmax, zba, sg = g / s0, kb * fc / s0, np.sign(v)

    def rhs(_t, z):
        return [v * (1.0 - _ep_alpha(sg * z[0], zba, zmax) * sg * z[0] / zmax)]

    for z0 in (-zmax, 0.0, 0.5 * zba, zba + 0.1 * (zmax - zba), zba + 0.5 * (zmax - zba), zmax, 1.2 * zmax):
        for t in (2e-5, 2e-4, 2e-3):
            ref = solve_ivp(rhs, (0.0, t), [sg * z0], method="Radau", rtol=1e-12, atol=1e-16).y[0, -1]
            got = bristle(fc, fs, 1.0 / vs, s0, kb, v, sg * z0, t)
            assert abs(got - ref) < 1e-3 * (zmax - zba), (z0, t)
            assert abs(got) <= max(abs(z0), zmax) * (1 + 1e-12)  # never more than the bristles can hold
    # elastic: an unloading bristle, and one inside z_ba, moves exactly with the hub
    unloaded = bristle(fc, fs, 1.0 / vs, s0, kb, v, -sg * zmax, 0.5 * zmax / abs(v))
    assert unloaded == pytest.approx(-0.5 * zmax * sg)
    if kb > 0:
        assert bristle(fc, fs, 1.0 / vs, s0, kb, v, 0.0, 0.1 * zba / abs(v)) == pytest.approx(0.1 * zba * sg)


@pytest.mark.parametrize("substeps", [4, None])
def test_elastoplastic_presliding_below_breakaway_displacement_is_a_linear_spring(substeps):
    # as the LuGre presliding test, but below z_ba the elasto-plastic bristle is purely elastic
    # (alpha = 0: dz/dtheta = 1), so the hub comes to rest at exactly theta = tau / sigma0, where
    # LuGre's curve -(F_s / sigma0) ln(1 - tau / F_s) is 1.32 times that at tau = 0.2 N m
    drive = Drive(ktg=1.0, **{**EP, "stribeck_velocity": 1.0, "bristle_damping": 40.0})
    for tau in (1e-3, 0.1, 0.2):
        res = _ramped_hold(drive, tau, substeps)
        assert res.q[-1, 0] == pytest.approx(tau / 1e3, rel=1e-9)
        assert res.friction_state[-1, 0] == pytest.approx(tau / 1e3, rel=1e-9)  # z = theta


def test_elastoplastic_hub_does_not_drift_under_a_load_oscillating_below_breakaway_where_lugre_does():
    # tau = 0.1 (1 - cos(2 pi 2 t)) N m, between 0 and 0.2 N m, below the 0.24 N m the bristle holds
    # elastically: the elasto-plastic hub is then the linear oscillator J theta'' + (sigma1 + sigma2)
    # theta' + sigma0 theta = tau exactly (scipy's lsim is the oracle), whose periodic response does not
    # walk; the LuGre hub under the same load walks forward every cycle (its bristle unloads at
    # dz/dtheta = 1 + sigma0 |z| / g > 1 and loads at < 1: the drift Dupont et al. built their law against)
    from scipy.signal import lsim

    s0, s12 = 1e3, 2.0 + 0.05
    t = np.arange(0, 10.0 + 1e-9, 1 / 500)
    tau = 0.1 * (1 - np.cos(2 * np.pi * 2 * t))
    kw = dict(controller=open_loop(1), sensors=Sensors.ideal(1), duration=10.0, substeps=8)
    ep = simulate(RIGID, drives=(Drive(ktg=1.0, **EP),), disturbance=tau[:, None], **kw)
    lg = simulate(RIGID, drives=(Drive(ktg=1.0, **LUGRE),), disturbance=tau[:, None], **kw)
    assert np.abs(ep.friction_state[:, 0]).max() < 0.8 * 0.3 / s0  # inside the elastic range throughout
    # the disturbance is held over each sample (as simulate samples an array): lsim's zero-order hold
    _, lin, _ = lsim(([1.0], [RIGID_JT, s12, s0]), tau, t, interp=False)
    assert np.abs(ep.q[:, 0] - lin).max() < 1e-6 * np.abs(lin).max()
    cycle = 250  # samples of one 2 Hz cycle
    walk = [r.q[-cycle:, 0].mean() - r.q[2 * cycle : 3 * cycle, 0].mean() for r in (ep, lg)]
    assert abs(walk[0]) < 1e-9
    assert walk[1] > 1e3 * abs(walk[0]) and walk[1] > 0.1 * 0.1 / s0


@pytest.mark.parametrize("substeps", [8, None])
def test_elastoplastic_friction_never_does_positive_work_over_a_cycle(substeps):
    # the LuGre passivity test's stick-slip run with elasto-plastic bristles: with alpha in [0, 1] the
    # friction's power minus the bristles' stored-energy rate is the LuGre quadratic form with alpha
    # on its first two terms, >= 0 under the same condition sigma1 |v| <= 4 g(v)
    drive = Drive(ktg=1.0, **{**EP, "bristle_damping": 1.0})
    res = _stick_slip(drive, substeps)
    v = res.qd[:, 0]
    assert 1.0 * np.abs(v).max() <= 4 * 0.3
    z = np.abs(res.friction_state[:, 0])
    # it sticks (the bristle inside its elastic range, where the hub rings on it) and slips
    assert 0.1 < (z < 0.8 * 0.3 / 1e3).mean() < 0.9 and (z > 0.99 * 0.3 / 1e3).mean() > 0.1
    dissipated = res.work[:, 1] - 0.5 * 1e3 * res.friction_state[:, 0] ** 2
    assert np.diff(dissipated).min() > -1e-12 * res.work[-1, 1]
    assert np.all(np.diff(res.work[::500, 1]) > 0)


def test_elastoplastic_stick_slip_at_the_default_substeps_converges_to_the_bristles_in_rk4():
    # the passivity test's stick-slip run (1 substep by default here) against the bristle taken through
    # RK4 at 400 substeps (tests/oracles.py; 800 move it by 4e-12 rad): the frozen-rate step with its
    # ramp slices errs by less than one count of the Quanser hub-1 encoder (1.53e-5 rad; measured
    # 1.05e-5 rad over a 0.063 rad range of motion) and falls more than twofold per halving of the step
    # (3.7x and 12x measured from 1 to 2 to 4 substeps)
    from oracles import lugre_bristles_in_rk4

    drive = Drive(ktg=1.0, **{**EP, "bristle_damping": 1.0})
    with lugre_bristles_in_rk4():
        ref = _stick_slip(drive, 400).q[:, 0]
    default = _stick_slip(drive)
    assert default.substeps == 1
    err = [np.abs(_stick_slip(drive, n).q[:, 0] - ref).max() for n in (1, 2, 4)]
    assert np.abs(default.q[:, 0] - ref).max() == err[0] < 1.53e-5
    assert err[1] < err[0] / 2 and err[2] < err[1] / 2


def test_elastic_fraction_is_validated_in_one_line():
    for kb, msg in (
        (1.0, r"^drive.elastic_fraction = 1.0: must be >= 0 and < 1 \(z_ba = kb F_c / sigma0\)$"),
        (-0.1, r"^drive.elastic_fraction = -0.1: must be >= 0$"),
        (float("nan"), r"^drive.elastic_fraction = nan: must be a finite real number$"),
        ("0.5", r"^drive.elastic_fraction = '0.5': must be a finite real number$"),
    ):
        with pytest.raises(ConfigError, match=msg):
            Drive(ktg=1.0, **{**EP, "elastic_fraction": kb})
    for law in ("tanh", "lugre"):
        only = rf"^drive.elastic_fraction = 0.5: only the 'elastoplastic' friction law has one, not '{law}'$"
        with pytest.raises(ConfigError, match=only):
            Drive(ktg=1.0, **{**LUGRE, "friction_law": law, "elastic_fraction": 0.5})
    from flexarm.scenario import load_scenario

    sc = load_scenario("paper").with_values("drives", **{**EP, "elastic_fraction": [0.5, 0.8]})
    assert [(d.friction_law, d.elastic_fraction) for d in sc.build().drives] == [
        ("elastoplastic", 0.5),
        ("elastoplastic", 0.8),
    ]
    with pytest.raises(ConfigError, match=r"drives.elastic_fraction = 1.5: must be numbers >= 0 and < 1"):
        load_scenario("paper").with_values("drives", elastic_fraction=1.5)
    # one fraction for both joints, one of them on LuGre: the line names that joint
    mixed = load_scenario("paper").with_values(
        "drives", **{**EP, "friction_law": ["elastoplastic", "lugre"], "elastic_fraction": 0.5}
    )
    with pytest.raises(
        ConfigError,
        match=r"^\[drives\] joint 2: drive.elastic_fraction = 0.5: only the 'elastoplastic' friction law "
        r"has one, not 'lugre'$",
    ):
        mixed.build()


def _first_seconds(tag: str) -> tuple:
    """Packaged record ``tag``, the sample slice of its first 5 s, and its encoder quanta (rad)."""
    from flexarm.identify import packaged_records, record_tag

    rec = next(r for r in packaged_records() if record_tag(r) == tag)
    enc = np.array(rec.meta["rig_parameters_recorded_with_the_run"]["encoder_rad_per_count_at_load"])
    return rec, rec.window(0.0, 5.0), enc


@functools.cache
def _lugre_replays(tag: str) -> tuple[dict, dict, dict, np.ndarray]:
    """Record ``tag``'s first 5 s replayed (unquantised, as identification does) on its identified rig:
    the measured channels at flexarm.identify.substeps_for's n, at 2n, and with the bristles taken through
    RK4 at 200 substeps (tests/oracles.py; h a(v) <= 0.5 there; measured: 400 substeps move it by
    < 4e-11 rad, < 1e-8 A), and the record's encoder quanta (rad)."""
    from flexarm.identify import apply, simulate_record, substeps_for
    from flexarm.presets import identified_values
    from flexarm.validate import replay
    from oracles import lugre_bristles_in_rk4

    nominal, values = preset_arm("quanser-2dsfl"), identified_values()["values"]
    lay = MeasurementLayout(2)

    def channels(res):
        y = res.measurement
        return {"theta": y[:, lay.hub_angle], "alpha": y[:, lay.deflection], "current": res.current_command}

    rec, win, enc = _first_seconds(tag)
    arm, drives, sensors = apply(nominal, rec, values, quantise=False)
    model = ArmModel(arm)
    n = substeps_for(rec, model, drives, win)
    assert n == default_substeps(model, rec.sample_rate, drives=drives)
    new = simulate_record(nominal, rec, values, win)
    assert new.substeps == n and new.success
    kw = dict(drives=drives, sensors=sensors, window=win)
    fine = replay(rec, model, substeps=2 * n, **kw)
    with lugre_bristles_in_rk4():
        ref = replay(rec, model, substeps=200, **kw)
    return channels(new), channels(fine), channels(ref), enc


def _rms(d):
    return np.sqrt(np.mean(d**2, axis=0))


@pytest.mark.xdist_group("lugre-replays")  # on one worker: _lugre_replays' RK4 reference run once
@pytest.mark.parametrize("tag", ["lqr", "psf"])
def test_lugre_replay_at_the_default_substeps_converges_to_the_bristles_in_rk4(tag):
    # the identified rig at its default substeps n against the bristles through RK4 (_lugre_replays). The
    # frozen-rate step's error at n is estimated from n against 2n: if it falls as h^p, error(n) =
    # |x_n - x_2n| 2^p / (2^p - 1) <= 2 |x_n - x_2n| for any order p >= 1, per channel and joint, in RMS
    # and max. (Measured at n = 1 on an earlier fit: RMS errors <= 7e-6 rad, 3.1e-6 rad and 3.9e-4 A on
    # the 2022 record; tanh drives at n = 1 err by ~1e-3 rad there, the plant's own step.)
    a, b, r, enc = _lugre_replays(tag)
    # The estimate holds where the step is in its asymptotic regime. On the 2011 rig's hub 2 (the
    # fit packaged 2026-12-15 before the gauge filter) n = 1 was not: RMS hub-angle errors 2.4e-7,
    # 1.6e-7, 1.5e-8, 4.1e-9 rad at 1, 2, 4, 8 substeps (its stick-slip transitions), and n vs 2n
    # under-estimated 2.8x; there the error must instead be below a floor at the rig's resolution: 5 %
    # of an encoder count, 5 % of the gauge ADC's quantum (tests/test_rig.py proves both rigs' grids),
    # 1e-4 A (0.2 % of the current goal). On the fit through Quanser's chain (2026-12-24) the 2011
    # rig's deflections at n = 2 were not asymptotic either: RMS errors 4.5e-8 / 6.3e-8 rad, n vs 2n
    # 2.2e-8 / 3.2e-8 rad (0.3 % of the quantum)
    rec, _, _ = _first_seconds(tag)
    bits = {"lqr": 16, "psf": 14}[tag]
    per_strain = rec.meta["rig_parameters_recorded_with_the_run"]["strain_to_deflection_angle_rad_per_strain"]
    quantum = 20.0 / 2**bits * np.array([1.286e-4, 1.235e-4]) * np.array(per_strain)  # rad
    floor = {"theta": 0.05 * enc, "alpha": 0.05 * quantum, "current": np.full(2, 1e-4)}
    for name in a:
        err, est = a[name] - r[name], a[name] - b[name]
        ok = (_rms(err) <= 2 * _rms(est)) | (_rms(err) < floor[name])
        assert np.all(ok), (tag, name, _rms(err), _rms(est))
        ok = (np.abs(err).max(0) <= 2 * np.abs(est).max(0)) | (np.abs(err).max(0) < floor[name])
        assert np.all(ok), (tag, name)


def _friction_sensitivity_counts(tag: str, fraction: float) -> np.ndarray:
    """RMS change (encoder counts, per hub) of record ``tag``'s first 5 s replay at its default substeps
    when each hub's Coulomb friction and stiction excess on its rig moves by ``fraction`` of its
    bootstrap sigma, up and down (not below 0): one row per change."""
    from flexarm.identify import simulate_record
    from flexarm.presets import identified_values

    nominal, iv = preset_arm("quanser-2dsfl"), identified_values()
    rec, win, enc = _first_seconds(tag)
    lay = MeasurementLayout(2)
    base = _lugre_replays(tag)[0]["theta"]  # the same replay at the packaged values
    rows = []
    names = ("hub1_coulomb_friction", "hub1_stiction_excess", "hub2_coulomb_friction", "hub2_stiction_excess")
    for name in (f"{n}@{tag}" for n in names):
        for sign in (1.0, -1.0):
            values = dict(iv["values"])
            values[name] += sign * fraction * iv["sigma"][name]
            if values[name] < 0.0:
                continue
            moved = simulate_record(nominal, rec, values, win).measurement[:, lay.hub_angle]
            rows.append(_rms(moved - base) / enc)
    return np.array(rows)


@pytest.mark.xdist_group("lugre-replays")
@pytest.mark.parametrize("tag", ["lqr", "psf"])
def test_lugre_replay_at_the_default_substeps_is_within_an_encoder_count_of_converged(tag):
    # what the rig's encoders resolve (its quanta, rad), in RMS: the default step's error is below it
    # wherever the replay is determined that finely, and everywhere below 5 % of the hub-RMSE goal (the
    # step can move no judged hub cell by more). Where a hub sticks on a knife edge the replay is not
    # determined to a count: on the fit packaged 2026-12-23 the 2011 rig's hub 1 sticks at 3.03 s where
    # a hundredth of a friction's bootstrap sigma moves the replay by 3-34 counts RMS (measured; 0.01-0.3
    # on the 2022 rig), and the step's error there is 8.8 counts at 2 substeps (3.3 at 1, 0.6 at 4, 0.05
    # at 16): 1.3e-4 rad, 1.9 % of the 0.4 deg goal. (The fit before left 0.34 counts at 2 substeps.)
    from flexarm.validate import GOALS

    a, _, r, enc = _lugre_replays(tag)
    err = _rms(a["theta"] - r["theta"])
    determined = np.median(_friction_sensitivity_counts(tag, 0.01), axis=0) < 1.0
    assert np.all(err[determined] < enc[determined]), (err / enc, determined)
    assert np.all(err < 0.05 * np.radians(GOALS["hub_angle_rmse_deg"][0])), np.degrees(err)
    if tag == "lqr":  # determined to a count on both hubs, and the step well inside it
        assert np.all(determined) and np.all(err < 0.1 * enc), err / enc


def test_default_substeps_see_the_hub_alone_when_its_rotor_is_behind_a_spring():
    # The identified PSF rig with joint 1's rotor moved from the hub (Hub.rotor_inertia) into a
    # compliant drive (k = 100 N m/rad, c = 1 N m s/rad). A spring or damper on one coordinate alone
    # has the exact rate sigma (M^-1)_ii: the hub's coordinate then has J = 1 / (M^-1)_11 = 7.9e-4
    # kg m^2 (fixture and link root) where M_11 = 0.17 counts link 1 and stage 2 as rigidly attached,
    # so the LuGre bristle damper's rate sigma1 / J is 6300 1/s. Counted on M_11 the default was 2
    # substeps, and the replay diverged at t = 0.004 s; now it completes and agrees with twice the
    # steps (measured: 7e-8 rad, 1.5e-5 A over 2 s)
    from dataclasses import replace

    from flexarm.identify import apply, packaged_records, record_tag
    from flexarm.presets import identified_values
    from flexarm.validate import compare, free_ringing, replay

    (rec,) = [r for r in packaged_records() if record_tag(r) == "psf"]
    arm, drives, sensors = apply(
        preset_arm("quanser-2dsfl"), rec, identified_values()["values"], quantise=False
    )
    h1 = arm.hubs[0]
    arm = replace(arm, hubs=(replace(h1, rotor_inertia=0.0), *arm.hubs[1:]))
    drives = (
        replace(drives[0], drive_stiffness=100.0, drive_damping=1.0, rotor_inertia=h1.rotor_inertia),
        drives[1],
    )
    model = ArmModel(arm)
    M = model.mass_matrix(np.zeros(model.n_coordinates))
    J = 1.0 / np.linalg.inv(M)[0, 0]
    assert M[0, 0] > 100 * J
    n = default_substeps(model, rec.sample_rate, drives=drives)
    assert n * rec.sample_rate >= drives[0].bristle_damping / J
    kw = dict(drives=drives, sensors=sensors, window=rec.window(0.0, 2.0))
    res, fine = replay(rec, model, **kw), replay(rec, model, substeps=2 * n, **kw)
    assert res.success and res.substeps == n
    assert np.abs(res.q - fine.q).max() < 1e-6  # rad
    assert np.abs(res.current_command - fine.current_command).max() < 1e-3  # A
    # too few steps still diverge, and the comparison with the rig says so instead of raising
    short = replay(rec, model, substeps=2, **kw)
    assert not short.success and short.t.size < 10
    m = compare(rec, short, kw["window"])
    assert m["simulation"]["success"] is False and m["simulation"]["message"].startswith("diverged at t = ")
    assert m["ringing"]["link1"]["frequency_error_pct"] is None
    # a replay that diverged within its first step keeps one sample (seen from 9.82 s on this
    # record): no reference edge to look for ringing after, where a numpy error was raised
    one = free_ringing(
        short.t[:1],
        rec.reference[:1],
        rec.deflection_angle[:1],
        short.measurement[:1, MeasurementLayout(2).deflection],
    )
    assert one["link1"] == {"measured": [], "simulated": [], "frequency_error_pct": None}


def test_lugre_fields_are_validated_in_one_line():
    for kw, msg in (
        (
            {"friction_law": "stribeck"},
            r"^unknown drive.friction_law 'stribeck'; valid: elastoplastic, lugre, tanh$",
        ),
        ({**LUGRE, "coulomb_friction": 0.0}, r"^drive.coulomb_friction = 0.0: must be > 0 \(N m\) with"),
        (
            {**LUGRE, "static_friction": 0.2},
            r"^drive.static_friction = 0.2: must be >= coulomb_friction = 0.3",
        ),
        ({**LUGRE, "bristle_stiffness": 0.0}, r"^drive.bristle_stiffness = 0.0: must be > 0 \(N m/rad\)"),
        ({**LUGRE, "stribeck_velocity": 0.0}, r"^drive.stribeck_velocity = 0.0: must be > 0$"),
        ({**LUGRE, "bristle_damping": -1.0}, r"^drive.bristle_damping = -1.0: must be >= 0$"),
    ):
        with pytest.raises(ConfigError, match=msg):
            Drive(ktg=1.0, **kw)
    lugre = Drive(ktg=1.0, **LUGRE)
    assert dataclasses.replace(lugre, static_friction=0.5).static_friction == 0.5


def test_scenario_drives_section_sets_the_friction_law():
    from flexarm.scenario import load_scenario

    sc = load_scenario("paper").with_values(
        "drives",
        friction_law="lugre",
        coulomb_friction=[0.8, 0.05],
        static_friction=[1.0, 0.2],
        stribeck_velocity=0.01,
        bristle_stiffness=[3000.0, 300.0],
        bristle_damping=[5.0, 0.3],
    )
    d1, d2 = sc.build().drives
    assert (d1.friction_law, d1.static_friction, d1.bristle_stiffness) == ("lugre", 1.0, 3000.0)
    assert (d2.friction_law, d2.coulomb_friction, d2.bristle_damping) == ("lugre", 0.05, 0.3)
    with pytest.raises(ConfigError, match=r"friction_law = 'dahl': must be 'tanh', 'lugre' or 'elastoplas"):
        load_scenario("paper").with_values("drives", friction_law="dahl")


# ------------------------------------------------------------------ every element at once
def test_python_loop_equals_the_compiled_loop_with_every_element_on():
    from flexarm.control import lqr
    from flexarm.signals import Sinusoid

    plant = ArmModel(one_link(modes=2))
    drive = Drive(
        ktg=1.0, current_limit=2.0, current_gain=0.95, current_lag=8e-4, current_delay=1,
        **{**LUGRE, "bristle_stiffness": 300.0, "bristle_damping": 0.5},
    )  # fmt: skip
    ctrl, _ = lqr(ArmModel(one_link(modes=1)), (Drive(ktg=1.0, current_limit=2.0),))

    class InPython:
        n_inputs = 1

        def initial_state(self):
            return ctrl.initial_state()

        def step(self, state, y, r):
            return ctrl.step(state, y, r)

    sensors = Sensors(
        encoder_resolution=(1e-4,), gauge_noise=(1e-4,), gauge_scale=(1.2,), gauge_zero_until_s=(0.1,)
    )
    kw = dict(drives=(drive,), sensors=sensors, duration=1.0, reference=[Sinusoid(0.3, 1.0)], seed=5)
    a = simulate(plant, controller=ctrl, **kw)
    b = simulate(plant, controller=InPython(), **kw)
    assert a.substeps == b.substeps and np.abs(a.friction_state).max() > 0
    for name in ("q", "qd", "current", "torque", "joint_torque", "friction_state", "measurement", "work"):
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-12 * np.abs(x).max(), err_msg=name)


# ------------------------------------------------------------------ drive compliance
COMPLIANT = dict(drive_stiffness=500.0, rotor_inertia=100**2 * 6.28e-6)  # k N m/rad, Kg^2 Jm kg m^2


def test_compliant_drive_rings_at_the_two_inertia_frequency():
    # a rigid link (J) driven through a spring k from a rotor J_r, a constant motor torque from t = 0,
    # no damping: the twist r = phi - theta obeys r'' + k (1/J_r + 1/J) r = tau / J_r, so
    # r = r_ss (1 - cos w t) with w = sqrt(k (1/J_r + 1/J)), r_ss = tau J / (k (J + J_r)), exactly
    k, Jr, J, tau = 500.0, COMPLIANT["rotor_inertia"], RIGID_JT, 0.2
    u = np.full((201, 1), tau)
    res = _open(Drive(ktg=1.0, **COMPLIANT), u, substeps=20)
    w = np.sqrt(k * (1 / Jr + 1 / J))
    r_ss = tau * J / (k * (J + Jr))
    twist = res["rotor_angle1"] - res["theta1"]
    # RK4's phase error: (h w)^4 w t / 120 = 6e-9 rad of phase at h w = 0.013, t = 0.4 s
    np.testing.assert_allclose(twist, r_ss * (1 - np.cos(w * res.t)), rtol=0, atol=1e-7 * r_ss)
    np.testing.assert_allclose(res["joint_torque1"], k * twist, rtol=1e-12, atol=1e-15)
    # the energy balance with the rotor's kinetic and the spring's potential energy
    E = 0.5 * J * res.qd[:, 0] ** 2 + 0.5 * Jr * res["rotor_rate1"] ** 2 + 0.5 * k * twist**2
    np.testing.assert_allclose(res.work[:, 0] - res.work[:, 1], E, rtol=0, atol=1e-9 * E.max())
    # the same drive made rigid (k = inf) is today's drive: the rotor's states are zero
    rigid = _open(Drive(ktg=1.0, rotor_inertia=COMPLIANT["rotor_inertia"]), u, substeps=20)
    assert np.all(rigid.rotor == 0.0)
    np.testing.assert_allclose(rigid.q[:, 0], tau * rigid.t**2 / (2 * J), rtol=1e-12)


def test_compliant_drive_fields_are_validated_in_one_line():
    with pytest.raises(ConfigError, match=r"^drive.rotor_inertia = 0.0: must be > 0 \(kg m\^2, Kg\^2 Jm\)"):
        Drive(ktg=1.0, drive_stiffness=100.0)
    with pytest.raises(
        ConfigError,
        match=r"^drive.drive_stiffness = 0.0: must be a number > 0 \(N m/rad\), or inf \(a rigid drive\)",
    ):
        Drive(ktg=1.0, drive_stiffness=0.0, rotor_inertia=0.1)
    with pytest.raises(ConfigError, match=r"^drive.drive_damping = -1.0: must be >= 0$"):
        Drive(ktg=1.0, drive_damping=-1.0)
    assert not Drive(ktg=1.0).compliant and Drive(ktg=1.0, **COMPLIANT).compliant


def test_a_compliant_drive_on_a_hub_that_counts_its_rotor_is_refused_in_one_line():
    # the Quanser preset puts each reflected rotor on its joint (Hub.rotor_inertia); a compliant
    # drive carries the rotor itself, so both at once would count it twice
    arm = preset_arm("quanser-2dsfl")
    drives = (Drive(ktg=8.925, **COMPLIANT), Drive(ktg=0.87))
    kw = dict(controller=open_loop(2), sensors=Sensors.ideal(2), duration=0.01)
    msg = r"^drives\[0\] is compliant and carries its rotor \(rotor_inertia = 0.0628 kg m\^2\), but hubs\[0\]"
    with pytest.raises(
        ConfigError, match=msg + r".rotor_inertia = 0.0628 counts it on the joint too: set one to 0$"
    ):
        simulate(arm, drives=drives, **kw)
    hubs = (dataclasses.replace(arm.hubs[0], rotor_inertia=0.0), arm.hubs[1])
    assert simulate(dataclasses.replace(arm, hubs=hubs), drives=drives, **kw).success


def test_python_loop_equals_the_compiled_loop_with_a_compliant_drive():
    rng = np.random.default_rng(4)
    u = rng.uniform(-0.5, 0.5, (201, 1))
    drive = Drive(
        ktg=1.0, current_gain=0.95, current_lag=5e-4, current_delay=1, drive_damping=0.3,
        **COMPLIANT, **LUGRE,
    )  # fmt: skip
    a = _open(drive, u)
    b = _open(drive, u, controller=PythonOpenLoop())
    assert np.abs(a.rotor).max() > 0 and np.abs(a.friction_state).max() > 0
    for name in ("q", "qd", "current", "joint_torque", "friction_state", "rotor", "work"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)


def test_scenario_drives_section_sets_a_compliant_drive():
    from flexarm.scenario import load_scenario

    sc = load_scenario("paper").with_values(
        "drives", drive_stiffness=[2000.0, float("inf")], drive_damping=0.5, rotor_inertia=[0.0628, 0.0]
    )
    d1, d2 = sc.build().drives
    assert d1.compliant and (d1.drive_stiffness, d1.drive_damping, d1.rotor_inertia) == (2000.0, 0.5, 0.0628)
    assert not d2.compliant


# ------------------------------------------------------------------ the replay takes the elements
def test_replay_runs_the_record_with_the_elements():
    # validate.replay with drives and sensors carrying elements (what an identification sets): in the
    # closed loop, the applied current is the command one sample late, times the gain, saturated; the
    # gauge channels are the scale times the model's gauge deflection angle
    from flexarm import preset
    from flexarm.rig import load_record
    from flexarm.validate import replay, rig_drives, rig_sensors

    rec = load_record()
    drives = tuple(dataclasses.replace(d, current_gain=0.95, current_delay=1) for d in rig_drives(rec))
    sensors = dataclasses.replace(rig_sensors(rec, quantise=False), gauge_scale=(0.8, 1.3))
    model = ArmModel(preset("quanser-2dsfl"))
    res = replay(rec, model, drives=drives, sensors=sensors, window=slice(0, 500))
    assert res.success and res.config["sensors"]["gauge_scale"] == (0.8, 1.3)
    lim = np.array([d.current_limit for d in drives])  # Quanser's 0.94 / 1.2 A (the sidecar)
    assert lim.tolist() == [0.94, 1.2]
    np.testing.assert_array_equal(res.current[1:], np.clip(0.95 * res.current_command[:-1], -lim, lim))
    lay = MeasurementLayout(2)
    C, _ = model.output_matrix(("gauge_deflection_angle",))
    alpha = res.q @ C.T * [0.8, 1.3]
    np.testing.assert_allclose(
        res.measurement[:, lay.deflection], alpha, rtol=0, atol=1e-15 * np.abs(alpha).max()
    )
