r"""Nonlinear MPC: the multiple-shooting problem solved through CasADi's ``nlpsol``.

The NLP of :meth:`~mpcvs.mpc.ocp.PredictiveProblem.nlp` (variables in stage order, initial state
fixed by its bounds, dynamics rows :math:`z_{k+1} - F(z_k, w_k) = 0`) is handed once, at set-up, to

* ``solver="ipopt"``: IPOPT, warm-started from the previous primal and dual solution shifted by
  one period;
* ``solver="fatrop"``: Fatrop, CasADi's structure-exploiting interior-point solver, with automatic
  structure detection (the ``equality`` flags mark the dynamics rows).

The real-time iteration is :class:`~mpcvs.mpc.qp.QpMpc` on the global model: one condensed
Gauss-Newton QP per period (``iterations`` of them to converge, the ``nmpc-sqp`` controller). It
replaced CasADi's ``sqpmethod`` limited to one iteration, whose overhead on this problem (2.5 ms
per step on the target machine against 0.5 ms for the condensed QP) was far from what one QP of
this size costs.

``codegen=True`` generates C for the functions the solver evaluates (``generate_dependencies``),
compiles them once per problem structure into the cache folder (:mod:`mpcvs.compiled`) and loads
the solver from the library: the first set-up of a structure takes seconds, later ones none. The first step starts
from the classical PBVS twist held over the horizon (``initial_guess="pbvs"``), which breaks the
symmetry of configurations such as the pi rotation about the optical axis where a zero initial
guess is a saddle point of the cost; ``"zero"`` starts from rest.
"""

from __future__ import annotations

import time
import warnings
from typing import Any, Sequence

import casadi as ca
import numpy as np

from ..compiled import Backend, compile_library, compiled, fingerprint, generated_source
from ..controller import Observation, ServoTask, Status
from ..errors import CompilationError
from ..laws.joint_space import JointSpaceLaw
from ..laws.pbvs import PBVS
from ..validation import check_bool, check_choice, check_integer, check_number, check_optional_positive
from .base import PredictiveController, SolveResult, problem_for, problem_function
from .models import GlobalModel, LocalModel, PredictionModel
from .ocp import Extension, PredictiveProblem, ProblemStructure
from .weights import DEFAULT_GAIN, MpcWeights

__all__ = ["Nmpc", "NLP_SOLVERS"]

NLP_SOLVERS = ("ipopt", "fatrop")

_IPOPT_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_INFEASIBLE = ("Infeasible_Problem_Detected", "Restoration_Failed")
_TIMEOUT = ("Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded")


def _solver_options(solver: str, equality: list[bool], max_iterations: int, tolerance: float,
                    time_limit: float | None) -> tuple[str, dict[str, Any]]:
    common: dict[str, Any] = {"print_time": False, "error_on_fail": False}
    if solver == "ipopt":
        opts = {"print_level": 0, "sb": "yes", "max_iter": max_iterations, "tol": tolerance,
                "acceptable_tol": 10 * tolerance, "warm_start_init_point": "yes",
                "warm_start_bound_push": 1e-8, "warm_start_mult_bound_push": 1e-8,
                "warm_start_slack_bound_push": 1e-8, "mu_init": 1e-3}
        if time_limit is not None:
            opts["max_wall_time"] = time_limit
        return "ipopt", {**common, "ipopt": opts}
    opts = {"print_level": 0, "max_iter": max_iterations, "tol": tolerance, "mu_init": 1e-4, "bound_push": 1e-8}
    return "fatrop", {**common, "structure_detection": "auto", "equality": equality, "fatrop": opts}


_SOLVERS: dict[Any, ca.Function] = {}
#: The compiled libraries of the solvers built with generated code, by the same key.
_LIBRARIES: dict[Any, str] = {}


