"""The largest Lyapunov exponent (Benettin): what a steady state that does not converge is.

A tangent vector ``v`` is integrated with the state (``v' = J(t, y) v``) and renormalised every
``interval``; the exponent is the mean of the logarithms of the growth factors per unit time,
after a transient. Two front doors:

* :func:`largest_lyapunov` for a sleigh :class:`~sleighsync.params.System`, through the
  hand-written tangent-linear field of :mod:`sleighsync.engine.variational` (the same field the
  Floquet multipliers come from), renormalised once per forcing period;
* :func:`lyapunov_field` for any vector field ``fun(t, y)`` with Jacobian ``jac(t, y)``
  (plain Python/NumPy or Numba functions), integrated with SciPy: the test problems.

**Neutral directions.** The sleigh equations are invariant under rotating every heading and the
platform together, so the generator of that rotation is transported by the flow: one Lyapunov
exponent is exactly zero, and the *largest* exponent of an attracting periodic (or relative
periodic) orbit is 0, not negative, to the run's accuracy. (An autonomous system has the same
zero along the flow; a forced one has none there, because time is not a state.) So
:func:`largest_lyapunov` also follows a second tangent vector with the rotation generator
projected out at every renormalisation: the exponent of the dynamics *modulo the rotation*
(``reduced``), which is ``log |mu| / T`` (``mu`` the largest non-symmetry Floquet multiplier)
on a relative periodic orbit, 0 on a quasi-periodic torus and positive in chaos. That one
classifies; ``value`` is the plain largest exponent (``max(reduced, 0)`` to accuracy).

**Convergence estimate.** The growth factors after the transient are cut into
:data:`N_BLOCKS` blocks of equal length; ``error`` is the larger of the standard error of the
block exponents and the change of the estimate between the whole run and its second half
(what an orientation transient of the tangent vector leaves). A value within
``max(ZERO_SIGMAS * error, zero_tol)`` of 0 counts as zero.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..defaults import DEFAULT_LYAP_T_END, DEFAULT_ORBIT_ATOL, DEFAULT_ORBIT_RTOL
from ..limits import check_tolerances, check_workers
from ..params import System

MAX_PERIOD_MULTIPLE = 12
"""The longest subharmonic :func:`largest_lyapunov` looks for, in forcing periods."""
REPEAT_TOL = 1e-6
"""A sampled invariant state repeats when it comes back within this (max norm)."""
MAX_RENORMALIZATIONS = 1_000_000
"""The longest exponent run, in renormalisation intervals (a million forcing periods: hours of
computing, a few tens of MB of growth factors); longer runs are refused before they start."""
N_BLOCKS = 8
"""Blocks the run is cut into for the error estimate (the spread of the blocks' exponents)."""
ZERO_SIGMAS = 3.0
"""An exponent within this many error estimates of 0 counts as zero."""
DEFAULT_ZERO_TOL = 1e-3
"""1/s: an exponent within this of 0 always counts as zero (the slowest decays measured on the
sleighs' orbits are ~1e-2 per second; chaos here is ~1e-1)."""
CLASSES = ("chaotic", "quasi-periodic", "periodic", "forced quasi-periodic", "neutral",
           "stable")
"""Classifications: for a sleigh system ``chaotic`` (reduced exponent positive),
``quasi-periodic`` (zero: a phase that runs freely against the forcing, a torus), and when it
is negative, ``periodic`` (a relative periodic orbit) or, for detuned sleighs,
``forced quasi-periodic`` (the response follows the two or more forcing frequencies and has no
free phase of its own; in a forced system such a response attracts, like a damped oscillator
driven at two frequencies); for a generic field ``chaotic`` / ``neutral`` (largest exponent
zero: periodic with a neutral direction, or quasi-periodic) / ``stable`` (negative: e.g. a
forced system's attracting periodic orbit)."""


@dataclass(frozen=True)
class LyapunovResult:
    """The largest Lyapunov exponent of one run and what it says.

    ``value`` and ``error`` [1/s]: the exponent and its convergence estimate; ``reduced`` /
    ``reduced_error``: the same modulo the rotation symmetry (sleigh systems; ``None`` for a
    generic field unless ``neutral`` directions were given); ``classification``: one of
    :data:`CLASSES`; ``drift_per_period`` / ``drift_error`` [rad]: the mean change of sleigh
    1's heading per forcing period and its convergence estimate (the rotation number is
    ``drift_per_period / (2 pi)``; ``None`` for a generic field); ``t_transient``,
    ``t_end``, ``interval``, ``renormalizations``: the protocol; ``period_multiple`` (sleigh
    systems): the smallest ``k`` <= :data:`MAX_PERIOD_MULTIPLE` such that the rotation-invariant
    state (each sleigh's u and omega, the heading differences) sampled once per forcing period
    repeats every ``k`` periods to :data:`REPEAT_TOL` over the second half of the run (1: a
    T-periodic orbit; 3: a period-3 subharmonic), ``None`` when none does (quasi-periodic,
    chaotic, or not settled).
    """

    value: float
    error: float
    classification: str
    reduced: float | None
    reduced_error: float | None
    drift_per_period: float | None
    drift_error: float | None
    t_transient: float
    t_end: float
    interval: float
    renormalizations: int
    period_multiple: int | None = None

    @property
    def rotation_number(self) -> float | None:
        """Heading turns per forcing period, ``drift_per_period / (2 pi)``."""
        return None if self.drift_per_period is None else self.drift_per_period / (2 * math.pi)

    def to_dict(self) -> dict[str, Any]:
        """Every field, plus ``rotation_number``, as plain values for JSON."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["rotation_number"] = self.rotation_number
        return d


# ---------------------------------------------------------------------------------------------
def _estimate(logs: np.ndarray, interval: float) -> tuple[float, float]:
    """Exponent and convergence estimate from the log growth factors of equal intervals."""
    k = len(logs)
    value = float(logs.sum() / (k * interval))
    second = float(logs[k // 2:].sum() / ((k - k // 2) * interval))
    nb = min(N_BLOCKS, k)
    blocks = np.array([b.sum() / (len(b) * interval) for b in np.array_split(logs, nb)])
    stderr = float(blocks.std(ddof=1) / math.sqrt(nb)) if nb > 1 else math.inf
    return value, max(stderr, abs(value - second))


def _is_zero(value: float, error: float, zero_tol: float) -> bool:
    return abs(value) <= max(ZERO_SIGMAS * error, zero_tol)


def _check_protocol(t_end: float, t_transient: float, interval: float) -> int:
    for name, v in (("t_end", t_end), ("t_transient", t_transient), ("interval", interval)):
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise ValueError(f"`{name}` must be a finite number, got {v!r}")
    if not interval > 0:
        raise ValueError(f"`interval` must be > 0, got {interval:g}")
    if t_transient < 0:
        raise ValueError(f"`t_transient` must be >= 0, got {t_transient:g}")
    kf = (t_end - t_transient) / interval
    if not math.isfinite(kf) or kf > MAX_RENORMALIZATIONS + 1:  # counted as a float first
        raise ValueError(f"the measured time `t_end` - `t_transient` = "
                         f"{t_end - t_transient:g} s holds {kf:.4g} renormalisation intervals of "
                         f"{interval:g} s; at most {MAX_RENORMALIZATIONS:,} are allowed "
                         f"({MAX_RENORMALIZATIONS * interval:.4g} s here)")
    k = int(round(kf))
    if k > MAX_RENORMALIZATIONS:
        raise ValueError(f"the measured time `t_end` - `t_transient` = "
                         f"{t_end - t_transient:g} s holds {k:,} renormalisation intervals of "
                         f"{interval:g} s; at most {MAX_RENORMALIZATIONS:,} are allowed "
                         f"({MAX_RENORMALIZATIONS * interval:.4g} s here)")
    if k < 2 * N_BLOCKS:
        raise ValueError(f"the measured time `t_end` - `t_transient` = "
                         f"{t_end - t_transient:g} s must hold at least {2 * N_BLOCKS} "
                         f"renormalisation intervals of {interval:g} s")
    return k


def _unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.standard_normal(n)
    return v / np.linalg.norm(v)


def _project_out(w: np.ndarray, X: np.ndarray | None) -> np.ndarray:
    """``w`` minus its orthogonal projection on the columns of ``X``."""
    if X is None or X.size == 0:
        return w
    coef, *_ = np.linalg.lstsq(X, w, rcond=None)
    return w - X @ coef


# ---------------------------------------------------------------------------------------------
def lyapunov_field(fun: Callable, jac: Callable, y0, *, t_end: float,
                   t0: float = 0.0, t_transient: float = 0.0, interval: float = 1.0,
                   rtol: float = 1e-9, atol: float = 1e-11, method: str = "DOP853",
                   neutral: Callable | None = None, seed: int = 0,
                   zero_tol: float = DEFAULT_ZERO_TOL) -> LyapunovResult:
    """Largest Lyapunov exponent of ``y' = fun(t, y)`` (Benettin, SciPy's ``solve_ivp``).

    ``jac(t, y)`` returns the ``(n, n)`` Jacobian. The state runs from ``(t0, y0)`` for
    ``t_transient``, then the tangent vector (a random unit vector from ``seed``) is
    renormalised every ``interval`` up to ``t0 + t_end``. ``neutral(t, y)``, if given, returns
    directions (columns) that are exact neutral directions of the flow (a symmetry generator,
    ``fun`` itself for an autonomous field): a second tangent vector with them projected out
    gives ``reduced``. Classification: ``chaotic``, ``neutral`` or ``stable``
    (:data:`CLASSES`), from ``reduced`` when there is one.
    """
    from scipy.integrate import solve_ivp

    y = np.atleast_1d(np.asarray(y0, dtype=float)).copy()
    if y.ndim != 1 or not np.all(np.isfinite(y)):
        raise ValueError("`y0` must be a 1-dimensional array of finite numbers")
    k = _check_protocol(t_end, t_transient, interval)
    n = len(y)
    ncol = 2 if neutral is not None else 1

    def aug(t, z):
        J = np.asarray(jac(t, z[:n]), dtype=float).reshape(n, n)
        out = np.empty_like(z)
        out[:n] = fun(t, z[:n])
        for c in range(ncol):
            out[n * (c + 1):n * (c + 2)] = J @ z[n * (c + 1):n * (c + 2)]
        return out

    t = float(t0)
    if t_transient > 0:
        sol = solve_ivp(fun, (t, t + t_transient), y, method=method, rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"the transient integration failed: {sol.message}")
        y, t = sol.y[:, -1].copy(), t + t_transient
    rng = np.random.default_rng(seed)
    z = np.concatenate([y] + [_unit(rng, n) for _ in range(ncol)])
    if neutral is not None:
        w = _project_out(z[2 * n:], np.atleast_2d(np.asarray(neutral(t, y), float).T).T)
        z[2 * n:] = w / np.linalg.norm(w)
    logs = np.empty((ncol, k))
    for j in range(k):
        sol = solve_ivp(aug, (t, t + interval), z, method=method, rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"the tangent integration failed at t = {t:g}: {sol.message}")
        z, t = sol.y[:, -1].copy(), t + interval
        if neutral is not None:
            X = np.asarray(neutral(t, z[:n]), dtype=float).reshape(n, -1)
            z[2 * n:] = _project_out(z[2 * n:], X)
        for c in range(ncol):
            seg = slice(n * (c + 1), n * (c + 2))
            g = float(np.linalg.norm(z[seg]))
            logs[c, j] = math.log(g)
            z[seg] /= g
    value, error = _estimate(logs[0], interval)
    reduced = reduced_error = None
    lead, lead_err = value, error
    if neutral is not None:
        reduced, reduced_error = _estimate(logs[1], interval)
        lead, lead_err = reduced, reduced_error
    if _is_zero(lead, lead_err, zero_tol):
        cls = "neutral"
    else:
        cls = "chaotic" if lead > 0 else "stable"
    return LyapunovResult(value, error, cls, reduced, reduced_error, None, None,
                          float(t_transient), float(t_end), float(interval), k)


# ---------------------------------------------------------------------------------------------
def largest_lyapunov(system: System, *, t_end: float = DEFAULT_LYAP_T_END,
                     t_transient: float | None = None, periods: int = 1,
                     start: np.ndarray | None = None, t0: float = 0.0,
                     rtol: float = DEFAULT_ORBIT_RTOL, atol: float = DEFAULT_ORBIT_ATOL,
                     seed: int = 0, zero_tol: float = DEFAULT_ZERO_TOL) -> LyapunovResult:
    """Largest Lyapunov exponent of a sleigh system, with and without the rotation direction.

    From the system's initial state (or the reduced state ``start`` at time ``t0``, e.g. the end
    of a run) the flow runs ``t_transient`` seconds (rounded to whole forcing periods; default:
    those nearest ``t_end / 4``, 0 when ``start`` is given), then two tangent vectors of the
    variational field (:func:`sleighsync.engine.variational.rhs_var`) are renormalised every
    ``periods`` forcing periods up to ``t0 + t_end``: one as it is (``value``), one with the
    rotation generator projected out (``reduced``, which classifies: ``chaotic`` if positive,
    ``quasi-periodic`` if zero, ``periodic`` if negative, or ``forced quasi-periodic`` for
    detuned sleighs; within the error estimate, :data:`CLASSES`). ``drift_per_period`` is the
    mean change of sleigh 1's heading per forcing period over the same time (the rotation number
    times 2 pi; for detuned forcing the period is that of the reference ``Omega``).
    """
    from ..engine.layout import R_SLEIGH, S_TH
    from ..engine.model import initial_state, n_state, pack_params
    from ..engine.variational import n_reduced, reduced_from_full
    from .floquet import _integrate, generators

    if isinstance(periods, bool) or not isinstance(periods, (int, np.integer)) or periods < 1:
        raise ValueError(f"`periods` must be an integer >= 1, got {periods!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"`seed` must be an integer >= 0, got {seed!r}")
    check_tolerances(rtol, atol)
    if not (isinstance(t0, (int, float, np.floating)) and math.isfinite(t0)):
        raise ValueError(f"`t0` must be a finite number, got {t0!r}")
    t0 = float(t0)
    n = system.n
    nr = n_reduced(n)
    T = system.period
    interval = periods * T
    if t_transient is None:
        t_transient = 0.0 if start is not None else round(t_end / 4 / T) * T
    k = _check_protocol(t_end, t_transient, interval)
    t_transient = float(round(t_transient / T) * T)  # the phase of the forcing is kept
    p = pack_params(system)
    if start is None:
        r = reduced_from_full(initial_state(system)[:n_state(n)], n)
    else:
        r = np.asarray(start, dtype=float).copy()
        if r.shape != (nr,) or not np.all(np.isfinite(r)):
            raise ValueError(f"`start` must be a reduced state of {nr} finite values")
    if t_transient > 0:
        r = _integrate(system, p, r, t0, [t0 + t_transient], rtol, atol,
                       f"the transient ({t_transient:.6g} s)")[0]
    rng = np.random.default_rng(seed)
    # on fixed ground the platform is held: its components stay out of the tangent vectors
    active = np.arange(R_SLEIGH, nr) if system.model == "fixed" else np.arange(nr)

    def unit() -> np.ndarray:
        v = np.zeros(nr)
        v[active] = _unit(rng, len(active))
        return v

    v = unit()
    w = _project_out(unit(), generators(system, r))
    w /= np.linalg.norm(w)
    th1 = R_SLEIGH + S_TH  # theta of sleigh 1 in the reduced state
    logs = np.empty((2, k))
    theta = np.empty(k + 1)
    theta[0] = r[th1]
    inv = np.empty((k, 3 * n - 1))  # rotation-invariant samples: u_i, omega_i, theta_i - theta_1
    t = t0 + t_transient
    y = np.concatenate([r, v, w])
    for j in range(k):
        y = _integrate(system, p, y, t, [t + interval], rtol, atol,
                       f"the tangent integration at t = {t:.6g} s")[0]
        t += interval
        r = y[:nr]
        theta[j + 1] = r[th1]
        inv[j] = _invariants(r, n)
        y[2 * nr:] = _project_out(y[2 * nr:], generators(system, r))
        for c in (1, 2):
            seg = slice(nr * c, nr * (c + 1))
            g = float(np.linalg.norm(y[seg]))
            logs[c - 1, j] = math.log(g)
            y[seg] /= g
    value, error = _estimate(logs[0], interval)
    reduced, reduced_error = _estimate(logs[1], interval)
    drift, drift_error = _estimate(np.diff(theta), float(periods))
    if _is_zero(reduced, reduced_error, zero_tol):
        cls = "quasi-periodic"
    elif reduced > 0:
        cls = "chaotic"
    else:
        cls = "forced quasi-periodic" if system.detuned else "periodic"
    return LyapunovResult(value, error, cls, reduced, reduced_error, drift, drift_error,
                          float(t_transient), float(t_end), float(interval), k,
                          _period_multiple(inv, periods, n - 1))


def _invariants(r: np.ndarray, n: int) -> np.ndarray:
    """Each sleigh's u and omega and the heading differences theta_i - theta_1 (wrapped): the
    reduced state's part that the rotation symmetry leaves alone."""
    from ..engine.layout import N_SLEIGH_R, R_SLEIGH, S_TH, S_U, S_W

    base = R_SLEIGH + N_SLEIGH_R * np.arange(n)
    th = r[base + S_TH]
    dth = np.angle(np.exp(1j * (th[1:] - th[0])))
    return np.concatenate([r[base + S_U], r[base + S_W], dth])


