r"""An arm carrying the camera (eye-in-hand) or the target (eye-to-hand); state: the joints q.

World frame = robot base frame ``b``; the control is the joint velocity :math:`\dot q`, held over
each period, so the step is exact: :math:`q^+ = q + \Delta t\,\dot q`. The speed limits bound the
control, the acceleration limits its change per period, the position limits the joints
(:attr:`ArmRig.joint_range`). The Jacobians are those of :mod:`mpcvs.robots.mounting`:

* :class:`EyeInHand`: the camera at ``eMc`` on the flange, the target fixed at ``bMo``:
  :math:`{}^bM_c(q) = {}^bM_e(q)\,{}^eM_c`, and the camera twist
  :math:`\xi = {}^cV_e\,{}^eJ_e(q)\,\dot q` (seed 002);
* :class:`EyeToHand`: the camera fixed at ``bMc``, the target carried by the end effector at
  ``eMo``: :math:`{}^bM_o(q) = {}^bM_e(q)\,{}^eM_o`. The point interaction matrix is written for a
  camera moving among static points; the relative motion of the points is the camera twist
  :math:`\xi = -{}^cV_e(q)\,{}^eJ_e(q)\,\dot q`.

In both cases :math:`\dot s = L_s\,J(q)\,\dot q = J_s\,\dot q`; :class:`MountedArm` builds the one
of a mounting named by a string (the ``[robot]`` table of a scenario).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..constraints import Constraints, ControlSpace
from ..errors import ConfigurationError
from ..geometry import pose_inverse
from ..robots.arm import SerialArm
from ..robots.mounting import camera_jacobian, eye_to_hand_twist_jacobian
from .base import JointRange, Rig, checked_pose, constant

__all__ = ["ArmRig", "EyeInHand", "EyeToHand", "MountedArm", "MOUNTINGS"]


@dataclass(frozen=True, eq=False)
class ArmRig(Rig):
    """An arm, its camera and its target (module docstring); built as :class:`EyeInHand`,
    :class:`EyeToHand` or by :class:`MountedArm` from a mounting name.

    Attributes
    ----------
    arm : SerialArm
    camera_mount : (4, 4)
        ``eMc`` (eye-in-hand) or ``bMc`` (eye-to-hand).
    target_mount : (4, 4)
        ``bMo`` (eye-in-hand) or ``eMo`` (eye-to-hand).
    """

    arm: SerialArm
    camera_mount: np.ndarray
    target_mount: np.ndarray

    #: The mounting's name, and the names of its two poses.
    mounting = "arm"
    camera_name = target_name = ""
    placement_field = "target_mount"
    mount_field = "camera_mount"

    def __post_init__(self) -> None:
        if not isinstance(self.arm, SerialArm):
            raise ConfigurationError(f"robot.arm = {self.arm!r}: must be a SerialArm")
        object.__setattr__(self, "camera_mount", checked_pose(f"robot.{self.camera_name}", self.camera_mount))
        object.__setattr__(self, "target_mount", checked_pose(f"robot.{self.target_name}", self.target_mount))

    @property
    def eye_in_hand(self) -> bool:
        """Whether the camera is on the flange (else it is fixed and the arm carries the target)."""
        return self.mounting == "eye-in-hand"

    @property
    def dof(self) -> int:
        """The arm's number of joints."""
        return self.arm.dof

    @property
    def state_dimension(self) -> int:
        return self.arm.dof

    def control_space(self, constraints: Constraints, dt: float) -> ControlSpace:
        """Joint velocities bounded by the speed limits, their change per period by the accelerations.

        Parameters
        ----------
        constraints : Constraints
            The scenario's bounds (unused: the arm's own limits apply).
        dt : float
            The control period (s): the rate limit is the acceleration limit times ``dt``.

        Returns
        -------
        ControlSpace
            The joint velocities.
        """
        limits = self.arm.limits
        return ControlSpace("joint velocities", tuple(self.arm.joint_names), limits.velocity.copy(),
                            limits.acceleration * dt)

    @property
    def joint_range(self) -> JointRange:
        idx = tuple(range(self.arm.dof))
        return JointRange(idx, idx, self.arm.limits.lower, self.arm.limits.upper)

    def step(self, x: Any, u: Any, dt: Any) -> Any:
        return x + dt * u

    def poses(self, q: Any) -> tuple[Any, Any]:
        """The camera's and the target's poses in the base frame.

        Parameters
        ----------
        q : array_like or casadi.SX or casadi.MX
            The joints.

        Returns
        -------
        tuple
            ``(bMc, bMo)``, 4x4 each.
        """
        return self.camera_pose(q), self.target_pose(q)

    def kinematics(self, q: Any) -> Any:
        """The arm's kinematics at ``q`` (symbolic when ``q`` is).

        Parameters
        ----------
        q : array_like or casadi.SX or casadi.MX
            The joints.

        Returns
        -------
        object
            The kinematics of :meth:`SerialArm.kinematics` or :meth:`SerialArm.symbolic_kinematics`
            (``bMe``, ``eJe``).
        """
        if isinstance(q, (ca.SX, ca.MX)):
            return self.arm.symbolic_kinematics(q)
        return self.arm.kinematics(q)

    @classmethod
    def placed(cls, arm: SerialArm, mounting: str, camera_mount: np.ndarray, q0: Any,
               cMo: np.ndarray) -> "ArmRig":
        """The rig of ``mounting`` whose target is where the camera sees it at ``cMo`` at joints ``q0``.

        Parameters
        ----------
        arm : SerialArm
            The arm.
        mounting : str
            One of :data:`MOUNTINGS`.
        camera_mount : numpy.ndarray
            ``eMc`` (eye-in-hand) or ``bMc`` (eye-to-hand), 4x4.
        q0 : array_like
            The initial joints.
        cMo : numpy.ndarray
            The target's pose in the camera frame at ``q0`` (4x4).

        Returns
        -------
        ArmRig
            An :class:`EyeInHand` or :class:`EyeToHand`.

        Raises
        ------
        ConfigurationError
            When ``mounting`` is not one of :data:`MOUNTINGS`.
        """
        rig = _mounting(mounting)
        return rig(arm, np.asarray(camera_mount, dtype=float), rig.target_for(arm, camera_mount, q0, cMo))

    def settings(self) -> dict[str, Any]:
        return {"kind": self.mounting, "arm": self.arm.name, "source": self.arm.source, "mounting": self.mounting,
                self.camera_name: self.camera_mount.tolist(), self.target_name: self.target_mount.tolist(),
                "joint_names": list(self.arm.joint_names),
                "lower": self.arm.limits.lower.tolist(), "upper": self.arm.limits.upper.tolist(),
                "velocity": self.arm.limits.velocity.tolist(),
                "acceleration": self.arm.limits.acceleration.tolist()}


