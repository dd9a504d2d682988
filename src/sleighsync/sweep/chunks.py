"""Chunk files that prove what they are: identity and checksum in the Parquet metadata.

Every ``chunk-NNNNNN.parquet`` carries, in its key-value metadata,

``sleighsync``
    JSON: the format, the sweep's spec digest, the chunk index, its task range ``[start,
    stop)``, the row count, the package version, and ``content_sha256``: a SHA-256 over all of
    the above, the pandas metadata, the spec JSON, the schema (names and types) and every
    column's values;
``sleighsync.spec``
    the canonical spec JSON, whose SHA-256 is the spec digest (so a store can be rebuilt from
    its chunks alone).

A file cannot hold the hash of its own bytes, so the checksum is of what the file decodes to:
any changed byte of the data changes a decoded value (or makes the file unreadable), and a
changed byte of the metadata changes the identity or the checksum (column statistics, which
decoding ignores, are not written). The writer decodes the
temporary file it just wrote and checks it against the checksum before renaming it into place,
so the recorded checksum describes the file and not the memory it came from. The file's own
SHA-256 is recorded in the manifest too: where it still matches, a reader skips recomputing
the content checksum (the bytes are those verified when written); where it does not, the file
has changed since, and fails even if its values are intact.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import stat
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .._io import write_atomic
from ..limits import fmt_bytes

CHUNK_FORMAT = "sleighsync-chunk/1"
META_KEY = b"sleighsync"
SPEC_KEY = b"sleighsync.spec"
CHUNK_RE = re.compile(r"^chunk-(\d+)\.parquet$")
DAMAGED = ".damaged-"  # prefix of a chunk file set aside (hidden: Parquet readers skip it)
UNEXPLAINED = ".unexplained-"  # prefix of a chunk-named file no task range explains, set aside
IDENTITY_KEYS = ("format", "spec_digest", "chunk", "tasks", "rows", "package_version")
# the largest a chunk file can be: per cell far more than a float or a status string takes, plus
# its metadata (the spec JSON is in it twice, once base64-encoded in Arrow's schema) and footer
CELL_BYTES = 64
COLUMN_BYTES = 1024
FOOTER_BYTES = 2**20
JOURNAL_LINE_BYTES = 1024  # a journal line is about 250 bytes


class PartError(ValueError):
    """A file of a store that cannot be read as one: a symbolic link, not a regular file, larger
    than it can be, unreadable (the message says which)."""


def _kind(mode: int) -> str:
    return {stat.S_IFDIR: "directory", stat.S_IFIFO: "FIFO", stat.S_IFSOCK: "socket",
            stat.S_IFCHR: "character device", stat.S_IFBLK: "block device"}.get(
        stat.S_IFMT(mode), "special file")


def open_part(path: str, limit: int | None = None) -> Any:
    """Open the store file ``path`` for reading (binary), only if it is a regular file of at most
    ``limit`` bytes; else :class:`PartError`. A missing file raises ``FileNotFoundError``.

    ``lstat`` decides before anything is opened, so a symbolic link is never followed and a FIFO
    never opened; the open itself refuses links and cannot block (``O_NOFOLLOW | O_NONBLOCK``),
    for a file swapped in between.
    """
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise PartError(f"unreadable ({exc.strerror})") from None
    if stat.S_ISLNK(st.st_mode):
        raise PartError("a symbolic link, never followed")
    if not stat.S_ISREG(st.st_mode):
        raise PartError(f"not a regular file (a {_kind(st.st_mode)})")
    if limit is not None and st.st_size > limit:
        raise PartError(f"{fmt_bytes(st.st_size)}, more than the {fmt_bytes(limit)} it can be")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError as exc:
        raise PartError(f"unreadable ({exc.strerror})") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise PartError("replaced by a special file while it was opened")
    return os.fdopen(fd, "rb")


def read_part(path: str, limit: int) -> bytes:
    """The bytes of the store file ``path`` (:func:`open_part`), at most ``limit`` of them."""
    with open_part(path, limit) as fh:  # (read() would allocate all it is asked for)
        data = fh.read(min(limit, os.fstat(fh.fileno()).st_size) + 1)
    if len(data) > limit:
        raise PartError(f"grew beyond the {fmt_bytes(limit)} it can be while it was read")
    return data


class ChunkError(PartError):
    """A chunk file that fails verification; the message says what failed.

    ``foreign``: the spec digest it names when that is another sweep's.
    """

    def __init__(self, message: str, *, foreign: str | None = None) -> None:
        super().__init__(message)
        self.foreign = foreign


def chunk_name(chunk: int, n_chunks: int) -> str:
    """The file name of ``chunk`` in a sweep of ``n_chunks`` chunks (at least six digits)."""
    width = max(6, len(str(n_chunks - 1)))
    return f"chunk-{chunk:0{width}d}.parquet"


@dataclass(frozen=True)
class Expect:
    """What the chunks of one sweep must be: its spec digest, task ranges and columns."""

    spec_digest: str
    n_tasks: int
    chunk_size: int
    columns: tuple[tuple[str, str], ...]  # (name, Arrow type) in order
    max_bytes: int  # the largest a chunk file of this sweep can be

    @property
    def n_chunks(self) -> int:
        """The number of chunks (``n_tasks / chunk_size``, rounded up)."""
        return -(-self.n_tasks // self.chunk_size)

    def tasks(self, chunk: int) -> tuple[int, int]:
        """The task range ``(start, stop)`` of ``chunk`` (``stop`` excluded; the last chunk may be
        shorter)."""
        start = chunk * self.chunk_size
        return start, min(start + self.chunk_size, self.n_tasks)

    def chunk_of(self, name: str) -> int | None:
        """The chunk whose file name is ``name`` (exactly as this sweep names it), else None."""
        m = CHUNK_RE.match(name)
        if m is None:
            return None
        c = int(m.group(1))
        return c if c < self.n_chunks and name == chunk_name(c, self.n_chunks) else None

    @property
    def journal_bytes(self) -> int:
        """The largest the journal of this sweep can be (a line per chunk, twice over)."""
        return 2 * self.n_chunks * JOURNAL_LINE_BYTES + FOOTER_BYTES

    @classmethod
    def of(cls, spec: Any, schema: pa.Schema) -> Expect:
        """The expectation of the sweep ``spec`` (a :class:`~sleighsync.sweep.spec.SweepSpec`)
        whose columns are the names and Arrow types of ``schema``."""
        rows = min(spec.chunk_size, spec.n_tasks)
        spec_bytes = len(json.dumps(spec.to_dict()))
        max_bytes = rows * len(schema) * CELL_BYTES + len(schema) * COLUMN_BYTES \
            + 4 * spec_bytes + FOOTER_BYTES
        return cls(spec.digest, spec.n_tasks, spec.chunk_size,
                   tuple((f.name, str(f.type)) for f in schema), max_bytes)


# ------------------------------------------------------------------------------- the checksum
def content_digest(table: pa.Table, identity: Mapping[str, Any]) -> str:
    """SHA-256 of a chunk's identity, pandas metadata, spec JSON, schema and every value.

    Values are hashed as the reader sees them: integers as int64 and booleans as bytes (a null
    is refused), floats as float64 with every NaN and null as the one canonical NaN (pandas
    reads a null as NaN), strings as their JSON list.
    """
    h = hashlib.sha256()
    meta = table.schema.metadata or {}
    h.update(json.dumps({k: identity[k] for k in IDENTITY_KEYS}, sort_keys=True).encode())
    h.update(b"\0" + meta.get(b"pandas", b"") + b"\0" + meta.get(SPEC_KEY, b"") + b"\0")
    h.update(json.dumps([[f.name, str(f.type)] for f in table.schema]).encode())
    h.update(int(table.num_rows).to_bytes(8, "little"))
    for f, col in zip(table.schema, table.columns, strict=True):
        h.update(b"\0" + f.name.encode() + b"\0")
        if pa.types.is_integer(f.type):
            if col.null_count:
                raise ChunkError(f"integer column {f.name} holds nulls")
            h.update(np.ascontiguousarray(col.to_numpy(), dtype="<i8").tobytes())
        elif pa.types.is_floating(f.type):
            values = np.ascontiguousarray(col.to_numpy(), dtype="<f8")
            nan = np.isnan(values)
            if nan.any():
                values = np.where(nan, np.nan, values)
            h.update(values.tobytes())
        elif pa.types.is_boolean(f.type):
            if col.null_count:
                raise ChunkError(f"boolean column {f.name} holds nulls")
            h.update(np.ascontiguousarray(col.to_numpy(zero_copy_only=False),
                                          dtype=np.uint8).tobytes())
        elif pa.types.is_string(f.type) or pa.types.is_large_string(f.type):
            h.update(json.dumps(col.to_pylist()).encode())
        else:
            raise ChunkError(f"column {f.name} has the unexpected type {f.type}")
    return h.hexdigest()


def file_sha256(path: str) -> str:
    """The SHA-256 (hex) of the bytes of the file ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# ------------------------------------------------------------------------------- writing
