"""Rebuilding a store's manifest from its spec and the chunks that verify (``sweep-repair``).

The chunks are the record of what was computed, and each carries its sweep's spec: a missing,
truncated, emptied or edited manifest is rebuilt from them; files that fail verification or
whose chunk name no task range explains are set aside under hidden names, only in a folder
that is a store (:func:`~sleighsync.sweep.manifest.what_is`; nothing is deleted but the temporary
files of dead writers; a damaged manifest is kept as ``.damaged-manifest.json``, an intact
one that is replaced as ``.replaced-manifest.json``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from .canonical import spec_difference
from .chunks import DAMAGED, Expect, read_journal, set_aside, spec_from_chunks
from .manifest import (
    FORMAT,
    MANIFEST,
    MISSING,
    REPLACED,
    StoreError,
    not_a_store,
    now,
    package_version,
    read_manifest,
    what_is,
)
from .spec import SweepSpec
from .store import SweepStore
from .tasks import Tasks


@dataclass
class RepairReport:
    """What :func:`repair_store` found and did."""

    path: str
    spec_from: str  # "SPEC.toml", "the manifest" or "the chunks"
    manifest_was: str  # "intact", "missing" or what was wrong
    n_chunks: int
    verified: int = 0
    set_aside: list[tuple[str, str, str]] = field(default_factory=list)  # (file, why, new name)
    temps_removed: int = 0

    def lines(self) -> list[str]:
        """The report as lines for the terminal: where the spec came from, the manifest's state,
        verified and set-aside chunk files, temporary files removed, and whether the
        store is complete or how many chunks ``sleighsync sweep --resume`` still computes."""
        out = [f"sweep-repair {self.path}: spec from {self.spec_from}; manifest was "
               f"{self.manifest_was}, now rebuilt"]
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
    same = problem is None and not spec_difference(old.get("spec"), spec.to_dict())
    if problem != MISSING and not same:  # keep it, out of the way
        set_aside(store.path, MANIFEST, REPLACED if problem is None else DAMAGED)
    store.manifest = store._new_manifest(spec, schema)
    if same:  # the history of this sweep's runs carries over
        for key, kind in (("created", str), ("runs", list), ("chunk_seconds", dict),
                          ("git_revision", str), ("platform", dict), ("spec_source", str)):
            if isinstance(old.get(key), kind):
                store.manifest[key] = old[key]
    store.manifest["repairs"] = [*old.get("repairs", []), {
        "at": now(), "package_version": package_version(), "spec_from": spec_from,
        "manifest_was": report.manifest_was,
        "set_aside": [f"{f} -> {new}: {why}" for f, why, new in report.set_aside]}]
    os.makedirs(store.results, exist_ok=True)
    store.records = dict(scan.verified)
    store.sync_manifest()
    return report


def _was(problem: str | None) -> str:
    return {None: "intact", MISSING: "missing"}.get(problem, f"damaged ({problem})")  # type: ignore[arg-type]


__all__ = ["FORMAT", "RepairReport", "repair_store"]
