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
from ..engine.ensemble import run_ensemble
from ..limits import MAX_TASKS, check_tasks
from ..params import System, build_system
from .continuation import DEFAULT_STARTS, DEFAULT_WIDTH, continue_dphi
from .lyapunov import DEFAULT_LYAP_T_END, N_BLOCKS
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
OVERLAY_CLASSES = ("opposed", "aligned", "drifting", "other", "failed")
"""Codes of the overlay's runs: the state a run from random initial headings ended in."""
LYAPUNOV_CLASSES = ("chaotic", "quasi-periodic", "periodic")
"""Codes of the overlay's ``lyapunov_class``: what a run that did not converge is (from its
largest Lyapunov exponent modulo the rotation, :mod:`.lyapunov`; -1: not examined)."""
NONPERIODIC = ("chaotic", "quasi-periodic", "subharmonic")
"""What the atlas marks where overlay runs settle on no T-periodic orbit: chaos, a
quasi-periodic torus, or a subharmonic (a periodic orbit of 2 or more forcing periods, which the
continuation of T-periodic orbits does not follow)."""
ZERO_WIDTH = 1e-9
"""A stable interval narrower than this [rad] is a point (a branch end on a pitchfork), not a
stable state: :meth:`Atlas.regimes_at` leaves it out."""
DEFAULT_SPAN = (0.0, 2 * math.pi)


def class_code(stable: set[str] | frozenset[str]) -> int:
    """Index into :data:`CLASSES` of a set of stable regimes."""
    key = "+".join(r for r in REGIMES if r in stable) or "none"
    return CLASSES.index(key)


def parse_range(text: str) -> tuple[str, np.ndarray]:
    """``NAME=START:STOP:NUM`` -> (NAME, NUM values from START to STOP inclusive).

    ``ValueError`` naming the input when it is malformed or empty (NUM < 2, STOP < START, or
    a zero-width range)."""
    from ..params import NumberError, parse_number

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
    return name, grid_values(start, stop, num, name)


def grid_values(start: float, stop: float, num: int, name: str = "vary") -> np.ndarray:
    """``num`` values from ``start`` to ``stop``; ``ValueError`` for an empty range."""
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise ValueError(f"the range of {name} must be finite, got {start:g}:{stop:g}")
    if num < 1:
        raise ValueError(f"the range of {name} is empty: NUM must be >= 1, got {num}")
    if stop < start:
        raise ValueError(f"the range of {name} is empty: STOP ({stop:g}) < START ({start:g})")
    if num > 1 and stop == start:
        raise ValueError(f"the range of {name} is empty: START = STOP = {start:g} with NUM = "
                         f"{num} (give NUM = 1 for one value)")
    return np.linspace(start, stop, num) if num > 1 else np.array([start])


