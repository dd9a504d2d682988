"""The explorer's Bokeh plots: u(t), θ(t), the platform's X, Y, the limit cycles, Fig. 5.

Thin: each class makes its figures once, with one renderer per possible sleigh, and
``show(...)`` only replaces the data of their sources.
"""

from __future__ import annotations

import math

import numpy as np
from bokeh.models import ColumnDataSource, Label, Legend, Range1d, Span, TapTool
from bokeh.plotting import figure

from ..style import sleigh_color
from .state import MAX_SLEIGHS, PLATFORM_REST, Fig5View, RunView

UNSETTLED_COLOR = "#d62728"  # as in the paper figures' Fig. 5
APERIODIC_COLOR = "#7f7f7f"
PI_TICKS = {0: "0", math.pi / 2: "π/2", math.pi: "π", 3 * math.pi / 2: "3π/2",
            2 * math.pi: "2π"}


def _figure(title: str, x: str, y: str, width: int, height: int, **kw):
    fig = figure(width=width, height=height, title=title, x_axis_label=x, y_axis_label=y,
                 tools="pan,box_zoom,wheel_zoom,reset,save", toolbar_location="right", **kw)
    fig.title.text_font_size = "12px"
    return fig


def _lines(fig, n: int, name: str, width: float = 1.4) -> list[ColumnDataSource]:
    """``n`` lines in the sleighs' colours, their sources named ``name-1``, ... (no legend:
    the readout names the colours)."""
    sources = []
    for i in range(n):
        src = ColumnDataSource({"x": [], "y": []}, name=f"{name}-{i + 1}")
        fig.line("x", "y", source=src, color=sleigh_color(i + 1), line_width=width)
        sources.append(src)
    return sources




class TimePlots:
    """u(t) and θ(t) per sleigh and the platform's X(t), Y(t), over the averaging window or
    the whole run (the window shaded)."""

    def __init__(self, width: int = 430, height: int = 230) -> None:
        self.u = _figure("forward speed u(t)", "t [s]", "u [m/s]", width, height,
                         name="ss-u-plot")
        self.theta = _figure("heading θ(t)", "t [s]", "θ [rad]", width, height,
                             x_range=self.u.x_range, name="ss-theta-plot")
        # the platform's range is set from its data (show): round-off must not autoscale
        self.platform = _figure("platform X(t), Y(t)", "t [s]", "[mm]", width, height,
                                x_range=self.u.x_range, y_range=Range1d(-1.0, 1.0))
        self.u_src = _lines(self.u, MAX_SLEIGHS, "ss-u")
        self.theta_src = _lines(self.theta, MAX_SLEIGHS, "ss-theta")
        self.xy_src = ColumnDataSource({"t": [], "X": [], "Y": []}, name="ss-platform")
        x = self.platform.line("t", "X", source=self.xy_src, color="#555555")
        y = self.platform.line("t", "Y", source=self.xy_src, color="#bbbbbb")
        self.platform.add_layout(Legend(items=[("X", [x]), ("Y", [y])], location="top",
                                        margin=0, padding=4), "right")  # outside the data
        self.at_rest = Label(x=8, y=8, x_units="screen", y_units="screen",
                             text=f"platform at rest (|X|, |Y| < {PLATFORM_REST:g} m)",
                             text_font_size="12px", background_fill_color="white",
                             visible=False, name="ss-platform-rest")
        self.platform.add_layout(self.at_rest)
        # the averaging window, shaded when the whole run is shown (a glyph: its data updates)
        self.window = ColumnDataSource({"x0": [], "x1": []})
        for fig in (self.u, self.theta, self.platform):
            fig.vstrip("x0", "x1", source=self.window, fill_color="#ffd54f", fill_alpha=0.25,
                       line_alpha=0.0, level="underlay")

    def show_platform_range(self, X: np.ndarray, Y: np.ndarray) -> None:
        """The platform panel's y range for ``X``, ``Y`` [mm]: the data's, padded; below
        :data:`.state.PLATFORM_REST` a fixed range of ± that bound and the label "at rest"
        (the displacement is round-off, which autoscaling would blow up into motion)."""
        floor = 1e3 * PLATFORM_REST
        both = np.concatenate([X, Y])
        amp = float(np.max(np.abs(both))) if both.size else 0.0
        at_rest = not amp >= floor  # NaN (nothing to show) too
        if at_rest:
            lo, hi = -floor, floor
        else:
            lo, hi = float(np.min(both)), float(np.max(both))
            pad = max(0.05 * (hi - lo), 0.05 * amp)
            lo, hi = lo - pad, hi + pad
        self.platform.y_range.update(start=lo, end=hi, reset_start=lo, reset_end=hi)
        self.at_rest.visible = at_rest

    @property
    def figures(self) -> list:
        """The three figures: u(t), θ(t) and the platform's X(t), Y(t)."""
        return [self.u, self.theta, self.platform]

    def show(self, view: RunView, span: str = "window") -> None:
        """Show the run ``view``: the samples of its averaging window (``span="window"``), or of the
        whole run with the window shaded (any other ``span``). The platform's X, Y are shown in
        mm; the lines of sleighs the run does not have are emptied."""
        keep = view.in_window() if span == "window" else np.ones(len(view.t), dtype=bool)
        t = view.t[keep]
        n = view.system.n
        for figsrc, arr in ((self.u_src, view.u), (self.theta_src, view.theta)):
            for i, src in enumerate(figsrc):  # sleighs the run does not have: no data
                src.data = {"x": t, "y": arr[keep, i]} if i < n else {"x": [], "y": []}
        X, Y = 1e3 * view.X[keep], 1e3 * view.Y[keep]
        self.xy_src.data = {"t": t, "X": X, "Y": Y}
        self.show_platform_range(X, Y)
        w0, w1 = view.window
        self.window.data = {"x0": [w0], "x1": [w1]} if span != "window" else {"x0": [],
                                                                               "x1": []}


