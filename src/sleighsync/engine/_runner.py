"""The compiled batch runner: ``LANES`` trajectories side by side, summaries on the fly.

``run_lanes`` integrates a contiguous range of one group's trajectories (one equation set, one
number of sleighs); each lane has its own adaptive step, status and accumulators, and a lane
whose trajectory ends takes the next one. The Python API around it is :mod:`.ensemble`.
"""

from __future__ import annotations

import math
from types import FunctionType

import numpy as np

from ._jitcache import njit  # numba.njit, the cache stamped with the sources
from ._simd import borrowed
from .layout import (
    G_INT_X,
    G_INT_Y,
    G_POWER,
    GF_AMP,
    GF_DECAY_RATE,
    GF_DRIFT,
    GF_NFEV,
    GF_NREJ,
    GF_NSTEPS,
    GF_RES_CON,
    GF_RES_MOM,
    GF_RES_MOM_ABS,
    GF_RES_POW,
    GF_RES_POW_ABS,
    GF_STEADY_CLASS,
    GF_STEADY_RES,
    GF_T_AVG,
    GF_T_REACHED,
    IL_BLOCK_M,
    IL_IN_WINDOW,
    IL_ISAMP,
    IL_NBLOCKS,
    IL_NFEV,
    IL_NREJ,
    IL_NSTEPS,
    IL_REJECTED,
    IL_STATUS,
    IL_STROBE_J,
    IL_TRAJ,
    IL_WINDOWS,
    N_IL,
    N_SF,
    N_SL,
    N_SLEIGH_Q,
    N_SLEIGH_Y,
    N_WINDOW_Q,
    N_WORK_TRIG,
    P_K,
    P_OMEGA,
    Q_SLIP,
    S_U,
    SF_UMAX,
    SF_UMIN,
    SL_AMP2,
    SL_DRIFT,
    SL_E0,
    SL_EMAX,
    SL_ERR_PREV,
    SL_FLUX,
    SL_H,
    SL_P0X,
    SL_P0Y,
    SL_PSCALE,
    SL_RES_CON,
    SL_RES_MOM2,
    SL_RES_POW,
    SL_STROBE,
    SL_T,
    SL_T_AVG,
    SL_T_END,
    ST_MAX_STEPS,
    ST_NONFINITE,
    ST_OK,
    ST_UNDERFLOW,
    Y_SLEIGH,
    Y_X,
    Y_XD,
    Y_Y,
    Y_YD,
)
from .model import (
    LANES,
    _rhs_one,
    feed_rows,
    invariants,
    make_rhs_lanes,
    n_state,
    n_total,
    n_trig,
    n_work_lanes,
    rhs,
    rhs_lanes,
)
from .steady import (
    M_FIT,
    SC_GEOMETRIC,
    block_periods,
    certificate,
    record_strobe,
    reset_strobes,
    settled_before_window,
    strobe_rows,
    window_opened,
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


# not inlined: Numba would hand on _record_extrema's forceinline, and this search is rare
@njit(cache=True, forceinline=False)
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
def _load_lane(l, k, Pm, Y0, n, t_end, t_avg, n_avg, err_order, rtol, atol, sample_t, traj, summ,
               P, Y, Kl, yc, fc, ytmp1, f1, work1, sl, il, sr, el, ef):
    """Start trajectory ``k`` in lane ``l``: state, first derivative (``K[0]``), starting
    step, invariants at t = 0, the samples at t = 0, the lane's accumulators and the grid of
    its stroboscopic samples (anchored at the window start, so that the window's ends are on
    it)."""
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
        summ[k, i * N_SF + SF_UMIN] = np.inf
        summ[k, i * N_SF + SF_UMAX] = -np.inf
    amp2 = 0.0
    if in_window:
        amp2 = yc[Y_X] * yc[Y_X] + yc[Y_Y] * yc[Y_Y]
        for i in range(n):
            u0 = yc[Y_SLEIGH + N_SLEIGH_Y * i + S_U]
            summ[k, i * N_SF + SF_UMIN] = u0
            summ[k, i * N_SF + SF_UMAX] = u0
    sl[SL_T, l] = 0.0
    sl[SL_H, l] = h
    sl[SL_ERR_PREV, l] = ERR_FLOOR
    sl[SL_RES_MOM2, l] = 0.0
    sl[SL_RES_POW, l] = 0.0
    sl[SL_RES_CON, l] = 0.0
    sl[SL_PSCALE, l] = sc0
    sl[SL_EMAX, l] = abs(E0)
    sl[SL_FLUX, l] = 0.0
    sl[SL_AMP2, l] = amp2
    sl[SL_P0X, l] = P0x
    sl[SL_P0Y, l] = P0y
    sl[SL_E0, l] = E0
    sl[SL_T_AVG, l] = t_avg[k]
    sl[SL_T_END, l] = t_end
    m = block_periods(n_avg[k])  # the samples' spacing: m forcing periods
    il[IL_BLOCK_M, l] = m
    il[IL_NBLOCKS, l] = n_avg[k] // m
    block = m * 2.0 * math.pi / p[P_OMEGA]
    sl[SL_STROBE, l] = t_avg[k]
    reset_strobes(l, n, sr, il, sl)
    j = -int(math.floor(t_avg[k] / block))  # the first sample at or after t = 0
    if t_avg[k] + j * block <= 0.0:  # a sample at t = 0: the initial state
        record_strobe(l, n, yc, p, block, in_window, rtol, atol, sr, el, ef, il, sl)
        j += 1
    il[IL_STROBE_J, l] = j
    il[IL_WINDOWS, l] = 1 if in_window else 0
    il[IL_TRAJ, l] = k
    # a NaN step: the initial state or its derivative is not finite
    il[IL_STATUS, l] = ST_OK if h > 0.0 else ST_NONFINITE
    il[IL_REJECTED, l] = 0
    il[IL_IN_WINDOW, l] = 1 if in_window else 0
    il[IL_ISAMP, l] = isamp
    il[IL_NSTEPS, l] = 0
    il[IL_NREJ, l] = 0
    il[IL_NFEV, l] = 2  # the derivative at the start and the starting-step probe


@njit(cache=True)
def _finish_lane(l, n, Y, sl, il, summ, final, status, sr, el, ef):
    """Write the summary (with the steady-state certificate), final state and status of the
    trajectory in lane ``l``."""
    k = il[IL_TRAJ, l]
    qs = n_state(n)
    t = sl[SL_T, l]
    t_avg = sl[SL_T_AVG, l]
    in_window = il[IL_IN_WINDOW, l] == 1
    tw = t - t_avg if t_avg > 0.0 else t
    if tw <= 0.0:
        tw = np.nan
    for i in range(n):
        q = qs + N_SLEIGH_Q * i
        for f in range(N_WINDOW_Q):  # the first summary fields are these window averages
            summ[k, i * N_SF + f] = Y[q + f, l] / tw if in_window else np.nan
    g = N_SF * n
    res_mom = math.sqrt(sl[SL_RES_MOM2, l])
    pscale = sl[SL_PSCALE, l]
    summ[k, g + GF_AMP] = math.sqrt(sl[SL_AMP2, l]) if in_window else np.nan
    summ[k, g + GF_RES_MOM] = res_mom / pscale if pscale > 0 else res_mom
    # relative to the energy present plus the energy exchanged
    escale = sl[SL_EMAX, l] + sl[SL_FLUX, l]
    res_pow = sl[SL_RES_POW, l]
    summ[k, g + GF_RES_POW] = res_pow / escale if escale > 0 else res_pow
    summ[k, g + GF_RES_CON] = sl[SL_RES_CON, l]
    summ[k, g + GF_RES_MOM_ABS] = res_mom
    summ[k, g + GF_RES_POW_ABS] = res_pow
    summ[k, g + GF_NSTEPS] = il[IL_NSTEPS, l]
    summ[k, g + GF_NREJ] = il[IL_NREJ, l]
    summ[k, g + GF_NFEV] = il[IL_NFEV, l]
    summ[k, g + GF_T_REACHED] = t
    summ[k, g + GF_T_AVG] = t_avg
    m = il[IL_BLOCK_M, l]
    res, cls, rho = certificate(l, n, il[IL_NBLOCKS, l], sr, el, ef, il, sl)
    summ[k, g + GF_STEADY_RES] = res
    summ[k, g + GF_STEADY_CLASS] = cls
    summ[k, g + GF_DECAY_RATE] = rho ** (1.0 / m)  # per forcing period
    summ[k, g + GF_DRIFT] = sl[SL_DRIFT, l] / m
    for j in range(qs):
        final[k, j] = Y[j, l]
    status[k] = il[IL_STATUS, l]


@njit(cache=True, forceinline=True)  # every accepted step: inlined (LLVM did not on its own)
def _record_invariants(l, y1, yn1, p, n, work1, sl):
    """After an accepted step: the momentum balance (total momentum plus the springs' impulse
    is conserved), the power balance (energy minus the work done and dissipated) and the
    constraint residual (largest slip of a contact point), as running maxima."""
    qs = n_state(n)
    qg = qs + N_SLEIGH_Q * n
    Px, Py, En, sc = invariants(yn1, p, n, work1)
    dpx = Px - sl[SL_P0X, l] + 2.0 * p[P_K] * yn1[qg + G_INT_X]
    dpy = Py - sl[SL_P0Y, l] + 2.0 * p[P_K] * yn1[qg + G_INT_Y]
    # squared: one square root at the end
    sl[SL_RES_MOM2, l] = max(sl[SL_RES_MOM2, l], dpx * dpx + dpy * dpy)
    sl[SL_PSCALE, l] = max(sl[SL_PSCALE, l], sc)
    sl[SL_RES_POW, l] = max(sl[SL_RES_POW, l], abs(En - sl[SL_E0, l] - yn1[qg + G_POWER]))
    sl[SL_EMAX, l] = max(sl[SL_EMAX, l], abs(En))
    sl[SL_FLUX, l] += abs(yn1[qg + G_POWER] - y1[qg + G_POWER])
    for i in range(n):
        sl[SL_RES_CON, l] = max(sl[SL_RES_CON, l], abs(yn1[qs + N_SLEIGH_Q * i + Q_SLIP]))


@njit(cache=True, forceinline=True)  # every accepted step: inlined (LLVM did not on its own)
def _record_extrema(l, k, h, y1, yn1, K, n, sl, summ):
    """Inside the averaging window: the largest platform displacement and each sleigh's speed
    extremes over the accepted step, from Hermite interpolants of the step's end values and
    derivatives (``K[0]`` and ``K[s]`` hold the derivatives at both ends)."""
    s = K.shape[0] - 1
    # max |R| from the quintic Hermite interpolant of (X, Y) (position, velocity and
    # acceleration at both ends), searched only where it can exceed the maximum so far (a
    # strict bound: the search would return nothing larger, so skipping it changes no bit)
    if _r2_bound(y1[Y_X], y1[Y_XD], K[0, Y_XD, l], yn1[Y_X], yn1[Y_XD], K[s, Y_XD, l],
                 y1[Y_Y], y1[Y_YD], K[0, Y_YD, l], yn1[Y_Y], yn1[Y_YD], K[s, Y_YD, l],
                 h) > sl[SL_AMP2, l]:
        sl[SL_AMP2, l] = max(sl[SL_AMP2, l], _max_r2_quintic(
            y1[Y_X], y1[Y_XD], K[0, Y_XD, l], yn1[Y_X], yn1[Y_XD], K[s, Y_XD, l],
            y1[Y_Y], y1[Y_YD], K[0, Y_YD, l], yn1[Y_Y], yn1[Y_YD], K[s, Y_YD, l], h))
    for i in range(n):
        ku = Y_SLEIGH + N_SLEIGH_Y * i + S_U
        lo_, hi_ = _cubic_extrema(y1[ku], K[0, ku, l], yn1[ku], K[s, ku, l], h)
        summ[k, i * N_SF + SF_UMIN] = min(summ[k, i * N_SF + SF_UMIN], lo_)
        summ[k, i * N_SF + SF_UMAX] = max(summ[k, i * N_SF + SF_UMAX], hi_)


@njit(cache=True)
def _open_window(l, k, n, Y, sl, il, summ, sr):
    """The lane is at the start of an averaging window (a sample of the stroboscopic grid):
    restart the window quadratures, the speed extremes, the amplitude and the certificate's
    window sums from the current state."""
    qs = n_state(n)
    il[IL_IN_WINDOW, l] = 1
    il[IL_WINDOWS, l] += 1
    window_opened(l, n, sr, il)
    for i in range(n):
        for f in range(N_WINDOW_Q):
            Y[qs + N_SLEIGH_Q * i + f, l] = 0.0
        u = Y[Y_SLEIGH + N_SLEIGH_Y * i + S_U, l]
        summ[k, i * N_SF + SF_UMIN] = u
        summ[k, i * N_SF + SF_UMAX] = u
    sl[SL_AMP2, l] = Y[Y_X, l] * Y[Y_X, l] + Y[Y_Y, l] * Y[Y_Y, l]


# what _run_lanes runs with: make_runner compiles copies with their own values of these
_L = LANES
_STEP = rk_step_lanes


STROBE_SLACK = 1e-9  # a sample this fraction of a block past a step's end belongs to it


@njit(cache=True)
def _window_ended(l, k, n, steady, steady_tol, t_max, block, Y, sl, il, summ, sr, el, ef):
    """A lane has reached the end of its averaging window. Returns True when its trajectory is
    done: always for a fixed-length run; when running until steady, once the window's
    certificate holds or another window would end past ``t_max``. Otherwise a new window of
    ``IL_NBLOCKS`` samples opens here (a sample of the grid) and the run goes on."""
    n_blocks = il[IL_NBLOCKS, l]
    if not steady or il[IL_STATUS, l] != ST_OK:
        return True
    res, cls, _ = certificate(l, n, n_blocks, sr, el, ef, il, sl)
    if cls == SC_GEOMETRIC and res <= steady_tol:
        return True
    j_end = il[IL_STROBE_J, l] - 1 + n_blocks  # the grid index of the new window's end
    t_new_end = sl[SL_STROBE, l] + j_end * block
    if t_new_end > t_max * (1.0 + 1e-12):
        return True
    sl[SL_T_AVG, l] = sl[SL_T, l]
    sl[SL_T_END, l] = t_new_end
    _open_window(l, k, n, Y, sl, il, summ, sr)
    return False


def _run_lanes(Pm, Y0, n, lo, hi, t_end, t_avg, n_avg, steady, steady_tol, rtol, atol,
               max_steps, tab, sample_t, traj, summ, final, status):
    """Integrate trajectories ``lo..hi-1`` (one equation set, ``n`` sleighs), ``LANES`` at a
    time: every lane has its own adaptive step, status and accumulators; a lane whose
    trajectory ends takes the next one. Averages are over ``[t_avg, t_end]`` (``n_avg[k]``
    forcing periods); with ``steady``, ``t_end`` is the longest run and each trajectory stops
    after the first window whose certificate is within ``steady_tol`` (:mod:`.steady`).

    Writes sampled dynamical states into ``traj`` (rows = ``sample_t``), the summary fields
    into ``summ``, the final dynamical state into ``final`` and the status code into
    ``status``; every row depends on its own trajectory only.
    """
    ny = n_total(n)
    ns = n_state(n)
    s = tab.B.shape[0]
    err_order = tab.error_order
    npar = Pm.shape[1]
    L = _L
    P = np.zeros((npar, L))
    Y = np.zeros((ny, L))
    Yn = np.zeros((ny, L))
    Yt = np.zeros((ny, L))
    K = np.zeros((s + 1, ny, L))
    work = np.zeros((n_work_lanes(n), L))
    feed = feed_rows(n)  # the rows the field reads: the only ones formed at the stages
    tt = np.zeros(L)
    err = np.zeros(L)
    hh = np.zeros(L)
    tl = np.zeros(L)
    land = np.zeros(L, dtype=np.bool_)
    active = np.zeros(L, dtype=np.bool_)
    sl = np.zeros((N_SL, L))
    il = np.zeros((N_IL, L), dtype=np.int64)
    sr = np.zeros((strobe_rows(n), L))  # the steady-state certificate's per-lane memory
    el = np.zeros((M_FIT, L))
    ef = np.zeros((M_FIT, L))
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
    Kx = np.empty((max(tab.A_ext.shape[0], 1), ny))
    nsamp = sample_t.shape[0]
    nxt = lo
    for l in range(L):
        if nxt < hi:
            _load_lane(l, nxt, Pm, Y0, n, t_end, t_avg, n_avg, err_order, rtol, atol, sample_t,
                       traj, summ, P, Y, K, yc, fc, ytmp1, f1, work1, sl, il, sr, el, ef)
            nxt += 1
            active[l] = True  # a start that failed is finished at once, below
        else:
            for j in range(npar):
                P[j, l] = P[j, 0]
    while True:
        # lanes that are done hand over their row and take the next trajectory
        any_active = False
        for l in range(L):
            while active[l] and (il[IL_STATUS, l] != ST_OK
                                 or not (sl[SL_T, l] < sl[SL_T_END, l])):
                if il[IL_STATUS, l] == ST_OK and not _window_ended(
                        l, il[IL_TRAJ, l], n, steady, steady_tol, t_end,
                        il[IL_BLOCK_M, l] * 2.0 * math.pi / P[P_OMEGA, l], Y, sl, il, summ, sr,
                        el, ef):
                    break  # a new window: the lane goes on
                _finish_lane(l, n, Y, sl, il, summ, final, status, sr, el, ef)
                if nxt < hi:
                    _load_lane(l, nxt, Pm, Y0, n, t_end, t_avg, n_avg, err_order, rtol, atol,
                               sample_t, traj, summ, P, Y, K, yc, fc, ytmp1, f1, work1, sl, il,
                               sr, el, ef)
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
            tl[l] = sl[SL_T, l]
            if not active[l]:
                hh[l] = 0.0
                land[l] = False
                continue
            target = sl[SL_T_END, l] if il[IL_IN_WINDOW, l] == 1 else sl[SL_T_AVG, l]
            hh[l], land[l] = landing(sl[SL_T, l], sl[SL_H, l], target)
        # the field reads only the platform and u, omega, theta, so the stages form only those
        # (not the positions nor the quadratures); the arrays
        # go in borrowed (no reference counting at the stepper's and the field's calls: 6 % of
        # the sweep, 12 % of a single run; docs/performance.md)
        _STEP(borrowed(tl), borrowed(Y), borrowed(hh), borrowed(P), n, borrowed(tab),
              borrowed(K), borrowed(Yt), borrowed(Yn), borrowed(work), ns, rtol, atol,
              borrowed(feed), borrowed(tt), borrowed(err))
        for l in range(L):
            if not active[l]:
                continue
            il[IL_NFEV, l] += s
            e = err[l]
            t = sl[SL_T, l]
            h = hh[l]
            last_trial_nonfinite = not (e == e) or e == np.inf  # NaN or inf in the trial step
            e = trial_error(e)
            accept, hnew = pi_control(e, sl[SL_ERR_PREV, l], h, il[IL_REJECTED, l] == 1,
                                      err_order)
            if not accept:
                il[IL_NREJ, l] += 1
                il[IL_REJECTED, l] = 1
                sl[SL_H, l] = hnew
                if step_underflow(hnew, t):
                    il[IL_STATUS, l] = ST_NONFINITE if last_trial_nonfinite else ST_UNDERFLOW
                continue
            ok = True
            for j in range(ny):
                if not math.isfinite(Yn[j, l]):
                    ok = False
            if not ok:
                il[IL_STATUS, l] = ST_NONFINITE
                continue
            k = il[IL_TRAJ, l]
            in_window = il[IL_IN_WINDOW, l] == 1
            tnew = (sl[SL_T_END, l] if in_window else sl[SL_T_AVG, l]) if land[l] else t + h
            p = borrowed(Pm)[k]  # a view without reference counting, as below
            for j in range(ny):
                y1[j] = Y[j, l]
                yn1[j] = Yn[j, l]
            for i in range(N_WORK_TRIG * n_trig(n)):
                work1[i] = work[i, l]  # trig of the new point, from the FSAL evaluation
            _record_invariants(l, borrowed(y1), borrowed(yn1), p, n, borrowed(work1),
                               borrowed(sl))
            # samples and stroboscopic samples in the step from the method's dense output
            # (never changes the step sequence). Written out here on purpose: as a function,
            # called or inlined, the samples block made the whole sweep 4-19 % slower
            # (measured: docs/performance.md)
            block = il[IL_BLOCK_M, l] * 2.0 * math.pi / p[P_OMEGA]
            isamp = il[IL_ISAMP, l]
            t_strobe = sl[SL_STROBE, l] + il[IL_STROBE_J, l] * block
            if (isamp < nsamp and sample_t[isamp] <= tnew) or (
                    t_strobe <= tnew + STROBE_SLACK * block):
                for r in range(s + 1):
                    for j in range(ny):
                        K1[r, j] = K[r, j, l]
                # a runtime False, not the literal: a literal argument would make Numba
                # compile dense_eval a second time (Literal[bool](False)), ~1-2 s of cold start
                have_ext = isamp < 0
                while isamp < nsamp and sample_t[isamp] <= tnew:
                    x = (sample_t[isamp] - t) / h
                    have_ext = dense_eval(tab, t, h, y1, yn1, K1, x, p, n, yout, ytmp1, work1,
                                          Kx, have_ext)
                    for j in range(ns):
                        traj[k, isamp, j] = yout[j]
                    isamp += 1
                il[IL_ISAMP, l] = isamp
                while t_strobe <= tnew + STROBE_SLACK * block:
                    x = min((t_strobe - t) / h, 1.0)
                    have_ext = dense_eval(tab, t, h, y1, yn1, K1, x, p, n, yout, ytmp1, work1,
                                          Kx, have_ext)
                    record_strobe(l, n, yout, p, block, in_window, rtol, atol, sr, el, ef, il,
                                  sl)
                    il[IL_STROBE_J, l] += 1
                    t_strobe = sl[SL_STROBE, l] + il[IL_STROBE_J, l] * block
                    if steady and il[IL_WINDOWS, l] == 0 and settled_before_window(
                            l, n, il[IL_NBLOCKS, l], steady_tol, sr, el, ef, il, sl):
                        # settled before the window: it opens at the next sample, if a whole
                        # window fits before t_end
                        t_end_new = t_strobe + il[IL_NBLOCKS, l] * block
                        if t_strobe > tnew and t_end_new < sl[SL_T_END, l]:
                            sl[SL_T_AVG, l] = t_strobe
                            sl[SL_T_END, l] = t_end_new
                if have_ext:
                    il[IL_NFEV, l] += tab.A_ext.shape[0]
            if in_window:
                _record_extrema(l, k, h, borrowed(y1), borrowed(yn1), borrowed(K), n,
                                borrowed(sl), borrowed(summ))
            for j in range(ny):
                Y[j, l] = yn1[j]
                K[0, j, l] = K[s, j, l]
            sl[SL_T, l] = tnew
            il[IL_NSTEPS, l] += 1
            sl[SL_ERR_PREV, l] = next_err_prev(e)
            il[IL_REJECTED, l] = 0
            sl[SL_H, l] = hnew
            if land[l] and not in_window:
                _open_window(l, k, n, Y, sl, il, summ, sr)
            if il[IL_NSTEPS, l] >= max_steps and sl[SL_T, l] < sl[SL_T_END, l]:
                il[IL_STATUS, l] = ST_MAX_STEPS


def make_runner(lanes: int):
    """``_run_lanes`` compiled for ``lanes`` lanes (1 or 4, as the lane values of
    :mod:`._vec` allow): its own field and stepper, its own name.

    A module-level function with the lane count and the stepper in its globals, not a closure:
    Numba keys a cached closure on its pickled cells, and a compiled function pickles with a
    per-process id, so a closure over the stepper would be compiled again in every process.
    Each variant gets its own name, hence its own cache file. The globals are a snapshot of
    this module's at import (everything ``_run_lanes`` calls is defined above it).
    """
    name = f"run_lanes_{lanes}"
    env = dict(_run_lanes.__globals__)
    # one lane: the field of model.rhs itself (one dispatcher, one compile for both)
    field = {LANES: rhs_lanes, 1: _rhs_one}.get(lanes) or make_rhs_lanes(lanes)
    step = rk_step_lanes if lanes == LANES else make_lane_stepper(field, lanes)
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
