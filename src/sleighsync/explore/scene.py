"""The explorer's animated scene: the clip's geometry (:class:`~sleighsync.animate.geometry.
SceneGeometry`) drawn with Bokeh glyphs, one frame at a time.

The same parts and colours as the clips: the platform with its grid on four springs between
hatched walls, and per sleigh (in its colour from :mod:`sleighsync.style`) the outline, the
centre of mass C (a disc), the knife edge at P (a blade with a square), the heading arrow and a
fading trail. :meth:`Scene.show` sets a run; :meth:`Scene.frame` moves everything to frame
``k`` by replacing the data of a few sources (one source per kind of part).
"""

from __future__ import annotations

import numpy as np
from bokeh.models import ColumnDataSource, Label, Range1d, ScaleBar
from bokeh.plotting import figure

from ..animate.frames import dphi_label
from ..animate.geometry import FrameShapes, SceneGeometry
from ..style import PLATFORM_COLOR, SPRING_COLOR, WALL_COLOR, sleigh_color
from .state import PLATFORM_REST

EMPTY_LINE = {"x": [], "y": []}


def _many(n: int) -> dict[str, list]:
    return {"xs": [[] for _ in range(n)], "ys": [[] for _ in range(n)],
            "color": [sleigh_color(i + 1) for i in range(n)]}


