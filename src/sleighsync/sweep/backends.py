"""Where chunks run: ``local`` (the compiled ensemble on all cores) or ``dask`` (distributed).

Both call :func:`compute_chunk`, which rebuilds the chunk's systems from the spec and runs them
with :func:`sleighsync.run_ensemble`. A trajectory's summary is bit-for-bit independent of the
batch it runs in and of the thread count, so a chunk's rows do not depend on the backend.
Results come back to the calling process, which alone writes the store (a remote cluster needs
no shared file system).
"""

from __future__ import annotations

import contextlib
import logging
import os
import platform
import queue
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Self

import pandas as pd

from ..defaults import DEFAULT_WORKER_TIMEOUT
from ..engine.ensemble import run_ensemble
from ..errors import SleighsyncWarning
from ..limits import check_workers, cores
from .spec import SweepSpec
from .tasks import Tasks

BACKENDS = ("local", "dask")
POLL_SECONDS = 1.0
"""How often [s] a Dask sweep looks at its cluster while no chunk finishes."""
# a chunk computation already keeps every core busy (``threads``, default all); a Dask worker
# with several threads would oversubscribe them, so chunk computations in one process take turns
_ENGINE_LOCK = threading.Lock()
_TASKS: dict[str, Tasks] = {}


@dataclass
class ChunkResult:
    """One computed chunk: its rows and where and how fast it ran."""

    chunk: int
    frame: pd.DataFrame
    seconds: float
    worker: str
    version: str


def _tasks(spec: SweepSpec) -> Tasks:
    key = spec.digest
    if key not in _TASKS:
        _TASKS.clear()  # one sweep at a time per process; keep memory flat
        _TASKS[key] = Tasks(spec)
    return _TASKS[key]


def compute_chunk(spec: SweepSpec, chunk: int, threads: int | None = None) -> ChunkResult:
    """Integrate every task of ``chunk``; rows in task order, in the stored schema."""
    from .. import __version__

    tasks = _tasks(spec)
    systems = tasks.systems(chunk)
    s = spec.system
    t0 = time.perf_counter()
    with _ENGINE_LOCK:
        res = run_ensemble(systems, options=s.run_options(threads),
                           errors="ignore")  # the rows say it; the sweep counts them
    frame = tasks.frame(chunk, res.table(inputs=False))  # the tasks know the inputs
    return ChunkResult(chunk, frame, time.perf_counter() - t0,
                       f"{platform.node()}:{os.getpid()}", __version__)


OnResult = Callable[[ChunkResult], None]


class LocalBackend:
    """Chunk after chunk in this process, each on ``threads`` cores (default: all)."""

    name = "local"

    def __init__(self, threads: int | None = None) -> None:
        self.threads = None if threads is None else check_workers(threads, "--workers")

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def describe(self) -> dict[str, Any]:
        """What ran the chunks, for the manifest: ``{"backend": "local", "threads": N}``."""
        from ..engine.ensemble import default_threads

        return {"backend": "local", "threads": self.threads or default_threads()}

    def run(self, spec: SweepSpec, chunks: Iterable[int], on_result: OnResult) -> None:
        """Compute each chunk of ``chunks`` in turn in this process and pass each
        :class:`ChunkResult` to ``on_result`` as soon as it is done."""
        for c in chunks:
            on_result(compute_chunk(spec, c, self.threads))


class ClusterLost(RuntimeError):
    """The Dask scheduler went away, or it had no worker for longer than the worker timeout;
    the chunks finished before are stored."""


@contextlib.contextmanager
def _quiet_client() -> Iterator[None]:
    """Distributed's own loggers silenced, and asyncio's (a lost scheduler makes the client
    log tracebacks of its reconnection, ``CancelledError`` among them; a lost worker,
    "Couldn't gather" and, from the client's event loop, "Task exception was never retrieved"):
    the sweep says what happened in one line instead."""
    logs = [logging.getLogger("distributed"), logging.getLogger("asyncio")]
    logs += [log for name, log in logging.root.manager.loggerDict.items()
             if name.startswith("distributed.") and isinstance(log, logging.Logger)
             and log.level != logging.NOTSET]  # (the others follow "distributed")
    levels = [log.level for log in logs]
    for log in logs:
        log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for log, level in zip(logs, levels, strict=True):
            log.setLevel(level)


