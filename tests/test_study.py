"""The paper's study: the scenario file, the compiled composite loop, the metrics, and the ranking."""

from __future__ import annotations

import hashlib
from importlib import resources

import numpy as np
import pytest

from flexarm import Arm, ConfigError, Hub, Link, simulate
from flexarm.hardware import Drive, Sensors
from flexarm.observers import REGISTRY, CompositeController, build_observer
from flexarm.scenario import load_scenario
from flexarm.signals import Sinusoid
from flexarm.study import run_study


@pytest.fixture(scope="module")
def paper():
    return run_study("paper", columns=["SFC", "SFC+ESO", "SFC+SMO"])


def test_paper_ranking_sfc_eso_smo_on_both_links(paper):
    # the paper's claim (Table III), on the full 20 s scenario: SFC > SFC+ESO > SFC+SMO
    assert not paper.failed
    r = {c: np.array(run.metrics["hub_angle_rmse_deg"]) for c, run in paper.runs.items()}
    assert np.all(r["SFC"] > r["SFC+ESO"])
    assert np.all(r["SFC+ESO"] > r["SFC+SMO"])


def test_an_smo_whose_injection_filter_passes_link_2s_mode_pumps_it_until_the_loop_diverges(paper):
    # The scenario's SMO filters its equivalent injection at 0.02 s (its comment says why). At
    # 0.01 s (16 Hz) on the identified truth, whose link 2 is damped 0.25 %, the SFC+SMO loop
    # diverges (measured at 13.0 s) through a 4-5 Hz oscillation of the links' modes, which grow
    # 4-6 fold from 5-7 s to the last 2 s (the hubs' slow motion does not grow)
    sc = paper.scenario
    assert sc.data["observers"]["SMO"]["filter_time"] == 0.02
    obs = {k: dict(v) for k, v in sc.data["observers"].items()}
    obs["SMO"]["filter_time"] = 0.01
    setup = sc.with_values("observers", **obs).build()
    smo = setup.controllers["SFC+SMO"]
    res = simulate(setup.plant, controller=smo, raise_on_divergence=False, **setup.simulate_kwargs())
    assert not res.success and res.message.startswith("diverged at t = ")
    assert 5.0 < res.t[-1] < 19.0
    fs = setup.sample_rate
    mid = slice(int(5 * fs), int(7 * fs))
    for j in (setup.plant.mode_slice(0).start, setup.plant.mode_slice(1).start):  # each link's mode 1
        last = res.q[-int(2 * fs) :, j] - res.q[-int(2 * fs) :, j].mean()
        spectrum = np.abs(np.fft.rfft(last * np.hanning(last.size)))
        peak = np.fft.rfftfreq(last.size, 1 / fs)[1 + np.argmax(spectrum[1:])]
        assert 3.0 < peak < 7.0, peak  # measured 4.5 Hz
        assert np.std(last) > 3 * np.std(res.q[mid, j])  # measured 6.1 and 5.2


def test_shipped_calibration_reproduces_its_targets(paper):
    # the one calibrated quantity (disturbance amplitudes) gives the paper's SFC column
    targets = paper.scenario.data["calibration"]["target_sfc_rmse_deg"]
    np.testing.assert_allclose(paper.runs["SFC"].metrics["hub_angle_rmse_deg"], targets, atol=0.005)


def test_the_work_estimate_counts_the_steps_the_run_takes(paper):
    # estimate_work decides before a run whether it is too large: its RK4 steps per sample must be
    # the run's own, the LuGre hubs' presliding included (it once counted the arm's modes alone: 1
    # where the paper's runs take 2)
    from flexarm.scenario import estimate_work

    assert estimate_work(paper.scenario).substeps == paper.runs["SFC"].result.substeps == 2


def test_scenario_hash_is_of_the_shipped_file(paper):
    text = (resources.files("flexarm") / "data" / "scenarios" / "paper.toml").read_text()
    assert paper.scenario.sha256 == hashlib.sha256(text.encode()).hexdigest()


def test_design_model_has_fewer_modes_than_the_truth(paper):
    assert paper.setup.design.arm.n_modes == (1, 1)
    assert min(paper.setup.plant.arm.n_modes) >= 2
    nominal = load_scenario("paper").build().design.arm.payload.mass
    assert paper.setup.plant.arm.payload.mass == pytest.approx(1.5 * nominal)


class _PythonOnly:
    """The same observer without kernel_data(): the simulator runs it from Python."""

    def __init__(self, obs):
        self.obs, self.name = obs, obs.name

    def initial_state(self):
        return self.obs.initial_state()

    def step(self, *args):
        return self.obs.step(*args)


