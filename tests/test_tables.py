"""Tables and datasets carry their inputs (issue 16, item 2): the input columns of a batch, the
N-d Dataset over a grid, CF attributes on every variable, per-sleigh inputs along ``sleigh``."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import sleighsync as ss
from sleighsync.errors import NotSteadyWarning
from sleighsync.metadata import FLAGS

DPHI = (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)
KS = (0.8, 1.0, 1.25)
T_END = 120.0


@pytest.fixture(scope="module")
def grid():
    systems = [ss.build_system(dphi=d, K=k) for k in KS for d in DPHI]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NotSteadyWarning)
        res = ss.run_ensemble(systems, T_END)
    return systems, res


def test_table_of_a_3x4_grid_has_its_inputs(grid):
    systems, res = grid
    tab = res.table()
    for col in ("dphi", "K", "theta0_1", "theta0_2", "phi_2"):
        assert col in tab, col
    assert "M" not in tab and "B_1" not in tab  # the same in every run: not an input column
    np.testing.assert_array_equal(tab["dphi"], [s.dphi for s in systems])
    np.testing.assert_array_equal(tab["K"], [s.platform.K for s in systems])
    np.testing.assert_array_equal(tab["theta0_2"], [s.sleigh_values("theta0")[1] for s in systems])
    # beta is held, so Omega moves with K: sqrt(K/M) at beta = 1, M = 1
    np.testing.assert_allclose(tab["Omega"], np.sqrt(tab["K"]), rtol=1e-15)


def test_to_xarray_is_the_grid_and_sel_finds_each_run(grid):
    systems, res = grid
    ds = res.to_xarray()
    assert ds.sizes["dphi"] == 4 and ds.sizes["K"] == 3 and ds.sizes["sleigh"] == 2
    np.testing.assert_array_equal(ds["dphi"], DPHI)
    np.testing.assert_array_equal(ds["K"], KS)
    tab = res.table()
    for k, s in enumerate(systems):  # every cell is its run's row
        cell = ds.sel(dphi=s.dphi, K=s.platform.K)
        np.testing.assert_array_equal(cell["ubar"], [tab.loc[k, "ubar_1"], tab.loc[k, "ubar_2"]])
        np.testing.assert_array_equal(cell["theta0"], s.sleigh_values("theta0"))
        np.testing.assert_array_equal(cell["phi"], s.sleigh_values("phi"))
    # a second, independent path: one simulate of one cell gives the same averages
    s = systems[6]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        one = ss.simulate(s, t_end=T_END)
    np.testing.assert_allclose(ds["ubar"].sel(dphi=s.dphi, K=s.platform.K), one.summary.ubar,
                               rtol=0, atol=1e-13)


def test_every_variable_has_cf_attributes(grid):
    _, res = grid
    ds = res.to_xarray()
    assert ds.attrs["Conventions"].startswith("CF-")
    for name in ds.variables:
        attrs = ds[name].attrs
        assert "long_name" in attrs, name
        if ds[name].dtype.kind in "fiub":
            assert "units" in attrs, name
    for name, (values, meanings) in FLAGS.items():
        if name in ds:
            assert list(ds[name].attrs["flag_values"]) == list(values)
            assert ds[name].attrs["flag_values"].dtype == ds[name].dtype  # as CF requires
            assert ds[name].attrs["flag_meanings"] == meanings
            assert set(np.unique(ds[name].values)) <= set(values)
    assert ds["ubar"].attrs["units"] == "m s-1" and ds["K"].attrs["units"] == "N/m"


def test_a_batch_that_is_not_a_grid_runs_over_run(grid):
    systems, _ = grid
    picked = [systems[0], systems[4], systems[1]]  # (0, 0.8), (0, 1), (pi/2, 0.8): no grid
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = ss.run_ensemble(picked, T_END).to_xarray()
    assert "run" in ds.dims and ds.sizes["run"] == 3
    np.testing.assert_array_equal(ds["dphi"], [s.dphi for s in picked])
    np.testing.assert_array_equal(ds["K"], [s.platform.K for s in picked])


def test_trajectory_per_sleigh_parameters_are_variables_along_sleigh():
    s = ss.build_system(n_sleighs=3, dphi=math.pi / 2, B=[1.0, 0.8, 1.2])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traj = ss.simulate(s, t_end=60.0).trajectory
    assert traj["B"].dims == ("sleigh",)
    np.testing.assert_array_equal(traj["B"], [1.0, 0.8, 1.2])
    assert not any(isinstance(v, (list, tuple, np.ndarray)) for v in traj.attrs.values())
    assert traj.attrs["Conventions"].startswith("CF-")
    for name in traj.data_vars:
        assert {"units", "long_name"} <= set(traj[name].attrs), name
