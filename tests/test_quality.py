"""Quality flags from the balance laws, and the warnings for failed, flagged, unsettled runs."""

from __future__ import annotations

import json
import math
import warnings

import pytest

from sleighsync import build_system, run_ensemble, simulate
from sleighsync.cli import main
from sleighsync.errors import (
    NotSteadyWarning,
    QualityWarning,
    RunError,
    RunFailedWarning,
    SleighsyncWarning,
)

TH0 = [0.5, 2.5]


@pytest.mark.slow  # I = 1e-12 is stiff: many steps; full suite only
@pytest.mark.filterwarnings("ignore::sleighsync.errors.NotSteadyWarning")  # 100 s: short
def test_extreme_parameters_are_flagged_and_the_paper_is_not():
    systems = [build_system(dphi=1.0, theta0=TH0, m=1e12),  # momentum off by about half
               build_system(dphi=1.0, theta0=TH0, I=1e-12),  # the contact points slip
               build_system(dphi=math.pi, theta0=TH0),  # the paper's setup
               build_system(dphi=0.0, theta0=TH0)]
    with pytest.warns(QualityWarning, match="2 of 4 runs violate their balance laws"):
        tab = run_ensemble(systems, 100.0, average_periods=5).table()
    assert tab.quality[0].startswith("momentum") and tab.res_momentum[0] > 0.1
    assert "constraint" in tab.quality[1] and tab.res_constraint[1] > 1e-5
    assert list(tab.quality[2:]) == ["ok", "ok"]


def test_printed_sets_are_not_flagged_and_fixed_ground_is_checked():
    tab = run_ensemble([build_system(dphi=1.0, theta0=TH0, model="as-printed"),
                        build_system(n_sleighs=1, model="fixed", theta0=[0.5])], 300.0,
                       average_periods=5, errors="ignore").table()
    assert tab.quality[0] == "n/a"  # breaks momentum and power by design (docs/model.md)
    assert tab.res_momentum[0] > 1e-3  # ... which is why it is not a failure here
    assert tab.quality[1] == "ok"


def test_simulate_warns_once_per_kind_and_raises_on_request():
    s = build_system(dphi=1.0, theta0=TH0, m=1e12)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        res = simulate(s, 100.0, average_periods=5)
    kinds = [x.category for x in w]
    assert QualityWarning in kinds and all(issubclass(k, SleighsyncWarning) for k in kinds)
    assert res.summary.quality.startswith("momentum")
    with pytest.raises(RunError, match="balance laws"):
        simulate(s, 100.0, average_periods=5, errors="raise")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        simulate(s, 100.0, average_periods=5, errors="ignore")  # silent
    with pytest.raises(ValueError, match="`errors`"):
        simulate(s, 100.0, errors="loud")


def test_failed_and_unsettled_runs_warn():
    with pytest.warns(RunFailedWarning, match="stopped early"):
        run_ensemble([build_system(theta0=TH0)], 100.0, average_periods=5, max_steps=10)
    with pytest.warns(NotSteadyWarning, match="had not settled"):
        simulate(build_system(dphi=0.87, theta0=TH0), 300.0, average_periods=10)


def test_cli_prints_the_flag_and_strict_exits_1(capsys):
    args = ["simulate", "--theta0", "0.5", "2.5", "--dphi", "1", "--param", "m=1e12",
            "--t-end", "100", "--average-periods", "5"]
    assert main(args + ["--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["quality"].startswith("momentum")
    assert main(args) == 0
    out, err = capsys.readouterr()
    assert "quality: momentum" in out
    assert "violates its balance laws" in err and err.count("\n") == 2  # + not settled
    assert main(args + ["--strict"]) == 1
    capsys.readouterr()
    ok = ["simulate", "--theta0", "0.5", "2.5", "--dphi", "pi", "--t-end", "400", "--strict"]
    assert main(ok) == 0
