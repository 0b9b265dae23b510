"""Scenario files: a closed-loop study written down as TOML, every key with its unit.

A scenario names the truth plant (a preset, how many modes, the payload the
controller does not know, the drives' current limit), the nominal design
model the controllers are built from, the sample rate, the references, the
external disturbance, the state-feedback gains and the observers to compare.
The paper's study ships as the scenario ``paper``
(``flexarm/data/scenarios/paper.toml``, every number explained in it);
:func:`load_scenario` reads it or any file of the same layout, and
:meth:`Scenario.build` turns it into the objects :func:`flexarm.simulate`
takes. :data:`SCHEMA` documents every key (``flexarm reproduce --help`` and
the README's reference list are made from it).

Unknown keys, wrong types and out-of-range values are refused with one-line
errors naming the key (and the nearest valid key for a misspelling).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._io import parse_toml, read_text
from .control import LinearController, lqr, paper_sfc_gains, state_feedback
from .errors import ConfigError, unknown_choice
from .hardware import Drive, Sensors, quanser_drives, quanser_sensors
from .model import ArmModel
from .observers import REGISTRY, CompositeController, build_observer
from .params import Arm, load_arm
from .presets import PRESETS, preset, preset_drives, preset_sensors
from .signals import Sinusoid
from .variants import vary

__all__ = ["SCHEMA", "SCENARIOS", "Scenario", "StudySetup", "load_scenario"]

FloatArray = NDArray[np.float64]

#: the scenarios shipped with the package, by name
SCENARIOS = ("paper",)


def _column(label: str, spec: dict[str, Any]) -> Any:
    """The column name of observer table ``[observers.LABEL]``: its ``column`` key, else SFC+LABEL."""
    return spec.get("column", f"SFC+{label}")


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _pos_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def _per_joint(pred: Callable[[float], bool]) -> Callable[[Any], bool]:
    def check(v: Any) -> bool:
        vals = v if isinstance(v, list) else [v]
        return len(vals) > 0 and all(_num(x) and pred(float(x)) for x in vals)

    return check


_positive = _per_joint(lambda x: x > 0)
_finite = _per_joint(math.isfinite)
_positive_finite = _per_joint(lambda x: x > 0 and math.isfinite(x))
_nonneg = _per_joint(lambda x: x >= 0 and math.isfinite(x))


def _is_str(v: Any) -> bool:
    return isinstance(v, str)


#: Every key of a scenario file: section -> key -> (check, allowed values in words, meaning with units).
SCHEMA: dict[str, dict[str, tuple[Callable[[Any], bool], str, str]]] = {
    "scenario": {
        "name": (lambda v: isinstance(v, str), "a string", "the scenario's name"),
        "version": (_pos_int, "an integer >= 1", "version of the scenario's numbers (bump on any change)"),
        "description": (lambda v: isinstance(v, str), "a string", "what the scenario is"),
        "periods": (_pos_int, "an integer >= 1", "duration in whole periods of the reference"),
        "sample_rate_hz": (_positive_finite, "a number > 0", "controller sample rate, Hz"),
        "seed": (
            lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
            "an integer >= 0",
            "sensor-noise seed",
        ),
    },
    "plant": {
        "preset": (lambda v: v in PRESETS, f"one of {', '.join(sorted(PRESETS))}", "the truth arm"),
        "arm": (
            _is_str,
            "a path, relative to the scenario file",
            "the truth arm as an arm TOML file, instead of preset",
        ),
        "modes": (
            lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
            "an integer >= 0",
            "assumed modes per link of the truth plant",
        ),
        "payload_mass_factor": (_positive_finite, "a number > 0", "truth payload mass / nominal (-)"),
        "payload_inertia_factor": (_positive_finite, "a number > 0", "truth payload inertia / nominal (-)"),
        "current_limit_a": (
            _positive,
            "a number > 0 (inf: no saturation), or one per joint",
            "drive current limit, A (default: the preset's drives)",
        ),
    },
    "design": {
        "preset": (
            lambda v: v in PRESETS,
            f"one of {', '.join(sorted(PRESETS))}",
            "the nominal model the controllers know",
        ),
        "arm": (
            _is_str,
            "a path, relative to the scenario file",
            "the nominal arm as an arm TOML file, instead of preset",
        ),
        "modes": (
            lambda v: v == 1,
            "1",
            "modes per link of the design model (the measured state is its state)",
        ),
    },
    "drives": {
        "ktg_nm_per_a": (
            _positive_finite,
            "numbers > 0, one per joint",
            "torque per ampere at the load shaft, N m/A",
        ),
        "viscous_friction": (_nonneg, "numbers >= 0, one per joint", "hub viscous friction, N m s/rad"),
        "coulomb_friction": (_nonneg, "numbers >= 0, one per joint", "hub Coulomb friction, N m"),
        "current_gain": (
            _positive_finite,
            "numbers > 0, one per joint",
            "current amplifier gain, applied / commanded current, - (default 1)",
        ),
        "current_lag_s": (
            _nonneg,
            "numbers >= 0, one per joint",
            "current amplifier first-order lag time constant, s (default 0: none)",
        ),
        "friction_law": (
            lambda v: all(x in ("tanh", "lugre") for x in (v if isinstance(v, list) else [v])),
            "'tanh' or 'lugre', or one per joint",
            "hub friction law (default 'tanh'; see flexarm.hardware)",
        ),
        "static_friction": (_nonneg, "numbers >= 0, one per joint", "LuGre static friction F_s, N m"),
        "stribeck_velocity": (
            _positive_finite,
            "numbers > 0, one per joint",
            "LuGre Stribeck velocity, rad/s",
        ),
        "bristle_stiffness": (
            _nonneg,
            "numbers >= 0, one per joint",
            "LuGre bristle stiffness sigma0, N m/rad",
        ),
        "bristle_damping": (
            _nonneg,
            "numbers >= 0, one per joint",
            "LuGre bristle damping sigma1, N m s/rad",
        ),
        "drive_stiffness": (
            _positive,
            "numbers > 0 (inf: rigid), one per joint",
            "drive (gear) stiffness between rotor and hub, N m/rad (default inf: rigid)",
        ),
        "drive_damping": (
            _nonneg,
            "numbers >= 0, one per joint",
            "damper across the drive spring, N m s/rad",
        ),
        "rotor_inertia": (
            _nonneg,
            "numbers >= 0, one per joint",
            "rotor inertia at the load side Kg^2 Jm of a compliant drive, kg m^2",
        ),
        "current_delay_samples": (
            _per_joint(lambda x: x >= 0 and float(x).is_integer()),
            "integers >= 0, one per joint",
            "delay between commanded and applied current, samples (default 0)",
        ),
    },
    "sensors": {
        "gauge_scale": (
            _positive_finite,
            "numbers > 0, one per joint",
            "strain-gauge calibration scale, - (the gauge channel reads it times the deflection angle)",
        ),
    },
    "reference": {
        "amplitude_deg": (_finite, "a number or one per joint", "hub-angle reference amplitude, deg"),
        "frequency_hz": (
            _positive_finite,
            "a number > 0 or one per joint",
            "reference frequency, Hz (the first sets the period)",
        ),
    },
    "disturbance": {
        "amplitude_nm": (_finite, "a number or one per joint", "external joint torque amplitude, N m"),
        "frequency_hz": (_positive_finite, "a number > 0 or one per joint", "its frequency, Hz"),
        "phase_deg": (_finite, "a number or one per joint", "its phase, deg (default 0)"),
    },
    "calibration": {
        "target_sfc_rmse_deg": (
            _positive_finite,
            "numbers > 0, one per joint",
            "the SFC hub RMSE the disturbance amplitudes were calibrated to, deg",
        ),
        "method": (
            lambda v: isinstance(v, str),
            "a string",
            "how the calibration was done (a record, not used)",
        ),
    },
    "controller": {
        "gains": (
            lambda v: (
                v in ("paper", "lqr", "lqr-decentralised")
                or (isinstance(v, list) and all(isinstance(r, list) for r in v))
            ),
            "'paper', 'lqr', 'lqr-decentralised' or per-link rows [[A/rad, A/rad, A s/rad, A s/rad], ...]",
            "state-feedback gains of eq. 23 on [theta_i, alpha_i, theta_i', alpha_i']",
        ),
    },
}
_REQUIRED = {
    "scenario": ("periods", "sample_rate_hz"),
    "plant": (),
    "design": (),
    "reference": ("amplitude_deg", "frequency_hz"),
    "controller": ("gains",),
}
_SECTIONS = [*SCHEMA, "observers"]


@dataclass(frozen=True)
class StudySetup:
    """A scenario built into the objects of a simulation (see :meth:`Scenario.build`)."""

    plant: ArmModel
    design: ArmModel
    drives: tuple[Drive, ...]
    sensors: Sensors
    sample_rate: float  # Hz
    duration: float  # s
    reference: list[Sinusoid]  # rad
    disturbance: list[Sinusoid]  # N m
    P0: FloatArray  # nominal hub inertias, kg m^2
    gains: FloatArray  # (N, 4N) SFC gains, A/rad and A s/rad
    controllers: dict[str, Any]  # column name -> controller
    observers: dict[str, Any] = field(default_factory=dict)  # column name -> observer
    seed: int = 0

    def simulate_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :func:`flexarm.simulate` besides the controller."""
        return {
            "drives": self.drives,
            "sensors": self.sensors,
            "sample_rate": self.sample_rate,
            "duration": self.duration,
            "reference": self.reference,
            "disturbance": self.disturbance,
            "seed": self.seed,
        }


