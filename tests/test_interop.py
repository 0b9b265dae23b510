"""python-control interop: an LQG designed with python-control runs compiled in flexarm.simulate.

The design: the quanser-2dsfl preset with 1 mode per link, linearised about theta = 0 and put on
the rig's measured state z = [theta_i, alpha_i, theta_i', alpha_i'] per link with current input
(:func:`flexarm.control.measured_state_model`), sampled by zero-order hold at 500 Hz
(``control.c2d``). The regulator is ``control.dlqr``; the Kalman filter is ``control.dlqe`` on the
angles alone (the hub encoders and the gauges: the filter, not the rig's differentiators, gives
the rates). The controller is a python-control ``StateSpace`` on [measurement; reference], turned
into a :class:`~flexarm.control.LinearController` by ``from_statespace``.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from flexarm import ArmModel, preset, simulate
from flexarm.control import LinearController, lqr, measured_state_model
from flexarm.errors import ConfigError
from flexarm.hardware import quanser_drives
from flexarm.presets import preset_hardware
from flexarm.signals import Sinusoid

FS = 500.0  # Hz, the rig's rate
TS = 1.0 / FS
N = 2
ANGLES = [4 * i + k for i in range(N) for k in (0, 1)]  # theta_i, alpha_i in the measurement (4N)


def lqg_design():
    """(plant_d, controller StateSpace, dlqr eigenvalues, dlqe eigenvalues)."""
    design = ArmModel(preset("quanser-2dsfl").with_modes(1))
    drives = quanser_drives()
    Az, Bz = measured_state_model(design, drives)
    plant_d = control.c2d(control.ss(Az, Bz, np.eye(4 * N), np.zeros((4 * N, N))), TS, method="zoh")
    Ad, Bd = plant_d.A, plant_d.B
    # regulator weights by Bryson's rule, as flexarm.control.lqr: 0.05 rad hub error,
    # 0.01 rad deflection, 1 rad/s rates, 0.5 A
    Q = np.diag(np.tile([1 / 0.05**2, 1 / 0.01**2, 1.0, 1.0], N))
    R = np.diag(np.full(N, 1 / 0.5**2))
    K, _, E_reg = control.dlqr(Ad, Bd, Q, R)
    # filter: process noise a 0.05 A (1 sigma per sample) current disturbance at each drive.
    # Measurement covariance: a design choice for model error, not the sensors' own figures.
    # With those (quantisation resolution^2 / 12, gauge noise 6e-7 rad) the filter is near
    # deadbeat and destabilises the truth's second modes, which the design does not have
    # (spillover: spectral radius 1.6 of the 2-mode linear loop, measured when this test was
    # written). 1e-3 rad on the hub angles and 1e-2 rad on the gauges (the root-curvature
    # gauge sees the higher modes most) keep the 2-mode loop stable (test below).
    C = np.eye(4 * N)[ANGLES]
    RN = np.diag(np.tile([1e-3**2, 1e-2**2], N))
    L, _, E_est = control.dlqe(Ad, Bd, C, np.diag(np.full(N, 0.05**2)), RN)
    # u = -K (xhat - z_d), z_d = [theta_d, 0, 0, 0] per link; the predictor-form filter
    # xhat+ = Ad xhat + Bd u + L (y - C xhat)
    Tr = np.zeros((4 * N, N))
    Tr[0::4] = np.eye(N)
    Sel = np.eye(4 * N)[ANGLES]
    Ac = Ad - Bd @ K - L @ C
    Bc = np.hstack([L @ Sel, Bd @ K @ Tr])
    Cc = -K
    Dc = np.hstack([np.zeros((N, 4 * N)), K @ Tr])
    ctrl_sys = control.ss(Ac, Bc, Cc, Dc, TS)
    return plant_d, ctrl_sys, np.asarray(E_reg), np.asarray(E_est)


@pytest.fixture(scope="module")
def lqg():
    return lqg_design()


def truth_loop(ctrl: LinearController, plant: ArmModel):
    """(Acl, Bcl, Ccl): the linearised sampled loop of ``plant`` under ``ctrl``, reference -> hub angles.

    Exact for this controller, which reads only the angles (the rig's differentiators do not enter).
    """
    A, B, C, _ = plant.linear_matrices(None, outputs=("hub_angle", "gauge_deflection_angle"))
    B = B @ np.diag([d.ktg for d in quanser_drives()])  # current input, A
    nx, m = A.shape[0], ctrl.Ac.shape[0]
    Cy = np.zeros((4 * N, nx))
    Cy[ANGLES] = C[[0, N, 1, N + 1]]  # theta_1, alpha_1, theta_2, alpha_2
    pd = control.c2d(control.ss(A, B, np.eye(nx), 0), TS, method="zoh")
    By, Br = ctrl.Bc[:, : 4 * N], ctrl.Bc[:, 4 * N :]
    Dy, Dr = ctrl.Dc[:, : 4 * N], ctrl.Dc[:, 4 * N :]
    Acl = np.block([[pd.A + pd.B @ Dy @ Cy, pd.B @ ctrl.Cc], [By @ Cy, ctrl.Ac]])
    Bcl = np.vstack([pd.B @ Dr, Br])
    Ccl = np.hstack([np.eye(nx)[:N], np.zeros((N, m))])
    return Acl, Bcl, Ccl


def sort_complex(z):
    z = np.asarray(z, dtype=complex)
    return z[np.lexsort((np.round(z.imag, 9), np.round(z.real, 9)))]


@pytest.mark.blas
def test_lqg_closed_loop_is_stable_and_separates(lqg):
    plant_d, ctrl_sys, E_reg, E_est = lqg
    # the loop closed by python-control: u = C_ctrl y (positive feedback, the sign is in Cc, Dc)
    loop = control.feedback(plant_d, ctrl_sys[:, : 4 * N], sign=1)
    poles = loop.poles()
    assert np.abs(poles).max() < 1.0
    # separation principle: the loop's poles are the regulator's and the filter's
    np.testing.assert_allclose(
        sort_complex(poles), sort_complex(np.concatenate([E_reg, E_est])), rtol=0, atol=1e-8
    )
    # and the truth, 2 modes per link, which the design does not have: no spillover
    Acl, _, _ = truth_loop(LinearController.from_statespace(ctrl_sys, FS), ArmModel(preset("quanser-2dsfl")))
    assert np.abs(np.linalg.eigvals(Acl)).max() < 1.0


@pytest.mark.blas
def test_lqg_tracks_on_the_nonlinear_sampled_plant_compiled_equals_python(lqg):
    _, ctrl_sys, _, _ = lqg
    ctrl = LinearController.from_statespace(ctrl_sys, FS, name="lqg")
    np.testing.assert_array_equal(ctrl.Ac, ctrl_sys.A)
    plant = ArmModel(preset("quanser-2dsfl"))  # the truth: 2 modes per link
    amp, f = 0.2, 0.2  # rad, Hz; links in opposite phase
    hw = preset_hardware("quanser-2dsfl")  # the rig's drives and sensors
    kw = dict(
        duration=2 / f,
        sample_rate=FS,
        reference=[Sinusoid(amp, f), Sinusoid(-amp, f)],
        seed=3,
        drives=hw.drives,
        sensors=hw.sensors,
    )
    res = simulate(plant, controller=ctrl, **kw)

    class Wrapped:  # the same controller through the Python protocol
        n_inputs = N
        name = "wrapped"

        def initial_state(self):
            return ctrl.initial_state()

        def step(self, state, y, r):
            return ctrl.step(state, y, r)

    res_py = simulate(plant, controller=Wrapped(), **kw)
    np.testing.assert_allclose(res.q, res_py.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.current, res_py.current, rtol=0, atol=1e-9)
    assert np.abs(res.current).max() < 0.94  # never saturated: the linear design applies
    # second period: the hub error's peak is the linear loop's steady-state error
    # |H(e^{j w Ts}) r - r| at the reference frequency, to 1 % (what is left: the arm's nonlinear
    # terms, encoder quantisation, gauge noise)
    Acl, Bcl, Ccl = truth_loop(ctrl, plant)
    assert np.abs(np.linalg.eigvals(Acl)).max() ** (FS / f) < 1e-3  # transients gone after a period
    z = np.exp(2j * np.pi * f * TS)
    H = Ccl @ np.linalg.solve(z * np.eye(Acl.shape[0]) - Acl, Bcl)
    r = np.array([amp, -amp])
    predicted = np.abs(H @ r - r)
    second = res.t >= 1 / f
    err = np.abs(res.q[second, :N] - res.reference[second]).max(axis=0)
    np.testing.assert_allclose(err, predicted, rtol=0.01)
    # and it tracks: the peak hub error is below a quarter of the amplitude on both links
    assert np.all(err < 0.25 * amp), err


def test_from_statespace_measurement_only_reads_no_reference(lqg):
    _, ctrl_sys, _, _ = lqg
    ctrl = LinearController.from_statespace(ctrl_sys[:, : 4 * N], FS)
    np.testing.assert_array_equal(ctrl.Bc[:, 4 * N :], 0.0)
    np.testing.assert_array_equal(ctrl.Dc[:, 4 * N :], 0.0)
    np.testing.assert_array_equal(ctrl.Bc[:, : 4 * N], ctrl_sys.B[:, : 4 * N])


def test_from_statespace_refuses_a_wrong_sample_time_or_shape(lqg):
    _, ctrl_sys, _, _ = lqg
    with pytest.raises(ConfigError, match=r"sys.dt = 0.002: must be the sample time 1 / sample_rate = 0.001"):
        LinearController.from_statespace(ctrl_sys, 1000.0)
    cont = control.ss(-np.eye(1), np.ones((1, 5 * N)), np.ones((N, 1)), np.zeros((N, 5 * N)))
    with pytest.raises(ConfigError, match=r"sys.dt = 0"):
        LinearController.from_statespace(cont, FS)
    with pytest.raises(ConfigError, match=r"3 inputs and 2 outputs"):
        LinearController.from_statespace(ctrl_sys[:, :3], FS)
    with pytest.raises(ConfigError, match=r"not a control.StateSpace"):
        LinearController.from_statespace(np.eye(2), FS)


@pytest.mark.blas
def test_lqr_reports_riccati_solution_and_closed_loop_eigenvalues():
    design = ArmModel(preset("quanser-2dsfl").with_modes(1))
    drives = quanser_drives()
    Az, Bz = measured_state_model(design, drives)
    _, info = lqr(design, drives)
    S, E, G = info["S"], info["E"], info["gains"]
    R = np.diag(np.full(N, 1 / 0.5**2))
    Q = np.diag(np.tile([1 / 0.05**2, 1 / 0.01**2, 1.0, 1.0], N))
    # S solves the continuous algebraic Riccati equation and gives the gain G = R^-1 B^T S
    res = Az.T @ S + S @ Az - S @ Bz @ np.linalg.solve(R, Bz.T) @ S + Q
    assert np.abs(res).max() < 1e-8 * np.abs(Q).max()
    np.testing.assert_allclose(G, np.linalg.solve(R, Bz.T @ S), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sort_complex(E), sort_complex(info["closed_loop_poles"]), rtol=1e-9)
    # decentralised: one Riccati block per link, each block's eigenvalues those of its own loop
    _, dinfo = lqr(design, drives, decentralised=True)
    Sd, Ed, Gd = dinfo["S"], dinfo["E"], dinfo["gains"]
    for i in range(N):
        s = slice(4 * i, 4 * i + 4)
        ev = np.linalg.eigvals(Az[s, s] - Bz[s, i : i + 1] @ Gd[i : i + 1, s])
        np.testing.assert_allclose(sort_complex(Ed[4 * i : 4 * i + 4]), sort_complex(ev), rtol=1e-9)
    mask = np.kron(np.eye(N), np.ones((4, 4))) == 0
    np.testing.assert_array_equal(Sd[mask], 0.0)
