"""A user's own scenario, run and looked at: ``flexarm init``, ``flexarm simulate``, ``flexarm animate``.

* :func:`init` writes a commented starting scenario (the paper's) to edit.
* :func:`simulate_scenario` runs every column of a scenario file (or the
  chosen ones) and writes each run's time series (``COLUMN.csv``, ``.mat``,
  ``.npz``; see :meth:`flexarm.SimulationResult.save`), ``metrics.json``,
  the standard plots and ``report.html``.
* :func:`animate` draws a saved run: the arm to scale, its deflection
  magnified by a stated factor, the reference arm ghosted behind.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._io import atomic, json_default, save_figure, versions, writable_dir, write_text
from .errors import ConfigError
from .model import ArmModel
from .params import arm_from_dict
from .scenario import load_scenario
from .simulate import SimulationResult
from .study import StudyResult, column_table, failed_sections, run_study

__all__ = ["animate", "arm_points", "init", "simulate_scenario"]

FloatArray = NDArray[np.float64]


def init(out_dir: str | Path, *, force: bool = False) -> Path:
    """Write ``out_dir/scenario.toml``: the paper's scenario, commented, to edit. Returns its path."""
    out = writable_dir(out_dir, "DIR")
    path = out / "scenario.toml"
    if path.exists() and not force:
        raise ConfigError(f"{path} exists; edit it, or give --force to overwrite it")
    text = resources.files("flexarm").joinpath("data", "scenarios", "paper.toml").read_text()
    head = (
        "# A flexarm scenario, written by `flexarm init`: the paper's study, to edit.\n"
        "# Run it: flexarm simulate scenario.toml --out run/   (every key: docs/scenario-reference.md,\n"
        "# or python -m flexarm.scenario). Observer kinds: eso, smo, super-twisting.\n#\n"
    )
    return write_text(path, head + text)


def _plots(study: StudyResult, out: Path) -> list[str]:
    import matplotlib.pyplot as plt

    N = study.setup.plant.n_links
    first = next(iter(study.runs.values()))
    t = first.result.t
    specs: list[tuple[str, str, str, Callable[[Any, int], FloatArray | None]]] = [
        ("hub_angles.png", "hub angle (deg)", "Hub angles", lambda r, j: np.degrees(r.result.q[:, j])),
        (
            "tip_deflections.png",
            "tip deflection (mm)",
            "Tip deflections",
            lambda r, j: 1e3 * r.signals["tip_deflection"][:, j],
        ),
        ("currents.png", "current (A)", "Motor currents", lambda r, j: r.result.current[:, j]),
    ]
    if any("d_hat" in r.result.estimates for r in study.runs.values()):
        specs.append(
            (
                "disturbance_estimates.png",
                "d, d_hat (N m)",
                "Disturbance estimates (lines) and the true lumped disturbance (black)",
                lambda r, j: r.result.estimates["d_hat"][:, j] if "d_hat" in r.result.estimates else None,
            )
        )
    names = []
    for fname, ylabel, title, fn in specs:
        fig, axes = plt.subplots(N, 1, figsize=(9, 2.2 + 2.2 * N), sharex=True, squeeze=False)
        for j in range(N):
            ax = axes[j, 0]
            if fname == "hub_angles.png":
                ax.plot(t, np.degrees(first.result.reference[:, j]), "k--", lw=0.9, label="reference")
            if fname == "disturbance_estimates.png":
                ax.plot(
                    t,
                    first.signals["lumped_disturbance"][:, j],
                    "k",
                    lw=0.9,
                    alpha=0.7,
                    label=f"true d ({next(iter(study.runs))})",
                )
            for i, (c, run) in enumerate(study.runs.items()):
                y = fn(run, j)
                if y is not None:
                    ax.plot(t, y, color=f"C{i}", lw=0.8, label=c)
            ax.set_ylabel(f"link {j + 1}: {ylabel}")
            ax.grid(alpha=0.3)
        axes[0, 0].set_title(title)
        axes[0, 0].legend(fontsize=8, ncol=3)
        axes[-1, 0].set_xlabel("time (s)")
        save_figure(fig, out / fname)
        names.append(fname)
    return names


