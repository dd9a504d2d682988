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

State layout, ``n`` sleighs, ``ny = 11 n + 7``::

    0..3                X, Y, Xdot, Ydot
    4 + 5i + (0..4)     u_i, omega_i, theta_i, x_i, y_i   (x_i, y_i absolute, eqs. (14)-(15))
    qs + 6i + (0..5)    quadratures: int u, int omega, int theta, int u^2, int omega^2, slip_i
    qs + 6n + (0..2)    int X, int Y, int power       (qs = 4 + 5n)

``slip_i`` integrates the rate at which the transverse velocity of contact point P_i relative to
the platform would change if the sleigh moved by Newton's law under the forces the model applies
(``lam_i e2 - c u_i e1``): zero for a model whose constraint force really enforces (5).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..params import MODELS, System
from .trig import in_range, sincos_reduced

MODEL_IDS = {name: i for i, name in enumerate(MODELS)}
CONSISTENT, AS_PRINTED, SIGNFIX, FIXED = (MODEL_IDS[m] for m in MODELS)

N_GLOBAL_P = 5  # model_id, n, M, K, Omega
N_SLEIGH_P = 7  # m, I, b, c, c_r, B, phi
SLEIGH_P_NAMES = ("m", "I", "b", "c", "c_r", "B", "phi")
N_DERIVED_P = 7  # per sleigh, after the n blocks above: alpha, 1/I, c/m, 1/m, 1/(I + m b^2),
#                   B cos(phi), B sin(phi)
N_SLEIGH_Y = 5
N_SLEIGH_Q = 6
N_GLOBAL_Q = 3
N_WINDOW_Q = 5  # per-sleigh quadratures that restart at the averaging window


@njit(cache=True)
def n_state(n):
    """Number of dynamical states (error-controlled): platform 4 + 5 per sleigh."""
    return 4 + N_SLEIGH_Y * n


@njit(cache=True)
def n_total(n):
    """Dynamical states plus quadratures."""
    return n_state(n) + N_SLEIGH_Q * n + N_GLOBAL_Q


def pack_params(system: System, n_max: int | None = None) -> np.ndarray:
    """Flat float64 parameter vector for the compiled kernels.

    Layout: ``[model_id, n, M, K, Omega]``, then ``n`` blocks ``[m, I, b, c, c_r, B, phi]``
    (block i at ``5 + 7 i``), then ``n`` blocks of derived constants ``[alpha, 1/I, c/m, 1/m,
    1/(I + m b^2), B cos phi, B sin phi]`` (block i at ``5 + 7 n + 7 i``), with
    ``alpha = m I / (I + m b^2)``; zero padding up to ``n_max`` sleighs. The derived constants
    spare the field its divisions, and the torque terms let one ``sincos(Omega t)`` serve every
    sleigh: ``B sin(Omega t + phi) = B cos(phi) sin(Omega t) + B sin(phi) cos(Omega t)``.
    """
    n = system.n
    n_max = n if n_max is None else n_max
    p = np.zeros(N_GLOBAL_P + (N_SLEIGH_P + N_DERIVED_P) * n_max)
    pl = system.platform
    p[:N_GLOBAL_P] = (MODEL_IDS[system.model], n, pl.M, pl.K, system.Omega)
    for i, s in enumerate(system.sleighs):
        o = N_GLOBAL_P + N_SLEIGH_P * i
        p[o:o + N_SLEIGH_P] = [getattr(s, k) for k in SLEIGH_P_NAMES]
        J = s.I + s.m * s.b * s.b
        d = N_GLOBAL_P + N_SLEIGH_P * n + N_DERIVED_P * i
        p[d:d + N_DERIVED_P] = (s.m * s.I / J, 1.0 / s.I, s.c / s.m, 1.0 / s.m, 1.0 / J,
                                s.B * math.cos(s.phi), s.B * math.sin(s.phi))
    return p


