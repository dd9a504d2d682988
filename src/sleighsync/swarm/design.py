"""Design the actuation: the phases (and amplitudes) that make N sleighs settle, from any start,
into the collective state one asks for.

An **objective** scores one run from its collective measures (:mod:`.collective`); a design's
score is the *worst* score over ``starts`` random initial-heading sets (or a chosen quantile),
so that a design that works only from lucky starts loses. The search is SciPy's
``differential_evolution`` with ``vectorized=True``: every generation is one batch of the
ensemble engine (population x starts runs). Phases are circular (``phi_1 = 0`` by the rotation
symmetry of time, the others in ``[0, 2 pi)``); amplitudes, when varied, lie in declared
bounds. The best design is then **certified**: re-run from fresh starts until steady, its
periodic orbit found with its Floquet multipliers, and the share of ``basin_starts`` fresh
starts that reach the target state reported, beside the named patterns' scores on the search's
starts.

Objectives (each maximised; ``v_i = ubar_i exp(i thetabar_i)``, ``R_k = |mean exp(i k
thetabar)|``):

``formation-speed``  ``|sum v_i| / N`` [m/s], the mean speeds projected on the mean headings
                     (:mod:`.collective`: a few per cent above the displacement's speed);
``still-platform``   ``-A``, the platform amplitude [m], while every ``ubar_i`` is at least
                     ``speed_floor`` (else ``-A - 1`` m: a still platform of sleighs that do not
                     move does not count);
``one-cluster``      ``R_1``;
``opposed-pairs``    ``R_2 - R_1`` (1 for balanced opposed pairs);
``clusters:K``       ``R_K - max_{k<K} R_k`` (1 for K equal clusters evenly round the circle);
``custom``           (API only) a callable that maps the summary table of the runs (one row per
                     run, the engine's columns) to one score per row.

A run with a drifting sleigh (``|omegabar_i|`` above the drift tolerance: its mean heading
turns) scores 0 for every objective but ``still-platform``: its headings lock into nothing.
"""

from __future__ import annotations

import math
import shlex
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..limits import MAX_TASKS, check_count, check_n_sleighs
from .collective import DRIFT_TOL
from .patterns import heading_pattern, phase_pattern

if TYPE_CHECKING:
    import pandas as pd

OBJECTIVES = ("formation-speed", "still-platform", "one-cluster", "opposed-pairs", "clusters:K")
"""The named objectives (``custom``: a callable, from the API)."""
VARY = ("phases", "phases,B")
"""What a design varies: the phases, or the phases and the amplitudes ``B_i``."""
MAX_BUDGET = 100_000
"""Largest number of candidate designs one search may evaluate."""
NAMED = ("equal", "alternating", "splay")
"""The named patterns every design is compared with."""
_TWO_PI = 2.0 * math.pi


def _col(table: pd.DataFrame, name: str, n: int) -> np.ndarray:
    return table[[f"{name}_{i}" for i in range(1, n + 1)]].to_numpy(dtype=float)


def _harmonic(th: np.ndarray, k: int) -> np.ndarray:
    return np.abs(np.mean(np.exp(1j * k * th), axis=1))