def simulate_scenario(
    config: str | Path,
    out_dir: str | Path,
    columns: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
    *,
    max_memory: float | None = None,
    max_steps: float | None = None,
) -> StudyResult:
    """Run a scenario file and write results, metrics, plots and ``report.html`` to ``out_dir``.

    ``max_memory`` (bytes) and ``max_steps`` (RK4 steps) override the work budget the scenario is
    checked against before any work (:func:`flexarm.scenario.check_work`).
    """
    import matplotlib

    matplotlib.use("Agg")
    sc = load_scenario(config)
    setup = sc.build(max_memory=max_memory, max_steps=max_steps)  # every error in the file before any work
    if columns:
        for c in columns:
            if c not in setup.controllers:
                from .errors import unknown_choice

                raise unknown_choice("controller column", c, setup.controllers)
    out = writable_dir(out_dir)
    t0 = time.perf_counter()
    study = run_study(sc, columns=columns, progress=progress, setup=setup)
    files = []
    lib_versions = versions()
    for c, run in study.runs.items():
        for ext in (".npz", ".mat", ".csv"):
            run.result.save(out / f"{c}{ext}")
            files.append(f"{c}{ext}")
    metrics = {
        "scenario": {"name": sc.name, "source": sc.source, "sha256": sc.sha256},
        "columns": {c: {**r.metrics, "run_seconds": r.seconds} for c, r in study.runs.items()},
        "failed_columns": study.failed,
        "versions": lib_versions,
        "wall_time_s": time.perf_counter() - t0,
    }
    write_text(out / "metrics.json", json.dumps(metrics, indent=2, allow_nan=False, default=json_default))
    figs = _plots(study, out)
    from .report import Section, write_report

    write_report(
        out / "report.html",
        f"flexarm: scenario {sc.name!r}",
        [
            Section("Metrics per column and link", table=column_table(study)),
            *failed_sections(study),
            Section("Figures", figures=[(out / f, f.removesuffix(".png").replace("_", " ")) for f in figs]),
            Section(
                "Files",
                text="Each run's time series, loadable with flexarm.SimulationResult.load: "
                + ", ".join(files)
                + "; every metric in metrics.json.",
            ),
            Section(f"Scenario {sc.name!r}", text=f"{sc.source}, SHA-256 {sc.sha256}", pre=sc.text),
            Section("Versions", items=lib_versions),
        ],
        subtitle=f"{len(study.runs)} columns, {setup.duration:g} s at {setup.sample_rate:g} Hz.",
    )
    return study


def arm_points(model: ArmModel, q: FloatArray, magnify: float = 1.0, n_points: int = 30) -> list[FloatArray]:
    """Centre-line points (n_points, 2) of each link at coordinates q, m, deflections times ``magnify``.

    The kinematics of docs/design.md, section 2: link i's frame turns by theta_1 + ... +
    theta_i plus the (magnified) tip slopes of the links before it and starts
    at the tip of link i-1.
    """
    N = model.n_links
    base = np.zeros(2)
    angle = 0.0
    out = []
    for i in range(N):
        angle += q[i]
        ln = model.arm.links[i].length
        x = np.linspace(0.0, ln, n_points)
        sl = model.mode_slice(i)
        d = np.asarray(q[sl], dtype=float) * magnify
        if d.size:
            w = model.modes[i].shape(x) @ d
            slope = float(model.modes[i].shape(ln, 1) @ d)
        else:
            w, slope = np.zeros_like(x), 0.0
        c, s = np.cos(angle), np.sin(angle)
        pts = base + np.column_stack([c * x - s * w, s * x + c * w])
        out.append(pts)
        base = pts[-1]
        angle += slope
    return out


def _save_gif(fig: Any, draw: Callable[[int], list[Any]], frames: list[int], path: Path, fps: int) -> None:
    """Frames blitted over a background drawn once (axes, grid, labels), quantised to one palette.

    A full matplotlib redraw per frame (FuncAnimation with PillowWriter) costs about 0.2 s a
    frame here, almost all of it in tick labels; blitting only the moving artists is ~20x faster.
    """
    from PIL import Image

    artists = draw(frames[0])
    for a in artists:
        a.set_visible(False)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    for a in artists:
        a.set_visible(True)
    palette: Any = None

    def images() -> Any:
        nonlocal palette
        for k in frames:
            fig.canvas.restore_region(background)
            for a in draw(k):
                fig.draw_artist(a)
            fig.canvas.blit(fig.bbox)
            img = Image.frombuffer(
                "RGBA", fig.canvas.get_width_height(), bytes(fig.canvas.buffer_rgba())
            ).convert("RGB")
            if palette is None:
                palette = img.quantize(colors=64)
            yield img.quantize(palette=palette)

    it = images()
    first = next(it)
    first.save(path, format="GIF", save_all=True, append_images=it, duration=int(round(1000 / fps)), loop=0)


