"""Gain synthesis: every limb loop's gains for a loop rate and transport delay (design only).

:func:`synthesize_gains` places the gains of every loop :mod:`smc_stewart.core.design`
analyses (macro and micro SMC (2.15), the macro and micro disturbance observers (4.2)-(4.9),
the force observer (4.14)-(4.16), both PID baselines) for a loop rate ``f = 1 / T_s`` and
``control.transport_delay_samples = d``. It uses only the nominal models of
:class:`~smc_stewart.core.limb_config.LimbControlConfig` (and the bristle stiffness of the
LuGre friction), so another plant in the parameters gives other gains. Closed form, no
search; :func:`~smc_stewart.core.design.analyse` checks the result, perturbed cases
included (``smc-stewart design --rate HZ --synthesize``).

The rule in one sentence: the **control loops** keep their discrete-time loop shape at every
rate (crossover, zeros and per-sample gain fixed in units of the sample: their bandwidth is
limited by the delay, which is counted in samples), the **observers** do the same up to the
1 kHz design's bandwidth and keep that bandwidth in Hz above it (their loops have no
transport delay; what limits them is the sensor noise they turn into compensation), and the
macro observer's compensation gain ``alpha`` (4.9) is lowered where the ball-screw loop is
softer than the friction's bristles. Each constant below is the 1 kHz, one-sample-delay
design of ``config/limb.yaml``, expressed per sample; at ``f = 1000 Hz, d = 1`` the rule
gives exactly those gains (``test/test_gain_synthesis.py``).

Ball-screw loop (``control.macro``), nominal ``m_N q'' + c_N q' = K_N i`` (5.3)
-----------------------------------------------------------------------------------
Above ``c_N / m_N`` (21.6 rad/s, 3.4 Hz here) the plant is a double integrator, and with
the SMC law written as ``C(z) = (K / T_s^2) ((1 + D T_s) z - 1)((1 + C T_s) z - 1) / (z (z - 1))``
(:mod:`smc_stewart.core.design`) the ZOH loop is

.. math::

    L(z) = \\frac{\\tilde K}{2}
    \\frac{((1 + D T_s) z - 1)((1 + C T_s) z - 1)(z + 1)}{z^{1 + d} (z - 1)^3},
    \\qquad \\tilde K = K \\frac{K_N}{m_N}

with ``K~`` the dimensionless tuning gain of (2.14) (``K = K~ (G B)^{-1}``,
``(G B)^{-1} = m_N / K_N``). ``T_s`` appears only through ``C T_s`` and ``D T_s``: keeping
``K~``, ``C T_s`` and ``D T_s`` keeps the same discrete loop, poles and margins at every rate.
``|L| ~ K~ / theta`` above the zeros, so ``K~`` is the crossover in rad per sample.

- :data:`MACRO_CROSSOVER_PER_SAMPLE` ``= 0.15``: ``omega_c T_s = K~`` (2.4 % of the rate;
  the zeros lift the measured crossover to 27 Hz at 1 kHz). The 1 kHz design's value: with
  one sample of delay it leaves 45.8 deg / 13.8 dB nominal and 26.6 deg / 5.8 dB with a
  30 % heavier limb; more per sample would trade those margins (holding the 1 kHz crossover
  in Hz at 600 Hz, i.e. ``K~ = 0.25``, leaves 0.4 dB at mass x0.7). The delay sets it, so
  it is not capped in Hz above 1 kHz either: at 2 kHz the doubled crossover gives 1.3 /
  26 nm on the 1 mm limb sigmoid (``bench tracking``, dual / single stage) where keeping
  the 1 kHz crossover gives 3.8 / 243 nm, the platform rows within 1-2 %.
- :data:`MACRO_ZERO_FRACTION` ``= 1/3``: ``C = D = omega_c / 3`` (50 1/s at 1 kHz), the
  sliding line's slope and the reaching rate of (2.7); the tracking error obeys
  ``e'' + (C + D) e' + C D e = 0`` (as (4.4), and the text after (4.12)).

Macro observer (``control.macro_observer``), (4.2)-(4.9) on ``m_N``, ``c_N``, ``K_N``
-------------------------------------------------------------------------------------
The observer's SMC drives the force model ``1 / (m_N s^2 + c_N s)``: the same double
integrator, with ``K_obs / m_N`` in place of ``K~`` and no transport delay.

- :data:`MACRO_OBSERVER_CROSSOVER_PER_SAMPLE` ``= 0.288``: ``K_obs = 0.288 m_N`` (400 N s^2/m,
  crossover 54 Hz at 1 kHz, 1.9 times the loop's). ``config/limb.yaml`` chose 400 against
  800 for holding under the tip sensor's noise.
- :data:`MACRO_OBSERVER_ZERO_PER_SAMPLE` ``= 0.1``: ``C_obs T_s = D_obs T_s`` (100 1/s).
- :data:`OBSERVER_BANDWIDTH_CAP_HZ` ``= 1000``: above this rate every observer keeps the
  bandwidth it has at 1 kHz, in Hz (macro: ``K_obs = 288 rad/s * T_s * m_N``,
  ``C_obs = D_obs = 100 1/s``; micro: the per-sample gain times ``1000 Hz / f``). An observer
  passes the sensor noise within its bandwidth into the compensation, and that noise (1 nm
  tip sensor, 0.3 nm rms; the tip-aided nut estimate) is fixed in Hz, so a faster loop
  should average it, not follow more of it: at 2 kHz per-sample observers cost 1.3x on the
  piezo steps and the platform rows, capped ones match or beat the hand-made 2 kHz preset.

Compensation gain ``alpha`` of the macro observer (4.9)-(4.11)
--------------------------------------------------------------
In pre-sliding the nut is held by the LuGre bristles, a spring ``sigma_0`` with the
resonance ``omega_r = sqrt(sigma_0 / m_N)`` (147 rad/s, 23.4 Hz here) far stiffer than the
observer's free-mass model. Broken at the command, the loop's return difference below
``omega_r`` is ``1 + L ~ (1 - alpha) + C(j omega) K_N / sigma_0``: with ``alpha = 1`` the
margin rests on the loop's own stiffness against the bristles,
``K_p K_N / sigma_0 = (2/3) (omega_c / omega_r)^2`` with ``K_p = K (C + D) / T_s``. At 1 kHz
``omega_c / omega_r = 1.02`` (6.0 dB in ``macro_presliding``); at lower rates the loop is
softer, ``|L| ~ 1`` at 180 deg over a decade (0.2 dB at 250 Hz, unstable at 100 Hz).
Lowering ``alpha`` puts ``1 - alpha`` under the return difference:

- ``alpha = min(1, max(ALPHA_MIN, (omega_c / omega_r)^2))``: the observer compensates the
  fraction ``m_N omega_c^2 / sigma_0`` (the loop's stiffness over the bristles'), in full
  where the loop is as stiff as the bristles (1 kHz and above);
- :data:`ALPHA_MIN` ``= 0.5``: ``1 + L >= 1/2`` in the plateau, i.e. the 6 dB of the 1 kHz
  design's pre-sliding case. The rest of the disturbance, ``(1 - alpha) F_d``, is left to
  the SMC's integral action (4.10)-(4.11).

This is the price of the margin: below ~1 kHz the slow loop rejects friction through the
observer mostly, and in the nominal simulation ``alpha = 1`` tracks better (500 Hz: the
dual-stage limb rows 1.2x, the single-stage platform rows 6-15x better than ``alpha =
0.5``) while leaving 1.1 dB and a -12 deg crossing in pre-sliding, where the bristles'
stiffness is uncertain by far more than 12 %.

Piezo loop (``control.micro``), nominal ``m_p z'' + c_p z' + k_p z = T_N v`` (5.5)
-----------------------------------------------------------------------------------
The stack's poles (1.9 kHz and 116 kHz) lie above the loop's crossover: at the loop rate it
is quasi-static, ``z ~ (T_N / k_p) v`` one sample after the command (the ZOH of its lag;
:mod:`~smc_stewart.core.design` keeps the full model). The loop is then
``L(z) ~ G_1 ((1 + D T_s) z - 1)((1 + C T_s) z - 1) / ((1 + C T_s)(1 + D T_s) z^{1 + d} (z - 1))``,
again independent of ``T_s`` for fixed ``G_1``, ``C T_s``, ``D T_s``:

- :data:`MICRO_STEP_GAIN` ``= 0.377``: ``G_1 = K (1/T_s + C)(1/T_s + D) T_N / k_p``, the share
  of an error step the law's first command (2.15) removes, the per-sample gain kept as the
  rate changes (``K = G_1 k_p T_s^2 / (T_N (1 + C T_s)(1 + D T_s))``; 0.16 V s^2/m at
  1 kHz: 10.6 dB, 5.7 dB with a 30 % stronger piezo, 12.8 dB at half the gain as on a
  hysteresis branch).
- :data:`MICRO_ZERO_PER_SAMPLE` ``= 2``: ``C T_s = D T_s = 2``, the law's zeros at
  ``z = 1/3`` (2000 1/s at 1 kHz).
- :data:`MICRO_OBSERVER_STEP_GAIN` ``= 0.675`` with the same zeros: the micro observer
  (4.2)-(4.9) and the force observer (4.14)-(4.16), both on ``1 / (m_p s^2 + c_p s + k_p)``
  (0.6 N s^2/m at 1 kHz, 98 deg), capped above 1 kHz as the macro observer.

Transport delay and PID
-----------------------
``d`` enters the control loops only (the observers are fed the input that acted,
:mod:`~smc_stewart.core.disturbance_observer`). Their lag is ``d + 1`` samples (transport
plus the plant's one-sample response), so for ``d > 1`` the per-sample gains ``K~`` and
``G_1`` are scaled by ``2 / (d + 1)`` (:data:`DELAY_REF_SAMPLES`); for ``d = 0`` they are
kept (doubling them leaves the 30 % stronger piezo unstable). The PID baselines are the
synthesized SMC law's exact PID form, ``K_p = K (C + D) / T_s``, ``K_i = K C D / T_s``,
``K_d = K / T_s`` (:mod:`~smc_stewart.core.pid`), so they share its crossover and margins.
Gains are rounded to :data:`SIGNIFICANT_DIGITS` significant digits (the PID gains are
computed from the rounded SMC gains); derivatives are the backward difference (2.16).

Rate-dependent keys besides the gains (:func:`synthesize_parameters`)
---------------------------------------------------------------------
``rate_hz`` and ``plant.substeps``: the simulated plant's sub-step stays at or below the
1 kHz design's 333 us (:data:`PLANT_SUBSTEP_MAX_S`; 2 at 2 kHz, 12 at 250 Hz), since its
accuracy (the stiff LuGre bristles) depends on the sub-step, not on the loop rate. Not
included: keys set in seconds or Hz by what they filter, which hold at any rate
(``control.micro.feedforward_filter_hz``, ``recentre_s``, ``tip_aided.*``), and the nodes'
watchdog and timing keys (timeouts, ``stale_*_periods``), which are no part of the loops.

Verified (``analyse``, every loop and perturbed case stable): 100 Hz to 8 kHz with ``d = 1``,
smallest gain margin 5.7 dB (``micro_gain_x1.3``) everywhere, smallest phase margin
(``macro_mass_x1.3``) 21 deg at 1.5-2 kHz, 26.6 deg at 1 kHz, 38-60 deg below; ``d = 0, 2, 3``
stable from 100 Hz to 4 kHz with at least 5.9 dB and 21 deg. At 2 kHz the result is
``config/presets/rate_2000hz.yaml``.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping
from typing import Any

from smc_stewart.core.limb_config import LimbControlConfig
from smc_stewart.core.lugre import LuGreParams
from smc_stewart.core.params import ConfigError, require_int

__all__ = [
    'ALPHA_MIN',
    'DELAY_REF_SAMPLES',
    'MACRO_CROSSOVER_PER_SAMPLE',
    'MACRO_OBSERVER_CROSSOVER_PER_SAMPLE',
    'MACRO_OBSERVER_ZERO_PER_SAMPLE',
    'MACRO_ZERO_FRACTION',
    'MICRO_OBSERVER_STEP_GAIN',
    'MICRO_STEP_GAIN',
    'MICRO_ZERO_PER_SAMPLE',
    'OBSERVER_BANDWIDTH_CAP_HZ',
    'PLANT_SUBSTEP_MAX_S',
    'SIGNIFICANT_DIGITS',
    'parameter_file_text',
    'plant_substeps',
    'synthesize_gains',
    'synthesize_parameters',
    'synthesized_file_text',
]

# The 1 kHz, one-sample-delay design of config/limb.yaml, per sample (module docstring).
DELAY_REF_SAMPLES = 1
MACRO_CROSSOVER_PER_SAMPLE = 0.15  # K~ of (2.14) = omega_c T_s (rad/sample)
MACRO_ZERO_FRACTION = 1.0 / 3.0  # C = D = omega_c / 3
MACRO_OBSERVER_CROSSOVER_PER_SAMPLE = 0.288  # K_obs / m_N (rad/sample)
MACRO_OBSERVER_ZERO_PER_SAMPLE = 0.1  # C_obs T_s = D_obs T_s
ALPHA_MIN = 0.5  # lowest compensation gain (4.9): pre-sliding return difference >= 1/2
MICRO_STEP_GAIN = 0.377  # G_1: share of an error step the first command removes
MICRO_ZERO_PER_SAMPLE = 2.0  # C T_s = D T_s: zeros at z = 1/3
MICRO_OBSERVER_STEP_GAIN = 0.675  # G_1 of the micro and force observers
OBSERVER_BANDWIDTH_CAP_HZ = 1000.0  # observers keep their 1 kHz bandwidth (Hz) above this
PLANT_SUBSTEP_MAX_S = 1.0 / 3000.0  # the 1 kHz design's plant sub-step (3 per period)
PLANT_SUBSTEPS_LIMIT = 1000  # the largest plant.substeps DualStageLimbPlant accepts
SIGNIFICANT_DIGITS = 3
PID_DIGITS = 6  # the PID form of the rounded SMC gains, float noise removed
FILE_WIDTH = 96  # written parameter file: comment lines wrapped to this width
COMMENT_COLUMN = 36  # and a key's comment starts at this column


def _round(x: float, digits: int = SIGNIFICANT_DIGITS) -> float:
    return float(f'{x:.{digits}g}')


def _smc(prefix: str, c_per_s: float, d_per_s: float, gain_k: float) -> dict[str, Any]:
    return {
        prefix + 'c_per_s': _round(c_per_s),
        prefix + 'd_per_s': _round(d_per_s),
        prefix + 'gain_k': _round(gain_k),
        prefix + 'derivative': 'backward',
        prefix + 'derivative_filter_hz': 0.0,
    }


def _design(params: Mapping[str, Any], rate_hz: float) -> tuple[dict[str, Any], dict[str, str]]:
    """The gains (flattened keys) and a one-line note per loop section (for the file)."""
    try:
        rate = float(rate_hz)
    except (TypeError, ValueError):
        rate = math.nan
    if not (math.isfinite(rate) and rate > 0.0):
        raise ConfigError(f"parameter 'rate_hz' = {rate_hz!r}: must be a finite number > 0")
    rate_hz = rate
    cfg = LimbControlConfig.from_params(params)
    friction = LuGreParams.from_params(params)
    delay = require_int(params, 'control.transport_delay_samples', min_value=0, max_value=10)
    ts = 1.0 / rate_hz
    mm, um = cfg.macro_model, cfg.micro_model
    delay_scale = min(1.0, (DELAY_REF_SAMPLES + 1.0) / (delay + 1.0))
    obs_scale = min(1.0, OBSERVER_BANDWIDTH_CAP_HZ / rate_hz)
    gains: dict[str, Any] = {}
    notes: dict[str, str] = {}

    # Ball-screw loop: K~ = omega_c T_s per sample (2.14), zeros at omega_c / 3.
    k_tilde = MACRO_CROSSOVER_PER_SAMPLE * delay_scale
    omega_c = k_tilde * rate_hz
    zero = MACRO_ZERO_FRACTION * omega_c
    gains.update(_smc('control.macro.', zero, zero, k_tilde * mm.mass_kg / mm.input_gain))
    notes['control.macro'] = (
        f'ball-screw SMC (2.15): crossover omega_c = K~ / T_s = {omega_c:.4g} rad/s with '
        f'K~ = {k_tilde:.3g} per sample; K = K~ m_N / K_N (2.14), C = D = omega_c / 3'
    )
    # Macro observer: per sample up to its 1 kHz bandwidth, in Hz above.
    omega_obs = MACRO_OBSERVER_CROSSOVER_PER_SAMPLE * rate_hz * obs_scale
    zero_obs = MACRO_OBSERVER_ZERO_PER_SAMPLE * rate_hz * obs_scale
    gains.update(_smc('control.macro_observer.', zero_obs, zero_obs, omega_obs * ts * mm.mass_kg))
    # Compensation gain (4.9): the loop's stiffness m_N omega_c^2 over the bristles' sigma_0.
    sigma0 = friction.sigma0_n_per_m
    stiffness_ratio = mm.mass_kg * omega_c**2 / sigma0 if sigma0 > 0.0 else math.inf
    gains['control.macro_observer.alpha'] = _round(min(1.0, max(ALPHA_MIN, stiffness_ratio)))
    notes['control.macro_observer'] = (
        f'observer (4.2)-(4.9): K = omega_obs T_s m_N with omega_obs = {omega_obs:.4g} rad/s; '
        f'alpha (4.9) = m_N omega_c^2 / sigma_0 = {stiffness_ratio:.3g} kept within '
        f'[{ALPHA_MIN:g}, 1]'
    )
    # Piezo loop: per-sample gain G_1 on the quasi-static stack, zeros at z = 1/3.
    step = MICRO_STEP_GAIN * delay_scale
    zero_u = MICRO_ZERO_PER_SAMPLE * rate_hz
    gain_u = step * um.stiffness_n_per_m / um.input_gain / (rate_hz + zero_u) ** 2
    gains.update(_smc('control.micro.', zero_u, zero_u, gain_u))
    notes['control.micro'] = (
        f'piezo SMC (2.15): K = G_1 k_p T_s^2 / (T_N (1 + C T_s)(1 + D T_s)) with the '
        f'per-sample gain G_1 = {step:.3g}, C T_s = D T_s = {MICRO_ZERO_PER_SAMPLE:g}'
    )
    # Micro and force observers: the same on 1 / k_p, capped in Hz above 1 kHz.
    step_obs = MICRO_OBSERVER_STEP_GAIN * obs_scale
    gain_obs = step_obs * um.stiffness_n_per_m / (rate_hz + zero_u) ** 2
    note_obs = (
        f'K = G_1 k_p T_s^2 / ((1 + C T_s)(1 + D T_s)) with G_1 = '
        f'{MICRO_OBSERVER_STEP_GAIN:g} x min(1, {OBSERVER_BANDWIDTH_CAP_HZ:g} Hz / f) = '
        f'{step_obs:.3g}, C T_s = D T_s = {MICRO_ZERO_PER_SAMPLE:g}'
    )
    gains.update(_smc('control.micro_observer.', zero_u, zero_u, gain_obs))
    gains['control.micro_observer.alpha'] = 1.0
    gains.update(_smc('control.force_observer.', zero_u, zero_u, gain_obs))
    notes['control.micro_observer'] = 'observer (4.2)-(4.9): ' + note_obs
    notes['control.force_observer'] = 'force observer (4.14)-(4.16): ' + note_obs
    # PID baselines: the exact PID form of the (rounded) SMC law.
    for stage in ('macro', 'micro'):
        k, c, d = (gains[f'control.{stage}.{name}'] for name in ('gain_k', 'c_per_s', 'd_per_s'))
        prefix = f'control.pid.{stage}.'
        gains[prefix + 'kp'] = _round(k * (c + d) / ts, PID_DIGITS)
        gains[prefix + 'ki'] = _round(k * c * d / ts, PID_DIGITS)
        gains[prefix + 'kd'] = _round(k / ts, PID_DIGITS)
        gains[prefix + 'derivative_filter_hz'] = 0.0
    notes['control.pid'] = (
        'baselines: the SMC law of each stage as a PID, K_p = K (C + D) / T_s, '
        'K_i = K C D / T_s, K_d = K / T_s'
    )
    return gains, notes


def synthesize_gains(params: Mapping[str, Any], rate_hz: float) -> dict[str, Any]:
    """Gains of every limb loop for ``rate_hz`` by the rule of the module docstring.

    Parameters
    ----------
    params : mapping
        Flattened ``config/limb.yaml`` (+ overrides): the nominal plant
        (``plant.ball_screw.*``, ``plant.piezo.*``, ``plant.friction.sigma0_n_per_m``) and
        ``control.transport_delay_samples``. The ``control.*`` gains in it are validated
        (:class:`~smc_stewart.core.limb_config.LimbControlConfig`) but not used.
    rate_hz : float
        Loop rate to design for (Hz, > 0).

    Returns
    -------
    dict
        Flattened ``control.*`` keys (``macro``, ``macro_observer``, ``micro``,
        ``micro_observer``, ``force_observer``: ``c_per_s``, ``d_per_s``, ``gain_k``,
        ``derivative``, ``derivative_filter_hz``, observers' ``alpha``; ``pid.macro``,
        ``pid.micro``: ``kp``, ``ki``, ``kd``, ``derivative_filter_hz``) -> value.

    Raises
    ------
    ConfigError
        A bad rate or plant parameter (named).
    """
    return _design(params, rate_hz)[0]


def plant_substeps(rate_hz: float) -> int:
    """``plant.substeps`` keeping the sub-step <= :data:`PLANT_SUBSTEP_MAX_S`, within
    ``[1, PLANT_SUBSTEPS_LIMIT]`` (what the plant accepts, below 3 Hz)."""
    wanted = math.ceil(1.0 / (rate_hz * PLANT_SUBSTEP_MAX_S) - 1e-9)
    return min(PLANT_SUBSTEPS_LIMIT, max(1, wanted))


def synthesize_parameters(params: Mapping[str, Any], rate_hz: float) -> dict[str, Any]:
    """``rate_hz``, ``plant.substeps`` and :func:`synthesize_gains`: a parameter set for
    ``rate_hz`` (flattened keys), to be applied over ``params``."""
    gains = synthesize_gains(params, rate_hz)
    return {'rate_hz': float(rate_hz), 'plant.substeps': plant_substeps(rate_hz), **gains}


def _yaml_scalar(value: Any) -> str:
    """A YAML 1.1 scalar that ``yaml.safe_load`` reads back as the same value and type."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        if 'e' in text and '.' not in text.split('e')[0]:  # 1e-05 would load as a string
            mantissa, exponent = text.split('e')
            text = f'{mantissa}.0e{exponent}'
        return text
    return str(value)


