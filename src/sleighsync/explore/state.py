"""The explorer's inputs and computations, without any user interface.

Every control of the page is a field here. A field's text goes through the parameter
declarations the CLI uses (:data:`sleighsync.params.ALL_PARAMS`,
:func:`~sleighsync.expressions.parse_number`: expressions in ``pi`` are parsed, never
evaluated), and a bad value raises ``ValueError`` with one line naming the field and what is
allowed. Work is bounded by the limits below: a request
beyond them is refused with a message instead of being run.

The computations (:func:`compute_run`, :func:`compute_fig5`, :func:`compute_orbit`) are pure
functions of an :class:`Inputs` and return plain arrays for the views; the app runs them in
background threads (:mod:`.worker`).
"""

from __future__ import annotations

import math
import shlex
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from fractions import Fraction
from typing import Any

import numpy as np
import xarray as xr

from ..angles import wrap_angle
from ..animate.geometry import SceneGeometry
from ..engine.ensemble import APERIODIC, average_periods_for, run_ensemble
from ..engine.layout import ST_MAX_STEPS, STATUS
from ..options import RunOptions
from ..params import (
    ALL_PARAMS,
    MODELS,
    PLATFORM_PARAMS,
    SLEIGH_PARAMS,
    System,
    build_system,
    default_theta0,
)
from ..simulate import trajectory_dataset
from ..stability.basins import CLASSES, classify_row
from ..swarm.collective import Collective, of_row
from .worker import Superseded

# ---------------------------------------------------------------------------------------------
# limits: what one request may cost (docs/explore.md lists them)
MAX_SLEIGHS = 6
"""The most sleighs the page simulates."""
MAX_T_END = 5000.0  # s: a 5000 s run of six sleighs took 0.16-0.20 s (2 shared cores)
"""The longest run the page makes [s] (six sleighs for 5000 s took 0.16-0.20 s on 2 shared
cores)."""
MAX_FIG5_ROWS = 1000  # trajectories in one Fig. 5 panel
"""The most trajectories in one Fig. 5 panel."""
MAX_RUN_STEPS = 1_000_000
"""The most integrator steps of one run (the page's run, and the orbit's first guess): about
1.4 s for two sleighs on an idle core (0.7 million steps a second at beta = 1e4), 2.5 times
that for six sleighs.
Refused before the run when :func:`estimate_steps` says more; the engine gets it as
``max_steps``, so a run that needs more after all stops there with a status."""
MAX_FIG5_STEPS = 6_000_000
"""The most integrator steps of one Fig. 5 panel (all of its runs): about 4-9 s on two cores.
Each run gets ``MAX_FIG5_STEPS // rows`` as its ``max_steps``."""
FIG5_COARSE = (36, 4)  # (dphi values, initial-heading draws): computed on every change
"""The Fig. 5 panel computed on every change: (values of dphi, initial-heading draws)."""
FIG5_FINE = (120, 8)  # on request
"""The finer Fig. 5 panel computed on request: (values of dphi, initial-heading draws)."""
FIG5_SEED = 1  # the draws of examples/fig5.toml
"""The seed of the Fig. 5 panel's initial-heading draws (that of the ``fig5`` example spec)."""
SCENE_WINDOW = 20.0  # s: the scene animates the last this-many seconds of the run
"""How much of the end of the run the scene animates [s]."""
FRAME_DT = 0.1  # s of simulation per frame: 10 frames a second in real time (see FRAME_MS)
"""Simulated time per frame of the scene [s]; the page plays it in real time (10 frames a
second)."""
RUN_SAMPLES = 2000  # samples over the whole run for the time plots (the window has its own)
WINDOW_SAMPLES_PER_PERIOD = 64

PLATFORM_REST = 1e-9  # m: far above the integrator's round-off (1e-15 m at dphi = 0), far
# below any motion the scene can show
"""Platform displacement [m] below which the page shows the platform as at rest: an amplitude
smaller than this is round-off, not motion."""

