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

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from typing import Any

from ..engine.layout import SLEIGH_P_NAMES

SYMPY_MISSING = "sympy is not installed; install it with: pip install sleighsync[derive]"
"""The message when sympy (the ``derive`` extra) is not installed."""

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
