"""The compiled batch runner: ``LANES`` trajectories side by side, summaries on the fly.

``run_lanes`` integrates a contiguous range of one group's trajectories (one equation set, one
number of sleighs); each lane has its own adaptive step, status and accumulators, and a lane
whose trajectory ends takes the next one. The Python API around it is :mod:`.ensemble`.
"""

from __future__ import annotations

import math
from types import FunctionType

import numpy as np
from numba import njit

from .model import (
    LANES,
    N_SLEIGH_Q,
    N_WINDOW_Q,
    invariants,
    make_rhs_lanes,
    n_state,
    n_total,
    n_work_lanes,
    rhs,
    rhs_lanes,
)
from .stepper import (
    ERR_FLOOR,
    landing,
    make_lane_stepper,
    make_stepper,
    next_err_prev,
    pi_control,
    step_underflow,
    trial_error,
)

_STEPPER = make_stepper(rhs)
rk_step = _STEPPER.rk_step
initial_step = _STEPPER.initial_step
dense_eval = _STEPPER.dense_eval
rk_step_lanes = make_lane_stepper(rhs_lanes, LANES)

# per-sleigh summary fields, then global ones (the order of the compiled summary array)
SLEIGH_FIELDS = ("ubar", "omegabar", "thetabar", "u2bar", "omega2bar", "umin", "umax")
GLOBAL_FIELDS = ("platform_amplitude", "res_momentum", "res_power", "res_constraint",
                 "res_momentum_abs", "res_power_abs", "n_steps", "n_rejected", "n_fev",
                 "t_reached")
N_SF = len(SLEIGH_FIELDS)
N_GF = len(GLOBAL_FIELDS)


@njit(cache=True)
def _quintic(y0, v0, a0, y1, v1, a1, h, x):
    """Quintic Hermite interpolant (value, slope, curvature at both ends) and its first two
    derivatives with respect to the step fraction ``x``."""
    x2 = x * x
    x3 = x2 * x
    x4 = x3 * x
    x5 = x4 * x
    hv0 = h * v0
    hv1 = h * v1
    ha0 = h * h * a0
    ha1 = h * h * a1
    p = ((1 - 10 * x3 + 15 * x4 - 6 * x5) * y0 + (x - 6 * x3 + 8 * x4 - 3 * x5) * hv0
         + 0.5 * (x2 - 3 * x3 + 3 * x4 - x5) * ha0 + (10 * x3 - 15 * x4 + 6 * x5) * y1
         + (-4 * x3 + 7 * x4 - 3 * x5) * hv1 + 0.5 * (x3 - 2 * x4 + x5) * ha1)
    dp = ((-30 * x2 + 60 * x3 - 30 * x4) * (y0 - y1) + (1 - 18 * x2 + 32 * x3 - 15 * x4) * hv0
          + 0.5 * (2 * x - 9 * x2 + 12 * x3 - 5 * x4) * ha0
          + (-12 * x2 + 28 * x3 - 15 * x4) * hv1 + 0.5 * (3 * x2 - 8 * x3 + 5 * x4) * ha1)
    ddp = ((-60 * x + 180 * x2 - 120 * x3) * (y0 - y1) + (-36 * x + 96 * x2 - 60 * x3) * hv0
           + 0.5 * (2 - 18 * x + 36 * x2 - 20 * x3) * ha0
           + (-24 * x + 84 * x2 - 60 * x3) * hv1 + 0.5 * (6 * x - 24 * x2 + 20 * x3) * ha1)
    return p, dp, ddp


@njit(cache=True)
def _max_r2_quintic(X0, VX0, AX0, X1, VX1, AX1, Y0, VY0, AY0, Y1, VY1, AY1, h):
    """max over the step of X^2 + Y^2: best of 9 points, then Newton on d/dx = 0."""
    best = -1.0
    xb = 0.0
    for k in range(9):
        x = 0.125 * k
        X = _quintic(X0, VX0, AX0, X1, VX1, AX1, h, x)[0]
        Y = _quintic(Y0, VY0, AY0, Y1, VY1, AY1, h, x)[0]
        r2 = X * X + Y * Y
        if r2 > best:
            best = r2
            xb = x
    x = xb
    for _ in range(4):
        X, dX, ddX = _quintic(X0, VX0, AX0, X1, VX1, AX1, h, x)
        Y, dY, ddY = _quintic(Y0, VY0, AY0, Y1, VY1, AY1, h, x)
        g = X * dX + Y * dY
        dg = dX * dX + X * ddX + dY * dY + Y * ddY
        if dg >= 0.0:  # not a maximum nearby
            break
        x = min(1.0, max(0.0, x - g / dg))
    X = _quintic(X0, VX0, AX0, X1, VX1, AX1, h, x)[0]
    Y = _quintic(Y0, VY0, AY0, Y1, VY1, AY1, h, x)[0]
    return max(best, X * X + Y * Y)


