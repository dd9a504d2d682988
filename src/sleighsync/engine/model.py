"""Vector fields: pure functions ``rhs(t, y, p, n, dy, work)`` compiled with Numba.

Equation sets (``MODEL_IDS``):

``consistent``
    Newton-Euler with sleigh positions relative to the platform (derivation in ``docs/model.md``).
    With ``A`` the platform acceleration, ``e1 = (cos th, sin th)``, ``e2 = (-sin th, cos th)``::

        u'   = b w^2 - (c/m) u - A.e1
        lam  = m (A.e2 + u w + b (tau - c_r w)/I) / (1 + m b^2/I)
        w'   = (tau - c_r w - b lam) / I
        M A  = -2K R + sum_i (c u_i e1_i - lam_i e2_i)

    ``lam`` is linear in ``A``, so ``A`` solves one 2x2 system per evaluation: O(N) in sleighs.
``as-printed``
    Equations (20)-(25) verbatim: factor 2 on ``A`` in (20) and (25) and on ``lam`` in (23)-(24),
    torque term ``-(tau - c_r w)/I`` in (25).
``as-printed-signfix``
    The same with the torque term of (25) taken as ``+b (tau - c_r w)/I``.
``fixed``
    Each sleigh on immovable ground, equations (2)-(3) (with ``c_r`` in (3)); platform held.

State layout (every index is named in :mod:`.layout`): the platform ``X, Y, Xdot, Ydot``, per
sleigh ``u_i, omega_i, theta_i, x_i, y_i`` (``x_i, y_i`` absolute, eqs. (14)-(15)), then
quadratures per sleigh (``int u, int omega, int theta, int u^2, int omega^2, slip_i``) and for
the whole system (``int X, int Y, int power``).

``slip_i`` integrates the rate at which the transverse velocity of contact point P_i relative to
the platform would change if the sleigh moved by Newton's law under the forces the model applies
(``lam_i e2 - c u_i e1``): zero for a model whose constraint force really enforces (5).
"""

from __future__ import annotations

import math

import numpy as np

from ..params import System
from ._jitcache import njit  # numba.njit, the cache stamped with the sources
from ._simd import make_vsincos
from ._vec import lane_ops
from .layout import (
    AS_PRINTED,
    CONSISTENT,
    D_ALPHA,
    D_B_COS,
    D_B_SIN,
    D_C_OVER_M,
    D_INV_I,
    D_INV_J,
    D_INV_M,
    D_OMEGA,
    FIXED,
    G_INT_X,
    G_INT_Y,
    G_POWER,
    MODEL_IDS,
    N_DERIVED_P,
    N_GLOBAL_P,
    N_GLOBAL_Q,
    N_SLEIGH_P,
    N_SLEIGH_Q,
    N_SLEIGH_Y,
    N_TRIG_BLOCKS,
    N_WORK_BLOCKS,
    N_WORK_GLOBAL,
    P_DETUNED,
    P_K,
    P_M,
    P_MODEL,
    P_N,
    P_OMEGA,
    Q_SLIP,
    Q_TH,
    Q_U,
    Q_U2,
    Q_W,
    Q_W2,
    S_TH,
    S_U,
    S_W,
    S_X,
    S_Y,
    SLEIGH_P_NAMES,
    SP_B,
    SP_C,
    SP_CR,
    SP_I,
    SP_M,
    TRIG_WIDTH,
    W_AX,
    W_AY,
    W_POWER,
    WB_ARG,
    WB_COS,
    WB_LAM,
    WB_SIN,
    WB_TAU,
    Y_SLEIGH,
    Y_X,
    Y_XD,
    Y_Y,
    Y_YD,
)
from .trig import in_range, sincos_reduced

vsincos = make_vsincos(TRIG_WIDTH)


@njit(cache=True)
def n_state(n):
    """Number of dynamical states (error-controlled): platform 4 + 5 per sleigh."""
    return Y_SLEIGH + N_SLEIGH_Y * n


@njit(cache=True)
def n_total(n):
    """Dynamical states plus quadratures."""
    return n_state(n) + N_SLEIGH_Q * n + N_GLOBAL_Q