@pytest.mark.parametrize("kind", sorted(REGISTRY))
def test_compiled_composite_loop_equals_the_python_reference(kind):
    # two implementations of eq. 22 with each observer: numba kernels against the Python steps. They
    # differ in the last bit (operation order), first at 2e-22 a few samples in, and the closed loop
    # amplifies that seed. With the Levant observer on the identified plant (its links' damping on
    # every mode) it grows to 1.6e-15 at 0.44 s and 5.1e-11 by 2 s (measured; the others stay
    # below 2.4e-13 over 2 s), so the Levant loop is compared over its first 0.5 s (4e-15 there)
    sc = load_scenario("paper")
    setup = sc.build()
    obs = build_observer(kind, setup.P0, 1 / setup.sample_rate)
    ktg = [d.ktg for d in setup.drives]
    lim = [d.current_limit for d in setup.drives]
    kw = {**setup.simulate_kwargs(), "duration": 0.5 if kind == "levant" else 2.0}
    fast = simulate(setup.plant, controller=CompositeController(setup.gains, obs, ktg, lim), **kw)
    slow = simulate(
        setup.plant, controller=CompositeController(setup.gains, _PythonOnly(obs), ktg, lim), **kw
    )
    np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-11)
    np.testing.assert_allclose(fast.estimates["d_hat"], slow.estimates["d_hat"], rtol=0, atol=1e-9)
    assert np.abs(fast.estimates["d_hat"]).max() > 0.1  # it did estimate something


def _rigid_joint_study(amplitude):
    # one rigid joint with no friction: P0 theta'' = tau + d holds exactly, so the lumped
    # disturbance the study computes must equal the applied one
    from flexarm.metrics import metrics, run_signals
    from flexarm.model import ArmModel
    from flexarm.scenario import StudySetup

    J = 0.05
    arm = Arm(links=(Link(length=0.3, mass=0.1, flexural_rigidity=1.0, modes=0),), hubs=(Hub(inertia=J),))
    model = ArmModel(arm)
    P0 = np.array([J + 0.1 * 0.3**2 / 3])
    drives = (Drive(ktg=1.0, current_limit=50.0),)
    gains = np.array([[4.0, 0.0, 0.4, 0.0]])
    smo = build_observer("smo", P0, 0.002, {"a1": [0.5], "a2": [0.3]})
    setup = StudySetup(
        plant=model,
        design=model,
        drives=drives,
        sensors=Sensors((0.0,), (0.0,)),
        sample_rate=500.0,
        duration=4.0,
        reference=[Sinusoid(0.2, 0.25)],
        disturbance=[Sinusoid(amplitude, 0.5)],
        P0=P0,
        gains=gains,
        controllers={},
    )
    res = simulate(
        model, controller=CompositeController(gains, smo, [1.0], [50.0]), **setup.simulate_kwargs()
    )
    sig = run_signals(setup, res)
    return res, sig, metrics(setup, res, sig, smo)


def test_lumped_disturbance_is_exact_on_a_rigid_joint_and_smo_diagnostics_see_the_bound():
    res, sig, m = _rigid_joint_study(0.3)
    np.testing.assert_allclose(sig["lumped_disturbance"][:, 0], res.disturbance[:, 0], atol=1e-9)
    assert m["smo"]["sliding_condition_held"] == [True]  # 0.3 < a1 = 0.5
    assert m["estimate_rmse_Nm"][0] < 0.01
    _, _, m_big = _rigid_joint_study(0.8)  # 0.8 > a1: the condition is seen to fail
    assert m_big["smo"]["sliding_condition_held"] == [False]
    assert 0 < m_big["smo"]["sliding_condition_held_fraction"][0] < 1


def test_accelerations_series_equals_pointwise(paper):
    run = paper.runs["SFC"]
    model = paper.setup.plant
    k = 1234
    tau = run.result.torque[k] + run.result.disturbance[k]
    w = run.result.qd[k, :2]
    dr = paper.setup.drives
    z = run.result.friction_state[k] if run.result.friction_state.size else np.zeros(2)
    for i, d in enumerate(dr):  # the hub friction of the drive's law (the identified hubs: LuGre)
        if d.friction_law == "lugre":
            g = d.coulomb_friction + (d.static_friction - d.coulomb_friction) * np.exp(
                -((w[i] / d.stribeck_velocity) ** 2)
            )
            dz = w[i] - d.bristle_stiffness * abs(w[i]) * z[i] / g
            tau[i] -= d.bristle_stiffness * z[i] + d.bristle_damping * dz + d.viscous_friction * w[i]
        else:
            tau[i] -= d.viscous_friction * w[i] + d.coulomb_friction * np.tanh(w[i] / d.coulomb_velocity)
    np.testing.assert_allclose(
        run.signals["qdd"][k],
        model.accelerations(run.result.q[k], run.result.qd[k], tau),
        rtol=1e-12,
        atol=1e-12,
    )


