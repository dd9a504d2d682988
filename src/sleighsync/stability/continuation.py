"""Continuation of relative periodic orbits (:mod:`.floquet`) in ``dphi``.

:func:`continue_dphi` follows branches of orbits in ``dphi`` (natural parameter, tangent
predictor from the phase-shift sensitivity column), detects where a multiplier leaves the unit
circle and bisects each crossing to a given width.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd

from ..angles import wrap_angle
from ..defaults import DEFAULT_STARTS  # noqa: F401 - (declared with every default)
from ..engine.model import pack_params
from ..engine.variational import n_reduced
from ..limits import MAX_TASKS, check_tasks
from ..params import System, build_system
from .floquet import (
    DEFAULT_ATOL,
    DEFAULT_RTOL,
    Orbit,
    _active,
    _finish,
    _linear_act,
    _n_gen,
    _solve_newton,
    _theta_index,
    act,
    find_orbit,
    generators,
    period_map,
)


def with_dphi(system: System, dphi: float) -> System:
    """The same system with ``phi_i = phi_1 + i dphi`` (sleigh ``i`` 0-based)."""
    phi0 = system.sleighs[0].phi
    sl = tuple(replace(s, phi=phi0 + i * float(dphi)) for i, s in enumerate(system.sleighs))
    return replace(system, sleighs=sl)


def _tangent(system: System, orbit: Orbit, rtol: float, atol: float) -> np.ndarray:
    """``d(r, a)/d dphi`` along the branch: ``-F_z^{-1} F_d`` (active comps + angles)."""
    nr = n_reduced(system.n)
    act_idx = _active(system)
    th = _theta_index(system.n)
    fixed_cols = th[:_n_gen(system)]
    rT, Phi, sens = period_map(system, orbit.state, columns=nr + 1, rtol=rtol, atol=atol)
    G = _linear_act(system, -orbit.alpha)
    Jm = (G @ Phi - np.eye(nr))[np.ix_(act_idx, act_idx)]
    xi = generators(system, act(system, rT, -orbit.alpha))
    pos = {c: j for j, c in enumerate(act_idx)}
    for k, c in enumerate(fixed_cols):
        Jm[:, pos[c]] = -xi[act_idx, k]
    dz = np.linalg.solve(Jm, -(G @ sens)[act_idx])
    dr = np.zeros(nr)
    da = np.zeros(len(fixed_cols))
    for k, c in enumerate(fixed_cols):
        da[k] = dz[pos[c]]
        dz[pos[c]] = 0.0
    dr[act_idx] = dz
    return np.concatenate([dr, da])


@dataclass
class Boundary:
    """A stability change on a branch, bracketed to ``width`` rad."""

    branch: int
    dphi: float
    width: float
    kind: str  # "multiplier crosses the unit circle at +1" (or -1, a complex pair) / "branch ends"
    stable_side: str  # "below" or "above" (the side of dphi where the orbit is stable)
    critical_multiplier: complex
    sync_state: str
    heading_relation: str

    def to_dict(self) -> dict[str, Any]:
        """The boundary as plain data (JSON): the fields, the critical multiplier as ``[re, im]``
        and its modulus and angle [rad]."""
        z = self.critical_multiplier
        return {"branch": self.branch, "dphi": self.dphi, "width": self.width,
                "kind": self.kind, "stable_side": self.stable_side,
                "critical_multiplier": [float(z.real), float(z.imag)],
                "critical_modulus": float(abs(z)), "critical_angle": float(np.angle(z)),
                "sync_state": self.sync_state, "heading_relation": self.heading_relation}


@dataclass
class Continuation:
    """Branch table (one row per computed orbit) and the located stability boundaries."""

    table: pd.DataFrame
    boundaries: list[Boundary]
    orbits: list[Orbit]

    def __repr__(self) -> str:
        n_branches = self.table["branch"].nunique() if len(self.table) else 0
        at = ", ".join(f"{b.dphi:.4f}" for b in self.boundaries[:8])
        more = ", ..." if len(self.boundaries) > 8 else ""
        return (f"<Continuation: {len(self.table)} orbits on {n_branches} branch(es), "
                f"{len(self.boundaries)} boundaries" + (f" at dphi = {at}{more} rad>" if at
                                                        else ">"))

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


def _row(branch: int, d: float, o: Orbit) -> dict[str, Any]:
    row: dict[str, Any] = {"branch": branch, "dphi": d, "stable": o.stable,
                           "max_modulus": o.max_modulus, "omegabar": o.omegabar,
                           "alpha": float(o.alpha[0]), "sync_state": o.sync_state,
                           "heading_relation": o.heading_relation,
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


def _same_orbit(a: dict[str, Any], b: dict[str, Any], tol: float = 1e-7) -> bool:
    """Two table rows describe one orbit (modulo the rotation symmetry) at one dphi."""
    if abs(a["dphi"] - b["dphi"]) > 1e-9 or a["heading_relation"] != b["heading_relation"]:
        return False
    dh = wrap_angle(a["heading_difference"] - b["heading_difference"])
    keys = [k for k in a if k.startswith("ubar_")] + ["omegabar"]
    return abs(dh) < 1e-6 and all(abs(a[k] - b[k]) < tol for k in keys)


def _critical(o: Orbit) -> complex:
    nt = o.nontrivial
    return complex(nt[int(np.argmax(np.abs(nt)))]) if len(nt) else complex(0.0)


def _solve_at(system: System, d: float, r: np.ndarray, a: np.ndarray, kw: dict) -> Orbit:
    s = with_dphi(system, d)
    p = pack_params(s)
    rr, aa, res, ok = _solve_newton(s, r, a, periods=1, tol=kw["tol"], max_iter=kw["max_iter"],
                                    rtol=kw["rtol"], atol=kw["atol"], jac="variational", p=p)
    return _finish(s, rr, aa, res, ok, 1, kw["rtol"], kw["atol"], "variational",
                   kw["n_samples"], p)


def _z(o: Orbit) -> np.ndarray:
    return np.concatenate([o.state, o.alpha])


def _on_branch(z_new: np.ndarray, z_pred: np.ndarray, z_old: np.ndarray) -> bool:
    """Continuity test: the corrector stayed near the predictor (not on a branch nearby).

    Near a pitchfork the bifurcating orbits lie O(sqrt(d - d_c)) away while the predictor
    errs by O(h^2), so this tells a jump to another branch from a genuine step.
    """
    step = float(np.max(np.abs(z_pred - z_old)))
    return float(np.max(np.abs(z_new - z_pred))) <= 0.3 * step + 1e-7


def _bisect(system, lo: tuple[float, Orbit], hi: tuple[float, Orbit], width: float,
            kw: dict) -> tuple[float, float, Orbit, Orbit]:
    """Bisect the stability change between two converged orbits to ``width`` rad.

    The midpoint guess interpolates the bracket's ends; a midpoint orbit that jumped off the
    branch (continuity test) ends the bisection with the bracket reached so far.
    """
    (dl, ol), (dh, oh) = lo, hi
    while abs(dh - dl) > width:
        dm = 0.5 * (dl + dh)
        zl, zh = _z(ol), _z(oh)
        zg = 0.5 * (zl + zh)
        nr = len(ol.state)
        om = _solve_at(system, dm, zg[:nr], zg[nr:], kw)
        if not om.converged or not _on_branch(_z(om), zg, zl):
            break
        if om.stable == ol.stable:
            dl, ol = dm, om
        else:
            dh, oh = dm, om
    return dl, dh, ol, oh


def _follow(system: System, branch: int, d0: float, o0: Orbit, direction: int, span, step,
            min_step, width, kw, progress) -> tuple[list, list[Boundary], list[Orbit]]:
    """Follow one branch from ``(d0, o0)`` in one direction; rows, boundaries, orbits."""
    nr = n_reduced(system.n)
    rows, bounds, orbits = [], [], []
    d, o = d0, o0
    h = step
    lo_end, hi_end = span
    while True:
        if (direction > 0 and d >= hi_end - 1e-12) or (direction < 0 and d <= lo_end + 1e-12):
            break
        dn = min(hi_end, d + h) if direction > 0 else max(lo_end, d - h)
        try:
            tg = _tangent(o.system, o, kw["rtol"], kw["atol"])
            pred = np.concatenate([o.state, o.alpha]) + (dn - d) * tg
        except np.linalg.LinAlgError:
            pred = np.concatenate([o.state, o.alpha])
        on = _solve_at(system, dn, pred[:nr], pred[nr:], kw)
        # a change of heading relation means the corrector crossed onto another branch (at a
        # pitchfork the drifting orbits fold back onto the symmetric ones): not this branch
        if not on.converged or not _on_branch(_z(on), pred, _z(o)) \
                or on.heading_relation != o.heading_relation:
            if h > min_step:
                h /= 2
                continue
            crit = _critical(o)
            bounds.append(Boundary(branch, d + direction * 0.5 * h, h, "branch ends (no "
                                   "continuous orbit beyond: fold)",
                                   "below" if direction > 0 else "above", crit,
                                   o.sync_state, o.heading_relation))
            break
        if on.stable != o.stable:
            lo, hi = ((d, o), (dn, on))
            dl, dh, ol, oh = _bisect(system, lo, hi, width, kw)
            ob = ol if not ol.stable else oh  # the unstable end carries the escaped multiplier
            stable_side = ("below" if ol.stable else "above") if dl < dh else \
                ("above" if ol.stable else "below")
            ang = abs(float(np.angle(_critical(ob))))
            kind = "multiplier crosses the unit circle at " + (
                "+1" if ang < 1e-3 else "-1" if ang > math.pi - 1e-3 else "a complex pair")
            bounds.append(Boundary(branch, 0.5 * (dl + dh), abs(dh - dl), kind,
                                   stable_side, _critical(ob), ob.sync_state,
                                   ob.heading_relation))
        rows.append(_row(branch, dn, on))
        orbits.append(on)
        if progress is not None:
            progress(branch, dn, on)
        d, o = dn, on
        h = min(step, 2 * h)
    return rows, bounds, orbits




def check_size(n_starts: int, span: tuple[float, float], step: float,
               max_tasks: int = MAX_TASKS) -> int:
    """Orbits a continuation computes at least (every branch steps across ``span``), or
    ``ValueError`` above ``max_tasks`` (a tiny ``step`` would run for ever); nothing computed."""
    steps = (span[1] - span[0]) / step
    if not math.isfinite(steps):  # a subnormal step
        raise ValueError(f"`step` = {step:g} is too small for a span of {span[1] - span[0]:g} "
                         "rad; raise `step`")
    n = n_starts * (math.floor(steps) + 2)
    check_tasks(n, f"a continuation of {n_starts} branch{'es' if n_starts != 1 else ''} across "
                   f"{span[1] - span[0]:g} rad in steps of `step` = {step:g}", max_tasks,
                advice="raise `step`", unit="orbits at least")
    return n


def continue_dphi(system: System | None = None, starts: Sequence[float] = DEFAULT_STARTS, *,
                  span: tuple[float, float] = (0.0, 2 * math.pi), step: float = 2 * math.pi / 64,
                  width: float = 1e-4, min_step: float | None = None, tol: float = 1e-10,
                  max_iter: int = 12, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                  guess_time: float = 1000.0, n_samples: int = 64,
                  progress: Callable[[int, float, Orbit], None] | None = None,
                  max_tasks: int = MAX_TASKS) -> Continuation:
    """Follow branches of orbits in ``dphi`` across ``span`` and locate stability boundaries.

    Each entry of ``starts`` seeds one branch: the orbit reached after ``guess_time`` seconds
    from the system's initial state at that ``dphi``, refined by Newton, then followed both ways
    with a tangent predictor and step halving down to ``min_step`` (default ``width``): a branch
    ends where no orbit continuous with it (same heading relation) is found one ``min_step``
    further. Between consecutive orbits whose stability differs, the crossing is bisected until
    the bracket is ``<= width`` rad. More than ``max_tasks`` orbits (at least one per ``step``
    across ``span`` per branch) are refused before anything runs.

    Returns
    -------
    Continuation
        ``table`` columns: branch, dphi, stable, max_modulus, omegabar, alpha, sync_state,
        heading_relation, heading_difference, platform_amplitude, newton_iterations, residual,
        ubar_i, mult_j_re/im (three largest non-symmetry multipliers), symmetry_multiplier_error.
    """
    system = build_system() if system is None else system
    if not isinstance(system, System) or system.n < 2:
        raise ValueError("`system` must be a System with at least two sleighs")
    system.require_periodic_forcing("`continue` (branches of periodic orbits)")
    if not (span[0] < span[1]):
        raise ValueError(f"`span` must be increasing, got {span!r}")
    for name, v in (("step", step), ("width", width), ("min_step", min_step or width)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"`{name}` must be a number > 0, got {v!r}")
    min_step = width if min_step is None else min_step
    check_size(len(starts), span, step, max_tasks)
    kw = {"tol": tol, "max_iter": max_iter, "rtol": rtol, "atol": atol, "n_samples": n_samples}
    rows: list[dict] = []
    bounds: list[Boundary] = []
    orbits: list[Orbit] = []
    for b, d0 in enumerate(starts):
        if not (span[0] <= d0 <= span[1]):
            raise ValueError(f"start dphi {d0:g} lies outside span {span!r}")
        s0 = with_dphi(system, d0)
        o0 = find_orbit(s0, guess_time=guess_time, tol=tol, max_iter=max_iter, rtol=rtol,
                        atol=atol, n_samples=n_samples)
        if not o0.converged:
            print(f"sleighsync: warning: no orbit found at dphi = {d0:g}", file=sys.stderr)
            continue
        r0 = _row(b, d0, o0)
        if any(_same_orbit(r0, r) for r in rows):
            continue  # this start converged onto a branch already followed
        rows.append(r0)
        orbits.append(o0)
        if progress is not None:
            progress(b, d0, o0)
        for direction in (-1, 1):
            r_, b_, o_ = _follow(system, b, d0, o0, direction, span, step, min_step, width, kw,
                                 progress)
            rows += r_
            bounds += b_
            orbits += o_
    table = pd.DataFrame(rows)
    if len(table):
        table = table.sort_values(["branch", "dphi"], kind="stable").reset_index(drop=True)
    bounds.sort(key=lambda x: (x.branch, x.dphi))
    return Continuation(table, bounds, orbits)