@njit(cache=True)
def _r2_bound(X0, VX0, AX0, X1, VX1, AX1, Y0, VY0, AY0, Y1, VY1, AY1, h):
    """An upper bound of X^2 + Y^2 over the step for the quintic Hermite interpolants.

    ``X(x) = X0 + (X1 - X0) H3(x) + h VX0 H1(x) + h VX1 H4(x) + h^2 (AX0 H2(x) + AX1 H5(x))``
    with ``0 <= H3 <= 1``, ``|H1|, |H4| <= 16/81`` and ``|H2|, |H5| <= 0.01728`` on [0, 1]
    (the ``0.5`` of the curvature terms included), so ``|X| <= max(|X0|, |X1|) + ...``. The
    constants are rounded up and the result is inflated by 1e-12 to cover rounding.
    """
    bx = (max(abs(X0), abs(X1)) + 0.19754 * h * (abs(VX0) + abs(VX1))
          + 0.017281 * h * h * (abs(AX0) + abs(AX1)))
    by = (max(abs(Y0), abs(Y1)) + 0.19754 * h * (abs(VY0) + abs(VY1))
          + 0.017281 * h * h * (abs(AY0) + abs(AY1)))
    return (bx * bx + by * by) * (1.0 + 1e-12)


@njit(cache=True)
def _cubic_extrema(y0, v0, y1, v1, h):
    """(min, max) over the step of the cubic Hermite interpolant: ends and stationary points."""
    a = y0
    b = h * v0
    c = -3.0 * y0 - 2.0 * h * v0 + 3.0 * y1 - h * v1
    d = 2.0 * y0 + h * v0 - 2.0 * y1 + h * v1
    lo = min(y0, y1)
    hi = max(y0, y1)
    # p'(x) = b + 2 c x + 3 d x^2
    qa = 3.0 * d
    qb = 2.0 * c
    if abs(qa) < 1e-300:
        if qb != 0.0:
            x = -b / qb
            if 0.0 < x < 1.0:
                v = a + x * (b + x * (c + x * d))
                lo = min(lo, v)
                hi = max(hi, v)
        return lo, hi
    disc = qb * qb - 4.0 * qa * b
    if disc >= 0.0:
        sq = math.sqrt(disc)
        for x in ((-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa)):
            if 0.0 < x < 1.0:
                v = a + x * (b + x * (c + x * d))
                lo = min(lo, v)
                hi = max(hi, v)
    return lo, hi


@njit(cache=True)
def _load_lane(l, k, Pm, Y0, n, t_avg, err_order, rtol, atol, sample_t, traj, summ, P, Y, Kl,
               yc, fc, ytmp1, f1, work1, sl, il):
    """Start trajectory ``k`` in lane ``l``: state, first derivative (``K[0]``), starting
    step, invariants at t = 0, the samples at t = 0 and the lane's accumulators."""
    ny = n_total(n)
    ns = n_state(n)
    for j in range(P.shape[0]):
        P[j, l] = Pm[k, j]
    for j in range(ny):
        yc[j] = Y0[k, j]
        Y[j, l] = yc[j]
    p = Pm[k]
    rhs(0.0, yc, p, n, fc, work1)
    for j in range(ny):
        Kl[0, j, l] = fc[j]
    P0x, P0y, E0, sc0 = invariants(yc, p, n, work1)  # work1: trig of y0
    h = initial_step(0.0, yc, fc, p, n, ns, err_order, rtol, atol, ytmp1, f1, work1)
    in_window = t_avg[k] <= 0.0
    isamp = 0
    while isamp < sample_t.shape[0] and sample_t[isamp] <= 0.0:
        for j in range(ns):
            traj[k, isamp, j] = yc[j]
        isamp += 1
    for i in range(n):
        summ[k, i * N_SF + 5] = np.inf
        summ[k, i * N_SF + 6] = -np.inf
    amp2 = 0.0
    if in_window:
        amp2 = yc[0] * yc[0] + yc[1] * yc[1]
        for i in range(n):
            summ[k, i * N_SF + 5] = yc[4 + 5 * i]
            summ[k, i * N_SF + 6] = yc[4 + 5 * i]
    # float slots: t, h, err_prev, res_mom2, res_pow, res_con, pscale, emax, flux, amp2,
    #              P0x, P0y, E0, t_avg
    sl[0, l] = 0.0
    sl[1, l] = h
    sl[2, l] = ERR_FLOOR
    sl[3, l] = 0.0
    sl[4, l] = 0.0
    sl[5, l] = 0.0
    sl[6, l] = sc0
    sl[7, l] = abs(E0)
    sl[8, l] = 0.0
    sl[9, l] = amp2
    sl[10, l] = P0x
    sl[11, l] = P0y
    sl[12, l] = E0
    sl[13, l] = t_avg[k]
    # int slots: trajectory, status, rejected, in_window, isamp, n_steps, n_rejected, n_fev
    il[0, l] = k
    il[1, l] = 0 if h > 0.0 else 1  # NaN step: the initial state or derivative not finite
    il[2, l] = 0
    il[3, l] = 1 if in_window else 0
    il[4, l] = isamp
    il[5, l] = 0
    il[6, l] = 0
    il[7, l] = 2


