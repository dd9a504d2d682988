"""Options shared by every command that builds a system (simulate, animate, orbit, ...)."""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from typing import Any

from .._io import write_atomic  # noqa: F401 - re-exported for the commands
from ..defaults import DEFAULT_ATOL, DEFAULT_AVERAGE_PERIODS, DEFAULT_METHOD, DEFAULT_RTOL
from ..engine.tableaux import METHODS
from ..expressions import parse_number, short_repr
from ..limits import MAX_SLEIGHS, check_n_sleighs
from ..params import (
    ALL_PARAMS,
    MODELS,
    SLEIGH_PARAMS,
    System,
    _pattern,
    build_system,
    symmetric_start,
)

CLI_PARAMS = tuple(ALL_PARAMS)  # every declared parameter; `sleighsync params` describes them


def number(text: str) -> float:
    """argparse type: a number or a ``pi`` expression."""
    try:
        v = parse_number(text)
    except ValueError as exc:  # NumberError: "not a number: ... (why)"
        raise argparse.ArgumentTypeError(str(exc)) from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {short_repr(text)}")
    return v


def require_positive(args: argparse.Namespace, *names: str) -> None:
    """One line for the first option among ``names`` (attribute names of ``args``) whose value
    is given and not > 0: ``--t-end must be > 0, got -1``."""
    for name in names:
        v = getattr(args, name)
        if v is not None and not v > 0:
            raise ValueError(f"--{name.replace('_', '-')} must be > 0, got {v:g}")


def check_outputs(args: argparse.Namespace, output: tuple[str, ...],
                  plot: tuple[str, ...] = (".png", ".pdf", ".svg")) -> None:
    """``--output`` and ``--plot`` (when given) name files of the allowed kinds in folders that
    exist and can be written: one line for the first that does not."""
    from .._io import check_writable

    for opt, path, kinds in (("--output", args.output, output), ("--plot", args.plot, plot)):
        if path is not None and not path.strip():
            raise ValueError(f"{opt} must name a file, got an empty path")
        if path and not path.endswith(kinds):
            names = ", ".join(kinds[:-1]) + f" or {kinds[-1]}" if len(kinds) > 1 else kinds[0]
            raise ValueError(f"{opt} must name a {names} file, got {path!r}")
    for opt, path in (("--output", args.output), ("--plot", args.plot)):
        if path:
            check_writable(path, opt)


def count(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {short_repr(text)}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {short_repr(text)}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def sleigh_count(text: str) -> int:
    """argparse type: a number of sleighs in [1, :data:`~sleighsync.limits.MAX_SLEIGHS`]."""
    try:
        v = int(text)
    except ValueError:  # (also a number of more than 4,300 digits)
        raise argparse.ArgumentTypeError(f"not an integer: {short_repr(text)}") from None
    try:
        return check_n_sleighs(v, "--n-sleighs")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).replace("`--n-sleighs` ", "")) from None


class PerSleighValues(argparse.Action):
    """``nargs="+"`` of numbers, one per sleigh: more than
    :data:`~sleighsync.limits.MAX_SLEIGHS` values are refused before any is parsed."""

    def __call__(self, parser, namespace, values, option_string=None):
        if len(values) == 1 and _pattern(values[0]) is not None:  # a named pattern: random:3
            setattr(namespace, self.dest, values[0])
            return
        if len(values) > MAX_SLEIGHS:
            parser.error(f"argument {option_string}: takes one value per sleigh, at most "
                         f"{MAX_SLEIGHS} (sleighsync.limits.MAX_SLEIGHS); got {len(values):,}")
        try:
            setattr(namespace, self.dest, [number(v) for v in values])
        except argparse.ArgumentTypeError as exc:
            parser.error(f"argument {option_string}: {exc}")


def add_system_options(p: argparse.ArgumentParser, *, t_end: float = 1000.0,
                       omit: tuple[str, ...] = ()) -> None:
    """The system and integration options; ``omit`` leaves out those a command does not use
    (so that giving one is an error, not silently ignored), e.g. ``("rtol", "dphi")``."""
    g = p.add_argument_group("system")
    r = p.add_argument_group("integration")
    options = [
        (g, "--n-sleighs", dict(type=sleigh_count, default=None, metavar="N",
                                help="number of sleighs (default 2, or the length of --theta0; "
                                     f"1 with --model fixed; at most {MAX_SLEIGHS})")),
        (g, "--theta0", dict(action=PerSleighValues, nargs="+", metavar="TH",
                             help="initial headings [rad], one per sleigh (pi expressions "
                                  "allowed, |TH| <= 1e6), or a pattern: equal, random[:SEED]; "
                                  "default 0.5 + 2 (i - 1) wrapped to [0, 2 pi), "
                                  "(0.5, 2.5) for two sleighs: generic, never a symmetric "
                                  "invariant set")),
        (g, "--dphi", dict(type=number, default=None,
                           help="torque phase difference [rad]: phi = (0, dphi, 2 dphi, ...); "
                                "default 0")),
        (g, "--phases", dict(default=None, metavar="PATTERN",
                             help="the torque phases by name instead of --dphi: equal, splay "
                                  "(2 pi i / N), alternating (0, pi, 0, ...), groups:K, "
                                  "random[:SEED], or a comma list (docs/swarm.md)")),
        (g, "--param", dict(action="append", default=[], metavar="NAME=VALUE",
                            help=f"set a parameter (repeatable). NAME one of: "
                                 f"{' '.join(CLI_PARAMS)}. A comma list gives one value per "
                                 "sleigh, e.g. --param B=1,0.8. Defaults are the paper's "
                                 "(physical constants 1, phases and initial values 0); "
                                 "Omega = beta sqrt(K/M) follows K and M unless Omega is "
                                 "given; `sleighsync params` lists units and bounds.")),
        (g, "--model", dict(choices=MODELS, default="consistent",
                            help="equation set (default: consistent; fixed = each sleigh on "
                                 "immovable ground, eqs. (2)-(3))")),
        (r, "--t-end", dict(type=number, default=t_end,
                            help=f"duration [s] (default {t_end:g})")),
        (r, "--rtol", dict(type=number, default=DEFAULT_RTOL,
                           help=f"relative tolerance (default {DEFAULT_RTOL:g})")),
        (r, "--atol", dict(type=number, default=DEFAULT_ATOL,
                           help=f"absolute tolerance (default {DEFAULT_ATOL:g})")),
        (r, "--method", dict(choices=METHODS, default=DEFAULT_METHOD,
                             help=f"Runge-Kutta pair (default {DEFAULT_METHOD})")),
        (r, "--average-periods", dict(type=positive_int, default=None,
                                      help="average over the last this-many whole forcing "
                                           f"periods (default {DEFAULT_AVERAGE_PERIODS}, or as "
                                           "many as fit in the second half of a shorter run)")),
    ]
    for group, flag, kw in options:
        if flag[2:] not in omit and flag[2:].replace("-", "_") not in omit:
            group.add_argument(flag, **kw)


