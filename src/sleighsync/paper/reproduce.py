"""Reproduce the paper: compute the data behind Figures 3-7 for each equation set, save it,
draw the figures and write the claims report.

Data flow: :func:`compute` (ensembles + trajectories + the Floquet continuation in dphi) ->
:func:`save_data` (``DIR/data``: Parquet tables, netCDF trajectories) ->
:mod:`sleighsync.paper.figures` -> :mod:`sleighsync.paper.report`.
:func:`load_data` reads ``DIR/data`` back, so figures and the report can be redone without
integrating anything.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

from .._io import claim_folder, read_json_marker, write_atomic
from ..defaults import (
    DEFAULT_LYAP_T_END,
    DEFAULT_OVERLAY_DPHI,
    DEFAULT_OVERLAY_DRAWS,
    DEFAULT_T_MAX,
    PAPER_MODELS,  # noqa: F401 - (declared with every default)
)
from ..engine.ensemble import run_ensemble
from ..params import build_system
from ..progress import Progress
from ..simulate import trajectory_dataset

QUARTERS = (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)
FIGURES = ("fig3", "fig4", "fig5", "fig6", "fig7")


@dataclass(frozen=True)
class Config:
    """What to compute. :data:`FULL` is the paper's setup; :data:`QUICK` a coarse smoke run."""

    n_dphi: int = 360  # grid points on [0, 2 pi): 360 is 1 degree
    n_draws: int = 20  # random initial heading pairs
    t_end: float = 1000.0
    betas: tuple[float, ...] = (0.8, 1.2, 1.6, 2.0)
    n_beta_draws: int = 5
    traj_t_end: float = 1000.0
    samples_per_period: int = 128  # even: half-period shifts are whole samples
    average_periods: int = 30
    seed: int = 2021
    clip_seconds: float = 10.0  # animated gif clips for report.html (0: none)
    clip_fps: float = 10.0
    clip_size: tuple[int, int] = (480, 270)
    floquet_step: float = 2.0 * math.pi / 64  # largest continuation step in dphi [rad]
    floquet_width: float = 1e-4  # stability boundaries bisected to this bracket [rad]
    steady_t_max: float = 20_000.0  # the sweep run until steady: longest run [s]
    steady_tol: float = 1e-8  # ... and its bound on |ubar - limit| [m/s]
    basins_n_theta: int = 12  # basins in each bistable band: n x n initial headings
    atlas_beta: tuple[float, float, int] | None = (0.5, 3.0, 26)  # START, STOP, NUM
    atlas_mass: tuple[float, float, int] | None = (0.25, 4.0, 16)  # M at Omega = 1 ...
    atlas_mass_models: tuple[str, ...] = ("consistent",)  # ... for these sets
    atlas_step: float = 2.0 * math.pi / 64  # the atlas rows' largest step in dphi [rad]
    atlas_overlay_draws: int = DEFAULT_OVERLAY_DRAWS  # the atlas overlay: starts per cell ...
    atlas_overlay_dphi: int = DEFAULT_OVERLAY_DPHI  # ... on this many dphi per row
    atlas_t_max: float = DEFAULT_T_MAX  # ... each run until steady or this long [s]
    atlas_lyapunov_t_end: float = DEFAULT_LYAP_T_END  # ... the unsettled ones' exponents [s]
    name: str = "full"

    def grid(self) -> np.ndarray:
        """Delta phi grid on [0, 2 pi); multiples of pi/2 exact when n_dphi is divisible by 4."""
        k = np.arange(self.n_dphi)
        g = 2.0 * math.pi * k / self.n_dphi
        for q, v in enumerate(QUARTERS):
            g[4 * k == q * self.n_dphi] = v
        return g


FULL = Config()
"""The paper's setup: 360 values of dphi on [0, 2 pi), 20 initial-heading draws, 1000 s runs."""
QUICK = Config(n_dphi=24, n_draws=4, t_end=300.0, betas=(0.8, 2.0), n_beta_draws=2,
               traj_t_end=300.0, samples_per_period=64, average_periods=10, clip_seconds=2.0,
               clip_fps=6.0, clip_size=(320, 200), floquet_step=2.0 * math.pi / 16,
               steady_t_max=3000.0, basins_n_theta=6, atlas_beta=(1.0, 2.0, 3),
               atlas_mass=(1.0, 2.0, 2), atlas_step=2.0 * math.pi / 16, atlas_overlay_draws=2,
               atlas_overlay_dphi=8, atlas_t_max=2000.0, name="quick")
