"""The ensemble engine: batch == alone, thread-count independence, failures isolated, and
agreement with SciPy's DOP853 at a tight tolerance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import random_system
from scipy.integrate import solve_ivp

from sleighsync import build_system, run_ensemble, simulate
from sleighsync.engine.ensemble import average_window_start
from sleighsync.engine.model import vector_field

SUMMARY_COLS = ("ubar", "omegabar", "thetabar", "omega2bar")


@pytest.fixture(scope="module")
def mixed_systems():
    rng = np.random.default_rng(42)
    systems = []
    for n in (1, 2, 3, 2, 4):
        systems.append(random_system(rng, n))
    systems.append(random_system(rng, 2, model="as-printed"))
    systems.append(random_system(rng, 2, model="as-printed-signfix"))
    systems.append(random_system(rng, 2, model="fixed"))
    return systems


def test_batch_equals_single_runs(mixed_systems):
    res = run_ensemble(mixed_systems, 100.0, average_periods=5)
    tab = res.table()
    for k, sys in enumerate(mixed_systems):
        single = simulate(sys, 100.0, average_periods=5, sample_interval=None).summary
        for name in SUMMARY_COLS:
            got = [tab.loc[k, f"{name}_{i + 1}"] for i in range(sys.n)]
            assert got == list(getattr(single, name))  # bit for bit
        assert tab.loc[k, "platform_amplitude"] == single.platform_amplitude


def test_thread_count_and_sampling_do_not_change_results(mixed_systems):
    a = run_ensemble(mixed_systems, 60.0, average_periods=3, threads=1)
    b = run_ensemble(mixed_systems, 60.0, average_periods=3, threads=2)
    c = run_ensemble(mixed_systems, 60.0, average_periods=3, threads=2, sample_interval=0.37)
    assert np.array_equal(a.summary, b.summary, equal_nan=True)
    ta, tc = a.table(), c.table()
    # sampling costs extra evaluations (DOP853's dense-output stages) but never changes a step
    assert (tc.n_fev > ta.n_fev).all()
    cols = [k for k in ta.columns if k != "n_fev"]
    assert ta[cols].equals(tc[cols])
    assert np.array_equal(a.final, c.final, equal_nan=True)
    # samples interpolate the same solution: the last sample before t_end is close to the end
    assert c.traj.shape[1] == int(60.0 / 0.37) + 1


def test_failure_is_flagged_and_isolated():
    good = [build_system(dphi=d, theta0=[0.5, 2.5]) for d in (0.0, 1.0, 2.0)]
    solo = run_ensemble(good, 100.0, average_periods=5).table()
    # a step-count limit only one of them hits: a system with 20x faster forcing needs more steps
    fast = build_system(dphi=1.0, theta0=[0.5, 2.5], Omega=20.0)
    batch = run_ensemble([good[0], fast, good[1], good[2]], 100.0, average_periods=5,
                         max_steps=int(solo.n_steps.max()) + 10)
    tab = batch.table()
    assert tab.status.tolist() == ["ok", "too many steps", "ok", "ok"]
    assert tab.loc[1, "t_reached"] < 100.0  # stopped early, and says so
    for k_b, k_s in ((0, 0), (2, 1), (3, 2)):
        assert tab.loc[k_b, "ubar_1"] == solo.loc[k_s, "ubar_1"]
    tiny = run_ensemble([good[0]], 100.0, average_periods=5, max_steps=10).table()
    assert tiny.status[0] == "too many steps" and tiny.n_steps[0] == 10


def _scipy_reference(sys, t_end, average_periods):
    f = vector_field(sys)
    n = sys.n
    ns = 4 + 5 * n

    def g(t, y):
        d = np.empty_like(y)
        d[:ns] = f(t, y[:ns])
        d[ns:] = [y[4 + 5 * i] for i in range(n)]
        return d

    y0 = np.zeros(ns + n)
    for i, s in enumerate(sys.sleighs):
        y0[6 + 5 * i] = s.theta0
    t_avg = average_window_start(sys, t_end, average_periods)
    a = solve_ivp(g, (0, t_avg), y0, method="DOP853", rtol=1e-12, atol=1e-14)
    y1 = a.y[:, -1].copy()
    y1[ns:] = 0.0
    b = solve_ivp(g, (t_avg, t_end), y1, method="DOP853", rtol=1e-12, atol=1e-14)
    return b.y[ns:, -1] / (t_end - t_avg)


@pytest.mark.slow
@pytest.mark.parametrize("dphi,theta0", [(math.pi, (3.216, 5.972)), (1.0, (0.3, 4.0))])
def test_agrees_with_scipy_dop853_tight(dphi, theta0):
    sys = build_system(dphi=dphi, theta0=list(theta0))
    ref = _scipy_reference(sys, 150.0, 8)
    for method in ("dop853", "dopri5"):
        s = simulate(sys, 150.0, average_periods=8, method=method, sample_interval=None).summary
        assert np.max(np.abs(np.array(s.ubar) - ref)) < 1e-8, method


def test_vary_builds_variants_and_checks_lengths():
    from sleighsync import System, vary

    base = System.paper(theta0=(0.5, 2.5))
    dphi = np.linspace(0, math.pi, 3)
    th = np.array([[0.0, 1.0], [1.0, 2.0], [2.0, 3.0]])
    systems = vary(base, dphi=dphi, theta0=th)
    assert [s.dphi for s in systems] == list(dphi)
    assert [s.sleigh_values("theta0") for s in systems] == [tuple(r) for r in th]
    tab = run_ensemble(systems, 60.0, average_periods=3).table()
    for k, s in enumerate(systems):
        one = simulate(s, 60.0, average_periods=3, sample_interval=None).summary
        assert tab.loc[k, "ubar_2"] == one.ubar[1]
    with pytest.raises(ValueError, match="one length"):
        vary(base, dphi=[0.0, 1.0], K=[1.0])
    with pytest.raises(ValueError, match="`K`"):
        vary(base, K=[-1.0])


def test_last_sample_lands_on_t_end():
    """arange(n) * dt may overshoot t_end by an ulp; the last sample must still be there."""
    cases = ((build_system(theta0=[0.5, 2.5], Omega=10.0), 0.7, 0.1),
             (build_system(theta0=[0.5, 2.5]), 2 * math.pi, 2 * math.pi / 100))
    for sys, t_end, dt in cases:
        r = run_ensemble([sys], t_end, average_periods=1, sample_interval=dt)
        assert r.sample_t[-1] == t_end
        assert np.isfinite(r.traj[0]).all()
        np.testing.assert_allclose(r.traj[0, -1], r.final[0], rtol=1e-13, atol=1e-15)


def test_non_finite_and_underflow_statuses_isolated():
    good = build_system(theta0=[0.5, 2.5])
    bad_start = build_system(theta0=[0.5, 2.5], u0=1e200, omega0=1e200)  # f overflows
    overflow = build_system(theta0=[0.5, 2.5], B=1e150)  # the first step's estimate overflows
    res = run_ensemble([good, bad_start, overflow, good], 50.0, average_periods=2)
    tab = res.table()
    assert tab.status[0] == "ok" and tab.status[3] == "ok"
    assert tab.status[1] == "non-finite state"
    assert tab.status[2] in ("non-finite state", "step size underflow")
    assert tab.loc[0, "ubar_1"] == tab.loc[3, "ubar_1"]


def test_amplitude_and_speed_extremes_match_dense_samples():
    """Window maxima from the per-step interpolants against a fine dense-output sampling."""
    for dphi in (math.pi / 2, 1.0, math.pi):
        sys = build_system(dphi=dphi, theta0=[0.5, 2.5])
        r = simulate(sys, 200.0, average_periods=5, sample_interval=0.001)
        ds = r.trajectory.sel(time=slice(r.summary.average_window[0], None))
        amp = float(np.hypot(ds.X, ds.Y).max())
        assert abs(r.summary.platform_amplitude - amp) <= 1e-6 * amp
        for i in range(2):
            u = ds.u.values[:, i]
            # cubic Hermite per step (only first derivatives of u are at hand): ~1e-3 relative
            assert abs(r.summary.umax[i] - u.max()) < 5e-4
            assert abs(r.summary.umin[i] - u.min()) < 5e-4


def test_amplitude_bound_never_below_the_interpolant():
    """The engine skips the amplitude search in a step when _r2_bound says the step cannot
    beat the maximum so far; the bound must hold for every interpolant, tight or not."""
    from sleighsync.engine._runner import _quintic, _r2_bound

    rng = np.random.default_rng(5)
    xs = np.linspace(0.0, 1.0, 401)
    worst = 0.0
    for _ in range(3000):
        X0, X1, Y0, Y1 = rng.normal(0, 1, 4)
        VX0, VX1, VY0, VY1, AX0, AX1, AY0, AY1 = rng.normal(0, 3, 8) * rng.uniform(0, 2)
        h = rng.uniform(0.01, 2.0)
        r2 = max(_quintic(X0, VX0, AX0, X1, VX1, AX1, h, x)[0] ** 2
                 + _quintic(Y0, VY0, AY0, Y1, VY1, AY1, h, x)[0] ** 2 for x in xs)
        bound = _r2_bound((X0, VX0, AX0, X1, VX1, AX1), (Y0, VY0, AY0, Y1, VY1, AY1), h)
        assert bound >= r2
        worst = max(worst, r2 / bound)
    assert worst > 0.5  # and it is not vacuous


@pytest.mark.slow
def test_ctrl_c_stops_a_batch_instead_of_running_the_queued_chunks():
    import subprocess
    import sys

    script = (
        "import os, signal, threading, time\n"
        "from sleighsync import build_system, run_ensemble\n"
        "systems = [build_system(dphi=0.001 * k) for k in range(2000)]\n"
        "run_ensemble(systems[:8], 200.0)\n"
        "threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()\n"
        "t0 = time.perf_counter()\n"
        "try:\n"
        "    run_ensemble(systems, 1000.0, threads=2)\n"
        "    print('finished', time.perf_counter() - t0)\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', time.perf_counter() - t0)\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=300)
    word, secs = out.stdout.split()
    # the whole batch takes about 3.5 s on two cores; the interrupt arrives at once
    assert word == "interrupted" and float(secs) < 2.0, out.stdout + out.stderr
