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

import os
from typing import Any

MAX_TASKS = 10_000_000
"""Default largest number of tasks of one command (about a day of 1000-s trajectories on two
cores at the measured ~550 per second); raise it with ``--max-tasks``."""

MAX_CHUNKS = 100_000
"""Largest number of chunk files of one sweep store (a larger ``run.chunk_size`` gives fewer)."""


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


def check_memory(nbytes: float, what: str, advice: str) -> None:
    """Refuse an estimate above half of this machine's memory (no check where it is unknown)."""
    total = physical_memory()
    if total is not None and nbytes > total / 2:
        raise ValueError(f"{what} would need about {fmt_bytes(nbytes)} of memory, more than "
                         f"half of this machine's {fmt_bytes(total)}; {advice}")
