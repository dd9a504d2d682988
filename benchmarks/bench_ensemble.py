"""The engine against the SciPy baseline, side by side in one process (issue: fast ensembles).

Jobs
----
* the paper job: defaults, dphi = pi, theta0 = (3.216, 5.972), t = 1000 s, ubar over 30 periods;
  (a) SciPy ``solve_ivp`` RK45 with a NumPy right-hand side (what a user writes), (b) SciPy
  DOP853, (c) the engine on that one trajectory, on 256 copies (all cores);
* the Fig. 5 sweep: 20 random heading pairs x 360 dphi = 7,200 trajectories, every ubar checked
  against the engine's DOP853 at rtol 1e-13 (itself checked against SciPy DOP853 at 1e-12);
* cold and warm start (a fresh process with an empty / the warm compile cache; a single run,
  which uses the one-lane runner, and a batch of four, which uses the four-lane runner) and
  the sweep's peak memory, each in a subprocess.

Prints seconds per trajectory, right-hand-side evaluations, the ubar error against a SciPy
DOP853 rtol 1e-12 reference and speed-up ratios against SciPy RK45. ``--quick`` shrinks the sweep.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine, paper_system, scipy_ubar  # noqa: E402

from sleighsync import run_ensemble  # noqa: E402
from sleighsync.engine.ensemble import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))

SUBPROCESS_SWEEP = r"""
import json, math, resource, sys, time
t0 = time.perf_counter()
import numpy as np
from sleighsync import build_system, run_ensemble
n_dphi, n_draw = int(sys.argv[1]), int(sys.argv[2])
rng = np.random.default_rng(1)
th = rng.uniform(0, 2 * math.pi, (n_draw, 2))
systems = [build_system(dphi=float(d), theta0=list(t))
           for d in np.linspace(0, 2 * math.pi, n_dphi, endpoint=False) for t in th]
t1 = time.perf_counter()
r = run_ensemble(systems, 1000.0)
t2 = time.perf_counter()
# peak memory of this process: VmHWM, the high-water mark of its own address space. Not
# ru_maxrss: Linux keeps that across exec, and subprocess starts the child with vfork, so the
# child shares the parent's address space until exec and reported the benchmark's own peak
try:
    with open("/proc/self/status") as f:
        peak = next(int(l.split()[1]) for l in f if l.startswith("VmHWM:")) / 1024
except (OSError, StopIteration):
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"import_and_build": t1 - t0, "run": t2 - t1, "total": t2 - t0,
                  "maxrss_mb": peak,
                  "ubar": r.summary[:, [0, 7]].tolist()}))
