"""Disturbance observers (ESO, SMO) and the composite controller: facts from their theory."""

from __future__ import annotations

import numpy as np
import pytest

from flexarm import Arm, ConfigError, Hub, Link, simulate
from flexarm.control import state_feedback
from flexarm.hardware import Drive, Sensors
from flexarm.observers import ESO, REGISTRY, SMO, CompositeController, SuperTwistingObserver
from flexarm.signals import Step


def test_smo_reaches_sliding_within_tf_and_tracks_the_disturbance():
    # P0 theta'' = tau + d with tau = 0 and the known bounded d = 0.3 sin(2t) (< a1 = 0.72)
    P0, dt = 0.1, 1e-3
    smo = SMO(P0=[P0], dt=dt, a1=0.72, a2=0.8, K=0.05, p=0.5, filter_time=0.01, substeps=20)
    t = np.arange(0, 3.0, dt)
    d = 0.3 * np.sin(2 * t)
    theta_dot = 0.3 * (1 - np.cos(2 * t)) / (2 * P0)  # exact rate of the plant
    S0 = 2.0
    state = smo.initial_state(theta_dot0=[theta_dot[0] - S0])
    tf = smo.finite_time_bound([S0])
    S, est = np.zeros(t.size), np.zeros(t.size)
    for k in range(t.size):
        S[k] = theta_dot[k] - state[0][0]
        dh, state = smo.step(state, [0.0], [theta_dot[k]], [0.0])
        est[k] = dh[0]
    # discrete ("real") sliding band: the measured rate moves by up to sup|d| dt / P0 between
    # samples, plus the observer's own Euler chattering, a few times h (a1 + |d|) / P0
    band = 0.3 * dt / P0 + 4 * (dt / 20) * (0.72 + 0.3) / P0
    reached = t[np.argmax(np.abs(S) < band)]
    assert 0 < reached <= tf, (reached, tf)
    assert np.all(np.abs(S[t > reached]) < band)
    after = t > tf + 5 * 0.01  # the estimate's filter has settled
    # filter lag |d'| T = 0.6 * 0.01 plus residual chattering
    assert np.abs(est[after] - d[after]).max() < 0.01


@pytest.mark.blas
def test_eso_error_decays_at_its_bandwidth():
    # constant disturbance, exact hub angle of P0 theta'' = d: the estimation error of an ESO
    # with all poles at -w0 settles in a time proportional to 1 / w0
    P0, dt, dist = 0.05, 1e-4, 0.5
    t = np.arange(0, 0.6, dt)
    theta = dist * t**2 / (2 * P0)
    settle = []
    for w0 in (40.0, 80.0):
        eso = ESO(P0=[P0], dt=dt, bandwidth=w0)
        np.testing.assert_allclose(eso.poles().ravel(), -w0, rtol=1e-4)
        z = eso.initial_state()
        err = np.zeros(t.size)
        for k in range(t.size):
            dh, z = eso.step(z, [theta[k]], [0.0], [0.0])
            err[k] = dh[0] - dist
        outside = np.flatnonzero(np.abs(err) > 0.02 * dist)
        settle.append(t[outside[-1]])
        # zero steady error up to the bias of holding theta over a sample, O(w0 dt)
        assert np.abs(err[-100:]).max() < 1e-3 * dist
    assert settle[0] / settle[1] == pytest.approx(2.0, rel=0.05)


@pytest.mark.blas
def test_paper_eso_betas_stability_verdict():
    # s^3 + b1 s^2 + b2 s + b3 is Hurwitz iff all b > 0 and b1 b2 > b3 (Routh)
    betas = np.array([[5.0, 120.0], [1000.0, 1000.0], [10.0, 10.0]])
    eso = ESO(P0=[0.1, 0.01], dt=0.002, betas=betas)
    stable = np.all(eso.poles().real < 0, axis=0)
    routh = betas[0] * betas[1] > betas[2]
    np.testing.assert_array_equal(stable, routh)
    assert stable.all()


