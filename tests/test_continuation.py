"""Continuation in any parameter: folds, branch switching, two-parameter consistency, names."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sleighsync import build_system, run_ensemble
from sleighsync.cli import main
from sleighsync.stability.continuation import continue_dphi, continue_orbits
from sleighsync.stability.floquet import find_orbit
from sleighsync.stability.parameter import Parameter, parameter

PAPER = {"theta0": [0.5, 2.5]}


@pytest.fixture(scope="module")
def beta_branch():
    """The drifting branch at dphi = 0.8 continued in beta from 0.9 downwards, both ways."""
    s = build_system(dphi=0.8, **PAPER)
    kw = {"step": 0.02, "switch": False}
    nat = continue_orbits(s, "beta", (0.7, 0.95), [0.9], method="natural", **kw)
    arc = continue_orbits(s, "beta", (0.7, 0.95), [0.9], method="arclength", **kw)
    return s, nat, arc


@pytest.mark.slow
def test_arclength_passes_a_fold_that_natural_continuation_stops_at(beta_branch):
    s, nat, arc = beta_branch
    folds = [b for b in arc.bifurcations if b.kind.startswith("fold")]
    assert len(folds) == 1
    fold = folds[0]
    assert fold.width < 1e-7 and fold.regime == "drifting"
    # natural-parameter steps cannot pass the turn: the branch ends within a few of its
    # smallest steps (0.02 / 1024) above the fold, and no orbit of it lies below
    min_step = 0.02 / 1024
    lo = float(nat.table["value"].min())
    assert 0.0 <= lo - fold.value < 3 * min_step
    assert not any(b.kind.startswith("fold") for b in nat.bifurcations)
    # arclength goes around: past the turn the branch comes back up in beta, unstable (a
    # saddle), and ends at a pitchfork of a symmetric branch
    t = arc.table.sort_values("s")
    i = int(np.argmin(t["value"].to_numpy()))
    before, after = t.iloc[i + 1:], t.iloc[:i]  # s decreases from the seed at beta = 0.9
    assert before["stable"].all() and not after["stable"].any()
    assert after["value"].max() > fold.value + 5e-3
    # the end of an unstable branch bounds no stable stretch: a bifurcation, not a boundary
    ends = [b for b in arc.bifurcations if b.kind.startswith("branch ends")]
    assert len(ends) == 1 and after["value"].min() < ends[0].value + 1e-6
    assert not ends[0].stability_change and all(b is not ends[0] for b in arc.boundaries)
    # between the fold and that end two drifting orbits coexist: distinct, each a solution
    b_mid = 0.5 * (fold.value + ends[0].value)
    up = before.iloc[np.argmin(np.abs(before["value"] - b_mid))]
    dn = after.iloc[np.argmin(np.abs(after["value"] - b_mid))]
    assert abs(up["omegabar"] - dn["omegabar"]) > 1e-3


@pytest.mark.slow
def test_the_drifting_state_is_lost_at_the_fold_in_long_runs(beta_branch):
    """Hysteresis, seen without the continuation: started on the stable drifting orbit at
    beta = fold + 0.004, a long run stays drifting there and stops drifting at fold - 0.004."""
    s, _, arc = beta_branch
    fold = next(b for b in arc.bifurcations if b.kind.startswith("fold")).value
    t = arc.table
    st = t[t["stable"]]
    row = st.iloc[int(np.argmin(np.abs(st["value"] - (fold + 0.004))))]
    k = list(t.index).index(row.name)
    o = arc.orbits[k]
    from sleighsync.engine.variational import reduced_index

    out = []
    for beta in (fold + 0.004, fold - 0.004):
        full = np.zeros(4 + 5 * 2)
        full[reduced_index(2)] = o.state
        kw = {"beta": beta, "dphi": 0.8, "theta0": [full[6], full[11]],
              "u0": [full[4], full[9]], "omega0": [full[5], full[10]], "X0": full[0],
              "Y0": full[1], "Xdot0": full[2], "Ydot0": full[3]}
        res = run_ensemble([build_system(**kw)], 6000.0, average_periods=30)
        out.append(abs(res.row(0)["omegabar_1"]))
    assert out[0] > 1e-2 and out[1] < 1e-6, out


def test_a_boundary_in_beta_is_a_boundary_in_dphi_there():
    """Two-parameter consistency: the pitchfork found by continuing in beta at dphi = 0.8 is,
    at that beta, where the continuation in dphi finds the opposed branch's pitchfork."""
    s = build_system(dphi=0.8, **PAPER)
    cb = continue_orbits(s, "beta", (0.9, 1.1), [1.05], step=0.02, switch=False)
    pf = [b for b in cb.boundaries if b.kind.startswith("pitchfork")]
    assert len(pf) == 1 and 0.95 < pf[0].value < 1.0
    s2 = build_system(beta=pf[0].value, **PAPER)
    cd = continue_dphi(s2, starts=(0.0,), span=(0.0, 1.5), switch=False)
    dp = [b for b in cd.boundaries if b.kind.startswith("pitchfork")]
    assert len(dp) == 1 and abs(dp[0].value - 0.8) < 1e-6, dp[0].value


