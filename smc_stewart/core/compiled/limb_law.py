"""Compiled :class:`~smc_stewart.core.dual_stage.LimbController`: one kernel call a tick.

:class:`CompiledLimbController` has the reference controller's API (``reset``, ``step``,
``diagnostics``, the attributes) for every mode of :data:`~smc_stewart.core.dual_stage.MODES`
and computes the same thing: the dual-stage scheme of thesis Sec. 5.4 (Fig. 5.8), the SMC
(2.15)/(4.6), the SMC disturbance observers (4.2)-(4.9), the force observer (4.14)-(4.16)
with the hysteresis increment of (3.12)-(3.14), the nut estimates between encoder counts, the
alpha-beta feed-forward tracker, the re-centring quintic and the PID baseline. One tick is one
call of :func:`limb_step` (``step``, arrays of shape (n,)) or :func:`limb_step_one`
(:meth:`CompiledLimbController.step_one`, n == 1, floats in and out, no array built); both
are :func:`recentring_profile`, :func:`limb_channel` for each limb (the reference's ``step``
for one column, calling one kernel per reference method: :func:`smc_step`,
:func:`observer_advance` / :func:`observer_correct`, :func:`tip_aided_estimate_update`,
:func:`alpha_beta_update`, :func:`pid_step`, ...) and :func:`limb_tick_end` (the force
observer with :func:`hysteresis_increment`, the tick count).

State: every per-tick quantity of the reference's objects is a row of one float64 array
``(rows, n)`` (columns are limbs), updated in place; the constants the reference precomputes
are entries of one float64 array. Both are laid out block by block, one block per reference
object (``_SMC_*``: :class:`~smc_stewart.core.smc.DiscreteSmc`, ``_DOB_*``:
:class:`~smc_stewart.core.disturbance_observer.SmcDisturbanceObserver`, ...), each block's
entries named relative to its start. A kernel per reference method takes both arrays and
the start of its block in each (``pb``, ``sb``): array views would cost an atomic reference
count each, about half of a tick's time when measured.
The reference's ``None`` histories (no previous error or measurement yet) are 0.0/1.0 flag
rows, its integer saturation counts float rows (exact to 2**53). Modes and options are
entries of the constants, so one compiled kernel serves every mode.
:meth:`CompiledLimbController.reset` stays in numpy (not on the hot path) and writes the
state the reference's ``reset`` builds, with the same expressions.

Same operations in the same order as the reference, so the results agree to round-off
(IEEE, no fast-math). Two of the reference's numpy calls round in their own way:

- ``np.dot(Ad, state)`` (2x2 by 2xn: the observers' and the tip-aided estimate's exact ZOH
  step) goes through BLAS, which on an FMA machine fuses one of the two products of a row:
  with this numpy's OpenBLAS ``fma(a01, xd, a00 x)`` for n >= 2 (dgemm) and
  ``fma(a00, x, a01 xd)`` for n == 1 (dgemv). The kernel rounds each row as np.dot does for
  the controller's ``n``, found once by :func:`dot_rounding` (plain ``a00 x + a01 xd`` where
  BLAS does not fuse). This matters: the observers' SMC gains turn a one-ulp difference of
  ``x_hat`` into ~1e-14 A of current, 1e-10 relative to a small current command (measured
  with plain products), against 0 with the same rounding.
- ``exp`` (the hysteresis Newton step, force observer) is the C library's in both here;
  numpy's SIMD exp (AVX-512 machines) may differ by an ulp. No command depends on it.

The force observer's estimate is diagnostics only: no command depends on it, and it is
computed after the channels (the reference computes it between the measurements and the
targets), from the extension and applied voltage each channel leaves in a row. Its
hysteresis increment keeps the reference's early exit decided on the largest first-order
increment over all limbs (:data:`~smc_stewart.core.hysteresis.EXPLICIT_LIMIT`), so the limbs
stay coupled through that one decision as in the reference.
Every constant taken from the reference modules (``EXPLICIT_LIMIT``, ``NEWTON_ITERATIONS``,
gains, ZOH matrices) enters through the constants array, never as a compile-time global, so
the on-disk cache cannot keep a stale value.

Run-time types: :func:`warm_up` compiles :func:`limb_step` and :func:`limb_step_one` for
float64 arrays (C-contiguous) and floats and then disables further compilation, so other
argument types never compile in a control loop: ``step`` converts them (as the reference's
``np.asarray``) and calls again.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from smc_stewart.core.alpha_beta import alpha_beta_gains
from smc_stewart.core.compiled import kernel
from smc_stewart.core.disturbance_observer import NominalModel
from smc_stewart.core.dual_stage import MODES, LimbControlConfig
from smc_stewart.core.hysteresis import EXPLICIT_LIMIT, NEWTON_ITERATIONS
from smc_stewart.core.pid import PidGains
from smc_stewart.core.piezo import PiezoParams
from smc_stewart.core.smc import SmcGains

__all__ = ['CompiledLimbController', 'dot_rounding', 'limb_step', 'limb_step_one', 'warm_up']

_log = logging.getLogger(__name__)

# ---- Block layouts. ``*_CONSTS``: entries of the constants array, ``*_ROWS``: rows of the
# state array (one column per limb), each relative to the start of its block.

# DiscreteSmc (smc.py), the controller loops and the observers' SMC.
_SMC_C = 0  # C (1/s)
_SMC_K_NOW = 1  # K (D + 1/Ts), as the reference's _k_now
_SMC_K_PREV = 2  # K / Ts
_SMC_INV_TS = 3  # 1 / Ts (1/s)
_SMC_BETA = 4  # derivative filter pole; 0.0: backward difference (2.16)
_SMC_CLIP = 5  # 1.0: output clipped to [U_MIN, U_MAX] (observers: 0.0)
_SMC_U_MIN = 6
_SMC_U_MAX = 7
_SMC_CONSTS = 8
_SMC_U = 0  # u(k-1), output units
_SMC_E_PREV = 1  # e(k-1) (m)
_SMC_HAS_E_PREV = 2  # 1.0 once e(k-1) exists (the reference's _e_prev is not None)
_SMC_S_PREV = 3  # s(k-1) (m/s)
_SMC_DE_F = 4  # filtered error rate (m/s)
_SMC_SLIDING = 5  # s(k), sliding_function
_SMC_SATURATIONS = 6  # saturation_count
_SMC_ROWS = 7

# SmcDisturbanceObserver (disturbance_observer.py), its DiscreteSmc block after its own.
_DOB_AD00 = 0  # exact ZOH transition of the nominal model over Ts
_DOB_AD01 = 1
_DOB_AD10 = 2
_DOB_AD11 = 3
_DOB_BD0 = 4  # ... and its force input
_DOB_BD1 = 5
_DOB_INPUT_GAIN = 6  # b_N (N per input unit)
_DOB_ALPHA = 7  # compensation gain of (4.9)
_DOB_DOT = 8  # how np.dot rounds (dot_rounding)
_DOB_SMC = 9  # start of the observer SMC's constants
_DOB_CONSTS = _DOB_SMC + _SMC_CONSTS
_DOB_X = 0  # x_hat (m)
_DOB_XD = 1  # its rate (m/s)
_DOB_ESTIMATE = 2  # F_d_hat (N), estimate_n
_DOB_SMC_ROWS = 3  # start of the observer SMC's rows
_DOB_ROWS = _DOB_SMC_ROWS + _SMC_ROWS

# DiscretePid (pid.py), called with the error rate as the controller does.
_PID_KP = 0  # K_p
_PID_KI_TS = 1  # K_i * Ts, as the reference's g.ki * ts
_PID_KD = 2  # K_d
_PID_BETA = 3  # derivative filter pole; 0.0: none
_PID_U_MIN = 4
_PID_U_MAX = 5
_PID_CONSTS = 6
_PID_INTEGRAL = 0  # integral term (output units)
_PID_E_PREV = 1  # e(k-1) (m)
_PID_DE_F = 2  # filtered error rate (m/s)
_PID_SATURATIONS = 3  # saturation_count
_PID_ROWS = 4

# AlphaBetaPredictor (alpha_beta.py), the measured feed-forward's tracker of r - q_1.
_AB_ALPHA = 0
_AB_BETA_PER_S = 1  # beta / T (1/s)
_AB_PERIOD = 2  # T (s)
_AB_CONSTS = 3
_AB_VALUE = 0  # x_hat (m)
_AB_RATE = 1  # v_hat (m/s)
_AB_ROWS = 2

# EncoderIntervalEstimate and TipAidedNutEstimate (encoder_estimate.py).
_NUT_RESOLUTION = 0  # q, travel per count (m)
_NUT_MARGIN = 1  # tip-aided: margin_m (m)
_NUT_HIGH_MARGIN = 2  # q + margin_m (m)
_NUT_WIDEN = 3  # drift_m_per_s * Ts (m)
_NUT_AD00 = 4  # exact ZOH transition of the nominal piezo (5.5) over Ts
_NUT_AD01 = 5
_NUT_AD10 = 6
_NUT_AD11 = 7
_NUT_BD0 = 8  # ... and its voltage input (Bd times T_N, per volt)
_NUT_BD1 = 9
_NUT_DOT = 10  # how np.dot rounds (dot_rounding)
_NUT_CONSTS = 11
_NUT_POSITION = 0  # position_m, the estimate (m)
_NUT_MODEL_X = 1  # tip-aided: piezo model extension (m)
_NUT_MODEL_XD = 2  # ... and its rate (m/s)
_NUT_OFFSET_LOW = 3  # tip-aided: interval of the model offset b (m)
_NUT_OFFSET_HIGH = 4
_NUT_ROWS = 5

# HysteresisIncrement (hysteresis.py).
_HYS_ALPHA = 0  # alpha_h (1/V)
_HYS_MINUS_ALPHA = 1
_HYS_A_F = 2  # a_h (F)
_HYS_BRANCH_CAP = 3  # C_e + b_h (F)
_HYS_SLOPE = 4  # C_e + a_h (F)
_HYS_W_SS = 5  # (a_h - b_h) / alpha_h (C/V... = F), 0.0 when alpha_h is 0
_HYS_EXPLICIT_LIMIT = 6  # EXPLICIT_LIMIT
_HYS_NEWTON_ITERATIONS = 7  # NEWTON_ITERATIONS
_HYS_CONSTS = 8

# ForceObserver (force_observer.py): its own entries, the hysteresis, the observer.
_FO_CAPACITANCE = 0  # C_e (F)
_FO_TRANSDUCER = 1  # T_em (N/V)
_FO_HYS = 2  # start of the hysteresis constants
_FO_DOB = _FO_HYS + _HYS_CONSTS  # start of the observer's constants
_FO_CONSTS = _FO_DOB + _DOB_CONSTS
_FO_U_H = 0  # hysteresis voltage u_h (V)
_FO_Q = 1  # stack charge q (C)
_FO_U_IN = 2  # last applied voltage (V)
_FO_X = 3  # last extension (m)
_FO_PIEZO_VOLTAGE = 4  # u_p = u_in - u_h (V), piezo_voltage_v
_FO_DRIVE = 5  # scratch: driving charge r of the increment (C)
_FO_DELTA = 6  # scratch: the increment du_h (V)
_FO_DOB_ROWS = 7  # start of the observer's rows
_FO_ROWS = _FO_DOB_ROWS + _DOB_ROWS

# The limb controller (dual_stage.py LimbController) itself.
_CTL_PERIOD = 0  # Ts (s)
_CTL_CENTRE = 1  # centre_m (m)
_CTL_RECENTRE_TICKS = 2  # re-centring length (ticks), 0 outside the dual stage
_CTL_RECENTRE_DURATION = 3  # ... in seconds
_CTL_FEEDFORWARD_LEAD = 4  # (d + 1) Ts (s)
_CTL_MICRO_STIFFNESS = 5  # k_N of the micro nominal model (N/m)
_CTL_MICRO_INPUT_GAIN = 6  # T_N (N/V)
_CTL_SINGLE_STAGE_VOLTAGE = 7  # single_stage_voltage_v (V)
_CTL_DELAY = 8  # transport_delay_samples d
_CTL_DUAL = 9  # 1.0: *_dual mode
_CTL_USES_SMC = 10  # 1.0: smc_* mode
_CTL_TIP_FEEDBACK = 11  # 1.0: single stage fed back from the tip sensor
_CTL_FEEDFORWARD = 12  # 1.0: micro_feedforward (dual-stage SMC)
_CTL_TRACKER = 13  # 1.0: feed-forward from the measured nut (alpha-beta tracker)
_CTL_ESTIMATE = 14  # nut between counts: _RAW, _INTERVAL or _TIP_AIDED
_CTL_CONSTS = 15
_CTL_PREV_MACRO = 0  # last nut position used (m)
_CTL_PREV_TIP = 1  # last tip reading (m)
_CTL_HAS_PREV = 2  # 1.0 once they exist (the reference's _prev_macro is not None)
_CTL_LAST_Z = 3  # last measured piezo extension tip - nut (m)
_CTL_CENTRE_START = 4  # re-centring: the extension at the (re)start (m)
_CTL_CENTRE_SPAN = 5  # ... and centre_m minus it (m)
_CTL_TICKS = 6  # ticks since the (re)start (column 0)
_CTL_APPLIED_V = 7  # the voltage that acted over the last period (V), for the force observer
_CTL_ROWS = 8

_RAW = 0.0
_INTERVAL = 1.0
_TIP_AIDED = 2.0

# How np.dot((2, 2), (2, n)) rounds a row a0 x0 + a1 x1 (dot_rounding).
_DOT_PLAIN = 0.0  # both products rounded, then the sum
_DOT_FMA_LAST = 1.0  # fma(a1, x1, a0 x0)
_DOT_FMA_FIRST = 2.0  # fma(a0, x0, a1 x1)
_DOT_ROUNDINGS = (_DOT_PLAIN, _DOT_FMA_LAST, _DOT_FMA_FIRST)

# Where each block starts in the constants array ...
_P_CTL = 0
_P_MACRO = _P_CTL + _CTL_CONSTS  # macro SMC
_P_MICRO = _P_MACRO + _SMC_CONSTS  # micro SMC
_P_MACRO_OBS = _P_MICRO + _SMC_CONSTS
_P_MICRO_OBS = _P_MACRO_OBS + _DOB_CONSTS
_P_MACRO_PID = _P_MICRO_OBS + _DOB_CONSTS
_P_MICRO_PID = _P_MACRO_PID + _PID_CONSTS
_P_TRACKER = _P_MICRO_PID + _PID_CONSTS
_P_NUT = _P_TRACKER + _AB_CONSTS
_P_FORCE = _P_NUT + _NUT_CONSTS
_P_LEN = _P_FORCE + _FO_CONSTS
# ... and in the state array; the two delay lines (d + 1 rows each) come last.
_S_CTL = 0
_S_MACRO = _S_CTL + _CTL_ROWS
_S_MICRO = _S_MACRO + _SMC_ROWS
_S_MACRO_OBS = _S_MICRO + _SMC_ROWS
_S_MICRO_OBS = _S_MACRO_OBS + _DOB_ROWS
_S_MACRO_PID = _S_MICRO_OBS + _DOB_ROWS
_S_MICRO_PID = _S_MACRO_PID + _PID_ROWS
_S_TRACKER = _S_MICRO_PID + _PID_ROWS
_S_NUT = _S_TRACKER + _AB_ROWS
_S_FORCE = _S_NUT + _NUT_ROWS
_S_LINES = _S_FORCE + _FO_ROWS


# ---- numpy's elementwise functions on floats ------------------------------------------------


@kernel
def _maximum(a, b):
    """``np.maximum`` of two floats: NaN if either is NaN."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@kernel
