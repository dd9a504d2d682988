"""Frozen, validated parameter objects.

Every parameter is declared once, in :data:`SLEIGH_PARAMS` / :data:`PLATFORM_PARAMS` /
:data:`FORCING_PARAMS`, with its default, bounds, unit and description. That one declaration
drives validation (``ValueError`` naming the parameter and the allowed range), the CLI's
``--param NAME=VALUE`` flags, and the metadata written next to results.

Defaults are those of the paper: every physical constant 1, two sleighs, ``phi = (0, dphi)``.
The default initial headings are generic, :func:`default_theta0` (``(0.5, 2.5)`` for two
sleighs), never one of the symmetric invariant sets a run would stay on forever
(:func:`symmetric_start` finds those).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from .expressions import NumberError, parse_number, short_repr
from .limits import MAX_SLEIGHS, check_n_sleighs

MODELS = ("consistent", "as-printed", "as-printed-signfix", "fixed")
"""Equation sets: derived consistently (default), printed (18)-(25), printed with the torque sign
of (25) fixed, and one sleigh per immovable ground, equations (2)-(3)."""


@dataclass(frozen=True)
class Param:
    """Declaration of one parameter: the single source of truth for validation and the CLI."""

    name: str
    default: float
    description: str
    unit: str = ""
    low: float | None = None  # lower bound
    low_open: bool = False  # True: value must be > low; False: >= low
    angle: bool = False  # accepts ``pi`` expressions; informative only
    rule: str = ""  # a default that is a rule rather than a number (``default`` is then NaN)
    magnitude: float | None = None  # |value| <= magnitude (the angles: MAX_ANGLE)

    def allowed(self, sized: bool = True) -> str:
        """The allowed values in words, for messages and ``sleighsync params``:
        ``"a finite number"``, or with its lower bound: ``"a finite number > 0"`` (an open
        bound), ``"a finite number >= 0"``, or with a bound on its size: ``"a finite number,
        |theta0| <= 1e+06"`` (``sized=False``: without that bound, for a value that is no
        number at all)."""
        if self.low is None:
            text = "a finite number"
        else:
            text = f"a finite number {'>' if self.low_open else '>='} {self.low:g}"
        if self.magnitude is not None and sized:
            text += f", |{self.name}| <= {self.magnitude:g}"
        return text

    def check(self, value: Any, where: str = "") -> float:
        """Return ``value`` as a float, or raise ``ValueError`` naming the parameter.

        ``value``: a real number (Python or NumPy scalar, 0-d array) or a ``pi`` expression;
        bools and complex numbers are refused.
        """
        label = f"{self.name}{where}"
        try:
            v = parse_number(value)
        except NumberError as exc:
            why = f" ({exc.reason})" if exc.reason else ""
            raise ValueError(
                f"`{label}` must be {self.allowed(False)}, got {short_repr(value)}{why}"
            ) from None
        if not math.isfinite(v):
            raise ValueError(f"`{label}` must be {self.allowed(False)}, got {v}")
        if self.low is not None and (v <= self.low if self.low_open else v < self.low):
            raise ValueError(f"`{label}` must be {self.allowed()}, got {v:g}")
        if self.magnitude is not None and abs(v) > self.magnitude:
            raise ValueError(f"`{label}` must be {self.allowed()}, got {v:g}"
                             + (" (an angle that large has lost its fraction of a turn: "
                                "give it modulo 2 pi)" if self.angle else ""))
        return v


MAX_ANGLE = 1e6
"""Largest ``|theta0|`` and ``|phi|`` [rad]. A float near 1e6 still resolves 1.2e-10 rad
(its ulp); near 1e16 its spacing exceeds 2 pi, so ``theta0 = 1e300`` is no direction at all
(the sleigh's heading would never change in the engine's sums): such angles are refused, and
one of 2 pi k + r is given as r."""


SLEIGH_PARAMS: dict[str, Param] = {
    p.name: p
    for p in (
        Param("m", 1.0, "sleigh mass", "kg", 0.0, True),
        Param("I", 1.0, "sleigh moment of inertia about its centre of mass", "kg m^2", 0.0, True),
        Param("b", 1.0, "distance from the knife-edge contact P to the centre of mass", "m", 0.0),
        Param("c", 1.0, "viscous damping of the forward speed u", "N s/m", 0.0),
        Param("c_r", 1.0, "viscous damping of the yaw rate omega", "N m s/rad", 0.0),
        Param("B", 1.0, "amplitude of the rotor torque tau = B sin(Omega t + phi)", "N m"),
        Param("phi", 0.0, "phase of the rotor torque", "rad", angle=True,
              magnitude=MAX_ANGLE),
        Param("dOmega", 0.0, "detuning: the torque is B sin((Omega + dOmega) t + phi), "
              "Omega + dOmega > 0; not 0, the forcing has no common period (orbit, continue, "
              "basins, steady runs refuse it)", "rad/s"),
        Param("theta0", math.nan, "initial heading (the default, (0.5, 2.5) for two sleighs, "
              "never starts on a symmetric invariant set)", "rad", angle=True,
              rule="0.5+2(i-1) mod 2pi", magnitude=MAX_ANGLE),
        Param("u0", 0.0, "initial forward speed relative to the platform", "m/s"),
        Param("omega0", 0.0, "initial yaw rate", "rad/s"),
        Param("x0", 0.0, "initial x of the centre of mass relative to the platform centre "
              "(positions do not enter the dynamics)", "m"),
        Param("y0", 0.0, "initial y of the centre of mass relative to the platform centre", "m"),
    )
}
"""The per-sleigh parameters by name, each declared once (default, description, unit, lower
bound); each takes one value for every sleigh or one per sleigh."""

PLATFORM_PARAMS: dict[str, Param] = {
    p.name: p
    for p in (
        Param("M", 1.0, "platform mass", "kg", 0.0, True),
        Param("K", 1.0, "stiffness of each of the four springs (restoring force -2K X)", "N/m",
              0.0),
        Param("X0", 0.0, "initial platform displacement X", "m"),
        Param("Y0", 0.0, "initial platform displacement Y", "m"),
        Param("Xdot0", 0.0, "initial platform velocity along X", "m/s"),
        Param("Ydot0", 0.0, "initial platform velocity along Y", "m/s"),
    )
}
"""The platform's parameters by name: mass, spring stiffness, initial displacement and velocity."""