"""A coarse smoke run (``sleighsync reproduce --quick``): 24 values of dphi (15 degrees apart), 4
draws, 300 s runs; atlases over 3 values of beta (1, 1.5, 2) and 2 of M, coarse steps and
overlay."""


@dataclass
class ModelData:
    """Everything computed for one equation set.

    ``sweep``: one row per (dphi, draw), the ensemble table plus ``dphi``, ``draw``,
    ``theta0_1``, ``theta0_2``. ``beta``: the same for the beta check (plus ``beta``).
    ``traj``: sampled trajectories with a ``dphi`` dimension (the four quarters), attributes
    ``period``, ``average_periods``, ``t_end``. ``branches`` / ``boundaries``: the Floquet
    continuation in dphi (:func:`compute_stability`), ``None`` when not computed.
    ``sweep_steady``: the sweep's runs again, each until steady (its certificate within
    ``steady_tol``) or ``steady_t_max``; ``sweep`` is the paper's fixed protocol. ``bistable``:
    the bands in dphi where two heading relations are stable and the shares of initial
    headings that reach each state at the band's middle (:func:`compute_bistable`).
    ``atlas`` / ``atlas_mass``: the stability atlases over (dphi, beta) and (dphi, M at Omega =
    1) (:func:`sleighsync.paper.atlases.compute_atlases`), ``None`` when not computed.
    """

    model: str
    sweep: pd.DataFrame
    beta: pd.DataFrame
    traj: xr.Dataset
    meta: dict = field(default_factory=dict)
    branches: pd.DataFrame | None = None
    boundaries: pd.DataFrame | None = None
    sweep_steady: pd.DataFrame | None = None
    bistable: pd.DataFrame | None = None
    atlas: Any = None
    atlas_mass: Any = None

    @property
    def period(self) -> float:
        """The forcing period [s] of the data (the trajectories' ``period`` attribute)."""
        return float(self.traj.attrs["period"])


def initial_headings(config: Config) -> np.ndarray:
    """(n_draws, 2) headings uniform in [0, 2 pi), from ``config.seed`` (the same for every set)."""
    rng = np.random.default_rng(config.seed)
    return rng.uniform(0.0, 2.0 * math.pi, (config.n_draws, 2))


def _grid_table(model: str, dphis: Sequence[float], heads: np.ndarray, t_end: float,
                average_periods: int, beta: float = 1.0, steady: Config | None = None
                ) -> pd.DataFrame:
    systems = [build_system(dphi=float(d), theta0=[float(a), float(b)], model=model, beta=beta)
               for d in dphis for a, b in heads]
    if steady is None:
        tab = run_ensemble(systems, t_end, average_periods=average_periods,
                           errors="ignore").table(inputs=False)  # the report counts them
    else:
        tab = run_ensemble(systems, average_periods=average_periods, steady=True,
                           t_max=steady.steady_t_max, steady_tol=steady.steady_tol,
                           errors="ignore").table(inputs=False)
    tab.insert(0, "dphi", np.repeat(np.asarray(dphis, dtype=float), len(heads)))
    tab.insert(1, "draw", np.tile(np.arange(len(heads)), len(dphis)))
    tab.insert(2, "theta0_1", np.tile(heads[:, 0], len(dphis)))
    tab.insert(3, "theta0_2", np.tile(heads[:, 1], len(dphis)))
    tab.insert(4, "beta", beta)
    return tab


def compute_sweep(model: str, config: Config, *, steady: bool = False) -> pd.DataFrame:
    """Figures 5 and 6: every grid dphi times every initial heading pair, for ``t_end`` (the
    paper's protocol) or, with ``steady``, each run until steady or ``steady_t_max``."""
    return _grid_table(model, config.grid(), initial_headings(config), config.t_end,
                       config.average_periods, steady=config if steady else None)


def compute_beta(model: str, config: Config) -> pd.DataFrame:
    """The beta check: the four quarter dphi at each beta, the first ``n_beta_draws`` draws."""
    heads = initial_headings(config)[:config.n_beta_draws]
    return pd.concat([_grid_table(model, QUARTERS, heads, config.t_end, config.average_periods,
                                  beta=b) for b in config.betas], ignore_index=True)


