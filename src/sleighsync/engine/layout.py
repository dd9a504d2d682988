"""Every index into a packed array of the engine, and every record of the runner, named once.

The compiled kernels work on flat float64 arrays: the state ``y``, the parameter vector ``p``,
the scratch ``work`` of the vector field and the summary row. Their layouts are declared here
as module-level integers; Numba freezes module globals into the machine code as constants, so
``y[k + S_TH]`` costs exactly what ``y[k + 2]`` did. A kernel reads ``p[d + D_INV_I, l]``,
``if model == FIXED:``, never a bare number. The runner's arguments and per-lane state are
records (named tuples of arrays, which Numba passes as structs), read as ``lane.t[l]``. (This
module is in the compiled folder, so editing it invalidates the compile cache like any kernel
source: ``_jitcache``.)

State ``y`` of ``n`` sleighs (``n_total(n) = 11 n + 7`` values)::

    Y_X, Y_Y, Y_XD, Y_YD                platform X, Y, Xdot, Ydot
    Y_SLEIGH + N_SLEIGH_Y i + S_*       u_i, omega_i, theta_i, x_i, y_i   (x_i, y_i absolute)
    qs + N_SLEIGH_Q i + Q_*             quadratures: int u, int omega, int theta, int u^2,
                                        int omega^2, slip_i              (qs = n_state(n))
    qs + N_SLEIGH_Q n + G_*             int X, int Y, int power

Reduced state ``r`` of the stability code (positions dropped, ``4 + 3 n`` values)::

    Y_X .. Y_YD, then R_SLEIGH + N_SLEIGH_R i + S_U / S_W / S_TH

Parameter vector ``p`` (:func:`sleighsync.engine.model.pack_params`)::

    P_MODEL, P_N, P_M, P_K, P_OMEGA, P_DETUNED       global (N_GLOBAL_P values)
    N_GLOBAL_P + N_SLEIGH_P i + SP_*                 m, I, b, c, c_r, B, phi of sleigh i
    N_GLOBAL_P + N_SLEIGH_P n + N_DERIVED_P i + D_*  derived constants of sleigh i
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

from ..params import MODELS, SLEIGH_PARAMS

if TYPE_CHECKING:  # annotations only: this module stays light
    import numpy as np

    from .steady import Strobes

# ---------------------------------------------------------------------------- equation sets
CONSISTENT, AS_PRINTED, SIGNFIX, FIXED = 0, 1, 2, 3  # ids of params.MODELS
MODEL_IDS = {"consistent": CONSISTENT, "as-printed": AS_PRINTED,
             "as-printed-signfix": SIGNFIX, "fixed": FIXED}

# ---------------------------------------------------------------------------- state
Y_X, Y_Y, Y_XD, Y_YD = 0, 1, 2, 3  # platform displacement and velocity
Y_SLEIGH = 4  # first sleigh block
N_SLEIGH_Y = 5  # values per sleigh block
S_U, S_W, S_TH, S_X, S_Y = 0, 1, 2, 3, 4  # offsets in a sleigh block: u, omega, theta, x, y
N_SLEIGH_Q = 6  # quadratures per sleigh
Q_U, Q_W, Q_TH, Q_U2, Q_W2, Q_SLIP = 0, 1, 2, 3, 4, 5  # int u, omega, theta, u^2, omega^2, slip
N_WINDOW_Q = 5  # the first five restart at the averaging window (slip accumulates over the run)
N_GLOBAL_Q = 3
G_INT_X, G_INT_Y, G_POWER = 0, 1, 2  # int X, int Y, int (sum tau w - c u^2 - c_r w^2)

# reduced state (stability code): the platform, then (u, omega, theta) per sleigh
R_SLEIGH = 4
N_SLEIGH_R = 3

# ---------------------------------------------------------------------------- parameters
N_GLOBAL_P = 6
# model id, n, platform M, spring K, the reference Omega (periods, windows, strobes), and 1.0
# when some sleigh is detuned (its own frequency D_OMEGA differs from Omega), else 0.0: the
# field then evaluates sin/cos of each sleigh's phase instead of one sincos(Omega t) for all
P_MODEL, P_N, P_M, P_K, P_OMEGA, P_DETUNED = 0, 1, 2, 3, 4, 5
SLEIGH_P_NAMES = ("m", "I", "b", "c", "c_r", "B", "phi")
"""The per-sleigh parameters the vector field reads, in packed order (names of
:data:`sleighsync.params.SLEIGH_PARAMS`)."""
N_SLEIGH_P = len(SLEIGH_P_NAMES)
SP_M, SP_I, SP_B, SP_C, SP_CR, SP_BAMP, SP_PHI = 0, 1, 2, 3, 4, 5, 6
N_DERIVED_P = 8
# derived per sleigh: m I / (I + m b^2), 1/I, c/m, 1/m, 1/(I + m b^2), B cos(phi), B sin(phi),
# the sleigh's forcing frequency Omega + dOmega (exactly Omega when dOmega = 0)
D_ALPHA, D_INV_I, D_C_OVER_M, D_INV_M, D_INV_J, D_B_COS, D_B_SIN, D_OMEGA = range(N_DERIVED_P)

# ---------------------------------------------------------------------------- field scratch
# ``work`` of the lane field: three trig blocks of ``n_trig(n)`` rows (the n headings, then the
# forcing phase Omega t, then padding to a multiple of the vector width), then two blocks of n
# rows, then the global rows. The trig blocks hold the arguments, their cosines and sines.
WB_COS, WB_SIN, WB_ARG = 0, 1, 2  # trig block k starts at row k n_trig(n); row n is Omega t's
N_WORK_TRIG = 2  # the first two blocks, cos and sin (what invariants reads)
N_TRIG_BLOCKS = 3
WB_TAU, WB_LAM = 0, 1  # block k of n rows starts at row N_TRIG_BLOCKS n_trig(n) + k n
N_WORK_BLOCKS = 2
# global rows, after the blocks: the platform's acceleration (AX, AY) and the power balance
W_AX, W_AY, W_POWER = range(3)
N_WORK_GLOBAL = 3
TRIG_WIDTH = 4  # the vector sine and cosine take this many values at once

# ``work`` of the variational field: blocks of n values
VW_COS, VW_SIN, VW_TAU, VW_BETA, VW_DTAU, VW_ALPHA, VW_DBETA_DU, VW_DBETA_DW = range(8)
N_VAR_WORK = 8

# ---------------------------------------------------------------------------- runner records
# The kernels' arguments and state, as named tuples of arrays and numbers (Numba passes them to
# compiled functions as structs). Per-lane records hold one entry per lane in each array.
class Batch(NamedTuple):
    """The trajectories of one call (one equation set, ``n`` sleighs), a row each: inputs,
    and the outputs the runner writes."""

    Pm: np.ndarray
    """``(ntraj, npar)`` packed parameters (:func:`~.model.pack_params`)."""
    Y0: np.ndarray
    """``(ntraj, n_total(n))`` initial states."""
    n: int
    """Sleighs per system."""
    t_avg: np.ndarray
    """Start of each averaging window [s]."""
    n_avg: np.ndarray
    """Forcing periods in each window (int)."""
    sample_t: np.ndarray
    """Times of the sampled states (the same for every row)."""
    traj: np.ndarray
    """Out: ``(ntraj, len(sample_t), n_state(n))`` sampled dynamical states."""
    summ: np.ndarray
    """Out: ``(ntraj, N_SF n + N_GF)`` summary rows (:data:`~.layout.SLEIGH_FIELDS`,
    :data:`~.layout.GLOBAL_FIELDS`)."""
    final: np.ndarray
    """Out: ``(ntraj, n_state(n))`` final dynamical states."""
    status: np.ndarray
    """Out: status codes (``ST_*``)."""


class Settings(NamedTuple):
    """The options of a call, the same for every row."""

    t_end: float
    """End of each run; with ``steady``, the longest run."""
    steady: bool
    """Run each trajectory until its certificate is within ``steady_tol``."""
    steady_tol: float
    rtol: float
    atol: float
    max_steps: int


class Lane(NamedTuple):
    """Where each lane's trajectory is."""

    active: np.ndarray  # bool: the lane holds a trajectory
    traj: np.ndarray  # int: its row
    status: np.ndarray  # int: ST_*
    t: np.ndarray
    h: np.ndarray  # the next step to try
    err_prev: np.ndarray  # the controller's previous error
    rejected: np.ndarray  # bool: the last trial was rejected
    t_avg: np.ndarray  # start of the (current) averaging window
    t_end: np.ndarray  # where this lane's run ends (the window's end)
    in_window: np.ndarray  # bool
    isamp: np.ndarray  # int: the next sample of sample_t
    n_steps: np.ndarray  # int
    n_rej: np.ndarray  # int
    n_fev: np.ndarray  # int


