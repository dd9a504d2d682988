"""Fig. 7: the platform's steady-state motion X(t), Y(t) for each dphi."""

from __future__ import annotations

import xarray as xr
from matplotlib.figure import Figure

from ._style import STEADY_SECONDS, dphi_label, panels, steady_window


def draw(traj: xr.Dataset, *, title: str = "", seconds: float = STEADY_SECONDS, fig=None,
         axes=None) -> Figure:
    """One panel per dphi of ``traj`` (dims dphi, time), the same vertical scale in all."""
    dphis = traj["dphi"].values
    own = axes is None  # (a caller's axes: their figure keeps its title)
    fig, axes = panels(len(dphis), 1, (11, 2.2 * len(dphis)), fig=fig, axes=axes, sharey=True)
    axes = axes[:, 0]
    for ax, d in zip(axes, dphis, strict=True):
        w = steady_window(traj.sel(dphi=d), seconds)
        t = w["time"].values
        ax.plot(t, w["X"], color="0.15", lw=1.2, label="X")
        ax.plot(t, w["Y"], color="0.55", lw=1.2, ls="--", label="Y")
        ax.set_ylabel("X, Y [m]")
        ax.set_xlabel("t [s]")
        ax.set_title(f"Δφ = {dphi_label(float(d))}", fontsize=10, loc="left")
    axes[0].legend(fontsize=8, loc="upper right", ncol=2)
    if own:
        fig.suptitle(f"Fig. 7: platform motion over the last {seconds:g} s" + title)
    return fig
