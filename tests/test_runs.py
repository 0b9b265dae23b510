"""A user's path: flexarm init, simulate, animate; the reference page; README snippets; bad input."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from flexarm import ArmModel, SimulationResult, preset
from flexarm.cli import main
from flexarm.observers import OPTION_DOCS, REGISTRY, option_names
from flexarm.runs import arm_points
from flexarm.scenario import load_scenario, schema_reference

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    d = tmp_path_factory.mktemp("user")
    assert main(["init", str(d)]) == 0
    out = d / "run"
    assert (
        main(
            [
                "simulate",
                str(d / "scenario.toml"),
                "--out",
                str(out),
                "--column",
                "SFC",
                "--column",
                "SFC+SMO",
            ]
        )
        == 0
    )
    return d, out


def test_init_writes_the_paper_scenario_and_refuses_to_overwrite(simulated, capsys):
    d, _ = simulated
    assert load_scenario(d / "scenario.toml").data == load_scenario("paper").data
    capsys.readouterr()
    assert main(["init", str(d)]) == 2
    err = capsys.readouterr().err.strip()
    assert "exists; edit it, or give --force" in err and "\n" not in err
    assert main(["init", str(d), "--force"]) == 0


def test_simulate_writes_results_that_load_back_and_metrics_that_match(simulated):
    d, out = simulated
    names = {p.name for p in out.iterdir()}
    for c in ("SFC", "SFC+SMO"):
        assert {f"{c}.csv", f"{c}.mat", f"{c}.npz"} <= names
    assert {"metrics.json", "report.html", "hub_angles.png", "tip_deflections.png", "currents.png"} <= names
    assert "disturbance_estimates.png" in names
    assert not any(n.endswith(".part") or ".part." in n for n in names)
    metrics = json.loads((out / "metrics.json").read_text())
    res = SimulationResult.load(out / "SFC+SMO.npz")
    rmse = np.degrees(np.sqrt(np.mean((res.q[:, :2] - res.reference) ** 2, axis=0)))
    np.testing.assert_allclose(rmse, metrics["columns"]["SFC+SMO"]["hub_angle_rmse_deg"], rtol=1e-12)
    csv = SimulationResult.load(out / "SFC+SMO.csv")
    np.testing.assert_allclose(csv.q, res.q, rtol=1e-9, atol=1e-12)
    html = (out / "report.html").read_text()
    assert f"{metrics['columns']['SFC']['hub_angle_rmse_deg'][0]:.4g}" in html


def test_arm_drawing_puts_the_tip_where_the_model_does():
    # second derivation of the kinematics: the animation's centre line against model.outputs
    model = ArmModel(preset("quanser-2dsfl"))
    q = np.array([0.4, -0.7, 0.004, -0.001, 0.003, 0.0005])
    pts = arm_points(model, q, magnify=1.0)
    tips = model.outputs(q)["tip_position"]
    np.testing.assert_allclose([p[-1] for p in pts], tips, atol=1e-12)
    rigid = arm_points(model, np.r_[0.4, -0.7, 0, 0, 0, 0])
    l1, l2 = (ln.length for ln in model.arm.links)
    expect = [l1 * np.cos(0.4) + l2 * np.cos(-0.3), l1 * np.sin(0.4) + l2 * np.sin(-0.3)]
    np.testing.assert_allclose(rigid[1][-1], expect, atol=1e-14)


def test_animate_writes_a_gif_of_the_run(simulated, tmp_path):
    from PIL import Image

    _, out = simulated
    gif = tmp_path / "arm.gif"
    assert main(["animate", str(out / "SFC+SMO.npz"), "--out", str(gif), "--speed", "10", "--fps", "10"]) == 0
    with Image.open(gif) as im:
        n = im.n_frames
        im.seek(0)
        a = np.asarray(im.convert("RGB"), dtype=float)
        im.seek(n // 4)
        b = np.asarray(im.convert("RGB"), dtype=float)
    assert n == 21  # 20 s at 10 simulated s per s and 10 frames per s, both ends
    assert np.abs(a - b).sum() > 0  # the arm moved


def test_scenario_reference_page_is_generated_from_the_schema():
    assert (ROOT / "docs" / "scenario-reference.md").read_text() == schema_reference()
    for kind in REGISTRY:
        assert sorted(OPTION_DOCS[kind]) == sorted(option_names(kind)), kind


def test_readme_python_snippets_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
    assert len(blocks) >= 3
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})


def _paper_with(tmp_path, old, new):
    text = (ROOT / "src" / "flexarm" / "data" / "scenarios" / "paper.toml").read_text()
    assert old in text
    p = tmp_path / "s.toml"
    p.write_text(text.replace(old, new, 1))
    return p


@pytest.mark.parametrize(
    "case, match",
    [
        ("missing", "no such file"),
        ("syntax", "LINE"),
        ("misspelled", r"'sample_rate' \(did you mean 'sample_rate_hz'\?\)"),
        ("range", r"scenario.periods = -2: must be an integer >= 1"),
        ("column", r"unknown controller column 'SFC\+SMOO' \(did you mean 'SFC\+SMO'\?\); valid: SFC, "),
        (
            "kind",
            r"unknown observers.SMO.kind .*'smoo' \(did you mean 'smo'\?\); valid: eso, levant, smo, "
            r"super-twisting",
        ),
        ("unwritable", "cannot write there"),
    ],
)
def test_simulate_bad_input_as_a_new_user_would_one_line_exit_2(tmp_path, capsys, case, match):
    out = tmp_path / "out"
    cfg = tmp_path / "s.toml"
    extra: list[str] = []
    if case == "missing":
        cfg = tmp_path / "nope.toml"
    elif case == "syntax":
        cfg = _paper_with(tmp_path, "periods = 2 ", "periods = = 2 ")
        line = 1 + cfg.read_text().split("periods = = 2")[0].count("\n")
        match = rf"invalid TOML: Invalid value \(at line {line}, column 11\)"
    elif case == "misspelled":
        cfg = _paper_with(tmp_path, "sample_rate_hz = 500.0", "sample_rate = 500.0")
    elif case == "range":
        cfg = _paper_with(tmp_path, "periods = 2 ", "periods = -2 ")
    elif case == "column":
        cfg = _paper_with(tmp_path, "periods = 2 ", "periods = 2 ")
        extra = ["--column", "SFC+SMOO"]
    elif case == "kind":
        cfg = _paper_with(tmp_path, 'kind = "smo"', 'kind = "smoo"')
    elif case == "unwritable":
        cfg = _paper_with(tmp_path, "periods = 2 ", "periods = 2 ")
        (tmp_path / "file").write_text("")
        out = tmp_path / "file" / "out"
    assert main(["simulate", str(cfg), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert re.search(match, err), err
    assert "\n" not in err and "Traceback" not in err


def test_a_diverging_scenario_fails_in_one_line_and_short_runs_work(tmp_path, capsys):
    unstable = _paper_with(
        tmp_path, 'gains = "paper"', "gains = [[-14.21, 9.18, -0.68, 0.05], [12.15, -8.67, 0.36, -0.11]]"
    )
    assert main(["simulate", str(unstable), "--out", str(tmp_path / "u"), "--column", "SFC"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("flexarm simulate: failed: every column diverged (SFC: diverged at t = ")
    text = (ROOT / "src" / "flexarm" / "data" / "scenarios" / "paper.toml").read_text()
    short = tmp_path / "short.toml"
    assert "current_limit_a = inf" in text and "bandwidth = 30.0  # rad/s: beta" in text
    short.write_text(
        text.replace("frequency_hz = 0.1 ", "frequency_hz = 0.5 ")
        .replace("periods = 2 ", "periods = 1 ")
        .replace("bandwidth = 30.0  # rad/s: beta", "bandwidth = 2000.0  # rad/s: beta")
    )
    # 2 s with the scenario's unlimited current: the SFC completes; the ESO column at 2000 rad/s (its
    # observer is discretised exactly and stable; the loop its compensation closes with the SFC on
    # this plant diverges from about 600 rad/s, at 1.1 s, not at 300) diverges within 0.03 s, far
    # from any edge that a refit of the plant could move, and is reported while the rest is written
    args = ["simulate", str(short), "--out", str(tmp_path / "s"), "--column", "SFC", "--column", "SFC+ESO"]
    assert main(args) == 0
    m = json.loads((tmp_path / "s" / "metrics.json").read_text())
    assert list(m["columns"]) == ["SFC"] and m["failed_columns"]["SFC+ESO"].startswith("diverged at t = ")
    assert (tmp_path / "s" / "SFC.npz").exists() and not (tmp_path / "s" / "SFC+ESO.npz").exists()


def test_an_observer_column_may_not_replace_the_sfc_baseline(tmp_path):
    from flexarm import ConfigError

    p = _paper_with(tmp_path, 'kind = "eso"\n', 'kind = "eso"\ncolumn = "SFC"\n')
    with pytest.raises(ConfigError, match=r"column 'SFC' is already taken"):
        load_scenario(p)