def _minimum(a, b):
    """``np.minimum`` of two floats: NaN if either is NaN."""
    if a != a or b != b:
        return a + b
    return a if a <= b else b


@kernel
def _sign(x):
    """``np.sign``: -1, 0 or 1, NaN for NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return x


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` with one rounding (``llvm.fma.f64``: the FMA instruction, else libm)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        fnty = ir.FunctionType(double, [double, double, double])
        fma = builder.module.declare_intrinsic('llvm.fma', [double], fnty)
        return builder.call(fma, args)

    return sig, codegen


@kernel
def _dot_row(a0, a1, x0, x1, rounding):
    """``a0 x0 + a1 x1``, one row of ``np.dot(A, state)``, rounded as np.dot does."""
    if rounding == _DOT_FMA_LAST:
        return _fma(a1, x1, a0 * x0)
    if rounding == _DOT_FMA_FIRST:
        return _fma(a0, x0, a1 * x1)
    return a0 * x0 + a1 * x1


@kernel
def dot_candidates(a, state, out):
    """``np.dot(a, state)`` ((2, 2) by (2, n)) rounded each way of _DOT_ROUNDINGS, into
    ``out`` (3, 2, n); :func:`dot_rounding` compares them with numpy's."""
    for k in range(3):
        rounding = float(k)
        for j in range(state.shape[1]):
            for row in range(2):
                out[k, row, j] = _dot_row(a[row, 0], a[row, 1], state[0, j], state[1, j], rounding)


