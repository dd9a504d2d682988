"""``sleighsync params``: every parameter with its default, bounds, unit and meaning."""

from __future__ import annotations

import argparse
import math

from ..params import FORCING_PARAMS, PLATFORM_PARAMS, SLEIGH_PARAMS
from ._common import dump_json


def register(sub) -> None:
    """Add the ``params`` subcommand (list the model parameters) and its options to ``sub``, the
    subparsers of :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser("params", help="list the model parameters (defaults, bounds, units)",
                       description="List every parameter accepted by --param, from the one "
                                   "declaration that also validates it.")
    p.add_argument("--json", action="store_true", help="print a JSON list")
    p.set_defaults(func=run)


def _default(p):
    return p.rule if math.isnan(p.default) else p.default


def run(args: argparse.Namespace) -> int:
    """Print every parameter ``--param`` accepts, by group (per sleigh, platform, forcing), with its
    default, allowed values, description and unit (or a JSON list with ``--json``); returns 0."""
    groups = (("per sleigh (scalar, or a comma list with one value per sleigh)", SLEIGH_PARAMS),
              ("platform", PLATFORM_PARAMS), ("forcing", FORCING_PARAMS))
    if args.json:
        print(dump_json([{"name": p.name, "group": g.split()[0] + (" " + g.split()[1]
                          if g.startswith("per") else ""), "default": _default(p),
                          "allowed": p.allowed(), "unit": p.unit,
                          "description": p.description} for g, ps in groups
                         for p in ps.values()]))
        return 0
    for title, ps in groups:
        print(f"{title}:")
        for p in ps.values():
            default = p.rule if math.isnan(p.default) else f"{p.default:g}"
            unit = f" [{p.unit}]" if p.unit else ""
            print(f"  {p.name:7s} default {default:19s} {p.allowed():24s} {p.description}{unit}")
    return 0
