"""File output that never leaves a partial file: the project's one atomic writer."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable

TMP_PREFIX = ".tmp-"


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
        os.replace(tmp, path)
        _fsync_dir(folder)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
