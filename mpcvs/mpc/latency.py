r"""Compensation of a known image-to-command latency: the plan starts where the camera will be.

A measurement that reaches the controller at tick :math:`k` was captured :math:`d` control periods
earlier (``task.latency`` seconds, :math:`d = \mathrm{round}(\text{latency}/\Delta t)`: the
camera's exposure, transfer and detection time, :mod:`mpcvs.world.timing`). The command computed
now acts from tick :math:`k` on, when the camera has already moved under the :math:`d` controls
applied since the capture, :math:`u_{k-d}, \dots, u_{k-1}` (known: the controller sent them; the
observation's ``previous_control`` reports each one as the drive applied it). The compensator
propagates the measured state through the controller's own prediction model
(:mod:`mpcvs.mpc.models`) with those pending controls,

.. math::
    x_{k} = f(\dots f(f(x_{k-d}, u_{k-d}), u_{k-d+1}) \dots, u_{k-1}),

and hands the controller the image part of the observation of :math:`x_k` -- pixels, depths, points,
pose -- as if it had been measured now; the robot's readings (odometry, joint encoders) are not
delayed: the rollout starts from those of the capture time (kept for :math:`d` periods) and the
controller gets the current ones. The delayed controls are states of the prediction
(the Smith-predictor idea: O. J. M. Smith, "Closer control of loops with dead time", Chem. Eng.
Prog. 53, 1957). The rollout
is one CasADi Function per structure, built at reset (:func:`latency_function`).

The delay is the latency the task declares, a whole number of control periods; a frame rate below
the control rate adds a sample-and-hold age of up to one frame period minus one control period,
which is not compensated. With the global model, exact depths and no noise, the propagated
features equal the ones the plant reaches (the rig's step is the plant's exact SE(3) motion).

:class:`LatencyCompensated` gives any controller (the classical laws) the same forward prediction,
with the global model over the task's rig.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from ..camera import normalized_to_pixel
from ..compiled import Backend, compiled
from ..controller import Command, Controller, Observation, ServoTask, require
from ..features.points import stack_points
from .models import GlobalModel, PredictionModel
from .symbols import ModelSymbols, ObservationPacker, task_vector

__all__ = ["LatencyCompensator", "LatencyCompensated", "latency_function", "delay_steps", "with_latency_option"]


def delay_steps(task: ServoTask) -> int:
    """The task's latency in whole control periods, :math:`d = \\mathrm{round}(\\text{latency}/\\Delta t)`.

    Parameters
    ----------
    task : ServoTask
        The task (its ``latency``, s, 0 when it has none, and its period ``dt``).

    Returns
    -------
    int
        :math:`d`.
    """
    return int(round(getattr(task, "latency", 0.0) / task.dt))


def latency_function(model: PredictionModel, n_points: int, n_controls: int, n_joints: int,
                     delay: int) -> ca.Function:
    r"""The rollout of the module docstring as a CasADi Function.

    .. math:: x_{k} = f(\dots f(f(x_{k-d}, u_{k-d}), u_{k-d+1}) \dots, u_{k-1})

    (the Smith predictor's idea: O. J. M. Smith, Chem. Eng. Prog. 53, 1957).

    Parameters
    ----------
    model : PredictionModel
        The prediction model :math:`f` (:mod:`mpcvs.mpc.models`).
    n_points : int
        The number of image points N.
    n_controls : int
        The size of the control.
    n_joints : int
        The number of joints of the rig (0 without).
    delay : int
        :math:`d`, the number of pending controls.

    Returns
    -------
    casadi.Function
        ``(observation, task, pending (n_controls x delay)) -> advanced``: the image part of the
        observation -- pixels (2N), depths (N), points (3N, point by point) and pose (16, column by
        column) -- in the state the model reaches from the observed one (its robot readings those
        of the capture time) under the pending controls, oldest first.
    """
    sym = ModelSymbols.create(n_points, n_controls, n_joints)
    pending = ca.SX.sym("pending", n_controls, delay)
    x, theta = model.initial(sym)
    x = ca.SX(x)
    for j in range(delay):
        x = model.step(x, pending[:, j], theta, sym)
    view = model.view(x, theta, sym)
    pu, pv = normalized_to_pixel(view.x, view.y, sym.intrinsics_tuple)
    z = view.z
    points = ca.vec(ca.vertcat((view.x * z).T, (view.y * z).T, z.T))
    pose = ca.vec(view.cMo) if getattr(model, "predicts_pose", False) else ca.vec(sym.cMo)
    out = ca.vertcat(stack_points(pu, pv), z, points, pose)
    return ca.Function("latency_rollout", [sym.observation, sym.task, pending], [out],
                       ["observation", "task", "pending"], ["advanced"])


class LatencyCompensator:
    """The observation where the camera will be when the command acts (module docstring).

    Parameters
    ----------
    model : PredictionModel
        The prediction model, bound to the task's rig.
    task : ServoTask
        The task (its points, control space and camera).
    delay : int
        Control periods between the capture and the command (>= 1).
    backend : Backend
        How the rollout Function is evaluated (:func:`~mpcvs.compiled.compiled`).

    Notes
    -----
    :meth:`advance` must be called once per control period (it records the control applied over
    the last one); ``predicted`` is the last observation it made. A controller builds a fresh one
    at each reset (the plant starts at rest: no pending control).
    """

    def __init__(self, model: PredictionModel, task: ServoTask, delay: int, backend: Backend = "auto"):
        require(isinstance(delay, int) and delay >= 1, "delay", delay, "must be an integer >= 1 (control periods)")
        n, nu = task.n_points, task.control.dimension
        n_joints = getattr(model, "n_joints", 0)
        self.delay = delay
        self._f = compiled(latency_function, model, n, nu, n_joints, delay, backend=backend)
        self._f.set("task", task_vector(task))
        self._pack = ObservationPacker(n, nu, n_joints)
        self._n = n
        self.pending = np.zeros((nu, delay))  # u_{k-d} ... u_{k-1}, columns oldest first
        self._readings: deque[tuple[np.ndarray, np.ndarray | None]] = deque(maxlen=delay + 1)
        self.predicted: Observation | None = None

    def advance(self, observation: Observation) -> Observation:
        """Record the control applied over the last period and predict the observation of now.

        ``observation.previous_control`` becomes the newest pending control (zero when not
        finite), and the robot's readings (``wMc``, ``joints``: current, not delayed) are kept.

        Parameters
        ----------
        observation : Observation
            The observation that arrives now (its image part captured ``delay`` periods ago).

        Returns
        -------
        Observation
            A new observation whose image part (pixels, depths, points, pose) is propagated from
            the capture time -- the model started at the readings of ``delay`` periods ago -- over
            the pending controls; ``visible`` and the readings unchanged.
        """
        applied = np.asarray(observation.previous_control, dtype=float)
        self.pending[:, :-1] = self.pending[:, 1:]
        self.pending[:, -1] = applied if np.isfinite(applied).all() else 0.0
        joints = None if observation.joints is None else np.array(observation.joints, dtype=float)
        self._readings.append((np.array(observation.wMc, dtype=float), joints))
        wMc, joints = self._readings[0]  # at the capture (the oldest kept, until d periods have passed)
        f = self._f
        f.input("observation")[:] = self._pack(replace(observation, wMc=wMc, joints=joints))
        f.input("pending")[:] = self.pending.ravel(order="F")
        f.evaluate()
        out, n = f.output("advanced"), self._n
        self.predicted = replace(observation, pixels=out[: 2 * n].reshape(n, 2).copy(), depths=out[2 * n: 3 * n].copy(),
                                 points=out[3 * n: 6 * n].reshape(n, 3).copy(),
                                 cMo=out[6 * n: 6 * n + 16].reshape(4, 4, order="F").copy())
        return self.predicted

    def settings(self) -> dict[str, Any]:
        """The compensator's settings, as recorded in a run.

        Returns
        -------
        dict
            ``{"delay_steps": d}``.
        """
        return {"delay_steps": self.delay}


def compensator_for(model: PredictionModel, task: ServoTask, option: bool | None,
                    backend: Backend = "auto") -> LatencyCompensator | None:
    """The compensator a controller with ``latency_compensation = option`` uses on ``task``: None
    when off (``False``, or ``None`` and the task declares no latency) or the latency is shorter
    than half a control period."""
    require(option is None or isinstance(option, bool), "latency_compensation", option, "must be true, false or None")
    delay = delay_steps(task)
    if option is False or delay == 0:
        return None
    return LatencyCompensator(model, task, delay, backend)


class LatencyCompensated(Controller):
    """Any controller fed the observation propagated over the task's latency (module docstring),
    with the global model over the task's rig (the measured points back-projected at the
    estimated depths, moved by the pending controls).

    Parameters
    ----------
    controller : Controller
        The wrapped controller (a classical law).
    name : str, optional
        Default: the wrapped controller's name with ``"+latency"``.
    """

    def __init__(self, controller: Controller, name: str | None = None):
        require(isinstance(controller, Controller), "controller", controller, "must be a mpcvs Controller")
        self.inner = controller
        self.features = controller.features
        self.commands_twist = controller.commands_twist
        self.name = name or f"{controller.name}+latency"
        self.compensator: LatencyCompensator | None = None

    def serves_rig(self, rig: Any) -> str:
        return self.inner.serves(rig)

    def reset(self, task: ServoTask) -> None:
        self.inner.reset(task)
        self.task = task
        self.compensator = compensator_for(GlobalModel(rig=task.rig), task, True)

    def needs(self, task: ServoTask) -> frozenset[str]:
        """The wrapped controller's, and what the rollout reads.

        Parameters
        ----------
        task : ServoTask
            The task.

        Returns
        -------
        frozenset of str
            The wrapped controller's needs with ``depth``, ``points``, ``previous_control`` and,
            on a rig with joints, ``joints``.
        """
        extra = {"depth", "points", "previous_control"} | ({"joints"} if task.rig.n_joints else set())
        return frozenset(self.inner.needs(task)) | extra

    def step(self, observation: Observation) -> Command:
        if self.compensator is not None:
            observation = self.compensator.advance(observation)
        return self.inner.step(observation)

    def fallback(self, observation: Observation, reason: str) -> Command | None:
        return self.inner.fallback(observation, reason)

    def settings(self) -> dict[str, Any]:
        delay = 0 if self.compensator is None else self.compensator.delay
        return {**self.inner.settings(), "latency_compensation": {"on": True, "delay_steps": delay}}


def with_latency_option(controller: Controller, option: Any) -> Controller:
    """The controller with the spec keyword ``latency_compensation = option``.

    Parameters
    ----------
    controller : Controller
        Any controller.
    option : bool
        Whether to compensate the task's latency.

    Returns
    -------
    Controller
        A predictive controller (:class:`~mpcvs.mpc.base.PredictiveController`) itself, its
        option set; any other one wrapped in a :class:`LatencyCompensated` when ``option`` is
        true, else itself.

    Raises
    ------
    ConfigurationError
        Naming ``latency_compensation`` when ``option`` is not a bool.
    """
    require(isinstance(option, bool), "latency_compensation", option, "must be true or false")
    if hasattr(controller, "latency_compensation"):
        controller.latency_compensation = option
        return controller
    return LatencyCompensated(controller, name=controller.name) if option else controller
