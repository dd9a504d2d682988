"""Bifurcation curves in two parameters: a boundary continued through the condition that
defines it.

A boundary found at one value of the atlas's second parameter ``v`` is a point where a
multiplier of an orbit branch lies on the unit circle: ``g(dphi, v) = |mu(dphi, v)| - 1 = 0``,
``mu`` the multiplier that crossed (followed by continuity from one point to the next). The
curve ``g = 0`` is continued in the plane ``(dphi, v)`` by pseudo-arclength (so it may turn
back in ``v``, where two boundaries of a row merge and vanish): predictor along the tangent
``perp(grad g)``, corrector a chord Newton on ``g = 0`` and the hyperplane, ``grad g`` by
central differences. Each evaluation of ``g`` solves the orbit at ``(dphi, v)`` by Newton from
the previous one. On a symmetric branch (opposed, aligned headings) that is the half-period
shooting modulo the reflection (:mod:`.symmetric`), regular on a pitchfork curve, where the
full-period shooting is singular; ``g`` is then ``|mu_H| - 1`` of the half-period multiplier
(``mu = mu_H^2``).
The curve lands on every grid value of ``v`` it crosses, and there its ``dphi`` is compared
with the row's located boundary: the grid is the check of the curve, and the curve of the
grid.

Folds and the ends of drifting branches are not traced (at a fold the orbit itself ends; a
drifting branch ends on a pitchfork curve of a symmetric branch).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from . import branch as bp
from . import symmetric as sym
from .parameter import Parameter, parameter

G_TOL = 1e-9  # |g| on an accepted curve point
FD = 1e-5  # central-difference step of grad g at a seed, in the normalised plane
MAX_SECANT = 12
TRACED = ("pitchfork", "branch point", "torus", "period doubling")


@dataclass
class _CP:
    """A point of a curve: plane coordinates, the orbit, the followed multiplier, the other
    multipliers' largest modulus (full period), grad g (normal to the curve)."""

    d: float
    v: float
    state: object  # arclength.Point (full shooting) or (r, c) (symmetric shooting)
    mu: complex
    others: float = 0.0
    grad: np.ndarray | None = None


class _Plane:
    """Evaluations of ``g`` at ``(dphi, v)`` for one curve (each orbit solved from the last)."""

    def __init__(self, system, param: Parameter, theta_hold, v_range, symmetric: bool,
                 kw: dict) -> None:
        self.system, self.param, self.theta_hold = system, param, theta_hold
        self.v0, self.v1 = v_range
        self.scale = np.array([2 * math.pi, max(self.v1 - self.v0, 1e-12)])
        self.symmetric, self.kw = symmetric, kw
        self._probs: dict[float, bp.Problem] = {}
        self.evals = 0

    def problem(self, v: float) -> bp.Problem:
        p = self._probs.get(v)
        if p is None:
            if len(self._probs) > 16:
                self._probs.clear()
            p = bp.Problem(self.param.set(self.system, v), Parameter("dphi"), self.theta_hold,
                           **self.kw)
            self._probs[v] = p
        return p

    def norm_xy(self, d: float, v: float) -> np.ndarray:
        return np.array([d, v - self.v0]) / self.scale

    def from_xy(self, q: np.ndarray) -> tuple[float, float]:
        return float(q[0] * self.scale[0]), float(q[1] * self.scale[1] + self.v0)

    def g(self, d: float, v: float, guess, mu: complex, regime: str
          ) -> tuple[float, object, complex, float] | None:
        """``|mu| - 1`` of the multiplier nearest ``mu`` at ``(d, v)`` (half-period ones on a
        symmetric branch), the orbit, that multiplier, the others' largest full-period
        modulus; ``None`` when no orbit of the curve's regime is found."""
        self.evals += 1
        if self.symmetric:
            s = Parameter("dphi").set(self.param.set(self.system, v), d)
            r, c = guess
            so = sym.solve(s, r, c, tol=self.kw["tol"], rtol=self.kw["rtol"],
                           atol=self.kw["atol"])
            if not so.converged or not len(so.half_multipliers):
                return None
            hm = so.half_multipliers
            k = int(np.argmin(np.abs(hm - mu)))
            rest = np.delete(hm, k)
            rest = rest[np.abs(rest - np.conj(hm[k])) > 1e-9] if abs(hm[k].imag) > 1e-9 \
                else rest
            oth = float(np.max(np.abs(rest)) ** 2) if len(rest) else 0.0
            return abs(hm[k]) - 1.0, (so.state, so.c), complex(hm[k]), oth
        pt = self.problem(v).solve_at(d, guess.x.copy())
        if pt is None or pt.orbit.regime != regime:
            return None
        nt = pt.orbit.nontrivial
        if not len(nt):
            return None
        k = int(np.argmin(np.abs(nt - mu)))
        rest = np.delete(nt, k)
        rest = rest[np.abs(rest - np.conj(nt[k])) > 1e-9] if abs(nt[k].imag) > 1e-9 else rest
        oth = float(np.max(np.abs(rest))) if len(rest) else 0.0
        return abs(nt[k]) - 1.0, pt, complex(nt[k]), oth

    def gradient(self, c: _CP, regime: str) -> np.ndarray | None:
        """``grad g`` in the normalised plane, by central differences."""
        out = np.zeros(2)
        for k in range(2):
            vals = []
            for sgn in (1.0, -1.0):
                q = self.norm_xy(c.d, c.v)
                q[k] += sgn * FD
                d, v = self.from_xy(q)
                r = self.g(d, v, c.state, c.mu, regime)
                if r is None:
                    return None
                vals.append(r[0])
            out[k] = (vals[0] - vals[1]) / (2 * FD)
        return out if np.all(np.isfinite(out)) and np.any(out != 0) else None


