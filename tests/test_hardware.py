"""Sensors and drives: the velocity filter against scipy and against the real rig's controller."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from flexarm.control import state_feedback
from flexarm.hardware import quanser_sensors

RIG = Path(__file__).resolve().parents[2] / "shared" / "rig-data" / "quanser-2dsfl-lqr-square-20s.csv"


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


@pytest.mark.skipif(not RIG.exists(), reason="needs ../shared/rig-data")
def test_rig_controller_reproduced_from_recorded_angles():
    # Quanser's LQR with our filters and measurement layout, fed the recorded angles,
    # reproduces the recorded current commands (the sidecar reports 5.1 / 3.2 mA RMS).
    meta = json.loads(RIG.with_suffix(".json").read_text())
    d = np.genfromtxt(RIG, delimiter=",", names=True)
    ctrl = state_feedback([meta["controller"]["K1"], meta["controller"]["K2"]])
    b, a = quanser_sensors().velocity_filter(meta["sample_rate_hz"])
    ang = np.radians(
        np.column_stack([d["theta11_deg"], d["theta12_deg"], d["theta21_deg"], d["theta22_deg"]])
    )
    vel = np.column_stack(
        [scipy.signal.lfilter(b, a, x, zi=np.array([(b[1] + b[2]) * x[0], b[2] * x[0]]))[0] for x in ang.T]
    )
    ref = np.radians(np.column_stack([d["theta11_ref_deg"], d["theta21_ref_deg"]]))
    y = np.column_stack(
        [ang[:, 0], ang[:, 1], vel[:, 0], vel[:, 1], ang[:, 2], ang[:, 3], vel[:, 2], vel[:, 3]]
    )
    u = np.array([ctrl.step(np.zeros(0), yk, rk)[0] for yk, rk in zip(y, ref)])
    skip = 250  # the filters' start-up (0.5 s): the record is a window of a longer run
    err = u[skip:] - np.column_stack([d["im1_cmd_A"], d["im2_cmd_A"]])[skip:]
    rms = np.sqrt(np.mean(err**2, axis=0))
    print(f"rig replay: current command RMS error {rms[0] * 1e3:.2f} / {rms[1] * 1e3:.2f} mA")
    assert np.all(rms < 0.008), rms
