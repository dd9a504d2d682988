"""The steady-state certificate, run-until-steady and stroboscopic output, against long runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sleighsync import build_system, run_ensemble, simulate
from sleighsync.cli import main
from sleighsync.engine.steady import block_periods

TH0 = (3.216, 5.972)
# the stability boundaries of the paper's parameters at these headings (docs/stability.md)
BOUNDARIES = (0.885251, 2.237455, 4.045731, 5.397935)


def _systems(dphis, theta0=TH0):
    return [build_system(dphi=float(d), theta0=list(theta0)) for d in dphis]


@pytest.fixture(scope="module")
def near_and_far():
    """1000 s rows near the first boundary and at the locked states, with a 6,000 s tight
    reference (the limit to 1e-12 m/s there)."""
    dphis = [0.0, math.pi, BOUNDARIES[0] - 0.015, BOUNDARIES[0] + 0.02, math.radians(50)]
    systems = _systems(dphis)
    fixed = run_ensemble(systems, 1000.0).table()
    ref = run_ensemble(systems, 6000.0, rtol=1e-11, atol=1e-11).table()
    return dphis, fixed, ref


def test_certificate_true_and_tiny_on_the_locked_states(near_and_far):
    _, fixed, ref = near_and_far
    for k in (0, 1):  # dphi = 0 (opposed headings) and pi (aligned)
        assert fixed.converged[k], fixed.loc[k]
        assert fixed.steady_residual[k] <= 1e-10
        assert fixed.steady_state[k] == "geometric"
        assert abs(fixed.drift_per_period[k]) < 1e-8  # locked: no rotation per period
        assert abs(fixed.ubar_1[k] - ref.ubar_1[k]) < 1e-9  # (integration error: 3e-10)


def test_certificate_near_a_boundary_is_false_and_bounds_the_change(near_and_far):
    _, fixed, ref = near_and_far
    for k in (2, 3, 4):
        assert not fixed.converged[k]
        moved = max(abs(fixed.ubar_1[k] - ref.ubar_1[k]), abs(fixed.ubar_2[k] - ref.ubar_2[k]))
        assert moved > 1e-8  # a real transient (the paper's protocol is not enough here)
        # the residual bounds what the window mean still had to move, and not absurdly loosely
        assert moved <= fixed.steady_residual[k] <= 30 * moved, (k, moved, fixed.loc[k])
        # the slowest multiplier is close to 1 there
        assert 0.9 < fixed.decay_rate[k] < 1.0


def test_drift_per_period_is_the_slope_of_thetabar():
    """A drifting (relative periodic) state: the headings rotate by a fixed angle per period,
    so thetabar over two windows k periods apart differs by k times that angle."""
    s = build_system(dphi=math.pi / 2, theta0=list(TH0))
    T = s.period
    a = simulate(s, 130 * T, average_periods=30, sample_interval=None).summary
    b = simulate(s, 150 * T, average_periods=30, sample_interval=None).summary
    assert a.converged and b.converged
    slope = (b.thetabar[0] - a.thetabar[0]) / 20
    assert abs(a.drift_per_period) > 1e-3  # it does drift (omegabar = 2.1e-3 rad/s)
    assert abs(slope - b.drift_per_period) < 1e-7 * abs(slope)
    assert abs(b.omegabar[0] * T - b.drift_per_period) < 1e-6 * abs(slope)


@pytest.mark.slow  # a compile of its own (samples at every period): full suite only
def test_stroboscopic_samples_are_the_dense_trajectory_at_k_T():
    s = build_system(dphi=1.0, theta0=[0.5, 2.5])
    T = s.period
    strobe = simulate(s, 40 * T, average_periods=5, sample="stroboscopic").trajectory
    assert strobe.sizes["time"] == 41
    np.testing.assert_allclose(strobe.time.values, np.arange(41) * T, rtol=0, atol=1e-12)
    # a dense run of the same trajectory, landing on no sample: its own dense output at k T
    dense = simulate(s, 40 * T, average_periods=5, sample_times=strobe.time.values[::4])
    # and a tight reference of the same states
    tight = simulate(s, 40 * T, average_periods=5, rtol=1e-12, atol=1e-12,
                     sample_times=strobe.time.values)
    for name in ("u", "omega", "theta", "X", "Y"):
        assert np.array_equal(strobe[name].values[::4], dense.trajectory[name].values)
        err = np.max(np.abs(strobe[name].values - tight.trajectory[name].values))
        assert err < 1e-6, (name, err)  # rtol = atol = 1e-8 over 40 periods


def test_run_until_steady_stops_early_or_flags():
    systems = _systems([math.pi, BOUNDARIES[0] + 0.02, BOUNDARIES[0]])
    res = run_ensemble(systems, steady=True, t_max=6000.0).table()
    # the aligned state settles in a few hundred seconds: the row stops early, converged
    assert res.converged[0] and res.t_reached[0] < 700.0
    assert res.steady_residual[0] <= 1e-8
    # right at the boundary the slowest multiplier is 1: no certificate by t_max, flagged
    assert not res.converged[2] and res.t_reached[2] == pytest.approx(6000.0)
    # every row's window is its last average_periods whole periods
    T = systems[0].period
    np.testing.assert_allclose(res.t_reached - res.average_window_start, 30 * T, rtol=1e-12)


@pytest.mark.slow
def test_converged_rows_agree_with_a_long_tight_run():
    """The target: every converged row's ubar within 1e-8 m/s of a 6,000 s run at tight
    tolerance, on rows spread over [0, 2 pi) and within 3 degrees of each boundary."""
    rng = np.random.default_rng(3)
    near = [b + d for b in BOUNDARIES for d in (-0.05, -0.02, 0.02, 0.05)]
    dphis = list(rng.uniform(0, 2 * math.pi, 8)) + near
    heads = rng.uniform(0, 2 * math.pi, (len(dphis), 2))
    systems = [build_system(dphi=float(d), theta0=list(h)) for d, h in zip(dphis, heads,
                                                                            strict=True)]
    steady = run_ensemble(systems, steady=True).table()
    ref = run_ensemble(systems, 6000.0, rtol=1e-11, atol=1e-11).table()
    conv = steady.converged.to_numpy()
    assert conv.sum() >= len(dphis) // 2
    for k in np.flatnonzero(conv):
        for i in (1, 2):
            err = abs(steady[f"ubar_{i}"][k] - ref[f"ubar_{i}"][k])
            assert err < 1e-8, (k, dphis[k], err)
            # where the reference itself is settled, the residual bounds the error
            if ref.steady_residual[k] < 1e-11:
                assert err <= steady.steady_residual[k] + 1e-9


def test_block_periods_divide_the_window():
    for n_avg, m in ((30, 5), (10, 2), (20, 5), (12, 4), (7, 1), (3, 1), (1, 1)):
        assert block_periods(n_avg) == m
        assert n_avg % m == 0


def test_cli_json_has_the_certificate_and_steady_refuses_t_end(capsys):
    assert main(["simulate", "--dphi", "pi", "--theta0", "0.5", "2.5", "--t-end", "400",
                 "--json"]) == 0
    import json

    d = json.loads(capsys.readouterr().out)
    assert d["converged"] is True and d["steady_residual"] <= 1e-8
    assert main(["simulate", "--steady", "--t-end", "100"]) == 2
    assert "--t-max" in capsys.readouterr().err


def test_a_sweep_spec_runs_until_steady(tmp_path):
    from sleighsync import load_sweep
    from sleighsync.sweep import SpecError, SweepSpec, run_sweep

    text = """
[system]
steady = true
t_max = 4000.0
[system.params]
theta0 = [3.216, 5.972]
[axes.dphi]
values = [0.0, "pi", 0.87]
[run]
chunk_size = 2
"""
    spec = SweepSpec.from_toml(text)
    assert spec.to_dict()["system"]["steady"] is True
    assert SweepSpec.from_toml(spec.to_toml()) == spec
    run_sweep(spec, tmp_path / "store")
    df = load_sweep(tmp_path / "store")
    ref = run_ensemble(_systems([0.0, math.pi, 0.87]), steady=True, t_max=4000.0).table()
    for col in ("ubar_1", "ubar_2", "t_reached", "steady_residual", "converged"):
        assert list(df[col]) == list(ref[col]), col
    assert df.converged.all() and df.t_reached.max() < 4000.0
    with pytest.raises(SpecError, match="give t_max, not t_end"):
        SweepSpec.from_toml("[system]\nsteady = true\nt_end = 100.0\n")
    # a fixed-length spec's canonical form (and digest) is what it was before
    assert "steady" not in SweepSpec.from_toml("[system]\nt_end = 100.0\n").to_dict()["system"]
