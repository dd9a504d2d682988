"""Tangent-linear (variational) equations of the reduced vector field, written by hand.

The reduced state drops the sleigh positions ``x_i, y_i`` (they drift and never feed back)::

    r = [X, Y, Xdot, Ydot, then per sleigh u_i, omega_i, theta_i]      (nr = 4 + 3 n)

:func:`rhs_var` integrates ``r`` together with ``ncol`` tangent columns ``v_k``
(``dv/dt = J(t, r) v``); the column count is read from the length of the state,
``len(y) = nr (1 + ncol)``, so the same field serves the bare flow (``ncol = 0``), the monodromy
(``ncol = nr``) and a monodromy plus one parameter sensitivity (``ncol = nr + 1``, see
:func:`rhs_var`). The derivative is forward mode through the very formulas of
:func:`sleighsync.engine.model.rhs` (same models, same parameter vector from
:func:`sleighsync.engine.model.pack_params`), so it is exact up to round-off.

:func:`flow` integrates it with the project's generic stepper between given times, landing
exactly on each requested time.
"""

from __future__ import annotations

import math

import numpy as np

from ._jitcache import njit  # numba.njit, the cache stamped with the sources
from .layout import (
    AS_PRINTED,
    CONSISTENT,
    D_OMEGA,
    FIXED,
    N_DERIVED_P,
    N_GLOBAL_P,
    N_SLEIGH_P,
    N_SLEIGH_R,
    N_SLEIGH_Y,
    N_VAR_WORK,
    P_K,
    P_M,
    P_MODEL,
    R_SLEIGH,
    S_TH,
    S_U,
    S_W,
    SP_B,
    SP_BAMP,
    SP_C,
    SP_CR,
    SP_I,
    SP_M,
    SP_PHI,
    VW_ALPHA,
    VW_BETA,
    VW_COS,
    VW_DBETA_DU,
    VW_DBETA_DW,
    VW_DTAU,
    VW_SIN,
    VW_TAU,
    Y_SLEIGH,
    Y_X,
    Y_XD,
    Y_Y,
    Y_YD,
)
from .model import n_total, n_work_lanes, rhs
from .stepper import (
    ERR_FLOOR,
    NONFINITE_ERR,
    landing,
    make_stepper,
    next_err_prev,
    pi_control,
    step_underflow,
    trial_error,
)
from .tableaux import TABLEAUX


