"""From a table of N-sleigh runs to collective columns, named states and findings in sentences.

:func:`collective_columns` adds the collective measures (:mod:`.collective`) to a summary table
(one row per run, the engine's columns ``ubar_i``, ``thetabar_i``, ``omegabar_i``); every
verdict below is computed from those columns. A row that failed or did not settle gets no
measures (NaN, state ``failed``, ``not periodic`` or ``not settled``): it is counted, never
averaged in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from .collective import DRIFT_TOL, HEADING_TOL, SCALAR_FIELDS, measure

STATES = ("formation", "opposed pairs", "clusters", "drifting", "not periodic", "not settled",
          "failed")
"""The collective state of a run: ``formation`` (one cluster, no sleigh drifting), ``opposed
pairs`` (two clusters of equal size pi apart, no drift), ``clusters`` (any other locked pattern: the
``cluster_pattern`` column says which), ``drifting`` (some sleighs turn), ``not periodic``
(the run ended without its certificate, which found no decay toward a periodic orbit),
``not settled`` (it ended while still decaying, or the certificate does not apply),
``failed``."""
UNSETTLED = ("not periodic", "not settled", "failed")
"""The states that carry no collective measures."""
BALANCED = 1e-6
"""A locked state is balanced when its R1 [1], formation speed [m/s] and platform amplitude [m]
are all below this: its sleighs' pulls on the platform cancel, and nothing moves on average."""
POWER_LAW_POINTS = 4
"""A power law in N is fitted only over at least this many sizes ..."""
POWER_LAW_SPAN = 4
"""... spanning at least this factor in N (from 2 to 8, say)."""

FORMATION_EFFICIENCY = 0.99
"""A one-cluster state moves as a formation when its formation efficiency is at least this."""


def _sleighs(table: pd.DataFrame) -> int:
    cols = [c for c in table.columns if c.startswith("ubar_")]
    return len(cols)


def _state(c, settled: bool, ok: bool, decay: str = "") -> str:
    if not ok:
        return "failed"
    if not settled:
        return "not periodic" if decay == "no decay" else "not settled"
    if c.drifting:
        return "drifting"
    if c.n_clusters == 1:
        return "formation"
    if c.n_clusters == 2 and c.opposed_clusters and c.cluster_sizes[0] == c.cluster_sizes[1]:
        return "opposed pairs"
    return "clusters"


def collective_columns(table: pd.DataFrame, *, heading_tol: float = HEADING_TOL,
                       drift_tol: float = DRIFT_TOL) -> pd.DataFrame:
    """``table`` with the collective measures of each row (:data:`~.collective.SCALAR_FIELDS`),
    ``cluster_pattern`` (the cluster sizes, largest first: ``"3+2+1"``) and ``state``
    (:data:`STATES`). Runs of several sizes may share the table (their ``n_sleighs`` column
    says how many sleighs each has). A row is *settled* when its ``converged`` column is True
    (runs without that column count as settled) and *ok* when its ``status`` is ``ok``."""
    n = _sleighs(table)
    if n == 0:
        raise ValueError("the table has no ubar_1 ... columns: not a summary table of runs")
    rows = []
    for rec in table.to_dict("records"):
        ok = rec.get("status", "ok") == "ok"
        conv = rec.get("converged", True)  # a NaN (no certificate) is not settled
        settled = bool(conv) if isinstance(conv, (bool, np.bool_)) else False
        k = int(rec.get("n_sleighs", n))  # a table may hold runs of several sizes
        vals = [rec.get(f"{f}_{i}", math.nan) for f in ("thetabar", "ubar", "omegabar")
                for i in range(1, k + 1)]
        out = dict.fromkeys(SCALAR_FIELDS, math.nan)
        out.update(cluster_pattern="", state="failed")
        if ok and all(math.isfinite(v) for v in vals):
            c = measure(vals[:k], vals[k:2 * k], vals[2 * k:],
                           rec.get("platform_amplitude", math.nan),
                           heading_tol=heading_tol, drift_tol=drift_tol)
            state = _state(c, settled, ok, str(rec.get("steady_state", "")))
            if state not in UNSETTLED:
                out.update(c.scalars())
                out["cluster_pattern"] = "+".join(str(s) for s in
                                                  sorted(c.cluster_sizes, reverse=True))
            out["state"] = state
        rows.append(out)
    extra = pd.DataFrame(rows, index=table.index)
    return pd.concat([table.drop(columns=[c for c in extra.columns if c in table.columns]),
                      extra], axis=1)


def state_shares(df: pd.DataFrame, by: Sequence[str]) -> pd.DataFrame:
    """The share of runs in each state, for each group of ``by`` (columns: the states)."""
    counts = df.groupby(list(by))["state"].value_counts().unstack(fill_value=0)
    counts = counts.reindex(columns=list(STATES), fill_value=0)
    return counts.div(counts.sum(axis=1), axis=0)


def _list(ns: Sequence[int]) -> str:
    ns = sorted(int(n) for n in ns)
    return ", ".join(str(n) for n in ns[:-1]) + (" and " if len(ns) > 1 else "") + str(ns[-1])


NOISE_FLOOR = 1e-9
"""Amplitudes [m] and speeds [m/s] below this are round-off (a platform at rest, a swarm going
nowhere): left out of a power law."""


