r"""MuJoCo's rendered frames as the image sensor's frames: ``[sensor] kind = "image"``,
``renderer = "mujoco"``.

:class:`MujocoFrames` draws the frame an :class:`~mpcvs.world.image_sensor.ImageSource` hands to
its detector: the MJCF camera's image (:class:`~mpcvs.world.mujoco_render.MujocoCamera`) of the
scene at the joints the plant has reached, converted to grey levels (ITU-R BT.601 luma,
:math:`Y = 0.299 R + 0.587 G + 0.114 B`, OpenCV's ``COLOR_RGB2GRAY``). With the MuJoCo plant
(:class:`~mpcvs.world.mujoco_plant.MujocoPlant`) the frame is its physics state, rendered as it is;
with the kinematic plant of an arm rig the frames come from a MuJoCo scene of the same arm (the
shipped Panda unless the scenario names an MJCF) placed at the plant's joints at each frame
(:meth:`~mpcvs.world.mujoco_plant.MujocoPlant.place`), so both plants are seen through the same
renderer. The pose ``cMo`` the sensor passes is the plant's (the truth sensor reads the same
state): the frame is drawn from the state, not from ``cMo``.

The detector reads the texture the scene puts on the target (:func:`~mpcvs.world.mujoco_scene.
target_texture`): an AprilTag 36h11 id 0 (``detector = "apriltag"`` or ``"klt"``) or dots
(``"dots"``); a target body the MJCF names itself is read as it is. MuJoCo's frames are lit by
MuJoCo's lights; the sensor's photometry is the planar renderer's (:func:`~mpcvs.world.render.
expose`: exposure, optical blur, shot and read noise, gain) applied to the luma read as the
reflectance :math:`\rho = Y / 255` of the lit scene, so a default :class:`~mpcvs.world.render.
Imaging` gives :math:`\mathrm{DN} = \text{gain} \cdot \text{exposure} \cdot Y / 255` (200/255 of
MuJoCo's grey levels). The renderer's geometry fields (``background``, ``supersample``, ``near``)
are the planar renderer's and are refused here.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from ..camera import PinholeCamera
from ..errors import ConfigurationError
from .plant import Plant
from .image_sensor import ImageSource, SensorSettings, make_detector, target_texture
from .mujoco_plant import MujocoPlant, MujocoSettings
from .photometry import Imaging, check_streams, expose

__all__ = ["MujocoFrames", "mujoco_image_source"]


class MujocoFrames:
    """Grey frames of the MuJoCo scene at ``plant``'s joints (module docstring).

    Parameters
    ----------
    plant : Plant
        A :class:`~mpcvs.world.mujoco_plant.MujocoPlant` (rendered as it is) or the kinematic plant
        of an arm rig (a MuJoCo scene of ``physics``'s arm follows its joints).
    camera : PinholeCamera
        The intrinsics and size of the frames.
    target_points : (N, 3) array
        The target points (the texture of the target the scene adds).
    physics : MujocoSettings or None
        The arm's MJCF and names for a kinematic plant (None: the shipped Panda).
    imaging : Imaging
        The sensor's photometry (its geometry fields are not used).
    streams : dict of numpy Generator
        The noise generators of :data:`~mpcvs.world.render.RENDER_STREAMS` (needed only with noise).
    """

    def __init__(self, plant: Plant, camera: PinholeCamera, target_points: np.ndarray,
                 physics: MujocoSettings | None = None, imaging: Imaging | None = None,
                 streams: dict[str, np.random.Generator] | None = None):
        self.imaging = imaging or Imaging()
        self.streams = check_streams(self.imaging, streams)
        if plant.joints() is None:
            raise ConfigurationError(f"sensor.renderer = 'mujoco': needs an arm rig, not a {plant.rig.kind} rig")
        self.follow: Plant | None = None
        if isinstance(plant, MujocoPlant):
            self.world = plant
        else:  # a scene to pose at the kinematic plant's joints: no physics is stepped in it
            settings = physics or MujocoSettings()
            self.world = MujocoPlant(plant.rig, plant.joints(), settings.timestep, camera, target_points, settings)
            self.follow = plant
        if (self.world.camera.width, self.world.camera.height) != (camera.width, camera.height):
            raise ConfigurationError(f"camera = {camera!r}: the MuJoCo plant renders "
                                     f"{self.world.camera.width} x {self.world.camera.height} frames")

    def render(self, cMo: np.ndarray) -> np.ndarray:
        """The frame of the plant's state now: :func:`~mpcvs.world.photometry.expose` of the luma / 255.

        Parameters
        ----------
        cMo : (4, 4) array
            The target's pose in the camera frame at the plant's state (not used: the frame is
            drawn from the state).

        Returns
        -------
        numpy.ndarray
            The (H, W) uint8 grey frame.
        """
        if self.follow is not None:
            self.world.place(self.follow.joints())
        luma = cv2.cvtColor(self.world.frame(), cv2.COLOR_RGB2GRAY)
        return expose(luma.astype(np.float32) * np.float32(1.0 / 255.0), self.imaging, self.streams)


#: The fields of :class:`~mpcvs.world.photometry.Imaging` that only the planar renderer's geometry uses.
GEOMETRY_FIELDS = ("background", "supersample", "near")


def mujoco_image_source(settings: SensorSettings, plant: Plant, camera: PinholeCamera, target_points: np.ndarray,
                        physics: MujocoSettings | None = None,
                        streams: dict[str, np.random.Generator] | None = None) -> ImageSource:
    """The image source of the settings over :class:`MujocoFrames` of the plant (module docstring).

    Parameters
    ----------
    settings : SensorSettings
        The sensor (``kind = "image"``, ``renderer = "mujoco"``): its detector, tag id (0) and
        photometry; its geometry fields (``background``, ``supersample``, ``near``) at their
        defaults.
    plant : Plant
        A :class:`~mpcvs.world.mujoco_plant.MujocoPlant` or the kinematic plant of an arm rig.
    camera : PinholeCamera
        The true camera (its size must be that of the MuJoCo frames).
    target_points : (N, 3) array
        The target points in the target frame.
    physics : MujocoSettings or None, optional
        The arm's MJCF and names for a kinematic plant (None: the shipped Panda, with the texture
        the detector reads).
    streams : dict of str to numpy.random.Generator or None, optional
        The noise generators of :data:`~mpcvs.world.render.RENDER_STREAMS` (needed only with
        noise).

    Returns
    -------
    ImageSource
        The MuJoCo frames and the detector the settings name.

    Raises
    ------
    ConfigurationError
        Naming the field when the settings ask for what MuJoCo's frames do not have (a geometry
        field, a tag id other than 0, a scene texture the detector does not read, a rig without
        joints, another frame size).
    """
    for name in GEOMETRY_FIELDS:
        value = getattr(settings.imaging, name)
        if value != getattr(Imaging(), name):
            raise ConfigurationError(f"sensor.{name} = {value!r}: the MuJoCo renderer draws its own scene (this "
                                     "field is the planar renderer's)")
    if settings.tag_id != 0:
        raise ConfigurationError(f"sensor.tag_id = {settings.tag_id!r}: the MuJoCo scene's tag is 36h11 id 0")
    wanted = "dots" if settings.detector == "dots" else "apriltag"
    if not isinstance(plant, MujocoPlant):  # the scene that follows a kinematic plant shows what the detector reads
        physics = physics or MujocoSettings()
        if physics.arm.texture is None:
            physics = replace(physics, arm=replace(physics.arm, texture=wanted))
    frames = MujocoFrames(plant, camera, target_points, physics, settings.imaging, streams)
    texture = frames.world.scene.texture
    if texture is not None and texture != wanted:
        raise ConfigurationError(f"robot.mujoco.texture = {texture!r}: sensor.detector = "
                                 f"{settings.detector!r} reads a {wanted} target (set robot.mujoco.texture)")
    detector = make_detector(settings, len(target_points), target_texture(settings, target_points))
    return ImageSource(frames, detector, settings.imaging.blur_sigma)
