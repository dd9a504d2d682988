"""Periodic orbits modulo the rotation symmetry and their Floquet multipliers.

The equations are invariant under ``g_a``: rotate every heading by ``a`` and the platform
displacement and velocity by ``R(a)`` (model ``fixed``: each sleigh's heading on its own, one
angle per sleigh). The period map ``P`` (one forcing period, ``t = 0 -> T``) therefore commutes
with ``g_a`` and a steady state is a *relative* periodic orbit: ``P(r) = g_a r`` with an
unknown drift angle ``a`` per period (mean yaw rate ``a / T``). :func:`find_orbit` solves

    F(r, a) = g_{-a} P(r) - r = 0,   theta_1(0) held at its guess (the phase condition)

by Newton's method, with ``dP/dr`` (the monodromy) from the tangent-linear field of
:mod:`sleighsync.engine.variational`. The Floquet multipliers are the eigenvalues of
``G_{-a} dP/dr``, the linearisation of ``r -> g_{-a} P(r)``; the generator of the symmetry,
``xi(r)``, is an eigenvector with multiplier exactly 1, and is identified by its eigenvector.

Branches of such orbits are followed in a parameter by :mod:`.continuation`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..angles import wrap_angle
from ..defaults import DEFAULT_ORBIT_ATOL as DEFAULT_ATOL
from ..defaults import DEFAULT_ORBIT_RTOL as DEFAULT_RTOL
from ..engine.ensemble import run_ensemble
from ..engine.layout import N_SLEIGH_R, R_SLEIGH, S_TH, S_U, S_W, Y_X, Y_XD, Y_Y, Y_YD
from ..engine.model import n_state, pack_params
from ..engine.variational import flow, n_reduced, reduced_from_full
from ..limits import check_count, check_tolerances
from ..params import System

SYNC_TOL = 1e-6  # relative tolerance of the in-phase / anti-phase and heading tests
DRIFT_TOL = 1e-7  # rad per period: an orbit drifting less is locked (symmetric ones: ~1e-12)
MAX_NEWTON_ITER = 100
"""Most Newton iterations an orbit solve may be given (``max_iter``): it converges
quadratically in fewer than 12 from a guess it can converge from, and each iteration
integrates the monodromy over a period (minutes for 256 sleighs)."""


class SolverError(RuntimeError, ValueError):
    """An integration of the orbit solvers failed at inputs that passed every check (a valid
    but extreme parameter such as ``B = 1e300``, a forcing so fast that a run needs more than
    the step budget). The message names the inputs and what stopped. A ``RuntimeError`` for
    code that catches failed integrations, and a ``ValueError`` because its cause is the
    input: the command line says it in one line (exit 2). ``what`` was integrated and ``why``
    it stopped, as :func:`failure_text` puts them in the message."""

    def __init__(self, message: str, what: str = "", why: str = "") -> None:
        super().__init__(message)
        self.what, self.why = what, why

    def __reduce__(self):  # picklable with its fields (worker processes send it back)
        return (type(self), (str(self), self.what, self.why))


def named_inputs(system: System, limit: int = 6) -> str:
    """The parameters of ``system`` that differ from their declared defaults, for a message:
    ``"B=1e+300"``, ``"beta=2, phi=[0, 3.14159]"`` (at most ``limit``; ``"the defaults"``
    when none does)."""
    from ..params import PLATFORM_PARAMS, SLEIGH_PARAMS, default_theta0

    def fmt(vals) -> str:
        if len(set(vals)) == 1:
            return f"{vals[0]:.6g}"
        shown = ", ".join(f"{v:.6g}" for v in vals[:3])
        return f"[{shown}{', ...' if len(vals) > 3 else ''}]"

    out = []
    for name, decl in SLEIGH_PARAMS.items():
        vals = system.sleigh_values(name)
        ref = default_theta0(system.n) if name == "theta0" else [decl.default] * system.n
        if any(v != r for v, r in zip(vals, ref, strict=True)):
            out.append(f"{name}={fmt(vals)}")
    for name, decl in PLATFORM_PARAMS.items():
        if getattr(system.platform, name) != decl.default:
            out.append(f"{name}={getattr(system.platform, name):.6g}")
    if system.forcing.Omega is not None:
        out.append(f"Omega={system.forcing.Omega:.6g}")
    elif system.forcing.beta != 1.0:
        out.append(f"beta={system.forcing.beta:.6g}")
    if not out:
        return "the defaults"
    return ", ".join(out[:limit]) + (f" and {len(out) - limit} more" if len(out) > limit else "")


def _integrate(system: System, p: np.ndarray, y0: np.ndarray, t0: float, times, rtol: float,
               atol: float, what: str) -> np.ndarray:
    """:func:`~sleighsync.engine.variational.flow`, with a failure raised as
    :class:`SolverError` naming the inputs and ``what`` was integrated."""
    try:
        return flow(p, y0, system.n, t0, times, rtol=rtol, atol=atol)
    except RuntimeError as exc:
        why = _status_text(exc)
        raise SolverError(failure_text(system, what, why, rtol, atol), what, why) from None


def _status_text(exc: Exception) -> str:
    from ..engine.layout import STATUS

    m = re.search(r"status (\d+)", str(exc))
    return STATUS.get(int(m.group(1)), str(exc)) if m else str(exc)


def failure_text(system: System, what: str, why: str, rtol: float, atol: float) -> str:
    """One line: the orbit solver failed at these inputs, where and why."""
    return (f"the orbit solver failed at {named_inputs(system)} (integration rtol {rtol:g}, "
            f"atol {atol:g}): {what} stopped with {why}; the inputs pass their checks but the "
            f"integrator cannot follow this system (values nearer the defaults, or a shorter "
            f"run, may)")


# ---------------------------------------------------------------------------------------------
# the symmetry
def _sleigh_index(n: int, offset: int) -> np.ndarray:
    """Indices of one component (``S_U``, ``S_W``, ``S_TH``) of every sleigh in the reduced
    state."""
    return np.array([R_SLEIGH + N_SLEIGH_R * i + offset for i in range(n)])


def _theta_index(n: int) -> np.ndarray:
    return _sleigh_index(n, S_TH)


def _active(system: System) -> np.ndarray:
    """Reduced components that move: all, or (fixed ground) the sleigh components only."""
    nr = n_reduced(system.n)
    return np.arange(R_SLEIGH, nr) if system.model == "fixed" else np.arange(nr)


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
    for i in (Y_X, Y_XD):  # the pairs (X, Y) and (Xdot, Ydot)
        x, y = r[i], r[i + 1]
        out[i] = c * x - s * y
        out[i + 1] = s * x + c * y
    out[th] += a[0]
    return out


def _linear_act(system: System, a: Sequence[float]) -> np.ndarray:
    """Matrix of the linear part of ``g_a`` on the reduced state."""
    nr = n_reduced(system.n)
    G = np.eye(nr)
    if system.model != "fixed":
        c, s = math.cos(a[0]), math.sin(a[0])
        for i in (Y_X, Y_XD):
            G[i:i + 2, i:i + 2] = [[c, -s], [s, c]]
    return G


def generators(system: System, r: np.ndarray) -> np.ndarray:
    """Columns ``xi_k(r) = d/da_k g_a r`` at ``a = 0`` (shape nr x number of angles)."""
    nr = n_reduced(system.n)
    th = _theta_index(system.n)
    if system.model == "fixed":
        X = np.zeros((nr, system.n))
        X[th, np.arange(system.n)] = 1.0
        return X
    xi = np.zeros((nr, 1))
    xi[Y_X, 0], xi[Y_Y, 0], xi[Y_XD, 0], xi[Y_YD, 0] = -r[Y_Y], r[Y_X], -r[Y_YD], r[Y_XD]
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
    system.require_periodic_forcing("the period map")
    n = system.n
    nr = n_reduced(n)
    p = pack_params(system) if p is None else p
    y0 = np.zeros(nr * (columns + 1))
    y0[:nr] = r
    for k in range(min(columns, nr)):
        y0[nr * (k + 1) + k] = 1.0
    yT = _integrate(system, p, y0, 0.0, [periods * system.period], rtol, atol,
                    f"the integration over {periods} forcing period{'s' if periods > 1 else ''}"
                    f" ({periods * system.period:.4g} s)")[0]
    Phi = yT[nr:nr * (nr + 1)].reshape(nr, nr).T if columns >= nr else None
    sens = yT[nr * (nr + 1):].copy() if columns == nr + 1 else None
    return yT[:nr].copy(), Phi, sens


def monodromy_fd(system: System, r: np.ndarray, a: Sequence[float], *, periods: int = 1,
                 h: float = 1e-6, rtol: float = DEFAULT_RTOL,
                 atol: float = DEFAULT_ATOL) -> np.ndarray:
    """Central finite differences of ``r -> g_{-a} P(r)`` (the checked fallback)."""
    nr = n_reduced(system.n)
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

    def __repr__(self) -> str:
        ub = ", ".join(f"{u:.6g}" for u in self.ubar)
        state = ("stable" if self.stable else "unstable") if self.converged else "NOT converged"
        return (f"<Orbit: {self.system.model}, dphi = {self.system.dphi:.6g} rad, {state} "
                f"(max |multiplier| {self.max_modulus:.6g}), {self.heading_relation} headings, "
                f"ubar = ({ub}) m/s, rotation per period {float(self.alpha[0]):.3g} rad>")

    def _repr_html_(self) -> str:
        import html

        sym = set(self.symmetry_indices)
        rows = "".join(f"<tr><td>{j + 1}</td><td>{m.real:.8g}</td><td>{m.imag:.8g}</td>"
                       f"<td>{abs(m):.8g}</td><td>{'symmetry' if j in sym else ''}</td></tr>"
                       for j, m in enumerate(self.multipliers))
        return (f"<p>{html.escape(repr(self))}</p><table><tr><th>multiplier</th><th>re</th>"
                f"<th>im</th><th>|mu|</th><th></th></tr>{rows}</table>")

    @property
    def symmetry_index(self) -> int:
        """The index in ``multipliers`` of the (first) symmetry multiplier, the one equal to 1 that
        the rotation symmetry gives."""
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
    def regime(self) -> str:
        """``drifting`` (the headings turn together: ``|alpha| > DRIFT_TOL``), else the heading
        relation (``opposed``, ``aligned``, ``other``; ``single``). Unlike the heading relation
        alone this tells a drifting orbit whose headings happen to be opposed (at ``dphi = 0``
        the swap of two identical sleighs forces it) from a locked one."""
        if self.heading_relation != "single" and float(np.max(np.abs(self.alpha))) > DRIFT_TOL:
            return "drifting"
        return self.heading_relation

    @property
    def max_modulus(self) -> float:
        """Largest modulus among the non-symmetry multipliers (< 1: stable)."""
        nt = self.nontrivial
        return float(np.max(np.abs(nt))) if len(nt) else 0.0

    @property
    def stable(self) -> bool:
        """Whether the orbit converged and every non-symmetry multiplier lies inside the unit circle
        (``max_modulus < 1``)."""
        return bool(self.converged and self.max_modulus < 1.0)

    def to_dict(self) -> dict[str, Any]:
        """The orbit as plain data (JSON, ``sleighsync orbit --json``): system identity, period,
        drift ``alpha``, multipliers as ``[re, im]`` and moduli, the symmetry multipliers and how
        far they are from 1, stability, heading relation, averages, Newton residuals and the
        state. The monodromy matrix is left out."""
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
            "heading_relation": self.heading_relation, "regime": self.regime,
            "ubar": list(self.ubar),
            "thetabar": list(self.thetabar), "platform_amplitude": self.platform_amplitude,
            "newton_residuals": list(self.newton_residuals), "converged": self.converged,
            "jacobian": self.jacobian, "state": [float(x) for x in self.state],
        }


def guess_from_simulation(system: System, t_end: float = 1000.0, *, rtol: float = 1e-10,
                          atol: float = 1e-12) -> np.ndarray:
    """Reduced state after a long run, taken at a whole number of forcing periods."""
    system.require_periodic_forcing("an orbit guess")
    k = max(1, math.ceil(t_end / system.period))
    res = run_ensemble([system], k * system.period, average_periods=1, rtol=rtol, atol=atol,
                       threads=1, errors="ignore")  # a guess: checked below, refined by Newton
    if res.status[0] != 0:
        what = f"the run to the first guess ({k * system.period:.4g} s from the initial state)"
        why = res.row(0)["status"]
        raise SolverError(failure_text(system, what, why, rtol, atol), what, why)
    r = reduced_from_full(res.final[0], system.n)
    th = _theta_index(system.n)
    r[th] -= 2 * math.pi * np.round(r[th[0]] / (2 * math.pi))  # a symmetry: rotation by 2 pi k
    return r


def _solve_newton(system: System, r0: np.ndarray, alpha0: np.ndarray | None, *, periods: int,
                  tol: float, max_iter: int, rtol: float, atol: float, jac: str,
                  p: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[float], bool]:
    """Newton on ``F(r, a)``; the fixed heading(s) carry the phase condition."""
    nr = n_reduced(system.n)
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
    ys = _integrate(system, p, r, 0.0, times, rtol, atol, "the sampling of one period")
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
    u = samples[:, _sleigh_index(n, S_U)]
    th = samples[:, _sleigh_index(n, S_TH)]
    w = np.full(N + 1, 1.0 / N)
    w[0] = w[-1] = 0.5 / N
    ubar = tuple(float(x) for x in w @ u)
    thetabar = tuple(float(x) for x in w @ th)
    amp = float(np.max(np.hypot(samples[:, Y_X], samples[:, Y_Y])))
    if n == 1:
        return "single", None, "single", ubar, thetabar, amp
    # compare (u, omega): u alone cannot tell, since a sleigh under -tau follows the mirror
    # image (u, -omega, -theta), so u often has period T/2 and matches either way
    wv = samples[:, _sleigh_index(n, S_W)]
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
    tol : float, default 1e-10
        Newton stops when ``max |g_{-a} P(r) - r| < tol``.
    max_iter : int, default 12
        Newton iterations, at most :data:`MAX_NEWTON_ITER`.
    rtol : float, default 1e-12
        Relative tolerance of the integrations (shooting and monodromy).
    atol : float, default 1e-14
        Absolute tolerance of the integrations.
    jacobian : str, default "variational"
        ``"variational"`` (tangent-linear field) or ``"fd"`` (central differences, fallback).
    guess_time : float, default 1000
        The run [s] from the system's initial state that gives the first guess.
    n_samples : int, default 256
        Samples per period for the sync classification (even).

    Returns
    -------
    Orbit
        With ``converged`` False when Newton did not reach ``tol`` (multipliers are then those
        of the last iterate).
    """
    if not isinstance(system, System):
        raise ValueError(f"`system` must be a System, got {type(system).__name__}")  # noqa: TRY004
    system.require_periodic_forcing("`orbit` (a periodic orbit)")
    if jacobian not in ("variational", "fd"):
        raise ValueError(f"`jacobian` must be 'variational' or 'fd', got {jacobian!r}")
    if isinstance(periods, bool) or int(periods) != periods or periods < 1:
        raise ValueError(f"`periods` must be an integer >= 1, got {periods!r}")
    if n_samples < 2 or n_samples % 2:
        raise ValueError(f"`n_samples` must be an even integer >= 2, got {n_samples!r}")
    check_tolerances(rtol, atol)
    max_iter = check_count(max_iter, "max_iter", MAX_NEWTON_ITER, low=0,
                           what="sleighsync.stability.floquet.MAX_NEWTON_ITER")
    n = system.n
    nr = n_reduced(n)
    if guess is None:
        r0 = guess_from_simulation(system, guess_time)
    else:
        g = np.asarray(guess, dtype=float).ravel()
        if g.size == n_state(n) and g.size != nr:
            r0 = reduced_from_full(g, n)
        elif g.size == nr:
            r0 = g.copy()
        else:
            raise ValueError(f"`guess` must hold {nr} (reduced) or {n_state(n)} values, "
                             f"got {g.size}")
    if system.model == "fixed":
        r0[:R_SLEIGH] = 0.0  # the platform does not move on fixed ground
    p = pack_params(system)
    a0 = None if alpha is None else np.asarray(alpha, dtype=float).ravel()
    r, a, residuals, ok = _solve_newton(system, r0, a0, periods=int(periods), tol=tol,
                                        max_iter=max_iter, rtol=rtol, atol=atol, jac=jacobian,
                                        p=p)
    return _finish(system, r, a, residuals, ok, int(periods), rtol, atol, jacobian, n_samples, p)


def _finish(system, r, a, residuals, ok, periods, rtol, atol, jacobian, n_samples, p,
            Phi: np.ndarray | None = None) -> Orbit:
    """The :class:`Orbit` at ``(r, a)``: multipliers (from ``Phi``, ``dP/dr`` at ``r``, when
    the caller has it from its last Newton iteration; else integrated here) and the sync
    classification from ``n_samples`` samples of one period."""
    nr = n_reduced(system.n)
    act_idx = _active(system)
    T = periods * system.period
    if jacobian == "fd":
        Mfull = monodromy_fd(system, r, a, periods=periods, rtol=rtol, atol=atol)
    else:
        if Phi is None:
            _, Phi, _ = period_map(system, r, periods=periods, columns=nr, rtol=rtol,
                                   atol=atol, p=p)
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