class Scene:
    """A square Bokeh figure with the scene; ``size`` in pixels."""

    def __init__(self, size: int = 440) -> None:
        self.x_range = Range1d(-3, 3)
        self.y_range = Range1d(-3, 3)
        fig = figure(width=size, height=size, x_range=self.x_range, y_range=self.y_range,
                     tools="save", toolbar_location=None, title="", match_aspect=True)
        # as in the clips, a scale bar instead of axes: the view follows the sleighs, and
        # axes would be laid out anew every frame
        fig.axis.visible = False
        fig.add_layout(ScaleBar(range=self.x_range, unit="m", location="top_right",
                                bar_length=0.25))
        fig.css_classes = ["ss-scene"]  # for tests and styling
        fig.background_fill_color = "#f7f7f7"
        fig.grid.visible = False
        fig.title.text_font_size = "12px"
        self.fig = fig
        self.platform = ColumnDataSource({"left": [], "right": [], "bottom": [], "top": []})
        fig.quad(source=self.platform, fill_color=PLATFORM_COLOR, line_color="#8a8474",
                 line_width=1.5)
        self.grid = ColumnDataSource(dict(EMPTY_LINE))
        fig.line(source=self.grid, color="#cfc8b6", line_width=0.8)
        self.springs = ColumnDataSource(dict(EMPTY_LINE))
        fig.line(source=self.springs, color=SPRING_COLOR, line_width=1.3)
        self.walls = ColumnDataSource(dict(EMPTY_LINE))
        fig.line(source=self.walls, color=WALL_COLOR, line_width=1.2)
        # one row per trail segment and one row per sleigh: flat columns, a few arrays per
        # frame on the wire instead of one small array per segment
        self.trails = ColumnDataSource({k: [] for k in ("x0", "y0", "x1", "y1", "color",
                                                        "alpha")})
        fig.segment("x0", "y0", "x1", "y1", source=self.trails, line_color="color",
                    line_alpha="alpha", line_width=1.6)
        self.outlines = ColumnDataSource(_many(0))
        fig.patches(source=self.outlines, fill_color="color", fill_alpha=0.10,
                    line_color="color", line_width=1.6)
        self.parts = ColumnDataSource({k: [] for k in (
            "b0x", "b0y", "b1x", "b1y", "px", "py", "cx", "cy", "sx", "sy", "color")})
        fig.segment("b0x", "b0y", "b1x", "b1y", source=self.parts, line_color="color",
                    line_width=3.2)  # the blade along e1
        fig.scatter("px", "py", source=self.parts, marker="square", size=6, color="color")
        fig.segment("cx", "cy", "sx", "sy", source=self.parts, line_color="color",
                    line_width=1.8)  # the arrow's shaft
        fig.scatter("cx", "cy", source=self.parts, marker="circle", size=8, fill_color="color",
                    line_color="white", line_width=1.0)
        self.heads = ColumnDataSource(_many(0))
        fig.patches(source=self.heads, fill_color="color", line_color="color", line_width=0.5)
        # the time in a label inside the plot: a new title each frame would lay the figure
        # out again each frame, the costliest part of a frame in the browser
        self.clock = Label(x=8, y=8, x_units="screen", y_units="screen", text="",
                           text_font_size="12px", background_fill_color="white",
                           background_fill_alpha=0.7)
        fig.add_layout(self.clock)
        self.geometry: SceneGeometry | None = None
        self._grid_xy: tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0))

    def show(self, geometry: SceneGeometry, model: str, gain: float) -> None:
        """Set a new run's scene (the static parts) and draw its first frame."""
        self.geometry = g = geometry
        self.walls.data = dict(zip(("x", "y"), g.walls(), strict=True))
        self._grid_xy = g.grid_lines()
        s = g.system
        dphi = dphi_label(s.dphi) if s.n > 1 else "—"
        scale = "" if gain == 1 else f", platform X, Y drawn ×{gain:g}"
        self.fig.title.text = f"Δφ = {dphi}, {s.n} sleigh{'s' * (s.n > 1)}{scale}"
        self.frame(0)

    def frame(self, k: int) -> FrameShapes | None:
        """Move everything to frame ``k`` (taken modulo the number of frames)."""
        g = self.geometry
        if g is None:
            return None
        k %= len(g.times)
        sh = g.shapes(k)
        cx, cy = sh.view_centre
        h = g.view_half
        self.x_range.update(start=cx - h, end=cx + h)
        self.y_range.update(start=cy - h, end=cy + h)
        gx, gy = sh.platform_centre
        L = g.platform_half
        self.platform.data = {"left": [gx - L], "right": [gx + L], "bottom": [gy - L],
                              "top": [gy + L]}
        self.grid.data = {"x": self._grid_xy[0] + gx, "y": self._grid_xy[1] + gy}
        self.springs.data = {"x": sh.springs[0], "y": sh.springs[1]}
        colors = [sleigh_color(i + 1) for i in range(len(sh.sleighs))]

        def polygons(name: str) -> dict[str, list]:
            arrs = [getattr(sl, name) for sl in sh.sleighs]
            return {"xs": [a[:, 0].tolist() for a in arrs],
                    "ys": [a[:, 1].tolist() for a in arrs], "color": colors}

        self.outlines.data = polygons("outline")
        self.heads.data = polygons("head")
        b0, p, b1 = (np.array([sl.blade[j] for sl in sh.sleighs]) for j in range(3))
        c, base = (np.array([sl.shaft[j] for sl in sh.sleighs]) for j in range(2))
        # short columns as plain lists: inline in the message, not one binary buffer each
        self.parts.data = {"b0x": b0[:, 0].tolist(), "b0y": b0[:, 1].tolist(),
                           "b1x": b1[:, 0].tolist(), "b1y": b1[:, 1].tolist(),
                           "px": p[:, 0].tolist(), "py": p[:, 1].tolist(),
                           "cx": c[:, 0].tolist(), "cy": c[:, 1].tolist(),
                           "sx": base[:, 0].tolist(), "sy": base[:, 1].tolist(),
                           "color": colors}
        segs = [sl.trail for sl in sh.sleighs]
        seg = np.concatenate(segs) if segs else np.zeros((0, 2, 2))
        alpha = np.concatenate([sl.trail_alpha for sl in sh.sleighs]) if segs else seg[:, 0, 0]
        self.trails.data = {"x0": seg[:, 0, 0].tolist(), "y0": seg[:, 0, 1].tolist(),
                            "x1": seg[:, 1, 0].tolist(), "y1": seg[:, 1, 1].tolist(),
                            "color": [colors[i] for i, t in enumerate(segs) for _ in t],
                            "alpha": alpha.tolist()}
        shift = (f"|(X, Y)| = {1e3 * sh.displacement:.3g} mm"
                 if sh.displacement >= PLATFORM_REST else "platform at rest")
        self.clock.text = f"t = {sh.t:7.2f} s   {shift}"
        return sh
