"""Where a step's time goes: field, stepper arithmetic, per-step bookkeeping (1 thread).

Times the compiled field alone, one DOP853 step alone, and a whole 1000 s paper job, and prints
the breakdown per step attempt. Run on an idle machine; numbers are minima of 5 repeats.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from sleighsync import build_system, run_ensemble
from sleighsync.ensemble import DEFAULT_ATOL, DEFAULT_RTOL, rk_step
from sleighsync.integrate import TABLEAUX
from sleighsync.model import initial_state, n_state, pack_params, rhs


@njit
def _loop_rhs(p, y, n, reps):
    dy = np.zeros_like(y)
    work = np.zeros(4 * n)
    acc = 0.0
    for i in range(reps):
        rhs(0.001 * i, y, p, n, dy, work)
        acc += dy[4]
    return acc


@njit
def _loop_step(p, y, n, reps, A, B, C, E, E3, rtol, atol):
    ny = y.shape[0]
    K = np.zeros((B.shape[0] + 1, ny))
    f0 = np.zeros(ny)
    ytmp = np.zeros(ny)
    ynew = np.zeros(ny)
    work = np.zeros(4 * n)
    rhs(0.0, y, p, n, f0, work)
    ns = 4 + 5 * n
    acc = 0.0
    for i in range(reps):
        acc += rk_step(0.001 * i, y, f0, 0.3, p, n, A, B, C, E, E3, K, ytmp, ynew, work, ns,
                       rtol, atol, ns)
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
    _loop_rhs(p, y, n, 10)
    _loop_step(p, y, n, 10, tab.A, tab.B, tab.C, tab.E, tab.E3, DEFAULT_RTOL, DEFAULT_ATOL)
    t_rhs = _best(_loop_rhs, p, y, n, 1_000_000) / 1e6
    t_step = _best(_loop_step, p, y, n, 100_000, tab.A, tab.B, tab.C, tab.E, tab.E3,
                   DEFAULT_RTOL, DEFAULT_ATOL) / 1e5
    t_run = _best(lambda: run_ensemble([system] * 4, 1000.0, threads=1)) / 4
    row = run.table().iloc[0]
    attempts = int(row.n_steps + row.n_rejected)
    per = t_run / attempts
    s = tab.stages
    print(f"field evaluation: {t_rhs * 1e9:.1f} ns")
    print(f"one step: {t_step * 1e6:.3f} us = {s} evaluations {s * t_rhs * 1e6:.3f} us + "
          f"stepper arithmetic {(t_step - s * t_rhs) * 1e6:.3f} us")
    print(f"paper job: {t_run * 1e3:.2f} ms, {attempts} step attempts, {per * 1e6:.3f} us each; "
          f"bookkeeping {(per - t_step) * 1e6:.3f} us per attempt")


if __name__ == "__main__":
    main()