FORCING_PARAMS: dict[str, Param] = {
    p.name: p
    for p in (
        Param("beta", 1.0, "the paper's frequency ratio Omega/sqrt(K/M) (held when K or M "
              "change unless Omega is given; the natural frequency is sqrt(2K/M))", "",
              0.0, True),
        Param("Omega", math.nan, "forcing frequency (overrides beta when given; then held "
              "when K or M change)", "rad/s", 0.0, True, rule="beta*sqrt(K/M)"),
    )
}
"""The forcing's parameters by name: ``beta`` and ``Omega``."""

ALL_PARAMS: dict[str, Param] = {**SLEIGH_PARAMS, **PLATFORM_PARAMS, **FORCING_PARAMS}
"""Every declared parameter by name (per sleigh, platform, forcing): the names ``--param
NAME=VALUE`` accepts."""


# --------------------------------------------------------------------------------------------
DEFAULT_THETA0_RULE = "theta0_i = 0.5 + 2 (i - 1) rad, wrapped to [0, 2 pi)"
"""How the default initial headings are chosen (recorded in sweep specs that rely on it)."""


def default_theta0(n: int) -> list[float]:
    """The default initial headings of ``n`` sleighs: ``0.5 + 2 (i - 1)`` rad wrapped to
    ``[0, 2 pi)``, i.e. ``(0.5, 2.5)`` for two sleighs, ``(0.5, 2.5, 4.5)`` for three.

    Generic on purpose: no two headings are equal or opposite (for up to 256 sleighs, the
    limit, none comes within 0.0088 rad of it), so the default never starts on a symmetric
    invariant set (see :func:`symmetric_start`). For two
    sleighs at the paper's constants, Δφ = 0 settles in the opposed-heading state and Δφ = π in
    the paper's anti-phase synchronization, both with ū ≈ 0.097 m/s.
    """
    return [math.fmod(0.5 + 2.0 * i, 2.0 * math.pi) for i in range(n)]


# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Sleigh:
    """One Chaplygin sleigh with its rotor torque ``tau = B sin(Omega t + phi)``."""

    m: float = 1.0
    I: float = 1.0  # noqa: E741 - the paper's symbol
    b: float = 1.0
    c: float = 1.0
    c_r: float = 1.0
    B: float = 1.0
    phi: float = 0.0
    theta0: float = 0.5
    u0: float = 0.0
    omega0: float = 0.0
    x0: float = 0.0
    y0: float = 0.0
    dOmega: float = 0.0  # noqa: N815 - Omega is the paper's symbol

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, SLEIGH_PARAMS[f.name].check(getattr(self, f.name)))


@dataclass(frozen=True)
class Platform:
    """The spring-mounted platform: mass ``M``, four springs of stiffness ``K`` each."""

    M: float = 1.0
    K: float = 1.0
    X0: float = 0.0
    Y0: float = 0.0
    Xdot0: float = 0.0
    Ydot0: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, PLATFORM_PARAMS[f.name].check(getattr(self, f.name)))


@dataclass(frozen=True)
class Forcing:
    """Forcing frequency: ``Omega`` if given, else ``beta * sqrt(K / M)``."""

    beta: float = 1.0
    Omega: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "beta", FORCING_PARAMS["beta"].check(self.beta))
        if self.Omega is not None:
            object.__setattr__(self, "Omega", FORCING_PARAMS["Omega"].check(self.Omega))

    def frequency(self, platform: Platform) -> float:
        """The forcing frequency Omega [rad/s] on ``platform``: ``Omega`` if given, else
        ``beta * sqrt(K / M)`` (beta is a ratio to sqrt(K/M), not to the platform's natural
        frequency sqrt(2K/M)).

        Raises
        ------
        ValueError
            If ``Omega`` is not given and ``platform.K`` is 0.
        """
        if self.Omega is not None:
            return self.Omega
        if platform.K == 0.0:
            raise ValueError("`Omega` must be given when K = 0 (beta*sqrt(K/M) would be 0)")
        return self.beta * math.sqrt(platform.K / platform.M)


