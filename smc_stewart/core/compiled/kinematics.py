"""Compiled per-tick kinematics: forward kinematics of one length set and the planner's sample.

- :func:`forward_kinematics_one`: :func:`~smc_stewart.core.kinematics.forward_kinematics`
  for one length set: the same
  Newton-Raphson on eq. (6.10) with the analytic Jacobian, ``p += dx[:3]``,
  ``R = exp([dx[3:]]x) R``, the same tolerance, iteration count, result
  (:class:`~smc_stewart.core.kinematics.FkResult`) and errors with the same messages. The
  kernel returns a status code; the exceptions are raised here, in Python.
- :func:`limb_references_one`: :func:`~smc_stewart.core.trajectory.limb_references` with
  ``check=False`` for one sample: elongations (6.33) and rates ``J [v; omega]``.
- :class:`PlannerKernels`: one compiled call per trajectory tick of
  :meth:`~smc_stewart.core.motion_planner.MotionPlanner.step`, the sample of
  :class:`~smc_stewart.core.trajectory.PoseTrajectory` (profile, Hermite terms and, for a
  rotating move, :func:`~smc_stewart.core.rotations.exp_with_rates`) and its limb references.

Same operations in the same order as the reference. Where the reference goes through BLAS /
LAPACK (``R @ b.T``, ``K @ K``, ``R0 @ R_rel``, ``J @ twist``, ``np.linalg.solve``), whose
kernels use FMA and their own summation order on this kind of machine, the kernels use the
plain sums ``x0 y0 + x1 y1 + x2 y2`` in index order: one evaluation agrees to an ulp or two,
and the forward kinematics' solutions to the pose error its tolerance allows (~1e-15).

The Newton step's 6x6 system is solved by a hand-written LU factorisation with partial
pivoting (row swaps, multipliers as divisions by the pivot), not numba's ``np.linalg.solve``.
Measured on 20000 Jacobians of the workspace: 0.27 us a solve against 0.78 us (numba copies
both operands to Fortran order and calls scipy's ``dgesv`` each time), and agreement with
numpy's ``np.linalg.solve`` to 3e-16 of ``|dx|``. Numba's ``solve`` is bit-identical to numpy's
here (the same OpenBLAS ``dgesv``), but it raises inside the kernel on a singular matrix or a
NaN, where the reference's messages need a status code; and the FK result is not bit-identical
anyway (``R @ b.T`` above). A zero pivot is the reference's ``LinAlgError`` ('Singular
matrix'; ``dgesv`` reports exactly a zero pivot too).
"""

from __future__ import annotations

import math

import numpy as np

from smc_stewart.core import rotations
from smc_stewart.core.compiled import kernel
from smc_stewart.core.geometry import N_LIMBS, PlatformGeometry
from smc_stewart.core.kinematics import (
    FK_MAX_ITERATIONS,
    FK_TOLERANCE_M,
    FkResult,
    ForwardKinematicsError,
    Pose,
    _mirrored,
    _not_converged,
)
from smc_stewart.core.trajectory import (
    PoseTrajectory,
    QuinticProfile,
    SigmoidProfile,
    TrajectorySample,
)

__all__ = [
    'PlannerKernels',
    'fk_arrays',
    'forward_kinematics_one',
    'limb_references_one',
    'one_length_set',
    'solve_pose',
    'warm_up',
]

# The exponent of ``x ** 2`` where the reference takes the power of a Python float or a numpy
# scalar: that is C ``pow(x, 2.0)``, which the C library may round one ulp away from ``x * x``
# (1 in ~1200 here). LLVM rewrites ``pow(x, 2.0)`` with a constant 2.0 into ``x * x``, so the
# kernels get the 2.0 as a run-time argument and keep the library call. (``x ** 2`` of an
# ndarray, 0-d included, is numpy's ``square``: ``x * x`` in the kernels.)
POWER_TWO = 2.0

