"""Which parameters the graph's nodes declare, and the check that refuses every other key.

A ROS 2 node silently ignores a key of a parameter file that it does not declare, so a
mistyped gain (``gian_k``) would run the default controller. Every parameter file given to a
node or a verb is checked here first: a key that no node declares is refused with its file,
its line and the nearest declared key::

    my_gains.yaml:7: unknown parameter 'control.macro_observer.gian_k' (did you mean
    'control.macro_observer.gain_k'?)

Keys in a ``/**`` section apply to every node, so they must be declared by some node of the
graph (a preset may set the bridge's and the controllers' keys in one file); keys in a
section named after a node must be declared by that node. The declared names are the keys
of the default files ``config/<name>.yaml`` each node reads (:data:`NODE_DEFAULT_FILES`)
plus the few each node declares in code (:data:`NODE_CODE_PARAMETERS`) and rclpy's own.
"""

from __future__ import annotations

import difflib
import functools
import os
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import yaml

from smc_stewart.core.params import WILDCARD, ConfigError, config_dir, load_params

__all__ = [
    'NODE_DEFAULT_FILES',
    'VERB_DEFAULT_FILES',
    'UnknownParameter',
    'check_param_files',
    'check_parameter_names',
    'graph_parameter_names',
    'node_kind',
    'node_parameter_names',
    'params_files_in_ros_args',
    'unknown_in_file',
]

# The default files (config/<name>.yaml) each node of the graph declares, by node kind
# (a limb controller's node name is limb_controller_<limb>).
NODE_DEFAULT_FILES: dict[str, tuple[str, ...]] = {
    'trajectory': ('system', 'platform', 'trajectory'),
    'limb_controller': ('system', 'platform', 'limb', 'controller'),
    'bridge': ('system', 'platform', 'limb', 'bridge', 'canopen'),
    'recorder': ('bag',),
    'player': ('bag',),
}
# Default files read by verbs rather than by nodes (smc-stewart demo, verify-kinematics).
VERB_DEFAULT_FILES: tuple[str, ...] = ('demo', 'verification')
# Parameters a node declares in code, beside its default files.
NODE_CODE_PARAMETERS: dict[str, tuple[str, ...]] = {
    'limb_controller': ('limb',),
    'recorder': ('output_dir', 'topics'),
    'player': (
        'bag_path', 'topics', 'rate', 'loop', 'start_offset_s', 'clock', 'wait_for_subscribers',
    ),
}  # fmt: skip
# Parameters rclpy declares on every node, and the prefix of its QoS overrides.
ROS_PARAMETERS: tuple[str, ...] = ('use_sim_time', 'start_type_description_service')
ROS_PARAMETER_PREFIXES: tuple[str, ...] = ('qos_overrides.',)

_WILDCARDS = (WILDCARD, '/*', '**')


@dataclass(frozen=True)
class UnknownParameter:
    """A key no node declares: where it was written and the nearest declared key."""

    key: str
    source: str  # 'FILE:LINE' or the command-line option it came from
    suggestion: str | None
    what: str = 'parameter'  # or 'node' (a section named after no node of the graph)

    def __str__(self) -> str:
        hint = f" (did you mean '{self.suggestion}'?)" if self.suggestion else ''
        return f"{self.source}: unknown {self.what} '{self.key}'{hint}"


def node_kind(node_name: str) -> str | None:
    """The kind of node ``node_name`` is (``limb_controller_3`` -> ``limb_controller``), or
    None for a name that is not a node of this package."""
    name = node_name.strip('/').rsplit('/', 1)[-1]
    if name in NODE_DEFAULT_FILES:
        return name
    match = re.fullmatch(r'(limb_controller)_\d+', name)
    return match.group(1) if match else None


@functools.cache
def _names_of_files(names: tuple[str, ...], directory: str) -> frozenset[str]:
    return frozenset(load_params(names, node_name=None))


def node_parameter_names(kind: str) -> frozenset[str]:
    """Every parameter a node of ``kind`` declares (without rclpy's own)."""
    files = _names_of_files(NODE_DEFAULT_FILES[kind], str(config_dir()))
    return files | frozenset(NODE_CODE_PARAMETERS.get(kind, ()))


def graph_parameter_names() -> frozenset[str]:
    """Every parameter some node of the graph or some verb declares."""
    names: set[str] = set(_names_of_files(VERB_DEFAULT_FILES, str(config_dir())))
    for kind in NODE_DEFAULT_FILES:
        names |= node_parameter_names(kind)
    return frozenset(names)


def _is_ros_parameter(key: str) -> bool:
    return key in ROS_PARAMETERS or key.startswith(ROS_PARAMETER_PREFIXES)


