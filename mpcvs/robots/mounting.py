r"""Camera mountings: the Jacobians from joint velocities to the camera twist and to image points.

Frames (ViSP names): ``b`` the robot base (also the world frame here), ``e`` the end effector
(flange/tool), ``c`` the camera. ``bMe(q)`` comes from the arm; ``eJe(q)`` is the Jacobian of the
end-effector body twist (:mod:`mpcvs.robots.kinematics`).

**Eye-in-hand** (seed 002), camera rigidly at ``eMc`` on the flange, static points ``bP``:

.. math:: \xi_c = {}^cV_e\,{}^eJ_e(q)\,\dot q,\qquad {}^cV_e = V({}^cM_e),\ {}^cM_e = ({}^eM_c)^{-1},
          \qquad J_s = L_s\,{}^cV_e\,{}^eJ_e(q)

with :math:`V` the twist transform of :func:`mpcvs.geometry.twist_transform`.

**Eye-to-hand**, fixed camera at ``bMc``, points ``eP`` carried by the end effector:
:math:`P_c = {}^cM_b\,{}^bM_e(q)\,P_e`. With the body twist :math:`\xi_e = (v_e, \omega_e) =
{}^eJ_e\dot q` the point, fixed in e, moves as :math:`\dot P_c = {}^cR_e(v_e + \omega_e\times P_e)`.
Express the same rigid motion as the twist :math:`\xi = (v, \omega) = {}^cV_e\,\xi_e` with
:math:`{}^cM_e(q) = {}^cM_b\,{}^bM_e(q)`: :math:`v = {}^cR_e v_e + {}^ct_e\times\omega`,
:math:`\omega = {}^cR_e\omega_e`, and then

.. math:: v + \omega\times P_c = {}^cR_e v_e + \omega\times({}^cP_c - {}^ct_e)
          = {}^cR_e(v_e + \omega_e\times P_e) = \dot P_c .

The point interaction matrix :math:`L(x, y, Z)` (:mod:`mpcvs.features.points`) is derived for a
static point and a camera moving with :math:`\xi_{cam}`: :math:`\dot P = -v_{cam} -
\omega_{cam}\times P`. The moving point is the relative motion :math:`\xi_{cam} = -\xi`, so

.. math:: \dot s = -L_s\,{}^cV_e(q)\,{}^eJ_e(q)\,\dot q,\qquad J_s = -L_s\,{}^cV_e(q)\,{}^eJ_e(q),

ViSP's ``EYETOHAND_L_cVe_eJe`` (there :math:`{}^cV_e` changes with q). Every function works on
NumPy arrays and on CasADi symbols (``bMe``, ``eJe`` from ``arm.symbolic_kinematics``).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..backend import is_symbolic, ops_for
from ..camera import project_normalized
from ..errors import GeometryError
from ..features.points import point_interaction_matrix, stack_points
from ..geometry import pose_inverse, twist_transform

__all__ = ["camera_jacobian", "eye_in_hand_feature_jacobian", "eye_to_hand_twist_jacobian",
           "eye_to_hand_feature_jacobian", "points_in_camera", "eye_in_hand_points",
           "eye_to_hand_points"]


def _lift(*values: Any) -> tuple[Any, ...]:
    """NumPy constants as ``SX`` when any argument is symbolic (numpy @ SX is not defined)."""
    if not is_symbolic(*values):
        return values
    return tuple(ca.SX(v) if isinstance(v, np.ndarray) else v for v in values)


def camera_jacobian(eJe: Any, eMc: Any) -> Any:
    r"""Eye-in-hand camera-frame Jacobian :math:`{}^cJ = {}^cV_e\,{}^eJ_e` (6 x n).

    Parameters
    ----------
    eJe : numpy.ndarray or casadi.SX, shape (6, n)
        Arm Jacobian in the end-effector frame.
    eMc : numpy.ndarray, shape (4, 4)
        Pose of the camera on the end effector.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (6, n)
        The camera-frame Jacobian.
    """
    eJe, eMc = _lift(eJe, eMc)
    return twist_transform(pose_inverse(eMc)) @ eJe


def eye_in_hand_feature_jacobian(L: Any, eJe: Any, eMc: Any) -> Any:
    r"""Feature Jacobian :math:`J_s = L_s\,{}^cV_e\,{}^eJ_e(q)` of seed 002 (k x n).

    Parameters
    ----------
    L : numpy.ndarray or casadi.SX, shape (k, 6)
        Interaction matrix.
    eJe : numpy.ndarray or casadi.SX, shape (6, n)
        Arm Jacobian in the end-effector frame.
    eMc : numpy.ndarray, shape (4, 4)
        Pose of the camera on the end effector.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (k, n)
        The feature Jacobian.
    """
    L, eJe, eMc = _lift(L, eJe, eMc)
    return L @ camera_jacobian(eJe, eMc)


def eye_to_hand_twist_jacobian(bMc: Any, bMe: Any, eJe: Any) -> Any:
    r""":math:`{}^cV_e(q)\,{}^eJ_e(q)` with :math:`{}^cM_e = ({}^bM_c)^{-1}{}^bM_e(q)`: the twist of the
    end effector's motion expressed in the fixed camera frame (module docstring).

    Parameters
    ----------
    bMc : numpy.ndarray, shape (4, 4)
        Pose of the fixed camera in the base.
    bMe : numpy.ndarray or casadi.SX, shape (4, 4)
        Pose of the end effector in the base.
    eJe : numpy.ndarray or casadi.SX, shape (6, n)
        Arm Jacobian in the end-effector frame.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (6, n)
        The Jacobian in the camera frame.
    """
    bMc, bMe, eJe = _lift(bMc, bMe, eJe)
    return twist_transform(pose_inverse(bMc) @ bMe) @ eJe


def eye_to_hand_feature_jacobian(L: Any, bMc: Any, bMe: Any, eJe: Any) -> Any:
    r"""Feature Jacobian :math:`J_s = -L_s\,{}^cV_e(q)\,{}^eJ_e(q)` of a fixed camera (k x n).

    Parameters
    ----------
    L : numpy.ndarray or casadi.SX, shape (k, 6)
        Interaction matrix.
    bMc : numpy.ndarray, shape (4, 4)
        Pose of the fixed camera in the base.
    bMe : numpy.ndarray or casadi.SX, shape (4, 4)
        Pose of the end effector in the base.
    eJe : numpy.ndarray or casadi.SX, shape (6, n)
        Arm Jacobian in the end-effector frame.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (k, n)
        The feature Jacobian.
    """
    L, bMc, bMe, eJe = _lift(L, bMc, bMe, eJe)
    return -(L @ eye_to_hand_twist_jacobian(bMc, bMe, eJe))


def points_in_camera(cMa: Any, points: np.ndarray) -> Any:
    """Coordinates in the camera frame (3 x N) of N points given in frame a as an (N, 3) array.

    Parameters
    ----------
    cMa : numpy.ndarray or casadi.SX, shape (4, 4)
        Pose of frame a in the camera frame.
    points : numpy.ndarray, shape (N, 3)
        Points in frame a.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (3, N)
        The points in the camera frame.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    ops = ops_for(cMa)
    if ops.symbolic:
        return cMa[:3, :3] @ ca.DM(pts.T) + ca.repmat(cMa[:3, 3], 1, pts.shape[0])
    return cMa[:3, :3] @ pts.T + cMa[:3, 3:4]