# Status codes of _fk.
_OK = 0
_BAD_LENGTHS = 1
_BAD_TOLERANCE = 2
_NOT_CONVERGED = 3
_SINGULAR = 4
_DIVERGED = 5
_MIRRORED = 6
_BAD_ITERATIONS = 7

# Series coefficients of rotations._coefficients (a, b, ca, cb in t^2), and its switch angle.
_A = np.array(rotations._A)
_B = np.array(rotations._B)
_CA = np.array(rotations._CA)
_CB = np.array(rotations._CB)
_SMALL_ANGLE_RAD = rotations._SMALL_ANGLE_RAD

# Packed constants of a trajectory (_traj_constants).
_T = 0  # duration (s)
_DELTA = 1  # (6,) displacement in q = [p - p0; log(R0^T R)]
_V0 = 7  # (6,) start velocity in q coordinates
_A0 = 13  # (6,) start acceleration in q coordinates
_P0 = 19  # (3,) start position (m)
_R0 = 22  # (9,) start orientation, row-major
_ROTATES = 31  # 1.0 when the move rotates
_PROFILE = 32  # 0.0 sigmoid, 1.0 quintic
_STEEPNESS = 33  # k of the sigmoid
_TWO = 34  # POWER_TWO
_TRAJ_LEN = 35

# Layout of the planner's output buffer (_planner_tick).
_OUT_P = 0  # position (3,)
_OUT_R = 3  # rotation (9,), row-major
_OUT_V = 12  # linear velocity (3,)
_OUT_W = 15  # angular velocity (3,)
_OUT_A = 18  # linear acceleration (3,)
_OUT_ALPHA = 21  # angular acceleration (3,)
_OUT_ELONGATION = 24  # elongations (6,)
_OUT_RATE = 30  # elongation rates (6,)
_OUT_LEN = 36


# ---- forward kinematics -----------------------------------------------------------------


@kernel
def _rotvec_matrix(x, y, z, two, out):
    """rotations.rotvec_to_matrix: Rodrigues' formula for one rotation vector.

    ``two`` is 2.0, passed at run time (see :data:`POWER_TWO`).
    """
    theta2 = x * x + y * y + z * z
    if theta2 < 1e-8:
        s = 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0
        c = 0.5 - theta2 / 24.0
    else:
        theta = math.sqrt(theta2)
        s = math.sin(theta) / theta
        c = 2.0 * math.pow(math.sin(theta / 2) / theta, two)
    out[0, 0] = 1 - c * (y * y + z * z)
    out[0, 1] = c * x * y - s * z
    out[0, 2] = c * x * z + s * y
    out[1, 0] = c * x * y + s * z
    out[1, 1] = 1 - c * (x * x + z * z)
    out[1, 2] = c * y * z - s * x
    out[2, 0] = c * x * z - s * y
    out[2, 1] = c * y * z + s * x
    out[2, 2] = 1 - c * (x * x + y * y)


@kernel
def _lu_solve(A, b, x):
    """Solve ``A x = b`` (6x6, A and b overwritten) by LU with partial pivoting.

    Returns False at an exactly zero pivot (LAPACK's ``info > 0``). A NaN column passes the
    pivot test, so non-finite input gives a non-finite ``x``, as ``dgesv`` does.
    """
    n = A.shape[0]
    for col in range(n):
        pivot = col
        largest = abs(A[col, col])
        for row in range(col + 1, n):
            size = abs(A[row, col])
            if size > largest:
                largest = size
                pivot = row
        if A[pivot, col] == 0.0:
            return False
        if pivot != col:
            for k in range(n):
                tmp = A[col, k]
                A[col, k] = A[pivot, k]
                A[pivot, k] = tmp
            tmp = b[col]
            b[col] = b[pivot]
            b[pivot] = tmp
        diagonal = A[col, col]
        for row in range(col + 1, n):
            factor = A[row, col] / diagonal
            for k in range(col + 1, n):
                A[row, k] -= factor * A[col, k]
            b[row] -= factor * b[col]
    for row in range(n - 1, -1, -1):
        acc = b[row]
        for k in range(row + 1, n):
            acc -= A[row, k] * x[k]
        x[row] = acc / A[row, row]
    return True


