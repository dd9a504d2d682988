"""One stepper and one controller for explicit embedded Runge-Kutta methods.

A method is a tableau (:mod:`.tableaux`); the compiled :func:`rk_step` takes any of them, and
:func:`pi_control` is the single step-size controller. :func:`make_stepper` binds the stepper
to a compiled vector field ``fun(t, y, p, n, dy, work)``, so the same code serves the model,
the variational equations and the tests.

Conventions (as Hairer-Norsett-Wanner and SciPy): the error norm is the RMS over the
error-controlled components of ``err_j / (atol + rtol * max(|y_j|, |y_new_j|))``; a step is
accepted when the norm is <= 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._jitcache import njit  # numba.njit, the cache stamped with the sources
from ._vec import lane_ops
from .tableaux import DENSE_POLYNOMIAL

# ---------------------------------------------------------------------------------------------
# The step-size controller: Gustafsson's PI controller with Hairer's DOPRI5 constants, for every
# method and every caller (the batch runner, the variational flow). Numba freezes these module
# constants into the compiled code.
SAFETY = 0.9  # fraction of the optimal step factor actually taken
"""The fraction of the optimal step factor actually taken."""
MIN_FACTOR = 0.2  # minimum allowed decrease in a step size
"""The smallest factor by which one step may shrink the step size."""
MAX_FACTOR = 10.0  # maximum allowed increase in a step size
"""The largest factor by which one step may grow the step size."""
PI_BETA = 0.04  # weight of the previous error; the current one has 1/q - 0.75 PI_BETA
"""The PI controller's weight of the previous error (the current one has ``1/q - 0.75 PI_BETA``)."""
ERR_FLOOR = 1e-4  # the previous error is taken as at least this (and as this before step one)
"""The previous error is taken as at least this (and as this before the first step)."""
NONFINITE_ERR = 1e10  # error given to a trial step whose estimate is NaN or inf: shrink hard
"""The error given to a trial step whose estimate is NaN or inf, so that it shrinks hard."""
LANDING_SLACK = 1.0000001  # a step that ends within this factor of a target lands on it
"""A step that would end within this factor of a target time lands on it."""
MIN_STEP_REL = 1e-13  # a step smaller than this times max(1, |t|) is an underflow
"""A step smaller than this times ``max(1, |t|)`` is an underflow (the run stops)."""


@njit(cache=True)
def pi_control(err, err_prev, h, rejected_before, error_order):
    """PI step-size controller (Gustafsson), with Hairer's DOPRI5 constants for every method.

    ``PI_BETA`` = 0.04, ``SAFETY`` 0.9, step factor in [``MIN_FACTOR``, ``MAX_FACTOR``];
    measured better than the pure I controller (beta = 0, Hairer's DOP853 default) on the
    sleigh problems, which gave three times the rejections (``docs/performance.md``).

    Returns ``(accept, h_next)``. After a rejection the step may not grow.
    """
    q = error_order + 1.0
    alpha = 1.0 / q - 0.75 * PI_BETA
    if err <= 1.0:
        if err == 0.0:
            fac = MAX_FACTOR
        else:
            fac = SAFETY * err ** (-alpha) * err_prev ** PI_BETA
        fac = min(MAX_FACTOR, max(MIN_FACTOR, fac))
        if rejected_before:
            fac = min(1.0, fac)
        return True, h * fac
    fac = max(MIN_FACTOR, SAFETY * err ** (-1.0 / q))
    return False, h * fac


@njit(cache=True)
def landing(t, h, target):
    """``(step, lands)``: the step to try from ``t`` towards ``target``. A step that would end
    within ``LANDING_SLACK`` of the target is stretched or cut to land on it exactly.

    The rule after a landing, the same for every caller: the next step is the controller's
    proposal from the landing step itself (``pi_control``'s ``h_next``)."""
    if t + LANDING_SLACK * h >= target:
        return target - t, True
    return h, False


@njit(cache=True)
def trial_error(err):
    """The error norm to control with: ``NONFINITE_ERR`` when the estimate is NaN or inf."""
    if not (err == err) or err == np.inf:
        return NONFINITE_ERR
    return err


