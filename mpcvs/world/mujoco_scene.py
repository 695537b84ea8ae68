r"""A MuJoCo scene for a mounted arm: the MJCF arm, its joint servos, the camera and the target.

:func:`build_scene` loads an arm's MJCF (by default the Franka Panda shipped with mpcvs,
``mpcvs/robots/data/panda.xml``, whose comment names its sources), names its joints
(:class:`MjcfArm`), puts the camera and the target where the rig (:class:`~mpcvs.rigs.arm.ArmRig`)
has them -- unless the MJCF names its own -- and gives each joint the servo pair of
:func:`add_joint_servos`. MuJoCo is imported by :func:`import_mujoco`, which chooses the headless
EGL back end (``MUJOCO_GL=egl``) when there is no display and the variable is unset.

Camera frames. mpcvs's camera frame has x right, y down and z along the optical axis; a MuJoCo
camera has x right, y up and looks along -z. The two differ by a half turn about x,

.. math:: {}^wR_c = {}^wR_{mj}\,F,\qquad F = \mathrm{diag}(1, -1, -1) = F^{-1}

(:data:`CAMERA_FLIP`, :func:`camera_pose_from_mujoco`, :func:`mujoco_camera_rotation`).

Intrinsics. A MuJoCo camera given ``resolution``, ``sensorsize``, ``focalpixel`` and
``principalpixel`` renders the pinhole :math:`u = f_x X/Z + u_0`, :math:`v = f_y Y/Z + v_0` with
separate :math:`f_x, f_y` and an off-centre principal point (measured: tests/test_mujoco.py). Its
principal offset is counted from the image centre in OpenGL's continuous pixel coordinates (pixel
``i`` spans ``[i, i + 1)``, centre ``i + 1/2``) -- mpcvs's pixel coordinates too
(:data:`mpcvs.world.detectors.HALF_PIXEL`: OpenCV's are half a pixel less) -- with the sign
opposite to mpcvs's ``(u0, v0)``:

.. math:: p = \big(W/2 - u_0,\; H/2 - v_0\big)

(:func:`mujoco_intrinsics`). MuJoCo has no skew: a camera with ``skew != 0`` is refused.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from ..camera import PinholeCamera
from ..errors import ConfigurationError
from ..rigs import ArmRig
from ..validation import check_number, check_choice

__all__ = ["import_mujoco", "PANDA_MJCF", "MjcfArm", "CAMERA_FLIP", "camera_pose_from_mujoco",
           "mujoco_camera_rotation", "mujoco_intrinsics", "target_texture", "Scene", "build_scene", "check_joint_count",
           "add_joint_servos", "TEXTURES"]

#: The Franka Panda MJCF shipped with mpcvs.
PANDA_MJCF = Path(__file__).resolve().parents[1] / "robots" / "data" / "panda.xml"

#: mpcvs's camera axes in MuJoCo's camera axes (module docstring): a half turn about x.
CAMERA_FLIP = np.diag([1.0, -1.0, -1.0])

#: Target textures: an AprilTag (36h11, id 0) whose black border's corners are the target
#: square's corners, or black dots at the target points on white.
TEXTURES = ("apriltag", "dots")

#: Half thickness (m) of the target's box.
_THICKNESS = 5e-4

#: Texture pixels per AprilTag cell (the tag is 8 cells wide with its border, 10 with the white margin).
_CELL_PIXELS = 32


def import_mujoco() -> ModuleType:
    """Import MuJoCo, set up for headless rendering when no display exists.

    Sets ``MUJOCO_GL=egl`` when the variable is unset and no display exists (``DISPLAY``,
    ``WAYLAND_DISPLAY``): headless rendering through EGL (Mesa's software renderer on a machine
    without a GPU). MuJoCo reads the variable when it is first imported: a program that imports
    ``mujoco`` itself before mpcvs must set it first.

    Returns
    -------
    module
        The ``mujoco`` module.
    """
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"
    try:
        import mujoco
    except ImportError as exc:
        raise ConfigurationError(f"robot.plant = 'mujoco' needs the mujoco package ({exc}); "
                                 "install it with: pip install 'mpcvs[mujoco]'") from None
    return mujoco


@dataclass(frozen=True)
class MjcfArm:
    """An arm in an MJCF file and the names mpcvs needs in it.

    Attributes
    ----------
    path : path
        The MJCF file (the shipped Panda by default).
    joints : tuple of str
        The arm's hinge joints, base to tip, in the order of the rig's joints.
    flange : str
        The body at the rig's end-effector frame (``bMe``), which carries the camera (eye-in-hand)
        or the target (eye-to-hand) when mpcvs adds them.
    camera : str or None
        An MJCF camera to use as it is; None: mpcvs adds one at the rig's camera mount.
    target : str or None
        An MJCF body whose frame is the target frame, used as it is; None: mpcvs adds a textured
        plane at the rig's target mount.
    texture : {"apriltag", "dots"} or None
        The added target's texture; None: an AprilTag for an axis-aligned square target in the
        plane z = 0, else dots.
    """

    path: str | Path = PANDA_MJCF
    joints: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, 8))
    flange: str = "panda_link8"
    camera: str | None = None
    target: str | None = None
    texture: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.path, (str, Path)) or not Path(self.path).is_file():
            raise ConfigurationError(f"robot.mujoco.mjcf = {self.path!r}: not a file")
        joints = tuple(self.joints) if isinstance(self.joints, (list, tuple)) else None
        if not joints or not all(isinstance(j, str) and j for j in joints):
            raise ConfigurationError(f"robot.mujoco.joints = {self.joints!r}: must be a non-empty list of joint names")
        object.__setattr__(self, "joints", joints)
        for name in ("flange", "camera", "target"):
            value = getattr(self, name)
            if not (value is None and name != "flange") and not (isinstance(value, str) and value):
                raise ConfigurationError(f"robot.mujoco.{name} = {value!r}: must be a name in the MJCF")
        if self.texture is not None:
            check_choice("robot.mujoco.texture", self.texture, TEXTURES)


def camera_pose_from_mujoco(position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """The pose ``wMc`` in mpcvs's camera axes of a MuJoCo camera, :math:`{}^wR_c = {}^wR_{mj}F`.

    Parameters
    ----------
    position : numpy.ndarray
        The MuJoCo camera's position in the world (3,).
    rotation : numpy.ndarray
        Its world rotation, 3x3 or MuJoCo's flat 9.

    Returns
    -------
    numpy.ndarray
        ``wMc`` (4x4).
    """
    pose = np.eye(4)
    pose[:3, :3] = np.asarray(rotation, dtype=float).reshape(3, 3) @ CAMERA_FLIP
    pose[:3, 3] = position
    return pose


def mujoco_camera_rotation(rotation: np.ndarray) -> np.ndarray:
    """The MuJoCo camera rotation of mpcvs's camera rotation, :math:`R F`.

    Parameters
    ----------
    rotation : numpy.ndarray
        The rotation :math:`R` of an mpcvs camera (3x3).

    Returns
    -------
    numpy.ndarray
        :math:`R F` (3x3).
    """
    return np.asarray(rotation, dtype=float) @ CAMERA_FLIP


def mujoco_intrinsics(camera: PinholeCamera) -> dict[str, list[float]]:
    """The MuJoCo camera attributes rendering ``camera``'s pinhole (module docstring).

    Parameters
    ----------
    camera : PinholeCamera
        The camera.

    Returns
    -------
    dict of str to list of float
        ``resolution``, ``sensor_size``, ``focal_pixel`` and ``principal_pixel``.
    """
    if camera.skew != 0:
        raise ConfigurationError(f"camera skew = {camera.skew!r}: MuJoCo's cameras have no skew")
    w, h = camera.width, camera.height
    # the sensor size only fixes the unit of the intrinsics: one micrometre per pixel
    return {"resolution": [float(w), float(h)], "sensor_size": [w * 1e-6, h * 1e-6],
            "focal_pixel": [camera.fx, camera.fy],
            "principal_pixel": [w / 2 - camera.u0, h / 2 - camera.v0]}


def _is_tag_square(points: np.ndarray) -> bool:
    """Whether the target points are the four corners of a square centred on the origin of the
    plane z = 0 with sides along x and y (the AprilTag texture's shape)."""
    if points.shape != (4, 3) or np.abs(points[:, 2]).max() > 1e-12:
        return False
    a = np.abs(points[:, :2])
    return bool(np.allclose(a, a[0, 0]) and a[0, 0] > 0 and np.allclose(points[:, :2].sum(axis=0), 0.0))


def target_texture(points: np.ndarray, kind: str) -> tuple[np.ndarray, tuple[float, float]]:
    """An RGB texture covering ``[-w, w] x [-h, h]`` of the target plane z = 0.

    Column j at x = (j + 1/2) s - w and row i at y = (i + 1/2) s - h on the plane, s the texel size,
    w and h the half sizes: the planar renderer's textures (:mod:`mpcvs.world.render`, one
    definition of their layout).

    Parameters
    ----------
    points : numpy.ndarray
        The target points (N, 3), target frame, in the plane z = 0.
    kind : {"apriltag", "dots"}
        An AprilTag 36h11 id 0 whose outer corners are the target's square corners in the order of
        :func:`~mpcvs.sim.scenario.square_target` (a white margin of one cell around it: the
        detector's top-left corner is the target point (-a, -a)), or black dots centred on the
        target points, the first larger (the image sensor's default radius,
        :func:`~mpcvs.world.image_sensor.target_texture`: the dot tracker tells the dots apart by
        it).

    Returns
    -------
    tuple
        ``(image, (half_width, half_height))``: the (H, W, 3) uint8 texture and its half sizes (m).
    """
    points = np.asarray(points, dtype=float)
    if kind == "apriltag":
        if not _is_tag_square(points):
            raise ConfigurationError("robot.mujoco.texture = 'apriltag': needs a square target centred on the "
                                     "origin of the plane z = 0 (target.shape = 'square')")
        from .render import apriltag_texture

        tag = apriltag_texture(2.0 * float(np.abs(points[0, 0])), 0, cell_pixels=_CELL_PIXELS, margin_cells=1.0)
        image, size = tag.image, tag.size
    else:
        if np.abs(points[:, 2]).max() > 1e-12:
            raise ConfigurationError("robot.mujoco.texture = 'dots': the target points must lie in the plane z = 0")
        from .image_sensor import SensorSettings, target_texture as sensor_texture

        dots = sensor_texture(SensorSettings(kind="image", detector="dots"), points)
        image, size = dots.image, dots.size
    return np.ascontiguousarray(np.repeat(image[:, :, None], 3, axis=2)), (size[0] / 2.0, size[1] / 2.0)


def _find(mujoco: ModuleType, model: Any, kind: str, name: str, field: str) -> int:
    obj = {"joint": mujoco.mjtObj.mjOBJ_JOINT, "body": mujoco.mjtObj.mjOBJ_BODY,
           "camera": mujoco.mjtObj.mjOBJ_CAMERA}[kind]
    index = mujoco.mj_name2id(model, obj, name)
    if index < 0:
        raise ConfigurationError(f"robot.mujoco.{field} = {name!r}: no {kind} of that name in the MJCF")
    return int(index)


def add_joint_servos(spec: Any, joints: tuple[str, ...], ranges: np.ndarray, kp: np.ndarray,
                     kv: np.ndarray) -> None:
    r"""Give each joint the pair of actuators that tracks a joint-velocity command :math:`u`:

    .. math:: \tau = k_p\,(q_{ref} - q) + k_v\,(u - \dot q),\qquad \dot q_{ref} = u,\quad
              q_{ref} \in [q^{min}, q^{max}],

    an ``intvelocity`` actuator (activation :math:`q_{ref}`, integrated from the command inside
    the joint range ``actrange``, gain ``kp``) and a ``velocity`` actuator (gain ``kv``) on the same
    command; the actuators already on these joints are removed. Why this form: a velocity servo
    alone (:math:`\tau = k_v(u - \dot q)`) lets the position drift by the integral of its
    velocity error (under gravity, a steady sag of :math:`g/k_v` rad/s); the position term on the
    integrated command removes that drift, the reference stops at the joint range like the
    kinematic plant's joints (no wind-up against a limit), and the velocity term is the
    feed-forward that makes the tracking error vanish at constant speed. The damping terms are
    integrated implicitly in :math:`\dot q` by MuJoCo's ``implicitfast`` integrator (stable for
    any :math:`k_v`); the stiffness is explicit, stable while :math:`h\sqrt{k_p / I} < 2` (the
    semi-implicit Euler oscillator), :math:`I \ge` the armature: for the Panda's wrist (armature
    0.1 kg m^2) at :math:`h` = 1 ms that is :math:`k_p < 4\cdot 10^5` N m/rad, eighty times the
    stiff setting's 5000.

    Parameters
    ----------
    spec : mujoco.MjSpec
        The scene being built (changed in place).
    joints : tuple of str
        The joints' names.
    ranges : numpy.ndarray
        The joints' ranges (n, 2), the reference's ``actrange``.
    kp : numpy.ndarray
        The position gains (n,), N m/rad.
    kv : numpy.ndarray
        The velocity gains (n,), N m s/rad.
    """
    mujoco = import_mujoco()
    for actuator in list(spec.actuators):
        if actuator.target in joints:
            spec.delete(actuator)
    for i, joint in enumerate(joints):
        position = spec.add_actuator(name=f"mpcvs_{joint}_position", target=joint)
        position.trntype = mujoco.mjtTrn.mjTRN_JOINT
        position.set_to_intvelocity(kp=float(kp[i]))
        position.actlimited = mujoco.mjtLimited.mjLIMITED_TRUE
        position.actrange = [float(ranges[i, 0]), float(ranges[i, 1])]
    for i, joint in enumerate(joints):
        velocity = spec.add_actuator(name=f"mpcvs_{joint}_velocity", target=joint)
        velocity.trntype = mujoco.mjtTrn.mjTRN_JOINT
        velocity.set_to_velocity(kv=float(kv[i]))


@dataclass
class Scene:
    """A compiled scene and the indices the plant and the renderer use.

    Attributes
    ----------
    model : mujoco.MjModel
    qpos, dof : (n,) int arrays
        The arm joints' addresses in ``qpos`` and in ``qvel`` (the rig's order).
    camera : int
        The camera's id.
    target : int
        The target body's id.
    position_actuators, velocity_actuators : (n,) int arrays
        The servo pair's actuator ids per joint.
    ranges : (n, 2)
        The joints' ranges in the MJCF.
    texture : {"apriltag", "dots"} or None
        The texture of the target mpcvs added (None: the MJCF's own target body).
    """

    model: Any
    qpos: np.ndarray
    dof: np.ndarray
    camera: int
    target: int
    position_actuators: np.ndarray
    velocity_actuators: np.ndarray
    ranges: np.ndarray
    texture: str | None


def _texture_kind(arm: MjcfArm, points: np.ndarray) -> str | None:
    if arm.target is not None:
        return None
    return arm.texture or ("apriltag" if _is_tag_square(points) else "dots")


def _quaternion(mujoco: ModuleType, rotation: np.ndarray) -> list[float]:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, dtype=float).reshape(9))
    return quat.tolist()


