"""The umbrella command: every contract verb is present, ROS args are split off."""

import argparse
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


def _every_parser(parser=None, name='smc-stewart'):
    """(name, parser) of the umbrella command and of every verb and sub-verb."""
    parser = parser or cli.build_parser()
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for verb, sub in action.choices.items():
                yield from _every_parser(sub, f'{name} {verb}')


def test_every_verbs_help_shows_real_defaults_only():
    shown = 0
    for name, parser in _every_parser():
        text = ' '.join(parser.format_help().split())
        for empty in ('(default: None)', '(default: False)', '(default: [])'):
            assert empty not in text, (name, empty)
        shown += text.count('(default: ')
        for action in parser._actions:  # a number or a word as default: it is shown
            default = action.default
            if (
                action.option_strings
                and isinstance(default, (int, float, str))
                and not isinstance(default, bool)
                and default != argparse.SUPPRESS
                and 'default' not in (action.help or '').lower()  # the help says it itself
            ):
                assert f'(default: {default})' in text, (name, action.option_strings)
    assert shown > 10


def test_help_of_a_verb_shows_an_option_default_without_a_help_text():
    text = ' '.join(_run('play', '--help').stdout.split())
    assert '--rate R (default: 1.0)' in text


def test_mode_help_says_which_names_are_one_mode():
    from smc_stewart.core.dual_stage import MODE_ALIASES, MODE_NAMES, mode_help

    text = mode_help()
    assert 'dual_stage (= smc_dob_dual)' in text
    for alias, mode in MODE_ALIASES.items():
        assert f'{alias} (= {mode})' in text
    assert all(name in text for name in MODE_NAMES)


def test_cli_deployment_composed_is_the_default_and_separate_is_one_process_per_node():
    from smc_stewart.commands.graph import deployment

    parser = cli.build_parser()
    for words, expected in (
        ([], (True, None)),
        (['--composed'], (True, None)),
        (['--composed', '--intra-process', 'off'], (True, False)),
        (['--separate'], (False, None)),
    ):
        assert deployment(parser.parse_args(['launch', *words])) == expected, words
    with pytest.raises(SystemExit):
        deployment(parser.parse_args(['launch', '--separate', '--intra-process', 'on']))
    with pytest.raises(SystemExit):  # argparse: not both
        parser.parse_args(['launch', '--separate', '--composed'])