# ---------------------------------------------------------------------------------------------
@dataclass
class Atlas:
    """Boundaries and stable intervals over ``(dphi, parameter)``.

    ``boundaries``: one row per boundary (columns ``value`` of the parameter, ``dphi``,
    ``kind``, ``heading_relation``, ``regime``, ``branch``, ``width``, ``stable_side``,
    ``stability_change``, the critical multiplier, ``joins``). ``intervals``: one row per stable
    interval (``value``, ``regime``, ``branch``, ``lo``, ``hi`` in dphi and their kinds).
    ``branches``: every continued orbit (the continuation tables, with ``value``). ``curves``:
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
        from .._io import write_atomic

        ds = self.to_xarray()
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
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file")
    try:
        with xr.open_dataset(path, engine="h5netcdf") as f:
            ds = f.load()
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a netCDF file this version can read ({exc})") from None
    name = ds.attrs.get("parameter")
    if name is None or name not in ds.coords or "classes" not in ds.attrs:
        raise ValueError(f"{path}: not a sleighsync atlas (no parameter axis; atlases are "
                         f"written by `sleighsync atlas --output FILE.nc` or Atlas.save)")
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
            "intervals": ivs, "seeds": seeds, "seconds": time.perf_counter() - t0}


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
    check_tasks(n, f"an atlas of {n_values} values (and {overlay_tasks:,} overlay runs)",
                max_tasks, advice="use fewer values, a larger `step` or a smaller overlay",
                unit="orbits and runs at least")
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
    system
        Two (or more) sleighs; every parameter but ``dphi`` and ``vary`` is held.
    vary, values
        The second parameter (a name of :mod:`.parameter`, not ``dphi``) and its values.
    starts, step, width, guess_time
        Of each row's continuation in dphi (:func:`continue_dphi`).
    trace
        Continue every boundary as a curve between the rows (:mod:`.curves`).
    overlay_draws, overlay_n_dphi, overlay_t_max
        The brute-force overlay (:func:`overlay`): ``overlay_draws`` random initial heading
        pairs at each of ``overlay_n_dphi`` dphi values per row, each run until steady or
        ``overlay_t_max`` s (0 draws: none).
    lyapunov_t_end
        Each overlay run that did not converge is continued this long [s] for its largest
        Lyapunov exponent and rotation number, which tell a quasi-periodic torus and chaos
        from a slow decay (:func:`overlay`; 0: not examined).
    workers
        Processes for the rows (default: one per core, at most one per row).
    progress
        Called as ``progress(stage, done, total)``.

    Returns
    -------
    Atlas
    """
    system = build_system() if system is None else system
    if not isinstance(system, System):
        raise TypeError(f"`system` must be a System, got {type(system).__name__}")
    if system.n < 2:
        raise ValueError("an atlas needs at least two sleighs (dphi is their phase difference)")
    if system.model == "fixed":
        raise ValueError("an atlas maps synchronization through the platform; with model "
                         "'fixed' the sleighs do not interact (choose consistent, as-printed "
                         "or as-printed-signfix)")
    system.require_periodic_forcing("`atlas` (branches of periodic orbits)")
    param = parameter(vary, system)
    if param.name == "dphi":
        raise ValueError("`vary` must be a parameter other than dphi (dphi is the atlas's "
                         "first axis)")
    vals = np.asarray(values, dtype=float).ravel()
    if vals.size == 0:
        raise ValueError(f"`values` of {param.label} is empty: give at least one value")
    if not np.all(np.isfinite(vals)):
        raise ValueError(f"`values` of {param.label} must be finite")
    for name, v in (("overlay_draws", overlay_draws), ("overlay_n_dphi", overlay_n_dphi)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"`{name}` must be an integer >= 0, got {v!r}")
    _check_lyapunov_t_end(lyapunov_t_end)
    for v in vals:
        sv = param.set(system, float(v))  # out of the parameter's bounds: ValueError naming it
        if overlay_draws:
            _check_lyapunov_t_end(lyapunov_t_end, sv, f" at {param.label} = {v:g}")
    if overlay_draws and overlay_n_dphi < 2:
        raise ValueError("`overlay_n_dphi` must be >= 2 for an overlay")
    if workers is not None and (isinstance(workers, bool) or not isinstance(
            workers, (int, np.integer)) or workers < 1):
        raise ValueError(f"`workers` must be an integer >= 1, got {workers!r}")
    n_overlay = int(overlay_draws) * int(overlay_n_dphi) * vals.size
    check_size(vals.size, step, n_overlay, max_tasks)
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


def _check_lyapunov_t_end(t: Any, system: System | None = None, where: str = "") -> None:
    """``ValueError`` unless ``t`` is 0 or a number of at least the 16 forcing periods an
    exponent's error estimate needs."""
    if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)) or \
            not math.isfinite(t) or t < 0:
        raise ValueError(f"`lyapunov_t_end` must be a number >= 0 (0: no Lyapunov "
                         f"exponents), got {t!r}")
    if system is not None and 0 < t < 2 * N_BLOCKS * system.period:
        raise ValueError(f"`lyapunov_t_end` = {t:g} s is shorter than the {2 * N_BLOCKS} "
                         f"forcing periods an exponent needs ({2 * N_BLOCKS * system.period:.4g}"
                         f" s{where}); give more, or 0 for none")


