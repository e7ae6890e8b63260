"""Compiled :class:`~smc_stewart.core.dual_stage_limb.DualStageLimbPlant`: one kernel call a tick.

:class:`CompiledLimbPlant` has the reference plant's API and computes the same thing, thesis
(5.3)-(5.6) with the piezo of (3.6)-(3.14) and LuGre friction: the commanded current and
voltage are clipped and counted, the voltage step moves the hysteresis voltage, then every
sub-step does the semi-implicit LuGre step of the nut, the environment contact (4.17), the
exact ZOH step of the stack and its hysteresis increment, and at the end the end stops. All of
it is one call of :func:`_step` on float64 state rows (the reference keeps one (n,) array per
quantity); :meth:`CompiledLimbPlant.measure` is one call of :func:`_measure`.

Same operations in the same order as the reference (``core/dual_stage_limb.py``,
``core/piezo.py``, ``core/hysteresis.py``, ``core/lugre.py``, ``core/sensors.py``), so the
results agree to round-off. Where the reference's numpy/BLAS calls may round differently the
kernel uses the plain formula:

- ``np.dot(Ad, state)`` (2x2 by 2xn) goes through BLAS ``dgemm``, which on an FMA machine
  computes ``fma(a01, xd, a00 x)``; the kernel computes ``a00 x + a01 xd`` (one rounding
  more, ~1e-16 relative).
- ``np.dot(kc, state)`` ((2,) by (2, n)) is exactly ``kc0 x + kc1 xd`` (checked).
- ``exp`` is the C library's in both (numpy's own SIMD exp is AVX-512 only); elsewhere it may
  differ by an ulp.

The hysteresis increment keeps the reference's early exit decided on the largest first-order
increment over the limbs (:data:`~smc_stewart.core.hysteresis.EXPLICIT_LIMIT`), so the limbs
stay coupled through that one decision as in the reference.

The tip-sensor noise is drawn in numpy exactly as :class:`~smc_stewart.core.sensors.LimbSensors`
does (same generator, same calls, blocks of :data:`~smc_stewart.core.sensors.NOISE_BLOCK`);
only the arithmetic of the measurement is compiled.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from smc_stewart.core.ball_screw import BallScrewParams
from smc_stewart.core.compiled import kernel
from smc_stewart.core.dual_stage_limb import DualStageLimbPlant
from smc_stewart.core.hysteresis import EXPLICIT_LIMIT, NEWTON_ITERATIONS
from smc_stewart.core.lugre import LuGreParams, lugre_force
from smc_stewart.core.piezo import PiezoParams, zoh_second_order
from smc_stewart.core.sensors import NOISE_BLOCK, SensorParams

__all__ = ['CompiledLimbPlant', 'warm_up']

# Rows of the state array (S_ROWS, n).
_Q1 = 0  # nut position q1 (m)
_V1 = 1  # nut velocity (m/s), after the end stops
_A1 = 2  # nut mean acceleration of the last period (m/s^2)
_ZETA = 3  # LuGre bristle deflection (m)
_RATE = 4  # LuGre relaxation rate (1/s)
_X = 5  # piezo extension z (m)
_XD = 6  # its rate (m/s)
_UH = 7  # hysteresis voltage u_h (V)
_QC = 8  # stack charge q (C)
_VOLT = 9  # applied (clipped) voltage (V)
_UP = 10  # u_in - u_h (V)
_CUR = 11  # applied (clipped) current (A)
_EXT = 12  # external force of the last step (N)
_FV = 13  # nut velocity of the friction state (before the end stops)
_R = 14  # scratch: driving charge of the hysteresis increment (C)
_DU = 15  # scratch: its result du_h (V)
_SIGN = 16  # scratch: sign of the driving charge
_S_ROWS = 17

# Rows of the per-limb constants (C_ROWS, n).
_MASS = 0  # true reflected nut mass (kg)
_TEM = 1  # T_em (N/V)
_DENOM = 2  # m + h (sigma1 + sigma2) of the LuGre step
_FC = 3  # F_c (N)
_FSFC = 4  # F_s - F_c (N)
_ENV_K = 5  # environment stiffness (N/m)
_ENV_B = 6  # environment damping (N s/m)
_ENV_X0 = 7  # contact position (m)
_C_ROWS = 8

# Entries of the scalar constants (K_LEN,).
_KM = 0  # force constant (N/A)
_ILIM = 1  # current limit (A)
_MINUS_ILIM = 2
_VMIN = 3  # amplifier range (V)
_VMAX = 4
_TIP_MASS = 5  # m_p (kg)
_H = 6  # sub-step (s)
_INV_PERIOD = 7  # 1 / period (1/s)
_CE = 8  # C_e (F)
_ALPHA = 9  # alpha_h (1/V)
_MINUS_ALPHA = 10
_AF = 11  # a_h (F)
_BRANCH_CAP = 12  # C_e + b_h (F)
_SLOPE = 13  # C_e + a_h (F)
_WSS = 14  # (a_h - b_h) / alpha_h
_S0 = 15  # sigma0 (N/m)
_S1 = 16  # sigma1 (N s/m)
_INV_VS = 17  # 1 / v_s (s/m)
_KC0 = 18  # k_p (N/m)
_KC1 = 19  # c_p (N s/m)
_AD00 = 20  # ZOH transition of the stack over one sub-step
_AD01 = 21
_AD10 = 22
_AD11 = 23
_BD0 = 24
_BD1 = 25
_HALF_STROKE = 26  # (m)
_ENV_ON = 27  # 1.0 when a contact is configured
_SUBSTEPS = 28
_EXPLICIT = 29  # EXPLICIT_LIMIT
_NEWTON = 30  # NEWTON_ITERATIONS
_K_LEN = 31

# Rows of the counters (3, n).
_END_STOP = 0
_CURRENT_CLIPS = 1
_VOLTAGE_CLIPS = 2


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


@kernel
def _hysteresis_increment(st, k):
    """``du_h`` (row _DU) for the driving charges of row _R at ``u_h``, ``q``: (3.12)-(3.14).

    :class:`~smc_stewart.core.hysteresis.HysteresisIncrement`: the first-order guess, kept when
    the largest ``|alpha du_h|`` over the limbs is below EXPLICIT_LIMIT, else Newton's method
    on the exact branch integral.
    """
    n = st.shape[1]
    alpha = k[_ALPHA]
    if alpha == 0.0:
        for j in range(n):
            st[_DU, j] = st[_R, j] / k[_BRANCH_CAP]
        return
    largest = 0.0
    nan = False
    for j in range(n):
        sign = _sign(st[_R, j])
        w0 = k[_AF] * st[_UH, j] - st[_QC, j]
        delta = st[_R, j] / (k[_BRANCH_CAP] + (alpha * sign) * w0)
        st[_SIGN, j] = sign
        st[_DU, j] = delta
        size = abs(delta)
        if size != size:
            nan = True
        elif size > largest:
            largest = size
    # np.maximum.reduce propagates NaN: a NaN increment sends every limb through Newton.
    if not nan and largest * alpha < k[_EXPLICIT]:
        return
    slope = k[_SLOPE]
    minus_alpha = k[_MINUS_ALPHA]
    iterations = int(k[_NEWTON])
    for j in range(n):
        sign = st[_SIGN, j]
        alpha_s = alpha * sign
        w0 = k[_AF] * st[_UH, j] - st[_QC, j]
        offset = w0 - sign * k[_WSS]
        r = st[_R, j]
        delta = st[_DU, j]
        for _ in range(iterations):
            decay = math.exp(abs(delta) * minus_alpha)
            delta = delta - (slope * delta + offset - decay * offset - r) / (
                slope + alpha_s * decay * offset
            )
        st[_DU, j] = delta


@kernel
def _step(st, counts, c, k, current_a, voltage_v, external_n):
    """One loop period of :meth:`DualStageLimbPlant.step` on the state rows, in place."""
    n = st.shape[1]
    limit = k[_ILIM]
    minus_limit = k[_MINUS_ILIM]
    vmin = k[_VMIN]
    vmax = k[_VMAX]
    ce = k[_CE]
    # Clip and count the commands; the voltage step moves u_h (PiezoStack.set_voltage).
    for j in range(n):
        i_cmd = current_a[j]
        if abs(i_cmd) > limit:
            counts[_CURRENT_CLIPS, j] += 1
        st[_CUR, j] = _minimum(_maximum(i_cmd, minus_limit), limit)
        v_cmd = voltage_v[j]
        if v_cmd < vmin or v_cmd > vmax:
            counts[_VOLTAGE_CLIPS, j] += 1
        v = _minimum(_maximum(v_cmd, vmin), vmax)
        st[_R, j] = ce * (v - st[_VOLT, j])
        st[_VOLT, j] = v
    _hysteresis_increment(st, k)
    for j in range(n):
        st[_UH, j] = st[_UH, j] + st[_DU, j]
        st[_UP, j] = st[_VOLT, j] - st[_UH, j]
        st[_QC, j] = ce * st[_UP, j] + c[_TEM, j] * st[_X, j]
    km = k[_KM]
    tip_mass = k[_TIP_MASS]
    h = k[_H]
    s0 = k[_S0]
    s1 = k[_S1]
    inv_vs = k[_INV_VS]
    kc0 = k[_KC0]
    kc1 = k[_KC1]
    ad00 = k[_AD00]
    ad01 = k[_AD01]
    ad10 = k[_AD10]
    ad11 = k[_AD11]
    bd0 = k[_BD0]
    bd1 = k[_BD1]
    env_on = k[_ENV_ON] != 0.0
    for j in range(n):
        st[_EXT, j] = external_n[j]
        # the period's start velocity is kept in _FV until the sub-steps are done
        st[_FV, j] = st[_V1, j]
    for _ in range(int(k[_SUBSTEPS])):
        for j in range(n):
            tem = c[_TEM, j]
            x = st[_X, j]
            xd = st[_XD, j]
            f_p = tem * st[_UP, j]
            # LuGreSubstep with the nut force K_m i - (F_p - k_p z - c_p zdot)
            applied = km * st[_CUR, j] - (f_p - (kc0 * x + kc1 * xd))
            v_old = st[_V1, j]
            zeta = st[_ZETA, j]
            v1 = (c[_MASS, j] * v_old + h * (applied - (s0 - s1 * st[_RATE, j]) * zeta)) / c[
                _DENOM, j
            ]
            ratio = v1 * inv_vs
            stribeck_n = c[_FC, j] + c[_FSFC, j] * math.exp(-(ratio * ratio))
            rate = (s0 / stribeck_n) * abs(v1)
            st[_ZETA, j] = (zeta + h * v1) / (1.0 + h * rate)
            st[_RATE, j] = rate
            st[_V1, j] = v1
            q1 = st[_Q1, j] + h * v1
            st[_Q1, j] = q1
            f_ext = st[_EXT, j] + tip_mass * st[_A1, j]
            if env_on:
                tip = q1 + x
                x0 = c[_ENV_X0, j]
                env = c[_ENV_K, j] * (tip - x0) + c[_ENV_B, j] * (v1 + xd)
                f_ext = f_ext + (_maximum(env, 0.0) if tip > x0 else 0.0)
            # PiezoStack.substep: exact ZOH with F_p and F_ext held, then the hysteresis
            force = f_p - f_ext
            x_new = (ad00 * x + ad01 * xd) + bd0 * force
            st[_XD, j] = (ad10 * x + ad11 * xd) + bd1 * force
            st[_X, j] = x_new
            st[_R, j] = tem * (x_new - x)
        _hysteresis_increment(st, k)
        for j in range(n):
            st[_UH, j] = st[_UH, j] + st[_DU, j]
            st[_UP, j] = st[_VOLT, j] - st[_UH, j]
            st[_QC, j] = ce * st[_UP, j] + c[_TEM, j] * st[_X, j]
    inv_period = k[_INV_PERIOD]
    half = k[_HALF_STROKE]
    for j in range(n):
        v1 = st[_V1, j]
        st[_A1, j] = (v1 - st[_FV, j]) * inv_period
        st[_FV, j] = v1  # friction state of the last sub-step, before the end stops
        q1 = st[_Q1, j]
        if abs(q1) > half:
            st[_Q1, j] = half if q1 > half else -half
            st[_V1, j] = 0.0
            counts[_END_STOP, j] += 1


@kernel
def _measure(st, encoder_res, tip_res, noise, row):
    """Encoder (floor) and noisy tip sensor (rint) readings; ``row < 0``: no noise."""
    n = st.shape[1]
    macro = np.empty(n)
    tip = np.empty(n)
    for j in range(n):
        q1 = st[_Q1, j]
        macro[j] = np.floor(q1 / encoder_res) * encoder_res
        noisy = q1 + st[_X, j]
        if row >= 0:
            noisy = noisy + noise[row, j]
        tip[j] = np.rint(noisy / tip_res) * tip_res
    return macro, tip


def _rows(value, n: int) -> np.ndarray:
    """A float or per-limb value as an (n,) float array."""
    return np.broadcast_to(np.asarray(value, dtype=float), (n,))


def _vector(value, n: int) -> np.ndarray:
    """A command as a C-contiguous float64 (n,) array (the kernel's argument type)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,) or not arr.flags.c_contiguous:
        arr = np.ascontiguousarray(np.broadcast_to(arr, (n,)))
    return arr


class CompiledLimbPlant:
    """:class:`~smc_stewart.core.dual_stage_limb.DualStageLimbPlant`, one kernel call a tick.

    Same parameters, API and results (to round-off) as the reference; see the module
    docstring for what differs in the rounding. The counters ``end_stop_hits``,
    ``current_clip_count`` and ``voltage_clip_count`` are (n,) int arrays updated in place
    each step and replaced by :meth:`reset`, as in the reference.

    Parameters
    ----------
    piezo, screw, friction, sensors, n_limbs, period_s, substeps,
    environment_stiffness_n_per_m, environment_damping_n_s_per_m, environment_contact_m,
    mass_kg, seed
        As :class:`~smc_stewart.core.dual_stage_limb.DualStageLimbPlant`.
    """

    @classmethod
    def from_params(
        cls,
        params: Mapping[str, Any],
        n_limbs: int = 6,
        period_s: float | None = None,
        seed: int = 0,
    ) -> CompiledLimbPlant:
        """:meth:`DualStageLimbPlant.from_params` (the same keys and perturbation scales)."""
        return DualStageLimbPlant.from_params.__func__(cls, params, n_limbs, period_s, seed)

    def __init__(
        self,
        piezo: PiezoParams,
        screw: BallScrewParams,
        friction: LuGreParams,
        sensors: SensorParams,
        n_limbs: int = 6,
        period_s: float = 1e-3,
        substeps: int = 3,
        environment_stiffness_n_per_m: np.ndarray | float = 0.0,
        environment_damping_n_s_per_m: np.ndarray | float = 0.0,
        environment_contact_m: np.ndarray | float = 0.0,
        mass_kg: np.ndarray | float | None = None,
        seed: int = 0,
    ):
        n = n_limbs
        self.n = n
        self.period_s = period_s
        self.substeps = substeps
        self.piezo_params = piezo
        self.screw = screw
        self.friction = friction
        self.sensor_params = sensors
        h = period_s / substeps
        mass = screw.reflected_mass_kg if mass_kg is None else mass_kg
        hp = piezo.hysteresis
        ad, bd = zoh_second_order(
            piezo.mass_kg, piezo.damping_n_s_per_m, piezo.stiffness_n_per_m, h
        )
        env_k = _rows(environment_stiffness_n_per_m, n)
        env_b = _rows(environment_damping_n_s_per_m, n)
        env_on = bool(np.any(env_k > 0.0) or np.any(env_b > 0.0))
        c = np.empty((_C_ROWS, n))
        # The values of the reference's constants (LuGreSubstep, PiezoStack, the plant).
        c[_MASS] = _rows(mass, n)
        c[_TEM] = _rows(piezo.transducer_n_per_v, n)
        c[_DENOM] = _rows(mass + h * (friction.sigma1_n_s_per_m + friction.sigma2_n_s_per_m), n)
        c[_FC] = _rows(friction.coulomb_n, n)
        c[_FSFC] = _rows(friction.static_n - friction.coulomb_n, n)
        c[_ENV_K] = env_k
        c[_ENV_B] = env_b
        c[_ENV_X0] = _rows(environment_contact_m, n)
        k = np.zeros(_K_LEN)
        k[_KM] = screw.force_constant_n_per_a
        k[_ILIM] = screw.current_limit_a
        k[_MINUS_ILIM] = -screw.current_limit_a
        k[_VMIN] = piezo.voltage_min_v
        k[_VMAX] = piezo.voltage_max_v
        k[_TIP_MASS] = piezo.mass_kg
        k[_H] = h
        k[_INV_PERIOD] = 1.0 / period_s
        k[_CE] = piezo.capacitance_f
        k[_ALPHA] = hp.alpha_per_v
        k[_MINUS_ALPHA] = -hp.alpha_per_v
        k[_AF] = hp.a_f
        k[_BRANCH_CAP] = piezo.capacitance_f + hp.b_f
        k[_SLOPE] = piezo.capacitance_f + hp.a_f
        k[_WSS] = (hp.a_f - hp.b_f) / hp.alpha_per_v if hp.alpha_per_v else 0.0
        k[_S0] = friction.sigma0_n_per_m
        k[_S1] = friction.sigma1_n_s_per_m
        k[_INV_VS] = 1.0 / friction.stribeck_velocity_m_s
        k[_KC0] = piezo.stiffness_n_per_m
        k[_KC1] = piezo.damping_n_s_per_m
        k[_AD00], k[_AD01], k[_AD10], k[_AD11] = ad[0, 0], ad[0, 1], ad[1, 0], ad[1, 1]
        k[_BD0], k[_BD1] = bd[0], bd[1]
        k[_HALF_STROKE] = 0.5 * screw.stroke_m
        k[_ENV_ON] = 1.0 if env_on else 0.0
        k[_SUBSTEPS] = substeps
        k[_EXPLICIT] = EXPLICIT_LIMIT
        k[_NEWTON] = NEWTON_ITERATIONS
        self._c = c
        self._k = k
        self._no_force = np.zeros(n)
        # Sensors (LimbSensors): the same generator, draws and blocks.
        self._encoder_res = float(screw.encoder_resolution_m)
        self._tip_res = float(sensors.tip_resolution_m)
        self._noise_std = sensors.tip_noise_std_m
        self._rng = np.random.default_rng(seed)
        self._noise = np.zeros((0, n))
        self._next_noise = 0
        self.reset()

    def reset(self) -> None:
        """Everything at rest at zero: nut mid-stroke, piezo at 0 V, bristles relaxed."""
        n = self.n
        self._st = np.zeros((_S_ROWS, n))
        counts = np.zeros((3, n), dtype=np.int64)
        self._counts = counts
        self.end_stop_hits = counts[_END_STOP]
        self.current_clip_count = counts[_CURRENT_CLIPS]
        self.voltage_clip_count = counts[_VOLTAGE_CLIPS]
        self.time_s = 0.0

    def step(
        self,
        current_a: np.ndarray,
        voltage_v: np.ndarray,
        external_force_n: np.ndarray | None = None,
    ) -> None:
        """Advance one period with the motor current and piezo voltage held (ZOH).

        See :meth:`~smc_stewart.core.dual_stage_limb.DualStageLimbPlant.step`.
        """
        n = self.n
        f_ext = self._no_force if external_force_n is None else _vector(external_force_n, n)
        _step(
            self._st,
            self._counts,
            self._c,
            self._k,
            _vector(current_a, n),
            _vector(voltage_v, n),
            f_ext,
        )
        self.time_s += self.period_s

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """``(macro_position_m, tip_position_m)`` through the encoder and the tip sensor."""
        row = -1
        if self._noise_std > 0.0:
            if self._next_noise == self._noise.shape[0]:
                self._noise = self._rng.normal(0.0, self._noise_std, (NOISE_BLOCK, self.n))
                self._next_noise = 0
            row = self._next_noise
            self._next_noise += 1
        return _measure(self._st, self._encoder_res, self._tip_res, self._noise, row)

    @property
    def macro_position_m(self) -> np.ndarray:
        """True nut position ``q1`` (m), shape (n,)."""
        return self._st[_Q1].copy()

    @property
    def macro_velocity_m_s(self) -> np.ndarray:
        return self._st[_V1].copy()

    @property
    def piezo_extension_m(self) -> np.ndarray:
        """True piezo extension ``z`` (m), shape (n,)."""
        return self._st[_X].copy()

    @property
    def tip_position_m(self) -> np.ndarray:
        """True tip position ``q2 = q1 + z`` (m), shape (n,)."""
        return self._st[_Q1] + self._st[_X]

    @property
    def friction_force_n(self) -> np.ndarray:
        """LuGre friction force of the last sub-step (N)."""
        st = self._st
        return lugre_force(self.friction, st[_FV].copy(), st[_ZETA].copy(), st[_RATE].copy())

    @property
    def applied_current_a(self) -> np.ndarray:
        return self._st[_CUR].copy()

    @property
    def applied_voltage_v(self) -> np.ndarray:
        return self._st[_VOLT].copy()

    @property
    def hysteresis_voltage_v(self) -> np.ndarray:
        return self._st[_UH].copy()

    @property
    def external_force_n(self) -> np.ndarray:
        """External tip force of the last step (N)."""
        return self._st[_EXT].copy()


def warm_up() -> None:
    """Compile (or load from the cache) the kernels with their run-time argument types."""
    plant = CompiledLimbPlant(PiezoParams(), BallScrewParams(), LuGreParams(), SensorParams(), 2)
    plant.step(np.array([0.1, -1.0]), np.array([50.0, 120.0]), np.array([1.0, 0.0]))
    plant.step(np.zeros(2), np.zeros(2))
    plant.measure()
