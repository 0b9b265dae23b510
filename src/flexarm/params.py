"""Physical parameters of a planar serial flexible arm, as frozen dataclasses.

An :class:`Arm` is a chain of ``n >= 1`` :class:`Link` s, one :class:`Hub` per
joint and a tip :class:`Payload`. ``hubs[0]`` turns link 1 at the fixed base;
``hubs[i]`` sits at the tip of link ``i`` (counting from 0) and turns link
``i + 1``. All values are SI: m, kg, kg m^2, N m^2, Pa.

Arms load from and save to TOML (:func:`load_arm`, :meth:`Arm.to_toml`)::

    [[links]]
    length = 0.201              # m
    mass = 0.15268              # kg, the beam alone
    flexural_rigidity = 2.6905  # N m^2
    modes = 2
    damping_ratio = 0.01

    [[hubs]]
    inertia = 7.361e-4          # kg m^2, turns with link 1
    rotor_inertia = 0.0628      # kg m^2, Kg^2 Jm, turns with the joint angle
    mass = 0.0                  # kg
    housing_inertia = 0.0       # kg m^2

    [payload]
    mass = 0.157                # kg
    inertia = 3.25e-5           # kg m^2

Every value is checked when the object is built; a bad one raises
:class:`~flexarm.errors.ConfigError` with a one-line message naming the field,
the value and what is allowed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any

from ._checks import real
from ._io import toml_value
from .errors import ConfigError, shown, unknown_choice

__all__ = ["LIMITS", "MAX_LINKS", "Arm", "Hub", "Link", "Payload", "arm_from_dict", "load_arm"]


#: The range each quantity of an arm must lie in, SI units: (smallest nonzero, largest, unit).
#: Wide enough for any arm from a micro-gripper to a crane; narrow enough that the model's
#: arithmetic (frequencies from EI / (rho l^4), mass matrices from m l^2, ...) stays finite.
LIMITS: dict[str, tuple[float, float, str]] = {
    "length": (1e-4, 1e3, "m"),
    "mass": (1e-9, 1e6, "kg"),
    "flexural_rigidity": (1e-9, 1e12, "N m^2"),
    "youngs_modulus": (1.0, 1e13, "Pa"),
    "width": (1e-7, 10.0, "m"),
    "thickness": (1e-7, 10.0, "m"),
    "damping_ratio": (1e-9, 10.0, "-"),  # a ratio of 1e-200 stalls LAPACK's eigensolver
    "inertia": (1e-15, 1e6, "kg m^2"),
    "torsional_stiffness": (0.0, 1e9, "N m/rad"),  # no floor: a tiny spring is harmless (no division)
}
#: the most links an arm may have
MAX_LINKS = 16
#: the longest arm name, characters
MAX_NAME = 200


def _check_real(
    where: str,
    name: str,
    value: object,
    *,
    positive: bool = False,
    nonneg: bool = False,
    limits: str | None = None,
) -> float:
    """:func:`flexarm._checks.real` with ``limits`` naming a row of :data:`LIMITS`."""
    return real(
        where,
        name,
        value,
        positive=positive,
        nonneg=nonneg,
        limits=None if limits is None else LIMITS[limits],
    )


@dataclass(frozen=True)
class Link:
    """One uniform Euler-Bernoulli link, clamped in its hub.

    Give the stiffness either as ``flexural_rigidity`` (EI) or as
    ``youngs_modulus`` with ``width`` and ``thickness`` (EI = E w t^3 / 12).

    Parameters
    ----------
    length : float
        Beam length from the hub clamp to the tip, m.
    mass : float
        Mass of the beam alone (uniform), kg.
    flexural_rigidity : float, optional
        EI, N m^2.
    youngs_modulus : float, optional
        E, Pa (with ``width`` and ``thickness``).
    width : float, optional
        Beam width, m.
    thickness : float, optional
        Beam thickness T, m. Needed for the root strain output
        eps = (T/2) w''(0); optional when ``flexural_rigidity`` is given.
    modes : int
        Number of assumed modes, >= 0 (0 makes the link rigid). Default 2.
    damping_ratio : float or tuple of float
        Modal damping ratio zeta, >= 0, dimensionless: one number for every
        mode, or one per mode (``modes`` entries, first mode first; in TOML an
        array such as ``[0.015, 0.1]``). Default 0. A lightly damped first mode
        with a better damped second one is what a sampled loop with gauge
        feedback needs to stay stable (docs/design.md, section 2).
    """

    length: float
    mass: float
    flexural_rigidity: float | None = None
    youngs_modulus: float | None = None
    width: float | None = None
    thickness: float | None = None
    modes: int = 2
    damping_ratio: float | tuple[float, ...] = 0.0

    def __post_init__(self) -> None:
        w = "link"
        _check_real(w, "length", self.length, positive=True, limits="length")
        _check_real(w, "mass", self.mass, positive=True, limits="mass")
        for name in ("flexural_rigidity", "youngs_modulus", "width", "thickness"):
            v = getattr(self, name)
            if v is not None:
                _check_real(w, name, v, positive=True, limits=name)
        if isinstance(self.modes, bool) or not isinstance(self.modes, int) or self.modes < 0:
            raise ConfigError(f"link.modes = {shown(self.modes)}: must be an integer >= 0")
        if self.modes > 12:
            raise ConfigError(f"link.modes = {self.modes!r}: at most 12 modes per link are supported")
        z = self.damping_ratio
        if isinstance(z, (list, tuple)):
            if len(z) != self.modes:
                raise ConfigError(
                    f"link.damping_ratio = {shown(z)}: {len(z)} entries for {self.modes} modes "
                    "(give one number for every mode, or one per mode)"
                )
            for j, zj in enumerate(z):
                _check_real(w, f"damping_ratio[{j}]", zj, nonneg=True, limits="damping_ratio")
            object.__setattr__(self, "damping_ratio", tuple(float(zj) for zj in z))
        else:
            _check_real(w, "damping_ratio", z, nonneg=True, limits="damping_ratio")
        if self.flexural_rigidity is None:
            missing = [n for n in ("youngs_modulus", "width", "thickness") if getattr(self, n) is None]
            if missing:
                raise ConfigError(
                    "link: give flexural_rigidity (N m^2), or youngs_modulus, width and "
                    f"thickness; missing: {', '.join(missing)}"
                )
        elif self.youngs_modulus is not None or self.width is not None:
            raise ConfigError(
                "link: give either flexural_rigidity or youngs_modulus with width and thickness, not both"
            )
        lo, hi, unit = LIMITS["flexural_rigidity"]
        if not lo <= self.EI <= hi:
            raise ConfigError(
                f"link: EI = youngs_modulus width thickness^3 / 12 = {self.EI:g} {unit}: "
                f"must be between {lo:g} and {hi:g} {unit}"
            )

    @property
    def EI(self) -> float:
        """Flexural rigidity EI, N m^2."""
        if self.flexural_rigidity is not None:
            return float(self.flexural_rigidity)
        assert self.youngs_modulus is not None and self.width is not None
        assert self.thickness is not None
        return self.youngs_modulus * self.width * self.thickness**3 / 12.0

    @property
    def mode_damping_ratios(self) -> tuple[float, ...]:
        """The damping ratio of each mode, (modes,), dimensionless."""
        z = self.damping_ratio
        return tuple(z) if isinstance(z, tuple) else (float(z),) * self.modes

    @property
    def linear_density(self) -> float:
        """Mass per length rho, kg/m."""
        return self.mass / self.length


@dataclass(frozen=True)
class Hub:
    """A joint's hub: the drive that turns the next link.

    Parameters
    ----------
    inertia : float
        Everything that turns with the link's root (the link's own absolute
        angle): the drive's output fixture, kg m^2. A geared motor's rotor
        belongs in ``rotor_inertia``; counted here instead it would also turn
        with the previous link's tip (harmless for hub 0, whose housing is the
        base; on a later hub it adds Kg^2 Jm to that tip's rotary load).
    mass : float
        Mass of the hub, sitting at the tip of the previous link, kg. Default 0
        (hub 0 sits at the fixed base, where its mass does not move).
    housing_inertia : float
        Inertia of the motor body, bolted to the previous link's tip and
        turning with that tip's frame, kg m^2. Default 0. Must be 0 for hub 0.
    rotor_inertia : float
        Reflected rotor inertia Kg^2 Jm that turns with the joint's *relative*
        angle theta_i (the rotor spins relative to its housing through the
        gear), kg m^2; kinetic energy (1/2) J_r theta_i'^2. Default 0. Of the
        rotor's exact energy (1/2) Jm (w_housing + Kg theta_i')^2 the
        coupling term Kg Jm w_housing theta_i' (1/Kg of J_r) and the rotor's
        own (1/2) Jm w_housing^2 (1/Kg^2) are neglected, so with the joint
        locked the rotor adds nothing: it is not part of the previous link's
        tip load. A compliant drive (:class:`flexarm.hardware.Drive`) carries
        its rotor itself; this must then be 0.
    cable_stiffness : float
        A torsional spring k from the fixed base to this hub's housing, N m/rad
        (>= 0; default 0, none): what a cable bundle running from the base to
        the motor does. With the housing at absolute angle phi (the previous
        link's tip-frame angle, its joints plus its tip slopes) the cable puts
        the moment M0 - k phi on it, so it bends the previous link at rest
        (docs/design.md, section 2). Must be 0 for hub 0, whose housing is the
        base.
    cable_preload : float
        M0, the cable's moment on the housing at phi = 0, N m (default 0; the
        cable is relaxed at phi = M0 / k). Must be 0 for hub 0.
    joint_preload : float
        A constant torque on the joint this hub drives, N m (default 0): what
        crosses the joint and pulls one way over the arm's range (the leads
        of a motor or a gauge). It acts as the drive's torque does, between
        the housing and the link (positive turns theta_i up), and adds the
        potential -tau theta_i; a hub held by its drive carries it as a
        constant current. Not part of the result's ``joint_torque`` (the
        drive's torque less friction), as a cable's moment is not.
    """

    inertia: float
    mass: float = 0.0
    housing_inertia: float = 0.0
    rotor_inertia: float = 0.0
    cable_stiffness: float = 0.0
    cable_preload: float = 0.0
    joint_preload: float = 0.0

    def __post_init__(self) -> None:
        _check_real("hub", "inertia", self.inertia, nonneg=True, limits="inertia")
        _check_real("hub", "mass", self.mass, nonneg=True, limits="mass")
        _check_real("hub", "housing_inertia", self.housing_inertia, nonneg=True, limits="inertia")
        _check_real("hub", "rotor_inertia", self.rotor_inertia, nonneg=True, limits="inertia")
        _check_real("hub", "cable_stiffness", self.cable_stiffness, nonneg=True, limits="torsional_stiffness")
        for name in ("cable_preload", "joint_preload"):  # moments, either sign
            if abs(_check_real("hub", name, getattr(self, name))) > 1e6:
                raise ConfigError(f"hub.{name} = {getattr(self, name)!r}: must be between -1e6 and 1e6 N m")


@dataclass(frozen=True)
class Payload:
    """A rigid payload at the last link's tip.

    Parameters
    ----------
    mass : float
        kg, default 0.
    inertia : float
        About its centre, which sits at the tip; turns with the tip frame.
        kg m^2, default 0.
    """

    mass: float = 0.0
    inertia: float = 0.0

    def __post_init__(self) -> None:
        _check_real("payload", "mass", self.mass, nonneg=True, limits="mass")
        _check_real("payload", "inertia", self.inertia, nonneg=True, limits="inertia")


@dataclass(frozen=True)
class Arm:
    """A planar serial flexible arm (horizontal plane, no gravity).

    Parameters
    ----------
    links : tuple of Link
        From the base outwards; at least one.
    hubs : tuple of Hub
        One per link: ``hubs[i]`` turns ``links[i]``.
    payload : Payload
        At the last link's tip.
    name : str
        A label, used in reports.
    geometric_stiffening : bool
        Keep the centrifugal (geometric) stiffening of the spinning links
        (default); ``False`` gives the classical assumed-mode model, which
        softens with the spin rate (docs/design.md, section 2). A modelling
        choice rather than a physical parameter, kept on the arm so that it
        travels with it: to worker processes, into the ``arm`` record of every
        result and through TOML files.
    """

    links: tuple[Link, ...]
    hubs: tuple[Hub, ...]
    payload: Payload = field(default_factory=Payload)
    name: str = "arm"
    geometric_stiffening: bool = True

    def __post_init__(self) -> None:
        for name in ("links", "hubs"):
            v = getattr(self, name)
            if not isinstance(v, (list, tuple)):
                raise ConfigError(f"arm.{name} = {shown(v)}: must be a list or tuple of {name[:-1].title()}s")
            object.__setattr__(self, name, tuple(v))
        if len(self.links) < 1:
            raise ConfigError("arm.links: at least one link is needed, got 0")
        if len(self.links) > MAX_LINKS:
            raise ConfigError(f"arm.links: {len(self.links)} links; at most {MAX_LINKS} are supported")
        if len(self.hubs) != len(self.links):
            raise ConfigError(
                f"arm.hubs: {len(self.hubs)} hubs for {len(self.links)} links; give exactly one hub per link"
            )
        for i, ln in enumerate(self.links):
            if not isinstance(ln, Link):
                raise ConfigError(f"arm.links[{i}] = {shown(ln)}: must be a Link")
        for i, h in enumerate(self.hubs):
            if not isinstance(h, Hub):
                raise ConfigError(f"arm.hubs[{i}] = {shown(h)}: must be a Hub")
        if self.hubs[0].housing_inertia != 0.0:
            raise ConfigError(
                f"hubs[0].housing_inertia = {self.hubs[0].housing_inertia!r}: must be 0 "
                "(hub 0's housing is the fixed base)"
            )
        for name in ("cable_stiffness", "cable_preload"):
            if getattr(self.hubs[0], name) != 0.0:
                raise ConfigError(
                    f"hubs[0].{name} = {getattr(self.hubs[0], name)!r}: must be 0 "
                    "(hub 0's housing is the fixed base)"
                )
        if not isinstance(self.payload, Payload):
            raise ConfigError(f"arm.payload = {shown(self.payload)}: must be a Payload")
        if not isinstance(self.geometric_stiffening, bool):
            raise ConfigError(
                f"arm.geometric_stiffening = {shown(self.geometric_stiffening)}: must be true or false"
            )
        if not isinstance(self.name, str) or len(self.name) > MAX_NAME:
            raise ConfigError(
                f"arm.name = {shown(self.name)}: must be a string of at most {MAX_NAME} characters"
            )

    @property
    def n_links(self) -> int:
        """Number of links."""
        return len(self.links)

    @property
    def n_modes(self) -> tuple[int, ...]:
        """Modes per link."""
        return tuple(ln.modes for ln in self.links)

    def with_modes(self, modes: int | tuple[int, ...]) -> Arm:
        """A copy with ``modes`` assumed modes per link (one int for all, or one each).

        A per-mode damping ratio keeps its first ``modes`` entries; added modes
        take the last mode's ratio.
        """
        from dataclasses import replace

        if hasattr(modes, "__index__") and not isinstance(modes, bool):  # an int, numpy's too
            per = (modes.__index__(),) * self.n_links
        elif isinstance(modes, (list, tuple)):
            per = tuple(modes)
        else:
            raise ConfigError(f"modes = {shown(modes)}: give one count or {self.n_links} counts")
        if len(per) != self.n_links:
            raise ConfigError(f"modes = {shown(modes)}: give one count or {self.n_links} counts")

        def relinked(ln: Link, k: int) -> Link:
            z = ln.damping_ratio
            if isinstance(z, tuple) and isinstance(k, int) and k >= 0:
                z = tuple(z[: min(k, len(z))]) + (z[-1] if z else 0.0,) * max(k - len(z), 0)
            return replace(ln, modes=k, damping_ratio=z)

        return replace(self, links=tuple(relinked(ln, k) for ln, k in zip(self.links, per)))

    def tip_loads(self) -> list[tuple[float, float]]:
        """Mass (kg) and inertia about the next joint (kg m^2) each link carries at its tip.

        Everything outboard of link ``i``, taken rigid and straight
        (docs/design.md, section 2): for link i, M_L = sum of the outboard hub, link and payload
        masses; J_L = the outboard hub and housing inertias, the outboard beams
        (m l^2/3 about their root plus parallel-axis terms), the outboard hub
        masses and the payload, all about link i's tip.
        """
        loads = []
        n = self.n_links
        for i in range(n):
            mass = self.payload.mass
            inertia = self.payload.inertia
            # distance of each outboard point from link i's tip, along the straight chain
            r = 0.0
            for k in range(i + 1, n):
                hub, ln = self.hubs[k], self.links[k]
                mass += hub.mass + ln.mass
                inertia += hub.inertia + hub.housing_inertia + hub.mass * r**2
                inertia += ln.mass * (ln.length**2 / 3.0 + r * ln.length + r**2)
                r += ln.length
            inertia += self.payload.mass * r**2
            loads.append((mass, inertia))
        return loads

    # ------------------------------------------------------------------ TOML
    def to_dict(self) -> dict[str, Any]:
        """The arm as plain data (the TOML layout)."""

        def clean(obj: Any) -> dict[str, Any]:
            return {f.name: getattr(obj, f.name) for f in fields(obj) if getattr(obj, f.name) is not None}

        return {
            "name": self.name,
            "geometric_stiffening": self.geometric_stiffening,
            "links": [clean(ln) for ln in self.links],
            "hubs": [clean(h) for h in self.hubs],
            "payload": clean(self.payload),
        }

    def to_toml(self, comments: Mapping[str, str] | None = None) -> str:
        """The arm as TOML text, loadable by :func:`load_arm`.

        ``comments`` maps ``"links[0].mass"``-style keys (and section names
        such as ``"links[0]"``) to a comment written beside the value.
        """
        comments = dict(comments or {})
        units = {
            "length": "m",
            "mass": "kg",
            "flexural_rigidity": "N m^2",
            "youngs_modulus": "Pa",
            "width": "m",
            "thickness": "m",
            "modes": "assumed modes (0 = rigid)",
            "damping_ratio": "modal damping ratio",
            "inertia": "kg m^2",
            "housing_inertia": "kg m^2",
            "rotor_inertia": "kg m^2, on the relative joint angle",
            "cable_stiffness": "N m/rad, base to this hub's housing",
            "cable_preload": "N m, the cable's moment on the housing at angle 0",
            "joint_preload": "N m, a constant torque on the joint (what crosses it)",
        }
        d = self.to_dict()
        stiff = _toml_line(
            "geometric_stiffening",
            d["geometric_stiffening"],
            comments.get("geometric_stiffening", "centrifugal stiffening (false: classical AMM)"),
        )
        out = [f"name = {toml_value(d['name'])}", stiff, ""]
        for section in ("links", "hubs"):
            for i, entry in enumerate(d[section]):
                key = f"{section}[{i}]"
                head = f"[[{section}]]"
                if key in comments:
                    head += f"  # {comments[key]}"
                out.append(head)
                for k, v in entry.items():
                    c = comments.get(f"{key}.{k}", units.get(k, ""))
                    out.append(_toml_line(k, v, c))
                out.append("")
        head = "[payload]"
        if "payload" in comments:
            head += f"  # {comments['payload']}"
        out.append(head)
        for k, v in d["payload"].items():
            out.append(_toml_line(k, v, comments.get(f"payload.{k}", units.get(k, ""))))
        return "\n".join(out) + "\n"

    def save(self, path: str | Path) -> None:
        """Write the arm to a TOML file (UTF-8, atomically: :func:`flexarm._io.write_text`)."""
        from ._io import write_text

        write_text(path, self.to_toml())


def _toml_line(key: str, value: Any, comment: str) -> str:
    text = f"{key} = {toml_value(value)}"
    return f"{text:<31} # {comment}" if comment else text


def _fields_of(cls: type) -> list[str]:
    return [f.name for f in fields(cls)]


def _build(cls: type, where: str, data: object) -> Any:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: must be a table of keys, got {shown(data)}")
    valid = _fields_of(cls)
    for key in data:
        if key not in valid:
            raise unknown_choice(f"key in {where}:", key, valid)
    try:
        return cls(**data)
    except TypeError as exc:  # a required key is missing
        required = [f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING]
        missing = [r for r in required if r not in data]
        raise ConfigError(f"{where}: missing required key(s) {', '.join(missing)}") from exc
    except ConfigError as exc:
        msg = str(exc)
        # name the exact table: "link.mass" -> "links[1].mass"
        head = where.split("[")[0].rstrip("s")
        if msg.startswith(head + ".") or msg.startswith(head + ":"):
            msg = where + msg[len(head) :]
        raise ConfigError(msg) from None


def arm_from_dict(data: Mapping[str, Any], *, source: str = "arm") -> Arm:
    """Build an :class:`Arm` from plain data laid out as the TOML file.

    Unknown keys are refused with the list of valid ones; every error names
    ``source`` (the file), the table and key, the value and what is allowed.
    """
    try:
        return _arm_from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def _arm_from_dict(data: Mapping[str, Any]) -> Arm:
    valid = ["name", "geometric_stiffening", "links", "hubs", "payload"]
    if not isinstance(data, Mapping):
        raise ConfigError(f"must be a table of keys, got {shown(data)}")
    for key in data:
        if key not in valid:
            raise unknown_choice("top-level key", key, valid)
    for key in ("links", "hubs"):
        if key not in data:
            raise ConfigError(f"missing [[{key}]] tables")
        if not isinstance(data[key], (list, tuple)):
            raise ConfigError(f"{key} = {shown(data[key])}: must be an array of tables ([[{key}]])")
        if len(data[key]) > MAX_LINKS:
            raise ConfigError(f"{len(data[key])} [[{key}]] tables; at most {MAX_LINKS} are supported")
    links = tuple(_build(Link, f"links[{i}]", d) for i, d in enumerate(data["links"]))
    hubs = tuple(_build(Hub, f"hubs[{i}]", d) for i, d in enumerate(data["hubs"]))
    payload = _build(Payload, "payload", data.get("payload", {}))
    name = data.get("name", "arm")
    if not isinstance(name, str) or len(name) > MAX_NAME:
        raise ConfigError(f"name = {shown(name)}: must be a string of at most {MAX_NAME} characters")
    stiffening = data.get("geometric_stiffening", True)
    if not isinstance(stiffening, bool):
        raise ConfigError(f"geometric_stiffening = {shown(stiffening)}: must be true or false")
    return Arm(links=links, hubs=hubs, payload=payload, name=name, geometric_stiffening=stiffening)


def load_arm(path: str | Path) -> Arm:
    """Load an arm from a TOML file.

    Raises
    ------
    ConfigError
        If the file is missing, is not valid TOML (with line and column), or
        holds an unknown key or a bad value.
    """
    from ._io import parse_toml, read_text

    path = Path(path)
    return arm_from_dict(parse_toml(read_text(path), str(path)), source=str(path))
