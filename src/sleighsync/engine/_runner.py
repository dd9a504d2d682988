"""The compiled batch runner: ``LANES`` trajectories side by side, summaries on the fly.

``run_lanes`` integrates a contiguous range of one group's trajectories (one equation set, one
number of sleighs); each lane has its own adaptive step, status and accumulators, and a lane
whose trajectory ends takes the next one. The Python API around it is :mod:`.ensemble`.
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable

from ._jitcache import njit  # numba.njit, the cache stamped with the sources
from ._numba_compat import borrowed, clone_function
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
    N_SF,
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
    ST_MAX_STEPS,
    ST_NONFINITE,
    ST_OK,
    ST_UNDERFLOW,
    Y_SLEIGH,
    Y_X,
    Y_XD,
    Y_Y,
    Y_YD,
    Balance,
    Lane,
    State,
    Work,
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
    SC_GEOMETRIC,
    block_periods,
    certificate,
    make_strobes,
    record_strobe,
    reset_strobes,
    settled_before_window,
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

# The kernels that take records are register_jitable: compiled into the kernel that calls
# them, with no Python entry point (whose unboxing of every array of the records was about a
# third of a first run's compile; from Python they would run as plain Python).

_STEPPER = make_stepper(rhs)
rk_step = _STEPPER.rk_step
initial_step = _STEPPER.initial_step
dense_eval = _STEPPER.dense_eval
rk_step_lanes = make_lane_stepper(rhs_lanes, LANES)


@register_jitable
def _make_state(n, L):
    z = np.zeros
    b = np.bool_
    i = np.int64
    lane = Lane(z(L, b), z(L, i), z(L, i), z(L), z(L), z(L), z(L, b), z(L), z(L), z(L, b),
                z(L, i), z(L, i), z(L, i), z(L, i))
    bal = Balance(z(L), z(L), z(L), z(L), z(L), z(L), z(L), z(L), z(L), z(L))
    return State(lane, bal, make_strobes(n, L))


@register_jitable
def _make_work(n, npar, s, n_ext, L):
    ny = n_total(n)
    z = np.zeros
    e = np.empty
    return Work(z((npar, L)), z((ny, L)), z((ny, L)), z((ny, L)), z((s + 1, ny, L)),
                z((n_work_lanes(n), L)), feed_rows(n), z(L), z(L), z(L), z(L),
                z(L, np.bool_), e(ny), e(ny), e(ny), e(ny), e(ny), e(ny), e(n_work_lanes(n)),
                e((s + 1, ny)), e(ny), e((max(n_ext, 1), ny)))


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
def _max_r2_quintic(X, Y, h):
    """max over the step of X^2 + Y^2: best of 9 points, then Newton on d/dx = 0. ``X`` and
    ``Y`` are ``(value, slope, curvature)`` at the step's start, then at its end."""
    X0, VX0, AX0, X1, VX1, AX1 = X
    Y0, VY0, AY0, Y1, VY1, AY1 = Y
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
def _r2_bound(X, Y, h):
    """An upper bound of X^2 + Y^2 over the step for the quintic Hermite interpolants (``X``,
    ``Y`` as :func:`_max_r2_quintic` takes them).

    ``X(x) = X0 + (X1 - X0) H3(x) + h VX0 H1(x) + h VX1 H4(x) + h^2 (AX0 H2(x) + AX1 H5(x))``
    with ``0 <= H3 <= 1``, ``|H1|, |H4| <= 16/81`` and ``|H2|, |H5| <= 0.01728`` on [0, 1]
    (the ``0.5`` of the curvature terms included), so ``|X| <= max(|X0|, |X1|) + ...``. The
    constants are rounded up and the result is inflated by 1e-12 to cover rounding.
    """
    X0, VX0, AX0, X1, VX1, AX1 = X
    Y0, VY0, AY0, Y1, VY1, AY1 = Y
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


