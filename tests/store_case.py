"""The small sweep the store tests damage (imported): its spec, an uninterrupted reference run,
a fresh copy of it per test, and the check that a store equals the reference to the bit."""

from __future__ import annotations

import os
import shutil

import pandas as pd
import pytest

from sleighsync import load_sweep
from sleighsync.sweep import run_sweep

SPEC = """
[system]
t_end = 20.0
average_periods = 2
[axes.dphi]
start = 0.0
stop = "2*pi"
num = 12
endpoint = false
[axes.theta0]
uniform = [0.0, "2*pi"]
samples = 4
seed = 7
[run]
chunk_size = 8
"""  # 48 tasks in 6 chunks of 8, 20 s each: a fraction of a second


def chunk(store, c: int) -> str:
    return os.path.join(store, "results", f"chunk-{c:06d}.parquet")


@pytest.fixture(scope="module")
def spec_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "small.toml"
    path.write_text(SPEC)
    return str(path)


@pytest.fixture(scope="module")
def reference(tmp_path_factory, spec_path):
    """An uninterrupted run and its table."""
    out = str(tmp_path_factory.mktemp("ref") / "store")
    run_sweep(spec_path, out)
    return out, load_sweep(out)


@pytest.fixture
def store(reference, tmp_path):
    out = str(tmp_path / "store")
    shutil.copytree(reference[0], out)
    return out


def assert_equals_reference(out, reference):
    got = load_sweep(out)
    assert got.attrs["complete"] and got.attrs["problems"] == []
    pd.testing.assert_frame_equal(got, reference[1], check_exact=True)
    assert list(got["task"]) == list(range(48))