@kernel
def _fk(a, b, L, p, R, tol, max_iterations, two):
    """Newton-Raphson of kinematics.forward_kinematics on ``p``, ``R`` in place.

    ``two`` is :data:`POWER_TWO`. Returns ``(status, iterations, residual)``.
    """
    for i in range(N_LIMBS):
        if not (np.isfinite(L[i]) and L[i] > 0.0):
            return _BAD_LENGTHS, 0, 0.0
    if not tol > 0.0:
        return _BAD_TOLERANCE, 0, 0.0
    if max_iterations < 0:
        return _BAD_ITERATIONS, 0, 0.0
    rb = np.empty((N_LIMBS, 3))
    d = np.empty((N_LIMBS, 3))
    lengths = np.empty(N_LIMBS)
    err = np.empty(N_LIMBS)
    J = np.empty((N_LIMBS, 6))
    dx = np.empty(6)
    rot = np.empty((3, 3))
    R_new = np.empty((3, 3))
    residual = 0.0
    step = 0
    for step in range(max_iterations + 1):
        residual = 0.0
        for i in range(N_LIMBS):
            for k in range(3):
                rb[i, k] = R[k, 0] * b[i, 0] + R[k, 1] * b[i, 1] + R[k, 2] * b[i, 2]
                d[i, k] = rb[i, k] + (p[k] - a[i, k])
            lengths[i] = math.sqrt(d[i, 0] * d[i, 0] + d[i, 1] * d[i, 1] + d[i, 2] * d[i, 2])
            e = L[i] - lengths[i]
            err[i] = e
            size = abs(e)
            # np.max propagates NaN: once NaN, the residual stays NaN
            if (size > residual or size != size) and residual == residual:
                residual = size
        if residual <= tol:
            break
        if step == max_iterations:
            return _NOT_CONVERGED, step, residual
        for i in range(N_LIMBS):
            u0 = d[i, 0] / lengths[i]
            u1 = d[i, 1] / lengths[i]
            u2 = d[i, 2] / lengths[i]
            J[i, 0] = u0
            J[i, 1] = u1
            J[i, 2] = u2
            J[i, 3] = rb[i, 1] * u2 - rb[i, 2] * u1
            J[i, 4] = rb[i, 2] * u0 - rb[i, 0] * u2
            J[i, 5] = rb[i, 0] * u1 - rb[i, 1] * u0
        if not _lu_solve(J, err, dx):
            return _SINGULAR, step, residual
        for k in range(6):
            if not np.isfinite(dx[k]):
                return _DIVERGED, step, residual
        for k in range(3):
            p[k] += dx[k]
        _rotvec_matrix(dx[3], dx[4], dx[5], two, rot)
        for i in range(3):
            for k in range(3):
                R_new[i, k] = rot[i, 0] * R[0, k] + rot[i, 1] * R[1, k] + rot[i, 2] * R[2, k]
        R[:, :] = R_new
    if p[2] <= 0.0:
        return _MIRRORED, step, residual
    return _OK, step, residual


class _GeometryArrays:
    """A geometry's constants as writable C-contiguous float64 arrays (kernel arguments)."""

    def __init__(self, geometry: PlatformGeometry):
        self.geometry = geometry
        self.base = np.array(geometry.base_joints_m, dtype=np.float64, order='C')
        self.platform = np.array(geometry.platform_joints_m, dtype=np.float64, order='C')
        self.home_lengths = np.array(geometry.home_lengths_m, dtype=np.float64, order='C')
        self.home_position = np.array(geometry.home_position_m, dtype=np.float64, order='C')


_CACHE: dict[int, _GeometryArrays] = {}
_CACHE_SIZE = 8


