r"""An arm simulated by MuJoCo as a plant: joint torques through the arm's inertia and gravity.

:class:`MujocoPlant` is the :class:`~mpcvs.world.plant.Plant` of an arm rig whose period is stepped
by the physics (:meth:`~mpcvs.world.plant.Plant._advance`), behind the same drive: the controller's joint-velocity command is saturated the same way (speed, then
acceleration, keeping directions) and integrated into the reference :math:`q_{ref}`, stopped at
the joint range -- exactly the kinematic plant's joints. The arm's actual joints follow it through
MuJoCo's dynamics: each joint's servo pair (:func:`~mpcvs.world.mujoco_scene.add_joint_servos`)
applies

.. math:: \tau = \mathrm{clip}\big(k_p (q_{ref} - q) + k_v (u - \dot q) + g_c(q),\; \pm\tau^{max}\big),

:math:`g_c` the gravity compensation (optional, MuJoCo's ``gravcomp``) and :math:`\tau^{max}` the
torque limits, and the physics steps at its own rate (``timestep``, 1 ms by default) inside each
control period. The joints stop against their MJCF ranges (MuJoCo's limit constraints).

The camera and the target poses, and the joints the controller reads, are MuJoCo's (the camera
frame converted from MuJoCo's, :func:`~mpcvs.world.mujoco_scene.camera_pose_from_mujoco`); the
camera Jacobian is the rig's at the actual joints. Each control step records, besides the
kinematic plant's fields (the applied velocity is the reference's), the joint torques
:math:`\tau` at the end of the period and their largest magnitude over its physics steps, the
velocity tracking error :math:`\dot q - u` (end of period and largest magnitude), the position
error :math:`q_{ref} - q`, and the smallest distance of each joint to its range over the physics
steps (negative: outside). :meth:`MujocoPlant.frame` renders the camera's image.

Gains (:data:`PANDA_KP`, :data:`PANDA_KV`): libfranka's joint impedance example gains
:math:`k = (600, 600, 600, 600, 250, 150, 50)` N m/rad, :math:`d = (50, 50, 50, 50, 30, 25, 15)`
N m s/rad -- the realistic default; a stiff setting (e.g. 100 times :math:`k_p`, 10 times
:math:`k_v`) makes the arm follow the kinematic plant.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..camera import PinholeCamera
from ..errors import ConfigurationError
from ..constraints import Constraints
from ..rigs import ArmRig
from .plant import Plant
from ..validation import check_bool, check_number
from .mujoco_scene import MjcfArm, build_scene, camera_pose_from_mujoco, check_joint_count, import_mujoco

__all__ = ["MujocoSettings", "MujocoPlant", "PANDA_KP", "PANDA_KV", "POSE_TOLERANCE"]

#: libfranka's joint impedance example stiffness (N m / rad), joints 1-7.
PANDA_KP = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
#: libfranka's joint impedance example damping (N m s / rad), joints 1-7.
PANDA_KV = (50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0)
#: How far (m, and rad as matrix entries) MuJoCo's camera and target poses may be from the rig's at
#: the initial joints: a user's MJCF must describe the rig the controller models.
POSE_TOLERANCE = 1e-6


def _selector(indices: np.ndarray) -> slice | np.ndarray:
    """A slice for contiguous ascending indices (reading through it is a view, about half the cost
    of fancy indexing at every physics step), else the index array."""
    indices = np.asarray(indices)
    if len(indices) and np.array_equal(indices, np.arange(indices[0], indices[0] + len(indices))):
        return slice(int(indices[0]), int(indices[0]) + len(indices))
    return indices


def _gains(name: str, value: Any, default: tuple[float, ...], dof: int) -> np.ndarray:
    gains = np.asarray(default if value is None else value, dtype=float).reshape(-1)
    if gains.shape != (dof,) or not np.isfinite(gains).all() or (gains < 0).any():
        raise ConfigurationError(f"robot.mujoco.{name} = {value!r}: must be {dof} finite gains >= 0"
                                 + (" (the default gains are the Panda's 7)" if value is None else ""))
    return gains


@dataclass(frozen=True)
class MujocoSettings:
    """How a scenario's arm is simulated by MuJoCo (module docstring).

    Attributes
    ----------
    arm : MjcfArm
        The MJCF and its names (the shipped Panda by default).
    timestep : float
        The physics step (s); it must divide the control period.
    kp, kv : sequence of float or None
        The servo gains per joint (None: :data:`PANDA_KP`, :data:`PANDA_KV`).
    gravity : bool
        Gravity on.
    compensation : bool
        Gravity compensation through the actuators (counted in the torque limits), as the Panda's
        controller does.
    """

    arm: MjcfArm = field(default_factory=MjcfArm)
    timestep: float = 0.001
    kp: tuple[float, ...] | None = None
    kv: tuple[float, ...] | None = None
    gravity: bool = True
    compensation: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.arm, MjcfArm):
            raise ConfigurationError(f"robot.mujoco.arm = {self.arm!r}: must be an MjcfArm")
        check_number("robot.mujoco.timestep", self.timestep, positive=True)
        check_bool("robot.mujoco.gravity", self.gravity)
        check_bool("robot.mujoco.compensation", self.compensation)
        for name in ("kp", "kv"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, tuple(_gains(name, value, (), np.size(value))))

    def plant(self, rig: ArmRig, q0: Any, dt: float, camera: PinholeCamera,
              target_points: np.ndarray) -> "MujocoPlant":
        """The plant of ``rig`` at joints ``q0``, control period ``dt``.

        Parameters
        ----------
        rig : ArmRig
            The arm, its mounting and the target.
        q0 : array_like
            The initial joints.
        dt : float
            The control period (s), a multiple of :attr:`timestep`.
        camera : PinholeCamera
            The camera whose intrinsics the MJCF camera gets.
        target_points : numpy.ndarray
            The target points (N, 3), target frame.

        Returns
        -------
        MujocoPlant
            The plant, with these settings.
        """
        return MujocoPlant(rig, q0, dt, camera, target_points, self)

    def as_dict(self) -> dict[str, Any]:
        """The settings for the run metadata.

        Returns
        -------
        dict
            JSON types: the MJCF and its names, the timestep, the gains, gravity and compensation.
        """
        arm = self.arm
        return {"plant": "mujoco", "mjcf": str(arm.path), "joints": list(arm.joints), "flange": arm.flange,
                "camera": arm.camera, "target": arm.target, "texture": arm.texture, "timestep": self.timestep,
                "kp": None if self.kp is None else list(self.kp), "kv": None if self.kv is None else list(self.kv),
                "gravity": self.gravity, "compensation": self.compensation}


class MujocoPlant(Plant):
    """An arm simulated by MuJoCo (module docstring).

    Parameters
    ----------
    rig : ArmRig
        The arm, its mounting and the target, as the controller models them.
    q0 : (n,) array
        Initial joints (at rest, the reference equal to them).
    dt : float
        Control period (s), a multiple of ``settings.timestep``.
    camera : PinholeCamera
        The camera whose intrinsics the MJCF camera gets (and :meth:`frame`'s image size).
    target_points : (N, 3) array
        The target points in the target frame (the texture of an added target).
    settings : MujocoSettings, optional
        The MJCF, the physics step and the servo gains (the defaults of :class:`MujocoSettings`).
    """

    #: The fields the plant adds to a run, each (n,) per step.
    PHYSICS_FIELDS = ("joint_torque", "joint_torque_peak", "velocity_error", "velocity_error_peak",
                      "position_error", "joint_margin_min")

    def __init__(self, rig: ArmRig, q0: Any, dt: float, camera: PinholeCamera, target_points: np.ndarray,
                 settings: MujocoSettings | None = None):
        super().__init__(rig, q0, rig.control_space(Constraints(), dt))
        self.mujoco = mujoco = import_mujoco()
        self.physics = settings = settings or MujocoSettings()
        self.camera = camera
        substeps = dt / settings.timestep
        if abs(substeps - round(substeps)) > 1e-9 * substeps or round(substeps) < 1:
            raise ConfigurationError(f"robot.mujoco.timestep = {settings.timestep!r}: must divide the control "
                                     f"period simulation.dt = {dt!r}")
        self.substeps = int(round(substeps))
        check_joint_count(settings.arm, rig)  # before the gains: the default gains are the Panda's
        kp = _gains("kp", settings.kp, PANDA_KP, rig.dof)
        kv = _gains("kv", settings.kv, PANDA_KV, rig.dof)
        self.scene = scene = build_scene(rig, camera, target_points, settings.arm, kp, kv, settings.timestep,
                                         settings.gravity, settings.compensation)
        self.model = model = scene.model
        self.data = data = mujoco.MjData(model)
        self._qpos, self._dof = _selector(scene.qpos), _selector(scene.dof)
        self._act = model.actuator_actadr[scene.position_actuators]
        self._ctrl = np.concatenate([scene.position_actuators, scene.velocity_actuators])
        self._low, self._high = scene.ranges[:, 0], scene.ranges[:, 1]
        data.qpos[self._qpos] = self.x
        data.act[self._act] = self.x
        mujoco.mj_forward(model, data)
        self._check_poses()
        n = rig.dof
        self._buffers = {name: np.zeros((self.substeps, n)) for name in ("q", "dq", "tau")}
        self._period = {name: np.zeros(n) for name in self.PHYSICS_FIELDS}
        self._renderer: Any = None

    def _check_poses(self) -> None:
        bMc, bMo = self.rig.poses(self.x)
        for what, mine, theirs in (("camera", self.camera_pose(), bMc), ("target", self.target_pose(), bMo)):
            gap = float(np.abs(mine - theirs).max())
            if gap > POSE_TOLERANCE:
                raise ConfigurationError(f"robot.mujoco.{what}: MuJoCo's {what} pose at the initial joints is "
                                         f"{gap:.3g} from the rig's (the MJCF and the scenario's robot must "
                                         "describe the same arm, camera and target)")

    def joints(self) -> np.ndarray:
        return self.data.qpos[self._qpos].copy()

    def camera_pose(self) -> np.ndarray:
        i = self.scene.camera
        return camera_pose_from_mujoco(self.data.cam_xpos[i], self.data.cam_xmat[i])

    def target_pose(self) -> np.ndarray:
        i = self.scene.target
        pose = np.eye(4)
        pose[:3, :3] = self.data.xmat[i].reshape(3, 3)
        pose[:3, 3] = self.data.xpos[i]
        return pose

    def camera_jacobian(self) -> np.ndarray:
        return self.rig.camera_jacobian(self.joints())

    def _advance(self, x: np.ndarray, control: np.ndarray, dt: float) -> np.ndarray:
        """Command ``control`` to the servos and step the physics over the period (``dt`` is the
        period the plant was built for); returns the reference, the integrated command, stopped
        at the joint range, where the joint's command drops to zero."""
        mujoco, model, data = self.mujoco, self.model, self.data
        data.ctrl[self._ctrl] = np.concatenate([control, control])
        moved = x + dt * control
        crossing = ((moved >= self._high) & (control > 0)) | ((moved <= self._low) & (control < 0))
        q, dq, tau = self._buffers["q"], self._buffers["dq"], self._buffers["tau"]
        qpos, qvel, force, joints, dofs = data.qpos, data.qvel, data.qfrc_actuator, self._qpos, self._dof
        stops, step = bool(crossing.any()), mujoco.mj_step
        for i in range(self.substeps):  # the loop's own cost is about that of a 7-joint mj_step
            if stops:
                self._stop_at_range(crossing)
            step(model, data)
            q[i] = qpos[joints]
            dq[i] = qvel[dofs]
            tau[i] = force[dofs]
        # mj_step leaves the poses of the step's start: bring the bodies and the camera to the end
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        reference = data.act[self._act].copy()
        physics = self._period
        physics["joint_torque"] = tau[-1].copy()
        physics["joint_torque_peak"] = np.abs(tau).max(axis=0)
        physics["velocity_error"] = dq[-1] - control
        physics["velocity_error_peak"] = np.abs(dq - control).max(axis=0)
        physics["position_error"] = reference - q[-1]
        physics["joint_margin_min"] = np.minimum(q - self._low, self._high - q).min(axis=0)
        return reference

    def _stop_at_range(self, crossing: np.ndarray) -> None:
        """Zero the command of the joints whose reference has reached its range (it stops there,
        like the kinematic plant's joint): the velocity term must not push on into the limit."""
        reference = self.data.act[self._act]
        stopped = crossing & ((reference >= self._high) | (reference <= self._low))
        self.data.ctrl[self._ctrl[:self.rig.dof][stopped]] = 0.0
        self.data.ctrl[self._ctrl[self.rig.dof:][stopped]] = 0.0

    def recorded_fields(self) -> dict[str, tuple[tuple[int, ...], type]]:
        return {name: ((self.rig.dof,), float) for name in self.PHYSICS_FIELDS}

    def record(self, arrays: dict[str, np.ndarray], k: int) -> None:
        """Write the kinematic plant's fields and the physics of the period into row ``k``.

        The reference's velocity, contacts and clips, and the physics fields (module docstring).

        Parameters
        ----------
        arrays : dict of str to numpy.ndarray
            The run's arrays.
        k : int
            The step's row.
        """
        super().record(arrays, k)
        for name, value in self._period.items():
            arrays[name][k] = value

    def settings(self) -> dict[str, Any]:
        return {**self.physics.as_dict(), "substeps": self.substeps}

    def place(self, q: np.ndarray) -> None:
        """Put the arm at rest at joints ``q`` (the reference too), without a physics step.

        The bodies and the camera are computed there: a pose to render (a kinematic plant's joints).

        Parameters
        ----------
        q : numpy.ndarray
            The joints.
        """
        data = self.data
        data.qpos[self._qpos] = q
        data.qvel[self._dof] = 0.0
        data.act[self._act] = q
        self.mujoco.mj_kinematics(self.model, data)
        self.mujoco.mj_camlight(self.model, data)

    def frame(self) -> np.ndarray:
        """The camera's image now, rendered by MuJoCo's offscreen renderer at the camera's size.

        Returns
        -------
        numpy.ndarray
            The (H, W, 3) uint8 RGB frame (:class:`~mpcvs.world.mujoco_render.MujocoCamera`).
        """
        if self._renderer is None:
            from .mujoco_render import MujocoCamera

            self._renderer = MujocoCamera(self.model, self.scene.camera, self.camera.width, self.camera.height)
        return self._renderer.render(self.data)
