"""Fig. 7: the platform's steady-state motion X(t), Y(t) for each dphi."""

from __future__ import annotations

import xarray as xr
from matplotlib.figure import Figure

from ._style import STEADY_SECONDS, dphi_label, new_figure, steady_window


def draw(traj: xr.Dataset, *, title: str = "", seconds: float = STEADY_SECONDS) -> Figure:
    """One panel per dphi of ``traj`` (dims dphi, time), the same vertical scale in all."""
    dphis = traj["dphi"].values
    fig = new_figure(11, 2.2 * len(dphis))
    axes = fig.subplots(len(dphis), 1, squeeze=False, sharey=True)[:, 0]
    for ax, d in zip(axes, dphis, strict=True):
        w = steady_window(traj.sel(dphi=d), seconds)
        t = w["time"].values
        ax.plot(t, w["X"], color="0.15", lw=1.2, label="X")
        ax.plot(t, w["Y"], color="0.55", lw=1.2, ls="--", label="Y")
        ax.set_ylabel("X, Y [m]")
        ax.set_xlabel("t [s]")
        ax.set_title(f"Δφ = {dphi_label(float(d))}", fontsize=10, loc="left")
    axes[0].legend(fontsize=8, loc="upper right", ncol=2)
    fig.suptitle(f"Fig. 7: platform motion over the last {seconds:g} s" + title)
    return fig
