"""Analysis of trajectories and ensemble tables: period averages, circular statistics,
limit-cycle comparisons, synchronization classification and the figure-8 test.

Everything here is a pure function of arrays, xarray Datasets (as produced by
:func:`sleighsync.simulate.trajectory_dataset`) or pandas tables (as produced by
:meth:`sleighsync.EnsembleResult.table`, with the extra columns ``dphi``, ``draw``,
``theta0_1``, ``theta0_2`` added by :mod:`sleighsync.paper.reproduce`). Figures and the report
import this module, never the reverse.

Limit-cycle metrics need trajectories sampled at ``period / N`` with an even ``N`` so that time
shifts of whole samples (including half a period) are exact: interpolating would add an error of
order ``dt**2`` that swamps the integration accuracy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
import xarray as xr

from ..angles import TWO_PI, wrap_angle, wrap_half_turn  # noqa: F401 - part of this API


# ------------------------------------------------------------------------------------------------
# circular statistics
def circular_mean(angles, axis: int | None = None):
    """Mean direction ``arg(mean(exp(i a)))`` along ``axis``."""
    return np.angle(np.mean(np.exp(1j * np.asarray(angles, dtype=float)), axis=axis))


def circular_spread(angles, axis: int | None = None):
    """Largest angular distance of any angle from the circular mean (0 when all agree)."""
    a = np.asarray(angles, dtype=float)
    m = circular_mean(a, axis=axis)
    if axis is not None:
        m = np.expand_dims(m, axis)
    return np.max(np.abs(wrap_angle(a - m)), axis=axis)


# ------------------------------------------------------------------------------------------------
# windows and period averages of sampled trajectories
def samples_per_period(ds: xr.Dataset, period: float) -> int:
    """Samples per forcing period; raises ``ValueError`` unless the sampling divides the period."""
    t = ds["time"].values
    if t.size < 3:
        raise ValueError("`trajectory` must hold at least 3 samples")
    dt = float(t[1] - t[0])
    n = period / dt
    k = round(n)
    if k < 4 or abs(n - k) > 1e-6 * n:
        raise ValueError(f"`trajectory` sampling dt = {dt:g} s must divide the forcing period "
                         f"{period:g} s into a whole number (>= 4) of samples")
    return k


def last_periods(ds: xr.Dataset, period: float, n_periods: int) -> xr.Dataset:
    """The last ``n_periods`` whole forcing periods of ``ds`` (both end samples included)."""
    k = samples_per_period(ds, period)
    n = k * int(n_periods) + 1
    if n > ds.sizes["time"]:
        raise ValueError(f"`n_periods` = {n_periods} periods do not fit in the trajectory "
                         f"({(ds.sizes['time'] - 1) // k} whole periods)")
    return ds.isel(time=slice(ds.sizes["time"] - n, None))


def period_average(ds: xr.Dataset, name: str, period: float, n_periods: int) -> np.ndarray:
    """Average of variable ``name`` over the last ``n_periods`` whole periods (trapezoid rule).

    For a periodic signal sampled a whole number of times per period the trapezoid rule is
    spectrally accurate, so this is an independent check of the integrator's quadratures.
    """
    w = last_periods(ds, period, n_periods)[name].values
    avg = (0.5 * (w[0] + w[-1]) + w[1:-1].sum(axis=0)) / (w.shape[0] - 1)
    return np.atleast_1d(avg)


def periodicity_residual(ds: xr.Dataset, period: float, n_periods: int = 1) -> float:
    """max |(u, omega)(t) - (u, omega)(t - T)| over the last ``n_periods``: distance from a
    T-periodic orbit (transient left after the run plus integration error)."""
    k = samples_per_period(ds, period)
    w = last_periods(ds, period, n_periods + 1)
    out = 0.0
    for name in ("u", "omega"):
        v = w[name].values
        out = max(out, float(np.max(np.abs(v[k:] - v[:-k]))))
    return out


# ------------------------------------------------------------------------------------------------
# limit-cycle comparison
def cycle_distance(ds: xr.Dataset, period: float, shift: float, *, n_periods: int = 2,
                   sleighs: tuple[int, int] = (1, 2)) -> float:
    """max over the last ``n_periods`` of |(u_a, w_a)(t) - (u_b, w_b)(t + shift)| (max-norm).

    ``shift`` must be a whole number of samples. Sleigh b's samples are taken one period earlier
    (t + shift - T), which is the same point on a T-periodic orbit and stays inside the data.
    """
    k = samples_per_period(ds, period)
    j = shift / period * k
    s = round(j) % k
    if abs(j - round(j)) > 1e-6 * max(1.0, abs(j)):
        raise ValueError(f"`shift` = {shift:g} s is not a whole number of samples "
                         f"(dt = {period / k:g} s)")
    w = last_periods(ds, period, n_periods + 1)
    a, b = sleighs
    npts = k * n_periods + 1
    out = 0.0
    for name in ("u", "omega"):
        va = w[name].sel(sleigh=a).values[k:k + npts]
        vb = w[name].sel(sleigh=b).values[s:s + npts]
        out = max(out, float(np.max(np.abs(va - vb))))
    return out


def best_cycle_shift(ds: xr.Dataset, period: float, *, n_periods: int = 2,
                     sleighs: tuple[int, int] = (1, 2)) -> tuple[float, float]:
    """Smallest :func:`cycle_distance` over all sample shifts in one period.

    Returns ``(distance, shift / period)`` with the shift in [0, 1): 0 means in phase, 0.5 half
    a period (anti-phase). The distance is 0 when both sleighs trace the same closed curve in
    (u, omega), whatever the time lag.
    """
    k = samples_per_period(ds, period)
    w = last_periods(ds, period, n_periods + 1)
    a, b = sleighs
    npts = k * n_periods + 1
    ua = w["u"].sel(sleigh=a).values[k:k + npts]
    wa = w["omega"].sel(sleigh=a).values[k:k + npts]
    ub = w["u"].sel(sleigh=b).values
    wb = w["omega"].sel(sleigh=b).values
    idx = np.arange(k)[:, None] + np.arange(npts)[None, :]
    d = np.maximum(np.abs(ua[None, :] - ub[idx]).max(1), np.abs(wa[None, :] - wb[idx]).max(1))
    s = int(np.argmin(d))
    return float(d[s]), s / k


def phase_label(shift_fraction: float, tol: float = 1e-9) -> str:
    """'in phase', 'anti-phase' or the lag as a fraction of the period."""
    f = shift_fraction % 1.0
    if min(f, 1.0 - f) <= tol:
        return "in phase"
    if abs(f - 0.5) <= tol:
        return "anti-phase"
    return f"lag {f:.3f} T"


# ------------------------------------------------------------------------------------------------
# displacement and the figure-8 test
def displacement(ds: xr.Dataset, sleigh: int, t0: float, t1: float) -> float:
    """|r(t1) - r(t0)| of a sleigh's centre of mass between the samples nearest t0 and t1."""
    x = ds["x"].sel(sleigh=sleigh)
    y = ds["y"].sel(sleigh=sleigh)
    a = {"time": t0, "method": "nearest"}
    b = {"time": t1, "method": "nearest"}
    return float(math.hypot(float(x.sel(**b)) - float(x.sel(**a)),
                            float(y.sel(**b)) - float(y.sel(**a))))


