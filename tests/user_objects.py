"""Objects of a user's own, one of each kind mpcvs looks up by name, named ``"user_objects:Name"``
by tests/test_names.py (this folder is on the path when pytest runs): a controller, a feature set,
a depth and a pose estimator and a rig."""

from __future__ import annotations

from typing import Any

import numpy as np

from mpcvs.backend import ops_for
from mpcvs.constraints import Constraints, ControlSpace
from mpcvs.controller import Command, Controller, Observation, ServoTask
from mpcvs.estimation import DepthEstimator, EstimatorSetup, PoseEstimator
from mpcvs.features import FeatureSet, View, point_interaction_matrix
from mpcvs.geometry import homogeneous
from mpcvs.rigs import Rig
from mpcvs.rigs.base import constant


class Forward(Controller):
    """A constant speed along the optical axis; records what it observed."""

    def __init__(self, speed: float = 0.0, name: str = "forward"):
        self.speed, self.name, self.seen = speed, name, []

    def reset(self, task: ServoTask) -> None:
        self.dimension, self.seen = task.control.dimension, []

    def step(self, observation: Observation) -> Command:
        self.seen.append((observation.depths.copy(), observation.cMo.copy()))
        control = np.zeros(self.dimension)
        control[2 if self.dimension == 6 else 0] = self.speed
        return Command(control=control)


class Centroid(FeatureSet):
    r"""The centroid of the points, :math:`s = \frac1N \sum_i (x_i, y_i)`, with
    :math:`L_s = \frac1N \sum_i L_i` (the mean of the point rows)."""

    name = "centroid"
    needs = frozenset({"depth"})

    def dimension(self, n_points: int) -> int:
        return 2

    def value(self, view: View, goal: View) -> Any:
        ops = ops_for(view.x, view.y)
        n = view.n_points
        return ops.vector([sum(view.x[i] for i in range(n)) / n, sum(view.y[i] for i in range(n)) / n])

    def interaction(self, view: View, goal: View) -> Any:
        ops = ops_for(view.x, view.y, view.z)
        n = view.n_points
        mean = ops.matrix([[1.0 / n if j % 2 == k else 0.0 for j in range(2 * n)] for k in range(2)])
        return mean @ point_interaction_matrix(view.x, view.y, view.z)


class ScaledDesiredDepth(DepthEstimator):
    """The depths at the goal times a factor (default 1.25)."""

    def __init__(self, setup: EstimatorSetup, factor: float = 1.25):
        self.depths = factor * np.asarray(setup.desired_depths, float)

    def estimate(self, true_depths: np.ndarray | None) -> np.ndarray:
        return self.depths

    def settings(self) -> dict[str, Any]:
        return {"depth": "user_objects:ScaledDesiredDepth", "oracle": False}


class GoalPose(PoseEstimator):
    """Always the pose at the goal, 0.5 m ahead (a PBVS fed it believes it has arrived)."""

    def __init__(self, setup: EstimatorSetup):
        self.cMo = homogeneous(np.eye(3), np.array([0.0, 0.0, 0.5]))

    def estimate(self, measured: np.ndarray, visible: np.ndarray) -> np.ndarray:
        return self.cMo


class Slider(Rig):
    """A camera on a rail along its optical axis: state the travel z (m), control its rate;
    :math:`{}^wM_c(z) = T(0, 0, z)`, :math:`J = (0, 0, 1, 0, 0, 0)^T`."""

    kind = "slider"

    def __init__(self, wMo: Any):
        self.wMo = np.asarray(wMo, dtype=float)

    @property
    def state_dimension(self) -> int:
        return 1

    def control_space(self, constraints: Constraints, dt: float) -> ControlSpace:
        return ControlSpace("rail rate", ("vz",), np.array([0.5]), np.array([np.inf]))

    def step(self, x: Any, u: Any, dt: Any) -> Any:
        return x + dt * u

    def camera_pose(self, x: Any) -> Any:
        ops = ops_for(x)
        return homogeneous(constant(np.eye(3), x), ops.vector([0.0, 0.0, x[0]]))

    def target_pose(self, x: Any) -> Any:
        return constant(self.wMo, x)

    def camera_jacobian(self, x: Any) -> Any:
        return constant(np.array([[0.0], [0.0], [1.0], [0.0], [0.0], [0.0]]), x)
