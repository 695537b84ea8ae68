"""The two array back ends every kernel of mpcvs is written against: NumPy and CasADi.

Each formula of the package (a rotation, a projection, an interaction matrix ...) is written once,
as a function of its inputs, using only arithmetic operators, indexing and the operations of the
namespace returned by :func:`ops_for`. Called with NumPy arrays it returns NumPy arrays; called with
CasADi ``SX``/``MX`` symbols it returns the CasADi expression, which the predictive controllers
differentiate and the classical laws compile to C (:mod:`mpcvs.compiled`).

Conventions shared by both back ends: a vector is indexed ``v[i]`` (a NumPy 1-D array, a CasADi
column); ``matrix(rows)`` builds a 2-D array from nested lists of scalars; ``@`` multiplies.
"""

from __future__ import annotations

from typing import Any, Sequence

import casadi as ca
import numpy as np

__all__ = ["ops_for", "is_symbolic", "NumpyOps", "CasadiOps"]

_SYMBOLIC_TYPES = (ca.SX, ca.MX)


def is_symbolic(*values: Any) -> bool:
    """True when any argument is a CasADi ``SX`` or ``MX`` expression.

    Parameters
    ----------
    *values : object
        Values to inspect.

    Returns
    -------
    bool
        Whether any is symbolic.
    """
    return any(isinstance(v, _SYMBOLIC_TYPES) for v in values)


class NumpyOps:
    """Operations on numbers (NumPy arrays and floats)."""

    symbolic = False
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    sqrt = staticmethod(np.sqrt)
    exp = staticmethod(np.exp)
    log = staticmethod(np.log)
    atan2 = staticmethod(np.arctan2)
    fabs = staticmethod(np.abs)
    fmax = staticmethod(np.maximum)
    fmin = staticmethod(np.minimum)
    mmax = staticmethod(np.max)
    mmin = staticmethod(np.min)

    @staticmethod
    def where(condition: Any, if_true: Any, if_false: Any) -> Any:
        """Element-wise choice; both branches are evaluated, so keep them finite.

        Parameters
        ----------
        condition : array_like
            Element-wise condition.
        if_true : array_like
            Value where it holds.
        if_false : array_like
            Value where it does not.

        Returns
        -------
        numpy.ndarray
            The element-wise choice.
        """
        if isinstance(condition, (bool, np.bool_)):
            return if_true if condition else if_false
        return np.where(condition, if_true, if_false)

    @staticmethod
    def matrix(rows: Sequence[Sequence[Any]]) -> np.ndarray:
        """A 2-D matrix from nested lists of scalars.

        Parameters
        ----------
        rows : sequence of sequence
            The rows, each a sequence of scalars (numbers or expressions).

        Returns
        -------
        numpy.ndarray
            The matrix.
        """
        return np.array(rows, dtype=float)

    @staticmethod
    def vector(items: Sequence[Any]) -> np.ndarray:
        """A vector (a 1-D array or a CasADi column) from scalars.

        Parameters
        ----------
        items : sequence
            The entries.

        Returns
        -------
        numpy.ndarray
            The vector.
        """
        return np.array(items, dtype=float)

    @staticmethod
    def vcat(blocks: Sequence[Any]) -> np.ndarray:
        """Stack blocks vertically.

        Parameters
        ----------
        blocks : sequence of array_like
            The blocks, with equal numbers of columns.

        Returns
        -------
        numpy.ndarray
            The stacked matrix.
        """
        return np.concatenate([np.atleast_1d(b) if np.ndim(b) < 2 else b for b in blocks], axis=0)

    @staticmethod
    def hcat(blocks: Sequence[Any]) -> np.ndarray:
        """Stack blocks horizontally.

        Parameters
        ----------
        blocks : sequence of array_like
            The blocks, with equal numbers of rows.

        Returns
        -------
        numpy.ndarray
            The stacked matrix.
        """
        return np.hstack(blocks)

    @staticmethod
    def block(rows: Sequence[Sequence[Any]]) -> np.ndarray:
        """A block matrix from nested lists of blocks.

        Parameters
        ----------
        rows : sequence of sequence
            Block rows.

        Returns
        -------
        numpy.ndarray
            The assembled matrix.
        """
        return np.block([list(r) for r in rows])

    @staticmethod
    def dot(a: Any, b: Any) -> Any:
        """Inner product of two vectors.

        Parameters
        ----------
        a, b : array_like
            Vectors of equal length.

        Returns
        -------
        float or numpy.ndarray
            :math:`a^T b`.
        """
        return np.dot(a, b)

    @staticmethod
    def cross(a: Any, b: Any) -> np.ndarray:
        r"""Cross product of two 3-vectors.

        Parameters
        ----------
        a, b : array_like
            3-vectors.

        Returns
        -------
        numpy.ndarray
            :math:`a \times b`.
        """
        return np.cross(a, b)

    @staticmethod
    def eye(n: int) -> np.ndarray:
        """Identity matrix.

        Parameters
        ----------
        n : int
            Size.

        Returns
        -------
        numpy.ndarray
            The n x n identity.
        """
        return np.eye(n)

    @staticmethod
    def zeros(rows: int, cols: int = 1) -> np.ndarray:
        """Matrix of zeros.

        Parameters
        ----------
        rows : int
            Number of rows.
        cols : int, optional
            Number of columns.

        Returns
        -------
        numpy.ndarray
            The zero matrix.
        """
        return np.zeros((rows, cols)) if cols > 1 else np.zeros(rows)

    @staticmethod
    def solve(a: Any, b: Any) -> np.ndarray:
        """Solve the linear system a x = b.

        Parameters
        ----------
        a : array_like
            Square matrix.
        b : array_like
            Right-hand side.

        Returns
        -------
        numpy.ndarray
            The solution x.
        """
        return np.linalg.solve(a, b)

    @staticmethod
    def trace(a: Any) -> Any:
        """Trace of a square matrix.

        Parameters
        ----------
        a : array_like
            Square matrix.

        Returns
        -------
        float or numpy.ndarray
            The sum of its diagonal.
        """
        return np.trace(a)

    @staticmethod
    def sumsqr(a: Any) -> Any:
        r"""Sum of the squares of all entries.

        Parameters
        ----------
        a : array_like
            Array.

        Returns
        -------
        float or numpy.ndarray
            :math:`\sum_{ij} a_{ij}^2`.
        """
        return float(np.dot(np.ravel(a), np.ravel(a)))