def compute_trajectories(model: str, config: Config) -> xr.Dataset:
    """Figures 3, 4 and 7: draw 0's headings at the four quarter dphi, sampled T/N."""
    th = initial_headings(config)[0]
    systems = [build_system(dphi=d, theta0=[float(th[0]), float(th[1])], model=model)
               for d in QUARTERS]
    period = systems[0].period
    res = run_ensemble(systems, config.traj_t_end, average_periods=config.average_periods,
                       sample_interval=period / config.samples_per_period, errors="ignore")
    parts = []
    for k in range(len(systems)):
        ds = trajectory_dataset(res, k)
        ds.attrs = {}
        parts.append(ds)
    traj = xr.concat(parts, dim=pd.Index(list(QUARTERS), name="dphi"))
    traj["dphi"].attrs["units"] = "rad"
    traj.attrs.update(model=model, period=period, average_periods=config.average_periods,
                      t_end=config.traj_t_end, theta0_1=float(th[0]), theta0_2=float(th[1]),
                      method=res.method, rtol=res.rtol, atol=res.atol)
    return traj


def compute_stability(model: str, config: Config) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Branches of periodic orbits continued in dphi and their stability boundaries.

    :func:`sleighsync.stability.continuation.continue_dphi` seeded at the four quarter dphi from
    draw 0's headings (those of the trajectories), steps <= ``config.floquet_step``, every stability
    change bisected to ``config.floquet_width``. Returns ``(branches, boundaries)``: the
    continuation's branch table and its boundaries table, the critical multiplier split into
    ``critical_re`` / ``critical_im`` (Parquet has no complex type).
    """
    from ..stability.continuation import continue_dphi

    th = initial_headings(config)[0]
    cont = continue_dphi(build_system(theta0=[float(th[0]), float(th[1])], model=model),
                         step=config.floquet_step, width=config.floquet_width)
    bounds = cont.boundaries_table()
    cols = ["branch", "dphi", "width", "kind", "stable_side", "critical_re", "critical_im",
            "critical_modulus", "critical_angle", "sync_state", "heading_relation"]
    if len(bounds):
        z = np.array(bounds.pop("critical_multiplier").tolist(), dtype=float).reshape(-1, 2)
        bounds["critical_re"], bounds["critical_im"] = z[:, 0], z[:, 1]
        bounds = bounds[cols]
    else:
        bounds = pd.DataFrame({c: pd.Series(dtype=object if c in ("kind", "stable_side",
                                                                   "sync_state",
                                                                   "heading_relation")
                                            else float) for c in cols})
    return cont.table, bounds.reset_index(drop=True)


def compute_bistable(model: str, config: Config, branches: pd.DataFrame,
                     boundaries: pd.DataFrame) -> pd.DataFrame:
    """Where two heading relations are stable at once, and which one initial headings reach.

    From the continuation: at each end of [0, 2 pi] the band between where a branch with another
    heading relation becomes stable and where the branch stable at the end loses stability
    (:func:`sleighsync.paper.bands.sync_band`). At the band's middle, basins on a
    ``basins_n_theta`` x ``basins_n_theta`` grid of initial headings (``t_end`` runs) give the
    share of initial conditions that end in each state. One row per band (none without one).
    """
    from ..stability.basins import CLASSES, basins
    from .bands import sync_band

    th = initial_headings(config)[0]
    rows = []
    for side in ("low", "high"):
        band = sync_band(branches, boundaries, side) if len(branches) else None
        if band is None or not band.found or band.rival is None:
            continue
        a, b = sorted((band.rival.dphi, band.own.dphi))
        if b - a <= band.own.half_width + band.rival.half_width:
            continue  # the rival is born where the branch dies (a pitchfork): no overlap
        mid = 0.5 * (a + b)
        system = build_system(dphi=mid, theta0=[float(th[0]), float(th[1])], model=model)
        ds = basins(system, config.basins_n_theta, t_end=config.t_end,
                    average_periods=config.average_periods)
        k = ds["klass"].values.ravel()
        row = {"side": side, "start": a, "end": b, "dphi": mid, "own": band.relation,
               "rival": band.rival.relation, "n_initial": int(k.size)}
        row.update({f"share_{c}": float(np.mean(k == i)) for i, c in enumerate(CLASSES)})
        rows.append(row)
    return pd.DataFrame(rows)


def compute(model: str, config: Config, progress: Callable[[str], None] | None = None,
            detail: Callable[[str], None] | None = None) -> ModelData:
    """All data for one equation set; ``progress(text)`` is told each stage as it starts,
    ``detail(text)`` how far the long ones (the atlases) are."""
    say = progress or (lambda msg: None)
    t0 = time.perf_counter()
    say(f"{model}: sweep of {config.n_dphi} dphi x {config.n_draws} initial conditions, "
        f"{config.t_end:g} s each")
    t1 = time.perf_counter()
    sweep = compute_sweep(model, config)
    t2 = time.perf_counter()
    say(f"{model}: the same sweep, each run until steady (at most {config.steady_t_max:g} s)")
    sweep_steady = compute_sweep(model, config, steady=True)
    t3 = time.perf_counter()
    say(f"{model}: beta check at beta = {', '.join(f'{b:g}' for b in config.betas)}")
    beta = compute_beta(model, config)
    say(f"{model}: trajectories at the four quarter dphi")
    traj = compute_trajectories(model, config)
    say(f"{model}: Floquet continuation in dphi (step {config.floquet_step:.3g} rad, "
        f"boundaries to {config.floquet_width:g} rad)")
    branches, boundaries = compute_stability(model, config)
    say(f"{model}: basins in the bistable bands")
    bistable = compute_bistable(model, config, branches, boundaries)
    at_beta = at_mass = None
    if config.atlas_beta is not None or config.atlas_mass is not None:
        from .atlases import compute_atlases

        at_beta, at_mass = compute_atlases(model, config, say, detail)
    meta = {"config": config.name, "wall_time": time.perf_counter() - t0,
            "n_runs": len(sweep) + len(sweep_steady) + len(beta) + traj.sizes["dphi"],
            "n_orbits": len(branches), "sweep_seconds": t2 - t1,
            "steady_sweep_seconds": t3 - t2}
    return ModelData(model, sweep, beta, traj, meta, branches, boundaries, sweep_steady,
                     bistable, at_beta, at_mass)


# ------------------------------------------------------------------------------------------------
# files
def suffix(model: str) -> str:
    """File-name suffix: none for the consistent set, ``-as-printed`` etc. for the others."""
    return "" if model == "consistent" else f"-{model}"


OPTIONAL_TABLES = ("branches", "boundaries", "sweep_steady", "bistable")
ATLAS_FILES = {"atlas": "atlas-beta", "atlas_mass": "atlas-M"}
"""The atlases of :class:`ModelData` and their file names (``DIR/data/NAME{suffix}.nc``, and
the figures ``DIR/NAME{suffix}.png``)."""


def save_data(data: ModelData, out: str) -> list[str]:
    """Write ``out/data/{sweep,beta}{suffix}.parquet``, ``traj{suffix}.nc`` and, when computed,
    ``{branches,boundaries,sweep-steady,bistable}{suffix}.parquet`` and the atlases
    ``{atlas-beta,atlas-M}{suffix}.nc`` (:func:`sleighsync.stability.atlas.load_atlas`
    reads them)."""
    d = os.path.join(out, "data")
    os.makedirs(d, exist_ok=True)
    sfx = suffix(data.model)
    paths = [os.path.join(d, f"sweep{sfx}.parquet"), os.path.join(d, f"beta{sfx}.parquet"),
             os.path.join(d, f"traj{sfx}.nc")]
    write_atomic(paths[0], lambda p: data.sweep.to_parquet(p, index=False))
    write_atomic(paths[1], lambda p: data.beta.to_parquet(p, index=False))
    write_atomic(paths[2], lambda p: data.traj.to_netcdf(p, engine="h5netcdf"))
    for name in OPTIONAL_TABLES:
        tab = getattr(data, name)
        if tab is not None:
            paths.append(os.path.join(d, f"{name.replace('_', '-')}{sfx}.parquet"))
            write_atomic(paths[-1], lambda p, t=tab: t.to_parquet(p, index=False))
    for name, fname in ATLAS_FILES.items():
        at = getattr(data, name)
        if at is not None:
            paths.append(at.save(os.path.join(d, f"{fname}{sfx}.nc")))
    return paths


def load_data(out: str, model: str) -> ModelData:
    """Read what :func:`save_data` wrote (to replot without rerunning)."""
    d = os.path.join(out, "data")
    sfx = suffix(model)
    with xr.open_dataset(os.path.join(d, f"traj{sfx}.nc"), engine="h5netcdf") as ds:
        traj = ds.load()
    extra = {}
    for name in OPTIONAL_TABLES:  # absent in data written by older versions
        path = os.path.join(d, f"{name.replace('_', '-')}{sfx}.parquet")
        extra[name] = pd.read_parquet(path) if os.path.exists(path) else None
    for name, fname in ATLAS_FILES.items():
        path = os.path.join(d, f"{fname}{sfx}.nc")
        if os.path.exists(path):
            from ..stability.atlas import load_atlas

            extra[name] = load_atlas(path)
    return ModelData(model, pd.read_parquet(os.path.join(d, f"sweep{sfx}.parquet")),
                     pd.read_parquet(os.path.join(d, f"beta{sfx}.parquet")), traj, **extra)


def save_figures(data: ModelData, out: str) -> dict[str, str]:
    """Draw fig3-fig7 (and the atlases, when computed) for one set as PNG and PDF; returns
    {figure name: PNG path}. (The figures are not pyplot's: no backend is chosen, nothing to
    close.)"""
    from . import figures

    pngs = {}
    sfx = suffix(data.model)
    for name in FIGURES:
        fig = figures.draw(name, data)
        for ext in ("png", "pdf"):
            path = os.path.join(out, f"{name}{sfx}.{ext}")
            write_atomic(path, lambda p, e=ext, f=fig: f.savefig(p, format=e, dpi=110))
            if ext == "png":
                pngs[name] = path
    for name, fname in ATLAS_FILES.items():
        at = getattr(data, name)
        if at is None:
            continue
        from ..stability.plots import plot_atlas

        fig = plot_atlas(at)
        fig.suptitle(f"stability atlas over (dphi, {at.parameter}), {data.model} equations"
                     + (" at Omega = 1 rad/s" if at.parameter == "M" else ""), fontsize=10)
        for ext in ("png", "pdf"):
            path = os.path.join(out, f"{fname}{sfx}.{ext}")
            write_atomic(path, lambda p, e=ext, f=fig: f.savefig(p, format=e, dpi=110,
                                                                 bbox_inches="tight"))
            if ext == "png":
                pngs[fname] = path
    return pngs


def save_clips(model: str, config: Config, out: str) -> dict[str, str]:
    """Animated gifs of draw 0 at dphi = 0 and pi (end of the run) via
    :func:`sleighsync.animate.render_clip`; returns {caption: path}."""
    from ..animate import render_clip

    th = initial_headings(config)[0]
    clips = {}
    for d, lab in ((0.0, "0"), (math.pi, "pi")):
        system = build_system(dphi=d, theta0=[float(th[0]), float(th[1])], model=model)
        path = os.path.join(out, "clips", f"dphi-{lab}{suffix(model)}.gif")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        t1 = config.traj_t_end
        render_clip(system, path, t1 - config.clip_seconds, t1, fps=config.clip_fps,
                    t_end=t1, size=config.clip_size)
        clips[f"{model} equations, dphi = {lab}, last {config.clip_seconds:g} s"] = path
    return clips


# ------------------------------------------------------------------------------------------------
def _cpu_seconds() -> float:
    """CPU time of this process and of its children that have ended (worker processes)."""
    import resource

    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


class StageClock:
    """Wall and CPU time of consecutive stages: :meth:`mark` ends the open stage and opens the
    next; ``rows`` holds ``(label, wall seconds, CPU seconds)`` of every ended stage."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, float, float]] = []
        self._open: tuple[str, float, float] | None = None

    def mark(self, label: str) -> None:
        """End the open stage (if any) and open ``label``."""
        self.close()
        self._open = (label, time.perf_counter(), _cpu_seconds())

    def close(self) -> None:
        """End the open stage."""
        if self._open is not None:
            label, wall, cpu = self._open
            self.rows.append((label, time.perf_counter() - wall, _cpu_seconds() - cpu))
            self._open = None

    def table(self) -> str:
        """The stages as a Markdown table, with the total and each stage's share of the wall
        time."""
        total = sum(r[1] for r in self.rows) or 1.0
        lines = ["| stage | wall [s] | CPU [s] | CPU / wall | share |", "|---|---:|---:|---:|---:|"]
        for label, wall, cpu in self.rows:
            lines.append(f"| {label} | {wall:.1f} | {cpu:.1f} | "
                         f"{cpu / wall if wall > 0 else 0.0:.2f} | {wall / total:.0%} |")
        wall = sum(r[1] for r in self.rows)
        cpu = sum(r[2] for r in self.rows)
        lines.append(f"| total | {wall:.1f} | {cpu:.1f} | {cpu / wall if wall > 0 else 0.0:.2f}"
                     " | 100% |")
        return "\n".join(lines)


