"""Tableau identities, convergence orders and dense output against an exact solution."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sleighsync import build_system
from sleighsync.engine._runner import dense_eval, rk_step
from sleighsync.engine.model import initial_state, n_state, n_work_lanes, pack_params, rhs
from sleighsync.engine.tableaux import TABLEAUX, make_tableau


@pytest.mark.parametrize("name", list(TABLEAUX))
def test_tableau_identities(name):
    tab = TABLEAUX[name]
    s = tab.stages
    assert abs(tab.B.sum() - 1.0) < 1e-14
    np.testing.assert_allclose(tab.A[:s, :s].sum(axis=1), tab.C[:s], atol=1e-14)
    assert abs(tab.E.sum()) < 1e-14  # both weights integrate constants exactly
    if name == "dopri5":
        # FSAL: the last row of A is B; order conditions up to 5 for the quadrature part
        np.testing.assert_allclose(tab.A[s, :s], tab.B, atol=1e-15)
        c = tab.C[:s]
        for k in range(5):
            assert abs(tab.B @ c ** k - 1.0 / (k + 1)) < 1e-14
        # and two of the tree conditions of order 3 and 4
        A = tab.A[:s, :s]
        assert abs(tab.B @ A @ c - 1 / 6) < 1e-14
        assert abs(tab.B @ (c * (A @ c)) - 1 / 8) < 1e-14
    else:
        c = tab.C[:s]
        for k in range(8):
            assert abs(tab.B @ c ** k - 1.0 / (k + 1)) < 1e-13


def _dopri5_kwargs():
    tab = TABLEAUX["dopri5"]
    return dict(A=tab.A.copy(), B=tab.B.copy(), C=tab.C.copy(), E=tab.E.copy(), P=tab.P.copy(),
                order=5, error_order=4, embedded_order=4)


@pytest.mark.parametrize("break_it, message", [
    (lambda kw: kw["B"].__setitem__(2, kw["B"][2] + 1e-9), "FSAL row"),
    (lambda kw: (kw["B"].__setitem__(2, kw["B"][2] + 1e-9),
                 kw["A"][6].__setitem__(2, kw["A"][6, 2] + 1e-9)), "row sums"),
    (lambda kw: kw["A"].__setitem__((1, 3), 0.1), "strictly lower triangular"),
    (lambda kw: kw["E"].__setitem__(0, kw["E"][0] + 1e-6), "embedded solution"),
    (lambda kw: kw.update(order=6), "order-6 quadrature"),
    (lambda kw: kw["P"].__setitem__((2, 1), 0.0), "dense polynomial"),
])
def test_make_tableau_refuses_a_broken_method(break_it, message):
    make_tableau("dopri5", **_dopri5_kwargs())  # the intact table passes
    kw = _dopri5_kwargs()
    break_it(kw)
    with pytest.raises(ValueError, match=message):
        make_tableau("dopri5-broken", **kw)


def _exact_problem():
    """Consistent model, one sleigh at theta = 0, no damping along u, no torque:
    the platform oscillates as X0 cos(w t), w = sqrt(2K/M), and u = X0 w sin(w t)."""
    sys = build_system(n_sleighs=1, c=0.0, B=0.0, M=1.5, K=1.2, X0=0.3, theta0=0.0)
    w = math.sqrt(2 * 1.2 / 1.5)
    return sys, w


def _fixed_step(name, h, t_end):
    sys, w = _exact_problem()
    tab = TABLEAUX[name]
    p = pack_params(sys)
    y = initial_state(sys)
    ny = y.size
    n = 1
    work = np.zeros(n_work_lanes(1))
    f0 = np.zeros(ny)
    rhs(0.0, y, p, n, f0, work)
    K = np.zeros((tab.stages + 1, ny))
    ytmp, ynew = np.zeros(ny), np.zeros(ny)
    t = 0.0
    for _ in range(int(round(t_end / h))):
        rk_step(t, y, f0, h, p, n, tab, K, ytmp, ynew, work,
                n_state(n), 1e-6, 1e-6, ny)
        y[:] = ynew
        f0[:] = K[tab.stages]
        t += h
    exact = np.array([0.3 * math.cos(w * t), 0.3 * w * math.sin(w * t)])
    return np.max(np.abs(np.array([y[0], y[4]]) - exact))


@pytest.mark.parametrize("name,order,hs", [("dopri5", 5, (0.2, 0.1, 0.05)),
                                           ("dop853", 8, (0.8, 0.4, 0.2))])
def test_empirical_order(name, order, hs):
    errs = [_fixed_step(name, h, 8.0) for h in hs]
    rates = [math.log2(errs[i] / errs[i + 1]) for i in range(len(errs) - 1)]
    assert all(abs(r - order) < 0.5 for r in rates), (errs, rates)


@pytest.mark.parametrize("name,order", [("dopri5", 4), ("dop853", 7)])
def test_dense_output_order(name, order):
    """Mid-step interpolant error shrinks like h^(order+1) (local error of the interpolant)."""
    sys, w = _exact_problem()
    tab = TABLEAUX[name]
    p = pack_params(sys)
    errs = []
    hs = (0.4, 0.2) if name == "dopri5" else (1.2, 0.6)
    for h in hs:
        y = initial_state(sys)
        ny = y.size
        work = np.zeros(n_work_lanes(1))
        f0 = np.zeros(ny)
        rhs(0.0, y, p, 1, f0, work)
        K = np.zeros((tab.stages + 1, ny))
        ytmp, ynew, out = np.zeros(ny), np.zeros(ny), np.zeros(ny)
        Kx = np.zeros((max(tab.A_ext.shape[0], 1), ny))
        rk_step(0.0, y, f0, h, p, 1, tab, K, ytmp, ynew, work,
                5, 1e-6, 1e-6, ny)
        dense_eval(tab, 0.0, h, y, ynew, K, 0.5, p,
                   1, out, ytmp, work, Kx, False)
        errs.append(abs(out[0] - 0.3 * math.cos(w * 0.5 * h)))
    rate = math.log2(errs[0] / errs[1])
    assert rate > order + 0.5, (errs, rate)


def test_adaptive_error_follows_tolerance():
    """Tighter rtol gives a proportionally smaller global error on the exact problem."""
    from sleighsync import simulate

    sys, w = _exact_problem()
    errs = []
    for rtol in (1e-6, 1e-9):
        r = simulate(sys, 20.0, average_periods=1, rtol=rtol, atol=rtol * 1e-2,
                     sample_interval=20.0)
        X_end = float(r.trajectory.X.values[-1])
        errs.append(abs(X_end - 0.3 * math.cos(w * 20.0)))
    assert errs[1] < errs[0] * 1e-2
    assert errs[1] < 1e-8


def test_tableaux_equal_scipy_coefficients():
    """A second, independent source for the coefficients: SciPy's RK45 and DOP853 tables."""
    from scipy.integrate._ivp import dop853_coefficients as d8
    from scipy.integrate._ivp import rk

    t5 = TABLEAUX["dopri5"]
    np.testing.assert_allclose(t5.A[:6, :5], rk.RK45.A, rtol=0, atol=1e-15)
    np.testing.assert_allclose(t5.B, rk.RK45.B, rtol=0, atol=1e-15)
    np.testing.assert_allclose(t5.C[:6], rk.RK45.C, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.abs(t5.E), np.abs(rk.RK45.E), rtol=0, atol=1e-15)
    np.testing.assert_allclose(t5.P, rk.RK45.P, rtol=1e-14, atol=1e-15)
    t8 = TABLEAUX["dop853"]
    s = d8.N_STAGES
    np.testing.assert_array_equal(t8.A[:s, :s], d8.A[:s, :s])
    np.testing.assert_array_equal(t8.B, d8.B)
    np.testing.assert_array_equal(t8.E[:len(d8.E5)], d8.E5)
    np.testing.assert_array_equal(t8.E3[:len(d8.E3)], d8.E3)
    np.testing.assert_array_equal(t8.D, d8.D)
    np.testing.assert_array_equal(t8.A_ext, d8.A[s + 1:])


