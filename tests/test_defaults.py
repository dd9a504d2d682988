"""The defaults show the physics: generic initial headings, starts on invariant sets said, and
what beta and the natural frequency are."""

from __future__ import annotations

import itertools
import json
import math
import warnings

import numpy as np
import pytest

from sleighsync import System, build_system, simulate, vary
from sleighsync.cli import main
from sleighsync.errors import NotSteadyWarning, RunError, RunFailedWarning, SymmetricStartWarning
from sleighsync.params import default_theta0, symmetric_start


def test_cli_default_run_is_not_degenerate_and_says_its_headings(capsys):
    assert main(["simulate", "--json"]) == 0
    out = capsys.readouterr()
    d = json.loads(out.out)
    assert d["theta0"] == [0.5, 2.5] and d["theta0_default"] is True
    assert d["symmetric_start"] is None and "invariant" not in out.err
    u1, u2 = d["ubar"]
    assert u1 > 0.09 and u2 > 0.09 and abs(u1 - u2) < 1e-8  # not the diagonal's -0.144
    assert main(["simulate", "--t-end", "200"]) == 0
    assert "initial headings theta0 = (0.5, 2.5) rad (the default)" in capsys.readouterr().out


def test_default_headings_are_generic():
    assert default_theta0(2) == [0.5, 2.5] and len(default_theta0(1)) == 1
    for n in (2, 3, 7, 100):
        th = default_theta0(n)
        assert all(0.0 <= t < 2 * math.pi for t in th)
        for a, b in itertools.combinations(th, 2):  # no pair equal or opposite
            d = abs(math.remainder(a - b, math.pi))
            assert d > 1e-3, (n, a, b)
    for s in (System(), System.paper(), build_system(), build_system(n_sleighs=5),
              build_system(dphi=0.0, n_sleighs=3)):
        assert symmetric_start(s) is None
        assert s.sleigh_values("theta0") == tuple(default_theta0(s.n))
    # a variant with more sleighs than its base gets the default headings, not one for all
    (v,) = vary(build_system(theta0=[0.5, 2.5]), n_sleighs=[3])
    assert v.sleigh_values("theta0") == tuple(default_theta0(3))


def test_a_start_on_the_diagonal_stays_there_and_is_said(capsys):
    s = build_system(dphi=0.0, theta0=[1.0, 1.0])
    with pytest.warns(SymmetricStartWarning, match="invariant diagonal"):
        r = simulate(s, t_end=300.0)
    u = r.trajectory["u"].values
    assert np.array_equal(u[:, 0], u[:, 1])  # identical for all time, bit for bit
    assert r.summary.ubar[0] < -0.1  # the spinning state of the diagonal
    assert "invariant diagonal" in r.summary.symmetric_start
    assert main(["simulate", "--theta0", "1", "1", "--t-end", "100"]) == 0
    assert "note: the run starts on an invariant set" in capsys.readouterr().err
    with warnings.catch_warnings():
        warnings.simplefilter("error", SymmetricStartWarning)
        simulate(s, t_end=100.0, errors="ignore")  # silenced on request
        simulate(build_system(dphi=0.0, theta0=[1.0, 1.0 + 1e-6]), t_end=100.0)  # near: none


def test_opposite_headings_in_phase_leave_the_platform_at_rest():
    s = build_system(dphi=0.0, theta0=[0.5, 0.5 + math.pi])
    assert "never moves" in symmetric_start(s)
    with pytest.warns(SymmetricStartWarning):
        r = simulate(s, t_end=300.0)
    tr = r.trajectory
    assert np.max(np.abs(tr["X"].values)) < 1e-12 and np.max(np.abs(tr["Y"].values)) < 1e-12
    # ... so each sleigh runs as on fixed ground
    fixed = simulate(build_system(model="fixed", n_sleighs=1, theta0=0.5), t_end=300.0)
    assert abs(r.summary.ubar[0] - fixed.summary.ubar[0]) < 1e-8
    # off that set (the platform pushed) it is not invariant, and not reported
    assert symmetric_start(build_system(dphi=0.0, theta0=[0.5, 0.5 + math.pi], Xdot0=0.1)) \
        is None


