"""The front door: ``simulate(system)`` -> summary + sampled trajectory (xarray).

Light to import (``import sleighsync`` imports it): the engine, pandas and xarray are imported
when a run is made, not before.
"""

from __future__ import annotations

import html
import math
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .defaults import (
    DEFAULT_ATOL,
    DEFAULT_MAX_STEPS,
    DEFAULT_METHOD,
    DEFAULT_RTOL,
    DEFAULT_SAMPLE_INTERVAL,
    DEFAULT_STEADY_TOL,
    DEFAULT_T_MAX,
)
from .engine.layout import (
    N_SLEIGH_Y,
    S_TH,
    S_U,
    S_W,
    S_X,
    S_Y,
    SLEIGH_FIELDS,
    Y_SLEIGH,
    Y_X,
    Y_XD,
    Y_Y,
    Y_YD,
)
from .errors import SymmetricStartWarning, check_errors
from .options import RunOptions
from .params import System, symmetric_start

if TYPE_CHECKING:
    import xarray as xr

    from .engine.ensemble import EnsembleResult


@dataclass(frozen=True)
class Summary:
    """Per-sleigh period averages and the run's invariant residuals.

    ``ubar``, ``omegabar``, ``thetabar``: averages over the last ``average_periods`` whole forcing
    periods (the window ``average_window``; ``None`` for a run that stopped early, which has no
    averages: ``t_reached`` says where it stopped), from quadrature states (``thetabar`` of the
    continuous, unwrapped heading).
    ``heading_difference``: ``thetabar_2 - thetabar_1`` wrapped to (-pi, pi] (``None`` for one
    sleigh). ``platform_amplitude``: max |(X, Y)| over the same window. ``residuals``: momentum
    (relative to the momentum scale, ``None`` on fixed ground), power (relative to the energy
    scale) and constraint (largest slip velocity of a contact point, m/s).

    ``quality``: ``ok``, or the balance laws the run violates beyond the documented thresholds
    (``momentum``, ``power``, ``constraint``: ``engine.ensemble.QUALITY_FACTORS`` times the
    tolerance), or ``n/a`` (a failed run, or the printed equation sets, which break the
    balances by design).

    The steady-state certificate (:mod:`sleighsync.engine.steady`): ``steady_residual`` bounds
    how far the window's ``ubar`` still is from its limit [m/s] (``None`` if it could not be
    computed), ``converged`` whether that is within ``steady_tol``, ``steady_state`` one of
    ``geometric`` (a geometric approach, or the noise floor: the residual applies), ``no
    decay`` (quasi-periodic or chaotic motion, or a decay too slow to measure), ``too short``,
    ``failed``; ``decay_rate`` the fitted rate per forcing period (the slowest Floquet
    multiplier's modulus; ``None`` when the approach was too fast to see) and
    ``drift_per_period`` the rotation of the headings per forcing period [rad] (0 for locked
    headings; then ``thetabar`` depends on where the window sits, ``drift_per_period / T`` is
    the drift rate).
    """

    ubar: tuple[float, ...]
    omegabar: tuple[float, ...]
    thetabar: tuple[float, ...]
    u2bar: tuple[float, ...]
    omega2bar: tuple[float, ...]
    umin: tuple[float, ...]
    umax: tuple[float, ...]
    heading_difference: float | None
    platform_amplitude: float
    residuals: dict[str, float | None]
    residuals_abs: dict[str, float | None]
    status: str
    t_end: float
    average_window: tuple[float, float] | None
    average_periods: int
    t_reached: float
    n_steps: int
    n_rejected: int
    n_fev: int
    model: str
    quality: str = "n/a"
    converged: bool = False
    steady_residual: float | None = None
    steady_state: str = "too short"
    decay_rate: float | None = None
    drift_per_period: float | None = None
    symmetric_start: str | None = None
    params: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_row(cls, row: dict, system: System, t_end: float) -> Summary:
        """The summary of one run from its row of the ensemble table.

        Parameters
        ----------
        row
            The run's row (:meth:`~sleighsync.engine.ensemble.EnsembleResult.row`): per-sleigh
            columns ``NAME_i`` (1-based), residuals ``res_*``, status and certificate columns.
        system
            The system that was run (gives ``n``, the model, the parameters and whether
            it starts on an invariant set).
        t_end
            The run's requested duration [s].
        """
        n = system.n

        def per(name: str) -> tuple[float, ...]:
            return tuple(row[f"{name}_{i + 1}"] for i in range(n))

        def opt(v: float) -> float | None:
            return None if v is None or (isinstance(v, float) and math.isnan(v)) else v

        return cls(
            **{name: per(name) for name in SLEIGH_FIELDS},
            heading_difference=row.get("heading_difference"),
            platform_amplitude=row["platform_amplitude"],
            residuals={"momentum": opt(row["res_momentum"]), "power": opt(row["res_power"]),
                       "constraint": opt(row["res_constraint"])},
            residuals_abs={"momentum": opt(row["res_momentum_abs"]),
                           "power": opt(row["res_power_abs"]),
                           "constraint": opt(row["res_constraint"])},
            status=row["status"], t_end=t_end,
            average_window=((row["average_window_start"], row["t_reached"])
                            if row["status"] == "ok" else None),
            average_periods=int(row["average_periods"]), t_reached=row["t_reached"],
            n_steps=row["n_steps"], n_rejected=row["n_rejected"], n_fev=row["n_fev"],
            model=system.model, quality=row["quality"], converged=bool(row["converged"]),
            steady_residual=opt(row["steady_residual"]), steady_state=row["steady_state"],
            decay_rate=opt(row["decay_rate"]), drift_per_period=opt(row["drift_per_period"]),
            symmetric_start=symmetric_start(system), params=system.to_dict(),
        )

    def __repr__(self) -> str:
        if self.status != "ok":
            return (f"<Summary: {self.model}, stopped at t = {self.t_reached:g} s "
                    f"({self.status}): no averages>")
        ub = ", ".join(f"{u:.6g}" for u in self.ubar)
        hd = ("" if self.heading_difference is None
              else f", heading difference {self.heading_difference:.4f} rad")
        res = "n/a" if self.steady_residual is None else f"{self.steady_residual:.2g} m/s"
        conv = "converged" if self.converged else "NOT converged"
        return (f"<Summary: {self.model}, ubar = ({ub}) m/s{hd}, platform amplitude "
                f"{self.platform_amplitude:.3g} m, quality {self.quality}, {conv} "
                f"(residual {res})>")

    def _repr_html_(self) -> str:
        rows = [("status", self.status), ("window", "n/a" if self.average_window is None else
                                          f"[{self.average_window[0]:.6g}, "
                                          f"{self.average_window[1]:.6g}] s "
                                          f"({self.average_periods} periods)")]
        rows += [(f"ubar_{i + 1}", f"{u:.10g} m/s") for i, u in enumerate(self.ubar)]
        if self.heading_difference is not None:
            rows.append(("heading difference", f"{self.heading_difference:.10g} rad"))
        rows += [("platform amplitude", f"{self.platform_amplitude:.6g} m"),
                 ("quality", self.quality), ("converged", str(self.converged)),
                 ("steady residual", f"{self.steady_residual} m/s")]
        body = "".join(f"<tr><th style='text-align:left'>{html.escape(k)}</th>"
                       f"<td>{html.escape(str(v))}</td></tr>" for k, v in rows)
        return f"<table>{body}</table>"

    @property
    def collective(self) -> Any:
        """The collective measures of the run (:class:`sleighsync.swarm.Collective`: R1, R2,
        heading clusters, the formation, the drifting sleighs), or None for one sleigh or a run
        without averages."""
        if self.status != "ok" or len(self.ubar) < 2:
            return None
        from .swarm.collective import measure

        return measure(self.thetabar, self.ubar, self.omegabar, self.platform_amplitude)

    def to_dict(self) -> dict[str, Any]:
        """Every field as plain data (tuples become lists), for JSON
        (``sleighsync simulate --json``), and ``collective``: the collective measures as one
        object (sleighs numbered from 1), or None."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        c = self.collective
        d["collective"] = None if c is None else c.to_dict()
        return d


@dataclass(frozen=True)
class SimulationResult:
    """What :func:`simulate` returns: the system, its summary and its sampled trajectory.

    ``system``: the :class:`~sleighsync.params.System` that was run. ``summary``: the
    :class:`Summary` (period averages, residuals, status, steady-state certificate).
    ``trajectory``: an xarray Dataset of the samples (``None`` when none were asked for:
    ``sample_interval=None`` without ``sample_times`` or ``sample="stroboscopic"``) with
    dimensions ``time`` [s] and ``sleigh`` (1-based): the platform's ``X``, ``Y`` [m] and
    ``Xdot``, ``Ydot`` [m/s]; per sleigh ``u`` [m/s], ``omega`` [rad/s], ``theta`` [rad,
    unwrapped], ``x``, ``y`` [m, absolute centre of mass], the torque ``tau`` [N m] and the
    sleigh's parameters; units and long names as attributes (``TRAJECTORY_META``), the run's
    settings and status as global attributes. A run that stopped early has samples up to the stop
    only.
    """

    system: System
    summary: Summary
    trajectory: xr.Dataset | None

    def __repr__(self) -> str:
        tr = self.trajectory
        if tr is None or tr.sizes.get("time", 0) == 0:
            samples = "no trajectory"
        else:
            t = tr["time"].values
            samples = f"trajectory of {len(t)} samples over [{t[0]:.6g}, {t[-1]:.6g}] s"
        return (f"<SimulationResult: {self.system.n} sleigh(s), dphi = {self.system.dphi:.6g} "
                f"rad; {samples}; {self.summary!r}>")

    def _repr_html_(self) -> str:
        head = html.escape(f"{self.system.model} equations, {self.system.n} sleigh(s), "
                           f"dphi = {self.system.dphi:.6g} rad")
        parts = [f"<p><b>SimulationResult</b>: {head}</p>", self.summary._repr_html_()]
        if self.trajectory is not None:
            parts.append(self.trajectory._repr_html_())
        return "".join(parts)


def trajectory_dataset(res: EnsembleResult, k: int) -> xr.Dataset:
    """The sampled trajectory ``k`` of an ensemble as an xarray Dataset."""
    system = res.systems[k]
    import xarray as xr

    from .metadata import CONVENTIONS, cf_attrs, scalar_attrs, sleigh_variables

    n = system.n
    tr = res.traj[k]
    t = res.sample_t
    good = np.isfinite(tr[:, Y_X])  # samples beyond a failure stay NaN: drop them
    tr = tr[good]
    t = t[good]
    sl = np.arange(1, n + 1)

    def per(j: int) -> np.ndarray:
        return np.stack([tr[:, Y_SLEIGH + N_SLEIGH_Y * i + j] for i in range(n)], axis=1)

    phi = np.array(system.sleigh_values("phi"))
    B = np.array(system.sleigh_values("B"))
    Om = np.array(system.Omegas)  # each sleigh's forcing frequency (all Omega unless detuned)
    tau = B[None, :] * np.sin(Om[None, :] * t[:, None] + phi[None, :])
    ds = xr.Dataset(
        {
            "X": ("time", tr[:, Y_X]), "Y": ("time", tr[:, Y_Y]),
            "Xdot": ("time", tr[:, Y_XD]), "Ydot": ("time", tr[:, Y_YD]),
            "u": (("time", "sleigh"), per(S_U)), "omega": (("time", "sleigh"), per(S_W)),
            "theta": (("time", "sleigh"), per(S_TH)), "x": (("time", "sleigh"), per(S_X)),
            "y": (("time", "sleigh"), per(S_Y)), "tau": (("time", "sleigh"), tau),
            **sleigh_variables(system),  # the per-sleigh parameters, along `sleigh`
        },
        coords={"time": ("time", t), "sleigh": sl},
    )
    for name, (unit, text) in TRAJECTORY_META.items():
        ds[name].attrs.update(cf_attrs(name, text, unit))
    ds["sleigh"].attrs.update(cf_attrs("sleigh", "sleigh number (1-based)", "1"))
    row = res.row(k)
    ds.attrs.update(
        Conventions=CONVENTIONS, title=f"sleighsync trajectory ({system.model} equations)",
        source=f"sleighsync {_version()}", **scalar_attrs(system), method=res.method,
        rtol=res.rtol, atol=res.atol, t_end=res.t_end,
        average_window_start=float(row["average_window_start"]),
        average_periods=int(row["average_periods"]),
        status=row["status"],  # "ok", or why the run stopped early at t_reached
        t_reached=row["t_reached"], n_steps=row["n_steps"], quality=row["quality"],
        converged=int(row["converged"]))
    if n >= 2 and row["status"] == "ok":  # the collective measures, as scalar attributes
        from .swarm.collective import of_row

        c = of_row(row, n)
        ds.attrs.update({f"collective_{k}": float(v) for k, v in c.scalars().items()})
        ds.attrs["collective_cluster_sizes"] = "+".join(map(str, c.cluster_sizes))  # "2+1"
    return ds


TRAJECTORY_META = {
    "time": ("s", "time"),
    "X": ("m", "platform displacement along x"), "Y": ("m", "platform displacement along y"),
    "Xdot": ("m s-1", "platform velocity along x"), "Ydot": ("m s-1", "platform velocity along y"),
    "u": ("m s-1", "forward speed of the knife edge relative to the platform"),
    "omega": ("rad s-1", "yaw rate"), "theta": ("rad", "heading (continuous, unwrapped)"),
    "x": ("m", "absolute x of the sleigh's centre of mass"),
    "y": ("m", "absolute y of the sleigh's centre of mass"),
    "tau": ("N m", "rotor torque B sin(Omega t + phi)"),
}
"""Units (UDUNITS) and long names of the trajectory's variables."""


