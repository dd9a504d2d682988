"""The atlas's brute-force overlay: a coarse ensemble of long runs from random initial headings
over ``(value, dphi)``, each final state classified, the runs that do not settle classified by
their Lyapunov exponent, and the comparison with the continuation
(:mod:`sleighsync.stability.atlas`, which re-exports these names).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

from ..defaults import DEFAULT_OVERLAY_DPHI, DEFAULT_OVERLAY_DRAWS
from ..engine.ensemble import run_ensemble
from ..params import System
from .lyapunov import DEFAULT_LYAP_T_END, MAX_RENORMALIZATIONS, N_BLOCKS
from .parameter import Parameter, parameter

OVERLAY_CLASSES = ("opposed", "aligned", "drifting", "other", "failed")
"""Codes of the overlay's runs: the state a run from random initial headings ended in."""
LYAPUNOV_CLASSES = ("chaotic", "quasi-periodic", "periodic")
"""Codes of the overlay's ``lyapunov_class``: what a run that did not converge is (from its
largest Lyapunov exponent modulo the rotation, :mod:`.lyapunov`; -1: not examined)."""
NONPERIODIC = ("chaotic", "quasi-periodic", "subharmonic")
"""What the atlas marks where overlay runs settle on no T-periodic orbit: chaos, a
quasi-periodic torus, or a subharmonic (a periodic orbit of 2 or more forcing periods, which the
continuation of T-periodic orbits does not follow)."""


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
    if system is not None and t > MAX_RENORMALIZATIONS * system.period:
        raise ValueError(f"`lyapunov_t_end` = {t:g} s is longer than the "
                         f"{MAX_RENORMALIZATIONS:,} forcing periods an exponent may run "
                         f"({MAX_RENORMALIZATIONS * system.period:.4g} s{where})")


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
    if system.n != 2:
        raise ValueError(f"the overlay needs exactly two sleighs (its classes opposed, aligned "
                         f"and drifting are those of one pair), got n_sleighs = {system.n}")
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


def compare_overlay(at: Any) -> dict[str, Any]:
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


def nonperiodic_cells(at: Any) -> np.ndarray:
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


def nonperiodic_summary(at: Any) -> dict[str, Any]:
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
