"""``python -m smc_stewart.core.compiled [--module NAME]``: compile kernels into the on-disk
cache: every module, in one process per CPU (:func:`~smc_stewart.core.compiled.
warm_up_in_processes`), or only module NAME in this process."""

import argparse
import importlib
import time

from smc_stewart.core.compiled import KERNEL_MODULES, warm_up_in_processes

parser = argparse.ArgumentParser(prog='python -m smc_stewart.core.compiled')
parser.add_argument('--module', choices=KERNEL_MODULES, help='only this module, in this process')
args = parser.parse_args()
if args.module:
    start = time.perf_counter()
    importlib.import_module(f'smc_stewart.core.compiled.{args.module}').warm_up()
    print(f'smc_stewart {args.module} kernels ready in {time.perf_counter() - start:.2f} s')
else:
    print(f'smc_stewart kernels ready in {warm_up_in_processes():.2f} s')
