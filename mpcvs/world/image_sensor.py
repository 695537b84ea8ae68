r"""The camera as a sensor of the simulated world: rendered frames read by a detector, on a real
camera's clock.

A :class:`SensorSettings` (the scenario's ``[sensor]`` table) says what measures: ``kind =
"ideal"`` (the true projection plus the scenario's pixel noise) or ``"image"`` (a frame rendered
at the true pose, :mod:`mpcvs.world.render`, read by a detector or tracker,
:mod:`mpcvs.world.detectors` / :mod:`mpcvs.world.trackers`), and when (:mod:`mpcvs.world.timing`).
:class:`MeasuredSensor` keeps the simulator's truth beside the measurement: a *truth* sensor (any
object with ``observe(wMc, wMo)`` and the attributes of :class:`mpcvs.world.sensor.CameraSensor`)
observes every control period (the run record and the stopping rules use it), while the
measurement the controller gets is the latest one the camera delivered: ``measured`` (N, 2, NaN
where missing), ``visible`` (N,), ``confidence`` (N,), ``moments`` (N, 5, the dots' ellipses in
pixels, NaN where not measured), ``timestamp`` (its capture time, NaN
before the first) and ``captured`` (the true depths and pose at that time, for the oracle
estimators: a delayed measurement goes with the truth of its capture, not of now). The texture is made from the target model: an AprilTag 36h11 whose black
square's corners are the four target points (``detector = "apriltag"`` or ``"klt"``), or black dots
centred on the target points (``"dots"``). ``renderer`` chooses what draws the frames: the planar
textures of :mod:`mpcvs.world.render` (``"planar"``, the fast default) or MuJoCo's offscreen
renderer at the arm's joints (``"mujoco"``, :mod:`mpcvs.world.mujoco_sensor`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..camera import PinholeCamera
from ..errors import ConfigurationError
from ..geometry import homogeneous
from ..validation import check_choice, check_integer, check_number
from .detected_features import dot_moments
from .detectors import AprilTagDetector, FeatureDetector
from .render import Imaging, Renderer, Texture, apriltag_texture, dots_texture
from .timing import CameraTiming, FrameClock
from .trackers import DotTracker, KltTracker

__all__ = ["SensorSettings", "MeasuredSensor", "CapturedTruth", "ImageSource", "Frames", "SENSOR_KINDS", "DETECTORS",
           "RENDERERS", "target_texture"]

SENSOR_KINDS = ("ideal", "image")
DETECTORS = ("apriltag", "dots", "klt")
RENDERERS = ("planar", "mujoco")


@dataclass(frozen=True)
class SensorSettings:
    """What measures the features and when (module docstring).

    Attributes
    ----------
    kind : {"ideal", "image"}
    detector : {"apriltag", "dots", "klt"}
        With ``kind = "image"``: AprilTag corners, tracked dots, or KLT-tracked tag corners.
    tag_id : int
        The AprilTag's id (36h11: 0 to 586).
    dot_radius : float or None
        The dots' radius (m); None: a sixth of the smallest distance between target points.
    imaging : Imaging
        Optics and sensor noise of the rendered frames.
    timing : CameraTiming
        Frame rate, latency, jitter, dropped frames.
    renderer : {"planar", "mujoco"}
        With ``kind = "image"``: what draws the frames (module docstring).
    """

    kind: str = "ideal"
    detector: str = "apriltag"
    tag_id: int = 0
    dot_radius: float | None = None
    imaging: Imaging = field(default_factory=Imaging)
    timing: CameraTiming = field(default_factory=CameraTiming)
    renderer: str = "planar"

    def __post_init__(self) -> None:
        check_choice("sensor.kind", self.kind, SENSOR_KINDS)
        check_choice("sensor.renderer", self.renderer, RENDERERS)
        check_choice("sensor.detector", self.detector, DETECTORS)
        check_integer("sensor.tag_id", self.tag_id, minimum=0, maximum=586)
        if self.dot_radius is not None:
            check_number("sensor.dot_radius", self.dot_radius, positive=True)
        if not isinstance(self.imaging, Imaging):
            raise ConfigurationError(f"sensor.imaging = {self.imaging!r}: must be an Imaging")
        if not isinstance(self.timing, CameraTiming):
            raise ConfigurationError(f"sensor.timing = {self.timing!r}: must be a CameraTiming")

    @property
    def ideal(self) -> bool:
        """True for today's sensor: the true projection, delivered in the period that captured it."""
        return self.kind == "ideal" and self.timing.ideal

    def settings(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind, **self.timing.settings()}
        if self.kind == "image":
            im = self.imaging
            out.update(renderer=self.renderer, detector=self.detector, tag_id=self.tag_id, dot_radius=self.dot_radius,
                       exposure=im.exposure, gain=im.gain, background=im.background, blur_sigma=im.blur_sigma,
                       read_noise=im.read_noise, shot_noise=im.shot_noise, supersample=im.supersample)
        return out


