"""Fixtures shared by the tests, and the ``slow`` marker's option.

Reference implementations and ``random_system`` live in ``helpers.py`` (imported by the tests
that need them). ``make test`` runs everything; ``make test-fast`` runs ``-m "not slow"``.
"""

from __future__ import annotations

import math

import pytest


@pytest.fixture
def paper_system():
    """The paper's setup at dphi = pi with generic initial headings (not a symmetric set)."""
    from sleighsync import build_system

    return build_system(dphi=math.pi, theta0=[0.5, 2.5])
