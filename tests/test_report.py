"""The report's verdicts come from the data: change the data and the verdict changes."""

from __future__ import annotations

import copy
import math

import numpy as np
import pandas as pd
import pytest

from sleighsync.paper import bands as B
from sleighsync.paper import claims as C
from sleighsync.paper import report as R
from sleighsync.paper.reproduce import Config, ModelData, compute

SMALL = Config(n_dphi=8, n_draws=3, t_end=400.0, betas=(1.6,), n_beta_draws=2,
               traj_t_end=400.0, samples_per_period=32, average_periods=10,
               floquet_step=2 * math.pi / 16, name="small", atlas_beta=None,
               atlas_mass=None)


@pytest.fixture(scope="module")
def data() -> ModelData:
    return compute("consistent", SMALL)


def _copy(d: ModelData) -> ModelData:
    return ModelData(d.model, d.sweep.copy(), d.beta.copy(), d.traj.copy(deep=True),
                     copy.deepcopy(d.meta), d.branches, d.boundaries)


def _at(d: ModelData, dphi: float):
    return np.isclose(d.sweep["dphi"], dphi, atol=1e-12, rtol=0)


def test_verdict_rule():
    assert C.verdict_of({"a": True, "b": True}) == C.HOLDS
    assert C.verdict_of({"a": True, "b": False}) == C.PARTLY
    assert C.verdict_of({"a": False, "b": False}) == C.FAILS
    assert C.verdict_of({}) == C.FAILS


def test_unequal_speeds_at_pi_flip_the_claim(data):
    before = C.claim_dphi_pi(data)
    assert before.checks["equal speeds"] and before.verdict == C.HOLDS
    bad = _copy(data)
    m = _at(bad, math.pi)
    bad.sweep.loc[m, "ubar_2"] = bad.sweep.loc[m, "ubar_1"] + 1e-3
    after = C.claim_dphi_pi(bad)
    assert not after.checks["equal speeds"]
    assert after.verdict == C.PARTLY
    # the Fig. 5b claim reads the same rows: zero at pi must fail too
    assert not C.claim_fig5b(bad).checks["as printed: zero at pi"]


def test_heading_difference_at_zero_flips(data):
    assert C.claim_dphi0(data).checks["headings pi apart"]
    bad = _copy(data)
    bad.sweep.loc[_at(bad, 0.0), "heading_difference"] = 0.0
    assert not C.claim_dphi0(bad).checks["headings pi apart"]
    assert C.claim_dphi0(bad).verdict != C.HOLDS


def test_mean_heading_claim_flips(data):
    assert C.claim_fig6(data).verdict == C.HOLDS
    bad = _copy(data)
    m = _at(bad, math.pi)
    bad.sweep.loc[m & (bad.sweep["draw"] == 1), "thetabar_1"] += 0.2
    assert C.claim_fig6(bad).verdict == C.FAILS


def test_amplitude_claim_flips(data):
    assert C.claim_fig7(data).checks["negligible at 0"]
    bad = _copy(data)
    bad.sweep.loc[_at(bad, 0.0), "platform_amplitude"] = 10.0
    ms = C.claim_fig7(bad)
    assert not ms.checks["negligible at 0"]
    assert not ms.checks["larger at pi/2 and 3pi/2 than at 0"]


def test_figure8_claim_flips_on_an_ellipse(data):
    assert C.claim_figure8(data).verdict == C.HOLDS
    bad = _copy(data)
    t = bad.traj["time"].values
    w = 2 * math.pi / bad.period
    bad.traj["u"].loc[{"dphi": 0.0, "sleigh": 1}] = 0.1 * np.cos(w * t)
    bad.traj["omega"].loc[{"dphi": 0.0, "sleigh": 1}] = 0.4 * np.sin(w * t)
    ms = C.claim_figure8(bad)
    assert not ms.checks["figure-8 at dphi = 0"] and ms.verdict == C.PARTLY


def test_beta_claim_compares_with_beta_one(data):
    bad = _copy(data)
    bad.beta.loc[np.isclose(bad.beta["dphi"], math.pi), "ubar_1"] += 1e-3
    ms = C.claim_beta(bad)
    assert not ms.checks["beta = 1.6 as at beta = 1"]
    assert "equal speeds at pi" in ms.values["beta = 1.6"]


