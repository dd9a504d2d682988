"""RunOptions: the one validated object of a run's options, used by simulate, run_ensemble,
sweeps and the explorer; its checks name the option as the caller spells it."""

from __future__ import annotations

import numpy as np
import pytest

from sleighsync import build_system, run_ensemble, simulate
from sleighsync.options import RunOptions
from sleighsync.sweep import SpecError, SystemSpec


def test_defaults_and_normalised_values():
    o = RunOptions()
    assert (o.rtol, o.atol, o.method, o.max_steps, o.steady) == (1e-8, 1e-8, "dop853",
                                                                  2_000_000, False)
    assert o.run_length == 1000.0 and RunOptions(steady=True).run_length == 20_000.0
    n = RunOptions(t_end=np.float64(50), max_steps=np.int64(7), rtol=np.array(1e-9),
                   steady=np.bool_(False), threads=2.0)
    assert (n.t_end, n.max_steps, n.rtol, n.steady, n.threads) == (50.0, 7, 1e-9, False, 2)
    assert type(n.max_steps) is int and type(n.rtol) is float


@pytest.mark.parametrize("kw, match", [
    (dict(t_end=0), r"`t_end` must be > 0"),
    (dict(t_end="100"), r"`t_end` must be a finite number > 0, got '100'"),
    (dict(rtol=1e-300), r"`rtol`"),
    (dict(atol=float("nan")), r"`atol` must be a finite number"),
    (dict(method="rk4"), r"`method` must be one of dopri5, dop853"),
    (dict(max_steps=2**63), r"`max_steps` must be an integer from 1 to 2\*\*63 - 1"),
    (dict(max_steps=2.5), r"`max_steps` must be an integer"),
    (dict(steady=1), r"`steady` must be True or False"),
    (dict(steady=True, t_end=10), r"with `steady` the run length is set by `t_max`"),
    (dict(steady_tol=-1), r"`steady_tol` must be a number > 0 \[m/s\]"),
    (dict(threads=0), r"`threads` must be an integer >= 1"),
    (dict(average_periods=True), r"`average_periods` must be an integer >= 1"),
])
def test_each_option_is_checked_in_one_line(kw, match):
    with pytest.raises(ValueError, match=match) as e:
        RunOptions(**kw)
    assert "\n" not in str(e.value)


def test_replace_checks_again_and_a_spec_names_its_keys():
    with pytest.raises(ValueError, match="`max_steps`"):
        RunOptions().replace(max_steps=0)
    with pytest.raises(SpecError, match=r"`system\.rtol`"):
        SystemSpec(rtol=1e-300)
    with pytest.raises(SpecError, match=r"`system\.method` must be one of"):
        SystemSpec(method="euler")
    s = SystemSpec(steady=True, t_max=500.0, rtol=1e-9)
    o = s.run_options(threads=2)
    assert (o.steady, o.t_max, o.t_end, o.rtol, o.threads) == (True, 500.0, None, 1e-9, 2)


def test_options_and_keywords_give_the_same_bits_and_not_both():
    systems = [build_system(dphi=d, theta0=[0.5, 2.5]) for d in (0.0, 1.0, 3.0)]
    a = run_ensemble(systems, 80.0, average_periods=4, rtol=1e-9, threads=1)
    b = run_ensemble(systems, options=RunOptions(t_end=80.0, average_periods=4, rtol=1e-9,
                                                 threads=1))
    assert np.array_equal(a.summary, b.summary, equal_nan=True)
    s1 = simulate(systems[1], 80.0, average_periods=4, sample_interval=None).summary
    s2 = simulate(systems[1], sample_interval=None,
                  options=RunOptions(t_end=80.0, average_periods=4)).summary
    assert s1.ubar == s2.ubar and s1.platform_amplitude == s2.platform_amplitude
    with pytest.raises(ValueError, match="give either `options` or `rtol`"):
        run_ensemble(systems, rtol=1e-9, options=RunOptions())
    with pytest.raises(TypeError, match="`options` must be a RunOptions"):
        run_ensemble(systems, options={"rtol": 1e-9})
