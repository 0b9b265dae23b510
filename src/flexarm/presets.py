"""Named arms: the Quanser 2-DOF Serial Flexible Link and its derivations.

Each preset is an :class:`~flexarm.params.Arm` plus a comment for every value
saying where it comes from (``flexarm params --preset NAME`` prints both as an
editable TOML file), and the rig's :class:`~flexarm.hardware.Hardware`
(drives and sensors, :func:`preset_hardware`): the generic simulator has no
rig's defaults, so a preset's hardware is passed to it explicitly. Sources:
the paper's Table II and Quanser's configuration of the 2DSFL rig, decoded
in docs/design.md, section 1.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from importlib import resources
from typing import Any

from .errors import unknown_choice
from .hardware import Drive, Hardware, Sensors, quanser_drives, quanser_sensors
from .params import Arm, Hub, Link, Payload

__all__ = [
    "PRESETS",
    "apply_identified",
    "identified_drives",
    "identified_values",
    "preset",
    "preset_comments",
    "preset_drives",
    "preset_hardware",
    "preset_sensors",
]

# --- Quanser 2DSFL (docs/design.md, section 1) ------------------------------
E_STEEL = 2.068427e11  # Pa, Quanser's value for both links (paper: 2.0684e11)
KG1, KG2 = 100.0, 50.0  # harmonic drive ratios
JM1, JM2 = 6.28e-6, 1.03e-6  # kg m^2, rotor inertias at the motor shafts (Table II)
J1_DRIVE, J2_DRIVE = 7.361e-4, 4.4455e-4  # kg m^2; the paper prints J2 = 44.55e-6 (a dropped digit)
M12_STAGE2 = 1.578  # kg, Quanser's M12: all that link 1 carries at its tip
M22_BLOCK = 0.157  # kg, Quanser's M22: end-effector block at link 2's tip
BLOCK_A, BLOCK_B = 0.0445, 0.0224  # m, end-effector block sides
M_LINK1, M_LINK2 = 0.15268, 0.0535  # kg, Table II (= the steel strips)

_JP = M22_BLOCK * (BLOCK_A**2 + BLOCK_B**2) / 12.0


def _quanser_2dsfl() -> Arm:
    return Arm(
        name="quanser-2dsfl",
        links=(
            Link(
                length=0.201,
                mass=M_LINK1,
                youngs_modulus=E_STEEL,
                width=0.0762,
                thickness=1.27e-3,
                modes=2,
                damping_ratio=0.01,
            ),
            Link(
                length=0.200,
                mass=M_LINK2,
                youngs_modulus=E_STEEL,
                width=0.0381,
                thickness=0.889e-3,
                modes=2,
                damping_ratio=0.01,
            ),
        ),
        hubs=(
            # the reflected rotor Kg^2 Jm spins with the relative joint angle, the output fixture
            # with the link (for hub 2 they differ when link 1's tip turns: docs/design.md, section 1)
            Hub(inertia=J1_DRIVE, rotor_inertia=KG1**2 * JM1, mass=0.0, housing_inertia=0.0),
            Hub(
                inertia=J2_DRIVE,
                rotor_inertia=KG2**2 * JM2,
                mass=M12_STAGE2 - M_LINK2 - M22_BLOCK,
                housing_inertia=0.0,
            ),
        ),
        payload=Payload(mass=M22_BLOCK, inertia=_JP),
    )


_QUANSER_COMMENTS = {
    "links[0]": "link 1: steel strip, Quanser 2DSFL stage 1",
    "links[0].length": "m, Table II L1",
    "links[0].mass": "kg, Table II m1 (the steel strip)",
    "links[0].youngs_modulus": "Pa, Quanser's E (paper 2.0684e11); EI1 = E w t^3/12 = 2.6905 N m^2",
    "links[0].width": "m, Quanser configuration",
    "links[0].thickness": "m, Quanser configuration (1.27 mm)",
    "links[0].modes": "assumed modes",
    "links[0].damping_ratio": "placeholder: the rig does not tell; identified from rig data later",
    "links[1]": "link 2: steel strip, Quanser 2DSFL stage 2",
    "links[1].length": "m, Table II L2",
    "links[1].mass": "kg, Table II m2 (the steel strip)",
    "links[1].youngs_modulus": "Pa, as link 1; EI2 = 0.46141 N m^2",
    "links[1].width": "m, Quanser configuration",
    "links[1].thickness": "m, Quanser configuration (0.889 mm)",
    "links[1].modes": "assumed modes",
    "links[1].damping_ratio": "placeholder: the rig does not tell; identified from rig data later",
    "hubs[0]": "drive 1 at the base",
    "hubs[0].inertia": "kg m^2, the output fixture J1 = 7.361e-4 (CAD)",
    "hubs[0].rotor_inertia": "kg m^2, the reflected rotor Kg1^2 Jm1 = 100^2 * 6.28e-6, on the joint angle",
    "hubs[0].mass": "kg, at the fixed base: does not move",
    "hubs[0].housing_inertia": "kg m^2, the base",
    "hubs[1]": "drive 2, bolted to link 1's tip",
    "hubs[1].inertia": "kg m^2, the output fixture J2 = 4.4455e-4 (CAD)",
    "hubs[1].rotor_inertia": "kg m^2, reflected rotor Kg2^2 Jm2 = 50^2 * 1.03e-6, on the joint angle",
    "hubs[1].mass": "kg, Quanser M12 - m2 - m_p = 1.578 - 0.0535 - 0.157",
    "hubs[1].housing_inertia": "kg m^2, not given by the rig: identified from rig data later",
    "hubs[1].cable_stiffness": "N m/rad, none in Quanser's models: identified from rig data later",
    "hubs[1].cable_preload": "N m, with the cable",
    "hubs[1].joint_preload": "N m, none in Quanser's models (the 2022 rig's holds: docs/design.md)",
    "payload": "end-effector block at link 2's tip (Quanser M22)",
    "payload.mass": "kg, Quanser M22",
    "payload.inertia": "kg m^2, m_p (a^2 + b^2)/12, a x b = 44.5 x 22.4 mm",
}

IDENTIFIED_FILE = "quanser-2dsfl-identified.json"
#: The identified rigs: preset name -> record tag in the identification (``name@tag`` values).
IDENTIFIED_RIGS = {"quanser-2dsfl-identified": "lqr", "quanser-2dsfl-identified-2011": "psf"}
#: What the identification holds fixed (flexarm.identify.FIXED gives each one's source).
#: The LuGre Stribeck velocity the identification holds fixed, rad/s (both hubs).
STRIBECK_VELOCITY = 0.01  # rad/s, both LuGre hubs
#: The LuGre bristle stiffness the identification holds fixed, N m/rad (hubs 1 and 2).
BRISTLE_STIFFNESS = (1e4, 300.0)  # N m/rad, hubs 1 and 2
#: The LuGre bristle damping the identification holds fixed, N m s/rad (hubs 1 and 2).
BRISTLE_DAMPING = (5.0, 0.3)  # N m s/rad, hubs 1 and 2
#: The damping of the identified rigs' gauge low-pass (:attr:`flexarm.hardware.Sensors.gauge_damping`):
#: second order, zeta 0.9, Quanser's zetaf.
GAUGE_FILTER_DAMPING = 0.9
#: Its cut-off, Hz: Quanser's "analog signal filter" wcfa = 2 pi 2 rad/s, which its controller model
#: runs on each gauge (forward Euler at 2 ms) before the state feedback and the log (docs/design.md).
GAUGE_FILTER_CUTOFF_HZ = 2.0


def identified_values() -> dict[str, Any]:
    """The packaged identification of the Quanser rigs (values, bootstrap 1-sigma, bounds, provenance).

    Written by ``flexarm identify --out DIR`` on both packaged rig records
    (fitted on their first halves together) and copied into ``flexarm/data``.
    Per-rig values are named ``name@lqr`` (the 2022 rig) and ``name@psf``
    (Quanser's 2011 rig).
    """
    text = (resources.files("flexarm") / "data" / IDENTIFIED_FILE).read_text()
    return dict(json.loads(text))


def rig_values(values: dict[str, float], tag: str) -> dict[str, float]:
    """One rig's values: the shared ones and that rig's ``name@tag`` ones without the tag."""
    out = {k: float(v) for k, v in values.items() if "@" not in k}
    out.update({k.split("@")[0]: float(v) for k, v in values.items() if k.endswith(f"@{tag}")})
    return out


def apply_identified(
    arm: Arm, drives: tuple[Drive, ...], sensors: Sensors, v: dict[str, float]
) -> tuple[Arm, tuple[Drive, ...], Sensors]:
    """Arm, drives and sensors with one rig's identified values ``v`` (plain names of flexarm.identify).

    Hub-2 housing inertia (kg m^2), the payload's mass (kg; its inertia scaled
    with it, as for the same block made heavier; absent from ``v``: unchanged),
    the cable on hub 2's housing (stiffness N m/rad and preload N m; absent: unchanged),
    modal damping per link (the fitted first-mode ratio on every mode of the
    link: a constant loss factor, as a steel strip's material damping), Ktg
    times each joint's torque scale, LuGre hubs
    (viscous sigma2 N m s/rad, F_c and F_s = F_c + stiction excess N m, the
    fixed :data:`STRIBECK_VELOCITY`, :data:`BRISTLE_STIFFNESS`, :data:`BRISTLE_DAMPING`),
    a gauge scale per link, and Quanser's controller chain: the gauges' low-pass of
    :data:`GAUGE_FILTER_CUTOFF_HZ` and :data:`GAUGE_FILTER_DAMPING`, the filters by forward Euler,
    the gauge rates from the low-pass and the bias removal over a record's leading zeros
    (:class:`flexarm.hardware.Sensors`).
    """
    h1, h2 = arm.hubs
    pl = arm.payload
    if "payload_mass" in v:  # the same block, heavier or lighter: inertia in proportion
        m = v["payload_mass"]
        pl = Payload(mass=m, inertia=pl.inertia * m / pl.mass if pl.mass > 0 else 0.0)
    if "cable_stiffness" in v:  # absent (an older fit): the arm's own cable, if any
        h2 = replace(
            h2, cable_stiffness=v["cable_stiffness"], cable_preload=v.get("cable_preload", h2.cable_preload)
        )
    arm = replace(
        arm,
        payload=pl,
        hubs=(h1, replace(h2, housing_inertia=v["hub2_housing_inertia"])),
        links=tuple(
            replace(
                ln,
                damping_ratio=(v[f"link{i + 1}_first_mode_damping"],) * ln.modes,
            )
            for i, ln in enumerate(arm.links)
        ),
    )
    drives = tuple(
        replace(
            d,
            ktg=d.ktg * v[f"joint{j + 1}_torque_scale"],
            friction_law="lugre",
            viscous_friction=v[f"hub{j + 1}_viscous_friction"],
            coulomb_friction=v[f"hub{j + 1}_coulomb_friction"],
            static_friction=v[f"hub{j + 1}_coulomb_friction"] + v[f"hub{j + 1}_stiction_excess"],
            stribeck_velocity=STRIBECK_VELOCITY,
            bristle_stiffness=BRISTLE_STIFFNESS[j],
            bristle_damping=BRISTLE_DAMPING[j],
        )
        for j, d in enumerate(drives)
    )
    sensors = replace(
        sensors,
        gauge_scale=(v["gauge1_scale"], v["gauge2_scale"]),
        gauge_cutoff_hz=(GAUGE_FILTER_CUTOFF_HZ,) * len(drives),
        gauge_damping=GAUGE_FILTER_DAMPING,
        discretisation="euler",
        gauge_rate="lowpass",
        gauge_bias_removal=True,
    )
    return arm, drives, sensors


#: Each identified rig's gauge noise, rad (standard deviation per gauge), where its chain puts it:
#: at the ADC, before the 2 Hz low-pass (the Bias Removal's input). The white-noise estimate of the
#: raw readings (the logged channels inverted through the low-pass, flexarm.validate.unfiltered_gauges):
#: the standard deviation of their second differences over sqrt(6), on each packaged record
#: (``tests/test_rig.py``); the floor of their spectra over 100-250 Hz gives 5e-5 (2022) and 1.1e-4
#: rad (2011) by its median, 6-8e-5 and 2.4-2.9e-4 by its mean: the noise is not white, and this is
#: its size to a factor 1.5. Quanser's nominal sensors' 6e-7 / 8e-7 rad are the same estimate on the
#: logged channels, where the low-pass leaves mostly the motion: 110-140 times too small before it.
RAW_GAUGE_NOISE = {"lqr": (6.8e-5, 8.8e-5), "psf": (1.8e-4, 2.2e-4)}


def _identified(name: str) -> Hardware:
    drives, sensors = apply_identified(_quanser_2dsfl(), quanser_drives(), quanser_sensors(), _rig(name))[1:]
    return Hardware(drives, replace(sensors, gauge_noise=RAW_GAUGE_NOISE[IDENTIFIED_RIGS[name]]))


def _rig(name: str) -> dict[str, float]:
    return rig_values(identified_values()["values"], IDENTIFIED_RIGS[name])


def _identified_arm(name: str) -> Arm:
    arm = apply_identified(_quanser_2dsfl(), quanser_drives(), quanser_sensors(), _rig(name))[0]
    return replace(arm, name=name)


def identified_drives(name: str = "quanser-2dsfl-identified") -> tuple[Drive, ...]:
    """The drives of an identified rig (Ktg times the torque scale, LuGre hub friction)."""
    return _identified(name).drives


PRESETS: dict[str, Callable[[], Arm]] = {
    "quanser-2dsfl": _quanser_2dsfl,
    "quanser-2dsfl-identified": lambda: _identified_arm("quanser-2dsfl-identified"),
    "quanser-2dsfl-identified-2011": lambda: _identified_arm("quanser-2dsfl-identified-2011"),
}
#: The hardware of each preset's rig (drives and sensors).
HARDWARE: dict[str, Callable[[], Hardware]] = {
    "quanser-2dsfl": lambda: Hardware(quanser_drives(), quanser_sensors()),
    "quanser-2dsfl-identified": lambda: _identified("quanser-2dsfl-identified"),
    "quanser-2dsfl-identified-2011": lambda: _identified("quanser-2dsfl-identified-2011"),
}


def preset_hardware(name: str) -> Hardware:
    """The drives and sensors of a preset's rig.

    >>> hw = preset_hardware("quanser-2dsfl")
    >>> [d.ktg for d in hw.drives]
    [8.925, 0.87]
    """
    preset(name)  # validates the name
    return HARDWARE[name]()


def preset_drives(name: str) -> tuple[Drive, ...]:
    """The drives that go with a preset (Ktg, current limit, hub friction)."""
    return preset_hardware(name).drives


def preset_sensors(name: str) -> Sensors:
    """The sensors that go with a preset (encoder quanta, gauge noise, velocity filter; an identified
    rig's gauge scales and low-pass)."""
    return preset_hardware(name).sensors


_COMMENTS: dict[str, dict[str, str]] = {"quanser-2dsfl": _QUANSER_COMMENTS}


def preset(name: str) -> Arm:
    """The arm of a named preset.

    >>> preset("quanser-2dsfl").n_links
    2
    """
    try:
        return PRESETS[name]()
    except KeyError:
        raise unknown_choice("preset", name, PRESETS) from None


def preset_comments(name: str) -> dict[str, str]:
    """Source and derivation of each value of a preset, keyed like ``links[0].mass``."""
    preset(name)  # validates the name
    if name in IDENTIFIED_RIGS:
        ident = identified_values()
        tag = IDENTIFIED_RIGS[name]
        v, sg, prov = ident["values"], ident["sigma"], ident["provenance"]
        fit = f"identified ({prov['command']}, flexarm {prov['flexarm_version']}, cost {prov['cost']:.4g})"

        def pm(key: str) -> str:
            k = key if key in v else f"{key}@{tag}"
            s = sg.get(k)
            return f"{v[k]:.4g} +- {s:.2g} (bootstrap)" if s is not None else f"{v[k]:.4g} (no bootstrap)"

        c = dict(_QUANSER_COMMENTS)
        c["hubs[1].housing_inertia"] = f"kg m^2, {pm('hub2_housing_inertia')}, rig '{tag}', {fit}"
        if "payload_mass" in v or f"payload_mass@{tag}" in v:
            c["payload.mass"] = f"kg, {pm('payload_mass')}, rig '{tag}', {fit}"
            c["payload.inertia"] = "kg m^2, Quanser's block m_p (a^2 + b^2) / 12 scaled with the fitted mass"
        if "cable_stiffness" in v or f"cable_stiffness@{tag}" in v:
            c["hubs[1].cable_stiffness"] = f"N m/rad, {pm('cable_stiffness')}, rig '{tag}', {fit}"
            c["hubs[1].cable_preload"] = f"N m, {pm('cable_preload')}, rig '{tag}', {fit}"
        for i in (0, 1):
            c[f"links[{i}].damping_ratio"] = (
                f"every mode {pm(f'link{i + 1}_first_mode_damping')} (fitted on the first, "
                f"the records' ringing; a constant loss factor), {fit}"
            )
        return c
    return dict(_COMMENTS.get(name, {}))
