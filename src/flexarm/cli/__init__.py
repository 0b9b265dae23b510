"""The ``flexarm`` command line.

Every command exits 0 on success and 2 on bad usage or bad input, with a
one-line message on standard error (no traceback). One module per command
family adds its commands to the parser (``add_parsers``) and runs them:
:mod:`~flexarm.cli.model` (params, modes), :mod:`~flexarm.cli.rig`
(validate, identify), :mod:`~flexarm.cli.study` (reproduce),
:mod:`~flexarm.cli.runs` (init, simulate, animate) and
:mod:`~flexarm.cli.sweep` (sweep, sweep-report, dask-config).
"""

from __future__ import annotations

import argparse
import functools
import sys
import warnings
from collections.abc import Sequence
from typing import Any, NoReturn

from .. import __version__
from ..errors import ConfigError, SimulationError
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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with warnings.catch_warnings():
            warnings.showwarning = functools.partial(_show_warning, args.command)
            return int(args.func(args))
    except ConfigError as exc:
        print(f"flexarm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:  # set up right, but the computation failed (a divergence, ...)
        print(f"flexarm {args.command}: failed: {exc}", file=sys.stderr)
        return 1
