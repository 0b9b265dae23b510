"""``flexarm params`` and ``flexarm modes``: an arm's parameters and its mode frequencies."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..model import ArmModel
from ..params import load_arm
from ..presets import preset, preset_comments, preset_hardware
from ..scenario import hardware_sections
from ._args import DEFAULT_PRESET, add_arm_source, arm_from_args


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
        hw = preset_hardware(name)
        sections = hardware_sections(hw.drives, hw.sensors)
        if sections:  # an identified rig: its drives and sensors are not part of an arm file
            text += (
                f"\n# An arm file is the mechanics only. '{name}' also has drives and sensors of its own\n"
                "# (below), which `--arm THIS.toml` does not bring: it replays a record on the record's\n"
                f"# drives and sensors, and a scenario on Quanser's nominal ones. Keep them with\n"
                f"# `--preset {name}`, or uncomment these sections into a scenario whose [plant] arm is\n"
                "# this file:\n" + "".join(f"# {line}\n" for line in sections.splitlines())
            )
    sys.stdout.write(text)
    return 0


def _cmd_modes(args: argparse.Namespace) -> int:
    arm, source = arm_from_args(args)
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


def add_parsers(sub: Any) -> None:
    """Add this module's commands to the ``flexarm`` subparsers ``sub``."""
    pp = sub.add_parser(
        "params",
        help="print an arm's parameters as an editable TOML file",
        description="Print an arm as TOML (SI units), with each preset value's source.",
    )
    add_arm_source(pp)
    pp.set_defaults(func=_cmd_params)

    pm = sub.add_parser(
        "modes",
        help="mode frequencies of each link and of the coupled arm (Hz)",
        description="Each link's clamped-mass mode frequencies, and the coupled "
        "arm's natural frequencies about theta1 = 0, theta2 = RAD with "
        "the joints locked and free (rigid-body zeros left out). Hz.",
    )
    add_arm_source(pm)
    pm.add_argument(
        "--theta2",
        default=0.0,
        type=float,
        metavar="RAD",
        help="joint 2 angle of the configuration, rad (default 0)",
    )
    pm.add_argument("--json", action="store_true", help="print JSON instead of a table")
    pm.set_defaults(func=_cmd_modes)
