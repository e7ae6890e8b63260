"""The coupled dual-stage limb: ball-screw macro stage carrying a piezo stack, thesis (5.3)-(5.6).

Coordinates (per limb, metres, elongation from the home length):

- ``q1`` macro (nut) position, 0 at mid-stroke, range ``[-stroke/2, +stroke/2]``;
- ``z = q2 - q1`` piezo extension, 0 at 0 V unloaded, about 0..20 um over 0..100 V;
- ``q2 = q1 + z`` tip position (what the tip sensor measures and the platform sees).

So the piezo is not centred: at the home length with the piezo at mid-stroke the nut sits
at ``-centre`` (the dual-stage controller holds the piezo near ``control.micro.centre_m``).

.. math::

    m_m \\ddot q_1 = K_m i - F_f(\\dot q_1, \\zeta) - (F_p - k_p z - c_p \\dot z)  \\quad (5.3)

    m_p (\\ddot q_1 + \\ddot z) = F_p - k_p z - c_p \\dot z - F_{ext}          \\quad (5.4, 5.5)

with ``F_p = T_em (u_in - u_h)`` and the hysteresis of (3.6)-(3.14), LuGre friction ``F_f``
with bristle state ``zeta`` and an external tip force ``F_ext`` (payload through the
platform statics, and/or an environment contact (4.17)).

Integration: each loop period is split into ``plant.substeps`` sub-steps; the piezo uses its
exact ZOH transition and the macro the semi-implicit LuGre step
(:func:`~smc_stewart.core.lugre.lugre_substep`). The piezo force is exchanged once per
sub-step. Deterministic for a given seed (only the tip-sensor noise is random).

Physical limits: the current is clipped to ``+/- current_limit_a``, the voltage to the
amplifier range; at an end stop the nut stops dead (counted in ``end_stop_hits``).

The true plant may deviate from the nominal configuration through ``plant.perturbation.*``
(``mass_scale``, ``friction_scale``, ``piezo_gain_scale``, each default 1; one value for all
limbs or one per limb, e.g. a Monte Carlo batch of plants): controllers are built from the
nominal values only (thesis Sec. 1.4: design on nominal parameters).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from smc_stewart.core.ball_screw import BallScrewParams
from smc_stewart.core.lugre import LuGreParams, LuGreSubstep, lugre_force
from smc_stewart.core.params import require_array, require_float, require_int
from smc_stewart.core.piezo import PiezoParams, PiezoStack, environment_force
from smc_stewart.core.sensors import LimbSensors, SensorParams

__all__ = ['DualStageLimbPlant', 'make_limb_plant']


def _scale(
    params: Mapping[str, Any], key: str, shape: tuple[int], min_value: float
) -> float | np.ndarray:
    """A ``plant.perturbation.*`` scale: one number for all limbs (a float) or one per limb."""
    scale = require_array(params, key, 1.0, shape=shape, min_value=min_value)
    return float(scale[0]) if np.all(scale == scale[0]) else scale


class DualStageLimbPlant:
    """``n`` coupled dual-stage limbs with their sensors, stepped at a fixed period.

    Parameters
    ----------
    piezo : PiezoParams
    screw : BallScrewParams
    friction : LuGreParams
    sensors : SensorParams
    n_limbs : int
    period_s : float
        Loop period; :meth:`step` advances exactly this much.
    substeps : int
        Sub-steps per period.
    environment_stiffness_n_per_m, environment_damping_n_s_per_m : float or ndarray (n,)
        Contact (4.17) against the tip beyond ``environment_contact_m`` (0 disables).
    environment_contact_m : float or ndarray (n,)
        Tip position where the contact begins (m).
    mass_kg : float or ndarray (n,), optional
        True reflected mass of the macro stage (default ``screw.reflected_mass_kg``).
    seed : int
        Seed of the tip-sensor noise.
    """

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
        self.n = n_limbs
        self.period_s = period_s
        self.substeps = substeps
        self.piezo_params = piezo
        self.screw = screw
        self.friction = friction
        self._h = period_s / substeps
        self._mass = screw.reflected_mass_kg if mass_kg is None else mass_kg
        self._half_stroke = 0.5 * screw.stroke_m
        # Per-tick constants as 0-d arrays: numpy combines them with (n,) arrays faster than
        # Python floats (same values and roundings).
        self._km = np.array(screw.force_constant_n_per_a)
        self._current_limit_a = np.array(screw.current_limit_a)
        self._minus_current_limit_a = np.array(-screw.current_limit_a)
        self._voltage_min_v = np.array(piezo.voltage_min_v)
        self._voltage_max_v = np.array(piezo.voltage_max_v)
        self._tip_mass_kg = np.array(piezo.mass_kg)
        self._h_0d = np.array(self._h)
        self._inv_period = np.array(1.0 / period_s)
        self._no_force = np.zeros(n_limbs)
        self._lugre = LuGreSubstep(friction, self._mass, self._h)
        self._env_k = np.broadcast_to(np.asarray(environment_stiffness_n_per_m, float), (n_limbs,))
        self._env_b = np.broadcast_to(np.asarray(environment_damping_n_s_per_m, float), (n_limbs,))
        self._env_x0 = np.broadcast_to(np.asarray(environment_contact_m, float), (n_limbs,))
        self._env_on = bool(np.any(self._env_k > 0.0) or np.any(self._env_b > 0.0))
        self._piezo = PiezoStack(piezo, n_limbs, self._h)
        self._kc_row = np.array([piezo.stiffness_n_per_m, piezo.damping_n_s_per_m])
        self._sensors = LimbSensors(sensors, screw.encoder_resolution_m, n_limbs, seed)
        self.reset()

    @classmethod
    def from_params(
        cls,
        params: Mapping[str, Any],
        n_limbs: int = 6,
        period_s: float | None = None,
        seed: int = 0,
    ) -> DualStageLimbPlant:
        """Build from flattened parameters (``config/limb.yaml`` + ``system.yaml``).

        ``period_s`` defaults to ``1 / rate_hz``. The ``plant.perturbation.*`` scales are
        applied here (true plant), never in the controllers.
        """
        if period_s is None:
            period_s = 1.0 / require_float(params, 'rate_hz', min_value=0.0, min_inclusive=False)
        shape = (n_limbs,)
        mass_scale = _scale(params, 'plant.perturbation.mass_scale', shape, 0.01)
        fric_scale = _scale(params, 'plant.perturbation.friction_scale', shape, 0.0)
        gain_scale = _scale(params, 'plant.perturbation.piezo_gain_scale', shape, 0.01)
        screw = BallScrewParams.from_params(params)
        return cls(
            piezo=PiezoParams.from_params(params).scaled(gain_scale),
            screw=screw,
            friction=LuGreParams.from_params(params).scaled(fric_scale),
            sensors=SensorParams.from_params(params),
            n_limbs=n_limbs,
            period_s=period_s,
            substeps=require_int(params, 'plant.substeps', min_value=1, max_value=1000),
            environment_stiffness_n_per_m=require_array(
                params, 'plant.environment.stiffness_n_per_m', 0.0, shape=shape, min_value=0.0
            ),
            environment_damping_n_s_per_m=require_array(
                params, 'plant.environment.damping_n_s_per_m', 0.0, shape=shape, min_value=0.0
            ),
            environment_contact_m=require_array(
                params, 'plant.environment.contact_m', 0.0, shape=shape
            ),
            mass_kg=screw.reflected_mass_kg * mass_scale,
            seed=seed,
        )

    def reset(self) -> None:
        """Everything at rest at zero: nut mid-stroke, piezo at 0 V, bristles relaxed."""
        n = self.n
        self._q1 = np.zeros(n)
        self._v1 = np.zeros(n)
        self._a1 = np.zeros(n)
        self._bristle = np.zeros(n)
        self._rate = np.zeros(n)
        self._friction_state = (self._v1, self._bristle, self._rate)
        self._current_a = np.zeros(n)
        self._external_n = np.zeros(n)
        self._piezo.reset()
        self.end_stop_hits = np.zeros(n, dtype=int)
        self.current_clip_count = np.zeros(n, dtype=int)
        self.voltage_clip_count = np.zeros(n, dtype=int)
        self.time_s = 0.0

    def step(
        self,
        current_a: np.ndarray,
        voltage_v: np.ndarray,
        external_force_n: np.ndarray | None = None,
    ) -> None:
        """Advance one period with the motor current and piezo voltage held (ZOH).

        Parameters
        ----------
        current_a : ndarray, shape (n,)
            Motor current command (A); clipped to the current limit.
        voltage_v : ndarray, shape (n,)
            Piezo voltage command (V); clipped to the amplifier range.
        external_force_n : ndarray, shape (n,), optional
            External axial force on each tip (N), positive compressing the limb (opposes
            extension, ``F_ext`` of (3.11)), e.g. from
            :func:`~smc_stewart.core.platform_load.limb_forces_from_wrench`.
        """
        limit = self._current_limit_a
        i_cmd = np.asarray(current_a, dtype=float)
        self.current_clip_count += np.abs(i_cmd) > limit
        i = np.minimum(np.maximum(i_cmd, self._minus_current_limit_a), limit)
        v_cmd = np.asarray(voltage_v, dtype=float)
        pz = self._piezo
        self.voltage_clip_count += (v_cmd < self._voltage_min_v) | (v_cmd > self._voltage_max_v)
        pz.set_voltage(v_cmd)
        f_ext = self._no_force if external_force_n is None else np.asarray(external_force_n, float)
        self._current_a = i
        drive = self._km * i
        h = self._h_0d
        kc = self._kc_row
        q1, v1, zeta, rate, a1 = self._q1, self._v1, self._bristle, self._rate, self._a1
        lugre = self._lugre
        # The tip mass rides on the nut: its inertial force m_p * q1dd (5.4) is held over the
        # period at the nut's mean acceleration of the previous period (it is ~1e-4 N).
        f_tip = f_ext + self._tip_mass_kg * a1
        v_start = v1
        for _ in range(self.substeps):
            # piezo internal force F_p - k_p z - c_p zdot acts on the tip, its reaction on the nut
            # (np.dot(kc, state) = kc @ state, a cheaper call)
            f_p = pz.force_n()
            v1, zeta, rate = lugre(v1, zeta, rate, drive - (f_p - np.dot(kc, pz.state)))
            q1 = q1 + h * v1
            if self._env_on:
                tip = q1 + pz.state[0]
                env = environment_force(
                    tip - self._env_x0, v1 + pz.state[1], self._env_k, self._env_b
                )
                pz.substep(f_tip + np.where(tip > self._env_x0, np.maximum(env, 0.0), 0.0), f_p)
            else:
                pz.substep(f_tip, f_p)
        self._a1 = (v1 - v_start) * self._inv_period
        self._v1, self._bristle, self._rate = v1, zeta, rate
        # friction of the last sub-step, evaluated when asked (friction_force_n)
        self._friction_state = (v1, zeta, rate)
        self._external_n = f_ext
        # one reduction per tick (fmax skips NaN like the comparison below does)
        if np.fmax.reduce(np.abs(q1)) > self._half_stroke:
            hit = np.abs(q1) > self._half_stroke
            q1 = np.clip(q1, -self._half_stroke, self._half_stroke)
            self._v1 = np.where(hit, 0.0, v1)
            self.end_stop_hits += hit
        self._q1 = q1
        self.time_s += self.period_s

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """``(macro_position_m, tip_position_m)`` through the encoder and the tip sensor."""
        return self._sensors.encoder(self._q1), self._sensors.tip(self.tip_position_m)

    @property
    def macro_position_m(self) -> np.ndarray:
        """True nut position ``q1`` (m), shape (n,)."""
        return self._q1.copy()

    @property
    def macro_velocity_m_s(self) -> np.ndarray:
        return self._v1.copy()

    @property
    def piezo_extension_m(self) -> np.ndarray:
        """True piezo extension ``z`` (m), shape (n,)."""
        return self._piezo.extension_m.copy()

    @property
    def tip_position_m(self) -> np.ndarray:
        """True tip position ``q2 = q1 + z`` (m), shape (n,)."""
        return self._q1 + self._piezo.extension_m

    @property
    def friction_force_n(self) -> np.ndarray:
        """LuGre friction force of the last sub-step (N)."""
        return lugre_force(self.friction, *self._friction_state)

    @property
    def applied_current_a(self) -> np.ndarray:
        return self._current_a.copy()

    @property
    def applied_voltage_v(self) -> np.ndarray:
        return self._piezo.voltage_v.copy()

    @property
    def hysteresis_voltage_v(self) -> np.ndarray:
        return self._piezo.u_h_v.copy()


def make_limb_plant(
    params: Mapping[str, Any],
    n_limbs: int = 6,
    period_s: float | None = None,
    seed: int = 0,
):
    """The plant of ``core.implementation``: :class:`DualStageLimbPlant` or its compiled twin.

    ``compiled`` gives :class:`~smc_stewart.core.compiled.limb_plant.CompiledLimbPlant` (same
    API and results to round-off, one kernel call a tick), ``reference`` (the default when the
    key is absent) this module's class; the arguments are those of
    :meth:`DualStageLimbPlant.from_params`.
    """
    from smc_stewart.core.compiled import implementation

    if implementation(params) == 'compiled':
        from smc_stewart.core.compiled.limb_plant import CompiledLimbPlant

        return CompiledLimbPlant.from_params(params, n_limbs, period_s, seed)
    return DualStageLimbPlant.from_params(params, n_limbs, period_s, seed)
