"""The one-lane runner compiled ahead of time, so that a first run does not wait for Numba.

A single run (``simulate``, a steady run, one trajectory of a sweep on one thread) runs the
one-lane runner of :mod:`._runner`. Compiled just in time into an empty cache it takes about
30 s before the first step (Numba's typing and lowering of the runner, its field, stepper,
dense output and certificate, then LLVM). So the package build compiles that same function
once more with Numba's ahead-of-time compiler (``numba.pycc``) into an extension module that
ships in the wheel (``setup.py`` does it, through :func:`build`), and a run in a fresh
environment starts at once, with an empty compile cache.

What makes it safe to use in place of the JIT runner:

* **The same source, the same bits.** The module is compiled from ``RUNNERS[1].py_func`` for
  the ``x86-64-v3`` CPU level (AVX2 and FMA, like the JIT's code on such a machine), so the
  backend fuses the same multiply-adds and every output is the JIT's to the bit
  (``tests/test_aot.py``). The generic x86-64 level would not: without FMA the summaries
  differ in the last digits. A CPU without the ``x86-64-v3`` features uses the JIT.
* **Never stale.** The module's name carries a hash (:func:`build_key`) of the engine's
  sources (:func:`._jitcache.digest`, the JIT cache's stamp), the default method, the
  signature and the Numba and llvmlite versions, so after an edit of any engine module, or
  under another Numba, the old extension is not found and the JIT runner runs; so it does
  when Numba is told to compile otherwise (``NUMBA_CPU_NAME``, ``NUMBA_OPT``, ...).
* **Never called with other types.** The exported function converts its arguments without
  checking them, so :func:`runner_for` hands it out only when the tableau is the default
  method's own (``TABLEAUX[DEFAULT_METHOD]``, by identity) and every other argument has its
  signature's ``numba.typeof`` (writeable, aligned, C-contiguous float64 and int64 arrays,
  Python ints, floats and bools; ``_run_lanes``'s parameters by name). Anything else
  (``dopri5``, a float32 array, a NumPy scalar) runs the JIT runner.
* **Only on the main thread, one chunk after another.** ``pycc`` code holds the GIL (it has
  no ``nogil``), so :func:`~.ensemble.run_batch` uses it only there; chunks on its thread pool,
  and runs from other threads (the explorer's jobs, a Dask worker's tasks), take the JIT
  runners, which let other Python threads run.

``SLEIGHSYNC_AOT=0`` (or ``no``, ``false``, ``off``) in the environment, or :func:`disabled`,
turns it off; ``sleighsync warm`` uses that to compile the JIT one-lane runner, which threaded
batches of fewer than four trajectories run, and prints :func:`status`. Without C and C++
compilers, Python's headers or ``numba.pycc``, the build leaves the module out with a warning
and every run uses the JIT, as before. The build writes the extension's SHA-256 next to it,
and it is loaded only when they agree (a truncated extension would crash the process in the
dynamic loader instead of failing to import).

Measured (AMD EPYC, 2 cores): a first ``simulate`` in an empty cache 1.2-2.8 s instead of
24-32 s; a single run about 4 % slower than the JIT runner's (5.70 against 5.46 ms, best of
60 alternating; generic ``x86-64-v3`` tuning instead of the host's), to the same bits. While it
runs, no other Python thread does (a progress bar's refresh waits).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import importlib.util
import inspect
import os
import platform
import sys
import threading
from pathlib import Path

from ..defaults import DEFAULT_METHOD
from ._jitcache import digest

PREFIX = "_aot_runner_"
"""The extension module is ``sleighsync.engine._aot_runner_<16 hex digits of build_key()>``."""
EXPORT = "run_lanes_1"
"""The exported function's name in the extension module."""
TARGET_CPU = "x86-64-v3"
"""The CPU level it is compiled for (LLVM's name): x86-64 with AVX2 and FMA."""
V3_FEATURES = ("sse4.2", "popcnt", "cx16", "avx", "avx2", "bmi", "bmi2", "f16c", "fma", "lzcnt",
               "movbe", "xsave")
"""The CPU features of the ``x86-64-v3`` level in LLVM's names: the host must have them all."""
ENV = "SLEIGHSYNC_AOT"
"""The environment variable that turns it off: ``0``, ``no``, ``false`` or ``off`` (any case)."""

_off = 0  # how many disabled() blocks are open
_lock = threading.Lock()
_cache: dict = {}  # "state": (function or None, why not, argument checks, the tableau's place)


