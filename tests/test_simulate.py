"""The sampled-data simulator: integrator order, peers, exactness, energy, contracts, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp
from scipy.stats import linregress

from flexarm import (
    Arm,
    ArmModel,
    ConfigError,
    DivergenceError,
    Hub,
    Link,
    Payload,
    SimulationResult,
    preset,
    preset_hardware,
    simulate,
    simulate_batch,
)
from flexarm.control import LinearController, lqr, open_loop, state_feedback
from flexarm.hardware import Drive, Sensors
from flexarm.signals import BandLimitedNoise, Sinusoid, SmoothSquare

IDEAL = Sensors(encoder_resolution=(0.0,), gauge_noise=(0.0,))


def one_link(modes=1, **kw):
    return Arm(
        links=(Link(length=0.4, mass=0.3, flexural_rigidity=5.0, modes=modes, damping_ratio=0.02),),
        hubs=(Hub(inertia=0.02),),
        payload=Payload(mass=0.05, inertia=1e-5),
        **kw,
    )


@pytest.fixture(scope="module")
def loop():
    """A one-link flexible arm under LQR designed on its own 1-mode model."""
    plant = ArmModel(one_link(modes=2))
    drives = (Drive(ktg=1.0, current_limit=2.0),)
    ctrl, info = lqr(ArmModel(one_link(modes=1)), drives)
    return plant, drives, ctrl


def test_rk4_is_fourth_order():
    plant = ArmModel(preset("quanser-2dsfl").with_modes(1))
    hw = preset_hardware("quanser-2dsfl")
    kw = dict(
        controller=open_loop(2),
        drives=hw.drives,
        sensors=hw.sensors,
        duration=0.1,
        sample_rate=200.0,
        reference=[Sinusoid(0.3, 3.0), Sinusoid(0.05, 5.0)],
    )
    ref = simulate(plant, substeps=256, **kw)
    steps = np.array([4, 8, 16, 32])
    err = [np.abs(simulate(plant, substeps=int(s), **kw).q[-1] - ref.q[-1]).max() for s in steps]
    fit = linregress(np.log(1.0 / steps), np.log(err))
    assert 3.8 < fit.slope < 4.3, (fit.slope, err)


def test_agrees_with_dop853_under_continuous_feedback():
    # hub viscous friction and a smooth disturbance: continuous feedback inside the plant
    model = ArmModel(one_link(modes=2))
    b = 0.05
    drives = (Drive(ktg=1.0, viscous_friction=b),)
    dist = Sinusoid(0.2, 2.0)
    res = simulate(
        model,
        controller=open_loop(1),
        drives=drives,
        sensors=IDEAL,
        duration=1.0,
        disturbance=[dist],
        substeps=20,
        qd0=[1.0, 0.0, 0.0],
    )

    def f(t, x):
        return model.state_derivative(x, [dist(np.array([t]))[0] - b * x[3]])

    sol = solve_ivp(
        f,
        (0, 1.0),
        np.concatenate([np.zeros(3), [1.0, 0, 0]]),
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        t_eval=res.t,
    )
    np.testing.assert_allclose(res.q, sol.y[:3].T, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.qd, sol.y[3:].T, rtol=0, atol=1e-8)


@pytest.mark.blas
def test_zero_order_hold_exact_on_a_linear_plant():
    # rigid link with viscous friction: J theta'' = ktg u - b theta' is linear; the held input
    # must give exactly the exact discretisation expm([[A, B], [0, 0]] Ts).
    J, b, ktg, fs = 0.02, 0.01, 0.5, 100.0
    arm = Arm(links=(Link(length=0.3, mass=0.1, flexural_rigidity=1.0, modes=0),), hubs=(Hub(inertia=J),))
    m_rod = 0.1 * 0.3**2 / 3
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, (51, 1))
    res = simulate(
        arm,
        controller=open_loop(1),
        drives=(Drive(ktg=ktg, viscous_friction=b),),
        sensors=IDEAL,
        sample_rate=fs,
        duration=0.5,
        reference=u,
        substeps=40,
    )
    Jt = J + m_rod
    A = np.array([[0.0, 1.0], [0.0, -b / Jt]])
    B = np.array([[0.0], [ktg / Jt]])
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, 3))]]) / fs)
    Ad, Bd = E[:2, :2], E[:2, 2:]
    x = np.zeros(2)
    for k in range(50):
        x = Ad @ x + Bd @ u[k]
        np.testing.assert_allclose([res.q[k + 1, 0], res.qd[k + 1, 0]], x, rtol=1e-11, atol=1e-13)


def test_energy_balance(loop):
    plant, drives, ctrl = loop
    drives = (Drive(ktg=1.0, current_limit=2.0, viscous_friction=0.01, coulomb_friction=0.02),)
    res = simulate(
        plant,
        controller=ctrl,
        drives=drives,
        sensors=IDEAL,
        duration=3.0,
        substeps=16,
        reference=[SmoothSquare(0.5, 0.5, rise_time=0.2)],
        disturbance=[Sinusoid(0.05, 1.3)],
    )
    E = res.energy(plant)
    balance = res.work[:, 0] - res.work[:, 1] - (E - E[0])
    assert np.abs(balance).max() < 1e-6 * np.abs(res.work).max()
    assert res.work[-1, 1] > 0.01 * res.work[-1, 0]  # dissipation really entered


def test_saturation_respected(loop):
    plant, _, ctrl = loop
    drives = (Drive(ktg=1.0, current_limit=0.3),)
    res = simulate(
        plant,
        controller=ctrl,
        drives=drives,
        sensors=IDEAL,
        duration=2.0,
        reference=[SmoothSquare(0.8, 0.5, rise_time=0.05)],
    )
    assert np.abs(res.current).max() <= 0.3
    assert np.abs(res.current_command).max() > 0.3
    np.testing.assert_array_equal(res.torque, 1.0 * res.current)


def test_same_seed_same_run_bit_for_bit(loop):
    plant, drives, ctrl = loop
    sens = Sensors(encoder_resolution=(1e-4,), gauge_noise=(1e-3,))
    kw = dict(
        controller=ctrl,
        drives=drives,
        sensors=sens,
        duration=1.0,
        reference=[Sinusoid(0.3, 1.0)],
        disturbance=[BandLimitedNoise(0.01, 5.0, seed=3, duration=2.0)],
    )
    a, b, c = simulate(plant, seed=7, **kw), simulate(plant, seed=7, **kw), simulate(plant, seed=8, **kw)
    for k in SimulationResult._ARRAYS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert not np.array_equal(a.measurement, c.measurement)
    # encoder quantisation really applied
    q = a.measurement[:, 0] / 1e-4
    np.testing.assert_allclose(q, np.round(q), atol=1e-6)


def test_python_controller_path_equals_compiled(loop):
    plant, drives, ctrl = loop

    class Wrapped:  # the same law, through the Python protocol
        n_inputs = 1
        name = "wrapped"

        def initial_state(self):
            return ctrl.initial_state()

        def step(self, state, y, r):
            return ctrl.step(state, y, r)

    kw = dict(drives=drives, sensors=IDEAL, duration=1.0, reference=[Sinusoid(0.3, 1.0)], delay=True)
    a = simulate(plant, controller=ctrl, **kw)
    b = simulate(plant, controller=Wrapped(), **kw)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(a.current[0], [0.0])  # one-sample delay: nothing applied at t = 0


def test_batch_equals_single_runs(loop):
    plant, drives, ctrl = loop
    cases = [
        dict(
            controller=ctrl,
            drives=drives,
            duration=0.5,
            seed=s,
            sensors=Sensors(encoder_resolution=(1e-4,), gauge_noise=(1e-3,)),
            reference=[Sinusoid(0.2 + 0.1 * s, 1.0)],
        )
        for s in range(4)
    ]
    batch = simulate_batch(plant, cases, workers=2)
    for kw, r in zip(cases, batch):
        alone = simulate(plant, **kw)
        np.testing.assert_array_equal(alone.q, r.q)
        np.testing.assert_array_equal(alone.measurement, r.measurement)


def test_divergence_is_an_error(loop):
    plant, drives, _ = loop
    bad = state_feedback([[-50.0, 0.0, -5.0, 0.0]])  # positive feedback
    with pytest.raises(DivergenceError, match=r"diverged at t = .* s .*sample_rate .*substeps") as exc:
        simulate(plant, controller=bad, drives=(Drive(ktg=1.0),), duration=5.0, qd0=[0.1, 0, 0])
    assert exc.value.time > 0 and exc.value.state.shape == (6,)
    res = simulate(
        plant,
        controller=bad,
        drives=(Drive(ktg=1.0),),
        duration=5.0,
        qd0=[0.1, 0, 0],
        raise_on_divergence=False,
    )
    assert not res.success and "diverged" in res.message


@pytest.mark.parametrize("suffix", [".npz", ".mat", ".csv"])
def test_export_round_trip(loop, tmp_path, suffix):
    plant, drives, ctrl = loop
    res = simulate(plant, controller=ctrl, drives=drives, duration=0.2, reference=[Sinusoid(0.3, 1.0)])
    back = SimulationResult.load(res.save(tmp_path / f"run{suffix}"))
    for k in SimulationResult._ARRAYS:
        np.testing.assert_array_equal(getattr(back, k), getattr(res, k))
    assert back.config["sample_rate_hz"] == 500.0 and back.config["arm"]["links"][0]["length"] == 0.4
    assert not list(tmp_path.glob("*.part"))


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(sample_rate=0.0), r"sample_rate = 0.0: must be a finite number > 0 \(Hz\)"),
        (dict(sample_rate=-5), r"sample_rate = -5"),
        (dict(duration=-1.0), r"duration = -1.0: must be a finite number > 0 \(s\)"),
        (dict(substeps=0), r"substeps = 0: must be an integer >= 1"),
        (dict(reference=np.zeros((3, 1))), r"reference: array of shape \(3, 1\), expected \(51, 1\)"),
        (dict(q0=[np.nan, 0, 0]), r"q0 = \[nan, 0.0, 0.0\]: all entries must be finite"),
        (dict(q0=[0.0, 0.0]), r"q0: shape \(2,\), expected \(3,\)"),
        (
            dict(sample_rat=500.0),
            r"unknown option of simulate\(\): 'sample_rat' \(did you mean 'sample_rate'\?\)",
        ),
    ],
)
def test_bad_input_one_line(loop, kw, match):
    plant, drives, ctrl = loop
    base = dict(controller=ctrl, drives=drives, duration=0.1)
    base.update(kw)
    with pytest.raises(ConfigError, match=match) as exc:
        simulate(plant, **base)
    assert "\n" not in str(exc.value)


def test_controller_returning_wrong_shape(loop):
    plant, drives, _ = loop

    class Bad:
        n_inputs = 1

        def initial_state(self):
            return np.zeros(0)

        def step(self, s, y, r):
            return np.zeros(2), s

    with pytest.raises(ConfigError, match=r"controller.step returned current of shape \(2,\)"):
        simulate(plant, controller=Bad(), drives=drives, duration=0.1)


def test_linear_controller_shapes_checked():
    with pytest.raises(ConfigError, match=r"LinearController.Dc: shape \(1, 3\), expected \(1, 5\)"):
        LinearController(np.zeros((0, 0)), np.zeros((0, 5)), np.zeros((1, 0)), np.zeros((1, 3)))


def test_step_and_user_function_disturbances_on_a_rigid_link():
    # J theta'' = d(t): a step at a sample instant gives theta = d (t - t0)^2 / (2 J) exactly
    J = 0.05
    arm = Arm(links=(Link(length=0.3, mass=0.1, flexural_rigidity=1.0, modes=0),), hubs=(Hub(inertia=J),))
    Jt = J + 0.1 * 0.3**2 / 3
    from flexarm.signals import Step

    kw = dict(
        controller=open_loop(1), drives=(Drive(ktg=1.0),), sensors=IDEAL, sample_rate=100.0, duration=1.0
    )
    res = simulate(arm, disturbance=[Step(0.2, time=0.3)], **kw)
    t = res.t
    expected = np.where(t > 0.3, 0.2 * (t - 0.3) ** 2 / (2 * Jt), 0.0)
    np.testing.assert_allclose(res.q[:, 0], expected, rtol=1e-12, atol=1e-15)
    # a user function of time (vectorised): d(t) = 0.1 t, theta = 0.1 t^3 / (6 J)
    res = simulate(arm, disturbance=lambda tt: 0.1 * tt[:, None], **kw)
    np.testing.assert_allclose(res.q[:, 0], 0.1 * t**3 / (6 * Jt), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(res.disturbance[:, 0], 0.1 * t)


def test_joint_torque_is_recorded_and_matches_the_closed_form_of_a_viscous_rigid_joint():
    # J theta'' = u - b theta' under a constant current u (ktg = 1): theta' = u/b (1 - e^(-b t / J)),
    # so the torque acting on the joint is u - b theta' = u e^(-b t / J), N m
    J, b, u = 0.02, 0.05, 0.3
    arm = Arm(links=(Link(length=0.3, mass=0.1, flexural_rigidity=1.0, modes=0),), hubs=(Hub(inertia=J),))
    Jt = J + 0.1 * 0.3**2 / 3
    res = simulate(
        arm,
        controller=open_loop(1),
        drives=(Drive(ktg=1.0, viscous_friction=b),),
        duration=1.0,
        reference=np.full((501, 1), u),
        substeps=20,
    )
    np.testing.assert_allclose(res["joint_torque1"], u * np.exp(-b * res.t / Jt), rtol=0, atol=1e-10)
    np.testing.assert_array_equal(res.joint_torque[:, 0], res["joint_torque1"])


def test_labels_index_every_column(loop):
    plant, drives, ctrl = loop
    res = simulate(plant, controller=ctrl, drives=drives, duration=0.1, reference=[Sinusoid(0.3, 1.0)])
    assert res.labels["q"] == ["theta1", "delta1_1", "delta1_2"]
    assert res.labels["measurement"] == ["measured_theta1", "measured_alpha1", "measured_theta1_dot",
                                         "measured_alpha1_dot"]  # fmt: skip
    np.testing.assert_array_equal(res["delta1_2_dot"], res.qd[:, 2])
    np.testing.assert_array_equal(res["measured_theta1_dot"], res.measurement[:, 2])
    np.testing.assert_array_equal(res["work_dissipated"], res.work[:, 1])
    with pytest.raises(ConfigError, match=r"unknown signal 'theta_1' \(did you mean 'theta1'\?\)"):
        res["theta_1"]


def test_drives_are_required_and_sensors_default_to_ideal(loop):
    plant, drives, ctrl = loop
    with pytest.raises(ConfigError, match=r"drives: give 1 Drive objects .*preset_hardware"):
        simulate(plant, controller=ctrl, duration=0.1)
    res = simulate(plant, controller=ctrl, drives=drives, duration=0.1, q0=[0.1234567, 0.0, 0.0])
    assert res.measurement[0, 0] == 0.1234567  # no encoder quantisation, no noise


def test_a_monitoring_observer_follows_the_package_contract():
    # simulate(observer=...) steps the observer on (theta, theta_dot, tau) like the composite law:
    # an ESO watching a rigid joint pushed by a constant torque finds it (P0 theta'' = tau + d)
    from flexarm.observers import ESO

    J = 0.05
    arm = Arm(links=(Link(length=0.3, mass=0.1, flexural_rigidity=1.0, modes=0),), hubs=(Hub(inertia=J),))
    Jt = J + 0.1 * 0.3**2 / 3
    res = simulate(
        arm,
        controller=state_feedback([[4.0, 0.0, 0.4, 0.0]]),
        observer=ESO(P0=[Jt], dt=0.002, bandwidth=40.0),
        drives=(Drive(ktg=1.0),),
        duration=2.0,
        disturbance=[lambda t: np.full(t.shape, 0.2)],
    )
    assert abs(res.estimates["eso"][-1, 0] - 0.2) < 1e-3


def test_first_format_results_still_load(loop, tmp_path):
    # a flexarm-result-1 file has no joint torque: it is rebuilt from the drives in its config
    plant, _, ctrl = loop
    drives = (Drive(ktg=1.0, current_limit=2.0, viscous_friction=0.01, coulomb_friction=0.02),)
    res = simulate(plant, controller=ctrl, drives=drives, duration=0.2, reference=[Sinusoid(0.3, 1.0)])
    path = res.save(tmp_path / "new.npz")
    with np.load(path) as z:
        data = {k: z[k] for k in z.files if k not in ("metadata", "joint_torque")}
        meta = __import__("json").loads(str(z["metadata"]))
    meta["format"] = "flexarm-result-1"
    del meta["shapes"]["joint_torque"]
    np.savez(tmp_path / "old.npz", metadata=np.array(__import__("json").dumps(meta)), **data)
    back = SimulationResult.load(tmp_path / "old.npz")
    np.testing.assert_array_equal(back.joint_torque, res.joint_torque)
    meta["format"] = "flexarm-result-9"
    np.savez(tmp_path / "future.npz", metadata=np.array(__import__("json").dumps(meta)), **data)
    with pytest.raises(ConfigError, match=r"result format 'flexarm-result-9'; this flexarm reads"):
        SimulationResult.load(tmp_path / "future.npz")
