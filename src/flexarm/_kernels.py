"""Compiled kernels of the assumed-mode model (numba, ``nopython``, cached on disk).

Everything here works on plain arrays so that a compiled simulator loop can
call it with no Python in between. :class:`ArmData` carries the arm; build it
with :meth:`flexarm.model.ArmModel.data`.

Generalised coordinates ``q = [theta_1..theta_N, delta_1 (n_1 modes), ...,
delta_N (n_N modes)]``: joint angles first, then each link's modal
coordinates.

Derivation (docs/design.md, section 2). A point at distance x along link i is at
``r = p_i + x e_r + w_i(x) e_n``, with ``p_i`` the tip of link i-1, ``e_r``,
``e_n`` the link's root-frame axes at absolute angle ``phi_i = a_i . q``
(``a_i`` holds 1 for theta_1..theta_i and phi_k'(l_k) for the modes of
earlier links: the angle is *linear* in q). Its Jacobian and velocity-product
acceleration are

    J(x) = J_p + (x e_n - w e_r) a_i^T + e_n phi(x)^T E_i
    gamma(x) = gamma_p - omega^2 (x e_r + w e_n) - 2 omega w_t e_r,

with ``omega = a_i . q'`` and E_i selecting delta_i. Lagrange's equations
give ``M = int rho J^T J`` and ``c = int rho J^T gamma`` (the virtual-work
identity d/dt dT/dq' - dT/dq = int rho J^T r''), here integrated in closed
form with the modal integrals v = int rho phi, w = int rho x phi and
M_phi = int rho phi phi^T. Rotary inertias (hubs, housings, payload) turn with
angles linear in q, so they add to M and nothing to c.

Kept: every term of this kinetic energy, including those of second order in
the deflections (delta^T M_phi delta in the link's inertia). Dropped, as in
the usual AMM model: rotary inertia of the beam cross-section, shear
deformation, and mode shapes that change with the configuration (the
clamped-mass modes are computed once, for the straight arm).

Geometric (centrifugal) stiffening (on unless ``arm.geometric_stiffening`` is
false; docs/design.md, section 2). The kinetic energy above keeps the
softening term -(1/2) omega^2 delta^T M_phi delta of a spinning link but not
the tension that compensates it: kept alone it makes a spinning arm *softer*
(the trap of linear assumed-mode models; Kane, Ryan and Banerjee, J. Guidance
1987). A bent link is shorter along its axis by the foreshortening
u_i(x) = -(1/2) int_0^x (w_i')^2; its point x and everything outboard move
inwards by u. To second order in the deflections, the kinetic energy this
adds is (integrating by parts in time) the work of the axial inertia load
through u, i.e. minus the potential of the axial tension P_i(x):

    T_u = -V_g,   V_g = (1/2) sum_i int_0^{l_i} P_i(x) (w_i'(x))^2 dx
                      = (1/2) sum_i delta_i^T (om_i^2 G_spin,i + pull_i G_base,i) delta_i,

with the tension taken from the velocity-product (centripetal) accelerations
of the rigid, straight arm:

* spin: link i turning at its root rate om_i = a_i . q', carrying its
  outboard load as the rigid, straight body its clamped-mass modes already
  assume (mass M_L, first moment S_L about the tip):
  P_spin(x) = rho (l^2 - x^2) / 2 + M_L l + S_L (kg m, per om_i^2);
* root pull: the centripetal acceleration of link i's root from the inboard
  links, pull_i = sum_{k<i} om_k^2 l_k cos(phi_i - phi_k) along e_r (phi_k =
  a_k . q the root angles): P_base(x) = rho (l - x) + M_L (kg, per pull).

G = int P phi' phi'^T come from :meth:`flexarm.modes.LinkModes.tension_matrix`.
V_g is a quadratic form in q' with coefficients in q (through delta and the
angles): it is *kinetic* energy, so it enters M and c by Lagrange's equations
like the rest of T and the model stays conservative (the energy
T - V_g + V is conserved by the undamped, unforced arm, and M' - 2C stays
skew). With F a term (1/2) (a.q')^2 F(q) of V_g, Lagrange gives
M -= F a a^T, c -= (a.q') F' a - (1/2) (a.q')^2 dF/dq, i.e.

* spin: M_phi -> M_phi - G_spin wherever link i's rotation multiplies it
  (the I2 term in M, 2 om delta^T M_phi delta' in c, the modal -om^2 M_phi delta);
* root pull, per k < i with F = l_k cos(phi_i - phi_k) delta_i^T G_base delta_i:
  M -= F a_k a_k^T; c -= om_k F' a_k; c[delta_i] += pull_i G_base delta_i; and
  c += (1/2) om_k^2 l_k sin(phi_i - phi_k) delta^T G_base delta (a_k - a_i).

Dropped from the tension (and so from V_g): the tangential (angular-
acceleration) load of the inboard links along link i's axis (it would put
q'' into the tension, i.e. O(delta) non-symmetric terms into M), the outboard
links' own rotation relative to link i (they count as co-rotating, as in the
tip load of the modes), and deflection corrections to the tension. At a steady
spin of hub 1 with the other joints locked, all three vanish or are of higher
order; there the model agrees with a converged ANCF model of the Quanser arm
(each hub one rigid body, as that check had it) to 1e-5
(tests/test_stiffening.py). Being second order, -V_g can outweigh the
kinetic energy it corrects at large slopes, most easily in directions where a
link's root frame turns while its deflection holds its outboard mass in place
(little but the rotary inertia on that root's rate resists them). Measured
(the smallest largest-link-slope at which M loses definiteness, over 200
random deflection directions; a minimisation over directions finds about 5 %
less): the catalogue Quanser arm (only the output fixture, 4.4e-4 kg m^2, on
link 2's root rate) 0.37 rad with 3-4 modes per link, 0.46 with 2; the
identified 2011 rig (0.38 kg payload) 0.60 / 0.77 rad; the 2022 rig 0.91 /
1.09 rad. The rigs' deflections stay below 0.05 rad. Beyond, M stops being
positive definite and :func:`cholesky_solve` returns NaN.

Potential: the links' strain energy V = (1/2) delta^T K delta (K diagonal,
m omega^2 per clamped-mass mode) and, optionally, a cable per hub: a
torsional spring k_i from the fixed base to hub i's housing with a preload
M0_i (a cable bundle running from the base to motor i; ``Hub.cable_stiffness``,
``Hub.cable_preload``), acting on the housing's angle phi = a . q, link
i-1's tip-frame angle (linear in q, like every angle here):

    V_c = (1/2) k_i phi^2 - M0_i phi,   dV_c/dq = (k_i phi - M0_i) a.

It is the one term that bends a link at rest: the couple M0_i - k_i phi acts
on link i-1's tip, turning its joints and bending it through its tip slopes
(tests/test_cable.py: the cantilever under a tip couple). Since a is
constant, it adds k_i a a^T to K and the constant force -M0_i a.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class ArmData(NamedTuple):
    """The arm as flat arrays for the compiled kernels (N links, P = max modes)."""

    n_modes: IntArray  # (N,) modes per link
    offset: IntArray  # (N,) index of link i's first modal coordinate in q
    length: FloatArray  # (N,) m
    mass: FloatArray  # (N,) beam masses, kg
    first_moment: FloatArray  # (N,) m l / 2, kg m
    second_moment: FloatArray  # (N,) m l^2 / 3, kg m^2
    phi_tip: FloatArray  # (N, P) phi(l)
    dphi_tip: FloatArray  # (N, P) phi'(l), 1/m
    ddphi_root: FloatArray  # (N, P) phi''(0), 1/m^2
    v: FloatArray  # (N, P) int rho phi, kg
    w: FloatArray  # (N, P) int rho x phi, kg m
    mphi: FloatArray  # (N, P, P) int rho phi phi^T, kg
    gspin: FloatArray  # (N, P, P) int P_spin phi' phi'^T (tension per omega_i^2), kg
    gbase: FloatArray  # (N, P, P) int P_base phi' phi'^T (tension per unit root pull), kg/m
    stiffening: bool  # geometric stiffening on (gspin, gbase used) or off (classical model)
    stiffness: FloatArray  # (n,) diagonal of K over q (0 for the joints), N/m
    damping: FloatArray  # (n,) diagonal of D over q (0 for the joints), N s/m
    active: IntArray  # (N, n) columns where link i's a and Jp can be nonzero, sorted, padded
    n_active: IntArray  # (N,) how many of them
    hub_inertia: FloatArray  # (N,) kg m^2
    hub_mass: FloatArray  # (N,) kg
    housing_inertia: FloatArray  # (N,) kg m^2
    rotor_inertia: FloatArray  # (N,) kg m^2, on the relative joint angle theta_i
    payload_mass: float  # kg
    payload_inertia: float  # kg m^2
    cable_stiffness: FloatArray  # (N,) base-to-housing torsional springs k, N m/rad (0 for hub 0)
    cable_preload: FloatArray  # (N,) their moments M0 on the housings at angle 0, N m
    joint_preload: FloatArray  # (N,) constant torques on the joints (what crosses them), N m


@njit(cache=True, error_model="numpy", inline="always")
def mass_and_bias(
    d: ArmData,
    q: FloatArray,
    qd: FloatArray,
    M: FloatArray,
    c: FloatArray,
    tip_J: FloatArray,
    tip_gamma: FloatArray,
    tip_pos: FloatArray,
    tip_angle_vec: FloatArray,
    scratch: FloatArray,
) -> None:
    """Fill the mass matrix and the velocity-product (Coriolis/centrifugal) vector.

    Parameters
    ----------
    d : ArmData
    q, qd : (n,)
        Generalised coordinates (rad, m) and velocities.
    M : (n, n), out
        Mass matrix M(q).
    c : (n,), out
        c(q, q'), so that M q'' + c + K q + D q' = [tau; 0].
    tip_J : (N, 2, n), out
        Jacobian of each link's tip position, d p_tip / d q.
    tip_gamma : (N, 2), out
        Velocity-product part of each tip's acceleration, m/s^2
        (tip acceleration = tip_J q'' + tip_gamma).
    tip_pos : (N, 2), out
        Tip positions in the base frame, m.
    tip_angle_vec : (N, n), out
        Each link's tip-frame angle as a row: angle = tip_angle_vec[i] . q.
    scratch : (10, n)
        Workspace (overwritten).
    """
    # locals, not tuple fields, inside the loops: numba re-extracts a field on every access
    d_active = d.active
    d_dphi_tip = d.dphi_tip
    d_first_moment = d.first_moment
    d_housing_inertia = d.housing_inertia
    d_rotor_inertia = d.rotor_inertia
    d_hub_inertia = d.hub_inertia
    d_hub_mass = d.hub_mass
    d_length = d.length
    d_mass = d.mass
    d_mphi = d.mphi
    d_n_active = d.n_active
    d_n_modes = d.n_modes
    d_offset = d.offset
    d_payload_inertia = d.payload_inertia
    d_payload_mass = d.payload_mass
    d_phi_tip = d.phi_tip
    d_second_moment = d.second_moment
    d_v = d.v
    d_w = d.w
    d_gspin = d.gspin
    d_gbase = d.gbase
    stiffen = d.stiffening
    n = q.shape[0]
    N = d_length.shape[0]
    M[:, :] = 0.0
    c[:] = 0.0
    Jp = scratch[0:2]
    a = scratch[2]
    tmp = scratch[3]
    # per link k (first N entries): root rate, root-frame cos/sin, and the geometric-stiffening
    # sums of the links outboard of k on a_k a_k^T (F_k) and on a_k (Fd_k)
    om_k = scratch[4]
    cos_k = scratch[5]
    sin_k = scratch[6]
    F_k = scratch[7]
    Fd_k = scratch[8]
    Jp[:, :] = 0.0
    a[:] = 0.0
    if stiffen:
        F_k[:] = 0.0
        Fd_k[:] = 0.0
    gx = 0.0
    gy = 0.0
    px = 0.0
    py = 0.0
    ang = 0.0
    for i in range(N):
        # housing of hub i turns with link i-1's tip frame: a is that frame now
        # a and Jp are nonzero only on the active columns of link i (sorted):
        # theta_1..theta_i and the modes of the links before it
        act = d_active[i]
        na = d_n_active[i]
        hi = d_housing_inertia[i]
        if hi != 0.0:
            for ir in range(na):
                r = act[ir]
                for is_ in range(ir, na):
                    s = act[is_]
                    M[r, s] += hi * a[r] * a[s]
        a[i] += 1.0
        ang += q[i]
        # hub i: inertia with link i's root frame, mass at p_i
        ih = d_hub_inertia[i]
        mh = d_hub_mass[i]
        # (its M terms are merged into the link's loop below: same Jp and a)
        if mh != 0.0:
            for ir in range(na):
                r = act[ir]
                c[r] += mh * (Jp[0, r] * gx + Jp[1, r] * gy)
        # link i
        cs = math.cos(ang)
        sn = math.sin(ang)
        erx, ery, enx, eny = cs, sn, -sn, cs
        om = 0.0
        for ir in range(na):
            r = act[ir]
            om += a[r] * qd[r]
        o = d_offset[i]
        k = d_n_modes[i]
        m = d_mass[i]
        X1 = d_first_moment[i]
        W1 = 0.0
        Wt1 = 0.0
        wl = 0.0
        wtl = 0.0
        quad = 0.0
        quadt = 0.0
        for j in range(k):
            W1 += d_v[i, j] * q[o + j]
            Wt1 += d_v[i, j] * qd[o + j]
            wl += d_phi_tip[i, j] * q[o + j]
            wtl += d_phi_tip[i, j] * qd[o + j]
            for jj in range(k):
                quad += q[o + j] * d_mphi[i, j, jj] * q[o + jj]
                quadt += q[o + j] * d_mphi[i, j, jj] * qd[o + jj]
        # geometric stiffening, spin part: -V_spin = -(1/2) om^2 delta^T G_spin delta is kinetic
        # energy lost to foreshortening, with the same structure as the delta^T M_phi delta
        # term: it enters through (M_phi - G_spin) wherever the link's rotation multiplies it
        sb = 0.0  # delta^T G_base delta
        sbt = 0.0  # delta^T G_base delta'
        sa_b = 0.0  # the base part's d/d(phi_i) on a_i
        pull = 0.0  # sum_{k<i} om_k^2 l_k cos(phi_i - phi_k): the root's centripetal pull, m/s^2
        if stiffen:
            om_k[i] = om
            cos_k[i] = cs
            sin_k[i] = sn
            for j in range(k):
                for jj in range(k):
                    quad -= q[o + j] * d_gspin[i, j, jj] * q[o + jj]
                    quadt -= q[o + j] * d_gspin[i, j, jj] * qd[o + jj]
                    sb += q[o + j] * d_gbase[i, j, jj] * q[o + jj]
                    sbt += q[o + j] * d_gbase[i, j, jj] * qd[o + jj]
            # base part: -V_base = -(1/2) sum_{k<i} om_k^2 l_k cos(phi_i - phi_k) delta^T G_base delta
            # (the centripetal pull of the inboard links on link i's root), as F_k a_k a_k^T in M
            # and F_k' om_k a_k in c, summed per k and applied after the loop
            for kk in range(i):
                C = cs * cos_k[kk] + sn * sin_k[kk]
                S = sn * cos_k[kk] - cs * sin_k[kk]
                lk = d_length[kk]
                ok = om_k[kk]
                F_k[kk] += lk * C * sb
                Fd_k[kk] += ok * lk * (2.0 * C * sbt - S * (om - ok) * sb)
                # + (1/2) om_k^2 dF/dq: F depends on q through phi_i - phi_k = (a_i - a_k) . q
                X = 0.5 * ok * ok * lk * S * sb
                sa_b -= X
                pull += ok * ok * lk * C
                Fd_k[kk] -= X
        # --- M: m Jp^T Jp + sym(Jp^T G a^T) + sym(Jp^T e_n v^T E) + a a^T (I2 + quad)
        #        + E^T M_phi E + sym(a w^T E)
        Gx = X1 * enx - W1 * erx
        Gy = X1 * eny - W1 * ery
        for ir in range(na):
            r = act[ir]
            tmp[r] = Jp[0, r] * Gx + Jp[1, r] * Gy  # Jp^T G
        I2 = d_second_moment[i] + quad + ih
        mm = m + mh
        # upper triangle only; the lower one is mirrored at the end
        for ir in range(na):
            r = act[ir]
            for is_ in range(ir, na):
                s = act[is_]
                M[r, s] += (
                    mm * (Jp[0, r] * Jp[0, s] + Jp[1, r] * Jp[1, s])
                    + tmp[r] * a[s]
                    + a[r] * tmp[s]
                    + I2 * a[r] * a[s]
                )
        for j in range(k):
            col = o + j
            vj = d_v[i, j]
            wj = d_w[i, j]
            for ir in range(na):  # every active column precedes this link's own modes
                r = act[ir]
                M[r, col] += vj * (Jp[0, r] * enx + Jp[1, r] * eny) + wj * a[r]
            for jj in range(k):
                M[col, o + jj] += d_mphi[i, j, jj]
        # --- c = Jp^T (m g_p - om^2 X1 e_r - om^2 W1 e_n - 2 om Wt1 e_r)
        #        + a (X1 e_n.g_p - W1 e_r.g_p + 2 om delta^T M_phi delta')
        #        + E^T (v e_n.g_p - om^2 M_phi delta)
        om2 = om * om
        lx = m * gx - om2 * X1 * erx - om2 * W1 * enx - 2.0 * om * Wt1 * erx
        ly = m * gy - om2 * X1 * ery - om2 * W1 * eny - 2.0 * om * Wt1 * ery
        eng = enx * gx + eny * gy
        erg = erx * gx + ery * gy
        sa = X1 * eng - W1 * erg + 2.0 * om * quadt + sa_b
        for ir in range(na):
            r = act[ir]
            c[r] += Jp[0, r] * lx + Jp[1, r] * ly + a[r] * sa
        for j in range(k):
            md = 0.0
            for jj in range(k):
                md += d_mphi[i, j, jj] * q[o + jj]
            if stiffen:
                # + dV_g/d delta: the geometric stiffness (G_spin om^2 + G_base pull) delta
                gs = 0.0
                gb = 0.0
                for jj in range(k):
                    gs += d_gspin[i, j, jj] * q[o + jj]
                    gb += d_gbase[i, j, jj] * q[o + jj]
                md -= gs
                c[o + j] += pull * gb
            c[o + j] += d_v[i, j] * eng - om2 * md
        # --- on to link i's tip
        L = d_length[i]
        gx += -om2 * L * erx - om2 * wl * enx - 2.0 * om * wtl * erx
        gy += -om2 * L * ery - om2 * wl * eny - 2.0 * om * wtl * ery
        px += L * erx + wl * enx
        py += L * ery + wl * eny
        Hx = L * enx - wl * erx
        Hy = L * eny - wl * ery
        for ir in range(na):
            r = act[ir]
            Jp[0, r] += Hx * a[r]
            Jp[1, r] += Hy * a[r]
        slope = 0.0
        for j in range(k):
            Jp[0, o + j] += enx * d_phi_tip[i, j]
            Jp[1, o + j] += eny * d_phi_tip[i, j]
            a[o + j] += d_dphi_tip[i, j]
            slope += d_dphi_tip[i, j] * q[o + j]
        ang += slope
        for r in range(n):
            tip_J[i, 0, r] = Jp[0, r]
            tip_J[i, 1, r] = Jp[1, r]
            tip_angle_vec[i, r] = a[r]
        tip_gamma[i, 0] = gx
        tip_gamma[i, 1] = gy
        tip_pos[i, 0] = px
        tip_pos[i, 1] = py
    # payload at the last tip: mass with Jp, inertia with the tip frame a
    mp = d_payload_mass
    jp = d_payload_inertia
    for r in range(n):
        for s in range(r, n):
            M[r, s] += mp * (Jp[0, r] * Jp[0, s] + Jp[1, r] * Jp[1, s]) + jp * a[r] * a[s]
        c[r] += mp * (Jp[0, r] * gx + Jp[1, r] * gy)
    # geometric stiffening, base part: -F_k a_k a_k^T in M and -Fd_k a_k in c, with a_k link k's
    # root-frame row (link k-1's tip row plus theta_k), nonzero on link k's active columns only
    if stiffen:
        for kk in range(N - 1):
            Fk = F_k[kk]
            Fdk = Fd_k[kk]
            act = d_active[kk]
            na = d_n_active[kk]
            for ir in range(na):
                r = act[ir]
                ar = (tip_angle_vec[kk - 1, r] if kk > 0 else 0.0) + (1.0 if r == kk else 0.0)
                c[r] -= Fdk * ar
                for is_ in range(ir, na):
                    s = act[is_]
                    as_ = (tip_angle_vec[kk - 1, s] if kk > 0 else 0.0) + (1.0 if s == kk else 0.0)
                    M[r, s] -= Fk * ar * as_
    # reflected rotors turn with the relative joint angles: (1/2) J_r theta_i'^2
    for i in range(N):
        M[i, i] += d_rotor_inertia[i]
    # every contribution above reached the upper triangle: mirror it
    for r in range(n):
        for s in range(r + 1, n):
            M[s, r] = M[r, s]


@njit(cache=True, error_model="numpy", inline="always")
def cholesky_solve(M: FloatArray, b: FloatArray, L: FloatArray, out: FloatArray) -> None:
    """Solve M out = b for symmetric positive definite M (L is an (n, n) workspace)."""
    n = b.shape[0]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if s <= 0.0:
            # not positive definite: poison the result so the caller sees NaN
            for r in range(n):
                out[r] = np.nan
            return
        L[j, j] = math.sqrt(s)
        inv = 1.0 / L[j, j]
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s * inv
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * out[k]
        out[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]


class Workspace(NamedTuple):
    """Scratch arrays for :func:`accelerations` (allocate once per run)."""

    M: FloatArray
    c: FloatArray
    f: FloatArray
    L: FloatArray
    tip_J: FloatArray
    tip_gamma: FloatArray
    tip_pos: FloatArray
    tip_angle_vec: FloatArray
    scratch: FloatArray
    q: FloatArray  # contiguous copies for state_derivative: numba compiles sliced
    qd: FloatArray  # arrays with a general layout that makes the kernels ~1.7x slower
    qdd: FloatArray


def make_workspace(n_links: int, n: int) -> Workspace:
    """Scratch arrays for an arm with ``n_links`` links and ``n`` coordinates."""
    return Workspace(
        np.zeros((n, n)),
        np.zeros(n),
        np.zeros(n),
        np.zeros((n, n)),
        np.zeros((n_links, 2, n)),
        np.zeros((n_links, 2)),
        np.zeros((n_links, 2)),
        np.zeros((n_links, n)),
        np.zeros((10, n)),
        np.zeros(n),
        np.zeros(n),
        np.zeros(n),
    )


@njit(cache=True, error_model="numpy", inline="always")
def accelerations(
    d: ArmData, q: FloatArray, qd: FloatArray, tau: FloatArray, ws: Workspace, qdd: FloatArray
) -> None:
    """q'' from M q'' = [tau + tau_j; 0] - c - K q - D q' - f_cable (the right-hand side of the model).

    ``tau`` (N,) are the joint torques, N m, and tau_j the hubs' constant joint
    torques (``joint_preload``). ``qdd`` (n,) is written. A cable
    on hub i's housing (i >= 1), whose absolute angle is the row
    a = tip_angle_vec[i - 1] times q, adds f_cable = (k_i a . q - M0_i) a.
    """
    M, c, f = ws.M, ws.c, ws.f
    tav = ws.tip_angle_vec
    mass_and_bias(d, q, qd, M, c, ws.tip_J, ws.tip_gamma, ws.tip_pos, tav, ws.scratch)
    n = q.shape[0]
    N = tau.shape[0]
    stiff, damp = d.stiffness, d.damping
    for r in range(n):
        f[r] = -c[r] - stiff[r] * q[r] - damp[r] * qd[r]
    for r in range(N):
        f[r] += tau[r] + d.joint_preload[r]
    for i in range(1, N):
        kc = d.cable_stiffness[i]
        m0 = d.cable_preload[i]
        if kc != 0.0 or m0 != 0.0:
            ang = 0.0
            for r in range(n):
                ang += tav[i - 1, r] * q[r]
            g = kc * ang - m0
            for r in range(n):
                f[r] -= g * tav[i - 1, r]
    cholesky_solve(M, f, ws.L, qdd)


@njit(cache=True, error_model="numpy", inline="always")
def state_derivative(d: ArmData, x: FloatArray, tau: FloatArray, ws: Workspace, dx: FloatArray) -> None:
    """dx/dt for the state x = [q; q'] (2n,)."""
    n = x.shape[0] // 2
    q, qd, qdd = ws.q, ws.qd, ws.qdd
    for r in range(n):
        q[r] = x[r]
        qd[r] = x[n + r]
    accelerations(d, q, qd, tau, ws, qdd)
    for r in range(n):
        dx[r] = qd[r]
        dx[n + r] = qdd[r]


@njit(cache=True, error_model="numpy")
def accelerations_series(
    d: ArmData, Q: FloatArray, QD: FloatArray, TAU: FloatArray, ws: Workspace, QDD: FloatArray
) -> None:
    """q'' at every row of Q, QD (m, n) under joint torques TAU (m, N); QDD (m, n) is written."""
    q, qd, qdd = ws.q, ws.qd, ws.qdd
    n = Q.shape[1]
    for k in range(Q.shape[0]):
        for r in range(n):
            q[r] = Q[k, r]
            qd[r] = QD[k, r]
        accelerations(d, q, qd, TAU[k], ws, qdd)
        for r in range(n):
            QDD[k, r] = qdd[r]