@pytest.mark.parametrize("observer", [None, "eso", "smo", "super-twisting"])
def test_composite_controller_removes_step_disturbance_offset(observer):
    J = 0.05
    arm = Arm(links=(Link(length=0.3, mass=0.1, flexural_rigidity=1.0, modes=0),), hubs=(Hub(inertia=J),))
    P0 = J + 0.1 * 0.3**2 / 3
    gains = [[4.0, 0.0, 0.4, 0.0]]  # A/rad, A s/rad (PD on the hub)
    drives = (Drive(ktg=1.0, current_limit=5.0),)
    dt = 0.002
    if observer is None:
        ctrl = state_feedback(gains)
    elif observer == "eso":
        ctrl = CompositeController(gains, ESO(P0=[P0], dt=dt, bandwidth=40.0), ktg=[1.0], current_limit=[5.0])
    elif observer == "super-twisting":
        sto = SuperTwistingObserver(P0=[P0], dt=dt, L=20.0)
        ctrl = CompositeController(gains, sto, ktg=[1.0], current_limit=[5.0])
    else:
        ctrl = CompositeController(
            gains,
            SMO(P0=[P0], dt=dt, a1=0.5, a2=0.3, K=0.05, boundary_layer=0.05),
            ktg=[1.0],
            current_limit=[5.0],
        )
    res = simulate(
        arm,
        controller=ctrl,
        drives=drives,
        sensors=Sensors((0.0,), (0.0,)),
        duration=4.0,
        disturbance=[Step(0.2, time=0.5)],
    )
    final = abs(res.q[-250:, 0]).max()
    if observer is None:
        assert final == pytest.approx(0.2 / 4.0, rel=0.02)  # SFC alone: offset d / (Ktg Kp)
    else:
        assert final < 0.02 * 0.2 / 4.0


def test_observer_gains_violating_conditions_are_refused():
    with pytest.raises(ConfigError, match=r"SMO.p = 1.2: must be in \(0, 1\)"):
        SMO(P0=[0.1], dt=0.002, p=1.2)
    with pytest.raises(ConfigError, match=r"SMO.a1 = \[-0.1\]: must be finite and > 0"):
        SMO(P0=[0.1], dt=0.002, a1=-0.1)
    with pytest.raises(ConfigError, match=r"ESO.bandwidth = \[0.0\]: must be finite and > 0"):
        ESO(P0=[0.1], dt=0.002, bandwidth=0.0)


def _sto_error(dt):
    P0 = 0.1
    t = np.arange(0, 3, dt)
    d = 0.3 * np.sin(2 * t) + 0.1  # |d'| / P0 <= 6 < L
    theta = (0.3 * (t / 2 - np.sin(2 * t) / 4) + 0.05 * t**2) / P0  # P0 theta'' = d, tau = 0
    obs = SuperTwistingObserver(P0=[P0], dt=dt, L=10.0)
    z = obs.initial_state(theta0=[theta[0]])
    est = np.zeros(t.size)
    for k in range(t.size):
        dh, z = obs.step(z, [theta[k]], [np.nan], [0.0])  # no velocity: it is not used
        est[k] = dh[0]
    return t, np.abs(est - d)


