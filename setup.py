"""The one build step ``pyproject.toml`` cannot declare: the engine's one-lane runner compiled
ahead of time (``src/sleighsync/engine/aot.py`` says why and how), as an optional extension.

Numba compiles the runner for the ``x86-64-v3`` CPU level and links it with its module glue
(``numba.pycc``, about 30 s), and the extension goes into the wheel (or, for ``pip install
-e``, next to the sources). If any of it fails (no C or C++ compiler, no Python headers, no
``numba.pycc``, not x86-64), the package is built without it, with a warning, and every run
compiles just in time as before (``sleighsync warm`` says which).
"""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile
import warnings
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.errors import CompileError

SRC = Path(__file__).resolve().parent / "src"
sys.path.insert(0, str(SRC))  # the engine of these sources, not an installed one


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def aot_extensions() -> list[Extension]:
    """The AOT runner's extension (named for the engine's sources), or none where it cannot
    be made."""
    try:
        from sleighsync.engine import aot

        if not aot.buildable():
            raise RuntimeError("it is compiled for x86-64 only")
        name = aot.module_name()
    except Exception as exc:  # noqa: BLE001 - any failure: build without it, and say so
        warnings.warn(f"sleighsync: building without the ahead-of-time runner "
                      f"({_first_line(exc)}); the first run will compile it", stacklevel=1)
        return []
    # optional: a failure to compile or link it warns instead of failing the build
    return [Extension(f"sleighsync.engine.{name}", sources=[], optional=True)]


class BuildExt(build_ext):
    """setuptools' ``build_ext``; the AOT runner's extension is made by ``numba.pycc``."""

    def build_extension(self, ext):
        from sleighsync.engine import aot

        if ext.name != f"sleighsync.engine.{aot.module_name()}":
            return super().build_extension(ext)
        path = Path(self.get_ext_fullpath(ext.name))
        try:
            aot.build(str(path.parent), path.name)  # (and its checksum file next to it)
        except Exception as exc:  # noqa: BLE001 - Numba's or the compiler's errors, for `optional`
            raise CompileError(f"numba.pycc could not build {ext.name}: "
                               f"{_first_line(exc)}") from exc

    def copy_extensions_to_source(self):
        """For ``pip install -e``: the extensions into the sources, and the AOT runner's
        checksum file with it (``engine.aot`` loads the extension only when they agree)."""
        super().copy_extensions_to_source()
        from sleighsync.engine import aot

        for ext in self.extensions:
            name = self.get_ext_filename(self.get_ext_fullname(ext.name))
            built = aot.checksum_path(Path(self.build_lib) / name)
            if built.exists():
                shutil.copyfile(built, aot.checksum_path(Path(self.get_ext_fullpath(ext.name))))


# an empty compile cache of its own: the build reads no kernel cached by another run (the
# runner and every kernel it calls compile from these sources) and leaves none behind
os.environ["NUMBA_CACHE_DIR"] = _cache = tempfile.mkdtemp(prefix="sleighsync-aot-")
atexit.register(shutil.rmtree, _cache, ignore_errors=True)
setup(ext_modules=aot_extensions(), cmdclass={"build_ext": BuildExt})
