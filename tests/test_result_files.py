"""Saved results are recognised by their own metadata: a foreign, truncated or too short file is refused
in one line by ``SimulationResult.load`` and ``flexarm animate``, never a traceback."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flexarm import ArmModel, SimulationResult, preset, simulate
from flexarm.cli import main
from flexarm.control import paper_sfc_gains, state_feedback
from flexarm.errors import ConfigError
from flexarm.presets import preset_hardware


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    d = tmp_path_factory.mktemp("results")
    hw = preset_hardware("quanser-2dsfl")
    res = simulate(
        ArmModel(preset("quanser-2dsfl")),
        controller=state_feedback(paper_sfc_gains()),
        drives=hw.drives,
        sensors=hw.sensors,
        duration=0.1,
    )
    return res, {ext: res.save(d / f"run{ext}") for ext in (".npz", ".mat", ".csv")}


@pytest.mark.parametrize("ext", [".npz", ".mat", ".csv"])
def test_a_saved_result_reads_back_equal(saved, ext):
    res, paths = saved
    back = SimulationResult.load(paths[ext])
    np.testing.assert_array_equal(back.q, res.q)
    np.testing.assert_array_equal(back.joint_torque, res.joint_torque)


@pytest.mark.parametrize("ext", [".npz", ".mat", ".csv"])
def test_a_truncated_result_is_refused_in_one_line(saved, tmp_path, capsys, ext):
    _, paths = saved
    cut = tmp_path / f"cut{ext}"
    data = paths[ext].read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ConfigError, match=r"not a flexarm result|result format"):
        SimulationResult.load(cut)
    assert main(["animate", str(cut), "--out", str(tmp_path / "a.gif")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("flexarm animate: error: ") and str(cut) in err


def test_a_foreign_npz_is_refused_by_its_missing_metadata(tmp_path, capsys):
    p = tmp_path / "foreign.npz"
    np.savez(p, a=np.arange(3))
    assert main(["animate", str(p), "--out", str(tmp_path / "a.gif")]) == 2
    assert "not a flexarm result" in capsys.readouterr().err


def test_a_single_sample_result_cannot_be_animated(saved, tmp_path, capsys):
    res, _ = saved
    short = dataclasses.replace(
        res,
        **{k: getattr(res, k)[:1] for k in SimulationResult._ARRAYS},
        estimates={k: v[:1] for k, v in res.estimates.items()},
    )
    p = short.save(tmp_path / "one.npz")
    assert main(["animate", str(p), "--out", str(tmp_path / "a.gif")]) == 2
    err = capsys.readouterr().err
    assert err == f"flexarm animate: error: {p}: 1 sample(s); an animation needs at least 2\n"
