"""The symbolic room: the equations of motion derived with sympy (:mod:`.derivation`), checked
against the compiled field (:mod:`.numeric`), printed as text, LaTeX or Python and compared with
the paper's printed equations (:mod:`.forms`).

sympy is optional (``pip install sleighsync[derive]``): importing this package does not need it;
every function that does says so in one line (:data:`SYMPY_MISSING`).
"""

from .derivation import SLEIGH_SYMBOLS, SYMPY_MISSING, Derivation, derive, require_sympy
from .forms import (
    BEGIN_MARK,
    END_MARK,
    comparison,
    equations,
    fixed_ground_limit,
    read_block,
    replace_block,
    table,
    tau_symbols,
    to_latex,
    to_python,
    to_text,
)
from .numeric import check, numeric_rhs, param_vector, random_case

__all__ = [
    "BEGIN_MARK", "END_MARK", "SLEIGH_SYMBOLS", "SYMPY_MISSING", "Derivation", "check",
    "comparison", "derive", "equations", "fixed_ground_limit", "numeric_rhs", "param_vector",
    "random_case", "read_block", "replace_block", "require_sympy", "table", "tau_symbols",
    "to_latex", "to_python", "to_text",
]
