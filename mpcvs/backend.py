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
    """True when any argument is a CasADi ``SX`` or ``MX`` expression."""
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
        """Element-wise choice; both branches are evaluated, so keep them finite."""
        if isinstance(condition, (bool, np.bool_)):
            return if_true if condition else if_false
        return np.where(condition, if_true, if_false)

    @staticmethod
    def matrix(rows: Sequence[Sequence[Any]]) -> np.ndarray:
        return np.array(rows, dtype=float)

    @staticmethod
    def vector(items: Sequence[Any]) -> np.ndarray:
        return np.array(items, dtype=float)

    @staticmethod
    def vcat(blocks: Sequence[Any]) -> np.ndarray:
        return np.concatenate([np.atleast_1d(b) if np.ndim(b) < 2 else b for b in blocks], axis=0)

    @staticmethod
    def hcat(blocks: Sequence[Any]) -> np.ndarray:
        return np.hstack(blocks)

    @staticmethod
    def block(rows: Sequence[Sequence[Any]]) -> np.ndarray:
        return np.block([list(r) for r in rows])

    @staticmethod
    def dot(a: Any, b: Any) -> Any:
        return np.dot(a, b)

    @staticmethod
    def cross(a: Any, b: Any) -> np.ndarray:
        return np.cross(a, b)

    @staticmethod
    def eye(n: int) -> np.ndarray:
        return np.eye(n)

    @staticmethod
    def zeros(rows: int, cols: int = 1) -> np.ndarray:
        return np.zeros((rows, cols)) if cols > 1 else np.zeros(rows)

    @staticmethod
    def solve(a: Any, b: Any) -> np.ndarray:
        return np.linalg.solve(a, b)

    @staticmethod
    def trace(a: Any) -> Any:
        return np.trace(a)

    @staticmethod
    def sumsqr(a: Any) -> Any:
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
        """``if_else``; the branch not taken contributes exactly zero, even if it is NaN there."""
        return ca.if_else(condition, if_true, if_false)

    @staticmethod
    def matrix(rows: Sequence[Sequence[Any]]) -> Any:
        return ca.vertcat(*[ca.horzcat(*row) for row in rows])

    @staticmethod
    def vector(items: Sequence[Any]) -> Any:
        return ca.vertcat(*items)

    @staticmethod
    def vcat(blocks: Sequence[Any]) -> Any:
        return ca.vertcat(*blocks)

    @staticmethod
    def hcat(blocks: Sequence[Any]) -> Any:
        return ca.horzcat(*blocks)

    @staticmethod
    def block(rows: Sequence[Sequence[Any]]) -> Any:
        return ca.blockcat([list(r) for r in rows])

    @staticmethod
    def dot(a: Any, b: Any) -> Any:
        return ca.dot(a, b)

    @staticmethod
    def cross(a: Any, b: Any) -> Any:
        return ca.cross(a, b)

    @staticmethod
    def eye(n: int) -> Any:
        return ca.DM.eye(n)

    @staticmethod
    def zeros(rows: int, cols: int = 1) -> Any:
        return ca.DM.zeros(rows, cols)

    @staticmethod
    def solve(a: Any, b: Any) -> Any:
        return ca.solve(a, b)

    @staticmethod
    def trace(a: Any) -> Any:
        return ca.trace(a)

    @staticmethod
    def sumsqr(a: Any) -> Any:
        return ca.sumsqr(a)


def ops_for(*values: Any) -> type[NumpyOps] | type[CasadiOps]:
    """The back end for these arguments: CasADi if any is symbolic, NumPy otherwise."""
    return CasadiOps if is_symbolic(*values) else NumpyOps
