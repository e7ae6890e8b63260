"""Cost of the compiled core (``smc_stewart.core.compiled``) against the reference, as JSON.

Usage: ``.venv/bin/python scripts/bench_compiled_core.py [--steps N] [--section NAME ...]``.
Prints one JSON object with a key per section (:data:`SECTIONS`, one function each; more
sections join the same dict):

- ``controller``: one limb-controller tick in each mode: the reference
  ``LimbController.step`` (core/dual_stage.py) and the compiled
  ``CompiledLimbController.step`` for n = 1
  and n = 6, and ``step_one`` (n = 1), over ``--steps`` ticks of inputs recorded from a
  reference closed loop (6 limbs, sigmoid moves, reference plant): side by side in one loop
  (``interleaved``) and each alone (``back_to_back``), see :func:`controller`.
  Medians of ``time.thread_time_ns`` around each call (thread CPU time, so other load on the
  machine does not inflate them), in microseconds, net of the timer's own cost (``timer_us``,
  the median of an empty timed block, subtracted).
- ``plant``: ``DualStageLimbPlant.step`` + ``measure`` of six limbs, reference against
  ``CompiledLimbPlant``, under the same recorded commands, alternating per tick.
- ``kinematics``: the bridge's per-tick forward kinematics (``PoseTracker.update``, seeded by
  the last pose, 1-2 Newton updates), reference against compiled, over a recorded motion.
- ``planner``: ``MotionPlanner.step`` during a translation and during a rotating move,
  reference against compiled.
- ``compile``: the controller kernels' first compilation (``limb_law.warm_up()`` in a fresh
  process with an empty numba cache) and their load from that cache (a second fresh
  process), seconds, each after ``import numba`` (timed apart).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from smc_stewart.core.dual_stage import MODES, make_limb_controller
from smc_stewart.core.dual_stage_limb import DualStageLimbPlant
from smc_stewart.core.params import load_params
from smc_stewart.core.simulation import sigmoid_profile
from smc_stewart.interfaces import BASE_FRAME, N_LIMBS

PERIOD_S = 1e-3
AMPLITUDES_M = np.array([2e-6, 9e-6, 50e-6, 0.3e-3, 1.0e-3, 1.5e-3])


def _params() -> dict[str, Any]:
    return load_params(('system', 'platform', 'limb', 'controller'))


def _recorded_inputs(params: dict[str, Any], steps: int) -> list[tuple[np.ndarray, ...]]:
    """``(r, rdot, macro, tip)`` of each tick of a reference closed loop, 6 limbs."""
    reference = {**params, 'core.implementation': 'reference'}
    controller = make_limb_controller(reference, N_LIMBS, PERIOD_S, 'smc_dob_dual')
    plant = DualStageLimbPlant.from_params(reference, N_LIMBS, PERIOD_S, seed=1)
    move_s = max(0.5, 0.5 * steps * PERIOD_S)
    r, rd = sigmoid_profile(
        AMPLITUDES_M, move_s, PERIOD_S, start_s=0.2, total_s=steps * PERIOD_S, n=N_LIMBS
    )
    r_rows, rd_rows = np.ascontiguousarray(r.T), np.ascontiguousarray(rd.T)
    acting = (np.zeros(N_LIMBS), plant.applied_voltage_v)
    inputs = []
    for k in range(steps):
        macro, tip = plant.measure()
        inputs.append((r_rows[k], rd_rows[k], macro, tip))
        commands = controller.step(r_rows[k], rd_rows[k], macro, tip)
        plant.step(*acting)
        acting = commands
    return inputs


def _timer_us(samples: int = 5000) -> float:
    """Median cost of an empty ``thread_time_ns`` block (us)."""
    clock = time.thread_time_ns
    costs = []
    for _ in range(samples):
        start = clock()
        costs.append(clock() - start)
    return float(np.median(costs)) / 1e3


VARIANTS = ('reference_n1', 'reference_n6', 'compiled_n1', 'compiled_n6', 'step_one')


def _variant(params: dict[str, Any], name: str, mode: str):
    """``(function, arguments of tick k)`` of one variant of :func:`controller`."""
    implementation = name.split('_')[0] if name != 'step_one' else 'compiled'
    n = N_LIMBS if name.endswith('n6') else 1
    law = make_limb_controller({**params, 'core.implementation': implementation}, n, PERIOD_S, mode)
    if name == 'step_one':
        return law.step_one, lambda inputs: tuple(float(x[0]) for x in inputs)
    if n == 1:
        return law.step, lambda inputs: tuple(x[:1] for x in inputs)
    return law.step, lambda inputs: inputs


def controller(steps: int) -> dict[str, Any]:
    """Limb-controller tick per mode: reference vs compiled ``step`` (n = 1, 6), ``step_one``.

    ``interleaved``: every variant each tick, in a new random order (none always runs right
    after the reference's hundreds of numpy calls, whose cold caches cost the next call
    1-2 us, nor always after a compiled one); ``back_to_back``: each variant alone over the
    same ticks (warm caches, as a loop doing nothing else).
    """
    params = _params()
    inputs = _recorded_inputs(params, steps)
    clock = time.thread_time_ns
    timer_us = _timer_us()

    def medians(samples: dict[str, list[int]]) -> dict[str, float]:
        return {
            f'{name}_us': round(float(np.median(values)) / 1e3 - timer_us, 2)
            for name, values in samples.items()
        }

    out: dict[str, Any] = {'steps': steps, 'timer_us': round(timer_us, 3), 'modes': {}}
    for mode in MODES:
        variants = {name: _variant(params, name, mode) for name in VARIANTS}
        samples: dict[str, list[int]] = {name: [] for name in VARIANTS}
        order = np.random.default_rng(0)
        for tick in inputs:
            for index in order.permutation(len(VARIANTS)):
                name = VARIANTS[index]
                step, arguments = variants[name]
                args = arguments(tick)
                start = clock()
                step(*args)
                samples[name].append(clock() - start)
        alone: dict[str, list[int]] = {}
        for name in VARIANTS:
            step, arguments = _variant(params, name, mode)
            alone[name] = []
            for tick in inputs:
                args = arguments(tick)
                start = clock()
                step(*args)
                alone[name].append(clock() - start)
        out['modes'][mode] = {'interleaved': medians(samples), 'back_to_back': medians(alone)}
    return out


def _alternating(variants: dict[str, Callable[[int], Any]], steps: int) -> dict[str, float]:
    """Median thread CPU time (us, net of the timer) of each variant's call at tick k, the
    variants taking turns every tick."""
    clock = time.thread_time_ns
    timer_us = _timer_us()
    samples: dict[str, list[int]] = {name: [] for name in variants}
    for k in range(steps):
        for name, call in variants.items():
            start = clock()
            call(k)
            samples[name].append(clock() - start)
    return {
        f'{name}_us': round(float(np.median(v)) / 1e3 - timer_us, 2) for name, v in samples.items()
    }


def plant(steps: int) -> dict[str, Any]:
    """Six simulated limbs, step + measure, under one recorded command sequence."""
    from smc_stewart.core.dual_stage_limb import make_limb_plant

    params = _params()
    t = np.arange(steps) * PERIOD_S
    current = 0.05 * np.sin(2 * np.pi * 2.0 * t)[:, None] * np.ones(N_LIMBS)
    voltage = 50.0 + 30.0 * np.sin(2 * np.pi * 5.0 * t)[:, None] * np.ones(N_LIMBS)
    plants = {
        impl: make_limb_plant({**params, 'core.implementation': impl}, N_LIMBS, PERIOD_S, 0)
        for impl in ('reference', 'compiled')
    }

    def tick(p):
        def call(k: int) -> None:
            p.step(current[k], voltage[k])
            p.measure()

        return call

    return {'steps': steps, **_alternating({i: tick(p) for i, p in plants.items()}, steps)}


def kinematics(steps: int) -> dict[str, Any]:
    """The bridge's measured-pose forward kinematics per tick, over a recorded motion."""
    from smc_stewart.core.geometry import PlatformGeometry
    from smc_stewart.core.kinematics import Pose, PoseTracker, limb_lengths
    from smc_stewart.core.rotations import rpy_to_matrix

    geometry = PlatformGeometry.from_params(_params())
    t = np.arange(steps) * PERIOD_S
    home = geometry.home_position_m
    lengths = [
        limb_lengths(
            geometry,
            home + np.array([1e-4 * np.sin(2 * np.pi * tk), 5e-5 * np.cos(2 * np.pi * tk), 0.0]),
            rpy_to_matrix(np.array([0.0, 0.0, 1e-3 * np.sin(2 * np.pi * tk)])),
        )
        for tk in t
    ]
    trackers = {i: PoseTracker(geometry, i) for i in ('reference', 'compiled')}
    for tracker in trackers.values():
        tracker.reset(Pose.home(geometry))

    def tick(tracker):
        return lambda k: tracker.update(lengths[k])

    return {'steps': steps, **_alternating({i: tick(tr) for i, tr in trackers.items()}, steps)}


