"""Basins of attraction over the initial headings ``(theta1(0), theta2(0))``.

Every grid point is one run of the ensemble engine; its final state is classified from the
summary over the last forcing periods:

``aligned`` / ``opposed``
    no heading drift and ``thetabar_2 - thetabar_1`` near 0 / pi;
``drift+`` / ``drift-``
    both headings drift together (a relative periodic orbit) with ``omegabar_1 > 0`` / ``< 0``;
``other``
    anything else (a transient not settled, or another attractor); ``failed``: the run failed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
import xarray as xr

from ..engine.ensemble import run_ensemble
from ..limits import MAX_TASKS, check_memory, check_tasks, check_tolerances
from ..params import System

CLASSES = ("aligned", "opposed", "drift+", "drift-", "other", "failed")
"""The final states a basins run is classified into (:func:`classify_row` returns an index into
this): ``aligned`` or ``opposed`` headings (no drift), ``drift+`` / ``drift-`` (both sleighs
turning at the same mean yaw rate, positive or negative), ``other``, and ``failed`` (stopped
early, or no finite averages)."""
CLASS_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#98df8a", "#7f7f7f", "#000000")
# memory per grid point (its System, summary row and dataset share): measured ~2.9 kB with
# tracemalloc on a 48 x 48 grid; the systems and rows of the whole grid are held at once
BYTES_PER_POINT = 4000


def classify_row(row: dict, heading_tol: float = 1e-3, drift_tol: float = 1e-6) -> int:
    """Index into :data:`CLASSES` for one ensemble summary row."""
    if row["status"] != "ok":
        return CLASSES.index("failed")
    hd = row["heading_difference"]
    w1, w2 = row["omegabar_1"], row["omegabar_2"]
    if not (math.isfinite(hd) and math.isfinite(w1)):
        return CLASSES.index("failed")
    if abs(w1) > drift_tol:
        if abs(w1 - w2) <= drift_tol:
            return CLASSES.index("drift+" if w1 > 0 else "drift-")
        return CLASSES.index("other")
    if abs(hd) <= heading_tol:
        return CLASSES.index("aligned")
    if abs(abs(hd) - math.pi) <= heading_tol:
        return CLASSES.index("opposed")
    return CLASSES.index("other")


def check_size(n_theta: int, n_x0: int = 1, max_tasks: int = MAX_TASKS) -> int:
    """The number of runs of a basins grid, or ``ValueError`` above the size limits (at most
    ``max_tasks`` runs, a memory estimate within half of this machine's); nothing allocated."""
    total = n_theta ** 2 * n_x0
    grid = f"the basins grid of `n_theta` = {n_theta:,} squared" + (
        f" x {n_x0} X0 values" if n_x0 > 1 else "")
    check_tasks(total, grid, max_tasks, advice="lower `n_theta`", unit="runs")
    check_memory(total * BYTES_PER_POINT, f"{grid} ({total:,} runs)", "lower `n_theta`")
    return total


def basins(system: System, n_theta: int = 32, *, X0: Sequence[float] | None = None,
           t_end: float = 1000.0, average_periods: int | None = None, rtol: float = 1e-10,
           atol: float = 1e-12, heading_tol: float = 1e-3, drift_tol: float = 1e-6,
           chunks: int = 8, threads: int | None = None,
           progress: Callable[[int, int], None] | None = None,
           max_tasks: int = MAX_TASKS) -> xr.Dataset:
    """Classify the final state on an ``n_theta x n_theta`` grid of initial headings.

    Parameters
    ----------
    system
        A two-sleigh system; its ``theta0`` (and ``X0`` when ``X0`` is given) are replaced.
    n_theta
        Grid points per heading over ``[0, 2 pi)``.
    X0
        Optional initial platform displacements (a third grid axis); default: the system's.
    t_end : float, default 1000
        Length of each run [s].
    average_periods : int or None, default None
        Forcing periods of each run's averages (``None``: as :func:`~sleighsync.run_ensemble`).
    rtol : float, default 1e-10
        Relative tolerance of the runs.
    atol : float, default 1e-12
        Absolute tolerance of the runs.
    heading_tol : float, default 1e-3
        Headings within this [rad] of 0 or pi are aligned or opposed (:func:`classify_row`).
    drift_tol : float, default 1e-6
        A mean yaw rate beyond this [rad/s] is drift.
    chunks : int, default 8
        The grid runs in this many ensemble batches, with ``progress(done, total)`` after each.
    threads : int or None, default None
        Threads of each batch (``None``: every core).
    progress : callable or None, default None
        Called as ``progress(done, total)``.
    max_tasks : int, default 10000000
        Refuse a grid of more points (:data:`~sleighsync.limits.MAX_TASKS`), and one whose
        memory estimate exceeds half of this machine's, before anything is allocated.

    Returns
    -------
    xarray.Dataset
        Over ``(X0, theta1, theta2)``: ``klass`` (index into :data:`CLASSES`; also
        comma-separated in ``attrs["classes"]``),
        ``heading_difference``, ``ubar_1``, ``ubar_2``, ``omegabar_1``, ``platform_amplitude``;
        attrs: the system's parameters, ``classes``, tolerances, ``t_end``.
    """
    if not isinstance(system, System) or system.n != 2:
        raise ValueError("`system` must be a System with two sleighs")
    system.require_periodic_forcing("`basins` (classified by drift per forcing period)")
    if isinstance(n_theta, bool) or int(n_theta) != n_theta or n_theta < 1:
        raise ValueError(f"`n_theta` must be an integer >= 1, got {n_theta!r}")
    x0s = np.array([system.platform.X0] if X0 is None else list(X0), dtype=float)
    if x0s.ndim != 1 or x0s.size == 0 or not np.all(np.isfinite(x0s)):
        raise ValueError("`X0` must hold finite displacements")
    check_tolerances(rtol, atol)
    check_size(int(n_theta), x0s.size, max_tasks)
    th = np.arange(int(n_theta)) * (2 * math.pi / n_theta)
    systems = []
    for x0 in x0s:
        pl = replace(system.platform, X0=float(x0))
        for t1 in th:
            for t2 in th:
                sl = (replace(system.sleighs[0], theta0=float(t1)),
                      replace(system.sleighs[1], theta0=float(t2)))
                systems.append(replace(system, sleighs=sl, platform=pl))
    total = len(systems)
    chunks = max(1, min(int(chunks), total))
    edges = np.linspace(0, total, chunks + 1).astype(int)
    rows: list[dict] = []
    for k in range(chunks):
        part = systems[edges[k]:edges[k + 1]]
        res = run_ensemble(part, t_end, average_periods=average_periods, rtol=rtol, atol=atol,
                           threads=threads, errors="ignore")  # classified: failed / other
        rows += [res.row(j) for j in range(len(part))]
        if progress is not None:
            progress(edges[k + 1], total)
    shape = (len(x0s), len(th), len(th))

    def field(name: str) -> np.ndarray:
        return np.array([r[name] for r in rows], dtype=float).reshape(shape)

    klass = np.array([classify_row(r, heading_tol, drift_tol) for r in rows]).reshape(shape)
    dims = ("X0", "theta1", "theta2")
    ds = xr.Dataset(
        {"klass": (dims, klass.astype(np.int8)),
         "heading_difference": (dims, field("heading_difference")),
         "ubar_1": (dims, field("ubar_1")), "ubar_2": (dims, field("ubar_2")),
         "omegabar_1": (dims, field("omegabar_1")),
         "platform_amplitude": (dims, field("platform_amplitude"))},
        coords={"X0": x0s, "theta1": th, "theta2": th},
    )
    for key, val in system.to_dict().items():
        if key not in ("theta0", "X0"):
            ds.attrs[key] = np.asarray(val) if isinstance(val, list) else val
    ds.attrs.update(classes=",".join(CLASSES), heading_tol=heading_tol, drift_tol=drift_tol,
                    t_end=float(t_end), dphi=system.dphi)
    return ds


def class_counts(ds: xr.Dataset) -> dict[str, int]:
    """Number of grid points per class."""
    k = ds["klass"].values.ravel()
    return {c: int(np.sum(k == i)) for i, c in enumerate(CLASSES) if np.any(k == i)}


def plot_basins(ds: xr.Dataset, path: str | None = None, *, ax=None):
    """Draw the class map of :func:`basins`, one panel per ``X0``: on ``ax`` (one axes, or a
    sequence of one per ``X0``) if given, else in a new figure (not pyplot's: nothing to close,
    the backend untouched); written to ``path`` (png, pdf, svg) if given.

    Returns the figure.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    nx0 = ds.sizes["X0"]
    own = ax is None
    if own:
        fig = Figure(figsize=(4.2 * nx0 + 1.6, 4.2))
        axes = np.asarray(fig.subplots(1, nx0, squeeze=False))
    else:
        axes = np.asarray(ax, dtype=object).reshape(1, -1)
        if axes.size != nx0:
            raise ValueError(f"`ax` must be {nx0} axes (one per X0), got {axes.size}")
        fig = axes[0, 0].figure
    cmap = ListedColormap(CLASS_COLORS)
    th = ds["theta1"].values
    step = th[1] - th[0] if len(th) > 1 else 2 * math.pi
    ext = (th[0] - step / 2, th[-1] + step / 2, th[0] - step / 2, th[-1] + step / 2)
    for j in range(nx0):
        ax = axes[0, j]
        k = ds["klass"].isel(X0=j).values.T  # rows: theta2, columns: theta1
        ax.imshow(k, origin="lower", extent=ext, cmap=cmap, vmin=-0.5,
                  vmax=len(CLASSES) - 0.5, interpolation="nearest")
        ax.set_xlabel(r"$\theta_1(0)$ [rad]")
        ax.set_ylabel(r"$\theta_2(0)$ [rad]")
        ax.set_title(f"X0 = {float(ds['X0'][j]):g} m")
    present = sorted(set(np.unique(ds["klass"].values).tolist()))
    handles = [Patch(color=CLASS_COLORS[i], label=CLASSES[i]) for i in present]
    what = (f"final state, dphi = {float(ds.attrs.get('dphi', 0.0)):.4f} rad, "
            f"t_end = {float(ds.attrs.get('t_end', 0.0)):g} s")
    if own:
        fig.legend(handles=handles, loc="center right")
        fig.suptitle(what)
        fig.tight_layout(rect=(0, 0, 1 - 1.4 / (4.2 * nx0 + 1.6), 1))
    else:
        axes[0, -1].legend(handles=handles, fontsize=7, loc="upper right")
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