def pack_params(system: System, n_max: int | None = None) -> np.ndarray:
    """Flat float64 parameter vector for the compiled kernels.

    Layout (:mod:`.layout`): ``[model_id, n, M, K, Omega, detuned]``, then ``n`` blocks
    ``[m, I, b, c, c_r, B, phi]`` (``SP_*``), then ``n`` blocks of derived constants
    ``[alpha, 1/I, c/m, 1/m, 1/(I + m b^2), B cos phi, B sin phi, Omega_i]`` (``D_*``), with
    ``alpha = m I / (I + m b^2)``; zero padding up to ``n_max`` sleighs. The derived constants
    spare the field its divisions, and the torque terms let one ``sincos(Omega t)`` serve every
    sleigh: ``B sin(Omega t + phi) = B cos(phi) sin(Omega t) + B sin(phi) cos(Omega t)``.
    """
    n = system.n
    n_max = n if n_max is None else n_max
    pl = system.platform
    glob = [0.0] * N_GLOBAL_P  # lists, filled by name and written in one go: fast for batches
    glob[P_MODEL] = MODEL_IDS[system.model]
    glob[P_N] = n
    glob[P_M] = pl.M
    glob[P_K] = pl.K
    glob[P_OMEGA] = system.Omega
    glob[P_DETUNED] = 1.0 if system.detuned else 0.0
    blocks: list[float] = []
    derived: list[float] = []
    for s, om in zip(system.sleighs, system.Omegas, strict=True):
        blocks += [getattr(s, k) for k in SLEIGH_P_NAMES]
        J = s.I + s.m * s.b * s.b
        d = [0.0] * N_DERIVED_P
        d[D_ALPHA] = s.m * s.I / J
        d[D_INV_I] = 1.0 / s.I
        d[D_C_OVER_M] = s.c / s.m
        d[D_INV_M] = 1.0 / s.m
        d[D_INV_J] = 1.0 / J
        d[D_B_COS] = s.B * math.cos(s.phi)
        d[D_B_SIN] = s.B * math.sin(s.phi)
        d[D_OMEGA] = om
        derived += d
    p = np.zeros(N_GLOBAL_P + (N_SLEIGH_P + N_DERIVED_P) * n_max)
    vals = glob + blocks + derived
    p[:len(vals)] = vals
    return p


def initial_state(system: System, n_max: int | None = None) -> np.ndarray:
    """Initial state with zero quadratures. Sleighs start at the origin, platform at (X0, Y0)."""
    n = system.n
    y = np.zeros(n_total(n if n_max is None else n_max))
    pl = system.platform
    if system.model != "fixed":
        y[Y_X] = pl.X0
        y[Y_Y] = pl.Y0
        y[Y_XD] = pl.Xdot0
        y[Y_YD] = pl.Ydot0
    for i, s in enumerate(system.sleighs):
        o = Y_SLEIGH + N_SLEIGH_Y * i
        y[o + S_U] = s.u0
        y[o + S_W] = s.omega0
        y[o + S_TH] = s.theta0
        y[o + S_X] = y[Y_X] + s.x0  # absolute position: platform centre + offset
        y[o + S_Y] = y[Y_Y] + s.y0
    return y


LANES = 4  # trajectories advanced together by the engine (``rhs_lanes``); see its docstring


@njit(cache=True)
def feed_rows(n):
    """The state rows the field reads (the platform, then ``u``, ``omega``, ``theta`` of each
    sleigh): the only ones the stepper forms at the intermediate stages. Positions and
    quadratures are written by the field but never read by it."""
    rows = np.empty(Y_SLEIGH + 3 * n, dtype=np.int64)
    for j in range(Y_SLEIGH):
        rows[j] = j
    for i in range(n):
        k = Y_SLEIGH + N_SLEIGH_Y * i
        rows[Y_SLEIGH + 3 * i] = k + S_U
        rows[Y_SLEIGH + 3 * i + 1] = k + S_W
        rows[Y_SLEIGH + 3 * i + 2] = k + S_TH
    return rows


