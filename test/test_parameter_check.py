"""An unknown parameter key is refused (file, line, nearest key) by every node and verb, and
a verb that starts the graph checks every value in its own process before anything starts."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from smc_stewart.commands.graph import STATUS_STALE_MIN_S, StatusBoard
from smc_stewart.core import parameter_check as pc
from smc_stewart.core.params import ConfigError, config_dir, load_params
from smc_stewart.launcher import check_graph_params

CONFIG = config_dir()
DEFAULT_FILES = sorted(CONFIG.glob('*.yaml'))
SHIPPED_FILES = DEFAULT_FILES + sorted((CONFIG / 'presets').glob('*.yaml'))


def _first_leaf(path: Path) -> tuple[str, int, str]:
    """The first parameter of a shipped file whose last name part can be misspelt: its
    dotted name, its line and that line's text."""
    root = yaml.compose(path.read_text())
    params = next(v for k, v in root.value[0][1].value if k.value == 'ros__parameters')
    stack = [('', params)]
    while stack:
        prefix, node = stack.pop(0)
        for key_node, value in node.value:
            name = prefix + key_node.value
            if isinstance(value, yaml.MappingNode):
                stack.append((name + '.', value))
            elif len(key_node.value) >= 5:
                line = key_node.start_mark.line
                return name, line + 1, path.read_text().splitlines()[line]
    raise AssertionError(f'{path}: no parameter to misspell')


def _misspell(word: str) -> str:
    """Two neighbouring letters swapped (gain_k -> gian_k), as a typist would."""
    i = 1 if word[1] != word[2] else 2
    return word[:i] + word[i + 1] + word[i] + word[i + 2 :]


def _typo_copy(path: Path, out_dir: Path) -> tuple[Path, str, str, int]:
    """A copy of shipped file ``path`` with one key misspelt: (copy, typo, key, line)."""
    key, line, text = _first_leaf(path)
    leaf = key.rsplit('.', 1)[-1]
    typo_leaf = _misspell(leaf)
    lines = path.read_text().splitlines()
    lines[line - 1] = text.replace(f'{leaf}:', f'{typo_leaf}:', 1)
    copy = out_dir / f'typo_{path.stem}.yaml'
    copy.write_text('\n'.join(lines) + '\n')
    return copy, key[: len(key) - len(leaf)] + typo_leaf, key, line


@pytest.mark.parametrize('path', SHIPPED_FILES, ids=lambda p: p.relative_to(CONFIG).as_posix())
def test_every_shipped_file_has_only_declared_keys(path):
    pc.check_param_files([path])


@pytest.mark.parametrize('path', DEFAULT_FILES, ids=lambda p: p.name)
def test_a_typo_in_each_config_file_is_refused_naming_file_line_and_the_key_meant(path, tmp_path):
    copy, typo, key, line = _typo_copy(path, tmp_path)
    assert typo not in pc.graph_parameter_names()
    with pytest.raises(ConfigError) as err:
        pc.check_param_files([copy])
    assert str(err.value) == f"{copy}:{line}: unknown parameter '{typo}' (did you mean '{key}'?)"


