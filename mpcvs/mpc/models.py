r"""Prediction models of the predictive controllers (Allibert, Courtial and Chaumette, T-RO 2010).

Both models are written with the same kernels as the classical laws and the simulator
(:mod:`mpcvs.features.points`, :mod:`mpcvs.camera`, :mod:`mpcvs.geometry`); they only say how the
features, the depths and the camera position evolve over one control period under a constant twist
:math:`u_k`.

*Local model* (:class:`LocalModel`), state :math:`x = (s, Z, p)`:

.. math::
    s_{k+1} = s_k + \Delta t\, \widehat L_k u_k,\qquad
    Z_{k+1} = Z_k + \Delta t\, L_{Z}(s_k, Z_k)\, u_k,\qquad
    p_{k+1} = p_k + \Delta t\, {}^wR_{c_0} v_k

with :math:`\widehat L_k` evaluated along the prediction at the predicted features (``"current"``),
constant at the goal (``"desired"``, which makes the model linear) or their mean (``"mean"``); the
depths in :math:`\widehat L_k` are the predicted ones (``depth="estimated"``) or the desired ones
(``depth="desired"``), as for the classical laws. The camera position :math:`p` (world frame) is
propagated with the orientation held at its current value.

*Global model* (:class:`GlobalModel`), state: the pose :math:`{}^{c_0}M_{c_k} = (q_k, R_k)` of the
predicted camera in the current camera frame, propagated exactly by the camera kinematics,

.. math::
    {}^{c_0}M_{c_{k+1}} = {}^{c_0}M_{c_k} \exp(u_k \Delta t),\qquad
    P_{i,k} = R_k^T (P_{i,0} - q_k),

from the current points :math:`P_{i,0}` in the camera frame (the measured pixels back-projected at
the estimated depths, or the simulator's ground truth with ``points="true"``), which the camera
model then projects. The camera position in the world is :math:`{}^wp_{c_0} + {}^wR_{c_0} q_k`.

Symbols shared by both (:class:`ModelSymbols`): the task parameters (desired pixels and depths,
the controller's intrinsics, :math:`\Delta t`) and the observation (pixels, depth estimates, point
estimates, pose estimate, camera pose, previous twist).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..camera import pixel_to_normalized, project_normalized
from ..controller import Observation, ServoTask, require
from ..features.points import (
    INTERACTION_CHOICES,
    depth_interaction_matrix,
    interaction_estimate,
    point_interaction_matrix,
    stack_points,
)
from ..geometry import homogeneous, se3_exp

__all__ = ["ModelSymbols", "PredictionModel", "LocalModel", "GlobalModel", "observation_vector", "task_vector"]


@dataclass(frozen=True)
class ModelSymbols:
    """CasADi symbols of the task parameters and of one observation, for N points."""

    n: int
    desired_pixels: ca.SX
    desired_depths: ca.SX
    intrinsics: ca.SX
    dt: ca.SX
    target: ca.SX
    pixels: ca.SX
    depths: ca.SX
    points: ca.SX
    cMo: ca.SX
    wMc: ca.SX
    previous_twist: ca.SX

    @classmethod
    def create(cls, n: int) -> "ModelSymbols":
        return cls(n=n, desired_pixels=ca.SX.sym("desired_pixels", 2 * n), desired_depths=ca.SX.sym("desired_depths", n),
                   intrinsics=ca.SX.sym("intrinsics", 5), dt=ca.SX.sym("dt"), target=ca.SX.sym("target", 3, n),
                   pixels=ca.SX.sym("pixels", 2 * n), depths=ca.SX.sym("depths", n),
                   points=ca.SX.sym("points", 3, n), cMo=ca.SX.sym("cMo", 4, 4), wMc=ca.SX.sym("wMc", 4, 4),
                   previous_twist=ca.SX.sym("previous_twist", 6))

    @staticmethod
    def observation_size(n: int) -> int:
        """Length of the observation vector for N points."""
        return 2 * n + n + 3 * n + 16 + 16 + 6

    @property
    def task(self) -> ca.SX:
        """Task parameters, in the order of :func:`task_vector`."""
        return ca.vertcat(self.desired_pixels, self.desired_depths, self.intrinsics, self.dt, ca.vec(self.target))

    @property
    def observation(self) -> ca.SX:
        """Observation, in the order of :func:`observation_vector`."""
        return ca.vertcat(self.pixels, self.depths, ca.vec(self.points), ca.vec(self.cMo), ca.vec(self.wMc),
                          self.previous_twist)

    @property
    def intrinsics_tuple(self) -> tuple[Any, ...]:
        return tuple(self.intrinsics[i] for i in range(5))

    def measured_features(self) -> ca.SX:
        """:math:`s` of the measured pixels (normalized, through the controller's camera)."""
        x, y = pixel_to_normalized(self.pixels[0::2], self.pixels[1::2], self.intrinsics_tuple)
        return stack_points(x, y)

    def desired_features(self) -> ca.SX:
        """:math:`s^*` (normalized, through the controller's camera)."""
        xd, yd = pixel_to_normalized(self.desired_pixels[0::2], self.desired_pixels[1::2], self.intrinsics_tuple)
        return stack_points(xd, yd)


def task_vector(task: ServoTask) -> np.ndarray:
    """Numeric task parameters (see :attr:`ModelSymbols.task`)."""
    return np.concatenate([np.asarray(task.desired_pixels, float).ravel(), np.asarray(task.desired_depths, float),
                           np.asarray(task.camera.intrinsics, float), [task.dt],
                           np.asarray(task.target_points, float).ravel()])


def observation_vector(observation: Observation, out: np.ndarray | None = None) -> np.ndarray:
    """Numeric observation (see :attr:`ModelSymbols.observation`), written into ``out`` if given.

    Matrices are stored column by column, as CasADi does: ``points`` (3 x N) is the (N, 3) array
    read row by row.
    """
    parts = (observation.pixels.reshape(-1), observation.depths, observation.points.reshape(-1),
             observation.cMo.ravel(order="F"), observation.wMc.ravel(order="F"), observation.previous_control)
    if out is None:
        return np.concatenate(parts)
    i = 0
    for part in parts:
        out[i:i + part.size] = part
        i += part.size
    return out


class PredictionModel(ABC):
    """A discrete-time prediction model of the features, the depths and the camera position."""

    #: Short name, used in controller names and compiled-function keys.
    kind: str = "model"

    @abstractmethod
    def key(self) -> tuple:
        """What the symbolic model depends on (equal keys: same expressions)."""

    @abstractmethod
    def initial(self, sym: ModelSymbols) -> tuple[ca.SX, ca.SX]:
        """``(x0, theta)``: the initial state and the per-step parameters, from the observation."""

    @abstractmethod
    def step(self, x: ca.SX, u: ca.SX, theta: ca.SX, sym: ModelSymbols) -> ca.SX:
        """The state after one control period with the twist ``u``."""

    @abstractmethod
    def view(self, x: ca.SX, theta: ca.SX, sym: ModelSymbols) -> tuple[ca.SX, ca.SX, ca.SX]:
        """``(x, y, Z)``: predicted normalized coordinates and depths of the N points."""

    @abstractmethod
    def position(self, x: ca.SX, theta: ca.SX, sym: ModelSymbols) -> ca.SX:
        """Predicted camera position in the world frame."""

    def settings(self) -> dict[str, Any]:
        return {"model": self.kind}


class LocalModel(PredictionModel):
    r"""The local (image) model: features move by :math:`\Delta t\,\widehat L u` (module docstring).

    Parameters
    ----------
    interaction : {"current", "desired", "mean"}
        Which interaction matrix propagates the features.
    depth : {"estimated", "desired"}
        Depths used in the current interaction matrix.
    frozen : bool
        True: :math:`\widehat L` and :math:`L_Z` are evaluated once, at the measured features,
        and held over the horizon (the model is then linear and its QP exact). False: they are
        re-evaluated at every predicted step (nonlinear).
    """

    kind = "local"

    def __init__(self, interaction: str = "current", depth: str = "estimated", frozen: bool = True):
        require(interaction in INTERACTION_CHOICES, "interaction", interaction, f"must be one of {INTERACTION_CHOICES}")
        require(depth in ("estimated", "desired"), "depth", depth, "must be 'estimated' or 'desired'")
        self.interaction = interaction
        self.depth = depth
        self.frozen = bool(frozen)

    def key(self) -> tuple:
        return ("local", self.interaction, self.depth, self.frozen)

    def _jacobians(self, s: ca.SX, z: ca.SX, sym: ModelSymbols) -> tuple[ca.SX, ca.SX]:
        r""":math:`(\widehat L, L_Z)` at the features ``s`` and depths ``z``."""
        xs, ys = s[0::2], s[1::2]
        s_star = sym.desired_features()
        l_depths = z if self.depth == "estimated" else sym.desired_depths
        l_hat = interaction_estimate(self.interaction, point_interaction_matrix(xs, ys, l_depths),
                                     point_interaction_matrix(s_star[0::2], s_star[1::2], sym.desired_depths))
        return l_hat, depth_interaction_matrix(xs, ys, z)

    def initial(self, sym: ModelSymbols) -> tuple[ca.SX, ca.SX]:
        s0 = sym.measured_features()
        x0 = ca.vertcat(s0, sym.depths, sym.wMc[:3, 3])
        theta = ca.vec(sym.wMc[:3, :3])
        if self.frozen:
            l_hat, l_z = self._jacobians(s0, sym.depths, sym)
            theta = ca.vertcat(theta, ca.vec(l_hat), ca.vec(l_z))
        return x0, theta

    def _split(self, x: ca.SX, n: int) -> tuple[ca.SX, ca.SX, ca.SX]:
        return x[: 2 * n], x[2 * n: 3 * n], x[3 * n: 3 * n + 3]

    def step(self, x: ca.SX, u: ca.SX, theta: ca.SX, sym: ModelSymbols) -> ca.SX:
        n = sym.n
        s, z, p = self._split(x, n)
        if self.frozen:
            l_hat = ca.reshape(theta[9: 9 + 12 * n], 2 * n, 6)
            l_z = ca.reshape(theta[9 + 12 * n: 9 + 18 * n], n, 6)
        else:
            l_hat, l_z = self._jacobians(s, z, sym)
        rotation = ca.reshape(theta[:9], 3, 3)
        return ca.vertcat(s + sym.dt * (l_hat @ u), z + sym.dt * (l_z @ u), p + sym.dt * (rotation @ u[:3]))

    def view(self, x: ca.SX, theta: ca.SX, sym: ModelSymbols) -> tuple[ca.SX, ca.SX, ca.SX]:
        s, z, _ = self._split(x, sym.n)
        return s[0::2], s[1::2], z

    def position(self, x: ca.SX, theta: ca.SX, sym: ModelSymbols) -> ca.SX:
        return self._split(x, sym.n)[2]

    def settings(self) -> dict[str, Any]:
        return {"model": "local", "interaction": self.interaction, "depth": self.depth, "frozen": self.frozen}


class GlobalModel(PredictionModel):
    """The global (3D) model: the camera pose propagated exactly, the points projected.

    Parameters
    ----------
    points : {"estimated", "true"}
        Start from the measured pixels back-projected at the estimated depths, or from the
        simulator's ground truth (``cMo`` applied to the target model).
    """

    kind = "global"

    def __init__(self, points: str = "estimated"):
        require(points in ("estimated", "true"), "points", points, "must be 'estimated' or 'true'")
        self.points = points

    def key(self) -> tuple:
        return ("global", self.points)

    def initial(self, sym: ModelSymbols) -> tuple[ca.SX, ca.SX]:
        if self.points == "true":
            start = sym.cMo[:3, :3] @ sym.target + ca.repmat(sym.cMo[:3, 3], 1, sym.n)
        else:
            start = sym.points
        x0 = ca.vertcat(ca.DM.zeros(3), ca.vec(ca.DM.eye(3)))
        return x0, ca.vertcat(ca.vec(start), ca.vec(sym.wMc[:3, :3]), sym.wMc[:3, 3])

    def _pose(self, x: ca.SX) -> tuple[ca.SX, ca.SX]:
        return x[:3], ca.reshape(x[3:12], 3, 3)

    def step(self, x: ca.SX, u: ca.SX, theta: ca.SX, sym: ModelSymbols) -> ca.SX:
        q, rotation = self._pose(x)
        moved = homogeneous(rotation, q) @ se3_exp(u * sym.dt)
        return ca.vertcat(moved[:3, 3], ca.vec(moved[:3, :3]))

    def view(self, x: ca.SX, theta: ca.SX, sym: ModelSymbols) -> tuple[ca.SX, ca.SX, ca.SX]:
        n = sym.n
        q, rotation = self._pose(x)
        start = ca.reshape(theta[: 3 * n], 3, n)
        points = rotation.T @ (start - ca.repmat(q, 1, n))
        z = points[2, :].T
        x, y = project_normalized(points[0, :].T, points[1, :].T, z)
        return x, y, z

    def position(self, x: ca.SX, theta: ca.SX, sym: ModelSymbols) -> ca.SX:
        n = sym.n
        q, _ = self._pose(x)
        return theta[3 * n + 9: 3 * n + 12] + ca.reshape(theta[3 * n: 3 * n + 9], 3, 3) @ q

    def settings(self) -> dict[str, Any]:
        return {"model": "global", "points": self.points}