def _fixed_step_paper(name, h, t_end):
    """Fixed steps on the full nonlinear paper system (two sleighs, forcing, platform)."""
    import math as _m

    sys = build_system(dphi=_m.pi / 3, theta0=[0.5, 2.5], u0=[0.1, -0.05], omega0=[0.2, 0.1])
    tab = TABLEAUX[name]
    p = pack_params(sys)
    y = initial_state(sys)
    ny, n = y.size, 2
    work, f0 = np.zeros(n_work_lanes(n)), np.zeros(ny)
    rhs(0.0, y, p, n, f0, work)
    K = np.zeros((tab.stages + 1, ny))
    ytmp, ynew = np.zeros(ny), np.zeros(ny)
    for k in range(int(round(t_end / h))):
        rk_step(k * h, y, f0, h, p, n, tab, K, ytmp, ynew, work,
                n_state(n), 1e-6, 1e-6, ny)
        y[:] = ynew
        f0[:] = K[tab.stages]
    return y[: n_state(n)].copy()


@pytest.mark.parametrize("name,order,hs", [("dopri5", 5, (0.2, 0.1, 0.05)),
                                           ("dop853", 8, (0.4, 0.2, 0.1))])
def test_empirical_order_nonlinear(name, order, hs):
    """The linear test problem sees only part of the order conditions; this one sees all."""
    ref = _fixed_step_paper("dop853", 0.0125, 4.0)
    errs = [np.max(np.abs(_fixed_step_paper(name, h, 4.0) - ref)) for h in hs]
    rates = [math.log2(errs[i] / errs[i + 1]) for i in range(len(errs) - 1)]
    assert all(r > order - 0.6 for r in rates), (errs, rates)
