"""Speed of the core-only closed-loop simulation: one platform, and a batch of perturbed ones.

Usage: ``.venv/bin/python scripts/bench_core_sim.py [--platforms N] [--mode MODE]
[--px M] [--spread S] [--seed K] [--repeats R] [--json]``.

The scenario is a ``bench tracking`` platform row: a p_x sigmoid (default 0.1 mm) from the
home pose, limb references by inverse kinematics, ``HOLD_BEFORE_S`` at rest before the move
and ``SETTLE_AFTER_S`` after it, one controller mode for every limb
(:func:`~smc_stewart.core.simulation.simulate_limb`: plants, sensors, controllers and the
one-period transport delay, tick by tick at ``rate_hz``).

(a) One platform (6 limbs, nominal plant): simulated seconds per CPU second and per wall
    second (median of ``--repeats`` runs).
(b) A batch of ``--platforms`` platforms in one ``simulate_limb`` call (6 x N limbs): a
    Monte Carlo of the true plant, each limb's ``plant.perturbation.mass_scale``,
    ``friction_scale`` and ``piezo_gain_scale`` drawn uniformly within ``1 +/- spread``
    (default 30 %) while every controller keeps the nominal design; platform-simulated
    seconds (platforms x simulated time) per CPU second and per wall second, and the spread
    of the batch's platform position errors (forward kinematics of the true limb lengths,
    as ``bench tracking``; computed after the timed run).

CPU time is the process's (``time.process_time``, every thread), wall time
``time.perf_counter``; both include building the plants and controllers. The simulation's
only BLAS calls are 2x2 products, which OpenBLAS does not split, yet its idle worker threads
still cost CPU (measured: +5-25 % of process CPU time): the script runs with
``OPENBLAS_NUM_THREADS=1`` unless the environment sets it (same results bit for bit).

A platform in the batch is not bit-for-bit the same run as that platform alone: its
tip-sensor noise comes from the batch's generator, and the rounding of numpy's 2x2 products
and the hysteresis increment's switch to Newton steps (taken for the whole batch) depend on
the batch size. The closed loop with its quantised sensors turns such last-bit differences
into percent-level changes of nanometre errors, as another noise seed does (one nominal
platform, p_x 0.1 mm: 4.41, 4.46, 4.48 nm for seeds 0, 1, 2).
"""

from __future__ import annotations

import argparse
import json
import os
import time

# Before numpy loads OpenBLAS (see the module docstring).
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import numpy as np

from smc_stewart.benchmarks.tracking import HOLD_BEFORE_S, platform_move
from smc_stewart.core.dual_stage import MODE_NAMES
from smc_stewart.core.params import load_params
from smc_stewart.core.simulation import simulate_limb
from smc_stewart.interfaces import N_LIMBS

PERTURBATION_KEYS = ('mass_scale', 'friction_scale', 'piezo_gain_scale')


def timed_run(params, mode, reference, rate, plant_params=None):
    """``simulate_limb`` with its process CPU and wall time (s)."""
    cpu0, wall0 = time.process_time(), time.perf_counter()
    res = simulate_limb(
        params, mode, reference, rate, evaluate_from_s=HOLD_BEFORE_S, plant_params=plant_params
    )
    return res, time.process_time() - cpu0, time.perf_counter() - wall0


