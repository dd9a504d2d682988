"""Symbolic derivation of the equations of motion with :mod:`sympy.physics.mechanics`.

The derivation starts from the Lagrangian (4) of the paper with each sleigh's centre of mass
``r_i = (xr_i, yr_i)`` measured *relative to the platform*, and applies Lagrange's method with one
nonholonomic constraint multiplier per sleigh (the paper's equation (8)):

* kinetic energy ``T = M |R'|^2/2 + sum_i (m_i |R' + r_i'|^2/2 + I_i omega_i^2/2)``, potential
  ``V = K (X^2 + Y^2)`` (four springs, restoring force ``-2K R``);
* constraint: the velocity of the contact point ``P_i = G_i - b_i e1_i`` *relative to the
  platform* has no ``e2_i`` component (computed from the point kinematics, not typed in);
* loads: viscous force ``-c_i u_i e1_i`` on the sleigh at its centre of mass with the reaction
  ``+c_i u_i e1_i`` on the platform (Rayleigh dissipation on relative velocities), yaw torque
  ``tau_i - c_r,i omega_i`` with ``tau_i = B_i sin(Omega t + phi_i)``.

sympy forms the ``2 + 3N`` Euler-Lagrange equations in ``(X, Y, xr_i, yr_i, theta_i)`` with the
multipliers ``lambda_i`` (sign chosen as in (8): ``+lambda_i dC_i/dq'``, so ``lambda_i`` is the
transverse force on sleigh ``i`` along ``e2_i``). They are then reduced to the speeds
``u_i = r_i'.e1_i`` and ``omega_i = theta_i'``: the ``2 + 3N`` equations are linear in the
``2 + 3N`` unknowns ``(X'', Y'', u_i', omega_i', lambda_i)``; each sleigh's three equations are
solved for ``(u_i', omega_i', lambda_i)`` in terms of the platform acceleration, and the platform
equations (the ``X``/``Y`` equations minus the sleighs' ``xr``/``yr`` equations) then give a 2x2
linear system for ``(X'', Y'')``.

sympy is an optional dependency (``pip install sleighsync[derive]``); it is imported inside the
functions here, so ``import sleighsync`` never needs it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np

from ..engine.layout import SLEIGH_P_NAMES

SYMPY_MISSING = "sympy is not installed; install it with: pip install sleighsync[derive]"

SLEIGH_SYMBOLS = SLEIGH_P_NAMES
"""Per-sleigh parameters (those the vector field reads, declared once in the engine's layout),
in the order of :func:`param_vector` (after ``M, K, Omega``)."""


def require_sympy():
    """Import sympy, or raise ``ImportError`` with the one-line install hint."""
    try:
        import sympy
        import sympy.physics.mechanics  # noqa: F401
    except ImportError:  # pragma: no cover - exercised only without the extra
        raise ImportError(SYMPY_MISSING) from None
    return sympy


@dataclass
class Derivation:
    """Result of :func:`derive` for ``n`` sleighs. All expressions are sympy objects.

    Plain symbols stand for the reduced state: ``X, Y, VX, VY`` (platform), ``u[i], w[i], th[i]``
    (forward speed relative to the platform, yaw rate, heading) and the unknowns ``AX, AY``
    (platform acceleration), ``udot[i], wdot[i]``, ``lam[i]`` (constraint forces).
    """

    n: int
    t: Any
    X: Any
    Y: Any
    VX: Any
    VY: Any
    AX: Any
    AY: Any
    M: Any
    K: Any
    Omega: Any
    u: list
    w: list
    th: list
    x: list  # absolute sleigh positions (carried by the state, absent from the right-hand side)
    y: list
    udot: list
    wdot: list
    lam: list
    par: list  # per sleigh: dict name -> symbol (m, I, b, c, c_r, B, phi)
    tau: list  # per sleigh: B sin(Omega t + phi)
    eom: Any  # the 2 + 3N reduced Euler-Lagrange residuals (== 0), linear in the unknowns
    eom_rows: dict  # name -> residual: "X", "Y", ("xr", i), ("yr", i), ("th", i)
    # structured reduced equations (unknowns on the left, functions of AX, AY on the right)
    body_rows: list  # per sleigh: the (xr, yr) equations projected on (e1, e2)
    sleigh_solution: list  # per sleigh: {udot, wdot, lam} in terms of AX, AY and the state
    platform_equations: tuple  # (M AX, M AY) in terms of lam_i and the state
    xdot: list  # absolute velocity of each sleigh's centre of mass (x', y'), eqs (14)-(15)
    ydot: list
    accel: tuple  # explicit (AX, AY)
    rhs: list = field(default_factory=list)  # explicit right-hand side, compiled state order

    @property
    def state(self) -> list:
        """State symbols in the order of the compiled model: X, Y, VX, VY, (u, w, th, x, y)_i."""
        s = [self.X, self.Y, self.VX, self.VY]
        for i in range(self.n):
            s += [self.u[i], self.w[i], self.th[i], self.x[i], self.y[i]]
        return s

    @property
    def params(self) -> list:
        """Parameter symbols in the order of :func:`param_vector`."""
        p = [self.M, self.K, self.Omega]
        for i in range(self.n):
            p += [self.par[i][k] for k in SLEIGH_SYMBOLS]
        return p

    def explicit(self, i: int) -> dict:
        """``udot, wdot, lam`` of sleigh ``i`` with the explicit platform acceleration."""
        sp = require_sympy()
        sub = {self.AX: self.accel[0], self.AY: self.accel[1]}
        return {k: sp.sympify(v).xreplace(sub) for k, v in self.sleigh_solution[i].items()}


def _linsolve(sp, eqs, unknowns) -> list:
    """Solve equations linear in ``unknowns`` by Cramer's rule, without simplification."""
    A, rhs = sp.linear_eq_to_matrix([sp.expand(e) for e in eqs], unknowns)
    rows = [list(A.row(r)) for r in range(A.rows)]
    det = _det(rows)
    out = []
    for k in range(len(unknowns)):
        out.append(_det([r[:k] + [rhs[j]] + r[k + 1:] for j, r in enumerate(rows)]) / det)
    return out


def _det(rows: list) -> Any:
    """Laplace expansion (the systems here are at most 3x3); no simplification attempted,
    which is what keeps the derivation fast for several sleighs."""
    if len(rows) == 1:
        return rows[0][0]
    total = 0
    for k, a in enumerate(rows[0]):
        if a != 0:
            minor = [r[:k] + r[k + 1:] for r in rows[1:]]
            total += (-1) ** k * a * _det(minor)
    return total


def _cos2(sp, expr, th):
    """Expand and rewrite every ``cos(th)**k`` (k >= 2) through cos^2 = 1 - sin^2: a canonical
    form in which trigonometric identities of one angle cancel (cheap, unlike ``trigsimp``)."""
    c, s = sp.cos(th), sp.sin(th)
    expr = sp.expand(expr)
    expr = expr.replace(lambda e: e.is_Pow and e.base == c and e.exp.is_Integer and e.exp >= 2,
                        lambda e: (1 - s**2) ** (e.exp // 2) * c ** (e.exp % 2))
    return sp.expand(expr)


def _trig1(sp, expr, th):
    """:func:`_cos2` applied to numerator and denominator of a rational expression."""
    num, den = sp.fraction(sp.together(expr))
    num, den = _cos2(sp, num, th), _cos2(sp, den, th)
    return sp.expand(sp.cancel(num / den)) if den != 1 else num


def _trig_all(sp, expr, angles):
    """:func:`_trig1` for every angle that occurs in a polynomial expression."""
    for th in angles:
        if expr.has(th):
            expr = _cos2(sp, expr, th)
    return expr


def _symbols(n: int):
    sp = require_sympy()
    t = sp.Symbol("t")
    par = []
    for i in range(1, n + 1):
        par.append({
            "m": sp.Symbol(f"m_{i}", positive=True),
            "I": sp.Symbol(f"I_{i}", positive=True),
            "b": sp.Symbol(f"b_{i}", nonnegative=True),
            "c": sp.Symbol(f"c_{i}", nonnegative=True),
            "c_r": sp.Symbol(f"c_r{i}", nonnegative=True),
            "B": sp.Symbol(f"B_{i}", real=True),
            "phi": sp.Symbol(f"phi_{i}", real=True),
        })
    return t, par


@dataclass
class _Mechanics:
    """Step 1 of :func:`derive`: the Lagrange-d'Alembert system before any reduction."""

    eom: list  # the Euler-Lagrange residuals in the coordinates q
    lam_t: list  # the constraint multipliers (functions of t)
    platform_q: tuple  # (X, Y) as functions of t
    xr: list  # per sleigh: centre of mass relative to the platform, heading (functions of t)
    yr: list
    thq: list
    frames: list  # per sleigh: body frame, centre of mass point
    centres: list
    taus: list  # per sleigh: the rotor torque
    coneqs: list  # per sleigh: the constraint (5) as written for sympy
    N: Any  # the inertial frame
    platform_point: Any


def _mechanics(sp, n: int, par: list, M, K, Om) -> _Mechanics:
    """Configuration, bodies, constraints and loads; Lagrange's equations with multipliers.

    Platform (X, Y); sleigh i: centre of mass relative to the platform (xr, yr), heading
    theta; the knife edge at P = G - b e1 may not slip sideways relative to the platform.
    """
    me = sp.physics.mechanics
    ts = me.dynamicsymbols._t
    Xq, Yq = me.dynamicsymbols("X Y")
    xr = me.dynamicsymbols(f"xr1:{n + 1}")
    yr = me.dynamicsymbols(f"yr1:{n + 1}")
    thq = me.dynamicsymbols(f"theta1:{n + 1}")
    N = me.ReferenceFrame("N")
    O = me.Point("O")  # noqa: E741
    O.set_vel(N, 0)
    Pl = O.locatenew("Pl", Xq * N.x + Yq * N.y)
    Pl.set_vel(N, Pl.pos_from(O).dt(N))
    platform = me.Particle("platform", Pl, M)
    platform.potential_energy = K * (Xq**2 + Yq**2)  # (1/2) 2K X^2 + (1/2) 2K Y^2
    bodies = [platform]
    loads: list = []  # the springs enter through the potential energy
    coneqs = []
    frames, centres, taus = [], [], []
    for i in range(n):
        p = par[i]
        S = N.orientnew(f"S{i + 1}", "Axis", [thq[i], N.z])
        G = Pl.locatenew(f"G{i + 1}", xr[i] * N.x + yr[i] * N.y)
        G.set_vel(N, G.pos_from(O).dt(N))
        P = G.locatenew(f"P{i + 1}", -p["b"] * S.x)
        P.v2pt_theory(G, N, S)
        body = me.RigidBody(f"sleigh{i + 1}", G, S, p["m"], (me.inertia(S, 0, 0, p["I"]), G))
        bodies.append(body)
        # the platform translates without rotating, so velocities relative to it are
        # differences of inertial velocities
        v_rel_G = G.vel(N) - Pl.vel(N)
        v_rel_P = P.vel(N) - Pl.vel(N)
        C = v_rel_P.dot(S.y)  # = -xr' sin + yr' cos - b theta'
        coneqs.append(-C)  # sympy adds -lam dC/dq'; (8) has +lam dC/dq'
        u_rel = v_rel_G.dot(S.x)
        tau = p["B"] * sp.sin(Om * ts + p["phi"])
        # dissipation acts on the relative velocity: the reaction goes to the platform. The
        # reaction torque on the (non-rotating) platform does no work and is omitted.
        loads += [(G, -p["c"] * u_rel * S.x), (Pl, p["c"] * u_rel * S.x),
                  (S, (tau - p["c_r"] * thq[i].diff(ts)) * N.z)]
        frames.append(S)
        centres.append(G)
        taus.append(tau)
    L = me.Lagrangian(N, *bodies)
    q = [Xq, Yq] + [c for i in range(n) for c in (xr[i], yr[i], thq[i])]
    lm = me.LagrangesMethod(L, q, forcelist=loads, frame=N, nonhol_coneqs=coneqs)
    eom = lm.form_lagranges_equations()
    return _Mechanics(list(eom), list(lm.lam_vec), (Xq, Yq), xr, yr, thq, frames, centres,
                      taus, coneqs, N, Pl)


@dataclass
class _Reduced:
    """Step 2 of :func:`derive`: the plain symbols of the reduced state and the substitution
    from the mechanics' functions of t to them."""

    u: list
    w: list
    th: list
    udot: list
    wdot: list
    lam: list
    xs: list
    ys: list
    reduce: Callable[[Any], Any]  # expression in functions of t -> expression in the symbols


def _reduction(sp, n: int, mech: _Mechanics, t) -> _Reduced:
    """Replace the coordinates' velocities by the speeds ``u_i = r_i'.e1_i`` (relative to the
    platform) and ``omega_i = theta_i'``, solving the constraint for the transverse velocity."""
    me = sp.physics.mechanics
    ts = me.dynamicsymbols._t
    Xq, Yq = mech.platform_q
    N, Pl = mech.N, mech.platform_point
    ud = me.dynamicsymbols(f"u1:{n + 1}")
    wd = me.dynamicsymbols(f"omega1:{n + 1}")
    first: dict = {Xq.diff(ts): sp.Symbol("Xdot"), Yq.diff(ts): sp.Symbol("Ydot")}
    second: dict = {Xq.diff(ts, 2): sp.Symbol("Xddot"), Yq.diff(ts, 2): sp.Symbol("Yddot")}
    for i in range(n):
        G, S = mech.centres[i], mech.frames[i]
        v_rel = G.vel(N) - Pl.vel(N)
        qd = [mech.xr[i].diff(ts), mech.yr[i].diff(ts), mech.thq[i].diff(ts)]
        sol = _linsolve(sp, [v_rel.dot(S.x) - ud[i], mech.coneqs[i], qd[2] - wd[i]], qd)
        for k, expr in zip(qd, sol, strict=True):
            expr = _trig1(sp, expr, mech.thq[i])
            first[k] = expr
            # second derivative through the chain rule, with theta' = omega
            second[k.diff(ts)] = expr.diff(ts).subs(mech.thq[i].diff(ts), wd[i])
    plain: dict = {Xq: sp.Symbol("X"), Yq: sp.Symbol("Y")}
    u, w, th, udot, wdot, lam, xs, ys = ([] for _ in range(8))
    for i in range(n):
        j = i + 1
        u.append(sp.Symbol(f"u_{j}", real=True))
        w.append(sp.Symbol(f"omega_{j}", real=True))
        th.append(sp.Symbol(f"theta_{j}", real=True))
        udot.append(sp.Symbol(f"udot_{j}", real=True))
        wdot.append(sp.Symbol(f"omegadot_{j}", real=True))
        lam.append(sp.Symbol(f"lambda_{j}", real=True))
        xs.append(sp.Symbol(f"x_{j}", real=True))
        ys.append(sp.Symbol(f"y_{j}", real=True))
        plain.update({ud[i].diff(ts): udot[i], wd[i].diff(ts): wdot[i], ud[i]: u[i],
                      wd[i]: w[i], mech.thq[i]: th[i], mech.lam_t[i]: lam[i]})
    plain[ts] = t

    def reduce(expr):
        # order matters: second derivatives, then first, then the remaining functions of t
        expr = sp.sympify(expr).xreplace(second).xreplace(first)
        return sp.expand(expr.xreplace(plain))

    return _Reduced(u, w, th, udot, wdot, lam, xs, ys, reduce)


def _sleigh_solutions(sp, n: int, eom_rows: dict, red: _Reduced) -> tuple[list, list]:
    """Step 4: per sleigh, ``(u', omega', lambda)`` in terms of the platform acceleration.

    Rotating each sleigh's (xr, yr) equations onto its body axes (an invertible combination)
    makes them short; then the three unknowns follow from a 3x3 linear solve. Returns the
    solutions and the rotated rows."""
    sleigh_solution, body_rows = [], []
    for i in range(n):
        ct, st = sp.cos(red.th[i]), sp.sin(red.th[i])
        exr, eyr = eom_rows[("xr", i)], eom_rows[("yr", i)]
        e1 = _trig1(sp, ct * exr + st * eyr, red.th[i])
        e2 = _trig1(sp, -st * exr + ct * eyr, red.th[i])
        body_rows.append((e1, e2))
        eqs = [e1, e2, eom_rows[("th", i)]]
        sol = _linsolve(sp, eqs, [red.udot[i], red.wdot[i], red.lam[i]])
        sleigh_solution.append({k: sp.factor_terms(sp.cancel(v))
                                for k, v in zip(("udot", "wdot", "lam"), sol, strict=True)})
    return sleigh_solution, body_rows


def _platform(sp, n: int, eom_rows: dict, sleigh_solution: list, red: _Reduced, M, AX, AY
              ) -> tuple[tuple, tuple]:
    """Step 5: the platform's equations and its explicit acceleration.

    The X (Y) equation minus the sleighs' xr (yr) equations removes the sleigh accelerations,
    leaving M A = spring + sum of reactions; with each lambda_i linear in A, A solves a 2x2
    system. Returns ``((fx, fy), (AX, AY))`` with ``M A = (fx, fy)``."""
    ex = sp.expand(eom_rows["X"] - sum(eom_rows[("xr", i)] for i in range(n)))
    ey = sp.expand(eom_rows["Y"] - sum(eom_rows[("yr", i)] for i in range(n)))
    if ex.has(*red.udot, *red.wdot) or ey.has(*red.udot, *red.wdot):  # pragma: no cover
        raise RuntimeError("platform equations still contain sleigh accelerations")
    fx = sp.expand(-(ex - ex.coeff(AX) * AX) * M / ex.coeff(AX))
    fy = sp.expand(-(ey - ey.coeff(AY) * AY) * M / ey.coeff(AY))
    lam_of_a = {red.lam[i]: sleigh_solution[i]["lam"] for i in range(n)}
    accel = tuple(_linsolve(sp, [M * AX - fx.xreplace(lam_of_a), M * AY - fy.xreplace(lam_of_a)],
                            [AX, AY]))
    return (fx, fy), accel


@cache
def derive(n: int) -> Derivation:
    """Derive the reduced equations of motion of ``n`` sleighs on the spring-mounted platform.

    Steps: the Lagrange-d'Alembert system (:func:`_mechanics`), the reduction to the speeds
    (:func:`_reduction`), the reduced residuals, per sleigh the solution for its accelerations
    and constraint force (:func:`_sleigh_solutions`), the platform (:func:`_platform`), the
    absolute velocities of the centres of mass.

    Raises ``ValueError`` for ``n < 1`` and ``ImportError`` (one-line hint) without sympy.
    Cached per ``n``: the returned object is shared, do not mutate it.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"`n_sleighs` must be an integer >= 1, got {n!r}")
    sp = require_sympy()
    t, par = _symbols(n)
    M = sp.Symbol("M", positive=True)
    K = sp.Symbol("K", nonnegative=True)
    Om = sp.Symbol("Omega", positive=True)
    mech = _mechanics(sp, n, par, M, K, Om)
    red = _reduction(sp, n, mech, t)

    # ---- step 3: the reduced residuals, named by the coordinate they belong to
    rows = [_trig_all(sp, red.reduce(e), red.th) for e in mech.eom]
    names = ("X", "Y", "Xdot", "Ydot", "Xddot", "Yddot")
    X, Y, VX, VY, AX, AY = sp.symbols(names, real=True)
    rename = {sp.Symbol(s): v for s, v in zip(names, (X, Y, VX, VY, AX, AY), strict=True)}
    rows = [r.xreplace(rename) for r in rows]
    eom_rows: dict = {"X": rows[0], "Y": rows[1]}
    for i in range(n):
        eom_rows[("xr", i)], eom_rows[("yr", i)], eom_rows[("th", i)] = rows[2 + 3 * i: 5 + 3 * i]

    sleigh_solution, body_rows = _sleigh_solutions(sp, n, eom_rows, red)
    platform_equations, accel = _platform(sp, n, eom_rows, sleigh_solution, red, M, AX, AY)

    # ---- step 6: absolute velocities of the centres of mass, eqs (14)-(15)
    xdot, ydot = [], []
    for i in range(n):
        v = mech.centres[i].vel(mech.N)
        xdot.append(red.reduce(v.dot(mech.N.x)).xreplace(rename))
        ydot.append(red.reduce(v.dot(mech.N.y)).xreplace(rename))

    d = Derivation(
        n=n, t=t, X=X, Y=Y, VX=VX, VY=VY, AX=AX, AY=AY, M=M, K=K, Omega=Om, u=red.u, w=red.w,
        th=red.th, x=red.xs, y=red.ys, udot=red.udot, wdot=red.wdot, lam=red.lam, par=par,
        tau=[red.reduce(tq) for tq in mech.taus], eom=rows, eom_rows=eom_rows,
        body_rows=body_rows, sleigh_solution=sleigh_solution,
        platform_equations=platform_equations, xdot=xdot, ydot=ydot, accel=accel,
    )
    rhs = [VX, VY, accel[0], accel[1]]
    for i in range(n):
        e = d.explicit(i)
        rhs += [e["udot"], e["wdot"], red.w[i], xdot[i], ydot[i]]
    d.rhs = rhs
    return d


# ------------------------------------------------------------------------------------------
# numbers
def param_vector(system) -> np.ndarray:
    """``[M, K, Omega, (m, I, b, c, c_r, B, phi) per sleigh]`` of a :class:`~sleighsync.System`."""
    p = [system.platform.M, system.platform.K, system.Omega]
    for s in system.sleighs:
        p += [getattr(s, k) for k in SLEIGH_SYMBOLS]
    return np.asarray(p, dtype=float)


@cache
def numeric_rhs(n: int) -> Callable[[float, Sequence[float], Sequence[float]], np.ndarray]:
    """The derived right-hand side as a NumPy function ``f(t, y, p)``.

    ``y`` holds the 4 + 5n dynamical states in the order of the compiled model, ``p`` is
    :func:`param_vector`.
    """
    sp = require_sympy()
    d = derive(n)
    f = sp.lambdify([d.t, d.state, d.params], d.rhs, modules="math", cse=True)

    def rhs(t: float, y: Sequence[float], p: Sequence[float]) -> np.ndarray:
        return np.array(f(float(t), list(map(float, y)), list(map(float, p))), dtype=float)

    return rhs


def random_case(n: int, rng: np.random.Generator):
    """One random parameter set (a validated ``System``), time and state for ``n`` sleighs.

    Masses and inertias are positive; ``b, c, c_r, K`` nonnegative and exactly 0 one time in
    ten each (the limits the formulas must survive); torque amplitude and phase of any sign.
    """
    from ..params import build_system

    def nonneg(scale: float, size: int | None = None):
        v = rng.uniform(0.0, scale, size)
        return np.where(rng.random(size) < 0.1, 0.0, v)

    per = {
        "m": rng.uniform(0.2, 3.0, n), "I": rng.uniform(0.2, 3.0, n), "b": nonneg(2.0, n),
        "c": nonneg(2.0, n), "c_r": nonneg(2.0, n), "B": rng.uniform(-3.0, 3.0, n),
        "phi": rng.uniform(-2 * math.pi, 2 * math.pi, n),
    }
    system = build_system(
        n_sleighs=n, **{k: [float(x) for x in v] for k, v in per.items()},
        M=float(rng.uniform(0.2, 3.0)), K=float(nonneg(3.0)), Omega=float(rng.uniform(0.1, 3.0)),
    )
    y = [*rng.uniform(-2.0, 2.0, 4)]
    for _ in range(n):
        y += [rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0), rng.uniform(-10.0, 10.0),
              *rng.uniform(-5.0, 5.0, 2)]
    return system, float(rng.uniform(0.0, 100.0)), np.asarray(y)


def check(n: int, samples: int = 200, seed: int = 0,
          progress: Callable[[int], None] | None = None) -> float:
    """Largest absolute difference between the derived and the compiled right-hand sides.

    Evaluates both at ``samples`` random states and parameter sets (:func:`random_case`);
    ``progress(k)`` is called after sample ``k``.
    """
    from ..engine.model import vector_field

    f_sym = numeric_rhs(n)
    rng = np.random.default_rng(seed)
    worst = 0.0
    for k in range(samples):
        system, t, y = random_case(n, rng)
        diff = np.abs(f_sym(t, y, param_vector(system)) - vector_field(system)(t, y))
        worst = max(worst, float(np.max(diff)))
        if progress is not None:
            progress(k + 1)
    return worst


# ------------------------------------------------------------------------------------------
# limits and printed forms
def fixed_ground_limit(n: int = 1) -> list[dict]:
    """``udot, wdot`` of every sleigh in the limit ``M -> oo`` (platform immovable).

    Taken on the explicit reduced equations: ``M = 1/eps``, cancel, then ``eps = 0``.
    """
    sp = require_sympy()
    d = derive(n)
    eps = sp.Symbol("epsilon", positive=True)
    out = []
    for i in range(n):
        e = d.explicit(i)
        lim = {}
        for k in ("udot", "wdot"):
            r = sp.cancel(sp.together(e[k].xreplace({d.M: 1 / eps})))
            lim[k] = sp.factor_terms(sp.cancel(r.subs(eps, 0)))
        out.append(lim)
    return out


def tau_symbols(d: Derivation) -> dict:
    """``B_i -> tau_i / sin(Omega t + phi_i)``: rewrites expressions in the torques ``tau_i``."""
    sp = require_sympy()
    out = {}
    for i in range(d.n):
        tau = sp.Symbol(f"tau_{i + 1}", real=True)
        out[d.par[i]["B"]] = tau / sp.sin(d.Omega * d.t + d.par[i]["phi"])
    return out


def _latex_names(d: Derivation) -> dict:
    sp = require_sympy()
    return {d.par[i]["c_r"]: f"c_{{r,{i + 1}}}" for i in range(d.n)} | {
        sp.Symbol(f"tau_{i + 1}", real=True): f"\\tau_{{{i + 1}}}" for i in range(d.n)}


def equations(n: int) -> list[tuple[Any, Any]]:
    """The reduced equations as ``(lhs, rhs)`` pairs, torques written as ``tau_i``.

    Per sleigh: ``lambda_i``, ``u_i'``, ``omega_i'`` in terms of the platform acceleration
    ``(X'', Y'')``; ``theta_i' = omega_i`` and the absolute velocities (14)-(15); then the
    platform ``M X'' , M Y''`` in terms of ``lambda_i``.
    """
    sp = require_sympy()
    d = derive(n)
    tb = tau_symbols(d)
    eqs = []
    for i in range(n):
        s = {k: sp.factor_terms(v.subs(tb)) for k, v in d.sleigh_solution[i].items()}
        eqs += [(d.lam[i], s["lam"]), (d.udot[i], s["udot"]), (d.wdot[i], s["wdot"]),
                (sp.Symbol(f"thetadot_{i + 1}"), d.w[i]),
                (sp.Symbol(f"xdot_{i + 1}"), d.xdot[i]), (sp.Symbol(f"ydot_{i + 1}"), d.ydot[i])]
    eqs += [(d.M * d.AX, d.platform_equations[0]), (d.M * d.AY, d.platform_equations[1])]
    return eqs


def _taus_line(n: int) -> str:
    return ", ".join(f"tau_{i} = B_{i}*sin(Omega*t + phi_{i})" for i in range(1, n + 1))


def to_text(n: int) -> str:
    """Plain-text (sympy ``str``) reduced equations."""
    lines = [f"# reduced equations of motion, {n} sleigh(s); {_taus_line(n)}",
             "# lambda_i, udot_i, omegadot_i are linear in the platform acceleration "
             "(Xddot, Yddot), which the last two equations fix"]
    lines += [f"{lhs} = {rhs}" for lhs, rhs in equations(n)]
    return "\n".join(lines)


def to_latex(n: int) -> str:
    """LaTeX ``align`` block of the reduced equations."""
    sp = require_sympy()
    d = derive(n)
    names = _latex_names(d)
    taus = ", \\quad ".join(f"\\tau_{{{i}}} = B_{{{i}}} \\sin(\\Omega t + \\phi_{{{i}}})"
                            for i in range(1, n + 1))
    body = [f"{sp.latex(lhs, symbol_names=names)} &= {sp.latex(rhs, symbol_names=names)}"
            for lhs, rhs in equations(n)]
    return "\\begin{align}\n" + " \\\\\n".join(body + [f"&{taus}"]) + "\n\\end{align}"


def to_python(n: int) -> str:
    """A self-contained Python function ``rhs(t, state, params)`` of the derived equations.

    ``state`` and ``params`` are ordered as :attr:`Derivation.state` / :func:`param_vector`;
    the return value is the derivative of ``state`` (common subexpressions factored out).
    """
    sp = require_sympy()
    d = derive(n)
    tb = tau_symbols(d)
    targets = [d.AX, d.AY]
    exprs = [d.accel[0].subs(tb), d.accel[1].subs(tb)]
    for i in range(n):
        s = d.sleigh_solution[i]
        targets += [d.lam[i], d.udot[i], d.wdot[i]]
        exprs += [s["lam"].subs(tb), s["udot"].subs(tb), s["wdot"].subs(tb)]
    taus = [sp.Symbol(f"tau_{i + 1}", real=True) for i in range(n)]
    # cse over the two platform accelerations only; the sleigh lines stay readable
    reps, acc = sp.cse(exprs[:2], symbols=sp.numbered_symbols("s"))
    ind = "    "
    out = [f"# reduced equations of motion for {n} sleigh(s), derived with sympy.physics.mechanics",
           "# (Lagrange's method with nonholonomic multipliers; sleighsync derive --python)",
           "from math import cos, sin", "", "",
           "def rhs(t, state, params):",
           f'{ind}"""d(state)/dt; state = (X, Y, Xdot, Ydot, then u, omega, theta, x, y per '
           f'sleigh)."""',
           f"{ind}{', '.join(map(str, d.state))} = state",
           f"{ind}{', '.join(map(str, d.params))} = params"]
    for i in range(n):
        out.append(f"{ind}{taus[i]} = {sp.pycode(d.tau[i], fully_qualified_modules=False)}")
    for sym, e in reps:
        out.append(f"{ind}{sym} = {sp.pycode(e, fully_qualified_modules=False)}")
    out.append(f"{ind}Xddot = {sp.pycode(acc[0], fully_qualified_modules=False)}")
    out.append(f"{ind}Yddot = {sp.pycode(acc[1], fully_qualified_modules=False)}")
    for tgt, e in zip(targets[2:], exprs[2:], strict=True):
        out.append(f"{ind}{tgt} = {sp.pycode(e, fully_qualified_modules=False)}")
    ret = []
    for k in range(len(d.rhs)):
        if k < 4:
            ret.append(str([d.VX, d.VY, d.AX, d.AY][k]))
        else:
            i, j = divmod(k - 4, 5)
            ret.append([str(d.udot[i]), str(d.wdot[i]), str(d.w[i]),
                        sp.pycode(d.xdot[i], fully_qualified_modules=False),
                        sp.pycode(d.ydot[i], fully_qualified_modules=False)][j])
    out.append(f"{ind}return [{', '.join(ret)}]")
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------------------------------
# derived versus printed
BEGIN_MARK = "<!-- BEGIN derived-vs-printed -->"
END_MARK = "<!-- END derived-vs-printed -->"


def comparison() -> list[dict]:
    """Each printed equation (2)-(3), (14)-(15), (18)-(25) beside its derived counterpart.

    The printed right-hand sides are transcribed from the paper; the derived ones come from
    :func:`derive` (two sleighs, as in the paper; sleigh 1 shown with index ``i``) and, for the
    fixed-ground equations, from :func:`fixed_ground_limit`. Returns dicts with ``eq``,
    ``lhs``, ``printed``, ``derived``, ``difference`` (printed minus derived, simplified) and
    ``sum`` (True when the right-hand sides are the summands of a sum over sleighs).
    """
    sp = require_sympy()
    d = derive(2)
    generic = {
        d.u[0]: sp.Symbol("u_i", real=True), d.w[0]: sp.Symbol("omega_i", real=True),
        d.th[0]: sp.Symbol("theta_i", real=True), d.udot[0]: sp.Symbol("udot_i", real=True),
        d.wdot[0]: sp.Symbol("omegadot_i", real=True), d.lam[0]: sp.Symbol("lambda_i", real=True),
        sp.Symbol("tau_1", real=True): sp.Symbol("tau_i", real=True),
    }
    for k in ("m", "I", "b", "c", "c_r"):  # identical sleighs, as in the paper
        generic[d.par[0][k]] = sp.Symbol(k, **d.par[0][k].assumptions0)
    tb = tau_symbols(d)

    def g(expr):
        return sp.sympify(expr).subs(tb).xreplace(generic)

    u, w, th, ud, wd, lam, tau = (generic[k] for k in (
        d.u[0], d.w[0], d.th[0], d.udot[0], d.wdot[0], d.lam[0], sp.Symbol("tau_1", real=True)))
    m, I, b, c, cr = (generic[d.par[0][k]] for k in ("m", "I", "b", "c", "c_r"))  # noqa: E741
    AX, AY, VX, VY, X, Y, K, M = d.AX, d.AY, d.VX, d.VY, d.X, d.Y, d.K, d.M
    s, co = sp.sin(th), sp.cos(th)

    def solve_for(expr, x):
        return sp.solve(expr, x)[0]

    e1, e2 = d.body_rows[0]
    sol = d.sleigh_solution[0]
    fixed = fixed_ground_limit(1)[0]

    # platform: split M X'' = spring + sum over sleighs, and check the summands share one form
    def split(f):
        parts = [sum(t for t in sp.Add.make_args(f) if t.has(d.u[i], d.lam[i], d.th[i]))
                 for i in range(2)]
        swap = {v[0]: v[1] for v in (d.u, d.w, d.th, d.lam)}
        for k in SLEIGH_SYMBOLS:
            swap[d.par[0][k]] = d.par[1][k]
        if sp.expand(parts[0].xreplace(swap) - parts[1]) != 0:  # pragma: no cover - guard
            raise RuntimeError("platform equation: sleigh terms of different form")
        return sp.expand(f - parts[0] - parts[1]), parts[0]

    spring_x, sum_x = split(d.platform_equations[0])
    spring_y, sum_y = split(d.platform_equations[1])
    rows = [
        ("(2), fixed ground", ud, b * w**2 - c / m * u, fixed["udot"], False),
        ("(3), fixed ground", wd, (-m * b * u * w - c * w + tau) / (I + m * b**2),
         fixed["wdot"], False),
        ("(14)", sp.Symbol("xdot_i"), VX + u * co - b * w * s, d.xdot[0], False),
        ("(15)", sp.Symbol("ydot_i"), VY + u * s + b * w * co, d.ydot[0], False),
        ("(18)", lam, m * (-2 * AX * s + 2 * AY * co + u * w + b * wd),
         solve_for(e2, d.lam[0]), False),
        ("(19), solved for $\\dot u_i$", ud,
         solve_for(m * (2 * AX * co + 2 * AY * s + ud - b * w**2) + c * u, ud),
         solve_for(e1, d.udot[0]), False),
        ("(20)", ud, -c / m * u + b * w**2 - 2 * AX * co - 2 * AY * s, sol["udot"], False),
        ("(21)", wd, (-b * lam - cr * w + tau) / I, solve_for(d.eom_rows[("th", 0)], d.wdot[0]),
         False),
        ("(22)", sp.Symbol("thetadot_i"), w, d.rhs[6], False),
        ("(23)", M * AX, (-2 * K * X, 2 * lam * s + c * u * co), (spring_x, sum_x), True),
        ("(24)", M * AY, (-2 * K * Y, -2 * lam * co + c * u * s), (spring_y, sum_y), True),
        ("(25)", lam, m * (-2 * AX * s + 2 * AY * co + u * w - (tau - cr * w) / I)
         / (1 + m * b**2 / I), sol["lam"], False),
    ]
    out = []
    for eq, lhs, printed, derived, is_sum in rows:
        if is_sum:
            printed = (printed[0], printed[1])
            derived = (g(derived[0]), g(derived[1]))
            diff = tuple(sp.factor(sp.cancel(sp.expand(p - q)))
                         for p, q in zip(printed, derived, strict=True))
        else:
            derived = sp.factor_terms(sp.cancel(g(derived)))
            diff = sp.factor(sp.cancel(sp.expand(printed - derived)))
        out.append({"eq": eq, "lhs": lhs, "printed": printed, "derived": derived,
                    "difference": diff, "sum": is_sum})
    return out


def table() -> str:
    """The Markdown table of :func:`comparison` (what ``sleighsync derive --table`` prints)."""
    sp = require_sympy()
    names = {sp.Symbol("c_r", nonnegative=True): "c_r"}

    def tex(e) -> str:
        return sp.latex(e, symbol_names=names)

    def side(r: dict, key: str) -> str:
        v = r[key]
        if r["sum"]:
            spring, summand = v
            rhs = f"{tex(spring)} + " if spring != 0 else ""
            return f"{rhs}\\sum_{{i=1}}^{{N}} \\left({tex(summand)}\\right)"
        return tex(v)

    lines = [
        "Generated by `sleighsync derive --table` from the sympy derivation "
        "(`src/sleighsync/derive.py`); `tests/test_derive.py` fails if this block differs from "
        "a fresh run. Printed: the paper's equation as typeset, solved for the quantity on the "
        "left; derived: Lagrange's method with nonholonomic multipliers in platform-relative "
        "coordinates (fixed-ground rows: its limit $M \\to \\infty$). "
        "$\\tau_i = B \\sin(\\Omega t + \\phi_i)$; $\\lambda_i$ is the transverse force on "
        "sleigh $i$ along $e_2 = (-\\sin\\theta_i, \\cos\\theta_i)$.",
        "",
        "| Eq. | printed | derived | printed − derived |",
        "|---|---|---|---|",
    ]
    for r in comparison():
        lhs = tex(r["lhs"])
        if r["sum"]:
            spring_d, summand_d = r["difference"]
            zero = spring_d == 0 and summand_d == 0
            diff = "0" if zero else side({"sum": True, "d": r["difference"]}, "d")
        else:
            zero = r["difference"] == 0
            diff = "0" if zero else tex(r["difference"])
        verdict = "agree" if zero else "differ"
        lines.append(f"| {r['eq']} | ${lhs} = {side(r, 'printed')}$ | "
                     f"${lhs} = {side(r, 'derived')}$ | ${diff}$ ({verdict}) |")
    return "\n".join(lines) + "\n"


def replace_block(text: str, block: str) -> str:
    """``text`` with the lines between the derived-vs-printed markers replaced by ``block``."""
    start, end = text.find(BEGIN_MARK), text.find(END_MARK)
    if start < 0 or end < start:
        raise ValueError(f"no `{BEGIN_MARK}` ... `{END_MARK}` block in the file")
    head = text[: start + len(BEGIN_MARK)]
    return f"{head}\n{block.rstrip(chr(10))}\n{text[end:]}"


def read_block(text: str) -> str:
    """The text between the derived-vs-printed markers (without the marker lines)."""
    start, end = text.find(BEGIN_MARK), text.find(END_MARK)
    if start < 0 or end < start:
        raise ValueError(f"no `{BEGIN_MARK}` ... `{END_MARK}` block in the file")
    return text[start + len(BEGIN_MARK): end].strip("\n") + "\n"