PER_SLEIGH = ("B", "m", "c", "c_r", "dOmega")
"""The per-sleigh parameters the page controls: one value (every sleigh) or one per sleigh."""

LABELS = {"dphi": "Δφ", "B": "B", "m": "m", "c": "c", "c_r": "c_r", "dOmega": "dΩ",
          "beta": "β", "Omega": "Ω", "K": "K", "M": "M", "n_sleighs": "sleighs",
          "theta0": "initial headings", "model": "equation set", "t_end": "t_end"}


def angle_text(v: float) -> str:
    """An angle as typed: ``pi``, ``3*pi/4``, ``-pi/2`` for simple fractions of pi (a
    denominator up to 12), else the number to 10 digits;
    :func:`~sleighsync.expressions.parse_number` reads it back."""
    f = Fraction(v / math.pi).limit_denominator(12)
    if abs(float(f) * math.pi - v) > 1e-12 * max(1.0, abs(v)):
        return f"{v:.10g}"
    if f == 0:
        return "0"
    num = {1: "", -1: "-"}.get(f.numerator, f"{f.numerator}*")
    return f"{num}pi" + (f"/{f.denominator}" if f.denominator != 1 else "")


def _theta_default(i: int) -> float:
    """Initial heading of sleigh ``i`` (0-based) when the page adds a sleigh: 0.5, 2.5, ...
    wrapped, a generic (not symmetric) set that starts with the paper's pair."""
    return default_theta0(i + 1)[i]


@dataclass(frozen=True)
class Inputs:
    """Validated values of every control, and the texts they were typed as.

    ``texts`` keeps what was typed (``"pi/2"``), for the equivalent command line; ``extra``
    carries parameters the page has no control for (given on the command line) unchanged.
    """

    dphi: float = math.pi
    B: tuple[float, ...] = (1.0,)
    m: tuple[float, ...] = (1.0,)
    c: tuple[float, ...] = (1.0,)
    c_r: tuple[float, ...] = (1.0,)
    dOmega: tuple[float, ...] = (0.0,)  # noqa: N815 - Omega is the paper's symbol
    freq_name: str = "beta"  # "beta" or "Omega": which one the frequency field sets
    freq: float = 1.0
    K: float = 1.0
    M: float = 1.0
    n_sleighs: int = 2
    theta0: tuple[float, ...] = (0.5, 2.5)
    model: str = "consistent"
    t_end: float = 1000.0
    extra: Mapping[str, Any] = field(default_factory=dict)
    texts: Mapping[str, str] = field(default_factory=dict)

    def text(self, name: str) -> str:
        """The text of field ``name`` as typed, or the value written plainly."""
        if name in self.texts:
            return self.texts[name]
        v = getattr(self, "freq" if name in ("beta", "Omega") else name)
        if name == "dphi":
            return angle_text(v)
        if isinstance(v, tuple):
            return ", ".join(f"{x:g}" for x in v)
        return v if isinstance(v, str) else f"{v:g}"

    def system(self) -> System:
        """The :class:`System` of these inputs (``ValueError`` for a bad combination)."""
        params: dict[str, Any] = dict(self.extra)
        for name in PER_SLEIGH:
            v = getattr(self, name)
            params[name] = list(v) if len(v) > 1 else v[0]
        params["theta0"] = list(self.theta0)
        params[self.freq_name] = self.freq
        params["K"], params["M"] = self.K, self.M
        return build_system(n_sleighs=self.n_sleighs, model=self.model, dphi=self.dphi,
                            **params)

    def average_periods(self, system: System) -> int:
        """The window ``simulate`` would use: 30 periods, or as many whole periods as fit in
        the second half of a shorter run."""
        if self.t_end < system.period * (1 - 1e-12):
            raise ValueError(f"`t_end` must be at least one forcing period ({system.period:.4g} "
                             f"s), got {self.t_end:g}")
        return average_periods_for(system, self.t_end, None)


