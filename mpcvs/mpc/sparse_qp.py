r"""The sparse (multiple-shooting) Gauss-Newton QP of a declared optimal control problem.

:class:`SparseQp` is the part of :class:`~mpcvs.mpc.declaration.OptimalControlProblem` that
linearizes the multiple-shooting NLP (:meth:`~mpcvs.mpc.declaration.OptimalControlProblem.nlp`)
at the states :math:`\bar z_k` rolled out from the measured :math:`z_0` over a reference plan
:math:`W_r`, keeping the states as variables: with :math:`y = (w_0, z_1, w_1, \dots, z_N)` (the
variables but :math:`z_0`, fixed), :math:`\bar y` the reference point, :math:`r` the stacked
residuals, :math:`\ell` the linear costs and :math:`g` the rows (dynamics
:math:`z_{k+1} - F(z_k, w_k)`, then the constraint rows of each stage),

.. math::
    \min_y \tfrac12 y^T P y + q^T y \quad\text{s.t.}\quad l - o \le A y \le u - o,\qquad
    P = 2 J_r^T J_r,\; q = 2 J_r^T (r - J_r \bar y) + \nabla \ell,\;
    A = \begin{pmatrix} J_g \\ S_w \end{pmatrix},\; o = \begin{pmatrix} g(\bar y) - J_g \bar y \\ 0 \end{pmatrix},

all evaluated at :math:`\bar y`, :math:`S_w` selecting the controls (their bounds). Because
:math:`\bar y` satisfies the dynamics, eliminating the linearized dynamics rows gives exactly the
condensed QP of :mod:`mpcvs.mpc.condensing` linearized at :math:`W_r` (the chain rule): the two
transcriptions have the same solution :math:`W`. This one keeps the stage structure (each row and
residual involves one or two stages), so its matrices stay sparse -- about a quarter of the
condensed :math:`A`'s nonzeros for N = 10 -- which is what a sparse solver such as OSQP factors
fast; the condensed one is smaller and dense, what an active-set solver such as DAQP wants.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

__all__ = ["SparseQp"]


class SparseQp:
    """The multiple-shooting QP (module docstring); mixed into
    :class:`~mpcvs.mpc.declaration.OptimalControlProblem`, whose ``z``, ``w``, ``p``, ``horizon``,
    ``nlp``, ``nlp_bounds``, ``control_bounds``, ``expand_controls`` and ``rollout`` it uses."""

    horizon: int
    z: Any
    w: Any
    p: Any

    def sparse_qp_expressions(self, z0: ca.SX, p: ca.SX) -> tuple[ca.SX, list[ca.SX]]:
        """``(plan, [P, q, A, offset, point])``: the QP (module docstring) as CSE'd expressions of
        the symbol ``plan`` (N controls) and of ``z0`` and ``p`` (any expressions of the caller's
        symbols); ``point`` is :math:`\\bar y`, the reference in the QP's variables."""
        nlp = self.nlp()  # type: ignore[attr-defined]
        nz = self.z.numel()
        x = nlp["x"]
        y = x[nz:]  # the variables but z_0, in stage order
        r, g = nlp["residual"], nlp["g"]
        j_r = ca.jacobian(r, y)
        j_g = ca.jacobian(g, y)
        hess = 2 * (j_r.T @ j_r)
        grad = 2 * (j_r.T @ (r - j_r @ y)) + ca.gradient(nlp["linear"], y)
        select = ca.sparsify(ca.DM(np.eye(y.numel())[self.sparse_qp_plan_index()]))
        a = ca.vertcat(j_g, select)
        offset = ca.vertcat(g - j_g @ y, ca.SX.zeros(select.size1()))
        at = ca.Function("sparse_qp_at", [x, self.p], [ca.triu(hess), grad, a, offset])
        # the reference point: z_0, then the plan and the states it gives, in stage order
        z0_sym = ca.SX.sym("z0", nz)
        plan = ca.SX.sym("plan", self.w.numel() * self.horizon)
        controls = self.expand_controls(plan, self.horizon)  # type: ignore[attr-defined]
        states = self.rollout(z0_sym, controls)  # type: ignore[attr-defined]
        point = ca.vertcat(*[v for k in range(self.horizon) for v in (states[k], controls[k])], states[-1])
        built = ca.Function("sparse_qp", [z0_sym, self.p, plan], [*at(point, self.p), point[nz:]])
        return plan, list(ca.cse(built(z0, p, plan)))

    def sparse_qp_plan_index(self) -> np.ndarray:
        """Positions of the controls (stage order) in the QP's variables :math:`y`."""
        return np.asarray(self.nlp()["w_all"]) - self.z.numel()  # type: ignore[attr-defined]

    def sparse_qp_row_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the rows of the QP (before the offset): the NLP's rows, then the controls'."""
        bounds = self.nlp_bounds(np.zeros(self.z.numel()))  # type: ignore[attr-defined]
        w_lo, w_hi = self.control_bounds()  # type: ignore[attr-defined]
        return (np.concatenate([bounds["lbg"]] + [w_lo] * self.horizon),
                np.concatenate([bounds["ubg"]] + [w_hi] * self.horizon))
