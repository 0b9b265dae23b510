"""Controllers: the interface, open loop, and LQR state feedback.

A controller is any object with

* ``n_inputs`` (int): it outputs that many commanded currents (A), one per joint;
* ``initial_state() -> ndarray``;
* ``step(state, measurement, reference) -> (current, new_state)``, with
  ``measurement`` (4N,) laid out per link as [theta_i, alpha_i, theta_i',
  alpha_i'] (rad, rad/s; alpha is the strain gauges' deflection angle and the
  velocities are the rig's filtered derivatives; the order is owned by
  :class:`flexarm.measurement.MeasurementLayout`), ``reference`` (N,) the hub
  angle references (rad), and ``current`` (N,) in A. No hidden mutation:
  everything the controller remembers is in ``state``.

Writing your own: subclass nothing, just provide those three members; the
simulator calls ``step`` once per sample from Python. A controller that is a
discrete LTI system on [measurement; reference] should be a
:class:`LinearController`: the simulator then runs the whole loop compiled.
A controller made of a linear law and a disturbance observer with a compiled
step runs compiled too when it has ``compiled_loop() ->``
:class:`CompiledObserverLoop` (as :class:`flexarm.observers.CompositeController`
does): the simulator reaches it through that method and knows no observer.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import count, real_array
from ._checks import finite_real as _finite_real
from .errors import ConfigError, shown
from .hardware import Drive, Sensors
from .measurement import MeasurementLayout
from .model import ArmModel

__all__ = [
    "CompiledObserverLoop",
    "Controller",
    "LinearController",
    "lqr",
    "measured_state_model",
    "output_feedback_lqr",
    "open_loop",
    "paper_sfc_gains",
    "state_feedback",
]

FloatArray = NDArray[np.float64]


@runtime_checkable
class Controller(Protocol):
    """The controller interface (see the module docstring)."""

    @property
    def n_inputs(self) -> int: ...

    def initial_state(self) -> FloatArray: ...

    def step(
        self, state: FloatArray, measurement: FloatArray, reference: FloatArray
    ) -> tuple[FloatArray, FloatArray]: ...


@dataclass(frozen=True)
class LinearController:
    """A discrete LTI controller on v = [measurement (ny); reference (N)].

    u_k = Cc xc_k + Dc v_k,  xc_{k+1} = Ac xc_k + Bc v_k.  Shapes: Ac (m, m),
    Bc (m, ny + N), Cc (N, m), Dc (N, ny + N), with ny = 4N the length of the
    measurement (:class:`~flexarm.measurement.MeasurementLayout`). Currents in A.
    """

    Ac: FloatArray
    Bc: FloatArray
    Cc: FloatArray
    Dc: FloatArray
    name: str = "linear"

    def __post_init__(self) -> None:
        mats = {k: np.atleast_2d(np.asarray(getattr(self, k), dtype=float)) for k in ("Ac", "Bc", "Cc", "Dc")}
        N = mats["Dc"].shape[0]
        m = mats["Ac"].shape[0] if mats["Ac"].size else 0
        nv = MeasurementLayout(N).size + N if N else 0
        want = {"Ac": (m, m), "Bc": (m, nv), "Cc": (N, m), "Dc": (N, nv)}
        for k, shape in want.items():
            a = mats[k].reshape(shape) if mats[k].size == 0 else mats[k]
            if a.shape != shape:
                raise ConfigError(
                    f"LinearController.{k}: shape {a.shape}, expected {shape} "
                    f"(N = {N} joints, {m} controller states)"
                )
            if not np.all(np.isfinite(a)):
                raise ConfigError(f"LinearController.{k}: all entries must be finite")
            object.__setattr__(self, k, np.ascontiguousarray(a))

    @property
    def n_inputs(self) -> int:
        """N, the number of commanded currents."""
        return int(self.Dc.shape[0])

    def initial_state(self) -> FloatArray:
        return np.zeros(self.Ac.shape[0])

    def step(
        self, state: FloatArray, measurement: FloatArray, reference: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        v = np.concatenate([measurement, reference])
        return self.Cc @ state + self.Dc @ v, self.Ac @ state + self.Bc @ v

    @classmethod
    def from_statespace(cls, sys: Any, sample_rate: float, *, name: str = "statespace") -> LinearController:
        """A LinearController from a discrete python-control ``StateSpace``.

        Parameters
        ----------
        sys : control.StateSpace
            Discrete, with ``sys.dt`` = 1 / ``sample_rate`` s; inputs either
            [measurement (4N); reference (N)] (5N) or the measurement only
            (4N, the reference then unused), in the units of the module
            docstring (rad, rad/s); outputs the N commanded currents, A.
            Its m states become the controller state.
        sample_rate : float
            The rate the controller will run at (``simulate(sample_rate=...)``), Hz.
        name : str
            Name of the controller.

        Returns
        -------
        LinearController
            Ac, Bc, Cc, Dc = sys.A, sys.B, sys.C, sys.D (zero columns added
            for a reference it does not read); runs compiled in ``simulate``.
        """
        mats = [getattr(sys, k, None) for k in ("A", "B", "C", "D")]
        dt = getattr(sys, "dt", None)
        if any(m is None for m in mats) or dt is None:
            raise ConfigError(f"sys: {type(sys).__name__} is not a control.StateSpace (needs A, B, C, D, dt)")
        if isinstance(sample_rate, bool) or not isinstance(sample_rate, (int, float)) or not sample_rate > 0:
            raise ConfigError(f"sample_rate = {sample_rate!r}: must be a positive number (Hz)")
        if dt is True or not isinstance(dt, (int, float)) or dt <= 0 or abs(dt * sample_rate - 1.0) > 1e-9:
            raise ConfigError(
                f"sys.dt = {dt!r}: must be the sample time 1 / sample_rate = {1.0 / sample_rate:.6g} s "
                "(discretise with control.c2d(sys, 1 / sample_rate))"
            )
        A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in mats)
        N = D.shape[0]
        if B.shape[1] not in (4 * N, 5 * N) or D.shape[1] != B.shape[1]:
            raise ConfigError(
                f"sys: {D.shape[1]} inputs and {N} outputs; expected 4N = {4 * N} (measurement) "
                f"or 5N = {5 * N} (measurement and reference) inputs for N = {N} currents"
            )
        if B.shape[1] == 4 * N:
            B = np.hstack([B, np.zeros((B.shape[0], N))])
            D = np.hstack([D, np.zeros((N, N))])
        m = A.shape[0] if A.size else 0
        return cls(A.reshape(m, m), B.reshape(m, 5 * N), C.reshape(N, m), D, name=name)


class CompiledObserverLoop(NamedTuple):
    """A linear law composed with an observer's compiled step (paper eq. 22), for the compiled loop.

    ``sfc`` the linear law, ``ktg`` (N,) N m/A and ``current_limit`` (N,) A what the
    controller believes of the drives, ``step`` the observer's compiled step
    (:data:`flexarm.observers.base.OBSERVER_STEP`), ``par`` and ``state`` its data
    (rows, N), ``aux_name`` the name of its recorded auxiliary signal.
    """

    sfc: LinearController
    ktg: FloatArray
    current_limit: FloatArray
    step: Any
    par: FloatArray
    state: FloatArray
    aux_name: str


def state_feedback(
    gains: ArrayLike, reference_gains: ArrayLike | None = None, name: str = "state-feedback"
) -> LinearController:
    """u = -G (y - y_d) with y_d = [theta_d_i, 0, 0, 0] per link (paper eq. 23).

    Parameters
    ----------
    gains : (N, 4N) array, or a sequence of N per-link rows of 4
        G over the measurement [theta_i, alpha_i, theta_i', alpha_i']
        (A/rad, A s/rad). Per-link rows give the decentralised
        (block-diagonal) law of the paper and of Quanser.
    reference_gains : (N, N), optional
        Gain on the references; default: the theta columns of G.
    """
    G = _gain_rows(gains)
    N = G.shape[0] if G.ndim == 2 else 0
    lay = MeasurementLayout(max(N, 1))
    if G.ndim == 2 and G.shape[1] == lay.per_link and N > 1:  # per-link rows -> block diagonal
        blk = np.zeros((N, lay.size))
        for i in range(N):
            blk[i, lay.block(i + 1)] = G[i]
        G = blk
    if G.ndim != 2 or N == 0 or G.shape[1] != lay.size:
        raise ConfigError(f"gains: shape {G.shape}; expected (N, 4) per-link rows or (N, 4N)")
    Kr = G[:, lay.hub_angle] if reference_gains is None else np.asarray(reference_gains, dtype=float)
    if Kr.shape != (N, N):
        raise ConfigError(f"reference_gains: shape {Kr.shape}, expected ({N}, {N})")
    return LinearController(
        np.zeros((0, 0)), np.zeros((0, lay.size + N)), np.zeros((N, 0)), np.hstack([-G, Kr]), name=name
    )


def _gain_rows(gains: Any) -> FloatArray:
    """``gains`` as a finite 2-D float array, or a one-line ConfigError (:func:`state_feedback`
    then checks its shape)."""
    try:
        ok = np.ndim(gains) == 2
    except ValueError:  # ragged rows
        ok = False
    if ok:
        return _matrix("gains", gains, None, None, "state_feedback")
    raise ConfigError(
        f"state_feedback: gains = {shown(gains)}: must be (N, 4) per-link rows or (N, 4N) numbers "
        "(A/rad, A s/rad)"
    )


def open_loop(n_joints: int) -> LinearController:
    """Open loop: the commanded current (A) *is* the reference signal passed to the simulator."""
    N = count("open_loop: n_joints", n_joints)
    ny = MeasurementLayout(N).size
    return LinearController(
        np.zeros((0, 0)),
        np.zeros((0, ny + N)),
        np.zeros((N, 0)),
        np.hstack([np.zeros((N, ny)), np.eye(N)]),
        name="open-loop",
    )


def measurement_transform(design: ArmModel) -> FloatArray:
    """T with [theta_i, alpha_i, theta_i', alpha_i']_i = T [q; q'] for a 1-mode-per-link model."""
    if any(k != 1 for k in design.arm.n_modes):
        raise ConfigError(
            f"design model modes = {design.arm.n_modes}: LQR on the measured state "
            "needs exactly 1 mode per link (the measurement then is the state)"
        )
    N, n = design.n_links, design.n_coordinates
    lay = MeasurementLayout(N)
    rows, _ = design.output_matrix(("hub_angle", "gauge_deflection_angle"))
    T = np.zeros((lay.size, 2 * n))
    T[lay.hub_angle, :n] = rows[:N]
    T[lay.deflection, :n] = rows[N:]
    T[lay.hub_rate, n:] = rows[:N]
    T[lay.deflection_rate, n:] = rows[N:]
    return T


def measured_state_model(
    design: ArmModel, drives: Sequence[Drive], theta: ArrayLike | None = None
) -> tuple[FloatArray, FloatArray]:
    """(A, B) of the linearised design model on the measured state z.

    z = [theta_i, alpha_i, theta_i', alpha_i'] per link.

    Input: motor currents (A), through each drive's Ktg; linearised about
    joint angles ``theta`` (rad) at rest. The closed loop under u = -G z has
    the matrix A - B G (its eigenvalues in 1/s).
    """
    N = design.n_links
    if len(drives) != N:
        raise ConfigError(f"drives: {len(drives)} given for {N} joints")
    A, B, _, _ = design.linear_matrices(theta)
    T = measurement_transform(design)
    Ti = np.linalg.inv(T)
    return T @ A @ Ti, T @ B @ np.diag([dr.ktg for dr in drives])


def lqr(
    design: ArmModel,
    drives: Sequence[Drive],
    Q: ArrayLike | None = None,
    R: ArrayLike | None = None,
    *,
    theta: ArrayLike | None = None,
    decentralised: bool = False,
    sensors: Sensors | None = None,
    sample_rate: float = 500.0,
) -> tuple[LinearController, dict[str, Any]]:
    """LQR state feedback designed with python-control on the linearised design model.

    The design model (1 mode per link) is linearised about ``theta`` (rad),
    its input turned into current through each drive's Ktg, and its state
    mapped to the measured [theta_i, alpha_i, theta_i', alpha_i'].

    That design assumes the controller sees the state itself. Through a rig's
    sensors it does not: the strain gauges read the deflection times their
    calibration scale and, on the identified Quanser rigs, through a 2 Hz
    low-pass, and the rates come from filtered differentiators. A deflection
    gain designed for the state can destabilise the loop through that
    low-pass (on ``quanser-2dsfl-identified`` with its own sensors the default
    design diverges within 2 s). Give ``sensors`` to design through them: the
    gain is then the static output feedback of least cost on the exact sampled
    loop (:func:`flexarm.analysis.sampled_open_loop`: zero-order hold at
    ``sample_rate``, the velocity filter, the gauges' scales and low-passes,
    the hubs' viscous friction), by :func:`output_feedback_lqr`, for the same
    Q and R (applied per sample as Q / fs, R / fs), the cost summed over a
    unit step in each hub reference with the arm at rest and the filters
    settled. The search starts from the state-feedback gain with its
    deflection gains halved until the loop through the sensors is stable
    (then without them, its hub gains halved).

    Parameters
    ----------
    Q : (4N, 4N), optional
        Default by Bryson's rule: diag(1/0.05^2, 1/0.01^2, 1/1^2, 1/1^2) per
        link (0.05 rad hub error, 0.01 rad deflection, 1 rad/s rates).
    R : (N, N), optional
        Default diag(1/0.5^2) (0.5 A).
    decentralised : bool
        Design one LQR per link on its own 4-state block (the coupling
        ignored), the paper's structure; the closed loop of the full model is
        still reported. With ``sensors``: one gain block per link, found on
        the coupled loop.
    sensors : Sensors, optional
        Design through these sensors (above); default None, state feedback.
    sample_rate : float
        The controller's rate for a design through ``sensors``, Hz (default 500).

    Returns
    -------
    controller : LinearController
    info : dict
        ``gains`` (N, 4N), ``closed_loop_poles`` of the linearised design model (1/s),
        and python-control's ``S`` (4N, 4N), the Riccati solution, and ``E``
        (4N,), the closed-loop eigenvalues of the design (1/s). Decentralised:
        ``S`` is block diagonal (one 4 x 4 block per link) and ``E`` lists each
        link's block in turn, coupling ignored; ``closed_loop_poles`` has it.
        With ``sensors``: ``gains`` on the measurement the sensors give (A/rad,
        A s/rad), ``closed_loop_poles`` the sampled loop's eigenvalues as
        continuous ones, log(z) fs (1/s; those at z = 0 left out: the filter
        states of a gauge without a low-pass when another has one), its
        ``spectral_radius`` (< 1),
        ``cost`` and ``start_cost`` (of ``gains`` and of the search's start
        ``start_gains``), ``state_feedback_gains`` (the design without the
        sensors), ``converged`` and ``iterations``; no ``S`` or ``E``.

    Examples
    --------
    >>> from flexarm import ArmModel, preset
    >>> from flexarm.presets import preset_hardware
    >>> hw = preset_hardware("quanser-2dsfl-identified")
    >>> design = ArmModel(preset("quanser-2dsfl-identified").with_modes(1))
    >>> ctrl, info = lqr(design, hw.drives, sensors=hw.sensors)
    >>> bool(info["spectral_radius"] < 1.0)
    True
    """
    import control

    if not isinstance(design, ArmModel):
        raise ConfigError(
            f"lqr: design = {shown(design)}: give a flexarm.ArmModel (ArmModel(arm.with_modes(1)))"
        )
    if drives is None or not all(isinstance(d, Drive) for d in drives):
        raise ConfigError(f"lqr: drives = {shown(drives)}: give one flexarm.hardware.Drive per joint")
    if sensors is not None and not isinstance(sensors, Sensors):
        raise ConfigError(f"lqr: sensors = {sensors!r}: give a flexarm.hardware.Sensors or None")
    _finite_real("lqr", "sample_rate", sample_rate)
    N = design.n_links
    Az, Bz = measured_state_model(design, drives, theta)
    Qm = (
        np.diag(np.tile([1 / 0.05**2, 1 / 0.01**2, 1.0, 1.0], N))
        if Q is None
        else _matrix("Q", Q, 4 * N, 4 * N, "lqr")
    )
    Rm = np.diag(np.full(N, 1 / 0.5**2)) if R is None else _matrix("R", R, N, N, "lqr")
    for label, M, need in (("Q", Qm, "positive semi-definite"), ("R", Rm, "positive definite")):
        scale = float(np.abs(M).max()) or 1.0
        if not float(np.abs(M - M.T).max()) <= 1e-10 * scale:
            raise ConfigError(f"lqr: {label} must be symmetric ({need})")
        low = float(np.linalg.eigvalsh(M).min())
        if low < -1e-12 * scale or (label == "R" and not low > 1e-12 * scale):
            raise ConfigError(f"lqr: {label} must be {need}; its smallest eigenvalue is {low:.3g}")
    Qm, Rm = (Qm + Qm.T) / 2, (Rm + Rm.T) / 2  # symmetric to round-off: exactly so for python-control
    if decentralised:
        G, S = np.zeros((N, 4 * N)), np.zeros((4 * N, 4 * N))
        E_blocks = []
        for i in range(N):
            s = slice(4 * i, 4 * i + 4)
            Ki, Si, Ei = control.lqr(Az[s, s], Bz[s, i : i + 1], Qm[s, s], Rm[i : i + 1, i : i + 1])
            G[i, s], S[s, s] = Ki, Si
            E_blocks.append(np.asarray(Ei))
        E = np.concatenate(E_blocks)
    else:
        G, S, E = control.lqr(Az, Bz, Qm, Rm)
    G = np.asarray(G)
    poles = np.linalg.eigvals(Az - Bz @ G)
    name = "lqr-decentralised" if decentralised else "lqr"
    info = {"gains": G, "closed_loop_poles": poles, "S": np.asarray(S), "E": np.asarray(E)}
    if sensors is None:
        return state_feedback(G, name=name), info
    return _lqr_through_sensors(design, drives, sensors, sample_rate, theta, Qm, Rm, G, decentralised, name)


def _lqr_through_sensors(
    design: ArmModel,
    drives: Sequence[Drive],
    sensors: Sensors,
    sample_rate: float,
    theta: ArrayLike | None,
    Qm: FloatArray,
    Rm: FloatArray,
    G_state: FloatArray,
    decentralised: bool,
    name: str,
) -> tuple[LinearController, dict[str, Any]]:
    """:func:`lqr` with ``sensors``: the output feedback of least cost on the sampled loop through them."""
    from ._sampled import continuous_poles, sampled_parts

    N = design.n_links
    lay = MeasurementLayout(N)
    phi, gam, Y = sampled_parts(design, drives, sensors, sample_rate, theta)
    T = measurement_transform(design)
    n2, nx, ts = T.shape[1], phi.shape[0], 1.0 / sample_rate
    Qx = np.zeros((nx, nx))
    Qx[:n2, :n2] = ts * T.T @ Qm @ T  # the weights on the true measured state z = T [q; q']
    # the initial states: unit hub offsets from the reference (a step in each reference), the arm at
    # rest and straight, the sensors' filters settled on it
    Ti = np.linalg.inv(T)
    Xp = Ti[:, lay.hub_angle]
    E = np.zeros((nx, N))
    E[:n2] = Xp
    E[n2:] = np.linalg.solve(np.eye(nx - n2) - phi[n2:, n2:], phi[n2:, :n2] @ Xp)
    X0 = E @ E.T
    mask = None
    if decentralised:
        mask = np.zeros((N, lay.size), bool)
        for i in range(N):
            mask[i, 4 * i : 4 * i + 4] = True
    # the start: the state-feedback gain on the gauges' readings (their scale divided out), its
    # deflection gains halved until the sampled loop through the sensors is stable, then without
    # them, the hub gains halved (a gain faster than the velocity filter or the sampling allows)
    defl = np.r_[lay.deflection, lay.deflection_rate]
    G0 = G_state.copy()
    G0[:, lay.deflection] /= sensors.gauge_scales(N)
    G0[:, lay.deflection_rate] /= sensors.gauge_scales(N)
    starts = [(1.0, 0.5**j) for j in range(5)] + [(0.5**j, 0.0) for j in range(11)]
    for f_all, f_defl in starts:
        Gs = f_all * G0
        Gs[:, defl] *= f_defl
        if np.abs(np.linalg.eigvals(phi - gam @ Gs @ Y)).max() < 1.0:
            break
    else:
        raise ConfigError(
            "lqr(sensors=...): neither the state-feedback gain nor its hub part down to 1/1024 of it "
            f"stabilises the sampled loop through these sensors at {sample_rate} Hz"
        )
    G, sof = output_feedback_lqr(phi, gam, Y, Qx, ts * Rm, X0, Gs, mask=mask)
    info = {
        "gains": G,
        "closed_loop_poles": continuous_poles(sof["eigenvalues"], sample_rate),
        "spectral_radius": sof["spectral_radius"],
        "cost": sof["cost"],
        "start_gains": Gs,
        "start_cost": sof["start_cost"],
        "state_feedback_gains": G_state,
        "converged": sof["converged"],
        "iterations": sof["iterations"],
    }
    return state_feedback(G, name=name), info


def _matrix(
    name: str, a: ArrayLike, rows: int | None, cols: int | None, who: str = "output_feedback_lqr"
) -> FloatArray:
    """``a`` as a finite 2-D float array of (rows, cols) (None: any), or a one-line ConfigError."""
    m = real_array(a)
    if m is None:
        raise ConfigError(f"{who}: {name} = {shown(a)}: must be a matrix of real numbers")
    want = f"({'any' if rows is None else rows}, {'any' if cols is None else cols})"
    if m.ndim != 2 or (rows is not None and m.shape[0] != rows) or (cols is not None and m.shape[1] != cols):
        raise ConfigError(f"{who}: {name} has shape {m.shape}, expected {want}")
    if not np.all(np.isfinite(m)):
        raise ConfigError(f"{who}: {name} must be finite (it has NaN or inf entries)")
    return m


#: :func:`output_feedback_lqr` calls a search converged that stopped at the cost's precision with
#: every gain's relative gradient, |dJ/dG_ij| |G0_j| / J(G0) (G0_j the start's largest gain in
#: column j), at most this (to first order, a change of 1 % of G0_j in any gain then moves J by
#: less than 1e-7 of J(G0)).
PRECISION_GTOL = 1e-5


def output_feedback_lqr(
    phi: ArrayLike,
    gamma: ArrayLike,
    Y: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    X0: ArrayLike,
    G0: ArrayLike,
    *,
    mask: ArrayLike | None = None,
    gtol: float = 1e-8,
    maxiter: int = 2000,
) -> tuple[FloatArray, dict[str, Any]]:
    """The discrete static output feedback u = -G y, y = Y x, of least quadratic cost (Levine-Athans).

    Minimises J(G) = trace(P X0), the expected cost sum_k x_k' Q x_k + u_k' R u_k
    of x_{k+1} = (phi - gamma G Y) x_k from an initial state of covariance X0,
    where P solves the Lyapunov equation P = A' P A + Q + Y' G' R G Y,
    A = phi - gamma G Y. Its gradient (Levine and Athans, IEEE TAC 15(1), 1970,
    in discrete time) is dJ/dG = 2 [(R + gamma' P gamma) G Y - gamma' P phi] L Y',
    L = A L A' + X0; scipy's BFGS descends it from the stabilising G0 (in gains
    relative to G0's column sizes and cost relative to J(G0)), and a
    trial gain whose loop is not stable costs infinity, which keeps the search
    among stable loops (the cost itself need not grow at the boundary: not if
    X0 or Q does not see the mode that leaves). With Y = I
    the optimum is the discrete LQR gain of ``control.dlqr`` whatever X0 > 0
    (``tests/test_control.py``).

    Parameters
    ----------
    phi, gamma : (nx, nx), (nx, N)
        The loop's step at zero input and its response to an input held over a step.
    Y : (ny, nx)
        What the gain sees.
    Q, R : (nx, nx), (N, N)
        Per-step state and input weights (Q >= 0, R > 0).
    X0 : (nx, nx)
        Covariance of the initial state (>= 0); the optimum depends on it
        unless Y has full column rank.
    G0 : (N, ny)
        A gain with phi - gamma G0 Y stable (spectral radius < 1).
    mask : (N, ny) of bool, optional
        The entries of G that may be non-zero (say, one block per joint); the
        rest stay 0. Default: all.

    Returns
    -------
    G : (N, ny)
    info : dict
        ``cost`` J(G), ``start_cost`` J(G0), the ``eigenvalues`` of the loop
        under G and its ``spectral_radius``, ``iterations``, ``gradient_norm`` (of J over the free
        entries, at G), ``relative_gradient`` (the largest |dJ/dG_ij| |G0_j| /
        J(G0), G0_j the start's largest gain in column j, or 1 where that is
        0), ``converged`` (BFGS met ``gtol`` on that relative gradient, or
        stopped at the cost's rounding with it below :data:`PRECISION_GTOL`)
        and scipy's ``message``.
    """
    import scipy.linalg
    import scipy.optimize

    phi = _matrix("phi", phi, None, None)
    nx = phi.shape[0]
    if phi.shape != (nx, nx):
        raise ConfigError(f"output_feedback_lqr: phi has shape {phi.shape}; it must be square")
    gamma = _matrix("gamma", gamma, nx, None)
    N = gamma.shape[1]
    Y = _matrix("Y", Y, None, nx)
    Qm, Rm, X = _matrix("Q", Q, nx, nx), _matrix("R", R, N, N), _matrix("X0", X0, nx, nx)
    G0 = _matrix("G0", G0, N, Y.shape[0])
    free = np.ones(G0.shape, bool) if mask is None else np.asarray(mask, bool)
    if free.shape != G0.shape:
        raise ConfigError(f"mask: shape {free.shape}, expected the gain's {G0.shape}")

    def unpack(g: FloatArray) -> FloatArray:
        G = np.zeros(G0.shape)
        G[free] = g
        return G

    def cost(g: FloatArray) -> tuple[float, FloatArray]:
        G = unpack(g)
        A = phi - gamma @ G @ Y
        if not np.abs(np.linalg.eigvals(A)).max() < 1.0:
            return math.inf, np.zeros_like(g)
        GY = G @ Y
        P = scipy.linalg.solve_discrete_lyapunov(A.T, Qm + GY.T @ Rm @ GY)
        L = scipy.linalg.solve_discrete_lyapunov(A, X)
        J = float(np.trace(P @ X))
        grad = 2.0 * ((Rm + gamma.T @ P @ gamma) @ GY - gamma.T @ P @ phi) @ L @ Y.T
        return J, grad[free]

    J0 = cost(G0[free])[0]
    if not math.isfinite(J0):
        raise ConfigError("output_feedback_lqr: G0 must stabilise the loop (spectral radius < 1)")
    # the search in gains relative to the start's column sizes and in cost relative to the start's,
    # so that gtol is relative and BFGS starts on a Hessian of similar scales
    col = np.abs(G0).max(axis=0)
    sc = np.broadcast_to(np.where(col > 0, col, 1.0), G0.shape)[free]

    def scaled(u: FloatArray) -> tuple[float, FloatArray]:
        J, gr = cost(u * sc)
        return J / J0, gr * sc / J0

    res = scipy.optimize.minimize(
        scaled, G0[free] / sc, jac=True, method="BFGS", options={"gtol": gtol, "maxiter": maxiter}
    )
    # BFGS's line search stops (status 2) where the cost's rounding hides the next decrease; there
    # the gradient is what says how far from stationary the gain is
    g_rel = float(np.abs(res.jac).max())
    G = unpack(res.x * sc)
    ev = np.linalg.eigvals(phi - gamma @ G @ Y)
    info = {
        "cost": float(res.fun) * J0,
        "start_cost": J0,
        "eigenvalues": ev,
        "spectral_radius": float(np.abs(ev).max()),
        "iterations": int(res.nit),
        "gradient_norm": float(np.linalg.norm(res.jac / sc)) * J0,
        "converged": bool(res.success or (res.status == 2 and g_rel <= PRECISION_GTOL)),
        "relative_gradient": g_rel,
        "message": str(res.message),
    }
    return G, info


def paper_sfc_gains() -> list[list[float]]:
    """The paper's SFC gains (Table I): G1 = [14.21, -9.18, 0.68, -0.05], G2 = [12.15, -8.67, 0.36, -0.11].

    Per link on [theta_i, alpha_i, theta_i', alpha_i'] (A/rad, A s/rad). Eq. 23 prints
    u_c = G x; read literally (positive feedback) the sampled loop is unstable on the
    identified Quanser model, while Quanser's convention u = -G (x - x_d), the one
    :func:`state_feedback` implements, is stable (``tests/test_analysis.py``, by
    :func:`flexarm.analysis.sampled_loop`).
    """
    return [[14.21, -9.18, 0.68, -0.05], [12.15, -8.67, 0.36, -0.11]]