@njit(cache=True)
def n_trig(n):
    """Rows of each trig block of ``work``: the ``n`` headings and the forcing phase, padded to
    a multiple of ``TRIG_WIDTH`` (so that one lane's arguments fill whole vectors)."""
    return (n + TRIG_WIDTH) // TRIG_WIDTH * TRIG_WIDTH


@njit(cache=True)
def work_rows(n):
    """``(cos, sin, arg, tau, lam, globals)``: the first rows of the blocks of ``work``."""
    nt = n_trig(n)
    b = N_TRIG_BLOCKS * nt
    return (WB_COS * nt, WB_SIN * nt, WB_ARG * nt, b + WB_TAU * n, b + WB_LAM * n,
            b + N_WORK_BLOCKS * n)


@njit(cache=True)
def n_work_lanes(n):
    """Rows of the scratch array ``work`` that :func:`rhs_lanes` needs."""
    return N_TRIG_BLOCKS * n_trig(n) + N_WORK_BLOCKS * n + N_WORK_GLOBAL


def make_rhs_lanes(lanes: int):
    """The vector field (the only implementation; equations in the module docstring) for
    ``lanes`` (1 or 4: :func:`sleighsync.engine._vec.lane_ops`) trajectories at once, the count
    bound at compile time. :func:`rhs` is its one-lane form."""
    L = lanes
    ld, st, splat = lane_ops(L)[:3]

    # FMA only: no reassociation, no finite-math. Inlined into its callers by LLVM
    # (forceinline: stepper.make_lane_stepper says why)
    @njit(cache=True, fastmath={"contract"}, forceinline=True)
    def rhs_lanes(t, y, p, n, K, si, work):
        """The field for ``L`` trajectories at once, lanes innermost; writes ``K[si]``.

        ``t`` is ``(L,)``, ``y`` ``(ny, L)`` (only the rows the field reads need be valid),
        ``p`` ``(len(pack_params), L)``, ``K`` ``(stages, ny, L)``, ``work``
        ``(n_work_lanes(n), L)``; every lane has the same equation set and ``n``. Every lane
        does the same operations in the same order, independently of the others, so a lane's
        result never depends on its neighbours or on ``L``; interleaving the lanes' independent
        dependency chains (``sin``/``cos`` of the heading, the 2x2 solve) is what makes the
        engine faster per trajectory than one trajectory at a time (``docs/performance.md``).
        ``tests/test_lanes.py`` holds four lanes equal to four one-lane calls, to the bit.

        Afterwards the trig blocks ``WB_COS``, ``WB_SIN`` of ``work`` (:func:`work_rows`) hold
        ``cos``/``sin theta_i`` in their first ``n`` rows, ``WB_TAU`` the torques and ``WB_LAM``
        the constraint forces, for :func:`invariants`.
        """
        model = int(p[P_MODEL, 0])
        qs = Y_SLEIGH + N_SLEIGH_Y * n  # first quadrature
        wc, ws, wa, wt, wl, a0 = work_rows(n)  # first rows of the blocks of work
        d0 = N_GLOBAL_P + N_SLEIGH_P * n  # first derived-constant block
        dy = K[si]
        # sin and cos of the headings and of the forcing phase (row n of the trig blocks), all
        # lanes' and sleighs' arguments side by side, TRIG_WIDTH at a time (``vsincos``, the
        # same bits as ``sincos_reduced`` of each); an argument outside the reduction's range
        # gets libm's values below
        for i in range(n):
            k = Y_SLEIGH + N_SLEIGH_Y * i
            for l in range(L):
                work[wa + i, l] = y[k + S_TH, l]
        for l in range(L):
            work[wa + n, l] = p[P_OMEGA, l] * t[l]
        for c in range(0, (n + 1) * L, TRIG_WIDTH):  # padding rows: whatever they hold
            vsincos(work, wa * L + c, work, ws * L + c, work, wc * L + c)
        # libm where the reduction does not apply (huge or non-finite arguments): a branch that is
        # practically never taken, kept out of the loop above so that it stays straight-line
        for i in range(n + 1):
            for l in range(L):
                x = work[wa + i, l]
                if not in_range(x):
                    work[wc + i, l] = math.cos(x)
                    work[ws + i, l] = math.sin(x)
        # the torques, B sin(Omega_i t + phi) = B cos(phi) sin(Omega_i t) + B sin(phi) cos(...):
        # with one frequency (the default) one sincos(Omega t) serves every sleigh; detuned
        # sleighs (in any lane) take their own, and an undetuned lane among them gets the same
        # bits either way (its Omega_i is Omega, the same float)
        detuned = False
        for l in range(L):
            if p[P_DETUNED, l] != 0.0:
                detuned = True
        if detuned:
            for i in range(n):
                d = d0 + N_DERIVED_P * i
                for l in range(L):
                    ph = p[d + D_OMEGA, l] * t[l]
                    if in_range(ph):
                        sf, cf = sincos_reduced(ph)
                    else:
                        sf = math.sin(ph)
                        cf = math.cos(ph)
                    work[wt + i, l] = p[d + D_B_COS, l] * sf + p[d + D_B_SIN, l] * cf
        else:
            for i in range(n):
                d = d0 + N_DERIVED_P * i
                for l in range(L):
                    work[wt + i, l] = (p[d + D_B_COS, l] * work[ws + n, l]
                                       + p[d + D_B_SIN, l] * work[wc + n, l])
        # the rest with one variable per quantity of all lanes (``_vec``: an f64x4 with four
        # lanes, a float with one), so the values stay in registers; the same operations in
        # the same order in every lane
        if model == FIXED:
            for i in range(n):
                o = (N_GLOBAL_P + N_SLEIGH_P * i) * L
                d = (d0 + N_DERIVED_P * i) * L
                k = (Y_SLEIGH + N_SLEIGH_Y * i) * L
                m = ld(p, o + SP_M * L)
                b = ld(p, o + SP_B * L)
                cr = ld(p, o + SP_CR * L)
                tau = ld(work, (wt + i) * L)
                u = ld(y, k + S_U * L)
                w = ld(y, k + S_W * L)
                ct = ld(work, (wc + i) * L)
                sn = ld(work, (ws + i) * L)
                du = b * w * w - ld(p, d + D_C_OVER_M * L) * u
                dw = (-m * b * u * w - cr * w + tau) * ld(p, d + D_INV_J * L)
                st(work, (wl + i) * L, m * (u * w + b * dw))
                st(dy, k + S_U * L, du)
                st(dy, k + S_W * L, dw)
                st(dy, k + S_TH * L, w)
                st(dy, k + S_X * L, u * ct - b * w * sn)
                st(dy, k + S_Y * L, u * sn + b * w * ct)
            AX = splat(0.0)  # fixed ground: the platform does not move
            AY = splat(0.0)
            for j in (Y_X, Y_Y, Y_XD, Y_YD):
                st(dy, j * L, splat(0.0))
        else:
            g = 1.0 if model == CONSISTENT else 2.0  # the printed factor 2 on A and on lam
            a11 = ld(p, P_M * L)
            a12 = splat(0.0)
            a22 = ld(p, P_M * L)
            r1 = -2.0 * ld(p, P_K * L) * ld(y, Y_X * L)
            r2 = -2.0 * ld(p, P_K * L) * ld(y, Y_Y * L)
            for i in range(n):
                o = (N_GLOBAL_P + N_SLEIGH_P * i) * L
                d = (d0 + N_DERIVED_P * i) * L
                k = (Y_SLEIGH + N_SLEIGH_Y * i) * L
                b = ld(p, o + SP_B * L)
                c = ld(p, o + SP_C * L)
                cr = ld(p, o + SP_CR * L)
                tau = ld(work, (wt + i) * L)
                u = ld(y, k + S_U * L)
                w = ld(y, k + S_W * L)
                ct = ld(work, (wc + i) * L)
                sn = ld(work, (ws + i) * L)
                alpha = ld(p, d + D_ALPHA * L)
                s = splat(-1.0) if model == AS_PRINTED else b
                beta = alpha * (u * w + s * (tau - cr * w) * ld(p, d + D_INV_I * L))
                st(work, (wl + i) * L, beta)
                ga = g * g * alpha
                a11 = a11 + ga * sn * sn
                a12 = a12 - ga * sn * ct
                a22 = a22 + ga * ct * ct
                r1 = r1 + (c * u * ct + g * beta * sn)
                r2 = r2 + (c * u * sn - g * beta * ct)
            inv_det = 1.0 / (a11 * a22 - a12 * a12)
            AX = (a22 * r1 - a12 * r2) * inv_det
            AY = (a11 * r2 - a12 * r1) * inv_det
            st(dy, Y_X * L, ld(y, Y_XD * L))
            st(dy, Y_Y * L, ld(y, Y_YD * L))
            st(dy, Y_XD * L, AX)
            st(dy, Y_YD * L, AY)
            for i in range(n):
                o = (N_GLOBAL_P + N_SLEIGH_P * i) * L
                d = (d0 + N_DERIVED_P * i) * L
                k = (Y_SLEIGH + N_SLEIGH_Y * i) * L
                b = ld(p, o + SP_B * L)
                cr = ld(p, o + SP_CR * L)
                ct = ld(work, (wc + i) * L)
                sn = ld(work, (ws + i) * L)
                tau = ld(work, (wt + i) * L)
                u = ld(y, k + S_U * L)
                w = ld(y, k + S_W * L)
                lam = ld(p, d + D_ALPHA * L) * g * (-AX * sn + AY * ct) + ld(work, (wl + i) * L)
                st(work, (wl + i) * L, lam)
                st(dy, k + S_U * L, b * w * w - ld(p, d + D_C_OVER_M * L) * u
                   - g * (AX * ct + AY * sn))
                st(dy, k + S_W * L, (-b * lam - cr * w + tau) * ld(p, d + D_INV_I * L))
                st(dy, k + S_TH * L, w)
                st(dy, k + S_X * L, ld(y, Y_XD * L) + u * ct - b * w * sn)
                st(dy, k + S_Y * L, ld(y, Y_YD * L) + u * sn + b * w * ct)
        st(work, (a0 + W_AX) * L, AX)
        st(work, (a0 + W_AY) * L, AY)
        # quadratures
        power = splat(0.0)
        for i in range(n):
            o = (N_GLOBAL_P + N_SLEIGH_P * i) * L
            d = (d0 + N_DERIVED_P * i) * L
            k = (Y_SLEIGH + N_SLEIGH_Y * i) * L
            q = (qs + N_SLEIGH_Q * i) * L
            b = ld(p, o + SP_B * L)
            c = ld(p, o + SP_C * L)
            cr = ld(p, o + SP_CR * L)
            u = ld(y, k + S_U * L)
            w = ld(y, k + S_W * L)
            st(dy, q + Q_U * L, u)
            st(dy, q + Q_W * L, w)
            st(dy, q + Q_TH * L, ld(y, k + S_TH * L))
            st(dy, q + Q_U2 * L, u * u)
            st(dy, q + Q_W2 * L, w * w)
            ct = ld(work, (wc + i) * L)
            sn = ld(work, (ws + i) * L)
            lam = ld(work, (wl + i) * L)
            st(dy, q + Q_SLIP * L, lam * ld(p, d + D_INV_M * L) - (-AX * sn + AY * ct) - u * w
               - b * ld(dy, k + S_W * L))
            power = power + (ld(work, (wt + i) * L) * w - c * u * u - cr * w * w)
        q = (qs + N_SLEIGH_Q * n) * L
        st(dy, q + G_INT_X * L, ld(y, Y_X * L))
        st(dy, q + G_INT_Y * L, ld(y, Y_Y * L))
        st(dy, q + G_POWER * L, power)
        st(work, (a0 + W_POWER) * L, power)

    return rhs_lanes