# ---------------------------------------------------------------------------------------------
# the work of a run, in integrator steps
STEPS_PER_PERIOD = 4.0
"""Steps the engine takes per period of an oscillation that sets its step (the forcing or the
platform): measured 2.3-5.7 per forcing period for beta = 10 ... 1e4 (dop853 at its default
tolerances)."""
STEPS_PER_DECAY = 0.4
"""Steps per damping time (``m/c``, ``(I + m b^2)/c_r``) once the damping is stiff: the
explicit method's stability bound, measured 0.38 per ``m/c`` at c = 1e3 and 1e4."""
STEPS_PER_TURN = 4.0
"""Steps per torque time ``sqrt((I + m b^2)/|B|)`` (the time the torque takes to turn the
sleigh about its contact point by a radian): measured 3.4-5.6 for B = 1e2 ... 1e6."""


def time_scales(system: System) -> dict[str, float]:
    """The system's fast time scales [s] that set the integrator's step: the forcing period
    ``2 pi / Omega`` (the fastest sleigh's, when detuned), the platform's period
    ``2 pi / sqrt(2K/M)``, the damping times ``m/c`` and ``(I + m b^2)/c_r`` and the torque
    time ``sqrt((I + m b^2)/|B|)`` of the sleigh where each is shortest (a scale that is
    infinite, e.g. no damping, is left out)."""
    out: dict[str, float] = {}
    omega = max(abs(w) for w in system.Omegas)
    if omega > 0:
        out["the forcing period 2π/Ω"] = 2 * math.pi / omega
    p = system.platform
    if p.K > 0:
        out["the platform period 2π/√(2K/M)"] = 2 * math.pi / math.sqrt(2 * p.K / p.M)
    s = system.sleighs
    for name, values in (
            ("the damping time m/c", [x.m / x.c for x in s if x.c > 0]),
            ("the damping time (I + m b²)/c_r", [(x.I + x.m * x.b ** 2) / x.c_r
                                                 for x in s if x.c_r > 0]),
            ("the torque time √((I + m b²)/|B|)", [math.sqrt((x.I + x.m * x.b ** 2) / abs(x.B))
                                                   for x in s if x.B != 0])):
        if values:
            out[name] = min(values)
    return out


def estimate_steps(system: System, t_end: float) -> tuple[float, str, float]:
    """The integrator steps a run of ``t_end`` seconds takes, estimated from the system's
    :func:`time_scales` (within a factor of about 3 of the engine's count), and the fastest
    time scale (its name and value [s]).

    Steps per simulated second are the sum over the time scales of their steps per second
    (:data:`STEPS_PER_PERIOD`, :data:`STEPS_PER_DECAY`, :data:`STEPS_PER_TURN` over the
    scale): the fastest one dominates, the others add where several are close."""
    scales = time_scales(system)
    per = {name: (STEPS_PER_PERIOD if "period" in name else
                  STEPS_PER_DECAY if "damping" in name else STEPS_PER_TURN)
           for name in scales}
    rate = sum(per[k] / v for k, v in scales.items())
    fastest = min(scales, key=scales.get) if scales else "none"
    return t_end * rate, fastest, scales.get(fastest, math.inf)


def check_steps(system: System, t_end: float, *, runs: int = 1, limit: int | None = None,
                what: str = "a run") -> float:
    """Refuse ``runs`` runs of ``t_end`` seconds whose :func:`estimate_steps` exceed ``limit``
    steps in all (default :data:`MAX_RUN_STEPS`): one line with the estimate, the bound, the
    fastest time scale and the longest ``t_end`` allowed. Returns the estimate."""
    limit = MAX_RUN_STEPS if limit is None else limit
    steps, fastest, scale = estimate_steps(system, t_end)
    if runs * steps > limit:
        longest = limit / (runs * steps) * t_end
        many = f"{runs} runs of " if runs > 1 else ""
        raise ValueError(
            f"{what} ({many}`t_end` {t_end:g} s) needs about {runs * steps:.2g} integrator "
            f"steps, more than the explorer's bound of {limit:,} (the fastest time scale is "
            f"{fastest} = {scale:.3g} s); allowed: `t_end` <= {longest:.3g} s here, or "
            "`sleighsync simulate`/`sweep`, which have no such bound")
    return steps


