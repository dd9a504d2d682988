"""A point on a branch of relative periodic orbits and the system of equations it solves.

The unknowns of a :class:`Point` are ``x = (z, lam)``: ``z`` holds the moving components of the
reduced state at ``t = 0`` with the held heading's slot (the phase condition of
:mod:`.floquet`) replaced by the drift angle ``a`` per period, and ``lam`` is the parameter
(:mod:`.parameter`). A :class:`Problem` evaluates ``F(z, lam) = g_{-a} P_lam(r) - r``, its
Jacobian and the orbit behind a point; :mod:`.arclength` follows branches of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..engine.model import pack_params
from ..engine.variational import n_reduced
from ..params import System
from .floquet import (
    Orbit,
    SolverError,
    _active,
    _finish,
    _linear_act,
    _n_gen,
    _theta_index,
    act,
    generators,
    period_map,
)
from .parameter import Parameter

SYMMETRIC = ("opposed", "aligned")
FD_STEP = 1e-6  # relative step of the central differences in the parameter
CONTINUITY = 0.3  # a corrected point may lie at most this fraction of the step off the predictor


@dataclass
class Point:
    """A converged orbit on a branch: unknowns ``x``, the orbit, its linearization."""

    x: np.ndarray
    orbit: Orbit
    Fz: np.ndarray
    Flam: np.ndarray
    iterations: int
    tangent: np.ndarray | None = None
    s: float = 0.0  # arclength from the branch's seed (W-norm), signed by direction

    @property
    def lam(self) -> float:
        """The parameter value of the point (the last component of ``x``)."""
        return float(self.x[-1])

    @property
    def n_unstable(self) -> int:
        """Non-symmetry multipliers outside the unit circle."""
        return int(np.sum(np.abs(self.orbit.nontrivial) > 1.0))

    @property
    def drift(self) -> float:
        """The orbit's heading drift per period [rad] (0 on the symmetric branches)."""
        return float(self.orbit.alpha[0])


@dataclass
class Event:
    """A bifurcation or the end of a branch, between two points ``lo`` and ``hi`` (in the
    order of the branch) whose parameters are ``<= width`` apart (for an end: the estimate's
    uncertainty)."""

    kind: str
    lam: float
    width: float
    lo: Point
    hi: Point
    critical: complex
    extra: dict = field(default_factory=dict)
    s: float = math.nan  # arclength along the branch (as Point.s)

    @property
    def stable_side(self) -> str:
        """``below`` / ``above``: the side of ``lam`` on which the branch is stable (for a fold
        or an end: the side on which the stable part of the branch lies)."""
        a, b = self.lo, self.hi
        st = a if a.orbit.stable else b
        if "fold" in self.kind or "ends" in self.kind or a.orbit.stable == b.orbit.stable:
            ref = st.lam
            return "below" if ref < self.lam else "above"
        return "below" if (a.orbit.stable == (a.lam < b.lam)) else "above"


def held_columns(system: System) -> np.ndarray:
    """Reduced-state indices of the held heading(s) (the phase condition)."""
    return _theta_index(system.n)[:_n_gen(system)]


