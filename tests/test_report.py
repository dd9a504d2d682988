"""The report's verdicts come from the data: change the data and the verdict changes."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from sleighsync import report as R
from sleighsync.reproduce import Config, ModelData, compute

SMALL = Config(n_dphi=8, n_draws=3, t_end=400.0, betas=(1.6,), n_beta_draws=2,
               traj_t_end=400.0, samples_per_period=32, average_periods=10, name="small")


@pytest.fixture(scope="module")
def data() -> ModelData:
    return compute("consistent", SMALL)


def _copy(d: ModelData) -> ModelData:
    return ModelData(d.model, d.sweep.copy(), d.beta.copy(), d.traj.copy(deep=True),
                     copy.deepcopy(d.meta))


def _at(d: ModelData, dphi: float):
    return np.isclose(d.sweep["dphi"], dphi, atol=1e-12, rtol=0)


def test_verdict_rule():
    assert R.verdict_of({"a": True, "b": True}) == R.HOLDS
    assert R.verdict_of({"a": True, "b": False}) == R.PARTLY
    assert R.verdict_of({"a": False, "b": False}) == R.FAILS
    assert R.verdict_of({}) == R.FAILS


def test_unequal_speeds_at_pi_flip_the_claim(data):
    before = R.claim_dphi_pi(data)
    assert before.checks["equal speeds"] and before.verdict == R.HOLDS
    bad = _copy(data)
    m = _at(bad, math.pi)
    bad.sweep.loc[m, "ubar_2"] = bad.sweep.loc[m, "ubar_1"] + 1e-3
    after = R.claim_dphi_pi(bad)
    assert not after.checks["equal speeds"]
    assert after.verdict == R.PARTLY
    # the Fig. 5b claim reads the same rows: zero at pi must fail too
    assert not R.claim_fig5b(bad).checks["zero at pi"]


def test_heading_difference_at_zero_flips(data):
    assert R.claim_dphi0(data).checks["headings pi apart"]
    bad = _copy(data)
    bad.sweep.loc[_at(bad, 0.0), "heading_difference"] = 0.0
    assert not R.claim_dphi0(bad).checks["headings pi apart"]
    assert R.claim_dphi0(bad).verdict != R.HOLDS


def test_mean_heading_claim_flips(data):
    assert R.claim_fig6(data).verdict == R.HOLDS
    bad = _copy(data)
    m = _at(bad, math.pi)
    bad.sweep.loc[m & (bad.sweep["draw"] == 1), "thetabar_1"] += 0.2
    assert R.claim_fig6(bad).verdict == R.FAILS


def test_amplitude_claim_flips(data):
    assert R.claim_fig7(data).checks["negligible at 0"]
    bad = _copy(data)
    bad.sweep.loc[_at(bad, 0.0), "platform_amplitude"] = 10.0
    ms = R.claim_fig7(bad)
    assert not ms.checks["negligible at 0"]
    assert not ms.checks["larger at pi/2 and 3pi/2 than at 0"]


def test_figure8_claim_flips_on_an_ellipse(data):
    assert R.claim_figure8(data).verdict == R.HOLDS
    bad = _copy(data)
    t = bad.traj["time"].values
    w = 2 * math.pi / bad.period
    bad.traj["u"].loc[{"dphi": 0.0, "sleigh": 1}] = 0.1 * np.cos(w * t)
    bad.traj["omega"].loc[{"dphi": 0.0, "sleigh": 1}] = 0.4 * np.sin(w * t)
    ms = R.claim_figure8(bad)
    assert not ms.checks["figure-8 at dphi = 0"] and ms.verdict == R.PARTLY


def test_beta_claim_compares_with_beta_one(data):
    bad = _copy(data)
    bad.beta.loc[np.isclose(bad.beta["dphi"], math.pi), "ubar_1"] += 1e-3
    ms = R.claim_beta(bad)
    assert not ms.checks["beta = 1.6 as at beta = 1"]
    assert "equal speeds at pi" in ms.values["beta = 1.6"]


def test_lock_band_claim_reads_the_sweep(data):
    key = "locked on [0, pi/2 - 0.045] and [3pi/2 + 0.045, 2pi)"
    good = _copy(data)
    d = good.sweep["dphi"]
    band = (d <= math.pi / 2 - 0.045) | (d >= 3 * math.pi / 2 + 0.045)
    good.sweep.loc[band, "heading_difference"] = math.pi  # locked, whatever the draw
    assert R.claim_fig5a(good).checks[key]
    bad = _copy(good)
    m = _at(bad, math.pi / 4) & (bad.sweep["draw"] == 0)
    bad.sweep.loc[m, "heading_difference"] = 2.5  # one draw disagrees at 45 degrees
    assert not R.claim_fig5a(bad).checks[key]
    assert R.claim_fig5a(bad).values != R.claim_fig5a(good).values


def test_summary_follows_the_verdicts(data):
    good = data
    bad = _copy(data)
    bad.model = "as-printed"
    for q in (0.0, math.pi):
        m = _at(bad, q)
        bad.sweep.loc[m, "ubar_2"] = bad.sweep.loc[m, "ubar_1"] + 1e-2
        bad.sweep.loc[m, "heading_difference"] = 1.0
    rep = R.build({"consistent": good, "as-printed": bad})
    s = rep.scores()
    assert s["consistent"] > s["as-printed"]
    assert rep.best_match() == "consistent"
    md = R.to_markdown(rep)
    for c in R.CLAIMS:
        row = [ln for ln in md.splitlines() if ln.startswith(f"| {R._md_cell(c.claim)} |")][0]
        assert row.endswith(f"| {rep.verdict(c.key, 'consistent')} | "
                            f"{rep.verdict(c.key, 'as-printed')} |")
    assert "matched best by the **consistent** equations" in md
    html = R.to_html(rep)
    assert html.count("<h3>") == len(R.CLAIMS)
