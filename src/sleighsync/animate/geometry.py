"""The geometry of the scene of a clip: where the platform, springs, walls and sleighs are.

Shared by the matplotlib frames (:mod:`.frames`) and the live explorer's Bokeh scene, so
both draw the same scene: the track of the trajectory as drawn (platform motion scaled by
the gain), its values at the frame times, the platform size, the spring and wall lines and
the view that follows the sleighs. Nothing here draws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import xarray as xr

from ..defaults import DEFAULT_TRAIL
from ..params import System

ARROW_LENGTH = 1.55
"""Heading arrow from C to its tip, in units of the sleigh's size ``b`` (0.5 m when b = 0)."""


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


@dataclass(frozen=True)
class SleighShape:
    """One sleigh in one frame, in scene metres (polylines as ``(k, 2)`` arrays)."""

    outline: np.ndarray  # (9, 2) closed polygon around C
    blade: np.ndarray  # (3, 2) the knife edge along e1, P in the middle
    shaft: np.ndarray  # (2, 2) from C to the base of the arrow head
    head: np.ndarray  # (3, 2) the arrow head's triangle, tip first
    trail: np.ndarray  # (k, 2, 2) segments of the trail of C, oldest first
    trail_alpha: np.ndarray  # (k,) opacity of each segment: fades back to nothing


@dataclass(frozen=True)
class FrameShapes:
    """Everything that moves in one frame: view, platform, springs, sleighs, markers."""

    t: float
    view_centre: tuple[float, float]
    platform_centre: tuple[float, float]  # drawn (the displacement times the gain)
    springs: tuple[np.ndarray, np.ndarray]  # one polyline, NaN between the four springs
    sleighs: tuple[SleighShape, ...]
    u: np.ndarray  # (n,) the cycle markers
    omega: np.ndarray
    displacement: float  # true |(X, Y)| [m]


def _interp(t_new: np.ndarray, t: np.ndarray, a: np.ndarray) -> np.ndarray:
    if a.ndim == 1:
        return np.interp(t_new, t, a)
    return np.stack([np.interp(t_new, t, a[:, j]) for j in range(a.shape[1])], axis=1)


class SceneGeometry:
    """The scene of one clip, in metres: the track, the frame values, the layout.

    Parameters
    ----------
    system
        The simulated :class:`~sleighsync.params.System` (sizes ``b`` and the title).
    trajectory
        A trajectory Dataset as from :func:`sleighsync.simulate` (variables X, Y, x, y, theta,
        u, omega over ``time`` and ``sleigh``); it must cover the frame times and should be
        sampled at the frame interval or finer (trails and cycles use its samples).
    times
        Simulation times of the frames (see :func:`~sleighsync.animate.frame_times`).
    trail : float, default 5
        Length of the fading trail of each centre of mass [s of simulation]; 0: none.
    fixed_view
        Show the whole platform with its springs and walls, fixed; default: a view of constant
        size that follows the sleighs' centroid averaged over one forcing period (so the view
        glides while the sleighs wiggle) and fits every sleigh over the window.
    view_size
        Half-width [m] of the following view; default: fit every sleigh over the window.
    platform_gain
        Draw the platform displacement ``(X, Y)`` this many times larger (with the paper's
        parameters it comes to rest at Δφ = 0 and moves by about 5 cm at Δφ = π, against
        sleighs 2 m long) and carry the sleighs with it, so that their positions relative to
        the platform stay true. 1: true scale.
    """

    def __init__(self, system: System, trajectory: xr.Dataset, times: np.ndarray, *,
                 trail: float = DEFAULT_TRAIL, fixed_view: bool = False,
                 view_size: float | None = None, platform_gain: float = 1.0) -> None:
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
        dt = float(np.median(np.diff(tr.t)))
        self._trail_samples = int(self.trail / dt) + 1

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

    # -------------------------------------------------------------------- shapes per frame
    def grid_lines(self) -> tuple[np.ndarray, np.ndarray]:
        """The grid on the platform centred at the origin: one polyline with NaN breaks."""
        L = self.platform_half
        g = np.arange(-L, L + 1e-9 * L, self.grid_step)
        gx: list[float] = []
        gy: list[float] = []
        for v in g[1:-1]:
            gx += [v, v, np.nan, -L, L, np.nan]
            gy += [-L, L, np.nan, v, v, np.nan]
        return np.array(gx), np.array(gy)

    def walls(self) -> tuple[np.ndarray, np.ndarray]:
        """The four walls with their hatching: one polyline with NaN breaks (fixed)."""
        return self._walls()

    def view_centre(self, k: int) -> tuple[float, float]:
        """Centre of the view in frame ``k`` (the origin for the fixed view)."""
        if self.fixed_view:
            return (0.0, 0.0)
        c = self._centre[k]
        return (c[0], c[1])

    def shapes(self, k: int) -> FrameShapes:
        """Everything that moves in frame ``k``."""
        f = self._frame
        t = float(self.times[k])
        gx, gy = float(f["gX"][k]), float(f["gY"][k])
        L = self.platform_half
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
        tr = self._track
        j1 = int(np.searchsorted(tr.t, t, side="right"))
        j0 = int(np.searchsorted(tr.t, t - self.trail, side="left")) if self.trail > 0 else j1
        # at most 40 trail segments per sleigh, on samples fixed in time (no flicker)
        step = max(1, -(-self._trail_samples // 40))
        j0 = -(-j0 // step) * step
        sleighs = []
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
            tip = c + ARROW_LENGTH * ell * e1
            base = tip - 0.32 * ell * e1
            if self.trail > 0:
                xs = np.append(tr.px[j0:j1:step, i], cx)
                ys = np.append(tr.py[j0:j1:step, i], cy)
                pts = np.stack([xs, ys], axis=1)
                segs = np.stack([pts[:-1], pts[1:]], axis=1)
                ts = np.append(tr.t[j0:j1:step], t)
                age = np.clip((t - 0.5 * (ts[:-1] + ts[1:])) / self.trail, 0.0, 1.0)
                alpha = 0.7 * (1.0 - age)
            else:
                segs, alpha = np.zeros((0, 2, 2)), np.zeros(0)
            sleighs.append(SleighShape(
                outline=c + body[:, :1] * e1 + body[:, 1:] * e2,
                blade=np.stack([p - 0.22 * ell * e1, p, p + 0.22 * ell * e1]),
                shaft=np.array([[cx, cy], [base[0], base[1]]]),
                head=np.stack([tip, base + 0.13 * ell * e2, base - 0.13 * ell * e2]),
                trail=segs, trail_alpha=alpha))
        return FrameShapes(t=t, view_centre=self.view_centre(k), platform_centre=(gx, gy),
                           springs=(np.concatenate(sx), np.concatenate(sy)),
                           sleighs=tuple(sleighs), u=np.asarray(f["u"][k], dtype=float),
                           omega=np.asarray(f["omega"][k], dtype=float),
                           displacement=float(f["R"][k]))
