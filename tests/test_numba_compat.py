"""What the engine relies on in Numba beyond its documented API (``engine/_numba_compat.py``),
and the typing behaviour that keeps a first run from compiling kernels twice. Each test names
the item it guards: a failure after a Numba upgrade says which one changed."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from numba import njit, types
from numba.core.datamodel import default_manager

from sleighsync.engine._numba_compat import ARRAY_FIELDS, borrowed, clone_function


def test_borrowed_copies_every_field_of_numbas_array_struct():
    """borrowed builds the array struct field by field: a field Numba adds would be left
    undefined (garbage shape or data), so the struct must have exactly these fields."""
    for ty in (types.float64[:], types.float64[:, ::1], types.Array(types.int64, 3, "C"),
               types.Array(types.bool_, 1, "C")):
        fields = tuple(default_manager.lookup(ty)._fields)
        assert fields == ARRAY_FIELDS, f"borrowed: Numba's array struct is now {fields}"


@njit(cache=False)
def _total(a, rows):
    s = 0.0
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            s += a[i, j] * rows[i]
    return s


@njit(cache=False)
def _many_calls(a, rows, n):
    s = 0.0
    for _ in range(n):
        s += _total(borrowed(a), borrowed(rows))  # each call increfs and decrefs NULL
    t = borrowed(a)[1]  # a view of a borrowed view, as the runner's borrowed(Pm)[k]
    return s, t[2] + a.strides[0] + borrowed(a).strides[0]


def test_borrowed_arrays_read_the_same_data_and_survive_reference_counting():
    a = np.arange(12.0).reshape(3, 4)
    rows = np.array([1.0, -2.0, 0.5])
    s, x = _many_calls(a, rows, 1000)
    assert s == 1000 * _total(a, rows)
    assert x == a[1, 2] + 2 * a.strides[0]


def test_nrt_ignores_a_null_meminfo_in_a_fresh_process():
    """The calls above must not touch the (NULL) meminfo: NRT's incref and decref test it for
    NULL. Were that test gone, this process would crash (so it runs in a child)."""
    code = textwrap.dedent("""
        import numpy as np
        from numba import njit
        from sleighsync.engine._numba_compat import borrowed

        @njit
        def inner(a):
            return a.sum()

        @njit
        def outer(a, n):
            s = 0.0
            for _ in range(n):
                s += inner(borrowed(a))
            return s

        a = np.ones(5)
        assert outer(a, 100000) == 500000.0
        print("ok")
    """)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "ok", (
        f"borrowed: NRT no longer ignores a NULL meminfo (exit {p.returncode}): "
        f"{p.stderr[-2000:]}")


def test_typed_constants_do_not_make_a_second_specialisation():
    """model.rhs passes np.int64(0) and the runner np.bool_(False) instead of the literals:
    Numba compiles a callee again for Literal[int](0) or Literal[bool](False) arguments (the
    field and dense_eval twice on a first run), not for NumPy scalars."""

    @njit
    def callee(a, i, flag):
        return a[i] + (1.0 if flag else 0.0)

    @njit
    def typed(a, n):
        return callee(a, np.int64(0), np.bool_(False)) + callee(a, n, n < 0)

    typed(np.ones(3), 1)
    sigs = [str(s) for s in callee.signatures]
    assert len(sigs) == 1 and "Literal" not in sigs[0], (
        f"np.int64(0) / np.bool_(False) are typed as literals now: {sigs}")


@pytest.mark.slow
def test_engine_kernels_compile_no_literal_specialisation(tmp_path):
    """A first run (an empty compile cache, so every callee is compiled in the process) with
    samples and stroboscopic samples, batch and single: the field and the dense output exist
    for runtime-typed arguments only."""
    code = textwrap.dedent("""
        from sleighsync import build_system, run_ensemble
        from sleighsync.engine import _runner, model

        run_ensemble([build_system()] * 5, 20.0, average_periods=2, sample_interval=1.0)
        run_ensemble([build_system()], 20.0, average_periods=2, sample_interval=1.0)
        for f in (_runner.dense_eval, model._rhs_one, model.rhs):
            print(f.__name__, len(f.signatures), sum("Literal" in str(s) for s in f.signatures))
    """)
    p = subprocess.run([sys.executable, "-W", "ignore", "-c", code], capture_output=True,
                       text=True, timeout=600,
                       env=dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path)))
    assert p.returncode == 0, p.stderr[-2000:]
    for line in p.stdout.splitlines():
        name, n_sigs, n_literal = line.split()
        assert int(n_sigs) >= 1 and n_literal == "0", line


MODULE = """
from sleighsync.engine._numba_compat import clone_function
from numba import njit

K = 0


def body(x):
    return x + K


ONE = njit(cache=True)(clone_function(body, "body_one", K=1))
TWO = njit(cache=True)(clone_function(body, "body_two", K=2))
"""


def test_clones_have_their_own_cache_entries(tmp_path):
    """clone_function: two clones of one function, each cached under its own name; a second
    process loads each one's own machine code from the cache (no compile, no mix-up)."""
    (tmp_path / "clonemod.py").write_text(MODULE)
    run = ("import clonemod as m\n"
           "r = m.ONE(10), m.TWO(10)\n"
           "print(*r, *(sum(f.stats.cache_hits.values()) for f in (m.ONE, m.TWO)))")
    env = dict(os.environ, PYTHONPATH=str(tmp_path) + os.pathsep + os.environ.get(
        "PYTHONPATH", ""), NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    outs = [subprocess.run([sys.executable, "-c", run], capture_output=True, text=True,
                           env=env, cwd=tmp_path, timeout=120) for _ in range(2)]
    for p in outs:
        assert p.returncode == 0, p.stderr[-2000:]
    first, second = (p.stdout.split() for p in outs)
    assert first == ["11", "12", "0", "0"], first  # compiled
    assert second == ["11", "12", "1", "1"], (
        f"clone_function: a second process did not load each clone from the cache: {second}")
    names = sorted(f.name for f in (tmp_path / "cache").rglob("*.nbi"))
    assert len(names) == 2 and any("body_one" in n for n in names) and any(
        "body_two" in n for n in names), names


def test_clone_keeps_the_original_and_swaps_only_the_named_globals():
    def f(x):
        return x * np.float64(SCALE)  # noqa: F821 (a global of the clone)

    g = clone_function(f, "g", SCALE=3.0)
    assert g.__name__ == g.__qualname__ == "g" and g.__module__ == f.__module__
    assert g(2.0) == 6.0 and "SCALE" not in f.__globals__
