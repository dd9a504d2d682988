"""The symbolic derivation (sympy.physics.mechanics) against the compiled model and the paper.

The derivation is cached per N by :func:`sleighsync.derive.derive`, so every test below shares
one derivation for each sleigh count.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from sleighsync import symbolic as D
from sleighsync.cli import main
from sleighsync.engine.model import constraint_forces, vector_field
from sleighsync.symbolic import derivation

ROOT = Path(__file__).resolve().parents[1]


def _cos2_zero(expr, d) -> bool:
    """True if ``expr`` (rational in the state) vanishes identically, using cos^2 = 1 - sin^2."""
    num, _ = sp.fraction(sp.together(expr))  # expanding a rational first would be very slow
    num = sp.expand(num)
    for th in d.th:
        num = derivation._cos2(sp, num, th)
    return num == 0


@pytest.mark.parametrize("n", [1, 2, 3])
def test_symbolic_rhs_equals_compiled(n):
    assert D.check(n, samples=200, seed=100 + n) <= 1e-10


def test_check_detects_the_printed_equations():
    # the same comparison against the as-printed equation set must fail by far: the check can
    # tell equations apart
    f = D.numeric_rhs(2)
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(20):
        system, t, y = D.random_case(2, rng)
        printed = vector_field(system.with_model("as-printed"))(t, y)
        worst = max(worst, float(np.max(np.abs(f(t, y, D.param_vector(system)) - printed))))
    assert worst > 1e-2


def test_constraint_forces_equal_compiled():
    d = D.derive(2)
    lam = sp.lambdify([d.t, d.state, d.params], [d.explicit(i)["lam"] for i in range(2)],
                      modules="math", cse=True)
    acc = sp.lambdify([d.t, d.state, d.params], list(d.accel), modules="math", cse=True)
    rng = np.random.default_rng(3)
    for _ in range(50):
        system, t, y = D.random_case(2, rng)
        p = D.param_vector(system)
        lam_c, acc_c = constraint_forces(system, t, y)
        np.testing.assert_allclose(lam(t, list(y), list(p)), lam_c, rtol=0, atol=1e-10)
        np.testing.assert_allclose(acc(t, list(y), list(p)), acc_c, rtol=0, atol=1e-10)


def test_structured_solution_solves_the_lagrange_equations():
    # substituting the explicit solution back into all 2 + 3N Euler-Lagrange equations (with
    # multipliers) must leave zero residuals: the reduction loses nothing
    d = D.derive(2)
    sub = {d.AX: d.accel[0], d.AY: d.accel[1]}
    for i in range(2):
        e = d.explicit(i)
        sub.update({d.udot[i]: e["udot"], d.wdot[i]: e["wdot"], d.lam[i]: e["lam"]})
    res = sp.lambdify([d.t, d.state, d.params], [r.xreplace(sub) for r in d.eom],
                      modules="math", cse=True)
    rng = np.random.default_rng(5)
    for _ in range(30):
        system, t, y = D.random_case(2, rng)
        assert np.max(np.abs(res(t, list(y), list(D.param_vector(system))))) < 1e-10


@pytest.mark.parametrize("n", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_fixed_ground_limit_reproduces_eqs_2_3(n):
    d = D.derive(n)
    for i, lim in enumerate(D.fixed_ground_limit(n)):
        m, I, b, c, cr, B, phi = (d.par[i][k] for k in D.SLEIGH_SYMBOLS)  # noqa: E741
        u, w = d.u[i], d.w[i]
        tau = B * sp.sin(d.Omega * d.t + phi)
        eq2 = b * w**2 - c / m * u
        eq3 = (-m * b * u * w - cr * w + tau) / (I + m * b**2)  # (3) with c_r for rotation
        assert sp.simplify(lim["udot"] - eq2) == 0
        assert sp.simplify(lim["wdot"] - eq3) == 0
        # as printed, (3) damps the rotation with c: that agrees only when c = c_r
        printed3 = (-m * b * u * w - c * w + tau) / (I + m * b**2)
        assert sp.simplify(lim["wdot"] - printed3) != 0
        assert sp.simplify((lim["wdot"] - printed3).subs(cr, c)) == 0


def _rate_is(expr, target, d) -> bool:
    """Whether d/dt ``expr`` (a function of t and the state) equals ``target`` identically
    along the derived equations.

    The rate is formed by the chain rule with the sleighs' ``u', omega'`` from the derivation
    (linear in the platform acceleration), then the derived explicit ``(X'', Y'')`` is put in
    and the numerator reduced with cos^2 = 1 - sin^2: an exact symbolic zero test.
    """
    dots = {d.X: d.VX, d.Y: d.VY, d.VX: d.AX, d.VY: d.AY}
    for i in range(d.n):
        dots.update({d.u[i]: d.udot[i], d.w[i]: d.wdot[i], d.th[i]: d.w[i]})
    rate = sp.diff(expr, d.t) + sum(sp.diff(expr, s) * v for s, v in dots.items()) - target
    sub = {}
    for i in range(d.n):
        sub.update({d.udot[i]: d.sleigh_solution[i]["udot"],
                    d.wdot[i]: d.sleigh_solution[i]["wdot"]})
    rate = sp.expand(rate.xreplace(sub))
    lx, ly = rate.coeff(d.AX), rate.coeff(d.AY)
    rest = sp.expand(rate - lx * d.AX - ly * d.AY)
    assert not rest.has(d.AX, d.AY)  # linear in the platform acceleration
    (nx, dx), (ny, dy) = (sp.fraction(sp.together(a)) for a in d.accel)
    return _cos2_zero(lx * nx / dx + ly * ny / dy + rest, d)


@pytest.mark.parametrize("n", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_momentum_conserved_symbolically_when_K_is_0(n):
    d = D.derive(n)
    px = d.M * d.VX + sum(d.par[i]["m"] * d.xdot[i] for i in range(n))
    py = d.M * d.VY + sum(d.par[i]["m"] * d.ydot[i] for i in range(n))
    free = {d.K: 0}
    for p, r in ((px, d.X), (py, d.Y)):
        assert _rate_is(p, 0, _Sub(d, free))
        # with springs the only external force is -2K R, and it shows up exactly
        assert _rate_is(p, -2 * d.K * r, d)
        if n == 1:  # the zero test can fail (kept to one sleigh for the time budget)
            assert not _rate_is(p, 0, d)


def test_power_balance_symbolically():
    # dE/dt = sum tau_i omega_i - c_i u_i^2 - c_r,i omega_i^2 (the rotor does work, damping
    # removes it; the constraint forces do none)
    n = 1  # one sleigh keeps the test budget; N = 2, 3 are covered by the numeric check
    d = D.derive(n)
    energy = d.M * (d.VX**2 + d.VY**2) / 2 + d.K * (d.X**2 + d.Y**2)
    supplied = 0
    for i in range(n):
        p = d.par[i]
        energy += p["m"] * (d.xdot[i]**2 + d.ydot[i]**2) / 2 + p["I"] * d.w[i]**2 / 2
        supplied += d.tau[i] * d.w[i] - p["c"] * d.u[i]**2 - p["c_r"] * d.w[i]**2
    assert _rate_is(energy, supplied, d)
    assert not _rate_is(energy, 0, d)


class _Sub:
    """A view of a derivation with some parameters fixed (e.g. ``K = 0``)."""

    def __init__(self, d, values: dict):
        self._d, self._v = d, values
        self.sleigh_solution = [{k: e.subs(values) for k, e in s.items()}
                                for s in d.sleigh_solution]
        self.accel = tuple(a.subs(values) for a in d.accel)

    def __getattr__(self, name):
        return getattr(self._d, name)


def test_printed_python_matches_compiled():
    ns: dict = {}
    exec(compile(D.to_python(3), "<derive --python>", "exec"), ns)
    rng = np.random.default_rng(11)
    for _ in range(30):
        system, t, y = D.random_case(3, rng)
        got = np.asarray(ns["rhs"](t, list(y), list(D.param_vector(system))))
        np.testing.assert_allclose(got, vector_field(system)(t, y), rtol=0, atol=1e-10)


def test_docs_table_is_the_generated_one():
    text = (ROOT / "docs" / "model.md").read_text(encoding="utf-8")
    assert D.read_block(text) == D.table(), \
        "docs/model.md is stale: run `sleighsync derive --table --update docs/model.md`"


def test_table_states_the_known_differences():
    rows = {r["eq"]: r for r in D.comparison()}
    agree = {eq for eq, r in rows.items()
             if (all(x == 0 for x in r["difference"]) if r["sum"] else r["difference"] == 0)}
    # what the paper gets right, and the factor-2 / torque-sign / c-versus-c_r slips
    assert agree == {"(2), fixed ground", "(14)", "(15)", "(21)", "(22)"}
    r25 = rows["(25)"]
    m, I, b, cr = (sp.Symbol(k, **D.derive(2).par[0][k].assumptions0)  # noqa: E741
                   for k in ("m", "I", "b", "c_r"))
    tau, w = sp.Symbol("tau_i", real=True), sp.Symbol("omega_i", real=True)
    d = D.derive(2)
    diff = r25["difference"]
    # with the platform at rest the (25) difference is the torque term alone:
    # -(1 + b)(tau - c_r w) m / (I + m b^2)
    at_rest = diff.subs({d.AX: 0, d.AY: 0})
    assert sp.simplify(at_rest + (1 + b) * (tau - cr * w) * m / (I + m * b**2)) == 0


def test_cli_check_and_outputs(capsys):
    assert main(["derive", "--n-sleighs", "3", "--check", "--samples", "25", "--quiet"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert float(out[-1].split(":")[-1]) <= 1e-10
    assert main(["derive", "--n-sleighs", "2", "--latex", "--quiet"]) == 0
    latex = capsys.readouterr().out
    assert latex.count("\\lambda_{1} &=") == 1 and latex.count("\\lambda_{2} &=") == 1
    assert main(["derive", "--table", "--quiet"]) == 0
    assert capsys.readouterr().out == D.table()


def test_cli_bad_input_is_one_line(capsys, tmp_path):
    assert main(["derive", "--update", str(tmp_path / "x.md")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--update" in err[0]
    plain = tmp_path / "plain.md"
    plain.write_text("# no markers\n")
    assert main(["derive", "--table", "--update", str(plain), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "BEGIN derived-vs-printed" in err[0]
    assert plain.read_text() == "# no markers\n"


def test_cli_without_sympy_says_install(capsys, monkeypatch):
    for name in [k for k in sys.modules if k == "sympy" or k.startswith("sympy.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "sympy", None)  # makes `import sympy` fail
    assert main(["derive", "--check"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sleighsync[derive]" in err[0]


def test_import_does_not_need_sympy():
    code = ("import sys; sys.modules['sympy'] = None; import sleighsync, sleighsync.symbolic, "
            "sleighsync.cli; sleighsync.cli.build_parser(); print('ok')")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"