def planner(steps: int) -> dict[str, Any]:
    """``MotionPlanner.step`` during a translation and a rotating move (1 s each)."""
    from smc_stewart.core.motion_planner import MotionPlanner
    from smc_stewart.core.rotations import matrix_to_quaternion, rpy_to_matrix

    params = load_params(('system', 'platform', 'trajectory'))
    out: dict[str, Any] = {'steps': steps}
    for move, rpy in (('translation', (0.0, 0.0, 0.0)), ('rotating', (0.0, 0.0, 0.01))):
        planners = {}
        for impl in ('reference', 'compiled'):
            planner = MotionPlanner.from_params({**params, 'core.implementation': impl})
            goal = planner.geometry.home_position_m + np.array([2e-4, 0.0, 0.0])
            planner.submit(
                goal, matrix_to_quaternion(rpy_to_matrix(np.array(rpy))), BASE_FRAME, 0.0
            )
            planners[impl] = planner

        def tick(planner):
            return lambda k: planner.step(k * PERIOD_S)

        out[move] = _alternating({i: tick(p) for i, p in planners.items()}, steps)
    return out


_COMPILE_PROBE = """
import json, time
start = time.perf_counter()
import numba
numba_s = time.perf_counter() - start
start = time.perf_counter()
from smc_stewart.core.compiled import limb_law
limb_law.warm_up()
print(json.dumps({'import_numba_s': numba_s, 'warm_up_s': time.perf_counter() - start}))
"""


def compile_times(steps: int) -> dict[str, Any]:
    """First compilation of the controller kernels and their load from the cache (s)."""
    del steps
    with tempfile.TemporaryDirectory(prefix='smc_stewart_numba_cache_') as cache:
        env = {**os.environ, 'NUMBA_CACHE_DIR': cache}
        runs = []
        for _ in range(2):
            done = subprocess.run(
                [sys.executable, '-c', _COMPILE_PROBE],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
    first, cached = runs
    return {
        'limb_law_first_compile_s': round(first['warm_up_s'], 2),
        'limb_law_cached_load_s': round(cached['warm_up_s'], 3),
        'import_numba_s': round(cached['import_numba_s'], 3),
    }


SECTIONS: dict[str, Callable[[int], dict[str, Any]]] = {
    'controller': controller,
    'plant': plant,
    'kinematics': kinematics,
    'planner': planner,
    'compile': compile_times,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=3000, help='ticks timed per variant')
    parser.add_argument(
        '--section', action='append', choices=sorted(SECTIONS), help='default: every section'
    )
    args = parser.parse_args()
    names = args.section or list(SECTIONS)
    print(json.dumps({name: SECTIONS[name](args.steps) for name in names}, indent=2))


if __name__ == '__main__':
    main()
