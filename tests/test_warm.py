"""``sleighsync warm``: after it, what the commands run is loaded from Numba's cache, nothing is
compiled (no cache file is written), in fresh processes with their own empty cache folder."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow  # compiles every kernel once into an empty cache (~25 s)

USES = r"""
import math, warnings
warnings.simplefilter("ignore")
import sleighsync as ss
from sleighsync.stability.floquet import find_orbit
from sleighsync.stability.lyapunov import largest_lyapunov
ss.simulate(ss.build_system(dphi=1.0), t_end=200.0, sample_interval=0.1)
ss.run_ensemble([ss.build_system(dphi=0.3 * k, model="as-printed") for k in range(6)], 100.0)
ss.run_ensemble([ss.build_system(n_sleighs=3)], steady=True, t_max=200.0)
find_orbit(ss.build_system(dphi=math.pi))
largest_lyapunov(ss.build_system(), t_end=200.0, t_transient=0.0)
"""


def _files(folder):
    return {os.path.join(d, f) for d, _, fs in os.walk(folder) for f in fs}


def test_after_warm_nothing_is_compiled(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    exe = [sys.executable, "-m", "sleighsync"]
    out = subprocess.run([*exe, "warm"], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert "kernels cached in" in out.stderr and "warning" not in out.stderr
    assert "compiling the engine once" not in out.stderr  # warm says its stages instead
    cached = _files(tmp_path)
    assert any(f.endswith(".nbc") for f in cached)
    use = subprocess.run([sys.executable, "-c", USES], env=env,
                         capture_output=True, text=True, timeout=600)
    assert use.returncode == 0, use.stderr
    assert _files(tmp_path) == cached  # every kernel came from the cache
    # and the same in an empty cache does compile (the check above can fail)
    empty = tmp_path / "empty"
    empty.mkdir()
    env2 = dict(env, NUMBA_CACHE_DIR=str(empty))
    first = subprocess.run([sys.executable, "-c", "import sleighsync as ss; ss.simulate("
                            "ss.build_system(), t_end=50.0)"], env=env2, check=True,
                           capture_output=True, text=True, timeout=600)
    assert any("run_lanes_1" in f for f in _files(empty))
    # the wait said why, in one line; a run from the cache says nothing
    assert first.stderr.count("compiling the engine once") == 1, first.stderr
    assert "compiling" not in use.stderr
