"""Compiled per-tick kernels (numba) for the core's hot path, checked against the reference.

The readable numpy classes of :mod:`smc_stewart.core` are the reference implementation; the
kernels here compute the same thing with the same operations in the same order, compiled
by numba (``njit``) so that one tick costs microseconds instead of the hundreds of numpy calls
on 6-element arrays the reference makes. Tests run both side by side over long closed-loop
runs and require the same outputs to a relative 1e-12 (``test/test_compiled_*.py``).

Which one runs is the parameter ``core.implementation`` (``config/system.yaml``):
``compiled`` (the default of ``config/system.yaml``) or ``reference``. See
:func:`implementation`.

Kernel conventions (every module in this package):

- ``@kernel`` (below): ``numba.njit`` with an on-disk cache (``cache=True``: compiled once per
  source version, loaded in ~0.1 s afterwards), ``nogil=True``, ``error_model='numpy'``
  (division by zero gives inf/nan as numpy does, no exception), no fast-math (IEEE
  operations in program order, so results match the reference to round-off).
- State lives in float64 arrays owned by a small Python class with the reference's API
  (``reset`` / ``step`` / ...); the kernel takes the arrays and updates them in place.
- :func:`warm_up` compiles (or loads from the cache) every kernel with the argument types
  used at run time, so a node does it at start-up, before its loop runs.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

__all__ = ['IMPLEMENTATIONS', 'implementation', 'kernel', 'warm_up', 'warm_up_in_processes']

IMPLEMENTATIONS = ('compiled', 'reference')
# Modules of this package whose ``warm_up()`` compiles their kernels, the longest to compile
# first (limb_law ~16 s, kinematics ~14 s, limb_plant ~4 s into an empty cache here).
KERNEL_MODULES: tuple[str, ...] = ('limb_law', 'kinematics', 'limb_plant')


def kernel(func=None, **options):
    """``numba.njit`` with this package's conventions (see the module docstring)."""
    import numba

    settings = {'cache': True, 'nogil': True, 'error_model': 'numpy', 'fastmath': False}
    settings.update(options)
    if func is None:
        return lambda f: numba.njit(**settings)(f)
    return numba.njit(**settings)(func)


def implementation(params: Mapping[str, Any]) -> str:
    """``core.implementation`` of ``params``, validated.

    ``config/system.yaml`` sets it (``compiled``); parameters without the key (a caller that
    builds core objects from ``limb.yaml`` alone) get the ``reference`` core.
    """
    from smc_stewart.core.params import require_str

    return require_str(params, 'core.implementation', 'reference', choices=IMPLEMENTATIONS)


def warm_up(only_loaded: bool = False) -> float:
    """Compile (or load from the on-disk cache) every kernel; the seconds it took.

    ``only_loaded``: only the kernel modules some object of this process already imported
    (a node process whose parameters chose the reference core then never loads numba).
    """
    import sys
    import time

    start = time.perf_counter()
    for name in KERNEL_MODULES:
        module_name = f'{__name__}.{name}'
        if only_loaded and module_name not in sys.modules:
            continue
        importlib.import_module(module_name).warm_up()
    return time.perf_counter() - start


def warm_up_in_processes(workers: int | None = None) -> float:
    """Compile every kernel into the on-disk cache, the modules in ``workers`` processes at
    once (default: one per CPU), each ``python -m smc_stewart.core.compiled --module NAME``;
    the seconds it took. numba compiles in one thread, so on two cores an empty cache fills
    in about half the time of :func:`warm_up`. RuntimeError with a module's error output if
    one fails.
    """
    import os
    import subprocess
    import sys
    import time
    from concurrent.futures import ThreadPoolExecutor

    workers = max(1, workers or os.cpu_count() or 1)
    start = time.perf_counter()

    def compile_module(name: str) -> None:
        done = subprocess.run(
            [sys.executable, '-m', __name__, '--module', name],
            capture_output=True,
            text=True,
            check=False,
        )
        if done.returncode != 0:
            raise RuntimeError(f'compiling the {name} kernels failed:\n{done.stderr[-4000:]}')

    with ThreadPoolExecutor(min(workers, len(KERNEL_MODULES))) as pool:
        list(pool.map(compile_module, KERNEL_MODULES))
    return time.perf_counter() - start
