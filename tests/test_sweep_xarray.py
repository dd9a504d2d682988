"""A sweep store as data: ``load_sweep(..., as_xarray=True)`` and ``SweepRun.to_xarray()`` put the
spec's axes on dimensions (``.sel`` on both), per-sleigh fields along ``sleigh``, and hold the
same numbers as the table."""

from __future__ import annotations

import json
import math

import numpy as np

from sleighsync.sweep import GridAxis, RandomAxis, SweepSpec, SystemSpec, load_sweep, run_sweep


def _spec():
    return SweepSpec(system=SystemSpec(n_sleighs=2, t_end=60.0, average_periods=4),
                     axes=(GridAxis("dphi", start=0.0, stop="pi", num=3),
                           RandomAxis("theta0", uniform=(0.0, "2*pi"), samples=4, seed=5)),
                     combine="product", chunk_size=4)


def test_a_3_by_4_store_as_a_dataset(tmp_path):
    run = run_sweep(_spec(), tmp_path / "s")
    ds = run.to_xarray()
    assert dict(ds.sizes) == {"dphi": 3, "theta0_draw": 4, "sleigh": 2}
    assert ds["ubar"].dims == ("dphi", "theta0_draw", "sleigh")
    assert ds["theta0"].dims == ("dphi", "theta0_draw", "sleigh")  # the draws, as coordinates
    np.testing.assert_allclose(ds["dphi"].values, [0.0, math.pi / 2, math.pi])
    # the same numbers as the table, row by row
    df = load_sweep(tmp_path / "s")
    for _, r in df.iterrows():
        cell = ds.sel(dphi=r["dphi"], theta0_draw=int(r["theta0_draw"]))
        assert cell["ubar"].sel(sleigh=2).item() == r["ubar_2"]
        assert cell["theta0"].sel(sleigh=1).item() == r["theta0_1"]
        assert cell["heading_difference"].item() == r["heading_difference"]
    # the draws of one start are the same at every dphi (a product: one set per draw)
    assert (ds["theta0"].isel(dphi=0) == ds["theta0"].isel(dphi=2)).all()
    assert json.loads(ds.attrs["spec"]) == df.attrs["spec"] and ds.attrs["n_tasks"] == 12
    assert ds["ubar"].attrs["units"] == "m s-1"


def test_a_zip_spec_puts_its_second_axis_along_the_first(tmp_path):
    spec = SweepSpec(system=SystemSpec(n_sleighs=2, t_end=40.0, average_periods=2),
                     axes=(GridAxis("dphi", start=0.0, stop="pi", num=3),
                           GridAxis("K", start=1.0, stop=3.0, num=3)),
                     combine="zip", chunk_size=3)
    run_sweep(spec, tmp_path / "z")
    ds = load_sweep(tmp_path / "z", as_xarray=True)
    assert dict(ds.sizes) == {"dphi": 3, "sleigh": 2}
    assert ds["K"].dims == ("dphi",) and list(ds["K"].values) == [1.0, 2.0, 3.0]