def fk_arrays(geometry: PlatformGeometry) -> _GeometryArrays:
    """The kernel arrays of ``geometry``, built on first use and cached (a few geometries)."""
    arrays = _CACHE.get(id(geometry))
    if arrays is None or arrays.geometry is not geometry:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        arrays = _CACHE[id(geometry)] = _GeometryArrays(geometry)
    return arrays


def _singular() -> ForwardKinematicsError:
    cause = np.linalg.LinAlgError('Singular matrix')
    error = ForwardKinematicsError(
        f'forward kinematics met a singular Jacobian (at or near a singularity): {cause}'
    )
    error.__cause__ = cause
    return error


def one_length_set(lengths_m) -> np.ndarray:
    """``lengths_m`` as a writable C-contiguous float64 (6,) copy, or ValueError."""
    L = np.array(lengths_m, dtype=np.float64)
    if L.shape != (N_LIMBS,):
        if L.shape[-1:] != (N_LIMBS,):
            raise ValueError(f'lengths_m must have shape (..., 6), got {L.shape}')
        raise ValueError(
            f'lengths_m must have shape (6,) (one length set), got {L.shape}: use '
            'kinematics.forward_kinematics for a batch'
        )
    return L


def solve_pose(
    arrays: _GeometryArrays,
    L: np.ndarray,
    p: np.ndarray,
    R: np.ndarray,
    tol_m: float,
    max_iterations: int,
) -> tuple[int, float]:
    """Solve for lengths ``L`` (6,) from the seed ``p`` (3,), ``R`` (3, 3), updated in place.

    ``L``, ``p`` and ``R`` are C-contiguous float64 arrays. Returns ``(iterations,
    residual_m)``; raises as :func:`forward_kinematics_one` (on an error ``p`` and ``R`` hold
    the last iterate).
    """
    status, step, residual = _fk(
        arrays.base, arrays.platform, L, p, R, float(tol_m), int(max_iterations), POWER_TWO
    )
    if status == _OK:
        return step, residual
    if status == _BAD_LENGTHS:
        raise ValueError(f'lengths_m must be finite and positive, got {L.tolist()} m')
    if status == _BAD_TOLERANCE:
        raise ValueError(f'tol_m = {tol_m!r}: must be > 0')
    if status == _BAD_ITERATIONS:
        # (the reference fails here with an UnboundLocalError)
        raise ValueError(f'max_iterations = {max_iterations!r}: must be >= 0')
    if status == _NOT_CONVERGED:
        raise _not_converged(L, residual, tol_m, max_iterations)
    if status == _SINGULAR:
        raise _singular()
    if status == _DIVERGED:
        raise ForwardKinematicsError('forward kinematics diverged (non-finite update)')
    raise _mirrored(L, p)


def forward_kinematics_one(
    geometry: PlatformGeometry,
    lengths_m,
    seed: Pose | None = None,
    tol_m: float = FK_TOLERANCE_M,
    max_iterations: int = FK_MAX_ITERATIONS,
) -> FkResult:
    """:func:`~smc_stewart.core.kinematics.forward_kinematics` of one length set, compiled.

    Parameters
    ----------
    geometry : PlatformGeometry
    lengths_m : array_like, shape (6,)
        Limb lengths (m).
    seed : Pose, optional
        A single starting pose (default home).
    tol_m, max_iterations
        As the reference.

    Returns
    -------
    FkResult
        Position (3,), rotation (3, 3), ``iterations`` (int), ``residual_m`` (float).

    Raises
    ------
    ValueError
        Lengths of the wrong shape, non-finite or not positive; ``tol_m <= 0``; a batch seed;
        ``max_iterations < 0``.
    ForwardKinematicsError
        As the reference: no convergence, a singular Jacobian, a non-finite update, the
        mirrored assembly mode.
    """
    L = one_length_set(lengths_m)
    arrays = fk_arrays(geometry)
    if seed is None:
        p = arrays.home_position.copy()
        R = np.eye(3)
    else:
        if seed.position_m.shape != (3,) or seed.rotation.shape != (3, 3):
            raise ValueError(
                f'seed must be a single pose, got position {seed.position_m.shape} and '
                f'rotation {seed.rotation.shape}: use kinematics.forward_kinematics for a batch'
            )
        p = np.array(seed.position_m, dtype=np.float64, order='C')
        R = np.array(seed.rotation, dtype=np.float64, order='C')
    iterations, residual = solve_pose(arrays, L, p, R, tol_m, max_iterations)
    return FkResult(p, R, iterations, residual)


