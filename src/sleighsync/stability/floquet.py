"""Periodic orbits modulo the rotation symmetry, their Floquet multipliers, continuation in dphi.

The equations are invariant under ``g_a``: rotate every heading by ``a`` and the platform
displacement and velocity by ``R(a)`` (model ``fixed``: each sleigh's heading on its own, one
angle per sleigh). The period map ``P`` (one forcing period, ``t = 0 -> T``) therefore commutes
with ``g_a`` and a steady state is a *relative* periodic orbit: ``P(r) = g_a r`` with an
unknown drift angle ``a`` per period (mean yaw rate ``a / T``). :func:`find_orbit` solves

    F(r, a) = g_{-a} P(r) - r = 0,   theta_1(0) held at its guess (the phase condition)

by Newton's method, with ``dP/dr`` (the monodromy) from the tangent-linear field of
:mod:`sleighsync.variational`. The Floquet multipliers are the eigenvalues of
``G_{-a} dP/dr``, the linearisation of ``r -> g_{-a} P(r)``; the generator of the symmetry,
``xi(r)``, is an eigenvector with multiplier exactly 1, and is identified by its eigenvector.

:func:`continue_dphi` follows branches of such orbits in ``dphi`` (natural parameter, tangent
predictor from the phase-shift sensitivity column), detects where a multiplier leaves the unit
circle and bisects each crossing to a given width.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from ..angles import wrap_angle
from ..engine.ensemble import run_ensemble
from ..engine.model import pack_params
from ..engine.variational import flow, reduced_from_full
from ..params import System, build_system

DEFAULT_RTOL = 1e-12
DEFAULT_ATOL = 1e-14
SYNC_TOL = 1e-6  # relative tolerance of the in-phase / anti-phase and heading tests


# ---------------------------------------------------------------------------------------------
# the symmetry
def _theta_index(n: int) -> np.ndarray:
    return np.array([4 + 3 * i + 2 for i in range(n)])


def _active(system: System) -> np.ndarray:
    """Reduced components that move: all, or (fixed ground) the sleigh components only."""
    nr = 4 + 3 * system.n
    return np.arange(4, nr) if system.model == "fixed" else np.arange(nr)


def _n_gen(system: System) -> int:
    return system.n if system.model == "fixed" else 1


def act(system: System, r: np.ndarray, a: Sequence[float]) -> np.ndarray:
    """``g_a r``: rotate the headings (and, on a platform, X, Y and Xdot, Ydot) by ``a``."""
    out = np.array(r, dtype=float)
    th = _theta_index(system.n)
    if system.model == "fixed":
        out[th] += np.asarray(a, dtype=float)
        return out
    c, s = math.cos(a[0]), math.sin(a[0])
    for i in (0, 2):
        x, y = r[i], r[i + 1]
        out[i] = c * x - s * y
        out[i + 1] = s * x + c * y
    out[th] += a[0]
    return out


def _linear_act(system: System, a: Sequence[float]) -> np.ndarray:
    """Matrix of the linear part of ``g_a`` on the reduced state."""
    nr = 4 + 3 * system.n
    G = np.eye(nr)
    if system.model != "fixed":
        c, s = math.cos(a[0]), math.sin(a[0])
        for i in (0, 2):
            G[i:i + 2, i:i + 2] = [[c, -s], [s, c]]
    return G


def generators(system: System, r: np.ndarray) -> np.ndarray:
    """Columns ``xi_k(r) = d/da_k g_a r`` at ``a = 0`` (shape nr x number of angles)."""
    nr = 4 + 3 * system.n
    th = _theta_index(system.n)
    if system.model == "fixed":
        X = np.zeros((nr, system.n))
        X[th, np.arange(system.n)] = 1.0
        return X
    xi = np.zeros((nr, 1))
    xi[0, 0], xi[1, 0], xi[2, 0], xi[3, 0] = -r[1], r[0], -r[3], r[2]
    xi[th, 0] = 1.0
    return xi


# ---------------------------------------------------------------------------------------------
def period_map(system: System, r: np.ndarray, *, periods: int = 1, columns: int = 0,
               rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
               p: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None,
                                                     np.ndarray | None]:
    """``P(r)`` over ``periods`` forcing periods; optionally the monodromy and sensitivity.

    ``columns``: 0 (state only), ``nr`` (monodromy ``dP/dr``) or ``nr + 1`` (also ``dP/dd``,
    the derivative with respect to a shift of ``dphi``).
    """
    n = system.n
    nr = 4 + 3 * n
    p = pack_params(system) if p is None else p
    y0 = np.zeros(nr * (columns + 1))
    y0[:nr] = r
    for k in range(min(columns, nr)):
        y0[nr * (k + 1) + k] = 1.0
    yT = flow(p, y0, n, 0.0, [periods * system.period], rtol=rtol, atol=atol)[0]
    Phi = yT[nr:nr * (nr + 1)].reshape(nr, nr).T if columns >= nr else None
    sens = yT[nr * (nr + 1):].copy() if columns == nr + 1 else None
    return yT[:nr].copy(), Phi, sens


def monodromy_fd(system: System, r: np.ndarray, a: Sequence[float], *, periods: int = 1,
                 h: float = 1e-6, rtol: float = DEFAULT_RTOL,
                 atol: float = DEFAULT_ATOL) -> np.ndarray:
    """Central finite differences of ``r -> g_{-a} P(r)`` (the checked fallback)."""
    nr = 4 + 3 * system.n
    neg = [-x for x in a]
    D = np.zeros((nr, nr))
    for k in range(nr):
        e = np.zeros(nr)
        e[k] = h
        fp = act(system, period_map(system, r + e, periods=periods, rtol=rtol, atol=atol)[0], neg)
        fm = act(system, period_map(system, r - e, periods=periods, rtol=rtol, atol=atol)[0], neg)
        D[:, k] = (fp - fm) / (2 * h)
    return D


# ---------------------------------------------------------------------------------------------
@dataclass
class Orbit:
    """A relative periodic orbit ``P^k(r) = g_alpha r`` and its stability.

    ``state`` is the reduced state ``[X, Y, Xdot, Ydot, (u_i, omega_i, theta_i)...]`` at
    ``t = 0`` (forcing phase 0); ``multipliers`` are sorted by decreasing modulus and
    ``symmetry_index`` points at the symmetry multiplier (``symmetry_indices`` at all of them
    for fixed ground with several sleighs).
    """

    system: System
    state: np.ndarray
    period: float
    alpha: np.ndarray
    monodromy: np.ndarray
    multipliers: np.ndarray
    symmetry_indices: list[int]
    newton_residuals: list[float]
    converged: bool
    sync_state: str = "single"
    heading_difference: float | None = None
    heading_relation: str = "single"
    ubar: tuple[float, ...] = ()
    thetabar: tuple[float, ...] = ()
    platform_amplitude: float = 0.0
    jacobian: str = "variational"
    extra: dict = field(default_factory=dict)

    @property
    def symmetry_index(self) -> int:
        return self.symmetry_indices[0]

    @property
    def omegabar(self) -> float:
        """Mean yaw rate of sleigh 1 (the heading drift per period over the period)."""
        return float(self.alpha[0] / self.period)

    @property
    def nontrivial(self) -> np.ndarray:
        """Multipliers with the symmetry ones removed."""
        keep = [j for j in range(len(self.multipliers)) if j not in self.symmetry_indices]
        return self.multipliers[keep]

    @property
    def max_modulus(self) -> float:
        """Largest modulus among the non-symmetry multipliers (< 1: stable)."""
        nt = self.nontrivial
        return float(np.max(np.abs(nt))) if len(nt) else 0.0

    @property
    def stable(self) -> bool:
        return bool(self.converged and self.max_modulus < 1.0)

    def to_dict(self) -> dict[str, Any]:
        return {
            "model": self.system.model, "n_sleighs": self.system.n, "dphi": self.system.dphi,
            "period": self.period, "alpha": [float(a) for a in self.alpha],
            "omegabar": self.omegabar,
            "multipliers": [[float(z.real), float(z.imag)] for z in self.multipliers],
            "moduli": [float(abs(z)) for z in self.multipliers],
            "symmetry_multiplier": self.symmetry_index,
            "symmetry_multipliers": list(self.symmetry_indices),
            "symmetry_multiplier_error": float(max(abs(self.multipliers[j] - 1.0)
                                                   for j in self.symmetry_indices)),
            "max_modulus": self.max_modulus, "stable": self.stable,
            "sync_state": self.sync_state, "heading_difference": self.heading_difference,
            "heading_relation": self.heading_relation, "ubar": list(self.ubar),
            "thetabar": list(self.thetabar), "platform_amplitude": self.platform_amplitude,
            "newton_residuals": list(self.newton_residuals), "converged": self.converged,
            "jacobian": self.jacobian, "state": [float(x) for x in self.state],
        }


def guess_from_simulation(system: System, t_end: float = 1000.0, *, rtol: float = 1e-10,
                          atol: float = 1e-12) -> np.ndarray:
    """Reduced state after a long run, taken at a whole number of forcing periods."""
    k = max(1, math.ceil(t_end / system.period))
    res = run_ensemble([system], k * system.period, average_periods=1, rtol=rtol, atol=atol,
                       threads=1)
    if res.status[0] != 0:
        raise RuntimeError(f"the guess run failed: {res.row(0)['status']}")
    r = reduced_from_full(res.final[0], system.n)
    th = _theta_index(system.n)
    r[th] -= 2 * math.pi * np.round(r[th[0]] / (2 * math.pi))  # a symmetry: rotation by 2 pi k
    return r


def _solve_newton(system: System, r0: np.ndarray, alpha0: np.ndarray | None, *, periods: int,
                  tol: float, max_iter: int, rtol: float, atol: float, jac: str,
                  p: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[float], bool]:
    """Newton on ``F(r, a)``; the fixed heading(s) carry the phase condition."""
    nr = 4 + 3 * system.n
    act_idx = _active(system)
    th = _theta_index(system.n)
    fixed_cols = th[:_n_gen(system)]  # held headings; their columns become d/da
    r = np.array(r0, dtype=float)
    if alpha0 is None:
        rT = period_map(system, r, periods=periods, rtol=rtol, atol=atol, p=p)[0]
        alpha0 = rT[fixed_cols] - r[fixed_cols]
    a = np.array(alpha0, dtype=float)
    residuals: list[float] = []
    pos = {c: j for j, c in enumerate(act_idx)}
    for it in range(max_iter + 1):
        if jac == "fd":
            rT = period_map(system, r, periods=periods, rtol=rtol, atol=atol, p=p)[0]
        else:
            rT, Phi, _ = period_map(system, r, periods=periods, columns=nr, rtol=rtol,
                                    atol=atol, p=p)
        g = act(system, rT, -a)
        F = (g - r)[act_idx]
        res = float(np.max(np.abs(F)))
        residuals.append(res)
        if not math.isfinite(res):
            return r, a, residuals, False
        if res < tol:
            return r, a, residuals, True
        if it == max_iter:
            break
        if jac == "fd":
            Mfull = monodromy_fd(system, r, a, periods=periods, rtol=rtol, atol=atol)
        else:
            Mfull = _linear_act(system, -a) @ Phi
        Jm = (Mfull - np.eye(nr))[np.ix_(act_idx, act_idx)]
        xi = generators(system, g)
        for k, c in enumerate(fixed_cols):
            Jm[:, pos[c]] = -xi[act_idx, k]
        try:
            dz = np.linalg.solve(Jm, -F)
        except np.linalg.LinAlgError:
            return r, a, residuals, False
        for k, c in enumerate(fixed_cols):
            a[k] += dz[pos[c]]
            dz[pos[c]] = 0.0
        r[act_idx] += dz
        if len(residuals) > 3 and residuals[-1] > 10 * residuals[0]:
            return r, a, residuals, False  # diverging
    return r, a, residuals, False


def _sample(system: System, r: np.ndarray, period: float, nsamp: int, rtol: float, atol: float,
            p: np.ndarray) -> np.ndarray:
    times = np.linspace(0.0, period, nsamp + 1)[1:]
    ys = flow(p, r, system.n, 0.0, times, rtol=rtol, atol=atol)
    return np.vstack([r[None, :], ys])  # nsamp + 1 rows over [0, period]


def classify(system: System, samples: np.ndarray,
             tol: float = SYNC_TOL) -> tuple[str, float | None, str, tuple, tuple, float]:
    """Sync state, heading difference and relation from one sampled period.

    ``samples``: reduced states at ``k T / N``, ``k = 0..N`` (N even). In-phase:
    ``(u_i, omega_i)(t) = (u_1, omega_1)(t)``; anti-phase: ``(u_i, omega_i)(t) =
    (u_1, omega_1)(t + T/2)`` (for every ``i > 1``), to ``tol`` relative to ``max |u|`` and
    ``max |omega|``. Headings: means over the period (trapezoid), relation
    ``aligned`` / ``opposed`` / ``other`` for ``thetabar_2 - thetabar_1`` near 0 / pi / else.
    """
    n = system.n
    N = samples.shape[0] - 1
    u = samples[:, [4 + 3 * i for i in range(n)]]
    th = samples[:, [4 + 3 * i + 2 for i in range(n)]]
    w = np.full(N + 1, 1.0 / N)
    w[0] = w[-1] = 0.5 / N
    ubar = tuple(float(x) for x in w @ u)
    thetabar = tuple(float(x) for x in w @ th)
    amp = float(np.max(np.hypot(samples[:, 0], samples[:, 1])))
    if n == 1:
        return "single", None, "single", ubar, thetabar, amp
    # compare (u, omega): u alone cannot tell, since a sleigh under -tau follows the mirror
    # image (u, -omega, -theta), so u often has period T/2 and matches either way
    wv = samples[:, [4 + 3 * i + 1 for i in range(n)]]
    per_u, per_w = u[:-1], wv[:-1]
    su = max(float(np.max(np.abs(per_u))), 1e-300)
    sw = max(float(np.max(np.abs(per_w))), 1e-300)
    half = N // 2 if N % 2 == 0 else None

    def same(i: int, shift: int) -> bool:
        du = np.max(np.abs(per_u[:, i] - np.roll(per_u[:, 0], -shift))) / su
        dw = np.max(np.abs(per_w[:, i] - np.roll(per_w[:, 0], -shift))) / sw
        return bool(max(du, dw) <= tol)

    states = []
    for i in range(1, n):
        inph = same(i, 0)
        anti = half is not None and same(i, half)
        states.append("in-phase" if inph else ("anti-phase" if anti else "neither"))
    sync = states[0] if all(s == states[0] for s in states) else "neither"
    hd = wrap_angle(thetabar[1] - thetabar[0])
    if abs(hd) <= tol * math.pi:
        rel = "aligned"
    elif abs(abs(hd) - math.pi) <= tol * math.pi:
        rel = "opposed"
    else:
        rel = "other"
    return sync, hd, rel, ubar, thetabar, amp


def _symmetry_indices(system: System, mult: np.ndarray, vecs: np.ndarray,
                      r: np.ndarray) -> list[int]:
    """Eigenvalues whose eigenvectors lie (most nearly) in the span of the generators."""
    act_idx = _active(system)
    xi = generators(system, r)[act_idx]
    Q, _ = np.linalg.qr(xi)
    score = np.linalg.norm(Q.T @ vecs, axis=0) / np.linalg.norm(vecs, axis=0)
    # a repeated multiplier has an eigenspace, and eig returns an arbitrary basis of it: at a
    # rest state (B = 0) the headings form a family, so 1 is double with eigenvectors e_theta1,
    # e_theta2, neither of them the generator. Score such a cluster by how close its span
    # comes to the generators (largest cosine of the principal angles).
    for j in range(len(mult)):
        cl = np.flatnonzero(np.abs(mult - mult[j]) <= 1e-7 * max(1.0, abs(mult[j])))
        if cl.size > 1:
            Qc, _ = np.linalg.qr(vecs[:, cl])
            score[j] = max(score[j], float(np.linalg.svd(Qc.conj().T @ Q, compute_uv=False)[0]))
    # among ties prefer the eigenvalue nearest 1 (a degenerate eigenspace at 1)
    order = sorted(range(len(mult)), key=lambda j: (-round(score[j], 6), abs(mult[j] - 1)))
    return sorted(order[:xi.shape[1]])


def find_orbit(system: System, guess: np.ndarray | None = None, *, alpha: Sequence[float] |
               None = None, periods: int = 1, tol: float = 1e-10, max_iter: int = 12,
               rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
               jacobian: str = "variational", guess_time: float = 1000.0,
               n_samples: int = 256) -> Orbit:
    """Shoot for a relative periodic orbit of ``system`` and compute its multipliers.

    Parameters
    ----------
    system
        The system (any model; ``fixed`` with one heading angle per sleigh).
    guess
        Reduced state at ``t = 0`` (``4 + 3N`` values) or a full dynamical state
        (``4 + 5N``); ``None`` runs ``guess_time`` seconds from the system's initial state.
    alpha
        Drift angle(s) per orbit period; ``None`` takes it from one period of the guess.
    periods
        Orbit period in forcing periods (1 for the harmonic orbits of the paper).
    tol
        Newton stops when ``max |g_{-a} P(r) - r| < tol``.
    jacobian
        ``"variational"`` (tangent-linear field) or ``"fd"`` (central differences, fallback).
    n_samples
        Samples per period for the sync classification (even).

    Returns
    -------
    Orbit
        With ``converged`` False when Newton did not reach ``tol`` (multipliers are then those
        of the last iterate).
    """
    if not isinstance(system, System):
        raise ValueError(f"`system` must be a System, got {type(system).__name__}")  # noqa: TRY004
    if jacobian not in ("variational", "fd"):
        raise ValueError(f"`jacobian` must be 'variational' or 'fd', got {jacobian!r}")
    if isinstance(periods, bool) or int(periods) != periods or periods < 1:
        raise ValueError(f"`periods` must be an integer >= 1, got {periods!r}")
    if n_samples < 2 or n_samples % 2:
        raise ValueError(f"`n_samples` must be an even integer >= 2, got {n_samples!r}")
    n = system.n
    nr = 4 + 3 * n
    if guess is None:
        r0 = guess_from_simulation(system, guess_time)
    else:
        g = np.asarray(guess, dtype=float).ravel()
        if g.size == 4 + 5 * n and g.size != nr:
            r0 = reduced_from_full(g, n)
        elif g.size == nr:
            r0 = g.copy()
        else:
            raise ValueError(f"`guess` must hold {nr} (reduced) or {4 + 5 * n} values, "
                             f"got {g.size}")
    if system.model == "fixed":
        r0[:4] = 0.0
    p = pack_params(system)
    a0 = None if alpha is None else np.asarray(alpha, dtype=float).ravel()
    r, a, residuals, ok = _solve_newton(system, r0, a0, periods=int(periods), tol=tol,
                                        max_iter=max_iter, rtol=rtol, atol=atol, jac=jacobian,
                                        p=p)
    return _finish(system, r, a, residuals, ok, int(periods), rtol, atol, jacobian, n_samples, p)


def _finish(system, r, a, residuals, ok, periods, rtol, atol, jacobian, n_samples, p) -> Orbit:
    nr = 4 + 3 * system.n
    act_idx = _active(system)
    T = periods * system.period
    if jacobian == "fd":
        Mfull = monodromy_fd(system, r, a, periods=periods, rtol=rtol, atol=atol)
    else:
        _, Phi, _ = period_map(system, r, periods=periods, columns=nr, rtol=rtol, atol=atol, p=p)
        Mfull = _linear_act(system, -a) @ Phi
    Mred = Mfull[np.ix_(act_idx, act_idx)]
    mult, vecs = np.linalg.eig(Mred)
    order = np.lexsort((-np.angle(mult), -np.abs(mult)))
    mult, vecs = mult[order], vecs[:, order]
    sym = _symmetry_indices(system, mult, vecs, r)
    samples = _sample(system, r, T, n_samples, rtol, atol, p)
    sync, hd, rel, ubar, thetabar, amp = classify(system, samples)
    return Orbit(system=system, state=r, period=T, alpha=a, monodromy=Mred, multipliers=mult,
                 symmetry_indices=sym, newton_residuals=residuals, converged=ok,
                 sync_state=sync, heading_difference=hd, heading_relation=rel, ubar=ubar,
                 thetabar=thetabar, platform_amplitude=amp, jacobian=jacobian)


def convergence_orders(residuals: Sequence[float]) -> list[float]:
    """Estimated orders ``log(r_{k+1}/r_k) / log(r_k/r_{k-1})`` (2 for quadratic)."""
    out = []
    for k in range(1, len(residuals) - 1):
        r0, r1, r2 = residuals[k - 1], residuals[k], residuals[k + 1]
        if min(r0, r1, r2) > 0 and r1 != r0:
            out.append(math.log(r2 / r1) / math.log(r1 / r0))
    return out


# ---------------------------------------------------------------------------------------------
# continuation in dphi
def with_dphi(system: System, dphi: float) -> System:
    """The same system with ``phi_i = phi_1 + i dphi`` (sleigh ``i`` 0-based)."""
    phi0 = system.sleighs[0].phi
    sl = tuple(replace(s, phi=phi0 + i * float(dphi)) for i, s in enumerate(system.sleighs))
    return replace(system, sleighs=sl)


def _tangent(system: System, orbit: Orbit, rtol: float, atol: float) -> np.ndarray:
    """``d(r, a)/d dphi`` along the branch: ``-F_z^{-1} F_d`` (active comps + angles)."""
    nr = 4 + 3 * system.n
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

    def boundaries_table(self) -> pd.DataFrame:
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
    nr = 4 + 3 * system.n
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


DEFAULT_STARTS = (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)


def continue_dphi(system: System | None = None, starts: Sequence[float] = DEFAULT_STARTS, *,
                  span: tuple[float, float] = (0.0, 2 * math.pi), step: float = 2 * math.pi / 64,
                  width: float = 1e-4, min_step: float | None = None, tol: float = 1e-10,
                  max_iter: int = 12, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                  guess_time: float = 1000.0, n_samples: int = 64,
                  progress: Callable[[int, float, Orbit], None] | None = None) -> Continuation:
    """Follow branches of orbits in ``dphi`` across ``span`` and locate stability boundaries.

    Each entry of ``starts`` seeds one branch: the orbit reached after ``guess_time`` seconds
    from the system's initial state at that ``dphi``, refined by Newton, then followed both ways
    with a tangent predictor and step halving down to ``min_step`` (default ``width``): a branch
    ends where no orbit continuous with it (same heading relation) is found one ``min_step``
    further. Between consecutive orbits whose stability differs, the crossing is bisected until
    the bracket is ``<= width`` rad.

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
    if not (span[0] < span[1]):
        raise ValueError(f"`span` must be increasing, got {span!r}")
    for name, v in (("step", step), ("width", width), ("min_step", min_step or width)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"`{name}` must be a number > 0, got {v!r}")
    min_step = width if min_step is None else min_step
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