def _write(tmp_path, text, name='p.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_key_without_its_section_is_shown_with_its_full_name(tmp_path):
    path = _write(tmp_path, '/**:\n  ros__parameters:\n    min_duraton_s: 0.1\n')
    (unknown,) = pc.unknown_in_file(path)
    assert unknown.source == f'{path}:3'
    assert unknown.suggestion == 'trajectory.min_duration_s'


def test_a_node_section_is_checked_against_that_node(tmp_path):
    text = 'ros__parameters:\n    watchdog:\n      stale_limit_periods: 5\n'
    bridge = _write(tmp_path, f'bridge:\n  {text}', 'bridge.yaml')
    pc.check_param_files([bridge])
    trajectory = _write(tmp_path, f'trajectory:\n  {text}', 'trajectory.yaml')
    (unknown,) = pc.unknown_in_file(trajectory)
    assert unknown.key == 'watchdog.stale_limit_periods'
    assert unknown.source == f'{trajectory}:4'
    limb = _write(tmp_path, 'limb_controller_3:\n  ros__parameters:\n    mode: pid\n', 'l.yaml')
    pc.check_param_files([limb])


def test_a_section_named_after_no_node_is_refused_with_the_node_meant(tmp_path):
    path = _write(tmp_path, 'limb_controler_3:\n  ros__parameters:\n    mode: pid\n')
    with pytest.raises(ConfigError, match=r":1: unknown node 'limb_controler_3' \(did you "
                       r"mean 'limb_controller_3'\?\)"):  # fmt: skip
        pc.check_param_files([path])


def test_rclpy_parameters_are_declared_on_every_node(tmp_path):
    path = _write(
        tmp_path,
        'bridge:\n  ros__parameters:\n    use_sim_time: true\n'
        '    qos_overrides:\n      /clock:\n        publisher:\n          depth: 5\n',
    )
    pc.check_param_files([path])


def test_every_unknown_key_is_listed_at_once(tmp_path):
    path = _write(tmp_path, '/**:\n  ros__parameters:\n    rate_hx: 1.0\n    sim:\n      sed: 1\n')
    with pytest.raises(ConfigError) as err:
        pc.check_param_files([path])
    text = str(err.value)
    assert text.startswith('2 unknown parameters:')
    assert f"{path}:3: unknown parameter 'rate_hx' (did you mean 'rate_hz'?)" in text
    assert f"{path}:5: unknown parameter 'sim.sed' (did you mean 'sim.seed'?)" in text


def test_load_params_refuses_an_override_file_with_an_unknown_key(tmp_path):
    path = _write(tmp_path, '/**:\n  ros__parameters:\n    rate_hx: 500.0\n')
    with pytest.raises(ConfigError, match='rate_hx'):
        load_params(['system'], [path])


def test_params_files_of_a_ros_command_line():
    argv = ['prog', '--params-file', 'no', '--ros-args', '--params-file', 'a.yaml', '-p',
            'x:=1', '--params-file', 'b.yaml', '--', '--params-file', 'c.yaml']  # fmt: skip
    assert pc.params_files_in_ros_args(argv) == ['a.yaml', 'b.yaml']


def test_node_kinds():
    assert pc.node_kind('limb_controller_4') == 'limb_controller'
    assert pc.node_kind('/bridge') == 'bridge'
    assert pc.node_kind('limb_controller_x') is None


# ---- the whole graph's values, checked in the verb's process -----------------------------


def test_the_shipped_graph_passes_every_node_check():
    check_graph_params([], lockstep=True)
    check_graph_params([CONFIG / 'presets' / 'separate_processes.yaml'], backend='canopen')


def test_a_bad_value_is_refused_naming_the_node_key_and_value(tmp_path):
    path = _write(
        tmp_path, '/**:\n  ros__parameters:\n    control:\n      macro_observer:\n'
        '        gain_k: "fast"\n',
    )  # fmt: skip
    with pytest.raises(ConfigError) as err:
        check_graph_params([path])
    assert str(err.value) == (
        "limb_controller_1: parameter 'control.macro_observer.gain_k' = 'fast': must be a number"
    )


def test_a_value_for_one_limb_is_checked_for_that_limb(tmp_path):
    path = _write(tmp_path, 'limb_controller_5:\n  ros__parameters:\n    mode: fastest\n')
    with pytest.raises(ConfigError, match=r"^limb_controller_5: parameter 'mode' = 'fastest'"):
        check_graph_params([path])


def test_the_bridge_back_end_and_its_overrides_are_checked(tmp_path):
    with pytest.raises(ConfigError, match="^bridge: parameter 'sim.seed'"):
        check_graph_params([], bridge_params=['sim.seed:=-1'])
    with pytest.raises(ConfigError, match="unknown parameter 'sim.sed'"):
        check_graph_params([], bridge_params=['sim.sed:=1'])
    path = _write(tmp_path, '/**:\n  ros__parameters:\n    canopen:\n      drives:\n'
                  '        node_ids: [1, 1, 3, 4, 5, 6]\n')  # fmt: skip
    with pytest.raises(ConfigError, match='^bridge: .*node_ids'):
        check_graph_params([path], backend='canopen')


# ---- the status line of `launch` ---------------------------------------------------------


def _board(now_s=100.0, **bridge):
    board = StatusBoard()
    board.update('bridge', 0, 'running', {'state': 'running', 'tick': '5', **bridge}, now_s)
    for limb in range(1, 7):
        board.update(f'limb_controller_{limb}', 0, 'running', {}, now_s)
    return board


def test_status_line_counts_only_controllers_that_report():
    board = _board()
    assert 'controllers running 6/6 |' in board.line(100.5) + ' |'
    board.update('limb_controller_1', 0, 'running', {}, 100.0 + 2 * STATUS_STALE_MIN_S)
    line = board.line(100.0 + 2 * STATUS_STALE_MIN_S)
    assert 'controllers running 1/6 (2: silent for 6 s' in line


def test_status_line_waits_for_the_configured_reporting_period(tmp_path):
    assert StatusBoard.for_params([]).stale_after_s == STATUS_STALE_MIN_S  # 1 s reports
    slow = _write(tmp_path, '/**:\n  ros__parameters:\n    diagnostics_period_s: 5.0\n')
    board = StatusBoard.for_params([slow])
    assert board.stale_after_s == 15.0
    board.update('limb_controller_1', 0, 'running', {}, 100.0)
    assert '1: silent' not in board.line(110.0)
    assert '1: silent for 16 s' in board.line(116.0)


def test_status_line_says_the_limbs_are_held_and_why():
    board = _board()
    board.update('bridge', 2, 'SAFE HOLD: limb 3 stale', {'state': 'holding', 'tick': '9'}, 101.0)
    board.update('limb_controller_2', 1, 'reference stream late', {}, 101.0)
    line = board.line(101.0)
    assert line.startswith('bridge ERROR SAFE HOLD: limb 3 stale tick 9 | ')
    assert (
        'controllers running 5/6 (2: WARN reference stream late), limbs held by the bridge' in line
    )


# ---- the verbs and a node, as processes --------------------------------------------------


def _cli(*args, env=None, timeout=120):
    return subprocess.run(
        [sys.executable, '-m', 'smc_stewart.cli', *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )


@pytest.fixture
def typo_files(tmp_path):
    """A copy of every default file with one key misspelt, and the line each refusal says."""
    made = [_typo_copy(path, tmp_path) for path in DEFAULT_FILES]
    expected = [
        f"{c}:{line}: unknown parameter '{t}' (did you mean '{k}'?)" for c, t, k, line in made
    ]
    return [str(copy) for copy, *_ in made], expected


@pytest.mark.parametrize('verb', ['launch', 'demo'])
def test_launch_and_demo_refuse_a_typo_in_each_file_before_anything_starts(
    verb, typo_files, tmp_path, ros_domain
):
    files, expected = typo_files
    extra = ['--out', str(tmp_path / 'demo')] if verb == 'demo' else ['--duration', '5']
    done = _cli(verb, *[a for f in files for a in ('--params', f)], *extra)
    assert done.returncode == 2, done.stderr
    assert f'{len(files)} unknown parameters:' in done.stderr
    for line in expected:
        assert line in done.stderr
    assert 'started' not in done.stderr  # no process of the graph was started


def test_launch_refuses_a_bad_value_before_anything_starts(tmp_path, ros_domain):
    path = _write(tmp_path, '/**:\n  ros__parameters:\n    watchdog:\n'
                  '      stale_limit_periods: -3\n')  # fmt: skip
    done = _cli('launch', '--params', str(path), '--duration', '5', timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "launch: bridge: parameter 'watchdog.stale_limit_periods' = -3: must be >= 1"
    )


def test_a_node_refuses_typos_in_its_files_and_in_its_p_overrides(typo_files, ros_processes):
    files, expected = typo_files
    args = [a for f in files for a in ('--params-file', f)]
    bridge = ros_processes.python('-m', 'smc_stewart.nodes.bridge', '--ros-args', *args,
                                  name='bridge')  # fmt: skip
    trajectory = ros_processes.python(
        '-m', 'smc_stewart.nodes.trajectory', '--ros-args', '-p', 'rate_hz:=500.0',
        '-p', 'diagnostics_perod_s:=2.0', name='trajectory',
    )  # fmt: skip
    assert bridge.wait(60) == 2, bridge.stderr()
    for line in expected:
        assert line in bridge.stderr()
    assert trajectory.wait(60) == 2, trajectory.stderr()
    assert (
        "--ros-args -p: unknown parameter 'diagnostics_perod_s' (did you mean "
        "'diagnostics_period_s'?)"
    ) in trajectory.stderr()


@pytest.mark.parametrize('verb', ['launch', 'demo'])
def test_a_node_that_fails_at_start_stops_the_verb_with_its_own_error(verb, tmp_path, ros_domain):
    # A setting only the node process reads: the verb's own check cannot see it.
    env = {'SMC_STEWART_EXECUTOR': 'no_such_executor'}
    extra = ['--out', str(tmp_path / 'demo')] if verb == 'demo' else ['--duration', '60']
    done = _cli(verb, *extra, env=env, timeout=90)
    assert done.returncode == 1, done.stderr
    assert 'graph exited with code 2' in done.stderr
    # launch without --log-dir: the node's output is on the terminal; demo: quoted from its log
    assert "error: SMC_STEWART_EXECUTOR='no_such_executor'" in done.stderr
    if verb == 'demo':
        assert "graph: error: SMC_STEWART_EXECUTOR='no_such_executor'" in done.stderr


@pytest.mark.parametrize(
    ('module', 'kind'),
    [('recorder', 'recorder'), ('player', 'player'), ('limb_controller', 'limb_controller')],
)
def test_what_a_node_declares_in_code_is_in_the_registry(module, kind):
    import ast

    import smc_stewart.nodes

    source = Path(smc_stewart.nodes.__file__).parent / f'{module}.py'
    declared = set()
    for node in ast.walk(ast.parse(source.read_text())):
        call = isinstance(node, ast.Call) and getattr(node.func, 'attr', '') == 'declare_parameter'
        if call and node.args and isinstance(node.args[0], ast.Constant):
            declared.add(node.args[0].value)
        targets = [t.id for t in getattr(node, 'targets', []) if isinstance(t, ast.Name)]
        if 'extra' in targets and isinstance(getattr(node.value, 'body', None), ast.Dict):
            declared |= {k.value for k in node.value.body.keys}  # declare_params' extra_defaults
    assert declared, source
    assert declared <= pc.node_parameter_names(kind)
