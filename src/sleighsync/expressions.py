"""Numbers and small arithmetic expressions in ``pi`` as users type them (``"3*pi/2"``), and
short reprs of any input for messages.

:func:`parse_number` parses, never evaluates: an expression is an AST of numbers, ``pi``,
``tau``, ``e`` and the four operations and powers, bounded in length and depth.
"""

from __future__ import annotations

import ast
import math
import numbers
import operator
import re
import reprlib
from typing import Any

import numpy as np

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow}
_UNOPS = {ast.UAdd: operator.pos, ast.USub: operator.neg}
_NAMES = {"pi": math.pi, "tau": 2 * math.pi, "e": math.e}
MAX_EXPRESSION_LENGTH = 1000
"""Longest expression :func:`parse_number` reads (characters): a number is never that long."""
MAX_EXPRESSION_DEPTH = 50
"""Most nested operations :func:`parse_number` evaluates; the evaluator recurses, and a 1000-deep
expression would reach Python's recursion limit."""


class NumberError(ValueError):
    """Not a number; ``reason`` says why when that is more than "not a number" (else None)."""

    ALLOWED = "allowed: a finite number or an arithmetic expression in pi, e.g. 3*pi/2"

    def __init__(self, text: Any, reason: str | None = None) -> None:
        super().__init__(f"not a number: {short_repr(text)}" + (f" ({reason})" if reason else "")
                         + f"; {self.ALLOWED}")
        self.reason = reason


_REPR = reprlib.Repr()  # keyword arguments need Python 3.12
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 3, 8, 8, 8
_REPR.maxother, _REPR.maxlong, _REPR.maxstring = 60, 60, 60


def short_repr(value: Any, limit: int = 60) -> str:
    """``repr(value)`` for messages: a long string is cut to ``limit`` characters (its length
    said), a container to its first items (never building the whole repr of a huge input)."""
    if isinstance(value, str):
        r = repr(value)
        return r if len(r) <= limit else f"{r[:limit]}... ({len(value):,} characters)"
    if isinstance(value, np.ndarray) and value.ndim > 0:
        return f"an array of shape {value.shape}" if value.size > 8 else \
            f"array({value.tolist()!r})"
    return " ".join(_REPR.repr(value).split())  # one line, whatever the object's repr


def _is_bool(value: Any) -> bool:
    return isinstance(value, (bool, np.bool_))


def _depth(tree: ast.AST) -> int:
    """Nested operations in an expression (``-(1 + 2)``: 2), counted without recursion (a deep
    tree must not exhaust the stack)."""
    deepest, stack = 0, [(tree, 0)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        stack.extend((child, d + 1) for child in ast.iter_child_nodes(node)
                     if isinstance(child, ast.expr))
    return deepest - 1  # the leaves (numbers, names) are no operation


def parse_number(text: Any) -> float:
    """Parse a number or a small arithmetic expression in ``pi`` (``"3*pi/2"``, ``"-pi/4"``).

    Takes a real number (Python or NumPy scalar, 0-d array) or a string of at most
    :data:`MAX_EXPRESSION_LENGTH` characters and :data:`MAX_EXPRESSION_DEPTH` levels. Raises
    :class:`NumberError` (a ``ValueError``) for anything else, bools, complex numbers and
    results, and results too large for a float; never evaluates arbitrary code.
    """
    if _is_bool(text):
        raise NumberError(text, "a bool")
    if isinstance(text, np.ndarray) and text.ndim == 0:
        text = text.item()
    if isinstance(text, numbers.Real) and not _is_bool(text):
        try:
            return float(text)
        except OverflowError:
            raise NumberError(text, "too large for a float") from None
    if isinstance(text, numbers.Complex):
        raise NumberError(text, "complex")
    if not isinstance(text, str) or not text.strip():
        raise NumberError(text)
    if len(text) > MAX_EXPRESSION_LENGTH:
        raise NumberError(text, f"at most {MAX_EXPRESSION_LENGTH} characters allowed")

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id.lower() in _NAMES:
            return _NAMES[node.id.lower()]
        if isinstance(node, ast.Name) and node.id.lower() in ("nan", "inf", "infinity"):
            raise NumberError(text, "not finite")
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            value = _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        elif isinstance(node, ast.UnaryOp) and type(node.op) in _UNOPS:
            value = _UNOPS[type(node.op)](ev(node.operand))
        else:
            raise NumberError(text)
        if isinstance(value, complex):  # (-1) ** 0.5
            raise NumberError(text, "the result is complex")
        return value

    # implicit multiplication as people write it: "3pi/2" -> "3*pi/2", "2pi" -> "2*pi"
    src = re.sub(r"(\d)\s*(pi|tau)\b", r"\1*\2", text.strip(), flags=re.IGNORECASE)
    try:
        tree = ast.parse(src, mode="eval")
    except (SyntaxError, ValueError):
        raise NumberError(text) from None
    except (RecursionError, MemoryError):  # the parser's own nesting limit
        raise NumberError(text, f"nested deeper than {MAX_EXPRESSION_DEPTH} levels") from None
    if _depth(tree) > MAX_EXPRESSION_DEPTH:
        raise NumberError(text, f"nested deeper than {MAX_EXPRESSION_DEPTH} levels")
    try:
        value = ev(tree)
    except ZeroDivisionError:
        raise NumberError(text, "division by zero") from None
    except OverflowError:  # 10**10**10
        raise NumberError(text, "too large for a float") from None
    except TypeError:
        raise NumberError(text) from None
    return float(value)
