"""sleighsync: Chaplygin sleighs on a spring-mounted platform, their dynamics and synchronization.

Front doors: :func:`simulate` (one run: summary + trajectory), :func:`run_ensemble` (many runs,
one summary row each), :func:`build_system` / :class:`System` (validated parameters).
"""

from .engine.ensemble import EnsembleResult, run_ensemble  # noqa: E402
from .params import MODELS, Forcing, Platform, Sleigh, System, build_system, parse_number, vary  # noqa: E402
from .simulate import SimulationResult, Summary, simulate  # noqa: E402
from .sweep import load_sweep  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "MODELS", "EnsembleResult", "Forcing", "Platform", "SimulationResult", "Sleigh", "Summary",
    "System", "build_system", "load_sweep", "parse_number", "run_ensemble", "simulate", "vary",
    "__version__",
]
