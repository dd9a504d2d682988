"""Progress of long work: the one implementation every command and ``progress=True`` use.

In a Jupyter notebook, a ``tqdm.auto`` bar (a widget where ipywidgets is installed, text
otherwise); a rich bar (count, rate, elapsed, ETA) on stderr when stderr is a terminal; plain
lines on stderr otherwise (at most one every ``interval`` seconds, and always the last one),
for logs and pipes; nothing when ``quiet``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any


def in_notebook() -> bool:
    """Whether this runs in a Jupyter kernel (IPython's ZMQ shell), where a terminal bar
    would not redraw."""
    ipython = sys.modules.get("IPython")
    if ipython is None:
        return False
    try:
        shell = ipython.get_ipython()
    except Exception:  # noqa: BLE001 - any failure means: not a notebook
        return False
    return shell is not None and type(shell).__name__ == "ZMQInteractiveShell"


def singular(unit: str) -> str:
    """``"trajectories"`` -> ``"trajectory"``, ``"runs"`` -> ``"run"`` (for "1.3 s per run")."""
    if unit.endswith("ies"):
        return unit[:-3] + "y"
    return unit[:-1] if unit.endswith("s") and not unit.endswith("ss") else unit


class Progress:
    """Counted work: ``advance(n)`` / ``update(done)``; ``note(text)`` for a message line.

    ``total`` may be given later (``start`` or ``update(total=...)``). Usable as a context
    manager; ``close()`` is idempotent. ``eta=False`` shows no time remaining: for counts of
    unequal pieces (the stages of a reproduction), where a rate would predict nothing.
    """

    def __init__(self, label: str, total: int | None = None, *, unit: str = "",
                 quiet: bool = False, interval: float = 2.0, stream: Any = None,
                 transient: bool = True, eta: bool = True) -> None:
        self.label, self.unit, self.quiet, self.eta = label, unit, quiet, eta
        self.interval = interval
        self.stream = stream if stream is not None else sys.stderr
        self.transient = transient
        self.total = total
        self.done = self.done0 = 0
        self.t0 = self.last = time.monotonic()
        self._bar = None
        self._task = None
        self._tqdm = None
        self._notebook: bool | None = None
        self._closed = False
        if total is not None:
            self.start(total, 0)

    # -- lifecycle -----------------------------------------------------------------------
    def start(self, total: int, done: int = 0) -> None:
        """Set the total (and work already done, e.g. on resume) and show the bar."""
        self.total, self.done, self.done0 = int(total), int(done), int(done)
        self.t0 = self.last = time.monotonic()
        if self.quiet:
            return
        if self._notebook is None:
            self._notebook = in_notebook()
        if self._notebook:
            from tqdm.auto import tqdm

            if self._tqdm is not None:
                self._tqdm.close()
            self._tqdm = tqdm(total=self.total, initial=self.done, desc=self.label,
                              unit=f" {self.unit}" if self.unit else "it")
        elif self.stream.isatty():
            if self._bar is None:
                from rich.console import Console
                from rich.progress import (
                    BarColumn,
                    MofNCompleteColumn,
                    Progress,
                    TextColumn,
                    TimeElapsedColumn,
                    TimeRemainingColumn,
                )

                columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                           TextColumn(self.unit), TimeElapsedColumn()]
                if self.eta:
                    columns += [TextColumn("ETA"), TimeRemainingColumn()]
                self._bar = Progress(*columns, console=Console(file=self.stream),
                                     transient=self.transient)
                self._bar.start()
            self._task = self._bar.add_task(self.label, total=self.total, completed=self.done)
        elif done:
            self._print(f"{self.label}: {done}/{self.total} {self.unit} already done")

    def close(self) -> None:
        """Stop the display: close the bar, or print the final line (plain lines, when a total was
        set). Idempotent; nothing is shown when ``quiet``."""
        if self._closed:
            return
        self._closed = True
        if self.quiet:
            return
        if self._tqdm is not None:
            self._tqdm.close()
        elif self._bar is not None:
            self._bar.stop()
        elif self.total is not None:
            self._print(self.line())

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- reporting -----------------------------------------------------------------------
    def update(self, done: int | None = None, *, total: int | None = None,
               text: str | None = None) -> None:
        """Set the count (absolute); ``total`` on first use starts the display."""
        if total is not None and self.total is None:
            self.start(total, 0)
        if done is not None:
            self.done = int(done)
        if self.quiet or self.total is None:
            return
        shown = min(self.done, self.total)
        if self._tqdm is not None:
            self._tqdm.n = shown
            if text is not None:
                self._tqdm.set_postfix_str(text, refresh=False)
            self._tqdm.refresh()
        elif self._bar is not None:
            desc = self.label if text is None else f"{self.label} {text}"
            self._bar.update(self._task, completed=shown, description=desc)
        elif time.monotonic() - self.last >= self.interval and self.done < self.total:
            self.last = time.monotonic()
            self._print(self.line(text))

    def advance(self, n: int = 1, text: str | None = None) -> None:
        """Count ``n`` more done (relative :meth:`update`); ``text`` is shown beside the count."""
        self.update(self.done + n, text=text)

    def __call__(self, done: int, total: int) -> None:
        """The ``progress(done, total)`` callback protocol of the library functions."""
        self.update(done, total=total)

    def note(self, text: str) -> None:
        """A message line (kept above a bar)."""
        if self.quiet:
            return
        if self._tqdm is not None:
            self._tqdm.write(text)
        elif self._bar is not None:
            self._bar.console.print(text, style="dim")
        else:
            self._print(f"[{time.monotonic() - self.t0:6.1f} s] {text}")

    def line(self, text: str | None = None) -> str:
        """The plain progress line: ``label: done/total unit (pct%), text, rate, elapsed, ETA``
        (the rate counts only the work done since :meth:`start`; below one a second it is
        given as seconds each; no ETA with ``eta=False``)."""
        total = self.total or 0
        dt = time.monotonic() - self.t0
        n = self.done - self.done0
        rate = n / dt if dt > 0 else 0.0
        each = singular(self.unit) or "each"
        speed = ("-" if n <= 0 else f"{rate:.3g}/s" if rate >= 1.0
                 else f"{dt / n:.3g} s per {each}")
        left = max(total - self.done, 0)
        eta = "0 s" if left == 0 else (f"{left / rate:.0f} s" if rate > 0 else "-")
        pct = 100.0 * min(self.done, total) / total if total else 100.0
        extra = f", {text}" if text else ""
        tail = f", ETA {eta}" if self.eta else ""
        return (f"{self.label}: {min(self.done, total)}/{total} {self.unit} ({pct:.1f}%){extra}, "
                f"{speed}, elapsed {dt:.0f} s{tail}")

    def _print(self, text: str) -> None:
        print(text, file=self.stream, flush=True)


class _Callback:
    """A ``progress(done, total)`` callable seen as a :class:`Progress`."""

    def __init__(self, fn: Callable[[int, int], Any]) -> None:
        self.fn, self.total, self.done = fn, 0, 0

    def start(self, total: int, done: int = 0) -> None:
        self.total, self.done = int(total), int(done)
        self.fn(self.done, self.total)

    def advance(self, n: int = 1, text: str | None = None) -> None:
        self.done += int(n)
        self.fn(self.done, self.total)

    def note(self, text: str) -> None:
        pass

    def close(self) -> None:
        pass


def as_progress(progress: Any, label: str, unit: str = "") -> Any:
    """The ``progress=`` argument of the library functions as something to report to, or None.

    ``False``/``None``: no progress; ``True``: a :class:`Progress` bar (a notebook bar in
    Jupyter, on stderr elsewhere); a :class:`Progress`: itself; a callable: called as
    ``progress(done, total)``. Anything else is a ``TypeError``.
    """
    if progress is None or progress is False:
        return None
    if progress is True:
        return Progress(label, unit=unit, interval=5.0)
    if isinstance(progress, Progress) or all(hasattr(progress, k) for k in
                                             ("start", "advance", "close")):
        return progress
    if callable(progress):
        return _Callback(progress)
    raise TypeError(f"`progress` must be True, False, a sleighsync.progress.Progress or a "
                    f"callable(done, total), got {type(progress).__name__}")
