"""The derivation in numbers: its right-hand side as a NumPy function, and the check against the
compiled field at random states and parameters (:mod:`sleighsync.engine.model`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import cache

import numpy as np

from .derivation import SLEIGH_SYMBOLS, derive, require_sympy


def param_vector(system) -> np.ndarray:
    """``[M, K, Omega, (m, I, b, c, c_r, B, phi) per sleigh]`` of a :class:`~sleighsync.System`."""
    p = [system.platform.M, system.platform.K, system.Omega]
    for s in system.sleighs:
        p += [getattr(s, k) for k in SLEIGH_SYMBOLS]
    return np.asarray(p, dtype=float)


@cache
def numeric_rhs(n: int) -> Callable[[float, Sequence[float], Sequence[float]], np.ndarray]:
    """The derived right-hand side as a NumPy function ``f(t, y, p)``.

    ``y`` holds the 4 + 5n dynamical states in the order of the compiled model, ``p`` is
    :func:`param_vector`.
    """
    sp = require_sympy()
    d = derive(n)
    f = sp.lambdify([d.t, d.state, d.params], d.rhs, modules="math", cse=True)

    def rhs(t: float, y: Sequence[float], p: Sequence[float]) -> np.ndarray:
        return np.array(f(float(t), list(map(float, y)), list(map(float, p))), dtype=float)

    return rhs


def random_case(n: int, rng: np.random.Generator):
    """One random parameter set (a validated ``System``), time and state for ``n`` sleighs.

    Masses and inertias are positive; ``b, c, c_r, K`` nonnegative and exactly 0 one time in
    ten each (the limits the formulas must survive); torque amplitude and phase of any sign.
    """
    from ..params import build_system

    def nonneg(scale: float, size: int | None = None):
        v = rng.uniform(0.0, scale, size)
        return np.where(rng.random(size) < 0.1, 0.0, v)

    per = {
        "m": rng.uniform(0.2, 3.0, n), "I": rng.uniform(0.2, 3.0, n), "b": nonneg(2.0, n),
        "c": nonneg(2.0, n), "c_r": nonneg(2.0, n), "B": rng.uniform(-3.0, 3.0, n),
        "phi": rng.uniform(-2 * math.pi, 2 * math.pi, n),
    }
    system = build_system(
        n_sleighs=n, **{k: [float(x) for x in v] for k, v in per.items()},
        M=float(rng.uniform(0.2, 3.0)), K=float(nonneg(3.0)), Omega=float(rng.uniform(0.1, 3.0)),
    )
    y = [*rng.uniform(-2.0, 2.0, 4)]
    for _ in range(n):
        y += [rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0), rng.uniform(-10.0, 10.0),
              *rng.uniform(-5.0, 5.0, 2)]
    return system, float(rng.uniform(0.0, 100.0)), np.asarray(y)


def check(n: int, samples: int = 200, seed: int = 0,
          progress: Callable[[int], None] | None = None) -> float:
    """Largest absolute difference between the derived and the compiled right-hand sides.

    Evaluates both at ``samples`` random states and parameter sets (:func:`random_case`);
    ``progress(k)`` is called after sample ``k``.
    """
    from ..engine.model import vector_field

    f_sym = numeric_rhs(n)
    rng = np.random.default_rng(seed)
    worst = 0.0
    for k in range(samples):
        system, t, y = random_case(n, rng)
        diff = np.abs(f_sym(t, y, param_vector(system)) - vector_field(system)(t, y))
        worst = max(worst, float(np.max(diff)))
        if progress is not None:
            progress(k + 1)
    return worst
