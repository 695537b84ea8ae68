r"""The condensed QP formed from its split generated parts, the dense Gram matrix by BLAS.

The compiled Function :meth:`~mpcvs.mpc.ocp.PredictiveProblem.condensed_split_qp` returns, at a
reference plan :math:`W_r`, the condensed QP of :mod:`mpcvs.mpc.condensing` but for the Gram
matrix of its dense residual rows: the sparse part :math:`P_l` (upper triangle) and :math:`q_l`,
the scaled dense rows :math:`s = \sqrt2\, r_d` and their Jacobian :math:`S = \sqrt2\, J_d`
(:meth:`~mpcvs.mpc.condensing.SingleShooting.condensed_split_expressions`), and the rows
:math:`A` and offsets as they are. :class:`CondensedAssembly` completes, in preallocated buffers,

.. math::
    P = P_l + S^T S,\qquad q = q_l + S^T (s - S W_r),

in the layout :class:`~mpcvs.mpc.qp_solvers.QpLayout` reads (the nonzeros of the upper triangle
of :math:`P` in a CSC pattern). :math:`S^T S` is formed by blocks of rows: each block only over the
columns its rows reach (the predicted features depend on the earlier controls only, so
:math:`S` is a staircase) and small enough that OpenBLAS computes it on the calling thread (its
threads, woken for larger products, cost milliseconds on a loaded 2-core machine: measured 1.1 ms
against 0.05 ms for the 340 x 60 product of the reference problem).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .qp_solvers import dense_index

__all__ = ["CondensedAssembly", "BLOCK_SIZE"]

#: Largest rows x columns^2 of one block product: measured here (OpenBLAS 0.3.31), S^T S runs on the
#: calling thread up to 432,000 and on OpenBLAS's threads from 540,000 (0.03 against 0.1-0.8 ms).
BLOCK_SIZE = 400_000


def _pattern(sparsity: ca.Sparsity) -> tuple:
    """``(shape, colind, row)`` of a CasADi sparsity (the form of ``output_sparsity``)."""
    return (sparsity.shape, np.array(sparsity.colind(), dtype=np.int64), np.array(sparsity.row(), dtype=np.int64))


def _ones(pattern: tuple) -> ca.DM:
    (rows, cols), colind, row = pattern
    return ca.DM(ca.Sparsity(int(rows), int(cols), [int(i) for i in colind], [int(i) for i in row]), 1.0)


def _blocks(reach: np.ndarray, limit: int) -> list[tuple[int, int, int]]:
    """Consecutive row blocks ``(first, end, columns)`` with ``rows * columns^2 <= limit`` (at
    least one row each), ``columns`` the largest ``reach`` of the block's rows."""
    blocks, first = [], 0
    while first < reach.size:
        end, columns = first + 1, int(reach[first])
        while end < reach.size and (end + 1 - first) * max(columns, int(reach[end])) ** 2 <= limit:
            columns = max(columns, int(reach[end]))
            end += 1
        blocks.append((first, end, columns))
        first = end
    return blocks


class CondensedAssembly:
    """Completes the condensed QP from its split parts (module docstring).

    Parameters
    ----------
    pl_pattern, s_pattern : tuple
        CSC patterns ``(shape, colind, row)`` of :math:`P_l` and :math:`S` (the compiled
        Function's ``output_sparsity``).
    block_size : int
        :data:`BLOCK_SIZE`.

    Attributes
    ----------
    p_pattern : tuple
        The pattern of the upper triangle of :math:`P` (that of :math:`P_l` and of the structural
        product :math:`S^T S`).
    """

    def __init__(self, pl_pattern: tuple, s_pattern: tuple, block_size: int = BLOCK_SIZE):
        n, (n_s, n_cols) = pl_pattern[0][1], s_pattern[0]
        if n_cols != n:
            raise ValueError(f"s_pattern: {n_cols} columns, P_l has {n}")
        s_ones = _ones(s_pattern)
        self.p_pattern = _pattern(ca.triu(_ones(pl_pattern) + ca.mtimes(s_ones.T, s_ones)).sparsity())
        self._p_index = dense_index(self.p_pattern)
        # where the nonzeros of P_l are among those of P
        position = {int(i): k for k, i in enumerate(self._p_index)}
        self._pl_at = np.array([position[int(i)] for i in dense_index(pl_pattern)], dtype=np.int64)
        self._s_index = dense_index(s_pattern)
        (_, cols), colind, row = s_pattern
        column = np.repeat(np.arange(cols), np.diff(colind))
        reach = np.zeros(n_s, dtype=np.int64)  # 1 + the last column of each row of S
        np.maximum.at(reach, row, column + 1)
        # each block of rows of S, over the columns it reaches, contiguous in one buffer
        blocks = [b for b in _blocks(reach, block_size) if b[2] > 0]
        starts = np.cumsum([0] + [(end - first) * columns for first, end, columns in blocks])
        self._store = np.zeros(int(starts[-1]))
        self._s_index = np.empty(row.size, dtype=np.int64)
        self._blocks = []
        for (first, end, columns), at in zip(blocks, starts):
            mine = (row >= first) & (row < end)
            self._s_index[mine] = at + (row[mine] - first) * columns + column[mine]
            self._blocks.append((self._store[at: at + (end - first) * columns].reshape(end - first, columns),
                                 slice(0, columns), np.zeros((columns, columns)), np.zeros(end - first),
                                 np.zeros(columns), slice(first, end)))
        # the block over every column (if any) writes the Gram matrix, the others add to it
        self._blocks.sort(key=lambda b: -b[1].stop)
        self._first_full = bool(self._blocks) and self._blocks[0][1].stop == n
        self._gram = np.zeros((n, n))
        self._gram_flat = self._gram.reshape(-1)
        self.p_nz = np.zeros(self._p_index.size)
        self.q = np.zeros(n)

    def __call__(self, pl_nz: np.ndarray, q_l: np.ndarray, s: np.ndarray, s_nz: np.ndarray,
                 plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(P nonzeros, q)`` at the reference plan ``plan`` (buffers reused by the next call)."""
        gram, q = self._gram, self.q
        self._store[self._s_index] = s_nz
        q[:] = q_l
        if not self._first_full:
            gram.fill(0.0)
        for i, (block, columns, out, residual, part, rows) in enumerate(self._blocks):
            if i == 0 and self._first_full:
                np.dot(block.T, block, out=gram)
            else:
                np.dot(block.T, block, out=out)
                gram[columns, columns] += out
            np.dot(block, plan[columns], out=residual)
            np.subtract(s[rows], residual, out=residual)
            np.dot(block.T, residual, out=part)
            q[columns] += part
        np.take(self._gram_flat, self._p_index, out=self.p_nz)
        self.p_nz[self._pl_at] += pl_nz
        return self.p_nz, self.q
