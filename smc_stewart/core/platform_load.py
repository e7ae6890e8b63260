"""Limb axial forces from a load on the moving plate, through the Jacobian statics.

With the 6x6 kinematic Jacobian ``J`` of the platform (limb rates from the plate twist,
``ldot = J [v; omega]``, rows = limbs, computed by :mod:`smc_stewart.core.kinematics`),
virtual work gives the wrench the limbs exert on the plate, ``w = J^T F``; hence

.. math::

    F = J^{-T} w

``w`` = (force N, moment N m) the limbs must supply, in the base frame (e.g. ``+m g`` upward
to hold a payload of mass ``m``: minus the payload's gravity wrench); ``F`` = axial force of
each limb, positive pushing (extending). The plate then presses each limb with ``F`` along
its axis, which is the plant's ``external_force_n`` (positive compressing, (3.11)).
"""

from __future__ import annotations

import numpy as np

__all__ = ['limb_forces_from_wrench', 'holding_wrench']

STANDARD_GRAVITY_M_S2 = 9.80665  # m/s^2


def limb_forces_from_wrench(jacobian: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """``F = J^-T w`` (N), shape (6,).

    Parameters
    ----------
    jacobian : ndarray, shape (6, 6)
        Rows = limbs, columns = (vx, vy, vz, wx, wy, wz) of the plate twist (m, m/rad).
    wrench : ndarray, shape (6,)
        (Fx, Fy, Fz, Mx, My, Mz) the limbs must exert on the plate (N, N m).

    Raises
    ------
    ValueError
        Wrong shapes, non-finite input, or a singular Jacobian (the statics are undefined).
    """
    j = np.asarray(jacobian, dtype=float)
    w = np.asarray(wrench, dtype=float)
    if j.shape != (6, 6):
        raise ValueError(f'jacobian has shape {j.shape}: expected (6, 6)')
    if w.shape != (6,):
        raise ValueError(f'wrench has shape {w.shape}: expected (6,)')
    if not (np.all(np.isfinite(j)) and np.all(np.isfinite(w))):
        raise ValueError('jacobian and wrench must be finite')
    try:
        return np.linalg.solve(j.T, w)
    except np.linalg.LinAlgError as exc:
        raise ValueError('jacobian is singular: limb forces are undefined at this pose') from exc


def holding_wrench(
    mass_kg: float,
    centre_of_mass_m: np.ndarray | None = None,
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2,
) -> np.ndarray:
    """Wrench the limbs must exert to hold a payload (base frame, z up), shape (6,).

    ``centre_of_mass_m`` is the payload's centre of mass relative to the plate reference
    point, in the base frame (default: at the point).
    """
    if mass_kg < 0.0:
        raise ValueError(f'mass_kg = {mass_kg!r}: must be >= 0')
    force = np.array([0.0, 0.0, mass_kg * gravity_m_s2])
    r = np.zeros(3) if centre_of_mass_m is None else np.asarray(centre_of_mass_m, float)
    return np.concatenate([force, np.cross(r, force)])
