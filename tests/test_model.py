"""The vector fields against independent transcriptions, and the physics they must obey."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import newton_euler_reference, printed_rhs_reference, random_system

from sleighsync import build_system, simulate
from sleighsync.engine.model import constraint_forces, vector_field


@pytest.mark.parametrize("model,signfix", [("as-printed", False), ("as-printed-signfix", True)])
@pytest.mark.parametrize("n", [1, 2, 3])
def test_printed_rhs_matches_term_by_term_transcription(model, signfix, n):
    rng = np.random.default_rng(10 + n)
    for _ in range(20):
        sys = random_system(rng, n, model=model)
        y = rng.normal(size=4 + 5 * n)
        t = float(rng.uniform(0, 100))
        f = vector_field(sys)
        ref = printed_rhs_reference(t, y, sys, signfix=signfix)
        np.testing.assert_allclose(f(t, y), ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_consistent_rhs_matches_newton_euler_linear_solve(n):
    rng = np.random.default_rng(20 + n)
    for _ in range(20):
        sys = random_system(rng, n)
        y = rng.normal(size=4 + 5 * n)
        t = float(rng.uniform(0, 100))
        np.testing.assert_allclose(vector_field(sys)(t, y), newton_euler_reference(t, y, sys),
                                   rtol=1e-12, atol=1e-12)


def test_consistent_reduces_to_fixed_ground_when_platform_held():
    """A platform of mass M -> oo is held: the consistent field tends to (2)-(3) like 1/M."""
    rng = np.random.default_rng(3)
    y = rng.normal(size=9)
    for M in (1e6, 1e9):
        cons = build_system(n_sleighs=1, M=M, K=1.0, Omega=1.3, b=0.7, c=0.4, c_r=0.9)
        fixed = build_system(n_sleighs=1, M=M, K=1.0, Omega=1.3, b=0.7, c=0.4, c_r=0.9,
                             model="fixed")
        yf = y.copy()
        yf[:4] = 0.0
        yc = yf.copy()
        d = vector_field(cons)(0.3, yc)[4:6] - vector_field(fixed)(0.3, yf)[4:6]
        assert np.max(np.abs(d)) < 50.0 / M
    # fixed ground equals (2)-(3) written out
    s = fixed.sleighs[0]
    u, w, th = yf[4:7]
    tau = s.B * math.sin(1.3 * 0.3 + s.phi)
    J = s.I + s.m * s.b ** 2
    expect = [s.b * w * w - s.c / s.m * u, (-s.m * s.b * u * w - s.c_r * w + tau) / J]
    np.testing.assert_allclose(vector_field(fixed)(0.3, yf)[4:6], expect, rtol=1e-14)


def test_constraint_force_enforces_no_slip_in_consistent_set_only():
    rng = np.random.default_rng(4)
    for model, should_hold in (("consistent", True), ("as-printed", False),
                               ("as-printed-signfix", False)):
        sys = random_system(rng, 2, model=model)
        y = rng.normal(size=14)
        f = vector_field(sys)(0.1, y)
        lam, A = constraint_forces(sys, 0.1, y)
        for i, s in enumerate(sys.sleighs):
            u, w, th = y[4 + 5 * i: 7 + 5 * i]
            e2 = np.array([-math.sin(th), math.cos(th)])
            slip = lam[i] / s.m - A @ e2 - u * w - s.b * f[5 + 5 * i]
            assert (abs(slip) < 1e-12) == should_hold, (model, slip)


@pytest.mark.parametrize("n", [2, 3])
def test_momentum_conserved_when_springs_removed(n):
    """K = 0: no external horizontal force, total linear momentum is constant."""
    rng = np.random.default_rng(30 + n)
    for _ in range(2):
        sys = random_system(rng, n, K=0.0)
        tight = simulate(sys, 100.0, average_periods=5, rtol=1e-10, atol=1e-12,
                         sample_interval=None).summary
        assert tight.status == "ok"
        assert tight.residuals["momentum"] < 1e-9
        assert tight.residuals["power"] < 1e-7
        # the residual is integration error, not model error: it falls with the tolerance
        loose = simulate(sys, 100.0, average_periods=5, rtol=1e-7, atol=1e-7,
                         sample_interval=None).summary
        assert loose.residuals["momentum"] > 10 * tight.residuals["momentum"]


@pytest.mark.parametrize("model", ["as-printed", "as-printed-signfix"])
def test_printed_sets_break_momentum_and_power_balance(model):
    """Documented defect of the printed equations: momentum and power are not balanced."""
    rng = np.random.default_rng(5)
    sys = random_system(rng, 2, model=model, K=0.0)
    s = simulate(sys, 100.0, average_periods=5, sample_interval=None).summary
    assert s.residuals["momentum"] > 1e-3
    assert s.residuals["power"] > 1e-3
    assert s.residuals["constraint"] > 1e-3


def test_power_balance_consistent_with_springs():
    rng = np.random.default_rng(6)
    sys = random_system(rng, 3)
    s = simulate(sys, 100.0, average_periods=5, sample_interval=None).summary
    assert s.residuals_abs["power"] < 1e-7
    assert s.residuals["constraint"] < 1e-10
    # with springs the balance is dP/dt = -2K R: the spring impulse enters with its sign
    assert s.residuals["momentum"] < 1e-6  # integration error ~1e-8; a wrong sign gives O(1)


def _harmonic_balance_U(m, I, b, c, c_r, B, Om):
    U = 0.0
    for _ in range(200):
        W = B / math.sqrt((m * b * U + c_r) ** 2 + ((I + m * b * b) * Om) ** 2)
        U = m * b * W * W / (2 * c)
    return U


@pytest.mark.parametrize("kw", [{}, {"B": 2.0, "c": 0.5}, {"Omega": 2.0, "b": 0.5}])
def test_fixed_ground_limit_cycle(kw):
    sys = build_system(n_sleighs=1, model="fixed", **kw)
    s = simulate(sys, 1000.0, sample_interval=None).summary
    sl = sys.sleighs[0]
    U = _harmonic_balance_U(sl.m, sl.I, sl.b, sl.c, sl.c_r, sl.B, sys.Omega)
    assert abs(s.ubar[0] - U) / U < 0.05
    # averaging (2) over whole periods of the limit cycle: c ubar = m b <omega^2>
    assert abs(sl.c * s.ubar[0] - sl.m * sl.b * s.omega2bar[0]) < 1e-6


def test_paper_dphi_zero_and_pi():
    th0 = (0.5, 2.5)
    s0 = simulate(build_system(dphi=0.0, theta0=list(th0)), sample_interval=None).summary
    assert abs(abs(s0.heading_difference) - math.pi) < 1e-3
    assert s0.platform_amplitude < 1e-6
    assert abs(s0.ubar[0] - s0.ubar[1]) < 1e-8
    sp = simulate(build_system(dphi=math.pi, theta0=list(th0)), sample_interval=None).summary
    for th in sp.thetabar:
        assert abs(th - 0.5 * sum(th0)) < 1e-3
    assert abs(sp.ubar[0] - sp.ubar[1]) < 1e-8


def test_trajectory_dataset_and_positions(paper_system):
    sys = paper_system
    r = simulate(sys, 50.0, average_periods=2, sample_interval=0.1)
    ds = r.trajectory
    assert set(["X", "Y", "Xdot", "Ydot", "u", "omega", "theta", "x", "y", "tau"]) <= set(ds)
    assert ds.sizes["time"] == 501 and ds.sizes["sleigh"] == 2
    # positions follow (14): dx/dt = Xdot + u cos th - b w sin th (central differences)
    t = ds.time.values
    x = ds.x.values[:, 0]
    dxdt = np.gradient(x, t, edge_order=2)
    pred = ds.Xdot.values + ds.u.values[:, 0] * np.cos(ds.theta.values[:, 0]) \
        - ds.omega.values[:, 0] * np.sin(ds.theta.values[:, 0])
    assert np.max(np.abs(dxdt[5:-5] - pred[5:-5])) < 5e-3
    assert ds.attrs["model"] == "consistent"
    np.testing.assert_allclose(ds.tau.values[:, 1], np.sin(t + math.pi), atol=1e-12)