@njit(cache=True)
def _finish_lane(l, n, Y, sl, il, summ, final, status):
    """Write the summary, final state and status of the trajectory in lane ``l``."""
    k = il[0, l]
    qs = n_state(n)
    t = sl[0, l]
    t_avg = sl[13, l]
    in_window = il[3, l] == 1
    tw = t - t_avg if t_avg > 0.0 else t
    if tw <= 0.0:
        tw = np.nan
    for i in range(n):
        q = qs + N_SLEIGH_Q * i
        for f in range(N_WINDOW_Q):
            summ[k, i * N_SF + f] = Y[q + f, l] / tw if in_window else np.nan
    g = N_SF * n
    res_mom = math.sqrt(sl[3, l])
    pscale = sl[6, l]
    summ[k, g] = math.sqrt(sl[9, l]) if in_window else np.nan
    summ[k, g + 1] = res_mom / pscale if pscale > 0 else res_mom
    escale = sl[7, l] + sl[8, l]  # relative to the energy present plus the energy exchanged
    summ[k, g + 2] = sl[4, l] / escale if escale > 0 else sl[4, l]
    summ[k, g + 3] = sl[5, l]
    summ[k, g + 4] = res_mom
    summ[k, g + 5] = sl[4, l]
    summ[k, g + 6] = il[5, l]
    summ[k, g + 7] = il[6, l]
    summ[k, g + 8] = il[7, l]
    summ[k, g + 9] = t
    for j in range(qs):
        final[k, j] = Y[j, l]
    status[k] = il[1, l]


# what _run_lanes runs with: make_runner compiles copies with their own values of these
_L = LANES
_STEP = rk_step_lanes