def build_key(source_digest: str | None = None, method: str | None = None) -> str:
    """What decides the extension's code, hashed: the engine's sources (``source_digest``,
    default: the digest of the sources this process runs), the default method (whose tableau
    type is in the signature; ``method``, default ``DEFAULT_METHOD``), the signature itself,
    and the Numba and llvmlite that compile it and the JIT runner (another LLVM may fuse
    other multiply-adds)."""
    import llvmlite
    import numba

    parts = (source_digest or digest(), method or DEFAULT_METHOD, str(signature(method)),
             numba.__version__, llvmlite.__version__, TARGET_CPU)
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()


def module_name(source_digest: str | None = None, method: str | None = None) -> str:
    """The extension's module name (:func:`build_key`'s arguments)."""
    return PREFIX + build_key(source_digest, method)[:16]


def buildable() -> bool:
    """Whether this machine's Python builds for x86-64 (the only target compiled)."""
    return platform.machine().lower() in ("x86_64", "amd64") and sys.maxsize > 2**32


def parameters() -> list[str]:
    """The names of ``_run_lanes``'s parameters, in order."""
    from ._runner import _run_lanes

    return list(inspect.signature(_run_lanes).parameters)


def signature(method: str | None = None):
    """The exported runner's Numba signature: ``_run_lanes``'s arguments as
    :func:`~.ensemble.run_batch` passes them, for the tableau of ``method`` (default
    ``DEFAULT_METHOD``)."""
    from numba import typeof, types

    from .tableaux import TABLEAUX

    f2, f1, i1 = types.float64[:, ::1], types.float64[::1], types.int64[::1]
    i, f = types.int64, types.float64
    by_name = dict(Pm=f2, Y0=f2, n=i, lo=i, hi=i, t_end=f, t_avg=f1, n_avg=i1,
                   steady=types.boolean, steady_tol=f, rtol=f, atol=f, max_steps=i,
                   tab=typeof(TABLEAUX[method or DEFAULT_METHOD]), sample_t=f1,
                   traj=types.float64[:, :, ::1], summ=f2, final=f2, status=i1)
    return types.none(*(by_name[name] for name in parameters()))


def checksum_path(so: Path) -> Path:
    """Where the SHA-256 of the extension ``so`` is kept: ``<so>.sha256`` next to it."""
    return so.with_name(so.name + ".sha256")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def build(output_dir: str, output_file: str | None = None) -> Path:
    """Compile the extension into ``output_dir`` (as ``output_file``, default pycc's name for
    :func:`module_name`) and write its SHA-256 next to it (:func:`checksum_path`); returns its
    path. The loader imports it only when the two agree: a truncated extension would not raise
    an ``ImportError`` but crash the process inside the dynamic loader (SIGBUS)."""
    import warnings

    with warnings.catch_warnings():  # pycc's pending deprecation: no replacement exists yet
        warnings.simplefilter("ignore")
        from numba.pycc import CC
    from ._runner import RUNNERS

    cc = CC(module_name(), source_module=__name__)
    cc.target_cpu = TARGET_CPU
    cc.output_dir = output_dir
    if output_file is not None:
        cc.output_file = output_file
    cc.export(EXPORT, signature())(RUNNERS[1].py_func)
    cc.compile()
    so = Path(output_dir) / cc.output_file
    checksum_path(so).write_text(_sha256(so) + "\n")
    return so


def host_has_v3() -> bool:
    """Whether this CPU has every feature of :data:`V3_FEATURES`."""
    from llvmlite import binding

    features = binding.get_host_cpu_features()
    return all(features.get(f, False) for f in V3_FEATURES)


def _jit_settings_differ() -> str:
    """Why the JIT runner would not be compiled as the extension was, or ``""``: Numba told
    to compile for another CPU, at another optimisation level, with bounds checks, or not at
    all (then the extension's bits or behaviour would not be the JIT's)."""
    from numba.core import config

    for name in ("CPU_NAME", "CPU_FEATURES", "BOUNDSCHECK"):
        if getattr(config, name, None) is not None:
            return f"NUMBA_{name} is set"
    if getattr(config, "OPT", 3) != 3:
        return "NUMBA_OPT is set"
    if getattr(config, "DISABLE_JIT", 0):
        return "NUMBA_DISABLE_JIT is set"
    return ""