def _number_list(name: str, text: Any, n: int, per: str) -> tuple[float, ...]:
    """One value or ``n`` values (comma-separated) checked against parameter ``per``."""
    p = ALL_PARAMS[per]
    items = [s.strip() for s in str(text).split(",")]
    if len(items) not in (1, n):
        raise ValueError(f"`{name}` takes one value or one per sleigh ({n}), got {len(items)} "
                         "values")
    return tuple(replace(p, name=name).check(v, f"[{i + 1}]" if len(items) > 1 else "")
                 for i, v in enumerate(items))


def parse_field(name: str, text: Any, inputs: Inputs) -> Any:
    """The value of field ``name`` from its text, checked; ``ValueError`` (one line) if bad.

    ``inputs`` gives the context a field needs (the number of sleighs for per-sleigh fields).
    """
    n = inputs.n_sleighs
    if name == "dphi":
        return replace(ALL_PARAMS["phi"], name="dphi").check(text)
    if name in PER_SLEIGH:
        return _number_list(name, text, n, name)
    if name == "theta0":
        v = _number_list(name, text, n, "theta0")
        return v * n if len(v) == 1 else v
    if name in ("beta", "Omega", "K", "M"):
        return ALL_PARAMS[name].check(text)
    if name == "n_sleighs":
        try:
            k = int(str(text).strip())
        except ValueError:
            k = None
        if k is None or not 1 <= k <= MAX_SLEIGHS:
            raise ValueError(f"`n_sleighs` must be an integer from 1 to {MAX_SLEIGHS}, got "
                             f"{text!r}")
        return k
    if name == "model":
        if text not in MODELS:
            raise ValueError(f"`model` must be one of {', '.join(MODELS)}; got {text!r}")
        return text
    if name == "t_end":
        v = replace(ALL_PARAMS["Omega"], name="t_end").check(text)  # a finite number > 0
        if v > MAX_T_END:
            raise ValueError(f"`t_end` must be at most {MAX_T_END:g} s in the explorer (a "
                             f"bound on the work of one change), got {v:g}; longer runs: "
                             "`sleighsync simulate`")
        return v
    raise ValueError(f"unknown field `{name}`")


def with_field(inputs: Inputs, name: str, text: Any) -> Inputs:
    """``inputs`` with field ``name`` set from ``text`` (checked), and the system checked."""
    value = parse_field(name, text, inputs)
    texts = dict(inputs.texts)
    texts[name] = str(text).strip()
    changes: dict[str, Any] = {}
    if name in ("beta", "Omega"):
        changes = {"freq_name": name, "freq": value}
        texts.pop("Omega" if name == "beta" else "beta", None)
    elif name == "n_sleighs":
        # keep the typed headings, drop or add sleighs' (one per sleigh), and per-sleigh
        # lists that no longer fit become their first value
        th = list(inputs.theta0[:value]) + [_theta_default(i)
                                             for i in range(len(inputs.theta0), value)]
        changes = {"n_sleighs": value, "theta0": tuple(th)}
        texts["theta0"] = ", ".join(f"{x:g}" for x in th)
        for p in PER_SLEIGH:
            if len(getattr(inputs, p)) not in (1, value):
                changes[p] = getattr(inputs, p)[:1]
                texts[p] = f"{changes[p][0]:g}"
    else:
        changes = {name: value}
    new = replace(inputs, texts=texts, **changes)
    # a bad combination (K = 0 with beta, a t_end shorter than a period, a run of too many
    # steps) is refused here
    system = new.system()
    new.average_periods(system)
    check_steps(system, new.t_end)
    return new