def nlp_solver(structure: ProblemStructure, solver: str, max_iterations: int, tolerance: float,
               time_limit: float | None, codegen: bool) -> ca.Function:
    """The ``nlpsol`` of the problem of ``structure`` with these options, built once per process
    and keyed by the fingerprint of all the arguments. IPOPT is given its whole warm start at every
    call (primal and dual guesses, bounds, parameters), so one Function serves every controller.
    Fatrop keeps state of its own between the calls of one Function (measured: after the runs of
    every controller on random visibility masks in tests/test_lost_features.py, a shared Fatrop
    solver let nmpc-fatrop:gain=3 leave the image of tight-margin-active, where a fresh one
    converges), so each call of this function gives a new Fatrop Function (its generated code is
    compiled once, in the cache folder). With ``codegen`` the functions the
    solver evaluates are generated as C (in memory, not in the working directory), one translation
    unit per function compiled in parallel at ``-Og`` (measured on the reference problem: ``-O0``
    compiles 25 % faster but makes Fatrop's step 40 % slower) and linked once into the cache folder,
    and loaded from there; if that fails the solver evaluates them through CasADi, with a warning."""
    key = fingerprint((structure, solver, max_iterations, tolerance, time_limit, codegen))
    shared = solver != "fatrop"
    if shared and key in _SOLVERS:
        return _SOLVERS[key]
    layout = problem_for(structure).nlp_layout()
    plugin, options = _solver_options(solver, layout["equality"], max_iterations, tolerance, time_limit)
    name = f"mpcvs_{solver}"
    nlp = {k: layout[k] for k in ("x", "p", "f", "g")}
    if key in _LIBRARIES:  # an unshared solver whose generated code is compiled already
        return ca.nlpsol(name, plugin, _LIBRARIES[key], options)
    built = ca.nlpsol(name, plugin, nlp, options)
    if codegen:
        try:
            # what generate_dependencies writes: the NLP oracle and the functions derived from it
            dependencies = [built.oracle()] + [built.get_function(f) for f in built.get_function()]
            sources = [generated_source([f], name=f"mpcvs_nlp_{i}") for i, f in enumerate(dependencies)]
            library = compile_library(sources, f"nlp_{solver}", "-Og")  # one object per function, in parallel
            built = ca.nlpsol(name, plugin, str(library), options)
            _LIBRARIES[key] = str(library)
        except (OSError, RuntimeError, CompilationError) as exc:
            warnings.warn(f"mpcvs: {name}: solving without generated code ({exc})", RuntimeWarning, stacklevel=3)
    if shared:
        _SOLVERS[key] = built
    return built


