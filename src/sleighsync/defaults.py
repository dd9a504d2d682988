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
DEFAULT_RTOL = 1e-8
DEFAULT_ATOL = 1e-8
DEFAULT_MAX_STEPS = 2_000_000
DEFAULT_AVERAGE_PERIODS = 30  # the paper's protocol; fewer when they do not fit (see simulate)
DEFAULT_STEADY_TOL = 1e-8  # m/s: the window average of u within this of its limit
DEFAULT_T_MAX = 20_000.0  # s: the longest run when running until steady
DEFAULT_SAMPLE_INTERVAL = 0.05  # s: simulate()'s trajectory

# --- periodic orbits and continuation (sleighsync.stability)
DEFAULT_ORBIT_RTOL = 1e-12
DEFAULT_ORBIT_ATOL = 1e-14
DEFAULT_STARTS = (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)  # continuation seeds, dphi [rad]
CONTINUATION_METHODS = ("arclength", "natural")  # the first is the default
DEFAULT_BOUNDARY_WIDTH = 1e-7  # events are located until their bracket is this narrow
# the atlas's brute-force overlay: random heading pairs per cell, cells per row (a 10 degree
# grid); 4 x 36 keeps `atlas --vary beta=0.5:3:26` under 3 minutes on the shared 2 cores
# (76-89 s; 4 x 72 took 255 s, 8 x 72 264 s: docs/stability.md, bench_atlas.py)
DEFAULT_OVERLAY_DRAWS = 4
DEFAULT_OVERLAY_DPHI = 36

# --- the paper reproduction
PAPER_MODELS = ("consistent", "as-printed", "as-printed-signfix")

# --- animations (sleighsync.animate)
DEFAULT_FPS = 30.0
DEFAULT_T_END = 100.0  # s: long enough for the paper's sleighs to settle on their cycles
DEFAULT_WINDOW = 20.0  # s: the clip shows the last this-many seconds
DEFAULT_SIZE = (960, 540)  # pixels
DEFAULT_TRAIL = 5.0  # s of path drawn behind each sleigh
MAX_GIF_FPS = 50.0  # GIF delays are whole centiseconds; browsers slow faster frames down
