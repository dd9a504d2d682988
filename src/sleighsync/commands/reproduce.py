"""``sleighsync reproduce``: Figures 3-7, their data and the claims report, per equation set."""


from __future__ import annotations

import argparse

from .._io import check_out_dir
from ..defaults import PAPER_MODELS


def register(sub) -> None:
    """Add the ``reproduce`` subcommand (reproduce the paper's figures and claims) and its options
    to ``sub``, the subparsers of :func:`~sleighsync.cli.build_parser`; its ``func`` is
    :func:`run`."""
    p = sub.add_parser(
        "reproduce", help="reproduce the paper's Figures 3-7 and check its claims",
        description="Compute the data behind the paper's Figures 3-7 for one or all equation "
                    "sets, write the figures (PNG, PDF), the data (DIR/data: Parquet, netCDF) "
                    "and report.md / report.html with a verdict per claim computed from the "
                    "data. The report answers the paper's beta claim with the stability atlas "
                    "over (dphi, beta in [0.5, 3]) of each set, and adds a second atlas over "
                    "the platform mass M at Omega = 1 (figures atlas-beta*.png, atlas-M*.png; "
                    "data DIR/data/atlas-*.nc, read by sleighsync.stability.atlas.load_atlas). "
                    "Example: sleighsync reproduce --out results --model all",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--model", choices=(*PAPER_MODELS, "all"), default="all",
                   help="equation set (default: all three)")
    p.add_argument("--quick", action="store_true",
                   help="coarse smoke run: 15 degree grid, 4 initial conditions, 300 s runs")
    p.add_argument("--no-atlas", action="store_true",
                   help="skip the stability atlases (the larger part of the run; the beta "
                        "claim is then judged by the ensemble beta check alone)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--profile", action="store_true",
                   help="print a table of the stages with their wall and CPU time at the end "
                        "(CPU time includes the worker processes that have ended)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Reproduce the paper for ``--model`` into ``--out`` (figures, data,
    ``report.md``/``report.html``) and print the verdict table; returns 0. Refuses
    (``ValueError``) a non-empty ``--out`` that holds no earlier reproduction."""
    from ..paper.reproduce import FULL, QUICK, reproduce

    models = PAPER_MODELS if args.model == "all" else (args.model,)
    check_out_dir(args.out, "--out")
    config = QUICK if args.quick else FULL
    if args.no_atlas:
        from dataclasses import replace

        config = replace(config, atlas_beta=None, atlas_mass=None)
    res = reproduce(args.out, models, config=config, quiet=args.quiet)
    if not args.quiet:
        width = max(len(k) for k in res["verdicts"])
        print(f"{'claim':<{width}}  " + "  ".join(f"{m:<18}" for m in models))
        for key, row in res["verdicts"].items():
            print(f"{key:<{width}}  " + "  ".join(f"{row[m]:<18}" for m in models))
        print(f"report: {args.out}/report.md, {args.out}/report.html "
              f"({res['wall_time']:.1f} s)")
    if args.profile:
        print(res["stages"].table())
    return 0
