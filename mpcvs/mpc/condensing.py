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

from typing import Any

import casadi as ca
import numpy as np

from ..errors import ConfigurationError

__all__ = ["SingleShooting"]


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

    def condensed_qp_expressions(self, z0: ca.SX, p: ca.SX,
                                 control_horizon: int | None = None) -> tuple[ca.SX, list[ca.SX]]:
        """``(plan, [P, q, A, offset])``: the condensed QP (:meth:`condensed_qp`) as CSE'd
        expressions of the symbol ``plan`` and of ``z0`` and ``p`` (any expressions of the
        caller's symbols, substituted into the problem).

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
        m = self._control_horizon(control_horizon)
        z, params = self.z, self.p
        plan = ca.SX.sym("plan", self.w.numel() * m)
        controls = self.expand_controls(plan, m)
        states = self.rollout(z, controls)
        residuals, rows, linear = [], [], ca.SX(0)
        for k in range(self.horizon + 1):
            residual, cost, constraint_rows = self._stage(k, states[k], controls[k] if k < self.horizon else None,
                                                          params)
            residuals.append(residual)
            if k < self.horizon:
                linear += cost
            rows += [expr for _, expr in constraint_rows]
        r, g = ca.vertcat(*residuals), ca.vertcat(*rows)
        j_r = ca.jacobian(r, plan)
        j_c = ca.jacobian(g, plan)
        j_g = ca.vertcat(j_c, ca.SX.eye(plan.numel()))
        hess = 2 * (j_r.T @ j_r)
        grad = 2 * (j_r.T @ (r - j_r @ plan)) + ca.gradient(linear, plan)
        # the identity rows bound the plan itself: no offset there
        offset = ca.vertcat(g - j_c @ plan, ca.SX.zeros(plan.numel()))
        at = ca.Function("qp_at_z", [z, params, plan], [ca.triu(hess), grad, j_g, offset])
        return plan, list(ca.cse(at(z0, p, plan)))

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
