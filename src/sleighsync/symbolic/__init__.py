"""The symbolic room: the equations of motion derived with sympy, checked against the compiled
field, printed as text, LaTeX or Python, and compared with the paper's printed equations.

sympy is optional (``pip install sleighsync[derive]``): importing this package does not need it;
every function that does says so in one line (:data:`SYMPY_MISSING`).
"""

from .derivation import (
    BEGIN_MARK,
    END_MARK,
    SLEIGH_SYMBOLS,
    SYMPY_MISSING,
    Derivation,
    check,
    comparison,
    derive,
    equations,
    fixed_ground_limit,
    numeric_rhs,
    param_vector,
    random_case,
    read_block,
    replace_block,
    require_sympy,
    table,
    tau_symbols,
    to_latex,
    to_python,
    to_text,
)

__all__ = [
    "BEGIN_MARK", "END_MARK", "SLEIGH_SYMBOLS", "SYMPY_MISSING", "Derivation", "check",
    "comparison", "derive", "equations", "fixed_ground_limit", "numeric_rhs", "param_vector",
    "random_case", "read_block", "replace_block", "require_sympy", "table", "tau_symbols",
    "to_latex", "to_python", "to_text",
]
