"""Angles on the circle: the project's one wrapping rule, for scalars and arrays."""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(a):
    """Wrap to (-pi, pi] (a float for a scalar, an array for an array)."""
    w = np.remainder(np.asarray(a, dtype=float) + math.pi, TWO_PI) - math.pi
    w = np.where(w <= -math.pi, w + TWO_PI, w)
    return float(w) if np.ndim(w) == 0 else w


def wrap_half_turn(a):
    """Wrap to (-pi/2, pi/2]: the mean of two angles is only defined modulo pi."""
    w = np.remainder(np.asarray(a, dtype=float) + math.pi / 2, math.pi) - math.pi / 2
    w = np.where(w <= -math.pi / 2, w + math.pi, w)
    return float(w) if np.ndim(w) == 0 else w
