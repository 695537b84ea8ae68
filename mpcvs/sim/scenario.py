"""Servoing scenarios: the camera, the target, the initial and desired poses, noise and limits.

A :class:`Scenario` is built in Python or loaded from a TOML file in ``problems/`` by
:func:`~mpcvs.sim.loader.load_scenario`. Poses follow the ViSP convention: ``cMo`` is the pose of
the target frame in the camera frame; the world frame is the target's frame at the start. A
scenario checks its own consistency on construction (goal and start in the image and in front of
the camera, a margin that leaves an image, a depth limit beyond the start), with an error naming
the field and the value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import numpy as np

from ..camera import PinholeCamera
from ..constraints import Constraints, ControlSpace
from ..controller import ServoTask, require
from ..errors import ConfigurationError, ScenarioError
from ..estimation import ConstantDepth, DepthEstimator, PoseEstimator
from ..estimation.homography import HomographyEstimator
from ..estimation.lookup import DEPTH_ESTIMATORS, POSE_ESTIMATORS, EstimatorSetup
from ..features.task import Task
from ..geometry import homogeneous, rotation_from_rpy, rotation_from_thetau, transform_points
from ..measurement import Truth
from ..rigs import ArmRig, FreeCamera, Rig
from ..validation import numeric_array
from ..world.image_sensor import SensorSettings, target_texture
from ..world.plant import Plant
from .settings import Noise, SimulationSettings

__all__ = ["Scenario", "Estimation", "Noise", "SimulationSettings", "square_target", "pose", "circle_target"]


def _numbers(field_name: str, value: Any, source: str | None) -> np.ndarray:
    """``value`` as a float array of numbers (never strings or bools), else a ScenarioError naming
    the field."""
    try:
        return numeric_array(value)
    except TypeError:
        raise ScenarioError(field_name, value, "must be numbers (not strings or booleans)", source) from None


def _frozen(array: np.ndarray) -> np.ndarray:
    """A read-only copy: a scenario is a value, and what its fields give is memoized (``_derived``),
    so its arrays cannot change in place (the caller's array stays writable)."""
    out = np.array(array, dtype=float)
    out.setflags(write=False)
    return out


def square_target(side: float) -> np.ndarray:
    """Four corners of a square of the given side, centred on the origin of the plane z = 0.

    Order: (-a, -a), (a, -a), (a, a), (-a, a) with a = side / 2.

    Parameters
    ----------
    side : float
        The side (m).

    Returns
    -------
    numpy.ndarray
        The corners (4, 3).
    """
    a = side / 2.0
    return np.array([[-a, -a, 0.0], [a, -a, 0.0], [a, a, 0.0], [-a, a, 0.0]])


def circle_target(radius: float, samples: int = 8) -> np.ndarray:
    """Points equally spaced on a circle centred on the origin of the plane z = 0.

    Counter-clockwise from the x axis: the contour of a circular target (the points the sensor, the
    pose estimator and the field-of-view constraints see).

    Parameters
    ----------
    radius : float
        The radius (m).
    samples : int, optional
        How many points.

    Returns
    -------
    numpy.ndarray
        The points (samples, 3).
    """
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not 0 < radius < math.inf:
        raise ConfigurationError(f"radius = {radius!r}: must be a finite number > 0 (m)")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 3:
        raise ConfigurationError(f"samples = {samples!r}: must be an integer >= 3")
    t = 2.0 * np.pi * np.arange(samples) / samples
    return np.column_stack([radius * np.cos(t), radius * np.sin(t), np.zeros(samples)])


def pose(translation: Sequence[float], *, rpy_deg: Sequence[float] | None = None,
         thetau_deg: Sequence[float] | None = None) -> np.ndarray:
    """4x4 pose from a translation and a rotation given as roll-pitch-yaw or theta-u, in degrees.

    With neither rotation, the rotation is the identity.

    Parameters
    ----------
    translation : sequence of float
        The translation (m).
    rpy_deg : sequence of float, optional
        ``(r, p, y)``, degrees: :math:`R_z(y) R_y(p) R_x(r)`.
    thetau_deg : sequence of float, optional
        The rotation vector :math:`\\theta u`, in degrees.

    Returns
    -------
    numpy.ndarray
        The 4x4 pose.
    """
    if rpy_deg is not None and thetau_deg is not None:
        raise ConfigurationError("give rpy_deg or thetau_deg, not both")
    if rpy_deg is not None:
        rot = rotation_from_rpy(*np.radians(np.asarray(rpy_deg, dtype=float)))
    elif thetau_deg is not None:
        rot = rotation_from_thetau(np.radians(np.asarray(thetau_deg, dtype=float)))
    else:
        rot = np.eye(3)
    return homogeneous(rot, np.asarray(translation, dtype=float))


@dataclass(frozen=True)
class Estimation:
    """Which estimators turn the measurements into what the controllers need.

    Attributes
    ----------
    depth : {"true", "desired", "homography", "filter"}, "package.module:Name" or float
        ``"true"``: the simulator's depths (an oracle) with the scenario's depth error;
        ``"desired"``: the depths at the goal; a number: that constant depth (m) for every point
        (:mod:`mpcvs.estimation.depth`);
        ``"homography"``: z_i = z*_i / alpha_i from the homography between the measured
        and the desired image (:mod:`mpcvs.estimation.homography`);
        ``"filter"``: estimated from the image motion and the known twist
        (:class:`mpcvs.estimation.motion.MotionDepth`), starting from ``depth_guess``;
        ``"package.module:Name"``: the user's own, built from the run's
        :class:`~mpcvs.estimation.lookup.EstimatorSetup` (:data:`~mpcvs.estimation.lookup.DEPTH_ESTIMATORS`).
    depth_guess : "desired" or float
        Initial guess of the ``"filter"``: the desired depths, or one constant depth (m).
    pose : {"pnp", "oracle", "homography"} or "package.module:Name"
        ``"pnp"``: perspective-n-point on the measured pixels with the controller's intrinsics;
        ``"oracle"``: the simulator's ground truth (:mod:`mpcvs.estimation.pose`);
        ``"homography"``: the decomposition of the homography, cMo = cMc* c*Mo;
        ``"package.module:Name"``: the user's own (:data:`~mpcvs.estimation.lookup.POSE_ESTIMATORS`).
    distance : "desired" or float
        :math:`d^*` of the homography estimators: read from the goal pose, or a guess (m).
    """

    depth: str | float = "true"
    pose: str = "pnp"
    distance: str | float = "desired"
    depth_guess: str | float = "desired"

    def __post_init__(self) -> None:
        if isinstance(self.depth, str):
            DEPTH_ESTIMATORS.builder(self.depth, "estimation.depth")
        else:
            require(isinstance(self.depth, (int, float)) and not isinstance(self.depth, bool)
                    and math.isfinite(self.depth) and self.depth > 0, "estimation.depth", self.depth,
                    "a constant depth must be a finite number > 0 (m)")
        require(isinstance(self.pose, str), "estimation.pose", self.pose, "must be an estimator name")
        POSE_ESTIMATORS.builder(self.pose, "estimation.pose")
        require(self.distance == "desired" or (isinstance(self.distance, (int, float))
                                               and not isinstance(self.distance, bool)
                                               and math.isfinite(self.distance) and self.distance > 0),
                "estimation.distance", self.distance, "must be 'desired' or a plane distance d* > 0 (m)")
        require(self.depth_guess == "desired" or (
            isinstance(self.depth_guess, (int, float)) and not isinstance(self.depth_guess, bool)
            and math.isfinite(self.depth_guess) and self.depth_guess > 0), "estimation.depth_guess",
            self.depth_guess, "must be 'desired' or a constant depth > 0 (m)")

    @property
    def uses_homography(self) -> bool:
        """True when an estimator reads the homography (:mod:`mpcvs.estimation.homography`)."""
        return self.depth == "homography" or self.pose == "homography"

    def depth_estimator(self, setup: EstimatorSetup) -> DepthEstimator:
        """The depth estimator named by ``depth``, built from the run's ``setup``.

        Parameters
        ----------
        setup : EstimatorSetup
            What the run's estimators may use (camera, goal, noise streams, truth).

        Returns
        -------
        DepthEstimator
            The estimator.
        """
        if not isinstance(self.depth, str):
            return ConstantDepth(float(self.depth), len(setup.desired_depths))
        return DEPTH_ESTIMATORS.build(self.depth, "estimation.depth", (setup,))

    def pose_estimator(self, setup: EstimatorSetup) -> PoseEstimator:
        """The pose estimator named by ``pose``, built from the run's ``setup``.

        Parameters
        ----------
        setup : EstimatorSetup
            What the run's estimators may use (camera, goal, noise streams, truth).

        Returns
        -------
        PoseEstimator
            The estimator.
        """
        return POSE_ESTIMATORS.build(self.pose, "estimation.pose", (setup,))


@dataclass(frozen=True)
class Scenario:
    """A visual servoing problem.

    Parameters
    ----------
    name : str
        Short identifier (file stem for scenario files).
    camera : PinholeCamera
        The true camera.
    target_points : (N, 3) array
        The target points in the target frame.
    initial_pose, desired_pose : (4, 4) arrays
        ``cMo`` at the start and at the goal.
    simulation : SimulationSettings
    noise : Noise
    constraints : Constraints
        Limits the task must respect: the twist and rate bounds are the plant's (a drive saturates
        every controller's command), the others are imposed by the predictive controllers and
        measured for all.
    features : tuple of feature names, ``"module:Name"`` specs or FeatureSets
        The feature task the controllers servo unless they bring their own (PBVS does).
    estimation : Estimation
        The depth and pose estimators.
    target_twist : (6,) array
        Constant body twist of the target (zero: a fixed target, the world frame is its frame).
    controllers : tuple of str
        Controllers that ``mpcvs run`` compares when none is named.
    description : str
    notes : dict
        Facts found while loading (e.g. the PnP residual of a pose given by pixels).
    rig : Rig
        What carries the camera (:mod:`mpcvs.rigs`): the free camera (the default; the world
        frame is the target's), an arm moving the camera (eye-in-hand) or the target
        (eye-to-hand; the world frame is the robot base), a mobile base, or a user's rig.
    initial_state : (n,) array or None
        The rig's state at the start; ``initial_pose`` must be the ``cMo`` it gives (a rig's
        ``placed`` builds such a rig). None: the state the initial pose fixes (the free camera),
        derived by :meth:`start_state` (so a copy with another ``initial_pose`` starts there).
    physics : MujocoSettings or None
        An arm rig simulated by MuJoCo (:mod:`mpcvs.world.mujoco_plant`); None: the rig's own
        kinematic plant.
    sensor : SensorSettings
        What measures the features and when (:mod:`mpcvs.world.image_sensor`): the ideal
        projection by default, or rendered frames read by a detector, on a camera's clock.
    """

    name: str
    camera: PinholeCamera
    target_points: np.ndarray
    initial_pose: np.ndarray
    desired_pose: np.ndarray
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    noise: Noise = field(default_factory=Noise)
    constraints: Constraints = field(default_factory=Constraints)
    features: tuple[Any, ...] = ("points",)
    estimation: Estimation = field(default_factory=Estimation)
    target_twist: np.ndarray = field(default_factory=lambda: np.zeros(6))
    controllers: tuple[str, ...] = ("ibvs-current", "ibvs-desired", "ibvs-mean", "pbvs", "pbvs-cMo")
    description: str = ""
    notes: dict[str, Any] = field(default_factory=dict)
    source: str | None = None
    rig: Rig = field(default_factory=FreeCamera)
    initial_state: np.ndarray | None = None
    physics: Any = None
    sensor: SensorSettings = field(default_factory=SensorSettings)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_memo", {})  # _derived's values (a validated scenario's own)
        for name, kind in (("camera", PinholeCamera), ("simulation", SimulationSettings), ("noise", Noise),
                           ("constraints", Constraints), ("estimation", Estimation), ("sensor", SensorSettings)):
            if not isinstance(getattr(self, name), kind):
                raise ScenarioError(name, getattr(self, name), f"must be a {kind.__name__}", self.source)
        points = _numbers("target.points", self.target_points, self.source)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 3 or not np.isfinite(points).all():
            raise ScenarioError("target.points", self.target_points, "must be a finite (N, 3) array with N >= 3",
                                self.source)
        object.__setattr__(self, "target_points", _frozen(points))
        if self.sensor.kind == "image":
            try:
                target_texture(self.sensor, points)
            except ConfigurationError as exc:
                name, _, rest = str(exc).partition(" = ")
                key = name.rpartition(".")[2]
                value = points.tolist() if name == "target.points" else getattr(self.sensor, key, None)
                raise ScenarioError(name, value, rest.split(": ", 1)[-1], self.source) from None
        twist = _numbers("target.twist", self.target_twist, self.source).reshape(-1)
        if twist.shape != (6,) or not np.isfinite(twist).all():
            raise ScenarioError("target.twist", self.target_twist, "must be 6 finite numbers", self.source)
        object.__setattr__(self, "target_twist", _frozen(twist))
        try:
            object.__setattr__(self, "features", tuple(Task(self.features).features))
        except ConfigurationError as exc:
            raise ScenarioError("task.features", self.features, str(exc), self.source) from None
        for label, value in (("initial", self.initial_pose), ("desired", self.desired_pose)):
            m = _numbers(label, value, self.source)
            if m.shape != (4, 4) or not np.isfinite(m).all():
                raise ScenarioError(label, value, "must be a finite 4x4 pose", self.source)
            if not np.allclose(m[3], [0, 0, 0, 1]):
                raise ScenarioError(label, value, "last row must be (0, 0, 0, 1)", self.source)
            r = m[:3, :3]
            if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) <= 0:
                raise ScenarioError(label, value, "rotation part is not a rotation matrix", self.source)
            depths = transform_points(m, points)[:, 2]
            if depths.min() <= self.simulation.camera_plane:
                i = int(np.argmin(depths))
                where = "behind the camera" if depths[i] <= 0 else \
                    f"closer than simulation.camera_plane = {self.simulation.camera_plane}"
                raise ScenarioError(label, value, f"target point {i} is {where} (Z = {depths[i]:.3g} m)", self.source)
            border = self.camera.border_distance(self.camera.project(transform_points(m, points)))
            if border.min() < 0:
                i = int(np.argmin(border))
                raise ScenarioError(label, value, f"target point {i} is outside the image "
                                    f"({-border[i]:.3g} px beyond the border)", self.source)
            object.__setattr__(self, f"{label}_pose", _frozen(m))
        self.controller_camera(self.noise.streams())  # a calibration error that draws an impossible camera
        self._check_rig()
        margin = self.constraints.margin_px
        if 2 * margin >= min(self.camera.width, self.camera.height):
            raise ScenarioError("constraints.margin_px", margin, f"leaves no image area in a {self.camera.width} x "
                                f"{self.camera.height} image", self.source)
        if self.simulation.max_depth is not None:
            z0 = transform_points(self.initial_pose, points)[:, 2].max()
            if self.simulation.max_depth <= z0:
                raise ScenarioError("simulation.max_depth", self.simulation.max_depth,
                                    f"must exceed the largest initial depth ({z0:.3g} m)", self.source)

    def __copy__(self) -> "Scenario":
        out = object.__new__(type(self))
        out.__dict__.update(self.__dict__)  # the same fields and the same memo (_derived)
        return out

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "_memo"}  # pickled (and deep-copied) without its memo

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state, _memo={})

    def _derived(self, name: str, inputs: tuple[Any, ...], make: Any) -> Any:
        """The value ``make()`` derived from the fields ``inputs``, memoized while those fields are
        the same objects.

        A scenario is a frozen value, so what its fields give is computed once; the memo is shared
        by the shallow copies of :func:`~mpcvs.analysis.sweep.sample_scenario` (they differ in the
        initial pose and the noise, which no memoized value reads), so the samples of a sweep
        compute it once (:meth:`__copy__`). A copy made by :meth:`with_changes`, a deep copy and an
        unpickled scenario start a memo of their own.
        """
        memo = self.__dict__.setdefault("_memo", {})
        entry = memo.get(name)
        if entry is None or any(a is not b for a, b in zip(entry[0], inputs)):
            entry = memo[name] = (inputs, make())
        return entry[1]

    def _desired_points(self) -> np.ndarray:
        """The target points in the desired camera frame (N, 3), memoized (:meth:`_derived`): do not modify."""
        return self._derived("desired_points", (self.desired_pose, self.target_points),
                             lambda: transform_points(self.desired_pose, self.target_points))

    def _check_rig(self) -> None:
        rig = self.rig
        if not isinstance(rig, Rig):
            raise ScenarioError("rig", rig, "must be a mpcvs Rig", self.source)
        if self.physics is not None:
            from ..world.mujoco_plant import MujocoSettings  # the world's settings, without MuJoCo itself

            if not isinstance(self.physics, MujocoSettings):
                raise ScenarioError("robot.plant", self.physics, "must be None or a MujocoSettings", self.source)
            if not isinstance(rig, ArmRig):
                raise ScenarioError("robot.plant", "mujoco", f"needs an arm, not a {rig.kind} rig", self.source)
        if self.sensor.kind == "image" and self.sensor.renderer == "mujoco" and not isinstance(rig, ArmRig):
            raise ScenarioError("sensor.renderer", "mujoco", f"needs an arm, not a {rig.kind} rig", self.source)
        if self.target_twist.any() and not rig.twist_control:
            raise ScenarioError("target.twist", self.target_twist.tolist(), "a target moving by itself is only "
                                f"simulated with the free camera, not with a {rig.kind} rig", self.source)
        x0 = rig.state_for(self.initial_pose) if self.initial_state is None else self.initial_state
        if x0 is None:
            raise ScenarioError("rig.initial_state", None, f"a {rig.kind} rig needs its initial state", self.source)
        x0 = _numbers("rig.initial_state", x0, self.source).reshape(-1)
        if not rig.is_state(x0):
            raise ScenarioError("rig.initial_state", x0.tolist(), f"must be {rig.state_dimension} finite numbers "
                                f"for a {rig.kind} rig", self.source)
        limits = rig.joint_range
        if limits is not None:
            at = x0[list(limits.state)]
            if ((at < limits.lower) | (at > limits.upper)).any():
                raise ScenarioError("rig.initial_state", x0.tolist(), f"outside the joint limits "
                                    f"({limits.lower.tolist()} .. {limits.upper.tolist()})", self.source)
        if self.initial_state is not None:
            object.__setattr__(self, "initial_state", _frozen(x0))
        cMo = np.asarray(rig.camera_target(x0), dtype=float)
        if not np.allclose(cMo, self.initial_pose, atol=1e-6):
            raise ScenarioError("initial", self.initial_pose.tolist(), "is not the cMo the initial state gives "
                                f"({np.round(cMo, 6).tolist()})", self.source)

    @property
    def n_points(self) -> int:
        """The number of target points N."""
        return int(self.target_points.shape[0])

    @property
    def max_depth(self) -> float:
        """The depth beyond which a run stops as ``retreated``."""
        if self.simulation.max_depth is not None:
            return self.simulation.max_depth
        z0 = transform_points(self.initial_pose, self.target_points)[:, 2].max()
        zd = self._desired_points()[:, 2].max()
        return 5.0 * max(z0, zd)

    def desired_pixels(self) -> np.ndarray:
        """The features in the desired image.

        Returns
        -------
        numpy.ndarray
            (N, 2) pixels.
        """
        return self._derived("desired_pixels", (self.camera, self.desired_pose, self.target_points),
                             lambda: self.camera.project(self._desired_points())).copy()

    def initial_pixels(self) -> np.ndarray:
        """The features in the initial image.

        Returns
        -------
        numpy.ndarray
            (N, 2) pixels.
        """
        return self.camera.project(transform_points(self.initial_pose, self.target_points))

    def with_changes(self, **changes: Any) -> "Scenario":
        """A copy with some fields replaced.

        Parameters
        ----------
        **changes
            Fields and their new values (e.g. ``simulation=SimulationSettings(dt=0.01)``).

        Returns
        -------
        Scenario
            The copy, validated again.
        """
        return replace(self, **changes)

    def start_state(self) -> np.ndarray:
        """The rig's state at the start.

        Returns
        -------
        numpy.ndarray
            ``initial_state``, or the state ``initial_pose`` fixes.
        """
        if self.initial_state is not None:
            return self.initial_state
        return np.asarray(self.rig.state_for(self.initial_pose), dtype=float)

    def controller_camera(self, streams: dict[str, np.random.Generator]) -> PinholeCamera:
        """The controller's camera model: the true one with the calibration error drawn from the streams.

        Parameters
        ----------
        streams : dict of str to numpy.random.Generator
            The run's random streams (the focal and principal-point ones are drawn from).

        Returns
        -------
        PinholeCamera
            The camera model.
        """
        noise = self.noise
        if noise.focal_error == 0 and noise.principal_point_error == 0:
            return self.camera
        try:
            return self.camera.perturbed(streams["focal"], streams["principal_point"], noise.focal_error,
                                         noise.principal_point_error)
        except ConfigurationError as exc:
            raise ScenarioError("noise.focal_error", noise.focal_error,
                                f"draws an impossible camera ({exc}); use a smaller error or another seed",
                                self.source) from None

    def controller_view(self, streams: dict[str, np.random.Generator] | None = None, truth: Truth | None = None
                        ) -> tuple[PinholeCamera, DepthEstimator, PoseEstimator]:
        """The controller's camera model and the depth and pose estimators of a run.

        Parameters
        ----------
        streams : dict of str to numpy.random.Generator, optional
            The noise streams they are drawn from (by default the scenario's, as
            :func:`mpcvs.simulate` draws them).
        truth : Truth, optional
            Where oracle estimators read the truth (the simulated world).

        Returns
        -------
        tuple
            ``(camera, depth estimator, pose estimator)``.
        """
        streams = streams or self.noise.streams()
        camera = self.controller_camera(streams)
        desired_depths = self._desired_points()[:, 2].copy()
        homography = HomographyEstimator(camera, self.desired_pixels(), self.desired_pose, self.target_points,
                                         self.estimation.distance) if self.estimation.uses_homography else None
        setup = EstimatorSetup(camera, self.target_points, desired_depths, self.noise.depth_error, streams["depth"],
                               self.noise.pixel_std, self.estimation.depth_guess, homography, truth)
        return camera, self.estimation.depth_estimator(setup), self.estimation.pose_estimator(setup)

    def servo_task(self, camera: PinholeCamera, depth_factors: np.ndarray | None = None) -> ServoTask:
        """What a controller may know about this scenario, seen through ``camera``.

        Parameters
        ----------
        camera : PinholeCamera
            The controller's camera model.
        depth_factors : numpy.ndarray, optional
            The depth-error factors of the ``"true"`` depth estimator, which the desired depths
            carry.

        Returns
        -------
        ServoTask
            The task.
        """
        desired_points = self._desired_points()
        factors = np.ones(self.n_points) if depth_factors is None else depth_factors
        return ServoTask(camera=camera, desired_pixels=self.desired_pixels(),
                         desired_depths=desired_points[:, 2] * factors,
                         cdMo=self.desired_pose.copy(), target_points=self.target_points.copy(),
                         dt=self.simulation.dt, control=self._control_space(),
                         features=self._derived("task", (self.features,), lambda: Task(self.features)),
                         constraints=self.constraints, rig=self.rig,
                         latency=self.sensor.timing.latency_frames * self.sensor.timing.period(self.simulation.dt))

    def _control_space(self) -> ControlSpace:
        return self._derived("control", (self.rig, self.constraints, self.simulation),
                             lambda: self.rig.control_space(self.constraints, self.simulation.dt))

    def plant(self) -> Plant:
        """The plant at the start of a run.

        Returns
        -------
        Plant
            The rig in its initial state behind its drive (an arm simulated by MuJoCo with
            ``physics``), the target moving with ``target_twist`` (the free camera).
        """
        if self.physics is not None:
            return self.physics.plant(self.rig, self.start_state(), self.simulation.dt, self.camera,
                                      self.target_points)
        return Plant(self.rig, self.start_state(), self._control_space(), self.target_twist)
