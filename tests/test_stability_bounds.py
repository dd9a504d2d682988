"""Issue #29 in the stability tools: continuations that say where and why they stop and do not
step over bifurcations on wide spans, the atlas for two sleighs only, bounded workers and grids
before anything is allocated, and one line (never a traceback) where the orbit solver fails."""

from __future__ import annotations

import json
import time
import tracemalloc

import numpy as np
import pytest

from sleighsync import build_system
from sleighsync.cli import main
from sleighsync.limits import max_workers
from sleighsync.stability.atlas import atlas, grid_values, parse_range
from sleighsync.stability.continuation import continue_orbits
from sleighsync.stability.floquet import SolverError, find_orbit
from sleighsync.stability.lyapunov import largest_lyapunov, lyapunov_of_rows
from sleighsync.stability.overlay import overlay

PITCHFORKS = (0.55524302, 0.79193965)  # beta of the opposed branch's pitchforks at dphi = 0
EVERY = "at every start (dphi = 0, 1.5708, 3.14159, 4.71239): the orbit solver failed at B=1e+300"


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def wide():
    """The opposed branch at dphi = 0 over beta in [0.5, 100] (issue #29's example)."""
    return continue_orbits(build_system(), "beta", (0.5, 100.0), guess_time=10.0, quiet=True)


# ---------------------------------------------------------------------------------- defect 5
def test_a_wide_span_finds_the_pitchforks_of_a_narrow_one(wide):
    narrow = continue_orbits(build_system(), "beta", (0.5, 10.0), guess_time=10.0, quiet=True)
    ref = sorted(b.value for b in narrow.boundaries if b.kind.startswith("pitchfork"))
    assert np.allclose(ref, PITCHFORKS, atol=1e-6)
    got = sorted(b.value for b in wide.boundaries if b.kind.startswith("pitchfork"))
    assert len(got) == 2 and np.allclose(got, ref, atol=1e-3), got
    # between them the opposed branch is unstable (a multiplier beyond +1), outside stable
    t = wide.table
    inside = t[(t["value"] > ref[0] + 1e-3) & (t["value"] < ref[1] - 1e-3)]
    outside = t[(t["value"] < ref[0] - 1e-3) | (t["value"] > ref[1] + 1e-3)]
    assert len(inside) and not inside["stable"].any() and inside["max_modulus"].min() > 1
    assert outside["stable"].all()
    # no step moves beta by more than 10 % of max(beta, 1): even in log(beta) above 1
    v = np.sort(t["value"].to_numpy())
    assert np.all(np.diff(v) <= 0.1 * np.maximum(v[1:], 1.0) + 1e-12)


