"""Independent derivations used as test oracles.

:func:`symbolic_lagrange` derives M(q) and c(q, q') from the kinetic
energy with sympy, by a route that shares nothing with
``flexarm._kernels`` but the mode shapes: the position of a generic point of
each link is written from the kinematics alone, T = (1/2) |r'|^2 is
differentiated symbolically (Lagrange's equations), and the link's
contribution is integrated over its length by Gauss quadrature of the
*mode-shape values* (no modal integrals, no Jacobian recursion).

:func:`rayleigh_ritz_frequencies` computes a loaded link's natural
frequencies by Rayleigh-Ritz on polynomial trial functions, a route that
shares nothing with :mod:`flexarm.modes`.

With geometric stiffening (``arm.geometric_stiffening``) the Lagrangian also
holds the kinetic energy lost to foreshortening, -V_g, written point by point
as -(1/2) w'(x)^2 P(x) with the tension P built here from the mass points
outboard of x (their distances from the link's root along the straight
chain) and the rates of the symbolic kinematics: the same modelling choice as
the kernels (docs/design.md, section 2), by another route (slope values at
the quadrature points, symbolic differentiation, no tension polynomials or
modal integrals).

:func:`locked_chain_modes` computes the first modes of a two-link arm with
both joints held by finite elements (Hermite cubic beams, the hub and payload
as rigid bodies at the strips' ends): a route that shares nothing with
:mod:`flexarm.modes` or ``flexarm._kernels`` (no assumed modes, no modal
integrals), for the frequencies and the gauges' ratio in each mode.

:func:`lugre_bristles_in_rk4` runs the simulator with the LuGre bristle
states taken through the RK4 stages like the rest of the state (the scheme
before the kernel's frozen-rate bristle step): at many substeps, the reference
that step converges to.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import sympy as sp

from flexarm import ArmModel
from flexarm._simkernel import LUGRE_IN_RK4

Oracle = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def _lagrange_terms(T: sp.Expr, q: list[sp.Symbol], qd: list[sp.Symbol]):
    n = len(q)
    grad_qd = [sp.diff(T, v) for v in qd]
    M = sp.Matrix(n, n, lambda a, b: sp.diff(grad_qd[a], qd[b]))
    c = sp.Matrix(
        [sum(sp.diff(grad_qd[a], q[k]) * qd[k] for k in range(n)) - sp.diff(T, q[a]) for a in range(n)]
    )
    return M, c


def symbolic_lagrange(model: ArmModel, nquad: int = 48) -> Oracle:
    """A function (q, qd) -> (M, c) from a symbolic Lagrangian derivation."""
    arm = model.arm
    N = arm.n_links
    n = model.n_coordinates
    q = list(sp.symbols(f"q0:{n}", real=True))
    qd = list(sp.symbols(f"qd0:{n}", real=True))
    xs = sp.Symbol("x", real=True)

    def rot(a):
        return sp.Matrix([[sp.cos(a), -sp.sin(a)], [sp.sin(a), sp.cos(a)]])

    def vel(r):
        return sp.Matrix([sum(sp.diff(r[k], q[j]) * qd[j] for j in range(n)) for k in range(2)])

    def omega(angle):
        return sum(sp.diff(angle, q[j]) * qd[j] for j in range(n))

    lumped = sp.Integer(0)
    per_link = []  # (lambdified point terms, F symbols, LinkModes)
    p = sp.Matrix([0, 0])
    tip_angle = sp.Integer(0)  # angle of the previous link's tip frame
    roots: list[sp.Expr] = []  # each earlier link's root angle
    for i in range(N):
        hub = arm.hubs[i]
        md = model.modes[i]
        sl = model.mode_slice(i)
        delta = q[sl]
        # housing of hub i: previous tip frame; hub i: link i's root frame; hub mass at p_i
        lumped += sp.Rational(1, 2) * hub.housing_inertia * omega(tip_angle) ** 2
        root = tip_angle + q[i]
        lumped += sp.Rational(1, 2) * hub.inertia * omega(root) ** 2
        lumped += sp.Rational(1, 2) * hub.rotor_inertia * qd[i] ** 2
        v = vel(p)
        lumped += sp.Rational(1, 2) * hub.mass * (v.T * v)[0]
        F = list(sp.symbols(f"F{i}_0:{md.n}", real=True))
        dF = list(sp.symbols(f"dF{i}_0:{md.n}", real=True))
        w = sum((F[j] * delta[j] for j in range(md.n)), sp.Integer(0))
        r = p + rot(root) * sp.Matrix([xs, w])
        vr = vel(r)
        Tpt = sp.Rational(1, 2) * (vr.T * vr)[0]
        if arm.geometric_stiffening:
            link = arm.links[i]
            rho = link.mass / link.length
            # outboard point masses and their distances from link i's root, along the straight chain
            pts, dist = [], link.length
            for k in range(i + 1, N):
                lk, mk = arm.links[k].length, arm.links[k].mass
                pts.append((arm.hubs[k].mass, dist))
                pts += [(mk * wg_k, dist + lk * xg_k) for xg_k, wg_k in _unit_gauss(8)]
                dist += lk
            pts.append((arm.payload.mass, dist))
            m_out = sum(mb for mb, _ in pts)
            # spin: the beam beyond x and every outboard point turn at omega_i about the root
            p_spin = rho * (link.length**2 - xs**2) / 2 + sum(mb * db for mb, db in pts)
            # root pull: the straight inboard links turning at their own rates
            pull = sum(
                (omega(roots[k]) ** 2 * arm.links[k].length * sp.cos(root - roots[k]) for k in range(i)),
                sp.Integer(0),
            )
            p_base = rho * (link.length - xs) + m_out
            slope = sum((dF[j] * delta[j] for j in range(md.n)), sp.Integer(0))
            Tpt -= sp.Rational(1, 2) * slope**2 * (omega(root) ** 2 * p_spin + pull * p_base) / rho
        roots.append(root)
        flat = [e for t in _lagrange_terms(Tpt, q, qd) for e in t]
        fn = sp.lambdify([q, qd, xs, F, dF], flat, "numpy", cse=True)
        per_link.append((fn, md, arm.links[i]))
        wl = sum((float(md.phi_tip[j]) * delta[j] for j in range(md.n)), sp.Integer(0))
        p = p + rot(root) * sp.Matrix([arm.links[i].length, wl])
        tip_angle = root + sum((float(md.dphi_tip[j]) * delta[j] for j in range(md.n)), sp.Integer(0))
    v = vel(p)
    lumped += sp.Rational(1, 2) * arm.payload.mass * (v.T * v)[0]
    lumped += sp.Rational(1, 2) * arm.payload.inertia * omega(tip_angle) ** 2
    lumped_fn = sp.lambdify([q, qd], _lagrange_terms(lumped, q, qd), "numpy")

    xg, wg = np.polynomial.legendre.leggauss(nquad)

    def evaluate(qv: np.ndarray, qdv: np.ndarray):
        M, c = (np.array(t, dtype=float) for t in lumped_fn(list(qv), list(qdv)))
        c = c.reshape(-1)
        for fn, md, link in per_link:
            L = link.length
            rho = link.mass / L
            xq = 0.5 * L * (xg + 1.0)
            wq = 0.5 * L * wg * rho
            shapes = md.shape(xq)
            slopes = md.shape(xq, 1)
            # all quadrature points at once: each entry broadcast over the points
            vals = fn(list(qv), list(qdv), xq, list(shapes.T), list(slopes.T))
            integ = np.array([wq @ np.broadcast_to(np.asarray(e, dtype=float), xq.shape) for e in vals])
            M += integ[: n * n].reshape(n, n)
            c += integ[n * n :]
        return M, c

    return evaluate


def _unit_gauss(k: int) -> list[tuple[float, float]]:
    """Gauss-Legendre points and weights on [0, 1] (they sum to 1)."""
    x, w = np.polynomial.legendre.leggauss(k)
    return [(0.5 * (xi + 1.0), 0.5 * wi) for xi, wi in zip(x, w)]


def rigid_two_link(arm, theta2: float, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Textbook rigid two-link planar arm (uniform rods; Spong, Hutchinson & Vidyasagar, ch. 7).

    Link i is a uniform rod (centre of mass at l_i / 2, central inertia
    m l^2 / 12); hub 2's mass sits at l_1, its inertia turns with theta1 +
    theta2 and its housing with theta1; rotor inertias act on the relative
    joint rates; the payload is at l_2.
    """
    (L1, L2), (m1, m2) = [ln.length for ln in arm.links], [ln.mass for ln in arm.links]
    Ih1, Ih2 = arm.hubs[0].inertia, arm.hubs[1].inertia
    mh2, Jh2 = arm.hubs[1].mass, arm.hubs[1].housing_inertia
    mp, Jp = arm.payload.mass, arm.payload.inertia
    lc2 = L2 / 2
    I1 = m1 * L1**2 / 3  # rod 1 about the base
    I2c = m2 * L2**2 / 12
    c2 = np.cos(theta2)
    M11 = (
        Ih1
        + Jh2
        + I1
        + mh2 * L1**2
        + Ih2
        + I2c
        + m2 * (L1**2 + lc2**2 + 2 * L1 * lc2 * c2)
        + Jp
        + mp * (L1**2 + L2**2 + 2 * L1 * L2 * c2)
    )
    M12 = Ih2 + I2c + m2 * (lc2**2 + L1 * lc2 * c2) + Jp + mp * (L2**2 + L1 * L2 * c2)
    M22 = Ih2 + I2c + m2 * lc2**2 + Jp + mp * L2**2
    # reflected rotors on the relative joint angles: (1/2) J_r theta_i'^2
    M11 += arm.hubs[0].rotor_inertia
    M22 += arm.hubs[1].rotor_inertia
    H = (m2 * L1 * lc2 + mp * L1 * L2) * np.sin(theta2)
    c = np.array([-H * (2 * qd[0] * qd[1] + qd[1] ** 2), H * qd[0] ** 2])
    return np.array([[M11, M12], [M12, M22]]), c


