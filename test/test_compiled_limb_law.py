"""The compiled limb controllers (``core/compiled/limb_law.py``) against the reference.

Replays: the reference controller of the mode (:mod:`~smc_stewart.core.dual_stage`) drives the
reference plant (:class:`~smc_stewart.core.dual_stage_limb.DualStageLimbPlant`, 6 limbs,
1 kHz, the configured transport delay) along sigmoid references; the compiled controller gets
the same inputs every tick (copies), and every command must equal the reference's to a
relative 1e-12: ``|a - b| <= 1e-12 max(|a|, |b|, tiny)`` (:class:`Agreement`, which also
keeps the largest difference; a failing test prints it). Diagnostics must be equal (counts
and ticks exactly, estimates to the same 1e-12 of ``max(|a|, |b|, floor)``, the floor a
physical scale per estimate, :data:`DIAGNOSTIC_FLOORS`: an estimate is a difference of
forces of tens of newtons and carries their round-off, ~1e-14 N).

Measured when written (numpy 2.4.6 with OpenBLAS 0.3.31, numba 0.68.1, an AMD EPYC): every
replay below is bit-identical (largest relative difference 0), because the kernel rounds the
observers' ``np.dot`` as BLAS does (``dot_rounding``). On another machine, an AMD EPYC with
AVX-512 (OpenBLAS picks its kernel for the CPU), the commands still agreed to 1e-12 and the
disturbance estimates differed by at most 1.6e-14 N, hence the floors. With plain products
instead the largest relative difference was 1.2e-10 (smc_dob_dual, a 5e-5 A current: the
observer gains amplify one ulp of the observer state), so these tests fail on it. They also
fail (checked) when a kernel constant changes by 1e-9 to 1e-7 relative (the quintic's 30,
the tip-aided interval's 0.5, K_d, the derivative filter's 1 - beta), with EXPLICIT_LIMIT
doubled, with one in-flight input left out of the model feed-forward's prediction, or with
one Newton iteration fewer. Each test records the agreement it measured
(``record_property``: a ``--junitxml`` report shows it).
"""

from __future__ import annotations

import numpy as np
import pytest

from smc_stewart.core.compiled.limb_law import CompiledLimbController
from smc_stewart.core.dual_stage import (
    MODE_ALIASES,
    MODES,
    LimbController,
    make_limb_controller,
)
from smc_stewart.core.dual_stage_limb import DualStageLimbPlant
from smc_stewart.core.params import load_params
from smc_stewart.core.simulation import sigmoid_profile, simulate

TS = 1e-3
N = 6
RTOL = 1e-12
TINY = np.finfo(float).tiny
# Scale below which a diagnostic estimate is round-off of the forces it is the difference of
# (N), or of the stroke it is a share of (piezo usage, 0..1).
DIAGNOSTIC_FLOORS = {
    'force_estimate_n': 0.1,
    'piezo_usage': 1e-3,
    'macro_disturbance_n': 0.1,
    'micro_disturbance_n': 0.1,
}
AMPLITUDES_M = np.array([2e-6, 9e-6, 50e-6, 0.3e-3, 1.0e-3, 1.5e-3])  # one per limb
PERTURBED_PLANT = {
    'plant.perturbation.mass_scale': [1.3, 0.7, 1.3, 0.7, 1.3, 0.7],
    'plant.perturbation.friction_scale': 1.3,
    'plant.perturbation.piezo_gain_scale': [0.7, 1.3, 0.7, 1.3, 0.7, 1.3],
}


class Agreement:
    """Largest relative and absolute difference over paired arrays, and how many differ."""

    def __init__(self) -> None:
        self.relative = 0.0
        self.absolute = 0.0
        self.unequal = 0
        self.values = 0

    def add(self, a, b, floor: float = TINY) -> None:
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        assert a.shape == b.shape
        diff = np.abs(a - b)
        scale = np.maximum(np.maximum(np.abs(a), np.abs(b)), floor)
        self.relative = max(self.relative, float(np.max(diff / scale, initial=0.0)))
        self.absolute = max(self.absolute, float(np.max(diff, initial=0.0)))
        self.unequal += int(np.count_nonzero(a != b))
        self.values += a.size

    @property
    def ok(self) -> bool:
        return self.relative <= RTOL

    def __str__(self) -> str:
        return (
            f'largest relative difference {self.relative:.3g}, absolute {self.absolute:.3g}, '
            f'{self.unequal} of {self.values} values unequal'
        )


@pytest.fixture(scope='module')
def params():
    p = load_params(('system', 'platform', 'limb', 'controller'))
    assert p['core.implementation'] == 'compiled'
    assert p['rate_hz'] == 1000.0
    return p


