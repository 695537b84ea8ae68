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

and hands the controller the observation of :math:`x_k` -- pixels, depths, points, pose, camera
pose, joints -- as if it had been measured now: the delayed controls are states of the prediction
(the Smith-predictor idea, O. J. M. Smith, "Closer control of loops with dead time", Chem. Eng.
Prog. 53, 1957; for visual servoing with a delay, e.g. Gangloff and de Mathelin, "Visual servoing
of a 6-DOF manipulator for unknown 3-D profile following", IEEE T-RA 18(4), 2002). The rollout
is one CasADi Function per structure, built at reset (:func:`latency_function`).

The delay is the latency the task declares, a whole number of control periods; a frame rate below
the control rate adds a sample-and-hold age of up to one frame period minus one control period,
which is not compensated. With the global model, exact depths and no noise, the propagated
features equal the ones the plant reaches (the rig's step is the plant's exact SE(3) motion).

:class:`LatencyCompensated` gives any controller (the classical laws) the same forward prediction,
with the global model over the task's rig.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from ..camera import normalized_to_pixel
from ..compiled import Backend, compiled
from ..controller import Command, Controller, Observation, ServoTask, require
from ..features.points import stack_points
from ..geometry import pose_inverse
from .models import OBSERVATION_FIELDS, GlobalModel, ModelSymbols, ObservationPacker, PredictionModel, task_vector

__all__ = ["LatencyCompensator", "LatencyCompensated", "latency_function", "delay_steps", "with_latency_option"]

#: The fields the rollout rewrites (the others pass through).
ADVANCED_FIELDS = ("pixels", "depths", "points", "cMo", "wMc", "previous_control", "joints")


def delay_steps(task: ServoTask) -> int:
    """The task's latency in whole control periods, :math:`\\mathrm{round}(\\text{latency}/\\Delta t)`."""
    return int(round(getattr(task, "latency", 0.0) / task.dt))


def _camera_pose(model: PredictionModel, x: ca.SX, theta: ca.SX, sym: ModelSymbols) -> ca.SX:
    """The world pose of the camera in the predicted state ``x``."""
    rig = getattr(model, "rig", None)
    if rig is None:  # the local model: its position propagated, the orientation held (its assumption)
        return ca.vertcat(ca.horzcat(sym.wMc[:3, :3], model.position(x, theta, sym)), sym.wMc[3, :])
    if rig.n_joints == 0:  # the free camera predicts in the current camera frame: wMc c0Mck
        return sym.wMc @ pose_inverse(rig.model_motion(x, theta[: rig.state_dimension]))
    return rig.camera_pose(x)


def latency_function(model: PredictionModel, n_points: int, n_controls: int, n_joints: int,
                     delay: int) -> ca.Function:
    """``(observation, task, pending (n_controls x delay)) -> advanced``: the observation vector
    (:attr:`ModelSymbols.observation`) of the state the model reaches from the observed one under
    the pending controls, oldest first (module docstring)."""
    sym = ModelSymbols.create(n_points, n_controls, n_joints)
    pending = ca.SX.sym("pending", n_controls, delay)
    x, theta = model.initial(sym)
    x = ca.SX(x)
    for j in range(delay):
        x = model.step(x, pending[:, j], theta, sym)
    view = model.view(x, theta, sym)
    pu, pv = normalized_to_pixel(view.x, view.y, sym.intrinsics_tuple)
    z = view.z
    values = {
        "pixels": stack_points(pu, pv),
        "depths": z,
        "points": ca.vec(ca.vertcat((view.x * z).T, (view.y * z).T, z.T)),
        "cMo": ca.vec(view.cMo) if getattr(model, "predicts_pose", False) else ca.vec(sym.cMo),
        "wMc": ca.vec(_camera_pose(model, x, theta, sym)),
        "previous_control": pending[:, delay - 1] if delay else sym.previous_control,
        "joints": x[:n_joints] if n_joints else sym.joints,
    }
    out = ca.vertcat(*[values[f] for f in OBSERVATION_FIELDS])
    return ca.Function("latency_rollout", [sym.observation, sym.task, pending], [out],
                       ["observation", "task", "pending"], ["advanced"])


class LatencyCompensator:
    """The observation where the camera will be when the command acts (module docstring).

    Parameters
    ----------
    model : PredictionModel
        The prediction model, bound to the task's rig.
    task : ServoTask
    delay : int
        Control periods between the capture and the command (>= 1).
    backend : Backend
        How the rollout Function is evaluated (:func:`~mpcvs.compiled.compiled`).

    :meth:`advance` must be called once per control period (it records the control applied over
    the last one); ``predicted`` is the last observation it made.
    """

    def __init__(self, model: PredictionModel, task: ServoTask, delay: int, backend: Backend = "auto"):
        require(isinstance(delay, int) and delay >= 1, "delay", delay, "must be an integer >= 1 (control periods)")
        n, nu = task.n_points, task.control.dimension
        n_joints = getattr(model, "n_joints", 0)
        self.delay = delay
        self._f = compiled(latency_function, model, n, nu, n_joints, delay, backend=backend)
        self._f.set("task", task_vector(task))
        self._pack = ObservationPacker(n, nu, n_joints)
        self._layout = ModelSymbols.create(n, nu, n_joints).layout(OBSERVATION_FIELDS)
        self._n, self._nu = n, nu
        self.pending = np.zeros((nu, delay))  # u_{k-d} ... u_{k-1}, columns oldest first
        self.predicted: Observation | None = None

    def reset(self) -> None:
        """Forget the pending controls (the plant starts at rest)."""
        self.pending[:] = 0.0
        self.predicted = None

    def advance(self, observation: Observation) -> Observation:
        """Record ``observation.previous_control`` as the newest pending control and return the
        observation propagated over the pending controls (a new object; ``visible`` unchanged)."""
        applied = np.asarray(observation.previous_control, dtype=float)
        self.pending[:, :-1] = self.pending[:, 1:]
        self.pending[:, -1] = applied if np.isfinite(applied).all() else 0.0
        f = self._f
        f.input("observation")[:] = self._pack(observation)
        f.input("pending")[:] = self.pending.ravel(order="F")
        f.evaluate()
        out, where = f.output("advanced"), self._layout
        n = self._n
        fields: dict[str, Any] = {
            "pixels": out[where["pixels"]].reshape(n, 2).copy(),
            "depths": out[where["depths"]].copy(),
            "points": out[where["points"]].reshape(n, 3).copy(),
            "cMo": out[where["cMo"]].reshape(4, 4, order="F").copy(),
            "wMc": out[where["wMc"]].reshape(4, 4, order="F").copy(),
            "previous_control": out[where["previous_control"]].copy(),
        }
        if observation.joints is not None:
            fields["joints"] = out[where["joints"]].copy()
        self.predicted = replace(observation, **fields)
        return self.predicted

    def settings(self) -> dict[str, Any]:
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
        self.name = name or f"{controller.name}+latency"
        self.compensator: LatencyCompensator | None = None

    def serves(self, rig: Any) -> str:
        return self.inner.serves(rig)

    def reset(self, task: ServoTask) -> None:
        self.inner.reset(task)
        self.task = task
        self.compensator = compensator_for(GlobalModel(rig=task.rig), task, True)

    def needs(self, task: ServoTask) -> frozenset[str]:
        """The wrapped controller's, and what the rollout reads (depths, points, the applied
        control, the joints of a rig with joints)."""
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
    """The controller with the spec keyword ``latency_compensation = option``: set on a predictive
    controller (:class:`~mpcvs.mpc.base.PredictiveController`), a :class:`LatencyCompensated`
    wrapper around any other one when true."""
    require(isinstance(option, bool), "latency_compensation", option, "must be true or false")
    if hasattr(controller, "latency_compensation"):
        controller.latency_compensation = option
        return controller
    return LatencyCompensated(controller, name=controller.name) if option else controller
