"""Shared figure helpers: the sleigh colours (from :mod:`sleighsync.style`), labels, windows."""

from __future__ import annotations

import math

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from ...style import SLEIGH_COLORS, sleigh_color

__all__ = ["SLEIGH_COLORS", "dphi_label", "new_figure", "sleigh_color", "steady_window"]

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
