"""The cost of N sleighs: one 1000 s run against N = 2 ... 64 (steps, right-hand-side
evaluations, wall time, and the cost per step relative to N = 2), and optionally the wall time
of the swarm study.

The engine's work per step is linear in N (every sleigh's rows of the field, one platform); the
table shows whether the measured cost per step grows faster. Each N: a fresh warm-up run (its
compilation for that N's array sizes is not timed), then the best of ``--repeats`` runs.

    python benchmarks/bench_swarm.py [--repeats 5] [--study quick|full]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
import warnings

from _common import machine

from sleighsync import build_system, run_ensemble
from sleighsync.swarm.patterns import heading_pattern, phase_pattern

NS = (2, 4, 8, 16, 32, 64)


def one(n: int, repeats: int) -> tuple[float, float, int, int]:
    """(best, worst) wall time of one 1000 s run of ``n`` sleighs with splay phases from random
    headings, its steps and right-hand-side evaluations."""
    system = build_system(n_sleighs=n, phi=phase_pattern("splay", n),
                          theta0=heading_pattern("random:1", n))
    run_ensemble([system], 10.0, average_periods=1)  # compiled / loaded outside the timing
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = run_ensemble([system], 1000.0, threads=1)
        times.append(time.perf_counter() - t0)
    row = res.table().iloc[0]
    return min(times), max(times), int(row["n_steps"]), int(row["n_fev"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--study", choices=("none", "quick", "full"), default="none",
                    help="also time `sleighsync swarm` of that size into a temporary folder")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    print(f"machine: {machine()}; load average {os.getloadavg()[0]:.2f}")
    print("| N | best [s] | worst [s] | steps | rhs evaluations | us per step | "
          "per step / N, relative to N = 2 |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    base = None
    for n in NS:
        best, worst, steps, fev = one(n, args.repeats)
        per_step = best / steps
        rel = per_step / n
        base = base or rel
        print(f"| {n} | {best:.4f} | {worst:.4f} | {steps} | {fev} | {per_step * 1e6:.1f} | "
              f"{rel / base:.2f} |")
    if args.study != "none":
        out = tempfile.mkdtemp()
        try:
            cmd = [sys.executable, "-m", "sleighsync", "swarm", "--out", out, "--quiet",
                   "--no-clip"] + (["--quick"] if args.study == "quick" else [])
            t0 = time.perf_counter()
            import subprocess

            subprocess.run(cmd, check=True)
            print(f"sleighsync swarm ({args.study}): {time.perf_counter() - t0:.0f} s wall "
                  f"on {os.cpu_count()} cores")
        finally:
            shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    main()