@njit(cache=True, fastmath=False)
def rhs_var(t, y, p, n, dy, work):
    """Reduced field plus its tangent-linear columns. ``work``: scratch of size >= N_VAR_WORK n.

    Column ``k < nr`` obeys ``v' = J v``. When ``ncol = nr + 1`` the last column is the
    sensitivity to a shift ``d`` of every torque phase by ``i d`` (sleigh ``i``, 0-based), that
    is to ``dphi`` when ``phi = (0, dphi, 2 dphi, ...)``: ``s' = J s + df/dd``.
    """
    model = int(p[P_MODEL])
    M = p[P_M]
    K = p[P_K]
    dom = N_GLOBAL_P + N_SLEIGH_P * n + D_OMEGA  # sleigh i's forcing frequency: + N_DERIVED_P i
    nr = R_SLEIGH + N_SLEIGH_R * n
    ncol = y.shape[0] // nr - 1
    # work blocks (layout.VW_*): cos, sin, tau, beta, dtau/dd, alpha, dbeta/du, dbeta/dw
    if model == FIXED:
        for i in range(n):
            o = N_GLOBAL_P + N_SLEIGH_P * i
            m = p[o + SP_M]
            I = p[o + SP_I]
            b = p[o + SP_B]
            c = p[o + SP_C]
            cr = p[o + SP_CR]
            ph = p[dom + N_DERIVED_P * i] * t + p[o + SP_PHI]
            tau = p[o + SP_BAMP] * math.sin(ph)
            dtau = i * p[o + SP_BAMP] * math.cos(ph)
            k = R_SLEIGH + N_SLEIGH_R * i
            u = y[k + S_U]
            w = y[k + S_W]
            J = I + m * b * b
            dy[k + S_U] = b * w * w - c / m * u
            dy[k + S_W] = (-m * b * u * w - cr * w + tau) / J
            dy[k + S_TH] = w
            for col in range(ncol):
                base = nr * (col + 1)
                du = y[base + k + S_U]
                dw = y[base + k + S_W]
                dy[base + k + S_U] = 2.0 * b * w * dw - c / m * du
                dwd = (-m * b * (du * w + u * dw) - cr * dw) / J
                if col == nr:
                    dwd += dtau / J
                dy[base + k + S_W] = dwd
                dy[base + k + S_TH] = dw
        for col in range(ncol + 1):
            base = nr * col
            for j in range(R_SLEIGH):
                dy[base + j] = 0.0
        return
    g = 1.0 if model == CONSISTENT else 2.0
    a11 = M
    a12 = 0.0
    a22 = M
    r1 = -2.0 * K * y[Y_X]
    r2 = -2.0 * K * y[Y_Y]
    for i in range(n):
        o = N_GLOBAL_P + N_SLEIGH_P * i
        m = p[o + SP_M]
        I = p[o + SP_I]
        b = p[o + SP_B]
        cr = p[o + SP_CR]
        c = p[o + SP_C]
        ph = p[dom + N_DERIVED_P * i] * t + p[o + SP_PHI]
        tau = p[o + SP_BAMP] * math.sin(ph)
        k = R_SLEIGH + N_SLEIGH_R * i
        u = y[k + S_U]
        w = y[k + S_W]
        th = y[k + S_TH]
        ct = math.cos(th)
        st = math.sin(th)
        alpha = m * I / (I + m * b * b)
        s = -1.0 if model == AS_PRINTED else b
        beta = alpha * (u * w + s * (tau - cr * w) / I)
        work[VW_COS * n + i] = ct
        work[VW_SIN * n + i] = st
        work[VW_TAU * n + i] = tau
        work[VW_BETA * n + i] = beta
        work[VW_DTAU * n + i] = i * p[o + SP_BAMP] * math.cos(ph)
        work[VW_ALPHA * n + i] = alpha
        work[VW_DBETA_DU * n + i] = alpha * w
        work[VW_DBETA_DW * n + i] = alpha * (u - s * cr / I)
        ga = g * g * alpha
        a11 += ga * st * st
        a12 -= ga * st * ct
        a22 += ga * ct * ct
        r1 += c * u * ct + g * beta * st
        r2 += c * u * st - g * beta * ct
    det = a11 * a22 - a12 * a12
    AX = (a22 * r1 - a12 * r2) / det
    AY = (a11 * r2 - a12 * r1) / det
    dy[Y_X] = y[Y_XD]
    dy[Y_Y] = y[Y_YD]
    dy[Y_XD] = AX
    dy[Y_YD] = AY
    for i in range(n):
        o = N_GLOBAL_P + N_SLEIGH_P * i
        m = p[o + SP_M]
        I = p[o + SP_I]
        b = p[o + SP_B]
        c = p[o + SP_C]
        cr = p[o + SP_CR]
        ct = work[VW_COS * n + i]
        st = work[VW_SIN * n + i]
        k = R_SLEIGH + N_SLEIGH_R * i
        w = y[k + S_W]
        u = y[k + S_U]
        lam = work[VW_ALPHA * n + i] * g * (-AX * st + AY * ct) + work[VW_BETA * n + i]
        dy[k + S_U] = b * w * w - c / m * u - g * (AX * ct + AY * st)
        dy[k + S_W] = (-b * lam - cr * w + work[VW_TAU * n + i]) / I
        dy[k + S_TH] = w
    # tangent columns: differentiate r and the 2x2 matrix, then dA = Amat^-1 (dr - dAmat A)
    for col in range(ncol):
        base = nr * (col + 1)
        sens = col == nr
        dr1 = -2.0 * K * y[base + Y_X]
        dr2 = -2.0 * K * y[base + Y_Y]
        d11 = 0.0
        d12 = 0.0
        d22 = 0.0
        for i in range(n):
            o = N_GLOBAL_P + N_SLEIGH_P * i
            b = p[o + SP_B]
            c = p[o + SP_C]
            I = p[o + SP_I]
            k = R_SLEIGH + N_SLEIGH_R * i
            u = y[k + S_U]
            ct = work[VW_COS * n + i]
            st = work[VW_SIN * n + i]
            beta = work[VW_BETA * n + i]
            alpha = work[VW_ALPHA * n + i]
            du = y[base + k + S_U]
            dw = y[base + k + S_W]
            dth = y[base + k + S_TH]
            dbeta = work[VW_DBETA_DU * n + i] * du + work[VW_DBETA_DW * n + i] * dw
            if sens:
                s = -1.0 if model == AS_PRINTED else b
                dbeta += alpha * s * work[VW_DTAU * n + i] / I
            dct = -st * dth
            dst = ct * dth
            dr1 += c * (du * ct + u * dct) + g * (dbeta * st + beta * dst)
            dr2 += c * (du * st + u * dst) - g * (dbeta * ct + beta * dct)
            ga = g * g * alpha
            d11 += 2.0 * ga * st * dst
            d12 -= ga * (dst * ct + st * dct)
            d22 += 2.0 * ga * ct * dct
        e1 = dr1 - (d11 * AX + d12 * AY)
        e2 = dr2 - (d12 * AX + d22 * AY)
        dAX = (a22 * e1 - a12 * e2) / det
        dAY = (a11 * e2 - a12 * e1) / det
        dy[base + Y_X] = y[base + Y_XD]
        dy[base + Y_Y] = y[base + Y_YD]
        dy[base + Y_XD] = dAX
        dy[base + Y_YD] = dAY
        for i in range(n):
            o = N_GLOBAL_P + N_SLEIGH_P * i
            m = p[o + SP_M]
            I = p[o + SP_I]
            b = p[o + SP_B]
            c = p[o + SP_C]
            cr = p[o + SP_CR]
            k = R_SLEIGH + N_SLEIGH_R * i
            w = y[k + S_W]
            ct = work[VW_COS * n + i]
            st = work[VW_SIN * n + i]
            alpha = work[VW_ALPHA * n + i]
            du = y[base + k + S_U]
            dw = y[base + k + S_W]
            dth = y[base + k + S_TH]
            dct = -st * dth
            dst = ct * dth
            dbeta = work[VW_DBETA_DU * n + i] * du + work[VW_DBETA_DW * n + i] * dw
            dtau = 0.0
            if sens:
                s = -1.0 if model == AS_PRINTED else b
                dtau = work[VW_DTAU * n + i]
                dbeta += alpha * s * dtau / I
            dlam = alpha * g * (-dAX * st - AX * dst + dAY * ct + AY * dct) + dbeta
            dy[base + k + S_U] = (2.0 * b * w * dw - c / m * du
                            - g * (dAX * ct + AX * dct + dAY * st + AY * dst))
            dy[base + k + S_W] = (-b * dlam - cr * dw + dtau) / I
            dy[base + k + S_TH] = dw


