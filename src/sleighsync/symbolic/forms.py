"""Printed forms of the derivation (text, LaTeX, Python), its fixed-ground limit, and the table
that sets each of the paper's printed equations beside its derived counterpart
(``docs/model.md``).
"""

from __future__ import annotations

from typing import Any

from .derivation import SLEIGH_SYMBOLS, Derivation, derive, require_sympy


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

    ``state`` and ``params`` are ordered as :attr:`Derivation.state` /
    :func:`~sleighsync.symbolic.numeric.param_vector`;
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
        "(`src/sleighsync/symbolic/`); `tests/test_derive.py` fails if this block differs from "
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