def write_chunk_file(path: str, table: pa.Table, *, spec_digest: str, spec_json: str,
                     chunk: int, tasks: tuple[int, int], package_version: str,
                     journal: str | None = None) -> dict[str, Any]:
    """Write ``table`` as chunk ``chunk`` atomically, with its identity and checksum; returns
    the manifest record ``{rows, tasks, content_sha256, sha256}``.

    The temporary file is decoded again and must give the checksum before it is renamed into
    place, and its record is appended to the ``journal`` file (fsynced) before that: a chunk
    file is never there without a checksum of its values inside it and a record of its bytes
    beside it.
    """
    identity: dict[str, Any] = {"format": CHUNK_FORMAT, "spec_digest": spec_digest,
                                "chunk": chunk, "tasks": list(tasks), "rows": table.num_rows,
                                "package_version": package_version}
    if table.num_rows != tasks[1] - tasks[0]:
        raise ValueError(f"chunk {chunk}: {table.num_rows} rows for tasks {tasks[0]}-"
                         f"{tasks[1] - 1}")
    meta = dict(table.schema.metadata or {})
    meta[SPEC_KEY] = spec_json.encode()
    table = table.replace_schema_metadata(meta)
    identity["content_sha256"] = content_digest(table, identity)
    meta[META_KEY] = json.dumps(identity).encode()
    table = table.replace_schema_metadata(meta)
    record: dict[str, Any] = {}

    def write(tmp: str) -> None:
        # no column statistics: nothing in the file that the checksum does not cover (and
        # nothing for a filtering reader of the raw dataset to trust unchecked)
        pq.write_table(table, tmp, write_statistics=False)
        back = pq.ParquetFile(tmp).read()
        if content_digest(back, identity) != identity["content_sha256"]:
            raise RuntimeError(f"{path}: the chunk read back from {tmp} differs from the one "
                               "written (a failing disk, or a bug); nothing was stored")
        record.update(rows=table.num_rows, tasks=list(tasks),
                      content_sha256=identity["content_sha256"], sha256=file_sha256(tmp),
                      package_version=package_version)
        if journal is not None:
            append_journal(journal, chunk, record)

    write_atomic(path, write)
    return record


