"""One module per paper figure. Each ``draw(...)`` takes data (tables or Datasets from
:mod:`sleighsync.paper.reproduce`) and returns a matplotlib Figure; they import
:mod:`sleighsync.paper.analysis`, never the reverse.

=======  ======================================================  ==========
figure   content                                                 panels
=======  ======================================================  ==========
fig3     per dphi: mean headings, u(t), theta(t), (u, w), paths  4 x 5
fig4     sleigh outlines on the paths and phase points on cycles  4 x 2
fig5     (a) thetabar_1 - thetabar_2, (b) ubar_1 - ubar_2 vs dphi  2
fig6     mean heading vs mean initial heading at dphi = pi        2
fig7     platform X(t), Y(t) per dphi                             4
=======  ======================================================  ==========
"""

from __future__ import annotations

from matplotlib.figure import Figure

from . import fig3, fig4, fig5, fig6, fig7

PANELS = {"fig3": 20, "fig4": 8, "fig5": 2, "fig6": 2, "fig7": 4}


def draw(name: str, data, *, fig=None, axes=None) -> Figure:
    """Draw figure ``name`` from one equation set's
    :class:`~sleighsync.paper.reproduce.ModelData`, in ``fig`` or on ``axes`` if given (as
    every ``figN.draw``); returns the figure. Nothing touches the matplotlib backend."""
    title = f" ({data.model} equations)"
    kw = {"title": title, "fig": fig, "axes": axes}
    if name == "fig3":
        return fig3.draw(data.traj, data.period, **kw)
    if name == "fig4":
        return fig4.draw(data.traj, data.period, **kw)
    if name == "fig5":
        return fig5.draw(data.sweep, **kw)
    if name == "fig6":
        return fig6.draw(data.sweep, **kw)
    if name == "fig7":
        return fig7.draw(data.traj, **kw)
    raise ValueError(f"`figure` must be one of {', '.join(PANELS)}; got {name!r}")
