"""The compile cache is dropped when any compiled module's source changes."""

from __future__ import annotations

from sleighsync.engine import _jitcache


def test_cache_cleared_on_source_change(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(_jitcache, "_HERE", tmp_path)
    (tmp_path / "model.py").write_text("x = 1\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    _jitcache.sync_cache()
    (cache / "ensemble.run_batch-1.py311.nbi").write_text("index")
    (cache / "ensemble.run_batch-1.py311.1.nbc").write_text("code")
    (cache / "model.cpython-311.pyc").write_text("bytecode")
    _jitcache.sync_cache()  # unchanged source: the cache stays
    assert (cache / "ensemble.run_batch-1.py311.nbi").exists()
    (tmp_path / "model.py").write_text("x = 2\n")
    _jitcache.sync_cache()  # changed source: kernels go, bytecode stays
    assert not list(cache.glob("*.nb*"))
    assert (cache / "model.cpython-311.pyc").exists()
    (cache / "ensemble.run_batch-1.py311.nbi").write_text("index")
    (tmp_path / "new_kernel.py").write_text("y = 1\n")  # a module no list names: still covered
    _jitcache.sync_cache()
    assert not list(cache.glob("*.nb*"))
