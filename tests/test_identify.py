"""Identification: recovery of known parameters, and the held-out improvement on the real rig."""

from __future__ import annotations

import numpy as np
import pytest

from flexarm import ArmModel, preset
from flexarm.identify import PARAMETERS, apply, held_out, identify
from flexarm.presets import identified_values
from flexarm.rig import RigRecord, load_record
from flexarm.validate import replay


@pytest.mark.slow
def test_identification_recovers_known_parameters_within_uncertainty():
    # a synthetic record: the identified arm with known friction and damping, replayed under the
    # rig's controller and references, plus white measurement noise of known size
    rec = load_record()
    arm = preset("quanser-2dsfl-identified")
    truth = {"hub1_viscous_friction": 1.5, "hub2_viscous_friction": 0.02, "link2_damping_ratio": 0.2}
    a, drives = apply(arm, rec, truth)
    win = rec.window(0.0, 6.0)
    sim = replay(rec, ArmModel(a), drives=drives, window=win, quantise=False)  # as the fit replays
    rng = np.random.default_rng(0)
    noise = {"angle": np.radians(0.05), "current": 0.01}
    synth = RigRecord(
        t=sim.t,
        reference=rec.reference[win],
        hub_angle=sim.measurement[:, [0, 4]] + rng.normal(0, noise["angle"], (sim.t.size, 2)),
        deflection_angle=sim.measurement[:, [1, 5]] + rng.normal(0, noise["angle"], (sim.t.size, 2)),
        current_command=sim.current_command + rng.normal(0, noise["current"], (sim.t.size, 2)),
        current=sim.current,
        sample_rate=rec.sample_rate,
        meta=rec.meta,
        source="synthetic",
    )
    params = tuple(p for p in PARAMETERS if p.name in truth)
    res = identify(a, synth, fit_window=(0.0, sim.t[-1]), parameters=params, max_nfev=60)
    for name, v in truth.items():
        assert abs(res.values[name] - v) < 3 * res.sigma[name] + 1e-6 * v, (
            name,
            res.values[name],
            res.sigma[name],
        )
        assert res.sigma[name] < 0.2 * v  # and the uncertainty means something


@pytest.fixture(scope="module")
def held():
    rec = load_record()
    arm = preset("quanser-2dsfl")
    vals = identified_values()["values"]
    return held_out(arm, rec, {}), held_out(arm, rec, vals)


@pytest.mark.parametrize("key", ["hub_angle_rmse_deg", "deflection_angle_rmse_deg", "current_rmse_A"])
def test_held_out_rmse_improves_after_identification(held, key):
    before, after = held
    assert all(a < b for a, b in zip(after[key], before[key])), (before[key], after[key])


def test_identified_values_were_fitted_on_the_other_window():
    prov = identified_values()["provenance"]
    assert prov["fit_window_s"][1] <= 10.0  # judged on 10-20 s
    assert prov["data"].endswith("quanser-2dsfl-lqr-square-20s.csv")
