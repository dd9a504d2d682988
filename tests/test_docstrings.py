"""The API reference renders true: every public function's and class's numpy ``Parameters``
section has one entry per parameter (a grouped ``a, b : float`` gave every member the first's
type and default in the rendered pages), names only parameters that exist, documents all of
them, and states the value of a default that the signature spells as a constant's name (the
pages showed ``DEFAULT_RTOL``). Read with griffe, as mkdocstrings reads them."""

from __future__ import annotations

import re
from pathlib import Path

import griffe
import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
SECTION = re.compile(r"Parameters\n-+\n(.*?)(?=\n\n[A-Z][A-Za-z ]+\n-+\n|\Z)", re.S)
ENTRY = re.compile(r"^(\*{0,2}\w+(?:, \*{0,2}\w+)*)\s*(?::.*)?$")
CONSTANT = re.compile(r"[A-Z_][A-Z_0-9]*")


def _objects():
    pkg = griffe.load("sleighsync", search_paths=[str(SRC)])
    stack = [pkg]
    while stack:
        obj = stack.pop()
        for m in obj.members.values():
            if m.is_alias or m.name.startswith("_"):
                continue
            if m.is_module or m.is_class:
                stack.append(m)
            if (m.is_function or m.is_class) and m.docstring and \
                    SECTION.search(m.docstring.value):
                yield m


def _signature(obj):
    if obj.is_class:
        init = obj.members.get("__init__")
        if init is None or init.is_alias:
            return None  # a dataclass: its fields are the parameters, checked elsewhere
        return init.parameters
    return obj.parameters


def _check(obj) -> list[str]:
    params = _signature(obj)
    if params is None:
        return []
    body = SECTION.search(obj.docstring.value).group(1)
    entries = [ENTRY.match(ln) for ln in body.splitlines() if ln and not ln[0].isspace()]
    problems = [f"grouped entry `{m.group(1)}`" for m in entries if m and "," in m.group(1)]
    documented = [n.strip().lstrip("*") for m in entries if m for n in m.group(1).split(",")]
    names = [p.name for p in params if p.name not in ("self", "cls")]
    problems += [f"`{d}` is not a parameter" for d in documented if d not in names]
    problems += [f"`{p.name}` is not documented" for p in params
                 if p.name not in ("self", "cls") and p.name not in documented
                 and p.kind.value not in ("variadic positional", "variadic keyword")]
    parsed = {p.name: p for s in obj.docstring.parse("numpy") if s.kind.value == "parameters"
              for p in s.value}
    for p in params:
        if p.default is not None and CONSTANT.fullmatch(str(p.default)):
            dp = parsed.get(p.name)
            if dp is not None and str(dp.value) == str(p.default):
                problems.append(f"`{p.name}`: the default shows as {p.default}, not its value")
    return problems


def test_every_parameters_section_renders_true():
    bad = {o.path: _check(o) for o in _objects()}
    bad = {k: v for k, v in bad.items() if v}
    assert not bad, "\n".join(f"{k}: {'; '.join(v)}" for k, v in sorted(bad.items()))


def test_the_check_catches_each_kind_of_defect(tmp_path):
    pkg = tmp_path / "pk"
    pkg.mkdir()
    (pkg / "__init__.py").write_text('''
D = 1e-8
def f(rtol: float = D, atol: float = D, x: int = 1):
    """Doc.

    Parameters
    ----------
    rtol, atol
        Tolerances.
    y
        Not a parameter.
    """
''')
    obj = griffe.load("pk", search_paths=[str(tmp_path)])["f"]
    problems = _check(obj)
    assert "grouped entry `rtol, atol`" in problems
    assert "`y` is not a parameter" in problems and "`x` is not documented" in problems
    assert "`rtol`: the default shows as D, not its value" in problems


@pytest.mark.parametrize("path", ["simulate.simulate", "engine.ensemble.run_ensemble"])
def test_the_front_doors_show_each_default_as_a_value(path):
    obj = griffe.load("sleighsync", search_paths=[str(SRC)])[path]
    parsed = {p.name: p for s in obj.docstring.parse("numpy") if s.kind.value == "parameters"
              for p in s.value}
    assert str(parsed["rtol"].annotation) == "float" and str(parsed["rtol"].value) == "1e-8"
    assert str(parsed["method"].annotation) == "str"
    assert str(parsed["method"].value) == '"dop853"'
