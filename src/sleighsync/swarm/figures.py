"""The swarm study's figures: thin functions of the study table (:func:`.study.load_study`), each
taking ``ax=`` and returning the axes it drew on. Only settled runs are drawn; how many did not
settle is in each legend."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

SETTLED = ("formation", "opposed pairs", "clusters", "drifting")
"""The states with collective measures (:data:`.analysis.STATES`)."""


def _axes(ax: Any) -> Any:
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
    return ax


def _settled(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["state"].isin(SETTLED)]


def plot_vs_n(df: pd.DataFrame, column: str, *, ax: Any = None, scale: str | None = None,
              ylabel: str | None = None) -> Any:
    """``column`` (``R1``, ``R2``, ``formation_efficiency``, ...) against N per phase pattern:
    the median over the settled starts, with a band from the smallest to the largest; one
    scaling (``scale``, default the first in the table)."""
    ax = _axes(ax)
    scale = scale or str(df["scale"].iloc[0])
    sub = df[df["scale"] == scale]
    for pattern, g in sub.groupby("pattern", sort=False):
        s = _settled(g).groupby("n_sleighs")[column]
        if s.ngroups == 0:
            continue
        med = s.median()
        unsettled = int((~g["state"].isin(SETTLED)).sum())
        label = pattern + (f" ({unsettled} without a certified state)" if unsettled else "")
        (line,) = ax.plot(med.index, med.values, marker="o", label=label)
        ax.fill_between(med.index, s.min().values, s.max().values, color=line.get_color(),
                        alpha=0.15, linewidth=0)
    ax.set_xscale("log", base=2)
    ns = sorted(sub["n_sleighs"].unique())
    ax.set_xticks(ns, [str(n) for n in ns])
    ax.set_xlabel("number of sleighs N")
    ax.set_ylabel(ylabel or column)
    ax.set_title(f"platform {scale}")
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return ax


def plot_cluster_shares(df: pd.DataFrame, *, ax: Any = None, pattern: str | None = None,
                        scale: str | None = None) -> Any:
    """The share of starts that end in 1, 2, 3, ... clusters (and not settled) against N, as
    stacked bars, for one pattern and scaling (default: all patterns of the first scaling)."""
    import matplotlib

    ax = _axes(ax)
    scale = scale or str(df["scale"].iloc[0])
    sub = df[df["scale"] == scale]
    if pattern is not None:
        sub = sub[sub["pattern"] == pattern]
    kind = np.where(sub["state"].isin(SETTLED), sub["n_clusters"].fillna(-1).astype(int), -1)
    counts = pd.crosstab(sub["n_sleighs"], kind)
    shares = counts.div(counts.sum(axis=1), axis=0)
    x = np.arange(len(shares.index))
    bottom = np.zeros(len(x))
    cmap = matplotlib.colormaps["viridis"]
    kinds = [k for k in shares.columns if k > 0] + [k for k in shares.columns if k <= 0]
    top = max([k for k in kinds if k > 0], default=1)
    for k in kinds:
        color = "#bbbbbb" if k <= 0 else cmap((k - 1) / max(top - 1, 1))
        label = "no certified state" if k <= 0 else f"{k} cluster{'s' if k > 1 else ''}"
        ax.bar(x, shares[k].values, bottom=bottom, color=color, label=label)
        bottom += shares[k].values
    ax.set_xticks(x, [str(n) for n in shares.index])
    ax.set_xlabel("number of sleighs N")
    ax.set_ylabel("share of starts")
    ax.set_ylim(0, 1)
    ax.set_title(f"{pattern or 'all patterns'}, platform {scale}")
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return ax


def study_figure(df: pd.DataFrame, scale: str | None = None) -> Any:
    """The study on one page: R1, R2 and the formation efficiency against N per pattern, and
    the cluster counts against N; returns the figure."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(13, 8), layout="constrained")
    plot_vs_n(df, "R1", ax=axes[0, 0], scale=scale, ylabel="R1 = |mean exp(i θ̄)|")
    plot_vs_n(df, "R2", ax=axes[0, 1], scale=scale, ylabel="R2 = |mean exp(2i θ̄)|")
    plot_vs_n(df, "formation_efficiency", ax=axes[1, 0], scale=scale,
              ylabel="formation efficiency |Σv| / Σ|v|")
    plot_cluster_shares(df, ax=axes[1, 1], scale=scale)
    return fig
