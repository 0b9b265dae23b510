"""Arm and drive variants: the changed quantities change as stated, and the physics follows."""

from __future__ import annotations

import numpy as np
import pytest

from flexarm import ArmModel, ConfigError, preset
from flexarm.hardware import quanser_drives
from flexarm.variants import vary


def test_stiffness_factor_scales_every_mode_by_its_square_root():
    # clamped-mass beam: omega = lambda^2 sqrt(EI / (rho l^4)), lambda set by the mass ratios alone
    arm = preset("quanser-2dsfl")  # links given by Young's modulus and section
    stiff, _ = vary(arm, stiffness=4.0)
    assert [ln.EI for ln in stiff.links] == pytest.approx([4.0 * ln.EI for ln in arm.links], rel=1e-12)
    assert [ln.width for ln in stiff.links] == [ln.width for ln in arm.links]  # the section kept
    for m0, m1 in zip(ArmModel(arm).modes, ArmModel(stiff).modes):
        np.testing.assert_allclose(m1.frequencies_hz, 2.0 * m0.frequencies_hz, rtol=1e-9)


def test_factors_and_absolute_values_of_payload_damping_and_friction():
    arm, drives = preset("quanser-2dsfl"), quanser_drives()
    a, d = vary(
        arm,
        drives,
        payload_mass=1.5,
        payload_inertia=2e-4,
        damping=0.5,
        viscous_friction=0.01,
        coulomb_friction=2.0,
        absolute=["payload_inertia", "viscous_friction"],
    )
    assert a.payload.mass == 1.5 * arm.payload.mass and a.payload.inertia == 2e-4
    assert [ln.damping_ratio for ln in a.links] == [0.5 * ln.damping_ratio for ln in arm.links]
    assert [dr.viscous_friction for dr in d] == [0.01, 0.01]
    assert [dr.coulomb_friction for dr in d] == [2.0 * dr.coulomb_friction for dr in drives]
    assert [dr.ktg for dr in d] == [dr.ktg for dr in drives]  # what was not named is unchanged
    # no arm parameter: the very same arm (a sweep then reuses its built model)
    assert vary(arm, drives, viscous_friction=2.0)[0] is arm


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"payload_mass": -1.0}, r"payload_mass = -1.0: must be a finite number >= 0"),
        ({"damping": float("nan")}, r"damping = nan: must be a finite number >= 0"),
        ({"damping": 1.0, "absolute": ["dampng"]}, r"unknown name in absolute.*did you mean 'damping'"),
    ],
)
def test_bad_values_get_one_line_errors(kw, message):
    with pytest.raises(ConfigError, match=message):
        vary(preset("quanser-2dsfl"), quanser_drives(), **kw)