# ---- one kernel per reference method --------------------------------------------------------
# Each takes the constants ``p`` and the state ``st`` with the start of its block in them
# (``pb``, ``sb``; see the module docstring), and the channel ``i`` if it works on one.


@kernel
def smc_backward_difference(p, pb, st, sb, i, error):
    """The error rate :meth:`DiscreteSmc.step` computes without one given, channel ``i``.

    Backward difference (2.16) ``(e(k) - e(k-1)) / T_s``, ``0 * e`` on the first step.
    """
    if st[sb + _SMC_HAS_E_PREV, i] == 0.0:
        return 0.0 * error
    return (error - st[sb + _SMC_E_PREV, i]) * p[pb + _SMC_INV_TS]


@kernel
def smc_step(p, pb, st, sb, i, error, error_rate, offset):
    """:meth:`DiscreteSmc.step` for channel ``i``: incremental SMC, thesis (2.15)/(4.6).

    ``s(k) = de(k) + C e(k)``, ``u(k) = u(k-1) + (K (D + 1/T_s) s(k) - (K/T_s) s(k-1))``,
    ``de`` optionally low-pass filtered; with clipping the total ``u + offset`` is clipped,
    counted, and ``clip - offset`` stored (anti-windup). Returns the output.
    """
    st[sb + _SMC_E_PREV, i] = error
    st[sb + _SMC_HAS_E_PREV, i] = 1.0
    de = error_rate
    beta = p[pb + _SMC_BETA]
    if beta != 0.0:
        de = beta * st[sb + _SMC_DE_F, i] + (1.0 - beta) * de
        st[sb + _SMC_DE_F, i] = de
    s = de + p[pb + _SMC_C] * error
    u = st[sb + _SMC_U, i] + (
        p[pb + _SMC_K_NOW] * s - p[pb + _SMC_K_PREV] * st[sb + _SMC_S_PREV, i]
    )
    st[sb + _SMC_S_PREV, i] = s
    st[sb + _SMC_SLIDING, i] = s
    if p[pb + _SMC_CLIP] == 0.0:
        st[sb + _SMC_U, i] = u
        return u + offset
    total = u + offset
    clipped = _minimum(_maximum(total, p[pb + _SMC_U_MIN]), p[pb + _SMC_U_MAX])
    if clipped != total:
        st[sb + _SMC_SATURATIONS, i] += 1.0
    st[sb + _SMC_U, i] = clipped - offset
    return clipped


@kernel
def pid_step(p, pb, st, sb, i, error, error_rate):
    """:meth:`DiscretePid.step` for channel ``i`` with the error rate given (as the controller
    calls it) and no offset: positional PID, conditional integration, clipped output."""
    st[sb + _PID_E_PREV, i] = error
    de = error_rate
    beta = p[pb + _PID_BETA]
    if beta != 0.0:
        de = beta * st[sb + _PID_DE_F, i] + (1.0 - beta) * de
        st[sb + _PID_DE_F, i] = de
    trial = st[sb + _PID_INTEGRAL, i] + p[pb + _PID_KI_TS] * error
    total = p[pb + _PID_KP] * error + trial + p[pb + _PID_KD] * de + 0.0
    clipped = _minimum(_maximum(total, p[pb + _PID_U_MIN]), p[pb + _PID_U_MAX])
    saturated = clipped != total
    if saturated:
        st[sb + _PID_SATURATIONS, i] += 1.0
    winding = saturated and _sign(total - clipped) == _sign(error)
    if not winding:
        st[sb + _PID_INTEGRAL, i] = trial
    return clipped


@kernel
def _zoh(p, pb, x, xd, force):
    """``np.dot(Ad, [x, xd]) + Bd force`` of a :class:`SmcDisturbanceObserver` block (the
    exact ZOH step of the nominal model, np.dot's rounding: see the module docstring)."""
    rounding = p[pb + _DOB_DOT]
    x_new = _dot_row(p[pb + _DOB_AD00], p[pb + _DOB_AD01], x, xd, rounding)
    xd_new = _dot_row(p[pb + _DOB_AD10], p[pb + _DOB_AD11], x, xd, rounding)
    return x_new + p[pb + _DOB_BD0] * force, xd_new + p[pb + _DOB_BD1] * force


@kernel
def observer_advance(p, pb, st, sb, i, applied_input):
    """:meth:`SmcDisturbanceObserver.advance` for channel ``i``: the nominal model (4.2) over
    ``[k-1, k]`` (exact ZOH) driven by ``b_N u - F_d_hat``; returns ``x_hat(k)`` (m)."""
    force = p[pb + _DOB_INPUT_GAIN] * applied_input - st[sb + _DOB_ESTIMATE, i]
    x, xd = _zoh(p, pb, st[sb + _DOB_X, i], st[sb + _DOB_XD, i], force)
    st[sb + _DOB_X, i] = x
    st[sb + _DOB_XD, i] = xd
    return x


@kernel
def observer_correct(p, pb, st, sb, i, measured_position_m):
    """:meth:`SmcDisturbanceObserver.correct` for channel ``i``: the observer SMC (4.6) on
    ``x(k) - x_hat(k)`` (backward difference, unclipped), ``F_d_hat = -v``."""
    smc_pb = pb + _DOB_SMC
    smc_sb = sb + _DOB_SMC_ROWS
    error = measured_position_m - st[sb + _DOB_X, i]
    rate = smc_backward_difference(p, smc_pb, st, smc_sb, i, error)
    v = smc_step(p, smc_pb, st, smc_sb, i, error, rate, 0.0)
    st[sb + _DOB_ESTIMATE, i] = -v
    return -v


@kernel
def observer_compensation(p, pb, st, sb, i):
    """:meth:`SmcDisturbanceObserver.compensation`: ``alpha F_d_hat / b_N`` (4.9)."""
    return p[pb + _DOB_ALPHA] * st[sb + _DOB_ESTIMATE, i] / p[pb + _DOB_INPUT_GAIN]


@kernel
def observer_predict_position(p, pb, st, sb, i, line, d, last_input):
    """:meth:`SmcDisturbanceObserver.predict_position` for channel ``i`` with the inputs in
    flight (rows ``line + d - 1 .. line`` of the delay line, oldest first) and then
    ``last_input``: the nominal model (4.2) with ``F_d_hat`` held (m)."""
    x = st[sb + _DOB_X, i]
    xd = st[sb + _DOB_XD, i]
    gain = p[pb + _DOB_INPUT_GAIN]
    estimate = st[sb + _DOB_ESTIMATE, i]
    for j in range(d - 1, -1, -1):
        x, xd = _zoh(p, pb, x, xd, gain * st[line + j, i] - estimate)
    x, xd = _zoh(p, pb, x, xd, gain * last_input - estimate)
    return x


