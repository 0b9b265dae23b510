"""LuGre hubs: the frozen-rate bristle step at its substeps against the bristles in RK4 at theirs.

Run: ``python benchmarks/lugre.py``. Two cases on the identified rig
(``quanser-2dsfl-identified``, LuGre hubs with sigma0 = 1e4 and 300 N m/rad),
each run the two ways in this process, median of 5 after a warm-up:

* closed loop: 20 s at 500 Hz under LQR designed on the 1-mode model through
  the preset's sensors (:func:`flexarm.control.lqr` with ``sensors``: the
  design for the state diverges through the gauges' 2 Hz low-pass),
  0.35 rad / 0.1 Hz sinusoidal references, the preset's drives and sensors;
* replay: each packaged rig record's first half (the identification's fit
  window), closed loop as recorded, unquantised, with the identified values
  (:func:`flexarm.identify.simulate_record`).

"old": the bristles z taken through the RK4 stages (the kernel's
``LUGRE_IN_RK4`` law) at the substeps the library asked for then (the
bristle rate sigma0 |v| / F_c counted at 1 rad/s in ``default_substeps``, at
1.5 times the record's fastest hub rate in ``identify.substeps_for``, both
reproduced here); "new": the frozen-rate step at today's
:func:`flexarm.simulate.default_substeps`. The last column is the largest
RMS difference of the hub angles between the two runs (rad). In the closed
loop it is mostly the plant's own step at 1 substep (hub rates and modes in
RK4 at h |lambda_max| = 0.8; the same run with tanh hubs differs from its
200-substep self by 2.1e-3 rad, measured) and the encoders' quantisation,
which turns any difference into a different sequence of quanta (the old scheme
at 48 and at 200 substeps already differ by 3.4e-5 rad); the replays are
unquantised (``tests/test_elements.py`` measures the bristle step's own error).
"""

from __future__ import annotations

import importlib
import math
import statistics
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from flexarm import ArmModel, preset, simulate
from flexarm._simkernel import LUGRE_IN_RK4
from flexarm.control import lqr
from flexarm.identify import apply, packaged_records, record_tag, simulate_record
from flexarm.presets import identified_values, preset_hardware
from flexarm.signals import Sinusoid
from flexarm.simulate import DivergenceError, default_substeps
from flexarm.validate import replay

FS, DURATION, NAME = 500.0, 20.0, "quanser-2dsfl-identified"


@contextmanager
def bristles_in_rk4() -> Iterator[None]:
    """Within: LuGre hubs take their bristles through the RK4 stages (the scheme before)."""
    sim = importlib.import_module("flexarm.simulate")
    own = sim.friction_parameters

    def marked(drives: Any) -> Any:
        fric = own(drives).copy()
        fric[3][fric[3] == 1.0] = LUGRE_IN_RK4
        return fric

    sim.friction_parameters = marked
    try:
        yield
    finally:
        sim.friction_parameters = own


def old_default_substeps(model: ArmModel, fs: float, drives: Any) -> int:
    """The count before: today's, and the bristle rate sigma0 |v| / F_c at |v| = 1 rad/s."""
    rate = max((d.bristle_stiffness / d.coulomb_friction for d in drives if d.has_bristles), default=0)
    return max(default_substeps(model, fs, drives=drives), math.ceil(rate / fs))


def old_replay_substeps(record: Any, model: ArmModel, drives: Any, window: slice) -> int:
    """identify.substeps_for before: h sigma0 |v| / F_c <= 2.5 at 1.5 times the record's fastest hub rate."""
    fs = record.sample_rate
    vmax = np.abs(np.diff(record.hub_angle[window], axis=0)).max(axis=0) * fs * 1.5
    rate = max(
        (d.bristle_stiffness * float(v) / d.coulomb_friction for d, v in zip(drives, vmax) if d.has_bristles),
        default=0.0,
    )
    return max(default_substeps(model, fs), math.ceil(rate / fs / 2.5))


