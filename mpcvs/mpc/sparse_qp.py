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

all evaluated at :math:`\bar y`, :math:`S_w` selecting the controls (their bounds). A *copy
state* -- a state part whose next value is a control, such as the previous twist of the rate
limits or a slack -- is that control of the previous stage: it is replaced by it, and its dynamics
rows (identically zero) are left out, so :math:`y` holds the other states only. Because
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

__all__ = ["SparseQp", "gauss_newton_qp"]


def gauss_newton_qp(r: ca.SX, g: ca.SX, linear: ca.SX, y: ca.SX, plan: np.ndarray) -> list[ca.SX]:
    """The Gauss-Newton QP in the variables ``y`` (module docstring).

    :math:`P = 2 J_r^T J_r`, :math:`q = 2 J_r^T (r - J_r y) + \\nabla \\ell`,
    :math:`A = (J_g;\\ S_w)`, :math:`o = (g - J_g y;\\ 0)`, all at the point ``y``.

    Parameters
    ----------
    r : casadi.SX
        The stacked residuals.
    g : casadi.SX
        The constraint rows.
    linear : casadi.SX
        The linear cost :math:`\\ell` (a scalar).
    y : casadi.SX
        The QP's variables (symbols).
    plan : numpy.ndarray
        Positions of the controls in ``y``, bounded by the last rows of ``A``.

    Returns
    -------
    list of casadi.SX
        ``[triu(P), q, A, offset]``.
    """
    j_r = ca.jacobian(r, y)
    j_g = ca.jacobian(g, y)
    hess = 2 * (j_r.T @ j_r)
    grad = 2 * (j_r.T @ (r - j_r @ y)) + ca.gradient(linear, y)
    select = ca.sparsify(ca.DM(np.eye(y.numel())[plan]))
    a = ca.vertcat(j_g, select)
    offset = ca.vertcat(g - j_g @ y, ca.SX.zeros(select.size1()))
    return [ca.triu(hess), grad, a, offset]