BAD = [
    (
        "[scenario]\nperiods = 2\nsample_rate = 500.0\n",
        r"unknown key in \[scenario\].*'sample_rate' \(did you mean 'sample_rate_hz'\?\)",
    ),
    ("[scenaro]\n", r"unknown section .*'scenaro' \(did you mean 'scenario'\?\)"),
    ("[scenario]\nperiods = 0\n", r"scenario.periods = 0: must be an integer >= 1"),
    (
        '[scenario]\nperiods = 2\nsample_rate_hz = 500.0\n[plant]\npreset = "nope"\n',
        r"plant.preset = 'nope': must be one of",
    ),
    ("[scenario\n", r"invalid TOML: .*line 1, column"),
    (
        "[scenario]\nperiods = 1\nsample_rate_hz = 500.0\nseed = -1\n",
        r"scenario.seed = -1: must be an integer >= 0",
    ),
]


@pytest.mark.parametrize("text, message", BAD)
def test_bad_scenario_files_get_one_line_errors(tmp_path, text, message):
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=message) as exc:
        load_scenario(p)
    assert "\n" not in str(exc.value)


def _paper_text_with(old: str, new: str) -> str:
    text = (resources.files("flexarm") / "data" / "scenarios" / "paper.toml").read_text()
    assert old in text
    return text.replace(old, new)


@pytest.mark.parametrize(
    "old, new, message",
    [
        ('kind = "super-twisting"', 'kind = "super-twister"', r"did you mean 'super-twisting'\?"),
        ("p = 0.5 ", "p = 1.5 ", r"SMO.p = 1.5: must be in \(0, 1\)"),
        (
            "bandwidth = 30.0  # rad/s: beta",
            "bandwith = 30.0  # rad/s: beta",
            r"'bandwith' \(did you mean 'bandwidth'\?\)",
        ),
        ('gains = "paper"', "gains = [[1.0, 2.0, 3.0]]", r"gains: shape \(1, 3\)"),
    ],
)
def test_bad_values_in_the_paper_scenario_are_refused(tmp_path, old, new, message):
    p = tmp_path / "paper.toml"
    p.write_text(_paper_text_with(old, new))
    with pytest.raises(ConfigError, match=message) as exc:
        load_scenario(p).build()
    assert "\n" not in str(exc.value)


def test_compiled_loop_uses_the_controllers_own_ktg_and_limit():
    # the controller may believe other drives than the plant has: both paths must use its beliefs
    setup = load_scenario("paper").build()
    obs = build_observer("smo", setup.P0, 1 / setup.sample_rate)
    ktg = [1.2 * d.ktg for d in setup.drives]
    kw = {**setup.simulate_kwargs(), "duration": 2.0}
    fast = simulate(setup.plant, controller=CompositeController(setup.gains, obs, ktg, [0.5, 0.5]), **kw)
    slow = simulate(
        setup.plant, controller=CompositeController(setup.gains, _PythonOnly(obs), ktg, [0.5, 0.5]), **kw
    )
    np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-11)
    np.testing.assert_allclose(fast.estimates["d_hat"], slow.estimates["d_hat"], rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    "kind, options, message",
    [
        ("super-twisting", {"gains": [1.0, 2.0]}, r"gains = \[1.0, 2.0\]: give 3 numbers"),
        ("super-twisting", {"substeps": 2.5}, r"substeps = 2.5: must be an integer >= 1"),
        ("super-twisting", {"L": float("nan")}, r"L = \[nan, nan\]: must be finite and > 0"),
        ("smo", {"filter_time": float("nan")}, r"SMO.filter_time = nan: must be finite and >= 0"),
        ("smo", {"a1": [0.72, 0.24, 0.1]}, r"SMO.a1 = \[0.72, 0.24, 0.1\]: give one value or 2"),
        ("eso", {"bandwidth": "fast"}, r"ESO.bandwidth = 'fast': must be a number or 2 numbers"),
        ("eso", {"betas": [[1.0, 2.0], [3.0, 4.0]]}, r"ESO.betas: shape \(2, 2\); need 3 rows"),
        ("eso", {"bandwidth": float("inf")}, r"ESO.bandwidth = \[inf, inf\]: must be finite"),
    ],
)
def test_observer_options_of_the_wrong_type_or_shape_are_refused(kind, options, message):
    with pytest.raises(ConfigError, match=message) as exc:
        build_observer(kind, [0.28, 0.012], 0.002, options, where="observers.X")
    assert str(exc.value).startswith("observers.X") and "\n" not in str(exc.value)


def test_observer_built_for_another_sample_rate_is_refused():
    setup = load_scenario("paper").build()
    obs = build_observer("eso", setup.P0, 0.02)
    ctrl = CompositeController(setup.gains, obs, [d.ktg for d in setup.drives], [1.0, 1.0])
    with pytest.raises(ConfigError, match=r"dt = 0.02 s, but sample_rate = 500.0 Hz"):
        simulate(setup.plant, controller=ctrl, **setup.simulate_kwargs())
