"""Figures of the stability analysis that are not a class map of initial headings (that one is
:func:`sleighsync.stability.basins.plot_basins`): thin, drawing on the caller's axes or a
figure of their own (never pyplot's, the backend untouched), returning the figure.

:func:`plot_branches` draws a continuation in one parameter; :func:`plot_atlas` the stability
atlas over (dphi, a second parameter).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

REGIME_COLORS = {"opposed": "#d62728", "aligned": "#1f77b4", "drifting": "#2ca02c",
                 "other": "#7f7f7f"}
GROUPS = ("none", "opposed only", "aligned only", "drifting", "bistable")
"""The colours of the atlas: which states are stable (``bistable``: two or more)."""
GROUP_COLORS = {"none": "#f0f0f0", "opposed only": "#f4a6a6", "aligned only": "#a6c8f4",
                "drifting": "#b5e0b0", "bistable": "#d9b8f0"}
MARKER_COLORS = {"none": "#909090", "opposed only": "#d62728", "aligned only": "#1f77b4",
                 "drifting": "#2ca02c", "bistable": "#9467bd"}
"""The overlay's markers: the map's hues, darker (a marker whose hue differs from the map's
under it is a disagreement)."""
NONPERIODIC_MARKERS = ({"marker": "x", "filled": True},
                       {"marker": "^", "filled": False},
                       {"marker": "D", "filled": False})
"""Markers of the overlay cells whose runs settle on no T-periodic orbit, in the order of
:data:`sleighsync.stability.atlas.NONPERIODIC`: chaotic (a cross), quasi-periodic (an open
triangle), subharmonic (an open diamond)."""
NONPERIODIC_LABELS = {"chaotic": "not periodic: chaotic\n(Lyapunov exponent > 0)",
                      "quasi-periodic": "not periodic: quasi-periodic\n(Lyapunov exponent 0)",
                      "subharmonic": "subharmonic: periodic after\n2 or more forcing periods"}


def _own_figure(figsize):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def plot_branches(cont: Any, path: str | None = None, *, ax: Any = None):
    """The branches of a :class:`~sleighsync.stability.continuation.Continuation` against the
    varied parameter: the largest non-symmetry Floquet multiplier's modulus (top) and the mean
    heading difference (bottom), stable orbits solid and unstable dotted (coloured by regime),
    the stability boundaries as dashed lines.

    ``ax``: two axes (top, bottom) to draw on; else a new figure. Written to ``path`` if
    given. Returns the figure.
    """
    if ax is None:
        fig = _own_figure((7.5, 6.5))
        a1, a2 = fig.subplots(2, 1, sharex=True)
    else:
        axes = np.asarray(ax, dtype=object).reshape(-1)
        if axes.size != 2:
            raise ValueError(f"`ax` must be two axes (multipliers, headings), got {axes.size}")
        a1, a2 = axes
        fig = a1.figure
    t = cont.table
    xcol = "value" if "value" in t else "dphi"
    for b, part in t.groupby("branch"):
        part = part.sort_values("s" if "s" in part else xcol)
        regime = str(part["regime"].iloc[len(part) // 2]) if "regime" in part else \
            str(part["heading_relation"].iloc[0])
        color = REGIME_COLORS.get(regime, "k")
        x = part[xcol].to_numpy(float)
        st = part["stable"].to_numpy(bool)
        for mask, ls in ((st, "-"), (~st, ":")):
            if not mask.any():
                continue
            y1 = np.where(mask, part["max_modulus"].to_numpy(float), np.nan)
            y2 = np.where(mask, part["heading_difference"].to_numpy(float), np.nan)
            lab = f"branch {b} ({regime})" if ls == "-" or not st.any() else None
            a1.plot(x, y1, ls, color=color, lw=1.2, label=lab)
            a2.plot(x, y2, ls, color=color, lw=1.2)
    a1.axhline(1.0, color="k", lw=0.8)
    for bd in cont.boundaries:
        v = bd.value if np.isfinite(getattr(bd, "value", np.nan)) else bd.dphi
        for a in (a1, a2):
            a.axvline(v, color="0.6", lw=0.6, ls="--")
    a1.set_ylabel("largest non-symmetry |multiplier|")
    a1.set_yscale("log")
    a1.legend(fontsize=7)
    a2.set_ylabel(r"$\bar\theta_2 - \bar\theta_1$ [rad]")
    label = getattr(cont, "parameter", "dphi")
    a2.set_xlabel(r"$\Delta\phi$ [rad]" if label == "dphi" else label)
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def group_of(regimes) -> str:
    """The atlas colour (:data:`GROUPS`) of a set of stable (or reached) regimes."""
    r = {x for x in regimes if x in ("opposed", "aligned", "drifting")}
    if len(r) > 1:
        return "bistable"
    if not r:
        return "none"
    (only,) = r
    return "drifting" if only == "drifting" else f"{only} only"


def atlas_groups(at: Any, dphi: np.ndarray) -> np.ndarray:
    """Indices into :data:`GROUPS` over ``(at.values, dphi)``: what the map shows."""
    from .atlas import CLASSES

    codes = at.class_map(dphi)
    lut = np.array([GROUPS.index(group_of(c.split("+"))) for c in CLASSES])
    return lut[codes]


def overlay_groups(at: Any) -> np.ndarray:
    """Indices into :data:`GROUPS` over the overlay's ``(value, dphi)`` cells: the regimes its
    converged runs reached (-1 where none converged)."""
    from .atlas import OVERLAY_CLASSES

    ov = at.overlay
    k = ov["klass"].to_numpy()
    conv = ov["converged"].to_numpy().astype(bool)
    out = np.full(k.shape[:2], -1, dtype=int)
    for i in range(k.shape[0]):
        for j in range(k.shape[1]):
            got = {OVERLAY_CLASSES[c] for c, ok in zip(k[i, j], conv[i, j], strict=True) if ok}
            if got:
                out[i, j] = GROUPS.index(group_of(got))
    return out


def plot_atlas(at: Any, path: str | None = None, *, ax: Any = None, n_dphi: int = 720,
               curves: bool = True, overlay: bool = True):
    """The stability atlas (:class:`~sleighsync.stability.atlas.Atlas`): a filled map over
    ``(dphi, parameter)`` coloured by which states are stable (:data:`GROUPS`: opposed only,
    aligned only, drifting, bistable, none), each row of the map one computed value; the
    located boundaries (black dots) and the traced boundary curves (black lines, dashed where
    the curve does not bound a stable state); the brute-force overlay (when computed) as
    markers coloured by the states its random starts reached (:data:`MARKER_COLORS`: the map's
    hues, darker), and where its runs did not converge and their Lyapunov exponent says the
    motion is not T-periodic, a cross (chaotic), an open triangle (quasi-periodic) or an open
    diamond (a subharmonic: periodic after 2 or more forcing periods).

    ``ax``: one axes to draw on; else a new figure. Written to ``path`` if given. Returns the
    figure.
    """
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if ax is None:
        fig = _own_figure((8.0, 5.5))
        ax = fig.subplots()
    fig = ax.figure
    vals = np.asarray(at.values, dtype=float)
    dphi = (np.arange(n_dphi) + 0.5) * (2 * math.pi / n_dphi)
    groups = atlas_groups(at, dphi)
    cmap = ListedColormap([GROUP_COLORS[g] for g in GROUPS])
    norm = BoundaryNorm(np.arange(len(GROUPS) + 1) - 0.5, len(GROUPS))
    d_edges = np.arange(n_dphi + 1) * (2 * math.pi / n_dphi)
    if len(vals) > 1:
        mid = 0.5 * (vals[1:] + vals[:-1])
        v_edges = np.concatenate([[vals[0] - (mid[0] - vals[0])], mid,
                                  [vals[-1] + (vals[-1] - mid[-1])]])
    else:
        v_edges = np.array([vals[0] - 0.5, vals[0] + 0.5])
    ax.pcolormesh(d_edges, v_edges, groups, cmap=cmap, norm=norm, shading="flat")
    handles = [Patch(facecolor=GROUP_COLORS[g], edgecolor="0.5", label=g) for g in GROUPS]
    b = at.boundaries
    if len(b):
        ax.plot(b["dphi"], b["value"], "k.", ms=3)
        handles.append(Line2D([], [], color="k", marker=".", ls="", label="boundary (row)"))
    c = getattr(at, "curves", None)
    if curves and c is not None and len(c):
        for _, part in c.groupby("curve"):
            part = part.sort_values("k")
            d = part["dphi"].to_numpy(float)
            v = part["value"].to_numpy(float)
            st = part["stability"].to_numpy(bool)
            ax.plot(np.where(st, d, np.nan), np.where(st, v, np.nan), "k-", lw=1.0)
            ax.plot(np.where(~st, d, np.nan), np.where(~st, v, np.nan), "k--", lw=0.6,
                    alpha=0.6)
        handles.append(Line2D([], [], color="k", lw=1.0, label="boundary curve"))
    ov = getattr(at, "overlay", None)
    if overlay and ov is not None:
        og = overlay_groups(at)
        od = np.asarray(ov["dphi"], dtype=float)
        ovals = np.asarray(ov["value"], dtype=float)
        I, J = np.nonzero(og >= 0)
        mcmap = ListedColormap([MARKER_COLORS[g] for g in GROUPS])
        ax.scatter(od[J], ovals[I], c=og[I, J], cmap=mcmap, norm=norm, s=10, marker="o",
                   edgecolors="k", linewidths=0.3, zorder=3)
        handles.append(Line2D([], [], color="0.5", marker="o", markeredgecolor="k", ls="",
                              label="ensemble: states reached\n(random starts; map hues)"))
        if "lyapunov_class" in ov:
            from .atlas import NONPERIODIC, nonperiodic_cells

            cells = nonperiodic_cells(at)
            for k, (name, mk) in enumerate(zip(NONPERIODIC, NONPERIODIC_MARKERS, strict=True)):
                I, J = np.nonzero(cells == k)
                if I.size:
                    face = "k" if mk["filled"] else "none"
                    ax.scatter(od[J], ovals[I], s=22 if name != "subharmonic" else 16,
                               zorder=4, marker=mk["marker"], linewidths=0.8,
                               **({"c": "k"} if mk["filled"] else
                                  {"facecolors": "none", "edgecolors": "k"}))
                    handles.append(Line2D([], [], ls="", label=NONPERIODIC_LABELS[name],
                                          marker=mk["marker"], color="k",
                                          markerfacecolor=face, markeredgecolor="k"))
    ax.set_xlim(0, 2 * math.pi)
    ax.set_ylim(v_edges[0], v_edges[-1])
    ax.set_xticks(np.arange(5) * math.pi / 2, ["0", "π/2", "π", "3π/2", "2π"])
    ax.set_xlabel(r"$\Delta\phi$ [rad]")
    unit = at.info.get("parameter_unit", "") if hasattr(at, "info") else ""
    ax.set_ylabel(at.parameter + (f" [{unit}]" if unit else ""))
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              borderaxespad=0.0)
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
