"""Identification: bounds with sources, recovery of known parameters from a synthetic record, the
free-ringing metric on a known damped sinusoid, the goals computed as stated, per-mode damping."""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from flexarm import ArmModel, preset
from flexarm.errors import ConfigError
from flexarm.identify import (
    FIXED,
    HELD,
    PACKAGED_RECORDS,
    PARAMETERS,
    apply,
    bound_table,
    bounds_reached,
    expanded,
    held_values,
    identify,
    packaged_records,
    record_tag,
    simulate_record,
)
from flexarm.measurement import MeasurementLayout
from flexarm.params import arm_from_dict
from flexarm.presets import IDENTIFIED_RIGS, identified_values, preset_hardware, rig_values
from flexarm.rig import RigRecord, load_record
from flexarm.validate import (
    GOALS,
    free_ringing,
    goal_matrix_csv,
    goal_matrix_markdown,
    goals,
    ringing,
    ringing_rows,
)

SOURCES = ("catalogue", "CAD", "Quanser's file", "physical")


def test_every_bound_has_a_source():
    rows = bound_table(["lqr", "psf"])
    assert len(rows) == len(PARAMETERS) + len(FIXED) + len(HELD)
    for r in rows:
        assert any(s in r["source"] for s in SOURCES) or r["bound"].startswith(("fixed", "held")), r
        assert r["source"].strip(), r
    for p in PARAMETERS:
        assert p.lower < p.upper and p.lower <= p.initial <= p.upper, p.name
        assert any(s in p.source for s in SOURCES), p.name


def test_the_packaged_fit_carries_the_bound_table_of_the_code():
    # the packaged file's provenance: every bound, its unit and its source as identify.py states them
    assert identified_values()["bounds"] == bound_table(["lqr", "psf"])


def test_per_record_names_expand_once_per_record():
    names = [n for n, _ in expanded(["lqr", "psf"])]
    per = [p for p in PARAMETERS if p.per_record]
    assert len(names) == len(PARAMETERS) + len(per) - len(HELD)  # a held value is not fitted
    assert "payload_mass@psf" in names and "payload_mass@lqr" not in names
    assert "hub2_housing_inertia@lqr" in names and "hub2_housing_inertia@psf" in names
    assert "link1_first_mode_damping" in names and "link1_first_mode_damping@lqr" not in names
    assert "gauge1_scale@lqr" in names and "gauge1_scale" not in names  # each rig its own gauges


def test_packaged_records_are_two_rigs_with_their_tags():
    recs = packaged_records()
    assert [record_tag(r) for r in recs] == ["lqr", "psf"]
    assert all(r.sample_rate == 500.0 and r.duration > 19.0 for r in recs)


def _synthetic(truth: dict[str, float], seconds: float) -> RigRecord:
    """A record made by flexarm itself: the LQR record's controller and references, the plant with
    ``truth`` applied, the simulated measurements as the 'measured' channels."""
    rec = load_record()
    win = rec.window(0.0, seconds)
    src = replace(rec, source="synthetic.csv")
    sim = simulate_record(preset("quanser-2dsfl"), src, truth, win)
    lay = MeasurementLayout(2)
    return RigRecord(
        t=sim.t,
        reference=rec.reference[win],
        hub_angle=np.ascontiguousarray(sim.measurement[:, lay.hub_angle]),
        deflection_angle=np.ascontiguousarray(sim.measurement[:, lay.deflection]),
        current_command=sim.current_command,
        current=sim.current,
        sample_rate=rec.sample_rate,
        meta=rec.meta,
        source="synthetic.csv",
    )