rhs_lanes = make_rhs_lanes(LANES)
"""The vector field compiled for ``LANES`` (4) trajectories at once (:func:`make_rhs_lanes`), the
one the engine's stepper calls."""
_rhs_one = make_rhs_lanes(1)


@njit(cache=True)
def rhs(t, y, p, n, dy, work):
    """The right-hand side of one trajectory: :func:`make_rhs_lanes`'s field with one lane.

    ``y``, ``p``, ``dy`` and ``work`` are contiguous 1-D arrays (``work``: scratch of
    ``n_work_lanes(n)`` values); writes ``dy``. Afterwards ``work`` holds what
    :func:`make_rhs_lanes` leaves there (``cos``/``sin theta_i``, as :func:`invariants` reads
    them, the torques and the constraint forces ``lam_i``). Returns ``(AX, AY)``. One
    implementation of the field serves both this and the engine's lanes, so they cannot drift
    apart.
    """
    if work.shape[0] < n_work_lanes(n):  # no bounds checks in compiled code: refuse here
        raise ValueError("rhs: `work` must hold n_work_lanes(n) values")
    tt = np.empty(1)
    tt[0] = t
    stage = np.int64(0)  # typed int64: a literal 0 would compile the field again (Literal[int])
    _rhs_one(tt, y.reshape((y.shape[0], 1)), p.reshape((p.shape[0], 1)), n,
             dy.reshape((1, dy.shape[0], 1)), stage, work.reshape((work.shape[0], 1)))
    a0 = work_rows(n)[5]
    return work[a0 + W_AX], work[a0 + W_AY]