def _tidy_boundaries(b: pd.DataFrame) -> pd.DataFrame:
    """Columns in a readable order, the critical multiplier split (tables have no complex)."""
    z = np.array(b.pop("critical_multiplier").tolist(), dtype=float).reshape(-1, 2)
    b["critical_re"], b["critical_im"] = z[:, 0], z[:, 1]
    first = ["value", "dphi", "kind", "heading_relation", "regime", "branch", "width",
             "stable_side", "stability_change", "joins"]
    cols = first + [c for c in b.columns if c not in first]
    return b[cols].sort_values(["value", "dphi"], kind="stable").reset_index(drop=True)


# ---------------------------------------------------------------------------------------------
def classify_run(row: dict, heading_tol: float = 1e-3, drift_tol: float = 1e-6) -> str:
    """The regime a long run ended in, from its summary row: ``drifting`` (both headings turn
    together), ``opposed`` / ``aligned`` (locked, difference near pi / 0), ``other``,
    ``failed``."""
    from .basins import CLASSES as BC
    from .basins import classify_row

    c = BC[classify_row(row, heading_tol, drift_tol)]
    return "drifting" if c in ("drift+", "drift-") else c


def overlay(system: System, vary: str | Parameter, values: Sequence[float], *,
            draws: int = DEFAULT_OVERLAY_DRAWS, n_dphi: int = DEFAULT_OVERLAY_DPHI,
            t_max: float = 20_000.0, seed: int = 2021,
            threads: int | None = None, lyapunov_t_end: float = DEFAULT_LYAP_T_END,
            progress: Callable[[str, int, int], None] | None = None) -> xr.Dataset:
    """The brute-force check: ``draws`` random initial heading pairs (uniform on [0, 2 pi)^2,
    the same for every cell) at each of ``n_dphi`` dphi values in [0, 2 pi) and each value,
    one ensemble run each, until steady (its certificate within 1e-8 m/s) or ``t_max`` s, the
    final state classified (:func:`classify_run`); ``threads`` as in :func:`run_ensemble`.

    Until steady, not a fixed length: away from beta = 1 the approach to the orbit is slow
    (at beta = 2 the slowest multiplier is 0.97-0.99 per period of pi s, so after the paper's
    1000 s most runs between the boundaries are still drifting by 1e-3 rad/s; by 5000 s they
    have settled on the orbit the continuation calls stable).

    *What is not periodic.* Every run that ended without its certificate (``converged`` False,
    not failed) is continued from where it stopped for ``lyapunov_t_end`` s more through
    :func:`~sleighsync.stability.lyapunov.lyapunov_of_rows` (the largest exponent modulo the
    rotation, and the rotation number), in ``threads`` processes: ``chaotic``,
    ``quasi-periodic`` (a torus: drift that never locks) or ``periodic`` (a decay too slow for
    ``t_max``). ``lyapunov_t_end`` 0: not examined.

    Returns a Dataset over ``(value, dphi, draw)``: ``klass`` (index into
    :data:`OVERLAY_CLASSES`), ``converged`` (the run's steady-state certificate),
    ``omegabar_1``, ``heading_difference``, ``decay_rate``, ``t_reached``; ``lyapunov_class``
    (index into :data:`LYAPUNOV_CLASSES`, -1 for a run not examined), ``lyapunov_reduced``,
    ``lyapunov_reduced_error`` [1/s] and ``rotation_number`` (NaN where not examined),
    ``period_multiple`` (after how many forcing periods the state of a periodic run repeats:
    1 a T-periodic orbit, 2 or more a subharmonic, 0 none or not examined); and the initial
    headings ``theta0_1``, ``theta0_2`` over ``draw``.
    """
    if not isinstance(system, System):
        raise TypeError(f"`system` must be a System, got {type(system).__name__}")
    system.require_periodic_forcing("`overlay` (its runs are classified against periodic "
                                    "orbits)")
    param = parameter(vary, system)
    vals = np.asarray(values, dtype=float)
    _check_lyapunov_t_end(lyapunov_t_end)
    for v in vals:
        _check_lyapunov_t_end(lyapunov_t_end, param.set(system, float(v)),
                              f" at {param.label} = {v:g}")
    rng = np.random.default_rng(seed)
    heads = rng.uniform(0.0, 2 * math.pi, (draws, 2))
    dphi = np.arange(n_dphi) * (2 * math.pi / n_dphi)
    dp = Parameter("dphi")
    systems = []
    for v in vals:
        base = param.set(system, float(v))
        for d in dphi:
            sd = dp.set(base, float(d))
            for a, b in heads:
                sl = list(sd.sleighs)
                sl[0] = _with(sl[0], theta0=float(a))
                sl[1] = _with(sl[1], theta0=float(b))
                systems.append(_with(sd, sleighs=tuple(sl)))
    stage = f"overlay: {len(systems):,} runs until steady (at most {t_max:g} s)"
    res = run_ensemble(systems, steady=True, t_max=t_max, threads=threads,
                       progress=(lambda d, n: progress(stage, d, n)) if progress else False,
                       errors="ignore")  # classified below (failed / other, converged)
    shape = (len(vals), n_dphi, draws)
    rows = [res.row(k) for k in range(len(systems))]
    klass = np.array([OVERLAY_CLASSES.index(classify_run(r)) for r in rows]).reshape(shape)

    def col(name: str, dtype=float) -> np.ndarray:
        return np.array([r[name] for r in rows], dtype=dtype).reshape(shape)

    lyap = {"lyapunov_class": np.full(len(rows), -1, dtype=np.int8),
            "lyapunov_reduced": np.full(len(rows), np.nan),
            "lyapunov_reduced_error": np.full(len(rows), np.nan),
            "rotation_number": np.full(len(rows), np.nan),
            "period_multiple": np.zeros(len(rows), dtype=np.int8)}
    todo = [k for k, r in enumerate(rows) if r["status"] == "ok" and not r["converged"]]
    if lyapunov_t_end and todo:
        from ..engine.ensemble import default_threads
        from .lyapunov import lyapunov_of_rows

        lstage = (f"overlay: Lyapunov exponents of the {len(todo):,} runs that did not "
                  f"converge ({lyapunov_t_end:g} s each)")
        tab = lyapunov_of_rows(res, todo, t_end=lyapunov_t_end,
                               workers=threads or default_threads(),
                               progress=(lambda d, n: progress(lstage, d, n)) if progress
                               else None)
        idx = tab["row"].to_numpy(int)
        unknown = set(tab["classification"]) - set(LYAPUNOV_CLASSES)
        if unknown:  # periodic forcing is required above: only these three can occur
            raise RuntimeError(f"unexpected Lyapunov classes {sorted(unknown)}")
        lyap["lyapunov_class"][idx] = [LYAPUNOV_CLASSES.index(c) for c in tab["classification"]]
        lyap["lyapunov_reduced"][idx] = tab["reduced"].to_numpy(float)
        lyap["lyapunov_reduced_error"][idx] = tab["reduced_error"].to_numpy(float)
        lyap["rotation_number"][idx] = tab["rotation_number"].to_numpy(float)
        lyap["period_multiple"][idx] = tab["period_multiple"].to_numpy(int)
    dims = ("value", "dphi", "draw")
    ds = xr.Dataset({"klass": (dims, klass.astype(np.int8)),
                     "converged": (("value", "dphi", "draw"), col("converged", bool)),
                     "omegabar_1": (("value", "dphi", "draw"), col("omegabar_1")),
                     "heading_difference": (("value", "dphi", "draw"),
                                            col("heading_difference")),
                     "decay_rate": (("value", "dphi", "draw"), col("decay_rate")),
                     "t_reached": (("value", "dphi", "draw"), col("t_reached")),
                     **{k: (dims, v.reshape(shape)) for k, v in lyap.items()},
                     "theta0_1": ("draw", heads[:, 0]), "theta0_2": ("draw", heads[:, 1])},
                    coords={"value": vals, "dphi": dphi, "draw": np.arange(draws)})
    ds.attrs.update(classes=",".join(OVERLAY_CLASSES), t_max=float(t_max), seed=int(seed),
                    parameter=param.label, lyapunov_classes=",".join(LYAPUNOV_CLASSES),
                    lyapunov_t_end=float(lyapunov_t_end))
    return ds