class CasadiOps:
    """Operations on CasADi symbols (``SX`` or ``MX``)."""

    symbolic = True
    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)
    sqrt = staticmethod(ca.sqrt)
    exp = staticmethod(ca.exp)
    log = staticmethod(ca.log)
    atan2 = staticmethod(ca.atan2)
    fabs = staticmethod(ca.fabs)
    fmax = staticmethod(ca.fmax)
    fmin = staticmethod(ca.fmin)
    mmax = staticmethod(ca.mmax)
    mmin = staticmethod(ca.mmin)

    @staticmethod
    def where(condition: Any, if_true: Any, if_false: Any) -> Any:
        """``if_else``; the branch not taken contributes exactly zero, even if it is NaN there.

        Parameters
        ----------
        condition : casadi.SX, casadi.MX or number
            Element-wise condition.
        if_true : casadi.SX, casadi.MX or number
            Value where it holds.
        if_false : casadi.SX, casadi.MX or number
            Value where it does not.

        Returns
        -------
        casadi.SX or casadi.MX
            The element-wise choice.
        """
        return ca.if_else(condition, if_true, if_false)

    @staticmethod
    def matrix(rows: Sequence[Sequence[Any]]) -> Any:
        """A 2-D matrix from nested lists of scalars.

        Parameters
        ----------
        rows : sequence of sequence
            The rows, each a sequence of scalars (numbers or expressions).

        Returns
        -------
        casadi.SX or casadi.MX
            The matrix.
        """
        return ca.vertcat(*[ca.horzcat(*row) for row in rows])

    @staticmethod
    def vector(items: Sequence[Any]) -> Any:
        """A vector (a 1-D array or a CasADi column) from scalars.

        Parameters
        ----------
        items : sequence
            The entries.

        Returns
        -------
        casadi.SX or casadi.MX
            The vector.
        """
        return ca.vertcat(*items)

    @staticmethod
    def vcat(blocks: Sequence[Any]) -> Any:
        """Stack blocks vertically.

        Parameters
        ----------
        blocks : sequence of casadi.SX, casadi.MX or number
            The blocks, with equal numbers of columns.

        Returns
        -------
        casadi.SX or casadi.MX
            The stacked matrix.
        """
        return ca.vertcat(*blocks)

    @staticmethod
    def hcat(blocks: Sequence[Any]) -> Any:
        """Stack blocks horizontally.

        Parameters
        ----------
        blocks : sequence of casadi.SX, casadi.MX or number
            The blocks, with equal numbers of rows.

        Returns
        -------
        casadi.SX or casadi.MX
            The stacked matrix.
        """
        return ca.horzcat(*blocks)

    @staticmethod
    def block(rows: Sequence[Sequence[Any]]) -> Any:
        """A block matrix from nested lists of blocks.

        Parameters
        ----------
        rows : sequence of sequence
            Block rows.

        Returns
        -------
        casadi.SX or casadi.MX
            The assembled matrix.
        """
        return ca.blockcat([list(r) for r in rows])

    @staticmethod
    def dot(a: Any, b: Any) -> Any:
        """Inner product of two vectors.

        Parameters
        ----------
        a, b : casadi.SX, casadi.MX or number
            Vectors of equal length.

        Returns
        -------
        float or casadi.SX or casadi.MX
            :math:`a^T b`.
        """
        return ca.dot(a, b)

    @staticmethod
    def cross(a: Any, b: Any) -> Any:
        r"""Cross product of two 3-vectors.

        Parameters
        ----------
        a, b : casadi.SX, casadi.MX or number
            3-vectors.

        Returns
        -------
        casadi.SX or casadi.MX
            :math:`a \times b`.
        """
        return ca.cross(a, b)

    @staticmethod
    def eye(n: int) -> Any:
        """Identity matrix.

        Parameters
        ----------
        n : int
            Size.

        Returns
        -------
        casadi.SX or casadi.MX
            The n x n identity.
        """
        return ca.DM.eye(n)

    @staticmethod
    def zeros(rows: int, cols: int = 1) -> Any:
        """Matrix of zeros.

        Parameters
        ----------
        rows : int
            Number of rows.
        cols : int, optional
            Number of columns.

        Returns
        -------
        casadi.SX or casadi.MX
            The zero matrix.
        """
        return ca.DM.zeros(rows, cols)

    @staticmethod
    def solve(a: Any, b: Any) -> Any:
        """Solve the linear system a x = b.

        Parameters
        ----------
        a : casadi.SX, casadi.MX or number
            Square matrix.
        b : casadi.SX, casadi.MX or number
            Right-hand side.

        Returns
        -------
        casadi.SX or casadi.MX
            The solution x.
        """
        return ca.solve(a, b)

    @staticmethod
    def trace(a: Any) -> Any:
        """Trace of a square matrix.

        Parameters
        ----------
        a : casadi.SX, casadi.MX or number
            Square matrix.

        Returns
        -------
        float or casadi.SX or casadi.MX
            The sum of its diagonal.
        """
        return ca.trace(a)

    @staticmethod
    def sumsqr(a: Any) -> Any:
        r"""Sum of the squares of all entries.

        Parameters
        ----------
        a : casadi.SX, casadi.MX or number
            Array.

        Returns
        -------
        float or casadi.SX or casadi.MX
            :math:`\sum_{ij} a_{ij}^2`.
        """
        return ca.sumsqr(a)


def ops_for(*values: Any) -> type[NumpyOps] | type[CasadiOps]:
    """The back end for these arguments: CasADi if any is symbolic, NumPy otherwise.

    Parameters
    ----------
    *values : object
        The arguments of a kernel.

    Returns
    -------
    type
        :class:`CasadiOps` or :class:`NumpyOps`.
    """
    return CasadiOps if is_symbolic(*values) else NumpyOps