@njit(cache=True)
def invariants(y, p, n, work):
    """Total linear momentum (Px, Py), total energy E, and a momentum scale sum |p_k|_1.

    The scale uses 1-norms (|px| + |py|, within sqrt 2 of the Euclidean norm): no square
    roots on the per-step path.

    Uses the relative-coordinate kinematics: sleigh velocity = V + u e1 + b w e2. ``work`` must
    hold ``cos theta_i`` and ``sin theta_i`` of this state in its blocks ``WB_COS``,
    ``WB_SIN``, as :func:`rhs` leaves them (the caller evaluates the field at ``y`` anyway:
    FSAL). On fixed ground (``FIXED``) the platform terms vanish.
    """
    M = p[P_M]
    K = p[P_K]
    VX = y[Y_XD]
    VY = y[Y_YD]
    Px = M * VX
    Py = M * VY
    scale = M * (abs(VX) + abs(VY))
    nt = n_trig(n)
    E = 0.5 * M * (VX * VX + VY * VY) + K * (y[Y_X] * y[Y_X] + y[Y_Y] * y[Y_Y])
    for i in range(n):
        o = N_GLOBAL_P + N_SLEIGH_P * i
        m = p[o + SP_M]
        I = p[o + SP_I]
        b = p[o + SP_B]
        k = Y_SLEIGH + N_SLEIGH_Y * i
        u = y[k + S_U]
        w = y[k + S_W]
        ct = work[WB_COS * nt + i]
        st = work[WB_SIN * nt + i]
        vx = VX + u * ct - b * w * st
        vy = VY + u * st + b * w * ct
        v2 = vx * vx + vy * vy
        Px += m * vx
        Py += m * vy
        scale += m * (abs(vx) + abs(vy))
        E += 0.5 * m * v2 + 0.5 * I * w * w
    return Px, Py, E, scale


def vector_field(system: System):
    """``f(t, y) -> dy`` over the dynamical states only (``n_state``), for SciPy and checks."""
    n = system.n
    p = pack_params(system)
    ns = n_state(n)
    full = np.zeros(n_total(n))
    dfull = np.zeros(n_total(n))
    work = np.zeros(n_work_lanes(n))

    def f(t: float, y: np.ndarray) -> np.ndarray:
        full[:ns] = y
        rhs(float(t), full, p, n, dfull, work)
        return dfull[:ns].copy()

    return f


def constraint_forces(system: System, t: float, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Constraint forces ``lam_i`` and platform acceleration ``(AX, AY)`` at one state."""
    n = system.n
    full = np.zeros(n_total(n))
    full[: n_state(n)] = y[: n_state(n)]
    work = np.zeros(n_work_lanes(n))
    AX, AY = rhs(float(t), full, pack_params(system), n, np.zeros_like(full), work)
    wl = work_rows(n)[4]
    return work[wl: wl + n].copy(), np.array([AX, AY])