def test_lock_band_claim_reads_the_sweep(data):
    key = "sweep: locked on [0, pi/2 - 0.045] and [3pi/2 + 0.045, 2pi)"
    good = _copy(data)
    d = good.sweep["dphi"]
    band = (d <= math.pi / 2 - 0.045) | (d >= 3 * math.pi / 2 + 0.045)
    good.sweep.loc[band, "heading_difference"] = math.pi  # locked, whatever the draw
    assert C.claim_fig5a(good).checks[key]
    bad = _copy(good)
    m = _at(bad, math.pi / 4) & (bad.sweep["draw"] == 0)
    bad.sweep.loc[m, "heading_difference"] = 2.5  # one draw disagrees at 45 degrees
    assert not C.claim_fig5a(bad).checks[key]
    assert C.claim_fig5a(bad).values != C.claim_fig5a(good).values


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
    for c in C.CLAIMS:
        row = [ln for ln in md.splitlines() if ln.startswith(f"| {R._md_cell(c.claim)} |")][0]
        assert row.endswith(f"| {rep.verdict(c.key, 'consistent')} | "
                            f"{rep.verdict(c.key, 'as-printed')} |")
    assert "matched best by the **consistent** equations" in md
    html = R.to_html(rep)
    assert html.count("<h3>") == len(C.CLAIMS)


def test_a_best_match_that_breaks_the_balance_laws_is_qualified(data):
    """The headline says when the best-matching set breaks momentum or power balance, with its
    residuals from the data, and names the best of the sets that keep them."""
    broken = _copy(data)
    broken.model = "as-printed"
    broken.sweep["res_momentum"] = 0.5  # every run off by half its momentum scale
    rep = R.build({"as-printed": broken, "consistent": _copy(data)})  # a tie: the first wins
    assert rep.best_match() == "as-printed"
    assert rep.checks["as-printed"]["balance laws"] == "broken"
    assert rep.checks["consistent"]["balance laws"] == "kept"
    md = R.to_markdown(rep)
    head = [ln for ln in md.splitlines() if "matched best by" in ln][0]
    assert "**as-printed** equations, whose runs break the balance laws" in head
    assert "up to 0.5 in momentum" in head
    assert "Of the sets that keep them, the **consistent** equations match best" in head
    # the same sets, both balanced: no qualification beyond saying so
    plain = R.to_markdown(R.build({"as-printed": _copy(data), "consistent": _copy(data)}))
    assert "whose runs keep the balance laws" in plain and "break the" not in plain
    # tables and figures are numbered and captioned; no cell is packed with <br>
    assert "**Table 1.**" in md and "**Table 2.**" in md and "<br>" not in md


# ------------------------------------------------------------------------------------------------
# Fig. 5a from the Floquet continuation
TWO_PI = 2 * math.pi
CROSS = "multiplier crosses the unit circle at +1"
C_SYNC = "continuation: one stable heading relation on [0, pi/2 - 0.045] and [3pi/2 + 0.045, 2pi]"
C_EPS = "continuation: lost within 0.045 before pi/2 and after 3pi/2"


def _branches(lose: float, rival: float) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Two branches symmetric under dphi -> 2 pi - dphi: 'opposed' stable on [0, lose] and
    [2 pi - lose, 2 pi], 'aligned' stable on [rival, 2 pi - rival]; boundaries to 1e-4."""
    grid = np.linspace(0.0, TWO_PI, 17)
    rows, bnds = [], []
    for b, rel, stable_at, edges in (
            (0, "opposed", lambda d: (d < lose) | (d > TWO_PI - lose), (lose, TWO_PI - lose)),
            (1, "aligned", lambda d: (d > rival) & (d < TWO_PI - rival), (rival, TWO_PI - rival))):
        st = stable_at(grid)
        rows += [{"branch": b, "dphi": d, "stable": bool(s), "heading_relation": rel,
                  "max_modulus": 0.5 if s else 1.5} for d, s in zip(grid, st, strict=True)]
        for x in edges:
            below = bool(stable_at(np.array([x - 1e-3]))[0])
            bnds.append({"branch": b, "dphi": x, "width": 1e-4, "kind": CROSS,
                         "stable_side": "below" if below else "above",
                         "heading_relation": rel})
    return pd.DataFrame(rows), pd.DataFrame(bnds)


@pytest.fixture(scope="module")
def locked(data) -> ModelData:
    """The sweep locked (every draw the same) outside pi/2 +- 0.045 and 3pi/2 +- 0.045 and
    unlocked at pi/2 and 3pi/2: the sweep's two checks pass."""
    d = _copy(data)
    x = d.sweep["dphi"]
    band = (x <= math.pi / 2 - 0.045) | (x >= 3 * math.pi / 2 + 0.045)
    d.sweep.loc[band, "heading_difference"] = math.pi
    quarter = np.isclose(x, math.pi / 2) | np.isclose(x, 3 * math.pi / 2)
    d.sweep.loc[quarter, "heading_difference"] = 0.3 * d.sweep.loc[quarter, "draw"]
    ms = C.claim_fig5a(d)
    assert all(v for k, v in ms.checks.items() if k.startswith("sweep:"))
    return d