def timed(fn: Callable[[], Any], repeats: int = 5) -> tuple[float, Any]:
    """Median wall time of ``fn()`` over ``repeats`` after one warm-up call (s), and its last result."""
    res = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), res


def old_run(run: Callable[[int], Any], n: int) -> tuple[str, tuple[float, Any]]:
    """:func:`timed` runs of ``run(substeps)`` with the bristles in RK4 at the old count ``n``, or, where
    that diverges (the old count was sized on earlier fits), at the first of 2n, 4n, 8n that does not;
    the count run, marked ``*`` when doubled, and the timing."""
    for k in range(4):
        try:
            with bristles_in_rk4():
                return (f"{n}" if k == 0 else f"{n << k}*"), timed(lambda: run(n << k))
        except DivergenceError:
            continue
    raise RuntimeError(f"the bristles in RK4 diverge at {n} to {8 * n} substeps")


def hub_rms(a: Any, b: Any) -> float:
    """Largest RMS difference of the hub angles q[:, :2] of two results, rad."""
    return float(np.sqrt(np.mean((a.q[:, :2] - b.q[:, :2]) ** 2, axis=0)).max())


def main() -> None:
    rows = []
    plant = ArmModel(preset(NAME))
    hw = preset_hardware(NAME)
    # designed through the preset's sensors: the design for the state diverges through their 2 Hz
    # low-pass (at 7.7 s here, measured)
    ctrl, _ = lqr(ArmModel(preset(NAME).with_modes(1)), hw.drives, sensors=hw.sensors)
    kw = dict(
        controller=ctrl,
        drives=hw.drives,
        sensors=hw.sensors,
        duration=DURATION,
        reference=[Sinusoid(0.35, 0.1), Sinusoid(0.35, 0.1)],
        seed=0,
    )
    n_old, (t_old, r_old) = old_run(
        lambda n: simulate(plant, substeps=n, **kw), old_default_substeps(plant, FS, hw.drives)
    )
    t_new, r_new = timed(lambda: simulate(plant, **kw))
    rows.append(
        (f"closed loop {DURATION:g} s, LQR", n_old, r_new.substeps, t_old, t_new, hub_rms(r_old, r_new))
    )

    nominal, values = preset("quanser-2dsfl"), identified_values()["values"]
    for rec in packaged_records():
        win = rec.window(0.0, rec.t[-1] / 2)
        arm, drives, sensors = apply(nominal, rec, values, quantise=False)
        model = ArmModel(arm)
        n_old, (t_old, r_old) = old_run(
            lambda n: replay(rec, model, drives=drives, sensors=sensors, window=win, substeps=n),  # noqa: B023
            old_replay_substeps(rec, model, drives, win),
        )
        t_new, r_new = timed(lambda: simulate_record(nominal, rec, values, win))  # noqa: B023
        label = f"replay {record_tag(rec)}, first {(win.stop - 1) / rec.sample_rate:.1f} s"
        rows.append((label, n_old, r_new.substeps, t_old, t_new, hub_rms(r_old, r_new)))

    print(f"LuGre hubs on {NAME}: bristles in RK4 (old) vs the frozen-rate bristle step (new), this process")
    cols = ("substeps old", "new", "old ms", "new ms", "ratio", "hub RMS diff")
    print(f"{'case':<30} " + " ".join(f"{c:>{w}}" for c, w in zip(cols, (12, 4, 9, 9, 7, 13))))
    for label, no, nn, to, tn, d in rows:
        print(f"{label:<30} {no:>12} {nn:>4} {to * 1e3:>9.1f} {tn * 1e3:>9.1f} {to / tn:>6.1f}x {d:>13.2e}")
    if any(r[1].endswith("*") for r in rows):
        print("* the old count diverged on today's fit; the bristles in RK4 at the first doubling that runs")


if __name__ == "__main__":
    main()
