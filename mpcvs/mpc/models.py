r"""Prediction models of the predictive controllers (Allibert, Courtial and Chaumette, T-RO 2010).

The models are written with the same kernels as the classical laws and the simulator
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

*Global model* (:class:`GlobalModel`), over the task's rig (:mod:`mpcvs.rigs`): state the rig's
state :math:`x_k` (the free camera: its pose in the world; an arm: its joints; a mobile base: its
pose and pan angle), from the measured one :math:`x_0` (odometry, encoders), propagated exactly by
the rig's step, the points moved by the rig's kinematics and projected,

.. math::
    x_{k+1} = f(x_k, u_k, \Delta t),\qquad
    P_{i,k} = M(x_k, x_0)\,P_{i,0},\qquad (x_{i,k}, y_{i,k}) = (X_{i,k}/Z_{i,k},\ Y_{i,k}/Z_{i,k}),

from the current points :math:`P_{i,0}` in the camera frame (the measured pixels back-projected at
the estimated depths, or the simulator's ground truth with ``points="true"``), with
:math:`M(x, x_0) = {}^cM_o(x)\,{}^cM_o(x_0)^{-1}` the motion of the target's points between the
camera frames (:meth:`~mpcvs.rigs.base.Rig.point_motion`). The free camera predicts in the current
camera frame (:meth:`~mpcvs.rigs.base.Rig.model_start`): its state is the pose
:math:`{}^{c_0}M_{c_k} = (R_k, q_k)`, from the identity,
:math:`{}^{c_0}M_{c_{k+1}} = {}^{c_0}M_{c_k}\exp(u_k\Delta t)`, :math:`P_{i,k} = R_k^T (P_{i,0} - q_k)`,
and its position in the world :math:`{}^wp_{c_0} + {}^wR_{c_0} q_k`.
The predicted target pose is :math:`M(x_k, x_0)\,{}^{c_0}M_o` (for pose features), the workspace
box bounds :meth:`~mpcvs.rigs.base.Rig.workspace_point` (the camera; an eye-to-hand arm's end
effector), the joint position constraint :math:`x^{min} + m \le x_{k,i} \le x^{max} - m`
(``"joints"``, :math:`m` = ``constraints.joint_margin``) holds on the rig's limited positions
(:attr:`~mpcvs.rigs.base.Rig.joint_range`), the rig's control bounds and rate limits are the
problem's input bounds, and the price on the feature motion is on :math:`L^*\,J(x_0)\,u_k`. In the
declaration the control keeps its name ``"twist"``; it is the rig's control.

Symbols shared by both (:class:`~mpcvs.mpc.symbols.ModelSymbols`): the task parameters (desired pixels and depths,
the controller's intrinsics, :math:`\Delta t`) and the observation (pixels, depth estimates, point
estimates, pose estimate, camera pose, previous twist).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import casadi as ca
import numpy as np

from ..camera import project_normalized
from ..controller import ServoTask, require
from ..features.points import (
    INTERACTION_CHOICES,
    depth_interaction_matrix,
    interaction_estimate,
    point_interaction_matrix,
)
from ..features.base import View
from ..constraints import Constraints
from ..rigs import FreeCamera, Rig
from .symbols import ModelSymbols

__all__ = ["PredictionModel", "LocalModel", "GlobalModel", "JointSpaceModel"]


class PredictionModel(ABC):
    """A discrete-time prediction model of the features, the depths and the camera position."""

    #: Short name, used in controller names and compiled-function keys.
    kind: str = "model"

    @abstractmethod
    def key(self) -> tuple:
        """What the symbolic model depends on (equal keys: same expressions)."""

    @abstractmethod
    def initial(self, sym: ModelSymbols) -> tuple[ca.SX, ca.SX]:
        """``(x0, theta)``: the initial state and the per-step parameters, from the observation.

        Parameters
        ----------
        sym : ModelSymbols
        """

    @abstractmethod
    def step(self, x: ca.SX, u: ca.SX, theta: ca.SX, sym: ModelSymbols) -> ca.SX:
        """The state after one control period with the twist ``u``, :math:`x_{k+1} = f(x_k, u_k)`.

        Parameters
        ----------
        x, u, theta : casadi.SX
            The state, the control and the parameters of :meth:`initial`.
        sym : ModelSymbols
        """

    #: Whether :meth:`view` predicts the target pose (feature sets that need it require so).
    predicts_pose: bool = False

    @abstractmethod
    def view(self, x: ca.SX, theta: ca.SX, sym: ModelSymbols) -> View:
        """The predicted :class:`~mpcvs.features.base.View`: normalized coordinates and depths of
        the N points, and the target pose (NaN when the model does not predict it).

        Parameters
        ----------
        x, theta : casadi.SX
            The state and the parameters of :meth:`initial`.
        sym : ModelSymbols
        """

    @abstractmethod
    def position(self, x: ca.SX, theta: ca.SX, sym: ModelSymbols) -> ca.SX:
        """Predicted camera position in the world frame.

        Parameters
        ----------
        x, theta : casadi.SX
            The state and the parameters of :meth:`initial`.
        sym : ModelSymbols
        """

    def settings(self) -> dict[str, Any]:
        """The model's settings (its kind and options), as a controller's settings record them.

        Returns
        -------
        dict
        """
        return {"model": self.kind}

    #: Size of the control the model is commanded with (the camera twist), and of the joint
    #: readings it takes from the observation (none); the global model has its rig's.
    n_controls: int = 6
    n_joints: int = 0

    def for_rig(self, rig: Any) -> "PredictionModel":
        """The model for this rig (itself; the global model binds to the rig).

        Parameters
        ----------
        rig : Rig

        Returns
        -------
        PredictionModel
        """
        return self

    def for_task(self, task: ServoTask) -> "PredictionModel":
        """The model for this task's rig (:meth:`for_rig`).

        Parameters
        ----------
        task : ServoTask

        Returns
        -------
        PredictionModel
        """
        return self.for_rig(task.rig)

    def serves(self, rig: Any) -> str:
        """Why this model cannot predict ``rig`` (``""`` when it can): by default it is commanded
        with the camera twist.

        Parameters
        ----------
        rig : Rig

        Returns
        -------
        str
        """
        return "" if rig.twist_control else f"the {self.kind} model is commanded with the camera twist"

    def control_jacobian(self, theta: ca.SX, sym: ModelSymbols) -> ca.SX | None:
        r"""The camera twist per unit of control at the current state, :math:`J(x_0)` (6 x n_controls), for
        the price on the feature motion :math:`L^*\,J(x_0)\,u_k` (:mod:`mpcvs.mpc.ocp`).

        Parameters
        ----------
        theta : casadi.SX
            The parameters of :meth:`initial`.
        sym : ModelSymbols

        Returns
        -------
        casadi.SX or None
            None: the control is the twist.
        """
        return None

    def control_residuals(self, u: ca.SX, weights: dict[str, ca.SX]) -> list[tuple[str, ca.SX]]:
        """Cost residuals on the control: the linear and the angular speed.

        Parameters
        ----------
        u : casadi.SX
        weights : dict of str to casadi.SX
            The square-rooted weights by name (:data:`~mpcvs.mpc.weights.WEIGHT_ORDER`).

        Returns
        -------
        list of (str, casadi.SX)
            Each residual's name and its expression (a weight times control components).
        """
        return [("linear_speed", weights["linear"] * u[:3]), ("angular_speed", weights["angular"] * u[3:])]

    def declare(self, ocp: Any, x: ca.SX) -> None:
        """Constraints of the model's own, added to the declaration (none here; the global model's joints).

        Parameters
        ----------
        ocp : OptimalControlProblem
            The declaration (:class:`~mpcvs.mpc.declaration.OptimalControlProblem`).
        x : casadi.SX
            The state of a stage.
        """

    def set_bounds(self, ocp: Any, task: ServoTask) -> None:
        """Bounds of the constraints of :meth:`declare` for this task (none here).

        Parameters
        ----------
        ocp : OptimalControlProblem
        task : ServoTask
        """


class LocalModel(PredictionModel):
    r"""The local (image) model: features move by :math:`\Delta t\,\widehat L u` (module docstring).

    :meth:`for_rig` is itself on a rig commanded by the twist. The image motion under a twist means
    nothing to a rig with its own control: there the local model is the rig's global model
    (linearized at each step by the QP-MPC, a Gauss-Newton real-time iteration).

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

    def for_rig(self, rig: Any) -> "PredictionModel":
        return self if rig.twist_control else GlobalModel(rig=rig)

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

    def view(self, x: ca.SX, theta: ca.SX, sym: ModelSymbols) -> View:
        s, z, _ = self._split(x, sym.n)
        return View(s[0::2], s[1::2], z, ca.SX.nan(4, 4))

    def position(self, x: ca.SX, theta: ca.SX, sym: ModelSymbols) -> ca.SX:
        return self._split(x, sym.n)[2]

    def settings(self) -> dict[str, Any]:
        return {"model": "local", "interaction": self.interaction, "depth": self.depth, "frozen": self.frozen}


