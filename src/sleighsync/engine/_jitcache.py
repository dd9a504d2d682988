"""Keep Numba's on-disk cache consistent with the source.

Numba keys a cached kernel on the source of the file that defines it, not on the files of the
functions it calls: after an edit of ``model.py`` the cached runner in ``_runner.py`` would
still run the old vector field. Before any kernel is loaded, this module hashes the sources of
every module of the compiled folder (``engine/*.py``, found by a glob, so a new module is
covered without a list to keep) and, when the hash changed, removes the folder's cached kernels
so they are rebuilt. That is the folder's ``__pycache__``, or, when ``NUMBA_CACHE_DIR`` is set,
the subfolder Numba uses for it there. Best effort: a read-only install is left alone.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_HERE = Path(os.path.dirname(os.path.abspath(__file__)))


def cache_dir(folder: Path | None = None) -> Path:
    """Where Numba caches the kernels of ``folder`` (default: this one).

    Without ``NUMBA_CACHE_DIR``: ``folder/__pycache__``. With it, Numba's
    ``_UserProvidedCacheLocator`` rule: ``NUMBA_CACHE_DIR/<folder name>_<sha1 of its path>``
    (``tests/test_jitcache.py`` holds this equal to Numba's own function).
    """
    folder = _HERE if folder is None else Path(folder)
    custom = os.environ.get("NUMBA_CACHE_DIR")
    if not custom:
        return folder / "__pycache__"
    sub = f"{folder.name}_{hashlib.sha1(str(folder).encode()).hexdigest()}"
    return Path(custom) / sub


def sync_cache() -> None:
    h = hashlib.sha256()
    for f in sorted(_HERE.glob("*.py")):  # every module of the compiled folder
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    cache = cache_dir()
    stamp = cache / "sleighsync-jit.stamp"
    digest = h.hexdigest()
    try:
        if stamp.exists() and stamp.read_text().strip() == digest:
            return
        cache.mkdir(parents=True, exist_ok=True)
        for f in cache.iterdir():
            if f.suffix in (".nbi", ".nbc"):
                f.unlink(missing_ok=True)
        tmp = stamp.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(digest)
        os.replace(tmp, stamp)
    except OSError:
        pass
