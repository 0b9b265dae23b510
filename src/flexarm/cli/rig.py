"""``flexarm validate`` and ``flexarm identify``: an arm against a measured rig record."""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from .._outdir import output_dir
from ..errors import ConfigError
from ..presets import preset_drives
from ._args import add_rig_source, arm_from_args, not_a_folder

_RECORD = "a rig record (FILE.csv with its .json sidecar)"


def _cmd_validate(args: argparse.Namespace) -> int:
    from ..rig import load_record
    from ..validate import validate

    not_a_folder(args.data, _RECORD, "--data")
    with output_dir(args.out, command=args.command_line) as out:  # before any work: --out checked
        record = load_record(args.data)
        arm, source = arm_from_args(args)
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
    from .._io import write_text

    if args.max_nfev < 1:
        raise ConfigError(
            f"--max-nfev {args.max_nfev}: must be a whole number >= 1 (least-squares evaluations)"
        )
    not_a_folder(args.data, _RECORD, "--data")
    with output_dir(args.out, command=args.command_line) as out:  # before the fit: a typo must not cost it
        doc = _identify(args)
        write_text(out / "identified.json", json.dumps(doc, indent=2))
    print(f"written: {args.out}/identified.json")
    return 0


def _identify(args: argparse.Namespace) -> dict[str, Any]:
    """Fit on the record's first half, judge on its second, print both; the identified.json document."""
    from ..identify import held_out, identify
    from ..rig import load_record

    record = load_record(args.data)
    arm, source = arm_from_args(args)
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
    print(f"\nheld-out window {judge[0]:g}-{judge[1]:g} s        before (link 1, 2)        after (link 1, 2)")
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
    return {
        **res.to_dict(),
        "arm": source,
        "held_out": {"window_s": list(judge), "before": before, "after": after},
    }


def add_parsers(sub: Any) -> None:
    """Add this module's commands to the ``flexarm`` subparsers ``sub``."""
    pv = sub.add_parser(
        "validate",
        help="replay a measured rig experiment in simulation and compare (RMSE, ringing, figures)",
        description="Replay the recorded experiment (controller, references, sensors) on an arm and "
        "compare with the measurement: RMSE of hub angles (deg), gauge deflection angles (deg) "
        "and currents (A), peak deflections, ringing frequency (Hz) and damping after each step.",
    )
    add_rig_source(pv, "folder for summary.json and validation.png")
    pv.set_defaults(func=_cmd_validate)

    pi = sub.add_parser(
        "identify",
        help="fit friction, damping and inertias to a rig record (first half), judge on the second half",
        description="Least-squares identification of what the rig does not tell (hub friction, modal "
        "damping, hub-2 housing inertia, hub inertia scales) on the first half of a record; the "
        "result is judged on the second half and written to DIR/identified.json.",
    )
    add_rig_source(pi, "folder for identified.json")
    pi.add_argument("--max-nfev", type=int, default=40, help="least-squares evaluations (default 40)")
    pi.set_defaults(func=_cmd_identify)