@dataclass(frozen=True)
class Scenario:
    """A validated scenario file. ``data`` is the parsed TOML; ``sha256`` hashes its bytes."""

    data: dict[str, Any]
    source: str
    sha256: str
    text: str = field(repr=False, default="")
    base_dir: str | None = None  # where relative arm paths are found

    @property
    def name(self) -> str:
        return str(self.data.get("scenario", {}).get("name", Path(self.source).stem))

    def with_values(self, section: str, **values: Any) -> Scenario:
        """A copy with keys of one section replaced (validated; the hash is of the new content)."""
        data = {k: dict(v) if isinstance(v, dict) else v for k, v in self.data.items()}
        data.setdefault(section, {}).update(values)
        return _validated(data, f"{self.source} (modified)", repr(sorted(data.items())), self.base_dir)

    def build(self) -> StudySetup:
        """The plant, design model, drives, signals and controllers this scenario describes."""
        d = self.data
        sc, pl = d["scenario"], d["plant"]
        arm = self._arm("plant")
        if "modes" in pl:
            arm = arm.with_modes(pl["modes"])
        arm, _ = vary(
            arm,
            payload_mass=pl.get("payload_mass_factor", 1.0),
            payload_inertia=pl.get("payload_inertia_factor", 1.0),
        )
        plant = ArmModel(arm)
        N = plant.n_links
        design = ArmModel(self._arm("design").with_modes(1))
        if design.n_links != N:
            raise ConfigError(f"[design]: {design.n_links} links, the plant has {N}")
        drives = self._drives(N)
        fs = float(sc["sample_rate_hz"])
        ref_a = np.radians(self._joint("reference", "amplitude_deg", N))
        ref_f = self._joint("reference", "frequency_hz", N)
        duration = sc["periods"] / ref_f[0]
        dist = d.get("disturbance", {})
        if dist:
            da = self._joint("disturbance", "amplitude_nm", N)
            dfq = self._joint("disturbance", "frequency_hz", N)
            dph = np.radians(self._joint("disturbance", "phase_deg", N, default=0.0))
            disturbance = [Sinusoid(float(a), float(f), float(p)) for a, f, p in zip(da, dfq, dph)]
        else:
            disturbance = [Sinusoid(0.0, 1.0) for _ in range(N)]
        P0 = np.diag(design.reduced_hub_dynamics(design.configuration(np.zeros(N)))[0]).copy()
        g = d["controller"]["gains"]
        sfc: LinearController
        if g == "paper":
            if N != 2:
                raise ConfigError(f"controller.gains = 'paper': the paper's gains are for 2 joints, not {N}")
            sfc = state_feedback(paper_sfc_gains(), name="sfc")
        elif g in ("lqr", "lqr-decentralised"):
            sfc, _ = lqr(design, drives, decentralised=g == "lqr-decentralised")
        else:
            sfc = state_feedback(g, name="sfc")
            if sfc.n_inputs != N:
                raise ConfigError(f"controller.gains: {sfc.n_inputs} rows for {N} joints")
        G = -sfc.Dc[:, : 4 * N]
        ktg = [dr.ktg for dr in drives]
        limit = [dr.current_limit for dr in drives]
        controllers: dict[str, Any] = {"SFC": sfc}
        observers: dict[str, Any] = {}
        for label, spec in d.get("observers", {}).items():
            opts = {k: v for k, v in spec.items() if k not in ("kind", "column")}
            obs = build_observer(spec["kind"], P0, 1.0 / fs, opts, where=f"observers.{label}")
            column = _column(label, spec)
            observers[column] = obs
            controllers[column] = CompositeController(G, obs, ktg, limit, name=column)
        return StudySetup(
            plant=plant,
            design=design,
            drives=drives,
            sensors=self._sensors(N),
            sample_rate=fs,
            duration=float(duration),
            reference=[Sinusoid(float(a), float(f)) for a, f in zip(ref_a, ref_f)],
            disturbance=disturbance,
            P0=P0,
            gains=G,
            controllers=controllers,
            observers=observers,
            seed=int(sc.get("seed", 0)),
        )

    def _arm(self, section: str) -> Arm:
        sec = self.data[section]
        if "preset" in sec:
            return preset(sec["preset"])
        path = Path(sec["arm"])
        if not path.is_absolute() and self.base_dir:
            path = Path(self.base_dir) / path
        return load_arm(path)

    def _sensors(self, N: int) -> Sensors:
        """The plant preset's sensors; for an arm file Quanser's on 2 joints (the rig this scenario
        format was written for), ideal ones otherwise; with [sensors] gauge_scale."""
        pl = self.data["plant"]
        if "preset" in pl:
            sensors = preset_sensors(pl["preset"])
        else:
            sensors = quanser_sensors() if N == 2 else Sensors((0.0,) * N, (0.0,) * N)
        if "gauge_scale" in self.data.get("sensors", {}):
            scale = self._joint("sensors", "gauge_scale", N)
            sensors = replace(sensors, gauge_scale=tuple(float(v) for v in scale))
        return sensors

    def _drives(self, N: int) -> tuple[Drive, ...]:
        """The preset's drives (Quanser's for a 2-joint arm file), with [drives] and the current limit."""
        pl, dv = self.data["plant"], self.data.get("drives", {})
        if "preset" in pl:
            drives = tuple(preset_drives(pl["preset"]))
        elif N == 2:
            drives = quanser_drives()
        elif "ktg_nm_per_a" in dv:
            drives = tuple(Drive(ktg=1.0) for _ in range(N))
        else:
            raise ConfigError(f"[drives]: give ktg_nm_per_a for the {N} joints of plant.arm (N m/A)")
        if len(drives) != N:
            raise ConfigError(f"plant: {N} joints, but its preset has {len(drives)} drives")
        changes: list[dict[str, Any]] = [{} for _ in range(N)]  # one replace per drive: the LuGre
        for key, attr in (  # fields are checked together
            ("ktg_nm_per_a", "ktg"),
            ("viscous_friction", "viscous_friction"),
            ("coulomb_friction", "coulomb_friction"),
            ("current_gain", "current_gain"),
            ("current_lag_s", "current_lag"),
            ("current_delay_samples", "current_delay"),
            ("static_friction", "static_friction"),
            ("stribeck_velocity", "stribeck_velocity"),
            ("bristle_stiffness", "bristle_stiffness"),
            ("bristle_damping", "bristle_damping"),
            ("drive_stiffness", "drive_stiffness"),
            ("drive_damping", "drive_damping"),
            ("rotor_inertia", "rotor_inertia"),
        ):
            if key in dv:
                vals = self._joint("drives", key, N)
                cast = int if attr == "current_delay" else float
                for ch, v in zip(changes, vals):
                    ch[attr] = cast(v)
        if "friction_law" in dv:
            law = dv["friction_law"]
            laws = law if isinstance(law, list) else [law] * N
            if len(laws) != N:
                raise ConfigError(f"drives.friction_law = {law!r}: give one value or {N} (one per joint)")
            for ch, v in zip(changes, laws):
                ch["friction_law"] = v
        drives = tuple(replace(dr, **ch) for dr, ch in zip(drives, changes))
        if "current_limit_a" in pl:
            lim = self._joint("plant", "current_limit_a", N)
            drives = tuple(replace(dr, current_limit=float(v)) for dr, v in zip(drives, lim))
        return drives

    def _joint(self, section: str, key: str, N: int, default: float | None = None) -> FloatArray:
        v = self.data.get(section, {}).get(key, default)
        a = np.atleast_1d(np.asarray(v, dtype=float))
        if a.size == 1:
            a = np.full(N, a[0])
        if a.size != N:
            raise ConfigError(f"{section}.{key} = {v!r}: give one value or {N} (one per joint)")
        return a


