"""``sleighsync lyapunov``: the largest Lyapunov exponent of a run (with and without the
rotation direction), the heading drift per period and what they say: periodic,
quasi-periodic or chaotic."""

from __future__ import annotations

import argparse
import sys
import time

from ..defaults import DEFAULT_ORBIT_ATOL, DEFAULT_ORBIT_RTOL
from ..limits import check_tolerances
from ._common import (
    add_system_options,
    dump_json,
    number,
    positive_int,
    require_positive,
    system_from_args,
)

LYAP_T_END = 2000.0  # s; the API's default (stability.lyapunov.DEFAULT_LYAP_T_END)


def register(sub) -> None:
    """Add the ``lyapunov`` subcommand (largest Lyapunov exponent and the classification of
    the motion) and its options to the subcommand parsers ``sub``."""
    p = sub.add_parser(
        "lyapunov", help="largest Lyapunov exponent: periodic, quasi-periodic or chaotic",
        description="Run --t-transient seconds from the initial state, then follow two tangent "
                    "vectors of the variational equations to --t-end, renormalised every "
                    "--periods forcing periods (Benettin): one as it is (the largest exponent, "
                    "0 on a periodic orbit because the rotation symmetry is neutral) and one "
                    "modulo the rotation (negative: periodic up to rotation; 0: quasi-periodic; "
                    "positive: chaotic). Prints both with their convergence estimates, the "
                    "heading drift per period and the classification. "
                    "Example: sleighsync lyapunov --dphi pi --t-end 2000 --json",
    )
    add_system_options(p, t_end=LYAP_T_END, omit=("rtol", "atol", "method", "average_periods"))
    g = p.add_argument_group("Lyapunov")
    g.add_argument("--t-transient", type=number, default=None,
                   help="seconds before the exponent is measured, rounded to whole forcing "
                        "periods (default: the whole periods nearest --t-end / 4)")
    g.add_argument("--periods", type=positive_int, default=1,
                   help="forcing periods between renormalisations (default 1)")
    g.add_argument("--seed", type=int, default=0,
                   help="seed of the initial tangent vectors (default 0)")
    g.add_argument("--lyap-rtol", type=number, default=DEFAULT_ORBIT_RTOL,
                   help=f"relative tolerance (default {DEFAULT_ORBIT_RTOL:g})")
    g.add_argument("--lyap-atol", type=number, default=DEFAULT_ORBIT_ATOL,
                   help=f"absolute tolerance (default {DEFAULT_ORBIT_ATOL:g})")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Estimate the largest Lyapunov exponent of the run the options describe and print it
    with its error estimate, the drift per period and the classification (or one JSON object
    with ``--json``); returns the exit code."""
    from ..stability.lyapunov import largest_lyapunov

    system = system_from_args(args)
    require_positive(args, "t_end")
    if args.seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {args.seed}")
    check_tolerances(args.lyap_rtol, args.lyap_atol, ("--lyap-rtol", "--lyap-atol"))
    if not args.json and sys.stderr.isatty():
        print("following the tangent vectors ...", file=sys.stderr)
    t0 = time.perf_counter()
    res = largest_lyapunov(system, t_end=args.t_end, t_transient=args.t_transient,
                           periods=args.periods, rtol=args.lyap_rtol, atol=args.lyap_atol,
                           seed=args.seed)
    wall = time.perf_counter() - t0
    d = res.to_dict()
    d["wall_time"] = wall
    d["model"] = system.model
    d["n_sleighs"] = system.n
    if args.json:
        print(dump_json(d))
        return 0
    print(f"model {system.model}, {system.n} sleigh(s), transient {res.t_transient:.6g} s, "
          f"{res.renormalizations} renormalisations every {res.interval:.6g} s to t = "
          f"{res.t_end:.6g} s ({wall:.2f} s wall)")
    print(f"largest exponent           {res.value:+.6f} +- {res.error:.1e} 1/s "
          "(0 on a periodic orbit: the rotation is neutral)")
    print(f"modulo the rotation        {res.reduced:+.6f} +- {res.reduced_error:.1e} 1/s")
    print(f"heading drift per period   {res.drift_per_period:+.9g} +- {res.drift_error:.1e} rad "
          f"(rotation number {res.rotation_number:+.9g})")
    print(f"classification: {res.classification}")
    return 0
