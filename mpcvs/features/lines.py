r"""Image lines through pairs of image points, in normal form :math:`(\rho, \theta)` (the ViSP
``vpFeatureLine`` parameters, Espiau, Chaumette & Rives 1992, here built from two points).

The line through the ordered pair of points :math:`p_1 = (x_1, y_1)`, :math:`p_2 = (x_2, y_2)`
is :math:`x\cos\theta + y\sin\theta = \rho` with the normal :math:`n = (\cos\theta, \sin\theta) =
(-\delta_y, \delta_x)/d`, :math:`\delta = p_2 - p_1`, :math:`d = \lVert\delta\rVert`:

.. math::
    \theta = \operatorname{atan2}(\delta_x, -\delta_y), \qquad
    \rho = n \cdot p_1 = \frac{x_2 y_1 - x_1 y_2}{d}.

The orientation of the pair fixes the sign of :math:`\rho` (no :math:`\rho \ge 0` convention, so
:math:`s` is smooth); the error wraps :math:`\theta - \theta^*` into :math:`(-\pi, \pi]`.
The line through the projections of two 3D points is the projection of the 3D line through them,
so the interaction matrix is the chain rule on the two point rows (:mod:`mpcvs.features.points`),

.. math::
    L_{(\rho,\theta)} = \frac{\partial(\rho, \theta)}{\partial(x_1, y_1, x_2, y_2)}
    \begin{pmatrix} L_{p_1} \\ L_{p_2} \end{pmatrix},\qquad
    \frac{\partial\theta}{\partial(x_1, y_1, x_2, y_2)} = \frac{(\delta_y, -\delta_x, -\delta_y, \delta_x)}{d^2},

    \frac{\partial\rho}{\partial(x_1, y_1, x_2, y_2)} = \frac{(-y_2, x_2, y_1, -x_1)}{d}
    - \frac{\rho}{d^2}(-\delta_x, -\delta_y, \delta_x, \delta_y),

which equals ViSP's closed form with the plane of the two points and the optical centre; it needs the
depths of both points. Two coincident image points give no line: the divisions use
:math:`\max(d, 10^{-12})` so nothing is NaN on the symbolic path, but such rows are meaningless.
"""

from __future__ import annotations

from typing import Any, Sequence

from ..backend import ops_for
from ..errors import ConfigurationError
from .base import FeatureSet, View, pair_angle_error, register_feature
from .points import point_interaction_rows

__all__ = ["D_FLOOR", "line_parameters", "line_interaction_rows", "Lines"]

#: Lower bound on the distance of the two points in the divisions (module docstring).
D_FLOOR = 1e-12


def line_parameters(x1: Any, y1: Any, x2: Any, y2: Any) -> tuple[Any, Any]:
    r""":math:`(\rho, \theta)` of the line through two points (module docstring), numbers or symbols.

    Parameters
    ----------
    x1, y1 : float, numpy.ndarray or casadi.SX
        Normalized coordinates of the first point.
    x2, y2 : float, numpy.ndarray or casadi.SX
        Normalized coordinates of the second point.

    Returns
    -------
    rho, theta : float, numpy.ndarray or casadi.SX
        The line's parameters.
    """
    ops = ops_for(x1, y1, x2, y2)
    dx, dy = x2 - x1, y2 - y1
    d = ops.fmax(ops.sqrt(dx * dx + dy * dy), D_FLOOR)
    return (x2 * y1 - x1 * y2) / d, ops.atan2(dx, -dy)


