"""Keep Numba's on-disk cache consistent with the source.

Numba keys a cached kernel on the source of the file that defines it, not on the files of the
functions it calls: after an edit of ``model.py`` the cached runner in ``_runner.py`` would
still run the old vector field. Before any kernel is loaded, this module hashes the sources of
every module of the compiled folder (``engine/*.py``, found by a glob, so a new module is
covered without a list to keep) and, when the hash changed, removes the folder's cached kernels
so they are rebuilt. That is the folder's ``__pycache__``, or, when ``NUMBA_CACHE_DIR`` is set,
the subfolder Numba uses for it there. Best effort: a read-only install is left alone.

Deleting is not enough when two processes overlap an edit: a process that imported the old
sources can compile and save its kernels *after* a newer process has cleared the cache, and
Numba would stamp them with the defining file's hash, which an edit of another module leaves
unchanged; every later process would then run the old code. So the engine's kernels are also
stamped with the folder's digest as this process read it (:func:`install_locator`: a Numba
cache locator for this folder whose source stamp carries the digest): a kernel saved from
other sources never matches and is compiled again.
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


def folder_digest(folder: Path | None = None) -> str:
    """SHA-256 of the names and bytes of every module of ``folder`` (default: this one)."""
    h = hashlib.sha256()
    for f in sorted((_HERE if folder is None else Path(folder)).glob("*.py")):
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def install_locator(folder: Path, digest: str) -> None:
    """Make Numba stamp the cached kernels of functions defined in ``folder`` with ``digest``
    as well as with their own file's hash (so a kernel compiled from other sources of the
    folder is never loaded). Numba's locators for ``NUMBA_CACHE_DIR`` and ``__pycache__`` are
    subclassed and put first; other folders fall through to Numba's own. Idempotent."""
    from numba.core import caching

    folder = Path(folder).resolve()
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # (renamed in Numba 0.60)
    classes = impl._locator_classes
    for c in list(classes):  # a previous install for this folder
        if getattr(c, "_sleighsync_folder", None) == folder:
            classes.remove(c)
    mine = []
    user = getattr(caching, "UserProvidedCacheLocator", None) or \
        caching._UserProvidedCacheLocator
    tree = getattr(caching, "InTreeCacheLocator", None) or caching._InTreeCacheLocator
    for base in (user, tree):
        def from_function(cls, py_func, py_file, _base=base):
            if Path(py_file).resolve().parent != cls._sleighsync_folder:
                return None
            return _base.from_function.__func__(cls, py_func, py_file)

        def get_source_stamp(self, _base=base):
            return (_base.get_source_stamp(self), self._sleighsync_digest)

        mine.append(type(f"Sleighsync{base.__name__}", (base,), {
            "_sleighsync_folder": folder, "_sleighsync_digest": digest,
            "from_function": classmethod(from_function), "get_source_stamp": get_source_stamp}))
    classes[:0] = mine


_DIGEST: str | None = None  # of the engine's sources, as this process read them at import
_INSTALLED = False


def digest() -> str:
    """The digest of the engine's sources as this process read them at import (what its
    kernels are stamped with)."""
    return _DIGEST or folder_digest()


def ensure_locator() -> None:
    """Install the engine's cache locator once (before the first engine kernel is declared)."""
    global _INSTALLED
    if _INSTALLED:
        return
    try:
        install_locator(_HERE, digest())
    except (ImportError, AttributeError):  # a Numba without these locators: deletion only
        pass
    _INSTALLED = True


def njit(*args, **kwargs):
    """``numba.njit``, after :func:`ensure_locator`: every engine kernel is declared through
    this, so its cache is stamped with the engine's digest. (Numba is imported here, not when
    the engine package is: ``engine.layout`` stays light.)"""
    ensure_locator()
    from numba import njit as numba_njit

    return numba_njit(*args, **kwargs)


def sync_cache() -> None:
    """Drop this folder's cached kernels when its sources changed, and remember the digest of
    the sources this process read, which :func:`njit` stamps its kernels with."""
    global _DIGEST
    digest = folder_digest()
    if _DIGEST is None:  # the first call, at the engine's import: the sources this process runs
        _DIGEST = digest
    cache = cache_dir()
    stamp = cache / "sleighsync-jit.stamp"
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
