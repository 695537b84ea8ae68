r"""The single-shooting transcription of a declared optimal control problem.

:class:`SingleShooting` is the part of :class:`~mpcvs.mpc.declaration.OptimalControlProblem` that
eliminates the states by rolling the dynamics out from :math:`z_0` over a plan of controls
:math:`W` and linearizes the result at a reference plan :math:`W_r` (Gauss-Newton):

.. math::
    \min_W \tfrac12 W^T P W + q^T W \quad \text{s.t.}\quad l - o \le A W \le u - o,\qquad
    P = 2 J_r^T J_r,\; q = 2 J_r^T (r - J_r W_r) + \nabla \ell,\;
    A = \begin{pmatrix} J_c \\ I \end{pmatrix},\; o = \begin{pmatrix} c(W_r) - J_c W_r \\ 0 \end{pmatrix},

with :math:`r` the stacked residuals, :math:`\ell` the linear costs and :math:`c` the constraint
rows, all of the one declaration (the identity rows bound the plan itself).
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ConfigurationError

__all__ = ["LOCAL_ROW_NONZEROS", "SingleShooting"]

#: A residual row with at most this many nonzeros per control in its Jacobian is *local*: its part
#: of the condensed Hessian is generated as sparse code (:meth:`SingleShooting.condensed_split_expressions`).
LOCAL_ROW_NONZEROS = 2


class SingleShooting:
    """Rollout and condensed QP of the declaration (module docstring); mixed into
    :class:`~mpcvs.mpc.declaration.OptimalControlProblem`, whose ``z``, ``w``, ``p``,
    ``horizon``, ``_build``, ``_stage``, ``row_bounds`` and ``control_bounds`` it uses."""

    horizon: int
    z: Any
    w: Any
    p: Any

    def _control_horizon(self, control_horizon: int | None) -> int:
        m = control_horizon or self.horizon
        if not (isinstance(m, (int, np.integer)) and 1 <= m <= self.horizon):
            raise ConfigurationError(f"control_horizon = {control_horizon!r}: must be in 1..{self.horizon}")
        return int(m)

    def expand_controls(self, plan: ca.SX, control_horizon: int) -> list[ca.SX]:
        """N controls from ``control_horizon`` distinct ones (the last held).

        Parameters
        ----------
        plan : casadi.SX
            The distinct controls stacked, ``control_horizon * nw`` entries.
        control_horizon : int
            Number of distinct controls, 1 to N.

        Returns
        -------
        list of casadi.SX
            N controls :math:`w_k = W_{\\min(k, m - 1)}`, with :math:`m` = ``control_horizon``.
        """
        nw = self.w.numel()
        distinct = [plan[i * nw:(i + 1) * nw] for i in range(control_horizon)]
        return [distinct[min(k, control_horizon - 1)] for k in range(self.horizon)]

    def rollout(self, z0: ca.SX, controls: list[ca.SX], p: ca.SX | None = None) -> list[ca.SX]:
        """The states obtained by applying ``controls`` from ``z0``.

        Parameters
        ----------
        z0 : casadi.SX
            The initial state.
        controls : list of casadi.SX
            The controls :math:`w_0, \\dots, w_{N-1}`.
        p : casadi.SX or None
            The problem's parameters (None: its symbol ``p``).

        Returns
        -------
        list of casadi.SX
            :math:`z_0, \\dots, z_N` with :math:`z_{k+1} = F(z_k, w_k, p)`.
        """
        dynamics = self._build()["dynamics"]
        p = self.p if p is None else p
        states = [z0]
        for w in controls:
            states.append(dynamics(states[-1], w, p))
        return states

    def rollout_function(self, name: str = "rollout") -> ca.Function:
        """The rollout as a Function.

        Parameters
        ----------
        name : str
            The Function's name.

        Returns
        -------
        casadi.Function
            ``(z0, plan, p) -> states``: ``plan`` the N controls stacked, ``states`` the
            nz x (N+1) matrix of :math:`z_0, \\dots, z_N` (:meth:`rollout`).
        """
        z0 = ca.SX.sym("z0", self.z.numel())
        plan = ca.SX.sym("plan", self.w.numel() * self.horizon)
        states = self.rollout(z0, self.expand_controls(plan, self.horizon))
        return ca.Function(name, [z0, plan, self.p], [ca.horzcat(*states)], ["z0", "plan", "p"], ["states"])

    def _condensed_terms(self, control_horizon: int | None) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """``(plan, r, g, linear)``: the stacked residuals, the constraint rows and the linear cost
        of the rollout from the symbol ``z`` over the symbol ``plan`` (``control_horizon`` distinct
        controls), with the problem's parameters ``p``."""
        m = self._control_horizon(control_horizon)
        plan = ca.SX.sym("plan", self.w.numel() * m)
        controls = self.expand_controls(plan, m)
        states = self.rollout(self.z, controls)
        residuals, rows, linear = [], [], ca.SX(0)
        for k in range(self.horizon + 1):
            residual, cost, constraint_rows = self._stage(k, states[k], controls[k] if k < self.horizon else None,
                                                          self.p)
            residuals.append(residual)
            if k < self.horizon:
                linear += cost
            rows += [expr for _, expr in constraint_rows]
        return plan, ca.vertcat(*residuals), ca.vertcat(*rows), linear

    def condensed_split_expressions(self, z0: ca.SX, p: ca.SX,
                                    control_horizon: int | None = None) -> tuple[ca.SX, list[ca.SX]]:
        """``(plan, [P_l, q_l, A, offset, R])``: the condensed QP with the Gram matrix of its
        dense residual rows left to BLAS, as CSE'd expressions of the symbol ``plan`` and of ``z0``
        and ``p``. The residual rows :math:`r` split by their number of nonzeros in
        :math:`J_r`: the *local* ones (at most :data:`LOCAL_ROW_NONZEROS` per control, e.g. the
        control effort and rate terms), whose part of the Hessian is sparse, and the *dense* ones
        (the predicted features depend on every earlier control):

        .. math::
            P = \\underbrace{2 J_l^T J_l}_{P_l} + S^T S,\\quad
            q = \\underbrace{2 J_l^T (r_l - J_l W_r) + \\nabla\\ell}_{q_l} + S^T s - S^T S\\, W_r,\\quad
            R = (S \\;\\; s) = \\sqrt2\\, (J_d \\;\\; r_d)

        (``R`` dense; :math:`R^T R` holds both :math:`S^T S` and :math:`S^T s`); ``P_l`` is the
        upper triangle, ``A`` and ``offset`` those of :meth:`condensed_qp`. Unrolled as one
        expression (:meth:`condensed_qp_expressions`), :math:`S^T S` is most of the code (about
        195,000 instructions on the reference problem at N = 10); left out, the generated code is
        the rollout, its first derivatives and the sparse :math:`P_l` (76,000).

        Parameters
        ----------
        z0 : casadi.SX
            The initial state (an expression of the caller's symbols).
        p : casadi.SX
            The parameters (an expression of the caller's symbols).
        control_horizon : int or None
            Number of distinct controls in the plan (None: N).

        Returns
        -------
        plan : casadi.SX
            The symbol of the reference plan :math:`W_r`.
        expressions : list of casadi.SX
            ``[P_l, q_l, A, offset, R]`` as above.
        """
        plan, r, g, linear = self._condensed_terms(control_horizon)
        j_r = ca.jacobian(r, plan)
        per_row = np.bincount(np.array(j_r.sparsity().row(), dtype=np.int64), minlength=r.numel())
        dense = np.flatnonzero(per_row > LOCAL_ROW_NONZEROS * self.w.numel()).tolist()
        local = np.flatnonzero(per_row <= LOCAL_ROW_NONZEROS * self.w.numel()).tolist()
        j_l, r_l = j_r[local, :], r[local]
        j_c = ca.jacobian(g, plan)
        hess_l = 2 * (j_l.T @ j_l)
        grad_l = 2 * (j_l.T @ (r_l - j_l @ plan)) + ca.gradient(linear, plan)
        # the identity rows bound the plan itself: no offset there
        offset = ca.vertcat(g - j_c @ plan, ca.SX.zeros(plan.numel()))
        dense_rows = math.sqrt(2.0) * ca.horzcat(j_r[dense, :], r[dense])
        outputs = [ca.triu(hess_l), grad_l, ca.vertcat(j_c, ca.SX.eye(plan.numel())), offset, dense_rows]
        at = ca.Function("split_qp_at_z", [self.z, self.p, plan], outputs)
        return plan, list(ca.cse(at(z0, p, plan)))

    def condensed_qp_expressions(self, z0: ca.SX, p: ca.SX,
                                 control_horizon: int | None = None) -> tuple[ca.SX, list[ca.SX]]:
        """``(plan, [P, q, A, offset])``: the condensed QP (:meth:`condensed_qp`) as CSE'd
        expressions of the symbol ``plan`` and of ``z0`` and ``p`` (any expressions of the
        caller's symbols, substituted into the problem): :meth:`condensed_split_expressions` with
        its dense part multiplied out.

        Parameters
        ----------
        z0 : casadi.SX
            The initial state (an expression of the caller's symbols).
        p : casadi.SX
            The parameters (an expression of the caller's symbols).
        control_horizon : int or None
            Number of distinct controls in the plan (None: N).

        Returns
        -------
        plan : casadi.SX
            The symbol of the reference plan :math:`W_r`.
        expressions : list of casadi.SX
            ``[P, q, A, offset]``, ``P`` the upper triangle.
        """
        plan, (hess_l, grad_l, a, offset, dense_rows) = self.condensed_split_expressions(z0, p, control_horizon)
        n = plan.numel()
        s_jac, s = dense_rows[:, :n], dense_rows[:, n]
        hess = hess_l + ca.triu(s_jac.T @ s_jac)
        grad = grad_l + s_jac.T @ (s - s_jac @ plan)
        return plan, list(ca.cse([hess, grad, a, offset]))

    def condensed_qp(self, control_horizon: int | None = None, name: str = "condensed_qp") -> ca.Function:
        """The single-shooting QP linearized at a reference plan :math:`W_r`.

        ``(z0, plan, p) -> (P, q, A, offset)`` for :math:`\\min \\tfrac12 W^T P W + q^T W`
        s.t. :math:`l \\le A W \\le u`: ``P`` is the upper triangle of :math:`2 J_r^T J_r`, ``q``
        :math:`2 J_r^T (r - J_r W_r) + \\nabla\\ell`, ``A`` stacks the constraint Jacobian and the
        identity (control bounds), ``offset`` :math:`= c(W_r) - J_c W_r` (zero on the identity
        rows), to subtract from :meth:`qp_row_bounds`. The plan holds ``control_horizon``
        distinct controls (default N), the last one held to the end of the horizon.

        Parameters
        ----------
        control_horizon : int or None
            Number of distinct controls in the plan (None: N).
        name : str
            The Function's name.

        Returns
        -------
        casadi.Function
            ``(z0, plan, p) -> (P, q, A, offset)``.
        """
        z0 = ca.SX.sym("z0", self.z.numel())
        plan, (p_upper, grad, a, offset) = self.condensed_qp_expressions(z0, self.p, control_horizon)
        return ca.Function(name, [z0, plan, self.p], [p_upper, ca.densify(grad), a, ca.densify(offset)],
                           ["z0", "plan", "p"], ["P", "q", "A", "offset"])

    def qp_row_bounds(self, control_horizon: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the rows of :meth:`condensed_qp` (before the offset), the controls' last.

        Parameters
        ----------
        control_horizon : int or None
            Number of distinct controls in the plan (None: N).

        Returns
        -------
        lower, upper : numpy.ndarray
            The stages' row bounds, then the control bounds once per distinct control.
        """
        m = self._control_horizon(control_horizon)
        w_lo, w_hi = self.control_bounds()
        stages = [self.row_bounds(k) for k in range(self.horizon + 1)]
        return (np.concatenate([lo for lo, _ in stages] + [w_lo] * m),
                np.concatenate([hi for _, hi in stages] + [w_hi] * m))
