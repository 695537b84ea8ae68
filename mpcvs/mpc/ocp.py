r"""The optimal control problem shared by every predictive controller.

Given a prediction model (:mod:`mpcvs.mpc.models`), a horizon :math:`N`, the servoed feature task
(:mod:`mpcvs.features`, error :math:`e = s \ominus s^*`) and the task's
:class:`~mpcvs.constraints.Constraints`, :class:`PredictiveProblem` declares once, in CasADi,

.. math::
    \min_{u_0..u_{N-1}} \frac{1}{k\,\Delta t^2}\Big(\sum_{k=1}^{N-1} q\,\|e_k - e^{ref}_k\|^2 + q_N \|e_N - e^{ref}_N\|^2
      + \sum_{k=0}^{N-1} \big(r_m\|L^* u_k\|^2 + r_c \textstyle\sum_j \|L^*_j\|^2 u_{k,j}^2\big)\Big)
      + \sum_{k=0}^{N-1} \big(r_v\|v_k\|^2 + r_\omega\|\omega_k\|^2 + r_\Delta\|u_k - u_{k-1}\|^2\big)
      + \rho \sum_{k=1}^{N} \mathbf 1^T\sigma_k

subject to the model, :math:`|u_k| \le \bar u`, :math:`|u_k - u_{k-1}| \le \overline{\Delta u}`
and, at every predicted step :math:`k = 1..N`, the state constraints: each feature inside the image
shrunk by the margin (pixels, through the controller's camera), each depth :math:`Z \ge z_{min}`,
the camera position in the workspace box, and optionally :math:`e_N = 0`. The field-of-view
constraint is on the points the task names (:meth:`~mpcvs.features.task.Task.visibility`: the
corners of an ellipse's bounding box, the projected target points by default). A soft state
constraint gets one slack :math:`\sigma \ge 0` per group and step (shared by the rows of the group:
an :math:`\ell_\infty` relaxation within the group, an exact :math:`\ell_1` penalty across steps;
a small quadratic term :math:`10^{-4}\sigma^2` keeps the Hessian positive definite for active-set
QP solvers).

**Scaling and the convergence rate.** :math:`k` is the task's dimension (the cost does not grow
with the number of features) and :math:`1/\Delta t^2` puts the cost on the scale of the error's
change per period, which keeps the QP solvers' Hessian of order one. :math:`L^*` is the task's
interaction matrix at the goal: :math:`r_m\|L^* u\|^2` prices a twist by the feature motion it
causes, which makes the cost independent of the units of the twist; :math:`r_c` prices each twist
component :math:`j` by the feature motion it causes alone (:math:`L^*_j` the j-th column), so that no
direction of the twist is free (:class:`MpcWeights`, ``component``). The controller's ``gain``
:math:`\lambda` (1/s) has the meaning of the classical laws' gain, :math:`a = e^{-\lambda\Delta t}`:

* by default the prediction tracks the exponential reference :math:`e^{ref}_k = a^k e_0` of the
  measured error :math:`e_0`, with a small price on the motion (:class:`MpcWeights`,
  ``motion = 1e-3``): without active constraints the planned error decays as
  :math:`e^{-\lambda t}`, as the classical law's would, and goes to zero (no offset set by the
  input price, which is on :math:`u` itself);
* with ``reference = False`` the goal is tracked at every step, :math:`e^{ref}_k = 0`; then, for the
  linear model :math:`e_{k+1} = e_k + \Delta t L^* u_k`, the problem is in every direction of the
  range of :math:`L^*` the scalar LQR :math:`e^+ = e + \Delta t\,y` (:math:`y = L^*u`), whose closed
  loop is :math:`e^+ = a e` when :math:`r_m = q\,a\Delta t^2/(1-a)^2` (``motion = 1``,
  :math:`r_m \approx q/\lambda^2`). The default terminal weight :math:`q_N = q/(1-a)` is that
  LQR's cost-to-go, so that any horizon gives the same rate near the goal.

The problem is declared once through :class:`~mpcvs.mpc.declaration.OptimalControlProblem`
(states ``"x"`` (the model's) and ``"previous_twist"``, control ``"twist"``, parameters ``"task"``,
``"theta"``, ``"weights"``, outputs ``"features"``, ``"pixels"``, ``"visibility"``, ``"depths"``, ``"position"``,
residuals ``"feature_error"``, ``"feature_motion"``, ``"component_motion"``, ``"linear_speed"``,
``"angular_speed"``, ``"twist_change"`` (and ``"self_motion"`` for a redundant arm,
:func:`self_motion_residual`),
constraints ``"rate"``, ``"fov"``, ``"depth"``, ``"workspace"``, ``"terminal"``), and every
transcription is derived from that declaration. To keep every constraint stage-wise (what Fatrop's
structure detection needs), the model state is augmented to :math:`z_k = (x_k, u_{k-1}, \sigma_k)`
and the control to :math:`w_k = (u_k, \sigma_{k+1})`: the previous twist and the slacks are states
driven by the control. The transcriptions follow:

* :meth:`PredictiveProblem.nlp_layout` -- multiple shooting, variables in stage order
  :math:`(z_0, w_0, z_1, \dots, z_N)`, the initial state fixed by its bounds, dynamics rows
  :math:`z_{k+1} - F(z_k, w_k) = 0`; solved by IPOPT or Fatrop (:mod:`mpcvs.mpc.nmpc`);
* :meth:`PredictiveProblem.condensed_qp` -- single shooting over the controls, linearized at a
  reference plan (Gauss-Newton Hessian of the least-squares cost, linearized constraints): the QP
  of :mod:`mpcvs.mpc.qp`, exact for the linear (desired-L) local model;
* :meth:`PredictiveProblem.sparse_qp` -- the same QP with the predicted states kept as variables
  (the multiple-shooting NLP linearized at the rolled-out plan): sparse, for OSQP.

Users add terms without editing mpcvs through ``extensions``: callables that receive the
declaration after the standard terms, e.g. a floor under the predicted camera::

    def floor(ocp):
        ocp.add_constraint("floor", ocp["position"][2], stages="states", lower=0.2)

    problem = PredictiveProblem(ProblemStructure.of(model, 4, 10, constraints, extensions=[floor]))
    controller = Nmpc(extensions=[floor])   # the same through a controller
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..camera import normalized_to_pixel
from ..constraints import Constraints, ControlSpace
from ..controller import ServoTask, require
from ..features.points import stack_points
from ..features.task import Task
from ..rigs.arm import ArmRig
from .declaration import SLACK_QUADRATIC, OptimalControlProblem
from .models import PredictionModel
from .problem_qps import QpTranscriptions
from .symbols import OBSERVATION_FIELDS, ModelSymbols
from .weights import WEIGHT_ORDER

__all__ = ["SLACK_QUADRATIC", "Extension", "PredictiveProblem", "ProblemStructure"]

#: A user term: called with the declaration after the standard terms (module docstring).
Extension = Callable[[OptimalControlProblem], None]


#: The price of the self-motion relative to the feature motion (see :func:`self_motion_residual`).
SELF_MOTION = 1.0


def self_motion_residual(goal_interaction: ca.SX, to_twist: ca.SX, u: ca.SX) -> ca.SX:
    r"""The self-motion of a redundant arm priced like a feature motion of the same size:
    :math:`s\,(I - J^+J)\,u` with :math:`J = {}^cJ(q_0)` (6 x n, n > 6), the projector on its null
    space (:math:`J^+ = J^T(JJ^T + 10^{-9}I)^{-1}`), and :math:`s` = :data:`SELF_MOTION`
    :math:`\lVert L^* J\rVert_F/\sqrt n` the root-mean-square feature motion per unit joint speed.

    The feature error sees a joint motion in that null space only to second order (through the
    change of the kinematics over the horizon), so priced by the joint-speed regularization
    alone (:math:`10^{-6}`) the plan drifts along it for any small gain of predicted error and
    drives joints into their limits, where the error stalls (a Panda task near its limits
    stalled 3.6 px from the goal with joints 3 and 4 at their margins, where the classical law's
    minimum-norm inverse, which has no self-motion, converged keeping them 0.26 and 1.17 rad away)."""
    n = to_twist.shape[1]
    gram = to_twist @ to_twist.T + 1e-9 * ca.SX.eye(to_twist.shape[0])
    projector = ca.SX.eye(n) - to_twist.T @ ca.solve(gram, to_twist)
    scale = SELF_MOTION * ca.norm_fro(goal_interaction @ to_twist) / math.sqrt(n)
    return scale * (projector @ u)




@dataclass(frozen=True)
class ProblemStructure:
    """Everything the symbolic problem depends on; problems and their compiled Functions are
    cached by the :func:`~mpcvs.compiled.fingerprint` of this object, so a cache cannot confuse
    two problems that differ in any of these fields (extensions included: a function is identified
    by its module, name, code, defaults and captured values).

    Attributes
    ----------
    model : PredictionModel
        The prediction model (:mod:`mpcvs.mpc.models`).
    n_points : int
        The number of image points N.
    horizon : int
        :math:`N` (>= 1).
    features : Task
        The servoed feature task (its error is the cost residual and the terminal constraint).
    n_controls : int
        Size of the plant's control.
    has_rate, has_workspace, terminal : bool
        Which optional constraints exist.
    soft : tuple of str
        Which state constraints are soft.
    extensions : tuple of callables ``(OptimalControlProblem) -> None``
        User terms (module docstring).
    """

    model: PredictionModel
    n_points: int
    horizon: int
    features: Task
    n_controls: int = 6
    has_rate: bool = False
    has_workspace: bool = False
    terminal: bool = False
    soft: tuple[str, ...] = ()
    extensions: tuple[Extension, ...] = ()

    @classmethod
    def of(cls, model: PredictionModel, n_points: int, horizon: int, constraints: Constraints,
           features: Task | None = None, control: ControlSpace | None = None,
           extensions: Sequence[Extension] = ()) -> "ProblemStructure":
        """The structure of a task's problem.

        Parameters
        ----------
        model : PredictionModel
            The prediction model.
        n_points, horizon : int
            The number of image points and :math:`N`.
        constraints : Constraints
            The task's constraints (which groups exist, which are soft).
        features : Task or None, optional
            The servoed features (image points by default).
        control : ControlSpace or None, optional
            The plant's control (the camera twist of ``constraints`` by default).
        extensions : sequence of callable, optional
            User terms ``(OptimalControlProblem) -> None``.

        Returns
        -------
        ProblemStructure
            The structure.
        """
        control = control or ControlSpace.camera_twist(constraints)
        groups = ["fov", "depth"] + (["workspace"] if constraints.has_workspace else []) + \
            (["terminal"] if constraints.terminal else [])
        for extension in extensions:
            require(callable(extension), "extensions", extension, "must be callables (ocp) -> None")
        return cls(model=model, n_points=n_points, horizon=horizon, features=features or Task(["points"]),
                   n_controls=control.dimension, has_rate=control.has_rate,
                   has_workspace=constraints.has_workspace, terminal=constraints.terminal,
                   soft=tuple(g for g in groups if constraints.is_soft(g)), extensions=tuple(extensions))


class PredictiveProblem(QpTranscriptions):
    """Declaration, transcriptions and bounds of the predictive visual servoing OCP.

    Parameters
    ----------
    structure : ProblemStructure
        What the problem is made of. User ``extensions`` are called in order after the standard
        declaration (module docstring). They see the outputs ``"pixels"`` (u, v per point),
        ``"visibility"`` (u, v of the points the field-of-view constraint keeps in the image),
        ``"depths"``, ``"features"`` (normalized x, y per point), ``"task_error"`` (the servoed
        task's error), ``"position"`` (camera, world frame), the control ``"twist"``, the state
        ``"previous_twist"`` and the parameters ``"task"``, ``"theta"``, ``"weights"``; the
        constraints they add need bounds (``lower``/``upper`` or ``set_bounds``). States they add
        start at zero.

    Attributes
    ----------
    ocp : OptimalControlProblem
        The declaration every transcription is derived from.
    """

    def __init__(self, structure: ProblemStructure):
        st = structure
        require(isinstance(st.horizon, int) and st.horizon >= 1, "horizon", st.horizon, "must be an integer >= 1")
        require(st.n_controls == st.model.n_controls, "control", st.n_controls,
                f"the {st.model.kind} model commands {st.model.n_controls} components")
        require(st.model.predicts_pose or "pose" not in st.features.needs, "model", st.model.kind,
                f"does not predict the target pose that {st.features!r} needs; use the global model")
        require(st.model.kind != "local" or st.features.is_points, "model", st.model.kind,
                "the local model predicts image points only; use the global model for other features")
        self.structure = st
        model, n_points, horizon = st.model, st.n_points, st.horizon
        self.model = model
        self.n = n_points
        self.horizon = horizon
        self.extensions = st.extensions
        self.has_rate, self.has_workspace, self.has_terminal = st.has_rate, st.has_workspace, st.terminal

        self.nu = nu = st.n_controls
        sym = ModelSymbols.create(n_points, nu, model.n_joints)
        self.sym = sym
        goal = sym.goal_view()
        x0, model_theta = model.initial(sym)
        # per-step parameters: the model's, then the measured task error e_0 (for the reference)
        theta = ca.vertcat(model_theta, st.features.error(sym.measured_view(), goal))
        self.nx, self.ntheta = x0.numel(), theta.numel()
        self.n_model_theta = model_theta.numel()
        self._initial = (x0, theta)
        self.ocp = ocp = OptimalControlProblem(horizon)
        x = ocp.state("x", self.nx)
        u = ocp.control("twist", nu)
        previous = ocp.previous("twist", "previous_twist")
        ocp.parameter("task", symbol=sym.task)
        self.theta = ocp.parameter("theta", self.ntheta)
        self.weights = ocp.parameter("weights", len(WEIGHT_ORDER))
        ocp.set_next("x", model.step(x, u, self.model_theta, sym))
        view = model.view(x, self.model_theta, sym)
        pu, pv = normalized_to_pixel(view.x, view.y, sym.intrinsics_tuple)
        error = st.features.error(view, goal)
        ocp.output("features", stack_points(view.x, view.y))
        ocp.output("task_error", error)
        ocp.output("pixels", ca.vertcat(*[ca.vertcat(pu[i], pv[i]) for i in range(n_points)]))
        vx, vy = st.features.visibility(view)
        vu, vv = normalized_to_pixel(vx, vy, sym.intrinsics_tuple)
        self.n_visible = int(vx.numel())
        ocp.output("visibility", ca.vertcat(*[ca.vertcat(vu[i], vv[i]) for i in range(self.n_visible)]))
        ocp.output("depths", view.z)
        ocp.output("position", model.position(x, self.model_theta, sym))

        w = dict(zip(WEIGHT_ORDER, ca.vertsplit(self.weights)))  # square roots (MpcWeights.vector)
        # 1/k: the cost does not grow with the number of features; 1/dt^2: it is in (1/s)^2, the
        # scale of the error's change per period, which keeps the QP's Hessian near 1 for the solvers
        per_feature = 1.0 / (math.sqrt(st.features.dimension(n_points)) * sym.dt)
        goal_interaction = st.features.interaction(goal, goal)
        to_twist = model.control_jacobian(self.model_theta, sym)  # None: the control is the twist
        ocp.add_residual("feature_error",
                         lambda k: per_feature * w["feature" if k < horizon else "terminal"]
                         * (error - self.reference(k)), stages="states")
        twist = u if to_twist is None else to_twist @ u
        ocp.add_residual("feature_motion", per_feature * w["motion"] * (goal_interaction @ twist), stages="controls")
        # each twist component, or an arm's joint speed, priced by the feature motion it causes
        # alone: no direction of the control is free (MpcWeights.component); another rig's control
        # (a mobile base's) is priced through the twist it gives, as the free camera's
        joint_priced = to_twist is not None and isinstance(getattr(model, "rig", None), ArmRig)
        control_motion = goal_interaction @ to_twist if joint_priced else goal_interaction
        column_norms = ca.sqrt(ca.fmax(ca.sum1(control_motion * control_motion), 1e-24)).T  # (a zero column)
        priced = u if joint_priced else twist
        ocp.add_residual("component_motion", per_feature * w["component"] * (column_norms * priced), stages="controls")
        if to_twist is not None and to_twist.shape[1] > to_twist.shape[0]:
            ocp.add_residual("self_motion", per_feature * w["motion"] * self_motion_residual(goal_interaction, to_twist, u),
                             stages="controls")
        for name, residual in model.control_residuals(u, w):
            ocp.add_residual(name, residual, stages="controls")
        ocp.add_residual("twist_change", w["rate"] * (u - previous), stages="controls")
        if self.has_rate:
            ocp.add_constraint("rate", u - previous, stages="controls")
        state_rows = {"fov": ocp["visibility"], "depth": view.z, "workspace": ocp["position"], "terminal": error}
        for name in ["fov", "depth"] + (["workspace"] if self.has_workspace else []) + \
                (["terminal"] if self.has_terminal else []):
            ocp.add_constraint(name, state_rows[name], stages="terminal" if name == "terminal" else "states",
                               soft=name in st.soft, penalty=w["slack"])
        model.declare(ocp, x)
        for extension in self.extensions:
            extension(ocp)
        self.soft = ocp.soft
        self.z, self.w, self.p = ocp.z, ocp.w, ocp.p
        self.nz, self.nw, self.np = self.z.numel(), self.w.numel(), self.p.numel()
        self.nsig = len(self.soft)
        self._layout: dict[str, Any] | None = None

    def observation_fields(self) -> frozenset[str]:
        """The fields of the observation (:data:`~mpcvs.mpc.symbols.OBSERVATION_FIELDS`) the problem reads.

        Tried on a generic observation -- a symbol can appear in an expression whose value does not
        depend on it (a product with zero, a branch not taken), which a structural test would count.

        Returns
        -------
        frozenset of str
            The fields whose NaN changes the initial state or the per-step parameters (the
            observation enters the problem through them only).
        """
        function = self.initial_function()
        layout = self.sym.layout(OBSERVATION_FIELDS)
        rng = np.random.default_rng(0)
        observation = rng.uniform(0.5, 1.5, self.sym.observation.numel())
        task = rng.uniform(0.5, 1.5, self.sym.task.numel())

        def evaluate(values: np.ndarray) -> list[np.ndarray]:
            return [np.asarray(v, dtype=float) for v in function(values, task)]

        reference = evaluate(observation)
        read = set()
        for name, where in layout.items():
            if where.stop > where.start:
                poisoned = observation.copy()
                poisoned[where] = np.nan
                if any(not np.array_equal(a, b, equal_nan=True) for a, b in zip(evaluate(poisoned), reference)):
                    read.add(name)
        return frozenset(read)

    def prediction_function(self) -> ca.Function:
        """The points one period after the observation, the model stepped once with ``control``.

        Returns
        -------
        casadi.Function
            ``(observation, task, control) -> (pixels (2N), depths (N))`` (where a point not
            visible now is taken from: the prediction of the previous step's plan).
        """
        sym = self.sym
        x0, theta = self.model.initial(sym)
        x0 = ca.SX(x0)  # the global model starts at the identity pose: a constant
        control = ca.SX.sym("control", self.nu)
        view = self.model.view(self.model.step(x0, control, theta, sym), theta, sym)
        pu, pv = normalized_to_pixel(view.x, view.y, sym.intrinsics_tuple)
        pixels = ca.vertcat(*[ca.vertcat(pu[i], pv[i]) for i in range(self.n)])
        return ca.Function("mpc_prediction", [sym.observation, sym.task, control], [pixels, view.z],
                           ["observation", "task", "control"], ["pixels", "depths"])

    def initial_function(self) -> ca.Function:
        """The augmented initial state and the model's parameters, from the observation.

        Returns
        -------
        casadi.Function
            ``(observation, task) -> (z0, theta)``, zero slacks and extension states in ``z0``.
        """
        sym = self.sym
        x0, theta = self._initial
        z0 = ca.vertcat(x0, sym.previous_control, ca.SX.zeros(self.nz - self.nx - self.nu))
        return ca.Function("mpc_initial", [sym.observation, sym.task], [z0, theta], ["observation", "task"], ["z0", "theta"])

    @property
    def model_theta(self) -> ca.SX:
        """The prediction model's parameters: the first ``n_model_theta`` entries of ``theta``."""
        return self.theta[: self.n_model_theta]

    def reference(self, stage: int) -> ca.SX:
        """The error the prediction tracks at ``stage``, :math:`e^{ref}_k = \\alpha^k e_0`.

        Parameters
        ----------
        stage : int
            :math:`k`, 0..N.

        Returns
        -------
        casadi.SX
            :math:`e^{ref}_k` (:math:`s^*_k = s^* + \\alpha^k (s_0 - s^*)` for points),
            :math:`\\alpha` the reference decay (zero: track the goal).
        """
        return self.weights[WEIGHT_ORDER.index("decay")] ** stage * self.theta[self.n_model_theta:]

    # ------------------------------------------------------------------ bounds
    def _set_bounds(self, task: ServoTask) -> None:
        """The task's numbers on the declaration's controls and standard constraints."""
        c = task.constraints
        cam = task.camera
        m = c.margin_px
        fov_lo = np.tile([m, m], self.n_visible)
        fov_hi = np.tile([cam.width - m, cam.height - m], self.n_visible)
        require(bool((fov_lo < fov_hi).all()), "constraints.margin_px", m, "leaves no image area")
        ocp = self.ocp
        ocp.set_bounds("twist", -task.control.bound, task.control.bound)
        if self.has_rate:
            ocp.set_bounds("rate", -task.control.rate, task.control.rate)
        ocp.set_bounds("fov", fov_lo, fov_hi)
        ocp.set_bounds("depth", c.z_min, math.inf)
        if self.has_workspace:
            ocp.set_bounds("workspace", *c.workspace)
        if self.has_terminal:
            ocp.set_bounds("terminal", 0.0, 0.0)
        self.model.set_bounds(ocp, task)

    def bounds(self, task: ServoTask) -> dict[str, np.ndarray]:
        """Numeric bounds of the rows and of the controls for this task.

        Parameters
        ----------
        task : ServoTask
            The task (its constraints, camera and control space).

        Returns
        -------
        dict of str to numpy.ndarray
            The lower/upper bounds of the state rows of a middle step (``path_lo``, ``path_hi``)
            and of the last step (``terminal_*``), of the rate rows (``rate_*``) and of one
            control (``w_*``).
        """
        self._set_bounds(task)
        ocp = self.ocp
        path_lo, path_hi = ocp.row_bounds(1, exclude=("rate",))
        last_lo, last_hi = ocp.row_bounds(self.horizon, exclude=("rate",))
        rate_lo, rate_hi = ocp.row_bounds(0, exclude=[n for n in ocp.names() if n != "rate"])
        w_lo, w_hi = ocp.control_bounds()
        return {"path_lo": path_lo, "path_hi": path_hi, "terminal_lo": last_lo, "terminal_hi": last_hi,
                "rate_lo": rate_lo, "rate_hi": rate_hi, "w_lo": w_lo, "w_hi": w_hi}

    # ------------------------------------------------------------------ multiple shooting
    def nlp_layout(self) -> dict[str, Any]:
        """The multiple-shooting NLP in stage order (:meth:`OptimalControlProblem.nlp`, cached).

        Rows of stage k (Fatrop's order): the dynamics rows :math:`z_{k+1} - F(z_k, w_k)`, the
        rate rows, then the state rows of :math:`z_k` (k >= 1; extensions' rows last).

        Returns
        -------
        dict
            ``x`` (variables), ``p``, ``f``, ``g`` (for ``casadi.nlpsol``), the stacked
            least-squares ``residual`` (``f`` is its squared norm plus the slack penalty),
            ``equality`` (a flag per row of ``g``: the dynamics rows), the index layouts
            ``z_index[k]``, ``w_index[k]`` of the variables (and ``z_all``, ``w_all``, all of them
            in stage order), ``shift_x``, ``shift_g``: functions that shift a vector over the
            variables or the rows by one stage (last stage repeated), for warm starts, and
            ``groups[k]``, the rows of stage k as ``"dynamics"``, ``"rate"`` and ``"path"`` (the
            rows by constraint are in ``self.ocp.nlp()["groups"]``).
        """
        if self._layout is not None:
            return self._layout
        layout = self.ocp.nlp()
        groups = []
        for k, by_name in enumerate(layout["groups"]):
            group: dict[str, np.ndarray] = {}
            if k < self.horizon:
                group["dynamics"] = by_name["dynamics"]
                group["rate"] = by_name.get("rate", np.zeros(0, dtype=np.int64))
            rest = [idx for name, idx in by_name.items() if name not in ("dynamics", "rate")]
            if k >= 1 or rest:
                group["path"] = np.concatenate(rest) if rest else np.zeros(0, dtype=np.int64)
            groups.append(group)
        self._layout = {**layout, "groups": groups}
        return self._layout

    def nlp_bounds(self, task: ServoTask, z0: np.ndarray) -> dict[str, np.ndarray]:
        """``lbx, ubx, lbg, ubg`` of :meth:`nlp_layout` for this task and initial state.

        Parameters
        ----------
        task : ServoTask
            The task.
        z0 : numpy.ndarray
            The augmented initial state (:meth:`initial_function`).

        Returns
        -------
        dict of str to numpy.ndarray
            The bounds of the variables and of the rows.
        """
        self._set_bounds(task)
        return self.ocp.nlp_bounds(z0)