def test_super_twisting_recovers_the_disturbance_from_angles_alone():
    # finite-time convergence, then the accuracy O(L dt) of a sampled 2nd-order differentiator
    t, err = _sto_error(1e-3)
    tf, err_fine = _sto_error(5e-4)
    coarse, fine = err[t > 0.5].max(), err_fine[tf > 0.5].max()
    assert coarse < 0.005
    assert fine < 0.6 * coarse, (coarse, fine)


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_observer_contract(name):
    # every registered observer: estimate of shape (N,), finite, and deterministic
    rng = np.random.default_rng(1)
    P0 = np.array([0.3, 0.012])
    obs = REGISTRY[name](P0, 0.002)
    theta = np.cumsum(rng.normal(0, 1e-3, (200, 2)), axis=0)
    rate = np.gradient(theta, 0.002, axis=0)
    tau = rng.normal(0, 0.1, (200, 2))

    def run():
        s, out = obs.initial_state(), []
        for k in range(200):
            d, s = obs.step(s, theta[k], rate[k], tau[k])
            out.append(np.asarray(d))
        return np.array(out)

    a, b = run(), run()
    assert a.shape == (200, 2) and np.all(np.isfinite(a))
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", sorted(REGISTRY))
@pytest.mark.parametrize(
    ("P0", "says"),
    [
        ([np.nan, 0.012], r"P0 = \[nan, 0.012\]: must be finite and > 0 \(kg m\^2\)"),
        ([0.3, np.inf], r"P0 = \[0.3, inf\]: must be finite and > 0"),
        ([0.3, -0.012], r"P0 = \[0.3, -0.012\]: must be finite and > 0"),
        ([0.3, 0.0], r"P0 = \[0.3, 0.0\]: must be finite and > 0"),
        ("0.3", r"P0 = '0.3': must be numbers, one per joint"),
        (None, r"P0 = None: must be numbers, one per joint"),
        ([[0.3, 0.012]], r"P0: shape \(1, 2\); need one inertia per joint"),
        ([], r"P0: shape \(0,\); need one inertia per joint"),
    ],
)
def test_every_observer_refuses_nominal_inertias_that_are_not_one_positive_number_per_joint(name, P0, says):
    # the nominal inertias divide the torque in every observer's model, P0 theta'' = tau + d: a NaN,
    # a sign or a shape slipped through would be a silent NaN or a wrong estimate, not an error
    with pytest.raises(ConfigError, match=says) as err:
        REGISTRY[name](P0, 0.002)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_compiled_step_equals_python_step(name):
    # every registered observer's compiled step (kept beside its Python one) against the reference
    from flexarm.observers import compiled_series

    rng = np.random.default_rng(2)
    P0 = np.array([0.3, 0.012])
    obs = REGISTRY[name](P0, 0.002)
    t = np.arange(400) * 0.002
    theta = np.column_stack([0.2 * np.sin(2 * t), 0.1 * np.sin(3 * t)]) + rng.normal(0, 1e-5, (400, 2))
    rate = np.gradient(theta, 0.002, axis=0)
    tau = rng.normal(0, 0.1, (400, 2))
    s, ref = obs.initial_state(), []
    for k in range(400):
        d, s = obs.step(s, theta[k], rate[k], tau[k])
        ref.append(np.asarray(d))
    dh, _ = compiled_series(obs, theta, rate, tau)
    np.testing.assert_allclose(dh, np.array(ref), rtol=1e-12, atol=1e-12)


def test_one_registration_fills_registry_docs_and_compiled_dispatch():
    from dataclasses import dataclass

    from flexarm.observers import OPTION_DOCS, compiled_step, option_names, register
    from flexarm.observers.base import _KINDS

    @register("test-zero", {"gain": "unused, - (default 1)"})
    @dataclass(frozen=True)
    class Zero:
        P0: np.ndarray
        dt: float
        gain: float = 1.0
        name: str = "zero"

        def initial_state(self):
            return None

        def step(self, state, theta, theta_dot, tau):
            return np.zeros(np.size(self.P0)), state

    try:
        assert option_names("test-zero") == ["gain"] and OPTION_DOCS["test-zero"]["gain"]
        obs = REGISTRY["test-zero"]([0.1], 0.002)
        assert isinstance(obs, Zero) and compiled_step(obs) is None  # no compiled step: runs from Python
        with pytest.raises(ConfigError, match=r"observer kind 'eso': registered twice"):
            register("eso", {})(Zero)
    finally:
        for table in (REGISTRY, OPTION_DOCS, _KINDS):
            table.pop("test-zero", None)


def test_smo_diagnostics_see_the_sliding_condition():
    # a rigid joint (P0 theta'' = tau + d exact), SMO with a1 = 0.5: the condition holds for d = 0.3
    from flexarm.signals import Sinusoid

    J = 0.05
    arm = Arm(links=(Link(length=0.3, mass=0.1, flexural_rigidity=1.0, modes=0),), hubs=(Hub(inertia=J),))
    P0 = J + 0.1 * 0.3**2 / 3
    smo = SMO(P0=[P0], dt=0.002, a1=[0.5], a2=[0.3])
    for amp, held in ((0.3, True), (0.8, False)):
        res = simulate(
            arm,
            controller=CompositeController([[4.0, 0.0, 0.4, 0.0]], smo, [1.0], [50.0]),
            drives=(Drive(ktg=1.0, current_limit=50.0),),
            duration=4.0,
            reference=[Sinusoid(0.2, 0.25)],
            disturbance=[Sinusoid(amp, 0.5)],
        )
        diag = smo.diagnostics(res, res.disturbance)  # no friction, rigid: the lumped d is the applied one
        assert diag["sliding_condition_held"] == [held]
        assert (diag["finite_time_bound_s"][0] is not None) == held


def test_the_simulator_imports_no_observer():
    import subprocess
    import sys

    code = "import sys, flexarm.simulate; print(any(m.startswith('flexarm.observers') for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