def _with(obj, **kw):
    from dataclasses import replace

    return replace(obj, **kw)


def compare_overlay(at: Atlas) -> dict[str, Any]:
    """The overlay's runs against the continuation, cell by cell and boundary by boundary.

    *Cells.* A cell (one value, one dphi of the overlay grid) *agrees* when every regime its
    converged runs ended in is stable there, and, where the continuation has a single stable
    regime, its runs reached it. Cells within one grid step of a boundary of their row are not
    judged (the step is the overlay's resolution, and runs there are slow to settle).

    *Boundaries.* For a boundary of regime ``r`` with a stable and an unstable side:
    ``loss_steps`` is how far into the unstable side (in grid steps) runs still end in ``r``
    (0: none do), ``seen_steps`` how far into the stable side the first cell is whose runs reach
    ``r`` (NaN: none within three steps). A boundary agrees to one grid step when both are
    <= 1. Where ``r`` becomes stable next to another stable state, the random starts may all
    fall in the other state's basin, so ``seen_steps`` can be large there (``bistable`` True):
    the overlay then shows where a state disappears, not where it appears.
    """
    ov = at.overlay
    dphi = ov["dphi"].to_numpy().astype(float)
    step = float(dphi[1] - dphi[0])
    k = ov["klass"].to_numpy()
    conv = ov["converged"].to_numpy().astype(bool)
    b = at.boundaries
    bad: list[dict] = []
    judged = 0
    reached: list[list[frozenset]] = []
    for i, v in enumerate(at.values):
        row_b = b[np.isclose(b["value"], v, rtol=0, atol=1e-12)]["dphi"].to_numpy(float) \
            if len(b) else np.array([])
        sets = []
        for j, d in enumerate(dphi):
            got = frozenset(OVERLAY_CLASSES[c] for c, ok in zip(k[i, j], conv[i, j],
                                                                 strict=True) if ok)
            every = frozenset(OVERLAY_CLASSES[c] for c in k[i, j])
            sets.append(every)
            dist = float(np.min(np.abs(np.angle(np.exp(1j * (row_b - d)))))) if row_b.size \
                else math.inf
            if dist <= step:
                continue
            judged += 1
            stable = at.stable_at(float(v), float(d))
            if not (got <= stable and (len(stable) != 1 or not got or got == stable)):
                bad.append({"value": float(v), "dphi": float(d), "stable": sorted(stable),
                            "reached": sorted(every)})
        reached.append(sets)
    rows = []
    for r in b.itertuples() if len(b) else []:
        i = int(np.argmin(np.abs(at.values - r.value)))
        sgn = -1.0 if r.stable_side == "below" else 1.0  # towards the stable side
        # signed distance of every grid cell from the boundary, positive on the stable side
        dd = sgn * np.angle(np.exp(1j * (dphi - r.dphi))) / step
        has = np.array([r.regime in st for st in reached[i]])
        stab = np.array([r.regime in at.stable_at(float(r.value), float(d)) for d in dphi])
        loss = dd[(dd < 0) & (dd >= -3) & has & ~stab]
        seen = dd[(dd > 0) & (dd <= 3) & has & stab]
        loss_steps = float(-loss.min()) if loss.size else 0.0
        seen_steps = float(seen.min()) if seen.size else math.nan
        near = (dd > 0) & (dd <= 3)
        others = set().union(*(at.stable_at(float(r.value), float(d)) for d in dphi[near])) \
            - {r.regime} if near.any() else set()
        rows.append({"value": float(r.value), "dphi": float(r.dphi), "regime": r.regime,
                     "kind": r.kind, "loss_steps": loss_steps, "seen_steps": seen_steps,
                     "bistable": bool(others),
                     "agrees": bool(loss_steps <= 1 + 1e-9 and seen_steps <= 1 + 1e-9)})
    np_sum = nonperiodic_summary(at)
    tab = pd.DataFrame(rows, columns=["value", "dphi", "regime", "kind", "loss_steps",
                                      "seen_steps", "bistable", "agrees"])
    return {"cells_judged": judged, "cells_disagreeing": len(bad), "disagreements": bad,
            "grid_step": step, "boundaries": tab,
            "boundaries_agreeing": int(tab["agrees"].sum()) if len(tab) else 0,
            "boundaries_total": len(tab),
            "losses_within_one_step": int((tab["loss_steps"] <= 1 + 1e-9).sum())
            if len(tab) else 0,
            "unseen_next_to_another_state": int((~tab["agrees"] & tab["bistable"]).sum())
            if len(tab) else 0, **np_sum}


