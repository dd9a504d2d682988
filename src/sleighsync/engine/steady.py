"""The steady-state certificate: how far a run's window averages still are from their limits.

The equations are invariant under a rotation of the plane (every heading and the platform's
displacement together), so a steady state is periodic up to a rotation: one forcing period
later the state equals the rotated state, by a fixed angle ``alpha`` per period (0 for locked
headings). The runner samples the state every ``m`` forcing periods (a *block*,
:func:`block_periods`: ``m`` divides the window's ``N`` periods, at most 5, so that sampling
costs a few per cent of a run) on the grid ``t_avg + k m T``, which holds the averaging
window's ends, from the method's dense output, which never changes a step. It hands each
sample to :func:`record_strobe`, which keeps, per lane,

* ``e_k``: the distance of consecutive samples modulo the rotation (``alpha_k`` = the mean
  heading increment; the platform's displacement and velocity are rotated by it), as
  ``log e_k`` in a ring of the last ``M_FIT`` samples, with its noise floor
  ``FLOOR_FACTOR (atol + rtol |r|)`` (the integrator cannot resolve less);
* ``a_k``: each sleigh's mean forward speed over block ``k`` (from the quadrature of ``u``),
  and its change ``Delta_k = a_{k+1} - a_k``.

Since ``a_k - a_oo = -sum_{j >= k} Delta_j``, the mean of a window of ``B`` blocks
(``a_0 .. a_{B-1}``) differs from its limit by exactly
``-(1/B) sum_{j=0}^{B-2} (j + 1) Delta_j - sum_{j >= B-1} Delta_j``. The first sum is the
window's own, accumulated on the fly (signed: changes that are only integration noise cancel
in it as they do in the mean); the tail beyond the last sample is extrapolated: if the approach
to the orbit is geometric with rate ``rho`` per block (the slowest Floquet multiplier's modulus
to the power ``m``), it is at most ``max|Delta_recent| rho / (1 - rho)`` (``Delta_recent`` the
last ``N_DHIST`` changes, so that an oscillating decay is not caught at a zero). The
certificate (:func:`certificate`) is::

    residual = |(1/B) sum_{j=0}^{B-2} (j + 1) Delta_j|  +  tail

the largest over the sleighs, in m/s. ``rho`` is the least-squares slope of ``log e_k`` over
the samples above the noise floor (:func:`decay_rate`). Once the samples sink into the floor
the changes left are mostly the integration's noise (measured: 1e-10 to 1e-9 m/s per period
at rtol = atol = 1e-8, because the step sequence is not periodic), which no geometric
amplification applies to: the tail is then the part of the recent changes that a transient of
the recent size could make (``e_recent`` times the ratio of change to distance last seen
clearly above the floor), extrapolated at the rate last fitted, plus the window mean's
standard error under the noise, ``max|Delta_recent| / sqrt(B)`` (that alone when no rate
could ever be fitted: a decay too fast to see); a fitted ``rho >= RHO_NO_DECAY`` above the
floor means no geometric decay (quasi-periodic or chaotic motion, or a decay too slow to
certify), which is reported as such and never as converged.

Per-lane storage: a :class:`Strobes` record, one entry per lane in each of its arrays. The
functions that take one are compiled into their caller (``register_jitable``, as in
:mod:`._runner`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from ._jitcache import njit  # numba.njit, the cache stamped with the sources
from .layout import (
    FIXED,
    N_SLEIGH_Q,
    N_SLEIGH_R,
    N_SLEIGH_Y,
    P_MODEL,
    Q_U,
    R_SLEIGH,
    S_TH,
    S_U,
    S_W,
    Y_SLEIGH,
    Y_X,
    Y_XD,
    Y_Y,
    Y_YD,
)

M_FIT = 24  # samples in the decay-rate fit
MAX_BLOCK = 5  # forcing periods per sample at most
M_MIN = 6  # strobes above the noise floor needed for a fitted rate
N_DHIST = 4  # recent block-mean changes kept (the tail's amplitude is their largest)
FLOOR_FACTOR = 1.0  # noise floor of e: this many times (atol + rtol |r|); measured floors are
#                    0.1-0.3 times that at rtol = atol = 1e-8, and the floor must stay low:
#                    a slow decay has to be followed down to e ~ 1e-7 to certify 1e-8 m/s
RHO_NO_DECAY = 0.999  # a fitted rate at least this, above the floor: no geometric decay
CHECK_MARGIN = 0.5  # run-until-steady opens its window once the tail is this fraction of tol
CLEAN_LOG = math.log(10.0)  # a distance 10x its floor: the block means' change is transient

# steady-state classes (the summary's ``steady_class``)
SC_GEOMETRIC = 0  # geometric decay measured, or the noise floor reached: the residual applies
SC_NO_DECAY = 1  # no geometric decay above the noise floor: not (yet) a periodic state
SC_TOO_SHORT = 2  # fewer window blocks or samples than a certificate needs
STEADY_CLASSES = {SC_GEOMETRIC: "geometric", SC_NO_DECAY: "no decay", SC_TOO_SHORT: "too short"}



class Strobes(NamedTuple):
    """The stroboscopic grid and the certificate's memory, per lane (one column or entry per
    lane in every array; :func:`make_strobes`)."""

    prev: np.ndarray
    """``(strobe_rows(n), L)``: the previous sample's reduced state, each sleigh's quadrature
    of ``u`` there, its last block mean ``a``, the window sum and the last ``N_DHIST``
    changes (:func:`strobe_rows`)."""
    log_e: np.ndarray
    """``(M_FIT, L)``: ring of ``log e`` of the last samples."""
    log_floor: np.ndarray
    """``(M_FIT, L)``: ring of their noise floors' ``log``."""
    count: np.ndarray
    """Distances recorded (int)."""
    win_blocks: np.ndarray
    """Blocks of the window completed (int)."""
    windows: np.ndarray
    """Windows opened (int)."""
    next_j: np.ndarray
    """Grid index of the next sample (int)."""
    block_m: np.ndarray
    """Forcing periods per sample (int, :func:`block_periods`)."""
    n_blocks: np.ndarray
    """Samples per window (int)."""
    anchor: np.ndarray
    """The grid's anchor: sample ``j`` is at ``anchor + j block``."""
    block: np.ndarray
    """The grid's spacing in seconds, ``block_m`` forcing periods."""
    drift: np.ndarray
    """The last rotation per block."""
    rho: np.ndarray
    """The last decay rate per block fitted above the noise floor."""
    cratio: np.ndarray
    """The change of the block means per unit distance then."""