# ---- the planner's sample ----------------------------------------------------------------


@kernel
def _clip01(t):
    """``np.clip(t, 0, 1)`` (NaN stays NaN)."""
    if t < 0.0:
        return 0.0
    if t > 1.0:
        return 1.0
    return t


@kernel
def _sigmoid(tau, k, two):
    """SigmoidProfile.evaluate at one time: ``s``, ``s'``, ``s''`` (``two``: POWER_TWO)."""
    t = _clip01(tau)
    inner = t > 0.0 and t < 1.0
    ti = t if inner else 0.5
    D = ti * (1 - ti)
    g = k * (2 * ti - 1) / D
    g1 = k * (2 * ti * ti - 2 * ti + 1) / math.pow(D, two)
    g2 = 2 * k * (2 * ti - 1) * (ti * ti - ti + 1) / math.pow(D, 3.0)
    e = math.exp(-abs(g))
    sig = 1 / (1 + e) if g >= 0 else e / (1 + e)
    dsig = e / math.pow(1 + e, two)
    s1 = 0.0
    s2 = 0.0
    if inner and e > 0:
        s1 = dsig * g1
        s2 = dsig * (1 - 2 * sig) * g1 * g1 + dsig * g2
    s = sig if inner else (1.0 if t >= 1 else 0.0)
    return s, s1, s2


@kernel
def _quintic(tau):
    """QuinticProfile.evaluate at one time."""
    t = _clip01(tau)
    t2 = t * t
    s = t2 * t * (10 - 15 * t + 6 * t2)
    s1 = 30 * t2 * (1 - 2 * t + t2)
    s2 = 60 * t * (1 - 3 * t + 2 * t2)
    return s, s1, s2


@kernel
def _series(t2, coefficients):
    """rotations._series: Horner in t^2."""
    out = 0.0
    for i in range(coefficients.shape[0] - 1, -1, -1):
        out = out * t2 + coefficients[i]
    return out


@kernel
def _cross(x0, x1, x2, y0, y1, y2):
    return x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0


