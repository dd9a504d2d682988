"""Wall time of the stability atlas over beta (issue 15): ``sleighsync atlas --vary
beta=0.5:3:26`` for one equation set, as a user runs it (a fresh process each time: start-up,
loading the compiled kernels, 26 rows of continuation in dphi, the boundary curves, the
overlay of random starts).

Target: under 3 minutes on the 2-core machine for the consistent set. Prints each repeat's
wall time and its stages (from the command's --json), then the best, the median and the
spread (max - min) over the repeats, and the machine's load average before and after (the
machine is shared: other work on it shows up as spread).

    .venv/bin/python benchmarks/bench_atlas.py [--repeats 3] [--model consistent]
        [--vary beta=0.5:3:26] [--workers N] [--keep last.json] [-- extra atlas options]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time


def _sleighsync() -> list[str]:
    exe = shutil.which("sleighsync", path=os.path.dirname(sys.executable))
    return [exe] if exe else [sys.executable, "-m", "sleighsync"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--model", default="consistent")
    ap.add_argument("--vary", default="beta=0.5:3:26")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--keep", metavar="FILE.json", help="write the last repeat's JSON here")
    ap.add_argument("extra", nargs="*", help="further atlas options (after --)")
    args = ap.parse_args()

    cmd = _sleighsync() + ["atlas", "--vary", args.vary, "--model", args.model, "--json",
                           "--quiet", *args.extra]
    if args.workers:
        cmd += ["--workers", str(args.workers)]
    load0 = os.getloadavg()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} at start")
    print("command: " + " ".join(["sleighsync"] + cmd[cmd.index("atlas"):]))
    walls = []
    for k in range(args.repeats):
        t = time.perf_counter()
        out = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t
        if out.returncode != 0:
            sys.exit(f"atlas failed (exit {out.returncode}): {out.stderr.strip()[-500:]}")
        res = json.loads(out.stdout)
        if args.keep:
            with open(args.keep, "w") as fh:
                fh.write(out.stdout)
        tm = res["timing"]
        walls.append(wall)
        ov = res["checks"].get("overlay", {})
        print(f"repeat {k + 1}: {wall:7.1f} s  (continuation {tm['continuation_seconds']:.1f} "
              f"s, curves {tm.get('curve_seconds', 0.0):.1f} s, overlay "
              f"{tm.get('overlay_seconds', 0.0):.1f} s, {tm['workers']} workers; "
              f"{len(res['boundaries'])} boundaries; overlay cells disagreeing "
              f"{ov.get('cells_disagreeing', '-')} of {ov.get('cells_judged', '-')})",
              flush=True)
    load1 = os.getloadavg()
    print(f"best {min(walls):.1f} s, median {statistics.median(walls):.1f} s, spread "
          f"{max(walls) - min(walls):.1f} s over {len(walls)} repeats; target < 180 s: "
          f"{'met' if min(walls) < 180 else 'NOT met'} (best); load average {load1[0]:.2f} at "
          "end")


if __name__ == "__main__":
    main()
