"""Every index into a packed array of the engine, named once.

The compiled kernels work on flat float64 arrays: the state ``y``, the parameter vector ``p``,
the scratch ``work`` of the vector field, the runner's per-lane slots ``sl`` / ``il`` and the
summary row. Their layouts are declared here as module-level integers; Numba freezes module
globals into the machine code as constants, so ``y[k + S_TH]`` costs exactly what ``y[k + 2]``
did. A kernel reads ``p[d + D_INV_I, l]``, ``if model == FIXED:``, ``sl[SL_T_AVG, l]``, never a
bare number. (This module is in the compiled folder, so editing it invalidates the compile
cache like any kernel source: ``_jitcache``.)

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

from ..params import MODELS, SLEIGH_PARAMS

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

# ---------------------------------------------------------------------------- runner slots
# float slots of a lane (SL_T_END: where this lane's run ends; SL_STROBE: the anchor of the
# stroboscopic grid, sample j at SL_STROBE + j T; SL_DRIFT: the last rotation per period;
# SL_RHO: the last decay rate fitted above the noise floor; SL_CRATIO: the change of the period
# means per unit distance then)
(SL_T, SL_H, SL_ERR_PREV, SL_RES_MOM2, SL_RES_POW, SL_RES_CON, SL_PSCALE, SL_EMAX, SL_FLUX,
 SL_AMP2, SL_P0X, SL_P0Y, SL_E0, SL_T_AVG, SL_T_END, SL_STROBE, SL_DRIFT, SL_RHO,
 SL_CRATIO) = range(19)
N_SL = 19
# integer slots of a lane (IL_NSTROBE: strobe distances recorded; IL_WIN_BLOCKS: blocks of
# the window completed; IL_WINDOWS: windows opened; IL_STROBE_J: index of the next sample;
# IL_BLOCK_M: forcing periods per sample; IL_NBLOCKS: samples per window)
(IL_TRAJ, IL_STATUS, IL_REJECTED, IL_IN_WINDOW, IL_ISAMP, IL_NSTEPS, IL_NREJ, IL_NFEV,
 IL_NSTROBE, IL_WIN_BLOCKS, IL_WINDOWS, IL_STROBE_J, IL_BLOCK_M, IL_NBLOCKS) = range(14)
N_IL = 14

# ---------------------------------------------------------------------------- status
ST_OK, ST_NONFINITE, ST_UNDERFLOW, ST_MAX_STEPS = 0, 1, 2, 3
STATUS = {ST_OK: "ok", ST_NONFINITE: "non-finite state", ST_UNDERFLOW: "step size underflow",
          ST_MAX_STEPS: "too many steps"}

# ---------------------------------------------------------------------------- summary row
SLEIGH_FIELDS = ("ubar", "omegabar", "thetabar", "u2bar", "omega2bar", "umin", "umax")
"""Per-sleigh summary fields (columns ``NAME_i``); the first ``N_WINDOW_Q`` are the window
averages of the quadratures ``Q_U .. Q_W2``, in that order."""
N_SF = len(SLEIGH_FIELDS)
SF_UBAR, SF_OMEGABAR, SF_THETABAR, SF_U2BAR, SF_OMEGA2BAR, SF_UMIN, SF_UMAX = range(N_SF)
GLOBAL_FIELDS = ("platform_amplitude", "res_momentum", "res_power", "res_constraint",
                 "res_momentum_abs", "res_power_abs", "n_steps", "n_rejected", "n_fev",
                 "t_reached", "average_window_start", "steady_residual", "decay_rate",
                 "drift_per_period", "steady_class")
"""Summary fields of the whole run, after the ``N_SF`` fields of every sleigh (the steady-state
certificate's: :mod:`sleighsync.engine.steady`)."""
N_GF = len(GLOBAL_FIELDS)
(GF_AMP, GF_RES_MOM, GF_RES_POW, GF_RES_CON, GF_RES_MOM_ABS, GF_RES_POW_ABS, GF_NSTEPS,
 GF_NREJ, GF_NFEV, GF_T_REACHED, GF_T_AVG, GF_STEADY_RES, GF_DECAY_RATE, GF_DRIFT,
 GF_STEADY_CLASS) = range(N_GF)
INT_FIELDS = ("n_steps", "n_rejected", "n_fev", "steady_class")


def _check() -> None:
    """The declarations agree with each other (a failed edit fails at import, not in a run)."""
    assert list(MODEL_IDS) == list(MODELS) and sorted(MODEL_IDS.values()) == list(range(4))
    assert all(name in SLEIGH_PARAMS for name in SLEIGH_P_NAMES)
    assert SLEIGH_P_NAMES.index("phi") == SP_PHI and SLEIGH_P_NAMES.index("B") == SP_BAMP
    assert [SLEIGH_FIELDS.index(f) for f in ("ubar", "omegabar", "thetabar", "u2bar",
                                             "omega2bar")] == [Q_U, Q_W, Q_TH, Q_U2, Q_W2]
    assert N_WINDOW_Q == Q_SLIP and GLOBAL_FIELDS[GF_T_REACHED] == "t_reached"
    assert {WB_COS, WB_SIN} == set(range(N_WORK_TRIG)) and WB_ARG == N_TRIG_BLOCKS - 1
    assert all(f in GLOBAL_FIELDS for f in INT_FIELDS)


_check()