@dataclass(frozen=True)
class FigureEight:
    """Result of :func:`figure_eight`: crossings of the closed (u, omega) curve over one period
    and the signed areas of the loops it splits into."""

    crossings: int
    loop_areas: tuple[float, ...]

    @property
    def is_figure_eight(self) -> bool:
        """One self-intersection and two loops traversed in opposite senses."""
        return (self.crossings == 1 and len(self.loop_areas) == 2
                and self.loop_areas[0] * self.loop_areas[1] < 0)


def _shoelace(x: np.ndarray, y: np.ndarray) -> float:
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _crossings(x: np.ndarray, y: np.ndarray) -> list[tuple[int, int, float, float]]:
    """Proper intersections of non-adjacent segments of the closed polyline (x, y)."""
    px, py = x[:-1], y[:-1]
    dx, dy = np.diff(x), np.diff(y)
    m = px.size
    i, j = np.triu_indices(m, k=2)
    keep = ~((i == 0) & (j == m - 1))  # first and last segments share the closing point
    i, j = i[keep], j[keep]
    den = dx[i] * dy[j] - dy[i] * dx[j]
    ok = np.abs(den) > 0
    i, j, den = i[ok], j[ok], den[ok]
    rx, ry = px[j] - px[i], py[j] - py[i]
    s = (rx * dy[j] - ry * dx[j]) / den
    r = (rx * dy[i] - ry * dx[i]) / den
    hit = (s > 0) & (s < 1) & (r > 0) & (r < 1)
    return [(int(a), int(b), float(sa), float(rb))
            for a, b, sa, rb in zip(i[hit], j[hit], s[hit], r[hit], strict=True)]


def figure_eight(u: np.ndarray, omega: np.ndarray) -> FigureEight:
    """Figure-8 test of one period of a cycle in the (u, omega) plane.

    The curve (first and last sample equal, or closed here) is scaled to unit range in each
    coordinate, its self-intersections counted; with exactly one, the curve splits there into
    two loops whose signed (shoelace) areas are returned. A figure-8 has one crossing and loops
    of opposite orientation; an ellipse has none; a curl-free closed curve with two crossings
    is not a figure-8.
    """
    u = np.asarray(u, dtype=float)
    w = np.asarray(omega, dtype=float)
    su = np.ptp(u) or 1.0
    sw = np.ptp(w) or 1.0
    x = (u - u.mean()) / su
    y = (w - w.mean()) / sw
    if x[0] != x[-1] or y[0] != y[-1]:
        x = np.append(x, x[0])
        y = np.append(y, y[0])
    hits = _crossings(x, y)
    if len(hits) != 1:
        return FigureEight(len(hits), ())
    i, j, s, _ = hits[0]
    cx = x[i] + s * (x[i + 1] - x[i])
    cy = y[i] + s * (y[i + 1] - y[i])
    lx = np.concatenate([[cx], x[i + 1:j + 1]])
    ly = np.concatenate([[cy], y[i + 1:j + 1]])
    ox = np.concatenate([[cx], x[j + 1:-1], x[:i + 1]])
    oy = np.concatenate([[cy], y[j + 1:-1], y[:i + 1]])
    return FigureEight(1, (_shoelace(lx, ly), _shoelace(ox, oy)))


