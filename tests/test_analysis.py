"""analysis: circular statistics, period averages, cycle metrics and the figure-8 test, against
closed-form signals and against the integrator's own quadratures."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from sleighsync import simulate
from sleighsync.paper import analysis as A


def _ds(u, w, t, x=None, y=None) -> xr.Dataset:
    x = np.zeros_like(u) if x is None else x
    y = np.zeros_like(u) if y is None else y
    return xr.Dataset({"u": (("time", "sleigh"), u), "omega": (("time", "sleigh"), w),
                       "x": (("time", "sleigh"), x), "y": (("time", "sleigh"), y)},
                      coords={"time": t, "sleigh": [1, 2]})


def test_wrap_angle_matches_math_remainder():
    a = np.random.default_rng(0).uniform(-50, 50, 1000)
    ref = np.array([math.remainder(v, 2 * math.pi) for v in a])
    ref[ref == -math.pi] = math.pi
    assert np.allclose(A.wrap_angle(a), ref, atol=1e-12)
    assert A.wrap_angle(-math.pi) == pytest.approx(math.pi)


def test_circular_spread_across_the_cut():
    # angles either side of +-pi are close on the circle, far apart as numbers
    a = np.array([math.pi - 0.01, -math.pi + 0.02, math.pi - 0.005])
    assert A.circular_spread(a) < 0.02
    assert abs(abs(A.circular_mean(a)) - math.pi) < 0.01
    assert A.circular_spread(np.array([0.0, 1.0])) == pytest.approx(0.5)


def test_period_average_of_known_signal():
    T, k = 2.0, 64
    t = np.arange(10 * k + 1) * T / k
    u = 0.3 + np.sin(2 * np.pi * t / T) + 0.5 * np.cos(4 * np.pi * t / T + 1)
    ds = _ds(np.stack([u, 2 * u], 1), np.zeros((t.size, 2)), t)
    assert np.allclose(A.period_average(ds, "u", T, 5), [0.3, 0.6], atol=1e-13)
    with pytest.raises(ValueError, match="n_periods"):
        A.period_average(ds, "u", T, 11)
    with pytest.raises(ValueError, match="divide"):
        A.period_average(ds, "u", 2.01, 2)


@pytest.mark.slow
def test_period_average_agrees_with_integrator_quadrature(paper_system):
    """Trapezoid over whole periods of the sampled trajectory vs the compiled quadratures."""
    s = paper_system
    res = simulate(s, 40 * s.period, average_periods=10, sample_interval=s.period / 64)
    ubar = A.period_average(res.trajectory, "u", s.period, 10)
    thbar = A.period_average(res.trajectory, "theta", s.period, 10)
    assert np.allclose(ubar, res.summary.ubar, atol=1e-7)
    assert np.allclose(thbar, res.summary.thetabar, atol=1e-7)


def test_cycle_distance_and_best_shift():
    T, k = 2 * math.pi, 32
    t = np.arange(6 * k + 1) * T / k
    u1, w1 = np.cos(2 * t), np.sin(t)
    u2, w2 = np.cos(2 * (t + T / 2)), np.sin(t + T / 2)  # the same cycle half a period later
    ds = _ds(np.stack([u1, u2], 1), np.stack([w1, w2], 1), t)
    assert A.cycle_distance(ds, T, T / 2) < 1e-12
    assert A.cycle_distance(ds, T, 0.0) == pytest.approx(2.0, abs=1e-9)  # omega flips sign
    dist, shift = A.best_cycle_shift(ds, T)
    assert dist < 1e-12 and shift == pytest.approx(0.5)
    assert A.phase_label(shift) == "anti-phase"
    with pytest.raises(ValueError, match="whole number of samples"):
        A.cycle_distance(ds, T, 0.1)


def test_periodicity_residual_sees_a_drift():
    T, k = 1.0, 16
    t = np.arange(5 * k + 1) * T / k
    per = np.sin(2 * np.pi * t)
    z = np.zeros((t.size, 2))
    assert A.periodicity_residual(_ds(np.stack([per, per], 1), z, t), T) < 1e-12
    drift = per + 1e-3 * t
    assert A.periodicity_residual(_ds(np.stack([per, drift], 1), z, t), T) == \
        pytest.approx(1e-3, rel=1e-9)


def test_figure_eight_classification():
    s = np.linspace(0, 2 * np.pi, 257)
    eight = A.figure_eight(np.sin(2 * s), np.sin(s))  # 2:1 Lissajous
    assert eight.crossings == 1 and eight.is_figure_eight
    assert eight.loop_areas[0] == pytest.approx(-eight.loop_areas[1], rel=1e-6)
    ellipse = A.figure_eight(np.cos(s), 0.3 * np.sin(s))
    assert ellipse.crossings == 0 and not ellipse.is_figure_eight
    r = 0.5 + np.cos(s)  # limacon: one crossing but both loops turn the same way
    lim = A.figure_eight(r * np.cos(s), r * np.sin(s))
    assert lim.crossings == 1 and not lim.is_figure_eight
    # a trefoil-like rose has several crossings
    rose = A.figure_eight(np.cos(3 * s) * np.cos(s), np.cos(3 * s) * np.sin(s))
    assert rose.crossings > 1 and not rose.is_figure_eight


def test_displacement():
    t = np.arange(11.0)
    x = np.stack([3 * t, 0 * t], 1)
    y = np.stack([4 * t, 0 * t], 1)
    ds = _ds(np.zeros((11, 2)), np.zeros((11, 2)), t, x, y)
    assert A.displacement(ds, 1, 0.0, 10.0) == pytest.approx(50.0)
    assert A.displacement(ds, 2, 0.0, 10.0) == 0.0


def _table(hd_by_dphi: dict[float, list[float]]) -> pd.DataFrame:
    rows = []
    for d, hds in hd_by_dphi.items():
        for k, h in enumerate(hds):
            rows.append({"dphi": d, "draw": k, "heading_difference": h, "ubar_1": 0.1,
                         "ubar_2": 0.1 - 0.01 * d, "platform_amplitude": d, "status": "ok"})
    return pd.DataFrame(rows)


def test_sweep_statistics_and_lock_boundaries():
    g = 2 * np.pi * np.arange(8) / 8
    locked = {0, 1, 7}
    tab = _table({d: ([math.pi, -math.pi, math.pi] if i in locked else [0.0, 1.0, 2.0])
                  for i, d in enumerate(g)})
    st = A.sweep_statistics(tab, 1e-6)
    assert st["locked"].tolist() == [i in locked for i in range(8)]
    assert np.allclose(st["du_median"], 0.01 * g)
    up, lo = A.lock_boundaries(st)
    assert up == pytest.approx(g[1]) and lo == pytest.approx(g[7])
    tab.loc[(tab.dphi == 0) & (tab.draw == 0), "status"] = "non-finite state"
    assert math.isnan(A.lock_boundaries(A.sweep_statistics(tab, 1e-6))[0])


def test_mean_heading_offset_modulo_pi():
    tab = pd.DataFrame({"thetabar_1": [1.0, 1.0 + 2 * math.pi], "thetabar_2": [2.0, 2.0],
                        "theta0_1": [0.5, 0.5], "theta0_2": [2.5, 2.5]})
    # a whole turn of one sleigh shifts the half-sum by pi: the same mean direction
    assert np.allclose(A.mean_heading_offset(tab), [0.0, 0.0], atol=1e-12)
