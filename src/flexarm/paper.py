"""The paper's simulation study (its Sec. VI): Table III and Figs. 3-7, set beside the paper's numbers.

:func:`reproduce` runs every column of a scenario (:func:`flexarm.study.run_study`)
and writes the whole study to a folder: ``table3.csv``, ``table3.md``,
``summary.json``, ``report.html`` and the figures ``fig3_validation.png``
... ``fig7_acceleration_error.png``. The metrics, and our reading of the
paper's, are :mod:`flexarm.metrics`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ._io import json_default, save_figure, versions, writable_dir, write_csv, write_text
from .errors import ConfigError
from .metrics import FloatArray
from .scenario import Scenario, StudySetup, load_scenario
from .study import Run, StudyResult, column_table, failed_sections, run_study

__all__ = [
    "PAPER_PEAK_DEFLECTION_MM",
    "PAPER_TABLE3",
    "reproduce",
    "sfc_analysis",
    "table3",
    "table_markdown",
]

#: The paper's Table III (simulation RMSE) and Fig. 6 peak link-2 deflection errors.
PAPER_TABLE3: dict[str, dict[str, list[float]]] = {
    "hub_angle_rmse_deg": {"SFC": [3.1132, 3.2648], "SFC+ESO": [2.6471, 2.7158], "SFC+SMO": [1.0218, 1.1251]},
    "tip_acceleration_rmse": {
        "SFC": [1.3672, 0.1097],
        "SFC+ESO": [0.1117, 0.0999],
        "SFC+SMO": [0.0654, 0.0287],
    },
}
#: The paper's peak link-2 tip deflection errors per column, mm (read from its Fig. 6).
PAPER_PEAK_DEFLECTION_MM = {"SFC": 20.0, "SFC+ESO": 7.1, "SFC+SMO": 4.0}  # link 2, Fig. 6


def table3(study: StudyResult) -> list[dict[str, Any]]:
    """Table III rows: quantity, link, then one value per column (ours) and the paper's."""
    rows = []
    for key, label in (
        ("hub_angle_rmse_deg", "hub angle error RMSE (deg)"),
        ("tip_acceleration_rmse", "tip acceleration error RMSE (rad/s^2)"),
    ):
        for j in range(study.setup.plant.n_links):
            row: dict[str, Any] = {"quantity": label, "link": j + 1}
            for col, run in study.runs.items():
                row[col] = run.metrics[key][j]
            for col in study.failed:
                row[col] = "diverged"
            for col, vals in PAPER_TABLE3[key].items():
                row[f"paper {col}"] = vals[j] if j < len(vals) else None
            rows.append(row)
    return rows


def sfc_analysis(setup: StudySetup) -> dict[str, Any]:
    """The scenario's SFC and four LQR designs: gains, closed-loop eigenvalues, sampled-loop stability.

    The LQR designs: for the state and through the scenario's sensors
    (:func:`flexarm.control.lqr` with ``sensors``), each centralised and decentralised.

    For each gain set: the continuous closed-loop eigenvalues (1/s) of the
    linearised design model on the measured state (as if the controller saw
    the state), the poles of the exact sampled loop through the sensors
    (:func:`flexarm.analysis.sampled_loop`: 500 Hz, velocity filter, gauge
    scales and low-passes, viscous friction) on the design model, log(z) fs
    (1/s), and that loop's spectral radius on the design model and on the
    truth plant (< 1: stable).
    """
    from .analysis import sampled_loop
    from .control import lqr, measured_state_model

    Az, Bz = measured_state_model(setup.design, setup.drives)
    designs: dict[str, FloatArray] = {"scenario SFC": setup.gains}
    for dec in (True, False):
        _, info = lqr(setup.design, setup.drives, decentralised=dec)
        designs["LQR, decentralised" if dec else "LQR, centralised"] = np.asarray(info["gains"])
    for dec in (True, False):  # the same weights, designed through the scenario's sensors
        d, fs = setup.design, setup.sample_rate
        _, info = lqr(d, setup.drives, decentralised=dec, sensors=setup.sensors, sample_rate=fs)
        label = "decentralised" if dec else "centralised"
        designs[f"LQR through the sensors, {label}"] = np.asarray(info["gains"])
    out: dict[str, Any] = {}
    for name, G in designs.items():
        ev = np.linalg.eigvals(Az - Bz @ G)
        ev = ev[np.argsort(ev.real)]
        on_design = sampled_loop(setup.design, G, setup.drives, setup.sensors, setup.sample_rate)
        out[name] = {
            "gains": G.tolist(),
            "closed_loop_eigenvalues_per_s": [[float(e.real), float(e.imag)] for e in ev],
            "sampled_loop_poles_design_per_s": [[float(e.real), float(e.imag)] for e in on_design.poles],
            "sampled_spectral_radius_design": on_design.spectral_radius,
            "sampled_spectral_radius_truth": sampled_loop(
                setup.plant, G, setup.drives, setup.sensors, setup.sample_rate
            ).spectral_radius,
        }
    return out


