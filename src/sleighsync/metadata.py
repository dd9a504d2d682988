"""What every number sleighsync writes means: units and names (CF conventions), and the inputs a
result table carries.

The parameter declarations of :mod:`sleighsync.params` give the units and descriptions of the
inputs; :data:`SUMMARY` gives those of the summary fields. :func:`input_columns` finds the inputs
that vary over a batch (so a table carries what it was computed from), :func:`summary_dataset`
turns a summary table into an xarray Dataset whose coordinates are those inputs (an N-d grid
when they form one), :func:`sleigh_variables` writes the per-sleigh parameters as variables along
``sleigh`` (netCDF attributes cannot hold per-sleigh arrays in a CF-friendly way).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .engine.layout import GLOBAL_SUMMARY, SLEIGH_SUMMARY
from .params import FORCING_PARAMS, PLATFORM_PARAMS, SLEIGH_PARAMS, System

if TYPE_CHECKING:  # pandas and xarray load when a table or a Dataset is made, not on import
    import pandas as pd
    import xarray as xr

CONVENTIONS = "CF-1.10"

# units in the UDUNITS syntax CF asks for, and a long name, for every summary field: the engine's
# from its declaration, then the fields the result table adds
SUMMARY: dict[str, tuple[str, str]] = {
    **{f.name: (f.units, f.long_name) for f in SLEIGH_SUMMARY + GLOBAL_SUMMARY},
    "heading_difference": ("rad", "thetabar_2 - thetabar_1 wrapped to (-pi, pi]"),
    "converged": ("1", "window averages within steady_tol of their limits"),
}
"""Units (UDUNITS syntax, as CF asks) and a long name for every summary field: ``name -> (units,
long_name)``."""
# the fields that are labels or counts: a long name (and units "1" for the counts)
LABELS: dict[str, str] = {
    "model": "equation set (consistent, as-printed, as-printed-signfix, fixed)",
    "status": "how the run ended (ok, or why it stopped early)",
    "steady_state": "steady-state class of the certificate (geometric, no_decay, too_short)",
    "quality": "failed balance checks (ok, momentum, power, constraint joined by +; n/a)",
}
COUNTS: dict[str, str] = {
    "n_sleighs": "number of sleighs",
    "average_periods": "whole forcing periods in the averaging window",
}
SHORT_NAMES: dict[str, str] = {
    # summary fields
    "ubar": "mean forward speed", "omegabar": "mean yaw rate", "thetabar": "mean heading",
    "u2bar": "mean squared speed", "omega2bar": "mean squared yaw rate",
    "umin": "least forward speed", "umax": "largest forward speed",
    "platform_amplitude": "platform amplitude", "res_momentum": "momentum residual",
    "res_power": "power residual", "res_constraint": "constraint residual",
    "res_momentum_abs": "momentum residual", "res_power_abs": "power residual",
    "n_steps": "accepted steps", "n_rejected": "rejected steps", "n_fev": "field evaluations",
    "t_reached": "time reached", "average_window_start": "averaging window start",
    "steady_residual": "steady-state residual", "decay_rate": "decay rate per period",
    "drift_per_period": "heading drift per period", "steady_class": "steady-state class",
    "heading_difference": "heading difference", "converged": "converged",
    # inputs
    "dphi": "torque phase difference", "m": "sleigh mass", "I": "moment of inertia",
    "b": "contact to centre of mass", "c": "speed damping", "c_r": "yaw-rate damping",
    "B": "torque amplitude", "phi": "torque phase", "dOmega": "detuning",
    "theta0": "initial heading", "u0": "initial forward speed", "omega0": "initial yaw rate",
    "x0": "initial x", "y0": "initial y", "M": "platform mass", "K": "spring stiffness",
    "X0": "initial platform X", "Y0": "initial platform Y", "Xdot0": "initial platform Xdot",
    "Ydot0": "initial platform Ydot", "beta": "frequency ratio beta",
    "Omega": "forcing frequency",
    # the trajectory's variables
    "X": "platform X", "Y": "platform Y", "Xdot": "platform velocity X",
    "Ydot": "platform velocity Y", "u": "forward speed", "omega": "yaw rate",
    "theta": "heading", "x": "sleigh x", "y": "sleigh y", "tau": "rotor torque",
    "time": "time",
    # labels and counts
    "model": "equation set", "status": "run status", "steady_state": "steady-state class",
    "quality": "balance checks", "n_sleighs": "number of sleighs",
    "average_periods": "periods averaged", "sleigh": "sleigh", "run": "run",
}
"""A ``long_name`` of a few words for every variable sleighsync writes (what a plot's axis
says); the full explanation goes in the variable's ``description``."""
MAX_SHORT_NAME = 30
"""The longest ``long_name`` [characters]: xarray's plots wrap an axis label at 30."""