@dataclass(frozen=True)
class System:
    """Sleighs on one platform, the forcing and the equation set. Immutable and validated."""

    sleighs: tuple[Sleigh, ...] = field(
        default_factory=lambda: tuple(Sleigh(theta0=t) for t in default_theta0(2)))
    platform: Platform = field(default_factory=Platform)
    forcing: Forcing = field(default_factory=Forcing)
    model: str = "consistent"

    def __post_init__(self) -> None:
        sleighs = tuple(self.sleighs)
        check_n_sleighs(len(sleighs))
        for s in sleighs:
            if not isinstance(s, Sleigh):
                raise ValueError(f"`sleighs` must hold Sleigh objects, got {type(s).__name__}")
        object.__setattr__(self, "sleighs", sleighs)
        if self.model not in MODELS:
            raise ValueError(f"`model` must be one of {', '.join(MODELS)}; "
                             f"got {short_repr(self.model)}")
        self.forcing.frequency(self.platform)  # raises when K = 0 and Omega is not given
        for i, w in enumerate(self.Omegas):
            if not w > 0.0:
                raise ValueError(f"`dOmega[{i + 1}]` must make Omega + dOmega > 0 (Omega = "
                                 f"{self.Omega:g} rad/s), got dOmega = "
                                 f"{self.sleighs[i].dOmega:g}")

    @property
    def n(self) -> int:
        """The number of sleighs."""
        return len(self.sleighs)

    @property
    def Omega(self) -> float:  # noqa: N802 - the paper's symbol
        """The forcing frequency Omega [rad/s] (:meth:`Forcing.frequency` on this platform)."""
        return self.forcing.frequency(self.platform)

    @property
    def period(self) -> float:
        """The forcing period ``2 pi / Omega`` (of the reference ``Omega`` when detuned: then
        the forcing as a whole has no period, :meth:`require_periodic_forcing`)."""
        return 2.0 * math.pi / self.Omega

    @property
    def Omegas(self) -> tuple[float, ...]:  # noqa: N802 - the paper's symbol
        """Each sleigh's forcing frequency ``Omega + dOmega_i`` [rad/s] (``Omega`` itself, the
        same float, when ``dOmega_i = 0``)."""
        om = self.Omega
        return tuple(om + s.dOmega if s.dOmega != 0.0 else om for s in self.sleighs)

    @property
    def detuned(self) -> bool:
        """True when some sleigh's forcing frequency differs from ``Omega`` (``dOmega != 0``)."""
        return any(s.dOmega != 0.0 for s in self.sleighs)

    def require_periodic_forcing(self, what: str) -> None:
        """Raise a one-line ``ValueError`` when the forcing has no common period (detuned
        sleighs), naming ``what`` needs it; periodic forcing passes."""
        if not self.detuned:
            return
        if len(set(self.Omegas)) == 1:  # one frequency after all, just not the reference one
            raise ValueError(f"{what} takes the forcing period from Omega, but every sleigh is "
                             f"detuned by dOmega = {self.sleighs[0].dOmega:g} rad/s: give "
                             f"Omega = {self.Omegas[0]!r} and dOmega = 0 instead")
        d = ", ".join(f"{s.dOmega:g}" for s in self.sleighs)
        raise ValueError(f"{what} needs periodic forcing, but the sleighs are detuned "
                         f"(dOmega = {d} rad/s) and the forcing has no common period "
                         "(plain runs and lyapunov take detuned sleighs)")

    @property
    def dphi(self) -> float:
        """phi of sleigh 2 minus phi of sleigh 1 (0 for a single sleigh)."""
        return self.sleighs[1].phi - self.sleighs[0].phi if self.n > 1 else 0.0

    def with_model(self, model: str) -> System:
        """A copy of this system with the equation set ``model`` (validated: one of ``MODELS``)."""
        return replace(self, model=model)

    def sleigh_values(self, name: str) -> tuple[float, ...]:
        """The attribute ``name`` of every sleigh (e.g. ``"theta0"``, ``"B"``, ``"phi"``), in sleigh
        order."""
        return tuple(getattr(s, name) for s in self.sleighs)

    def to_dict(self) -> dict[str, Any]:
        """Plain metadata: per-sleigh lists, platform and forcing scalars, model, Omega."""
        d: dict[str, Any] = {"model": self.model, "n_sleighs": self.n}
        for name in SLEIGH_PARAMS:
            d[name] = list(self.sleigh_values(name))
        for name in PLATFORM_PARAMS:
            d[name] = getattr(self.platform, name)
        d["beta"] = self.forcing.beta
        d["Omega"] = self.Omega
        return d

    @property
    def natural_frequency(self) -> float:
        """The platform's natural frequency ``sqrt(2 K / M)`` [rad/s] (four springs, the
        restoring force ``-2 K X`` along each axis). The paper's ``beta`` is *not* measured
        against it: ``beta = Omega / sqrt(K / M)``, so ``beta = 1`` forces the platform at
        ``1/sqrt(2)`` of its natural frequency."""
        return math.sqrt(2.0 * self.platform.K / self.platform.M)

    @property
    def beta(self) -> float:
        """The paper's frequency ratio ``Omega / sqrt(K / M)`` (whichever of ``beta`` and
        ``Omega`` was given); ``nan`` when ``K = 0``."""
        if self.platform.K == 0.0:
            return math.nan
        return self.Omega / math.sqrt(self.platform.K / self.platform.M)

    @property
    def holds(self) -> str:
        """Which forcing quantity was given and is held when ``K`` or ``M`` change:
        ``"Omega"`` or ``"beta"`` (then ``Omega = beta sqrt(K / M)`` moves with them)."""
        return "Omega" if self.forcing.Omega is not None else "beta"

    @classmethod
    def paper(cls, dphi: float = 0.0, theta0: Sequence[float] | None = None,
              **kw: Any) -> System:
        """The paper's setup (all constants 1) with ``phi = (0, dphi)``; ``theta0`` defaults to
        :func:`default_theta0` of two sleighs."""
        theta0 = default_theta0(2) if theta0 is None else list(theta0)
        return build_system(n_sleighs=len(theta0), dphi=dphi, theta0=theta0, **kw)


