"""A griffe extension for the API reference: the docstrings' Sphinx roles become links.

sleighsync's docstrings are numpy-style with Sphinx cross-reference roles
(``:func:`simulate```, ``:mod:`.floquet```, ``:data:`~sleighsync.limits.MAX_TASKS```), which
mkdocstrings would show verbatim. This extension rewrites each role into a mkdocstrings
cross-reference ``[text][full.path]`` when its target is an object that the reference renders
(every object on a public path), and into inline code otherwise, so that a strict build has no
dangling reference. Relative targets (``.floquet``) are resolved against the docstring's package,
bare names against the docstring's scope (its members and imports), as Sphinx would. RST simple
tables (``===  ===`` rules) become code blocks, which keeps their columns, and RST's ``::``
literal-block markers read as a colon.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:func|mod|class|meth|data|attr|exc|obj|const):`(~?)([^`]+)`")
RULE = re.compile(r"^\s*=+(?:\s+=+)+\s*$")


def _module(obj: griffe.Object) -> griffe.Module:
    while not obj.is_module:
        obj = obj.parent
    return obj  # type: ignore[return-value]


def _lookup(root: griffe.Module, path: str) -> griffe.Object | griffe.Alias | None:
    if path == root.path:
        return root
    if not path.startswith(root.path + "."):
        return None
    try:
        return root[path[len(root.path) + 1:]]
    except (KeyError, griffe.AliasResolutionError, griffe.CyclicAliasError):
        return None


def _resolve(obj: griffe.Object, target: str, root: griffe.Module) -> str | None:
    if target.startswith("."):
        mod = _module(obj)
        base = mod if mod.is_init_module else mod.parent
        rest = target[1:]
        while rest.startswith("."):
            base, rest = base.parent, rest[1:]
        return f"{base.path}.{rest}" if rest else base.path
    if target.startswith(root.path + ".") or target == root.path:
        return target
    first, _, rest = target.partition(".")
    scope: griffe.Object | None = obj
    while scope is not None:
        try:
            full = scope.resolve(first)
        except (griffe.NameResolutionError, ValueError):
            scope = scope.parent
            continue
        return f"{full}.{rest}" if rest else full
    return None


def _rendered(found: griffe.Object | griffe.Alias | None) -> bool:
    """Whether the reference shows ``found``: every object on a public path."""
    if found is None:
        return False
    try:
        target = found.final_target if found.is_alias else found
    except (griffe.AliasResolutionError, griffe.CyclicAliasError):
        return False
    return not any(part.startswith("_") for part in target.path.split("."))


def _rewrite(text: str, obj: griffe.Object, root: griffe.Module) -> str:
    def role(match: re.Match[str]) -> str:
        short, target = match.group(1) == "~", match.group(2).strip().removesuffix("()")
        label = target.rsplit(".", 1)[-1] if short or target.startswith(".") else target
        full = _resolve(obj, target, root)
        found = _lookup(root, full) if full else None
        if _rendered(found):
            return f"[`{label}`][{full}]"
        return f"`{label}`"

    text = ROLE.sub(role, text)
    lines, out, inside = text.splitlines(), [], 0
    for line in lines:  # an RST simple table has three rules: top, under the header, bottom
        if line.rstrip().endswith("::") and not line.strip().startswith(">>>"):
            # RST's literal-block marker: "text::" reads "text:", a lone "::" nothing (the
            # indented block after it is a code block in Markdown too)
            line = line.rstrip()[:-1] if line.strip() != "::" else ""
        if RULE.match(line):
            if inside == 0:
                out.append("```text")
            inside += 1
            out.append(line)
            if inside == 3:
                out.append("```")
                inside = 0
            continue
        out.append(line)
    if inside:
        out.append("```")
    return "\n".join(out)


class SphinxRoles(griffe.Extension):
    """Rewrite the Sphinx roles of every docstring of the package once it is loaded."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader,
                   **kwargs: Any) -> None:
        seen: set[int] = set()

        def visit(obj: griffe.Object) -> None:
            if id(obj) in seen:
                return
            seen.add(id(obj))
            if obj.docstring is not None:
                obj.docstring.value = _rewrite(obj.docstring.value, obj, pkg)
            for member in obj.members.values():
                if not member.is_alias:
                    visit(member)  # type: ignore[arg-type]

        visit(pkg)
