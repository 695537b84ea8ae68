"""The camera sensor: projects the target into the true camera and returns what a camera returns.

What the controller gets is only the measured pixels (true projection plus the scenario's pixel
noise, drawn from the sensor's own random stream) and a visibility flag per point (in front of the
camera, and both its true and its measured pixel inside the image: a camera measures nothing
outside its image); the pixels of a point that is not visible are not given (NaN). The
simulator's truth (points, pixels, depths, error, border distance) is kept beside, for the run
record and the stopping rules. One compiled CasADi Function (:mod:`mpcvs.compiled`) does it all,
so a simulated step costs a few microseconds besides the controller.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from ..camera import PinholeCamera, normalized_to_pixel, pixel_to_normalized, project_normalized
from ..compiled import compiled
from ..geometry import pose_inverse
from .image_sensor import ImageSource, MeasuredSensor, SensorSettings

__all__ = ["CameraSensor", "build_sensor"]


def sensor_function(n: int) -> ca.Function:
    """The true view of N target points from the camera and target poses ``wMc``, ``wMo``, and
    what the camera measures: the true pixels plus ``noise_std`` times ``noise`` (2 x N standard
    normal draws).

    Outputs ``cMo``, ``points``, ``pixels``, ``error``, ``pixel_error``, ``border`` and ``depths``
    per point (the truth), ``measured`` and ``measured_border`` (the noisy pixels and their
    distance to the image border), and ``summary = (smallest border distance, smallest depth,
    largest depth, a sum of cMo that is NaN or infinite when the pose is, smallest measured border
    distance)``.
    """
    wMc, wMo, target = ca.SX.sym("wMc", 4, 4), ca.SX.sym("wMo", 4, 4), ca.SX.sym("target", 3, n)
    intr, desired = ca.SX.sym("intrinsics", 5), ca.SX.sym("desired_pixels", 2, n)
    size, plane, noise = ca.SX.sym("image_size", 2), ca.SX.sym("camera_plane"), ca.SX.sym("noise", 2, n)
    std = ca.SX.sym("noise_std")
    intrinsics = tuple(intr[i] for i in range(5))
    cMo = pose_inverse(wMc) @ wMo
    points = cMo[:3, :3] @ target + ca.repmat(cMo[:3, 3], 1, n)
    z_clipped = ca.fmax(points[2, :], plane)
    x, y = project_normalized(points[0, :], points[1, :], z_clipped)
    u, v = normalized_to_pixel(x, y, intrinsics)
    xd, yd = pixel_to_normalized(desired[0, :], desired[1, :], intrinsics)
    du, dv = u - desired[0, :], v - desired[1, :]

    def border(u: ca.SX, v: ca.SX) -> ca.SX:
        return ca.fmin(ca.fmin(u, size[0] - u), ca.fmin(v, size[1] - v))

    measured = ca.vertcat(u, v) + noise * std
    true_border, measured_border = border(u, v), border(measured[0, :], measured[1, :])
    summary = ca.vertcat(ca.mmin(true_border), ca.mmin(points[2, :]), ca.mmax(points[2, :]), ca.sum1(ca.vec(cMo)),
                         ca.mmin(measured_border))
    return ca.Function(
        f"camera_sensor_{n}", [wMc, wMo, target, intr, desired, size, plane, noise, std],
        [cMo, points, ca.vertcat(u, v), ca.vertcat(x - xd, y - yd), ca.sqrt(ca.mmax(du * du + dv * dv)),
         true_border, points[2, :], measured, measured_border, summary],
        ["wMc", "wMo", "target", "intrinsics", "desired_pixels", "image_size", "camera_plane", "noise", "noise_std"],
        ["cMo", "points", "pixels", "error", "pixel_error", "border", "depths", "measured", "measured_border",
         "summary"])


class CameraSensor:
    """The true camera looking at the target, with pixel noise (module docstring).

    After :meth:`observe`: ``cMo`` (4x4), ``points`` (N, 3), ``pixels`` (N, 2), ``depths`` (N,),
    ``error`` (2N,), ``pixel_error``, ``border`` (N,), ``min_border``, ``min_depth``, ``max_depth``,
    ``finite`` (the truth), ``visible`` (N,) and ``measured`` (N, 2, NaN where not visible). They
    are overwritten by the next call.

    Parameters
    ----------
    camera : PinholeCamera
        The true camera.
    target_points : (N, 3)
        The target model, in the target frame.
    desired_pixels : (N, 2)
        The goal image (for the recorded error and the pixel error).
    pixel_std : float
        Standard deviation (px) of the pixel noise.
    camera_plane : float
        Depths are clipped here for the projection, so that the true pixels stay finite.
    rng : numpy Generator
        The pixel-noise stream.
    """

    def __init__(self, camera: PinholeCamera, target_points: np.ndarray, desired_pixels: np.ndarray,
                 pixel_std: float, camera_plane: float, rng: np.random.Generator):
        n = target_points.shape[0]
        self.n = n
        self.pixel_std = pixel_std
        self.rng = rng
        self.camera_plane = camera_plane
        self._f = f = compiled(sensor_function, n)
        f.set("target", np.asarray(target_points, float).T)
        f.input("intrinsics")[:] = camera.intrinsics
        f.set("desired_pixels", np.asarray(desired_pixels, float).T)
        f.input("image_size")[:] = (camera.width, camera.height)
        f.input("camera_plane")[0] = camera_plane
        f.input("noise_std")[0] = pixel_std
        self._wMc, self._wMo = f.input_matrix("wMc"), f.input_matrix("wMo")
        self.cMo = f.output_matrix("cMo")
        self.points = f.output("points").reshape(n, 3)
        self.pixels = f.output("pixels").reshape(n, 2)
        self.error = f.output("error")
        self.border = f.output("border")
        self.depths = f.output("depths")
        self._pixel_error, self._summary = f.output("pixel_error"), f.output("summary")
        self.measured = f.output("measured").reshape(n, 2)
        self._measured_border = f.output("measured_border")
        self._noise = f.input("noise").reshape(n, 2)  # (N, 2) C order: the layout of the 2 x N input
        self._all_visible = np.ones(n, dtype=bool)

    def observe(self, wMc: np.ndarray, wMo: np.ndarray) -> None:
        """Look at the target from the camera pose ``wMc`` (draws this step's pixel noise).

        Parameters
        ----------
        wMc : numpy.ndarray
            The camera's pose in the world (4x4).
        wMo : numpy.ndarray
            The target's pose in the world (4x4).
        """
        self._wMc[:] = wMc
        self._wMo[:] = wMo
        if self.pixel_std > 0:  # one (N, 2) draw per step (scaled by the Function)
            self.rng.standard_normal(out=self._noise)
        self._f.evaluate()
        self.pixel_error = float(self._pixel_error[0])
        self.min_border, self.min_depth, self.max_depth, finite, min_measured = self._summary.tolist()
        self.finite = math.isfinite(finite)
        if self.min_border >= 0 and self.min_depth > self.camera_plane and min_measured >= 0:
            self.visible = self._all_visible
        else:  # a camera measures nothing outside its image, or behind it
            self.visible = (self.border >= 0) & (self.depths > self.camera_plane) & (self._measured_border >= 0)
            self.measured[~self.visible] = np.nan


def build_sensor(sensor: SensorSettings, camera: PinholeCamera, target_points: np.ndarray,
                 desired_pixels: np.ndarray, pixel_std: float, camera_plane: float, dt: float,
                 streams: dict[str, np.random.Generator], plant: Any = None,
                 physics: Any = None) -> CameraSensor | MeasuredSensor:
    """The sensor of a run.

    The :class:`CameraSensor` itself for the ideal sensor on the control clock, else a
    :class:`~mpcvs.world.image_sensor.MeasuredSensor` around it (the truth), with an
    :class:`~mpcvs.world.image_sensor.ImageSource` for rendered frames (the image noise is then the
    renderer's, not ``pixel_std``).

    Parameters
    ----------
    sensor : SensorSettings
        The scenario's ``[sensor]`` table.
    camera : PinholeCamera
        The true camera.
    target_points : numpy.ndarray
        The target model (N, 3), target frame.
    desired_pixels : numpy.ndarray
        The goal image (N, 2).
    pixel_std : float
        Standard deviation (px) of the pixel noise of a sensor that renders no frames.
    camera_plane : float
        Depths are clipped here for the projection.
    dt : float
        The control period (s).
    streams : dict of str to numpy.random.Generator
        The run's random streams (``pixel``, ``timing`` and the image source's).
    plant : Plant, optional
        The plant whose scene ``renderer = "mujoco"`` renders (:mod:`mpcvs.world.mujoco_sensor`).
    physics : MujocoSettings, optional
        The scenario's MuJoCo settings: the MJCF that follows a kinematic plant.

    Returns
    -------
    CameraSensor or MeasuredSensor
        The sensor.
    """
    image = sensor.kind == "image"
    truth = CameraSensor(camera, target_points, desired_pixels, 0.0 if image else pixel_std, camera_plane,
                         streams["pixel"])
    if sensor.ideal:
        return truth
    if image and sensor.renderer == "mujoco":
        from .mujoco_sensor import mujoco_image_source  # imports MuJoCo

        source: ImageSource | None = mujoco_image_source(sensor, plant, camera, target_points, physics,
                                                                 streams)
    else:
        source = ImageSource.from_settings(sensor, camera, target_points, streams) if image else None
    return MeasuredSensor(truth, dt, sensor.timing, streams["timing"], source)
