"""A drawing of the configured platform for the documentation (``docs/platform.png``).

The base and platform joints of ``config/platform.yaml`` (thesis Table 6.1) at the home pose,
the six limbs between them, numbered as the nodes number them (``limb_1`` .. ``limb_6``),
and the base frame's axes (REP 103: x forward, z up). Drawn from
:class:`~smc_stewart.core.geometry.PlatformGeometry`, so it shows the geometry the package
runs, not a picture of it.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from smc_stewart.core.geometry import PlatformGeometry


def draw_platform(params: Mapping[str, Any], out_png: str | os.PathLike) -> None:
    """Write a 3-D drawing of the platform at its home pose to ``out_png``."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    geometry = PlatformGeometry.from_params(params)
    base = np.asarray(geometry.base_joints_m)
    top = np.asarray(geometry.platform_joints_m) + geometry.home_position_m
    lo_m, hi_m = geometry.min_elongation_m, geometry.max_elongation_m
    fig = plt.figure(figsize=(6.0, 5.0))
    ax = fig.add_subplot(projection='3d')
    for ring, colour, label in ((base, '0.35', 'base'), (top, 'tab:blue', 'platform')):
        closed = np.vstack([ring, ring[:1]])
        ax.plot(*closed.T, color=colour, lw=2.0, label=f'{label} joints')
        ax.scatter(*ring.T, color=colour, s=18)
    for i, (b, p) in enumerate(zip(base, top, strict=True), start=1):
        ax.plot(*np.vstack([b, p]).T, color='tab:orange', lw=3.0)
        mid = 0.55 * p + 0.45 * b
        ax.text(*mid, f' {i}', color='tab:orange', fontsize=9)
    reach = float(np.max(np.abs(base[:, :2])))
    for axis, colour, name in ((0, 'tab:red', 'x'), (1, 'tab:green', 'y'), (2, 'tab:blue', 'z')):
        tip = np.zeros(3)
        tip[axis] = 0.4 * reach
        ax.quiver(0, 0, 0, *tip, color=colour, lw=1.5, arrow_length_ratio=0.15)
        ax.text(*(1.1 * tip), name, color=colour)
    ax.set_box_aspect((1.0, 1.0, geometry.home_height_m / (2 * reach)))
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_zlabel('z (m)')
    ax.view_init(elev=18, azim=-60)
    ax.set_title(
        f'Home pose: platform centre at z = {geometry.home_height_m:.3f} m; '
        f'limbs {np.max(geometry.home_lengths_m):.3f} m long, elongation '
        f'{1e3 * np.min(lo_m):+.2f} to {1e3 * np.max(hi_m):+.2f} mm',
        fontsize=9,
    )
    ax.legend(loc='upper left', fontsize=8)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
