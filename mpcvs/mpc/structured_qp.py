r"""The stage-structured Gauss-Newton QP of a declared optimal control problem.

:func:`structured_qp_expressions` linearizes the multiple-shooting NLP of the declaration
(:meth:`~mpcvs.mpc.declaration.OptimalControlProblem.nlp`) at the states :math:`\bar z_k` rolled
out from the measured :math:`z_0` over a reference plan :math:`W_r`, as the sparse QP of
:mod:`mpcvs.mpc.sparse_qp` does, but keeps every state -- the copy states included -- so that each
row involves one stage and the next state only: with :math:`y = (w_0, z_1, w_1, \dots, z_N)`
(:math:`z_0` fixed and eliminated) the QP is

.. math::
    \min_y \tfrac12 y^T P y + q^T y \quad\text{s.t.}\quad l - o \le A y \le u - o,\qquad
    P = 2 J_r^T J_r,\; q = 2 J_r^T (r - J_r \bar y) + \nabla \ell,\;
    A = \begin{pmatrix} J_g \\ S_w \end{pmatrix},\; o = \begin{pmatrix} g(\bar y) - J_g \bar y \\ 0 \end{pmatrix},

the rows :math:`g` in stage order -- stage k's dynamics written :math:`F(z_k, w_k) - z_{k+1} = 0`
(the :math:`-I` on the next state that HPIPM's form wants), then its constraint rows -- and
:math:`S_w` selecting the controls (their bounds). :math:`P` is block diagonal by stage (every
residual is stage-wise) and :math:`J_g` block bidiagonal: the OCP QP form

.. math::
    \min \sum_k \tfrac12 (w_k, z_k)^T H_k (w_k, z_k) + h_k^T (w_k, z_k) \quad\text{s.t.}\quad
    z_{k+1} = A_k z_k + B_k w_k + b_k,\; \underline d_k \le C_k z_k + D_k w_k \le \overline d_k

that a Riccati-recursion solver such as HPIPM (the solver behind acados) solves in :math:`O(N)`
operations, against :math:`O(N^3)` for the dense condensed QP of :mod:`mpcvs.mpc.condensing`.
Because :math:`\bar y` satisfies the dynamics, eliminating the dynamics rows gives that condensed
QP exactly (the chain rule): the transcriptions have the same solution. The generated code of the
linearization evaluates each stage's derivatives once (the Jacobians are sparse; nothing is
multiplied across stages), so its cost too grows linearly with N.

``transcription="structured"`` of :class:`~mpcvs.mpc.qp.QpMpc` solves it with any of its back
ends. HPIPM through CasADi 3.8's ``conic`` interface (``N``, ``nx = [0, nz, ...]``,
``nu = [nw, ..., 0]``, ``ng`` per stage) was tried on the reference problem and is not offered: it
took 0.25-1 ms per interior-point iteration (its source allocates the HPIPM workspace at every
call and boxes every variable), 1.5-12 ms per QP against 0.3-0.5 ms for DAQP on
the condensed QP, and from the second step on returned "success" with the model states' dynamics
rows violated by 0.03 (this QP solved by Clarabel agreed with the condensed QP to 1e-10); the
same library (CasADi's libhpipm) called through its C API, the stage blocks set one by one, stopped
on its minimum step length in its speed and robust modes. DAQP on this QP (240 variables at N = 10 instead of 60)
takes 40 to 90 ms per step: the form waits for a Riccati solver that works.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from .sparse_qp import gauss_newton_qp


__all__ = ["StructuredQp", "structured_qp_structure", "structured_qp_expressions", "structured_qp_row_bounds"]

class StructuredQp(dict):
    """The stage structure of the QP (:func:`structured_qp_structure`): ``nx``, ``nu``, ``ng``
    per stage (a Riccati solver's dimensions), ``kept`` (the NLP's variables kept: all but :math:`z_0`), ``sign``
    (-1 on the dynamics rows), ``plan`` (positions of the controls in :math:`y`)."""


def structured_qp_structure(ocp: Any) -> StructuredQp:
    """The stage sizes and index maps of the structured QP of a declaration.

    Parameters
    ----------
    ocp : OptimalControlProblem
        The declaration; the result is cached in its build cache.

    Returns
    -------
    StructuredQp
        ``nx``, ``nu``, ``ng`` per stage, ``kept``, ``sign`` and ``plan`` (:class:`StructuredQp`).
    """
    cache = ocp._build()
    if "structured_qp" in cache:
        return cache["structured_qp"]
    nlp = ocp.nlp()
    n, nz, nw = ocp.horizon, ocp.z.numel(), ocp.w.numel()
    groups = nlp["groups"]
    ng = [int(sum(idx.size for name, idx in groups[k].items() if name != "dynamics")) for k in range(n + 1)]
    sign = np.ones(nlp["g"].numel())
    for k in range(n):
        sign[groups[k]["dynamics"]] = -1.0
    kept = np.setdiff1d(np.arange(nlp["x"].numel()), nlp["z_index"][0])
    position = np.full(nlp["x"].numel(), -1, dtype=np.int64)
    position[kept] = np.arange(kept.size)
    structure = StructuredQp(nx=[0] + [nz] * n, nu=[nw] * n + [0], ng=ng, kept=kept, sign=sign,
                             plan=position[nlp["w_all"]])
    cache["structured_qp"] = structure
    return structure


def structured_qp_expressions(ocp: Any, z0: ca.SX, p: ca.SX) -> tuple[ca.SX, list[ca.SX]]:
    """``(plan, [P, q, A, offset, point])``: the structured QP (module docstring) of the
    declaration ``ocp`` as CSE'd expressions of the symbol ``plan`` (N controls) and of ``z0`` and
    ``p`` (expressions of the caller's symbols). ``P`` is the upper triangle of the Hessian,
    ``point`` :math:`\\bar y`.

    Parameters
    ----------
    ocp : OptimalControlProblem
        The declaration.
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
    nlp = ocp.nlp()
    st = structured_qp_structure(ocp)
    x = nlp["x"]
    y = x[st["kept"].tolist()]
    r = nlp["residual"]
    g = nlp["g"] * ca.DM(st["sign"])
    at = ca.Function("structured_qp_at", [x, nlp["p"]], gauss_newton_qp(r, g, nlp["linear"], y, st["plan"]))
    return ocp.qp_at_rollout(at, st["kept"], z0, p)


def structured_qp_row_bounds(ocp: Any) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the rows of the structured QP (before the offset).

    Parameters
    ----------
    ocp : OptimalControlProblem
        The declaration.

    Returns
    -------
    lower, upper : numpy.ndarray
        The NLP's row bounds (zero on the dynamics rows), then the control bounds of each stage.
    """
    bounds = ocp.nlp_bounds(np.zeros(ocp.z.numel()))
    w_lo, w_hi = ocp.control_bounds()
    return (np.concatenate([bounds["lbg"]] + [w_lo] * ocp.horizon),
            np.concatenate([bounds["ubg"]] + [w_hi] * ocp.horizon))
