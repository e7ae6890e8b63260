"""Rotation conventions used by the platform: quaternions, REP-103 roll/pitch/yaw, ZYZ Euler.

Every function is vectorised over leading batch axes: a quaternion is ``(..., 4)``, a
rotation matrix ``(..., 3, 3)``, an angle triple or a rotation vector ``(..., 3)``.

Conventions
-----------
- Quaternions are ``(x, y, z, w)`` as in ROS ``geometry_msgs/Quaternion``; functions that
  return one return the representative with ``w >= 0``.
- Roll/pitch/yaw follow REP 103: fixed axes x, y, z, i.e.
  ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
- ZYZ Euler angles are the thesis's (phi, theta, psi) of eq. (6.35):
  ``R = Rz(phi) @ Ry(theta) @ Rz(psi)``.
- A matrix ``R`` maps platform-frame vectors to base-frame vectors (``^A R_B`` of eq. 6.2).
- Rotation vectors (axis times angle, rad) are the exponential coordinates of SO(3), used
  by the trajectory generator; :func:`right_jacobian` maps their rates to body angular
  velocity.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    'QUATERNION_NORM_TOLERANCE',
    'quaternion_error',
    'normalize_quaternion',
    'quaternion_to_matrix',
    'matrix_to_quaternion',
    'rpy_to_matrix',
    'matrix_to_rpy',
    'rpy_to_quaternion',
    'quaternion_to_rpy',
    'zyz_to_matrix',
    'matrix_to_zyz',
    'rotation_matrix_error',
    'hat',
    'rotvec_to_matrix',
    'matrix_to_rotvec',
    'right_jacobian',
    'right_jacobian_dot_times',
    'exp_with_rates',
]

# A quaternion whose norm differs from 1 by more than this is rejected rather than silently
# normalised: it is far beyond float32 round-off (~1e-7), so it signals a wrong message.
QUATERNION_NORM_TOLERANCE = 1e-6

# Below this angle (rad) the SO(3) coefficient functions use their Taylor series, where the
# closed forms lose digits to cancellation; both agree to ~1e-12 relative at the switch.
_SMALL_ANGLE_RAD = 0.5

# Below this sin(angle) the Euler angle extraction is at gimbal lock (one angle is free).
_GIMBAL_EPS = 1e-12


def quaternion_error(q) -> str:
    """Why ``q`` is not a usable unit quaternion, or ``''`` when it is.

    Parameters
    ----------
    q : array_like, shape (4,)
        Quaternion ``(x, y, z, w)``.

    Returns
    -------
    str
        Empty when ``q`` is finite with norm within :data:`QUATERNION_NORM_TOLERANCE` of 1,
        otherwise a sentence naming the problem and the value.
    """
    arr = np.asarray(q, dtype=float)
    if arr.shape != (4,):
        return f'quaternion must have 4 components (x, y, z, w), got shape {arr.shape}'
    if not np.all(np.isfinite(arr)):
        return f'quaternion {arr.tolist()} is not finite'
    with np.errstate(over='ignore'):  # a huge component is refused below, not warned about
        norm = float(np.linalg.norm(arr))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        return (
            f'quaternion {arr.tolist()} has norm {norm:.9g}, expected 1 within '
            f'{QUATERNION_NORM_TOLERANCE:g}'
        )
    return ''


def normalize_quaternion(q) -> np.ndarray:
    """Validate (see :func:`quaternion_error`) and normalise one quaternion, raising ValueError."""
    reason = quaternion_error(q)
    if reason:
        raise ValueError(reason)
    arr = np.asarray(q, dtype=float)
    return arr / np.linalg.norm(arr)


def quaternion_to_matrix(q) -> np.ndarray:
    """Rotation matrix ``(..., 3, 3)`` of quaternions ``(..., 4)`` in ``(x, y, z, w)`` order.

    The quaternion is normalised first (validate with :func:`quaternion_error` beforehand
    when the input comes from a user).
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    rows = [
        [1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)],
        [2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)],
        [2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def matrix_to_quaternion(R) -> np.ndarray:
    """Quaternion ``(..., 4)`` ``(x, y, z, w)``, ``w >= 0``, of rotation matrices ``(..., 3, 3)``.

    Shepperd's method: the largest of the four squared components is computed from the
    diagonal and the other three from off-diagonal sums, so no branch loses precision.
    """
    R = np.asarray(R, dtype=float)
    if R.shape == (3, 3):
        return _matrix_to_quaternion_single(R)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    trace = m00 + m11 + m22
    # Candidates: 4*w^2, 4*x^2, 4*y^2, 4*z^2 (each minus 1).
    diag = np.stack([trace, 2 * m00 - trace, 2 * m11 - trace, 2 * m22 - trace], axis=-1)
    pick = np.argmax(diag, axis=-1)
    s = 2.0 * np.sqrt(np.maximum(1.0 + np.take_along_axis(diag, pick[..., None], -1)[..., 0], 0))
    d21 = R[..., 2, 1] - R[..., 1, 2]
    d02 = R[..., 0, 2] - R[..., 2, 0]
    d10 = R[..., 1, 0] - R[..., 0, 1]
    s01 = R[..., 0, 1] + R[..., 1, 0]
    s02 = R[..., 0, 2] + R[..., 2, 0]
    s12 = R[..., 1, 2] + R[..., 2, 1]
    # Components (x, y, z, w) for each choice of the largest component.
    cand = np.stack(
        [
            np.stack([d21 / s, d02 / s, d10 / s, 0.25 * s], axis=-1),  # w largest
            np.stack([0.25 * s, s01 / s, s02 / s, d21 / s], axis=-1),  # x largest
            np.stack([s01 / s, 0.25 * s, s12 / s, d02 / s], axis=-1),  # y largest
            np.stack([s02 / s, s12 / s, 0.25 * s, d10 / s], axis=-1),  # z largest
        ],
        axis=-2,
    )
    q = np.take_along_axis(cand, pick[..., None, None], -2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


def _matrix_to_quaternion_single(R: np.ndarray) -> np.ndarray:
    """Shepperd's method on one matrix with Python floats (the per-tick case; 20x faster
    than the batch code on a single matrix), the same branches as the batch code."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = R.tolist()
    trace = m00 + m11 + m22
    diag = (trace, 2 * m00 - trace, 2 * m11 - trace, 2 * m22 - trace)
    pick = max(range(4), key=diag.__getitem__)  # first of equal maxima, as np.argmax
    s = 2.0 * math.sqrt(max(1.0 + diag[pick], 0.0))
    d21, d02, d10 = m21 - m12, m02 - m20, m10 - m01
    s01, s02, s12 = m01 + m10, m02 + m20, m12 + m21
    x, y, z, w = (
        (d21 / s, d02 / s, d10 / s, 0.25 * s),
        (0.25 * s, s01 / s, s02 / s, d21 / s),
        (s01 / s, 0.25 * s, s12 / s, d02 / s),
        (s02 / s, s12 / s, 0.25 * s, d10 / s),
    )[pick]
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    sign = -1.0 if w < 0 else 1.0
    return np.array([x, y, z, w]) * (sign / norm)


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack(r, -1) for r in ([o, z, z], [z, c, -s], [z, s, c])], -2)


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack(r, -1) for r in ([c, z, s], [z, o, z], [-s, z, c])], -2)


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack(r, -1) for r in ([c, -s, z], [s, c, z], [z, z, o])], -2)


def rpy_to_matrix(rpy_rad) -> np.ndarray:
    """REP-103 ``R = Rz(yaw) Ry(pitch) Rx(roll)`` of ``(..., 3)`` (roll, pitch, yaw), rad."""
    rpy = np.asarray(rpy_rad, dtype=float)
    return _rz(rpy[..., 2]) @ _ry(rpy[..., 1]) @ _rx(rpy[..., 0])


def matrix_to_rpy(R) -> np.ndarray:
    """REP-103 (roll, pitch, yaw) ``(..., 3)`` in rad of rotation matrices ``(..., 3, 3)``.

    Pitch is in [-pi/2, pi/2], roll and yaw in (-pi, pi]. At gimbal lock (pitch = +/-pi/2)
    only roll -/+ yaw is defined; roll is then set to 0.
    """
    R = np.asarray(R, dtype=float)
    cos_pitch = np.hypot(R[..., 0, 0], R[..., 1, 0])
    pitch = np.arctan2(-R[..., 2, 0], cos_pitch)
    locked = cos_pitch < _GIMBAL_EPS
    roll = np.where(locked, 0.0, np.arctan2(R[..., 2, 1], R[..., 2, 2]))
    yaw = np.where(
        locked,
        np.arctan2(-R[..., 0, 1], R[..., 1, 1]),
        np.arctan2(R[..., 1, 0], R[..., 0, 0]),
    )
    return np.stack([roll, pitch, yaw], axis=-1)


def rpy_to_quaternion(rpy_rad) -> np.ndarray:
    """Quaternion ``(x, y, z, w)``, ``w >= 0``, of REP-103 roll/pitch/yaw ``(..., 3)`` (rad)."""
    rpy = np.asarray(rpy_rad, dtype=float)
    hr, hp, hy = rpy[..., 0] / 2, rpy[..., 1] / 2, rpy[..., 2] / 2
    cr, sr, cp, sp, cy, sy = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    q = np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )
    return np.where(q[..., 3:4] < 0, -q, q)


def quaternion_to_rpy(q) -> np.ndarray:
    """REP-103 (roll, pitch, yaw) ``(..., 3)`` in rad of quaternions ``(..., 4)``."""
    return matrix_to_rpy(quaternion_to_matrix(q))


def zyz_to_matrix(zyz_rad) -> np.ndarray:
    """Thesis eq. (6.35): ``R = Rz(phi) Ry(theta) Rz(psi)`` of ``(..., 3)`` (phi, theta, psi)."""
    a = np.asarray(zyz_rad, dtype=float)
    return _rz(a[..., 0]) @ _ry(a[..., 1]) @ _rz(a[..., 2])


def matrix_to_zyz(R) -> np.ndarray:
    """ZYZ Euler angles (phi, theta, psi) ``(..., 3)`` of eq. (6.35), theta in [0, pi].

    From (6.35): ``R[0,2] = c(phi) s(theta)``, ``R[1,2] = s(phi) s(theta)``,
    ``R[2,0] = -s(theta) c(psi)``, ``R[2,1] = s(theta) s(psi)``, ``R[2,2] = c(theta)``.
    When theta is 0 or pi (the home orientation is one such point) only phi +/- psi is
    defined; psi is then set to 0.
    """
    R = np.asarray(R, dtype=float)
    sin_theta = np.hypot(R[..., 0, 2], R[..., 1, 2])
    theta = np.arctan2(sin_theta, R[..., 2, 2])
    locked = sin_theta < _GIMBAL_EPS
    up = R[..., 2, 2] > 0
    phi_locked = np.where(
        up, np.arctan2(R[..., 1, 0], R[..., 0, 0]), np.arctan2(-R[..., 1, 0], -R[..., 0, 0])
    )
    phi = np.where(locked, phi_locked, np.arctan2(R[..., 1, 2], R[..., 0, 2]))
    psi = np.where(locked, 0.0, np.arctan2(R[..., 2, 1], -R[..., 2, 0]))
    return np.stack([phi, theta, psi], axis=-1)


def rotation_matrix_error(R, tol: float = 1e-9) -> str:
    """Why one ``(3, 3)`` array is not a rotation matrix (orthonormal, det +1), or ``''``."""
    arr = np.asarray(R, dtype=float)
    if arr.shape != (3, 3):
        return f'rotation matrix must have shape (3, 3), got {arr.shape}'
    if not np.all(np.isfinite(arr)):
        return 'rotation matrix is not finite'
    deviation = float(np.max(np.abs(arr.T @ arr - np.eye(3))))
    if deviation > tol:
        return f'rotation matrix is not orthonormal (max |R^T R - I| = {deviation:.3g} > {tol:g})'
    if np.linalg.det(arr) < 0:
        return 'rotation matrix has determinant -1 (a reflection, not a rotation)'
    return ''


def hat(v) -> np.ndarray:
    """Skew-symmetric cross-product matrix ``(..., 3, 3)`` of vectors ``(..., 3)``."""
    v = np.asarray(v, dtype=float)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    o = np.zeros_like(x)
    return np.stack([np.stack(r, -1) for r in ([o, -z, y], [z, o, -x], [-y, x, o])], -2)


def _series(t2, coefficients):
    """Horner evaluation of ``sum_k c_k t2^k``."""
    out = np.zeros_like(t2)
    for c in reversed(coefficients):
        out = out * t2 + c
    return out


_TERMS = range(9)
# Taylor coefficients in t^2 of a, b, ca, cb (see _coefficients), from the sine and cosine
# series: a = sum (-1)^k t^2k / (2k+2)!, b = sum (-1)^k t^2k / (2k+3)!, and their
# derivatives divided by t. Nine terms keep the truncation below 1e-16 up to 0.5 rad.
_A = [(-1) ** k / math.factorial(2 * k + 2) for k in _TERMS]
_B = [(-1) ** k / math.factorial(2 * k + 3) for k in _TERMS]
_CA = [(-1) ** (k + 1) * 2 * (k + 1) / math.factorial(2 * k + 4) for k in _TERMS]
_CB = [(-1) ** (k + 1) * 2 * (k + 1) / math.factorial(2 * k + 5) for k in _TERMS]


def _coefficients(theta):
    """SO(3) coefficient functions of the angle, accurate at every angle.

    Returns ``a = (1 - cos t)/t^2``, ``b = (t - sin t)/t^3``, ``ca = a'(t)/t`` and
    ``cb = b'(t)/t`` (the last two are needed for the time derivative of the Jacobian).
    Below :data:`_SMALL_ANGLE_RAD` the closed forms cancel catastrophically and the Taylor
    series are used; ``1 - cos t`` is always computed as ``2 sin^2(t/2)``.
    """
    t = np.asarray(theta, dtype=float)
    small = t < _SMALL_ANGLE_RAD
    ts = np.where(small, 1.0, t)  # a safe divisor on the small-angle branch
    t2 = t * t
    sin_t = np.sin(ts)
    one_minus_cos = 2 * np.sin(ts / 2) ** 2
    a = np.where(small, _series(t2, _A), one_minus_cos / ts**2)
    b = np.where(small, _series(t2, _B), (ts - sin_t) / ts**3)
    ca = np.where(small, _series(t2, _CA), (ts * sin_t - 2 * one_minus_cos) / ts**4)
    cb = np.where(small, _series(t2, _CB), (one_minus_cos * ts - 3 * (ts - sin_t)) / ts**5)
    return a, b, ca, cb


def rotvec_to_matrix(r) -> np.ndarray:
    """Exponential map: rotation matrix ``(..., 3, 3)`` of rotation vectors ``(..., 3)`` (rad).

    Rodrigues: ``R = I + s(t)/t [r]x + a(t) [r]x^2`` with ``t = |r|``.
    """
    r = np.asarray(r, dtype=float)
    theta = np.linalg.norm(r, axis=-1)
    a, b, _, _ = _coefficients(theta)
    sinc = 1 - theta**2 * b  # sin(t)/t = 1 - t^2 b(t), accurate at small angles too
    K = hat(r)
    return np.eye(3) + sinc[..., None, None] * K + a[..., None, None] * (K @ K)


def matrix_to_rotvec(R) -> np.ndarray:
    """Logarithm map: rotation vectors ``(..., 3)`` (rad, angle in [0, pi]) of ``(..., 3, 3)``.

    Computed through the quaternion (``w >= 0``), which stays accurate near 0 and near pi.
    """
    q = matrix_to_quaternion(R)
    v = q[..., :3]
    n = np.linalg.norm(v, axis=-1)
    w = q[..., 3]
    angle = 2 * np.arctan2(n, w)
    small = n < 1e-8
    scale = np.where(small, 2 / np.where(w > 0, w, 1.0), angle / np.where(small, 1.0, n))
    return v * scale[..., None]


def right_jacobian(r) -> np.ndarray:
    """Right Jacobian ``(..., 3, 3)`` of SO(3) at rotation vectors ``r`` ``(..., 3)``.

    For ``R(t) = R0 exp(r(t))`` the body angular velocity is ``J_r(r) dr/dt`` with
    ``J_r = I - a(t) [r]x + b(t) [r]x^2``.
    """
    r = np.asarray(r, dtype=float)
    theta = np.linalg.norm(r, axis=-1)
    a, b, _, _ = _coefficients(theta)
    K = hat(r)
    return np.eye(3) - a[..., None, None] * K + b[..., None, None] * (K @ K)


def right_jacobian_dot_times(r, r_dot) -> np.ndarray:
    """``(d/dt J_r(r)) @ r_dot`` ``(..., 3)``: the Coriolis-like term of the body acceleration.

    Body angular acceleration is ``J_r(r) r_ddot + right_jacobian_dot_times(r, r_dot)``.
    Differentiating ``J_r r_dot = r_dot - a (r x r_dot) + b r x (r x r_dot)`` with
    ``d/dt a = ca (r . r_dot)`` and ``d/dt b = cb (r . r_dot)`` gives the result.
    """
    r = np.asarray(r, dtype=float)
    rd = np.asarray(r_dot, dtype=float)
    theta = np.linalg.norm(r, axis=-1)
    _, b, ca, cb = _coefficients(theta)
    rr = np.sum(r * rd, axis=-1)[..., None]
    c1 = _cross(r, rd)
    return (
        -ca[..., None] * rr * c1
        + cb[..., None] * rr * _cross(r, c1)
        + b[..., None] * (_cross(rd, c1))
    )


def _cross(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Cross product along the last axis (np.cross costs several times more)."""
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    y0, y1, y2 = y[..., 0], y[..., 1], y[..., 2]
    return np.stack([x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0], axis=-1)


def exp_with_rates(r, r_dot, r_ddot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``exp([r]x)``, body angular velocity and body angular acceleration in one pass.

    For ``R(t) = R0 exp([r(t)]x)``: ``omega_body = J_r(r) r_dot`` and
    ``alpha_body = J_r(r) r_ddot + (d/dt J_r) r_dot`` (see :func:`right_jacobian` and
    :func:`right_jacobian_dot_times`), sharing one evaluation of the coefficients.
    Shapes ``(..., 3, 3)``, ``(..., 3)``, ``(..., 3)``.
    """
    r = np.asarray(r, dtype=float)
    rd = np.asarray(r_dot, dtype=float)
    rdd = np.asarray(r_ddot, dtype=float)
    theta = np.linalg.norm(r, axis=-1)
    a, b, ca, cb = (c[..., None] for c in _coefficients(theta))
    sinc = 1 - theta[..., None] ** 2 * b

    def jr(v):  # J_r v = v - a (r x v) + b r x (r x v)
        rv = _cross(r, v)
        return v - a * rv + b * _cross(r, rv)

    K = hat(r)
    R = np.eye(3) + sinc[..., None] * K + a[..., None] * (K @ K)
    rr = np.sum(r * rd, axis=-1)[..., None]
    c1 = _cross(r, rd)
    coriolis = -ca * rr * c1 + cb * rr * _cross(r, c1) + b * _cross(rd, c1)
    return R, jr(rd), jr(rdd) + coriolis
