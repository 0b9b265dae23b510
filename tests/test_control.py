"""LQR through the rig's sensors: the output-feedback optimum against python-control's Riccati
solution, its optimality and bounds, and the identified rig's loop it makes stable."""

from __future__ import annotations

from dataclasses import replace

import control
import numpy as np
import pytest
import scipy.linalg

from flexarm import ArmModel, preset, simulate
from flexarm.analysis import sampled_loop, sampled_open_loop
from flexarm.control import lqr, output_feedback_lqr
from flexarm.errors import ConfigError
from flexarm.hardware import Drive, Sensors
from flexarm.measurement import MeasurementLayout
from flexarm.presets import preset_hardware
from flexarm.signals import Constant, SmoothSquare

pytestmark = pytest.mark.blas  # Riccati, Lyapunov solves and the search on them

RIG = "quanser-2dsfl-identified"


def _system(seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A discrete 6-state, 2-input system with a stable open loop (spectral radius 0.9)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(6, 6))
    A *= 0.9 / np.abs(np.linalg.eigvals(A)).max()
    return A, rng.normal(size=(6, 2))


def _cost(phi, gam, Y, Q, R, X0, G) -> float:
    """trace(P X0), P = A' P A + Q + Y' G' R G Y: the expected cost, computed here independently."""
    A = phi - gam @ G @ Y
    P = scipy.linalg.solve_discrete_lyapunov(A.T, Q + Y.T @ G.T @ R @ G @ Y)
    return float(np.trace(P @ X0))


def test_output_feedback_with_the_whole_state_is_the_discrete_lqr():
    # Y = I: the optimum over G is the Riccati gain whatever the initial covariance
    A, B = _system()
    Q, R = np.diag([1.0, 2.0, 0.5, 1.0, 3.0, 1.0]), np.diag([1.0, 0.5])
    K, S, _ = control.dlqr(A, B, Q, R)
    X0 = np.diag([1.0, 0.3, 2.0, 1.0, 0.5, 1.0])
    G, info = output_feedback_lqr(A, B, np.eye(6), Q, R, X0, np.zeros((2, 6)))
    assert info["converged"]
    np.testing.assert_allclose(G, K, rtol=1e-6, atol=1e-7 * np.abs(K).max())
    assert info["cost"] == pytest.approx(float(np.trace(S @ X0)), rel=1e-9)
    assert info["start_cost"] > info["cost"]


def test_output_feedback_optimum_is_stationary_and_bounded():
    # two of the six states seen: no Riccati formula, so the optimum is checked by its definition
    A, B = _system()
    Y = np.eye(6)[[0, 3]] + 0.2 * np.eye(6)[[1, 4]]
    Q, R, X0 = np.eye(6), np.eye(2), np.eye(6)
    G, info = output_feedback_lqr(A, B, Y, Q, R, X0, np.zeros((2, 2)))
    J = _cost(A, B, Y, Q, R, X0, G)
    assert info["cost"] == pytest.approx(J, rel=1e-12)
    h = 1e-4
    for idx in np.ndindex(G.shape):  # no entry moves the cost down: a (local) minimum
        for s in (-h, h):
            Gh = G.copy()
            Gh[idx] += s
            assert _cost(A, B, Y, Q, R, X0, Gh) >= J * (1 - 1e-10)
    _, S, _ = control.dlqr(A, B, Q, R)
    assert float(np.trace(S @ X0)) < J <= info["start_cost"]  # full state does better, G0 = 0 worse


def test_output_feedback_keeps_masked_entries_zero():
    A, B = _system()
    mask = np.zeros((2, 6), bool)
    mask[0, :3] = mask[1, 3:] = True
    I6 = np.eye(6)
    G, info = output_feedback_lqr(A, B, I6, I6, np.eye(2), I6, np.zeros((2, 6)), mask=mask)
    assert np.all(G[~mask] == 0.0) and np.all(G[mask] != 0.0)
    K, S, _ = control.dlqr(A, B, np.eye(6), np.eye(2))
    assert info["cost"] > float(np.trace(S))  # the structure costs something


def test_output_feedback_refuses_an_unstable_start():
    A, B = _system()
    with pytest.raises(ConfigError, match="G0 must stabilise"):
        output_feedback_lqr(2 * A, B, np.eye(6), np.eye(6), np.eye(2), np.eye(6), np.zeros((2, 6)))