class EyeInHand(ArmRig):
    """The camera on the flange at ``eMc``, the target fixed at ``bMo`` (module docstring).

    Parameters
    ----------
    arm : SerialArm
        The arm.
    camera_mount : (4, 4) array_like
        ``eMc``.
    target_mount : (4, 4) array_like
        ``bMo``.
    """

    mounting = kind = "eye-in-hand"
    camera_name, target_name = "eMc", "bMo"

    @staticmethod
    def target_for(arm: SerialArm, camera_mount: Any, q0: Any, cMo: Any) -> np.ndarray:
        """The fixed target's pose, :math:`{}^bM_o = {}^bM_e(q_0)\\,{}^eM_c\\,{}^cM_o`.

        Parameters
        ----------
        arm : SerialArm
            The arm.
        camera_mount : (4, 4) array_like
            ``eMc``.
        q0 : array_like
            The joints.
        cMo : (4, 4) numpy.ndarray
            The target's pose in the camera frame at ``q0``.

        Returns
        -------
        numpy.ndarray
            ``bMo`` (4x4).
        """
        return arm.forward_kinematics(q0) @ np.asarray(camera_mount, float) @ cMo

    def camera_pose(self, q: Any) -> Any:
        return self.kinematics(q).bMe @ constant(self.camera_mount, q)

    def target_pose(self, q: Any) -> Any:
        return constant(self.target_mount, q)

    def camera_jacobian(self, q: Any) -> Any:
        return camera_jacobian(self.kinematics(q).eJe, constant(self.camera_mount, q))

    def point_motion(self, q: Any, q0: Any) -> Any:
        """The camera's motion among static points, :math:`{}^{c(q)}M_{c(q_0)}`.

        Parameters
        ----------
        q : array_like or casadi.SX or casadi.MX
            The joints the points are moved to.
        q0 : array_like or casadi.SX or casadi.MX
            The joints the points were measured at.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The 4x4 motion.
        """
        return pose_inverse(self.camera_pose(q)) @ self.camera_pose(q0)


