"""The rig record reader and the validation replay."""

from __future__ import annotations

import json
import re
from dataclasses import replace

import numpy as np
import pytest

from flexarm import ConfigError, preset
from flexarm._io import read_text
from flexarm.cli import main
from flexarm.rig import load_record


def test_packaged_record_loads_in_si_units():
    rec = load_record()
    assert rec.sample_rate == 500.0 and rec.t.size == 10000
    assert rec.duration == pytest.approx(19.998)
    assert np.degrees(np.abs(rec.reference[:, 0]).max()) == pytest.approx(25.0)
    # the encoder quantum of joint 1 shows in the hub angles
    q = rec.meta["rig_parameters_recorded_with_the_run"]["encoder_rad_per_count_at_load"][0]
    steps = np.diff(np.unique(rec.hub_angle[:, 0]))
    assert np.min(steps) == pytest.approx(q, rel=1e-3)


@pytest.fixture(scope="module")
def records():
    from flexarm.identify import packaged_records

    return packaged_records()


@pytest.mark.parametrize("which", [0, 1], ids=["lqr-2022", "psf-2011"])
def test_recorded_controller_reproduces_recorded_commands_exactly(records, which):
    # Quanser's controller chain (its q_2dsfl_pos_cntrl model, run by Simulink's forward Euler):
    # the 40 Hz differentiator on the hub angle, the logged (2 Hz low-passed) deflection as it is,
    # and its rate, the low-pass's derivative, which under Euler is the logged deflection's
    # forward difference (the identity the next test checks). The recorded commands (saturated at
    # Quanser's 0.94 / 1.2 A) are reproduced to CSV rounding: the controller is known.
    import scipy.signal

    from flexarm.hardware import QUANSER_CURRENT_LIMIT_A
    from flexarm.validate import rig_sensors

    rec = records[which]
    sensors = replace(rig_sensors(rec), discretisation="euler")
    b, a = sensors.velocity_filter(rec.sample_rate)
    hub_rate = np.column_stack(
        [
            scipy.signal.lfilter(b, a, x, zi=np.array([(b[1] + b[2]) * x[0], b[2] * x[0]]))[0]
            for x in rec.hub_angle.T
        ]
    )
    defl_rate = np.diff(rec.deflection_angle, axis=0) * rec.sample_rate
    K = np.array([rec.meta["controller"]["K1"], rec.meta["controller"]["K2"]])
    x = np.stack(
        [rec.hub_angle[:-1], rec.deflection_angle[:-1], hub_rate[:-1], defl_rate], axis=2
    )  # (K, 2, 4)
    x_ref = np.zeros_like(x)
    x_ref[..., 0] = rec.reference[:-1]
    lim = np.array(QUANSER_CURRENT_LIMIT_A)  # its Saturation blocks (the 2011 joint 2 reaches 1.176 A)
    u = np.clip(np.einsum("jc,kjc->kj", K, x_ref - x), -lim, lim)
    err = u[250:] - rec.current_command[250:-1]  # the hub filters' start (a window of a longer run) left out
    assert np.sqrt(np.mean(err**2, axis=0)).max() < 1e-6  # A (measured: 1e-8, the CSV's digits)
    # the Tustin differentiator of earlier versions misses by milliamperes
    bt, at = replace(sensors, discretisation="tustin").velocity_filter(rec.sample_rate)
    tustin = np.column_stack(
        [
            scipy.signal.lfilter(bt, at, x, zi=np.array([(bt[1] + bt[2]) * x[0], bt[2] * x[0]]))[0]
            for x in rec.hub_angle.T
        ]
    )
    x[..., 2] = tustin[:-1]
    u_t = np.clip(np.einsum("jc,kjc->kj", K, x_ref - x), -lim, lim)
    assert np.sqrt(np.mean((u_t[250:] - rec.current_command[250:-1]) ** 2, axis=0)).max() > 1e-3


@pytest.mark.blas  # a Riccati solve
def test_both_records_gains_are_quansers_lqr_design(records):
    # Quanser's 2011 setup file (setup_2dsfl.m with config_2dslf.m and eqn_2DSFL_Stage1/2.m, in the
    # records' source repository; the numbers restated here) designs each stage's gains by an LQR on
    # a two-inertia model: hub J1 = Kg^2 Jm + Jfix, link-end J2, spring Ks = E w t^3 / (4 L), the
    # hub's viscous B1 and the link's B2, Ktg = 0.75 Kt Kg, state [theta, alpha, theta', alpha'].
    # python-control's LQR on it gives the 2022 record's full-state gains to 8 decimals, and the
    # same hub gains as the 2011 PSF record's, whose deflection gains its mask zeroes: one design,
    # so the 2011 rig's full-state law is the 2022 record's (docs/design.md).
    import control

    E, inch = 2.068427e11, 0.0254  # Pa (30e6 psi), m

    def stage(w, t, length, j1, j2, b1, b2, ktg, q):
        ks = E * w * t**3 / (4 * length)
        a = np.array(
            [
                [0, 0, 1, 0],
                [0, 0, 0, 1],
                [0, ks / j1, -b1 / j1, b2 / j1],
                [0, -(j1 + j2) / j1 / j2 * ks, b1 / j1, -b2 * (j1 + j2) / j1 / j2],
            ]
        )
        b = np.array([[0.0], [0.0], [ktg / j1], [-ktg / j1]])
        return control.lqr(a, b, np.diag(q), 10.0, method="scipy")[0].ravel()

    m22, a22, b22 = 0.157, 44.5e-3, 22.4e-3  # kg, m, m: the end block
    k1 = stage(
        3.0 * inch, 0.050 * inch, 0.202, 100**2 * 6.28e-6 + 7.3616e-4, 0.18028257 - 1.578 * 0.079**2,
        4.0, 0.0, 0.75 * 0.119 * 100, [2500, 1, 1, 100],
    )  # fmt: skip
    k2 = stage(
        1.5 * inch, 0.035 * inch, 0.20185, 50**2 * 1.03e-6 + 4.4455e-4,
        m22 * (a22**2 + b22**2) / 12 + m22 * 0.202**2, 1.5, 0.085608, 0.75 * 0.0232 * 50, [2500, 1, 1, 50],
    )  # fmt: skip
    by_source = {r.source: r.meta["controller"] for r in records}
    lqr = by_source["flexarm/data/quanser-2dsfl-lqr-square-20s.csv"]
    psf = by_source["flexarm/data/quanser-2dsfl-psf-square-2011.csv"]
    # to the sidecars' 8 decimals (measured: within 4.6e-9 of the rounded values, against 5e-9 of
    # rounding; the Riccati solver's own differences across machines are ~1e-13)
    design = np.array([k1, k2])
    np.testing.assert_allclose(np.array([lqr["K1"], lqr["K2"]]), design, rtol=0, atol=1e-8)
    np.testing.assert_allclose(
        np.array([psf["K1"], psf["K2"]])[:, [0, 2]], design[:, [0, 2]], rtol=0, atol=1e-8
    )
    assert np.all(np.array([psf["K1"], psf["K2"]])[:, [1, 3]] == 0.0)