@kernel
def interval_estimate_update(p, pb, st, sb, i, encoder_m, predicted_m):
    """:meth:`EncoderIntervalEstimate.update`: the observer's prediction (4.2) clipped to the
    count ``[n q, n q + q]`` (m)."""
    high = encoder_m + p[pb + _NUT_RESOLUTION]
    position = _minimum(_maximum(predicted_m, encoder_m), high)
    st[sb + _NUT_POSITION, i] = position
    return position


@kernel
def tip_aided_estimate_update(p, pb, st, sb, i, encoder_m, tip_m, applied_voltage_v):
    """:meth:`TipAidedNutEstimate.update` for channel ``i``: the nominal piezo (5.5) over
    ``[k-1, k]``, ``s = tip - z_model``, the offset interval widened by the drift and
    intersected with the count's (restarted at its middle when they contradict), the estimate
    ``s`` plus the interval's middle clipped to the count (m)."""
    x = st[sb + _NUT_MODEL_X, i]
    xd = st[sb + _NUT_MODEL_XD, i]
    rounding = p[pb + _NUT_DOT]
    x_new = _dot_row(p[pb + _NUT_AD00], p[pb + _NUT_AD01], x, xd, rounding)
    xd_new = _dot_row(p[pb + _NUT_AD10], p[pb + _NUT_AD11], x, xd, rounding)
    x_new = x_new + p[pb + _NUT_BD0] * applied_voltage_v
    st[sb + _NUT_MODEL_X, i] = x_new
    st[sb + _NUT_MODEL_XD, i] = xd_new + p[pb + _NUT_BD1] * applied_voltage_v
    s = tip_m - x_new
    low_count = encoder_m - s
    widen = p[pb + _NUT_WIDEN]
    low = _maximum(st[sb + _NUT_OFFSET_LOW, i] - widen, low_count - p[pb + _NUT_MARGIN])
    high = _minimum(st[sb + _NUT_OFFSET_HIGH, i] + widen, low_count + p[pb + _NUT_HIGH_MARGIN])
    if low > high:  # contradicted: restart between the two
        middle = 0.5 * (low + high)
        low = middle
        high = middle
    st[sb + _NUT_OFFSET_LOW, i] = low
    st[sb + _NUT_OFFSET_HIGH, i] = high
    estimate = s + 0.5 * (low + high)
    position = _minimum(_maximum(estimate, encoder_m), encoder_m + p[pb + _NUT_RESOLUTION])
    st[sb + _NUT_POSITION, i] = position
    return position


@kernel
def alpha_beta_update(p, pb, st, sb, i, measured):
    """:meth:`AlphaBetaPredictor.update` for channel ``i``: predict one period at the tracked
    rate, correct level and rate by the residual; returns ``x_hat(k)``."""
    predicted = st[sb + _AB_VALUE, i] + p[pb + _AB_PERIOD] * st[sb + _AB_RATE, i]
    residual = measured - predicted
    value = predicted + p[pb + _AB_ALPHA] * residual
    st[sb + _AB_VALUE, i] = value
    st[sb + _AB_RATE, i] = st[sb + _AB_RATE, i] + p[pb + _AB_BETA_PER_S] * residual
    return value


@kernel
def alpha_beta_predict(st, sb, i, ahead_s):
    """:meth:`AlphaBetaPredictor.predict`: ``x_hat + ahead_s v_hat``."""
    return st[sb + _AB_VALUE, i] + ahead_s * st[sb + _AB_RATE, i]


@kernel
def hysteresis_increment(p, pb, st, drive, u_h, q, delta):
    """:class:`HysteresisIncrement` for all channels: ``du_h`` into row ``delta`` for the
    driving charges of row ``drive`` at rows ``u_h``, ``q``, thesis (3.12)-(3.14).

    The first-order guess ``r / (C_e + b_h + alpha_h sgn(r) w_0)``, ``w_0 = a_h u_h - q``,
    kept for every channel when the largest ``|du_h| alpha_h`` over the channels is below
    EXPLICIT_LIMIT (NaN: never); else ``NEWTON_ITERATIONS`` Newton steps on the branch
    integral ``(C_e + a_h) delta + (1 - exp(-alpha_h |delta|)) (w_0 - w_ss) = r``.
    """
    n = st.shape[1]
    alpha = p[pb + _HYS_ALPHA]
    a_f = p[pb + _HYS_A_F]
    branch_cap = p[pb + _HYS_BRANCH_CAP]
    if alpha == 0.0:
        for i in range(n):
            st[delta, i] = st[drive, i] / branch_cap
        return
    largest = 0.0
    for i in range(n):
        w0 = a_f * st[u_h, i] - st[q, i]
        du = st[drive, i] / (branch_cap + (alpha * _sign(st[drive, i])) * w0)
        st[delta, i] = du
        largest = abs(du) if i == 0 else _maximum(largest, abs(du))  # np.maximum.reduce
    if largest * alpha < p[pb + _HYS_EXPLICIT_LIMIT]:
        return
    slope = p[pb + _HYS_SLOPE]
    minus_alpha = p[pb + _HYS_MINUS_ALPHA]
    w_ss = p[pb + _HYS_W_SS]
    for i in range(n):
        r = st[drive, i]
        sign = _sign(r)
        alpha_s = alpha * sign
        offset = (a_f * st[u_h, i] - st[q, i]) - sign * w_ss  # w0 - w_ss
        du = st[delta, i]
        for _ in range(int(p[pb + _HYS_NEWTON_ITERATIONS])):
            # exp(-|alpha delta|) as the reference rounds it: exp(|delta| * -alpha)
            decay = math.exp(abs(du) * minus_alpha)
            du = du - (slope * du + offset - decay * offset - r) / (
                slope + alpha_s * decay * offset
            )
        st[delta, i] = du


@kernel
def force_observer_update(p, pb, st, sb, extension, applied_voltage):
    """:meth:`ForceObserver.update` for all channels (rows ``extension`` (m) and
    ``applied_voltage`` (V) of ``st``), thesis (4.14)-(4.16).

    ``u_p = u_in - u_h`` (3.6) with ``u_h`` advanced by the hysteresis increment for the
    driving charge ``r = C_e du_in + T_em dx``, ``q = C_e u_p + T_em x``, then the SMC
    observer (4.15)-(4.16) on the piezo model driven by ``T_em u_p``: ``F_ext_hat``.
    """
    n = st.shape[1]
    c_e = p[pb + _FO_CAPACITANCE]
    t_em = p[pb + _FO_TRANSDUCER]
    for i in range(n):
        st[sb + _FO_DRIVE, i] = c_e * (st[applied_voltage, i] - st[sb + _FO_U_IN, i]) + t_em * (
            st[extension, i] - st[sb + _FO_X, i]
        )
    hysteresis_increment(
        p, pb + _FO_HYS, st, sb + _FO_DRIVE, sb + _FO_U_H, sb + _FO_Q, sb + _FO_DELTA
    )
    obs_pb = pb + _FO_DOB
    obs_sb = sb + _FO_DOB_ROWS
    for i in range(n):
        x = st[extension, i]
        u_in = st[applied_voltage, i]
        u_h = st[sb + _FO_U_H, i] + st[sb + _FO_DELTA, i]
        st[sb + _FO_U_H, i] = u_h
        st[sb + _FO_U_IN, i] = u_in
        st[sb + _FO_X, i] = x
        u_p = u_in - u_h
        st[sb + _FO_Q, i] = c_e * u_p + t_em * x
        st[sb + _FO_PIEZO_VOLTAGE, i] = u_p
        observer_advance(p, obs_pb, st, obs_sb, i, u_p)
        observer_correct(p, obs_pb, st, obs_sb, i, x)


@kernel
def _quintic(tau):
    """:meth:`QuinticProfile.evaluate`'s ``s`` and ``s'`` at ``tau`` (clipped to [0, 1])."""
    t = _minimum(_maximum(tau, 0.0), 1.0)
    t2 = t * t
    s = t2 * t * (10.0 - 15.0 * t + 6.0 * t2)
    s1 = 30.0 * t2 * (1.0 - 2.0 * t + t2)
    return s, s1


