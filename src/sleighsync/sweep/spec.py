"""Sweep specifications: a base system, axes to vary it along, and how to combine them.

A spec is written in TOML (``sleighsync example fig5`` prints one) or built in Python::

    SweepSpec(system=SystemSpec(n_sleighs=2, t_end=1000.0, params={"B": 1.0}),
              axes=(GridAxis("dphi", start=0.0, stop="2*pi", num=360, endpoint=False),
                    RandomAxis("theta0", uniform=(0.0, "2*pi"), samples=20, seed=1)),
              combine="product", chunk_size=256)

Every value is resolved and validated on construction (numbers and ``pi`` expressions become
floats, ranges and parameter bounds are checked); a bad spec raises :class:`SpecError`, a
``ValueError`` whose one-line message names the offending key. :meth:`SweepSpec.to_dict` is
canonical: two specs describe the same sweep exactly when their dicts are equal, and
``SweepSpec.from_dict(spec.to_dict()) == spec``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..engine.ensemble import (
    DEFAULT_ATOL,
    DEFAULT_AVERAGE_PERIODS,
    DEFAULT_MAX_STEPS,
    DEFAULT_METHOD,
    DEFAULT_RTOL,
    DEFAULT_STEADY_TOL,
    DEFAULT_T_MAX,
)
from ..expressions import short_repr
from ..limits import (
    MAX_CHUNKS,
    MAX_LIST,
    MAX_TASKS,
    check_memory,
    check_tasks,
)
from ..options import RunOptions
from ..params import ALL_PARAMS, DEFAULT_THETA0_RULE, MODELS, SLEIGH_PARAMS, _pattern
from .canonical import _toml_value
from .values import (
    SpecError,
    _check_param,
    _int,
    _number,
    _param_value,
    _sleighs,
    _table,
    _unknown_keys,
    sleigh_axis,
)

COMBINE = ("product", "zip")
AXIS_KINDS = ("grid", "random")
SPECIAL_AXES = ("dphi", "n_sleighs", "model")
AXIS_NAMES = (*ALL_PARAMS, *SPECIAL_AXES)
SYSTEM_KEYS = ("n_sleighs", "model", "t_end", "average_periods", "rtol", "atol", "method",
               "max_steps", "steady", "steady_tol", "t_max", "default_theta0", "params")
GRID_KEYS = ("kind", "start", "stop", "num", "endpoint", "values")
RANDOM_KEYS = ("kind", "uniform", "samples", "seed")
RUN_KEYS = ("combine", "chunk_size")
DEFAULT_CHUNK_SIZE = 256
"""Tasks per chunk file when the spec's ``run.chunk_size`` is not given."""
MAX_SPEC_BYTES = 2**20  # a spec file is a few hundred bytes; 1 MiB is a mistake
"""A spec file larger than this [bytes] is refused (a spec is a few hundred bytes; 1 MiB is a
mistake)."""
# memory of one task while its chunk is computed (its System, packed arrays, summary row and
# table row): measured 4.0-4.3 kB with tracemalloc for two sleighs (chunks of 256 and 2048)
CHUNK_BYTES_PER_TASK = 3000
CHUNK_BYTES_PER_SLEIGH = 1000
def _named(name: str, value: str, key: str, n: int) -> str:
    """A pattern of phases (``phi = "splay"``) or initial headings (``theta0 = "random:3"``),
    checked for ``n`` sleighs: the spec keeps the name, each task's system resolves it."""
    from ..swarm.patterns import heading_pattern, phase_pattern

    try:
        (phase_pattern if name == "phi" else heading_pattern)(value, n)
    except ValueError as exc:
        raise SpecError(f"`{key}`: {exc}") from None
    return value.strip()


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SystemSpec:
    """The base system every task starts from, and the integration options.

    ``params`` maps parameter names (those of :func:`sleighsync.build_system`, plus ``dphi``) to
    a number or, for per-sleigh parameters, a list with one value per sleigh. ``steady = true``
    runs every task until steady (its certificate within ``steady_tol`` m/s) or ``t_max``
    seconds instead of ``t_end``.
    """

    n_sleighs: int = 2
    model: str = "consistent"
    t_end: float = 1000.0
    average_periods: int = DEFAULT_AVERAGE_PERIODS
    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL
    method: str = DEFAULT_METHOD
    max_steps: int = DEFAULT_MAX_STEPS
    params: Mapping[str, Any] = field(default_factory=dict)
    steady: bool = False
    steady_tol: float = DEFAULT_STEADY_TOL
    t_max: float = DEFAULT_T_MAX

    @property
    def run_length(self) -> float:
        """The longest run of a task: ``t_max`` with ``steady``, else ``t_end``."""
        return self.t_max if self.steady else self.t_end

    def run_options(self, threads: int | None = None) -> RunOptions:
        """How every task runs, as the one validated :class:`~sleighsync.options.RunOptions`
        (its messages name the spec's keys, ``system.rtol``)."""
        return RunOptions(t_end=None if self.steady else self.t_end,
                          average_periods=self.average_periods, rtol=self.rtol, atol=self.atol,
                          method=self.method, max_steps=self.max_steps, steady=self.steady,
                          steady_tol=self.steady_tol, t_max=self.t_max, threads=threads,
                          where="system.")

    def __post_init__(self) -> None:
        k = "system"
        if not isinstance(self.steady, bool):
            raise SpecError(f"`{k}.steady` must be true or false, got {short_repr(self.steady)}")
        object.__setattr__(self, "n_sleighs", _sleighs(self.n_sleighs, f"{k}.n_sleighs"))
        if self.model not in MODELS:
            raise SpecError(f"`{k}.model` must be one of {', '.join(MODELS)}; "
                            f"got {short_repr(self.model)}")
        # the TOML values as numbers (pi expressions, bounded counts), then the run options'
        # own checks, the same as every run's (RunOptions), naming the spec's keys
        for name in ("steady_tol", "t_max", "t_end", "rtol", "atol"):
            object.__setattr__(self, name, _number(getattr(self, name), f"{k}.{name}"))
        for name in ("average_periods", "max_steps"):
            object.__setattr__(self, name, _int(getattr(self, name), f"{k}.{name}", 1))
        if self.t_end <= 0:  # (unused, but kept in the spec, when steady)
            raise SpecError(f"`{k}.t_end` must be > 0, got {self.t_end:g}")
        try:
            self.run_options()
        except (ValueError, TypeError) as exc:
            raise SpecError(str(exc)) from None
        params = dict(_table(self.params, f"{k}.params"))
        out: dict[str, Any] = {}
        for name, value in params.items():
            key = f"{k}.params.{name}"
            if name not in ALL_PARAMS and name != "dphi":
                raise SpecError(f"`{key}`: unknown parameter; allowed: "
                                f"{', '.join(ALL_PARAMS)}, dphi")
            if name in ("phi", "theta0") and _pattern(value) is not None:
                out[name] = _named(name, value, key, self.n_sleighs)  # "splay", "random:3"
                continue
            out[name] = _param_value(name, value, key)
            if isinstance(out[name], tuple) and len(out[name]) != self.n_sleighs:
                raise SpecError(f"`{key}` takes one value or one per sleigh ({self.n_sleighs}), "
                                f"got {len(out[name])} values")
        if "dphi" in out and "phi" in out:
            raise SpecError(f"`{k}.params`: give either dphi or phi, not both")
        object.__setattr__(self, "params", out)

    def to_dict(self) -> dict[str, Any]:
        """The canonical plain form (part of the spec's digest): the run settings and the sorted
        params; a steady sweep has ``steady``, ``steady_tol`` and ``t_max`` instead of ``t_end``
        (a fixed-length one has none of them, so its digest does not change)."""
        d = {"n_sleighs": self.n_sleighs, "model": self.model, "t_end": self.t_end,
             "average_periods": self.average_periods, "rtol": self.rtol, "atol": self.atol,
             "method": self.method, "max_steps": self.max_steps}
        if self.steady:  # (absent otherwise: the specs of fixed-length sweeps keep their digests)
            del d["t_end"]  # (unused: a steady task runs until steady or t_max)
            d.update(steady=True, steady_tol=self.steady_tol, t_max=self.t_max)
        d["params"] = {k: list(v) if isinstance(v, tuple) else v
                       for k, v in sorted(self.params.items())}
        return d


