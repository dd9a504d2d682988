"""The compile cache is dropped when any compiled module's source changes."""

from __future__ import annotations

from pathlib import Path

import pytest

from sleighsync.engine import _jitcache


@pytest.mark.parametrize("custom", [False, True])
def test_cache_cleared_on_source_change(tmp_path, monkeypatch, custom):
    src = tmp_path / "engine"
    src.mkdir()
    if custom:  # NUMBA_CACHE_DIR: Numba keeps the kernels elsewhere, and so must the guard
        monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba-cache"))
    else:
        monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(_jitcache, "_HERE", src)
    (src / "model.py").write_text("x = 1\n")
    cache = _jitcache.cache_dir()
    assert (cache.parent == tmp_path / "numba-cache") if custom else (cache == src / "__pycache__")
    _jitcache.sync_cache()
    (cache / "ensemble.run_batch-1.py311.nbi").write_text("index")
    (cache / "ensemble.run_batch-1.py311.1.nbc").write_text("code")
    (cache / "model.cpython-311.pyc").write_text("bytecode")
    _jitcache.sync_cache()  # unchanged source: the cache stays
    assert (cache / "ensemble.run_batch-1.py311.nbi").exists()
    (src / "model.py").write_text("x = 2\n")
    _jitcache.sync_cache()  # changed source: kernels go, bytecode stays
    assert not list(cache.glob("*.nb*"))
    assert (cache / "model.cpython-311.pyc").exists()
    (cache / "ensemble.run_batch-1.py311.nbi").write_text("index")
    (src / "new_kernel.py").write_text("y = 1\n")  # a module no list names: still covered
    _jitcache.sync_cache()
    assert not list(cache.glob("*.nb*"))


def test_custom_cache_dir_is_where_numba_puts_the_engine(tmp_path, monkeypatch):
    from numba.core import caching

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    here = Path(_jitcache.__file__).parent
    numba_sub = caching._CacheLocator.get_suitable_cache_subpath(str(here / "model.py"))
    assert _jitcache.cache_dir() == tmp_path / numba_sub


RACE = r"""
import sys
from pathlib import Path
root, guarded = sys.argv[1], sys.argv[2] == "1"
sys.path.insert(0, root)
from sleighsync.engine import _jitcache
folder = Path(root) / "eng"
if guarded:
    _jitcache.install_locator(folder, _jitcache.folder_digest(folder))
from eng.a import f
print(f())
"""


@pytest.mark.slow  # two compiles in fresh processes per case
@pytest.mark.parametrize("guarded", [True, False])
def test_a_kernel_compiled_from_other_sources_is_never_loaded(tmp_path, guarded):
    """The race of two processes around an edit: a kernel saved from the old sources after the
    cache was cleared. Numba stamps it with its own file's hash only, so after an edit of a
    callee in another file it would be loaded again (the unguarded case shows it); stamped
    with the folder's digest it is compiled again."""
    import os
    import subprocess
    import sys

    eng = tmp_path / "eng"
    eng.mkdir()
    (eng / "__init__.py").write_text("")
    (eng / "a.py").write_text("from numba import njit\nfrom .b import g\n\n\n"
                              "@njit(cache=True)\ndef f():\n    return g()\n")
    (eng / "b.py").write_text("from numba import njit\n\n\n@njit\ndef g():\n    return 1\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run() -> str:
        out = subprocess.run([sys.executable, "-c", RACE, str(tmp_path), str(int(guarded))],
                             env=env, capture_output=True, text=True, check=True)
        return out.stdout.strip()

    assert run() == "1"  # compiled and saved from the old sources (the late writer)
    (eng / "b.py").write_text("from numba import njit\n\n\n@njit\ndef g():\n    return 2\n")
    # unguarded: the stale kernel runs (should Numba ever track callees, drop that case)
    assert run() == ("2" if guarded else "1")


def test_every_engine_kernel_is_stamped_with_the_engine_digest():
    """Each cached kernel of the engine is declared through _jitcache.njit, so its cache
    carries the digest of the sources this process read (a plain numba.njit would not)."""
    import importlib
    import pkgutil

    from numba.core.registry import CPUDispatcher

    import sleighsync.engine as engine

    found = 0
    for info in pkgutil.iter_modules(engine.__path__):
        mod = importlib.import_module(f"sleighsync.engine.{info.name}")
        for name, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher) and obj._cache.__class__.__name__ != "NullCache" \
                    and obj.py_func.__module__.startswith("sleighsync.engine"):
                locator = obj._cache._impl.locator
                assert type(locator).__name__.startswith("Sleighsync"), f"{info.name}.{name}"
                assert locator.get_source_stamp()[1] == _jitcache.folder_digest(), name
                found += 1
    assert found >= 20