def test_a_continuation_that_cannot_finish_says_where_and_why(wide, capsys):
    assert not wide.complete
    (early,) = [e for e in wide.ends if not e.complete]
    top = float(wide.table["value"].max())
    # it stops going up, short of 100, at the last orbit it found, and says why
    assert early.direction == 1 and early.value == top and 10 < top < 100
    assert early.reason == "no continuous orbit" and f"beta = {top:.6g}" in early.detail
    assert wide.covered == [(0.5, top)]
    text = wide.coverage_text()
    assert text.startswith(f"covered beta 0.5 to {top:.6g} of 0.5 to 100: branch 0 stopped at")
    assert "INCOMPLETE" in repr(wide)
    # the command says so, and never "boundaries: none" for what it did not cover
    assert main(["continue", "--vary", "beta", "--span", "0.5", "100", "--t-end", "10",
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    assert f"incomplete: covered beta 0.5 to {top:.6g} of 0.5 to 100" in out
    assert "boundaries (beta, uncertainty, kind, critical multiplier):\n  branch 0" in out
    assert main(["continue", "--vary", "beta", "--span", "0.5", "100", "--t-end", "10",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["complete"] is False and d["span"] == [0.5, 100.0]
    assert d["covered"] == [[0.5, top]] and d["coverage"] == text
    assert [e["complete"] for e in d["ends"]] == [True, False]
    assert d["ends"][1]["value"] == top and d["ends"][0]["reason"] == "span"


def test_a_complete_continuation_says_none_only_for_what_it_covered(capsys):
    # K from 0.9 to 1.1 at beta = 1: the opposed branch is stable throughout
    assert main(["continue", "--vary", "K", "--span", "0.9", "1.1", "--t-end", "10",
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "boundaries (K, uncertainty, kind, critical multiplier): none\n" in out
    assert "incomplete" not in out


# ---------------------------------------------------------------------------------- defect 6
def test_the_atlas_refuses_other_than_two_sleighs(capsys):
    for n in (1, 3):
        with pytest.raises(ValueError, match=f"exactly two sleighs.*n_sleighs` = {n}"):
            atlas(build_system(n_sleighs=n), "beta", [1.0, 2.0])
    with pytest.raises(ValueError, match="exactly two sleighs"):
        overlay(build_system(n_sleighs=3), "beta", [1.0])
    assert main(["atlas", "--vary", "beta=0.5:3:4", "--n-sleighs", "3"]) == 2
    assert _one_line(capsys.readouterr().err).endswith("got --n-sleighs 3")


# ------------------------------------------------------------------------------- defect 9, 10
def test_workers_are_bounded_before_any_process_starts(capsys, monkeypatch):
    import concurrent.futures

    def no_pool(*a, **k):
        raise AssertionError("a process pool was started")

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", no_pool)
    too_many = max_workers() + 1
    with pytest.raises(ValueError, match=r"`workers` must be an integer in \[1, "):
        atlas(build_system(), "beta", [1.0, 2.0], workers=too_many)
    with pytest.raises(ValueError, match="`workers`"):
        lyapunov_of_rows(None, workers=100_000)
    t0 = time.perf_counter()
    assert main(["atlas", "--vary", "beta=0.5:3:4", "--workers", "100000"]) == 2
    assert "--workers` must be an integer in [1, " in _one_line(capsys.readouterr().err)
    assert time.perf_counter() - t0 < 5


def test_the_atlas_grid_is_counted_before_it_is_made(capsys):
    tracemalloc.start()
    try:
        for call in (lambda: parse_range("beta=0.5:3:1000000000"),
                     lambda: grid_values(0.5, 3.0, 10**9),
                     lambda: parse_range(f"beta=0.5:3:{10**400}")):
            with pytest.raises(ValueError, match=r"must be an integer in \[\d, 100,000\]"):
                call()
        assert main(["atlas", "--vary", "beta=0.5:3:1000000000"]) == 2
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6, peak  # 10**9 values would be 8 GB
    assert "NUM of --vary beta` must be an integer in [2, 100,000]" in \
        _one_line(capsys.readouterr().err)
    # within the list limit the task count (and memory) refuses before any System is built
    with pytest.raises(ValueError, match="orbits and runs at least, more than the limit"):
        atlas(build_system(), "beta", np.linspace(0.5, 3, 50_000))


# --------------------------------------------------------------------------------- defect 13
@pytest.mark.parametrize("argv, words", [
    (["orbit", "--param", "B=1e300"], "the orbit solver failed at B=1e+300"),
    pytest.param(["orbit", "--param", "Omega=1e9"], "the orbit solver failed at Omega=1e+09",
                 marks=pytest.mark.slow),  # a million steps of the guess run: 5-13 s
    (["continue", "--param", "B=1e300", "--quiet"], EVERY),
    (["continue", "--vary", "K", "--span", "0.5", "2", "--param", "B=1e300", "--quiet"],
     "the orbit solver failed at B=1e+300"),
    (["atlas", "--vary", "beta=0.5:1:2", "--param", "B=1e300", "--overlay-draws", "0",
      "--workers", "1", "--quiet"], EVERY),
])
def test_a_failing_orbit_solver_is_one_line_naming_the_input(argv, words, capsys):
    assert main([*argv, "--t-end", "10"]) == 2
    assert words in _one_line(capsys.readouterr().err)


def test_tolerances_double_precision_cannot_reach_are_refused_up_front(capsys):
    t0 = time.perf_counter()
    assert main(["orbit", "--shoot-rtol", "1e-300", "--shoot-atol", "1e-300"]) == 2
    assert _one_line(capsys.readouterr().err).startswith(
        "sleighsync: error: --shoot-rtol must be in [1e-15, 1)")
    assert main(["lyapunov", "--lyap-rtol", "1e-16"]) == 2
    assert "--lyap-rtol must be in [1e-15, 1)" in _one_line(capsys.readouterr().err)
    assert time.perf_counter() - t0 < 5  # refused, not integrated
    s = build_system()
    for call in (lambda: find_orbit(s, rtol=1e-300, atol=1e-300),
                 lambda: continue_orbits(s, "K", (0.5, 2), rtol=1e-16),
                 lambda: largest_lyapunov(s, rtol=0.5, atol=-1)):
        with pytest.raises(ValueError, match="rtol|atol"):
            call()


def test_the_solver_error_is_a_value_and_a_runtime_error():
    with pytest.raises(SolverError) as info:
        find_orbit(build_system(B=1e300), guess_time=10)
    assert isinstance(info.value, ValueError) and isinstance(info.value, RuntimeError)
    assert info.value.why == "non-finite state" and "first guess" in info.value.what
    assert "B=1e+300" in str(info.value) and "\n" not in str(info.value)


# ------------------------------------------------------------ absurd but type-correct inputs
@pytest.mark.parametrize("argv, words", [
    (["lyapunov", "--param", "B=1e300", "--t-end", "200"],
     "the orbit solver failed at B=1e+300"),
    (["lyapunov", "--t-end", "1e300"], "holds 1.194e+299 renormalisation intervals"),
    (["lyapunov", "--seed", "-1"], "--seed must be an integer >= 0, got -1"),
    (["atlas", "--vary", "beta=1:2:2", "--seed", "-1"], "--seed must be an integer >= 0"),
    (["continue", "--vary", "B", "--span", "-1e308", "1e308"], "--span is too wide"),
    (["orbit", "--max-iter", "1000000000", "--tol", "1e-300"],
     "--max-iter` must be an integer in [1, 100]"),
    (["orbit", "--periods", "1000000000", "--t-end", "10"],
     "the integration over 1000000000 forcing periods (6.283e+09 s) stopped with too many"),
])
def test_absurd_inputs_are_one_line_and_bounded(argv, words, capsys):
    t0 = time.perf_counter()
    assert main(argv) == 2
    assert words in _one_line(capsys.readouterr().err)
    assert time.perf_counter() - t0 < 30


def test_a_step_longer_than_the_span_is_the_span(capsys):
    # --step 1e300 (min_step 1e297) left every branch where it started ("covered 0 to 0")
    assert main(["continue", "--step", "1e300", "--t-end", "10", "--quiet", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["covered"] == [[0.0, 2 * np.pi]]
    assert sum(b["kind"].startswith("pitchfork") for b in d["boundaries"]) >= 4


def test_a_continuation_of_many_sleighs_counts_its_jacobians_first():
    # every point keeps two (4 + 3 N)^2 matrices: 256 sleighs in steps of 1e-6 would be 19 TiB
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="of 256 sleighs would need about .* of memory"):
        continue_orbits(build_system(n_sleighs=256), "K", (0.5, 2), step=1e-6,
                        max_tasks=10**9)
    assert time.perf_counter() - t0 < 5