def test_the_gauge_rate_of_an_euler_lowpass_is_the_forward_difference_of_its_output():
    # s times the low-pass under s = fs (z - 1) is fs (z - 1) times the low-pass: exactly the
    # forward difference of the low-pass's output, for any input
    import scipy.signal

    from flexarm.hardware import Sensors

    s = Sensors(
        (0.0, 0.0),
        (0.0, 0.0),
        gauge_cutoff_hz=(2.0, 3.0),
        gauge_damping=0.9,
        discretisation="euler",
        gauge_rate="lowpass",
    )
    gb, ga = s.gauge_filter(2, 500.0)
    rb, ra, on = s.gauge_rate_filter(2, 500.0)
    assert on.all()
    u = np.random.default_rng(3).standard_normal(400)
    for i in range(2):
        y = scipy.signal.lfilter(gb[i], ga[i], u)
        dy = scipy.signal.lfilter(rb[i], ra[i], u)
        np.testing.assert_allclose(dy[:-1], np.diff(y) * 500.0, rtol=0, atol=1e-9 * np.abs(dy).max())
    # the second-order Euler low-pass has no direct path: an input reaches the output 2 samples on
    assert gb[0, 0] == gb[0, 1] == 0.0 and gb[0, 2] > 0


@pytest.mark.parametrize("which, bits", [(0, 16), (1, 14)], ids=["lqr-2022", "psf-2011"])
def test_quansers_gauge_filter_is_the_one_both_rigs_ran(records, which, bits):
    # Inverted through Quanser's gauge low-pass (2 Hz, zeta 0.9, forward Euler: its controller model), the
    # logged deflections give back the gauge's raw readings, whose steps are whole multiples of
    # the gauge ADC's quantum (20 V / 2^bits, through Quanser's calibration strain/V and the
    # strain-to-angle factor of the sidecar): a filter of a cut-off or damping 0.5 % away gives steps
    # off that grid (mean distance 0.14-0.20 quantum), Tustin's none at all (0.25, uniform)
    from flexarm.hardware import Sensors

    rec = records[which]
    sens = Sensors(gauge_cutoff_hz=(2.0, 2.0), gauge_damping=0.9, discretisation="euler")
    fs = rec.sample_rate
    strain_per_volt = (1.286e-4, 1.235e-4)  # Quanser's config_2dslf_sensors.m
    angle_per_strain = rec.meta["rig_parameters_recorded_with_the_run"][
        "strain_to_deflection_angle_rad_per_strain"
    ]

    def off_grid(s):
        gb, ga = s.gauge_filter(2, fs)
        out = []
        for j in range(2):
            y = rec.deflection_angle[rec.gauge_dead_samples()[j] + 100 :, j]
            # y[k+2] = b2 u[k] - a1 y[k+1] - a2 y[k] (b0 = b1 = 0): u from the outputs
            raw = (y[2:] + ga[j, 1] * y[1:-1] + ga[j, 2] * y[:-2]) / gb[j, 2]
            q = 20.0 / 2**bits * strain_per_volt[j] * angle_per_strain[j]
            st = np.diff(raw) / q
            out.append(float(np.mean(np.abs(st - np.round(st)))))
        return max(out)

    assert off_grid(sens) < 0.01  # measured 0.000-0.001
    for other in (
        replace(sens, gauge_cutoff_hz=(2.01, 2.01)),
        replace(sens, gauge_damping=0.91),
        replace(sens, discretisation="tustin"),
    ):
        assert off_grid(other) > 0.1


def test_unfiltered_gauges_invert_the_euler_low_pass_exactly():
    # scipy's lfilter through the Sensors' Euler low-pass (first and second order), then
    # validate.unfiltered_gauges: the input again, but for the d trailing samples (their outputs come
    # after the record); a Tustin low-pass, whose zeros sit at z = -1, is refused in one line
    import scipy.signal

    from flexarm.hardware import Sensors
    from flexarm.validate import unfiltered_gauges

    u = np.random.default_rng(3).standard_normal((400, 2))
    for zeta in (0.9, None):
        s = Sensors(gauge_cutoff_hz=(2.0, 7.0), gauge_damping=zeta, discretisation="euler")
        b, a = s.gauge_filter(2, 500.0)
        y = np.column_stack([scipy.signal.lfilter(b[j], a[j], u[:, j]) for j in range(2)])
        d = 2 if zeta else 1
        # from a filter not at rest (a record that starts mid-run): exact from the first sample
        y0 = np.column_stack(
            [
                scipy.signal.lfilter(b[j], a[j], u[:, j], zi=[0.3, -0.2 if d == 2 else 0.0])[0]
                for j in range(2)
            ]
        )
        for out in (y, y0):
            back = unfiltered_gauges(out, s, 500.0)
            assert np.all(np.isnan(back[-d:])) and not np.any(np.isnan(back[:-d]))
            np.testing.assert_allclose(back[:-d], u[:-d], rtol=0, atol=1e-9)
    plain = Sensors(discretisation="euler")  # no low-pass: the channels as they are
    np.testing.assert_array_equal(unfiltered_gauges(u, plain, 500.0), u)
    with pytest.raises(ConfigError, match=r"^sensors: gauge 1's low-pass \(tustin\) has zeros and no stable"):
        unfiltered_gauges(u, Sensors(gauge_cutoff_hz=(2.0, 2.0), gauge_damping=0.9), 500.0)


def test_both_rigs_link_2_rings_at_its_held_hub_mode_in_every_hold(records):
    # The raw gauge-2 readings (the logged channel inverted through Quanser's Euler low-pass) ring in
    # every hold (the references still, from 0.6 s after they settle) at link 2's first mode with the
    # hubs held, which the 2 Hz low-pass keeps an eighth of in the log: nearly the same frequency on
    # both rigs (the same strip and end block), measured 5.551 Hz (2022, median of 7 holds) and 5.425
    # Hz (2011, of 8); the 2011 rig within 5.37-5.57 Hz in each hold, the 2022 one within 5.21-5.71
    from flexarm.hardware import Sensors
    from flexarm.validate import hold_ringing, hold_windows, unfiltered_gauges

    chain = Sensors(gauge_cutoff_hz=(2.0, 2.0), gauge_damping=0.9, discretisation="euler")
    med = []
    for rec, n in zip(records, (7, 8)):
        raw = unfiltered_gauges(rec.deflection_angle, chain, rec.sample_rate)[:, 1]
        holds = hold_windows(rec.t, rec.reference, start=max(rec.gauge_zero_until_s(), default=0.0))
        assert len(holds) == n
        for w in holds:  # the references are still over each
            assert np.ptp(rec.reference[w], axis=0).max() == 0.0
        f = hold_ringing(raw, holds, rec.sample_rate)
        med.append(float(np.median(f)))
        # a ringing well inside the 4-7.5 Hz band in every hold, not the band's edge
        assert np.all((5.0 < f) & (f < 6.0)), f
        if n == 8:
            assert np.all((5.3 < f) & (f < 5.65)), f  # the 2011 rig's holds agree within 4 %
    assert 5.35 < min(med) and max(med) < 5.65 and abs(med[0] / med[1] - 1) < 0.03, med