def _load() -> tuple:
    """``(function or None, why not, checks, tableau place)``, found once per process."""
    state = _cache.get("state")
    if state is None:
        fn, why = None, ""
        if not buildable():
            why = "not built for this platform (x86-64 only)"
        elif not host_has_v3():
            why = f"this CPU lacks a feature of {TARGET_CPU} (AVX2, FMA, ...)"
        else:
            why = _jit_settings_differ()
        if not why:
            fn, why = _import(module_name())
        if fn is None:
            state = (None, why, None, None)
        else:
            tab = parameters().index("tab")
            checks = [None if k == tab else _check(t) for k, t in enumerate(signature().args)]
            state = (fn, "", checks, tab)
        _cache["state"] = state  # one assignment: another thread sees all of it or nothing
    return state


def _import(name: str) -> tuple:
    """``(the exported function, "")`` of the extension ``name`` of this package, or ``(None,
    why not)``: not there, its checksum file missing or not its SHA-256, or it fails to load."""
    full = f"{__package__}.{name}"
    spec = importlib.util.find_spec(full)
    if spec is None or not spec.origin:
        return None, f"not installed for these sources and this Numba ({name})"
    so = Path(spec.origin)
    side = checksum_path(so)
    try:
        intact = side.read_text().strip() == _sha256(so)
    except OSError:
        intact = False
    if not intact:
        return None, f"{so.name} does not match {side.name} (damaged, or built by hand " \
                     f"without it: make aot builds both)"
    try:
        return getattr(importlib.import_module(full), EXPORT), ""
    except Exception as exc:  # noqa: BLE001 - a broken extension: the JIT runner
        return None, f"{so.name} does not load ({(str(exc).splitlines() or [repr(exc)])[0]})"


def _check(t):
    """``accepts(value)`` for the Numba type ``t``: a test that implies ``numba.typeof(value)
    == t`` (narrower where that is simpler: no NumPy scalars; those run the JIT runner), in
    about 1 µs instead of typeof's 5-10 µs; for a type it does not know, one that refuses
    everything. (The tableau is checked by identity, not by this.)"""
    import numpy as np
    from numba import types

    if isinstance(t, types.Array) and t.layout == "C" and t.mutable and t.aligned:
        dtype, ndim = np.dtype(str(t.dtype)), t.ndim

        def accepts(a):
            return (type(a) is np.ndarray and a.dtype == dtype and a.ndim == ndim
                    and a.flags.c_contiguous and a.flags.writeable and a.flags.aligned)
    elif t == types.int64:
        def accepts(a):
            return type(a) is int and -(2**63) <= a < 2**63
    elif t == types.float64:
        def accepts(a):
            return type(a) is float
    elif t == types.boolean:
        def accepts(a):
            return type(a) is bool
    else:  # a parameter type added to the runner but not here: the JIT runner, always
        def accepts(a):
            return False
    return accepts


def available() -> bool:
    """Whether the ahead-of-time runner is installed for these sources and usable here (and
    not turned off)."""
    return not _off and not _env_off() and _load()[0] is not None


def _env_off() -> bool:
    return os.environ.get(ENV, "").strip().lower() in ("0", "no", "false", "off")


def status() -> str:
    """One line: whether single runs take the ahead-of-time runner, and if not, why."""
    if _env_off():
        return f"single runs compile their runner just in time ({ENV}={os.environ[ENV]})"
    fn, why = _load()[:2]
    if fn is None:
        return f"single runs compile their runner just in time: no ahead-of-time runner ({why})"
    return "single runs take the one-lane runner compiled ahead of time (engine/aot.py)"


def runner_for(args: tuple):
    """The ahead-of-time runner if it is :func:`available` and ``args`` have exactly its
    argument types, else ``None`` (run the JIT runner)."""
    if not available():
        return None
    from .tableaux import TABLEAUX

    fn, _, checks, tab = _load()
    if len(args) != len(checks) or args[tab] is not TABLEAUX[DEFAULT_METHOD]:
        return None  # (the tableau by identity: its typeof alone would take 0.1 ms)
    if not all(k == tab or ok(a) for k, (a, ok) in enumerate(zip(args, checks, strict=True))):
        return None
    return fn


@contextlib.contextmanager
def disabled():
    """Within this, every run uses the JIT runners (``sleighsync warm`` compiles them so)."""
    global _off
    with _lock:
        _off += 1
    try:
        yield
    finally:
        with _lock:
            _off -= 1


if __name__ == "__main__":  # python -m sleighsync.engine.aot [FOLDER]: build it by hand
    out = Path(sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(__file__))
    so = build(str(out))
    for old in out.glob(PREFIX + "*"):  # the extensions of other sources: never loaded
        if not old.name.startswith(module_name() + "."):
            old.unlink()
    print(f"built {so}")
