"""Rebuilding a store's manifest from its spec and the chunks that verify (``sweep-repair``).

The chunks are the record of what was computed, and each carries its sweep's spec: a missing,
truncated, emptied or edited manifest is rebuilt from them; files that fail verification or
whose chunk name no task range explains are set aside under hidden names, only in a folder
that is a store (:func:`~sleighsync.sweep.store.what_is`; nothing is deleted but the temporary
files of dead writers; a damaged manifest is kept as ``.damaged-manifest.json``, an intact
one that is replaced as ``.replaced-manifest.json``). A store of the older format (chunks
without checksums) is upgraded: each chunk is checked as far as it can be (readable, the
sweep's columns, its task range in order) and written again with its identity and checksum.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from .canonical import spec_difference
from .chunks import (
    DAMAGED,
    ChunkError,
    Expect,
    open_part,
    read_journal,
    set_aside,
    spec_from_chunks,
    write_chunk_file,
)
from .spec import SweepSpec
from .store import (
    FORMAT,
    LEGACY,
    MANIFEST,
    MISSING,
    REPLACED,
    StoreError,
    SweepStore,
    not_a_store,
    now,
    package_version,
    read_manifest,
    what_is,
)
from .tasks import Tasks


@dataclass
class RepairReport:
    """What :func:`repair_store` found and did."""

    path: str
    spec_from: str  # "SPEC.toml", "the manifest" or "the chunks"
    manifest_was: str  # "intact", "missing", "legacy" or what was wrong
    n_chunks: int
    verified: int = 0
    upgraded: int = 0
    set_aside: list[tuple[str, str, str]] = field(default_factory=list)  # (file, why, new name)
    temps_removed: int = 0

    def lines(self) -> list[str]:
        """The report as lines for the terminal: where the spec came from, the manifest's state,
        upgraded, verified and set-aside chunk files, temporary files removed, and whether the
        store is complete or how many chunks ``sleighsync sweep --resume`` still computes."""
        out = [f"sweep-repair {self.path}: spec from {self.spec_from}; manifest was "
               f"{self.manifest_was}, now rebuilt"]
        if self.upgraded:
            out.append(f"upgraded {self.upgraded} chunk file(s) of the older format (checked: "
                       "readable, columns, task range; checksums added)")
        out.append(f"verified {self.verified} of {self.n_chunks} chunk(s)")
        out += [f"set aside {f} as {new}: {why}" for f, why, new in self.set_aside]
        if self.temps_removed:
            out.append(f"removed {self.temps_removed} temporary file(s) of dead writers")
        missing = self.n_chunks - self.verified
        out.append("complete" if not missing else
                   f"{missing} chunk(s) to compute: sleighsync sweep --resume --out {self.path}")
        return out


def repair_store(path: str | os.PathLike, spec: SweepSpec | None = None) -> RepairReport:
    """Rebuild the manifest of the store ``path`` from ``spec`` (or the manifest's, or the one
    the chunks carry) and the chunks that verify; set aside the rest. Refused while a sweep
    writes to it.

    Raises :class:`StoreError` when there is no spec to go by (none given, no intact
    manifest, chunks of several sweeps), or when ``spec`` matches none of the chunks while they
    belong to another sweep.
    """
    path = os.fspath(path)
    if not os.path.isdir(path):
        raise StoreError(f"sweep store not found: {path}")
    what = what_is(path)
    if what is not None:
        raise not_a_store(path, what, "sweep-repair", ": nothing to repair")
    store = SweepStore.claim(path, "sweep-repair")
    try:
        return _repair(store, spec)
    finally:
        store.close()


def _repair(store: SweepStore, given: SweepSpec | None) -> RepairReport:
    temps = store._remove_temps()  # the lock is ours: every temporary file is a dead writer's
    manifest, mspec, problem = read_manifest(store.path)
    legacy = problem == LEGACY
    if legacy:  # an older manifest: its spec (checked against its digest) is still good
        mspec = _legacy_spec(manifest)
    chunk_spec, why = spec_from_chunks(store.results)
    if given is not None:
        spec, spec_from = given, given.source or "SPEC.toml"
    elif mspec is not None and (chunk_spec is None or chunk_spec.digest == mspec.digest):
        spec, spec_from = mspec, "the manifest"
    elif chunk_spec is not None:  # no usable manifest, or one that its chunks contradict
        spec, spec_from = chunk_spec, "the chunks"
    else:
        raise StoreError(f"{store.path}: no spec to rebuild from: the manifest is "
                         f"{_was(problem)} and {why}; give SPEC.toml")
    store._spec = spec
    schema = Tasks(spec).schema()
    store._expect = expect = Expect.of(spec, schema)
    was = _was(problem)
    if problem is None and mspec is not None and mspec.digest != spec.digest:
        was = f"intact but of another sweep than {spec_from} (edited or replaced)"
    report = RepairReport(store.path, spec_from, was, spec.n_chunks, temps_removed=len(temps))
    if legacy:
        report.upgraded = _upgrade_legacy(store, spec, expect)
    # every content checksum recomputed; the records of the files' bytes (journal, manifest)
    # are still used where they can be read: they can only make a chunk fail, never pass
    old_records = manifest.get("chunks") if isinstance(manifest, dict) else None
    records = {k: v for k, v in (old_records if isinstance(old_records, dict) else {}).items()
               if isinstance(v, dict)}
    records = {k: {**v, "content_sha256": None} for k, v in
               {**records, **read_journal(store.results, expect.journal_bytes)}.items()}
    scan = store.scan(records=records)
    if not scan.verified and scan.foreign and given is not None:
        raise StoreError(f"{store.path}: none of its chunk files belongs to {spec_from} (they "
                         f"name sweep {sorted(scan.foreign)[0][:12]}...); run sweep-repair "
                         "without SPEC.toml to rebuild from them, or sweep --force to discard")
    report.set_aside = store.clean(scan)
    report.verified = len(scan.verified)
    old = manifest if isinstance(manifest, dict) else {}
    same = problem in (None, LEGACY) and not spec_difference(old.get("spec"), spec.to_dict())
    if problem != MISSING and not (problem is None and same):  # keep it, out of the way
        set_aside(store.path, MANIFEST, REPLACED if problem in (None, LEGACY) else DAMAGED)
    store.manifest = store._new_manifest(spec, schema)
    if same:  # the history of this sweep's runs carries over
        for key, kind in (("created", str), ("runs", list), ("chunk_seconds", dict),
                          ("git_revision", str), ("platform", dict), ("spec_source", str)):
            if isinstance(old.get(key), kind):
                store.manifest[key] = old[key]
    store.manifest["repairs"] = [*old.get("repairs", []), {
        "at": now(), "package_version": package_version(), "spec_from": spec_from,
        "manifest_was": report.manifest_was, "upgraded": report.upgraded,
        "set_aside": [f"{f} -> {new}: {why}" for f, why, new in report.set_aside]}]
    os.makedirs(store.results, exist_ok=True)
    store.records = dict(scan.verified)
    store.sync_manifest()
    return report


def _was(problem: str | None) -> str:
    return {None: "intact", MISSING: "missing", LEGACY: "of the older format"}.get(
        problem, f"damaged ({problem})")  # type: ignore[arg-type]


def _legacy_spec(manifest: Any) -> SweepSpec | None:
    try:
        spec = SweepSpec.from_dict(manifest["spec"])
    except (KeyError, TypeError, ValueError):
        return None
    return spec if manifest.get("spec_digest") == spec.digest else None


def _upgrade_legacy(store: SweepStore, spec: SweepSpec, expect: Expect) -> int:
    """Write every chunk of the older format again with identity and checksum, after checking
    what can be checked without them; those that fail are left for the scan to set aside."""
    n = 0
    names = sorted(os.listdir(store.results)) if os.path.isdir(store.results) else []
    for name in names:
        c = expect.chunk_of(name)
        if c is None:
            continue
        try:
            with open_part(os.path.join(store.results, name), expect.max_bytes) as fh:
                table = pq.ParquetFile(fh).read()
        except Exception:  # noqa: BLE001 - unreadable (PartError too): the scan sets it aside
            continue
        if (table.schema.metadata or {}).get(b"sleighsync") is not None:
            continue  # already a checked chunk
        start, stop = expect.tasks(c)
        columns = tuple((f.name, str(f.type)) for f in table.schema)
        if columns != expect.columns or table.num_rows != stop - start or not np.array_equal(
                table.column("task").to_numpy(), np.arange(start, stop)):
            continue
        meta = {k: v for k, v in (table.schema.metadata or {}).items() if k == b"pandas"}
        try:
            write_chunk_file(store.chunk_path(c), table.replace_schema_metadata(meta),
                             spec_digest=spec.digest, spec_json=json.dumps(spec.to_dict()),
                             chunk=c, tasks=(start, stop), package_version=package_version())
        except ChunkError:  # e.g. a null in an integer column: the scan sets it aside
            continue
        n += 1
    return n


__all__ = ["FORMAT", "RepairReport", "repair_store"]
