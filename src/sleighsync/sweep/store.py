"""The result store: ``DIR/manifest.json`` plus ``DIR/results/chunk-NNNNNN.parquet``.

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

import datetime as _dt
import fcntl
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from typing import Any, Self

import pandas as pd
import pyarrow as pa

from .._io import PROBE_PREFIX, TMP_PREFIX, write_atomic
from .canonical import spec_difference
from .chunks import (
    CHUNK_RE,
    DAMAGED,
    UNEXPLAINED,
    Expect,
    Scan,
    chunk_name,
    clear_journal,
    read_journal,
    scan_results,
    set_aside,
    spec_from_chunks,
    table_rows,
    write_chunk_file,
)
from .spec import SpecError, SweepSpec
from .tasks import Tasks

FORMAT = "sleighsync-sweep/2"
LEGACY_FORMAT = "sleighsync-sweep/1"  # chunks without identity or checksum
MANIFEST = "manifest.json"
RESULTS = "results"
LOCK = ".lock"
MISSING = "missing"
LEGACY = "legacy"
REPLACED = ".replaced-"  # prefix of an intact manifest that repair replaced (older, contradicted)

__all__ = ["CHUNK_RE", "FORMAT", "MANIFEST", "RESULTS", "StoreError", "SweepStore", "load_sweep",
           "read_manifest"]


def package_version() -> str:
    """The installed sleighsync version (``sleighsync.__version__``)."""
    from .. import __version__  # late: this module is imported while the package initialises

    return __version__


def now() -> str:
    """The current UTC time, ISO 8601 to the second (e.g. ``2026-01-31T12:00:00+00:00``)."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def git_revision() -> str | None:
    """The git commit of the package's source tree (``+dirty`` if modified), or None."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the package
    try:
        rev = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], check=False,
                             capture_output=True, text=True, timeout=10)
        if rev.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", here, "status", "--porcelain", "--", "."], check=False,
                               capture_output=True, text=True, timeout=10)
        return rev.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def platform_info() -> dict[str, Any]:
    """Where the sweep runs, for the manifest: Python, platform, machine, host name, CPU count and
    the versions of numpy, numba, pandas and pyarrow."""
    import numba
    import numpy

    return {"python": sys.version.split()[0], "platform": platform.platform(),
            "machine": platform.machine(), "node": platform.node(),
            "cpu_count": os.cpu_count(), "numpy": numpy.__version__, "numba": numba.__version__,
            "pandas": pd.__version__, "pyarrow": pa.__version__}


class StoreError(ValueError):
    """A store that cannot be used as asked (one-line message)."""


def read_manifest(path: str) -> tuple[dict[str, Any] | None, SweepSpec | None, str | None]:
    """``(manifest, its spec, None)`` for an intact manifest in store ``path``, else
    ``(manifest or None, None, what is wrong)``: ``MISSING``, ``LEGACY`` (an older format, the
    manifest dict is returned) or a description (empty, not JSON, no spec, a spec that does not
    match its digest, ...)."""
    mp = os.path.join(path, MANIFEST)
    try:
        with open(mp, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        return None, None, MISSING
    except OSError as exc:
        return None, None, f"unreadable ({exc.strerror})"
    if not raw.strip():
        return None, None, "empty"
    try:
        m = json.loads(raw)
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError is a ValueError
        return None, None, f"not valid JSON ({str(exc)[:80]})"
    if not isinstance(m, dict):
        return None, None, f"not a JSON object (a {type(m).__name__})"
    if m.get("format") == LEGACY_FORMAT:
        return m, None, LEGACY
    if m.get("format") != FORMAT:
        return None, None, f"not a {FORMAT} manifest (format {str(m.get('format'))[:40]!r})"
    if "spec" not in m:
        return None, None, "it holds no `spec`"
    if not isinstance(m["spec"], dict):
        return None, None, f"its `spec` must be a table, got a {type(m['spec']).__name__}"
    try:
        spec = SweepSpec.from_dict(m["spec"])
    except (SpecError, TypeError) as exc:
        return None, None, f"its spec is invalid ({exc})"
    if m.get("spec_digest") != spec.digest:
        return None, None, "its `spec_digest` does not match its spec (edited or damaged)"
    for key, want in (("n_tasks", spec.n_tasks), ("n_chunks", spec.n_chunks),
                      ("chunk_size", spec.chunk_size)):
        if m.get(key) != want:
            return None, None, f"its `{key}` = {str(m.get(key))[:20]} disagrees with its spec " \
                               f"({want})"
    for key, kind in (("runs", list), ("chunk_seconds", dict), ("chunks", dict)):
        if not isinstance(m.setdefault(key, kind()), kind):
            return None, None, f"its `{key}` must be a {'list' if kind is list else 'table'}"
    return m, spec, None


def _damaged(path: str, problem: str) -> StoreError:
    """The error for a store whose manifest is missing, damaged or of the older format."""
    mp = os.path.join(path, MANIFEST)
    repair = f"`sleighsync sweep-repair {path}`"
    if problem == MISSING:
        if SweepStore.exists(path):  # chunk files without a manifest
            return StoreError(f"{path} has no {MANIFEST} (it was lost); {repair} rebuilds it "
                              "from the chunks")
        if os.path.exists(os.path.join(path, LOCK)):
            return StoreError(f"{path} holds no results: a sweep started there stopped before "
                              "its first chunk; rerun `sleighsync sweep SPEC.toml --out "
                              f"{path}`")
        return StoreError(f"{path} is not a sweep store (no {MANIFEST})")
    if problem == LEGACY:
        return StoreError(f"{path} was written by an older sleighsync ({LEGACY_FORMAT}: chunks "
                          f"without checksums); {repair} checks its chunks and upgrades it")
    return StoreError(f"{mp} is damaged: {problem}; {repair} rebuilds it from the spec and the "
                      "chunks")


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
        """Open an existing store for reading: the manifest must be intact (its spec digest
        included); temporary files of dead writers are removed (never a live writer's)."""
        store = cls(path)
        if not os.path.isdir(store.path):
            raise StoreError(f"sweep store not found: {store.path}")
        store.remove_dead_temps()
        manifest, spec, problem = read_manifest(store.path)
        if problem is not None:
            raise _damaged(store.path, problem)
        store.manifest, store._spec = manifest, spec  # type: ignore[assignment]
        return store

    @classmethod
    def exists(cls, path: str | os.PathLike) -> bool:
        """True if ``path`` holds a store: a manifest (intact or not), or chunk files."""
        path = os.fspath(path)
        if os.path.isfile(os.path.join(path, MANIFEST)):
            return True
        results = os.path.join(path, RESULTS)
        return os.path.isdir(results) and any(CHUNK_RE.match(f) for f in os.listdir(results))

    @classmethod
    def stored_spec(cls, path: str | os.PathLike) -> SweepSpec:
        """The spec of the store ``path``: its manifest's, or, when the manifest is missing or
        damaged, the one its chunks carry (all of them the same)."""
        path = os.fspath(path)
        manifest, spec, problem = read_manifest(path)
        if spec is not None:
            return spec
        if problem == LEGACY:
            raise _damaged(path, problem)
        spec, why = spec_from_chunks(os.path.join(path, RESULTS))
        if spec is None:
            raise StoreError(f"{path}: no spec to resume: the manifest is "
                             f"{'missing' if problem == MISSING else 'damaged'} and {why}; "
                             "give SPEC.toml")
        return spec

    @classmethod
    def prepare(cls, path: str | os.PathLike, spec: SweepSpec, n_chunks: int | None = None,
                columns: list[str] | None = None, *, force: bool = False
                ) -> tuple[SweepStore, bool]:
        """Lock ``path`` and make it a store for ``spec``; returns ``(store, resumed)``.

        A store of the same spec is resumed: its chunks are verified, failed ones set aside to
        be recomputed. A different spec is refused unless ``force`` (which deletes the old
        manifest and results, and nothing else). A store whose manifest is missing or damaged
        is rebuilt from ``spec`` and the chunks that verify against it (refused when they belong
        to another sweep); one whose creation was killed starts afresh. A directory that exists
        and is not a store must be empty. The folder's parent must exist.
        """
        store = cls(path)
        store._spec = spec
        schema = Tasks(spec).schema()
        if (n_chunks is not None and n_chunks != spec.n_chunks) or \
                (columns is not None and list(columns) != schema.names):
            raise ValueError("`n_chunks` / `columns` disagree with the spec")
        store._expect = Expect.of(spec.digest, spec.n_tasks, spec.chunk_size, schema)
        if os.path.exists(store.path) and not os.path.isdir(store.path):
            raise StoreError(f"--out {store.path} exists and is not a directory")
        try:
            os.mkdir(store.path)
        except FileExistsError:
            pass
        except FileNotFoundError:
            parent = os.path.dirname(os.path.abspath(store.path))
            raise StoreError(f"--out: folder {parent!r} does not exist; create it first") \
                from None
        store._lock()
        try:
            resumed = store._take(spec, schema, force)
        except BaseException:
            store.close()
            raise
        return store, resumed

    def _take(self, spec: SweepSpec, schema: pa.Schema, force: bool) -> bool:
        """Make the locked folder this sweep's store (see :meth:`prepare`); True if resumed."""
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
        elif problem == LEGACY:
            raise StoreError(f"{self.path} was written by an older sleighsync ({LEGACY_FORMAT}:"
                             f" chunks without checksums); `sleighsync sweep-repair {self.path}`"
                             " checks its chunks and upgrades it, --force discards them")
        elif problem != MISSING or self._has_results():
            # a store whose manifest was lost or damaged: its chunks say whether they are ours
            scan = self.scan()
            if not scan.verified and scan.foreign:
                raise StoreError(
                    f"{self.path} holds chunks of another sweep (spec digest "
                    f"{sorted(scan.foreign)[0][:12]}...) and no intact {MANIFEST}; "
                    f"`sleighsync sweep-repair {self.path}` rebuilds the store from its chunks, "
                    "--force discards them")
            if problem != MISSING:
                aside = set_aside(self.path, MANIFEST, DAMAGED)
                what = f"damaged ({problem}; kept as {aside})"
            else:
                what = "missing"
            print(f"sleighsync: warning: {self.manifest_path} was {what}; rebuilt from the spec "
                  f"and {len(scan.verified)} verified chunk file(s)", file=sys.stderr)
            resumed = bool(scan.verified)
        else:
            others = self._foreign_entries()
            if others:
                raise StoreError(f"--out {self.path} exists, is not empty and is not a sweep "
                                 f"store ({others[0]!r}); choose an empty or new directory")
        if not resumed or not self.manifest:
            self.manifest = self._new_manifest(spec, schema)
        os.makedirs(self.results, exist_ok=True)
        self.clean(scan)
        self.records = dict(scan.verified)
        self.sync_manifest()
        return resumed

    def _new_manifest(self, spec: SweepSpec, schema: pa.Schema) -> dict[str, Any]:
        return {"format": FORMAT, "spec": spec.to_dict(), "spec_digest": spec.digest,
                "spec_source": spec.source or None, "package_version": package_version(),
                "git_revision": git_revision(), "platform": platform_info(),
                "n_tasks": spec.n_tasks, "n_chunks": spec.n_chunks,
                "chunk_size": spec.chunk_size, "columns": schema.names, "created": now(),
                "updated": now(), "complete": False, "finished_chunks": [], "runs": [],
                "chunk_seconds": {}, "chunks": {}}

    def _has_results(self) -> bool:
        """True if ``results/`` holds anything but temporary or hidden files."""
        return os.path.isdir(self.results) and any(
            not f.startswith(".") for f in os.listdir(self.results))

    def _foreign_entries(self) -> list[str]:
        """Entries of the folder that no sweep wrote (when there is no manifest)."""
        ours = (LOCK, RESULTS, MANIFEST)
        return sorted(f for f in os.listdir(self.path) if f not in ours
                      and not f.startswith((TMP_PREFIX, PROBE_PREFIX, DAMAGED + MANIFEST,
                                            REPLACED + MANIFEST)))

    def _wipe(self) -> None:
        """--force: delete the manifest (intact or not), its set-aside copies and results/."""
        for f in os.listdir(self.path):
            if f == MANIFEST or f.startswith((DAMAGED + MANIFEST, REPLACED + MANIFEST)):
                os.unlink(os.path.join(self.path, f))
        shutil.rmtree(self.results, ignore_errors=True)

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
        fd = os.open(os.path.join(self.path, LOCK), os.O_RDWR | os.O_CREAT, 0o644)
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
                for f in os.listdir(d) if f.startswith(TMP_PREFIX)]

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
            fd = os.open(os.path.join(self.path, LOCK), os.O_RDONLY)
        except FileNotFoundError:  # no writer ever locked this folder: the files are not new
            return self._remove_temps(temps)
        except OSError:
            return []
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # a live writer holds it
            os.close(fd)
            return []
        try:
            return self._remove_temps(temps)  # listed before the lock: their writers are dead
        finally:
            os.close(fd)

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
            spec = self.spec
            self._expect = Expect.of(spec.digest, spec.n_tasks, spec.chunk_size,
                                     Tasks(spec).schema())
        return self._expect

    def chunk_path(self, chunk: int) -> str:
        """The path of the file of ``chunk`` in ``results/``."""
        return os.path.join(self.results, chunk_name(chunk, self.expect.n_chunks))

    def scan(self, *, records: dict[str, Any] | None = None, keep: bool = False) -> Scan:
        """Verify every file of ``results/`` against this store's sweep; ``records`` (default:
        the manifest's and the journal's) give the SHA-256 each file had when written."""
        if records is None:
            records = {**(self.manifest.get("chunks") or {}), **read_journal(self.results)}
        return scan_results(self.results, self.expect, records, keep=keep)

    def done_chunks(self) -> set[int]:
        """Chunks whose file verifies (a writer's view is kept current as it writes)."""
        if self._lock_fd is not None:
            return set(self.records)
        return set(self.scan().verified)

    def clean(self, scan: Scan) -> None:
        """Writer only: set aside the failed chunk files (``.damaged-``, to be recomputed) and
        the files no task range explains (``.unexplained-``); nothing is deleted."""
        for name, exc in sorted(scan.failed.items()):
            aside = set_aside(self.results, name, DAMAGED)
            print(f"sleighsync: warning: {os.path.join(self.results, name)}: {exc}; set aside "
                  f"as {aside} and recomputed", file=sys.stderr)
        for name in scan.unexplained:
            aside = set_aside(self.results, name, UNEXPLAINED)
            print(f"sleighsync: warning: {os.path.join(self.results, name)}: no chunk of this "
                  f"sweep has this name; set aside as {aside}", file=sys.stderr)

    def write_chunk(self, chunk: int, df: pd.DataFrame, schema: pa.Schema) -> None:
        """Writer only: store the rows ``df`` of ``chunk`` (with the Arrow ``schema``) as its
        verified chunk file, atomically, with the sweep's identity and checksums
        (:func:`~sleighsync.sweep.chunks.write_chunk_file`), and record it for the manifest."""
        table = pa.Table.from_pandas(df, schema=schema, preserve_index=False)
        self.records[chunk] = write_chunk_file(
            self.chunk_path(chunk), table, spec_digest=self.spec.digest,
            spec_json=json.dumps(self.spec.to_dict()), chunk=chunk,
            tasks=self.expect.tasks(chunk), package_version=package_version(),
            journal=self.results)

    # -- manifest ------------------------------------------------------------------------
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

        write_atomic(self.manifest_path, write)
        clear_journal(self.results)  # the manifest holds every record now

    # -- reading -------------------------------------------------------------------------
    def read_table(self, *, verified_only: bool = False) -> pd.DataFrame:
        """Every verified row, sorted by task; ``attrs``: ``complete`` (every chunk verified),
        ``n_chunks_verified``, ``problems`` (one line per failed or unexplained file).

        A chunk file that fails verification raises :class:`StoreError` naming it and what
        failed, unless ``verified_only``. Files no task range explains are ignored (and
        reported in ``problems`` and on stderr).
        """
        scan = self.scan(keep=True)
        self._check_chunks_belong(scan)
        problems = scan.problems(self.results)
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
        df.attrs["problems"] = problems
        return df

    def expect_columns(self) -> list[str]:
        """The names of the result columns, in order."""
        return [name for name, _ in self.expect.columns]


def load_sweep(path: str | os.PathLike, *, verified_only: bool = False) -> pd.DataFrame:
    """Read a sweep store: one row per finished trajectory, sorted by task; every chunk verified.

    ``df.attrs["spec"]`` is the canonical spec dict (``SweepSpec.from_dict`` rebuilds it),
    ``df.attrs["complete"]`` whether every chunk is there and verified, ``df.attrs["n_tasks"]``
    the total, ``df.attrs["problems"]`` one line per chunk file that failed (or file that no
    task range explains). A chunk that fails verification (another chunk's or another sweep's
    file, a changed byte) raises :class:`StoreError` naming the file and what failed; with
    ``verified_only=True`` the verified rows are returned instead (``complete`` then False).
    """
    store = SweepStore.open(path)
    df = store.read_table(verified_only=verified_only)
    df.attrs["spec"] = store.manifest["spec"]
    df.attrs["n_tasks"] = store.manifest["n_tasks"]
    return df
