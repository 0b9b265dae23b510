"""Sensors and drives: the velocity filter against scipy; a preset's hardware (the rig's controller
against its record is in tests/test_rig.py)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from flexarm.errors import ConfigError
from flexarm.hardware import Drive, Hardware, Sensors, quanser_sensors
from flexarm.presets import identified_values, preset_hardware, rig_values


def test_velocity_filter_is_tustin_of_the_continuous_filter():
    s = quanser_sensors()
    b, a = s.velocity_filter(500.0)
    wc = 2 * np.pi * 40.0
    bs, as_ = scipy.signal.bilinear([wc**2, 0.0], [1.0, 2 * 0.9 * wc, wc**2], fs=500.0)
    np.testing.assert_allclose(
        b, np.concatenate([np.zeros(3 - len(bs)), bs]) / as_[0], rtol=1e-13, atol=1e-13
    )
    np.testing.assert_allclose(a, as_ / as_[0], rtol=1e-13)
    # a differentiator: zero gain at DC; at 0.5 Hz it matches the continuous filter
    # (Tustin's frequency warping there is (w Ts)^2 / 12 ~ 1e-5)
    w0 = 2 * np.pi * 0.5
    _, h = scipy.signal.freqz(b, a, worN=[0.0, w0 / 500.0])
    hc = wc**2 * 1j * w0 / (wc**2 - w0**2 + 2j * 0.9 * wc * w0)
    assert abs(h[0]) < 1e-12
    assert abs(h[1] / hc - 1) < 1e-4


def test_presets_carry_their_hardware():
    plain, ident = preset_hardware("quanser-2dsfl"), preset_hardware("quanser-2dsfl-identified")
    assert [d.ktg for d in plain.drives] == [8.925, 0.87] and plain.sensors == quanser_sensors()
    v = rig_values(identified_values()["values"], "lqr")  # the 2022 rig's values
    assert [d.viscous_friction for d in ident.drives] == [
        v["hub1_viscous_friction"],
        v["hub2_viscous_friction"],
    ]
    assert [d.viscous_friction for d in plain.drives] == [0.0, 0.0]


def test_hardware_needs_one_sensor_entry_per_drive():
    with pytest.raises(ConfigError, match=r"Hardware.sensors.encoder_resolution: 2 entries for 1 drives"):
        Hardware((Drive(ktg=1.0),), Sensors())
    assert Sensors.ideal(3).gauge_noise == (0.0, 0.0, 0.0)