def _fmt(v: Any) -> str:
    return "" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))


def table_markdown(study: StudyResult) -> str:
    """Table III as Markdown, ours beside the paper's."""
    rows = table3(study)
    cols = list(rows[0])
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r[c]) for c in cols) + " |")
    return "\n".join(lines) + "\n"


def _fig3(path: Path) -> dict[str, Any]:
    """Fig. 3: the identified model against the measured rig on the held-out half of the record."""
    import matplotlib.pyplot as plt

    from .identify import HELD_OUT_WINDOW_S
    from .presets import identified_drives, preset, preset_sensors
    from .rig import load_record
    from .validate import compare, replay, rig_sensors

    rec = load_record()
    sl = rec.window(*HELD_OUT_WINDOW_S)  # the half the identification did not see
    sensors = rig_sensors(rec).with_gauges_of(preset_sensors("quanser-2dsfl-identified"))
    res = replay(
        rec, preset("quanser-2dsfl-identified"), drives=identified_drives(), sensors=sensors, window=sl
    )
    cmp = compare(rec, res, sl)
    t = res.t + rec.t[sl.start]
    n = res.t.size
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for j in range(2):
        ax = axes[0, j]
        ax.plot(t, np.degrees(rec.hub_angle[sl][:n, j]), "k", lw=1.0, label="measured (rig)")
        ax.plot(t, np.degrees(res[f"measured_theta{j + 1}"]), "C1", lw=0.9, label="identified model")
        ax.plot(t, np.degrees(rec.reference[sl][:n, j]), color="0.6", ls="--", lw=0.8, label="reference")
        ax.set_title(f"link {j + 1} hub angle (RMSE {cmp['hub_angle_rmse_deg'][j]:.2f} deg)")
        ax.set_ylabel("deg")
        ax = axes[1, j]
        ax.plot(t, np.degrees(rec.deflection_angle[sl][:n, j]), "k", lw=1.0, label="measured")
        ax.plot(t, np.degrees(res[f"measured_alpha{j + 1}"]), "C1", lw=0.9, label="identified model")
        ax.set_title(
            f"link {j + 1} gauge deflection angle (RMSE {cmp['deflection_angle_rmse_deg'][j]:.2f} deg)"
        )
        ax.set_ylabel("deg")
        ax.set_xlabel("time (s)")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Fig. 3: model against the measured Quanser rig (held-out 10-20 s, Quanser LQR)")
    save_figure(fig, path)
    return {
        "record": Path(rec.source).name,
        "window_s": [float(rec.t[sl.start]), float(rec.t[sl.stop - 1])],
        "hub_angle_rmse_deg": cmp["hub_angle_rmse_deg"],
        "deflection_angle_rmse_deg": cmp["deflection_angle_rmse_deg"],
        "current_rmse_A": cmp["current_rmse_A"],
    }


