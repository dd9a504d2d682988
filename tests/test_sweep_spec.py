"""Sweep specs: parsing, task expansion (checked against numpy computed independently), errors."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from sleighsync import build_system
from sleighsync.cli import main
from sleighsync.sweep import GridAxis, RandomAxis, SpecError, SweepSpec, SystemSpec, Tasks

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIG5 = os.path.join(ROOT, "src", "sleighsync", "examples", "fig5.toml")

BASE = """
[system]
n_sleighs = 2
t_end = 100.0
average_periods = 10
"""


def test_fig5_spec_expands_to_the_papers_grid_and_seeded_draws():
    spec = SweepSpec.load(FIG5)
    assert spec.n_tasks == 7200 and spec.n_chunks == math.ceil(7200 / 256)
    tasks = Tasks(spec)
    dphi = np.linspace(0.0, 2 * np.pi, 360, endpoint=False)
    draws = np.random.default_rng(1).uniform(0.0, 2 * np.pi, size=(20, 2))
    # product: dphi slowest, draws fastest
    for k in (0, 1, 19, 20, 21, 7199):
        i, j = divmod(k, 20)
        s = tasks.system(k)
        assert s.sleighs[1].phi - s.sleighs[0].phi == dphi[i]
        assert s.sleigh_values("theta0") == tuple(draws[j])
        assert s.sleigh_values("B") == (1.0, 1.0) and s.n == 2
    inputs = tasks.inputs(spec.n_chunks - 1)
    assert list(inputs["task"]) == list(range(256 * 28, 7200))
    np.testing.assert_array_equal(inputs["theta0_2"], np.tile(draws[:, 1], 360)[256 * 28:])
    np.testing.assert_array_equal(inputs["dphi"], np.repeat(dphi, 20)[256 * 28:])


def test_python_spec_equals_toml_spec_and_toml_round_trips():
    py = SweepSpec(system=SystemSpec(n_sleighs=2, model="consistent", t_end=1000.0,
                                     average_periods=30, params={"B": 1.0}),
                   axes=(GridAxis("dphi", start=0.0, stop="2*pi", num=360, endpoint=False),
                         RandomAxis("theta0", uniform=(0.0, "2*pi"), samples=20, seed=1)),
                   combine="product", chunk_size=256)
    toml = SweepSpec.load(FIG5)
    assert py == toml and py.digest == toml.digest
    again = SweepSpec.from_toml(toml.to_toml())
    assert again.to_dict() == toml.to_dict()
    assert SweepSpec.from_dict(toml.to_dict()) == toml
    other = SweepSpec.from_toml(toml.to_toml().replace("seed = 1", "seed = 2"))
    assert other.digest != toml.digest


def test_zip_n_sleighs_axis_and_per_sleigh_values():
    spec = SweepSpec.from_toml(BASE + """
