"""Animations of the sleighs on the spring-mounted platform: ``.mp4``, ``.gif`` or ``.html``.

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
Raw RGB frames go to an ffmpeg pipe (``.mp4``), to a streaming GIF writer built on Pillow
(``.gif``), or to a self-contained HTML player with the frames embedded (``.html``); encoding
runs in a worker thread (or in ffmpeg's process) while the next frame is drawn.

Front doors: :func:`render_clip` (simulate + render, for ``reproduce`` and scripts),
:func:`render_trajectory` (render an existing trajectory), :class:`FrameRenderer` (frames as
arrays).
"""

from __future__ import annotations

import abc
import base64
import io
import json
import math
import os
import queue
import shutil
import subprocess
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import xarray as xr

# the Agg canvas directly, never pyplot: no global backend switch, no figure registry
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.patches import Polygon, Rectangle
from PIL import GifImagePlugin, Image

from ..engine.ensemble import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL
from ..params import System
from ..style import PLATFORM_COLOR, SPRING_COLOR, WALL_COLOR, sleigh_color

FORMATS = {".mp4": "mp4", ".gif": "gif", ".html": "html"}
DEFAULT_FPS = 30.0
DEFAULT_SIZE = (960, 540)
DEFAULT_T_END = 100.0
DEFAULT_WINDOW = 20.0
DEFAULT_TRAIL = 5.0
MAX_GIF_FPS = 50.0
MAX_FRAMES = 200_000
ARROW_LENGTH = 1.55
"""Heading arrow from C to its tip, in units of the sleigh's size ``b`` (0.5 m when b = 0)."""

Progress = Callable[[int, int], None]


# ---------------------------------------------------------------------------------- checks
def output_format(path: str) -> str:
    """``"mp4"``, ``"gif"`` or ``"html"`` from the file name; ``ValueError`` otherwise."""
    ext = os.path.splitext(str(path))[1].lower()
    if ext not in FORMATS:
        raise ValueError(f"--out must end in {', '.join(FORMATS)}; got {str(path)!r}")
    return FORMATS[ext]


def find_ffmpeg() -> str:
    """Path of ffmpeg, or ``ValueError`` saying that ``.mp4`` needs it."""
    exe = shutil.which("ffmpeg")
    if exe is None:
        raise ValueError("writing .mp4 needs ffmpeg, which is not installed (on Debian: "
                         "apt-get install ffmpeg); .gif and .html work without it")
    return exe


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


def frame_times(t0: float, t1: float, fps: float, speed: float = 1.0) -> np.ndarray:
    """Simulation times of the frames: ``t0 + k speed / fps`` for ``k = 0 .. n-1``.

    ``n = round((t1 - t0) fps / speed)``, so the clip lasts ``(t1 - t0) / speed`` seconds.
    """
    for name, v in (("t0", t0), ("t1", t1), ("fps", fps), ("speed", speed)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"`{name}` must be a finite number, got {v!r}")
    if fps <= 0:
        raise ValueError(f"`fps` must be > 0, got {fps:g}")
    if speed <= 0:
        raise ValueError(f"`speed` must be > 0, got {speed:g}")
    if not t1 > t0:
        raise ValueError(f"the window [{t0:g}, {t1:g}] s is empty: it needs t1 > t0")
    n = round((t1 - t0) * fps / speed)
    if n < 1:
        raise ValueError(f"the window [{t0:g}, {t1:g}] s is shorter than one frame "
                         f"({speed / fps:g} s of simulation at --fps {fps:g} --speed {speed:g})")
    if n > MAX_FRAMES:
        raise ValueError(f"the clip would have {n} frames (more than {MAX_FRAMES}); shorten "
                         "--window, raise --speed or lower --fps")
    return t0 + np.arange(n) * (speed / fps)


def dphi_label(dphi: float) -> str:
    """``dphi`` as a multiple of pi when it is a simple fraction of it (0, pi, pi/2, 3pi/4)."""
    f = Fraction(dphi / math.pi).limit_denominator(12)
    if abs(float(f) * math.pi - dphi) < 1e-9:
        if f == 0:
            return "0"
        num = {1: "", -1: "-"}.get(f.numerator, str(f.numerator))
        return f"{num}π" + (f"/{f.denominator}" if f.denominator != 1 else "")
    return f"{dphi:.4g} rad"


def _nice(x: float) -> float:
    """The 1-2-5 number at or above ``x``."""
    if x <= 0:
        return 1.0
    e = math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10 ** e >= x * (1 - 1e-12):
            return m * 10 ** e
    return 10.0 ** (e + 1)


# ---------------------------------------------------------------------------------- frames
@dataclass(frozen=True)
class _Track:
    """The trajectory as drawn: samples (for trails, cycles, view) and values at frame times."""

    t: np.ndarray  # sample times
    px: np.ndarray  # (nsamp, n) drawn centre positions (platform motion scaled by the gain)
    py: np.ndarray
    gX: np.ndarray  # (nsamp,) drawn platform centre
    gY: np.ndarray
    u: np.ndarray
    omega: np.ndarray
    theta: np.ndarray
    R: np.ndarray  # (nsamp,) true platform displacement |(X, Y)|