def _period_multiple(inv: np.ndarray, periods: int, n_angles: int) -> int | None:
    """The smallest ``m`` (a multiple of ``periods``, at most :data:`MAX_PERIOD_MULTIPLE`
    forcing periods) with ``inv`` (its last ``n_angles`` columns angles) repeating every
    ``m / periods`` samples over the second half of the run, or None."""
    half = inv[len(inv) // 2:]
    for m in range(1, MAX_PERIOD_MULTIPLE // periods + 1):
        if len(half) <= 2 * m:
            break
        d = half[m:] - half[:-m]
        if n_angles:
            d[:, -n_angles:] = np.angle(np.exp(1j * d[:, -n_angles:]))
        if float(np.max(np.abs(d))) <= REPEAT_TOL:
            return m * periods
    return None


def _row_exponent(args: tuple) -> LyapunovResult:
    """One row of :func:`lyapunov_of_rows` (top level, so worker processes can run it)."""
    system, start, t0, t_end, kw = args
    return largest_lyapunov(system, t_end=t_end, start=start, t0=t0, **kw)


def lyapunov_of_rows(result: Any, rows: Any = None, *, t_end: float = DEFAULT_LYAP_T_END,
                     workers: int = 1, progress: Callable[[int, int], None] | None = None,
                     **kw: Any):
    """Classify the rows of a batch whose steady-state certificate does not hold.

    ``result`` is an :class:`~sleighsync.engine.ensemble.EnsembleResult`; ``rows`` the row
    indices to examine (default: every row that ran to its end, ``status`` ok, but is not
    ``converged``, detuned rows included). Each row's run is continued from its final state at
    its ``t_reached`` through :func:`largest_lyapunov` (``t_end`` seconds more; ``t_transient``
    0 unless given in ``kw``), in ``workers`` processes (forked where the platform can);
    ``progress(done, total)`` is called as rows finish.
    Returns a DataFrame with ``row``, ``value``, ``error``, ``reduced``, ``reduced_error``,
    ``drift_per_period``, ``rotation_number``, ``classification`` and ``period_multiple`` (0:
    none found).
    """
    import pandas as pd

    from ..engine.model import n_state
    from ..engine.variational import reduced_from_full

    workers = check_workers(workers)  # before any process starts
    if progress is not None and not callable(progress):
        raise TypeError(f"`progress` must be a callable progress(done, total), got "
                        f"{type(progress).__name__}")
    if not hasattr(result, "systems") or not hasattr(result, "row"):
        raise TypeError(f"`result` must be an EnsembleResult, got {type(result).__name__}")
    if rows is None:
        rows = [k for k in range(len(result.systems))
                if (r := result.row(k))["status"] == "ok" and not r["converged"]]
    if isinstance(rows, (str, bytes, dict)) or not hasattr(rows, "__iter__"):
        raise TypeError(f"`rows` must be a sequence of row indices, got "
                        f"{type(rows).__name__}")
    rows = list(np.asarray(rows, dtype=object).ravel()) if isinstance(rows, np.ndarray) \
        else list(rows)
    bad_type = [k for k in rows if isinstance(k, (bool, np.bool_)) or
                not isinstance(k, (int, np.integer))]
    if bad_type:
        raise TypeError(f"`rows` must be integer row indices, got {bad_type[:5]!r}")
    rows = [int(k) for k in rows]
    bad = [k for k in rows if not 0 <= k < len(result.systems)]
    if bad:
        raise ValueError(f"`rows` must be row indices in [0, {len(result.systems)}), got "
                         f"{bad[:5]}")
    kw.setdefault("t_transient", 0.0)
    jobs = []
    for k in rows:
        row = result.row(k)
        if row["status"] != "ok":
            raise ValueError(f"`rows`: row {k} stopped early (status {row['status']!r})")
        s = result.systems[k]
        start = reduced_from_full(result.final[k][:n_state(s.n)], s.n)
        jobs.append((s, start, float(row["t_reached"]), t_end, kw))
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        results = []
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx) as pool:
            for r in pool.map(_row_exponent, jobs,
                              chunksize=max(1, min(16, len(jobs) // (8 * workers)))):
                results.append(r)
                if progress:
                    progress(len(results), len(jobs))
    else:
        results = []
        for j in jobs:
            results.append(_row_exponent(j))
            if progress:
                progress(len(results), len(jobs))
    out = []
    for k, res in zip(rows, results, strict=True):
        d = {"row": k}
        d.update({f: getattr(res, f) for f in ("value", "error", "reduced", "reduced_error",
                                               "drift_per_period", "classification")})
        d["rotation_number"] = res.rotation_number
        d["period_multiple"] = res.period_multiple or 0
        out.append(d)
    return pd.DataFrame(out, columns=["row", "value", "error", "reduced", "reduced_error",
                                      "drift_per_period", "classification",
                                      "rotation_number", "period_multiple"])