class SparseQp:
    """The multiple-shooting QP (module docstring); mixed into
    :class:`~mpcvs.mpc.declaration.OptimalControlProblem`, whose ``z``, ``w``, ``p``, ``horizon``,
    ``nlp``, ``nlp_bounds``, ``control_bounds``, ``expand_controls`` and ``rollout`` it uses."""

    horizon: int
    z: Any
    w: Any
    p: Any

    def _sparse_qp_structure(self) -> dict[str, Any]:
        """The variables :math:`y` and the rows of the QP (built once): which variables of the NLP
        are kept, which copy states are replaced by the controls they copy, which rows are kept."""
        cache = self._build()  # type: ignore[attr-defined]
        if "sparse_qp" in cache:
            return cache["sparse_qp"]
        nlp = self.nlp()  # type: ignore[attr-defined]
        n, nz = self.horizon, self.z.numel()
        z_index, w_index = nlp["z_index"], nlp["w_index"]
        following = cache["dynamics"](self.z, self.w, self.p)
        copies = {i: j for i in range(nz) for j in range(self.w.numel()) if ca.is_equal(following[i], self.w[j])}
        gone, by, dropped_rows = [], [], []
        for k in range(1, n + 1):
            for i, j in copies.items():
                gone.append(z_index[k][i])
                by.append(w_index[k - 1][j])
                dropped_rows.append(nlp["groups"][k - 1]["dynamics"][i])
        removed = set(gone) | set(range(nz))  # z_0 is fixed
        kept = np.array([v for v in range(nlp["x"].numel()) if v not in removed], dtype=np.int64)
        position = {v: i for i, v in enumerate(kept)}
        rows = np.setdiff1d(np.arange(nlp["g"].numel()), dropped_rows)
        cache["sparse_qp"] = {"kept": kept, "gone": np.array(gone, dtype=np.int64), "by": np.array(by, dtype=np.int64),
                              "rows": rows, "plan": np.array([position[v] for v in nlp["w_all"]], dtype=np.int64)}
        return cache["sparse_qp"]

    def sparse_qp_expressions(self, z0: ca.SX, p: ca.SX) -> tuple[ca.SX, list[ca.SX]]:
        """``(plan, [P, q, A, offset, point])``: the QP (module docstring) as CSE'd expressions of
        the symbol ``plan`` (N controls) and of ``z0`` and ``p`` (any expressions of the caller's
        symbols); ``point`` is :math:`\\bar y`, the reference in the QP's variables.

        Parameters
        ----------
        z0 : casadi.SX
            The measured initial state (an expression of the caller's symbols).
        p : casadi.SX
            The parameters (an expression of the caller's symbols).

        Returns
        -------
        plan : casadi.SX
            The symbol of the reference plan :math:`W_r` (N controls).
        expressions : list of casadi.SX
            ``[P, q, A, offset, point]``.
        """
        nlp = self.nlp()  # type: ignore[attr-defined]
        st = self._sparse_qp_structure()
        x = nlp["x"]
        y = x[st["kept"].tolist()]
        # copy states (a state whose next value is a control, e.g. the previous twist) are that control
        r, g, linear = ca.substitute([nlp["residual"], nlp["g"][st["rows"].tolist()], nlp["linear"]],
                                     [x[st["gone"].tolist()]], [x[st["by"].tolist()]])
        at = ca.Function("sparse_qp_at", [x, self.p], gauss_newton_qp(r, g, linear, y, st["plan"]))
        return self.qp_at_rollout(at, st["kept"], z0, p)

    def qp_at_rollout(self, at: ca.Function, kept: np.ndarray, z0: ca.SX, p: ca.SX) -> tuple[ca.SX, list[ca.SX]]:
        """``(plan, [*at(point, p), point[kept]])`` as CSE'd expressions of the symbol ``plan``:
        the QP ``at(x, p)`` of the NLP's variables evaluated at the reference point -- z_0, then
        the plan and the states it gives, in stage order.

        Parameters
        ----------
        at : casadi.Function
            ``(x, p) -> QP matrices`` of the NLP's variables ``x``.
        kept : numpy.ndarray
            Positions in ``x`` of the QP's variables.
        z0 : casadi.SX
            The measured initial state (an expression of the caller's symbols).
        p : casadi.SX
            The parameters (an expression of the caller's symbols).

        Returns
        -------
        plan : casadi.SX
            The symbol of the reference plan (N controls).
        expressions : list of casadi.SX
            The outputs of ``at`` at the rolled-out point, then that point's ``kept`` entries.
        """
        z0_sym = ca.SX.sym("z0", self.z.numel())
        plan = ca.SX.sym("plan", self.w.numel() * self.horizon)
        controls = self.expand_controls(plan, self.horizon)  # type: ignore[attr-defined]
        states = self.rollout(z0_sym, controls)  # type: ignore[attr-defined]
        point = ca.vertcat(*[v for k in range(self.horizon) for v in (states[k], controls[k])], states[-1])
        built = ca.Function("qp_at_rollout", [z0_sym, self.p, plan], [*at(point, self.p), point[kept.tolist()]])
        return plan, list(ca.cse(built(z0, p, plan)))

    def sparse_qp_plan_index(self) -> np.ndarray:
        """Positions of the controls in the QP's variables.

        Returns
        -------
        numpy.ndarray
            The index in :math:`y` of each control entry, in stage order.
        """
        return self._sparse_qp_structure()["plan"]

    def sparse_qp_row_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the rows of the QP (before the offset).

        Returns
        -------
        lower, upper : numpy.ndarray
            The bounds of the NLP's rows kept, then the control bounds of each stage.
        """
        bounds = self.nlp_bounds(np.zeros(self.z.numel()))  # type: ignore[attr-defined]
        rows = self._sparse_qp_structure()["rows"]
        w_lo, w_hi = self.control_bounds()  # type: ignore[attr-defined]
        return (np.concatenate([bounds["lbg"][rows]] + [w_lo] * self.horizon),
                np.concatenate([bounds["ubg"][rows]] + [w_hi] * self.horizon))
