"""File output that never leaves a partial file: the project's one atomic writer."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from typing import Any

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


def read_json_marker(path: str, limit: int = 1 << 24) -> Any:
    """The JSON of the marker file ``path`` (a regular file, never a link, at most ``limit``
    bytes), or None when there is no such file or it does not parse."""
    import json
    import stat

    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > limit:
            return None
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def claim_folder(out: str, marker: str, is_ours: Callable[[str], bool], doc: Any,
                 what: str) -> bool:
    """Make ``out`` a folder of ``what`` (a reproduction, a swarm study), or refuse with
    ``ValueError``: a new or empty folder gets the JSON ``doc`` as ``out/marker`` before anything
    else is written (returns True); a folder that ``is_ours`` is taken as it is (False); any
    other folder is refused, none of its files touched."""
    import json

    if os.path.lexists(out) and not os.path.isdir(out):
        raise ValueError(f"--out {out!r} is a file, not a folder")
    if os.path.isdir(out) and os.listdir(out):
        if is_ours(out):
            return False
        names = sorted(os.listdir(out))
        more = f" and {len(names) - 3} more" if len(names) > 3 else ""
        why = f"its {marker} is not a {what}'s" if marker in names else f"no {marker}"
        raise ValueError(f"--out {out!r} holds files that are no {what} "
                         f"({', '.join(names[:3])}{more}; {why}): choose an empty or new folder")
    os.makedirs(out, exist_ok=True)
    text = json.dumps(doc, indent=1) + "\n"

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    write_atomic(os.path.join(out, marker), write)
    return True
