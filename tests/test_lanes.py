"""The lane engine's building blocks, each against the plain scalar code it replaces.

The engine advances ``LANES`` trajectories side by side (``model.rhs_lanes``,
``stepper.make_lane_stepper``, the ``_vec`` lane values, ``_simd.make_vsincos``,
``trig.sincos_reduced``). Each lane must do exactly what the scalar field and stepper do,
whatever its neighbours hold: these tests demand bit-for-bit equality, and 1 ulp of libm for
the sine and cosine.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import random_system
from numba import njit

from sleighsync import build_system, run_ensemble
from sleighsync.engine._runner import rk_step, rk_step_lanes
from sleighsync.engine._simd import make_vsincos
from sleighsync.engine._vec import lane_ops
from sleighsync.engine.layout import GF_NFEV, N_SF
from sleighsync.engine.model import (
    LANES,
    feed_rows,
    initial_state,
    n_state,
    n_total,
    n_work_lanes,
    pack_params,
    rhs,
    rhs_lanes,
    work_rows,
)
from sleighsync.engine.tableaux import TABLEAUX
from sleighsync.engine.trig import REDUCTION_LIMIT, in_range, sincos_reduced


@njit
def _sincos_many(xs, out):
    for k in range(xs.shape[0]):
        s, c = sincos_reduced(xs[k])
        out[k, 0] = s
        out[k, 1] = c


def _ulps(got, ref):
    return np.abs(got - ref) / np.spacing(np.abs(ref))


def test_sincos_within_one_ulp_of_libm():
    rng = np.random.default_rng(0)
    k = np.arange(-40000, 40000)
    xs = np.concatenate([
        rng.uniform(-4, 4, 500_000),
        rng.uniform(-REDUCTION_LIMIT, REDUCTION_LIMIT, 500_000),
        k * (np.pi / 2),  # the doubles nearest the multiples of pi/2: worst cancellation
        k * (np.pi / 2) + rng.normal(0, 1e-9, k.size),
        rng.normal(0, 1e-6, 10_000),
        np.nextafter(REDUCTION_LIMIT, 0) * np.array([1.0, -1.0]),
    ])
    out = np.empty((xs.size, 2))
    _sincos_many(xs, out)
    assert _ulps(out[:, 0], np.sin(xs)).max() <= 1.0
    assert _ulps(out[:, 1], np.cos(xs)).max() <= 1.0


@pytest.mark.parametrize("W", [1, 4])
def test_vector_sincos_is_the_scalar_sincos(W):
    """``_simd.make_vsincos``: every element bit-for-bit ``sincos_reduced``, in place too; an
    argument outside the range (or NaN) gives sin 0, cos 1 instead of undefined values."""
    vsincos = make_vsincos(W)

    @njit
    def many(xs, s, c):
        for k in range(0, xs.shape[0], W):
            vsincos(xs, k, s, k, c, k)

    rng = np.random.default_rng(3)
    k = np.arange(-20000, 20000)
    xs = np.concatenate([rng.uniform(-4, 4, 200_000),
                         rng.uniform(-REDUCTION_LIMIT, REDUCTION_LIMIT, 200_000),
                         k * (np.pi / 2), k * (np.pi / 2) + rng.normal(0, 1e-9, k.size)])
    ref = np.empty((xs.size, 2))
    _sincos_many(xs, ref)
    s, c = np.empty_like(xs), np.empty_like(xs)
    many(xs, s, c)
    assert np.array_equal(s, ref[:, 0]) and np.array_equal(c, ref[:, 1])
    inplace = xs.copy()
    many(inplace, inplace, c)  # sines written over their arguments
    assert np.array_equal(inplace, ref[:, 0])
    bad = np.array([REDUCTION_LIMIT, np.nan, -np.inf, 1e300, -REDUCTION_LIMIT, np.inf, -np.nan,
                    -1e300] * W)[: 8 * W]
    many(bad, s[: bad.size], c[: bad.size])
    assert (s[: bad.size] == 0.0).all() and (c[: bad.size] == 1.0).all()


def test_field_takes_libm_outside_the_reduction_range():
    """Headings and forcing phases beyond |x| = 1e5 (and NaN) take libm's sin and cos."""
    for x in (REDUCTION_LIMIT, -REDUCTION_LIMIT, 3.7e5, 1e22, -1e300, np.inf, -np.inf, np.nan):
        assert not in_range(x)
    assert in_range(np.nextafter(REDUCTION_LIMIT, 0)) and in_range(-1.0)
    sys = build_system(dphi=0.7)
    p = pack_params(sys)
    n = 2
    for th, t in ((2.5e5, 3.7e5), (-1e22, 2.0e6), (np.nan, 1e22)):
        y = initial_state(sys)
        y[6] = th
        work = np.zeros(n_work_lanes(n))
        rhs(t, y, p, n, np.zeros_like(y), work)
        with np.errstate(invalid="ignore"):
            ref = np.cos(th), np.sin(th)
        wc, ws = work_rows(n)[:2]
        np.testing.assert_array_equal(work[[wc, ws]], ref)  # heading of sleigh 1: libm's
        ph = sys.Omega * t  # row n of the trig blocks: sin and cos of the forcing phase
        np.testing.assert_array_equal(work[[ws + n, wc + n]], [math.sin(ph), math.cos(ph)])


