"""``sleighsync simulate``: one run, its summary, optionally the trajectory as netCDF."""

from __future__ import annotations

import argparse
import math
import sys
import time

from .._io import check_writable
from ..engine.ensemble import DEFAULT_MAX_STEPS
from ..simulate import DEFAULT_SAMPLE_INTERVAL, simulate
from ._common import (
    add_system_options,
    dump_json,
    number,
    positive_int,
    system_from_args,
    write_atomic,
)


def register(sub) -> None:
    p = sub.add_parser(
        "simulate", help="integrate one system and print its summary",
        description="Integrate N sleighs on the platform and print period averages, the "
                    "platform amplitude and the invariant residuals (momentum, power, "
                    "constraint). Example: sleighsync simulate --dphi pi --theta0 0.5 2.5",
    )
    add_system_options(p)
    p.add_argument("--sample-interval", type=number, default=DEFAULT_SAMPLE_INTERVAL,
                   help="trajectory sample interval [s] for --output "
                        f"(default {DEFAULT_SAMPLE_INTERVAL:g})")
    p.add_argument("--max-steps", type=positive_int, default=DEFAULT_MAX_STEPS, metavar="N",
                   help=f"give up after N accepted steps (default {DEFAULT_MAX_STEPS:,})")
    p.add_argument("--output", metavar="FILE.nc", help="write the sampled trajectory (netCDF; "
                                                       "the folder must exist)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def _fmt(v) -> str:
    if v is None or v != v:  # None or NaN: not available (fixed ground, or a failed run)
        return "n/a"
    return f"{v:.10g}"


def _advice(status: str, args: argparse.Namespace) -> str:
    """What to try after a run that stopped early, for the reason it stopped."""
    if status == "too many steps":
        return (f"the step budget ran out: raise --max-steps (now {args.max_steps:,}) or "
                "shorten --t-end")
    # step size underflow, non-finite state: tolerances are not the cause
    return ("the parameters may make the system stiff or blow up (e.g. a very large B, a tiny "
            "m, I or M); check them")


def run(args: argparse.Namespace) -> int:
    system = system_from_args(args)
    if args.output is not None and not args.output.endswith(".nc"):
        raise ValueError(f"--output must name a .nc file, got {args.output!r}")
    if args.output is not None:
        check_writable(args.output, "--output")
    if args.sample_interval <= 0:
        raise ValueError(f"--sample-interval must be > 0, got {args.sample_interval:g}")
    t0 = time.perf_counter()
    res = simulate(system, args.t_end, average_periods=args.average_periods, rtol=args.rtol,
                   atol=args.atol, method=args.method, max_steps=args.max_steps,
                   sample_interval=args.sample_interval if args.output else None)
    wall = time.perf_counter() - t0
    s = res.summary
    if args.output:
        ds = res.trajectory
        write_atomic(args.output, lambda path: ds.to_netcdf(path, engine="h5netcdf"))
    if args.json:
        d = s.to_dict()
        d["wall_time"] = wall
        d["method"] = args.method
        d["rtol"] = args.rtol
        d["atol"] = args.atol
        print(dump_json(d))
        return 0 if s.status == "ok" else 1
    print(f"model {s.model}, {system.n} sleigh(s), Omega = {system.Omega:.6g} rad/s, "
          f"t_end = {s.t_end:g} s, status {s.status}, {s.n_steps} steps, {wall:.2f} s wall")
    w0, w1 = s.average_window
    if s.status != "ok":
        print(f"sleighsync: error: the run stopped early at t = {w1:.6g} s ({s.status}): no "
              f"averages; {_advice(s.status, args)}", file=sys.stderr)
        if args.output:
            print(f"trajectory up to the stop written to {args.output}")
        return 1
    print(f"averages over [{w0:.6g}, {w1:.6g}] s ({args.average_periods} forcing periods)")
    for i in range(system.n):
        print(f"  sleigh {i + 1}: ubar = {_fmt(s.ubar[i])} m/s, omegabar = "
              f"{_fmt(s.omegabar[i])} rad/s, thetabar = {_fmt(s.thetabar[i])} rad")
    if s.heading_difference is not None:
        print(f"  heading difference thetabar_2 - thetabar_1 = {s.heading_difference:.10g} rad "
              f"({math.degrees(s.heading_difference):.4f} deg)")
    print(f"  platform amplitude max|(X, Y)| = {s.platform_amplitude:.6g} m")
    r = s.residuals
    print(f"  residuals: momentum {_fmt(r['momentum'])} (relative), power {_fmt(r['power'])} "
          f"(relative), constraint {_fmt(r['constraint'])} m/s")
    if args.output:
        print(f"trajectory written to {args.output}")
    return 0
