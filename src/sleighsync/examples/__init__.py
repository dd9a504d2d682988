"""Example sweep specs that ship with the package (``sleighsync example NAME`` prints one).

Each example is a TOML file in this folder; the comment lines it starts with are its
description. The same text is what :func:`text` returns, what ``sleighsync example NAME``
prints and what :func:`load` parses, so a spec written out with
``sleighsync example fig5 > fig5.toml`` runs exactly as ``load("fig5")`` does.

>>> from sleighsync import examples
>>> examples.names()
('fig5', 'sweep-small')
>>> spec = examples.load("fig5")          # a SweepSpec: run_sweep(spec, "fig5-out")
>>> spec.n_tasks
7200
"""

from __future__ import annotations

from importlib import resources
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the sweep room imports pandas and pyarrow: only load() needs it
    from ..sweep import SweepSpec

SUFFIX = ".toml"


def names() -> tuple[str, ...]:
    """The names of the shipped examples, sorted."""
    return tuple(sorted(f.name[:-len(SUFFIX)] for f in resources.files(__name__).iterdir()
                        if f.name.endswith(SUFFIX)))


def _file(name: str):
    if not isinstance(name, str) or name not in names():
        allowed = ", ".join(names())
        raise ValueError(f"example: unknown name {name!r}; allowed: {allowed}")
    return resources.files(__name__).joinpath(name + SUFFIX)


def text(name: str) -> str:
    """The TOML text of example ``name`` (one of :func:`names`)."""
    return _file(name).read_text(encoding="utf-8")


def description(name: str) -> str:
    """The one-line description of example ``name``: the comment lines it starts with, joined."""
    words = []
    for line in text(name).splitlines():
        if not line.startswith("#"):
            break
        words.append(line.lstrip("#").strip())
    return " ".join(w for w in words if w)


def load(name: str) -> SweepSpec:
    """Example ``name`` as a validated :class:`~sleighsync.sweep.SweepSpec`."""
    from ..sweep import SweepSpec

    return SweepSpec.from_toml(text(name), source=f"example {name}")


__all__ = ["description", "load", "names", "text"]
