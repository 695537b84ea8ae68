"""Rendered frames: a MuJoCo camera's image from the offscreen renderer (headless through EGL).

:class:`MujocoCamera` renders one camera of a compiled model at a fixed size; the camera's
intrinsics are the MJCF camera's (:func:`~mpcvs.world.mujoco_scene.mujoco_intrinsics` gives them
from a :class:`~mpcvs.camera.PinholeCamera`), so a detector reading the frame sees the scenario's
pinhole projection of the scene. Shadows, reflections, the skybox and haze are off (a frame costs
less; they are not part of the pinhole model), and so is multisampling by default: it smooths the
edges of geometry, not those inside a texture (the detected corners of the tag were the same to the
last digit on ten frames with 4 samples and without), and it nearly halves a frame's time with
Mesa's software renderer (measured once on a loaded 2-core machine: 17 against 30 ms at 320 x 240).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..validation import check_integer
from .mujoco_scene import import_mujoco

__all__ = ["MujocoCamera"]


class MujocoCamera:
    """Offscreen renderer of one camera of a MuJoCo model.

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled model.
    camera : int
        The camera's id.
    width : int
        The image width (px), within the model's offscreen buffer (``visual/global/offwidth``).
    height : int
        The image height (px), within ``visual/global/offheight``.
    samples : int, optional
        Multisamples per pixel (set in ``model.vis.quality.offsamples``, which the renderer reads).
    """

    def __init__(self, model: Any, camera: int, width: int, height: int, samples: int = 0):
        self.mujoco = mujoco = import_mujoco()
        self.camera = check_integer("camera", camera, minimum=0, maximum=model.ncam - 1)
        width = check_integer("width", width, minimum=1)
        height = check_integer("height", height, minimum=1)
        model.vis.quality.offsamples = check_integer("samples", samples, minimum=0, maximum=16)
        self.renderer = mujoco.Renderer(model, height, width)
        flags = self.renderer.scene.flags
        for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_HAZE"):
            flags[getattr(mujoco.mjtRndFlag, flag)] = False

    def render(self, data: Any) -> np.ndarray:
        """The frame of the state in ``data``.

        Parameters
        ----------
        data : mujoco.MjData
            The state, its kinematics computed.

        Returns
        -------
        numpy.ndarray
            The (H, W, 3) uint8 RGB frame.
        """
        self.renderer.update_scene(data, self.camera)  # keeps the flags set in __init__
        return self.renderer.render()

    def close(self) -> None:
        """Free the renderer's OpenGL context."""
        self.renderer.close()