def target_texture(settings: SensorSettings, target_points: np.ndarray) -> Texture:
    """The texture whose features are the target points (module docstring); a ConfigurationError
    naming ``target.points`` when they cannot carry it (a tag needs a square of 4 points in z = 0)."""
    points = np.asarray(target_points, dtype=float)
    if np.abs(points[:, 2]).max() > 1e-9:
        raise ConfigurationError(f"target.points = {points.tolist()}: a rendered texture needs the points in the "
                                 "target's plane z = 0")
    if settings.detector == "dots":
        gaps = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
        smallest = gaps[np.triu_indices(len(points), 1)].min()
        radius = settings.dot_radius if settings.dot_radius is not None else smallest / 6.0
        if smallest < 2.0 * 1.5 * radius * 1.2:
            raise ConfigurationError(f"sensor.dot_radius = {radius}: the dots would touch "
                                     f"(points {smallest:.3g} m apart)")
        return dots_texture(points, radius)
    if points.shape[0] != 4:
        raise ConfigurationError(f"target.points = {points.tolist()}: an AprilTag target has 4 points (its corners)")
    centre = points.mean(axis=0)
    ex, ey = points[1] - points[0], points[3] - points[0]
    side = float(np.linalg.norm(ex))
    square = homogeneous(np.column_stack([ex / side, ey / side, np.cross(ex, ey) / side ** 2]), centre)
    tag = apriltag_texture(side, settings.tag_id, oMt=square)
    if not np.allclose(tag.points, points, atol=1e-9 + 1e-6 * side):
        raise ConfigurationError(f"target.points = {points.tolist()}: the corners of an AprilTag are a square in the "
                                 "order (-a, -a), (a, -a), (a, a), (-a, a) of its frame (mpcvs.square_target)")
    return tag


def make_detector(settings: SensorSettings, n_points: int, texture: Texture) -> FeatureDetector:
    """The detector or tracker the settings name, for the texture's features."""
    if settings.detector == "dots":
        return DotTracker(n_points)
    tags = AprilTagDetector(n_points, {texture.ids[0]: (0, 1, 2, 3)})
    return KltTracker(tags) if settings.detector == "klt" else tags


class Frames(Protocol):  # what draws an ImageSource's frames (Renderer, mujoco_sensor.MujocoFrames)
    def render(self, cMo: np.ndarray) -> np.ndarray: ...


