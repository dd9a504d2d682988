"""The warnings sleighsync gives about results a user should not take at face value.

All derive from :class:`SleighsyncWarning` (a ``UserWarning``), so one filter silences or
escalates them all: ``warnings.simplefilter("error", sleighsync.SleighsyncWarning)``; the
``errors="raise"`` option of :func:`~sleighsync.simulate` and :func:`~sleighsync.run_ensemble`
raises :class:`RunError` instead.
"""

from __future__ import annotations


class SleighsyncWarning(UserWarning):
    """Base class of sleighsync's warnings."""


class RunFailedWarning(SleighsyncWarning):
    """A run stopped before its end (non-finite state, step size underflow, too many steps)."""


class QualityWarning(SleighsyncWarning):
    """A run's balance laws (momentum, power, constraint) are violated beyond the documented
    thresholds: its numbers are not to be trusted."""


class NotSteadyWarning(SleighsyncWarning):
    """A run's averages had not settled: its steady-state certificate exceeds the tolerance."""


class SymmetricStartWarning(SleighsyncWarning):
    """A run starts on a degenerate invariant set (e.g. two identical sleighs in identical
    states, which move as one forever): it shows only that state
    (:func:`sleighsync.params.symmetric_start`). Not turned into an error by
    ``errors="raise"``: it can be what one wants."""


class RunError(RuntimeError):
    """Raised instead of a warning with ``errors="raise"``."""


ERRORS = ("warn", "raise", "ignore")
"""The values of the ``errors`` option (:func:`check_errors`)."""


def check_errors(errors: str) -> None:
    """Check the ``errors`` option of :func:`~sleighsync.simulate` and the like.

    Raises
    ------
    ValueError
        If ``errors`` is not one of ``"warn"``, ``"raise"``, ``"ignore"``.
    """
    if errors not in ERRORS:
        raise ValueError(f"`errors` must be one of {', '.join(ERRORS)}; got {errors!r}")