def run_kinds(ov: xr.Dataset) -> np.ndarray:
    """Per overlay run, the index into :data:`NONPERIODIC` of what it is (-1: a run that
    converged, was not examined, or is a T-periodic orbit still decaying): ``chaotic`` and
    ``quasi-periodic`` from the Lyapunov class, ``subharmonic`` for a periodic run whose state
    repeats only after 2 or more forcing periods."""
    lc = ov["lyapunov_class"].to_numpy()
    out = np.full(lc.shape, -1, dtype=np.int8)
    out[lc == LYAPUNOV_CLASSES.index("chaotic")] = NONPERIODIC.index("chaotic")
    out[lc == LYAPUNOV_CLASSES.index("quasi-periodic")] = NONPERIODIC.index("quasi-periodic")
    if "period_multiple" in ov:
        sub = (lc == LYAPUNOV_CLASSES.index("periodic")) & (ov["period_multiple"].to_numpy() > 1)
        out[sub] = NONPERIODIC.index("subharmonic")
    return out


def nonperiodic_cells(at: Atlas) -> np.ndarray:
    """Over the overlay's ``(value, dphi)`` cells: the index into :data:`NONPERIODIC` of what
    its runs that did not converge are, the first of :data:`NONPERIODIC` that any run is
    (chaotic before quasi-periodic before subharmonic; -1: none, or no Lyapunov exponents
    computed)."""
    ov = at.overlay
    if ov is None or "lyapunov_class" not in ov:
        raise ValueError("this atlas has no overlay with Lyapunov exponents")
    kinds = run_kinds(ov)
    out = np.full(kinds.shape[:2], -1, dtype=np.int8)
    for k in reversed(range(len(NONPERIODIC))):  # the first listed wins
        out[np.any(kinds == k, axis=-1)] = k
    return out