def _pair(params, mode, overrides=None, n=N):
    """(reference, compiled) controllers from the same parameters."""
    p = {**params, **(overrides or {})}
    reference = make_limb_controller({**p, 'core.implementation': 'reference'}, n, TS, mode)
    compiled = make_limb_controller(p, n, TS, mode)
    assert isinstance(reference, LimbController)
    assert reference.mode == mode
    assert type(compiled) is CompiledLimbController
    return reference, compiled


def _diagnostics_agree(reference, compiled) -> Agreement:
    """Same keys, same mode, ticks and saturation counts; the estimates' agreement."""
    want, got = reference.diagnostics(), compiled.diagnostics()
    assert list(got) == list(want)
    for key in ('mode', 'ticks', 'macro_saturation_count', 'micro_saturation_count'):
        assert got[key] == want[key], key
        assert type(got[key]) is type(want[key]), key
    agreement = Agreement()
    for key, floor in DIAGNOSTIC_FLOORS.items():
        assert all(type(x) is float for x in got[key]), key
        agreement.add(want[key], got[key], floor)
    return agreement


def _replay(
    params,
    mode,
    overrides=None,
    plant_overrides=None,
    ticks=3000,
    amplitudes_m=AMPLITUDES_M,
    duration_s=1.5,
    force_n=None,
    reset_at=None,
    n=N,
):
    """The reference controller in the loop, the compiled one fed the same inputs.

    Returns ``(reference, compiled, agreement of the commands)``. ``reset_at``: both are reset
    at that tick from the outputs acting on the limbs and the measurements (a bumpless
    restart, as the limb controller node does after a hold). ``force_n`` (n,): a tip force
    from the second half on.
    """
    reference, compiled = _pair(params, mode, overrides, n)
    p = {**params, **(overrides or {}), **(plant_overrides or {})}
    plant = DualStageLimbPlant.from_params(p, n, TS, seed=7)
    r, rd = sigmoid_profile(amplitudes_m[:n], duration_s, TS, start_s=0.5, total_s=ticks * TS, n=n)
    r_rows, rd_rows = np.ascontiguousarray(r.T), np.ascontiguousarray(rd.T)
    delay = reference.cfg.transport_delay_samples
    pending = [(np.zeros(n), plant.applied_voltage_v)] * delay
    acting = pending[0] if delay else (np.zeros(n), plant.applied_voltage_v)
    agreement = Agreement()
    for k in range(ticks):
        macro, tip = plant.measure()
        if k == reset_at:
            reference.reset(acting[0], acting[1], macro, tip)
            compiled.reset(acting[0].copy(), acting[1].copy(), macro.copy(), tip.copy())
        commands = reference.step(r_rows[k], rd_rows[k], macro, tip)
        got = compiled.step(r_rows[k].copy(), rd_rows[k].copy(), macro.copy(), tip.copy())
        agreement.add(commands, got)
        if delay:
            acting = pending[k % delay]
            pending[k % delay] = commands
        else:
            acting = commands
        external = force_n if force_n is not None and k >= ticks // 2 else None
        plant.step(*acting, external)
    return reference, compiled, agreement


def _check(reference, compiled, agreement, record_property):
    diagnostics = _diagnostics_agree(reference, compiled)
    record_property('commands', str(agreement))
    record_property('diagnostics', str(diagnostics))
    assert agreement.ok, f'commands: {agreement}'
    assert diagnostics.ok, f'diagnostics: {diagnostics}'


@pytest.mark.parametrize('perturbed', [False, True], ids=['nominal_plant', 'perturbed_plant'])
@pytest.mark.parametrize('mode', MODES)
def test_every_mode_gives_the_reference_commands(params, mode, perturbed, record_property):
    plant = PERTURBED_PLANT if perturbed else None
    reference, compiled, agreement = _replay(params, mode, plant_overrides=plant)
    assert reference.ticks == compiled.ticks == 3000
    _check(reference, compiled, agreement, record_property)