@kernel
def recentring_profile(p, st):
    """:meth:`PiezoCentre.macro_target`'s quintic for this tick, the same for
    every channel: ``(recentring, s, s' / duration)``; the centre is ``start + s span``."""
    ticks = st[_S_CTL + _CTL_TICKS, 0]
    length = p[_P_CTL + _CTL_RECENTRE_TICKS]
    if p[_P_CTL + _CTL_DUAL] == 0.0 or not ticks < length:
        return False, 0.0, 0.0
    s, ds = _quintic(ticks / length)
    return True, s, ds / p[_P_CTL + _CTL_RECENTRE_DURATION]


@kernel
def micro_feedforward(p, st, i, r, rd, qm, current):
    """The piezo feed-forward (micro_stage.py) for channel ``i``: ``k_N z_ff / T_N``
    (5.5) with ``z_ff = r - q_1`` when the voltage acts, ``(d + 1) T_s`` ahead: from the
    alpha-beta tracker of the measured ``r - q_1``, or ``r + lead rd`` minus the macro
    observer's prediction (4.2) through the currents in flight."""
    lead = p[_P_CTL + _CTL_FEEDFORWARD_LEAD]
    if p[_P_CTL + _CTL_TRACKER] != 0.0:
        alpha_beta_update(p, _P_TRACKER, st, _S_TRACKER, i, r - qm)
        z_ff = alpha_beta_predict(st, _S_TRACKER, i, lead)
    else:
        d = int(p[_P_CTL + _CTL_DELAY])
        q1_hat = observer_predict_position(
            p, _P_MACRO_OBS, st, _S_MACRO_OBS, i, _S_LINES, d, current
        )
        z_ff = r + lead * rd - q1_hat
    return p[_P_CTL + _CTL_MICRO_STIFFNESS] * z_ff / p[_P_CTL + _CTL_MICRO_INPUT_GAIN]


@kernel
def delay_line_push(st, line, d, i, command):
    """``CommandDelay.push`` for channel ``i``: rows ``line .. line + d`` newest first."""
    for j in range(d, 0, -1):
        st[line + j, i] = st[line + j - 1, i]
    st[line, i] = command


@kernel
def limb_channel(p, st, i, recentring, s, ds_per_s, r, rd, qm, tip):
    """:meth:`LimbController.step` for channel ``i``: ``(current, voltage)`` (A, V).

    The macro observer's one-step prediction (4.2) and the nut estimate between counts, the
    rates, ``z = tip - q_1``, the macro target (re-centring quintic, thesis Sec. 5.4), the
    macro loop (SMC (2.15) + observer (4.6)/(4.9), or PID), the micro loop on
    ``e_2 = r - tip`` (SMC + observer + feed-forward (5.5), PID, or the fixed single-stage
    voltage), the delay lines. ``z`` and the voltage that acted are left in rows
    ``_CTL_LAST_Z`` and ``_CTL_APPLIED_V`` for the force observer (:func:`limb_tick_end`).
    """
    d = int(p[_P_CTL + _CTL_DELAY])
    line_i = _S_LINES
    line_v = _S_LINES + d + 1
    dual = p[_P_CTL + _CTL_DUAL] != 0.0
    uses_smc = p[_P_CTL + _CTL_USES_SMC] != 0.0
    applied_i = st[line_i + d, i]
    applied_v = st[line_v + d, i]
    if uses_smc:
        predicted = observer_advance(p, _P_MACRO_OBS, st, _S_MACRO_OBS, i, applied_i)
        estimate = p[_P_CTL + _CTL_ESTIMATE]
        if estimate == _TIP_AIDED:
            qm = tip_aided_estimate_update(p, _P_NUT, st, _S_NUT, i, qm, tip, applied_v)
        elif estimate == _INTERVAL:
            qm = interval_estimate_update(p, _P_NUT, st, _S_NUT, i, qm, predicted)
    if st[_S_CTL + _CTL_HAS_PREV, i] != 0.0:
        period = p[_P_CTL + _CTL_PERIOD]
        macro_rate = (qm - st[_S_CTL + _CTL_PREV_MACRO, i]) / period
        tip_rate = (tip - st[_S_CTL + _CTL_PREV_TIP, i]) / period
    else:
        macro_rate = 0.0
        tip_rate = 0.0
    st[_S_CTL + _CTL_PREV_MACRO, i] = qm
    st[_S_CTL + _CTL_PREV_TIP, i] = tip
    st[_S_CTL + _CTL_HAS_PREV, i] = 1.0
    z_meas = tip - qm
    st[_S_CTL + _CTL_LAST_Z, i] = z_meas
    st[_S_CTL + _CTL_APPLIED_V, i] = applied_v

    target_rate = rd
    if dual:
        y1 = qm
        y1_rate = macro_rate
        if recentring:
            span = st[_S_CTL + _CTL_CENTRE_SPAN, i]
            target = r - (st[_S_CTL + _CTL_CENTRE_START, i] + s * span)
            target_rate = rd - ds_per_s * span
        else:
            target = r - p[_P_CTL + _CTL_CENTRE]
    elif p[_P_CTL + _CTL_TIP_FEEDBACK] != 0.0:
        y1 = tip
        y1_rate = tip_rate
        target = r
    else:
        y1 = qm
        y1_rate = macro_rate
        target = r
    e1 = target - y1
    e1_rate = target_rate - y1_rate
    if uses_smc:
        observer_correct(p, _P_MACRO_OBS, st, _S_MACRO_OBS, i, y1)
        offset = observer_compensation(p, _P_MACRO_OBS, st, _S_MACRO_OBS, i)
        current = smc_step(p, _P_MACRO, st, _S_MACRO, i, e1, e1_rate, offset)
    else:
        current = pid_step(p, _P_MACRO_PID, st, _S_MACRO_PID, i, e1, e1_rate)

    if dual:
        e2 = r - tip
        e2_rate = rd - tip_rate
        if uses_smc:
            observer_advance(p, _P_MICRO_OBS, st, _S_MICRO_OBS, i, applied_v)
            observer_correct(p, _P_MICRO_OBS, st, _S_MICRO_OBS, i, z_meas)
            offset = observer_compensation(p, _P_MICRO_OBS, st, _S_MICRO_OBS, i)
            if p[_P_CTL + _CTL_FEEDFORWARD] != 0.0:
                offset = offset + micro_feedforward(p, st, i, r, rd, qm, current)
            voltage = smc_step(p, _P_MICRO, st, _S_MICRO, i, e2, e2_rate, offset)
        else:
            voltage = pid_step(p, _P_MICRO_PID, st, _S_MICRO_PID, i, e2, e2_rate)
    else:
        voltage = p[_P_CTL + _CTL_SINGLE_STAGE_VOLTAGE]
    delay_line_push(st, line_i, d, i, current)
    delay_line_push(st, line_v, d, i, voltage)
    return current, voltage


@kernel
def limb_tick_end(p, st):
    """The end of :meth:`LimbController.step` after every channel: the force observer
    (diagnostics only: no command depends on it) and the tick count."""
    force_observer_update(p, _P_FORCE, st, _S_FORCE, _S_CTL + _CTL_LAST_Z, _S_CTL + _CTL_APPLIED_V)
    st[_S_CTL + _CTL_TICKS, 0] += 1.0


# ---- the entry points (explicit run-time types, see warm_up) --------------------------------

_STEP_SIGNATURE = (
    'void(float64[::1], float64[:, ::1], float64[::1], float64[::1], float64[::1], '
    'float64[::1], float64[:, ::1])'
)
_STEP_ONE_SIGNATURE = (
    'UniTuple(float64, 2)(float64[::1], float64[:, ::1], float64, float64, float64, float64)'
)


