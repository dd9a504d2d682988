"""What a sweep store is: its marker, its manifest (read and checked, never trusted), the
versions and platform it records, and the one-line errors of a folder that is not one or a
manifest that is damaged. :mod:`.store` reads and writes the rest.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import sys
from typing import Any

import pandas as pd
import pyarrow as pa

from ..expressions import short_repr
from .chunks import CHUNK_RE, PartError, read_part
from .spec import SweepSpec
from .values import SpecError

FORMAT = "sleighsync-sweep/2"
MANIFEST = "manifest.json"
RESULTS = "results"
LOCK = ".lock"
MARKER = ".sleighsync-store"
MARKER_TEXT = ("sleighsync sweep store: manifest.json and results/ are written by sleighsync; "
               "`sleighsync sweep --force` and `sweep-repair` act only on a folder that holds "
               "this file\n")
MISSING = "missing"
REPLACED = ".replaced-"  # prefix of an intact manifest that repair replaced (older, contradicted)
MAX_MANIFEST_BYTES = 2**26
"""The largest a manifest can be [bytes]: a record of about 300 bytes for each of at most
:data:`~sleighsync.limits.MAX_CHUNKS` chunks, the spec, the runs and repairs, with room."""


def package_version() -> str:
    """The installed sleighsync version (``sleighsync.__version__``)."""
    from .. import __version__  # late: this module is imported while the package initialises

    return __version__


def engine_digest() -> str:
    """The digest of the engine's sources this process runs (its compiled kernels' stamp)."""
    from ..engine import _jitcache

    return _jitcache.digest()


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


def manifest_json(path: str) -> tuple[dict[str, Any] | None, str | None]:
    """``(the manifest of the folder path, None)`` if it parses as a sleighsync manifest (a JSON
    object of this format or the older one), else ``(None, what is wrong)``, ``MISSING`` if
    there is none."""
    try:
        raw = read_part(os.path.join(path, MANIFEST), MAX_MANIFEST_BYTES)
    except FileNotFoundError:
        return None, MISSING
    except PartError as exc:
        return None, str(exc)
    if not raw.strip():
        return None, "empty"
    try:
        m = json.loads(raw)
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError is a ValueError
        return None, f"not valid JSON ({str(exc)[:80]})"
    if not isinstance(m, dict):
        return None, f"not a JSON object (a {type(m).__name__})"
    if m.get("format") != FORMAT:
        return None, f"not a {FORMAT} manifest (format {short_repr(m.get('format'), 40)})"
    return m, None


def read_manifest(path: str) -> tuple[dict[str, Any] | None, SweepSpec | None, str | None]:
    """``(manifest, its spec, None)`` for an intact manifest in store ``path``, else
    ``(manifest or None, None, what is wrong)``: ``MISSING`` or a description (empty, not
    JSON, another format, no spec, a spec that does not match its digest, an entry of the wrong
    type, ...)."""
    m, problem = manifest_json(path)
    if m is None:
        return None, None, problem
    if "spec" not in m:
        return None, None, "it holds no `spec`"
    if not isinstance(m["spec"], dict):
        return None, None, f"its `spec` must be a table, got a {type(m['spec']).__name__}"
    try:
        spec = SweepSpec.from_dict(m["spec"])
    except (SpecError, TypeError, OverflowError) as exc:
        return None, None, f"its spec is invalid ({exc})"
    if m.get("spec_digest") != spec.digest:
        return None, None, "its `spec_digest` does not match its spec (edited or damaged)"
    for key, want in (("n_tasks", spec.n_tasks), ("n_chunks", spec.n_chunks),
                      ("chunk_size", spec.chunk_size)):
        if type(m.get(key)) is not int or m[key] != want:
            return None, None, f"its `{key}` must be the integer {want} (its spec's), got " \
                               f"{short_repr(m.get(key))}"
    problem = _wrong_entry(m, spec.n_chunks)
    return (None, None, problem) if problem else (m, spec, None)


def _wrong_entry(m: dict[str, Any], n_chunks: int) -> str | None:
    """What is wrong with the manifest's records (``chunks``, ``chunk_seconds``, ``runs``), or
    None: every entry that readers and writers use is checked for its type here, once."""
    for key, kind in (("runs", list), ("chunk_seconds", dict), ("chunks", dict)):
        if not isinstance(m.setdefault(key, kind()), kind):
            return f"its `{key}` must be a {'list' if kind is list else 'table'}, got " \
                   f"{short_repr(m[key])}"
    for key in ("chunks", "chunk_seconds"):
        for k, v in m[key].items():
            ok = isinstance(v, dict) if key == "chunks" else \
                isinstance(v, (int, float)) and not isinstance(v, bool)
            if not (k.isdigit() and int(k) < n_chunks) or not ok:
                return f"its `{key}[{short_repr(k)}]` must be a chunk's " \
                       f"{'record (a table)' if key == 'chunks' else 'seconds'}, got " \
                       f"{short_repr(v)}"
    for i, run in enumerate(m["runs"]):
        bad = not isinstance(run, dict) or any(
            not isinstance(run.get(k, 0), (int, float)) or isinstance(run.get(k), bool)
            for k in ("wall_seconds", "chunks_computed", "chunks_before"))
        if bad:
            return f"its `runs[{i}]` must be a run's record (a table of numbers and names), " \
                   f"got {short_repr(run)}"
    return None


def is_marker(path: str) -> bool:
    """True if ``path`` is a store's marker: a regular file (never a link) that says so."""
    try:
        return read_part(path, len(MARKER_TEXT) + 4096).startswith(MARKER_TEXT[:22].encode())
    except (OSError, PartError):
        return False