def _validated(data: dict[str, Any], source: str, text: str, base_dir: str | None = None) -> Scenario:
    for sec in data:
        if sec not in _SECTIONS:
            raise unknown_choice(f"section in {source}:", sec, _SECTIONS)
        if not isinstance(data[sec], dict):
            raise ConfigError(f"{source}: [{sec}] must be a table")
    for sec, keys in SCHEMA.items():
        for key, value in data.get(sec, {}).items():
            if key not in keys:
                raise unknown_choice(f"key in [{sec}] of {source}:", key, keys)
            check, allowed, _ = keys[key]
            if not check(value):
                raise ConfigError(f"{source}: {sec}.{key} = {value!r}: must be {allowed}")
    for sec, required in _REQUIRED.items():
        for key in required:
            if key not in data.get(sec, {}):
                raise ConfigError(f"{source}: missing {sec}.{key} ({SCHEMA[sec][key][2]})")
    for sec in ("plant", "design"):
        given = [k for k in ("preset", "arm") if k in data.get(sec, {})]
        if len(given) != 1:
            raise ConfigError(f"{source}: [{sec}] needs exactly one of preset = NAME or arm = FILE.toml")
    for label, spec in data.get("observers", {}).items():
        if not isinstance(spec, dict) or "kind" not in spec:
            raise ConfigError(
                f"{source}: [observers.{label}] needs kind = one of {', '.join(sorted(REGISTRY))}"
            )
        if spec["kind"] not in REGISTRY:
            raise unknown_choice(f"observers.{label}.kind in {source}:", spec["kind"], REGISTRY)
    columns = ["SFC"]
    for label, spec in data.get("observers", {}).items():
        col = _column(label, spec)
        bad = (
            not isinstance(col, str)
            or not col
            or any(ch in col for ch in '/\\:*?"<>|')
            or col.startswith(".")
        )
        if bad:
            raise ConfigError(
                f"{source}: observers.{label}: column {col!r} must be a name usable as a file name "
                '(no / \\ : * ? " < > |)'
            )
        if col in columns:
            taken = ", ".join(columns)
            raise ConfigError(f"{source}: observers.{label}: column {col!r} is already taken ({taken})")
        columns.append(col)
    sha = hashlib.sha256(text.encode()).hexdigest()
    return Scenario(data=data, source=source, sha256=sha, text=text, base_dir=base_dir)


