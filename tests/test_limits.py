"""Size limits up front, and axes generated on demand: a huge sweep, basins grid or continuation
is refused at once without allocating; a large allowed one never materialises its axes."""

from __future__ import annotations

import math
import resource
import subprocess
import sys
import time
import tracemalloc

import numpy as np
import pytest

from sleighsync.cli import build_parser, main
from sleighsync.limits import MAX_TASKS
from sleighsync.stability.basins import basins
from sleighsync.sweep import GridAxis, RandomAxis, SpecError, SweepSpec, SystemSpec, Tasks
from sleighsync.sweep.spec import linspace_value

EXE = [sys.executable, "-m", "sleighsync"]
BASE = "[system]\nt_end = 100.0\naverage_periods = 10\n"
PRODUCT_1E10 = BASE + """
[axes.dphi]
start = 0.0
stop = "2*pi"
num = 100000
[axes.theta0]
uniform = [0.0, "2*pi"]
samples = 100000
seed = 1
"""
AXIS_1E9 = BASE + "[axes.dphi]\nstart = 0.0\nstop = \"2*pi\"\nnum = 1000000000\n"


# ------------------------------------------------------------------ values on demand, to the bit
@pytest.mark.parametrize("endpoint", [True, False])
def test_grid_values_on_demand_equal_numpy_linspace_to_the_bit(endpoint):
    rng = np.random.default_rng(3)
    cases = [(0.0, 2 * np.pi, 360), (0.0, 1.0, 1), (1.0, -1.0, 7), (-3.3, 1e-3, 1001),
             (0.0, 5e-324, 3), (1e16, 1e16 + 64, 33), (0.1, 0.3, 2)]
    cases += [(float(a), float(b), int(n)) for a, b, n in
              zip(rng.normal(0, 100, 20), rng.normal(0, 100, 20), rng.integers(1, 5000, 20),
                  strict=True)]
    for start, stop, num in cases:
        ref = np.linspace(start, stop, num, endpoint=endpoint)
        got = np.array([linspace_value(start, stop, num, endpoint, i) for i in range(num)])
        np.testing.assert_array_equal(got, ref, err_msg=f"{start}, {stop}, {num}")
        axis = GridAxis("dphi", start=start, stop=stop, num=num, endpoint=endpoint)
        assert len(axis) == num and axis.value(num - 1) == ref[-1]


@pytest.mark.parametrize("name,n_max", [("theta0", 1), ("theta0", 3), ("K", 2)])
def test_random_draws_of_any_rows_equal_the_full_draw_to_the_bit(name, n_max):
    for seed in (0, 1, 12345):
        axis = RandomAxis(name, uniform=(0.25, 2.0), samples=5000, seed=seed)
        size = (5000, n_max) if axis.per_sleigh else (5000,)
        full = np.random.default_rng(seed).uniform(0.25, 2.0, size=size)  # what specs meant
        np.testing.assert_array_equal(axis.draws(n_max), full)
        for start, stop in ((0, 1), (1, 2), (4095, 4097), (1234, 4321), (4999, 5000), (7, 7)):
            np.testing.assert_array_equal(axis.draw_rows(start, stop, n_max), full[start:stop])


def test_tasks_use_the_same_inputs_as_materialised_axes_across_draw_blocks():
    spec = SweepSpec(system=SystemSpec(t_end=100.0, average_periods=10),
                     axes=(GridAxis("K", start=0.5, stop=2.0, num=3),
                           RandomAxis("theta0", uniform=(0.0, 6.0), samples=9000, seed=4)),
                     chunk_size=1000)
    tasks = Tasks(spec)
    draws = np.random.default_rng(4).uniform(0.0, 6.0, size=(9000, 2))
    ks = np.linspace(0.5, 2.0, 3)
    for k in (0, 1, 4095, 4096, 4097, 8999, 9000, 17999, 26999, 13500, 3):  # out of order
        i, j = divmod(k, 9000)
        s = tasks.system(k)
        assert s.platform.K == ks[i] and s.sleigh_values("theta0") == tuple(draws[j])
    inputs = tasks.inputs(8)
    np.testing.assert_array_equal(inputs[["theta0_1", "theta0_2"]], draws[8000:9000])
    np.testing.assert_array_equal(inputs["theta0_draw"], np.arange(8000, 9000))