class DaskBackend:
    """Chunks as tasks on a dask.distributed cluster.

    ``scheduler``: address of a running scheduler to join (``tcp://HOST:PORT``); otherwise a
    LocalCluster of ``n_workers`` single-threaded worker processes on 127.0.0.1 is started and
    closed again. A chunk whose worker dies is rescheduled by the scheduler (up to its
    ``allowed-failures``); a chunk that raises is retried ``retries`` times. A lost scheduler,
    or a scheduler without any worker for ``worker_timeout`` seconds, ends the run with
    :class:`ClusterLost` (one line; the finished chunks are stored and a resume continues).
    """

    name = "dask"

    def __init__(self, scheduler: str | None = None, n_workers: int | None = None,
                 retries: int = 2, timeout: float = 30.0,
                 worker_timeout: float = DEFAULT_WORKER_TIMEOUT) -> None:
        if scheduler is not None and n_workers is not None:
            raise ValueError("give either --scheduler or --dask-local, not both")
        if n_workers is not None:
            n_workers = check_workers(n_workers, "--dask-local")
        if scheduler is not None and "://" not in scheduler:
            raise ValueError(f"--scheduler must be an address like tcp://HOST:PORT, "
                             f"got {scheduler!r}")
        if isinstance(worker_timeout, bool) or not isinstance(worker_timeout, (int, float)) \
                or not 0 < worker_timeout < float("inf"):
            raise ValueError(f"--worker-timeout must be a number of seconds > 0, got "
                             f"{worker_timeout!r}")
        self.scheduler = scheduler
        self.n_workers = n_workers or cores()
        self.retries = retries
        self.timeout = timeout
        self.worker_timeout = float(worker_timeout)
        self.client: Any = None
        self.cluster: Any = None
        self._quiet: Any = None

    def __enter__(self) -> Self:
        from distributed import Client, LocalCluster

        self._quiet = _quiet_client()
        self._quiet.__enter__()
        try:
            if self.scheduler is not None:
                try:
                    self.client = Client(self.scheduler, timeout=self.timeout)
                except (OSError, TimeoutError) as exc:
                    raise ValueError(f"--scheduler {self.scheduler}: cannot connect within "
                                     f"{self.timeout:g} s ({type(exc).__name__}: {exc})") \
                        from None
            else:
                self.cluster = LocalCluster(n_workers=self.n_workers, threads_per_worker=1,
                                            processes=True, host="127.0.0.1",
                                            dashboard_address="127.0.0.1:0",
                                            silence_logs=logging.ERROR)
                self.client = Client(self.cluster)
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            if self.client is not None:
                with contextlib.suppress(Exception):  # (a lost scheduler: nothing to tell it)
                    self.client.close(timeout=5)
            if self.cluster is not None:
                with contextlib.suppress(Exception):
                    self.cluster.close(timeout=10)
        finally:
            self.client = self.cluster = None
            if self._quiet is not None:
                self._quiet.__exit__(None, None, None)
                self._quiet = None

    def describe(self) -> dict[str, Any]:
        """What ran the chunks, for the manifest: the scheduler address, the number of workers and
        whether the cluster was a local one started here."""
        workers = self.client.scheduler_info(n_workers=-1)["workers"] if self.client else {}
        return {"backend": "dask", "scheduler": self.client.scheduler.address
                if self.client else self.scheduler, "workers": len(workers),
                "local_cluster": self.cluster is not None}

    def _address(self) -> str:
        return self.scheduler or getattr(self.cluster, "scheduler_address", "the LocalCluster")

    def _connected(self) -> bool:
        return self.client is not None and self.client.status == "running"

    def _n_workers(self) -> int | None:
        """Workers the scheduler knows of now (None: it did not answer)."""
        try:
            return len(self.client.scheduler_info(n_workers=-1).get("workers", {}))
        except Exception:  # (a scheduler that has gone: its loss is reported elsewhere)
            return None

    def _lost(self, stored: int, why: str) -> ClusterLost:
        return ClusterLost(f"{why}; the {stored} chunk(s) finished before are stored: "
                           "rerun with --resume (and a running cluster) to continue")

    def _result(self, fut: Any, alone_since: float | None,
                stored: int) -> tuple[ChunkResult, float | None]:
        """The chunk of a finished future, fetched in steps of :data:`POLL_SECONDS` (its data
        may sit on a worker that died: then the scheduler computes it again, and that needs a
        worker); ``alone_since`` as :meth:`_check_workers` keeps it."""
        from distributed.comm.core import CommClosedError

        while True:
            try:
                return fut.result(timeout=POLL_SECONDS), None
            except TimeoutError:
                alone_since = self._check_workers(alone_since, stored)
            except CommClosedError:
                raise self._lost(stored, "lost the connection to the Dask scheduler at "
                                         f"{self._address()}") from None
            except Exception as exc:
                if not self._connected() or fut.status == "cancelled":
                    raise self._lost(stored, "lost the connection to the Dask scheduler at "
                                             f"{self._address()}") from None
                raise RuntimeError(
                    f"chunk {fut.key.rsplit('-', 1)[-1]} failed on the cluster: "
                    f"{type(exc).__name__}: {exc}; the finished chunks are stored, "
                    "rerun to resume") from exc
            if not self._connected():
                raise self._lost(stored, "lost the connection to the Dask scheduler at "
                                         f"{self._address()}")

    def _check_workers(self, alone_since: float | None, stored: int) -> float | None:
        """While nothing finishes: since when the scheduler has had no worker (None: it has
        one). Says once that it waits, and raises :class:`ClusterLost` after
        ``worker_timeout`` seconds without one."""
        n = self._n_workers()
        if n is None or n > 0:
            return None
        if alone_since is None:
            warnings.warn(f"the Dask scheduler at {self._address()} has no worker: waiting up "
                          f"to {self.worker_timeout:g} s for one (--worker-timeout)",
                          SleighsyncWarning, stacklevel=3)
            return time.monotonic()
        if time.monotonic() - alone_since > self.worker_timeout:
            raise self._lost(stored, f"the Dask scheduler at {self._address()} has had no "
                                     f"worker for {self.worker_timeout:g} s (--worker-timeout)")
        return alone_since

    def run(self, spec: SweepSpec, chunks: Iterable[int], on_result: OnResult) -> None:
        """Submit every chunk of ``chunks`` to the cluster and pass each :class:`ChunkResult` to
        ``on_result`` as it completes (in completion order, not chunk order). Whatever is still
        pending is cancelled when this returns or raises.

        Raises
        ------
        ClusterLost
            If the scheduler goes away, or has no worker for ``worker_timeout`` seconds.
        RuntimeError
            If a chunk fails (after its retries), or a worker runs another sleighsync version;
            the chunks passed to ``on_result`` before stay stored.
        """
        from .. import __version__

        tag = spec.digest[:16]
        futures = [self.client.submit(compute_chunk, spec, c, 1, key=f"sleighsync-{tag}-{c}",
                                      retries=self.retries, pure=False) for c in chunks]
        finished: queue.Queue = queue.Queue()  # filled from the client's event-loop thread
        for fut in futures:
            fut.add_done_callback(finished.put)
        remaining = len(futures)
        stored = 0
        alone_since: float | None = None  # since when the scheduler has had no worker
        try:
            while remaining:
                try:
                    fut = finished.get(timeout=POLL_SECONDS)
                except queue.Empty:
                    fut = None
                if not self._connected() or (fut is not None and fut.status == "cancelled"):
                    # (the client cancels every future when it loses its scheduler)
                    raise self._lost(stored, "lost the connection to the Dask scheduler at "
                                             f"{self._address()}")
                if fut is None:
                    alone_since = self._check_workers(alone_since, stored)
                    continue
                remaining -= 1
                res, alone_since = self._result(fut, alone_since, stored)
                if res.version != __version__:
                    raise RuntimeError(f"worker {res.worker} runs sleighsync {res.version}, "
                                       f"this process {__version__}; install the same version")
                on_result(res)
                stored += 1
                fut.release()
        finally:
            if self._connected():
                with contextlib.suppress(Exception):
                    self.client.cancel(futures)


def make_backend(backend: str = "local", *, workers: int | None = None,
                 scheduler: str | None = None, dask_local: int | None = None,
                 connect_timeout: float = 30.0,
                 worker_timeout: float = DEFAULT_WORKER_TIMEOUT):
    """The backend object for the CLI/API options (validated, one-line errors; no process is
    started here)."""
    if backend not in BACKENDS:
        raise ValueError(f"--backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
    if backend == "local":
        if scheduler is not None or dask_local is not None:
            raise ValueError("--scheduler and --dask-local need --backend dask")
        return LocalBackend(workers)
    if scheduler is not None and workers is not None:
        raise ValueError("--workers does not apply with --scheduler (the cluster has its "
                         "own workers)")
    if dask_local is not None and workers is not None:
        raise ValueError("give either --workers or --dask-local, not both")
    if workers is not None:  # (the LocalCluster's workers)
        check_workers(workers, "--workers")
    if not (isinstance(connect_timeout, (int, float)) and connect_timeout > 0):
        raise ValueError(f"--connect-timeout must be a number of seconds > 0, got "
                         f"{connect_timeout!r}")
    return DaskBackend(scheduler=scheduler, n_workers=dask_local or workers,
                       timeout=float(connect_timeout), worker_timeout=worker_timeout)
