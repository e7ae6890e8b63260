"""The umbrella command: every contract verb is present, ROS args are split off."""

import subprocess
import sys

import pytest

from smc_stewart import cli

# ARCHITECTURE.md section 3 (plus the verbs the issues add).
CONTRACT_VERBS = [
    'launch', 'send-pose', 'record', 'play', 'info', 'plot', 'demo', 'bench',
    'ik', 'fk', 'design', 'verify-kinematics', 'export', 'bag',
]  # fmt: skip


def _run(*args):
    return subprocess.run(
        [sys.executable, '-m', 'smc_stewart.cli', *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_help_lists_every_contract_verb():
    done = _run('--help')
    assert done.returncode == 0, done.stderr
    for verb in CONTRACT_VERBS:
        assert verb in done.stdout, verb


def test_every_contract_verb_has_a_parser():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == 'verb')
    assert set(CONTRACT_VERBS) <= set(sub.choices)


def test_no_verb_prints_usage_and_fails():
    done = _run()
    assert done.returncode == 2
    assert 'usage' in done.stderr.lower()


def test_unknown_verb_is_refused():
    done = _run('frobnicate')
    assert done.returncode == 2
    assert 'invalid choice' in done.stderr


@pytest.mark.parametrize(
    ('argv', 'app', 'ros'),
    [
        (['ik', '0', '0', '0.3'], ['ik', '0', '0', '0.3'], []),
        (
            ['launch', '--ros-args', '-p', 'rate_hz:=500.0', '--', '--composed'],
            ['launch', '--composed'],
            ['--ros-args', '-p', 'rate_hz:=500.0', '--'],
        ),
        (
            ['demo', '--ros-args', '--log-level', 'warn'],
            ['demo'],
            ['--ros-args', '--log-level', 'warn'],
        ),
    ],
)
def test_split_ros_args(argv, app, ros):
    assert cli.split_ros_args(argv) == (app, ros)