@register_jitable
def _load_lane(l, k, b, o, tab, w, s):
    """Start trajectory ``k`` in lane ``l``: state, first derivative (``K[0]``), starting
    step, invariants at t = 0, the samples at t = 0, the lane's accumulators and the grid of
    its stroboscopic samples (anchored at the window start, so that the window's ends are on
    it)."""
    n = b.n
    ny = n_total(n)
    ns = n_state(n)
    lane, bal, st = s
    yc = w.yc
    for j in range(w.P.shape[0]):
        w.P[j, l] = b.Pm[k, j]
    for j in range(ny):
        yc[j] = b.Y0[k, j]
        w.Y[j, l] = yc[j]
    p = b.Pm[k]
    rhs(0.0, yc, p, n, w.fc, w.work1)
    for j in range(ny):
        w.K[0, j, l] = w.fc[j]
    P0x, P0y, E0, sc0 = invariants(yc, p, n, w.work1)  # work1: trig of y0
    h = initial_step(0.0, yc, w.fc, p, n, ns, tab.error_order, o.rtol, o.atol, w.ytmp1, w.f1,
                     w.work1)
    t_avg = b.t_avg[k]
    in_window = t_avg <= 0.0
    isamp = 0
    while isamp < b.sample_t.shape[0] and b.sample_t[isamp] <= 0.0:
        for j in range(ns):
            b.traj[k, isamp, j] = yc[j]
        isamp += 1
    for i in range(n):
        b.summ[k, i * N_SF + SF_UMIN] = np.inf
        b.summ[k, i * N_SF + SF_UMAX] = -np.inf
    for a in bal:
        a[l] = 0.0
    if in_window:
        bal.amp2[l] = yc[Y_X] * yc[Y_X] + yc[Y_Y] * yc[Y_Y]
        for i in range(n):
            u0 = yc[Y_SLEIGH + N_SLEIGH_Y * i + S_U]
            b.summ[k, i * N_SF + SF_UMIN] = u0
            b.summ[k, i * N_SF + SF_UMAX] = u0
    bal.pscale[l] = sc0
    bal.emax[l] = abs(E0)
    bal.p0x[l] = P0x
    bal.p0y[l] = P0y
    bal.e0[l] = E0
    lane.t[l] = 0.0
    lane.h[l] = h
    lane.err_prev[l] = ERR_FLOOR
    lane.t_avg[l] = t_avg
    lane.t_end[l] = o.t_end
    m = block_periods(b.n_avg[k])  # the samples' spacing: m forcing periods
    st.block_m[l] = m
    st.n_blocks[l] = b.n_avg[k] // m
    block = m * 2.0 * math.pi / p[P_OMEGA]
    st.block[l] = block
    st.anchor[l] = t_avg
    reset_strobes(st, l, n)
    j = -int(math.floor(t_avg / block))  # the first sample at or after t = 0
    if t_avg + j * block <= 0.0:  # a sample at t = 0: the initial state
        record_strobe(st, l, n, yc, p, in_window, o.rtol, o.atol)
        j += 1
    st.next_j[l] = j
    st.windows[l] = 1 if in_window else 0
    lane.traj[l] = k
    # a NaN step: the initial state or its derivative is not finite
    lane.status[l] = ST_OK if h > 0.0 else ST_NONFINITE
    lane.rejected[l] = False
    lane.in_window[l] = in_window
    lane.isamp[l] = isamp
    lane.n_steps[l] = 0
    lane.n_rej[l] = 0
    lane.n_fev[l] = 2  # the derivative at the start and the starting-step probe


