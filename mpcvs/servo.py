r"""The online loop: estimators and a controller fed what a real camera and robot give.

:class:`Servo` is what runs once per frame, in the simulator (:func:`mpcvs.simulate` is the
simulated world -- plant and sensor -- driving one) and in a user's own camera loop alike::

    task = ServoTask.from_goal(camera, target_points, desired_pose=cdMo, dt=1 / 30)
    servo = Servo(task, make_controller("qp-mpc"))
    while True:
        pixels, visible, stamp = my_detector(frame)          # (N, 2), (N,), seconds
        out = servo.step(Measurement(stamp, pixels, visible, wMc=odometry()))
        robot.send(out.control)                              # out.status says how it was made

Each :meth:`Servo.step`

1. updates the depth estimator with the measured pixels and the camera motion since the last
   frame (filters from motion hold their state for a point not visible);
2. computes only what the controller declares it reads (:meth:`~mpcvs.controller.Controller.needs`):
   the depths, the pose (PnP on the visible points by default), the back-projected points, and
   passes the robot's readings it declares (odometry ``wMc``, the previous control, the joints, the
   dots' measured ellipses ``moments`` normalized with the task's camera); the
   rest of the :class:`~mpcvs.controller.Observation` is NaN, so a controller cannot read what it
   did not declare;
3. steps the controller, and when the whole step took longer than ``deadline`` seconds, applies the
   controller's fallback instead (the predictive controllers' previous plan, else a stop) with
   status ``"deadline"`` -- never silently;
4. refuses a non-finite or misshaped command: a zero control with status ``"non_finite_command"``.

The servo takes no truth from a simulator: the oracle estimators (the simulator's depths or pose)
are bound to the simulated world (:class:`mpcvs.measurement.Truth`) by whoever builds them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .controller import NEEDS, Command, Controller, Observation, ServoTask, Status, require
from .errors import ConfigurationError
from .features.ellipse import ellipse_from_pixels
from .estimation import DepthEstimator, DesiredDepth, MotionDepth, PnpPose, PoseEstimator
from .measurement import Measurement

__all__ = ["Servo", "ServoStep", "Measurement"]


@dataclass
class ServoStep:
    """What one :meth:`Servo.step` returns.

    Attributes
    ----------
    command : Command
        The command (its ``control`` in the rig's control space, always finite), status, fallback,
        solver statistics.
    observation : Observation
        What the servo estimated and gave the controller (depths, pose, points; NaN where the
        controller does not read them).
    elapsed : float
        Wall time of the whole step (s): estimators and controller.
    compute_time : float
        Wall time of the controller's step alone (s).
    """

    command: Command
    observation: Observation
    elapsed: float
    compute_time: float

    @property
    def control(self) -> np.ndarray:
        """The command's control (``command.control``), in the rig's control space."""
        return self.command.control

    @property
    def status(self) -> str:
        """The command's status (``command.status``), one of :class:`~mpcvs.controller.Status`."""
        return self.command.status


class Servo:
    """Estimators and a controller, stepped with measurements (module docstring).

    Parameters
    ----------
    task : ServoTask
        The goal, the camera model, the control space and the limits (e.g.
        :meth:`ServoTask.from_goal`).
    controller : Controller
        Any controller (``reset`` is called here, and by :meth:`reset`).
    depth : DepthEstimator, optional
        Default: the desired depths, held constant (:class:`~mpcvs.estimation.DesiredDepth`).
    pose : PoseEstimator, optional
        Default: PnP with the task's camera and target (:class:`~mpcvs.estimation.PnpPose`).
    deadline : float, optional
        Seconds a step may take (estimators and controller); None: no deadline.
    """

    def __init__(self, task: ServoTask, controller: Controller, *, depth: DepthEstimator | None = None,
                 pose: PoseEstimator | None = None, deadline: float | None = None):
        require(isinstance(task, ServoTask), "task", task, "must be a ServoTask")
        require(isinstance(controller, Controller), "controller", controller, "must be a Controller")
        require(depth is None or isinstance(depth, DepthEstimator), "depth", depth, "must be a DepthEstimator")
        require(pose is None or isinstance(pose, PoseEstimator), "pose", pose, "must be a PoseEstimator")
        require(deadline is None or (isinstance(deadline, (int, float)) and not isinstance(deadline, bool)
                                     and math.isfinite(deadline) and deadline > 0),
                "deadline", deadline, "must be None or a finite number of seconds > 0")
        self.task = task
        self.controller = controller
        self.depth = DesiredDepth(task.desired_depths) if depth is None else depth
        self.pose = PnpPose(task.camera, task.target_points) if pose is None else pose
        self.deadline = None if deadline is None else float(deadline)
        n, nu = task.n_points, task.control.dimension
        self._nan_pose, self._nan_points = np.full((4, 4), np.nan), np.full((n, 3), np.nan)
        self._nan_depths, self._nan_control = np.full(n, np.nan), np.full(nu, np.nan)
        self._nan_moments = np.full((n, 5), np.nan)
        self._twist_is_control = task.rig.twist_control
        self.reset()

    def reset(self) -> None:
        """Start again: the controller is reset on the task, the estimators forget their state."""
        self.controller.reset(self.task)
        needs = frozenset(self.controller.needs(self.task))
        unknown = needs - frozenset(NEEDS)
        require(not unknown, "needs", sorted(unknown), f"{self.controller.name} declares reading something a "
                f"servo does not give (one of {NEEDS})")
        self.needs = needs
        # what step() reads of the needs, decided once per reset
        self._wants_depth = "depth" in needs or "points" in needs
        self._flags = tuple(name in needs for name in ("depth", "pose", "points", "wMc", "previous_control",
                                                        "joints", "moments"))
        for estimator in (self.depth, self.pose):
            getattr(estimator, "reset", lambda: None)()
        self._start: float | None = None
        self._last_time: float | None = None
        self._last_control = np.zeros(self.task.control.dimension)

    def step(self, measurement: Measurement) -> ServoStep:
        """One frame: the command for the next period from this measurement (module docstring).

        Parameters
        ----------
        measurement : Measurement
            The task's points in this frame, with their time.

        Returns
        -------
        ServoStep
            The command, the observation the controller was given and the step's timings.

        Raises
        ------
        ConfigurationError
            When ``measurement`` is not a :class:`Measurement` of the task's points.
        """
        started = time.perf_counter()
        task, needs = self.task, self.needs
        if not isinstance(measurement, Measurement) or measurement.pixels.shape[0] != self._nan_depths.shape[0]:
            raise ConfigurationError(f"measurement = {measurement!r}: must be a Measurement of the task's "
                                     f"{task.n_points} points")
        stamp = measurement.time
        if self._start is None:
            self._start = stamp
        if self._last_time is not None and not stamp > self._last_time:
            raise ConfigurationError(f"measurement.time = {stamp!r}: must increase (the last one was "
                                     f"{self._last_time})")
        interval = task.dt if self._last_time is None else stamp - self._last_time
        self._last_time = stamp
        previous = self._last_control if measurement.applied_control is None else measurement.applied_control
        pixels, visible = measurement.pixels, measurement.visible

        if measurement.camera_twist is not None:
            twist = measurement.camera_twist
        elif self._twist_is_control:
            twist = previous
        elif isinstance(self.depth, MotionDepth):
            raise ConfigurationError("measurement.camera_twist = None: the depth filter needs the camera twist "
                                     "(the robot's odometry) when the control is not the camera twist")
        else:
            twist = np.zeros(6)
        self.depth.observe(pixels, visible, twist, interval)
        wants_depth, (reads_depth, reads_pose, reads_points, reads_wMc, reads_previous, reads_joints,
                      reads_moments) = self._wants_depth, self._flags
        depths = self.depth.measure(pixels, visible).copy() if wants_depth else self._nan_depths
        pose = self.pose.estimate(pixels, visible).copy() if reads_pose else self._nan_pose
        points = task.camera.back_project(pixels, depths) if reads_points else self._nan_points
        observation = Observation(
            time=stamp - self._start, stamp=stamp, pixels=pixels, visible=visible,
            depths=depths if reads_depth else self._nan_depths, cMo=pose, points=points,
            wMc=self._reading(measurement, "wMc", needs) if reads_wMc else self._nan_pose,
            previous_control=np.array(previous, dtype=float) if reads_previous else self._nan_control,
            joints=self._reading(measurement, "joints", needs) if reads_joints else None,
            moments=self._nan_moments if not reads_moments or measurement.moments is None
            else ellipse_from_pixels(measurement.moments, task.camera))
        stepped = time.perf_counter()
        command = self.controller.step(observation)
        compute_time = time.perf_counter() - stepped
        elapsed = time.perf_counter() - started
        if self.deadline is not None and elapsed > self.deadline:
            reason = f"the step took {elapsed * 1e3:.2f} ms, over the deadline of {self.deadline * 1e3:.2f} ms"
            late = self.controller.fallback(observation, reason)
            command = late if late is not None else Command(
                control=np.zeros(self._nan_control.shape[0]), status=Status.DEADLINE, fallback="zero",
                message=f"{reason}; the controller has no fallback: stop")
        control = np.asarray(command.control, dtype=float)
        if control.shape != self._nan_control.shape or not finite(control):
            command = Command(control=np.zeros(self._nan_control.shape[0]), status=Status.NON_FINITE,
                              fallback="zero", message=f"non-finite or misshaped command {control} from "
                                                       f"{self.controller.name}; zero applied")
        self._last_control = command.control
        return ServoStep(command, observation, time.perf_counter() - started, compute_time)

    def _reading(self, measurement: Measurement, name: str, needs: frozenset[str]) -> Any:
        value = getattr(measurement, name)
        if value is None:
            raise ConfigurationError(f"measurement.{name} = None: {self.controller.name} reads it "
                                     f"(needs {sorted(needs)})")
        return value.copy()


def finite(values: np.ndarray) -> bool:
    """Whether every entry of the 1-D float array ``values`` is finite.

    A sum of floats is finite only when every term is (a NaN or an infinity propagates), so a
    finite Python sum of the entries decides at once -- several times cheaper than a NumPy
    reduction on a vector of a few entries; a sum that overflowed is checked entry by entry.

    Parameters
    ----------
    values : numpy.ndarray
        A 1-D float array (a command's control).

    Returns
    -------
    bool
        True when no entry is NaN or infinite.
    """
    return math.isfinite(sum(values.tolist())) or bool(np.isfinite(values).all())
