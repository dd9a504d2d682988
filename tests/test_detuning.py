"""Per-sleigh forcing frequencies (``dOmega``): the field, the engine's lanes, the refusals of
the period-based tools, the rows of detuned runs and sweeps over the detuning."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from sleighsync import build_system, run_ensemble, simulate
from sleighsync.cli import main
from sleighsync.engine.model import n_total, n_work_lanes, pack_params, rhs, rhs_lanes, work_rows
from sleighsync.engine.variational import field, n_reduced, rhs_var
from sleighsync.errors import NotSteadyWarning
from sleighsync.stability.basins import basins
from sleighsync.stability.continuation import continue_dphi
from sleighsync.stability.floquet import find_orbit
from sleighsync.stability.lyapunov import largest_lyapunov
from sleighsync.sweep import SpecError, SweepSpec
from sleighsync.sweep.tasks import Tasks


def test_torques_follow_each_sleighs_own_frequency():
    s = build_system(n_sleighs=3, dphi=0.7, B=[1.0, 0.8, 1.3], dOmega=[0.0, 0.05, -0.2])
    assert s.detuned and s.Omegas == (1.0, 1.05, 0.8)
    y = np.linspace(0.1, 1.3, n_total(3))
    work = np.zeros(n_work_lanes(3))
    for t in (0.0, 3.7, 123.4):
        rhs(t, y, pack_params(s), 3, np.zeros_like(y), work)
        ref = [sl.B * math.sin(om * t + sl.phi) for sl, om in zip(s.sleighs, s.Omegas,
                                                                   strict=True)]
        wt = work_rows(3)[3]
        np.testing.assert_allclose(work[wt:wt + 3], ref, rtol=0, atol=1e-14)
    # the variational field's own torque formula agrees with the engine's field
    nr = n_reduced(3)
    r = np.linspace(-0.4, 0.9, nr)
    dy = np.zeros(nr)
    rhs_var(3.7, r.copy(), pack_params(s), 3, dy, np.zeros(8 * 3))
    np.testing.assert_allclose(dy, field(pack_params(s), 3)(3.7, r), rtol=1e-13, atol=1e-14)


def test_an_undetuned_lane_keeps_its_bits_next_to_a_detuned_one():
    # a batch with a detuned lane takes the per-sleigh sincos path for every lane; a lane whose
    # frequencies all equal Omega must get exactly what the shared sincos(Omega t) gives it
    plain = [build_system(dphi=d, theta0=[0.3 * k, 2.0 + k]) for k, d in enumerate((0, 1, 2, 3))]
    mixed = list(plain)
    mixed[2] = build_system(dphi=2, theta0=[0.6, 4.0], dOmega=[0.0, 0.1])
    ny = n_total(2)
    t = np.array([0.3, 7.1, 19.0, 250.2])
    y = np.linspace(-1.0, 1.0, ny * 4).reshape(ny, 4)
    out = []
    for batch in (plain, mixed):
        p = np.stack([pack_params(s) for s in batch], axis=1)
        K = np.zeros((2, ny, 4))
        rhs_lanes(t, y, p, 2, K, 0, np.zeros((n_work_lanes(2), 4)))
        out.append(K[0])
    for lane in (0, 1, 3):
        assert np.array_equal(out[0][:, lane], out[1][:, lane])
    assert not np.array_equal(out[0][:, 2], out[1][:, 2])


def test_zero_detuning_is_the_default_system_and_common_detuning_a_new_omega():
    a = build_system(dphi=1.0)
    assert np.array_equal(pack_params(a), pack_params(build_system(dphi=1.0, dOmega=0.0)))
    # both sleighs detuned by the same amount force at Omega + d: the same field as Omega' = 1.3
    b = build_system(dphi=1.0, dOmega=[0.3, 0.3])
    c = build_system(dphi=1.0, Omega=1.3)
    y = np.linspace(0.1, 1.0, n_total(2))
    for t in (0.5, 17.0):
        db, dc = np.zeros_like(y), np.zeros_like(y)
        rhs(t, y, pack_params(b), 2, db, np.zeros(n_work_lanes(2)))
        rhs(t, y, pack_params(c), 2, dc, np.zeros(n_work_lanes(2)))
        assert np.array_equal(db, dc)
    rb, rc = run_ensemble([b, c], 100.0, average_periods=5, threads=1, errors="ignore").final
    np.testing.assert_allclose(rb, rc, rtol=0, atol=1e-6)


def test_detuned_rows_have_no_certificate_and_no_unsettled_warning():
    s = build_system(dphi=0.0, dOmega=[0.0, 0.05])
    with warnings.catch_warnings():
        warnings.simplefilter("error", NotSteadyWarning)
        row = run_ensemble([s], 100.0, threads=1).row(0)
    assert row["status"] == "ok" and row["steady_state"] == "aperiodic forcing"
    assert not row["converged"] and math.isnan(row["steady_residual"])
    assert math.isnan(row["drift_per_period"])


@pytest.mark.parametrize("call", [
    lambda s: find_orbit(s),
    lambda s: continue_dphi(s),
    lambda s: basins(s, n_theta=2),
    lambda s: run_ensemble([s], steady=True),
    lambda s: simulate(s, 100.0, sample="stroboscopic"),
])
def test_period_based_tools_refuse_detuned_forcing(call):
    s = build_system(dphi=0.0, dOmega=[0.0, 0.05])
    with pytest.raises(ValueError, match="needs periodic forcing, but the sleighs are detuned") \
            as exc:
        call(s)
    assert "\n" not in str(exc.value)


def test_equal_detuning_of_every_sleigh_points_to_omega():
    with pytest.raises(ValueError, match=r"give Omega = 1.3 and dOmega = 0 instead"):
        find_orbit(build_system(dOmega=[0.3, 0.3]))


def test_detuning_bounds():
    with pytest.raises(ValueError, match="`Omega` takes one number .* detuning dOmega_i"):
        build_system(Omega=[1.0, 1.1])
    with pytest.raises(ValueError, match=r"`dOmega\[2\]` must make Omega \+ dOmega > 0"):
        build_system(dOmega=[0.0, -1.0])
    with pytest.raises(ValueError, match="`dOmega`"):
        build_system(dOmega="x")


@pytest.mark.parametrize("argv", [
    ["orbit", "--param", "dOmega=0,0.05"],
    ["continue", "--param", "dOmega=0,0.05"],
    ["simulate", "--steady", "--param", "dOmega=0,0.05"],
    ["simulate", "--stroboscopic", "--t-end", "50", "--param", "dOmega=0,0.05"],
])
def test_cli_refuses_detuned_forcing_in_one_line(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "needs periodic forcing" in err and "0.05" in err


def test_sweep_takes_a_detuning_axis_and_refuses_it_with_steady():
    text = """
