"""The result of one simulation: labelled time series, saved and loaded in three formats.

A :class:`SimulationResult` holds every series of a run at the sample
instants, with units, and a label for every column (as python-control's
``TimeResponseData`` does): ``res["theta2"]`` is the true hub angle of joint
2, ``res["measured_alpha1"]`` the gauge channel the controller saw,
``res["joint_torque1"]`` the torque that acted on joint 1 (see
:attr:`SimulationResult.labels`). It saves to ``.npz``, ``.mat`` or
``.csv`` through the package's one atomic writer (:func:`flexarm._io.atomic`)
and loads back from any of them, including files of the first format
(``flexarm-result-1``, which had no joint torque: it is rebuilt from the
drives recorded in the file's config).
"""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _simkernel
from ._io import atomic
from .errors import ConfigError
from .hardware import Drive
from .measurement import MeasurementLayout
from .model import ArmModel

__all__ = ["FORMAT", "SimulationResult"]

FloatArray = NDArray[np.float64]

#: The format written by :meth:`SimulationResult.save`; ``flexarm-result-1`` is still read.
FORMAT = "flexarm-result-2"
_FORMATS = ("flexarm-result-1", FORMAT)
_SUFFIXES = (".csv", ".mat", ".npz")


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
        The applied current (what the motors get) at t_k: the command delayed,
        scaled by the amplifier's gain and saturated, held over [t_k, t_{k+1});
        with an amplifier lag, the lag's value at t_k (it moves within the
        sample, see :class:`~flexarm.hardware.Drive`).
    torque : (K+1, N) N m
        Motor torque at the load shafts at t_k, Ktg * current.
    joint_torque : (K+1, N) N m
        The torque acting on each joint at t_k: motor torque plus external
        disturbance minus hub friction at the joint's rate (and bristle
        state; :func:`flexarm._simkernel.friction`). A hub's constant
        ``joint_preload`` (:class:`~flexarm.params.Hub`) acts too and is not in it.
    friction_state : (K+1, N) rad
        The bristle deflection z of each LuGre or elasto-plastic hub (0 on a tanh hub).
    rotor : (K+1, 2N)
        Rotor angle phi_i (rad) then rate phi_i' (rad/s) of each compliant
        drive (0 on a rigid drive).
    measurement : (K+1, 4N)
        What the controller saw, in the order of
        :class:`~flexarm.measurement.MeasurementLayout` ([theta_i, alpha_i,
        theta_i', alpha_i'] per link, rad and rad/s).
    reference : (K+1, N) rad
    disturbance : (K+1, N) N m
        External torque at the sample instants.
    estimates : dict of (K+1, ...) arrays
        Every observer estimate, by name; under a composite controller
        (:class:`~flexarm.observers.CompositeController`) ``d_hat`` (K+1, N),
        its disturbance-torque estimate in N m, and, when the loop ran
        compiled, the observer's auxiliary signal under the name it
        registered (``sliding_variable`` S of the SMO, ``rate_estimate`` of
        the ESO and super-twisting observer, rad/s; ...).
    work : (K+1, 2) J
        Cumulative work done on the joints by motors and disturbance, and
        energy dissipated by modal damping and friction (the work done against
        friction: with LuGre hubs it includes the energy sigma0 z^2 / 2 held in
        the bristles, which they give back).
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
    joint_torque: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))
    friction_state: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))
    rotor: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))
    estimates: dict[str, FloatArray] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)

    UNITS = {
        "t": "s",
        "q": "rad | m",
        "qd": "rad/s | m/s",
        "current_command": "A",
        "current": "A",
        "torque": "N m",
        "joint_torque": "N m",
        "friction_state": "rad",
        "rotor": "rad | rad/s",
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
        "joint_torque",
        "friction_state",
        "rotor",
        "measurement",
        "reference",
        "disturbance",
        "work",
    )

    @property
    def n_joints(self) -> int:
        """N, the number of joints."""
        return int(self.reference.shape[1])

    def samples(self, window: slice) -> SimulationResult:
        """This run over the samples ``window`` (a slice of step 1), its time from 0 at the
        window's first sample: every per-sample array cut to it, empty where the run ended
        before the window (a run that diverged); the work is still counted from the run's start,
        and ``config`` describes the whole run."""
        if window.step not in (None, 1):
            raise ConfigError(f"samples: window step {window.step}: give a slice of step 1")
        k = self.t.size
        start, stop, _ = window.indices(k)
        stop = max(stop, start)

        def cut(v: Any) -> Any:
            return v[start:stop] if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == k else v

        arrays: dict[str, Any] = {
            f.name: cut(getattr(self, f.name))
            for f in fields(self)
            if f.name not in ("estimates", "t") and isinstance(getattr(self, f.name), np.ndarray)
        }
        arrays["t"] = self.t[start:stop] - (self.t[start] if start < k else 0.0)
        arrays["estimates"] = {n: cut(v) for n, v in self.estimates.items()}
        return replace(self, **arrays)

    def energy(self, model: ArmModel) -> FloatArray:
        """Kinetic plus potential energy of the arm at every sample, J."""
        return np.array([sum(model.energy(q, v)) for q, v in zip(self.q, self.qd)])

    # --------------------------------------------------------------- labels
    def _coordinate_names(self) -> list[str]:
        N, n = self.n_joints, self.q.shape[1]
        links = self.config.get("arm", {}).get("links", [])
        modes = [int(ln.get("modes", 0)) for ln in links]
        if len(modes) != N or N + sum(modes) != n:
            return [f"q{r + 1}" for r in range(n)]
        return [f"theta{i + 1}" for i in range(N)] + [
            f"delta{i + 1}_{j + 1}" for i, m in enumerate(modes) for j in range(m)
        ]

    @property
    def labels(self) -> dict[str, list[str]]:
        """The label of every column of every series, by series (``res[label]`` gives the column).

        ``theta1``, ``delta1_1`` (link 1's first modal coordinate), ... for q, the
        same with ``_dot`` for qd; ``measured_`` + the layout's channel names for
        the measurement; ``current_command1``, ``current1``, ``torque1``,
        ``joint_torque1``, ``reference1``, ``disturbance1`` per joint;
        ``work_in``, ``work_dissipated``; an estimate ``NAME`` (K+1, N) as
        ``NAME1``..``NAMEN`` (other widths ``NAME_1``...).
        """
        N = self.n_joints
        coords = self._coordinate_names()
        out: dict[str, list[str]] = {
            "t": ["t"],
            "q": coords,
            "qd": [c + "_dot" for c in coords],
            "measurement": ["measured_" + c for c in MeasurementLayout(N).names],
            "work": ["work_in", "work_dissipated"],
            "rotor": [f"rotor_angle{i + 1}" for i in range(N)] + [f"rotor_rate{i + 1}" for i in range(N)],
        }
        for k in (
            "current_command",
            "current",
            "torque",
            "joint_torque",
            "friction_state",
            "reference",
            "disturbance",
        ):
            out[k] = [f"{k}{i + 1}" for i in range(N)]
        for k, v in self.estimates.items():
            w = v.reshape(v.shape[0], -1).shape[1]
            out[k] = [f"{k}{i + 1}" for i in range(w)] if w == N else [f"{k}_{i + 1}" for i in range(w)]
        return out

    def __getitem__(self, label: str) -> FloatArray:
        """The column (K+1,) of signal ``label`` (see :attr:`labels`)."""
        from .errors import unknown_choice

        for key, names in self.labels.items():
            if label in names:
                a = self.estimates[key] if key in self.estimates else getattr(self, key)
                return np.asarray(a).reshape(a.shape[0], -1)[:, names.index(label)]
        raise unknown_choice("signal", label, [n for v in self.labels.values() for n in v])

    # --------------------------------------------------------------- export
    def _meta(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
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

        Written through :func:`flexarm._io.atomic`, so a crash never leaves a
        half-written result.
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in _SUFFIXES:
            raise ConfigError(f"{path}: unknown result format {suffix!r}; valid: {', '.join(_SUFFIXES)}")
        arrays = {k: getattr(self, k) for k in self._ARRAYS}
        arrays.update({f"estimate_{k}": v for k, v in self.estimates.items()})
        meta = json.dumps(self._meta())
        with atomic(path) as tmp:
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
                    one = v2.shape[1] == 1 and v.ndim == 1
                    names += [k] if one else [f"{k}_{j}" for j in range(v2.shape[1])]
                with open(tmp, "w") as fh:
                    fh.write("# flexarm result; metadata (JSON) on the next line\n")
                    fh.write("# " + meta + "\n")
                    fh.write(",".join(names) + "\n")
                    np.savetxt(fh, np.hstack(cols), delimiter=",", fmt="%.17g")
        return path

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        """Read a result written by :meth:`save` (any of its formats, this version or the first)."""
        path = Path(path)
        if not path.exists():
            raise ConfigError(f"{path}: no such file")
        suffix = path.suffix.lower()
        try:
            meta, data = _read(path, suffix)
        except (KeyError, ValueError, IndexError, OSError, EOFError, zipfile.BadZipFile) as exc:
            # a foreign, truncated or corrupted file: numpy, scipy and the CSV reader each say so
            # with their own exception
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f"{path}: not a flexarm result ({type(exc).__name__}: {exc})") from None
        fmt = meta.get("format")
        if fmt not in _FORMATS:
            raise ConfigError(f"{path}: result format {fmt!r}; this flexarm reads {', '.join(_FORMATS)}")
        shapes = meta["shapes"]
        names = [k for k in cls._ARRAYS if k in shapes]
        fields_ = {k: np.asarray(data[k], dtype=float).reshape(shapes[k]) for k in names}
        if "friction_state" not in fields_:  # written before the LuGre law: tanh hubs, no bristles
            fields_["friction_state"] = np.zeros_like(fields_["torque"])
        if "rotor" not in fields_:  # written before compliant drives: rigid ones
            fields_["rotor"] = np.zeros((fields_["torque"].shape[0], 2 * fields_["torque"].shape[1]))
        if "joint_torque" not in fields_:  # flexarm-result-1: rebuilt with the recorded drives' friction
            fields_["joint_torque"] = _joint_torque(
                fields_["torque"],
                fields_["disturbance"],
                fields_["qd"],
                fields_["friction_state"],
                meta["config"]["drives"],
            )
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


