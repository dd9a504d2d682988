"""Shared figure helpers: the sleigh colours (from :mod:`sleighsync.style`), labels, windows."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from ...style import SLEIGH_COLORS, sleigh_color

__all__ = ["SLEIGH_COLORS", "dphi_label", "new_figure", "panels", "sleigh_color",
           "steady_window"]

STEADY_SECONDS = 40.0  # the paper's steady-state window (Fig. 3, last column)


def dphi_label(d: float) -> str:
    """'0', 'pi/2', 'pi', '3pi/2' for the quarters, else the value in degrees."""
    q = d / (0.5 * math.pi)
    names = {0: "0", 1: "π/2", 2: "π", 3: "3π/2"}
    if abs(q - round(q)) < 1e-9 and round(q) in names:
        return names[round(q)]
    return f"{math.degrees(d):.1f}°"


def steady_window(ds: xr.Dataset, seconds: float = STEADY_SECONDS) -> xr.Dataset:
    """The last ``seconds`` of a trajectory."""
    t = ds["time"].values
    return ds.isel(time=np.flatnonzero(t >= t[-1] - seconds))


def new_figure(width: float, height: float) -> Figure:
    """A figure not registered with pyplot (no global state, nothing to close)."""
    return Figure(figsize=(width, height), layout="constrained")


def panels(nrows: int, ncols: int, size: tuple[float, float], *, fig: Any = None,
           axes: Any = None, **subplots: Any) -> tuple[Any, np.ndarray]:
    """The figure and the ``(nrows, ncols)`` array of axes a figure function draws on.

    ``axes``: axes of the caller's (any array-like of that many, e.g. from
    ``plt.subplots``); ``fig``: a Figure or SubFigure to make them in; neither: a new
    :func:`new_figure` of ``size`` inches. The backend is never touched.
    """
    if axes is not None:
        if fig is not None:
            raise ValueError("give `fig` or `axes`, not both")
        arr = np.asarray(axes, dtype=object).reshape(-1)
        if arr.size != nrows * ncols:
            raise ValueError(f"`axes` must hold {nrows} x {ncols} = {nrows * ncols} axes, "
                             f"got {arr.size}")
        return arr[0].figure, arr.reshape(nrows, ncols)
    if fig is None:
        fig = new_figure(*size)
    elif not hasattr(fig, "subplots"):
        raise TypeError(f"`fig` must be a matplotlib Figure or SubFigure, got "
                        f"{type(fig).__name__}")
    return fig, np.asarray(fig.subplots(nrows, ncols, squeeze=False, **subplots))
