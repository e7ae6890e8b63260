#!/usr/bin/env python3
"""Kept for earlier command lines: the kinematics figures are ``smc-stewart bench kinematics``
(:mod:`smc_stewart.benchmarks.kinematics`), which takes the same options.

Usage: ``.venv/bin/python scripts/bench_kinematics.py [--poses N] [--repeats R] [--seed S]``
"""

import sys

from smc_stewart.cli import main

if __name__ == '__main__':
    sys.exit(main(['bench', 'kinematics', *sys.argv[1:]]))