def test_identification_recovers_the_parameters_of_a_synthetic_record():
    # the oracle: a record flexarm made with known housing inertia, first-mode damping, torque ratio and
    # gauge scale; fitted from other start values, the fit must land on them. (Hub viscous friction is
    # left at its value: with the torque ratio it is nearly one direction in such a record, the
    # correlation the real fit reports.)
    truth = {
        "hub2_housing_inertia@synthetic": 0.05,
        "link1_first_mode_damping": 0.03,
        "joint1_torque_scale@synthetic": 0.7,
        "gauge2_scale@synthetic": 1.2,
    }
    synth = _synthetic(truth, 6.0)
    start = {
        "hub2_housing_inertia@synthetic": 0.03,
        "link1_first_mode_damping": 0.015,
        "joint1_torque_scale@synthetic": 0.6,
        "gauge2_scale@synthetic": 1.0,
    }
    res = identify(
        preset("quanser-2dsfl"),
        [synth],
        [(0.0, synth.duration)],
        names=list(truth),
        start=start,
        starts=0,
        local_starts=0,
        max_nfev=25,
        workers=1,
        bootstrap=3,
        bootstrap_nfev=1,
        progress=False,
    )
    width = {n: p.upper - p.lower for n, p in expanded(["synthetic"])}
    for name, v in truth.items():
        assert abs(res.values[name] - v) < 0.01 * width[name], (name, res.values[name], v)
    assert res.cost < 1e-3
    assert res.singular_values.size == len(truth) and np.all(res.singular_values > 0)
    # three bootstrap refits, started at the optimum of a noise-free record: they stay near it
    assert res.provenance["bootstrap_refits"] == 3
    for name in truth:
        assert 0 <= res.sigma[name] < 0.01 * width[name]


def test_a_passed_deadline_stops_the_fit_at_its_best_point_and_says_so():
    # the time budget: with the deadline already past, no least-squares step is taken, the result is
    # the best point evaluated (the start, the only one), and the provenance says where it stopped
    import time

    truth = {"link1_first_mode_damping": 0.03}
    synth = _synthetic(truth, 1.0)
    res = identify(
        preset("quanser-2dsfl"),
        [synth],
        [(0.0, synth.duration)],
        names=list(truth),
        start={"link1_first_mode_damping": 0.015},
        starts=0,
        local_starts=0,
        workers=1,
        bootstrap=2,
        deadline=time.monotonic(),
        progress=False,
    )
    prov = res.provenance
    assert res.values == {"link1_first_mode_damping": 0.015}
    assert prov["stopped_by_deadline"] == ["fit", "bootstrap"] and not prov["converged"]
    assert prov["bootstrap_refits"] == 0 and math.isnan(res.sigma["link1_first_mode_damping"])
    assert res.singular_values.size == 1 and res.singular_values[0] > 0  # the Jacobian at the point


def test_restarts_go_on_from_the_best_point_and_the_cheapest_point_wins():
    # the oracle: a noise-free synthetic record and its known damping. A local fit cut short (two
    # evaluations) stops well short of it; two restarts, each from the best point so far nudged by
    # 3 % of the bound's width, go on to it, and the result is the cheapest point evaluated. The
    # nudge moves each restart's start in proportion to restart_scale
    truth = {"link1_first_mode_damping": 0.03}
    synth = _synthetic(truth, 1.0)
    kw = dict(
        names=list(truth),
        start={"link1_first_mode_damping": 0.015},
        starts=0,
        local_starts=0,
        max_nfev=2,
        workers=1,
        bootstrap=0,
        progress=False,
    )
    arm = preset("quanser-2dsfl")
    once = identify(arm, [synth], [(0.0, synth.duration)], **kw)
    again = identify(arm, [synth], [(0.0, synth.duration)], restarts=2, **kw)
    width = {n: p.upper - p.lower for n, p in expanded(["synthetic"])}["link1_first_mode_damping"]
    prov = again.provenance
    assert once.provenance["restarts"] == [] and len(prov["restarts"]) == 2
    local = prov["local_fit"]["cost"]
    assert local == once.cost and prov["local_fit"]["nfev"] == once.provenance["nfev"]  # the same first fit
    assert again.cost == min(local, *(r["cost"] for r in prov["restarts"]))
    assert abs(prov["restarts"][0]["start_cost"] - local) > 1e-3 * local
    tiny = identify(arm, [synth], [(0.0, synth.duration)], restarts=1, restart_scale=1e-9, **kw)
    assert tiny.provenance["restarts"][0]["start_cost"] == pytest.approx(local, rel=1e-6)
    assert abs(once.values["link1_first_mode_damping"] - 0.03) > 0.05 * width
    assert abs(again.values["link1_first_mode_damping"] - 0.03) < 0.01 * width


