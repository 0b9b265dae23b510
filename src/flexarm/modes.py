"""Clamped-mass eigenfunctions of a uniform Euler-Bernoulli beam.

A link of length l, mass per length rho and rigidity EI is clamped in its hub
(phi(0) = phi'(0) = 0) and carries at its tip a mass M_L and an inertia J_L
(everything outboard, rigid and straight, docs/design.md, section 2). With
omega^2 = EI beta^4 / rho the tip conditions are::

    EI phi''(l)  =  omega^2 J_L phi'(l)      (moment of the tip inertia)
    EI phi'''(l) = -omega^2 M_L phi(l)       (shear of the tip mass)

In the nondimensional coordinate xi = x / l and lambda = beta l, with
mu = M_L / (rho l) and j = J_L / (rho l^3), the mode is written in the
well-conditioned basis::

    phi(xi) = c1 cos(lambda xi) + c2 sin(lambda xi)
              + c3 exp(-lambda xi) + c4 exp(-lambda (1 - xi))

(the same space as cosh/sinh, without their cancellation for high modes).
The frequency equation is det A(lambda) = 0 for the 4x4 boundary matrix;
with mu = j = 0 it is 1 + cos(lambda) cosh(lambda) = 0.

Modes are orthogonal with respect to the link mass *including* the tip load,
and normalised so that its generalised mass equals the beam mass m = rho l::

    int rho phi_j phi_k dx + M_L phi_j(l) phi_k(l) + J_L phi_j'(l) phi_k'(l) = m delta_jk
    int EI phi_j'' phi_k'' dx = m omega_j^2 delta_jk

so phi is dimensionless and the modal coordinates are in metres (of tip
deflection, to within phi(l)).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from ._checks import count, real
from .errors import ConfigError

__all__ = ["LinkModes", "frequency_determinant", "frequency_roots", "link_modes"]

FloatArray = NDArray[np.float64]

# Gauss-Legendre points on [0, 1]. The integrands are products of
# cos/sin/exp of lambda*xi with lambda < ~40 for 12 modes: 96 points integrate
# them to round-off (checked against the closed-form orthogonality in tests).
_NQUAD = 96
_XQ, _WQ = np.polynomial.legendre.leggauss(_NQUAD)
_XQ = 0.5 * (_XQ + 1.0)
_WQ = 0.5 * _WQ


def _basis(lam: FloatArray | float, xi: FloatArray | float, k: int) -> FloatArray:
    """k-th xi-derivative of the four basis functions, divided by lam^k; shape (..., 4)."""
    xi = np.asarray(xi, dtype=float)
    c, s = np.cos(lam * xi), np.sin(lam * xi)
    e1, e2 = np.exp(-lam * xi), np.exp(-lam * (1.0 - xi))
    trig = [(c, s), (-s, c), (-c, -s), (s, -c)][k % 4]
    sign1 = (-1.0) ** k
    return np.stack([trig[0], trig[1], sign1 * e1, e2], axis=-1)


def _boundary_matrix(lam: FloatArray | float, mu: float, j: float) -> FloatArray:
    """The clamped-mass boundary matrices at lambda (m,) -> (m, 4, 4), or (4, 4) for a scalar."""
    la = np.asarray(lam, dtype=float)
    lv = np.atleast_1d(la)[:, None]  # (m, 1)
    one, zero = np.ones_like(lv), np.zeros_like(lv)
    b0, b1, b2, b3 = (_basis(lv, one, k)[:, 0, :] for k in range(4))  # each (m, 4)
    # rows scaled so that each stays O(1) as mu or j grow without bound
    row3 = (b2 - lv**3 * j * b1) / (1.0 + lv**3 * j)
    row4 = (b3 + lv * mu * b0) / (1.0 + lv * mu)
    z0, z1 = (_basis(lv, zero, k)[:, 0, :] for k in range(2))
    out = np.stack([z0, z1, row3, row4], axis=1)
    return out if la.ndim else out[0]


def frequency_determinant(lam: float, mu: float = 0.0, j: float = 0.0) -> float:
    """det of the clamped-mass boundary matrix at lambda = beta l (zero at a mode)."""
    return float(np.linalg.det(_boundary_matrix(lam, mu, j)))


def frequency_roots(n: int, mu: float = 0.0, j: float = 0.0) -> FloatArray:
    """The first ``n`` roots lambda = beta l of the clamped-mass frequency equation.

    Parameters
    ----------
    n : int
        Number of roots.
    mu : float
        Tip mass ratio M_L / (rho l), >= 0.
    j : float
        Tip inertia ratio J_L / (rho l^3), >= 0.

    Examples
    --------
    >>> frequency_roots(3).round(4).tolist()
    [1.8751, 4.6941, 7.8548]
    """
    count("frequency_roots: n", n, least=0, unit="the number of roots")
    real("frequency_roots", "mu", mu, nonneg=True)
    real("frequency_roots", "j", j, nonneg=True)
    roots: list[float] = []
    if n == 0:
        return np.zeros(0)
    # A heavy tip pulls the first root towards 0 (lambda^4 ~ 3/mu or 1/j):
    # start the scan below it, then step well under the root spacing (> 2).
    start = 0.5 * min(1.0, (1.0 / (3.0 * mu + j + 1e-300)) ** 0.25) if (mu or j) else 0.5
    grid = np.concatenate([np.geomspace(start * 1e-2, 1.0, 200), np.arange(1.02, 1e4, 0.02)])
    # the scan evaluated in blocks of grid points at once (batched determinants), roots refined by brentq
    block = 256
    for s0 in range(0, grid.size - 1, block):
        g = grid[s0 : s0 + block + 1]
        f = np.linalg.det(_boundary_matrix(g, mu, j))
        for i in range(g.size - 1):
            if f[i] == 0.0:
                roots.append(float(g[i]))
            elif f[i] * f[i + 1] < 0:
                roots.append(
                    brentq(frequency_determinant, g[i], g[i + 1], args=(mu, j), xtol=1e-15, rtol=1e-15)
                )
            if len(roots) == n:
                return np.array(roots)
    return np.array(roots)


@dataclass(frozen=True)
class LinkModes:
    """Assumed modes of one link and the modal integrals the model needs.

    All arrays have one entry per mode (shape ``(n,)``), or ``(n, n)``.

    Attributes
    ----------
    length, mass, EI : float
        The link's l (m), beam mass m (kg) and EI (N m^2).
    tip_mass, tip_inertia : float
        M_L (kg) and J_L (kg m^2) the link carries at its tip.
    lam : (n,)
        Roots lambda_j = beta_j l.
    coeffs : (n, 4)
        Basis coefficients of each normalised mode.
    omega : (n,)
        Clamped-mass natural frequencies, rad/s.
    phi_tip, dphi_tip, ddphi_root : (n,)
        phi(l) (-), phi'(l) (1/m), phi''(0) (1/m^2).
    v : (n,)
        int rho phi dx, kg.
    w : (n,)
        int rho x phi dx, kg m.
    mass_matrix : (n, n)
        int rho phi phi^T dx (beam only, no tip load), kg.
    stiffness : (n,)
        int EI phi''^2 dx = m omega^2, N/m.
    """

    length: float
    mass: float
    EI: float
    tip_mass: float
    tip_inertia: float
    lam: FloatArray
    coeffs: FloatArray
    omega: FloatArray
    phi_tip: FloatArray
    dphi_tip: FloatArray
    ddphi_root: FloatArray
    v: FloatArray
    w: FloatArray
    mass_matrix: FloatArray
    stiffness: FloatArray

    @property
    def n(self) -> int:
        """Number of modes."""
        return int(self.lam.shape[0])

    @property
    def frequencies_hz(self) -> FloatArray:
        """Clamped-mass natural frequencies, Hz."""
        return self.omega / (2.0 * np.pi)

    def shape(self, x: FloatArray | float, derivative: int = 0) -> FloatArray:
        """Mode shapes (or their x-derivatives) at positions ``x`` (m); shape (..., n)."""
        xi = np.asarray(x, dtype=float) / self.length
        out = np.empty(xi.shape + (self.n,))
        for m in range(self.n):
            lam = self.lam[m]
            out[..., m] = (_basis(lam, xi, derivative) @ self.coeffs[m]) * (lam / self.length) ** derivative
        return out

    def generalised_mass(self) -> FloatArray:
        """int rho phi phi^T + M_L phi(l) phi(l)^T + J_L phi'(l) phi'(l)^T, kg; = m I."""
        return (
            self.mass_matrix
            + self.tip_mass * np.outer(self.phi_tip, self.phi_tip)
            + self.tip_inertia * np.outer(self.dphi_tip, self.dphi_tip)
        )

    def tension_matrix(self, tension: Sequence[float]) -> FloatArray:
        """int P(x) phi'(x) phi'(x)^T dx for a polynomial axial tension P(x), shape (n, n).

        The geometric stiffness of the link under the axial force P (N):
        (1/2) delta^T G delta = (1/2) int P (w')^2 dx is the work of P through
        the foreshortening u(x) = -(1/2) int_0^x (w')^2 of the bent beam
        (docs/design.md, section 2). Computed on the same quadrature as the
        other modal integrals (exact for these integrands to round-off).

        Parameters
        ----------
        tension : sequence of float
            Coefficients p_0, p_1, ... of P(x) = sum_m p_m x^m, x in m from
            the root; P in N (or N per unit of a common factor: G then carries
            the same factor, e.g. kg for a tension per (rad/s)^2).

        Returns
        -------
        (n, n)
            G, N/m (times the factor of ``tension``).
        """
        p = np.asarray(tension, dtype=float)
        if p.ndim != 1 or not np.all(np.isfinite(p)):
            raise ConfigError(f"tension = {tension!r}: must be a 1-D sequence of finite coefficients")
        x = _XQ * self.length
        d1 = self.shape(x, 1)
        P = np.polynomial.polynomial.polyval(x, p) if p.size else np.zeros_like(x)
        return self.length * (d1.T * (_WQ * P)) @ d1

    def stiffness_matrix(self) -> FloatArray:
        """int EI phi'' phi''^T dx by quadrature, N/m; = m diag(omega^2)."""
        x = _XQ * self.length
        d2 = self.shape(x, 2)
        return self.EI * self.length * (d2.T * _WQ) @ d2


@functools.lru_cache(maxsize=64)
def link_modes(
    length: float, mass: float, EI: float, n: int, tip_mass: float = 0.0, tip_inertia: float = 0.0
) -> LinkModes:
    """The first ``n`` clamped-mass modes of a uniform link.

    Remembered for the last 64 argument sets (an identification replays the same links thousands of
    times while it varies frictions and sensors): the arrays of the result are read-only, shared
    between the models built on the same link.

    Parameters
    ----------
    length : float
        l, m.
    mass : float
        Beam mass m = rho l, kg.
    EI : float
        Flexural rigidity, N m^2.
    n : int
        Number of modes (>= 0).
    tip_mass : float
        M_L, kg.
    tip_inertia : float
        J_L about the tip, kg m^2.
    """
    for name, v in (("length", length), ("mass", mass), ("EI", EI)):
        real("link_modes", name, v, positive=True)
    for name, v in (("tip_mass", tip_mass), ("tip_inertia", tip_inertia)):
        real("link_modes", name, v, nonneg=True)
    count("link_modes: n", n, least=0, unit="the number of modes")
    rho = mass / length
    mu = tip_mass / (rho * length)
    jr = tip_inertia / (rho * length**3)
    lam = frequency_roots(n, mu, jr)
    coeffs = np.zeros((n, 4))
    for m, lm in enumerate(lam):
        _, _, vt = np.linalg.svd(_boundary_matrix(lm, mu, jr))
        coeffs[m] = vt[-1]
    # values on the quadrature grid, then normalisation to generalised mass m
    xi = _XQ
    phi = np.zeros((xi.size, n))
    for m, lm in enumerate(lam):
        phi[:, m] = _basis(lm, xi, 0) @ coeffs[m]
    tip = np.array([_basis(lm, 1.0, 0) @ coeffs[m] for m, lm in enumerate(lam)])
    dtip = np.array([(_basis(lm, 1.0, 1) @ coeffs[m]) * lm / length for m, lm in enumerate(lam)])
    gm = rho * length * np.einsum("q,qm,qm->m", _WQ, phi, phi) + tip_mass * tip**2 + tip_inertia * dtip**2
    scale = np.sqrt(mass / gm) if n else np.zeros(0)
    # sign: positive tip deflection (a clamped-pinned-like mode has phi(l) ~ 0: use the slope)
    sgn = np.where(np.abs(tip) > 1e-8 * np.abs(dtip) * length, np.sign(tip), np.sign(dtip))
    scale = scale * np.where(sgn == 0, 1.0, sgn)
    coeffs = coeffs * scale[:, None]
    phi = phi * scale
    omega = lam**2 * np.sqrt(EI / rho) / length**2
    x = xi * length
    ddroot = np.array([(_basis(lm, 0.0, 2) @ coeffs[m]) * (lm / length) ** 2 for m, lm in enumerate(lam)])
    out = LinkModes(
        length=float(length),
        mass=float(mass),
        EI=float(EI),
        tip_mass=float(tip_mass),
        tip_inertia=float(tip_inertia),
        lam=lam,
        coeffs=coeffs,
        omega=omega,
        phi_tip=tip * scale,
        dphi_tip=dtip * scale,
        ddphi_root=ddroot,
        v=rho * length * (_WQ @ phi) if n else np.zeros(0),
        w=rho * length * ((_WQ * x) @ phi) if n else np.zeros(0),
        mass_matrix=rho * length * (phi.T * _WQ) @ phi,
        stiffness=mass * omega**2,
    )
    for f in dataclasses.fields(out):
        a = getattr(out, f.name)
        if isinstance(a, np.ndarray):
            a.flags.writeable = False
    return out
