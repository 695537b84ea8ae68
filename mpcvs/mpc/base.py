"""What every predictive controller shares: set-up, plan bookkeeping and the fallback chain.

A step either returns the first twist of a fresh plan or, when the solver fails, times out or finds
the problem infeasible, falls back -- in this order -- to the next twist of the previous plan, to
the classical IBVS law saturated at the twist bounds, and to a zero twist; the status, the fallback
used, the iterations and the solve time are reported in the :class:`~mpcvs.controller.Command`, so
the run records them. The applied twist is always projected on the twist and rate bounds (the
solvers meet them only to their tolerance).
"""

from __future__ import annotations

import time
from abc import abstractmethod
from dataclasses import dataclass, replace
from typing import Any, Sequence, get_args

import casadi as ca
import numpy as np

from ..compiled import Backend, CompiledFunction, compiled, fingerprint
from ..controller import Command, Controller, Observation, ServoTask, Status, require
from ..features.task import as_task
from ..laws.ibvs import IBVS
from ..validation import check_choice, check_integer, check_number, check_string
from .latency import compensator_for
from .models import PredictionModel
from .symbols import ObservationPacker, task_vector
from .ocp import Extension, PredictiveProblem, ProblemStructure
from .weights import MpcWeights

__all__ = ["PredictiveController", "SolveResult", "FallbackChain", "problem_for", "MAX_HORIZON"]

_PROBLEMS: dict[Any, PredictiveProblem] = {}
#: Largest prediction horizon N accepted: the set-up (declaring and compiling the problem) grows
#: about linearly with N; measured with a cold compile cache on seed002-four-points (2 shared
#: cores), qp-mpc took 11 s at N = 10, 27 s at N = 40 and 68 s at N = 100 (N = 100000 would take hours).
MAX_HORIZON = 100


def problem_for(structure: ProblemStructure) -> PredictiveProblem:
    """The :class:`PredictiveProblem` of this structure, declared once per process.

    Parameters
    ----------
    structure : ProblemStructure
        What the declaration reads; the cache is keyed by its fingerprint.

    Returns
    -------
    PredictiveProblem
        The problem declared from ``structure`` (the same object on every later call).
    """
    probe = fingerprint(structure)
    if probe not in _PROBLEMS:
        _PROBLEMS[probe] = PredictiveProblem(structure)
    return _PROBLEMS[probe]


def problem_function(structure: ProblemStructure, which: str, *args: Any) -> ca.Function:
    """The Function ``which(*args)`` of the problem of this structure (a pure builder for
    :func:`~mpcvs.compiled.compiled`)."""
    return getattr(problem_for(structure), which)(*args)


@dataclass
class SolveResult:
    """What a solver back end returns for one step.

    Attributes
    ----------
    plan : numpy.ndarray or None
        (N, nw) controls, when the solve produced a usable plan.
    status : str
        A :class:`~mpcvs.controller.Status` value.
    iterations : int
        Solver iterations.
    solve_time : float
        Solve time (s); 0 lets the controller use its own measurement.
    message : str
        The solver's explanation (empty when OK).
    fallback : str
        ``""`` when the solver asked for produced the plan, else the spare that did (e.g.
        ``"solver:osqp"``, :class:`~mpcvs.mpc.qp.QpMpc` with ``solver="auto"``).
    """

    plan: np.ndarray | None
    status: str
    iterations: int = 0
    solve_time: float = 0.0
    message: str = ""
    fallback: str = ""


class FallbackChain:
    """Previous plan, then the saturated classical law, then a zero twist.

    Parameters
    ----------
    task : ServoTask
        The task; the classical law is IBVS with the current interaction matrix, saturated at the
        task's twist bounds (on a rig with its own control space, the joint-space law).
    """

    def __init__(self, task: ServoTask):
        self.size = task.control.dimension
        # IBVS saturated at the control bounds: on a rig with its own control, the joint-space
        # law through J(x)^+, saturated at the rig's bounds (ProportionalLaw.serves)
        bound = task.control.bound
        twist = {"max_linear": float(bound[:3].min()), "max_angular": float(bound[3:].min())} \
            if task.rig.twist_control else {}
        self.law: Controller = IBVS(interaction="current", name="fallback-ibvs", **twist)
        self.law.reset(task)

    def needs(self, task: ServoTask) -> frozenset[str]:
        """What the classical fallback reads.

        Parameters
        ----------
        task : ServoTask
            The task the law was reset on.

        Returns
        -------
        frozenset of str
            The :data:`~mpcvs.controller.NEEDS` names the classical law reads.
        """
        return self.law.needs(task)

    def command(self, observation: Observation, previous_plan: np.ndarray | None) -> tuple[np.ndarray, str]:
        """The fallback control for this observation.

        Parameters
        ----------
        observation : Observation
            The current observation (read by the classical law).
        previous_plan : numpy.ndarray or None
            The rest of the previous plan, its first row the control for now.

        Returns
        -------
        control : numpy.ndarray
            The previous plan's first control if there is one, else the classical law's finite
            control, else zeros.
        fallback : {"previous_plan", "classical", "zero"}
            Which one it is.
        """
        if previous_plan is not None and len(previous_plan):
            return previous_plan[0, : self.size].copy(), "previous_plan"
        cmd = self.law.step(observation)
        if cmd.status == Status.OK and np.isfinite(cmd.control).all():
            return cmd.control, "classical"
        return np.zeros(self.size), "zero"