@pytest.mark.parametrize("L", [1, 4])
def test_lane_values_are_the_scalar_operations(L):
    """``_vec``: the f64x4 operations (and their one-lane forms) give each lane the bits of the
    scalar code, fused multiply-adds, division, negation, abs and Python's max (NaN: as
    ``max``, the second argument only when it is greater) included."""
    ld, st, splat, lane, vabs, vmax = lane_ops(L)

    @njit(fastmath={"contract"}, error_model="numpy")  # IEEE division by zero
    def expr(a, b, c):  # compiled once for floats and once for f64x4 values
        r = -a * b * c + 2.0 * a - b / c
        r = r + (a * b - c * c)
        r = r - 0.5 * (a * c + b * b)
        r = r * c
        r = r / (1.0 + b * b)
        return 3.0 - r / 7.0 + (a - 0.5) / b - 2.0 / (c - 1.5)

    @njit(fastmath={"contract"}, error_model="numpy")
    def scalar(x, y, z, out):
        for k in range(x.shape[0]):
            a, b, c = x[k], y[k], z[k]
            r = expr(a, b, c)
            out[k, 0] = r
            out[k, 1] = max(abs(a), abs(b))
            out[k, 2] = max(b, a)

    @njit(fastmath={"contract"}, error_model="numpy")
    def lanes(x, y, z, out, read):
        for k in range(0, x.shape[0], L):
            a, b, c = ld(x, k), ld(y, k), ld(z, k)
            r = expr(a, b, c)
            st(out, k, r)
            st(out, x.shape[0] + k, vmax(vabs(a), vabs(b)))
            st(out, 2 * x.shape[0] + k, vmax(b, a))
            for m in range(L):  # lane() reads what st() stored
                read[k + m] = lane(r, m)
        read[-1] = lane(splat(0.25), L - 1)

    rng = np.random.default_rng(L)
    x, y, z = (rng.normal(size=4000) * 10.0 ** rng.integers(-8, 8, 4000) for _ in range(3))
    x[:8] = [np.nan, 1.0, -0.0, 0.0, np.inf, -np.inf, 3.0, np.nan]
    y[:8] = [1.0, np.nan, 0.0, -0.0, 1.0, np.nan, -np.inf, np.nan]
    ref = np.empty((x.size, 3))
    scalar(x, y, z, ref)
    got, read = np.empty(3 * x.size), np.empty(x.size + 1)
    lanes(x, y, z, got, read)
    np.testing.assert_array_equal(read, np.append(got[: x.size], 0.25))
    got = got.reshape(3, x.size)
    np.testing.assert_array_equal(got.T, ref)  # NaN where the scalar code has NaN
    assert np.array_equal(np.signbit(got.T), np.signbit(ref))  # and the same signs of zero


def _lane_inputs(model, n, seed):
    """LANES different systems (one equation set, n sleighs) at random states and times."""
    rng = np.random.default_rng(seed)
    systems = [random_system(rng, n, model=model) for _ in range(LANES)]
    ny = n_total(n)
    P = np.stack([pack_params(s) for s in systems], axis=1).copy()
    Y = rng.normal(size=(ny, LANES))
    Y[4 + 2::5][:n] *= 3.0  # headings over several turns
    Y[6, 0] = 2.5e5  # one heading beyond the reduction range: the libm path
    t = rng.uniform(0, 1000, LANES)
    t[-1] = 3e5  # and one forcing phase beyond it
    return systems, P, Y, t