def cf_attrs(name: str, text: str, units: str | None = None) -> dict[str, str]:
    """The CF attributes of variable ``name``: its short ``long_name`` (:data:`SHORT_NAMES`,
    else ``text``), ``text`` as the ``description`` and ``units`` when given."""
    out = {"long_name": SHORT_NAMES.get(name, text), "description": text}
    if units is not None:
        out["units"] = units
    return out


FLAGS = {"steady_class": ((0, 1, 2), "geometric no_decay too_short"),
         "status_code": ((0, 1, 2, 3),
                         "ok non_finite_state step_size_underflow too_many_steps")}
INPUT_NAMES = ("dphi", *SLEIGH_PARAMS, *PLATFORM_PARAMS, "beta", "Omega")


def cf_units(unit: str) -> str:
    """A declaration's unit in UDUNITS syntax (``kg m^2`` -> ``kg m2``; empty -> ``1``)."""
    return unit.replace("^", "") if unit else "1"


def _input_values(system: System) -> dict[str, Any]:
    d: dict[str, Any] = {"dphi": system.dphi}
    for name in SLEIGH_PARAMS:
        d[name] = system.sleigh_values(name)
    for name in PLATFORM_PARAMS:
        d[name] = getattr(system.platform, name)
    d["beta"] = system.forcing.beta if system.forcing.Omega is None else math.nan
    d["Omega"] = system.Omega
    return d


def input_columns(systems: Sequence[System]) -> pd.DataFrame:
    """The inputs of ``systems`` that are not the same for all of them, one column each
    (per-sleigh ones as ``NAME_i``, 1-based, NaN past a system's own sleighs), plus ``dphi``
    and the initial headings ``theta0_i`` always (they define a run of the paper's kind)."""
    vals = [_input_values(s) for s in systems]
    n_max = max(s.n for s in systems)
    cols: dict[str, list] = {}
    for name in INPUT_NAMES:
        seq = [v[name] for v in vals]
        always = name in ("dphi", "theta0")
        if not always and all(_same(x, seq[0]) for x in seq):
            continue
        if name in SLEIGH_PARAMS:
            for i in range(n_max):
                cols[f"{name}_{i + 1}"] = [float(x[i]) if i < len(x) else math.nan
                                           for x in seq]
        else:
            cols[name] = [float(x) for x in seq]
    import pandas as pd

    return pd.DataFrame(cols)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, tuple) or isinstance(b, tuple):
        return tuple(a) == tuple(b) if isinstance(a, tuple) and isinstance(b, tuple) else False
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a)
                      and math.isnan(b))


def _attrs_of(name: str) -> dict[str, Any]:
    base = name.rsplit("_", 1)[0] if name.rsplit("_", 1)[-1].isdigit() else name
    if base in SUMMARY:
        u, ln = SUMMARY[base]
        return cf_attrs(base, ln, u)
    for decl in (SLEIGH_PARAMS, PLATFORM_PARAMS, FORCING_PARAMS):
        if base in decl:
            return cf_attrs(base, decl[base].description, cf_units(decl[base].unit))
    if base == "dphi":
        return cf_attrs("dphi", "torque phase difference phi_2 - phi_1", "rad")
    if name in LABELS:
        return cf_attrs(name, LABELS[name])
    if name in COUNTS:
        return cf_attrs(name, COUNTS[name], "1")
    if name == "sleigh":
        return cf_attrs(name, "sleigh number (1-based)", "1")
    if name == "run":
        return cf_attrs(name, "run number (0-based, the order of the inputs)", "1")
    return {}


