"""Named handles on the parameters a continuation or an atlas may vary.

``parameter("beta", system)``, ``parameter("B_2", system)``: a :class:`Parameter` reads its
value from a :class:`~sleighsync.params.System` and returns a new, validated system with
another value. Names are those of :mod:`sleighsync.params` (one declaration each) plus
``dphi``, the torque phase difference (``phi_i = phi_1 + (i - 1) dphi``). A per-sleigh name
takes a 1-based sleigh index after an underscore, ``B_2`` for the second sleigh, the spelling of
the tables' columns and the sweep axes (``B[2]`` is read the same); without an index it sets
every sleigh. Initial values (``theta0``, ``u0``, ...)
are refused: they choose an orbit, they do not change one.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace

from ..expressions import short_repr
from ..params import FORCING_PARAMS, PLATFORM_PARAMS, SLEIGH_PARAMS, System

SLEIGH_NAMES = ("m", "I", "b", "c", "c_r", "B", "phi")
"""Per-sleigh parameters that enter the vector field (an index, ``B_2``, picks one sleigh)."""
PLATFORM_NAMES = ("M", "K")
FORCING_NAMES = ("beta", "Omega")
NAMES = ("dphi",) + FORCING_NAMES + PLATFORM_NAMES + SLEIGH_NAMES
"""Every name :func:`parameter` accepts (per-sleigh ones also with an index)."""
DETUNING = ("dOmega",)
"""Per-sleigh forcing detuning: a continuation needs periodic forcing, so it is not varied."""
INITIAL_VALUES = tuple(k for k in (*SLEIGH_PARAMS, *PLATFORM_PARAMS)
                       if k not in SLEIGH_NAMES + PLATFORM_NAMES + DETUNING)

_PATTERN = re.compile(r"^\s*([A-Za-z_][A-Za-z_0-9]*)\s*(?:\[\s*([^\]]*)\s*\])?\s*$")
_SUFFIX = re.compile(r"^(.+)_(\d+)$")  # B_2, c_r_1: a name and a 1-based sleigh index


@dataclass(frozen=True)
class Parameter:
    """One parameter of a system: ``name`` and, for a per-sleigh one, ``index`` (0-based;
    ``None``: every sleigh)."""

    name: str
    index: int | None = None

    @property
    def label(self) -> str:
        """The name as tables and sweep axes spell it: ``beta``, ``B``, ``B_2`` (1-based)."""
        return self.name if self.index is None else f"{self.name}_{self.index + 1}"

    @property
    def unit(self) -> str:
        """The unit of the parameter (``rad`` for dphi; ``""`` for beta, which has none)."""
        if self.name == "dphi":
            return "rad"
        decl = {**SLEIGH_PARAMS, **PLATFORM_PARAMS, **FORCING_PARAMS}[self.name]
        return decl.unit

    @property
    def periodic(self) -> bool:
        """A phase: values ``2 pi`` apart give the same system."""
        return self.name in ("dphi", "phi")

    def get(self, system: System) -> float:
        """The value in ``system`` (for ``beta``: ``Omega / sqrt(K / M)``)."""
        if self.name == "dphi":
            return float(system.dphi)
        if self.name == "beta":
            return float(system.beta)
        if self.name == "Omega":
            return float(system.Omega)
        if self.name in PLATFORM_NAMES:
            return float(getattr(system.platform, self.name))
        vals = system.sleigh_values(self.name)
        return float(vals[0] if self.index is None else vals[self.index])

    def set(self, system: System, value: float) -> System:
        """``system`` with this parameter at ``value`` (``ValueError`` out of its bounds)."""
        v = float(value)
        if self.name == "dphi":
            phi0 = system.sleighs[0].phi
            sl = tuple(replace(s, phi=phi0 + i * v) for i, s in enumerate(system.sleighs))
            return replace(system, sleighs=sl)
        if self.name == "beta":
            return replace(system, forcing=replace(system.forcing, beta=v))
        if self.name == "Omega":
            return replace(system, forcing=replace(system.forcing, Omega=v))
        if self.name in PLATFORM_NAMES:
            return replace(system, platform=replace(system.platform, **{self.name: v}))
        sl = tuple(replace(s, **{self.name: v}) if self.index in (None, i) else s
                   for i, s in enumerate(system.sleighs))
        return replace(system, sleighs=sl)


def allowed_text() -> str:
    """The names :func:`parameter` accepts, as one line for messages and ``--help``."""
    return (", ".join(NAMES) + " (per-sleigh ones, " + ", ".join(SLEIGH_NAMES)
            + ", also with a 1-based sleigh index, e.g. B_2)")


def parameter(text: str | Parameter, system: System | None = None) -> Parameter:
    """Parse ``text`` (``"beta"``, ``"B_2"`` or ``"B[2]"``) into a :class:`Parameter` valid for
    ``system``.

    Raises ``ValueError`` naming the input and what is allowed: an unknown name, an initial
    value, an index on a global parameter or outside ``1..n``, ``dphi`` for a single sleigh,
    ``beta`` when the system gives ``Omega`` (then ``beta`` does not enter), a per-sleigh name
    without an index when the sleighs' values differ.
    """
    if isinstance(text, Parameter):
        p = text
    else:
        if not isinstance(text, str):
            raise TypeError(f"a parameter name must be a string, got {type(text).__name__}")
        m = _PATTERN.match(text)
        if m is None:
            raise ValueError(f"unknown parameter {short_repr(text)}; allowed: {allowed_text()}")
        name, idx = m.group(1), m.group(2)
        suffixed = _SUFFIX.match(name)
        if idx is None and name not in NAMES and suffixed and suffixed.group(1) in (
                *SLEIGH_NAMES, *DETUNING, *INITIAL_VALUES, *PLATFORM_NAMES, *FORCING_NAMES,
                "dphi"):
            name, idx = suffixed.group(1), suffixed.group(2)
        if name in DETUNING:
            raise ValueError(f"`{name}` detunes the sleighs' forcing, and orbits and their "
                             "continuation need periodic forcing (one frequency); vary "
                             f"`Omega` instead; allowed: {allowed_text()}")
        if name in INITIAL_VALUES:
            raise ValueError(f"`{name}` is an initial value: it selects an orbit and does not "
                             f"change one, so it cannot be varied; allowed: {allowed_text()}")
        if name not in NAMES:
            raise ValueError(f"unknown parameter {short_repr(text)}; allowed: {allowed_text()}")
        index = None
        if idx is not None:
            if name not in SLEIGH_NAMES:
                raise ValueError(f"`{name}` is not a per-sleigh parameter: it takes no index "
                                 f"(got {short_repr(text)}); per-sleigh: "
                                 + ", ".join(SLEIGH_NAMES))
            if not re.fullmatch(r"\d+", idx):
                raise ValueError(f"the sleigh index in {short_repr(text)} must be an integer "
                                 ">= 1")
            index = int(idx) - 1
            if index < 0:
                raise ValueError(f"the sleigh index in {short_repr(text)} must be >= 1 "
                                 "(sleighs are numbered from 1)")
        p = Parameter(name, index)
    if system is not None:
        check(p, system)
    return p


def check(p: Parameter, system: System) -> None:
    """``ValueError`` when ``p`` cannot be varied in ``system``."""
    if p.index is not None and p.index >= system.n:
        raise ValueError(f"`{p.label}`: the system has {system.n} sleigh"
                         f"{'s' if system.n != 1 else ''} (indices 1..{system.n})")
    if p.name == "dphi" and system.n < 2:
        raise ValueError("`dphi` needs at least two sleighs")
    if p.name == "beta" and system.holds == "Omega":
        raise ValueError("`beta` does not enter when Omega is given (Omega is held); vary "
                         "Omega, or give beta instead of Omega")
    if p.name == "beta" and system.platform.K == 0.0:
        raise ValueError("`beta` is undefined when K = 0; vary Omega")
    if p.name in SLEIGH_NAMES and p.index is None and p.name != "phi":
        vals = system.sleigh_values(p.name)
        if any(v != vals[0] for v in vals):
            raise ValueError(f"`{p.name}` differs between the sleighs "
                             f"({', '.join(f'{v:g}' for v in vals)}): name one, e.g. "
                             f"`{p.name}_1`")
    if p.name == "phi" and p.index is None:
        raise ValueError("`phi` needs a sleigh index (e.g. `phi_2`); for the phase difference "
                         "vary `dphi`")
    if p.name == "dphi" and system.n > 2:
        ph = system.sleigh_values("phi")
        d = ph[1] - ph[0]
        if any(abs(math.remainder(ph[i] - ph[0] - i * d, 2 * math.pi)) > 1e-12
               for i in range(system.n)):
            raise ValueError("`dphi` sets phi_i = phi_1 + (i - 1) dphi, but the phases of this "
                             "system are not equally spaced; vary one `phi_i` instead")
