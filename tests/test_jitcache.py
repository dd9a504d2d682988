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