class GlobalModel(PredictionModel):
    """The global (3D) model over a rig: the rig's state propagated exactly, the points moved by
    the rig's kinematics and projected (module docstring); bound to the task's rig by
    :meth:`for_task` when a controller is reset (the free camera until then).

    Its :meth:`control_jacobian` is the rig's camera Jacobian at the measured state
    (:meth:`~mpcvs.rigs.base.Rig.camera_jacobian`), its :meth:`control_residuals` one per control group of
    the rig (:meth:`~mpcvs.rigs.base.Rig.control_groups`), and it declares the joint position constraint
    on the rig's limited positions.

    Parameters
    ----------
    points : {"estimated", "true"}
        Start from the measured pixels back-projected at the estimated depths, or from the
        simulator's ground truth (``cMo`` applied to the target model).
    rig : Rig, optional
        The rig it predicts (the task's, once bound); the model keeps its structure
        (:meth:`~mpcvs.rigs.base.Rig.structure`) at the identity mounting
        (:meth:`~mpcvs.rigs.base.Rig.with_mount`) and predicts with the mounting of the task
        parameters (:attr:`~mpcvs.mpc.symbols.ModelSymbols.camera_mount`), so every placement of
        the target and every mounting of the camera share one compiled problem.
    """

    kind = "global"
    predicts_pose = True

    def __init__(self, points: str = "estimated", rig: Any = None):
        require(points in ("estimated", "true"), "points", points, "must be 'estimated' or 'true'")
        require(rig is None or isinstance(rig, Rig), "rig", rig, "must be a mpcvs Rig")
        self.points = points
        # the rig's structure: its target placement is not part of the prediction (Rig.structure),
        # its mounting is a parameter (_bound)
        self.rig = FreeCamera() if rig is None else rig.structure()[0].with_mount(np.eye(4))
        self.n_controls = self.rig.control_space(Constraints(), 1.0).dimension
        self.n_joints = self.rig.n_joints

    def for_rig(self, rig: Any) -> "GlobalModel":
        return GlobalModel(self.points, rig)

    def serves(self, rig: Any) -> str:
        return ""

    def key(self) -> tuple:
        return ("global", self.points, repr(self.rig.settings()))

    def _bound(self, sym: ModelSymbols) -> Rig:
        """The rig with the task's mounting symbol (the rig itself when it has no mounting)."""
        return self.rig.with_mount(sym.camera_mount)

    def _start(self, sym: ModelSymbols) -> ca.SX:
        if self.points == "true":
            return sym.cMo[:3, :3] @ sym.target_points + ca.repmat(sym.cMo[:3, 3], 1, sym.n)
        return sym.points

    def initial(self, sym: ModelSymbols) -> tuple[ca.SX, ca.SX]:
        x0, reference = self._bound(sym).model_start(sym.wMc, sym.joints)
        return x0, ca.vertcat(reference, ca.vec(self._start(sym)), ca.vec(sym.cMo))

    def step(self, x: ca.SX, u: ca.SX, theta: ca.SX, sym: ModelSymbols) -> ca.SX:
        return self._bound(sym).step(x, u, sym.dt)

    def view(self, x: ca.SX, theta: ca.SX, sym: ModelSymbols) -> View:
        n, nx = sym.n, self.rig.state_dimension
        reference = theta[:nx]
        rig = self._bound(sym)
        points = rig.model_points(x, reference, ca.reshape(theta[nx: nx + 3 * n], 3, n))
        z = points[2, :].T
        xs, ys = project_normalized(points[0, :].T, points[1, :].T, z)
        c0Mo = ca.reshape(theta[nx + 3 * n: nx + 3 * n + 16], 4, 4)
        return View(xs, ys, z, rig.model_motion(x, reference) @ c0Mo)

    def position(self, x: ca.SX, theta: ca.SX, sym: ModelSymbols) -> ca.SX:
        return self._bound(sym).model_position(x, theta[: self.rig.state_dimension])

    def control_jacobian(self, theta: ca.SX, sym: ModelSymbols) -> ca.SX:
        return self._bound(sym).camera_jacobian(theta[: self.rig.state_dimension])

    def control_residuals(self, u: ca.SX, weights: dict[str, ca.SX]) -> list[tuple[str, ca.SX]]:
        return [(name, weights[weight] * u[list(index)]) for name, weight, index in self.rig.control_groups()]

    def declare(self, ocp: Any, x: ca.SX) -> None:
        limits = self.rig.joint_range
        if limits is not None:
            ocp.add_constraint("joints", x[list(limits.state)], stages="states")

    def set_bounds(self, ocp: Any, task: ServoTask) -> None:
        limits = self.rig.joint_range
        if limits is None:
            return
        margin = task.constraints.joint_margin
        lower, upper = limits.lower + margin, limits.upper - margin
        require(bool((lower < upper).all()), "constraints.joint_margin", margin, "leaves no range to some joint")
        ocp.set_bounds("joints", lower, upper)

    def settings(self) -> dict[str, Any]:
        return {"model": "global", "points": self.points, "rig": self.rig.kind}


#: The joint-space model of the arm code: the global model over the task's rig.
JointSpaceModel = GlobalModel