def _version() -> str:
    from . import __version__

    return __version__


def simulate(
    system: System,
    t_end: float | None = None,
    *,
    average_periods: int | None = None,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    method: str = DEFAULT_METHOD,
    max_steps: int = DEFAULT_MAX_STEPS,
    sample_interval: float | None = DEFAULT_SAMPLE_INTERVAL,
    sample: str = "interval",
    sample_times=None,
    steady: bool = False,
    steady_tol: float = DEFAULT_STEADY_TOL,
    t_max: float = DEFAULT_T_MAX,
    errors: str = "warn",
    progress: Any = False,
    options: RunOptions | None = None,
) -> SimulationResult:
    """Integrate one system and summarise it.

    Parameters
    ----------
    system : System
        A :class:`~sleighsync.params.System` (see :func:`~sleighsync.params.build_system`).
    t_end : float or None, default 1000
        Duration [s] (``None``: 1000, the paper's); not used with ``steady``.
    average_periods : int or None, default 30
        Averages over the last this-many whole forcing periods (``None``: 30, or as many as
        fit in the second half of a shorter run; the summary says which).
    rtol : float, default 1e-8
        Relative tolerance; with the default ``atol`` and ``method`` it gives ubar to 3e-10 or
        better in the paper's 1000 s runs (``docs/performance.md``).
    atol : float, default 1e-8
        Absolute tolerance.
    method : str, default "dop853"
        The Runge-Kutta pair: ``"dop853"`` or ``"dopri5"``.
    max_steps : int, default 2000000
        The run stops (status ``too many steps``) after this many accepted steps.
    sample_interval : float or None, default 0.05
        Interval of the sampled trajectory [s] (dense output; it never changes the steps).
        ``None``: no trajectory.
    sample : str, default "interval"
        ``"interval"`` (every ``sample_interval`` seconds) or ``"stroboscopic"``: the state once
        per forcing period, at ``t = k T`` (forcing phase 0), the stroboscopic map.
    sample_times : array_like or None, default None
        Sample at these times instead (1-d, non-decreasing; ``solve_ivp``'s ``t_eval``).
    steady : bool, default False
        Run until steady: until the certificate says the window's ``ubar`` is within
        ``steady_tol`` of its limit, or until ``t_max`` (then ``converged`` is False); see
        :func:`~sleighsync.run_ensemble`.
    steady_tol : float, default 1e-8
        The certificate's tolerance of a run until steady [m/s].
    t_max : float, default 20000
        The longest run until steady [s].
    errors : str, default "warn"
        ``"warn"``: a :class:`~sleighsync.errors.SleighsyncWarning` when the run
        stopped early, has a quality flag or had not settled; ``"raise"``: raise
        :class:`~sleighsync.errors.RunError` instead; ``"ignore"``: neither.
    progress : bool, default False
        ``True``: say when the run waits for the engine to load or compile (the first run of a
        process), and show the run as a one-step bar (in a notebook, a ``tqdm.auto`` bar); see
        :func:`~sleighsync.run_ensemble`.
    options : RunOptions or None, default None
        The run options as one :class:`~sleighsync.options.RunOptions` instead of ``t_end``,
        ``average_periods``, ``rtol``, ``atol``, ``method``, ``max_steps``, ``steady``,
        ``steady_tol`` and ``t_max`` (which must then keep their defaults).

    Returns
    -------
    SimulationResult
        ``.summary`` (:class:`Summary`) and ``.trajectory`` (xarray Dataset or ``None``).
    """
    from .engine.ensemble import check_sample_count, report_flags, run_ensemble
    from .engine.model import n_state

    check_errors(errors)
    if not isinstance(system, System):
        raise TypeError(f"`system` must be a System, got {type(system).__name__}")
    if sample not in ("interval", "stroboscopic"):
        raise ValueError(f"`sample` must be 'interval' or 'stroboscopic', got {sample!r}")
    opts = RunOptions.of_call(options, t_end=t_end, average_periods=average_periods, rtol=rtol,
                              atol=atol, method=method, max_steps=max_steps, steady=steady,
                              steady_tol=steady_tol, t_max=t_max).replace(threads=1)
    t_run = opts.run_length
    if sample_times is not None:
        sample_interval = None
    elif sample == "stroboscopic":
        system.require_periodic_forcing("`sample` = 'stroboscopic' (once per forcing period)")
        q = t_run / system.period * (1 + 1e-12)  # periods: t_end = 1e300 gives 1.6e299
        check_sample_count(math.floor(q) + 1.0 if math.isfinite(q) else q, 1,
                           n_state(system.n), "a shorter `t_end` (one sample per forcing "
                                              "period)")
        k = math.floor(q)
        sample_times = np.minimum(np.arange(k + 1) * system.period, float(t_run))
        sample_interval = None
    res = run_ensemble([system], sample_interval=sample_interval, sample_times=sample_times,
                       errors="ignore", progress=progress, options=opts)
    report_flags(res, errors, what="run")
    summary = Summary.from_row(res.row(0), system, float(res.t_end))
    if summary.symmetric_start and errors != "ignore":
        warnings.warn(f"the run starts on an invariant set: {summary.symmetric_start}; give "
                      "other theta0 to see the generic motion", SymmetricStartWarning,
                      stacklevel=2)
    traj = trajectory_dataset(res, 0) if res.traj is not None else None
    return SimulationResult(system, summary, traj)