class Balance(NamedTuple):
    """Each lane's running checks of the balances and its window's amplitude (summary fields
    from :func:`_finish_lane`; reset to 0 by :func:`_load_lane` unless set there)."""

    p0x: np.ndarray  # momentum and energy at t = 0
    p0y: np.ndarray
    e0: np.ndarray
    res_mom2: np.ndarray  # largest squared momentum residual
    pscale: np.ndarray  # largest momentum scale
    res_pow: np.ndarray  # largest power residual
    emax: np.ndarray  # largest |energy|
    flux: np.ndarray  # energy exchanged: the sum of |d power integral|
    res_con: np.ndarray  # largest contact slip
    amp2: np.ndarray  # largest X^2 + Y^2 in the window


class State(NamedTuple):
    """Every lane's state: position in its run, balances, samples and certificate."""

    lane: Lane
    bal: Balance
    strobe: Strobes


class Work(NamedTuple):
    """Scratch: the lanes' arrays the stepper works on (``(rows, L)``), and one-lane arrays
    for starts, invariants and the dense output."""

    P: np.ndarray
    Y: np.ndarray
    Yn: np.ndarray
    Yt: np.ndarray
    K: np.ndarray
    work: np.ndarray
    feed: np.ndarray  # the rows the field reads: the only ones formed at the stages
    tt: np.ndarray
    err: np.ndarray
    hh: np.ndarray
    tl: np.ndarray
    land: np.ndarray
    y1: np.ndarray
    yn1: np.ndarray
    yc: np.ndarray
    fc: np.ndarray
    ytmp1: np.ndarray
    f1: np.ndarray
    work1: np.ndarray
    K1: np.ndarray
    yout: np.ndarray
    Kx: np.ndarray