def platform_rms_m(move, tip_position_m, window) -> np.ndarray:
    """RMS platform position error (m) of each platform; ``tip_position_m`` (P*6, N)."""
    platforms = tip_position_m.shape[0] // N_LIMBS
    tips = tip_position_m.reshape(platforms, N_LIMBS, -1).transpose(0, 2, 1)  # (P, N, 6)
    error = move.position_error_m(tips)[:, window]
    return np.sqrt(np.mean(error**2, axis=-1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--platforms', type=int, default=100, help='batch size (default 100)')
    parser.add_argument('--mode', default='smc_dob_dual', choices=MODE_NAMES)
    parser.add_argument('--px', type=float, default=0.1e-3, help='p_x move (m), default 0.1 mm')
    parser.add_argument('--spread', type=float, default=0.3, help='plant errors: 1 +/- spread')
    parser.add_argument('--seed', type=int, default=0, help='seed of the Monte Carlo draws')
    parser.add_argument('--repeats', type=int, default=3, help='single-platform runs (median)')
    parser.add_argument('--json', action='store_true', help='one JSON object instead of text')
    args = parser.parse_args()
    if args.platforms < 1 or not 0.0 <= args.spread < 1.0 or args.repeats < 1:
        parser.error('--platforms >= 1, 0 <= --spread < 1 and --repeats >= 1')

    params = load_params(('system', 'platform', 'limb'))
    period_s = 1.0 / params['rate_hz']
    move = platform_move(params, args.px)
    reference, rate = move.elongation_m, move.rate_m_s
    simulated_s = reference.shape[1] * period_s

    single = [timed_run(params, args.mode, reference, rate) for _ in range(args.repeats)]
    cpu_s = float(np.median([run[1] for run in single]))
    wall_s = float(np.median([run[2] for run in single]))
    single_rms = float(platform_rms_m(move, single[0][0].tip_position_m, single[0][0].window)[0])

    n = N_LIMBS * args.platforms
    rng = np.random.default_rng(args.seed)
    scales = {
        key: rng.uniform(1.0 - args.spread, 1.0 + args.spread, n) for key in PERTURBATION_KEYS
    }
    plant_params = {**params, **{f'plant.perturbation.{k}': v.tolist() for k, v in scales.items()}}
    batch_ref = np.tile(reference, (args.platforms, 1))
    batch_rate = np.tile(rate, (args.platforms, 1))
    res, batch_cpu_s, batch_wall_s = timed_run(
        params, args.mode, batch_ref, batch_rate, plant_params
    )
    rms = platform_rms_m(move, res.tip_position_m, res.window)
    worst = int(np.argmax(rms))
    worst_limbs = slice(N_LIMBS * worst, N_LIMBS * (worst + 1))

    result = {
        'mode': args.mode,
        'openblas_num_threads': os.environ['OPENBLAS_NUM_THREADS'],
        'px_m': args.px,
        'simulated_s': simulated_s,
        'single_platform': {
            'cpu_s': cpu_s,
            'wall_s': wall_s,
            'simulated_s_per_cpu_s': simulated_s / cpu_s,
            'simulated_s_per_wall_s': simulated_s / wall_s,
            'us_per_tick_cpu': cpu_s / reference.shape[1] * 1e6,
            'rms_error_m': single_rms,
        },
        'batch': {
            'platforms': args.platforms,
            'spread': args.spread,
            'cpu_s': batch_cpu_s,
            'wall_s': batch_wall_s,
            'platform_s_per_cpu_s': args.platforms * simulated_s / batch_cpu_s,
            'platform_s_per_wall_s': args.platforms * simulated_s / batch_wall_s,
            'rms_error_median_m': float(np.median(rms)),
            'rms_error_p90_m': float(np.percentile(rms, 90)),
            'rms_error_worst_m': float(rms[worst]),
            'worst_platform_scales': {
                k: [round(float(x), 3) for x in v[worst_limbs]] for k, v in scales.items()
            },
        },
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    s, b = result['single_platform'], result['batch']
    print(
        f'{args.mode}, p_x {args.px * 1e3:g} mm sigmoid, {simulated_s:g} s simulated at '
        f'{params["rate_hz"]:g} Hz (OPENBLAS_NUM_THREADS={result["openblas_num_threads"]})'
    )
    print(
        f'(a) one platform (6 limbs): {s["simulated_s_per_cpu_s"]:.2f} simulated s per CPU s, '
        f'{s["simulated_s_per_wall_s"]:.2f} per wall s ({s["us_per_tick_cpu"]:.0f} us CPU per '
        f'tick, median of {args.repeats}); platform rms error {s["rms_error_m"] * 1e9:.2f} nm'
    )
    print(
        f'(b) {args.platforms} platforms in one run, plant errors within +/-{args.spread:.0%}: '
        f'{b["platform_s_per_cpu_s"]:.1f} platform-simulated s per CPU s, '
        f'{b["platform_s_per_wall_s"]:.1f} per wall s; platform rms error median '
        f'{b["rms_error_median_m"] * 1e9:.2f} nm, p90 {b["rms_error_p90_m"] * 1e9:.2f} nm, '
        f'worst {b["rms_error_worst_m"] * 1e9:.2f} nm'
    )


if __name__ == '__main__':
    main()