def friction_parameters(drives: Any) -> FloatArray:
    """The (FRICTION_ROWS, N) hub friction rows of :func:`flexarm._simkernel.friction` from drives.

    ``drives``: Drive objects or their dicts (as a result's config records them;
    a dict without the LuGre fields, written before them, is a tanh hub).
    """

    def get(d: Any, k: str, default: Any = None) -> Any:
        if isinstance(d, dict):
            return d[k] if default is None else d.get(k, default)
        return getattr(d, k)

    def col(d: Any) -> list[float]:
        law = get(d, "friction_law", "tanh")
        bristles = law in Drive.BRISTLE_LAWS
        comp = math.isfinite(float(get(d, "drive_stiffness", math.inf)))
        return [
            float(get(d, "viscous_friction")),
            float(get(d, "coulomb_friction")),
            1.0 / float(get(d, "coulomb_velocity")),
            1.0 if bristles else 0.0,
            float(get(d, "static_friction", 0.0)) if bristles else 0.0,
            1.0 / float(get(d, "stribeck_velocity", 0.01)) if bristles else 0.0,
            float(get(d, "bristle_stiffness", 0.0)) if bristles else 0.0,
            float(get(d, "bristle_damping", 0.0)) if bristles else 0.0,
            float(get(d, "drive_stiffness", math.inf)) if comp else 0.0,
            float(get(d, "drive_damping", 0.0)) if comp else 0.0,
            1.0 / float(get(d, "rotor_inertia", 1.0)) if comp else 0.0,
            float(get(d, "elastic_fraction", 0.0)) if law == "elastoplastic" else -1.0,
        ]

    out = np.array([col(d) for d in drives], dtype=float).T.reshape(_simkernel.FRICTION_ROWS, -1)
    return np.ascontiguousarray(out)


