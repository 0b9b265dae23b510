"""The compiled sampled-data loop: RK4 between samples, zero-order hold, sensors, LTI controller.

One call runs a whole simulation with no Python in between. The controller
here is any discrete LTI system on [measurement; reference] (state feedback,
filters, ...), optionally composed with a compiled disturbance observer (the
paper's eq. 22): the observer's compiled step is passed in as a numba
``cfunc`` of the signature :data:`flexarm._observer_abi.OBSERVER_STEP`, so this
module knows no observer (each one keeps its compiled step beside its Python one, see
:mod:`flexarm.observers.base`). Other controllers run through
:func:`advance`, one sample at a time, from Python.

The measurement vector's layout comes from
:class:`flexarm.measurement.MeasurementLayout` as an index table ``ix``
(channels, N): row 0 hub angles, 1 deflection angles, 2 and 3 their rates.
The hub friction laws are :func:`hub_friction` (tanh-regularised Coulomb plus
viscous) and :func:`lugre_friction` (LuGre), written once: the plant's
right-hand side and the recorded joint torque (:func:`friction_series`) both
call them through :func:`friction`.

State passed to the plant right-hand side is x = [q; q'] (2n,), extended in
the integrator by two energy accumulators (J): the work done on the joints by
the motors and the external disturbance, and the energy dissipated by modal
damping and hub friction (with LuGre hubs, this includes the energy held in
the bristles, sigma0 z^2 / 2); then, when a hub has the LuGre law, the bristle
deflection z (rad) of every joint (N; 0 and constant on a tanh hub):
then, when a drive is compliant (a rotor behind a torsional spring), the rotor
angles phi (rad) and rates phi' (rad/s) of every joint (N each; constant on a
rigid drive): x = [q; q'; W_act; W_diss; z; phi; phi']. All but z are
integrated by the same RK4 steps, so the energy balance holds to the
integrator's accuracy (with compliant drives the energy includes the rotors'
kinetic energy and the springs' potential energy); z, whose rate is stiff,
takes its exact solution for a frozen hub rate inside those steps
(:func:`_advance_bristles`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ._kernels import accelerations

OK = 0
DIVERGED = 1

FloatArray = NDArray[np.float64]


class LoopInputs(NamedTuple):
    """Everything the sampled loop needs besides the model and the controller."""

    x0: FloatArray  # (2n,) initial [q; q']
    n_samples: int  # K: the loop visits samples 0..K
    substeps: int  # RK4 steps per sample
    Ts: float  # sample period, s
    ktg: FloatArray  # (N,) N m/A
    ilim: FloatArray  # (N,) current limits, A
    igain: FloatArray  # (N,) current-amplifier gain, applied / commanded (-)
    idelay: NDArray[np.int64]  # (N,) samples between command and amplifier (computation delay included)
    ilag: FloatArray  # (2 substeps + 1, N) exp(-t / T) of the amplifier's lag on the half-step grid
    fric: FloatArray  # (FRICTION_ROWS, N) friction and drive parameters (FRICTION_ROWS)
    gauge_rows: FloatArray  # (N, n) gauge deflection angle over q
    enc_res: FloatArray  # (N,) encoder quanta, rad (0 = exact)
    noise: FloatArray  # (K+1, N) gauge noise per sample, rad
    gb: FloatArray  # (N, 3) gauge low-pass numerators (1, 0, 0: none)
    ga: FloatArray  # (N, 3) gauge low-pass denominators
    gauge_live: NDArray[np.int64]  # (N,) first sample each gauge channel reads (before it: 0)
    vb: FloatArray  # (3,) velocity filter numerator
    va: FloatArray  # (3,) velocity filter denominator
    rb: FloatArray  # (N, 3) gauge-rate filter numerators (the velocity filter's where not from_lowpass)
    ra: FloatArray  # (N, 3) gauge-rate filter denominators
    rlow: NDArray[np.bool_]  # (N,) the gauge's rate is its low-pass's derivative (on the channel before it)
    goff: FloatArray  # (N,) gauge offsets subtracted before the filters, rad
    gbias: NDArray[np.bool_]  # (N,) the not-live window is a bias-removal window at the filters' input
    ref: FloatArray  # (K+1, N) references, rad
    dist: FloatArray  # (K, 2 substeps + 1, N) disturbance on the half-step grid, N m
    limits: FloatArray  # (n,) |q| beyond which the run has diverged
    ix: NDArray[np.int64]  # (channels, N) measurement layout (MeasurementLayout.index_table)


class LoopOutputs(NamedTuple):
    """Time series the loop writes, one row per sample."""

    X: FloatArray  # (K+1, 2n) state
    Z: FloatArray  # (K+1, N) bristle deflection of the LuGre hubs, rad (0 elsewhere)
    R: FloatArray  # (K+1, 2N) rotor angle (rad) and rate (rad/s) of compliant drives (0 elsewhere)
    Y: FloatArray  # (K+1, 4N) measurement
    U: FloatArray  # (K+1, N) commanded current
    I_app: FloatArray  # (K+1, N) applied current
    TAU: FloatArray  # (K+1, N) motor torque
    W: FloatArray  # (K+1, 2) work in, energy dissipated


def make_outputs(n_samples: int, n: int, N: int, ny: int) -> LoopOutputs:
    """Zeroed outputs for K = ``n_samples``, an arm of n coordinates and N joints, ny measurements."""
    K1 = n_samples + 1
    return LoopOutputs(
        np.zeros((K1, 2 * n)),
        np.zeros((K1, N)),
        np.zeros((K1, 2 * N)),
        np.zeros((K1, ny)),
        np.zeros((K1, N)),
        np.zeros((K1, N)),
        np.zeros((K1, N)),
        np.zeros((K1, 2)),
    )


@njit(cache=True, error_model="numpy")
def hub_friction(b, fc, inv_vs, w):
    """Friction torque of a hub at rate w (rad/s), N m: b w + F_c tanh(w / v_s).

    b viscous (N m s/rad), fc Coulomb F_c (N m), inv_vs 1 / v_s of the tanh velocity
    scale (s/rad; an inverse, because a division here costs the whole kernel ~2x in
    numba). Scalar arguments, one column's entries of ``fric`` (3, N): taking the array
    and an index instead made the compiled loop ~2x slower (measured).
    """
    f = b * w
    if fc != 0.0:
        f += fc * math.tanh(w * inv_vs)
    return f


@njit(cache=True, error_model="numpy", inline="always")
def elastoplastic_alpha(y, zba, zmax):
    """Dupont's alpha of the elasto-plastic law at y = z sgn(w), the deflection along the motion (rad).

    0 while y <= z_ba (the bristle purely elastic: unloading, y < 0, or deflected
    less than the breakaway displacement ``zba``), 1 from y >= z_max = g(w) /
    sigma0 (``zmax``, sliding), and between them the C1 ramp
    (1 + sin(pi (y - (z_max + z_ba) / 2) / (z_max - z_ba))) / 2 (Dupont, Hayward,
    Armstrong and Altpeter 2002, eq. 9).
    """
    if y <= zba:
        return 0.0
    if y >= zmax:
        return 1.0
    return 0.5 + 0.5 * math.sin(math.pi * (y - 0.5 * (zmax + zba)) / (zmax - zba))


@njit(cache=True, error_model="numpy")
def lugre_friction(b, fc, fs, inv_vs, s0, s1, kb, w, z):
    """LuGre friction torque of a hub at rate w (rad/s), bristle deflection z (rad): (F N m, dz/dt rad/s).

    g(w) = F_c + (F_s - F_c) exp(-(w / v_s)^2), dz/dt = w - alpha sigma0 |w| z / g(w),
    F = sigma0 z + sigma1 dz/dt + sigma2 w (Canudas de Wit, Olsson, Astrom and
    Lischinsky 1995). b = sigma2 viscous (N m s/rad), fc F_c and fs F_s the
    Coulomb and static levels (N m, 0 < F_c <= F_s), inv_vs 1 / v_s the inverse
    Stribeck velocity (s/rad), s0 sigma0 bristle stiffness (N m/rad), s1 sigma1
    bristle damping (N m s/rad). kb: the law (< 0: LuGre, alpha = 1; 0 <= kb < 1:
    the elasto-plastic law with elastic fraction kb, alpha of
    :func:`elastoplastic_alpha` with the breakaway displacement z_ba = kb F_c / sigma0).
    """
    r = w * inv_vs
    g = fc + (fs - fc) * math.exp(-r * r)
    al = 1.0
    if kb >= 0.0:
        al = elastoplastic_alpha(z if w >= 0.0 else -z, kb * fc / s0, g / s0)
    dz = w - al * s0 * abs(w) * z / g
    return s0 * z + s1 * dz + b * w, dz


#: Rows of the joint parameter array ``fric`` (rows, N): viscous b, Coulomb F_c,
#: 1 / tanh velocity scale, law (0 tanh, 1 a bristle law: LuGre or elasto-plastic, row 11), static F_s,
#: 1 / Stribeck velocity,
#: bristle stiffness sigma0, bristle damping sigma1; then the drive's compliance:
#: spring k (N m/rad), damper c (N m s/rad), 1 / rotor inertia (1/(kg m^2); 0: rigid drive);
#: then the bristle law: -1 LuGre, 0 <= kb < 1 elasto-plastic with elastic fraction kb.
FRICTION_ROWS = 12


@njit(cache=True, error_model="numpy", inline="always")
def friction(fric, i, w, z):
    """Joint i's friction torque (N m) and bristle rate dz/dt (rad/s; 0 on a tanh hub)."""
    if fric[3, i] != 0.0:
        return lugre_friction(
            fric[0, i], fric[1, i], fric[4, i], fric[5, i], fric[6, i], fric[7, i], fric[11, i], w, z
        )
    return hub_friction(fric[0, i], fric[1, i], fric[2, i], w), 0.0