def system_from_args(args: argparse.Namespace) -> System:
    params: dict[str, Any] = {}
    one: dict[tuple[str, int], str] = {}  # B_2=0.8 (or B[2]=0.8): one sleigh's value
    for item in args.param:
        if "=" not in item:
            raise ValueError(f"--param expects NAME=VALUE, got {item!r}")
        name, value = item.split("=", 1)
        name = name.strip()
        m = re.fullmatch(r"(\w+?)(?:_(\d+)|\[(\d+)\])", name)
        if name not in CLI_PARAMS and m and m.group(1) in SLEIGH_PARAMS:
            key = (m.group(1), int(m.group(2) or m.group(3)))
            if key in one:
                raise ValueError(f"--param: `{key[0]}_{key[1]}` given twice")
            one[key] = value.strip()
            continue
        if name not in CLI_PARAMS:
            raise ValueError(f"--param: unknown parameter `{name}`; allowed: "
                             f"{', '.join(CLI_PARAMS)}")
        if name in params:
            raise ValueError(f"--param: `{name}` given twice")
        if name in SLEIGH_PARAMS and "," in value:
            k = value.count(",") + 1
            if k > MAX_SLEIGHS:  # (counted, not split: nothing of that size is built)
                raise ValueError(f"--param {name}: one value or one per sleigh, at most "
                                 f"{MAX_SLEIGHS} (sleighsync.limits.MAX_SLEIGHS); got {k:,}")
            params[name] = [v.strip() for v in value.split(",")]
        else:
            params[name] = value.strip()
    n = args.n_sleighs
    theta0 = getattr(args, "theta0", None)
    if isinstance(theta0, str):  # a pattern: one value per sleigh, however many there are
        if "theta0" in params:
            raise ValueError("give either --theta0 or --param theta0=..., not both")
        params["theta0"] = theta0
    elif theta0 is not None:
        if "theta0" in params:
            raise ValueError("give either --theta0 or --param theta0=..., not both")
        if n is not None and len(theta0) != n:
            raise ValueError(f"--theta0 takes one value per sleigh ({n}), got {len(theta0)}")
        params["theta0"] = list(theta0)
        n = len(theta0)
    if args.model == "fixed" and n is None:
        lens = [len(v) for v in params.values() if isinstance(v, list)]
        n = lens[0] if lens else 1
    if n is None:
        lens = [len(v) for v in params.values() if isinstance(v, list)]
        n = lens[0] if lens else 2
    for (name, i), value in sorted(one.items()):
        if not 1 <= i <= n:
            raise ValueError(f"--param {name}_{i}: the system has {n} sleighs (indices 1..{n})")
        base = params.get(name, SLEIGH_PARAMS[name].default)
        per = list(base) if isinstance(base, list) else [base] * n
        if len(per) != n:
            raise ValueError(f"--param {name}: one value or one per sleigh ({n}), got {len(per)}")
        per[i - 1] = value
        params[name] = per
    dphi = getattr(args, "dphi", None)
    phases = getattr(args, "phases", None)
    if sum(x is not None for x in (dphi, phases, params.get("phi"))) > 1:
        raise ValueError("give one of --dphi, --phases and --param phi=..., not two")
    if dphi is None and phases is None and "phi" not in params:
        dphi = 0.0
    system = build_system(n_sleighs=n, model=args.model, dphi=dphi, phases=phases, **params)
    for line in system_notes(system, params):
        print(f"sleighsync: note: {line}", file=sys.stderr)
    return system


def system_notes(system: System, given: dict[str, Any]) -> list[str]:
    """What a user may not expect of the system built from options ``given`` (one line each):
    a forcing frequency that moved with K or M, a start on a degenerate invariant set."""
    out = []
    if system.model != "fixed" and ("K" in given or "M" in given) and "Omega" not in given:
        out.append(f"Omega = beta sqrt(K/M) = {system.Omega:.6g} rad/s moved with K and M "
                   f"(beta = {system.forcing.beta:g} held; the platform's natural frequency "
                   f"sqrt(2K/M) is {system.natural_frequency:.6g} rad/s); give --param "
                   "Omega=... to hold the forcing frequency instead")
    why = symmetric_start(system)
    if why:
        out.append(f"the run starts on an invariant set: {why}; give other --theta0 to see the "
                   "generic motion")
    return out


def dump_json(obj: Any) -> str:
    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        if hasattr(v, "item"):
            return clean(v.item())
        return v

    return json.dumps(clean(obj))