class ImageSource:
    """Renders the frame at the true pose and lets the detector read it; keeps the last ``frame``.
    A dot tracker's ellipses are measured too (:func:`~mpcvs.world.detected_features.dot_moments`,
    the optics' ``blur_sigma`` px taken off)."""

    def __init__(self, renderer: Frames, detector: FeatureDetector, blur_sigma: float = 0.0):
        self.renderer = renderer
        self.detector = detector
        self.blur_sigma = float(blur_sigma)
        self.frame: np.ndarray | None = None
        self.moments: np.ndarray | None = None

    @classmethod
    def from_settings(cls, settings: SensorSettings, camera: PinholeCamera, target_points: np.ndarray,
                      streams: dict[str, np.random.Generator]) -> "ImageSource":
        texture = target_texture(settings, target_points)
        renderer = Renderer(camera, [texture], settings.imaging, streams)
        return cls(renderer, make_detector(settings, len(target_points), texture), settings.imaging.blur_sigma)

    def measure(self, cMo: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(pixels, visible, confidence)`` read from the frame rendered at ``cMo`` (copies); the
        dots' ellipses in pixels in ``moments`` (N, 5; NaN where not measured or without a dot
        tracker)."""
        self.frame = self.renderer.render(cMo)
        d = self.detector
        d.detect(self.frame)
        if isinstance(d, DotTracker):
            self.moments = dot_moments(d.pixels, d.moments, self.blur_sigma)
            self.moments[~d.visible] = np.nan
        else:
            self.moments = np.full((len(d.visible), 5), np.nan)
        return d.pixels.copy(), d.visible.copy(), d.confidence.copy()


class Truth(Protocol):  # what MeasuredSensor needs of the truth sensor (mpcvs.world.sensor.CameraSensor)
    n: int
    cMo: np.ndarray
    measured: np.ndarray
    visible: np.ndarray

    def observe(self, wMc: np.ndarray, wMo: np.ndarray) -> None: ...


@dataclass
class CapturedTruth:
    """The truth when the delivered measurement was captured (:class:`~mpcvs.measurement.Truth`):
    what the oracle estimators read, so that an oracle's depths and pose belong to the pixels they
    go with (NaN before the first measurement)."""

    depths: np.ndarray
    cMo: np.ndarray


class MeasuredSensor:
    """The truth every control period, the camera's measurement when it arrives (module docstring).

    Parameters
    ----------
    truth : CameraSensor-like
        Observes the true view (its ``measured`` pixels are the ideal sensor's measurement).
    dt : float
        The control period (s): the k-th call of :meth:`observe` is at ``t = k dt``.
    timing : CameraTiming
    rng : numpy Generator
        The timing stream.
    source : ImageSource or None
        Renders and detects; None: the truth's noisy pixels are the measurement.
    """

    def __init__(self, truth: Truth, dt: float, timing: CameraTiming, rng: np.random.Generator,
                 source: ImageSource | None = None):
        self.truth = truth
        self.dt = check_number("simulation.dt", dt, positive=True)
        self.clock = FrameClock(timing, dt, rng)
        self.source = source
        n = truth.n
        self.n = n
        self.measured = np.full((n, 2), np.nan)
        self.visible = np.zeros(n, dtype=bool)
        self.confidence = np.zeros(n)
        self.moments = np.full((n, 5), np.nan)
        self.timestamp = math.nan
        self.captured = CapturedTruth(np.full(n, np.nan), np.full((4, 4), np.nan))
        self._ticks = 0

    # the truth, for the run record and the stopping rules
    cMo = property(lambda self: self.truth.cMo)
    points = property(lambda self: self.truth.points)
    pixels = property(lambda self: self.truth.pixels)
    depths = property(lambda self: self.truth.depths)
    error = property(lambda self: self.truth.error)
    pixel_error = property(lambda self: self.truth.pixel_error)
    border = property(lambda self: self.truth.border)
    min_border = property(lambda self: self.truth.min_border)
    min_depth = property(lambda self: self.truth.min_depth)
    max_depth = property(lambda self: self.truth.max_depth)
    finite = property(lambda self: self.truth.finite)

    @property
    def frame(self) -> np.ndarray | None:
        """The last rendered frame (None for an ideal sensor)."""
        return None if self.source is None else self.source.frame

    def observe(self, wMc: np.ndarray, wMo: np.ndarray) -> None:
        """One control period: the truth now; a frame if one is due; the latest delivered measurement."""
        t = self._ticks * self.dt
        self._ticks += 1
        truth = self.truth
        truth.observe(wMc, wMo)
        if truth.finite and self.clock.due(t):
            if self.source is None:
                payload = (truth.measured.copy(), truth.visible.copy(), truth.visible.astype(float),
                           np.full((self.n, 5), np.nan))
            else:
                payload = (*self.source.measure(truth.cMo), self.source.moments)
            self.clock.push(t, (*payload, truth.depths.copy(), truth.cMo.copy()))
        delivered = self.clock.deliver(t)
        if delivered is None:
            return
        self.timestamp, (pixels, visible, confidence, moments, depths, cMo) = delivered
        self.measured[:] = pixels
        self.visible = visible
        self.confidence[:] = confidence
        self.moments[:] = moments
        self.captured.depths, self.captured.cMo = depths, cMo
