"""The command line: output formats, exit codes and one-line errors."""

from __future__ import annotations

import json

import pytest

from flexarm import ArmModel, load_arm, preset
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
    assert "Kg1^2 Jm1 + J1" in text  # the derivation is beside the value
    p = tmp_path / "arm.toml"
    p.write_text(text)
    assert load_arm(p) == preset("quanser-2dsfl")
    assert main(["modes", str(p), "--json"]) == 0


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