def _with(d: ModelData, lose: float, rival: float) -> C.Measurement:
    e = _copy(d)
    e.branches, e.boundaries = _branches(lose, rival)
    return C.claim_fig5a(e)


def test_continuation_boundary_within_eps_holds(locked):
    ms = _with(locked, math.pi / 2 - 0.02, math.pi / 2 + 0.3)
    assert ms.checks[C_SYNC] and ms.checks[C_EPS]
    assert ms.verdict == C.HOLDS
    eps = ms.values["continuation: eps = pi/2 - band end, band start - 3pi/2"]
    assert eps.startswith("0.0200, 0.0200")


def test_continuation_boundary_beyond_eps_flips(locked):
    ms = _with(locked, math.pi / 2 - 0.1, math.pi / 2 + 0.3)  # lost 0.1 before pi/2
    assert not ms.checks[C_SYNC] and not ms.checks[C_EPS]
    assert ms.verdict == C.PARTLY  # the sweep still passes: the sources disagree
    ms = _with(locked, math.pi / 2 + 0.042, math.pi / 2 + 0.3)  # stable past pi/2: eps < 0
    assert ms.checks[C_SYNC] and not ms.checks[C_EPS] and ms.verdict == C.PARTLY
    assert "pi/2 - that = -0.0420" in ms.values[
        "continuation: branch stable at 0 stops being stable at"]


def test_a_rival_stable_branch_ends_the_band(locked):
    # the opposed branch stays stable to pi/2 - 0.02, but the aligned one is stable from
    # pi/2 - 0.2 on: initial conditions can disagree there, so the band ends at pi/2 - 0.2
    ms = _with(locked, math.pi / 2 - 0.02, math.pi / 2 - 0.2)
    assert not ms.checks[C_SYNC] and not ms.checks[C_EPS]
    assert ms.values["continuation: synchronized band"].startswith(
        f"[0, {math.pi / 2 - 0.2:.6f}] and [{3 * math.pi / 2 + 0.2:.6f}, 2pi]")
    # a rival born just where the branch loses stability (a pitchfork) does not
    ms = _with(locked, math.pi / 2 - 0.02, math.pi / 2 - 0.02)
    assert ms.checks[C_SYNC] and ms.checks[C_EPS]


def test_without_continuation_only_the_sweep_decides(locked):
    d = _copy(locked)
    d.branches = d.boundaries = None
    ms = C.claim_fig5a(d)
    assert set(ms.checks) == {k for k in ms.checks if k.startswith("sweep:")}
    assert ms.verdict == C.HOLDS


def test_real_continuation_agrees_with_the_sweep_and_the_symmetry(data):
    lo = B.sync_band(data.branches, data.boundaries, "low")
    hi = B.sync_band(data.branches, data.boundaries, "high")
    assert lo.found and hi.found
    # the heading relation the orbits have at 0 is the one every sweep run ends in
    hd0 = np.abs(data.sweep.loc[_at(data, 0.0), "heading_difference"].to_numpy(float))
    assert lo.relation == ("opposed" if np.all(np.abs(hd0 - math.pi) < 1e-6) else "aligned")
    # dphi -> 2 pi - dphi maps the system onto its mirror image: the bands are symmetric
    assert lo.end.dphi + hi.end.dphi == pytest.approx(TWO_PI, abs=1e-4)
    assert 0 < lo.end.half_width <= 0.5 * SMALL.floquet_width