@pytest.fixture(scope="module")
def rig():
    hw = preset_hardware(RIG)
    return preset(RIG), ArmModel(preset(RIG).with_modes(1)), hw


@pytest.mark.parametrize("decentralised", [False, True])
def test_lqr_through_the_identified_rigs_sensors_is_stable_there(rig, decentralised):
    arm, design, hw = rig
    _, plain = lqr(design, hw.drives, decentralised=decentralised)
    ctrl, info = lqr(design, hw.drives, sensors=hw.sensors, decentralised=decentralised)
    np.testing.assert_array_equal(plain["gains"], info["state_feedback_gains"])
    # the state-feedback design is unstable through the gauges' 2 Hz low-pass (why sensors= exists) ...
    assert sampled_loop(design, plain["gains"], hw.drives, hw.sensors).spectral_radius > 1.0
    # ... the design through them is not, by the analysis module's own loop
    rho = sampled_loop(design, info["gains"], hw.drives, hw.sensors).spectral_radius
    assert rho == pytest.approx(info["spectral_radius"], rel=1e-12) and rho < 1.0
    assert info["converged"] and info["cost"] < info["start_cost"]
    if decentralised:
        assert np.all(info["gains"][0, 4:] == 0.0) and np.all(info["gains"][1, :4] == 0.0)
    # the truth (2 modes per link, LuGre hubs) under its own sensors runs 20 s of the rig's square waves
    ref = [SmoothSquare(0.35, 0.1), SmoothSquare(0.35, 0.1, phase=0.5)]
    res = simulate(arm, controller=ctrl, drives=hw.drives, sensors=hw.sensors, duration=20.0, reference=ref)
    assert res.success
    err = np.degrees(res.q[:, :2] - res.reference)[res.t > 5.0]
    late = (res.t[res.t > 5.0] % 5.0) > 4.0  # the last second of each hold
    # deg: settled onto each reference within 4 s, up to where the hubs' friction holds them
    # (1.1 deg at most on hub 2 here, where 35-40 % of the state-feedback design's hub-2 gain is left)
    assert np.abs(err[late]).max() < 2.0


def test_lqr_through_sensors_costs_no_less_than_full_information(rig):
    _, design, hw = rig
    _, info = lqr(design, hw.drives, sensors=hw.sensors)
    phi, gam, Y = sampled_open_loop(design, hw.drives, hw.sensors)
    # rebuild the design's weights and initial states as lqr documents them, then the full-state bound
    from flexarm.control import measurement_transform

    T = measurement_transform(design)
    n2, nx, fs = T.shape[1], phi.shape[0], 500.0
    Q = np.diag(np.tile([1 / 0.05**2, 1 / 0.01**2, 1.0, 1.0], 2))
    Qx = np.zeros((nx, nx))
    Qx[:n2, :n2] = T.T @ Q @ T / fs
    R = np.diag([4.0, 4.0]) / fs
    E = np.zeros((nx, 2))
    E[:n2] = np.linalg.inv(T)[:, MeasurementLayout(2).hub_angle]  # a unit step in each hub reference
    E[n2:] = np.linalg.solve(np.eye(nx - n2) - phi[n2:, n2:], phi[n2:, :n2] @ E[:n2])
    X0 = E @ E.T
    assert _cost(phi, gam, Y, Qx, R, X0, info["gains"]) == pytest.approx(info["cost"], rel=1e-9)
    _, S, _ = control.dlqr(phi, gam, Qx + 1e-12 * np.eye(nx), R)
    assert float(np.trace(S @ X0)) < info["cost"]


def test_lqr_through_sensors_on_three_links(three_links):
    # a 3-link arm whose state-feedback LQR is faster than its 40 Hz velocity filters allows
    # (unstable at 500 Hz through ideal gauges), gauges scaled and low-passed at 3 Hz
    arm = three_links
    design = ArmModel(arm.with_modes(1))
    drives = tuple(Drive(ktg=1.0) for _ in range(3))
    ideal = Sensors(encoder_resolution=(0.0,) * 3, gauge_noise=(0.0,) * 3)
    sensors = replace(ideal, gauge_scale=(1.5, 1.0, 2.0), gauge_cutoff_hz=(3.0, 3.0, 3.0), gauge_damping=0.9)
    _, plain = lqr(design, drives)
    assert sampled_loop(design, plain["gains"], drives, ideal).spectral_radius > 1.0
    for dec in (False, True):
        ctrl, info = lqr(design, drives, sensors=sensors, decentralised=dec, theta=[0.3, -0.2, 0.1])
        assert info["converged"]
        assert (
            sampled_loop(design, info["gains"], drives, sensors, theta=[0.3, -0.2, 0.1]).spectral_radius < 1
        )
        ref = (0.35, -0.15, 0.2)  # rad, from 0.3, -0.2, 0.1 at rest
        res = simulate(
            design,
            controller=ctrl,
            drives=drives,
            sensors=sensors,
            duration=5.0,
            q0=[0.3, -0.2, 0.1, 0.0, 0.0, 0.0],
            reference=[Constant(v) for v in ref],
        )
        assert res.success and np.abs(np.degrees(res.q[-1, :3] - ref)).max() < 0.5


