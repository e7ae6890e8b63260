"""Cost of the core limb models: one plant step (6 limbs) and one limb-controller step.

Usage: ``.venv/bin/python scripts/bench_limb_core.py [--steps N]``. Prints the median and
90th percentile of ``DualStageLimbPlant.step`` + ``measure`` for six limbs (with the
configured sub-steps) and of ``make_limb_controller(..., n_limbs=1).step`` in each mode.
Times are thread CPU time, so other load on the machine does not inflate them.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from smc_stewart.core.dual_stage import MODES, make_limb_controller
from smc_stewart.core.dual_stage_limb import DualStageLimbPlant
from smc_stewart.core.params import load_params


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=5000)
    args = parser.parse_args()
    params = load_params(('system', 'limb'))
    period_s = 1.0 / params['rate_hz']
    plant = DualStageLimbPlant.from_params(params, 6, period_s)
    controllers = {mode: make_limb_controller(params, 1, period_s, mode) for mode in MODES}
    phase = np.arange(6)
    plant_s = []
    ctrl_s: dict[str, list[float]] = {mode: [] for mode in MODES}
    for k in range(args.steps):
        current = 0.05 * np.sin(0.01 * k + phase)
        voltage = 40.0 + 5.0 * np.sin(0.02 * k + phase)
        t0 = time.thread_time()
        plant.step(current, voltage)
        macro, tip = plant.measure()
        plant_s.append(time.thread_time() - t0)
        ref = np.array([1e-6 * np.sin(0.01 * k)])
        ref_rate = np.array([1e-5 * np.cos(0.01 * k)])
        for mode, ctrl in controllers.items():
            t0 = time.thread_time()
            ctrl.step(ref, ref_rate, macro[:1], tip[:1])
            ctrl_s[mode].append(time.thread_time() - t0)
    substeps = params['plant.substeps']
    print(
        f'plant step, 6 limbs, {substeps} sub-steps, incl. measure: '
        f'median {np.median(plant_s) * 1e6:.0f} us, p90 {np.percentile(plant_s, 90) * 1e6:.0f} us'
    )
    for mode, samples in ctrl_s.items():
        print(
            f'controller step, 1 limb, {mode}: median {np.median(samples) * 1e6:.0f} us, '
            f'p90 {np.percentile(samples, 90) * 1e6:.0f} us'
        )


if __name__ == '__main__':
    main()
