"""Linear analysis of every limb loop at a loop rate, with python-control (design only).

Each loop is the nominal linearised plant discretised with a zero-order hold at ``T_s``,
the configured transport delay ``z^-d`` (one sample in the ROS graph) and the controller.
The SMC law (2.15) is, from ``e`` to ``u``,

.. math::

    C_{smc}(z) = K \\frac{((D + 1/T_s) z - 1/T_s)(S(z))}{z - 1}, \\qquad
    S(z) = \\frac{(1/T_s + C) z - 1/T_s}{z}  \\text{ (backward difference (2.16))}

and the disturbance observer (4.2)-(4.9) gives ``F_d_hat = -V`` with
``V = C_obs (Y - P_m (b U + V))`` (``P_m`` the nominal model from force to position). The
loop broken at the command is ``L = z^-d (C_smc P + (alpha / b)(H_y P + H_u))`` with
``H_y = C_obs / (1 + C_obs P_m)``, ``H_u = -b C_obs P_m / (1 + C_obs P_m)``; on the nominal
plant the observer terms cancel (no disturbance to estimate), so the observer matters on a
perturbed plant: the report therefore also checks the macro loop in pre-sliding (LuGre
bristles as a spring), with reflected mass off by -30 % / +30 %, and the micro loop with the
piezo gain off by -30 % / +30 % and halved (the hysteresis voltage takes ~45 % of the
input on a branch).

Loops reported: ``macro``, ``micro``, ``macro_observer``, ``micro_observer``,
``force_observer`` (observer error dynamics ``1 + C_obs P_m``), ``pid_macro``, ``pid_micro``
and the perturbed cases. For each: ``stable`` (every closed-loop pole strictly inside the
unit circle), ``poles`` (``[re, im]`` pairs of the discrete closed-loop poles),
``gain_margin_db`` and ``phase_margin_deg`` (python-control ``stability_margins`` of ``L``;
``None`` where not defined, e.g. no phase crossover).

Gains for another rate: :mod:`smc_stewart.core.gain_synthesis` (``smc-stewart design --rate HZ
--synthesize``), checked by :func:`analyse`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smc_stewart.core.disturbance_observer import NominalModel
from smc_stewart.core.limb_config import LimbControlConfig, ObserverGains
from smc_stewart.core.lugre import LuGreParams
from smc_stewart.core.params import ConfigError
from smc_stewart.core.pid import PidGains
from smc_stewart.core.smc import SmcGains

__all__ = ['LoopReport', 'DesignReport', 'UnstableGains', 'analyse', 'check_stable']

STABILITY_RADIUS = 1.0 - 1e-9
# Frequency points (log spaced up to Nyquist) on which the margins are evaluated.
MARGIN_GRID_POINTS = 4000


class UnstableGains(ConfigError):  # noqa: N818 - name fixed by the interface contract
    """The configured gains give an unstable loop at the requested rate (names the loop and
    the command that synthesizes gains for that rate)."""


@dataclass
class LoopReport:
    """Result for one loop (see the module docstring)."""

    stable: bool
    poles: list[list[float]]
    gain_margin_db: float | None
    phase_margin_deg: float | None
    crossover_hz: float | None = None

    def to_json(self) -> dict[str, Any]:
        return {
            'stable': self.stable,
            'poles': self.poles,
            'gain_margin_db': self.gain_margin_db,
            'phase_margin_deg': self.phase_margin_deg,
        }


@dataclass
class DesignReport:
    rate_hz: float
    loops: dict[str, LoopReport] = field(default_factory=dict)

    @property
    def stable(self) -> bool:
        return all(loop.stable for loop in self.loops.values())

    def to_json(self) -> dict[str, Any]:
        """``{"rate_hz", "loops": {NAME: {"stable", "poles", "gain_margin_db",
        "phase_margin_deg"}}}``."""
        return {
            'rate_hz': self.rate_hz,
            'loops': {name: loop.to_json() for name, loop in self.loops.items()},
        }


def _z(ts: float):
    import control as ct

    return ct.tf([1.0, 0.0], [1.0], ts)


def _smc_tf(g: SmcGains, ts: float):
    """``C_smc(z)`` of :mod:`smc_stewart.core.smc` (``e -> u``)."""
    z = _z(ts)
    if g.derivative == 'filtered':
        beta = math.exp(-2.0 * math.pi * g.derivative_filter_hz * ts)
        de = (1.0 - beta) * (z - 1.0) / (ts * (z - beta))
    else:
        de = (z - 1.0) / (ts * z)
    s = de + g.c_per_s
    return g.gain_k * ((g.d_per_s + 1.0 / ts) * z - 1.0 / ts) / (z - 1.0) * s


def _pid_tf(g: PidGains, ts: float):
    """Positional PID (``e -> u``) of :mod:`smc_stewart.core.pid`."""
    z = _z(ts)
    if g.derivative_filter_hz > 0.0:
        beta = math.exp(-2.0 * math.pi * g.derivative_filter_hz * ts)
        de = (1.0 - beta) * (z - 1.0) / (ts * (z - beta))
    else:
        de = (z - 1.0) / (ts * z)
    return g.kp + g.ki * ts * z / (z - 1.0) + g.kd * de


def _plant_tf(
    model: NominalModel, ts: float, mass_scale=1.0, gain_scale=1.0, spring=0.0, extra_damping=0.0
):
    """ZOH of ``b / (m s^2 + c s + k)`` (position per input unit), optionally perturbed."""
    import control as ct

    cont = ct.tf(
        [model.input_gain * gain_scale],
        [
            model.mass_kg * mass_scale,
            model.damping_n_s_per_m + extra_damping,
            model.stiffness_n_per_m + spring,
        ],
    )
    return ct.sample_system(cont, ts, method='zoh')


def _force_tf(model: NominalModel, ts: float):
    import control as ct

    cont = ct.tf([1.0], [model.mass_kg, model.damping_n_s_per_m, model.stiffness_n_per_m])
    return ct.sample_system(cont, ts, method='zoh')


def _delay(d: int, ts: float):
    import control as ct

    return ct.tf([1.0], [1.0] + [0.0] * d, ts)


def _ss(sys, inputs, outputs, name):
    import control as ct

    s = ct.ss(sys)
    return ct.ss(s.A, s.B, s.C, s.D, s.dt, inputs=inputs, outputs=outputs, name=name)


def _finite(x) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


def _margins(response: np.ndarray, omega: np.ndarray):
    """Gain and phase margins of an open loop ``L`` sampled on ``omega`` (rad/s).

    Phase margin: ``180 deg + arg L`` at each gain crossover ``|L| = 1``, the smallest one
    (the loop may cross several times). Gain margin: ``-20 log10 |L|`` at each phase
    crossover ``arg L = -180 deg`` (mod 360) with ``|L| < 1``, the smallest one, i.e. by how
    much the gain may grow. ``None`` when there is no such crossover.

    Returns
    -------
    gain_margin_db, phase_margin_deg, gain_crossover_rad_s : float or None
    """
    mag = np.abs(response)
    phase = np.unwrap(np.angle(response))
    pm = wgc = None
    idx = np.nonzero(np.diff(np.sign(mag - 1.0)) != 0)[0]
    for i in idx:
        margin = (math.degrees(phase[i]) + 180.0) % 360.0
        margin = margin - 360.0 if margin > 180.0 else margin
        if pm is None or margin < pm:
            pm, wgc = float(margin), float(omega[i])
    gm = None
    shifted = (phase + math.pi) / (2.0 * math.pi)
    idx = np.nonzero(np.diff(np.floor(shifted)) != 0)[0]
    for i in idx:
        if mag[i] < 1.0:
            margin = -20.0 * math.log10(max(mag[i], 1e-300))
            if gm is None or margin < gm:
                gm = float(margin)
    return gm, pm, wgc


def _loop_report(blocks, ts: float) -> LoopReport:
    """Close the loop of ``blocks`` (signals ``u_cmd`` -> ... -> ``u_out``) and report.

    The blocks are connected by signal name with python-control's ``interconnect`` (state
    space, no polynomial arithmetic, so the realisation has the implementation's modes).
    Closed loop: ``u_cmd = u_out``; open loop ``L`` = minus the transfer ``u_cmd -> u_out``.
    """
    import control as ct

    open_sys = ct.interconnect(blocks, inplist=['u_cmd'], outlist=['u_out'], dt=ts)
    a, b, c, d = (np.asarray(x, float) for x in (open_sys.A, open_sys.B, open_sys.C, open_sys.D))
    a_cl = a + b @ np.linalg.solve(np.eye(d.shape[0]) - d, c)
    poles = np.linalg.eigvals(a_cl)
    stable = bool(np.all(np.abs(poles) < STABILITY_RADIUS))
    omega = np.logspace(-3.0, math.log10(0.999 * math.pi / ts), MARGIN_GRID_POINTS)
    # -L(e^{j w Ts}) = C (zI - A)^-1 B + D, one batched solve over all frequencies
    zs = np.exp(1j * omega * ts)
    n_states = a.shape[0]
    shifted = zs[:, None, None] * np.eye(n_states)[None] - a[None]
    x = np.linalg.solve(shifted, np.broadcast_to(b.astype(complex), (zs.size, n_states, 1)))
    response = -((c[None] @ x)[:, 0, 0] + d[0, 0])
    gm_db, pm, wgc = _margins(response, omega)
    order = np.argsort(-np.abs(poles))
    return LoopReport(
        stable=stable,
        poles=[[float(p.real), float(p.imag)] for p in poles[order]],
        gain_margin_db=gm_db,
        phase_margin_deg=pm,
        crossover_hz=None if wgc is None else wgc / (2.0 * math.pi),
    )


def _observer_blocks(obs: ObserverGains, model: NominalModel, ts: float):
    """Observer (4.2)-(4.9): inputs ``y``, ``u_app``; output ``comp`` = alpha F_d_hat / b."""
    import control as ct

    b = model.input_gain
    return [
        _ss(_force_tf(model, ts), 'f_obs', 'xhat', 'obs_model'),
        _ss(_smc_tf(obs.smc, ts), 'e_obs', 'v', 'obs_smc'),
        ct.summing_junction(['y', '-xhat'], 'e_obs', name='obs_err', dt=ts),
        # model input b u_app - F_d_hat with F_d_hat = -v
        ct.summing_junction(['u_app_b', 'v'], 'f_obs', name='obs_in', dt=ts),
        _ss(ct.tf([b], [1.0], ts), 'u_app', 'u_app_b', 'obs_gain'),
        # compensation alpha F_d_hat / b = -alpha v / b
        _ss(ct.tf([-obs.alpha / b], [1.0], ts), 'v', 'comp', 'obs_comp'),
    ]


def _control_loop_report(
    law, obs: ObserverGains | None, model: NominalModel, ts: float, delay: int, plant
) -> LoopReport:
    """``law`` (``e -> u``) + optional observer compensation, delay, ``plant``."""
    import control as ct

    blocks = [
        _ss(_delay(delay, ts), 'u_cmd', 'u_app', 'delay'),
        _ss(plant, 'u_app', 'y', 'plant'),
        _ss(-law, 'y', 'u0', 'law'),  # e = r - y with r = 0
    ]
    if obs is None:
        blocks.append(ct.summing_junction(['u0'], 'u_out', name='out', dt=ts))
    else:
        blocks += _observer_blocks(obs, model, ts)
        blocks.append(ct.summing_junction(['u0', 'comp'], 'u_out', name='out', dt=ts))
    return _loop_report(blocks, ts)


def _observer_report(gains: SmcGains, model: NominalModel, ts: float) -> LoopReport:
    """Observer error dynamics: the observer SMC driving the nominal model (no delay)."""
    import control as ct

    blocks = [
        _ss(_force_tf(model, ts), 'u_cmd', 'xhat', 'obs_model'),
        _ss(-_smc_tf(gains, ts), 'xhat', 'v', 'obs_smc'),
        ct.summing_junction(['v'], 'u_out', name='out', dt=ts),
    ]
    return _loop_report(blocks, ts)


def analyse(params: Mapping[str, Any], rate_hz: float) -> DesignReport:
    """Poles and margins of every loop for the configured gains at ``rate_hz``.

    Parameters
    ----------
    params : mapping
        Flattened ``config/limb.yaml`` (+ overrides).
    rate_hz : float
        Loop rate to analyse at (the configured gains are used as they are).
    """
    if not rate_hz > 0.0:
        raise ConfigError(f"parameter 'rate_hz' = {rate_hz!r}: must be > 0")
    cfg = LimbControlConfig.from_params(params)
    friction = LuGreParams.from_params(params)
    ts = 1.0 / rate_hz
    d = cfg.transport_delay_samples
    report = DesignReport(rate_hz=float(rate_hz))
    mm, um = cfg.macro_model, cfg.micro_model
    loops = report.loops
    smc_macro, smc_micro = _smc_tf(cfg.macro, ts), _smc_tf(cfg.micro, ts)
    p_macro, p_micro = _plant_tf(mm, ts), _plant_tf(um, ts)
    mobs, uobs = cfg.macro_observer, cfg.micro_observer
    loops['macro'] = _control_loop_report(smc_macro, mobs, mm, ts, d, p_macro)
    loops['micro'] = _control_loop_report(smc_micro, uobs, um, ts, d, p_micro)
    loops['macro_observer'] = _observer_report(mobs.smc, mm, ts)
    loops['micro_observer'] = _observer_report(uobs.smc, um, ts)
    loops['force_observer'] = _observer_report(cfg.force_observer, um, ts)
    loops['pid_macro'] = _control_loop_report(_pid_tf(cfg.pid_macro, ts), None, mm, ts, d, p_macro)
    loops['pid_micro'] = _control_loop_report(_pid_tf(cfg.pid_micro, ts), None, um, ts, d, p_micro)
    presliding = _plant_tf(
        mm, ts, spring=friction.sigma0_n_per_m, extra_damping=friction.sigma1_n_s_per_m
    )
    loops['macro_presliding'] = _control_loop_report(smc_macro, mobs, mm, ts, d, presliding)
    for scale in (0.7, 1.3):
        loops[f'macro_mass_x{scale}'] = _control_loop_report(
            smc_macro, mobs, mm, ts, d, _plant_tf(mm, ts, mass_scale=scale)
        )
    for scale in (0.5, 0.7, 1.3):
        loops[f'micro_gain_x{scale}'] = _control_loop_report(
            smc_micro, uobs, um, ts, d, _plant_tf(um, ts, gain_scale=scale)
        )
    return report


def require_stable(params: Mapping[str, Any], rate_hz: float) -> None:
    """:func:`check_stable` for a node's start: :class:`UnstableGains` if a loop is unstable.

    A verdict of stable is remembered on disk (:func:`stable_verdict_path`), keyed by the
    analysed inputs (the loops' configuration and the rate) and by this package's core
    sources and python-control's version: a process that starts with loops proven stable
    before (the six controllers of a graph, every later start) then does not import
    python-control (about 2 s of a controller process's 4 s start). An unstable verdict is
    never remembered: it is analysed, and refused, every time.
    """
    marker = stable_verdict_path(params, rate_hz)
    if marker is not None and marker.is_file():
        return
    check_stable(params, rate_hz)
    if marker is not None:
        try:
            marker.parent.mkdir(parents=True, exist_ok=True)
            marker.touch()
        except OSError:
            pass  # a read-only cache: analysed again at the next start


STABLE_VERDICTS_ENV = 'SMC_STEWART_CACHE_DIR'


def stable_verdict_path(params: Mapping[str, Any], rate_hz: float):
    """Where the stable verdict for these loops at ``rate_hz`` is remembered:
    ``$SMC_STEWART_CACHE_DIR`` (else ``$XDG_CACHE_HOME/smc_stewart``, else
    ``~/.cache/smc_stewart``) ``/stable_gains/<sha256>``; None if there is no home."""
    import hashlib
    import os
    from pathlib import Path

    base = os.environ.get(STABLE_VERDICTS_ENV)
    if not base:
        xdg = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
        if xdg.startswith('~'):
            return None
        base = os.path.join(xdg, 'smc_stewart')
    cfg = LimbControlConfig.from_params(params)
    friction = LuGreParams.from_params(params)
    digest = hashlib.sha256(repr((cfg, friction, float(rate_hz))).encode())
    digest.update(_analysis_code_fingerprint())
    return Path(base) / 'stable_gains' / digest.hexdigest()


@functools.cache
def _analysis_code_fingerprint() -> bytes:
    """The core's sources and python-control's version: a change to either is a new key."""
    import hashlib
    from importlib import metadata
    from pathlib import Path

    digest = hashlib.sha256(metadata.version('control').encode())
    for path in sorted(Path(__file__).parent.glob('*.py')):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.digest()


def check_stable(params: Mapping[str, Any], rate_hz: float) -> DesignReport:
    """:func:`analyse` and raise :class:`UnstableGains` naming every unstable loop.

    The message also says how to get gains for ``rate_hz``: ``smc-stewart design --rate R
    --synthesize --out FILE`` (:mod:`smc_stewart.core.gain_synthesis`), then ``--params FILE``.
    """
    report = analyse(params, rate_hz)
    bad = [name for name, loop in report.loops.items() if not loop.stable]
    if bad:
        worst = {name: max(math.hypot(*p) for p in report.loops[name].poles) for name in bad}
        detail = ', '.join(f'{name} (largest |pole| {worst[name]:.4f})' for name in bad)
        raise UnstableGains(
            f'configured gains are unstable at rate_hz = {rate_hz:g}: loop(s) {detail}; '
            f"design the 'control.*' gains for this rate: `smc-stewart design --rate {rate_hz:g} "
            '--synthesize --out FILE` writes them (core/gain_synthesis.py) and checks them, '
            'then run with `--params FILE` (config/presets/rate_2000hz.yaml is the 2 kHz one)'
        )
    return report