def _figures(study: StudyResult, out: Path) -> list[str]:
    import matplotlib.pyplot as plt

    j = 1  # link 2, as in the paper's figures
    names = []
    first = next(iter(study.runs.values()))
    t = first.result.t

    def each(
        fn: Callable[[Any, str, Run], None],
        title: str,
        ylabel: str,
        fname: str,
        ref: FloatArray | None = None,
    ) -> None:
        # one panel per column, on shared axes: overlaid, the chattering ones hide the rest
        cols = list(study.runs)
        fig, axes = plt.subplots(len(cols), 1, figsize=(9, 1.6 + 1.5 * len(cols)), sharex=True, sharey=True)
        for i, (c, ax) in enumerate(zip(cols, np.atleast_1d(axes))):
            if ref is not None:
                ax.plot(t, ref, color="k", ls="--", lw=0.9, label="reference")
            fn(ax, c, study.runs[c])
            ax.lines[-1].set_color(f"C{i}")
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8, loc="upper right")
        np.atleast_1d(axes)[0].set_title(title)
        np.atleast_1d(axes)[-1].set_xlabel("time (s)")
        save_figure(fig, out / fname)
        names.append(fname)

    # Fig. 4: hub tracking, with the observers' estimates beside the true lumped disturbance
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    a1.plot(t, np.degrees(first.result.reference[:, j]), "k--", lw=1.0, label="reference")
    for i, (c, run) in enumerate(study.runs.items()):
        a1.plot(t, np.degrees(run.result.q[:, j]), color=f"C{i}", lw=0.9, label=c)
        if "d_hat" in run.result.estimates:
            a2.plot(t, run.result.estimates["d_hat"][:, j], color=f"C{i}", lw=0.8, label=f"{c} estimate")
    truth = "SFC+SMO" if "SFC+SMO" in study.runs else next(iter(study.runs))
    d_true = study.runs[truth].signals["lumped_disturbance"][:, j]
    a2.plot(t, d_true, "k", lw=1.0, alpha=0.7, label=f"true lumped d ({truth} run)")
    a1.set_ylabel("hub angle (deg)")
    a1.set_title("Fig. 4: link-2 hub tracking and disturbance estimation")
    a2.set_ylabel("d, d_hat (N m)")
    a2.set_xlabel("time (s)")
    a2.set_ylim(*np.percentile(d_true, [0.5, 99.5]) * 1.6)
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncol=2)
    save_figure(fig, out / "fig4_hub_tracking.png")
    names.append("fig4_hub_tracking.png")
    each(
        lambda ax, c, r: ax.plot(t, r.signals["tip_angle_acceleration"][:, j], lw=0.8, label=c),
        "Fig. 5: link-2 tip angular acceleration y2''",
        "rad/s^2",
        "fig5_tip_acceleration.png",
        ref=first.signals["reference_acceleration"][:, j],
    )
    each(
        lambda ax, c, r: ax.plot(t, 1e3 * r.signals["tip_deflection"][:, j], lw=0.8, label=c),
        "Fig. 6: link-2 tip deflection error w2(l2) (reference 0)",
        "mm",
        "fig6_deflection_error.png",
    )
    each(
        lambda ax, c, r: ax.plot(
            t,
            r.signals["tip_angle_acceleration"][:, j] - r.signals["reference_acceleration"][:, j],
            lw=0.8,
            label=c,
        ),
        "Fig. 7: link-2 tip acceleration error y2'' - theta_d2''",
        "rad/s^2",
        "fig7_acceleration_error.png",
    )
    return names


def reproduce(
    out_dir: str | Path,
    scenario: Scenario | str | Path = "paper",
    progress: Callable[[str], None] | None = None,
    *,
    max_memory: float | None = None,
    max_steps: float | None = None,
) -> StudyResult:
    """Run the study and write table3.csv/.md, summary.json and Figs. 3-7 to ``out_dir``.

    ``max_memory`` (bytes) and ``max_steps`` (RK4 steps) override the work budget the scenario is
    checked against before any work (:func:`flexarm.scenario.check_work`).
    """
    import matplotlib

    matplotlib.use("Agg")
    out = writable_dir(out_dir)
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    setup = sc.build(max_memory=max_memory, max_steps=max_steps)  # every error in the file before any work
    n_links = setup.plant.n_links
    if n_links != 2:
        raise ConfigError(
            f"{sc.source}: {n_links} links; the paper's study (Table III, Figs. 3-7) is for 2 links; "
            "run it with flexarm simulate instead"
        )
    if progress:
        progress(f"scenario {sc.name!r} ({sc.source}, sha256 {sc.sha256[:12]}) -> {out}")
    t0 = time.perf_counter()
    study = run_study(sc, progress=progress, setup=setup)
    rows = table3(study)
    write_csv(out / "table3.csv", rows, list(rows[0]))
    write_text(out / "table3.md", table_markdown(study))
    figs = _figures(study, out)
    validation = _fig3(out / "fig3_validation.png")
    summary = {
        "scenario": {
            "name": study.scenario.name,
            "version": study.scenario.data["scenario"].get("version"),
            "source": study.scenario.source,
            "sha256": study.scenario.sha256,
            "plant_modes": list(setup.plant.arm.n_modes),
            "design_modes": list(setup.design.arm.n_modes),
            "P0_kg_m2": setup.P0.tolist(),
            "duration_s": setup.duration,
            "sample_rate_hz": setup.sample_rate,
        },
        "columns": {
            c: {**r.metrics, "run_seconds": r.seconds, "substeps": r.result.substeps}
            for c, r in study.runs.items()
        },
        "failed_columns": study.failed,
        "state_feedback": sfc_analysis(setup),
        "paper": {"table3": PAPER_TABLE3, "peak_link2_deflection_error_mm": PAPER_PEAK_DEFLECTION_MM},
        "fig3_validation": validation,
        "figures": ["fig3_validation.png", *figs],
        "versions": versions(),
        "wall_time_s": time.perf_counter() - t0,
    }
    write_text(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False, default=json_default))
    _report(study, out, summary)
    return study