def test_finite_difference_sensitivity_agrees_with_the_variational_one():
    """phi[2] (F_lam by central differences) and dphi (the variational sensitivity column) are
    one parameter when phi_1 = 0: the same boundary."""
    s = build_system(**PAPER)
    a = continue_orbits(s, "dphi", (0.6, 1.2), [0.6], step=0.05, switch=False)
    b = continue_orbits(s, "phi[2]", (0.6, 1.2), [0.6], step=0.05, switch=False)
    ba = [x.value for x in a.boundaries if x.kind.startswith("pitchfork")]
    bb = [x.value for x in b.boundaries if x.kind.startswith("pitchfork")]
    assert len(ba) == len(bb) == 1 and abs(ba[0] - bb[0]) < 1e-7, (ba, bb)


@pytest.mark.slow
def test_branch_switching_finds_the_drifting_branch_from_symmetric_seeds():
    s = build_system(**PAPER)
    sw = continue_dphi(s, starts=(0.0, math.pi), span=(0.0, math.pi), step=math.pi / 16)
    seeded = find_orbit(build_system(dphi=math.pi / 2, **PAPER))
    assert seeded.regime == "drifting" and seeded.stable
    t = sw.table
    drift = t[(t["regime"] == "drifting") & t["stable"]]
    assert drift["branch"].nunique() == 1
    # the switched branch passes through the simulated orbit (or its mirror image) at pi/2
    br = drift.sort_values("value")
    ub = np.interp(math.pi / 2, br["value"], br["ubar_1"])
    ub2 = np.interp(math.pi / 2, br["value"], br["ubar_2"])
    w = np.interp(math.pi / 2, br["value"], br["omegabar"])
    assert abs(ub - seeded.ubar[0]) < 1e-4 and abs(ub2 - seeded.ubar[1]) < 1e-4
    assert abs(abs(w) - abs(seeded.omegabar)) < 1e-4
    # its ends are the two pitchforks of the symmetric branches
    ends = sorted(b.value for b in sw.boundaries if b.joins is not None
                  and b.branch == int(drift["branch"].iloc[0]))
    pf = sorted(b.value for b in sw.boundaries if b.kind.startswith("pitchfork"))
    assert len(ends) == 2 and np.allclose(ends, pf, atol=1e-9)


def test_parameter_names_and_refusals():
    s = build_system(**PAPER)
    assert parameter("B[2]", s) == Parameter("B", 1)
    assert parameter("beta", s).get(s) == 1.0
    s2 = parameter("B[2]", s).set(s, 0.7)
    assert s2.sleigh_values("B") == (1.0, 0.7)
    assert parameter("K", s).set(s, 2.0).Omega == pytest.approx(math.sqrt(2.0))  # beta held
    so = build_system(Omega=1.0, **PAPER)
    assert parameter("K", so).set(so, 2.0).Omega == 1.0  # Omega held
    for bad, words in (("theta0", "initial value"), ("bogus", "unknown parameter"),
                       ("K[1]", "not a per-sleigh"), ("B[3]", "2 sleighs"),
                       ("B[0]", ">= 1"), ("phi", "index")):
        with pytest.raises(ValueError, match=words):
            parameter(bad, s)
    with pytest.raises(ValueError, match="Omega is given"):
        parameter("beta", so)
    with pytest.raises(ValueError, match="differs between the sleighs"):
        parameter("B", build_system(B=[1.0, 0.5], **PAPER))
    with pytest.raises(ValueError, match="span"):
        continue_orbits(s, "K")
    with pytest.raises(ValueError, match="method"):
        continue_orbits(s, "K", (0.5, 1.5), method="newton")


@pytest.mark.parametrize("argv, words", [
    (["continue", "--vary", "theta0", "--span", "0", "1"], "initial value"),
    (["continue", "--vary", "B[3]", "--span", "0", "1"], "2 sleighs"),
    (["continue", "--vary", "K"], "--span"),
    (["continue", "--dphi", "1"], "--dphi"),
    (["continue", "--vary", "K", "--span", "1", "2", "--starts", "3"], "outside"),
])
def test_continue_cli_refuses(argv, words, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.slow
def test_stable_intervals_tile_the_circle_at_beta_1_and_each_holds_the_state_long_runs_reach():
    """At beta = 1 one state is stable at each dphi: the stable intervals of the four
    branches tile [0, 2 pi] end to end, each ending at a located boundary, and at each
    interval's midpoint a long run (no continuation) settles on an orbit of that regime."""
    c = continue_dphi(build_system(), quiet=True)
    ivs = sorted(c.stable_intervals(), key=lambda iv: iv.lo)
    assert ivs[0].lo == 0.0 and ivs[-1].hi == pytest.approx(2 * math.pi)
    for a, b in zip(ivs[:-1], ivs[1:], strict=True):
        assert b.lo == pytest.approx(a.hi, abs=1e-9)  # no gap, no overlap
    bvals = [b.value for b in c.boundaries]
    for iv in ivs:
        for end, kind in ((iv.lo, iv.lo_kind), (iv.hi, iv.hi_kind)):
            if kind != "span end":
                assert min(abs(end - v) for v in bvals) < 1e-12
    opposed = [iv for iv in ivs if iv.regime == "opposed"]
    assert opposed[0].hi == pytest.approx(0.885, abs=1e-3)  # the measured band
    for iv in ivs:
        mid = 0.5 * (iv.lo + iv.hi)
        o = find_orbit(build_system(dphi=mid), guess_time=3000.0)
        assert o.converged and o.stable and o.regime == iv.regime, (iv, o.regime)
