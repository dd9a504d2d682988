"""Three and four sleighs with alternating and splay phases: the engine's period averages
against an independent SciPy integration of the consistent equations, written out here (the
Newton-Euler form of docs/model.md: one 2x2 solve for the platform's acceleration)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sleighsync import build_system, run_ensemble
from sleighsync.engine.ensemble import average_window_start
from sleighsync.swarm.patterns import heading_pattern, phase_pattern


def _field(system):
    n = system.n
    m, I, b, c, cr, B, phi = (np.array(system.sleigh_values(k)) for k in
                              ("m", "I", "b", "c", "c_r", "B", "phi"))
    M, K, Om = system.platform.M, system.platform.K, system.Omega
    alpha = m * I / (I + m * b * b)

    def f(t, y):
        X, Y, VX, VY = y[:4]
        s = y[4:4 + 5 * n].reshape(n, 5)
        u, w, th = s[:, 0], s[:, 1], s[:, 2]
        ct, st = np.cos(th), np.sin(th)
        tau = B * np.sin(Om * t + phi)
        g = alpha * (u * w + b * (tau - cr * w) / I)
        A = np.array([[M + np.sum(alpha * st * st), -np.sum(alpha * st * ct)],
                      [-np.sum(alpha * st * ct), M + np.sum(alpha * ct * ct)]])
        r = np.array([-2 * K * X + np.sum(c * u * ct + g * st),
                      -2 * K * Y + np.sum(c * u * st - g * ct)])
        AX, AY = np.linalg.solve(A, r)
        lam = alpha * (-AX * st + AY * ct) + g  # the knife edge's lateral force
        dy = np.empty_like(y)
        dy[:4] = (VX, VY, AX, AY)
        d = dy[4:4 + 5 * n].reshape(n, 5)
        d[:, 0] = b * w * w - c / m * u - (AX * ct + AY * st)
        d[:, 1] = (-b * lam - cr * w + tau) / I
        d[:, 2] = w
        d[:, 3] = VX + u * ct - b * w * st
        d[:, 4] = VY + u * st + b * w * ct
        dy[4 + 5 * n:4 + 6 * n] = u   # quadratures for the averages of u and theta
        dy[4 + 6 * n:] = th
        return dy

    return f


def _reference(system, t_end, periods):
    n = system.n
    f = _field(system)
    y0 = np.zeros(4 + 7 * n)
    y0[4 + 2:4 + 5 * n:5] = [s.theta0 for s in system.sleighs]
    t_avg = average_window_start(system, t_end, periods)
    a = solve_ivp(f, (0.0, t_avg), y0, method="DOP853", rtol=1e-12, atol=1e-13)
    y1 = a.y[:, -1].copy()
    y1[4 + 5 * n:] = 0.0
    z = solve_ivp(f, (t_avg, t_end), y1, method="DOP853", rtol=1e-12, atol=1e-13)
    q = z.y[4 + 5 * n:, -1] / (t_end - t_avg)
    return q[:n], q[n:]


@pytest.mark.parametrize("n, pattern", [(3, "alternating"), (3, "splay"), (4, "alternating"),
                                        (4, "splay")])
def test_n_sleighs_agree_with_an_independent_integration(n, pattern):
    system = build_system(n_sleighs=n, phi=phase_pattern(pattern, n),
                          theta0=heading_pattern("random:4", n))
    t_end, periods = 120.0, 10
    row = run_ensemble([system], t_end, average_periods=periods, rtol=1e-11,
                       atol=1e-12).table().iloc[0]
    ubar, thetabar = _reference(system, t_end, periods)
    got_u = np.array([row[f"ubar_{i}"] for i in range(1, n + 1)])
    got_th = np.array([row[f"thetabar_{i}"] for i in range(1, n + 1)])
    assert np.max(np.abs(got_u - ubar)) < 1e-6
    assert np.max(np.abs(got_th - thetabar)) < 1e-6
    assert not math.isclose(got_u.max(), got_u.min())  # distinct sleighs: a real test of N