@kernel
def limb_step(p, st, reference_m, reference_velocity_m_s, macro_position_m, tip_position_m, out):
    """One tick for ``n`` limbs: inputs (n,), commands into ``out`` (2, n) (current, voltage).

    Raises ValueError, before any state changes, unless every input has ``n`` entries.
    """
    n = st.shape[1]
    if (
        reference_m.shape[0] != n
        or reference_velocity_m_s.shape[0] != n
        or macro_position_m.shape[0] != n
        or tip_position_m.shape[0] != n
        or out.shape[0] != 2
        or out.shape[1] != n
    ):
        raise ValueError('limb_step: every input needs shape (n,), out (2, n)')
    recentring, s, ds_per_s = recentring_profile(p, st)
    for i in range(n):
        out[0, i], out[1, i] = limb_channel(
            p,
            st,
            i,
            recentring,
            s,
            ds_per_s,
            reference_m[i],
            reference_velocity_m_s[i],
            macro_position_m[i],
            tip_position_m[i],
        )
    limb_tick_end(p, st)


@kernel
def limb_step_one(p, st, reference_m, reference_velocity_m_s, macro_position_m, tip_position_m):
    """One tick for one limb (n == 1): floats in, ``(current_a, voltage_v)`` out, no array
    built. Raises ValueError, before any state changes, unless n == 1."""
    if st.shape[1] != 1:
        raise ValueError('limb_step_one: only for n == 1')
    recentring, s, ds_per_s = recentring_profile(p, st)
    current, voltage = limb_channel(
        p,
        st,
        0,
        recentring,
        s,
        ds_per_s,
        reference_m,
        reference_velocity_m_s,
        macro_position_m,
        tip_position_m,
    )
    limb_tick_end(p, st)
    return current, voltage


_CANDIDATES_SIGNATURE = 'void(float64[:, ::1], float64[:, ::1], float64[:, :, ::1])'
_warm = False
_dot_roundings: dict[int, float] = {}


def warm_up() -> None:
    """Compile (or load from the on-disk cache) the entry kernels for their run-time types.

    :func:`limb_step` for float64 C-contiguous arrays, :func:`limb_step_one` for floats (the
    method kernels above are compiled with them, as their callees); then their compilation is
    disabled, so a call with other types raises ``TypeError`` instead of compiling in a loop.
    Called by :class:`CompiledLimbController` (once per process) and by
    ``python -m smc_stewart.core.compiled``.
    """
    global _warm
    if _warm:
        return
    for dispatcher, signature in (
        (limb_step, _STEP_SIGNATURE),
        (limb_step_one, _STEP_ONE_SIGNATURE),
        (dot_candidates, _CANDIDATES_SIGNATURE),
    ):
        dispatcher.compile(signature)
        dispatcher.disable_compile()
    _warm = True


def dot_rounding(n: int) -> float:
    """How this numpy rounds ``np.dot`` of a (2, 2) by a (2, n) float64 array: one of
    ``_DOT_ROUNDINGS`` (plain products, or which product a fused multiply-add keeps exact).

    Found once per ``n`` and process from 64 seeded random products. If none of the three
    matches (a BLAS that sums otherwise) the kernel uses the plain products and the
    observers agree with the reference to round-off only (logged as a warning).
    """
    if n in _dot_roundings:
        return _dot_roundings[n]
    warm_up()
    rng = np.random.default_rng(20240611)
    candidates = np.empty((3, 2, n))
    matching = set(_DOT_ROUNDINGS)
    for _ in range(64):
        a = rng.standard_normal((2, 2))
        state = rng.standard_normal((2, n))
        dot_candidates(a, state, candidates)
        numpy_dot = np.dot(a, state)
        matching = {k for k in matching if np.array_equal(candidates[int(k)], numpy_dot)}
    if not matching:
        _log.warning(
            'np.dot((2, 2), (2, %d)) rounds neither as plain products nor with one fused '
            'multiply-add: the compiled observers agree with the reference to round-off only',
            n,
        )
    rounding = min(matching, default=_DOT_PLAIN)
    _dot_roundings[n] = rounding
    return rounding


# ---- the constants, as the reference objects precompute them --------------------------------


def _smc_constants(p: np.ndarray, base: int, gains: SmcGains, period_s, u_min, u_max) -> None:
    """:class:`DiscreteSmc`'s constants (``__init__``) into ``p[base:]``."""
    if gains.derivative == 'filtered':
        beta = math.exp(-2.0 * math.pi * gains.derivative_filter_hz * period_s)
    else:
        beta = 0.0
    clip = u_min is not None and u_max is not None
    p[base + _SMC_C] = gains.c_per_s
    p[base + _SMC_K_NOW] = gains.gain_k * (gains.d_per_s + 1.0 / period_s)
    p[base + _SMC_K_PREV] = gains.gain_k / period_s
    p[base + _SMC_INV_TS] = 1.0 / period_s
    p[base + _SMC_BETA] = beta
    p[base + _SMC_CLIP] = 1.0 if clip else 0.0
    p[base + _SMC_U_MIN] = u_min if clip else 0.0
    p[base + _SMC_U_MAX] = u_max if clip else 0.0


def _observer_constants(
    p: np.ndarray,
    base: int,
    model: NominalModel,
    gains: SmcGains,
    alpha: float,
    period_s,
    rounding: float,
) -> None:
    """:class:`SmcDisturbanceObserver`'s constants into ``p[base:]``."""
    ad, bd = model.discretise(period_s)
    p[base + _DOB_DOT] = rounding
    p[base + _DOB_AD00], p[base + _DOB_AD01] = ad[0, 0], ad[0, 1]
    p[base + _DOB_AD10], p[base + _DOB_AD11] = ad[1, 0], ad[1, 1]
    p[base + _DOB_BD0], p[base + _DOB_BD1] = bd[0], bd[1]
    p[base + _DOB_INPUT_GAIN] = model.input_gain
    p[base + _DOB_ALPHA] = alpha
    _smc_constants(p, base + _DOB_SMC, gains, period_s, None, None)


def _pid_constants(p: np.ndarray, base: int, gains: PidGains, period_s, u_min, u_max) -> None:
    """:class:`DiscretePid`'s constants into ``p[base:]``."""
    fhz = gains.derivative_filter_hz
    p[base + _PID_KP] = gains.kp
    p[base + _PID_KI_TS] = gains.ki * period_s
    p[base + _PID_KD] = gains.kd
    p[base + _PID_BETA] = math.exp(-2.0 * math.pi * fhz * period_s) if fhz > 0.0 else 0.0
    p[base + _PID_U_MIN] = u_min
    p[base + _PID_U_MAX] = u_max


def _force_observer_constants(
    p: np.ndarray, base: int, piezo: PiezoParams, gains: SmcGains, period_s, rounding: float
) -> None:
    """:class:`ForceObserver`'s constants (with its :class:`HysteresisIncrement` and
    observer) into ``p[base:]``."""
    hp = piezo.hysteresis
    alpha = hp.alpha_per_v
    cap = piezo.capacitance_f
    h = base + _FO_HYS
    p[base + _FO_CAPACITANCE] = cap
    p[base + _FO_TRANSDUCER] = piezo.transducer_n_per_v
    p[h + _HYS_ALPHA] = alpha
    p[h + _HYS_MINUS_ALPHA] = -alpha
    p[h + _HYS_A_F] = hp.a_f
    p[h + _HYS_BRANCH_CAP] = cap + hp.b_f
    p[h + _HYS_SLOPE] = cap + hp.a_f
    p[h + _HYS_W_SS] = (hp.a_f - hp.b_f) / alpha if alpha else 0.0
    p[h + _HYS_EXPLICIT_LIMIT] = EXPLICIT_LIMIT
    p[h + _HYS_NEWTON_ITERATIONS] = NEWTON_ITERATIONS
    model = _force_model(piezo)
    _observer_constants(p, base + _FO_DOB, model, gains, 1.0, period_s, rounding)


def _force_model(piezo: PiezoParams) -> NominalModel:
    """The force observer's nominal model (with the plain ``T_em``, no branch gain)."""
    return NominalModel(
        piezo.mass_kg, piezo.damping_n_s_per_m, piezo.stiffness_n_per_m, piezo.transducer_n_per_v
    )