def _features(p_c: Any) -> tuple[Any, Any, Any, Any]:
    """``(s, x, y, Z)`` of points (3 x N) in the camera frame; NumPy checks Z > 0."""
    x_c, y_c, z_c = p_c[0, :], p_c[1, :], p_c[2, :]
    if not ops_for(p_c).symbolic and np.any(z_c <= 0.0):
        raise GeometryError(f"points behind the camera (depths {np.asarray(z_c)})")
    x, y = project_normalized(x_c, y_c, z_c)
    return stack_points(x, y), x, y, z_c


def eye_in_hand_points(bMe: Any, eJe: Any, eMc: Any, points_base: np.ndarray) -> tuple[Any, Any]:
    r"""Features :math:`s = (x_1, y_1, \dots)` of static points ``bP`` (N, 3) seen by the camera on
    the flange, and their Jacobian :math:`J_s = L_s\,{}^cV_e\,{}^eJ_e` (2N x n).

    Parameters
    ----------
    bMe : numpy.ndarray or casadi.SX, shape (4, 4)
        Pose of the end effector in the base.
    eJe : numpy.ndarray or casadi.SX, shape (6, n)
        Arm Jacobian in the end-effector frame.
    eMc : numpy.ndarray, shape (4, 4)
        Pose of the camera on the end effector.
    points_base : numpy.ndarray, shape (N, 3)
        Static points in the base frame.

    Returns
    -------
    s : numpy.ndarray or casadi.SX, shape (2N,)
        The point features.
    Js : numpy.ndarray or casadi.SX, shape (2N, n)
        Their Jacobian.
    """
    bMe, eJe, eMc = _lift(bMe, eJe, eMc)
    c_m_b = pose_inverse(bMe @ eMc)
    s, x, y, z = _features(points_in_camera(c_m_b, points_base))
    return s, eye_in_hand_feature_jacobian(point_interaction_matrix(x, y, z), eJe, eMc)


def eye_to_hand_points(bMc: Any, bMe: Any, eJe: Any, points_ee: np.ndarray) -> tuple[Any, Any]:
    r"""Features of points ``eP`` (N, 3) fixed on the end effector, seen by the camera fixed at
    ``bMc``, and their Jacobian :math:`J_s = -L_s\,{}^cV_e(q)\,{}^eJ_e(q)` (2N x n).

    Parameters
    ----------
    bMc : numpy.ndarray, shape (4, 4)
        Pose of the fixed camera in the base.
    bMe : numpy.ndarray or casadi.SX, shape (4, 4)
        Pose of the end effector in the base.
    eJe : numpy.ndarray or casadi.SX, shape (6, n)
        Arm Jacobian in the end-effector frame.
    points_ee : numpy.ndarray, shape (N, 3)
        Points fixed on the end effector.

    Returns
    -------
    s : numpy.ndarray or casadi.SX, shape (2N,)
        The point features.
    Js : numpy.ndarray or casadi.SX, shape (2N, n)
        Their Jacobian.
    """
    bMc, bMe, eJe = _lift(bMc, bMe, eJe)
    c_m_e = pose_inverse(bMc) @ bMe
    s, x, y, z = _features(points_in_camera(c_m_e, points_ee))
    return s, eye_to_hand_feature_jacobian(point_interaction_matrix(x, y, z), bMc, bMe, eJe)