# ------------------------------------------------------------------------------- the journal
# The manifest is rewritten every few seconds; the journal holds the records of the chunks
# written since, each appended and fsynced before its chunk file is renamed into place. A crash
# can cut its last line, never lose the record of a visible file.
JOURNAL = ".journal"


def append_journal(folder: str, chunk: int, record: Mapping[str, Any]) -> None:
    """Append the manifest record of ``chunk`` as one JSON line to the journal in ``folder``,
    fsynced before it returns (never through a symbolic link, never into a FIFO)."""
    line = json.dumps({"chunk": chunk, **record}) + "\n"
    fd = os.open(os.path.join(folder, JOURNAL),
                 os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK, 0o644)
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise PartError(f"{os.path.join(folder, JOURNAL)} is not a regular file")
        os.write(fd, line.encode())
        os.fsync(fd)
    finally:
        os.close(fd)


def read_journal(folder: str, limit: int) -> dict[str, dict[str, Any]]:
    """Records by chunk (as manifest keys: ``"3"``); a later line wins, a cut one is skipped. A
    journal that is not a regular file of at most ``limit`` bytes gives none (the writer sets it
    aside): the records only spare recomputing checksums, they never make a chunk pass."""
    out: dict[str, dict[str, Any]] = {}
    try:
        lines = read_part(os.path.join(folder, JOURNAL), limit).decode().splitlines()
    except (OSError, PartError, UnicodeDecodeError):
        return out
    for line in lines:
        try:
            rec = json.loads(line)
            out[str(int(rec.pop("chunk")))] = rec
        except (ValueError, TypeError, KeyError, AttributeError):
            continue
    return out


def clear_journal(folder: str) -> None:
    """Empty the journal once the manifest holds its records."""
    try:
        os.unlink(os.path.join(folder, JOURNAL))
    except FileNotFoundError:
        pass