# ---------------------------------------------------------------------------- status
ST_OK, ST_NONFINITE, ST_UNDERFLOW, ST_MAX_STEPS = 0, 1, 2, 3
STATUS = {ST_OK: "ok", ST_NONFINITE: "non-finite state", ST_UNDERFLOW: "step size underflow",
          ST_MAX_STEPS: "too many steps"}

# ---------------------------------------------------------------------------- summary row
class Field(NamedTuple):
    """A summary field: its column name, units (UDUNITS syntax, as CF asks), long name, and
    whether it holds an integer."""

    name: str
    units: str
    long_name: str
    integer: bool = False


SLEIGH_SUMMARY = (
    Field("ubar", "m s-1", "mean forward speed relative to the platform over the averaging "
          "window"),
    Field("omegabar", "rad s-1", "mean yaw rate over the averaging window"),
    Field("thetabar", "rad", "mean heading (continuous, unwrapped) over the averaging window"),
    Field("u2bar", "m2 s-2", "mean of u squared over the averaging window"),
    Field("omega2bar", "rad2 s-2", "mean of omega squared over the averaging window"),
    Field("umin", "m s-1", "smallest forward speed in the averaging window"),
    Field("umax", "m s-1", "largest forward speed in the averaging window"),
)
"""The per-sleigh summary fields (columns ``NAME_i``), in the row's order; the first
``N_WINDOW_Q`` are the window averages of the quadratures ``Q_U .. Q_W2``, in that order."""
GLOBAL_SUMMARY = (
    Field("platform_amplitude", "m", "largest platform displacement |(X, Y)| in the window"),
    Field("res_momentum", "1", "momentum balance residual relative to the momentum scale"),
    Field("res_power", "1", "power balance residual relative to the energy scale"),
    Field("res_constraint", "m s-1", "largest slip velocity of a knife-edge contact point"),
    Field("res_momentum_abs", "kg m s-1", "momentum balance residual"),
    Field("res_power_abs", "J", "power balance residual"),
    Field("n_steps", "1", "accepted integrator steps", True),
    Field("n_rejected", "1", "rejected integrator steps", True),
    Field("n_fev", "1", "right-hand-side evaluations", True),
    Field("t_reached", "s", "time the run reached (its end, or where it stopped)"),
    Field("average_window_start", "s", "start of the averaging window"),
    Field("steady_residual", "m s-1", "certificate: bound on |window ubar - its limit|"),
    Field("decay_rate", "1", "approach to the steady state per forcing period (slowest "
          "multiplier)"),
    Field("drift_per_period", "rad", "rotation of the headings per forcing period"),
    Field("steady_class", "1", "steady-state class of the certificate", True),
)
"""The summary fields of the whole run, after the ``N_SF`` fields of every sleigh, in the row's
order (the steady-state certificate's: :mod:`sleighsync.engine.steady`); ``_finish_lane`` of
:mod:`._runner` writes them at the ``GF_*`` indices."""
SLEIGH_FIELDS = tuple(f.name for f in SLEIGH_SUMMARY)
"""The names of :data:`SLEIGH_SUMMARY`."""
N_SF = len(SLEIGH_FIELDS)
SF_UBAR, SF_OMEGABAR, SF_THETABAR, SF_U2BAR, SF_OMEGA2BAR, SF_UMIN, SF_UMAX = range(N_SF)
GLOBAL_FIELDS = tuple(f.name for f in GLOBAL_SUMMARY)
"""The names of :data:`GLOBAL_SUMMARY`."""
N_GF = len(GLOBAL_FIELDS)
(GF_AMP, GF_RES_MOM, GF_RES_POW, GF_RES_CON, GF_RES_MOM_ABS, GF_RES_POW_ABS, GF_NSTEPS,
 GF_NREJ, GF_NFEV, GF_T_REACHED, GF_T_AVG, GF_STEADY_RES, GF_DECAY_RATE, GF_DRIFT,
 GF_STEADY_CLASS) = range(N_GF)
