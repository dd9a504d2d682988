"""From a table of N-sleigh runs to states and findings: every sentence follows the data (a test
changes the data and sees the sentence change); unsettled and failed runs are counted, never
measured."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from sleighsync import build_system, run_ensemble
from sleighsync.swarm.analysis import collective_columns, findings, loglog_slope, state_shares
from sleighsync.swarm.patterns import heading_pattern, phase_pattern

PI = math.pi


def _row(thetas, u=0.02, pattern="alternating", scale="fixed", converged=True, status="ok",
         amp=1e-3, t=500.0, omegas=None, decay="geometric"):
    n = len(thetas)
    r = {"n_sleighs": n, "pattern": pattern, "scale": scale, "status": status,
         "converged": converged, "platform_amplitude": amp * n, "t_reached": t,
         "steady_state": decay}
    for i, th in enumerate(thetas, start=1):
        r[f"thetabar_{i}"] = th
        r[f"ubar_{i}"] = u
        r[f"omegabar_{i}"] = 0.0 if omegas is None else omegas[i - 1]
    return r


def _table(rows):
    return pd.DataFrame(rows)


def _study():
    rows = []
    for n in (2, 3, 4):
        rows += [_row([0.4] * n, t=100.0 * n), _row([2.0] * n, t=200.0 * n)]
    rows += [_row([0.0, PI], pattern="equal", amp=0.0),
             _row([0.0, PI, 0.0, PI], pattern="equal", amp=0.0),
             _row([0.0, 2 * PI / 3, 4 * PI / 3], pattern="equal", amp=0.0)]
    return rows


def test_states_of_hand_built_runs():
    df = collective_columns(_table(_study() + [
        _row([0.1, 0.2, 2.0], omegas=[0.0, 0.0, 0.3]),
        _row([0.1, 0.1], converged=False),
        _row([0.1, 0.1], converged=False, decay="no decay"),
        _row([0.1, 0.1], status="non-finite state"),
    ]))
    assert list(df["state"]) == ["formation"] * 6 + ["opposed pairs", "opposed pairs",
                                                     "clusters", "drifting", "not settled",
                                                     "not periodic", "failed"]
    assert df["cluster_pattern"].tolist()[6:9] == ["1+1", "2+2", "1+1+1"]
    # not settled and failed runs carry no measures: counted, never averaged in
    assert df[["R1", "formation_efficiency"]].iloc[-3:].isna().all().all()
    assert df["R2"].iloc[7] == pytest.approx(1.0)
    assert df["R1"].iloc[7] == pytest.approx(0, abs=1e-15)


def test_the_findings_follow_the_data():
    df = collective_columns(_table(_study()))
    text = findings(df)
    assert ("With pattern alternating, scale fixed, every settled start of N = 2, 3 and 4 ends "
            "in one cluster moving as a formation.") in text
    assert "Cluster counts other than 1 and 2 occur: 3." in text
    # equal phases: every locked swarm balanced (R1 = 0), alternating ones not
    assert any(s.startswith("With pattern equal, scale fixed, every locked swarm is balanced")
               for s in text)
    assert not any(s.startswith("With pattern alternating, scale fixed, every locked swarm")
                   for s in text)
    settle = [s for s in text if s.startswith("With pattern alternating, scale fixed, time")][0]
    assert "N = 4: 600 / 800 s" in settle  # median / longest of (400, 800)
    # one start of N = 4 splits: the sentence changes with the data
    rows = _study()
    rows[5] = _row([0.0, 0.0, PI, PI])
    text2 = findings(collective_columns(_table(rows)))
    assert ("With pattern alternating, scale fixed, every settled start of N <= 3 ends in one "
            "cluster moving as a formation; at N = 4 not every one does.") in text2
    assert text2 != text


def test_unsettled_runs_are_counted_in_the_findings():
    rows = _study() + [_row([0.1, 0.1], converged=False)]
    text = findings(collective_columns(_table(rows)))
    line = [s for s in text if s.startswith("With pattern alternating, scale fixed: ")][0]
    assert line.split(": ", 1)[1] == ("6 of 7 runs settled (6 formation); 1 without a "
                                      "certified state (1 not settled).")


def test_shares_and_slopes():
    df = collective_columns(_table(_study()))
    sh = state_shares(df, ["pattern"])
    assert sh.loc["alternating", "formation"] == 1.0
    assert sh.loc["equal", "opposed pairs"] == pytest.approx(2 / 3)
    assert np.allclose(sh.sum(axis=1), 1.0)
    assert loglog_slope([1, 2, 4, 8], [3, 12, 48, 192]) == pytest.approx(2.0)
    assert math.isnan(loglog_slope([1], [2]))


def test_real_runs_of_three_sleighs_get_their_states():
    systems = [build_system(n_sleighs=3, phi=phase_pattern(p, 3),
                            theta0=heading_pattern(f"random:{s}", 3))
               for p in ("alternating", "splay") for s in range(2)]
    tab = run_ensemble(systems, steady=True, t_max=2000.0).table()
    tab["pattern"] = ["alternating"] * 2 + ["splay"] * 2
    tab["scale"] = "fixed"
    df = collective_columns(tab)
    assert set(df["state"]) <= {"formation", "opposed pairs", "clusters", "drifting",
                                "not periodic", "not settled"}
    settled = df[~df["state"].isin(("not periodic", "not settled"))]
    # the measures are those of the row's own averages
    for _, r in settled.iterrows():
        z = np.mean([np.exp(1j * r[f"thetabar_{i}"]) for i in (1, 2, 3)])
        assert r["R1"] == pytest.approx(abs(z), abs=1e-12)
    assert len(findings(df)) >= 3


def test_a_table_without_runs_is_refused():
    with pytest.raises(ValueError, match="no ubar_1"):
        collective_columns(pd.DataFrame({"x": [1]}))


def test_sizes_without_a_settled_run_are_named_not_counted_as_failures():
    rows = [_row([0.4] * 2), _row([0.4] * 3), _row([0.1] * 4, converged=False)]
    text = findings(collective_columns(_table(rows)))
    assert ("With pattern alternating, scale fixed, every settled start of N = 2 and 3 ends in "
            "one cluster moving as a formation; no run of N = 4 settled.") in text


def test_unequal_opposed_clusters_are_clusters_not_pairs():
    df = collective_columns(_table([_row([0.0, 0.0, 0.0, PI])]))
    assert df["state"].iloc[0] == "clusters" and df["cluster_pattern"].iloc[0] == "3+1"


def test_no_power_law_from_three_sizes():
    rows = [_row([0.4] * n, amp=1e-3 * n ** 2) for n in (2, 3, 4)]
    assert not any("varies as N^" in s for s in findings(collective_columns(_table(rows))))
    rows = [_row([0.4] * n, amp=1e-3 * n) for n in (2, 4, 8, 16)]  # amplitude 1e-3 N^2 overall
    line = [s for s in findings(collective_columns(_table(rows))) if "varies as N^" in s][0]
    assert "platform amplitude varies as N^2.00 over N = 2, 4, 8 and 16" in line
