"""``flexarm validate`` and ``flexarm identify``: an arm against a measured rig record."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any, Literal

import numpy as np

from .._outdir import output_dir
from ..errors import ConfigError
from ..identify import BOOTSTRAP_RESAMPLES, RESTART_SCALE
from ..presets import preset_hardware
from ._args import add_rig_source, arm_from_args, not_a_folder

_RECORD = "a rig record (FILE.csv with its .json sidecar)"


#: What ``flexarm validate`` replays without --arm or --preset: the identified rigs (each packaged record
#: on its own rig's identification; another record on the rig its sidecar names or shares its
#: source with, :func:`flexarm.identify.record_rig`, else on the 2022 LQR rig's).
VALIDATE_PRESET = "quanser-2dsfl-identified"


def _held_hub_hz_text(hh: dict[str, Any], kind: Literal["measured", "simulated"]) -> str:
    """A held-hub ringing frequency as printed, Hz: the median over the holds and the span of the
    holds' own estimates (a wide span is a weak band: flexarm.validate.hold_ringing)."""
    f = hh[f"{kind}_hz"]
    return f"{hh[f'median_{kind}_hz']:.3g} Hz (holds {min(f):.2f}-{max(f):.2f})"


def _cmd_validate(args: argparse.Namespace) -> int:
    from ..identify import bound_table, held_values, record_rig
    from ..presets import IDENTIFIED_RIGS, identified_values, preset, rig_values
    from ..validate import goal_matrix_markdown, rig_sensors, validate_records

    for p in args.data or []:
        not_a_folder(p, _RECORD, "--data")
    defaulted = not args.config and not args.preset
    if defaulted:  # by default each record on its rig's identified model
        args.preset = VALIDATE_PRESET
    with output_dir(args.out, command=args.command_line) as out:  # before any work: --out checked
        records = _records(args.data)
        arm, source = arm_from_args(args)
        if arm.n_links != 2:
            raise ConfigError(f"{source}: the rig record has 2 joints, the arm has {arm.n_links} links")
        cases = []
        arms = []  # the plant of each case, named
        for record in records:
            name = source
            rig = record_rig(record) if not args.config and source in IDENTIFIED_RIGS else None
            if rig is not None and (defaulted or rig.packaged):
                # each packaged record with its own rig's identification; by default, another
                # record with the rig its sidecar names or shares its source with
                name = rig.rig
                if not rig.packaged:
                    print(f"{record.source}: replayed on {name} ({rig.why})", flush=True)
            elif rig is not None and rig.rig != name:
                print(
                    f"{record.source}: replayed on {name}, as asked; {rig.why}, which makes it a record of "
                    f"{rig.rig}",
                    flush=True,
                )
            a = arm if name == source else preset(name)
            # a preset carries its drives (the identified ones: torque scale, LuGre hubs) and gauge
            # elements (scale, low-pass); a file, the record's drives and sensors
            hw = None if args.config else preset_hardware(name)
            drives = None if hw is None else hw.drives
            sensors = None if hw is None else rig_sensors(record).with_gauges_of(hw.sensors)
            cases.append((record, a, drives, sensors))
            arms.append(name)
            if defaulted and rig is None:
                others = " or ".join(f"--preset {n}" for n in IDENTIFIED_RIGS if n != name)
                print(
                    f"{record.source}: not a packaged record, so replayed on {name} (the default); "
                    f"another rig's identification: {others}",
                    flush=True,
                )
        params: list[dict[str, Any]] = []
        judged: list[tuple[str, dict[str, Any]]] = []
        if not args.config and source in IDENTIFIED_RIGS:
            ident = identified_values()
            judged = _packaged_judgement(records, ident)
            for name, tag in IDENTIFIED_RIGS.items():
                # the fitted values, then what this rig documents and the fit held (its own bound row)
                v = rig_values(ident["values"], tag) | held_values(tag)
                bounds = {r["parameter"].split(" (")[0]: r for r in bound_table([tag])}
                for k, x in v.items():
                    b = bounds.get(f"{k}@{tag}", bounds.get(k, {}))
                    sig = ident["sigma"].get(k, ident["sigma"].get(f"{k}@{tag}"))
                    params.append(
                        {
                            "rig": name,
                            "parameter": k,
                            "value": x,
                            "1-sigma (bootstrap)": sig,
                            "unit": b.get("unit", ""),
                            "bound": b.get("bound", ""),
                            "source": b.get("source", ""),
                        }
                    )
        summaries = validate_records(cases, out, label=arms, parameters=params, judged=judged)
    for name, (record, *_rest) in zip(arms, cases):
        summary = summaries[record.source]
        n = summary["samples"]
        print(f"validation of {record.source}: {name} ({record.duration:.1f} s, {n} samples)")
        print(
            f"  simulation: {summary['simulation']['message']}, "
            f"{summary['simulation']['substeps']} RK4 sub-steps"
        )
        for j, t0 in enumerate(summary["gauge_not_live_s"]):
            if t0 > 0 and not np.isfinite(summary["deflection_angle_rmse_deg"][j]):
                print(f"  gauge {j + 1} reads exactly 0 throughout (never live): no deflection RMSE for it")
            elif t0 > 0:
                print(
                    f"  gauge {j + 1} reads exactly 0 for the first {t0:.3f} s (not live yet): the "
                    "model's reads 0 there too, and the deflection RMSE starts after"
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
                        f"  link {j} free ringing, {kind:<9}: {np.median(fs):.3g} Hz, zeta "
                        f"{np.median(zs):.3g} (median of {len(fs)} outer-joint edges)"
                    )
        hh = summary.get("held_hub_ringing")
        if hh:
            band = f"{hh['band_hz'][0]:g}-{hh['band_hz'][1]:g} Hz"
            meas = f"{_held_hub_hz_text(hh, 'measured')} at {hh['median_measured_rms_deg']:.2g} deg RMS"
            sim = f"{_held_hub_hz_text(hh, 'simulated')} at {hh['median_simulated_rms_deg']:.2g} deg RMS"
            print(
                f"  link {hh['link']} held-hub ringing (raw gauge, {band}): measured {meas}, simulated {sim} "
                f"(medians of {len(hh['measured_hz'])} holds)"
                + (
                    "; the record's gauge low-pass taken as the replay's (its sidecar names none)"
                    if hh.get("record_gauge_chain") == "replay"
                    else ""
                )
            )
    print("\ngoals (link 1 / link 2):")
    print(goal_matrix_markdown({f"{k} (whole record)": v["goals"] for k, v in summaries.items()}))
    for title, rows in judged:
        print(f"{title} (link 1 / link 2):")
        print(goal_matrix_markdown(rows))
    # validate_records draws a record's holds where it has the held-hub metric (the same raw readings)
    holds = ", holds-*.png" if any(s.get("held_hub_ringing") for s in summaries.values()) else ""
    print(
        f"written: {args.out}/summary.json, goals.md, goals.csv, validation*.png, spectra-*.png{holds}, "
        "report.html"
    )
    return 0


