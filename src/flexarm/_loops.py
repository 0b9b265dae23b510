"""Which loop runs a simulation: compiled linear, compiled composite, or the controller in Python.

:func:`run` picks, from the controller alone (no observer is known here):

1. a :class:`~flexarm.control.LinearController` and no monitoring observer:
   the whole loop compiled (:func:`flexarm._simkernel.run_loop`);
2. a controller whose ``compiled_loop()`` returns a
   :class:`~flexarm.control.CompiledObserverLoop` (a linear law and an
   observer's compiled step, the paper's eq. 22) and no monitoring observer:
   the same compiled loop with the observer's step passed in;
3. anything else: the same loop with the controller's (and the monitoring
   observer's) ``step`` called from Python once per sample.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from . import _kernels, _observer_abi, _simkernel
from .control import CompiledObserverLoop, LinearController
from .errors import ConfigError
from .measurement import MeasurementLayout
from .model import ArmModel

FloatArray = NDArray[np.float64]


class SimWorkspace(NamedTuple):
    """Scratch arrays of the loop (allocated once per run)."""

    model: _kernels.Workspace
    tau: FloatArray
    k: FloatArray  # (4, 2n + 2) RK4 stages
    xt: FloatArray
    x: FloatArray
    zf: FloatArray


def workspace(model: ArmModel, bristles: bool = False, rotors: bool = False) -> SimWorkspace:
    """Scratch arrays for ``model``, with one bristle state per joint if ``bristles`` (LuGre or
    elasto-plastic hubs) and a rotor angle and rate per joint if ``rotors`` (compliant drives)."""
    n, N = model.n_coordinates, model.n_links
    m = 2 * n + 2 + (N if bristles else 0) + (2 * N if rotors else 0)
    return SimWorkspace(
        _kernels.make_workspace(N, n),
        np.zeros(N),
        np.zeros((4, m)),
        np.zeros(m),
        np.zeros(m),
        np.zeros((4 * N, 2)),  # velocity filters (2 per joint), the gauge low-passes, the bias sums
    )


def compiled_loop_of(controller: Any) -> CompiledObserverLoop | None:
    """A controller's compiled composite form, if it offers one (``compiled_loop()``)."""
    fn = getattr(controller, "compiled_loop", None)
    return fn() if callable(fn) else None


def run(
    model: ArmModel,
    controller: Any,
    observer: Any,
    inp: _simkernel.LoopInputs,
    ws: SimWorkspace,
    out: _simkernel.LoopOutputs,
) -> tuple[int, int, int, dict[str, FloatArray]]:
    """Run the loop (module docstring): (status, sample index reached, rhs evaluations, estimates)."""
    N, K = model.n_links, inp.n_samples
    estimates: dict[str, FloatArray] = {}
    if observer is None and isinstance(controller, LinearController):
        c = controller
        none = np.zeros((1, N))
        status, k_end, nfev = _simkernel.run_loop(
            model.data,
            inp,
            c.Ac,
            c.Bc,
            c.Cc,
            c.Dc,
            c.initial_state(),
            False,
            _observer_abi.no_observer,
            none,
            none,
            inp.ktg,
            inp.ilim,
            ws,
            out,
            np.zeros((0, 0)),
        )
        return status, k_end, nfev, estimates
    cl = compiled_loop_of(controller) if observer is None else None
    if cl is not None:
        E = np.zeros((K + 1, 2 * N))
        sfc = cl.sfc
        status, k_end, nfev = _simkernel.run_loop(
            model.data,
            inp,
            sfc.Ac,
            sfc.Bc,
            sfc.Cc,
            sfc.Dc,
            sfc.initial_state(),
            True,
            cl.step,
            np.ascontiguousarray(cl.par, dtype=float),
            np.ascontiguousarray(cl.state, dtype=float),
            np.ascontiguousarray(cl.ktg, dtype=float),
            np.ascontiguousarray(cl.current_limit, dtype=float),
            ws,
            out,
            E,
        )
        estimates["d_hat"] = E[:, :N]
        estimates[cl.aux_name] = E[:, N:]
        return status, k_end, nfev, estimates
    status, k_end, nfev = _run_python(model, controller, observer, inp, ws, out, estimates)
    return status, k_end, nfev, estimates