_CAPTIONS = {
    "fig3_validation.png": "the identified model against the measured rig, held-out half of the record",
    "fig4_hub_tracking.png": "link-2 hub tracking; observer estimates against the true lumped disturbance",
    "fig5_tip_acceleration.png": "link-2 tip angular acceleration, one panel per column",
    "fig6_deflection_error.png": "link-2 tip deflection (its reference is 0)",
    "fig7_acceleration_error.png": "link-2 tip acceleration error",
}


def _report(study: StudyResult, out: Path, summary: dict[str, Any]) -> None:
    from .report import Section, write_report

    sf = summary["state_feedback"]
    v = summary["fig3_validation"]
    sections = [
        Section(
            "Table III: ours beside the paper's",
            text="RMSE of the hub angle error (deg) and of the tip acceleration error y'' - theta_d'' "
            "(rad/s^2), per link; the columns 'paper ...' are the paper's Table III. The SFC column "
            "was calibrated to the paper's (the disturbance amplitudes); the others are predictions.",
            table=table3(study),
        ),
        Section("Effort, chattering, deflection and estimation, per column", table=column_table(study)),
        *failed_sections(study),
        Section(
            "Model against the rig (Fig. 3)",
            text=f"Held-out window {v['window_s'][0]:.1f}-{v['window_s'][1]:.1f} s of {v['record']}, "
            "links 1 / 2: hub angle RMSE "
            + " / ".join(f"{x:.3f}" for x in v["hub_angle_rmse_deg"])
            + " deg, "
            "gauge deflection angle RMSE "
            + " / ".join(f"{x:.3f}" for x in v["deflection_angle_rmse_deg"])
            + " deg, current RMSE "
            + " / ".join(f"{x:.4f}" for x in v["current_rmse_A"])
            + " A.",
        ),
        Section("Figures", figures=[(out / f, _CAPTIONS.get(f, "")) for f in summary["figures"]]),
        Section(
            "State feedback: sampled-loop stability",
            text="Spectral radius of the exact 500 Hz sampled loop (below 1: stable), on the design "
            "model and on "
            "the truth plant, for the scenario's gains and four LQR designs, for the state and through "
            "the scenario's sensors; the slowest pole of that loop on the design model, log(z) fs (its "
            "poles, and the design model's eigenvalues on the measured state, in summary.json).",
            table=[
                {
                    "gains": k,
                    "spectral radius, design": d["sampled_spectral_radius_design"],
                    "spectral radius, truth": d["sampled_spectral_radius_truth"],
                    "slowest pole of the sampled loop on the design (1/s)": max(
                        e[0] for e in d["sampled_loop_poles_design_per_s"]
                    ),
                }
                for k, d in sf.items()
            ],
        ),
        Section(
            f"Scenario {study.scenario.name!r}",
            text=f"{study.scenario.source}, SHA-256 {study.scenario.sha256}",
            pre=study.scenario.text,
        ),
        Section("Versions", items=summary["versions"]),
    ]
    write_report(
        out / "report.html",
        "flexarm: the paper's simulation study reproduced",
        sections,
        subtitle="Sahu, Patra, Subudhi: SMO-based tip-tracking control of a 2-DOF serial flexible link "
        "manipulator.",
    )