def summary_dataset(table: pd.DataFrame, inputs: Sequence[str], n_max: int) -> xr.Dataset:
    """A summary table as a Dataset: per-sleigh fields (``NAME_i``) become variables along
    ``sleigh``; the ``inputs`` are the coordinates. When the inputs that are scalars per run form
    a full grid (every combination once) the Dataset is N-d over them (``.sel(dphi=...)``),
    else it runs over ``run`` with the inputs as coordinates along it. Units, long names and
    flag meanings follow CF."""
    import xarray as xr

    df = table.reset_index(drop=True)
    inputs = [c for c in inputs if c in df]
    grid = _independent(df, inputs)
    per = sorted({c.rsplit("_", 1)[0] for c in df.columns
                  if c.rsplit("_", 1)[-1].isdigit() and c not in inputs
                  and c.rsplit("_", 1)[0] in SUMMARY})
    is_grid = bool(grid) and df.set_index(grid).index.is_unique and \
        math.prod(df[c].nunique() for c in grid) == len(df)
    dims: tuple[str, ...] = tuple(grid) if is_grid else ("run",)
    if is_grid:
        df = df.sort_values(grid).reset_index(drop=True)
        shape = tuple(df[c].nunique() for c in grid)
        coords: dict[str, Any] = {c: np.sort(df[c].unique()) for c in grid}
        for c in inputs:  # inputs fixed by the grid's (phi_2 by dphi, Omega by K): along it
            if c not in grid:
                coords[c] = (dims, df[c].to_numpy().reshape(shape))
    else:
        shape = (len(df),)
        coords = {"run": np.arange(len(df))}
        coords.update({c: ("run", df[c].to_numpy()) for c in inputs})
    data: dict[str, Any] = {}
    sleighs = np.arange(1, n_max + 1)
    for name in SLEIGH_PARAMS:  # phi_1, phi_2 -> phi along sleigh (unless one is a grid axis)
        cols = [f"{name}_{i}" for i in sleighs]
        if any(c in coords for c in cols if c in grid) or not any(c in coords for c in cols):
            continue
        arr = np.stack([df[c].to_numpy(float) if c in df else np.full(len(df), np.nan)
                        for c in cols], axis=-1)
        for c in cols:
            coords.pop(c, None)
        coords[name] = ((*dims, "sleigh"), arr.reshape(*shape, n_max))
    for name in per:
        arr = np.stack([df[f"{name}_{i}"].to_numpy(float) if f"{name}_{i}" in df
                        else np.full(len(df), np.nan) for i in sleighs], axis=-1)
        data[name] = ((*dims, "sleigh"), arr.reshape(*shape, n_max))
    skip = set(inputs) | {f"{p}_{i}" for p in per for i in sleighs}
    for c in df.columns:
        if c in skip or c in grid:
            continue
        col = df[c].to_numpy()
        if col.dtype == object:
            col = col.astype(str)
        data[c] = (dims, col.reshape(shape))
    coords["sleigh"] = sleighs
    ds = xr.Dataset(data, coords=coords)
    for name in list(ds.variables):
        ds[name].attrs.update(_attrs_of(str(name)))
    for name, (values, meanings) in FLAGS.items():
        if name in ds:
            ds[name].attrs.update(flag_values=np.array(values, dtype=ds[name].dtype),
                                  flag_meanings=meanings)
    ds.attrs["Conventions"] = CONVENTIONS
    return ds


def _independent(df: pd.DataFrame, inputs: Sequence[str]) -> list[str]:
    """The inputs that vary independently, in order: each one that the ones before it do not
    already fix (``phi_2`` is fixed by ``dphi``, ``Omega`` by ``K`` at a fixed ``beta``)."""
    chosen: list[str] = []
    for c in inputs:
        if df[c].nunique(dropna=False) < 2:
            continue
        if chosen and (df.groupby(chosen, dropna=False)[c].nunique(dropna=False) <= 1).all():
            continue
        chosen.append(c)
    return chosen


def sleigh_variables(system: System) -> dict[str, Any]:
    """The per-sleigh parameters of ``system`` as Dataset variables along ``sleigh``."""
    import xarray as xr

    out = {}
    for name, decl in SLEIGH_PARAMS.items():
        out[name] = xr.Variable("sleigh", np.array(system.sleigh_values(name), dtype=float),
                                cf_attrs(name, decl.description, cf_units(decl.unit)))
    return out


def scalar_attrs(system: System) -> dict[str, Any]:
    """The scalar inputs of ``system`` (platform, forcing, model) as global attributes."""
    d: dict[str, Any] = {"model": system.model, "n_sleighs": system.n}
    for name in PLATFORM_PARAMS:
        d[name] = float(getattr(system.platform, name))
    d["beta"] = float(system.forcing.beta)
    d["Omega"] = float(system.Omega)
    d["dphi"] = float(system.dphi)
    return d