@njit(cache=True, error_model="numpy")
def friction_series(fric, W, Z):
    """Friction torque (:func:`friction`) at every row of hub rates W and bristle states Z (K+1, N), N m."""
    out = np.empty_like(W)
    for k in range(W.shape[0]):
        for i in range(W.shape[1]):
            out[k, i] = friction(fric, i, W[k, i], Z[k, i])[0]
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _rhs(d, x, tau_m, dtau, lag, tau_dist, fric, tau, mws, dx):
    """dx/dt of [q; q'; W_act; W_diss; z; phi; phi'] (module docstring); tau_dist disturbance (N,), N m.

    The motor torque (N,) is tau_m + dtau * lag: tau_m the torque the amplifier is
    heading for, dtau its start-of-sample value minus tau_m, lag (N,) the lag's
    exp(-t / T) at this stage time (0 without a lag). fric: the hub friction
    and drive parameters (:data:`FRICTION_ROWS`, :func:`friction`); with bristle
    states in x their rates dz/dt go to dx[2n + 2:], then the rotors' phi', phi''.
    """
    n = mws.q.shape[0]
    N = tau_m.shape[0]
    zo = 2 * n + 2  # the bristle states, if any, then the rotors'
    extra = x.shape[0] - zo  # 0, N (bristles), 2N (rotors) or 3N (both)
    lugre = extra == N or extra == 3 * N
    comp = extra >= 2 * N
    po = zo + N if lugre else zo
    q, qd, qdd = mws.q, mws.qd, mws.qdd
    for r in range(n):
        q[r] = x[r]
        qd[r] = x[n + r]
    damp = d.damping
    p_act = 0.0
    p_diss = 0.0
    for i in range(N):
        w = qd[i]
        if lugre:
            f, dzi = friction(fric, i, w, x[zo + i])
            dx[zo + i] = dzi
        else:
            f = hub_friction(fric[0, i], fric[1, i], fric[2, i], w)
        tm = tau_m[i] + dtau[i] * lag[i]
        if comp and fric[10, i] > 0.0:  # rotor J_r phi'' = tm - k (phi - theta) - c (phi' - theta')
            rel = x[po + N + i] - w
            tj = fric[8, i] * (x[po + i] - x[i]) + fric[9, i] * rel  # what the spring puts on the hub
            dx[po + i] = x[po + N + i]
            dx[po + N + i] = (tm - tj) * fric[10, i]
            tau[i] = tj + tau_dist[i] - f
            p_act += tm * x[po + N + i] + tau_dist[i] * w
            p_diss += fric[9, i] * rel * rel
        else:  # a rigid drive: the motor torque acts on the hub
            if comp:
                dx[po + i] = 0.0
                dx[po + N + i] = 0.0
            tau[i] = tm + tau_dist[i] - f
            p_act += (tm + tau_dist[i]) * w
        p_diss += f * w
    accelerations(d, q, qd, tau, mws, qdd)
    for r in range(n):
        p_diss += damp[r] * qd[r] * qd[r]
        dx[r] = qd[r]
        dx[n + r] = qdd[r]
    dx[2 * n] = p_act
    dx[2 * n + 1] = p_diss


