"""The assumed-mode Lagrangian model of a planar serial flexible arm.

:class:`ArmModel` turns an :class:`~flexarm.params.Arm` into the equations of
motion (docs/design.md, section 2; paper eq. 2)::

    M(q) q'' + c(q, q') + K q + D q' = [tau; 0],   q = [theta; delta]

with ``theta`` (N,) the joint angles (rad; theta_i is link i's hub angle
relative to link i-1's tip frame), ``delta`` the modal coordinates (m), and
``tau`` (N,) the joint torques (N m). K and D act on the modes only:
K = diag(m omega^2) and D = diag(2 zeta omega m) with the clamped-mass modes
of :mod:`flexarm.modes`. Hub friction belongs to the actuators (the
simulator), not here.

Geometric (centrifugal) stiffening is on by default
(``Arm.geometric_stiffening``, or ``ArmModel(arm, geometric_stiffening=False)``
for the classical model): M and c then also hold -V_g, the kinetic energy a
spinning arm loses to the foreshortening of its bent links, whose
d/d delta is the stiffness of the links' axial tension (derivation in
:mod:`flexarm._kernels`). At rest and undeflected both models coincide.

The heavy lifting is in :mod:`flexarm._kernels` (compiled with numba); the
methods here are the convenient NumPy face of it. A simulator calls
``flexarm._kernels.state_derivative(model.data, x, tau, workspace, dx)``
directly from compiled code.

Examples
--------
>>> import numpy as np
>>> from flexarm import ArmModel, preset
>>> model = ArmModel(preset("quanser-2dsfl"))
>>> model.n_coordinates
6
>>> M = model.mass_matrix(np.zeros(6))
>>> bool(np.allclose(M, M.T))
True
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from . import _kernels as K_
from ._checks import vector
from .errors import ConfigError, SimulationError
from .modes import LinkModes, link_modes
from .params import Arm

__all__ = ["ArmModel", "ModalAnalysis", "OUTPUTS"]

FloatArray = NDArray[np.float64]

#: Outputs a linearised model (and :meth:`ArmModel.outputs`) can report, per link.
OUTPUTS = {
    "hub_angle": "theta_i, rad",
    "tip_deflection": "w_i(l_i), m",
    "tip_deflection_angle": "alpha_i = w_i(l_i) / l_i, rad",
    "tip_angle": "y_i = theta_i + alpha_i (paper eq. 1), rad",
    "gauge_deflection_angle": "alpha_gauge_i = (l_i / 3) w_i''(0), rad (what the rig's strain gauge reports)",
    "root_strain": "eps_i = (T_i / 2) w_i''(0), - (needs the link thickness)",
}


@dataclass(frozen=True)
class ModalAnalysis:
    """Natural frequencies of the arm about one configuration.

    Attributes
    ----------
    locked_joints_hz : (n_modes,)
        Undamped frequencies with the hub angles held, Hz.
    free_joints_hz : (m,)
        Undamped frequencies with zero joint torque, Hz: the n_modes flexible
        modes and, with cables (:class:`~flexarm.params.Hub`
        ``cable_stiffness``), the arm's slow swings on them; the rigid-body
        zeros (frequencies below 1e-6 of the highest) left out.
    free_joints_shapes : (n, m)
        Mode shapes over q for the free-joint frequencies (M-orthonormal).
    eigenvalues : (2n,)
        Eigenvalues of the damped free arm (1/s), from the quadratic
        eigenvalue problem (lambda^2 M + lambda D + K) v = 0, sorted by
        imaginary part.
    damping_ratios : (n_modes,)
        -Re(lambda) / |lambda| of the damped flexible modes, matching
        ``free_joints_hz`` in order.
    """

    locked_joints_hz: FloatArray
    free_joints_hz: FloatArray
    free_joints_shapes: FloatArray
    eigenvalues: NDArray[np.complex128]
    damping_ratios: FloatArray


def _as_vector(name: str, value: ArrayLike | None, n: int, default: float = 0.0) -> FloatArray:
    """``value`` as a finite (n,) array, one number for all n, None for ``default`` everywhere."""
    return vector(name, value, n, default=default, broadcast=True)


class ArmModel:
    """Equations of motion, outputs, reduced hub dynamics and linearisation of an arm.

    Parameters
    ----------
    arm : Arm
        The physical parameters.
    geometric_stiffening : bool, optional
        Override ``arm.geometric_stiffening`` (the centrifugal stiffening of
        the links, on by default; off gives the classical assumed-mode
        model). The override is written into :attr:`arm`, so that the arm
        saved with a result (``arm.to_dict()``) names the model that made it.

    Attributes
    ----------
    arm : Arm
    modes : list of LinkModes
        Each link's clamped-mass modes with the load it carries at its tip.
    data : flexarm._kernels.ArmData
        The flat arrays the compiled kernels take.
    """

    #: A free-joint mode whose frequency is below this fraction of the highest is a rigid-body zero.
    RIGID = 1e-6

    def __init__(self, arm: Arm, *, geometric_stiffening: bool | None = None) -> None:
        if not isinstance(arm, Arm):
            raise ConfigError(f"arm = {arm!r}: must be a flexarm.Arm")
        if geometric_stiffening is not None:
            if not isinstance(geometric_stiffening, bool):
                raise ConfigError(
                    f"geometric_stiffening = {geometric_stiffening!r}: must be True, False or None"
                )
            arm = replace(arm, geometric_stiffening=geometric_stiffening)
        self.arm = arm
        loads = arm.tip_loads()
        self.modes: list[LinkModes] = [
            link_modes(ln.length, ln.mass, ln.EI, ln.modes, tip_mass=ml, tip_inertia=jl)
            for ln, (ml, jl) in zip(arm.links, loads)
        ]
        self.data = self._build_data()
        self._ws = K_.make_workspace(self.n_links, self.n_coordinates)
        ws = self._eval(None)  # the tip-frame angle rows are constant (the angles are linear in q)
        d = self.data
        #: (k N m/rad, a (n,), M0 N m) of each spring and constant moment on an angle a . q, potential
        #: (1/2) k (a . q)^2 - M0 a . q: each hub's cable on its housing's angle, and each hub's
        #: joint torque (k = 0) on its joint's angle
        self._angle_loads: list[tuple[float, FloatArray, float]] = [
            (float(d.cable_stiffness[i]), ws.tip_angle_vec[i - 1].copy(), float(d.cable_preload[i]))
            for i in range(1, self.n_links)
            if d.cable_stiffness[i] != 0.0 or d.cable_preload[i] != 0.0
        ] + [
            (0.0, np.eye(self.n_coordinates)[i], float(d.joint_preload[i]))
            for i in range(self.n_links)
            if d.joint_preload[i] != 0.0
        ]

    # ------------------------------------------------------------- sizes
    @property
    def n_links(self) -> int:
        """N, the number of links (= joints)."""
        return self.arm.n_links

    @property
    def n_modes(self) -> int:
        """Total number of modal coordinates."""
        return sum(self.arm.n_modes)

    @property
    def n_coordinates(self) -> int:
        """n = N + total modes, the length of q."""
        return self.n_links + self.n_modes

    @property
    def coordinate_names(self) -> list[str]:
        """Names of the entries of q: ``theta1..``, ``delta1_1`` (link 1, mode 1), ..."""
        names = [f"theta{i + 1}" for i in range(self.n_links)]
        for i, k in enumerate(self.arm.n_modes):
            names += [f"delta{i + 1}_{j + 1}" for j in range(k)]
        return names

    def mode_slice(self, link: int) -> slice:
        """Slice of q holding link ``link``'s (0-based) modal coordinates."""
        o = int(self.data.offset[link])
        return slice(o, o + int(self.data.n_modes[link]))

    def _build_data(self) -> K_.ArmData:
        arm = self.arm
        N = arm.n_links
        P = max(1, max(arm.n_modes))
        nm = np.array(arm.n_modes, dtype=np.int64)
        offset = np.zeros(N, dtype=np.int64)
        offset[:] = N + np.concatenate([[0], np.cumsum(nm)[:-1]])
        n = N + int(nm.sum())
        phi_tip, dphi_tip, ddphi, v, w = (np.zeros((N, P)) for _ in range(5))
        mphi, gspin, gbase = (np.zeros((N, P, P)) for _ in range(3))
        spin, base = self._tension_polynomials()
        stiff, damp = np.zeros(n), np.zeros(n)
        for i, (ln, md) in enumerate(zip(arm.links, self.modes)):
            k = md.n
            phi_tip[i, :k], dphi_tip[i, :k], ddphi[i, :k] = md.phi_tip, md.dphi_tip, md.ddphi_root
            v[i, :k], w[i, :k], mphi[i, :k, :k] = md.v, md.w, md.mass_matrix
            if arm.geometric_stiffening and k:
                gspin[i, :k, :k] = md.tension_matrix(spin[i])
                gbase[i, :k, :k] = md.tension_matrix(base[i])
            sl = slice(offset[i], offset[i] + k)
            stiff[sl] = md.stiffness
            damp[sl] = 2.0 * np.array(ln.mode_damping_ratios) * md.omega * md.mass
        active = np.zeros((N, n), dtype=np.int64)
        n_active = np.zeros(N, dtype=np.int64)
        for i in range(N):
            cols = list(range(i + 1)) + [int(offset[k]) + j for k in range(i) for j in range(int(nm[k]))]
            cols.sort()
            active[i, : len(cols)] = cols
            n_active[i] = len(cols)
        L = np.array([ln.length for ln in arm.links])
        m = np.array([ln.mass for ln in arm.links])
        return K_.ArmData(
            n_modes=nm,
            offset=offset,
            length=L,
            mass=m,
            first_moment=m * L / 2.0,
            second_moment=m * L**2 / 3.0,
            phi_tip=phi_tip,
            dphi_tip=dphi_tip,
            ddphi_root=ddphi,
            v=v,
            w=w,
            mphi=mphi,
            gspin=gspin,
            gbase=gbase,
            stiffening=bool(arm.geometric_stiffening),
            stiffness=stiff,
            damping=damp,
            active=active,
            n_active=n_active,
            hub_inertia=np.array([h.inertia for h in arm.hubs]),
            hub_mass=np.array([h.mass for h in arm.hubs]),
            housing_inertia=np.array([h.housing_inertia for h in arm.hubs]),
            rotor_inertia=np.array([h.rotor_inertia for h in arm.hubs]),
            payload_mass=float(arm.payload.mass),
            payload_inertia=float(arm.payload.inertia),
            cable_stiffness=np.array([h.cable_stiffness for h in arm.hubs]),
            cable_preload=np.array([h.cable_preload for h in arm.hubs]),
            joint_preload=np.array([h.joint_preload for h in arm.hubs]),
        )

    def _tension_polynomials(self) -> tuple[list[tuple[float, ...]], list[tuple[float, ...]]]:
        """Coefficients (p_0, p_1, p_2) of each link's axial tension shapes, x from the root in m.

        Link i spinning at its root rate omega_i, with everything outboard rigid,
        straight and turning with it (the load of its clamped-mass modes), is
        pulled at x by omega_i^2 P_spin(x), with

            P_spin(x) = rho (l^2 - x^2) / 2 + M_L l + S_L    (kg m)

        (M_L the outboard mass, S_L its first moment about the tip along the
        straight chain); the centripetal acceleration of its root,
        pull = sum_{k<i} omega_k^2 l_k cos(phi_i - phi_k) along e_r, adds
        pull P_base(x) with P_base(x) = rho (l - x) + M_L (kg).
        """
        arm = self.arm
        N = arm.n_links
        spin: list[tuple[float, ...]] = []
        base: list[tuple[float, ...]] = []
        for i, ((ml, _), ln) in enumerate(zip(arm.tip_loads(), arm.links)):
            s_l, r = 0.0, 0.0
            for k in range(i + 1, N):
                lk = arm.links[k].length
                s_l += arm.hubs[k].mass * r + arm.links[k].mass * (r + lk / 2.0)
                r += lk
            s_l += arm.payload.mass * r
            rho, L = ln.mass / ln.length, ln.length
            spin.append((rho * L**2 / 2.0 + ml * L + s_l, 0.0, -rho / 2.0))
            base.append((rho * L + ml, -rho))
        return spin, base

    # ------------------------------------------------------------- dynamics
    def _q(self, q: ArrayLike | None, name: str = "q") -> FloatArray:
        return _as_vector(name, q, self.n_coordinates)

    def _eval(self, q: ArrayLike | None, qd: ArrayLike | None = None) -> K_.Workspace:
        ws = self._ws
        K_.mass_and_bias(
            self.data,
            self._q(q),
            self._q(qd, "qd"),
            ws.M,
            ws.c,
            ws.tip_J,
            ws.tip_gamma,
            ws.tip_pos,
            ws.tip_angle_vec,
            ws.scratch,
        )
        return ws

    def mass_matrix(self, q: ArrayLike | None = None) -> FloatArray:
        """M(q), shape (n, n), symmetric positive definite (kg m^2, kg m, kg by block)."""
        return self._eval(q).M.copy()

    def bias(self, q: ArrayLike | None, qd: ArrayLike | None) -> FloatArray:
        """c(q, q'): Coriolis and centrifugal terms, shape (n,) (N m for joints, N for modes)."""
        return self._eval(q, qd).c.copy()

    def coriolis_matrix(self, q: ArrayLike | None, qd: ArrayLike | None) -> FloatArray:
        """C(q, q') with the Christoffel symbols of M, so c = C q' and M' - 2C is skew.

        c is a quadratic form in q', c_k = sum_ij Gamma_kij q'_i q'_j with Gamma
        symmetric in (i, j): Gamma is recovered exactly from c by polarisation,
        and C_kj = sum_i Gamma_kij q'_i.
        """
        qv = self._q(q)
        qdv = self._q(qd, "qd")
        n = self.n_coordinates
        eye = np.eye(n)
        base = [self.bias(qv, eye[i]) for i in range(n)]
        C = np.zeros((n, n))
        for j in range(n):
            for i in range(n):
                if qdv[i] == 0.0:
                    continue
                gamma_ij = 0.5 * (self.bias(qv, eye[i] + eye[j]) - base[i] - base[j]) if i != j else base[i]
                C[:, j] += gamma_ij * qdv[i]
        return C

    def stiffness_matrix(self) -> FloatArray:
        """K, shape (n, n): diag(m omega^2) on the modes, 0 on the joints, N/m; plus the cables.

        A cable spring k on hub i's housing (:class:`~flexarm.params.Hub`), whose
        absolute angle is a . q, adds k a a^T (its preload, and a hub's
        ``joint_preload``, add the constant force of :meth:`elastic_force`, not a
        stiffness).
        """
        K = np.diag(self.data.stiffness)
        for k, a, _ in self._angle_loads:
            K += k * np.outer(a, a)
        return K

    def elastic_force(self, q: ArrayLike | None) -> FloatArray:
        """dV/dq at q, (n,): K q minus the cables' preloads M0 a and the hubs' joint torques, the
        generalised elastic force."""
        qv = self._q(q)
        f = self.data.stiffness * qv
        for k, a, m0 in self._angle_loads:
            f = f + (k * (a @ qv) - m0) * a
        return f

    def damping_matrix(self) -> FloatArray:
        """D, shape (n, n): diag(2 zeta omega m) on the modes, 0 on the joints, N s/m."""
        return np.diag(self.data.damping)

    def accelerations(
        self, q: ArrayLike | None, qd: ArrayLike | None = None, tau: ArrayLike | None = None
    ) -> FloatArray:
        """q'' (n,) from the equations of motion, given joint torques ``tau`` (N,), N m."""
        out = np.empty(self.n_coordinates)
        K_.accelerations(
            self.data, self._q(q), self._q(qd, "qd"), _as_vector("tau", tau, self.n_links), self._ws, out
        )
        return out

    def accelerations_series(self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike) -> FloatArray:
        """q'' (m, n) at m states: rows of q, qd (m, n) under joint torques tau (m, N), N m."""
        Q = np.ascontiguousarray(q, dtype=float)
        QD = np.ascontiguousarray(qd, dtype=float)
        T = np.ascontiguousarray(tau, dtype=float)
        m, n = Q.shape[0], self.n_coordinates
        if Q.shape != (m, n) or QD.shape != (m, n) or T.shape != (m, self.n_links):
            raise ConfigError(
                f"accelerations_series: shapes q {Q.shape}, qd {QD.shape}, tau {T.shape}; "
                f"expected ({m}, {n}), ({m}, {n}), ({m}, {self.n_links})"
            )
        out = np.empty((m, n))
        K_.accelerations_series(self.data, Q, QD, T, self._ws, out)
        return out

    def state_derivative(self, x: ArrayLike, tau: ArrayLike | None = None) -> FloatArray:
        """dx/dt (2n,) for the state x = [q; q'] (2n,) and joint torques tau (N,), N m."""
        xv = _as_vector("x", x, 2 * self.n_coordinates)
        out = np.empty_like(xv)
        K_.state_derivative(self.data, xv, _as_vector("tau", tau, self.n_links), self._ws, out)
        return out

    def energy(self, q: ArrayLike | None, qd: ArrayLike | None) -> tuple[float, float]:
        """(kinetic, potential) energy, J; their sum is conserved by the undamped, unforced arm.

        Kinetic = (1/2) q'^T M(q) q'. With geometric stiffening it includes
        -V_g, the kinetic energy the arm loses to the foreshortening of its
        bent links (to second order in the deflections; docs/design.md,
        section 2, and :mod:`flexarm._kernels`). Potential = (1/2) sum int
        EI w''^2 = (1/2) q^T K_links q, plus (1/2) k phi^2 - M0 phi for each
        cable (phi = a . q its housing's angle; :meth:`stiffness_matrix`) and
        -tau theta_i for each hub's ``joint_preload`` tau.
        """
        qv, qdv = self._q(q), self._q(qd, "qd")
        M = self.mass_matrix(qv)
        pot = 0.5 * float(np.sum(self.data.stiffness * qv**2))
        for k, a, m0 in self._angle_loads:
            phi = float(a @ qv)
            pot += 0.5 * k * phi**2 - m0 * phi
        return 0.5 * float(qdv @ M @ qdv), pot

    def reduced_hub_dynamics(
        self, q: ArrayLike | None, qd: ArrayLike | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """P(q) and h(q, q') of P theta'' + h = tau (paper eqs. 4-8), exactly.

        P = M11 - M12 M22^-1 M21 (Schur complement) and
        h = c1 + f1 - M12 M22^-1 (c2 + f2 + D delta'), f the elastic force
        (:meth:`elastic_force`: K delta on the modes, the cables' on both, and
        minus the hubs' ``joint_preload`` on the joints), so
        that the joint accelerations of the full model satisfy P theta'' + h = tau.

        Returns
        -------
        P : (N, N), kg m^2
        h : (N,), N m
        """
        qv, qdv = self._q(q), self._q(qd, "qd")
        ws = self._eval(qv, qdv)
        N = self.n_links
        M, c = ws.M, ws.c
        M11, M12, M22 = M[:N, :N], M[:N, N:], M[N:, N:]
        fe = self.elastic_force(qv)
        if self.n_modes == 0:
            return M11.copy(), c[:N] + fe[:N]
        g2 = c[N:] + fe[N:] + self.data.damping[N:] * qdv[N:]
        X = np.linalg.solve(M22, np.column_stack([M12.T, g2]))
        return M11 - M12 @ X[:, :N], c[:N] + fe[:N] - M12 @ X[:, N]

    # ------------------------------------------------------------- outputs
    def outputs(
        self, q: ArrayLike | None, qd: ArrayLike | None = None, qdd: ArrayLike | None = None
    ) -> dict[str, FloatArray]:
        """Physical outputs of docs/design.md, section 2, at one state.

        Parameters
        ----------
        q, qd : (n,)
            Coordinates and velocities.
        qdd : (n,), optional
            Accelerations; with them the tip accelerations are returned.

        Returns
        -------
        dict of arrays, one entry per link unless noted:
            ``hub_angle`` (rad), ``tip_deflection`` (m),
            ``tip_deflection_angle`` (rad), ``tip_angle`` (rad),
            ``gauge_deflection_angle`` (rad), ``root_strain`` (- ; only when
            every link has a thickness), ``tip_position`` (N, 2) m,
            ``tip_velocity`` (N, 2) m/s, and with ``qdd``:
            ``tip_acceleration`` (N, 2) m/s^2 and ``tip_angle_acceleration``
            (rad/s^2, of y_i).
        """
        qv, qdv = self._q(q), self._q(qd, "qd")
        ws = self._eval(qv, qdv)
        N = self.n_links
        d = self.data
        defl, curv = np.zeros(N), np.zeros(N)
        for i in range(N):
            sl = self.mode_slice(i)
            k = sl.stop - sl.start
            defl[i] = d.phi_tip[i, :k] @ qv[sl]
            curv[i] = d.ddphi_root[i, :k] @ qv[sl]
        alpha = defl / d.length
        out: dict[str, FloatArray] = {
            "hub_angle": qv[:N].copy(),
            "tip_deflection": defl,
            "tip_deflection_angle": alpha,
            "tip_angle": qv[:N] + alpha,
            "gauge_deflection_angle": d.length / 3.0 * curv,
            "tip_position": ws.tip_pos.copy(),
            "tip_velocity": np.einsum("ikn,n->ik", ws.tip_J, qdv),
        }
        thick = [ln.thickness for ln in self.arm.links]
        if all(t is not None for t in thick):
            out["root_strain"] = np.array(thick, dtype=float) / 2.0 * curv
        if qdd is not None:
            qddv = self._q(qdd, "qdd")
            out["tip_acceleration"] = np.einsum("ikn,n->ik", ws.tip_J, qddv) + ws.tip_gamma
            acc = qddv[:N].copy()
            for i in range(N):
                sl = self.mode_slice(i)
                acc[i] += d.phi_tip[i, : sl.stop - sl.start] @ qddv[sl] / d.length[i]
            out["tip_angle_acceleration"] = acc
        return out

    def output_matrix(
        self, outputs: Sequence[str] = ("hub_angle", "tip_deflection_angle")
    ) -> tuple[FloatArray, list[str]]:
        """Rows over q that give linear outputs, and their names.

        Every output of :data:`OUTPUTS` is linear in q. Returns ``C_q`` of
        shape (N * len(outputs), n) and the output names (``hub_angle1``, ...).
        """
        N, n, d = self.n_links, self.n_coordinates, self.data
        rows, names = [], []
        for name in outputs:
            if name not in OUTPUTS:
                from .errors import unknown_choice

                raise unknown_choice("output", name, OUTPUTS)
            for i in range(N):
                r = np.zeros(n)
                sl = self.mode_slice(i)
                k = sl.stop - sl.start
                if name in ("hub_angle", "tip_angle"):
                    r[i] = 1.0
                if name in ("tip_deflection_angle", "tip_angle"):
                    r[sl] += d.phi_tip[i, :k] / d.length[i]
                elif name == "tip_deflection":
                    r[sl] = d.phi_tip[i, :k]
                elif name == "gauge_deflection_angle":
                    r[sl] = d.length[i] / 3.0 * d.ddphi_root[i, :k]
                elif name == "root_strain":
                    t = self.arm.links[i].thickness
                    if t is None:
                        raise ConfigError(f"links[{i}].thickness is not set: root_strain needs it (m)")
                    r[sl] = t / 2.0 * d.ddphi_root[i, :k]
                rows.append(r)
                names.append(f"{name}{i + 1}")
        return np.array(rows).reshape(len(rows), n), names

    # ------------------------------------------------------------- linearisation
    def configuration(self, theta: ArrayLike | None = None) -> FloatArray:
        """q (n,) for joint angles ``theta`` (N,) rad and undeflected links."""
        q = np.zeros(self.n_coordinates)
        q[: self.n_links] = _as_vector("theta", theta, self.n_links)
        return q

    def rest_configuration(self, theta: ArrayLike | None = None) -> FloatArray:
        """q (n,) at rest with the joints held at ``theta`` (N,) rad: links bent only by the cables.

        The modal rows of the elastic force vanish: K22 delta = -f2(theta, 0)
        (:meth:`elastic_force` is affine in q). Without cables the links are
        straight and this is :meth:`configuration` exactly.
        """
        q = self.configuration(theta)
        N = self.n_links
        if self._angle_loads and self.n_modes:
            K = self.stiffness_matrix()
            q[N:] = np.linalg.solve(K[N:, N:], -self.elastic_force(q)[N:])
        return q

    def linear_matrices(
        self, theta: ArrayLike | None = None, outputs: Sequence[str] = ("hub_angle", "tip_deflection_angle")
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(A, B, C, D) about the equilibrium at joint angles ``theta`` (paper eq. 3).

        With no gravity every configuration with straight links, at rest and
        with zero torque, is an equilibrium; there c and its derivatives vanish
        (c is quadratic in q') and so does the term of dM/dq, leaving::

            A = [[0, I], [-M^-1 K, -M^-1 D]],  B = [[0], [M^-1 [I; 0]]]

        K is :meth:`stiffness_matrix`, cable springs included; a cable that is
        not relaxed at ``theta``, or a hub's ``joint_preload``, also pushes with
        a constant force, which is not part of (A, B): the matrices are then
        those of the motion about a point held there by that force.

        Parameters
        ----------
        theta : (N,), optional
            Joint angles of the equilibrium, rad (default 0).
        outputs : sequence of str
            Names from :data:`OUTPUTS`, each giving N rows of C.

        Returns
        -------
        A : (2n, 2n), 1/s and 1/s^2
            On the state x = [q; q'] (q = [theta (rad); delta (m)]).
        B : (2n, N)
            Per N m of joint torque tau.
        C : (N * len(outputs), 2n)
            ``[C_q, 0]`` with C_q from :meth:`output_matrix`.
        D : (N * len(outputs), N)
            Zero.

        See Also
        --------
        linearize : the same system as a named ``control.StateSpace``.
        """
        q0 = self.configuration(theta)
        n, N = self.n_coordinates, self.n_links
        M = self.mass_matrix(q0)
        Minv_K = np.linalg.solve(
            M, np.column_stack([self.stiffness_matrix(), self.damping_matrix(), np.eye(n)[:, :N]])
        )
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -Minv_K[:, :n]
        A[n:, n:] = -Minv_K[:, n : 2 * n]
        B = np.zeros((2 * n, N))
        B[n:] = Minv_K[:, 2 * n :]
        Cq, _ = self.output_matrix(outputs)
        C = np.hstack([Cq, np.zeros_like(Cq)])
        return A, B, C, np.zeros((C.shape[0], N))

    def linearize(
        self, theta: ArrayLike | None = None, outputs: Sequence[str] = ("hub_angle", "tip_deflection_angle")
    ) -> Any:
        """The linearisation about joint angles ``theta`` as a named continuous ``control.StateSpace``.

        The matrices are those of :meth:`linear_matrices`, with python-control
        labels (``sys.state_labels`` etc.):

        * states ``theta1 .. thetaN`` (rad), the modal coordinates (m, named
          as :attr:`coordinate_names`), then each with ``_dot`` (rad/s, m/s);
        * inputs ``tau1 .. tauN``, the joint torques, N m;
        * outputs as :meth:`output_matrix` names them (``hub_angle1`` rad,
          ``tip_deflection_angle1`` rad, ``tip_deflection1`` m, ...; units in
          :data:`OUTPUTS`).

        Parameters
        ----------
        theta : (N,), optional
            Joint angles of the equilibrium, rad (default 0).
        outputs : sequence of str
            Names from :data:`OUTPUTS`.

        Returns
        -------
        control.StateSpace
            Continuous (dt = 0), named after the arm.
        """
        import control

        A, B, C, D = self.linear_matrices(theta, outputs)
        names = self.coordinate_names
        _, out_names = self.output_matrix(outputs)
        return control.ss(
            A,
            B,
            C,
            D,
            states=names + [f"{s}_dot" for s in names],
            inputs=[f"tau{i + 1}" for i in range(self.n_links)],
            outputs=out_names,
            name=self.arm.name,
        )

    #: Alias of :meth:`linearize` (the name used before python-control's naming was adopted).
    state_space = linearize

    def modal_analysis(self, theta: ArrayLike | None = None) -> ModalAnalysis:
        """Natural frequencies about joint angles ``theta`` (rad), joints locked and free.

        Solved as symmetric generalised eigenproblems on (K, M) (undamped) and
        as the quadratic pencil (lambda^2 M + lambda D + K) for the damped
        eigenvalues: no inverse of M is formed, so this is a check on
        :meth:`linear_matrices` as well as a result.
        """
        q0 = self.configuration(theta)
        M = self.mass_matrix(q0)
        Kf, Df = self.stiffness_matrix(), self.damping_matrix()
        N, n = self.n_links, self.n_coordinates
        try:
            if self.n_modes:
                lam_locked = scipy.linalg.eigh(Kf[N:, N:], M[N:, N:], eigvals_only=True)
            else:
                lam_locked = np.zeros(0)
            lam, vec = scipy.linalg.eigh(Kf, M)
        except np.linalg.LinAlgError:
            # an arm whose inertias span more decades than double precision holds (say a 1 ug link
            # carrying a 1e6 kg m^2 payload): M is singular to working precision
            cond = np.linalg.cond(M)
            raise SimulationError(
                f"modal analysis of arm {self.arm.name!r}: its mass matrix is singular to working "
                f"precision (condition number {cond:.1e}); bring its masses and inertias "
                "within a few decades of each other"
            ) from None
        # rigid-body modes: lambda = 0 to round-off (N of them without cables; a cable turns one into
        # a slow swing); "zero" is a frequency below RIGID of the highest, in both problems below
        order = np.argsort(lam)
        lam, vec = lam[order], vec[:, order]
        flexible = lam > self.RIGID**2 * max(float(lam[-1]), 0.0)
        lam, vec = lam[flexible], vec[:, flexible]
        Z, I_ = np.zeros((n, n)), np.eye(n)
        ev = scipy.linalg.eig(np.block([[Z, I_], [-Kf, -Df]]), np.block([[I_, Z], [Z, M]]), right=False)
        ev = ev[np.argsort(ev.imag, kind="stable")]
        # oscillating modes: upper half-plane, sorted by frequency
        upper = ev[ev.imag > self.RIGID * max(1e-300, float(np.max(np.abs(ev))))]
        upper = upper[np.argsort(np.abs(upper))]
        zeta = -upper.real / np.abs(upper) if upper.size else np.zeros(0)
        return ModalAnalysis(
            locked_joints_hz=np.sqrt(np.clip(lam_locked, 0, None)) / (2 * np.pi),
            free_joints_hz=np.sqrt(np.clip(lam, 0, None)) / (2 * np.pi),
            free_joints_shapes=vec,
            eigenvalues=ev,
            damping_ratios=zeta,
        )
