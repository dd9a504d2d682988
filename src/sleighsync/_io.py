"""File output that never leaves a partial file: the project's one atomic writer."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable

TMP_PREFIX = ".tmp-"
PROBE_PREFIX = ".probe-"  # check_writable's probe: not a writer's temporary file


def _fsync_dir(path: str) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # some filesystems do not open directories
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_atomic(path: str, write: Callable[[str], None], prefix: str = TMP_PREFIX) -> None:
    """``write(tmp)`` into a hidden temporary file beside ``path``, fsync, rename, fsync the folder.

    A reader sees either the old file or the whole new one; a crash leaves at most a temporary
    file whose name starts with ``prefix`` (which resuming code may remove).
    """
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=prefix, suffix=os.path.splitext(path)[1])
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
        _fsync_dir(folder)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def check_writable(path: str, option: str) -> None:
    """Raise ``ValueError`` (one line naming ``option``) unless a file can be written at ``path``.

    The folder must exist: a mistyped folder is refused rather than created. Called before any
    computing, so that a bad output path never costs a finished result.
    """
    if not path or not str(path).strip():
        raise ValueError(f"{option} must name a file, got an empty path")
    full = os.path.abspath(path)
    if os.path.isdir(full):
        raise ValueError(f"{option} must name a file, but {path!r} is a directory")
    folder = os.path.dirname(full)
    if not os.path.isdir(folder):
        shown = os.path.dirname(os.path.normpath(str(path))) or folder
        if os.path.exists(folder):
            raise ValueError(f"{option}: {shown!r} is not a folder")
        raise ValueError(f"{option}: folder {shown!r} does not exist; create it first")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{option}: folder {folder!r} is not writable")
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=PROBE_PREFIX)
    except OSError as exc:
        raise ValueError(f"{option}: cannot write in {folder!r}: {exc.strerror}") from None
    os.close(fd)
    os.unlink(tmp)


def check_out_dir(path: str, option: str) -> None:
    """Raise ``ValueError`` unless ``path`` is a writable folder or can be made one in an
    existing folder (its parent must exist)."""
    if not path or not str(path).strip():
        raise ValueError(f"{option} must name a folder, got an empty path")
    full = os.path.abspath(path)
    if os.path.exists(full) and not os.path.isdir(full):
        raise ValueError(f"{option} must name a folder, but {path!r} is a file")
    if os.path.isdir(full):
        check_writable(os.path.join(full, "probe"), option)
    else:
        check_writable(full, option)  # the folder to be made: its parent must exist