@njit(cache=True, error_model="numpy", inline="always")
def _phi1(x):
    """phi1(x) = (1 - exp(-x)) / x = -expm1(-x) / x for x >= 0 (1 at 0): no cancellation at small x."""
    return -math.expm1(-x) / x if x > 0.0 else 1.0


@njit(cache=True, error_model="numpy", inline="always")
def _relax(y, v, a, t):
    """y after t s of dy/dt = v - a y (a >= 0 held): y + (v - a y) t phi1(a t), exactly.

    y + v t at a = 0, the steady state v / a when a t is large (:func:`_phi1`).
    """
    return y + (v - a * y) * t * _phi1(a * t)


@njit(cache=True, error_model="numpy", inline="always")
def _ramp_rate(y, zba, zmax, a):
    """(f, -J) at z_ba <= y < z_max: dy/dt = f(y) = a (z_max - alpha y), -f'(y) = a (alpha + alpha' y).

    alpha and alpha' from one phase of :func:`elastoplastic_alpha`'s ramp (its formula holds on the
    closed ramp: alpha = alpha' = 0 at y = z_ba).
    """
    w = zmax - zba
    p = math.pi * (y - 0.5 * (zmax + zba)) / w
    al = 0.5 + 0.5 * math.sin(p)
    return a * (zmax - al * y), a * (al + 0.5 * math.pi / w * math.cos(p) * y)