@register_jitable
def _finish_lane(l, b, w, s):
    """Write the summary (with the steady-state certificate), final state and status of the
    trajectory in lane ``l``."""
    lane, bal, st = s
    n = b.n
    summ = b.summ
    k = lane.traj[l]
    qs = n_state(n)
    t = lane.t[l]
    t_avg = lane.t_avg[l]
    in_window = lane.in_window[l]
    tw = t - t_avg if t_avg > 0.0 else t
    if tw <= 0.0:
        tw = np.nan
    for i in range(n):
        q = qs + N_SLEIGH_Q * i
        for f in range(N_WINDOW_Q):  # the first summary fields are these window averages
            summ[k, i * N_SF + f] = w.Y[q + f, l] / tw if in_window else np.nan
    g = N_SF * n
    res_mom = math.sqrt(bal.res_mom2[l])
    pscale = bal.pscale[l]
    summ[k, g + GF_AMP] = math.sqrt(bal.amp2[l]) if in_window else np.nan
    summ[k, g + GF_RES_MOM] = res_mom / pscale if pscale > 0 else res_mom
    # relative to the energy present plus the energy exchanged
    escale = bal.emax[l] + bal.flux[l]
    res_pow = bal.res_pow[l]
    summ[k, g + GF_RES_POW] = res_pow / escale if escale > 0 else res_pow
    summ[k, g + GF_RES_CON] = bal.res_con[l]
    summ[k, g + GF_RES_MOM_ABS] = res_mom
    summ[k, g + GF_RES_POW_ABS] = res_pow
    summ[k, g + GF_NSTEPS] = lane.n_steps[l]
    summ[k, g + GF_NREJ] = lane.n_rej[l]
    summ[k, g + GF_NFEV] = lane.n_fev[l]
    summ[k, g + GF_T_REACHED] = t
    summ[k, g + GF_T_AVG] = t_avg
    m = st.block_m[l]
    res, cls, rho = certificate(st, l, n)
    summ[k, g + GF_STEADY_RES] = res
    summ[k, g + GF_STEADY_CLASS] = cls
    summ[k, g + GF_DECAY_RATE] = rho ** (1.0 / m)  # per forcing period
    summ[k, g + GF_DRIFT] = st.drift[l] / m
    for j in range(qs):
        b.final[k, j] = w.Y[j, l]
    b.status[k] = lane.status[l]


@register_jitable(forceinline=True)  # every accepted step: inlined (LLVM did not on its own)
def _record_invariants(l, p, n, w, bal):
    """After an accepted step from ``w.y1`` to ``w.yn1``: the momentum balance (total momentum
    plus the springs' impulse is conserved), the power balance (energy minus the work done and
    dissipated) and the constraint residual (largest slip of a contact point), as running
    maxima."""
    y1 = w.y1
    yn1 = w.yn1
    qs = n_state(n)
    qg = qs + N_SLEIGH_Q * n
    Px, Py, En, sc = invariants(yn1, p, n, w.work1)
    dpx = Px - bal.p0x[l] + 2.0 * p[P_K] * yn1[qg + G_INT_X]
    dpy = Py - bal.p0y[l] + 2.0 * p[P_K] * yn1[qg + G_INT_Y]
    # squared: one square root at the end
    bal.res_mom2[l] = max(bal.res_mom2[l], dpx * dpx + dpy * dpy)
    bal.pscale[l] = max(bal.pscale[l], sc)
    bal.res_pow[l] = max(bal.res_pow[l], abs(En - bal.e0[l] - yn1[qg + G_POWER]))
    bal.emax[l] = max(bal.emax[l], abs(En))
    bal.flux[l] += abs(yn1[qg + G_POWER] - y1[qg + G_POWER])
    for i in range(n):
        bal.res_con[l] = max(bal.res_con[l], abs(yn1[qs + N_SLEIGH_Q * i + Q_SLIP]))


@register_jitable(forceinline=True)  # every accepted step: inlined (LLVM did not on its own)
def _record_extrema(l, k, h, n, w, bal, summ):
    """Inside the averaging window: the largest platform displacement and each sleigh's speed
    extremes over the accepted step from ``w.y1`` to ``w.yn1``, from Hermite interpolants of
    the step's end values and derivatives (``K[0]`` and ``K[s]`` hold the derivatives at both
    ends)."""
    y1 = w.y1
    yn1 = w.yn1
    K = w.K
    s = K.shape[0] - 1
    X = (y1[Y_X], y1[Y_XD], K[0, Y_XD, l], yn1[Y_X], yn1[Y_XD], K[s, Y_XD, l])
    Y = (y1[Y_Y], y1[Y_YD], K[0, Y_YD, l], yn1[Y_Y], yn1[Y_YD], K[s, Y_YD, l])
    # max |R| from the quintic Hermite interpolant of (X, Y) (position, velocity and
    # acceleration at both ends), searched only where it can exceed the maximum so far (a
    # strict bound: the search would return nothing larger, so skipping it changes no bit)
    if _r2_bound(X, Y, h) > bal.amp2[l]:
        bal.amp2[l] = max(bal.amp2[l], _max_r2_quintic(X, Y, h))
    for i in range(n):
        ku = Y_SLEIGH + N_SLEIGH_Y * i + S_U
        lo_, hi_ = _cubic_extrema(y1[ku], K[0, ku, l], yn1[ku], K[s, ku, l], h)
        summ[k, i * N_SF + SF_UMIN] = min(summ[k, i * N_SF + SF_UMIN], lo_)
        summ[k, i * N_SF + SF_UMAX] = max(summ[k, i * N_SF + SF_UMAX], hi_)


