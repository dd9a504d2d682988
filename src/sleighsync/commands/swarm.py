"""``sleighsync swarm``: the swarm study (N sleighs on one platform) into a folder."""

from __future__ import annotations

import argparse

from .._io import check_out_dir
from ..swarm.patterns import PHASE_PATTERNS, SCALINGS
from ..swarm.study import FULL, QUICK


def _ints(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers separated by commas, got "
                                         f"{text!r}") from None


def _names(text: str) -> tuple[str, ...]:
    return tuple(t.strip() for t in text.split(",") if t.strip())


def register(sub) -> None:
    """Add the ``swarm`` subcommand (the swarm study) to ``sub``, the subparsers of
    :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "swarm", help="the swarm study: N sleighs on one platform, how they move together",
        description="Run N = 2 ... 32 sleighs on one platform with named phase patterns "
                    f"({', '.join(PHASE_PATTERNS)}) on a platform of the paper's M and K "
                    "('fixed') or one that grows with N ('per-sleigh': M and K times N/2, so "
                    "the sleigh-to-platform mass ratio and beta keep their meaning), each from "
                    "random initial headings until steady, and write DIR/swarm.parquet (one "
                    "row per run: inputs, summary, R1, R2, clusters, formation), the figures "
                    "DIR/swarm-*.png, a clip of the largest swarm and DIR/report.md, whose "
                    "sentences are computed from the data. Every cell is a resumable sweep "
                    "store in DIR/runs/: run the same command again to continue. The default "
                    f"study has {len(FULL.cells()) * FULL.starts:,} runs; --quick "
                    f"{len(QUICK.cells()) * QUICK.starts} (a first look). Example: sleighsync "
                    "swarm --out swarm --quick",
    )
    p.add_argument("--out", required=True, metavar="DIR",
                   help="the study's folder (new, empty, or an earlier study's to resume)")
    p.add_argument("--quick", action="store_true",
                   help="N = 2, 3, 4, 6; equal, alternating and splay phases; the fixed "
                        "platform; 4 starts each, at most 2000 s")
    p.add_argument("--n", type=_ints, metavar="N,N,...", help="the numbers of sleighs")
    p.add_argument("--patterns", type=_names, metavar="P,P,...",
                   help="the phase patterns (groups:K, random[:SEED] included)")
    p.add_argument("--scales", type=_names, metavar="S,S", help=f"of {', '.join(SCALINGS)}")
    p.add_argument("--starts", type=int, metavar="K", help="random initial-heading sets per cell")
    p.add_argument("--t-max", type=float, metavar="S", help="the longest run [s]")
    p.add_argument("--workers", type=int, metavar="N", help="threads (default: every core)")
    p.add_argument("--no-clip", action="store_true", help="no clip of the largest swarm")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run (or resume) the study into ``--out``, write its files and print the findings;
    returns 0."""
    import time
    from dataclasses import replace

    from ..swarm import report
    from ..swarm.study import run_study

    check_out_dir(args.out, "--out")
    config = QUICK if args.quick else FULL
    changes = {k: v for k, v in (("ns", args.n), ("patterns", args.patterns),
                                 ("scales", args.scales), ("starts", args.starts),
                                 ("t_max", args.t_max)) if v is not None}
    if changes:
        config = replace(config, name=f"{config.name}, changed", **changes)
    t0 = time.perf_counter()
    df = run_study(args.out, config, workers=args.workers, progress=not args.quiet)
    report.write_dataset(df, args.out)
    images = report.write_figures(df, args.out)
    clip = None if args.no_clip else report.write_clip(df, args.out)
    path = report.write_report(df, args.out, images, clip, wall=time.perf_counter() - t0)
    if not args.quiet:
        from ..swarm.analysis import findings

        for line in findings(df):
            print(f"- {line}")
        print(f"report: {path}")
    return 0