#: The elasto-plastic bristle's ramp (z_ba < y < z_max) in one :func:`bristle` call: exponential
#: Euler slices, each moving y by at most about 1 / EP_SLICES of the ramp's width w = z_max - z_ba
#: and of at most EP_STEP over the local rate -f'(y), at most EP_MAX_SLICES of them, until y is
#: within EP_TOP w of z_max; the rest of the step in closed form (:func:`bristle`). Against a
#: stiff ODE solver (tests/test_elements.py, and a quadrature of dt = dy / f(y) for kb up to 0.999)
#: the step then errs by at most about 6.5e-4 w (2.2e-3 w with 8 slices, 2.6-2.9e-4 w with 32).
EP_SLICES = 16
EP_STEP = 0.25
EP_TOP = 1.0 / 16.0
EP_MAX_SLICES = 64


@njit(cache=True, error_model="numpy", inline="always")
def bristle(fc, fs, inv_vs, s0, kb, v, z0, t):
    """Bristle deflection (rad) after t s of dz/dt = v - alpha a(v) z from z0 (rad), hub rate v (rad/s) held.

    a(v) = sigma0 |v| / g(v) (1/s; :func:`lugre_friction` for g, alpha and the
    parameters). LuGre (kb < 0, alpha = 1): exactly z(t) = z_ss + (z0 - z_ss) exp(-a t)
    with z_ss = g(v) sgn(v) / sigma0 (:func:`_relax`), for any t >= 0.

    Elasto-plastic (0 <= kb < 1), in y = z sgn(v), which rises monotonically
    towards z_max = g(v) / sigma0 from below (dy/dt = |v| (1 - alpha y / z_max) > 0
    there, 0 at z_max) and falls to it exponentially from above (alpha = 1): while
    y <= z_ba (alpha = 0) exactly y0 + |v| t, up to the time z_ba is reached;
    from z_max on, the LuGre relaxation; between them dy/dt = f(y) = a (z_max - alpha y) in
    exponential Euler slices (:data:`EP_SLICES`, :func:`_ramp_rate`) until y is in the ramp's
    top sixteenth, u = z_max - y <= w / 16 (w = z_max - z_ba). There 1 - alpha = (pi u / w)^2 / 4
    to within (pi / 16)^2 / 12 = 0.3 % of itself, and (1 - alpha) y is taken as (1 - alpha) z_max
    (within about 1 % of the rate at u = w / 16), and the rest of the step is the exact solution
    of du/dt = -a u (1 + c u), c = pi^2 z_max / (4 w^2). (A second reading found at most 26
    slices needed for kb from 0 to 0.99999 and g / F_c from 1 to 100: the cap of
    :data:`EP_MAX_SLICES` is a guard, not a limit that is reached.)
    """
    r = v * inv_vs
    g = fc + (fs - fc) * math.exp(-r * r)
    a = s0 * abs(v) / g
    if not kb >= 0.0:  # LuGre (as lugre_friction reads kb, NaN included)
        return _relax(z0, v, a, t)
    if v == 0.0:
        return z0
    sg = 1.0 if v > 0.0 else -1.0
    av = abs(v)
    y = sg * z0
    zmax = g / s0
    zba = kb * fc / s0
    tr = t
    if y < zba:  # elastic: unloading, or loading below the breakaway displacement
        te = (zba - y) / av
        if te >= tr:
            return z0 + v * t
        y = zba
        tr -= te
    if y >= zmax:  # sliding (alpha = 1): the LuGre relaxation down to z_max
        return sg * _relax(y, av, a, tr)
    w = zmax - zba
    for _ in range(EP_MAX_SLICES):
        if tr <= 0.0 or zmax - y <= EP_TOP * w:
            break
        f, nj = _ramp_rate(y, zba, zmax, a)
        dt = min(tr, w / (EP_SLICES * f))
        if nj > 0.0:
            dt = min(dt, EP_STEP / nj)
        y = min(y + f * dt * _phi1(nj * dt), zmax)  # exponential Euler: f linearised at y, solved exactly
        tr -= dt
    if tr > 0.0:  # the ramp's top: 1 - alpha = (pi u / w)^2 / 4, du/dt = -a u (1 + c u), exactly
        u0 = zmax - y
        c = 0.25 * math.pi * math.pi * zmax / (w * w)
        e = math.exp(-a * tr)
        y = zmax - u0 * e / (1.0 + c * u0 * (1.0 - e))
    return sg * y