def _run_lanes(Pm, Y0, n, lo, hi, t_end, t_avg, rtol, atol, max_steps, tab, sample_t, traj,
               summ, final, status):
    """Integrate trajectories ``lo..hi-1`` (one equation set, ``n`` sleighs), ``LANES`` at a
    time: every lane has its own adaptive step, status and accumulators; a lane whose
    trajectory ends takes the next one. Averages are over ``[t_avg, t_end]``.

    Writes sampled dynamical states into ``traj`` (rows = ``sample_t``), the summary fields
    into ``summ``, the final dynamical state into ``final`` and the status code into
    ``status``; every row depends on its own trajectory only.
    """
    ny = n_total(n)
    ns = n_state(n)
    qs = ns
    s = tab.B.shape[0]
    err_order = tab.error_order
    n_ext = tab.A_ext.shape[0]
    npar = Pm.shape[1]
    L = _L
    P = np.zeros((npar, L))
    Y = np.zeros((ny, L))
    Yn = np.zeros((ny, L))
    Yt = np.zeros((ny, L))
    K = np.zeros((s + 1, ny, L))
    work = np.zeros((n_work_lanes(n), L))
    tt = np.zeros(L)
    err = np.zeros(L)
    hh = np.zeros(L)
    tl = np.zeros(L)
    land = np.zeros(L, dtype=np.bool_)
    active = np.zeros(L, dtype=np.bool_)
    sl = np.zeros((14, L))
    il = np.zeros((8, L), dtype=np.int64)
    # one-lane scratch for starts, invariants and the dense output
    yc = np.empty(ny)
    fc = np.empty(ny)
    ytmp1 = np.empty(ny)
    f1 = np.empty(ny)
    work1 = np.empty(n_work_lanes(n))
    y1 = np.empty(ny)
    yn1 = np.empty(ny)
    K1 = np.empty((s + 1, ny))
    yout = np.empty(ny)
    Kx = np.empty((max(n_ext, 1), ny))
    qg = qs + N_SLEIGH_Q * n
    nsamp = sample_t.shape[0]
    nxt = lo
    for l in range(L):
        if nxt < hi:
            _load_lane(l, nxt, Pm, Y0, n, t_avg, err_order, rtol, atol, sample_t, traj, summ,
                       P, Y, K, yc, fc, ytmp1, f1, work1, sl, il)
            nxt += 1
            active[l] = True  # a start that failed is finished at once, below
        else:
            for j in range(npar):
                P[j, l] = P[j, 0]
    while True:
        # lanes that are done hand over their row and take the next trajectory
        any_active = False
        for l in range(L):
            while active[l] and (il[1, l] != 0 or not (sl[0, l] < t_end)):
                _finish_lane(l, n, Y, sl, il, summ, final, status)
                if nxt < hi:
                    _load_lane(l, nxt, Pm, Y0, n, t_avg, err_order, rtol, atol, sample_t,
                               traj, summ, P, Y, K, yc, fc, ytmp1, f1, work1, sl, il)
                    nxt += 1
                else:
                    active[l] = False
                    for j in range(ny):  # an idle lane steps a harmless state with h = 0
                        Y[j, l] = 0.0
                        K[0, j, l] = 0.0
            any_active = any_active or active[l]
        if not any_active:
            break
        for l in range(L):
            tl[l] = sl[0, l]
            if not active[l]:
                hh[l] = 0.0
                land[l] = False
                continue
            t = sl[0, l]
            target = t_end if il[3, l] == 1 else sl[13, l]
            h = sl[1, l]
            hh[l], land[l] = landing(t, h, target)
        # the field reads only the dynamical states, so stages skip the quadratures
        _STEP(tl, Y, hh, P, n, tab, K, Yt, Yn, work, ns, rtol, atol, ns, tt, err)
        for l in range(L):
            if not active[l]:
                continue
            il[7, l] += s
            e = err[l]
            t = sl[0, l]
            h = hh[l]
            last_trial_nonfinite = not (e == e) or e == np.inf  # NaN or inf in the trial step
            e = trial_error(e)
            accept, hnew = pi_control(e, sl[2, l], h, il[2, l] == 1, err_order)
            if not accept:
                il[6, l] += 1
                il[2, l] = 1
                sl[1, l] = hnew
                if step_underflow(hnew, t):
                    il[1, l] = 1 if last_trial_nonfinite else 2
                continue
            ok = True
            for j in range(ny):
                if not math.isfinite(Yn[j, l]):
                    ok = False
            if not ok:
                il[1, l] = 1
                continue
            k = il[0, l]
            tnew = (sl[13, l] if il[3, l] == 0 else t_end) if land[l] else t + h
            p = Pm[k]
            for j in range(ny):
                y1[j] = Y[j, l]
                yn1[j] = Yn[j, l]
            for i in range(2 * n):
                work1[i] = work[i, l]  # trig of the new point, from the FSAL evaluation
            # invariants at the new point: momentum balance, power balance, constraint
            Px, Py, En, sc = invariants(yn1, p, n, work1)
            dpx = Px - sl[10, l] + 2.0 * p[3] * yn1[qg]  # p[3]: this trajectory's K
            dpy = Py - sl[11, l] + 2.0 * p[3] * yn1[qg + 1]
            sl[3, l] = max(sl[3, l], dpx * dpx + dpy * dpy)  # squared: one sqrt at the end
            sl[6, l] = max(sl[6, l], sc)
            sl[4, l] = max(sl[4, l], abs(En - sl[12, l] - yn1[qg + 2]))
            sl[7, l] = max(sl[7, l], abs(En))
            sl[8, l] += abs(yn1[qg + 2] - y1[qg + 2])
            for i in range(n):
                sl[5, l] = max(sl[5, l], abs(yn1[qs + N_SLEIGH_Q * i + 5]))
            # samples from the method's dense output (never changes the step sequence)
            isamp = il[4, l]
            if isamp < nsamp and sample_t[isamp] <= tnew:
                for r in range(s + 1):
                    for j in range(ny):
                        K1[r, j] = K[r, j, l]
                have_ext = False
                while isamp < nsamp and sample_t[isamp] <= tnew:
                    x = (sample_t[isamp] - t) / h
                    have_ext = dense_eval(tab, t, h, y1, yn1, K1, x, p,
                                          n, yout, ytmp1, work1, Kx, have_ext)
                    for j in range(ns):
                        traj[k, isamp, j] = yout[j]
                    isamp += 1
                if have_ext:
                    il[7, l] += n_ext
                il[4, l] = isamp
            if il[3, l] == 1:
                # max |R| in the step from the quintic Hermite interpolant of (X, Y) (position,
                # velocity and acceleration at both ends: K[0] and K[s] hold the derivatives)
                # only where the interpolant can exceed the maximum so far (a strict bound: the
                # search below would return nothing larger, so skipping it changes no bit)
                if _r2_bound(y1[0], y1[2], K[0, 2, l], yn1[0], yn1[2], K[s, 2, l], y1[1],
                             y1[3], K[0, 3, l], yn1[1], yn1[3], K[s, 3, l], h) > sl[9, l]:
                    sl[9, l] = max(sl[9, l], _max_r2_quintic(
                        y1[0], y1[2], K[0, 2, l], yn1[0], yn1[2], K[s, 2, l],
                        y1[1], y1[3], K[0, 3, l], yn1[1], yn1[3], K[s, 3, l], h))
                for i in range(n):
                    kk = 4 + 5 * i
                    lo_, hi_ = _cubic_extrema(y1[kk], K[0, kk, l], yn1[kk], K[s, kk, l], h)
                    summ[k, i * N_SF + 5] = min(summ[k, i * N_SF + 5], lo_)
                    summ[k, i * N_SF + 6] = max(summ[k, i * N_SF + 6], hi_)
            for j in range(ny):
                Y[j, l] = yn1[j]
                K[0, j, l] = K[s, j, l]
            sl[0, l] = tnew
            il[5, l] += 1
            sl[2, l] = next_err_prev(e)
            il[2, l] = 0
            sl[1, l] = hnew
            if land[l] and il[3, l] == 0:
                il[3, l] = 1
                for i in range(n):
                    for f in range(N_WINDOW_Q):
                        Y[qs + N_SLEIGH_Q * i + f, l] = 0.0
                    summ[k, i * N_SF + 5] = Y[4 + 5 * i, l]
                    summ[k, i * N_SF + 6] = Y[4 + 5 * i, l]
                sl[9, l] = Y[0, l] * Y[0, l] + Y[1, l] * Y[1, l]
            if il[5, l] >= max_steps and sl[0, l] < t_end:
                il[1, l] = 3


