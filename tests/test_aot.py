"""The one-lane runner compiled ahead of time (``engine.aot``) is the JIT runner to the bit, is
used only where it may be (its argument types, the calling thread, these sources), and a run
with it in an empty compile cache compiles no runner.

``make install`` builds the extension next to the sources (``setup.py``). After an edit of the
engine its name no longer matches the sources; then the fixture builds one for them (about
35 s) as ``make aot`` does, into the engine folder (under a lock: with ``pytest -n 2`` one
worker builds while the other waits), or a temporary one where that is not writable, so these
tests check the code as it is.
"""

from __future__ import annotations

import fcntl
import importlib
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from helpers import random_system

import sleighsync.engine
from sleighsync import build_system, run_ensemble
from sleighsync.engine import aot, ensemble

pytestmark = pytest.mark.skipif(not (aot.buildable() and aot.host_has_v3()),
                                reason="the ahead-of-time runner is built for x86-64-v3 CPUs")


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The AOT runner for these sources: the installed one, or one built now."""
    aot._cache.clear()
    if not aot.available():
        shared = tmp_path_factory.getbasetemp().parent  # (the same for every xdist worker)
        with open(shared / "sleighsync-aot.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            importlib.invalidate_caches()
            aot._cache.clear()
            if not aot.available():  # (else the other worker built it meanwhile)
                build = [sys.executable, "-m", "sleighsync.engine.aot"]
                try:
                    subprocess.run([*build, os.path.dirname(aot.__file__)], check=True,
                                   capture_output=True, timeout=900)
                except subprocess.CalledProcessError:  # a read-only engine folder
                    out = tmp_path_factory.mktemp("aot")
                    subprocess.run([*build, str(out)], check=True, capture_output=True,
                                   timeout=900)
                    sleighsync.engine.__path__.append(str(out))
        importlib.invalidate_caches()
        aot._cache.clear()
    assert aot.available(), aot.status()
    yield aot._load()[0]
    aot._cache.clear()


def _spy(monkeypatch):
    """Count the runs the AOT runner takes."""
    used = []
    real = aot.runner_for

    def runner_for(args):
        fn = real(args)
        used.append(fn is not None)
        return fn

    monkeypatch.setattr(aot, "runner_for", runner_for)
    return used


def _arrays(res):
    return [res.summary, res.final, res.status] + ([] if res.traj is None else [res.traj])


CASES = [(model, n) for model in ("consistent", "as-printed", "as-printed-signfix", "fixed")
         for n in (1, 2, 3)]


@pytest.mark.parametrize("model,n", CASES)
def test_aot_runner_gives_the_bits_of_the_jit_runner(installed, monkeypatch, model, n):
    rng = np.random.default_rng(n + 10 * len(model))
    system = random_system(rng, n, model=model)
    kw = dict(t_end=300.0, sample_interval=0.7, threads=1, errors="ignore")
    used = _spy(monkeypatch)
    got = run_ensemble([system], **kw)
    with aot.disabled():
        ref = run_ensemble([system], **kw)
    assert used == [True, False]  # the first run took it, the second did not
    for a, b in zip(_arrays(got), _arrays(ref), strict=True):
        assert a.tobytes() == b.tobytes()  # NaN padding included


def test_steady_and_detuned_runs_take_it_with_the_same_bits(installed, monkeypatch):
    used = _spy(monkeypatch)
    for kw in (dict(steady=True, t_max=3000.0), dict(t_end=500.0)):
        system = build_system(dphi=2.0, dOmega=0.0 if kw.get("steady") else 0.03)
        got = run_ensemble([system], errors="ignore", **kw)
        with aot.disabled():
            ref = run_ensemble([system], errors="ignore", **kw)
        for a, b in zip(_arrays(got), _arrays(ref), strict=True):
            assert a.tobytes() == b.tobytes()
    assert used == [True, False, True, False]


def test_only_the_main_thread_takes_it_one_chunk_after_another(installed, monkeypatch):
    """Three trajectories: one lane each. On one thread the chunk runs on the main thread (the
    AOT runner, which holds the GIL); on two threads, in the pool, and a run started from
    another thread (an explorer's job) take the JIT runner, which lets other threads run."""
    systems = [build_system(dphi=0.5 * k) for k in range(3)]
    used = _spy(monkeypatch)
    one = run_ensemble(systems, 200.0, threads=1)
    two = run_ensemble(systems, 200.0, threads=2)
    alone = run_ensemble(systems[:1], 200.0)
    out = {}
    job = threading.Thread(target=lambda: out.update(res=run_ensemble(systems[:1], 200.0)))
    job.start()
    job.join()
    assert used == [True, True]  # (the pool's chunks and the other thread never ask)
    assert one.summary.tobytes() == two.summary.tobytes()
    assert out["res"].summary.tobytes() == alone.summary.tobytes() == one.summary[:1].tobytes()


def test_other_types_other_methods_and_off_run_the_jit_runner(installed, monkeypatch):
    res = run_ensemble([build_system()], 50.0, method="dopri5", threads=1)  # another tableau
    assert res.status[0] == 0
    args = _runner_args()
    assert aot.runner_for(args) is installed
    for k, bad in ((0, args[0].astype(np.float32)), (14, np.zeros(4)[::2]),
                   (4, 1.0), (8, 1), (13, ensemble.TABLEAUX["dopri5"]), (5, np.float64(1.0)),
                   (12, 2**63)):
        assert aot.runner_for(args[:k] + (bad,) + args[k + 1:]) is None, k
    ro = args[0].copy()
    ro.flags.writeable = False
    assert aot.runner_for((ro,) + args[1:]) is None
    with aot.disabled():
        assert aot.runner_for(args) is None
    monkeypatch.setenv(aot.ENV, "0")
    assert aot.runner_for(args) is None


class _Sub(np.ndarray):
    """An ndarray subclass (typeof may type it as an array; the checks refuse it)."""


def test_its_quick_type_checks_imply_numba_typeof(installed):
    """runner_for checks each argument in about a microsecond instead of calling typeof; what
    a check accepts must have the signature's type exactly (a wrong type would be read as
    another, unchecked), while refusing more is safe (those run the JIT runner)."""
    from numba import typeof, types

    base = np.zeros((3, 4))
    candidates = [base, base[:, :2], base.T, np.zeros((3, 4), np.float32), np.zeros(4),
                  np.zeros(0), np.zeros((2, 0, 3)), np.zeros(3, np.int64), np.zeros(3, np.int32),
                  np.zeros(3, ">f8"), np.frombuffer(bytes(32)), np.zeros(5)[1::2], base.view(_Sub),
                  np.ma.zeros(4), 0, 2**63, -(2**63), 1.5, True, np.float64(1.0), np.int64(3),
                  np.bool_(True), None, [1.0], "x"]
    accepted = 0
    checks = aot._load()[2]
    for ok, t in zip(checks, aot.signature().args, strict=True):
        if ok is None:  # the tableau: by identity
            continue
        for v in candidates:
            if ok(v):
                accepted += 1
                assert typeof(v) == t, (t, v)
    assert accepted >= 10
    assert not any(aot._check(types.int32)(v) for v in candidates)  # a type it does not know
    args = _runner_args()
    assert all(ok is None or ok(a) for ok, a in zip(checks, args, strict=True))


def test_a_module_for_other_sources_methods_or_numba_is_not_loaded(installed, monkeypatch):
    """The module's name is a hash of what decides its code: another engine source digest,
    default method or Numba gives another name, so an extension built from the old ones is
    never found (and the JIT runner runs); so does a Numba told to compile otherwise."""
    import numba

    name = aot.module_name()
    assert aot.module_name(source_digest="0" * 64) != name
    assert aot.module_name(method="dopri5") != name
    monkeypatch.setattr(numba, "__version__", numba.__version__ + ".post1")
    assert aot.module_name() != name
    aot._cache.clear()
    assert not aot.available() and aot.runner_for(_runner_args()) is None
    assert "not installed for these sources" in aot.status()
    monkeypatch.undo()
    aot._cache.clear()
    assert aot.module_name() == name and aot.available()
    from numba.core import config

    monkeypatch.setattr(config, "CPU_NAME", "generic")  # the JIT would compile without FMA
    aot._cache.clear()
    assert not aot.available() and "NUMBA_CPU_NAME" in aot.status()
    monkeypatch.undo()
    aot._cache.clear()


def _runner_args(t_end=100.0):
    """The arguments run_batch passes for one default system."""
    s = build_system()
    ns = ensemble.n_state(s.n)
    g = ensemble._Group(s.n, ensemble.pack_params(s)[None], ensemble.initial_state(s)[None],
                        np.array([t_end / 2]), np.array([3]), np.full((1, 0, ns), np.nan),
                        np.full((1, ensemble.N_SF * s.n + ensemble.N_GF), np.nan),
                        np.full((1, ns), np.nan), np.zeros(1, dtype=np.int64))
    return (g.Pm, g.Y0, g.n, 0, 1, t_end, g.t_avg, g.n_avg, False, 1e-8, 1e-8, 1e-10, 10**7,
            ensemble.TABLEAUX[ensemble.DEFAULT_METHOD], np.zeros(0), g.traj, g.summ, g.final,
            g.status)


def test_a_first_run_in_an_empty_cache_compiles_no_runner(installed, tmp_path):
    """The cold start: with the AOT runner a first ``simulate`` in a fresh process with an empty
    compile cache writes no runner into it (only two one-line helpers compile)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    extra = list(sleighsync.engine.__path__[1:])  # the fixture's build, if any
    code = (f"import sleighsync, sleighsync.engine as e; e.__path__.extend({extra!r}); "
            "from sleighsync.engine import aot; assert aot.available(); "
            "sleighsync.simulate(sleighsync.build_system(), t_end=100.0)")
    subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                   timeout=300)
    written = sorted(p.name for p in tmp_path.rglob("*.nbi"))
    assert written and not any("run_lanes" in name or "_rhs" in name for name in written), \
        written


@pytest.mark.parametrize("damage", ["truncated", "garbage", "no checksum file", "empty"])
def test_a_damaged_extension_is_not_loaded_and_the_run_takes_the_jit(installed, tmp_path,
                                                                     damage):
    """A truncated extension would crash the process in the dynamic loader (SIGBUS, found by a
    fault-injection run), not raise ImportError: it is loaded only when its SHA-256 is the one
    its build wrote next to it. A damaged copy found first on the package's path: the run
    takes the JIT runner and says why, and exits 0."""
    so = next(f for folder in sleighsync.engine.__path__
              for f in Path(folder).glob(aot.module_name() + ".*.so"))
    bad = tmp_path / so.name
    data = so.read_bytes()
    bad.write_bytes({"truncated": data[:100_000], "empty": b"",
                     "garbage": data[:8192] + bytes(4096) + data[12288:]}.get(damage, data))
    if damage != "no checksum file":
        shutil.copyfile(aot.checksum_path(so), aot.checksum_path(bad))
    code = (f"import sleighsync, sleighsync.engine as e; e.__path__.insert(0, {str(tmp_path)!r});"
            "from sleighsync.engine import aot; import sleighsync.engine.ensemble; "
            "print(aot.status()); r = sleighsync.simulate(sleighsync.build_system(), "
            "t_end=100.0); print(repr(r.summary.ubar))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    status, ubar = out.stdout.strip().splitlines()[-2:]
    assert "just in time" in status and "does not match" in status, status
    assert ubar == repr(sleighsync.simulate(build_system(), t_end=100.0).summary.ubar)  # (AOT)


@pytest.mark.parametrize("value,off", [("0", True), ("no", True), (" False ", True),
                                       ("OFF", True), ("1", False), ("", False),
                                       ("yes", False)])
def test_the_environment_variable_turns_it_off(installed, monkeypatch, value, off):
    monkeypatch.setenv(aot.ENV, value)
    assert aot.available() is not off
    assert ("just in time" in aot.status()) is off