@register_jitable
def make_strobes(n, lanes):
    """A zeroed :class:`Strobes` for ``lanes`` lanes of ``n`` sleighs."""
    return Strobes(np.zeros((strobe_rows(n), lanes)), np.zeros((M_FIT, lanes)),
                   np.zeros((M_FIT, lanes)), np.zeros(lanes, np.int64),
                   np.zeros(lanes, np.int64), np.zeros(lanes, np.int64),
                   np.zeros(lanes, np.int64), np.zeros(lanes, np.int64),
                   np.zeros(lanes, np.int64), np.zeros(lanes), np.zeros(lanes),
                   np.zeros(lanes), np.zeros(lanes), np.zeros(lanes))


@njit(cache=True)
def block_periods(n_avg):
    """Forcing periods per sample: the largest divisor ``m <= MAX_BLOCK`` of the window's
    ``n_avg`` periods that leaves at least three blocks in it (1 if none does)."""
    for m in range(MAX_BLOCK, 1, -1):
        if n_avg % m == 0 and n_avg // m >= 3:
            return m
    return 1


@njit(cache=True)
def strobe_rows(n):
    """Rows of :attr:`Strobes.prev` for ``n`` sleighs."""
    return R_SLEIGH + N_SLEIGH_R * n + (3 + N_DHIST) * n


@njit(cache=True)
def _sr_q(n):  # first row: each sleigh's quadrature of u at the previous sample
    return R_SLEIGH + N_SLEIGH_R * n


@njit(cache=True)
def _sr_a(n):  # each sleigh's mean u over the last whole block (NaN: none yet)
    return R_SLEIGH + N_SLEIGH_R * n + n


@njit(cache=True)
def _sr_s(n):  # each sleigh's window sum of (j + 1) Delta_j (signed)
    return R_SLEIGH + N_SLEIGH_R * n + 2 * n


@njit(cache=True)
def _sr_d(n):  # N_DHIST rows of n: the last |Delta| of each sleigh (ring by strobe count)
    return R_SLEIGH + N_SLEIGH_R * n + 3 * n