def initial_state(system: System, n_max: int | None = None) -> np.ndarray:
    """Initial state with zero quadratures. Sleighs start at the origin, platform at (X0, Y0)."""
    n = system.n
    y = np.zeros(n_total(n if n_max is None else n_max))
    pl = system.platform
    if system.model != "fixed":
        y[:4] = (pl.X0, pl.Y0, pl.Xdot0, pl.Ydot0)
    for i, s in enumerate(system.sleighs):
        o = 4 + N_SLEIGH_Y * i
        y[o:o + 3] = (s.u0, s.omega0, s.theta0)
        y[o + 3] = y[0] + s.x0  # absolute position: platform centre + offset
        y[o + 4] = y[1] + s.y0
    return y


LANES = 4  # trajectories advanced together by the engine (``rhs_lanes``); see its docstring


@njit(cache=True)
def n_work_lanes(n):
    """Rows of the scratch array ``work`` that :func:`rhs_lanes` needs."""
    return 4 * n + 10


def make_rhs_lanes(lanes: int):
    """The vector field (the only implementation; equations in the module docstring) for
    ``lanes`` trajectories at once, the count bound at compile time: loops of a known length
    are what lets the processor overlap the lanes. :func:`rhs` is its one-lane form."""
    L = lanes

    @njit(cache=True, fastmath={"contract"})  # FMA only: no reassociation, no finite-math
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

        Afterwards ``work[i]``, ``work[n + i]`` hold ``cos``/``sin theta_i``, ``work[2n + i]``
        the torque and ``work[3n + i]`` the constraint force, for :func:`invariants`.
        """
        model = int(p[0, 0])
        qs = 4 + 5 * n
        a0 = 4 * n  # rows: a11, a12, a22, r1, r2, AX, AY, power, sin and cos of Omega t
        dy = K[si]
        # (an argument outside the range is replaced by 0 here, so that no NaN or huge value
        # reaches the float-to-int conversion; the loop below puts libm's values in its place)
        for l in range(L):
            ph = p[4, l] * t[l]
            sf, cf = sincos_reduced(ph if in_range(ph) else 0.0)
            work[a0 + 8, l] = sf
            work[a0 + 9, l] = cf
        for i in range(n):
            k = 4 + 5 * i
            for l in range(L):
                th = y[k + 2, l]
                st, ct = sincos_reduced(th if in_range(th) else 0.0)
                work[i, l] = ct
                work[n + i, l] = st
        # libm where the reduction does not apply (huge or non-finite arguments): a branch that is
        # practically never taken, kept out of the loops above so that they stay straight-line
        for l in range(L):
            ph = p[4, l] * t[l]
            if not in_range(ph):
                work[a0 + 8, l] = math.sin(ph)
                work[a0 + 9, l] = math.cos(ph)
            for i in range(n):
                th = y[4 + 5 * i + 2, l]
                if not in_range(th):
                    work[i, l] = math.cos(th)
                    work[n + i, l] = math.sin(th)
        if model == 3:
            for i in range(n):
                o = 5 + 7 * i
                d = 5 + 7 * n + 7 * i
                k = 4 + 5 * i
                for l in range(L):
                    m = p[o, l]
                    b = p[o + 2, l]
                    cr = p[o + 4, l]
                    tau = p[d + 5, l] * work[a0 + 8, l] + p[d + 6, l] * work[a0 + 9, l]
                    u = y[k, l]
                    w = y[k + 1, l]
                    ct = work[i, l]
                    st = work[n + i, l]
                    du = b * w * w - p[d + 2, l] * u
                    dw = (-m * b * u * w - cr * w + tau) * p[d + 4, l]
                    work[3 * n + i, l] = m * (u * w + b * dw)
                    work[2 * n + i, l] = tau
                    dy[k, l] = du
                    dy[k + 1, l] = dw
                    dy[k + 2, l] = w
                    dy[k + 3, l] = u * ct - b * w * st
                    dy[k + 4, l] = u * st + b * w * ct
            for l in range(L):
                dy[0, l] = 0.0
                dy[1, l] = 0.0
                dy[2, l] = 0.0
                dy[3, l] = 0.0
                work[a0 + 5, l] = 0.0
                work[a0 + 6, l] = 0.0
        else:
            g = 1.0 if model == 0 else 2.0  # the printed factor 2 on A and on lam
            for l in range(L):
                work[a0, l] = p[2, l]
                work[a0 + 1, l] = 0.0
                work[a0 + 2, l] = p[2, l]
                work[a0 + 3, l] = -2.0 * p[3, l] * y[0, l]
                work[a0 + 4, l] = -2.0 * p[3, l] * y[1, l]
            for i in range(n):
                o = 5 + 7 * i
                d = 5 + 7 * n + 7 * i
                k = 4 + 5 * i
                for l in range(L):
                    b = p[o + 2, l]
                    c = p[o + 3, l]
                    cr = p[o + 4, l]
                    tau = p[d + 5, l] * work[a0 + 8, l] + p[d + 6, l] * work[a0 + 9, l]
                    u = y[k, l]
                    w = y[k + 1, l]
                    ct = work[i, l]
                    st = work[n + i, l]
                    work[2 * n + i, l] = tau
                    alpha = p[d, l]
                    s = -1.0 if model == 1 else b
                    beta = alpha * (u * w + s * (tau - cr * w) * p[d + 1, l])
                    work[3 * n + i, l] = beta
                    ga = g * g * alpha
                    work[a0, l] += ga * st * st
                    work[a0 + 1, l] -= ga * st * ct
                    work[a0 + 2, l] += ga * ct * ct
                    work[a0 + 3, l] += c * u * ct + g * beta * st
                    work[a0 + 4, l] += c * u * st - g * beta * ct
            for l in range(L):
                a11 = work[a0, l]
                a12 = work[a0 + 1, l]
                a22 = work[a0 + 2, l]
                r1 = work[a0 + 3, l]
                r2 = work[a0 + 4, l]
                inv_det = 1.0 / (a11 * a22 - a12 * a12)
                AX = (a22 * r1 - a12 * r2) * inv_det
                AY = (a11 * r2 - a12 * r1) * inv_det
                work[a0 + 5, l] = AX
                work[a0 + 6, l] = AY
                dy[0, l] = y[2, l]
                dy[1, l] = y[3, l]
                dy[2, l] = AX
                dy[3, l] = AY
            for i in range(n):
                o = 5 + 7 * i
                d = 5 + 7 * n + 7 * i
                k = 4 + 5 * i
                for l in range(L):
                    b = p[o + 2, l]
                    cr = p[o + 4, l]
                    ct = work[i, l]
                    st = work[n + i, l]
                    tau = work[2 * n + i, l]
                    AX = work[a0 + 5, l]
                    AY = work[a0 + 6, l]
                    u = y[k, l]
                    w = y[k + 1, l]
                    lam = p[d, l] * g * (-AX * st + AY * ct) + work[3 * n + i, l]
                    work[3 * n + i, l] = lam
                    dy[k, l] = b * w * w - p[d + 2, l] * u - g * (AX * ct + AY * st)
                    dy[k + 1, l] = (-b * lam - cr * w + tau) * p[d + 1, l]
                    dy[k + 2, l] = w
                    dy[k + 3, l] = y[2, l] + u * ct - b * w * st
                    dy[k + 4, l] = y[3, l] + u * st + b * w * ct
        # quadratures
        for l in range(L):
            work[a0 + 7, l] = 0.0
        for i in range(n):
            o = 5 + 7 * i
            k = 4 + 5 * i
            q = qs + 6 * i
            for l in range(L):
                b = p[o + 2, l]
                c = p[o + 3, l]
                cr = p[o + 4, l]
                u = y[k, l]
                w = y[k + 1, l]
                dy[q, l] = u
                dy[q + 1, l] = w
                dy[q + 2, l] = y[k + 2, l]
                dy[q + 3, l] = u * u
                dy[q + 4, l] = w * w
                ct = work[i, l]
                st = work[n + i, l]
                lam = work[3 * n + i, l]
                AX = work[a0 + 5, l]
                AY = work[a0 + 6, l]
                dy[q + 5, l] = (lam * p[5 + 7 * n + 7 * i + 3, l] - (-AX * st + AY * ct) - u * w
                                - b * dy[k + 1, l])
                work[a0 + 7, l] += work[2 * n + i, l] * w - c * u * u - cr * w * w
        q = qs + 6 * n
        for l in range(L):
            dy[q, l] = y[0, l]
            dy[q + 1, l] = y[1, l]
            dy[q + 2, l] = work[a0 + 7, l]

    return rhs_lanes


rhs_lanes = make_rhs_lanes(LANES)
_rhs_one = make_rhs_lanes(1)


@njit(cache=True)
def rhs(t, y, p, n, dy, work):
    """The right-hand side of one trajectory: :func:`make_rhs_lanes`'s field with one lane.

    ``y``, ``p``, ``dy`` and ``work`` are contiguous 1-D arrays (``work``: scratch of
    ``n_work_lanes(n)`` values); writes ``dy``. Afterwards ``work[i]``, ``work[n + i]`` hold
    ``cos``/``sin theta_i`` (as :func:`invariants` reads them), ``work[2n + i]`` the torque and
    ``work[3n + i]`` the constraint force ``lam_i``. Returns ``(AX, AY)``. One implementation
    of the field serves both this and the engine's lanes, so they cannot drift apart.
    """
    if work.shape[0] < n_work_lanes(n):  # no bounds checks in compiled code: refuse here
        raise ValueError("rhs: `work` must hold n_work_lanes(n) values")
    tt = np.empty(1)
    tt[0] = t
    _rhs_one(tt, y.reshape((y.shape[0], 1)), p.reshape((p.shape[0], 1)), n,
             dy.reshape((1, dy.shape[0], 1)), 0, work.reshape((work.shape[0], 1)))
    return work[4 * n + 5], work[4 * n + 6]


@njit(cache=True)
def invariants(y, p, n, work):
    """Total linear momentum (Px, Py), total energy E, and a momentum scale sum |p_k|_1.

    The scale uses 1-norms (|px| + |py|, within sqrt 2 of the Euclidean norm): no square
    roots on the per-step path.

    Uses the relative-coordinate kinematics: sleigh velocity = V + u e1 + b w e2. ``work`` must
    hold ``cos theta_i`` and ``sin theta_i`` of this state in its first 2n entries, as
    :func:`rhs` leaves them (the caller evaluates the field at ``y`` anyway: FSAL).
    On fixed ground (``model == 3``) the platform terms vanish.
    """
    M = p[2]
    K = p[3]
    VX = y[2]
    VY = y[3]
    Px = M * VX
    Py = M * VY
    scale = M * (abs(VX) + abs(VY))
    E = 0.5 * M * (VX * VX + VY * VY) + K * (y[0] * y[0] + y[1] * y[1])
    for i in range(n):
        o = 5 + 7 * i
        m = p[o]
        I = p[o + 1]
        b = p[o + 2]
        k = 4 + 5 * i
        u = y[k]
        w = y[k + 1]
        ct = work[i]
        st = work[n + i]
        vx = VX + u * ct - b * w * st
        vy = VY + u * st + b * w * ct
        v2 = vx * vx + vy * vy
        Px += m * vx
        Py += m * vy
        scale += m * (abs(vx) + abs(vy))
        E += 0.5 * m * v2 + 0.5 * I * w * w
    return Px, Py, E, scale


def vector_field(system: System):
    """``f(t, y) -> dy`` over the dynamical states only (4 + 5N), for SciPy and checks."""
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
    return work[3 * n: 4 * n].copy(), np.array([AX, AY])
