"""`import sleighsync` and `sleighsync --help` load no heavy library (the speed of both is
measured in benchmarks/bench_ensemble.py; here the structural property that gives it)."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("numba", "llvmlite", "pandas", "xarray", "matplotlib", "dask", "pyarrow", "scipy",
         "sympy", "h5py", "PIL", "rich", "tqdm", "panel", "bokeh")

PROBE = r"""
import json, sys
{code}
print(json.dumps(sorted(m for m in {heavy!r} if m in sys.modules)))
"""


def _loaded(code: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", PROBE.format(code=code, heavy=HEAVY)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_sleighsync_is_light():
    assert _loaded("import sleighsync; sleighsync.build_system(); sleighsync.System.paper()") \
        == []


def test_the_command_line_parser_is_light():
    assert _loaded("from sleighsync.cli import build_parser; build_parser()") == []


def test_the_lazy_names_resolve():
    import sleighsync

    for name in sleighsync.__all__:
        assert getattr(sleighsync, name) is not None, name
    assert set(sleighsync.__all__) <= set(dir(sleighsync))
    from sleighsync.engine.ensemble import run_ensemble

    assert sleighsync.run_ensemble is run_ensemble
    assert callable(sleighsync.simulate)  # the function, not the module of that name


def test_subpackages_are_attributes_after_import_sleighsync():
    code = ("import sleighsync\n"
            "spec = sleighsync.examples.load('fig5')\n"
            "assert type(spec).__name__ == 'SweepSpec'\n"
            "assert sleighsync.stability.__name__ == 'sleighsync.stability'\n"
            "try:\n    sleighsync.no_such_thing\nexcept AttributeError:\n    pass\n"
            "else:\n    raise SystemExit('no AttributeError')\n")
    subprocess.run([sys.executable, "-c", code], check=True, cwd="/")


def test_a_run_loads_no_table_library():
    """run_ensemble and its summary array need the engine (Numba, which brings SciPy) but not
    pandas, xarray or pyarrow (about 110 MB of the Fig. 5 sweep's peak memory, issue #17):
    those load when a table or a Dataset is asked for."""
    loaded = _loaded("import sleighsync\n"
                     "r = sleighsync.run_ensemble([sleighsync.build_system()] * 4, 10.0, "
                     "average_periods=1, errors='ignore')\n"
                     "r.summary; r.flags()")
    assert "numba" in loaded
    assert not set(loaded) & {"pandas", "xarray", "pyarrow", "matplotlib", "dask", "h5py"}
