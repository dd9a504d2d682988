"""Frames of an animation: the scene of the sleighs on the platform and their limit cycles.

A frame shows the scene (left) and the limit cycles (right):

* the platform, a square centred at ``(X, Y)``, held by four springs (zigzags from four walls);
  its size is chosen to hold every sleigh over the rendered window (the model's platform has no
  edges), with a grid on it so that its motion shows when the view follows the sleighs;
* each sleigh in its colour (:mod:`sleighsync.style`): the outline, the centre of mass ``C`` at
  ``(x, y)`` (a disc), the knife edge at ``P = C - b e1`` (a short blade along ``e1`` with a
  square at ``P``), a heading arrow from ``C`` along ``e1 = (cos theta, sin theta)`` and a
  fading trail of ``C``;
* the ``(u, omega)`` limit cycle of each sleigh over the window with a marker moving on it;
* the time, ``dphi`` and the model in the title.

Frames are drawn with matplotlib's Agg backend once and then updated: every moving artist is
``animated`` and drawn over a saved background (blitting), so no figure is re-created per frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction

import numpy as np
import xarray as xr

# the Agg canvas directly, never pyplot: no global backend switch, no figure registry
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.patches import Polygon, Rectangle
from PIL import Image

from ..defaults import DEFAULT_SIZE
from ..params import System
from ..style import PLATFORM_COLOR, SPRING_COLOR, WALL_COLOR, sleigh_color
from .geometry import ARROW_LENGTH, DEFAULT_TRAIL, SceneGeometry

__all__ = ["ARROW_LENGTH", "DEFAULT_SIZE", "DEFAULT_TRAIL", "FrameRenderer", "check_size",
           "dphi_label"]



def check_size(size: Sequence[int], fmt: str | None = None) -> tuple[int, int]:
    """Validate a frame size ``(width, height)`` in pixels."""
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"`size` must be (width, height) in pixels, got {size!r}") from None
    if w < 320 or h < 200 or w > 7680 or h > 4320:
        raise ValueError(f"`size` must be between 320x200 and 7680x4320 pixels, got {w}x{h}")
    if fmt == "mp4" and (w % 2 or h % 2):
        raise ValueError(f"`size` must be even for .mp4 (H.264 4:2:0), got {w}x{h}")
    return w, h



def dphi_label(dphi: float) -> str:
    """``dphi`` as a multiple of pi when it is a simple fraction of it (0, pi, pi/2, 3pi/4)."""
    f = Fraction(dphi / math.pi).limit_denominator(12)
    if abs(float(f) * math.pi - dphi) < 1e-9:
        if f == 0:
            return "0"
        num = {1: "", -1: "-"}.get(f.numerator, str(f.numerator))
        return f"{num}π" + (f"/{f.denominator}" if f.denominator != 1 else "")
    return f"{dphi:.4g} rad"


class FrameRenderer(SceneGeometry):
    """Draws the frames of one clip as RGB arrays, reusing one figure.

    Parameters
    ----------
    system : System
        The simulated :class:`~sleighsync.params.System` (sizes ``b`` and the title).
    trajectory : xarray.Dataset
        The trajectory (:class:`~sleighsync.animate.geometry.SceneGeometry`, which places the
        scene, says what it must hold).
    times : numpy.ndarray
        Simulation times of the frames.
    trail : float, default 5
        Length of each centre of mass's fading trail [s]; 0: none.
    fixed_view : bool, default False
        Show the whole platform, fixed, instead of a view that follows the sleighs.
    view_size : float or None, default None
        Half-width [m] of the following view; ``None``: fit every sleigh over the window.
    platform_gain : float, default 1
        Draw the platform's displacement this many times larger.
    size : tuple of int, default (960, 540)
        Frame size ``(width, height)`` in pixels.
    """

    def __init__(self, system: System, trajectory: xr.Dataset, times: np.ndarray, *,
                 trail: float = DEFAULT_TRAIL, fixed_view: bool = False,
                 view_size: float | None = None, platform_gain: float = 1.0,
                 size: Sequence[int] = DEFAULT_SIZE) -> None:
        super().__init__(system, trajectory, times, trail=trail, fixed_view=fixed_view,
                         view_size=view_size, platform_gain=platform_gain)
        self.width, self.height = check_size(size)
        self._build_figure()

    # -------------------------------------------------------------------- figure
    def _build_figure(self) -> None:
        """The figure, its two axes and every artist; the moving ones are ``animated``."""
        self._animated: list = []
        self._make_axes()
        self._draw_platform()
        self._draw_sleighs()
        self._draw_readouts()
        self._draw_cycles()
        self._draw_titles()
        self._background = None

    def _anim(self, artist, z: float):
        """Mark ``artist`` as moving (drawn per frame over the saved background) at depth z."""
        artist.set_animated(True)
        artist.set_zorder(z)
        self._animated.append(artist)
        return artist

    def _make_axes(self) -> None:
        """The Agg figure (no pyplot), the square scene on the left, the cycle panel right."""
        W, H = self.width, self.height
        dpi = 100.0
        fs = 10.0 * min(H / 540.0, W / 960.0) ** 0.8 + 0.0
        self._fs = fs
        fig = Figure(figsize=(W / dpi, H / dpi), dpi=dpi, facecolor="white")
        canvas = FigureCanvasAgg(fig)
        self.fig, self.canvas = fig, canvas
        top = max(0.12 * H, 3.6 * fs * 1.4)
        side = min(H - top - 0.03 * H, 0.56 * W)
        left = 0.012 * W
        bottom = (H - top - side) / 2
        ax = fig.add_axes((left / W, bottom / H, side / W, side / H))
        cl = left + side + 6.5 * fs * 1.2
        cw = W - cl - 0.025 * W
        ch = 0.72 * side
        cb = bottom + 0.16 * side
        cax = fig.add_axes((cl / W, cb / H, cw / W, ch / H))
        self.scene_ax, self.cycle_ax = ax, cax
        self._box = {"top": top, "bottom": bottom, "cycle_left": cl, "cycle_width": cw}
        ax.set_aspect("equal", adjustable="box")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_facecolor("#f7f7f7")
        for s in ax.spines.values():
            s.set_color("#999999")
        self._set_view(0)

    def _draw_platform(self) -> None:
        """The platform square with its grid, the four springs and the walls."""
        ax, anim = self.scene_ax, self._anim
        L = self.platform_half
        self._platform = anim(ax.add_patch(Rectangle((-L, -L), 2 * L, 2 * L,
                                                     facecolor=PLATFORM_COLOR,
                                                     edgecolor="#8a8474", lw=1.5)), 1)
        # grid on the platform (one polyline with NaN breaks), shifted with it per frame
        self._grid_xy = self.grid_lines()
        (self._grid,) = ax.plot(*self._grid_xy, color="#cfc8b6", lw=0.8)
        anim(self._grid, 1.1)
        # the four springs are one polyline with NaN breaks: one artist to draw per frame
        (self._springs,) = ax.plot([], [], color=SPRING_COLOR, lw=1.3, solid_joinstyle="miter")
        anim(self._springs, 1.2)
        wx, wy = self.walls()
        (walls,) = ax.plot(wx, wy, color=WALL_COLOR, lw=1.2, solid_capstyle="butt")
        anim(walls, 1.3)

    def _draw_sleighs(self) -> None:
        """Per sleigh in its colour: trail, outline, blade with P, shaft with C, arrow head."""
        ax, anim, fs = self.scene_ax, self._anim, self._fs
        self._trails, self._outlines, self._blades, self._shafts, self._heads = [], [], [], [], []
        for i in range(self.n):
            col = sleigh_color(i + 1)
            rgb = to_rgb(col)
            lc = LineCollection([], linewidths=1.6, capstyle="round")
            self._trails.append(anim(ax.add_collection(lc, autolim=False), 2))
            self._outlines.append(anim(ax.add_patch(Polygon(
                np.zeros((3, 2)), closed=True, facecolor=(*rgb, 0.10), edgecolor=col,
                lw=1.6 * fs / 10, joinstyle="round")), 3))
            # blade with the square at P (its middle point), shaft with the disc at C (its
            # first point): a line and its markers are one artist
            self._blades.append(anim(ax.plot([], [], color=col, lw=3.2 * fs / 10,
                                             solid_capstyle="butt", marker="s",
                                             markevery=[1], ms=6.0 * fs / 10, mfc=col, mec=col,
                                             mew=0.5)[0], 5))
            self._shafts.append(anim(ax.plot([], [], color=col, lw=1.8 * fs / 10,
                                             solid_capstyle="butt", marker="o", markevery=[0],
                                             ms=8.0 * fs / 10, mfc=col, mec="white",
                                             mew=1.0)[0], 5.1))
            self._heads.append(anim(ax.add_patch(Polygon(
                np.zeros((3, 2)), closed=True, facecolor=col, edgecolor=col, lw=0.5)), 4))
        self._trail_rgb = [np.array(to_rgb(sleigh_color(i + 1))) for i in range(self.n)]

    def _draw_readouts(self) -> None:
        """The scale bar (the scene has no ticks) and the platform read-out, drawn last."""
        ax, anim, fs = self.scene_ax, self._anim, self._fs
        W, H, box = self.width, self.height, self._box
        bar = self.scale_bar / (2 * self.view_half)
        (sb,) = ax.plot([0.05, 0.05 + bar], [0.05, 0.05], color="black", lw=2.5,
                        transform=ax.transAxes, solid_capstyle="butt")
        anim(sb, 10)
        anim(ax.text(0.05 + bar / 2, 0.065, f"{self.scale_bar:g} m", transform=ax.transAxes,
                     ha="center", va="bottom", fontsize=0.9 * fs), 10)
        # the platform read-out sits outside the scene: only its number is drawn per frame
        ry = 0.35 * box["bottom"] / H + 0.012
        rx = (box["cycle_left"] + 0.55 * box["cycle_width"]) / W
        self.fig.text(rx, ry, "platform |(X, Y)| = ", ha="right", va="bottom",
                      fontsize=0.85 * fs, color="#444444")
        self._readout = anim(self.fig.text(rx, ry, "", ha="left", va="bottom",
                                           fontsize=0.85 * fs, color="#444444"), 10)

    def _draw_cycles(self) -> None:
        """The limit cycles over the window (static curves) with a moving marker per sleigh."""
        cax, anim, fs = self.cycle_ax, self._anim, self._fs
        tr, fr = self._track, self._frame
        # the curve: samples inside the window between its first and last frame values
        w = (tr.t > self.times[0]) & (tr.t < self.times[-1])
        cu = np.concatenate([fr["u"][:1], tr.u[w], fr["u"][-1:]])
        cw = np.concatenate([fr["omega"][:1], tr.omega[w], fr["omega"][-1:]])
        self._cycle_marks = []
        for i in range(self.n):
            col = sleigh_color(i + 1)
            # earlier sleighs wider and larger: identical cycles and in-phase markers (dphi = 0)
            # still show every sleigh
            shrink = 1.0 - 0.45 * i / max(self.n - 1, 1)
            cax.plot(cu[:, i], cw[:, i], color=col, lw=2.6 * shrink, alpha=0.8,
                     label=f"sleigh {i + 1}", solid_capstyle="round")
            self._cycle_marks.append(anim(cax.plot([], [], ls="none", marker="o",
                                                   ms=10 * shrink * fs / 10, mfc=col,
                                                   mec="black", mew=0.8)[0], 5 + 0.01 * i))
        cax.set_xlabel("u [m/s]", fontsize=fs)
        cax.set_ylabel("ω [rad/s]", fontsize=fs)
        cax.set_title("limit cycles (u, ω) over the window", fontsize=fs)
        cax.tick_params(labelsize=0.85 * fs)
        cax.grid(True, color="#e5e5e5", lw=0.6)
        if self.n <= 6:
            cax.legend(fontsize=0.8 * fs, loc="upper right", frameon=False,
                       ncol=1 if self.n <= 3 else 2)
        self._set_cycle_limits(cu, cw)

    def _draw_titles(self) -> None:
        """The subtitle (system, view) and the title: time (per frame), dphi and model."""
        fig, fs, H, top = self.fig, self._fs, self.height, self._box["top"]
        s = self.system
        view = "fixed view" if self.fixed_view else "view follows the sleighs"
        gain = "" if self.gain == 1 else f"   ·   platform displacement drawn ×{self.gain:g}"
        fig.text(0.5, 1 - 0.55 * top / H - 0.3 * fs / H, f"{s.n} sleigh{'s' * (s.n > 1)}"
                 f"   ·   Ω = {s.Omega:.4g} rad/s   ·   {view}{gain}",
                 ha="center", va="top", fontsize=0.85 * fs, color="#444444")
        # title: the time (drawn per frame) left of the centre, dphi and model (static) right
        dphi = dphi_label(s.dphi) if s.n > 1 else "—"
        ty = 1 - 0.12 * top / H
        fig.text(0.42, ty, f"      Δφ = {dphi}      model: {s.model}", ha="left", va="top",
                 fontsize=1.25 * fs, weight="bold")
        self._title = self._anim(fig.text(0.42, ty, "", ha="right", va="top",
                                          fontsize=1.25 * fs, weight="bold"), 20)

    def _set_cycle_limits(self, u: np.ndarray, om: np.ndarray) -> None:
        for setter, a in ((self.cycle_ax.set_xlim, u), (self.cycle_ax.set_ylim, om)):
            lo, hi = float(np.nanmin(a)), float(np.nanmax(a))
            pad = 0.08 * (hi - lo) if hi > lo else max(0.05 * abs(hi), 0.05)
            setter(lo - pad, hi + pad)

    def _set_view(self, k: int) -> None:
        c = self.view_centre(k)
        h = self.view_half
        self.scene_ax.set_xlim(c[0] - h, c[0] + h)
        self.scene_ax.set_ylim(c[1] - h, c[1] + h)

    # -------------------------------------------------------------------- drawing
    def _update(self, k: int) -> None:
        sh = self.shapes(k)
        self._set_view(k)
        gx, gy = sh.platform_centre
        L = self.platform_half
        self._platform.set_xy((gx - L, gy - L))
        self._grid.set_data(self._grid_xy[0] + gx, self._grid_xy[1] + gy)
        self._springs.set_data(*sh.springs)
        for i, sl in enumerate(sh.sleighs):
            self._outlines[i].set_xy(sl.outline)
            self._blades[i].set_data(sl.blade[:, 0], sl.blade[:, 1])
            self._shafts[i].set_data(sl.shaft[:, 0], sl.shaft[:, 1])
            self._heads[i].set_xy(sl.head)
            if self.trail > 0:
                rgba = np.empty((len(sl.trail), 4))
                rgba[:, :3] = self._trail_rgb[i]
                rgba[:, 3] = sl.trail_alpha
                self._trails[i].set_segments(sl.trail)
                self._trails[i].set_color(rgba)
            self._cycle_marks[i].set_data([sh.u[i]], [sh.omega[i]])
        self._title.set_text(f"t = {sh.t:.2f} s")
        self._readout.set_text(f"{1e3 * sh.displacement:.3g} mm")

    def render_rgba(self, k: int) -> bytes:
        """Frame ``k`` as raw RGBA bytes, row by row from the top (a copy: a plain memcpy)."""
        if not 0 <= k < len(self.times):
            raise ValueError(f"frame index must be in [0, {len(self.times)}), got {k}")
        if self._background is None:
            self._animated.sort(key=lambda a: a.get_zorder())
            self.canvas.draw()  # static parts; animated artists are skipped
            self._background = self.canvas.copy_from_bbox(self.fig.bbox)
        self.canvas.restore_region(self._background)
        self._update(k)
        for a in self._animated:
            self.fig.draw_artist(a)
        return np.asarray(self.canvas.buffer_rgba()).tobytes()

    def render(self, k: int) -> np.ndarray:
        """Frame ``k`` as a ``(height, width, 3)`` uint8 array."""
        return np.asarray(_rgb_image(self.render_rgba(k), (self.width, self.height)))

    def data_to_pixel(self, x: float, y: float) -> tuple[float, float]:
        """Pixel (column, row) of scene point ``(x, y)`` in the last rendered frame."""
        dx, dy = self.scene_ax.transData.transform((x, y))
        return float(dx), float(self.height - dy)

    def __len__(self) -> int:
        return len(self.times)


def _rgb_image(rgba: bytes, size: tuple[int, int]) -> Image.Image:
    # Pillow drops the alpha channel in C; a strided numpy copy is four times slower
    return Image.frombuffer("RGBA", size, rgba, "raw", "RGBA", 0, 1).convert("RGB")