INT_FIELDS = tuple(f.name for f in GLOBAL_SUMMARY if f.integer)
"""The integer fields among :data:`GLOBAL_FIELDS`."""

def _check() -> None:
    """The declarations agree with each other (a failed edit fails at import, not in a run)."""
    assert list(MODEL_IDS) == list(MODELS) and sorted(MODEL_IDS.values()) == list(range(4))
    assert all(name in SLEIGH_PARAMS for name in SLEIGH_P_NAMES)
    assert SLEIGH_P_NAMES.index("phi") == SP_PHI and SLEIGH_P_NAMES.index("B") == SP_BAMP
    assert [SLEIGH_FIELDS.index(f) for f in ("ubar", "omegabar", "thetabar", "u2bar",
                                             "omega2bar")] == [Q_U, Q_W, Q_TH, Q_U2, Q_W2]
    assert N_WINDOW_Q == Q_SLIP and GLOBAL_FIELDS[GF_T_REACHED] == "t_reached"
    assert [GLOBAL_FIELDS[i] for i in (GF_AMP, GF_NFEV, GF_T_AVG, GF_STEADY_CLASS)] == [
        "platform_amplitude", "n_fev", "average_window_start", "steady_class"]
    assert {WB_COS, WB_SIN} == set(range(N_WORK_TRIG)) and WB_ARG == N_TRIG_BLOCKS - 1


_check()