@kernel
def _exp_with_rates(r, rd, rdd, two, R, omega, alpha):
    """rotations.exp_with_rates of one rotation vector: ``R``, ``omega``, ``alpha`` (out).

    ``two`` is POWER_TWO (``np.sin(ts / 2) ** 2`` is a numpy scalar's power, ``ts ** 2`` and
    ``theta ** 2`` are an array's, i.e. squares).
    """
    r0, r1, r2 = r[0], r[1], r[2]
    theta = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    t2 = theta * theta
    if theta < _SMALL_ANGLE_RAD:
        a = _series(t2, _A)
        b = _series(t2, _B)
        ca = _series(t2, _CA)
        cb = _series(t2, _CB)
    else:
        ts = theta
        sin_t = math.sin(ts)
        one_minus_cos = 2 * math.pow(math.sin(ts / 2), two)
        a = one_minus_cos / (ts * ts)
        b = (ts - sin_t) / math.pow(ts, 3.0)
        ca = (ts * sin_t - 2 * one_minus_cos) / math.pow(ts, 4.0)
        cb = (one_minus_cos * ts - 3 * (ts - sin_t)) / math.pow(ts, 5.0)
    sinc = 1 - t2 * b
    # R = I + sinc K + a K @ K, K = hat(r)
    K = np.empty((3, 3))
    K[0, 0] = 0.0
    K[0, 1] = -r2
    K[0, 2] = r1
    K[1, 0] = r2
    K[1, 1] = 0.0
    K[1, 2] = -r0
    K[2, 0] = -r1
    K[2, 1] = r0
    K[2, 2] = 0.0
    for i in range(3):
        for j in range(3):
            kk = K[i, 0] * K[0, j] + K[i, 1] * K[1, j] + K[i, 2] * K[2, j]
            eye = 1.0 if i == j else 0.0
            R[i, j] = eye + sinc * K[i, j] + a * kk
    # omega = J_r rd, alpha = J_r rdd + coriolis, J_r v = v - a (r x v) + b r x (r x v)
    rr = r0 * rd[0] + r1 * rd[1] + r2 * rd[2]
    c0, c1, c2 = _cross(r0, r1, r2, rd[0], rd[1], rd[2])
    rc0, rc1, rc2 = _cross(r0, r1, r2, c0, c1, c2)
    dc0, dc1, dc2 = _cross(rd[0], rd[1], rd[2], c0, c1, c2)
    omega[0] = rd[0] - a * c0 + b * rc0
    omega[1] = rd[1] - a * c1 + b * rc1
    omega[2] = rd[2] - a * c2 + b * rc2
    v0, v1, v2 = _cross(r0, r1, r2, rdd[0], rdd[1], rdd[2])
    u0, u1, u2 = _cross(r0, r1, r2, v0, v1, v2)
    minus_ca_rr = -ca * rr
    cb_rr = cb * rr
    alpha[0] = (rdd[0] - a * v0 + b * u0) + (minus_ca_rr * c0 + cb_rr * rc0 + b * dc0)
    alpha[1] = (rdd[1] - a * v1 + b * u1) + (minus_ca_rr * c1 + cb_rr * rc1 + b * dc1)
    alpha[2] = (rdd[2] - a * v2 + b * u2) + (minus_ca_rr * c2 + cb_rr * rc2 + b * dc2)


@kernel
def _limb_references(a, b, home, p, R, twist, elongations, rates):
    """lengths_and_jacobian + ``J @ twist`` of one pose (limb_references, check=False)."""
    for i in range(N_LIMBS):
        rb0 = R[0, 0] * b[i, 0] + R[0, 1] * b[i, 1] + R[0, 2] * b[i, 2]
        rb1 = R[1, 0] * b[i, 0] + R[1, 1] * b[i, 1] + R[1, 2] * b[i, 2]
        rb2 = R[2, 0] * b[i, 0] + R[2, 1] * b[i, 1] + R[2, 2] * b[i, 2]
        d0 = p[0] + rb0 - a[i, 0]
        d1 = p[1] + rb1 - a[i, 1]
        d2 = p[2] + rb2 - a[i, 2]
        length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        u0 = d0 / length
        u1 = d1 / length
        u2 = d2 / length
        j3, j4, j5 = _cross(rb0, rb1, rb2, u0, u1, u2)
        rates[i] = (
            u0 * twist[0]
            + u1 * twist[1]
            + u2 * twist[2]
            + j3 * twist[3]
            + j4 * twist[4]
            + j5 * twist[5]
        )
        elongations[i] = length - home[i]


@kernel
def _references_kernel(a, b, home, p, R, twist):
    elongations = np.empty(N_LIMBS)
    rates = np.empty(N_LIMBS)
    _limb_references(a, b, home, p, R, twist, elongations, rates)
    return elongations, rates


