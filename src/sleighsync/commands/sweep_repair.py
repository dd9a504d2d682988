"""``sleighsync sweep-repair``: rebuild a sweep store's manifest from its spec and chunks."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    """Add the ``sweep-repair`` subcommand (rebuild a sweep store's manifest) and its options to
    ``sub``, the subparsers of :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "sweep-repair", help="rebuild a sweep store's manifest from its spec and chunks",
        description="Rebuild DIR/manifest.json (missing, truncated, emptied, edited, or of the "
                    "older format) from the spec and the chunk files that verify against it. "
                    "The spec is SPEC.toml if given, else the manifest's when it is intact and "
                    "its chunks agree, else the one the chunk files carry (every chunk stores "
                    "its sweep's spec). Chunk files that fail verification (damaged, another "
                    "chunk's or another sweep's) and chunk files no task range explains are set "
                    "aside under hidden .damaged- / .unexplained- names in DIR/results (nothing "
                    "is deleted, files of other names stay); temporary files of dead writers "
                    "are removed. Afterwards `sleighsync sweep --resume --out DIR` computes the "
                    "missing chunks. Only a sweep store is repaired (its marker "
                    ".sleighsync-store, or a sleighsync manifest): any other folder is refused "
                    "and left as it is. Refused while a sweep writes to DIR. Example: "
                    "sleighsync sweep-repair fig5",
    )
    p.add_argument("dir", metavar="DIR", help="result store directory")
    p.add_argument("spec", nargs="?", metavar="SPEC.toml",
                   help="the sweep's spec (needed only when neither the manifest nor the chunks "
                        "give one, or to choose among chunks of several sweeps)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Rebuild the manifest of the store ``args.dir`` from its spec and chunks
    (:func:`~sleighsync.sweep.repair.repair_store`) and print what was done; returns 0."""
    from ..sweep import SweepSpec
    from ..sweep.repair import repair_store

    spec = SweepSpec.load(args.spec) if args.spec is not None else None
    report = repair_store(args.dir, spec)
    for line in report.lines():
        print(line)
    return 0