def _perp(grad: np.ndarray) -> np.ndarray:
    t = np.array([-grad[1], grad[0]])
    return t / np.linalg.norm(t)


def _solve_on(plane: _Plane, cur: _CP, pred: np.ndarray, normal: np.ndarray, regime: str,
              reach: float) -> _CP | None:
    """The point of the curve on the line ``pred + sigma normal`` (|sigma| <= ``reach``):
    a secant in ``sigma`` on ``g``, started with the slope ``cur.grad . normal``. The gradient
    of the new point is that slope times ``normal`` (``g`` is constant along the curve)."""
    slope = float(cur.grad @ normal)
    if slope == 0.0:
        return None
    guess, mu = cur.state, cur.mu
    hist: list[tuple[float, float]] = []
    sig = 0.0
    for _ in range(MAX_SECANT):
        d, v = plane.from_xy(pred + sig * normal)
        r = plane.g(d, v, guess, mu, regime)
        if r is None:
            return None
        gv, state, z, oth = r
        if abs(z - cur.mu) > 0.05 * max(1.0, abs(cur.mu)):
            return None  # another multiplier
        hist.append((sig, gv))
        if len(hist) >= 2 and hist[-1][0] != hist[-2][0] and hist[-1][1] != hist[-2][1]:
            slope = (hist[-1][1] - hist[-2][1]) / (hist[-1][0] - hist[-2][0])
        if abs(gv) < G_TOL:
            return _CP(d, v, state, z, oth, slope * normal)
        guess, mu = state, z
        sig = sig - gv / slope
        if abs(sig) > reach:
            return None
    return None


def _trace_one(plane: _Plane, seed: _CP, regime: str, grid: np.ndarray, step: float,
               max_points: int) -> list[tuple[_CP, bool]]:
    """Both ways from ``seed``; returns the points in curve order with an ``on grid`` flag."""
    legs = []
    lines_n = (np.concatenate([grid, [plane.v0, plane.v1]]) - plane.v0) / plane.scale[1]
    q_seed = plane.norm_xy(seed.d, seed.v)
    for direction in (1.0, -1.0):
        leg: list[tuple[_CP, bool]] = []
        cur = seed
        t = direction * _perp(seed.grad)
        h = step
        far = 0.0
        while len(leg) < max_points:
            q = plane.norm_xy(cur.d, cur.v)
            pred = q + h * t
            normal = np.array([-t[1], t[0]])
            on_grid = False
            crossed = [y for y in lines_n if (q[1] - y) * (pred[1] - y) < 0
                       and abs(y - q[1]) > 1e-12]
            if crossed and abs(t[1]) > 0.2:  # land on the grid value (or range end) crossed
                y = min(crossed, key=lambda y: abs(y - q[1]))
                pred = q + (y - q[1]) / t[1] * t
                normal = np.array([1.0, 0.0])
                on_grid = True
            new = _solve_on(plane, cur, pred, normal, regime, reach=max(h, 1e-3))
            if new is None:
                if h > step / 64:
                    h /= 2
                    continue
                break
            tn = _perp(new.grad)
            if float(tn @ t) < 0:
                tn = -tn
            if not on_grid:
                # the corrector (not the predictor) carried the point across a grid value, or
                # the crossing was too shallow to land on along the tangent: solve the curve on
                # that grid value in dphi, from the chord between the two points
                qn = plane.norm_xy(new.d, new.v)
                missed = [y for y in lines_n if (q[1] - y) * (qn[1] - y) < 0
                          and abs(y - q[1]) > 1e-12]
                for y in sorted(missed, key=lambda y: abs(y - q[1])):
                    f = (y - q[1]) / (qn[1] - q[1])
                    land = _solve_on(plane, cur, np.array([q[0] + f * (qn[0] - q[0]), y]),
                                     np.array([1.0, 0.0]), regime,
                                     reach=max(abs(qn[0] - q[0]), 1e-3))
                    if land is not None:
                        leg.append((land, True))
            leg.append((new, on_grid))
            cur, t = new, tn
            qn = plane.norm_xy(new.d, new.v)
            far = max(far, float(np.linalg.norm(qn - q_seed)))
            if (new.v <= plane.v0 + 1e-12 and t[1] < 0) or \
                    (new.v >= plane.v1 - 1e-12 and t[1] > 0):
                break  # left the range
            if len(leg) > 3 and far > 2 * step and np.linalg.norm(qn - q_seed) < 0.5 * step:
                break  # closed
            if not (-0.05 < new.d < 2 * math.pi + 0.05):
                break  # crossed dphi = 0 or 2 pi
            h = min(step, 1.5 * h)
        legs.append(leg)
    return list(reversed(legs[1])) + [(seed, True)] + legs[0]


