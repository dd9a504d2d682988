"""Many trajectories at once: compiled runners on a thread pool, summaries on the fly.

Each thread advances ``LANES`` trajectories side by side (one lane for batches smaller than
that); each trajectory has its own adaptive step and its own status; memory grows with the
number of trajectories, never with time (unless sampled trajectories are asked for). A
trajectory run alone and inside a batch takes exactly the same floating-point operations, so
its summary is bit-for-bit the same, whatever the batch, its lane or the thread count.
How and why: ``docs/performance.md``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numba
import numpy as np
import pandas as pd

from ..angles import wrap_angle
from ..params import System
from ._runner import RUNNERS
from .layout import GLOBAL_FIELDS, INT_FIELDS, N_GF, N_SF, SLEIGH_FIELDS, STATUS
from .model import LANES, initial_state, n_state, pack_params
from .tableaux import TABLEAUX

DEFAULT_METHOD = "dop853"
DEFAULT_RTOL = 1e-8
DEFAULT_ATOL = 1e-8
DEFAULT_MAX_STEPS = 2_000_000
DEFAULT_AVERAGE_PERIODS = 30

@dataclass
class _Group:
    """The rows of one (equation set, number of sleighs) group and their output arrays."""

    n: int
    Pm: np.ndarray
    Y0: np.ndarray
    t_avg: np.ndarray
    traj: np.ndarray
    summ: np.ndarray
    final: np.ndarray
    status: np.ndarray


def run_batch(groups, t_end, rtol, atol, max_steps, tab, sample_t, threads):
    """``run_lanes`` over contiguous chunks of every group's rows on ``threads`` Python threads
    (the kernel releases the GIL). A group gets up to eight chunks per thread, of at least 64
    rows where there are enough; all chunks of all groups are handed out as threads become
    free, so a slower core, a costlier stretch of rows or many small groups do not leave
    threads idle. Rows are independent (no shared state), so any chunking gives the same
    numbers.

    Threads rather than a Numba ``prange``: the parallel wrapper made Numba generate the
    runner's machine code a second time, which doubled the cold start.
    """
    jobs = []
    for g in groups:
        N = g.Pm.shape[0]
        lanes = LANES if N >= LANES else 1
        n_chunks = max(1, min(-(-N // lanes), max(threads, min(8 * threads, N // 64))))
        jobs += [(g, RUNNERS[lanes], (N * c) // n_chunks, (N * (c + 1)) // n_chunks)
                 for c in range(n_chunks)]

    def chunk(job):
        g, run, lo, hi = job
        run(g.Pm, g.Y0, g.n, lo, hi, t_end, g.t_avg, rtol, atol, max_steps, tab, sample_t,
            g.traj, g.summ, g.final, g.status)

    if len(jobs) == 1 or threads == 1:
        for job in jobs:
            chunk(job)
        return
    pool = ThreadPoolExecutor(max_workers=min(threads, len(jobs)))
    try:
        for f in [pool.submit(chunk, job) for job in jobs]:
            f.result()
    except BaseException:
        # Ctrl-C or a failure: drop the chunks not started (the running ones cannot be
        # interrupted inside the kernel and finish in the background) instead of running them
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


# ---------------------------------------------------------------------------------------------
@dataclass
class EnsembleResult:
    """Raw arrays of a batch; :meth:`table` gives one row per trajectory."""

    systems: list[System]
    summary: np.ndarray  # (ntraj, N_SF n_max + N_GF)
    status: np.ndarray  # (ntraj,)
    final: np.ndarray  # (ntraj, n_state(n_max))
    sample_t: np.ndarray
    traj: np.ndarray | None  # (ntraj, nsamp, n_state(n_max)) or None
    t_end: float
    t_avg: np.ndarray
    method: str
    rtol: float
    atol: float

    def row(self, k: int) -> dict:
        """Summary of trajectory ``k`` as a flat dict (per-sleigh fields with 1-based suffixes)."""
        sysk = self.systems[k]
        n = sysk.n
        s = self.summary[k]
        d: dict = {"n_sleighs": n, "model": sysk.model, "status": STATUS[int(self.status[k])]}
        for i in range(n):
            for f, name in enumerate(SLEIGH_FIELDS):
                d[f"{name}_{i + 1}"] = float(s[N_SF * i + f])
        for f, name in enumerate(GLOBAL_FIELDS):
            v = float(s[N_SF * n + f])
            d[name] = int(v) if name in INT_FIELDS else v
        if n >= 2:
            d["heading_difference"] = wrap_angle(d["thetabar_2"] - d["thetabar_1"])
        if d["status"] != "ok":  # a run that stopped early has no averages or residuals
            for key in list(d):
                if key.rsplit("_", 1)[0] in SLEIGH_FIELDS or key.startswith("res_") \
                        or key in ("platform_amplitude", "heading_difference"):
                    d[key] = math.nan
        if sysk.model == "fixed":  # the ground takes up momentum: no balance to check
            d["res_momentum"] = math.nan
            d["res_momentum_abs"] = math.nan
        d["average_window_start"] = float(self.t_avg[k])
        return d

    def table(self) -> pd.DataFrame:
        return pd.DataFrame([self.row(k) for k in range(len(self.systems))])


def average_window_start(system: System, t_end: float, average_periods: int) -> float:
    """Start of the last ``average_periods`` whole forcing periods before ``t_end``."""
    if isinstance(average_periods, bool) or int(average_periods) != average_periods \
            or average_periods < 1:
        raise ValueError(f"`average_periods` must be an integer >= 1, got {average_periods!r}")
    t_avg = t_end - average_periods * system.period
    if t_avg < -1e-12 * t_end:
        most = int(t_end // system.period)
        need = f"`t_end` >= {average_periods * system.period:.6g} s"
        allowed = (f"at most {most} period{'s' if most > 1 else ''}, or {need}" if most >= 1
                   else need)
        raise ValueError(
            f"`average_periods` = {average_periods} periods of {system.period:.6g} s do not fit "
            f"in `t_end` = {t_end:g} s; allowed: {allowed}"
        )
    return max(t_avg, 0.0)


def check_run_options(t_end, rtol, atol, method, max_steps) -> None:
    for name, v in (("t_end", t_end), ("rtol", rtol), ("atol", atol)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"`{name}` must be a finite number > 0, got {v!r}")
    if t_end <= 0:
        raise ValueError(f"`t_end` must be > 0, got {t_end:g}")
    if rtol <= 0 or rtol >= 1:
        raise ValueError(f"`rtol` must be in (0, 1), got {rtol:g}")
    if atol <= 0:
        raise ValueError(f"`atol` must be > 0, got {atol:g}")
    if method not in TABLEAUX:
        raise ValueError(f"`method` must be one of {', '.join(TABLEAUX)}; got {method!r}")
    if isinstance(max_steps, bool) or int(max_steps) != max_steps or max_steps < 1:
        raise ValueError(f"`max_steps` must be an integer >= 1, got {max_steps!r}")


def check_systems(systems: object) -> list[System]:
    """``systems`` as a list, or a ``TypeError`` naming the first entry that is not a System."""
    what = "`systems` must be a sequence of System objects"
    if isinstance(systems, System):
        raise TypeError(f"{what}, got one System; pass [system]")
    if isinstance(systems, (str, bytes)):
        raise TypeError(f"{what}, got {type(systems).__name__}")
    try:
        out = list(systems)  # type: ignore[call-overload]
    except TypeError:
        raise TypeError(f"{what}, got {type(systems).__name__}") from None
    for i, s in enumerate(out):
        if not isinstance(s, System):
            raise TypeError(f"`systems[{i}]` must be a System, got {type(s).__name__}")
    return out


def run_ensemble(
    systems: Sequence[System],
    t_end: float = 1000.0,
    *,
    average_periods: int = DEFAULT_AVERAGE_PERIODS,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    method: str = DEFAULT_METHOD,
    max_steps: int = DEFAULT_MAX_STEPS,
    sample_interval: float | None = None,
    threads: int | None = None,
) -> EnsembleResult:
    """Integrate every system in ``systems``; one summary row each.

    Parameters
    ----------
    systems
        :class:`System` objects; they may differ in any parameter, the number of sleighs and the
        equation set.
    t_end
        Duration of every run [s].
    average_periods
        Averages are taken over the last this-many whole forcing periods.
    rtol, atol, method, max_steps
        Integrator options (``method`` one of ``dopri5``, ``dop853``).
    sample_interval
        Keep sampled trajectories at this interval [s] (dense output); ``None`` keeps none.
    threads
        Number of threads (default: all cores, or ``NUMBA_NUM_THREADS``).
    """
    systems = check_systems(systems)
    if not systems:
        raise ValueError("`systems` must hold at least one System")
    check_run_options(t_end, rtol, atol, method, max_steps)
    tab = TABLEAUX[method]
    n_max = max(s.n for s in systems)
    ntraj = len(systems)
    t_avg = np.array([average_window_start(s, t_end, average_periods) for s in systems])
    if sample_interval is not None:
        if not (isinstance(sample_interval, (int, float)) and math.isfinite(sample_interval)
                and sample_interval > 0):
            raise ValueError(f"`sample_interval` must be a number > 0, got {sample_interval!r}")
        nsamp = int(math.floor(t_end / sample_interval + 1e-9)) + 1
        if nsamp * ntraj * n_state(n_max) > 2e8:  # 1.6 GB of float64 samples
            raise ValueError(
                f"`sample_interval` = {sample_interval:g} s gives {nsamp:,} samples per "
                f"trajectory ({ntraj} trajectories): more than 2e8 values; allowed: a larger "
                "interval or a shorter run")
        # clipped: arange(n) * dt can overshoot t_end by an ulp and lose the last sample
        sample_t = np.minimum(np.arange(nsamp) * float(sample_interval), float(t_end))
    else:
        sample_t = np.zeros(0)
    nsd = n_state(n_max)
    traj = np.full((ntraj, len(sample_t), nsd), np.nan)
    summ = np.full((ntraj, N_SF * n_max + N_GF), np.nan)
    final = np.full((ntraj, nsd), np.nan)
    status = np.zeros(ntraj, dtype=np.int64)
    # lanes share the equation set and the number of sleighs: one batch per such group
    groups: dict[tuple[str, int], list[int]] = {}
    for k, s in enumerate(systems):
        groups.setdefault((s.model, s.n), []).append(k)
    if threads is None:
        threads = default_threads()
    if isinstance(threads, bool) or int(threads) != threads or threads < 1:
        raise ValueError(f"`threads` must be an integer >= 1, got {threads!r}")
    threads = min(int(threads), max(numba.config.NUMBA_NUM_THREADS, 1))  # at most the cores
    parts = []
    for (_, n), idx in groups.items():
        m = len(idx)
        ns = n_state(n)
        parts.append((idx, _Group(
            n, np.stack([pack_params(systems[k]) for k in idx]),
            np.stack([initial_state(systems[k]) for k in idx]), t_avg[idx],
            np.full((m, len(sample_t), ns), np.nan), np.full((m, N_SF * n + N_GF), np.nan),
            np.full((m, ns), np.nan), np.zeros(m, dtype=np.int64))))
    run_batch([g for _, g in parts], float(t_end), float(rtol), float(atol), int(max_steps),
              tab, sample_t, threads)
    for idx, g in parts:
        ns = n_state(g.n)
        traj[idx, :, :ns] = g.traj
        summ[idx, : N_SF * g.n + N_GF] = g.summ
        final[idx, :ns] = g.final
        status[idx] = g.status
    return EnsembleResult(systems, summ, status, final, sample_t,
                          traj if len(sample_t) else None, float(t_end), t_avg, method,
                          float(rtol), float(atol))


def default_threads() -> int:
    """Threads the engine uses by default: ``NUMBA_NUM_THREADS`` if set, else every core."""
    return int(os.environ.get("NUMBA_NUM_THREADS", numba.config.NUMBA_NUM_THREADS))
