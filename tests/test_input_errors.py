"""Inputs that used to give a traceback or a misleading message: one line and exit 2 (CLI),
ValueError / TypeError naming the input (API); real NumPy numbers are numbers."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from sleighsync import build_system, parse_number, run_ensemble
from sleighsync.cli import main
from sleighsync.expressions import MAX_EXPRESSION_DEPTH, MAX_EXPRESSION_LENGTH, NumberError

EXE = [sys.executable, "-m", "sleighsync"]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = os.path.join(ROOT, "src", "sleighsync", "examples", "sweep-small.toml")

DEEP_MINUS = "-" * 1000 + "1"
LONG_SUM = "+".join(["1"] * 20000)


# ------------------------------------------------------------------------------ expressions
@pytest.mark.parametrize("text,reason", [
    ("(-1)**0.5", "the result is complex"),
    ("(-8)**(1/3)", "the result is complex"),
    ("10**10**10", "too large for a float"),
    ("9**9**9", "too large for a float"),
    ("1/0", "division by zero"),
    (DEEP_MINUS, f"at most {MAX_EXPRESSION_LENGTH} characters"),
    (LONG_SUM, f"at most {MAX_EXPRESSION_LENGTH} characters"),
    ("-" * (MAX_EXPRESSION_DEPTH + 1) + "1", f"nested deeper than {MAX_EXPRESSION_DEPTH}"),
    ("+".join(["1"] * (MAX_EXPRESSION_DEPTH + 2)), f"nested deeper than {MAX_EXPRESSION_DEPTH}"),
    (True, "a bool"), (np.bool_(False), "a bool"), (1j, "complex"),
    (np.complex128(1.0), "complex"), (10 ** 400, "too large for a float"),
    ("nan", "not finite"), ("-inf", "not finite"), ("2*Infinity", "not finite"),
])
def test_parse_number_refuses_with_the_reason(text, reason):
    with pytest.raises(NumberError, match=reason.replace("(", r"\(")) as info:
        parse_number(text)
    assert isinstance(info.value, ValueError) and "\n" not in str(info.value)
    assert len(str(info.value)) < 260  # a 40,000-character input is not echoed whole
    assert str(info.value).endswith(NumberError.ALLOWED)  # and what is allowed


def test_parse_number_limits_leave_ordinary_expressions_alone():
    assert parse_number("-" * MAX_EXPRESSION_DEPTH + "1") == (-1.0) ** MAX_EXPRESSION_DEPTH
    assert parse_number("+".join(["1"] * MAX_EXPRESSION_DEPTH)) == MAX_EXPRESSION_DEPTH
    assert parse_number("3pi/2") == 3 * math.pi / 2 and parse_number("2**-1") == 0.5
    assert parse_number(" " * 2 + "1" + " " * (MAX_EXPRESSION_LENGTH - 3)) == 1.0


@pytest.mark.parametrize("value", [np.int64(2), np.int32(2), np.float32(2.0), np.float64(2.0),
                                   np.array(2.0), np.array(2), np.uint8(2)])
def test_numpy_real_numbers_are_numbers(value):
    assert parse_number(value) == 2.0
    s = build_system(m=value, K=value, Omega=value, dphi=value)
    assert s.sleighs[0].m == 2.0 and s.platform.K == 2.0 and s.Omega == 2.0 and s.dphi == 2.0
    assert build_system(n_sleighs=value).n == 2


def test_per_sleigh_values_take_any_1d_sequence_or_array():
    ref = build_system(theta0=[0.5, 2.5], B=[1.0, 0.8])
    assert build_system(theta0=np.array([0.5, 2.5]), B=(1.0, 0.8)) == ref
    assert build_system(theta0=np.array([0.5, 2.5], dtype=np.float32)).sleigh_values(
        "theta0") == (0.5, 2.5)
    assert build_system(theta0=np.arange(3.0)).n == 3  # the array's length gives n_sleighs
    assert build_system(theta0=range(3)).sleigh_values("theta0") == (0.0, 1.0, 2.0)


@pytest.mark.parametrize("kw,msg", [
    (dict(m=True), "`m` must be a finite number > 0, got True (a bool)"),
    (dict(m=np.bool_(True)), "(a bool)"),
    (dict(B=1j), "`B` must be a finite number, got 1j (complex)"),
    (dict(B=np.complex64(1)), "(complex)"),
    (dict(theta0="(-1)**0.5"), "`theta0` must be a finite number, got '(-1)**0.5' (the result "
                               "is complex)"),
    (dict(theta0=DEEP_MINUS), "at most 1000 characters"),
    (dict(dphi="9**9**9"), "`dphi` must be a finite number, got '9**9**9' (too large"),
    (dict(dphi="abc"), "`dphi` must be a finite number, got 'abc'"),
    (dict(theta0=np.zeros((2, 2))), "`theta0` takes a number or a 1-d sequence"),
    (dict(theta0=np.array([0.5, 2.5]), n_sleighs=3), "one value or one per sleigh (3), got 2"),
    (dict(n_sleighs=float("inf")), "`n_sleighs` must be an integer in [1, 256], got inf"),
    (dict(n_sleighs=2.5), "`n_sleighs` must be an integer in [1, 256]"),
    (dict(n_sleighs=True), "`n_sleighs` must be an integer in [1, 256]"),
])
def test_build_system_refuses_with_a_clear_value_error(kw, msg):
    with pytest.raises(ValueError) as info:
        build_system(**kw)
    assert msg in str(info.value)


def test_run_ensemble_checks_argument_types():
    with pytest.raises(TypeError, match=r"^`systems\[0\]` must be a System, got NoneType$"):
        run_ensemble([None])
    with pytest.raises(TypeError, match=r"`systems\[1\]` must be a System, got str"):
        run_ensemble([build_system(), "x"])
    with pytest.raises(TypeError, match="got one System; pass \\[system\\]"):
        run_ensemble(build_system())
    with pytest.raises(TypeError, match="sequence of System objects, got int"):
        run_ensemble(5)
    # beyond int64 (the kernels' step counter): one line, not Numba's typing error
    for big in (2**63, 2**70):
        with pytest.raises(ValueError, match=r"^`max_steps` must be an integer from 1 to "
                                             r"2\*\*63 - 1, got "):
            run_ensemble([build_system()], 50.0, max_steps=big)


def test_the_engine_refuses_to_run_uncompiled_in_one_line(monkeypatch):
    """NUMBA_DISABLE_JIT: the vector intrinsics have no pure-Python form (a fault-injection
    run found a NotImplementedError traceback)."""
    import numba

    monkeypatch.setattr(numba.config, "DISABLE_JIT", 1)
    with pytest.raises(ValueError, match="^the engine needs its compiled kernels: unset "
                                         "NUMBA_DISABLE_JIT$"):
        run_ensemble([build_system()], 50.0)


# ------------------------------------------------------------------------------ command line
def one_line_exit_2(args: list[str], capsys) -> str:
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("args,msg", [
    (["--param", "B=(-1)**0.5"], "`B` must be a finite number, got '(-1)**0.5' (the result is "
                                 "complex)"),
    (["--param", f"B={LONG_SUM}"], "at most 1000 characters"),
    (["--param", "K=10**10**10"], "`K` must be a finite number >= 0, got '10**10**10' (too "
                                  "large for a float)"),
    ([f"--dphi={DEEP_MINUS}"], "argument --dphi: not a number"),
    (["--dphi", "9**9**9"], "argument --dphi: not a number: '9**9**9' (too large for a float)"),
    (["--theta0", "(-1)**0.5", "1"], "argument --theta0: not a number: '(-1)**0.5' (the result "
                                     "is complex)"),
    (["--n-sleighs", "9" * 5000], "argument --n-sleighs: not an integer"),
])
def test_cli_expressions_one_line_exit_2(args, msg, capsys):
    err = one_line_exit_2(["simulate", "--t-end", "20", "--average-periods", "1", *args], capsys)
    assert msg in err
    assert len(err) < 300


@pytest.mark.parametrize("arg", [f"B={LONG_SUM}", "B=(-1)**0.5", f"--dphi={DEEP_MINUS}"])
def test_cli_expressions_no_traceback_in_a_real_process(arg):
    args = ["--param", arg] if arg.startswith("B=") else [arg]
    r = subprocess.run([*EXE, "simulate", "--t-end", "20", "--average-periods", "1", *args],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr and r.stdout == ""


def spec_file(tmp_path, body: str) -> str:
    path = tmp_path / "spec.toml"
    path.write_text(body)
    return str(path)


BASE = "[system]\nt_end = 100.0\naverage_periods = 10\n"


@pytest.mark.parametrize("body,msg", [
    (BASE + "[system.params]\nB = \"(-1)**0.5\"\n",
     "`system.params.B` must be a number or a pi expression, got '(-1)**0.5' (the result is "
     "complex)"),
    (BASE + f"[axes.dphi]\nvalues = [0.0, \"{DEEP_MINUS}\"]\n",
     "`axes.dphi.values[1]` must be a number or a pi expression"),
    (BASE + f"[axes.dphi]\nstart = 0.0\nstop = \"{LONG_SUM}\"\nnum = 3\n",
     "`axes.dphi.stop` must be a number or a pi expression"),
    (BASE + "[axes.theta0]\nuniform = [0.0, \"9**9**9\"]\nsamples = 2\nseed = 1\n",
     "`axes.theta0.uniform[1]` must be a number or a pi expression, got '9**9**9' (too large"),
    (BASE + "[system.params]\ntheta0 = [0.0, \"(-1)**0.5\"]\n",
     "`system.params.theta0[1]` must be a number"),
    ("", "empty spec"),
    ("# only a comment\n\n", "empty spec"),
])
def test_spec_values_one_line_exit_2(tmp_path, capsys, body, msg):
    err = one_line_exit_2(["sweep", spec_file(tmp_path, body), "--out", str(tmp_path / "o"),
                           "--quiet"], capsys)
    assert msg in err and "spec.toml" in err
    assert not os.path.exists(tmp_path / "o")


def test_empty_spec_refused_in_a_real_process(tmp_path):
    r = subprocess.run([*EXE, "sweep", spec_file(tmp_path, ""), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "empty spec" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("args,option", [
    (["simulate", "--t-end", "20", "--average-periods", "1", "--output", "{d}/run.nc"],
     "--output"),
    (["basins", "--n-theta", "2", "--t-end", "20", "--average-periods", "1", "--image",
      "{d}/b.png"], "--image"),
    (["basins", "--n-theta", "2", "--t-end", "20", "--average-periods", "1", "--output",
      "{d}/b.nc"], "--output"),
    (["continue", "--starts", "0", "--plot", "{d}/c.png"], "--plot"),
    (["animate", "--out", "{d}/a.gif"], "--out"),
    (["sweep", SMALL, "--out", "{d}/store"], "--out"),
])
def test_missing_output_folders_are_refused_not_created(tmp_path, capsys, args, option):
    missing = tmp_path / "no" / "such"
    args = [a.replace("{d}", str(missing)) for a in args]
    err = one_line_exit_2(args, capsys)
    assert f"{option}: folder" in err and "does not exist" in err
    assert not (tmp_path / "no").exists()


def test_sweep_out_folder_itself_may_be_new(tmp_path, capsys):
    from sleighsync._io import check_out_dir

    check_out_dir(str(tmp_path / "new-store"), "--out")  # no error: the parent exists
    assert not (tmp_path / "new-store").exists()


@pytest.mark.parametrize("args,advice,not_advice", [
    (["--max-steps", "10"], "raise --max-steps (now 10) or shorten --t-end", "--rtol"),
    (["--param", "B=1e300"], "the parameters may make the system stiff or blow up", "--rtol"),
])
def test_advice_after_a_failed_run_matches_its_cause(capsys, args, advice, not_advice):
    rc = main(["simulate", "--t-end", "50", "--average-periods", "2", *args])
    err = capsys.readouterr().err
    assert rc == 1 and advice in err and not_advice not in err, err


def test_numpy_scalars_are_numbers_for_the_run_options():
    import numpy as np

    from sleighsync import build_system, simulate

    s = build_system()
    a = simulate(s, np.float32(150.0), rtol=np.float64(1e-8), atol=np.array(1e-8),
                 max_steps=np.int64(10**6), sample_interval=None).summary
    b = simulate(s, 150.0, sample_interval=None).summary
    assert a.ubar == b.ubar and a.t_end == 150.0  # the same run, bit for bit
    with pytest.raises(ValueError, match="`t_end` must be a finite number > 0"):
        simulate(s, np.bool_(True))
    with pytest.raises(TypeError, match="`system` must be a System, got NoneType"):
        simulate(None)


def test_cli_warnings_are_one_line(capsys, monkeypatch):
    import argparse
    import warnings

    from sleighsync import cli
    from sleighsync.errors import QualityWarning

    def noisy(args):
        warnings.warn("balance laws\n violated", QualityWarning, stacklevel=1)
        warnings.warn("overflow in exp", RuntimeWarning, stacklevel=1)
        return 0

    real = cli.build_parser

    def parser():
        p = real()
        p.parse_args = lambda argv: argparse.Namespace(func=noisy)
        return p

    monkeypatch.setattr(cli, "build_parser", parser)
    assert cli.main(["simulate"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == ["sleighsync: warning: balance laws violated",
                   "sleighsync: warning: RuntimeWarning: overflow in exp"]


def test_cli_lines_name_the_command_and_what_is_allowed(capsys):
    assert main(["simulate", "--theta0", "nan", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sleighsync simulate: error: argument --theta0: not a number: 'nan'")
    assert "allowed: a finite number" in err and err.count("\n") == 1
    assert main(["simulate", "--t-end", "5"]) == 2  # no --average-periods was given: not blamed
    err = capsys.readouterr().err
    assert "--t-end = 5 s is shorter than one forcing period" in err
    assert "--average-periods" not in err


def test_a_reader_that_leaves_early_is_no_error():
    """`sleighsync params | head -c 10`: the closed pipe ends the command quietly with 0 (a
    BrokenPipeError is an OSError, and must not be reported as a file that cannot be read)."""
    r = subprocess.run(["bash", "-c", f"set -o pipefail; {sys.executable} -m sleighsync "
                        "params | head -c 10 > /dev/null"], capture_output=True, text=True)
    assert r.returncode == 0 and "cannot access" not in r.stderr, r.stderr