class EyeToHand(ArmRig):
    """The camera fixed at ``bMc``, the target on the end effector at ``eMo`` (module docstring).

    Parameters
    ----------
    arm : SerialArm
        The arm.
    camera_mount : (4, 4) array_like
        ``bMc``.
    target_mount : (4, 4) array_like
        ``eMo``.
    """

    mounting = kind = "eye-to-hand"
    camera_name, target_name = "bMc", "eMo"

    @staticmethod
    def target_for(arm: SerialArm, camera_mount: Any, q0: Any, cMo: Any) -> np.ndarray:
        """The carried target's pose, :math:`{}^eM_o = {}^bM_e(q_0)^{-1}{}^bM_c\\,{}^cM_o`.

        Parameters
        ----------
        arm : SerialArm
            The arm.
        camera_mount : (4, 4) array_like
            ``bMc``.
        q0 : array_like
            The joints.
        cMo : (4, 4) numpy.ndarray
            The target's pose in the camera frame at ``q0``.

        Returns
        -------
        numpy.ndarray
            ``eMo`` (4x4).
        """
        return pose_inverse(arm.forward_kinematics(q0)) @ np.asarray(camera_mount, float) @ cMo

    def camera_pose(self, q: Any) -> Any:
        return constant(self.camera_mount, q)

    def target_pose(self, q: Any) -> Any:
        return self.kinematics(q).bMe @ constant(self.target_mount, q)

    def camera_jacobian(self, q: Any) -> Any:
        k = self.kinematics(q)
        return -eye_to_hand_twist_jacobian(constant(self.camera_mount, q), k.bMe, k.eJe)

    def point_motion(self, q: Any, q0: Any) -> Any:
        r"""The motion of the points carried by the end effector, seen by the fixed camera.

        :math:`{}^cM_b\,{}^bM_e(q)\,{}^bM_e(q_0)^{-1}\,{}^bM_c`.

        Parameters
        ----------
        q : array_like or casadi.SX or casadi.MX
            The joints the points are moved to.
        q0 : array_like or casadi.SX or casadi.MX
            The joints the points were measured at.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The 4x4 motion.
        """
        bMc = constant(self.camera_mount, q)
        return pose_inverse(bMc) @ self.kinematics(q).bMe @ pose_inverse(self.kinematics(q0).bMe) @ bMc

    def workspace_point(self, q: Any) -> Any:
        """The point the workspace box bounds: the end effector's position (the camera does not move).

        Parameters
        ----------
        q : array_like or casadi.SX or casadi.MX
            The joints.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The position (3,), base frame.
        """
        return self.kinematics(q).bMe[:3, 3]


#: The mountings by name.
MOUNTINGS = ("eye-in-hand", "eye-to-hand")
_BY_MOUNTING = {"eye-in-hand": EyeInHand, "eye-to-hand": EyeToHand}


def _mounting(mounting: str) -> type[ArmRig]:
    if mounting not in _BY_MOUNTING:
        raise ConfigurationError(f"robot.mounting = {mounting!r}: must be one of {MOUNTINGS}")
    return _BY_MOUNTING[mounting]


class _ArmRigType(type):
    def __instancecheck__(cls, instance: Any) -> bool:
        return isinstance(instance, ArmRig)


class MountedArm(metaclass=_ArmRigType):
    """The :class:`EyeInHand` or :class:`EyeToHand` rig of a mounting named by a string.

    ``MountedArm(arm, mounting, camera_mount, target_mount)``; ``isinstance(rig, MountedArm)`` holds
    for both.

    Parameters
    ----------
    arm : SerialArm
        The arm.
    mounting : str
        One of :data:`MOUNTINGS`.
    camera_mount : (4, 4) array_like
        ``eMc`` (eye-in-hand) or ``bMc`` (eye-to-hand).
    target_mount : (4, 4) array_like
        ``bMo`` (eye-in-hand) or ``eMo`` (eye-to-hand).
    """

    def __new__(cls, arm: SerialArm, mounting: str, camera_mount: Any, target_mount: Any) -> ArmRig:  # type: ignore[misc]
        return _mounting(mounting)(arm, camera_mount, target_mount)

    placed = staticmethod(ArmRig.placed)
