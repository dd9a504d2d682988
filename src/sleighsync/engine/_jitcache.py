"""Keep Numba's on-disk cache consistent with the source.

Numba keys a cached kernel on the timestamp of the file that defines it, not on the files of
the functions it calls: after an edit of ``model.py`` the cached ``ensemble.run_batch`` would
still run the old vector field. Before any kernel is loaded, this module hashes the sources of
every module of the compiled folder (``engine/*.py``, found by a glob, so a new module is
covered without a list to keep) and, when the hash changed, removes the folder's cached kernels
so they are rebuilt. Best effort: a read-only install or a custom ``NUMBA_CACHE_DIR`` is left alone.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_HERE = Path(__file__).resolve().parent


def sync_cache() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    h = hashlib.sha256()
    for f in sorted(_HERE.glob("*.py")):  # every module of the compiled folder
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    cache = _HERE / "__pycache__"
    stamp = cache / "sleighsync-jit.stamp"
    digest = h.hexdigest()
    try:
        if stamp.exists() and stamp.read_text().strip() == digest:
            return
        cache.mkdir(exist_ok=True)
        for f in cache.iterdir():
            if f.suffix in (".nbi", ".nbc"):
                f.unlink(missing_ok=True)
        tmp = stamp.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(digest)
        os.replace(tmp, stamp)
    except OSError:
        pass