#: ``fric[3, i]`` of a LuGre hub whose bristle is integrated inside the RK4 state (the scheme before
#: the frozen-rate one, kept only as the reference the tests converge to; 1 is a LuGre hub).
LUGRE_IN_RK4 = 2.0


@njit(cache=True, error_model="numpy")
def advance(d, x, tau_m, dtau, lag, dist, h, substeps, fric, ws):
    """Integrate x (module docstring) over one sample by ``substeps`` RK4 steps of ``h`` s, in place.

    ``dist`` (2 substeps + 1, N) holds the disturbance torque on the half-step
    grid of the sample, ``lag`` (2 substeps + 1, N) the current amplifier's
    exp(-t / T) there: the motor torque is tau_m + dtau * lag (N m, see
    :func:`_rhs`; dtau = 0 holds tau_m). With LuGre hubs (bristle states in x)
    the step is :func:`_advance_bristles`. Returns the number of right-hand-side
    evaluations.
    """
    m = x.shape[0]
    N = tau_m.shape[0]
    extra = m - 2 * ws.model.q.shape[0] - 2
    if extra == N or extra == 3 * N:
        return _advance_bristles(d, x, tau_m, dtau, lag, dist, h, substeps, fric, ws)
    kk, xt = ws.k, ws.xt
    tau, mws = ws.tau, ws.model  # unpacked once: tuple fields inside hot loops are slow
    hh = 0.5 * h
    h6 = h * (1.0 / 6.0)  # no division in the loop (numba guards each one)
    for s in range(substeps):
        # one call site of the inlined right-hand side for the four stages, and the
        # stage input built branch-free with 2-D indexing: written as four call sites,
        # or with a row view of k, the compiled loop runs ~2x slower (measured)
        for stage in range(4):
            j = stage - 1 if stage > 0 else 0
            cc = (h if stage == 3 else hh) if stage > 0 else 0.0
            for r in range(m):
                xt[r] = x[r] + cc * kk[j, r]
            g = 2 * s + (stage + 1) // 2
            _rhs(d, xt, tau_m, dtau, lag[g], dist[g], fric, tau, mws, kk[stage])
        for r in range(m):
            x[r] += h6 * (kk[0, r] + 2.0 * kk[1, r] + 2.0 * kk[2, r] + kk[3, r])
    return 4 * substeps


