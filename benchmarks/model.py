"""Time per right-hand-side evaluation of the arm model.

Run: ``python benchmarks/model.py``. Prints a table for the 2-link Quanser
preset with 1, 2 and 3 modes per link, with geometric stiffening on (the
default) and off (the classical model):

* compiled, in a loop: ``flexarm._kernels.state_derivative`` called from a
  numba loop, as the simulator calls it (no Python in between);
* compiled, from Python: one call per evaluation through numba's dispatcher;
* interpreted: the same kernel code run by the Python interpreter (numba's
  ``py_func``, NumPy arrays, no compilation), in the same process.

Ratios are against the interpreted run.
"""

from __future__ import annotations

import time
import types

import numpy as np
from numba import njit

from flexarm import ArmModel, preset
from flexarm import _kernels as K


@njit  # not cached: numba's cache would not see changes in the kernels it calls
def _loop(d, x, tau, ws, dx, n):
    s = 0.0
    for _ in range(n):
        x[0] += 1e-12  # keep the work from being hoisted
        K.state_derivative(d, x, tau, ws, dx)
        s += dx[-1]
    return s


def _interpreted():
    """The kernels as plain Python functions (each njit replaced by its py_func)."""
    names = ["mass_and_bias", "cholesky_solve", "accelerations", "state_derivative"]
    ns = dict(vars(K))
    for name in names:
        ns[name] = getattr(K, name).py_func
    funcs = {name: types.FunctionType(getattr(K, name).py_func.__code__, ns, name) for name in names}
    ns.update(funcs)
    return funcs["state_derivative"]


def _best(fn, reps=5):
    t = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return min(t)


def main() -> None:
    interp = _interpreted()
    rows = []
    for modes, stiffening in [(k, s) for k in (1, 2, 3) for s in (True, False)]:
        model = ArmModel(preset("quanser-2dsfl").with_modes(modes), geometric_stiffening=stiffening)
        n = model.n_coordinates
        d = model.data
        ws = K.make_workspace(model.n_links, n)
        rng = np.random.default_rng(0)
        x = np.concatenate([rng.uniform(-1, 1, 2), rng.normal(0, 0.01, n - 2), rng.normal(0, 1, n)])
        tau = np.array([0.3, -0.1])
        dx = np.empty(2 * n)
        # check the three paths agree before timing them
        ref = model.state_derivative(x, tau)
        interp(d, x.copy(), tau, ws, dx)
        assert np.allclose(dx, ref, rtol=1e-12, atol=1e-12)
        _loop(d, x.copy(), tau, ws, dx, 10)  # compile / load from cache
        N_loop = 200_000
        t_loop = _best(lambda: _loop(d, x.copy(), tau, ws, dx, N_loop)) / N_loop
        N_py = 20_000
        sd = K.state_derivative

        def py_calls():
            for _ in range(N_py):
                sd(d, x, tau, ws, dx)

        t_py = _best(py_calls) / N_py
        N_int = 200

        def interp_calls():
            for _ in range(N_int):
                interp(d, x, tau, ws, dx)

        t_int = _best(interp_calls, reps=3) / N_int
        rows.append((modes, "on" if stiffening else "off", n, t_loop, t_py, t_int))

    print("flexarm model: right-hand side dx/dt = f(x, tau), quanser-2dsfl (2 links)")
    print(
        f"{'modes/link':>10} {'stiffening':>10} {'n (q)':>6} {'compiled loop':>15} {'compiled call':>15} "
        f"{'interpreted':>13} {'speed-up':>9}"
    )
    for modes, stiff, n, t_loop, t_py, t_int in rows:
        print(
            f"{modes:>10} {stiff:>10} {n:>6} {t_loop * 1e6:>12.3f} us {t_py * 1e6:>12.3f} us "
            f"{t_int * 1e6:>10.1f} us {t_int / t_loop:>8.0f}x"
        )
    print("speed-up = interpreted / compiled loop (same code, same process)")


if __name__ == "__main__":
    main()
