r"""Local stability at the goal of a predictive controller: its unconstrained feedback, linearized.

Near the goal no constraint is active, and the first twist of the plan is the first block of the
unconstrained minimizer of the controller's condensed QP (:meth:`PredictiveProblem.condensed_qp
<mpcvs.mpc.ocp.PredictiveProblem.condensed_qp>`, Gauss-Newton Hessian :math:`P`, gradient
:math:`q`):

.. math:: W^\star = -P^{-1} q , \qquad u_0 = [W^\star]_{1:6} .

At the goal the residuals vanish, so the Gauss-Newton Hessian is the exact one and this is also the
linearization of the nonlinear MPC. The observation depends on the camera displacement
:math:`x \in \mathbb R^6` (twist coordinates, :math:`{}^wM_c = {}^wM_{c^*} \exp(x)`) and on the
previous twist :math:`u_{-1}` (the twist-change cost), so to first order

.. math:: u_k = K_x x_k + K_u u_{k-1}, \qquad
   \begin{bmatrix} x_{k+1} \\ u_k \end{bmatrix} =
   \begin{bmatrix} I + \Delta t K_x & \Delta t K_u \\ K_x & K_u \end{bmatrix}
   \begin{bmatrix} x_k \\ u_{k-1} \end{bmatrix} ,

a 12-state discrete-time LTI system (python-control) whose poles decide local stability. The gains
are central finite differences of :math:`u_0` through the real observation (projection, depths,
back-projected points, pose): the same path the controller sees in a run. The controller is
linearized with the scenario's nominal view (its camera model and depth estimates, the true pose).

The gains depend on the controller only through its condensed QP, so they follow whatever cost
its weights declare; a test checks that :math:`K_x x` is the command the controller itself computes
for a small displacement :math:`x`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from ..compiled import fingerprint
from ..controller import Observation
from ..errors import ConfigurationError
from ..geometry import pose_inverse, se3_exp, transform_points
from ..mpc.base import PredictiveController, problem_for, problem_function
from ..mpc.symbols import ObservationPacker, task_vector
from ..mpc.ocp import ProblemStructure
from ..sim.scenario import Scenario
from ..validation import check_number
from .stability import LocalStability

#: The QP-building Function of each problem structure and control horizon, mapped over the 24
#: perturbed observations of the central differences.
_MAPPED_QP: dict[Any, Any] = {}

__all__ = ["PredictiveGain", "predictive_gain_at_goal", "predictive_closed_loop_at_goal"]


@dataclass(frozen=True)
class PredictiveGain:
    """The unconstrained feedback at the goal: :math:`u = K_x x + K_u u_{-1}` (module docstring).

    Parameters
    ----------
    pose_gain : numpy.ndarray
        :math:`K_x`.
    previous_gain : numpy.ndarray
        :math:`K_u`.
    dt : float
        Period (s).
    """

    pose_gain: np.ndarray
    previous_gain: np.ndarray
    dt: float


def predictive_gain_at_goal(scenario: Scenario, controller: PredictiveController,
                            step: float = 1e-6) -> PredictiveGain:
    """:math:`K_x, K_u` of ``controller`` on ``scenario`` at the goal (module docstring).

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    controller : PredictiveController
        A predictive controller.
    step : float, optional
        Finite-difference step of the linearization.

    Returns
    -------
    PredictiveGain
        The feedback gains.
    """
    if not isinstance(controller, PredictiveController):
        raise ConfigurationError(f"controller = {controller!r}: must be a predictive controller (QpMpc, Nmpc)")
    check_number("step", step, positive=True)
    camera, depth_estimator, _ = scenario.controller_view()
    task = scenario.servo_task(camera, getattr(depth_estimator, "factors", None))
    structure = ProblemStructure.of(controller.model, scenario.n_points, controller.horizon, task.constraints,
                                    controller.task_features(task), task.control, controller.extensions)
    problem = problem_for(structure)
    horizon = getattr(controller, "control_horizon", None) or controller.horizon
    key = (fingerprint(structure), horizon)
    if key not in _MAPPED_QP:  # built once per problem structure
        _MAPPED_QP[key] = problem_function(structure, "condensed_qp", horizon).map(24)
    qp = _MAPPED_QP[key]
    controller.reset(task)  # its weight parameters for this task (its solver is built once and cached)
    task_params, weights = task_vector(task), controller.weight_vector
    plan = np.zeros(horizon * problem.nw)
    packer = ObservationPacker(scenario.n_points, 6)
    goal_wMc = pose_inverse(scenario.desired_pose)

    def observation_vector(state: np.ndarray) -> np.ndarray:
        wMc = goal_wMc @ se3_exp(state[:6])
        cMo = pose_inverse(wMc)
        points = transform_points(cMo, scenario.target_points)
        pixels = scenario.camera.project(points)
        depths = depth_estimator.estimate(points[:, 2]).copy()
        observation = Observation(time=0.0, pixels=pixels, depths=depths, cMo=cMo,
                                  points=camera.back_project(pixels, depths), wMc=wMc, previous_control=state[6:])
        return packer(observation).copy()

    deltas = np.vstack([step * np.eye(12), -step * np.eye(12)])
    observations = np.column_stack([observation_vector(d) for d in deltas])
    # one call of the QP-building Function for the 24 perturbed observations
    p_all, q_all = qp(observations, plan, task_params, weights)[:2]
    twists = np.zeros((len(deltas), 6))
    size = q_all.size1()
    for i in range(len(deltas)):
        p_upper = np.asarray(p_all[:, i * size:(i + 1) * size].full())
        hessian = p_upper + p_upper.T - np.diag(np.diag(p_upper))
        twists[i] = -np.linalg.solve(hessian, np.asarray(q_all[:, i].full()).ravel())[:6]
    jacobian = ((twists[:12] - twists[12:]) / (2 * step)).T
    return PredictiveGain(pose_gain=jacobian[:, :6], previous_gain=jacobian[:, 6:], dt=task.dt)


def predictive_closed_loop_at_goal(scenario: Scenario, controller: PredictiveController,
                                   step: float = 1e-6) -> LocalStability:
    """The 12-state linearized closed loop of ``controller`` at the goal, its poles and rate.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    controller : PredictiveController
        A predictive controller.
    step : float, optional
        Finite-difference step of the linearization.

    Returns
    -------
    LocalStability
        The linearized closed loop.
    """
    gain = predictive_gain_at_goal(scenario, controller, step)
    kx, ku, dt = gain.pose_gain, gain.previous_gain, gain.dt
    a = np.block([[np.eye(6) + dt * kx, dt * ku], [kx, ku]])
    system = control.ss(a, np.zeros((12, 1)), np.eye(12), np.zeros((12, 1)), dt)
    poles = np.asarray(control.poles(system))
    radius = float(np.abs(poles).max())
    rate = -np.log(radius) / dt if radius > 0 else np.inf
    return LocalStability(system=system, poles=poles, stable=bool(radius < 1.0), rate=float(rate))
