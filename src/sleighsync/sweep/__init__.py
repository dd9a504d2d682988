"""Parameter sweeps: spec -> tasks -> backend (local | dask) -> result store (Parquet + manifest).

>>> from sleighsync import examples
>>> spec = examples.load("fig5")        # or SweepSpec.load("my-spec.toml")
>>> run_sweep(spec, "fig5-out")                           # doctest: +SKIP
>>> df = load_sweep("fig5-out")                           # doctest: +SKIP

Rooms: :mod:`.spec` (what to run, validated), :mod:`.tasks` (spec -> systems and input
columns), :mod:`.backends` (where chunks run), :mod:`.chunks` (chunk files that prove what they
are), :mod:`.store` (verified reading, resume, the manifest), :mod:`.repair` (rebuilding a
manifest from the chunks).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Any, Protocol

from ..limits import MAX_TASKS
from ..progress import as_progress
from .backends import (
    BACKENDS,
    DEFAULT_WORKER_TIMEOUT,
    ChunkResult,
    ClusterLost,
    DaskBackend,
    LocalBackend,
    compute_chunk,
    make_backend,
)
from .manifest import StoreError, not_a_store, now, what_is
from .spec import GridAxis, RandomAxis, SweepSpec, SystemSpec
from .store import SweepStore, load_sweep
from .tasks import Tasks
from .values import SpecError


class Progress(Protocol):
    """What :func:`run_sweep` reports to (the CLI shows a bar or plain lines)."""

    def start(self, total: int, done: int) -> None:
        """The sweep has ``total`` tasks, ``done`` of them already stored (on resume)."""

    def advance(self, n: int) -> None:
        """``n`` more tasks are done (a chunk was stored)."""

    def close(self) -> None:
        """The sweep has ended (also after an error)."""


@dataclass(frozen=True)
class SweepRun:
    """What one :func:`run_sweep` call did."""

    path: str
    n_tasks: int
    n_chunks: int
    computed_chunks: int
    resumed: bool
    wall_seconds: float
    backend: dict[str, Any]

    def __str__(self) -> str:
        how = ", ".join(f"{k} {v}" for k, v in self.backend.items())
        done = ("resumed: " if self.resumed else "") + \
            f"{self.computed_chunks} of {self.n_chunks} chunks computed"
        return (f"{self.n_tasks:,} tasks into {self.path} ({done}) in "
                f"{self.wall_seconds:.3g} s on {how}")

    def __repr__(self) -> str:
        return f"<SweepRun: {self}>"

    def table(self) -> Any:
        """The store's verified table (:func:`load_sweep`)."""
        return load_sweep(self.path)

    def to_xarray(self) -> Any:
        """The store's rows as an ``xarray.Dataset`` over the spec's axes
        (:func:`~sleighsync.sweep.store.sweep_dataset`)."""
        return load_sweep(self.path, as_xarray=True)


