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

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError
from .hardware import Drive
from .measurement import MeasurementLayout
from .model import ArmModel

__all__ = [
    "CompiledObserverLoop",
    "Controller",
    "LinearController",
    "lqr",
    "measured_state_model",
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
    G = np.asarray(gains, dtype=float)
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


def open_loop(n_joints: int) -> LinearController:
    """Open loop: the commanded current (A) *is* the reference signal passed to the simulator."""
    N = int(n_joints)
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
) -> tuple[LinearController, dict[str, Any]]:
    """LQR state feedback designed with python-control on the linearised design model.

    The design model (1 mode per link) is linearised about ``theta`` (rad),
    its input turned into current through each drive's Ktg, and its state
    mapped to the measured [theta_i, alpha_i, theta_i', alpha_i'].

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
        still reported.

    Returns
    -------
    controller : LinearController
    info : dict
        ``gains`` (N, 4N), ``closed_loop_poles`` of the linearised design model (1/s),
        and python-control's ``S`` (4N, 4N), the Riccati solution, and ``E``
        (4N,), the closed-loop eigenvalues of the design (1/s). Decentralised:
        ``S`` is block diagonal (one 4 x 4 block per link) and ``E`` lists each
        link's block in turn, coupling ignored; ``closed_loop_poles`` has it.
    """
    import control

    N = design.n_links
    Az, Bz = measured_state_model(design, drives, theta)
    Qm = np.diag(np.tile([1 / 0.05**2, 1 / 0.01**2, 1.0, 1.0], N)) if Q is None else np.asarray(Q, float)
    Rm = np.diag(np.full(N, 1 / 0.5**2)) if R is None else np.asarray(R, float)
    if Qm.shape != (4 * N, 4 * N) or Rm.shape != (N, N):
        raise ConfigError(
            f"Q: shape {Qm.shape} (expected {(4 * N, 4 * N)}); R: shape {Rm.shape} (expected {(N, N)})"
        )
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
    return state_feedback(G, name=name), info


def paper_sfc_gains() -> list[list[float]]:
    """The paper's SFC gains (Table I): G1 = [14.21, -9.18, 0.68, -0.05], G2 = [12.15, -8.67, 0.36, -0.11].

    Per link on [theta_i, alpha_i, theta_i', alpha_i'] (A/rad, A s/rad). Eq. 23 prints
    u_c = G x; read literally (positive feedback) the sampled loop is unstable on the
    identified Quanser model, while Quanser's convention u = -G (x - x_d), the one
    :func:`state_feedback` implements, is stable (``tests/test_analysis.py``, by
    :func:`flexarm.analysis.sampled_loop`).
    """
    return [[14.21, -9.18, 0.68, -0.05], [12.15, -8.67, 0.36, -0.11]]
