"""The stability atlas: where each synchronized state is stable, over ``dphi`` and a second
parameter.

For every value of the second parameter (``vary``: any name of :mod:`.parameter` but
``dphi``) the branches of periodic orbits are continued in ``dphi`` over ``[0, 2 pi]``
(:func:`~sleighsync.stability.continuation.continue_dphi`: seeds at the four quarters,
pseudo-arclength, every boundary located, drifting branches started at the pitchforks), and
the stable intervals of each regime (opposed, aligned, drifting headings) are kept. The rows
run in parallel processes.

Two checks come with it:

* the boundary *curves* (:mod:`.curves`): each boundary continued as a curve in
  ``(dphi, vary)`` through the condition that defines it (a multiplier on the unit circle),
  from one row to the next; the grid's boundaries must lie on them;
* a brute-force *overlay*: a coarse ensemble of long runs from random initial headings on a
  grid of ``(vary, dphi)``, each final state classified (opposed / aligned / drifting /
  other), compared cell by cell with the regimes the continuation calls stable.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

from ..defaults import DEFAULT_OVERLAY_DPHI, DEFAULT_OVERLAY_DRAWS
from ..limits import MAX_LIST, MAX_TASKS, check_count, check_memory, check_tasks, check_workers
from ..params import System, build_system
from .basins import BYTES_PER_POINT
from .continuation import DEFAULT_STARTS, DEFAULT_WIDTH, continue_dphi
from .lyapunov import DEFAULT_LYAP_T_END
from .overlay import (  # noqa: F401 - the overlay's names, also importable from here
    LYAPUNOV_CLASSES,
    NONPERIODIC,
    OVERLAY_CLASSES,
    _check_lyapunov_t_end,
    classify_run,
    compare_overlay,
    nonperiodic_cells,
    nonperiodic_summary,
    nonperiodic_text,
    overlay,
    run_kinds,
)
from .parameter import Parameter, parameter

REGIMES = ("opposed", "aligned", "drifting")
"""The states the atlas maps: headings locked opposite, locked equal, turning together."""
CLASSES = ("none", "opposed", "aligned", "drifting", "opposed+aligned", "opposed+drifting",
           "aligned+drifting", "opposed+aligned+drifting")
"""Codes of the map: which regimes are stable at a point (``none``: no stable periodic orbit
found)."""
CLASS_GROUPS = {"none": "none", "opposed": "opposed only", "aligned": "aligned only",
                "drifting": "drifting", "opposed+aligned": "bistable",
                "opposed+drifting": "bistable", "aligned+drifting": "bistable",
                "opposed+aligned+drifting": "bistable"}
"""The four colours of the picture (and none): opposed only, aligned only, drifting (only),
bistable (two or more)."""
ZERO_WIDTH = 1e-9
"""A stable interval narrower than this [rad] is a point (a branch end on a pitchfork), not a
stable state: :meth:`Atlas.regimes_at` leaves it out."""
DEFAULT_SPAN = (0.0, 2 * math.pi)


def check_pair(system: System, what: str, name: str = "`n_sleighs` =") -> None:
    """``ValueError`` unless ``system`` has exactly two sleighs: the atlas's classes (opposed,
    aligned, drifting) and its overlay describe the heading difference of one pair, and for
    more sleighs they would describe sleighs 1 and 2 only while the rest do what they like."""
    if system.n != 2:
        raise ValueError(f"{what} needs exactly two sleighs (its states opposed, aligned and "
                         f"drifting are those of one pair's heading difference), got "
                         f"{name} {system.n}")


def class_code(stable: set[str] | frozenset[str]) -> int:
    """Index into :data:`CLASSES` of a set of stable regimes."""
    key = "+".join(r for r in REGIMES if r in stable) or "none"
    return CLASSES.index(key)


def parse_range(text: str) -> tuple[str, np.ndarray]:
    """``NAME=START:STOP:NUM`` -> (NAME, NUM values from START to STOP inclusive).

    ``ValueError`` naming the input when it is malformed or empty (NUM < 2, STOP < START, or
    a zero-width range) or NUM exceeds :data:`~sleighsync.limits.MAX_LIST`."""
    name, start, stop, num = split_range(text)
    return name, grid_values(start, stop, num, name)


def split_range(text: str) -> tuple[str, float, float, int]:
    """``NAME=START:STOP:NUM`` -> ``(NAME, START, STOP, NUM)``, checked as :func:`parse_range`
    checks it, but with no values made: a caller can check the size of what NUM values would
    cost first."""
    from ..expressions import NumberError, parse_number

    if not isinstance(text, str) or "=" not in text:
        raise ValueError(f"--vary expects NAME=START:STOP:NUM, got {text!r}")
    name, rng = (x.strip() for x in text.split("=", 1))
    parts = rng.split(":")
    if len(parts) != 3:
        raise ValueError(f"--vary {name}=...: the range must be START:STOP:NUM, got {rng!r}")
    try:
        start, stop = parse_number(parts[0]), parse_number(parts[1])
    except NumberError as exc:
        raise ValueError(f"--vary {name}=...: START and STOP must be numbers ({exc})") from None
    try:
        num = int(parts[2])
    except ValueError:
        raise ValueError(f"--vary {name}=...: NUM must be an integer, got {parts[2]!r}") \
            from None
    if num < 2:
        raise ValueError(f"--vary {name}=...: NUM must be >= 2 (an atlas spans a range; for "
                         f"one value use `sleighsync continue`), got {num}")
    check_count(num, f"NUM of --vary {name}", MAX_LIST, low=2,
                what="sleighsync.limits.MAX_LIST")
    _check_ends(start, stop, num, name)
    return name, start, stop, num


def grid_values(start: float, stop: float, num: int, name: str = "vary") -> np.ndarray:
    """``num`` values from ``start`` to ``stop``; ``ValueError`` for an empty range or ``num``
    above :data:`~sleighsync.limits.MAX_LIST` (checked before anything is allocated)."""
    num = check_count(num, f"the number of values of {name}", MAX_LIST, low=1,
                      what="sleighsync.limits.MAX_LIST")
    _check_ends(start, stop, num, name)
    return np.linspace(start, stop, num) if num > 1 else np.array([start])


def _check_ends(start: float, stop: float, num: int, name: str) -> None:
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise ValueError(f"the range of {name} must be finite, got {start:g}:{stop:g}")
    if num < 1:
        raise ValueError(f"the range of {name} is empty: NUM must be >= 1, got {num}")
    if stop < start:
        raise ValueError(f"the range of {name} is empty: STOP ({stop:g}) < START ({start:g})")
    if num > 1 and stop == start:
        raise ValueError(f"the range of {name} is empty: START = STOP = {start:g} with NUM = "
                         f"{num} (give NUM = 1 for one value)")


# ---------------------------------------------------------------------------------------------
@dataclass
class Atlas:
    """Boundaries and stable intervals over ``(dphi, parameter)``.

    ``boundaries``: one row per boundary (columns ``value`` of the parameter, ``dphi``,
    ``kind``, ``heading_relation``, ``regime``, ``branch``, ``width``, ``stable_side``,
    ``stability_change``, the critical multiplier, ``joins``). ``intervals``: one row per stable
    interval (``value``, ``regime``, ``branch``, ``lo``, ``hi`` in dphi and their kinds).
    ``branches``: every continued orbit (the continuation tables, with ``value``);
    ``info["incomplete_rows"]``: the rows whose continuation in dphi stopped early, with where
    and why (:meth:`~.continuation.Continuation.coverage_text`). ``curves``:
    the traced boundary curves (:mod:`.curves`), ``overlay``: the brute-force ensemble
    (:func:`~sleighsync.stability.atlas.overlay`), each ``None`` when not computed.
    """

    parameter: str
    values: np.ndarray
    system: System
    boundaries: pd.DataFrame
    intervals: pd.DataFrame
    branches: pd.DataFrame
    curves: pd.DataFrame | None = None
    overlay: xr.Dataset | None = None
    info: dict = field(default_factory=dict)

    def table(self) -> pd.DataFrame:
        """The boundaries, one row each (stability changes and branch ends)."""
        return self.boundaries

    def stable_at(self, value: float, dphi: float) -> set[str]:
        """The regimes stable at ``(dphi, value)`` (``value`` one of ``values``)."""
        iv = self.intervals
        rows = iv[np.isclose(iv["value"], value, rtol=0, atol=1e-12)]
        d = float(np.remainder(dphi, 2 * math.pi)) if dphi != 2 * math.pi else dphi
        return {r.regime for r in rows.itertuples() if r.lo <= d <= r.hi}

    def regimes_at(self, value: float, dphi: float) -> frozenset[str]:
        """The states of :data:`REGIMES` stable at ``(dphi, value)``, as the map colours them:
        :meth:`stable_at` without other heading relations and without intervals narrower than
        :data:`ZERO_WIDTH`."""
        iv = self.intervals
        rows = iv[np.isclose(iv["value"], value, rtol=0, atol=1e-12)]
        d = float(np.remainder(dphi, 2 * math.pi)) if dphi != 2 * math.pi else dphi
        return frozenset(r.regime for r in rows.itertuples()
                         if r.regime in REGIMES and r.hi - r.lo > ZERO_WIDTH
                         and r.lo <= d <= r.hi)

    def class_map(self, dphi: np.ndarray) -> np.ndarray:
        """Codes (:data:`CLASSES`) over ``(values, dphi)``."""
        out = np.zeros((len(self.values), len(dphi)), dtype=np.int8)
        iv = self.intervals
        for i, v in enumerate(self.values):
            rows = iv[np.isclose(iv["value"], v, rtol=0, atol=1e-12)]
            sets: list[set[str]] = [set() for _ in dphi]
            for r in rows.itertuples():
                for j in np.flatnonzero((dphi >= r.lo) & (dphi <= r.hi)):
                    sets[j].add(r.regime)
            out[i] = [class_code(s) for s in sets]
        return out

    def to_xarray(self, n_dphi: int = 720) -> xr.Dataset:
        """Everything as one Dataset, which :func:`load_atlas` reads back: the map on a
        ``dphi`` grid of ``n_dphi`` points over [0, 2 pi) (``klass``, codes of
        :data:`CLASSES`, and ``stable_<regime>`` over ``(parameter, dphi)``); the tables as
        ``boundary_*`` (along ``boundary``), ``interval_*`` (along ``interval``), ``curve_*``
        (along ``curve_point``) and ``branch_*`` (along ``orbit``) variables; the overlay's
        variables (when computed) as ``overlay_*`` over ``(parameter, overlay_dphi, draw)``.
        The attributes hold the system (``system_*``), the names and the timings."""
        dphi = np.arange(n_dphi) * (2 * math.pi / n_dphi)
        klass = self.class_map(dphi)
        name = self.parameter
        ds = xr.Dataset(coords={name: self.values, "dphi": dphi})
        ds["klass"] = ((name, "dphi"), klass)
        for r in REGIMES:
            ds[f"stable_{r}"] = ((name, "dphi"),
                                 np.isin(klass, [i for i, c in enumerate(CLASSES)
                                                 if r in c.split("+")]))
        for prefix, dim, tab in (("boundary", "boundary", self.boundaries),
                                 ("interval", "interval", self.intervals),
                                 ("curve", "curve_point", self.curves),
                                 ("branch", "orbit", self.branches)):
            if tab is None:
                continue
            ds = ds.assign_coords({dim: np.arange(len(tab))})
            kinds = []
            for col in tab.columns:
                values, kind = _column_values(tab[col])
                ds[f"{prefix}_{col}"] = (dim, values)
                kinds.append(kind)
            ds.attrs[f"{prefix}_columns"] = ",".join(map(str, tab.columns))
            ds.attrs[f"{prefix}_kinds"] = ",".join(kinds)
        if self.overlay is not None:
            ov = self.overlay.rename({"dphi": "overlay_dphi", "value": name})
            for k in ov.data_vars:
                ds[f"overlay_{k}"] = ov[k]
            for k, v in self.overlay.attrs.items():
                ds.attrs[f"overlay_attr_{k}"] = v
        ds.attrs.update({"parameter": name, "classes": ",".join(CLASSES),
                         "model": self.system.model, "system_holds": self.system.holds})
        for k, v in self.system.to_dict().items():
            ds.attrs[f"system_{k}"] = np.asarray(v) if isinstance(v, list) else v
        for k, v in self.info.items():
            if isinstance(v, (int, float, str)) and not isinstance(v, bool):
                ds.attrs[k] = v
        return ds

    def save(self, path: str) -> str:
        """Write :meth:`to_xarray` to ``path`` (netCDF, atomically); :func:`load_atlas` reads
        it back. Returns ``path``."""
        from .._io import check_writable, write_atomic

        if not isinstance(path, (str, os.PathLike)):
            raise TypeError(f"`path` must be a file name, got {type(path).__name__}")
        path = os.fspath(path)
        if not path.endswith(".nc"):
            raise ValueError(f"`path` must name a .nc file, got {path!r}")
        check_writable(path, "`path`")
        ds = self.to_xarray()
        ds.attrs["sha256"] = content_digest(ds)
        write_atomic(path, lambda p: ds.to_netcdf(p, engine="h5netcdf"))
        return path

    def agreement(self) -> dict[str, Any]:
        """How the overlay agrees with the continuation (see :func:`compare_overlay`)."""
        if self.overlay is None:
            raise ValueError("this atlas has no overlay (computed with overlay_draws = 0)")
        return compare_overlay(self)


def _json_value(x: Any) -> Any:
    if x is None or x is pd.NA or (isinstance(x, float) and math.isnan(x)):
        return None
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (list, tuple)):
        return [_json_value(v) for v in x]
    if isinstance(x, dict):
        return {str(k): _json_value(v) for k, v in x.items()}
    if isinstance(x, (str, int, float, bool)):
        return x
    raise TypeError(f"a table cell of type {type(x).__name__} cannot be saved: {x!r}")


def _column_values(col: pd.Series) -> tuple[np.ndarray, str]:
    """A table column as an array netCDF can hold, and its kind for :func:`_table`: ``n``
    numbers and ``b`` flags as they are; ``B`` flags with missing values (1, 0, -1 for
    missing); ``j`` anything else (text, missing values, lists) one JSON text per cell."""
    import json

    if pd.api.types.is_bool_dtype(col) and not col.isna().any():
        return col.to_numpy(bool), "b"
    if pd.api.types.is_numeric_dtype(col) and not pd.api.types.is_bool_dtype(col):
        return col.to_numpy(), "n"
    vals = [_json_value(x) for x in col]
    if vals and all(v is None or isinstance(v, bool) for v in vals) and \
            any(isinstance(v, bool) for v in vals):
        return np.array([-1 if v is None else int(v) for v in vals], dtype=np.int8), "B"
    return np.array([json.dumps(v) for v in vals], dtype=str), "j"


def _table(ds: xr.Dataset, prefix: str) -> pd.DataFrame | None:
    import json

    cols = ds.attrs.get(f"{prefix}_columns")
    if cols is None:
        return None
    names = [c for c in str(cols).split(",") if c]
    kinds = str(ds.attrs.get(f"{prefix}_kinds", "")).split(",")
    out = {}
    for k, c in enumerate(names):
        v = ds[f"{prefix}_{c}"].to_numpy() if f"{prefix}_{c}" in ds else np.array([])
        kind = kinds[k] if k < len(kinds) else ""
        if kind == "j":
            out[c] = pd.Series([json.loads(x) for x in v.astype(str)], dtype=object)
        elif kind == "B":
            out[c] = pd.Series([None if x < 0 else bool(x) for x in v], dtype=object)
        elif kind == "b":
            out[c] = v.astype(bool)
        elif v.dtype.kind in "USO":  # a file without kinds (written before they were kept)
            out[c] = [None if x == "" else x for x in v.astype(str)]
        else:
            out[c] = v
    return pd.DataFrame(out, columns=names)


def load_atlas(path: str) -> Atlas:
    """The :class:`Atlas` that :meth:`Atlas.save` (or ``sleighsync atlas --output x.nc``)
    wrote: its tables, overlay, system and timings, ready for :func:`~.plots.plot_atlas`,
    :meth:`Atlas.stable_at` and :meth:`Atlas.agreement`. ``ValueError`` naming the file when
    it is not an atlas."""
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"`path` must be a file name, got {type(path).__name__}")
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ValueError(f"{path}: a directory, not an atlas file")
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file")
    try:
        with xr.open_dataset(path, engine="h5netcdf") as f:
            ds = f.load()
    except Exception as exc:  # h5py reports damaged bytes as OSError, KeyError, RuntimeError
        raise ValueError(f"{path}: not a netCDF file this version can read "
                         f"({type(exc).__name__}: {exc})") from None
    try:
        return _atlas_from(ds, path)
    except ValueError:
        raise
    except Exception as exc:  # what a checksum-valid file cannot do; named, never a traceback
        raise ValueError(f"{path}: not a readable atlas ({type(exc).__name__}: {exc})") \
            from None


def content_digest(ds: xr.Dataset) -> str:
    """SHA-256 of an atlas Dataset's variables (names, dimensions, values) and attributes but
    ``sha256`` itself, in a form that a netCDF round trip keeps (flags as 0/1, integers as
    int64, floats as float64, text as text): :meth:`Atlas.save` stores it, :func:`load_atlas`
    checks it."""
    import hashlib

    h = hashlib.sha256()
    for name in sorted(map(str, ds.variables)):
        a = np.asarray(ds[name].values)
        h.update(f"{name}\0{','.join(map(str, ds[name].dims))}\0{a.shape}\0".encode())
        if a.dtype.kind in "USO":
            h.update("\x1f".join(map(str, a.ravel().tolist())).encode())
        elif a.dtype.kind == "b":
            h.update(a.astype(np.int8).tobytes())
        elif a.dtype.kind in "iu":
            h.update(a.astype(np.int64).tobytes())
        else:
            h.update(a.astype(np.float64).tobytes())
    for k in sorted(ds.attrs):
        if k != "sha256":
            h.update(f"{k}\0{np.asarray(ds.attrs[k]).tolist()}\0".encode())
    return h.hexdigest()


def _atlas_from(ds: xr.Dataset, path: str) -> Atlas:
    name = ds.attrs.get("parameter")
    if name is None or name not in ds.coords or "classes" not in ds.attrs:
        raise ValueError(f"{path}: not a sleighsync atlas (no parameter axis; atlases are "
                         f"written by `sleighsync atlas --output FILE.nc` or Atlas.save)")
    if "sha256" not in ds.attrs:
        raise ValueError(f"{path}: no checksum (not written by Atlas.save / `sleighsync atlas "
                         f"--output` of this version); compute the atlas again")
    if content_digest(ds) != str(ds.attrs["sha256"]):
        raise ValueError(f"{path}: the contents do not match the file's checksum (damaged or "
                         f"edited since it was written); compute the atlas again")
    if "interval_columns" not in ds.attrs:
        raise ValueError(f"{path}: an atlas written by an older version of sleighsync, "
                         f"without its stable intervals; compute it again")
    kw: dict[str, Any] = {}
    for k, v in ds.attrs.items():
        if k.startswith("system_") and k not in ("system_holds",):
            key = k[len("system_"):]
            kw[key] = v.tolist() if isinstance(v, np.ndarray) else v
    holds = ds.attrs.get("system_holds", "beta")
    kw.pop("Omega" if holds == "beta" else "beta", None)
    system = build_system(**kw)
    overlay_ds = None
    ov_vars = [k for k in ds.data_vars if k.startswith("overlay_")]
    if ov_vars:
        overlay_ds = xr.Dataset({k[len("overlay_"):]: ds[k] for k in ov_vars})
        overlay_ds = overlay_ds.rename({"overlay_dphi": "dphi", name: "value"})
        overlay_ds = overlay_ds.drop_vars([c for c in overlay_ds.coords
                                           if c not in ("value", "dphi", "draw")])
        overlay_ds.attrs = {k[len("overlay_attr_"):]: v for k, v in ds.attrs.items()
                            if k.startswith("overlay_attr_")}
    info = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in ds.attrs.items()
            if k in ("continuation_seconds", "curve_seconds", "overlay_seconds", "wall_time",
                     "workers", "parameter_unit", "step", "width")}
    empty = pd.DataFrame()
    return Atlas(name, ds[name].to_numpy().astype(float), system,
                 _table(ds, "boundary") if "boundary_columns" in ds.attrs else empty,
                 _table(ds, "interval"), _table(ds, "branch") if "branch_columns" in ds.attrs
                 else empty, curves=_table(ds, "curve"), overlay=overlay_ds, info=info)


# ---------------------------------------------------------------------------------------------
def _row_job(args: tuple) -> dict[str, Any]:
    """One row of the atlas (one value of the parameter): the continuation in dphi. A
    top-level function, so that worker processes can run it."""
    system, param, value, kw = args
    t0 = time.perf_counter()
    s = param.set(system, value)
    cont = continue_dphi(s, quiet=True, **kw)
    table = cont.table.copy()
    table.insert(0, "atlas_value", value)
    bounds = [dict(b.to_dict(), value=value, dphi=b.value) for b in cont.boundaries]
    bifs = [dict(b.to_dict(), value=value, dphi=b.value) for b in cont.bifurcations]
    ivs = [dict(iv.to_dict(), value=value) for iv in cont.stable_intervals()]
    seeds = [{"value": value, "dphi": b.value, "kind": b.kind, "regime": b.regime,
              "critical_multiplier": [b.critical_multiplier.real, b.critical_multiplier.imag],
              "x": b.x.tolist(), "theta_hold": b.theta_hold.tolist()}
             for b in cont.bifurcations if b.x is not None]
    return {"value": value, "table": table, "boundaries": bounds, "bifurcations": bifs,
            "intervals": ivs, "seeds": seeds, "seconds": time.perf_counter() - t0,
            "incomplete": cont.coverage_text()}


def default_workers(n_jobs: int) -> int:
    """Processes for ``n_jobs`` rows: one per core, at most one per row."""
    return max(1, min(n_jobs, os.cpu_count() or 1))


def _run_rows(jobs: list[tuple], workers: int, done: Callable[[dict], None]) -> list[dict]:
    out = []
    if workers <= 1 or len(jobs) == 1:
        for j in jobs:
            r = _row_job(j)
            done(r)
            out.append(r)
        return out
    import multiprocessing as mp

    # fork where there is one: the workers inherit the loaded kernels and need no guard in the
    # caller's script (spawn re-imports the main module); the rows share nothing
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futs = [pool.submit(_row_job, j) for j in jobs]
        for f in as_completed(futs):
            r = f.result()
            done(r)
            out.append(r)
    return out


def check_size(n_values: int, step: float, overlay_tasks: int = 0,
               max_tasks: int = MAX_TASKS) -> int:
    """Orbits (at least four branches across 2 pi per value) plus overlay runs; ``ValueError``
    above ``max_tasks`` before anything runs."""
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise ValueError(f"`step` must be a number > 0, got {step!r}")
    steps = 2 * math.pi / step
    if not math.isfinite(steps):
        raise ValueError(f"`step` = {step:g} is too small; raise `step`")
    n = n_values * len(DEFAULT_STARTS) * (math.floor(steps) + 2) + overlay_tasks
    what = f"an atlas of {n_values:,} values (and {overlay_tasks:,} overlay runs)"
    check_tasks(n, what, max_tasks, advice="use fewer values, a larger `step` or a smaller "
                                           "overlay", unit="orbits and runs at least")
    # the overlay holds a System and a summary row per run at once, as a basins grid does
    check_memory(overlay_tasks * BYTES_PER_POINT, what, "use fewer values or a smaller "
                                                       "overlay")
    return n


def atlas(system: System | None = None, vary: str | Parameter = "beta",
          values: Sequence[float] | np.ndarray = (), *,
          starts: Sequence[float] = DEFAULT_STARTS, step: float = 2 * math.pi / 64,
          width: float = DEFAULT_WIDTH, guess_time: float = 1000.0,
          trace: bool = True, overlay_draws: int = DEFAULT_OVERLAY_DRAWS,
          overlay_n_dphi: int = DEFAULT_OVERLAY_DPHI,
          overlay_t_max: float = 20_000.0, lyapunov_t_end: float = DEFAULT_LYAP_T_END,
          seed: int = 2021, workers: int | None = None,
          progress: Callable[[str, int, int], None] | None = None,
          max_tasks: int = MAX_TASKS) -> Atlas:
    """The stability atlas of ``system`` over ``dphi`` in [0, 2 pi] and ``vary`` at ``values``.

    Parameters
    ----------
    system : System or None, default None
        Two sleighs (the paper's when ``None``); every parameter but ``dphi`` and ``vary`` is
        held.
    vary : str or Parameter, default "beta"
        The second parameter (a name of :mod:`.parameter`, not ``dphi``).
    values : array_like
        Its values (at most :data:`~sleighsync.limits.MAX_LIST`).
    starts : sequence of float, default (0, pi/2, pi, 3pi/2)
        The dphi values each row's continuation in dphi seeds its branches at
        (:func:`continue_dphi`).
    step : float, default 2 pi / 64
        The continuation's step in dphi [rad].
    width : float, default 1e-7
        Each stability boundary is located until its bracket is this narrow [rad].
    guess_time : float, default 1000
        The run [s] that gives each branch's first orbit.
    trace : bool, default True
        Continue every boundary as a curve between the rows (:mod:`.curves`).
    overlay_draws : int, default 4
        The brute-force overlay (:func:`overlay`): random initial heading pairs at each of
        ``overlay_n_dphi`` dphi values per row (0: no overlay).
    overlay_n_dphi : int, default 36
        The overlay's dphi values per row.
    overlay_t_max : float, default 20000
        Each overlay run goes until steady or this long [s].
    lyapunov_t_end : float, default 2000
        Each overlay run that did not converge is continued this long [s] for its largest
        Lyapunov exponent and rotation number, which tell a quasi-periodic torus and chaos
        from a slow decay (:func:`overlay`; 0: not examined).
    seed : int, default 2021
        Seeds the overlay's initial headings.
    workers : int or None, default None
        Processes for the rows (``None``: one per core, at most one per row; at most 4 per
        core).
    progress : callable or None, default None
        Called as ``progress(stage, done, total)``.
    max_tasks : int, default 10000000
        Refuse an atlas of more orbits and runs than this.

    Returns
    -------
    Atlas
    """
    system = build_system() if system is None else system
    if not isinstance(system, System):
        raise TypeError(f"`system` must be a System, got {type(system).__name__}")
    check_pair(system, "an atlas")
    if system.model == "fixed":
        raise ValueError("an atlas maps synchronization through the platform; with model "
                         "'fixed' the sleighs do not interact (choose consistent, as-printed "
                         "or as-printed-signfix)")
    system.require_periodic_forcing("`atlas` (branches of periodic orbits)")
    param = parameter(vary, system)
    if param.name == "dphi":
        raise ValueError("`vary` must be a parameter other than dphi (dphi is the atlas's "
                         "first axis)")
    if param.name == "phi":
        raise ValueError(f"`vary` = {param.label}: the sleighs' phases are set by dphi, the "
                         f"atlas's first axis (phi_i = phi_1 + (i - 1) dphi); vary another "
                         f"parameter")
    vals = np.asarray(values, dtype=float).ravel()
    if vals.size == 0:
        raise ValueError(f"`values` of {param.label} is empty: give at least one value")
    for name, v in (("overlay_draws", overlay_draws), ("overlay_n_dphi", overlay_n_dphi)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"`{name}` must be an integer >= 0, got {v!r}")
    if workers is not None:
        workers = check_workers(workers)  # before any process starts
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"`seed` must be an integer >= 0, got {seed!r}")
    n_overlay = int(overlay_draws) * int(overlay_n_dphi) * vals.size
    check_size(vals.size, step, n_overlay, max_tasks)  # before a System per value is built
    if not np.all(np.isfinite(vals)):
        raise ValueError(f"`values` of {param.label} must be finite")
    _check_lyapunov_t_end(lyapunov_t_end)
    for v in vals:
        sv = param.set(system, float(v))  # out of the parameter's bounds: ValueError naming it
        if overlay_draws:
            _check_lyapunov_t_end(lyapunov_t_end, sv, f" at {param.label} = {v:g}")
    if overlay_draws and overlay_n_dphi < 2:
        raise ValueError("`overlay_n_dphi` must be >= 2 for an overlay")
    say = progress or (lambda stage, done, total: None)
    t0 = time.perf_counter()
    kw = {"starts": tuple(starts), "step": step, "width": width, "guess_time": guess_time}
    jobs = [(system, param, float(v), kw) for v in vals]
    workers = default_workers(len(jobs)) if workers is None else int(workers)
    count = [0]

    def done(r: dict) -> None:
        count[0] += 1
        say(f"continuation in dphi at {param.label} = {r['value']:.4g}", count[0], len(jobs))

    rows = sorted(_run_rows(jobs, workers, done), key=lambda r: r["value"])
    t_cont = time.perf_counter() - t0
    branches = pd.concat([r["table"] for r in rows], ignore_index=True)
    bounds = pd.DataFrame([b for r in rows for b in r["boundaries"]])
    bifs = pd.DataFrame([b for r in rows for b in r["bifurcations"]])
    ivs = pd.DataFrame([iv for r in rows for iv in r["intervals"]],
                       columns=["value", "branch", "regime", "lo", "hi", "lo_kind", "hi_kind",
                                "lo_error", "hi_error"])
    if len(bounds):
        bounds = _tidy_boundaries(bounds)
    info = {"continuation_seconds": t_cont, "workers": workers,
            "row_seconds": [r["seconds"] for r in rows], "parameter_unit": param.unit,
            "step": step, "width": width}
    out = Atlas(param.label, vals, system, bounds, ivs, branches, info=info)
    out.info["bifurcations"] = bifs
    out.info["seeds"] = [sd for r in rows for sd in r["seeds"]]
    # a row whose continuation stopped early maps only what its branches covered
    out.info["incomplete_rows"] = [{"value": r["value"], "coverage": r["incomplete"]}
                                   for r in rows if r["incomplete"]]
    if trace and len(bounds):
        from .curves import trace_curves

        t1 = time.perf_counter()
        out.curves = trace_curves(out, progress=say)
        out.info["curve_seconds"] = time.perf_counter() - t1
    if overlay_draws:
        t1 = time.perf_counter()
        out.overlay = overlay(system, param, vals, draws=overlay_draws, n_dphi=overlay_n_dphi,
                              t_max=overlay_t_max, seed=seed, threads=workers,
                              lyapunov_t_end=lyapunov_t_end, progress=say)
        out.info["overlay_seconds"] = time.perf_counter() - t1
    out.info["wall_time"] = time.perf_counter() - t0
    return out


def _tidy_boundaries(b: pd.DataFrame) -> pd.DataFrame:
    """Columns in a readable order, the critical multiplier split (tables have no complex)."""
    z = np.array(b.pop("critical_multiplier").tolist(), dtype=float).reshape(-1, 2)
    b["critical_re"], b["critical_im"] = z[:, 0], z[:, 1]
    first = ["value", "dphi", "kind", "heading_relation", "regime", "branch", "width",
             "stable_side", "stability_change", "joins"]
    cols = first + [c for c in b.columns if c not in first]
    return b[cols].sort_values(["value", "dphi"], kind="stable").reset_index(drop=True)
