"""sleighsync: Chaplygin sleighs on a spring-mounted platform, their dynamics and synchronization.

Front doors: :func:`simulate` (one run: summary + trajectory), :func:`run_ensemble` (many runs,
one summary row each), :func:`build_system` / :class:`System` (validated parameters),
:func:`load_sweep` (a sweep's verified table), :func:`design` (the actuation phases that make
a swarm do what one asks), :func:`explorer` (the live explorer in a notebook; needs the
``explore`` extra).

Importing the package is light (NumPy only): the compiled engine, pandas, xarray and the sweep
store load on first use of what needs them (``run_ensemble``, ``load_sweep``; ``simulate``
loads the engine when it runs).
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING, Any

from .expressions import parse_number
from .params import MODELS, Forcing, Platform, Sleigh, System, build_system, vary
from .simulate import SimulationResult, Summary, simulate

__version__ = "0.1.0"

_LAZY = {  # name -> module that defines it, imported on first access
    "EnsembleResult": ".engine.ensemble",
    "run_ensemble": ".engine.ensemble",
    "load_sweep": ".sweep",
    "design": ".swarm.design",
    "explorer": ".explore.app",  # Panel and Bokeh: the `explore` extra
}

if TYPE_CHECKING:  # (for type checkers and documentation tools, which do not run __getattr__)
    from .engine.ensemble import EnsembleResult, run_ensemble
    from .explore.app import explorer
    from .swarm.design import design
    from .sweep import load_sweep


__all__ = [
    "MODELS", "EnsembleResult", "Forcing", "Platform", "SimulationResult", "Sleigh", "Summary",
    "System", "build_system", "design", "explorer", "load_sweep", "parse_number", "run_ensemble",
    "simulate", "vary", "__version__",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        try:
            module = importlib.import_module(_LAZY[name], __name__)
        except ImportError as e:
            if name != "explorer":
                raise
            raise ImportError(f"sleighsync.explorer needs Panel and Bokeh (the `explore` extra: "
                              f"pip install 'sleighsync[explore]'): {e}") from e
        value = getattr(module, name)
        globals()[name] = value  # once: later lookups do not come here
        return value
    if not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        # a subpackage or module (sleighsync.examples.load(...) after `import sleighsync`)
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
