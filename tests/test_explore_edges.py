"""The explorer on its edges (issue #28 item 6, issue #26's readout for N > 2): what the page
shows where the numbers are round-off, the forcing is detuned, or there are more than two
sleighs."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("panel")

from sleighsync.explore import state as S  # noqa: E402
from sleighsync.explore.app import Explorer, readout_html  # noqa: E402
from sleighsync.explore.plots import Fig5Plot, TimePlots  # noqa: E402
from sleighsync.swarm.collective import of_row  # noqa: E402


def _inputs(**fields) -> S.Inputs:
    i = S.Inputs()
    for name, text in fields.items():
        i = S.with_field(i, name, text)
    return i


def test_round_off_shows_the_platform_at_rest():
    """At Δφ = 0 the platform comes to rest (1e-15 m over the window): its panel autoscaled
    to that round-off and looked like motion. Now it is drawn on a fixed ± 1e-9 m range with
    the label "at rest", and the readout says so; at Δφ = π (millimetres) it autoscales."""
    plots = TimePlots()
    rest = S.compute_run(_inputs(dphi="0", t_end="1000"))
    assert rest.row["platform_amplitude"] < S.PLATFORM_REST  # the physics: at rest
    plots.show(rest)
    r = plots.platform.y_range
    assert (r.start, r.end) == (-1e3 * S.PLATFORM_REST, 1e3 * S.PLATFORM_REST)  # [mm]
    assert plots.at_rest.visible and "at rest" in plots.at_rest.text
    assert "<b>at rest</b>" in readout_html(rest)

    moving = S.compute_run(_inputs(dphi="pi", t_end="1000"))
    plots.show(moving)
    XY = np.concatenate([plots.xy_src.data["X"], plots.xy_src.data["Y"]])
    assert moving.row["platform_amplitude"] > 1e-3 and max(abs(XY)) > 1  # m, mm: it moves
    assert 1.2 * min(XY) < r.start < min(XY) and max(XY) < r.end < 1.2 * max(XY)
    assert not plots.at_rest.visible and "at rest" not in readout_html(moving)


def test_the_platform_legend_is_outside_the_data():
    """The X/Y legend covered the platform's curves: it sits beside the plot now."""
    fig = TimePlots().platform
    assert all(type(m).__name__ != "Legend" for m in fig.center)
    (legend,) = [m for m in fig.right if type(m).__name__ == "Legend"]
    assert [item.label.value for item in legend.items] == ["X", "Y"]


def test_detuned_runs_are_aperiodic_not_unsettled():
    """With detuning every Fig. 5 point was a red "not settled" cross and the readout said
    "ū within n/a m/s": the certificate does not apply to aperiodic forcing. The page has a
    detuning control; the points are grey triangles counted as aperiodic, the readout says
    "aperiodic"."""
    detuned = _inputs(dOmega="0, 0.01", t_end="200")
    assert detuned.system().detuned and "--param dOmega=0.0,0.01" in S.cli_command(detuned)
    view = S.compute_run(detuned)
    text = readout_html(view)
    assert "<b>aperiodic</b>" in text and "n/a m/s" not in text and "not converged" not in text

    fig5 = S.compute_fig5(detuned, 4, 1)
    assert fig5.ok.all() and fig5.aperiodic.all() and not fig5.converged.any()
    plot = Fig5Plot()
    plot.show(fig5)
    assert set(plot.src.data["marker"]) == {"triangle"}

    app = Explorer(_inputs(dOmega="0.01", t_end="100"))  # the control, through the page
    try:
        assert app.wait(120) and "dOmega" in app.fields
        status = app.fig5_status.object
        assert 'data-aperiodic="144"' in status and "not settled" not in status
        app.fields["dOmega"].value = "0"  # periodic again: the certificate applies
        assert app.wait(120)
        status = app.fig5_status.object
        assert 'data-aperiodic="0"' in status and "not settled (red crosses)" in status
        assert "aperiodic" not in readout_html(app.view)
    finally:
        app.close()


def test_the_orbit_line_names_the_quantity_of_each_word():
    """At Δφ = 0 the Floquet line said "sync state in-phase" beside the readout's "opposed"
    headings. Now it says what each word describes: the limit cycles (u, ω) are in-phase and
    the headings 1, 2 opposed, the readout's word for them."""
    app = Explorer(_inputs(dphi="0", t_end="300"))
    try:
        assert app.wait(120)
        assert app.view.relation == "opposed"
        app._on_orbit(None)
        assert app.wait(120) and app.orbit_view.converged
        line = app.orbit_readout.object
        assert "limit cycles (u, ω) in-phase; headings 1, 2 opposed" in line, line
        assert "sync state" not in line
    finally:
        app.close()


def test_more_than_two_sleighs_show_the_collective_measures():
    """Issue #26: for N > 2 the readout said "other" about sleighs 1 and 2. It shows the
    collective state: the clusters, R1, R2 and the formation's speed and efficiency, the
    numbers of :func:`sleighsync.swarm.collective.of_row`."""
    view = S.compute_run(_inputs(n_sleighs="3", dphi="pi", t_end="300"))
    c = of_row(view.row, 3)
    text = readout_html(view)
    assert "headings 1, 2" not in text and ">other<" not in text
    assert f"R1 = {c.R1:.3f}, R2 = {c.R2:.3f}" in text
    assert f"{c.n_clusters} clusters of {' + '.join(map(str, c.cluster_sizes))} sleighs" in text
    assert f"speed {c.formation_speed:.4g} m/s, efficiency {c.formation_efficiency:.3f}" in text
    assert view.relation == ("clusters" if c.n_clusters > 2 else view.relation)
    # hand-built: three sleighs locked in one heading move as one formation
    row = {**view.row, **{f"thetabar_{i}": 1.0 for i in (1, 2, 3)},
           **{f"omegabar_{i}": 0.0 for i in (1, 2, 3)}}
    assert S.relation_of(row, 3) == "aligned"
    row["omegabar_3"] = 0.1
    assert S.relation_of(row, 3) == "drifting"
    assert math.isclose(S.collective_of(row, 3).R1, 1.0)