# Options of the dual-stage SMC unless a mode is named; (mode, overrides, plant overrides).
OPTIONS = {
    'filtered_derivatives': (
        'smc_dob_dual',
        {
            'control.macro.derivative': 'filtered',
            'control.macro.derivative_filter_hz': 200.0,
            'control.micro.derivative': 'filtered',
            'control.micro.derivative_filter_hz': 400.0,
            'control.macro_observer.derivative': 'filtered',
            'control.macro_observer.derivative_filter_hz': 300.0,
            'control.force_observer.derivative': 'filtered',
            'control.force_observer.derivative_filter_hz': 300.0,
        },
        None,
    ),
    'feedforward_model': ('smc_dob_dual', {'control.micro.feedforward_source': 'model'}, None),
    'feedforward_model_delay_2': (
        'smc_dob_dual',
        {'control.micro.feedforward_source': 'model', 'control.transport_delay_samples': 2},
        None,
    ),
    'feedforward_measured_delay_0': (
        'smc_dob_dual',
        {'control.transport_delay_samples': 0},
        None,
    ),
    'no_feedforward': ('smc_dob_dual', {'control.micro.feedforward': False}, None),
    'encoder_raw': ('smc_dob_dual', {'control.macro.encoder_estimate': 'raw'}, None),
    'encoder_interval': ('smc_dob_dual', {'control.macro.encoder_estimate': 'interval'}, None),
    'single_encoder_raw': ('smc_dob_single', {'control.macro.encoder_estimate': 'raw'}, None),
    'single_tip_feedback': (
        'smc_dob_single',
        {'control.single_stage.feedback': 'tip', 'control.single_stage.voltage_v': 20.0},
        None,
    ),
    'pid_single_tip_feedback': ('pid_single', {'control.single_stage.feedback': 'tip'}, None),
    'pid_filtered_derivatives': (
        'pid_dual',
        {
            'control.pid.macro.derivative_filter_hz': 100.0,
            'control.pid.micro.derivative_filter_hz': 300.0,
        },
        None,
    ),
    'no_recentring': ('smc_dob_dual', {'control.micro.recentre_s': 0.0}, None),
    'no_hysteresis_rate': (
        'smc_dob_dual',
        {'plant.piezo.hysteresis_alpha_per_v': 0.0},
        None,
    ),
}


@pytest.mark.parametrize('option', sorted(OPTIONS))
def test_every_option_gives_the_reference_commands(params, option, record_property):
    mode, overrides, plant = OPTIONS[option]
    reference, compiled, agreement = _replay(
        params, mode, overrides, plant, ticks=1600, duration_s=0.8
    )
    _check(reference, compiled, agreement, record_property)


@pytest.mark.parametrize('mode', ['smc_dob_dual', 'pid_dual'])
def test_saturated_commands_and_their_counts_agree(params, mode, record_property):
    """3 mm in 0.3 s: the macro lags by more than the piezo stroke, both outputs saturate."""
    reference, compiled, agreement = _replay(
        params, mode, ticks=1500, amplitudes_m=np.full(N, 3e-3), duration_s=0.3
    )
    _check(reference, compiled, agreement, record_property)
    diag = compiled.diagnostics()
    assert min(diag['micro_saturation_count']) > 0
    assert min(diag['macro_saturation_count']) > 0


def test_a_tip_force_step_agrees(params, record_property):
    """15 N on three tips from mid-run: the tip-aided estimate's offset interval is
    contradicted by the count and restarts, the force observer sees the force."""
    force = np.array([15.0, 0.0, -15.0, 0.0, 15.0, 0.0])
    reference, compiled, agreement = _replay(params, 'smc_dob_dual', ticks=3000, force_n=force)
    _check(reference, compiled, agreement, record_property)
    assert compiled.diagnostics()['force_estimate_n'][0] == pytest.approx(15.0, rel=0.2)


@pytest.mark.parametrize('mode', MODES)
def test_a_restart_from_the_acting_outputs_agrees(params, mode, record_property):
    reference, compiled, agreement = _replay(params, mode, ticks=2400, reset_at=1300)
    assert reference.ticks == compiled.ticks == 1100
    _check(reference, compiled, agreement, record_property)


@pytest.mark.parametrize('mode', MODES)
def test_a_reset_gives_the_reference_state(params, mode):
    """Defaults and given outputs: the first commands after a reset and the diagnostics."""
    reference, compiled = _pair(params, mode)
    rng = np.random.default_rng(3)
    macro = np.floor(rng.uniform(-1e-4, 1e-4, N) / 16.5e-9) * 16.5e-9
    tip = macro + rng.uniform(5e-6, 15e-6, N)
    for kwargs in (
        {},
        {'current_a': 0.05, 'voltage_v': 40.0},
        {
            'current_a': rng.uniform(-0.1, 0.1, N),
            'voltage_v': rng.uniform(10.0, 90.0, N),
            'macro_position_m': macro,
            'tip_position_m': tip,
        },
        {'macro_position_m': macro},
    ):
        reference.reset(**kwargs)
        compiled.reset(**kwargs)
        assert compiled.ticks == 0
        agreement = _diagnostics_agree(reference, compiled)
        for _ in range(3):
            args = (tip + 1e-7, np.full(N, 1e-5), macro, tip)
            agreement.add(reference.step(*args), compiled.step(*args))
        assert agreement.unequal == 0, f'{kwargs}: {agreement}'


