"""Continuation of relative periodic orbits (:mod:`.floquet`) in any one parameter.

:func:`continue_orbits` seeds branches from long runs at given parameter values, follows each
both ways (:mod:`.arclength`: pseudo-arclength around folds, or natural-parameter steps),
locates every change of stability (and every other bifurcation it passes) to a given width,
and switches branches at the pitchforks of the symmetric branches, where the drifting mirror
pairs are born. :func:`continue_dphi` is the continuation in the torque phase difference.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from ..angles import wrap_angle
from ..defaults import CONTINUATION_METHODS as METHODS  # (declared with every default)
from ..defaults import DEFAULT_BOUNDARY_WIDTH as DEFAULT_WIDTH
from ..defaults import DEFAULT_STARTS
from ..limits import MAX_TASKS, check_count, check_memory, check_tasks, check_tolerances
from ..params import System, build_system
from . import arclength as al
from . import branch as bp
from .floquet import (
    DEFAULT_ATOL,
    DEFAULT_RTOL,
    MAX_NEWTON_ITER,
    Orbit,
    SolverError,
    _active,
    find_orbit,
    named_inputs,
)
from .parameter import Parameter, parameter

END_SNAP = 1e-3
"""A drifting branch's end (estimated from its last orbits) is identified with a located
pitchfork of a symmetric branch when they are this close (and within the estimate's error)."""


def with_dphi(system: System, dphi: float) -> System:
    """The same system with ``phi_i = phi_1 + i dphi`` (sleigh ``i`` 0-based)."""
    return Parameter("dphi").set(system, dphi)


@dataclass
class Boundary:
    """A change of stability, another bifurcation, or the end of a branch.

    ``value`` is the varied parameter's value there (``parameter`` names it), ``dphi`` the
    system's phase difference there (the same as ``value`` in a continuation in dphi);
    ``width`` the bracket in the parameter (for an estimated end: twice the estimate's error).
    """

    branch: int
    dphi: float
    width: float
    kind: str
    stable_side: str  # "below" or "above": the side of `value` where the branch is stable
    critical_multiplier: complex
    sync_state: str
    heading_relation: str
    value: float = math.nan
    parameter: str = "dphi"
    stability_change: bool = True
    joins: int | None = None  # a drifting branch's end: the symmetric branch it joins
    regime: str = ""  # the branch's: opposed, aligned, drifting (Orbit.regime)
    s: float = math.nan  # where on the branch (arclength, as the table's column s)
    x: np.ndarray | None = field(default=None, repr=False)  # the orbit there (arclength.Point.x)
    theta_hold: np.ndarray | None = field(default=None, repr=False)  # its phase condition

    def to_dict(self) -> dict[str, Any]:
        """The boundary as plain data (JSON): the fields, the critical multiplier as ``[re, im]``
        and its modulus and angle [rad]."""
        z = self.critical_multiplier
        return {"branch": self.branch, "dphi": self.dphi, "value": self.value,
                "parameter": self.parameter, "width": self.width,
                "kind": self.kind, "stable_side": self.stable_side,
                "stability_change": self.stability_change,
                "critical_multiplier": [float(z.real), float(z.imag)],
                "critical_modulus": float(abs(z)), "critical_angle": float(np.angle(z)),
                "sync_state": self.sync_state, "heading_relation": self.heading_relation,
                "regime": self.regime, "joins": self.joins, "s": self.s}


@dataclass(frozen=True)
class BranchEnd:
    """Where one way of one branch stopped and why: ``value`` of the parameter there,
    ``direction`` (+1 up, -1 down in the parameter at the seed), ``reason`` (an end of
    :class:`~.arclength.Leg`: ``span``, ``closed``, ``drift changes sign``, ``no continuous
    orbit``, ``points``), ``detail`` in words, ``complete`` (the branch was followed as far as
    it goes: :data:`~.arclength.COMPLETE_ENDS`)."""

    branch: int
    direction: int
    value: float
    reason: str
    detail: str
    complete: bool

    def to_dict(self) -> dict[str, Any]:
        """The end as plain data (JSON)."""
        return {"branch": self.branch, "direction": self.direction, "value": self.value,
                "reason": self.reason, "detail": self.detail, "complete": self.complete}

    def text(self, label: str) -> str:
        """One line: ``branch 0 stopped at beta = 65.6179 going up: ...``."""
        way = "up" if self.direction > 0 else "down"
        return f"branch {self.branch} stopped at {label} = {self.value:.6g} going {way}: " \
               f"{self.detail or self.reason}"


@dataclass
class Continuation:
    """Branch table (one row per computed orbit), the stability boundaries and branch ends,
    every located bifurcation (``bifurcations``, a superset), the orbits; where each branch
    stopped and why (``ends``), and the starts at which no orbit was found (``failed_starts``:
    ``(value, why)``). Boundaries are known only where a branch went: :attr:`complete` says
    whether every branch was followed as far as it goes, :attr:`covered` which parts of
    ``span`` the branches cover."""

    table: pd.DataFrame
    boundaries: list[Boundary]
    orbits: list[Orbit]
    bifurcations: list[Boundary] | None = None
    parameter: str = "dphi"
    span: tuple[float, float] = (0.0, 2 * math.pi)
    ends: list[BranchEnd] = field(default_factory=list)
    failed_starts: list[tuple[float, str]] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """Every branch followed as far as it goes (span ends, closed, into a pitchfork), and an
        orbit found at every start."""
        return all(e.complete for e in self.ends) and not self.failed_starts \
            and len(self.table) > 0

    @property
    def covered(self) -> list[tuple[float, float]]:
        """The parts of ``span`` some branch passes through (merged, increasing)."""
        t = self.table
        if not len(t):
            return []
        parts = sorted((float(g["value"].min()), float(g["value"].max()))
                       for _, g in t.groupby("branch"))
        out = [parts[0]]
        for lo, hi in parts[1:]:
            if lo <= out[-1][1]:
                out[-1] = (out[-1][0], max(out[-1][1], hi))
            else:
                out.append((lo, hi))
        return out

    def coverage_text(self) -> str:
        """One line: what the branches covered of ``span`` and, for an incomplete continuation,
        where and why each branch stopped early ("" for a complete one)."""
        if self.complete:
            return ""
        lab = self.parameter
        cov = ", ".join(f"{lo:.6g} to {hi:.6g}" for lo, hi in self.covered) or "nothing"
        head = f"covered {lab} {cov} of {self.span[0]:.6g} to {self.span[1]:.6g}"
        parts = [e.text(lab) for e in self.ends if not e.complete]
        parts += [f"no orbit found at the start {lab} = {v:.6g} ({why})"
                  for v, why in self.failed_starts]
        return head + (": " + "; ".join(parts) if parts else "")

    def __repr__(self) -> str:
        n_branches = self.table["branch"].nunique() if len(self.table) else 0
        at = ", ".join(f"{b.value:.4f}" for b in self.boundaries[:8])
        more = ", ..." if len(self.boundaries) > 8 else ""
        unit = " rad" if self.parameter == "dphi" else ""
        early = "" if self.complete else f"; INCOMPLETE: {self.coverage_text()}"
        return (f"<Continuation: {len(self.table)} orbits on {n_branches} branch(es), "
                f"{len(self.boundaries)} boundaries"
                + (f" at {self.parameter} = {at}{more}{unit}" if at else "") + early + ">")

    def _repr_html_(self) -> str:
        import html

        bt = self.boundaries_table()
        return (f"<p>{html.escape(repr(self))}</p>"
                + (bt.to_html(index=False) if len(bt) else "")
                + self.table.head(10).to_html(index=False))

    def boundaries_table(self) -> pd.DataFrame:
        """The boundaries as a DataFrame, one row of :meth:`Boundary.to_dict` each (no columns when
        no boundary was found)."""
        return pd.DataFrame([b.to_dict() for b in self.boundaries])

    def stable_intervals(self) -> list[Interval]:
        """Where each branch is stable: see :func:`stable_intervals`."""
        return stable_intervals(self)


@dataclass(frozen=True)
class Interval:
    """A stretch of one branch on which its orbits are stable: ``lo <= hi`` in the parameter,
    each end's kind (a bifurcation's, ``span end``, ``first/last orbit found``) and half-width
    (its uncertainty)."""

    branch: int
    regime: str
    lo: float
    hi: float
    lo_kind: str
    hi_kind: str
    lo_error: float = 0.0
    hi_error: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The interval as plain data (JSON, a table row)."""
        return {"branch": self.branch, "regime": self.regime, "lo": self.lo, "hi": self.hi,
                "lo_kind": self.lo_kind, "hi_kind": self.hi_kind, "lo_error": self.lo_error,
                "hi_error": self.hi_error}


def _edge(s: np.ndarray, v: np.ndarray, bb: list[Boundary], span: tuple[float, float],
          k_in: int, k_out: int | None, end_side: int) -> tuple[float, str, float]:
    """The end of a stable run at orbit ``k_in``: the boundary between it and the unstable
    orbit ``k_out`` (by arclength), or (``k_out`` None) the branch's own end beyond it."""
    if k_out is None:
        beyond = [x for x in bb if (x.s - s[k_in]) * end_side > 0]
        if beyond:
            x = min(beyond, key=lambda q: abs(q.s - s[k_in]))
            return x.value, x.kind, 0.5 * x.width
        at_end = abs(v[k_in] - span[0]) < 1e-9 or abs(v[k_in] - span[1]) < 1e-9
        return float(v[k_in]), "span end" if at_end else "last orbit found", 0.0
    a, c = sorted((s[k_in], s[k_out]))
    inside = [x for x in bb if a <= x.s <= c]
    if inside:
        x = min(inside, key=lambda q: abs(q.s - s[k_in]))
        return x.value, x.kind, 0.5 * x.width
    return float(0.5 * (v[k_in] + v[k_out])), "between two orbits", 0.5 * abs(v[k_out] - v[k_in])


def stable_intervals(cont: Continuation) -> list[Interval]:
    """The stable stretches of every branch, in the parameter.

    A run of consecutive stable orbits (along the arclength) ends at the located boundary
    between its last stable and the next unstable orbit, at the end of the span, or where the
    branch ends (a fold, a pitchfork a drifting branch joins, no orbit found further).
    """
    out: list[Interval] = []
    t = cont.table
    if not len(t):
        return out
    for b, g in t.groupby("branch", sort=True):
        g = g.sort_values("s")
        s = g["s"].to_numpy(float)
        v = g["value"].to_numpy(float)
        st = g["stable"].to_numpy(bool)
        bb = [x for x in cont.boundaries if x.branch == b]

        k = 0
        while k < len(s):
            if not st[k]:
                k += 1
                continue
            j = k
            while j + 1 < len(s) and st[j + 1]:
                j += 1
            e1 = _edge(s, v, bb, cont.span, k, k - 1 if k > 0 else None, -1)
            e2 = _edge(s, v, bb, cont.span, j, j + 1 if j + 1 < len(s) else None, +1)
            (lo, lk, le), (hi, hk, he) = sorted((e1, e2), key=lambda e: e[0])
            regime = str(g["regime"].iloc[k:j + 1].mode().iloc[0])
            out.append(Interval(int(b), regime, lo, hi, lk, hk, le, he))
            k = j + 1
    return out


def _row(branch: int, d: float, o: Orbit) -> dict[str, Any]:
    row: dict[str, Any] = {"branch": branch, "dphi": d, "stable": o.stable,
                           "max_modulus": o.max_modulus, "omegabar": o.omegabar,
                           "alpha": float(o.alpha[0]), "sync_state": o.sync_state,
                           "heading_relation": o.heading_relation, "regime": o.regime,
                           "heading_difference": o.heading_difference,
                           "platform_amplitude": o.platform_amplitude,
                           "newton_iterations": len(o.newton_residuals) - 1,
                           "residual": o.newton_residuals[-1]}
    for i, u in enumerate(o.ubar):
        row[f"ubar_{i + 1}"] = u
    nt = o.nontrivial
    for j in range(min(3, len(nt))):
        row[f"mult_{j + 1}_re"] = float(nt[j].real)
        row[f"mult_{j + 1}_im"] = float(nt[j].imag)
    row["symmetry_multiplier_error"] = float(abs(o.multipliers[o.symmetry_index] - 1.0))
    return row


def _same_orbit(a: dict[str, Any], b: dict[str, Any], tol: float = 1e-7,
                mirror: bool = False) -> bool:
    """Two table rows describe one orbit (modulo the rotation symmetry) at one parameter value;
    with ``mirror`` also its mirror image (drift and heading difference reversed)."""
    if abs(a["value"] - b["value"]) > 1e-9 or a["regime"] != b["regime"]:
        return False
    keys = [k for k in a if k.startswith("ubar_")]
    if not all(abs(a[k] - b[k]) < tol for k in keys):
        return False
    for sgn in ((1.0, -1.0) if mirror else (1.0,)):
        dh = wrap_angle(a["heading_difference"] - sgn * b["heading_difference"])
        if abs(dh) < 1e-6 and abs(a["omegabar"] - sgn * b["omegabar"]) < tol:
            return True
    return False


def step_rule(param: Parameter, system: System,
              span: tuple[float, float]) -> tuple[float | None, float]:
    """``(rel_step, scale)`` of :func:`~.arclength.step_cap` for a continuation in ``param``:
    none for a phase (dphi, phi: ``step`` alone, over a circle), else steps of at most
    :data:`~.arclength.REL_STEP` of the larger of ``|value|`` and the parameter's scale, its
    value in ``system`` (where that is 0: the span's width over 64)."""
    if param.periodic:
        return None, 1.0
    scale = abs(param.get(system))
    if not (math.isfinite(scale) and scale > 0):
        scale = (span[1] - span[0]) / 64
    return al.REL_STEP, scale


def check_size(n_starts: int, span: tuple[float, float], step: float,
               max_tasks: int = MAX_TASKS, what: str = "rad", rel_step: float | None = None,
               scale: float = 1.0) -> int:
    """Orbits a continuation computes at least (every branch steps across ``span``, with the
    steps of :func:`~.arclength.step_cap`), or ``ValueError`` above ``max_tasks`` (a tiny
    ``step`` would run for ever); nothing computed."""
    steps = (span[1] - span[0]) / step
    if math.isfinite(steps) and rel_step is not None:
        steps = al.step_count(span, step, rel_step, scale)
    if not math.isfinite(steps):  # a subnormal step
        raise ValueError(f"`step` = {step:g} is too small for a span of {span[1] - span[0]:g} "
                         f"{what}; raise `step`")
    n = n_starts * (math.floor(min(steps, 1e18)) + 2)
    check_tasks(n, f"a continuation of {n_starts} branch{'es' if n_starts != 1 else ''} across "
                   f"{span[1] - span[0]:g} {what} in steps of `step` = {step:g}", max_tasks,
                advice="raise `step`", unit="orbits at least")
    return n


@dataclass
class _Branch:
    index: int
    prob: bp.Problem
    points: list[bp.Point]  # in arclength order
    events: list[bp.Event]
    ends: tuple[BranchEnd, BranchEnd]  # going down, going up from the seed


def _point_row(branch: int, pt: bp.Point) -> dict[str, Any]:
    row = _row(branch, pt.orbit.system.dphi, pt.orbit)
    row["value"] = pt.lam
    row["s"] = pt.s
    return row


def _on_existing(branches: list[_Branch], lam: float, row: dict, mirror: bool) -> bool:
    """Does an orbit (``row`` at ``lam``) lie on a branch already followed? Each branch is
    solved at ``lam`` from the interpolation of its bracketing points and compared."""
    for br in branches:
        pts = br.points
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            if not (min(a.lam, b.lam) - 1e-12 <= lam <= max(a.lam, b.lam) + 1e-12):
                continue
            f = 0.0 if b.lam == a.lam else (lam - a.lam) / (b.lam - a.lam)
            cand = a if abs(a.lam - lam) < 1e-12 else (b if abs(b.lam - lam) < 1e-12 else None)
            if cand is None:
                cand = br.prob.solve_at(lam, a.x + f * (b.x - a.x))
            if cand is not None and _same_orbit(_point_row(br.index, cand), row,
                                                mirror=mirror):
                return True
    return False


def _boundary(br: _Branch, ev: bp.Event, label: str) -> Boundary:
    out = ev.hi if ev.hi.n_unstable >= ev.lo.n_unstable else ev.lo
    # an end or a fold bounds a stable stretch only where the branch is stable next to it
    change = ev.lo.orbit.stable != ev.hi.orbit.stable \
        or (("ends" in ev.kind or "fold" in ev.kind)
            and (ev.lo.orbit.stable or ev.hi.orbit.stable))
    return Boundary(br.index, float(out.orbit.system.dphi) if label != "dphi" else ev.lam,
                    ev.width, ev.kind, ev.stable_side, ev.critical, out.orbit.sync_state,
                    ev.lo.orbit.heading_relation, value=ev.lam, parameter=label,
                    stability_change=bool(change), regime=ev.lo.orbit.regime, s=ev.s,
                    x=ev.lo.x.copy(), theta_hold=br.prob.theta_hold.copy())


def continue_orbits(system: System | None = None, vary: str | Parameter = "dphi",
                    span: tuple[float, float] | None = None,
                    starts: Sequence[float] | None = None, *, method: str = "arclength",
                    step: float | None = None, width: float = DEFAULT_WIDTH,
                    min_step: float | None = None, switch: bool = True, tol: float = 1e-10,
                    max_iter: int = 12, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                    guess_time: float = 1000.0, n_samples: int = 64,
                    progress: Callable[[int, float, Orbit], None] | None = None,
                    max_tasks: int = MAX_TASKS, quiet: bool = False) -> Continuation:
    """Follow branches of orbits in the parameter ``vary`` across ``span``; locate where they
    change stability.

    Parameters
    ----------
    system : System or None, default None
        The system at which every parameter but ``vary`` is held (``None``: the paper's).
    vary : str or Parameter, default "dphi"
        A name of :mod:`.parameter`: ``dphi``, ``beta``, ``Omega``, ``K``, ``M``, ``m``,
        ``I``, ``b``, ``c``, ``c_r``, ``B``, ``phi_i``; per-sleigh ones with an optional
        1-based index (``B_2``).
    span : tuple of float or None, default None
        The parameter range (``None``: ``(0, 2 pi)`` for ``dphi``; required otherwise).
    starts : sequence of float or None, default None
        Values that seed one branch each: the orbit reached after ``guess_time`` seconds from
        the system's initial state there, refined by Newton (``None``: the four quarters for
        ``dphi``, the system's own value otherwise).
    method : str, default "arclength"
        ``"arclength"`` (pseudo-arclength: around folds) or ``"natural"`` (stops at a fold).
    step : float or None, default None
        Largest step (arclength units, about the parameter's; ``None``: ``span / 64``, at
        most the span's width). For a parameter that is not a phase a step is also at most
        :data:`~.arclength.REL_STEP` (10 %) of the larger of ``|value|`` and the parameter's
        value in ``system`` (:func:`step_rule`): on a span of decades the steps are even in
        ``log(value)``, so that a pair of bifurcations close together at small values is not
        jumped over.
    width : float, default 1e-7
        Every event is located until its bracket in the parameter is this narrow.
    min_step : float or None, default None
        Smallest step (``None``: ``step / 1024``).
    switch : bool, default True
        At a pitchfork of a symmetric branch that no branch followed so far ends at, start the
        drifting branch born there (one of the mirror pair) and follow it too.
    tol : float, default 1e-10
        Newton's tolerance on the orbit's residual (:func:`~.floquet.find_orbit`).
    max_iter : int, default 12
        Newton iterations per orbit (at most 100).
    rtol : float, default 1e-12
        Relative tolerance of the orbit's integrations.
    atol : float, default 1e-14
        Absolute tolerance of the orbit's integrations.
    guess_time : float, default 1000
        The run [s] that gives each branch's first orbit.
    n_samples : int, default 64
        Samples per period of the sync classification (even).
    progress : callable or None, default None
        Called as ``progress(branch, value, orbit)`` after every orbit.
    max_tasks : int, default 10000000
        Refuse a continuation of more orbits than this.
    quiet : bool, default False
        No warning when a continuation does not cover its span.

    Returns
    -------
    Continuation
        ``table``: one row per orbit (branch, dphi, value, s (arclength), stable,
        max_modulus, omegabar, alpha, sync_state, heading_relation, heading_difference,
        platform_amplitude, newton_iterations, residual, ubar_i, mult_j_re/im (three largest
        non-symmetry multipliers), symmetry_multiplier_error); ``boundaries``: changes of
        stability and branch ends; ``bifurcations``: every located event; ``ends``: where
        and why each branch stopped (``complete``, ``covered``, ``coverage_text()``: what
        of ``span`` the boundaries are known for).
    """
    system = build_system() if system is None else system
    if not isinstance(system, System):
        raise TypeError(f"`system` must be a System, got {type(system).__name__}")
    system.require_periodic_forcing("`continue` (branches of periodic orbits)")
    param = parameter(vary, system)
    if method not in METHODS:
        raise ValueError(f"`method` must be one of {', '.join(METHODS)}; got {method!r}")
    if param.name == "dphi":
        span = (0.0, 2 * math.pi) if span is None else span
        starts = DEFAULT_STARTS if starts is None else starts
    elif span is None:
        raise ValueError(f"`span` must be given for a continuation in {param.label}")
    span = (float(span[0]), float(span[1]))
    if not (math.isfinite(span[0]) and math.isfinite(span[1]) and span[0] < span[1]
            and math.isfinite(span[1] - span[0])):
        raise ValueError(f"`span` must be increasing and finite (its width too), got {span!r}")
    starts = [param.get(system)] if starts is None else [float(v) for v in starts]
    step = (span[1] - span[0]) / 64 if step is None else step
    for name, v in (("step", step), ("width", width)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"`{name}` must be a number > 0, got {v!r}")
    step = min(step, span[1] - span[0])  # a longer step would leave the span in one
    min_step = step / 1024 if min_step is None else min_step
    if not (isinstance(min_step, (int, float)) and math.isfinite(min_step) and min_step > 0):
        raise ValueError(f"`min_step` must be a number > 0, got {min_step!r}")
    max_iter = check_count(max_iter, "max_iter", MAX_NEWTON_ITER, low=0,
                           what="sleighsync.stability.floquet.MAX_NEWTON_ITER")
    for d0 in starts:
        if not (span[0] <= d0 <= span[1]):
            raise ValueError(f"start {param.label} = {d0:g} lies outside span {span!r}")
        param.set(system, d0)  # raises for a value outside the parameter's bounds
    check_tolerances(rtol, atol)
    rel_step, scale = step_rule(param, system, span)
    n_min = check_size(len(starts), span, step, max_tasks, param.unit or "units", rel_step,
                       scale)
    na = len(_active(system))  # the unknowns of a point but the parameter
    # every point keeps its Jacobian F_z and its orbit's monodromy (na x na each), and a
    # linearization holds the full one: three na x na arrays a point at least
    check_memory(n_min * 3 * 8.0 * na * na, f"a continuation of {n_min:,} orbits of "
                 f"{system.n} sleighs", "give a larger `step`, a shorter `span` or fewer starts")
    kw = {"tol": tol, "max_iter": max_iter, "rtol": rtol, "atol": atol, "n_samples": n_samples}
    fkw = {"span": span, "step": step, "min_step": min_step, "width": width,
           "method": method, "max_points": 8 * (n_min // len(starts)) + 200,
           "rel_step": rel_step, "scale": scale}
    branches: list[_Branch] = []
    failed: list[tuple[float, str]] = []  # (start, why no orbit was found there)
    solver_errors: list[SolverError] = []

    def seen(b: int):
        if progress is None:
            return None
        return lambda pt: progress(b, pt.lam, pt.orbit)

    def run(prob: bp.Problem, seed: bp.Point) -> _Branch:
        b = len(branches)
        if progress is not None:
            progress(b, seed.lam, seed.orbit)
        lo = al.follow(prob, seed, -1, on_point=seen(b), **fkw)
        hi = al.follow(prob, seed, +1, on_point=seen(b), **fkw)
        for p in lo.points:
            p.s = -abs(p.s)
        pts = list(reversed(lo.points)) + [seed] + hi.points
        ends = tuple(BranchEnd(b, d, leg.points[-1].lam if leg.points else seed.lam, leg.end,
                               leg.detail, leg.complete) for d, leg in ((-1, lo), (1, hi)))
        br = _Branch(b, prob, pts, lo.events + hi.events, ends)
        branches.append(br)
        return br

    for d0 in starts:
        s0 = param.set(system, d0)
        try:
            o0 = find_orbit(s0, guess_time=guess_time, tol=tol, max_iter=max_iter, rtol=rtol,
                            atol=atol, n_samples=n_samples)
        except SolverError as exc:
            failed.append((d0, f"{exc.what} stopped with {exc.why}"))
            solver_errors.append(exc)
            continue
        if not o0.converged:
            failed.append((d0, f"Newton did not converge (residual "
                               f"{o0.newton_residuals[-1]:.2g})"))
            continue
        row0 = _row(-1, o0.system.dphi, o0)
        row0["value"] = d0
        if _on_existing(branches, d0, row0, mirror=False):
            continue  # this start converged onto a branch already followed
        prob = bp.Problem(system, param, o0.state[bp.held_columns(system)], **kw)
        e_lam = np.zeros(len(prob.act_idx) + 1)
        e_lam[-1] = 1.0
        seed = prob.correct(prob.pack(o0.state, o0.alpha, d0), e_lam, d0)
        if seed is None:
            failed.append((d0, prob.last_failure or "the branch's corrector failed"))
            continue
        run(prob, seed)

    if switch and method == "arclength":
        _switch_branches(branches, run, width, step)
    if failed and not branches and len(solver_errors) == len(failed):
        first = solver_errors[0]  # nothing to continue: why is the answer, in one line
        if len(failed) == 1:
            raise first
        at = ", ".join(f"{v:.6g}" for v, _ in failed)
        if len({w for _, w in failed}) == 1:
            raise SolverError(f"at every start ({param.label} = {at}): {first}", first.what,
                              first.why)
        raise SolverError(f"the orbit solver failed at every start at {named_inputs(system)}: "
                          + "; ".join(f"{param.label} = {v:.6g}: {w}" for v, w in failed),
                          first.what, first.why)
    if not quiet:
        for v, why in failed:
            print(f"sleighsync: warning: no orbit found at the start {param.label} = {v:g}: "
                  f"{why}", file=sys.stderr)
    out = _assemble(branches, param, span)
    out.ends = [e for br in branches for e in br.ends]
    out.failed_starts = failed
    return out


def _switch_branches(branches: list[_Branch], run, width: float, step: float) -> None:
    """Start the drifting branch at every pitchfork of a symmetric branch that no branch ends
    at (at most one per pitchfork; its mirror image is not followed)."""
    done = 0
    while done < len(branches):
        br = branches[done]
        done += 1
        if br.points[0].orbit.regime not in bp.SYMMETRIC:
            continue
        for ev in br.events:
            if not ev.kind.startswith("pitchfork"):
                continue
            if any(e.kind.startswith("branch ends") and abs(e.lam - ev.lam) <= max(END_SNAP,
                                                                                   e.width)
                   for b in branches for e in b.events):
                continue
            pt = ev.lo if abs(ev.lo.lam - ev.lam) <= abs(ev.hi.lam - ev.lam) else ev.hi
            v = al.branch_direction(br.prob, pt)
            if v is None:
                continue
            eps = 0.25 * step
            for sign in (1.0, -1.0):
                x0 = pt.x + sign * eps * v
                new = al.solve_at_drift(br.prob, float(x0[br.prob.pos[0]]), x0)
                if new is not None and new.orbit.regime not in bp.SYMMETRIC \
                        and abs(new.drift) > 1e-9:
                    row = _point_row(-1, new)
                    if not _on_existing(branches, new.lam, row, mirror=True):
                        run(br.prob, new)
                    break


def _assemble(branches: list[_Branch], param: Parameter, span) -> Continuation:
    rows, orbits, bounds, bifs = [], [], [], []
    label = param.label
    for br in branches:
        for pt in br.points:
            rows.append(_point_row(br.index, pt))
            orbits.append(pt.orbit)
        for ev in br.events:
            bd = _boundary(br, ev, label)
            bifs.append(bd)
    # a drifting branch's estimated end is the located pitchfork of the symmetric branch there
    for bd in bifs:
        if not bd.kind.startswith("branch ends"):
            continue
        near = [p for p in bifs if p.kind.startswith("pitchfork")
                and abs(p.value - bd.value) <= max(END_SNAP, bd.width)]
        if near:
            p = min(near, key=lambda q: abs(q.value - bd.value))
            bd.value, bd.width, bd.joins = p.value, p.width, p.branch
            bd.dphi = p.dphi
            bd.kind = f"branch ends at the pitchfork of branch {p.branch}"
    for bd in bifs:
        if bd.stability_change:
            bounds.append(bd)
    table = pd.DataFrame(rows)
    if len(table):
        table = table.sort_values(["branch", "s"], kind="stable").reset_index(drop=True)
    table.attrs["parameter"] = label
    bounds.sort(key=lambda x: (x.branch, x.value))
    bifs.sort(key=lambda x: (x.branch, x.value))
    return Continuation(table, bounds, orbits, bifs, label, tuple(span))


def continue_dphi(system: System | None = None, starts: Sequence[float] = DEFAULT_STARTS, *,
                  span: tuple[float, float] = (0.0, 2 * math.pi), step: float = 2 * math.pi / 64,
                  width: float = DEFAULT_WIDTH, min_step: float | None = None,
                  method: str = "arclength", switch: bool = True, tol: float = 1e-10,
                  max_iter: int = 12, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                  guess_time: float = 1000.0, n_samples: int = 64,
                  progress: Callable[[int, float, Orbit], None] | None = None,
                  max_tasks: int = MAX_TASKS, quiet: bool = False) -> Continuation:
    """:func:`continue_orbits` in ``dphi`` (at least two sleighs), seeded at ``starts``."""
    system = build_system() if system is None else system
    if not isinstance(system, System) or system.n < 2:
        raise ValueError("`system` must be a System with at least two sleighs")
    return continue_orbits(system, "dphi", span, starts, method=method, step=step, width=width,
                           min_step=min_step, switch=switch, tol=tol, max_iter=max_iter,
                           rtol=rtol, atol=atol, guess_time=guess_time, n_samples=n_samples,
                           progress=progress, max_tasks=max_tasks, quiet=quiet)
