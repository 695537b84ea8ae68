r"""Image points projected on the unit sphere (spherical projection; Hamel & Mahony 2002,
Tatsambon Fomena & Chaumette 2007, Corke's ``SphericalCamera`` visjac).

A point :math:`P = Z (x, y, 1)` of the camera frame gives :math:`s = P/\lVert P\rVert
= (x, y, 1)/\sqrt{1 + x^2 + y^2}` (3 components per point, from the normalized coordinates). From
:math:`\dot P = -v - \omega \times P` and :math:`\dot s = (I - s s^\top)\dot P / \lVert P\rVert`,
using :math:`[P]_\times = \lVert P\rVert [s]_\times` and :math:`s^\top [s]_\times = 0`,

.. math::
    L_s = \begin{pmatrix} \dfrac{s s^\top - I_3}{\lVert P\rVert} & [s]_\times \end{pmatrix},
    \qquad \lVert P\rVert = Z \sqrt{1 + x^2 + y^2},

with :math:`[s]_\times` the skew matrix (:math:`[s]_\times a = s \times a`). The rotational part is
independent of the depth; the translational part needs it (``needs = {"depth"}``). The 3N features
of N points are redundant (:math:`\lVert s\rVert = 1`): :math:`L_s` has rank at most 2 per point.
"""

from __future__ import annotations

from typing import Any

from ..backend import ops_for
from .base import FeatureSet, View, register_feature
from .points import stack_point_rows

__all__ = ["sphere_coordinates", "sphere_interaction_rows", "sphere_interaction_matrix", "SpherePoints"]


def sphere_coordinates(x: Any, y: Any) -> tuple[Any, Any, Any]:
    r""":math:`s = (x, y, 1)/\sqrt{1+x^2+y^2}` (entry-wise, numbers or symbols).

    Parameters
    ----------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates.

    Returns
    -------
    sx, sy, sz : float, numpy.ndarray or casadi.SX
        The point on the unit sphere.
    """
    ops = ops_for(x, y)
    inv = 1.0 / ops.sqrt(1.0 + x * x + y * y)
    return x * inv, y * inv, inv


def sphere_interaction_rows(x: Any, y: Any, z: Any) -> list[list[Any]]:
    """The three rows of :math:`L_s` of one point (module docstring), as lists (entry-wise).

    Parameters
    ----------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates of the N points.
    z : float, numpy.ndarray or casadi.SX
        Their depths (m).

    Returns
    -------
    list of list
        The three rows of one point.
    """
    ops = ops_for(x, y, z)
    norm = z * ops.sqrt(1.0 + x * x + y * y)
    sx, sy, sz = sphere_coordinates(x, y)
    s = (sx, sy, sz)
    zero = 0.0 * x
    skew = [[zero, -sz, sy], [sz, zero, -sx], [-sy, sx, zero]]
    return [[(s[i] * s[j] - (1.0 if i == j else 0.0)) / norm for j in range(3)] + skew[i] for i in range(3)]


def sphere_interaction_matrix(x: Any, y: Any, z: Any) -> Any:
    """Stacked interaction matrix (3N x 6) of N points on the unit sphere, point by point.

    Parameters
    ----------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates of the N points.
    z : float, numpy.ndarray or casadi.SX
        Their depths (m).

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (3N, 6)
        The stacked matrix.
    """
    return stack_point_rows(sphere_interaction_rows, x, y, z)


class SpherePoints(FeatureSet):
    r"""N points on the unit sphere, :math:`s = (s_1, \dots, s_N)`, :math:`s_i \in \mathbb R^3`,
    with the interaction matrix of the module docstring.

    Parameters
    ----------
    selection : tuple of int, optional
        Components of s kept (all by default).
    weight : float, optional
        Weight of the set's rows in a task.
    """

    name = "sphere"
    needs = frozenset({"depth"})

    def dimension(self, n_points: int) -> int:
        return 3 * n_points

    def value(self, view: View, goal: View) -> Any:
        ops = ops_for(view.x, view.y)
        sx, sy, sz = sphere_coordinates(view.x, view.y)
        if not ops.symbolic:
            import numpy as np

            return np.column_stack([sx, sy, sz]).ravel()
        return ops.vcat([ops.vector([sx[i], sy[i], sz[i]]) for i in range(view.n_points)])

    def interaction(self, view: View, goal: View) -> Any:
        return sphere_interaction_matrix(view.x, view.y, view.z)


register_feature("sphere", SpherePoints, "the points projected onto the unit sphere")
