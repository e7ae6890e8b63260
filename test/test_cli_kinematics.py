"""The ``ik`` and ``fk`` verbs, run as the real command in a subprocess, and the pose grammar
they share with ``send-pose`` (:mod:`smc_stewart.core.pose_args`), parsed without ROS."""

import json
import subprocess
import sys

import numpy as np
import pytest

from smc_stewart import cli
from smc_stewart.core.geometry import PlatformGeometry
from smc_stewart.core.pose_args import PoseArgumentError, pose_from_args
from smc_stewart.nodes import send_pose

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
        (('ik', '0', '0', '0.3', '0', '0'), 'expected 3 angles after X Y Z (ROLL PITCH YAW)'),
        (('ik', '0', '0', '0.3', '--zyz'), '--zyz needs the three angles PHI THETA PSI'),
        (('ik', '0', '0', '0.3', '0', '0', '0', '--quat', '0', '0', '0', '1'), 'not both'),
        (('ik', '0', '0', '0.3', '0', '0', '0', '--params', '/nonexistent.yaml'), 'cannot read'),
    ],
)
def test_ik_invalid_input_exits_2_with_a_message(args, match):
    done = _run(*args)
    assert done.returncode == 2
    assert match in done.stderr
    assert done.stdout == ''


@pytest.mark.parametrize('verb', ['ik', 'send-pose'])
@pytest.mark.parametrize(
    ('pose', 'message'),
    [
        (('0', 'inf', '0.3'), 'Y = inf: must be a finite number'),
        (('nan', '0', '0.3', '0', '0', '0'), 'X = nan: must be a finite number'),
        (('0', '0', '1e400'), 'Z = 1e400: must be a finite number'),
        (('0', '0', '0.3', '0', '-inf', '0'), 'PITCH = -inf: must be a finite number'),
        (('0', '0', '0.3', 'abc', '0', '0'), 'ROLL = abc: must be a finite number'),
        (('0', '0', '0.3', '0', '0', 'x', '--zyz'), 'PSI = x: must be a finite number'),
        (('0', '0', '0.3', '--quat', '0', '0', 'nan', '1'), 'QZ = nan: must be a finite number'),
    ],
)
def test_a_non_finite_or_non_numeric_pose_value_is_refused_naming_it(verb, pose, message, capsys):
    """Exit 2 with the argument and its value; send-pose refuses before any ROS contact."""
    assert cli.main([verb, *pose]) == 2
    out, err = capsys.readouterr()
    assert message in err and out == ''


@pytest.mark.parametrize('verb', ['ik', 'send-pose'])
def test_the_reported_inf_is_one_line_without_traceback(verb):
    done = _run(verb, '0', 'inf', '0.3')
    assert done.returncode == 2
    assert done.stderr.strip().endswith('Y = inf: must be a finite number')
    assert len(done.stderr.strip().splitlines()) == 1 and done.stdout == ''


def _parse(verb: str, *pose: str):
    return cli.build_parser().parse_args([verb, *pose])


# Every form of the usage line X Y Z [ROLL PITCH YAW] [--quat ...] [--zyz].
POSE_FORMS = [
    ('0', '0', '0.3'),
    ('1e-4', '-2e-5', '0.3', '0.01', '-0.02', '0.005'),
    ('-1e-3', '0', '0.3', '0.002', '0.001', '-0.003', '--zyz'),
    ('0', '0', '0.3', '--quat', '0', '0', '0.0087', '0.99996'),
]


@pytest.mark.parametrize('pose', POSE_FORMS, ids=['xyz', 'rpy', 'zyz', 'quat'])
def test_ik_and_send_pose_read_every_pose_form_the_same(pose):
    by_ik = pose_from_args(_parse('ik', *pose))
    by_send = pose_from_args(_parse('send-pose', *pose))
    assert by_ik.orientation == by_send.orientation
    np.testing.assert_array_equal(by_ik.position_m, by_send.position_m)
    np.testing.assert_array_equal(by_ik.values, by_send.values)
    # What send-pose would publish is the orientation ik computes the lengths of.
    position, quaternion = send_pose.quaternion_of(_parse('send-pose', *pose))
    np.testing.assert_array_equal(position, [float(v) for v in pose[:3]])
    if by_ik.orientation != 'quat':
        pose_ik = by_ik.pose()
        np.testing.assert_allclose(quaternion, pose_ik.quaternion_xyzw, rtol=0, atol=1e-15)


def test_ik_of_x_y_z_alone_is_home_orientation():
    done = _run('ik', '0', '0', '0.3', '--json')
    assert done.returncode == 0, done.stderr
    np.testing.assert_allclose(_json(done)['lengths_m'], HOME_LENGTH_M, rtol=1e-15)


@pytest.mark.parametrize('verb', ['ik', 'send-pose'])
def test_usage_advertises_one_pose_and_more_numbers_are_refused(verb):
    verbs = next(a for a in cli.build_parser()._actions if a.dest == 'verb')
    usage = verbs.choices[verb].format_usage()
    assert ' '.join(usage.split()).endswith('X Y Z [ROLL PITCH YAW]')
    assert '...' not in usage
    with pytest.raises(PoseArgumentError, match='expected 3 angles after X Y Z .* got 9'):
        pose_from_args(_parse(verb, *['0', '0', '0.3', '0', '0', '0'] * 2))


def test_help_of_both_pose_verbs_shows_units_and_defaults():
    for verb in ('ik', 'send-pose'):
        text = ' '.join(_run(verb, '--help').stdout.split())
        assert 'position x in frame base (m)' in text
        assert 'REP-103 roll, pitch, yaw (rad)' in text
        assert '(default: None)' not in text and '(default: False)' not in text
    text = ' '.join(_run('send-pose', '--help').stdout.split())
    assert 'its verdict (default: 10.0)' in text
    assert 'frame_id of the setpoint (default: base)' in text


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
