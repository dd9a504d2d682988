"""Many trajectories at once: one compiled loop, parallel over trajectories, summaries on the fly.

Each trajectory has its own adaptive step and its own status; memory grows with the number of
trajectories, never with time (unless sampled trajectories are asked for). A trajectory run
alone and inside a batch takes exactly the same floating-point operations, so its summary is
bit-for-bit the same, whatever the batch or the thread count.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
import pandas as pd
from numba import njit, prange

from .angles import wrap_angle
from .integrate import TABLEAUX, make_stepper, pi_control
from .model import (
    N_SLEIGH_Q,
    N_WINDOW_Q,
    initial_state,
    invariants,
    n_state,
    n_total,
    pack_params,
    rhs,
)
from .params import System

_STEPPER = make_stepper(rhs)
rk_step = _STEPPER.rk_step
initial_step = _STEPPER.initial_step
dense_eval = _STEPPER.dense_eval

DEFAULT_METHOD = "dop853"
DEFAULT_RTOL = 1e-8
DEFAULT_ATOL = 1e-8
DEFAULT_MAX_STEPS = 2_000_000
DEFAULT_AVERAGE_PERIODS = 30

STATUS = {0: "ok", 1: "non-finite state", 2: "step size underflow", 3: "too many steps"}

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
def run_one(p, y0, n, t_end, t_avg, rtol, atol, max_steps, A, B, C, E, E3, order, err_order,
            dense, P, A_ext, C_ext, D, sample_t, traj, summ, final):
    """Integrate one trajectory to ``t_end``; averages over ``[t_avg, t_end]``.

    Writes sampled dynamical states into ``traj`` (rows = ``sample_t``), the summary fields
    into ``summ`` and the final dynamical state into ``final``. Returns the status code.
    """
    ny = n_total(n)
    ns = n_state(n)
    qs = ns
    s = B.shape[0]
    y = y0[:ny].copy()
    ynew = np.empty(ny)
    ytmp = np.empty(ny)
    yout = np.empty(ny)
    f0 = np.empty(ny)
    f1 = np.empty(ny)
    K = np.empty((s + 1, ny))
    Kx = np.empty((max(A_ext.shape[0], 1), ny))
    work = np.empty(4 * n)
    Kcoef = p[3]

    rhs(0.0, y, p, n, f0, work)
    nfev = 1
    P0x, P0y, E0, sc0 = invariants(y, p, n, work)  # work: trig of y0
    h = initial_step(0.0, y, f0, p, n, ns, err_order, rtol, atol, ytmp, f1, work)
    nfev += 1
    bad_start = not (h > 0.0)  # NaN: the initial state or its derivative is not finite
    t = 0.0
    in_window = t_avg <= 0.0
    nsamp = sample_t.shape[0]
    isamp = 0
    while isamp < nsamp and sample_t[isamp] <= 0.0:
        for j in range(ns):
            traj[isamp, j] = y[j]
        isamp += 1
    err_prev = 1e-4
    rejected = False
    status = 1 if bad_start else 0
    last_trial_nonfinite = False
    nsteps = 0
    nrej = 0
    res_mom2 = 0.0
    res_pow = 0.0
    res_con = 0.0
    pscale = sc0
    emax = abs(E0)
    flux = 0.0  # energy exchanged: sum over steps of |work done in the step|
    amp2 = 0.0
    for i in range(n):
        summ[i * N_SF + 5] = np.inf
        summ[i * N_SF + 6] = -np.inf
    if in_window:
        amp2 = y[0] * y[0] + y[1] * y[1]
        for i in range(n):
            summ[i * N_SF + 5] = y[4 + 5 * i]
            summ[i * N_SF + 6] = y[4 + 5 * i]
    while t < t_end and status == 0:
        target = t_end if in_window else t_avg
        hh = h
        land = False
        if t + hh >= target or t + 1.0000001 * hh >= target:
            hh = target - t
            land = True
        # the field reads only the dynamical states, so stages skip the quadratures
        err = rk_step(t, y, f0, hh, p, n, A, B, C, E, E3, K, ytmp, ynew, work, ns,
                      rtol, atol, ns)
        nfev += s
        last_trial_nonfinite = not (err == err) or err == np.inf
        if last_trial_nonfinite:  # NaN or inf in the trial step: shrink it
            err = 1e10
        accept, hnew = pi_control(err, err_prev, hh, rejected, err_order)
        if not accept:
            nrej += 1
            rejected = True
            h = hnew
            if not (h >= 1e-13 * max(1.0, abs(t))):  # NaN-safe
                status = 1 if last_trial_nonfinite else 2
                break
            continue
        ok = True
        for j in range(ny):
            if not math.isfinite(ynew[j]):
                ok = False
        if not ok:
            status = 1
            break
        tnew = target if land else t + hh
        # invariants at the new point (work still holds its trig from the FSAL evaluation):
        # momentum balance, power balance, constraint (slip velocity)
        Px, Py, En, sc = invariants(ynew, p, n, work)
        qg = qs + N_SLEIGH_Q * n
        dpx = Px - P0x + 2.0 * Kcoef * ynew[qg]
        dpy = Py - P0y + 2.0 * Kcoef * ynew[qg + 1]
        res_mom2 = max(res_mom2, dpx * dpx + dpy * dpy)  # squared: one sqrt at the end
        pscale = max(pscale, sc)
        res_pow = max(res_pow, abs(En - E0 - ynew[qg + 2]))
        emax = max(emax, abs(En))
        flux += abs(ynew[qg + 2] - y[qg + 2])
        for i in range(n):
            res_con = max(res_con, abs(ynew[qs + N_SLEIGH_Q * i + 5]))
        # samples from the method's dense output (never changes the step sequence)
        have_ext = False
        while isamp < nsamp and sample_t[isamp] <= tnew:
            x = (sample_t[isamp] - t) / hh
            have_ext = dense_eval(dense, P, A_ext, C_ext, D, t, hh, y, ynew, K, x, p, n,
                                  yout, ytmp, work, Kx, have_ext)
            for j in range(ns):
                traj[isamp, j] = yout[j]
            isamp += 1
        if have_ext:
            nfev += A_ext.shape[0]
        if in_window:
            # max |R| in the step from the quintic Hermite interpolant of (X, Y) (position,
            # velocity and acceleration at both ends: K[0] and K[s] hold the derivatives)
            amp2 = max(amp2, _max_r2_quintic(y[0], y[2], K[0, 2], ynew[0], ynew[2], K[s, 2],
                                             y[1], y[3], K[0, 3], ynew[1], ynew[3], K[s, 3],
                                             hh))
            for i in range(n):
                k = 4 + 5 * i
                lo, hi = _cubic_extrema(y[k], K[0, k], ynew[k], K[s, k], hh)
                summ[i * N_SF + 5] = min(summ[i * N_SF + 5], lo)
                summ[i * N_SF + 6] = max(summ[i * N_SF + 6], hi)
        y, ynew = ynew, y  # swap buffers instead of copying
        for j in range(ny):
            f0[j] = K[s, j]
        t = tnew
        nsteps += 1
        err_prev = max(err, 1e-4)
        rejected = False
        h = hnew
        if land and not in_window:
            in_window = True
            for i in range(n):
                for k in range(N_WINDOW_Q):
                    y[qs + N_SLEIGH_Q * i + k] = 0.0
                summ[i * N_SF + 5] = y[4 + 5 * i]
                summ[i * N_SF + 6] = y[4 + 5 * i]
            amp2 = y[0] * y[0] + y[1] * y[1]
        if nsteps >= max_steps and t < t_end:
            status = 3
            break
    tw = t - t_avg if t_avg > 0.0 else t
    if tw <= 0.0:
        tw = np.nan
    for i in range(n):
        q = qs + N_SLEIGH_Q * i
        for k in range(N_WINDOW_Q):
            summ[i * N_SF + k] = y[q + k] / tw if in_window else np.nan
    g = N_SF * n
    res_mom = math.sqrt(res_mom2)
    summ[g] = math.sqrt(amp2) if in_window else np.nan
    summ[g + 1] = res_mom / pscale if pscale > 0 else res_mom
    escale = emax + flux  # relative to the energy present plus the energy exchanged
    summ[g + 2] = res_pow / escale if escale > 0 else res_pow
    summ[g + 3] = res_con
    summ[g + 4] = res_mom
    summ[g + 5] = res_pow
    summ[g + 6] = nsteps
    summ[g + 7] = nrej
    summ[g + 8] = nfev
    summ[g + 9] = t
    for j in range(ns):
        final[j] = y[j]
    return status


@njit(cache=True, parallel=True)
def run_batch(Pm, Y0, Ns, t_end, t_avg, rtol, atol, max_steps, A, B, C, E, E3, order,
              err_order, dense, P, A_ext, C_ext, D, sample_t, traj, summ, final, status):
    """``run_one`` for every row, in parallel. Rows are independent: no shared state."""
    for k in prange(Pm.shape[0]):
        status[k] = run_one(Pm[k], Y0[k], Ns[k], t_end, t_avg[k], rtol, atol, max_steps, A, B,
                            C, E, E3, order, err_order, dense, P, A_ext, C_ext, D, sample_t,
                            traj[k], summ[k], final[k])


# ---------------------------------------------------------------------------------------------
@dataclass
class EnsembleResult:
    """Raw arrays of a batch; :meth:`table` gives one row per trajectory."""

    systems: list[System]
    summary: np.ndarray  # (ntraj, N_SF n_max + N_GF)
    status: np.ndarray  # (ntraj,)
    final: np.ndarray  # (ntraj, n_state(n_max))
    sample_t: np.ndarray
    traj: np.ndarray | None  # (ntraj, nsamp, n_state(n_max)) or None
    t_end: float
    t_avg: np.ndarray
    method: str
    rtol: float
    atol: float

    def row(self, k: int) -> dict:
        """Summary of trajectory ``k`` as a flat dict (per-sleigh fields with 1-based suffixes)."""
        sysk = self.systems[k]
        n = sysk.n
        s = self.summary[k]
        d: dict = {"n_sleighs": n, "model": sysk.model, "status": STATUS[int(self.status[k])]}
        for i in range(n):
            for f, name in enumerate(SLEIGH_FIELDS):
                d[f"{name}_{i + 1}"] = float(s[N_SF * i + f])
        for f, name in enumerate(GLOBAL_FIELDS):
            v = float(s[N_SF * n + f])
            d[name] = int(v) if name in ("n_steps", "n_rejected", "n_fev") else v
        if n >= 2:
            d["heading_difference"] = wrap_angle(d["thetabar_2"] - d["thetabar_1"])
        if d["status"] != "ok":  # a run that stopped early has no averages or residuals
            for key in list(d):
                if key.split("_")[0] in ("ubar", "omegabar", "thetabar", "u2bar",
                                         "omega2bar", "umin", "umax") or key.startswith("res_") \
                        or key in ("platform_amplitude", "heading_difference"):
                    d[key] = math.nan
        if sysk.model == "fixed":  # the ground takes up momentum: no balance to check
            d["res_momentum"] = math.nan
            d["res_momentum_abs"] = math.nan
        d["average_window_start"] = float(self.t_avg[k])
        return d

    def table(self) -> pd.DataFrame:
        return pd.DataFrame([self.row(k) for k in range(len(self.systems))])


def average_window_start(system: System, t_end: float, average_periods: int) -> float:
    """Start of the last ``average_periods`` whole forcing periods before ``t_end``."""
    if isinstance(average_periods, bool) or int(average_periods) != average_periods \
            or average_periods < 1:
        raise ValueError(f"`average_periods` must be an integer >= 1, got {average_periods!r}")
    t_avg = t_end - average_periods * system.period
    if t_avg < -1e-12 * t_end:
        most = int(t_end // system.period)
        allowed = (f"at most {most} periods, or t_end >= {average_periods * system.period:.6g} s"
                   if most >= 1 else f"t_end >= {average_periods * system.period:.6g} s")
        raise ValueError(
            f"`average_periods` = {average_periods} periods of {system.period:.6g} s do not fit "
            f"in t_end = {t_end:g} s; allowed: {allowed}"
        )
    return max(t_avg, 0.0)


def check_run_options(t_end, rtol, atol, method, max_steps) -> None:
    for name, v in (("t_end", t_end), ("rtol", rtol), ("atol", atol)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"`{name}` must be a finite number > 0, got {v!r}")
    if t_end <= 0:
        raise ValueError(f"`t_end` must be > 0, got {t_end:g}")
    if rtol <= 0 or rtol >= 1:
        raise ValueError(f"`rtol` must be in (0, 1), got {rtol:g}")
    if atol <= 0:
        raise ValueError(f"`atol` must be > 0, got {atol:g}")
    if method not in TABLEAUX:
        raise ValueError(f"`method` must be one of {', '.join(TABLEAUX)}; got {method!r}")
    if isinstance(max_steps, bool) or int(max_steps) != max_steps or max_steps < 1:
        raise ValueError(f"`max_steps` must be an integer >= 1, got {max_steps!r}")


def run_ensemble(
    systems: Sequence[System],
    t_end: float = 1000.0,
    *,
    average_periods: int = DEFAULT_AVERAGE_PERIODS,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    method: str = DEFAULT_METHOD,
    max_steps: int = DEFAULT_MAX_STEPS,
    sample_interval: float | None = None,
    threads: int | None = None,
) -> EnsembleResult:
    """Integrate every system in ``systems``; one summary row each.

    Parameters
    ----------
    systems
        :class:`System` objects; they may differ in any parameter, the number of sleighs and the
        equation set.
    t_end
        Duration of every run [s].
    average_periods
        Averages are taken over the last this-many whole forcing periods.
    rtol, atol, method, max_steps
        Integrator options (``method`` one of ``dopri5``, ``dop853``).
    sample_interval
        Keep sampled trajectories at this interval [s] (dense output); ``None`` keeps none.
    threads
        Number of threads (default: all cores, or ``NUMBA_NUM_THREADS``).
    """
    systems = list(systems)
    if not systems:
        raise ValueError("`systems` must hold at least one System")
    check_run_options(t_end, rtol, atol, method, max_steps)
    tab = TABLEAUX[method]
    n_max = max(s.n for s in systems)
    ntraj = len(systems)
    Pm = np.stack([pack_params(s, n_max) for s in systems])
    Y0 = np.stack([initial_state(s, n_max) for s in systems])
    Ns = np.array([s.n for s in systems], dtype=np.int64)
    t_avg = np.array([average_window_start(s, t_end, average_periods) for s in systems])
    if sample_interval is not None:
        if not (isinstance(sample_interval, (int, float)) and math.isfinite(sample_interval)
                and sample_interval > 0):
            raise ValueError(f"`sample_interval` must be a number > 0, got {sample_interval!r}")
        nsamp = int(math.floor(t_end / sample_interval + 1e-9)) + 1
        if nsamp * ntraj * n_state(n_max) > 2e8:  # 1.6 GB of float64 samples
            raise ValueError(
                f"`sample_interval` = {sample_interval:g} s gives {nsamp:,} samples per "
                f"trajectory ({ntraj} trajectories): more than 2e8 values; allowed: a larger "
                "interval or a shorter run")
        # clipped: arange(n) * dt can overshoot t_end by an ulp and lose the last sample
        sample_t = np.minimum(np.arange(nsamp) * float(sample_interval), float(t_end))
    else:
        sample_t = np.zeros(0)
    nsd = n_state(n_max)
    traj = np.full((ntraj, len(sample_t), nsd), np.nan)
    summ = np.full((ntraj, N_SF * n_max + N_GF), np.nan)
    final = np.full((ntraj, nsd), np.nan)
    status = np.zeros(ntraj, dtype=np.int64)
    old = numba.get_num_threads()
    try:
        if threads is not None:
            if int(threads) < 1:
                raise ValueError(f"`threads` must be >= 1, got {threads!r}")
            numba.set_num_threads(min(int(threads), numba.config.NUMBA_NUM_THREADS))
        run_batch(Pm, Y0, Ns, float(t_end), t_avg, float(rtol), float(atol), int(max_steps),
                  tab.A, tab.B, tab.C, tab.E, tab.E3, tab.order, tab.error_order, tab.dense,
                  tab.P, tab.A_ext, tab.C_ext, tab.D, sample_t, traj, summ, final, status)
    finally:
        numba.set_num_threads(old)
    return EnsembleResult(systems, summ, status, final, sample_t,
                          traj if len(sample_t) else None, float(t_end), t_avg, method,
                          float(rtol), float(atol))


def default_threads() -> int:
    return int(os.environ.get("NUMBA_NUM_THREADS", numba.config.NUMBA_NUM_THREADS))