def _too_long(name: str, length: int) -> None:
    """Refuse a per-sleigh list of more values than there may be sleighs, before any of them is
    read."""
    if length > MAX_SLEIGHS:
        raise ValueError(f"`{name}` takes one value or one per sleigh (at most {MAX_SLEIGHS}: "
                         f"sleighsync.limits.MAX_SLEIGHS), got {length:,} values")


def _as_list(name: str, value: Any) -> list[Any] | None:
    """A per-sleigh value as a list (a comma string, a 1-d sequence or array), or None for a
    scalar. More than :data:`~sleighsync.limits.MAX_SLEIGHS` values are refused before the
    list is built."""
    if isinstance(value, str):
        if "," not in value:
            return None
        _too_long(name, value.count(",") + 1)
        return value.split(",")
    if isinstance(value, np.ndarray):
        if value.ndim == 0:
            return None
        if value.ndim != 1:
            raise ValueError(f"`{name}` takes a number or a 1-d sequence (one value per sleigh), "
                             f"got a {value.ndim}-d array")
        _too_long(name, value.shape[0])
        return list(value)
    if isinstance(value, Sequence) and not isinstance(value, (bytes, bytearray)):
        _too_long(name, len(value))
        return list(value)
    return None


def _per_sleigh(name: str, value: Any, n: int) -> list[float]:
    p = ALL_PARAMS[name]
    listed = _as_list(name, value)
    if listed is not None:
        value = listed
        if len(value) != n:
            raise ValueError(
                f"`{name}` takes one value or one per sleigh ({n}), got {len(value)} values"
            )
        return [p.check(v, f"[{i + 1}]") for i, v in enumerate(value)]
    return [p.check(value)] * n


_PATTERN = re.compile(r"\s*[A-Za-z][A-Za-z-]*(:[^,]{0,40})?\s*")


def _pattern(value: Any) -> str | None:
    """``value`` as the name of a pattern (``"splay"``, ``"groups:3"``, ``"random:3"``), or
    None for a value or a list of values (``"pi/2"``, ``"0,1"``)."""
    if not isinstance(value, str) or len(value) > 64 or not _PATTERN.fullmatch(value) \
            or value.strip().lower() in ("nan", "inf", "infinity"):
        return None
    try:
        parse_number(value)
    except NumberError:
        return value
    return None


