"""Actuators and sensors of a sampled-data rig (docs/design.md, section 3).

* :class:`Drive` (one per joint): a current amplifier (a pure delay in
  samples, a gain, a saturation at ``current_limit`` and a first-order lag)
  between the commanded current (A) and the current the motor gets, turned
  into load-shaft torque by ``ktg`` (N m/A); hub friction (three laws, below);
  optionally a compliant drive (a rotor behind a torsional spring and damper).
  Every element is off by default, which is the ideal drive of earlier
  versions, and each is a field an identification can set by name.
* :class:`Sensors`: quantised encoders on the hub angles, strain gauges
  reporting the gauge deflection angle (docs/design.md, section 2) times a
  calibration scale per link, with Gaussian noise,
  and velocities of both by a second-order filtered differentiator
  wc^2 s / (s^2 + 2 zeta wc s + wc^2), discretised by Tustin at the sample rate
  or, as Quanser's controller runs its filters (Simulink's fixed-step forward
  Euler, ode1), by s = (z - 1) fs; a gauge's rate may be the derivative of its
  low-pass, as on the Quanser rig (``gauge_rate = "lowpass"``).
* :class:`Hardware`: the drives and sensors of one rig together, as a preset
  carries them (:func:`flexarm.presets.preset_hardware`).

Hub friction has three laws (``Drive.friction_law``):

* ``"tanh"`` (the default). Coulomb friction, -F_c sgn(theta'), is
  discontinuous at rest; a fixed-step integrator stepping over the
  discontinuity chatters and the exact stick phase needs an event-driven
  solver. flexarm uses the standard smooth regularisation -F_c tanh(theta' / v)
  with a stated velocity scale v (``coulomb_velocity``, default 0.01 rad/s):
  below v the friction acts as a steep viscous term F_c / v, which models
  stiction as "very slow creep" and dissipates exactly when the hub should be
  stuck; it cannot hold a hub at rest against a torque, nor sustain stick-slip.
* ``"lugre"``: the LuGre law (Canudas de Wit et al. 1995), one bristle state z
  (rad) per joint integrated with the plant: dz/dt = v - sigma0 |v| z / g(v),
  g(v) = F_c + (F_s - F_c) exp(-(v / v_s)^2), friction torque
  F = sigma0 z + sigma1 dz/dt + sigma2 v with sigma2 = ``viscous_friction``.
  Below breakaway the hub is held by the bristle spring sigma0 (presliding,
  no dissipation but sigma1's); at constant rate F = g(v) sgn(v) + sigma2 v,
  the Stribeck curve, whose drop from F_s to F_c can sustain a stick-slip
  limit cycle. The law is passive (friction does no positive work over a
  cycle) when sigma1 |v| <= 4 g(v): F v - d/dt(sigma0 z^2 / 2) =
  (|v| / g) a^2 - sigma1 (|v| v / g) a + (sigma1 + sigma2) v^2 with
  a = sigma0 z, a quadratic form in a that is >= 0 exactly then. The bristle's
  rate sigma0 |v| / g(v) is stiff (2.5e4 1/s at 1 rad/s on the identified rig's
  hub 1), so the simulator does not put z through RK4: within each RK4 step z
  takes its exact solution for the hub rate frozen over the step
  (:func:`flexarm._simkernel._advance_bristles`), and that rate does not limit
  the step. What does is the hub on its bristle spring, the presliding
  frequency sqrt(sigma0 / J) and sigma1 / J, which
  :func:`flexarm.simulate.default_substeps` counts.
* ``"elastoplastic"``: LuGre's bristle under the elasto-plastic law of Dupont,
  Hayward, Armstrong and Altpeter (IEEE Trans. Automatic Control 47(5), 2002):
  dz/dt = v - alpha(z, v) sigma0 |v| z / g(v), alpha = 0 while the bristle
  unloads (z v < 0) or is deflected along the motion by less than the
  breakaway displacement z_ba = kb F_c / sigma0 (``elastic_fraction`` kb,
  0 <= kb < 1), alpha = 1 from z_ss = g(v) / sigma0 on (z_max, which follows
  the rate, as LuGre's steady state does), and a smooth ramp between. Below
  z_ba the hub is held by a linear spring sigma0, and a load oscillating
  within that range (below kb F_c) moves it back and forth without walking
  it, where LuGre (alpha = 1 everywhere: its bristle unloads faster than the
  hub moves) walks it a little on every cycle, the drift under vibration the
  law was built to remove. Above z_ba each reloading creeps a little (alpha
  > 0 on the ramp), but unloading stays elastic; kb = 0 has no elastic
  loading range at all (the ramp starts at z = 0). Sliding is LuGre's (the same Stribeck curve), the law
  is passive under the same condition (alpha <= 1 scales the form's first two
  terms), and z takes the same frozen-rate step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from ._checks import as_float, count, is_finite_number, is_number
from ._checks import finite_real as _pos
from .errors import ConfigError, shown, unknown_choice

#: The longest amplifier delay a drive may have, samples (its buffer is held in memory).
MAX_DELAY_SAMPLES = 10**9


def _limit(name: str, v: object, unit: str, inf_means: str) -> float:
    """A drive's ``name`` > 0 as a float, finite or exactly ``inf`` (no limit; not an integer too
    large for a float, which would be inf by accident)."""
    x = as_float(v) if is_number(v) else math.nan
    if not x > 0 or (isinstance(v, (int, np.integer)) and not math.isfinite(x)):
        raise ConfigError(f"drive.{name} = {shown(v)}: must be a number > 0 ({unit}), or inf ({inf_means})")
    return x


__all__ = [
    "QUANSER_CURRENT_LIMIT_A",
    "Drive",
    "Hardware",
    "Sensors",
    "quanser_drives",
    "quanser_hardware",
    "quanser_sensors",
]


@dataclass(frozen=True)
class Drive:
    """One joint's drive: current-commanded motor, gearbox and hub friction.

    Parameters
    ----------
    ktg : float
        Load-shaft torque per ampere, N m/A (Quanser: 0.75 Kt Kg).
    current_limit : float
        Saturation of the commanded current, A.
    viscous_friction : float
        Hub viscous friction b, N m s/rad (torque -b theta').
    coulomb_friction : float
        Hub Coulomb friction F_c, N m.
    coulomb_velocity : float
        Velocity scale v_s of the tanh regularisation, rad/s.
    current_gain : float
        Current amplifier gain g, applied current / commanded current,
        dimensionless (> 0; default 1).
    current_lag : float
        Time constant T of the amplifier's first-order lag, s (>= 0; default 0,
        no lag): di/dt = (i* - i) / T towards the target i*.
    current_delay : int
        Pure delay between commanded and applied current, whole samples
        (>= 0; default 0), on top of :func:`flexarm.simulate`'s ``delay``.
    friction_law : str
        ``"tanh"`` (default: viscous plus tanh-regularised Coulomb) or
        ``"lugre"`` (module docstring; ``viscous_friction`` is sigma2 and
        ``coulomb_friction`` F_c, which must be > 0; ``coulomb_velocity`` unused)
        or ``"elastoplastic"`` (LuGre's fields and ``elastic_fraction``).
    static_friction : float
        LuGre static (breakaway) level F_s, N m (>= ``coulomb_friction``).
    stribeck_velocity : float
        LuGre Stribeck velocity v_s, rad/s (> 0, default 0.01).
    bristle_stiffness : float
        LuGre sigma0, N m/rad (> 0 with the LuGre law).
    bristle_damping : float
        LuGre sigma1, N m s/rad (>= 0).
    elastic_fraction : float
        The elasto-plastic law's elastic fraction kb, dimensionless (0 <= kb < 1,
        default 0; only with ``friction_law="elastoplastic"``): the bristle is
        purely elastic on unloading and while its deflection along the motion
        is below the breakaway displacement z_ba = kb F_c / sigma0 (rad), i.e.
        while it holds less than kb F_c (N m).
    drive_stiffness : float
        Torsional stiffness k of the drive (gear) between rotor and hub, at the
        load side, N m/rad (> 0; default inf: a rigid drive, today's model).
    drive_damping : float
        Damper c across that spring, N m s/rad (>= 0).
    rotor_inertia : float
        The rotor's inertia at the load side, J_r = Kg^2 Jm, kg m^2 (> 0 with a
        finite ``drive_stiffness``). With a compliant drive the rotor is a
        body of its own: J_r phi'' = tau_m - k (phi - theta) - c (phi' - theta')
        and the hub gets k (phi - theta) + c (phi' - theta') instead of the
        motor torque; so J_r must then not also be counted in the arm's
        :class:`~flexarm.params.Hub` (``inertia`` or ``rotor_inertia``; a
        hub with ``rotor_inertia`` > 0 behind a compliant drive is refused by
        :func:`flexarm.simulate`, and the Quanser presets have one). The
        rotor starts at the hub's angle and rate; the encoder stays on the hub,
        friction acts on the hub's rate, and the rotor's gyroscopic coupling to
        a moving housing is neglected (as for ``Hub.rotor_inertia``).

    Notes
    -----
    The amplifier (:func:`flexarm._simkernel.amplifier`): the command u of
    ``current_delay`` samples ago (0 A before the first), times ``current_gain``,
    saturated at ``current_limit``, is the target i* held over the sample; the
    applied current follows it through the lag, exactly
    i(t_k + t) = i* + (i(t_k) - i*) exp(-t / T) (continuous across samples).
    The defaults give today's ideal drive: the applied current is the saturated
    command. An identification sets these fields by name
    (``dataclasses.replace(drive, current_gain=0.94, current_delay=1)``).
    """

    ktg: float
    current_limit: float = math.inf
    viscous_friction: float = 0.0
    coulomb_friction: float = 0.0
    coulomb_velocity: float = 0.01
    current_gain: float = 1.0
    current_lag: float = 0.0
    current_delay: int = 0
    friction_law: str = "tanh"
    static_friction: float = 0.0
    stribeck_velocity: float = 0.01
    bristle_stiffness: float = 0.0
    bristle_damping: float = 0.0
    elastic_fraction: float = 0.0
    drive_stiffness: float = math.inf
    drive_damping: float = 0.0
    rotor_inertia: float = 0.0

    #: The friction laws.
    FRICTION_LAWS = ("tanh", "lugre", "elastoplastic")
    #: The laws with a bristle state (LuGre's fields apply to them).
    BRISTLE_LAWS = ("lugre", "elastoplastic")

    def __post_init__(self) -> None:
        _pos("drive", "ktg", self.ktg)
        object.__setattr__(
            self, "current_limit", _limit("current_limit", self.current_limit, "A", "no saturation")
        )
        _pos("drive", "viscous_friction", self.viscous_friction, allow_zero=True)
        _pos("drive", "coulomb_friction", self.coulomb_friction, allow_zero=True)
        _pos("drive", "coulomb_velocity", self.coulomb_velocity)
        _pos("drive", "current_gain", self.current_gain)
        _pos("drive", "current_lag", self.current_lag, allow_zero=True)
        d = self.current_delay
        object.__setattr__(
            self,
            "current_delay",
            count("drive.current_delay", d, least=0, most=MAX_DELAY_SAMPLES, unit="samples"),
        )
        if self.friction_law not in self.FRICTION_LAWS:
            raise unknown_choice("drive.friction_law", self.friction_law, self.FRICTION_LAWS)
        _pos("drive", "static_friction", self.static_friction, allow_zero=True)
        _pos("drive", "stribeck_velocity", self.stribeck_velocity)
        _pos("drive", "bristle_stiffness", self.bristle_stiffness, allow_zero=True)
        _pos("drive", "bristle_damping", self.bristle_damping, allow_zero=True)
        kb = self.elastic_fraction
        _pos("drive", "elastic_fraction", kb, allow_zero=True)
        if kb >= 1.0:
            raise ConfigError(
                f"drive.elastic_fraction = {kb!r}: must be >= 0 and < 1 (z_ba = kb F_c / sigma0)"
            )
        if kb > 0.0 and self.friction_law != "elastoplastic":
            raise ConfigError(
                f"drive.elastic_fraction = {kb!r}: only the 'elastoplastic' friction law has one, "
                f"not {self.friction_law!r}"
            )
        k = _limit("drive_stiffness", self.drive_stiffness, "N m/rad", "a rigid drive")
        object.__setattr__(self, "drive_stiffness", k)
        _pos("drive", "drive_damping", self.drive_damping, allow_zero=True)
        _pos("drive", "rotor_inertia", self.rotor_inertia, allow_zero=True)
        if self.compliant and self.rotor_inertia <= 0:
            raise ConfigError(
                f"drive.rotor_inertia = {self.rotor_inertia!r}: must be > 0 (kg m^2, Kg^2 Jm) "
                f"with a finite drive_stiffness ({k!r} N m/rad)"
            )
        if self.has_bristles:
            law = self.friction_law
            if self.coulomb_friction <= 0:
                raise ConfigError(
                    f"drive.coulomb_friction = {self.coulomb_friction!r}: must be > 0 (N m) "
                    f"with friction_law {law!r}"
                )
            if self.static_friction < self.coulomb_friction:
                raise ConfigError(
                    f"drive.static_friction = {self.static_friction!r}: must be >= coulomb_friction "
                    f"= {self.coulomb_friction!r} (N m) with friction_law {law!r}"
                )
            if self.bristle_stiffness <= 0:
                raise ConfigError(
                    f"drive.bristle_stiffness = {self.bristle_stiffness!r}: must be > 0 (N m/rad) "
                    f"with friction_law {law!r}"
                )

    @property
    def has_bristles(self) -> bool:
        """True if the hub friction has a bristle state (LuGre or elasto-plastic, :data:`BRISTLE_LAWS`)."""
        return self.friction_law in self.BRISTLE_LAWS

    @property
    def compliant(self) -> bool:
        """True if the drive has a rotor behind a finite spring (``drive_stiffness`` < inf)."""
        return math.isfinite(self.drive_stiffness)


@dataclass(frozen=True)
class Sensors:
    """The rig's measurements, one entry per joint in each tuple.

    Parameters
    ----------
    encoder_resolution : tuple of float
        Hub-angle quantum at the load shaft, rad/count (0 = unquantised).
    gauge_noise : tuple of float
        Standard deviation of the strain gauges' deflection-angle noise, rad.
    velocity_cutoff_hz : float
        Cut-off of the filtered differentiator, Hz.
    velocity_damping : float
        Its damping ratio.
    discretisation : {"tustin", "euler"}
        How the continuous filters (the differentiator and the gauge
        low-passes) become discrete at the sample rate fs: ``"tustin"`` (the
        default), s = 2 fs (z - 1) / (z + 1) without pre-warping; ``"euler"``,
        forward Euler, s = fs (z - 1): a continuous transfer function in a
        Simulink model run by the fixed-step ode1 solver, as Quanser's
        controller is (its recorded commands are reproduced to 1e-8 A with
        it, docs/design.md, "Quanser's controller chain"). Under Euler a
        second-order low-pass has no direct path: an input reaches its output
        two samples later. Euler is stable only for a cut-off well below fs
        (refused in one line where it is not).
    gauge_rate : {"differentiator", "lowpass"}
        Where each gauge channel's rate comes from: ``"differentiator"`` (the
        default), the filtered differentiator above on the channel as read;
        ``"lowpass"``, the derivative of the channel's low-pass, wc^2 s /
        (s^2 + 2 zeta wc s + wc^2) (wc s / (s + wc) for a first-order one) on
        the channel before it, as Quanser's controller computes the deflection
        rate (the rate is then exactly the time derivative of the filtered
        deflection). A gauge without a low-pass keeps the differentiator.
    gauge_scale : tuple of float
        Calibration scale of each strain gauge, dimensionless (> 0; empty, the
        default, means 1 on every joint):
        the gauge channel reads ``gauge_scale[i]`` times link i's gauge
        deflection angle, before the noise is added. The rig's gauge
        calibrations are estimated, so this is a sensor parameter an
        identification may fit (``dataclasses.replace(sensors, gauge_scale=...)``);
        the controller sees the scaled channel, as on the rig.
    gauge_cutoff_hz : tuple of float
        Cut-off of a low-pass filter on each gauge channel, Hz (empty, the
        default, or 0: no filter). A strain-gauge bridge amplifier filters its
        output; the controller and the record see the filtered channel (the
        rig records' controllers are reproduced from the recorded, i.e. already
        filtered, gauge angles). First order, 1 / (s / wc + 1), unless
        ``gauge_damping`` is given; Tustin at the sample rate, as the velocity
        filter, started at rest on the first sample.
    gauge_damping : float or None
        None (default): the gauge filters are first order; a number zeta > 0:
        second order, wc^2 / (s^2 + 2 zeta wc s + wc^2).
    gauge_zero_until_s : tuple of float
        Time before which each gauge channel reads exactly 0, s (>= 0; empty,
        the default, or 0: live from the first sample). A rig whose software
        removes the gauges' bias at start-up outputs 0 while it estimates it
        (Quanser's 2011 PSF record: gauge 1 for 1.004 s, gauge 2 for 0.204 s);
        the controller and the record see the zeros, the low-pass behind them
        runs on, and the filtered differentiator of the channel sees the step
        from 0 at the first live sample (a spike in the deflection rate, as on
        the rig). A replay sets it from the record
        (:meth:`flexarm.rig.RigRecord.gauge_zero_until_s`).
    gauge_bias_removal : bool
        False (default): as above, the channel reads 0 before
        ``gauge_zero_until_s`` while its filters run on the deflection. True:
        the zeros are a bias-removal window at the filters' input, as QUARC's
        Bias Removal block in Quanser's controller: before
        ``gauge_zero_until_s`` the channel's filters get 0 while the software
        averages the channel, from then on they get the channel less that
        average (the reading is what the filters give: under Euler a
        second-order low-pass reads exactly 0 for two samples more). Where
        the arm moves during the window the average is not 0, and the channel
        reads the deflection less it for the rest of the run. The gauge noise
        then enters before the filters, as an ADC's does.
    gauge_offset : tuple of float
        Subtracted from each gauge channel (after its scale, before its
        filters), rad (empty, the default: 0): a bias removed before the
        simulated span, as when a replay starts after the record's
        bias-removal window (:func:`flexarm.validate.replay` sets it).
    """

    encoder_resolution: tuple[float, ...] = field(default=(0.0, 0.0))
    gauge_noise: tuple[float, ...] = field(default=(0.0, 0.0))
    velocity_cutoff_hz: float = 40.0
    velocity_damping: float = 0.9
    gauge_scale: tuple[float, ...] = field(default=())
    gauge_cutoff_hz: tuple[float, ...] = field(default=())
    gauge_damping: float | None = None
    gauge_zero_until_s: tuple[float, ...] = field(default=())
    discretisation: str = "tustin"
    gauge_rate: str = "differentiator"
    gauge_bias_removal: bool = False
    gauge_offset: tuple[float, ...] = field(default=())

    #: The allowed values of the choice fields.
    CHOICES = {"discretisation": ("tustin", "euler"), "gauge_rate": ("differentiator", "lowpass")}

    #: The per-joint fields (one entry per joint each; ``gauge_scale``, ``gauge_cutoff_hz`` and
    #: ``gauge_zero_until_s`` may also be empty).
    PER_JOINT = (
        "encoder_resolution",
        "gauge_noise",
        "gauge_scale",
        "gauge_cutoff_hz",
        "gauge_zero_until_s",
        "gauge_offset",
    )
    #: The per-joint fields that may be left empty, with what empty means: (the value on every
    #: joint, in words).
    EMPTY_MEANS = {
        "gauge_scale": (1.0, "1"),
        "gauge_cutoff_hz": (0.0, "no filter"),
        "gauge_zero_until_s": (0.0, "live from the start"),
        "gauge_offset": (0.0, "0"),
    }
    MAY_BE_EMPTY = tuple(EMPTY_MEANS)

    def __post_init__(self) -> None:
        for name in self.PER_JOINT:
            v = getattr(self, name)
            if isinstance(v, (str, bytes)) or not hasattr(v, "__len__"):
                raise ConfigError(f"sensors.{name} = {v!r}: give a sequence of numbers, one per joint")
            object.__setattr__(self, name, tuple(v))
        for name in ("encoder_resolution", "gauge_noise", "gauge_cutoff_hz", "gauge_zero_until_s"):
            for i, v in enumerate(getattr(self, name)):
                _pos("sensors", f"{name}[{i}]", v, allow_zero=True)
        for i, v in enumerate(self.gauge_scale):
            _pos("sensors", f"gauge_scale[{i}]", v)
        for i, v in enumerate(self.gauge_offset):
            if not is_finite_number(v):
                raise ConfigError(f"sensors.gauge_offset[{i}] = {v!r}: must be a finite number (rad)")
        if not isinstance(self.gauge_bias_removal, bool):
            raise ConfigError(
                f"sensors.gauge_bias_removal = {self.gauge_bias_removal!r}: must be true or false"
            )
        if self.gauge_damping is not None:
            _pos("sensors", "gauge_damping", self.gauge_damping)
        _pos("sensors", "velocity_cutoff_hz", self.velocity_cutoff_hz)
        _pos("sensors", "velocity_damping", self.velocity_damping)
        for name, allowed in self.CHOICES.items():
            v = getattr(self, name)
            if not (isinstance(v, str) and v in allowed):
                raise unknown_choice(f"sensors.{name}", v, allowed)

    @classmethod
    def ideal(cls, n_joints: int, velocity_cutoff_hz: float = 40.0, velocity_damping: float = 0.9) -> Sensors:
        """Unquantised encoders, noise-free unit-scale unfiltered gauges on ``n_joints`` joints (the
        velocity filter as given)."""
        count("Sensors.ideal: n_joints", n_joints)
        return cls(
            (0.0,) * n_joints,
            (0.0,) * n_joints,
            velocity_cutoff_hz=velocity_cutoff_hz,
            velocity_damping=velocity_damping,
        )

    def per_joint(self, name: str, n_joints: int) -> NDArray[np.float64]:
        """Field ``name`` (one of :attr:`MAY_BE_EMPTY`) as an (n_joints,) array, what empty means
        (:attr:`EMPTY_MEANS`) on every joint when it is empty; a length other than ``n_joints`` is
        refused in one line."""
        v = getattr(self, name)
        default, means = self.EMPTY_MEANS[name]
        if not v:
            return np.full(n_joints, default)
        if len(v) != n_joints:
            raise ConfigError(
                f"sensors.{name} = {v!r}: {len(v)} entries for {n_joints} joints (give one per joint, "
                f"or none for {means})"
            )
        return np.array(v, dtype=float)

    @property
    def has_gauge_lowpass(self) -> bool:
        """True if any gauge reads through a low-pass (a :attr:`gauge_cutoff_hz` entry > 0)."""
        return any(f > 0 for f in self.gauge_cutoff_hz)

    def gauge_scales(self, n_joints: int) -> NDArray[np.float64]:
        """``gauge_scale`` as an (n_joints,) array, dimensionless (ones when it is empty)."""
        return self.per_joint("gauge_scale", n_joints)

    def gauge_live_samples(self, n_joints: int, sample_rate: float) -> NDArray[np.int64]:
        """The first sample at which each gauge channel reads (:attr:`gauge_zero_until_s` at
        ``sample_rate`` Hz; samples k with k / sample_rate < t read 0), an (n_joints,) array."""
        t0 = self.per_joint("gauge_zero_until_s", n_joints)
        # 1e-9 of a sample: t = k / sample_rate in floating point is sample k; capped below int64's end
        return np.minimum(np.ceil(t0 * sample_rate - 1e-9), 2.0**62).astype(np.int64)

    #: A rig's gauge elements, which a preset carries and a replay takes from it (calibration
    #: scale and low-pass, and the chain they run in: discretisation, rate path, bias removal).
    GAUGE_ELEMENTS = (
        "gauge_scale",
        "gauge_cutoff_hz",
        "gauge_damping",
        "discretisation",
        "gauge_rate",
        "gauge_bias_removal",
    )

    def with_gauges_of(self, other: Sensors) -> Sensors:
        """These sensors with ``other``'s gauge elements (:attr:`GAUGE_ELEMENTS`): a record's
        encoders and velocity filter with an identified rig's gauge calibration, low-pass and
        chain; ``other``'s :attr:`discretisation` wins, for the velocity filter too (a rig's
        controller runs all its filters one way)."""
        return replace(self, **{k: getattr(other, k) for k in self.GAUGE_ELEMENTS})

    def gauge_filter(
        self, n_joints: int, sample_rate: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Discrete (b, a) of each gauge's low-pass (:attr:`discretisation` at ``sample_rate`` Hz),
        each (n_joints, 3), a[:, 0] = 1; a joint without a filter gets b = a = (1, 0, 0).

        Under Tustin any cut-off is allowed: it maps a cut-off at or above the Nyquist frequency
        to a stable filter that tends to no filter as the cut-off grows. Under Euler a cut-off
        whose discrete filter would be unstable is refused in one line.
        """
        return self._gauge_filters(n_joints, sample_rate, derivative=False)

    def gauge_filter_delay(self, n_joints: int, sample_rate: float) -> NDArray[np.int64]:
        """Samples before an input reaches each gauge's reading through its low-pass (the leading
        zeros of its numerator: under Euler 2 for a second-order low-pass and 1 for a first-order
        one; 0 under Tustin or without one), an (n_joints,) array."""
        b, _ = self.gauge_filter(n_joints, sample_rate)
        return np.array([int(np.argmax(row != 0)) for row in b], dtype=np.int64)

    def gauge_rate_filter(
        self, n_joints: int, sample_rate: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """(b, a, from_lowpass) of each gauge channel's rate: where ``from_lowpass[i]``
        (:attr:`gauge_rate` ``"lowpass"`` and a low-pass on joint i), the discrete derivative of
        the low-pass (b, a each (n_joints, 3), a[:, 0] = 1), applied to the channel before the
        low-pass; elsewhere the rows are the differentiator's (:meth:`velocity_filter`), applied
        to the channel as read."""
        vb, va = self.velocity_filter(sample_rate)
        on = (self.per_joint("gauge_cutoff_hz", n_joints) > 0) & (self.gauge_rate == "lowpass")
        if not on.any():  # every channel's rate from the differentiator: no derivative to build
            return np.tile(vb, (n_joints, 1)), np.tile(va, (n_joints, 1)), on
        db, da = self._gauge_filters(n_joints, sample_rate, derivative=True)
        b = np.where(on[:, None], db, vb[None, :])
        a = np.where(on[:, None], da, va[None, :])
        return b, a, on

    def _gauge_filters(
        self, n_joints: int, sample_rate: float, *, derivative: bool
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The gauge low-passes' (b, a), or with ``derivative`` their derivatives' (s times the
        low-pass); a joint without a low-pass gets (1, 0, 0) / (1, 0, 0)."""
        fc = self.per_joint("gauge_cutoff_hz", n_joints)
        b = np.zeros((n_joints, 3))
        a = np.zeros((n_joints, 3))
        for i, f in enumerate(fc):
            if f == 0:
                b[i, 0] = a[i, 0] = 1.0
                continue
            wc = 2 * np.pi * f
            if self.gauge_damping is None:  # wc / (s + wc), or wc s / (s + wc)
                num, den = ([wc, 0.0] if derivative else [wc]), [1.0, wc]
            else:  # wc^2 / (s^2 + 2 zeta wc s + wc^2), or wc^2 s / (...)
                num = [wc * wc, 0.0] if derivative else [wc * wc]
                den = [1.0, 2 * self.gauge_damping * wc, wc * wc]
            if self.discretisation == "tustin" and not derivative:
                b[i], a[i] = _tustin_low_pass(wc, self.gauge_damping, sample_rate)
            else:
                b[i], a[i] = discretise(num, den, sample_rate, self.discretisation)
            _stable_or_refuse(a[i], "gauge_cutoff_hz", f, sample_rate, self.discretisation)
        return b, a

    def velocity_filter(self, sample_rate: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Discrete (b, a) of the filtered differentiator (:attr:`discretisation` at
        ``sample_rate`` Hz), each (3,), a[0] = 1.

        Tustin is plain, without pre-warping; Euler is Simulink's ode1, as Quanser's controller
        runs it (the rig records' commands are reproduced with it to 1e-8 A).
        """
        if self.velocity_cutoff_hz >= sample_rate / 2:
            raise ConfigError(
                f"sensors.velocity_cutoff_hz = {self.velocity_cutoff_hz}: must be below the "
                f"Nyquist frequency {sample_rate / 2} Hz"
            )
        wc = 2 * np.pi * self.velocity_cutoff_hz
        if self.discretisation == "tustin":  # s = k (z - 1)/(z + 1), k = 2 fs, in wc^2 s / (...)
            k = 2.0 * sample_rate
            a0, a = _tustin_second_order(wc, self.velocity_damping, k)
            b = np.array([wc * wc * k, 0.0, -wc * wc * k]) / a0
        else:
            b, a = discretise(
                [wc * wc, 0.0],
                [1.0, 2 * self.velocity_damping * wc, wc * wc],
                sample_rate,
                self.discretisation,
            )
        _stable_or_refuse(a, "velocity_cutoff_hz", self.velocity_cutoff_hz, sample_rate, self.discretisation)
        return b, a


def discretise(
    num: Sequence[float], den: Sequence[float], sample_rate: float, method: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A continuous transfer function num(s) / den(s) (coefficients highest power first, at most
    second order, proper) as discrete (b, a) in powers of 1/z, each (3,), a[0] = 1.

    ``method`` ``"tustin"``: s = 2 fs (z - 1) / (z + 1); ``"euler"``: s = fs (z - 1) (forward
    Euler: the state-space x' = A x + B u stepped as x_{k+1} = x_k + (A x_k + B u_k) / fs, output
    from the state before the step, which is what Simulink's ode1 does with a TransferFcn block).
    """
    order = len(den) - 1
    num_p = np.polynomial.Polynomial(np.asarray(num, dtype=float)[::-1])
    den_p = np.polynomial.Polynomial(np.asarray(den, dtype=float)[::-1])
    if method == "tustin":  # s = k (z - 1)/(z + 1), times (z + 1)^order
        k = 2.0 * sample_rate
        s_num, s_den = np.polynomial.Polynomial([-k, k]), np.polynomial.Polynomial([1.0, 1.0])
    elif method == "euler":  # s = fs (z - 1)
        s_num, s_den = np.polynomial.Polynomial([-sample_rate, sample_rate]), np.polynomial.Polynomial([1.0])
    else:
        raise unknown_choice("discretisation", method, Sensors.CHOICES["discretisation"])

    def in_z(p: np.polynomial.Polynomial) -> NDArray[np.float64]:
        c = p.coef
        out = np.polynomial.Polynomial([0.0])
        for j, cj in enumerate(c):
            out = out + cj * s_num**j * s_den ** (order - j)
        z = np.zeros(order + 1)
        z[: out.coef.size] = out.coef
        return z[::-1]  # highest power of z first: z^order ... z^0, i.e. 1/z^0 ... 1/z^order

    bz, az = in_z(num_p), in_z(den_p)
    b, a = np.zeros(3), np.zeros(3)
    b[: order + 1], a[: order + 1] = bz / az[0], az / az[0]
    return b, a


def _tustin_second_order(wc: float, zeta: float, k: float) -> tuple[float, NDArray[np.float64]]:
    """Tustin's s = k (z - 1) / (z + 1) in the denominator s^2 + 2 zeta wc s + wc^2 (wc rad/s,
    k = 2 fs 1/s): its z^2 coefficient a0 and the denominator normalised to a0 (a[0] = 1).
    (:func:`discretise` gives the same to rounding; these closed forms keep earlier runs' digits.)"""
    a0 = k * k + 2 * zeta * wc * k + wc * wc
    return a0, np.array([a0, 2 * (wc * wc - k * k), k * k - 2 * zeta * wc * k + wc * wc]) / a0


def _tustin_low_pass(
    wc: float, zeta: float | None, sample_rate: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Tustin's (b, a) of wc / (s + wc) (``zeta`` None) or wc^2 / (s^2 + 2 zeta wc s + wc^2)."""
    k = 2.0 * sample_rate
    b, a = np.zeros(3), np.zeros(3)
    if zeta is None:
        b[:2] = wc / (k + wc)
        a[:2] = 1.0, (wc - k) / (k + wc)
    else:
        a0, a = _tustin_second_order(wc, zeta, k)
        b = np.array([1.0, 2.0, 1.0]) * wc * wc / a0
    return b, a


def _stable_or_refuse(
    a: NDArray[np.float64], name: str, value: float, sample_rate: float, method: str
) -> None:
    """Refuse, in one line, a discrete filter whose poles (roots of a) are not inside the unit circle."""
    poles = np.roots(np.trim_zeros(a, "b"))
    if poles.size and np.max(np.abs(poles)) >= 1.0:
        raise ConfigError(
            f"sensors.{name} = {value}: its {method} filter at {sample_rate} Hz is unstable "
            f"(pole radius {np.max(np.abs(poles)):.3g}); lower the cut-off or use discretisation = 'tustin'"
        )


@dataclass(frozen=True)
class Hardware:
    """A rig's drives (one per joint) and sensors, as a preset carries them.

    Parameters
    ----------
    drives : tuple of Drive
    sensors : Sensors
    """

    drives: tuple[Drive, ...]
    sensors: Sensors

    def __post_init__(self) -> None:
        object.__setattr__(self, "drives", tuple(self.drives))
        if not all(isinstance(d, Drive) for d in self.drives):
            raise ConfigError("Hardware.drives: give Drive objects, one per joint")
        if not isinstance(self.sensors, Sensors):
            raise ConfigError(f"Hardware.sensors: a Sensors object, not {type(self.sensors).__name__}")
        for name in Sensors.PER_JOINT:
            if name in Sensors.MAY_BE_EMPTY and not getattr(self.sensors, name):
                continue
            if len(getattr(self.sensors, name)) != len(self.drives):
                raise ConfigError(
                    f"Hardware.sensors.{name}: {len(getattr(self.sensors, name))} entries for "
                    f"{len(self.drives)} drives"
                )


#: The saturation of Quanser's position controller (q_2dsfl_pos_cntrl) on each stage's current
#: command, A (its Saturation blocks: 0.94 A on stage 1, 1.2 A on stage 2; docs/design.md, section 1).
QUANSER_CURRENT_LIMIT_A = (0.94, 1.2)


def quanser_drives() -> tuple[Drive, Drive]:
    """The Quanser 2DSFL drives (docs/design.md, section 1): Ktg 8.925 and 0.87 N m/A, current limits
    0.94 and 1.2 A (:data:`QUANSER_CURRENT_LIMIT_A`, the saturations of Quanser's controller).

    Friction is not known from the rig's documentation: 0 here, identified
    from rig data in the validation.
    """
    lim1, lim2 = QUANSER_CURRENT_LIMIT_A
    return (Drive(ktg=8.925, current_limit=lim1), Drive(ktg=0.87, current_limit=lim2))


def quanser_sensors() -> Sensors:
    """The Quanser 2DSFL sensors.

    Encoders: 4096 counts/rev at the motor through gear ratios 100 and 50,
    i.e. 2 pi / (4096 Kg) = 1.534e-5 and 3.068e-5 rad at the load. Gauge
    noise: 6e-7 and 8e-7 rad, the standard deviation of the second
    differences of the recorded gauge channels in ``rig-data`` divided by
    sqrt(6) (white-noise estimate). Velocities: 40 Hz, zeta 0.9.
    """
    return Sensors(
        encoder_resolution=(2 * np.pi / (4096 * 100), 2 * np.pi / (4096 * 50)),
        gauge_noise=(6e-7, 8e-7),
        velocity_cutoff_hz=40.0,
        velocity_damping=0.9,
    )


def quanser_hardware() -> Hardware:
    """The Quanser 2DSFL drives and sensors together."""
    return Hardware(quanser_drives(), quanser_sensors())
