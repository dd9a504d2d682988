"""Animations of the sleighs on the platform (``.mp4``, ``.gif``, ``.html``).

Rooms: :mod:`.geometry` (where everything in the scene is), :mod:`.frames` (drawing a frame),
:mod:`.writers` (encoding frames into a file),
:mod:`.clip` (the front doors: simulate and render a window of a run).
"""

from .clip import (
    DEFAULT_FPS,
    DEFAULT_T_END,
    DEFAULT_WINDOW,
    MAX_FRAMES,
    ClipInfo,
    check_window,
    frame_times,
    render_clip,
    render_trajectory,
    sample_interval_for,
)
from .frames import ARROW_LENGTH, DEFAULT_SIZE, DEFAULT_TRAIL, FrameRenderer, check_size, dphi_label
from .writers import FORMATS, MAX_GIF_FPS, find_ffmpeg, output_format

__all__ = [
    "ARROW_LENGTH", "DEFAULT_FPS", "DEFAULT_SIZE", "DEFAULT_TRAIL", "DEFAULT_T_END",
    "DEFAULT_WINDOW", "FORMATS", "MAX_FRAMES", "MAX_GIF_FPS", "ClipInfo", "FrameRenderer",
    "check_size", "check_window", "dphi_label", "find_ffmpeg", "frame_times", "output_format",
    "render_clip", "render_trajectory", "sample_interval_for",
]