def parameter_file_text(
    values: Mapping[str, Any],
    header: str = '',
    comments: Mapping[str, str] | None = None,
) -> str:
    """A ROS 2 parameter file (``/**: ros__parameters:`` nested form) for flattened ``values``.

    ``header`` becomes ``#`` comment lines on top, wrapped at :data:`FILE_WIDTH` (``\\n``
    starts a paragraph; one starting with a backquote is a command, kept on one line).
    ``comments`` maps a dotted section to comment lines above it, or a dotted key to a
    comment after its value.
    """
    comments = comments or {}
    tree: dict[str, Any] = {}
    for key, value in values.items():
        node = tree
        *parents, leaf = key.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    lines = []
    for paragraph in header.split('\n'):
        if paragraph.startswith('`'):  # a command line: kept whole, to be copied
            lines.append('# ' + paragraph)
        else:
            wrapped = textwrap.wrap(paragraph, FILE_WIDTH - 2, break_on_hyphens=False)
            lines.extend('# ' + line for line in wrapped)
    lines += ['/**:', '  ros__parameters:']

    def emit(node: Mapping[str, Any], depth: int, prefix: str) -> None:
        indent = ' ' * (2 * depth)
        for name, value in node.items():
            key = prefix + name
            if isinstance(value, Mapping):
                if key in comments:
                    width = FILE_WIDTH - len(indent) - 2
                    lines.extend(
                        f'{indent}# {line}'
                        for line in textwrap.wrap(comments[key], width, break_on_hyphens=False)
                    )
                lines.append(f'{indent}{name}:')
                emit(value, depth + 1, key + '.')
            else:
                text = f'{indent}{name}: {_yaml_scalar(value)}'
                if key in comments:
                    text = f'{text:{COMMENT_COLUMN}s}# {comments[key]}'
                lines.append(text)

    emit(tree, 2, '')
    return '\n'.join(lines) + '\n'


