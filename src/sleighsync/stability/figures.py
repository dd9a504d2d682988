"""Figures of the stability analysis: thin functions that draw on the axes they are given
(``ax=``; a new Figure without pyplot when none is) and return what they drew. They never
choose a matplotlib backend.

:func:`plot_branches` draws a one-parameter continuation; :func:`plot_atlas` the stability
atlas over (dphi, a second parameter).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

REGIME_COLORS = {"opposed": "#d62728", "aligned": "#1f77b4", "drifting": "#2ca02c",
                 "other": "#7f7f7f"}


def _axes(ax, n: int):
    if ax is not None:
        return ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 3.3 * n))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    return axes if n > 1 else axes[0]


def plot_branches(cont, ax=None) -> dict[str, Any]:
    """Largest non-symmetry |multiplier| (top) and heading difference (bottom) along every
    branch of a :class:`~sleighsync.stability.continuation.Continuation`, against the varied
    parameter; stable orbits solid, unstable dotted, boundaries as vertical lines.

    ``ax``: two axes (top, bottom), or None for a new figure. Returns
    ``{"axes": (top, bottom), "lines": [...], "boundaries": [...]}``.
    """
    a1, a2 = _axes(ax, 2)
    t = cont.table
    label = getattr(cont, "parameter", "dphi")
    lines, marks = [], []
    for b, part in t.groupby("branch"):
        part = part.sort_values("s")
        regime = str(part["regime"].iloc[len(part) // 2])
        color = REGIME_COLORS.get(regime, "k")
        x = part["value"].to_numpy(float)
        st = part["stable"].to_numpy(bool)
        for mask, ls in ((st, "-"), (~st, ":")):
            y1 = np.where(mask, part["max_modulus"].to_numpy(float), np.nan)
            y2 = np.where(mask, part["heading_difference"].to_numpy(float), np.nan)
            lab = f"branch {b} ({regime})" if ls == "-" or not st.any() else None
            lines += a1.plot(x, y1, ls, color=color, lw=1.2, label=lab)
            lines += a2.plot(x, y2, ls, color=color, lw=1.2)
    a1.axhline(1.0, color="k", lw=0.8)
    for bd in cont.boundaries:
        for a in (a1, a2):
            marks.append(a.axvline(bd.value, color="0.6", lw=0.6, ls="--"))
    a1.set_ylabel("largest non-symmetry |multiplier|")
    a1.set_yscale("log")
    a1.legend(fontsize=7)
    a2.set_ylabel(r"$\bar\theta_2 - \bar\theta_1$ [rad]")
    a2.set_xlabel(label)
    return {"axes": (a1, a2), "lines": lines, "boundaries": marks}


def _pi_ticks(ax) -> None:
    ax.set_xlim(0, 2 * math.pi)
    ax.set_xticks(np.arange(5) * math.pi / 2, ["0", "π/2", "π", "3π/2", "2π"])
