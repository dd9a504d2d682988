"""Shooting, monodromy and continuation checked against independent computations."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sleighsync import build_system, run_ensemble
from sleighsync.cli import main
from sleighsync.engine.model import pack_params
from sleighsync.engine.variational import field, jacobian, reduced_from_full
from sleighsync.stability.continuation import continue_dphi
from sleighsync.stability.floquet import (
    convergence_orders,
    find_orbit,
    monodromy_fd,
    period_map,
)


def _match(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between two multiplier sets, paired greedily by nearness."""
    b = list(b)
    worst = 0.0
    for z in a:
        j = int(np.argmin([abs(z - w) for w in b]))
        worst = max(worst, abs(z - b.pop(j)))
    return worst


@pytest.mark.parametrize("model", ["consistent", "as-printed", "as-printed-signfix", "fixed"])
def test_tangent_linear_field_matches_central_differences(model):
    n = 2
    kw = {"B": [1.0, 0.8], "b": [1.0, 0.6], "K": 1.3}
    s = build_system(n_sleighs=n, model=model, dphi=0.7, **kw)
    p = pack_params(s)
    r = np.random.default_rng(3).normal(size=4 + 3 * n)
    t, h = 0.37, 1e-6
    J, sens = jacobian(p, n, t, r, sensitivity=True)
    f = field(p, n)
    Jfd = np.column_stack([(f(t, r + h * e) - f(t, r - h * e)) / (2 * h) for e in np.eye(len(r))])

    def f_d(d):
        return field(pack_params(build_system(n_sleighs=n, model=model, dphi=0.7 + d, **kw)),
                     n)(t, r)

    sfd = (f_d(h) - f_d(-h)) / (2 * h)
    if model == "fixed":  # the held platform: model.rhs leaves X, Y free of dynamics
        Jfd[:4] = 0.0
        sfd[:4] = 0.0
    assert np.max(np.abs(J - Jfd)) < 1e-8 * max(1.0, np.max(np.abs(J)))
    assert np.max(np.abs(sens - sfd)) < 1e-8


def test_fixed_ground_orbit_is_the_long_run_limit_cycle():
    s = build_system(n_sleighs=1, model="fixed")
    # a crude guess far from the cycle, so the orbit does not come from the simulation
    o = find_orbit(s, guess=np.array([0, 0, 0, 0, 0.3, -0.2, 0.4]))
    assert o.converged
    k = math.ceil(1000 / s.period)
    res = run_ensemble([s], k * s.period, average_periods=30)
    r_sim = reduced_from_full(res.final[0], 1)
    assert abs(r_sim[4] - o.state[4]) < 1e-8  # u
    assert abs(r_sim[5] - o.state[5]) < 1e-8  # omega
    assert abs(res.row(0)["ubar_1"] - o.ubar[0]) < 1e-8
    # every multiplier but the rotation one strictly inside the unit circle
    assert abs(o.multipliers[o.symmetry_index] - 1) < 1e-10
    assert o.max_modulus < 1 and o.stable
    # heading rotates freely: the symmetry multiplier's eigenvector is the heading direction
    assert o.sync_state == "single"


@pytest.fixture(scope="module")
def antiphase():
    s = build_system(dphi=math.pi, theta0=[0.5, 2.5])
    return s, find_orbit(s)


def test_symmetry_multiplier_and_fd_multipliers_at_pi(antiphase):
    s, o = antiphase
    assert o.converged
    assert abs(o.multipliers[o.symmetry_index] - 1) < 1e-8
    D = monodromy_fd(s, o.state, o.alpha, h=1e-5)
    assert _match(o.multipliers, np.linalg.eigvals(D)) < 1e-5
    assert np.max(np.abs(D - o.monodromy)) < 1e-6
    # the FD fallback inside Newton reaches the same orbit and multipliers
    fd = find_orbit(s, guess=o.state, jacobian="fd")
    assert fd.converged and _match(fd.multipliers, o.multipliers) < 1e-5


def test_the_symmetry_is_exact_for_the_period_map(antiphase):
    s, o = antiphase
    from sleighsync.stability.floquet import act

    a = [0.83]
    lhs = period_map(s, act(s, o.state + 0.01, a))[0]
    rhs = act(s, period_map(s, o.state + 0.01)[0], a)
    assert np.max(np.abs(lhs - rhs)) < 1e-9


def test_newton_converges_quadratically(antiphase):
    s, o = antiphase
    g = o.state + 1e-2 * np.random.default_rng(0).normal(size=o.state.size)
    o2 = find_orbit(s, guess=g, tol=1e-13)
    res = o2.newton_residuals
    assert o2.converged and len(res) >= 4
    orders = convergence_orders([r for r in res if r > 1e-12])
    assert orders and min(orders) > 1.6, res
    # the same orbit up to the symmetry: same multipliers and mean speeds
    assert _match(o2.multipliers, o.multipliers) < 1e-8
    assert abs(o2.ubar[0] - o.ubar[0]) < 1e-10


