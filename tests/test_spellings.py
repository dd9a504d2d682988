"""One spelling of a sleigh's own parameter: ``B_2`` (the tables' columns and the sweep axes)
everywhere, and ``B[2]`` read the same where a parameter is named."""

from __future__ import annotations

import json

import pytest

from sleighsync import build_system, cli
from sleighsync.stability.atlas import parse_range
from sleighsync.stability.parameter import Parameter, parameter
from sleighsync.sweep import GridAxis, SweepSpec, SystemSpec
from sleighsync.sweep.tasks import Tasks


@pytest.mark.parametrize("spelling", ["B_2", "B[2]"])
def test_continue_and_atlas_name_the_second_sleighs_amplitude(spelling):
    s = build_system()
    assert parameter(spelling, s) == Parameter("B", 1)
    assert parameter(spelling, s).label == "B_2"  # what every output says
    name, values = parse_range(f"{spelling}=0.9:1.1:3")
    assert parameter(name, s) == Parameter("B", 1) and len(values) == 3
    assert parameter("c_r_1", s) == Parameter("c_r", 0)


@pytest.mark.parametrize("spelling", ["B_2", "B[2]"])
def test_simulate_sets_one_sleighs_value(capsys, spelling):
    assert cli.main(["simulate", "--param", f"{spelling}=0.8", "--t-end", "20", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["params"]["B"] == [1.0, 0.8]
    assert cli.main(["simulate", "--param", "B=1.2", "--param", "B_2=0.8", "--n-sleighs", "3",
                     "--t-end", "20", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["params"]["B"] == [1.2, 0.8, 1.2]
    assert cli.main(["simulate", "--param", "B_3=0.8"]) == 2
    assert "the system has 2 sleighs" in capsys.readouterr().err


def test_a_sweep_axis_and_its_table_column_are_spelled_the_same():
    spec = SweepSpec(system=SystemSpec(n_sleighs=2, t_end=10.0),
                     axes=(GridAxis("B_2", start=0.5, stop=1.0, num=2),), chunk_size=2)
    tasks = Tasks(spec)
    assert "B_2" in tasks.schema().names
    assert tasks.system(1).sleigh_values("B") == (1.0, 1.0)
    assert tasks.system(0).sleigh_values("B") == (1.0, 0.5)