@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        ({"restarts": -1}, r"^restarts -1: must be a whole number >= 0 \(0: none\)$"),
        ({"restarts": 1.5}, r"^restarts 1.5: must be a whole number >= 0"),
        ({"restart_scale": float("nan")}, r"^restart_scale nan: must be in \(0, 1\]"),
        ({"restart_scale": 0.0}, r"^restart_scale 0.0: must be in \(0, 1\]"),
    ],
)
def test_bad_restarts_are_refused_in_one_line_before_any_replay(kw, msg):
    with pytest.raises(ConfigError, match=msg):
        identify(preset("quanser-2dsfl"), packaged_records(), workers=1, progress=False, **kw)


def test_the_spectral_residuals_see_amplitude_and_frequency_but_not_phase():
    from flexarm.identify import SPECTRUM_PADDING, amplitude_spectrum, spectrum_bins

    fs, K = 500.0, 5000  # 10 s: a window 0.1 Hz wide per bin, padded to bins 0.1 / SPECTRUM_PADDING Hz apart
    t = np.arange(K) / fs
    f = spectrum_bins(K, fs)
    assert np.allclose(np.diff(f), 0.1 / SPECTRUM_PADDING)
    x = 0.01 * np.cos(2 * np.pi * 2.0 * t)  # 2.0 Hz sits on a bin
    A = amplitude_spectrum(np.column_stack([x, 0.5 * x]), fs)
    k = int(np.argmin(abs(f - 2.0)))
    # the Hann window's coherent gain is corrected: a bin-centred cosine of amplitude a gives a, to the
    # O(1/K^2) = 4e-8 by which the symmetric window (np.hanning) differs from the periodic one
    assert A[k, 0] == pytest.approx(0.01, rel=1e-6) and A[k, 1] == pytest.approx(0.005, rel=1e-6)
    shifted = 0.01 * np.cos(2 * np.pi * 2.0 * t + 1.3)
    # a phase shift moves only the window's leakage into far bins (the removed mean's, the negative-
    # frequency image's), which the padded bins sample between the window's nulls: below 1e-4 of a
    # (largest at the band's low edge, next to the removed mean; without padding, ~1e-6)
    assert np.allclose(amplitude_spectrum(shifted[:, None], fs)[:, 0], A[:, 0], atol=1e-4 * 0.01)
    detuned = amplitude_spectrum((0.01 * np.cos(2 * np.pi * 2.1 * t))[:, None], fs)[:, 0]
    assert detuned[k] < 0.6 * A[k, 0]  # 5 % off in frequency: half the bin's amplitude is gone
    # the padded bins place a ringing's peak to a quarter of the window's resolution: the rig's 1.79 Hz
    # free ringing and a model's 1.70 Hz (-5 %, the ringing goal) peak 0.09 Hz apart, each within 0.0125 Hz
    for f0 in (1.79, 1.70):
        peak = f[np.argmax(amplitude_spectrum((0.01 * np.cos(2 * np.pi * f0 * t))[:, None], fs)[:, 0])]
        assert abs(peak - f0) <= 0.5 * 0.1 / SPECTRUM_PADDING + 1e-9, (f0, peak)
    assert f.min() >= 0.3 and f.max() <= 8.0


def test_a_record_with_a_flat_gauge_is_refused_in_one_line_before_any_fit():
    rec = load_record()
    flat = replace(rec, deflection_angle=np.column_stack([rec.deflection_angle[:, 0], np.zeros(rec.t.size)]))
    with pytest.raises(
        ConfigError, match=r"gauge 2 is flat in the fit window: nothing to fit its deflection to$"
    ):
        identify(preset("quanser-2dsfl"), [flat], workers=1, progress=False)


def _damped(t, f, zeta, t0):
    w = 2 * np.pi * f
    tt = np.clip(t - t0, 0, None)
    return np.where(t >= t0, np.exp(-zeta * w * tt) * np.cos(w * math.sqrt(1 - zeta**2) * tt), 0.0)


