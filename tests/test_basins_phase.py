"""Basins from the ensemble engine and phase measures, against known phases and orbits."""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

from sleighsync import build_system, simulate
from sleighsync.cli import main
from sleighsync.stability.basins import CLASSES, basins, class_counts
from sleighsync.stability.floquet import find_orbit
from sleighsync.stability.phase import kuramoto, phase_locking


def _synthetic(offset: float, detune: float = 1.0, omega: float = 1.0) -> xr.Dataset:
    t = np.arange(0.0, 400.0, 0.05)
    w = np.column_stack([np.sin(omega * t), np.sin(detune * omega * t + offset)])
    return xr.Dataset({"omega": (("time", "sleigh"), w)},
                      coords={"time": t, "sleigh": [1, 2]}, attrs={"Omega": omega})


def test_phase_measures_of_known_signals():
    locked = _synthetic(0.7)
    pl = phase_locking(locked)
    assert abs(pl.final - 1) < 1e-3 and abs(pl.mean_phase_difference - 0.7) < 1e-3
    # two unit phasors 0.7 apart: R = |cos(0.35)|
    assert abs(kuramoto(locked).final - math.cos(0.35)) < 1e-3
    drifting = _synthetic(0.0, detune=1.37)
    assert phase_locking(drifting, window=100.0).final < 0.1
    assert float(pl.series.min()) > 0.99


def test_phase_measures_of_the_sync_states():
    anti = simulate(build_system(dphi=math.pi, theta0=[0.5, 2.5]), 300.0).trajectory
    pl = phase_locking(anti)
    assert pl.final > 0.999 and abs(abs(pl.mean_phase_difference) - math.pi) < 1e-2
    assert kuramoto(anti).final < 1e-2
    inph = simulate(build_system(dphi=0.0, theta0=[0.5, 2.5]), 300.0).trajectory
    assert kuramoto(inph).final > 0.999


@pytest.mark.slow
def test_basins_agree_with_the_orbits():
    drift = basins(build_system(dphi=math.pi / 2), 4, chunks=2)
    counts = class_counts(drift)
    assert set(counts) <= {"drift+", "drift-"} and sum(counts.values()) == 16
    o = find_orbit(build_system(dphi=math.pi / 2, theta0=[0.5, 2.5]))
    w = np.abs(drift["omegabar_1"].values)
    assert np.max(np.abs(w - abs(o.omegabar))) < 1e-7
    aligned = basins(build_system(dphi=math.pi), 3, X0=[0.0, 0.5])
    assert aligned["klass"].shape == (2, 3, 3)
    assert (aligned["klass"].values == CLASSES.index("aligned")).all()
    assert np.max(np.abs(aligned["heading_difference"].values)) < 1e-6


def test_basins_cli_writes_image_and_data(tmp_path, capsys):
    img, data = tmp_path / "b.png", tmp_path / "b.nc"
    assert main(["basins", "--dphi", "pi", "--n-theta", "3", "--t-end", "300", "--quiet",
                 "--image", str(img), "--output", str(data)]) == 0
    assert img.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ds = xr.load_dataset(data, engine="h5netcdf")
    assert ds["klass"].shape == (1, 3, 3) and ds.attrs["classes"].split(",") == list(CLASSES)
    capsys.readouterr()
    assert main(["basins", "--n-sleighs", "3"]) == 2
    assert "two sleighs" in capsys.readouterr().err
    # what the grid sets cannot also be set by --param: refused, not silently replaced
    assert main(["basins", "--param", "theta0=1,2"]) == 2
    assert "--param theta0 is not allowed here" in capsys.readouterr().err
    assert main(["basins", "--X0", "0", "0.1", "--param", "X0=0.3"]) == 2
    assert "--param X0 is not allowed here" in capsys.readouterr().err