_STEPPER = make_stepper(rhs_var)
_rk_step = _STEPPER.rk_step
_initial_step = _STEPPER.initial_step


@njit(cache=True)
def _flow(p, y0, n, t0, times, rtol, atol, max_steps, tab, out):
    """Integrate from ``(t0, y0)`` landing exactly on each of ``times`` (increasing), with the
    method ``tab`` and the project's one controller and landing rule (:mod:`.stepper`).

    Row ``k`` of ``out`` receives the state at ``times[k]``. Every component (state and tangent
    columns) is error-controlled, so the monodromy is as accurate as the orbit. Returns
    ``(status, n_steps)``: status 0 ok, 1 non-finite, 2 step underflow, 3 too many steps.
    """
    ny = y0.shape[0]
    s = tab.B.shape[0]
    err_order = tab.error_order
    y = y0.copy()
    ynew = np.empty(ny)
    ytmp = np.empty(ny)
    f0 = np.empty(ny)
    f1 = np.empty(ny)
    K = np.empty((s + 1, ny))
    work = np.empty(N_VAR_WORK * n)
    rhs_var(t0, y, p, n, f0, work)
    h = _initial_step(t0, y, f0, p, n, ny, err_order, rtol, atol, ytmp, f1, work)
    t = t0
    err_prev = ERR_FLOOR
    rejected = False
    nsteps = 0
    for it in range(times.shape[0]):
        target = times[it]
        while t < target:
            hh, land = landing(t, h, target)
            raw = _rk_step(t, y, f0, hh, p, n, tab, K, ytmp, ynew, work, ny, rtol, atol, ny)
            err = trial_error(raw)
            accept, hnew = pi_control(err, err_prev, hh, rejected, err_order)
            if not accept:
                rejected = True
                h = hnew
                if step_underflow(h, t):
                    return (1 if err == NONFINITE_ERR else 2), nsteps
                continue
            for j in range(ny):
                if not math.isfinite(ynew[j]):
                    return 1, nsteps
                y[j] = ynew[j]
                f0[j] = K[s, j]
            t = target if land else t + hh
            nsteps += 1
            err_prev = next_err_prev(err)
            rejected = False
            h = hnew
            if nsteps >= max_steps:
                return 3, nsteps
        for j in range(ny):
            out[it, j] = y[j]
    return 0, nsteps


