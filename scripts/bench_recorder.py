#!/usr/bin/env python3
"""Kept for earlier command lines: the recorder throughput is ``smc-stewart bench recorder``
(:mod:`smc_stewart.benchmarks.recorder`), which takes the same options; ``--domain`` now
defaults to the environment's ROS_DOMAIN_ID.

Usage: ``.venv/bin/python scripts/bench_recorder.py [--duration 10] [--rate 1000]``
"""

import sys

from smc_stewart.cli import main

if __name__ == '__main__':
    sys.exit(main(['bench', 'recorder', *sys.argv[1:]]))
