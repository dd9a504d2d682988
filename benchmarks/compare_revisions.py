"""The Fig. 5 sweep on two source trees, side by side: wall time and bit-for-bit summaries.

``python benchmarks/compare_revisions.py --base REV`` extracts ``src/`` of git revision ``REV``
into a temporary folder and runs the same 7,200-trajectory sweep (20 random heading pairs x 360
dphi, 1000 s, the engine's defaults) with it and with the working tree, alternating, each in a
fresh process with its own compile cache (warmed once before the timed runs), and after each
sweep one 1000 s paper job alone (the one-lane runner; best of ``--one`` runs in that process).
It prints the best-of-N sweep and single-run times of each tree (runs in ABBA order) with the
spread, their ratios, and whether every summary column that both tables have is identical to
the bit.

It uses only the public API (``build_system``, ``run_ensemble(...).table()``), so it works across
refactorings that move modules. Used for the layout issue (a pure move must not change a bit nor
slow the sweep) and for every engine change after it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np
import pandas as pd

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

SWEEP = r"""
import json, math, sys, time
import numpy as np
t0 = time.perf_counter()
from sleighsync import build_system, run_ensemble
n_dphi, n_draw, n_one, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
rng = np.random.default_rng(1)
th = rng.uniform(0, 2 * math.pi, (n_draw, 2))
systems = [build_system(dphi=float(d), theta0=[float(a), float(b)])
           for d in np.linspace(0, 2 * math.pi, n_dphi, endpoint=False) for a, b in th]
run_ensemble(systems[:8], 10.0, average_periods=1)  # compile / load outside the timing
t1 = time.perf_counter()
res = run_ensemble(systems, 1000.0)
t2 = time.perf_counter()
if out != "-":
    res.table().to_parquet(out)
paper = build_system(dphi=math.pi, theta0=[3.216, 5.972])  # one trajectory, the one-lane runner
one = []
for _ in range(n_one):
    t3 = time.perf_counter()
    run_ensemble([paper], 1000.0)
    one.append(time.perf_counter() - t3)
print(json.dumps({"import": t1 - t0, "sweep": t2 - t1, "one": min(one)}))
"""


def extract(rev: str, dest: str) -> str:
    """``src/`` of ``rev`` into ``dest``; returns the folder to put on ``PYTHONPATH``."""
    arc = subprocess.run(["git", "-C", ROOT, "archive", rev, "src"], check=True,
                         capture_output=True).stdout
    os.makedirs(dest, exist_ok=True)
    subprocess.run(["tar", "-x", "-C", dest], input=arc, check=True)
    return os.path.join(dest, "src")


def run(src: str, cache: str, args: tuple, out: str = "-") -> dict:
    env = dict(os.environ, PYTHONPATH=src, NUMBA_CACHE_DIR=cache)
    p = subprocess.run([sys.executable, "-c", SWEEP, *map(str, args), out], env=env,
                       capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"sweep failed with {src}:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="git revision to compare against")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per tree (default 3)")
    ap.add_argument("--quick", action="store_true", help="36 dphi instead of 360")
    ap.add_argument("--one", type=int, default=20,
                    help="single 1000 s runs timed after each sweep (best of them; default 20)")
    a = ap.parse_args()
    if a.one < 1 or a.repeats < 1:
        ap.error("--one and --repeats must be at least 1")
    sizes = (36 if a.quick else 360, 20, a.one)
    sys.path.insert(0, HERE)
    from _common import machine

    with tempfile.TemporaryDirectory() as tmp:
        head = os.path.join(tmp, "head", "src")  # a snapshot: edits during the run do not leak in
        shutil.copytree(os.path.join(ROOT, "src"), head,
                        ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        trees = {"base": extract(a.base, os.path.join(tmp, "base")), "head": head}
        times: dict[str, list[float]] = {k: [] for k in trees}
        ones: dict[str, list[float]] = {k: [] for k in trees}
        tables = {}
        for name, src in trees.items():  # warm each cache and keep the tables
            cache = os.path.join(tmp, f"cache-{name}")
            out = os.path.join(tmp, f"{name}.parquet")
            run(src, cache, sizes[:2] + (1,), out)
            tables[name] = pd.read_parquet(out)
        for r in range(a.repeats):  # ABBA order: a drift of the machine favours neither tree
            for name, src in (list(trees.items()) if r % 2 == 0 else list(trees.items())[::-1]):
                r_ = run(src, os.path.join(tmp, f"cache-{name}"), sizes)
                times[name].append(r_["sweep"])
                ones[name].append(r_["one"])
    base, head = tables["base"], tables["head"]
    common = [c for c in base.columns if c in head.columns]
    differ = [c for c in common if not base[c].equals(head[c])]
    print(f"machine: {machine()}")
    print(f"sweep: {sizes[0]} dphi x {sizes[1]} draws = {len(head)} trajectories, 1000 s each")
    for name in trees:
        t = np.array(times[name])
        print(f"{name:5s} ({a.base if name == 'base' else 'working tree'}): best of "
              f"{len(t)} {t.min():.2f} s, spread {t.min():.2f}-{t.max():.2f} s")
    print(f"head / base (best of each): {min(times['head']) / min(times['base']):.3f}")
    for name in trees:
        t = np.array(ones[name]) * 1e3
        print(f"{name:5s} one 1000 s trajectory: best of {len(t)} processes x {a.one} runs "
              f"{t.min():.2f} ms, spread {t.min():.2f}-{t.max():.2f} ms")
    print(f"one trajectory, head / base (best of each): "
          f"{min(ones['head']) / min(ones['base']):.3f}")
    print(f"summary columns compared: {len(common)} (only in head: "
          f"{[c for c in head.columns if c not in base.columns]}, only in base: "
          f"{[c for c in base.columns if c not in head.columns]})")
    print("bit-identical: " + ("yes, every common column" if not differ and len(base) == len(head)
                               else f"NO, differing columns: {differ}"))
    sys.exit(0 if not differ else 1)


if __name__ == "__main__":
    main()
