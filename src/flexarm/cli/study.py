"""``flexarm reproduce``: the paper's simulation study."""

from __future__ import annotations

import argparse
from typing import Any

from .._outdir import output_dir
from ._args import add_budget, budget, progress_naming


def _cmd_reproduce(args: argparse.Namespace) -> int:
    import time

    from ..paper import reproduce, table3

    t0 = time.perf_counter()
    limits = budget(args)
    with output_dir(args.out, command=args.command_line) as out:
        study = reproduce(out, args.scenario, progress=progress_naming(out, args.out), **limits)
    rows = table3(study)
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


def add_parsers(sub: Any) -> None:
    """Add this module's commands to the ``flexarm`` subparsers ``sub``."""
    from ..observers import REGISTRY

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
    add_budget(pr)
    pr.set_defaults(func=_cmd_reproduce)
