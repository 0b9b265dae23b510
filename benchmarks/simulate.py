"""Speed of the closed-loop simulator against python-control and solve_ivp, same process.

Run: ``python benchmarks/simulate.py [--batch N]``. The case: the
``quanser-2dsfl`` preset (2 links x 2 modes) as truth plant, 20 s at 500 Hz,
under LQR designed on the 1-mode model (python-control), 0.35 rad / 0.1 Hz
sinusoidal references, Quanser's sensors.

Rows:

* flexarm: :func:`flexarm.simulate`, compiled loop, median of 5 after warm-up.
* (a) python-control: ``control.input_output_response`` on a
  ``NonlinearIOSystem`` of the same plant, restarted every sample with the
  held current (the only correct way to put a zero-order hold and a discrete
  controller around a continuous plant there), run over the first 2 s and
  scaled to 20 s (it is linear in the simulated time).
* (b) solve_ivp: ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-6) restarted
  every sample, same scaling.

Both baselines use the ideal, unquantised hub angles and gauge signals with
the same velocity filter, so their controller sees what flexarm's sees up to
encoder quantisation.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time

import numpy as np

from flexarm import ArmModel, preset, simulate, simulate_batch
from flexarm.control import lqr
from flexarm.hardware import quanser_drives, quanser_sensors
from flexarm.signals import Sinusoid

FS, DURATION, BASE_DURATION = 500.0, 20.0, 2.0


def setup():
    plant = ArmModel(preset("quanser-2dsfl"))
    ctrl, _ = lqr(ArmModel(preset("quanser-2dsfl").with_modes(1)), quanser_drives())
    ref = [Sinusoid(0.35, 0.1), Sinusoid(0.35, 0.1)]
    return plant, ctrl, ref


def _baseline(plant, ctrl, ref, duration, integrate):
    """Sampled loop in Python around a continuous integrator restarted each sample."""
    drives = quanser_drives()
    ktg = np.array([d.ktg for d in drives])
    ilim = np.array([d.current_limit for d in drives])
    rows, _ = plant.output_matrix(("hub_angle", "gauge_deflection_angle"))
    from scipy.signal import lfilter_zi

    vb, va = quanser_sensors().velocity_filter(FS)
    n = plant.n_coordinates
    K = int(round(duration * FS))
    x = np.zeros(2 * n)
    zi = None
    t = np.arange(K + 1) / FS
    r = np.column_stack([s(t) for s in ref])
    from scipy.signal import lfilter

    nfev = 0
    for k in range(K):
        pos = rows @ x[:n]  # theta1, theta2, alpha1, alpha2
        if zi is None:
            zi = np.array([lfilter_zi(vb, va) * 0.0 for _ in range(4)])
            for c in range(4):  # start at rest on the first sample
                zi[c] = np.array([(vb[1] + vb[2]) * pos[c], vb[2] * pos[c]])
        vel = np.zeros(4)
        for c in range(4):
            out, zi[c] = lfilter(vb, va, [pos[c]], zi=zi[c])
            vel[c] = out[0]
        y = np.array([pos[0], pos[2], vel[0], vel[2], pos[1], pos[3], vel[1], vel[3]])
        u, _ = ctrl.step(np.zeros(0), y, r[k])
        tau = ktg * np.clip(u, -ilim, ilim)
        x, ev = integrate(x, tau, t[k], t[k + 1])
        nfev += ev
    return x, nfev


def _pc_integrate(plant):
    import control

    sys_ = control.nlsys(
        lambda t, x, u, params: plant.state_derivative(x, u),
        None,
        inputs=2,
        outputs=2 * plant.n_coordinates,
        states=2 * plant.n_coordinates,
    )
    counter = [0]

    def integrate(x, tau, t0, t1):
        resp = control.input_output_response(
            sys_,
            [t0, t1],
            np.column_stack([tau, tau]),
            x,
            solve_ivp_method="RK45",
            solve_ivp_kwargs={"rtol": 1e-6},
        )
        counter[0] += 1
        return resp.states[:, -1], 0

    return integrate


def _ivp_integrate(plant):
    from scipy.integrate import solve_ivp

    def integrate(x, tau, t0, t1):
        sol = solve_ivp(lambda t, xx: plant.state_derivative(xx, tau), (t0, t1), x, rtol=1e-6, atol=1e-9)
        return sol.y[:, -1], sol.nfev

    return integrate


def _metric(res):
    return float(np.sqrt(np.mean((res.q[:, :2] - res.reference) ** 2)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=1000, help="batch size (default 1000)")
    args = ap.parse_args()
    plant, ctrl, ref = setup()
    hw = dict(drives=quanser_drives(), sensors=quanser_sensors())
    kw = dict(controller=ctrl, duration=DURATION, reference=ref, seed=0, **hw)
    simulate(plant, **kw)  # warm-up
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        res = simulate(plant, **kw)
        times.append(time.perf_counter() - t0)
    t_flex = statistics.median(times)

    t0 = time.perf_counter()
    _, _ = _baseline(plant, ctrl, ref, BASE_DURATION, _pc_integrate(plant))
    t_pc = (time.perf_counter() - t0) * DURATION / BASE_DURATION
    t0 = time.perf_counter()
    _, nfev_ivp = _baseline(plant, ctrl, ref, BASE_DURATION, _ivp_integrate(plant))
    t_ivp = (time.perf_counter() - t0) * DURATION / BASE_DURATION
    nfev_ivp = int(nfev_ivp * DURATION / BASE_DURATION)

    print(
        f"closed loop: quanser-2dsfl 2x2 modes, LQR, {DURATION:g} s at {FS:g} Hz "
        f"({res.substeps} RK4 sub-steps per sample)"
    )
    print(f"{'method':<34} {'wall time':>11} {'rhs evals':>10} {'us/eval':>8} {'ratio':>8}")
    print(
        f"{'flexarm.simulate (median of 5)':<34} {t_flex * 1e3:>8.1f} ms {res.nfev:>10} "
        f"{t_flex / res.nfev * 1e6:>8.3f} {1.0:>7.0f}x"
    )
    print(f"{'(a) python-control, per sample*':<34} {t_pc:>9.2f} s {'-':>10} {'-':>8} {t_pc / t_flex:>7.0f}x")
    print(
        f"{'(b) solve_ivp RK45, per sample*':<34} {t_ivp:>9.2f} s {nfev_ivp:>10} "
        f"{t_ivp / nfev_ivp * 1e6:>8.2f} {t_ivp / t_flex:>7.0f}x"
    )
    print(f"* run over the first {BASE_DURATION:g} s and scaled to {DURATION:g} s; ratio = time / flexarm's")

    # a second process: how soon is compiled code running (disk cache)?
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    first_sim = (
        "import time; t0 = time.perf_counter(); from flexarm import ArmModel, preset, simulate; "
        "from flexarm.control import state_feedback; p = ArmModel(preset('quanser-2dsfl')); "
        "from flexarm.presets import preset_hardware; hw = preset_hardware('quanser-2dsfl'); "
        "c = state_feedback([[15.81, -42.93, 2.183, -0.7065], [15.81, -40.33, 0.4239, -0.7109]]); "
        "simulate(p, controller=c, drives=hw.drives, sensors=hw.sensors, duration=0.1); "
        "print(time.perf_counter() - t0)"
    )
    with_lqr = (
        "import time; t0 = time.perf_counter(); import benchmarks.simulate as b; p, c, r = b.setup(); "
        "from flexarm import simulate; from flexarm.hardware import quanser_hardware as q; "
        "simulate(p, controller=c, drives=q().drives, sensors=q().sensors, duration=0.1, reference=r); "
        "print(time.perf_counter() - t0)"
    )
    for label, code in (
        ("with Quanser's gains", first_sim),
        ("with the LQR designed in it (imports python-control)", with_lqr),
    ):
        out = subprocess.run(
            [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True
        )
        print(f"new process, start to first simulated result, {label}: {float(out.stdout.strip()):.2f} s")

    if args.batch:
        cases = [
            dict(controller=ctrl, duration=DURATION, reference=ref, seed=s, **hw) for s in range(args.batch)
        ]
        t0 = time.perf_counter()
        rmse = simulate_batch(plant, cases, workers=os.cpu_count(), reduce=_metric)
        t_batch = time.perf_counter() - t0
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(
            f"batch of {args.batch} runs on {os.cpu_count()} processes: {t_batch:.1f} s "
            f"({t_batch / args.batch * 1e3:.1f} ms/run); peak memory {own:.0f} MB parent, "
            f"{peak:.0f} MB largest worker; rmse spread {np.ptp(rmse):.2e} rad over seeds"
        )


if __name__ == "__main__":
    main()
