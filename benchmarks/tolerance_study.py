"""Which method and tolerance reach a ubar error <= 1e-8 fastest? (evidence for the defaults)

Reference: the engine's DOP853 at rtol 1e-13 (checked against SciPy DOP853 at rtol 1e-12).
Prints, per method and rtol, the worst ubar error over a set of paper jobs (16 dphi x 16 random
heading pairs, 1000 s) and the time per trajectory in a batch on all cores (best of 3).
"""

from __future__ import annotations

import math
import time

import numpy as np
from _common import machine, paper_system, scipy_ubar

from sleighsync import run_ensemble


def main() -> None:
    rng = np.random.default_rng(7)
    systems = []
    for dphi in np.linspace(0, 2 * math.pi, 16, endpoint=False):
        for _ in range(16):
            systems.append(paper_system(dphi=float(dphi), theta0=rng.uniform(0, 2 * math.pi, 2)))
    ref = run_ensemble(systems, method="dop853", rtol=1e-13, atol=1e-15).table()
    sp, _, _ = scipy_ubar(systems[0], method="DOP853", rtol=1e-12, atol=1e-14)
    print(f"machine: {machine()}")
    print(f"reference check: engine DOP853 1e-13 vs scipy DOP853 1e-12 on job 0: "
          f"{np.max(np.abs(sp - ref.loc[0, ['ubar_1', 'ubar_2']].to_numpy())):.2e}")
    run_ensemble(systems[:2], method="dopri5")  # compile
    print(f"{'method':8s} {'rtol':>7s} {'atol':>7s} {'max ubar err':>13s} {'ms/traj (batch)':>16s} "
          f"{'fev/traj':>9s}")
    for method, rtols in (("dopri5", (1e-8, 1e-9, 1e-10)),
                          ("dop853", (1e-6, 1e-7, 1e-8, 1e-9, 1e-10))):
        for rtol, atol_factor in ((r, f) for r in rtols for f in (1e-2, 1.0)):
            atol = rtol * atol_factor
            wall = math.inf
            for _ in range(3):  # best of 3: a batch lasts half a second
                t0 = time.perf_counter()
                r = run_ensemble(systems, method=method, rtol=rtol, atol=atol)
                wall = min(wall, time.perf_counter() - t0)
            tab = r.table()
            err = np.max(np.abs(tab[["ubar_1", "ubar_2"]].to_numpy()
                                - ref[["ubar_1", "ubar_2"]].to_numpy()))
            ms = 1e3 * wall / len(systems)
            print(f"{method:8s} {rtol:7.0e} {atol:7.0e} {err:13.2e} {ms:16.2f} "
                  f"{tab.n_fev.mean():9.0f}")


if __name__ == "__main__":
    main()