def line_interaction_rows(x1: Any, y1: Any, z1: Any, x2: Any, y2: Any, z2: Any) -> list[list[Any]]:
    r"""The rows :math:`L_\rho, L_\theta` of the line through two points (module docstring).

    Parameters
    ----------
    x1, y1, z1 : float, numpy.ndarray or casadi.SX
        First point: normalized coordinates and depth.
    x2, y2, z2 : float, numpy.ndarray or casadi.SX
        Second point.

    Returns
    -------
    list of list
        The rows of :math:`\rho` and :math:`\theta`.
    """
    ops = ops_for(x1, y1, z1, x2, y2, z2)
    dx, dy = x2 - x1, y2 - y1
    d = ops.fmax(ops.sqrt(dx * dx + dy * dy), D_FLOOR)
    rho = (x2 * y1 - x1 * y2) / d
    d_theta = [dy / (d * d), -dx / (d * d), -dy / (d * d), dx / (d * d)]
    d_rho = [(-y2 + rho * dx / d) / d, (x2 + rho * dy / d) / d, (y1 - rho * dx / d) / d, (-x1 - rho * dy / d) / d]
    points = point_interaction_rows(x1, y1, z1) + point_interaction_rows(x2, y2, z2)
    return [[sum(g[k] * points[k][j] for k in range(4)) for j in range(6)] for g in (d_rho, d_theta)]


class Lines(FeatureSet):
    r"""Image lines through pairs of the target's points,
    :math:`s = (\rho_1, \theta_1, \dots, \rho_M, \theta_M)` (module docstring).

    Parameters
    ----------
    pairs : sequence of (i, j) or None
        The ordered point pairs; None takes the edges of the polygon of the points,
        ``(0, 1), (1, 2), ..., (N-1, 0)``.
    selection : tuple of int, optional
        Components of s kept (all by default).
    weight : float, optional
        Weight of the set's rows in a task.
    """

    name = "lines"
    needs = frozenset({"depth"})

    def __init__(self, pairs: Sequence[tuple[int, int]] | None = None, *,
                 selection: tuple[int, ...] | None = None, weight: float = 1.0):
        super().__init__(selection=selection, weight=weight)
        if pairs is not None:
            try:
                pairs = tuple((int(i), int(j)) for i, j in pairs)
            except (TypeError, ValueError):
                raise ConfigurationError(f"pairs = {pairs!r}: must be a sequence of (i, j) indices") from None
            if not pairs or any(i == j or i < 0 or j < 0 for i, j in pairs):
                raise ConfigurationError(f"pairs = {pairs!r}: need at least one pair of distinct indices >= 0")
        self.pairs = pairs

    def pairs_for(self, n_points: int) -> tuple[tuple[int, int], ...]:
        """The pairs used for N points, checked against N.

        Parameters
        ----------
        n_points : int
            Number of target points N.

        Returns
        -------
        tuple of (int, int)
            The point pairs.
        """
        if self.pairs is None:
            if n_points < 2:
                raise ConfigurationError(f"lines: {n_points} point(s), a line needs two")
            return tuple((i, (i + 1) % n_points) for i in range(n_points if n_points > 2 else 1))
        if max(max(p) for p in self.pairs) >= n_points:
            raise ConfigurationError(f"lines: pairs = {self.pairs!r} out of range for {n_points} points")
        return self.pairs

    def dimension(self, n_points: int) -> int:
        return 2 * len(self.pairs_for(n_points))

    def value(self, view: View, goal: View) -> Any:
        ops = ops_for(view.x, view.y)
        x, y = view.x, view.y
        items = []
        for i, j in self.pairs_for(view.n_points):
            items += list(line_parameters(x[i], y[i], x[j], y[j]))
        return ops.vector(items) if ops.symbolic else ops.vector([float(v) for v in items])

    def interaction(self, view: View, goal: View) -> Any:
        ops = ops_for(view.x, view.y, view.z)
        x, y, z = view.x, view.y, view.z
        rows = []
        for i, j in self.pairs_for(view.n_points):
            rows += line_interaction_rows(x[i], y[i], z[i], x[j], y[j], z[j])
        return ops.matrix(rows)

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

    def settings(self) -> dict[str, Any]:
        return {**super().settings(), "pairs": None if self.pairs is None else [list(p) for p in self.pairs]}

    def __repr__(self) -> str:
        return f"Lines(pairs={self.pairs!r}, selection={self.selection!r}, weight={self.weight!r})"


register_feature("lines", Lines, "image lines through pairs of points, (rho, theta) each")
