"""Independent reference implementations and random systems for the tests (imported)."""

from __future__ import annotations

import math

import numpy as np


def printed_rhs_reference(t, y, sys, signfix=False):
    """Term-by-term transcription of the paper's (20)-(25), (14)-(15) with a full linear solve.

    Unknowns (Xdd, Ydd, lam_1..lam_N) from (23), (24), (25) solved together (no Schur
    complement, unlike the package), then (20), (21), (22), (14), (15).
    """
    n = sys.n
    M, K, Om = sys.platform.M, sys.platform.K, sys.Omega
    X, Y, VX, VY = y[:4]
    Amat = np.zeros((2 + n, 2 + n))
    rhs = np.zeros(2 + n)
    Amat[0, 0] = M
    Amat[1, 1] = M
    rhs[0] = -2 * K * X
    rhs[1] = -2 * K * Y
    vals = []
    for i, s in enumerate(sys.sleighs):
        u, w, th = y[4 + 5 * i: 7 + 5 * i]
        tau = s.B * math.sin(Om * t + s.phi)
        vals.append((u, w, th, tau))
        # (23): M Xdd = sum(2 lam sin th + c u cos th) - 2 K X
        Amat[0, 2 + i] = -2 * math.sin(th)
        rhs[0] += s.c * u * math.cos(th)
        # (24): M Ydd = sum(-2 lam cos th + c u sin th) - 2 K Y
        Amat[1, 2 + i] = 2 * math.cos(th)
        rhs[1] += s.c * u * math.sin(th)
        # (25): lam (1 + m b^2/I) = m(-2 Xdd sin + 2 Ydd cos + u w -(tau - c_r w)/I)
        torque = (s.b if signfix else -1.0) * (tau - s.c_r * w) / s.I
        Amat[2 + i, 2 + i] = 1 + s.m * s.b ** 2 / s.I
        Amat[2 + i, 0] = 2 * s.m * math.sin(th)
        Amat[2 + i, 1] = -2 * s.m * math.cos(th)
        rhs[2 + i] = s.m * (u * w + torque)
    sol = np.linalg.solve(Amat, rhs)
    Xdd, Ydd, lam = sol[0], sol[1], sol[2:]
    dy = np.zeros(4 + 5 * n)
    dy[:4] = (VX, VY, Xdd, Ydd)
    for i, s in enumerate(sys.sleighs):
        u, w, th, tau = vals[i]
        dy[4 + 5 * i] = (-s.c / s.m * u + s.b * w ** 2
                         - 2 * Xdd * math.cos(th) - 2 * Ydd * math.sin(th))
        dy[5 + 5 * i] = (-s.b * lam[i] - s.c_r * w + tau) / s.I
        dy[6 + 5 * i] = w
        dy[7 + 5 * i] = VX + u * math.cos(th) - s.b * w * math.sin(th)
        dy[8 + 5 * i] = VY + u * math.sin(th) + s.b * w * math.cos(th)
    return dy


def newton_euler_reference(t, y, sys):
    """Consistent equations from Newton-Euler, solved as one linear system.

    Unknowns: A = (AX, AY), and per sleigh udot, wdot, lam. Equations per sleigh:
    m (A.e1 + udot - b w^2) = -c u;  m (A.e2 + u w + b wdot) = lam;  I wdot = -b lam - c_r w + tau;
    platform: M A = -2K R + sum(c u e1 - lam e2).
    """
    n = sys.n
    M, K, Om = sys.platform.M, sys.platform.K, sys.Omega
    X, Y, VX, VY = y[:4]
    N = 2 + 3 * n
    Amat = np.zeros((N, N))
    b = np.zeros(N)
    Amat[0, 0] = M
    Amat[1, 1] = M
    b[0] = -2 * K * X
    b[1] = -2 * K * Y
    for i, s in enumerate(sys.sleighs):
        u, w, th = y[4 + 5 * i: 7 + 5 * i]
        tau = s.B * math.sin(Om * t + s.phi)
        e1 = np.array([math.cos(th), math.sin(th)])
        e2 = np.array([-math.sin(th), math.cos(th)])
        iu, iw, il = 2 + 3 * i, 3 + 3 * i, 4 + 3 * i
        # platform rows: M A + sum lam e2 = -2KR + sum c u e1
        Amat[0, il] = e2[0]
        Amat[1, il] = e2[1]
        b[0] += s.c * u * e1[0]
        b[1] += s.c * u * e1[1]
        # forward: m A.e1 + m udot = -c u + m b w^2
        Amat[iu, 0:2] = s.m * e1
        Amat[iu, iu] = s.m
        b[iu] = -s.c * u + s.m * s.b * w * w
        # transverse: m A.e2 + m b wdot - lam = -m u w
        Amat[iw, 0:2] = s.m * e2
        Amat[iw, iw] = s.m * s.b
        Amat[iw, il] = -1.0
        b[iw] = -s.m * u * w
        # yaw: I wdot + b lam = tau - c_r w
        Amat[il, iw] = s.I
        Amat[il, il] = s.b
        b[il] = tau - s.c_r * w
    sol = np.linalg.solve(Amat, b)
    dy = np.zeros(4 + 5 * n)
    dy[:4] = (VX, VY, sol[0], sol[1])
    for i, s in enumerate(sys.sleighs):
        u, w, th = y[4 + 5 * i: 7 + 5 * i]
        dy[4 + 5 * i] = sol[2 + 3 * i]
        dy[5 + 5 * i] = sol[3 + 3 * i]
        dy[6 + 5 * i] = w
        dy[7 + 5 * i] = VX + u * math.cos(th) - s.b * w * math.sin(th)
        dy[8 + 5 * i] = VY + u * math.sin(th) + s.b * w * math.cos(th)
    return dy


def random_system(rng, n, model="consistent", K=None, **kw):
    from sleighsync import build_system

    params = dict(
        m=list(rng.uniform(0.5, 2.0, n)), I=list(rng.uniform(0.5, 2.0, n)),
        b=list(rng.uniform(0.3, 1.5, n)), c=list(rng.uniform(0.2, 1.5, n)),
        c_r=list(rng.uniform(0.2, 1.5, n)), B=list(rng.uniform(0.5, 1.5, n)),
        phi=list(rng.uniform(0, 2 * math.pi, n)), theta0=list(rng.uniform(0, 2 * math.pi, n)),
        u0=list(rng.uniform(-0.3, 0.3, n)), omega0=list(rng.uniform(-0.3, 0.3, n)),
        M=float(rng.uniform(0.5, 2.0)), K=float(rng.uniform(0.5, 2.0)) if K is None else K,
        Omega=float(rng.uniform(0.8, 1.5)), Xdot0=float(rng.uniform(-0.2, 0.2)),
        Ydot0=float(rng.uniform(-0.2, 0.2)), X0=float(rng.uniform(-0.2, 0.2)),
    )
    params.update(kw)
    return build_system(n_sleighs=n, model=model, **params)
