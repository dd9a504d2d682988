"""Bounded work at the doors that take a number of sleighs or one value per sleigh (issue #29,
defect 11): the count is refused before anything of that size is built, a list longer than
there may be sleighs before any value is parsed, and the symmetric-start check sorts the
sleighs instead of comparing every pair."""

from __future__ import annotations

import math
import os
import random
import resource
import subprocess
import sys
import tracemalloc

import pytest

from sleighsync import build_system
from sleighsync import params as params_mod
from sleighsync.cli import main
from sleighsync.limits import MAX_SLEIGHS
from sleighsync.params import Sleigh, System, symmetric_start

EXE = [sys.executable, "-m", "sleighsync"]


@pytest.mark.parametrize("n", [0, MAX_SLEIGHS + 1, 5000, 10**30, 2.5, float("inf")])
def test_build_system_refuses_a_number_of_sleighs_outside_the_limit(n):
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"`n_sleighs` must be an integer in \[1, 256\]"):
            build_system(n_sleighs=n)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1_000_000  # nothing of size n was built


def test_a_system_of_more_sleighs_than_the_limit_is_refused():
    with pytest.raises(ValueError, match=r"`n_sleighs` must be an integer in \[1, 256\]"):
        System(sleighs=tuple(Sleigh(theta0=0.01 * i) for i in range(MAX_SLEIGHS + 1)))
    assert System(sleighs=tuple(Sleigh(theta0=0.01 * i) for i in range(MAX_SLEIGHS))).n == 256


@pytest.mark.parametrize("value", [list(range(MAX_SLEIGHS + 1)), range(10**15),
                                   ",".join(["1"] * 20000)])
def test_a_per_sleigh_list_longer_than_the_limit_is_refused_unread(value):
    with pytest.raises(ValueError, match=r"`B` takes one value or one per sleigh \(at most 256"):
        build_system(B=value)


def _limited(args, seconds=60):
    """The CLI in a fresh process with 1.5 GB of address space (the 10**30 case reached 6 GB)."""
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (1_500_000_000, 1_500_000_000))

    return subprocess.run([*EXE, *args], capture_output=True, text=True, timeout=seconds,
                          preexec_fn=limit, env={**os.environ, "PYTHONWARNINGS": "ignore"})


def test_cli_n_sleighs_of_ten_to_the_thirty_is_one_line_without_allocating():
    r = _limited(["simulate", "--n-sleighs", str(10**30), "--t-end", "10"])
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.count("\n") == 1
    assert "--n-sleighs: must be an integer in [1, 256]" in r.stderr


@pytest.mark.timeout(30)  # before the fix: > 45 s in the pairwise check, or unbounded
@pytest.mark.parametrize("args,msg", [
    (["--n-sleighs", "5000"], "--n-sleighs: must be an integer in [1, 256]"),
    (["--param", "B=" + ",".join(["1"] * 20000)],
     "--param B: one value or one per sleigh, at most 256"),
    (["--theta0", *(["0.5"] * 20000)], "--theta0: takes one value per sleigh, at most 256"),
    (["--param", "theta0=" + ",".join(["0.5"] * (MAX_SLEIGHS + 1))],
     "--param theta0: one value or one per sleigh, at most 256"),
])
def test_cli_sleigh_counts_and_lists_beyond_the_limit_are_one_line(args, msg, capsys,
                                                                   monkeypatch):
    parsed = []
    real = params_mod.parse_number
    monkeypatch.setattr(params_mod, "parse_number", lambda v: parsed.append(v) or real(v))
    assert main(["simulate", *args, "--t-end", "10"]) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1, err
    assert len(parsed) <= 1  # refused before the values were read as numbers


def test_derive_refuses_more_sleighs_than_the_limit(capsys):
    assert main(["derive", "--n-sleighs", "1000"]) == 2
    assert "--n-sleighs: must be an integer in [1, 256]" in capsys.readouterr().err


# ---------------------------------------------------------------- the symmetric-start check
def _pairwise(system: System) -> str | None:
    """The definition: the first pair (i, j), i < j, on an invariant set, pair by pair."""
    if system.model == "fixed":
        return None
    for i in range(system.n):
        for j in range(i + 1, system.n):
            why = params_mod._pair_relation(system, i, j)
            if why:
                return why
    return None


def test_symmetric_start_by_sorting_agrees_with_the_pairwise_definition():
    rng = random.Random(29)
    two_pi = 2 * math.pi
    thetas = [0.0, 0.5, math.pi, 0.5 + math.pi, two_pi, -math.pi, 0.5 + 1e-13, 0.5 - two_pi,
              3.0, two_pi - 1e-13, 1e-13, 1e5, 1e5 + 1e-7, 1e5 + math.pi]
    found = {None: 0, "identical": 0, "opposite": 0}
    for _ in range(1500):
        n = rng.randint(2, 10)

        def pick(values, n=n):
            return [rng.choice(values) for _ in range(n)]

        s = build_system(n_sleighs=n, theta0=pick(thetas), B=pick([1.0, 1.0 + 1e-13, 0.9]),
                         phi=pick([0.0, two_pi, math.pi, 1e-13, -1e-13]),
                         omega0=pick([0.0, 1e-13]), u0=pick([0.0, 0.1]),
                         Xdot0=rng.choice([0.0, 0.0, 0.1]))
        got = symmetric_start(s)
        assert got == _pairwise(s), s.to_dict()
        found["identical" if got and "identical" in got else
              "opposite" if got else None] += 1
    assert min(found.values()) > 100  # each answer was exercised


def test_symmetric_start_of_256_sleighs_compares_a_few_pairs_not_all(monkeypatch):
    calls = []
    real = params_mod._pair_relation
    monkeypatch.setattr(params_mod, "_pair_relation", lambda s, i, j: calls.append((i, j))
                        or real(s, i, j))
    generic = build_system(n_sleighs=MAX_SLEIGHS)  # default headings: none equal or opposite
    assert symmetric_start(generic) is None
    assert len(calls) < MAX_SLEIGHS  # the pairwise check made 32,640 comparisons
    calls.clear()
    th = [0.001 * i for i in range(MAX_SLEIGHS)]
    th[200] = th[17] + math.pi  # one opposite pair far apart in the list
    s = build_system(n_sleighs=MAX_SLEIGHS, theta0=th)
    assert symmetric_start(s) == ("sleighs 18 and 201 start with opposite headings and equal "
                                  "phases, the platform at rest: their forces on it cancel and "
                                  "it never moves")
    assert len(calls) < 10


def test_large_headings_are_told_apart_and_huge_ones_refused(capsys):
    # 1e5 and 1e5 + 1e-7 rad are distinct headings (floats there resolve 1.5e-11 rad); the
    # relative tolerance called them identical, and 1e300 identical to any heading at all
    assert symmetric_start(build_system(theta0=[1e5, 1e5 + 1e-7])) is None
    assert "identical" in symmetric_start(build_system(theta0=[0.5, 0.5 + 2 * math.pi]))
    assert main(["simulate", "--theta0", "1e300", "2", "--t-end", "10"]) == 2
    err = capsys.readouterr().err
    assert "`theta0[1]` must be a finite number, |theta0| <= 1e+06, got 1e+300" in err
    assert err.count("\n") == 1
    with pytest.raises(ValueError, match=r"`phi` must be a finite number, \|phi\| <= 1e\+06"):
        build_system(phi=1e7)
    with pytest.raises(ValueError, match=r"`dphi` must be a finite number in \[-3921.57, "
                                         r"3921.57\] for 256 sleighs"):
        build_system(n_sleighs=256, dphi=1e4)  # phi_256 = 255 dphi