def _add_camera(mujoco: ModuleType, spec: Any, rig: ArmRig, arm: MjcfArm, camera: PinholeCamera) -> None:
    parent = spec.body(arm.flange) if rig.eye_in_hand else spec.worldbody
    if parent is None:
        raise ConfigurationError(f"robot.mujoco.flange = {arm.flange!r}: no body of that name in the MJCF")
    mount = rig.camera_mount
    cam = parent.add_camera(name="mpcvs_camera", pos=mount[:3, 3].tolist(),
                            quat=_quaternion(mujoco, mujoco_camera_rotation(mount[:3, :3])))
    for key, value in mujoco_intrinsics(camera).items():
        setattr(cam, key, value)


def _add_target(mujoco: ModuleType, spec: Any, rig: ArmRig, arm: MjcfArm, points: np.ndarray) -> None:
    parent = spec.worldbody if rig.eye_in_hand else spec.body(arm.flange)
    if parent is None:
        raise ConfigurationError(f"robot.mujoco.flange = {arm.flange!r}: no body of that name in the MJCF")
    image, half = target_texture(points, _texture_kind(arm, points))
    texture = spec.add_texture(name="mpcvs_target", type=mujoco.mjtTexture.mjTEXTURE_2D,
                               width=image.shape[1], height=image.shape[0], nchannel=3)
    texture.data = image.tobytes()
    material = spec.add_material(name="mpcvs_target")
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "mpcvs_target"
    material.texrepeat = [1.0, 1.0]
    material.texuniform = False
    mount = rig.target_mount
    body = parent.add_body(name="mpcvs_target", pos=mount[:3, 3].tolist(),
                           quat=_quaternion(mujoco, mount[:3, :3]))
    # a thin box behind the plane z_o = 0 (the camera sees the target along +z_o), its face on it,
    # turned by a half turn about x so that the texture reads as the tag (a plane geom would do
    # for a fixed target, but MuJoCo allows planes in static bodies only)
    body.add_geom(name="mpcvs_target", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half[0], half[1], _THICKNESS],
                  pos=[0.0, 0.0, _THICKNESS], quat=[0.0, 1.0, 0.0, 0.0], material="mpcvs_target",
                  contype=0, conaffinity=1, mass=0.0)


