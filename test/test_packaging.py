"""The ament_python package: metadata, executables, config files, and a real colcon build."""

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from smc_stewart.core.params import load_param_file

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = 'smc_stewart'
# ARCHITECTURE.md section 3: ros2 run smc_stewart <exe>
ROS_EXECUTABLES = [
    'trajectory',
    'limb_controller',
    'bridge',
    'composed',
    'recorder',
    'player',
    'send_pose',
]
REQUIRED_DEPENDS = {
    'rclpy',
    'std_msgs',
    'geometry_msgs',
    'sensor_msgs',
    'diagnostic_msgs',
    'visualization_msgs',
    'python3-numpy',
}


def _console_scripts() -> dict[str, str]:
    from importlib.metadata import distribution

    eps = distribution(PACKAGE).entry_points
    return {ep.name: ep.value for ep in eps if ep.group == 'console_scripts'}


def test_package_xml_is_format_3_with_real_dependencies():
    root = ET.parse(ROOT / 'package.xml').getroot()
    assert root.tag == 'package'
    assert root.get('format') == '3'
    assert root.findtext('name') == PACKAGE
    depends = {e.text for e in root if e.tag in ('depend', 'exec_depend')}
    assert depends >= REQUIRED_DEPENDS, REQUIRED_DEPENDS - depends
    assert root.find('export/build_type').text == 'ament_python'


def test_setup_cfg_installs_scripts_where_ros2_run_looks():
    text = (ROOT / 'setup.cfg').read_text()
    assert 'script_dir=$base/lib/smc_stewart' in text.replace(' ', '')
    assert 'install_scripts=$base/lib/smc_stewart' in text.replace(' ', '')


def test_every_ros_executable_and_the_cli_are_entry_points():
    scripts = _console_scripts()
    for exe in [*ROS_EXECUTABLES, 'smc-stewart']:
        assert exe in scripts, f'{exe} missing from console_scripts'


def test_ament_resource_marker_exists():
    assert (ROOT / 'resource' / PACKAGE).is_file()


# Presets that are aliases of the defaults: they set nothing, so they cannot drift from them.
ALIAS_PRESETS = {'fine_positioning.yaml'}


@pytest.mark.parametrize('path', sorted((ROOT / 'config').rglob('*.yaml')), ids=lambda p: p.name)
def test_every_config_file_is_a_ros2_parameter_file(path):
    params = load_param_file(path)
    if path.name in ALIAS_PRESETS:
        assert params == {}, f'{path} is an alias of the defaults and must set nothing'
        assert 'alias of the defaults' in path.read_text()
    else:
        assert params, f'{path} defines no parameters for /**'


@pytest.mark.parametrize('exe', ROS_EXECUTABLES)
def test_executable_parses_help_and_ros_args(exe):
    script = Path(sys.executable).parent / exe
    assert script.exists(), f'{script} not installed'
    done = subprocess.run([str(script), '--help'], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert 'usage' in done.stdout.lower()
    done = subprocess.run(
        [str(script), '--help', '--ros-args', '-p', 'rate_hz:=500.0', '--log-level', 'warn'],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert 'Traceback' not in done.stderr


def _copy_package(dest: Path) -> None:
    listed = subprocess.run(
        ['git', 'ls-files', '-co', '--exclude-standard'],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    for rel in listed:
        src = ROOT / rel
        if src.is_file():
            target = dest / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, target)


@pytest.mark.slow
def test_colcon_build_installs_the_ros_layout(tmp_path):
    colcon = Path(sys.executable).parent / 'colcon'
    assert colcon.exists(), 'colcon-common-extensions is not installed in the test venv'
    workspace = tmp_path / 'ws'
    _copy_package(workspace / 'src' / PACKAGE)
    env = dict(os.environ, COLCON_HOME=str(tmp_path / 'colcon_home'))
    done = subprocess.run(
        [str(colcon), 'build', '--event-handlers', 'console_direct-'],
        cwd=workspace,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    install = workspace / 'install' / PACKAGE
    for exe in ROS_EXECUTABLES:
        assert (install / 'lib' / PACKAGE / exe).is_file(), f'{exe} not in lib/{PACKAGE}'
    share = install / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    assert (share / PACKAGE / 'package.xml').is_file()
    for cfg in (ROOT / 'config').glob('*.yaml'):
        assert (share / PACKAGE / 'config' / cfg.name).is_file(), cfg.name
    for launch in (ROOT / 'launch').glob('*.launch.py'):
        assert (share / PACKAGE / 'launch' / launch.name).is_file(), launch.name
    # The installed executable runs from the install space (as `ros2 run` would start it).
    site = next((install / 'lib').glob('python3*/site-packages'))
    run_env = dict(os.environ, PYTHONPATH=str(site))
    done = subprocess.run(
        [str(install / 'lib' / PACKAGE / 'bridge'), '--help'],
        capture_output=True,
        text=True,
        timeout=60,
        env=run_env,
    )
    assert done.returncode == 0, done.stderr
