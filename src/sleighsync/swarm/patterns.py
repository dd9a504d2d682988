"""Named patterns of actuation phases and initial headings for N sleighs, and the platform's
scaling with N.

Phases (``phi_i`` of ``tau_i = B_i sin(Omega t + phi_i)``, sleighs numbered from 0 here):

``equal``           every ``phi_i = 0``;
``splay``           ``phi_i = 2 pi i / N`` (evenly around the circle);
``alternating``     ``0, pi, 0, pi, ...``;
``groups:K``        K groups of consecutive sleighs, as equal in size as N allows (the first
                    ``N mod K`` one larger), group ``g`` at ``2 pi g / K``; ``1 <= K <= N``;
``random[:SEED]``   uniform on ``[0, 2 pi)`` from NumPy's generator seeded with SEED (0 when
                    it is left out, so that a pattern always means the same phases);
a list              one value per sleigh, comma-separated, each a number or an expression in
                    ``pi`` (``"0,pi/2,pi"``).

For two sleighs ``alternating`` is the paper's ``dphi = pi`` and ``equal`` its ``dphi = 0``.

Initial headings (``theta0``): ``equal`` (every sleigh at 0), ``random[:SEED]`` (uniform on
``[0, 2 pi)``), or a list, as above.

The platform (:func:`scaled_platform`): ``fixed`` keeps the paper's M and K whatever N;
``per-sleigh`` makes both grow in proportion to N / 2, so that the total sleigh mass over the
platform mass and ``sqrt(K / M)`` (hence beta = Omega / sqrt(K / M)) stay those of the paper's
two sleighs: a fair comparison of swarms of different sizes on platforms built for them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..expressions import parse_number
from ..limits import MAX_SLEIGHS, check_n_sleighs

PHASE_PATTERNS = ("equal", "splay", "alternating", "groups:K", "random[:SEED]")
"""The named phase patterns (or a comma-separated list of values)."""
HEADING_PATTERNS = ("equal", "random[:SEED]")
"""The named initial-heading patterns (or a comma-separated list of values)."""
SCALINGS = ("fixed", "per-sleigh")
"""How the platform's mass and stiffness follow the number of sleighs."""

_TWO_PI = 2.0 * math.pi


def _seed(name: str, spec: str, rest: str) -> int:
    if not rest:
        return 0
    try:
        seed = int(rest)
    except ValueError:
        seed = -1
    if not 0 <= seed < 2 ** 63:
        raise ValueError(f"`{name}` = {spec!r}: the seed of random:SEED must be an integer in "
                         f"[0, 2**63), got {rest!r}")
    return seed


def _listed(name: str, spec: str | Sequence[Any], n: int) -> list[float]:
    values = spec.split(",") if isinstance(spec, str) else list(spec)
    if len(values) > MAX_SLEIGHS or len(values) != n:
        raise ValueError(f"`{name}` takes one value per sleigh ({n}), got {len(values):,}")
    out = []
    for i, v in enumerate(values):
        try:
            x = parse_number(v.strip() if isinstance(v, str) else v)
        except ValueError as exc:
            raise ValueError(f"`{name}`[{i + 1}]: {exc}") from None
        if not math.isfinite(x) or abs(x) > 1e6:
            raise ValueError(f"`{name}`[{i + 1}] must be a finite angle within 1e6 rad, got {x!r}")
        out.append(x)
    return out


def _pattern_text(name: str, spec: Any, allowed: Sequence[str]) -> str | None:
    """The pattern's name (lower case, stripped) when ``spec`` names one, None for a list."""
    if isinstance(spec, str) and "," not in spec:
        text = spec.strip().lower()
        head = text.split(":", 1)[0]
        if head in {a.split(":")[0].split("[")[0] for a in allowed}:
            return text
        try:  # a single number is a list of one
            parse_number(text)
        except ValueError:
            raise ValueError(f"`{name}` must be one of {', '.join(allowed)} or a comma-"
                             f"separated list of one value per sleigh, got {spec!r}") from None
    elif not isinstance(spec, (str, Sequence, np.ndarray)):
        raise TypeError(f"`{name}` must be a pattern name or a sequence of numbers, got "
                        f"{type(spec).__name__}")
    return None


def phase_pattern(spec: str | Sequence[Any], n: int) -> list[float]:
    """The phases [rad] of ``n`` sleighs for a pattern (module docstring) or a list; raises
    ``ValueError`` naming the pattern and what is allowed."""
    n = check_n_sleighs(n)
    text = _pattern_text("phases", spec, PHASE_PATTERNS)
    if text is None:
        return _listed("phases", spec, n)
    head, _, rest = text.partition(":")
    if head in ("equal", "splay", "alternating") and rest:
        raise ValueError(f"`phases` = {spec!r}: {head} takes no argument")
    if head == "equal":
        return [0.0] * n
    if head == "splay":
        return [_TWO_PI * i / n for i in range(n)]
    if head == "alternating":
        return [0.0 if i % 2 == 0 else math.pi for i in range(n)]
    if head == "random":
        rng = np.random.default_rng(_seed("phases", spec, rest))
        return rng.uniform(0.0, _TWO_PI, n).tolist()
    # groups:K
    try:
        k = int(rest)
    except ValueError:
        k = 0
    if not 1 <= k <= n:
        raise ValueError(f"`phases` = {spec!r}: groups:K needs an integer K in [1, {n}] (the "
                         f"number of sleighs), got {rest or 'none'!r}")
    sizes = [n // k + (1 if g < n % k else 0) for g in range(k)]
    return [_TWO_PI * g / k for g, size in enumerate(sizes) for _ in range(size)]


def heading_pattern(spec: str | Sequence[Any], n: int) -> list[float]:
    """The initial headings [rad] of ``n`` sleighs for ``equal``, ``random[:SEED]`` or a list."""
    n = check_n_sleighs(n)
    text = _pattern_text("theta0", spec, HEADING_PATTERNS)
    if text is None:
        return _listed("theta0", spec, n)
    head, _, rest = text.partition(":")
    if head == "equal":
        if rest:
            raise ValueError(f"`theta0` = {spec!r}: equal takes no argument")
        return [0.0] * n
    rng = np.random.default_rng(_seed("theta0", spec, rest))
    return rng.uniform(0.0, _TWO_PI, n).tolist()


def scaled_platform(scale: str, n: int, M: float, K: float) -> tuple[float, float]:
    """The platform mass and stiffness for ``n`` sleighs, from the two-sleigh ``M`` and ``K``:
    unchanged for ``fixed``, both times ``n / 2`` for ``per-sleigh`` (module docstring)."""
    n = check_n_sleighs(n)
    if scale not in SCALINGS:
        raise ValueError(f"`scale` must be one of {', '.join(SCALINGS)}, got {scale!r}")
    if scale == "fixed":
        return M, K
    return M * n / 2.0, K * n / 2.0
