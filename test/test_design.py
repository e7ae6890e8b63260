"""Gain design analysis (python-control) and the ``design`` verb."""

from __future__ import annotations

import argparse
import json
import math

import pytest
import yaml

from smc_stewart.commands.design import run as design_run
from smc_stewart.core.ball_screw import BallScrewParams
from smc_stewart.core.design import UnstableGains, analyse, check_stable
from smc_stewart.core.params import ConfigError, load_params

LOOPS = {
    'macro',
    'micro',
    'macro_observer',
    'micro_observer',
    'force_observer',
    'pid_macro',
    'pid_micro',
}


@pytest.fixture(scope='module')
def params():
    return load_params(('system', 'limb'))


@pytest.fixture(scope='module')
def report_1khz(params):
    return analyse(params, 1000.0)


def test_configured_gains_are_stable_at_1khz_with_one_sample_delay(report_1khz):
    assert set(report_1khz.loops) >= LOOPS
    assert report_1khz.stable
    for name, loop in report_1khz.loops.items():
        assert max(math.hypot(*p) for p in loop.poles) < 1.0, name


def test_main_loops_have_usable_margins(report_1khz):
    for name in ('macro', 'micro', 'pid_macro', 'pid_micro'):
        loop = report_1khz.loops[name]
        assert loop.phase_margin_deg > 30.0, name
        assert loop.gain_margin_db > 6.0, name


def test_pid_baseline_has_the_same_bandwidth_as_smc(report_1khz):
    for stage in ('macro', 'micro'):
        smc, pid = report_1khz.loops[stage], report_1khz.loops[f'pid_{stage}']
        assert pid.crossover_hz == pytest.approx(smc.crossover_hz, rel=0.02)


def test_perturbed_plants_stay_stable(report_1khz):
    perturbed = [n for n in report_1khz.loops if '_x' in n or n.endswith('presliding')]
    assert len(perturbed) == 6
    assert all(report_1khz.loops[n].stable for n in perturbed)


def test_json_has_the_contract_keys(report_1khz):
    doc = json.loads(json.dumps(report_1khz.to_json()))
    assert set(doc) == {'rate_hz', 'loops'}
    for loop in doc['loops'].values():
        assert set(loop) == {'stable', 'poles', 'gain_margin_db', 'phase_margin_deg'}
        assert all(len(p) == 2 for p in loop['poles'])


def test_gains_for_1khz_are_refused_at_100hz_naming_the_loop(params):
    with pytest.raises(UnstableGains, match='macro'):
        check_stable(params, 100.0)


def test_the_refusal_says_how_to_synthesize_gains_for_that_rate(params):
    with pytest.raises(UnstableGains) as info:
        check_stable(params, 250.0)
    message = str(info.value)
    assert 'unstable at rate_hz = 250: loop(s) ' in message
    assert '`smc-stewart design --rate 250 --synthesize --out FILE`' in message
    assert '`--params FILE`' in message


def test_thesis_10khz_gains_are_unstable_at_1khz(params):
    # C = 800, D = 2000, K = 25 (thesis Sec. 4.3), K read as K~ of (2.14): K = K~ m_N / K_N
    screw = BallScrewParams.from_params(params)
    thesis = dict(params)
    thesis['control.macro.c_per_s'] = 800.0
    thesis['control.macro.d_per_s'] = 2000.0
    thesis['control.macro.gain_k'] = 25.0 * screw.reflected_mass_kg / screw.force_constant_n_per_a
    report = analyse(thesis, 1000.0)
    assert not report.loops['macro'].stable


def test_non_positive_rate_is_refused(params):
    with pytest.raises(ConfigError, match='rate_hz'):
        analyse(params, 0.0)


def _args(**kw):
    base = {'rate': None, 'params': [], 'json': True, 'synthesize': False, 'out': None}
    base.update(kw)
    return argparse.Namespace(**base)


def test_design_verb_prints_one_json_document(capsys):
    code = design_run(_args())
    out = capsys.readouterr().out
    doc = json.loads(out)
    assert code == 0
    assert doc['rate_hz'] == 1000.0
    assert set(doc['loops']) >= LOOPS


def test_design_verb_exits_1_when_unstable(capsys):
    assert design_run(_args(rate=100.0, json=False)) == 1
    assert 'UNSTABLE' in capsys.readouterr().out


