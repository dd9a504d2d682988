"""``sleighsync design``: the phases (and amplitudes) that make a swarm do what you ask."""

from __future__ import annotations

import argparse
import json
import os
import sys

from ..swarm.design import OBJECTIVES, VARY


def register(sub) -> None:
    """Add the ``design`` subcommand to ``sub``, the subparsers of
    :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "design", help="design the actuation phases (and amplitudes) of a swarm",
        description="Search the rotor phases phi_i (phi_1 = 0) and, with --vary phases,B, the "
                    "amplitudes B_i of N sleighs for the collective state an objective asks "
                    "for, robustly: a candidate scores the worst of --starts random initial-"
                    "heading sets (SciPy's differential evolution, each generation one batch "
                    "of the ensemble engine). The best design is certified: re-run from "
                    "--basin-starts fresh starts until steady (the share reaching the target "
                    "state is the basin share), its periodic orbit found with its Floquet "
                    "multipliers, and compared with the equal, alternating and splay patterns "
                    "on the same starts. Objectives: formation-speed (the swarm's mean "
                    "velocity |sum ubar_i exp(i thetabar_i)| / N), still-platform (the least "
                    "platform amplitude while every sleigh keeps --speed-floor), one-cluster "
                    "(R1), opposed-pairs (R2 - R1), clusters:K (R_K - max of R_1..R_K-1); "
                    "docs/design.md has the formulas. Example: sleighsync design --n-sleighs 4 "
                    "--objective formation-speed",
    )
    p.add_argument("--n-sleighs", type=int, default=4, metavar="N",
                   help="number of sleighs (default 4)")
    p.add_argument("--objective", default="formation-speed", metavar="OBJ",
                   help=f"one of {', '.join(OBJECTIVES)} (default formation-speed)")
    p.add_argument("--vary", default="phases", choices=VARY,
                   help="what to design (default: the phases)")
    p.add_argument("--starts", type=int, default=8, metavar="K",
                   help="random initial-heading sets every candidate is scored on (default 8)")
    p.add_argument("--budget", type=int, default=600, metavar="EVALS",
                   help="candidate designs to evaluate (default 600; each costs K runs)")
    p.add_argument("--seed", type=int, default=0, help="seeds the search and the starts")
    p.add_argument("--quantile", type=float, default=None, metavar="Q",
                   help="score by this quantile of the starts instead of the worst")
    p.add_argument("--speed-floor", type=float, default=0.01, metavar="U",
                   help="still-platform: the least mean speed of every sleigh [m/s]")
    p.add_argument("--basin-starts", type=int, default=64, metavar="K",
                   help="fresh starts of the certificate (default 64)")
    p.add_argument("--no-certify", action="store_true", help="the search alone")
    p.add_argument("--max-tasks", type=int, default=10_000_000, metavar="N",
                   help="refuse a design of more runs than this (default 10,000,000)")
    p.add_argument("--json", action="store_true", help="print the design as one JSON object")
    p.add_argument("--out", metavar="DIR",
                   help="also write DIR/design.json and DIR/design.toml (DIR new or empty)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Search, certify and print the design; returns 0."""
    from .._io import check_out_dir, write_atomic
    from ..swarm.design import design

    if args.out is not None:
        check_out_dir(args.out, "--out")
        if os.path.isdir(args.out) and os.listdir(args.out):
            raise ValueError(f"--out {args.out!r} is not empty: choose an empty or new folder")
    d = design(args.n_sleighs, args.objective, vary=args.vary, starts=args.starts,
               budget=args.budget, seed=args.seed, quantile=args.quantile,
               speed_floor=args.speed_floor, basin_starts=args.basin_starts,
               certify=not args.no_certify, progress=not (args.quiet or args.json),
               max_tasks=args.max_tasks)
    doc = d.to_dict()
    if args.out is not None:
        os.makedirs(args.out, exist_ok=True)
        for name, text in (("design.json", json.dumps(doc, indent=1) + "\n"),
                           ("design.toml", d.toml())):
            def write(tmp: str, text: str = text) -> None:
                with open(tmp, "w", encoding="utf-8") as fh:
                    fh.write(text)

            write_atomic(os.path.join(args.out, name), write)
    if args.json:
        json.dump(doc, sys.stdout)
        print()
        return 0
    how = (f"the worst of {args.starts} starts" if args.quantile is None
           else f"the {args.quantile:g} quantile of {args.starts} starts")
    print(f"design for {d.n_sleighs} sleighs, objective {d.objective}: score {d.score:.6g} "
          f"({how}; {d.evaluations} evaluations, "
          f"{d.generations} generations, {d.wall_seconds:.0f} s)")
    print("phases [rad]: " + ", ".join(f"{p:.6f}" for p in d.phases))
    if d.amplitudes is not None:
        print("amplitudes B: " + ", ".join(f"{b:.6f}" for b in d.amplitudes))
    if not args.no_certify:
        settled = "every fresh start settled" if d.converged else "not every fresh start settled"
        print(f"certificate: {settled}; score from {args.basin_starts} fresh starts "
              f"{d.certified_score:.6g}; basin share {d.basin_share:.0%}")
        if d.stable is None:
            print("orbit: not found")
        else:
            mods = ", ".join(f"{m:.4g}" for m in d.multipliers[:6])
            print(f"orbit: {'stable' if d.stable else 'NOT stable'} apart from the rotation "
                  f"multiplier; |multipliers| {mods}{' ...' if len(d.multipliers) > 6 else ''}")
        print("named patterns on the same starts: " + ", ".join(
            f"{k} {v:.6g}" for k, v in d.patterns.items()))
    print("reproduce it:")
    print("  " + d.command())
    print("  or, in a sweep spec:")
    for line in d.toml().splitlines():
        print("    " + line)
    return 0
