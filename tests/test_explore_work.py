"""The explorer's work is bounded in integrator steps (issue #29, defect 8).

The bound was on simulated seconds: t_end = 5000 s at beta = 1e5 (each within its bound) kept
the server busy for 220 s. Now the steps a run needs are estimated from its fast time scales
before it runs, and the engine gets the bound as ``max_steps``.
"""

from __future__ import annotations

import math

import pytest

from sleighsync.engine.ensemble import run_ensemble
from sleighsync.explore import state as S
from sleighsync.params import build_system

SCALES = [  # (parameters, t_end [s], the time scale that should set the step)
    ({}, 100.0, None),  # the paper's constants: several scales of about 1 s
    ({"beta": 1000}, 5.0, "the forcing period"),
    ({"K": 1e4}, 5.0, "the platform period"),
    ({"c": 1e4}, 0.5, "the damping time m/c"),
    ({"c_r": 1e4}, 1.0, "the damping time (I + m b²)/c_r"),
    ({"B": 1e6}, 0.5, "the torque time"),
    ({"M": 0.001, "beta": 0.01}, 700.0, "the platform period"),
]


@pytest.mark.parametrize("params,t_end,fastest", SCALES)
def test_the_step_estimate_is_within_a_factor_3_of_the_engine(params, t_end, fastest):
    system = build_system(n_sleighs=2, dphi=math.pi, theta0=[0.5, 2.5], **params)
    t_end = max(t_end, system.period)
    row = run_ensemble([system], t_end, threads=1, errors="ignore").row(0)
    est, name, scale = S.estimate_steps(system, t_end)
    assert row["status"] == "ok"
    assert 1 / 3 <= est / row["n_steps"] <= 3, (est, row["n_steps"])
    if fastest is not None:
        assert name.startswith(fastest) and scale == min(S.time_scales(system).values())


def test_a_run_of_too_many_steps_is_refused_before_it_runs(monkeypatch):
    """Defect 8: t_end = 5000 s with beta = 1e5 was accepted (each is within its own bound)."""
    calls = []
    monkeypatch.setattr(S, "run_ensemble", lambda *a, **k: calls.append(a))
    long = S.with_field(S.Inputs(), "t_end", "5000")
    with pytest.raises(ValueError) as exc:
        S.with_field(long, "beta", "1e5")
    line = str(exc.value)
    assert "\n" not in line
    assert "needs about 3.2e+08 integrator steps, more than the explorer's bound of " \
           "1,000,000" in line
    assert "the forcing period 2π/Ω = 6.28e-05 s" in line and "`t_end` <= 15.7 s" in line
    # the same system reached another way (the API) is refused by the computations too
    fast = S.Inputs(freq=1e5, t_end=5000.0)
    for compute in (S.compute_run, S.compute_orbit, lambda i: S.compute_fig5(i, 36, 4)):
        with pytest.raises(ValueError, match="integrator steps, more than"):
            compute(fast)
    assert calls == []
    with pytest.raises(ValueError, match="integrator steps, more than"):  # the start values
        S.inputs_from_system(build_system(beta=1e5), 5000.0)


def test_a_run_the_estimate_misjudged_stops_at_the_bound(monkeypatch):
    """The estimate is an estimate: the engine's ``max_steps`` is the bound that holds."""
    monkeypatch.setattr(S, "estimate_steps", lambda system, t_end: (1.0, "none", math.inf))
    monkeypatch.setattr(S, "MAX_RUN_STEPS", 300)  # the paper's run needs ~3000 in 1000 s
    with pytest.raises(ValueError) as exc:
        S.compute_run(S.Inputs())
    line = str(exc.value)
    assert "the run stopped at t = " in line and "after 300 integrator steps, the explorer's " \
           "bound per run" in line and "\n" not in line
    t_stop = float(line.split("t = ")[1].split(" s")[0])
    assert 20 < t_stop < 200  # about 300 steps of the ~3 per second the engine takes
    # a Fig. 5 panel: each run gets its share of the panel's bound
    monkeypatch.setattr(S, "MAX_FIG5_STEPS", 12 * 100)
    view = S.compute_fig5(S.with_field(S.Inputs(), "t_end", "200"), 6, 2, threads=1)
    assert view.capped.all() and not view.ok.any()


def test_the_page_says_the_bound_in_one_line(monkeypatch):
    pytest.importorskip("panel")
    from sleighsync.explore.app import Explorer

    app = Explorer(S.with_field(S.Inputs(), "t_end", "100"))
    assert app.wait(120)
    good = app.view
    app.fields["freq"].value = "1e5"
    assert app.wait(60)
    (line,) = app.errors.values()
    assert "integrator steps, more than the explorer's bound of 1,000,000" in line
    assert line.endswith("(still showing β = 1)") and app.view is good
    assert app.inputs.freq == 1.0 and "integrator steps" in app.error.object
    app.close()
