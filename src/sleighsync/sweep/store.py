"""The result store: ``DIR/.sleighsync-store``, ``DIR/manifest.json`` and
``DIR/results/chunk-NNNNNN.parquet``.

A store is recognised, never assumed: by its marker ``.sleighsync-store`` (written first,
atomically, into a new or empty folder, before anything else), or, for a store of the format
released before markers, by a manifest that parses as a sleighsync manifest. Any other folder
is refused by every writer (``--force`` and ``sweep-repair`` included) before anything is
written, and nothing in it is renamed, moved or deleted. A store's parts are never followed:
a symbolic link as ``results/`` or ``.lock`` is refused; one as a chunk, the manifest or the
journal fails as that part (and a writer sets the link itself aside); every file is
``lstat``-ed before it is opened (a FIFO is never opened) and read only up to the size it can
have (:func:`.chunks.open_part`).

The chunk files are the truth, and each proves what it is (:mod:`.chunks`): the sweep's spec
digest, its index and task range, and a checksum of everything it decodes to, written into the
file itself and checked before the file is renamed into place. A reader verifies every chunk
against the manifest's spec (whose own digest is checked on every open): a chunk that fails is
never returned as data, a file no task range explains is reported and ignored. A writer (who
holds ``DIR/.lock``, an exclusive ``flock`` the kernel drops when the process dies, even by
SIGKILL) sets failed chunks aside under a hidden ``.damaged-`` name and recomputes them, and
removes the temporary files of dead writers; a reader removes those too when no writer holds
the lock. The manifest records the spec, versions, platform, timings and one record per
verified chunk (rows, task range, content checksum, file SHA-256); it is rewritten atomically
and can always be rebuilt from the chunks (:mod:`.repair`).
"""

from __future__ import annotations

import collections
import fcntl
import json
import os
import stat
import sys
import time
from typing import Any, Self

import pandas as pd
import pyarrow as pa

from .._io import TMP_PREFIX, write_atomic
from .canonical import spec_difference
from .chunks import (
    CHUNK_RE,
    DAMAGED,
    JOURNAL,
    UNEXPLAINED,
    Expect,
    PartError,
    Scan,
    chunk_name,
    clear_journal,
    open_part,
    read_journal,
    scan_results,
    set_aside,
    spec_from_chunks,
    table_rows,
    write_chunk_file,
)
from .manifest import (
    FORMAT,
    LOCK,
    MANIFEST,
    MARKER,
    MARKER_TEXT,
    MISSING,
    REPLACED,
    RESULTS,
    StoreError,
    _damaged,
    engine_digest,
    git_revision,
    is_marker,
    not_a_store,
    now,
    package_version,
    platform_info,
    read_manifest,
    what_is,
)
from .spec import SweepSpec
from .tasks import Tasks

__all__ = ["SweepStore", "load_sweep", "sweep_dataset"]


