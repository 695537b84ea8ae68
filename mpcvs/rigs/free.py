r"""The free camera: a camera moving in SE(3) with its body twist (:math:`J = I`).

State: the camera pose :math:`{}^wM_c = (R, t)` as the 12 numbers :math:`x = (t, \mathrm{vec}\,R)`
(R column by column, as CasADi stores a matrix). The step is the SE(3) exponential of the held
twist, exact (DESIGN.md):

.. math:: {}^wM_c(x^+) = {}^wM_c(x)\,\exp(\xi\,\Delta t).

The target is fixed at ``wMo`` (identity: the world frame is the target's); a target moving by
itself is the plant's business (:mod:`mpcvs.world.plant`), the predictive model assumes it static.
The robot's odometry gives the state (``Observation.wMc``); there are no joints.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..backend import is_symbolic, ops_for
from ..constraints import Constraints, ControlSpace
from ..geometry import homogeneous, pose_inverse, se3_exp
from .base import Rig, checked_pose, constant

__all__ = ["FreeCamera", "pose_state", "state_pose"]

_IDENTITY = np.eye(6)
_IDENTITY.flags.writeable = False  # returned by every numeric camera_jacobian


def pose_state(pose: Any) -> Any:
    """The 12 numbers ``(t, vec R)`` of a pose (R column by column).

    Parameters
    ----------
    pose : array_like or casadi.SX or casadi.MX
        A 4x4 pose.

    Returns
    -------
    numpy.ndarray or casadi.SX or casadi.MX
        The (12,) state.
    """
    if isinstance(pose, (ca.SX, ca.MX)):
        return ca.vertcat(pose[:3, 3], ca.vec(pose[:3, :3]))
    m = np.asarray(pose, dtype=float)
    return np.concatenate([m[:3, 3], m[:3, :3].ravel(order="F")])


def state_pose(x: Any) -> Any:
    """The 4x4 pose of the 12 numbers ``(t, vec R)`` (inverse of :func:`pose_state`).

    Parameters
    ----------
    x : array_like or casadi.SX or casadi.MX
        The (12,) state.

    Returns
    -------
    numpy.ndarray or casadi.SX or casadi.MX
        The 4x4 pose.
    """
    if isinstance(x, (ca.SX, ca.MX)):
        return homogeneous(ca.reshape(x[3:12], 3, 3), x[:3])
    m = np.eye(4)
    m[:3, :3] = np.reshape(x[3:12], (3, 3), order="F")
    m[:3, 3] = x[:3]
    return m


class FreeCamera(Rig):
    """A camera free in SE(3), commanded by its body twist (module docstring).

    Parameters
    ----------
    wMo : (4, 4), optional
        The target in the world frame (identity by default).
    """

    kind = "free"
    placement_field = "wMo"
    twist_control = True

    def __init__(self, wMo: Any = None):
        self.wMo = np.eye(4) if wMo is None else checked_pose("rig.wMo", wMo)

    @property
    def state_dimension(self) -> int:
        return 12

    @property
    def n_joints(self) -> int:
        return 0

    def control_space(self, constraints: Constraints, dt: float) -> ControlSpace:
        return ControlSpace.camera_twist(constraints)

    def step(self, x: Any, u: Any, dt: Any) -> Any:
        return pose_state(state_pose(x) @ se3_exp(u * dt))

    def camera_pose(self, x: Any) -> Any:
        return state_pose(x)

    def target_pose(self, x: Any) -> Any:
        return constant(self.wMo, x)

    def camera_jacobian(self, x: Any) -> Any:
        return ops_for(x).eye(6) if is_symbolic(x) else _IDENTITY

    def point_motion(self, x: Any, x0: Any) -> Any:
        """The motion :math:`{}^wM_c(x)^{-1}\\,{}^wM_c(x_0)`: the target's placement cancels.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The state the points are moved to.
        x0 : array_like or casadi.SX or casadi.MX
            The state the points were measured in.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The 4x4 motion.
        """
        return pose_inverse(state_pose(x)) @ state_pose(x0)

    def state_for(self, cMo: np.ndarray) -> np.ndarray:
        r"""The state whose camera pose is :math:`{}^wM_c = {}^wM_o\,{}^cM_o^{-1}`.

        Parameters
        ----------
        cMo : numpy.ndarray
            The target's pose in the camera frame (4x4).

        Returns
        -------
        numpy.ndarray
            The (12,) state.
        """
        return pose_state(self.wMo @ pose_inverse(np.asarray(cMo, dtype=float)))

    def measured_state(self, wMc: Any, joints: Any) -> Any:
        return pose_state(wMc)

    def model_start(self, wMc: Any, joints: Any) -> tuple[Any, Any]:
        r"""The prediction works in the current camera frame :math:`c_0`.

        It starts at the identity, measured against the camera's world pose (the step,
        :math:`M\exp(\xi\Delta t)`, is the same in every frame).

        Parameters
        ----------
        wMc : numpy.ndarray
            The camera pose the odometry reports (4x4).
        joints : numpy.ndarray
            The joint readings (none for the free camera; unused).

        Returns
        -------
        tuple
            ``(x0, reference)``: the identity pose's state (CasADi ``DM``) and the state of ``wMc``.
        """
        identity = ca.vertcat(ca.DM.zeros(3), ca.vec(ca.DM.eye(3)))
        return identity, pose_state(wMc)

    def model_motion(self, x: Any, reference: Any) -> Any:
        """The motion :math:`{}^{c_0}M_{c_k}^{-1}` from the current camera frame to the predicted one.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The predicted state, :math:`{}^{c_0}M_{c_k}`.
        reference : array_like or casadi.SX or casadi.MX
            The camera's world pose at the start (unused: the motion is relative).

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The 4x4 motion.
        """
        return pose_inverse(state_pose(x))

    def model_points(self, x: Any, reference: Any, points: Any) -> Any:
        r"""The points in the predicted camera frame, :math:`P_k = R_k^T (P_0 - q_k)`.

        With :math:`{}^{c_0}M_{c_k} = (R_k, q_k)`.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The predicted state, :math:`{}^{c_0}M_{c_k}`.
        reference : array_like or casadi.SX or casadi.MX
            The camera's world pose at the start (unused).
        points : numpy.ndarray or casadi.SX or casadi.MX
            The points :math:`P_0` (3 x N), current camera frame.

        Returns
        -------
        casadi.SX or casadi.MX or casadi.DM
            The points :math:`P_k` (3 x N).
        """
        pose = state_pose(x)
        return pose[:3, :3].T @ (points - ca.repmat(pose[:3, 3], 1, points.shape[1]))

    def model_position(self, x: Any, reference: Any) -> Any:
        r"""The predicted camera position in the world, :math:`{}^wp_{c_0} + {}^wR_{c_0}\,q_k`.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The predicted state, :math:`{}^{c_0}M_{c_k} = (R_k, q_k)`.
        reference : array_like or casadi.SX or casadi.MX
            The camera's world pose at the start, as a state.

        Returns
        -------
        casadi.SX or casadi.MX or casadi.DM
            The position (3,).
        """
        return reference[:3] + ca.reshape(reference[3:12], 3, 3) @ x[:3]

    def control_groups(self) -> tuple[tuple[str, str, tuple[int, ...]], ...]:
        return (("linear_speed", "linear", (0, 1, 2)), ("angular_speed", "angular", (3, 4, 5)))

    def settings(self) -> dict[str, Any]:
        return {"kind": self.kind, "wMo": self.wMo.tolist()}
