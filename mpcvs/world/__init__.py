"""The simulated world, below the controllers: the plant (a rig behind its drive,
:class:`~mpcvs.world.plant.Plant`), the ideal camera (:class:`~mpcvs.world.sensor.CameraSensor`),
physics plants and rendered cameras (MuJoCo, optional extra ``mujoco``), and the camera as a sensor:
rendered frames of planar textures, the detectors and trackers that read them, and the timing of a
real camera (frame rate, latency, dropped frames).

Nothing here imports MuJoCo at import time: :func:`~mpcvs.world.mujoco_scene.import_mujoco` does,
when a MuJoCo plant or renderer is built, after choosing the headless EGL back end on a machine
without a display.
"""

from .plant import Plant
from .sensor import CameraSensor
from .detectors import AprilTagDetector, FeatureDetector
from .render import Imaging, Renderer, Texture, apriltag_texture, checkerboard_texture, dots_texture, image_texture
from .trackers import DotTracker, KltTracker

__all__ = ["Plant", "CameraSensor", "AprilTagDetector", "FeatureDetector", "DotTracker", "KltTracker", "Imaging",
           "Renderer", "Texture", "apriltag_texture", "checkerboard_texture", "dots_texture", "image_texture"]