def run_sweep(spec: SweepSpec | str | os.PathLike | None, out: str | os.PathLike, *,
              backend: str = "local", workers: int | None = None, scheduler: str | None = None,
              dask_local: int | None = None, resume: bool = False, force: bool = False,
              allow_version_mix: bool = False, progress: Progress | bool | None = None,
              manifest_interval: float = 2.0, connect_timeout: float = 30.0,
              max_tasks: int = MAX_TASKS,
              worker_timeout: float = DEFAULT_WORKER_TIMEOUT) -> SweepRun:
    """Run (or resume) a sweep into the store ``out``, computing only the missing chunks.

    Parameters
    ----------
    spec : SweepSpec, path or None
        A :class:`SweepSpec` or the path of a TOML spec; ``None`` with ``resume=True`` takes the
        spec stored in ``out``.
    out : path
        The store directory: a new or empty folder, or a sweep store (any other folder is
        refused, and nothing in it touched). Same spec: resumed. Different spec: refused unless
        ``force``.
    backend : str, default "local"
        ``"local"`` runs chunk after chunk on ``workers`` threads; ``"dask"`` joins
        ``scheduler`` or starts a LocalCluster of ``dask_local`` (or ``workers``) workers.
    workers : int or None, default None
        Threads of the local backend (``None``: every core), or Dask workers.
    scheduler : str or None, default None
        ``dask``: the address of a running scheduler to join.
    dask_local : int or None, default None
        ``dask``: start a LocalCluster of this many worker processes (at most 4 per core).
    resume : bool, default False
        Require an existing store in ``out``.
    force : bool, default False
        Discard the results of a store of another spec (only the files the store wrote).
    allow_version_mix : bool, default False
        Resume a store whose chunks were computed by another sleighsync version or engine
        (refused otherwise: one table would mix results of both; ``sweep-info`` lists them).
    progress : bool, Progress, callable or None, default None
        ``True``: a progress bar of the trajectories (in a notebook a ``tqdm.auto`` bar, on
        stderr elsewhere); or an object that receives ``start(total, done)``,
        ``advance(n_rows)`` and ``close()`` (:class:`sleighsync.progress.Progress`); or a
        ``callable(done, total)``.
    manifest_interval : float, default 2
        Rewrite the manifest at most this often [s] while running (the chunk files are the
        record of what is done; the manifest is always rewritten at the end).
    connect_timeout : float, default 30
        ``dask``: how long to wait for the scheduler [s].
    max_tasks : int, default 10000000
        Refuse a sweep of more tasks (:data:`~sleighsync.limits.MAX_TASKS`); the other size
        limits are in :meth:`SweepSpec.check_size`.
    worker_timeout : float, default 120
        ``dask``: stop (:class:`~sleighsync.sweep.backends.ClusterLost`, the finished chunks
        stored) when the scheduler has had no worker for this long [s]; a lost scheduler stops
        the sweep at once, the same way.
    """
    if resume and force:
        raise ValueError("give either --resume or --force, not both")
    progress = as_progress(progress, "sweep", "trajectories")
    out = os.fspath(out)
    if resume and (what := what_is(out)) is not None:
        raise not_a_store(out, what, "--resume")
    if spec is None:
        if not resume:
            raise ValueError("give a spec (or resume=True to continue the sweep stored in out)")
        spec = SweepStore.stored_spec(out)
    elif not isinstance(spec, SweepSpec):
        spec = SweepSpec.load(spec)
    spec.check_size(max_tasks)  # before anything is drawn, built or allocated
    tasks = Tasks(spec)
    tasks.validate()
    schema = tasks.schema()
    runner = make_backend(backend, workers=workers, scheduler=scheduler, dask_local=dask_local,
                          connect_timeout=connect_timeout, worker_timeout=worker_timeout)
    store, resumed = SweepStore.prepare(out, spec, force=force,
                                        allow_version_mix=allow_version_mix)
    t0 = time.perf_counter()
    with store:
        done = store.done_chunks()
        todo = [c for c in range(tasks.n_chunks) if c not in done]
        entry = store.new_run(len(done))
        if progress is not None:
            progress.start(len(tasks), sum(len(tasks.chunk_range(c)) for c in done))
        last_sync = time.monotonic()

        interval = manifest_interval

        def on_result(r: ChunkResult) -> None:
            nonlocal last_sync, interval
            store.write_chunk(r.chunk, r.frame, schema)
            store.manifest["chunk_seconds"][str(r.chunk)] = round(r.seconds, 6)
            entry["chunks_computed"] += 1
            if progress is not None:
                progress.advance(len(r.frame))
            if time.monotonic() - last_sync > interval:
                entry["wall_seconds"] = round(time.perf_counter() - t0, 3)
                t_sync = time.monotonic()
                store.sync_manifest()
                # a manifest of many chunk records takes a while to write: keep it rare
                interval = max(manifest_interval, 20 * (time.monotonic() - t_sync))
                last_sync = time.monotonic()

        info: dict[str, Any] = {"backend": runner.name}
        entry.update(info)
        failed = True
        try:
            if todo:
                with runner:
                    info = runner.describe()
                    entry.update(info)
                    runner.run(spec, todo, on_result)
            failed = False
        finally:
            entry["finished"] = now()
            entry["wall_seconds"] = round(time.perf_counter() - t0, 3)
            try:
                store.sync_manifest()
            except OSError:  # (a full disk): the error in flight says it, and the journal holds
                if not failed:  # the records of the chunks written since the last manifest
                    raise
            finally:
                if progress is not None:
                    progress.close()
    return SweepRun(out, len(tasks), tasks.n_chunks, entry["chunks_computed"], resumed,
                    time.perf_counter() - t0, info)


__all__ = [
    "BACKENDS", "ChunkResult", "ClusterLost", "DaskBackend", "GridAxis", "LocalBackend", "Progress",
    "RandomAxis", "SpecError", "StoreError", "SweepRun", "SweepSpec", "SweepStore", "SystemSpec",
    "Tasks", "compute_chunk", "load_sweep", "make_backend", "run_sweep",
]
