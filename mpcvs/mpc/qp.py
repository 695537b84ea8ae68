r"""QP-MPC: one quadratic programme per control period.

At each step the single-shooting problem of :class:`~mpcvs.mpc.ocp.PredictiveProblem` is
linearized at the previous plan shifted by one period by one compiled CasADi Function, which
returns the QP in OSQP's form :math:`\min \tfrac12 W^T P W + q^T W` s.t. :math:`l \le A W \le u`.
For the local model with :math:`\widehat L` frozen over the horizon (the default) the prediction
is linear and the QP is the problem itself; otherwise (the local model re-evaluating
:math:`\widehat L`, or the global model) it is one Gauss-Newton real-time iteration.

The QP is built in one of two equivalent forms (``transcription``): ``"condensed"``, over the
plan only (:meth:`~mpcvs.mpc.ocp.PredictiveProblem.condensed_qp`: small and dense), or
``"sparse"``, the predicted states kept as variables
(:meth:`~mpcvs.mpc.ocp.PredictiveProblem.sparse_qp`: larger, sparse, stage-wise), or
``"structured"``, every predicted state kept (the copy states too) so that each row involves one
stage and the next state (:mod:`mpcvs.mpc.structured_qp`: the form of a Riccati solver). ``"auto"`` (the
default) gives OSQP, a sparse solver whose cost is the factorization of its KKT matrix, the sparse
form, and the dense active-set solvers the condensed one.

``solver="auto"`` (the joint-space ``qp-mpc-joint``) chooses the back end and the form at set-up
from the problem's size, by a rule fitted to measurements (:func:`auto_solver`), records the choice
and its reason in the settings, and keeps the other back end as a spare on the same QP: a step the
chosen one fails (failure, infeasibility, iteration or time limit) is solved by the spare, reported
as the command's ``fallback`` (``"solver:<name>"``) with the first one's message.

``solver="osqp"`` (the default) keeps one OSQP workspace alive through OSQP's own interface:
the matrices keep their sparsity pattern and are updated in place, and each solve is warm-started
from the reference point. ``solver="daqp"`` keeps one DAQP workspace alive, the control bounds as
its simple bounds and each solve started from the previous active set. Any back end of qpsolvers
(``"proxsuite"``, ``"clarabel"``, ``"piqp"``, ``"quadprog"``, ... or ``"qpsolvers:osqp"``,
``"qpsolvers:daqp"``) solves the same QP, set up afresh at each step, for comparison
(:mod:`mpcvs.mpc.qp_solvers`).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..compiled import Backend, compiled
from ..controller import Observation, ServoTask, Status, require
from ..validation import (check_bool, check_choice, check_integer, check_number, check_optional_integer,
                          check_optional_positive)
from .base import PredictiveController, SolveResult, problem_function
from .models import INTERACTION_CHOICES, GlobalModel, LocalModel, PredictionModel
from .ocp import Extension
from .weights import DEFAULT_GAIN, MpcWeights
from .qp_solvers import QpLayout, make_backend
from .structured_qp import structured_qp_structure

__all__ = ["QpMpc", "qp_backends", "auto_solver", "TRANSCRIPTIONS", "AUTO_DENSE_VARIABLES"]

#: The forms of the QP (module docstring).
TRANSCRIPTIONS = ("auto", "condensed", "sparse", "structured")
#: The back ends given the sparse form by ``transcription="auto"``.
_SPARSE_SOLVERS = ("osqp",)


def _auto_transcription(solver: str, full_control_horizon: bool) -> tuple[str, str]:
    """``transcription="auto"``: the form of the QP for ``solver`` and the reason, recorded in the
    settings (module docstring; the measurements are in benchmarks/bench_mpc.py)."""
    if solver in _SPARSE_SOLVERS and full_control_horizon:
        return "sparse", f"auto: {solver} factors a sparse KKT matrix, so the sparse QP"
    if solver in _SPARSE_SOLVERS:
        return "condensed", "auto: a control horizon shorter than N has no sparse QP"
    return "condensed", (f"auto: {solver} works on dense matrices, so the smallest QP, the condensed one "
                         "(DAQP on the structured QP: 70 times slower at N = 5, benchmarks/bench_mpc.py)")


#: The largest condensed QP (``control_horizon * nw`` variables) ``solver="auto"`` gives DAQP
#: (:func:`auto_solver`).
AUTO_DENSE_VARIABLES = 100


def auto_solver(horizon: int, control_horizon: int, n_controls: int, transcription: str) -> tuple[str, str, str]:
    """``solver="auto"``: the back end, the form of the QP and the reason, recorded in the settings.

    DAQP on the condensed QP while it has at most :data:`AUTO_DENSE_VARIABLES` variables, else
    OSQP on the sparse QP (the condensed one when the control horizon is shorter than N); a form
    given explicitly keeps its solver (``"sparse"``/``"structured"``: OSQP). The condensed QP is
    dense: its evaluation and DAQP's factorizations grow as :math:`(N n_w)^2` to :math:`(N n_w)^3`,
    the sparse QP and OSQP's KKT factorization about linearly in N. Medians of the whole step and
    of the solve (ms) on the Panda eye-in-hand task (7 joints; benchmarks/bench_arm.py's setting,
    80 steps, 2 shared cores, measured in one run beside the classical joint-space step, 0.025 ms
    before and 0.028 ms after):

    ========  ======  ==========  ===================  ===================
    N         points  variables   OSQP sparse          DAQP condensed
    ========  ======  ==========  ===================  ===================
    5         4       35          0.378 (solve 0.242)  0.216 (solve 0.068)
    10        4       70          0.612 (solve 0.439)  0.336 (solve 0.140)
    10        8       70          0.868 (solve 0.576)  0.533 (solve 0.227)
    20        4       140         0.822 (solve 0.608)  1.179 (solve 0.541)
    20        8       140         1.597 (solve 1.064)  2.268 (solve 0.832)
    30        4       210         0.989 (solve 0.792)  2.501 (solve 1.430)
    ========  ======  ==========  ===================  ===================

    The number of points adds rows to both forms alike (the ratio DAQP / OSQP: 0.55 with 4 points
    and 0.61 with 8 at N = 10, 1.43 and 1.42 at N = 20); the ratio crosses 1 between 70 and 140
    variables (about 110 by a log-linear interpolation): the threshold is 100.

    Parameters
    ----------
    horizon, control_horizon : int
        N and the number of distinct controls.
    n_controls : int
        :math:`n_w`, the size of a control.
    transcription : str
        The form asked for (:data:`TRANSCRIPTIONS`).

    Returns
    -------
    solver, transcription, reason : str
    """
    variables = control_horizon * n_controls
    if transcription in ("sparse", "structured"):
        return "osqp", transcription, f"auto: the {transcription} QP is for a sparse solver, OSQP"
    if variables <= AUTO_DENSE_VARIABLES:
        return "daqp", "condensed", (f"auto: {variables} condensed variables <= {AUTO_DENSE_VARIABLES}: DAQP on the "
                                     "condensed QP is the faster (measurements in mpcvs.mpc.qp.auto_solver)")
    form = "sparse" if transcription == "auto" and control_horizon == horizon else "condensed"
    return "osqp", form, (f"auto: {variables} condensed variables > {AUTO_DENSE_VARIABLES}: OSQP on the {form} QP "
                          "is the faster (measurements in mpcvs.mpc.qp.auto_solver)")


def qp_backends() -> tuple[str, ...]:
    """The QP back ends available here: ``"osqp"`` and ``"daqp"`` (persistent workspaces) and
    qpsolvers' solvers (OSQP's and DAQP's through qpsolvers as ``"qpsolvers:<name>"``).

    Returns
    -------
    tuple of str
        The names ``solver`` of :class:`QpMpc` accepts, the persistent workspaces first.
    """
    import qpsolvers

    own = ("osqp", "daqp")
    available = qpsolvers.available_solvers
    return tuple(s for s in own if s in available) + tuple(sorted(s for s in available if s not in own)) + \
        tuple(f"qpsolvers:{s}" for s in own if s in available)


class QpMpc(PredictiveController):
    """Model predictive control on the local model, one QP per step.

    Parameters
    ----------
    model : {"local", "global"} or PredictionModel
        The prediction model. With ``"global"`` the controller is a Gauss-Newton real-time
        iteration of the global model: one condensed QP per step, linearized at the shifted plan.
    interaction : {"current", "desired", "mean"}
        Interaction matrix of the local model (:class:`~mpcvs.mpc.models.LocalModel`).
    depth : {"estimated", "desired"}
        Depths in the current interaction matrix.
    frozen : bool
        Hold :math:`\\widehat L` at its measured value over the horizon (exact QP), or
        re-evaluate it at each predicted step (the QP is then linearized at the shifted plan).
    horizon : int
        Prediction horizon N (steps of the control period).
    control_horizon : int or None
        Number of distinct twists in the plan (the last one is held); 1 holds one twist over the
        whole horizon. None means N.
    gain : float
        The convergence rate :math:`\\lambda` (1/s), with the meaning of the classical laws' gain:
        near the goal the error decays as :math:`e^{-\\lambda t}` (:class:`~mpcvs.mpc.weights.MpcWeights`).
    weights : MpcWeights or None
        Cost weights (None: the defaults, which follow ``gain``).
    solver : str
        ``"osqp"``, ``"daqp"`` (persistent workspaces), a qpsolvers back end, or ``"auto"``: chosen
        at set-up by :func:`auto_solver`, the other of OSQP and DAQP solving the steps the chosen
        one fails (module docstring).
    transcription : {"auto", "condensed", "sparse", "structured"}
        The form of the QP (module docstring); ``"sparse"`` and ``"structured"`` need the full
        control horizon.
    tolerance : float
        Absolute and relative tolerance of OSQP. The default 1e-6 is what the sparse form needs
        for the plan the condensed form gives at 1e-5 (its residuals are relative to the larger
        norms of the dynamics rows and their multipliers): on the Panda task, whose arm's
        self-motion costs only the 1e-6 joint-speed regularization, the closed-loop joints stay
        within 0.25 rad of the exact QPs' (active-set) path at 1e-6, and drift 1.2 rad from it at
        1e-5 (0.3 rad for the condensed form at 1e-5).
    max_iterations : int
        Iteration limit of OSQP.
    polishing : bool
        Let OSQP polish its solution (an active-set refinement: more accurate, slower).
    time_limit : float or None
        Time limit of a solve (s), for the solvers that take one.
    iterations : int
        Gauss-Newton SQP iterations per step for a nonlinear prediction (the global model, the
        local model re-evaluating :math:`\\widehat L`): 1 is the real-time iteration; more
        relinearize at the last QP's plan until the plan moves by less than ``step_tolerance``
        (full steps from the shifted plan, no line search). The frozen local model is linear, so
        one QP solves it.
    step_tolerance : float
        The SQP stops when no control of the plan moves by more than this.
    backend : {"auto", "c", "casadi"}
        Evaluation of the QP-building Function.
    features : Task, FeatureSet, str, list of them, or None
        What to servo; None servoes the scenario's task (image points unless it names others).
    extensions : sequence of callable
        User terms ``(OptimalControlProblem) -> None`` added to the declared problem
        (:mod:`mpcvs.mpc.ocp`).
    name : str or None
        Name in tables and figures (default ``"qp-mpc"`` or ``"qp-mpc-<solver>"``).
    """

    def __init__(self, *, model: str | PredictionModel = "local", interaction: str = "current",
                 depth: str = "estimated", frozen: bool = True, horizon: int = 10,
                 control_horizon: int | None = None, gain: float = DEFAULT_GAIN, weights: MpcWeights | None = None,
                 solver: str = "osqp", transcription: str = "auto", tolerance: float = 1e-6, max_iterations: int = 4000,
                 polishing: bool = False, time_limit: float | None = None, iterations: int = 1,
                 step_tolerance: float = 1e-4, backend: Backend = "auto",
                 features: Any = None, extensions: Sequence[Extension] = (), name: str | None = None):
        check_choice("solver", solver, ("auto", *qp_backends()))
        check_choice("transcription", transcription, TRANSCRIPTIONS)
        check_integer("horizon", horizon, minimum=1)
        check_optional_integer("control_horizon", control_horizon, minimum=1, maximum=horizon)
        check_number("tolerance", tolerance, positive=True)
        check_integer("max_iterations", max_iterations, minimum=1)
        check_bool("polishing", polishing)
        check_bool("frozen", frozen)
        check_optional_positive("time_limit", time_limit)
        check_integer("iterations", iterations, minimum=1)
        check_number("step_tolerance", step_tolerance, positive=True)
        check_choice("interaction", interaction, INTERACTION_CHOICES)
        check_choice("depth", depth, ("estimated", "desired"))
        if not isinstance(model, PredictionModel):  # a name
            check_choice("model", model, ("local", "global"))
            model = LocalModel(interaction, depth, frozen) if model == "local" else GlobalModel()
        default_name = "qp-mpc" + ("" if model.kind == "local" else f"-{model.kind}") + \
            ("" if solver in ("osqp", "auto") else f"-{solver.replace('qpsolvers:', '')}")
        super().__init__(model=model, horizon=horizon, weights=weights, gain=gain, backend=backend, name=name or default_name,
                         features=features, extensions=extensions)
        self.control_horizon = control_horizon or horizon
        #: The solver asked for, and the one used (``"auto"``: resolved at set-up, with its reason).
        self.solver_choice = self.solver = solver
        self.solver_reason = "given"
        self.transcription_reason = "given"
        self._transcription_choice = transcription
        if solver == "auto":
            self.solver_reason = "auto: chosen at set-up from the problem's size (auto_solver)"
        elif transcription == "auto":
            transcription, self.transcription_reason = _auto_transcription(solver, self.control_horizon == horizon)
        require(transcription in ("condensed", "auto") or self.control_horizon == horizon, "transcription", transcription,
                f"the {transcription} QP has a control per step: control_horizon must be the horizon ({horizon})")
        self.transcription = transcription
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        self.polishing = bool(polishing)
        self.time_limit = time_limit
        linear = isinstance(model, LocalModel) and model.frozen
        self.iterations = 1 if linear else iterations
        self.step_tolerance = step_tolerance

    def _setup(self, task: ServoTask) -> None:
        p = self.problem
        m = self.control_horizon
        if self.solver_choice == "auto":
            self.solver, self.transcription, self.solver_reason = auto_solver(
                self.horizon, m, p.nw, self._transcription_choice)
            self.transcription_reason = self.solver_reason
        if self.transcription == "sparse":
            qp = compiled(problem_function, self._structure, "sparse_qp", backend=self.backend, sparse_outputs=True)
            lower, upper = p.sparse_qp_row_bounds(task)
            self._plan_index = p.sparse_qp_plan_index()
        elif self.transcription == "structured":
            qp = compiled(problem_function, self._structure, "structured_qp", backend=self.backend,
                          sparse_outputs=True)
            lower, upper = p.structured_qp_row_bounds(task)
            self._plan_index = structured_qp_structure(p.ocp)["plan"]
        else:
            qp = compiled(problem_function, self._structure, "condensed_qp", m, backend=self.backend,
                          sparse_outputs=True)
            lower, upper = p.qp_row_bounds(task, m)
            self._plan_index = np.arange(m * p.nw)
        qp.set("task", self.task_params)
        qp.set("weights", self.weight_vector)
        self._qp = qp
        # the last rows of A bound the controls of the plan
        self._layout = QpLayout(qp.output_sparsity("P"), qp.output_sparsity("A"), lower, upper, self._plan_index)
        options = dict(tolerance=self.tolerance, max_iterations=self.max_iterations, polishing=self.polishing,
                       time_limit=self.time_limit)
        self._backend = make_backend(self.solver, self._layout, **options)
        #: The spare back end of solver="auto" (module docstring), on the same QP.
        self.spare_solver = None if self.solver_choice != "auto" else ("osqp" if self.solver == "daqp" else "daqp")
        self._spare = None if self.spare_solver is None else make_backend(self.spare_solver, self._layout, **options)
        # the Function's buffers, read and written in place at every step
        self._observation_in, self._plan_in = qp.input("observation"), qp.input("plan")
        self._outputs = [qp.output(name) for name in ("P", "q", "A", "offset")]
        self._point_out = None if self.transcription == "condensed" else qp.output("point")
        self._row_lower, self._row_upper = np.empty_like(lower), np.empty_like(upper)

    # -- solving ----------------------------------------------------------------------------
    def _matrices(self, observation_vec: np.ndarray, reference: np.ndarray) -> list[np.ndarray]:
        """``(P, q, A, offset, point)``: the nonzeros of the QP linearized at the plan
        ``reference`` and the reference in the QP's variables (one compiled call)."""
        self._observation_in[:] = observation_vec
        self._plan_in[:] = reference.ravel()
        self._qp.evaluate()
        return [*self._outputs, reference.ravel() if self._point_out is None else self._point_out]

    def _solve(self, observation_vec: np.ndarray, observation: Observation) -> SolveResult:
        p = self.problem
        m = self.control_horizon
        reference = self.shifted_plan()[:m]
        total_iterations, total_time, status, message, fallback = 0, 0.0, Status.OK, "", ""
        layout = self._layout
        for iteration in range(1, self.iterations + 1):
            p_nz, q, a_nz, offset, point = self._matrices(observation_vec, reference)
            lower = np.subtract(layout.lower, offset, out=self._row_lower)
            upper = np.subtract(layout.upper, offset, out=self._row_upper)
            outcome = self._backend.solve(p_nz, q, a_nz, lower, upper, point)
            total_iterations += outcome.iterations or 1
            total_time += outcome.solve_time
            status, message = outcome.status, outcome.message
            if outcome.x is None and self._spare is not None:  # solver="auto": the spare solves this QP
                spare = self._spare.solve(p_nz, q, a_nz, lower, upper, point)
                total_iterations += spare.iterations or 1
                total_time += spare.solve_time
                status = spare.status
                message = f"{message}; {self.spare_solver}: " + ("solved" if spare.x is not None else spare.message)
                fallback = f"solver:{self.spare_solver}"
                outcome = spare
            if outcome.x is None:
                return SolveResult(None, status, total_iterations, total_time, message)
            x = outcome.x[self._plan_index].reshape(m, p.nw)
            moved = 0.0 if iteration == self.iterations else float(np.abs(x - reference).max())
            reference = x
            if moved < self.step_tolerance:
                break
        plan = reference if m == p.horizon else reference[np.minimum(np.arange(p.horizon), m - 1)]
        return SolveResult(plan, status, total_iterations, total_time, message, fallback)

    def settings(self) -> dict[str, Any]:
        return {**super().settings(), "controller": "QpMpc", "control_horizon": self.control_horizon,
                "solver": self.solver, "solver_choice": self.solver_choice, "solver_reason": self.solver_reason,
                "spare_solver": getattr(self, "spare_solver", None), "transcription": self.transcription,
                "transcription_reason": self.transcription_reason, "tolerance": self.tolerance,
                "max_iterations": self.max_iterations,
                "polishing": self.polishing, "time_limit": self.time_limit, "iterations": self.iterations,
                "step_tolerance": self.step_tolerance}