def _packaged_judgement(records: list[Any], ident: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """The packaged identification's (``ident``, :func:`flexarm.presets.identified_values`) judgement
    on what it did not fit (issue 13's goal matrices),
    recomputed here from its values where ``records`` hold every record it was fitted on, data and
    all: (title, goal rows) for the second halves replayed from rest and across records, then for
    the second halves replayed from each record's start (:func:`flexarm.identify.judged_matrices`);
    else none. About 6 replays (a few seconds)."""
    from ..identify import PACKAGED_RECORDS, judged_matrices, record_tag
    from ..presets import PRESETS, preset

    prov = ident.get("provenance", {})
    arm = prov.get("arm", "quanser-2dsfl")
    if arm not in PRESETS:  # fitted on a user's arm: not one to replay here
        return []

    # record_tag knows a packaged record by its name and its data (other data under its name is not it)
    fitted = [t for t in PACKAGED_RECORDS if any(k.endswith(f"@{t}") for k in ident["values"])]
    given = {record_tag(r): r for r in records}
    if not fitted or any(t not in given for t in fitted):
        return []
    alone = {t: c["values"] for t, c in ident.get("cross_record_fits", {}).items()}
    judged, continued = judged_matrices(preset(arm), [given[t] for t in fitted], ident["values"], alone)
    when = ", ".join(str(prov[k]) for k in ("command", "date") if k in prov)
    across = ", and its fit on each record alone on the other record" if alone else ""
    return [
        (
            f"judged only on what was not fitted: the packaged identification ({when or 'packaged'}), its "
            f"fit on the first halves replayed on the second halves from rest{across}",
            {k: v["goals"] for k, v in judged.items()},
        ),
        (
            "the same second halves replayed from each record's start (the model enters them in its own "
            "state)",
            {k: v["goals"] for k, v in continued.items()},
        ),
    ]


def _records(paths: list[str] | None) -> list[Any]:
    """The records given with --data (each checked), or the packaged ones."""
    from ..identify import packaged_records
    from ..rig import load_record

    if not paths:
        return packaged_records()
    for p in paths:
        not_a_folder(p, _RECORD, "--data")
    return [load_record(p) for p in paths]


def _cmd_identify(args: argparse.Namespace) -> int:
    from .._io import write_text

    for flag, v in (
        ("--max-nfev", args.max_nfev),
        ("--cross-nfev", args.cross_nfev),
        ("--workers", args.workers),
    ):
        if v < 1:
            raise ConfigError(f"{flag} {v}: must be a whole number >= 1")
    if args.bootstrap < 0 or args.bootstrap == 1:
        raise ConfigError(
            f"--bootstrap {args.bootstrap}: must be 0 (none) or a whole number >= 2 (resamples)"
        )
    if not (math.isfinite(args.budget) and args.budget > 0):
        raise ConfigError(f"--budget {args.budget}: must be a finite number > 0 (seconds)")
    if args.starts < 0:
        raise ConfigError(f"--starts {args.starts}: must be a whole number >= 0 (Sobol points)")
    if args.restarts < 0:
        raise ConfigError(f"--restarts {args.restarts}: must be a whole number >= 0 (0: none)")
    for p in args.data or []:
        not_a_folder(p, _RECORD, "--data")
    with output_dir(args.out, command=args.command_line) as out:  # before the fit: a typo must not cost it
        doc = _identify(args)
        write_text(out / "identified.json", json.dumps(doc, indent=2, default=_plain))
        write_text(out / "bounds.md", _markdown(doc["bounds"]))
        write_text(out / "goals.md", doc["goal_matrix"]["markdown"])
        write_text(out / "goals.csv", doc["goal_matrix"]["csv"])
    print(f"written: {args.out}/identified.json, bounds.md, goals.md, goals.csv")
    return 0


def _plain(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


def _markdown(rows: list[dict[str, Any]]) -> str:
    cols = list(dict.fromkeys(k for r in rows for k in r))
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(str(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(out) + "\n"


def _identify(args: argparse.Namespace) -> dict[str, Any]:
    """Fit on the first halves of all records together, judge on the second halves.

    Then fit on each record alone and predict the others; print the bound
    table, the values and the goal matrix; return the identified.json document.
    """
    import time

    from .. import __version__
    from ..identify import (
        bound_table,
        fit_alone,
        format_table,
        identify,
        judged_matrices,
        record_tag,
    )
    from ..validate import goal_matrix_csv, goal_matrix_markdown

    t0 = time.perf_counter()
    records = _records(args.data)
    arm, source = arm_from_args(args)
    if arm.n_links != 2:
        raise ConfigError(f"{source}: the rig records have 2 joints, the arm has {arm.n_links} links")
    tags = [record_tag(r) for r in records]
    print("bounds (parameter, bound, the bound's source):")
    print(format_table(bound_table(tags)), flush=True)
    halves = [(0.0, r.duration / 2) for r in records]
    print(f"\nfitting on the first halves of {', '.join(r.source for r in records)} ...", flush=True)
    # the time budget: the joint fit (search, local fit, restarts, bootstrap) gets 85 %, the
    # single-record fits of the cross-record judgement share the next 10 %, the judging replays the
    # rest (on the packaged records, 2 cores: 493 s, 22 s and 14 s of a 529 s run)
    start_clock = time.monotonic()
    res = identify(
        arm,
        records,
        halves,
        starts=args.starts,
        max_nfev=args.max_nfev,
        restarts=args.restarts,
        workers=args.workers,
        bootstrap=args.bootstrap,
        deadline=start_clock + 0.85 * args.budget,
    )
    prov = res.provenance
    parts = [f"local fit: {prov['status']} ({'converged' if prov['converged'] else 'NOT converged'})"]
    if prov["restarts"]:
        ends = ("cut by the --budget" if r["cost"] is None else f"{r['cost']:.7g}" for r in prov["restarts"])
        parts.append(f"cost {prov['local_fit']['cost']:.7g}, then restarts: {', '.join(ends)}")
    parts.append(f"bootstrap: {prov['bootstrap_refits']} refits")
    if prov["stopped_by_deadline"]:
        parts.append(f"stopped by the --budget in: {', '.join(prov['stopped_by_deadline'])}")
    print("  " + "; ".join(parts))
    print(format_table(res.table()))
    for b in res.on_bounds:
        print(
            f"  on its {b['bound']} bound: {b['parameter']} = {b['value']:g} "
            f"({'a physical bound' if b['physical'] else 'NOT a physical bound'})"
        )
    sv = res.singular_values
    print(
        f"  Jacobian singular values (bound-scaled) {sv[0]:.3g} ... {sv[-1]:.3g}, "
        f"condition {sv[0] / sv[-1]:.3g}"
    )
    for a, b, c in res.provenance["strongest_correlations"][:5]:
        print(f"  correlation {a} - {b}: {c:+.2f}")
    cross: dict[str, Any] = {}
    if len(records) > 1:
        frm = "the joint fit's values" if args.cross_start == "joint" else "the parameters' start values"
        for ra, ta in zip(records, tags):
            print(f"\nfitting on {ra.source} alone (whole record, from {frm}) ...", flush=True)
            alone = fit_alone(
                arm,
                ra,
                start=res.values if args.cross_start == "joint" else None,
                max_nfev=args.cross_nfev,
                workers=args.workers,
                deadline=start_clock + (0.85 + 0.10 * (len(cross) + 1) / len(records)) * args.budget,
            )
            ap = alone.provenance
            print(
                f"  {ap['status']} ({'converged' if ap['converged'] else 'NOT converged'})"
                + ("; stopped by the --budget" if ap["stopped_by_deadline"] else "")
            )
            cross[ta] = {
                "values": alone.values,
                "started_from": args.cross_start,
                "cost": alone.cost,
                "status": ap["status"],
                "converged": ap["converged"],
                "stopped_by_deadline": ap["stopped_by_deadline"],
            }
    judged, continued = judged_matrices(arm, records, res.values, {t: c["values"] for t, c in cross.items()})
    rows = {k: v["goals"] for k, v in judged.items()}
    md = goal_matrix_markdown(rows)
    print("\njudged only on what was not fitted (link 1 / link 2):")
    print(md)
    md_cont = goal_matrix_markdown({k: v["goals"] for k, v in continued.items()})
    print(
        "\nthe same second halves with the model entering them in its own state, replayed from each "
        "record's start (above: from rest at the half's start, where the rig may still ring):"
    )
    print(md_cont)
    doc = res.to_dict()
    doc["provenance"].update(
        command=getattr(args, "command_line", "flexarm identify"),
        flexarm_version=__version__,
        arm=source,
        wall_time_s=time.perf_counter() - t0,
    )
    return {
        **doc,
        "cross_record_fits": cross,
        "judged": judged,
        "goal_matrix": {"markdown": md, "csv": goal_matrix_csv(rows)},
        "judged_continued": continued,
        "goal_matrix_continued": {"markdown": md_cont},
    }


def add_parsers(sub: Any) -> None:
    """Add this module's commands to the ``flexarm`` subparsers ``sub``."""
    pv = sub.add_parser(
        "validate",
        help="replay a measured rig experiment in simulation and compare (RMSE, ringing, figures)",
        description="Replay the recorded experiment (controller, references, sensors) on an arm and "
        "compare with the measurement: RMSE of hub angles (deg), gauge deflection angles (deg) "
        "and currents (A), peak deflections, ringing frequency (Hz) and damping after each step, "
        "and link 2's held-hub ringing in the holds (Hz, deg RMS) from the gauges' raw readings; "
        "overlays, residual spectra and the holds' raw-gauge spectra in report.html. On the identified "
        "presets with both packaged records (the default), also the packaged identification's goal "
        "matrices on what it did not fit (second halves, across records), recomputed from its values.",
    )
    add_rig_source(pv, "folder for summary.json, goals, figures, report", default_preset=VALIDATE_PRESET)
    pv.set_defaults(func=_cmd_validate)

    pi = sub.add_parser(
        "identify",
        help="fit friction, damping, gauges and inertias to rig records (first halves), judge on the rest",
        description="Identification of what the rigs do not tell (LuGre hub friction, first-mode "
        "damping, gauge scales and low-pass, hub-2 housing inertia, torque-to-inertia ratios, the "
        "end effector's mass, a cable on motor 2's housing) on the first halves "
        "of the records together, judged on their second halves and across records (fit on one "
        "alone, predict the other); bounds from physics, multi-start search, bootstrap uncertainty.",
    )
    add_rig_source(pi, "folder for identified.json, bounds.md, goals")
    pi.add_argument(
        "--max-nfev",
        type=int,
        default=60,
        help="evaluations of the local least squares (scipy's max_nfev; default 60; the --budget may stop "
        "it first)",
    )
    pi.add_argument(
        "--cross-nfev", type=int, default=3, help="evaluations of each single-record fit (default 3)"
    )
    pi.add_argument(
        "--cross-start",
        choices=("joint", "initial"),
        default="joint",
        help="where each single-record fit starts: the joint fit's values (default; on the packaged "
        "records its 3 evaluations give the verdicts of a converged fit, not quite its cost) or each "
        "parameter's own start (nothing fitted on the other record; give it --cross-nfev 60 and "
        "--budget 900: 565 s on the packaged records on 2 cores, the two fits 82 s and 76 s of it)",
    )
    pi.add_argument(
        "--restarts",
        type=int,
        default=3,
        help="restarts of the local least squares, each from the best point so far with each value "
        f"moved by a normal draw of {100 * RESTART_SCALE:g} %% of its bound's width; the cheapest point "
        "wins (default 3; 0: none)",
    )
    pi.add_argument("--starts", type=int, default=8, help="Sobol points of the global search (default 8)")
    pi.add_argument("--workers", type=int, default=2, help="processes for the replays (default 2)")
    pi.add_argument(
        "--bootstrap",
        type=int,
        default=BOOTSTRAP_RESAMPLES,
        help=f"bootstrap resamples over 2.5 s segments, each refitted (default {BOOTSTRAP_RESAMPLES}; 0: "
        "none)",
    )
    pi.add_argument(
        "--budget",
        type=float,
        default=600.0,
        metavar="SECONDS",
        help="soft wall-time budget of the whole identification, s (default 600; checked between replay "
        "batches): the fits stop at their best point so far and say so",
    )
    pi.set_defaults(func=_cmd_identify)
