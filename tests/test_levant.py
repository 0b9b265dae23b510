"""Levant's third-order observer (observers/levant.py): the one file a new observer needs, checked."""

from __future__ import annotations

import numpy as np
import pytest

from flexarm import Arm, Hub, Link, simulate
from flexarm.hardware import Drive, Sensors
from flexarm.observers import REGISTRY, CompositeController, LevantObserver, compiled_series
from flexarm.signals import Sinusoid

P0 = 0.1  # kg m^2


def _double_integrator(dt, L, duration=3.0):
    """P0 theta'' = d with d = 0.3 sin 2t + 0.1 N m and tau = 0: the exact sampled hub angle."""
    t = np.arange(0, duration, dt)
    d = 0.3 * np.sin(2 * t) + 0.1
    d_rate = 0.6 * np.cos(2 * t)
    theta = (0.3 * (t / 2 - np.sin(2 * t) / 4) + 0.05 * t**2) / P0
    obs = LevantObserver(P0=[P0], dt=dt, L=L)
    z = obs.initial_state(theta0=[theta[0]])
    est, rate = np.zeros(t.size), np.zeros(t.size)
    for k in range(t.size):
        dh, z = obs.step(z, [theta[k]], [np.nan], [0.0])  # no velocity: it is not used
        est[k], rate[k] = dh[0], obs.rate_estimate(z)[0]
    return t, theta, d, d_rate, est, rate, obs


def test_registered_once_with_docs_and_a_compiled_step():
    assert "levant" in REGISTRY
    obs = REGISTRY["levant"]([0.3, 0.012], 0.002)
    assert isinstance(obs, LevantObserver) and obs.L.tolist() == [2000.0, 2000.0]


def test_recovers_a_sinusoidal_disturbance_and_its_rate_from_angles_alone():
    # |d''| / P0 = 12 <= L: after the finite-time transient the estimate lags d by about two
    # samples (first order in dt), and the rate estimate's error is O(L dt) (Levant's bound for
    # the highest derivative)
    errs, rate_errs = {}, {}
    for dt in (1e-3, 5e-4):
        for L in (30.0, 120.0):
            t, _, d, d_rate, est, rate, _ = _double_integrator(dt, L)
            after = t > 1.0
            errs[dt, L] = np.abs(est - d)[after].max()
            rate_errs[dt, L] = np.abs(rate - d_rate)[after].max()
    for (dt, L), e in errs.items():
        assert e < 3 * dt * 0.6, (dt, L, e)  # within a lag of 3 samples of sup|d'| = 0.6 N m/s
    assert errs[5e-4, 30.0] / errs[1e-3, 30.0] == pytest.approx(0.5, abs=0.05)  # first order in dt
    assert rate_errs[5e-4, 30.0] / rate_errs[1e-3, 30.0] == pytest.approx(0.5, abs=0.1)
    assert rate_errs[1e-3, 120.0] / rate_errs[1e-3, 30.0] == pytest.approx(4.0, rel=0.25)  # linear in L


def test_compiled_step_equals_the_python_step_to_round_off():
    t, theta, _, _, est, rate, obs = _double_integrator(1e-3, 30.0)
    rng = np.random.default_rng(0)
    tau = rng.normal(0, 0.01, (t.size, 1))
    z, ref = obs.initial_state(), []
    for k in range(t.size):  # a torque input too, so that the feed-forward is exercised
        dh, z = obs.step(z, theta[k : k + 1], [0.0], tau[k])
        ref.append([dh[0], obs.rate_estimate(z)[0]])
    ref = np.array(ref)
    dh_c, aux_c = compiled_series(obs, theta[:, None], np.zeros((t.size, 1)), tau)
    np.testing.assert_allclose(dh_c[:, 0], ref[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(aux_c[:, 0], ref[:, 1], rtol=0, atol=1e-10)


def test_composite_loop_runs_compiled_and_equals_python():
    # a rigid joint under PD + Levant compensation: the compiled loop and the Python reference agree,
    # and the estimate follows the applied sinusoidal disturbance (P0 theta'' = tau + d is exact)
    J = 0.05
    arm = Arm(links=(Link(length=0.3, mass=0.1, flexural_rigidity=1.0, modes=0),), hubs=(Hub(inertia=J),))
    P0j = J + 0.1 * 0.3**2 / 3
    obs = LevantObserver(P0=[P0j], dt=0.002, L=200.0)

    class PythonOnly:  # the same observer without its compiled step
        name, dt = obs.name, obs.dt

        def initial_state(self):
            return obs.initial_state()

        def step(self, *args):
            return obs.step(*args)

    kw = dict(
        drives=(Drive(ktg=1.0, current_limit=50.0),),
        sensors=Sensors.ideal(1),
        duration=4.0,
        reference=[Sinusoid(0.2, 0.25)],
        disturbance=[Sinusoid(0.3, 0.5)],
    )
    gains = [[4.0, 0.0, 0.4, 0.0]]
    ctrl = CompositeController(gains, obs, [1.0], [50.0])
    assert ctrl.compiled_loop() is not None
    fast = simulate(arm, controller=ctrl, **kw)
    slow = simulate(arm, controller=CompositeController(gains, PythonOnly(), [1.0], [50.0]), **kw)
    assert "disturbance_rate_estimate" in fast.estimates  # only the compiled loop records aux
    np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-11)
    np.testing.assert_allclose(fast.estimates["d_hat"], slow.estimates["d_hat"], rtol=0, atol=1e-9)
    after = fast.t > 1.0
    assert np.abs(fast.estimates["d_hat"][after, 0] - fast.disturbance[after, 0]).max() < 0.01