def joint_torque(
    torque: FloatArray,
    disturbance: FloatArray,
    qd: FloatArray,
    fric: FloatArray,
    z: FloatArray | None = None,
    q: FloatArray | None = None,
    rotor: FloatArray | None = None,
) -> FloatArray:
    """Drive torque + disturbance - hub friction at the hub rates qd[:, :N], (K+1, N) N m.

    The drive torque is the motor torque ``torque``, or on a compliant drive the
    spring and damper's k (phi - theta) + c (phi' - theta') from the hub angles
    ``q`` and the ``rotor`` states (K+1, 2N). ``z`` (K+1, N): the LuGre hubs'
    bristle deflections, rad (default 0: tanh hubs).
    """
    N = torque.shape[1]
    w = np.ascontiguousarray(qd[:, :N], dtype=float)
    zz = np.zeros_like(w) if z is None else np.ascontiguousarray(z, dtype=float)
    drive = np.array(torque, dtype=float)
    comp = fric[10] > 0
    if comp.any():
        if q is None or rotor is None:
            raise ConfigError("joint_torque: compliant drives need the hub angles q and the rotor states")
        spring = fric[8] * (rotor[:, :N] - q[:, :N]) + fric[9] * (rotor[:, N:] - w)
        drive[:, comp] = spring[:, comp]
    return np.asarray(drive + disturbance - _simkernel.friction_series(fric, w, zz))


def _joint_torque(
    torque: FloatArray, disturbance: FloatArray, qd: FloatArray, z: FloatArray, drives: Any
) -> FloatArray:
    return joint_torque(torque, disturbance, qd, friction_parameters(drives), z)


def _read(path: Path, suffix: str) -> tuple[dict[str, Any], dict[str, Any]]:
    if suffix == ".npz":
        # the file opened here, so that it is closed when numpy refuses it (a truncated archive)
        with open(path, "rb") as raw, np.load(raw) as z:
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
        keys = list(meta["shapes"]) + [f"estimate_{k}" for k in meta["estimates"]]
        for k in keys:
            idx = [
                i
                for i, nm in enumerate(names)
                if nm == k or nm.startswith(k + "_") and nm[len(k) + 1 :].isdigit()
            ]
            data[k] = table[:, idx]
    else:
        raise ConfigError(f"{path}: unknown result format {suffix!r}; valid: {', '.join(_SUFFIXES)}")
    return meta, data
