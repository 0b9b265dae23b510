"""The command line: output formats, exit codes and one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from flexarm import ArmModel, load_arm, preset
from flexarm._outdir import MANIFEST
from flexarm.cli import main


def test_modes_json(capsys):
    assert main(["modes", "--preset", "quanser-2dsfl", "--theta2", "0.5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"links", "locked_joints_hz", "free_joints_hz"}
    model = ArmModel(preset("quanser-2dsfl"))
    ma = model.modal_analysis([0.0, 0.5])
    assert out["free_joints_hz"] == pytest.approx(ma.free_joints_hz.tolist(), rel=1e-12)
    assert out["locked_joints_hz"] == pytest.approx(ma.locked_joints_hz.tolist(), rel=1e-12)
    assert out["links"][1]["frequencies_hz"] == pytest.approx(model.modes[1].frequencies_hz.tolist())
    assert len(out["free_joints_hz"]) == 4


def test_modes_table(capsys):
    assert main(["modes"]) == 0
    text = capsys.readouterr().out
    assert "joints locked" in text and "joints free" in text


def test_params_prints_loadable_toml(tmp_path, capsys):
    assert main(["params", "--preset", "quanser-2dsfl"]) == 0
    text = capsys.readouterr().out
    assert "Kg1^2 Jm1 = 100^2 * 6.28e-6" in text  # the derivation is beside the value
    p = tmp_path / "arm.toml"
    p.write_text(text)
    assert load_arm(p) == preset("quanser-2dsfl")
    assert main(["modes", str(p), "--json"]) == 0


@pytest.mark.parametrize("name", ["quanser-2dsfl-identified", "quanser-2dsfl-identified-2011"])
def test_params_of_an_identified_rig_carries_its_drives_and_sensors(tmp_path, capsys, name):
    # An arm file is the mechanics only; an identified preset's fitted drives (LuGre friction, torque
    # scales) and gauge elements come beside it as commented scenario sections. Uncommented into a
    # scenario whose plant is the exported file, they must rebuild the preset's hardware exactly.
    from flexarm.hardware import quanser_drives, quanser_sensors
    from flexarm.presets import preset_drives, preset_sensors
    from flexarm.scenario import load_scenario

    assert main(["params", "--preset", name]) == 0
    text = capsys.readouterr().out
    arm = tmp_path / "arm.toml"
    arm.write_text(text)
    assert load_arm(arm) == preset(name)  # the fitted payload, cable and damping with it
    block = text.split("this file:\n", 1)[1]
    hardware = "".join(line[2:] + "\n" for line in block.splitlines())
    assert "[drives]" in hardware and "[sensors]" in hardware
    paper = load_scenario("paper").data
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(
        '[scenario]\nname = "export"\nversion = 1\nperiods = 1\nsample_rate_hz = 500.0\n'
        f'[plant]\narm = "arm.toml"\nmodes = 2\n[design]\npreset = "{name}"\nmodes = 1\n'
        f"[reference]\namplitude_deg = 20.0\nfrequency_hz = 0.5\n"
        f'[controller]\ngains = "{paper["controller"]["gains"]}"\n' + hardware
    )
    setup = load_scenario(scenario).build()
    assert setup.drives == preset_drives(name)
    assert setup.sensors == preset_sensors(name)
    # without the sections the same scenario runs on Quanser's nominal hardware: what the note warns of
    bare = scenario.read_text().split("[drives]")[0]
    scenario.write_text(bare)
    setup = load_scenario(scenario).build()
    assert setup.drives == quanser_drives() and setup.sensors == quanser_sensors()


def test_params_of_the_nominal_preset_has_no_hardware_sections(capsys):
    assert main(["params", "--preset", "quanser-2dsfl"]) == 0
    assert "[drives]" not in capsys.readouterr().out


def test_hardware_sections_refuse_what_no_scenario_key_carries():
    from dataclasses import replace

    from flexarm import ConfigError
    from flexarm.hardware import quanser_drives, quanser_sensors
    from flexarm.scenario import hardware_sections

    d, s = quanser_drives(), quanser_sensors()
    assert hardware_sections(d, s) == ""
    assert hardware_sections(d, replace(s, gauge_scale=(2.0, 1.0))) == "[sensors]\ngauge_scale = [2.0, 1.0]\n"
    bias = hardware_sections(d, replace(s, gauge_bias_removal=True))
    assert bias == "[sensors]\ngauge_bias_removal = true\n"  # the identified rigs' chain carries it
    with pytest.raises(ConfigError, match=r"drive 1 coulomb_velocity differ .* no scenario key sets"):
        hardware_sections((replace(d[0], coulomb_velocity=0.5), d[1]), s)
    with pytest.raises(ConfigError, match=r"sensors.velocity_cutoff_hz differ .* no scenario key sets"):
        hardware_sections(d, replace(s, velocity_cutoff_hz=30.0))
    noise = hardware_sections(d, replace(s, gauge_noise=(1e-4, 2e-4)))  # the identified rigs' raw noise
    assert noise == "[sensors]\ngauge_noise = [0.0001, 0.0002]\n"
    # a record's dead gauge start is not a rig's: refused, but zeros are the default (live) and pass
    with pytest.raises(ConfigError, match=r"sensors.gauge_zero_until_s differ .* no scenario key sets"):
        hardware_sections(d, replace(s, gauge_zero_until_s=(1.0, 0.0)))
    assert hardware_sections(d, replace(s, gauge_zero_until_s=(0.0, 0.0))) == ""
    inf = hardware_sections(tuple(replace(x, current_limit=float("inf")) for x in d), s)
    assert inf == "[plant]\ncurrent_limit_a = [inf, inf]\n"  # TOML's inf: the scenario reads it back


@pytest.mark.parametrize(
    "argv,match",
    [
        (["modes", "--preset", "nope"], "unknown preset 'nope'"),
        (["modes", "missing.toml"], "missing.toml: no such file"),
        (["modes", "--theta2", "nan"], "--theta2 = nan"),
        (["params", "--preset", "x"], "unknown preset 'x'"),
    ],
)
def test_bad_input_exit_2_one_line(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1


def test_bad_usage_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["modes", "--theta2", "abc"])
    assert exc.value.code == 2


def test_an_unknown_cross_start_is_refused_in_one_line_naming_the_choices(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["identify", "--cross-start", "bogus", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--cross-start: invalid choice: 'bogus'" in err
    assert "joint" in err and "initial" in err and not (tmp_path / "o").exists()


@pytest.mark.slow
@pytest.mark.xdist_group("reproduce")  # on one worker: one session fixture, one run
def test_reproduce_writes_the_study_consistently(reproduced):
    import csv

    out, printed = reproduced  # conftest.py: `flexarm reproduce --out DIR`, run once for the session
    names = {p.name for p in out.iterdir()}
    figs = {
        f"fig{k}_{s}.png"
        for k, s in [
            (3, "validation"),
            (4, "hub_tracking"),
            (5, "tip_acceleration"),
            (6, "deflection_error"),
            (7, "acceleration_error"),
        ]
    }
    expect = {"table3.csv", "table3.md", "summary.json", "report.html", MANIFEST, *figs}
    assert names == expect  # nothing half-written; the manifest names the run that owns the folder
    for f in figs:
        assert (out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((out / "summary.json").read_text())
    with (out / "table3.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    hub = [r for r in rows if r["quantity"].startswith("hub angle")]
    for col in ("SFC", "SFC+ESO", "SFC+SMO", "SFC+super-twisting"):
        ours = summary["columns"][col]["hub_angle_rmse_deg"]
        assert [float(r[col]) for r in hub] == pytest.approx(ours, rel=1e-12)
        assert f"{ours[0]:.4f}" in printed  # the printed table holds the computed numbers
    assert [float(r["paper SFC+SMO"]) for r in hub] == [1.0218, 1.1251]
    assert len(summary["scenario"]["sha256"]) == 64
    assert summary["columns"]["SFC+SMO"]["smo"]["a1_Nm"] == [0.72, 0.24]
    # the truth plant is stable under the paper's gains in sampled data (spectral radius < 1)
    assert summary["state_feedback"]["scenario SFC"]["sampled_spectral_radius_truth"] < 1


@pytest.mark.parametrize(
    "text, match",
    [
        ("PAPER", "did you mean 'eso'"),
        ("[scenario\n", "invalid TOML"),
    ],
)
def test_reproduce_bad_scenario_exit_2(tmp_path, capsys, text, match):
    if text == "PAPER":  # the packaged scenario with a misspelled observer kind
        from importlib import resources

        paper = (resources.files("flexarm") / "data" / "scenarios" / "paper.toml").read_text()
        text = paper.replace('kind = "eso"', 'kind = "esx"', 1)
    p = tmp_path / "bad.toml"
    p.write_text(text)
    assert main(["reproduce", "--scenario", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and "\n" not in err
    assert not (tmp_path / "o" / "summary.json").exists()


def test_reproduce_unwritable_out_exit_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["reproduce", "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot write there" in err and "\n" not in err


@pytest.mark.parametrize("command", ["validate", "identify"])
def test_rig_commands_refuse_an_unwritable_out_before_any_work(tmp_path, capsys, monkeypatch, command):
    import flexarm.identify
    import flexarm.validate

    def never(*args, **kwargs):
        raise AssertionError("the work started before --out was checked")

    monkeypatch.setattr(flexarm.identify, "identify", never)
    monkeypatch.setattr(flexarm.validate, "replay", never)
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main([command, "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert "cannot write there" in err and err.count("\n") == 1


def test_a_failed_write_keeps_the_old_file_and_leaves_no_part(tmp_path, monkeypatch):
    from flexarm._io import write_csv, write_text

    out = write_csv(tmp_path / "t.csv", [{"a": 1, "b": None}], ["a", "b"])
    assert out.read_text().splitlines() == ["a,b", "1,"]
    with pytest.raises(ValueError):  # a row with a field the header lacks, half-way through the file
        write_csv(out, [{"a": 2, "b": 3}, {"a": 4, "zz": 5}], ["a", "b"])
    assert out.read_text().splitlines() == ["a,b", "1,"]  # the earlier file, whole

    def disk_full(self, target):  # the .part is written whole; moving it into place fails
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Path, "replace", disk_full)
    with pytest.raises(OSError, match="No space left"):
        write_text(out, "new text")
    monkeypatch.undo()
    assert out.read_text().splitlines() == ["a,b", "1,"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]  # no .part file left
