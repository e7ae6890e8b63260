"""Lint and format checks with ruff, as ros2 packages run their linters as tests."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGETS = [
    p
    for p in ('smc_stewart', 'test', 'scripts', 'tools', 'launch', 'setup.py')
    if (ROOT / p).exists()
]


def _ruff(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, '-m', 'ruff', *args, *TARGETS],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_ruff_check_is_clean():
    done = _ruff('check', '--no-cache')
    assert done.returncode == 0, done.stdout + done.stderr


def test_ruff_format_is_clean():
    done = _ruff('format', '--check', '--no-cache')
    assert done.returncode == 0, done.stdout + done.stderr
