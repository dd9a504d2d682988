"""sleighsync: Chaplygin sleighs on a spring-mounted platform, their dynamics and synchronization.

Front doors: :func:`simulate` (one run: summary + trajectory), :func:`run_ensemble` (many runs,
one summary row each), :func:`build_system` / :class:`System` (validated parameters),
:func:`explorer` (the live explorer in a notebook; needs the ``explore`` extra).
"""

from .engine.ensemble import EnsembleResult, run_ensemble  # noqa: E402
from .params import MODELS, Forcing, Platform, Sleigh, System, build_system, parse_number, vary  # noqa: E402
from .simulate import SimulationResult, Summary, simulate  # noqa: E402
from .sweep import load_sweep  # noqa: E402

__version__ = "0.1.0"


def explorer(**params):
    """The live explorer in a notebook: ``sleighsync.explorer(dphi="pi/2")`` (see
    :func:`sleighsync.explore.app.explorer`). Panel is imported here, not with sleighsync."""
    from .explore.app import explorer as _explorer

    return _explorer(**params)


__all__ = [
    "MODELS", "EnsembleResult", "Forcing", "Platform", "SimulationResult", "Sleigh", "Summary",
    "System", "build_system", "explorer", "load_sweep", "parse_number", "run_ensemble", "simulate",
    "vary", "__version__",
]
