"""Figures of the stability analysis that are not a class map (that one is
:func:`sleighsync.stability.basins.plot_basins`): thin, drawing on the caller's axes or a
figure of their own (never pyplot's, the backend untouched), returning what they drew."""

from __future__ import annotations

from typing import Any

import numpy as np


def plot_branches(cont: Any, path: str | None = None, *, ax: Any = None):
    """The branches of a :func:`~sleighsync.stability.continuation.continue_dphi` result:
    the largest non-symmetry Floquet multiplier's modulus (top) and the mean heading
    difference (bottom) against dphi, the stability boundaries as dashed lines.

    ``ax``: two axes (top, bottom) to draw on; else a new figure. Written to ``path`` if
    given. Returns the figure.
    """
    from matplotlib.figure import Figure

    if ax is None:
        fig = Figure(figsize=(7.5, 6.5), layout="constrained")
        a1, a2 = fig.subplots(2, 1, sharex=True)
    else:
        axes = np.asarray(ax, dtype=object).reshape(-1)
        if axes.size != 2:
            raise ValueError(f"`ax` must be two axes (multipliers, headings), got {axes.size}")
        a1, a2 = axes
        fig = a1.figure
    t = cont.table
    for b, part in t.groupby("branch"):
        part = part.sort_values("dphi")
        rel = part["heading_relation"].iloc[0]
        a1.plot(part["dphi"], part["max_modulus"], ".-", ms=3, label=f"branch {b} ({rel})")
        a2.plot(part["dphi"], part["heading_difference"], ".", ms=3)
    a1.axhline(1.0, color="k", lw=0.8)
    for bd in cont.boundaries:
        for a in (a1, a2):
            a.axvline(bd.dphi, color="0.6", lw=0.6, ls="--")
    a1.set_ylabel("largest non-symmetry |multiplier|")
    a1.set_yscale("log")
    a1.legend(fontsize=8)
    a2.set_ylabel(r"$\bar\theta_2 - \bar\theta_1$ [rad]")
    a2.set_xlabel(r"$\Delta\phi$ [rad]")
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