@njit(cache=True)
def step_underflow(h, t):
    """True when the step ``h`` has shrunk below ``MIN_STEP_REL * max(1, |t|)`` (or is NaN)."""
    return not (h >= MIN_STEP_REL * max(1.0, abs(t)))


@njit(cache=True)
def next_err_prev(err):
    """The previous-error memory of the controller after an accepted step."""
    return max(err, ERR_FLOOR)


@dataclass(frozen=True)
class Stepper:
    """Compiled stepper, starting-step rule and dense output bound to one vector field."""

    rk_step: object
    initial_step: object
    dense_eval: object


def make_stepper(fun) -> Stepper:
    """Compile the stepper for the vector field ``fun(t, y, p, n, dy, work)``.

    The field is bound at compile time (a closure) rather than passed as an argument: Numba
    then calls it directly and can cache the result on disk; its cache key includes the
    closure's contents, so steppers for different fields never collide.
    """

    @njit(cache=True, fastmath={"contract"})  # FMA: deterministic, ~2% faster
    def rk_step(t, y, f0, h, p, n, tab, K, ytmp, ynew, work, n_err, rtol, atol, n_feed):
        """One step of size ``h`` from ``(t, y)`` with ``f0 = f(t, y)`` by the method ``tab``
        (a :class:`~sleighsync.engine.tableaux.Tableau`).

        Only the first ``n_feed`` components of the stage values are formed: the rest
        (quadratures, positions) must not be read by the field, and are needed only in
        ``ynew``. For the sleigh model this halves the stage arithmetic.

        Fills the stage derivatives ``K`` (row s is ``f(t + h, ynew)``, the FSAL stage) and
        ``ynew``.
        Returns the scaled RMS error norm over the first ``n_err`` components.
        """
        A, B, C, E, E3 = tab.A, tab.B, tab.C, tab.E, tab.E3
        s = B.shape[0]
        ny = y.shape[0]
        for j in range(ny):
            K[0, j] = f0[j]
        # k-outer loops run over contiguous rows of K (vectorisable); zero coefficients are
        # skipped (DOP853's A is sparse). The sums keep the order k = 0, 1, ... as written.
        for i in range(1, s):
            for j in range(n_feed):
                ytmp[j] = 0.0
            for k in range(i):
                a = A[i, k]
                if a != 0.0:
                    for j in range(n_feed):
                        ytmp[j] += a * K[k, j]
            for j in range(n_feed):
                ytmp[j] = y[j] + h * ytmp[j]
            fun(t + C[i] * h, ytmp, p, n, K[i], work)
        for j in range(ny):
            ynew[j] = 0.0
        for k in range(s):
            bk = B[k]
            if bk != 0.0:
                for j in range(ny):
                    ynew[j] += bk * K[k, j]
        for j in range(ny):
            ynew[j] = y[j] + h * ynew[j]
        fun(t + h, ynew, p, n, K[s], work)
        use3 = E3[0] != 0.0 or E3[s] != 0.0 or E3[s - 1] != 0.0
        e5 = 0.0
        e3 = 0.0
        for j in range(n_err):
            sc = atol + rtol * max(abs(y[j]), abs(ynew[j]))
            acc5 = 0.0
            acc3 = 0.0
            for k in range(s + 1):
                acc5 += E[k] * K[k, j]
                if use3:
                    acc3 += E3[k] * K[k, j]
            acc5 /= sc
            e5 += acc5 * acc5
            if use3:
                acc3 /= sc
                e3 += acc3 * acc3
        if use3:
            if e5 == 0.0 and e3 == 0.0:
                return 0.0
            return abs(h) * e5 / np.sqrt((e5 + 0.01 * e3) * n_err)
        return abs(h) * np.sqrt(e5 / n_err)


    @njit(cache=True)
    def initial_step(t, y, f0, p, n, n_err, order, rtol, atol, ytmp, f1, work):
        """Hairer's starting step (as SciPy's ``select_initial_step``): one extra evaluation.

        ``order`` is the error estimator's order (4 for DOPRI5, 7 for DOP853), as in SciPy and
        Hairer's ``IORD``. Returns NaN when the state or its derivative is not finite.
        """
        d0 = 0.0
        d1 = 0.0
        for j in range(n_err):
            sc = atol + rtol * abs(y[j])
            d0 += (y[j] / sc) ** 2
            d1 += (f0[j] / sc) ** 2
        d0 = np.sqrt(d0 / n_err)
        d1 = np.sqrt(d1 / n_err)
        if not (np.isfinite(d0) and np.isfinite(d1)):
            return np.nan
        h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        if not (h0 > 0.0):  # d0/d1 underflowed: fall back to a tiny probe step
            h0 = 1e-6
        for j in range(y.shape[0]):
            ytmp[j] = y[j] + h0 * f0[j]
        fun(t + h0, ytmp, p, n, f1, work)
        d2 = 0.0
        for j in range(n_err):
            sc = atol + rtol * abs(y[j])
            d2 += ((f1[j] - f0[j]) / sc) ** 2
        d2 = np.sqrt(d2 / n_err) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** (1.0 / (order + 1))
        h = min(100 * h0, h1)
        return h if np.isfinite(h) else np.nan


    @njit(cache=True)
    def dense_eval(tab, t, h, y, ynew, K, x, p, n, out, ytmp, work, Kx, have_ext):
        """Dense output at ``t + x h`` for ``x`` in [0, 1] into ``out``.

        ``tab.dense == DENSE_POLYNOMIAL``: ``y + h sum_k K_k sum_r P[k, r] x^(r+1)``;
        ``DENSE_EXTRA_STAGES``: DOP853's 7th-order interpolant; its 3 extra stages are evaluated
        into ``Kx`` once per step (when ``have_ext`` is False) and the function returns True so
        the caller can reuse them.
        """
        P, A_ext, C_ext, D = tab.P, tab.A_ext, tab.C_ext, tab.D
        ny = y.shape[0]
        if tab.dense == DENSE_POLYNOMIAL:
            s1 = P.shape[0]
            q = P.shape[1]
            for j in range(ny):
                acc = 0.0
                for k in range(s1):
                    pk = 0.0
                    xp = x
                    for r in range(q):
                        pk += P[k, r] * xp
                        xp *= x
                    acc += K[k, j] * pk
                out[j] = y[j] + h * acc
            return have_ext
        s1 = K.shape[0]  # s + 1 stages
        if not have_ext:
            for e in range(A_ext.shape[0]):
                for j in range(ny):
                    acc = 0.0
                    for k in range(s1):
                        acc += A_ext[e, k] * K[k, j]
                    for k in range(e):
                        acc += A_ext[e, s1 + k] * Kx[k, j]
                    ytmp[j] = y[j] + h * acc
                fun(t + C_ext[e] * h, ytmp, p, n, Kx[e], work)
        nd = D.shape[0]
        for j in range(ny):
            dlt = ynew[j] - y[j]
            f_old = K[0, j]
            f_new = K[s1 - 1, j]
            # F[0..3+nd]: the interpolant's coefficients (Hairer's CONTD8)
            F0 = dlt
            F1 = h * f_old - dlt
            F2 = 2.0 * dlt - h * (f_new + f_old)
            # Horner-like evaluation of y + F0 x + F1 x(1-x) + F2 x^2(1-x) + ... alternating
            acc = 0.0
            for r in range(nd - 1, -1, -1):
                v = 0.0
                for k in range(s1):
                    v += D[r, k] * K[k, j]
                for k in range(Kx.shape[0]):
                    v += D[r, s1 + k] * Kx[k, j]
                acc += h * v
                if ((nd - 1 - r) % 2) == 0:
                    acc *= x
                else:
                    acc *= 1.0 - x
            # continue with F2, F1, F0 in the same alternating pattern
            for r, fr in ((2, F2), (1, F1), (0, F0)):
                acc += fr
                if ((nd + 2 - r) % 2) == 0:
                    acc *= x
                else:
                    acc *= 1.0 - x
            out[j] = y[j] + acc
        return True

    return Stepper(rk_step, initial_step, dense_eval)