class CyclePlot:
    """The (u, ω) limit cycle of each sleigh over the averaging window, a marker moving on it
    with the scene."""

    def __init__(self, width: int = 430, height: int = 300) -> None:
        self.fig = _figure("limit cycles (u, ω) over the averaging window", "u [m/s]",
                           "ω [rad/s]", width, height, name="ss-cycle-plot")
        # earlier sleighs wider: identical cycles (Δφ = 0) still show every sleigh; the
        # readout names the colours
        self.src = []
        for i in range(MAX_SLEIGHS):
            src = ColumnDataSource({"x": [], "y": []}, name=f"ss-cycle-{i + 1}")
            self.fig.line("x", "y", source=src, color=sleigh_color(i + 1),
                          line_width=3.0 - 0.4 * i, alpha=0.8)
            self.src.append(src)
        self.marks = ColumnDataSource({"u": [], "omega": [], "color": []})
        self.fig.scatter("u", "omega", source=self.marks, size=10, fill_color="color",
                         line_color="black")

    def show(self, view: RunView) -> None:
        """Show each sleigh's (u, ω) curve over the averaging window of the run ``view``."""
        w = view.in_window()
        n = view.system.n
        for i, src in enumerate(self.src):
            src.data = ({"x": view.u[w, i], "y": view.omega[w, i]} if i < n
                        else {"x": [], "y": []})

    def markers(self, u: np.ndarray, omega: np.ndarray) -> None:
        """Place one marker per sleigh at ``(u[i], omega[i])`` [m/s, rad/s], in the sleigh's colour
        (the scene's current frame)."""
        self.marks.data = {"u": list(u), "omega": list(omega),
                           "color": [sleigh_color(i + 1) for i in range(len(u))]}


class Fig5Plot:
    """Fig. 5 for the current parameters: wrap(θ̄1 − θ̄2) and ū1 − ū2 against Δφ, settled
    points black, unsettled ones (certificate not converged) red crosses, aperiodic ones
    (detuned: no certificate applies) grey triangles; a line at the current Δφ. Tapping a
    point selects it (the app then sets Δφ)."""

    def __init__(self, width: int = 430, height: int = 260) -> None:
        self.theta = _figure("Fig. 5 (a): wrap(θ̄₁ − θ̄₂)", "Δφ [rad]", "[rad]", width, height)
        self.u = _figure("Fig. 5 (b): ū₁ − ū₂", "Δφ [rad]", "[m/s]", width, height,
                         x_range=self.theta.x_range)
        self.src = ColumnDataSource({"dphi": [], "dtheta": [], "du": [], "color": [],
                                     "marker": []}, name="ss-fig5-points")
        self.current = []
        for fig, y in ((self.theta, "dtheta"), (self.u, "du")):
            r = fig.scatter("dphi", y, source=self.src, color="color", marker="marker",
                            size=6, alpha=0.8, nonselection_alpha=0.5,
                            selection_color="#ff9800")
            fig.add_tools(TapTool(renderers=[r]))
            fig.xaxis.ticker = list(PI_TICKS)
            fig.xaxis.major_label_overrides = {float(k): v for k, v in PI_TICKS.items()}
            span = Span(location=math.pi, dimension="height", line_color="#ff9800",
                        line_width=2, line_alpha=0.8)
            fig.add_layout(span)
            self.current.append(span)
        self.theta.x_range.update(start=-0.1, end=2 * math.pi + 0.1)

    @property
    def figures(self) -> list:
        """The two panels: wrap(θ̄1 − θ̄2) and ū1 − ū2 against Δφ."""
        return [self.theta, self.u]

    def show(self, view: Fig5View) -> None:
        """Show the runs of ``view`` that ended ``ok``: black circles where the certificate says
        settled, red crosses where not, grey triangles where it does not apply (aperiodic);
        clears the selection."""
        ok = view.ok
        settled, aperiodic = view.converged[ok], view.aperiodic[ok]
        self.src.selected.indices = []
        self.src.data = {"dphi": view.dphi[ok], "dtheta": view.dtheta[ok], "du": view.du[ok],
                         "color": np.select([aperiodic, settled],
                                            [APERIODIC_COLOR, "#222222"], UNSETTLED_COLOR),
                         "marker": np.select([aperiodic, settled], ["triangle", "circle"],
                                             "x")}

    def mark(self, dphi: float) -> None:
        """Move the line of the current Δφ to ``dphi`` [rad] (wrapped to [0, 2π)) on both panels."""
        for span in self.current:
            span.location = float(np.remainder(dphi, 2 * math.pi))
