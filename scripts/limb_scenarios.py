"""Core-only limb scenarios (ARCHITECTURE.md section 4, items 1 and 2) at 1 kHz, 1-sample delay.

Usage: ``.venv/bin/python scripts/limb_scenarios.py [--params FILE]``. Prints one JSON object
per line with ``scenario, controller, rms_error_m, max_error_m`` (true tip error, after a
0.5 s hold; the piezo sine after its first second).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from smc_stewart.core.params import load_params
from smc_stewart.core.simulation import sigmoid_profile, simulate_limb

MODES = ('smc_dob_dual', 'smc_dob_single', 'pid_dual', 'pid_single')
SIGMOIDS = ((5e-6, 1.0), (50e-6, 0.5), (50e-6, 0.1), (0.5e-3, 1.0), (1.0e-3, 1.0), (1.5e-3, 1.0))


def _emit(scenario: str, controller: str, res) -> None:
    print(
        json.dumps(
            {
                'scenario': scenario,
                'controller': controller,
                'rms_error_m': float(res.rms_error_m[0]),
                'max_error_m': float(res.max_error_m[0]),
            }
        )
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--params', action='append', default=[], metavar='FILE')
    args = parser.parse_args()
    params = load_params(('system', 'limb'), args.params)
    ts = 1.0 / params['rate_hz']
    t = np.arange(int(3.0 / ts)) * ts
    w = 2.0 * np.pi
    r = (11e-6 + 11e-6 * np.sin(w * t))[None, :]
    _emit(
        'piezo_sine_1hz_11um',
        'smc_dob_piezo',
        simulate_limb(params, 'piezo', r, (11e-6 * w * np.cos(w * t))[None, :], 1.0),
    )
    for amplitude, duration in SIGMOIDS:
        ref, rate = sigmoid_profile(amplitude, duration, ts, start_s=0.5, total_s=1.0 + duration)
        name = f'sigmoid_{amplitude * 1e6:g}um_{duration:g}s'
        for mode in MODES:
            _emit(name, mode, simulate_limb(params, mode, ref, rate, evaluate_from_s=0.5))


if __name__ == '__main__':
    main()