def cycle_shape(ds: xr.Dataset, period: float, sleigh: int) -> FigureEight:
    """:func:`figure_eight` of the last forcing period of one sleigh's (u, omega)."""
    w = last_periods(ds, period, 1)
    return figure_eight(w["u"].sel(sleigh=sleigh).values, w["omega"].sel(sleigh=sleigh).values)


# ------------------------------------------------------------------------------------------------
# ensemble tables: sweeps over dphi and initial headings
def sweep_statistics(table: pd.DataFrame, tol_angle: float) -> pd.DataFrame:
    """One row per ``dphi`` of a sweep table (columns ``dphi``, ``heading_difference``,
    ``ubar_1``, ``ubar_2``, ``platform_amplitude``, ``status``).

    Columns: ``n`` draws, ``n_ok``, ``hd_mean`` (circular mean of wrap(thetabar_2 - thetabar_1)),
    ``hd_spread`` (largest distance of a draw from it), ``locked`` (``hd_spread <= tol_angle``
    and every run ok: the heading difference does not depend on the initial headings),
    ``du_median``, ``du_min``, ``du_max`` (ubar_1 - ubar_2), ``amp_median``, ``amp_max``.
    """
    rows = []
    for dphi, g in table.groupby("dphi", sort=True):
        ok = g[g["status"] == "ok"]
        hd = ok["heading_difference"].to_numpy(float)
        du = (ok["ubar_1"] - ok["ubar_2"]).to_numpy(float)
        amp = ok["platform_amplitude"].to_numpy(float)
        spread = float(circular_spread(hd)) if hd.size else math.nan
        rows.append({
            "dphi": float(dphi), "n": len(g), "n_ok": len(ok),
            "hd_mean": float(circular_mean(hd)) if hd.size else math.nan, "hd_spread": spread,
            "locked": bool(len(ok) == len(g) and hd.size and spread <= tol_angle),
            "du_median": float(np.median(du)) if du.size else math.nan,
            "du_min": float(du.min()) if du.size else math.nan,
            "du_max": float(du.max()) if du.size else math.nan,
            "amp_median": float(np.median(amp)) if amp.size else math.nan,
            "amp_max": float(amp.max()) if amp.size else math.nan,
        })
    return pd.DataFrame(rows)


def lock_boundaries(stats: pd.DataFrame) -> tuple[float, float]:
    """Edges of the locked band around dphi = 0 (mod 2 pi) of :func:`sweep_statistics`.

    Returns ``(upper, lower)``: ``upper`` is the largest grid dphi such that every grid point in
    [0, upper] is locked, ``lower`` the smallest such that every point in [lower, 2 pi) is locked
    (``nan`` if dphi = 0 itself is not locked).
    """
    s = stats.sort_values("dphi")
    d = s["dphi"].to_numpy(float)
    lk = s["locked"].to_numpy(bool)
    if d.size == 0 or d[0] > 1e-12 or not lk[0]:
        return math.nan, math.nan
    if lk.all():
        return float(d[-1]), float(d[0])
    up = int(np.argmin(lk)) - 1  # last index of the leading run of locked points
    lo = d.size - int(np.argmin(lk[::-1]))  # first index of the trailing run (size: none)
    return float(d[up]), float(d[lo]) if lo < d.size else TWO_PI


def mean_heading_offset(table: pd.DataFrame) -> np.ndarray:
    """(thetabar_1 + thetabar_2)/2 - (theta1(0) + theta2(0))/2 of each row, wrapped to
    (-pi/2, pi/2] (the half-sum of two angles is defined modulo pi)."""
    a = 0.5 * (table["thetabar_1"] + table["thetabar_2"])
    b = 0.5 * (table["theta0_1"] + table["theta0_2"])
    return wrap_half_turn((a - b).to_numpy(float))


def monotone_fraction(x: np.ndarray, y: np.ndarray, sign: int = -1) -> float:
    """Fraction of consecutive steps of y(x) (sorted by x) with the given sign (-1 decreasing)."""
    o = np.argsort(x)
    dy = np.diff(np.asarray(y, dtype=float)[o])
    if dy.size == 0:
        return math.nan
    return float(np.mean(np.sign(dy) == sign))
