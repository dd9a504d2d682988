"""``sleighsync derive``: the symbolic equations of motion (sympy), and their check."""

from __future__ import annotations

import argparse

from ..progress import Progress
from ._common import positive_int, sleigh_count, write_atomic


def register(sub) -> None:
    """Add the ``derive`` subcommand (symbolic equations of motion) and its options to ``sub``, the
    subparsers of :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "derive", help="derive the equations of motion symbolically and check the compiled model",
        description="Derive the reduced equations of motion of N sleighs on the platform with "
                    "sympy.physics.mechanics (Lagrange's method with nonholonomic multipliers) "
                    "and print them; --check compares them with the compiled right-hand side "
                    "at random states and parameters. Needs the extra: pip install "
                    "sleighsync[derive]. Example: sleighsync derive --n-sleighs 3 --check",
    )
    p.add_argument("--n-sleighs", type=sleigh_count, default=2, metavar="N",
                   help="number of sleighs (default 2, at most 256; the derivation's time "
                        "grows about as N^2: 6 s for 16, 90 s for 64)")
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument("--latex", action="store_true", help="print the equations as LaTeX")
    fmt.add_argument("--python", action="store_true",
                     help="print the equations as a plain Python function rhs(t, state, params)")
    fmt.add_argument("--table", action="store_true",
                     help="print the derived-versus-printed table of equations (2)-(25) "
                          "(Markdown; independent of --n-sleighs)")
    p.add_argument("--update", metavar="FILE.md",
                   help="with --table: write the table between the derived-vs-printed markers "
                        "of FILE.md instead of printing it")
    p.add_argument("--check", action="store_true",
                   help="evaluate the derived and the compiled right-hand sides at random "
                        "states and parameter sets; the last line is the largest absolute "
                        "difference; exit 1 if it exceeds --tolerance")
    p.add_argument("--samples", type=positive_int, default=200,
                   help="random states for --check (default 200)")
    p.add_argument("--seed", type=int, default=0, help="random seed for --check (default 0)")
    p.add_argument("--tolerance", type=float, default=1e-10,
                   help="largest allowed absolute difference for --check (default 1e-10)")
    p.add_argument("--quiet", action="store_true", help="no progress messages on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Derive the equations of motion and print them (text, ``--latex``, ``--python`` or
    ``--table``), or write the table into ``--update``; with ``--check`` compare them with the
    compiled model. Returns 1 if the check exceeds ``--tolerance``, else 0; ``ValueError`` if
    sympy is missing or an option is bad."""
    try:
        from .. import symbolic as derive
        derive.require_sympy()
    except ImportError:
        raise ValueError("sympy is not installed; install it with: pip install "
                         "sleighsync[derive]") from None
    if args.update and not args.table:
        raise ValueError("--update needs --table")
    if args.update and not args.update.endswith(".md"):
        raise ValueError(f"--update must name a .md file, got {args.update!r}")
    if not args.tolerance >= 0:
        raise ValueError(f"--tolerance must be >= 0, got {args.tolerance:g}")
    if args.seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {args.seed}")
    if args.update:  # checked before the (slow) derivation
        try:
            with open(args.update, encoding="utf-8") as fh:
                text = fh.read()
        except OSError as exc:
            raise ValueError(f"--update: cannot read {args.update!r}: {exc.strerror}") from None
        try:
            derive.replace_block(text, "")  # the markers must be there
        except ValueError as exc:
            raise ValueError(f"--update {args.update!r}: {exc}") from None
    n = args.n_sleighs
    prog = Progress("checked", unit="random states", quiet=args.quiet, interval=5.0)
    step, close = prog.note, prog.close

    def tick(k: int) -> None:
        prog.update(k, total=args.samples)

    try:
        if args.table:
            step("deriving the equations and comparing them with the printed ones ...")
            block = derive.table()
            if args.update:
                new = derive.replace_block(text, block)

                def write(path: str) -> None:
                    with open(path, "w", encoding="utf-8") as fh:
                        fh.write(new)

                write_atomic(args.update, write)
                print(f"table written to {args.update}")
            else:
                print(block, end="")
        else:
            step(f"deriving the equations of motion for {n} sleigh(s) ...")
            if args.latex:
                print(derive.to_latex(n))
            elif args.python:
                print(derive.to_python(n), end="")
            elif not args.check:
                print(derive.to_text(n))
        if args.check:
            step(f"checking against the compiled model at {args.samples} random states ...")
            worst = derive.check(n, samples=args.samples, seed=args.seed, progress=tick)
            close()
            ok = worst <= args.tolerance
            print(f"check: {n} sleigh(s), {args.samples} random states and parameter sets, "
                  f"tolerance {args.tolerance:g}: {'passed' if ok else 'FAILED'}")
            print(f"max abs difference derived vs compiled: {worst:.3e}")
            return 0 if ok else 1
    finally:
        close()
    return 0
