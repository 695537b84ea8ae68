"""What a camera and a robot give a servo loop at one instant: the seam between a sensor and
:class:`mpcvs.Servo`.

A :class:`Measurement` is what a real loop has in hand -- the detected image points with their
visibility and confidence, the time they were taken, and the robot's own readings (joint encoders,
odometry, the control its drive applied) where it has them. The simulated sensors
(:class:`mpcvs.world.sensor.CameraSensor`, and the rendered-image sensors and detectors) return one per
frame; a user's camera loop builds one from its detector. The simulator's truth is never part of it:
oracle estimators read the truth from the simulated world they are bound to
(:class:`Truth`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .errors import ConfigurationError

__all__ = ["Measurement", "Truth"]


def _array(name: str, value: object, shape: tuple[int, ...] | None, *, allow_nan: bool = False) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if shape is not None and arr.shape != shape:
        raise ConfigurationError(f"measurement.{name} = {value!r}: must have shape {shape}, not {arr.shape}")
    if not allow_nan and not np.isfinite(arr).all():
        raise ConfigurationError(f"measurement.{name} = {value!r}: must be finite")
    return arr


@dataclass(frozen=True)
class Measurement:
    r"""One frame's features and the robot's readings (module docstring).

    Attributes
    ----------
    time : float
        When the image was taken (s; any clock, e.g. the camera's timestamps).
    pixels : ndarray (N, 2)
        The detected image points, in pixels, in the order of the target model; NaN where not
        ``visible``.
    visible : ndarray (N,) of bool, optional
        Whether each point was detected in this frame (default: its pixels are finite).
    confidence : ndarray (N,), optional
        The detector's confidence in each point, in [0, 1] (default: 1 where visible, 0 elsewhere).
    joints : ndarray (n,), optional
        The joint positions from the encoders (for a rig with joints).
    wMc : ndarray (4, 4), optional
        The camera pose in the world frame from the robot's odometry (the predictive controllers'
        workspace constraint reads it).
    applied_control : ndarray (n,), optional
        The control the robot's drive applied over the last period (what it reports; default: the
        command the servo returned last).
    camera_twist : ndarray (6,), optional
        The camera's body twist over the last period (odometry; depth filters from motion read it;
        default: the last command when the control is the camera twist).
    moments : ndarray (N, 5), optional
        The ellipse of each point's dot measured in pixels, ``(u_g, v_g, m20, m11, m02)``: the
        centroid (px) and the second centred moments :math:`\mu_{ij}/a` (px², the optical blur
        taken off; :func:`mpcvs.features.ellipse.ellipse_from_pixels`); NaN where not measured
        (a dot tracker's; None: no ellipses measured).

    An array given is copied and checked (an error naming the field); a point marked visible must
    have finite pixels.
    """

    time: float
    pixels: np.ndarray
    visible: np.ndarray | None = None
    confidence: np.ndarray | None = None
    joints: np.ndarray | None = None
    wMc: np.ndarray | None = None
    applied_control: np.ndarray | None = None
    camera_twist: np.ndarray | None = None
    moments: np.ndarray | None = None

    def __post_init__(self) -> None:
        if isinstance(self.time, bool) or not isinstance(self.time, (int, float, np.floating)) \
                or not math.isfinite(self.time):
            raise ConfigurationError(f"measurement.time = {self.time!r}: must be a finite number (s)")
        object.__setattr__(self, "time", float(self.time))
        pixels = _array("pixels", self.pixels, None, allow_nan=True)
        if pixels.ndim != 2 or pixels.shape[1] != 2:
            raise ConfigurationError(f"measurement.pixels: must be an (N, 2) array, not {pixels.shape}")
        n = pixels.shape[0]
        finite = np.isfinite(pixels).all(axis=1)
        if self.visible is None:
            visible = finite
        else:
            visible = np.array(self.visible, dtype=bool).reshape(-1)
            if visible.shape != (n,):
                raise ConfigurationError(f"measurement.visible: must have {n} flags, not {visible.shape}")
            if (visible & ~finite).any():
                raise ConfigurationError(f"measurement.visible: point {int(np.argmax(visible & ~finite))} is "
                                         "marked visible but its pixels are not finite")
        pixels[~visible] = np.nan
        object.__setattr__(self, "pixels", pixels)
        object.__setattr__(self, "visible", visible)
        if self.confidence is None:
            confidence = visible.astype(float)
        else:
            confidence = _array("confidence", self.confidence, (n,))
            if ((confidence < 0) | (confidence > 1)).any():
                raise ConfigurationError(f"measurement.confidence = {self.confidence!r}: must be in [0, 1]")
        object.__setattr__(self, "confidence", confidence)
        for name, shape in (("joints", None), ("wMc", (4, 4)), ("applied_control", None), ("camera_twist", (6,))):
            value = getattr(self, name)
            if value is not None:
                arr = _array(name, value, shape)
                object.__setattr__(self, name, arr.reshape(-1) if shape is None else arr)
        if self.moments is not None:
            moments = _array("moments", self.moments, (n, 5), allow_nan=True)
            moments[~visible] = np.nan
            object.__setattr__(self, "moments", moments)

    @classmethod
    def unchecked(cls, time: float, pixels: np.ndarray, visible: np.ndarray, *, joints: np.ndarray | None = None,
                  wMc: np.ndarray | None = None, applied_control: np.ndarray | None = None,
                  camera_twist: np.ndarray | None = None, moments: np.ndarray | None = None) -> "Measurement":
        """A measurement from a sensor whose arrays are well formed by construction (the
        simulator's: float (N, 2) pixels, NaN exactly where the bool (N,) ``visible`` is false),
        built without the checks (they cost more than a classical control step). ``pixels`` and
        ``visible`` are copied; the other arrays are taken as they are.

        Parameters
        ----------
        time : float
            Capture time (s).
        pixels : numpy.ndarray, shape (N, 2)
            Pixels, NaN where not visible.
        visible : numpy.ndarray of bool, shape (N,)
            Visibility flags.
        joints : numpy.ndarray, optional
            Joint readings.
        wMc : numpy.ndarray, shape (4, 4), optional
            Odometry of the camera.
        applied_control : numpy.ndarray, optional
            The control the drive applied last period.
        camera_twist : numpy.ndarray, shape (6,), optional
            The camera twist applied last period.
        moments : numpy.ndarray, shape (N, 5), optional
            The dots' ellipses in pixels, NaN where not measured (copied).

        Returns
        -------
        Measurement
            The measurement, built without validation.
        """
        m = object.__new__(cls)
        # the fields set at once in the instance's dict (what the frozen dataclass's own
        # object.__setattr__ calls do, one by one)
        m.__dict__.update(time=float(time), pixels=pixels.copy(), visible=visible.copy(),
                          confidence=visible.astype(float), joints=joints, wMc=wMc, applied_control=applied_control,
                          camera_twist=camera_twist, moments=None if moments is None else moments.copy())
        return m

    @property
    def n_points(self) -> int:
        """Number of points measured (visible or not).
        """
        return int(self.pixels.shape[0])


class Truth(Protocol):
    """What the simulated world knows and a camera does not: the true depths (N,) of the points and
    the true target pose ``cMo`` (4, 4), now. Oracle estimators are bound to one (the simulator's
    sensor, or a recorded run's truth for a replay)."""

    depths: np.ndarray
    cMo: np.ndarray
