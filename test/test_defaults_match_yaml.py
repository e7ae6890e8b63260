"""Every default the core keeps for use without ROS equals the shipped ``config/*.yaml`` value.

The YAML files are the source of truth for parameter defaults; a core object built without
some key (a library caller, a test, a preset that leaves the key out) must behave as the
shipped configuration does. Three kinds of defaults mirror a YAML key:

- the ``default`` of a :mod:`~smc_stewart.core.params` ``require_*`` read: every read made
  while the core builders below run on the shipped parameters is recorded, key and default;
  a scan of ``smc_stewart/core`` checks that no literal-key read with a default is missed;
- the field defaults of the parameter dataclasses that ``from_params`` fills;
- keyword defaults of constructors and functions named after a YAML key (found by matching
  the parameter names of ``smc_stewart/core`` against the YAML keys' last components and
  keeping those that stand for that parameter: :data:`KEYWORD_DEFAULTS`).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
from pathlib import Path

import numpy as np
import pytest

from smc_stewart.core import params as prm
from smc_stewart.core.ball_screw import BallScrewParams
from smc_stewart.core.compiled import implementation
from smc_stewart.core.compiled.limb_plant import CompiledLimbPlant
from smc_stewart.core.dual_stage import LimbControlConfig
from smc_stewart.core.dual_stage_limb import DualStageLimbPlant
from smc_stewart.core.geometry import PlatformGeometry
from smc_stewart.core.hysteresis import quasi_static_loop_width
from smc_stewart.core.limb_loop import LimbLoopSettings
from smc_stewart.core.lugre import LuGreParams
from smc_stewart.core.motion_planner import MotionPlanner
from smc_stewart.core.pid import PidGains
from smc_stewart.core.piezo import PiezoParams
from smc_stewart.core.sensors import SensorParams
from smc_stewart.core.smc import SmcGains
from smc_stewart.core.trajectory import TrajectoryLimits

CORE = Path(prm.__file__).resolve().parent
# Defaults that differ from the YAML on purpose, with the reason.
INTENDED = {
    # Without the key a library caller gets the readable reference core (no numba);
    # config/system.yaml opts the nodes in to the compiled one (compiled/__init__.py).
    'core.implementation': 'reference',
}


@pytest.fixture(scope='module')
def yaml_params():
    """Every shipped parameter file merged (no key is set by two files to two values)."""
    return prm.load_params(sorted(p.stem for p in prm.config_dir().glob('*.yaml')))


def _equal(a, b) -> bool:
    if isinstance(a, str) or isinstance(b, str) or a is None or b is None:
        return a == b
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    return bool(np.all(np.asarray(a, float) == np.asarray(b, float)))


def _build_core_objects(params) -> None:
    """The core builders that read parameters (each ``from_params`` and the helpers)."""
    LimbControlConfig.from_params(params)
    DualStageLimbPlant.from_params(params, 6, 1e-3)
    MotionPlanner.from_params(params)  # geometry, trajectory limits, setpoints
    LimbLoopSettings.from_params(params)
    implementation(params)


@pytest.fixture(scope='module')
def recorded_defaults(yaml_params):
    """``{key: default}`` of every ``require_*`` read with a default in the builders."""
    seen: dict[str, object] = {}
    original = prm._get

    def recording_get(params, key, default):
        if default is not prm._MISSING:
            seen[key] = default
        return original(params, key, default)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(prm, '_get', recording_get)
        _build_core_objects(yaml_params)
    return seen


def test_every_read_default_equals_the_yaml(yaml_params, recorded_defaults):
    assert 'control.micro.feedforward_filter_hz' in recorded_defaults
    unequal = {
        key: (default, yaml_params[key])
        for key, default in recorded_defaults.items()
        if key in yaml_params and key not in INTENDED and not _equal(default, yaml_params[key])
    }
    assert not unequal, f'core default != YAML (default, yaml): {unequal}'


def test_the_intended_differences_are_still_the_defaults(recorded_defaults):
    for key, default in INTENDED.items():
        assert recorded_defaults[key] == default, key


def _literal_default_reads() -> set[str]:
    """Keys of ``require_*(params, '<literal>', default)`` calls in ``smc_stewart/core``."""
    keys = set()
    for path in CORE.rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.Call) or not isinstance(node.func, ast.Name):
                continue
            if not node.func.id.startswith('require_') or len(node.args) < 2:
                continue
            key = node.args[1]
            has_default = len(node.args) >= 3 or any(k.arg == 'default' for k in node.keywords)
            if has_default and isinstance(key, ast.Constant) and isinstance(key.value, str):
                keys.add(key.value)
    return keys


def test_no_literal_default_read_escapes_the_builders(recorded_defaults):
    literal = _literal_default_reads()
    assert 'control.micro.recentre_s' in literal
    missed = literal - set(recorded_defaults)
    assert not missed, f'add the builders reading {sorted(missed)} to _build_core_objects'


PARAMETER_DATACLASSES = (
    BallScrewParams,
    LuGreParams,
    PiezoParams,
    SensorParams,
    TrajectoryLimits,
    LimbLoopSettings,
    PlatformGeometry,
    SmcGains,
    PidGains,
)


@pytest.fixture(scope='module')
def built(yaml_params):
    """``{dataclass: [instances from the shipped parameters]}``, one per prefix read."""
    p = yaml_params
    cfg = LimbControlConfig.from_params(p)
    return {
        BallScrewParams: [BallScrewParams.from_params(p)],
        LuGreParams: [LuGreParams.from_params(p)],
        PiezoParams: [PiezoParams.from_params(p)],
        SensorParams: [SensorParams.from_params(p)],
        TrajectoryLimits: [TrajectoryLimits.from_params(p)],
        LimbLoopSettings: [LimbLoopSettings.from_params(p)],
        PlatformGeometry: [PlatformGeometry.from_params(p)],
        SmcGains: [cfg.macro, cfg.micro, cfg.force_observer]
        + [o.smc for o in (cfg.macro_observer, cfg.micro_observer)],
        PidGains: [cfg.pid_macro, cfg.pid_micro],
    }


def _field_cases():
    for cls in PARAMETER_DATACLASSES:
        for f in dataclasses.fields(cls):
            if not f.init or f.default is dataclasses.MISSING:
                continue
            yield pytest.param(cls, f.name, f.default, id=f'{cls.__name__}.{f.name}')


@pytest.mark.parametrize(('cls', 'name', 'default'), list(_field_cases()))
def test_parameter_dataclass_defaults_equal_the_yaml(built, cls, name, default):
    """A field left out equals the field ``from_params`` reads from the shipped YAML."""
    for obj in built[cls]:
        assert _equal(default, getattr(obj, name)), (cls.__name__, name, default)


# (function, keyword, YAML key) of the keyword defaults that stand for a parameter.
KEYWORD_DEFAULTS = [
    (DualStageLimbPlant, 'substeps', 'plant.substeps'),
    (CompiledLimbPlant, 'substeps', 'plant.substeps'),
    (MotionPlanner, 'max_schedule_ahead_s', 'setpoints.max_schedule_ahead_s'),
    (MotionPlanner, 'path_check_points', 'setpoints.path_check_points'),
    (MotionPlanner, 'max_queue', 'setpoints.max_queue'),
    (quasi_static_loop_width, 'voltage_min_v', 'plant.piezo.voltage_min_v'),
    (quasi_static_loop_width, 'voltage_max_v', 'plant.piezo.voltage_max_v'),
]


def _keyword_cases():
    for func, keyword, key in KEYWORD_DEFAULTS:
        yield pytest.param(func, keyword, key, id=f'{func.__name__}.{keyword}')


@pytest.mark.parametrize(('func', 'keyword', 'key'), list(_keyword_cases()))
def test_keyword_defaults_equal_the_yaml(yaml_params, func, keyword, key):
    default = inspect.signature(func).parameters[keyword].default
    assert _equal(default, yaml_params[key]), (func.__name__, keyword, default, yaml_params[key])
