"""Collective measures of N sleighs, from the period-averaged state of one run.

Every measure is computed from the window averages a run's summary carries — the mean heading
``thetabar_i``, the mean forward speed ``ubar_i`` and the mean yaw rate ``omegabar_i`` of each
sleigh — and the platform amplitude. Each is invariant under a relabelling of the sleighs, and
each but the mean headings (which turn with it) under a rotation of all headings together, the
symmetry of the isotropic springs.

``R1 = |mean exp(i thetabar)|``, ``R2 = |mean exp(2 i thetabar)|``
    the heading order parameters (Kuramoto's and its second harmonic: ``R2 = 1`` and ``R1 = 0``
    for balanced opposed pairs); ``mean_heading = arg mean exp(i thetabar)``.
clusters
    single linkage on the circle: two sleighs are in one cluster when a chain of sleighs links
    their mean headings with no gap wider than ``heading_tol``. Clusters are listed by their
    circular mean heading in ``[0, 2 pi)``; two clusters are *opposed* when their mean
    headings differ by pi within ``heading_tol``.
formation
    each sleigh's velocity is taken as its mean speed along its mean heading,
    ``v_i = ubar_i exp(i thetabar_i)`` (what the period averages give; the true mean velocity,
    the mean of ``u exp(i theta)``, is smaller by the heading's swing over a period: for the
    pair at dphi = pi 0.0912 m/s against this 0.0972, and 4-7 % on the runs measured); the
    formation velocity is their mean (``formation_speed`` its magnitude,
    ``formation_heading`` its direction) and ``formation_efficiency = |sum v_i| / sum |v_i|``
    (1: every sleigh moving the same way, 0: going nowhere; 0 when no sleigh moves). For a
    drifting sleigh the mean heading is that of a turning heading: read the heading-based
    measures of a run with drifting sleighs with that in mind (:mod:`.analysis` names such
    runs ``drifting`` and measures no formation for them).
drifting
    the sleighs whose mean yaw rate exceeds ``drift_tol`` in magnitude (they turn, their mean
    heading is not locked); ``speed_spread = max ubar - min ubar``.

For two sleighs these say what the pair's relations say (:func:`pair_relation`): *aligned* is
one cluster, *opposed* two opposed clusters, both with no sleigh drifting; *drift+* / *drift-*
both sleighs drifting at one mean yaw rate.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..angles import TWO_PI, wrap_angle

HEADING_TOL = 1e-3
"""Default gap [rad] below which two mean headings belong to one cluster (and the tolerance of
"opposed": pi apart within it), as the pair's classification uses."""
DRIFT_TOL = 1e-6
"""Default mean yaw rate [rad/s] above which a sleigh is drifting, as the pair's classification
uses."""

SCALAR_FIELDS = ("R1", "R2", "mean_heading", "n_clusters", "formation_speed",
                 "formation_heading", "formation_efficiency", "n_drifting", "speed_spread",
                 "platform_amplitude")
"""The scalar measures, in the order of a summary table's columns."""


@dataclass(frozen=True)
class Collective:
    """The collective measures of one run (see the module's docstring for each formula)."""

    R1: float
    R2: float
    mean_heading: float
    n_clusters: int
    cluster_sizes: tuple[int, ...]
    cluster_headings: tuple[float, ...]
    cluster_members: tuple[tuple[int, ...], ...]
    opposed_clusters: tuple[tuple[int, int], ...]
    formation_speed: float
    formation_heading: float
    formation_efficiency: float
    drifting: tuple[int, ...]
    speed_spread: float
    platform_amplitude: float

    @property
    def n_drifting(self) -> int:
        """How many sleighs drift."""
        return len(self.drifting)

    def scalars(self) -> dict[str, float]:
        """The scalar measures (:data:`SCALAR_FIELDS`), for a table row."""
        return {name: getattr(self, name) for name in SCALAR_FIELDS}

    def to_dict(self) -> dict:
        """Every measure as plain JSON types (lists for the tuples); sleighs numbered from 1."""
        d = asdict(self)
        d["cluster_members"] = [[i + 1 for i in c] for c in self.cluster_members]
        d["drifting"] = [i + 1 for i in self.drifting]
        d["opposed_clusters"] = [list(p) for p in self.opposed_clusters]
        for key in ("cluster_sizes", "cluster_headings"):
            d[key] = list(d[key])
        d["n_drifting"] = self.n_drifting
        return d


def _check(name: str, x, n: int | None = None) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"`{name}` must be a non-empty 1-d sequence of numbers, got shape "
                         f"{a.shape}")
    if n is not None and a.size != n:
        raise ValueError(f"`{name}` has {a.size} values, `thetabar` {n}: one per sleigh")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"`{name}` must be finite, got {a.tolist()!r}")
    return a