def load_scenario(name_or_path: str | Path = "paper") -> Scenario:
    """A shipped scenario by name (``"paper"``) or a scenario TOML file by path.

    Raises
    ------
    ConfigError
        Missing file, invalid TOML (with line and column), unknown section or
        key (with the nearest valid one), or a value out of range.
    """
    s = str(name_or_path)
    if s in SCENARIOS:
        text = resources.files("flexarm").joinpath("data", "scenarios", f"{s}.toml").read_text()
        source = f"scenario {s!r}"
        base_dir = None
    else:
        path = Path(s)
        if path.suffix != ".toml" and not path.exists():
            raise unknown_choice("scenario", s, [*SCENARIOS, "<file>.toml"])
        text = read_text(path)
        source = str(path)
        base_dir = str(path.parent)
    return _validated(parse_toml(text, source), source, text, base_dir)


def schema_reference() -> str:
    """Every key of a scenario file with its meaning, units and allowed values, as Markdown."""
    from .observers import OPTION_DOCS

    lines = [
        "# Scenario file reference",
        "",
        "Every key a scenario file (`flexarm init`, `flexarm simulate`, `flexarm reproduce --scenario`)",
        "takes, with its unit and allowed values. Generated by `python -m flexarm.scenario` from",
        "`flexarm.scenario.SCHEMA` and `flexarm.observers.OPTION_DOCS`; `tests/test_runs.py` checks",
        "that this page matches them. Per-joint values take one number (all joints) or a list.",
        "",
    ]
    for sec, keys in SCHEMA.items():
        req = _REQUIRED.get(sec, ())
        lines += [f"## [{sec}]", ""]
        if sec in ("plant", "design"):
            lines += ["Exactly one of `preset` and `arm`.", ""]
        lines += ["| key | meaning, unit | allowed | required |", "|---|---|---|---|"]
        for key, (_, allowed, meaning) in keys.items():
            lines.append(f"| `{key}` | {meaning} | {allowed} | {'yes' if key in req else ''} |")
        lines.append("")
    lines += [
        "## [observers.LABEL]",
        "",
        "One table per observer; the column is named `SFC+LABEL` and runs the SFC with that observer",
        "(paper eq. 22). `kind` picks the observer; `column` renames the column (unique, usable as a",
        "file name, not `SFC`); the other keys are the observer's options:",
        "",
        "| kind | option | meaning, unit (default) |",
        "|---|---|---|",
    ]
    for kind, opts in OPTION_DOCS.items():
        for opt, doc in opts.items():
            lines.append(f"| `{kind}` | `{opt}` | {doc} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # python -m flexarm.scenario > docs/scenario-reference.md
    print(schema_reference(), end="")
