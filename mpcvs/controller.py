"""The interface every controller of mpcvs implements, classical or predictive.

The harness (:func:`mpcvs.simulate`) calls :meth:`Controller.reset` once with the
:class:`ServoTask` (what the controller is allowed to know about the task: the controller's camera
model, the goal, the feature task, the plant's control space and the limits), then
:meth:`Controller.step` once per control period with an :class:`Observation` (the measured pixels
and what the estimators made of them); each step returns a :class:`Command`: the plant's control
(for the free camera, the twist ``[vx, vy, vz, wx, wy, wz]`` in the camera frame), plus what the
run records about the step (status, solve time, iterations, fallback used, interaction matrix).

A controller never raises and never returns a non-finite twist during a run: a degenerate
configuration or a solver failure is reported through :attr:`Command.status` with a finite, safe
twist.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .camera import PinholeCamera
from .constraints import Constraints, ControlSpace
from .errors import ConfigurationError
from .validation import check_period

__all__ = ["Controller", "ServoTask", "Observation", "Command", "Status", "require", "NEEDS"]


class Status:
    """Step status strings recorded in a run (``Command.status``)."""

    OK = "ok"
    SINGULAR = "singular_interaction"   #: L_hat rank-deficient: minimum-norm least-squares twist
    SOLVER_FAILED = "solver_failed"     #: the optimizer did not return a usable solution
    INFEASIBLE = "infeasible"           #: the optimization problem has no feasible point
    TIMEOUT = "timeout"                 #: the optimizer hit its time or iteration limit
    INVALID_INPUT = "invalid_input"     #: the observation is unusable (point behind the camera ...)
    #: too few visible features for the task (fewer rows than the control needs): minimum-norm twist
    INSUFFICIENT_FEATURES = "insufficient_features"
    DEADLINE = "deadline"               #: the step overran the servo's deadline: the fallback was applied
    NON_FINITE = "non_finite_command"   #: the controller returned a non-finite command: zero applied

    ALL = (OK, SINGULAR, SOLVER_FAILED, INFEASIBLE, TIMEOUT, INVALID_INPUT, INSUFFICIENT_FEATURES, DEADLINE,
           NON_FINITE)


#: What a controller may declare it reads (:meth:`Controller.needs`) besides the measurement itself
#: (the pixels, the visibility flags and the time, always given): the estimates ``"depth"``,
#: ``"pose"`` and ``"points"`` (the measured points back-projected at the estimated depths), and the
#: robot's readings ``"wMc"`` (odometry), ``"previous_control"`` (the control applied over the last
#: period), ``"joints"`` (encoders) and ``"moments"`` (the dots' measured ellipses). The observation
#: carries exactly what is declared; the rest is NaN (None for the joints).
NEEDS = ("depth", "pose", "points", "wMc", "previous_control", "joints", "moments")


def require(condition: bool, name: str, value: Any, reason: str) -> None:
    """Raise :class:`~mpcvs.errors.ConfigurationError` naming ``name`` unless ``condition``.

    Parameters
    ----------
    condition : bool
        What must hold.
    name : str
        The field's name.
    value : object
        The field's value, shown in the message.
    reason : str
        What the value must be.

    Raises
    ------
    ConfigurationError
        ``"{name} = {value!r}: {reason}"`` when ``condition`` is false.
    """
    if not condition:
        raise ConfigurationError(f"{name} = {value!r}: {reason}")


def _free_camera() -> Any:
    from .rigs import FreeCamera

    return FreeCamera()


def _point_task() -> Any:
    from .features.task import Task

    return Task(["points"])


@dataclass(frozen=True)
class ServoTask:
    """What a controller knows about the task; built by the harness from a scenario.

    Attributes
    ----------
    camera : PinholeCamera
        The controller's camera model (it differs from the true camera when the scenario
        simulates a calibration error).
    desired_pixels : ndarray (N, 2)
        The target points in the desired image, in pixels.
    desired_depths : ndarray (N,)
        Depths of the points at the desired pose (used by the desired and mean L).
    cdMo : ndarray (4, 4)
        Desired pose of the target in the camera frame.
    target_points : ndarray (N, 3)
        The target model, in the target frame.
    dt : float
        Control period in seconds.
    control : ControlSpace
        The plant's control: its size, bounds and rate limits.
    features : Task
        The scenario's feature task (image points unless the scenario names others); a controller
        with features of its own servoes those instead.
    constraints : Constraints
        The limits the task must respect (image margin, depth, workspace, terminal).
    rig : Rig
        What carries the camera (:mod:`mpcvs.rigs`): its control is the plant's, its Jacobian
        maps it to the camera twist, its model predicts (the free camera by default).
    latency : float
        The known image-to-command latency (s, >= 0): how much older than the current period a
        measurement is when it arrives (the scenario's ``sensor.latency_frames`` frame periods);
        the predictive controllers compensate it (:mod:`mpcvs.mpc.latency`).
    """

    camera: PinholeCamera
    desired_pixels: np.ndarray
    desired_depths: np.ndarray
    cdMo: np.ndarray
    target_points: np.ndarray
    dt: float
    control: ControlSpace = field(default_factory=lambda: ControlSpace.camera_twist(Constraints()))
    features: Any = field(default_factory=lambda: _point_task())
    constraints: Constraints = field(default_factory=Constraints)
    rig: Any = field(default_factory=lambda: _free_camera())
    latency: float = 0.0

    def __post_init__(self) -> None:
        check_period("task.dt", self.dt)
        require(isinstance(self.latency, (int, float)) and not isinstance(self.latency, bool)
                and math.isfinite(self.latency) and self.latency >= 0, "task.latency", self.latency,
                "must be a finite number of seconds >= 0")

    @property
    def n_points(self) -> int:
        """The number of target points N."""
        return int(self.desired_pixels.shape[0])

    @classmethod
    def from_goal(cls, camera: PinholeCamera, target_points: Any, *, dt: float, desired_pose: Any = None,
                  desired_pixels: Any = None, desired_depths: Any = None, control: ControlSpace | None = None,
                  constraints: Constraints | None = None, features: Any = None, rig: Any = None) -> "ServoTask":
        """The task of servoing the camera to a goal, from what a user knows.

        The camera model, the target model and the goal: the desired pose ``cdMo``, or the desired
        image (``desired_pixels`` with the points' ``desired_depths``, the ``cdMo`` they give then
        fitted by :func:`~mpcvs.geometry.rigid_transform`). No initial pose: the servo starts
        wherever the first measurement finds the camera.

        Parameters
        ----------
        camera : PinholeCamera
            The controller's camera model.
        target_points : array_like
            The target model (N, 3), target frame, N >= 3.
        dt : float
            The control period (s, > 0).
        desired_pose : array_like, optional
            The goal ``cdMo`` (4x4); give it or the desired pixels and depths, not both.
        desired_pixels : array_like, optional
            The points in the desired image (N, 2), pixels.
        desired_depths : array_like, optional
            The points' depths at the goal (N,), m.
        control : ControlSpace, optional
            The plant's control; defaults to the camera twist bounded by ``constraints`` (it must be
            given with a rig commanded by its own control).
        constraints : Constraints, optional
            The limits (none by default).
        features : Task or sequence, optional
            A task, feature sets or names; the image points by default.
        rig : Rig, optional
            What carries the camera; the free camera (:class:`mpcvs.rigs.FreeCamera`) by default.

        Returns
        -------
        ServoTask
            The task, its desired pixels those the goal projects to.

        Raises
        ------
        ConfigurationError
            Naming the field when an argument is malformed, the desired image is not a rigid view of
            the target, or a point is behind the camera or outside the image at the goal.
        """
        from .features.task import Task, as_task
        from .geometry import rigid_transform, transform_points

        require(isinstance(camera, PinholeCamera), "camera", camera, "must be a PinholeCamera")
        points = np.array(target_points, dtype=float)
        require(points.ndim == 2 and points.shape[1] == 3 and points.shape[0] >= 3 and bool(np.isfinite(points).all()),
                "target_points", target_points, "must be a finite (N, 3) array with N >= 3")
        n = points.shape[0]
        require(not isinstance(dt, bool) and isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0, "dt", dt,
                "must be a finite number > 0 (s)")
        constraints = Constraints() if constraints is None else constraints
        require(isinstance(constraints, Constraints), "constraints", constraints, "must be a Constraints")
        rig = _free_camera() if rig is None else rig
        require(control is not None or rig.twist_control, "control", control,
                f"must be given with the {getattr(rig, 'kind', rig)!r} rig")
        control = ControlSpace.camera_twist(constraints) if control is None else control
        require(isinstance(control, ControlSpace), "control", control, "must be a ControlSpace")
        by_image = desired_pixels is not None or desired_depths is not None
        require((desired_pose is None) == by_image, "desired_pose", desired_pose,
                "give the desired pose, or the desired pixels and depths, not both")
        if desired_pose is not None:
            cdMo = np.array(desired_pose, dtype=float)
            require(cdMo.shape == (4, 4) and bool(np.isfinite(cdMo).all()) and np.allclose(cdMo[3], [0, 0, 0, 1]),
                    "desired_pose", desired_pose, "must be a finite 4x4 homogeneous pose")
            seen = transform_points(cdMo, points)
        else:
            pixels = np.array(desired_pixels, dtype=float)
            depths = np.array(desired_depths, dtype=float).reshape(-1)
            require(pixels.shape == (n, 2) and bool(np.isfinite(pixels).all()), "desired_pixels", desired_pixels,
                    f"must be a finite ({n}, 2) array (one pixel per target point)")
            require(depths.shape == (n,) and bool(np.isfinite(depths).all()), "desired_depths", desired_depths,
                    f"must be {n} finite depths (m)")
            seen = camera.back_project(pixels, depths)
            cdMo = rigid_transform(points, seen)
            residual = float(np.abs(transform_points(cdMo, points) - seen).max())
            require(residual <= 1e-6 * max(1.0, float(np.abs(seen).max())), "desired_pixels", desired_pixels,
                    f"with these depths, the points are not a rigid view of target_points (residual {residual:.3g} m)")
        require(bool((seen[:, 2] > 0).all()), "desired_depths", seen[:, 2].tolist(), "every point must be in front "
                "of the camera at the goal")
        goal_pixels = camera.project(seen)
        require(bool((camera.border_distance(goal_pixels) >= 0).all()), "desired_pixels", goal_pixels.tolist(),
                "every point must be in the image at the goal")
        task = as_task(features) if features is not None else Task(["points"])
        return cls(camera=camera, desired_pixels=goal_pixels, desired_depths=seen[:, 2].copy(), cdMo=cdMo,
                   target_points=points, dt=float(dt), control=control, features=task, constraints=constraints,
                   rig=rig)


@dataclass
class Observation:
    """What the controller receives at one control step (arrays may be reused between steps).

    Attributes
    ----------
    time : float
        Time since the servo's first measurement (s).
    pixels : ndarray (N, 2)
        Measured image points (with the scenario's pixel noise); NaN where not ``visible``.
    visible : ndarray (N,) of bool
        Whether each point is in the image and in front of the camera.
    depths : ndarray (N,)
        Depth estimates of the points (the scenario's depth estimator).
    cMo : ndarray (4, 4)
        Estimate of the target pose in the camera frame (the scenario's pose estimator: PnP by
        default); NaN when it could not be estimated or the controller does not need it.
    points : ndarray (N, 3)
        Estimated points in the camera frame: the measured pixels back-projected with the
        controller's camera at the estimated depths (NaN when the controller does not need them).
    wMc : ndarray (4, 4)
        Camera pose in the world frame, from the robot's odometry.
    previous_control : ndarray (n,)
        The control applied during the previous period (zero at the start).
    joints : ndarray (n,) or None
        The rig's readings of its state (an arm's joint encoders; a mobile base's odometry and pan
        encoder); None for the free camera, whose state is ``wMc``.
    stamp : float
        The measurement's own timestamp (s, the camera's clock; ``time`` when not given).
    moments : ndarray (N, 5) or None
        The measured ellipse of each point's dot, normalized ``(x_g, y_g, n20, n11, n02)``
        (:func:`~mpcvs.features.ellipse.ellipse_from_pixels` of the measurement's, with the
        controller's camera); NaN where not measured (None: not given).

    Only what the controller declares (:data:`NEEDS`) is filled; the rest is NaN.
    """

    time: float
    pixels: np.ndarray
    depths: np.ndarray
    cMo: np.ndarray
    points: np.ndarray
    wMc: np.ndarray
    previous_control: np.ndarray
    visible: np.ndarray | None = None
    joints: np.ndarray | None = None
    stamp: float | None = None
    moments: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.stamp is None:
            self.stamp = self.time
        if self.visible is None:
            self.visible = np.isfinite(np.asarray(self.pixels, float)).all(axis=-1)


@dataclass
class Command:
    """The output of a control step.

    Attributes
    ----------
    control : ndarray (n,)
        The plant's control (the camera twist for the free camera); always finite.
    status : str
        One of :class:`Status`.
    solve_time : float
        Seconds spent in the numerical solver (0 for the classical laws).
    iterations : int
        Solver iterations (0 for the classical laws).
    fallback : str
        ``""`` when the controller's own answer was used, else which fallback produced ``control``.
    interaction : ndarray or None
        The interaction matrix the controller used (k x 6), for ``cond(L_hat)``.
    message : str
        Details for a non-ok status.
    stability : float
        A stability measure the controller reports along the run (the joint-space law's
        :math:`\\lambda_{min}` of seed 002's condition); NaN when it has none.
    """

    control: np.ndarray
    status: str = Status.OK
    solve_time: float = 0.0
    iterations: int = 0
    fallback: str = ""
    interaction: np.ndarray | None = None
    message: str = ""
    stability: float = float("nan")


class Controller(ABC):
    """Base class of all controllers: ``reset(task)`` once, then ``step(observation)``."""

    #: Short name used by the CLI, the metrics tables and the figures.
    name: str = "controller"
    #: The controller's own feature task (None: it servoes the scenario's).
    features: Any = None
    #: True when the controller commands the camera twist, or the rig's control through the rig's
    #: camera Jacobian (its pseudo-inverse or its model); False for laws commanding a rig's control
    #: of their own (joint torques, joint positions).
    commands_twist: bool = True

    @abstractmethod
    def reset(self, task: ServoTask) -> None:
        """Prepare for a run of ``task`` (build and compile what the steps need).

        Parameters
        ----------
        task : ServoTask
            What the controller knows about the task.
        """

    @abstractmethod
    def step(self, observation: Observation) -> Command:
        """Compute the control to apply during the next control period.

        Parameters
        ----------
        observation : Observation
            The measurement and the estimates the controller declared (:meth:`needs`).

        Returns
        -------
        Command
            A finite control and the step's status.
        """

    #: True when the controller maps its camera twist to a rig's own control through
    #: :math:`J(x)^+` (the classical laws: :class:`mpcvs.laws.through_rig.TwistLaw`).
    through_rig: bool = False

    def serves(self, rig: Any) -> str:
        """Why this controller cannot serve ``rig``: the one place a controller refuses a rig.

        A controller that :attr:`commands_twist` serves no rig without a camera Jacobian of its
        control (:attr:`~mpcvs.rigs.base.Rig.no_camera_jacobian`, e.g. a torque-driven arm);
        otherwise :meth:`serves_rig` says.

        Parameters
        ----------
        rig : Rig
            What carries the camera.

        Returns
        -------
        str
            The reason; ``""`` when it can.
        """
        if self.commands_twist and rig.no_camera_jacobian:
            return (f"it commands the camera twist (mapped through the rig's camera Jacobian), and the "
                    f"{rig.kind} rig has none: {rig.no_camera_jacobian}")
        return self.serves_rig(rig)

    def serves_rig(self, rig: Any) -> str:
        """The controller's own reason not to serve ``rig`` (see :meth:`serves`).

        By default a controller that commands the camera twist serves the rigs whose control is the
        twist, and every rig when it maps the twist through :math:`J(x)^+` (:attr:`through_rig`:
        every classical law, :mod:`mpcvs.laws.through_rig`); the predictive controllers predict with
        the rig (:mod:`mpcvs.mpc.models`).

        Parameters
        ----------
        rig : Rig
            What carries the camera.

        Returns
        -------
        str
            The reason; ``""`` when it can.
        """
        if rig.twist_control or self.through_rig:
            return ""
        return (f"it commands the camera twist, and the {rig.kind} rig is commanded by its own control "
                "(no mapping through J(x)^+ for this controller)")

    def check_rig(self, task: ServoTask) -> None:
        """Refuse the task's rig when :meth:`serves` gives a reason: the one place a controller does.

        Parameters
        ----------
        task : ServoTask
            The task, whose ``rig`` is checked.

        Raises
        ------
        ConfigurationError
            Naming the controller and the rig.
        """
        reason = self.serves(task.rig)
        if reason:
            raise ConfigurationError(f"controller {self.name!r} cannot serve the {task.rig.kind} rig: {reason}")

    def task_features(self, task: ServoTask) -> Any:
        """The feature task this controller servoes on ``task``.

        Parameters
        ----------
        task : ServoTask
            The task.

        Returns
        -------
        Task
            Its own :attr:`features`, else the scenario's.
        """
        return self.features or task.features

    def needs(self, task: ServoTask) -> frozenset[str]:
        """What this controller reads on ``task`` besides the measurement, so the servo computes only those.

        The others are NaN in the observation. Exact: a controller reading more than it declares
        gets NaN (tests/test_servo.py checks every registered one).

        Parameters
        ----------
        task : ServoTask
            The task.

        Returns
        -------
        frozenset of str
            Names among :data:`NEEDS`.
        """
        return frozenset({"depth", "pose", "points"})

    def fallback(self, observation: Observation, reason: str) -> Command | None:
        """The command to apply instead of the last step's, which overran the servo's deadline.

        The predictive controllers follow their previous plan (:mod:`mpcvs.mpc.base`).

        Parameters
        ----------
        observation : Observation
            The observation of the late step.
        reason : str
            Why the fallback is needed (for the command's message).

        Returns
        -------
        Command or None
            A command with status :attr:`Status.DEADLINE`; None: the controller has none of its
            own, and :class:`mpcvs.Servo` stops (zero control).
        """
        return None

    def settings(self) -> dict[str, Any]:
        """The controller's settings, for the run metadata.

        Returns
        -------
        dict
            JSON-serializable settings.
        """
        return {}
