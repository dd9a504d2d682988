"""Results read well in a terminal and a notebook: one-line reprs that carry the numbers, and
HTML that shows the tables (issue 16, item 4)."""

from __future__ import annotations

import math
import re
import warnings

import numpy as np

from sleighsync import build_system, simulate
from sleighsync.stability.continuation import continue_dphi
from sleighsync.stability.floquet import find_orbit


def test_simulation_result_repr_is_one_line_with_the_summary():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = simulate(build_system(dphi=math.pi), t_end=100.0, sample_interval=1.0)
    text = repr(r)
    assert "\n" not in text and len(text) < 400
    assert "101 samples over [0, 100] s" in text and repr(r.summary) in text
    page = r._repr_html_()
    assert r.summary._repr_html_() in page and "xr-wrap" in page  # xarray's own HTML
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        default = simulate(build_system(dphi=math.pi), t_end=100.0)  # every 0.05 s
    assert "2001 samples over [0, 100] s" in repr(default)


def test_orbit_repr_and_html_give_the_multipliers():
    o = find_orbit(build_system(dphi=math.pi), guess_time=300.0)
    text = repr(o)
    assert "\n" not in text and len(text) < 300 and "stable" in text
    m = re.search(r"max \|multiplier\| ([0-9.e+-]+)", text)
    assert m and math.isclose(float(m.group(1)), o.max_modulus, rel_tol=1e-5)
    page = o._repr_html_()
    assert page.count("<tr>") == len(o.multipliers) + 1  # a header and one row each
    assert page.count("symmetry") == len(o.symmetry_indices)


def test_continuation_repr_lists_its_boundaries():
    c = continue_dphi(build_system(), starts=(0.0,), span=(0.0, 1.2), step=0.3,
                      guess_time=300.0)
    text = repr(c)
    assert "\n" not in text and len(text) < 300
    assert f"{len(c.table)} orbits" in text and f"{len(c.boundaries)} boundaries" in text
    for b in c.boundaries:
        assert f"{b.dphi:.4f}" in text
    page = c._repr_html_()
    assert page.count("<table") == (2 if c.boundaries else 1)
    assert np.isfinite(c.table["max_modulus"]).all()
