r"""The optimal control problem shared by every predictive controller.

Given a prediction model (:mod:`mpcvs.mpc.models`), a horizon :math:`N` and the task's
:class:`~mpcvs.constraints.Constraints`, :class:`PredictiveProblem` declares once, in CasADi,

.. math::
    \min_{u_0..u_{N-1}} \sum_{k=1}^{N-1} q\,\|s_k - s^*\|^2 + q_N \|s_N - s^*\|^2
      + \sum_{k=0}^{N-1} \big(r_v\|v_k\|^2 + r_\omega\|\omega_k\|^2 + r_\Delta\|u_k - u_{k-1}\|^2\big)
      + \rho \sum_{k=1}^{N} \mathbf 1^T\sigma_k

subject to the model, :math:`|u_k| \le \bar u`, :math:`|u_k - u_{k-1}| \le \overline{\Delta u}`
and, at every predicted step :math:`k = 1..N`, the state constraints: each feature inside the image
shrunk by the margin (pixels, through the controller's camera), each depth :math:`Z \ge z_{min}`,
the camera position in the workspace box, and optionally :math:`s_N = s^*`. A soft state
constraint gets one slack :math:`\sigma \ge 0` per group and step (shared by the rows of the group:
an :math:`\ell_\infty` relaxation within the group, an exact :math:`\ell_1` penalty across steps;
a small quadratic term :math:`10^{-4}\sigma^2` keeps the Hessian positive definite for active-set
QP solvers).

The problem is declared once through :class:`~mpcvs.mpc.declaration.OptimalControlProblem`
(states ``"x"`` (the model's) and ``"previous_twist"``, control ``"twist"``, parameters ``"task"``,
``"theta"``, ``"weights"``, outputs ``"features"``, ``"pixels"``, ``"depths"``, ``"position"``,
residuals ``"feature_error"``, ``"linear_speed"``, ``"angular_speed"``, ``"twist_change"``,
constraints ``"rate"``, ``"fov"``, ``"depth"``, ``"workspace"``, ``"terminal"``), and every
transcription is derived from that declaration. To keep every constraint stage-wise (what Fatrop's
structure detection needs), the model state is augmented to :math:`z_k = (x_k, u_{k-1}, \sigma_k)`
and the control to :math:`w_k = (u_k, \sigma_{k+1})`: the previous twist and the slacks are states
driven by the control. Two transcriptions follow:

* :meth:`PredictiveProblem.nlp_layout` -- multiple shooting, variables in stage order
  :math:`(z_0, w_0, z_1, \dots, z_N)`, the initial state fixed by its bounds, dynamics rows
  :math:`z_{k+1} - F(z_k, w_k) = 0`; solved by IPOPT, Fatrop or SQP (:mod:`mpcvs.mpc.nmpc`);
* :meth:`PredictiveProblem.condensed_qp` -- single shooting over the controls, linearized at a
  reference plan (Gauss-Newton Hessian of the least-squares cost, linearized constraints): the QP
  of :mod:`mpcvs.mpc.qp`, exact for the linear (desired-L) local model.

Users add terms without editing mpcvs through ``extensions``: callables that receive the
declaration after the standard terms, e.g. a floor under the predicted camera::

    def floor(ocp):
        ocp.add_constraint("floor", ocp["position"][2], stages="states", lower=0.2)

    problem = PredictiveProblem(model, 4, 10, constraints, extensions=[floor])
"""

from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..camera import normalized_to_pixel
from ..constraints import Constraints
from ..controller import ServoTask, require
from ..errors import ConfigurationError
from ..features.points import stack_points
from .declaration import SLACK_QUADRATIC, OptimalControlProblem
from .models import ModelSymbols, PredictionModel

__all__ = ["SLACK_QUADRATIC", "Extension", "MpcWeights", "PredictiveProblem"]

#: A user term: called with the declaration after the standard terms (module docstring).
Extension = Callable[[OptimalControlProblem], None]