@register_jitable
def _open_window(l, b, w, s):
    """The lane is at the start of an averaging window (a sample of the stroboscopic grid):
    restart the window quadratures, the speed extremes, the amplitude and the certificate's
    window sums from the current state."""
    lane, bal, st = s
    n = b.n
    k = lane.traj[l]
    Y = w.Y
    qs = n_state(n)
    lane.in_window[l] = True
    st.windows[l] += 1
    window_opened(st, l, n)
    for i in range(n):
        for f in range(N_WINDOW_Q):
            Y[qs + N_SLEIGH_Q * i + f, l] = 0.0
        u = Y[Y_SLEIGH + N_SLEIGH_Y * i + S_U, l]
        b.summ[k, i * N_SF + SF_UMIN] = u
        b.summ[k, i * N_SF + SF_UMAX] = u
    bal.amp2[l] = Y[Y_X, l] * Y[Y_X, l] + Y[Y_Y, l] * Y[Y_Y, l]


# what _run_lanes runs with: make_runner compiles copies with their own values of these
_L = LANES
_STEP = rk_step_lanes


STROBE_SLACK = 1e-9  # a sample this fraction of a block past a step's end belongs to it


@register_jitable
def _window_ended(l, b, o, w, s):
    """A lane has reached the end of its averaging window. Returns True when its trajectory is
    done: always for a fixed-length run; when running until steady, once the window's
    certificate holds or another window would end past ``o.t_end``. Otherwise a new window
    of ``n_blocks`` samples opens here (a sample of the grid) and the run goes on."""
    lane, _, st = s
    n_blocks = st.n_blocks[l]
    if not o.steady or lane.status[l] != ST_OK:
        return True
    res, cls, _ = certificate(st, l, b.n)
    if cls == SC_GEOMETRIC and res <= o.steady_tol:
        return True
    j_end = st.next_j[l] - 1 + n_blocks  # the grid index of the new window's end
    t_new_end = st.anchor[l] + j_end * st.block[l]
    if t_new_end > o.t_end * (1.0 + 1e-12):
        return True
    lane.t_avg[l] = lane.t[l]
    lane.t_end[l] = t_new_end
    _open_window(l, b, w, s)
    return False


@register_jitable
def _hand_over(b, nxt, hi, o, tab, w, s):
    """Lanes whose trajectory is done write its row and take the next one (``nxt``, while
    below ``hi``); an empty lane takes one too (the first call fills every lane). Returns the
    next row to start, and whether any lane is active."""
    lane = s.lane
    any_active = False
    for l in range(w.tt.shape[0]):
        while True:
            if lane.active[l]:
                if lane.status[l] == ST_OK and lane.t[l] < lane.t_end[l]:
                    break
                if lane.status[l] == ST_OK and not _window_ended(l, b, o, w, s):
                    break  # a new window: the lane goes on
                _finish_lane(l, b, w, s)
                lane.active[l] = False
                for j in range(w.Y.shape[0]):  # an idle lane steps a harmless state, h = 0
                    w.Y[j, l] = 0.0
                    w.K[0, j, l] = 0.0
            if nxt >= hi:
                break
            _load_lane(l, nxt, b, o, tab, w, s)  # a start that fails is finished at once
            nxt += 1
            lane.active[l] = True
        any_active = any_active or lane.active[l]
    return nxt, any_active


@register_jitable(forceinline=True)
def _reject(l, hnew, last_trial_nonfinite, lane):
    """The trial step of lane ``l`` failed the error test: try ``hnew`` next, or stop."""
    lane.n_rej[l] += 1
    lane.rejected[l] = True
    lane.h[l] = hnew
    if step_underflow(hnew, lane.t[l]):
        lane.status[l] = ST_NONFINITE if last_trial_nonfinite else ST_UNDERFLOW