def swap_symmetric(system, param: Parameter) -> bool:
    """Identical sleighs (every physical constant equal) and a parameter that keeps them so:
    then ``dphi -> 2 pi - dphi`` with the sleighs exchanged is a symmetry of the atlas, and
    every curve has a mirror image."""
    if system.n != 2 or param.index is not None or system.sleighs[0].phi != 0.0:
        return False
    a, b = system.sleighs
    return all(getattr(a, k) == getattr(b, k) for k in ("m", "I", "b", "c", "c_r", "B"))


def trace_curves(at, *, step: float | None = None, max_points: int = 400,
                 progress: Callable[[str, int, int], None] | None = None) -> pd.DataFrame:
    """Trace every multiplier boundary of the atlas ``at`` as a curve in ``(dphi, value)``.

    Seeds are the located bifurcations of every row (pitchforks, branch points, torus and
    period-doubling boundaries), each on the branch and multiplier it was found on; a seed that
    an earlier curve passed through (within 1e-6 rad at its row) is not traced again.

    Returns one row per curve point: ``curve``, ``k`` (its index along the curve), ``dphi``,
    ``value``, ``kind``, ``regime``, ``stability`` (True where the curve bounds a stable
    region: every other multiplier of the orbit lies inside the unit circle), the followed
    multiplier ``mu_re``, ``mu_im``, ``on_grid`` (the point lies on a grid value), and there
    ``grid_dphi`` / ``grid_error``: the row's located boundary nearest the curve and their
    distance (NaN where the row has none of that regime and kind within 0.05 rad).
    """
    seeds = at.info.get("seeds", [])
    if not seeds:
        return pd.DataFrame()
    param = parameter(at.parameter, at.system)
    grid = np.asarray(at.values, dtype=float)
    if len(grid) < 2:
        return pd.DataFrame()
    span = float(grid[-1] - grid[0])
    step = min(0.05, 1.0 / (len(grid) - 1)) if step is None else step
    kw = {"tol": 1e-10, "max_iter": 12, "rtol": 1e-12, "atol": 1e-14, "n_samples": 64}
    rows = []
    done: list[pd.DataFrame] = []
    traced: list[tuple[_Plane, list[_CP], str, str]] = []
    n = len(seeds)
    mirror = swap_symmetric(at.system, param)
    for ci, sd in enumerate(seeds):
        if progress is not None:
            progress("boundary curves", ci, n)
        if not any(sd["kind"].startswith(k) for k in TRACED):
            continue
        if _on_traced(traced, sd):
            continue
        symmetric = sd["regime"] in bp.SYMMETRIC and at.system.model != "fixed"
        plane = _Plane(at.system, param, np.asarray(sd["theta_hold"]), (grid[0], grid[-1]),
                       symmetric, kw)
        v0, d0 = float(sd["value"]), float(sd["dphi"])
        prob = plane.problem(v0)
        mu_full = complex(*sd["critical_multiplier"])
        r_full, a_full, _ = prob.unpack(np.asarray(sd["x"], dtype=float))
        if symmetric:
            start = (r_full, None)
            so = sym.solve(Parameter("dphi").set(prob.system, d0), r_full)
            if not so.converged:
                continue
            start = (so.state, so.c)
            hm = so.half_multipliers
            mu0 = complex(hm[int(np.argmin(np.abs(hm ** 2 - mu_full)))])
        else:
            start = prob.solve_at(d0, np.asarray(sd["x"], dtype=float))
            if start is None:
                continue
            mu0 = mu_full
        r0 = plane.g(d0, v0, start, mu0, sd["regime"])
        if r0 is None:
            continue
        # the seed on the curve: solve g = 0 in dphi at the row's value
        seed = _CP(d0, v0, r0[1], r0[2], r0[3])
        seed.grad = plane.gradient(seed, sd["regime"])
        if seed.grad is None:
            continue
        exact = _solve_on(plane, seed, plane.norm_xy(seed.d, seed.v), np.array([1.0, 0.0]),
                          sd["regime"], reach=0.01)
        if exact is not None:
            exact.grad = seed.grad
            seed = exact
        pts = _trace_one(plane, seed, sd["regime"], grid, step, max_points)
        kind = sd["kind"].split(" (")[0]
        cur = []
        for k, (c, on_grid) in enumerate(pts):
            z = c.mu ** 2 if symmetric else c.mu  # the full-period multiplier
            cur.append({"curve": len(done), "k": k, "dphi": c.d, "value": c.v, "kind": kind,
                        "regime": sd["regime"], "stability": bool(c.others < 1.0),
                        "mu_re": z.real, "mu_im": z.imag, "on_grid": bool(on_grid),
                        "mirror": False, "evaluations": plane.evals})
        df = pd.DataFrame(cur)
        done.append(df)
        rows.append(df)
        cps = [c for c, _ in pts]
        traced.append((plane, cps, sd["regime"], kind))
        if mirror:
            # the mirror image dphi -> 2 pi - dphi (sleighs exchanged), unless the curve is
            # its own (it passes through the mirror of its seed)
            if _on_curve(plane, cps, sd["regime"], 2 * math.pi - seed.d, seed.v):
                continue
            m = df.copy()
            m["dphi"] = 2 * math.pi - m["dphi"]
            m["mu_im"] = -m["mu_im"]
            m["mirror"] = True
            m["curve"] = len(done)
            done.append(m)
            rows.append(m)
            traced.append((plane, [_CP(2 * math.pi - c.d, c.v, None, c.mu) for c in cps],
                           sd["regime"], kind))
    if progress is not None:
        progress("boundary curves", n, n)
    if not rows:
        return pd.DataFrame()
    out = pd.concat(rows, ignore_index=True)
    return _check_against_grid(out, at, span)


