"""The rig record reader and the validation replay."""

from __future__ import annotations

import json

import numpy as np
import pytest

from flexarm import ConfigError, preset
from flexarm.cli import main
from flexarm.hardware import quanser_sensors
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


def test_recorded_controller_reproduces_recorded_commands():
    # the controller is right before the plant is judged (sidecar: 5.1 / 3.2 mA)
    import scipy.signal

    rec = load_record()
    b, a = quanser_sensors().velocity_filter(rec.sample_rate)
    ang = np.column_stack(
        [rec.hub_angle[:, 0], rec.deflection_angle[:, 0], rec.hub_angle[:, 1], rec.deflection_angle[:, 1]]
    )
    vel = np.column_stack(
        [scipy.signal.lfilter(b, a, x, zi=np.array([(b[1] + b[2]) * x[0], b[2] * x[0]]))[0] for x in ang.T]
    )
    y = np.column_stack(
        [ang[:, 0], ang[:, 1], vel[:, 0], vel[:, 1], ang[:, 2], ang[:, 3], vel[:, 2], vel[:, 3]]
    )
    ctrl = rec.controller()
    u = np.array([ctrl.step(np.zeros(0), yk, rk)[0] for yk, rk in zip(y, rec.reference)])
    rms = np.sqrt(np.mean((u[250:] - rec.current_command[250:]) ** 2, axis=0))
    assert np.all(rms < 0.006), rms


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


def test_record_too_short_for_the_window():
    with pytest.raises(ConfigError, match=r"window \[0, 30\) s: the record .* is only 19.998 s long"):
        load_record().window(0, 30)


@pytest.mark.slow
def test_validate_command_writes_summary(tmp_path, capsys):
    assert main(["validate", "--preset", "quanser-2dsfl", "--out", str(tmp_path)]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert (tmp_path / "validation.png").stat().st_size > 10_000
    assert len(s["hub_angle_rmse_deg"]) == 2 and all(np.isfinite(s["hub_angle_rmse_deg"]))
    assert "hub angle RMSE" in capsys.readouterr().out
    assert preset("quanser-2dsfl").n_links == 2


@pytest.mark.slow
def test_validate_identified_preset_uses_its_drives(tmp_path):
    from flexarm.presets import identified_drives, preset_drives

    assert preset_drives("quanser-2dsfl-identified") == identified_drives()
    assert main(["validate", "--preset", "quanser-2dsfl-identified", "--out", str(tmp_path / "id")]) == 0
    assert main(["validate", "--preset", "quanser-2dsfl", "--out", str(tmp_path / "plain")]) == 0
    ident = json.loads((tmp_path / "id" / "summary.json").read_text())
    plain = json.loads((tmp_path / "plain" / "summary.json").read_text())
    assert all(a < b for a, b in zip(ident["current_rmse_A"], plain["current_rmse_A"]))