def _unusable(observation: Observation, needs: frozenset[str], needs_joints: bool = False) -> str:
    """Why an observation cannot be given to a solver ("" when it can): every measurement the
    solver reads must be finite (a NaN reaching a solver can make it iterate forever), the points
    visible and in front of the camera."""
    if "pose" in needs and not np.isfinite(observation.cMo).all():
        return "no usable pose estimate"
    if not observation.visible.all():
        return f"{int((~observation.visible).sum())} point(s) not visible"
    if not (np.isfinite(observation.pixels).all() and np.isfinite(observation.depths).all()):
        return "non-finite pixels or depths"
    if not (observation.depths > 0).all():
        return f"a point is estimated at depth {observation.depths.min():.3g} <= 0"
    if needs_joints and (observation.joints is None or not np.isfinite(observation.joints).all()):
        return "no joint measurement"
    for name in [f for f in ("wMc", "previous_control", "points") if f in needs]:
        if not np.isfinite(np.asarray(getattr(observation, name), dtype=float)).all():
            return f"non-finite observation.{name}"
    return ""


class PredictiveController(Controller):
    """Base of the QP-MPC and NMPC controllers (module docstring).

    Subclasses implement :meth:`_setup` (build their solver once per task) and :meth:`_solve`.

    Parameters
    ----------
    model : PredictionModel
        The prediction model.
    horizon : int
        Prediction horizon N, 1 to :data:`MAX_HORIZON`.
    weights : MpcWeights or None
        Cost weights (None: the defaults, which follow ``gain``).
    gain : float
        The convergence rate :math:`\\lambda` (1/s, > 0).
    backend : {"auto", "c", "casadi"}
        Evaluation of the compiled Functions.
    name : str
        Name in tables and figures.
    features : Task, FeatureSet, str, list of them, or None
        What to servo; None servoes the scenario's task.
    extensions : sequence of callable
        User terms ``(OptimalControlProblem) -> None`` added to the declaration.
    """

    def __init__(self, *, model: PredictionModel, horizon: int, weights: MpcWeights | None, gain: float,
                 backend: Backend, name: str, features: Any = None, extensions: Sequence[Extension] = ()):
        require(isinstance(model, PredictionModel), "model", model, "must be a PredictionModel")
        check_integer("horizon", horizon, minimum=1, maximum=MAX_HORIZON)
        check_number("gain", gain, positive=True)
        require(weights is None or isinstance(weights, MpcWeights), "weights", weights, "must be an MpcWeights")
        check_choice("backend", backend, get_args(Backend))
        check_string("name", name)
        require(not isinstance(extensions, (str, bytes)) and all(callable(e) for e in extensions), "extensions",
                extensions, "must be a sequence of callables (ocp) -> None")
        self.features = as_task(features)
        self.extensions = tuple(extensions)
        self.model = model
        self.horizon = horizon
        self.weights = weights or MpcWeights()
        self.gain = float(gain)
        self.backend = backend
        self.name = name
        self.problem: PredictiveProblem | None = None
        self._plan: np.ndarray | None = None
        #: Propagate each observation over the task's latency before the solve (mpcvs.mpc.latency):
        #: True, False, or None (on when the task declares a latency).
        self.latency_compensation: bool | None = None

    # -- set-up ---------------------------------------------------------------------------
    def serves_rig(self, rig: Any) -> str:
        """Whether the prediction model serves this rig.

        Parameters
        ----------
        rig : Rig
            The rig of a scenario.

        Returns
        -------
        str
            :meth:`PredictionModel.serves` of the model bound to the rig: empty when served, else
            the reason.
        """
        return self.model.for_rig(rig).serves(rig)

    def reset(self, task: ServoTask) -> None:
        self.task = task
        self.check_rig(task)
        self._structure = ProblemStructure.of(self.model.for_rig(task.rig), task.n_points, self.horizon, task.constraints,
                                              self.task_features(task), task.control, self.extensions)
        self.problem = problem_for(self._structure)
        self.task_params = task_vector(task)
        self.weight_vector = self.weights.vector(task.dt, self.gain)
        self._pack = ObservationPacker(task.n_points, task.control.dimension, self._structure.model.n_joints)
        self._initial = compiled(problem_function, self._structure, "initial_function", backend=self.backend)
        self._initial.set("task", self.task_params)
        # evaluated on frames with lost points only: CasADi's virtual machine, no C to compile
        self._predict = compiled(problem_function, self._structure, "prediction_function", backend="casadi")
        self._predict.set("task", self.task_params)
        self._last_observation: np.ndarray | None = None  # the last observation vector solved from
        self._needs_pose = "pose" in self.task_features(task).needs
        self._fallback = FallbackChain(task)
        self._bound = task.control.bound
        self._change = task.control.rate
        self._plan = self._plan_before = None
        self._shift = np.arange(1, self.horizon + 1)  # the rows shifted_plan reads
        self.latency_compensator = compensator_for(self._structure.model, task, self.latency_compensation,
                                                   self.backend)
        self._setup(task)
        # what the solver reads (the NMPC's initial guess may read more: it copes without); the pose
        # must be usable only when the features servo on it (the global model carries it along)
        self._needs = PredictiveController.needs(self, task) - (set() if self._needs_pose else {"pose"})

    @abstractmethod
    def _setup(self, task: ServoTask) -> None:
        """Build the solver for this task (once)."""

    @abstractmethod
    def _solve(self, observation_vec: np.ndarray, observation: Observation) -> SolveResult:
        """Solve for a plan from this observation."""

    def initial_state(self, observation_vec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The initial state and the parameters of the OCP (compiled Function).

        Parameters
        ----------
        observation_vec : numpy.ndarray
            The packed observation (:class:`~mpcvs.mpc.models.ObservationPacker`).

        Returns
        -------
        z0 : numpy.ndarray
            The initial state :math:`z_0`.
        theta : numpy.ndarray
            The OCP's parameters ``theta``: the prediction model's parameters measured with it,
            then the measured feature error.
        """
        f: CompiledFunction = self._initial
        f.input("observation")[:] = observation_vec
        f.evaluate()
        return f.output("z0"), f.output("theta")

    # -- the step -------------------------------------------------------------------------
    #: Observation fields as :data:`~mpcvs.controller.NEEDS` names them.
    _NEED_OF_FIELD = {"depths": "depth", "cMo": "pose", "points": "points", "wMc": "wMc",
                      "previous_control": "previous_control", "joints": "joints"}

    def needs(self, task: ServoTask) -> frozenset[str]:
        """Exactly what a step reads.

        The observation fields the problem depends on (found on its symbols,
        :meth:`PredictiveProblem.observation_fields`), the depths and the joints the usability
        check reads, the previous control of the rate projection, and what the classical fallback
        reads.

        Parameters
        ----------
        task : ServoTask
            The task (the controller is reset on it if it is not its current one).

        Returns
        -------
        frozenset of str
            :data:`~mpcvs.controller.NEEDS` names.
        """
        if getattr(self, "task", None) is not task:
            self.reset(task)
        read = {self._NEED_OF_FIELD[f] for f in self.problem.observation_fields() if f in self._NEED_OF_FIELD}
        read |= {"depth", "previous_control"} | ({"pose"} if self._needs_pose else set())
        if self._structure.model.n_joints > 0:
            read.add("joints")
        return frozenset(read) | self._fallback.needs(task)

    def fallback(self, observation: Observation, reason: str) -> Command:
        """The command of a late step, whose plan is dropped.

        Parameters
        ----------
        observation : Observation
            The step's observation (read by the classical law).
        reason : str
            Why the step is late (the command's message).

        Returns
        -------
        Command
            The previous plan's next control (else the classical law's, else zero), projected on
            the bounds, with status ``"deadline"``.
        """
        before = self._plan_before
        previous = before[1:] if before is not None else None
        twist, fallback = self._fallback.command(observation, previous)
        self._plan = previous
        return Command(control=self._project(twist, observation.previous_control), status=Status.DEADLINE,
                       fallback=fallback, message=reason)

    def predict_lost(self, observation: Observation) -> tuple[Observation, str]:
        """The observation with each point not visible replaced by its prediction.

        A lost point is predicted from the last observation solved from, stepped with the control
        applied since (the previous plan's prediction, as applied): the lost points stay in the
        state, with their field-of-view and depth constraints.

        Parameters
        ----------
        observation : Observation
            The current observation.

        Returns
        -------
        observation : Observation
            The filled observation (every point visible), or ``observation`` unchanged when every
            point is visible or nothing was solved yet.
        message : str
            What was predicted ("" when nothing was).
        """
        lost = ~np.asarray(observation.visible, bool)
        if not lost.any() or self._last_observation is None:
            return observation, ""
        f = self._predict
        f.input("observation")[:] = self._last_observation
        f.input("control")[:] = observation.previous_control
        f.evaluate()
        pixels, depths = observation.pixels.copy(), np.array(observation.depths, dtype=float)
        pixels[lost] = f.output("pixels").reshape(-1, 2)[lost]
        depths[lost] = f.output("depths")[lost]
        points = observation.points
        if np.isfinite(points[~lost]).all():  # the controller reads the points
            points = points.copy()
            points[lost] = self.task.camera.back_project(pixels[lost], depths[lost])
        filled = replace(observation, pixels=pixels, depths=depths, points=points, visible=np.ones_like(lost))
        return filled, f"{int(lost.sum())} point(s) not visible, predicted from the previous plan"

    def step(self, observation: Observation) -> Command:
        self._plan_before = self._plan
        if self.latency_compensator is not None:  # where the camera will be when this command acts
            observation = self.latency_compensator.advance(observation)
        observation, predicted = self.predict_lost(observation)
        problem = _unusable(observation, self._needs, self._structure.model.n_joints > 0)
        if problem:
            self._plan = None
            self._last_observation = None
            return Command(control=np.zeros_like(self._bound), status=Status.INVALID_INPUT, fallback="zero",
                           message=f"{problem}; zero command")
        start = time.perf_counter()
        vector = self._pack(observation)
        self._last_observation = vector.copy()
        result = self._solve(vector, observation)
        elapsed = time.perf_counter() - start
        solve_time = result.solve_time or elapsed
        limit = getattr(self, "time_limit", None)
        if limit is not None and elapsed > limit and result.status == Status.OK:
            # back ends that ignore the limit (Fatrop, daqp): the late answer is not applied
            result = SolveResult(None, Status.TIMEOUT, result.iterations, solve_time,
                                 f"the solve took {elapsed * 1e3:.1f} ms, over time_limit = {limit * 1e3:.1f} ms")
        if result.plan is not None and result.status == Status.OK and np.isfinite(result.plan).all():
            self._plan = result.plan
            twist, fallback = result.plan[0, : self.task.control.dimension].copy(), result.fallback
        else:
            previous = self._plan[1:] if self._plan is not None else None
            twist, fallback = self._fallback.command(observation, previous)
            self._plan = previous
        twist = self._project(twist, observation.previous_control)
        message = "; ".join(m for m in (predicted, result.message) if m)
        return Command(control=twist, status=result.status, solve_time=solve_time, iterations=result.iterations,
                       fallback=fallback, message=message)

    def _project(self, twist: np.ndarray, previous: np.ndarray) -> np.ndarray:
        """Clip to the rate bounds around the previous twist, then to the twist bounds."""
        out = np.minimum(np.maximum(twist, previous - self._change), previous + self._change)
        return np.minimum(np.maximum(out, -self._bound), self._bound)

    def shifted_plan(self) -> np.ndarray:
        """The previous plan shifted by one period.

        Returns
        -------
        numpy.ndarray
            (N, nw) controls: the previous plan without its first control and its last repeated,
            or zeros when there is none.
        """
        p = self.problem
        if self._plan is None or len(self._plan) == 0:
            return np.zeros((p.horizon, p.nw))
        # rows 1..N of the plan, the last one repeated past its end (row 0 of a one-row plan)
        return self._plan[np.minimum(self._shift, len(self._plan) - 1)]

    def settings(self) -> dict[str, Any]:
        return {"horizon": self.horizon, "gain": self.gain, **self.model.settings(),
                "features": None if self.features is None else self.features.settings(),
                "extensions": [f"{getattr(e, '__module__', '?')}:{getattr(e, '__qualname__', type(e).__name__)}"
                               for e in self.extensions],
                "weights": {k: v for k, v in vars(self.weights).items()}, "backend": self.backend,
                "latency_compensation": self.latency_compensation}

