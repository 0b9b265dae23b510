"""The ``flexarm`` command line.

Every command exits 0 on success, 2 on bad usage or bad input, 1 when a
computation or the machine failed (a divergence, a full disk), 130 on Ctrl-C
and 143 on SIGTERM, each with one line on standard error and no traceback
(see :mod:`flexarm._boundary`). A command's output folder (``--out``) is
replaced as a whole when it succeeds and left as it was when it does not
(see :mod:`flexarm._outdir`).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import shlex
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from . import __version__
from ._boundary import DEFAULT_MEMORY_HINT, run_command
from ._outdir import output_dir
from .errors import ConfigError
from .model import ArmModel
from .params import Arm, load_arm
from .presets import PRESETS, preset, preset_comments, preset_drives

__all__ = ["main"]

DEFAULT_PRESET = "quanser-2dsfl"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_arm_source(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "config", nargs="?", metavar="CONFIG.toml", help="an arm as a TOML file (see `flexarm params`)"
    )
    p.add_argument(
        "--preset",
        metavar="NAME",
        help=f"a named arm instead of a file: {', '.join(PRESETS)} (default {DEFAULT_PRESET})",
    )


def _add_rig_source(p: argparse.ArgumentParser, out_help: str) -> None:
    p.add_argument(
        "--data",
        metavar="FILE.csv",
        help="a rig record with its .json sidecar (default: the packaged Quanser run)",
    )
    p.add_argument("--arm", dest="config", metavar="CONFIG.toml", help="an arm as a TOML file")
    p.add_argument(
        "--preset", metavar="NAME", help=f"a named arm: {', '.join(PRESETS)} (default {DEFAULT_PRESET})"
    )
    p.add_argument("--out", required=True, metavar="DIR", help=out_help)


def _not_a_folder(path: str | None, flag: str, what: str) -> None:
    """A one-line ConfigError when an input file named by ``flag`` is a folder."""
    if path is not None and Path(path).is_dir():
        raise ConfigError(f"{flag}{path}: a folder, not {what}")


def _positive_finite(value: float, flag: str, what: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{flag} {value:g}: must be finite and > 0 ({what})")


def _arm_from_args(args: argparse.Namespace) -> tuple[Arm, str]:
    if args.config and args.preset:
        raise ConfigError("give either CONFIG.toml or --preset, not both")
    if args.config:
        return load_arm(args.config), args.config
    name = args.preset or DEFAULT_PRESET
    return preset(name), name


def _cmd_params(args: argparse.Namespace) -> int:
    if args.config:
        arm = load_arm(args.config)
        text = arm.to_toml()
    else:
        name = args.preset or DEFAULT_PRESET
        arm = preset(name)
        text = (
            f"# flexarm arm '{name}': edit and load with `flexarm modes THIS.toml`.\n"
            "# SI units throughout; each value's source is beside it.\n" + arm.to_toml(preset_comments(name))
        )
    sys.stdout.write(text)
    return 0


def _cmd_modes(args: argparse.Namespace) -> int:
    arm, source = _arm_from_args(args)
    theta2 = float(args.theta2)
    if not np.isfinite(theta2):
        raise ConfigError(f"--theta2 = {args.theta2}: must be a finite angle in rad")
    model = ArmModel(arm)
    theta = np.zeros(arm.n_links)
    if arm.n_links >= 2:
        theta[1] = theta2
    elif theta2 != 0.0:
        raise ConfigError(f"--theta2 = {theta2}: the arm has one link, so there is no theta2")
    ma = model.modal_analysis(theta)
    result = {
        "arm": source,
        "theta_rad": theta.tolist(),
        "links": [
            {
                "frequencies_hz": md.frequencies_hz.tolist(),
                "tip_mass_kg": md.tip_mass,
                "tip_inertia_kg_m2": md.tip_inertia,
            }
            for md in model.modes
        ],
        "locked_joints_hz": ma.locked_joints_hz.tolist(),
        "free_joints_hz": ma.free_joints_hz.tolist(),
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"arm: {source}   configuration: theta = {np.round(theta, 6).tolist()} rad")
    print("\nclamped-mass modes of each link (with the load it carries at its tip):")
    for i, md in enumerate(model.modes):
        f = ", ".join(f"{x:.4g}" for x in md.frequencies_hz) or "(rigid)"
        print(f"  link {i + 1}: {f} Hz   [tip load {md.tip_mass:.4g} kg, {md.tip_inertia:.4g} kg m^2]")
    print("\ncoupled arm:")
    print("  joints locked: " + (", ".join(f"{x:.4g}" for x in ma.locked_joints_hz) or "-") + " Hz")
    print("  joints free:   " + (", ".join(f"{x:.4g}" for x in ma.free_joints_hz) or "-") + " Hz")
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    from .rig import load_record
    from .validate import validate

    _not_a_folder(args.data, "--data ", "a rig record (FILE.csv with its .json sidecar)")
    with output_dir(args.out, command=args.command_line) as out:  # before any work: --out checked
        record = load_record(args.data)
        arm, source = _arm_from_args(args)
        if arm.n_links != 2:
            raise ConfigError(f"{source}: the rig record has 2 joints, the arm has {arm.n_links} links")
        # a preset carries its drives (the identified one: its hub friction); a file, the record's
        drives = None if args.config else preset_drives(source)
        summary = validate(record, arm, out, label=source, drives=drives)
    print(
        f"validation of {source} against {record.source} "
        f"({record.duration:.1f} s, {summary['samples']} samples)"
    )
    print(
        f"  simulation: {summary['simulation']['message']}, {summary['simulation']['substeps']} RK4 sub-steps"
    )
    print(f"{'':24}{'link 1':>12}{'link 2':>12}")
    for key, label in (
        ("hub_angle_rmse_deg", "hub angle RMSE (deg)"),
        ("deflection_angle_rmse_deg", "deflection RMSE (deg)"),
        ("current_rmse_A", "current RMSE (A)"),
        ("current_saturated_fraction", "current saturated"),
    ):
        v = summary[key]
        print(f"  {label:<22}{v[0]:>12.4g}{v[1]:>12.4g}")
    pk = summary["peak_deflection_angle_deg"]
    print(f"  {'peak deflection, rig':<22}{pk['measured'][0]:>12.4g}{pk['measured'][1]:>12.4g}")
    print(f"  {'peak deflection, sim':<22}{pk['simulated'][0]:>12.4g}{pk['simulated'][1]:>12.4g}")
    for j in (1, 2):
        r = summary["ringing"][f"link{j}"]
        for kind in ("measured", "simulated"):
            fs = [x["frequency_hz"] for x in r[kind]]
            zs = [x["damping_ratio"] for x in r[kind]]
            if fs:
                print(
                    f"  link {j} ringing, {kind:<9}: {np.median(fs):.3g} Hz, zeta {np.median(zs):.3g} "
                    f"(median of {len(fs)} steps)"
                )
    print(f"written: {args.out}/summary.json, {args.out}/validation.png")
    return 0


def _cmd_identify(args: argparse.Namespace) -> int:
    from ._io import write_text
    from .identify import held_out, identify
    from .rig import load_record

    if args.max_nfev < 1:
        raise ConfigError(
            f"--max-nfev {args.max_nfev}: must be a whole number >= 1 (least-squares evaluations)"
        )
    _not_a_folder(args.data, "--data ", "a rig record (FILE.csv with its .json sidecar)")
    with output_dir(args.out, command=args.command_line) as out:  # before the fit: a typo must not cost it
        record = load_record(args.data)
        arm, source = _arm_from_args(args)
        fit = (0.0, record.duration / 2)
        judge = (record.duration / 2, record.duration)
        print(
            f"identifying on {fit[0]:g}-{fit[1]:g} s of {record.source}, "
            f"judging on {judge[0]:g}-{judge[1]:g} s ...",
            flush=True,
        )
        res = identify(arm, record, fit_window=fit, max_nfev=args.max_nfev)
        print(res.table())
        before, after = held_out(arm, record, {}, judge), held_out(arm, record, res.values, judge)
        print(
            f"\nheld-out window {judge[0]:g}-{judge[1]:g} s"
            "        before (link 1, 2)        after (link 1, 2)"
        )
        for key, label in (
            ("hub_angle_rmse_deg", "hub angle RMSE (deg)"),
            ("deflection_angle_rmse_deg", "deflection RMSE (deg)"),
            ("current_rmse_A", "current RMSE (A)"),
        ):
            b, a = before[key], after[key]
            print(f"  {label:<26}{b[0]:>10.4g}{b[1]:>10.4g}      {a[0]:>10.4g}{a[1]:>10.4g}")
        for j in (1, 2):
            m = [x["frequency_hz"] for x in after["ringing"][f"link{j}"]["measured"]]
            s = [x["frequency_hz"] for x in after["ringing"][f"link{j}"]["simulated"]]
            if m and s:
                print(
                    f"  link {j} ringing: rig {np.median(m):.3g} Hz, model {np.median(s):.3g} Hz "
                    f"({100 * (np.median(s) / np.median(m) - 1):+.1f} %)"
                )
        doc = {
            **res.to_dict(),
            "arm": source,
            "held_out": {"window_s": list(judge), "before": before, "after": after},
        }
        write_text(out / "identified.json", json.dumps(doc, indent=2))
    print(f"written: {args.out}/identified.json")
    return 0


def _progress(staging: Path, out: str) -> Any:
    """Progress lines on stderr, naming the --out folder the user gave rather than its staging folder."""
    return lambda m: print(f"  {m}".replace(str(staging), out), file=sys.stderr)


_MEMORY_HINTS = {
    "simulate": "run fewer columns (--column), or a shorter scenario (periods) or a lower sample_rate_hz",
    "reproduce": "run a scenario file (--scenario) with fewer periods or a lower sample_rate_hz",
    "validate": "give a shorter rig record (--data)",
    "identify": "give a shorter rig record (--data)",
    "animate": "draw fewer frames: a lower --fps or a higher --speed",
    "sweep": "run fewer local processes (--workers), or fewer periods per case in the sweep's scenario",
    "sweep-report": "report a results file of fewer cases",
}


def _cmd_reproduce(args: argparse.Namespace) -> int:
    import time

    from .study import reproduce

    t0 = time.perf_counter()
    with output_dir(args.out, command=args.command_line) as out:
        study = reproduce(out, args.scenario, progress=_progress(out, args.out))
    rows = study.table()
    cols = list(rows[0])

    def txt(v: object) -> str:
        return "" if v is None else (f"{v:.4f}" if isinstance(v, float) else str(v))

    width = {c: max([len(c), 8] + [len(txt(r[c])) for r in rows]) for c in cols}
    print("Table III, ours beside the paper's:")
    print("  ".join(c.ljust(width[c]) if i == 0 else c.rjust(width[c]) for i, c in enumerate(cols)))
    for r in rows:
        cells = []
        for i, c in enumerate(cols):
            cells.append(txt(r[c]).ljust(width[c]) if i == 0 else txt(r[c]).rjust(width[c]))
        print("  ".join(cells))
    print(
        f"wrote table3.csv, table3.md, summary.json and Figs. 3-7 to {args.out} "
        f"in {time.perf_counter() - t0:.1f} s"
    )
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import ResultsStore, case_rows, case_values, check_execution, load_sweep, run_sweep

    spec = load_sweep(args.sweep)
    if args.case is not None:  # one case alone, printed, not stored
        values = case_values(spec, args.case)
        rows = case_rows(spec, args.case)
        print(
            json.dumps(
                {
                    "case_id": args.case,
                    "values": values,
                    "rows": [
                        {**r, "metrics": json.loads(r["metrics"]), "params": json.loads(r["params"])}
                        for r in rows
                    ],
                },
                indent=2,
            )
        )
        return 0
    if not args.out:
        raise ConfigError("--out RESULTS.sqlite is required (or --case ID to run one case alone)")
    check_execution(args.scheduler, args.workers)  # before the results file is made
    store = ResultsStore(args.out, spec)
    where = args.scheduler or f"{args.workers or os.cpu_count()} local processes"
    print(
        f"flexarm sweep: {spec.name!r}, {spec.cases} cases x {len(spec.columns)} columns "
        f"on {where} -> {args.out}",
        file=sys.stderr,
    )
    try:
        counts = run_sweep(
            spec, store, scheduler=args.scheduler, workers=args.workers, progress=not args.quiet
        )
    except KeyboardInterrupt:
        n = len(store.done_cases(spec.columns))
        print(
            f"flexarm sweep: interrupted; {n} of {spec.cases} cases are stored in {args.out}; "
            "run the same command again to resume",
            file=sys.stderr,
        )
        return 130
    finally:
        store.close()
    print(
        f"flexarm sweep: {counts['ran']} cases run, {counts['skipped']} already stored; "
        f"{args.out} holds all {spec.cases}",
        file=sys.stderr,
    )
    return 0


def _cmd_dask_config(args: argparse.Namespace) -> int:
    from .sweep import DASK_WORKER_CONFIG_FILE

    sys.stdout.write(DASK_WORKER_CONFIG_FILE.read_text(encoding="utf-8"))
    return 0


def _cmd_sweep_report(args: argparse.Namespace) -> int:
    from .sweep import ResultsStore, report

    if args.worst < 0:
        raise ConfigError(f"--worst {args.worst}: must be >= 0 (the number of worst cases listed)")
    _not_a_folder(args.results, "", "a results file (RESULTS.sqlite of flexarm sweep)")
    store = ResultsStore(args.results)
    try:
        with output_dir(args.out, command=args.command_line) as out:
            rep = report(store, out, worst=args.worst)
    finally:
        store.close()
    print(rep["markdown"])
    print(
        "\nworst cases (re-run one alone with the command in worst_cases.csv); "
        f"figures and tables in {args.out}"
    )
    for w in rep["worst"][:5]:
        print(
            f"  case {w['case_id']:>5} {w['column']:<22} {w['status']:<9} "
            f"hub RMSE {w['hub_rmse_max_deg'] or float('nan'):.3f} deg   {w['rerun']}"
        )
    return 0


def _cmd_init(args: argparse.Namespace) -> int:
    from .runs import init

    path = init(args.dir, force=args.force)
    print(f"wrote {path}: the paper's scenario, every key commented. Edit it, then run")
    print(f"  flexarm simulate {path} --out {Path(args.dir) / 'run'}")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    import time

    from .runs import simulate_scenario

    t0 = time.perf_counter()
    with output_dir(args.out, command=args.command_line) as out:
        study = simulate_scenario(args.config, out, columns=args.column, progress=_progress(out, args.out))
    print(f"{'column':<22}" + "".join(f"  hub RMSE {j + 1} (deg)" for j in range(study.setup.plant.n_links)))
    for c, run in study.runs.items():
        print(f"{c:<22}" + "".join(f"  {x:>17.4f}" for x in run.metrics["hub_angle_rmse_deg"]))
    for c, why in study.failed.items():
        print(f"{c:<22}  {why}")
    print(
        f"wrote each column's .csv/.mat/.npz, metrics.json, plots and report.html to {args.out} "
        f"in {time.perf_counter() - t0:.1f} s"
    )
    return 0


def _cmd_animate(args: argparse.Namespace) -> int:
    from .runs import animate

    _not_a_folder(args.result, "", "a saved result (COLUMN.npz, .mat or .csv of flexarm simulate)")
    _positive_finite(args.magnify, "--magnify", "the deflection magnification")
    _positive_finite(args.fps, "--fps", "frames per second")
    _positive_finite(args.speed, "--speed", "simulated seconds per second")

    def bar(k: int, n: int) -> None:
        if k == n or k % 25 == 0:
            print(f"\r  frame {k}/{n}", end="" if k < n else "\n", file=sys.stderr, flush=True)

    out = animate(args.result, args.out, magnify=args.magnify, fps=args.fps, speed=args.speed, progress=bar)
    print(f"wrote {out} (deflection x{args.magnify:g})")
    return 0


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="flexarm", description="Model, simulate and control planar flexible-link arms.")
    p.add_argument("--version", action="version", version=f"flexarm {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    pp = sub.add_parser(
        "params",
        help="print an arm's parameters as an editable TOML file",
        description="Print an arm as TOML (SI units), with each preset value's source.",
    )
    _add_arm_source(pp)
    pp.set_defaults(func=_cmd_params)

    pm = sub.add_parser(
        "modes",
        help="mode frequencies of each link and of the coupled arm (Hz)",
        description="Each link's clamped-mass mode frequencies, and the coupled "
        "arm's natural frequencies about theta1 = 0, theta2 = RAD with "
        "the joints locked and free (rigid-body zeros left out). Hz.",
    )
    _add_arm_source(pm)
    pm.add_argument(
        "--theta2",
        default=0.0,
        type=float,
        metavar="RAD",
        help="joint 2 angle of the configuration, rad (default 0)",
    )
    pm.add_argument("--json", action="store_true", help="print JSON instead of a table")
    pm.set_defaults(func=_cmd_modes)

    pv = sub.add_parser(
        "validate",
        help="replay a measured rig experiment in simulation and compare (RMSE, ringing, figures)",
        description="Replay the recorded experiment (controller, references, sensors) on an arm and "
        "compare with the measurement: RMSE of hub angles (deg), gauge deflection angles (deg) "
        "and currents (A), peak deflections, ringing frequency (Hz) and damping after each step.",
    )
    _add_rig_source(pv, "folder for summary.json and validation.png")
    pv.set_defaults(func=_cmd_validate)

    pi = sub.add_parser(
        "identify",
        help="fit friction, damping and inertias to a rig record (first half), judge on the second half",
        description="Least-squares identification of what the rig does not tell (hub friction, modal "
        "damping, hub-2 housing inertia, hub inertia scales) on the first half of a record; the "
        "result is judged on the second half and written to DIR/identified.json.",
    )
    _add_rig_source(pi, "folder for identified.json")
    pi.add_argument("--max-nfev", type=int, default=40, help="least-squares evaluations (default 40)")
    pi.set_defaults(func=_cmd_identify)

    from .observers import REGISTRY

    pr = sub.add_parser(
        "reproduce",
        help="reproduce the paper's simulation study: Table III, Figs. 3-7, summary.json",
        description="Run the SFC alone and with each observer of a scenario (default: the packaged "
        "'paper' scenario; observer kinds: " + ", ".join(sorted(REGISTRY)) + ") and write "
        "table3.csv, table3.md (hub angle error RMSE in deg, tip acceleration error RMSE in "
        "rad/s^2, beside the paper's), summary.json (every metric, the scenario's hash) and "
        "fig3_validation.png ... fig7_acceleration_error.png to DIR.",
    )
    pr.add_argument(
        "--scenario",
        default="paper",
        metavar="NAME|FILE.toml",
        help="a packaged scenario (paper) or a scenario file (default paper)",
    )
    pr.add_argument("--out", default="results", metavar="DIR", help="output folder (default ./results)")
    pr.set_defaults(func=_cmd_reproduce)

    pn = sub.add_parser(
        "init",
        help="write a commented starting scenario (the paper's) to edit",
        description="Write DIR/scenario.toml: the packaged paper scenario with every key commented "
        "(units in the key names; reference: docs/scenario-reference.md). Refuses to overwrite.",
    )
    pn.add_argument("dir", metavar="DIR", help="folder for scenario.toml (created)")
    pn.add_argument("--force", action="store_true", help="overwrite an existing scenario.toml")
    pn.set_defaults(func=_cmd_init)

    pz = sub.add_parser(
        "simulate",
        help="run a scenario file: results (.csv/.mat/.npz), metrics, plots, report.html",
        description="Run every column of a scenario file (the SFC alone and with each observer; "
        "see `flexarm init`) and write, per column, its time series as COLUMN.csv, COLUMN.mat and "
        "COLUMN.npz (SI units: rad, m, A, N m, s), plus metrics.json (hub RMSE in deg, deflections "
        "in mm, currents in A, chattering in A/s), hub_angles.png, tip_deflections.png, currents.png, "
        "disturbance_estimates.png and report.html.",
    )
    pz.add_argument("config", metavar="CONFIG.toml", help="a scenario file (flexarm init writes one)")
    pz.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    pz.add_argument(
        "--column",
        action="append",
        metavar="NAME",
        help="run only this column (repeatable; default all, e.g. SFC, SFC+SMO)",
    )
    pz.set_defaults(func=_cmd_simulate)

    pa = sub.add_parser(
        "animate",
        help="animate a saved run as a GIF (or MP4 with ffmpeg): the arm to scale, deflection magnified",
        description="Draw a saved run (COLUMN.npz, .mat or .csv from flexarm simulate) frame by frame: "
        "the arm to scale in metres, its deflections magnified by --magnify (stated in the title), "
        "the reference arm (rigid, at the reference hub angles) ghosted in grey behind.",
    )
    pa.add_argument("result", metavar="RESULT", help="a saved SimulationResult (.npz, .mat or .csv)")
    pa.add_argument("--out", required=True, metavar="FILE.gif", help=".gif, or .mp4 where ffmpeg is present")
    pa.add_argument("--magnify", type=float, default=20.0, help="deflection magnification (default 20)")
    pa.add_argument("--fps", type=float, default=25.0, help="frames per second of the file (default 25)")
    pa.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second (default 1)")
    pa.set_defaults(func=_cmd_animate)

    from .sweep import DISTRIBUTIONS, PARAMETERS

    ps = sub.add_parser(
        "sweep",
        help="robustness sweep: many cases of a scenario, on local processes or a Dask cluster, into SQLite",
        description="Run every case of a sweep file (parameters: " + ", ".join(PARAMETERS) + "; "
        "distributions: " + ", ".join(DISTRIBUTIONS) + ") for each column and store one row per case "
        "and column in RESULTS.sqlite, committed as cases finish. Re-running the same command "
        "resumes; a results file of another sweep file is refused.",
    )
    ps.add_argument("sweep", metavar="SWEEP.toml", help="the sweep file (see flexarm.sweep)")
    ps.add_argument("--out", metavar="RESULTS.sqlite", help="results file (created, or resumed)")
    ps.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a dask.distributed scheduler, tcp://host:port (default: local processes)",
    )
    ps.add_argument("--workers", type=int, metavar="N", help="local processes (default: the number of cores)")
    ps.add_argument(
        "--case", type=int, metavar="ID", help="run this one case alone and print its metrics as JSON"
    )
    ps.add_argument("--quiet", action="store_true", help="no progress bar")
    ps.set_defaults(func=_cmd_sweep)

    pq = sub.add_parser(
        "sweep-report",
        help="summary table, distributions and worst cases of a sweep's results",
        description="Per column: median, 95th percentile and worst hub-angle RMSE (deg) per link and "
        "the failure count; box plots of the RMSE per column; RMSE against each varied parameter; "
        "the worst cases with the command that re-runs each alone. Written to DIR.",
    )
    pq.add_argument("results", metavar="RESULTS.sqlite")
    pq.add_argument("--out", required=True, metavar="DIR")
    pq.add_argument("--worst", type=int, default=10, metavar="N", help="worst cases listed (default 10)")
    pq.set_defaults(func=_cmd_sweep_report)

    pk = sub.add_parser(
        "dask-config",
        help="print the Dask settings for a cluster that runs sweeps (YAML)",
        description="Print the Dask settings that keep Dask's own bookkeeping out of a sweep's way "
        "(each explained in the file). Results are the same without them, only slower. Install on "
        "every scheduler and worker machine before they start: "
        "flexarm dask-config > ~/.config/dask/flexarm.yaml",
    )
    pk.set_defaults(func=_cmd_dask_config)
    return p


def _show_warning(command: str, message: Warning | str, *args: Any, **kw: Any) -> None:
    """A warning as one line on stderr, like the errors (no source line, no file name)."""
    print(f"flexarm {command}: warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    words = list(sys.argv[1:] if argv is None else argv)
    args.command_line = shlex.join(["flexarm", *words])  # recorded in an output folder's manifest

    def command() -> int:
        with warnings.catch_warnings():
            warnings.showwarning = functools.partial(_show_warning, args.command)
            return int(args.func(args))

    return run_command(
        f"flexarm {args.command}",
        command,
        argv=words,
        memory_hint=_MEMORY_HINTS.get(args.command, DEFAULT_MEMORY_HINT),
    )


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