def test_hold_ringing_gives_a_sines_frequency_and_size_and_rejects_what_is_outside_its_band():
    # a sine in the held-hub band: its frequency from the phase slope to 1e-4, its RMS A / sqrt(2)
    # through the forward-backward Butterworth to 0.2 % at the band's centre sqrt(4 x 7.5) Hz and
    # 1 % at 5 and 6.5 Hz (measured: 0.13 %, 0.05 %, 0.56 %); the locked-joint ringing at 2 Hz and
    # a link-1 mode at 10 Hz, as large, leave under 1 % of theirs in the band
    from flexarm.validate import hold_ringing, hold_ringing_rms

    fs, amp = 500.0, 0.01
    t = np.arange(5000) / fs
    hold = [slice(500, 4500)]
    for f, tol in ((np.sqrt(30.0), 2e-3), (5.0, 1e-2), (6.5, 1e-2)):
        x = amp * np.sin(2 * np.pi * f * t + 0.3)
        assert abs(hold_ringing(x, hold, fs)[0] / f - 1) < 1e-4
        assert abs(hold_ringing_rms(x, hold, fs)[0] / (amp / np.sqrt(2)) - 1) < tol
    for f in (2.0, 10.0):
        x = amp * np.sin(2 * np.pi * f * t)
        assert hold_ringing_rms(x, hold, fs)[0] < 0.01 * amp / np.sqrt(2)
    # what it cannot measure, refused in one line: two channels at once, a hold the trims eat
    with pytest.raises(ConfigError, match=r"^raw: shape \(5000, 2\): must be one gauge channel, \(K,\)$"):
        hold_ringing(np.column_stack([x, x]), hold, fs)
    with pytest.raises(ConfigError, match=r"^windows: the hold 500:600 leaves 0 samples after the 0.1 s"):
        hold_ringing_rms(x, [slice(500, 600)], fs)


def test_hold_spectrum_reads_a_sines_amplitude_at_its_frequency():
    # two holds of different lengths, a sine at 5.3 Hz on an offset (removed) of amplitude A in the
    # first and 3A in the second, and on a second channel 2A at 2 Hz in both: the Hann window's gain
    # undone, the padded spectrum's peak is the holds' RMS amplitude, sqrt((A^2 + 9 A^2) / 2) (not
    # their mean, 2A), and 2A, at 5.3 and 2 Hz, to the scalloping of the 8192-point padding
    # (measured 0.03 % and 0.13 %); the last hold ends on the inversion's unknown last samples (NaN),
    # filled from the last known one
    from flexarm.validate import hold_spectrum

    fs, amp = 500.0, 0.01
    t = np.arange(6000) / fs
    size = np.where(t < 6.0, amp, 3 * amp)
    raw = np.column_stack([0.3 + size * np.sin(2 * np.pi * 5.3 * t), 2 * amp * np.cos(2 * np.pi * 2.0 * t)])
    raw[-2:] = np.nan
    holds = [slice(200, 900), slice(4500, 6000)]
    f, a = hold_spectrum(raw, holds, fs)
    assert a.shape == (f.size, 2) and np.all(np.isfinite(a))
    for j, (f0, a0) in enumerate(((5.3, amp * np.sqrt(5.0)), (2.0, 2 * amp))):
        k = int(np.argmax(a[:, j]))
        assert abs(f[k] - f0) < 0.1 and abs(a[k, j] / a0 - 1) < 0.01, (f[k], a[k, j])
    _, one = hold_spectrum(raw[:, 0], holds, fs)  # one channel, (K,)
    np.testing.assert_allclose(one, a[:, 0], rtol=1e-12, atol=1e-15)
    assert np.isnan(raw[-1, 0])  # the caller's array untouched
    with pytest.raises(ConfigError, match=r"^windows: no hold window given"):
        hold_spectrum(raw, [], fs)


def test_validate_reports_link_2s_held_hub_ringing_of_rig_and_model(records):
    # compare's held_hub_ringing: the record's raw gauge 2 through the sidecar's low-pass, the
    # model's through the run's sensors, per hold. The model's equals the same estimate on its gauge
    # reading computed from q (scale times the gauge deflection angle: no inversion). Measured on the
    # identified presets: 2022 rig 5.55 / model 5.72 Hz, 2011 rig 5.43 / model 4.58 Hz (the 2011 rig's
    # model puts link 2's held-hub mode 16 % low), at 0.066 / 0.022 and 0.13 / 0.12 deg RMS (the
    # 2022 rig's model holds a third of the rig's ringing: docs/design.md, section 1)
    from flexarm import ArmModel
    from flexarm.identify import record_tag
    from flexarm.presets import RAW_GAUGE_NOISE, preset_hardware
    from flexarm.validate import compare, hold_ringing, hold_ringing_rms, hold_windows, replay, rig_sensors

    for rec in records:
        name = {"lqr": "quanser-2dsfl-identified", "psf": "quanser-2dsfl-identified-2011"}[record_tag(rec)]
        hw = preset_hardware(name)
        model = ArmModel(preset(name))
        res = replay(rec, model, drives=hw.drives, sensors=rig_sensors(rec).with_gauges_of(hw.sensors))
        hh = compare(rec, res)["held_hub_ringing"]
        assert hh["link"] == 2 and len(hh["measured_hz"]) == {"lqr": 7, "psf": 8}[record_tag(rec)]
        assert 5.35 < hh["median_measured_hz"] < 5.65
        rows, _ = model.output_matrix(("gauge_deflection_angle",))
        direct = res.q @ rows[1] * hw.sensors.gauge_scales(2)[1]
        holds = hold_windows(rec.t, rec.reference, start=max(rec.gauge_zero_until_s(), default=0.0))
        # through the band-pass, the 2 samples at the end the inversion cannot give (filled from their
        # neighbour) reach the last two holds, and on the 2011 record the bias removal's step at 0.2 s
        # (the reading less its window's mean, which q does not have) the first: up to 2e-4 relative
        # (measured); the others to 1e-6
        got, want = np.array(hh["simulated_hz"]), hold_ringing(direct, holds, 500.0)
        np.testing.assert_allclose(got[1:-2], want[1:-2], rtol=1e-6)
        np.testing.assert_allclose(got, want, rtol=1e-3)
        # its size the same way (deg RMS of the band-passed reading; the ends as above, 1.3e-4)
        rms = np.array(hh["simulated_rms_deg"])
        want_rms = np.degrees(hold_ringing_rms(direct, holds, 500.0))
        np.testing.assert_allclose(rms[1:-2], want_rms[1:-2], rtol=1e-5)
        np.testing.assert_allclose(rms, want_rms, rtol=1e-3)
        # the rig's is a ringing, not its gauge's noise: in every hold over 5 times the raw noise's
        # share of the band, sigma sqrt(3.5 Hz / 250 Hz) for white noise of RAW_GAUGE_NOISE
        # (measured: 17 times at the least on the 2022 rig, 40 on the 2011 one)
        noise = np.degrees(RAW_GAUGE_NOISE[record_tag(rec)][1]) * np.sqrt(3.5 / 250.0)
        assert np.min(hh["measured_rms_deg"]) > 5 * noise, (hh["measured_rms_deg"], noise)
        assert hh["record_gauge_chain"] == "sidecar"
    # a record whose sidecar names no gauge filter (an older sidecar): replayed on an identified
    # rig, the record's channel is inverted through the replay's own chain, the same as its
    # sidecar's here, so every number as above; replayed without a low-pass, no such metric
    bare = replace(records[0], meta={**records[0].meta, "controller": {**records[0].meta["controller"]}})
    bare.meta["controller"].pop("gauge_filter")
    hw = preset_hardware("quanser-2dsfl-identified")
    named, unnamed = (
        compare(r, replay(r, preset("quanser-2dsfl-identified"), drives=hw.drives, sensors=hw_s))[
            "held_hub_ringing"
        ]
        for r, hw_s in (
            (records[0], rig_sensors(records[0]).with_gauges_of(hw.sensors)),
            (bare, rig_sensors(bare).with_gauges_of(hw.sensors)),
        )
    )
    assert unnamed["record_gauge_chain"] == "replay" and named["record_gauge_chain"] == "sidecar"
    assert {k: v for k, v in unnamed.items() if k != "record_gauge_chain"} == {
        k: v for k, v in named.items() if k != "record_gauge_chain"
    }
    assert compare(bare, replay(bare, preset("quanser-2dsfl")))["held_hub_ringing"] is None
    early = replay(records[0], preset("quanser-2dsfl"), window=slice(0, 1500))
    assert compare(records[0], replace(early, success=False), slice(0, 1500))["held_hub_ringing"] is None


