"""Animations of the sleighs on the platform (``.mp4``, ``.gif``, ``.html``): see :mod:`.clip`."""

from .clip import (  # noqa: F401 - the room's public names
    ARROW_LENGTH,
    DEFAULT_FPS,
    DEFAULT_SIZE,
    DEFAULT_T_END,
    DEFAULT_TRAIL,
    DEFAULT_WINDOW,
    FORMATS,
    MAX_FRAMES,
    MAX_GIF_FPS,
    ClipInfo,
    FrameRenderer,
    check_size,
    check_window,
    dphi_label,
    find_ffmpeg,
    frame_times,
    output_format,
    render_clip,
    render_trajectory,
    sample_interval_for,
)