def objective_scores(objective: str | Callable, table: pd.DataFrame, n: int, *,
                     speed_floor: float = 0.01) -> np.ndarray:
    """The score of every run (row) of ``table`` for ``objective`` (module docstring); a run
    that failed or has no finite averages scores ``-inf``."""
    if callable(objective):
        s = np.asarray(objective(table), dtype=float)
        if s.shape != (len(table),):
            raise ValueError(f"a custom objective must return one score per row ({len(table)}), "
                             f"got shape {s.shape}")
    else:
        th, u = _col(table, "thetabar", n), _col(table, "ubar", n)
        # a turning sleigh's mean heading is no heading: no formation, cluster or pattern
        drifting = np.any(np.abs(_col(table, "omegabar", n)) > DRIFT_TOL, axis=1)
        if objective == "formation-speed":
            s = np.abs(np.mean(u * np.exp(1j * th), axis=1))
        elif objective == "still-platform":
            amp = table["platform_amplitude"].to_numpy(dtype=float)
            s = -amp - np.where(np.min(u, axis=1) >= speed_floor, 0.0, 1.0)
        elif objective == "one-cluster":
            s = _harmonic(th, 1)
        elif objective == "opposed-pairs":
            s = _harmonic(th, 2) - _harmonic(th, 1)
        else:
            k = clusters_k(objective, n)
            lower = np.max([_harmonic(th, j) for j in range(1, k)], axis=0) if k > 1 else 0.0
            s = _harmonic(th, k) - lower
        if objective != "still-platform":
            s = np.where(drifting, 0.0, s)
    ok = (table["status"] == "ok").to_numpy() & np.isfinite(s)
    return np.where(ok, s, -np.inf)


def clusters_k(objective: str, n: int) -> int:
    """K of ``clusters:K`` (``ValueError`` unless ``1 <= K <= N``)."""
    try:
        k = int(objective.split(":", 1)[1])
    except (IndexError, ValueError):
        k = 0
    if not 1 <= k <= n:
        raise ValueError(f"`objective` {objective!r}: clusters:K needs an integer K in [1, {n}] "
                         "(the number of sleighs)")
    return k


def check_objective(objective: Any, n: int) -> str | Callable:
    """``objective`` if it is one of :data:`OBJECTIVES` (``clusters:K`` with its K) or a
    callable, else ``ValueError`` naming what is allowed."""
    if callable(objective):
        return objective
    if isinstance(objective, str):
        if objective in OBJECTIVES[:-1]:
            return objective
        if objective.startswith("clusters:"):
            clusters_k(objective, n)
            return objective
    raise ValueError(f"`objective` must be one of {', '.join(OBJECTIVES)} (or, from Python, a "
                     f"callable on the summary table), got {objective!r}")


STILL = 1e-4
"""``still-platform``: a platform amplitude [m] within this is still (the target state)."""


def in_target(objective: str | Callable, row: dict, n: int, *, speed_floor: float) -> bool:
    """Whether a settled run of ``n`` sleighs (its summary ``row``) is in the state the
    objective asks for: one formation (``formation-speed``, ``one-cluster``), opposed pairs,
    K clusters, or a platform within :data:`STILL` with every sleigh moving; a custom
    objective has no named target (False)."""
    from .collective import of_row

    if callable(objective):
        return False
    c = of_row(row, n)
    if c.drifting:
        return False
    if objective in ("formation-speed", "one-cluster"):
        return c.n_clusters == 1
    if objective == "opposed-pairs":
        return c.n_clusters == 2 and bool(c.opposed_clusters)
    if objective == "still-platform":
        ubar = [row[f"ubar_{i}"] for i in range(1, n + 1)]
        return c.platform_amplitude <= STILL and min(ubar) >= speed_floor
    return c.n_clusters == clusters_k(objective, n)


