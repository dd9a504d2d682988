"""Animations of the sleighs on the spring-mounted platform: ``.mp4``, ``.gif`` or ``.html``.

Front doors: :func:`render_clip` (simulate + render, for ``reproduce`` and scripts),
:func:`render_trajectory` (render an existing trajectory). The frames are drawn by
:class:`~sleighsync.animate.frames.FrameRenderer` (frames as arrays) and encoded by
:mod:`~sleighsync.animate.writers`.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import xarray as xr

from ..defaults import DEFAULT_FPS, DEFAULT_T_END, DEFAULT_WINDOW  # noqa: F401
from ..engine.ensemble import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL
from ..params import System
from .frames import DEFAULT_SIZE, DEFAULT_TRAIL, FrameRenderer, check_size, dphi_label
from .writers import (
    MAX_GIF_FPS,
    _GifWriter,
    _HtmlWriter,
    _Mp4Writer,
    _Writer,
    find_ffmpeg,
    output_format,
)

MAX_FRAMES = 200_000

Progress = Callable[[int, int], None]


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



# ---------------------------------------------------------------------------------- front doors
INLINE_MAX_BYTES = 50 * 2**20
"""Largest clip :meth:`ClipInfo.to_html` embeds (a notebook holds its outputs in memory)."""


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

    def __repr__(self) -> str:
        return (f"<ClipInfo {self.path}: {self.format}, {self.n_frames} frames "
                f"{self.width}x{self.height} at {self.fps:g} fps, t = {self.t0:g} to "
                f"{self.t1:g} s>")

    def to_html(self, max_bytes: int = INLINE_MAX_BYTES) -> str:
        """The clip as HTML that plays inline (a notebook shows it as the cell's output): the
        file embedded as a data URL (``<img>`` for gif, ``<video>`` for mp4, the player in an
        ``<iframe>`` for html). A file over ``max_bytes`` is linked instead of embedded."""
        import base64
        import html as _html

        size = os.path.getsize(self.path)
        if size > max_bytes:
            return (f"<p>{_html.escape(self.path)}: {size / 2**20:.1f} MiB, too large to "
                    f"embed (max {max_bytes / 2**20:.0f} MiB); open the file.</p>")
        with open(self.path, "rb") as fh:
            data = fh.read()
        if self.format == "html":
            doc = _html.escape(data.decode("ascii"), quote=True)
            return (f'<iframe srcdoc="{doc}" width="{self.width + 40}" '
                    f'height="{self.height + 110}" style="border: none"></iframe>')
        b64 = base64.b64encode(data).decode("ascii")
        if self.format == "gif":
            return f'<img src="data:image/gif;base64,{b64}" width="{self.width}">'
        return (f'<video controls loop autoplay muted width="{self.width}" '
                f'src="data:video/mp4;base64,{b64}"></video>')

    def _repr_html_(self) -> str:
        return self.to_html()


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
    system : System
        What to simulate (:func:`~sleighsync.build_system`).
    out_path : str
        ``.mp4`` (needs ffmpeg), ``.gif`` or ``.html``; written atomically.
    t0 : float or None, default None
        The window's start [s]; ``None``: ``max(0, t1 - 20)``.
    t1 : float or None, default None
        The window's end [s]; ``None``: ``t_end``.
    fps : float, default 30
        Frames per second of the clip.
    t_end : float or None, default None
        Duration of the simulation [s]; ``None``: ``t1`` if given, else 100 s (long enough for
        the paper's sleighs to settle on their limit cycles, short enough that diverging sleighs
        stay in one view).
    speed : float, default 1
        Simulation seconds per clip second.
    trail : float, default 5
        Length of each centre of mass's fading trail [s]; 0: none (:class:`FrameRenderer`).
    fixed_view : bool, default False
        Show the whole platform, fixed, instead of a view that follows the sleighs.
    view_size : float or None, default None
        Half-width [m] of the following view; ``None``: fit every sleigh over the window.
    platform_gain : float, default 1
        Draw the platform's displacement this many times larger.
    size : tuple of int, default (960, 540)
        Frame size ``(width, height)`` in pixels.
    rtol : float, default 1e-8
        Relative tolerance of the run (:func:`~sleighsync.simulate`).
    atol : float, default 1e-8
        Absolute tolerance of the run.
    method : str, default "dop853"
        The Runge-Kutta pair of the run.
    progress : Progress or None, default None
        Called as ``progress(done, total)`` after every frame.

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
                   sample_interval=sample_interval_for(fps, speed), errors="ignore")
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
