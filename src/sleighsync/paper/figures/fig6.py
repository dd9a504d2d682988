"""Fig. 6: at dphi = pi, (a) thetabar_1, thetabar_2 against the mean initial heading and
(b) the mean heading minus the mean initial heading for every initial condition."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .. import analysis as A
from ._style import panels, sleigh_color


def draw(sweep: pd.DataFrame, *, dphi: float = math.pi, title: str = "", fig=None,
         axes=None) -> Figure:
    """``sweep`` rows at ``dphi`` (columns thetabar_i, theta0_i) give the points."""
    r = sweep[np.isclose(sweep["dphi"], dphi, atol=1e-12, rtol=0)]
    r = r[r["status"] == "ok"]
    if r.empty:
        raise ValueError(f"the sweep has no successful rows at dphi = {dphi:g}")
    m0 = 0.5 * (r["theta0_1"] + r["theta0_2"]).to_numpy(float)
    own = axes is None  # (a caller's axes: their figure keeps its title)
    fig, ax = panels(1, 2, (11, 4.2), fig=fig, axes=axes)
    ax = ax[0]
    for s in (1, 2):
        # the nearest representative modulo 2 pi, so a whole turn does not hide agreement
        th = m0 + A.wrap_angle(r[f"thetabar_{s}"].to_numpy(float) - m0)
        ax[0].plot(m0, th, "o" if s == 1 else "x", color=sleigh_color(s), ms=6 if s == 1 else 7,
                   mfc="none" if s == 1 else None, label=rf"$\bar\theta_{s}$")
    lim = np.array([0, 2 * np.pi])
    ax[0].plot(lim, lim, color="0.6", lw=0.8, label="y = x")
    ax[0].set_xlabel(r"$\frac{1}{2}(\theta_1(0) + \theta_2(0))$ [rad]")
    ax[0].set_ylabel(r"$\bar\theta_i$ (mod 2π, nearest) [rad]")
    ax[0].legend(fontsize=8)
    ax[0].set_title(f"(a) mean headings at Δφ = π, {len(r)} initial conditions", fontsize=10)
    off = A.mean_heading_offset(r)
    ax[1].plot(m0, off, "o", color="k", ms=4)
    ax[1].axhline(0, color="0.6", lw=0.8)
    ax[1].set_xlabel(r"$\frac{1}{2}(\theta_1(0) + \theta_2(0))$ [rad]")
    ax[1].set_ylabel(r"$\frac{1}{2}(\bar\theta_1 + \bar\theta_2) - "
                     r"\frac{1}{2}(\theta_1(0) + \theta_2(0))$ [rad]")
    ax[1].set_title("(b) mean heading minus mean initial heading (mod π)", fontsize=10)
    if own:
        fig.suptitle("Fig. 6" + title)
    return fig
