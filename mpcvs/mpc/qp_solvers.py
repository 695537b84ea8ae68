r"""The QP back ends of :class:`~mpcvs.mpc.qp.QpMpc`.

Every back end solves :math:`\min \tfrac12 x^T P x + q^T x` s.t. :math:`l \le A x \le u` given in
the form the compiled QP Functions return (:class:`QpLayout`): the nonzeros of the upper triangle of
:math:`P` and of :math:`A` in fixed CSC patterns, and the last rows of :math:`A` the identity on
some variables (their bounds).

* :class:`OsqpWorkspace` -- one OSQP workspace kept alive through OSQP's own interface: the
  matrices keep their pattern and are updated in place (``update(Px=, Ax=, q=, l=, u=)``), each
  solve is warm-started from the reference point (and OSQP's own duals);
* :class:`DaqpWorkspace` -- DAQP on preallocated dense matrices: the identity rows are passed as
  DAQP's simple bounds and the other rows with both their bounds (one row each, where qpsolvers'
  form doubles the two-sided rows), and each solve starts from the previous step's active set;
* :class:`QpsolversBackend` -- any solver of qpsolvers, set up afresh at each step, for comparison.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import scipy.sparse as sparse

from ..controller import Status

__all__ = ["QpLayout", "QpOutcome", "OsqpWorkspace", "DaqpWorkspace", "QpsolversBackend", "make_backend"]

#: What DAQP reads as an infinite bound.
_DAQP_INF = 1e30


@dataclass(frozen=True)
class QpLayout:
    """The shape of a compiled QP.

    Attributes
    ----------
    p_pattern : tuple
        CSC pattern ``(shape, colind, row)`` of the upper triangle of :math:`P`.
    a_pattern : tuple
        CSC pattern ``(shape, colind, row)`` of :math:`A`.
    lower : numpy.ndarray
        Lower bounds of the rows of :math:`A` (before the offset).
    upper : numpy.ndarray
        Upper bounds of the rows of :math:`A` (before the offset).
    bounded : numpy.ndarray
        ``bounded[i]`` is the variable bounded by the i-th of the last ``bounded.size`` rows of
        :math:`A` (identity rows).
    """

    p_pattern: tuple
    a_pattern: tuple
    lower: np.ndarray
    upper: np.ndarray
    bounded: np.ndarray

    @property
    def n_variables(self) -> int:
        """Number of variables (columns of :math:`P`)."""
        return int(self.p_pattern[0][1])

    @property
    def n_general(self) -> int:
        """Rows before the identity rows."""
        return int(self.lower.size - self.bounded.size)


@dataclass
class QpOutcome:
    """A back end's answer: the primal solution and how it went.

    Attributes
    ----------
    x : numpy.ndarray or None
        The primal solution (None when unusable).
    status : str
        A :class:`~mpcvs.controller.Status` value.
    iterations : int
        Solver iterations (0 when the solver does not report them).
    solve_time : float
        Wall time of the solve (s).
    message : str
        The solver's own status when not OK.
    """

    x: np.ndarray | None
    status: str
    iterations: int
    solve_time: float
    message: str = ""


def _csc(pattern: tuple, data: np.ndarray) -> sparse.csc_matrix:
    shape, colind, row = pattern
    return sparse.csc_matrix((data.copy(), row, colind), shape=shape)


def _dense_index(pattern: tuple) -> np.ndarray:
    """Flat (row-major) positions in the dense matrix of the nonzeros of a CSC pattern."""
    (_, cols), colind, row = pattern
    column = np.repeat(np.arange(cols), np.diff(colind))
    return row * cols + column


class _DenseScatter:
    """Scatters the nonzeros into preallocated dense matrices: the full symmetric :math:`P` and
    the rows of :math:`A` before the identity rows."""

    def __init__(self, layout: QpLayout):
        n, k = layout.n_variables, layout.n_general
        self._upper = _dense_index(layout.p_pattern)
        row, column = np.divmod(self._upper, n)
        self._lower = column * n + row  # the mirror (the diagonal twice: same value)
        a_index = _dense_index(layout.a_pattern)
        a_row = layout.a_pattern[2]
        self._a_take = np.flatnonzero(a_row < k)
        self._a_index = a_index[self._a_take]
        self.hessian = np.zeros((n, n))
        self.rows = np.zeros((k, n))
        # 1-D views: fancy-index assignment through them is about 8 times faster than ``.flat``
        self._hessian_flat, self._rows_flat = self.hessian.reshape(-1), self.rows.reshape(-1)

    def __call__(self, p_nz: np.ndarray, a_nz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._hessian_flat[self._upper] = p_nz
        self._hessian_flat[self._lower] = p_nz
        self._rows_flat[self._a_index] = a_nz[self._a_take]
        return self.hessian, self.rows


class OsqpWorkspace:
    """A persistent OSQP workspace (module docstring).

    ``tolerance`` is OSQP's absolute and relative tolerance; termination is checked every
    ``check_termination`` iterations; ``rho`` adapts (OSQP's default); ``polishing`` is OSQP's
    active-set refinement; OSQP's other settings are its defaults.

    Parameters
    ----------
    layout : QpLayout
        The shape of the QPs.
    tolerance : float
        OSQP's ``eps_abs`` and ``eps_rel``.
    max_iterations : int
        OSQP's ``max_iter``.
    polishing : bool
        OSQP's ``polishing``.
    time_limit : float or None
        OSQP's ``time_limit`` (s); None: none.
    check_termination : int
        OSQP's ``check_termination`` (iterations between termination checks).
    """

    def __init__(self, layout: QpLayout, tolerance: float, max_iterations: int, polishing: bool,
                 time_limit: float | None, check_termination: int = 10):
        self.layout = layout
        self.settings: dict[str, Any] = dict(verbose=False, warm_starting=True, polishing=polishing,
                                             eps_abs=tolerance, eps_rel=tolerance, max_iter=max_iterations,
                                             check_termination=check_termination, adaptive_rho=True)
        if time_limit is not None:
            self.settings["time_limit"] = time_limit
        self._solver: Any = None

    def solve(self, p_nz: np.ndarray, q: np.ndarray, a_nz: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              x_ref: np.ndarray) -> QpOutcome:
        """Solve :math:`\\min \\tfrac12 x^T P x + q^T x` s.t. :math:`l \\le A x \\le u`.

        Parameters
        ----------
        p_nz : numpy.ndarray
            Nonzeros of the upper triangle of :math:`P` in ``layout.p_pattern``.
        q : numpy.ndarray
            The linear term.
        a_nz : numpy.ndarray
            Nonzeros of :math:`A` in ``layout.a_pattern``.
        lower, upper : numpy.ndarray
            The row bounds :math:`l, u` (the offset subtracted).
        x_ref : numpy.ndarray
            The reference point (the warm start).

        Returns
        -------
        QpOutcome
            The solution (``x`` None when there is no usable one) and its status.
        """
        import osqp

        start = time.perf_counter()  # the solver's time includes the update (KKT refactorization)
        if self._solver is None:
            solver = osqp.OSQP()
            solver.setup(P=_csc(self.layout.p_pattern, p_nz), q=q.copy(), A=_csc(self.layout.a_pattern, a_nz),
                         l=lower, u=upper, **self.settings)
            self._solver = solver
        else:
            self._solver.update(Px=p_nz, Ax=a_nz, q=q, l=lower, u=upper)
        self._solver.warm_start(x=x_ref)
        result = self._solver.solve(raise_error=False)
        elapsed = time.perf_counter() - start
        info = result.info
        code = osqp.SolverStatus
        value = info.status_val
        if value == code.OSQP_SOLVED:
            return QpOutcome(result.x.copy(), Status.OK, int(info.iter), elapsed)
        if value == code.OSQP_SOLVED_INACCURATE:
            return QpOutcome(result.x.copy(), Status.OK, int(info.iter), elapsed, "OSQP: solved inaccurate")
        status = {code.OSQP_PRIMAL_INFEASIBLE: Status.INFEASIBLE,
                  code.OSQP_PRIMAL_INFEASIBLE_INACCURATE: Status.INFEASIBLE,
                  code.OSQP_MAX_ITER_REACHED: Status.TIMEOUT,
                  code.OSQP_TIME_LIMIT_REACHED: Status.TIMEOUT}.get(value, Status.SOLVER_FAILED)
        return QpOutcome(None, status, int(info.iter), elapsed, f"OSQP: {info.status}")


class DaqpWorkspace:
    """DAQP on preallocated dense matrices (module docstring): the identity rows are simple
    bounds, the other rows two-sided, the equality rows (equal bounds) flagged as such; each solve
    starts from the active set the previous one ended with (after a failure, from none).

    When the previous solution had active constraints, one ``daqp.Model`` is updated (no new
    allocation; it starts from the working set it ended with, or from the one the previous
    multipliers give); otherwise ``daqp.solve`` is called afresh: a fresh solve checks the
    unconstrained optimum before it forms :math:`M = A R^{-1}`, which ``Model.update`` forms for
    every row at every step -- 0.08 ms instead of 0.46 ms per free-camera QP-MPC step (60
    variables, 210 rows, rarely a constraint active), where the Panda task's QPs (rate limits
    active) take 0.73 ms updated and 0.76 ms afresh.

    Parameters
    ----------
    layout : QpLayout
        The shape of the QPs.
    max_iterations : int
        DAQP's ``iter_limit``.
    time_limit : float or None
        DAQP's ``time_limit`` (s); None: none.
    """

    #: DAQP's exit flags that are not a solution (DAQP's ``daqp.h``, "EXIT FLAGS").
    _FAILURES: ClassVar[dict[int, str]] = {-1: Status.INFEASIBLE, -4: Status.TIMEOUT, -7: Status.TIMEOUT}
    #: DAQP's constraint flags (``sense``): active, active at its lower bound.
    _ACTIVE, _ACTIVE_LOWER = 1, 3

    def __init__(self, layout: QpLayout, max_iterations: int, time_limit: float | None):
        n, k = layout.n_variables, layout.n_general
        self.layout = layout
        self._scatter = _DenseScatter(layout)
        self._upper = np.full(n + k, _DAQP_INF)
        self._lower = np.full(n + k, -_DAQP_INF)
        lo, hi = layout.lower[:k], layout.upper[:k]
        self._sense = np.zeros(n + k, dtype=np.intc)
        self._sense[n:][lo == hi] = 5  # equality rows (their offsets are equal too)
        # the bounded variables as a slice when they are the first ones in order (the condensed QP)
        bounded = layout.bounded
        contiguous = bool(np.array_equal(bounded, np.arange(bounded.size)))
        self._simple: slice | np.ndarray = slice(0, bounded.size) if contiguous else bounded
        self._settings: dict[str, Any] = {"iter_limit": max_iterations}
        if time_limit is not None:
            self._settings["time_limit"] = time_limit
        self._model: Any = None
        self._duals: np.ndarray | None = None  # of the last solution
        self._model_current = False  # the model's working set is the last solution's

    def _bounds(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n, k, simple = self.layout.n_variables, self.layout.n_general, self._simple
        if isinstance(simple, slice):  # clipped while copied (an upper bound is never -inf, a lower never +inf)
            np.minimum(upper[k:], _DAQP_INF, out=self._upper[simple])
            np.maximum(lower[k:], -_DAQP_INF, out=self._lower[simple])
            np.minimum(upper[:k], _DAQP_INF, out=self._upper[n:])
            np.maximum(lower[:k], -_DAQP_INF, out=self._lower[n:])
            return self._upper, self._lower
        self._upper[simple] = upper[k:]
        self._lower[simple] = lower[k:]
        self._upper[n:] = upper[:k]
        self._lower[n:] = lower[:k]
        np.clip(self._upper, -_DAQP_INF, _DAQP_INF, out=self._upper)
        np.clip(self._lower, -_DAQP_INF, _DAQP_INF, out=self._lower)
        return self._upper, self._lower

    def _warm_sense(self) -> np.ndarray:
        """The flags with the last solution's active set (the signs of its multipliers)."""
        sense = self._sense.copy()
        free = sense == 0
        sense[free & (self._duals > 0)] = self._ACTIVE
        sense[free & (self._duals < 0)] = self._ACTIVE_LOWER
        return sense

    def _solve_model(self, *data: np.ndarray) -> tuple[np.ndarray, int, dict[str, Any]]:
        import daqp

        hessian, q, rows, b_upper, b_lower = data
        if self._model is None:
            self._model = daqp.Model()
            self._model.settings = self._settings
            flag, _ = self._model.setup(hessian, q, rows, b_upper, b_lower, self._warm_sense())
        elif self._model_current:
            flag = self._model.update(H=hessian, f=q, A=rows, bupper=b_upper, blower=b_lower)
        else:
            flag = self._model.update(H=hessian, f=q, A=rows, bupper=b_upper, blower=b_lower, sense=self._warm_sense())
        if flag < 0:
            return np.zeros(q.size), int(flag), {"iterations": 0}
        x, _, exitflag, info = self._model.solve()
        return x, exitflag, info

    def solve(self, p_nz: np.ndarray, q: np.ndarray, a_nz: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              x_ref: np.ndarray) -> QpOutcome:
        """Solve :math:`\\min \\tfrac12 x^T P x + q^T x` s.t. :math:`l \\le A x \\le u`.

        Parameters
        ----------
        p_nz : numpy.ndarray
            Nonzeros of the upper triangle of :math:`P` in ``layout.p_pattern``.
        q : numpy.ndarray
            The linear term.
        a_nz : numpy.ndarray
            Nonzeros of :math:`A` in ``layout.a_pattern``.
        lower, upper : numpy.ndarray
            The row bounds :math:`l, u` (the offset subtracted).
        x_ref : numpy.ndarray
            The reference point (unused: DAQP starts from the previous active set).

        Returns
        -------
        QpOutcome
            The solution (``x`` None when there is no usable one) and its status.
        """
        import daqp

        start = time.perf_counter()
        hessian, rows = self._scatter(p_nz, a_nz)
        b_upper, b_lower = self._bounds(lower, upper)
        use_model = self._duals is not None and bool(self._duals.any())
        if use_model:
            x, exitflag, info = self._solve_model(hessian, q, rows, b_upper, b_lower)
        else:
            x, _, exitflag, info = daqp.solve(hessian, q, rows, b_upper, b_lower, self._sense.copy(), **self._settings)
        self._model_current = use_model
        elapsed = time.perf_counter() - start
        iterations = int(info.get("iterations", 0))
        if exitflag > 0 and np.isfinite(x).all():
            self._duals = np.array(info["lam"], dtype=float)
            return QpOutcome(np.array(x, dtype=float), Status.OK, iterations, elapsed)
        self._duals = None
        self._model_current = False
        status = self._FAILURES.get(int(exitflag), Status.SOLVER_FAILED)
        return QpOutcome(None, status, iterations, elapsed, f"daqp: exit flag {exitflag}")


