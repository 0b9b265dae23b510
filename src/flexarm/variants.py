"""Variants of an arm and its drives: payload, stiffness, damping and hub friction changed in one place.

:func:`vary` is what a sweep's case (:mod:`flexarm.sweep`) and a scenario's
payload factors (:mod:`flexarm.scenario`) build their truth plant with: each
value is a factor of the nominal one (the default) or, for the names in
``absolute``, the value itself, in the unit :data:`VARIABLES` gives.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from dataclasses import replace

from .errors import ConfigError, unknown_choice
from .hardware import Drive
from .params import Arm

__all__ = ["VARIABLES", "vary"]

#: What :func:`vary` changes: name -> (what, unit of an absolute value).
VARIABLES: dict[str, tuple[str, str]] = {
    "payload_mass": ("mass of the payload", "kg"),
    "payload_inertia": ("inertia of the payload", "kg m^2"),
    "stiffness": ("EI of every link", "N m^2"),
    "damping": ("modal damping ratio of every link", "-"),
    "viscous_friction": ("hub viscous friction of every joint", "N m s/rad"),
    "coulomb_friction": ("hub Coulomb friction of every joint", "N m"),
}


def vary(
    arm: Arm,
    drives: Sequence[Drive] = (),
    *,
    payload_mass: float | None = None,
    payload_inertia: float | None = None,
    stiffness: float | None = None,
    damping: float | None = None,
    viscous_friction: float | None = None,
    coulomb_friction: float | None = None,
    absolute: Collection[str] = (),
) -> tuple[Arm, tuple[Drive, ...]]:
    """The arm and drives with the given parameters changed (the others as they are).

    Parameters
    ----------
    arm : Arm
        The nominal arm; returned itself (the same object) when no arm
        parameter is given.
    drives : sequence of Drive
        The nominal drives, one per joint (may be empty when no friction is given).
    payload_mass, payload_inertia : float, optional
        Payload mass (kg) and inertia about its centre (kg m^2).
    stiffness : float, optional
        EI of every link (N m^2); a link given by its Young's modulus keeps
        its section and gets the modulus that gives this EI.
    damping : float, optional
        Modal damping ratio of every link (-).
    viscous_friction, coulomb_friction : float, optional
        Hub viscous (N m s/rad) and Coulomb (N m) friction of every joint.
    absolute : collection of str
        The names whose value is the parameter itself; every other given
        value is a factor of the nominal value (of each link or joint).

    Returns
    -------
    (Arm, tuple of Drive)
        The varied arm and drives (every drive a new object).
    """
    values = {
        name: x
        for name, x in (
            ("payload_mass", payload_mass),
            ("payload_inertia", payload_inertia),
            ("stiffness", stiffness),
            ("damping", damping),
            ("viscous_friction", viscous_friction),
            ("coulomb_friction", coulomb_friction),
        )
        if x is not None
    }
    for name in absolute:
        if name not in VARIABLES:
            raise unknown_choice("name in absolute; the", name, VARIABLES)
    for name, x in values.items():
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0:
            raise ConfigError(
                f"{name} = {x!r}: must be a finite number >= 0 ({VARIABLES[name][1]} or a factor)"
            )

    def val(name: str, nominal: float) -> float:
        x = values[name]
        return x if name in absolute else x * nominal

    if "payload_mass" in values or "payload_inertia" in values:
        pay = arm.payload
        arm = replace(
            arm,
            payload=replace(
                pay,
                mass=val("payload_mass", pay.mass) if "payload_mass" in values else pay.mass,
                inertia=val("payload_inertia", pay.inertia) if "payload_inertia" in values else pay.inertia,
            ),
        )
    if "stiffness" in values or "damping" in values:
        links = []
        for ln in arm.links:
            if "stiffness" in values:
                if ln.flexural_rigidity is not None:
                    ln = replace(ln, flexural_rigidity=val("stiffness", ln.flexural_rigidity))
                else:
                    assert ln.youngs_modulus is not None  # EI is given one way or the other
                    ln = replace(ln, youngs_modulus=ln.youngs_modulus * val("stiffness", ln.EI) / ln.EI)
            if "damping" in values:
                z = ln.damping_ratio  # one ratio, or one per mode
                zv = tuple(val("damping", zj) for zj in z) if isinstance(z, tuple) else val("damping", z)
                ln = replace(ln, damping_ratio=zv)
            links.append(ln)
        arm = replace(arm, links=tuple(links))
    varied = tuple(
        replace(
            dr,
            viscous_friction=val("viscous_friction", dr.viscous_friction)
            if "viscous_friction" in values
            else dr.viscous_friction,
            coulomb_friction=val("coulomb_friction", dr.coulomb_friction)
            if "coulomb_friction" in values
            else dr.coulomb_friction,
            # a LuGre hub keeps its stiction excess F_s - F_c over the varied Coulomb level
            static_friction=dr.static_friction
            - dr.coulomb_friction
            + val("coulomb_friction", dr.coulomb_friction)
            if "coulomb_friction" in values and dr.has_bristles
            else dr.static_friction,
        )
        for dr in drives
    )
    return arm, varied