def rayleigh_ritz_frequencies(
    length: float, mass: float, EI: float, tip_mass: float, tip_inertia: float, n_functions: int
) -> np.ndarray:
    """Natural frequencies (rad/s), shape (n_functions,), of a clamped beam with a tip mass and inertia,
    by Rayleigh-Ritz.

    Shares nothing with :mod:`flexarm.modes` (no frequency equation, no
    root finding). The trial functions are polynomials in xi = x / l whose
    second derivatives are the orthonormal shifted Legendre polynomials,
    psi_k''(xi) = sqrt(2k + 1) P_k(2 xi - 1), integrated twice from the
    root so that psi_k(0) = psi_k'(0) = 0 (the clamp). They span the same
    space as the monomials xi^2 .. xi^(n+1), but the stiffness matrix is
    exactly (EI / l^3) times the identity and the mass matrix is well
    conditioned (~6e6 for 10 functions against ~3e17 for the monomials,
    whose Cholesky factorisation fails on some OpenBLAS kernels). The
    problem K a = omega^2 M a is then the symmetric eigenproblem of M alone,
    omega_i^2 = (EI / l^3) / mu_i, with no factorisation of an
    ill-conditioned matrix.

    The mass matrix is m int_0^1 psi_j psi_k dxi (Gauss-Legendre with
    n + 2 points: exact for these degree-2(n+1) polynomials) plus the tip
    load, M_L psi_j(1) psi_k(1) + (J_L / l^2) psi_j'(1) psi_k'(1).

    Parameters
    ----------
    length, mass, EI : float
        The beam's l (m), mass m = rho l (kg) and rigidity EI (N m^2).
    tip_mass, tip_inertia : float
        M_L (kg) and J_L (kg m^2) at the tip.
    n_functions : int
        Number of trial functions; the spaces are nested, so each Ritz
        frequency decreases towards the exact one as it grows.
    """
    leg = np.polynomial.legendre
    xg, wg = leg.leggauss(n_functions + 2)
    xi, w = 0.5 * (xg + 1.0), 0.5 * wg
    psi = np.empty((n_functions, xi.size))
    tip, tip_slope = np.empty(n_functions), np.empty(n_functions)
    for k in range(n_functions):
        # Legendre series in t = 2 xi - 1 (d/dxi = 2 d/dt), integrated from t = -1 (xi = 0)
        second = np.zeros(k + 1)
        second[k] = np.sqrt(2 * k + 1)
        first = leg.legint(second, m=1, lbnd=-1) / 2
        value = leg.legint(second, m=2, lbnd=-1) / 4
        psi[k] = leg.legval(2 * xi - 1, value)
        tip[k], tip_slope[k] = leg.legval(1.0, value), leg.legval(1.0, first)
    M = mass * (psi * w) @ psi.T + tip_mass * np.outer(tip, tip)
    M += tip_inertia / length**2 * np.outer(tip_slope, tip_slope)
    mu = np.linalg.eigvalsh(M)[::-1]  # largest mu: lowest frequency
    return np.sqrt(EI / length**3 / mu)