def test_ringing_metric_gives_the_frequency_of_a_damped_sinusoid():
    t = np.arange(0, 10, 0.002)
    y = 0.02 * _damped(t, 1.8, 0.02, 2.0) + 0.001
    fits = ringing(t, y, [2.0, 9.0], start=0.6, length=1.6)
    assert len(fits) == 1  # the window after 9 s runs past the data: skipped
    assert abs(fits[0]["frequency_hz"] / 1.8 - 1) < 1e-3
    assert abs(fits[0]["damping_ratio"] - 0.02) < 2e-3


def test_ringing_rows_pair_rig_and_model_fits_edge_by_edge():
    # one row per edge and gauge either side fits ("-" where one has none), with the hubs'
    # references where the ringing is fitted
    t = np.arange(0, 10, 0.002)
    ref = np.zeros((t.size, 2))
    ref[t >= 1.0, 1] = math.radians(10)
    ref[t >= 4.0, 0] = math.radians(-25)
    rec = SimpleNamespace(source="x/rig.csv", t=t, reference=ref)
    fit = lambda e, f, z: {"edge_s": e, "frequency_hz": f, "damping_ratio": z}  # noqa: E731
    metrics = {
        "ringing": {
            "link1": {
                "measured": [fit(1.0, 2.0, 0.05), fit(5.0, 2.0, 0.05)],
                "simulated": [fit(1.0, 2.1, 0.04)],
            },
            "link2": {"measured": [fit(5.0, 1.8, 0.02)], "simulated": [fit(5.0, 1.71, 0.03)]},
        }
    }
    rows = ringing_rows(rec, metrics)
    assert [(r["gauge"], r["edge (s)"]) for r in rows] == [("1", "1.00"), ("1", "5.00"), ("2", "5.00")]
    assert rows[0]["hub references (deg)"] == "+0 / +10" and rows[2]["hub references (deg)"] == "-25 / +10"
    assert rows[0]["freq err %"] == "+5" and rows[2]["freq err %"] == "-5"
    assert (rows[2]["rig zeta"], rows[2]["model zeta"]) == ("0.02", "0.03")
    assert (rows[1]["rig Hz"], rows[1]["model Hz"], rows[1]["freq err %"]) == ("2", "-", "-")


def test_free_ringing_uses_the_outer_joints_edges():
    # gauge 1 rings at 1.8 Hz after joint 2's edge, and makes a slow forced swing after joint 1's:
    # the metric must see the mode, not the swing
    t = np.arange(0, 10, 0.002)
    ref = np.zeros((t.size, 2))
    ref[t >= 1.0, 0] = 0.4  # joint 1 edge
    ref[t >= 5.0, 1] = 0.2  # joint 2 edge
    swing = 0.03 * np.where((t > 1.0) & (t < 2.0), np.sin(np.pi * (t - 1.0)), 0.0)
    y1 = swing + 0.02 * _damped(t, 1.8, 0.02, 5.0)
    meas = np.column_stack([y1, 0.5 * y1])
    sim = np.column_stack([0.02 * _damped(t, 1.9, 0.02, 5.0), 0.01 * _damped(t, 1.9, 0.02, 5.0)])
    ring = free_ringing(t, ref, meas, sim)
    for k in ("link1", "link2"):
        assert [x["edge_s"] for x in ring[k]["measured"]] == [pytest.approx(5.0, abs=0.003)]
        assert abs(ring[k]["measured"][0]["frequency_hz"] / 1.8 - 1) < 2e-3
        assert ring[k]["frequency_error_pct"] == pytest.approx(100 * (1.9 / 1.8 - 1), abs=0.3)