def _run_python(
    model: ArmModel,
    controller: Any,
    observer: Any,
    inp: _simkernel.LoopInputs,
    ws: SimWorkspace,
    out: _simkernel.LoopOutputs,
    estimates: dict[str, FloatArray],
) -> tuple[int, int, int]:
    """The same loop as ``_simkernel.run_loop`` with the controller (and observer) in Python.

    The monitoring ``observer`` steps on the measured hub angles and rates and the
    motor torque applied over the previous sample (N m), as in the composite law.
    """
    N, n = model.n_links, model.n_coordinates
    K, substeps, Ts = inp.n_samples, inp.substeps, inp.Ts
    X, Z, R, Y, U, I_app, TAU, W = out
    lay = MeasurementLayout(N)
    x = ws.x
    x[: 2 * n] = inp.x0
    x[2 * n :] = 0.0
    extra = x.size - 2 * n - 2
    nz = N if extra in (N, 3 * N) else 0
    nr = N if extra >= 2 * N else 0
    po = 2 * n + 2 + nz
    if nr:  # the rotors start at the hubs' angles and rates
        x[po : po + N] = inp.x0[:N]
        x[po + N : po + 2 * N] = inp.x0[n : n + N]
    xc = controller.initial_state()
    xo = observer.initial_state() if observer is not None else None
    est_list: list[FloatArray] = []
    estimate_of = getattr(controller, "estimate", None)  # a composite controller's d_hat
    dh_list: list[FloatArray] = []
    tau_applied = np.zeros(N)
    tau_m, dtau, i_now = np.zeros(N), np.zeros(N), np.zeros(N)
    lag_end = np.ascontiguousarray(inp.ilag[-1])
    y = np.zeros(lay.size)
    nfev = 0
    h = Ts / substeps
    for k in range(K + 1):
        _simkernel.measure(
            x,
            n,
            N,
            inp.gauge_rows,
            inp.enc_res,
            inp.noise[k],
            inp.gb,
            inp.ga,
            inp.gauge_live,
            inp.vb,
            inp.va,
            inp.rb,
            inp.ra,
            inp.rlow,
            inp.goff,
            inp.gbias,
            ws.zf,
            k,
            y,
            inp.ix,
        )
        if observer is not None:
            est, xo = observer.step(xo, y[lay.hub_angle], y[lay.hub_rate], tau_applied.copy())
            est_list.append(np.atleast_1d(np.asarray(est, dtype=float)))
        u, xc = controller.step(xc, y.copy(), inp.ref[k])
        if estimate_of is not None:
            dh_list.append(np.atleast_1d(np.asarray(estimate_of(xc), dtype=float)))
        u = np.asarray(u, dtype=float)
        if u.shape != (N,) or not np.all(np.isfinite(u)):
            raise ConfigError(
                f"controller.step returned current of shape {u.shape} "
                f"(finite: {bool(np.all(np.isfinite(u)))}); expected ({N},) finite, A"
            )
        U[k] = u
        # the amplifiers: the same compiled step as the compiled loop's
        _simkernel.amplifier(
            k, U, inp.igain, inp.idelay, inp.ilim, lag_end, inp.ktg, i_now, tau_m, dtau, I_app, TAU
        )
        tau_applied = TAU[k]
        X[k] = x[: 2 * n]
        Z[k, :nz] = x[2 * n + 2 : 2 * n + 2 + nz]
        R[k, : 2 * nr] = x[po : po + 2 * nr]
        Y[k] = y
        W[k] = x[2 * n : 2 * n + 2]
        if k == K:
            break
        nfev += _simkernel.advance(
            model.data, x, tau_m, dtau, inp.ilag, inp.dist[k], h, substeps, inp.fric, ws
        )
        if _simkernel.diverged(x, n, N, inp.limits):
            _store_estimates(estimates, observer, est_list, dh_list, K + 1)
            return _simkernel.DIVERGED, k + 1, nfev
    _store_estimates(estimates, observer, est_list, dh_list, K + 1)
    return _simkernel.OK, K, nfev


def _store_estimates(
    estimates: dict[str, FloatArray], observer: Any, est: list[FloatArray], dh: list[FloatArray], k: int
) -> None:
    if est:
        estimates[getattr(observer, "name", "observer")] = _pad(est, k)
    if dh:
        estimates["d_hat"] = _pad(dh, k)


def _pad(rows: list[FloatArray], k: int) -> FloatArray:
    out = np.full((k, rows[0].size), np.nan)
    out[: len(rows)] = np.array(rows)
    return out
