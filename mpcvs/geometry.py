r"""Rigid-body geometry on SO(3) and SE(3), written once for NumPy numbers and CasADi symbols.

Conventions (DESIGN.md): a pose ``aMb`` is the 4x4 homogeneous matrix of frame b in frame a; a
twist is ordered ``[vx, vy, vz, wx, wy, wz]`` and expressed in the moving (camera) frame; a
rotation vector is :math:`\theta u` (angle times unit axis).

Every function accepts NumPy arrays (and returns NumPy arrays) or CasADi ``SX``/``MX`` (and returns
the expression), see :mod:`mpcvs.backend`. The exponential and logarithm use series expansions near
0 and an axis extraction from the symmetric part near :math:`\pi`, so they stay accurate and have
finite derivatives everywhere.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .backend import ops_for

__all__ = [
    "unit_quaternion",
    "skew",
    "vee",
    "rotation_from_thetau",
    "thetau_from_rotation",
    "rotation_angle_between",
    "homogeneous",
    "pose_inverse",
    "so3_left_jacobian",
    "so3_left_jacobian_inverse",
    "se3_exp",
    "se3_log",
    "twist_transform",
    "point_velocity",
    "transform_points",
    "rotation_from_rpy",
    "rodrigues_coefficients",
    "rigid_transform",
]

# Below this value of theta^2 the Rodrigues coefficients are evaluated by their Taylor series
# (truncation error under 1e-16); above it the closed forms lose no more than ~1e-12.
_SERIES_THETA_SQ = 1e-4


def skew(w: Any) -> Any:
    r"""Skew-symmetric matrix :math:`[w]_\times` with :math:`[w]_\times p = w \times p`.

    Parameters
    ----------
    w : array_like or casadi.SX, shape (3,)
        The vector.

    Returns
    -------
    array_like or casadi.SX, shape (3, 3)
        The skew-symmetric matrix, of the type of ``w``.
    """
    ops = ops_for(w)
    return ops.matrix([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def vee(s: Any) -> Any:
    r"""Inverse of :func:`skew` applied to the skew part of ``s``: :math:`\tfrac12(s - s^T)^\vee`.

    Parameters
    ----------
    s : array_like or casadi.SX, shape (3, 3)
        A square matrix (only its skew part is used).

    Returns
    -------
    array_like or casadi.SX, shape (3,)
        The vector w with [w]x = (s - s^T)/2.
    """
    ops = ops_for(s)
    return ops.vector([(s[2, 1] - s[1, 2]) / 2, (s[0, 2] - s[2, 0]) / 2, (s[1, 0] - s[0, 1]) / 2])


def rodrigues_coefficients(theta_sq: Any) -> tuple[Any, Any, Any]:
    r"""The three coefficients of the SO(3)/SE(3) exponential as functions of :math:`\theta^2`.

    .. math::
        A = \frac{\sin\theta}{\theta},\quad B = \frac{1-\cos\theta}{\theta^2},\quad
        C = \frac{\theta-\sin\theta}{\theta^3}

    so that :math:`\exp([w]_\times) = I + A[w]_\times + B[w]_\times^2` and the left Jacobian is
    :math:`V = I + B[w]_\times + C[w]_\times^2` (Murray, Li and Sastry, ch. 2).

    Parameters
    ----------
    theta_sq : float or casadi.SX
        The squared rotation angle :math:`\theta^2`.

    Returns
    -------
    A, B, C : float or casadi.SX
        The three coefficients, by their series below a small angle.
    """
    ops = ops_for(theta_sq)
    small = theta_sq < _SERIES_THETA_SQ
    safe_sq = ops.where(small, 1.0, theta_sq)
    theta = ops.sqrt(safe_sq)
    t2, t4 = theta_sq, theta_sq * theta_sq
    a = ops.where(small, 1.0 - t2 / 6.0 + t4 / 120.0, ops.sin(theta) / theta)
    b = ops.where(small, 0.5 - t2 / 24.0 + t4 / 720.0, (1.0 - ops.cos(theta)) / safe_sq)
    c = ops.where(small, 1.0 / 6.0 - t2 / 120.0 + t4 / 5040.0, (theta - ops.sin(theta)) / (safe_sq * theta))
    return a, b, c


def _exp_and_left_jacobian(w: Any) -> tuple[Any, Any]:
    """``(exp([w]x), V(w))`` sharing one evaluation of the Rodrigues coefficients."""
    ops = ops_for(w)
    a, b, c = rodrigues_coefficients(ops.dot(w, w))
    wx = skew(w)
    wx2 = wx @ wx
    eye = ops.eye(3)
    return eye + a * wx + b * wx2, eye + b * wx + c * wx2


def rotation_from_thetau(thetau: Any) -> Any:
    r"""Rotation matrix of the rotation vector :math:`\theta u` (Rodrigues' formula, seed 004).

    .. math:: R = I + \sin\theta\,[u]_\times + (1-\cos\theta)[u]_\times^2
              = I + A[w]_\times + B[w]_\times^2

    Parameters
    ----------
    thetau : array_like or casadi.SX, shape (3,)
        Rotation vector :math:`\theta u` (rad).

    Returns
    -------
    array_like or casadi.SX, shape (3, 3)
        The rotation matrix.
    """
    return _exp_and_left_jacobian(thetau)[0]


def thetau_from_rotation(rotation: Any) -> Any:
    r"""Rotation vector :math:`\theta u`, :math:`\theta \in [0, \pi]`, of a rotation matrix.

    :math:`\theta = \operatorname{atan2}(\|w\|, (\operatorname{tr}R - 1)/2)` with
    :math:`w = \tfrac12 (R - R^T)^\vee = \sin\theta\,u`. For :math:`\theta \le \pi/2`,
    :math:`\theta u = (\theta/\sin\theta)\, w` (a series in :math:`\sin^2\theta` near 0, so the
    derivative is finite at the identity); beyond, the axis is read from the
    symmetric part :math:`\tfrac12(R + R^T) - \cos\theta I = (1-\cos\theta)uu^T` (its largest
    column), with the sign of :math:`w`. At exactly :math:`\pi` the sign is the one that makes the
    largest component of ``u`` positive.

    Parameters
    ----------
    rotation : array_like or casadi.SX, shape (3, 3)
        Rotation matrix.

    Returns
    -------
    array_like or casadi.SX, shape (3,)
        The rotation vector :math:`\theta u`, :math:`\theta \in [0, \pi]`.
    """
    ops = ops_for(rotation)
    r = rotation
    w = vee(r)
    cos_t = ops.fmin(1.0, ops.fmax(-1.0, (r[0, 0] + r[1, 1] + r[2, 2] - 1.0) / 2.0))
    sin_sq = ops.dot(w, w)
    # theta/sin(theta) as a series in sin^2 near 0 keeps the derivative finite at the identity.
    small = sin_sq < 1e-6
    sin_safe = ops.sqrt(ops.where(small, 1.0, sin_sq))
    factor = ops.where(small, 1.0 + sin_sq / 6.0 + 3.0 * sin_sq * sin_sq / 40.0,
                       ops.atan2(sin_safe, cos_t) / sin_safe)
    near_zero_branch = factor * w
    theta = ops.atan2(ops.sqrt(sin_sq), cos_t)

    # Near pi: B = sym(R) - cos(theta) I = (1 - cos(theta)) u u^T; take its largest column.
    one_minus_c = ops.fmax(1.0 - cos_t, 1e-30)
    b00, b11, b22 = r[0, 0] - cos_t, r[1, 1] - cos_t, r[2, 2] - cos_t
    b01, b02, b12 = (r[0, 1] + r[1, 0]) / 2, (r[0, 2] + r[2, 0]) / 2, (r[1, 2] + r[2, 1]) / 2
    use0 = ops.fmin(b00 - b11, b00 - b22) >= 0.0
    use1 = b11 - b22 >= 0.0
    col = [ops.where(use0, b00, ops.where(use1, b01, b02)),
           ops.where(use0, b01, ops.where(use1, b11, b12)),
           ops.where(use0, b02, ops.where(use1, b12, b22))]
    diag = ops.where(use0, b00, ops.where(use1, b11, b22))
    scale = 1.0 / ops.sqrt(ops.fmax(diag, 1e-30) * one_minus_c)
    u = ops.vector([col[0] * scale, col[1] * scale, col[2] * scale])
    sign = ops.where(ops.dot(u, w) < 0.0, -1.0, 1.0)
    near_pi_branch = sign * theta * u
    return ops.where(cos_t < 0.0, near_pi_branch, near_zero_branch)


def rotation_angle_between(first: np.ndarray, second: np.ndarray) -> float:
    r"""The angle of the rotation from ``first`` to ``second`` (rad, in :math:`[0, \pi]`).

    :math:`\theta = \arccos((\operatorname{tr}(R_1^T R_2) - 1)/2)`, the argument clipped to [-1, 1]
    against rounding.

    Parameters
    ----------
    first, second : (3, 3) array
        Rotation matrices.

    Returns
    -------
    float
        The angle (rad).
    """
    return float(np.arccos(np.clip((np.trace(first.T @ second) - 1) / 2, -1, 1)))


def homogeneous(rotation: Any, translation: Any) -> Any:
    """4x4 pose from a 3x3 rotation and a translation 3-vector.

    Parameters
    ----------
    rotation : array_like or casadi.SX, shape (3, 3)
        Rotation matrix R.
    translation : array_like or casadi.SX, shape (3,)
        Translation t.

    Returns
    -------
    array_like or casadi.SX, shape (4, 4)
        The pose (R, t).
    """
    ops = ops_for(rotation, translation)
    r, t = rotation, translation
    return ops.matrix([[r[0, 0], r[0, 1], r[0, 2], t[0]],
                       [r[1, 0], r[1, 1], r[1, 2], t[1]],
                       [r[2, 0], r[2, 1], r[2, 2], t[2]],
                       [0.0, 0.0, 0.0, 1.0]])


def pose_inverse(pose: Any) -> Any:
    """Inverse of a rigid pose: :math:`(R, t)^{-1} = (R^T, -R^T t)`.

    Parameters
    ----------
    pose : array_like or casadi.SX, shape (4, 4)
        Rigid pose aMb.

    Returns
    -------
    array_like or casadi.SX, shape (4, 4)
        The pose bMa.
    """
    r = pose[:3, :3]
    t = pose[:3, 3]
    return homogeneous(r.T, -(r.T @ t))


def so3_left_jacobian(w: Any) -> Any:
    r"""Left Jacobian of SO(3), :math:`V(w) = I + B[w]_\times + C[w]_\times^2` (see
    :func:`rodrigues_coefficients`). It is also :math:`L_{\theta u}^{-1}` of seeds 002/004:
    :math:`I + \tfrac{\theta}{2}\operatorname{sinc}^2\tfrac{\theta}{2}[u]_\times +
    (1-\operatorname{sinc}\theta)[u]_\times^2`, since
    :math:`\tfrac12\operatorname{sinc}^2\tfrac{\theta}{2} = B` and
    :math:`(1-\operatorname{sinc}\theta)/\theta^2 = C`.

    Parameters
    ----------
    w : array_like or casadi.SX, shape (3,)
        Rotation vector.

    Returns
    -------
    array_like or casadi.SX, shape (3, 3)
        The left Jacobian V(w).
    """
    return _exp_and_left_jacobian(w)[1]


def so3_left_jacobian_inverse(w: Any) -> Any:
    r"""Inverse left Jacobian :math:`V^{-1}(w) = I - \tfrac12[w]_\times + D[w]_\times^2`.

    .. math:: D = \frac{1}{\theta^2}\Big(1 - \frac{A}{2B}\Big)
              = \frac{1}{\theta^2}\Big(1 - \frac{\operatorname{sinc}\theta}
                {\operatorname{sinc}^2(\theta/2)}\Big)
              = \tfrac{1}{12} + \tfrac{\theta^2}{720} + \tfrac{\theta^4}{30240} + \dots

    With :math:`w = \theta u` it is the matrix printed as :math:`L_{\theta u}` in seeds 002-004
    (seed 001 misprints its last :math:`[u]_\times^2` as :math:`[u]_\times`); see
    :mod:`mpcvs.features.pose` for the sign that the camera twist actually gives.

    Parameters
    ----------
    w : array_like or casadi.SX, shape (3,)
        Rotation vector.

    Returns
    -------
    array_like or casadi.SX, shape (3, 3)
        The inverse left Jacobian :math:`V^{-1}(w)`.
    """
    ops = ops_for(w)
    theta_sq = ops.dot(w, w)
    a, b, _ = rodrigues_coefficients(theta_sq)
    # 1 - A/(2B) cancels: below theta^2 = 1e-2 the four-term series is exact to 1e-16.
    small = theta_sq < 1e-2
    t2 = theta_sq
    d = ops.where(small, 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0 + t2 * t2 * t2 / 1209600.0,
                  (1.0 - a / (2.0 * b)) / ops.where(small, 1.0, theta_sq))
    wx = skew(w)
    return ops.eye(3) - 0.5 * wx + d * (wx @ wx)


def se3_exp(twist: Any) -> Any:
    r"""Pose reached by moving with the constant body twist ``twist`` for unit time.

    .. math::
        \exp\begin{pmatrix}[\omega]_\times & v\\ 0 & 0\end{pmatrix} =
        \begin{pmatrix}\exp([\omega]_\times) & V(\omega) v\\ 0 & 1\end{pmatrix}

    with :math:`V` the left Jacobian (:func:`so3_left_jacobian`). Multiply a twist by the step
    ``dt`` first: ``se3_exp(xi * dt)`` is the exact pose ``cM_c'`` of the camera after ``dt``,
    in its frame at the start of the step.

    Parameters
    ----------
    twist : array_like or casadi.SX, shape (6,)
        Body twist ``[vx, vy, vz, wx, wy, wz]`` integrated over unit time.

    Returns
    -------
    array_like or casadi.SX, shape (4, 4)
        The pose reached, in the frame at the start.
    """
    ops = ops_for(twist)
    v = ops.vector([twist[0], twist[1], twist[2]])
    w = ops.vector([twist[3], twist[4], twist[5]])
    rotation, left_jacobian = _exp_and_left_jacobian(w)
    return homogeneous(rotation, left_jacobian @ v)


def se3_log(pose: Any) -> Any:
    r"""Twist ``xi`` with ``se3_exp(xi) == pose``: :math:`\omega = \theta u`, :math:`v = V^{-1} t`.

    Parameters
    ----------
    pose : array_like or casadi.SX, shape (4, 4)
        Rigid pose.

    Returns
    -------
    array_like or casadi.SX, shape (6,)
        The twist ``(v, omega)`` whose exponential is ``pose``.
    """
    ops = ops_for(pose)
    w = thetau_from_rotation(pose[:3, :3])
    t = ops.vector([pose[0, 3], pose[1, 3], pose[2, 3]])
    return ops.vcat([so3_left_jacobian_inverse(w) @ t, w])


def twist_transform(pose: Any) -> Any:
    r"""Twist transformation :math:`{}^aV_b` of the pose :math:`{}^aM_b = (R, t)` (seed 002).

    .. math:: {}^aV_b = \begin{pmatrix} R & [t]_\times R \\ 0 & R \end{pmatrix},\qquad
              \xi_a = {}^aV_b\, \xi_b

    Parameters
    ----------
    pose : array_like or casadi.SX, shape (4, 4)
        The pose aMb.

    Returns
    -------
    array_like or casadi.SX, shape (6, 6)
        The twist transformation aVb (a twist in frame b to frame a).
    """
    ops = ops_for(pose)
    r = pose[:3, :3]
    t = ops.vector([pose[0, 3], pose[1, 3], pose[2, 3]])
    return ops.block([[r, skew(t) @ r], [ops.zeros(3, 3), r]])


def point_velocity(point: Any, twist: Any) -> Any:
    r"""Velocity of a static point in the frame of a camera moving with ``twist`` (seeds 000/001).

    .. math:: \dot P = -v - \omega \times P

    Parameters
    ----------
    point : array_like or casadi.SX, shape (3,)
        The point P in the camera frame.
    twist : array_like or casadi.SX, shape (6,)
        Camera twist ``(v, omega)`` in the camera frame.

    Returns
    -------
    array_like or casadi.SX, shape (3,)
        The velocity :math:`\dot P` in the camera frame.
    """
    ops = ops_for(point, twist)
    v = ops.vector([twist[0], twist[1], twist[2]])
    w = ops.vector([twist[3], twist[4], twist[5]])
    return -v - ops.cross(w, point)


def transform_points(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply the pose ``aMb`` to an (N, 3) array of points given in frame b (NumPy only).

    Parameters
    ----------
    pose : numpy.ndarray, shape (4, 4)
        The pose aMb.
    points : numpy.ndarray, shape (N, 3)
        Points in frame b.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        The points in frame a.
    """
    return points @ pose[:3, :3].T + pose[:3, 3]


def rigid_transform(source: np.ndarray, destination: np.ndarray) -> np.ndarray:
    r"""The pose ``aMb`` (4x4) that best maps the (N, 3) points ``source`` (frame b) onto
    ``destination`` (frame a) in least squares (Arun, Huang and Blostein, PAMI 1987; Umeyama's sign
    correction): with the centred points :math:`H = \sum_i (s_i - \bar s)(d_i - \bar d)^T = U S V^T`,
    :math:`R = V\,\mathrm{diag}(1, 1, \det(VU^T))\,U^T` and :math:`t = \bar d - R\bar s`
    (NumPy only).

    Parameters
    ----------
    source : numpy.ndarray, shape (N, 3)
        Points in frame b.
    destination : numpy.ndarray, shape (N, 3)
        The same points in frame a.

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        The least-squares pose aMb.
    """
    src, dst = np.asarray(source, dtype=float), np.asarray(destination, dtype=float)
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return homogeneous(rotation, cd - rotation @ cs)


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    r"""Rotation :math:`R_z(\text{yaw}) R_y(\text{pitch}) R_x(\text{roll})` (angles in radians).

    Parameters
    ----------
    roll : float
        Rotation about x (rad).
    pitch : float
        Rotation about y (rad).
    yaw : float
        Rotation about z (rad).

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        The rotation matrix.
    """
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def unit_quaternion(rotation: np.ndarray) -> tuple[float, np.ndarray]:
    r"""``(q0, qv)`` of a rotation matrix, :math:`q_0 = \cos(\theta/2) \ge 0`,
    :math:`q_v = \sin(\theta/2)\,u` (from :func:`thetau_from_rotation`; :math:`R = (q_0^2 - q_v^Tq_v)I
    + 2q_vq_v^T + 2q_0[q_v]_\times`).

    Parameters
    ----------
    rotation : numpy.ndarray, shape (3, 3)
        Rotation matrix.

    Returns
    -------
    q0 : float
        Scalar part, >= 0.
    qv : numpy.ndarray, shape (3,)
        Vector part.
    """
    thetau = np.asarray(thetau_from_rotation(np.asarray(rotation, dtype=float)), dtype=float).reshape(3)
    theta = float(np.linalg.norm(thetau))
    if theta < 1e-12:
        return 1.0, 0.5 * thetau
    return math.cos(theta / 2.0), math.sin(theta / 2.0) * thetau / theta