@kernel
def _planner_tick(a, b, home, c, t, out):
    """PoseTrajectory._evaluate at one time ``t`` (s) and its limb references, into ``out``."""
    T = c[_T]
    tau = t / T
    if c[_PROFILE] == 0.0:
        s, s1, s2 = _sigmoid(tau, c[_STEEPNESS], c[_TWO])
    else:
        s, s1, s2 = _quintic(tau)
    # _hermite
    h = _clip01(tau)
    h_2 = h * h
    h_3 = h * h * h
    h1 = h - 6 * h_3 + 8 * h_2 * h_2 - 3 * h_3 * h_2
    h1d = 1 - 18 * h_2 + 32 * h_3 - 15 * h_2 * h_2
    h1dd = -36 * h + 96 * h_2 - 60 * h_3
    h2 = 0.5 * (h_2 - 3 * h_3 + 3 * h_2 * h_2 - h_3 * h_2)
    h2d = 0.5 * (2 * h - 9 * h_2 + 12 * h_3 - 5 * h_2 * h_2)
    h2dd = 0.5 * (2 - 18 * h + 36 * h_2 - 20 * h_3)
    q = np.empty(6)
    qd = np.empty(6)
    qdd = np.empty(6)
    s1_t = s1 / T
    s2_t = s2 / math.pow(T, c[_TWO])
    h1dd_t = h1dd / T
    for j in range(6):
        d = c[_DELTA + j]
        v0 = c[_V0 + j]
        a0 = c[_A0 + j]
        q[j] = d * s + T * v0 * h1 + T * T * a0 * h2
        qd[j] = d * s1_t + v0 * h1d + T * a0 * h2d
        qdd[j] = d * s2_t + v0 * h1dd_t + a0 * h2dd
    R0 = c[_R0 : _R0 + 9].reshape((3, 3))
    R = out[_OUT_R : _OUT_R + 9].reshape((3, 3))
    omega = np.zeros(3)
    alpha = np.zeros(3)
    if c[_ROTATES] != 0.0:
        R_rel = np.empty((3, 3))
        _exp_with_rates(q[3:], qd[3:], qdd[3:], c[_TWO], R_rel, omega, alpha)
        for i in range(3):
            for k in range(3):
                R[i, k] = R0[i, 0] * R_rel[0, k] + R0[i, 1] * R_rel[1, k] + R0[i, 2] * R_rel[2, k]
    else:
        R[:, :] = R0
    for k in range(3):
        out[_OUT_P + k] = c[_P0 + k] + q[k]
        out[_OUT_V + k] = qd[k]
        out[_OUT_A + k] = qdd[k]
        out[_OUT_W + k] = R[k, 0] * omega[0] + R[k, 1] * omega[1] + R[k, 2] * omega[2]
        out[_OUT_ALPHA + k] = R[k, 0] * alpha[0] + R[k, 1] * alpha[1] + R[k, 2] * alpha[2]
    twist = np.empty(6)
    twist[:3] = out[_OUT_V : _OUT_V + 3]
    twist[3:] = out[_OUT_W : _OUT_W + 3]
    _limb_references(
        a,
        b,
        home,
        out[_OUT_P : _OUT_P + 3],
        R,
        twist,
        out[_OUT_ELONGATION : _OUT_ELONGATION + 6],
        out[_OUT_RATE : _OUT_RATE + 6],
    )


def limb_references_one(
    geometry: PlatformGeometry, position_m, rotation, twist
) -> tuple[np.ndarray, np.ndarray]:
    """Elongations (m) and rates (m/s), (6,) each, of one pose and twist, compiled.

    :func:`~smc_stewart.core.trajectory.limb_references` with ``check=False`` for one
    sample: ``position_m`` (3,), ``rotation`` (3, 3), ``twist`` ``[v; omega]`` (6,).
    """
    arrays = fk_arrays(geometry)
    return _references_kernel(
        arrays.base,
        arrays.platform,
        arrays.home_lengths,
        np.ascontiguousarray(position_m, dtype=np.float64),
        np.ascontiguousarray(rotation, dtype=np.float64),
        np.ascontiguousarray(twist, dtype=np.float64),
    )


