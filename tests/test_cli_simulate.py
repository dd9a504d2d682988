"""`sleighsync simulate`: JSON output, netCDF file, and every bad input -> one line, exit 2."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
import xarray as xr

from sleighsync import build_system, simulate
from sleighsync.cli import main

EXE = [sys.executable, "-m", "sleighsync"]


def test_json_and_netcdf(tmp_path, capsys):
    out = tmp_path / "run.nc"
    rc = main(["simulate", "--dphi", "pi", "--theta0", "0.5", "2.5", "--t-end", "200",
               "--average-periods", "10", "--json", "--output", str(out)])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("ubar", "omegabar", "thetabar", "heading_difference", "platform_amplitude",
                "residuals", "model", "params", "t_end", "average_window"):
        assert key in d
    assert set(d["residuals"]) == {"momentum", "power", "constraint"}
    assert len(d["ubar"]) == 2 and d["model"] == "consistent"
    ref = simulate(build_system(dphi=math.pi, theta0=[0.5, 2.5]), 200.0, average_periods=10,
                   sample_interval=None).summary
    assert d["ubar"] == list(ref.ubar)  # the CLI is the API
    ds = xr.open_dataset(out, engine="h5netcdf")
    for v in ("X", "Y", "Xdot", "Ydot"):
        assert ds[v].dims == ("time",)
    for v in ("x", "y", "theta", "u", "omega", "tau"):
        assert ds[v].dims == ("time", "sleigh")
    # CF: per-sleigh parameters are variables along `sleigh`, scalars global attributes, and
    # every variable says its units and what it is
    for name in ("m", "I", "b", "c", "c_r", "B", "phi", "theta0"):
        assert ds[name].dims == ("sleigh",) and name not in ds.attrs
    assert list(ds["theta0"].values) == [0.5, 2.5] and ds["phi"].values[1] == math.pi
    for name in ("M", "K", "Omega", "beta", "model", "dphi"):
        assert name in ds.attrs
    assert ds.attrs["Conventions"].startswith("CF-")
    for name in ds.variables:
        assert ds[name].attrs.get("units") and ds[name].attrs.get("long_name"), name
    ds.close()


def test_per_sleigh_params_and_n(capsys):
    rc = main(["simulate", "--n-sleighs", "3", "--param", "B=1,0.5,2", "--param", "K=2",
               "--t-end", "50", "--average-periods", "5", "--json"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert len(d["ubar"]) == 3 and d["params"]["B"] == [1.0, 0.5, 2.0] and d["params"]["K"] == 2


BAD = [
    (["--param", "m=-1"], "`m` must be a finite number > 0"),
    (["--param", "I=0"], "`I` must be a finite number > 0"),
    (["--param", "M=0"], "`M` must be a finite number > 0"),
    (["--param", "b=-0.1"], "`b` must be a finite number >= 0"),
    (["--param", "c=-1"], "`c` must be a finite number >= 0"),
    (["--param", "c_r=-1"], "`c_r` must be a finite number >= 0"),
    (["--param", "K=-1"], "`K` must be a finite number >= 0"),
    (["--param", "B=nan"], "`B` must be a finite number"),
    (["--param", "B=inf"], "`B` must be a finite number"),
    (["--param", "zeta=1"], "unknown parameter `zeta`"),
    (["--param", "m=abc"], "`m` must be a finite number > 0, got 'abc'"),
    (["--param", "B=1,2,3", "--n-sleighs", "2"], "one value or one per sleigh (2), got 3"),
    (["--theta0", "1", "2", "3", "--n-sleighs", "2"], "--theta0 takes one value per sleigh"),
    (["--t-end", "0"], "--t-end must be > 0"),  # the option typed, not the API's `t_end`
    (["--t-end=-5"], "--t-end must be > 0"),
    (["--n-sleighs", "0"], "--n-sleighs: must be an integer in [1, 256]"),
    (["--rtol", "0"], "--rtol must be a finite number > 0"),
    (["--rtol=-1e-3"], "--rtol must be a finite number > 0"),
    (["--sample-interval", "0"], "--sample-interval must be > 0"),
    (["--model", "nope"], "invalid choice: 'nope'"),
    (["--dphi", "pie"], "not a number: 'pie'"),
    (["--t-end", "10", "--average-periods", "5"],
     "--average-periods = 5 periods of 6.28319 s do not fit in --t-end = 10 s; allowed: at most "
     "1 period, or --t-end >= 31.4159 s"),
    (["--param", "m"], "--param expects NAME=VALUE"),
]


@pytest.mark.parametrize("args,msg", BAD)
def test_bad_input_one_line_exit_2(args, msg, capsys):
    rc = main(["simulate", *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert msg in err, err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_bad_input_subprocess_no_traceback():
    r = subprocess.run([*EXE, "simulate", "--param", "m=-1"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


@pytest.mark.parametrize("kw,msg", [
    (dict(m=-1.0), "`m`"), (dict(I=0.0), "`I`"), (dict(M=-2.0), "`M`"), (dict(K=-1.0), "`K`"),
    (dict(c=math.nan), "`c`"), (dict(B=math.inf), "`B`"), (dict(zeta=1.0), "`zeta`"),
    (dict(b="x"), "`b`"), (dict(theta0=[1, 2, 3]), "one per sleigh (2)"),
    (dict(n_sleighs=0), "`n_sleighs`"), (dict(model="bogus"), "`model`"),
])
def test_api_raises_value_error(kw, msg):
    with pytest.raises(ValueError, match=msg.replace("(", r"\(").replace(")", r"\)")):
        kw.setdefault("n_sleighs", 2)
        build_system(**kw)


@pytest.mark.parametrize("kw,msg", [(dict(t_end=0.0), "t_end"), (dict(rtol=0.0), "rtol"),
                                    (dict(method="euler"), "method"),
                                    (dict(average_periods=0), "average_periods")])
def test_api_run_options(kw, msg):
    t_end = kw.pop("t_end", 100.0)
    with pytest.raises(ValueError, match=msg):
        simulate(build_system(), t_end, **kw)


@pytest.mark.parametrize("out,msg", [("/proc/x.nc", "--output: cannot write"),
                                     ("", "--output must name a .nc file")])
def test_unwritable_output_refused_before_work(out, msg, capsys):
    rc = main(["simulate", "--t-end", "50", "--average-periods", "2", "--output", out])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and err.count("\n") == 1


def test_output_directory_refused(tmp_path, capsys):
    d = tmp_path / "d.nc"
    d.mkdir()
    assert main(["simulate", "--output", str(d)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_negative_and_implicit_pi_expressions(capsys):
    rc = main(["simulate", "--dphi", "-pi/2", "--theta0", "-pi/2", "3pi/2", "--t-end", "50",
               "--average-periods", "2", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert d["params"]["phi"] == [0.0, -math.pi / 2]
    assert d["params"]["theta0"] == [-math.pi / 2, 3 * math.pi / 2]


def test_conflicting_theta0_refused(capsys):
    assert main(["simulate", "--theta0", "1", "2", "--param", "theta0=3,4"]) == 2
    assert "either --theta0 or --param theta0" in capsys.readouterr().err


def test_failed_run_has_no_numbers(capsys, tmp_path):
    out = tmp_path / "failed.nc"
    rc = main(["simulate", "--t-end", "50", "--average-periods", "2", "--param", "B=1e300",
               "--json", "--output", str(out)])
    d = json.loads(capsys.readouterr().out)
    assert rc == 1 and d["status"] != "ok"
    assert d["ubar"] == [None, None] and d["residuals"]["power"] is None
    # the file says so too, and where the run stopped
    ds = xr.open_dataset(out, engine="h5netcdf")
    assert ds.attrs["status"] == d["status"] and ds.attrs["t_reached"] < 50.0
    ok = simulate(build_system(), 50.0, average_periods=2, sample_interval=1.0).trajectory
    assert ok.attrs["status"] == "ok" and ok.attrs["t_reached"] == 50.0


def test_written_files_get_the_usual_mode(tmp_path):
    import os
    import stat

    out = tmp_path / "r.nc"
    assert main(["simulate", "--t-end", "20", "--average-periods", "1", "--output",
                 str(out)]) == 0
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask


@pytest.mark.parametrize("args,words", [
    (["orbit", "--rtol", "1e-9"], "unrecognized arguments"),
    # continue takes --dphi when it varies another parameter; in dphi it is the axis
    (["continue", "--dphi", "1"], "--dphi is the continuation parameter"),
    (["basins", "--theta0", "1", "2"], "unrecognized arguments")])
def test_options_a_command_would_ignore_are_refused(args, words, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1


def test_params_json_lists_every_parameter_with_a_usable_default(capsys):
    from sleighsync.params import FORCING_PARAMS, PLATFORM_PARAMS, SLEIGH_PARAMS

    assert main(["params", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert set(rows) == set(SLEIGH_PARAMS) | set(PLATFORM_PARAMS) | set(FORCING_PARAMS)
    assert rows["Omega"]["default"] == "beta*sqrt(K/M)"  # a rule, not null
    assert rows["m"]["default"] == 1.0 and rows["m"]["allowed"] == "a finite number > 0"
