"""``flexarm init``, ``simulate`` and ``animate``: a user's own scenario, run and looked at."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .._outdir import output_dir
from ._args import add_budget, budget, not_a_folder, positive_finite, progress_naming


def _cmd_init(args: argparse.Namespace) -> int:
    from ..runs import init

    path = init(args.dir, force=args.force)
    print(f"wrote {path}: the paper's scenario, every key commented. Edit it, then run")
    print(f"  flexarm simulate {path} --out {Path(args.dir) / 'run'}")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    import time

    from ..runs import simulate_scenario

    t0 = time.perf_counter()
    limits = budget(args)
    with output_dir(args.out, command=args.command_line) as out:
        study = simulate_scenario(
            args.config, out, columns=args.column, progress=progress_naming(out, args.out), **limits
        )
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
    from ..runs import animate

    not_a_folder(args.result, "a saved result (COLUMN.npz, .mat or .csv of flexarm simulate)")
    positive_finite(args.magnify, "--magnify", "the deflection magnification")
    positive_finite(args.fps, "--fps", "frames per second")
    positive_finite(args.speed, "--speed", "simulated seconds per second")

    def bar(k: int, n: int) -> None:
        if k == n or k % 25 == 0:
            print(f"\r  frame {k}/{n}", end="" if k < n else "\n", file=sys.stderr, flush=True)

    out = animate(args.result, args.out, magnify=args.magnify, fps=args.fps, speed=args.speed, progress=bar)
    print(f"wrote {out} (deflection x{args.magnify:g})")
    return 0


def add_parsers(sub: Any) -> None:
    """Add this module's commands to the ``flexarm`` subparsers ``sub``."""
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
    add_budget(pz)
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
