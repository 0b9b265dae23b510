"""The assumed-mode model: physical facts against independent oracles."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import ARMS, free_motion, random_state
from flexarm import ArmModel, preset
from oracles import rigid_two_link, symbolic_lagrange


@pytest.fixture(scope="module")
def symbolic():
    """Symbolic derivations, built once per arm and stiffening switch (sympy is slow)."""
    cache: dict[tuple[str, bool], object] = {}

    def get(name: str, stiffening: bool = True):
        if (name, stiffening) not in cache:
            m = ArmModel(ARMS[name](), geometric_stiffening=stiffening)
            cache[name, stiffening] = (m, symbolic_lagrange(m))
        return cache[name, stiffening]

    return get


def elastic_state(model: ArmModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random state whose link slopes stay in the elastic range (each mode ~0.1 rad of slope).

    The second-order foreshortening terms of geometric stiffening are valid for
    slopes well below 1 rad; :func:`conftest.random_state` puts 2 cm on every
    modal coordinate, which for the higher modes means slopes near 1 rad and
    strains ten times the yield strain of steel.
    """
    q, qd = random_state(model, rng)
    for i, md in enumerate(model.modes):
        x = np.linspace(0.0, md.length, 201)
        peak = np.abs(md.shape(x, 1)).max(axis=0)  # 1/m
        q[model.mode_slice(i)] = rng.normal(0.0, 0.1 / peak)
    return q, qd


def max_slope(model: ArmModel, q: np.ndarray) -> float:
    """The largest deflection slope |w_i'(x)| along any link in configuration q, rad."""
    out = 0.0
    for i, md in enumerate(model.modes):
        x = np.linspace(0.0, md.length, 201)
        out = max(out, float(np.abs(md.shape(x, 1) @ q[model.mode_slice(i)]).max()))
    return out


@pytest.mark.blas
def test_mass_matrix_symmetric_positive_definite(model):
    # the classical model's M is the kinetic energy of its kinematics: positive definite in any state
    model = ArmModel(model.arm, geometric_stiffening=False)
    rng = np.random.default_rng(1)
    for _ in range(50):
        q, _ = random_state(model, rng)
        M = model.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-15 * np.abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0


@pytest.mark.blas
def test_mass_matrix_positive_definite_with_stiffening_in_the_elastic_range(model):
    # with stiffening M = M_classical - H, H = d^2 V_g / dq'^2 of second order in the deflections
    # (the kinetic energy lost to foreshortening): positive definite while the slopes are small,
    # here below 0.25 rad (the catalogue Quanser arm keeps it to about 0.35 rad, the identified rigs
    # to 0.6-0.9: _kernels' docstring; at 0.25 rad link 2's root strain is about 0.1 %, mild steel's
    # yield)
    assert model.arm.geometric_stiffening
    classical = ArmModel(model.arm, geometric_stiffening=False)
    rng = np.random.default_rng(1)
    for _ in range(50):
        q, _ = elastic_state(model, rng)
        q[model.n_links :] *= min(1.0, 0.25 / max_slope(model, q))
        M = model.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-15 * np.abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0
        if model.n_modes:
            # and it differs from the classical M (H is not trivially zero) by second-order terms
            assert 0 < np.abs(classical.mass_matrix(q) - M).max() < 0.1 * np.abs(M).max()


@pytest.mark.slow
@pytest.mark.parametrize("stiffening", [True, False])
@pytest.mark.parametrize("name", ["quanser-2dsfl", "three-link", "one-link"])
def test_matches_symbolic_lagrangian(symbolic, name, stiffening):
    # A second derivation (sympy, quadrature of the kinetic energy of every point, and of
    # -V_g point by point with stiffening) agrees to round-off.
    model, oracle = symbolic(name, stiffening)
    rng = np.random.default_rng(2)
    for _ in range(3):
        q, qd = random_state(model, rng)
        M_ref, c_ref = oracle(q, qd)
        np.testing.assert_allclose(model.mass_matrix(q), M_ref, rtol=0, atol=1e-13 * np.abs(M_ref).max())
        np.testing.assert_allclose(model.bias(q, qd), c_ref, rtol=0, atol=1e-12 * np.abs(c_ref).max())


