r"""Image points in polar coordinates (ViSP ``vpFeaturePointPolar``; Iwatsuki & Okiyama, 2002/2005).

Each point with normalized coordinates :math:`(x, y)` and depth :math:`Z` gives

.. math::
    \rho = \sqrt{x^2 + y^2}, \qquad \theta = \operatorname{atan2}(y, x),

and, with :math:`c = x/\rho = \cos\theta`, :math:`s = y/\rho = \sin\theta`, the chain rule on the point
rows :math:`L_x, L_y` (:mod:`mpcvs.features.points`) gives
:math:`L_\rho = c L_x + s L_y` and :math:`L_\theta = (c L_y - s L_x)/\rho`, i.e. in closed form

.. math::
    L_\rho &= \begin{pmatrix} -c/Z & -s/Z & \rho/Z & (1+\rho^2)s & -(1+\rho^2)c & 0 \end{pmatrix}, \\
    L_\theta &= \begin{pmatrix} s/(\rho Z) & -c/(\rho Z) & 0 & c/\rho & s/\rho & -1 \end{pmatrix}

(the matrix of ViSP's ``vpFeaturePointPolar::interaction``; M. Iwatsuki and N. Okiyama, "A new
formulation of visual servoing based on cylindrical coordinate system", IEEE T-RO 21(2), 2005).
A rotation about the optical axis is the single column :math:`\omega_z` of :math:`L_\theta`, so IBVS
on these features turns the camera about its axis instead of retreating (the Chaumette "camera
retreat" problem of point IBVS on large rotations about the optical axis).

Degenerate point: at the principal point (:math:`\rho = 0`) :math:`\theta` is undefined and
:math:`L_\theta` is unbounded. The divisions use :math:`\max(\rho, 10^{-12})` so that nothing is NaN
(the symbolic path of the predictive controllers stays finite, :math:`c = s = 0` there); the rows of
such a point are meaningless and the target should keep its points away from the image centre.
"""

from __future__ import annotations

from typing import Any

from ..backend import ops_for
from .base import FeatureSet, View, pair_angle_error, register_feature
from .points import stack_point_rows, stack_points

__all__ = ["RHO_FLOOR", "polar_coordinates", "polar_interaction_rows", "polar_interaction_matrix", "PolarPoints"]

#: Lower bound on :math:`\rho` in the divisions (module docstring, degenerate point).
RHO_FLOOR = 1e-12


def polar_coordinates(x: Any, y: Any) -> tuple[Any, Any]:
    r""":math:`(\rho, \theta)` of normalized coordinates (entry-wise, numbers or symbols).

    Parameters
    ----------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates.

    Returns
    -------
    rho, theta : float, numpy.ndarray or casadi.SX
        Radius and angle (rad).
    """
    ops = ops_for(x, y)
    return ops.sqrt(x * x + y * y), ops.atan2(y, x)


def polar_interaction_rows(x: Any, y: Any, z: Any) -> list[list[Any]]:
    r"""The rows :math:`L_\rho, L_\theta` of one point (module docstring), as lists (entry-wise).

    Parameters
    ----------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates of the N points.
    z : float, numpy.ndarray or casadi.SX
        Their depths (m).

    Returns
    -------
    list of list
        The rows of :math:`\rho` and :math:`\theta`.
    """
    ops = ops_for(x, y, z)
    rho = ops.sqrt(x * x + y * y)
    safe = ops.fmax(rho, RHO_FLOOR)
    c, s = x / safe, y / safe
    inv_z = 1.0 / z
    zero = 0.0 * x
    k = 1.0 + rho * rho
    return [[-c * inv_z, -s * inv_z, rho * inv_z, k * s, -k * c, zero],
            [s * inv_z / safe, -c * inv_z / safe, zero, c / safe, s / safe, zero - 1.0]]


def polar_interaction_matrix(x: Any, y: Any, z: Any) -> Any:
    """Stacked interaction matrix (2N x 6) of N points in polar coordinates, point by point.

    Parameters
    ----------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates of the N points.
    z : float, numpy.ndarray or casadi.SX
        Their depths (m).

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (2N, 6)
        The stacked matrix.
    """
    return stack_point_rows(polar_interaction_rows, x, y, z)


class PolarPoints(FeatureSet):
    r"""N image points in polar coordinates, :math:`s = (\rho_1, \theta_1, \dots, \rho_N, \theta_N)`,
    with the interaction matrix of the module docstring; the error wraps each
    :math:`\theta_i - \theta_i^*` into :math:`(-\pi, \pi]`.

    Parameters
    ----------
    selection : tuple of int, optional
        Components of s kept (all by default).
    weight : float, optional
        Weight of the set's rows in a task.
    """

    name = "polar"
    needs = frozenset({"depth"})

    def dimension(self, n_points: int) -> int:
        return 2 * n_points

    def value(self, view: View, goal: View) -> Any:
        rho, theta = polar_coordinates(view.x, view.y)
        return stack_points(rho, theta)

    def interaction(self, view: View, goal: View) -> Any:
        return polar_interaction_matrix(view.x, view.y, view.z)

    def error(self, s: Any, s_star: Any) -> Any:
        r""":math:`e = s - s^*` with the :math:`\theta` components wrapped into :math:`(-\pi, \pi]`.

        Parameters
        ----------
        s : array_like or casadi.SX
            Current value.
        s_star : array_like or casadi.SX
            Desired value.

        Returns
        -------
        array_like or casadi.SX
            The error, angles wrapped.
        """
        return pair_angle_error(s, s_star)


register_feature("polar", PolarPoints, "polar coordinates (rho, theta) of the points (Iwatsuki-Okiyama)")