@njit(cache=True, error_model="numpy")
def _advance_bristles(d, x, tau_m, dtau, lag, dist, h, substeps, fric, ws):
    """:func:`advance` with bristle states (LuGre, elasto-plastic): RK4 on the rest of x, z frozen-rate.

    The bristle rate a(v) = sigma0 |v| / g(v) is stiff (sigma0 = 1e4 N m/rad,
    g ~ 0.4 N m: 2.5e4 1/s at 1 rad/s), so z does not take RK4 stages. Over
    one RK4 step of h from (theta0, z0), every z the step needs -- a stage's at
    its time offset c (0, h/2, h/2, h) and the step's end at c = h -- is the
    exact solution (:func:`bristle`) of dz/dt = v - a(v) z from z0 with the
    hub rate frozen at the mean rate over [0, c] that the stage's hub angle
    implies, v = (theta_c - theta0) / c (the previous stage's hub rate; at the
    end, delta theta / h, the RK4-weighted stage rates (k1 + 2 k2 + 2 k3 + k4) / 6).
    Each stage's friction torque (:func:`lugre_friction`) is then that z with
    the stage's own hub rate, so the hub, the recorded joint torque and the
    energy accumulators see one consistent law.

    Why this form, and its order: (1) with a constant hub rate it is exact, at
    any a h (on the elasto-plastic law's ramp, second order in its own slices:
    :func:`bristle`); (2) while the bristle is stiff (a h >> 1, sliding) z is its steady
    state z_ss(v) = g(v) sgn(v) / sigma0 at the step's mean rate: an error of
    order h |dz_ss/dv| |dv/dt|, which does not accumulate (z forgets its start at
    the rate a) and is small because dz_ss/dv = g'(v) / sigma0; (3) in presliding
    (a c << 1) z - theta is constant to O(a c), and at a = 0 the scheme is
    exactly RK4 on z (z_c - z0 = theta_c - theta0 at every stage), so the hub on
    its bristle spring (sqrt(sigma0 / J), which :func:`flexarm.simulate.default_substeps`
    still counts) keeps RK4's fourth order; (4) between the two (a h ~ 1) freezing a
    rate that moves by O(h) over the step costs O(h^3) per step with weights
    that do not cancel: second order overall. Measured on the identified rig's
    replays (tests/test_elements.py, against z in RK4 at 200 substeps): errors
    fall 4-6x per halving of h, and at 1 substep stayed below 7e-6 rad RMS in the
    hub angles on an earlier fit; where a hub sticks the step decides where, so the
    default now takes the presliding oscillation at h w <= 1/2 (2 substeps there;
    :data:`flexarm.simulate.PRESLIDING_STEP`). Taking each stage's own hub rate for its z
    instead breaks (3) (the stage's z and angle then disagree by O(h^2)): 5-11x
    larger errors on the same replays, so not that.

    Energy: W_diss (x[2n + 1]) is still RK4's quadrature of F v over the
    stages, with F the stage's friction, so the balance W_act - W_diss = the
    change of the arm's energy holds to RK4's accuracy as before, and W_diss
    includes the bristles' stored sigma0 z^2 / 2 (which they can give back)
    evaluated with the frozen-rate z; W_diss minus that, the energy dissipated,
    is not monotone by construction but does not decrease on the tests'
    stick-slip run at the default step, and the balance's error falls as h^4.
    Each z relaxes towards z_ss, so |z| <= max(|z0|, F_s / sigma0): the bristles
    never hold more than F_s. Joints with ``fric[3, i]`` = :data:`LUGRE_IN_RK4`
    take z through the RK4 stages as before (tests only).
    """
    m = x.shape[0]
    N = tau_m.shape[0]
    zo = 2 * ws.model.q.shape[0] + 2
    kk, xt = ws.k, ws.xt
    tau, mws = ws.tau, ws.model
    hh = 0.5 * h
    h6 = h * (1.0 / 6.0)
    for s in range(substeps):
        for stage in range(4):
            j = stage - 1 if stage > 0 else 0
            cc = (h if stage == 3 else hh) if stage > 0 else 0.0
            for r in range(m):
                xt[r] = x[r] + cc * kk[j, r]
            if stage > 0:
                for i in range(N):
                    if fric[3, i] == 1.0:  # the mean rate over [0, cc] is the previous stage's hub rate
                        xt[zo + i] = bristle(
                            fric[1, i], fric[4, i], fric[5, i], fric[6, i], fric[11, i], kk[j, i], x[zo + i],
                            cc,
                        )  # fmt: skip
            g = 2 * s + (stage + 1) // 2
            _rhs(d, xt, tau_m, dtau, lag[g], dist[g], fric, tau, mws, kk[stage])
        for i in range(N):
            if fric[3, i] == 1.0:  # delta theta / h of the RK4 update below
                v = (kk[0, i] + 2.0 * kk[1, i] + 2.0 * kk[2, i] + kk[3, i]) * (1.0 / 6.0)
                kk[0, zo + i] = bristle(
                    fric[1, i], fric[4, i], fric[5, i], fric[6, i], fric[11, i], v, x[zo + i], h
                )
        for r in range(m):
            x[r] += h6 * (kk[0, r] + 2.0 * kk[1, r] + 2.0 * kk[2, r] + kk[3, r])
        for i in range(N):
            if fric[3, i] == 1.0:
                x[zo + i] = kk[0, zo + i]
    return 4 * substeps


