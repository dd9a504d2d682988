"""Named phase and heading patterns and the platform's scaling with N: each builds the
documented values; bad patterns are refused in one line."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sleighsync.swarm.collective import measure
from sleighsync.swarm.patterns import heading_pattern, phase_pattern, scaled_platform

PI = math.pi


def test_the_named_phase_patterns():
    assert phase_pattern("equal", 3) == [0.0, 0.0, 0.0]
    assert phase_pattern("alternating", 5) == [0.0, PI, 0.0, PI, 0.0]
    assert np.allclose(phase_pattern("splay", 4), [0.0, PI / 2, PI, 3 * PI / 2])
    # K groups as equal as N allows, the first N mod K one larger, spaced 2 pi / K
    assert np.allclose(phase_pattern("groups:3", 7),
                       [0, 0, 0, 2 * PI / 3, 2 * PI / 3, 4 * PI / 3, 4 * PI / 3])
    assert phase_pattern(" Groups:1 ", 4) == [0.0] * 4
    assert np.allclose(phase_pattern("0, pi/2, -pi", 3), [0.0, PI / 2, -PI])
    assert phase_pattern([0.1, 0.2], 2) == [0.1, 0.2]


def test_two_sleighs_alternating_and_equal_are_the_papers_dphi():
    a = phase_pattern("alternating", 2)
    e = phase_pattern("equal", 2)
    assert a[1] - a[0] == PI and e[1] - e[0] == 0.0


def test_splay_phases_have_no_first_or_second_harmonic():
    for n in (3, 5, 8):
        c = measure(phase_pattern("splay", n), [1.0] * n, [0.0] * n)
        assert c.R1 == pytest.approx(0.0, abs=1e-14)
        assert c.R2 == pytest.approx(0.0, abs=1e-14) and c.n_clusters == n


def test_random_patterns_are_reproducible_and_seeded():
    a = phase_pattern("random", 6)
    assert a == phase_pattern("random:0", 6)
    b = phase_pattern("random:7", 6)
    assert b == phase_pattern("random:7", 6) and a != b
    assert all(0.0 <= x < 2 * PI for x in a + b)
    assert heading_pattern("random:3", 4) == heading_pattern("random:3", 4)
    assert heading_pattern("equal", 3) == [0.0, 0.0, 0.0]
    assert heading_pattern("0.5,2.5", 2) == [0.5, 2.5]


@pytest.mark.parametrize("spec, n, match", [
    ("groups:4", 3, r"K in \[1, 3\]"),
    ("groups:x", 3, "groups:K needs an integer"),
    ("groups", 3, "groups:K needs an integer"),
    ("spiral", 3, "must be one of equal, splay"),
    ("random:-1", 3, "seed of random:SEED"),
    ("0,1", 3, r"one value per sleigh \(3\), got 2"),
    ("0,nan,1", 3, r"`phases`\[2\]"),
    ("splay:2", 3, "takes no argument"),
])
def test_bad_phase_patterns_are_refused_in_one_line(spec, n, match):
    with pytest.raises(ValueError, match=match) as e:
        phase_pattern(spec, n)
    assert "\n" not in str(e.value)


def test_the_number_of_sleighs_is_bounded():
    with pytest.raises(ValueError, match="n_sleighs"):
        phase_pattern("splay", 0)
    with pytest.raises(ValueError, match="n_sleighs"):
        phase_pattern("splay", 10 ** 30)


def test_scaling_keeps_the_mass_ratio_and_the_platform_frequency():
    M, K, m = 2.0, 3.0, 0.5
    for n in (2, 3, 8, 32):
        Mf, Kf = scaled_platform("fixed", n, M, K)
        assert (Mf, Kf) == (M, K)
        Ms, Ks = scaled_platform("per-sleigh", n, M, K)
        assert n * m / Ms == pytest.approx(2 * m / M)          # sleigh mass over platform mass
        assert math.sqrt(Ks / Ms) == pytest.approx(math.sqrt(K / M))  # so beta keeps its meaning
    with pytest.raises(ValueError, match="`scale` must be one of fixed, per-sleigh"):
        scaled_platform("linear", 3, M, K)


def test_build_system_takes_patterns_by_name():
    from sleighsync import build_system

    s = build_system(n_sleighs=4, phases="splay", theta0="random:3")
    assert np.allclose(s.sleigh_values("phi"), phase_pattern("splay", 4))
    assert list(s.sleigh_values("theta0")) == heading_pattern("random:3", 4)
    assert build_system(n_sleighs=3, phi="alternating").sleigh_values("phi") == (0.0, PI, 0.0)
    assert build_system(theta0="0.5,2.5").sleigh_values("theta0") == (0.5, 2.5)
    with pytest.raises(ValueError, match="give one of `dphi`, `phases` and `phi`"):
        build_system(phases="splay", dphi=1.0)
    with pytest.raises(ValueError, match="`theta0` must be one of equal, random"):
        build_system(theta0="sideways")


def test_simulate_takes_patterns_and_prints_the_collective_measures(capsys):
    import json

    from sleighsync import cli

    assert cli.main(["simulate", "--n-sleighs", "4", "--phases", "splay", "--theta0",
                     "random:3", "--t-end", "200", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert np.allclose(d["params"]["phi"], phase_pattern("splay", 4))  # the pattern was used
    c = d["collective"]
    for key in ("R1", "R2", "mean_heading", "n_clusters", "cluster_sizes", "cluster_headings",
                "formation_speed", "formation_efficiency", "drifting", "speed_spread"):
        assert key in c, key
    z = np.mean(np.exp(1j * np.array(d["thetabar"])))
    assert c["R1"] == pytest.approx(abs(z), abs=1e-12)
    assert sum(c["cluster_sizes"]) == 4
    assert cli.main(["simulate", "--n-sleighs", "3", "--phases", "groups:4"]) == 2
    assert "groups:K needs an integer K in [1, 3]" in capsys.readouterr().err
    assert cli.main(["simulate", "--phases", "splay", "--dphi", "1"]) == 2
    assert "give one of --dphi, --phases" in capsys.readouterr().err


def test_a_sweep_spec_takes_a_named_pattern(tmp_path):
    from sleighsync.sweep import SpecError, SweepSpec
    from sleighsync.sweep.tasks import Tasks

    text = ('[system]\nn_sleighs = 4\nt_end = 200.0\n[system.params]\nphi = "{phi}"\n'
            'theta0 = "random:3"\n')
    spec = SweepSpec.from_toml(text.format(phi="splay"))
    assert spec.system.params == {"phi": "splay", "theta0": "random:3"}
    s = Tasks(spec).system(0)
    assert np.allclose(s.sleigh_values("phi"), phase_pattern("splay", 4))
    assert list(s.sleigh_values("theta0")) == heading_pattern("random:3", 4)
    assert SweepSpec.from_dict(spec.to_dict()) == spec  # the name is the canonical form
    with pytest.raises(SpecError, match=r"`system\.params\.phi`: .*groups:K needs an integer"):
        SweepSpec.from_toml(text.format(phi="groups:9"))
