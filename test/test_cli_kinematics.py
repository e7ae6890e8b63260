"""The ``ik`` and ``fk`` verbs, run as the real command in a subprocess."""

import json
import subprocess
import sys

import numpy as np
import pytest

from smc_stewart.core.geometry import PlatformGeometry

HOME_LENGTH_M = float(PlatformGeometry.default().home_lengths_m[0])


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, '-m', 'smc_stewart.cli', *args],
        capture_output=True,
        text=True,
        timeout=60,
    )


def _json(done: subprocess.CompletedProcess) -> dict:
    return json.loads(done.stdout)  # exactly one JSON document on stdout


def test_ik_of_home_prints_the_contract_keys():
    done = _run('ik', '0', '0', '0.3', '0', '0', '0', '--json')
    assert done.returncode == 0, done.stderr
    doc = _json(done)
    assert set(doc) == {'lengths_m', 'elongations_m', 'reachable', 'reason'}
    np.testing.assert_allclose(doc['lengths_m'], HOME_LENGTH_M, rtol=1e-15)
    np.testing.assert_allclose(doc['elongations_m'], 0.0, atol=1e-16)
    assert doc['reachable'] is True and doc['reason'] == ''
    assert done.stderr == ''


def test_ik_accepts_negative_numbers_including_exponents():
    plain = _json(_run('ik', '0', '0', '0.3', '-0.01', '0', '0', '--json'))
    exponent = _json(_run('ik', '-1e-3', '0', '0.3', '-1.0e-2', '0', '0', '--json'))
    assert plain['reachable'] and exponent['reachable']
    assert plain['lengths_m'] != exponent['lengths_m']


def test_ik_of_an_unreachable_pose_exits_non_zero_with_the_reason():
    done = _run('ik', '0.05', '0', '0.3', '0', '0', '0', '--json')
    assert done.returncode == 1
    doc = _json(done)
    assert doc['reachable'] is False
    assert 'limb 5 elongation' in doc['reason']
    assert 'pose unreachable: limb 5 elongation' in done.stderr


def test_ik_quaternion_and_zyz_forms_agree_with_rpy():
    yaw = 0.02
    by_rpy = _json(_run('ik', '0.001', '0', '0.3', '0', '0', str(yaw), '--json'))
    q = ['0', '0', str(np.sin(yaw / 2)), str(np.cos(yaw / 2))]
    by_quat = _json(_run('ik', '0.001', '0', '0.3', '--quat', *q, '--json'))
    by_zyz = _json(_run('ik', '0.001', '0', '0.3', str(yaw), '0', '0', '--zyz', '--json'))
    np.testing.assert_allclose(by_quat['lengths_m'], by_rpy['lengths_m'], rtol=1e-14)
    np.testing.assert_allclose(by_zyz['lengths_m'], by_rpy['lengths_m'], rtol=1e-14)


@pytest.mark.parametrize(
    ('args', 'match'),
    [
        (('ik', '0', '0', '0.3', '--quat', '0', '0', '0', '2'), 'has norm 2'),
        (('ik', '0', '0', '0.3', '0', '0'), 'expected 3 angles after X Y Z, got 2'),
        (('ik', '0', '0', '0.3', '0', '0', '0', '--quat', '0', '0', '0', '1'), 'not both'),
        (('ik', '0', '0', '0.3', '0', '0', '0', '--params', '/nonexistent.yaml'), 'cannot read'),
    ],
)
def test_ik_invalid_input_exits_2_with_a_message(args, match):
    done = _run(*args)
    assert done.returncode == 2
    assert match in done.stderr
    assert done.stdout == ''


def test_ik_of_a_nan_pose_still_prints_valid_json():
    done = _run('ik', '0', '0', 'nan', '0', '0', '0', '--json')
    assert done.returncode == 1
    doc = _json(done)
    assert doc['reachable'] is False and doc['lengths_m'] == [None] * 6
    assert 'not finite' in doc['reason']


def test_ik_params_file_overrides_the_stroke(tmp_path):
    override = tmp_path / 'long_stroke.yaml'
    override.write_text('/**:\n  ros__parameters:\n    limits:\n      ball_screw_stroke_m: 0.1\n')
    done = _run('ik', '0.05', '0', '0.3', '0', '0', '0', '--json', '--params', str(override))
    assert done.returncode == 0, done.stderr
    assert _json(done)['reachable'] is True


def test_fk_inverts_ik_through_the_command_line():
    ik = _json(_run('ik', '0.002', '-0.001', '0.301', '0.01', '-0.02', '0.005', '--json'))
    done = _run('fk', *[repr(v) for v in ik['lengths_m']], '--json')
    assert done.returncode == 0, done.stderr
    doc = _json(done)
    assert set(doc) == {'position_m', 'quaternion_xyzw', 'rpy_rad', 'iterations'}
    np.testing.assert_allclose(doc['position_m'], [0.002, -0.001, 0.301], atol=1e-12)
    np.testing.assert_allclose(doc['rpy_rad'], [0.01, -0.02, 0.005], atol=1e-12)
    assert 1 <= doc['iterations'] <= 6
    assert abs(np.linalg.norm(doc['quaternion_xyzw']) - 1) < 1e-15


def test_fk_human_readable_output():
    done = _run('fk', *[repr(HOME_LENGTH_M)] * 6)
    assert done.returncode == 0
    assert 'position_m (x y z):' in done.stdout and '0.300000000' in done.stdout


@pytest.mark.parametrize(
    ('lengths', 'code', 'match'),
    [
        (['0.05', '0.5', '0.05', '0.5', '0.05', '0.5'], 1, 'fk: forward kinematics'),
        (['0.3'] * 5 + ['-0.3'], 2, 'must be finite and positive'),
    ],
)
def test_fk_failures_exit_non_zero_with_the_reason(lengths, code, match):
    done = _run('fk', *lengths, '--json')
    assert done.returncode == code
    assert match in done.stderr
    assert done.stdout == ''
