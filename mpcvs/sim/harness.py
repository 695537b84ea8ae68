"""The simulated world driving one servo: plant -> sensor -> :class:`~mpcvs.servo.Servo` -> plant.

At each control period :func:`simulate` asks the plant where the camera and the target are, lets
the sensor project the target into the true camera (pixels with the scenario's noise, visibility
flags), records the truth and the measurement, checks the stopping rules, hands the
:class:`~mpcvs.measurement.Measurement` (with the plant's joints, odometry and applied control) to
the servo -- whose estimators make depths and a pose of it, only what the controller needs, and
whose controller makes the command -- and applies its :class:`~mpcvs.controller.Command` through
the plant, which saturates it like a real drive (recorded) and moves exactly. The oracle
estimators read the truth from the sensor (:class:`~mpcvs.measurement.Truth`), never through the
servo. Every controller sees the same plant,
the same sensor, the same noise draws (one random stream per noise source) and the same stopping
rules, so comparisons are fair.

Outcomes: ``converged`` (every feature within ``tolerance_px`` of its goal), ``left_image`` (a
feature left the image, only with ``[simulation] stop_on_lost = true``), ``camera_plane``
(a point reached the camera plane), ``retreated`` (a point went farther than ``max_depth``: the
camera ran away), ``non_finite`` (the controller returned a non-finite command, or the plant's
state became non-finite), ``controller_error`` (the controller raised), ``stalled`` (the error
stopped decreasing with no constraint active), ``unreachable`` (the error stopped decreasing and
the goal is out of the arm's reach inside its joint limits; :mod:`mpcvs.sim.progress` states both
rules) and ``time_limit``.
"""

from __future__ import annotations

import datetime
import traceback
from dataclasses import replace
from typing import Any

import numpy as np

from .._version import __version__
from ..controller import Controller, Status
from ..errors import ConfigurationError
from ..measurement import Measurement, Truth
from ..servo import Servo
from .metrics import compute_metrics
from .progress import RunProgress
from .run import Run, jsonable
from .scenario import Scenario
from ..world.sensor import build_sensor

__all__ = ["simulate", "scenario_servo", "OUTCOMES"]

#: At most this many per-step messages (non-ok statuses) are kept in ``run.meta["step_messages"]``.
MAX_STEP_MESSAGES = 100
#: Rows allocated at the start of a run; the record grows with the steps actually run.
INITIAL_ROWS = 512

OUTCOMES = ("converged", "left_image", "camera_plane", "retreated", "non_finite",
            "controller_error", "stalled", "unreachable", "time_limit")


def _metadata(scenario: Scenario, controller: Controller, task_camera: Any, estimators: dict[str, Any],
              task: Any) -> dict[str, Any]:
    cam = scenario.camera
    c = scenario.constraints
    # Stored as JSON types from the start, so a run reads the same before and after save/load.
    return jsonable({
        "scenario": scenario.name,
        "controller": controller.name,
        "settings": controller.settings(),
        "dt": scenario.simulation.dt,
        "tolerance_px": scenario.simulation.tolerance_px,
        "max_depth": scenario.max_depth,
        "camera": {"fx": cam.fx, "fy": cam.fy, "u0": cam.u0, "v0": cam.v0, "skew": cam.skew,
                   "width": cam.width, "height": cam.height},
        "controller_camera": list(task_camera.intrinsics),
        "control": task.control.settings(),
        "features": controller.task_features(task).settings(),
        "estimation": estimators,
        "target_twist": scenario.target_twist,
        "target_points": scenario.target_points,
        "initial_pose": scenario.initial_pose,
        "desired_pose": scenario.desired_pose,
        "desired_pixels": scenario.desired_pixels(),
        "constraints": {"margin_px": c.margin_px, "z_min": c.z_min,
                        "max_linear": c.max_linear, "max_angular": c.max_angular,
                        "max_linear_change": c.max_linear_change, "max_angular_change": c.max_angular_change,
                        "workspace_lower": c.workspace_lower, "workspace_upper": c.workspace_upper,
                        "terminal": c.terminal, "soft": list(c.soft), "joint_margin": c.joint_margin},
        "noise": {"pixel_std": scenario.noise.pixel_std, "depth_error": scenario.noise.depth_error,
                  "focal_error": scenario.noise.focal_error,
                  "principal_point_error": scenario.noise.principal_point_error, "seed": scenario.noise.seed},
        "mpcvs_version": __version__,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    })


