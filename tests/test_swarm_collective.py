"""Collective measures of N sleighs: hand-built states with known answers, the symmetries
(relabelling, rotation of all headings), and agreement with the pair's classification on runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sleighsync import build_system, run_ensemble
from sleighsync.stability.basins import CLASSES, classify_row
from sleighsync.swarm import heading_clusters, measure, of_row, pair_relation

PI = math.pi


def test_all_aligned_is_one_cluster_moving_as_a_formation():
    c = measure([0.3] * 5, [0.02] * 5, [0.0] * 5, 1e-3)
    assert c.R1 == pytest.approx(1.0) and c.R2 == pytest.approx(1.0)
    assert c.n_clusters == 1 and c.cluster_sizes == (5,)
    assert c.mean_heading == pytest.approx(0.3) and c.cluster_headings[0] == pytest.approx(0.3)
    assert c.formation_speed == pytest.approx(0.02)
    assert c.formation_heading == pytest.approx(0.3)
    assert c.formation_efficiency == pytest.approx(1.0)
    assert c.drifting == () and c.speed_spread == 0.0 and c.platform_amplitude == 1e-3


def test_balanced_opposed_pairs_go_nowhere():
    c = measure([0.0, PI, 0.0, PI], [0.01] * 4, [0.0] * 4)
    assert c.R1 == pytest.approx(0.0, abs=1e-15) and c.R2 == pytest.approx(1.0)
    assert c.n_clusters == 2 and c.cluster_sizes == (2, 2)
    assert c.cluster_members == ((0, 2), (1, 3))
    assert c.opposed_clusters == ((0, 1),)
    assert c.formation_speed == pytest.approx(0.0, abs=1e-15)
    assert c.formation_efficiency == pytest.approx(0.0, abs=1e-14)


def test_three_clusters_at_120_degrees_cancel_both_harmonics():
    th = [0.0, 0.0, 2 * PI / 3, 2 * PI / 3, 4 * PI / 3, 4 * PI / 3]
    c = measure(th, [0.01] * 6, [0.0] * 6)
    assert c.n_clusters == 3 and c.cluster_sizes == (2, 2, 2)
    assert c.R1 == pytest.approx(0.0, abs=1e-15) and c.R2 == pytest.approx(0.0, abs=1e-15)
    assert c.opposed_clusters == ()
    assert np.allclose(c.cluster_headings, [0.0, 2 * PI / 3, 4 * PI / 3])


def test_one_drifting_sleigh_is_named_and_numbered_from_one():
    c = measure([0.1, 0.1, 2.0], [0.02, 0.02, 0.015], [0.0, -1e-9, 0.05])
    assert c.drifting == (2,) and c.n_drifting == 1
    d = c.to_dict()
    assert d["drifting"] == [3] and d["cluster_members"] == [[1, 2], [3]]
    assert d["speed_spread"] == pytest.approx(0.005)


def test_a_cluster_across_zero_is_one_cluster():
    c = measure([2 * PI - 2e-4, 3e-4, 1e-4], [0.01] * 3, [0.0] * 3)
    assert c.n_clusters == 1
    assert abs(math.remainder(c.cluster_headings[0], 2 * PI)) < 1e-4


def test_single_linkage_chains_but_a_wider_gap_splits():
    tol = 1e-3
    assert len(heading_clusters([0.0, 0.9e-3, 1.8e-3], tol)) == 1   # each gap within tol
    assert len(heading_clusters([0.0, 0.9e-3, 2.0e-3], tol)) == 2   # the second gap is not


def _random_state(rng, n):
    # clustered headings (so clusters have several members) and some drift
    centres = rng.uniform(0, 2 * PI, 3)
    th = centres[rng.integers(0, 3, n)] + rng.normal(0, 1e-5, n)
    u = rng.uniform(0.0, 0.03, n)
    w = np.where(rng.random(n) < 0.3, rng.normal(0, 0.1, n), 0.0)
    return th, u, w


@pytest.mark.parametrize("seed", range(5))
def test_a_relabelling_changes_no_measure(seed):
    rng = np.random.default_rng(seed)
    th, u, w = _random_state(rng, 9)
    perm = rng.permutation(9)
    a = measure(th, u, w, 0.01)
    b = measure(th[perm], u[perm], w[perm], 0.01)
    for name, value in a.scalars().items():
        assert getattr(b, name) == pytest.approx(value, abs=1e-14), name
    assert a.cluster_sizes == b.cluster_sizes and a.opposed_clusters == b.opposed_clusters
    assert np.allclose(a.cluster_headings, b.cluster_headings, atol=1e-14)
    # the same sleighs, under their new labels
    assert [sorted(perm[list(m)]) for m in b.cluster_members] == \
        [sorted(m) for m in a.cluster_members]
    assert sorted(perm[list(b.drifting)]) == sorted(a.drifting)


@pytest.mark.parametrize("seed", range(5))
def test_rotating_every_heading_turns_only_the_headings(seed):
    rng = np.random.default_rng(100 + seed)
    th, u, w = _random_state(rng, 7)
    alpha = rng.uniform(0, 2 * PI)
    a = measure(th, u, w)
    b = measure(th + alpha, u, w)
    for name in ("R1", "R2", "formation_speed", "formation_efficiency", "speed_spread"):
        assert getattr(b, name) == pytest.approx(getattr(a, name), abs=1e-13), name
    assert a.n_clusters == b.n_clusters
    assert sorted(a.cluster_sizes) == sorted(b.cluster_sizes)
    assert len(a.opposed_clusters) == len(b.opposed_clusters)
    turned = math.remainder(b.formation_heading - a.formation_heading - alpha, 2 * PI)
    assert abs(turned) < 1e-12 or a.formation_speed < 1e-12


def test_on_runs_of_a_pair_the_measures_say_what_the_pair_classes_say():
    rng = np.random.default_rng(7)
    systems = [build_system(dphi=float(d), theta0=rng.uniform(0, 2 * PI, 2).tolist())
               for d in np.linspace(0, 2 * PI, 12, endpoint=False) for _ in range(2)]
    table = run_ensemble(systems, 1000.0).table()
    seen = set()
    for _, row in table.iterrows():
        row = row.to_dict()
        expected = CLASSES[classify_row(row)]
        c = of_row(row, 2)
        got = pair_relation(c, [row["omegabar_1"], row["omegabar_2"]])
        assert got == expected, (row["dphi"], got, expected)
        seen.add(got)
    assert {"aligned", "opposed"} <= seen  # both locked states occur in the sweep


@pytest.mark.parametrize("args, match", [
    (([0.0, 1.0], [0.1], [0.0, 0.0]), "`ubar` has 1 values"),
    (([0.0, math.nan], [0.1, 0.1], [0.0, 0.0]), "`thetabar` must be finite"),
    (([], [], []), "non-empty"),
])
def test_bad_input_is_refused_in_one_line(args, match):
    with pytest.raises(ValueError, match=match):
        measure(*args)


def test_tolerances_out_of_range_are_refused():
    with pytest.raises(ValueError, match="heading_tol"):
        measure([0.0], [0.1], [0.0], heading_tol=4.0)
    with pytest.raises(ValueError, match="drift_tol"):
        measure([0.0], [0.1], [0.0], drift_tol=-1.0)