# ---- the state of a (re)start, as the reference objects' reset() build it -------------------


def _row(value, n: int) -> np.ndarray:
    """``np.broadcast_to(np.asarray(value, float), (n,))``, as the reference's resets."""
    return np.broadcast_to(np.asarray(value, float), (n,))


def _smc_reset(st: np.ndarray, base: int, u0) -> None:
    """:meth:`DiscreteSmc.reset`: ``u(k-1) = u0``, no error history (rows of ``st[base:]``)."""
    st[base : base + _SMC_ROWS] = 0.0
    st[base + _SMC_U] = _row(u0, st.shape[1])


def _observer_reset(st: np.ndarray, base: int, model: NominalModel, position_m, input_u):
    """:meth:`SmcDisturbanceObserver.reset`: at rest at ``position_m``, the estimate matching
    the steady input; returns the estimate (N)."""
    n = st.shape[1]
    x = _row(position_m, n)
    d0 = model.input_gain * _row(input_u, n) - (model.stiffness_n_per_m * x)
    st[base + _DOB_X] = x
    st[base + _DOB_XD] = 0.0
    _smc_reset(st, base + _DOB_SMC_ROWS, -d0)
    st[base + _DOB_ESTIMATE] = d0
    return d0


def _pid_reset(st: np.ndarray, base: int, integral) -> None:
    """:meth:`DiscretePid.reset`: the integral term starts at ``integral``."""
    st[base : base + _PID_ROWS] = 0.0
    st[base + _PID_INTEGRAL] = _row(integral, st.shape[1])


