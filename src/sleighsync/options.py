"""How a run goes, in one validated object: :class:`RunOptions`.

``simulate``, ``run_ensemble``, sweeps (a spec's ``[system]`` run options) and the explorer all
build one and pass it on; its checks are the only checks of these options, and their messages
name the option as the caller spells it (``where="system."`` for a sweep spec's keys).
Light to import: no Numba, pandas or xarray.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import InitVar, asdict, dataclass, replace
from typing import Any

from .defaults import (
    DEFAULT_ATOL,
    DEFAULT_MAX_STEPS,
    DEFAULT_METHOD,
    DEFAULT_RTOL,
    DEFAULT_STEADY_TOL,
    DEFAULT_T_MAX,
)
from .engine.tableaux import METHODS
from .limits import check_tolerances

MAX_STEPS_LIMIT = 2**63 - 1
"""The largest step budget (the engine counts steps in a signed 64-bit integer)."""
DEFAULT_T_END = 1000.0
"""The length of a run that is not run until steady [s]: the paper's."""


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(a == b) or (a is None and b is None)
    except (TypeError, ValueError):  # an array compared with a default
        return False


def _item(v: Any) -> Any:
    """A NumPy scalar or 0-d array as its Python value; anything else as it is."""
    return v.item() if hasattr(v, "ndim") and v.ndim == 0 else v


def _real(name: str, v: Any) -> float:
    """``v`` as a float > 0: any real number (Python or NumPy scalar, 0-d array), not a bool."""
    v = _item(v)
    try:
        ok = not isinstance(v, bool) and isinstance(v, numbers.Real) and math.isfinite(v)
    except OverflowError:  # an int too large for a float
        ok = False
    if not ok:
        raise ValueError(f"`{name}` must be a finite number > 0, got {_short(v)}")
    return float(v)


@dataclass(frozen=True)
class RunOptions:
    """The options of a run, checked once on construction (``ValueError`` / ``TypeError``
    naming the option).

    Parameters
    ----------
    t_end : float or None, default None
        Duration [s] of a run that is not run until steady (``None``: 1000, the paper's);
        must not be given with ``steady``.
    average_periods : int or None, default None
        Averages over the last this-many whole forcing periods (``None``: 30, or as many as fit
        in the second half of a shorter run).
    rtol : float, default 1e-8
        Relative tolerance, in [1e-15, 1).
    atol : float, default 1e-8
        Absolute tolerance, at least 1e-100.
    method : str, default "dop853"
        The Runge-Kutta pair: ``"dop853"`` or ``"dopri5"``.
    max_steps : int, default 2000000
        A run stops (status ``too many steps``) after this many accepted steps.
    steady : bool, default False
        Run until the steady-state certificate holds (within ``steady_tol``) or ``t_max``.
    steady_tol : float, default 1e-8
        The certificate's tolerance [m/s].
    t_max : float, default 20000
        The longest run until steady [s].
    threads : int or None, default None
        Threads of a batch (``None``: every core).
    where : str, default ""
        A prefix for the option names in messages (``"system."`` for a sweep spec).
    """

    t_end: float | None = None
    average_periods: int | None = None
    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL
    method: str = DEFAULT_METHOD
    max_steps: int = DEFAULT_MAX_STEPS
    steady: bool = False
    steady_tol: float = DEFAULT_STEADY_TOL
    t_max: float = DEFAULT_T_MAX
    threads: int | None = None
    where: InitVar[str] = ""

    def __post_init__(self, where: str) -> None:
        def name(k: str) -> str:
            return f"{where}{k}"

        def put(k: str, v: Any) -> None:
            object.__setattr__(self, k, v)

        steady = _item(self.steady)
        if not isinstance(steady, bool):
            raise ValueError(f"`{name('steady')}` must be True or False, got {_short(steady)}")
        put("steady", steady)
        if self.t_end is not None:
            if self.steady:
                raise ValueError(f"with `{name('steady')}` the run length is set by "
                                 f"`{name('t_max')}` (and the certificate), not "
                                 f"`{name('t_end')}`")
            put("t_end", _real(name("t_end"), self.t_end))
            if self.t_end <= 0:
                raise ValueError(f"`{name('t_end')}` must be > 0, got {self.t_end:g}")
        put("t_max", _real(name("t_max"), self.t_max))
        if self.t_max <= 0:
            raise ValueError(f"`{name('t_max')}` must be > 0, got {self.t_max:g}")
        tol = _item(self.steady_tol)
        if isinstance(tol, bool) or not isinstance(tol, numbers.Real) \
                or not (tol > 0 and math.isfinite(tol)):
            raise ValueError(f"`{name('steady_tol')}` must be a number > 0 [m/s], got "
                             f"{_short(tol)}")
        put("steady_tol", float(tol))
        put("rtol", _real(name("rtol"), self.rtol))
        put("atol", _real(name("atol"), self.atol))
        check_tolerances(self.rtol, self.atol, (name("rtol"), name("atol")))
        if self.method not in METHODS:
            raise ValueError(f"`{name('method')}` must be one of {', '.join(METHODS)}; got "
                             f"{_short(self.method)}")
        for k, low, high, text in (("max_steps", 1, MAX_STEPS_LIMIT, "from 1 to 2**63 - 1"),
                                   ("average_periods", 1, None, ">= 1"),
                                   ("threads", 1, None, ">= 1")):
            v = _item(getattr(self, k))
            if v is None and k != "max_steps":
                continue
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or \
                    (isinstance(v, float) and not v.is_integer()) or not math.isfinite(v) \
                    or v < low or (high is not None and v > high):
                raise ValueError(f"`{name(k)}` must be an integer {text}, got {_short(v)}")
            put(k, int(v))

    @classmethod
    def of_call(cls, options: RunOptions | None, **given: Any) -> RunOptions:
        """``options``, or, when it is None, the options of a call's separate keywords
        ``given`` (``run_ensemble(..., rtol=1e-10)``). Both at once is a ``ValueError``: a
        keyword that differs from its default beside ``options`` would be ignored."""
        if options is None:
            return cls(**given)
        if not isinstance(options, cls):
            raise TypeError(f"`options` must be a RunOptions, got {type(options).__name__}")
        fields = {f.name: f.default for f in dataclasses.fields(cls)}
        moved = [k for k, v in given.items() if k in fields and not _same(v, fields[k])]
        if moved:
            raise ValueError(f"give either `options` or {', '.join(f'`{k}`' for k in moved)}, "
                             "not both")
        return options

    @property
    def run_length(self) -> float:
        """The longest a run goes [s]: ``t_max`` when run until steady, else ``t_end``."""
        if self.steady:
            return self.t_max
        return DEFAULT_T_END if self.t_end is None else self.t_end

    def replace(self, **changes: Any) -> RunOptions:
        """A copy with ``changes``, checked again."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The options as plain data."""
        return asdict(self)
