"""Absurd but well-typed run inputs (issue #29, defects 13 and 15): tolerances double precision
cannot honour are refused up front, in the one place every run passes (and a sweep spec when
it is read); sample counts beyond any int are counted, not allocated; parameters that blow a
run up end in a status that says so, and the advice fits the cause."""

from __future__ import annotations

import numpy as np
import pytest

from sleighsync import build_system, run_ensemble, simulate
from sleighsync.cli import main
from sleighsync.sweep import SpecError, SweepSpec

SPEC = """[system]
t_end = 100.0
average_periods = 10
rtol = {rtol}
atol = {atol}
[axes.dphi]
start = 0.0
stop = 1.0
num = 2
"""


# ------------------------------------------------------------------------------ tolerances
@pytest.mark.parametrize("rtol,atol,msg", [
    (1e-300, 1e-300, "`rtol` must be in [1e-15, 1): below 1e-15 double precision"),
    (1e-16, 1e-8, "`rtol` must be in [1e-15, 1)"),
    (1e-8, 1e-300, "`atol` must be a finite number >= 1e-100: below it the error norm "
                   "overflows"),
])
def test_tolerances_double_precision_cannot_honour_are_refused(rtol, atol, msg):
    s = build_system()
    for run in (lambda: simulate(s, 20.0, rtol=rtol, atol=atol),
                lambda: run_ensemble([s], 20.0, rtol=rtol, atol=atol)):
        with pytest.raises(ValueError) as info:
            run()  # before: status "non-finite state" at t = 0 (1e-300), or a run
        assert msg in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(SpecError, match=msg.replace("`", "`system.", 1).replace("[", r"\[")
                       .replace("(", r"\(").replace(")", r"\)")):
        SweepSpec.from_toml(SPEC.format(rtol=rtol, atol=atol))


def test_cli_tolerances_are_one_line_naming_the_option(capsys, tmp_path):
    assert main(["simulate", "--rtol", "1e-300", "--atol", "1e-300", "--t-end", "20"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sleighsync: error: --rtol must be in [1e-15, 1)") and \
        err.count("\n") == 1, err
    assert main(["simulate", "--atol", "1e-300", "--t-end", "20"]) == 2
    assert "--atol must be a finite number >= 1e-100" in capsys.readouterr().err
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.format(rtol=1e-300, atol=1e-300))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "`system.rtol` must be in [1e-15, 1)" in err and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()  # refused before a store was made


def test_the_tightest_allowed_tolerances_still_give_the_physics():
    s = build_system()
    ref = simulate(s, 40.0, rtol=1e-12, atol=1e-14, sample_interval=None).summary
    for rtol, atol in ((1e-15, 1e-30), (1e-8, 1e-100), (1e-14, 1e-100)):
        tight = simulate(s, 40.0, rtol=rtol, atol=atol, sample_interval=None).summary
        assert tight.status == "ok" and tight.quality == "ok"
        np.testing.assert_allclose(tight.ubar, ref.ubar, rtol=0, atol=1e-7)
        assert tight.residuals["power"] < 1e-6  # the power balance holds to the tolerance


# ----------------------------------------------------------------------------- sample counts
@pytest.mark.parametrize("kw,msg", [
    (dict(t_end=1e300), "about 2e+301 samples per trajectory"),
    (dict(t_end=1e300, sample_interval=1e-300), "more than 1e308 samples per trajectory"),
    (dict(t_end=1e300, sample="stroboscopic"),
     "about 1.59e+299 samples per trajectory (1 trajectories) are more than 2e+08 values; "
     "allowed: a shorter `t_end` (one sample per forcing period)"),
])
def test_sample_counts_beyond_any_int_are_one_line(kw, msg):
    t_end = kw.pop("t_end")
    with pytest.raises(ValueError) as info:  # before: 300 digits, OverflowError, or NumPy's
        simulate(build_system(), t_end, **kw)  # "Maximum allowed size exceeded"
    assert msg in str(info.value) and len(str(info.value)) < 250


def test_cli_sample_count_names_the_option(capsys, tmp_path):
    out = str(tmp_path / "x.nc")
    assert main(["simulate", "--t-end", "1e300", "--sample-interval", "1e-300",
                 "--output", out]) == 2
    err = capsys.readouterr().err
    assert "more than 1e308 samples" in err and "a larger --sample-interval" in err
    assert err.count("\n") == 1


# --------------------------------------------------------------------- runs that cannot finish
@pytest.mark.parametrize("args,status,advice", [
    (["--param", "B=1e300"], "non-finite state", "a very large B"),
    (["--param", "M=1e-300"], "too many steps", "raise --max-steps (now 20,000)"),
    (["--param", "Omega=1e9"], "too many steps", "raise --max-steps (now 20,000) or shorten "
                                                 "--t-end"),
    (["--t-end", "1e300"], "too many steps", "or shorten --t-end"),
    (["--steady", "--t-max", "1e300"], "too many steps", "or shorten --t-max"),
    (["--rtol", "0.999999", "--atol", "1e100"], "non-finite state",
     "--rtol 0.999999 / --atol 1e+100 are loose enough"),
    (["--rtol", "1e-15", "--atol", "1e-100", "--t-end", "40"], "step size underflow",
     "are at the edge of what double precision can meet"),
])
def test_runs_that_cannot_finish_say_why_in_one_line(args, status, advice, capsys):
    rc = main(["simulate", *args, "--max-steps", "20000"])
    err = capsys.readouterr().err
    errors = [ln for ln in err.splitlines() if ln.startswith("sleighsync: error:")]
    assert rc == 1 and len(errors) == 1, err
    assert f"({status})" in errors[0] and advice in errors[0], errors[0]


def test_a_huge_step_budget_is_no_error_and_the_largest_is_said(capsys):
    assert main(["simulate", "--max-steps", str(2**63 - 1), "--t-end", "20", "--json"]) == 0
    assert '"status": "ok"' in capsys.readouterr().out
    assert main(["simulate", "--max-steps", str(2**63), "--t-end", "20"]) == 2
    err = capsys.readouterr().err
    assert "--max-steps must be an integer from 1 to 2**63 - 1" in err and err.count("\n") == 1


def test_steady_options_are_named_as_typed(capsys):
    assert main(["simulate", "--steady", "--t-max", "1e-300"]) == 2
    err = capsys.readouterr().err
    assert "--t-max = 1e-300 s is shorter than one forcing period" in err, err
