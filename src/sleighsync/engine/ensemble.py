"""Many trajectories at once: compiled runners on a thread pool, summaries on the fly.

Each thread advances ``LANES`` trajectories side by side (one lane for batches smaller than
that); each trajectory has its own adaptive step and its own status; memory grows with the
number of trajectories, never with time (unless sampled trajectories are asked for). A
trajectory run alone and inside a batch takes exactly the same floating-point operations, so
its summary is bit-for-bit the same, whatever the batch, its lane or the thread count.
How and why: ``docs/performance.md``.
"""

from __future__ import annotations

import html
import math
import os
import sys
import threading
import warnings
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numba
import numpy as np

from ..angles import wrap_angle
from ..defaults import (  # noqa: F401 - the run defaults, re-exported
    DEFAULT_ATOL,
    DEFAULT_AVERAGE_PERIODS,
    DEFAULT_MAX_STEPS,
    DEFAULT_METHOD,
    DEFAULT_RTOL,
    DEFAULT_STEADY_TOL,
    DEFAULT_T_MAX,
)
from ..errors import (
    NotSteadyWarning,
    QualityWarning,
    RunError,
    RunFailedWarning,
    check_errors,
)
from ..metadata import input_columns, summary_dataset
from ..options import RunOptions
from ..params import System
from ..progress import as_progress
from ._runner import RUNNERS
from .layout import (
    GLOBAL_FIELDS,
    INT_FIELDS,
    N_GF,
    N_SF,
    SLEIGH_FIELDS,
    STATUS,
    Batch,
    Settings,
)
from .model import LANES, initial_state, n_state, pack_params
from .steady import SC_GEOMETRIC, STEADY_CLASSES
from .tableaux import TABLEAUX

if TYPE_CHECKING:  # pandas and xarray load when a table is asked for (a run needs neither)
    import pandas as pd
    import xarray as xr

# Quality: a balance law violated by more than this times max(rtol, atol) flags the run. The
# residuals are integration error accumulated over thousands of steps: on the 7,200 runs of
# the Fig. 5 sweep at the defaults the largest are 38 (momentum, relative), 0.7 (power,
# relative) and 1e-5 (constraint, m/s) times the tolerance; on random parameter sets up to a
# few hundred. Far beyond that the model is not solving its equations (m = 1e12: momentum off
# by 47 %; I = 1e-12: the contact points slip at 1.8e-4 m/s).
QUALITY_FACTORS = {"momentum": 1e4, "power": 1e4, "constraint": 1e3}
"""A run is flagged when a balance law's residual exceeds this many times ``max(rtol, atol)``:
momentum and power (relative residuals) 1e4, constraint (slip velocity, m/s) 1e3, far above
the largest seen on the Fig. 5 sweep at the defaults (38, 0.7 and 1e-5 times the tolerance)."""
BALANCED_MODELS = ("consistent", "fixed")  # the printed sets break the balances by design
"""The equation sets whose runs are held to the balance laws (the printed sets break them by
design: their quality is ``n/a``)."""

@dataclass
class _Group:
    """The rows of one (equation set, number of sleighs) group and their output arrays."""

    n: int
    Pm: np.ndarray
    Y0: np.ndarray
    t_avg: np.ndarray
    n_avg: np.ndarray
    traj: np.ndarray
    summ: np.ndarray
    final: np.ndarray
    status: np.ndarray


