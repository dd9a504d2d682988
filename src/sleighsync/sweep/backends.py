"""Where chunks run: ``local`` (the compiled ensemble on all cores) or ``dask`` (distributed).

Both call :func:`compute_chunk`, which rebuilds the chunk's systems from the spec and runs them
with :func:`sleighsync.run_ensemble`. A trajectory's summary is bit-for-bit independent of the
batch it runs in and of the thread count, so a chunk's rows do not depend on the backend.
Results come back to the calling process, which alone writes the store (a remote cluster needs
no shared file system).
"""

from __future__ import annotations

import logging
import os
import platform
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Self

import pandas as pd

from ..engine.ensemble import run_ensemble
from .spec import SweepSpec
from .tasks import Tasks

BACKENDS = ("local", "dask")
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
        res = run_ensemble(systems, None if s.steady else s.t_end,
                           average_periods=s.average_periods, rtol=s.rtol, atol=s.atol,
                           method=s.method, max_steps=s.max_steps, steady=s.steady,
                           steady_tol=s.steady_tol, t_max=s.t_max, threads=threads,
                           errors="ignore")  # the rows say it; the sweep counts them
    frame = tasks.frame(chunk, res.table(inputs=False))  # the tasks know the inputs
    return ChunkResult(chunk, frame, time.perf_counter() - t0,
                       f"{platform.node()}:{os.getpid()}", __version__)


OnResult = Callable[[ChunkResult], None]


class LocalBackend:
    """Chunk after chunk in this process, each on ``threads`` cores (default: all)."""

    name = "local"

    def __init__(self, threads: int | None = None) -> None:
        if threads is not None and threads < 1:
            raise ValueError(f"--workers must be >= 1, got {threads}")
        self.threads = threads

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


class DaskBackend:
    """Chunks as tasks on a dask.distributed cluster.

    ``scheduler``: address of a running scheduler to join (``tcp://HOST:PORT``); otherwise a
    LocalCluster of ``n_workers`` single-threaded worker processes on 127.0.0.1 is started and
    closed again. A chunk whose worker dies is rescheduled by the scheduler (up to its
    ``allowed-failures``); a chunk that raises is retried ``retries`` times.
    """

    name = "dask"

    def __init__(self, scheduler: str | None = None, n_workers: int | None = None,
                 retries: int = 2, timeout: float = 30.0) -> None:
        if scheduler is not None and n_workers is not None:
            raise ValueError("give either --scheduler or --dask-local, not both")
        if n_workers is not None and n_workers < 1:
            raise ValueError(f"--dask-local must be >= 1, got {n_workers}")
        if scheduler is not None and "://" not in scheduler:
            raise ValueError(f"--scheduler must be an address like tcp://HOST:PORT, "
                             f"got {scheduler!r}")
        self.scheduler = scheduler
        self.n_workers = n_workers or (os.cpu_count() or 1)
        self.retries = retries
        self.timeout = timeout
        self.client: Any = None
        self.cluster: Any = None

    def __enter__(self) -> Self:
        from distributed import Client, LocalCluster

        if self.scheduler is not None:
            try:
                self.client = Client(self.scheduler, timeout=self.timeout)
            except (OSError, TimeoutError) as exc:
                raise ValueError(f"--scheduler {self.scheduler}: cannot connect within "
                                 f"{self.timeout:g} s ({type(exc).__name__}: {exc})") from None
        else:
            self.cluster = LocalCluster(n_workers=self.n_workers, threads_per_worker=1,
                                        processes=True, host="127.0.0.1",
                                        dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None

    def describe(self) -> dict[str, Any]:
        """What ran the chunks, for the manifest: the scheduler address, the number of workers and
        whether the cluster was a local one started here."""
        workers = self.client.scheduler_info(n_workers=-1)["workers"] if self.client else {}
        return {"backend": "dask", "scheduler": self.client.scheduler.address
                if self.client else self.scheduler, "workers": len(workers),
                "local_cluster": self.cluster is not None}

    def run(self, spec: SweepSpec, chunks: Iterable[int], on_result: OnResult) -> None:
        """Submit every chunk of ``chunks`` to the cluster and pass each :class:`ChunkResult` to
        ``on_result`` as it completes (in completion order, not chunk order). Whatever is still
        pending is cancelled when this returns or raises.

        Raises
        ------
        RuntimeError
            If a chunk fails (after its retries), or a worker runs another sleighsync version;
            the chunks passed to ``on_result`` before stay stored.
        """
        from distributed import as_completed

        from .. import __version__

        tag = spec.digest[:16]
        futures = [self.client.submit(compute_chunk, spec, c, 1, key=f"sleighsync-{tag}-{c}",
                                      retries=self.retries, pure=False) for c in chunks]
        try:
            for fut in as_completed(futures):
                try:
                    res = fut.result()
                except Exception as exc:
                    raise RuntimeError(f"chunk {fut.key.rsplit('-', 1)[-1]} failed on the "
                                       f"cluster: {type(exc).__name__}: {exc}; the finished "
                                       f"chunks are stored, rerun to resume") from exc
                if res.version != __version__:
                    raise RuntimeError(f"worker {res.worker} runs sleighsync {res.version}, "
                                       f"this process {__version__}; install the same version")
                on_result(res)
                fut.release()
        finally:
            self.client.cancel(futures)


def make_backend(backend: str = "local", *, workers: int | None = None,
                 scheduler: str | None = None, dask_local: int | None = None,
                 connect_timeout: float = 30.0):
    """The backend object for the CLI/API options (validated, one-line errors)."""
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
    if not (isinstance(connect_timeout, (int, float)) and connect_timeout > 0):
        raise ValueError(f"--connect-timeout must be a number of seconds > 0, got "
                         f"{connect_timeout!r}")
    return DaskBackend(scheduler=scheduler, n_workers=dask_local or workers,
                       timeout=float(connect_timeout))
