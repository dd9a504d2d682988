"""Half-period shooting modulo the reflection (stability/symmetric.py)."""

from __future__ import annotations

import numpy as np
import pytest

from sleighsync import build_system
from sleighsync.stability import symmetric as sym
from sleighsync.stability.floquet import find_orbit, period_map


@pytest.mark.parametrize("model", ["consistent", "as-printed", "as-printed-signfix"])
def test_the_half_map_squares_to_the_period_map(model):
    """H(H(r)) = P(r) from an arbitrary state (not an orbit): the reflection and half a
    forcing period together are a symmetry of each equation set."""
    s = build_system(model=model, dphi=0.7)
    rng = np.random.default_rng(3)
    r0 = find_orbit(s, guess_time=200.0, max_iter=0).state
    r = r0 + 0.05 * rng.standard_normal(len(r0))
    h1, _ = sym.half_map(s, r, columns=False, rtol=1e-12, atol=1e-14)
    h2, _ = sym.half_map(s, h1, columns=False, rtol=1e-12, atol=1e-14)
    p, _, _ = period_map(s, r, rtol=1e-12, atol=1e-14)
    assert np.max(np.abs(h2 - p)) < 1e-8


@pytest.mark.parametrize("dphi,regime", [(0.5, "opposed"), (3.0, "aligned")])
def test_symmetric_orbits_and_their_multipliers_match_full_period_shooting(dphi, regime):
    s = build_system(dphi=dphi)
    o = find_orbit(s, guess_time=2000.0)
    assert o.converged and o.regime == regime
    so = sym.solve(s, o.state)
    assert so.converged
    assert np.max(np.abs(so.state - o.state)) < 1e-7
    # the squares of the half-period multipliers are the nontrivial full-period ones
    full, half = np.asarray(o.nontrivial), so.multipliers
    assert len(full) == len(half)
    assert max(np.min(np.abs(half - z)) for z in full) < 1e-6
    assert max(np.min(np.abs(full - z)) for z in half) < 1e-6
    assert so.stable == o.stable


def test_the_half_period_shooting_is_regular_at_a_pitchfork():
    """At beta = 1 the opposed branch loses stability at dphi = 0.8852 (a multiplier +1):
    there the half-period multiplier is -1 and Newton still converges quadratically on the
    symmetric orbit."""
    from sleighsync.stability.continuation import continue_dphi

    c = continue_dphi(build_system(), starts=(0.0,), span=(0.0, 1.2), switch=False,
                      quiet=True)
    pf = next(b for b in c.bifurcations if b.kind.startswith("pitchfork"))
    s = build_system(dphi=pf.value)
    o = find_orbit(s, guess_time=3000.0)
    so = sym.solve(s, o.state)
    assert so.converged and so.residuals[-1] < 1e-10
    k = int(np.argmin(np.abs(so.half_multipliers + 1.0)))
    assert abs(so.half_multipliers[k] + 1.0) < 1e-4