def test_sync_states_at_the_papers_four_phases():
    got = {}
    for d in (0.0, math.pi / 2, math.pi):
        s = build_system(dphi=d, theta0=[0.5, 2.5])
        got[d] = find_orbit(s), s
    o0, o2 = got[0.0][0], got[math.pi][0]
    assert (o0.sync_state, o0.heading_relation) == ("in-phase", "opposed")
    assert (o2.sync_state, o2.heading_relation) == ("anti-phase", "aligned")
    o1, s1 = got[math.pi / 2]
    assert (o1.sync_state, o1.heading_relation) == ("neither", "other")
    # the drift rate agrees with the ensemble's period average (a second, independent way)
    row = run_ensemble([s1], 1000.0).row(0)
    assert abs(row["omegabar_1"] - o1.omegabar) < 1e-7
    assert abs(row["heading_difference"] - o1.heading_difference) < 1e-6
    assert o1.stable and abs(o1.omegabar) > 1e-3


def test_continuation_boundaries_match_a_brute_force_sweep():
    s = build_system(theta0=[0.5, 2.5])
    cont = continue_dphi(s, starts=(0.0, math.pi / 2, math.pi), span=(0.0, math.pi),
                         step=math.pi / 16)
    crossings = sorted({round(b.dphi, 6) for b in cont.boundaries
                        if b.kind.startswith("pitchfork")})
    assert len(crossings) == 2
    for b in cont.boundaries:
        assert b.width <= 1e-4
    # brute force: does the long run drift (a relative periodic orbit, omegabar != 0)?
    d = np.linspace(0.0, math.pi, 41)
    res = run_ensemble([build_system(dphi=x, theta0=[0.5, 2.5]) for x in d], 1000.0)
    drift = np.array([abs(res.row(k)["omegabar_1"]) > 1e-6 for k in range(len(d))])
    edges = [0.5 * (d[k] + d[k + 1]) for k in range(len(d) - 1) if drift[k] != drift[k + 1]]
    assert len(edges) == 2
    step = d[1] - d[0]
    for c, e in zip(crossings, edges, strict=True):
        assert abs(c - e) <= step, (crossings, edges)
    # opposed headings are stable below the first crossing, aligned ones above the second
    t = cont.table
    opp = t[t["regime"] == "opposed"]
    ali = t[t["regime"] == "aligned"]
    assert (opp["stable"] == (opp["dphi"] < crossings[0])).all()
    assert (ali["stable"] == (ali["dphi"] > crossings[1])).all()
    # the drifting branch that joins the two crossings is stable; the drifting branches born
    # at the pitchforks of the unstable parts (found by branch switching) are not
    drift = t[t["regime"] == "drifting"]
    joined = {b.branch for b in cont.boundaries if b.joins is not None
              and any(abs(b.value - c) < 1e-6 for c in crossings)}
    assert len(joined) == 1
    assert drift[drift["branch"].isin(joined)]["stable"].all()
    assert not drift[~drift["branch"].isin(joined)]["stable"].any()


def test_orbit_cli_json(capsys):
    assert main(["orbit", "--dphi", "pi", "--theta0", "0.5", "2.5", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("period", "multipliers", "symmetry_multiplier", "stable", "sync_state",
                "newton_residuals"):
        assert key in d
    z = d["multipliers"][d["symmetry_multiplier"]]
    assert abs(z[0] - 1) < 1e-8 and abs(z[1]) < 1e-8
    assert d["stable"] is True and d["sync_state"] == "anti-phase"
    assert abs(d["period"] - 2 * math.pi) < 1e-12


def test_continue_cli_rejects_bad_input(capsys):
    assert main(["continue", "--span", "3", "1"]) == 2
    err = capsys.readouterr().err
    assert "--span" in err and len(err.strip().splitlines()) == 1
    assert main(["continue", "--n-sleighs", "1"]) == 2


def test_continuation_follows_each_branch_once():
    """Starts that converge onto one orbit give one branch, not copies of it."""
    from sleighsync.stability.continuation import continue_dphi

    sys2 = build_system(theta0=[0.5, 2.5])
    c = continue_dphi(sys2, starts=(math.pi, math.pi), span=(math.pi - 0.2, math.pi + 0.2),
                      step=0.1)
    assert c.table.branch.nunique() == 1


def test_rest_state_symmetry_multiplier_from_a_degenerate_eigenspace():
    """With no torque (B = 0) the orbit is a rest state and every pair of headings is one: the
    multiplier 1 is double and eig returns e_theta1, e_theta2, neither of them the generator.
    The symmetry multiplier must still be a 1, and the other 1 (the free heading difference)
    makes the state neutral, not stable."""
    o = find_orbit(build_system(B=0.0, theta0=[0.3, 1.1]))
    assert abs(o.multipliers[o.symmetry_index] - 1.0) < 1e-9
    assert abs(o.max_modulus - 1.0) < 1e-9 and not o.stable
    fixed = find_orbit(build_system(model="fixed", n_sleighs=2, B=0.0))
    assert all(abs(fixed.multipliers[j] - 1.0) < 1e-9 for j in fixed.symmetry_indices)
    assert fixed.max_modulus < 0.1 and fixed.stable
