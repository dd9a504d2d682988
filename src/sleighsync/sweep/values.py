"""The values of a sweep spec: one-line refusals (:class:`SpecError`) naming the TOML key, and
the small validators of numbers, counts, sleigh counts, parameter values and tables that
:mod:`.spec` builds a spec from.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

from ..expressions import NumberError, parse_number, short_repr
from ..limits import MAX_SLEIGHS, check_n_sleighs
from ..params import ALL_PARAMS, SLEIGH_PARAMS

MAX_INDEX = 2**53
"""The largest count in a spec (grid points, draws, tasks per chunk, steps): every index of a
grid must be exact as a float, and no larger count could ever run."""


class SpecError(ValueError):
    """A bad sweep spec; the message is one line naming the key."""


# ---------------------------------------------------------------------------------------------
# small validators; ``key`` is the dotted TOML path used in messages
def _number(value: Any, key: str) -> float:
    try:
        v = parse_number(value)
    except NumberError as exc:
        why = f" ({exc.reason})" if exc.reason else ""
        raise SpecError(f"`{key}` must be a number or a pi expression, got "
                        f"{short_repr(value)}{why}") from None
    if not math.isfinite(v):
        raise SpecError(f"`{key}` must be finite, got {short_repr(value)}")
    return v


def _int(value: Any, key: str, low: int, high: int | None = MAX_INDEX) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise SpecError(f"`{key}` must be an integer >= {low}, got {short_repr(value)}")
    if value < low:
        raise SpecError(f"`{key}` must be an integer >= {low}, got {value}")
    if high is not None and value > high:
        # (str() of an int beyond 4,300 digits raises; its bit length says how long it is)
        shown = f"{value:,}" if value < 10**15 else \
            f"an integer of about {int((value.bit_length() - 1) * math.log10(2)) + 1:,} digits"
        raise SpecError(f"`{key}` must be an integer in [{low}, {high:,}], got {shown}")
    return int(value)


def _sleighs(value: Any, key: str) -> int:
    """A number of sleighs, within :data:`~sleighsync.limits.MAX_SLEIGHS`."""
    try:
        return check_n_sleighs(_int(value, key, 1, None), key)
    except SpecError:
        raise
    except ValueError as exc:
        raise SpecError(str(exc)) from None


def sleigh_axis(name: str) -> tuple[str, int] | None:
    """``(parameter, sleigh number)`` for the name of an axis that varies one sleigh's value
    of a per-sleigh parameter (``dOmega_2``: sleigh 2's detuning), else ``None``."""
    m = re.fullmatch(r"(.+)_([1-9][0-9]*)", name)
    if m and m.group(1) in SLEIGH_PARAMS:
        return m.group(1), int(m.group(2))
    return None


def _check_param(name: str, value: float, key: str) -> float:
    """Check ``value`` against the bounds declared for parameter ``name``."""
    if name not in ALL_PARAMS and (sa := sleigh_axis(name)) is not None:
        name = sa[0]
    if name in ALL_PARAMS:
        try:
            return ALL_PARAMS[name].check(value)
        except ValueError as exc:
            raise SpecError(f"`{key}`: {exc}") from None
    return value


def _unknown_keys(table: Mapping[str, Any], allowed: Sequence[str], key: str) -> None:
    for k in table:
        if k not in allowed:
            where = f"{key}.{k}" if key else k
            raise SpecError(f"`{where}`: unknown key; allowed: {', '.join(allowed)}")


def _table(value: Any, key: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise SpecError(f"`{key}` must be a table, got {short_repr(value)}")
    return value


def _param_value(name: str, value: Any, key: str) -> float | tuple[float, ...]:
    """A parameter value: a number, or (per-sleigh parameters only) a list, one per sleigh."""
    if isinstance(value, (list, tuple)):
        if name not in SLEIGH_PARAMS:
            raise SpecError(f"`{key}` takes one number ({name} is not a per-sleigh parameter), "
                            f"got a list")
        if not value:
            raise SpecError(f"`{key}` must hold one value per sleigh, got an empty list")
        if len(value) > MAX_SLEIGHS:
            raise SpecError(f"`{key}` takes one value or one per sleigh (at most "
                            f"{MAX_SLEIGHS}), got {len(value):,} values")
        return tuple(_check_param(name, _number(v, f"{key}[{i}]"), f"{key}[{i}]")
                     for i, v in enumerate(value))
    return _check_param(name, _number(value, key), key)
