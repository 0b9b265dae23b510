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
errors naming the key (and the nearest valid key for a misspelling), at every
depth (per-joint lists, gain rows, observer options).

Before any work, :meth:`Scenario.build` estimates the run's size from the file
(:func:`estimate_work`: samples x columns x channels in bytes, samples x RK4
substeps x columns) and refuses, in one line with the estimate and the limit, a
run over :data:`MAX_MEMORY_BYTES` or :data:`MAX_RK4_STEPS` (:func:`check_work`;
``build(max_memory=..., max_steps=...)`` overrides them).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._checks import as_float, is_count, is_number
from ._io import parse_toml, read_text, toml_value
from .control import LinearController, lqr, paper_sfc_gains, state_feedback
from .errors import ConfigError, shown, unknown_choice
from .hardware import Drive, Sensors, quanser_drives, quanser_sensors
from .model import ArmModel
from .observers import REGISTRY, CompositeController, build_observer
from .params import Arm, load_arm
from .presets import PRESETS, preset, preset_drives, preset_sensors
from .signals import Sinusoid
from .simulate import RUN_MAX_MEMORY_BYTES
from .variants import vary

__all__ = [
    "DRIVE_KEYS",
    "MAX_MEMORY_BYTES",
    "MAX_RK4_STEPS",
    "SCENARIOS",
    "SCHEMA",
    "Scenario",
    "StudySetup",
    "WorkEstimate",
    "check_work",
    "estimate_work",
    "hardware_sections",
    "load_scenario",
]

FloatArray = NDArray[np.float64]

#: the scenarios shipped with the package, by name
SCENARIOS = ("paper",)


def _column(label: str, spec: dict[str, Any]) -> Any:
    """The column name of observer table ``[observers.LABEL]``: its ``column`` key, else SFC+LABEL."""
    return spec.get("column", f"SFC+{label}")


#: the most joints a per-joint list, or rows a gain matrix, may have (an arm has at most 16 links)
MAX_JOINTS = 16
#: the most observer tables a scenario may have
MAX_OBSERVERS = 32
#: an observer column's name: a letter or digit, then letters, digits and . _ + -, 64 characters at most
#: (the name becomes file names: COLUMN.csv, COLUMN.npz, ...)
COLUMN_RULE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,63}")
_COLUMN_WORDS = "1 to 64 characters: letters, digits and . _ + -, starting with a letter or digit"


def _per_joint(pred: Callable[[float], bool]) -> Callable[[Any], bool]:
    def check(v: Any) -> bool:
        vals = v if isinstance(v, list) else [v]
        return 0 < len(vals) <= MAX_JOINTS and all(is_number(x) and pred(as_float(x)) for x in vals)

    return check


_positive = _per_joint(lambda x: x > 0)
_finite = _per_joint(math.isfinite)
_positive_finite = _per_joint(lambda x: x > 0 and math.isfinite(x))
_nonneg = _per_joint(lambda x: x >= 0 and math.isfinite(x))


def _within(lo: float, hi: float, *, open_lo: bool = False) -> Callable[[Any], bool]:
    """Numbers (one, or one per joint) in [lo, hi] (or (lo, hi] with ``open_lo``)."""
    return _per_joint(lambda x: (lo < x if open_lo else lo <= x) and x <= hi)


def _number_within(lo: float, hi: float, *, open_lo: bool = True) -> Callable[[Any], bool]:
    """One number (not a list) in (lo, hi], or [lo, hi] with ``open_lo=False``."""
    return lambda v: (
        is_number(v) and (lo < as_float(v) if open_lo else lo <= as_float(v)) and as_float(v) <= hi
    )


def _is_str(v: Any) -> bool:
    return isinstance(v, str)


def _preset_name(v: Any) -> bool:
    return isinstance(v, str) and v in PRESETS