@dataclass(frozen=True)
class MpcWeights:
    """Cost weights (module docstring); features are in normalized coordinates.

    Parameters
    ----------
    feature : float
        :math:`q`, on :math:`\\|s_k - s^*\\|^2` at the predicted steps 1..N-1.
    terminal : float
        :math:`q_N`, on the last predicted step.
    linear, angular : float
        :math:`r_v`, :math:`r_\\omega` on the squared twist components.
    rate : float
        :math:`r_\\Delta` on the squared change of the twist between periods.
    slack : float
        :math:`\\rho`, the exact-penalty weight of the soft constraints' slacks.
    reference_gain : float or None
        :math:`\\lambda_r` (1/s): track the exponential reference
        :math:`s^*_k = s^* + e^{-\\lambda_r k \\Delta t}(s_0 - s^*)` instead of :math:`s^*`
        (with N = 1 and small input weights the controller is then IBVS with gain
        :math:`\\lambda_r`); None tracks :math:`s^*` at every step.
    """

    feature: float = 1.0
    terminal: float = 10.0
    linear: float = 1e-2
    angular: float = 1e-2
    rate: float = 1e-1
    slack: float = 1e3
    reference_gain: float | None = None

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if name == "reference_gain" and value is None:
                continue
            require(isinstance(value, (int, float)) and value >= 0 and math.isfinite(value),
                    f"weights.{name}", value, "must be a finite number >= 0")
        require(self.linear > 0 and self.angular > 0, "weights.linear/angular", (self.linear, self.angular),
                "must be > 0 (they keep the problem strictly convex)")

    def vector(self, dt: float) -> np.ndarray:
        """The weight parameters of the problem; the last is the per-step reference decay."""
        decay = 0.0 if self.reference_gain is None else math.exp(-self.reference_gain * dt)
        return np.array([self.feature, self.terminal, self.linear, self.angular, self.rate, self.slack, decay])



def extension_key(extension: Any) -> tuple:
    """What identifies an extension in :meth:`PredictiveProblem.structure_key`.

    A function is identified by its module, qualified name, code object (two lambdas of one
    scope differ), defaults and the values its closure captured; a ``functools.partial`` by its
    function and arguments; a bound method by its function and its (hashable) object; any other
    callable object by its type and itself (make it hashable by value, e.g. a frozen dataclass
    with ``__call__``). Module globals an extension reads are not part of the key. Raises
    :class:`~mpcvs.errors.ConfigurationError` if the callable or what it captured is unhashable.
    """
    if not callable(extension):
        raise ConfigurationError(f"extensions: {extension!r} is not callable")
    if isinstance(extension, functools.partial):
        key: tuple = ("partial", extension_key(extension.func), extension.args,
                      tuple(sorted(extension.keywords.items())))
    elif inspect.ismethod(extension):
        key = ("method", extension_key(extension.__func__), extension.__self__)
    elif inspect.isfunction(extension):
        cells = []
        for cell in extension.__closure__ or ():
            try:
                cells.append(cell.cell_contents)
            except ValueError:  # an empty cell
                cells.append(None)
        key = ("function", extension.__module__, extension.__qualname__, extension.__code__,
               extension.__defaults__, tuple(sorted((extension.__kwdefaults__ or {}).items())), tuple(cells))
    else:
        key = ("object", type(extension).__module__, type(extension).__qualname__, extension)
    try:
        hash(key)
    except TypeError:
        raise ConfigurationError(f"extensions: {extension!r} captures unhashable values (closure, defaults, "
                                 "arguments or the object itself); capture numbers or tuples, or pass a "
                                 "hashable callable object") from None
    return key


