"""``sleighsync design``: the search lands where a brute-force grid says the optimum is, its
score is reproduced from fresh starts and beats the named patterns, it is deterministic for a
seed, and bad input is refused in one line."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sleighsync import build_system, cli, run_ensemble
from sleighsync.swarm.design import design, objective_scores
from sleighsync.swarm.patterns import heading_pattern


def _heads(seed, starts, n):  # the starts a search with this seed scores on
    return [heading_pattern(f"random:{seed * 1000 + k}", n) for k in range(starts)]


def test_two_sleighs_formation_speed_is_the_grids_optimum_at_dphi_pi():
    d = design(2, "formation-speed", starts=4, budget=200, seed=3, certify=False)
    assert abs(math.remainder(d.phases[1] - math.pi, 2 * math.pi)) < 0.05
    # the same objective, brute force over a dphi grid through pi, written out here
    heads = _heads(3, 4, 2)
    grid = np.linspace(0.0, 2 * math.pi, 73)
    systems = [build_system(dphi=float(g), theta0=h) for g in grid for h in heads]
    tab = run_ensemble(systems, steady=True, t_max=3000.0, steady_tol=1e-6,
                       errors="ignore").table()
    v = (tab["ubar_1"] * np.exp(1j * tab["thetabar_1"]) + tab["ubar_2"]
         * np.exp(1j * tab["thetabar_2"])).abs().to_numpy() / 2
    best = v.reshape(len(grid), len(heads)).min(axis=1).max()
    assert d.score == pytest.approx(best, abs=1e-6)
    assert 150 <= d.evaluations <= 200  # whole generations within the budget


@pytest.mark.slow  # two searches, two certificates with orbits
@pytest.mark.parametrize("n", [3, 4])
def test_the_score_is_reproduced_from_fresh_starts_and_beats_the_patterns(n):
    d = design(n, "formation-speed", starts=4, budget=150, seed=1, basin_starts=12)
    assert d.score >= max(d.patterns.values()) - 1e-12  # the patterns seed the search
    assert 0.0 <= d.basin_share <= 1.0 and len(d.multipliers) > 0
    # an independent re-simulation of the reported phases from new starts
    heads = [heading_pattern(f"random:{900 + k}", n) for k in range(4)]
    tab = run_ensemble([build_system(n_sleighs=n, phi=d.phases, theta0=h) for h in heads],
                       steady=True, t_max=3000.0, steady_tol=1e-6).table()
    again = objective_scores("formation-speed", tab, n)
    if d.converged:  # every fresh start of the certificate settled: the score is the state's
        assert d.certified_score == pytest.approx(d.score, rel=1e-4)
        assert again.min() == pytest.approx(d.score, rel=1e-4)
    else:  # some fresh start did not settle, and an unsettled start never counts as a hit
        assert d.basin_share <= 11 / 12


def test_a_seed_gives_the_same_design():
    a = design(3, "one-cluster", starts=2, budget=60, seed=7, certify=False, t_max=500.0)
    b = design(3, "one-cluster", starts=2, budget=60, seed=7, certify=False, t_max=500.0)
    c = design(3, "one-cluster", starts=2, budget=60, seed=8, certify=False, t_max=500.0)
    assert a.phases == b.phases and a.score == b.score
    assert c.phases != a.phases


def test_the_json_has_the_documented_keys(capsys):
    assert cli.main(["design", "--n-sleighs", "2", "--budget", "20", "--starts", "2",
                     "--no-certify", "--json"]) == 0
    import json

    doc = json.loads(capsys.readouterr().out)
    for key in ("phases", "amplitudes", "objective", "score", "converged", "multipliers",
                "basin_share", "patterns"):
        assert key in doc, key
    assert len(doc["phases"]) == 2 and doc["phases"][0] == 0.0


@pytest.mark.parametrize("argv, match", [
    (["--objective", "fastest"], "objective"),
    (["--objective", "clusters:9", "--n-sleighs", "3"], "clusters:K needs an integer K"),
    (["--budget", "5"], "budget"),
    (["--budget", "1000000000"], "budget"),
    (["--n-sleighs", "1"], "at least 2"),
    (["--n-sleighs", "100000"], "n_sleighs"),
    (["--starts", "0"], "starts"),
    (["--quantile", "2"], "quantile"),
])
def test_bad_input_exits_2_in_one_line(capsys, argv, match):
    assert cli.main(["design", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err, err


def test_bad_amplitude_bounds_are_refused():
    with pytest.raises(ValueError, match="B_bounds"):
        design(2, vary="phases,B", B_bounds=(1.0, 0.5), certify=False)


def test_the_budget_bounds_the_evaluations_at_any_size():
    for n, budget in ((4, 10), (8, 30)):
        d = design(n, "one-cluster", starts=1, budget=budget, certify=False, t_max=200.0)
        assert d.evaluations <= budget, (n, d.evaluations)


def test_the_reproducing_command_holds_every_held_parameter():
    d = design(2, "one-cluster", starts=1, budget=10, certify=False, t_max=200.0, B=0.8, K=2.0)
    cmd = d.command()
    assert "--param B=0.8" in cmd and "--param K=2" in cmd and "--param phi=0," in cmd
    assert "B = 0.8" in d.toml() and "K = 2" in d.toml()
    s = build_system(**d.params())
    assert s.sleigh_values("B") == (0.8, 0.8) and s.platform.K == 2.0
    import json

    json.dumps(d.to_dict(), allow_nan=False)  # no -inf or NaN written as JSON