MANIFEST = "manifest.json"


def _replace_manifest(out: str, files: list[str], models: list[str], config: str) -> None:
    """Record this run's files in ``out/manifest.json`` and remove the files an earlier run
    into the same folder listed but this one did not write (another equation set's figures,
    say), so the folder holds one consistent reproduction. Only files of a manifest are ever
    removed."""
    rel = sorted({os.path.relpath(f, out) for f in files})
    path = os.path.join(out, MANIFEST)
    try:
        with open(path) as fh:
            old = json.load(fh).get("files", [])
    except (OSError, ValueError, AttributeError):
        old = []
    for f in set(old) - set(rel):
        full = os.path.normpath(os.path.join(out, f))
        if os.path.commonpath([os.path.abspath(full), os.path.abspath(out)]) == \
                os.path.abspath(out) and os.path.isfile(full):
            os.unlink(full)
    doc = json.dumps({"models": models, "config": config, "files": rel}, indent=1) + "\n"

    def write(tmp: str) -> None:
        with open(tmp, "w") as fh:
            fh.write(doc)

    write_atomic(path, write)


def _is_reproduction(out: str) -> bool:
    """Whether ``out/manifest.json`` is a reproduction's manifest (its marker)."""
    doc = read_json_marker(os.path.join(out, MANIFEST))
    return isinstance(doc, dict) and isinstance(doc.get("files"), list) \
        and isinstance(doc.get("models"), list)