def build_system(
    n_sleighs: int | None = None,
    model: str = "consistent",
    dphi: float | str | None = None,
    phases: str | Sequence[Any] | None = None,
    **params: Any,
) -> System:
    """Build a :class:`System` from flat keyword parameters.

    A per-sleigh parameter takes a scalar (every sleigh) or a list with one value per sleigh;
    ``dphi`` sets ``phi = (0, dphi, 2 dphi, ...)`` unless ``phi`` is given; ``phases`` names a
    pattern of phases instead (``equal``, ``splay``, ``alternating``, ``groups:K``,
    ``random[:SEED]``: :mod:`sleighsync.swarm.patterns`), and ``theta0`` may name one of
    initial headings (``equal``, ``random[:SEED]``). Raises ``ValueError`` naming the
    offending input.
    """
    for name in params:
        if name not in ALL_PARAMS:
            raise ValueError(
                f"unknown parameter `{name}`; allowed: {', '.join(ALL_PARAMS)}"
            )
    if n_sleighs is None:
        lengths = {len(listed) for k, v in params.items() if k in SLEIGH_PARAMS
                   and (listed := _as_list(k, v)) is not None}
        n_sleighs = lengths.pop() if len(lengths) == 1 else 2
    if isinstance(n_sleighs, (np.ndarray, np.generic)) and np.ndim(n_sleighs) == 0:
        n_sleighs = n_sleighs.item()
    if isinstance(n_sleighs, float) and not math.isfinite(n_sleighs):
        raise ValueError(f"`n_sleighs` must be an integer in [1, {MAX_SLEIGHS}], got "
                         f"{n_sleighs}")
    n = check_n_sleighs(n_sleighs)  # before anything of size n is built
    if model not in MODELS:
        raise ValueError(f"`model` must be one of {', '.join(MODELS)}; got {short_repr(model)}")
    named = {k: params.pop(k) for k in ("theta0", "phi") if _pattern(params.get(k)) is not None}
    if phases is not None:
        if dphi is not None or "phi" in params or named.get("phi") is not None:
            raise ValueError("give one of `dphi`, `phases` and `phi`, not two")
        named["phi"] = phases
    if named:
        from .swarm.patterns import heading_pattern, phase_pattern

        if "theta0" in named:
            params["theta0"] = heading_pattern(named["theta0"], n)
        if "phi" in named:
            params["phi"] = phase_pattern(named["phi"], n)
    per = {name: _per_sleigh(name, params[name], n) for name in SLEIGH_PARAMS if name in params}
    per.setdefault("theta0", default_theta0(n))
    if dphi is not None:
        if "phi" in per:
            raise ValueError("give either `dphi` or `phi`, not both")
        try:
            d = parse_number(dphi)
        except NumberError as exc:
            why = f" ({exc.reason})" if exc.reason else ""
            raise ValueError(f"`dphi` must be a finite number, got {short_repr(dphi)}{why}") \
                from None
        if not math.isfinite(d):
            raise ValueError(f"`dphi` must be a finite number, got {short_repr(dphi)}")
        if abs(d) * (n - 1) > MAX_ANGLE:  # phi_n = (n - 1) dphi is an angle like any other
            raise ValueError(f"`dphi` must be a finite number in [{-MAX_ANGLE / max(n - 1, 1):g},"
                             f" {MAX_ANGLE / max(n - 1, 1):g}] for {n} sleighs (phi = (0, dphi, "
                             f"..., {n - 1} dphi), each |phi| <= {MAX_ANGLE:g}), got {d:g}")
        per["phi"] = [i * d for i in range(n)]
    sleighs = tuple(
        Sleigh(**{name: vals[i] for name, vals in per.items()}) for i in range(n)
    )
    for name in ("Omega", "beta"):
        if name in params and _as_list(name, params[name]) is not None:
            raise ValueError(f"`{name}` takes one number (the reference frequency); give each "
                             "sleigh's own frequency as its detuning dOmega_i = Omega_i - Omega, "
                             "e.g. dOmega = [0, 0.05]")
    platform = Platform(**{k: params[k] for k in PLATFORM_PARAMS if k in params})
    forcing = Forcing(beta=params.get("beta", 1.0), Omega=params.get("Omega"))
    return System(sleighs=sleighs, platform=platform, forcing=forcing, model=model)