def test_design_verb_exits_2_on_bad_params(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    control:\n      macro:\n        gain_k: -1.0\n')
    assert design_run(_args(params=[str(bad)])) == 2
    assert 'control.macro.gain_k' in capsys.readouterr().err


def test_synthesize_writes_a_parameter_file_that_loads_and_is_accepted(tmp_path, capsys):
    out = tmp_path / 'gains_250hz.yaml'
    code = design_run(_args(rate=250.0, synthesize=True, out=str(out)))
    doc = json.loads(capsys.readouterr().out)
    assert code == 0
    # the design contract plus the file written
    assert set(doc) == {'rate_hz', 'loops', 'synthesized'}
    assert doc['synthesized'] == str(out) and doc['rate_hz'] == 250.0
    assert set(doc['loops']) >= LOOPS and all(loop['stable'] for loop in doc['loops'].values())
    text = out.read_text()
    assert text.startswith('# Gains for rate_hz = 250 ')
    assert f'`smc-stewart design --rate 250 --synthesize --out {out}`' in text
    assert '/**:\n  ros__parameters:\n    rate_hz: 250.0\n' in text
    params = load_params(('system', 'limb'), [out])
    assert params['rate_hz'] == 250.0
    assert check_stable(params, params['rate_hz']).stable
    # the default gains are refused at 250 Hz, the written ones are not
    with pytest.raises(UnstableGains):
        check_stable(load_params(('system', 'limb')), 250.0)


def test_synthesize_report_is_what_design_params_file_reports(tmp_path, capsys):
    out = tmp_path / 'gains.yaml'
    assert design_run(_args(rate=500.0, synthesize=True, out=str(out))) == 0
    synthesized = json.loads(capsys.readouterr().out)
    assert design_run(_args(params=[str(out)])) == 0
    again = json.loads(capsys.readouterr().out)
    assert synthesized['loops'] == again['loops'] and again['rate_hz'] == 500.0


def test_synthesize_without_out_prints_only_the_file_on_stdout(capsys):
    code = design_run(_args(rate=2000.0, synthesize=True, json=False))
    captured = capsys.readouterr()
    assert code == 0
    doc = yaml.safe_load(captured.out)
    assert doc['/**']['ros__parameters']['rate_hz'] == 2000.0
    assert 'all loops stable' in captured.err and 'written to stdout' in captured.err


def test_synthesize_takes_the_rate_of_the_parameters_by_default(tmp_path, capsys):
    rate = tmp_path / 'rate.yaml'
    rate.write_text('/**:\n  ros__parameters:\n    rate_hz: 400.0\n')
    out = tmp_path / 'gains.yaml'
    assert design_run(_args(params=[str(rate)], synthesize=True, out=str(out))) == 0
    assert json.loads(capsys.readouterr().out)['rate_hz'] == 400.0
    assert f'--params {rate} --out {out}' in out.read_text()


def test_synthesize_refuses_a_bad_rate_and_out_needs_synthesize(tmp_path, capsys):
    out = tmp_path / 'gains.yaml'
    assert design_run(_args(rate=0.0, synthesize=True, out=str(out))) == 2
    assert 'rate_hz' in capsys.readouterr().err and not out.exists()
    assert design_run(_args(out=str(out))) == 2
    assert '--out needs --synthesize' in capsys.readouterr().err
    assert design_run(_args(synthesize=True, out=str(tmp_path / 'no' / 'such' / 'dir.yaml'))) == 2
    assert 'cannot write' in capsys.readouterr().err


def test_a_stable_verdict_is_remembered_and_an_unstable_one_never(tmp_path, monkeypatch):
    from smc_stewart.core import design

    monkeypatch.setenv(design.STABLE_VERDICTS_ENV, str(tmp_path))
    params = load_params(('system', 'limb'))
    marker = design.stable_verdict_path(params, 1000.0)
    assert marker.parent == tmp_path / 'stable_gains' and not marker.exists()
    design.require_stable(params, 1000.0)
    assert marker.is_file()

    def analysed(*args):  # a remembered verdict is not analysed again
        raise AssertionError('analysed again')

    monkeypatch.setattr(design, 'check_stable', analysed)
    design.require_stable(params, 1000.0)
    # Other loops or another rate are another key, analysed (here: refused by the stub).
    other = {**params, 'control.macro_observer.gain_k': 401.0}
    assert design.stable_verdict_path(other, 1000.0) != marker
    with pytest.raises(AssertionError, match='analysed again'):
        design.require_stable(params, 2000.0)
    monkeypatch.undo()
    monkeypatch.setenv(design.STABLE_VERDICTS_ENV, str(tmp_path))
    for _ in range(2):  # unstable: refused every time, nothing remembered
        with pytest.raises(UnstableGains):
            design.require_stable(params, 250.0)
    assert sorted(p.name for p in marker.parent.iterdir()) == [marker.name]
