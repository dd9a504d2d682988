"""``sleighsync warm``: compile and cache the engine's kernels once, so that the first run after
installing (or after an engine update) does not wait for the compiler."""

from __future__ import annotations

import argparse
import sys
import time

STAGES = (
    ("one run (the one-lane runner, samples and the steady-state certificate)", "single"),
    ("a batch (the four-lane runner)", "batch"),
    ("runs until steady (one and four lanes)", "steady"),
    ("a periodic orbit and its multipliers (the variational field)", "orbit"),
)
"""What :func:`warm` compiles, in order: a label and the name of the step."""


def _single() -> None:
    from ..params import build_system
    from ..simulate import simulate

    simulate(build_system(), t_end=20.0, sample_interval=0.5)


def _batch() -> None:
    import math

    from ..engine.ensemble import run_ensemble
    from ..params import build_system

    run_ensemble([build_system(dphi=k * math.pi / 2) for k in range(4)], 20.0)


def _steady() -> None:
    from ..engine.ensemble import run_ensemble
    from ..params import build_system

    run_ensemble([build_system()], steady=True, t_max=60.0, errors="ignore")
    run_ensemble([build_system(dphi=0.1 * k) for k in range(4)], steady=True, t_max=60.0,
                 errors="ignore")


def _orbit() -> None:
    from ..params import build_system
    from ..stability.floquet import find_orbit

    find_orbit(build_system(), guess_time=30.0)


STEPS = {"single": _single, "batch": _batch, "steady": _steady, "orbit": _orbit}


def warm(say=None) -> list[tuple[str, float]]:
    """Run every step of :data:`STAGES` once (tiny runs, results thrown away), so that every
    kernel a command uses is compiled and in Numba's on-disk cache; returns ``[(label,
    seconds)]``. ``say(text)`` is told each stage as it starts."""
    import warnings

    from ..engine.ensemble import SAY_COMPILING

    out = []
    SAY_COMPILING.off = True  # warm says what it compiles, stage by stage
    try:
        for label, name in STAGES:
            if say:
                say(label)
            t0 = time.perf_counter()
            with warnings.catch_warnings():  # the tiny runs do not settle, and need not
                warnings.simplefilter("ignore")
                STEPS[name]()
            out.append((label, time.perf_counter() - t0))
    finally:
        SAY_COMPILING.off = False
    return out


def register(sub) -> None:
    """Add the ``warm`` subcommand (compile and cache the kernels) to ``sub``, the subparsers
    of :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "warm", help="compile and cache the engine's kernels now (make install runs it)",
        description="The engine's kernels are compiled by Numba the first time they run and "
                    "kept in its on-disk cache (the engine folder's __pycache__, or "
                    "NUMBA_CACHE_DIR). With an empty cache the first single run "
                    "waits for the compiler (tens of seconds), the first batch (of four or "
                    "more runs, or of a few on several threads) about as long, the first "
                    "orbit a few seconds. This command runs each once, tiny, so that none of "
                    "them waits later. "
                    "`make install` (and so `make test` and `make reproduce`) runs it; run "
                    "it yourself after `pip install` or after an update of the engine. It "
                    "prints each stage and its time, then the total. Example: sleighsync warm",
    )
    p.add_argument("--quiet", action="store_true", help="print nothing")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Compile and cache every kernel (:func:`warm`), printing the stages; returns 0."""
    from ..engine._jitcache import cache_dir

    def say(text: str) -> None:
        if not args.quiet:
            print(f"warm: {text} ...", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    times = warm(say)
    where = cache_dir()
    cached = where.is_dir() and any(where.glob("*.nbi"))
    if not cached:  # Numba falls back elsewhere (or nowhere) when it cannot write there
        print(f"sleighsync warm: warning: no kernel was written to {where} (not a writable "
              f"folder?); Numba cached them elsewhere or not at all, so the next run may "
              f"compile again", file=sys.stderr)
    if not args.quiet:
        for label, s in times:
            print(f"  {s:6.1f} s  {label}", file=sys.stderr)
        if cached:
            print(f"warm: {time.perf_counter() - t0:.1f} s; kernels cached in {where}",
                  file=sys.stderr)
    return 0
