r"""Image points as visual features: value, interaction matrix, depth.

For a point with normalized coordinates :math:`(x, y)` and depth :math:`Z` (seeds 000-004,
derived from :math:`\dot P = -v - \omega\times P`):

.. math::
    L_x = \begin{pmatrix}
        -1/Z & 0 & x/Z & xy & -(1+x^2) & y \\
        0 & -1/Z & y/Z & 1+y^2 & -xy & -x
    \end{pmatrix}

and :math:`\dot Z = -v_z - \omega_x Y + \omega_y X`, i.e. the depth row
:math:`L_Z = (0, 0, -1, -yZ, xZ, 0)`. Seed 004 prints :math:`+1/Z` on the diagonal and
:math:`+x` as the last entry of the second row; its own derivation (and seeds 000-002) gives the
signs used here. In pixels, :math:`L_p = \begin{pmatrix} f_x & s\\ 0 & f_y\end{pmatrix} L_x`.

A set of N points is stacked point by point: :math:`s = (x_1, y_1, \dots, x_N, y_N)`,
:math:`L` is 2N x 6. The formula is written once, in :func:`point_interaction_rows`; the stacking
functions apply it to NumPy arrays of N points or to CasADi symbols.
"""

from __future__ import annotations

from typing import Any, Literal

import casadi as ca
import numpy as np

from ..backend import ops_for
from ..camera import Intrinsics
from .base import FeatureSet, View, register_feature

__all__ = [
    "point_interaction_rows",
    "point_interaction_matrix",
    "pixel_interaction_matrix",
    "depth_interaction_rows",
    "depth_interaction_matrix",
    "stack_points",
    "INTERACTION_CHOICES",
    "interaction_estimate",
    "ImagePoints",
    "stack_point_rows",
]

Interaction = Literal["current", "desired", "mean"]
INTERACTION_CHOICES: tuple[str, ...] = ("current", "desired", "mean")


def point_interaction_rows(x: Any, y: Any, z: Any) -> list[list[Any]]:
    """The two rows of the normalized point interaction matrix (module docstring), as lists.

    Works entry-wise: scalars, NumPy arrays of N points, or CasADi scalars.

    Parameters
    ----------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates of the N points.
    z : float, numpy.ndarray or casadi.SX
        Their depths (m).

    Returns
    -------
    list of list
        The two rows, entry by entry.
    """
    inv_z = 1.0 / z
    zero = 0.0 * x
    return [[-inv_z, zero, x * inv_z, x * y, -(1.0 + x * x), y],
            [zero, -inv_z, y * inv_z, 1.0 + y * y, -x * y, -x]]


def depth_interaction_rows(x: Any, y: Any, z: Any) -> list[Any]:
    r"""Interaction of the depth: :math:`\dot Z = (0, 0, -1, -yZ, xZ, 0)\,\xi`.

    Parameters
    ----------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates of the N points.
    z : float, numpy.ndarray or casadi.SX
        Their depths (m).

    Returns
    -------
    list
        The six entries of the row.
    """
    zero = 0.0 * x
    return [zero, zero, zero - 1.0, -y * z, x * z, zero]


def stack_point_rows(rows_of: Any, x: Any, y: Any, z: Any) -> Any:
    """Stack per-point rows into a (rows*N, 6) matrix, point by point: ``rows_of(x_i, y_i, z_i)``
    gives the rows of one point (entry-wise on NumPy arrays of N points, or on CasADi scalars).

    Parameters
    ----------
    rows_of : callable
        ``rows_of(x_i, y_i, z_i)`` -> the rows of one point.
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates of the N points.
    z : float, numpy.ndarray or casadi.SX
        Their depths (m).

    Returns
    -------
    numpy.ndarray or casadi.SX
        The stacked rows, point by point.
    """
    ops = ops_for(x, y, z)
    if not ops.symbolic:
        x, y, z = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, float)) for v in (x, y, z)))
        rows = np.asarray(rows_of(x, y, z), float)
        if rows.ndim == 2:
            rows = rows[None]
        # rows has shape (k, 6, N) -> (N, k, 6) -> (N*k, 6)
        return np.ascontiguousarray(rows.transpose(2, 0, 1).reshape(-1, 6))
    n = max(ca.SX(x).numel() if isinstance(x, ca.SX) else ca.MX(x).numel(), 1)
    blocks = []
    for i in range(n):
        r = rows_of(x[i], y[i], z[i])
        if not isinstance(r[0], list):
            r = [r]
        blocks.append(ops.matrix(r))
    return ops.vcat(blocks)


