"""Each figure module draws from small real data and yields the expected panels."""

from __future__ import annotations

import math

import pytest

from sleighsync.paper import figures
from sleighsync.paper.reproduce import Config, compute
from sleighsync.style import sleigh_color

TINY = Config(n_dphi=8, n_draws=2, t_end=120.0, betas=(2.0,), n_beta_draws=1, traj_t_end=120.0,
              samples_per_period=32, average_periods=4, floquet_step=2 * math.pi / 8,
              name="tiny", atlas_beta=None,
               atlas_mass=None)


@pytest.fixture(scope="module")
def data():
    return compute("consistent", TINY)


@pytest.mark.parametrize("name", sorted(figures.PANELS))
def test_figure_panels(data, name):
    fig = figures.draw(name, data)
    axes = [a for a in fig.axes if a.get_visible()]
    assert len(axes) == figures.PANELS[name]
    for ax in axes:  # every panel labelled, and the labels carry units where there are units
        assert ax.get_xlabel() and ax.get_ylabel()
        assert ax.has_data() or ax.patches


def test_fig3_colours_and_content(data):
    fig = figures.fig3.draw(data.traj, data.period)
    # the u(t) panel of the first row: one line per sleigh in the fixed colours
    colours = [ln.get_color() for ln in fig.axes[1].get_lines()]
    assert colours == [sleigh_color(1), sleigh_color(2)]
    # the paths start at the origin
    for ln in fig.axes[4].get_lines():
        x, y = ln.get_data()
        assert abs(x[0]) < 1e-12 and abs(y[0]) < 1e-12
    # the mean-heading marker sits on the unit circle
    x, y = fig.axes[0].get_lines()[2].get_data()
    assert math.hypot(x[0], y[0]) == pytest.approx(1.0)


def test_fig5_points_are_the_table(data):
    """Every successful row is a point; the rows whose certificate says they had not settled
    are the red crosses, the others the dots."""
    sweep = data.sweep.copy()
    sweep.loc[sweep.index[::3], "converged"] = True  # (the tiny runs are all too short)
    fig = figures.fig5.draw(sweep)
    dots, crosses = fig.axes[1].get_lines()
    assert dots.get_marker() == "." and crosses.get_marker() == "x"
    ok = sweep[sweep.status == "ok"]
    for line, part in ((dots, ok[ok.converged]), (crosses, ok[~ok.converged])):
        x, y = line.get_data()
        assert len(x) == len(part) > 0
        assert y == pytest.approx((part.ubar_1 - part.ubar_2).to_numpy())


def test_fig6_needs_rows_at_pi(data):
    with pytest.raises(ValueError, match="no successful rows"):
        figures.fig6.draw(data.sweep, dphi=0.123)


def test_unknown_figure(data):
    with pytest.raises(ValueError, match="fig3"):
        figures.draw("fig9", data)


@pytest.mark.parametrize("name", sorted(figures.PANELS))
def test_figures_draw_on_the_callers_axes_and_leave_the_backend(data, name):
    import matplotlib
    import matplotlib.pyplot as plt

    backend = matplotlib.get_backend()
    n = figures.PANELS[name]
    rows = {"fig3": 4, "fig4": 4, "fig7": 4}.get(name, 1)
    fig, axes = plt.subplots(rows, n // rows)
    try:
        fig.suptitle("mine")
        got = figures.draw(name, data, axes=axes)
        assert got is fig and fig.get_suptitle() == "mine"  # their figure, their title
        assert all(a.has_data() or a.patches for a in axes.flat)
        with pytest.raises(ValueError, match=f"must hold .* = {n} axes"):
            figures.draw(name, data, axes=axes.flat[:1])
        sub = plt.figure().subfigures(1, 1)  # a SubFigure is a place to draw too
        figures.draw(name, data, fig=sub)
        assert len(sub.axes) == n
    finally:
        plt.close("all")
    assert matplotlib.get_backend() == backend


def test_stability_plots_draw_on_given_axes(tmp_path):
    import matplotlib
    import matplotlib.pyplot as plt

    from sleighsync import build_system
    from sleighsync.stability.basins import basins, plot_basins
    from sleighsync.stability.continuation import continue_dphi
    from sleighsync.stability.plots import plot_branches

    backend = matplotlib.get_backend()
    ds = basins(build_system(dphi=math.pi / 2), 3, t_end=150.0, chunks=1)
    cont = continue_dphi(build_system(), starts=(0.0,), span=(0.0, 0.6), step=0.3,
                         guess_time=300.0)
    fig, ax = plt.subplots(1, 3)
    try:
        assert plot_basins(ds, ax=ax[0]) is fig and ax[0].images
        assert plot_branches(cont, ax=ax[1:]) is fig and ax[1].lines and ax[2].lines
        with pytest.raises(ValueError, match="two axes"):
            plot_branches(cont, ax=ax[:1])
    finally:
        plt.close("all")
    own = plot_basins(ds, tmp_path / "b.png")  # a figure of its own, written
    assert (tmp_path / "b.png").stat().st_size > 1000 and own.axes
    assert plot_branches(cont).axes and matplotlib.get_backend() == backend