def inputs_from_system(system: System, t_end: float = 1000.0) -> Inputs:
    """The inputs showing ``system`` (as built from the command line)."""
    n = system.n
    phi = system.sleigh_values("phi")
    dphi = system.dphi
    if any(abs(phi[i] - i * dphi) > 1e-12 * max(1.0, abs(phi[i])) for i in range(n)):
        raise ValueError("the explorer sets phi = (0, dphi, 2 dphi, ...): give --dphi, not "
                         "--param phi=...")
    if n > MAX_SLEIGHS:
        raise ValueError(f"--n-sleighs must be at most {MAX_SLEIGHS} in the explorer, got {n}")

    def per(name: str) -> tuple[float, ...]:
        v = system.sleigh_values(name)
        return v[:1] if len(set(v)) == 1 else v

    extra: dict[str, Any] = {}
    for name in SLEIGH_PARAMS:
        if name not in (*PER_SLEIGH, "phi", "theta0"):
            v = system.sleigh_values(name)
            if any(x != SLEIGH_PARAMS[name].default for x in v):
                extra[name] = list(v) if len(set(v)) > 1 else v[0]
    for name in PLATFORM_PARAMS:
        if name not in ("K", "M") and getattr(system.platform, name) != 0.0:
            extra[name] = getattr(system.platform, name)
    freq_name = "Omega" if system.forcing.Omega is not None else "beta"
    freq = system.forcing.Omega if freq_name == "Omega" else system.forcing.beta
    inputs = Inputs(dphi=dphi if n > 1 else 0.0, B=per("B"), m=per("m"), c=per("c"),
                    c_r=per("c_r"), dOmega=per("dOmega"), freq_name=freq_name, freq=float(freq),
                    K=system.platform.K, M=system.platform.M, n_sleighs=n,
                    theta0=system.sleigh_values("theta0"), model=system.model,
                    t_end=float(parse_field("t_end", t_end, Inputs())), extra=extra)
    check_steps(inputs.system(), inputs.t_end)
    return inputs


# ---------------------------------------------------------------------------------------------
# the equivalent command line and sweep spec
def _exact(x: float) -> str:
    """``x`` as the shortest text that reads back as the same double (``repr``): the copied
    command must give the page's numbers bit for bit."""
    return repr(float(x))


def cli_command(inputs: Inputs) -> str:
    """The ``sleighsync simulate`` command that runs the page's current system."""
    q = shlex.quote
    parts = ["sleighsync", "simulate"]
    if inputs.model != "consistent":
        parts += ["--model", inputs.model]
    parts += ["--n-sleighs", str(inputs.n_sleighs)]
    if inputs.n_sleighs > 1:
        parts += ["--dphi", q(inputs.text("dphi"))]
    parts += ["--theta0", *[q(_exact(x)) for x in inputs.theta0]]
    for name in PER_SLEIGH:
        if getattr(inputs, name) != (SLEIGH_PARAMS[name].default,):
            values = ",".join(_exact(x) for x in getattr(inputs, name))
            parts += ["--param", q(f"{name}={values}")]
    for name in ("K", "M"):
        if getattr(inputs, name) != 1.0:
            parts += ["--param", q(f"{name}={inputs.text(name)}")]
    if inputs.freq_name == "Omega" or inputs.freq != 1.0:
        parts += ["--param", q(f"{inputs.freq_name}={inputs.text(inputs.freq_name)}")]
    for name, v in inputs.extra.items():
        text = ",".join(_exact(x) for x in v) if isinstance(v, list) else _exact(v)
        parts += ["--param", q(f"{name}={text}")]
    parts += ["--t-end", f"{inputs.t_end:g}"]  # the window follows simulate's own default
    return " ".join(parts)