@dataclass
class Design:
    """A designed actuation, its score and its certificate (see :func:`design`)."""

    n_sleighs: int
    objective: str
    phases: list[float]
    amplitudes: list[float] | None
    score: float
    evaluations: int
    generations: int
    converged: bool = False
    certified_score: float = math.nan
    multipliers: list[float] = field(default_factory=list)
    stable: bool | None = None
    basin_share: float = math.nan
    patterns: dict[str, float] = field(default_factory=dict)
    wall_seconds: float = math.nan
    system: dict[str, Any] = field(default_factory=dict)  # the held parameters (B, K, model...)

    def params(self) -> dict[str, Any]:
        """The design's system, as :func:`sleighsync.build_system` takes it: the held
        parameters of the search (``system``) with the designed phases (and amplitudes)."""
        p: dict[str, Any] = {**self.system, "n_sleighs": self.n_sleighs, "phi": list(self.phases)}
        if self.amplitudes is not None:
            p["B"] = list(self.amplitudes)
        return p

    def _values(self) -> list[tuple[str, Any]]:
        return [(k, v) for k, v in self.params().items() if k not in ("n_sleighs", "model")]

    def toml(self) -> str:
        """A ``[system]`` snippet of a sweep spec that holds the design."""
        def val(v: Any) -> str:
            return "[" + ", ".join(f"{x:.12g}" for x in v) + "]" if isinstance(v, list) \
                else f"{v:.12g}"

        lines = ["[system]", f"n_sleighs = {self.n_sleighs}"]
        if "model" in self.system:
            lines.append(f'model = "{self.system["model"]}"')
        lines += ["", "[system.params]"] + [f"{k} = {val(v)}" for k, v in self._values()]
        return "\n".join(lines) + "\n"

    def command(self) -> str:
        """A ``sleighsync simulate`` command that runs the design until steady."""
        args = ["sleighsync", "simulate", "--n-sleighs", str(self.n_sleighs)]
        if "model" in self.system:
            args += ["--model", str(self.system["model"])]
        for k, v in self._values():
            text = ",".join(f"{x:.12g}" for x in v) if isinstance(v, list) else f"{v:.12g}"
            args += ["--param", f"{k}={text}"]
        return " ".join(shlex.quote(a) for a in args + ["--steady"])

    def to_dict(self) -> dict[str, Any]:
        """The design as JSON types: ``phases``, ``amplitudes``, ``objective``, ``score``,
        ``converged``, ``multipliers``, ``basin_share``, ``patterns`` and the rest."""
        return {"n_sleighs": self.n_sleighs, "objective": self.objective,
                "phases": self.phases, "amplitudes": self.amplitudes,
                "score": _json(self.score), "certified_score": _json(self.certified_score),
                "converged": self.converged, "multipliers": self.multipliers,
                "stable": self.stable, "basin_share": _json(self.basin_share),
                "patterns": {k: _json(v) for k, v in self.patterns.items()},
                "evaluations": self.evaluations, "generations": self.generations,
                "wall_seconds": _json(self.wall_seconds), "toml": self.toml(),
                "command": self.command()}


def _json(x: float) -> float | None:
    return None if not math.isfinite(x) else x


class Evaluator:
    """Scores candidate designs: each on the same ``starts`` initial-heading sets, all candidates
    of a call in one ensemble batch, aggregated by the worst start (or ``quantile``)."""

    def __init__(self, n: int, objective: str | Callable, vary: str, heads: np.ndarray, *,
                 t_max: float, steady_tol: float, B: float, speed_floor: float,
                 quantile: float | None,
                 system_kw: dict[str, Any]) -> None:
        self.n, self.objective, self.vary, self.heads = n, objective, vary, heads
        self.t_max, self.steady_tol = t_max, steady_tol
        self.B, self.speed_floor, self.quantile = B, speed_floor, quantile
        self.system_kw = system_kw
        self.evaluations = 0

    def unpack(self, x: np.ndarray) -> tuple[list[float], list[float] | None]:
        """Phases (``phi_1 = 0``, wrapped to ``[0, 2 pi)``) and amplitudes of a vector."""
        phases = [0.0] + [float(v) % _TWO_PI for v in x[: self.n - 1]]
        amps = [float(v) for v in x[self.n - 1:]] if self.vary == "phases,B" else None
        return phases, amps

    def systems(self, phases: Sequence[float], amps: Sequence[float] | None,
                heads: np.ndarray) -> list:
        """One system of the candidate per initial-heading set of ``heads``."""
        from ..params import build_system

        B = list(amps) if amps is not None else self.B
        return [build_system(n_sleighs=self.n, phi=list(phases), B=B, theta0=list(h),
                             **self.system_kw) for h in heads]

    def run(self, systems: list, **kw: Any) -> pd.DataFrame:
        """The summary table of ``systems`` run as one ensemble batch (``kw``: its options)."""
        from ..engine.ensemble import run_ensemble

        return run_ensemble(systems, errors="ignore", **kw).table()

    def aggregate(self, scores: np.ndarray) -> np.ndarray:
        """Per candidate (rows of ``scores``): the worst start, or the ``quantile``."""
        if self.quantile is None:
            return scores.min(axis=1)
        return np.quantile(scores, self.quantile, axis=1, method="lower")

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Costs (minus scores) of the candidates in the columns of ``X`` (SciPy's vectorized
        form: shape (dimensions, candidates))."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.shape[0] != self.dims:
            X = X.T
        cands = [self.unpack(X[:, j]) for j in range(X.shape[1])]
        systems = [s for p, a in cands for s in self.systems(p, a, self.heads)]
        table = self.run(systems, steady=True, t_max=self.t_max, steady_tol=self.steady_tol)
        scores = objective_scores(self.objective, table, self.n, speed_floor=self.speed_floor)
        self.evaluations += len(cands)
        return -self.aggregate(scores.reshape(len(cands), len(self.heads)))

    @property
    def dims(self) -> int:
        """The number of design variables."""
        return (self.n - 1) + (self.n if self.vary == "phases,B" else 0)