def make_lane_stepper(fun, lanes: int):
    """:func:`make_stepper`'s ``rk_step`` for ``lanes`` (1 or 4) trajectories at once, lanes
    innermost.

    ``fun(t, y, p, n, K, si, work)`` is a lane field (:func:`sleighsync.engine.model.rhs_lanes`):
    ``t`` ``(lanes,)``, ``y`` ``(ny, lanes)``, writes ``K[si]``. Each lane takes exactly the
    operations of ``rk_step`` on its own ``t``, ``h`` and state, so the lanes are independent
    trajectories; only the scheduling is shared. ``lanes`` is bound at compile time (loops of a
    known length are what lets the processor overlap the lanes' dependency chains).
    """
    L = lanes
    G = 5
    ld, st, splat, lane, vabs, vmax = lane_ops(L)

    # The sums are formed G rows at a time: G independent chains of multiply-adds, which the
    # processor overlaps (one row at a time waits on each multiply-add's latency: 25 % slower
    # steps, docs/performance.md). Each row's sum keeps the order k = 0, 1, ... of rk_step, zero
    # coefficients skipped, so every lane gets rk_step's bits. A group that would run past the
    # last row repeats the last row instead (the same value stored again).

    # The step and its sums are forceinline (LLVM's alwaysinline), and so is the field
    # (model.make_rhs_lanes): the runner is one function with them. A call passes every array
    # as its struct fields on the stack (44 words for each of the 12 field calls of a step),
    # and LLVM's own heuristics inlined none of them. Numba hands the flag on to callees
    # compiled first from such a caller; the rare ones say forceinline=False
    # (_runner._max_r2_quintic). Measured (docs/performance.md): a single run 0.79, the
    # 720-run sweep 0.91-0.93 for the step and sums and 0.88-0.90 more for the field.

    @njit(cache=True, forceinline=True)
    def group(g, nr):
        """The G = 5 rows ``g .. g + 4`` of one group, those past ``nr - 1`` as ``nr - 1``."""
        return g, min(g + 1, nr - 1), min(g + 2, nr - 1), min(g + 3, nr - 1), min(g + 4, nr - 1)

    @njit(cache=True, fastmath={"contract"}, forceinline=True)
    def sums(w, nk, last, K, ny, j0, j1, j2, j3, j4):
        """``sum_{k < nk} w[k] K[k, j]`` for the rows ``j0 .. j4`` (G = 5), zero weights
        skipped, except for stage ``last`` (-1: none)."""
        a0 = splat(0.0)
        a1 = splat(0.0)
        a2 = splat(0.0)
        a3 = splat(0.0)
        a4 = splat(0.0)
        for k in range(nk):
            c = w[k]
            if c != 0.0 or k == last:
                o = k * ny
                a0 = a0 + c * ld(K, (o + j0) * L)
                a1 = a1 + c * ld(K, (o + j1) * L)
                a2 = a2 + c * ld(K, (o + j2) * L)
                a3 = a3 + c * ld(K, (o + j3) * L)
                a4 = a4 + c * ld(K, (o + j4) * L)
        return a0, a1, a2, a3, a4

    @njit(cache=True, fastmath={"contract"}, forceinline=True)
    def combine(dst, y, hv, K, A, i, rows, nr, ny):
        """``dst[j] = y[j] + h sum_{k < i} A[i, k] K[k, j]`` for ``j`` in ``rows[:nr]``, or for
        every row ``0 .. nr - 1`` when ``rows`` is empty."""
        for g in range(0, nr, G):
            j0, j1, j2, j3, j4 = group(g, nr)
            if rows.shape[0] != 0:
                j0, j1, j2, j3, j4 = rows[j0], rows[j1], rows[j2], rows[j3], rows[j4]
            # np.int64: a literal -1 would compile sums a second time (Literal[int](-1))
            a0, a1, a2, a3, a4 = sums(A[i], i, np.int64(-1), K, ny, j0, j1, j2, j3, j4)
            st(dst, j0 * L, ld(y, j0 * L) + hv * a0)
            st(dst, j1 * L, ld(y, j1 * L) + hv * a1)
            st(dst, j2 * L, ld(y, j2 * L) + hv * a2)
            st(dst, j3 * L, ld(y, j3 * L) + hv * a3)
            st(dst, j4 * L, ld(y, j4 * L) + hv * a4)

    @njit(cache=True, fastmath={"contract"}, forceinline=True)
    def rk_step_lanes(t, y, h, p, n, tab, K, ytmp, ynew, work, n_err, rtol, atol, feed, tt,
                      err):
        """One step per lane from ``(t[l], y[:, l])`` of size ``h[l]`` by the method ``tab``;
        ``K[0]`` must hold ``f(t, y)``. Fills ``K`` (row s is the FSAL stage), ``ynew`` and the
        error norms ``err`` (the same formula as ``rk_step``). The stage values are formed only
        for the components in ``feed`` (an integer array: those the field reads); the others
        of ``ytmp`` are left as they are and must not be read by the field.

        Each sum is held in one variable for all lanes (``_vec``), in the order of ``rk_step``
        (k = 0, 1, ...), zero coefficients skipped, so each lane gets the bits of ``rk_step``.
        """
        A, B, C, E, E3 = tab.A, tab.B, tab.C, tab.E, tab.E3
        s = B.shape[0]
        ny = y.shape[0]
        nf = feed.shape[0]
        hv = ld(h, 0)
        tv = ld(t, 0)
        for i in range(1, s + 1):  # one call of the field (which may be inlined once)
            if i < s:
                combine(ytmp, y, hv, K, A, i, feed, nf, ny)
                src = ytmp
            else:  # the new point, every row (the FSAL row of A is B)
                combine(ynew, y, hv, K, A, s, feed[:0], ny, ny)
                src = ynew
            # at the new point t + C[s] h is rk_step's t + h to the bit: make_tableau checks
            # C[s] = 1. (Not "... if i < s else tv + hv": LLVM turned that select of two sums
            # into a sum of a select, which un-fused the stages' multiply-adds and changed bits)
            st(tt, 0, tv + C[i] * hv)
            fun(tt, src, p, n, K, i, work)
        use3 = E3[0] != 0.0 or E3[s] != 0.0 or E3[s - 1] != 0.0
        e5v = splat(0.0)
        e3v = splat(0.0)
        for j in range(0, n_err, G):  # G rows at a time, each added to the norms in order
            m = min(G, n_err - j)
            j, j1, j2, j3, j4 = group(j, n_err)
            # every stage: zero weights skipped except the last's. f at the new point feeds no
            # other stage, and its 0 * inf = NaN is what makes rk_step reject a step whose end
            # has a non-finite derivative
            b0, b1, b2, b3, b4 = sums(E, s + 1, s, K, ny, j, j1, j2, j3, j4)
            if use3:
                c0, c1, c2, c3, c4 = sums(E3, s + 1, s, K, ny, j, j1, j2, j3, j4)
            else:
                c0 = c1 = c2 = c3 = c4 = splat(0.0)
            for r, jr, br, cr in ((0, j, b0, c0), (1, j1, b1, c1), (2, j2, b2, c2),
                                  (3, j3, b3, c3), (4, j4, b4, c4)):
                if r < m:
                    sc = atol + rtol * vmax(vabs(ld(y, jr * L)), vabs(ld(ynew, jr * L)))
                    acc5 = br / sc
                    e5v = e5v + acc5 * acc5
                    acc3 = cr / sc
                    e3v = e3v + acc3 * acc3
        for l in range(L):
            e5 = lane(e5v, l)
            e3 = lane(e3v, l)
            if use3:
                if e5 == 0.0 and e3 == 0.0:
                    err[l] = 0.0
                else:
                    err[l] = abs(h[l]) * e5 / np.sqrt((e5 + 0.01 * e3) * n_err)
            else:
                err[l] = abs(h[l]) * np.sqrt(e5 / n_err)

    return rk_step_lanes