def fig5_spec(inputs: Inputs, n_dphi: int, n_draws: int, seed: int = FIG5_SEED):
    """The sweep behind the Fig. 5 panel: the page's system over ``n_dphi`` values of dphi in
    [0, 2 pi) times ``n_draws`` random initial headings (``sleighsync sweep`` runs it)."""
    from ..sweep.spec import GridAxis, RandomAxis, SweepSpec, SystemSpec

    system = inputs.system()
    params: dict[str, Any] = dict(inputs.extra)
    for name in PER_SLEIGH:
        v = getattr(inputs, name)
        params[name] = list(v) if len(v) > 1 else v[0]
    params["K"], params["M"] = inputs.K, inputs.M
    params[inputs.freq_name] = inputs.freq
    return SweepSpec(
        system=SystemSpec(n_sleighs=inputs.n_sleighs, model=inputs.model, t_end=inputs.t_end,
                          average_periods=inputs.average_periods(system), params=params),
        axes=(GridAxis("dphi", start=0.0, stop="2*pi", num=n_dphi, endpoint=False),
              RandomAxis("theta0", uniform=(0.0, "2*pi"), samples=n_draws, seed=seed)),
        combine="product")


# ---------------------------------------------------------------------------------------------
# one run
@dataclass(frozen=True)
class RunView:
    """What the views show of one run: the summary row, the readout, the curves, the scene."""

    inputs: Inputs
    system: System
    row: dict
    relation: str  # CLASSES of stability.basins, or "single"
    average_periods: int
    t: np.ndarray  # sample times over the whole run
    u: np.ndarray  # (nsamp, n)
    omega: np.ndarray
    theta: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    window: tuple[float, float]  # the averaging window
    scene: SceneGeometry
    seconds: float  # wall time of the computation

    def in_window(self) -> np.ndarray:
        """Which samples lie in the averaging window (``t >= window[0]``, to 1e-9 s): a boolean mask
        over ``t``."""
        return self.t >= self.window[0] - 1e-9


def _sample_times(t_end: float, period: float, t_avg: float) -> np.ndarray:
    coarse = np.linspace(0.0, t_end, RUN_SAMPLES + 1)
    fine = np.arange(t_avg, t_end, period / WINDOW_SAMPLES_PER_PERIOD)
    t0 = max(0.0, t_end - SCENE_WINDOW)
    scene = t0 + np.arange(int(round((t_end - t0) / FRAME_DT)) + 1) * FRAME_DT
    t = np.unique(np.clip(np.concatenate([coarse, fine, scene, [t_end]]), 0.0, t_end))
    return t[np.concatenate([[True], np.diff(t) > 1e-9])]  # no near-duplicates


def scene_geometry(system: System, ds: xr.Dataset, t_end: float, *, gain: float,
                   recentre: bool, trail: float = 5.0) -> SceneGeometry:
    """The scene over the last :data:`SCENE_WINDOW` seconds, a frame every :data:`FRAME_DT`.

    ``recentre``: shift each sleigh so that it starts the window at the platform centre (its
    position does not enter the dynamics, so its motion stays true); sleighs that drift apart
    for 1000 s would otherwise be hundreds of metres apart, too far for one view.
    """
    t0 = max(0.0, t_end - SCENE_WINDOW)
    w = ds.sel(time=slice(t0 - 1e-9, None))
    if recentre:
        first = w.isel(time=0)
        w = w.assign(x=w["x"] - (first["x"] - first["X"]), y=w["y"] - (first["y"] - first["Y"]))
    times = np.asarray(w["time"].values)
    n_frames = int(round((times[-1] - times[0]) / FRAME_DT)) + 1
    frames = np.minimum(times[0] + np.arange(n_frames) * FRAME_DT, times[-1])
    return SceneGeometry(system, w, frames, trail=trail, platform_gain=gain)


def relation_of(row: dict, n: int) -> str:
    """The headings' state: for two sleighs ``aligned`` / ``opposed`` / ``drift+`` / ``drift-``
    / ``other`` / ``failed`` (the classes of :func:`sleighsync.stability.basins.classify_row`:
    headings within 1e-3 rad of 0 or pi, no drift); for more, from the collective measures
    (:func:`collective_of`): ``drifting`` (a sleigh turns), ``aligned`` (one cluster),
    ``opposed`` (two clusters pi apart), ``clusters`` (any other), ``failed``; ``single`` for
    one sleigh."""
    if n < 2:
        return "single"
    if n == 2:
        return CLASSES[classify_row(row)]
    c = collective_of(row, n)
    if c is None:
        return "failed"
    if c.drifting:
        return "drifting"
    if c.n_clusters == 1:
        return "aligned"
    return "opposed" if c.n_clusters == 2 and c.opposed_clusters else "clusters"


