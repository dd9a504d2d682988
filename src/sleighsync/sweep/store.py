"""The result store: ``DIR/manifest.json`` plus ``DIR/results/chunk-NNNNNN.parquet``.

The chunk files are the truth: a chunk is done exactly when its file exists, and every file is
whole, because it is written to a hidden temporary file in ``results/``, fsynced and renamed
(readers such as ``pandas.read_parquet(DIR + "/results")`` skip names starting with ``.``).
The manifest records the spec, the package version, the git revision, the platform, timings
and the list of finished chunks; it is rewritten atomically the same way. ``DIR/.lock`` holds
an exclusive ``flock`` while a sweep writes, so two sweeps never write to one store (the
kernel drops the lock when the process dies, even by SIGKILL).
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import json
import os
import platform
import re
import shutil
import subprocess
import sys
from typing import Any, Self

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from .._io import TMP_PREFIX, write_atomic
from .spec import SweepSpec, spec_difference

FORMAT = "sleighsync-sweep/1"
MANIFEST = "manifest.json"
RESULTS = "results"
CHUNK_RE = re.compile(r"^chunk-(\d+)\.parquet$")


def package_version() -> str:
    from .. import __version__  # late: this module is imported while the package initialises

    return __version__


def now() -> str:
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
    import numba
    import numpy

    return {"python": sys.version.split()[0], "platform": platform.platform(),
            "machine": platform.machine(), "node": platform.node(),
            "cpu_count": os.cpu_count(), "numpy": numpy.__version__, "numba": numba.__version__,
            "pandas": pd.__version__, "pyarrow": pa.__version__}


class StoreError(ValueError):
    """A store that cannot be used as asked (one-line message)."""


class SweepStore:
    """One sweep's directory. Open with :meth:`open` (read) or :meth:`prepare` (write)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = os.fspath(path)
        self.results = os.path.join(self.path, RESULTS)
        self.manifest_path = os.path.join(self.path, MANIFEST)
        self.manifest: dict[str, Any] = {}
        self._lock_fd: int | None = None

    # -- opening -------------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | os.PathLike) -> SweepStore:
        """Open an existing store for reading."""
        store = cls(path)
        if not os.path.isdir(store.path):
            raise StoreError(f"sweep store not found: {store.path}")
        if not os.path.isfile(store.manifest_path):
            raise StoreError(f"{store.path} is not a sweep store (no {MANIFEST})")
        try:
            with open(store.manifest_path) as fh:
                store.manifest = json.load(fh)
        except (OSError, json.JSONDecodeError) as exc:
            raise StoreError(f"{store.manifest_path}: unreadable manifest: {exc}") from None
        if not isinstance(store.manifest, dict) or store.manifest.get("format") != FORMAT:
            raise StoreError(f"{store.manifest_path}: not a {FORMAT} manifest")
        return store

    @classmethod
    def exists(cls, path: str | os.PathLike) -> bool:
        return os.path.isfile(os.path.join(os.fspath(path), MANIFEST))

    @classmethod
    def prepare(cls, path: str | os.PathLike, spec: SweepSpec, n_chunks: int, columns: list[str],
                *, force: bool = False) -> tuple[SweepStore, bool]:
        """Lock ``path`` and make it a store for ``spec``; returns ``(store, resumed)``.

        A store of the same spec is resumed; a different spec is refused unless ``force``
        (which deletes the old manifest and results, and nothing else). A directory that exists
        and is not a store must be empty.
        """
        store = cls(path)
        if os.path.exists(store.path) and not os.path.isdir(store.path):
            raise StoreError(f"--out {store.path} exists and is not a directory")
        os.makedirs(store.path, exist_ok=True)
        store._lock()
        try:
            resumed = False
            if cls.exists(store.path):
                old = cls.open(store.path).manifest
                diff = spec_difference(old.get("spec"), spec.to_dict())
                if diff and not force:
                    raise StoreError(f"{store.path} holds a different sweep ({diff}); use "
                                     f"another --out, or --force to discard its results")
                if diff or force:
                    os.unlink(store.manifest_path)
                    shutil.rmtree(store.results, ignore_errors=True)
                else:
                    store.manifest = old
                    resumed = True
            else:
                leftovers = [f for f in os.listdir(store.path) if f not in (".lock", RESULTS)]
                if leftovers or (os.path.isdir(store.results) and os.listdir(store.results)):
                    raise StoreError(f"--out {store.path} exists, is not empty and is not a "
                                     f"sweep store; choose an empty or new directory")
            os.makedirs(store.results, exist_ok=True)
            store.clean_partial()
            if not resumed:
                store.manifest = {
                    "format": FORMAT, "spec": spec.to_dict(), "spec_digest": spec.digest,
                    "spec_source": spec.source or None, "package_version": package_version(),
                    "git_revision": git_revision(), "platform": platform_info(),
                    "n_tasks": spec.n_tasks, "n_chunks": n_chunks,
                    "chunk_size": spec.chunk_size, "columns": columns, "created": now(),
                    "updated": now(), "complete": False, "finished_chunks": [], "runs": [],
                    "chunk_seconds": {},
                }
            store.sync_manifest()
        except BaseException:
            store.close()
            raise
        return store, resumed

    def _lock(self) -> None:
        fd = os.open(os.path.join(self.path, ".lock"), os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise StoreError(f"another sweep is writing to {self.path}") from None
        self._lock_fd = fd

    def close(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- chunks --------------------------------------------------------------------------
    def chunk_path(self, chunk: int) -> str:
        width = max(6, len(str(self.manifest.get("n_chunks", 1) - 1)))
        return os.path.join(self.results, f"chunk-{chunk:0{width}d}.parquet")

    def done_chunks(self) -> set[int]:
        """Chunks whose file exists (complete by construction)."""
        if not os.path.isdir(self.results):
            return set()
        return {int(m.group(1)) for f in os.listdir(self.results)
                if (m := CHUNK_RE.match(f))}

    def clean_partial(self) -> list[str]:
        """Delete temporary files left by a writer that was killed mid-write, and set aside
        chunk files damaged from outside (unreadable Parquet footer) so they are recomputed;
        they keep a hidden ``.damaged-`` name, which readers of ``results/`` skip."""
        gone = []
        for f in os.listdir(self.results):
            path = os.path.join(self.results, f)
            if f.startswith(TMP_PREFIX):
                os.unlink(path)
                gone.append(f)
            elif CHUNK_RE.match(f):
                try:
                    pq.read_metadata(path)
                except Exception:  # noqa: BLE001 - any unreadable file is damaged
                    os.replace(path, os.path.join(self.results, ".damaged-" + f))
                    print(f"sleighsync: warning: {path} is damaged; set aside as .damaged-{f} "
                          "and recomputed", file=sys.stderr)
                    gone.append(f)
        return gone

    def write_chunk(self, chunk: int, df: pd.DataFrame, schema: pa.Schema) -> None:
        table = pa.Table.from_pandas(df, schema=schema, preserve_index=False)
        write_atomic(self.chunk_path(chunk), lambda tmp: pq.write_table(table, tmp))

    # -- manifest ------------------------------------------------------------------------
    def sync_manifest(self, **updates: Any) -> None:
        """Refresh the finished-chunk list from the files, apply ``updates``, write atomically."""
        self.manifest.update(updates)
        done = sorted(self.done_chunks())
        self.manifest["finished_chunks"] = done
        self.manifest["complete"] = len(done) == self.manifest["n_chunks"]
        self.manifest["updated"] = now()
        text = json.dumps(self.manifest, indent=1)

        def write(tmp: str) -> None:
            with open(tmp, "w") as fh:
                fh.write(text + "\n")

        write_atomic(self.manifest_path, write)

    @property
    def spec(self) -> SweepSpec:
        return SweepSpec.from_dict(self.manifest["spec"], source=self.manifest_path)

    def read_table(self) -> pd.DataFrame:
        """All finished rows, sorted by task."""
        files = sorted(os.path.join(self.results, f) for f in os.listdir(self.results)
                       if CHUNK_RE.match(f)) if os.path.isdir(self.results) else []
        if not files:
            cols = self.manifest.get("columns", [])
            return pd.DataFrame({c: [] for c in cols})
        df = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
        return df.sort_values("task", kind="stable").reset_index(drop=True)


def load_sweep(path: str | os.PathLike) -> pd.DataFrame:
    """Read a sweep store: one row per finished trajectory, sorted by task.

    ``df.attrs["spec"]`` is the canonical spec dict (``SweepSpec.from_dict`` rebuilds it),
    ``df.attrs["complete"]`` whether every chunk is done, ``df.attrs["n_tasks"]`` the total.
    """
    store = SweepStore.open(path)
    df = store.read_table()
    df.attrs["spec"] = store.manifest["spec"]
    df.attrs["complete"] = bool(store.manifest.get("complete")) and \
        len(store.done_chunks()) == store.manifest["n_chunks"]
    df.attrs["n_tasks"] = store.manifest["n_tasks"]
    return df