@pytest.mark.parametrize("model", ["consistent", "as-printed", "as-printed-signfix", "fixed"])
@pytest.mark.parametrize("n", [1, 2, 3])
def test_lane_field_is_the_scalar_field_in_every_lane(model, n):
    systems, P, Y, t = _lane_inputs(model, n, seed=n)
    ny = n_total(n)
    K = np.full((3, ny, LANES), np.nan)
    work = np.zeros((n_work_lanes(n), LANES))
    rhs_lanes(t, Y, P, n, K, 1, work)
    for lane in range(LANES):
        dy = np.zeros(ny)
        w1 = np.zeros(n_work_lanes(n))
        rhs(t[lane], Y[:, lane].copy(), P[:, lane].copy(), n, dy, w1)
        assert np.array_equal(K[1, :, lane], dy), lane
        # what invariants() and the constraint diagnostics read: trig (with the forcing
        # phase's, row n) and lam
        wc, ws, _, _, wl, _ = work_rows(n)
        for r in (wc, ws):
            assert np.array_equal(work[r: r + n + 1, lane], w1[r: r + n + 1])
        assert np.array_equal(work[wl: wl + n, lane], w1[wl: wl + n])
    assert np.isnan(K[0]).all() and np.isnan(K[2]).all()  # only row si is written


@pytest.mark.parametrize(("method", "model", "n"), [
    ("dopri5", "consistent", 2), ("dop853", "consistent", 2), ("dop853", "consistent", 1),
    ("dop853", "as-printed", 3), ("dopri5", "fixed", 3)])
def test_lane_step_is_the_scalar_step_in_every_lane(method, model, n):
    """One step of the lane stepper (stage sums five rows at a time, the last group repeating
    its last row for n = 1 and 3) against rk_step lane by lane."""
    tab = TABLEAUX[method]
    systems, P, Y, t = _lane_inputs(model, n, seed=7)
    ny = n_total(n)
    ns = n_state(n)
    Y[6, 0] = 1.0
    t[-1] = 12.0
    h = np.array([0.3, 0.01, 0.77, 1e-4] * LANES)[:LANES]
    S = tab.stages
    K = np.zeros((S + 1, ny, LANES))
    work = np.zeros((n_work_lanes(n), LANES))
    rhs_lanes(t, Y, P, n, K, 0, work)
    Yt, Yn = np.zeros((ny, LANES)), np.zeros((ny, LANES))
    tt, err = np.zeros(LANES), np.zeros(LANES)
    rk_step_lanes(t, Y, h, P, n, tab, K, Yt, Yn, work, ns,
                  1e-8, 1e-8, feed_rows(n), tt, err)
    for lane in range(LANES):
        y = Y[:, lane].copy()
        p = P[:, lane].copy()
        f0 = np.zeros(ny)
        w1 = np.zeros(n_work_lanes(n))
        rhs(t[lane], y, p, n, f0, w1)
        K1 = np.zeros((S + 1, ny))
        yt, yn = np.zeros(ny), np.zeros(ny)
        e = rk_step(t[lane], y, f0, h[lane], p, n, tab, K1, yt,
                    yn, w1, ns, 1e-8, 1e-8, ns)
        assert np.array_equal(Yn[:, lane], yn)
        assert np.array_equal(K[:, :, lane], K1)
        assert err[lane] == e