def _interp(t_new: np.ndarray, t: np.ndarray, a: np.ndarray) -> np.ndarray:
    if a.ndim == 1:
        return np.interp(t_new, t, a)
    return np.stack([np.interp(t_new, t, a[:, j]) for j in range(a.shape[1])], axis=1)


class FrameRenderer:
    """Draws the frames of one clip as RGB arrays, reusing one figure.

    Parameters
    ----------
    system
        The simulated :class:`~sleighsync.params.System` (sizes ``b`` and the title).
    trajectory
        A trajectory Dataset as from :func:`sleighsync.simulate` (variables X, Y, x, y, theta,
        u, omega over ``time`` and ``sleigh``); it must cover the frame times and should be
        sampled at the frame interval or finer (trails and cycles use its samples).
    times
        Simulation times of the frames (see :func:`frame_times`).
    trail
        Length of the fading trail of each centre of mass [s of simulation]; 0: none.
    fixed_view
        Show the whole platform with its springs and walls, fixed; default: a view of constant
        size that follows the sleighs' centroid averaged over one forcing period (so the view
        glides while the sleighs wiggle) and fits every sleigh over the window.
    view_size
        Half-width [m] of the following view; default: fit every sleigh over the window.
    platform_gain
        Draw the platform displacement ``(X, Y)`` this many times larger (its true amplitude is
        millimetres for the paper's parameters) and carry the sleighs with it, so that their
        positions relative to the platform stay true. 1: true scale.
    size
        Frame size ``(width, height)`` in pixels.
    """

    def __init__(self, system: System, trajectory: xr.Dataset, times: np.ndarray, *,
                 trail: float = DEFAULT_TRAIL, fixed_view: bool = False,
                 view_size: float | None = None, platform_gain: float = 1.0,
                 size: Sequence[int] = DEFAULT_SIZE) -> None:
        if not isinstance(system, System):
            raise ValueError(  # noqa: TRY004 - the project's API raises ValueError for bad input
                f"`system` must be a System, got {type(system).__name__}")
        for name, v, low in (("trail", trail, 0.0), ("platform_gain", platform_gain, None)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or (v < 0 if low is not None else v <= 0):
                allowed = ">= 0" if low is not None else "> 0"
                raise ValueError(f"`{name}` must be a finite number {allowed}, got {v!r}")
        if view_size is not None and not (math.isfinite(view_size) and view_size > 0):
            raise ValueError(f"`view_size` must be a finite number > 0, got {view_size!r}")
        self.system = system
        self.width, self.height = check_size(size)
        self.times = np.asarray(times, dtype=float)
        if self.times.ndim != 1 or self.times.size < 1:
            raise ValueError("`times` must be a non-empty 1-d array of frame times")
        self.trail = float(trail)
        self.fixed_view = bool(fixed_view)
        self.gain = float(platform_gain)
        self._track = self._make_track(trajectory)
        tr = self._track
        if self.times[0] < tr.t[0] - 1e-9 or self.times[-1] > tr.t[-1] + 1e-9:
            raise ValueError(f"the frames span [{self.times[0]:g}, {self.times[-1]:g}] s but the "
                             f"trajectory covers [{tr.t[0]:g}, {tr.t[-1]:g}] s")
        n = system.n
        self.n = n
        b = np.array(system.sleigh_values("b"))
        # outline scale: b itself (P is part of the drawing), 0.5 m when the knife edge is at C
        self._ell = np.where(b > 0, b, 0.5)
        self._b = b
        self._frame = {k: _interp(self.times, tr.t, getattr(tr, k))
                       for k in ("px", "py", "gX", "gY", "u", "omega", "theta", "R")}
        self._layout(view_size)
        self._build_figure()

    # -------------------------------------------------------------------- geometry
    def _make_track(self, ds: xr.Dataset) -> _Track:
        missing = [v for v in ("X", "Y", "x", "y", "theta", "u", "omega") if v not in ds]
        if missing:
            raise ValueError(f"`trajectory` lacks variable(s) {', '.join(missing)}")
        if ds.sizes.get("sleigh") != self.system.n:
            raise ValueError(f"`trajectory` has {ds.sizes.get('sleigh')} sleighs, the system "
                             f"{self.system.n}")
        t = np.asarray(ds["time"].values, dtype=float)
        if t.size < 2 or np.any(np.diff(t) <= 0):
            raise ValueError("`trajectory` needs at least two samples at increasing times")

        def sv(name: str) -> np.ndarray:
            return np.asarray(ds[name].transpose("time", "sleigh").values, dtype=float)

        X = np.asarray(ds["X"].values, dtype=float)
        Y = np.asarray(ds["Y"].values, dtype=float)
        g1 = self.gain - 1.0
        return _Track(t=t, px=sv("x") + g1 * X[:, None], py=sv("y") + g1 * Y[:, None],
                      gX=self.gain * X, gY=self.gain * Y, u=sv("u"), omega=sv("omega"),
                      theta=sv("theta"), R=np.hypot(X, Y))

    def _layout(self, view_size: float | None) -> None:
        tr, f = self._track, self._frame
        ell = float(self._ell.max())
        # farthest drawn point from C: the arrow tip or the tail behind P
        reach = float(np.maximum(ARROW_LENGTH * self._ell, self._b + 0.25 * self._ell).max())
        # platform: holds every sleigh (outline included) over the window, relative to it
        rel = np.maximum(np.abs(f["px"] - f["gX"][:, None]), np.abs(f["py"] - f["gY"][:, None]))
        half = float(rel.max()) + reach + 0.5 * ell
        # following view: centroid averaged over one forcing period (cumulative sums: O(n))
        period = self.system.period
        cx = tr.px.mean(axis=1)
        cy = tr.py.mean(axis=1)
        seg = np.diff(tr.t)
        ix = np.concatenate([[0.0], np.cumsum(0.5 * (cx[1:] + cx[:-1]) * seg)])
        iy = np.concatenate([[0.0], np.cumsum(0.5 * (cy[1:] + cy[:-1]) * seg)])
        lo = np.clip(self.times - period / 2, tr.t[0], tr.t[-1])
        hi = np.clip(self.times + period / 2, tr.t[0], tr.t[-1])
        span = hi - lo
        ok = span > 1e-12
        centre_x = np.where(ok, (np.interp(hi, tr.t, ix) - np.interp(lo, tr.t, ix))
                            / np.where(ok, span, 1.0), np.interp(self.times, tr.t, cx))
        centre_y = np.where(ok, (np.interp(hi, tr.t, iy) - np.interp(lo, tr.t, iy))
                            / np.where(ok, span, 1.0), np.interp(self.times, tr.t, cy))
        if self.fixed_view:
            self._centre = np.zeros((len(self.times), 2))
        else:
            if view_size is None:
                d = np.maximum(np.abs(f["px"] - centre_x[:, None]),
                               np.abs(f["py"] - centre_y[:, None]))
                view_size = max(float(d.max()) + reach + 0.3 * ell, 2.5 * ell)
            self.view_half = float(view_size)
            self._centre = np.stack([centre_x, centre_y], axis=1)
        # grid lines: about three per half view, so the platform's motion shows when the view
        # follows the sleighs (at most ~100 lines across the platform)
        shown = max(half, 2 * ell) if self.fixed_view else self.view_half
        self.grid_step = max(_nice(shown / 3), _nice(half / 50))
        self.platform_half = math.ceil(half / self.grid_step) * self.grid_step
        # springs longer than the drawn platform excursion, so it never reaches a wall
        self.spring_length = max(0.3 * self.platform_half,
                                 2.0 * float(np.hypot(f["gX"], f["gY"]).max()))
        self.wall = self.platform_half + self.spring_length
        if self.fixed_view:
            self.view_half = self.wall * 1.06
        self.scale_bar = _nice(self.view_half / 4)
        if self.scale_bar > self.view_half / 2:
            self.scale_bar /= 2

    # -------------------------------------------------------------------- figure
    def _build_figure(self) -> None:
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

        ax.set_aspect("equal", adjustable="box")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_facecolor("#f7f7f7")
        for s in ax.spines.values():
            s.set_color("#999999")
        self._set_view(0)

        self._animated: list = []

        def anim(a, z: float):
            a.set_animated(True)
            a.set_zorder(z)
            self._animated.append(a)
            return a

        L = self.platform_half
        self._platform = anim(ax.add_patch(Rectangle((-L, -L), 2 * L, 2 * L,
                                                     facecolor=PLATFORM_COLOR,
                                                     edgecolor="#8a8474", lw=1.5)), 1)
        # grid on the platform (one polyline with NaN breaks), shifted with it per frame
        g = np.arange(-L, L + 1e-9 * L, self.grid_step)
        gx: list[float] = []
        gy: list[float] = []
        for v in g[1:-1]:
            gx += [v, v, np.nan, -L, L, np.nan]
            gy += [-L, L, np.nan, v, v, np.nan]
        self._grid_xy = (np.array(gx), np.array(gy))
        (self._grid,) = ax.plot(*self._grid_xy, color="#cfc8b6", lw=0.8)
        anim(self._grid, 1.1)
        # the four springs are one polyline with NaN breaks: one artist to draw per frame
        (self._springs,) = ax.plot([], [], color=SPRING_COLOR, lw=1.3, solid_joinstyle="miter")
        anim(self._springs, 1.2)
        wx, wy = self._walls()
        (walls,) = ax.plot(wx, wy, color=WALL_COLOR, lw=1.2, solid_capstyle="butt")
        anim(walls, 1.3)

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
        dt = float(np.median(np.diff(self._track.t)))
        self._trail_samples = int(self.trail / dt) + 1

        # scale bar (the scene has no ticks) and the platform read-out, drawn last
        bar = self.scale_bar / (2 * self.view_half)
        (sb,) = ax.plot([0.05, 0.05 + bar], [0.05, 0.05], color="black", lw=2.5,
                        transform=ax.transAxes, solid_capstyle="butt")
        anim(sb, 10)
        anim(ax.text(0.05 + bar / 2, 0.065, f"{self.scale_bar:g} m", transform=ax.transAxes,
                     ha="center", va="bottom", fontsize=0.9 * fs), 10)
        # the platform read-out sits outside the scene: only its number is drawn per frame
        ry = 0.35 * bottom / H + 0.012
        rx = (cl + 0.55 * cw) / W
        fig.text(rx, ry, "platform |(X, Y)| = ", ha="right", va="bottom", fontsize=0.85 * fs,
                 color="#444444")
        self._readout = anim(fig.text(rx, ry, "", ha="left", va="bottom", fontsize=0.85 * fs,
                                      color="#444444"), 10)

        # limit cycles: static curves over the window, moving markers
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
        self._title = anim(fig.text(0.42, ty, "", ha="right", va="top", fontsize=1.25 * fs,
                                    weight="bold"), 20)
        self._background = None

    def _set_cycle_limits(self, u: np.ndarray, om: np.ndarray) -> None:
        for setter, a in ((self.cycle_ax.set_xlim, u), (self.cycle_ax.set_ylim, om)):
            lo, hi = float(np.nanmin(a)), float(np.nanmax(a))
            pad = 0.08 * (hi - lo) if hi > lo else max(0.05 * abs(hi), 0.05)
            setter(lo - pad, hi + pad)

    def _walls(self) -> tuple[np.ndarray, np.ndarray]:
        """Four short walls with hatching, where the springs are anchored."""
        Wl, L = self.wall, self.platform_half
        h = 0.25 * L
        t = 0.06 * L
        xs: list[float] = []
        ys: list[float] = []
        for sgn in (-1.0, 1.0):
            for vertical in (True, False):
                a = np.linspace(-h, h, 9)
                if vertical:  # wall x = sgn*Wl, hatching outward
                    xs += [sgn * Wl, sgn * Wl, np.nan]
                    ys += [-h, h, np.nan]
                    for v in a[:-1]:
                        xs += [sgn * Wl, sgn * (Wl + t), np.nan]
                        ys += [v, v + t, np.nan]
                else:
                    xs += [-h, h, np.nan]
                    ys += [sgn * Wl, sgn * Wl, np.nan]
                    for v in a[:-1]:
                        xs += [v, v + t, np.nan]
                        ys += [sgn * Wl, sgn * (Wl + t), np.nan]
        return np.array(xs), np.array(ys)

    @staticmethod
    def _zigzag(p0: np.ndarray, p1: np.ndarray, width: float, coils: int = 7
                ) -> tuple[np.ndarray, np.ndarray]:
        """A spring from ``p0`` to ``p1``: straight leads, then ``coils`` zigzags of fixed width
        (so it visibly stretches and compresses with the platform)."""
        d = p1 - p0
        length = math.hypot(*d)
        e = d / length if length > 0 else np.array([1.0, 0.0])
        nrm = np.array([-e[1], e[0]])
        k = 2 * coils
        s = np.concatenate([[0.0, 0.15], 0.15 + 0.7 * (np.arange(k) + 0.5) / k, [0.85, 1.0]])
        off = np.zeros_like(s)
        off[2:-2] = width * np.where(np.arange(k) % 2 == 0, 1.0, -1.0)
        pts = p0[None, :] + s[:, None] * d[None, :] + off[:, None] * nrm[None, :]
        return pts[:, 0], pts[:, 1]

    def _set_view(self, k: int) -> None:
        if self.fixed_view:
            c = (0.0, 0.0)
        else:
            c = self._centre[k]
        h = self.view_half
        self.scene_ax.set_xlim(c[0] - h, c[0] + h)
        self.scene_ax.set_ylim(c[1] - h, c[1] + h)

    # -------------------------------------------------------------------- drawing
    def _update(self, k: int) -> None:
        f = self._frame
        t = float(self.times[k])
        self._set_view(k)
        gx, gy = float(f["gX"][k]), float(f["gY"][k])
        L = self.platform_half
        self._platform.set_xy((gx - L, gy - L))
        self._grid.set_data(self._grid_xy[0] + gx, self._grid_xy[1] + gy)
        Wl = self.wall
        width = 0.035 * L
        anchors = (((-Wl, 0.0), (gx - L, gy)), ((Wl, 0.0), (gx + L, gy)),
                   ((0.0, -Wl), (gx, gy - L)), ((0.0, Wl), (gx, gy + L)))
        sx: list[np.ndarray] = []
        sy: list[np.ndarray] = []
        for a, b in anchors:
            zx, zy = self._zigzag(np.array(a), np.array(b), width)
            sx += [zx, [np.nan]]
            sy += [zy, [np.nan]]
        self._springs.set_data(np.concatenate(sx), np.concatenate(sy))

        tr = self._track
        j1 = int(np.searchsorted(tr.t, t, side="right"))
        j0 = int(np.searchsorted(tr.t, t - self.trail, side="left")) if self.trail > 0 else j1
        # at most 40 trail segments per sleigh, on samples fixed in time (no flicker)
        step = max(1, -(-self._trail_samples // 40))
        j0 = -(-j0 // step) * step
        for i in range(self.n):
            cx, cy = float(f["px"][k, i]), float(f["py"][k, i])
            th = float(f["theta"][k, i])
            e1 = np.array([math.cos(th), math.sin(th)])
            e2 = np.array([-e1[1], e1[0]])
            c = np.array([cx, cy])
            b, ell = float(self._b[i]), float(self._ell[i])
            p = c - b * e1
            # outline in body coordinates (forward, left) around C
            rear = -b - 0.25 * ell
            body = np.array([(0.75 * ell, 0.0), (0.42 * ell, 0.30 * ell), (0.0, 0.36 * ell),
                             (-0.5 * b, 0.33 * ell), (rear, 0.22 * ell), (rear, -0.22 * ell),
                             (-0.5 * b, -0.33 * ell), (0.0, -0.36 * ell),
                             (0.42 * ell, -0.30 * ell)])
            self._outlines[i].set_xy(c + body[:, :1] * e1 + body[:, 1:] * e2)
            blade = np.stack([p - 0.22 * ell * e1, p, p + 0.22 * ell * e1])
            self._blades[i].set_data(blade[:, 0], blade[:, 1])
            tip = c + ARROW_LENGTH * ell * e1
            base = tip - 0.32 * ell * e1
            self._shafts[i].set_data([cx, base[0]], [cy, base[1]])
            self._heads[i].set_xy(np.stack([tip, base + 0.13 * ell * e2, base - 0.13 * ell * e2]))
            if self.trail > 0:
                xs = np.append(tr.px[j0:j1:step, i], cx)
                ys = np.append(tr.py[j0:j1:step, i], cy)
                pts = np.stack([xs, ys], axis=1)
                segs = np.stack([pts[:-1], pts[1:]], axis=1)
                ts = np.append(tr.t[j0:j1:step], t)
                age = np.clip((t - 0.5 * (ts[:-1] + ts[1:])) / self.trail, 0.0, 1.0)
                rgba = np.empty((len(segs), 4))
                rgba[:, :3] = self._trail_rgb[i]
                rgba[:, 3] = 0.7 * (1.0 - age)  # fades from the sleigh back to nothing
                self._trails[i].set_segments(segs)
                self._trails[i].set_color(rgba)
            self._cycle_marks[i].set_data([f["u"][k, i]], [f["omega"][k, i]])
        self._title.set_text(f"t = {t:.2f} s")
        self._readout.set_text(f"{1e3 * f['R'][k]:.3g} mm")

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


# ---------------------------------------------------------------------------------- writers
class _Writer(abc.ABC):
    """Consumes frames in order; heavy work happens in a worker thread or in ffmpeg."""

    @abc.abstractmethod
    def write(self, frame: bytes) -> None:
        """Take one frame of raw RGBA bytes (the renderer's size)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Finish the file."""

    def abort(self) -> None:
        self.close()


class _ThreadedWriter(_Writer):
    """Runs ``self._consume(frame)`` in one worker thread, in order, with a bounded queue."""

    def __init__(self, size: tuple[int, int]) -> None:
        self._size = size
        self._q: queue.Queue = queue.Queue(maxsize=8)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while True:
            item = self._q.get()
            if item is None:
                return
            if self._error is None:
                try:
                    self._consume(_rgb_image(item, self._size))
                except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
                    self._error = exc

    @abc.abstractmethod
    def _consume(self, frame: Image.Image) -> None:
        """Encode one frame (runs in the worker thread)."""

    def write(self, frame: bytes) -> None:
        if self._error is not None:
            raise self._error
        self._q.put(frame)

    def close(self) -> None:
        self._q.put(None)
        self._thread.join()
        if self._error is not None:
            raise self._error
        self._finish()

    def abort(self) -> None:
        self._error = self._error or RuntimeError("aborted")
        self._q.put(None)
        self._thread.join()

    def _finish(self) -> None:
        pass


class _Mp4Writer(_Writer):
    """H.264 in MP4 through an ffmpeg pipe of raw RGB frames (ffmpeg encodes in parallel)."""

    def __init__(self, path: str, fps: float, size: tuple[int, int]) -> None:
        exe = find_ffmpeg()
        w, h = size
        rate = Fraction(fps).limit_denominator(1001)
        cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba",
               "-s", f"{w}x{h}", "-r", f"{rate.numerator}/{rate.denominator}", "-i", "-",
               "-an", "-c:v", "libx264", "-preset", "veryfast", "-tune", "animation", "-crf", "20",
               "-pix_fmt", "yuv420p", "-movflags", "+faststart", path]
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.PIPE)

    def write(self, frame: bytes) -> None:
        try:
            self._proc.stdin.write(frame)
        except BrokenPipeError:
            self._fail()

    def _fail(self) -> None:
        self._proc.kill()
        err = self._proc.stderr.read().decode(errors="replace").strip().splitlines()
        raise RuntimeError(f"ffmpeg failed: {err[-1] if err else 'no message'}")

    def close(self) -> None:
        try:
            self._proc.stdin.close()
        except BrokenPipeError:
            pass
        err = self._proc.stderr.read().decode(errors="replace").strip().splitlines()
        if self._proc.wait() != 0:
            raise RuntimeError(f"ffmpeg failed: {err[-1] if err else 'exit code'}")

    def abort(self) -> None:
        self._proc.kill()
        self._proc.wait()


def _rgb_image(rgba: bytes, size: tuple[int, int]) -> Image.Image:
    # Pillow drops the alpha channel in C; a strided numpy copy is four times slower
    return Image.frombuffer("RGBA", size, rgba, "raw", "RGBA", 0, 1).convert("RGB")


def _palette_image(samples: Sequence[np.ndarray]) -> Image.Image:
    """A 256-colour palette from a few frames (the drawing has few distinct colours)."""
    mont = Image.fromarray(np.concatenate(list(samples), axis=0))
    return mont.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)


def _quantize(frame: Image.Image, palette: Image.Image) -> Image.Image:
    # no dithering: flat colours stay flat, so LZW/deflate compress well and nothing flickers
    return frame.quantize(palette=palette, dither=Image.Dither.NONE)


class _GifWriter(_ThreadedWriter):
    """Streaming GIF89a: one global palette, frames LZW-encoded by Pillow as they come.

    Pillow's own multi-frame saver keeps every frame in memory until the end; this writes each
    frame at once. Delays are whole centiseconds, alternated so the mean rate is ``fps``.
    """

    def __init__(self, path: str, fps: float, size: tuple[int, int],
                 palette_samples: Sequence[np.ndarray]) -> None:
        self._fh = open(path, "wb")  # noqa: SIM115 - closed in _finish/abort
        self._fps = fps
        self._k = 0
        self._prev: np.ndarray | None = None
        self._pal = _palette_image(palette_samples)
        pal = bytes(self._pal.getpalette()[:768]).ljust(768, b"\0")
        w, h = size
        lsd = w.to_bytes(2, "little") + h.to_bytes(2, "little") + bytes([0xF7, 0, 0])
        loop = b"!\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00"  # loop forever
        self._fh.write(b"GIF89a" + lsd + pal + loop)
        super().__init__(size)

    def _consume(self, frame: Image.Image) -> None:
        im = _quantize(frame, self._pal)
        cs = round((self._k + 1) * 100 / self._fps) - round(self._k * 100 / self._fps)
        self._k += 1
        # only the rectangle that changed since the previous frame (the limit-cycle panel and
        # the title barely change): the file shrinks and the viewer still sees whole frames
        idx = np.asarray(im)
        box = (0, 0, im.width, im.height)
        if self._prev is not None:
            diff = idx != self._prev
            rows, cols = np.flatnonzero(diff.any(axis=1)), np.flatnonzero(diff.any(axis=0))
            if rows.size:
                box = (int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1)
            else:  # an unchanged frame still counts: one pixel keeps its delay
                box = (0, 0, 1, 1)
        self._prev = idx
        part = im if box == (0, 0, im.width, im.height) else im.crop(box)
        for chunk in GifImagePlugin.getdata(part, offset=box[:2], duration=10 * max(cs, 2)):
            self._fh.write(chunk)

    def _finish(self) -> None:
        self._fh.write(b";")
        self._fh.close()

    def abort(self) -> None:
        super().abort()
        self._fh.close()


_HTML_HEAD = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: sans-serif; margin: 1em; color: #222; }}
#player {{ display: inline-block; }}
#frame {{ display: block; max-width: 100%; height: auto; border: 1px solid #ccc; }}
#controls {{ display: flex; align-items: center; gap: 0.5em; margin-top: 0.4em; }}
#controls button {{ min-width: 3em; }}
#scrub {{ flex: 1; }}
#label {{ font-family: monospace; min-width: 16em; }}
</style></head><body>
<div id="player">
<img id="frame" width="{width}" height="{height}" alt="animation frame">
<div id="controls">
<button id="back" title="previous frame">&#9664;&#9646;</button>
<button id="play" title="play / pause (space)">pause</button>
<button id="fwd" title="next frame">&#9646;&#9654;</button>
<input id="scrub" type="range" min="0" max="{last}" value="0" step="1">
<span id="label"></span>
<label><input id="loop" type="checkbox" checked> loop</label>
</div>
<p style="font-size: small; color: #666">{caption}</p>
</div>
<script>
const META = {meta};
const FRAMES = [
"""

_HTML_TAIL = """];
(function () {
  const img = document.getElementById("frame"), scrub = document.getElementById("scrub");
  const label = document.getElementById("label"), play = document.getElementById("play");
  const loop = document.getElementById("loop");
  let k = 0, timer = null;
  function show(i) {
    k = Math.max(0, Math.min(FRAMES.length - 1, i));
    img.src = "data:" + META.mime + ";base64," + FRAMES[k];
    scrub.value = k;
    label.textContent = "frame " + (k + 1) + "/" + FRAMES.length + "   t = "
      + META.times[k].toFixed(2) + " s";
  }
  function tick() {
    if (k + 1 < FRAMES.length) { show(k + 1); }
    else if (loop.checked) { show(0); }
    else { pause(); }
  }
  function start() { if (!timer) { timer = setInterval(tick, 1000 / META.fps); }
                     play.textContent = "pause"; }
  function pause() { if (timer) { clearInterval(timer); timer = null; }
                     play.textContent = "play"; }
  play.onclick = function () { if (timer) { pause(); } else { start(); } };
  scrub.oninput = function () { pause(); show(parseInt(scrub.value, 10)); };
  document.getElementById("back").onclick = function () { pause(); show(k - 1); };
  document.getElementById("fwd").onclick = function () { pause(); show(k + 1); };
  document.addEventListener("keydown", function (ev) {
    if (ev.key === " ") { ev.preventDefault(); play.onclick(); }
    else if (ev.key === "ArrowLeft") { pause(); show(k - 1); }
    else if (ev.key === "ArrowRight") { pause(); show(k + 1); }
  });
  show(0); start();
})();
</script>
</body></html>
"""


class _HtmlWriter(_ThreadedWriter):
    """A self-contained HTML player (play, pause, step, scrub) with the frames embedded.

    Frames are stored as 8-bit-palette PNGs (one palette for the clip, no dithering): the line
    drawing compresses to a few tens of kB per frame, with no JPEG ringing around thin lines.
    The file is streamed: frames are written as they are encoded.
    """

    def __init__(self, path: str, fps: float, size: tuple[int, int],
                 palette_samples: Sequence[np.ndarray], times: np.ndarray,
                 title: str, caption: str) -> None:
        self._fh = open(path, "w", encoding="ascii")  # noqa: SIM115 - closed in _finish
        self._pal = _palette_image(palette_samples)
        w, h = size
        meta = {"fps": float(fps), "mime": "image/png", "width": w, "height": h,
                "times": [round(float(t), 6) for t in times]}
        self._fh.write(_HTML_HEAD.format(title=_esc(title), caption=_esc(caption), width=w,
                                         height=h, last=len(times) - 1, meta=json.dumps(meta)))
        super().__init__(size)

    def _consume(self, frame: Image.Image) -> None:
        bio = io.BytesIO()
        # deflate level 3: twice as fast as 6 for about 15 % more bytes
        _quantize(frame, self._pal).save(bio, format="PNG", compress_level=3)
        self._fh.write('"' + base64.b64encode(bio.getvalue()).decode("ascii") + '",\n')

    def _finish(self) -> None:
        self._fh.write(_HTML_TAIL)
        self._fh.close()

    def abort(self) -> None:
        super().abort()
        self._fh.close()


def _esc(s: str) -> str:
    return (s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
            .encode("ascii", "xmlcharrefreplace").decode("ascii"))


# ---------------------------------------------------------------------------------- front doors
@dataclass(frozen=True)
class ClipInfo:
    """What :func:`render_clip` / :func:`render_trajectory` wrote."""

    path: str
    format: str
    n_frames: int
    width: int
    height: int
    fps: float
    t0: float
    t1: float
    seconds_simulate: float
    seconds_render: float


def render_trajectory(system: System, trajectory: xr.Dataset, out_path: str, t0: float,
                      t1: float, fps: float = DEFAULT_FPS, *, speed: float = 1.0,
                      trail: float = DEFAULT_TRAIL, fixed_view: bool = False,
                      view_size: float | None = None, platform_gain: float = 1.0,
                      size: Sequence[int] = DEFAULT_SIZE, progress: Progress | None = None,
                      seconds_simulate: float = 0.0) -> ClipInfo:
    """Render the window ``[t0, t1]`` of an existing trajectory to ``out_path``.

    The format follows the extension (``.mp4``: ffmpeg; ``.gif``: Pillow; ``.html``: a
    self-contained player). The file is written atomically. ``progress(done, total)`` is
    called after every frame. Other parameters: see :class:`FrameRenderer`.
    """
    from .._io import write_atomic  # the project's one atomic writer

    fmt = output_format(out_path)
    if fmt == "mp4":
        find_ffmpeg()
    if fmt == "gif" and fps > MAX_GIF_FPS:
        raise ValueError(f"`fps` must be <= {MAX_GIF_FPS:g} for .gif (GIF delays are whole "
                         f"centiseconds and browsers slow faster frames down), got {fps:g}")
    wh = check_size(size, fmt)
    times = frame_times(t0, t1, fps, speed)
    start = time.perf_counter()
    renderer = FrameRenderer(system, trajectory, times, trail=trail, fixed_view=fixed_view,
                             view_size=view_size, platform_gain=platform_gain, size=wh)
    n = len(times)

    def write(tmp: str) -> None:
        if fmt == "mp4":
            writer: _Writer = _Mp4Writer(tmp, fps, wh)
        else:
            # one palette for the clip, from the first, middle and last frames
            samples = [renderer.render(k) for k in sorted({0, n // 2, n - 1})]
            if fmt == "gif":
                writer = _GifWriter(tmp, fps, wh, samples)
            else:
                s = system
                title = (f"sleighsync: {s.n} sleighs, dphi = {dphi_label(s.dphi)}, "
                         f"model {s.model}")
                caption = (f"t = {t0:g} to {t1:g} s at {speed:g}x, {fps:g} frames/s, "
                           f"{n} frames. Space: play/pause; arrows: step.")
                writer = _HtmlWriter(tmp, fps, wh, samples, times, title, caption)
        try:
            for k in range(n):
                writer.write(renderer.render_rgba(k))
                if progress is not None:
                    progress(k + 1, n)
        except BaseException:
            writer.abort()
            raise
        writer.close()

    write_atomic(str(out_path), write)
    return ClipInfo(str(out_path), fmt, n, wh[0], wh[1], float(fps), float(t0), float(t1),
                    float(seconds_simulate), time.perf_counter() - start)


def sample_interval_for(fps: float, speed: float) -> float:
    """Trajectory sample interval for a clip: the frame interval, at most 0.05 s."""
    return min(speed / fps, 0.05)


def render_clip(system: System, out_path: str, t0: float | None = None,
                t1: float | None = None, fps: float = DEFAULT_FPS, *,
                t_end: float | None = None, speed: float = 1.0, trail: float = DEFAULT_TRAIL,
                fixed_view: bool = False, view_size: float | None = None,
                platform_gain: float = 1.0, size: Sequence[int] = DEFAULT_SIZE,
                rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                method: str = DEFAULT_METHOD, progress: Progress | None = None) -> ClipInfo:
    """Simulate ``system`` from t = 0 and render the window ``[t0, t1]`` to ``out_path``.

    Parameters
    ----------
    system
        What to simulate (:func:`~sleighsync.build_system`).
    out_path
        ``.mp4`` (needs ffmpeg), ``.gif`` or ``.html``; written atomically.
    t0, t1
        The window [s]. Defaults: ``t1 = t_end``, ``t0 = max(0, t1 - 20)``.
    fps
        Frames per second of the clip.
    t_end
        Duration of the simulation [s]; default ``t1`` if given, else 100 s (long enough for
        the paper's sleighs to settle on their limit cycles, short enough that diverging sleighs
        stay in one view).
    speed
        Simulation seconds per clip second.
    trail, fixed_view, view_size, platform_gain, size
        See :class:`FrameRenderer`.
    rtol, atol, method
        Integrator options of :func:`~sleighsync.simulate`.
    progress
        ``progress(done, total)`` after every frame.

    Returns
    -------
    ClipInfo
        The path, format, frame count, size, window and the simulate / render wall times.

    Example
    -------
    >>> render_clip(build_system(dphi=math.pi, theta0=[0.5, 2.5]), "pi.gif", 90, 100, fps=15,
    ...             size=(640, 360))  # doctest: +SKIP
    """
    from ..simulate import simulate

    if t_end is None:
        t_end = float(t1) if t1 is not None else DEFAULT_T_END
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"`t_end` must be a finite number > 0, got {t_end!r}")
    t1 = float(t_end) if t1 is None else float(t1)
    t0 = max(0.0, t1 - DEFAULT_WINDOW) if t0 is None else float(t0)
    check_window(t0, t1, t_end)
    fmt = output_format(out_path)
    if fmt == "mp4":
        find_ffmpeg()
    frame_times(t0, t1, fps, speed)  # validate before the simulation
    start = time.perf_counter()
    # the summary's averaging window must fit in the run: shrink it for short runs (unused here)
    periods = max(1, min(30, int(t_end // system.period)))
    run_to = max(float(t_end), periods * system.period)
    res = simulate(system, run_to, average_periods=periods, rtol=rtol, atol=atol, method=method,
                   sample_interval=sample_interval_for(fps, speed))
    seconds_sim = time.perf_counter() - start
    if res.summary.status != "ok" and res.trajectory["time"].values[-1] < t1:
        raise ValueError(f"the simulation stopped before the window ends: {res.summary.status}")
    return render_trajectory(system, res.trajectory, out_path, t0, t1, fps, speed=speed,
                             trail=trail, fixed_view=fixed_view, view_size=view_size,
                             platform_gain=platform_gain, size=size, progress=progress,
                             seconds_simulate=seconds_sim)


def check_window(t0: float, t1: float, t_end: float) -> None:
    """``0 <= t0 < t1 <= t_end`` or ``ValueError`` naming the window."""
    if not (math.isfinite(t0) and math.isfinite(t1)):
        raise ValueError(f"--window must be finite, got [{t0:g}, {t1:g}]")
    if not t1 > t0:
        raise ValueError(f"--window [{t0:g}, {t1:g}] is empty: it needs T1 > T0")
    if t0 < 0 or t1 > t_end + 1e-9:
        raise ValueError(f"--window [{t0:g}, {t1:g}] must lie within the run [0, {t_end:g}] s "
                         "(raise --t-end)")
