"""The explorer's Bokeh plots: u(t), θ(t), the platform's X, Y, the limit cycles, Fig. 5.

Thin: each class makes its figures once, with one renderer per possible sleigh, and
``show(...)`` only replaces the data of their sources.
"""

from __future__ import annotations

import math

import numpy as np
from bokeh.models import ColumnDataSource, Span, TapTool
from bokeh.plotting import figure

from ..style import sleigh_color
from .state import MAX_SLEIGHS, Fig5View, RunView

UNSETTLED_COLOR = "#d62728"  # as in the paper figures' Fig. 5
PI_TICKS = {0: "0", math.pi / 2: "π/2", math.pi: "π", 3 * math.pi / 2: "3π/2",
            2 * math.pi: "2π"}


def _figure(title: str, x: str, y: str, width: int, height: int, **kw):
    fig = figure(width=width, height=height, title=title, x_axis_label=x, y_axis_label=y,
                 tools="pan,box_zoom,wheel_zoom,reset,save", toolbar_location="right", **kw)
    fig.title.text_font_size = "12px"
    return fig


def _lines(fig, n: int, width: float = 1.4) -> list[ColumnDataSource]:
    """``n`` lines in the sleighs' colours (no legend: the cycle plot has the one legend)."""
    sources = []
    for i in range(n):
        src = ColumnDataSource({"x": [], "y": []})
        fig.line("x", "y", source=src, color=sleigh_color(i + 1), line_width=width)
        sources.append(src)
    return sources




class TimePlots:
    """u(t) and θ(t) per sleigh and the platform's X(t), Y(t), over the averaging window or
    the whole run (the window shaded)."""

    def __init__(self, width: int = 430, height: int = 230) -> None:
        self.u = _figure("forward speed u(t)", "t [s]", "u [m/s]", width, height)
        self.theta = _figure("heading θ(t)", "t [s]", "θ [rad]", width, height,
                             x_range=self.u.x_range)
        self.platform = _figure("platform X(t), Y(t)", "t [s]", "[mm]", width, height,
                                x_range=self.u.x_range)
        self.u_src = _lines(self.u, MAX_SLEIGHS)
        self.theta_src = _lines(self.theta, MAX_SLEIGHS)
        self.xy_src = ColumnDataSource({"t": [], "X": [], "Y": []})
        self.platform.line("t", "X", source=self.xy_src, color="#555555", legend_label="X")
        self.platform.line("t", "Y", source=self.xy_src, color="#bbbbbb", legend_label="Y")
        self.platform.legend.location = "top_left"
        # the averaging window, shaded when the whole run is shown (a glyph: its data updates)
        self.window = ColumnDataSource({"x0": [], "x1": []})
        for fig in (self.u, self.theta, self.platform):
            fig.vstrip("x0", "x1", source=self.window, fill_color="#ffd54f", fill_alpha=0.25,
                       line_alpha=0.0, level="underlay")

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
        self.xy_src.data = {"t": t, "X": 1e3 * view.X[keep], "Y": 1e3 * view.Y[keep]}
        w0, w1 = view.window
        self.window.data = {"x0": [w0], "x1": [w1]} if span != "window" else {"x0": [],
                                                                               "x1": []}


class CyclePlot:
    """The (u, ω) limit cycle of each sleigh over the averaging window, a marker moving on it
    with the scene."""

    def __init__(self, width: int = 430, height: int = 300) -> None:
        self.fig = _figure("limit cycles (u, ω) over the averaging window", "u [m/s]",
                           "ω [rad/s]", width, height)
        # earlier sleighs wider: identical cycles (Δφ = 0) still show every sleigh; the
        # readout names the colours
        self.src = []
        for i in range(MAX_SLEIGHS):
            src = ColumnDataSource({"x": [], "y": []})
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
    points black, unsettled ones (certificate not converged) red crosses; a line at the
    current Δφ. Tapping a point selects it (the app then sets Δφ)."""

    def __init__(self, width: int = 430, height: int = 260) -> None:
        self.theta = _figure("Fig. 5 (a): wrap(θ̄₁ − θ̄₂)", "Δφ [rad]", "[rad]", width, height)
        self.u = _figure("Fig. 5 (b): ū₁ − ū₂", "Δφ [rad]", "[m/s]", width, height,
                         x_range=self.theta.x_range)
        self.src = ColumnDataSource({"dphi": [], "dtheta": [], "du": [], "color": [],
                                     "marker": []})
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
        settled, red crosses where not; clears the selection."""
        ok = view.ok
        settled = view.converged[ok]
        self.src.selected.indices = []
        self.src.data = {"dphi": view.dphi[ok], "dtheta": view.dtheta[ok], "du": view.du[ok],
                         "color": np.where(settled, "#222222", UNSETTLED_COLOR),
                         "marker": np.where(settled, "circle", "x")}

    def mark(self, dphi: float) -> None:
        """Move the line of the current Δφ to ``dphi`` [rad] (wrapped to [0, 2π)) on both panels."""
        for span in self.current:
            span.location = float(np.remainder(dphi, 2 * math.pi))