#: The iteration-limit option of each qpsolvers back end (quadprog's dual active set has none:
#: it runs to its exact answer).
_ITERATION_OPTION = {"osqp": "max_iter", "daqp": "iter_limit", "clarabel": "max_iter", "piqp": "max_iter",
                     "proxqp": "max_iter"}


def _qpsolvers_status(solution: Any) -> tuple[str, str]:
    """The status of a qpsolvers solution without a usable point, from the solver's own status
    in ``solution.extras`` (Clarabel's ``status``, the ``info.status`` of OSQP, PIQP and ProxQP):
    an iteration or time limit is :data:`Status.TIMEOUT`, primal infeasibility
    :data:`Status.INFEASIBLE`, anything else (qpsolvers' DAQP says nothing) a failure."""
    extras = getattr(solution, "extras", None) or {}
    info = extras.get("info")
    text = str(extras.get("status", "") or getattr(info, "status", "") or "")
    flat = text.lower().replace("_", " ")
    if "iter" in flat or "time" in flat:
        return Status.TIMEOUT, text
    if "primal" in flat and "infeasible" in flat:
        return Status.INFEASIBLE, text
    return Status.SOLVER_FAILED, text or "no solution found"


class QpsolversBackend:
    """A qpsolvers back end, set up afresh at each step (module docstring): the two-sided rows are
    split into qpsolvers' one-sided form, the identity rows are its variable bounds; the iteration
    limit is passed as each solver's own option (:data:`_ITERATION_OPTION`).

    Parameters
    ----------
    layout : QpLayout
        The shape of the QPs.
    name : str
        The qpsolvers solver name.
    tolerance : float
        Absolute and relative tolerance (passed to OSQP only; the others keep their defaults).
    max_iterations : int
        Iteration limit, for the solvers that take one.
    polishing : bool
        OSQP's ``polishing``.
    """

    def __init__(self, layout: QpLayout, name: str, tolerance: float, max_iterations: int, polishing: bool):
        k = layout.n_general
        self.layout = layout
        self.name = name
        self._scatter = _DenseScatter(layout)
        lo, hi = layout.lower[:k], layout.upper[:k]
        self._equal = lo == hi  # (the offsets are finite)
        self._has_hi = np.isfinite(hi) & ~self._equal
        self._has_lo = np.isfinite(lo) & ~self._equal
        self.options: dict[str, Any] = {}
        if name in _ITERATION_OPTION:
            self.options[_ITERATION_OPTION[name]] = max_iterations
        if name == "osqp":  # qpsolvers' defaults are looser than ours
            self.options.update(eps_abs=tolerance, eps_rel=tolerance, polishing=polishing)

    def solve(self, p_nz: np.ndarray, q: np.ndarray, a_nz: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              x_ref: np.ndarray) -> QpOutcome:
        """Solve :math:`\\min \\tfrac12 x^T P x + q^T x` s.t. :math:`l \\le A x \\le u`.

        Parameters
        ----------
        p_nz : numpy.ndarray
            Nonzeros of the upper triangle of :math:`P` in ``layout.p_pattern``.
        q : numpy.ndarray
            The linear term.
        a_nz : numpy.ndarray
            Nonzeros of :math:`A` in ``layout.a_pattern``.
        lower, upper : numpy.ndarray
            The row bounds :math:`l, u` (the offset subtracted).
        x_ref : numpy.ndarray
            The reference point (qpsolvers' ``initvals``).

        Returns
        -------
        QpOutcome
            The solution (``x`` None when there is no usable one) and its status.
        """
        import qpsolvers

        layout, k = self.layout, self.layout.n_general
        hessian, a_rows = (m.copy() for m in self._scatter(p_nz, a_nz))
        lo, hi = lower[:k], upper[:k]
        equal, has_hi, has_lo = self._equal, self._has_hi, self._has_lo
        g = np.vstack([a_rows[has_hi], -a_rows[has_lo]])
        h = np.concatenate([hi[has_hi], -lo[has_lo]])
        a_eq = a_rows[equal] if equal.any() else None
        n = layout.n_variables
        lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
        lb[layout.bounded], ub[layout.bounded] = lower[k:], upper[k:]
        if self.name in qpsolvers.sparse_solvers and self.name not in qpsolvers.dense_solvers:
            hessian, g = sparse.csc_matrix(hessian), sparse.csc_matrix(g)
            a_eq = sparse.csc_matrix(a_eq) if a_eq is not None else None
        problem = qpsolvers.Problem(hessian, q, g, h, a_eq, hi[equal] if equal.any() else None, lb, ub)
        start = time.perf_counter()
        try:
            solution = qpsolvers.solve_problem(problem, solver=self.name, initvals=x_ref, **self.options)
        except Exception as exc:  # back ends raise their own exception types
            return QpOutcome(None, Status.SOLVER_FAILED, 0, time.perf_counter() - start, f"{self.name}: {exc}")
        elapsed = time.perf_counter() - start
        if solution.found and solution.x is not None and np.isfinite(solution.x).all():
            return QpOutcome(solution.x.copy(), Status.OK, 0, elapsed)
        status, text = _qpsolvers_status(solution)
        return QpOutcome(None, status, 0, elapsed, f"{self.name}: {text}")


