"""The measurement layout: one owner of the channel order, and every user agrees with it."""

from __future__ import annotations

import numpy as np
import pytest

from flexarm import ArmModel, ConfigError, MeasurementLayout, preset, simulate
from flexarm.control import measurement_transform, state_feedback
from flexarm.hardware import Drive, Sensors


def test_names_and_indices():
    lay = MeasurementLayout(3)
    assert lay.size == 12 and lay.names[4:8] == ("theta2", "alpha2", "theta2_dot", "alpha2_dot")
    expected = {
        "theta": "theta{}",
        "alpha": "alpha{}",
        "theta_dot": "theta{}_dot",
        "alpha_dot": "alpha{}_dot",
    }
    for ch, fmt in expected.items():
        for i in (1, 2, 3):
            assert lay.names[lay.index(ch, i)] == fmt.format(i)
    np.testing.assert_array_equal(lay.index_table()[0], lay.hub_angle)
    with pytest.raises(ConfigError, match=r"unknown measurement channel 'theta_dott' \(did you mean"):
        lay.index("theta_dott", 1)


def test_simulator_writes_what_the_layout_says():
    # ideal sensors on a 2-link arm at rest with an initial hub offset: the measured channels are
    # the true hub angles and gauge angles at the layout's positions, and the rates start at 0
    model = ArmModel(preset("quanser-2dsfl").with_modes(1))
    lay = MeasurementLayout(2)
    q0 = np.array([0.1, -0.2, 1e-3, -2e-3])
    res = simulate(
        model,
        controller=state_feedback(np.zeros((2, 8))),
        drives=(Drive(ktg=1.0), Drive(ktg=1.0)),
        sensors=Sensors.ideal(2),
        duration=0.05,
        q0=q0,
    )
    rows, _ = model.output_matrix(("hub_angle", "gauge_deflection_angle"))
    np.testing.assert_allclose(res.measurement[:, lay.hub_angle], res.q @ rows[:2].T, atol=1e-15)
    np.testing.assert_allclose(res.measurement[:, lay.deflection], res.q @ rows[2:].T, atol=1e-15)
    np.testing.assert_array_equal(res.measurement[0, lay.hub_rate], [0.0, 0.0])
    # and the design model's measured-state map puts the same rows at the same places
    T = measurement_transform(model)
    np.testing.assert_allclose(T @ np.concatenate([q0, np.zeros(4)]), res.measurement[0], atol=1e-15)
    assert res["measured_alpha2"][0] == res.measurement[0, lay.index("alpha", 2)]


def test_state_feedback_places_per_link_rows_by_the_layout():
    lay = MeasurementLayout(2)
    c = state_feedback([[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]])
    np.testing.assert_array_equal(-c.Dc[1, lay.block(2)], [5.0, 6.0, 7.0, 8.0])
    np.testing.assert_array_equal(c.Dc[:, lay.size :], np.diag([1.0, 5.0]))  # reference gains: theta columns
