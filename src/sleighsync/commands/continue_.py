"""``sleighsync continue``: follow branches of periodic orbits in dphi, locate where they lose
stability (bisection), write the branch table and a plot."""

from __future__ import annotations

import argparse
import math
import sys
import time

from .._io import check_writable
from ..defaults import DEFAULT_STARTS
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
    """Add the ``continue`` subcommand (continuation in dphi) and its options to ``sub``, the
    subparsers of :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "continue", help="continue periodic orbits in dphi and locate stability boundaries",
        description="Seed one branch at each --starts value (the orbit reached after --t-end "
                    "seconds), follow it across --span with a tangent predictor, and bisect "
                    "every stability change to --width rad. Example: sleighsync continue "
                    "--theta0 0.5 2.5 --output branches.csv --plot branches.png",
    )
    # dphi is the continuation parameter (--starts, --span); options it would ignore are refused
    add_system_options(p, omit=("rtol", "atol", "method", "average_periods", "dphi"))
    g = p.add_argument_group("continuation")
    g.add_argument("--starts", type=number, nargs="+", default=list(DEFAULT_STARTS),
                   metavar="DPHI", help="dphi values that seed branches (default 0 pi/2 pi "
                                        "3pi/2)")
    g.add_argument("--span", type=number, nargs=2, default=[0.0, 2 * math.pi],
                   metavar=("LO", "HI"), help="dphi range (default 0 2pi)")
    g.add_argument("--step", type=number, default=2 * math.pi / 64,
                   help="largest dphi step (default 2pi/64)")
    g.add_argument("--width", type=number, default=1e-4,
                   help="bisect boundaries to this bracket width [rad] (default 1e-4)")
    p.add_argument("--output", metavar="FILE.csv", help="write the branch table (csv or "
                                                        "parquet; the folder must exist)")
    p.add_argument("--plot", metavar="FILE.png", help="plot max |multiplier| and heading "
                                                      "difference against dphi (the folder "
                                                      "must exist)")
    p.add_argument("--max-tasks", type=positive_int, default=MAX_TASKS, metavar="N",
                   help=f"refuse a continuation of more than N orbits (at least one per --step "
                        f"across --span per branch; default {MAX_TASKS:,})")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (boundaries and the table) on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Continue the periodic orbits in dphi from each of ``--starts`` and print the branches and
    boundaries (or ``--json``); write ``--output`` / ``--plot`` if given. Returns 1 if no orbit
    was found at any start, else 0."""
    from ..stability.continuation import check_size, continue_dphi
    from ..stability.plots import plot_branches

    system = system_from_args(args)
    if system.n < 2:
        raise ValueError("--n-sleighs must be >= 2 for a continuation in dphi")
    system.require_periodic_forcing("`continue` (branches of periodic orbits)")
    lo, hi = args.span
    if not lo < hi:
        raise ValueError(f"--span must be increasing, got {lo:g} {hi:g}")
    for name in ("step", "width"):
        if not getattr(args, name) > 0:
            raise ValueError(f"--{name} must be > 0, got {getattr(args, name):g}")
    for d in args.starts:
        if not lo <= d <= hi:
            raise ValueError(f"--starts: {d:g} lies outside --span [{lo:g}, {hi:g}]")
    if args.output and not args.output.endswith((".csv", ".parquet")):
        raise ValueError(f"--output must name a .csv or .parquet file, got {args.output!r}")
    if args.plot and not args.plot.endswith((".png", ".pdf", ".svg")):
        raise ValueError(f"--plot must name a .png, .pdf or .svg file, got {args.plot!r}")
    for opt, path in (("--output", args.output), ("--plot", args.plot)):
        if path:
            check_writable(path, opt)
    total = check_size(len(args.starts), (lo, hi), args.step, args.max_tasks)
    prog = Progress("continuation", total, unit="orbits (estimate)", quiet=args.quiet or args.json)
    t0 = time.perf_counter()
    try:
        cont = continue_dphi(system, args.starts, span=(lo, hi), step=args.step,
                             width=args.width, guess_time=args.t_end, max_tasks=args.max_tasks,
                             progress=lambda b, d, o: prog.advance(1, f"branch {b} dphi {d:.4f}"))
    finally:
        prog.close()
    wall = time.perf_counter() - t0
    if args.output:
        if args.output.endswith(".csv"):
            write_atomic(args.output, lambda p: cont.table.to_csv(p, index=False))
        else:
            write_atomic(args.output, lambda p: cont.table.to_parquet(p, index=False))
    if args.plot:
        write_atomic(args.plot, lambda p: plot_branches(cont, p))
    rc = 0 if len(cont.table) else 1  # no orbit found at any start
    if args.json:
        print(dump_json({"boundaries": [b.to_dict() for b in cont.boundaries],
                         "table": cont.table.to_dict(orient="records"), "wall_time": wall}))
        return rc
    if rc:
        print("sleighsync: error: no periodic orbit found at any of --starts", file=sys.stderr)
        return rc
    print(f"{len(cont.table)} orbits on {cont.table['branch'].nunique()} branches in "
          f"{wall:.1f} s")
    for b, part in cont.table.groupby("branch"):
        st = part[part["stable"]]
        rel = part["heading_relation"].iloc[0]
        print(f"branch {b} ({rel}): dphi {part['dphi'].min():.5f} .. {part['dphi'].max():.5f}"
              f", {len(st)} of {len(part)} orbits stable")
    print("boundaries (dphi, bracket width, kind, critical multiplier):"
          + ("" if cont.boundaries else " none"))
    for bd in cont.boundaries:
        z = bd.critical_multiplier
        print(f"  branch {bd.branch} ({bd.heading_relation}): {bd.dphi:.6f} +- "
              f"{bd.width / 2:.1e} rad, {bd.kind}, stable {bd.stable_side}, "
              f"m = {z.real:+.6f}{z.imag:+.6f}i")
    for path in (args.output, args.plot):
        if path:
            print(f"written {path}")
    return 0
