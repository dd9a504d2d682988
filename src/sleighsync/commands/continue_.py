"""``sleighsync continue``: follow branches of periodic orbits in one parameter (dphi by
default), locate where they change stability, write the branch table and a plot."""

from __future__ import annotations

import argparse
import math
import sys
import time

from ..defaults import CONTINUATION_METHODS as METHODS
from ..defaults import DEFAULT_BOUNDARY_WIDTH as DEFAULT_WIDTH
from ..defaults import DEFAULT_STARTS
from ..limits import MAX_TASKS
from ..progress import Progress
from ..stability.parameter import allowed_text, parameter
from ._common import (
    add_system_options,
    check_outputs,
    dump_json,
    number,
    positive_int,
    require_positive,
    system_from_args,
    write_atomic,
)


def register(sub) -> None:
    """Add the ``continue`` subcommand (continuation in any parameter) and its options to
    ``sub``, the subparsers of :func:`~sleighsync.cli.build_parser`; its ``func`` is
    :func:`run`."""
    p = sub.add_parser(
        "continue", help="continue periodic orbits in one parameter and locate stability "
                         "boundaries",
        description="Seed one branch at each --starts value (the orbit reached after --t-end "
                    "seconds), follow it across --span (pseudo-arclength: around folds), locate "
                    "every change of stability to --width, and start the drifting branches "
                    "born at the pitchforks of the symmetric ones. Examples: sleighsync "
                    "continue --output branches.csv --plot branches.png; sleighsync continue "
                    "--vary beta --span 0.5 3 --dphi 0.8; sleighsync continue --vary B[2] "
                    "--span 0.5 1.5 --dphi pi",
    )
    # the shooting has its own tolerances: options it would ignore are refused
    add_system_options(p, omit=("rtol", "atol", "method", "average_periods"))
    g = p.add_argument_group("continuation")
    g.add_argument("--vary", default="dphi", metavar="NAME",
                   help=f"the parameter to continue in (default dphi): {allowed_text()}")
    g.add_argument("--starts", type=number, nargs="+", default=None, metavar="VALUE",
                   help="values that seed branches (default for dphi: 0 pi/2 pi 3pi/2; "
                        "otherwise the system's own value)")
    g.add_argument("--span", type=number, nargs=2, default=None, metavar=("LO", "HI"),
                   help="parameter range (default 0 2pi for dphi; required otherwise)")
    g.add_argument("--step", type=number, default=None,
                   help="largest step (arclength, about the parameter's units; default "
                        "span/64)")
    g.add_argument("--width", type=number, default=DEFAULT_WIDTH,
                   help=f"locate boundaries to this bracket in the parameter (default "
                        f"{DEFAULT_WIDTH:g})")
    g.add_argument("--continuation", choices=METHODS, default="arclength",
                   help="pseudo-arclength (default; goes around folds) or natural-parameter "
                        "steps (stop at a fold)")
    g.add_argument("--no-switch", action="store_true",
                   help="do not start the drifting branches born at pitchforks")
    p.add_argument("--output", metavar="FILE.csv", help="write the branch table (csv or "
                                                        "parquet; the folder must exist)")
    p.add_argument("--plot", metavar="FILE.png", help="plot max |multiplier| and heading "
                                                      "difference against the parameter "
                                                      "(the folder must exist)")
    p.add_argument("--max-tasks", type=positive_int, default=MAX_TASKS, metavar="N",
                   help=f"refuse a continuation of more than N orbits (at least one per --step "
                        f"across --span per branch; default {MAX_TASKS:,})")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (boundaries and the table) on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Continue the periodic orbits in ``--vary`` (dphi by default) from each of ``--starts``
    and print the branches and boundaries (or ``--json``); write ``--output`` / ``--plot`` if
    given. Returns 1 if no orbit was found at any start, else 0."""
    from ..stability.continuation import check_size, continue_orbits, step_rule
    from ..stability.plots import plot_branches

    system = system_from_args(args)
    system.require_periodic_forcing("`continue` (branches of periodic orbits)")
    param = parameter(args.vary, system)
    if param.name == "dphi" and args.dphi is not None:
        raise ValueError("--dphi is the continuation parameter here (--vary dphi): give "
                         "--starts and --span instead")
    if args.span is None and param.name != "dphi":
        raise ValueError(f"--span LO HI is required for a continuation in {param.label}")
    lo, hi = args.span if args.span is not None else (0.0, 2 * math.pi)
    if not lo < hi:
        raise ValueError(f"--span must be increasing, got {lo:g} {hi:g}")
    if not math.isfinite(hi - lo):
        raise ValueError(f"--span is too wide: its width {hi:g} - ({lo:g}) is not a finite "
                         "number")
    starts = args.starts
    if starts is None:
        starts = list(DEFAULT_STARTS) if param.name == "dphi" else [param.get(system)]
    step = args.step if args.step is not None else (hi - lo) / 64
    for name, v in (("step", step), ("width", args.width)):
        if not v > 0:
            raise ValueError(f"--{name} must be > 0, got {v:g}")
    step = min(step, hi - lo)  # as continue_orbits takes it
    for d in starts:
        if not lo <= d <= hi:
            raise ValueError(f"--starts: {d:g} lies outside --span [{lo:g}, {hi:g}]")
    require_positive(args, "t_end")
    check_outputs(args, (".csv", ".parquet"))
    total = check_size(len(starts), (lo, hi), step, args.max_tasks, param.unit or "units",
                       *step_rule(param, system, (lo, hi)))
    prog = Progress("continuation", total, unit="orbits (estimate)", quiet=args.quiet or args.json)
    t0 = time.perf_counter()
    try:
        cont = continue_orbits(system, param, (lo, hi), starts, method=args.continuation,
                               step=step, width=args.width, switch=not args.no_switch,
                               guess_time=args.t_end, max_tasks=args.max_tasks,
                               progress=lambda b, v, o: prog.advance(
                                   1, f"branch {b} {param.label} {v:.4f}"))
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
        print(dump_json({"parameter": param.label, "span": [lo, hi],
                         "complete": cont.complete, "covered": cont.covered,
                         "coverage": cont.coverage_text(),
                         "ends": [e.to_dict() for e in cont.ends],
                         "failed_starts": [{"value": v, "reason": w}
                                           for v, w in cont.failed_starts],
                         "boundaries": [b.to_dict() for b in cont.boundaries],
                         "bifurcations": [b.to_dict() for b in cont.bifurcations],
                         "table": cont.table.to_dict(orient="records"), "wall_time": wall}))
        return rc
    if rc:
        print("sleighsync: error: no periodic orbit found at any of --starts", file=sys.stderr)
        return rc
    u = f" {param.unit}" if param.unit else ""
    print(f"{len(cont.table)} orbits on {cont.table['branch'].nunique()} branches in "
          f"{wall:.1f} s ({args.continuation} continuation in {param.label})")
    for b, part in cont.table.groupby("branch"):
        st = part[part["stable"]]
        rel = part["regime"].iloc[len(part) // 2]
        print(f"branch {b} ({rel}): {param.label} {part['value'].min():.5f} .. "
              f"{part['value'].max():.5f}, {len(st)} of {len(part)} orbits stable")
    if not cont.complete:  # what was not covered is not known to be free of boundaries
        print(f"incomplete: {cont.coverage_text()}")
    none = " none" if cont.complete else \
        f" none in what was covered ({', '.join(f'{a:.6g} to {b:.6g}' for a, b in cont.covered)})"
    print(f"boundaries ({param.label}, uncertainty, kind, critical multiplier):"
          + ("" if cont.boundaries else none))
    for bd in cont.boundaries:
        z = bd.critical_multiplier
        print(f"  branch {bd.branch} ({bd.regime}): {bd.value:.8f} +- "
              f"{bd.width / 2:.1e}{u}, {bd.kind}, stable {bd.stable_side}, "
              f"m = {z.real:+.6f}{z.imag:+.6f}i")
    other = [b for b in cont.bifurcations if not b.stability_change]
    if other:
        print("other bifurcations (on unstable parts of branches):")
        for bd in other:
            print(f"  branch {bd.branch} ({bd.regime}): {bd.value:.8f}{u}, {bd.kind}")
    for path in (args.output, args.plot):
        if path:
            print(f"written {path}")
    return 0