[axes.n_sleighs]
values = [1, 3]
[axes.theta0]
uniform = [-1.0, 1.0]
samples = 2
seed = 5
[axes.K]
values = [0.5, 2.0]
[run]
combine = "zip"
chunk_size = 1
""")
    tasks = Tasks(spec)
    assert len(tasks) == 2 and tasks.n_max == 3
    draws = np.random.default_rng(5).uniform(-1.0, 1.0, size=(2, 3))
    s0, s1 = tasks.system(0), tasks.system(1)
    assert s0.n == 1 and s0.sleigh_values("theta0") == (draws[0, 0],) and s0.platform.K == 0.5
    assert s1.n == 3 and s1.sleigh_values("theta0") == tuple(draws[1]) and s1.platform.K == 2.0
    row0 = tasks.inputs(0).iloc[0]
    assert row0["theta0_1"] == draws[0, 0] and math.isnan(row0["theta0_3"])
    assert "theta0_3" in tasks.schema().names and "ubar_3" in tasks.schema().names
    grid = SweepSpec.from_toml(BASE + "[axes.B]\nvalues = [[1.0, 0.5], 2.0]\n")
    t = Tasks(grid)
    assert t.system(0).sleigh_values("B") == (1.0, 0.5)
    assert t.system(1).sleigh_values("B") == (2.0, 2.0)
    assert t.system(1) == build_system(n_sleighs=2, B=2.0)


def write(tmp_path, text: str) -> str:
    path = tmp_path / "spec.toml"
    path.write_text(text)
    return str(path)


BAD = [
    ("[axes.foo]\nvalues = [1.0]\n", "`axes.foo`: unknown parameter"),
    ("[system.params]\nbogus = 1.0\n", "`system.params.bogus`: unknown parameter"),
    ("[system]\nn_sleighz = 2\nt_end = 100.0\n", "`system.n_sleighz`: unknown key"),
    ("[axes.B]\nkind = \"sobol\"\nvalues = [1.0]\n", "`axes.B.kind`: unknown axis kind"),
    ("[axes.B]\nlow = 1.0\n", "`axes.B`: unknown axis kind"),
    ("[axes.dphi]\nstart = 0.0\nstop = 1.0\nnum = 0\n", "`axes.dphi.num` must be an integer >= 1"),
    ("[axes.theta0]\nuniform = [0.0, 1.0]\nsamples = 0\nseed = 1\n",
     "`axes.theta0.samples` must be an integer >= 1"),
    ("[axes.theta0]\nuniform = [1.0, 0.0]\nsamples = 3\nseed = 1\n",
     "`axes.theta0.uniform`: bad range"),
    ("[axes.dphi]\nstart = 1.0\nstop = 1.0\nnum = 5\n", "`axes.dphi`: empty range"),
    ("[axes.m]\nstart = 0.0\nstop = 1.0\nnum = 3\n",
     "`axes.m[0]`: `m` must be a finite number > 0"),
    ("[axes.dphi]\nvalues = [0.0, 1.0]\n[axes.B]\nvalues = [1.0]\n[run]\ncombine = \"zip\"\n",
     "needs axes of equal length: dphi has 2, B has 1"),
    ("[run]\ncombine = \"outer\"\n", "`run.combine` must be one of product, zip"),
    ("[axes.dphi]\nstart = 0.0\nstop = pi\nnum = 3\n", "malformed TOML"),
    ("[system]\nt_end = 100.0\naverage_periods = 30\n", "`average_periods` = 30 periods"),
    ("[axes.dphi]\nvalues = [0.0]\n[system.params]\nphi = [0.0, 1.0]\n", "give either dphi or phi"),
]


@pytest.mark.parametrize("body,message", BAD)
def test_bad_spec_gives_one_line_and_exit_2(tmp_path, capsys, body, message):
    path = write(tmp_path, body if body.startswith("[system]\n") else BASE + body)
    rc = main(["sweep", path, "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert message in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not os.path.exists(tmp_path / "out" / "results")


def test_malformed_toml_names_the_line(tmp_path, capsys):
    path = write(tmp_path, "[system]\nt_end = 100.0\nmodel = consistent\n")
    assert main(["sweep", path, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "malformed TOML" in err and "line 3" in err and err.count("\n") == 1


def test_missing_spec_file(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "spec file not found" in err and "nope.toml" in err and err.count("\n") == 1


def test_api_errors_are_value_errors():
    with pytest.raises(SpecError, match="`axes.seed`"):
        GridAxis("seed", values=[1])
    with pytest.raises(ValueError, match="`axes.theta0.seed` is missing"):
        RandomAxis("theta0", uniform=(0, 1), samples=3)
    with pytest.raises(ValueError, match="`axes.B` is also set in"):
        SweepSpec(system=SystemSpec(params={"B": 1.0}), axes=(GridAxis("B", values=[1.0]),))


def test_a_spec_that_relies_on_the_default_headings_records_the_rule():
    from sleighsync.params import DEFAULT_THETA0_RULE

    plain = SweepSpec.from_toml("[system]\nt_end = 100.0\n[axes.dphi]\nvalues = [0.0, 1.0]\n")
    assert plain.to_dict()["system"]["default_theta0"] == DEFAULT_THETA0_RULE
    assert SweepSpec.from_toml(plain.to_toml()) == plain
    given = SweepSpec.from_toml("[system.params]\ntheta0 = [0.5, 2.5]\n")
    assert "default_theta0" not in given.to_dict()["system"]
    with pytest.raises(SpecError, match="relies on the default initial headings 'zeros'"):
        SweepSpec.from_toml("[system]\ndefault_theta0 = \"zeros\"\n")


# ---------------------------------------------------------------------------- bounds (issue #29)
BOUNDS = [
    ("[system]\nn_sleighs = 1000000\nt_end = 100.0\naverage_periods = 10\n",
     "`system.n_sleighs` must be an integer in [1, 256]"),
    ("[axes.n_sleighs]\nvalues = [2, 1000000]\n",
     "`axes.n_sleighs.values[1]` must be an integer in [1, 256]"),
    (f"[axes.dphi]\nstart = 0.0\nstop = 1.0\nnum = {'9' * 4000}\n",
     "`axes.dphi.num` must be an integer in [1, 9,007,199,254,740,992], got an integer of "
     "about 4,000 digits"),
    (f"[axes.theta0]\nuniform = [0.0, 1.0]\nsamples = {'9' * 4000}\nseed = 1\n",
     "`axes.theta0.samples` must be an integer in [1, 9,007,199,254,740,992]"),
    (f"[run]\nchunk_size = {'9' * 400}\n", "`run.chunk_size` must be an integer in [1, "),
]


@pytest.mark.parametrize("body,message", BOUNDS, ids=["n_sleighs", "n_sleighs axis", "num",
                                                     "samples", "chunk_size"])
def test_counts_beyond_their_bounds_are_one_line_naming_file_and_key(tmp_path, capsys, body,
                                                                      message):
    path = write(tmp_path, body if body.startswith("[system]\n") else BASE + body)
    rc = main(["sweep", path, "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and f"{path}: " in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not os.path.exists(tmp_path / "out")


def test_a_million_sleighs_never_reach_the_memory_estimate():
    for n in (10**6, 10**4000):
        with pytest.raises(SpecError, match=r"`system.n_sleighs` must be an integer in \[1, 256\]"):
            SweepSpec(system=SystemSpec(n_sleighs=n))


def test_lists_are_bounded_before_their_items_are_read():
    from sleighsync.limits import MAX_LIST, MAX_SLEIGHS

    # the bad last item is never reached: the length is refused first
    with pytest.raises(SpecError, match=r"`system.params.B` takes one value or one per sleigh "
                                        rf"\(at most {MAX_SLEIGHS}\), got 1,000,001 values"):
        SystemSpec(params={"B": [1.0] * 10**6 + ["x"]})
    with pytest.raises(SpecError, match=rf"`axes.dphi.values` holds 100,001 values, more than "
                                        rf"{MAX_LIST:,}"):
        GridAxis("dphi", values=[0.0] * MAX_LIST + ["x"])
