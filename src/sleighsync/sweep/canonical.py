"""A sweep spec's canonical form as values: TOML text of a value, and where two canonical
spec dicts first differ."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)  # shortest repr round-trips exactly
    if isinstance(v, (int, str)):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def spec_difference(a: Any, b: Any, path: str = "") -> str | None:
    """First difference between two canonical spec dicts, as ``key: a != b`` (None if equal)."""
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        for k in list(a) + [k for k in b if k not in a]:
            p = f"{path}.{k}" if path else str(k)
            if k not in a or k not in b:
                return f"`{p}` is only in the {'old' if k in a else 'new'} spec"
            diff = spec_difference(a[k], b[k], p)
            if diff:
                return diff
        if list(a) != list(b):
            return f"`{path or 'spec'}`: keys in a different order"
        return None
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            diff = spec_difference(x, y, f"{path}[{i}]")
            if diff:
                return diff
        return None
    return None if a == b else f"`{path}`: {a!r} != {b!r}"
