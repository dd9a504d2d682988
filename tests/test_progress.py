"""progress=True: a bar that never changes a number, in a notebook a tqdm.auto one."""

from __future__ import annotations

import numpy as np
import pytest

from sleighsync import build_system, run_ensemble, simulate
from sleighsync import progress as P


def _systems(n):
    return [build_system(dphi=float(d)) for d in np.linspace(0, 6, n)]


def test_progress_callable_counts_every_trajectory_and_changes_nothing():
    seen = []
    a = run_ensemble(_systems(40), 120.0, average_periods=4, threads=2,
                     progress=lambda done, total: seen.append((done, total))).table()
    b = run_ensemble(_systems(40), 120.0, average_periods=4, threads=2).table()
    assert a.drop(columns="wall_time", errors="ignore").equals(
        b.drop(columns="wall_time", errors="ignore"))
    dones = [d for d, _ in seen]
    assert seen[0] == (0, 40) and seen[-1] == (40, 40) and dones == sorted(dones)
    assert len(seen) > 2  # more than start and end: chunk by chunk


def test_progress_true_in_a_notebook_uses_tqdm(monkeypatch, capsys):
    monkeypatch.setattr(P, "in_notebook", lambda: True)
    made = []
    import tqdm.auto

    real = tqdm.auto.tqdm

    def spy(*a, **k):
        bar = real(*a, **k)
        made.append(bar)
        return bar

    monkeypatch.setattr(tqdm.auto, "tqdm", spy)
    simulate(build_system(), 120.0, average_periods=4, progress=True)
    assert made and made[0].total == 1 and made[0].n == 1
    assert "trajectories" in capsys.readouterr().err  # (tqdm's text fallback outside Jupyter)


def test_progress_true_on_a_plain_stream(capsys):
    run_ensemble(_systems(8), 120.0, average_periods=4, progress=True)
    err = capsys.readouterr().err
    assert "trajectories: 8/8 runs (100.0%)" in err


def test_bad_progress_is_a_type_error_before_any_work():
    with pytest.raises(TypeError, match="`progress` must be True, False"):
        run_ensemble(_systems(2), 1e9, progress="yes")  # (1e9 s would take a while)


def test_sweep_progress_true(tmp_path, capsys):
    from sleighsync.sweep import SweepSpec, run_sweep

    spec = SweepSpec.from_toml("[system]\nt_end = 60.0\naverage_periods = 2\n"
                               "[axes.dphi]\nvalues = [0.0, 1.0, 2.0]\n")
    run_sweep(spec, tmp_path / "s", progress=True)
    assert "sweep: 3/3 trajectories (100.0%)" in capsys.readouterr().err


def test_a_slow_count_gives_seconds_each_not_zero_per_second(monkeypatch):
    clock = [100.0]
    monkeypatch.setattr(P.time, "monotonic", lambda: clock[0])
    p = P.Progress("reproduce", 13, unit="stages", quiet=True, eta=False)
    clock[0] += 76.0
    p.advance(2)
    line = p.line()
    assert "38 s per stage" in line and "0.0/s" not in line and "ETA" not in line
    q = P.Progress("sweep", 1000, unit="trajectories", quiet=True)
    clock[0] += 10.0
    q.advance(500)
    assert "50/s" in q.line() and "ETA 10 s" in q.line()
    assert "s per" not in P.Progress("x", 3, quiet=True).line()  # nothing done: no rate
    assert [P.singular(u) for u in ("trajectories", "runs", "stages", "")] == \
        ["trajectory", "run", "stage", ""]


def test_an_atlas_in_a_reproduction_reports_how_far_it_is(monkeypatch):
    from sleighsync.paper import atlases

    clock = [0.0]
    monkeypatch.setattr("time.monotonic", lambda: clock[0])
    lines = []
    tick = atlases._ticker(lines.append, "as-printed: atlas over beta")
    for done in range(0, 101):
        clock[0] += 1.0  # one second a run
        tick("overlay", done, 100)
    # every DETAIL_INTERVAL seconds a line, and the stage's end
    assert len(lines) == 100 // int(atlases.DETAIL_INTERVAL) + 1
    assert lines[-1] == "as-printed: atlas over beta: overlay 100/100"
    assert atlases._ticker(None, "x") is None