class PredictiveProblem:
    """Declaration, transcriptions and bounds of the predictive visual servoing OCP.

    Parameters
    ----------
    model : PredictionModel
    n_points : int
    horizon : int
        :math:`N` (>= 1).
    constraints : Constraints
        Which state constraints exist (workspace, terminal, rate) and which are soft; the numbers
        themselves enter through :meth:`bounds`.
    extensions : sequence of callables ``(OptimalControlProblem) -> None``
        User terms, called in order after the standard declaration (module docstring). They see
        the outputs ``"pixels"`` (u, v per point), ``"depths"``, ``"features"`` (normalized
        x, y per point), ``"position"`` (camera, world frame), the control ``"twist"``, the state
        ``"previous_twist"`` and the parameters ``"task"``, ``"theta"``, ``"weights"``; the
        constraints they add need bounds (``lower``/``upper`` or ``set_bounds``). States they add
        start at zero.

    Attributes
    ----------
    ocp : OptimalControlProblem
        The declaration every transcription is derived from.
    """

    def __init__(self, model: PredictionModel, n_points: int, horizon: int, constraints: Constraints,
                 extensions: Sequence[Extension] = ()):
        require(isinstance(horizon, int) and horizon >= 1, "horizon", horizon, "must be an integer >= 1")
        self.model = model
        self.n = n_points
        self.horizon = horizon
        self.extensions = tuple(extensions)
        self._key = self.structure_key(model, n_points, horizon, constraints, self.extensions)
        self.has_rate, self.has_workspace, self.has_terminal, soft = self._key[3:7]

        sym = ModelSymbols.create(n_points)
        self.sym = sym
        x0, model_theta = model.initial(sym)
        # per-step parameters: the model's, then the measured features s_0 (for the reference)
        theta = ca.vertcat(model_theta, sym.measured_features())
        self.nx, self.ntheta = x0.numel(), theta.numel()
        self.n_model_theta = model_theta.numel()
        self._initial = (x0, theta)
        self.ocp = ocp = OptimalControlProblem(horizon)
        x = ocp.state("x", self.nx)
        u = ocp.control("twist", 6)
        previous = ocp.previous("twist", "previous_twist")
        ocp.parameter("task", symbol=sym.task)
        self.theta = ocp.parameter("theta", self.ntheta)
        self.weights = ocp.parameter("weights", 7)
        ocp.set_next("x", model.step(x, u, self.model_theta, sym))
        xs, ys, depths, s = self._features(x)
        pu, pv = normalized_to_pixel(xs, ys, sym.intrinsics_tuple)
        ocp.output("features", s)
        ocp.output("pixels", ca.vertcat(*[ca.vertcat(pu[i], pv[i]) for i in range(n_points)]))
        ocp.output("depths", depths)
        ocp.output("position", model.position(x, self.model_theta, sym))

        wt = ca.sqrt(self.weights)
        ocp.add_residual("feature_error", lambda k: (wt[0] if k < horizon else wt[1]) * (s - self.reference(k)),
                         stages="states")
        ocp.add_residual("linear_speed", wt[2] * u[:3], stages="controls")
        ocp.add_residual("angular_speed", wt[3] * u[3:], stages="controls")
        ocp.add_residual("twist_change", wt[4] * (u - previous), stages="controls")
        if self.has_rate:
            ocp.add_constraint("rate", u - previous, stages="controls")
        state_rows = {"fov": ocp["pixels"], "depth": depths, "workspace": ocp["position"],
                      "terminal": s - sym.desired_features()}
        for name in ["fov", "depth"] + (["workspace"] if self.has_workspace else []) + \
                (["terminal"] if self.has_terminal else []):
            ocp.add_constraint(name, state_rows[name], stages="terminal" if name == "terminal" else "states",
                               soft=name in soft, penalty=self.weights[5])
        for extension in self.extensions:
            extension(ocp)
        self.soft = ocp.soft
        self.z, self.w, self.p = ocp.z, ocp.w, ocp.p
        self.nz, self.nw, self.np = self.z.numel(), self.w.numel(), self.p.numel()
        self.nsig = len(self.soft)
        self._layout: dict[str, Any] | None = None

    # ------------------------------------------------------------------ declaration
    @staticmethod
    def structure_key(model: PredictionModel, n_points: int, horizon: int, constraints: Constraints,
                      extensions: Sequence[Extension] = ()) -> tuple:
        """What the symbolic problem depends on: equal keys give identical problems (extensions
        by :func:`extension_key`; without any the key is that of the standard problem)."""
        has_rate = bool(np.isfinite(constraints.twist_change_bound).any())
        groups = ["fov", "depth"] + (["workspace"] if constraints.has_workspace else []) + \
            (["terminal"] if constraints.terminal else [])
        soft = tuple(g for g in groups if constraints.is_soft(g))
        key = (model.key(), n_points, horizon, has_rate, constraints.has_workspace, constraints.terminal, soft)
        if extensions:
            key += (("extensions", tuple(extension_key(e) for e in extensions)),)
        return key

    def key(self) -> tuple:
        """:meth:`structure_key` of this problem."""
        return self._key

    def split_state(self, z: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """``(x, previous twist, the rest: extension states and slacks)`` of an augmented state."""
        return z[: self.nx], z[self.nx: self.nx + 6], z[self.nx + 6:]

    def initial_function(self) -> ca.Function:
        """``(observation, task) -> (z0, theta)``: the augmented initial state (zero slacks and
        extension states)."""
        sym = self.sym
        x0, theta = self._initial
        z0 = ca.vertcat(x0, sym.previous_twist, ca.SX.zeros(self.nz - self.nx - 6))
        return ca.Function("mpc_initial", [sym.observation, sym.task], [z0, theta], ["observation", "task"], ["z0", "theta"])

    @property
    def model_theta(self) -> ca.SX:
        return self.theta[: self.n_model_theta]

    def reference(self, stage: int) -> ca.SX:
        """:math:`s^*_k = s^* + \\alpha^k (s_0 - s^*)`, :math:`\\alpha` the reference decay."""
        s_star = self.sym.desired_features()
        s_start = self.theta[self.n_model_theta:]
        return s_star + self.weights[6] ** stage * (s_start - s_star)

    def _features(self, z: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """``(x, y, Z, s)`` predicted from an augmented state (or its model part)."""
        x = z[: self.nx]
        xs, ys, depths = self.model.view(x, self.model_theta, self.sym)
        return xs, ys, depths, stack_points(xs, ys)

    # ------------------------------------------------------------------ bounds
    def _set_bounds(self, task: ServoTask) -> None:
        """The task's numbers on the declaration's controls and standard constraints."""
        c = task.constraints
        cam = task.camera
        m = c.margin_px
        fov_lo = np.tile([m, m], self.n)
        fov_hi = np.tile([cam.width - m, cam.height - m], self.n)
        require(bool((fov_lo < fov_hi).all()), "constraints.margin_px", m, "leaves no image area")
        ocp = self.ocp
        ocp.set_bounds("twist", -c.twist_bound, c.twist_bound)
        if self.has_rate:
            ocp.set_bounds("rate", -c.twist_change_bound, c.twist_change_bound)
        ocp.set_bounds("fov", fov_lo, fov_hi)
        ocp.set_bounds("depth", c.z_min, math.inf)
        if self.has_workspace:
            ocp.set_bounds("workspace", *c.workspace)
        if self.has_terminal:
            ocp.set_bounds("terminal", 0.0, 0.0)

    def bounds(self, task: ServoTask) -> dict[str, np.ndarray]:
        """Numeric bounds of the rows and of the controls for this task.

        Returns the lower/upper bounds of the state rows of a middle step (``path_*``) and of the
        last step (``terminal_*``), of the rate rows (``rate_*``) and of one control (``w_*``).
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

        Returns a dict with ``x`` (variables), ``p``, ``f``, ``g`` (for ``casadi.nlpsol``), the
        stacked least-squares ``residual`` (``f`` is its squared norm plus the slack penalty),
        ``equality`` (a flag per row of ``g``: the dynamics rows), the index layouts
        ``z_index[k]``, ``w_index[k]`` of the variables (and ``z_all``, ``w_all``, all of them in
        stage order), and ``shift_x``, ``shift_g``: functions
        that shift a vector over the variables or the rows by one stage (last stage repeated),
        for warm starts. Rows of stage k (Fatrop's order): the dynamics rows
        :math:`z_{k+1} - F(z_k, w_k)`, the rate rows, then the state rows of :math:`z_k`
        (k >= 1; extensions' rows last); ``groups[k]`` names them ``"dynamics"``, ``"rate"`` and
        ``"path"`` (the rows by constraint are in ``self.ocp.nlp()["groups"]``).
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
        """``lbx, ubx, lbg, ubg`` of :meth:`nlp_layout` for this task and initial state."""
        self._set_bounds(task)
        return self.ocp.nlp_bounds(z0)

    # ------------------------------------------------------------------ single shooting
    def rollout_function(self) -> ca.Function:
        """``(z0, plan (N controls), p) -> states (nz x (N+1))``, for warm starts."""
        return self.ocp.rollout_function("mpc_rollout")

    def condensed_qp(self, control_horizon: int | None = None) -> ca.Function:
        """The QP of the single-shooting problem linearized at a reference plan ``W_ref``.

        ``(observation, plan_ref, task, weights) -> (P, q, A, offset, z0, theta)`` for
        :math:`\\min \\tfrac12 W^T P W + q^T W` s.t. :math:`l \\le A W \\le u` in OSQP's form:
        ``P`` is the upper triangle of :math:`2 J_r^T J_r` (Gauss-Newton), ``q`` the matching
        gradient, ``A`` stacks the linearized constraint rows and the identity (the bounds of the
        controls), and ``offset = g(W_ref) - J W_ref`` is what the caller subtracts from the row
        bounds of :meth:`qp_row_bounds` (:meth:`OptimalControlProblem.condensed_qp`, from the
        observation). On the identity rows the offset is :math:`-W_{ref}` (kept from the original
        implementation, see the code): there the bounds limit :math:`W - W_{ref}`.
        """
        m = control_horizon or self.horizon
        require(1 <= m <= self.horizon, "control_horizon", m, f"must be in 1..{self.horizon}")
        sym = self.sym
        z0, theta = self.initial_function()(sym.observation, sym.task)
        plan, (p_upper, grad, a, offset) = self.ocp.condensed_qp_expressions(
            z0, ca.vertcat(sym.task, theta, self.weights), m)
        # LEGACY: -W_ref on the identity rows, as this method always returned (QP-MPC and its
        # closed-loop tests are calibrated with it); the controls' bounds then limit the step
        # W - W_ref, not W. Delete this line to bound the plan (OptimalControlProblem does).
        offset = offset - ca.vertcat(ca.SX.zeros(offset.numel() - plan.numel()), plan)
        # only P and A keep their sparsity (OSQP's pattern); the vectors are dense
        return ca.Function("mpc_condensed_qp", [sym.observation, plan, sym.task, self.weights],
                           [p_upper, ca.densify(grad), a, ca.densify(offset), ca.densify(z0), ca.densify(theta)],
                           ["observation", "plan", "task", "weights"], ["P", "q", "A", "offset", "z0", "theta"])

    def qp_row_bounds(self, task: ServoTask, control_horizon: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the rows of :meth:`condensed_qp` (before the offset),
        the bounds of the controls last."""
        self._set_bounds(task)
        return self.ocp.qp_row_bounds(control_horizon)