def _traj_constants(traj: PoseTrajectory) -> np.ndarray:
    """The constants of ``traj`` that its sample needs, packed for :func:`_planner_tick`."""
    c = np.zeros(_TRAJ_LEN)
    c[_T] = traj.duration_s
    c[_DELTA : _DELTA + 6] = traj._delta
    c[_V0 : _V0 + 6] = traj._v0
    c[_A0 : _A0 + 6] = traj._a0
    c[_P0 : _P0 + 3] = traj.start.position_m
    c[_R0 : _R0 + 9] = np.asarray(traj.start.rotation, dtype=float).ravel()
    c[_ROTATES] = 1.0 if traj._rotates else 0.0
    c[_TWO] = POWER_TWO
    profile = traj.profile
    if isinstance(profile, SigmoidProfile):
        c[_PROFILE] = 0.0
        c[_STEEPNESS] = profile.steepness
    elif isinstance(profile, QuinticProfile):
        c[_PROFILE] = 1.0
    else:
        raise TypeError(f'no compiled sample for profile {profile!r}')
    return c


class PlannerKernels:
    """The compiled per-tick path of :meth:`~smc_stewart.core.motion_planner.MotionPlanner.step`.

    Parameters
    ----------
    geometry : PlatformGeometry
    """

    def __init__(self, geometry: PlatformGeometry):
        self._arrays = fk_arrays(geometry)
        self._traj: PoseTrajectory | None = None
        self._constants = np.zeros(_TRAJ_LEN)
        self._zero_twist = np.zeros(6)

    def sample(
        self, traj: PoseTrajectory, t_s: float
    ) -> tuple[TrajectorySample, np.ndarray, np.ndarray]:
        """``traj.sample(t_s)`` and its limb references (``limb_references(check=False)``)."""
        if traj is not self._traj:
            # a trajectory is immutable once planned (MotionPlanner adopts it after plan())
            self._constants = _traj_constants(traj)
            self._traj = traj
        arrays = self._arrays
        out = np.empty(_OUT_LEN)
        t = float(t_s)
        _planner_tick(arrays.base, arrays.platform, arrays.home_lengths, self._constants, t, out)
        sample = TrajectorySample(
            time_s=np.asarray(t),
            position_m=out[_OUT_P : _OUT_P + 3],
            rotation=out[_OUT_R : _OUT_R + 9].reshape(3, 3),
            linear_velocity_m_s=out[_OUT_V : _OUT_V + 3],
            angular_velocity_rad_s=out[_OUT_W : _OUT_W + 3],
            linear_acceleration_m_s2=out[_OUT_A : _OUT_A + 3],
            angular_acceleration_rad_s2=out[_OUT_ALPHA : _OUT_ALPHA + 3],
        )
        return sample, out[_OUT_ELONGATION : _OUT_ELONGATION + 6], out[_OUT_RATE : _OUT_RATE + 6]

    def rest(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Limb references of ``pose`` at rest (zero twist)."""
        arrays = self._arrays
        return _references_kernel(
            arrays.base,
            arrays.platform,
            arrays.home_lengths,
            np.ascontiguousarray(pose.position_m, dtype=np.float64),
            np.ascontiguousarray(pose.rotation, dtype=np.float64),
            self._zero_twist,
        )


def warm_up() -> None:
    """Compile (or load from the cache) the kernels with their run-time argument types."""
    from smc_stewart.core.kinematics import limb_lengths
    from smc_stewart.core.trajectory import TrajectoryLimits

    geometry = PlatformGeometry.default()
    home = Pose.home(geometry)
    R = rotations.rotvec_to_matrix(np.array([0.001, -0.002, 0.003]))
    p = home.position_m + np.array([0.001, 0.0, -0.002])
    forward_kinematics_one(geometry, limb_lengths(geometry, p, R), home)
    kernels = PlannerKernels(geometry)
    kernels.rest(home)
    limits = TrajectoryLimits()
    for profile in ('sigmoid', 'quintic'):
        traj = PoseTrajectory.plan(home, Pose(p, R), limits, profile=profile)
        kernels.sample(traj, 0.5 * traj.duration_s)
    limb_references_one(geometry, p, R, np.zeros(6))
