"""Shared pieces of the benchmarks: the paper job, the SciPy baseline, the machine line."""

from __future__ import annotations

import math
import os
import platform
import time

import numpy as np
from scipy.integrate import solve_ivp

from sleighsync import build_system
from sleighsync.engine.ensemble import average_window_start

PAPER_THETA0 = (3.216, 5.972)


def paper_system(dphi=math.pi, theta0=PAPER_THETA0, model="consistent"):
    return build_system(dphi=dphi, theta0=list(theta0), model=model)


def numpy_rhs(system):
    """What a user writes for solve_ivp: (20)-(25) made consistent, NumPy, one 2x2 solve."""
    n = system.n
    m = np.array(system.sleigh_values("m"))
    I = np.array(system.sleigh_values("I"))  # noqa: E741
    b = np.array(system.sleigh_values("b"))
    c = np.array(system.sleigh_values("c"))
    cr = np.array(system.sleigh_values("c_r"))
    B = np.array(system.sleigh_values("B"))
    phi = np.array(system.sleigh_values("phi"))
    M, K, Om = system.platform.M, system.platform.K, system.Omega
    alpha = m * I / (I + m * b * b)

    def f(t, y):
        X, Y, VX, VY = y[:4]
        s = y[4:4 + 5 * n].reshape(n, 5)
        u, w, th = s[:, 0], s[:, 1], s[:, 2]
        ct, st = np.cos(th), np.sin(th)
        tau = B * np.sin(Om * t + phi)
        beta = alpha * (u * w + b * (tau - cr * w) / I)
        Amat = np.array([[M + np.sum(alpha * st * st), -np.sum(alpha * st * ct)],
                         [-np.sum(alpha * st * ct), M + np.sum(alpha * ct * ct)]])
        r = np.array([-2 * K * X + np.sum(c * u * ct + beta * st),
                      -2 * K * Y + np.sum(c * u * st - beta * ct)])
        AX, AY = np.linalg.solve(Amat, r)
        lam = alpha * (-AX * st + AY * ct) + beta
        dy = np.empty_like(y)
        dy[:4] = (VX, VY, AX, AY)
        d = dy[4:4 + 5 * n].reshape(n, 5)
        d[:, 0] = b * w * w - c / m * u - (AX * ct + AY * st)
        d[:, 1] = (-b * lam - cr * w + tau) / I
        d[:, 2] = w
        d[:, 3] = VX + u * ct - b * w * st
        d[:, 4] = VY + u * st + b * w * ct
        if y.size > 4 + 5 * n:  # quadrature of u_i for the average
            dy[4 + 5 * n:] = u
        return dy

    return f


def scipy_ubar(system, t_end=1000.0, average_periods=30, method="RK45", rtol=1e-8,
               atol=1e-10):
    """ubar the way a SciPy user gets it: integrate to the window, then on with a quadrature."""
    n = system.n
    f = numpy_rhs(system)
    y0 = np.zeros(4 + 6 * n)
    for i, s in enumerate(system.sleighs):
        y0[6 + 5 * i] = s.theta0
    t_avg = average_window_start(system, t_end, average_periods)
    t0 = time.perf_counter()
    a = solve_ivp(f, (0.0, t_avg), y0, method=method, rtol=rtol, atol=atol)
    y1 = a.y[:, -1].copy()
    y1[4 + 5 * n:] = 0.0
    b_ = solve_ivp(f, (t_avg, t_end), y1, method=method, rtol=rtol, atol=atol)
    wall = time.perf_counter() - t0
    ubar = b_.y[4 + 5 * n:, -1] / (t_end - t_avg)
    return ubar, wall, a.nfev + b_.nfev


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"
