"""Every default a user meets, declared once and light to import.

The library functions take their defaults from here, and so does the command line's
``--help`` — which is why this module imports nothing heavy (no Numba, pandas, xarray or
matplotlib): ``sleighsync --help`` and ``import sleighsync`` stay fast. The parameters' own
defaults are in :mod:`sleighsync.params`, where each parameter is declared.
"""

from __future__ import annotations

import math

# --- a run (simulate, run_ensemble, sweeps): the evidence for these is docs/performance.md
DEFAULT_METHOD = "dop853"
"""The Runge-Kutta pair of a run: DOP853 (``docs/performance.md`` has the evidence)."""
DEFAULT_RTOL = 1e-8
"""The relative tolerance of a run."""
DEFAULT_ATOL = 1e-8
"""The absolute tolerance of a run."""
DEFAULT_MAX_STEPS = 2_000_000
"""A run gives up (status: too many steps) after this many accepted steps."""
DEFAULT_AVERAGE_PERIODS = 30  # the paper's protocol; fewer when they do not fit (see simulate)
"""The averages are over the last this-many whole forcing periods (fewer when they do not fit in
the second half of a shorter run)."""
DEFAULT_STEADY_TOL = 1e-8  # m/s: the window average of u within this of its limit
"""Steady: the window average of u within this of its limit [m/s], by the certificate."""
DEFAULT_T_MAX = 20_000.0  # s: the longest run when running until steady
"""The longest run when running until steady [s]."""
DEFAULT_SAMPLE_INTERVAL = 0.05  # s: simulate()'s trajectory
"""The sample interval of ``simulate``'s trajectory [s]."""

# --- sweeps on Dask (sleighsync.sweep.backends)
DEFAULT_WORKER_TIMEOUT = 120.0
"""How long [s] a Dask sweep waits while its scheduler has no worker at all (all lost, or none
joined yet) before it stops in one line, the finished chunks stored (``--worker-timeout``). A
LocalCluster's nanny restarts a killed worker within seconds; an adaptive cluster that starts
its first worker on demand may need a larger value."""

# --- periodic orbits and continuation (sleighsync.stability)
DEFAULT_ORBIT_RTOL = 1e-12
"""The relative tolerance of the integrations behind a periodic orbit (shooting, monodromy)."""
DEFAULT_ORBIT_ATOL = 1e-14
"""The absolute tolerance of the integrations behind a periodic orbit."""
DEFAULT_STARTS = (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)  # continuation seeds, dphi [rad]
"""The dphi values [rad] a continuation seeds its branches at: 0, pi/2, pi, 3pi/2."""
CONTINUATION_METHODS = ("arclength", "natural")
"""How a continuation steps: pseudo-arclength (the default: around folds) or natural-parameter
steps (they stop at a fold)."""
DEFAULT_BOUNDARY_WIDTH = 1e-7
"""A continuation locates each stability boundary until its bracket is this narrow [in the
varied parameter's units]."""
DEFAULT_OVERLAY_DRAWS = 4
"""The atlas's brute-force overlay: random initial heading pairs per cell. With
:data:`DEFAULT_OVERLAY_DPHI` (a 10 degree grid) ``atlas --vary beta=0.5:3:26`` takes 79-93 s on
the shared 2 cores; 4 x 72 took 255 s, 8 x 72 264 s (``docs/stability.md``)."""
DEFAULT_OVERLAY_DPHI = 36
"""The atlas's brute-force overlay: dphi values per row (36: a 10 degree grid)."""
DEFAULT_LYAP_T_END = 2000.0
"""Length [s] of a largest-Lyapunov-exponent run (``sleighsync lyapunov``, and each overlay run
of an atlas that did not converge): an error of about 1e-3 per second on the test problems."""

# --- the paper reproduction
PAPER_MODELS = ("consistent", "as-printed", "as-printed-signfix")
"""The equation sets a reproduction compares: the consistent one and the paper's printed ones (as
printed, and with the torque sign of (25) fixed)."""

# --- animations (sleighsync.animate)
DEFAULT_FPS = 30.0
"""Frames per second of an animation."""
DEFAULT_T_END = 100.0  # s: long enough for the paper's sleighs to settle on their cycles
"""The duration of an animation's run [s]."""
DEFAULT_WINDOW = 20.0  # s: the clip shows the last this-many seconds
"""An animation shows the last this-many seconds of its run [s]."""
DEFAULT_SIZE = (960, 540)  # pixels
"""An animation's frame size in pixels (width, height)."""
DEFAULT_TRAIL = 5.0  # s of path drawn behind each sleigh
"""Seconds of path drawn behind each sleigh in an animation [s]."""
MAX_GIF_FPS = 50.0  # GIF delays are whole centiseconds; browsers slow faster frames down
"""The highest frame rate of a .gif animation."""