@njit(cache=True, error_model="numpy")
def measure(
    x, n, N, gauge_rows, enc_res, noise_k, gb, ga, live, vb, va, rb, ra, rlow, goff, gbias, zf, k, y, ix
):
    """Sensors at sample k: theta_i, alpha_i, theta_i', alpha_i' written to y at ix[0..3, i].

    Encoders quantise theta to ``enc_res`` (0 = exact); the gauges report
    gauge_rows . q through their low-pass (b = gb[i], a = ga[i], state zf[2N + i])
    plus ``noise_k``, or exactly 0 before sample ``live[i]`` (the filter runs
    on); hub rates come from the filtered differentiator (b = vb, a = va,
    state zf[2i]), gauge rates from (b = rb[i], a = ra[i], state zf[2i + 1])
    on the channel as read, or where ``rlow[i]`` on the channel before its
    low-pass (the low-pass's derivative, without the noise; 0 before ``live[i]``).
    A gauge's filters get the channel less ``goff[i]``; where ``gbias[i]``
    the noise is added to that input (an ADC's, before the software), before
    ``live[i]`` the filters get 0 while zf[3N + i, 0] sums the channel, and
    from then on the channel less its mean over those samples, and the readings
    are the filters' (no zeroing). All filters are transposed direct form II
    (zf is (4N, 2): the filters' states, then the bias sums), started at rest
    on the first sample (k = 0).
    """
    first = k == 0
    for i in range(N):
        th = x[i]
        if enc_res[i] > 0.0:
            th = enc_res[i] * math.floor(th / enc_res[i] + 0.5)
        g = -goff[i]
        for r in range(n):
            g += gauge_rows[i, r] * x[r]
        if gbias[i]:  # the software's bias removal at the filters' input, the ADC's noise before it
            g += noise_k[i]
            acc = zf[3 * N + i]
            if first:
                acc[0] = 0.0
            if k < live[i]:
                acc[0] += g
                g = 0.0
            elif live[i] > 0:
                g -= acc[0] / live[i]
        z = zf[2 * N + i]
        if first:  # at rest: the output equals the input (unit DC gain)
            z[0] = (gb[i, 1] + gb[i, 2] - ga[i, 1] - ga[i, 2]) * g
            z[1] = (gb[i, 2] - ga[i, 2]) * g
        al = gb[i, 0] * g + z[0]
        z[0] = gb[i, 1] * g - ga[i, 1] * al + z[1]
        z[1] = gb[i, 2] * g - ga[i, 2] * al
        dead = k < live[i] and not gbias[i]  # not live yet (Sensors.gauge_zero_until_s): reads 0
        if not gbias[i]:
            al += noise_k[i]
            if dead:
                al = 0.0
        for ch in range(2):
            if ch == 0:
                u, fb, fa = th, vb, va
            else:
                u, fb, fa = (g if rlow[i] else al), rb[i], ra[i]
            z = zf[2 * i + ch]
            if first:  # at rest: output 0 (sum(fb) = 0, a differentiator)
                z[0] = (fb[1] + fb[2]) * u
                z[1] = fb[2] * u
            v = fb[0] * u + z[0]
            z[0] = fb[1] * u - fa[1] * v + z[1]
            z[1] = fb[2] * u - fa[2] * v
            if ch == 1 and rlow[i] and dead:  # its rate from the low-pass reads 0 too
                v = 0.0
            y[ix[ch + 2, i]] = v
        y[ix[0, i]] = th
        y[ix[1, i]] = al


@njit(cache=True, error_model="numpy")
def amplifier(k, U, igain, idelay, ilim, lag_end, ktg, i_now, tau_m, dtau, I_app, TAU):
    """The current amplifiers at sample k: what the motors get over [t_k, t_{k+1}).

    The amplifier of joint i takes the command of ``idelay[i]`` samples ago
    (0 A before the first), scales it by its gain ``igain[i]`` and saturates it
    at ``ilim[i]``: the target i*_k (A). Without a lag (``lag_end[i]`` = 0) the
    applied current is i*_k, held over the sample. With a first-order lag of
    time constant T, di/dt = (i* - i) / T, it is exactly
    i(t_k + t) = i*_k + (i(t_k) - i*_k) exp(-t / T) within the sample
    (``lag_end`` = exp(-Ts / T) gives i(t_{k+1})). Writes ``I_app[k]`` and
    ``TAU[k]`` (the applied current and Ktg times it at t_k), ``tau_m`` and
    ``dtau`` (the motor torque of :func:`advance`, N m) and advances ``i_now``
    (the applied current, A) to t_{k+1}.
    """
    for i in range(tau_m.shape[0]):
        kd = k - idelay[i]
        u = U[kd, i] if kd >= 0 else 0.0
        tgt = min(max(igain[i] * u, -ilim[i]), ilim[i])
        e = lag_end[i]
        cur = i_now[i] if e > 0.0 else tgt
        I_app[k, i] = cur
        tau_m[i] = ktg[i] * tgt
        dtau[i] = ktg[i] * cur - tau_m[i]
        TAU[k, i] = ktg[i] * cur
        i_now[i] = tgt + (cur - tgt) * e


@njit(cache=True, error_model="numpy")
def diverged(x, n, N, limits):
    """True if the state is not finite or beyond ``limits`` (q bounds, (n,))."""
    for r in range(x.shape[0]):
        if not np.isfinite(x[r]):
            return True
    for r in range(n):
        if abs(x[r]) > limits[r]:
            return True
    return False