def collective_of(row: dict, n: int) -> Collective | None:
    """The collective measures (:func:`sleighsync.swarm.collective.of_row`) of a run of ``n``
    sleighs, ``None`` for a run without averages (it stopped early)."""
    if row["status"] != "ok":
        return None
    try:
        return of_row(row, n)
    except ValueError:  # no finite averages: nothing to measure
        return None


def compute_run(inputs: Inputs, *, gain: float = 10.0, recentre: bool = True) -> RunView:
    """Integrate the page's system from t = 0 to ``t_end`` and prepare every view."""
    t0 = time.perf_counter()
    system = inputs.system()
    k = inputs.average_periods(system)
    t_avg = max(0.0, inputs.t_end - k * system.period)
    ts = _sample_times(inputs.t_end, system.period, t_avg)
    check_steps(system, inputs.t_end)
    opts = RunOptions(t_end=inputs.t_end, average_periods=k, threads=1, max_steps=MAX_RUN_STEPS)
    res = run_ensemble([system], sample_times=ts, errors="ignore", options=opts)
    row = res.row(0)
    if row["status"] == STATUS[ST_MAX_STEPS]:  # the estimate was low: the bound holds anyway
        raise ValueError(f"the run stopped at t = {row['t_reached']:.4g} s of {inputs.t_end:g} "
                         f"after {MAX_RUN_STEPS:,} integrator steps, the explorer's bound per "
                         "run; allowed: a shorter t_end, or `sleighsync simulate`")
    ds = trajectory_dataset(res, 0)
    if ds.sizes["time"] < 2:
        raise ValueError(f"the run stopped at t = {row['t_reached']:.4g} s ({row['status']}) "
                         "before anything could be shown")
    scene = scene_geometry(system, ds, float(ds["time"].values[-1]), gain=gain,
                           recentre=recentre)

    def arr(name: str) -> np.ndarray:
        return np.asarray(ds[name].values, dtype=float)

    return RunView(inputs=inputs, system=system, row=row, relation=relation_of(row, system.n),
                   average_periods=k, t=arr("time"), u=arr("u"), omega=arr("omega"),
                   theta=arr("theta"), X=arr("X"), Y=arr("Y"),
                   window=(float(row["average_window_start"]), float(row["t_reached"])),
                   scene=scene, seconds=time.perf_counter() - t0)


# ---------------------------------------------------------------------------------------------
# the Fig. 5 panel
@dataclass(frozen=True)
class Fig5View:
    """Fig. 5 for the page's parameters: one point per (dphi, draw)."""

    n_dphi: int
    n_draws: int
    dphi: np.ndarray
    du: np.ndarray  # ubar_1 - ubar_2
    dtheta: np.ndarray  # wrap(thetabar_1 - thetabar_2)
    converged: np.ndarray  # bool: the certificate says the averages had settled
    ok: np.ndarray  # bool: the run finished
    aperiodic: np.ndarray  # bool: detuned forcing, no certificate applies
    toml: str
    seconds: float
    capped: np.ndarray | None = None  # bool: the run stopped at its share of the step bound


def check_fig5(inputs: Inputs, n_dphi: int, n_draws: int) -> None:
    """Refuse a Fig. 5 panel beyond the limits, or for one sleigh."""
    if inputs.n_sleighs < 2:
        raise ValueError("the Fig. 5 panel needs at least 2 sleighs (it plots sleigh 1 against "
                         "sleigh 2)")
    rows = n_dphi * n_draws
    if rows > MAX_FIG5_ROWS:
        raise ValueError(f"a Fig. 5 panel of {n_dphi} x {n_draws} = {rows} runs is more than "
                         f"{MAX_FIG5_ROWS}; allowed: fewer")
    check_steps(inputs.system(), inputs.t_end, runs=rows, limit=MAX_FIG5_STEPS,
                what=f"a Fig. 5 panel of {n_dphi} x {n_draws}")


