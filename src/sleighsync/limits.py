"""Size limits, checked before anything is allocated: how many tasks a command may run and how
much memory it may ask for.

A sweep spec, ``basins`` and ``continue`` count their tasks (trajectories, grid points, orbits)
and estimate their memory from the counts alone, then refuse with one line that says how many
and how to go on: above :data:`MAX_TASKS` tasks (raise it with ``--max-tasks`` / ``max_tasks=``),
or above half of this machine's memory (make the grid or the chunk smaller). A typo such as
``num = 1000000000`` or ``--n-theta 100000`` is then refused at once instead of allocating
gigabytes or running for weeks.
"""

from __future__ import annotations

import math
import numbers
import os
from typing import Any

MAX_TASKS = 10_000_000
"""Default largest number of tasks of one command (about a day of 1000-s trajectories on two
cores at the measured ~550 per second); raise it with ``--max-tasks``."""

MAX_CHUNKS = 100_000
"""Largest number of chunk files of one sweep store (a larger ``run.chunk_size`` gives fewer)."""

MAX_SLEIGHS = 256
"""Largest number of sleighs of one system. The engine's cost per step grows linearly in N, but
the checks of a start (which sleighs are identical) and the orbit solvers' Jacobians grow as N²
and N³; 256 keeps each of them under a second."""

MAX_LIST = 100_000
"""Longest list a user may give where one value per item is expected (a per-sleigh parameter, a
list of Δφ values, the points of a grid axis) before anything is built from it."""

WORKERS_PER_CORE = 4
"""At most this many worker processes per core (``--workers``, ``--dask-local``): more only
multiply memory and start-up time, and a typo such as ``--workers 100000`` would fork until
the machine runs out of memory."""


def physical_memory() -> int | None:
    """This machine's memory [bytes], or None where the system does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def fmt_bytes(n: float) -> str:
    """``n`` bytes for a message, in binary units: ``"512 bytes"``, ``"1.5 KiB"``, ... up to PiB."""
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError("unreachable")


def check_max_tasks(max_tasks: Any) -> int:
    """``max_tasks`` as an int >= 1, or ``ValueError`` naming it."""
    if isinstance(max_tasks, bool) or not isinstance(max_tasks, int) or max_tasks < 1:
        raise ValueError(f"`max_tasks` must be an integer >= 1, got {max_tasks!r}")
    return max_tasks


def check_tasks(n: int, what: str, max_tasks: int = MAX_TASKS, advice: str = "",
                unit: str = "tasks") -> None:
    """Refuse ``n`` tasks above ``max_tasks``: one line with the count and how to go on."""
    max_tasks = check_max_tasks(max_tasks)
    if n > max_tasks:
        how = f"{advice}, or " if advice else ""
        raise ValueError(f"{what}: {n:,} {unit}, more than the limit of {max_tasks:,}; "
                         f"{how}give `max_tasks` {n} to run them anyway")


def cores() -> int:
    """The cores this process may run on (its CPU affinity where the system tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def max_workers() -> int:
    """The largest number of worker processes a command may start: :data:`WORKERS_PER_CORE` per
    core."""
    return WORKERS_PER_CORE * cores()


def check_count(value: Any, name: str, limit: int, *, low: int = 1, what: str = "") -> int:
    """``value`` as an int in ``[low, limit]``, else ``ValueError`` naming ``name`` and the range.

    ``what`` says where ``limit`` comes from, for the message (e.g. ``"4 per core"``). Checked
    before anything of that size is allocated, so ``10**30`` costs nothing.
    """
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        value = int(value)  # NumPy integers too
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or (isinstance(value, float) and not value.is_integer()):
        raise ValueError(f"`{name}` must be an integer in [{low}, {limit:,}], got {value!r}")
    if not low <= value <= limit:
        why = f" ({what})" if what else ""
        if isinstance(value, int) and abs(value) >= 10**15:  # no float for 10**4000
            shown = f"about 1e{int(abs(value).bit_length() * math.log10(2))}"
        else:
            shown = f"{value:.3g}" if abs(value) >= 1e15 else f"{int(value):,}"
        raise ValueError(f"`{name}` must be an integer in [{low}, {limit:,}]{why}, got {shown}")
    return int(value)


def check_n_sleighs(n: Any, name: str = "n_sleighs") -> int:
    """The number of sleighs as an int in [1, :data:`MAX_SLEIGHS`]."""
    return check_count(n, name, MAX_SLEIGHS, what="sleighsync.limits.MAX_SLEIGHS")


def check_workers(n: Any, name: str = "workers") -> int:
    """A number of worker processes in [1, :func:`max_workers`]."""
    return check_count(n, name, max_workers(),
                       what=f"{WORKERS_PER_CORE} per core of this machine's {cores()}")


def check_memory(nbytes: float, what: str, advice: str) -> None:
    """Refuse an estimate above half of this machine's memory (no check where it is unknown)."""
    total = physical_memory()
    if total is not None and nbytes > total / 2:
        raise ValueError(f"{what} would need about {fmt_bytes(nbytes)} of memory, more than "
                         f"half of this machine's {fmt_bytes(total)}; {advice}")


MIN_RTOL = 1e-15
"""Smallest relative tolerance an integration may be given: about 4.5 times the machine
epsilon of double precision (2.2e-16). Below it no step can meet the tolerance, and a solver
would shrink its step until it underflows instead of saying so."""


MIN_ATOL = 1e-100
"""Smallest absolute tolerance: the step-size control squares (error / atol), which overflows
double precision (1.8e308) for errors of order 1 once atol is below about 1e-154 (``atol =
1e-300`` stopped every run at t = 0 as a "non-finite state"); 1e-100 leaves room for errors up
to 1e54. Any atol that small already leaves the relative tolerance in charge."""


def check_tolerances(rtol: Any, atol: Any, names: tuple[str, str] = ("rtol", "atol")) -> None:
    """``rtol`` in [:data:`MIN_RTOL`, 1) and ``atol`` a finite number >= :data:`MIN_ATOL`, else
    ``ValueError`` naming the one (``names``: how the caller spells them, e.g.
    ``("--shoot-rtol", "--shoot-atol")``) and what double precision allows."""
    shown = [n if n.startswith("-") else f"`{n}`" for n in names]  # an option or an argument
    for name, v in zip(shown, (rtol, atol), strict=True):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v <= 0:
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    if not MIN_RTOL <= rtol < 1:
        raise ValueError(f"{shown[0]} must be in [{MIN_RTOL:g}, 1): below {MIN_RTOL:g} double "
                         f"precision (machine epsilon 2.2e-16) cannot reach it; got {rtol:g}")
    if atol < MIN_ATOL:
        raise ValueError(f"{shown[1]} must be a finite number >= {MIN_ATOL:g}: below it the "
                         f"error norm overflows double precision; got {atol:g}")