def scenario_servo(scenario: Scenario, controller: Controller, streams: dict[str, Any] | None = None,
                   truth: Truth | None = None, deadline: float | None = None) -> Servo:
    """The :class:`~mpcvs.servo.Servo` a run of ``scenario`` drives.

    It holds the scenario's task seen through the controller's camera, and its estimators drawn
    from the noise ``streams``, the oracle ones bound to ``truth`` (the simulated world).

    Parameters
    ----------
    scenario : Scenario
        The problem whose task and estimators the servo gets.
    controller : Controller
        The controller the servo drives.
    streams : dict, optional
        The noise generators (by default ``scenario.noise.streams()``).
    truth : Truth, optional
        The simulated world the oracle estimators read.
    deadline : float, optional
        The servo's deadline per step (s).

    Returns
    -------
    Servo
        The servo (its constructor resets the controller on the task).
    """
    streams = scenario.noise.streams() if streams is None else streams
    camera, depth_estimator, pose_estimator = scenario.controller_view(streams, truth)
    task = scenario.servo_task(camera, getattr(depth_estimator, "factors", None))
    return Servo(task, controller, depth=depth_estimator, pose=pose_estimator, deadline=deadline)


def simulate(scenario: Scenario, controller: Controller, *, duration: float | None = None,
             conditioning: bool = True, video: Any = None, stall_detection: bool = True,
             deadline: float | None = None) -> Run:
    """Run ``controller`` on ``scenario`` and return the recorded :class:`~mpcvs.sim.run.Run`.

    The simulated world -- the plant and the camera sensor -- drives one
    :class:`~mpcvs.servo.Servo` (the scenario's estimators and ``controller``) with
    :class:`~mpcvs.measurement.Measurement` s, as a real camera loop would; the run records every
    measurement, so :func:`mpcvs.sim.replay.replay` can feed them to a fresh servo.

    Parameters
    ----------
    scenario : Scenario
        The problem (camera, target, poses, noise, estimators, limits, stopping rules).
    controller : Controller
        Any controller; ``reset`` is called here with the scenario's :class:`ServoTask`.
    duration : float, optional
        Overrides the scenario's time limit (s).
    conditioning : bool
        Record ``run.cond``, the condition number of the interaction matrix of every step (one
        SVD per step, about a sixth of a classical run's time); sweeps, whose tables do not use
        it, turn it off and ``run.cond`` stays NaN.
    video : optional
        A video writer (``write(frame)``) that gets every new rendered frame (image sensors).
    stall_detection : bool
        End a run whose error stopped decreasing as ``stalled`` / ``unreachable``
        (:mod:`mpcvs.sim.progress`).
    deadline : float, optional
        The servo's deadline per step (s): a step over it applies the controller's fallback,
        recorded with status ``"deadline"``.

    Returns
    -------
    Run
        The time series, with ``run.meta["outcome"]`` one of :data:`OUTCOMES` and
        ``run.meta["metrics"]`` the :class:`~mpcvs.sim.metrics.Metrics` as a dict.
    """
    sim = scenario.simulation
    if duration is not None:
        sim = replace(sim, duration=duration)
    dt, steps = sim.dt, sim.steps
    streams = scenario.noise.streams()
    plant = scenario.plant()
    sensor = build_sensor(scenario.sensor, scenario.camera, scenario.target_points, scenario.desired_pixels(),
                          scenario.noise.pixel_std, sim.camera_plane, dt, streams, plant, scenario.physics)
    timestamps = [] if hasattr(sensor, "timestamp") else None  # the capture time of each step's measurement
    detected: list[np.ndarray] = []
    if video is not None and getattr(sensor, "source", None) is None:
        raise ConfigurationError(f"video = {video!r}: needs rendered frames (sensor.kind = 'image')")
    last_frame = None
    # the oracles read the truth of the delivered measurement's capture (delayed sensors)
    servo = scenario_servo(scenario, controller, streams, truth=getattr(sensor, "captured", sensor),
                           deadline=deadline)
    task, needs = servo.task, servo.needs
    estimators = {**servo.depth.settings(), **servo.pose.settings(), "pose_estimated": "pose" in needs}

    n, nu = scenario.n_points, task.control.dimension
    meta = _metadata(scenario, controller, task.camera, estimators, task)
    meta["needs"] = sorted(needs)
    if deadline is not None:
        meta["deadline"] = deadline
    if plant.n_joints:
        meta["robot"] = jsonable({**task.rig.limits_metadata(task.control, dt), **task.rig.settings(),
                                  "initial_joints": plant.joints()})
    if plant.settings():
        meta["plant"] = jsonable(plant.settings())
    run = Run.allocate(min(steps + 1, INITIAL_ROWS), n, meta, n_controls=nu, n_joints=plant.n_joints,
                       extra=plant.recorded_fields())
    max_depth, tolerance, camera_plane, stop_on_lost = scenario.max_depth, sim.tolerance_px, sim.camera_plane, \
        sim.stop_on_lost
    previous, last_twist = np.zeros(nu), np.zeros(6)
    last_saturated, last_status = False, Status.OK  # the step before's clip and status, for the progress monitor
    interactions: list[np.ndarray | None] | None = [] if conditioning else None
    outcome, message = "time_limit", ""
    progress = RunProgress(scenario, task, plant, enabled=stall_detection and controller.task_features(task).is_points)

    messages: dict[str, str] = {}
    run.meta["step_messages"] = messages
    rec, capacity = run.arrays, len(run)
    k = 0
    for k in range(steps + 1):
        t = k * dt
        if k >= capacity:
            run.ensure(min(2 * capacity, steps + 1))
            rec, capacity = run.arrays, len(run)
        wMc = plant.camera_pose()
        sensor.observe(wMc, plant.target_pose())
        rec["time"][k] = t
        if not sensor.finite:  # the row is not recorded: the run ends with the last finite state
            outcome, message = "non_finite", f"the plant's pose is not finite at t = {t:.3g} s"
            k -= 1
            break
        rec["wMc"][k] = wMc
        rec["cMo"][k] = sensor.cMo
        rec["pixels"][k] = sensor.pixels
        rec["depths"][k] = sensor.depths
        rec["error"][k] = sensor.error
        rec["pixel_error"][k] = sensor.pixel_error
        rec["measured"][k] = sensor.measured
        rec["visible"][k] = sensor.visible
        joints = plant.joints()
        if joints is not None:
            rec["joints"][k] = joints
        if sensor.min_depth <= camera_plane:
            outcome, message = "camera_plane", f"a point reached the camera plane at t = {t:.2f} s"
            break
        if stop_on_lost and sensor.min_border < 0:
            outcome, message = "left_image", f"a feature left the image at t = {t:.2f} s"
            break
        if sensor.max_depth > max_depth:
            outcome, message = "retreated", f"a point is farther than {max_depth:.3g} m at t = {t:.2f} s"
            break
        if sensor.pixel_error <= tolerance:
            outcome, message = "converged", f"every feature within {tolerance} px at t = {t:.2f} s"
            break
        verdict = progress.update(t, k, sensor.pixel_error, sensor.min_border, rec, last_saturated, last_status)
        if verdict is not None:
            outcome, message = verdict.outcome, verdict.message
            progress.mark(rec, verdict, k)
            break
        if k == steps:
            message = f"time limit ({t:.2f} s){progress.monitor.time_limit_message()}"
            break
        if timestamps is not None:
            timestamps.append(sensor.timestamp)
            detected.append(sensor.measured.copy())
            if video is not None and sensor.frame is not last_frame:
                video.write(sensor.frame)
                last_frame = sensor.frame
        measurement = Measurement.unchecked(t, sensor.measured, sensor.visible, joints=joints, wMc=wMc,
                                            applied_control=previous, camera_twist=last_twist,
                                            moments=getattr(sensor, "moments", None))
        try:
            out = servo.step(measurement)
        except Exception as exc:  # a controller bug must not take the whole sweep down
            outcome = "controller_error"
            message = f"{type(exc).__name__}: {exc}"
            run.meta["traceback"] = traceback.format_exc()
            break
        command = out.command
        rec["compute_time"][k] = out.compute_time
        control = command.control
        rec["status"][k] = command.status
        if command.message and len(messages) < MAX_STEP_MESSAGES:
            messages[str(k)] = command.message[:500]
        rec["fallback"][k] = command.fallback
        rec["solve_time"][k] = command.solve_time
        rec["iterations"][k] = command.iterations
        if interactions is not None:
            interactions.append(command.interaction)
        if command.status == Status.NON_FINITE:
            outcome, message = "non_finite", f"{command.message} at t = {t:.2f} s"
            break
        rec["control"][k] = control
        applied, twist, saturated = plant.apply(control, previous, dt)
        rec["applied"][k] = applied
        rec["twist"][k] = twist
        rec["saturated"][k] = saturated
        if joints is not None:
            rec["stability"][k] = command.stability
            plant.record(rec, k)
        previous, last_twist, last_saturated = applied, twist, saturated
        # the status as row k holds it (another controller's own status string is stored cut to its width)
        last_status = command.status if command.status in Status.ALL else str(rec["status"][k])

    run.truncate(k + 1)
    if interactions is not None:
        _record_conditioning(run, interactions)
    if timestamps is not None:
        run.meta["sensor"] = jsonable({**scenario.sensor.settings(), "measurement_time": timestamps,
                                       "measured": detected, "frames": sensor.clock.frames,
                                       "dropped": sensor.clock.dropped})
    run.meta["outcome"] = outcome
    run.meta["message"] = message
    run.meta["stalled_since"] = progress.monitor.stalled_since
    run.meta["metrics"] = compute_metrics(run).as_dict()
    return run


def _record_conditioning(run: Run, interactions: list[np.ndarray | None]) -> None:
    """``run.cond[k]``: the condition number (SVD) of the interaction matrix used at step k."""
    shapes = {m.shape for m in interactions if m is not None}
    for shape in shapes:
        steps = [k for k, m in enumerate(interactions) if m is not None and m.shape == shape]
        stacked = np.stack([interactions[k] for k in steps])
        finite = np.isfinite(stacked).all(axis=(1, 2))  # one check for all the steps
        if finite.any():
            rows = np.asarray(steps)[finite]
            singular = np.linalg.svd(stacked[finite], compute_uv=False)
            with np.errstate(divide="ignore"):
                run.cond[rows] = singular[:, 0] / singular[:, -1]
