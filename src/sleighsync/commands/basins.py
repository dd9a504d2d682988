"""``sleighsync basins``: classify the final state over a grid of initial headings; write the
class image and the data."""

from __future__ import annotations

import argparse
import sys
import time

from .._io import check_writable
from ..limits import MAX_TASKS
from ..progress import Progress
from ._common import (
    add_system_options,
    dump_json,
    number,
    positive_int,
    system_from_args,
    write_atomic,
)


def register(sub) -> None:
    """Add the ``basins`` subcommand (basins of attraction) and its options to ``sub``, the
    subparsers of :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "basins", help="basins of attraction over (theta1(0), theta2(0))",
        description="Run one trajectory per grid point of initial headings (and optionally "
                    "initial platform displacements) with the ensemble engine and classify "
                    "its final state: aligned / opposed headings, drift+ / drift- (rotating "
                    "together), other, failed. Example: sleighsync basins --dphi pi/2 "
                    "--n-theta 24 --image basins.png --output basins.nc",
    )
    add_system_options(p, omit=("method", "theta0"))  # the headings are the grid: refused
    p.add_argument("--n-theta", type=positive_int, default=32,
                   help="grid points per heading over [0, 2pi) (default 32)")
    p.add_argument("--X0", type=number, nargs="+", metavar="X0",
                   help="initial platform displacements [m] (a third grid axis)")
    p.add_argument("--heading-tol", type=number, default=1e-3,
                   help="|thetabar_2 - thetabar_1| (or its distance to pi) below this is "
                        "aligned (opposed) (default 1e-3 rad)")
    p.add_argument("--drift-tol", type=number, default=1e-6,
                   help="|omegabar| above this is a drift (default 1e-6 rad/s)")
    p.add_argument("--image", metavar="FILE.png", help="write the class image (png/pdf/svg; "
                                                       "the folder must exist)")
    p.add_argument("--output", metavar="FILE.nc", help="write the data (netCDF; the folder "
                                                       "must exist)")
    p.add_argument("--max-tasks", type=positive_int, default=MAX_TASKS, metavar="N",
                   help=f"refuse a grid of more than N runs (default {MAX_TASKS:,}); a grid "
                        "whose memory estimate exceeds half of this machine's is refused too")
    p.add_argument("--json", action="store_true", help="print the class counts as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the grid of initial headings and print the counts per final state; write ``--output`` /
    ``--image`` if given. Returns 1 if every run failed, else 0."""
    from ..stability.basins import basins, check_size, class_counts, plot_basins

    gridded = {"theta0": "--n-theta"} | ({"X0": "--X0"} if args.X0 else {})
    for item in args.param:
        name = item.split("=", 1)[0].strip()
        if name in gridded:
            raise ValueError(f"--param {name} is not allowed here: the basins grid sets the "
                             f"initial {name} (see {gridded[name]})")
    system = system_from_args(args)
    if system.n != 2:
        raise ValueError(f"basins need two sleighs, got --n-sleighs {system.n}")
    system.require_periodic_forcing("`basins` (classified by drift per forcing period)")
    if args.output and not args.output.endswith(".nc"):
        raise ValueError(f"--output must name a .nc file, got {args.output!r}")
    if args.image and not args.image.endswith((".png", ".pdf", ".svg")):
        raise ValueError(f"--image must name a .png, .pdf or .svg file, got {args.image!r}")
    for opt, path in (("--output", args.output), ("--image", args.image)):
        if path:
            check_writable(path, opt)
    for name in ("heading_tol", "drift_tol"):
        if not getattr(args, name) > 0:
            raise ValueError(f"--{name.replace('_', '-')} must be > 0")
    n_x0 = len(args.X0) if args.X0 else 1
    total = check_size(args.n_theta, n_x0, args.max_tasks)  # before anything is allocated
    prog = Progress("basins", total, unit="runs", quiet=args.quiet or args.json)
    t0 = time.perf_counter()
    try:
        ds = basins(system, args.n_theta, X0=args.X0, t_end=args.t_end,
                    average_periods=args.average_periods, rtol=args.rtol, atol=args.atol,
                    heading_tol=args.heading_tol, drift_tol=args.drift_tol,
                    chunks=max(1, min(50, total // 64)), max_tasks=args.max_tasks,
                    progress=lambda done, tot: prog.update(done))
    finally:
        prog.close()
    wall = time.perf_counter() - t0
    if args.output:
        write_atomic(args.output, lambda p: ds.to_netcdf(p, engine="h5netcdf"))
    if args.image:
        write_atomic(args.image, lambda p: plot_basins(ds, p))
    counts = class_counts(ds)
    rc = 1 if counts.get("failed", 0) == total else 0  # nothing classified: say so by the code
    if args.json:
        print(dump_json({"counts": counts, "n_points": total, "wall_time": wall}))
        return rc
    print(f"{total} runs of {args.t_end:g} s in {wall:.1f} s; final states:")
    for c, k in counts.items():
        print(f"  {c:8s} {k:6d}  ({100 * k / total:.1f} %)")
    for path in (args.output, args.image):
        if path:
            print(f"written {path}")
    if rc:
        print("sleighsync: error: every run failed; check the parameters", file=sys.stderr)
    return rc
