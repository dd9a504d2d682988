"""The lane engine's building blocks, each against the plain scalar code it replaces.

The engine advances ``LANES`` trajectories side by side (``model.rhs_lanes``,
``integrate.make_lane_stepper``, ``_simd`` vector ops, ``trig.sincos``). Each lane must do
exactly what the scalar field and stepper do, whatever its neighbours hold: these tests demand
bit-for-bit equality, and 1 ulp of libm for the sine and cosine.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import random_system
from numba import njit

from sleighsync import build_system, run_ensemble
from sleighsync._simd import make_vector_ops
from sleighsync.ensemble import rk_step, rk_step_lanes
from sleighsync.integrate import TABLEAUX
from sleighsync.model import (
    LANES,
    initial_state,
    n_state,
    n_total,
    n_work_lanes,
    pack_params,
    rhs,
    rhs_lanes,
)
from sleighsync.trig import REDUCTION_LIMIT, sincos


@njit
def _sincos_many(xs, out):
    for k in range(xs.shape[0]):
        s, c = sincos(xs[k])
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


def test_sincos_falls_back_to_libm_outside_the_reduction_range():
    xs = np.array([REDUCTION_LIMIT, -REDUCTION_LIMIT, 3.7e5, 1e22, -1e300, np.inf, -np.inf,
                   np.nan])
    out = np.empty((xs.size, 2))
    _sincos_many(xs, out)
    with np.errstate(invalid="ignore"):  # NaN in, NaN out; inf -> NaN
        ref = np.sin(xs), np.cos(xs)
    np.testing.assert_array_equal(out[:, 0], ref[0])
    np.testing.assert_array_equal(out[:, 1], ref[1])


@pytest.mark.parametrize("W", [1, 4, 8])
def test_vector_ops_are_the_scalar_operations(W):
    vzero, vfma, vaxpy = make_vector_ops(W)

    @njit(fastmath={"contract"})
    def scalar(d, a, s, y, h):
        for j in range(d.shape[0]):
            for lane in range(W):
                d[j, lane] += a * s[1, j, lane]
        for j in range(d.shape[0]):
            for lane in range(W):
                d[j, lane] = y[j, lane] + h[lane] * d[j, lane]
        for lane in range(W):
            d[0, lane] = 0.0

    @njit
    def vector(d, a, s, y, h):
        ny = d.shape[0]
        for j in range(ny):
            vfma(d, j * W, a, s, (ny + j) * W)
        for j in range(ny):
            vaxpy(d, j * W, y, j * W, h)
        vzero(d, 0)

    rng = np.random.default_rng(W)
    d = rng.normal(size=(7, W))
    s = rng.normal(size=(2, 7, W))
    y = rng.normal(size=(7, W))
    h = rng.uniform(0.1, 1.0, W)
    d2 = d.copy()
    scalar(d, 0.3183098861837907, s, y, h)
    vector(d2, 0.3183098861837907, s, y, h)
    assert np.array_equal(d, d2)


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
        w1 = np.zeros(4 * n)
        rhs(t[lane], Y[:, lane].copy(), P[:, lane].copy(), n, dy, w1)
        assert np.array_equal(K[1, :, lane], dy), lane
        # what invariants() and the constraint diagnostics read: trig and lam
        assert np.array_equal(work[: 2 * n, lane], w1[: 2 * n])
        assert np.array_equal(work[3 * n: 4 * n, lane], w1[3 * n: 4 * n])
    assert np.isnan(K[0]).all() and np.isnan(K[2]).all()  # only row si is written


@pytest.mark.parametrize("method", ["dopri5", "dop853"])
def test_lane_step_is_the_scalar_step_in_every_lane(method):
    tab = TABLEAUX[method]
    n = 2
    systems, P, Y, t = _lane_inputs("consistent", n, seed=7)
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
    rk_step_lanes(t, Y, h, P, n, tab.A, tab.B, tab.C, tab.E, tab.E3, K, Yt, Yn, work, ns,
                  1e-8, 1e-8, ns, tt, err)
    for lane in range(LANES):
        y = Y[:, lane].copy()
        p = P[:, lane].copy()
        f0 = np.zeros(ny)
        w1 = np.zeros(4 * n)
        rhs(t[lane], y, p, n, f0, w1)
        K1 = np.zeros((S + 1, ny))
        yt, yn = np.zeros(ny), np.zeros(ny)
        e = rk_step(t[lane], y, f0, h[lane], p, n, tab.A, tab.B, tab.C, tab.E, tab.E3, K1, yt,
                    yn, w1, ns, 1e-8, 1e-8, ns)
        assert np.array_equal(Yn[:, lane], yn)
        assert np.array_equal(K[:, :, lane], K1)
        assert err[lane] == e


def test_a_row_does_not_depend_on_its_batch_or_lane():
    """The same system first, in the middle, last and alone, among batches of every size
    around the lane count: the same bits every time (idle lanes, refilled lanes, chunks)."""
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
