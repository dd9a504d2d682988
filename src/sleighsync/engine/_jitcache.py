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

A damaged cache is recompiled, not a traceback (:func:`install_checks`): Numba unpickles its
index (``.nbi``) and data (``.nbc``) files unchecked, so a truncated or garbage file ended in
an ``UnpicklingError``. In the engine's cache folders each data file now carries the SHA-256 of
its payload, and a file that is not a regular file, is too large, fails its checksum or does not
unpickle is removed (it is a cache, not user data) and its kernel compiled again, with one
warning per process. Everything here that leans on Numba's internals stays in this module.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import shutil
import stat
import threading
import warnings
from pathlib import Path

_HERE = Path(os.path.dirname(os.path.abspath(__file__)))
_CACHE_PATHS: set[str] = set()  # the cache folders our locators serve (checked, checksummed)
_MAGIC = b"sleighsync-nbc-sha256\0"  # then the 32-byte digest of the pickled payload
MAX_CACHE_FILE = 256 * 2**20
"""Largest cache file [bytes] that is read (the engine's largest is about 1 MB): a larger one,
or one that is no regular file (a FIFO, a link to /dev/zero), is taken for damage."""
_WARNED = threading.Event()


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
            loc = _base.from_function.__func__(cls, py_func, py_file)
            if loc is not None:
                _CACHE_PATHS.add(os.path.normpath(loc.get_cache_path()))
            return loc

        def get_source_stamp(self, _base=base):
            return (_base.get_source_stamp(self), self._sleighsync_digest)

        mine.append(type(f"Sleighsync{base.__name__}", (base,), {
            "_sleighsync_folder": folder, "_sleighsync_digest": digest,
            "from_function": classmethod(from_function), "get_source_stamp": get_source_stamp}))
    classes[:0] = mine
    install_checks()


def _damaged(path: str, why: str) -> None:
    """Remove the damaged cache file ``path`` (a folder in its place too: it is the cache's
    name, never a user's) and say so, once per process."""
    try:
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path)
        else:
            os.unlink(path)
    except OSError:
        pass
    if not _WARNED.is_set():
        _WARNED.set()
        from ..errors import SleighsyncWarning

        warnings.warn(f"the compiled-engine cache file {path} was damaged ({why}): removed, "
                      "the kernel is compiled again (tens of seconds, once)", SleighsyncWarning,
                      stacklevel=2)


def _read(path: str) -> bytes | None:
    """The bytes of the cache file ``path`` (``FileNotFoundError`` if there is none), or None
    (the file removed as damaged) when it is no regular file or larger than
    :data:`MAX_CACHE_FILE`."""
    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        _damaged(path, "not a regular file")
        return None
    if st.st_size > MAX_CACHE_FILE:
        _damaged(path, f"{st.st_size:,} bytes, more than a kernel's cache can be")
        return None
    with open(path, "rb") as f:
        return f.read(MAX_CACHE_FILE + 1)


def install_checks() -> None:
    """Make Numba's cache files in the folders of :func:`install_locator` proof against damage:
    data files are written with the SHA-256 of their payload and verified when read; an index
    or data file that fails (truncated, garbage, a FIFO, a checksum mismatch, an unpickling
    error) is removed and reads as absent, so Numba compiles the kernel again and saves it
    anew. Other folders' caches are untouched. Idempotent."""
    from numba.core import caching

    cls = caching.IndexDataCacheFile
    if getattr(cls, "_sleighsync_checked", False):
        return
    load_index, load_data, save_data = cls._load_index, cls._load_data, cls._save_data

    def ours(self) -> bool:
        return os.path.normpath(self._cache_path) in _CACHE_PATHS

    def _load_index(self):
        if not ours(self):
            return load_index(self)
        try:
            raw = _read(self._index_path)
        except FileNotFoundError:
            return {}
        if raw is None:
            return {}
        try:
            return load_index(self)  # (Numba's own reading: version, stamp, overloads)
        except FileNotFoundError:
            return {}
        except Exception as exc:  # UnpicklingError, EOFError, ValueError, ...: damaged
            _damaged(self._index_path, f"{type(exc).__name__} reading it")
            return {}

    def _load_data(self, name):
        if not ours(self):
            return load_data(self, name)
        path = self._data_path(name)
        raw = _read(path)  # (FileNotFoundError is an OSError: Numba compiles again)
        if raw is None:
            raise OSError(f"damaged cache file {path}")
        head = len(_MAGIC) + 32
        if len(raw) < head or not raw.startswith(_MAGIC) \
                or hashlib.sha256(raw[head:]).digest() != raw[len(_MAGIC):head]:
            _damaged(path, "its checksum does not match its contents")
            raise OSError(f"damaged cache file {path}")
        try:
            return pickle.loads(raw[head:])
        except Exception as exc:
            _damaged(path, f"{type(exc).__name__} reading it")
            raise OSError(f"damaged cache file {path}") from None

    def _save_data(self, name, data):
        if not ours(self):
            return save_data(self, name, data)
        blob = self._dump(data)
        with self._open_for_write(self._data_path(name)) as f:
            f.write(_MAGIC + hashlib.sha256(blob).digest() + blob)

    cls._load_index, cls._load_data, cls._save_data = _load_index, _load_data, _save_data
    cls._sleighsync_checked = True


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
        if stamp.is_file() and stamp.stat().st_size < 1024 \
                and stamp.read_bytes().strip() == digest.encode():  # (garbage: not equal)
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
