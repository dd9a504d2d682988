"""Dask failures end in one line and a resumable store (issue #29, defects 9 and 14): a lost
scheduler, a scheduler whose workers are all gone (after ``--worker-timeout``), and worker
counts beyond the bound, refused before any process starts.

Clusters are in-process LocalClusters on 127.0.0.1 (``processes=False``); a scheduler or its
workers are "killed" by closing them from a thread that polls the store, with a deadline.
"""

from __future__ import annotations

import glob
import logging
import os
import threading
import time

import distributed
import pandas as pd
import pytest

from sleighsync import load_sweep
from sleighsync.cli import main
from sleighsync.limits import max_workers
from sleighsync.sweep import ClusterLost, SweepSpec, make_backend, run_sweep

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = os.path.join(ROOT, "src", "sleighsync", "examples", "sweep-small.toml")


def _spec_file(tmp_path) -> str:
    """sweep-small in 12 chunks of 4 runs of 300 s: long enough to act after the first."""
    with open(SMALL) as fh:
        text = fh.read()
    path = tmp_path / "spec.toml"
    path.write_text(text.replace("t_end = 100.0", "t_end = 300.0")
                    .replace("average_periods = 10", "average_periods = 20")
                    .replace("chunk_size = 8", "chunk_size = 4"))
    return str(path)


def _cluster() -> distributed.LocalCluster:
    return distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                    protocol="tcp", host="127.0.0.1",
                                    dashboard_address="127.0.0.1:0",
                                    silence_logs=logging.CRITICAL)


def _after_first_chunk(out, action, deadline: float = 120.0) -> threading.Thread:
    """Run ``action()`` once the store holds its first chunk file (polled, with a deadline)."""
    def watch():
        end = time.monotonic() + deadline
        while time.monotonic() < end:
            if glob.glob(os.path.join(out, "results", "chunk-*.parquet")):
                action()
                return
            time.sleep(0.02)

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    return t


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ref")
    run_sweep(_spec_file(tmp), tmp / "store")
    return load_sweep(tmp / "store")


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_a_lost_scheduler_is_one_line_and_resume_completes(tmp_path, capsys, reference):
    spec = _spec_file(tmp_path)
    out = str(tmp_path / "store")
    cl = _cluster()
    try:
        watcher = _after_first_chunk(out, lambda: cl.sync(cl.scheduler.close))
        t0 = time.monotonic()
        rc = main(["sweep", spec, "--out", out, "--scheduler", cl.scheduler_address, "--quiet"])
        elapsed = time.monotonic() - t0
        watcher.join(timeout=5)
    finally:
        cl.close()
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err and "CancelledError" not in err, err
    assert err.count("\n") == 1, err  # --quiet: the error line alone
    assert err.startswith("sleighsync: error: lost the connection to the Dask scheduler at "
                          "tcp://127.0.0.1:") and "--resume" in err
    assert "failed on the cluster" not in err  # no chunk is blamed
    assert elapsed < 60  # it did not wait out the client's reconnection attempts
    kept = load_sweep(out, verified_only=True)
    assert 0 < len(kept) < 48 and not kept.attrs["complete"]
    cl2 = _cluster()
    try:
        assert main(["sweep", "--resume", "--out", out, "--scheduler", cl2.scheduler_address,
                     "--quiet"]) == 0
    finally:
        cl2.close()
    pd.testing.assert_frame_equal(load_sweep(out), reference, check_exact=True)


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_all_workers_lost_stops_after_the_worker_timeout_and_resume_completes(tmp_path,
                                                                              reference):
    spec = SweepSpec.load(_spec_file(tmp_path))
    out = str(tmp_path / "store")
    cl = _cluster()
    client = distributed.Client(cl)
    try:
        watcher = _after_first_chunk(out, lambda: cl.scale(0))
        t0 = time.monotonic()
        with pytest.warns(UserWarning, match="has no worker: waiting up to 2 s"), \
                pytest.raises(ClusterLost) as info:
            run_sweep(spec, out, backend="dask", scheduler=cl.scheduler_address,
                      worker_timeout=2.0)
        assert time.monotonic() - t0 < 90  # it waited forever before
        watcher.join(timeout=5)
        msg = str(info.value)
        assert "\n" not in msg and "has had no worker for 2 s (--worker-timeout)" in msg
        assert "stored" in msg and "--resume" in msg
        kept = load_sweep(out, verified_only=True)
        assert 0 < len(kept) < 48
        cl.scale(1)
        client.wait_for_workers(1, timeout=60)
        res = run_sweep(None, out, resume=True, backend="dask", scheduler=cl.scheduler_address)
        assert res.resumed and res.computed_chunks == 12 - len(kept) // 4
    finally:
        client.close()
        cl.close()
    pd.testing.assert_frame_equal(load_sweep(out), reference, check_exact=True)


def test_worker_counts_are_bounded_before_any_process_starts(tmp_path, capsys, monkeypatch):
    started = []

    class NoCluster:
        def __init__(self, *a, **kw):
            started.append(kw.get("n_workers"))
            raise RuntimeError("a LocalCluster was started")

    monkeypatch.setattr(distributed, "LocalCluster", NoCluster)
    big = str(max_workers() + 1)
    for args, opt in ((["--dask-local", "1000"], "--dask-local"),
                      (["--dask-local", big], "--dask-local"),
                      (["--backend", "dask", "--workers", "1000"], "--workers"),
                      (["--workers", "100000"], "--workers")):
        out = tmp_path / f"s{len(started)}-{opt}-{args[-1]}"
        assert main(["sweep", SMALL, "--out", str(out), *args]) == 2
        err = capsys.readouterr().err
        assert f"`{opt}` must be an integer in [1, {max_workers()}] (4 per core" in err, err
        assert err.count("\n") == 1
        assert not out.exists()  # nothing written either
    assert started == []
    with pytest.raises(ValueError, match="--worker-timeout must be a number of seconds > 0"):
        make_backend("dask", dask_local=1, worker_timeout=0)
    assert main(["sweep", SMALL, "--out", str(tmp_path / "t"), "--dask-local", "1",
                 "--worker-timeout", "-1"]) == 2
    assert "--worker-timeout must be a number of seconds > 0" in capsys.readouterr().err