def claim_out(out: str) -> None:
    """Make ``out`` a reproduction's folder, or refuse: a new or empty folder gets the marker
    (a manifest listing no file yet) before anything else is written; a folder that has one is
    an earlier reproduction, taken over; any other folder is refused with ``ValueError`` (its
    files are the user's: none is overwritten or removed)."""
    claim_folder(out, MANIFEST, _is_reproduction, {"models": [], "config": None, "files": []},
                 "sleighsync reproduction")


def reproduce(out: str, models: Sequence[str] = PAPER_MODELS, *, config: Config = FULL,
              quiet: bool = False) -> dict:
    """Compute, save, draw and report every set in ``models`` into ``out``: a new or empty
    folder, or one of an earlier reproduction (:func:`claim_out`; any other is refused).

    Returns ``{"files": [...], "wall_time": s, "verdicts": {claim: {model: verdict}},
    "stages": StageClock}`` (the wall and CPU time of every stage).
    """
    from . import report

    models = list(models)
    for m in models:
        if m not in PAPER_MODELS:
            raise ValueError(f"`model` must be one of {', '.join(PAPER_MODELS)} or all; "
                             f"got {m!r}")
    claim_out(out)
    t0 = time.perf_counter()
    prog = Progress("reproduce", 4 * len(models) + 1, unit="stages", quiet=quiet,
                    transient=False, eta=False)
    clock = StageClock()

    def note(msg: str) -> None:
        clock.mark(msg)
        prog.note(msg)

    files: list[str] = []
    datas: dict[str, ModelData] = {}
    pngs: dict[str, dict[str, str]] = {}
    clips: dict[str, str] = {}
    try:
        for m in models:
            data = compute(m, config, note, prog.note)
            prog.advance()
            datas[m] = data
            note(f"{m}: saving data")
            files += save_data(data, out)
            prog.advance()
            note(f"{m}: figures")
            pngs[m] = save_figures(data, out)
            files += [p[:-4] + e for p in pngs[m].values() for e in (".png", ".pdf")]
            prog.advance()
            if config.clip_seconds > 0:
                note(f"{m}: animations")
                new = save_clips(m, config, out)
                clips.update(new)
                files += list(new.values())
            prog.advance()
        note("claims report")
        wall = time.perf_counter() - t0
        rep = report.build(datas, config=config, wall_time=wall)
        files += report.write(rep, out, pngs, clips)
        prog.advance()
    finally:
        clock.close()
        prog.close()
    _replace_manifest(out, files, models, config.name)
    wall = time.perf_counter() - t0
    if not quiet:
        print(f"reproduce ({config.name}): {len(files)} files in {out} in {wall:.1f} s",
              file=sys.stderr)
    return {"files": files, "wall_time": wall, "verdicts": report.verdict_table(rep),
            "stages": clock}