def vary(base: System, **values: Any) -> list[System]:
    """Variants of ``base``, one per row of the given value arrays (zipped, equal lengths).

    Each keyword is a parameter name (as in :func:`build_system`) or ``dphi``, ``model``,
    ``n_sleighs``; a per-sleigh parameter takes, per variant, a scalar (every sleigh) or a row
    with one value per sleigh. For example
    ``vary(System.paper(), dphi=np.linspace(0, 2*pi, 360), theta0=np.zeros((360, 2)))``.
    """
    if not values:
        return [base]
    lengths = {k: len(v) for k, v in values.items()}
    if len(set(lengths.values())) != 1:
        raise ValueError(f"`vary` takes value arrays of one length; got {lengths}")
    flat: dict[str, Any] = {}
    for name in SLEIGH_PARAMS:
        vals = list(base.sleigh_values(name))
        flat[name] = vals
    for name in PLATFORM_PARAMS:
        flat[name] = getattr(base.platform, name)
    if base.forcing.Omega is not None:
        flat["Omega"] = base.forcing.Omega
    else:
        flat["beta"] = base.forcing.beta
    out = []
    for k in range(next(iter(lengths.values()))):
        kw = dict(flat)
        model = base.model
        n = base.n
        dphi = None
        for name, arr in values.items():
            v = arr[k]
            if name == "model":
                model = v
            elif name == "n_sleighs":
                n = v
            elif name == "dphi":
                dphi = v
                kw.pop("phi", None)
            else:
                if hasattr(v, "tolist"):
                    v = v.tolist()
                kw[name] = v
                if name == "Omega":
                    kw.pop("beta", None)
                if name == "beta":
                    kw.pop("Omega", None)
        if n != base.n:  # per-sleigh lists of the base no longer fit: keep their first value
            for name in SLEIGH_PARAMS:
                if isinstance(kw[name], list) and name not in values:
                    kw[name] = kw[name][0]
            if "theta0" not in values:  # (one heading for all would start on the diagonal)
                del kw["theta0"]
        out.append(build_system(n_sleighs=n, model=model, dphi=dphi, **kw))
    return out


# --------------------------------------------------------------------------------------------
_PHYSICAL = ("m", "I", "b", "c", "c_r", "B")
_SYM_TOL = 1e-12


def _angle_tol(a: float, b: float) -> float:
    """How far apart two angles may be and count as one: 1e-12 rad, or a few ulps of the
    larger where that is coarser (|angle| <= :data:`MAX_ANGLE`: at most 1e-9 rad). Absolute,
    not relative: 1e6 and 1e6 + 1e-7 rad are distinct headings to the engine."""
    return max(_SYM_TOL, 8.0 * math.ulp(max(abs(a), abs(b))))


def _same_angle(a: float, b: float) -> bool:
    return abs(math.remainder(a - b, 2.0 * math.pi)) <= _angle_tol(a, b)


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= _SYM_TOL * max(1.0, abs(a), abs(b))


def _near(raw: dict, v: dict, i: int, j: int, period: float | None,
          shift: float = 0.0) -> bool:
    """Whether the reduced values ``v`` of sleighs ``i`` and ``j`` (``shift`` apart around a
    circle) lie within twice the tolerance of :func:`_close` / :func:`_same_angle` of ``raw``."""
    tol = (_SYM_TOL * max(1.0, abs(raw[i]), abs(raw[j])) if period is None
           else _angle_tol(raw[i], raw[j]))
    return abs(v[j] - v[i] - shift) <= 2.0 * tol