def nonperiodic_summary(at: Atlas) -> dict[str, Any]:
    """What the overlay's runs that did not converge are, and where: ``unconverged_runs``
    (ran to their end without a certificate), ``examined_runs`` (of those, with a Lyapunov
    exponent; ``lyapunov_t_end`` 0: none), ``nonperiodic_runs`` (count per
    :data:`LYAPUNOV_CLASSES`, plus ``subharmonic``: periodic runs whose state repeats only
    after ``k`` >= 2 forcing periods, counted per ``k`` in ``subharmonic_periods``),
    ``nonperiodic_cells`` (cells marked, per :data:`NONPERIODIC`), how many of those have no
    stable T-periodic orbit in the continuation (``..._without_stable_orbit``: the regions the
    map leaves grey, explained) and how many lie more than one grid step from every boundary
    of their row while a T-periodic state is stable there (``..._beside_stable_orbit``: a torus
    or chaos beside a stable orbit, or a decay too slow to tell). ``periodic_cells_unmapped``:
    cells where a run settles on a T-periodic orbit (``periodic``, repeating every period) but
    the continuation has none stable there: an orbit the continuation missed, to look at."""
    ov = at.overlay
    if ov is None or "lyapunov_class" not in ov:
        return {}
    lc = ov["lyapunov_class"].to_numpy()
    conv = ov["converged"].to_numpy().astype(bool)
    failed = ov["klass"].to_numpy() == OVERLAY_CLASSES.index("failed")
    kinds = run_kinds(ov)
    cells = nonperiodic_cells(at)
    dphi = ov["dphi"].to_numpy().astype(float)
    step = float(dphi[1] - dphi[0]) if len(dphi) > 1 else math.inf
    b = at.boundaries
    per_class = {c: 0 for c in NONPERIODIC}
    without = {c: 0 for c in NONPERIODIC}
    beside: list[dict] = []
    unmapped: list[dict] = []
    pm = ov["period_multiple"].to_numpy() if "period_multiple" in ov else np.zeros(lc.shape)
    t_periodic = (lc == LYAPUNOV_CLASSES.index("periodic")) & (pm == 1)
    for i, v in enumerate(at.values):
        row_b = b[np.isclose(b["value"], v, rtol=0, atol=1e-12)]["dphi"].to_numpy(float) \
            if len(b) else np.array([])
        for j, d in enumerate(dphi):
            stable = at.stable_at(float(v), float(d))
            if t_periodic[i, j].any() and not stable:
                unmapped.append({"value": float(v), "dphi": float(d),
                                 "runs": int(t_periodic[i, j].sum())})
            if cells[i, j] < 0:
                continue
            c = NONPERIODIC[cells[i, j]]
            per_class[c] += 1
            if not stable:
                without[c] += 1
                continue
            dist = float(np.min(np.abs(np.angle(np.exp(1j * (row_b - d)))))) if row_b.size \
                else math.inf
            if dist > step:
                beside.append({"value": float(v), "dphi": float(d), "class": c,
                               "stable": sorted(stable)})
    runs = {c: int((lc == i).sum()) for i, c in enumerate(LYAPUNOV_CLASSES)}
    runs["subharmonic"] = int((kinds == NONPERIODIC.index("subharmonic")).sum())
    sub_k = pm[kinds == NONPERIODIC.index("subharmonic")]
    return {"unconverged_runs": int((~conv & ~failed).sum()),
            "lyapunov_t_end": float(ov.attrs.get("lyapunov_t_end", math.nan)),
            "examined_runs": int((lc >= 0).sum()),
            "nonperiodic_runs": runs,
            "subharmonic_periods": {int(k): int((sub_k == k).sum()) for k in np.unique(sub_k)},
            "nonperiodic_cells": per_class,
            "nonperiodic_cells_without_stable_orbit": without,
            "nonperiodic_cells_beside_stable_orbit": len(beside),
            "nonperiodic_beside": beside[:20],
            "periodic_cells_unmapped": len(unmapped),
            "periodic_unmapped": unmapped[:20]}


