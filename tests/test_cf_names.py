"""CF names that plots can use: every variable sleighsync writes has a short ``long_name`` (a
few words: xarray's axis labels wrap at 30 characters) and the full explanation in
``description``."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from sleighsync import build_system, run_ensemble, simulate  # noqa: E402
from sleighsync.metadata import MAX_SHORT_NAME, SHORT_NAMES, SUMMARY  # noqa: E402
from sleighsync.params import ALL_PARAMS  # noqa: E402


def _variables(ds):
    return [ds[name] for name in ds.variables]


def test_every_field_and_parameter_has_a_short_name():
    for name in [*SUMMARY, *ALL_PARAMS]:
        assert name in SHORT_NAMES, name
    assert all(len(v) <= MAX_SHORT_NAME for v in SHORT_NAMES.values())


def test_datasets_carry_short_names_and_their_descriptions():
    systems = [build_system(dphi=d, theta0=[0.5, 2.5]) for d in (0.0, 1.0, 2.0)]
    summary = run_ensemble(systems, 60.0, average_periods=2).to_xarray()
    traj = simulate(systems[1], 30.0, sample_interval=0.5).trajectory
    for ds in (summary, traj):
        for var in _variables(ds):
            ln = var.attrs.get("long_name")
            if ln is None:
                continue
            assert len(ln) <= MAX_SHORT_NAME, (var.name, ln)
            assert var.attrs.get("description"), var.name
    assert summary["ubar"].attrs["long_name"] == "mean forward speed"
    assert "averaging window" in summary["ubar"].attrs["description"]


def test_an_xarray_plot_labels_its_axes_on_one_line():
    ds = run_ensemble([build_system(dphi=d) for d in (0.0, 1.0, 2.0, 3.0)], 60.0,
                      average_periods=2).to_xarray()
    fig, ax = plt.subplots()
    ds["ubar"].sel(sleigh=1).plot(ax=ax)
    for label in (ax.get_xlabel(), ax.get_ylabel()):
        assert "\n" not in label and len(label) <= 45, label
    assert ax.get_ylabel() == "mean forward speed [m s-1]"
    plt.close(fig)
