"""Phase measures of long runs: phase-locking value and Kuramoto order parameter.

The oscillation phase of sleigh ``i`` is the angle of the analytic signal (Hilbert transform)
of ``omega_i(t)`` (or ``u_i``) minus its mean. ``omega`` is the default: it oscillates at the
forcing frequency, whereas ``u`` traces the figure-8 limit cycle at twice that frequency, so a
half-period shift of the sleighs (anti-phase) is invisible in ``u``.

* Phase-locking value of sleighs ``a, b``: ``PLV = |< exp(i (phi_b - phi_a)) >|`` over a window
  (1: locked at a constant offset, whatever the offset; near 0: drifting phases).
* Kuramoto order parameter: ``R(t) = |(1/N) sum_k exp(i phi_k(t))|`` (1: all in phase; 0 for
  two sleighs in anti-phase).

Both come as a time series (sliding window / instantaneous) and a final value (the last window).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import xarray as xr
from scipy.signal import hilbert

DEFAULT_WINDOW_PERIODS = 10


@dataclass(frozen=True)
class PhaseMeasure:
    """A phase measure as a time series and its value over the final window."""

    series: xr.DataArray
    final: float
    mean_phase_difference: float | None = None  # for the PLV: the locked offset (rad)


def _omega_forcing(ds: xr.Dataset) -> float:
    if "Omega" not in ds.attrs:
        raise ValueError("the trajectory Dataset has no `Omega` attribute (the forcing "
                         "frequency); pass `window` in seconds")
    return float(ds.attrs["Omega"])


def oscillation_phase(ds: xr.Dataset, variable: str = "omega", trim_periods: float = 2.0
                      ) -> xr.DataArray:
    """Unwrapped phase of every sleigh's oscillation, over ``(time, sleigh)``.

    The first and last ``trim_periods`` forcing periods are dropped (the Hilbert transform's
    edge effects).
    """
    if variable not in ("omega", "u"):
        raise ValueError(f"`variable` must be 'omega' or 'u', got {variable!r}")
    if variable not in ds or "time" not in ds.dims:
        raise ValueError(f"the Dataset needs `{variable}` over (time, sleigh)")
    t = ds["time"].values
    if len(t) < 8:
        raise ValueError(f"the trajectory has {len(t)} samples; at least 8 are needed")
    x = ds[variable].transpose("time", "sleigh").values
    z = hilbert(x - x.mean(axis=0), axis=0)
    ph = np.unwrap(np.angle(z), axis=0)
    da = xr.DataArray(ph, coords={"time": t, "sleigh": ds["sleigh"].values},
                      dims=("time", "sleigh"), name="phase", attrs={"units": "rad"})
    if trim_periods > 0 and "Omega" in ds.attrs:
        edge = trim_periods * 2 * math.pi / _omega_forcing(ds)
        keep = (t >= t[0] + edge) & (t <= t[-1] - edge)
        if keep.sum() >= 8:
            da = da.isel(time=np.flatnonzero(keep))
    return da


def _window_samples(ds: xr.Dataset, t: np.ndarray, window: float | None) -> int:
    if window is None:
        window = DEFAULT_WINDOW_PERIODS * 2 * math.pi / _omega_forcing(ds)
    if not (math.isfinite(window) and window > 0):
        raise ValueError(f"`window` must be a positive duration [s], got {window!r}")
    dt = float(np.median(np.diff(t)))
    w = max(1, round(window / dt))
    if w > len(t):
        raise ValueError(f"`window` = {window:g} s is longer than the usable trajectory "
                         f"({t[-1] - t[0]:g} s)")
    return w


def _moving_mean(z: np.ndarray, w: int) -> np.ndarray:
    c = np.concatenate([[0], np.cumsum(z)])
    return (c[w:] - c[:-w]) / w


def phase_locking(ds: xr.Dataset, pair: tuple[int, int] = (1, 2), *, variable: str = "omega",
                  window: float | None = None) -> PhaseMeasure:
    """Phase-locking value of two sleighs (1-based numbers) over sliding windows.

    ``window`` [s] defaults to 10 forcing periods; the series is stamped at each window's end,
    ``final`` is the PLV of the last window and ``mean_phase_difference`` its mean offset
    ``phi_b - phi_a`` in (-pi, pi].
    """
    ph = oscillation_phase(ds, variable)
    a, b = pair
    sl = list(ph["sleigh"].values)
    for k in (a, b):
        if k not in sl:
            raise ValueError(f"`pair`: no sleigh {k}; the trajectory has sleighs {sl}")
    t = ph["time"].values
    w = _window_samples(ds, t, window)
    e = np.exp(1j * (ph.sel(sleigh=b).values - ph.sel(sleigh=a).values))
    m = _moving_mean(e, w)
    series = xr.DataArray(np.abs(m), coords={"time": t[w - 1:]}, dims="time",
                          name="phase_locking_value")
    return PhaseMeasure(series, float(np.abs(m[-1])), float(np.angle(m[-1])))


def kuramoto(ds: xr.Dataset, *, variable: str = "omega",
             window: float | None = None) -> PhaseMeasure:
    """Kuramoto order parameter ``R(t)`` of all sleighs; ``final`` = mean R over the last window."""
    ph = oscillation_phase(ds, variable)
    t = ph["time"].values
    w = _window_samples(ds, t, window)
    R = np.abs(np.exp(1j * ph.values).mean(axis=1))
    series = xr.DataArray(R, coords={"time": t}, dims="time", name="kuramoto_order")
    return PhaseMeasure(series, float(R[-w:].mean()))