# ------------------------------------------------------------------------------- reading
def read_identity(table: pa.Table) -> dict[str, Any]:
    """The chunk metadata of a decoded chunk file, or :class:`ChunkError`."""
    raw = (table.schema.metadata or {}).get(META_KEY)
    if raw is None:
        raise ChunkError("no sleighsync chunk metadata (not a chunk written by sleighsync)")
    try:
        ident = json.loads(raw)
    except (ValueError, UnicodeDecodeError):
        raise ChunkError("damaged chunk metadata (not JSON)") from None
    if not isinstance(ident, dict) or ident.get("format") != CHUNK_FORMAT \
            or any(k not in ident for k in (*IDENTITY_KEYS, "content_sha256")):
        raise ChunkError(f"damaged chunk metadata (not {CHUNK_FORMAT})")
    return ident


def verify_chunk(path: str, chunk: int, expect: Expect, record: Mapping[str, Any] | None = None,
                 *, keep: bool = False) -> tuple[pa.Table | None, dict[str, Any]]:
    """Check that ``path`` is chunk ``chunk`` of the sweep ``expect`` describes, unchanged.

    Returns ``(table or None, manifest record)``; raises :class:`ChunkError` naming what
    failed: unreadable, no or damaged metadata, another sweep, another chunk or task range,
    other columns, a changed value (checksum), a task column out of order. ``record``: the
    manifest's record of this chunk; when the file's SHA-256 still equals it the content
    checksum is not recomputed (those bytes were verified when written).
    """
    try:
        data = read_part(path, expect.max_bytes)
    except PartError as exc:
        raise ChunkError(str(exc)) from None
    except OSError as exc:
        raise ChunkError(f"unreadable ({exc.strerror})") from None
    sha = hashlib.sha256(data).hexdigest()
    try:
        table = pq.ParquetFile(pa.BufferReader(data)).read()
    except Exception as exc:  # noqa: BLE001 - any decoding failure means a damaged file
        raise ChunkError(f"not a readable Parquet file ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0][:120] if str(exc) else ''})") from None
    del data
    ident = read_identity(table)
    if ident["spec_digest"] != expect.spec_digest:
        raise ChunkError(f"belongs to another sweep (spec digest {str(ident['spec_digest'])[:12]}"
                         f"..., this store's {expect.spec_digest[:12]}...)",
                         foreign=str(ident["spec_digest"]))
    start, stop = expect.tasks(chunk)
    if ident["chunk"] != chunk:
        t = ident["tasks"]
        raise ChunkError(f"holds chunk {ident['chunk']} (tasks {_span(t)}), not chunk {chunk} "
                         f"(tasks {start}-{stop - 1})")
    if ident["tasks"] != [start, stop] or ident["rows"] != stop - start \
            or table.num_rows != stop - start:
        raise ChunkError(f"holds tasks {_span(ident['tasks'])} in {table.num_rows} rows; chunk "
                         f"{chunk} of this sweep is tasks {start}-{stop - 1}")
    if tuple((f.name, str(f.type)) for f in table.schema) != expect.columns:
        raise ChunkError("its columns differ from the sweep's")
    written = record.get("sha256") if record else None
    if written != sha or record.get("content_sha256") != ident["content_sha256"]:  # type: ignore
        if content_digest(table, ident) != ident["content_sha256"]:
            raise ChunkError("content checksum mismatch: its data changed after it was written")
        if written is not None and written != sha:  # values intact, other bytes changed
            raise ChunkError(f"its bytes changed after it was written (SHA-256 {sha[:12]}..., "
                             f"recorded {str(written)[:12]}...)")
    task = table.column("task").to_numpy()
    if not np.array_equal(task, np.arange(start, stop)):
        raise ChunkError(f"its task column is not {start}-{stop - 1} in order")
    rec = {"rows": stop - start, "tasks": [start, stop],
           "content_sha256": ident["content_sha256"], "sha256": sha,
           "package_version": ident["package_version"]}
    return (table if keep else None), rec


def _span(tasks: Any) -> str:
    try:
        return f"{int(tasks[0])}-{int(tasks[1]) - 1}"
    except (TypeError, ValueError, IndexError):
        return repr(tasks)


def spec_json_of(path: str) -> tuple[str | None, str | None]:
    """``(spec digest, spec JSON)`` a chunk file names in its metadata (footer only), or
    ``(None, None)`` where it has none or cannot be read."""
    try:
        with open_part(path) as fh:  # the footer only: no size bound needed
            meta = pq.read_schema(fh).metadata or {}
        ident = json.loads(meta[META_KEY])
        return str(ident["spec_digest"]), meta[SPEC_KEY].decode()
    except Exception:  # noqa: BLE001 - a damaged file names no spec
        return None, None


