"""A constant torque on a joint (params.Hub.joint_preload): physical facts.

Oracles: the drive's own torque (the joint torque enters the equations of motion
exactly as a drive torque does), the potential -tau theta_i it derives from, and
the static balance of a hub held by a servo.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from flexarm import ArmModel, ConfigError, Hub, load_arm, preset
from flexarm.control import state_feedback
from flexarm.hardware import Drive, Sensors
from flexarm.simulate import simulate


def _with_joint_preload(arm, tau1: float, tau2: float):
    return replace(
        arm, hubs=(replace(arm.hubs[0], joint_preload=tau1), replace(arm.hubs[1], joint_preload=tau2))
    )


def test_a_joint_preload_acts_as_the_drives_own_torque_and_derives_from_its_potential():
    base = ArmModel(preset("quanser-2dsfl"))
    tj = np.array([0.07, -0.02])
    model = ArmModel(_with_joint_preload(preset("quanser-2dsfl"), *tj))
    rng = np.random.default_rng(5)
    n, N = model.n_coordinates, model.n_links
    q = np.concatenate([[0.4, -0.9], rng.normal(0, 2e-3, n - N)])
    qd = rng.normal(0, 0.3, n)
    tau = np.array([0.3, -0.05])
    # the compiled right-hand side: the same accelerations as the drives giving tau + tau_j
    np.testing.assert_allclose(
        model.accelerations(q, qd, tau), base.accelerations(q, qd, tau + tj), rtol=1e-13
    )
    # f = dV/dq with V = ... - tau_j . theta, no stiffness of its own, and the reduced hub
    # dynamics P theta'' + h = tau stay exact
    f = model.elastic_force(q)
    np.testing.assert_allclose(f, base.elastic_force(q) - np.concatenate([tj, np.zeros(n - N)]), rtol=1e-14)
    np.testing.assert_allclose(model.energy(q, qd)[1], base.energy(q, qd)[1] - tj @ q[:N], rtol=1e-14)
    h = 1e-6
    grad = [(model.energy(q + h * e, qd)[1] - model.energy(q - h * e, qd)[1]) / (2 * h) for e in np.eye(n)]
    np.testing.assert_allclose(grad, f, rtol=0, atol=1e-7 * np.abs(f).max())
    np.testing.assert_array_equal(model.stiffness_matrix(), base.stiffness_matrix())
    P, hh = model.reduced_hub_dynamics(q, qd)
    np.testing.assert_allclose(P @ model.accelerations(q, qd, tau)[:N] + hh, tau, rtol=0, atol=1e-9)
    # held hubs: a torque between housing and link bends nothing
    np.testing.assert_array_equal(model.rest_configuration([0.3, -0.2]), base.rest_configuration([0.3, -0.2]))


@pytest.mark.parametrize("tau2", [-0.02, 0.05])
def test_a_hub_held_by_its_servo_carries_a_joint_preload_as_a_constant_current(tau2):
    # A PD servo on each hub of the rigid arm, no friction: at rest the drive cancels the joint
    # torque, so the current is -tau / Ktg and the hub sits tau / (Ktg Kp) off its reference (pushed
    # the torque's way), and
    # hub 1, which the torque's reaction on link 1's tip would turn, carries none of it.
    arm = _with_joint_preload(preset("quanser-2dsfl").with_modes(0), 0.0, tau2)
    kp, kd, ktg = 20.0, 2.0, 0.87
    drives = (Drive(ktg=8.925, viscous_friction=4.0), Drive(ktg=ktg, viscous_friction=0.1))
    res = simulate(
        ArmModel(arm),
        controller=state_feedback([[kp, 0.0, kd, 0.0], [kp, 0.0, kd, 0.0]]),
        drives=drives,
        sensors=Sensors(),
        sample_rate=500.0,
        duration=6.0,
        reference=[lambda t: np.full_like(t, 0.2), lambda t: np.full_like(t, -0.3)],
    )
    assert res.current[-1, 1] == pytest.approx(-tau2 / ktg, rel=1e-4)
    assert res.q[-1, 1] == pytest.approx(-0.3 + tau2 / (ktg * kp), rel=1e-4)
    assert abs(res.current[-1, 0]) < 1e-6 * abs(res.current[-1, 1])


def test_a_joint_preload_round_trips_through_toml_and_bad_values_are_refused_in_one_line(tmp_path):
    arm = _with_joint_preload(preset("quanser-2dsfl"), 0.0, -0.0189)
    path = tmp_path / "arm.toml"
    arm.save(path)
    assert "joint_preload = -0.0189" in path.read_text()
    assert load_arm(path) == arm
    with pytest.raises(ConfigError, match=r"^hub\.joint_preload = nan: must be finite$"):
        Hub(inertia=0.01, joint_preload=float("nan"))
    with pytest.raises(
        ConfigError, match=r"^hub\.joint_preload = 1e\+300: must be between -1e6 and 1e6 N m$"
    ):
        Hub(inertia=0.01, joint_preload=1e300)