def test_the_identified_rigs_gauge_noise_is_the_raw_readings(records):
    # the identified presets put the gauge noise before the 2 Hz low-pass (the Bias Removal's input),
    # at the white-noise estimate of the raw readings (second differences over sqrt(6)): within 2 %
    # of the packaged numbers on each gauge of each record; the same estimate on the logged channels
    # (Quanser's nominal 6e-7 / 8e-7 rad) is 100-140 times smaller
    from flexarm.hardware import Sensors
    from flexarm.identify import record_tag
    from flexarm.presets import RAW_GAUGE_NOISE, preset_sensors
    from flexarm.validate import unfiltered_gauges

    chain = Sensors(gauge_cutoff_hz=(2.0, 2.0), gauge_damping=0.9, discretisation="euler")
    for rec in records:
        tag = record_tag(rec)
        name = {"lqr": "quanser-2dsfl-identified", "psf": "quanser-2dsfl-identified-2011"}[tag]
        assert preset_sensors(name).gauge_noise == RAW_GAUGE_NOISE[tag]
        live = slice(max(rec.gauge_dead_samples()) + 10, -5)
        raw = unfiltered_gauges(rec.deflection_angle, chain, rec.sample_rate)[live]
        est = np.std(np.diff(raw, 2, axis=0), axis=0) / np.sqrt(6)
        np.testing.assert_allclose(RAW_GAUGE_NOISE[tag], est, rtol=0.02)
        logged = np.std(np.diff(rec.deflection_angle[live], 2, axis=0), axis=0) / np.sqrt(6)
        assert np.all((80 < est / logged) & (est / logged < 160)), est / logged


def _copy(tmp_path, edit_csv=None, edit_json=None):
    rec = load_record()
    from importlib import resources

    text = (resources.files("flexarm") / "data" / "quanser-2dsfl-lqr-square-20s.csv").read_text()
    side = dict(rec.meta)
    if edit_csv:
        text = edit_csv(text)
    if edit_json:
        side = edit_json(side)
    p = tmp_path / "run.csv"
    p.write_text(text)
    p.with_suffix(".json").write_text(json.dumps(side))
    return p


def test_missing_column_is_one_line(tmp_path):
    p = _copy(tmp_path, edit_csv=lambda t: t.replace("im2_cmd_A", "im2_command", 1))
    with pytest.raises(ConfigError, match=r"missing column\(s\) im2_cmd_A; expected time_s") as exc:
        load_record(p)
    assert "\n" not in str(exc.value)


def test_sidecar_disagreeing_with_csv(tmp_path):
    p = _copy(tmp_path, edit_json=lambda s: {**s, "sample_rate_hz": 1000})
    with pytest.raises(ConfigError, match=r"sample_rate_hz = 1000.0 disagrees with the CSV's time steps"):
        load_record(p)


def test_missing_sidecar(tmp_path):
    p = _copy(tmp_path)
    p.with_suffix(".json").unlink()
    with pytest.raises(ConfigError, match=r"sidecar run.json is missing"):
        load_record(p)


def _first_3_s(text):
    return "\n".join(text.splitlines()[:1501]) + "\n"