def _axis_kind(name: str) -> str:
    if re.fullmatch(r"(Omega|beta)_[0-9]+", name):
        raise SpecError(f"`axes.{name}`: the forcing frequency is one number; vary a sleigh's "
                        f"own frequency by its detuning, axes.dOmega_{name.split('_')[1]} "
                        "(Omega_i = Omega + dOmega_i)")
    if name not in AXIS_NAMES and sleigh_axis(name) is None:
        raise SpecError(f"`axes.{name}`: unknown parameter; allowed: {', '.join(AXIS_NAMES)}, "
                        "or NAME_i for sleigh i's value of a per-sleigh NAME (e.g. dOmega_2)")
    return name


@dataclass(frozen=True)
class GridAxis:
    """A grid: ``start``/``stop``/``num``/``endpoint`` as in ``numpy.linspace``, or ``values``.

    A value of a per-sleigh parameter is a number (every sleigh) or a list (one per sleigh).
    ``n_sleighs`` takes integers, ``model`` takes equation-set names.
    """

    name: str
    start: Any = None
    stop: Any = None
    num: Any = None
    endpoint: bool = True
    values: Any = None

    def __post_init__(self) -> None:
        key = f"axes.{_axis_kind(self.name)}"
        ranged = (self.start, self.stop, self.num) != (None, None, None)
        if self.values is not None and ranged:
            raise SpecError(f"`{key}`: give either values or start/stop/num, not both")
        if self.values is None and not ranged:
            raise SpecError(f"`{key}`: a grid axis needs values = [...] or start, stop, num")
        if not isinstance(self.endpoint, bool):
            raise SpecError(f"`{key}.endpoint` must be true or false, "
                            f"got {short_repr(self.endpoint)}")
        if ranged:
            if self.name in ("n_sleighs", "model"):
                raise SpecError(f"`{key}`: {self.name} takes values = [...], not a range")
            for part in ("start", "stop", "num"):
                if getattr(self, part) is None:
                    raise SpecError(f"`{key}.{part}` is missing (a range needs start, stop, num)")
            start = _number(self.start, f"{key}.start")
            stop = _number(self.stop, f"{key}.stop")
            num = _int(self.num, f"{key}.num", 1)
            if num > 1 and start == stop:
                raise SpecError(f"`{key}`: empty range, start = stop = {start:g} with num = {num}")
            if not math.isfinite(stop - start):
                raise SpecError(f"`{key}`: range too wide, stop - start overflows a float")
            object.__setattr__(self, "start", start)
            object.__setattr__(self, "stop", stop)
            object.__setattr__(self, "num", num)
            # the values are monotonic in the index (the last one is stop), so the parameter's
            # bound holds for all of them when it holds at these (never a loop over all num)
            for i in sorted({0, max(num - 2, 0), num - 1}):
                _check_param(self.name, self.value(i), f"{key}[{i}]")
        else:
            if not isinstance(self.values, (list, tuple)) or not self.values:
                raise SpecError(f"`{key}.values` must be a non-empty list, "
                                f"got {short_repr(self.values)}")
            if len(self.values) > MAX_LIST:
                raise SpecError(f"`{key}.values` holds {len(self.values):,} values, more than "
                                f"{MAX_LIST:,} (sleighsync.limits.MAX_LIST); give start, stop, "
                                "num for a long grid")
            vals = tuple(self._value(v, f"{key}.values[{i}]") for i, v in enumerate(self.values))
            object.__setattr__(self, "values", vals)

    def _value(self, v: Any, key: str) -> Any:
        if self.name == "n_sleighs":
            return _sleighs(v, key)
        if self.name == "model":
            if v not in MODELS:
                raise SpecError(f"`{key}` must be one of {', '.join(MODELS)}; got {short_repr(v)}")
            return v
        if self.name == "dphi":
            return _number(v, key)
        return _param_value(self.name, v, key)

    @property
    def ranged(self) -> bool:
        """True for a ``start``/``stop``/``num`` range, False for explicit ``values``."""
        return self.values is None

    def value(self, i: int) -> Any:
        """The ``i``-th value, computed on demand (a range is never materialised)."""
        if self.values is not None:
            return self.values[i]
        if not 0 <= i < self.num:
            raise IndexError(f"axis {self.name} has {self.num} values, no index {i}")
        return linspace_value(self.start, self.stop, self.num, self.endpoint, i)

    def resolved(self) -> tuple[Any, ...]:
        """All axis values, in order (materialised: for small axes and tests)."""
        return tuple(self.value(i) for i in range(len(self)))

    def __len__(self) -> int:
        return self.num if self.values is None else len(self.values)

    def to_dict(self) -> dict[str, Any]:
        """The canonical plain form: ``kind = "grid"`` with ``values``, or with ``start``, ``stop``,
        ``num`` and ``endpoint``."""
        if self.values is not None:
            return {"kind": "grid",
                    "values": [list(v) if isinstance(v, tuple) else v for v in self.values]}
        return {"kind": "grid", "start": self.start, "stop": self.stop, "num": self.num,
                "endpoint": self.endpoint}