[system]
t_end = 100.0
average_periods = 5
[axes.dOmega]
values = [[0.0, 0.0], [0.0, 0.02]]
"""
    tasks = Tasks(SweepSpec.from_toml(text))
    tasks.validate()
    assert [s.Omegas for s in (tasks.system(0), tasks.system(1))] == [(1.0, 1.0), (1.0, 1.02)]
    with pytest.raises(SpecError, match="`system.steady` = true needs periodic forcing"):
        Tasks(SweepSpec.from_toml(text.replace("t_end = 100.0", "steady = true"))).validate()


def test_lyapunov_of_detuned_uncoupled_sleighs_is_that_of_the_slower_decay():
    # on fixed ground the sleighs are independent: modulo their rotations the pair's largest
    # exponent is the larger of the two single sleighs' log|mu|/T, each at its own frequency
    d = 0.3
    pair = largest_lyapunov(build_system(model="fixed", n_sleighs=2, dOmega=[0.0, d]),
                            t_end=1500.0)
    rates = []
    for om in (1.0, 1.0 + d):
        o = find_orbit(build_system(model="fixed", n_sleighs=1, Omega=om))
        rates.append(math.log(o.max_modulus) / o.period)
    assert pair.reduced == pytest.approx(max(rates), abs=3e-3)
    assert pair.classification == "forced quasi-periodic"
    assert abs(pair.value) <= max(3 * pair.error, 1e-3)  # the rotations stay neutral


def test_an_axis_of_one_sleighs_value():
    text = """
[system]
t_end = 100.0
average_periods = 5
[system.params]
B = [1.0, 0.8]
[axes.dOmega_2]
start = 0.0
stop = 0.04
num = 3
[axes.theta0_1]
values = [1.0, 2.0]
"""
    spec = SweepSpec.from_toml(text)
    tasks = Tasks(spec)
    tasks.validate()
    s = tasks.system(5)  # dOmega_2 index 2, theta0_1 index 1 (the last axis varies fastest)
    assert s.Omegas == (1.0, 1.04) and s.sleigh_values("theta0") == (2.0, 2.5)
    assert s.sleigh_values("B") == (1.0, 0.8)  # the base system's other values stay
    assert tasks._assignment(5)[3] == {"dOmega_2": 0.04, "theta0_1": 2.0}
    assert SweepSpec.from_toml(spec.to_toml()) == spec
    for bad, msg in [
        ("[axes.dOmega]\nvalues = [0.0]\n", "sets every sleigh's dOmega already"),
        ("[axes.dOmega_3]\nvalues = [0.0]\n", "addresses sleigh 3, but the sweep has at most 2"),
        ("[axes.Omega_2]\nvalues = [1.0]\n", "axes.dOmega_2"),
        ("[axes.foo_2]\nvalues = [1.0]\n", "unknown parameter"),
    ]:
        with pytest.raises(SpecError, match=msg):
            SweepSpec.from_toml(text + bad)
    with pytest.raises(SpecError, match=r"Omega \+ dOmega > 0"):
        Tasks(SweepSpec.from_toml(text.replace("stop = 0.04", "stop = -2.0"))).validate()