def _split(groups: list[list[int]], value: Any, period: float | None) -> list[list[int]]:
    """Each group of sleigh indices cut into runs of ``value(i)`` sorted along the line (or
    around the circle of ``period``) where neighbours lie within twice the tolerance of
    :func:`_close` / :func:`_same_angle`; runs of one are dropped. Two sleighs that those call
    equal always end in one run (every value between them is nearer still); O(n log n)."""
    out = []
    for g in groups:
        raw = {i: value(i) for i in g}
        v = raw if period is None else {i: raw[i] % period for i in g}
        order = sorted(g, key=v.__getitem__)
        runs = [[order[0]]]
        for i, j in zip(order[:-1], order[1:], strict=True):
            if _near(raw, v, i, j, period):
                runs[-1].append(j)
            else:
                runs.append([j])
        if period is not None and len(runs) > 1 \
                and _near(raw, v, order[-1], order[0], period, shift=-period):
            runs[0] = runs.pop() + runs[0]  # the circle closes
        out += [sorted(r) for r in runs if len(r) > 1]
    return out


def _pair_relation(system: System, i: int, j: int) -> str | None:
    """The invariant set sleighs ``i`` and ``j`` start on (a sentence), or None."""
    a, b = system.sleighs[i], system.sleighs[j]
    p = system.platform
    if not all(_close(getattr(a, k), getattr(b, k)) for k in _PHYSICAL) \
            or not _close(a.u0, b.u0):
        return None
    if not (_same_angle(a.phi, b.phi) and _close(a.omega0, b.omega0)):
        return None
    pair = f"sleighs {i + 1} and {j + 1}"
    if _same_angle(a.theta0, b.theta0):
        return (f"{pair} are identical (equal constants, phases and initial states): "
                "they move as one forever (the invariant diagonal)")
    if _same_angle(a.theta0 + math.pi, b.theta0) \
            and all(v == 0.0 for v in (p.X0, p.Y0, p.Xdot0, p.Ydot0)):
        return (f"{pair} start with opposite headings and equal phases, the platform "
                "at rest: their forces on it cancel and it never moves")
    return None


def symmetric_start(system: System) -> str | None:
    """Whether ``system`` starts on a degenerate invariant set, and which: ``None``, or a
    sentence naming the pair of sleighs and the set (the first such pair ``(i, j)``, ``i < j``).

    Two sleighs with equal physical constants (``m, I, b, c, c_r, B``), equal torque phases and
    equal initial speeds and yaw rates stay on an invariant set for all time when

    * their headings are equal: they move as one (the invariant diagonal; at the paper's
      constants an unstable orbit on which the pair spins with ū ≈ -0.14 m/s);
    * their headings are opposite and the platform starts at rest in the centre: their forces
      on the platform cancel, it never moves and each sleigh runs as on fixed ground.

    A run started there shows only that state. Not reported, because it is the paper's own
    setting: with phases ``pi`` apart, equal speeds, opposite yaw rates and the platform at rest,
    *every* pair of headings starts as mirror images about the bisector of the headings, and
    stays so (the sum of the headings is constant: the "mean heading is the mean of the initial
    headings" of the paper is exact). Positions of the sleighs do not enter the dynamics.
    ``fixed`` sleighs are uncoupled: ``None``.

    Equal means equal to 1e-12 (relative; angles: 1e-12 rad, or a few ulps of a large angle).
    The sleighs are sorted, not compared pair by pair: candidates share a run of nearly equal
    values of every quantity (headings modulo pi, which puts equal and opposite ones together),
    and only the pairs within a run are compared, so 256 sleighs take milliseconds.
    """
    if system.model == "fixed" or system.n < 2:
        return None
    sl = system.sleighs
    groups = [list(range(system.n))]
    for k in (*_PHYSICAL, "u0", "omega0"):
        groups = _split(groups, lambda i, k=k: getattr(sl[i], k), None)
    groups = _split(groups, lambda i: sl[i].phi, 2.0 * math.pi)
    groups = _split(groups, lambda i: sl[i].theta0, math.pi)
    best: tuple[int, int, str] | None = None
    for g in groups:
        found = next(((i, j, why) for x, i in enumerate(g) for j in g[x + 1:]
                      if (why := _pair_relation(system, i, j)) is not None), None)
        if found is not None and (best is None or found[:2] < best[:2]):
            best = found
    return None if best is None else best[2]