@njit(cache=True, error_model="numpy")
def run_loop(d, inp, Ac, Bc, Cc, Dc, xc0, observe, obs_step, par, st0, ctrl_ktg, ctrl_lim, ws, out, E):
    """The whole closed loop under a discrete LTI controller, with or without a compiled observer.

    Sample k at t_k = k Ts: measure y_k, u_k = Cc xc + Dc [y_k; r_k],
    xc <- Ac xc + Bc [y_k; r_k]. With an observer (``observe``; its compiled
    step ``obs_step`` of signature :data:`OBSERVER_STEP`, parameters ``par``
    and initial state ``st0``), the composite law of the paper's eq. 22: the
    observer steps on the hub angles, their filtered rates and the torque the
    controller applied over the previous sample (its own saturated command
    times its own Ktg, ``ctrl_ktg`` and ``ctrl_lim``: what it believes of the
    drives), and u_k -= d_hat_k / Ktg; ``E`` (K+1, 2N) records d_hat and the
    observer's auxiliary signal. Without (``observe`` False, ``obs_step`` =
    :func:`no_observer`), ``E`` is unused. The current amplifier (:func:`amplifier`)
    turns u_{k - idelay} into the applied current over [t_k, t_{k+1}).

    Returns (status, sample index reached, rhs evaluations).
    """
    # tuple fields unpacked once: read inside the loop they cost a re-extraction each time
    x0, n_samples, substeps, Ts, ktg, ilim, fric = (
        inp.x0,
        inp.n_samples,
        inp.substeps,
        inp.Ts,
        inp.ktg,
        inp.ilim,
        inp.fric,
    )
    gauge_rows, enc_res, noise, vb, va = inp.gauge_rows, inp.enc_res, inp.noise, inp.vb, inp.va
    gb, ga, live = inp.gb, inp.ga, inp.gauge_live
    rb, ra, rlow, goff, gbias = inp.rb, inp.ra, inp.rlow, inp.goff, inp.gbias
    ref, dist, limits, ix = inp.ref, inp.dist, inp.limits, inp.ix
    igain, idelay, ilag = inp.igain, inp.idelay, inp.ilag
    X, Z, R, Y, U, I_app, TAU, W = out.X, out.Z, out.R, out.Y, out.U, out.I_app, out.TAU, out.W
    N = ktg.shape[0]
    n = (x0.shape[0]) // 2
    ny = Y.shape[1]
    x = ws.x
    x[: 2 * n] = x0
    x[2 * n :] = 0.0  # accumulators, bristles and rotors start at 0 ...
    extra = x.shape[0] - 2 * n - 2
    nz = N if (extra == N or extra == 3 * N) else 0
    nr = N if extra >= 2 * N else 0
    po = 2 * n + 2 + nz
    for i in range(nr):  # ... the rotors at the hubs' angles and rates
        x[po + i] = x0[i]
        x[po + N + i] = x0[n + i]
    xc = xc0.copy()
    xcn = np.zeros_like(xc)
    yr = np.zeros(ny + N)
    st = st0.copy()
    th = np.zeros(N)
    thd = np.zeros(N)
    tau_c = np.zeros(N)  # the torque the controller believes it applied (N m)
    dh = np.zeros(N)
    aux = np.zeros(N)
    tau_m = np.zeros(N)
    dtau = np.zeros(N)
    i_now = np.zeros(N)  # the applied current at t_k (the lag's state), A
    end = ilag.shape[0] - 1
    nfev = 0
    h = Ts / substeps
    for k in range(n_samples + 1):
        measure(
            x,
            n,
            N,
            gauge_rows,
            enc_res,
            noise[k],
            gb,
            ga,
            live,
            vb,
            va,
            rb,
            ra,
            rlow,
            goff,
            gbias,
            ws.zf,
            k,
            yr[:ny],
            ix,
        )
        for i in range(N):
            yr[ny + i] = ref[k, i]
        if observe:
            for i in range(N):
                th[i] = yr[ix[0, i]]
                thd[i] = yr[ix[2, i]]
            obs_step(par, st, th, thd, tau_c, dh, aux)
        for i in range(N):
            s = 0.0
            for j in range(xc.shape[0]):
                s += Cc[i, j] * xc[j]
            for j in range(ny + N):
                s += Dc[i, j] * yr[j]
            if observe:
                s -= dh[i] / ctrl_ktg[i]
                tau_c[i] = ctrl_ktg[i] * min(max(s, -ctrl_lim[i]), ctrl_lim[i])
                E[k, i] = dh[i]
                E[k, N + i] = aux[i]
            U[k, i] = s
        for j in range(xc.shape[0]):
            s = 0.0
            for l in range(xc.shape[0]):
                s += Ac[j, l] * xc[l]
            for l in range(ny + N):
                s += Bc[j, l] * yr[l]
            xcn[j] = s
        xc[:] = xcn
        amplifier(k, U, igain, idelay, ilim, ilag[end], ktg, i_now, tau_m, dtau, I_app, TAU)
        X[k] = x[: 2 * n]
        for i in range(nz):
            Z[k, i] = x[2 * n + 2 + i]
        for i in range(2 * nr):
            R[k, i] = x[po + i]
        Y[k] = yr[:ny]
        W[k, 0] = x[2 * n]
        W[k, 1] = x[2 * n + 1]
        if k == n_samples:
            break
        nfev += advance(d, x, tau_m, dtau, ilag, dist[k], h, substeps, fric, ws)
        if diverged(x, n, N, limits):
            return DIVERGED, k + 1, nfev
    return OK, n_samples, nfev