def _gain_rows(v: Any) -> bool:
    """Rows of finite gains: 1 to MAX_JOINTS rows, all of one length (4 per link, or 4N)."""
    if not isinstance(v, list) or not 0 < len(v) <= MAX_JOINTS:
        return False
    if not all(isinstance(r, list) for r in v) or len({len(r) for r in v}) != 1:
        return False
    if not 0 < len(v[0]) <= 4 * MAX_JOINTS:  # the shape against the plant: build() (state_feedback)
        return False
    return all(is_number(x) and math.isfinite(as_float(x)) for r in v for x in r)


#: Every key of a scenario file: section -> key -> (check, allowed values in words, meaning with units).
SCHEMA: dict[str, dict[str, tuple[Callable[[Any], bool], str, str]]] = {
    "scenario": {
        "name": (lambda v: isinstance(v, str), "a string", "the scenario's name"),
        "version": (is_count, "an integer >= 1", "version of the scenario's numbers (bump on any change)"),
        "description": (lambda v: isinstance(v, str), "a string", "what the scenario is"),
        "periods": (is_count, "an integer >= 1", "duration in whole periods of the reference"),
        "sample_rate_hz": (
            _number_within(0.0, 1e7),
            "a number > 0 and <= 1e7",
            "controller sample rate, Hz",
        ),
        "seed": (
            lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
            "an integer >= 0",
            "sensor-noise seed",
        ),
    },
    "plant": {
        "preset": (_preset_name, f"one of {', '.join(sorted(PRESETS))}", "the truth arm"),
        "arm": (
            _is_str,
            "a path, relative to the scenario file",
            "the truth arm as an arm TOML file, instead of preset",
        ),
        "modes": (
            lambda v: isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 12,
            "an integer from 0 to 12",
            "assumed modes per link of the truth plant",
        ),
        "payload_mass_factor": (
            _number_within(1e-3, 1e3, open_lo=False),
            "a number from 0.001 to 1000",
            "truth payload mass / nominal (-)",
        ),
        "payload_inertia_factor": (
            _number_within(1e-3, 1e3, open_lo=False),
            "a number from 0.001 to 1000",
            "truth payload inertia / nominal (-)",
        ),
        "current_limit_a": (
            _positive,
            "a number > 0 (inf: no saturation), or one per joint",
            "drive current limit, A (default: the preset's drives)",
        ),
    },
    "design": {
        "preset": (
            _preset_name,
            f"one of {', '.join(sorted(PRESETS))}",
            "the nominal model the controllers know",
        ),
        "arm": (
            _is_str,
            "a path, relative to the scenario file",
            "the nominal arm as an arm TOML file, instead of preset",
        ),
        "modes": (
            lambda v: isinstance(v, int) and not isinstance(v, bool) and v == 1,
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
            lambda v: all(x in Drive.FRICTION_LAWS for x in (v if isinstance(v, list) else [v])),
            (
                ", ".join(map(repr, Drive.FRICTION_LAWS[:-1]))
                + f" or {Drive.FRICTION_LAWS[-1]!r}, or one per joint"
            ),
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
        "elastic_fraction": (
            _per_joint(lambda x: 0 <= x < 1),
            "numbers >= 0 and < 1, one per joint",
            "elasto-plastic friction's elastic fraction kb, - (elastic below z_ba = kb F_c / sigma0; "
            "default 0)",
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
        "gauge_noise": (
            _within(0.0, 1.0),
            "numbers from 0 to 1, one per joint",
            "standard deviation of the white noise on each gauge reading, rad (before the gauge low-pass "
            "with gauge_bias_removal, after it otherwise; absent: the plant preset's)",
        ),
        "gauge_scale": (
            _positive_finite,
            "numbers > 0, one per joint",
            "strain-gauge calibration scale, - (the gauge channel reads it times the deflection angle)",
        ),
        "gauge_cutoff_hz": (
            _within(0.0, 1e6),
            "numbers >= 0, one per joint",
            "cut-off of a low-pass on each gauge channel, Hz (0: none; absent: the plant preset's)",
        ),
        "gauge_damping": (
            _number_within(0.0, 1e3, open_lo=False),
            "a number from 0 to 1e3",
            "damping ratio of a second-order gauge low-pass, - (0: first order; absent: the plant preset's)",
        ),
        "discretisation": (
            lambda v: v in Sensors.CHOICES["discretisation"],
            " or ".join(map(repr, Sensors.CHOICES["discretisation"])),
            "how the velocity and gauge filters are discretised (absent: the plant preset's; 'euler' is "
            "Quanser's controller, run by Simulink's ode1)",
        ),
        "gauge_rate": (
            lambda v: v in Sensors.CHOICES["gauge_rate"],
            " or ".join(map(repr, Sensors.CHOICES["gauge_rate"])),
            "each gauge's rate: the differentiator on the read channel, or the derivative of its "
            "low-pass (absent: the plant preset's)",
        ),
        "gauge_bias_removal": (
            lambda v: isinstance(v, bool),
            "true or false",
            "the rig's software removes the gauges' bias at the filters' input (QUARC's Bias Removal, "
            "as Quanser's controller): the gauge noise enters before the filters, as an ADC's (a "
            "scenario's gauges are live from the start, so there is no bias window; absent: the plant "
            "preset's)",
        ),
    },
    "reference": {
        "amplitude_deg": (
            _within(-1e4, 1e4),
            "a number from -1e4 to 1e4 or one per joint",
            "hub-angle reference amplitude, deg",
        ),
        "frequency_hz": (
            _within(0.0, 1e6, open_lo=True),
            "a number > 0 and <= 1e6 or one per joint",
            "reference frequency, Hz (the first sets the period)",
        ),
    },
    "disturbance": {
        "amplitude_nm": (
            _within(-1e6, 1e6),
            "a number from -1e6 to 1e6 or one per joint",
            "external joint torque amplitude, N m",
        ),
        "frequency_hz": (
            _within(0.0, 1e6, open_lo=True),
            "a number > 0 and <= 1e6 or one per joint",
            "its frequency, Hz",
        ),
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
            lambda v: (isinstance(v, str) and v in ("paper", "lqr", "lqr-decentralised")) or _gain_rows(v),
            "'paper', 'lqr', 'lqr-decentralised' or per-link rows of finite gains "
            "[[A/rad, A/rad, A s/rad, A s/rad], ...] (or N rows of 4N)",
            "state-feedback gains of eq. 23 on [theta_i, alpha_i, theta_i', alpha_i'] ('lqr': "
            "flexarm.control.lqr on the design model, through the plant's sensors when a gauge "
            "has a low-pass or a calibration scale)",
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
            "max_memory": math.inf,  # the scenario's own work estimate was checked when it was built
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

    def build(self, *, max_memory: float | None = None, max_steps: float | None = None) -> StudySetup:
        """The plant, design model, drives, signals and controllers this scenario describes.

        The run's size is checked first (:func:`estimate_work`, :func:`check_work`):
        ``max_memory`` (bytes, default :data:`MAX_MEMORY_BYTES`) and ``max_steps``
        (RK4 steps, default :data:`MAX_RK4_STEPS`) bound it.
        """
        d = self.data
        sc = d["scenario"]
        plant = self._plant_model()
        check_work(estimate_work(self, plant), max_memory=max_memory, max_steps=max_steps)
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
            # through the sensors when a gauge reads through a low-pass (a state-feedback design's
            # deflection gains can destabilise the loop through it: flexarm.control.lqr) or a scale
            sensors = self._sensors(N)
            sensed = sensors.has_gauge_lowpass or np.any(sensors.gauge_scales(N) != 1.0)
            through = sensors if sensed else None
            dec = g == "lqr-decentralised"
            sfc, _ = lqr(design, drives, decentralised=dec, sensors=through, sample_rate=fs)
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

    def _plant_model(self) -> ArmModel:
        """The truth plant: the arm with [plant] modes and payload factors."""
        pl = self.data["plant"]
        arm = self._arm("plant")
        if "modes" in pl:
            arm = arm.with_modes(pl["modes"])
        arm, _ = vary(
            arm,
            payload_mass=pl.get("payload_mass_factor", 1.0),
            payload_inertia=pl.get("payload_inertia_factor", 1.0),
        )
        return ArmModel(arm)

    def _arm(self, section: str) -> Arm:
        sec = self.data[section]
        if "preset" in sec:
            return preset(sec["preset"])
        path = Path(sec["arm"])
        if not path.is_absolute() and self.base_dir:
            path = Path(self.base_dir) / path
        try:
            return load_arm(path)
        except ConfigError as exc:  # name the scenario key that points at the arm file
            raise ConfigError(f"{self.source}: {section}.arm: {exc}") from None

    def _sensors(self, N: int) -> Sensors:
        """The plant preset's sensors; for an arm file Quanser's on 2 joints (the rig this scenario
        format was written for), ideal ones otherwise; with [sensors] gauge_noise, gauge_scale,
        gauge_cutoff_hz, gauge_damping, discretisation, gauge_rate and gauge_bias_removal."""
        pl = self.data["plant"]
        if "preset" in pl:
            sensors = preset_sensors(pl["preset"])
        else:
            sensors = quanser_sensors() if N == 2 else Sensors((0.0,) * N, (0.0,) * N)
        for key in ("gauge_noise", "gauge_scale", "gauge_cutoff_hz"):  # one per joint
            if key in self.data.get("sensors", {}):
                per_joint: dict[str, Any] = {key: tuple(float(v) for v in self._joint("sensors", key, N))}
                sensors = replace(sensors, **per_joint)
        if "gauge_damping" in self.data.get("sensors", {}):
            zeta = float(self.data["sensors"]["gauge_damping"])
            sensors = replace(sensors, gauge_damping=zeta if zeta > 0 else None)  # 0: first order
        for key in _SENSOR_VERBATIM:
            if key in self.data.get("sensors", {}):
                sensors = replace(sensors, **{key: self.data["sensors"][key]})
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
        for key, attr in DRIVE_KEYS:  # fields are checked together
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
        built = []
        for j, (dr, ch) in enumerate(zip(drives, changes)):
            try:
                built.append(replace(dr, **ch))
            except ConfigError as e:  # the drive's own line, with the joint it is about
                raise ConfigError(f"[drives] joint {j + 1}: {e}") from None
        drives = tuple(built)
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


#: the [drives] keys of a scenario with the :class:`~flexarm.hardware.Drive` field each sets
DRIVE_KEYS: tuple[tuple[str, str], ...] = (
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
    ("elastic_fraction", "elastic_fraction"),
    ("drive_stiffness", "drive_stiffness"),
    ("drive_damping", "drive_damping"),
    ("rotor_inertia", "rotor_inertia"),
)


#: The Sensors fields a scenario's [sensors] section sets (its keys are the fields' names).
_SENSOR_KEYS = tuple(SCHEMA["sensors"])
#: Those taken as they are (not one per joint): the choices and the bias removal.
_SENSOR_VERBATIM = (*Sensors.CHOICES, "gauge_bias_removal")


def hardware_sections(drives: tuple[Drive, ...], sensors: Sensors) -> str:
    """The ``[plant]`` current limit, ``[drives]`` and ``[sensors]`` keys that give a scenario whose
    ``[plant] arm`` is a 2-joint arm file these ``drives`` and ``sensors`` (TOML text, one key per
    value that differs from Quanser's nominal hardware, which such a scenario starts from; "" when
    none differs).

    ``flexarm params`` prints them beside an identified preset's arm, whose fitted friction, torque
    scales and gauge elements an arm file does not carry.

    Raises
    ------
    ConfigError
        Not 2 drives, or a value that differs from Quanser's but has no scenario key (the encoder
        quanta or velocity filter, a tanh Coulomb velocity): refused rather than
        dropped.
    """
    base_d, base_s = quanser_drives(), quanser_sensors()
    n = len(drives)
    if n != len(base_d):
        raise ConfigError(f"hardware_sections: {n} drives; the scenario format starts from {len(base_d)}")
    fields = [("friction_law", "friction_law"), *DRIVE_KEYS]
    keyed = [{"current_limit": d.current_limit, **{a: getattr(d, a) for _, a in fields}} for d in drives]
    # refused, not dropped: anything these keys do not rebuild
    lost = [
        f"drive {j + 1} {f.name}"
        for j, (d, b, k) in enumerate(zip(drives, base_d, keyed))
        for f in dataclasses.fields(d)
        if f.name not in k and getattr(d, f.name) != getattr(b, f.name)
    ] + [
        f"sensors.{f.name}"
        for f in dataclasses.fields(sensors)
        if f.name not in _SENSOR_KEYS and not _same_sensor_field(sensors, base_s, f.name, n)
    ]
    if lost:
        raise ConfigError(
            f"hardware_sections: {', '.join(lost)} differ from Quanser's, and no scenario key sets them "
            f"(allowed: current_limit_a, friction_law, the [drives] keys, {', '.join(_SENSOR_KEYS)})"
        )
    plant = []
    if any(d.current_limit != b.current_limit for d, b in zip(drives, base_d)):
        plant.append(f"current_limit_a = {toml_value([d.current_limit for d in drives])}")
    lines = [
        f"{key} = {toml_value([getattr(d, attr) for d in drives])}"
        for key, attr in fields
        if any(getattr(d, attr) != getattr(b, attr) for d, b in zip(drives, base_d))
    ]
    sens = []
    if not _same_sensor_field(sensors, base_s, "gauge_noise", n):
        sens.append(f"gauge_noise = {toml_value([float(x) for x in sensors.gauge_noise])}")
    if not _same_sensor_field(sensors, base_s, "gauge_scale", n):
        sens.append(f"gauge_scale = {toml_value(sensors.gauge_scales(n).tolist())}")
    if (sensors.gauge_cutoff_hz, sensors.gauge_damping) != (base_s.gauge_cutoff_hz, base_s.gauge_damping):
        fc = [float(x) for x in sensors.gauge_cutoff_hz] or [0.0] * n
        sens.append(f"gauge_cutoff_hz = {toml_value(fc)}")
        sens.append(f"gauge_damping = {toml_value(float(sensors.gauge_damping or 0.0))}")
    for key in _SENSOR_VERBATIM:
        if getattr(sensors, key) != getattr(base_s, key):
            sens.append(f"{key} = {toml_value(getattr(sensors, key))}")
    out = []
    for head, body in (("[plant]", plant), ("[drives]", lines), ("[sensors]", sens)):
        if body:
            out += [head, *body]
    return "\n".join(out) + "\n" if out else ""


def _same_sensor_field(a: Sensors, b: Sensors, name: str, n: int) -> bool:
    """Whether field ``name`` of ``a`` and ``b`` means the same on ``n`` joints (an empty per-joint
    field as what empty means, e.g. no gauge scale as 1 on every joint)."""
    if name in Sensors.MAY_BE_EMPTY:
        return bool(a.per_joint(name, n).tolist() == b.per_joint(name, n).tolist())
    return bool(getattr(a, name) == getattr(b, name))


#: the default memory a scenario's run may hold, bytes (4 GB)
MAX_MEMORY_BYTES = RUN_MAX_MEMORY_BYTES
#: the default integration work of a scenario's run, RK4 steps of the plant over all columns (the
#: paper's scenario needs about 3e6)
MAX_RK4_STEPS = 1e9
#: the fewest samples a run may have
MIN_SAMPLES = 2


@dataclass(frozen=True)
class WorkEstimate:
    """How large a scenario's run is, estimated from the scenario before any work is done.

    Attributes
    ----------
    source : str
        The scenario.
    samples : float
        Samples per column, K + 1 = periods / reference frequency x sample rate + 1.
    columns : int
        Controller columns (the SFC and one per observer).
    substeps : int
        RK4 steps per sample (:func:`flexarm.simulate.default_substeps` of the plant).
    channels : int
        Float64 values a finished run holds per sample and column.
    transient : int
        Float64 values per sample held while one run is computed (the disturbance on the
        RK4 stage grid, the sensor noise).
    memory_bytes : float
        Peak memory of the results, bytes: 8 (columns channels + transient) samples.
    output_bytes : float
        What ``flexarm simulate`` writes (.npz, .mat and .csv per column), bytes, about
        34 per value.
    rk4_steps : float
        Integration work, samples x substeps x columns.
    observer_steps : float
        The observers' own Euler steps, samples x their ``substeps`` summed over the columns
        (an observer table without ``substeps`` counts 10, the most any kind takes by default).
    """

    source: str
    samples: float
    columns: int
    substeps: int
    channels: int
    transient: int
    memory_bytes: float
    output_bytes: float
    rk4_steps: float
    observer_steps: float = 0.0


def estimate_work(scenario: Scenario, plant: ArmModel | None = None) -> WorkEstimate:
    """The size of the run ``scenario`` describes (memory, output, RK4 steps), computed without running it.

    ``plant`` is the scenario's truth plant if already built (else it is built, which is cheap).
    """
    from .simulate import default_substeps

    d = scenario.data
    sc, ref = d["scenario"], d["reference"]
    f0 = ref["frequency_hz"][0] if isinstance(ref["frequency_hz"], list) else ref["frequency_hz"]
    samples = as_float(sc["periods"]) / as_float(f0) * as_float(sc["sample_rate_hz"]) + 1.0
    columns = 1 + len(d.get("observers", {}))
    model = plant if plant is not None else scenario._plant_model()
    N, n = model.n_links, model.n_coordinates
    # the drives' LuGre hubs and compliance set the run's steps as much as the arm's modes do
    substeps = default_substeps(model, float(sc["sample_rate_hz"]), drives=scenario._drives(N))
    observer_substeps = sum(
        as_float(spec.get("substeps", 10)) if isinstance(spec, dict) else 10.0
        for spec in d.get("observers", {}).values()
    )
    # per sample: t and the work pair (3), q and q' (2n), per joint the command, applied current,
    # motor and joint torque, reference, disturbance (6), the measurement (4), an observer's d_hat
    # and auxiliary signal (2), the friction state (1) and the rotor's angle and rate (2)
    channels = 3 + 2 * n + 15 * N
    transient = (2 * substeps + 1) * (2 * N + 1) + N
    return WorkEstimate(
        source=scenario.source,
        samples=samples,
        columns=columns,
        substeps=substeps,
        channels=channels,
        transient=transient,
        memory_bytes=8.0 * samples * (columns * channels + transient),
        output_bytes=34.0 * samples * columns * channels,
        rk4_steps=samples * substeps * columns,
        observer_steps=samples * observer_substeps,
    )


def check_work(
    est: WorkEstimate, *, max_memory: float | None = None, max_steps: float | None = None
) -> WorkEstimate:
    """``est`` if within the limits, else a one-line ConfigError with the estimate and the limit.

    ``max_memory`` is in bytes (default :data:`MAX_MEMORY_BYTES`), ``max_steps`` in RK4 steps
    (default :data:`MAX_RK4_STEPS`).
    """
    mem = MAX_MEMORY_BYTES if max_memory is None else max_memory
    steps = MAX_RK4_STEPS if max_steps is None else max_steps
    size = f"{est.samples:.3g} samples x {est.columns} columns"
    if not est.samples >= MIN_SAMPLES:
        raise ConfigError(
            f"{est.source}: periods / frequency_hz x sample_rate_hz gives {est.samples:.3g} samples; "
            f"a run needs at least {MIN_SAMPLES}"
        )
    if not est.memory_bytes <= mem:
        raise ConfigError(
            f"{est.source}: {size} x {est.channels} channels need about {_gb(est.memory_bytes)} of "
            f"memory; the limit is {_gb(mem)} (--max-memory)"
        )
    if not est.rk4_steps <= steps:
        raise ConfigError(
            f"{est.source}: {size} x {est.substeps} RK4 substeps need about {est.rk4_steps:.3g} RK4 "
            f"steps; the limit is {steps:.3g} (--max-steps)"
        )
    if not est.observer_steps <= steps:
        raise ConfigError(
            f"{est.source}: {est.samples:.3g} samples x the observers' substeps need about "
            f"{est.observer_steps:.3g} observer steps; the limit is {steps:.3g} (--max-steps)"
        )
    return est


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB"


def _option_value(v: Any, depth: int = 0) -> bool:
    """An observer option: a finite number, or a list (of lists) of them, of sane length and depth."""
    if is_number(v):
        return math.isfinite(as_float(v))
    if isinstance(v, list) and depth < 2:
        return 0 < len(v) <= MAX_JOINTS and all(_option_value(x, depth + 1) for x in v)
    return False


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
                raise ConfigError(f"{source}: {sec}.{key} = {shown(value)}: must be {allowed}")
    for sec, required in _REQUIRED.items():
        for key in required:
            if key not in data.get(sec, {}):
                raise ConfigError(f"{source}: missing {sec}.{key} ({SCHEMA[sec][key][2]})")
    for sec in ("plant", "design"):
        given = [k for k in ("preset", "arm") if k in data.get(sec, {})]
        if len(given) != 1:
            raise ConfigError(f"{source}: [{sec}] needs exactly one of preset = NAME or arm = FILE.toml")
    observers = data.get("observers", {})
    if len(observers) > MAX_OBSERVERS:
        raise ConfigError(f"{source}: {len(observers)} [observers.*] tables; at most {MAX_OBSERVERS}")
    for label, spec in observers.items():
        if not isinstance(spec, dict) or "kind" not in spec:
            raise ConfigError(
                f"{source}: [observers.{label}] needs kind = one of {', '.join(sorted(REGISTRY))}"
            )
        kind = spec["kind"]
        if not isinstance(kind, str):
            raise ConfigError(
                f"{source}: observers.{label}.kind = {shown(kind)}: must be a string, one of "
                f"{', '.join(sorted(REGISTRY))}"
            )
        if kind not in REGISTRY:
            raise unknown_choice(f"observers.{label}.kind in {source}:", kind, REGISTRY)
        for key, value in spec.items():
            if key not in ("kind", "column") and not _option_value(value):
                raise ConfigError(
                    f"{source}: observers.{label}.{key} = {shown(value)}: must be a finite "
                    f"number, or a list of up to {MAX_JOINTS} (or a list of such lists)"
                )
    columns = ["SFC"]
    for label, spec in observers.items():
        col = _column(label, spec)
        if not isinstance(col, str) or not COLUMN_RULE.fullmatch(col):
            how = (
                "" if "column" in spec else " (the default SFC+LABEL; rename the table or give column = NAME)"
            )
            raise ConfigError(
                f"{source}: observers.{label}: column {shown(col)}{how} must be a name usable as "
                f"a file name: {_COLUMN_WORDS}"
            )
        if col in columns:
            taken = ", ".join(columns)
            raise ConfigError(f"{source}: observers.{label}: column {col!r} is already taken ({taken})")
        columns.append(col)
    sha = hashlib.sha256(text.encode()).hexdigest()
    return Scenario(data=data, source=source, sha256=sha, text=text, base_dir=base_dir)


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except ValueError:  # a NUL character in the name
        return False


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
        if path.suffix != ".toml" and not _exists(path):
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
        "(paper eq. 22). `kind` picks the observer; `column` renames the column (unique, not `SFC`,",
        f"{_COLUMN_WORDS}: it names files); the other keys are the observer's options (finite numbers,",
        "or lists of them):",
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