class SweepStore:
    """One sweep's directory. Open with :meth:`open` (read) or :meth:`prepare` (write)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = os.fspath(path)
        self.results = os.path.join(self.path, RESULTS)
        self.manifest_path = os.path.join(self.path, MANIFEST)
        self.manifest: dict[str, Any] = {}
        self.records: dict[int, dict[str, Any]] = {}  # verified chunks (writer: kept current)
        self._spec: SweepSpec | None = None
        self._expect: Expect | None = None
        self._lock_fd: int | None = None

    # -- opening -------------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | os.PathLike) -> SweepStore:
        """Open an existing store for reading: it must be a store (:func:`what_is`) whose parts
        are no links and whose manifest is intact (its spec digest included); temporary files of
        dead writers are removed (never a live writer's)."""
        store = cls(path)
        if not os.path.isdir(store.path):
            raise StoreError(f"sweep store not found: {store.path}")
        what = what_is(store.path)
        if what is not None:
            raise not_a_store(store.path, what, "reading")
        store._check_parts()
        store.remove_dead_temps()
        manifest, spec, problem = read_manifest(store.path)
        if problem is not None:
            raise _damaged(store.path, problem)
        store.manifest, store._spec = manifest, spec  # type: ignore[assignment]
        return store

    @classmethod
    def stored_spec(cls, path: str | os.PathLike) -> SweepSpec:
        """The spec of the store ``path``: its manifest's, or, when the manifest is missing or
        damaged, the one its chunks carry (all of them the same)."""
        path = os.fspath(path)
        cls(path)._check_parts()
        manifest, spec, problem = read_manifest(path)
        if spec is not None:
            return spec
        spec, why = spec_from_chunks(os.path.join(path, RESULTS))
        if spec is None:
            raise StoreError(f"{path}: no spec to resume: the manifest is "
                             f"{'missing' if problem == MISSING else 'damaged'} and {why}; "
                             "give SPEC.toml")
        return spec

    @classmethod
    def claim(cls, path: str | os.PathLike, doing: str) -> SweepStore:
        """Lock the store ``path`` for writing, making a new or empty folder a store first (its
        marker written before anything else); any other folder is refused before anything is
        written there. The folder's parent must exist."""
        store = cls(path)
        if os.path.islink(store.path) and not os.path.exists(store.path):
            raise StoreError(f"{doing} {store.path} is a symbolic link to nothing "
                             f"({os.readlink(store.path)!r}); give a folder")
        if os.path.exists(store.path) and not os.path.isdir(store.path):
            raise StoreError(f"{doing} {store.path} exists and is not a directory")
        what = what_is(store.path)
        if what == MISSING:
            try:
                os.mkdir(store.path)
            except FileExistsError:  # made meanwhile by another writer: look once more
                if not os.path.isdir(store.path):
                    raise StoreError(f"{doing} {store.path} exists and is not a directory") \
                        from None
                return cls.claim(path, doing)
            except FileNotFoundError:
                parent = os.path.dirname(os.path.abspath(store.path))
                raise StoreError(f"{doing}: folder {parent!r} does not exist; create it first") \
                    from None
        elif what:
            raise not_a_store(store.path, what, doing, ": choose an empty or new folder")
        store._check_parts()
        if not is_marker(os.path.join(store.path, MARKER)):  # new, empty, or of the old format
            def write(tmp: str) -> None:
                with open(tmp, "w") as fh:
                    fh.write(MARKER_TEXT)

            write_atomic(os.path.join(store.path, MARKER), write, prefix=MARKER + ".tmp-")
        store._lock()
        return store

    @classmethod
    def prepare(cls, path: str | os.PathLike, spec: SweepSpec, n_chunks: int | None = None,
                columns: list[str] | None = None, *, force: bool = False,
                allow_version_mix: bool = False) -> tuple[SweepStore, bool]:
        """Lock ``path`` and make it a store for ``spec``; returns ``(store, resumed)``.

        Only a new or empty folder, or a store (:func:`what_is`), is taken; anything else is
        refused before anything is written. A store of the same spec is resumed: its chunks
        are verified, failed ones set aside to be recomputed; chunks of another sleighsync
        version or engine are refused unless ``allow_version_mix``. A different spec is refused
        unless ``force`` (which deletes the files the store wrote, and nothing else). A store
        whose manifest is missing or damaged is rebuilt from ``spec`` and the chunks that
        verify against it (refused when they belong to another sweep).
        """
        schema = Tasks(spec).schema()
        if (n_chunks is not None and n_chunks != spec.n_chunks) or \
                (columns is not None and list(columns) != schema.names):
            raise ValueError("`n_chunks` / `columns` disagree with the spec")
        store = cls.claim(path, "--out")
        store._spec = spec
        store._expect = Expect.of(spec, schema)
        try:
            resumed = store._take(spec, schema, force, allow_version_mix)
        except BaseException:
            store.close()
            raise
        return store, resumed

    def _take(self, spec: SweepSpec, schema: pa.Schema, force: bool,
              allow_version_mix: bool) -> bool:
        """Make the locked store this sweep's (see :meth:`prepare`); True if resumed."""
        manifest, _, problem = read_manifest(self.path)
        self._remove_temps()  # the lock is ours: every temporary file is a dead writer's
        resumed = False
        scan = Scan()
        if force:
            self._wipe()
        elif problem is None:
            diff = spec_difference(manifest["spec"], spec.to_dict())  # type: ignore[index]
            if diff:
                raise StoreError(f"{self.path} holds a different sweep ({diff}); use another "
                                 f"--out, or --force to discard its results")
            self.manifest = manifest  # type: ignore[assignment]
            scan = self.scan()
            self._check_chunks_belong(scan)
            resumed = True
        else:  # a store whose manifest was lost or damaged: its chunks say whether they are ours
            scan = self.scan()
            if not scan.verified and scan.foreign:
                raise StoreError(
                    f"{self.path} holds chunks of another sweep (spec digest "
                    f"{sorted(scan.foreign)[0][:12]}...) and no intact {MANIFEST}; "
                    f"`sleighsync sweep-repair {self.path}` rebuilds the store from its chunks, "
                    "--force discards them")
            resumed = bool(scan.verified)
        self._check_versions(scan, allow_version_mix)
        if problem is not None and not force:  # lost or damaged; the chunks are this sweep's
            what = "missing"
            if problem != MISSING:
                what = f"damaged ({problem}; kept as {set_aside(self.path, MANIFEST, DAMAGED)})"
            if scan.verified or problem != MISSING:
                print(f"sleighsync: warning: {self.manifest_path} was {what}; rebuilt from the "
                      f"spec and {len(scan.verified)} verified chunk file(s)", file=sys.stderr)
        missing = self.missing(scan)
        if missing:
            print(f"sleighsync: warning: {len(missing)} chunk(s) recorded as finished are "
                  f"missing (first: {self.chunk_path(missing[0])}); recomputed", file=sys.stderr)
        if not resumed or not self.manifest:
            self.manifest = self._new_manifest(spec, schema)
        os.makedirs(self.results, exist_ok=True)
        for name, why, new in self.clean(scan):
            again = " and recomputed" if CHUNK_RE.match(name) and new.startswith(DAMAGED) else ""
            print(f"sleighsync: warning: {os.path.join(self.results, name)}: {why}; set aside as "
                  f"{new}{again}", file=sys.stderr)
        self.records = dict(scan.verified)
        self.sync_manifest()
        return resumed

    def _check_versions(self, scan: Scan, allow: bool) -> None:
        """Refuse to add chunks of this package version and engine to a store that holds (or
        was made by) others, unless ``allow``: one table would mix results of both."""
        if allow or len(scan.verified) in (0, self.expect.n_chunks):
            return  # allowed, or nothing kept or nothing left to compute: nothing would mix
        mine, engine = package_version(), engine_digest()
        versions = {str(r.get("package_version")) for r in scan.verified.values()}
        engines = {str(r["engine_digest"]) for r in [self.manifest, *self.manifest.get("runs", [])]
                   if r.get("engine_digest")}  # (each chunk carries its version, not its engine)
        other = sorted(versions - {mine})
        if other:
            what = f"sleighsync {', '.join(other)}, this is {mine}"
        elif engines - {engine}:
            what = f"the engine {', '.join(e[:12] for e in sorted(engines - {engine}))}..., " \
                   f"this is {engine[:12]}..."
        else:
            return
        raise StoreError(f"{self.path} holds chunks of {what}: resuming would mix results of both "
                         "in one table; give --allow-version-mix (`allow_version_mix=True`) to "
                         "resume anyway (sweep-info then lists the versions), or use another "
                         "--out, or --force to start afresh")

    def missing(self, scan: Scan) -> list[int]:
        """Chunks the manifest records as finished whose file is neither verified nor failed."""
        failed = {self.expect.chunk_of(name) for name in scan.failed}
        return sorted(c for c in map(int, self.manifest.get("chunks") or {})
                      if c not in scan.verified and c not in failed)

    def _new_manifest(self, spec: SweepSpec, schema: pa.Schema) -> dict[str, Any]:
        return {"format": FORMAT, "spec": spec.to_dict(), "spec_digest": spec.digest,
                "spec_source": spec.source or None, "package_version": package_version(),
                "engine_digest": engine_digest(),
                "git_revision": git_revision(), "platform": platform_info(),
                "n_tasks": spec.n_tasks, "n_chunks": spec.n_chunks,
                "chunk_size": spec.chunk_size, "columns": schema.names, "created": now(),
                "updated": now(), "complete": False, "finished_chunks": [], "runs": [],
                "chunk_seconds": {}, "chunks": {}}

    def _check_parts(self) -> None:
        """Refuse a store whose ``results/`` or ``.lock`` is a symbolic link or of the wrong
        kind: a store's parts are never followed (the manifest, the journal and the chunks
        fail one by one instead, and a writer sets them aside)."""
        for name, kind in ((RESULTS, stat.S_ISDIR), (LOCK, stat.S_ISREG)):
            p = os.path.join(self.path, name)
            try:
                mode = os.lstat(p).st_mode
            except FileNotFoundError:
                continue
            if stat.S_ISLNK(mode):
                raise StoreError(f"{p} is a symbolic link; a store's parts are never followed: "
                                 "nothing was written, moved or deleted (remove the link; its "
                                 "target is untouched)")
            if not kind(mode):
                want = "a folder" if name == RESULTS else "a regular file"
                raise StoreError(f"{p} is not {want}; nothing was written, moved or deleted "
                                 "(remove it, then rerun)")

    def _wipe(self) -> None:
        """--force: delete the manifest (intact or not), its set-aside copies and the files of
        ``results/`` that the store wrote (by name: chunks, set-aside damaged chunks, the
        journal, temporary files). Links are removed, never followed; anything else is left
        alone, ``.unexplained-`` files too (sleighsync 0.1.0 set aside files of any name)."""
        for f in os.listdir(self.path):
            if f == MANIFEST or f.startswith((DAMAGED + MANIFEST, REPLACED + MANIFEST)):
                os.unlink(os.path.join(self.path, f))
        if os.path.isdir(self.results):
            for f in os.listdir(self.results):
                p = os.path.join(self.results, f)
                ours = CHUNK_RE.match(f) or f == JOURNAL or f.startswith((DAMAGED, TMP_PREFIX))
                if ours and not os.path.isdir(p):
                    os.unlink(p)
                elif ours and not f.startswith(DAMAGED):  # a folder where a chunk goes: kept,
                    set_aside(self.results, f, DAMAGED)  # out of the chunk's way

    def _check_chunks_belong(self, scan: Scan) -> None:
        """Refuse a manifest that none of the chunk files agrees with (edited or replaced)."""
        if not scan.verified and scan.foreign:
            raise StoreError(
                f"{self.manifest_path} names sweep {self.manifest['spec_digest'][:12]}... but "
                f"its chunk files belong to {', '.join(d[:12] + '...' for d in scan.foreign)}: "
                f"the manifest was edited or replaced; `sleighsync sweep-repair {self.path}` "
                "rebuilds it from the chunks, --force discards them")

    # -- the lock and dead writers' files ------------------------------------------------
    def _lock(self) -> None:
        fd = os.open(os.path.join(self.path, LOCK),
                     os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK, 0o644)
        deadline = time.monotonic() + 0.5  # a reader removing dead files holds it a moment
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    os.close(fd)
                    raise StoreError(f"another sweep is writing to {self.path}") from None
                time.sleep(0.02)
        self._lock_fd = fd

    def close(self) -> None:
        """Release the writer's lock (if held). Idempotent."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _temps(self) -> list[str]:
        return [os.path.join(d, f) for d in (self.path, self.results) if os.path.isdir(d)
                for f in os.listdir(d) if f.startswith((TMP_PREFIX, MARKER + ".tmp-"))]

    def _remove_temps(self, paths: list[str] | None = None) -> list[str]:
        gone = []
        for p in self._temps() if paths is None else paths:
            try:
                os.unlink(p)
                gone.append(p)
            except FileNotFoundError:  # its writer finished after all
                pass
            except OSError:  # a read-only store: leave it, reading does not need it gone
                pass
        return gone

    def remove_dead_temps(self) -> list[str]:
        """Delete temporary files left by writers that died, if no writer holds the lock now
        (a live writer's are left alone). Returns the deleted paths."""
        temps = self._temps()
        if not temps:
            return []
        try:
            lock = open_part(os.path.join(self.path, LOCK))
        except FileNotFoundError:  # no writer ever locked this folder: the files are not new
            return self._remove_temps(temps)
        except PartError as exc:
            raise StoreError(f"{os.path.join(self.path, LOCK)}: {exc}; remove it (no sweep can "
                             "write to this store until then)") from None
        with lock:
            try:
                fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:  # a live writer holds it
                return []
            return self._remove_temps(temps)  # listed before the lock: their writers are dead

    # -- chunks --------------------------------------------------------------------------
    @property
    def spec(self) -> SweepSpec:
        """The store's sweep spec, read from the manifest (once)."""
        if self._spec is None:
            self._spec = SweepSpec.from_dict(self.manifest["spec"], source=self.manifest_path)
        return self._spec

    @property
    def expect(self) -> Expect:
        """What the chunk files must be (:class:`~sleighsync.sweep.chunks.Expect`): the spec's
        digest, its task ranges and the result columns (computed once)."""
        if self._expect is None:
            self._expect = Expect.of(self.spec, Tasks(self.spec).schema())
        return self._expect

    def chunk_path(self, chunk: int) -> str:
        """The path of the file of ``chunk`` in ``results/``."""
        return os.path.join(self.results, chunk_name(chunk, self.expect.n_chunks))

    def scan(self, *, records: dict[str, Any] | None = None, keep: bool = False) -> Scan:
        """Verify every file of ``results/`` against this store's sweep; ``records`` (default:
        the manifest's and the journal's) give the SHA-256 each file had when written."""
        if records is None:
            records = {**(self.manifest.get("chunks") or {}),
                       **read_journal(self.results, self.expect.journal_bytes)}
        return scan_results(self.results, self.expect, records, keep=keep)

    def done_chunks(self) -> set[int]:
        """Chunks whose file verifies (a writer's view is kept current as it writes)."""
        if self._lock_fd is not None:
            return set(self.records)
        return set(self.scan().verified)

    def clean(self, scan: Scan) -> list[tuple[str, str, str]]:
        """Writer only: set aside the failed chunk files (``.damaged-``, to be recomputed), the
        chunk-named files no task range explains (``.unexplained-``) and a journal that is not a
        regular file of its size; nothing is deleted, and files of other names (not the
        store's) are left where they are. Returns ``(file, why, new name)`` of each set aside."""
        out = [(name, str(exc), set_aside(self.results, name, DAMAGED))
               for name, exc in sorted(scan.failed.items())]
        out += [(name, "no chunk of this sweep has this name",
                 set_aside(self.results, name, UNEXPLAINED))
                for name in scan.unexplained if CHUNK_RE.match(name)]
        try:
            open_part(os.path.join(self.results, JOURNAL), self.expect.journal_bytes).close()
        except FileNotFoundError:
            pass
        except PartError as exc:
            out.append((JOURNAL, str(exc), set_aside(self.results, JOURNAL, DAMAGED)))
        return out

    def write_chunk(self, chunk: int, df: pd.DataFrame, schema: pa.Schema) -> None:
        """Writer only: store the rows ``df`` of ``chunk`` (with the Arrow ``schema``) as its
        verified chunk file, atomically, with the sweep's identity and checksums
        (:func:`~sleighsync.sweep.chunks.write_chunk_file`), and record it for the manifest."""
        table = pa.Table.from_pandas(df, schema=schema, preserve_index=False)
        path = self.chunk_path(chunk)
        try:
            self.records[chunk] = write_chunk_file(
                path, table, spec_digest=self.spec.digest,
                spec_json=json.dumps(self.spec.to_dict()), chunk=chunk,
                tasks=self.expect.tasks(chunk), package_version=package_version(),
                journal=self.results)
        except OSError as exc:
            raise self._kept(exc, path) from exc

    def _kept(self, exc: OSError, path: str) -> OSError:
        """``exc`` (a full disk, a read-only mount, ...) as one line naming ``path`` and saying
        what is kept: every finished chunk, which ``--resume`` does not compute again."""
        why = exc.strerror or (str(exc).splitlines() or [type(exc).__name__])[0]
        return OSError(exc.errno, f"{why}; the {len(self.records)} finished chunk(s) in "
                                  f"{self.path} are kept and `sleighsync sweep --resume --out "
                                  f"{self.path}` continues", path)

    # -- manifest ------------------------------------------------------------------------
    def new_run(self, chunks_before: int) -> dict[str, Any]:
        """Writer only: a new entry in the manifest's ``runs`` (kept current by the caller)."""
        entry = {"started": now(), "package_version": package_version(),
                 "engine_digest": engine_digest(), "chunks_before": chunks_before,
                 "chunks_computed": 0}
        self.manifest.setdefault("runs", []).append(entry)
        return entry

    def sync_manifest(self, **updates: Any) -> None:
        """Record the verified chunks, apply ``updates``, write atomically (writer only)."""
        self.manifest.update(updates)
        done = sorted(self.records)
        self.manifest["finished_chunks"] = done
        self.manifest["chunks"] = {str(c): self.records[c] for c in done}
        self.manifest["complete"] = len(done) == self.manifest["n_chunks"]
        self.manifest["updated"] = now()
        text = json.dumps(self.manifest, indent=1)

        def write(tmp: str) -> None:
            with open(tmp, "w") as fh:
                fh.write(text + "\n")

        try:
            write_atomic(self.manifest_path, write)
            clear_journal(self.results)  # the manifest holds every record now
        except OSError as exc:
            raise self._kept(exc, self.manifest_path) from exc

    # -- reading -------------------------------------------------------------------------
    def read_table(self, *, verified_only: bool = False) -> pd.DataFrame:
        """Every verified row, sorted by task; ``attrs``: ``complete`` (every chunk verified),
        ``n_chunks_verified``, ``failed`` (the chunk files that fail, by name), ``missing``
        (chunks the manifest records as finished whose file is gone), ``versions`` (verified
        chunks by package version), ``problems`` (one line per failed, missing or unexplained
        file).

        A chunk file that fails verification raises :class:`StoreError` naming it and what
        failed, unless ``verified_only``. Files no task range explains are ignored (and
        reported in ``problems`` and on stderr).
        """
        scan = self.scan(keep=True)
        self._check_chunks_belong(scan)
        missing = self.missing(scan)
        problems = scan.problems(self.results) + [
            f"{self.chunk_path(c)}: recorded as finished in {self.manifest_path}, but missing; "
            f"`sleighsync sweep --resume --out {self.path}` recomputes it" for c in missing]
        if scan.failed and not verified_only:
            name, exc = sorted(scan.failed.items())[0]
            more = f" ({len(scan.failed)} chunk files fail)" if len(scan.failed) > 1 else ""
            raise StoreError(f"{os.path.join(self.results, name)}: {exc}{more}; `sleighsync "
                             f"sweep --resume --out {self.path}` sets it aside and recomputes "
                             "it, `verified_only` reads the verified rows alone")
        for name in scan.unexplained:
            print(f"sleighsync: warning: {os.path.join(self.results, name)}: no chunk of this "
                  "sweep has this name; ignored", file=sys.stderr)
        if scan.tables:
            df = table_rows(scan.tables[c] for c in sorted(scan.tables)).to_pandas()
        else:
            df = pd.DataFrame({c: [] for c in self.expect_columns()})
        df.attrs["complete"] = len(scan.verified) == self.expect.n_chunks and not scan.failed
        df.attrs["n_chunks_verified"] = len(scan.verified)
        df.attrs["missing"] = missing
        df.attrs["failed"] = sorted(scan.failed)
        df.attrs["versions"] = dict(collections.Counter(
            str(r.get("package_version")) for r in scan.verified.values()))
        df.attrs["problems"] = problems
        return df

    def expect_columns(self) -> list[str]:
        """The names of the result columns, in order."""
        return [name for name, _ in self.expect.columns]


def load_sweep(path: str | os.PathLike, *, verified_only: bool = False,
               as_xarray: bool = False) -> pd.DataFrame | Any:
    """Read a sweep store: one row per finished trajectory, sorted by task; every chunk verified.

    With ``as_xarray=True`` the same rows as an ``xarray.Dataset`` (:func:`sweep_dataset`): the
    spec's axes as dimensions, per-sleigh fields along ``sleigh``.

    ``df.attrs["spec"]`` is the canonical spec dict (``SweepSpec.from_dict`` rebuilds it),
    ``df.attrs["complete"]`` whether every chunk is there and verified, ``df.attrs["n_tasks"]``
    the total, ``df.attrs["problems"]`` one line per chunk file that failed, chunk recorded as
    finished but missing, or file that no task range explains. A chunk that fails verification
    (another chunk's or another sweep's file, a changed byte) or is missing raises
    :class:`StoreError` naming the file and what failed; with ``verified_only=True`` the
    verified rows are returned instead (``complete`` then False).
    """
    store = SweepStore.open(path)
    df = store.read_table(verified_only=verified_only)
    if df.attrs["missing"] and not verified_only:
        n = len(df.attrs["missing"])
        more = f" ({n} chunks are missing)" if n > 1 else ""
        raise StoreError(f"{df.attrs['problems'][-n]}{more}; `verified_only` reads the "
                         "verified rows alone")
    df.attrs["spec"] = store.manifest["spec"]
    df.attrs["n_tasks"] = store.manifest["n_tasks"]
    return sweep_dataset(df) if as_xarray else df


def sweep_dataset(df: pd.DataFrame) -> Any:
    """A sweep's table (:func:`load_sweep`) as an ``xarray.Dataset``: one dimension per axis of
    its spec in the spec's order (a grid axis by its values, ``dphi``; a random axis by its
    draw, ``theta0_draw``, with the drawn values as coordinates: ``theta0`` along ``sleigh``),
    per-sleigh fields along ``sleigh``, CF units and names. An axis that the ones before it fix
    (the second axis of a ``zip`` spec) is a coordinate along them; where the rows do not form
    a full grid (missing chunks read with ``verified_only``) they run along ``run``.
    Attributes: the spec (JSON), ``n_tasks`` and ``complete``."""
    from ..metadata import summary_dataset

    spec = df.attrs.get("spec") or {}
    cols = list(df.columns)
    end = cols.index("n_sleighs") if "n_sleighs" in cols else len(cols)
    inputs = cols[1:end] if cols and cols[0] == "task" else cols[:end]
    keys = [f"{name}_draw" if ax.get("kind") == "random" else name
            for name, ax in spec.get("axes", {}).items()]
    first = [k for k in keys if k in inputs]
    inputs = first + [c for c in inputs if c not in first]
    if df["n_sleighs"].nunique() > 1:
        inputs.append("n_sleighs")
    n_max = int(df["n_sleighs"].max()) if len(df) else 1
    ds = summary_dataset(df.drop(columns=[c for c in ("task",) if c in df]), inputs, n_max)
    ds.attrs.update(spec=json.dumps(spec, sort_keys=True), n_tasks=int(df.attrs.get(
        "n_tasks", len(df))), complete=int(bool(df.attrs.get("complete", True))))
    return ds
