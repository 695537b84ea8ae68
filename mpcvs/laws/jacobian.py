r"""Servoing on an estimated interaction matrix: no depth, no calibration in the loop (seed 001, seed 003 VI-A).

The features are the measured pixels, :math:`s = (u_1, v_1, \dots)`, :math:`e = s - s^*`. The
interaction matrix :math:`\widehat J` of the pixels starts from the analytic one at the goal,
computed with the controller's (possibly wrong) camera and a depth guess
(:func:`mpcvs.features.points.pixel_interaction_matrix`), and is then updated at every period from
the measured change :math:`\Delta s = s_k - s_{k-1}` and the applied motion
:math:`\Delta\xi = \xi_{k-1}\Delta t` by Broyden's rank-one update or exponentially weighted
recursive least squares (:mod:`mpcvs.estimation.interaction`).

* ``method="proportional"``: :math:`\xi = -\lambda\,\widehat J^+ e` (seed 001);
* ``method="gauss-newton"``: the dynamic Gauss-Newton step of seed 003, eq. 48, with the camera
  pose as :math:`\theta` (:math:`\theta_{k+1} - \theta_k = \xi\,h_t`):
  :math:`\xi = -\frac{\gamma}{h_t} (\widehat J^T\widehat J)^{-1}\widehat J^T
  \big(e_k + \widehat{\partial e/\partial t}\, h_t\big)`, :math:`\gamma \in (0, 1]` the fraction of
  the full Newton step, :math:`\widehat{\partial e/\partial t}` the features' own motion estimated
  by the time-varying RLS (zero for Broyden): a moving target is tracked without lag.

:class:`JointGaussNewton` is eq. 48 as the text writes it, in joint space: the features
:math:`y(\theta)` of an arm's end effector seen by a fixed camera, a moving target image
:math:`y^*(t)`, :math:`f = y - y^*`, :math:`\partial f/\partial t = -\dot y^*` (measured by the
backward difference of the target's image), :math:`\widehat J = \partial y/\partial\theta` estimated
by Broyden from :math:`(\Delta\theta, \Delta y)` (Piepmeier's dynamic Broyden: the target's own
motion is removed from the secant) and :math:`\theta_{k+1} = \theta_k - \gamma\widehat J^+
(f_k + \widehat{\partial f/\partial t}\,h_t)`.

A rank-deficient :math:`\widehat J` (smallest singular value below ``rcond`` times the largest)
is reported as ``singular_interaction`` with the truncated-SVD twist. With points not visible the law
servoes on the rows of the visible ones while they have rank 6 (:mod:`mpcvs.laws.visible`), else
reports ``insufficient_features`` with a zero twist; the estimate is held (updated only from two
consecutive images with every point visible).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from ..controller import Command, Controller, Observation, ServoTask, Status, require
from ..estimation.interaction import BroydenEstimator, RlsEstimator
from ..features.points import pixel_interaction_matrix
from ..rigs.arm import ArmRig
from ..validation import check_number
from .common import DEFAULT_LAW_GAIN, LawOptions, proportional_twist
from .through_rig import TwistLaw
from .visible import insufficient, loss_message, lost_points, point_rows, rows_solve

__all__ = ["JacobianLaw", "JointGaussNewton", "ESTIMATORS", "METHODS"]

ESTIMATORS = ("broyden", "rls")
METHODS = ("proportional", "gauss-newton")


class JacobianLaw(TwistLaw):
    """The law on an estimated pixel interaction matrix (module docstring).

    Parameters
    ----------
    estimator : {"broyden", "rls"}
        How :math:`\\widehat J` is updated.
    method : {"proportional", "gauss-newton"}
        The control step.
    gain : float
        :math:`\\lambda` (1/s) for ``proportional``; :math:`\\gamma \\in (0, 1]` for ``gauss-newton``.
    depth : "desired" or float
        Depths of the initial :math:`\\widehat J`: the desired ones, or one constant (m).
    alpha : float
        Broyden's update speed.
    forgetting, covariance : float
        RLS forgetting factor and initial covariance.
    max_linear, max_angular : float
        Saturation of the twist (m/s, rad/s), direction kept.
    rcond : float
        Rank threshold of :math:`\\widehat J`.
    """

    def __init__(self, *, estimator: str = "broyden", method: str = "proportional", gain: float = DEFAULT_LAW_GAIN,
                 depth: str | float = "desired", alpha: float = 1.0, forgetting: float = 0.95,
                 covariance: float = 1.0, max_linear: float = math.inf, max_angular: float = math.inf,
                 rcond: float = 1e-6, name: str | None = None):
        require(estimator in ESTIMATORS, "estimator", estimator, f"must be one of {ESTIMATORS}")
        require(method in METHODS, "method", method, f"must be one of {METHODS}")
        require(depth == "desired" or (isinstance(depth, (int, float)) and not isinstance(depth, bool)
                                       and math.isfinite(depth) and depth > 0),
                "depth", depth, "must be 'desired' or a constant depth > 0 (m)")
        if method == "gauss-newton":
            check_number("gain", gain, positive=True, maximum=1.0)
        self.options = LawOptions(gain=gain, max_linear=max_linear, max_angular=max_angular)
        self.estimator_kind, self.method, self.depth = estimator, method, depth
        self.alpha = check_number("alpha", alpha, positive=True, maximum=1.0)
        self.forgetting = check_number("forgetting", forgetting, positive=True, maximum=1.0)
        self.covariance = check_number("covariance", covariance, positive=True)
        self.rcond = check_number("rcond", rcond, positive=True, maximum=1.0)
        self.name = name or f"jacobian-{estimator}"
        self.estimator: BroydenEstimator | RlsEstimator | None = None

    def twist_needs(self, task: ServoTask) -> frozenset[str]:
        return frozenset({"previous_control"})  # the camera motion of the secant update

    def reset_twist(self, task: ServoTask) -> None:
        desired = np.asarray(task.desired_pixels, float)
        depths = task.desired_depths if self.depth == "desired" else np.full(task.n_points, float(self.depth))
        m = task.camera.to_normalized(desired)
        initial = pixel_interaction_matrix(m[:, 0], m[:, 1], depths, task.camera.intrinsics)
        if self.estimator_kind == "broyden":
            self.estimator = BroydenEstimator(initial, alpha=self.alpha)
        else:
            self.estimator = RlsEstimator(initial, forgetting=self.forgetting, covariance=self.covariance,
                                          time_varying=self.method == "gauss-newton")
        self._desired = desired.reshape(-1)
        self._previous: np.ndarray | None = None
        self._dt = task.dt
        gain = self.options.gain_vector
        self._gain = gain / task.dt if self.method == "gauss-newton" else gain

    @property
    def interaction(self) -> np.ndarray:
        """The current :math:`\\widehat J` (2N x 6)."""
        if self.estimator is None:
            raise RuntimeError(f"{self.name}: call reset(task) before step()")
        est = self.estimator
        return est.interaction if isinstance(est, RlsEstimator) else est.estimate

    def twist_step(self, observation: Observation) -> Command:
        jac = self.interaction  # raises before reset
        s = np.asarray(observation.pixels, float).reshape(-1)
        lost = lost_points(observation)
        est = self.estimator
        if self._previous is not None and not lost.any():  # a secant of two full images
            motion = np.asarray(observation.previous_control, float) * self._dt
            if isinstance(est, RlsEstimator):
                est.update(motion, s - self._previous, self._dt)
            else:
                est.update(motion, s - self._previous)
            jac = self.interaction
        self._previous = None if lost.any() else s.copy()
        rows = point_rows(~lost)
        error = (s - self._desired)[rows]
        target = error
        if isinstance(est, RlsEstimator) and est.time_varying:
            target = error + (est.feature_rate * self._dt)[rows]
        direction, rank = rows_solve(jac[rows], target, self.rcond)
        seen = loss_message(lost, int(rows.sum()), rows.size) if lost.any() else ""
        if lost.any() and rank < 6:
            return insufficient(6, f"{seen}: rank {rank} < 6, the estimate is held")
        twist = proportional_twist(direction, float(np.linalg.norm(error)), self._gain, self.options.bound)
        full = rank == min(6, int(rows.sum()))
        message = "; ".join(m for m in (seen, "" if full else "rank-deficient estimated interaction matrix") if m)
        return Command(control=np.asarray(twist, float), status=Status.OK if full else Status.SINGULAR,
                       interaction=jac[rows].copy(), message=message)

    def settings(self) -> dict[str, Any]:
        return {"law": type(self).__name__, **self.options.as_dict(), "estimator": self.estimator_kind,
                "method": self.method, "depth": self.depth, "alpha": self.alpha, "forgetting": self.forgetting,
                "covariance": self.covariance, "rcond": self.rcond}


class JointGaussNewton(Controller):
    r"""The dynamic Gauss-Newton law of seed 003 eq. 48 in joint space (module docstring), on an arm
    rig commanded by its joint velocities (:class:`~mpcvs.rigs.arm.ArmRig`): the features are the
    pixel of the target's first point, :math:`\theta = q` (``observation.joints``), and the next
    joint position :math:`\theta_{k+1}` is commanded as the joint velocity
    :math:`(\theta_{k+1} - \theta_k)/h_t` held over the period, which the plant integrates exactly.

    Parameters
    ----------
    initial : (2, n) array
        :math:`\widehat J(0)` (pixel x joints), e.g. from small probing motions.
    gain : float
        :math:`\gamma \in (0, 1]`, the fraction of the Newton step.
    dynamic : bool
        Include :math:`\partial f/\partial t\,h_t` (eq. 48); False is the static Gauss-Newton step.
    alpha : float
        Broyden's update speed.
    rcond : float
        Rank threshold of :math:`\widehat J`.
    goal : callable, optional
        :math:`y^*(t)`: the moving target image (pixels, (2,)) at the time since the servo's first
        measurement; None: the task's desired pixel, fixed.
    """

    name = "joint-gauss-newton"
    commands_twist = False

    def __init__(self, initial: np.ndarray, *, gain: float = 1.0, dynamic: bool = True, alpha: float = 1.0,
                 rcond: float = 1e-6, goal: Callable[[float], np.ndarray] | None = None):
        self.estimator = BroydenEstimator(initial, alpha=alpha)
        self.gain = check_number("gain", gain, positive=True, maximum=1.0)
        self.dynamic = bool(dynamic)
        self.rcond = check_number("rcond", rcond, positive=True, maximum=1.0)
        require(goal is None or callable(goal), "goal", goal, "must be None or a function of the time (s)")
        self.goal = goal
        self._previous: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def serves_rig(self, rig: Any) -> str:
        return "" if isinstance(rig, ArmRig) else "it commands the joint velocities of an arm rig"

    def needs(self, task: ServoTask) -> frozenset[str]:
        return frozenset({"joints"})

    def reset(self, task: ServoTask) -> None:
        self.check_rig(task)
        self.estimator.reset()
        self._previous = None
        self.dt = task.dt
        self.desired = np.asarray(task.desired_pixels, float)[0].copy()

    def step(self, observation: Observation) -> Command:
        """The joint velocity to the next joint position, from the measured pixel and the target
        image now; a pixel not visible keeps the joints still (status ``invalid_input``)."""
        dt = self.dt
        q, y = np.asarray(observation.joints, float), np.asarray(observation.pixels[0], float)
        y_star = self.desired if self.goal is None else np.asarray(self.goal(observation.time), float)
        rate = np.zeros_like(y)
        if self._previous is not None:
            q_prev, y_prev, star_prev = self._previous
            self.estimator.update(q - q_prev, y - y_prev)
            if self.dynamic:
                rate = -(y_star - star_prev) / dt
        self._previous = (q.copy(), y.copy(), y_star.copy())
        f = y - y_star
        if not (np.isfinite(f).all() and np.isfinite(rate).all()):
            return Command(control=np.zeros_like(q), status=Status.INVALID_INPUT, message="no pixel of the tip")
        step, rank = rows_solve(self.estimator.estimate, f + rate * dt, self.rcond)
        full = rank >= min(self.estimator.estimate.shape)
        return Command(control=-self.gain * step / dt, status=Status.OK if full else Status.SINGULAR)

    def settings(self) -> dict[str, Any]:
        return {"law": type(self).__name__, "gain": self.gain, "dynamic": self.dynamic, "rcond": self.rcond,
                "moving_goal": self.goal is not None}
