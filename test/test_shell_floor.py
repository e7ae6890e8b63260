"""tools/perf/shell_floor/sitecustomize.py: the core replaced by its first result, and nothing
else (a measurement tool for the shell-floor table of docs/performance_history.md, not part
of the package)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

FLOOR = Path(__file__).resolve().parents[1] / 'tools' / 'perf' / 'shell_floor'

pytestmark = pytest.mark.perf  # a measurement tool: opt-in (make perf-check)

PROBE = r"""
import json
import numpy as np
from smc_stewart.core.geometry import PlatformGeometry
from smc_stewart.core.kinematics import PoseTracker
from smc_stewart.core.motion_planner import MotionPlanner
from smc_stewart.core.params import load_params
from smc_stewart.hardware.sim import SimBackend
from smc_stewart.nodes import limb_controller

p = load_params(['system', 'platform', 'limb', 'trajectory'])
sim = SimBackend(p, PlatformGeometry.from_params(p))
sim.apply(np.full(6, 0.2), np.full(6, 50.0))
tip0 = sim.read()[1].copy()
for _ in range(50):
    sim.advance()
law = limb_controller.make_limb_controller(p, n_limbs=1, period_s=1e-3, mode='dual_stage')
one = np.array([1e-6]), np.zeros(1), np.zeros(1), np.zeros(1)
two = np.array([2e-6]), np.zeros(1), np.zeros(1), np.zeros(1)
first, second = law.step(*one), law.step(*two)
planner = MotionPlanner.from_params(p)
ref1, _ = planner.step(0.0)
ref2, _ = planner.step(1.0)
g = sim.geometry
tracker = PoseTracker(g, 'compiled')
fk1 = tracker.update(g.home_lengths_m + tip0)
fk2 = tracker.update(g.home_lengths_m + tip0 + 1e-6)
print(json.dumps({
    'tip_moved': bool(np.any(sim.read()[1] != tip0)),
    'law_changed': bool(first[1][0] != second[1][0]),
    'planner_same_object': ref1 is ref2,
    'fk_changed': bool(np.any(fk1.position_m != fk2.position_m)),
}))
"""


def _probe(floor: bool) -> dict:
    env = dict(os.environ, PYTHONPATH=str(FLOOR))
    env['SMC_SHELL_FLOOR'] = '1' if floor else '0'
    done = subprocess.run(
        [sys.executable, '-c', PROBE], env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize('floor', [False, True], ids=['core', 'floor'])
def test_the_shell_floor_replaces_the_core_only_when_asked(floor):
    seen = _probe(floor)
    # With the floor the plant stands still and every computation returns its first result;
    # without it (SMC_SHELL_FLOOR not 1, the directory on the path all the same) they compute.
    assert seen == {
        'tip_moved': not floor,
        'law_changed': not floor,
        'planner_same_object': floor,
        'fk_changed': True,  # new lengths, new solution: the floor caches by the lengths
    }