class Problem:
    """The equations of one branch: a system, the varied parameter, the held heading(s)."""

    def __init__(self, system: System, param: Parameter, theta_hold: np.ndarray, *,
                 tol: float, max_iter: int, rtol: float, atol: float, n_samples: int,
                 weight: np.ndarray | None = None) -> None:
        self.system, self.param = system, param
        self.n = system.n
        self.nr = n_reduced(system.n)
        self.act_idx = _active(system)
        self.fixed_cols = held_columns(system)
        self.pos = [int(np.flatnonzero(self.act_idx == c)[0]) for c in self.fixed_cols]
        self.theta_hold = np.asarray(theta_hold, dtype=float).copy()
        self.tol, self.max_iter, self.rtol, self.atol = tol, max_iter, rtol, atol
        self.n_samples = n_samples
        na = len(self.act_idx)
        self.w = np.ones(na + 1) if weight is None else weight
        if weight is None:
            self.w[:na] = 1.0 / na
        self._cache: dict[float, tuple[System, np.ndarray]] = {}
        self.last_failure = ""  # why the last :meth:`correct` returned None

    # -- packing ---------------------------------------------------------------------------
    def system_at(self, lam: float) -> tuple[System, np.ndarray]:
        """The system at the parameter value ``lam`` and its packed parameters (cached)."""
        key = float(lam)
        hit = self._cache.get(key)
        if hit is None:
            s = self.param.set(self.system, key)
            hit = (s, pack_params(s))
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = hit
        return hit

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """``x`` -> (reduced state with the held headings put back, drift angles, parameter)."""
        r = np.zeros(self.nr)
        r[self.act_idx] = x[:-1]
        a = np.array([x[j] for j in self.pos])
        for c, th in zip(self.fixed_cols, self.theta_hold, strict=True):
            r[c] = th
        return r, a, float(x[-1])

    def pack(self, r: np.ndarray, a: np.ndarray, lam: float) -> np.ndarray:
        """(reduced state, drift angles, parameter) -> the unknowns ``x`` (inverse of
        :meth:`unpack`)."""
        z = np.asarray(r, dtype=float)[self.act_idx].copy()
        for k, j in enumerate(self.pos):
            z[j] = a[k]
        return np.concatenate([z, [float(lam)]])

    def norm(self, v: np.ndarray) -> float:
        """The weighted norm of a step in ``x`` (the arclength's metric)."""
        return float(math.sqrt(np.sum(self.w * v * v)))

    # -- the equations ---------------------------------------------------------------------
    def residual(self, x: np.ndarray) -> np.ndarray:
        """``g_{-a} P(r) - r`` on the active components: zero on a relative periodic orbit."""
        r, a, lam = self.unpack(x)
        s, p = self.system_at(lam)
        rT = period_map(s, r, rtol=self.rtol, atol=self.atol, p=p)[0]
        return (act(s, rT, -a) - r)[self.act_idx]

    def linearize(self, x: np.ndarray):
        """``F``, ``F_z``, ``F_lam`` and the monodromy ``dP/dr`` at ``x``."""
        r, a, lam = self.unpack(x)
        s, p = self.system_at(lam)
        nr = self.nr
        sens_col = self.param.name == "dphi"
        rT, Phi, sens = period_map(s, r, columns=nr + 1 if sens_col else nr, rtol=self.rtol,
                                   atol=self.atol, p=p)
        G = _linear_act(s, -a)
        g = act(s, rT, -a)
        F = (g - r)[self.act_idx]
        Jm = (G @ Phi - np.eye(nr))[np.ix_(self.act_idx, self.act_idx)]
        xi = generators(s, g)
        for k, j in enumerate(self.pos):
            Jm[:, j] = -xi[self.act_idx, k]
        if sens_col:
            Flam = (G @ sens)[self.act_idx]
        else:
            Flam = self._fd_lam(x, F)
        return F, Jm, Flam, Phi

    def _fd_lam(self, x: np.ndarray, F0: np.ndarray) -> np.ndarray:
        lam = float(x[-1])
        h = FD_STEP * max(1.0, abs(lam))
        xp, xm = x.copy(), x.copy()
        xp[-1] += h
        xm[-1] -= h
        try:
            fp = self.residual(xp)
        except ValueError:  # outside the parameter's bounds: one-sided
            return (F0 - self.residual(xm)) / h
        try:
            fm = self.residual(xm)
        except ValueError:
            return (fp - F0) / h
        return (fp - fm) / (2.0 * h)

    def correct(self, x0: np.ndarray, c: np.ndarray, d: float) -> Point | None:
        """Newton on ``F(x) = 0, c . x = d`` from ``x0``; ``None`` if it fails."""
        x = np.array(x0, dtype=float)
        res_hist: list[float] = []
        label = self.param.label
        for it in range(self.max_iter + 1):
            try:
                F, Fz, Flam, Phi = self.linearize(x)
            except SolverError as exc:  # the integration failed
                self.last_failure = f"{exc.what} stopped with {exc.why} at {label} = " \
                                    f"{x[-1]:.6g}"
                return None
            except (RuntimeError, ValueError) as exc:  # e.g. the parameter out of its bounds
                self.last_failure = str(exc)
                return None
            res = float(np.max(np.abs(F)))
            res_hist.append(res)
            if not math.isfinite(res):
                self.last_failure = f"the residual became non-finite at {label} = {x[-1]:.6g}"
                return None
            if res < self.tol and abs(float(c @ x) - d) <= 1e-12 * max(1.0, abs(d)):
                return self._point(x, Phi, Fz, Flam, res_hist)
            if it == self.max_iter:
                self.last_failure = (f"Newton did not reach the tolerance {self.tol:g} in "
                                     f"{self.max_iter} iterations (residual {res:.2g} at "
                                     f"{label} = {x[-1]:.6g})")
                return None
            if it > 3 and res > 10 * res_hist[0]:
                self.last_failure = (f"Newton diverged (residual {res_hist[0]:.2g} to "
                                     f"{res:.2g} at {label} = {x[-1]:.6g})")
                return None
            J = np.vstack([np.column_stack([Fz, Flam]), c[None, :]])
            try:
                dx = np.linalg.solve(J, -np.concatenate([F, [float(c @ x) - d]]))
            except np.linalg.LinAlgError:
                self.last_failure = f"the Jacobian was singular at {label} = {x[-1]:.6g}"
                return None
            x = x + dx
        return None

    def _point(self, x, Phi, Fz, Flam, res_hist) -> Point:
        r, a, lam = self.unpack(x)
        s, p = self.system_at(lam)
        o = _finish(s, r, a, res_hist, True, 1, self.rtol, self.atol, "variational",
                    self.n_samples, p, Phi=Phi)
        return Point(x.copy(), o, Fz, Flam, len(res_hist) - 1)

    def tangent(self, pt: Point, orient: np.ndarray | None) -> np.ndarray:
        """Unit (W-norm) null vector of ``[F_z F_lam]`` at ``pt``, with ``t . W orient > 0``
        (``orient`` None: increasing parameter)."""
        na = len(pt.Fz)
        row = self.w * orient if orient is not None else np.eye(na + 1)[-1]
        J = np.vstack([np.column_stack([pt.Fz, pt.Flam]), row[None, :]])
        rhs = np.zeros(na + 1)
        rhs[-1] = 1.0
        try:
            t = np.linalg.solve(J, rhs)
        except np.linalg.LinAlgError:
            t = np.linalg.svd(np.column_stack([pt.Fz, pt.Flam]))[2][-1]
        t = t / self.norm(t)
        ref = orient if orient is not None else np.eye(na + 1)[-1]
        if float(t @ (self.w * ref)) < 0:
            t = -t
        return t

    def solve_at(self, lam: float, guess: np.ndarray) -> Point | None:
        """The orbit at the parameter value ``lam`` from the guess ``x`` (natural)."""
        x = np.array(guess, dtype=float)
        x[-1] = lam
        e = np.zeros(len(x))
        e[-1] = 1.0
        return self.correct(x, e, lam)


# ---------------------------------------------------------------------------------------------
def on_branch(prob: Problem, new: np.ndarray, pred: np.ndarray, old: np.ndarray) -> bool:
    """Continuity: the corrector stayed near the predictor (not on a branch nearby).

    Near a pitchfork the bifurcating orbits lie O(sqrt(lam - lam_c)) away while the predictor
    errs by O(h^2), so this tells a jump to another branch from a genuine step.
    """
    return prob.norm(new - pred) <= CONTINUITY * prob.norm(pred - old) + 1e-7


def same_relation(a: Orbit, b: Orbit) -> bool:
    """Whether two orbits are of one regime (opposed, aligned, drifting, other)."""
    return a.regime == b.regime
