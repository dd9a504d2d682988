"""Encoders of animation frames: ``.mp4`` (an ffmpeg pipe), ``.gif`` (a streaming GIF89a writer
on Pillow) and ``.html`` (a self-contained player with the frames embedded).

Raw RGBA frames come from :class:`~sleighsync.animate.frames.FrameRenderer`; encoding runs in a
worker thread (or in ffmpeg's process) while the next frame is drawn.
"""

from __future__ import annotations

import abc
import base64
import io
import json
import os
import queue
import shutil
import subprocess
import threading
from collections.abc import Sequence
from fractions import Fraction

import numpy as np
from PIL import GifImagePlugin, Image

from ..defaults import MAX_GIF_FPS  # noqa: F401
from .frames import _rgb_image

FORMATS = {".mp4": "mp4", ".gif": "gif", ".html": "html"}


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
