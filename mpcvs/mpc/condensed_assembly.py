r"""The condensed QP formed from its split generated parts, the dense Gram matrix by BLAS.

The compiled Function :meth:`~mpcvs.mpc.ocp.PredictiveProblem.condensed_split_qp` returns, at a
reference plan :math:`W_r`, the condensed QP of :mod:`mpcvs.mpc.condensing` but for the Gram
matrix of its dense residual rows: the sparse part :math:`P_l` (upper triangle) and :math:`q_l`,
the rows :math:`A` and offsets as they are, and the dense rows :math:`R = (S \; s)`, their scaled
Jacobian and values (:meth:`~mpcvs.mpc.condensing.SingleShooting.condensed_split_expressions`).
:class:`CondensedAssembly` completes, in preallocated buffers, with :math:`G = R^T R` (one BLAS
product per block of rows),

.. math::
    P = P_l + G_{SS},\qquad q = q_l + G_{Ss} - G_{SS} W_r,\qquad
    G = \begin{pmatrix} S^T S & S^T s \\ s^T S & s^T s \end{pmatrix},

in the layout :class:`~mpcvs.mpc.qp_solvers.QpLayout` reads (the nonzeros of the upper triangle
of :math:`P` in a CSC pattern: dense, with :math:`P_l`'s positions among them). The blocks of rows
are small enough that OpenBLAS computes each product on the calling thread: its threads, woken for
larger products, cost milliseconds on a loaded 2-core machine (measured: 1.1 ms against 0.05 ms
for the 340 x 60 product of a first version on the reference problem).
"""

from __future__ import annotations

import numpy as np

from .qp_solvers import dense_index

__all__ = ["CondensedAssembly", "BLOCK_SIZE"]

#: Largest rows x columns^2 of one block product: measured here (OpenBLAS 0.3.31), a product runs
#: on the calling thread up to 432,000 and on OpenBLAS's threads from 540,000 (0.03 against
#: 0.1-0.8 ms on the loaded machine).
BLOCK_SIZE = 400_000


class CondensedAssembly:
    """Completes the condensed QP from its split parts (module docstring).

    Parameters
    ----------
    pl_pattern : tuple
        CSC pattern ``(shape, colind, row)`` of :math:`P_l` (the compiled Function's
        ``output_sparsity``).
    dense_rows : int
        Rows of :math:`R` (its columns: the variables and :math:`s`).
    block_size : int
        :data:`BLOCK_SIZE`.

    Attributes
    ----------
    p_pattern : tuple
        The pattern of the upper triangle of :math:`P`: dense, or that of :math:`P_l` when there
        are no dense rows.
    """

    def __init__(self, pl_pattern: tuple, dense_rows: int, block_size: int = BLOCK_SIZE):
        n = int(pl_pattern[0][1])
        self.n = n
        self.shape = (int(dense_rows), n + 1)
        if dense_rows == 0:
            self.p_pattern = pl_pattern
            p_rows, p_cols = pl_pattern[2], np.repeat(np.arange(n), np.diff(pl_pattern[1]))
        else:
            p_cols, p_rows = np.nonzero(np.tril(np.ones((n, n), dtype=bool)))  # CSC order of the upper triangle
            colind = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])
            self.p_pattern = ((n, n), colind.astype(np.int64), p_rows.astype(np.int64))
        self._p_index = p_rows * (n + 1) + p_cols  # in G, n + 1 wide
        position = {int(i): k for k, i in enumerate(dense_index(self.p_pattern))}
        self._pl_at = np.array([position[int(i)] for i in dense_index(pl_pattern)], dtype=np.int64)
        rows_per_block = max(1, block_size // (n + 1) ** 2)
        self._blocks = [slice(first, min(first + rows_per_block, dense_rows))
                        for first in range(0, dense_rows, rows_per_block)]
        self._gram = np.zeros((n + 1, n + 1))
        self._part = np.zeros((n + 1, n + 1))
        self._gram_flat = self._gram.reshape(-1)
        self._hessian_w = np.zeros(n)
        self.p_nz = np.zeros(self._p_index.size)
        self.q = np.zeros(n)

    def __call__(self, pl_nz: np.ndarray, q_l: np.ndarray, dense_rows: np.ndarray,
                 plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(P nonzeros, q)`` at the reference plan ``plan`` from the outputs ``P_l``, ``q_l``
        and ``R`` (column by column) of the compiled Function (buffers reused by the next call)."""
        n, gram = self.n, self._gram
        rows = dense_rows.reshape(self.shape, order="F")
        for i, block in enumerate(self._blocks):
            part = rows[block]
            if i == 0:
                np.dot(part.T, part, out=gram)
            else:
                np.dot(part.T, part, out=self._part)
                gram += self._part
        if not self._blocks:
            self.q[:] = q_l
            self.p_nz[:] = pl_nz
            return self.p_nz, self.q
        np.take(self._gram_flat, self._p_index, out=self.p_nz)
        self.p_nz[self._pl_at] += pl_nz
        np.dot(gram[:n, :n], plan, out=self._hessian_w)
        np.add(q_l, gram[:n, n], out=self.q)
        self.q -= self._hessian_w
        return self.p_nz, self.q