def test_a_row_does_not_depend_on_its_batch_or_lane():
    """The same system first, in the middle, last and alone, among batches of every size
    around the lane count: the same bits every time (idle lanes, refilled lanes, chunks, and
    the one-lane runner that takes batches smaller than LANES against the LANES-lane one)."""
    from sleighsync.engine._runner import RUNNERS

    assert set(RUNNERS) == {1, LANES}
    rng = np.random.default_rng(11)
    target = build_system(dphi=1.3, theta0=[0.4, 2.9])
    others = [random_system(rng, 2) for _ in range(2 * LANES + 1)]
    alone = run_ensemble([target], 60.0, average_periods=3).summary[0]
    for size in (2, LANES - 1, LANES, LANES + 1, 2 * LANES + 2):
        for pos in sorted({0, size // 2, size - 1}):
            batch = others[: size - 1]
            batch = batch[:pos] + [target] + batch[pos:]
            for threads in (1, 2) if size > LANES else (2,):
                got = run_ensemble(batch, 60.0, average_periods=3, threads=threads)
                assert np.array_equal(got.summary[pos], alone, equal_nan=True), (size, pos)


def test_sampled_trajectory_matches_the_final_state_and_the_start():
    sys = build_system(dphi=math.pi / 3, theta0=[1.0, 2.0])
    res = run_ensemble([sys, sys], 50.0, average_periods=2, sample_interval=0.5)
    assert np.array_equal(res.traj[0], res.traj[1])
    ns = n_state(2)
    np.testing.assert_array_equal(res.traj[0, 0], initial_state(sys)[:ns])
    np.testing.assert_allclose(res.traj[0, -1], res.final[0], rtol=0, atol=1e-12)


def _one_at_a_time(system, t_end, average_periods, sample_interval, method="dop853",
                   rtol=1e-8, atol=1e-8, max_steps=2_000_000):
    """The engine's algorithm for one trajectory, driven from Python with the scalar compiled
    field and stepper (rk_step, initial_step, dense_eval) and no lanes, no bound on the
    amplitude search, no chunks: the reference the lane engine must equal to the bit."""
    from sleighsync.engine._runner import (
        _cubic_extrema,
        _max_r2_quintic,
        dense_eval,
        initial_step,
    )
    from sleighsync.engine.ensemble import average_window_start
    from sleighsync.engine.layout import GF_T_AVG, N_GF, N_SF, N_SLEIGH_Q, N_WINDOW_Q
    from sleighsync.engine.model import invariants
    from sleighsync.engine.stepper import pi_control

    tab = TABLEAUX[method]
    n = system.n
    p = pack_params(system)
    y = initial_state(system)
    ny, ns = y.size, n_state(n)
    qs, qg = ns, ns + N_SLEIGH_Q * n
    S = tab.stages
    t_avg = average_window_start(system, t_end, average_periods)
    nsamp = int(math.floor(t_end / sample_interval + 1e-9)) + 1
    sample_t = np.minimum(np.arange(nsamp) * sample_interval, t_end)
    traj = np.full((nsamp, ns), np.nan)
    summ = np.full(N_SF * n + N_GF, np.nan)
    f0, f1, ytmp, ynew, yout = (np.zeros(ny) for _ in range(5))
    K = np.zeros((S + 1, ny))
    Kx = np.zeros((max(tab.A_ext.shape[0], 1), ny))
    work = np.zeros(n_work_lanes(n))
    rhs(0.0, y, p, n, f0, work)
    P0x, P0y, E0, sc0 = invariants(y, p, n, work)
    h = initial_step(0.0, y, f0, p, n, ns, tab.error_order, rtol, atol, ytmp, f1, work)
    t, nfev, nsteps, nrej, isamp = 0.0, 2, 0, 0, 0
    in_window = t_avg <= 0.0
    traj[0] = y[:ns]
    isamp = 1
    err_prev, rejected, status = 1e-4, False, 0
    res_mom2 = res_pow = res_con = flux = 0.0
    pscale, emax = sc0, abs(E0)
    summ[5::N_SF][:n], summ[6::N_SF][:n] = np.inf, -np.inf
    amp2 = 0.0
    while t < t_end and status == 0:
        target = t_end if in_window else t_avg
        hh, land = h, False
        if t + hh >= target or t + 1.0000001 * hh >= target:
            hh, land = target - t, True
        err = rk_step(t, y, f0, hh, p, n, tab, K, ytmp, ynew,
                      work, ns, rtol, atol, ns)
        nfev += S
        bad = not (err == err) or err == np.inf
        accept, hnew = pi_control(1e10 if bad else err, err_prev, hh, rejected,
                                  tab.error_order)
        if not accept:
            nrej, rejected, h = nrej + 1, True, hnew
            if not (h >= 1e-13 * max(1.0, abs(t))):
                status = 1 if bad else 2
            continue
        if not np.isfinite(ynew).all():
            status = 1
            break
        tnew = target if land else t + hh
        Px, Py, En, sc = invariants(ynew, p, n, work)
        dpx = Px - P0x + 2.0 * p[3] * ynew[qg]
        dpy = Py - P0y + 2.0 * p[3] * ynew[qg + 1]
        res_mom2 = max(res_mom2, dpx * dpx + dpy * dpy)
        pscale = max(pscale, sc)
        res_pow = max(res_pow, abs(En - E0 - ynew[qg + 2]))
        emax = max(emax, abs(En))
        flux += abs(ynew[qg + 2] - y[qg + 2])
        for i in range(n):
            res_con = max(res_con, abs(ynew[qs + N_SLEIGH_Q * i + 5]))
        have_ext = False
        while isamp < nsamp and sample_t[isamp] <= tnew:
            have_ext = dense_eval(tab, t, hh, y, ynew,
                                  K, (sample_t[isamp] - t) / hh, p, n, yout, ytmp, work, Kx,
                                  have_ext)
            traj[isamp] = yout[:ns]
            isamp += 1
        if have_ext:
            nfev += tab.A_ext.shape[0]
        if in_window:
            amp2 = max(amp2, _max_r2_quintic((y[0], y[2], K[0, 2], ynew[0], ynew[2], K[S, 2]),
                                             (y[1], y[3], K[0, 3], ynew[1], ynew[3], K[S, 3]),
                                             hh))
            for i in range(n):
                k = 4 + 5 * i
                lo, hi = _cubic_extrema(y[k], K[0, k], ynew[k], K[S, k], hh)
                summ[i * N_SF + 5] = min(summ[i * N_SF + 5], lo)
                summ[i * N_SF + 6] = max(summ[i * N_SF + 6], hi)
        y, ynew = ynew.copy(), y
        f0[:] = K[S]
        t, nsteps, err_prev, rejected, h = tnew, nsteps + 1, max(err, 1e-4), False, hnew
        if land and not in_window:
            in_window = True
            for i in range(n):
                y[qs + N_SLEIGH_Q * i: qs + N_SLEIGH_Q * i + N_WINDOW_Q] = 0.0
                summ[i * N_SF + 5] = summ[i * N_SF + 6] = y[4 + 5 * i]
            amp2 = y[0] ** 2 + y[1] ** 2
        if nsteps >= max_steps and t < t_end:
            status = 3
    tw = t - t_avg if t_avg > 0.0 else t
    for i in range(n):
        for f in range(N_WINDOW_Q):
            summ[i * N_SF + f] = y[qs + N_SLEIGH_Q * i + f] / tw
    g = N_SF * n
    res_mom = math.sqrt(res_mom2)
    # the fields up to the window start; the certificate's have tests of their own
    summ[g:g + GF_T_AVG + 1] = (math.sqrt(amp2), res_mom / pscale, res_pow / (emax + flux),
                                res_con, res_mom, res_pow, nsteps, nrej, nfev, t, t_avg)
    return status, summ[:g + GF_T_AVG + 1], y[:ns], traj


@pytest.mark.parametrize("model,n", [("consistent", 2), ("as-printed-signfix", 3),
                                     ("fixed", 1), ("consistent", 1)])
def test_lane_engine_equals_a_one_trajectory_driver_over_whole_runs(model, n):
    rng = np.random.default_rng(n + len(model))
    systems = [random_system(rng, n, model=model) for _ in range(LANES + 2)]
    got = run_ensemble(systems, 40.0, average_periods=3, sample_interval=0.7)
    for k in (0, LANES, LANES + 1):  # first lanes and refilled ones
        status, summ, final, traj = _one_at_a_time(systems[k], 40.0, 3, 0.7)
        assert got.status[k] == status == 0
        # the engine also evaluates the dense output at the stroboscopic samples of its
        # steady-state certificate: more evaluations, every other number the same bits
        nfev = N_SF * systems[k].n + GF_NFEV
        assert got.summary[k][nfev] >= summ[nfev]
        same = np.arange(len(summ)) != nfev
        assert np.array_equal(got.summary[k][:len(summ)][same], summ[same]), k
        assert np.array_equal(got.final[k], final)
        assert np.array_equal(got.traj[k], traj)


def test_non_finite_derivative_at_the_step_end_rejects_the_step_in_every_lane():
    """Only the last (FSAL) stage is f at the new point; its error weight is 0, and 0 * inf =
    NaN is what makes rk_step fail such a step. The lane stepper must not skip it."""
    from sleighsync.engine.stepper import make_lane_stepper

    tab = TABLEAUX["dop853"]
    S, ny = tab.stages, 3

    @njit
    def inf_at_the_end(t, y, p, n, K, si, work):  # only the FSAL stage, only where t >= 1
        for j in range(y.shape[0]):
            for lane in range(LANES):
                K[si, j, lane] = np.inf if (si == S and t[lane] >= 1.0) else 1.0

    step = make_lane_stepper(inf_at_the_end, LANES)
    K = np.ones((S + 1, ny, LANES))
    t = np.full(LANES, 0.5)
    h = np.array([0.5, 0.25] * LANES)[:LANES]  # even lanes end at t = 1
    err = np.zeros(LANES)
    Yn = np.zeros((ny, LANES))
    step(t, np.zeros((ny, LANES)), h, np.zeros((1, LANES)), 1, tab, K, np.zeros((ny, LANES)),
         Yn, np.zeros((1, LANES)), ny, 1e-8, 1e-8, np.arange(ny), np.zeros(LANES), err)
    assert np.isfinite(Yn).all()  # the new state itself is fine
    for lane in range(LANES):
        assert np.isnan(err[lane]) == (lane % 2 == 0), (lane, err)


def test_scalar_field_refuses_a_scratch_array_too_small():
    sys = build_system()
    y = initial_state(sys)
    with pytest.raises(ValueError, match="n_work_lanes"):
        rhs(0.0, y, pack_params(sys), 2, np.zeros_like(y), np.zeros(4 * 2))