def test_anti_phase_pairs_are_mirror_images_for_any_headings():
    """Why the paper's mean heading is the mean of the initial headings: at dphi = pi the
    pair is mirrored about the bisector of its headings, so theta_1 + theta_2 is constant."""
    for th in ([0.5, 2.5], [3.216, 5.972]):
        s = build_system(dphi=math.pi, theta0=th)
        assert symmetric_start(s) is None  # the paper's own setting: not a warning
        tr = simulate(s, t_end=400.0).trajectory
        total = tr["theta"].values.sum(axis=1)
        assert np.max(np.abs(total - sum(th))) < 1e-9
        assert np.max(np.abs(tr["omega"].values.sum(axis=1))) < 1e-9


def test_natural_frequency_and_beta():
    """sqrt(2K/M) is the frequency the platform rings at (one sleigh, no damping along u and no
    torque: X = X0 cos(w t)); beta = Omega / sqrt(K/M), held when K or M change."""
    K, M = 1.2, 1.5
    s = build_system(n_sleighs=1, c=0.0, B=0.0, M=M, K=K, X0=0.3, theta0=0.0)
    assert s.natural_frequency == pytest.approx(math.sqrt(2 * K / M), rel=1e-15)
    tr = simulate(s, t_end=60.0, sample_interval=0.01, errors="ignore").trajectory
    x, t = tr["X"].values, tr["time"].values
    up = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))  # upward zero crossings
    tc = t[up] - x[up] * (t[up + 1] - t[up]) / (x[up + 1] - x[up])
    measured = 2 * math.pi / np.mean(np.diff(tc))
    assert measured == pytest.approx(s.natural_frequency, rel=1e-6)
    a = build_system(K=2.0)  # beta held: Omega moves
    assert a.holds == "beta" and a.beta == pytest.approx(1.0)
    assert a.Omega == pytest.approx(math.sqrt(2.0))
    b = build_system(K=2.0, Omega=1.0)  # Omega held
    assert b.holds == "Omega" and b.Omega == 1.0
    assert b.beta == pytest.approx(1.0 / math.sqrt(2.0))


def test_cli_notes_when_omega_moves_with_k(capsys):
    assert main(["simulate", "--param", "K=2", "--t-end", "100", "--json"]) == 0
    err = capsys.readouterr().err
    assert "Omega = beta sqrt(K/M) = 1.41421 rad/s moved with K and M" in err
    assert "sqrt(2K/M) is 2 rad/s" in err
    assert main(["simulate", "--param", "K=2", "--param", "Omega=1", "--t-end", "100",
                 "--json"]) == 0
    assert "moved with" not in capsys.readouterr().err


def test_a_short_run_averages_over_what_fits_in_its_second_half():
    s = build_system()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NotSteadyWarning)
        r = simulate(s, t_end=100.0)
    k = math.floor(50.0 / s.period)  # whole periods in the second half: 7 at Omega = 1
    assert r.summary.average_periods == k == 7
    start, end = r.summary.average_window
    assert end == r.summary.t_reached == 100.0
    assert start == pytest.approx(100.0 - k * s.period, abs=1e-12) and start >= 50.0
    assert "window" in r.summary._repr_html_()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NotSteadyWarning)
        r = simulate(s, t_end=1000.0)  # the paper's protocol: 30 periods
    assert r.summary.average_periods == 30


def test_a_run_that_stops_early_warns_and_claims_no_window():
    s = build_system()
    with pytest.warns(RunFailedWarning, match="stopped early"):
        r = simulate(s, t_end=100.0, max_steps=10)
    assert r.summary.status == "too many steps"
    assert 0.0 < r.summary.t_reached < 100.0  # where it stopped, not the t_end asked for
    assert r.summary.average_window is None and all(math.isnan(u) for u in r.summary.ubar)
    with pytest.raises(RunError, match="stopped early"):
        simulate(s, t_end=100.0, max_steps=10, errors="raise")


def test_orbit_says_which_headings_it_started_from(capsys):
    assert main(["orbit", "--dphi", "pi", "--t-end", "200", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["theta0"] == default_theta0(2) and d["theta0_default"] is True
    assert main(["orbit", "--dphi", "pi", "--t-end", "200", "--theta0", "1", "2"]) == 0
    assert "started from theta0 = (1, 2) rad, run 200 s" in capsys.readouterr().out
