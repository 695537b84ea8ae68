r"""The QP transcriptions of a predictive problem (:class:`~mpcvs.mpc.ocp.PredictiveProblem`).

Each is the one declaration (:mod:`mpcvs.mpc.declaration`) linearized at a reference plan and
wrapped as a compiled Function of the observation, the plan, the task and the weights: the
condensed single-shooting QP (:mod:`mpcvs.mpc.condensing`), the sparse QP with the predicted states kept
(:mod:`mpcvs.mpc.sparse_qp`) and HPIPM's stage-structured form (:mod:`mpcvs.mpc.structured_qp`),
with the bounds of their rows for a task.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..controller import ServoTask, require
from .structured_qp import structured_qp_expressions, structured_qp_row_bounds

__all__ = ["QpTranscriptions"]


class QpTranscriptions:
    """The QPs of a :class:`~mpcvs.mpc.ocp.PredictiveProblem` (module docstring); mixed into it,
    whose ``ocp``, ``sym``, ``weights``, ``horizon``, ``initial_function`` and ``_set_bounds`` it
    uses."""

    ocp: Any
    sym: Any
    weights: Any
    horizon: int

    def rollout_function(self) -> ca.Function:
        """The states a plan gives, for warm starts.

        Returns
        -------
        casadi.Function
            ``(z0, plan (N controls), p) -> states (nz x (N+1))``.
        """
        return self.ocp.rollout_function("mpc_rollout")

    def condensed_qp(self, control_horizon: int | None = None) -> ca.Function:
        """The QP of the single-shooting problem linearized at a reference plan ``W_ref``.

        :math:`\\min \\tfrac12 W^T P W + q^T W` s.t. :math:`l \\le A W \\le u` in OSQP's form:
        ``P`` is the upper triangle of :math:`2 J_r^T J_r` (Gauss-Newton), ``q`` the matching
        gradient, ``A`` stacks the linearized constraint rows and the identity (the bounds of the
        controls), and ``offset = g(W_ref) - J W_ref`` is what the caller subtracts from the row
        bounds of :meth:`qp_row_bounds` (:meth:`OptimalControlProblem.condensed_qp`, from the
        observation); it is zero on the identity rows, so the controls' bounds limit the plan.

        Parameters
        ----------
        control_horizon : int or None, optional
            The number of free controls, 1..N (None: N).

        Returns
        -------
        casadi.Function
            ``(observation, plan_ref, task, weights) -> (P, q, A, offset, z0, theta)``.
        """
        m = control_horizon or self.horizon
        require(1 <= m <= self.horizon, "control_horizon", m, f"must be in 1..{self.horizon}")
        sym = self.sym
        z0, theta = self.initial_function()(sym.observation, sym.task)
        plan, (p_upper, grad, a, offset) = self.ocp.condensed_qp_expressions(
            z0, ca.vertcat(sym.task, theta, self.weights), m)
        # only P and A keep their sparsity (OSQP's pattern); the vectors are dense
        return ca.Function("mpc_condensed_qp", [sym.observation, plan, sym.task, self.weights],
                           [p_upper, ca.densify(grad), a, ca.densify(offset), ca.densify(z0), ca.densify(theta)],
                           ["observation", "plan", "task", "weights"], ["P", "q", "A", "offset", "z0", "theta"])

    def qp_row_bounds(self, task: ServoTask, control_horizon: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the rows of :meth:`condensed_qp` (before the offset).

        Parameters
        ----------
        task : ServoTask
            The task.
        control_horizon : int or None, optional
            As for :meth:`condensed_qp`.

        Returns
        -------
        tuple of numpy.ndarray
            Lower and upper bounds, the bounds of the controls last.
        """
        self._set_bounds(task)
        return self.ocp.qp_row_bounds(control_horizon)

    def sparse_qp(self) -> ca.Function:
        """The same QP as :meth:`condensed_qp` (full control horizon), the predicted states kept as variables.

        See :mod:`mpcvs.mpc.sparse_qp`.

        Returns
        -------
        casadi.Function
            ``(observation, plan_ref, task, weights) -> (P, q, A, offset, point)``, with ``point``
            the reference in the QP's variables (the plan and the states it gives) and the
            controls at :meth:`sparse_qp_plan_index`.
        """
        sym = self.sym
        z0, theta = self.initial_function()(sym.observation, sym.task)
        plan, (p_upper, grad, a, offset, point) = self.ocp.sparse_qp_expressions(
            z0, ca.vertcat(sym.task, theta, self.weights))
        return ca.Function("mpc_sparse_qp", [sym.observation, plan, sym.task, self.weights],
                           [p_upper, ca.densify(grad), a, ca.densify(offset), ca.densify(point)],
                           ["observation", "plan", "task", "weights"], ["P", "q", "A", "offset", "point"])

    def sparse_qp_plan_index(self) -> np.ndarray:
        """Positions of the controls (stage order) in the variables of :meth:`sparse_qp`.

        Returns
        -------
        numpy.ndarray
            Integer indices.
        """
        return self.ocp.sparse_qp_plan_index()

    def sparse_qp_row_bounds(self, task: ServoTask) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the rows of :meth:`sparse_qp` (before the offset).

        Parameters
        ----------
        task : ServoTask
            The task.

        Returns
        -------
        tuple of numpy.ndarray
            Lower and upper bounds.
        """
        self._set_bounds(task)
        return self.ocp.sparse_qp_row_bounds()

    def structured_qp(self) -> ca.Function:
        """The same QP as :meth:`sparse_qp` with every state kept, in HPIPM's stage-structured form.

        See :mod:`mpcvs.mpc.structured_qp`.

        Returns
        -------
        casadi.Function
            ``(observation, plan_ref, task, weights) -> (P, q, A, offset, point)``, ``P`` the full
            symmetric Hessian.
        """
        sym = self.sym
        z0, theta = self.initial_function()(sym.observation, sym.task)
        plan, (hess, grad, a, offset, point) = structured_qp_expressions(
            self.ocp, z0, ca.vertcat(sym.task, theta, self.weights))
        return ca.Function("mpc_structured_qp", [sym.observation, plan, sym.task, self.weights],
                           [hess, ca.densify(grad), a, ca.densify(offset), ca.densify(point)],
                           ["observation", "plan", "task", "weights"], ["P", "q", "A", "offset", "point"])

    def structured_qp_row_bounds(self, task: ServoTask) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the rows of :meth:`structured_qp` (before the offset).

        Parameters
        ----------
        task : ServoTask
            The task.

        Returns
        -------
        tuple of numpy.ndarray
            Lower and upper bounds.
        """
        self._set_bounds(task)
        return structured_qp_row_bounds(self.ocp)