@register_jitable
def reset_strobes(st, l, n):
    """A new trajectory in lane ``l``: no sample yet."""
    sr = st.prev
    for j in range(sr.shape[0]):
        sr[j, l] = np.nan
    for i in range(n):
        sr[_sr_s(n) + i, l] = 0.0
    st.count[l] = 0
    st.win_blocks[l] = 0
    st.drift[l] = np.nan
    st.rho[l] = np.nan
    st.cratio[l] = np.nan


@register_jitable
def window_opened(st, l, n):
    """The window's quadratures restart at this sample: its ``int u`` is 0 from here, and the
    window's sum and block count start afresh."""
    for i in range(n):
        st.prev[_sr_q(n) + i, l] = 0.0
        st.prev[_sr_s(n) + i, l] = 0.0
    st.win_blocks[l] = 0


@register_jitable
def record_strobe(st, l, n, ys, p, in_window, rtol, atol):
    """Take the full state ``ys`` at a sample time (``st.block[l]`` seconds after the
    previous)."""
    sr = st.prev
    el = st.log_e
    ef = st.log_floor
    block = st.block[l]
    qs = Y_SLEIGH + N_SLEIGH_Y * n
    fixed = int(p[P_MODEL]) == FIXED
    first = math.isnan(sr[_sr_q(n), l])
    if not first:
        # the rotation per block: the mean heading increment (fixed ground: every heading on
        # its own, so each increment is removed separately)
        alpha = 0.0
        for i in range(n):
            k = Y_SLEIGH + N_SLEIGH_Y * i + S_TH
            alpha += ys[k] - sr[R_SLEIGH + N_SLEIGH_R * i + S_TH, l]
        alpha /= n
        st.drift[l] = alpha
        c = math.cos(alpha)
        s = math.sin(alpha)
        e = 0.0
        scale = 0.0
        if not fixed:
            for a, b in ((Y_X, Y_Y), (Y_XD, Y_YD)):
                xa = sr[a, l]
                xb = sr[b, l]
                e = max(e, abs(ys[a] - (c * xa - s * xb)), abs(ys[b] - (s * xa + c * xb)))
                scale = max(scale, abs(ys[a]), abs(ys[b]))
        for i in range(n):
            k = Y_SLEIGH + N_SLEIGH_Y * i
            r = R_SLEIGH + N_SLEIGH_R * i
            dth = ys[k + S_TH] - sr[r + S_TH, l]
            e = max(e, abs(ys[k + S_U] - sr[r + S_U, l]), abs(ys[k + S_W] - sr[r + S_W, l]),
                    0.0 if fixed else abs(dth - alpha))
            scale = max(scale, abs(ys[k + S_U]), abs(ys[k + S_W]), abs(ys[k + S_TH]))
        m = st.count[l] % M_FIT
        el[m, l] = math.log(max(e, 1e-300))
        ef[m, l] = math.log(FLOOR_FACTOR * (atol + rtol * scale))
        st.count[l] += 1

        if in_window:
            st.win_blocks[l] += 1
        cwin = st.win_blocks[l]
        for i in range(n):
            qu = ys[qs + N_SLEIGH_Q * i + Q_U]
            a_new = (qu - sr[_sr_q(n) + i, l]) / block
            a_old = sr[_sr_a(n) + i, l]
            if not math.isnan(a_old):
                d = a_new - a_old
                sr[_sr_d(n) + (st.count[l] % N_DHIST) * n + i, l] = abs(d)
                if in_window and cwin >= 2:  # Delta_j with j = cwin - 2 inside the window
                    sr[_sr_s(n) + i, l] += (cwin - 1) * d
            sr[_sr_a(n) + i, l] = a_new
        rho, _ = decay_rate(st, l)
        if not math.isnan(rho) and el[m, l] > ef[m, l]:
            st.rho[l] = rho  # kept while the samples sink into the floor
            if el[m, l] > ef[m, l] + CLEAN_LOG:
                # how much the block means change per unit of distance, while the change is
                # clearly the transient's (to bound the transient once hidden in the floor)
                dmax = 0.0
                for i in range(n):
                    dmax = max(dmax, abs(sr[_sr_d(n) + (st.count[l] % N_DHIST) * n + i, l]))
                st.cratio[l] = dmax / max(e, 1e-300)
    for j in range(R_SLEIGH):
        sr[j, l] = ys[j] if not fixed else 0.0
    for i in range(n):
        k = Y_SLEIGH + N_SLEIGH_Y * i
        r = R_SLEIGH + N_SLEIGH_R * i
        sr[r + S_U, l] = ys[k + S_U]
        sr[r + S_W, l] = ys[k + S_W]
        sr[r + S_TH, l] = ys[k + S_TH]
        sr[_sr_q(n) + i, l] = ys[qs + N_SLEIGH_Q * i + Q_U]


