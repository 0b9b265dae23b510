"""The sampled-data closed-loop simulator (DESIGN section 3).

:func:`simulate` runs a truth plant (an :class:`~flexarm.model.ArmModel`, any
number of modes) under a digital controller at a fixed sample rate: the
controller's output is held (zero-order hold) and the plant is integrated
between samples by fixed-step RK4 with sub-steps chosen from its fastest
mode. Currents are saturated and turned into torque by the drives; hub
friction and external disturbance torques act on the joints; the controller
sees quantised encoders, noisy strain gauges and filtered velocities.

Examples
--------
>>> from flexarm import ArmModel, preset, simulate
>>> from flexarm.control import lqr
>>> from flexarm.hardware import quanser_drives
>>> from flexarm.signals import Sinusoid
>>> plant = ArmModel(preset("quanser-2dsfl"))
>>> ctrl, info = lqr(ArmModel(preset("quanser-2dsfl").with_modes(1)), quanser_drives())
>>> res = simulate(plant, controller=ctrl, duration=1.0,
...                reference=[Sinusoid(0.35, 0.1), Sinusoid(0.35, 0.1)])
>>> res.success, res.q.shape
(True, (501, 6))
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _kernels, _simkernel
from .control import Controller, LinearController
from .errors import ConfigError, SimulationError
from .hardware import Drive, Sensors, quanser_drives, quanser_sensors
from .model import ArmModel
from .params import Arm

__all__ = ["DivergenceError", "SimulationResult", "simulate", "simulate_batch"]

FloatArray = NDArray[np.float64]


class DivergenceError(SimulationError):
    """The simulated state left the physically meaningful range (or became non-finite)."""

    def __init__(self, message: str, time: float, state: FloatArray) -> None:
        super().__init__(message)
        self.time = time
        self.state = state


class _SimWorkspace(NamedTuple):
    model: _kernels.Workspace
    tau: FloatArray
    k: FloatArray  # (4, 2n + 2) RK4 stages
    xt: FloatArray
    x: FloatArray
    zf: FloatArray


def _sim_workspace(model: ArmModel) -> _SimWorkspace:
    n, N = model.n_coordinates, model.n_links
    m = 2 * n + 2
    return _SimWorkspace(
        _kernels.make_workspace(N, n),
        np.zeros(N),
        np.zeros((4, m)),
        np.zeros(m),
        np.zeros(m),
        np.zeros((2 * N, 2)),
    )


@dataclass
class SimulationResult:
    """Time series of one run, at the sample instants t_k = k / sample_rate (K + 1 samples).

    Attributes
    ----------
    t : (K+1,) s
    q, qd : (K+1, n)
        Coordinates [theta (rad); delta (m)] and their rates.
    current_command : (K+1, N) A
        The controller's output at each sample.
    current : (K+1, N) A
        The current applied over [t_k, t_{k+1}) (delayed, saturated).
    torque : (K+1, N) N m
        Motor torque at the load shafts, Ktg * current.
    measurement : (K+1, 4N)
        [theta_i, alpha_i, theta_i', alpha_i'] per link as the controller saw them.
    reference : (K+1, N) rad
    disturbance : (K+1, N) N m
        External torque at the sample instants.
    estimates : dict of (K+1, ...) arrays
        Every observer estimate, by name; under a composite controller
        (:class:`~flexarm.observers.CompositeController`) ``d_hat`` (K+1, N),
        its disturbance-torque estimate in N m, and, when the loop ran
        compiled, the observer's auxiliary signal (``sliding_variable`` S of
        the SMO, ``rate_estimate`` of the ESO and super-twisting observer, rad/s).
    work : (K+1, 2) J
        Cumulative work done on the joints by motors and disturbance, and
        energy dissipated by modal damping and friction.
    success, message
        Whether the run completed, and why not.
    nfev : int
        Right-hand-side evaluations. ``substeps``: RK4 steps per sample.
    config : dict
        Everything needed to say what was run (JSON-serialisable).
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    current_command: FloatArray
    current: FloatArray
    torque: FloatArray
    measurement: FloatArray
    reference: FloatArray
    disturbance: FloatArray
    work: FloatArray
    success: bool
    message: str
    nfev: int
    substeps: int
    estimates: dict[str, FloatArray] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)

    UNITS = {
        "t": "s",
        "q": "rad | m",
        "qd": "rad/s | m/s",
        "current_command": "A",
        "current": "A",
        "torque": "N m",
        "measurement": "rad | rad/s",
        "reference": "rad",
        "disturbance": "N m",
        "work": "J",
    }
    _ARRAYS = (
        "t",
        "q",
        "qd",
        "current_command",
        "current",
        "torque",
        "measurement",
        "reference",
        "disturbance",
        "work",
    )

    def energy(self, model: ArmModel) -> FloatArray:
        """Kinetic plus potential energy of the arm at every sample, J."""
        return np.array([sum(model.energy(q, v)) for q, v in zip(self.q, self.qd)])

    # --------------------------------------------------------------- export
    def _meta(self) -> dict[str, Any]:
        return {
            "format": "flexarm-result-1",
            "success": self.success,
            "message": self.message,
            "nfev": self.nfev,
            "substeps": self.substeps,
            "units": self.UNITS,
            "estimates": sorted(self.estimates),
            "config": self.config,
            "shapes": {k: list(getattr(self, k).shape) for k in self._ARRAYS},
        }

    def save(self, path: str | Path) -> Path:
        """Write to ``.npz`` (NumPy), ``.mat`` (MATLAB) or ``.csv``, with units and config as metadata.

        Written to a temporary file and renamed, so a crash never leaves a
        half-written result.
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".npz", ".mat", ".csv"):
            raise ConfigError(f"{path}: unknown result format {suffix!r}; valid: .csv, .mat, .npz")
        tmp = path.with_name(path.name + ".part")
        arrays = {k: getattr(self, k) for k in self._ARRAYS}
        arrays.update({f"estimate_{k}": v for k, v in self.estimates.items()})
        meta = json.dumps(self._meta())
        if suffix == ".npz":
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, metadata=np.array(meta), **arrays)
        elif suffix == ".mat":
            import scipy.io

            scipy.io.savemat(tmp, {**arrays, "metadata": meta}, do_compression=True)
        else:
            cols, names = [], []
            for k, v in arrays.items():
                v2 = v.reshape(v.shape[0], -1)
                cols.append(v2)
                names += [k] if v2.shape[1] == 1 and v.ndim == 1 else [f"{k}_{j}" for j in range(v2.shape[1])]
            with open(tmp, "w") as fh:
                fh.write("# flexarm result; metadata (JSON) on the next line\n")
                fh.write("# " + meta + "\n")
                fh.write(",".join(names) + "\n")
                np.savetxt(fh, np.hstack(cols), delimiter=",", fmt="%.17g")
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        """Read a result written by :meth:`save` (any of its formats)."""
        path = Path(path)
        if not path.exists():
            raise ConfigError(f"{path}: no such file")
        suffix = path.suffix.lower()
        if suffix == ".npz":
            with np.load(path) as z:
                meta = json.loads(str(z["metadata"]))
                data = {k: z[k] for k in z.files if k != "metadata"}
        elif suffix == ".mat":
            import scipy.io

            z = scipy.io.loadmat(path)
            meta = json.loads(str(z["metadata"][0]))
            data = {k: np.asarray(v) for k, v in z.items() if not k.startswith("__") and k != "metadata"}
        elif suffix == ".csv":
            with open(path) as fh:
                fh.readline()
                meta = json.loads(fh.readline()[2:])
                names = fh.readline().strip().split(",")
            table = np.loadtxt(path, delimiter=",", skiprows=3, ndmin=2)
            data = {}
            keys = list(cls._ARRAYS) + [f"estimate_{k}" for k in meta["estimates"]]
            for k in keys:
                idx = [
                    i
                    for i, nm in enumerate(names)
                    if nm == k or nm.startswith(k + "_") and nm[len(k) + 1 :].isdigit()
                ]
                data[k] = table[:, idx]
        else:
            raise ConfigError(f"{path}: unknown result format {suffix!r}; valid: .csv, .mat, .npz")
        shapes = meta["shapes"]
        fields_ = {k: np.asarray(data[k], dtype=float).reshape(shapes[k]) for k in cls._ARRAYS}
        est = {
            k: np.asarray(data[f"estimate_{k}"], dtype=float).reshape(len(fields_["t"]), -1)
            for k in meta["estimates"]
        }
        return cls(
            **fields_,
            success=bool(meta["success"]),
            message=meta["message"],
            nfev=int(meta["nfev"]),
            substeps=int(meta["substeps"]),
            estimates=est,
            config=meta["config"],
        )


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
        v = np.asarray(spec(t), dtype=float)
        v = v.reshape(t.size, -1) if v.size == t.size * N else v
    elif isinstance(spec, (list, tuple)) and all(callable(s) or s is None for s in spec):
        if len(spec) != N:
            raise ConfigError(f"{name}: {len(spec)} signals for {N} joints; give one per joint")
        v = np.column_stack([np.zeros(t.size) if s is None else np.asarray(s(t), dtype=float) for s in spec])
    else:
        raise ConfigError(f"{name}: must be {_SIGNAL_KINDS}; got {type(spec).__name__}")
    if v.shape != (t.size, N):
        raise ConfigError(f"{name}: evaluates to shape {v.shape}, expected ({t.size}, {N})")
    if not np.all(np.isfinite(v)):
        raise ConfigError(f"{name}: has non-finite values")
    return v


def _sample_array(name: str, spec: Any, t: FloatArray, N: int) -> FloatArray:
    if isinstance(spec, np.ndarray):
        if spec.shape != (t.size, N):
            raise ConfigError(
                f"{name}: array of shape {spec.shape}, expected ({t.size}, {N}) "
                f"(one row per sample, K+1 = {t.size})"
            )
        if not np.all(np.isfinite(spec)):
            raise ConfigError(f"{name}: has non-finite values")
        return np.ascontiguousarray(spec, dtype=float)
    return _signal_on(name, spec, t, N)


def _positive(name: str, value: Any, unit: str) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ConfigError(f"{name} = {value!r}: must be a finite number > 0 ({unit})")
    return float(value)


def default_substeps(model: ArmModel, sample_rate: float, theta: ArrayLike | None = None) -> int:
    """RK4 steps per sample so that h * |lambda_max| <= 1 for the plant's fastest mode.

    |lambda_max| is the largest eigenvalue magnitude of the linearised plant
    (rad/s). At h |lambda| = 1, RK4's phase error on that mode is about
    (h w)^5 / 120 < 1e-2 rad per step and its stability limit (2.78) is far.
    """
    A, _, _, _ = model.linear_matrices(theta)
    lam = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    return max(1, math.ceil(lam / sample_rate / 1.0))


_SIMULATE_KW = {
    "controller",
    "observer",
    "drives",
    "sensors",
    "sample_rate",
    "duration",
    "reference",
    "disturbance",
    "q0",
    "qd0",
    "substeps",
    "delay",
    "seed",
    "raise_on_divergence",
    "deflection_limit",
}


def simulate(plant: ArmModel | Arm, **kwargs: Any) -> SimulationResult:
    """Simulate the sampled-data closed loop.

    Parameters
    ----------
    plant : ArmModel or Arm
        The truth plant.
    controller : Controller
        Commanded currents from measurements and references (see
        :mod:`flexarm.control`). A :class:`~flexarm.control.LinearController`
        runs fully compiled; any other runs its ``step`` from Python.
    observer : object, optional
        With ``initial_state()`` and ``step(state, measurement, current) ->
        (estimate, new_state)``; its estimates are recorded under
        ``estimates[observer.name]`` (``current`` is the last applied, A).
    drives : sequence of Drive, optional
        One per joint; default :func:`~flexarm.hardware.quanser_drives` for
        2 joints.
    sensors : Sensors, optional
        Default :func:`~flexarm.hardware.quanser_sensors` for 2 joints, ideal
        sensors otherwise.
    sample_rate : float
        Controller rate, Hz (default 500).
    duration : float
        s (default 10). K = round(duration * sample_rate) samples.
    reference : see below
        Hub angle references, rad: one signal per joint (callables of t), a
        callable t -> (len(t), N), or an array (K+1, N). Default 0.
    disturbance : see below
        External joint torques, N m, same forms (arrays are held per sample).
        Signals are evaluated at every RK4 stage time, the end of each sample
        as a left limit, so a step at a sample instant starts exactly there.
    q0, qd0 : (n,), optional
        Initial coordinates and rates (default rest at 0).
    substeps : int, optional
        RK4 steps per sample (default :func:`default_substeps`).
    delay : bool
        One-sample computation delay (default False).
    seed : int or numpy.random.Generator, optional
        Seeds the sensor noise: the same seed gives a bit-identical run.
    raise_on_divergence : bool
        Raise :class:`DivergenceError` (default) or return the partial result
        with ``success = False``.
    deflection_limit : float
        A modal coordinate beyond this multiple of its link's length counts
        as divergence (default 1).

    Returns
    -------
    SimulationResult
    """
    unknown = set(kwargs) - _SIMULATE_KW
    if unknown:
        from .errors import unknown_choice

        raise unknown_choice("option of simulate():", sorted(unknown)[0], _SIMULATE_KW)
    model = plant if isinstance(plant, ArmModel) else ArmModel(plant)
    N, n = model.n_links, model.n_coordinates
    controller = kwargs.get("controller")
    if controller is None or not isinstance(controller, Controller):
        raise ConfigError(
            "controller: required; give an object with n_inputs, initial_state() and step() "
            "(see flexarm.control)"
        )
    if controller.n_inputs != N:
        raise ConfigError(f"controller.n_inputs = {controller.n_inputs}: the plant has {N} joints")
    fs = _positive("sample_rate", kwargs.get("sample_rate", 500.0), "Hz")
    duration = _positive("duration", kwargs.get("duration", 10.0), "s")
    K = int(round(duration * fs))
    if K < 1:
        raise ConfigError(f"duration = {duration}: shorter than one sample (1/{fs} s)")
    Ts = 1.0 / fs
    for obs in (kwargs.get("observer"), getattr(controller, "observer", None)):
        odt = getattr(obs, "dt", None)
        if isinstance(odt, (int, float)) and abs(odt * fs - 1.0) > 1e-9:
            raise ConfigError(
                f"observer {getattr(obs, 'name', '')!r}: dt = {odt} s, but sample_rate = {fs} Hz; "
                "build the observer with dt = 1 / sample_rate"
            )
    drives = tuple(kwargs.get("drives") or (quanser_drives() if N == 2 else ()))
    if len(drives) != N or not all(isinstance(d, Drive) for d in drives):
        raise ConfigError(f"drives: give {N} Drive objects (one per joint); got {len(drives)}")
    sensors = kwargs.get("sensors") or (quanser_sensors() if N == 2 else Sensors((0.0,) * N, (0.0,) * N))
    if len(sensors.encoder_resolution) != N or len(sensors.gauge_noise) != N:
        raise ConfigError(f"sensors: encoder_resolution and gauge_noise need {N} entries each")
    q0 = _vec("q0", kwargs.get("q0"), n)
    qd0 = _vec("qd0", kwargs.get("qd0"), n)
    substeps = kwargs.get("substeps")
    if substeps is None:
        substeps = default_substeps(model, fs, q0[:N])
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ConfigError(f"substeps = {substeps!r}: must be an integer >= 1")
    substeps = int(substeps)
    delay = bool(kwargs.get("delay", False))
    rng = np.random.default_rng(kwargs.get("seed"))
    t: FloatArray = np.arange(K + 1, dtype=np.float64) * Ts
    ref = _sample_array("reference", kwargs.get("reference"), t, N)
    dspec = kwargs.get("disturbance")
    h = Ts / substeps
    if isinstance(dspec, np.ndarray):
        dsamp = _sample_array("disturbance", dspec, t, N)
        dist = np.repeat(dsamp[:-1, None, :], 2 * substeps + 1, axis=1)
    else:
        grid = np.arange(K)[:, None] * Ts + np.arange(2 * substeps + 1)[None, :] * (h / 2)
        # the last point of each sample is taken as a left limit (one ulp earlier), so
        # that a step at a sample instant starts exactly there and not a stage early
        grid[:, -1] = np.nextafter(np.arange(1, K + 1) * Ts, -np.inf)
        th: FloatArray = grid.reshape(-1)
        dist = _signal_on("disturbance", dspec, th, N).reshape(K, 2 * substeps + 1, N)
        dsamp = _signal_on("disturbance", dspec, t, N)
    dist = np.ascontiguousarray(dist)
    noise = np.ascontiguousarray(rng.standard_normal((K + 1, N)) * np.array(sensors.gauge_noise))
    gauge_rows, _ = model.output_matrix(("gauge_deflection_angle",))
    vb, va = sensors.velocity_filter(fs)
    ktg = np.array([d.ktg for d in drives])
    ilim = np.array([d.current_limit for d in drives])
    fric = np.array(
        [
            [d.viscous_friction for d in drives],
            [d.coulomb_friction for d in drives],
            [1.0 / d.coulomb_velocity for d in drives],
        ]
    )
    enc = np.array(sensors.encoder_resolution, dtype=float)
    limits = np.concatenate(
        [
            np.full(N, 1e3),
            np.repeat(
                [float(kwargs.get("deflection_limit", 1.0)) * ln.length for ln in model.arm.links],
                model.arm.n_modes,
            ),
        ]
    )
    ws = _sim_workspace(model)
    inp = _simkernel.LoopInputs(
        x0=np.concatenate([q0, qd0]),
        n_samples=K,
        substeps=substeps,
        Ts=Ts,
        ktg=ktg,
        ilim=ilim,
        fric=fric,
        gauge_rows=gauge_rows,
        enc_res=enc,
        noise=noise,
        vb=vb,
        va=va,
        ref=ref,
        dist=dist,
        delay=delay,
        limits=limits,
    )
    out = _simkernel.make_outputs(K, n, N)
    estimates: dict[str, FloatArray] = {}
    observer = kwargs.get("observer")
    kdata = _compiled_observer(controller) if observer is None else None
    if isinstance(controller, LinearController) and observer is None:
        c = controller
        none = np.zeros((1, N))
        status, k_end, nfev = _simkernel.run_loop(
            model.data,
            inp,
            c.Ac,
            c.Bc,
            c.Cc,
            c.Dc,
            c.initial_state(),
            0,
            none,
            none,
            ktg,
            ilim,
            ws,
            out,
            np.zeros((0, 0)),
        )
    elif kdata is not None:
        from .observers import _compiled

        sfc, cktg, clim, kind, par, st0 = kdata
        E = np.zeros((K + 1, 2 * N))
        status, k_end, nfev = _simkernel.run_loop(
            model.data,
            inp,
            sfc.Ac,
            sfc.Bc,
            sfc.Cc,
            sfc.Dc,
            sfc.initial_state(),
            kind,
            par,
            st0,
            cktg,
            clim,
            ws,
            out,
            E,
        )
        estimates["d_hat"] = E[:, :N]
        estimates[_compiled.AUX_NAMES[kind]] = E[:, N:]
    else:
        status, k_end, nfev = _run_python(model, controller, observer, inp, ws, out, estimates)
    config = {
        "arm": model.arm.to_dict(),
        "controller": getattr(controller, "name", type(controller).__name__),
        "observer": None if observer is None else getattr(observer, "name", type(observer).__name__),
        "drives": [vars(d) for d in drives],
        "sensors": {
            k: getattr(sensors, k)
            for k in ("encoder_resolution", "gauge_noise", "velocity_cutoff_hz", "velocity_damping")
        },
        "sample_rate_hz": fs,
        "duration_s": duration,
        "substeps": substeps,
        "delay": delay,
        "seed": kwargs.get("seed") if isinstance(kwargs.get("seed"), (int, type(None))) else "generator",
    }
    X, Y, U, I_app, TAU, W = out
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
    if not success and kwargs.get("raise_on_divergence", True):
        raise DivergenceError(
            f"simulation diverged at t = {k_end * Ts:.6g} s (|q| = {np.abs(ws.x[:n]).max():.3g}); "
            f"check the gains, or try a higher sample_rate (now {fs} Hz) or more substeps (now {substeps})",
            k_end * Ts,
            ws.x[: 2 * n].copy(),
        )
    return res


def _compiled_observer(
    controller: Any,
) -> tuple[LinearController, FloatArray, FloatArray, int, FloatArray, FloatArray] | None:
    """(its SFC, its Ktg, its current limit, observer kind, parameters, state), if it runs compiled."""
    from .observers import CompositeController
    from .observers._compiled import kernel_data_or_none

    if not isinstance(controller, CompositeController):
        return None
    kd = kernel_data_or_none(controller.observer)
    if kd is None:
        return None
    return (controller.sfc, controller.ktg, controller.limit, *kd)


def _vec(name: str, v: ArrayLike | None, n: int) -> FloatArray:
    if v is None:
        return np.zeros(n)
    a = np.asarray(v, dtype=float)
    if a.shape != (n,):
        raise ConfigError(f"{name}: shape {a.shape}, expected ({n},)")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} = {a.tolist()}: all entries must be finite")
    return a


def _run_python(
    model: ArmModel,
    controller: Any,
    observer: Any,
    inp: _simkernel.LoopInputs,
    ws: _SimWorkspace,
    out: _simkernel.LoopOutputs,
    estimates: dict[str, FloatArray],
) -> tuple[int, int, int]:
    """The same loop as ``_simkernel.run_loop`` with the controller (and observer) in Python."""
    N, n = model.n_links, model.n_coordinates
    K, substeps, Ts, delay, ilim, ktg = inp.n_samples, inp.substeps, inp.Ts, inp.delay, inp.ilim, inp.ktg
    X, Y, U, I_app, TAU, W = out
    x = ws.x
    x[: 2 * n] = inp.x0
    x[2 * n :] = 0.0
    xc = controller.initial_state()
    xo = observer.initial_state() if observer is not None else None
    est_list: list[FloatArray] = []
    estimate_of = getattr(controller, "estimate", None)  # a composite controller's d_hat
    dh_list: list[FloatArray] = []
    u_prev = np.zeros(N)
    applied = np.zeros(N)
    y = np.zeros(4 * N)
    nfev = 0
    h = Ts / substeps
    for k in range(K + 1):
        _simkernel.measure(
            x, n, N, inp.gauge_rows, inp.enc_res, inp.noise[k], inp.vb, inp.va, ws.zf, k == 0, y
        )
        if observer is not None:
            est, xo = observer.step(xo, y.copy(), applied.copy())
            est_list.append(np.atleast_1d(np.asarray(est, dtype=float)))
        u, xc = controller.step(xc, y.copy(), inp.ref[k])
        if estimate_of is not None:
            dh_list.append(np.atleast_1d(np.asarray(estimate_of(xc), dtype=float)))
        u = np.asarray(u, dtype=float)
        if u.shape != (N,) or not np.all(np.isfinite(u)):
            raise ConfigError(
                f"controller.step returned current of shape {u.shape} "
                f"(finite: {bool(np.all(np.isfinite(u)))}); expected ({N},) finite, A"
            )
        U[k] = u
        cur = (u_prev if k > 0 else np.zeros(N)) if delay else u
        u_prev = u
        applied = np.clip(cur, -ilim, ilim)
        I_app[k] = applied
        TAU[k] = ktg * applied
        X[k] = x[: 2 * n]
        Y[k] = y
        W[k] = x[2 * n :]
        if k == K:
            break
        nfev += _simkernel.advance(model.data, x, TAU[k].copy(), inp.dist[k], h, substeps, inp.fric, ws)
        if _simkernel.diverged(x, n, N, inp.limits):
            _store_estimates(estimates, observer, est_list, dh_list, K + 1)
            return _simkernel.DIVERGED, k + 1, nfev
    _store_estimates(estimates, observer, est_list, dh_list, K + 1)
    return _simkernel.OK, K, nfev


def _store_estimates(
    estimates: dict[str, FloatArray], observer: Any, est: list[FloatArray], dh: list[FloatArray], k: int
) -> None:
    if est:
        estimates[getattr(observer, "name", "observer")] = _pad(est, k)
    if dh:
        estimates["d_hat"] = _pad(dh, k)


def _pad(rows: list[FloatArray], k: int) -> FloatArray:
    out = np.full((k, rows[0].size), np.nan)
    out[: len(rows)] = np.array(rows)
    return out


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