def chunk_count(n_rows: int, lanes: int, threads: int) -> int:
    """Chunks of a group: up to eight per thread, of at least 64 rows where there are enough.

    Fewer, larger chunks waste less: a chunk ends with idle lanes while its last rows finish,
    which costs most when a run until steady spends twenty times longer on one row than on
    its neighbours; dealing the rows out (:func:`_dealt`) keeps the chunks alike instead."""
    return max(1, min(-(-n_rows // lanes), max(threads, min(8 * threads, n_rows // 64))))


def _dealt(idx: list[int], n_chunks: int) -> list[int]:
    """``idx`` dealt out to ``n_chunks`` chunks in turn (row k to chunk k mod n_chunks), as one
    list in which each chunk is a contiguous slice."""
    return [idx[j] for c in range(n_chunks) for j in range(c, len(idx), n_chunks)]


COMPILING = ("compiling the engine once, about 20-30 s (`sleighsync warm` does it ahead, "
             "`make install` runs it)")
"""What a run says on stderr when its kernels are neither loaded nor in the on-disk cache."""
SAY_COMPILING = threading.local()
"""``SAY_COMPILING.off = True`` in a thread silences :data:`COMPILING` there (``sleighsync warm``
says what it compiles itself)."""


def _cached(run) -> bool:
    """Whether Numba's on-disk cache holds an index of runner ``run`` (a dispatcher)."""
    from ._jitcache import cache_dir

    prefix = f"_runner.{run.py_func.__name__}-"
    try:
        return any(f.startswith(prefix) and f.endswith(".nbi") for f in os.listdir(cache_dir()))
    except OSError:
        return False


def run_batch(groups, t_end, steady, steady_tol, rtol, atol, max_steps, tab, sample_t, threads,
              advance=None, note=None):
    """``run_lanes`` over contiguous chunks of every group's rows on ``threads`` Python threads
    (the kernel releases the GIL). All chunks of all groups (:func:`chunk_count`) are handed
    out as threads become free, so a slower core, a costlier stretch of rows or many small
    groups do not leave threads idle; :func:`run_ensemble` deals each group's rows out to the
    chunks in turn, so that neighbouring rows (a stretch of a sweep near a stability boundary,
    slow to settle) spread over all chunks. Rows are independent (no shared state), so any
    chunking and any order give the same numbers.

    Threads rather than a Numba ``prange``: the parallel wrapper made Numba generate the
    runner's machine code a second time, which doubled the cold start. ``advance(rows)`` is
    called from this (the calling) thread as each chunk finishes; ``note(text)``, before the
    start, when a runner may have to be compiled first.
    """
    jobs = []
    for g in groups:
        N = g.Pm.shape[0]
        lanes = LANES if N >= LANES else 1
        n_chunks = chunk_count(N, lanes, threads)
        jobs += [(g, RUNNERS[lanes], (N * c) // n_chunks, (N * (c + 1)) // n_chunks)
                 for c in range(n_chunks)]
    serial = len(jobs) == 1 or threads == 1

    opts = Settings(float(t_end), bool(steady), float(steady_tol), float(rtol), float(atol),
                    int(max_steps))

    def args(job):
        g, _, lo, hi = job
        return (Batch(g.Pm, g.Y0, int(g.n), g.t_avg, g.n_avg, sample_t, g.traj, g.summ, g.final,
                      g.status), lo, hi, opts, tab)

    waiting = {run for _, run, _, _ in jobs if not run.signatures}  # not loaded in this process
    if waiting:
        compiling = not all(_cached(run) for run in waiting)
        text = (COMPILING if compiling else
                "loading the compiled engine from its cache (about a second)")
        if note is not None:
            note(text)
        elif compiling and not getattr(SAY_COMPILING, "off", False):  # a wait of tens of
            # seconds says why, even with no progress shown
            print(f"sleighsync: {text}", file=sys.stderr, flush=True)

    def chunk(job):
        job[1](*args(job))

    if serial:
        for job in jobs:
            chunk(job)
            if advance is not None:
                advance(job[3] - job[2])
        return
    pool = ThreadPoolExecutor(max_workers=min(threads, len(jobs)))
    try:
        futures = {pool.submit(chunk, job): job for job in jobs}
        for f in as_completed(futures):
            f.result()
            if advance is not None:
                job = futures[f]
                advance(job[3] - job[2])
    except BaseException:
        # Ctrl-C or a failure: drop the chunks not started (the running ones cannot be
        # interrupted inside the kernel and finish in the background) instead of running them
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


# ---------------------------------------------------------------------------------------------
@dataclass
class EnsembleResult:
    """Raw arrays of a batch; :meth:`table` gives one row per trajectory.

    ``t_end`` is the run length (the longest one when ``steady``); each row's averaging window
    and end are in its summary (``average_window_start``, ``t_reached``).
    """

    systems: list[System]
    summary: np.ndarray  # (ntraj, N_SF n_max + N_GF)
    status: np.ndarray  # (ntraj,)
    final: np.ndarray  # (ntraj, n_state(n_max))
    sample_t: np.ndarray
    traj: np.ndarray | None  # (ntraj, nsamp, n_state(n_max)) or None
    t_end: float
    t_avg: np.ndarray  # the window starts the runs were given (steady runs may move theirs)
    method: str
    rtol: float
    atol: float
    average_periods: np.ndarray | int = DEFAULT_AVERAGE_PERIODS  # per row
    steady: bool = False
    steady_tol: float = DEFAULT_STEADY_TOL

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
        cls = int(d["steady_class"])
        if d["status"] != "ok" or sysk.detuned:
            # detuned: the certificate compares states one reference period apart, which
            # says nothing when the forcing has no common period
            d["steady_state"] = "failed" if d["status"] != "ok" else APERIODIC
            for key in ("steady_residual", "decay_rate", "drift_per_period"):
                d[key] = math.nan
        else:
            d["steady_state"] = STEADY_CLASSES[cls]
        d["converged"] = bool(d["status"] == "ok" and cls == SC_GEOMETRIC
                              and d["steady_residual"] <= self.steady_tol)
        d["quality"] = quality(d, sysk.model, max(self.rtol, self.atol))
        d["average_periods"] = int(np.broadcast_to(self.average_periods, len(self.systems))[k])
        return d

    def table(self, inputs: bool = True) -> pd.DataFrame:
        """One row per trajectory: the inputs that vary over the batch (``dphi``, the initial
        headings ``theta0_i`` and every parameter that differs between the systems,
        :func:`sleighsync.metadata.input_columns`), then the summary fields."""
        import pandas as pd

        tab = pd.DataFrame([self.row(k) for k in range(len(self.systems))])
        if not inputs:
            return tab
        cols = input_columns(self.systems)
        return pd.concat([cols, tab.drop(columns=[c for c in cols if c in tab])], axis=1)

    def to_xarray(self) -> xr.Dataset:
        """The table as a Dataset whose coordinates are the varied inputs: an N-d grid when the
        runs form one (``.sel(dphi=...)``), else a ``run`` dimension; per-sleigh fields along
        ``sleigh``; CF units and names."""
        cols = input_columns(self.systems)
        ds = summary_dataset(self.table(), list(cols.columns),
                             max(s.n for s in self.systems))
        ds.attrs.update(method=self.method, rtol=self.rtol, atol=self.atol, t_end=self.t_end,
                        steady=int(self.steady),
                        steady_tol=self.steady_tol)
        return ds

    def __repr__(self) -> str:
        f = self.flags()
        return (f"<EnsembleResult: {len(self.systems)} runs of {self.t_end:g} s"
                f"{' (until steady)' if self.steady else ''}; failed {f['failed']}, "
                f"quality flags {f['quality']}, not converged {f['not converged']}>")

    def _repr_html_(self) -> str:
        return f"<p>{html.escape(repr(self))}</p>" + self.table().head(10).to_html()

    def flags(self) -> dict[str, int]:
        """How many rows failed, have a quality flag, and did not settle."""
        out = {"failed": 0, "quality": 0, "not converged": 0}
        for k in range(len(self.systems)):  # one row at a time: no list of every row's dict
            r = self.row(k)
            out["failed"] += r["status"] != "ok"
            out["quality"] += r["quality"] not in ("ok", "n/a")
            out["not converged"] += (r["status"] == "ok" and not r["converged"]
                                     and r["steady_state"] != APERIODIC)
        return out


APERIODIC = "aperiodic forcing"
"""``steady_state`` of a row whose sleighs are detuned: no certificate applies."""


def quality(row: dict, model: str, tol: float) -> str:
    """``ok``, the failed balance checks (``momentum``, ``power``, ``constraint``, joined by
    ``+``), or ``n/a`` (a failed run, or the printed equation sets, which break the balance laws
    by design: docs/model.md)."""
    if row["status"] != "ok" or model not in BALANCED_MODELS:
        return "n/a"
    bad = [name for name, key in (("momentum", "res_momentum"), ("power", "res_power"),
                                  ("constraint", "res_constraint"))
           if row[key] == row[key] and row[key] > QUALITY_FACTORS[name] * tol]  # NaN: no check
    return "+".join(bad) if bad else "ok"


def report_flags(res: EnsembleResult, errors: str, what: str = "runs") -> None:
    """Warn (or raise, with ``errors="raise"``) about failed, flagged and unsettled rows."""
    if errors == "ignore":
        return
    f = res.flags()
    n = len(res.systems)
    messages = []
    if f["failed"]:
        messages.append((RunFailedWarning, f"{f['failed']} of {n} {what} stopped early (status "
                         "not ok): no averages for them"))
    if f["quality"]:
        messages.append((QualityWarning, f"{f['quality']} of {n} {what} violate their balance "
                         "laws beyond the thresholds (column `quality`): do not trust them"))
    if f["not converged"]:
        how = "raise t_max" if res.steady else "run until steady (steady=True) or longer"
        messages.append((NotSteadyWarning, f"{f['not converged']} of {n} {what} had not "
                         f"settled to steady_tol = {res.steady_tol:g} m/s (column `converged`):"
                         f" {how}"))
    for cls, text in messages:
        if errors == "raise":
            raise RunError(text)
        warnings.warn(text, cls, stacklevel=3)


def average_periods_for(system: System, t_end: float, average_periods: int | None) -> int:
    """The window of a run: ``average_periods`` if given, else as many whole forcing periods
    as fit in the second half of the run, at most ``DEFAULT_AVERAGE_PERIODS`` (30: the paper's
    protocol), at least one."""
    if average_periods is not None:
        return average_periods
    if t_end < system.period * (1 - 1e-12):
        raise ValueError(f"`t_end` = {t_end:g} s is shorter than one forcing period "
                         f"({system.period:.6g} s), the shortest averaging window; allowed: "
                         f"`t_end` >= {system.period:.6g} s")
    fit = int(math.floor(0.5 * t_end / system.period * (1 + 1e-12)))
    return max(1, min(DEFAULT_AVERAGE_PERIODS, fit))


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


def _sample_times(sample_interval, sample_times, t_run: float, ntraj: int, nsd: int):
    """The sample times of a batch: every ``sample_interval`` from 0, or ``sample_times``."""
    if sample_interval is not None and sample_times is not None:
        raise ValueError("give either `sample_interval` or `sample_times`, not both")
    if sample_interval is not None:
        if isinstance(sample_interval, bool) or not isinstance(sample_interval, (int, float)) \
                or not math.isfinite(sample_interval) or sample_interval <= 0:
            raise ValueError(f"`sample_interval` must be a number > 0, got {sample_interval!r}")
        q = t_run / sample_interval + 1e-9  # a float, maybe inf: counted before any int
        nsamp = math.floor(q) + 1.0 if math.isfinite(q) else q
    elif sample_times is not None:
        try:
            st = np.asarray(sample_times, dtype=float)
        except (TypeError, ValueError):
            raise ValueError("`sample_times` must be a 1-d array of times [s]") from None
        if st.ndim != 1 or not np.all(np.isfinite(st)) or np.any(np.diff(st) < 0) \
                or (st.size and (st[0] < 0 or st[-1] > t_run)):
            raise ValueError(f"`sample_times` must be a 1-d array of finite, non-decreasing "
                             f"times in [0, {t_run:g}] s")
        nsamp = st.size
    else:
        return np.zeros(0)
    check_sample_count(nsamp, ntraj, nsd)
    if sample_times is not None:
        return st
    # clipped: arange(n) * dt can overshoot t_run by an ulp and lose the last sample
    return np.minimum(np.arange(int(nsamp)) * float(sample_interval), float(t_run))


MAX_SAMPLE_VALUES = 2e8
"""Most sampled values a batch may keep (1.6 GB of float64): samples x trajectories x state."""


def check_sample_count(nsamp: float, ntraj: int, nsd: int,
                       advice: str = "fewer samples (a larger `sample_interval`) or a shorter "
                                     "run") -> None:
    """Refuse ``nsamp`` samples per trajectory of ``ntraj`` trajectories of ``nsd`` state values
    above :data:`MAX_SAMPLE_VALUES`, before any is allocated (``nsamp`` may be a float beyond
    any int, e.g. ``t_end = 1e300`` sampled every 0.05 s)."""
    if nsamp * ntraj * nsd > MAX_SAMPLE_VALUES:
        count = f"{nsamp:,.0f}" if nsamp < 1e15 else \
            f"about {nsamp:.3g}" if math.isfinite(nsamp) else "more than 1e308"
        raise ValueError(
            f"{count} samples per trajectory ({ntraj} trajectories) are more than "
            f"{MAX_SAMPLE_VALUES:.0e} values; allowed: {advice}")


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
    t_end: float | None = None,
    *,
    average_periods: int | None = None,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    method: str = DEFAULT_METHOD,
    max_steps: int = DEFAULT_MAX_STEPS,
    sample_interval: float | None = None,
    sample_times=None,
    steady: bool = False,
    steady_tol: float = DEFAULT_STEADY_TOL,
    t_max: float = DEFAULT_T_MAX,
    threads: int | None = None,
    errors: str = "warn",
    progress: Any = False,
    options: RunOptions | None = None,
) -> EnsembleResult:
    """Integrate every system in ``systems``; one summary row each.

    Parameters
    ----------
    systems : sequence of System
        :class:`System` objects; they may differ in any parameter, the number of sleighs and the
        equation set.
    t_end : float or None, default 1000
        Duration of every run [s] (``None``: 1000, the paper's); not used with ``steady``.
    average_periods : int or None, default 30
        Averages are taken over the last this-many whole forcing periods; ``None``: 30 (the
        paper's protocol), or as many as fit in the second half of a shorter run (each row's
        ``average_window_start`` says where its window began).
    rtol : float, default 1e-8
        Relative tolerance.
    atol : float, default 1e-8
        Absolute tolerance.
    method : str, default "dop853"
        The Runge-Kutta pair: ``"dop853"`` or ``"dopri5"``.
    max_steps : int, default 2000000
        A run stops (status ``too many steps``) after this many accepted steps.
    sample_interval : float or None, default None
        Keep sampled trajectories (dense output, which never changes a step) every this many
        seconds from 0.
    sample_times : array_like or None, default None
        Keep samples at these times instead (1-d, non-decreasing, like ``solve_ivp``'s
        ``t_eval``).
    steady : bool, default False
        Run until steady: each trajectory goes on until the certificate of its last
        ``average_periods`` periods says that their mean speeds are within ``steady_tol`` of
        their limits, then stops (``converged``), or until ``t_max`` (then ``converged`` is
        False). Every row carries the certificate either way (``steady_residual``,
        ``converged``, ``steady_state``, ``decay_rate``, ``drift_per_period``).
    steady_tol : float, default 1e-8
        [m/s] the bound on ``|ubar_window - ubar_limit|`` for ``converged``.
    t_max : float, default 20000
        [s] the longest run with ``steady``.
    threads : int or None, default None
        Number of threads (``None``: all cores, or ``NUMBA_NUM_THREADS``).
    progress : bool, Progress or callable, default False
        ``True``: a progress bar of the runs (``tqdm.auto`` in a notebook), and a line when the
        first run of a process waits for the engine to load or compile; or a
        :class:`~sleighsync.progress.Progress`, or a ``callable(done, total)``.
    errors : str, default "warn"
        ``"warn"``: one warning (:mod:`sleighsync.errors`) per kind of problem in the
        batch: rows that stopped early, rows with a quality flag, rows that had not settled;
        ``"raise"``: :class:`~sleighsync.errors.RunError` instead; ``"ignore"``: nothing (the
        columns ``status``, ``quality`` and ``converged`` still say it).
    options : RunOptions or None, default None
        The run options as one validated :class:`~sleighsync.options.RunOptions`, instead of
        ``t_end``, ``average_periods``, ``rtol``, ``atol``, ``method``, ``max_steps``,
        ``steady``, ``steady_tol``, ``t_max`` and ``threads`` (which must then keep their
        defaults).
    """
    check_errors(errors)
    opts = RunOptions.of_call(options, t_end=t_end, average_periods=average_periods, rtol=rtol,
                              atol=atol, method=method, max_steps=max_steps, steady=steady,
                              steady_tol=steady_tol, t_max=t_max, threads=threads)
    if numba.config.DISABLE_JIT:  # (the vector intrinsics have no pure-Python form)
        raise ValueError("the engine needs its compiled kernels: unset NUMBA_DISABLE_JIT")
    systems = check_systems(systems)
    if not systems:
        raise ValueError("`systems` must hold at least one System")
    if opts.steady:
        for s in systems:
            s.require_periodic_forcing("`steady` (run until the certificate holds)")
    steady, steady_tol, rtol, atol = opts.steady, opts.steady_tol, opts.rtol, opts.atol
    method, max_steps, average_periods = opts.method, opts.max_steps, opts.average_periods
    t_run = opts.run_length
    name = "t_max" if steady else "t_end"
    tab = TABLEAUX[method]
    n_max = max(s.n for s in systems)
    ntraj = len(systems)
    try:
        periods = [average_periods_for(s, t_run, average_periods) for s in systems]
        t_avg = np.array([average_window_start(s, t_run, na)  # (validates it)
                          for s, na in zip(systems, periods, strict=True)])
        n_avg = np.array(periods, dtype=np.int64)
    except ValueError as exc:
        raise ValueError(str(exc).replace("`t_end`", f"`{name}`")) from None
    sample_t = _sample_times(sample_interval, sample_times, float(t_run), ntraj,
                             n_state(n_max))
    nsd = n_state(n_max)
    traj = np.full((ntraj, len(sample_t), nsd), np.nan)
    summ = np.full((ntraj, N_SF * n_max + N_GF), np.nan)
    final = np.full((ntraj, nsd), np.nan)
    status = np.zeros(ntraj, dtype=np.int64)
    # lanes share the equation set and the number of sleighs: one batch per such group
    groups: dict[tuple[str, int], list[int]] = {}
    for k, s in enumerate(systems):
        groups.setdefault((s.model, s.n), []).append(k)
    threads = opts.threads if opts.threads is not None else default_threads()
    threads = min(threads, max(numba.config.NUMBA_NUM_THREADS, 1))  # at most the cores
    parts = []
    for (_, n), idx in groups.items():
        m = len(idx)
        # the slices run_batch cuts hold every n_chunks-th row: neighbours spread out
        n_chunks = chunk_count(m, LANES if m >= LANES else 1, threads)
        idx = _dealt(idx, n_chunks)
        ns = n_state(n)
        parts.append((idx, _Group(
            n, np.stack([pack_params(systems[k]) for k in idx]),
            np.stack([initial_state(systems[k]) for k in idx]), t_avg[idx], n_avg[idx],
            np.full((m, len(sample_t), ns), np.nan), np.full((m, N_SF * n + N_GF), np.nan),
            np.full((m, ns), np.nan), np.zeros(m, dtype=np.int64))))
    prog = as_progress(progress, "trajectories", "runs")
    if prog is not None:
        prog.start(ntraj)
    try:
        run_batch([g for _, g in parts], float(t_run), bool(steady), float(steady_tol),
                  float(rtol), float(atol), int(max_steps), tab, sample_t, threads,
                  advance=None if prog is None else prog.advance,
                  note=None if prog is None else prog.note)
    finally:
        if prog is not None and progress is True:  # (a caller's Progress is theirs to close)
            prog.close()
    for idx, g in parts:
        ns = n_state(g.n)
        traj[idx, :, :ns] = g.traj
        summ[idx, : N_SF * g.n + N_GF] = g.summ
        final[idx, :ns] = g.final
        status[idx] = g.status
    res = EnsembleResult(systems, summ, status, final, sample_t,
                         traj if len(sample_t) else None, float(t_run), t_avg, method,
                         float(rtol), float(atol), n_avg, bool(steady), float(steady_tol))
    report_flags(res, errors)
    return res


def default_threads() -> int:
    """Threads the engine uses by default: ``NUMBA_NUM_THREADS`` if set, else every core."""
    return int(os.environ.get("NUMBA_NUM_THREADS", numba.config.NUMBA_NUM_THREADS))