class Nmpc(PredictiveController):
    """Nonlinear model predictive control through ``nlpsol`` (module docstring).

    Parameters
    ----------
    model : {"global", "local"} or PredictionModel
        The prediction model; ``"global"`` is :class:`~mpcvs.mpc.models.GlobalModel` from the
        estimated points, ``"local"`` the local model with :math:`\\widehat L` re-evaluated along
        the prediction (``LocalModel(frozen=False)``).
    solver : {"ipopt", "fatrop"}
        The NLP solver (module docstring).
    horizon : int
        Prediction horizon N.
    gain : float
        The convergence rate :math:`\\lambda` (1/s), with the meaning of the classical laws' gain:
        near the goal the error decays as :math:`e^{-\\lambda t}` (:class:`~mpcvs.mpc.weights.MpcWeights`).
    weights : MpcWeights or None
        Cost weights (None: the defaults, which follow ``gain``).
    max_iterations : int
        Iteration limit of IPOPT / Fatrop.
    tolerance : float
        Convergence tolerance of IPOPT / Fatrop.
    time_limit : float or None
        Wall-time limit of an IPOPT solve (s).
    codegen : bool
        Evaluate the NLP's functions by generated, compiled C (module docstring).
    initial_guess : {"pbvs", "zero"}
        Plan of the first solve (module docstring).
    backend : {"auto", "c", "casadi"}
        Evaluation of the small helper Functions (initial state, rollout).
    features : Task, FeatureSet, str, list of them, or None
        What to servo; None servoes the scenario's task (image points unless it names others).
    extensions : sequence of callable
        User terms ``(OptimalControlProblem) -> None`` added to the declared problem
        (:mod:`mpcvs.mpc.ocp`).
    name : str or None
        Name in tables and figures (default ``"nmpc-<solver>"``).
    """

    def __init__(self, *, model: str | PredictionModel = "global", solver: str = "ipopt", horizon: int = 10,
                 gain: float = DEFAULT_GAIN, weights: MpcWeights | None = None, max_iterations: int = 100,
                 tolerance: float = 1e-6, time_limit: float | None = None, codegen: bool = False,
                 initial_guess: str = "pbvs", backend: Backend = "auto",
                 features: Any = None, extensions: Sequence[Extension] = (), name: str | None = None):
        check_choice("solver", solver, NLP_SOLVERS)
        check_integer("max_iterations", max_iterations, minimum=1)
        check_number("tolerance", tolerance, positive=True)
        check_optional_positive("time_limit", time_limit)
        check_bool("codegen", codegen)
        check_choice("initial_guess", initial_guess, ("pbvs", "zero"))
        if not isinstance(model, PredictionModel):  # a name
            check_choice("model", model, ("global", "local"))
            model = GlobalModel() if model == "global" else LocalModel(frozen=False)
        super().__init__(model=model, horizon=horizon, weights=weights, gain=gain, backend=backend,
                         name=name or f"nmpc-{solver}" + ("" if model.kind == "global" else f"-{model.kind}"),
                         features=features, extensions=extensions)
        self.solver = solver
        self.max_iterations = max_iterations
        self.tolerance = tolerance
        self.time_limit = time_limit
        self.codegen = codegen
        self.initial_guess = initial_guess

    def needs(self, task: ServoTask) -> frozenset[str]:
        needs = super().needs(task)
        return needs | self._pbvs.needs(task) if self._pbvs is not None else needs

    # -- set-up ---------------------------------------------------------------------------
    def _setup(self, task: ServoTask) -> None:
        p: PredictiveProblem = self.problem
        layout = p.nlp_layout()
        self._layout = layout
        self._nlp = nlp_solver(self._structure, self.solver, self.max_iterations, self.tolerance, self.time_limit,
                               self.codegen)
        self._bounds = p.nlp_bounds(task, np.zeros(p.nz))
        self._rollout = compiled(problem_function, self._structure, "rollout_function", backend=self.backend)
        self._params = np.zeros(p.np)  # the NLP parameters, by name
        self._params[p.ocp.index("task")] = self.task_params
        self._params[p.ocp.index("weights")] = self.weight_vector
        self._theta_slice = p.ocp.index("theta")
        self._duals: tuple[np.ndarray, np.ndarray] | None = None
        self._pbvs = None
        if self.initial_guess == "pbvs":  # a rig with its own control: the joint-space law's command
            self._pbvs = PBVS(name="initial-guess") if task.rig.twist_control else \
                JointSpaceLaw(report_stability=False, name="initial-guess")
            self._pbvs.reset(task)

    def _guess(self, z0: np.ndarray, observation: Observation) -> np.ndarray:
        """Primal guess: the shifted plan (or the initial guess) simulated from ``z0``."""
        p = self.problem
        if self._plan is not None:
            plan = self.shifted_plan()
        else:
            plan = np.zeros((p.horizon, p.nw))
            if self._pbvs is not None:
                plan[:, : self._bound.size] = np.clip(self._pbvs.step(observation).control, -self._bound, self._bound)
        rollout = self._rollout
        rollout.input("z0")[:] = z0
        rollout.input("plan")[:] = plan.ravel()
        rollout.input("p")[:] = self._params
        rollout.evaluate()
        guess = np.empty(self._bounds["lbx"].size)
        guess[self._layout["z_all"]] = rollout.output("states")  # the states, column by column
        guess[self._layout["w_all"]] = plan.ravel()
        return guess

    def _shifted_duals(self) -> tuple[np.ndarray, np.ndarray] | tuple[None, None]:
        if self._duals is None or self._plan is None:
            return None, None
        lam_x, lam_g = self._duals
        return self._layout["shift_x"](lam_x), self._layout["shift_g"](lam_g)

    # -- solving ----------------------------------------------------------------------------
    def _solve(self, observation_vec: np.ndarray, observation: Observation) -> SolveResult:
        z0, theta = self.initial_state(observation_vec)
        self._params[self._theta_slice] = theta
        b = self._bounds
        first = self._layout["z_index"][0]
        b["lbx"][first] = z0
        b["ubx"][first] = z0
        guess = self._guess(z0, observation)
        lam_x, lam_g = self._shifted_duals()
        args: dict[str, Any] = {"x0": guess, "p": self._params, "lbx": b["lbx"], "ubx": b["ubx"],
                                "lbg": b["lbg"], "ubg": b["ubg"]}
        if lam_x is not None:
            args["lam_x0"], args["lam_g0"] = lam_x, lam_g
        solver = self._nlp
        start = time.perf_counter()
        try:
            result = solver(**args)
        except RuntimeError as exc:  # CasADi raises on evaluation errors (NaN in a function ...)
            return SolveResult(None, Status.SOLVER_FAILED, 0, time.perf_counter() - start, f"{self.solver}: {exc}")
        elapsed = time.perf_counter() - start
        stats = solver.stats()
        status, message = self._status(stats)
        iterations = int(stats.get("iter_count", 0))
        solve_time = float(stats.get("t_wall_total", elapsed) or elapsed)
        x = np.asarray(result["x"]).ravel()
        if status != Status.OK or not np.isfinite(x).all():
            return SolveResult(None, status if status != Status.OK else Status.SOLVER_FAILED, iterations,
                               solve_time, message or "non-finite solution")
        self._duals = (np.asarray(result["lam_x"]).ravel(), np.asarray(result["lam_g"]).ravel())
        plan = x[self._layout["w_all"]].reshape(self.problem.horizon, self.problem.nw)
        return SolveResult(plan, Status.OK, iterations, solve_time, "")

    def _status(self, stats: dict[str, Any]) -> tuple[str, str]:
        text = str(stats.get("return_status", ""))
        if stats.get("success") or text in _IPOPT_OK:
            return Status.OK, ""
        if text in _INFEASIBLE or "nfeasib" in text:
            return Status.INFEASIBLE, f"{self.solver}: {text}"
        # Fatrop reports its iteration limit as a bare return code: its iteration count says it
        if text in _TIMEOUT or "aximum" in text or int(stats.get("iter_count", 0) or 0) >= self.max_iterations:
            return Status.TIMEOUT, f"{self.solver}: {text} after {stats.get('iter_count')} iterations"
        return Status.SOLVER_FAILED, f"{self.solver}: {text}"

    def settings(self) -> dict[str, Any]:
        return {**super().settings(), "controller": "Nmpc", "solver": self.solver,
                "max_iterations": self.max_iterations, "tolerance": self.tolerance,
                "time_limit": self.time_limit, "codegen": self.codegen,
                "initial_guess": self.initial_guess}
