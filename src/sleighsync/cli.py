"""Command line: ``sleighsync SUBCOMMAND ...``. Thin: parse, call the API, print.

Subcommands live in :mod:`sleighsync.commands`, one module each, every module exposing
``register(subparsers)``; they are discovered here, so adding a command touches no other file.
Any ``ValueError`` from the API (and a ``TypeError``, ``OverflowError``, ``RecursionError`` or
``MemoryError`` that an input provoked) becomes one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import re
import sys
import warnings

from . import __version__, commands


class UsageError(Exception):
    """Bad command-line usage (reported in one line, exit 2)."""


class Parser(argparse.ArgumentParser):
    """The ``argparse`` parser of ``sleighsync`` and of each subcommand.

    Two changes to ``argparse.ArgumentParser``: a usage error raises :class:`UsageError` (one
    line, exit 2, no usage dump) instead of exiting, and a value that starts with ``-`` followed
    by a digit, ``.`` and a digit, ``(``, ``pi`` or ``tau`` (``-pi/2``, ``-3*pi/2``, ``-.5``) is
    read as a value, not as an option.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # "-pi/2", "-3*pi/2", "-0.5" are values, not options (argparse knows only "-0.5")
        self._negative_number_matcher = re.compile(r"^-(\d|\.\d|\(|pi\b|tau\b)",
                                                   re.IGNORECASE)

    def error(self, message: str):  # one line, exit 2, no usage dump
        """Raise :class:`UsageError` with ``message`` prefixed by the program name (instead of
        printing the usage and exiting)."""
        raise UsageError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    """The ``sleighsync`` parser with every subcommand of :mod:`sleighsync.commands` registered.

    Each public module of the commands package is imported and its ``register(subparsers)``
    called, in alphabetical order of the module names; a subcommand is required.
    """
    parser = Parser(
        prog="sleighsync",
        description="Dynamics and synchronization of Chaplygin sleighs on a spring-mounted "
                    "platform (the paper's equation sets, fast ensembles, sweeps, analysis).",
    )
    parser.add_argument("--version", action="version", version=f"sleighsync {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{commands.__name__}.{info.name}")
        mod.register(sub)
    return parser


# API arguments that the commands expose as options of the same name; the API's messages name
# them as `t_end` and the like, the user typed --t-end. (Parameters are not here: they are
# given as --param NAME=VALUE and the messages name them as NAME, which is what was typed.)
_RUN_OPTIONS = ("t_end", "rtol", "atol", "method", "average_periods", "sample_interval",
                "max_steps", "max_tasks", "n_theta", "step", "verified_only",
                "t_transient", "lyapunov_t_end", "vary", "t_max", "steady_tol")


def option_names(message: str, args: argparse.Namespace | None) -> str:
    """``message`` with `` `t_end` `` and the like replaced by the options of this command."""
    if args is None:
        return message
    for dest in _RUN_OPTIONS:
        if dest in vars(args):
            message = message.replace(f"`{dest}`", "--" + dest.replace("_", "-"))
    return message


def _one_line(message: str) -> str:
    return " ".join(message.split()) if "\n" in message else message


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line on stderr, like the errors (no source file, no code line)."""
    from .errors import SleighsyncWarning

    kind = "" if issubclass(category, SleighsyncWarning) else f"{category.__name__}: "
    print(f"sleighsync: warning: {kind}{_one_line(str(message))}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run ``sleighsync`` with the arguments ``argv`` (default: ``sys.argv[1:]``).

    Warnings are printed as one line on stderr while it runs. A usage error, or a ``ValueError``,
    ``TypeError``, ``OverflowError``, ``RecursionError``, ``MemoryError`` or ``OSError`` from the
    command (a file that cannot be read or written; a stdout pipe whose reader has gone is one
    too), is printed as one line on stderr and gives exit code 2; Ctrl-C gives 130.

    Returns
    -------
    int
        The exit code: the command's own (0 on success, 1 where the command says its result
        failed), or one of the codes above.
    """
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = None
    try:
        args = parser.parse_args(argv)
        rc = args.func(args)
    except (UsageError, ValueError, TypeError, OverflowError) as exc:
        # TypeError / OverflowError: an input of the wrong type or size that reached a check
        # written for ValueError only; still the user's input, still one line
        msg = _one_line(option_names(str(exc), args))
        if isinstance(exc, UsageError) and msg.startswith("sleighsync"):
            prog, _, rest = msg.partition(": ")  # "sleighsync simulate: ..." from the parser
            print(f"{prog}: error: {rest}", file=sys.stderr)
        else:
            print(f"sleighsync: error: {msg}", file=sys.stderr)
        return 2
    except RecursionError:
        print("sleighsync: error: an input is nested too deeply to read (RecursionError)",
              file=sys.stderr)
        return 2
    except MemoryError:
        print("sleighsync: error: out of memory (MemoryError): an input asks for more than "
              "this machine has; see the size limits in `sleighsync COMMAND --help`",
              file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `sleighsync orbit --json | head`: the reader left
        try:
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - silence the flush at exit
        except OSError:
            pass
        return 0
    except OSError as exc:  # a file could not be read or written (after BrokenPipeError, one)
        where = f" {exc.filename!r}" if getattr(exc, "filename", None) else ""
        print(f"sleighsync: error: cannot access{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sleighsync: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