def test_mdot_minus_2c_is_skew(model):
    # C from the model's c by polarisation (Christoffel form); dM/dt = dM/dq . q' by a
    # Richardson-extrapolated central difference of M along q' (error ~1e-13 relative).
    rng = np.random.default_rng(3)
    q, qd = random_state(model, rng)

    def dM(h):
        return (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2 * h)

    Mdot = (4 * dM(5e-5) - dM(1e-4)) / 3
    S = Mdot - 2.0 * model.coriolis_matrix(q, qd)
    assert np.abs(S + S.T).max() < 1e-9 * np.abs(Mdot).max()
    assert np.abs(S).max() > 1e-3 * np.abs(Mdot).max()  # not trivially zero


@pytest.mark.slow
def test_energy_conserved_without_damping_or_torque():
    arm = preset("quanser-2dsfl")
    from dataclasses import replace

    arm = replace(arm, links=tuple(replace(ln, damping_ratio=0.0) for ln in arm.links))
    model = ArmModel(arm)
    assert model.data.stiffening  # the default model: T includes -V_g (geometric stiffening)
    rng = np.random.default_rng(4)
    q0, qd0 = random_state(model, rng)
    X, E = free_motion(model, np.concatenate([q0, qd0]), 1.0, tol=1e-13)
    assert np.abs(E - E[0]).max() / E[0] < 1e-8
    # and the arm really moved: the flexible coordinates exchanged energy
    assert np.ptp(X[:, model.n_coordinates]) > 0.1


def test_damping_dissipates_at_the_modal_rate():
    # dE/dt = -q'^T D q' with zero torque: the power identity of the full model
    model = ArmModel(preset("quanser-2dsfl"))
    rng = np.random.default_rng(5)
    q, qd = random_state(model, rng)
    qdd = model.accelerations(q, qd)

    def E(t):
        qq, vv = q + qd * t + 0.5 * qdd * t**2, qd + qdd * t
        k, p = model.energy(qq, vv)
        return k + p

    def D(h):
        return (E(h) - E(-h)) / (2 * h)

    # Richardson-extrapolated central difference: error O(h^4) with omega h ~ 1e-2
    h = 1e-5
    dEdt = (4 * D(h / 2) - D(h)) / 3
    expected = -qd @ model.damping_matrix() @ qd
    assert abs(dEdt - expected) < 1e-6 * abs(expected) + 1e-9


def test_rigid_limit_equals_textbook_two_link_arm():
    from dataclasses import replace

    arm = preset("quanser-2dsfl").with_modes(0)
    arm = replace(
        arm,
        hubs=(
            replace(arm.hubs[0], rotor_inertia=0.01),
            replace(arm.hubs[1], housing_inertia=0.0007, rotor_inertia=0.002),
        ),
    )
    model = ArmModel(arm)
    rng = np.random.default_rng(6)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.normal(0, 3, 2)
        M_ref, c_ref = rigid_two_link(arm, q[1], qd)
        np.testing.assert_allclose(model.mass_matrix(q), M_ref, rtol=1e-14, atol=1e-16)
        np.testing.assert_allclose(model.bias(q, qd), c_ref, rtol=1e-12, atol=1e-14)


@pytest.mark.blas
def test_reduced_hub_dynamics_reproduce_the_joint_accelerations(model):
    rng = np.random.default_rng(7)
    q, qd = elastic_state(model, rng)  # M22 positive definite (see elastic_state)
    tau = rng.normal(0, 0.5, model.n_links)
    qdd = model.accelerations(q, qd, tau)
    P, h = model.reduced_hub_dynamics(q, qd)
    N = model.n_links
    np.testing.assert_allclose(P @ qdd[:N] + h, tau, rtol=0, atol=1e-9 * (1 + np.abs(tau).max()))
    np.testing.assert_allclose(P, P.T, atol=1e-15)
    assert np.linalg.eigvalsh(P).min() > 0