def design(n_sleighs: int, objective: str | Callable = "formation-speed", *,
           vary: str = "phases", starts: int = 8, budget: int = 600, seed: int = 0,
           quantile: float | None = None, B: float = 1.0,
           B_bounds: tuple[float, float] = (0.5, 1.5), t_max: float = 3000.0,
           steady_tol: float = 1e-6, speed_floor: float = 0.01, certify: bool = True,
           basin_starts: int = 64, progress: Any = None, max_tasks: int = MAX_TASKS,
           **system_kw: Any) -> Design:
    """Find the phases (and amplitudes) of ``n_sleighs`` sleighs that maximise ``objective``
    (module docstring), robustly over ``starts`` random initial-heading sets.

    Parameters
    ----------
    n_sleighs : int
        Number of sleighs, 2 to :data:`~sleighsync.limits.MAX_SLEIGHS`.
    objective : str or callable, default "formation-speed"
        One of :data:`OBJECTIVES`, or a callable on the summary table (one score per row).
    vary : str, default "phases"
        ``"phases"`` or ``"phases,B"`` (amplitudes within ``B_bounds`` too).
    starts : int, default 8
        Random initial-heading sets every candidate is scored on (the worst counts).
    budget : int, default 600
        Candidate designs the search may evaluate, at most (whole generations; each costs
        ``starts`` runs).
    seed : int, default 0
        Seeds the search and the starts: the same seed gives the same design.
    quantile : float or None, default None
        Score a candidate by this quantile of its starts instead of the worst (e.g. 0.25).
    B : float, default 1
        Every sleigh's amplitude when only the phases vary.
    B_bounds : tuple of float, default (0.5, 1.5)
        The amplitudes' bounds with ``vary="phases,B"``.
    t_max : float, default 3000
        The longest run of the search [s]; the certificate's runs go to ``2 t_max``.
    steady_tol : float, default 1e-6
        Every run of the search goes until its window average of u is within this [m/s] of its
        limit (the steady-state certificate) or ``t_max``; the certificate's runs to the
        default tolerance (1e-8 m/s).
    speed_floor : float, default 0.01
        ``still-platform``: the least mean speed [m/s] every sleigh must keep.
    certify : bool, default True
        Re-run the best design from ``basin_starts`` fresh starts until steady, find its
        periodic orbit and multipliers, and score the named patterns.
    basin_starts : int, default 64
        The certificate's fresh starts.
    max_tasks : int, default 10000000
        Refuse a design of more runs than this (every candidate's starts, the certificate's).
    progress : bool, callable or None, default None
        ``True`` for a progress bar (generation, best score, evaluations), or a callable
        ``(generation, best_score, evaluations)``.
    system_kw
        Further parameters of :func:`sleighsync.build_system` (``K``, ``M``, ``model``, ...).
    """
    import time

    from scipy.optimize import differential_evolution

    t0 = time.perf_counter()
    n = check_n_sleighs(n_sleighs)
    if n < 2:
        raise ValueError("`n_sleighs` must be at least 2 to design their relative phases")
    objective = check_objective(objective, n)
    if vary not in VARY:
        raise ValueError(f"`vary` must be one of {', '.join(VARY)}, got {vary!r}")
    starts = check_count(starts, "starts", 1000)
    budget = check_count(budget, "budget", MAX_BUDGET, low=10)
    basin_starts = check_count(basin_starts, "basin_starts", 10_000)
    seed = check_count(seed, "seed", 2 ** 32 - 1, low=0)
    if not (isinstance(speed_floor, (int, float)) and 0 <= speed_floor < 1e3):
        raise ValueError(f"`speed_floor` must be a speed in [0, 1000) m/s, got {speed_floor!r}")
    if quantile is not None and not (isinstance(quantile, (int, float)) and 0 <= quantile <= 1):
        raise ValueError(f"`quantile` must be a number in [0, 1], got {quantile!r}")
    lo, hi = B_bounds
    if not (isinstance(lo, (int, float)) and isinstance(hi, (int, float)) and 0 < lo < hi
            and math.isfinite(hi)):
        raise ValueError(f"`B_bounds` must be (low, high) with 0 < low < high, got {B_bounds!r}")
    if not (isinstance(t_max, (int, float)) and 10.0 <= t_max <= 1e5):
        raise ValueError(f"`t_max` must be a number of seconds in [10, 1e5], got {t_max!r}")
    if not (isinstance(steady_tol, (int, float)) and 1e-12 <= steady_tol <= 1e-2):
        raise ValueError(f"`steady_tol` must be a speed [m/s] in [1e-12, 1e-2], got "
                         f"{steady_tol!r}")
    from ..limits import check_memory, check_tasks

    runs = budget * starts + (basin_starts + len(NAMED) * starts if certify else 0)
    check_tasks(runs, f"a design of {budget:,} candidates x {starts} starts", max_tasks,
                advice="a smaller --budget or fewer --starts", unit="runs")
    batch = min(budget, 15 * (n - 1 + (n if vary == "phases,B" else 0))) * starts
    check_memory(batch * (4000 + 1000 * n), f"one generation of {batch:,} runs of {n} sleighs",
                 "a smaller --budget or fewer --starts")
    heads = np.array([heading_pattern(f"random:{seed * 1000 + k}", n) for k in range(starts)])
    ev = Evaluator(n, objective, vary, heads, t_max=float(t_max), steady_tol=float(steady_tol),
                   B=B, speed_floor=speed_floor,
                   quantile=quantile, system_kw=system_kw)
    bounds = [(0.0, _TWO_PI)] * (n - 1) + ([(lo, hi)] * n if vary == "phases,B" else [])
    # a population of up to 15 per dimension, small enough that two generations fit the budget
    pop = max(5, min(15 * ev.dims, budget // 10))
    popsize = max(1, pop // ev.dims)  # (ignored beside init, which sets the population)
    maxiter = max(1, budget // pop - 1)
    # the first members of the population are the named patterns (every amplitude B), so the
    # design is never worse than the best of them; the rest a Latin hypercube over the bounds
    from scipy.stats import qmc

    init = qmc.scale(qmc.LatinHypercube(d=ev.dims, rng=np.random.default_rng(seed))
                     .random(pop), [b[0] for b in bounds], [b[1] for b in bounds])
    amps = [B] * n if vary == "phases,B" else []
    for j, name in enumerate(NAMED[:pop]):
        init[j] = [p % _TWO_PI for p in phase_pattern(name, n)[1:]] + \
            [min(max(a, lo), hi) for a in amps]
    report = _progress(progress, maxiter)  # the callback runs once a generation after the first
    if report is not None and hasattr(report, "note"):
        report.note(f"design: {pop} candidates a generation x {starts} starts; the first "
                    f"generation runs now, then {maxiter} more")
    gen = [0]

    def callback(intermediate_result) -> None:
        gen[0] += 1
        if report is not None:
            report(gen[0], -float(intermediate_result.fun), ev.evaluations)

    # tol = 0: the budget, not a spread of the population, ends the search (same work for a seed)
    res = differential_evolution(ev, bounds, maxiter=maxiter, popsize=popsize, tol=0.0,
                                 rng=np.random.default_rng(seed), polish=False, init=init,
                                 vectorized=True, updating="deferred", callback=callback)
    if report is not None and hasattr(report, "close"):
        report.close()
    phases, amps = ev.unpack(res.x)
    held = dict(system_kw)
    if vary == "phases":
        held["B"] = B
    out = Design(n, objective if isinstance(objective, str) else "custom", phases, amps,
                 float(-res.fun), ev.evaluations, gen[0], system=held)
    if certify:
        _certify(out, ev, seed=seed, basin_starts=basin_starts, t_max=2.0 * t_max)
    out.wall_seconds = time.perf_counter() - t0
    return out


def _progress(progress: Any, total: int) -> Any:
    if progress is None or progress is False:
        return None
    if callable(progress) and progress is not True:
        return progress
    from ..progress import Progress

    bar = Progress("design", total, unit="generations")

    def report(g: int, best: float, evals: int) -> None:
        bar.update(g, text=f"best {best:.6g}, {evals} evaluations")

    report.close = bar.close  # type: ignore[attr-defined]
    report.note = bar.note  # type: ignore[attr-defined]
    return report


def _certify(d: Design, ev: Evaluator, *, seed: int, basin_starts: int, t_max: float) -> None:
    """Fresh starts until steady, the share in the target state, the orbit's multipliers and the
    named patterns' scores on the search's starts (fills ``d``)."""
    from ..stability.floquet import find_orbit

    fresh = np.array([heading_pattern(f"random:{(seed + 1) * 1_000_003 + k}", d.n_sleighs)
                      for k in range(basin_starts)])
    systems = ev.systems(d.phases, d.amplitudes, fresh)
    table = ev.run(systems, steady=True, t_max=t_max)
    scores = objective_scores(ev.objective, table, d.n_sleighs, speed_floor=ev.speed_floor)
    settled = table["converged"].astype(bool).to_numpy() & (table["status"] == "ok").to_numpy()
    d.converged = bool(settled.all())
    d.certified_score = float(ev.aggregate(scores[None, :])[0])
    hits = 0
    best_row = None
    for k, row in enumerate(table.to_dict("records")):
        if not settled[k]:
            continue
        if in_target(ev.objective, row, d.n_sleighs, speed_floor=ev.speed_floor):
            hits += 1
            if best_row is None:
                best_row = k
    d.basin_share = hits / len(table)
    k = best_row if best_row is not None else int(np.argmax(scores))
    try:
        orbit = find_orbit(systems[k], guess=None)
        d.multipliers = [float(abs(m)) for m in orbit.multipliers]
        d.stable = bool(orbit.stable)
    except (ValueError, ArithmeticError, RuntimeError):
        d.multipliers, d.stable = [], None
    # the named patterns (every amplitude B where amplitudes vary), on the search's starts
    amps = [ev.B] * d.n_sleighs if d.amplitudes is not None else []
    X = np.array([[p % _TWO_PI for p in phase_pattern(name, d.n_sleighs)[1:]] + amps
                  for name in NAMED]).T
    d.patterns = dict(zip(NAMED, (-ev(X)).tolist(), strict=True))