def test_the_fits_ringing_residuals_are_the_judged_ringing_errors_on_the_fit_window():
    # the ringing channel of residual_block is, per free-ringing window and gauge, the model's over the
    # rig's damped-sine frequency minus 1 over the 5 % goal (and 1/sqrt(R)): the same fits
    # validate.free_ringing judges on that window (the model's started from the rig's), so the fit
    # sees the goal it is judged by
    from flexarm.identify import RINGING_SCALE, residual_block, ringing_windows

    nominal, values = preset("quanser-2dsfl"), identified_values()["values"]
    lay = MeasurementLayout(2)
    for rec in packaged_records():
        tag = record_tag(rec)
        w = rec.window(0.0, rec.duration / 2)
        v = {k.split("@")[0]: x for k, x in values.items() if k.endswith("@" + tag) or "@" not in k}
        R = len(ringing_windows(rec, w))
        assert R >= 1
        ring = residual_block(nominal, rec, v | held_values(tag), w)[-2 * R :] * RINGING_SCALE * math.sqrt(R)
        res = simulate_record(nominal, rec, v | held_values(tag), w)
        judged = free_ringing(
            res.t, rec.reference[w], rec.deflection_angle[w], res.measurement[:, lay.deflection]
        )
        for j in (0, 1):
            m, s = judged[f"link{j + 1}"]["measured"], judged[f"link{j + 1}"]["simulated"]
            assert len(m) == len(s) == R
            want = [b["frequency_hz"] / a["frequency_hz"] - 1 for a, b in zip(m, s)]
            # the warm-started fit ends where the four-phase one does to the least squares' own
            # tolerance (measured: 9e-5 at most, 0.2 % of the goal)
            np.testing.assert_allclose(ring[j::2], want, rtol=0, atol=2e-4)


def _metrics(hub, defl, peak_sim, peak_meas, ring_err, cur):
    return {
        "hub_angle_rmse_deg": hub,
        "deflection_angle_rmse_deg": defl,
        "peak_deflection_angle_deg": {"simulated": peak_sim, "measured": peak_meas},
        "ringing": {
            "link1": {"frequency_error_pct": ring_err[0]},
            "link2": {"frequency_error_pct": ring_err[1]},
        },
        "current_rmse_A": cur,
    }


def test_goals_are_computed_as_stated():
    g = goals(_metrics([0.39, 0.41], [0.2, 0.21], [1.71, 0.8], [2.0, 1.0], [-4.9, None], [0.05, 0.051]))
    assert g["hub_angle_rmse_deg"]["met"] == [True, False]
    assert g["deflection_angle_rmse_deg"]["met"] == [True, False]
    assert g["peak_deflection_error_pct"]["values"] == pytest.approx([-14.5, -20.0])
    assert g["peak_deflection_error_pct"]["met"] == [True, False]
    assert g["ringing_frequency_error_pct"]["met"] == [True, False]  # no fit: not met
    assert g["current_rmse_A"]["met"] == [True, False]
    assert {k: v["goal"] for k, v in g.items()} == {k: v[0] for k, v in GOALS.items()}
    md = goal_matrix_markdown({"window A": g})
    assert md.count("NOT met") == 5 and "window A" in md
    csv_lines = goal_matrix_csv({"window A": g}).strip().splitlines()
    assert len(csv_lines) == 1 + 2 * len(GOALS)


def test_per_mode_damping_enters_the_damping_matrix_and_the_toml():
    arm = preset("quanser-2dsfl")
    per = replace(arm, links=tuple(replace(ln, damping_ratio=(0.015, 0.1)) for ln in arm.links))
    m, m1 = ArmModel(per), ArmModel(arm)  # arm: 0.01 on every mode
    for i in range(2):
        sl = m.mode_slice(i)
        d, d1 = m.data.damping[sl], m1.data.damping[sl]
        assert d[0] / d1[0] == pytest.approx(1.5) and d[1] / d1[1] == pytest.approx(10.0)
    back = arm_from_dict(tomllib.loads(per.to_toml()))
    assert back == per and back.links[1].damping_ratio == (0.015, 0.1)
    assert per.with_modes(1).links[0].damping_ratio == (0.015,)
    with pytest.raises(Exception, match=r"damping_ratio.*3 entries for 2 modes"):
        replace(arm.links[0], damping_ratio=(0.01, 0.02, 0.03))


def _on_bounds_of(tag):
    """The packaged identification's on-bound values that belong to rig ``tag`` (shared or its own)."""
    return [
        b
        for b in identified_values()["on_bounds"]
        if "@" not in b["parameter"] or b["parameter"].endswith(f"@{tag}")
    ]