def what_is(path: str) -> str | None:
    """None if the folder ``path`` is a sweep store (its marker, or a manifest of the format
    released before markers that parses as a sleighsync manifest); ``MISSING``; ``""`` for an
    empty folder (a marker's temporary file aside); else what the folder holds, for a message."""
    try:
        names = sorted(n for n in os.listdir(path) if not n.startswith(MARKER + ".tmp-"))
    except FileNotFoundError:
        return MISSING
    except NotADirectoryError:
        return "a file, not a folder"
    except OSError as exc:
        return f"unreadable: {exc.strerror}"
    if not names:
        return ""
    if is_marker(os.path.join(path, MARKER)):
        return None
    manifest, problem = manifest_json(path)
    if manifest is not None:
        return None
    if MARKER in names:  # (a link, a FIFO, another file of that name)
        problem = f"its {MARKER} is not a sleighsync marker"
    elif problem == MISSING:
        problem = f"no {MARKER}, no {MANIFEST}"
    else:
        problem = f"no {MARKER}; {MANIFEST}: {problem}"

    def shown(n: str) -> str:
        return n + "/" if os.path.isdir(os.path.join(path, n)) and not os.path.islink(
            os.path.join(path, n)) else n

    more = f" and {len(names) - 4} more" if len(names) > 4 else ""
    return f"it holds {', '.join(shown(n) for n in names[:4])}{more}; {problem}"


def not_a_store(path: str, what: str, doing: str, advice: str = "") -> StoreError:
    """The one-line refusal for ``doing`` in the folder ``path`` that is not a store."""
    if what == MISSING:
        return StoreError(f"{doing}: no sweep store in {path} (it does not exist)")
    return StoreError(f"{doing}: {path} is not a sweep store ({what or 'an empty folder'}); "
                      f"nothing was written, moved or deleted there{advice}")


def _damaged(path: str, problem: str) -> StoreError:
    """The error for a store whose manifest is missing, damaged or of the older format."""
    mp = os.path.join(path, MANIFEST)
    repair = f"`sleighsync sweep-repair {path}`"
    if problem == MISSING:
        results = os.path.join(path, RESULTS)
        if os.path.isdir(results) and any(CHUNK_RE.match(f) for f in os.listdir(results)):
            return StoreError(f"{path} has no {MANIFEST} (it was lost); {repair} rebuilds it "
                              "from the chunks")
        return StoreError(f"{path} holds no results: a sweep started there stopped before "
                          f"its first chunk; rerun `sleighsync sweep SPEC.toml --out {path}`")
    return StoreError(f"{mp} is damaged: {problem}; {repair} rebuilds it from the spec and the "
                      "chunks")