def check_joint_count(arm: MjcfArm, rig: ArmRig) -> None:
    """Check that the MJCF names one joint per joint of the rig's arm.

    Parameters
    ----------
    arm : MjcfArm
        The MJCF and its names.
    rig : ArmRig
        The rig.

    Raises
    ------
    ConfigurationError
        Naming ``robot.mujoco.joints`` when the counts differ.
    """
    if len(arm.joints) != rig.dof:
        raise ConfigurationError(f"robot.mujoco.joints = {list(arm.joints)!r}: {rig.arm.name} has {rig.dof} joints")


def build_scene(rig: ArmRig, camera: PinholeCamera, target_points: np.ndarray, arm: MjcfArm,
                kp: np.ndarray, kv: np.ndarray, timestep: float, gravity: bool,
                compensation: bool) -> Scene:
    """Compile the scene (module docstring).

    Parameters
    ----------
    rig : ArmRig
        The rig: its camera and target mounts.
    camera : PinholeCamera
        The intrinsics of a camera mpcvs adds at ``rig.camera_mount``.
    target_points : numpy.ndarray
        The target points (N, 3), for the texture of a target mpcvs adds at ``rig.target_mount``.
    arm : MjcfArm
        The MJCF arm and its names (``arm.camera``, ``arm.target``: used as they are when given).
    kp : numpy.ndarray
        The joint servos' position gains (:func:`add_joint_servos`).
    kv : numpy.ndarray
        The joint servos' velocity gains.
    timestep : float
        The physics step (s).
    gravity : bool
        Gravity on.
    compensation : bool
        Gravity compensation: MuJoCo's ``gravcomp`` on every body, routed through the actuators so
        that the torque limits bound it too.

    Returns
    -------
    Scene
        The compiled model and its indices.
    """
    mujoco = import_mujoco()
    check_number("robot.mujoco.timestep", timestep, positive=True)
    try:
        spec = mujoco.MjSpec.from_file(str(arm.path))
    except Exception as exc:  # MuJoCo's parser raises ValueError with the line at fault
        raise ConfigurationError(f"robot.mujoco.mjcf = {str(arm.path)!r}: {exc}") from None
    check_joint_count(arm, rig)
    ranges = np.zeros((rig.dof, 2))
    for i, name in enumerate(arm.joints):
        joint = spec.joint(name)
        if joint is None or joint.type != mujoco.mjtJoint.mjJNT_HINGE:
            raise ConfigurationError(f"robot.mujoco.joints = {list(arm.joints)!r}: no hinge joint {name!r} in the MJCF")
        ranges[i] = joint.range
    add_joint_servos(spec, arm.joints, ranges, kp, kv)
    if compensation:  # set before compiling: MuJoCo counts the compensated bodies at compile time
        for body in spec.bodies:
            body.gravcomp = 1.0
        for name in arm.joints:
            spec.joint(name).actgravcomp = True
    if arm.camera is None:
        _add_camera(mujoco, spec, rig, arm, camera)
    if arm.target is None:
        _add_target(mujoco, spec, rig, arm, np.asarray(target_points, dtype=float))
    spec.option.timestep = float(timestep)
    if not gravity:
        spec.option.gravity = [0.0, 0.0, 0.0]
    spec.visual.global_.offwidth = max(int(spec.visual.global_.offwidth), camera.width)
    spec.visual.global_.offheight = max(int(spec.visual.global_.offheight), camera.height)
    try:
        model = spec.compile()
    except Exception as exc:
        raise ConfigurationError(f"robot.mujoco.mjcf = {str(arm.path)!r}: {exc}") from None
    joints = [_find(mujoco, model, "joint", name, "joints") for name in arm.joints]
    find = lambda name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)  # noqa: E731
    return Scene(model=model, qpos=model.jnt_qposadr[joints].copy(), dof=model.jnt_dofadr[joints].copy(),
                 camera=_find(mujoco, model, "camera", arm.camera or "mpcvs_camera", "camera"),
                 target=_find(mujoco, model, "body", arm.target or "mpcvs_target", "target"),
                 position_actuators=np.array([find(f"mpcvs_{j}_position") for j in arm.joints]),
                 velocity_actuators=np.array([find(f"mpcvs_{j}_velocity") for j in arm.joints]),
                 ranges=ranges, texture=_texture_kind(arm, np.asarray(target_points, dtype=float)))
