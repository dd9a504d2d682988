"""The result store and the local backend: contents, resume, refusal, SIGKILL mid-sweep."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from sleighsync import build_system, load_sweep, run_ensemble
from sleighsync.cli import main
from sleighsync.sweep import SweepSpec, run_sweep

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = os.path.join(ROOT, "src", "sleighsync", "examples", "sweep-small.toml")
SLEIGHSYNC = os.path.join(os.path.dirname(sys.executable), "sleighsync")


@pytest.fixture(scope="module")
def small_store(tmp_path_factory):
    out = tmp_path_factory.mktemp("small") / "store"
    run_sweep(SMALL, out)
    return str(out)


def test_rows_equal_an_independent_ensemble_of_the_same_systems(small_store):
    df = load_sweep(small_store)
    spec = SweepSpec.load(SMALL)
    assert df.attrs["spec"] == spec.to_dict() and df.attrs["complete"]
    assert list(df["task"]) == list(range(48))
    # the inputs, rebuilt from numpy and build_system directly
    dphi = np.linspace(0.0, 2 * np.pi, 12, endpoint=False)
    draws = np.random.default_rng(7).uniform(0.0, 2 * np.pi, size=(4, 2))
    systems = [build_system(n_sleighs=2, dphi=d, theta0=list(th), B=1.0)
               for d in dphi for th in draws]
    ref = run_ensemble(systems, 100.0, average_periods=10, threads=1).table(inputs=False)
    np.testing.assert_array_equal(df["dphi"], np.repeat(dphi, 4))
    np.testing.assert_array_equal(df[["theta0_1", "theta0_2"]], np.tile(draws, (12, 1)))
    np.testing.assert_array_equal(df["theta0_draw"], np.tile(np.arange(4), 12))
    for col in ref.columns:
        np.testing.assert_array_equal(df[col].to_numpy(), ref[col].to_numpy(), err_msg=col)
    # the raw Parquet dataset reads back in task order, one file per chunk
    raw = pd.read_parquet(os.path.join(small_store, "results"))
    assert list(raw["task"]) == list(range(48))
    assert sorted(os.listdir(os.path.join(small_store, "results"))) == \
        [f"chunk-{c:06d}.parquet" for c in range(6)]


def test_manifest_records_spec_versions_platform_and_chunks(small_store):
    with open(os.path.join(small_store, "manifest.json")) as fh:
        m = json.load(fh)
    assert m["spec"] == SweepSpec.load(SMALL).to_dict()
    assert m["package_version"] and "git_revision" in m and m["platform"]["cpu_count"] >= 1
    assert m["finished_chunks"] == list(range(6)) and m["complete"] is True
    assert set(m["chunk_seconds"]) == {str(c) for c in range(6)}
    assert m["runs"][0]["chunks_computed"] == 6 and m["runs"][0]["wall_seconds"] > 0


def test_rerun_computes_only_missing_chunks_and_cleans_partial_files(small_store, tmp_path,
                                                                     capsys):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(small_store, out)
    before = load_sweep(out)
    for c in (1, 4):
        os.unlink(out / "results" / f"chunk-{c:06d}.parquet")
    (out / "results" / ".tmp-dead.parquet").write_bytes(b"PAR1 half a file")  # a killed writer
    assert main(["sweep", SMALL, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "32/48 trajectories already done" in err
    with open(out / "manifest.json") as fh:
        assert json.load(fh)["runs"][-1]["chunks_computed"] == 2
    assert sorted(os.listdir(out / "results")) == [f"chunk-{c:06d}.parquet" for c in range(6)]
    pd.testing.assert_frame_equal(load_sweep(out), before, check_exact=True)
    # --resume without a spec uses the stored one: nothing left to do
    assert main(["sweep", "--resume", "--out", str(out), "--quiet"]) == 0


def test_different_spec_is_refused_unless_force(small_store, tmp_path, capsys):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(small_store, out)
    other = tmp_path / "other.toml"
    with open(SMALL) as fh:
        other.write_text(fh.read().replace("seed = 7", "seed = 8").replace("num = 12", "num = 2"))
    assert main(["sweep", str(other), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "holds a different sweep" in err and "--force" in err and err.count("\n") == 1
    assert len(load_sweep(out)) == 48  # untouched
    assert main(["sweep", str(other), "--out", str(out), "--force", "--quiet"]) == 0
    df = load_sweep(out)
    assert len(df) == 8 and df.attrs["spec"]["axes"]["theta0"]["seed"] == 8
    assert main(["sweep", "--resume", "--out", str(tmp_path / "none")]) == 2
    assert "no sweep store" in capsys.readouterr().err


def test_sweep_info_shows_spec_progress_statuses_rows(small_store, capsys):
    assert main(["sweep-info", small_store, "--rows", "2"]) == 0
    out = capsys.readouterr().out
    assert "[axes.theta0]" in out and "seed = 7" in out
    assert "progress: 6/6 chunks, 48/48 trajectories" in out and "status: ok 48" in out
    assert SweepSpec.from_toml(out.split("# spec:\n")[1].split("\nprogress:")[0]) == \
        SweepSpec.load(SMALL)


KILL_SPEC = """
[system]
t_end = 400.0
average_periods = 20
[axes.dphi]
start = 0.0
stop = "2*pi"
num = 40
endpoint = false
[axes.theta0]
uniform = [0.0, "2*pi"]
samples = 3
seed = 11
[run]
chunk_size = 4
"""


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_sigkill_mid_sweep_then_resume_equals_uninterrupted_run(tmp_path):
    spec_path = tmp_path / "kill.toml"
    spec_path.write_text(KILL_SPEC)
    out = tmp_path / "killed"
    results = out / "results"
    cmd = [SLEIGHSYNC, "sweep", str(spec_path), "--out", str(out), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if results.is_dir() and sum(f.startswith("chunk-") for f in os.listdir(results)) >= 3:
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the sweep finished (or died) before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    done_at_kill = [f for f in os.listdir(results) if f.startswith("chunk-")]
    assert 3 <= len(done_at_kill) < 30
    for f in done_at_kill:  # every file there is whole
        assert pq.read_metadata(results / f).num_rows == 4
    resumed = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    with open(out / "manifest.json") as fh:
        m = json.load(fh)
    assert m["runs"][-1]["chunks_computed"] == 30 - len(done_at_kill) and m["complete"]
    assert sorted(os.listdir(results)) == [f"chunk-{c:06d}.parquet" for c in range(30)]
    ref_out = tmp_path / "straight"
    run_sweep(SweepSpec.load(spec_path), ref_out)
    got, ref = load_sweep(out), load_sweep(ref_out)
    assert list(got["task"]) == list(range(120))  # every row, none twice
    pd.testing.assert_frame_equal(got, ref, check_exact=True)


def test_damaged_chunk_is_set_aside_and_recomputed(tmp_path):
    """A chunk file damaged from outside (not by our atomic writer) is detected on resume."""
    spec = SMALL
    out = str(tmp_path / "store")
    assert main(["sweep", spec, "--out", out, "--quiet"]) == 0
    whole = load_sweep(out)
    first = sorted(f for f in os.listdir(os.path.join(out, "results")) if f.startswith("chunk"))[0]
    path = os.path.join(out, "results", first)
    with open(path, "r+b") as fh:
        fh.truncate(100)
    assert main(["sweep", "--resume", "--out", out, "--quiet"]) == 0
    again = load_sweep(out)
    pd.testing.assert_frame_equal(whole.reset_index(drop=True), again.reset_index(drop=True),
                                   check_exact=True)
    assert os.path.exists(os.path.join(out, "results", ".damaged-" + first))
