"""CANopen bus load of the configured PDO layout, on the buses the back-end supports.

Not a measurement: :class:`smc_stewart.hardware.canopen_layout.CanopenLayout` counts the
worst-case frame times of one loop cycle (SYNC and every PDO, stuff bits included;
:mod:`smc_stewart.hardware.bus_load`) from ``config/canopen.yaml``, as the back-end does
when it starts. ``smc-stewart bench canopen`` prints :func:`bus_load_table` as JSON.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ['LAYOUTS', 'bus_load_table']

# (name, description, canopen.* overrides of config/canopen.yaml)
LAYOUTS: tuple[tuple[str, str, dict], ...] = (
    ('classic', 'classic CAN 1 Mbit/s', {'bus.fd': False}),
    ('fd', 'CAN FD 1/8 Mbit/s (default)', {}),
    ('fd_io_per_limb', 'CAN FD 1/8 Mbit/s, one I/O module per limb',
     {'io.node_ids': [11, 12, 13, 14, 15, 16]}),
)  # fmt: skip
LAYOUT_RATE_HZ = 1.0  # the layouts are built at this rate: the cycle does not depend on it


def bus_load_table(params_files: Sequence[str] = ()) -> dict:
    """Frames and worst-case bus time of one cycle per layout of :data:`LAYOUTS`, the load
    at the configured ``rate_hz`` and the highest rate within ``canopen.bus.max_utilisation``.
    """
    from smc_stewart.core.params import load_params
    from smc_stewart.hardware.canopen_layout import CanopenLayout

    base = load_params(('system', 'limb', 'canopen'), params_files)
    rate_hz = float(base['rate_hz'])
    rows = []
    for name, description, overrides in LAYOUTS:
        params = {**base, 'rate_hz': LAYOUT_RATE_HZ}
        params.update({f'canopen.{key}': value for key, value in overrides.items()})
        load = CanopenLayout(params).load
        rows.append({
            'layout': name,
            'bus': description,
            'frames_per_cycle': load.frames,
            'cycle_time_us': load.cycle_time_s * 1e6,
            'utilisation_at_rate': load.utilisation(rate_hz),
            'max_utilisation': load.max_utilisation,
            'max_rate_hz': load.max_rate_hz,
        })  # fmt: skip
    return {'rate_hz': rate_hz, 'layouts': rows}