@pytest.mark.parametrize('mode', MODES)
def test_step_one_equals_step_and_the_reference_for_one_limb(params, mode, record_property):
    """n == 1 (np.dot rounds as dgemv there): reference, ``step`` and ``step_one`` together."""
    reference, compiled, agreement = _replay(params, mode, ticks=2000, duration_s=1.0, n=1)
    _check(reference, compiled, agreement, record_property)
    one = make_limb_controller(params, 1, TS, mode)
    twin = make_limb_controller(params, 1, TS, mode)
    plant = DualStageLimbPlant.from_params(params, 1, TS, seed=2)
    r, rd = sigmoid_profile(50e-6, 0.8, TS, start_s=0.3, total_s=1.5)
    acting = (np.zeros(1), plant.applied_voltage_v)
    for k in range(r.shape[1]):
        macro, tip = plant.measure()
        current, voltage = one.step_one(float(r[0, k]), float(rd[0, k]), macro[0], tip[0])
        assert type(current) is float and type(voltage) is float
        commands = twin.step(r[:, k], rd[:, k], macro, tip)
        assert (current, voltage) == (commands[0][0], commands[1][0])
        plant.step(*acting)
        acting = commands
    assert one.diagnostics() == twin.diagnostics()


def test_step_one_refuses_more_than_one_limb(params):
    compiled = make_limb_controller(params, 2, TS, 'smc_dob_dual')
    with pytest.raises(ValueError, match='n == 1'):
        compiled.step_one(0.0, 0.0, 0.0, 0.0)
    assert compiled.ticks == 0


def test_inputs_other_than_float_arrays_are_converted_as_the_reference_does(params):
    reference, compiled = _pair(params, 'smc_dob_dual')
    columns = np.zeros((N, 3))
    columns[:, 0] = 1e-6
    agreement = Agreement()
    for args in (
        ([1e-6] * N, [0.0] * N, [0] * N, np.full(N, 1e-5)),  # lists, ints
        (columns[:, 0], columns[:, 1], columns[:, 2], columns[:, 0]),  # strided columns
        (1e-6, 0.0, np.zeros(N), np.full(N, 1e-5)),  # scalars broadcast
        (np.full(N, 1e-6, dtype=np.float32), np.zeros(N), np.zeros(N), np.full(N, 1e-5)),
    ):
        agreement.add(reference.step(*args), compiled.step(*args))
    assert agreement.unequal == 0, str(agreement)
    with pytest.raises(ValueError):
        compiled.step(np.zeros(N - 1), np.zeros(N), np.zeros(N), np.zeros(N))
    assert compiled.ticks == reference.ticks == 4


@pytest.mark.parametrize('alias', sorted(MODE_ALIASES))
def test_the_aliases_resolve_to_the_compiled_modes(params, alias):
    compiled = make_limb_controller(params, N, TS, alias)
    assert type(compiled) is CompiledLimbController
    assert compiled.mode == MODE_ALIASES[alias]
    assert compiled.dual == compiled.mode.endswith('_dual')
    assert compiled.uses_smc == compiled.mode.startswith('smc_')
    assert (compiled.n, compiled.period_s) == (N, TS)


def test_the_implementation_parameter_picks_the_class(params):
    without = {k: v for k, v in params.items() if k != 'core.implementation'}
    assert isinstance(make_limb_controller(without, 1, TS), LimbController)
    with pytest.raises(ValueError, match='turbo'):
        CompiledLimbController(make_limb_controller(params, 1, TS).cfg, 1, TS, 'turbo')


@pytest.mark.parametrize('mode', MODES)
def test_closed_loops_of_both_implementations_stay_together(params, mode, record_property):
    """Each implementation in its own loop (reference plant, same seed), 3000 ticks.

    Measured when written: bit-identical in every mode (tip, nut, commands; 0 values
    unequal). Asserted is only what survives a one-ulp difference flipping an encoder count
    or a tip-sensor rounding somewhere: tips within 2 nm, commands and RMS tracking error
    close; the measured agreement is recorded (``record_property``).
    """
    r, rd = sigmoid_profile(AMPLITUDES_M, 1.5, TS, start_s=0.5, total_s=3.0, n=N)
    results = []
    for implementation in ('reference', 'compiled'):
        p = {**params, 'core.implementation': implementation}
        controller = make_limb_controller(p, N, TS, mode)
        plant = DualStageLimbPlant.from_params(p, N, TS, seed=11)
        delay = p['control.transport_delay_samples']
        results.append(simulate(plant, controller, r, rd, TS, delay, evaluate_from_s=0.5))
    want, got = results
    agreement = Agreement()
    for name in ('tip_position_m', 'macro_position_m', 'current_a', 'voltage_v'):
        agreement.add(getattr(want, name), getattr(got, name))
    record_property('closed_loop', str(agreement))
    assert np.max(np.abs(want.tip_position_m - got.tip_position_m)) < 2e-9
    assert got.rms_error_m == pytest.approx(want.rms_error_m, rel=0.05, abs=0.2e-9)
    assert np.max(np.abs(want.current_a - got.current_a)) < 0.01  # A, of a 0.3 A limit
    assert np.max(np.abs(want.voltage_v - got.voltage_v)) < 2.0  # V, of 0-100 V