def test_lqr_through_sensors_with_one_gauge_filtered(rig):
    # one gauge through a low-pass, the other not: the other's filter states are never reached (their
    # eigenvalues are 0) and are left out of the poles, which are all finite, with no warning
    _, design, hw = rig
    sensors = replace(hw.sensors, gauge_cutoff_hz=(2.0, 0.0))
    _, info = lqr(design, hw.drives, sensors=sensors)
    rho = sampled_loop(design, info["gains"], hw.drives, sensors).spectral_radius
    assert info["converged"] and rho < 1.0 and np.all(np.isfinite(info["closed_loop_poles"]))
    nx = sampled_open_loop(design, hw.drives, sensors)[0].shape[0]
    assert len(info["closed_loop_poles"]) == nx - 2  # gauge 2's two low-pass states


@pytest.mark.parametrize(
    "change, message",
    [
        ({"Y": np.eye(2)}, r"Y has shape \(2, 2\), expected \(any, 3\)"),
        ({"G0": np.zeros((2, 3))}, r"G0 has shape \(2, 3\), expected \(1, 3\)"),
        ({"phi": np.ones((3, 2))}, r"phi has shape \(3, 2\); it must be square"),
        ({"Q": np.full((3, 3), np.nan)}, r"Q must be finite \(it has NaN or inf entries\)"),
        ({"R": "one"}, r"R = 'one': must be a matrix of real numbers"),
        ({"mask": np.ones((1, 2), bool)}, r"mask: shape \(1, 2\), expected the gain's \(1, 3\)"),
    ],
)
def test_output_feedback_lqr_refuses_bad_matrices_in_one_line(change, message):
    args = {"phi": 0.5 * np.eye(3), "gamma": np.ones((3, 1)), "Y": np.eye(3), "Q": np.eye(3)}
    args |= {"R": np.eye(1), "X0": np.eye(3), "G0": np.zeros((1, 3))} | change
    mask = args.pop("mask", None)
    with pytest.raises(ConfigError, match=message) as e:
        output_feedback_lqr(**args, mask=mask)
    assert "\n" not in str(e.value)


def test_lqr_sensors_and_rate_are_checked(rig):
    _, design, hw = rig
    with pytest.raises(
        ConfigError, match=r"^sensors: encoder_resolution and gauge_noise need 2 entries each$"
    ):
        lqr(design, hw.drives, sensors=Sensors((0.0,) * 3, (0.0,) * 3))
    with pytest.raises(ConfigError, match=r"^lqr: sensors = 'quanser': give a flexarm.hardware.Sensors"):
        lqr(design, hw.drives, sensors="quanser")
    with pytest.raises(ConfigError, match=r"^lqr.sample_rate = nan: must be a finite real number$"):
        lqr(design, hw.drives, sensors=hw.sensors, sample_rate=float("nan"))


def test_scenario_lqr_on_the_identified_rig_runs():
    # the paper scenario's plant is the identified rig (gauges through their low-pass): 'lqr' gains
    # are designed through its sensors, and the loop that diverged at 8 s with state feedback runs
    from flexarm.scenario import load_scenario

    st = load_scenario("paper").with_values("controller", gains="lqr").build()
    assert any(f > 0 for f in st.sensors.gauge_cutoff_hz)
    _, info = lqr(st.design, st.drives, sensors=st.sensors, sample_rate=st.sample_rate)
    np.testing.assert_array_equal(-st.controllers["SFC"].Dc[:, :8], info["gains"])
    res = simulate(
        st.plant,
        controller=st.controllers["SFC"],
        drives=st.drives,
        sensors=st.sensors,
        sample_rate=st.sample_rate,
        duration=st.duration,
        reference=st.reference,
        disturbance=st.disturbance,
    )
    assert res.success
