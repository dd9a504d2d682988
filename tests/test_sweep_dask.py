"""The Dask backend on a real LocalCluster (127.0.0.1, 2 single-threaded worker processes).

One cluster serves the module; the worker-kill test runs last because it restarts a worker.
"""

from __future__ import annotations

import json
import logging
import os
import signal

import distributed
import pandas as pd
import pytest

from sleighsync import load_sweep
from sleighsync.cli import main
from sleighsync.sweep import SweepSpec, run_sweep

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = os.path.join(ROOT, "src", "sleighsync", "examples", "sweep-small.toml")

pytestmark = [pytest.mark.timeout(180), pytest.mark.slow]  # real clusters: seconds each


@pytest.fixture(scope="module")
def cluster():
    cl = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                  silence_logs=logging.CRITICAL)
    client = distributed.Client(cl)
    try:
        yield cl, client
    finally:
        client.close()
        cl.close()


@pytest.fixture(scope="module")
def local_small(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "store"
    run_sweep(SMALL, out, backend="local")
    return load_sweep(out)


def test_dask_cluster_gives_the_local_table_bit_for_bit(cluster, local_small, tmp_path):
    cl, _ = cluster
    out = tmp_path / "dask"
    assert cl.scheduler_address.startswith("tcp://127.0.0.1:")
    rc = main(["sweep", SMALL, "--out", str(out), "--scheduler", cl.scheduler_address,
               "--quiet"])
    assert rc == 0
    got = load_sweep(out)
    pd.testing.assert_frame_equal(got, local_small, check_exact=True)
    m = got.attrs
    assert m["complete"] and len(got) == 48


def test_cli_dask_local_starts_and_closes_its_own_cluster(local_small, tmp_path, capsys):
    out = tmp_path / "dask-local"
    assert main(["sweep", SMALL, "--out", str(out), "--dask-local", "2"]) == 0
    captured = capsys.readouterr()
    assert "sweep done: 48/48 trajectories" in captured.out and "on dask" in captured.out
    assert "48/48 trajectories (100.0%)" in captured.err  # plain progress lines off a terminal
    pd.testing.assert_frame_equal(load_sweep(out), local_small, check_exact=True)
    with open(out / "manifest.json") as fh:
        run = json.load(fh)["runs"][-1]
    assert run["backend"] == "dask" and run["workers"] == 2 and run["local_cluster"] is True


class KillOneWorker:
    """Progress hook: after the first finished chunk, SIGKILL a worker that is busy."""

    def __init__(self, client):
        self.client = client
        self.killed: list[int] = []
        self.busy_keys: list = []
        self.done = 0

    def start(self, total, done):
        self.total = total

    def advance(self, n):
        self.done += n
        if self.killed:
            return
        pids = self.client.run(os.getpid)
        for addr, keys in self.client.processing().items():
            if keys and addr in pids:
                self.busy_keys = list(keys)
                os.kill(pids[addr], signal.SIGKILL)
                self.killed.append(pids[addr])
                return

    def close(self):
        pass


def test_killed_worker_mid_sweep_still_completes_every_row(cluster, tmp_path):
    cl, client = cluster
    with open(SMALL) as fh:
        text = fh.read()
    spec = SweepSpec.from_toml(text.replace("t_end = 100.0", "t_end = 300.0")
                               .replace("average_periods = 10", "average_periods = 20")
                               .replace("chunk_size = 8", "chunk_size = 4"))
    hook = KillOneWorker(client)
    res = run_sweep(spec, tmp_path / "dask", scheduler=cl.scheduler_address, backend="dask",
                    progress=hook)
    assert hook.killed and hook.busy_keys, "no worker was busy to be killed"
    assert hook.killed[0] not in client.run(os.getpid).values()  # that process is gone
    got = load_sweep(tmp_path / "dask")
    assert res.computed_chunks == 12 and got.attrs["complete"]
    assert list(got["task"]) == list(range(48))  # every row, none twice
    ref_out = tmp_path / "local"
    run_sweep(spec, ref_out)
    pd.testing.assert_frame_equal(got, load_sweep(ref_out), check_exact=True)


def test_unreachable_scheduler_is_one_line_within_the_timeout(tmp_path, capsys):
    import time

    t0 = time.perf_counter()
    rc = main(["sweep", SMALL, "--out", str(tmp_path / "s"), "--scheduler",
               "tcp://127.0.0.1:9", "--connect-timeout", "2"])
    err = capsys.readouterr().err
    assert rc == 2 and "connecting to tcp://127.0.0.1:9" in err
    assert "cannot connect within 2 s" in err
    assert time.perf_counter() - t0 < 20
    assert main(["sweep", SMALL, "--out", str(tmp_path / "s"), "--scheduler",
                 "tcp://127.0.0.1:9", "--connect-timeout", "0"]) == 2
    assert "--connect-timeout must be a number of seconds > 0" in capsys.readouterr().err
