"""Hostile values through the Python API: one line naming the field, never a silent wrong number.

The file loaders and the command line have their own fuzzing (``tests/test_fuzz.py``); these are
the constructors and functions a notebook calls directly. Each case is one that, before it was
refused, ran on (silent NaN or garbage, a divergence check turned off) or raised a NumPy, SciPy or
Python error instead of :class:`~flexarm.errors.ConfigError`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from flexarm import ConfigError, preset, preset_hardware, signals, simulate
from flexarm.control import state_feedback
from flexarm.hardware import Drive, Sensors
from flexarm.modes import frequency_roots, link_modes
from flexarm.observers import ESO, SMO, CompositeController, compiled_series
from flexarm.rig import load_record
from flexarm.validate import compare, replay, residual_spectra

HUGE = 10**400  # an int no float holds


def _refused(call, says):
    with pytest.raises(ConfigError, match=says) as err:
        call()
    assert "\n" not in str(err.value), str(err.value)


@pytest.fixture(scope="module")
def rig():
    arm = preset("quanser-2dsfl")
    hw = preset_hardware("quanser-2dsfl")
    gains = np.array([[15.8, -42.9, 2.18, -0.71], [15.8, -40.3, 0.42, -0.71]])
    return arm, hw, gains


def test_an_observer_built_for_other_joints_is_refused_where_it_meets_the_controller(rig):
    arm, hw, gains = rig
    one = ESO(P0=[0.02], dt=0.002)  # the compiled loop read past its one column: ~1e273 N m estimates
    _refused(
        lambda: CompositeController(gains, one, [8.9, 0.87], [0.94, 1.2]),
        r"observer 'eso': built for 1 joint\(s\) \(P0\), the gains for 2",
    )
    _refused(
        lambda: simulate(arm, controller=state_feedback(gains), observer=ESO(P0=[1, 1, 1], dt=0.002),
                         drives=hw.drives, duration=0.1),
        r"built for 3 joint\(s\) \(P0\), the plant has 2",
    )  # fmt: skip
    _refused(lambda: CompositeController(gains, "eso", [8.9, 0.87], [0.94, 1.2]), r"observer = 'eso': give")
    obs = ESO(P0=[0.1, 0.01], dt=0.002)
    _refused(
        lambda: compiled_series(obs, np.zeros((50, 3)), np.zeros((50, 3)), np.zeros((50, 3))),
        r"compiled_series: theta has shape \(50, 3\); need \(K, 2\)",
    )
    _refused(
        lambda: compiled_series(obs, np.zeros((50, 2)), np.zeros((40, 2)), np.zeros((50, 2))),
        r"theta_dot has shape \(40, 2\); need \(K, 2\) .*, as theta's \(50, 2\)",
    )


@pytest.mark.parametrize(
    ("ktg", "limit", "says"),
    [
        ([np.nan, 0.87], [0.94, 1.2], r"CompositeController.ktg = \[nan, 0.87\]: must be finite and > 0"),
        ([np.inf, 0.87], [0.94, 1.2], r"CompositeController.ktg = \[inf, 0.87\]: must be finite and > 0"),
        ([8.9, 0.87, 1.0], [0.94, 1.2], r"CompositeController.ktg = .*: give one value or 2"),
        ([8.9, 0.87], [-1.0, 1.2], r"current_limit = \[-1.0, 1.2\]: must be finite or inf and > 0"),
        ([8.9, 0.87], [np.nan, 1.2], r"current_limit = \[nan, 1.2\]: must be finite or inf and > 0"),
        ([8.9, 0.87], None, r"current_limit = None: must be a number or 2 numbers"),
    ],
)
def test_the_composite_controller_refuses_torque_constants_and_limits_it_cannot_use(rig, ktg, limit, says):
    # a NaN Ktg divides every estimate into NaN currents; a negative limit saturated them wrongly
    _refused(lambda: CompositeController(rig[2], ESO(P0=[0.1, 0.01], dt=0.002), ktg, limit), says)


def test_the_composite_controller_takes_an_unlimited_current():
    c = CompositeController(np.ones((2, 4)), ESO(P0=[0.1, 0.01], dt=0.002), 1.0, math.inf)
    assert c.limit.tolist() == [math.inf, math.inf] and c.ktg.tolist() == [1.0, 1.0]


@pytest.mark.parametrize(
    ("kw", "says"),
    [
        (
            {"deflection_limit": math.nan},
            r"deflection_limit = nan: must be a number > 0 \(multiples of each link's length\), or inf",
        ),
        ({"deflection_limit": -1.0}, r"deflection_limit = -1.0: must be a number > 0"),
        ({"deflection_limit": "1.0"}, r"deflection_limit = '1.0': must be a number > 0"),
        ({"delay": "no"}, r"delay = 'no': must be True or False"),
        ({"raise_on_divergence": math.nan}, r"raise_on_divergence = nan: must be True or False"),
        ({"seed": -1}, r"seed = -1: must be None, an integer >= 0, ints or a numpy Generator"),
        ({"seed": 0.5}, r"seed = 0.5: must be None"),
        ({"duration": HUGE}, r"duration = 1000.*: must be a finite number > 0 \(s\)"),
        ({"q0": "abc"}, r"q0 = 'abc': must be \d+ real numbers"),
        ({"q0": np.zeros(6, dtype=complex)}, r"q0 = array\(\[0\.\+0\.j.*must be 6 real numbers"),
    ],
)
def test_simulate_refuses_options_that_would_run_on_silently(rig, kw, says):
    # deflection_limit = nan turned the divergence check off (NaN compares false): a run whose modes
    # grew past the links' lengths returned success; a truthy string switched the delay on
    arm, hw, gains = rig
    args = {"controller": state_feedback(gains), "drives": hw.drives, "duration": 0.1} | kw
    _refused(lambda: simulate(arm, **args), says)


def test_simulate_still_takes_every_seed_numpy_does(rig):
    # an int, a Generator, a SeedSequence or a list of ints seed the gauges' noise alike; another
    # seed gives other noise (so the comparison can fail)
    arm, hw, gains = rig
    noisy = replace(hw.sensors, gauge_noise=(1e-4, 1e-4))

    def run(seed):
        return simulate(
            arm, controller=state_feedback(gains), drives=hw.drives, sensors=noisy, duration=0.05, seed=seed
        ).measurement

    a = run(3)
    np.testing.assert_array_equal(a, run(np.random.default_rng(3)))
    np.testing.assert_array_equal(a, run(np.random.SeedSequence(3)))
    np.testing.assert_array_equal(run([3, 1]), run(np.random.SeedSequence([3, 1])))
    assert not np.array_equal(a, run(4))
    res = simulate(
        arm, controller=state_feedback(gains), drives=hw.drives, duration=0.05, deflection_limit=math.inf
    )
    assert res.success  # inf: no deflection check, as before


@pytest.mark.parametrize(
    ("kw", "says"),
    [
        ({"current_limit": HUGE}, r"drive.current_limit = 1000.* must be a number > 0 \(A\), or inf"),
        ({"current_limit": True}, r"drive.current_limit = True: must be a number > 0"),
        ({"drive_stiffness": HUGE}, r"drive.drive_stiffness = 1000.*, or inf \(a rigid drive\)"),
        ({"current_delay": HUGE}, r"drive.current_delay = 1000.*: must be an integer from 0 to 1e\+09"),
        ({"ktg": HUGE}, r"drive.ktg = 1000.*: must be a finite real number"),
    ],
)
def test_a_drive_refuses_an_integer_too_large_for_a_float_and_a_boolean_limit(kw, says):
    # 10**400 raised Python's OverflowError, or passed as a limit and failed later in the loop;
    # True passed as a 1 A limit
    _refused(lambda: Drive(**({"ktg": 1.0} | kw)), says)


def test_a_drive_keeps_its_limits_as_floats():
    d = Drive(ktg=1.0, current_limit=2, drive_stiffness=math.inf)
    assert type(d.current_limit) is float and d.current_limit == 2.0 and not d.compliant


def test_ideal_sensors_need_a_count_of_joints():
    _refused(lambda: Sensors.ideal(-1), r"Sensors.ideal: n_joints = -1: must be an integer >= 1")
    _refused(lambda: Sensors.ideal("a"), r"Sensors.ideal: n_joints = 'a': must be an integer >= 1")


@pytest.mark.parametrize(
    ("call", "says"),
    [
        (lambda: frequency_roots(math.nan), r"frequency_roots: n = nan: must be an integer >= 0"),
        (lambda: frequency_roots(2.5), r"frequency_roots: n = 2.5: must be an integer >= 0"),
        (lambda: frequency_roots(2, mu=-1.0), r"frequency_roots.mu = -1.0: must be >= 0"),
        (lambda: link_modes(0.5, 0.2, -1.0, 2), r"link_modes.EI = -1.0: must be > 0"),
        (lambda: link_modes(0.5, math.inf, 1.0, 2), r"link_modes.mass = inf: must be finite"),
        (lambda: link_modes(0.0, 0.2, 1.0, 2), r"link_modes.length = 0.0: must be > 0"),
        (lambda: link_modes(0.5, 0.2, 1.0, 2.5), r"link_modes: n = 2.5: must be an integer >= 0"),
        (lambda: link_modes(0.5, 0.2, 1.0, 2, tip_mass=-0.1), r"link_modes.tip_mass = -0.1: must be >= 0"),
    ],
)
def test_the_mode_functions_refuse_what_has_no_modes(call, says):
    # frequency_roots(nan) returned 3183 roots; link_modes with EI < 0 returned NaN frequencies
    _refused(call, says)


def test_the_mode_functions_still_give_the_clamped_free_roots():
    # the clamped-free beam: cos(l) cosh(l) = -1, beta l = 1.8751, 4.6941
    np.testing.assert_allclose(frequency_roots(np.int64(2)), [1.875104, 4.694091], atol=1e-6)
    assert link_modes(0.5, 0.2, 1.0, 0).omega.size == 0


@pytest.fixture(scope="module")
def record():
    return load_record()


@pytest.mark.parametrize(
    ("change", "says"),
    [
        ({"hub_angle": "nan@7"}, r"hub_angle at sample 7 \(t = 0.014 s\) is \[nan, .*\]: must be finite"),
        ({"sample_rate": math.nan}, r"sample_rate = nan: must be a finite number > 0 \(Hz\)"),
        ({"sample_rate": 0.0}, r"sample_rate = 0.0: must be a finite number > 0 \(Hz\)"),
        ({"current": "short"}, r"current has shape \(9999, 2\), dtype float64; need \(10000, 2\) floats"),
        ({"t": "backwards"}, r"t must be finite and increasing \(s\)"),
        ({"meta": None}, r"meta = None: must be the sidecar, a dict"),
    ],
)
def test_a_record_built_in_memory_is_checked_as_a_loaded_one(record, change, says):
    # a NaN hub angle gave NaN RMSEs in compare(); a rate of 0 a ZeroDivisionError
    ((key, v),) = change.items()
    if v == "nan@7":
        v = record.hub_angle.copy()
        v[7, 0] = math.nan
    elif v == "short":
        v = record.current[1:]
    elif v == "backwards":
        v = record.t[::-1].copy()
    _refused(lambda: replace(record, **{key: v}), says)


def test_a_record_without_its_controller_says_so(record):
    bare = replace(record, meta={})
    _refused(bare.controller, r"its sidecar has no controller with gains K1 and K2")


def test_a_replay_window_is_a_run_of_consecutive_samples(record):
    arm = preset("quanser-2dsfl")
    _refused(
        lambda: replay(record, arm, window=slice(0, 200, 2)), r"window = slice\(0, 200, 2\): step must be 1"
    )
    _refused(lambda: replay(record, arm, window=(0, 200)), r"window = \(0, 200\): must be a slice of samples")
    _refused(lambda: replay(record, arm, window=slice(0.0, 200)), r"its ends must be sample indices")
    _refused(
        lambda: replay(record, arm, window=slice(200, 100)), r"need at least 2 of the record's 10000 samples"
    )
    res = replay(record, arm, window=slice(0, 100))
    _refused(
        lambda: compare(record, res, slice(0, 50)),
        r"compare: the result has 100 samples of 2 joints, the window 50",
    )
    _refused(
        lambda: residual_spectra(record, res, slice(0, 100), nperseg=0),
        r"nperseg = 0: must be an integer >= 8",
    )
    assert compare(record, res, slice(-100, None))["samples"] == 100  # Python's negative ends


@pytest.mark.parametrize(
    ("kw", "says"),
    [
        ({"names": ["zzz"]}, r"identify: parameter name .*zzz"),
        ({"names": "gauge1_scale@lqr"}, r"identify: names = 'gauge1_scale@lqr': give a list"),
        ({"names": []}, r"identify: names = \[\]: give a list of one or more"),
        ({"starts": -1}, r"identify: starts = -1: must be an integer >= 0"),
        ({"workers": 0}, r"identify: workers = 0: must be an integer >= 1"),
        ({"bootstrap": math.nan}, r"identify: bootstrap = nan: must be an integer >= 0"),
        ({"search_nfev": 0}, r"identify: search_nfev = 0: must be an integer >= 1"),
        ({"seed": -1}, r"identify: seed = -1: must be an integer >= 0"),
        ({"deadline": math.nan}, r"identify: deadline = nan: must be None or a time.monotonic\(\) time"),
        ({"fit_windows": [(0.0, 5.0), (0.0, 5.0)]}, r"identify: fit_windows: 2 for 1 record\(s\)"),
        ({"records": []}, r"identify: records: give one or more RigRecord"),
    ],
)
def test_identify_refuses_options_before_any_replay(record, kw, says):
    # unknown or empty names fitted nothing and returned an empty result; a NaN deadline never came
    from flexarm.identify import identify

    args = {"records": [record], "progress": False} | kw
    _refused(lambda: identify(preset("quanser-2dsfl"), **args), says)


def test_a_run_too_large_for_memory_is_refused_before_any_work(rig):
    # 1e7 s at 500 Hz: about 4e13 bytes, which ended in a MemoryError (or the OOM killer)
    arm, hw, gains = rig
    _refused(
        lambda: simulate(arm, controller=state_feedback(gains), drives=hw.drives, duration=1e7),
        r"duration = 1e\+07 s at 500 Hz and \d+ substeps: the run needs about .* bytes, "
        r"over max_memory = 4e\+09",
    )
    _refused(
        lambda: simulate(arm, controller=state_feedback(gains), drives=hw.drives, duration=0.1, max_memory=0),
        r"max_memory = 0: must be a number of bytes > 0, or inf \(no cap\)",
    )


def test_the_memory_estimate_covers_a_runs_peak(rig):
    # tracemalloc sees NumPy's allocations: the run's peak, with the disturbance on its half-step grid
    # at 20 substeps (the largest term), stays under the estimate the refusal is made on
    import tracemalloc

    from flexarm.simulate import run_bytes

    arm, hw, gains = rig
    kw = {"controller": state_feedback(gains), "drives": hw.drives, "duration": 4.0, "seed": 1}
    dist = [signals.Sinusoid(0.1, 1.0), signals.Sinusoid(0.05, 2.0)]
    simulate(arm, **(kw | {"duration": 0.05}))  # compiled and cached before the count
    for extra in ({"substeps": 2}, {"substeps": 20, "disturbance": dist}):
        tracemalloc.start()
        try:
            res = simulate(arm, **(kw | extra))
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        est = run_bytes(res.t.size - 1, res.q.shape[1], 2, res.substeps)
        assert peak <= est <= 3 * peak, (extra, peak, est)


def _boom(t):
    raise ZeroDivisionError("float division by zero")


@pytest.mark.parametrize(
    ("kw", "says"),
    [
        ({"sensors": "ideal"}, r"sensors = 'ideal': give a flexarm.hardware.Sensors \(Sensors.ideal\(2\)"),
        ({"observer": "eso"}, r"observer = 'eso': give an observer with initial_state\(\) and step\(\)"),
        (
            {"reference": _boom},
            r"reference: calling it on the time grid \(s\) gave ZeroDivisionError: float div",
        ),
        (
            {"reference": lambda t: np.zeros((t.size, 2)) * 1j},
            r"reference: calling it .* gave TypeError: complex",
        ),
        (
            {"reference": [np.sin, _boom]},
            r"reference\[1\]: calling it on the time grid \(s\) gave ZeroDivision",
        ),
        ({"reference": np.zeros((51, 2), dtype=complex)}, r"reference: array of dtype complex128; give real"),
    ],
)
def test_simulate_names_the_input_it_could_not_use(rig, kw, says):
    # each raised NumPy's or the callable's own error (or dropped the imaginary part) without saying
    # which input it came from
    arm, hw, gains = rig
    args = {"controller": state_feedback(gains), "drives": hw.drives, "duration": 0.1} | kw
    _refused(lambda: simulate(arm, **args), says)


def test_the_linear_tools_refuse_weights_and_rates_they_cannot_use(rig):
    from flexarm import ArmModel
    from flexarm.analysis import sampled_loop
    from flexarm.control import lqr

    arm, hw, _ = rig
    design = ArmModel(arm.with_modes(1))
    q = np.eye(8)
    q[0, 1] = 1.0
    _refused(lambda: lqr(design, hw.drives, Q=q), r"lqr: Q must be symmetric \(positive semi-definite\)")
    _refused(
        lambda: lqr(design, hw.drives, Q=-np.eye(8)), r"lqr: Q must be positive semi-definite; its smallest"
    )
    _refused(lambda: lqr(design, hw.drives, R=np.zeros((2, 2))), r"lqr: R must be positive definite")
    _refused(lambda: lqr(design, hw.drives, Q=np.full((8, 8), np.nan)), r"lqr: Q must be finite")
    _refused(lambda: lqr(design, hw.drives, Q="abc"), r"lqr: Q = 'abc': must be a matrix of real numbers")
    _refused(lambda: lqr(arm, hw.drives), r"lqr: design = Arm\(.*: give a flexarm.ArmModel")
    _refused(lambda: lqr(design, None), r"lqr: drives = None: give one flexarm.hardware.Drive per joint")
    G = np.zeros((2, 8))
    _refused(
        lambda: sampled_loop(design, G, hw.drives, hw.sensors, sample_rate=0.0),
        r"sample_rate = 0.0: must be a finite number > 0 \(Hz\)",
    )
    _refused(
        lambda: sampled_loop(design, G, hw.drives, None), r"sensors = None: give a flexarm.hardware.Sensors"
    )
    _refused(lambda: sampled_loop(arm, G, hw.drives, hw.sensors), r"model = Arm\(.*: give a flexarm.ArmModel")
    assert sampled_loop(design, G, hw.drives, hw.sensors).spectral_radius > 0  # the same call, well formed


def test_an_observer_whose_sampled_form_diverges_or_overflows_is_refused():
    # the SMO integrates P0 S' = -K S - ... by explicit Euler: |1 - K h / P0| > 1 beyond K h / P0 = 2,
    # and bandwidth 1e5 gave NaN estimates with success = True
    _refused(
        lambda: SMO(P0=[0.02, 0.005], dt=0.002, bandwidth=1e5),
        r"SMO: K dt / \(P0 substeps\) = 20: must be < 2, .*; give substeps >= 101",
    )
    assert SMO(P0=[0.02, 0.005], dt=0.002, bandwidth=1e5, substeps=101).substeps == 101
    _refused(
        lambda: ESO(P0=[0.02, 0.005], dt=0.002, bandwidth=[30.0, 1e300]),
        r"ESO: joint 2's betas \[3e\+300, inf, inf\] .* overflow its discretisation",
    )


@pytest.mark.parametrize(
    ("call", "says"),
    [
        (lambda: signals.Constant(math.nan), r"constant.value = nan: must be a finite"),
        (lambda: signals.Constant(HUGE), r"constant.value = 1000.*: must be a finite"),
        (
            lambda: signals.SmoothSquare(1.0, 0.1, offset=math.nan),
            r"smooth_square.offset = nan: must be a finite",
        ),
        (
            lambda: signals.SmoothSquare(1.0, 0.1, phase=math.inf),
            r"smooth_square.phase = inf: must be a finite",
        ),
        (
            lambda: signals.SmoothStep(1.0, offset=math.nan),
            r"smooth_step.offset = nan: must be a finite",
        ),
        (
            lambda: signals.BandLimitedNoise(1.0, 1e6),
            r"band_limited_noise: duration = 100 s at bandwidth_hz = 1e\+06 needs 2e\+09 grid points",
        ),
        (
            lambda: signals.BandLimitedNoise(1.0, 5.0, seed=0.5),
            r"band_limited_noise.seed = 0.5: must be an integer >= 0",
        ),
        (
            lambda: signals.BandLimitedNoise(1.0, 5.0, duration=-1.0),
            r"band_limited_noise.duration = -1.0: must be > 0",
        ),
    ],
)
def test_signals_refuse_values_that_would_be_nan_or_never_end(call, says):
    # a NaN offset or phase gave NaN signals; bandwidth 1e6 over 100 s drew 2e9 points (a hang)
    _refused(call, says)


def test_the_remaining_helpers_name_their_bad_argument(record):
    from flexarm.control import open_loop
    from flexarm.validate import hold_spectrum, hold_windows, ringing

    t = np.arange(1000) / 500.0
    y = np.sin(2 * np.pi * 2.0 * t)
    _refused(lambda: record.window("1.0", 2.0), r"window start = '1.0': must be a finite number of seconds")
    _refused(lambda: preset("quanser-2dsfl").with_modes(None), r"modes = None: give one count or 2 counts")
    _refused(lambda: state_feedback([[1, 2], [3]]), r"state_feedback: gains = \[\[1, 2\], \[3\]\]: must be")
    _refused(lambda: open_loop(math.nan), r"open_loop: n_joints = nan: must be an integer >= 1")
    _refused(lambda: ringing(t, y, [0.5], start=HUGE), r"ringing.start = 1000.*: must be finite")
    _refused(lambda: hold_windows(t, np.zeros((1000, 2)), start=math.nan), r"hold_windows.start = nan")
    _refused(
        lambda: hold_spectrum(y[:, None], [slice(0, 900)], math.inf), r"sample_rate = inf: must be a finite"
    )
    assert preset("quanser-2dsfl").with_modes(np.int64(1)).links[1].modes == 1  # numpy's ints count


def test_what_was_taken_before_is_still_taken(rig, record):
    # the second reading's list: numpy scalars, a symmetric weight with round-off, None and inf
    from flexarm import ArmModel
    from flexarm.analysis import sampled_loop
    from flexarm.control import lqr
    from flexarm.identify import identify

    arm, hw, _ = rig
    design = ArmModel(arm.with_modes(1))
    rng = np.random.default_rng(0)
    U, _r = np.linalg.qr(rng.normal(size=(8, 8)))
    Q = U @ np.diag(rng.uniform(1.0, 100.0, 8)) @ U.T  # symmetric to round-off only
    assert not np.array_equal(Q, Q.T)
    ctrl, info = lqr(design, hw.drives, Q=Q)
    assert np.all(np.real(info["closed_loop_poles"]) < 0)
    assert (
        sampled_loop(
            design, np.zeros((2, 8)), hw.drives, hw.sensors, sample_rate=np.int64(500)
        ).spectral_radius
        > 0
    )
    assert replace(record, sample_rate=np.float32(500.0)).sample_rate == 500.0
    assert frequency_roots(2, mu=np.float32(0.1)).size == 2
    # seed None and an endless deadline pass identify's checks (the empty records are refused next)
    _refused(
        lambda: identify(arm, [], seed=None, deadline=math.inf, progress=False),
        r"identify: records: give one or more RigRecord",
    )
