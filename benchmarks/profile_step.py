"""Where a step's time goes, one trajectory at a time against LANES side by side (1 thread).

Times the compiled one-trajectory field and step (``rhs``, the one-lane field behind a wrapper,
and ``rk_step``), the lane field and step (``rhs_lanes``, ``rk_step_lanes``, per lane), and a
whole 1000 s paper job in the engine (``LANES`` copies on one thread, per trajectory), and
prints the breakdown per step attempt.
Run on an idle machine; numbers are minima of 5 repeats.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from sleighsync import build_system, run_ensemble
from sleighsync.engine._runner import rk_step, rk_step_lanes
from sleighsync.engine.ensemble import DEFAULT_ATOL, DEFAULT_RTOL
from sleighsync.engine.model import (
    LANES,
    feed_rows,
    initial_state,
    n_state,
    n_work_lanes,
    pack_params,
    rhs,
    rhs_lanes,
)
from sleighsync.engine.tableaux import TABLEAUX


@njit
def _loop_rhs(p, y, n, reps):
    dy = np.zeros_like(y)
    work = np.zeros(n_work_lanes(n))
    acc = 0.0
    for i in range(reps):
        rhs(0.001 * i, y, p, n, dy, work)
        acc += dy[4]
    return acc


@njit
def _loop_step(p, y, n, reps, tab, rtol, atol):
    ny = y.shape[0]
    K = np.zeros((tab.B.shape[0] + 1, ny))
    f0 = np.zeros(ny)
    ytmp = np.zeros(ny)
    ynew = np.zeros(ny)
    work = np.zeros(n_work_lanes(n))
    rhs(0.0, y, p, n, f0, work)
    ns = n_state(n)
    acc = 0.0
    for i in range(reps):
        acc += rk_step(0.001 * i, y, f0, 0.3, p, n, tab, K, ytmp, ynew, work, ns, rtol, atol, ns)
    return acc


@njit
def _loop_rhs_lanes(P, Y, n, reps):
    K = np.zeros((2, Y.shape[0], LANES))
    work = np.zeros((n_work_lanes(n), LANES))
    t = np.zeros(LANES)
    acc = 0.0
    for i in range(reps):
        for lane in range(LANES):
            t[lane] = 0.001 * i
        rhs_lanes(t, Y, P, n, K, 1, work)
        acc += K[1, 4, 0]
    return acc


@njit
def _loop_step_lanes(P, Y, n, reps, tab, rtol, atol):
    ny = Y.shape[0]
    K = np.zeros((tab.B.shape[0] + 1, ny, LANES))
    work = np.zeros((n_work_lanes(n), LANES))
    t = np.zeros(LANES)
    h = np.full(LANES, 0.3)
    Yt = np.zeros((ny, LANES))
    Yn = np.zeros((ny, LANES))
    tt = np.zeros(LANES)
    err = np.zeros(LANES)
    rhs_lanes(t, Y, P, n, K, 0, work)
    ns = n_state(n)
    feed = feed_rows(n)
    acc = 0.0
    for i in range(reps):
        for lane in range(LANES):
            t[lane] = 0.001 * i
        rk_step_lanes(t, Y, h, P, n, tab, K, Yt, Yn, work, ns, rtol, atol, feed, tt, err)
        acc += err[0]
    return acc


def _best(f, *args, repeat=5):
    b = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f(*args)
        b = min(b, time.perf_counter() - t0)
    return b


def main() -> None:
    system = build_system(dphi=math.pi, theta0=[3.216, 5.972])
    n = system.n
    tab = TABLEAUX["dop853"]
    p = pack_params(system)
    run = run_ensemble([system], 1000.0, threads=1)
    y = initial_state(system)
    y[: n_state(n)] = run.final[0]  # a state on the limit cycle
    P = np.repeat(p[:, None], LANES, axis=1)
    Y = np.repeat(y[:, None], LANES, axis=1)
    coef = (tab, DEFAULT_RTOL, DEFAULT_ATOL)
    _loop_rhs(p, y, n, 10)
    _loop_step(p, y, n, 10, *coef)
    _loop_rhs_lanes(P, Y, n, 10)
    _loop_step_lanes(P, Y, n, 10, *coef)
    t_rhs = _best(_loop_rhs, p, y, n, 1_000_000) / 1e6
    t_step = _best(_loop_step, p, y, n, 100_000, *coef) / 1e5
    t_rhs_l = _best(_loop_rhs_lanes, P, Y, n, 1_000_000) / 1e6 / LANES
    t_step_l = _best(_loop_step_lanes, P, Y, n, 100_000, *coef) / 1e5 / LANES
    t_run = _best(lambda: run_ensemble([system] * LANES, 1000.0, threads=1)) / LANES
    row = run.table().iloc[0]
    attempts = int(row.n_steps + row.n_rejected)
    per = t_run / attempts
    s = tab.stages
    print(f"DOP853, paper job (dphi = pi), {LANES} lanes, 1 thread")
    print(f"field evaluation: scalar {t_rhs * 1e9:.1f} ns, lanes {t_rhs_l * 1e9:.1f} ns per lane")
    for name, ts, tf in (("scalar", t_step, t_rhs), ("lanes ", t_step_l, t_rhs_l)):
        print(f"one step, {name}: {ts * 1e6:.3f} us = {s} evaluations {s * tf * 1e6:.3f} us + "
              f"stepper arithmetic {(ts - s * tf) * 1e6:.3f} us")
    print(f"paper job in the engine: {t_run * 1e3:.2f} ms per trajectory, {attempts} step "
          f"attempts, {per * 1e6:.3f} us each; bookkeeping {(per - t_step_l) * 1e6:.3f} us "
          "per attempt")


if __name__ == "__main__":
    main()