def compute_fig5(inputs: Inputs, n_dphi: int, n_draws: int, seed: int = FIG5_SEED,
                 threads: int | None = None,
                 stale: Callable[[], bool] | None = None) -> Fig5View:
    """Run the Fig. 5 sweep of :func:`fig5_spec` with :func:`~sleighsync.run_ensemble`.
    ``stale()``, checked as each chunk of the ensemble finishes, stops it early: the chunks
    not started are dropped and :class:`~.worker.Superseded` is raised."""
    from ..sweep.tasks import Tasks

    check_fig5(inputs, n_dphi, n_draws)
    t0 = time.perf_counter()
    spec = fig5_spec(inputs, n_dphi, n_draws, seed)
    tasks = Tasks(spec)
    systems = [tasks.system(k) for k in range(len(tasks))]

    def check(done: int, total: int) -> None:
        if stale is not None and stale():
            raise Superseded(f"Fig. 5 panel stopped after {done} of {total} runs")

    # each run's share of the panel's bound: all of them together can take no more
    opts = spec.system.run_options(threads).replace(max_steps=MAX_FIG5_STEPS // len(systems))
    res = run_ensemble(systems, options=opts, errors="ignore", progress=check)
    tab = res.table()
    dphi = np.array([s.dphi for s in systems])
    aperiodic = (tab["steady_state"] == APERIODIC).to_numpy(bool)
    return Fig5View(
        n_dphi=n_dphi, n_draws=n_draws, dphi=dphi,
        du=(tab["ubar_1"] - tab["ubar_2"]).to_numpy(float),
        dtheta=np.asarray(wrap_angle(-tab["heading_difference"].to_numpy(float))),
        converged=tab["converged"].eq(True).to_numpy(bool) & ~aperiodic,
        ok=(tab["status"] == "ok").to_numpy(bool), aperiodic=aperiodic,
        toml=spec.to_toml(), seconds=time.perf_counter() - t0,
        capped=(tab["status"] == STATUS[ST_MAX_STEPS]).to_numpy(bool))


# ---------------------------------------------------------------------------------------------
# the orbit
@dataclass(frozen=True)
class OrbitView:
    """What the page shows of the periodic orbit (:func:`compute_orbit`).

    ``converged``: whether Newton converged; ``max_modulus``: the largest modulus of the
    non-symmetry Floquet multipliers; ``stable``: converged and ``max_modulus < 1``; ``moduli``:
    the moduli of the non-symmetry multipliers, largest first; ``sync_state``: how the limit
    cycles (u, omega) lie (``in-phase``, ``anti-phase``, ``neither``); ``headings``:
    the mean headings of sleighs 1 and 2 (:attr:`~sleighsync.stability.floquet.Orbit.regime`:
    ``aligned``, ``opposed``, ``drifting``, ``other``); ``seconds``: wall time of the
    computation [s].
    """

    converged: bool
    max_modulus: float
    stable: bool
    moduli: tuple[float, ...]
    sync_state: str
    headings: str
    seconds: float


def compute_orbit(inputs: Inputs) -> OrbitView:
    """Shoot for the orbit reached from the page's initial state (``sleighsync orbit``)."""
    from ..stability.floquet import find_orbit

    t0 = time.perf_counter()
    system = inputs.system()
    check_steps(system, inputs.t_end, what="the orbit's first guess")
    orbit = find_orbit(system, guess_time=inputs.t_end)
    return OrbitView(converged=orbit.converged, max_modulus=orbit.max_modulus,
                     stable=orbit.stable,
                     moduli=tuple(float(abs(z)) for z in orbit.nontrivial),
                     sync_state=orbit.sync_state, headings=orbit.regime,
                     seconds=time.perf_counter() - t0)
