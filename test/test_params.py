"""ROS 2 parameter YAML without ROS, and validators that name the bad key and value."""

import numpy as np
import pytest

from smc_stewart.core import params as prm


def _write(tmp_path, text, name='p.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_wildcard_section_is_flattened_to_dotted_names(tmp_path):
    path = _write(
        tmp_path,
        '/**:\n  ros__parameters:\n    rate_hz: 500.0\n    geometry:\n      home_height_m: 0.3\n',
    )
    assert prm.load_param_file(path) == {'rate_hz': 500.0, 'geometry.home_height_m': 0.3}


def test_node_section_overrides_wildcard(tmp_path):
    path = _write(
        tmp_path,
        'bridge:\n  ros__parameters:\n    rate_hz: 2000.0\n'
        '/**:\n  ros__parameters:\n    rate_hz: 1000.0\n    x: 1\n',
    )
    assert prm.load_param_file(path, node_name='bridge') == {'rate_hz': 2000.0, 'x': 1}
    assert prm.load_param_file(path, node_name='/bridge')['rate_hz'] == 2000.0
    assert prm.load_param_file(path, node_name='trajectory')['rate_hz'] == 1000.0
    assert prm.load_param_file(path)['rate_hz'] == 1000.0


def test_override_file_wins_over_defaults(tmp_path):
    path = _write(tmp_path, '/**:\n  ros__parameters:\n    rate_hz: 250.0\n')
    assert prm.load_params(['system'], [path])['rate_hz'] == 250.0
    assert prm.load_params(['system'])['rate_hz'] == 1000.0


def test_missing_file_is_named(tmp_path):
    with pytest.raises(prm.ConfigError, match='cannot read parameter file .*nope.yaml'):
        prm.load_param_file(tmp_path / 'nope.yaml')


def test_invalid_yaml_is_refused(tmp_path):
    path = _write(tmp_path, '/**:\n  ros__parameters:\n    a: [1, 2\n')
    with pytest.raises(prm.ConfigError, match='not valid YAML'):
        prm.load_param_file(path)


def test_section_without_ros_parameters_is_refused(tmp_path):
    path = _write(tmp_path, '/**:\n  rate_hz: 3\n')
    with pytest.raises(prm.ConfigError, match="no 'ros__parameters'"):
        prm.load_param_file(path)


def test_require_float_names_key_value_and_limit():
    with pytest.raises(prm.ConfigError, match=r"'rate_hz' = -5.0: must be > 0"):
        prm.require_float({'rate_hz': -5.0}, 'rate_hz', min_value=0, min_inclusive=False)
    with pytest.raises(prm.ConfigError, match=r"'rate_hz' = 'fast': must be a number"):
        prm.require_float({'rate_hz': 'fast'}, 'rate_hz')
    with pytest.raises(prm.ConfigError, match='must be finite'):
        prm.require_float({'x': float('nan')}, 'x')
    with pytest.raises(prm.ConfigError, match="missing parameter 'x'"):
        prm.require_float({}, 'x')
    with pytest.raises(prm.ConfigError, match='must be a number'):
        prm.require_float({'x': True}, 'x')
    assert prm.require_float({}, 'x', 2.5) == 2.5
    assert prm.require_float({'x': 3}, 'x', max_value=3) == 3.0


def test_require_int_bool_str():
    assert prm.require_int({'n': 3}, 'n', min_value=1, max_value=6) == 3
    with pytest.raises(prm.ConfigError, match=r"'n' = 7: must be <= 6"):
        prm.require_int({'n': 7}, 'n', max_value=6)
    with pytest.raises(prm.ConfigError, match='must be an integer'):
        prm.require_int({'n': 1.5}, 'n')
    with pytest.raises(prm.ConfigError, match='true or false'):
        prm.require_bool({'b': 'yes'}, 'b')
    with pytest.raises(prm.ConfigError, match=r"must be one of \['sim', 'canopen'\]"):
        prm.require_str({'backend': 'serial'}, 'backend', choices=['sim', 'canopen'])


def test_require_array_broadcasts_a_scalar_and_checks_count():
    np.testing.assert_array_equal(prm.require_array({'m': 0.5}, 'm', shape=(6,)), np.full(6, 0.5))
    arr = prm.require_array({'j': list(range(18))}, 'j', shape=(6, 3))
    assert arr.shape == (6, 3)
    with pytest.raises(prm.ConfigError, match='has 5 values: expected 6'):
        prm.require_array({'m': [1, 2, 3, 4, 5]}, 'm', shape=(6,))
    with pytest.raises(prm.ConfigError, match='must be >= 0'):
        prm.require_array({'m': [1, -1]}, 'm', min_value=0)
    with pytest.raises(prm.ConfigError, match='list of numbers'):
        prm.require_array({'m': ['a']}, 'm')


def test_section_strips_prefix():
    flat = {'geometry.a': 1, 'geometry.b.c': 2, 'other': 3}
    assert prm.section(flat, 'geometry') == {'a': 1, 'b.c': 2}


def test_config_dir_holds_the_system_defaults():
    assert (prm.config_dir() / 'system.yaml').is_file()