def _run_lanes(b, lo, hi, o, tab):
    """Integrate the trajectories ``lo..hi-1`` of ``b`` (a :class:`~.layout.Batch`) with the
    options ``o`` (:class:`~.layout.Settings`) and the method ``tab``, ``LANES`` at a time:
    every lane has its own adaptive step, status and accumulators; a lane whose trajectory
    ends takes the next one. Averages are over ``[t_avg, t_end]`` (``n_avg[k]`` forcing
    periods); with ``o.steady``, ``o.t_end`` is the longest run and each trajectory stops after
    the first window whose certificate is within ``o.steady_tol`` (:mod:`.steady`).

    Writes the sampled states, summary rows, final states and status codes into ``b``'s output
    arrays; every row depends on its own trajectory only.
    """
    n = b.n
    ny = n_total(n)
    ns = n_state(n)
    s = tab.B.shape[0]
    err_order = tab.error_order
    rtol, atol = o.rtol, o.atol
    L = _L
    w = _make_work(n, b.Pm.shape[1], s, tab.A_ext.shape[0], L)
    state = _make_state(n, L)
    lane, bal, st = state
    # the arrays the loop reads, named once: a record's field read in the loop would take and
    # drop a reference each time
    (active, traj_of, status, tl_, hl, err_prev, rejected, t_avg, t_end, in_win, isamp_of,
     n_steps, _, n_fev) = lane
    anchor, block_of, next_j = st.anchor, st.block, st.next_j
    P, Y, Yn, Yt, K, work, feed, tt = w.P, w.Y, w.Yn, w.Yt, w.K, w.work, w.feed, w.tt
    err, hh, tl, land = w.err, w.hh, w.tl, w.land
    y1, yn1, K1, yout, ytmp1, work1, Kx = w.y1, w.yn1, w.K1, w.yout, w.ytmp1, w.work1, w.Kx
    Pm, sample_t, traj, summ = b.Pm, b.sample_t, b.traj, b.summ
    nsamp = sample_t.shape[0]
    nxt, any_active = _hand_over(b, lo, hi, o, tab, w, state)
    for l in range(L):
        if not active[l]:  # never loaded: the parameters of a real row, for a harmless field
            for j in range(P.shape[0]):
                P[j, l] = P[j, 0]
    while True:
        for l in range(L):  # checked here, the call only when a lane is done (once a run)
            if active[l] and (status[l] != ST_OK or not (tl_[l] < t_end[l])):
                nxt, any_active = _hand_over(b, nxt, hi, o, tab, w, state)
                break
        if not any_active:
            break
        for l in range(L):
            tl[l] = tl_[l]
            if not active[l]:
                hh[l] = 0.0
                land[l] = False
                continue
            target = t_end[l] if in_win[l] else t_avg[l]
            hh[l], land[l] = landing(tl_[l], hl[l], target)
        # the field reads only the platform and u, omega, theta, so the stages form only those
        # (not the positions nor the quadratures); the arrays go in borrowed (no reference
        # counting at the stepper's and the field's calls: docs/performance.md)
        _STEP(borrowed(tl), borrowed(Y), borrowed(hh), borrowed(P), n, borrowed(tab),
              borrowed(K), borrowed(Yt), borrowed(Yn), borrowed(work), ns, rtol, atol,
              borrowed(feed), borrowed(tt), borrowed(err))
        for l in range(L):
            if not active[l]:
                continue
            n_fev[l] += s
            e = err[l]
            t = tl_[l]
            h = hh[l]
            last_trial_nonfinite = not (e == e) or e == np.inf  # NaN or inf in the trial step
            e = trial_error(e)
            accept, hnew = pi_control(e, err_prev[l], h, rejected[l], err_order)
            if not accept:
                _reject(l, hnew, last_trial_nonfinite, borrowed(lane))
                continue
            ok = True
            for j in range(ny):
                if not math.isfinite(Yn[j, l]):
                    ok = False
            if not ok:
                status[l] = ST_NONFINITE
                continue
            k = traj_of[l]
            in_window = in_win[l]
            tnew = (t_end[l] if in_window else t_avg[l]) if land[l] else t + h
            p = borrowed(Pm)[k]  # a view without reference counting, as below
            for j in range(ny):
                y1[j] = Y[j, l]
                yn1[j] = Yn[j, l]
            for i in range(N_WORK_TRIG * n_trig(n)):
                work1[i] = work[i, l]  # trig of the new point, from the FSAL evaluation
            _record_invariants(l, p, n, borrowed(w), borrowed(bal))
            # samples and stroboscopic samples in the step from the method's dense output
            # (never changes the step sequence). Written out here on purpose: as a function,
            # called or inlined, the samples block made the whole sweep slower
            # (docs/performance.md)
            block = block_of[l]
            isamp = isamp_of[l]
            t_strobe = anchor[l] + next_j[l] * block
            if (isamp < nsamp and sample_t[isamp] <= tnew) or (
                    t_strobe <= tnew + STROBE_SLACK * block):
                for r in range(s + 1):
                    for j in range(ny):
                        K1[r, j] = K[r, j, l]
                # typed bool: a literal False would compile dense_eval a second time
                # (for Literal[bool](False); tests/test_numba_compat.py)
                have_ext = np.bool_(False)
                while isamp < nsamp and sample_t[isamp] <= tnew:
                    x = (sample_t[isamp] - t) / h
                    have_ext = dense_eval(tab, t, h, y1, yn1, K1, x, p, n, yout, ytmp1, work1,
                                          Kx, have_ext)
                    for j in range(ns):
                        traj[k, isamp, j] = yout[j]
                    isamp += 1
                isamp_of[l] = isamp
                while t_strobe <= tnew + STROBE_SLACK * block:
                    x = min((t_strobe - t) / h, 1.0)
                    have_ext = dense_eval(tab, t, h, y1, yn1, K1, x, p, n, yout, ytmp1, work1,
                                          Kx, have_ext)
                    record_strobe(st, l, n, yout, p, in_window, rtol, atol)
                    next_j[l] += 1
                    t_strobe = anchor[l] + next_j[l] * block
                    if o.steady and st.windows[l] == 0 and settled_before_window(
                            st, l, n, o.steady_tol):
                        # settled before the window: it opens at the next sample, if a whole
                        # window fits before t_end
                        t_end_new = t_strobe + st.n_blocks[l] * block
                        if t_strobe > tnew and t_end_new < t_end[l]:
                            t_avg[l] = t_strobe
                            t_end[l] = t_end_new
                if have_ext:
                    n_fev[l] += tab.A_ext.shape[0]
            if in_window:
                _record_extrema(l, k, h, n, borrowed(w), borrowed(bal), borrowed(summ))
            for j in range(ny):
                Y[j, l] = yn1[j]
                K[0, j, l] = K[s, j, l]
            tl_[l] = tnew
            n_steps[l] += 1
            err_prev[l] = next_err_prev(e)
            rejected[l] = False
            hl[l] = hnew
            if land[l] and not in_window:
                _open_window(l, b, w, state)
            if n_steps[l] >= o.max_steps and tl_[l] < t_end[l]:
                status[l] = ST_MAX_STEPS


def make_runner(lanes: int):
    """``_run_lanes`` compiled for ``lanes`` lanes (1 or 4, as the lane values of
    :mod:`._vec` allow): its own field and stepper, its own name (hence its own cache entry:
    :func:`._numba_compat.clone_function`). The globals are a snapshot of this module's at
    import (everything ``_run_lanes`` calls is defined above it)."""
    # one lane: the field of model.rhs itself (one dispatcher, one compile for both)
    field = {LANES: rhs_lanes, 1: _rhs_one}.get(lanes) or make_rhs_lanes(lanes)
    step = rk_step_lanes if lanes == LANES else make_lane_stepper(field, lanes)
    f = clone_function(_run_lanes, f"run_lanes_{lanes}", _L=lanes, _STEP=step)
    return njit(cache=True, nogil=True)(f)  # nogil: chunks run in Python threads


# the engine: LANES lanes; a group too small to fill them runs in one lane (same bits, a lane's
# arithmetic never depends on the lane count), so that a single run does not pay for idle lanes
RUNNERS = {LANES: make_runner(LANES), 1: make_runner(1)}
run_lanes = RUNNERS[LANES]