def point_interaction_matrix(x: Any, y: Any, z: Any) -> Any:
    """Stacked normalized interaction matrix (2N x 6) of N points ``x[i], y[i], z[i]``.

    Parameters
    ----------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates of the N points.
    z : float, numpy.ndarray or casadi.SX
        Their depths (m).

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (2N, 6)
        The stacked matrix :math:`L_x`.
    """
    return stack_point_rows(point_interaction_rows, x, y, z)


def pixel_interaction_matrix(x: Any, y: Any, z: Any, intrinsics: Intrinsics) -> Any:
    r"""Stacked interaction matrix of the pixel coordinates, :math:`L_p = \partial p/\partial m\; L_x`.

    Parameters
    ----------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates of the N points.
    z : float, numpy.ndarray or casadi.SX
        Their depths (m).
    intrinsics : tuple
        ``(fx, fy, u0, v0, skew)``.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (2N, 6)
        The stacked matrix :math:`L_p`.
    """
    fx, fy, _, _, skew = intrinsics

    def rows(xi: Any, yi: Any, zi: Any) -> list[list[Any]]:
        rx, ry = point_interaction_rows(xi, yi, zi)
        return [[fx * a + skew * b for a, b in zip(rx, ry)], [fy * b for b in ry]]

    return stack_point_rows(rows, x, y, z)


def stack_points(x: Any, y: Any) -> Any:
    """Feature vector ``(x1, y1, ..., xN, yN)`` from the coordinates of N points.

    Parameters
    ----------
    x, y : numpy.ndarray or casadi.SX, shape (N,)
        Coordinates of the points.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (2N,)
        The interleaved vector.
    """
    ops = ops_for(x, y)
    if not ops.symbolic:
        return np.column_stack([np.asarray(x, float), np.asarray(y, float)]).ravel()
    return ops.vcat([ops.vector([x[i], y[i]]) for i in range(x.numel())])


def depth_interaction_matrix(x: Any, y: Any, z: Any) -> Any:
    """Stacked depth rows (N x 6), see :func:`depth_interaction_rows`.

    Parameters
    ----------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates of the N points.
    z : float, numpy.ndarray or casadi.SX
        Their depths (m).

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (N, 6)
        The depth rows.
    """
    return stack_point_rows(depth_interaction_rows, x, y, z)


def interaction_estimate(choice: str, current: Any, desired: Any) -> Any:
    r""":math:`\widehat L` of the three choices of seed 002 from :math:`L(s)` and :math:`L(s^*)`.

    Parameters
    ----------
    choice : {'current', 'desired', 'mean'}
        Which estimate.
    current : numpy.ndarray or casadi.SX
        :math:`L(s)`.
    desired : numpy.ndarray or casadi.SX
        :math:`L(s^*)`.

    Returns
    -------
    numpy.ndarray or casadi.SX
        :math:`L(s)`, :math:`L(s^*)` or :math:`\tfrac12(L(s) + L(s^*))`.
    """
    if choice == "current":
        return current
    if choice == "desired":
        return desired
    return 0.5 * (current + desired)


class ImagePoints(FeatureSet):
    r"""The N image points as a feature set: :math:`s = (x_1, y_1, \dots, x_N, y_N)`, the stacked
    point interaction matrix of the module docstring (ViSP ``vpFeaturePoint``, stacked).

    Parameters
    ----------
    selection : tuple of int, optional
        Components of s kept (all by default).
    weight : float, optional
        Weight of the set's rows in a task.
    """

    name = "points"
    needs = frozenset({"depth"})

    def dimension(self, n_points: int) -> int:
        return 2 * n_points

    def value(self, view: View, goal: View) -> Any:
        return stack_points(view.x, view.y)

    def interaction(self, view: View, goal: View) -> Any:
        return point_interaction_matrix(view.x, view.y, view.z)


register_feature("points", ImagePoints, "the normalized image coordinates of the points")