@pytest.mark.parametrize("name", list(IDENTIFIED_RIGS))
def test_no_identified_value_ends_on_a_bound_that_is_not_physical(name):
    assert set(IDENTIFIED_RIGS) == {"quanser-2dsfl-identified", "quanser-2dsfl-identified-2011"}
    tag = IDENTIFIED_RIGS[name]
    # recomputed from the packaged values and today's bound table, not taken from the file's own list
    # (a bound changed since the fit shows here)
    mine = [
        (n, p) for n, p in expanded(list(IDENTIFIED_RIGS.values())) if "@" not in n or n.endswith(f"@{tag}")
    ]
    on = bounds_reached(mine, identified_values()["values"])

    def keys(bs):
        return {(b["parameter"], b["bound"], b["physical"]) for b in bs}

    assert keys(on) == keys(_on_bounds_of(tag))
    for b in on:
        assert b["physical"], b


@pytest.mark.parametrize("name", list(IDENTIFIED_RIGS))
def test_identified_rigs_lie_inside_their_bounds_and_say_where_they_came_from(name):
    ident = identified_values()
    tag = IDENTIFIED_RIGS[name]
    v = rig_values(ident["values"], tag)
    v |= held_values(tag)
    for p in PARAMETERS:
        assert p.lower <= v[p.name] <= p.upper, (p.name, v[p.name])
    assert preset(name).payload.mass == v["payload_mass"]
    prov = ident["provenance"]
    assert prov["command"].startswith("flexarm identify") and prov["flexarm_version"]
    assert all(w[1] <= 10.0 for w in prov["fit_windows_s"])  # first halves: judged on the rest
    hw = preset_hardware(name)
    assert all(d.friction_law == "lugre" for d in hw.drives)
    assert hw.sensors.gauge_scale == (v["gauge1_scale"], v["gauge2_scale"])
    assert preset(name).hubs[1].housing_inertia == v["hub2_housing_inertia"]


@pytest.mark.slow
@pytest.mark.blas  # the ringing's damped-sine fits are least squares
def test_the_packaged_judgement_is_what_its_values_give_today():
    # the goal matrices in the packaged file (what `flexarm identify` printed when it was fitted) are
    # recomputed from its values and its single-record fits, as `flexarm validate` recomputes them:
    # every verdict, and every value to 2 % of its goal. The replays carry the model set-up's LAPACK
    # rounding through the hubs' stick-slip: on OpenBLAS's Prescott kernels instead of Haswell's
    # (where the file was written) the values move by up to 0.45 % of their goal (the 2022 half
    # replayed from the record's start rings -0.560 % off instead of -0.583 %), so 2 % is four times
    # what the CPU gives, and a model change shows. The nearest verdict to its goal, -14.96 % against
    # 15 %, is 0.25 % of it away; the kernels move that cell by less than 1e-5 of it.
    from flexarm.identify import judged_matrices

    ident = identified_values()
    alone = {t: c["values"] for t, c in ident["cross_record_fits"].items()}
    judged, continued = judged_matrices(
        preset(ident["provenance"]["arm"]), packaged_records(), ident["values"], alone
    )
    for mine, packaged in ((judged, ident["judged"]), (continued, ident["judged_continued"])):
        assert list(mine) == list(packaged)
        for title, row in mine.items():
            for metric, cell in row["goals"].items():
                was = packaged[title]["goals"][metric]
                assert cell["met"] == was["met"], (title, metric)
                np.testing.assert_allclose(
                    cell["values"], was["values"], rtol=0, atol=0.02 * cell["goal"], err_msg=title
                )

    def met(rows):
        return sum(m for row in rows.values() for cell in row["goals"].values() for m in cell["met"])

    assert met(judged) == 22 and met(continued) == 20  # of the 40 judged cells, and of the 20 continued


def test_a_held_value_is_held_whatever_the_values_say():
    # the 2022 (LQR) rig documents its end block: its payload mass is held at the block's, while the
    # 2011 (PSF) rig's is fitted; the bound table says so in a row of its own
    lqr, psf = packaged_records()
    block = preset("quanser-2dsfl").payload
    values = {"payload_mass@lqr": 0.5, "payload_mass@psf": 0.4}
    arm_lqr = apply(preset("quanser-2dsfl"), lqr, values)[0]
    arm_psf = apply(preset("quanser-2dsfl"), psf, values)[0]
    assert arm_lqr.payload == block
    assert arm_psf.payload.mass == 0.4
    assert arm_psf.payload.inertia == pytest.approx(block.inertia * 0.4 / block.mass, rel=1e-12)
    held = [r for r in bound_table(["lqr", "psf"]) if r["bound"].startswith("held")]
    assert [r["parameter"] for r in held] == ["payload_mass@lqr"] and held[0]["bound"] == "held 0.157"
    assert not [r for r in bound_table(["psf"]) if r["bound"].startswith("held")]


