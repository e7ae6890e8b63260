"""ROS 2 parameter YAML, read without ROS, and the validators every core object uses.

The files in ``config/`` are ordinary ROS 2 parameter files (``/**: ros__parameters:``
form, or a node name instead of ``/**``), so ``ros2 run ... --params-file`` and
``smc-stewart ... --params FILE`` read the same text. Nested mappings are flattened to
dotted names, as rcl does (``geometry: {home_height_m: 0.3}`` -> ``geometry.home_height_m``).

Validation errors are :class:`ConfigError` (a ``ValueError``) and always name the key, the
bad value and the rule it broke, so a user can fix the file without reading code.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

__all__ = [
    'ConfigError',
    'config_dir',
    'load_param_file',
    'load_params',
    'flatten',
    'require_float',
    'require_int',
    'require_bool',
    'require_str',
    'require_array',
    'section',
]

PACKAGE = 'smc_stewart'
WILDCARD = '/**'


class ConfigError(ValueError):
    """A parameter is missing, of the wrong type, or out of range (names key and value)."""


def config_dir() -> Path:
    """Directory holding the shipped default parameter files.

    Looked up, in order: ``$SMC_STEWART_CONFIG_DIR``; the source checkout this module is
    in (``<repo>/config``); the ament index share directory (colcon / ROS install);
    ``<sys.prefix>/share/smc_stewart/config`` (pip install into a venv).
    """
    env = os.environ.get('SMC_STEWART_CONFIG_DIR')
    if env:
        return Path(env)
    source = Path(__file__).resolve().parents[2] / 'config'
    if (source / 'system.yaml').is_file():
        return source
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )

        try:
            shared = Path(get_package_share_directory(PACKAGE)) / 'config'
            if shared.is_dir():
                return shared
        except (PackageNotFoundError, OSError):
            pass
    except ImportError:
        pass
    return Path(sys.prefix) / 'share' / PACKAGE / 'config'


def flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Flatten nested mappings to dotted parameter names (as rcl_yaml_param_parser does)."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def _node_matches(pattern: str, node_name: str | None) -> bool:
    if pattern in (WILDCARD, '/*', '**'):
        return True
    if node_name is None:
        return False
    return pattern.lstrip('/') == node_name.lstrip('/')


def load_param_file(path: str | os.PathLike, node_name: str | None = None) -> dict[str, Any]:
    """Read one ROS 2 parameter file and return the flattened parameters for a node.

    The ``/**`` section applies to every node; a section named after ``node_name``
    (with or without the leading slash) is applied after it and wins.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f'cannot read parameter file {path}: {exc.strerror}') from exc
    try:
        doc = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path} is not valid YAML: {exc}') from exc
    if not isinstance(doc, Mapping):
        raise ConfigError(f'{path}: expected a mapping of node names at the top level')
    merged: dict[str, Any] = {}
    # Wildcard sections first, node-specific ones after, so the specific value wins.
    ordered = sorted(doc.items(), key=lambda kv: 0 if kv[0] in (WILDCARD, '/*', '**') else 1)
    for pattern, body in ordered:
        if not _node_matches(str(pattern), node_name):
            continue
        if not isinstance(body, Mapping) or 'ros__parameters' not in body:
            raise ConfigError(
                f"{path}: section '{pattern}' has no 'ros__parameters' mapping "
                '(ROS 2 parameter file format: <node>: {ros__parameters: {...}})'
            )
        params = body['ros__parameters'] or {}
        if not isinstance(params, Mapping):
            raise ConfigError(f"{path}: '{pattern}.ros__parameters' must be a mapping")
        merged.update(flatten(params))
    return merged


def load_params(
    names: Iterable[str] = ('system',),
    overrides: Iterable[str | os.PathLike] = (),
    node_name: str | None = None,
) -> dict[str, Any]:
    """Defaults from ``config/<name>.yaml`` for each name, then each override file on top.

    The override files are checked first: a key that no node of the graph declares is refused
    (:func:`smc_stewart.core.parameter_check.check_param_files`: file, line, nearest key).
    """
    params: dict[str, Any] = {}
    base = config_dir()
    for name in names:
        params.update(load_param_file(base / f'{name}.yaml', node_name))
    overrides = list(overrides)
    if overrides:
        from smc_stewart.core.parameter_check import check_param_files

        check_param_files(overrides)
    for extra in overrides:
        params.update(load_param_file(extra, node_name))
    return params


def configured_rate_hz(overrides: Iterable[str | os.PathLike] = ()) -> float:
    """The graph's loop rate ``rate_hz`` (Hz): config/system.yaml with ``overrides`` on top."""
    return float(load_params(('system',), overrides)['rate_hz'])


def section(params: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """The parameters under ``prefix.`` with the prefix removed."""
    head = prefix.rstrip('.') + '.'
    return {k[len(head) :]: v for k, v in params.items() if k.startswith(head)}


def _get(params: Mapping[str, Any], key: str, default: Any) -> Any:
    if key in params:
        return params[key]
    if default is _MISSING:
        raise ConfigError(f"missing parameter '{key}'")
    return default


_MISSING = object()


def _check_range(key, value, min_value, max_value, min_inclusive, max_inclusive):
    if min_value is not None:
        bad = value < min_value if min_inclusive else value <= min_value
        if bad:
            op = '>=' if min_inclusive else '>'
            raise ConfigError(f"parameter '{key}' = {value!r}: must be {op} {min_value}")
    if max_value is not None:
        bad = value > max_value if max_inclusive else value >= max_value
        if bad:
            op = '<=' if max_inclusive else '<'
            raise ConfigError(f"parameter '{key}' = {value!r}: must be {op} {max_value}")


def require_float(
    params: Mapping[str, Any],
    key: str,
    default: Any = _MISSING,
    *,
    min_value: float | None = None,
    max_value: float | None = None,
    min_inclusive: bool = True,
    max_inclusive: bool = True,
) -> float:
    """A finite real number within optional bounds (ints are accepted, bools are not)."""
    value = _get(params, key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"parameter '{key}' = {value!r}: must be a number")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"parameter '{key}' = {value!r}: must be finite")
    _check_range(key, value, min_value, max_value, min_inclusive, max_inclusive)
    return value


def require_int(
    params: Mapping[str, Any],
    key: str,
    default: Any = _MISSING,
    *,
    min_value: int | None = None,
    max_value: int | None = None,
) -> int:
    """An integer within optional inclusive bounds."""
    value = _get(params, key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"parameter '{key}' = {value!r}: must be an integer")
    _check_range(key, value, min_value, max_value, True, True)
    return int(value)


def require_bool(params: Mapping[str, Any], key: str, default: Any = _MISSING) -> bool:
    """A YAML boolean (true/false)."""
    value = _get(params, key, default)
    if not isinstance(value, bool):
        raise ConfigError(f"parameter '{key}' = {value!r}: must be true or false")
    return value


def require_str(
    params: Mapping[str, Any],
    key: str,
    default: Any = _MISSING,
    *,
    choices: Iterable[str] | None = None,
) -> str:
    """A string, optionally one of ``choices``."""
    value = _get(params, key, default)
    if not isinstance(value, str):
        raise ConfigError(f"parameter '{key}' = {value!r}: must be a string")
    if choices is not None:
        allowed = list(choices)
        if value not in allowed:
            raise ConfigError(f"parameter '{key}' = {value!r}: must be one of {allowed}")
    return value


def require_array(
    params: Mapping[str, Any],
    key: str,
    default: Any = _MISSING,
    *,
    shape: tuple[int, ...] | None = None,
    min_value: float | None = None,
    max_value: float | None = None,
) -> np.ndarray:
    """A finite float array (ROS 2 parameters are flat lists; ``shape`` reshapes them).

    A scalar is broadcast to ``shape`` so a user can write ``mass_kg: 0.5`` for all six
    limbs or list six values.
    """
    value = _get(params, key, default)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"parameter '{key}' = {value!r}: must be a list of numbers") from exc
    if shape is not None:
        if arr.ndim == 0:
            arr = np.full(shape, float(arr))
        elif arr.size == int(np.prod(shape)):
            arr = arr.reshape(shape)
        else:
            raise ConfigError(
                f"parameter '{key}' has {arr.size} values: expected {int(np.prod(shape))} "
                f'(shape {shape})'
            )
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"parameter '{key}' = {value!r}: all values must be finite")
    if min_value is not None and np.any(arr < min_value):
        raise ConfigError(f"parameter '{key}' = {value!r}: every value must be >= {min_value}")
    if max_value is not None and np.any(arr > max_value):
        raise ConfigError(f"parameter '{key}' = {value!r}: every value must be <= {max_value}")
    return arr