"""


def fig5_systems(n_dphi: int, n_draw: int):
    rng = np.random.default_rng(1)
    th = rng.uniform(0, 2 * math.pi, (n_draw, 2))
    return [paper_system(dphi=float(d), theta0=tuple(t))
            for d in np.linspace(0, 2 * math.pi, n_dphi, endpoint=False) for t in th]


def run_sub(args, env):
    out = subprocess.run([sys.executable, "-c", SUBPROCESS_SWEEP, *map(str, args)], env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def startup_times(repeats: int = 7) -> dict[str, tuple[float, float]]:
    """Wall time of fresh processes (best and worst of ``repeats``): the bare interpreter, then
    ``import sleighsync`` and ``sleighsync --help`` (both include the interpreter's start)."""
    jobs = {"python -c pass": [sys.executable, "-c", "pass"],
            "import sleighsync": [sys.executable, "-c", "import sleighsync"],
            "sleighsync --help": [sys.executable, "-m", "sleighsync", "--help"]}
    out = {}
    for name, cmd in jobs.items():
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            times.append(time.perf_counter() - t0)
        out[name] = (min(times), max(times))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 720-trajectory sweep, fewer repeats")
    args = ap.parse_args()
    n_dphi = 36 if args.quick else 360
    rows = []
    sysp = paper_system()
    print(f"machine: {machine()}")
    print(f"engine defaults: {DEFAULT_METHOD}, rtol {DEFAULT_RTOL:g}, atol {DEFAULT_ATOL:g}")
    for name, (lo, hi) in startup_times(3 if args.quick else 7).items():
        print(f"{name}: best {lo:.3f} s, worst {hi:.3f} s (fresh processes)")

    ref, t_ref, nfev_ref = scipy_ubar(sysp, method="DOP853", rtol=1e-12, atol=1e-14)
    print(f"reference: SciPy DOP853 rtol 1e-12: ubar = {ref.tolist()}  ({t_ref:.1f} s)")
    rk45, t_rk45, nfev_rk45 = scipy_ubar(sysp, method="RK45", rtol=1e-8, atol=1e-10)
    rows.append(("SciPy RK45, NumPy rhs, rtol 1e-8", t_rk45, nfev_rk45,
                 np.max(np.abs(rk45 - ref))))
    d853, t_d853, nfev_d853 = scipy_ubar(sysp, method="DOP853", rtol=1e-8, atol=1e-10)
    rows.append(("SciPy DOP853, NumPy rhs, rtol 1e-8", t_d853, nfev_d853,
                 np.max(np.abs(d853 - ref))))

    run_ensemble([sysp], 10.0, average_periods=1)  # compile outside the timings
    best = math.inf
    for _ in range(4 if args.quick else 20):
        t0 = time.perf_counter()
        one = run_ensemble([sysp], 1000.0, threads=1)
        best = min(best, time.perf_counter() - t0)
    tab1 = one.table()
    err1 = np.max(np.abs(tab1[["ubar_1", "ubar_2"]].to_numpy()[0] - ref))
    rows.append(("sleighsync, 1 trajectory, 1 thread", best, int(tab1.n_fev[0]), err1))
    t256 = math.inf
    for _ in range(2 if args.quick else 3):
        t0 = time.perf_counter()
        many = run_ensemble([sysp] * 256, 1000.0)
        t256 = min(t256, (time.perf_counter() - t0) / 256)
    tab = many.table()
    rows.append(("sleighsync, 256 trajectories, all cores (per trajectory)", t256,
                 int(tab.n_fev[0]), np.max(np.abs(tab[["ubar_1", "ubar_2"]].to_numpy() - ref))))

    systems = fig5_systems(n_dphi, 20)
    t0 = time.perf_counter()
    sweep = run_ensemble(systems, 1000.0)
    t_sweep = time.perf_counter() - t0
    tight = run_ensemble(systems, 1000.0, method="dop853", rtol=1e-13, atol=1e-15)
    err_sweep = float(np.nanmax(np.abs(sweep.summary[:, [0, 7]] - tight.summary[:, [0, 7]])))
    nbad = int((sweep.status != 0).sum())
    rows.append((f"sleighsync, Fig. 5 sweep {len(systems)} trajectories (per trajectory)",
                 t_sweep / len(systems), int(np.mean(sweep.summary[:, 14 + 8])), err_sweep))

    print()
    print("| job | s / trajectory | rhs evaluations | ubar error | speed-up vs SciPy RK45 |")
    print("|---|---:|---:|---:|---:|")
    for name, t, nfev, err in rows:
        print(f"| {name} | {t:.4g} | {nfev} | {err:.1e} | {t_rk45 / t:,.0f}x |")
    print()
    print(f"Fig. 5 sweep: {len(systems)} trajectories in {t_sweep:.2f} s wall; worst ubar error "
          f"vs DOP853 rtol 1e-13: {err_sweep:.1e}; failed: {nbad}")

    # cold / warm start and peak memory, each in a fresh process. The engine has two compiled
    # runners (one lane for batches smaller than four, four lanes otherwise): a first single
    # run compiles the one, a first batch the other; each is timed with an empty cache.
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as one, tempfile.TemporaryDirectory() as four:
        env["NUMBA_CACHE_DIR"] = one
        cold = run_sub((1, 1), env)
        warm = run_sub((1, 1), env)
        env["NUMBA_CACHE_DIR"] = four
        cold4 = run_sub((1, 4), env)
        mem = run_sub((n_dphi, 20), env)
    print(f"cold start (empty compile cache), import + compile + one 1000 s run: "
          f"{cold['total']:.1f} s")
    print(f"cold start (empty compile cache), import + compile + a batch of four 1000 s runs: "
          f"{cold4['total']:.1f} s")
    print(f"warm start (cache filled), import + one 1000 s run: {warm['total']:.1f} s")
    print(f"Fig. 5 sweep in a fresh warm process: run {mem['run']:.2f} s, total "
          f"{mem['total']:.2f} s, peak RSS {mem['maxrss_mb']:.0f} MB")

if __name__ == "__main__":
    main()