def spec_from_chunks(folder: str) -> tuple[Any, str]:
    """``(SweepSpec, "")`` carried by the chunk files of ``folder`` when they all name the same
    one, else ``(None, why not)``. A spec counts only if its JSON hashes to the digest."""
    from .spec import SweepSpec  # late: spec imports nothing from here, keep it so
    from .values import SpecError

    found: dict[str, tuple[str, int]] = {}
    names = sorted(os.listdir(folder)) if os.path.isdir(folder) else []
    for name in names:
        if not CHUNK_RE.match(name):
            continue
        digest, text = spec_json_of(os.path.join(folder, name))
        if digest is None or text is None or \
                hashlib.sha256(text.encode()).hexdigest() != digest:
            continue
        found[digest] = (text, found.get(digest, ("", 0))[1] + 1)
    if not found:
        return None, "no chunk file names its spec"
    if len(found) > 1:
        counts = ", ".join(f"{d[:12]}... in {n}" for d, (_, n) in sorted(found.items()))
        return None, f"the chunk files name {len(found)} different sweeps ({counts})"
    digest, (text, _) = next(iter(found.items()))
    try:
        spec = SweepSpec.from_dict(json.loads(text))
    except (SpecError, ValueError, TypeError):
        return None, "the spec the chunk files name is invalid"
    if spec.digest != digest:
        return None, "the spec the chunk files name does not match its digest"
    return spec, ""


# ------------------------------------------------------------------------------- a results folder
@dataclass
class Scan:
    """What a results folder holds, verified against one sweep."""

    verified: dict[int, dict[str, Any]] = field(default_factory=dict)  # chunk -> record
    tables: dict[int, pa.Table] = field(default_factory=dict)  # with keep=True
    failed: dict[str, ChunkError] = field(default_factory=dict)  # file -> what failed
    unexplained: list[str] = field(default_factory=list)  # files no task range explains

    def problems(self, folder: str) -> list[str]:
        """One line per failed or unexplained file of the results folder ``folder`` (path: what is
        wrong)."""
        out = [f"{os.path.join(folder, f)}: {e}" for f, e in sorted(self.failed.items())]
        out += [f"{os.path.join(folder, f)}: no chunk of this sweep has this name; ignored"
                for f in self.unexplained]
        return out

    @property
    def foreign(self) -> set[str]:
        """Spec digests of other sweeps named by failed chunk files."""
        return {e.foreign for e in self.failed.values() if e.foreign}


def scan_results(folder: str, expect: Expect, records: Mapping[str, Any] | None = None,
                 *, keep: bool = False) -> Scan:
    """Verify every file of ``folder`` (see :func:`verify_chunk`); hidden files (set aside,
    ``.damaged-`` / ``.unexplained-``, temporary, the journal) are skipped."""
    scan = Scan()
    if not os.path.isdir(folder):
        return scan
    for name in sorted(os.listdir(folder)):
        if name.startswith("."):
            continue
        c = expect.chunk_of(name)
        if c is None:
            scan.unexplained.append(name)
            continue
        rec = (records or {}).get(str(c))
        try:
            table, rec = verify_chunk(os.path.join(folder, name), c, expect, rec, keep=keep)
        except ChunkError as exc:
            scan.failed[name] = exc
            continue
        scan.verified[c] = rec
        if table is not None:
            scan.tables[c] = table
    return scan


def set_aside(folder: str, name: str, prefix: str) -> str:
    """Rename ``folder/name`` to a hidden ``prefix + name`` (never over an earlier one)."""
    target = prefix + name
    k = 1
    while os.path.lexists(os.path.join(folder, target)):
        k += 1
        target = f"{prefix}{name}.{k}"
    os.replace(os.path.join(folder, name), os.path.join(folder, target))
    return target


def table_rows(tables: Iterable[pa.Table]) -> pa.Table:
    """Concatenate chunk tables, keeping the pandas metadata (dropping the chunks' own)."""
    tables = list(tables)
    meta = dict(tables[0].schema.metadata or {})
    meta.pop(META_KEY, None)
    meta.pop(SPEC_KEY, None)
    return pa.concat_tables([t.replace_schema_metadata(meta) for t in tables])