@pytest.mark.blas
def test_linearisation_equals_finite_differences(model):
    rng = np.random.default_rng(8)
    theta = rng.uniform(-np.pi, np.pi, model.n_links)
    A, B, _, _ = model.linear_matrices(theta)
    n = model.n_coordinates
    x0 = np.concatenate([model.configuration(theta), np.zeros(n)])
    u0 = np.zeros(model.n_links)
    A_fd = np.zeros_like(A)
    for k in range(2 * n):
        h = 1e-6 * max(1.0, abs(x0[k]))
        e = np.zeros(2 * n)
        e[k] = h
        A_fd[:, k] = (model.state_derivative(x0 + e, u0) - model.state_derivative(x0 - e, u0)) / (2 * h)
    B_fd = np.zeros_like(B)
    for k in range(model.n_links):
        e = np.zeros(model.n_links)
        e[k] = 1e-3
        B_fd[:, k] = (model.state_derivative(x0, e) - model.state_derivative(x0, -e)) / 2e-3
    np.testing.assert_allclose(A, A_fd, rtol=0, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(B, B_fd, rtol=0, atol=1e-8 * np.abs(B).max())


@pytest.mark.blas
def test_python_control_poles_equal_modal_analysis(model):
    theta = np.linspace(0.2, -0.7, model.n_links)
    sys = model.linearize(theta)
    ma = model.modal_analysis(theta)
    poles = sys.poles()
    ev = ma.eigenvalues
    scale = np.abs(ev).max()
    # the N double rigid-body poles at 0 are defective: their numerical spread is ~sqrt(eps)
    poles = poles[np.abs(poles) > 1e-6 * scale]
    flex = ev[np.abs(ev) > 1e-6 * scale]
    assert ev.size - flex.size == 2 * model.n_links
    order = lambda z: z[np.lexsort((z.real, z.imag))]  # noqa: E731
    np.testing.assert_allclose(order(poles), order(flex), rtol=1e-9)
    assert sys.ninputs == model.n_links and sys.nstates == 2 * model.n_coordinates


def test_linearize_is_the_named_statespace_of_linear_matrices():
    model = ArmModel(preset("quanser-2dsfl"))
    theta = [0.3, -0.4]
    sys = model.linearize(theta, outputs=("hub_angle", "tip_deflection"))
    A, B, C, D = model.linear_matrices(theta, outputs=("hub_angle", "tip_deflection"))
    for got, want in zip((sys.A, sys.B, sys.C, sys.D), (A, B, C, D), strict=True):
        np.testing.assert_array_equal(got, want)
    assert sys.dt == 0
    names = model.coordinate_names
    assert sys.state_labels == names + [f"{s}_dot" for s in names]
    assert sys.input_labels == ["tau1", "tau2"]
    assert sys.output_labels == ["hub_angle1", "hub_angle2", "tip_deflection1", "tip_deflection2"]
    assert model.state_space == model.linearize  # the alias is the same method


@pytest.mark.blas
def test_free_joint_frequencies_are_undamped_poles():
    from dataclasses import replace

    arm = preset("quanser-2dsfl")
    arm = replace(arm, links=tuple(replace(ln, damping_ratio=0.0) for ln in arm.links))
    model = ArmModel(arm)
    sys = model.linearize([0.0, 0.5])
    poles = sys.poles()
    f = np.sort(np.abs(poles[poles.imag > 1e-3])) / (2 * np.pi)
    np.testing.assert_allclose(f, model.modal_analysis([0.0, 0.5]).free_joints_hz, rtol=1e-9)


def test_outputs_kinematics_consistent():
    model = ArmModel(preset("quanser-2dsfl"))
    arm = model.arm
    out = model.outputs(np.zeros(model.n_coordinates))
    np.testing.assert_allclose(
        out["tip_position"][-1], [arm.links[0].length + arm.links[1].length, 0], atol=1e-15
    )
    rng = np.random.default_rng(9)
    q, qd = random_state(model, rng)
    qdd = model.accelerations(q, qd, [0.3, -0.1])
    o = model.outputs(q, qd, qdd)
    h = 1e-4

    def pos(t):
        return model.outputs(q + qd * t + 0.5 * qdd * t**2)["tip_position"]

    # Richardson-extrapolated central differences along the path (error O(h^4))
    def d1(h):
        return (pos(h) - pos(-h)) / (2 * h)

    def d2(h):
        return (pos(h) - 2 * pos(0.0) + pos(-h)) / h**2

    vel_fd = (4 * d1(h / 2) - d1(h)) / 3
    acc_fd = (4 * d2(h / 2) - d2(h)) / 3
    np.testing.assert_allclose(o["tip_velocity"], vel_fd, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(o["tip_acceleration"], acc_fd, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(o["tip_angle"], o["hub_angle"] + o["tip_deflection_angle"])
    # gauge deflection angle: alpha_gauge = (2/3)(L/T) eps (the rig's conversion)
    L = np.array([ln.length for ln in arm.links])
    T = np.array([ln.thickness for ln in arm.links])
    np.testing.assert_allclose(o["gauge_deflection_angle"], 2 / 3 * L / T * o["root_strain"])


def test_static_tip_load_gauge_reads_deflection_angle():
    # A tip force F on a clamped massless-tip cantilever: w(l) = F l^3/(3 EI),
    # w''(0) = F l / EI, so alpha_gauge = (l/3) w''(0) = w(l)/l = alpha exactly (the
    # rig's calibration). Solve K delta = Phi(l) F for a one-link arm with many modes.
    from flexarm import Arm, Hub, Link

    model = ArmModel(
        Arm(links=(Link(length=0.3, mass=0.1, flexural_rigidity=2.0, modes=8),), hubs=(Hub(inertia=0.01),))
    )
    phi_l = model.data.phi_tip[0, :8]
    delta = phi_l * 1.0 / model.data.stiffness[1:]
    q = np.concatenate([[0.0], delta])
    o = model.outputs(q)
    # the modal series of a point load converges as sum 1/lambda_k^4: 8 modes leave ~1e-4
    assert abs(o["tip_deflection"][0] / (0.3**3 / (3 * 2.0)) - 1) < 2e-4
    # curvature converges slowly in modes (w'' of a point load): a few per cent with 8
    assert abs(o["gauge_deflection_angle"][0] / o["tip_deflection_angle"][0] - 1) < 0.03


def _locked_modes_and_gauge_ratios(model: ArmModel, n: int = 2) -> list[tuple[float, float]]:
    """(Hz, gauge 2 / gauge 1) of the model's first ``n`` modes with both joints held, straight arm."""
    import scipy.linalg

    M = model.mass_matrix(model.configuration([0.0, 0.0]))
    K = model.stiffness_matrix()
    N = model.n_links
    lam, vec = scipy.linalg.eigh(K[N:, N:], M[N:, N:])
    C, _ = model.output_matrix(("gauge_deflection_angle",))
    out = []
    for k in range(n):
        v = np.zeros(model.n_coordinates)
        v[N:] = vec[:, k]
        g = C @ v
        out.append((float(np.sqrt(lam[k]) / (2 * np.pi)), float(g[1] / g[0])))
    return out


@pytest.mark.blas
@pytest.mark.parametrize("payload_mass", [0.157, 0.4])
@pytest.mark.parametrize("housing", [0.0, 0.04, 0.08])
def test_locked_joint_modes_and_their_gauge_ratios_agree_with_finite_elements(payload_mass, housing):
    # the oracle: the same arm in Hermite beam elements (tests/oracles.py, no assumed modes). What the
    # identification reads from the rig's free ringing is each mode's frequency and the ratio of the two
    # gauges in it (which no gauge scale changes between modes), so the model must get both: payload mass
    # and hub-2 housing inertia each lower the first frequency, but a heavier payload raises that mode's
    # gauge ratio and a heavier housing lowers it (docs/design.md, section 1)
    from dataclasses import replace

    from flexarm.params import Payload
    from oracles import locked_chain_modes

    arm = preset("quanser-2dsfl")
    h1, h2 = arm.hubs
    pl = arm.payload
    arm = replace(
        arm,
        hubs=(h1, replace(h2, housing_inertia=housing)),
        payload=Payload(mass=payload_mass, inertia=pl.inertia * payload_mass / pl.mass),
    )
    fe = locked_chain_modes(arm, n_modes=2)
    four = replace(arm, links=tuple(replace(ln, modes=4, damping_ratio=0.01) for ln in arm.links))
    # measured: frequencies within 7e-6 (the assumed modes are the loaded links' own), gauge ratios
    # within 0.4 % / 1.4 % (first / second mode) with the preset's 2 modes per link, 0.12 % with 4
    for model, ratio_tol in ((ArmModel(arm), (0.005, 0.02)), (ArmModel(four), (0.002, 0.002))):
        got = _locked_modes_and_gauge_ratios(model)
        for (f, r), (f_fe, r_fe), tol in zip(got, fe, ratio_tol):
            assert abs(f / f_fe - 1) < 1e-4, (f, f_fe)
            assert abs(r / r_fe - 1) < tol, (r, r_fe)
    # the directions that separate the two parameters, from the oracle alone
    base = locked_chain_modes(preset("quanser-2dsfl"), n_modes=1)[0]
    if payload_mass > 0.157 and housing == 0.0:
        assert fe[0][0] < base[0] and fe[0][1] > base[1]
    if housing > 0.0 and payload_mass == 0.157:
        assert fe[0][0] < base[0] and fe[0][1] < base[1]
