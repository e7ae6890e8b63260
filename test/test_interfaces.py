"""The names of the graph (ARCHITECTURE.md sections 2 and 7) are defined once, in interfaces.

Two kinds of test: the values are the contract (asserted here once, literally: CI clones only
the repository, not the design folder), and a source scan that no other module redeclares a
name or a shared constant.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from smc_stewart import interfaces as ifc

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ('smc_stewart', 'launch', 'scripts')
DEFINITION = ROOT / 'smc_stewart' / 'interfaces.py'
# Constants with one definition (interfaces.py): nobody else assigns these names.
SHARED_CONSTANTS = {'N_LIMBS', 'NS_PER_S', '_NS_PER_S', '_N_LIMBS'}


def test_topic_and_service_names_are_the_contract():
    # Section 2.
    assert ifc.POSE_SETPOINT == '/platform/pose_setpoint'
    assert ifc.POSE_REFERENCE == '/platform/pose_reference'
    assert ifc.POSE_MEASURED == '/platform/pose'
    assert ifc.LIMBS_REFERENCE == '/limbs/reference'
    assert ifc.LIMBS_STATE == '/limbs/state'
    assert ifc.MARKERS == '/platform/markers'
    assert ifc.DIAGNOSTICS == '/diagnostics'
    assert ifc.CLOCK == '/clock'
    assert [ifc.command_topic(i) for i in range(1, 7)] == [
        '/limb_1/command', '/limb_2/command', '/limb_3/command',
        '/limb_4/command', '/limb_5/command', '/limb_6/command',
    ]  # fmt: skip
    # Section 7.
    assert ifc.WRENCH_SETPOINT == '/platform/wrench_setpoint'
    assert ifc.ENABLE_SERVICE == '/bridge/enable'
    assert ifc.HOLD_SERVICE == '/bridge/hold'
    # Ours (tools and bags of earlier runs use them too).
    assert ifc.SETPOINT_STATUS == '/platform/setpoint_status'
    assert ifc.ENABLED == '/platform/enabled'
    assert ifc.POSE_TRUE == '/sim/platform/pose'
    assert ifc.START_SERVICE == '/bridge/start'


def test_frames_limbs_and_joint_names_are_the_contract():
    assert (ifc.BASE_FRAME, ifc.PLATFORM_FRAME) == ('base', 'platform')
    assert ifc.N_LIMBS == 6
    assert list(ifc.LIMB_NUMBERS) == [1, 2, 3, 4, 5, 6]
    assert ifc.REFERENCE_JOINTS == ['limb_1', 'limb_2', 'limb_3', 'limb_4', 'limb_5', 'limb_6']
    assert ifc.STATE_JOINTS == [
        'limb_1_macro', 'limb_1_tip', 'limb_2_macro', 'limb_2_tip', 'limb_3_macro', 'limb_3_tip',
        'limb_4_macro', 'limb_4_tip', 'limb_5_macro', 'limb_5_tip', 'limb_6_macro', 'limb_6_tip',
    ]  # fmt: skip
    assert ifc.STATE_JOINTS[1::2] == ifc.TIP_JOINTS
    assert ifc.command_joints(4) == ['limb_4_motor', 'limb_4_piezo']


def test_topic_and_service_lists_hold_every_name_once():
    names = {
        value
        for key, value in vars(ifc).items()
        if key.isupper() and isinstance(value, str) and value.startswith('/')
    }
    commands = {ifc.command_topic(i) for i in ifc.LIMB_NUMBERS}
    assert set(ifc.TOPICS) | set(ifc.SERVICES) == names | commands
    assert len(ifc.TOPICS) + len(ifc.SERVICES) == len(names | commands)


def test_ns_per_s_is_an_int_and_stamps_round_trip_exactly():
    assert ifc.NS_PER_S == 1_000_000_000
    assert type(ifc.NS_PER_S) is int
    big = 1_700_000_000_123_456_789  # wall-clock ns: beyond float precision
    assert ifc.ns_to_sec_nanosec(big) == (1_700_000_000, 123_456_789)
    assert ifc.sec_nanosec_to_ns(*ifc.ns_to_sec_nanosec(big)) == big
    assert ifc.ns_to_sec_nanosec(-1) == (-1, 999_999_999)
    assert ifc.sec_nanosec_to_ns(-1, 999_999_999) == -1
    assert all(type(v) is int for v in ifc.ns_to_sec_nanosec(2.5e9))


def test_interfaces_imports_nothing_of_ros():
    tree = ast.parse(DEFINITION.read_text())
    imported = [
        node.module if isinstance(node, ast.ImportFrom) else alias.name
        for node in ast.walk(tree)
        if isinstance(node, (ast.Import, ast.ImportFrom))
        for alias in node.names
    ]
    assert set(imported) <= {'__future__'}, imported
    code = (
        'import sys, smc_stewart.interfaces; '
        "print(sorted(m for m in sys.modules if m.split('.')[0] in "
        "('rclpy', 'rosidl_runtime_py', 'builtin_interfaces', 'numpy')))"
    )
    done = subprocess.run(
        [sys.executable, '-c', code], capture_output=True, text=True, timeout=60, check=True
    )
    assert done.stdout.strip() == '[]'


def test_messages_re_exports_the_same_names():
    pytest.importorskip('rclpy')
    from smc_stewart.nodes import messages

    for name in ifc.__all__:
        assert getattr(messages, name) is getattr(ifc, name), name


# ---- the source scan -------------------------------------------------------------------


def _scanned_files() -> list[Path]:
    files = []
    for top in SCANNED:
        files += [p for p in sorted((ROOT / top).rglob('*.py')) if p != DEFINITION]
    return files


def _docstrings(tree: ast.AST) -> set[int]:
    nodes = (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, nodes) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                found.add(id(first.value))
    return found


def _assigned_names(node: ast.AST) -> list[str]:
    if isinstance(node, ast.Assign):
        targets = list(node.targets)
    elif isinstance(node, (ast.AnnAssign, ast.AugAssign, ast.NamedExpr)):
        targets = [node.target]
    else:
        return []
    names = []
    while targets:
        target = targets.pop()
        if isinstance(target, ast.Name):
            names.append(target.id)
        elif isinstance(target, (ast.Tuple, ast.List)):
            targets.extend(target.elts)
        elif isinstance(target, ast.Starred):
            targets.append(target.value)
    return names  # not x[N_LIMBS] = ... or obj.N_LIMBS = ...: those name no new constant


def _template(node: ast.JoinedStr) -> str:
    """An f-string with ``{}`` for each field: f'/limb_{i}/command' -> '/limb_{}/command'."""
    return ''.join(part.value if isinstance(part, ast.Constant) else '{}' for part in node.values)


def redeclarations(source: str) -> list[str]:
    """What a module's source redeclares of interfaces: shared constants it assigns, topic or
    service names as string literals, f-strings that build a command topic or a joint name
    (docstrings are prose and are not looked at)."""
    names = set(ifc.TOPICS) | set(ifc.SERVICES)
    templates = {
        ifc.command_topic('{}'), ifc.reference_joint('{}'), ifc.macro_joint('{}'),
        ifc.tip_joint('{}'), *ifc.command_joints('{}'),
    }  # fmt: skip
    tree = ast.parse(source)
    docstrings = _docstrings(tree)
    found = []
    for node in ast.walk(tree):
        line = getattr(node, 'lineno', 0)
        found += [(line, f'assigns {n}') for n in _assigned_names(node) if n in SHARED_CONSTANTS]
        if isinstance(node, ast.Constant) and node.value in names and id(node) not in docstrings:
            found.append((line, f'literal {node.value!r}'))
        elif isinstance(node, ast.JoinedStr) and _template(node) in templates:
            found.append((line, f'f-string {_template(node)!r}'))
    return [f'{line}: {what}' for line, what in sorted(found, key=lambda hit: hit[0])]


def test_the_scan_finds_each_kind_of_redeclaration():
    source = '''"""Docstring naming /limbs/state is prose."""
N_LIMBS = 6
_NS_PER_S: float = 1e9
(a, N_LIMBS), b[N_LIMBS] = (1, 6), 0
TOPIC = '/platform/pose_setpoint'
def f(i):
    """/clock in a docstring is prose."""
    NS_PER_S = 10**9
    return f'/limb_{i}/command', f'limb_{i + 1}_tip', '/bridge/hold', f'limb{i}_base'
'''
    assert redeclarations(source) == [
        '2: assigns N_LIMBS',
        '3: assigns _NS_PER_S',
        '4: assigns N_LIMBS',
        "5: literal '/platform/pose_setpoint'",
        '8: assigns NS_PER_S',
        "9: f-string '/limb_{}/command'",
        "9: f-string 'limb_{}_tip'",
        "9: literal '/bridge/hold'",
    ]


def test_no_module_but_interfaces_redeclares_names_or_shared_constants():
    files = _scanned_files()
    assert len(files) > 50, 'the scan found too few files: wrong root?'
    found = {}
    for path in files:
        hits = redeclarations(path.read_text())
        if hits:
            found[path.relative_to(ROOT).as_posix()] = hits
    assert not found, (
        'use smc_stewart.interfaces (or nodes.messages in rclpy code) instead of a copy:\n'
        + '\n'.join(f'{path}: {"; ".join(hits)}' for path, hits in found.items())
    )
