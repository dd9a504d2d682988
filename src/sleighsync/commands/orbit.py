"""``sleighsync orbit``: shoot for the periodic orbit reached from the given start, print its
Floquet multipliers, stability and sync state."""

from __future__ import annotations

import argparse
import sys
import time

from ..defaults import DEFAULT_ORBIT_ATOL as DEFAULT_ATOL
from ..defaults import DEFAULT_ORBIT_RTOL as DEFAULT_RTOL
from ..limits import check_count, check_tolerances
from ._common import (
    add_system_options,
    dump_json,
    number,
    positive_int,
    require_positive,
    system_from_args,
)


def register(sub) -> None:
    """Add the ``orbit`` subcommand (periodic orbit and Floquet multipliers) and its options to
    ``sub``, the subparsers of :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "orbit", help="find the periodic orbit (modulo rotation) and its Floquet multipliers",
        description="Run --t-end seconds from the initial state for a guess, then Newton-shoot "
                    "on the period map modulo the rotation symmetry (monodromy from the "
                    "variational equations). Prints the multipliers with the symmetry one "
                    "marked, the stability verdict, the sync state and the Newton residuals. "
                    "Example: sleighsync orbit --dphi pi --theta0 0.5 2.5 --json",
    )
    # the shooting has its own tolerances; options it would ignore are refused, not accepted
    add_system_options(p, omit=("rtol", "atol", "method", "average_periods"))
    g = p.add_argument_group("shooting")
    g.add_argument("--periods", type=positive_int, default=1,
                   help="orbit period in forcing periods (default 1)")
    g.add_argument("--tol", type=number, default=1e-10,
                   help="Newton tolerance on max|g_-a P(r) - r| (default 1e-10)")
    g.add_argument("--max-iter", type=positive_int, default=12,
                   help="Newton iterations at most (default 12, at most 100)")
    g.add_argument("--shoot-rtol", type=number, default=DEFAULT_RTOL,
                   help=f"relative tolerance of the shooting integrations (default "
                        f"{DEFAULT_RTOL:g})")
    g.add_argument("--shoot-atol", type=number, default=DEFAULT_ATOL,
                   help=f"absolute tolerance of the shooting integrations (default "
                        f"{DEFAULT_ATOL:g})")
    g.add_argument("--jacobian", choices=("variational", "fd"), default="variational",
                   help="monodromy from the tangent-linear field (default) or finite "
                        "differences")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Find the periodic orbit (modulo rotation) reached from the initial state and print it and its
    Floquet multipliers (or ``--json``). Returns 1 if Newton did not converge, else 0."""
    from ..stability.floquet import MAX_NEWTON_ITER, convergence_orders, find_orbit

    system = system_from_args(args)
    require_positive(args, "tol", "t_end")
    check_tolerances(args.shoot_rtol, args.shoot_atol, ("--shoot-rtol", "--shoot-atol"))
    check_count(args.max_iter, "--max-iter", MAX_NEWTON_ITER,
                what="sleighsync.stability.floquet.MAX_NEWTON_ITER")
    if not args.json and sys.stderr.isatty():
        print("finding the orbit ...", file=sys.stderr)
    t0 = time.perf_counter()
    orbit = find_orbit(system, periods=args.periods, tol=args.tol, max_iter=args.max_iter,
                       rtol=args.shoot_rtol, atol=args.shoot_atol, jacobian=args.jacobian,
                       guess_time=args.t_end)
    wall = time.perf_counter() - t0
    d = orbit.to_dict()
    d["wall_time"] = wall
    d["convergence_orders"] = convergence_orders(orbit.newton_residuals)
    heads = list(system.sleigh_values("theta0"))  # where the run to the first guess started
    default = args.theta0 is None and not any(p.split("=", 1)[0].strip() == "theta0"
                                              for p in args.param)
    d["theta0"], d["theta0_default"] = heads, default
    if args.json:
        print(dump_json(d))
        return 0 if orbit.converged else 1
    print(f"model {system.model}, {system.n} sleigh(s), dphi = {system.dphi:.6g} rad, period "
          f"{orbit.period:.6g} s, {'converged' if orbit.converged else 'NOT converged'} "
          f"({wall:.2f} s wall)")
    print(f"started from theta0 = ({', '.join(f'{t:.6g}' for t in heads)}) rad"
          f"{' (the default)' if default else ''}, run {args.t_end:g} s to the first guess")
    print("Newton residuals: " + ", ".join(f"{r:.3e}" for r in orbit.newton_residuals))
    print(f"drift per period alpha = {orbit.alpha[0]:.10g} rad (omegabar = "
          f"{orbit.omegabar:.6g} rad/s)")
    print("Floquet multipliers (modulus, value):")
    for j, z in enumerate(orbit.multipliers):
        mark = "   <- symmetry (rotation)" if j in orbit.symmetry_indices else ""
        print(f"  {j:2d}  |m| = {abs(z):.10f}   {z.real:+.10f} {z.imag:+.10f}i{mark}")
    print(f"stable: {'yes' if orbit.stable else 'no'} (largest non-symmetry modulus "
          f"{orbit.max_modulus:.10f})")
    if system.n >= 2:
        print(f"sync state: {orbit.sync_state}; headings {orbit.heading_relation} "
              f"(thetabar_2 - thetabar_1 = {orbit.heading_difference:.10g} rad)")
    print("ubar = " + ", ".join(f"{u:.10g}" for u in orbit.ubar) + " m/s")
    if not orbit.converged:
        print("sleighsync: warning: Newton did not converge", file=sys.stderr)
        return 1
    return 0