def make_runner(lanes: int):
    """``_run_lanes`` compiled for ``lanes`` lanes: its own field and stepper, its own name.

    A module-level function with the lane count and the stepper in its globals, not a closure:
    Numba keys a cached closure on its pickled cells, and a compiled function pickles with a
    per-process id, so a closure over the stepper would be compiled again in every process.
    Each variant gets its own name, hence its own cache file. The globals are a snapshot of
    this module's at import (everything ``_run_lanes`` calls is defined above it).
    """
    name = f"run_lanes_{lanes}"
    env = dict(_run_lanes.__globals__)
    step = rk_step_lanes if lanes == LANES else make_lane_stepper(make_rhs_lanes(lanes), lanes)
    env.update(_L=lanes, _STEP=step)
    f = FunctionType(_run_lanes.__code__, env, name)
    f.__qualname__ = name
    f.__doc__ = _run_lanes.__doc__
    f.__module__ = _run_lanes.__module__
    return njit(cache=True, nogil=True)(f)  # nogil: chunks run in Python threads


# the engine: LANES lanes; a group too small to fill them runs in one lane (same bits, a lane's
# arithmetic never depends on the lane count), so that a single run does not pay for idle lanes
RUNNERS = {LANES: make_runner(LANES), 1: make_runner(1)}
run_lanes = RUNNERS[LANES]