@register_jitable
def decay_rate(st, l):
    """``(rho, n_above)``: the geometric rate fitted to the samples above the noise floor among
    the last ``M_FIT`` (NaN with fewer than ``M_MIN`` of them: the floor is reached)."""
    el = st.log_e
    ef = st.log_floor
    m = min(st.count[l], M_FIT)
    last = st.count[l]
    sx = 0.0
    sy = 0.0
    sxx = 0.0
    sxy = 0.0
    cnt = 0
    for j in range(m):
        kk = last - m + j  # strobe index, oldest first
        slot = kk % M_FIT
        if el[slot, l] > ef[slot, l]:
            x = float(j)
            y = el[slot, l]
            sx += x
            sy += y
            sxx += x * x
            sxy += x * y
            cnt += 1
    if cnt < M_MIN:
        return np.nan, cnt
    den = cnt * sxx - sx * sx
    if den <= 0.0:
        return np.nan, cnt
    return math.exp((cnt * sxy - sx * sy) / den), cnt


@register_jitable
def _recent_change(st, l, n, i):
    d = 0.0
    for h in range(min(N_DHIST, st.count[l])):
        v = st.prev[_sr_d(n) + h * n + i, l]
        if v == v:
            d = max(d, v)
    return d


@register_jitable
def _tail(st, l, n, i):
    """``(tail [m/s], class, rho)`` of sleigh ``i``: the bound on the changes of its block mean
    beyond the latest sample (see the module docstring)."""
    now, _ = decay_rate(st, l)
    d = _recent_change(st, l, n, i)
    se = d / math.sqrt(st.n_blocks[l])  # the window mean's standard error under such noise
    if not math.isnan(now):
        if now >= RHO_NO_DECAY:
            return 0.0, SC_NO_DECAY, now  # no tail to extrapolate: the window's own movement
        return d * now / (1.0 - now), SC_GEOMETRIC, now  # the decay is visible: extrapolate it
    rho = st.rho[l]
    if math.isnan(rho):
        return se, SC_GEOMETRIC, rho  # never seen above the floor: a decay too fast to see
    # below the floor: the transient is at most the recent distances (noise included) times
    # the ratio of change to distance last seen clearly above the floor, still decaying at the
    # rate last fitted; the rest of the changes is noise
    e_recent = 0.0
    for h in range(1, min(N_DHIST, st.count[l]) + 1):
        e_recent = max(e_recent, math.exp(st.log_e[(st.count[l] - h) % M_FIT, l]))
    d_transient = min(d, st.cratio[l] * e_recent)
    return d_transient * rho / (1.0 - rho) + se, SC_GEOMETRIC, rho


@register_jitable
def certificate(st, l, n):
    """``(residual [m/s], steady class, rho per block)`` of the window of ``st.n_blocks[l]``
    blocks that has just ended (see the module docstring)."""
    n_blocks = st.n_blocks[l]
    if st.win_blocks[l] < min(3, n_blocks) or st.count[l] < M_MIN:
        return np.nan, SC_TOO_SHORT, st.rho[l]
    res = 0.0
    cls = SC_GEOMETRIC
    rho = np.nan
    for i in range(n):
        tail, cls, rho = _tail(st, l, n, i)
        res = max(res, abs(st.prev[_sr_s(n) + i, l]) / n_blocks + tail)
    return res, cls, rho


@register_jitable
def settled_before_window(st, l, n, tol):
    """Run until steady: True when the tail beyond the latest sample is at most
    ``CHECK_MARGIN tol`` for every sleigh (the window may open at the next sample)."""
    if st.count[l] < M_MIN + 1:
        return False
    for i in range(n):
        tail, cls, _ = _tail(st, l, n, i)
        if cls != SC_GEOMETRIC or not (_recent_change(st, l, n, i) + tail
                                     <= CHECK_MARGIN * tol):
            return False
    return True