def nonperiodic_text(n: dict) -> str:
    """One paragraph on the overlay runs that did not converge, from
    :func:`nonperiodic_summary` (the atlas command's summary, the report's line)."""
    if not n["unconverged_runs"]:
        return "not converged: no overlay run"
    if not n["examined_runs"]:
        return (f"not converged: {n['unconverged_runs']} overlay runs, not examined "
                f"(--lyapunov-t-end 0)")
    runs, cells = n["nonperiodic_runs"], n["nonperiodic_cells"]
    gone = n["nonperiodic_cells_without_stable_orbit"]
    sub = ", ".join(f"{c} of period {k}T" for k, c in n["subharmonic_periods"].items())
    return (f"not converged: {n['unconverged_runs']} overlay runs; by their largest Lyapunov "
            f"exponent (modulo the rotation, {n['lyapunov_t_end']:g} s more each) "
            f"{runs['quasi-periodic']} quasi-periodic, {runs['chaotic']} chaotic, "
            f"{runs['periodic']} periodic ({runs['subharmonic']} of them subharmonic"
            + (f": {sub}" if sub else "") + "). Cells marked: "
            + ", ".join(f"{c} {cells[c]} ({gone[c]} where no T-periodic orbit is stable)"
                        for c in cells)
            + f"; {n['nonperiodic_cells_beside_stable_orbit']} beside a stable orbit more than "
            f"one grid step from every boundary; {n['periodic_cells_unmapped']} cells where a "
            f"run settles on a T-periodic orbit the continuation does not have stable")
