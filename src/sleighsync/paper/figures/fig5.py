"""Fig. 5: (a) wrap(thetabar_1 - thetabar_2) and (b) ubar_1 - ubar_2 against dphi.

Rows whose steady-state certificate says their averages had not settled (``converged`` False:
near the stability boundaries, where the approach to the orbit takes thousands of seconds) are
drawn as red crosses, so a transient is never read as an answer."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .. import analysis as A
from ._style import panels

UNSETTLED_COLOR = "#d62728"


def draw(sweep: pd.DataFrame, *, title: str = "", fig=None, axes=None) -> Figure:
    """``sweep``: one row per (dphi, draw) with heading_difference, ubar_1, ubar_2 (the draw
    column named ``draw`` or, as a sweep store names it, ``<axis>_draw``), and
    ``converged``, when the rows carry the certificate). Draws on ``axes`` (two) or in ``fig``
    if given (:func:`~sleighsync.paper.figures._style.panels`); returns the figure."""
    ok = sweep[sweep["status"] == "ok"]
    own = axes is None  # (a caller's axes: their figure keeps its title)
    fig, ax = panels(1, 2, (11, 4.2), fig=fig, axes=axes)
    ax = ax[0]
    settled = ok["converged"].astype(bool).to_numpy() if "converged" in ok else \
        np.ones(len(ok), dtype=bool)
    d = ok["dphi"].to_numpy(float)
    hd = A.wrap_angle(-ok["heading_difference"].to_numpy(float))  # thetabar_1 - thetabar_2
    du = (ok["ubar_1"] - ok["ubar_2"]).to_numpy(float)
    # initial conditions: the reproduction's `draw` column, a sweep store's `<axis>_draw`,
    # else the rows per dphi
    draws = [c for c in ok.columns if c == "draw" or str(c).endswith("_draw")]
    n = int(ok[draws[0]].nunique()) if draws else \
        (int(round(len(ok) / ok["dphi"].nunique())) if len(ok) else 0)
    t_end = float(ok["t_reached"].max()) if "t_reached" in ok and len(ok) else float("nan")
    for a, v, lab in ((ax[0], hd, r"wrap($\bar\theta_1 - \bar\theta_2$) [rad]"),
                      (ax[1], du, r"$\bar u_1 - \bar u_2$ [m/s]")):
        a.plot(d[settled], v[settled], ".", ms=2.5, color="k", alpha=0.6,
               label="settled (certificate within 1e-8 m/s)")
        if (~settled).any():
            a.plot(d[~settled], v[~settled], "x", ms=3.5, mew=0.8, color=UNSETTLED_COLOR,
                   label=f"not settled at {t_end:g} s ({int((~settled).sum())} rows)")
        a.set_xlabel("Δφ [rad]")
        a.set_ylabel(lab)
        a.set_xlim(0, 2 * np.pi)
        a.set_xticks(np.arange(5) * np.pi / 2, ["0", "π/2", "π", "3π/2", "2π"])
        a.grid(alpha=0.3)
    if (~settled).any():
        ax[1].legend(fontsize=8, loc="lower right")
    ax[0].set_yticks([-np.pi, -np.pi / 2, 0, np.pi / 2, np.pi], ["-π", "-π/2", "0", "π/2", "π"])
    ax[0].set_title(f"(a) mean heading difference, {n} initial conditions", fontsize=10)
    ax[1].set_title("(b) mean speed difference", fontsize=10)
    if own:
        fig.suptitle("Fig. 5" + title)
    return fig
