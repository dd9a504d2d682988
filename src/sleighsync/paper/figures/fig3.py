"""Fig. 3: long-time behaviour for each dphi (rows): mean headings on the unit circle, u_i(t),
theta_i(t), the limit cycles in (u_i, omega_i) and the steady-state paths from the origin."""

from __future__ import annotations

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from .. import analysis as A
from ._style import STEADY_SECONDS, dphi_label, panels, sleigh_color, steady_window


def draw(traj: xr.Dataset, period: float, *, title: str = "",
         seconds: float = STEADY_SECONDS, fig=None, axes=None) -> Figure:
    """``traj``: trajectories with dims (dphi, time, sleigh), sampled a whole number of times
    per forcing ``period``. Returns a figure with len(dphi) x 5 panels."""
    dphis = traj["dphi"].values
    own = axes is None  # (a caller's axes: their figure keeps its title)
    fig, axes = panels(len(dphis), 5, (17, 2.9 * len(dphis)), fig=fig, axes=axes)
    n_avg = int(traj.attrs.get("average_periods", 1))
    circle = np.linspace(0, 2 * np.pi, 200)
    for r, d in enumerate(dphis):
        ds = traj.sel(dphi=d)
        w = steady_window(ds, seconds)
        t = w["time"].values
        lc = A.last_periods(ds, period, 1)
        thbar = A.period_average(ds, "theta", period, n_avg)
        ax = axes[r]
        ax[0].plot(np.cos(circle), np.sin(circle), color="0.7", lw=0.8)
        for s in ds["sleigh"].values:
            c = sleigh_color(int(s))
            a = thbar[int(s) - 1]
            ax[0].plot([0, np.cos(a)], [0, np.sin(a)], color=c, lw=1.5)
            ax[0].plot(np.cos(a), np.sin(a), "o", color=c, label=f"sleigh {s}")
            ax[1].plot(t, w["u"].sel(sleigh=s), color=c, lw=1)
            ax[2].plot(t, w["theta"].sel(sleigh=s), color=c, lw=1)
            ax[3].plot(lc["u"].sel(sleigh=s), lc["omega"].sel(sleigh=s), color=c, lw=1.2)
            x = w["x"].sel(sleigh=s).values
            y = w["y"].sel(sleigh=s).values
            ax[4].plot(x - x[0], y - y[0], color=c, lw=1)
        ax[0].set_aspect("equal")
        ax[0].set_xlim(-1.25, 1.25)
        ax[0].set_ylim(-1.25, 1.25)
        ax[0].set_xlabel(r"cos $\bar\theta_i$")
        ax[0].set_ylabel(f"Δφ = {dphi_label(float(d))}\n" + r"sin $\bar\theta_i$")
        ax[1].set_xlabel("t [s]")
        ax[1].set_ylabel(r"$u_i$ [m/s]")
        ax[2].set_xlabel("t [s]")
        ax[2].set_ylabel(r"$\theta_i$ [rad]")
        ax[3].set_xlabel(r"$u_i$ [m/s]")
        ax[3].set_ylabel(r"$\omega_i$ [rad/s]")
        ax[4].set_xlabel(r"$x_i - x_i(t_0)$ [m]")
        ax[4].set_ylabel(r"$y_i - y_i(t_0)$ [m]")
        ax[4].set_aspect("equal", adjustable="datalim")
        if r == 0:
            ax[0].legend(fontsize=7, loc="lower left")
            titles = ("mean headings", "forward speed", "heading", "limit cycles (last period)",
                      f"paths, last {seconds:g} s")
            for a, lab in zip(ax, titles, strict=True):
                a.set_title(lab, fontsize=10)
    if own:
        fig.suptitle("Fig. 3: long-time behaviour for four Δφ" + title)
    return fig
