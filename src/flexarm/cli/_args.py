"""Arguments several commands share: where an arm comes from, where a rig record comes from."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..params import Arm, load_arm
from ..presets import PRESETS, preset

DEFAULT_PRESET = "quanser-2dsfl"


def add_arm_source(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "config", nargs="?", metavar="CONFIG.toml", help="an arm as a TOML file (see `flexarm params`)"
    )
    p.add_argument(
        "--preset",
        metavar="NAME",
        help=f"a named arm instead of a file: {', '.join(PRESETS)} (default {DEFAULT_PRESET})",
    )


def add_rig_source(p: argparse.ArgumentParser, out_help: str, default_preset: str = DEFAULT_PRESET) -> None:
    """``--data`` (repeatable), ``--arm``/``--preset`` and ``--out``: the rig records a command replays.

    ``default_preset`` is only named in the help; the command applies it (:func:`arm_from_args`
    falls back to :data:`DEFAULT_PRESET`).
    """
    p.add_argument(
        "--data",
        metavar="FILE.csv",
        action="append",
        help="a rig record with its .json sidecar; repeat for several (default: both packaged records)",
    )
    p.add_argument("--arm", dest="config", metavar="CONFIG.toml", help="an arm as a TOML file")
    p.add_argument(
        "--preset", metavar="NAME", help=f"a named arm: {', '.join(PRESETS)} (default {default_preset})"
    )
    p.add_argument("--out", required=True, metavar="DIR", help=out_help)


def not_a_folder(path: str | None, what: str, flag: str | None = None) -> None:
    """A one-line ConfigError when the input file ``path`` (given with option ``flag``) is a folder."""
    if path is not None and Path(path).is_dir():
        raise ConfigError(f"{flag + ' ' if flag else ''}{path}: a folder, not {what}")


def positive_finite(value: float, flag: str, what: str) -> None:
    """A one-line ConfigError unless ``value`` is finite and > 0."""
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{flag} {value:g}: must be finite and > 0 ({what})")


def progress_naming(staging: Path, out: str) -> Any:
    """Progress lines on stderr that name the --out folder the user gave, not its staging folder."""
    return lambda m: print(f"  {m}".replace(str(staging), out), file=sys.stderr)


def arm_from_args(args: argparse.Namespace) -> tuple[Arm, str]:
    if args.config and args.preset:
        raise ConfigError("give either CONFIG.toml or --preset, not both")
    if args.config:
        return load_arm(args.config), args.config
    name = args.preset or DEFAULT_PRESET
    return preset(name), name


def add_budget(p: argparse.ArgumentParser) -> None:
    """``--max-memory GB`` and ``--max-steps N``: the work budget a scenario is checked against."""
    p.add_argument(
        "--max-memory",
        type=float,
        metavar="GB",
        help="refuse a scenario whose time series would need more memory than this, GB (default 4)",
    )
    p.add_argument(
        "--max-steps",
        type=float,
        metavar="N",
        help="refuse a scenario needing more RK4 (or observer) steps than this (default 1e9)",
    )


def budget(args: argparse.Namespace) -> dict[str, float | None]:
    """The ``build()`` keywords of :func:`add_budget`'s options (bytes, steps), checked."""
    mem, steps = args.max_memory, args.max_steps
    if mem is not None:
        positive_finite(mem, "--max-memory", "the memory limit in GB")
    if steps is not None:
        positive_finite(steps, "--max-steps", "the step limit")
    return {"max_memory": None if mem is None else mem * 1e9, "max_steps": steps}
