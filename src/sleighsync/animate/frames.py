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
from PIL import Image

from ..defaults import DEFAULT_SIZE, DEFAULT_TRAIL  # noqa: F401
from ..params import System
from ..style import PLATFORM_COLOR, SPRING_COLOR, WALL_COLOR, sleigh_color

ARROW_LENGTH = 1.55
"""Heading arrow from C to its tip, in units of the sleigh's size ``b`` (0.5 m when b = 0)."""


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


def _nice(x: float) -> float:
    """The 1-2-5 number at or above ``x``."""
    if x <= 0:
        return 1.0
    e = math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10 ** e >= x * (1 - 1e-12):
            return m * 10 ** e
    return 10.0 ** (e + 1)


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
        dt = float(np.median(np.diff(self._track.t)))
        self._trail_samples = int(self.trail / dt) + 1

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


def _rgb_image(rgba: bytes, size: tuple[int, int]) -> Image.Image:
    # Pillow drops the alpha channel in C; a strided numpy copy is four times slower
    return Image.frombuffer("RGBA", size, rgba, "raw", "RGBA", 0, 1).convert("RGB")