def _on_curve(plane: _Plane, pts: list[_CP], regime: str, d: float, v: float,
              tol: float = 1e-6) -> bool:
    """Does the curve through ``pts`` pass through ``(d, v)``? The curve point at ``v`` next to
    the nearest segment is solved (``dphi`` free) and compared: ``tol`` rad."""
    q = plane.norm_xy(d, v)
    best = None
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        qa, qb = plane.norm_xy(a.d, a.v), plane.norm_xy(b.d, b.v)
        if not (min(qa[1], qb[1]) - 1e-12 <= q[1] <= max(qa[1], qb[1]) + 1e-12):
            continue
        f = 0.5 if qb[1] == qa[1] else (q[1] - qa[1]) / (qb[1] - qa[1])
        qi = qa + f * (qb - qa)
        dist = abs(qi[0] - q[0])
        if dist < 0.02 and (best is None or dist < best[0]):
            best = (dist, a if f < 0.5 else b, qi)
    if best is None:
        for a in pts:  # a curve point on the row itself
            if abs(a.v - v) < 1e-12 and abs(a.d - d) < tol:
                return True
        return False
    dist, start, qi = best
    if start.state is None:  # a mirror image (no orbits): the polyline only
        return bool(dist < 2e-3)
    got = _solve_on(plane, start, np.array([qi[0], q[1]]), np.array([1.0, 0.0]), regime,
                    reach=0.03)
    return got is not None and abs(got.d - d) < tol and abs(got.v - v) < 1e-9


def _on_traced(traced: list[tuple[_Plane, list[_CP], str, str]], sd: dict) -> bool:
    for plane, pts, regime, kind in traced:
        if regime == sd["regime"] and sd["kind"].startswith(kind) and \
                _on_curve(plane, pts, regime, float(sd["dphi"]), float(sd["value"])):
            return True
    return False


def _check_against_grid(curves: pd.DataFrame, at, span: float) -> pd.DataFrame:
    """``grid_dphi``, ``grid_error`` at the curve points on grid values."""
    bif = at.info.get("bifurcations")
    gd = np.full(len(curves), np.nan)
    ge = np.full(len(curves), np.nan)
    if bif is not None and len(bif):
        for i, r in enumerate(curves.itertuples()):
            if not r.on_grid:
                continue
            row = bif[np.isclose(bif["value"], r.value, rtol=0, atol=1e-9 * max(1.0, span))
                      & (bif["regime"] == r.regime) & bif["kind"].str.startswith(r.kind)]
            if not len(row):
                continue
            j = int(np.argmin(np.abs(row["dphi"].to_numpy(float) - r.dphi)))
            dist = abs(float(row["dphi"].iloc[j]) - r.dphi)
            if dist < 0.05:
                gd[i], ge[i] = float(row["dphi"].iloc[j]), dist
    curves["grid_dphi"], curves["grid_error"] = gd, ge
    return curves
