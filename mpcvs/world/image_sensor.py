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
        ``"ideal"``: the true projection plus the scenario's pixel noise; ``"image"``: a rendered
        frame read by a detector or tracker.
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
        """The sensor's settings, for a run's metadata.

        Returns
        -------
        dict
            ``kind`` and the timing's settings; with ``kind = "image"`` also the renderer, the
            detector, the tag id, the dot radius and the imaging parameters.
        """
        out: dict[str, Any] = {"kind": self.kind, **self.timing.settings()}
        if self.kind == "image":
            im = self.imaging
            out.update(renderer=self.renderer, detector=self.detector, tag_id=self.tag_id, dot_radius=self.dot_radius,
                       exposure=im.exposure, gain=im.gain, background=im.background, blur_sigma=im.blur_sigma,
                       read_noise=im.read_noise, shot_noise=im.shot_noise, supersample=im.supersample)
        return out


def target_texture(settings: SensorSettings, target_points: np.ndarray) -> Texture:
    """The texture whose features are the target points (module docstring).

    Black dots centred on the points (``detector = "dots"``; radius ``dot_radius`` or a sixth of
    the smallest distance between points), else an AprilTag whose black square's corners are the
    four points.

    Parameters
    ----------
    settings : SensorSettings
        The sensor (its ``detector``, ``tag_id`` and ``dot_radius``).
    target_points : (N, 3) array
        The target model in the target frame, in its plane z = 0; for a tag, the square's corners
        in the order (-a, -a), (a, -a), (a, a), (-a, a) (:func:`mpcvs.square_target`).

    Returns
    -------
    Texture
        The target's texture, placed in the target frame.

    Raises
    ------
    ConfigurationError
        Naming ``target.points`` when the points cannot carry the texture (not in z = 0, not the
        4 corners of a square for a tag), or ``sensor.dot_radius`` when the dots would touch.
    """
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


class Frames(Protocol):
    """What draws an :class:`ImageSource`'s frames.

    :class:`~mpcvs.world.render.Renderer` and :class:`~mpcvs.world.mujoco_sensor.MujocoFrames` do.
    """

    def render(self, cMo: np.ndarray) -> np.ndarray:
        """The camera frame with the target at a pose.

        Parameters
        ----------
        cMo : (4, 4) array
            The target's pose in the camera frame.

        Returns
        -------
        numpy.ndarray
            The (H, W) uint8 grey frame.
        """
        ...


class ImageSource:
    """Renders the frame at the true pose and lets the detector read it; keeps the last ``frame``.

    A dot tracker's ellipses are measured too (:func:`~mpcvs.world.detected_features.dot_moments`,
    the optics' ``blur_sigma`` px taken off), kept in ``moments``.

    Parameters
    ----------
    renderer : Frames
        Draws the frames (:class:`~mpcvs.world.render.Renderer` or
        :class:`~mpcvs.world.mujoco_sensor.MujocoFrames`).
    detector : FeatureDetector
        Reads them (:mod:`mpcvs.world.detectors`, :mod:`mpcvs.world.trackers`).
    blur_sigma : float, optional
        The optics' blur (px) taken off a dot tracker's moments (default 0).
    """

    def __init__(self, renderer: Frames, detector: FeatureDetector, blur_sigma: float = 0.0):
        self.renderer = renderer
        self.detector = detector
        self.blur_sigma = float(blur_sigma)
        self.frame: np.ndarray | None = None
        self.moments: np.ndarray | None = None

    @classmethod
    def from_settings(cls, settings: SensorSettings, camera: PinholeCamera, target_points: np.ndarray,
                      streams: dict[str, np.random.Generator]) -> "ImageSource":
        """The planar renderer of the target's texture and the detector the settings name.

        Parameters
        ----------
        settings : SensorSettings
            The sensor (``kind = "image"``, ``renderer = "planar"``).
        camera : PinholeCamera
            The true camera.
        target_points : (N, 3) array
            The target model in the target frame (:func:`target_texture`).
        streams : dict of str to numpy.random.Generator
            The named random streams of the imaging noise (:func:`~mpcvs.world.photometry.expose`).

        Returns
        -------
        ImageSource
            The source of the frames and their detections.
        """
        texture = target_texture(settings, target_points)
        renderer = Renderer(camera, [texture], settings.imaging, streams)
        return cls(renderer, make_detector(settings, len(target_points), texture), settings.imaging.blur_sigma)

    def measure(self, cMo: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Render the frame at a pose and read it with the detector.

        The dots' ellipses in pixels go to ``moments`` (N, 5; NaN where not measured or without a
        dot tracker).

        Parameters
        ----------
        cMo : (4, 4) array
            The target's true pose in the camera frame.

        Returns
        -------
        tuple of numpy.ndarray
            ``(pixels, visible, confidence)`` of the detector (copies): (N, 2) mpcvs pixels (NaN
            where not found), (N,) bool, (N,) in [0, 1].
        """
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
    """The truth when the delivered measurement was captured (:class:`~mpcvs.measurement.Truth`).

    What the oracle estimators read, so that an oracle's depths and pose belong to the pixels they
    go with (NaN before the first measurement).

    Attributes
    ----------
    depths : (N,) array
        The target points' true depths (m) at the capture.
    cMo : (4, 4) array
        The target's true pose in the camera frame at the capture.
    """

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
        Frame rate, latency, jitter and dropped frames (:class:`~mpcvs.world.timing.FrameClock`).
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

    # the truth now, for the run record and the stopping rules (the truth sensor's, after observe)
    @property
    def cMo(self) -> np.ndarray:
        """The target's true pose in the camera frame (4x4)."""
        return self.truth.cMo

    @property
    def points(self) -> np.ndarray:
        """The target points in the true camera frame (N, 3)."""
        return self.truth.points

    @property
    def pixels(self) -> np.ndarray:
        """The target points' true pixels (N, 2), without noise."""
        return self.truth.pixels

    @property
    def depths(self) -> np.ndarray:
        """The target points' true depths (N,)."""
        return self.truth.depths

    @property
    def error(self) -> np.ndarray:
        """The true feature error (2N,), normalized coordinates less the goal's."""
        return self.truth.error

    @property
    def pixel_error(self) -> float:
        """The largest distance (px) of a true pixel from its goal pixel."""
        return self.truth.pixel_error

    @property
    def border(self) -> np.ndarray:
        """Each true pixel's distance (px) to the image border (N,; negative outside)."""
        return self.truth.border

    @property
    def min_border(self) -> float:
        """The smallest of :attr:`border` (px)."""
        return self.truth.min_border

    @property
    def min_depth(self) -> float:
        """The smallest true depth (m)."""
        return self.truth.min_depth

    @property
    def max_depth(self) -> float:
        """The largest true depth (m)."""
        return self.truth.max_depth

    @property
    def finite(self) -> bool:
        """Whether the true pose is finite."""
        return self.truth.finite

    @property
    def frame(self) -> np.ndarray | None:
        """The last rendered frame (None for an ideal sensor)."""
        return None if self.source is None else self.source.frame

    def observe(self, wMc: np.ndarray, wMo: np.ndarray) -> None:
        r"""One control period: the truth now; a frame if one is due; the latest delivered measurement.

        The k-th call is at :math:`t = k\,\Delta t`; the measurement (``measured``, ``visible``,
        ``confidence``, ``timestamp``, ``captured``) changes only when the clock delivers one.

        Parameters
        ----------
        wMc : (4, 4) array
            The camera's true pose in the world.
        wMo : (4, 4) array
            The target's true pose in the world.
        """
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
