"""The sampled-data closed-loop simulator (docs/design.md, section 3): the entry point.

:func:`simulate` runs a truth plant (an :class:`~flexarm.model.ArmModel`, any
number of modes) under a digital controller at a fixed sample rate: the
controller's output is held (zero-order hold) and the plant is integrated
between samples by fixed-step RK4 with sub-steps chosen from its fastest
mode. Currents are saturated and turned into torque by the drives; hub
friction and external disturbance torques act on the joints; the controller
sees quantised encoders, noisy strain gauges and filtered velocities.

The work is split three ways: this module checks the options and prepares
the inputs; :mod:`flexarm._loops` picks the loop (compiled or Python);
:mod:`flexarm.results` holds the labelled result. The simulator has no
rig's defaults: drives are required and sensors default to ideal ones; a
preset's hardware is passed explicitly (:func:`flexarm.presets.preset_hardware`).

Examples
--------
>>> from flexarm import ArmModel, preset, simulate
>>> from flexarm.control import lqr
>>> from flexarm.presets import preset_hardware
>>> from flexarm.signals import Sinusoid
>>> plant = ArmModel(preset("quanser-2dsfl"))
>>> hw = preset_hardware("quanser-2dsfl")
>>> ctrl, info = lqr(ArmModel(preset("quanser-2dsfl").with_modes(1)), hw.drives)
>>> res = simulate(plant, controller=ctrl, drives=hw.drives, sensors=hw.sensors, duration=1.0,
...                reference=[Sinusoid(0.35, 0.1), Sinusoid(0.35, 0.1)])
>>> res.success, res.q.shape, res["theta2"].shape
(True, (501, 6), (501,))
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _loops, _simkernel
from ._checks import count, is_number, observer_for, real_array
from ._checks import positive as _positive
from ._checks import vector as _vec
from .control import Controller
from .errors import ConfigError, SimulationError, shown, unknown_choice
from .hardware import Drive, Sensors
from .measurement import MeasurementLayout
from .model import ArmModel
from .params import Arm
from .results import SimulationResult, friction_parameters, joint_torque

__all__ = [
    "RUN_MAX_MEMORY_BYTES",
    "DivergenceError",
    "SimulationResult",
    "default_substeps",
    "run_bytes",
    "simulate",
    "simulate_batch",
]

FloatArray = NDArray[np.float64]
F = TypeVar("F", bound=Callable[..., Any])


class DivergenceError(SimulationError):
    """The simulated state left the physically meaningful range (or became non-finite)."""

    def __init__(self, message: str, time: float, state: FloatArray) -> None:
        super().__init__(message)
        self.time = time
        self.state = state


def _named_options(fn: F) -> F:
    """Answer an unknown keyword of ``fn`` with a one-line ConfigError naming the nearest option."""
    sig = inspect.signature(fn)
    names = [p.name for p in sig.parameters.values() if p.kind is inspect.Parameter.KEYWORD_ONLY]

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        for key in kwargs:
            if key not in sig.parameters:
                raise unknown_choice(f"option of {fn.__name__}():", key, names)
        return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


# ------------------------------------------------------------------ inputs
_SIGNAL_KINDS = (
    "None, a sequence of one signal per joint (callables of t), a callable t -> (len(t), N), "
    "or an array (K+1, N) at the samples"
)


def _signal_on(name: str, spec: Any, t: FloatArray, N: int) -> FloatArray:
    """Evaluate a reference/disturbance spec on times t -> (len(t), N)."""
    if spec is None:
        return np.zeros((t.size, N))
    if callable(spec):
        v = _evaluated(name, spec, t)
        v = v.reshape(t.size, -1) if v.size == t.size * N else v
    elif isinstance(spec, (list, tuple)) and all(callable(s) or s is None for s in spec):
        if len(spec) != N:
            raise ConfigError(f"{name}: {len(spec)} signals for {N} joints; give one per joint")
        v = np.column_stack(
            [np.zeros(t.size) if s is None else _evaluated(f"{name}[{i}]", s, t) for i, s in enumerate(spec)]
        )
    else:
        raise ConfigError(f"{name}: must be {_SIGNAL_KINDS}; got {type(spec).__name__}")
    if v.shape != (t.size, N):
        raise ConfigError(f"{name}: evaluates to shape {v.shape}, expected ({t.size}, {N})")
    if not np.all(np.isfinite(v)):
        raise ConfigError(f"{name}: has non-finite values")
    return v


def _evaluated(name: str, signal: Callable[[FloatArray], Any], t: FloatArray) -> FloatArray:
    """``signal(t)`` as real floats, or a one-line ConfigError naming the signal."""
    try:
        out = signal(t)
        if np.iscomplexobj(out):
            raise TypeError("complex values")
        return np.asarray(out, dtype=float)
    except ConfigError:
        raise
    except Exception as exc:  # a user's callable: whatever it raises, say which signal
        first = str(exc).splitlines()[0] if str(exc) else ""
        raise ConfigError(
            f"{name}: calling it on the time grid (s) gave {type(exc).__name__}: {first}; "
            "it must return real numbers, one per time"
        ) from exc  # the user's own traceback stays below


def _sample_array(name: str, spec: Any, t: FloatArray, N: int) -> FloatArray:
    if isinstance(spec, np.ndarray):
        if real_array(spec) is None:
            raise ConfigError(f"{name}: array of dtype {spec.dtype}; give real numbers (rad, N m)")
        if spec.shape != (t.size, N):
            raise ConfigError(
                f"{name}: array of shape {spec.shape}, expected ({t.size}, {N}) "
                f"(one row per sample, K+1 = {t.size})"
            )
        if not np.all(np.isfinite(spec)):
            raise ConfigError(f"{name}: has non-finite values")
        return np.ascontiguousarray(spec, dtype=float)
    return _signal_on(name, spec, t, N)


#: The largest h sqrt(sigma0 / J) of a LuGre hub's presliding oscillation :func:`default_substeps`
#: allows. Where a hub sticks, the step decides where. Replays of the 2011 rig (first 5 s, against
#: the bristles through RK4 at 200 steps) stuck hub 1 9 encoder counts off at h w = 0.78 (one step
#: per sample) and 0.44 counts at 0.39 (two) on a fit with the gauge filter, 11, 6.4, 1.4 and 0.7
#: counts at one to four steps on the next; 1.2, 0.34, 0.15 and 0.09 on the one after. On the fit
#: packaged 2026-12-23, made at two, hub 1 sticks on a knife edge (a hundredth of a friction's
#: bootstrap sigma moves it 3-34 counts) and the step's error is 3.3, 8.8, 1.9 and 0.6 counts: this
#: bound keeps the presliding oscillation's step error small, not where a stick lands
#: (tests/test_elements.py; docs/design.md, section 1). Two cost the identification 1.4x its wall
#: time at one.
PRESLIDING_STEP = 0.5


def default_substeps(
    model: ArmModel,
    sample_rate: float,
    theta: ArrayLike | None = None,
    drives: Sequence[Drive] = (),
) -> int:
    """RK4 steps per sample so that h * |lambda_max| <= 1 for the plant's fastest mode.

    |lambda_max| is the largest eigenvalue magnitude of the linearised plant
    (rad/s). At h |lambda| = 1, RK4's phase error on that mode is about
    (h w)^5 / 120 < 1e-2 rad per step and its stability limit (2.78) is far.
    A LuGre or elasto-plastic hub (:class:`~flexarm.hardware.Drive`) adds the rates of the hub
    on its bristle spring: the presliding frequency sqrt(sigma0 / J), taken
    twice (h sqrt(sigma0 / J) <= 1/2, :data:`PRESLIDING_STEP`), and sigma1 / J
    on the hub's effective inertia J = 1 / (M^-1)_ii (kg m^2), the
    inertia its coordinate has with every other coordinate free, for which
    these are the exact rates of a spring or damper on that one coordinate.
    (The diagonal entry M_ii, used before, counts the links as rigidly
    attached: with a compliant drive, whose rotor is not on the hub, M_ii was
    220 times J on the identified rigs' joint 1 and the default steps diverged.)
    The bristle's own rate sigma0 |v| / g(v) (1/s) is not counted: the kernel
    advances z by its exact solution for a frozen hub rate
    (:func:`flexarm._simkernel._advance_bristles`), so its stiffness does not
    limit h. tanh hubs are not counted (as before). A compliant drive adds its
    two-inertia frequency sqrt(k (1/J_r + 1/J)) and c (1/J_r + 1/J), J as above.
    """
    A, _, _, _ = model.linear_matrices(theta)
    lam = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    if any(d.has_bristles or d.compliant for d in drives):
        th = np.zeros(model.n_coordinates)
        if theta is not None:
            th[: model.n_links] = np.asarray(theta, dtype=float)
        inv_J = np.diag(np.linalg.inv(model.mass_matrix(th)))  # 1 / J of each coordinate, 1/(kg m^2)
        for i, d in enumerate(drives):
            if d.has_bristles:
                w = math.sqrt(d.bristle_stiffness * inv_J[i]) / PRESLIDING_STEP
                lam = max(lam, w, d.bristle_damping * inv_J[i])
            if d.compliant:  # the two-inertia mode on the hub's inertia, and the damper on the rotor
                s = 1.0 / d.rotor_inertia + inv_J[i]
                lam = max(lam, math.sqrt(d.drive_stiffness * s), d.drive_damping * s)
    return max(1, math.ceil(lam / sample_rate / 1.0))


#: The most memory (bytes) a :func:`simulate` run's arrays may take by default (``max_memory``).
RUN_MAX_MEMORY_BYTES = 4e9


def run_bytes(samples: int, coordinates: int, joints: int, substeps: int) -> float:
    """About how many bytes a :func:`simulate` run of ``samples`` samples needs at its peak: its
    recorded series (2n + 14 N + 4 floats a sample, n coordinates, N joints) and the disturbance
    on each sample's half-step grid with its time grid ((2 substeps + 1)(2 N + 1) floats a sample),
    8 bytes each, times 1.25. Measured with tracemalloc on the identified rig (20-60 s, 1-20
    substeps, no, array or callable disturbances) the peak is 0.56-0.82 of it."""
    n, N = coordinates, joints
    return 10.0 * (samples + 1) * ((2 * n + 14 * N + 4) + (2 * substeps + 1) * (2 * N + 1))


@_named_options
def simulate(
    plant: ArmModel | Arm,
    *,
    controller: Controller | None = None,
    drives: Sequence[Drive] | None = None,
    sensors: Sensors | None = None,
    observer: Any = None,
    sample_rate: float = 500.0,
    duration: float = 10.0,
    reference: Any = None,
    disturbance: Any = None,
    q0: ArrayLike | None = None,
    qd0: ArrayLike | None = None,
    substeps: int | None = None,
    delay: bool = False,
    seed: int | np.random.Generator | None = None,
    raise_on_divergence: bool = True,
    deflection_limit: float = 1.0,
    max_memory: float = RUN_MAX_MEMORY_BYTES,
) -> SimulationResult:
    """Simulate the sampled-data closed loop.

    Parameters
    ----------
    plant : ArmModel or Arm
        The truth plant.
    controller : Controller
        Required. Commanded currents from measurements and references (see
        :mod:`flexarm.control`). A :class:`~flexarm.control.LinearController`
        runs fully compiled, and so does a controller with
        ``compiled_loop()`` (a composite controller whose observer has a
        compiled step); any other runs its ``step`` from Python.
    drives : sequence of Drive
        Required: one per joint (Ktg N m/A, current limit A, the current
        amplifier's gain, lag and delay, hub friction);
        a preset's are :func:`flexarm.presets.preset_hardware`.
    sensors : Sensors, optional
        Default: ideal sensors (no quantisation, no gauge noise; the
        velocity filter of :class:`~flexarm.hardware.Sensors`, 40 Hz).
    observer : Observer, optional
        A monitoring disturbance observer (:class:`flexarm.observers.base.Observer`)
        that does not act: it steps on the measured hub angles (rad), their
        rates (rad/s) and the motor torque applied over the previous sample
        (N m), and its estimates (N m) are recorded under
        ``estimates[observer.name]``. The loop then runs from Python.
    sample_rate : float
        Controller rate, Hz (default 500).
    duration : float
        s (default 10). K = round(duration * sample_rate) samples.
    reference : sequence of callables, callable or array, optional
        Hub angle references, rad: one signal per joint (callables of t), a
        callable t -> (len(t), N), or an array (K+1, N). Default 0.
    disturbance : sequence of callables, callable or array, optional
        External joint torques, N m, same forms (arrays are held per sample).
        Signals are evaluated at every RK4 stage time, the end of each sample
        as a left limit, so a step at a sample instant starts exactly there.
    q0, qd0 : (n,) array_like, optional
        Initial coordinates (rad, m) and rates (rad/s, m/s); default rest at 0.
    substeps : int, optional
        RK4 steps per sample (default :func:`default_substeps`).
    delay : bool
        One-sample computation delay (default False); it adds to each drive's
        ``current_delay``.
    seed : int or numpy.random.Generator, optional
        Seeds the sensor noise: the same seed gives a bit-identical run.
    raise_on_divergence : bool
        Raise :class:`DivergenceError` (default) or return the partial result
        with ``success = False``.
    deflection_limit : float
        A modal coordinate beyond this multiple of its link's length counts
        as divergence (default 1; inf: no such check).
    max_memory : float
        Bytes the run may take at its peak (:func:`run_bytes`; default
        :data:`RUN_MAX_MEMORY_BYTES`, 4 GB; inf: no cap): a longer run is refused
        before any work, in one line with its estimate, rather than ending in a
        MemoryError or the kernel's out-of-memory killer.

    Returns
    -------
    SimulationResult
        Labelled series (``res["theta1"]``), the applied joint torque included.

    Raises
    ------
    ConfigError
        A bad or unknown option (one line, the nearest valid name suggested).
    DivergenceError
        The run diverged and ``raise_on_divergence`` is set.
    """
    model = plant if isinstance(plant, ArmModel) else ArmModel(plant)
    N, n = model.n_links, model.n_coordinates
    if controller is None or not isinstance(controller, Controller):
        raise ConfigError(
            "controller: required; give an object with n_inputs, initial_state() and step() "
            "(see flexarm.control)"
        )
    if controller.n_inputs != N:
        raise ConfigError(f"controller.n_inputs = {controller.n_inputs}: the plant has {N} joints")
    fs = _positive("sample_rate", sample_rate, "Hz")
    duration = _positive("duration", duration, "s")
    K = int(round(duration * fs))
    if K < 1:
        raise ConfigError(f"duration = {duration}: shorter than one sample (1/{fs} s)")
    Ts = 1.0 / fs
    for obs in (observer, getattr(controller, "observer", None)):
        if obs is not None:
            observer_for(obs, N, "the plant has")
        odt = getattr(obs, "dt", None)
        if isinstance(odt, (int, float)) and abs(odt * fs - 1.0) > 1e-9:
            raise ConfigError(
                f"observer {getattr(obs, 'name', '')!r}: dt = {odt} s, but sample_rate = {fs} Hz; "
                "build the observer with dt = 1 / sample_rate"
            )
    drives = tuple(drives or ())
    if len(drives) != N or not all(isinstance(d, Drive) for d in drives):
        raise ConfigError(
            f"drives: give {N} Drive objects (one per joint); got {len(drives)} "
            "(a preset's: flexarm.presets.preset_hardware(name).drives)"
        )
    for j, (d, hub) in enumerate(zip(drives, model.arm.hubs)):
        if d.compliant and hub.rotor_inertia > 0:
            raise ConfigError(
                f"drives[{j}] is compliant and carries its rotor (rotor_inertia = {d.rotor_inertia:g} "
                f"kg m^2), but hubs[{j}].rotor_inertia = {hub.rotor_inertia:g} counts it on the joint "
                "too: set one to 0"
            )
    if sensors is not None and not isinstance(sensors, Sensors):
        raise ConfigError(
            f"sensors = {shown(sensors)}: give a flexarm.hardware.Sensors (Sensors.ideal({N}) for ideal ones)"
        )
    sensors = sensors or Sensors.ideal(N)
    if len(sensors.encoder_resolution) != N or len(sensors.gauge_noise) != N:
        raise ConfigError(f"sensors: encoder_resolution and gauge_noise need {N} entries each")
    gauge_scale = sensors.gauge_scales(N)
    q0v = _vec("q0", q0, n)
    qd0v = _vec("qd0", qd0, n)
    if substeps is None:
        substeps = default_substeps(model, fs, q0v[:N], drives=drives)
    substeps = count("substeps", substeps)
    if not (is_number(max_memory) and max_memory > 0):
        raise ConfigError(f"max_memory = {shown(max_memory)}: must be a number of bytes > 0, or inf (no cap)")
    limit = float(max_memory)
    need = run_bytes(K, n, N, substeps)
    if need > limit:
        raise ConfigError(
            f"duration = {duration:g} s at {fs:g} Hz and {substeps} substeps: the run needs about "
            f"{need:.3g} bytes, over max_memory = {limit:.3g}; shorten it or raise max_memory"
        )
    for flag, v in (("delay", delay), ("raise_on_divergence", raise_on_divergence)):
        if not isinstance(v, (bool, np.bool_)):
            raise ConfigError(f"{flag} = {shown(v)}: must be True or False")
    delay = bool(delay)
    if isinstance(seed, (bool, float, str, bytes)):
        raise ConfigError(f"seed = {shown(seed)}: must be None, an integer >= 0, ints or a numpy Generator")
    try:
        rng = np.random.default_rng(seed)
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            f"seed = {shown(seed)}: must be None, an integer >= 0, ints or a numpy Generator ({exc})"
        ) from None
    if not (is_number(deflection_limit) and deflection_limit > 0):  # inf: no deflection check
        raise ConfigError(
            f"deflection_limit = {shown(deflection_limit)}: must be a number > 0 (multiples of each "
            "link's length), or inf"
        )
    t: FloatArray = np.arange(K + 1, dtype=np.float64) * Ts
    ref = _sample_array("reference", reference, t, N)
    h = Ts / substeps
    if isinstance(disturbance, np.ndarray):
        dsamp = _sample_array("disturbance", disturbance, t, N)
        dist = np.repeat(dsamp[:-1, None, :], 2 * substeps + 1, axis=1)
    else:
        grid = np.arange(K)[:, None] * Ts + np.arange(2 * substeps + 1)[None, :] * (h / 2)
        # the last point of each sample is taken as a left limit (one ulp earlier), so
        # that a step at a sample instant starts exactly there and not a stage early
        grid[:, -1] = np.nextafter(np.arange(1, K + 1) * Ts, -np.inf)
        th: FloatArray = grid.reshape(-1)
        dist = _signal_on("disturbance", disturbance, th, N).reshape(K, 2 * substeps + 1, N)
        dsamp = _signal_on("disturbance", disturbance, t, N)
    dist = np.ascontiguousarray(dist)
    noise = np.ascontiguousarray(rng.standard_normal((K + 1, N)) * np.array(sensors.gauge_noise))
    gauge_rows, _ = model.output_matrix(("gauge_deflection_angle",))
    gauge_rows = np.ascontiguousarray(gauge_rows * gauge_scale[:, None])  # the gauges' calibration
    vb, va = sensors.velocity_filter(fs)
    gb, ga = sensors.gauge_filter(N, fs)
    rb, ra, rlow = sensors.gauge_rate_filter(N, fs)
    fric = friction_parameters(drives)
    limits = np.concatenate(
        [
            np.full(N, 1e3),
            np.repeat([float(deflection_limit) * ln.length for ln in model.arm.links], model.arm.n_modes),
        ]
    )
    layout = MeasurementLayout(N)
    lags = np.array([d.current_lag for d in drives], dtype=float)
    grid_t = np.arange(2 * substeps + 1)[:, None] * (h / 2)  # the half-step grid of one sample, s
    ilag = np.where(lags > 0, np.exp(-grid_t / np.where(lags > 0, lags, 1.0)), 0.0)  # 0: no lag
    inp = _simkernel.LoopInputs(
        x0=np.concatenate([q0v, qd0v]),
        n_samples=K,
        substeps=substeps,
        Ts=Ts,
        ktg=np.array([d.ktg for d in drives]),
        ilim=np.array([d.current_limit for d in drives]),
        igain=np.array([d.current_gain for d in drives], dtype=float),
        idelay=np.array([int(d.current_delay) + int(delay) for d in drives], dtype=np.int64),
        ilag=np.ascontiguousarray(ilag),
        fric=fric,
        gauge_rows=gauge_rows,
        enc_res=np.array(sensors.encoder_resolution, dtype=float),
        noise=noise,
        gb=gb,
        ga=ga,
        gauge_live=sensors.gauge_live_samples(N, fs),
        vb=vb,
        va=va,
        rb=np.ascontiguousarray(rb),
        ra=np.ascontiguousarray(ra),
        rlow=np.ascontiguousarray(rlow),
        goff=np.ascontiguousarray(sensors.per_joint("gauge_offset", N)),
        gbias=np.full(N, sensors.gauge_bias_removal),
        ref=ref,
        dist=dist,
        limits=limits,
        ix=layout.index_table(),
    )
    ws = _loops.workspace(
        model,
        bristles=any(d.has_bristles for d in drives),
        rotors=any(d.compliant for d in drives),
    )
    out = _simkernel.make_outputs(K, n, N, layout.size)
    status, k_end, nfev, estimates = _loops.run(model, controller, observer, inp, ws, out)
    config = {
        "arm": model.arm.to_dict(),
        "controller": getattr(controller, "name", type(controller).__name__),
        "observer": None if observer is None else getattr(observer, "name", type(observer).__name__),
        "drives": [vars(d) for d in drives],
        "sensors": {f.name: getattr(sensors, f.name) for f in dataclasses.fields(sensors)},
        "sample_rate_hz": fs,
        "duration_s": duration,
        "substeps": substeps,
        "delay": delay,
        "seed": seed if isinstance(seed, (int, type(None))) else "generator",
    }
    X, Z, R, Y, U, I_app, TAU, W = out
    success = status == _simkernel.OK
    message = "completed" if success else f"diverged at t = {k_end * Ts:.6g} s"
    kk = K + 1 if success else k_end
    res = SimulationResult(
        t=t[:kk],
        q=X[:kk, :n],
        qd=X[:kk, n:],
        current_command=U[:kk],
        current=I_app[:kk],
        torque=TAU[:kk],
        joint_torque=joint_torque(TAU[:kk], dsamp[:kk], X[:kk, n:], fric, Z[:kk], X[:kk, :n], R[:kk]),
        friction_state=Z[:kk],
        rotor=R[:kk],
        measurement=Y[:kk],
        reference=ref[:kk],
        disturbance=dsamp[:kk],
        work=W[:kk],
        success=success,
        message=message,
        nfev=int(nfev),
        substeps=substeps,
        estimates={k: v[:kk] for k, v in estimates.items()},
        config=config,
    )
    if not success and raise_on_divergence:
        hint = ""
        if sensors.has_gauge_lowpass:
            hint = (
                "; the gauges read through a low-pass: if the gains were designed for the state, their "
                "deflection gains can destabilise the loop through it (flexarm.control.lqr(..., "
                "sensors=...) designs through it)"
            )
        raise DivergenceError(
            f"simulation diverged at t = {k_end * Ts:.6g} s (|q| = {np.abs(ws.x[:n]).max():.3g}); "
            f"check the gains, or try a higher sample_rate (now {fs} Hz) or more substeps (now {substeps})"
            + hint,
            k_end * Ts,
            ws.x[: 2 * n].copy(),
        )
    return res


def _batch_member(args: tuple[Any, dict[str, Any], Any]) -> Any:
    plant, kw, reduce = args
    res = simulate(plant, **kw)
    return res if reduce is None else reduce(res)


def simulate_batch(
    plants: Sequence[ArmModel | Arm] | ArmModel | Arm,
    cases: Sequence[dict[str, Any]],
    *,
    workers: int | None = None,
    reduce: Callable[[SimulationResult], Any] | None = None,
) -> list[Any]:
    """Run many simulations, spread over processes; each equals the same :func:`simulate` call alone.

    Parameters
    ----------
    plants : Arm/ArmModel, or one per case
    cases : sequence of dict
        Keyword arguments of :func:`simulate` for each case (seeds included).
    workers : int, optional
        Processes (default: the number of cores; 1 runs in this process).
    reduce : callable, optional
        Applied to each result in its worker (say, to keep only metrics, so
        that a large batch does not hold every time series in memory);
        must be picklable.
    """
    import os
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    plist = list(plants) if isinstance(plants, (list, tuple)) else [plants] * len(cases)
    if len(plist) != len(cases):
        raise ConfigError(f"plants: {len(plist)} given for {len(cases)} cases")
    jobs = [(p, c, reduce) for p, c in zip(plist, cases)]
    workers = workers or os.cpu_count() or 1
    if workers == 1 or len(jobs) == 1:
        return [_batch_member(j) for j in jobs]
    chunk = max(1, len(jobs) // (4 * workers))
    with ProcessPoolExecutor(workers, mp_context=get_context("fork")) as ex:
        return list(ex.map(_batch_member, jobs, chunksize=chunk))