class CompiledLimbController:
    """:class:`~smc_stewart.core.dual_stage.LimbController` (every mode), one kernel call a tick.

    Same parameters, attributes, methods and results (to round-off, see the module
    docstring) as the reference, for every mode. Built by
    :func:`~smc_stewart.core.dual_stage.make_limb_controller` when ``core.implementation``
    is ``compiled``.

    Parameters
    ----------
    cfg : LimbControlConfig
    n : int
        Number of limbs (columns of the state).
    period_s : float
    mode : str
        One of :data:`~smc_stewart.core.dual_stage.MODES` (resolved, no alias).
    """

    def __init__(self, cfg: LimbControlConfig, n: int, period_s: float, mode: str):
        if mode not in MODES:
            raise ValueError(f'unknown limb controller mode {mode!r}: expected one of {MODES}')
        warm_up()
        self.cfg = cfg
        self.n = n
        self.period_s = period_s
        self.mode = mode
        self.dual = mode.endswith('_dual')
        self.uses_smc = mode.startswith('smc_')
        ilim = cfg.current_limit_a
        rounding = dot_rounding(n)  # of np.dot((2, 2), (2, n)), as the reference's calls
        p = np.zeros(_P_LEN)
        if self.uses_smc:
            _smc_constants(p, _P_MACRO, cfg.macro, period_s, -ilim, ilim)
            _smc_constants(p, _P_MICRO, cfg.micro, period_s, cfg.voltage_min_v, cfg.voltage_max_v)
            for base, model, obs in (
                (_P_MACRO_OBS, cfg.macro_model, cfg.macro_observer),
                (_P_MICRO_OBS, cfg.micro_model, cfg.micro_observer),
            ):
                _observer_constants(p, base, model, obs.smc, obs.alpha, period_s, rounding)
        else:
            _pid_constants(p, _P_MACRO_PID, cfg.pid_macro, period_s, -ilim, ilim)
            _pid_constants(
                p, _P_MICRO_PID, cfg.pid_micro, period_s, cfg.voltage_min_v, cfg.voltage_max_v
            )
        _force_observer_constants(p, _P_FORCE, cfg.piezo, cfg.force_observer, period_s, rounding)
        self._force_model = _force_model(cfg.piezo)
        # Dual-stage SMC feed-forward from the measured nut: the macro error r - q_1, tracked.
        measured_feedforward = cfg.micro_feedforward and cfg.micro_feedforward_source == 'measured'
        self._tracker = self.uses_smc and self.dual and measured_feedforward
        if self._tracker:
            alpha, beta = alpha_beta_gains(cfg.micro_feedforward_filter_hz, period_s)
            p[_P_TRACKER + _AB_ALPHA] = alpha
            p[_P_TRACKER + _AB_BETA_PER_S] = beta / period_s
            p[_P_TRACKER + _AB_PERIOD] = period_s
        # Between encoder counts (SMC modes): tip-aided in the dual stage, else interval.
        if self.uses_smc and cfg.encoder_estimate == 'tip_aided' and self.dual:
            self._estimate = _TIP_AIDED
        elif self.uses_smc and cfg.encoder_estimate != 'raw':
            self._estimate = _INTERVAL
        else:
            self._estimate = _RAW
        resolution = float(cfg.encoder_resolution_m)
        if self._estimate != _RAW and not resolution > 0.0:
            raise ValueError(f'encoder resolution must be positive, got {resolution!r} m')
        p[_P_NUT + _NUT_RESOLUTION] = resolution
        if self._estimate == _TIP_AIDED:
            drift, margin = cfg.tip_aided_drift_m_per_s, cfg.tip_aided_margin_m
            if not (drift >= 0.0 and margin >= 0.0):
                raise ValueError(f'drift ({drift!r} m/s) and margin ({margin!r} m) must be >= 0')
            model = cfg.micro_model
            ad, bd = model.discretise(period_s)
            bd_per_v = bd * model.input_gain
            p[_P_NUT + _NUT_MARGIN] = float(margin)
            p[_P_NUT + _NUT_HIGH_MARGIN] = resolution + float(margin)
            p[_P_NUT + _NUT_WIDEN] = float(drift) * period_s
            p[_P_NUT + _NUT_AD00], p[_P_NUT + _NUT_AD01] = ad[0, 0], ad[0, 1]
            p[_P_NUT + _NUT_AD10], p[_P_NUT + _NUT_AD11] = ad[1, 0], ad[1, 1]
            p[_P_NUT + _NUT_BD0], p[_P_NUT + _NUT_BD1] = bd_per_v[0], bd_per_v[1]
            p[_P_NUT + _NUT_DOT] = rounding
            self._static_m_per_v = model.static_gain_m_per_input()
        # Re-centring after a (re)start (dual stage), the feed-forward's lead, the rest.
        recentre_ticks = int(round(cfg.recentre_s / period_s)) if self.dual else 0
        d = cfg.transport_delay_samples
        p[_P_CTL + _CTL_PERIOD] = period_s
        p[_P_CTL + _CTL_CENTRE] = cfg.centre_m
        p[_P_CTL + _CTL_RECENTRE_TICKS] = recentre_ticks
        p[_P_CTL + _CTL_RECENTRE_DURATION] = recentre_ticks * period_s
        p[_P_CTL + _CTL_FEEDFORWARD_LEAD] = (d + 1) * period_s
        p[_P_CTL + _CTL_MICRO_STIFFNESS] = cfg.micro_model.stiffness_n_per_m
        p[_P_CTL + _CTL_MICRO_INPUT_GAIN] = cfg.micro_model.input_gain
        p[_P_CTL + _CTL_SINGLE_STAGE_VOLTAGE] = cfg.single_stage_voltage_v
        p[_P_CTL + _CTL_DELAY] = d
        p[_P_CTL + _CTL_DUAL] = 1.0 if self.dual else 0.0
        p[_P_CTL + _CTL_USES_SMC] = 1.0 if self.uses_smc else 0.0
        p[_P_CTL + _CTL_TIP_FEEDBACK] = 1.0 if cfg.single_stage_feedback == 'tip' else 0.0
        p[_P_CTL + _CTL_FEEDFORWARD] = 1.0 if cfg.micro_feedforward else 0.0
        p[_P_CTL + _CTL_TRACKER] = 1.0 if self._tracker else 0.0
        p[_P_CTL + _CTL_ESTIMATE] = self._estimate
        self._p = p
        self._rows = _S_LINES + 2 * (d + 1)
        self._line_i = _S_LINES
        self._line_v = _S_LINES + d + 1
        macro, micro = (_S_MACRO, _S_MICRO) if self.uses_smc else (_S_MACRO_PID, _S_MICRO_PID)
        saturations = _SMC_SATURATIONS if self.uses_smc else _PID_SATURATIONS
        self._macro_saturations = macro + saturations
        self._micro_saturations = micro + saturations
        self.reset()

    @property
    def ticks(self) -> int:
        """Ticks since the last :meth:`reset`."""
        return int(self._st[_S_CTL + _CTL_TICKS, 0])

    @ticks.setter
    def ticks(self, value: int) -> None:
        self._st[_S_CTL + _CTL_TICKS, 0] = value

    def reset(
        self,
        current_a: np.ndarray | float = 0.0,
        voltage_v: np.ndarray | float | None = None,
        macro_position_m: np.ndarray | float = 0.0,
        tip_position_m: np.ndarray | float | None = None,
    ) -> None:
        """Forget all history, restarting bumpless: :meth:`LimbController.reset`.

        The state the reference's ``reset`` builds, with the same expressions (numpy).
        """
        n, cfg = self.n, self.cfg
        if voltage_v is None:
            voltage_v = 0.0 if self.dual else cfg.single_stage_voltage_v
        i0 = _row(current_a, n).copy()
        v0 = _row(voltage_v, n).copy()
        qm = _row(macro_position_m, n)
        # Without a tip measurement the piezo extension is taken as zero.
        tip = qm if tip_position_m is None else _row(tip_position_m, n)
        st = np.zeros((self._rows, n))
        resolution = cfg.encoder_resolution_m
        if self._estimate == _INTERVAL:  # EncoderIntervalEstimate.reset
            qm = qm + 0.5 * float(resolution)
            st[_S_NUT + _NUT_POSITION] = qm
        elif self._estimate == _TIP_AIDED:  # TipAidedNutEstimate.reset
            model_x = self._static_m_per_v * v0
            margin = np.array(float(cfg.tip_aided_margin_m))
            s = tip - model_x
            st[_S_NUT + _NUT_MODEL_X] = model_x
            st[_S_NUT + _NUT_OFFSET_LOW] = qm - s - margin
            st[_S_NUT + _NUT_OFFSET_HIGH] = qm + float(resolution) - s + margin
            qm = qm + 0.5 * float(resolution)
            st[_S_NUT + _NUT_POSITION] = qm
        z0 = tip - qm  # the piezo extension now: where re-centring starts
        st[_S_CTL + _CTL_CENTRE_START] = z0
        st[_S_CTL + _CTL_CENTRE_SPAN] = np.array(cfg.centre_m) - z0
        y1 = qm if self.dual or cfg.single_stage_feedback != 'tip' else tip
        if self.uses_smc:
            # Output = u + compensation (+ feed-forward): start u so that the sum is the
            # applied output, at rest where the limb stands.
            obs = cfg.macro_observer
            d0 = _observer_reset(st, _S_MACRO_OBS, cfg.macro_model, y1, i0)
            _smc_reset(st, _S_MACRO, i0 - obs.alpha * d0 / cfg.macro_model.input_gain)
            um = cfg.micro_model
            if self.dual:
                d0 = _observer_reset(st, _S_MICRO_OBS, um, z0, v0)
                u0 = v0 - cfg.micro_observer.alpha * d0 / um.input_gain
                if cfg.micro_feedforward:
                    # The feed-forward restarts at the extension the piezo has now.
                    u0 = u0 - um.stiffness_n_per_m * z0 / um.input_gain
                    if self._tracker:  # AlphaBetaPredictor.reset(z0)
                        st[_S_TRACKER + _AB_VALUE] = z0
                        st[_S_TRACKER + _AB_RATE] = 0.0
                _smc_reset(st, _S_MICRO, u0)
            else:
                _observer_reset(st, _S_MICRO_OBS, um, 0.0, 0.0)
                _smc_reset(st, _S_MICRO, v0)
        else:
            _pid_reset(st, _S_MACRO_PID, i0)  # PID: the integral term carries the output
            _pid_reset(st, _S_MICRO_PID, v0)
        # ForceObserver.reset: unloaded, 0 V, virgin hysteresis
        _observer_reset(st, _S_FORCE + _FO_DOB_ROWS, self._force_model, 0.0, 0.0)
        d = cfg.transport_delay_samples
        st[self._line_i : self._line_i + d + 1] = i0
        st[self._line_v : self._line_v + d + 1] = v0
        self._st = st

    def step(
        self,
        reference_m: np.ndarray,
        reference_velocity_m_s: np.ndarray,
        macro_position_m: np.ndarray,
        tip_position_m: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One control tick: :meth:`LimbController.step`.

        Parameters
        ----------
        reference_m, reference_velocity_m_s : ndarray, shape (n,)
            Limb (tip) reference and its rate.
        macro_position_m, tip_position_m : ndarray, shape (n,)
            Encoder and tip-sensor measurements at this tick.

        Returns
        -------
        current_a, voltage_v : ndarray, shape (n,)
            Commands (new arrays each tick).
        """
        out = np.empty((2, self.n))
        try:
            limb_step(
                self._p,
                self._st,
                reference_m,
                reference_velocity_m_s,
                macro_position_m,
                tip_position_m,
                out,
            )
        except (TypeError, ValueError):
            # not float64 C-contiguous (n,) arrays (raised before any state changed):
            # converted and broadcast as the reference's arithmetic would
            args = (reference_m, reference_velocity_m_s, macro_position_m, tip_position_m)
            limb_step(self._p, self._st, *(np.array(_row(a, self.n)) for a in args), out)
        return out[0], out[1]

    def step_one(
        self,
        reference_m: float,
        reference_velocity_m_s: float,
        macro_position_m: float,
        tip_position_m: float,
    ) -> tuple[float, float]:
        """One control tick of a single limb (n == 1) with floats: :meth:`step` without arrays.

        Same arithmetic and state as :meth:`step` (one call of :func:`limb_step_one`); for a
        per-limb node at 1-2 kHz, where building four input arrays and two output arrays
        costs more than the law itself.

        Parameters
        ----------
        reference_m, reference_velocity_m_s : float
            Limb (tip) reference (m) and its rate (m/s).
        macro_position_m, tip_position_m : float
            Encoder and tip-sensor readings (m).

        Returns
        -------
        current_a, voltage_v : float
            Commands (A, V).

        Raises
        ------
        ValueError
            If the controller has ``n != 1``.
        """
        return limb_step_one(
            self._p,
            self._st,
            reference_m,
            reference_velocity_m_s,
            macro_position_m,
            tip_position_m,
        )

    def diagnostics(self) -> dict[str, Any]:
        """Plain-python snapshot: :meth:`LimbController.diagnostics` (same keys, values)."""
        cfg = self.cfg
        st = self._st
        stroke = cfg.piezo.transducer_n_per_v * cfg.voltage_max_v / cfg.piezo.stiffness_n_per_m
        fo_estimate = _S_FORCE + _FO_DOB_ROWS + _DOB_ESTIMATE
        out: dict[str, Any] = {
            'mode': self.mode,
            'ticks': self.ticks,
            'force_estimate_n': st[fo_estimate].tolist(),
            'macro_saturation_count': st[self._macro_saturations].astype(int).tolist(),
            'micro_saturation_count': st[self._micro_saturations].astype(int).tolist(),
            'piezo_usage': (st[_S_CTL + _CTL_LAST_Z] / stroke).tolist(),
        }
        if self.uses_smc:
            out['macro_disturbance_n'] = st[_S_MACRO_OBS + _DOB_ESTIMATE].tolist()
            out['micro_disturbance_n'] = st[_S_MICRO_OBS + _DOB_ESTIMATE].tolist()
        else:
            out['macro_disturbance_n'] = [0.0] * self.n
            out['micro_disturbance_n'] = [0.0] * self.n
        return out