def test_validate_says_which_rig_a_new_record_is_replayed_on(tmp_path, capsys):
    # a record that is not a packaged one, whose sidecar says nothing of its rig, goes on the default
    # (2022 LQR) rig's identification; the 2011 rig's is one option away, and the command says so
    # rather than choosing silently
    unsourced = {k: v for k, v in load_record().meta.items() if k != "source"}
    p = _copy(tmp_path, edit_csv=_first_3_s, edit_json=lambda _: unsourced)
    assert main(["validate", "--data", str(p), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert (
        f"{p}: not a packaged record, so replayed on quanser-2dsfl-identified (the default); "
        "another rig's identification: --preset quanser-2dsfl-identified-2011\n"
    ) in out
    argv = ["validate", "--data", str(p), "--preset", "quanser-2dsfl-identified"]
    assert main([*argv, "--out", str(tmp_path / "n")]) == 0
    assert "not a packaged record" not in capsys.readouterr().out  # asked for: nothing to say


def test_a_records_rig_from_its_sidecar(tmp_path, capsys):
    from flexarm.identify import record_rig

    lqr_source = load_record().meta["source"]
    repo = lqr_source["repository"].split(" (")[0]  # its remark, " (GitHub)", dropped
    assert record_rig(load_record(_copy(tmp_path))) == (  # the LQR record's source: the 2022 rig
        "quanser-2dsfl-identified",
        f"its sidecar's source is software/quanser_updated of {repo}, as "
        "flexarm/data/quanser-2dsfl-lqr-square-20s.csv's",
        False,
    )
    named = _copy(tmp_path, edit_json=lambda s: {**s, "rig": "quanser-2dsfl-identified-2011"})
    assert record_rig(load_record(named)) == ("quanser-2dsfl-identified-2011", "its sidecar's rig", False)
    listed = _copy(tmp_path, edit_json=lambda s: {**s, "rig": ["quanser-2dsfl-identified"]})
    with pytest.raises(
        ConfigError, match=r"run.csv: its sidecar's rig = \['quanser-2dsfl-identified'\]: must"
    ):
        record_rig(load_record(listed))
    bad = _copy(tmp_path, edit_json=lambda s: {**s, "rig": "my-rig"})
    with pytest.raises(
        ConfigError, match=r"run.csv: its sidecar's rig = 'my-rig': must be one of quanser-2dsfl-ide"
    ):
        record_rig(load_record(bad))
    unknown = _copy(
        tmp_path, edit_json=lambda s: {**s, "source": {**lqr_source, "path": "elsewhere/run.mat"}}
    )
    assert record_rig(load_record(unknown)) is None
    # the folder is the path's up to a remark in parentheses, spaces kept; a version folder inserted
    # (where the repository now keeps Quanser's 2011 runs) is still the PSF record's folder
    spaced = {**lqr_source, "path": "software/quanser_original/QUARC 2.1/Results/data_fsf_th11.mat (arrays)"}
    assert record_rig(load_record(_copy(tmp_path, edit_json=lambda s: {**s, "source": spaced}))) == (
        "quanser-2dsfl-identified-2011",
        f"its sidecar's source is software/quanser_original/QUARC 2.1/Results of {repo}, as "
        "flexarm/data/quanser-2dsfl-psf-square-2011.csv's",
        False,
    )
    for other in (
        "software/quanser_original/QUARC 2.1/run.mat",  # another last folder
        "software/quanser_updated/Results/run.mat",  # Results, but of the updated software
        "quanser_original/Results/run.mat",  # another first folder
        "software/Results/run.mat",  # a folder of the packaged path left out: not its folder
    ):
        moved = {**lqr_source, "path": other}
        copied = _copy(tmp_path, edit_json=lambda s, m=moved: {**s, "source": m})
        assert record_rig(load_record(copied)) is None
    # the repository as a GitHub address, the path with a remark: the same folder
    url = "https://github.com/" + lqr_source["repository"].split(" (")[0] + ".git"
    ok = {"repository": url, "path": "software/quanser_updated/other run.mat (arrays x)"}
    assert record_rig(load_record(_copy(tmp_path, edit_json=lambda s: {**s, "source": ok})))[0] == (
        "quanser-2dsfl-identified"
    )
    # a run from the folder of Quanser's 2011 runs (another of them than the packaged PSF run) is the
    # 2011 rig's: validate replays it there by default, and says why; asked for the other, it warns
    fsf = {**lqr_source, "path": "software/quanser_original/Results/data_fsf_run.mat"}
    p = _copy(tmp_path, edit_csv=_first_3_s, edit_json=lambda s: {**s, "source": fsf})
    assert main(["validate", "--data", str(p), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    why = (
        f"its sidecar's source is software/quanser_original/Results of {repo}, as "
        "flexarm/data/quanser-2dsfl-psf-square-2011.csv's"
    )
    assert f"{p}: replayed on quanser-2dsfl-identified-2011 ({why})\n" in out
    assert f"validation of {p}: quanser-2dsfl-identified-2011" in out
    argv = [
        "validate",
        "--data",
        str(p),
        "--preset",
        "quanser-2dsfl-identified",
        "--out",
        str(tmp_path / "n"),
    ]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert (
        f"{p}: replayed on quanser-2dsfl-identified, as asked; {why}, which makes it a record of "
        "quanser-2dsfl-identified-2011\n"
    ) in out
    assert f"validation of {p}: quanser-2dsfl-identified " in out


def test_validate_recomputes_the_packaged_judgement_only_on_the_records_it_was_fitted_on(
    records, monkeypatch
):
    import flexarm.identify
    from flexarm.cli.rig import _packaged_judgement
    from flexarm.presets import identified_values

    ident = identified_values()

    calls = []  # the replays themselves are tested in tests/test_identify.py; here, which records

    def judged_matrices(arm, recs, values, alone):
        calls.append([r.source for r in recs])
        return {"a": {"goals": {}}, "b": {"goals": {}}}, {"c": {"goals": {}}}

    monkeypatch.setattr(flexarm.identify, "judged_matrices", judged_matrices)
    assert [len(rows) for _, rows in _packaged_judgement(list(records)[::-1], ident)] == [2, 1]
    assert calls[-1] == [r.source for r in records]  # in the packaged order, whatever the given one
    assert _packaged_judgement([records[0]], ident) == []  # one of its two records: not its judgement
    # the same data elsewhere under the same names is its records; renamed, or with other data, not
    assert len(_packaged_judgement([replace(r, source=f"elsewhere/{r.source}") for r in records], ident)) == 2
    renamed = [replace(r, source=f"elsewhere/copy-of-{r.source.split('/')[-1]}") for r in records]
    assert _packaged_judgement(renamed, ident) == []
    other = replace(records[1], hub_angle=records[1].hub_angle + 1e-6)
    assert _packaged_judgement([records[0], other], ident) == []
    assert len(calls) == 2


def test_record_too_short_for_the_window():
    with pytest.raises(ConfigError, match=r"window \[0, 30\) s: the record .* is only 19.998 s long"):
        load_record().window(0, 30)


@pytest.mark.slow
def test_validate_command_writes_summary(tmp_path, capsys):
    assert main(["validate", "--preset", "quanser-2dsfl", "--out", str(tmp_path)]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert (tmp_path / "validation.png").stat().st_size > 10_000
    assert len(s["hub_angle_rmse_deg"]) == 2 and all(np.isfinite(s["hub_angle_rmse_deg"]))
    out = capsys.readouterr().out
    assert "hub angle RMSE" in out and "NOT met" in out  # the plain preset misses goals
    # both packaged records, each with its overlay and residual spectra, in one report
    assert sorted(s["records"]) == [
        "flexarm/data/quanser-2dsfl-lqr-square-20s.csv",
        "flexarm/data/quanser-2dsfl-psf-square-2011.csv",
    ]
    for stem in ("quanser-2dsfl-lqr-square-20s", "quanser-2dsfl-psf-square-2011"):
        assert (tmp_path / f"spectra-{stem}.png").stat().st_size > 10_000
        assert (tmp_path / f"validation-{stem}.png").stat().st_size > 10_000
        assert (tmp_path / f"holds-{stem}.png").stat().st_size > 10_000  # the raw gauges in the holds
    goals_md = (tmp_path / "goals.md").read_text()
    assert goals_md.count("(whole record)") == 2
    html = (tmp_path / "report.html").read_text()
    assert "Goals" in html and html.count("data:image/png") == 6
    # the free ringing edge by edge, rig and model (the goal judges the medians)
    assert "Free ringing after each edge" in html
    cells = r"<tr><td>quanser-2dsfl-psf-square-2011\.csv</td><td>([\d.]+)</td><td>[^<]*</td><td>2</td>"
    table = {e: (rig, sim) for e, rig, sim in re.findall(cells + r"<td>([^<]*)</td><td>([^<]*)</td>", html)}
    psf = s["records"]["flexarm/data/quanser-2dsfl-psf-square-2011.csv"]["ringing"]["link2"]
    assert len(table) == len({x["edge_s"] for x in psf["measured"] + psf["simulated"]}) > 0
    for col, kind in enumerate(("measured", "simulated")):  # each fit in its edge's row
        for x in psf[kind]:
            assert table[f"{x['edge_s']:.2f}"][col] == f"{x['frequency_hz']:.4g}"
    # the held-hub line gives each median with the span of the holds' own estimates, where a weak
    # band shows as a wide one
    for rec in s["records"].values():
        hh = rec["held_hub_ringing"]
        for kind in ("measured", "simulated"):
            f = hh[f"{kind}_hz"]
            assert f"{kind} {hh[f'median_{kind}_hz']:.3g} Hz (holds {min(f):.2f}-{max(f):.2f}) at" in out
    assert preset("quanser-2dsfl").n_links == 2


@pytest.mark.slow
def test_validate_identified_preset_uses_its_drives(tmp_path, capsys):
    from html import escape as html_escape

    from flexarm.presets import identified_drives, preset_drives

    assert preset_drives("quanser-2dsfl-identified") == identified_drives()
    # the default: each packaged record on its own rig's identification
    assert main(["validate", "--out", str(tmp_path / "id")]) == 0
    out = capsys.readouterr().out
    assert "quanser-2dsfl-lqr-square-20s.csv: quanser-2dsfl-identified (" in out
    assert "quanser-2dsfl-psf-square-2011.csv: quanser-2dsfl-identified-2011 (" in out
    assert out.count("reads exactly 0 for the first") == 2  # the 2011 record's gauges 1 and 2
    assert "gauge 1 reads exactly 0 for the first 1.004 s (not live yet)" in out
    records = json.loads((tmp_path / "id" / "summary.json").read_text())["records"]
    assert {k.split("/")[-1]: r["arm"] for k, r in records.items()} == {  # as the figures' titles say
        "quanser-2dsfl-lqr-square-20s.csv": "quanser-2dsfl-identified",
        "quanser-2dsfl-psf-square-2011.csv": "quanser-2dsfl-identified-2011",
    }
    # the parameter table: each rig's values, the payload fitted on the 2011 rig, held on the 2022 one
    html = (tmp_path / "id" / "report.html").read_text()
    assert html.count("payload_mass") == 2 and "held 0.157" in html
    # the packaged identification's judgement on what it did not fit, recomputed (its numbers are
    # the packaged file's: tests/test_identify.py), printed and in the report and summary.json
    judged = json.loads((tmp_path / "id" / "summary.json").read_text())["judged"]
    assert [len(rows) for rows in judged.values()] == [4, 2]
    for title, rows in judged.items():
        assert f"{title} (link 1 / link 2):" in out
        assert f"<h2>{html_escape(title[:1].upper() + title[1:])}</h2>" in html
        assert all(f"| {row} |" in out for row in rows)
    assert main(["validate", "--preset", "quanser-2dsfl", "--out", str(tmp_path / "plain")]) == 0
    ident = json.loads((tmp_path / "id" / "summary.json").read_text())
    plain = json.loads((tmp_path / "plain" / "summary.json").read_text())
    assert all(a < b for a, b in zip(ident["current_rmse_A"], plain["current_rmse_A"]))
    assert "judged" not in plain  # the plain preset is not the identification


@pytest.mark.parametrize(
    "edit,match",
    [
        (
            lambda s: {**s, "controller": [1, 2]},
            r"controller = \[1, 2\]: must be a JSON object with K1 and K2$",
        ),
        (
            lambda s: {**s, "sample_rate_hz": 0},
            r"sample_rate_hz = 0: must be a number > 0 and <= 1e\+06 \(Hz\)$",
        ),
        (lambda s: {**s, "sample_rate_hz": "fast"}, r"sample_rate_hz = 'fast': must be a number > 0"),
        (lambda s: {**s, "sample_rate_hz": True}, r"sample_rate_hz = True: must be a number > 0"),
        (
            lambda s: {**s, "controller": {**s["controller"], "K1": ["a", "b", "c", "d"]}},
            r"controller.K1 = \['a', 'b', 'c', 'd'\]: must be 4 finite gains",
        ),
        (
            lambda s: {**s, "controller": {**s["controller"], "current_limit_A": -1}},
            r"controller.current_limit_A = -1: must be a number > 0 \(A\), or one per joint$",
        ),
        (
            lambda s: {**s, "controller": {**s["controller"], "velocity_filter": {"cutoff_hz": 300.0}}},
            r"controller.velocity_filter.cutoff_hz = 300.0: must be below half the sample rate \(250 Hz\)$",
        ),
        (
            lambda s: {
                **s,
                "controller": {**s["controller"], "gauge_filter": {"cutoff_hz": 2.0, "damping": None}},
            },
            r"controller.gauge_filter.damping = None: must be a finite number > 0 \(-\)$",
        ),
        (
            lambda s: {
                **s,
                "controller": {
                    **s["controller"],
                    "gauge_filter": {"cutoff_hz": 2.0, "damping": 0.9, "discretisation": "backward Euler"},
                },
            },
            r"controller.gauge_filter.discretisation = 'backward Euler': must be a text that begins with "
            r"'tustin' or 'forward euler'$",
        ),
        (
            lambda s: {**s, "rig_parameters_recorded_with_the_run": {"Ktg_N_m_per_A": [8.9]}},
            r"rig_parameters_recorded_with_the_run.Ktg_N_m_per_A = \[8.9\]: "
            r"must be 2 finite numbers > 0 \(N m/A\), one per joint$",
        ),
        (lambda s: [s], r"the file = \[\{.*: must be a JSON object$"),
    ],
)
def test_sidecar_checked_all_the_way_down(tmp_path, edit, match):
    p = _copy(tmp_path, edit_json=edit)
    with pytest.raises(ConfigError, match=rf"^{p.with_suffix('.json')}: {match}") as exc:
        load_record(p)
    assert "\n" not in str(exc.value)


def test_sidecar_nan_and_bad_bytes(tmp_path):
    p = _copy(tmp_path)
    p.with_suffix(".json").write_text('{"sample_rate_hz": NaN, "controller": {}}')
    with pytest.raises(ConfigError, match=r"invalid JSON: NaN is not a JSON number"):
        load_record(p)
    p.with_suffix(".json").write_bytes(b'{"a": "\xe9"}')
    with pytest.raises(ConfigError, match=r"run.json: not UTF-8 text: byte 0xe9 at offset 7 \(line 1\)"):
        load_record(p)


@pytest.mark.parametrize(
    "edit,match",
    [
        (lambda t: t.splitlines()[0] + "\n", r"0 data rows; a record needs at least 10$"),
        (lambda t: "\n".join(t.splitlines()[:5]) + "\n", r"4 data rows; a record needs at least 10$"),
        (lambda t: t.replace("\n0.004,", "\n0.004,x", 1), r"line 4: theta11_ref_deg = 'x-25': not a number$"),
        (lambda t: t.replace("\n0.004,", "\n0.004,1,", 1), r"line 4: 12 cells; the header has 11 columns$"),
        (
            lambda t: t.replace("\n0.004,-25,", "\n0.004,nan,", 1),
            r"line 4: theta11_ref_deg = nan: must be a finite",
        ),
        (
            lambda t: t.replace("\n0.004,-25,", "\n0.004,1e300,", 1),
            r"line 4: theta11_ref_deg = 1e\+300: a recorded",
        ),
        (
            lambda t: t.replace("\n0.004,", "\n0.001,", 1),
            r"line 4: time_s = 0.001 is not after the previous 0.002",
        ),
        (lambda t: "\x00\xff garbage", r"missing column\(s\) time_s"),
    ],
)
def test_bad_rows_are_refused_with_their_line(tmp_path, edit, match):
    p = _copy(tmp_path, edit_csv=edit)
    with pytest.raises(ConfigError, match=match) as exc:
        load_record(p)
    assert str(exc.value).startswith(str(p)) and "\n" not in str(exc.value)


def test_binary_csv_and_a_directory_are_one_line(tmp_path, capsys):
    p = _copy(tmp_path)
    p.write_bytes(bytes(range(256)))
    with pytest.raises(ConfigError, match=r"run.csv: not UTF-8 text: byte 0x80 at offset 128 \(line 2\)"):
        load_record(p)
    with pytest.raises(ConfigError, match="is a directory; give a file"):
        read_text(tmp_path)
    # the command refuses the folder before reading it, in one line naming the option
    assert main(["validate", "--data", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err == f"flexarm validate: error: --data {tmp_path}: a folder, not a rig record " + (
        "(FILE.csv with its .json sidecar)\n"
    )


def test_nan_rows_are_refused_not_written_into_the_summary(tmp_path, capsys):
    def nan_rows(text):
        lines = text.splitlines()
        for i in range(100, 110):
            cells = lines[i].split(",")
            cells[3] = "NaN"
            lines[i] = ",".join(cells)
        return "\n".join(lines) + "\n"

    p = _copy(tmp_path, edit_csv=nan_rows)
    assert main(["validate", "--data", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"flexarm validate: error: {p}: line 101: theta12_deg = nan: must be a finite number "
        "(10 row(s) hold NaN or inf)\n"
    )
    assert not (tmp_path / "o" / "summary.json").exists()


def test_the_2011_rigs_cable_gives_the_static_bend_of_its_held_out_holds():
    # In every hold with link 1 at +25 deg, the PSF record's gauge 1 reads a static bend (-0.13 to
    # -0.17 deg over the hold's last second); nothing else in the model bends a link at rest. The
    # identified cable (fitted on the first half) must give the second half's two such holds the
    # rig's sign and at most half the error of the same rig without it (measured: rig -0.169 /
    # -0.128 deg, with the cable -0.155 / -0.062, without it -0.030 / +0.075; on the fit before the
    # chain, -0.147 / -0.060 and -0.024 / +0.072).
    from dataclasses import replace

    from flexarm import ArmModel, preset
    from flexarm.identify import apply, packaged_records, record_tag
    from flexarm.measurement import MeasurementLayout
    from flexarm.presets import identified_values
    from flexarm.validate import replay

    (rec,) = [r for r in packaged_records() if record_tag(r) == "psf"]
    arm, drives, sensors = apply(preset("quanser-2dsfl"), rec, identified_values()["values"])
    assert arm.hubs[1].cable_stiffness > 0  # a spring (its preload's sign is the fit's: 0 at some angle)
    assert replace(arm, name="quanser-2dsfl-identified-2011") == preset("quanser-2dsfl-identified-2011")
    bare = replace(arm, hubs=(arm.hubs[0], replace(arm.hubs[1], cable_stiffness=0.0, cable_preload=0.0)))
    gauge1 = MeasurementLayout(2).deflection[0]
    fs = rec.sample_rate
    ends = [17.5, 19.64]  # s: the +25 deg holds after the fit window (0-9.82 s)
    assert all(abs(np.degrees(rec.reference[int(e * fs) - 2, 0]) - 25.0) < 1e-9 for e in ends)
    runs = {
        k: replay(rec, ArmModel(a), drives=drives, sensors=sensors)
        for k, a in (("cable", arm), ("bare", bare))
    }
    for e in ends:
        w = slice(int((e - 1.0) * fs), int(e * fs) - 1)
        rig = np.degrees(rec.deflection_angle[w, 0].mean())
        assert -0.18 < rig < -0.12  # measured -0.169 and -0.128
        with_cable = np.degrees(runs["cable"].measurement[w, gauge1].mean())
        without = np.degrees(runs["bare"].measurement[w, gauge1].mean())
        assert with_cable < 0 and abs(with_cable - rig) < 0.5 * abs(without - rig), (
            e,
            rig,
            with_cable,
            without,
        )


def test_a_record_whose_gauges_were_not_live_yet_is_replayed_and_judged_on_the_live_samples():
    # Quanser's 2011 PSF record reads exactly 0 on gauge 1 for its first 502 samples (1.004 s) while
    # link 1 swings through its first move (the model's gauge 1 reads up to 1.6 deg there), and on
    # gauge 2 for 102; a live gauge is never exactly 0 again in either record. The replay's gauges
    # read 0 on the same samples, and the deflection RMSE is taken over the live ones only.
    from flexarm.identify import packaged_records, record_tag
    from flexarm.measurement import MeasurementLayout
    from flexarm.presets import preset_drives, preset_sensors
    from flexarm.validate import compare, replay

    recs = {record_tag(r): r for r in packaged_records()}
    assert recs["lqr"].gauge_dead_samples() == (0, 0)
    psf = recs["psf"]
    assert psf.gauge_dead_samples() == (502, 102)
    assert psf.gauge_zero_until_s() == (1.004, 0.204)
    assert psf.gauge_zero_until_s(slice(200, 700)) == (0.604, 0.0)  # from the window's start
    for j, d in enumerate(psf.gauge_dead_samples()):
        assert np.count_nonzero(psf.deflection_angle[:, j] == 0.0) == d  # nowhere else
    name = "quanser-2dsfl-identified-2011"
    res = replay(psf, preset(name), drives=preset_drives(name), sensors=preset_sensors(name))
    alpha = res.measurement[:, MeasurementLayout(2).deflection]
    for j, d in enumerate(psf.gauge_dead_samples()):
        assert np.all(alpha[:d, j] == 0.0) and np.all(alpha[d:, j] != 0.0)
    # the rig's bias windows at the low-pass's input (Quanser's 1 s and 0.2 s): its Euler low-pass
    # reads 0 for the 2 samples more that make the record's 502 / 102
    assert res.config["sensors"]["gauge_zero_until_s"] == (1.0, 0.2)
    m = compare(psf, res)
    for j, d in enumerate(psf.gauge_dead_samples()):
        live = np.sqrt(np.mean((alpha[d:, j] - psf.deflection_angle[d:, j]) ** 2))
        assert m["deflection_angle_rmse_deg"][j] == pytest.approx(np.degrees(live), rel=1e-12)
    assert m["gauge_not_live_s"] == [1.004, 0.204]
    # the LQR record's gauges are live from its first sample: its replay has no such element
    lqr = recs["lqr"]
    a = replay(lqr, preset("quanser-2dsfl"), window=slice(0, 300))
    assert a.config["sensors"]["gauge_zero_until_s"] == ()


def test_a_window_inside_a_records_dead_gauge_run_and_a_gauge_dead_throughout():
    import dataclasses

    from flexarm.identify import packaged_records, record_tag
    from flexarm.validate import compare, replay, rig_sensors

    recs = {record_tag(r): r for r in packaged_records()}
    psf, lqr = recs["psf"], recs["lqr"]
    plant = preset("quanser-2dsfl")
    # a window that starts inside gauge 1's dead run: the rest of the run, from the window's start
    w = slice(200, 700)
    assert psf.gauge_dead_in(w) == (302, 0) and psf.gauge_zero_until_s(w) == (0.604, 0.0)
    m = compare(psf, replay(psf, plant, window=w), w)
    assert m["gauge_not_live_s"] == [0.604, 0.0] and all(np.isfinite(m["deflection_angle_rmse_deg"]))
    # one that ends inside it: dead throughout, clamped to the window, and no RMSE for that gauge
    w = slice(200, 400)
    assert psf.gauge_dead_in(w) == (200, 0) and psf.gauge_zero_until_s(w) == (0.4, 0.0)
    m = compare(psf, replay(psf, plant, window=w), w)
    assert np.isnan(m["deflection_angle_rmse_deg"][0]) and np.isfinite(m["deflection_angle_rmse_deg"][1])
    # a record whose gauge 2 reads 0 throughout
    dead2 = dataclasses.replace(lqr, deflection_angle=lqr.deflection_angle * [1.0, 0.0])
    assert dead2.gauge_dead_samples() == (0, lqr.t.size)
    w = slice(0, 400)
    m = compare(dead2, replay(dead2, plant, window=w), w)
    assert np.isnan(m["deflection_angle_rmse_deg"][1]) and np.isfinite(m["deflection_angle_rmse_deg"][0])
    # sensors that set the field keep it: (0, 0) replays the record's zeros against live gauges
    live = dataclasses.replace(rig_sensors(psf), gauge_zero_until_s=(0.0, 0.0))
    res = replay(psf, plant, sensors=live, window=slice(0, 300))
    assert res.config["sensors"]["gauge_zero_until_s"] == (0.0, 0.0)
    assert np.count_nonzero(res.measurement[:, 1] == 0.0) < 5


def test_a_sidecars_velocity_filter_discretisation_is_read_or_refused(tmp_path):
    from flexarm.validate import rig_sensors

    def with_disc(text):
        return lambda s: {
            **s,
            "controller": {
                **s["controller"],
                "velocity_filter": {**s["controller"]["velocity_filter"], "discretisation": text},
            },
        }

    euler = load_record(_copy(tmp_path, edit_json=with_disc("forward Euler at the sample rate (ode1)")))
    assert rig_sensors(euler).discretisation == "euler"
    assert rig_sensors(load_record()).discretisation == "euler"  # the packaged sidecar, corrected
    tustin = load_record(_copy(tmp_path, edit_json=with_disc("tustin at the sample rate")))
    assert rig_sensors(tustin).discretisation == "tustin"
    # refused on load, before any replay, in one line (as the gauge filter's)
    for bad in ("backward Euler", 3):
        with pytest.raises(
            ConfigError,
            match=rf"controller.velocity_filter.discretisation = {bad!r}: must be a text that begins with "
            r"'tustin' or 'forward euler'$",
        ):
            load_record(_copy(tmp_path, edit_json=with_disc(bad)))


def test_the_held_out_halves_continued_from_the_records_start(records):
    # judge_continued replays from the record's start and judges the window cut from it
    # (SimulationResult.samples): the same metrics as compare on the window of that replay by hand
    from flexarm import preset
    from flexarm.identify import judge_continued, record_tag, simulate_record
    from flexarm.presets import identified_values, rig_values
    from flexarm.validate import compare

    rec = records[1]
    values = rig_values(identified_values()["values"], record_tag(rec))
    w = rec.window(rec.duration / 2, rec.duration)
    got = judge_continued(preset("quanser-2dsfl"), rec, values, (rec.duration / 2, rec.duration))
    full = simulate_record(preset("quanser-2dsfl"), rec, values, slice(0, w.stop), quantise=True)
    part = full.samples(w)
    assert part.t[0] == 0.0 and part.t.size == w.stop - w.start
    np.testing.assert_array_equal(part.measurement, full.measurement[w])
    np.testing.assert_array_equal(part.current_command, full.current_command[w])
    assert got["metrics"]["hub_angle_rmse_deg"] == compare(rec, part, w)["hub_angle_rmse_deg"]
    # a run that ended before the window gives an empty cut, not an error
    assert full.samples(slice(w.stop + 10, w.stop + 20)).t.size == 0
    with pytest.raises(ConfigError, match="give a slice of step 1"):
        full.samples(slice(0, 10, 2))


def test_the_2022_rigs_hub_2_draws_a_mean_hold_current_a_constant_joint_preload_gives(records):
    # The 2022 LQR rig's hub 2 draws +0.038 A on average over its first four holds, two
    # mirror-image pairs ((-25, -10) / (+25, +10) and (+25, -10) / (-25, +10) deg), where a
    # mirror-symmetric rig would average 0; the packaged model averages 0.000 A. A constant torque on
    # joint 2 of minus that current times the identified Ktg (Hub.joint_preload, -0.020 N m), the
    # rest unchanged, gives every hold's current to 0.01 A (measured 0.006 A at worst) and cuts joint
    # 2's current RMSE over the whole record from 0.039 to 0.022 A (measured), its hub RMSE
    # unchanged to 0.01 deg (0.257 -> 0.250). Not in the packaged fit (docs/design.md, section 1).
    from flexarm import ArmModel
    from flexarm.presets import preset_hardware
    from flexarm.validate import compare, hold_windows, replay, rig_sensors

    rec = records[0]
    hw = preset_hardware("quanser-2dsfl-identified")
    sensors = rig_sensors(rec).with_gauges_of(hw.sensors)
    holds = hold_windows(rec.t, rec.reference)[:4]
    rig = np.array([rec.current_command[w, 1].mean() for w in holds])
    assert sorted(np.round(np.degrees([rec.reference[w.start] for w in holds])).tolist()) == [
        [-25.0, -10.0],
        [-25.0, 10.0],
        [25.0, -10.0],
        [25.0, 10.0],
    ]
    assert 0.03 < rig.mean() < 0.045
    arm = preset("quanser-2dsfl-identified")
    tau = -rig.mean() * hw.drives[1].ktg
    runs = {}
    for tj in (0.0, tau):
        model = ArmModel(replace(arm, hubs=(arm.hubs[0], replace(arm.hubs[1], joint_preload=tj))))
        res = replay(rec, model, drives=hw.drives, sensors=sensors)
        runs[tj] = (np.array([res.current_command[w, 1].mean() for w in holds]), compare(rec, res))
    assert abs(runs[0.0][0].mean()) < 0.01
    np.testing.assert_allclose(runs[tau][0], rig, atol=0.01)
    assert runs[tau][1]["current_rmse_A"][1] < 0.6 * runs[0.0][1]["current_rmse_A"][1]
    np.testing.assert_allclose(
        runs[tau][1]["hub_angle_rmse_deg"], runs[0.0][1]["hub_angle_rmse_deg"], atol=0.01
    )
