"""The stable intervals of the continued branches in dphi, and the synchronized band around
0 (or 2 pi) that the Fig. 5a claim reads from them."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd


@dataclass(frozen=True)
class Edge:
    """One end of a stable dphi interval of a branch: the value, its half-uncertainty and how it
    was found (a bisected multiplier crossing, a fold, the end of the span)."""

    dphi: float
    half_width: float
    kind: str
    branch: int
    relation: str

    def text(self) -> str:
        """The edge in words: ``dphi +- half_width rad (branch, heading relation, kind)``."""
        return (f"{self.dphi:.6f} +- {self.half_width:.2g} rad (branch {self.branch}, "
                f"{self.relation} headings, {self.kind})")


def _edge(d: np.ndarray, bb: pd.DataFrame, b: int, rel: str, k0: int, k1: int | None,
          at_end: float) -> Edge:
    """The edge between stable orbit ``k0`` and unstable ``k1`` (None: the branch ends)."""
    if k1 is None:
        if abs(d[k0] - at_end) < 1e-9:
            return Edge(at_end, 0.0, "end of the span", int(b), rel)
        folds = bb[bb["kind"].str.startswith("branch ends")] if len(bb) else bb
        if len(folds):
            f = folds.iloc[int(np.argmin(np.abs(folds["dphi"].to_numpy(float)
                                                - d[k0])))]
            return Edge(float(f["dphi"]), 0.5 * float(f["width"]), "branch ends (fold)",
                        int(b), rel)
        return Edge(float(d[k0]), 0.0, "last orbit found", int(b), rel)
    lo, hi = sorted((d[k0], d[k1]))
    inside = bb[(bb["dphi"] > lo) & (bb["dphi"] < hi)] if len(bb) else bb
    if len(inside):
        x = inside.iloc[0]
        return Edge(float(x["dphi"]), 0.5 * float(x["width"]), str(x["kind"]), int(b),
                    rel)
    return Edge(0.5 * (lo + hi), 0.5 * (hi - lo), "between two orbits", int(b), rel)


def stable_intervals(branches: pd.DataFrame, boundaries: pd.DataFrame,
                     span: tuple[float, float] = (0.0, 2 * math.pi)
                     ) -> list[tuple[Edge, Edge]]:
    """Where each continued branch is stable, as ``(left, right)`` edges.

    A run of consecutive stable orbits of a branch ends at the bisected boundary between its
    last stable and first unstable orbit, at the branch's fold where the branch itself ends,
    or at the end of ``span``; without a located boundary the bracket of the two orbits is
    used (half its width as the uncertainty).
    """
    out = []
    bnd = boundaries if boundaries is not None else pd.DataFrame()
    for b, g in branches.groupby("branch", sort=True):
        g = g.sort_values("s" if "s" in g else "dphi")  # along the branch (around folds)
        d = g["dphi"].to_numpy(float)
        st = g["stable"].to_numpy(bool)
        rel = str(g["heading_relation"].iloc[0])
        bb = bnd[bnd["branch"] == b] if len(bnd) else bnd

        k = 0
        while k < d.size:
            if not st[k]:
                k += 1
                continue
            j = k
            while j + 1 < d.size and st[j + 1]:
                j += 1
            left = _edge(d, bb, int(b), rel, k, k - 1 if k > 0 else None, span[0])
            right = _edge(d, bb, int(b), rel, j, j + 1 if j + 1 < d.size else None, span[1])
            out.append((left, right))
            k = j + 1
    return out


@dataclass(frozen=True)
class Band:
    """The synchronized band reached from one end of [0, 2 pi] (the continuation's answer)."""

    relation: str  # heading relation of the orbit stable at the start ('' if none / several)
    own: Edge | None  # where that branch stops being stable
    rival: Edge | None  # where an orbit with another heading relation first is stable
    end: Edge | None  # the nearer of the two: the band's end

    @property
    def found(self) -> bool:
        """Whether the band has an end, i.e. exactly one (aligned or opposed) heading relation is
        stable at the start."""
        return self.end is not None


def sync_band(branches: pd.DataFrame, boundaries: pd.DataFrame, side: str = "low") -> Band:
    """From dphi = 0 upwards (``side='low'``) or 2 pi downwards (``'high'``): how far the
    heading relation stable at the start stays the only stable one.

    That is the continuation's reading of the sweep's "locked": at dphi = 0 exactly one heading
    relation ('aligned' or 'opposed', not the drifting 'other') has a stable orbit, and the band
    ends at the nearer of (a) that branch losing stability and (b) a branch with another
    heading relation becoming stable (from there on initial conditions can disagree).
    """
    two_pi = 2 * math.pi
    iv = stable_intervals(branches, boundaries)
    if side == "high":  # mirror dphi -> 2 pi - dphi and reuse the upward search
        def m(e: Edge) -> Edge:
            return Edge(two_pi - e.dphi, e.half_width, e.kind, e.branch, e.relation)
        iv = [(m(r), m(a)) for a, r in iv]
    at0 = [(a, r) for a, r in iv if a.dphi <= 1e-9]
    rels = {a.relation for a, _ in at0}
    if len(rels) != 1 or "other" in rels:
        return Band("" if len(rels) != 1 else rels.pop(), None, None, None)
    rel = rels.pop()
    own = min((r for _, r in at0), key=lambda e: e.dphi)
    others = [a for a, _ in iv if a.relation != rel]
    rival = min(others, key=lambda e: e.dphi) if others else None
    # a rival born where the branch loses stability (a pitchfork) does not end the band first
    end = own if rival is None or own.dphi <= rival.dphi + own.half_width + rival.half_width \
        else rival
    if side == "high":
        def back(e: Edge | None) -> Edge | None:
            return None if e is None else Edge(two_pi - e.dphi, e.half_width, e.kind, e.branch,
                                               e.relation)
        own, rival, end = back(own), back(rival), back(end)
    return Band(rel, own, rival, end)