@dataclass(frozen=True)
class RandomAxis:
    """``samples`` draws from ``uniform = (low, high)`` with ``numpy.random.default_rng(seed)``.

    A draw of a per-sleigh parameter is one value per sleigh: the axis draws a
    ``(samples, n_max)`` array (``n_max``: the most sleighs in the sweep) and a system with
    ``n`` sleighs takes the first ``n`` columns; any other parameter draws one value per sample.
    """

    name: str
    uniform: Any = None
    samples: Any = None
    seed: Any = None

    def __post_init__(self) -> None:
        key = f"axes.{_axis_kind(self.name)}"
        if self.name in ("n_sleighs", "model"):
            raise SpecError(f"`{key}`: {self.name} cannot be a random axis; use values = [...]")
        if self.uniform is None:
            raise SpecError(f"`{key}.uniform` is missing: give uniform = [low, high]")
        if not isinstance(self.uniform, (list, tuple)) or len(self.uniform) != 2:
            raise SpecError(f"`{key}.uniform` must be [low, high], got {short_repr(self.uniform)}")
        low = _number(self.uniform[0], f"{key}.uniform[0]")
        high = _number(self.uniform[1], f"{key}.uniform[1]")
        if not low < high:
            raise SpecError(f"`{key}.uniform`: bad range, low = {low:g} must be < high = "
                            f"{high:g}")
        if not math.isfinite(high - low):
            raise SpecError(f"`{key}.uniform`: range too wide, high - low overflows a float")
        object.__setattr__(self, "uniform", (low, high))
        if self.samples is None:
            raise SpecError(f"`{key}.samples` is missing: give the number of draws")
        object.__setattr__(self, "samples", _int(self.samples, f"{key}.samples", 1))
        if self.seed is None:
            raise SpecError(f"`{key}.seed` is missing (the spec alone must reproduce the draws)")
        object.__setattr__(self, "seed", _int(self.seed, f"{key}.seed", 0, None))

    @property
    def per_sleigh(self) -> bool:
        """Whether the parameter is per sleigh (one value per sleigh in every draw)."""
        return self.name in SLEIGH_PARAMS

    def width(self, n_max: int) -> int:
        """Values per draw: ``n_max`` for a per-sleigh parameter, else 1."""
        return n_max if self.per_sleigh else 1

    def draw_rows(self, start: int, stop: int, n_max: int) -> np.ndarray:
        """Draws ``start`` to ``stop - 1``, equal to the bit to those rows of :meth:`draws`.

        ``default_rng(seed).uniform(low, high, size)`` turns one 64-bit output of the PCG64
        generator into one value, in row-major order; advancing the generator by the outputs of
        the rows before ``start`` gives the same rows without drawing (or storing) those.
        """
        if not 0 <= start <= stop <= self.samples:
            raise IndexError(f"axis {self.name} has {self.samples} draws, not [{start}, {stop})")
        bits = np.random.PCG64(self.seed)  # what default_rng(seed) uses
        bits.advance(start * self.width(n_max))
        size = (stop - start, n_max) if self.per_sleigh else (stop - start,)
        return np.random.Generator(bits).uniform(self.uniform[0], self.uniform[1], size=size)

    def draws(self, n_max: int) -> np.ndarray:
        """All drawn values: ``(samples, n_max)`` for per-sleigh parameters, else ``(samples,)``
        (materialised: for small axes and tests; sweeps draw the rows of each chunk)."""
        return self.draw_rows(0, self.samples, n_max)

    def check_draws(self, n_max: int) -> None:
        """Check the parameter's bound for every draw without drawing them all.

        Every draw lies in ``[low, high]`` (bounds are lower bounds), so checking ``low``
        suffices, except for an open bound (``m > 0``) with ``low`` equal to it, which a draw
        reaches only when the generator gives exactly 0: then the draws are checked one by one,
        in blocks, up to 10^7 values.
        """
        p = ALL_PARAMS.get(self.name)
        if p is None or p.low is None:
            return
        key = f"axes.{self.name}"
        low = self.uniform[0]
        if low != p.low or not p.low_open:
            _check_param(self.name, low, f"{key}.uniform[0]")
            return
        if self.samples * self.width(n_max) > 10**7:
            raise SpecError(f"`{key}.uniform[0]` = {low:g}: `{self.name}` must be > {p.low:g} "
                            f"and a draw may equal the low end; start the range above it")
        block = max(1, 2**20 // self.width(n_max))
        for first in range(0, self.samples, block):
            vals = self.draw_rows(first, min(first + block, self.samples), n_max).ravel()
            bad = np.flatnonzero(vals <= p.low)
            if bad.size:
                i = first * self.width(n_max) + int(bad[0])
                _check_param(self.name, float(vals[bad[0]]), f"axes.{self.name} draw {i}")

    def __len__(self) -> int:
        return self.samples

    def to_dict(self) -> dict[str, Any]:
        """The canonical plain form: ``kind = "random"``, ``uniform``, ``samples``, ``seed``."""
        return {"kind": "random", "uniform": list(self.uniform), "samples": self.samples,
                "seed": self.seed}


Axis = GridAxis | RandomAxis


def axis_from_dict(name: str, table: Any) -> Axis:
    """Build an axis from its TOML table; the kind is ``kind`` or inferred from the keys."""
    key = f"axes.{name}"
    table = _table(table, key)
    _axis_kind(name)
    kind = table.get("kind")
    if kind is None:
        kind = "random" if "uniform" in table or "samples" in table or "seed" in table else (
            "grid" if any(k in table for k in GRID_KEYS) else None)
        if kind is None:
            raise SpecError(f"`{key}`: unknown axis kind; give values = [...] or start, stop, "
                            f"num (grid), or uniform = [low, high], samples, seed (random)")
    if kind not in AXIS_KINDS:
        raise SpecError(f"`{key}.kind`: unknown axis kind {short_repr(kind)}; allowed: "
                        f"{', '.join(AXIS_KINDS)}")
    body = {k: v for k, v in table.items() if k != "kind"}
    if kind == "grid":
        _unknown_keys(table, GRID_KEYS, key)
        return GridAxis(name, **body)
    _unknown_keys(table, RANDOM_KEYS, key)
    return RandomAxis(name, **body)


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepSpec:
    """A base system, the axes to vary and how to combine them (``product`` or ``zip``)."""

    system: SystemSpec = field(default_factory=SystemSpec)
    axes: Sequence[Axis] = ()
    combine: str = "product"
    chunk_size: int = DEFAULT_CHUNK_SIZE
    source: str = field(default="", compare=False)  # where the spec came from (for messages)

    def __post_init__(self) -> None:
        if not isinstance(self.system, SystemSpec):
            raise SpecError(f"`system` must be a SystemSpec, got {type(self.system).__name__}")
        axes = tuple(self.axes)
        names = [a.name for a in axes]
        for a in axes:
            if not isinstance(a, (GridAxis, RandomAxis)):
                raise SpecError(f"`axes` must hold GridAxis or RandomAxis, got {short_repr(a)}")
            if names.count(a.name) > 1:
                raise SpecError(f"`axes.{a.name}` is given twice")
            if a.name in self.system.params:
                raise SpecError(f"`axes.{a.name}` is also set in [system.params]; give one")
        have = set(names) | set(self.system.params)
        for a in axes:
            sa = sleigh_axis(a.name)
            if sa is not None and sa[0] in names:
                raise SpecError(f"`axes.{a.name}`: axes.{sa[0]} sets every sleigh's {sa[0]} "
                                "already; give one of them")
            if sa is not None and sa[0] == "phi" and "dphi" in have:
                raise SpecError(f"`axes.{a.name}`: dphi sets every phase; give either dphi or "
                                "phi values")
        if "dphi" in have and "phi" in have:
            raise SpecError("`axes.dphi`: give either dphi or phi (as an axis or in "
                            "[system.params]), not both")
        object.__setattr__(self, "axes", axes)
        if self.combine not in COMBINE:
            raise SpecError(f"`run.combine` must be one of {', '.join(COMBINE)}; "
                            f"got {short_repr(self.combine)}")
        if self.combine == "zip" and axes:
            lengths = {a.name: len(a) for a in axes}
            if len(set(lengths.values())) > 1:
                desc = ", ".join(f"{k} has {v}" for k, v in lengths.items())
                raise SpecError(f"`run.combine` = \"zip\" needs axes of equal length: {desc}")
        object.__setattr__(self, "chunk_size", _int(self.chunk_size, "run.chunk_size", 1))
        n_values = [self.system.n_sleighs]
        for a in axes:
            if a.name == "n_sleighs":
                n_values = list(a.resolved())
        object.__setattr__(self, "n_max", max(n_values))
        for a in axes:
            sa = sleigh_axis(a.name)
            if sa is not None and sa[1] > self.n_max:
                raise SpecError(f"`axes.{a.name}` addresses sleigh {sa[1]}, but the sweep has "
                                f"at most {self.n_max} sleighs")
        for a in axes:
            if isinstance(a, RandomAxis):
                a.check_draws(self.n_max)  # bounds of every draw, without drawing them all

    # -- construction --------------------------------------------------------------------
    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "") -> SweepSpec:
        """Build from the TOML structure (``system``, ``system.params``, ``axes.*``, ``run``)."""
        try:
            d = _table(d, "spec")
            _unknown_keys(d, ("system", "axes", "run"), "")
            sysd = dict(_table(d.get("system", {}), "system"))
            _unknown_keys(sysd, SYSTEM_KEYS, "system")
            rule = sysd.pop("default_theta0", DEFAULT_THETA0_RULE)
            if rule != DEFAULT_THETA0_RULE:
                raise SpecError(f"`system.default_theta0`: this spec relies on the default "
                                f"initial headings {short_repr(rule)}, but this sleighsync's "
                                f"are {DEFAULT_THETA0_RULE!r}; give theta0 in [system.params] "
                                "or as an axis")
            if sysd.get("steady") is True and "t_end" in sysd:
                raise SpecError("`system.t_end`: a sweep with steady = true runs each task "
                                "until steady or t_max; give t_max, not t_end")
            system = SystemSpec(**sysd)
            axes_d = _table(d.get("axes", {}), "axes")
            axes = tuple(axis_from_dict(name, t) for name, t in axes_d.items())
            run = _table(d.get("run", {}), "run")
            _unknown_keys(run, RUN_KEYS, "run")
            return cls(system=system, axes=axes, combine=run.get("combine", "product"),
                       chunk_size=run.get("chunk_size", DEFAULT_CHUNK_SIZE), source=source)
        except SpecError as exc:
            if source:
                raise SpecError(f"{source}: {exc}") from None
            raise

    @classmethod
    def from_toml(cls, text: str, source: str = "<spec>") -> SweepSpec:
        """Parse TOML text; syntax errors name the line."""
        try:
            d = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SpecError(f"{source}: malformed TOML: {exc}") from None
        except (ValueError, RecursionError) as exc:  # an integer of 5,000 digits; deep nesting
            raise SpecError(f"{source}: malformed TOML: {type(exc).__name__}: "
                            f"{str(exc)[:200]}") from None
        if not d:  # SweepSpec() runs one default task; an empty file is a mistake, not that
            raise SpecError(f"{source}: empty spec: give at least a [system] or an [axes.NAME] "
                            "table (`sleighsync example fig5` prints one)")
        return cls.from_dict(d, source=source)

    @classmethod
    def load(cls, path: str | os.PathLike) -> SweepSpec:
        """Read a TOML spec file."""
        path = os.fspath(path)
        try:
            with open(path, "rb") as fh:
                raw = fh.read(MAX_SPEC_BYTES + 1)
        except FileNotFoundError:
            raise SpecError(f"spec file not found: {path}") from None
        except IsADirectoryError:
            raise SpecError(f"spec file is a directory: {path}") from None
        except OSError as exc:
            raise SpecError(f"cannot read spec file {path}: {exc.strerror}") from None
        if len(raw) > MAX_SPEC_BYTES:
            raise SpecError(f"{path}: larger than {MAX_SPEC_BYTES // 2**20} MiB; a spec is a "
                            "few lines (ranges and random axes describe large sweeps)")
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise SpecError(f"{path}: malformed TOML: not UTF-8 text") from None
        return cls.from_toml(text, source=path)

    # -- canonical form ------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Canonical plain form (JSON-safe); equal dicts mean the same sweep.

        A sweep that leaves the initial headings to the default records the rule
        (``system.default_theta0``), so that a store made under another default is not resumed
        with this one."""
        system = self.system.to_dict()
        if "theta0" not in self.system.params and all(a.name != "theta0" for a in self.axes):
            params = system.pop("params")
            system["default_theta0"] = DEFAULT_THETA0_RULE
            system["params"] = params
        return {"system": system,
                "axes": {a.name: a.to_dict() for a in self.axes},
                "run": {"combine": self.combine, "chunk_size": self.chunk_size}}

    @property
    def digest(self) -> str:
        """SHA-256 of the canonical form."""
        return hashlib.sha256(json.dumps(self.to_dict()).encode()).hexdigest()

    def to_toml(self) -> str:
        """The canonical spec as TOML (floats written exactly); parses back to an equal spec."""
        d = self.to_dict()
        lines = ["[system]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in d["system"].items() if k != "params"]
        lines += ["", "[system.params]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in d["system"]["params"].items()]
        for name, axis in d["axes"].items():
            lines += ["", f"[axes.{name}]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in axis.items()]
        lines += ["", "[run]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in d["run"].items()]
        return "\n".join(lines) + "\n"

    @property
    def n_tasks(self) -> int:
        """The number of trajectories: the product of the axis lengths (``combine = "product"``),
        the common length (``"zip"``), or 1 without axes."""
        if not self.axes:
            return 1
        if self.combine == "zip":
            return len(self.axes[0])
        return math.prod(len(a) for a in self.axes)

    @property
    def n_chunks(self) -> int:
        """The number of chunks (``n_tasks / chunk_size``, rounded up)."""
        return -(-self.n_tasks // self.chunk_size)

    def check_size(self, max_tasks: int = MAX_TASKS) -> None:
        """Refuse a sweep above the size limits, from the counts alone (nothing is drawn).

        At most ``max_tasks`` tasks (default :data:`~sleighsync.limits.MAX_TASKS`), at most
        :data:`~sleighsync.limits.MAX_CHUNKS` chunk files, and a chunk's memory estimate within
        half of this machine's memory. Raises :class:`SpecError` (one line: how many, how to go
        on).
        """
        src = f"{self.source}: " if self.source else ""
        if self.combine == "zip" and self.axes:
            desc = f"zip of {len(self.axes)} axes of {len(self.axes[0]):,}"
        else:
            desc = " x ".join(f"{a.name} {len(a):,}" for a in self.axes) or "no axes"
        try:
            check_tasks(self.n_tasks, f"{src}{desc}", max_tasks, advice="make the axes shorter")
        except ValueError as exc:
            raise SpecError(str(exc)) from None
        if self.n_chunks > MAX_CHUNKS:
            raise SpecError(f"{src}{self.n_tasks:,} tasks in chunks of `run.chunk_size` = "
                            f"{self.chunk_size:,} make {self.n_chunks:,} chunk files, more than "
                            f"{MAX_CHUNKS:,}; raise run.chunk_size")
        per_task = CHUNK_BYTES_PER_TASK + CHUNK_BYTES_PER_SLEIGH * self.n_max  # type: ignore
        try:
            check_memory(min(self.chunk_size, self.n_tasks) * per_task,
                         f"{src}a chunk of `run.chunk_size` = {self.chunk_size:,} tasks",
                         "lower run.chunk_size")
        except ValueError as exc:
            raise SpecError(str(exc)) from None


def linspace_value(start: float, stop: float, num: int, endpoint: bool, i: int) -> float:
    """``numpy.linspace(start, stop, num, endpoint=endpoint)[i]`` to the bit, without the array.

    The same operations in the same order as NumPy's implementation: ``i * step + start`` with
    ``step = (stop - start) / div``, ``(i / div) * delta + start`` when the step underflows to
    0, and ``stop`` itself as the last value of an endpoint grid.
    """
    div = num - 1 if endpoint else num
    if endpoint and num > 1 and i == num - 1:
        return stop
    delta = stop - start
    if div > 0:
        step = delta / div
        if step == 0:
            return (i / div) * delta + start
        return i * step + start
    return i * delta + start
