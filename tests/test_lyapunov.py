"""Largest Lyapunov exponents checked against known answers and a second, independent method."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sleighsync import System
from sleighsync.cli import main
from sleighsync.stability.floquet import find_orbit
from sleighsync.stability.lyapunov import largest_lyapunov, lyapunov_field


def _two_trajectory(fun, y0, *, t_transient, t_end, interval, d0=1e-8, rtol=1e-10,
                    atol=1e-12):
    """Benettin with two nearby trajectories and no Jacobian (the independent check): the
    separation is measured and rescaled to ``d0`` every ``interval``."""
    from scipy.integrate import solve_ivp

    sol = solve_ivp(fun, (0.0, t_transient), y0, method="DOP853", rtol=rtol, atol=atol)
    a = sol.y[:, -1]
    b = a + d0 * np.ones(len(a)) / math.sqrt(len(a))
    t, s, k = t_transient, 0.0, 0
    while t < t_end - 1e-9:
        a = solve_ivp(fun, (t, t + interval), a, method="DOP853", rtol=rtol, atol=atol).y[:, -1]
        b = solve_ivp(fun, (t, t + interval), b, method="DOP853", rtol=rtol, atol=atol).y[:, -1]
        t += interval
        d = float(np.linalg.norm(b - a))
        s += math.log(d / d0)
        k += 1
        b = a + (b - a) * (d0 / d)
    return s / (k * interval)


def _duffing(t, y):  # Ueda's oscillator x'' + 0.05 x' + x^3 = 7.5 cos t: a chaotic attractor
    return np.array([y[1], -0.05 * y[1] - y[0] ** 3 + 7.5 * math.cos(t)])


def _duffing_jac(t, y):
    return np.array([[0.0, 1.0], [-3.0 * y[0] ** 2, -0.05]])


def test_duffing_is_chaotic():
    res = lyapunov_field(_duffing, _duffing_jac, [2.5, 0.0], t_transient=20 * math.pi,
                         t_end=220 * math.pi, interval=2 * math.pi)
    assert res.classification == "chaotic" and 0.06 < res.value < 0.16, res


@pytest.mark.slow  # ~10 s: two long integrations
def test_duffing_is_chaotic_and_agrees_with_two_trajectories():
    kw = dict(t_transient=100 * math.pi, t_end=1000 * math.pi / 2 + 100 * math.pi,
              interval=2 * math.pi)
    res = lyapunov_field(_duffing, _duffing_jac, [2.5, 0.0], **kw)
    ref = _two_trajectory(_duffing, np.array([2.5, 0.0]), **kw)
    assert res.classification == "chaotic"
    # Ueda's attractor: the largest exponent is about 0.1 per unit time (literature 0.10-0.11)
    assert 0.08 < res.value < 0.14, res
    assert res.error < 0.02
    # the same trajectory followed with a finite separation instead of the tangent field
    assert abs(res.value - ref) < max(3 * res.error, 0.01), (res.value, ref)


def _vdp(mu, amp, w):
    def fun(t, y):
        return np.array([y[1], mu * (1 - y[0] ** 2) * y[1] - y[0] + amp * math.cos(w * t)])

    def jac(t, y):
        return np.array([[0.0, 1.0], [-2 * mu * y[0] * y[1] - 1.0, mu * (1 - y[0] ** 2)]])

    return fun, jac


def test_quasi_periodic_forced_van_der_pol_has_exponent_zero():
    # weakly forced at a frequency far from every low-order tongue: the limit cycle's phase
    # runs freely against the forcing, a 2-torus, largest exponent exactly 0
    w = (1 + math.sqrt(5)) / 2
    fun, jac = _vdp(0.5, 0.1, w)
    res = lyapunov_field(fun, jac, [2.0, 0.0], t_end=1000, t_transient=100,
                         interval=2 * math.pi / w)
    assert res.classification == "neutral"
    assert abs(res.value) < 3e-3 and res.error < 3e-3, res
    # the same oscillator forced strongly at its own frequency locks: a negative exponent
    fun, jac = _vdp(0.5, 0.5, 1.0)
    locked = lyapunov_field(fun, jac, [2.0, 0.0], t_end=600, t_transient=100,
                            interval=2 * math.pi)
    assert locked.classification == "stable" and locked.value < -0.05


def test_damped_linear_oscillator_gives_minus_the_damping_rate():
    # x'' + 2 z x' + x = cos t: both exponents are -z (complex pair), exactly
    z = 0.1

    def fun(t, y):
        return np.array([y[1], -2 * z * y[1] - y[0] + math.cos(t)])

    def jac(t, y):
        return np.array([[0.0, 1.0], [-1.0, -2 * z]])

    res = lyapunov_field(fun, jac, [0.0, 0.0], t_end=300, interval=1.0)
    assert res.value == pytest.approx(-z, abs=3e-3) and res.classification == "stable"


def test_neutral_direction_of_an_autonomous_flow_is_projected_out():
    # the limit cycle r' = r (1 - r^2), th' = 1 in Cartesian form: the
    # largest exponent is 0 (along the flow), the next -2 (the radial contraction)
    def fun(t, y):
        r2 = y[0] ** 2 + y[1] ** 2
        return np.array([y[0] * (1 - r2) - y[1], y[1] * (1 - r2) + y[0]])

    def jac(t, y):
        x, v = y
        r2 = x * x + v * v
        return np.array([[1 - r2 - 2 * x * x, -2 * x * v - 1],
                         [-2 * x * v + 1, 1 - r2 - 2 * v * v]])

    res = lyapunov_field(fun, jac, [0.3, 0.0], t_end=200, t_transient=20, interval=0.5,
                         neutral=lambda t, y: fun(t, y).reshape(2, 1))
    assert abs(res.value) < 1e-2
    assert res.reduced == pytest.approx(-2.0, abs=0.02)
    assert res.classification == "stable"


@pytest.mark.parametrize("dphi", [0.0, math.pi])
def test_sleigh_periodic_orbit_exponent_is_zero_and_reduced_one_is_floquet(dphi):
    system = System.paper(dphi=dphi)
    orbit = find_orbit(system)
    assert orbit.converged and orbit.stable
    res = largest_lyapunov(system, t_end=1000.0, start=orbit.state)
    # the rotation is an exact neutral direction: the largest exponent is 0 to the run's accuracy
    assert abs(res.value) <= max(3 * res.error, 1e-3) and res.error < 5e-3, res
    # modulo the rotation: log of the largest non-symmetry Floquet multiplier per second
    assert res.reduced == pytest.approx(math.log(orbit.max_modulus) / orbit.period, abs=2e-3)
    assert res.classification == "periodic"
    assert abs(res.drift_per_period - float(orbit.alpha[0])) < 1e-9


def test_lyapunov_refuses_bad_input():
    with pytest.raises(ValueError, match="`periods` must be an integer >= 1"):
        largest_lyapunov(System.paper(), periods=0)
    with pytest.raises(ValueError, match="renormalisation intervals"):
        largest_lyapunov(System.paper(), t_end=20.0)
    with pytest.raises(ValueError, match="`y0` must be a 1-dimensional"):
        lyapunov_field(_duffing, _duffing_jac, [[1.0, 2.0]], t_end=100.0)
    with pytest.raises(ValueError, match="`interval` must be > 0"):
        lyapunov_field(_duffing, _duffing_jac, [1.0, 0.0], t_end=100.0, interval=0.0)


def test_lyapunov_cli(capsys):
    assert main(["lyapunov", "--dphi", "pi", "--t-end", "600", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["classification"] == "periodic" and d["reduced"] < -0.05
    assert main(["lyapunov", "--t-end", "10"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--t-end - --t-transient" in err


def test_rows_whose_certificate_fails_are_classified_from_where_they_stopped():
    from sleighsync import build_system, run_ensemble
    from sleighsync.stability.lyapunov import lyapunov_of_rows

    systems = [build_system(dphi=math.pi), build_system(dphi=0.885),
               build_system(dphi=0.0, dOmega=[0.0, 0.3])]
    res = run_ensemble(systems, 1000.0, threads=1, errors="ignore")
    assert [res.row(k)["converged"] for k in range(3)] == [True, False, False]
    tab = lyapunov_of_rows(res, t_end=600.0)
    assert list(tab["row"]) == [1, 2]  # only the rows without a certificate
    assert tab.set_index("row").loc[2, "classification"] == "forced quasi-periodic"
    # a settled row continued from its end: modulo the rotation, the Floquet rate again
    orbit = find_orbit(systems[0])
    again = lyapunov_of_rows(res, rows=[0], t_end=600.0).iloc[0]
    assert again["reduced"] == pytest.approx(math.log(orbit.max_modulus) / orbit.period,
                                             abs=3e-3)
    assert again["classification"] == "periodic"