def make_backend(solver: str, layout: QpLayout, *, tolerance: float, max_iterations: int, polishing: bool,
                 time_limit: float | None) -> OsqpWorkspace | DaqpWorkspace | QpsolversBackend:
    """The back end called ``solver`` for QPs of ``layout``.

    Parameters
    ----------
    solver : str
        ``"osqp"``, ``"daqp"`` or ``"qpsolvers:<name>"`` / a qpsolvers name
        (:func:`mpcvs.mpc.qp.qp_backends`).
    layout : QpLayout
        The shape of the QPs.
    tolerance : float
        Absolute and relative tolerance (OSQP).
    max_iterations : int
        Iteration limit.
    polishing : bool
        OSQP's active-set refinement.
    time_limit : float or None
        Time limit of a solve (s), for OSQP and DAQP.

    Returns
    -------
    OsqpWorkspace or DaqpWorkspace or QpsolversBackend
        The back end, its ``solve`` returning a :class:`QpOutcome`.
    """
    if solver == "osqp":
        return OsqpWorkspace(layout, tolerance, max_iterations, polishing, time_limit)
    if solver == "daqp":
        return DaqpWorkspace(layout, max_iterations, time_limit)
    return QpsolversBackend(layout, solver.replace("qpsolvers:", ""), tolerance, max_iterations, polishing)
