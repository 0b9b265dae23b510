"""``flexarm sweep``, ``flexarm sweep-report`` and ``flexarm dask-config``: robustness sweeps."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any

from .._outdir import output_dir
from ..errors import ConfigError, SimulationError
from ._args import not_a_folder


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ..sweep import ResultsStore, case_rows, case_values, check_execution, load_sweep, run_sweep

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
    # the signals stay caught until the message is out: a second Ctrl-C cannot break the stopping
    with _stop_signals() as got:
        try:
            counts = run_sweep(
                spec, store, scheduler=args.scheduler, workers=args.workers, progress=not args.quiet
            )
            stored = len(store.done_cases(spec.columns))
            n_errors, first = store.error_cases()
        except KeyboardInterrupt:  # the workers are stopped; what finished is stored
            n = len(store.done_cases(spec.columns))
            how = " (SIGTERM)" if got[:1] == [signal.SIGTERM] else ""
            print(
                f"flexarm sweep: interrupted{how}; {n} of {spec.cases} cases are stored in {args.out}; "
                "run the same command again to resume",
                file=sys.stderr,
            )
            return 128 + (got[0] if got else signal.SIGINT)  # 130 for Ctrl-C, 143 for SIGTERM
        finally:
            store.close()
    ran = f"{counts['ran']} cases run, {counts['skipped']} already stored"
    if stored < spec.cases:  # cases with error rows: say so, not "holds all"
        eg = f" (case {first['case_id']}, {first['column']}: {first['error']})" if first else ""
        raise SimulationError(
            f"{ran}; {args.out} holds {stored} of {spec.cases} cases: {n_errors} with errors{eg}; "
            "flexarm sweep-report lists them, and the same command again retries them"
        )
    print(f"flexarm sweep: {ran}; {args.out} holds all {spec.cases}", file=sys.stderr)
    return 0


@contextlib.contextmanager
def _stop_signals() -> Iterator[list[int]]:
    """Ctrl-C (SIGINT) and SIGTERM stop a sweep alike; yields the signals received.

    The first raises :class:`KeyboardInterrupt` where the sweep waits, which
    terminates its workers; any later one is ignored while it stops (a few
    seconds at most) and, once stopped, until the process exits, so that it
    cannot break the stopping halfway. A signal ignored when the sweep starts
    (a job started with ``nohup``) stays ignored.
    """
    got: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield got
        return

    def stop(signum: int, frame: Any) -> None:
        got.append(signum)
        if len(got) == 1:
            raise KeyboardInterrupt

    old = {}
    for s in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(s) is not signal.SIG_IGN:
            old[s] = signal.signal(s, stop)
    try:
        yield got
    finally:
        for s, handler in old.items():
            # after a stop the command only returns 130/143 and the process exits: a signal then
            # would break that exit halfway (at its end Python puts back SIG_DFL, but not SIG_IGN)
            signal.signal(s, signal.SIG_IGN if got else handler)


def _cmd_dask_config(args: argparse.Namespace) -> int:
    from ..sweep import DASK_WORKER_CONFIG_FILE

    sys.stdout.write(DASK_WORKER_CONFIG_FILE.read_text(encoding="utf-8"))
    return 0


def _cmd_sweep_report(args: argparse.Namespace) -> int:
    from ..sweep import ResultsStore, report

    if args.worst < 0:
        raise ConfigError(f"--worst {args.worst}: must be >= 0 (the number of worst cases listed)")
    not_a_folder(args.results, "a results file (RESULTS.sqlite of flexarm sweep)")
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


def add_parsers(sub: Any) -> None:
    """Add this module's commands to the ``flexarm`` subparsers ``sub``."""
    from ..sweep import DISTRIBUTIONS, PARAMETERS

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
