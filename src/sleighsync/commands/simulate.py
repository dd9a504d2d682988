"""``sleighsync simulate``: one run, its summary, optionally the trajectory as netCDF."""

from __future__ import annotations

import argparse
import math
import sys
import time

from .._io import check_writable
from ..defaults import DEFAULT_MAX_STEPS, DEFAULT_SAMPLE_INTERVAL, DEFAULT_STEADY_TOL, DEFAULT_T_MAX
from ._common import (
    add_system_options,
    dump_json,
    number,
    positive_int,
    require_positive,
    system_from_args,
    write_atomic,
)


def register(sub) -> None:
    """Add the ``simulate`` subcommand (one run and its summary) and its options to ``sub``, the
    subparsers of :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "simulate", help="integrate one system and print its summary",
        description="Integrate N sleighs on the platform and print period averages, the "
                    "platform amplitude and the invariant residuals (momentum, power, "
                    "constraint). Example: sleighsync simulate --dphi pi --theta0 0.5 2.5",
    )
    add_system_options(p)
    p.set_defaults(t_end=None)  # 1000 s unless --steady (which runs until steady or --t-max)
    s = p.add_argument_group("steady state (the certificate is on every run)")
    s.add_argument("--steady", action="store_true",
                   help="run until steady: until the certificate says the window's mean speeds "
                        "are within --steady-tol of their limits, or until --t-max (then the "
                        "run is flagged not converged); replaces --t-end")
    s.add_argument("--t-max", type=number, default=DEFAULT_T_MAX,
                   help=f"longest run with --steady [s] (default {DEFAULT_T_MAX:g})")
    s.add_argument("--steady-tol", type=number, default=DEFAULT_STEADY_TOL,
                   help="converged = the window's ubar within this of its limit [m/s] "
                        f"(default {DEFAULT_STEADY_TOL:g})")
    p.add_argument("--sample-interval", type=number, default=DEFAULT_SAMPLE_INTERVAL,
                   help="trajectory sample interval [s] for --output "
                        f"(default {DEFAULT_SAMPLE_INTERVAL:g})")
    p.add_argument("--stroboscopic", action="store_true",
                   help="sample the trajectory for --output once per forcing period, at "
                        "t = k T (the stroboscopic map), instead of every --sample-interval")
    p.add_argument("--max-steps", type=positive_int, default=DEFAULT_MAX_STEPS, metavar="N",
                   help=f"give up after N accepted steps (default {DEFAULT_MAX_STEPS:,})")
    p.add_argument("--output", metavar="FILE.nc", help="write the sampled trajectory (netCDF; "
                                                       "the folder must exist)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--strict", action="store_true",
                   help="exit 1 when the run has a quality flag (a balance law violated beyond "
                        "its threshold) or its averages had not settled to --steady-tol")
    p.set_defaults(func=run)


def _fmt(v) -> str:
    if v is None or v != v:  # None or NaN: not available (fixed ground, or a failed run)
        return "n/a"
    return f"{v:.10g}"


def _advice(status: str, args: argparse.Namespace) -> str:
    """What to try after a run that stopped early, for the reason it stopped."""
    if status == "too many steps":
        return (f"the step budget ran out: raise --max-steps (now {args.max_steps:,}) or "
                f"shorten {'--t-max' if args.steady else '--t-end'}")
    if max(args.rtol, args.atol) > LOOSE_TOLERANCE:  # steps that large can leave the solution
        return (f"--rtol {args.rtol:g} / --atol {args.atol:g} are loose enough to let the steps "
                "jump off the solution; try the defaults (1e-8)")
    if status == "step size underflow" and args.rtol < TIGHT_RTOL:
        return (f"--rtol {args.rtol:g} / --atol {args.atol:g} are at the edge of what double "
                "precision can meet (a state component near 0 with almost no --atol); loosen "
                "them")
    # step size underflow, non-finite state otherwise: the tolerances are not the cause
    return ("the parameters may make the system stiff or blow up (e.g. a very large B, a tiny "
            "m, I or M); check them")


TIGHT_RTOL = 1e-13
"""Below this rtol a step size underflow is blamed on the tolerances (rtol = 1e-15 with atol =
1e-100 underflows on the paper's system; 1e-15 with 1e-30, and 1e-14 with 1e-100, run)."""
LOOSE_TOLERANCE = 1e-2
"""Above this rtol or atol a failed run is blamed on the tolerances rather than the
parameters (at rtol = 0.999999, atol = 1e100 the paper's system blew up after 8 steps)."""


def run(args: argparse.Namespace) -> int:
    """Integrate the system and print its summary (or ``--json``); write the trajectory to
    ``--output`` if given. Returns 1 if the run stopped early (with ``--strict`` also for a
    quality flag or averages not settled), else 0."""
    from ..simulate import simulate

    system = system_from_args(args)
    if args.output is not None and not args.output.endswith(".nc"):
        raise ValueError(f"--output must name a .nc file, got {args.output!r}")
    if args.output is not None:
        check_writable(args.output, "--output")
    if args.sample_interval <= 0:
        raise ValueError(f"--sample-interval must be > 0, got {args.sample_interval:g}")
    if args.steady and args.t_end is not None:
        raise ValueError("--steady runs until steady or --t-max; it takes no --t-end")
    for flag in ("steady", "stroboscopic"):
        if getattr(args, flag):
            system.require_periodic_forcing(f"--{flag}")
    require_positive(args, "t_max", "steady_tol")
    t0 = time.perf_counter()
    t_end = None if args.steady else (1000.0 if args.t_end is None else args.t_end)
    res = simulate(system, t_end, average_periods=args.average_periods, rtol=args.rtol,
                   atol=args.atol, method=args.method, max_steps=args.max_steps,
                   sample_interval=args.sample_interval if args.output else None,
                   sample="stroboscopic" if args.stroboscopic else "interval",
                   steady=args.steady, steady_tol=args.steady_tol, t_max=args.t_max,
                   errors="ignore")  # the command prints its own warning lines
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
        d["steady_tol"] = args.steady_tol
        d["theta0"] = list(system.sleigh_values("theta0"))
        d["theta0_default"] = args.theta0 is None and not any(
            p.split("=", 1)[0].strip() == "theta0" for p in args.param)
        print(dump_json(d))
        return _exit_code(s, args)
    w0, w1 = s.average_window or (float("nan"), s.t_reached)
    length = (f"run until steady, stopped at t = {w1:g} s (t_max = {s.t_end:g} s)"
              if args.steady else f"t_end = {s.t_end:g} s")
    print(f"model {s.model}, {system.n} sleigh(s), Omega = {system.Omega:.6g} rad/s, "
          f"{length}, status {s.status}, {s.n_steps} steps, {wall:.2f} s wall")
    if s.status != "ok":
        print(f"sleighsync: error: the run stopped early at t = {w1:.6g} s ({s.status}): no "
              f"averages; {_advice(s.status, args)}", file=sys.stderr)
        if args.output:
            print(f"trajectory up to the stop written to {args.output}")
        return 1
    heads = ", ".join(f"{t:.6g}" for t in system.sleigh_values("theta0"))
    default = args.theta0 is None and not any(p.split("=", 1)[0].strip() == "theta0"
                                              for p in args.param)
    print(f"initial headings theta0 = ({heads}) rad{' (the default)' if default else ''}")
    k = s.average_periods
    print(f"averages over [{w0:.6g}, {w1:.6g}] s ({k} forcing period{'s' if k != 1 else ''})")
    for i in range(system.n):
        print(f"  sleigh {i + 1}: ubar = {_fmt(s.ubar[i])} m/s, omegabar = "
              f"{_fmt(s.omegabar[i])} rad/s, thetabar = {_fmt(s.thetabar[i])} rad")
    if s.heading_difference is not None:
        print(f"  heading difference thetabar_2 - thetabar_1 = {s.heading_difference:.10g} rad "
              f"({math.degrees(s.heading_difference):.4f} deg)")
    print(f"  platform amplitude max|(X, Y)| = {s.platform_amplitude:.6g} m")
    c = s.collective
    if c is not None and system.n > 2:
        drift = ", ".join(str(i + 1) for i in c.drifting) or "none"
        print(f"  swarm{'' if s.converged else ' (NOT settled: the averages of a transient)'}: "
              f"R1 {c.R1:.4g}, R2 {c.R2:.4g}; {c.n_clusters} heading cluster(s) of "
              f"{'+'.join(map(str, c.cluster_sizes))}; formation speed "
              f"{c.formation_speed:.6g} m/s (efficiency {c.formation_efficiency:.4g}); "
              f"drifting: {drift}")
    r = s.residuals
    print(f"  residuals: momentum {_fmt(r['momentum'])} (relative), power {_fmt(r['power'])} "
          f"(relative), constraint {_fmt(r['constraint'])} m/s")
    verdict = "converged" if s.converged else "NOT converged"
    rate = ("too fast to see" if s.decay_rate is None
            else f"{s.decay_rate:.6g} per forcing period")
    print(f"  steady state: {verdict} (ubar within {_fmt(s.steady_residual)} m/s of its limit; "
          f"--steady-tol {args.steady_tol:g}), {s.steady_state}, decay rate {rate}, drift "
          f"{_fmt(s.drift_per_period)} rad per period")
    print(f"  quality: {s.quality}" + (" (the printed equations break the balance laws by "
                                        "design)" if s.model in ("as-printed", "as-printed-signfix")
                                        else ""))
    if s.quality not in ("ok", "n/a"):
        print(f"sleighsync: warning: the run violates its balance laws ({s.quality}) beyond "
              "the thresholds: do not trust its numbers (a tighter --rtol/--atol, or less "
              "extreme parameters)", file=sys.stderr)
    if not s.converged:
        hint = ("raise --t-max" if args.steady else "use --steady, or a longer --t-end")
        print(f"sleighsync: warning: the averages have not settled to --steady-tol: {hint}",
              file=sys.stderr)
    if args.output:
        print(f"trajectory written to {args.output}")
    return _exit_code(s, args)


def _exit_code(s, args: argparse.Namespace) -> int:
    """1 for a failed run; with --strict also for a quality flag or unsettled averages."""
    if s.status != "ok":
        return 1
    if args.strict and (s.quality not in ("ok", "n/a") or not s.converged):
        return 1
    return 0