def animate(
    result_path: str | Path,
    out_path: str | Path,
    *,
    magnify: float = 20.0,
    fps: float = 25.0,
    speed: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Animate a saved run (.npz, .mat or .csv of :meth:`SimulationResult.save`) to a GIF or MP4.

    ``magnify`` scales the drawn deflections (stated in the title); ``fps``
    frames per second of the file; ``speed`` simulated seconds per second.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    if not magnify > 0:
        raise ConfigError(f"--magnify {magnify}: must be > 0")
    if not (fps > 0 and speed > 0):
        raise ConfigError(f"--fps {fps}, --speed {speed}: must be > 0")
    out = Path(out_path)
    ext = out.suffix.lower()
    if ext not in (".gif", ".mp4"):
        raise ConfigError(f"--out {out}: give a .gif or .mp4 file")
    if ext == ".mp4" and not animation.FFMpegWriter.isAvailable():
        raise ConfigError(f"--out {out}: no ffmpeg found for .mp4; give a .gif instead")
    writable_dir(out.parent, "--out")
    res = SimulationResult.load(result_path)
    if res.t.size < 2:
        raise ConfigError(f"{result_path}: {res.t.size} sample(s); an animation needs at least 2")
    arm_cfg = res.config.get("arm")
    if not arm_cfg:
        raise ConfigError(f"{result_path}: no arm recorded in this result (saved by an older flexarm?)")
    model = ArmModel(arm_from_dict(arm_cfg, source=str(result_path)))
    N = model.n_links
    reach = sum(ln.length for ln in model.arm.links)
    step = max(1, int(round(speed / (fps * (res.t[1] - res.t[0])))))
    frames = list(range(0, res.t.size, step))
    fig, ax = plt.subplots(figsize=(5.5, 5.5), dpi=90)
    ax.set_xlim(-1.1 * reach, 1.1 * reach)
    ax.set_ylim(-1.1 * reach, 1.1 * reach)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ref_lines = [
        ax.plot([], [], color="0.75", lw=3, alpha=0.6, label="reference (rigid)" if i == 0 else None)[0]
        for i in range(N)
    ]
    lines = [ax.plot([], [], color=f"C{i}", lw=2.5, label=f"link {i + 1}")[0] for i in range(N)]
    joints = ax.plot([], [], "ko", ms=5)[0]
    title = fig.text(0.5, 0.95, "", ha="center", va="top", fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    qref = np.zeros(model.n_coordinates)
    number = {k: i + 1 for i, k in enumerate(frames)}  # for the progress report

    def draw(k: int) -> list[Any]:
        pts = arm_points(model, res.q[k], magnify)
        qref[:N] = res.reference[k]
        ref = arm_points(model, qref, 1.0)
        for ln, p in zip(lines, pts):
            ln.set_data(p[:, 0], p[:, 1])
        for ln, p in zip(ref_lines, ref):
            ln.set_data(p[:, 0], p[:, 1])
        jx = [0.0] + [p[-1, 0] for p in pts[:-1]]
        jy = [0.0] + [p[-1, 1] for p in pts[:-1]]
        joints.set_data(jx, jy)
        title.set_text(
            f"t = {res.t[k]:5.2f} s   deflection x{magnify:g}   {res.config.get('controller', '')}"
        )
        if progress:
            progress(number[k], len(frames))
        return [*ref_lines, *lines, joints, title]  # the reference drawn first: behind

    ifps = max(1, int(round(fps)))
    try:
        with atomic(out) as tmp:
            if ext == ".mp4":
                anim = animation.FuncAnimation(fig, draw, frames=frames, blit=False)
                anim.save(str(tmp), writer=animation.FFMpegWriter(fps=ifps))
            else:
                _save_gif(fig, draw, frames, tmp, ifps)
    finally:
        plt.close(fig)
    return out
