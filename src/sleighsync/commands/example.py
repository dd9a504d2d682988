"""``sleighsync example [NAME]``: print a shipped sweep spec, or list them."""

from __future__ import annotations

import argparse
import sys

from .. import examples


def register(sub) -> None:
    """Add the ``example`` subcommand (print a shipped sweep spec) and its options to ``sub``, the
    subparsers of :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "example", help="print an example sweep spec (TOML) that ships with sleighsync",
        description="Print the example sweep spec NAME to stdout, to edit or to run as it is; "
                    "without NAME, list the examples with a one-line description each. "
                    "Example: sleighsync example fig5 > fig5.toml && "
                    "sleighsync sweep fig5.toml --out fig5",
    )
    p.add_argument("name", nargs="?", metavar="NAME",
                   help=f"one of: {', '.join(examples.names())}")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the example spec ``args.name`` to stdout, or list the examples when no name is given;
    returns 0 (``ValueError`` for an unknown name)."""
    if args.name is None:
        width = max(len(n) for n in examples.names())
        for name in examples.names():
            print(f"{name:{width}s}  {examples.description(name)}")
        return 0
    sys.stdout.write(examples.text(args.name))  # ValueError for an unknown name: one line, exit 2
    return 0
