"""The ``flexarm`` command line.

Every command exits 0 on success, 2 on bad usage or bad input, 1 when a
computation or the machine failed (a divergence, a full disk), 130 on Ctrl-C
and 143 on SIGTERM, each with one line on standard error and no traceback
(see :mod:`flexarm._boundary`). A command's output folder (``--out``) is
replaced as a whole when it succeeds and left as it was when it does not
(see :mod:`flexarm._outdir`). One module per command
family adds its commands to the parser (``add_parsers``) and runs them:
:mod:`~flexarm.cli.model` (params, modes), :mod:`~flexarm.cli.rig`
(validate, identify), :mod:`~flexarm.cli.study` (reproduce),
:mod:`~flexarm.cli.runs` (init, simulate, animate) and
:mod:`~flexarm.cli.sweep` (sweep, sweep-report, dask-config).
"""

from __future__ import annotations

import argparse
import functools
import shlex
import sys
import warnings
from collections.abc import Sequence
from typing import Any, NoReturn

from .. import __version__
from .._boundary import DEFAULT_MEMORY_HINT, run_command
from . import model, rig, runs, study, sweep

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="flexarm", description="Model, simulate and control planar flexible-link arms.")
    p.add_argument("--version", action="version", version=f"flexarm {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    for family in (model, rig, study, runs, sweep):  # the order of `flexarm --help`
        family.add_parsers(sub)
    return p


def _show_warning(command: str, message: Warning | str, *args: Any, **kw: Any) -> None:
    """A warning as one line on stderr, like the errors (no source line, no file name)."""
    print(f"flexarm {command}: warning: {message}", file=sys.stderr)


_MEMORY_HINTS = {  # what to reduce, said after "out of memory; "
    "simulate": "run fewer columns (--column), or a shorter scenario (periods) or a lower sample_rate_hz",
    "reproduce": "run a scenario file (--scenario) with fewer periods or a lower sample_rate_hz",
    "validate": "give a shorter rig record (--data)",
    "identify": "give a shorter rig record (--data)",
    "animate": "draw fewer frames: a lower --fps or a higher --speed",
    "sweep": "run fewer local processes (--workers), or fewer periods per case in the sweep's scenario",
    "sweep-report": "report a results file of fewer cases",
}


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