DAMAGE = r"""
import sys
from pathlib import Path
root = sys.argv[1]
sys.path.insert(0, root)
from sleighsync.engine import _jitcache
folder = Path(root) / "eng"
_jitcache.install_locator(folder, _jitcache.folder_digest(folder))
from eng.a import f
print(repr(f(0.3)))
"""


def _damage(cache: Path, kind: str) -> list[Path]:
    """Damage the cache files of ``cache``: ``nbc`` truncates the data files to half, ``nbi``
    overwrites the index with garbage, ``fifo`` replaces the data files by FIFOs."""
    import os

    files = sorted(cache.rglob(f"*.{'nbi' if kind == 'nbi' else 'nbc'}"))
    assert files, f"no cache files in {cache}"
    for p in files:
        if kind == "nbc":
            data = p.read_bytes()
            p.write_bytes(data[: len(data) // 2])
        elif kind == "nbi":
            p.write_bytes(b"\x80\x04garbage, not a pickle" * 10)
        elif kind == "dir":  # a folder in the file's place
            p.unlink()
            p.mkdir()
            (p / "x").write_text("x")
        else:
            p.unlink()
            os.mkfifo(p)
    return files


@pytest.mark.parametrize("kind", ["nbc", "nbi", "fifo", "dir"])
def test_a_damaged_cache_is_removed_and_compiled_again_with_one_warning(tmp_path, kind):
    """A truncated data file gave an UnpicklingError traceback, a garbage index another, a FIFO
    hung the reader: now the file is removed, the kernel compiled again (the same numbers), one
    warning said so, and the next process finds a healthy cache."""
    import os
    import subprocess
    import sys

    eng = tmp_path / "eng"
    eng.mkdir()
    (eng / "__init__.py").write_text("")
    (eng / "a.py").write_text("import math\nfrom numba import njit\n\n\n@njit(cache=True)\n"
                              "def f(x):\n    return math.sin(x) * math.exp(x)\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run() -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-c", DAMAGE, str(tmp_path)], env=env,
                              capture_output=True, text=True, timeout=120)

    first = run()
    assert first.returncode == 0 and first.stderr == "", first.stderr
    _damage(tmp_path / "cache", kind)
    second = run()
    assert second.returncode == 0 and "Traceback" not in second.stderr, second.stderr
    assert second.stdout == first.stdout  # the same number, compiled again
    assert second.stderr.count("was damaged") == 1, second.stderr
    assert "compiled again" in second.stderr
    third = run()  # the recompiled kernel was saved anew, checksummed
    assert third.returncode == 0 and third.stderr == "" and third.stdout == first.stdout
    assert not any(p.is_fifo() for p in (tmp_path / "cache").rglob("*"))
    assert not any(p.is_dir() and p.suffix in (".nbi", ".nbc")
                   for p in (tmp_path / "cache").rglob("*"))


@pytest.mark.slow  # compiles the engine in a fresh cache, then its runner again
def test_the_engine_with_a_damaged_cache_gives_the_same_numbers_and_one_warning(tmp_path):
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "SLEIGHSYNC_AOT": "0"}
    cmd = [sys.executable, "-m", "sleighsync", "simulate", "--t-end", "30", "--json"]

    def run() -> tuple[dict, str]:
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
        return json.loads(r.stdout), r.stderr

    ref, err = run()
    assert "damaged" not in err
    cache = tmp_path / "cache"
    for kind in ("nbc", "nbi"):
        files = [p for p in _damage(cache, kind) if "run_lanes" in p.name or kind == "nbi"]
        assert files
        got, err = run()
        assert got["ubar"] == ref["ubar"] and got["n_steps"] == ref["n_steps"]
        warned = [ln for ln in err.splitlines() if "was damaged" in ln]
        assert len(warned) == 1 and warned[0].startswith("sleighsync: warning: the compiled-"
                                                         "engine cache file"), err


def test_a_garbage_stamp_clears_the_cache_instead_of_failing(tmp_path, monkeypatch):
    src = tmp_path / "engine"
    src.mkdir()
    (src / "model.py").write_text("x = 1\n")
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(_jitcache, "_HERE", src)
    cache = _jitcache.cache_dir()
    cache.mkdir()
    (cache / "sleighsync-jit.stamp").write_bytes(b"\xff\xfe not UTF-8 \x80")  # before: an
    (cache / "model.f-1.py311.nbi").write_text("index")  # UnicodeDecodeError at import
    _jitcache.sync_cache()
    assert not (cache / "model.f-1.py311.nbi").exists()
    assert (cache / "sleighsync-jit.stamp").read_text() == _jitcache.folder_digest(src)