def synthesized_file_text(params: Mapping[str, Any], rate_hz: float, command: str) -> str:
    """The parameter file ``smc-stewart design --synthesize`` writes: a header saying how it
    was made (``command``, the rule, the nominal plant), then :func:`synthesize_parameters`."""
    values = synthesize_parameters(params, rate_hz)
    _, notes = _design(params, rate_hz)
    cfg = LimbControlConfig.from_params(params)
    delay = require_int(params, 'control.transport_delay_samples', min_value=0, max_value=10)
    mm, um = cfg.macro_model, cfg.micro_model
    header = (
        f'Gains for rate_hz = {rate_hz:g} with {delay} sample(s) of transport delay, '
        f'generated by\n`{command}`\n'
        'Rule (smc_stewart/core/gain_synthesis.py): the control loops keep their discrete '
        'loop shape per sample (delay-limited), the observers too up to their 1 kHz bandwidth, '
        'which they keep in Hz above 1 kHz (noise-limited); the macro compensation alpha (4.9) '
        f"is the ratio of the loop's stiffness to the friction bristles' (within "
        f'[{ALPHA_MIN:g}, 1]). '
        "config/limb.yaml's design is this rule's output at rate_hz = 1000.\n"
        f'Nominal plant: ball screw m_N = {mm.mass_kg:.5g} kg, K_N = {mm.input_gain:.5g} N/A; '
        f'piezo k_p = {um.stiffness_n_per_m:.4g} N/m, T_N = {um.input_gain:.4g} N/V.\n'
        'Check: `smc-stewart design --params <this file>` (after the same --params, if any).'
    )
    comments = dict(notes)
    substep_us = 1e6 / (rate_hz * values['plant.substeps'])
    comments['plant.substeps'] = f'{substep_us:.0f} us sub-steps (<= 333 us)'
    return parameter_file_text(values, header, comments)