def test_the_payload_starts_from_the_arms_own_and_a_held_name_cannot_be_fitted():
    # a custom arm's end effector is its own until fitted (not the Quanser block); on the packaged LQR
    # record it is the held block whatever the arm says; asking to fit a held value is refused in one
    # line; a user's file named like a packaged tag is not that rig
    lqr, psf = packaged_records()
    arm = preset("quanser-2dsfl")
    heavy = replace(arm, payload=replace(arm.payload, mass=0.25))
    assert apply(heavy, psf, {})[0].payload.mass == 0.25
    assert apply(heavy, lqr, {})[0].payload.mass == HELD["payload_mass@lqr"][0]
    with pytest.raises(ConfigError, match=r"^names: payload_mass@lqr is held at 0.157 kg .*leave it out$"):
        identify(arm, [lqr, psf], names=["payload_mass@lqr"], workers=1, progress=False)
    assert record_tag(replace(lqr, source="somewhere/lqr.csv")) == "lqr-file"
    assert record_tag(replace(lqr, source="somewhere/my-run.csv")) == "my-run"
    # a packaged record is its name and its data: a copy anywhere is it, other data under its name not
    assert record_tag(replace(lqr, source=f"elsewhere/{PACKAGED_RECORDS['lqr']}")) == "lqr"
    mine = replace(lqr, current=lqr.current * (1 + 1e-9))
    assert record_tag(mine) == Path(PACKAGED_RECORDS["lqr"]).stem
    assert apply(heavy, mine, {})[0].payload.mass == 0.25  # not the packaged rig's held block


def test_a_fit_on_one_record_alone_fits_its_own_values_from_the_joint_fit_or_from_nothing_fitted(
    monkeypatch,
):
    # the cross-record judgement's fit on one record alone: every value that record has (the shared
    # ones and its own), the local least squares only, started from the joint fit's values (of
    # them, that record's only) or, asked so, from each parameter's own start, where nothing fitted
    # on the other record reaches it
    import time

    import flexarm.identify
    from flexarm.identify import fit_alone

    synth = _synthetic({}, 1.0)
    arm = preset("quanser-2dsfl")
    joint = {n: p.lower + 0.37 * (p.upper - p.lower) for n, p in expanded(["synthetic", "psf"])}
    own = {n: p for n, p in expanded(["synthetic"])}
    calls = []
    monkeypatch.setattr(flexarm.identify, "identify", lambda *a, **kw: calls.append((a, kw)))
    fit_alone(arm, synth, start=joint, max_nfev=7, workers=1, deadline=123.0, progress=False)
    fit_alone(arm, synth, max_nfev=7, workers=1, progress=False)
    for (args, kw), start in zip(calls, ({n: joint[n] for n in own}, None)):
        assert args == (arm, [synth], [(0.0, synth.duration)])
        assert sorted(kw["names"]) == sorted(own) and kw["start"] == start
        assert (kw["starts"], kw["local_starts"], kw["bootstrap"], kw["max_nfev"]) == (0, 0, 0, 7)
    assert calls[0][1]["deadline"] == 123.0 and calls[1][1]["deadline"] is None
    monkeypatch.undo()
    # and identify starts there: with the deadline already past no step is taken, each result its start
    kw = dict(max_nfev=1, workers=1, deadline=time.monotonic(), progress=False)
    from_joint = fit_alone(arm, synth, start=joint, **kw)
    from_start = fit_alone(arm, synth, **kw)
    assert from_joint.values == {n: joint[n] for n in own}
    assert from_start.values == {n: p.start(arm) for n, p in own.items()}
    assert from_joint.provenance["stopped_by_deadline"] == ["fit"]
