"""Geometric (centrifugal) stiffening: physical facts against independent oracles.

A spinning link is pulled by the centripetal load of everything outboard; the
tension's work through the foreshortening of the bent beam stiffens it
(docs/design.md, section 2). The classical assumed-mode model keeps the
softening term of the kinetic energy but not this one, so its frequencies
fall with the spin rate instead of rising.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import quad

from conftest import free_motion
from flexarm import Arm, ArmModel, ConfigError, Hub, Link, Payload, arm_from_dict, load_arm, preset

# the ANCF (absolute nodal coordinate) model of the Quanser arm, converged in its
# elements (issue 13): first frequency with hub 1 held and spun at 4 rad/s, joint 2 locked
ANCF_REST_HZ = 2.7540
ANCF_SPIN_HZ = 2.7731
ANCF_RATE = 4.0  # rad/s


def ancf_arm(modes: int = 2) -> Arm:
    """The Quanser arm as the ANCF check modelled it: each hub one rigid body of Kg^2 Jm + J.

    The preset now puts the reflected rotors on the relative joint angles
    (``Hub.rotor_inertia``), so with joint 2 locked the rotor no longer adds to
    link 1's tip load; the ANCF numbers were computed with it there.
    """
    from dataclasses import replace

    arm = preset("quanser-2dsfl").with_modes(modes)
    hubs = tuple(replace(h, inertia=h.inertia + h.rotor_inertia, rotor_inertia=0.0) for h in arm.hubs)
    return replace(arm, hubs=hubs)


def spin_frequencies(model: ArmModel, rate: float) -> np.ndarray:
    """Undamped frequencies (Hz) of the links about a steady spin of hub 1 at ``rate`` (rad/s).

    Hub 1 is driven at the constant rate and every joint is held (locked): the
    modal coordinates are the only free ones. Their equations, linearised about
    delta = 0 (straight links, an equilibrium in the spinning frame), are
    M22 delta'' + G delta' + (K + dc/d delta) delta = 0, with the derivatives
    of the model's c(q, q') by central differences (c is a polynomial of low
    degree in delta and delta' near 0: error at round-off).
    """
    N, n = model.n_links, model.n_coordinates
    q0, qd0 = np.zeros(n), np.zeros(n)
    qd0[0] = rate
    M = model.mass_matrix(q0)[N:, N:]
    K = model.stiffness_matrix()[N:, N:].copy()
    G = np.zeros_like(K)
    h = 1e-7
    for k in range(N, n):
        e = np.zeros(n)
        e[k] = h
        K[:, k - N] += (model.bias(q0 + e, qd0) - model.bias(q0 - e, qd0))[N:] / (2 * h)
        G[:, k - N] += (model.bias(q0, qd0 + e) - model.bias(q0, qd0 - e))[N:] / (2 * h)
    m = n - N
    Z, I_ = np.zeros((m, m)), np.eye(m)
    ev = scipy.linalg.eig(np.block([[Z, I_], [-K, -G]]), np.block([[I_, Z], [Z, M]]), right=False)
    # undamped and conservative: the eigenvalues are on the imaginary axis
    assert np.abs(ev.real).max() < 1e-6 * np.abs(ev).max()
    return np.sort(ev.imag[ev.imag > 0]) / (2 * np.pi)


def _cheb(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev differentiation matrix and Gauss-Lobatto points on [-1, 1] (Trefethen, ch. 6)."""
    t = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.hstack([2.0, np.ones(N - 1), 2.0]) * (-1.0) ** np.arange(N + 1)
    dT = t[:, None] - t[None, :]
    D = np.outer(c, 1.0 / c) / (dT + np.eye(N + 1))
    return D - np.diag(D.sum(axis=1)), t


def rotating_beam_hz(
    length: float,
    mass: float,
    EI: float,
    rate: float,
    tip_mass: float = 0.0,
    tip_inertia: float = 0.0,
    hub_radius: float = 0.0,
) -> np.ndarray:
    """In-plane bending frequencies (Hz) of a clamped beam spinning at ``rate`` (rad/s).

    The beam is clamped at ``hub_radius`` R (m) from the spin axis, pointing
    outwards. The rotating-frame eigenproblem, solved by Chebyshev collocation
    (28 points; its frequencies are converged to ~1e-7, limited by the fourth
    derivative's round-off)::

        EI W'''' - (P W')' - rho Omega^2 W = rho omega^2 W,
        P(x) = Omega^2 (rho ((R + l)^2 - (R + x)^2) / 2 + M_t (R + l)),
        W(0) = W'(0) = 0,  EI W''(l) = J_t omega^2 W'(l),
        EI W'''(l) - P(l) W'(l) + M_t Omega^2 W(l) = -M_t omega^2 W(l).
    """
    N = 28
    rho = mass / length
    D, t = _cheb(N)
    x = length * (1.0 - t) / 2.0  # x[0] = 0 (root), x[N] = l (tip)
    D1 = -(2.0 / length) * D
    D2 = D1 @ D1
    D3 = D2 @ D1
    D4 = D3 @ D1
    R = hub_radius
    P = rate**2 * (rho * ((R + length) ** 2 - (R + x) ** 2) / 2.0 + tip_mass * (R + length))
    dP = -(rate**2) * rho * (R + x)
    eye = np.eye(N + 1)
    A = EI * D4 - (P[:, None] * D2 + dP[:, None] * D1) - rho * rate**2 * eye
    B = rho * eye
    A[0], B[0] = eye[0], 0.0
    A[1], B[1] = D1[0], 0.0
    A[N - 1], B[N - 1] = EI * D2[N], tip_inertia * D1[N]
    A[N], B[N] = EI * D3[N] - P[N] * D1[N] + tip_mass * rate**2 * eye[N], -tip_mass * eye[N]
    ev = scipy.linalg.eigvals(A, B)
    ev = ev[np.isfinite(ev)]
    ev = ev[(np.abs(ev.imag) < 1e-9 * np.abs(ev)) & (ev.real > 0)].real
    return np.sqrt(np.sort(ev)) / (2 * np.pi)


def _one_link(modes: int, tip_mass: float = 0.05, tip_inertia: float = 1e-4, **kw) -> Arm:
    return Arm(
        links=(Link(length=0.4, mass=0.3, flexural_rigidity=5.0, modes=modes),),
        hubs=(Hub(inertia=0.02),),
        payload=Payload(mass=tip_mass, inertia=tip_inertia),
        **kw,
    )


@pytest.mark.blas
def test_oracle_reproduces_the_southwell_coefficient():
    # Uniform clamped-free beam, zero hub radius: omega^2 = omega_0^2 + (K_S - 1) Omega^2 in plane,
    # K_S = 1.193 for the first mode (the flapwise Southwell coefficient; e.g. Wright, Smith,
    # Thresher & Wang, J. Appl. Mech. 1982). omega^2 is not exactly linear in Omega^2: the slope
    # at Omega -> 0 by Richardson extrapolation from Omega = 0.1 and 0.2 omega_0.
    l, m, EI = 0.4, 0.3, 5.0
    w0 = 2 * np.pi * rotating_beam_hz(l, m, EI, 0.0)[0]
    np.testing.assert_allclose(w0, 1.8751040687**2 * np.sqrt(EI * l / m) / l**2, rtol=1e-6)

    def slope(r):
        w = 2 * np.pi * rotating_beam_hz(l, m, EI, r * w0)[0]
        return (w**2 - w0**2) / (r * w0) ** 2

    k_s = 1.0 + (4 * slope(0.1) - slope(0.2)) / 3
    assert abs(k_s - 1.193) < 1e-3


@pytest.mark.blas
@pytest.mark.parametrize(("rate_ratio", "tol"), [(0.3, 1e-7), (1.0, 1e-6), (3.0, 1e-4)])
def test_spinning_beam_with_tip_mass_matches_the_rotating_beam_eigenproblem(rate_ratio, tol):
    # The first three frequencies of the model (one link, hub driven at Omega) against the
    # collocation oracle with the same tip mass and inertia. The clamped-mass modes do not meet
    # the spinning beam's tip condition, so the Ritz error grows with Omega / omega_0: with
    # 12 modes it is 2e-8, 2e-7 and 3e-5 at Omega / omega_0 = 0.3, 1 and 3 (and falls as
    # ~modes^-4, from above).
    model = ArmModel(_one_link(12))
    w0 = model.modes[0].omega[0]
    rate = rate_ratio * w0
    ref = rotating_beam_hz(0.4, 0.3, 5.0, rate, tip_mass=0.05, tip_inertia=1e-4)[:3]
    got = spin_frequencies(model, rate)[:3]
    np.testing.assert_allclose(got, ref, rtol=tol)
    if rate_ratio >= 1.0:  # above the oracle's 1e-8: Ritz converges from above, monotonically
        coarse = spin_frequencies(ArmModel(_one_link(8)), rate)[:3]
        assert np.all(coarse > got) and np.all(got > ref)
    # and the first frequency rises with the spin (Southwell), by far more than these errors
    assert got[0] > model.modes[0].frequencies_hz[0] * (1 + 1e-2 * rate_ratio**2)


@pytest.mark.blas
@pytest.mark.parametrize("hub_radius", [0.1, 0.5])
def test_beam_on_a_spinning_rigid_link_matches_the_hub_radius_eigenproblem(hub_radius):
    # Link 1 rigid (no modes) of length R, joint 2 locked: link 2 is a beam clamped at radius R
    # on a spinning hub. Its tension comes in two parts in the model, the spin of link 2 and the
    # centripetal pull on its root (Omega^2 R); together they must make the hub-radius tension
    # of the oracle (the Southwell coefficient grows with R / l).
    arm = Arm(
        links=(
            Link(length=hub_radius, mass=0.2, flexural_rigidity=1.0, modes=0),
            Link(length=0.4, mass=0.3, flexural_rigidity=5.0, modes=12),
        ),
        hubs=(Hub(inertia=0.02), Hub(inertia=0.001, mass=0.1)),
        payload=Payload(mass=0.05, inertia=1e-4),
    )
    model = ArmModel(arm)
    rate = model.modes[1].omega[0]
    ref = rotating_beam_hz(0.4, 0.3, 5.0, rate, tip_mass=0.05, tip_inertia=1e-4, hub_radius=hub_radius)
    got = spin_frequencies(model, rate)[:3]
    # Ritz error as in the test above at Omega = omega_0, a little larger with the stronger tension
    np.testing.assert_allclose(got, ref[:3], rtol=2e-6)
    # without the root pull the tension is that of R = 0: the frequencies are clearly lower
    no_pull = rotating_beam_hz(0.4, 0.3, 5.0, rate, tip_mass=0.05, tip_inertia=1e-4)[0]
    assert got[0] > no_pull * (1 + 0.5 * hub_radius)


@pytest.mark.blas
def test_classical_model_softens_with_spin():
    # the trap stiffening removes: without it the in-plane first frequency falls as
    # omega^2 = omega_0^2 - Omega^2 (the -rho Omega^2 W term alone, exactly for one mode)
    model = ArmModel(_one_link(1, tip_mass=0.0, tip_inertia=0.0), geometric_stiffening=False)
    w0 = model.modes[0].omega[0]
    f = spin_frequencies(model, 0.5 * w0)[0]
    np.testing.assert_allclose(2 * np.pi * f, np.sqrt(w0**2 - (0.5 * w0) ** 2), rtol=1e-9)


@pytest.mark.blas
@pytest.mark.parametrize("name", ["quanser-2dsfl", "three-link"])
def test_rest_case_unchanged(name):
    # at rest and undeflected, V_g and its derivatives vanish: the same M, the same linearisation
    from conftest import ARMS

    arm = ARMS[name]()
    on, off = ArmModel(arm), ArmModel(arm, geometric_stiffening=False)
    assert on.arm.geometric_stiffening and not off.arm.geometric_stiffening
    theta = np.linspace(0.3, -0.8, arm.n_links)
    q0 = on.configuration(theta)
    np.testing.assert_array_equal(on.mass_matrix(q0), off.mass_matrix(q0))
    a, b = on.modal_analysis(theta), off.modal_analysis(theta)
    np.testing.assert_array_equal(a.free_joints_hz, b.free_joints_hz)
    np.testing.assert_array_equal(a.locked_joints_hz, b.locked_joints_hz)
    np.testing.assert_array_equal(spin_frequencies(on, 0.0), spin_frequencies(off, 0.0))


@pytest.mark.blas
@pytest.mark.parametrize("modes", [1, 2, 3])
def test_quanser_first_frequency_rises_with_spin_as_the_ancf_model(modes):
    # Hub 1 spun at 4 rad/s, joint 2 locked. The ANCF model gives 2.7540 -> 2.7731 Hz (+0.69 %).
    # Model (this code): 1 mode/link 2.75664 -> 2.77517 Hz; 2 modes 2.75401 -> 2.77314; 3 modes
    # 2.75401 -> 2.77312. The tension of link 2 from the centripetal pull on its root (link 1
    # turning) matters here: without it the 2-mode model gives 2.7685 Hz.
    arm = ancf_arm(modes)
    rest = spin_frequencies(ArmModel(arm), 0.0)[0]
    spin = spin_frequencies(ArmModel(arm), ANCF_RATE)[0]
    classical = spin_frequencies(ArmModel(arm, geometric_stiffening=False), ANCF_RATE)[0]
    assert classical < rest < spin
    if modes >= 2:
        # 1 mode per link is 1e-3 stiff at rest (its assumed mode is not the arm's); from 2 modes
        # on, rest and spin agree with the ANCF numbers to their last printed digit (1e-4 Hz)
        assert abs(rest - ANCF_REST_HZ) < 1e-4
        assert abs(spin - ANCF_SPIN_HZ) < 1e-4
    # the rise itself, +0.69 % in the ANCF model, within a tenth of it at any mode count
    rise = spin / rest - 1
    assert abs(rise - (ANCF_SPIN_HZ / ANCF_REST_HZ - 1)) < 0.07e-2


def test_energy_with_stiffening_conserved_on_a_fast_spin():
    # Undamped, unforced, hub 1 spinning at 12 rad/s with the links ringing: the energy
    # T - V_g + V (model.energy: V_g is in the kinetic part) stays constant, while the
    # classical energy expression evaluated on the same motion does not.
    from dataclasses import replace

    arm = preset("quanser-2dsfl")
    arm = replace(arm, links=tuple(replace(ln, damping_ratio=0.0) for ln in arm.links))
    model, classical = ArmModel(arm), ArmModel(arm, geometric_stiffening=False)
    n = model.n_coordinates
    q0 = np.array([0.0, 0.4, 4e-3, -5e-4, 3e-3, 2e-4])
    qd0 = np.array([12.0, -3.0, 0.1, 0.0, -0.2, 0.0])
    X, E = free_motion(model, np.concatenate([q0, qd0]), 1.0)
    E_classical = np.array([sum(classical.energy(x[:n], x[n:])) for x in X])
    assert np.ptp(E) / E[0] < 1e-9
    assert np.ptp(E_classical) / E[0] > 1e-6


def test_tension_matrix_against_adaptive_quadrature():
    md = ArmModel(_one_link(3)).modes[0]
    p = (0.7, -0.4, 1.3)
    G = md.tension_matrix(p)

    def entry(j, k):
        f = lambda x: (p[0] + p[1] * x + p[2] * x**2) * md.shape(x, 1)[j] * md.shape(x, 1)[k]  # noqa: E731
        return quad(f, 0.0, md.length, epsabs=0, epsrel=1e-12, limit=200)[0]

    ref = np.array([[entry(j, k) for k in range(3)] for j in range(3)])
    np.testing.assert_allclose(G, ref, rtol=1e-11, atol=1e-12 * np.abs(ref).max())


def test_tension_matrix_rejects_bad_coefficients():
    md = ArmModel(_one_link(2)).modes[0]
    with pytest.raises(ConfigError, match=r"tension = .*must be a 1-D sequence of finite"):
        md.tension_matrix([1.0, np.nan])


def test_switch_travels_with_the_arm(tmp_path):
    arm = _one_link(2, geometric_stiffening=False)
    assert not ArmModel(pickle.loads(pickle.dumps(arm))).data.stiffening
    assert not ArmModel(arm_from_dict(arm.to_dict())).data.stiffening
    path = tmp_path / "arm.toml"
    arm.save(path)
    assert "geometric_stiffening = false" in path.read_text()
    assert load_arm(path) == arm
    # the override is written into the model's arm (what a result records)
    model = ArmModel(arm, geometric_stiffening=True)
    assert model.arm.geometric_stiffening and model.data.stiffening
    assert pickle.loads(pickle.dumps(model.arm)).geometric_stiffening
    # older arm files without the key get the default (on)
    d = arm.to_dict()
    del d["geometric_stiffening"]
    assert arm_from_dict(d).geometric_stiffening


def test_switch_rejects_non_bool():
    with pytest.raises(ConfigError, match=r"geometric_stiffening = 'yes': must be True, False or None"):
        ArmModel(_one_link(1), geometric_stiffening="yes")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"geometric_stiffening = 1: must be true or false"):
        arm_from_dict({**_one_link(1).to_dict(), "geometric_stiffening": 1})
    with pytest.raises(ConfigError, match=r"arm.geometric_stiffening = 0: must be true or false"):
        _one_link(1, geometric_stiffening=0)