def _hermite_beam(EI: float, mass: float, length: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and consistent mass of a uniform beam in n Hermite elements, dofs (w_k, l phi_k) per node.

    The rotations are carried as l phi (l the element length) so that both kinds of dof have the unit
    of length and the matrices stay well scaled (no ill-conditioned Cholesky in the eigensolver).
    """
    l, rho = length / n, mass / length
    k = EI / l**3 * np.array([[12, 6, -12, 6], [6, 4, -6, 2], [-12, -6, 12, -6], [6, 2, -6, 4]], float)
    m = (
        rho
        * l
        / 420
        * np.array([[156, 22, 54, -13], [22, 4, 13, -3], [54, 13, 156, -22], [-13, -3, -22, 4]], float)
    )
    K, M = np.zeros((2 * n + 2, 2 * n + 2)), np.zeros((2 * n + 2, 2 * n + 2))
    for e in range(n):
        K[2 * e : 2 * e + 4, 2 * e : 2 * e + 4] += k
        M[2 * e : 2 * e + 4, 2 * e : 2 * e + 4] += m
    return K, M


def locked_chain_modes(arm, n_modes: int = 2, elements: int = 24) -> list[tuple[float, float]]:
    """(frequency Hz, gauge 2 / gauge 1) of the first ``n_modes`` modes of a straight two-link arm whose
    joints are both held, by finite elements.

    Link 1 is clamped at hub 1; at its tip sit hub 2's mass (translating with the tip) and its
    inertia plus housing inertia (turning with the tip's slope: joint 2 is held); link 2 is clamped to
    that tip's slope; the payload's mass and inertia sit at link 2's tip. Small transverse motion of
    the straight chain, Euler-Bernoulli beams. The gauge reads (l / 3) w''(0) of each link (the same
    measured from the link's root tangent: a rigid motion has no curvature); the second derivative at
    the root is the first element's.
    """
    import scipy.linalg

    (l1, l2), h2 = arm.links, arm.hubs[1]
    ne = elements
    K1, M1 = _hermite_beam(l1.EI, l1.mass, l1.length, ne)
    K2, M2 = _hermite_beam(l2.EI, l2.mass, l2.length, ne)
    e1, e2 = l1.length / ne, l2.length / ne
    n1, n2 = K1.shape[0], K2.shape[0]
    N = n1 + n2 - 2
    T1 = np.zeros((n1, N))
    T1[:, :n1] = np.eye(n1)
    # link 2's root node: the tip's w, and its slope phi (dof l1 phi -> l2 phi: scale e2 / e1)
    T2 = np.zeros((n2, N))
    T2[0, n1 - 2], T2[1, n1 - 1] = 1.0, e2 / e1
    T2[2:, n1:] = np.eye(n2 - 2)
    K = T1.T @ K1 @ T1 + T2.T @ K2 @ T2
    M = T1.T @ M1 @ T1 + T2.T @ M2 @ T2
    tip1 = T1[n1 - 2 :]  # (w, e1 phi) of link 1's tip
    M += tip1.T @ np.diag([h2.mass, (h2.inertia + h2.housing_inertia) / e1**2]) @ tip1
    tip2 = T2[n2 - 2 :]
    M += tip2.T @ np.diag([arm.payload.mass, arm.payload.inertia / e2**2]) @ tip2
    free = np.arange(2, N)  # hub 1 clamped
    lam, vec = scipy.linalg.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)])
    d2 = np.array([-6.0, -4.0, 6.0, -2.0])  # l^2 w''(0) of an element from (w0, l phi0, w1, l phi1)
    out = []
    for k in range(n_modes):
        v = np.zeros(N)
        v[free] = vec[:, k]
        q1, q2 = T1 @ v, T2 @ v
        # the curvature of a link's first element (a rigid motion of its root, link 2's, adds none)
        g1 = l1.length / 3 * (d2 @ q1[:4]) / e1**2
        g2 = l2.length / 3 * (d2 @ q2[:4]) / e2**2
        out.append((float(np.sqrt(lam[k]) / (2 * np.pi)), float(g2 / g1)))
    return out


@contextmanager
def lugre_bristles_in_rk4() -> Iterator[None]:
    """Within: every simulation takes its LuGre bristles z through the RK4 stages (dz/dt = v - a(v) z as
    one more state), the scheme before ``flexarm._simkernel._advance_bristles``; stable and accurate only
    with h a(v) well inside RK4's limit (2.78), a(v) = sigma0 |v| / g(v) (1/s), so at many substeps."""
    sim = importlib.import_module("flexarm.simulate")  # the module; flexarm.simulate is its function
    own = sim.friction_parameters

    def marked(drives):  # noqa: ANN001, ANN202
        fric = own(drives).copy()
        fric[3][fric[3] == 1.0] = LUGRE_IN_RK4  # row 3: the friction law of each joint
        return fric

    sim.friction_parameters = marked
    try:
        yield
    finally:
        sim.friction_parameters = own
