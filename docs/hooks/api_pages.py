"""mkdocs hook: the API reference lists every public module, found in the source tree.

A page of ``docs/`` that holds the marker ``<!-- api-modules: PACKAGE -->`` gets one
mkdocstrings block (``::: module``) for ``PACKAGE`` and for each of its public modules and
subpackages, recursively (public: no path component starts with ``_``). The marker for the
top-level package, ``<!-- api-modules: sleighsync -->``, takes the top-level modules and every
subpackage that no other marker claims, so that a new room of the package is in the reference
from the day it is added, before it has a page of its own. The modules are read from the files
(nothing is imported); the docstrings are read by mkdocstrings (griffe).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

from mkdocs.exceptions import PluginError

PACKAGE = "sleighsync"
SRC = Path(__file__).resolve().parents[2] / "src"
MARKER = re.compile(r"<!-- api-modules: ([\w.]+) -->")
EXPORTS = "<!-- api-exports -->"

_claimed: set[str] = set()


def _public(name: str) -> bool:
    return not name.startswith("_")


def _children(package: str) -> tuple[list[str], list[str]]:
    """The public modules and the public subpackages directly in ``package``."""
    folder = SRC.joinpath(*package.split("."))
    if not (folder / "__init__.py").is_file():
        raise PluginError(f"api-modules: {package} is not a package in {SRC}")
    modules = sorted(f"{package}.{p.stem}" for p in folder.glob("*.py")
                     if _public(p.stem) and p.stem != "__init__")
    packages = sorted(f"{package}.{p.name}" for p in folder.iterdir()
                      if p.is_dir() and _public(p.name) and (p / "__init__.py").is_file())
    return modules, packages


def _tree(package: str) -> list[str]:
    modules, packages = _children(package)
    out = [package, *modules]
    for sub in packages:
        out += _tree(sub)
    return out


def public_modules() -> list[str]:
    """Every public module and package of sleighsync (what the reference must show)."""
    return _tree(PACKAGE)


def on_files(files, config, **kwargs):
    _claimed.clear()
    for f in files.documentation_pages():
        text = Path(f.abs_src_path).read_text(encoding="utf-8") if f.abs_src_path else ""
        _claimed.update(p for p in MARKER.findall(text) if p != PACKAGE)
    return files


FIRST = ("params", "simulate")
"""The top-level modules a page of them opens with: the front doors (build_system, simulate),
before the helpers the rest of the package shares."""


def _expand(package: str) -> list[str]:
    if package != PACKAGE:
        return _tree(package)
    modules, packages = _children(PACKAGE)
    first = [f"{PACKAGE}.{m}" for m in FIRST]
    modules = [m for m in first if m in modules] + [m for m in modules if m not in first]
    unclaimed = [p for p in packages if p not in _claimed]
    return [*modules, *(m for p in unclaimed for m in _tree(p))]


def exports() -> list[tuple[str, str]]:
    """``(name, where it is defined)`` for each name of ``sleighsync.__all__``, read from the
    package's ``__init__.py`` (its ``__all__``, its ``from .module import name`` lines, also
    those under ``if TYPE_CHECKING:`` for the names it loads lazily)."""
    tree = ast.parse((SRC / PACKAGE / "__init__.py").read_text(encoding="utf-8"))
    names: list[str] = []
    origin: dict[str, str] = {}
    nodes = [m for n in tree.body for m in (n.body if isinstance(n, ast.If) else [n])]
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module:
            for alias in node.names:
                origin[alias.asname or alias.name] = f"{PACKAGE}.{node.module}.{alias.name}"
        elif isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            names = list(ast.literal_eval(node.value))
    missing = [n for n in names if n not in origin and not n.startswith("__")]
    if missing:
        raise PluginError(f"api-exports: no `from .module import` line for {missing}")
    return [(n, origin[n]) for n in names if not n.startswith("__")]


def _exports_table() -> str:
    rows = [f"| [`{name}`][{path}] | `{path.rsplit('.', 1)[0]}` |" for name, path in exports()]
    return "\n".join(["| name | defined in |", "|---|---|", *rows]) + "\n"


def on_page_markdown(markdown: str, page, **kwargs) -> str:
    def block(match: re.Match[str]) -> str:
        return "\n\n".join(f"::: {name}" for name in _expand(match.group(1))) + "\n"

    markdown = markdown.replace(EXPORTS, _exports_table())
    return MARKER.sub(block, markdown)
