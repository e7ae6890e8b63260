"""``python -m smc_stewart.core.compiled``: compile every kernel into the on-disk cache."""

from smc_stewart.core.compiled import warm_up

print(f'smc_stewart kernels ready in {warm_up():.2f} s')
