"""Fig. 4: sleigh outlines (body, centre of mass C, knife-edge contact P) drawn on the
steady-state paths at several instants, with the matching phase points on the limit cycles."""

from __future__ import annotations

import numpy as np
import xarray as xr
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from .. import analysis as A
from ._style import dphi_label, panels, sleigh_color


def outline(x: float, y: float, theta: float, b: float) -> np.ndarray:
    """Body polygon of a sleigh with centre of mass (x, y), heading theta; the contact P sits a
    distance b behind C on the body axis (velocity of C is u e1 + b omega e2)."""
    L = max(b, 0.2)
    w = 0.35 * L
    # body frame: from just behind P to a nose ahead of C
    pts = np.array([[-b - 0.15 * L, -w], [0.3 * L, -w], [0.6 * L, 0.0], [0.3 * L, w],
                    [-b - 0.15 * L, w]])
    c, s = np.cos(theta), np.sin(theta)
    return np.column_stack([x + c * pts[:, 0] - s * pts[:, 1], y + s * pts[:, 0] + c * pts[:, 1]])


def draw(traj: xr.Dataset, period: float, *, title: str = "", b: float = 1.0,
         n_instants: int = 4, fig=None, axes=None) -> Figure:
    """Rows: dphi of ``traj``. Left: the paths with the sleighs drawn at ``n_instants`` instants
    spaced (1 + 1/n_instants) periods apart, so that they are displaced along the path and fall
    at distinct phases of the cycle; right: the limit cycles with those phase points."""
    dphis = traj["dphi"].values
    own = axes is None  # (a caller's axes: their figure keeps its title)
    fig, axes = panels(len(dphis), 2, (12, 3.4 * len(dphis)), fig=fig, axes=axes,
                       **({} if axes is not None else {"width_ratios": [2, 1]}))
    step = (1.0 + 1.0 / n_instants) * period
    span = step * (n_instants - 1)
    for r, d in enumerate(dphis):
        ds = traj.sel(dphi=d)
        t = ds["time"].values
        w = ds.isel(time=np.flatnonzero(t >= t[-1] - span - 1e-9 * period))
        lc = A.last_periods(ds, period, 1)
        tw = w["time"].values
        picks = np.searchsorted(tw, tw[0] + step * np.arange(n_instants) - 1e-9 * period)
        picks = np.minimum(picks, tw.size - 1)
        ax, axc = axes[r]
        x0 = {s: float(w["x"].sel(sleigh=s)[0]) for s in w["sleigh"].values}
        y0 = {s: float(w["y"].sel(sleigh=s)[0]) for s in w["sleigh"].values}
        for s in w["sleigh"].values:
            c = sleigh_color(int(s))
            x = w["x"].sel(sleigh=s).values - x0[s]
            y = w["y"].sel(sleigh=s).values - y0[s]
            th = w["theta"].sel(sleigh=s).values
            ax.plot(x, y, color=c, lw=1, alpha=0.7)
            axc.plot(lc["u"].sel(sleigh=s), lc["omega"].sel(sleigh=s), color=c, lw=1)
            for j, k in enumerate(picks):
                alpha = 0.25 + 0.75 * (j + 1) / len(picks)
                ax.add_patch(Polygon(outline(x[k], y[k], th[k], b), closed=True, fill=False,
                                     ec=c, lw=1.2, alpha=alpha))
                ax.plot(x[k], y[k], "o", color=c, ms=4, alpha=alpha)  # C
                px, py = x[k] - b * np.cos(th[k]), y[k] - b * np.sin(th[k])
                ax.plot(px, py, "^", color="k", ms=4, alpha=alpha)  # P
                axc.plot(w["u"].sel(sleigh=s).values[k], w["omega"].sel(sleigh=s).values[k],
                         "o", color=c, ms=6, alpha=alpha, mec="k")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m] (from the start of the window)")
        ax.set_ylabel(f"Δφ = {dphi_label(float(d))}\ny [m]")
        axc.set_xlabel(r"$u_i$ [m/s]")
        axc.set_ylabel(r"$\omega_i$ [rad/s]")
        if r == 0:
            ax.set_title(f"sleighs at {n_instants} instants over the last {span:.3g} s "
                         "(● C, ▲ P; darker = later)", fontsize=10)
            axc.set_title("phase points on the limit cycles", fontsize=10)
    if own:
        fig.suptitle("Fig. 4" + title)
    return fig