def flow(p: np.ndarray, y0: np.ndarray, n: int, t0: float, times, *, rtol: float = 1e-11,
         atol: float = 1e-13, method: str = "dop853", max_steps: int = 1_000_000) -> np.ndarray:
    """States of :func:`rhs_var` at ``times`` from ``y0`` at ``t0``; rows follow ``times``.

    Raises ``RuntimeError`` if the integration fails (non-finite state, step underflow).
    """
    tab = TABLEAUX[method]
    times = np.atleast_1d(np.asarray(times, dtype=float))
    if np.any(np.diff(times) < 0) or (len(times) and times[0] < t0):
        raise ValueError("`times` must be increasing and >= t0")
    out = np.empty((len(times), len(y0)))
    status, _ = _flow(p, np.asarray(y0, dtype=float), n, float(t0), times, float(rtol),
                      float(atol), int(max_steps), tab, out)
    if status != 0:
        raise RuntimeError(f"variational integration failed (status {status})")
    return out


def n_reduced(n: int) -> int:
    """Length of the reduced state: the platform and (u, omega, theta) per sleigh."""
    return R_SLEIGH + N_SLEIGH_R * n


def reduced_from_full(y: np.ndarray, n: int) -> np.ndarray:
    """Reduced state (drop positions) from a full dynamical state (``n_state(n)`` values)."""
    idx = reduced_index(n)
    return np.asarray(y, dtype=float)[idx].copy()


def reduced_index(n: int) -> np.ndarray:
    """Indices of the reduced state inside the full dynamical state."""
    return np.array([Y_X, Y_Y, Y_XD, Y_YD] + [Y_SLEIGH + N_SLEIGH_Y * i + k for i in range(n)
                                              for k in (S_U, S_W, S_TH)])


def field(p: np.ndarray, n: int):
    """Reduced field ``f(t, r)`` taken from :func:`sleighsync.engine.model.rhs` (for checks)."""
    full = np.zeros(n_total(n))
    dfull = np.zeros(n_total(n))
    work = np.zeros(n_work_lanes(n))
    idx = reduced_index(n)

    def f(t: float, r: np.ndarray) -> np.ndarray:
        full[:] = 0.0
        full[idx] = r
        rhs(float(t), full, p, n, dfull, work)
        return dfull[idx].copy()

    return f


def jacobian(p: np.ndarray, n: int, t: float, r: np.ndarray, sensitivity: bool = False):
    """Jacobian ``J(t, r)`` of the reduced field from :func:`rhs_var` (columns = unit vectors).

    With ``sensitivity`` also returns ``df/dd`` (the phase-shift derivative).
    """
    nr = n_reduced(n)
    ncol = nr + 1 if sensitivity else nr
    y = np.zeros(nr * (ncol + 1))
    y[:nr] = r
    for k in range(nr):
        y[nr * (k + 1) + k] = 1.0
    dy = np.zeros_like(y)
    rhs_var(float(t), y, p, n, dy, np.zeros(N_VAR_WORK * n))
    J = dy[nr:nr * (nr + 1)].reshape(nr, nr).T
    if sensitivity:
        return J, dy[nr * (nr + 1):].copy()
    return J