def test_huge_axes_are_built_and_indexed_without_materialising():
    tracemalloc.start()
    try:
        t0 = time.perf_counter()
        spec = SweepSpec(system=SystemSpec(t_end=100.0, average_periods=10),
                         axes=(GridAxis("dphi", start=0.0, stop="2*pi", num=10**9),
                               RandomAxis("theta0", uniform=(0.0, 1.0), samples=10**9, seed=2)),
                         combine="zip", chunk_size=256)
        tasks = Tasks(spec)
        last = tasks.system(10**9 - 1)
        rows = tasks.inputs(spec.n_chunks - 1)
        seconds = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(spec.axes[0]) == 10**9 and spec.n_tasks == 10**9
    assert last.dphi == 2 * np.pi  # the endpoint, exactly as linspace puts it
    bits = np.random.PCG64(2)
    bits.advance((10**9 - 1) * 2)
    assert last.sleigh_values("theta0") == tuple(
        np.random.Generator(bits).uniform(0.0, 1.0, size=2))
    assert list(rows["task"]) == list(range(10**9 - 256, 10**9))  # 10^9 = 256 x 3906250
    assert peak < 50 * 2**20, peak  # a materialised axis would be 8 GB
    assert seconds < 10


def test_bounds_of_a_long_grid_are_checked_at_its_ends():
    with pytest.raises(SpecError, match=r"`axes.m\[999999998\]`: `m` must be a finite number > 0"):
        GridAxis("m", start=1.0, stop=-1.0, num=10**9)
    with pytest.raises(SpecError, match=r"`axes.m\[0\]`"):
        GridAxis("m", start=0.0, stop=1.0, num=10**9)
    assert GridAxis("m", start=1e-9, stop=1.0, num=10**9).value(10**9 - 1) == 1.0


def test_random_bounds_are_checked_without_drawing_everything():
    with pytest.raises(SpecError, match=r"`axes.c.uniform\[0\]`: `c` must be a finite number >= 0"):
        SweepSpec(axes=(RandomAxis("c", uniform=(-1.0, 1.0), samples=10**12, seed=1),))
    # an open bound at the low end: checked draw by draw where that is cheap, refused otherwise
    SweepSpec(axes=(RandomAxis("m", uniform=(0.0, 1.0), samples=1000, seed=1),))
    with pytest.raises(SpecError, match="a draw may equal the low end; start the range above"):
        SweepSpec(axes=(RandomAxis("m", uniform=(0.0, 1.0), samples=10**12, seed=1),))
    spec = SweepSpec(axes=(RandomAxis("m", uniform=(0.5, 1.0), samples=10**12, seed=1),))
    assert spec.n_tasks == 10**12  # built: the limit is the run's, not the spec's
    with pytest.raises(SpecError, match="more than the limit of 10,000,000"):
        spec.check_size()


def test_validation_checks_the_period_at_the_ends_of_a_long_random_axis():
    # 10 periods fit in 100 s for Omega >= 0.6283: the draws validation builds all pass, the
    # low end of the range (and a few of the 5000 draws) does not
    axis = RandomAxis("Omega", uniform=(0.6, 50.0), samples=5000, seed=1)
    assert axis.draws(1)[[0, 4998, 4999]].min() > 0.63 and axis.draws(1).min() < 0.6283
    spec = SweepSpec(system=SystemSpec(t_end=100.0, average_periods=10), axes=(axis,))
    with pytest.raises(SpecError, match=r"axes.Omega.uniform low end.*do not fit"):
        Tasks(spec).validate()


# ------------------------------------------------------------------ refusals: fast, no allocation
def spec_file(tmp_path, text: str) -> str:
    path = tmp_path / "spec.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("text,msg", [
    (PRODUCT_1E10, "dphi 100,000 x theta0 100,000: 10,000,000,000 tasks, more than the limit of "
                   "10,000,000; make the axes shorter, or give --max-tasks 10000000000"),
    (AXIS_1E9, "dphi 1,000,000,000: 1,000,000,000 tasks, more than the limit of 10,000,000"),
    (AXIS_1E9.replace("1000000000", "1e9"),
     "`axes.dphi.num` must be an integer >= 1, got 1000000000.0"),
])
def test_huge_sweeps_refused_at_once_in_process(tmp_path, capsys, text, msg):
    path = spec_file(tmp_path, text)
    build_parser()  # imports every command module: not what is measured
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        rc = main(["sweep", path, "--out", str(tmp_path / "out"), "--quiet"])
    finally:
        seconds = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and err.count("\n") == 1, err
    assert seconds < 2.0 and peak < 20 * 2**20, (seconds, peak)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow  # five fresh processes: the full suite runs them
