"""The project's fixed colours: one colour per sleigh, the same in every figure and animation.

Sleigh 1 is red and sleigh 2 blue (the paper's two sleighs); further sleighs take matplotlib's
``tab10`` colours in order, skipping those two, and repeat after that.
"""

from __future__ import annotations

SLEIGH_COLORS: tuple[str, ...] = (
    "#d62728",  # sleigh 1: red
    "#1f77b4",  # sleigh 2: blue
    # the rest of tab10, in tab10 order (red and blue are taken above)
    "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
)

PLATFORM_COLOR = "#e8e4da"
"""Fill of the platform (a warm light grey, neutral next to the sleigh colours)."""

SPRING_COLOR = "#555555"
WALL_COLOR = "#333333"


def sleigh_color(i: int) -> str:
    """Colour of sleigh ``i`` (1-based, like the ``sleigh`` coordinate of a trajectory).

    Raises ``ValueError`` for ``i < 1``; colours repeat after ``len(SLEIGH_COLORS)`` sleighs.
    """
    if isinstance(i, bool) or int(i) != i or i < 1:
        raise ValueError(f"`i` must be a sleigh number >= 1, got {i!r}")
    return SLEIGH_COLORS[(int(i) - 1) % len(SLEIGH_COLORS)]