def _suggest(key: str, known: Iterable[str]) -> str | None:
    known = sorted(known)
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.75)
    if close:
        return close[0]
    # A key written without its section (gian_k for control.macro_observer.gain_k), or in
    # the wrong one: compare the last part of the name.
    leaf = key.rsplit('.', 1)[-1]
    by_leaf: dict[str, list[str]] = {}
    for name in known:
        by_leaf.setdefault(name.rsplit('.', 1)[-1], []).append(name)
    close = difflib.get_close_matches(leaf, list(by_leaf), n=1, cutoff=0.75)
    if not close:
        return None
    candidates = by_leaf[close[0]]
    return difflib.get_close_matches(key, candidates, n=1, cutoff=0.0)[0]


def check_parameter_names(
    keys: Iterable[str], source: str, node_name: str | None = None
) -> list[UnknownParameter]:
    """The keys of ``keys`` that no node declares (``node_name``: that node does not)."""
    kind = node_kind(node_name) if node_name else None
    known = node_parameter_names(kind) if kind else graph_parameter_names()
    return [
        UnknownParameter(key, source, _suggest(key, known))
        for key in keys
        if key not in known and not _is_ros_parameter(key)
    ]


def _leaves(node: yaml.Node, prefix: str = '') -> Iterable[tuple[str, int]]:
    """``(dotted key, line)`` of every value under a YAML mapping node (as flatten() names)."""
    if not isinstance(node, yaml.MappingNode):
        return
    for key_node, value_node in node.value:
        name = f'{prefix}{key_node.value}'
        if isinstance(value_node, yaml.MappingNode):
            yield from _leaves(value_node, name + '.')
        else:
            yield name, key_node.start_mark.line + 1


def _sections(path: Path) -> list[tuple[str, yaml.Node, int]]:
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f'cannot read parameter file {path}: {exc.strerror}') from exc
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path} is not valid YAML: {exc}') from exc
    if root is None:
        return []
    if not isinstance(root, yaml.MappingNode):
        raise ConfigError(f'{path}: expected a mapping of node names at the top level')
    sections = []
    for key_node, body in root.value:
        params = None
        if isinstance(body, yaml.MappingNode):
            for inner_key, inner_value in body.value:
                if inner_key.value == 'ros__parameters':
                    params = inner_value
        if params is None:
            raise ConfigError(
                f"{path}:{key_node.start_mark.line + 1}: section '{key_node.value}' has no "
                "'ros__parameters' mapping (ROS 2 parameter file format: "
                '<node>: {ros__parameters: {...}})'
            )
        sections.append((str(key_node.value), params, key_node.start_mark.line + 1))
    return sections


def unknown_in_file(path: str | os.PathLike) -> list[UnknownParameter]:
    """Every key of the parameter file ``path`` that the node it is meant for does not
    declare (a ``/**`` section: no node of the graph declares it)."""
    path = Path(path)
    unknown: list[UnknownParameter] = []
    for section, params, line in _sections(path):
        node_name = None if section in _WILDCARDS else section
        if node_name is not None and node_kind(node_name) is None:
            unknown.append(
                UnknownParameter(
                    section,
                    f'{path}:{line}',
                    _suggest(section, [*NODE_DEFAULT_FILES, *_limb_controller_names()]),
                    what='node',
                )
            )
            continue
        for key, key_line in _leaves(params):
            unknown += check_parameter_names([key], f'{path}:{key_line}', node_name)
    return unknown


def _limb_controller_names() -> list[str]:
    from smc_stewart.interfaces import LIMB_NUMBERS

    return [f'limb_controller_{limb}' for limb in LIMB_NUMBERS]


def check_param_files(paths: Iterable[str | os.PathLike]) -> None:
    """Refuse (:class:`ConfigError`) parameter files with keys no node declares: one line per
    key, with file, line and the nearest declared key."""
    unknown: list[UnknownParameter] = []
    for path in paths:
        unknown += unknown_in_file(path)
    if unknown:
        raise ConfigError(_message(unknown))


def _message(unknown: list[UnknownParameter]) -> str:
    lines = [str(u) for u in unknown]
    if len(lines) == 1:
        return lines[0]
    return f'{len(lines)} unknown parameters:\n  ' + '\n  '.join(lines)


def params_files_in_ros_args(args: Iterable[str]) -> list[str]:
    """The ``--params-file FILE`` arguments of a ROS command line (after ``--ros-args``)."""
    files: list[str] = []
    inside = False
    words = list(args)
    for i, word in enumerate(words):
        if word == '--ros-args':
            inside = True
        elif word == '--':
            inside = False
        elif inside and word == '--params-file' and i + 1 < len(words):
            files.append(words[i + 1])
    return files
