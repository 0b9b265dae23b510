"""A cable spring from the base to a hub's housing (params.Hub.cable_stiffness): physical facts.

Oracles: the cantilever under a tip couple (Euler-Bernoulli, closed form), the
textbook rigid two-link arm (its mass matrix, tests/oracles.py) and conservation
of energy.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from conftest import free_motion
from flexarm import ArmModel, ConfigError, Hub, preset
from oracles import rigid_two_link


def _with_cable(arm, k: float, preload: float = 0.0):
    return replace(arm, hubs=(arm.hubs[0], replace(arm.hubs[1], cable_stiffness=k, cable_preload=preload)))


def _held_equilibrium(model: ArmModel, theta: np.ndarray) -> np.ndarray:
    """q with the joints held at ``theta`` and the modes at rest: the modal rows of M q'' vanish.

    The elastic force is read from the compiled kernel (M q'' at q' = 0, tau = 0:
    -c - K q - f_cable with c = 0), which is affine in the modal coordinates, so
    one linear solve finds the equilibrium.
    """
    N, n = model.n_links, model.n_coordinates

    def force(q: np.ndarray) -> np.ndarray:
        return model.mass_matrix(q) @ model.accelerations(q, np.zeros(n), np.zeros(N))

    q0 = np.concatenate([theta, np.zeros(n - N)])
    f0 = force(q0)[N:]
    h = 1e-4  # m: small enough to keep M(q) positive definite; the force is affine, so exact
    J = np.column_stack([(force(q0 + h * e)[N:] - f0) / h for e in np.eye(n)[N:]])
    q = q0.copy()
    q[N:] = np.linalg.solve(J, -f0)
    return q


@pytest.mark.blas
@pytest.mark.parametrize(("k", "preload"), [(0.0, 0.05), (0.1, 0.02), (2.0, 0.2), (40.0, 4.0)])
def test_a_cable_bends_link_1_at_rest_as_a_tip_couple_bends_a_cantilever(k, preload):
    # Joints held at theta1, the cable puts the couple C = M0 - k (theta1 + w'(l)) on the housing
    # (link 1's tip frame). A cantilever under a tip couple: w'' = C / EI uniform, so
    # w'(l) = C l / EI and w(l) = C l^2 / (2 EI); eliminating C,
    # w'(l) = (M0 - k theta1) (l / EI) / (1 + k l / EI). Link 2 carries no load: straight.
    arm = _with_cable(preset("quanser-2dsfl"), k, preload)
    model = ArmModel(arm)
    q = _held_equilibrium(model, np.array([0.3, -0.2]))
    EI, ln = arm.links[0].EI, arm.links[0].length
    slope = (preload - k * 0.3) * (ln / EI) / (1 + k * ln / EI)
    couple = slope * EI / ln
    o = model.outputs(q)
    # the clamped-mass modes hold a tip couple well: 2 modes leave 6e-6 (measured)
    assert o["tip_deflection_angle"][0] == pytest.approx(couple * ln / (2 * EI), rel=1e-4)
    model_slope = float(model.data.dphi_tip[0, :2] @ q[model.mode_slice(0)])
    assert model_slope == pytest.approx(slope, rel=1e-4)
    np.testing.assert_allclose(q[model.mode_slice(1)], 0.0, atol=1e-9 * np.abs(q[model.mode_slice(0)]).max())
    # the replay's initial state (validate.replay starts a record at rest): the same equilibrium
    scale = np.abs(q[model.mode_slice(0)]).max()
    np.testing.assert_allclose(model.rest_configuration([0.3, -0.2]), q, rtol=1e-9, atol=1e-9 * scale)
    plain = ArmModel(preset("quanser-2dsfl"))
    np.testing.assert_array_equal(plain.rest_configuration([0.3, -0.2]), plain.configuration([0.3, -0.2]))


def test_a_relaxed_cable_does_nothing_and_no_cable_is_the_old_model():
    base = ArmModel(preset("quanser-2dsfl"))
    relaxed = ArmModel(_with_cable(preset("quanser-2dsfl"), 5.0, 1.5))  # relaxed at M0 / k = 0.3 rad
    rng = np.random.default_rng(3)
    qd = rng.normal(0, 0.5, base.n_coordinates)
    q = base.configuration([0.3, 0.7])  # housing angle theta1 = 0.3, links straight
    tau = [0.2, -0.1]
    np.testing.assert_array_equal(relaxed.accelerations(q, qd, tau), base.accelerations(q, qd, tau))
    assert relaxed.energy(q, qd)[1] == pytest.approx(-(1.5**2) / (2 * 5.0), rel=1e-14)  # V's minimum
    off = ArmModel(_with_cable(preset("quanser-2dsfl"), 0.0, 0.0))
    q2 = q + rng.normal(0, 1e-3, q.size)
    np.testing.assert_array_equal(off.accelerations(q2, qd, tau), base.accelerations(q2, qd, tau))


@pytest.mark.blas
def test_rigid_arm_on_a_cable_swings_at_the_textbook_frequency():
    # Rigid links (no modes): the cable acts on theta1 alone, so about theta2 the free arm
    # swings at omega^2 = k / (M11 - M12^2 / M22), M from the textbook two-link arm.
    arm = _with_cable(preset("quanser-2dsfl").with_modes(0), 0.14)
    model = ArmModel(arm)
    theta2 = 0.4
    A, _, _, _ = model.linear_matrices([0.0, theta2])
    M, _ = rigid_two_link(arm, theta2, np.zeros(2))
    w2 = 0.14 / (M[0, 0] - M[0, 1] ** 2 / M[1, 1])
    ev = np.linalg.eigvals(A)
    swing = ev[np.abs(ev) > 1e-9]
    np.testing.assert_allclose(np.sort(swing.imag), [-np.sqrt(w2), np.sqrt(w2)], rtol=1e-12)
    np.testing.assert_allclose(swing.real, 0.0, atol=1e-12)


def test_the_cables_force_stiffness_and_potential_are_one_field_in_every_method():
    # The compiled right-hand side, elastic_force, the potential of energy() and stiffness_matrix
    # are four statements of one conservative field: f = dV/dq, K = df/dq, and the kernel's
    # M q'' = [tau; 0] - c - f - D q'; reduced_hub_dynamics stays exact with it.
    arm = _with_cable(preset("quanser-2dsfl"), 0.7, -0.3)
    model = ArmModel(arm)
    rng = np.random.default_rng(11)
    n, N = model.n_coordinates, model.n_links
    q = np.concatenate([[0.4, -0.9], rng.normal(0, 2e-3, n - N)])
    qd = rng.normal(0, 0.3, n)
    tau = np.array([0.3, -0.05])
    f = model.elastic_force(q)
    c = model.bias(q, qd)
    rhs = np.concatenate([tau, np.zeros(n - N)]) - c - f - model.damping_matrix() @ qd
    lhs = model.mass_matrix(q) @ model.accelerations(q, qd, tau)
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-12 * np.abs(rhs).max())
    h = 1e-6
    grad = [(model.energy(q + h * e, qd)[1] - model.energy(q - h * e, qd)[1]) / (2 * h) for e in np.eye(n)]
    np.testing.assert_allclose(grad, f, rtol=0, atol=1e-7 * np.abs(f).max())
    jac = np.column_stack(
        [(model.elastic_force(q + h * e) - model.elastic_force(q - h * e)) / (2 * h) for e in np.eye(n)]
    )
    K = model.stiffness_matrix()
    np.testing.assert_allclose(jac, K, rtol=0, atol=1e-8 * np.abs(K).max())
    assert np.abs(K[:N, N:]).max() > 0  # the cable couples joint 1 to link 1's modes
    P, hh = model.reduced_hub_dynamics(q, qd)
    qdd = model.accelerations(q, qd, tau)
    np.testing.assert_allclose(P @ qdd[:N] + hh, tau, rtol=0, atol=1e-9)


@pytest.mark.blas
def test_modal_analysis_counts_the_swing_on_a_cable_as_a_mode():
    # Without a cable the free arm has N rigid-body zeros; a cable on hub 2's housing turns one
    # into a swing of the whole arm about joint 1 (rigid arm: the textbook frequency above), listed
    # with the flexible modes and with its own (zero) damping ratio, in order.
    arm = _with_cable(preset("quanser-2dsfl").with_modes(0), 0.14)
    M, _ = rigid_two_link(arm, 0.4, np.zeros(2))
    ma = ArmModel(arm).modal_analysis([0.0, 0.4])
    w = np.sqrt(0.14 / (M[0, 0] - M[0, 1] ** 2 / M[1, 1]))
    np.testing.assert_allclose(ma.free_joints_hz, [w / (2 * np.pi)], rtol=1e-10)
    np.testing.assert_allclose(ma.damping_ratios, [0.0], atol=1e-12)
    flex = ArmModel(_with_cable(preset("quanser-2dsfl"), 0.14)).modal_analysis([0.0, 0.4])
    plain = ArmModel(preset("quanser-2dsfl")).modal_analysis([0.0, 0.4])
    assert flex.free_joints_hz.size == flex.damping_ratios.size == plain.free_joints_hz.size + 1
    assert flex.free_joints_hz[0] < 0.2 < plain.free_joints_hz[0]  # the swing, then the flexible modes
    np.testing.assert_allclose(flex.free_joints_hz[1:], plain.free_joints_hz, rtol=1e-2)


@pytest.mark.slow
def test_energy_with_a_cable_is_conserved_without_damping_or_torque():
    arm = _with_cable(preset("quanser-2dsfl"), 3.0, -1.2)  # relaxed at -0.4 rad
    arm = replace(arm, links=tuple(replace(ln, damping_ratio=0.0) for ln in arm.links))
    model = ArmModel(arm)
    n = model.n_coordinates
    x0 = np.concatenate([model.configuration([0.5, -0.3]), np.zeros(n)])
    x0[n] = 1.5  # swinging about joint 1 through the cable's relaxed angle

    X, E = free_motion(model, x0, 2.0, samples=41)
    assert np.abs(E - E[0]).max() / E[0] < 1e-8
    pot = np.array([model.energy(x[:n], x[n:])[1] for x in X])
    assert np.ptp(pot) > 0.1 * E[0]  # the cable really stored and returned energy


def test_a_cable_on_the_base_hub_is_refused_in_one_line():
    arm = preset("quanser-2dsfl")
    with pytest.raises(
        ConfigError,
        match=r"^hubs\[0\]\.cable_stiffness = 0\.1: must be 0 \(hub 0's housing is the fixed base\)$",
    ):
        replace(arm, hubs=(replace(arm.hubs[0], cable_stiffness=0.1), arm.hubs[1]))
    with pytest.raises(
        ConfigError,
        match=r"^hubs\[0\]\.cable_preload = -0\.1: must be 0 \(hub 0's housing is the fixed base\)$",
    ):
        replace(arm, hubs=(replace(arm.hubs[0], cable_preload=-0.1), arm.hubs[1]))
    with pytest.raises(ConfigError, match=r"^hub\.cable_stiffness = -1: must be >= 0$"):
        Hub(inertia=0.01, cable_stiffness=-1)
    with pytest.raises(
        ConfigError, match=r"^hub\.cable_preload = 1e\+300: must be between -1e6 and 1e6 N m$"
    ):
        Hub(inertia=0.01, cable_preload=1e300)
    # an optimiser stepping off its 0 bound lands on tiny springs (2e-15 once): harmless, accepted
    assert Hub(inertia=0.01, cable_stiffness=2e-15).cable_stiffness == 2e-15