def _tol(name: str, value: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not 0.0 < value < high:
        raise ValueError(f"`{name}` must be a number in (0, {high:g}), got {value!r}")
    return float(value)


def circular_mean(angles) -> float:
    """``arg mean exp(i angles)`` in ``[0, 2 pi)`` (0 where the mean vanishes)."""
    z = np.mean(np.exp(1j * np.asarray(angles, dtype=float)))
    return float(np.angle(z)) % TWO_PI if abs(z) > 0 else 0.0


def heading_clusters(thetabar, heading_tol: float = HEADING_TOL) -> list[np.ndarray]:
    """The sleighs' indices grouped by single linkage on the circle (no gap in a cluster wider
    than ``heading_tol``), ordered by each cluster's circular mean heading in ``[0, 2 pi)``."""
    th = np.mod(_check("thetabar", thetabar), TWO_PI)
    tol = _tol("heading_tol", heading_tol, math.pi)
    order = np.argsort(th, kind="stable")
    s = th[order]
    gaps = np.diff(np.append(s, s[0] + TWO_PI))  # gaps[j]: from s[j] to the next, wrapping
    cuts = np.flatnonzero(gaps > tol)
    if cuts.size == 0:  # one chain around the whole circle (or a single sleigh)
        groups = [order]
    else:
        start = (cuts[-1] + 1) % s.size  # a cluster starts after each wide gap
        rolled = np.roll(order, -start)
        ends = np.sort((cuts - start) % s.size) + 1
        groups = np.split(rolled, ends[:-1])
    groups = [np.sort(g) for g in groups]
    return sorted(groups, key=lambda g: (circular_mean(th[g]), int(g[0])))


def measure(thetabar, ubar, omegabar, platform_amplitude: float = math.nan, *,
               heading_tol: float = HEADING_TOL, drift_tol: float = DRIFT_TOL) -> Collective:
    """The collective measures of one run from its sleighs' mean headings [rad], mean speeds
    [m/s] and mean yaw rates [rad/s] (one value per sleigh) and its platform amplitude [m].

    Raises ``ValueError`` for sequences of different lengths or non-finite values (a run that
    failed has no averages: there is nothing to measure) and tolerances out of range.
    """
    th = _check("thetabar", thetabar)
    n = th.size
    u = _check("ubar", ubar, n)
    w = _check("omegabar", omegabar, n)
    drift_tol = _tol("drift_tol", drift_tol, math.inf)
    z1 = np.mean(np.exp(1j * th))
    z2 = np.mean(np.exp(2j * th))
    groups = heading_clusters(th, heading_tol)
    headings = tuple(circular_mean(th[g]) for g in groups)
    opposed = tuple((a, b) for a in range(len(groups)) for b in range(a + 1, len(groups))
                    if abs(abs(wrap_angle(headings[b] - headings[a])) - math.pi)
                    <= heading_tol)
    v = u * np.exp(1j * th)
    total = float(np.sum(np.abs(v)))
    V = np.mean(v)
    return Collective(
        R1=float(abs(z1)), R2=float(abs(z2)),
        mean_heading=float(np.angle(z1)) % TWO_PI if abs(z1) > 0 else 0.0,
        n_clusters=len(groups), cluster_sizes=tuple(int(g.size) for g in groups),
        cluster_headings=headings,
        cluster_members=tuple(tuple(int(i) for i in g) for g in groups),
        opposed_clusters=opposed,
        formation_speed=float(abs(V)),
        formation_heading=float(np.angle(V)) % TWO_PI if abs(V) > 0 else 0.0,
        formation_efficiency=float(abs(np.sum(v)) / total) if total > 0 else 0.0,
        drifting=tuple(int(i) for i in np.flatnonzero(np.abs(w) > drift_tol)),
        speed_spread=float(np.max(u) - np.min(u)),
        platform_amplitude=float(platform_amplitude),
    )


def of_row(row: dict, n: int, **tols) -> Collective:
    """:func:`measure` of one summary row (``thetabar_1`` ... ``omegabar_N``,
    ``platform_amplitude``) of ``n`` sleighs."""
    def col(name: str) -> list[float]:
        return [row[f"{name}_{i}"] for i in range(1, n + 1)]

    return measure(col("thetabar"), col("ubar"), col("omegabar"),
                      row.get("platform_amplitude", math.nan), **tols)


def pair_relation(c: Collective, omegabar, drift_tol: float = DRIFT_TOL) -> str:
    """The two-sleigh relation the measures of a pair imply: ``aligned``, ``opposed``,
    ``drift+`` / ``drift-`` (both drifting at one mean yaw rate) or ``other``; the classes of
    :func:`sleighsync.stability.basins.classify_row`."""
    w = np.asarray(omegabar, dtype=float)
    if w.size != 2:
        raise ValueError(f"a pair relation needs two sleighs, got {w.size}")
    if c.drifting:
        if len(c.drifting) == 2 and abs(w[0] - w[1]) <= drift_tol:
            return "drift+" if w[0] > 0 else "drift-"
        return "other"
    if c.n_clusters == 1:
        return "aligned"
    if c.opposed_clusters:
        return "opposed"
    return "other"