def loglog_slope(x: Sequence[float], y: Sequence[float], floor: float = 0.0,
                 min_points: int = 2) -> float:
    """The least-squares slope of ``log y`` against ``log x`` over the pairs with ``y`` above
    ``floor`` (NaN with fewer than ``min_points``)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    keep = (x > 0) & (y > floor) & np.isfinite(x) & np.isfinite(y)
    if keep.sum() < max(2, min_points) or np.ptp(np.log(x[keep])) == 0:
        return math.nan
    return float(np.polyfit(np.log(x[keep]), np.log(y[keep]), 1)[0])


def findings(df: pd.DataFrame, *, group: Sequence[str] = ("pattern", "scale")) -> list[str]:
    """Sentences about the study, each computed from ``df`` (:func:`collective_columns` of the
    runs, with the columns ``n_sleighs`` and those of ``group``)."""
    out = []
    for key, sub in df.groupby(list(group), sort=True):
        key = key if isinstance(key, tuple) else (key,)
        label = ", ".join(f"{g} {k}" for g, k in zip(group, key, strict=True))
        ns = sorted(sub["n_sleighs"].unique())
        settled = sub[~sub["state"].isin(UNSETTLED)]
        unsettled = len(sub) - len(settled)
        lead = f"With {label}"
        if settled.empty:
            out.append(f"{lead}: no run of N = {_list(ns)} settled ({len(sub)} runs).")
            continue
        formation = settled["state"] == "formation"
        per_n = formation.groupby(settled["n_sleighs"]).all()
        seen = [n for n in ns if n in per_n.index]  # the N with a settled run
        none = [n for n in ns if n not in per_n.index]
        upto = 0
        for n in seen:
            if not per_n[n]:
                break
            upto = n
        if upto and upto == seen[-1]:
            out.append(f"{lead}, every settled start of N = {_list(seen)} ends in one cluster "
                       "moving as a formation"
                       + (f"; no run of N = {_list(none)} settled." if none else "."))
        elif upto:
            nxt = seen[seen.index(upto) + 1]
            out.append(f"{lead}, every settled start of N <= {upto} ends in one cluster moving "
                       f"as a formation; at N = {nxt} not every one does.")
        elif per_n.any():
            out.append(f"{lead}, every settled start ends in one formation only for N = "
                       f"{_list([n for n in seen if per_n[n]])}.")
        states = settled["state"].value_counts()
        parts = [f"{states[s]} {s}" for s in STATES if states.get(s, 0)]
        patterns = sorted({p for p in settled["cluster_pattern"] if p and "+" in p},
                          key=lambda p: (p.count("+"), p))
        text = f"{lead}: {len(settled)} of {len(sub)} runs settled ({', '.join(parts)})"
        if patterns:
            text += "; cluster patterns seen: " + ", ".join(patterns[:8])
            if len(patterns) > 8:
                text += f" and {len(patterns) - 8} more"
        if unsettled:
            kinds = sub["state"].value_counts()
            why = [f"{kinds[s]} {s}" for s in UNSETTLED if kinds.get(s, 0)]
            text += f"; {unsettled} without a certified state ({', '.join(why)})"
        out.append(text + ".")
        locked = settled[settled["state"] != "drifting"]
        balanced = locked[(locked["R1"] < BALANCED) & (locked["formation_speed"] < BALANCED)
                          & (locked["platform_amplitude"] < BALANCED)]
        if len(locked) and len(balanced) == len(locked):
            out.append(f"{lead}, every locked swarm is balanced (R1 < {BALANCED:g}): its "
                       "sleighs spread their headings so that their pulls on the platform "
                       "cancel, the platform stays still (median amplitude "
                       f"{balanced['platform_amplitude'].median():.2g} m) and the swarm goes "
                       "nowhere.")
        med = settled.groupby("n_sleighs")[["platform_amplitude", "formation_speed"]].median()
        words = []
        for name, col in (("the median platform amplitude", "platform_amplitude"),
                          ("the median formation speed", "formation_speed")):
            above = med[col][med[col] > NOISE_FLOOR]
            # a power law only over enough sizes and a range of N that can show one
            enough = len(above) >= POWER_LAW_POINTS and above.index.max() >= \
                POWER_LAW_SPAN * above.index.min()
            s = loglog_slope(above.index, above.values) if enough else math.nan
            if math.isfinite(s):
                words.append(f"{name} varies as N^{s:.2f} over N = {_list(above.index)}")
            elif len(above) < len(med) and len(med) >= 2:
                rest = [n for n in med.index if n not in above.index]
                words.append(f"{name} is at round-off (below {NOISE_FLOOR:g}) for N = "
                             f"{_list(rest)}")
        if words:
            out.append(f"{lead}, " + "; ".join(words) + " (least squares in log-log).")
        if "t_reached" in settled:
            t = settled.groupby("n_sleighs")["t_reached"]
            out.append(f"{lead}, time to the certificate (median / longest): " + "; ".join(
                f"N = {n}: {m:.0f} / {x:.0f} s" for n, m, x in
                zip(t.median().index, t.median(), t.max(), strict=True)) + ".")
    counts = sorted({int(k) for k in df.loc[~df["state"].isin(UNSETTLED),
                                            "n_clusters"].dropna()})
    other = [k for k in counts if k not in (1, 2)]
    out.append("Cluster counts other than 1 and 2 occur: " + _list(other) + "."
               if other else "No settled run ends in more than two clusters.")
    return out
