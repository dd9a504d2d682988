"""Render time of a 60 s clip at 30 fps in each format, against the simulation alone.

Target (issue 8): a 60 s clip at 30 fps (1800 frames, 960x540) renders in <= 60 s on 2 cores,
i.e. at least real time. Prints, per format, the wall time, the time per frame, the ratio to the
clip's length (<= 1 meets the target) and the file size; and the time of the simulation that
feeds it, measured in the same run, for comparison.

    .venv/bin/python benchmarks/bench_animate.py [--seconds 60] [--fps 30] [--formats mp4 gif html]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import shutil
import tempfile
import time

from sleighsync import build_system, simulate
from sleighsync.animate import DEFAULT_SIZE, render_trajectory, sample_interval_for


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="clip length [s] (default 60)")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--formats", nargs="+", default=["mp4", "gif", "html"],
                    choices=["mp4", "gif", "html"])
    args = ap.parse_args()

    system = build_system(dphi=math.pi, theta0=[0.5, 2.5])
    t_end = 40.0 + args.seconds  # the window [40, 40 + seconds]: on the limit cycle
    dt = sample_interval_for(args.fps, 1.0)
    simulate(system, t_end, average_periods=5, sample_interval=dt)  # load the compiled kernels
    t = time.perf_counter()
    res = simulate(system, t_end, average_periods=5, sample_interval=dt)
    sim = time.perf_counter() - t
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {load:.2f} at start")
    print(f"clip: {args.seconds:g} s at {args.fps:g} fps = {round(args.seconds * args.fps)} "
          f"frames, {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}, dphi = pi, 2 sleighs")
    print(f"simulation alone (t = 0 .. {t_end:g} s, sampled every {dt:.4g} s): {sim:.3f} s")
    print(f"{'format':>6}  {'render [s]':>10}  {'ms/frame':>8}  {'x clip length':>13}  "
          f"{'x simulation':>12}  {'size [MB]':>9}")
    folder = tempfile.mkdtemp(prefix="bench-animate-")
    try:
        for fmt in args.formats:
            if fmt == "mp4" and shutil.which("ffmpeg") is None:
                print(f"{fmt:>6}  skipped: ffmpeg not installed")
                continue
            out = os.path.join(folder, f"clip.{fmt}")
            t = time.perf_counter()
            info = render_trajectory(system, res.trajectory, out, 40.0, t_end, args.fps)
            wall = time.perf_counter() - t
            print(f"{fmt:>6}  {wall:10.2f}  {1e3 * wall / info.n_frames:8.2f}  "
                  f"{wall / args.seconds:13.2f}  {wall / sim:12.0f}  "
                  f"{os.path.getsize(out) / 1e6:9.2f}", flush=True)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average {load:.2f} at the end (other work on the machine slows the renders)")


if __name__ == "__main__":
    main()
