"""Background work for the explorer: one slow computation never blocks the page.

A :class:`Latest` runs the jobs of one kind (the run, the Fig. 5 panel, the orbit) on its own
thread, one at a time. Every submission takes the next number of a generation counter; a job
whose generation is no longer the newest when it would start is skipped, and a result whose
generation is no longer the newest when it arrives is dropped. So a burst of changes (a slider
dragged across) costs at most the job running now plus the newest one, and a stale result never
overwrites a newer one. A job submitted with ``stoppable=True`` is given a ``stale()`` check
and stops early when it turns true (the Fig. 5 panel checks it as each chunk of the ensemble
finishes, :class:`Superseded`); a running engine kernel itself cannot be interrupted.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from functools import partial
from typing import Any

log = logging.getLogger("sleighsync.explore")


class Superseded(Exception):
    """Raised inside a stoppable job whose result nobody will use any more."""


class Latest:
    """Runs jobs of one kind in a background thread; only the newest one's result is applied.

    Parameters
    ----------
    name
        The kind of job, for the log (``run``, ``fig5``, ``orbit``).
    dispatch
        Called with a zero-argument function that applies a result to the page; it must run
        that function where the page may be changed (the server's event loop). Default: call
        it at once, in the worker thread.
    """

    def __init__(self, name: str, dispatch: Callable[[Callable[[], None]], None] | None = None):
        self.name = name
        self.dispatch = dispatch or (lambda fn: fn())
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"explore-{name}")
        self._lock = threading.Lock()
        self._generation = 0
        self._future: Future | None = None
        self._idle = threading.Event()
        self._idle.set()

    @property
    def generation(self) -> int:
        """The number of the newest job (it grows with every :meth:`submit`, :meth:`cancel` and
        :meth:`shutdown`)."""
        return self._generation

    def is_current(self, generation: int) -> bool:
        """Whether ``generation`` is still the newest job's (no newer job, cancel or shutdown came
        since)."""
        return generation == self._generation

    def _stale(self, generation: int) -> bool:
        return generation != self._generation

    def submit(self, job: Callable[..., Any], on_result: Callable[[Any], None],
               on_error: Callable[[Exception], None], started: float | None = None,
               stoppable: bool = False) -> int:
        """Run ``job()`` in the background; ``on_result(value)`` or ``on_error(exc)`` follow
        (through ``dispatch``) unless a newer job was submitted meanwhile. Returns the job's
        generation. ``started``: ``time.perf_counter()`` of the user's change, for the log.
        ``stoppable``: call ``job(stale)`` instead, ``stale()`` true once a newer job (or
        :meth:`cancel`) came, so that the job can stop early (raising :class:`Superseded`)."""
        started = time.perf_counter() if started is None else started
        with self._lock:
            self._generation += 1
            gen = self._generation
            if self._future is not None:
                self._future.cancel()  # not started yet: never runs
            self._idle.clear()

        def run() -> None:
            if not self.is_current(gen):  # superseded while it waited
                self._finish(gen)
                return
            try:
                value = job(partial(self._stale, gen)) if stoppable else job()
            except Superseded:
                log.info("%s #%d: superseded, stopped early", self.name, gen)
                self._finish(gen)
                return
            except Exception as exc:  # noqa: BLE001 - shown in the page as one line
                # bound now: Python unbinds `exc` when the except block ends
                self._deliver(gen, partial(on_error, exc), started, "error")
                return
            self._deliver(gen, partial(on_result, value), started, "ok")

        self._future = self._pool.submit(run)
        return gen

    def _deliver(self, gen: int, apply: Callable[[], None], started: float, what: str) -> None:
        computed = time.perf_counter()
        if not self.is_current(gen):
            log.debug("%s #%d: superseded, result dropped", self.name, gen)
            self._finish(gen)
            return

        def applied() -> None:
            try:
                if self.is_current(gen):
                    apply()
                    done = time.perf_counter()
                    log.info("%s #%d %s: %.0f ms from the change to the page (computed in "
                             "%.0f ms)", self.name, gen, what, 1e3 * (done - started),
                             1e3 * (computed - started))
            finally:
                self._finish(gen)

        self.dispatch(applied)

    def cancel(self) -> None:
        """Drop whatever is pending or running: its result will not be applied."""
        with self._lock:
            self._generation += 1
            if self._future is not None:
                self._future.cancel()
            self._idle.set()

    def _finish(self, gen: int) -> None:
        if gen == self._generation:
            self._idle.set()

    def wait(self, timeout: float = 60.0) -> bool:
        """Block until the newest job's result has been applied (tests, scripts)."""
        return self._idle.wait(timeout)

    def shutdown(self) -> None:
        """Stop: drop whatever still runs (its result is not applied), cancel the queued job and
        release the worker thread without waiting for it."""
        with self._lock:
            self._generation += 1  # whatever still runs is dropped
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._idle.set()