@pytest.mark.parametrize("args,msg", [
    (["sweep", "{spec}", "--out", "{out}"], "10,000,000,000 tasks, more than the limit"),
    (["sweep", "{spec1e9}", "--out", "{out}"], "1,000,000,000 tasks, more than the limit"),
    (["basins", "--n-theta", "100000"], "the basins grid of --n-theta = 100,000 squared: "
                                        "10,000,000,000 runs, more than the limit of 10,000,000;"
                                        " lower --n-theta, or give --max-tasks 10000000000"),
    (["basins", "--n-theta", "{n_mem}", "--max-tasks", "{n_mem_sq}"], "would need about"),
    (["continue", "--step", "1e-9"], "orbits at least, more than the limit of 10,000,000; raise "
                                     "--step"),
])
def test_refusals_in_a_real_process_stay_small(tmp_path, args, msg):
    from sleighsync.limits import physical_memory
    from sleighsync.stability.basins import BYTES_PER_POINT

    n_mem = math.isqrt(physical_memory() // BYTES_PER_POINT) + 1  # a grid of all the memory
    values = {"{spec}": lambda: spec_file(tmp_path, PRODUCT_1E10),
              "{spec1e9}": lambda: spec_file(tmp_path, AXIS_1E9),
              "{out}": lambda: str(tmp_path / "out"), "{n_mem}": lambda: str(n_mem),
              "{n_mem_sq}": lambda: str(n_mem ** 2)}
    args = [values[a]() if a in values else a for a in args]
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    r = subprocess.run([*EXE, *args], capture_output=True, text=True, timeout=120)
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    assert r.returncode == 2 and msg in r.stderr, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    # the largest child so far: the interpreter with NumPy, Numba and pandas loaded (~0.2 GB)
    assert max(before, peak_kib) < 2**20, peak_kib  # KiB: under 1 GiB
    assert not (tmp_path / "out").exists()


def test_max_tasks_raises_the_limit_and_is_checked(tmp_path, capsys):
    import sleighsync.stability.basins as b

    assert b.check_size(5, 1, max_tasks=25) == 25
    with pytest.raises(ValueError, match="more than the limit of 24"):
        b.check_size(5, 1, max_tasks=24)
    with pytest.raises(ValueError, match="`max_tasks` must be an integer >= 1"):
        b.check_size(5, 1, max_tasks=0)
    with pytest.raises(ValueError, match="`n_theta` = 4 squared x 2 X0 values: 32 runs"):
        basins(b.System(), 4, X0=[0.0, 0.1], max_tasks=31)
    path = spec_file(tmp_path, BASE + "[axes.dphi]\nvalues = [0.0, 1.0, 2.0]\n[run]\n"
                                      "chunk_size = 1\n")
    assert main(["sweep", path, "--out", str(tmp_path / "o"), "--max-tasks", "2"]) == 2
    assert "3 tasks, more than the limit of 2" in capsys.readouterr().err
    assert MAX_TASKS == 10**7


def test_chunk_count_and_chunk_memory_are_limited(tmp_path, capsys):
    path = spec_file(tmp_path, BASE + "[axes.dphi]\nstart = 0.0\nstop = 1.0\nnum = 200000\n"
                                      "[run]\nchunk_size = 1\n")
    assert main(["sweep", path, "--out", str(tmp_path / "o")]) == 2
    assert "make 200,000 chunk files, more than 100,000; raise run.chunk_size" in \
        capsys.readouterr().err
    from sleighsync.limits import physical_memory

    n = physical_memory() // 4000  # a chunk of all the memory (> 4 kB a task for 2 sleighs)
    path = spec_file(tmp_path, BASE + f"[axes.dphi]\nstart = 0.0\nstop = 1.0\nnum = {n}\n"
                                      f"[run]\nchunk_size = {n}\n")
    assert main(["sweep", path, "--out", str(tmp_path / "o"), "--max-tasks", str(n)]) == 2
    err = capsys.readouterr().err
    assert f"a chunk of `run.chunk_size` = {n:,} tasks would need about" in err
    assert "lower run.chunk_size" in err


def test_a_subnormal_continuation_step_is_refused_not_overflowed(capsys):
    assert main(["continue", "--step", "5e-324"]) == 2
    err = capsys.readouterr().err
    assert "--step = 4.94066e-324 is too small for a span of 6.28319 rad; raise --step" in err
    assert err.count("\n") == 1
