r"""Image moments of the polygon formed by the target points (Chaumette 2004; Tahri & Chaumette 2005).

The N image points :math:`(x_i, y_i)` (normalized coordinates), taken **in order**, are the vertices
of a planar polygon (indices modulo N, :math:`c_i = x_i y_{i+1} - x_{i+1} y_i`). Green's theorem,
:math:`m_{pq} = \iint x^p y^q \,dx\,dy = \oint x^{p+1} y^q/(p+1)\,dy`, evaluated edge by edge, gives
the (signed: > 0 for a counter-clockwise polygon) moments

.. math::
    m_{00} &= \tfrac12 \textstyle\sum_i c_i, \\
    m_{10} &= \tfrac16 \textstyle\sum_i (x_i + x_{i+1})\, c_i, \qquad
    m_{01} = \tfrac16 \textstyle\sum_i (y_i + y_{i+1})\, c_i, \\
    m_{20} &= \tfrac1{12} \textstyle\sum_i (x_i^2 + x_i x_{i+1} + x_{i+1}^2)\, c_i, \qquad
    m_{02} = \tfrac1{12} \textstyle\sum_i (y_i^2 + y_i y_{i+1} + y_{i+1}^2)\, c_i, \\
    m_{11} &= \tfrac1{24} \textstyle\sum_i (x_i y_{i+1} + 2 x_i y_i + 2 x_{i+1} y_{i+1} + x_{i+1} y_i)\, c_i

(the shoelace formula and its higher-order analogues). The feature vector is
:math:`s = (x_g, y_g, a, \alpha)` (Chaumette 2004, sec. V):

.. math::
    x_g = m_{10}/m_{00}, \quad y_g = m_{01}/m_{00}, \quad a = \sigma\, m_{00} = |m_{00}|,
    \quad \alpha = \tfrac12 \operatorname{atan2}(2 n_{11},\, n_{20} - n_{02}),

with :math:`\sigma = \operatorname{sign}(m_{00})` the orientation of the polygon and the normalized
centred moments :math:`n_{20} = m_{20}/m_{00} - x_g^2`, :math:`n_{02} = m_{02}/m_{00} - y_g^2`,
:math:`n_{11} = m_{11}/m_{00} - x_g y_g` (:math:`n_{ij} = \mu_{ij}/a`, the same for both
orientations, so :math:`\alpha` does not depend on the order of traversal). :math:`\alpha` is an
axis orientation, defined modulo :math:`\pi`; :meth:`PolygonMoments.error` wraps
:math:`\alpha - \alpha^*` into :math:`(-\pi/2, \pi/2]`.

**Interaction matrix: chain rule on the vertices.** Each moment is a sum over the edges of
:math:`g_{pq}(x_i, y_i, x_{i+1}, y_{i+1})\, c_i / K_{pq}`, whose derivatives with respect to the
four coordinates of the edge are written in closed form in :func:`moment_gradients`
(:math:`\partial (g c)/\partial u = g_u c + g\, c_u`, with :math:`c_{x_i} = y_{i+1}`,
:math:`c_{y_i} = -x_{i+1}`, :math:`c_{x_{i+1}} = -y_i`, :math:`c_{y_{i+1}} = x_i`). Then

.. math::
    dx_g = (dm_{10} - x_g\, dm_{00})/m_{00}, \quad da = \sigma\, dm_{00}, \quad
    dn_{20} = (dm_{20} - (n_{20} + x_g^2)\, dm_{00})/m_{00} - 2 x_g\, dx_g, \ \dots, \\
    d\alpha = \tfrac12\, \frac{w\, du - u\, dw}{u^2 + w^2}, \quad u = 2 n_{11},\ w = n_{20} - n_{02},

and :math:`L_s = \dfrac{\partial s}{\partial (x_1, y_1, \dots, x_N, y_N)}\, L_{points}`, with the
stacked point interaction matrix :math:`L_{points}` (:mod:`mpcvs.features.points`) at the current
depths of the vertices. This is **exact** for a polygon whose vertices are the image points (the
image of a planar polygon under perspective is the polygon of the projected vertices), for any
orientation of the object plane, and needs only the point depths. The alternative, the closed
forms of Chaumette 2004 (eq. 13-21, with the plane :math:`1/Z = A x + B y + C` and the moments of
order up to 3), gives the same matrix for a planar object; it is not used here because it needs
the plane parameters as an extra estimate.

**Normalized features** (Tahri & Chaumette 2005, "Point-based and region-based image moments for
visual servoing of planar objects", IEEE T-RO 21(6)): with ``normalized=True``
:math:`s = (x_n, y_n, a_n, \alpha)`, :math:`a_n = Z^* \sqrt{a^*/a}`, :math:`x_n = a_n x_g`,
:math:`y_n = a_n y_g`, where :math:`a^*` is the area at the goal and :math:`Z^*` the depth of the
object at the goal (the mean of the goal depths, or ``depth``). By the chain rule (:math:`Z^*`,
:math:`a^*` constant) :math:`L_{a_n} = -\tfrac{a_n}{2a} L_a`, :math:`L_{x_n} = a_n L_{x_g} + x_g
L_{a_n}`, :math:`L_{y_n} = a_n L_{y_g} + y_g L_{a_n}`. When the object plane is parallel to the
image plane, the translational block of these rows is :math:`-I_3` (Tahri & Chaumette 2005).

**Degenerate input.** Fewer than three points do not make a polygon: :meth:`PolygonMoments.dimension`
(hence every method) raises :class:`~mpcvs.errors.ConfigurationError`. A zero-area (collinear or
self-cancelling) polygon makes :math:`x_g, y_g, n_{ij}` undefined: the divisions use
:math:`\sigma \max(|m_{00}|, 10^{-12})` (:data:`AREA_FLOOR`), so nothing is NaN on the NumPy or
the symbolic path (the predictive controllers' models stay finite), but those rows are
meaningless. Likewise :math:`\alpha` is undefined for a polygon with isotropic second moments
(:math:`n_{20} = n_{02}`, :math:`n_{11} = 0`: a square, any regular polygon); the division in
:math:`d\alpha` uses :math:`\max(u^2 + w^2, 10^{-24})` (:data:`INERTIA_FLOOR`). Servo on a
non-symmetric object (or select the first three components).
"""

from __future__ import annotations

from typing import Any

from ..backend import ops_for
from ..errors import ConfigurationError
from .base import FeatureSet, View, register_feature, wrap_angle
from .points import point_interaction_matrix

__all__ = ["AREA_FLOOR", "INERTIA_FLOOR", "polygon_moments", "moment_gradients", "moment_features",
           "moment_feature_jacobian", "PolygonMoments"]

#: Lower bound on :math:`|m_{00}|` in the divisions (module docstring, degenerate input).
AREA_FLOOR = 1e-12
#: Lower bound on :math:`u^2 + w^2` in :math:`d\alpha` (module docstring, degenerate input).
INERTIA_FLOOR = 1e-24

#: Moments in the order used by :func:`polygon_moments` and :func:`moment_gradients`.
MOMENTS = ("m00", "m10", "m01", "m20", "m02", "m11")


def _edge_terms(a: Any, b: Any, c: Any, d: Any) -> list[tuple[Any, tuple[Any, Any, Any, Any], float]]:
    r"""For the edge :math:`(a, b) \to (c, d)`: per moment, :math:`g`, its partials
    :math:`(g_a, g_b, g_c, g_d)` and :math:`K` (module docstring)."""
    zero = 0.0 * a
    return [
        (zero + 1.0, (zero, zero, zero, zero), 2.0),
        (a + c, (zero + 1.0, zero, zero + 1.0, zero), 6.0),
        (b + d, (zero, zero + 1.0, zero, zero + 1.0), 6.0),
        (a * a + a * c + c * c, (2.0 * a + c, zero, a + 2.0 * c, zero), 12.0),
        (b * b + b * d + d * d, (zero, 2.0 * b + d, zero, b + 2.0 * d), 12.0),
        (a * d + 2.0 * a * b + 2.0 * c * d + c * b, (d + 2.0 * b, 2.0 * a + c, 2.0 * d + b, a + 2.0 * c), 24.0),
    ]


def _check(n: int) -> None:
    if n < 3:
        raise ConfigurationError(f"moments: {n} points do not make a polygon (at least 3 are needed)")


def polygon_moments(x: Any, y: Any) -> list[Any]:
    """The signed moments :math:`(m_{00}, m_{10}, m_{01}, m_{20}, m_{02}, m_{11})` of the polygon with
    vertices ``(x[i], y[i])`` in order (module docstring; NumPy numbers or CasADi symbols).

    Parameters
    ----------
    x, y : numpy.ndarray or casadi.SX, shape (N,)
        Normalized coordinates of the polygon's vertices, in order.

    Returns
    -------
    list
        The six moments.
    """
    n = int(x.shape[0])
    _check(n)
    sums: list[Any] = [0.0] * 6
    for i in range(n):
        j = (i + 1) % n
        cross = x[i] * y[j] - x[j] * y[i]
        for k, (g, _, den) in enumerate(_edge_terms(x[i], y[i], x[j], y[j])):
            sums[k] = sums[k] + g * cross / den
    return sums


def moment_gradients(x: Any, y: Any) -> tuple[list[Any], list[list[Any]]]:
    r"""The moments and their gradients with respect to :math:`(x_1, y_1, \dots, x_N, y_N)`, in
    closed form edge by edge (module docstring): ``(moments, gradients)``, ``gradients[k]`` a list
    of 2N entries for moment ``MOMENTS[k]``.

    Parameters
    ----------
    x, y : numpy.ndarray or casadi.SX, shape (N,)
        Normalized coordinates of the polygon's vertices, in order.

    Returns
    -------
    moments : list
        The six moments.
    gradients : list of list
        Their gradients (6 x 2N).
    """
    n = int(x.shape[0])
    _check(n)
    sums: list[Any] = [0.0] * 6
    grads: list[list[Any]] = [[0.0] * (2 * n) for _ in range(6)]
    for i in range(n):
        j = (i + 1) % n
        a, b, c, d = x[i], y[i], x[j], y[j]
        cross = a * d - c * b
        d_cross = (d, -c, -b, a)
        for k, (g, dg, den) in enumerate(_edge_terms(a, b, c, d)):
            sums[k] = sums[k] + g * cross / den
            for slot, index in enumerate((2 * i, 2 * i + 1, 2 * j, 2 * j + 1)):
                grads[k][index] = grads[k][index] + (dg[slot] * cross + g * d_cross[slot]) / den
    return sums, grads


def _orientation(m00: Any) -> tuple[Any, Any, Any]:
    r""":math:`\sigma`, :math:`a = |m_{00}|` and the guarded divisor :math:`\sigma \max(a, floor)`."""
    ops = ops_for(m00)
    sigma = ops.where(m00 >= 0, 1.0, -1.0)
    area = sigma * m00
    return sigma, area, sigma * ops.fmax(area, AREA_FLOOR)


def moment_features(x: Any, y: Any) -> list[Any]:
    r""":math:`(x_g, y_g, a, \alpha)` of the polygon (module docstring), as a list.

    Parameters
    ----------
    x, y : numpy.ndarray or casadi.SX, shape (N,)
        Normalized coordinates of the polygon's vertices, in order.

    Returns
    -------
    list
        The four features.
    """
    ops = ops_for(x, y)
    m00, m10, m01, m20, m02, m11 = polygon_moments(x, y)
    _, area, div = _orientation(m00)
    xg, yg = m10 / div, m01 / div
    n20, n02, n11 = m20 / div - xg * xg, m02 / div - yg * yg, m11 / div - xg * yg
    return [xg, yg, area, 0.5 * ops.atan2(2.0 * n11, n20 - n02)]


def moment_feature_jacobian(x: Any, y: Any) -> tuple[list[Any], list[list[Any]]]:
    r"""The features :math:`(x_g, y_g, a, \alpha)` and the 4 x 2N Jacobian
    :math:`\partial s / \partial (x_1, y_1, \dots, x_N, y_N)` as nested lists (module docstring).

    Parameters
    ----------
    x, y : numpy.ndarray or casadi.SX, shape (N,)
        Normalized coordinates of the polygon's vertices, in order.

    Returns
    -------
    features : list
        The four features.
    jacobian : list of list
        Their Jacobian (4 x 2N).
    """
    ops = ops_for(x, y)
    (m00, m10, m01, m20, m02, m11), (d00, d10, d01, d20, d02, d11) = moment_gradients(x, y)
    sigma, area, div = _orientation(m00)
    xg, yg = m10 / div, m01 / div
    r20, r02, r11 = m20 / div, m02 / div, m11 / div
    n20, n02, n11 = r20 - xg * xg, r02 - yg * yg, r11 - xg * yg
    u, w = 2.0 * n11, n20 - n02
    alpha = 0.5 * ops.atan2(u, w)
    inertia = ops.fmax(u * u + w * w, INERTIA_FLOOR)
    rows: list[list[Any]] = [[], [], [], []]
    for q in range(len(d00)):
        dxg = (d10[q] - xg * d00[q]) / div
        dyg = (d01[q] - yg * d00[q]) / div
        dn20 = (d20[q] - r20 * d00[q]) / div - 2.0 * xg * dxg
        dn02 = (d02[q] - r02 * d00[q]) / div - 2.0 * yg * dyg
        dn11 = (d11[q] - r11 * d00[q]) / div - xg * dyg - yg * dxg
        du, dw = 2.0 * dn11, dn20 - dn02
        rows[0].append(dxg)
        rows[1].append(dyg)
        rows[2].append(sigma * d00[q])
        rows[3].append(0.5 * (w * du - u * dw) / inertia)
    return [xg, yg, area, alpha], rows


class PolygonMoments(FeatureSet):
    r"""Image moments of the polygon of the N target points (in order):
    :math:`s = (x_g, y_g, a, \alpha)`, or with ``normalized=True`` the Tahri-Chaumette
    :math:`s = (x_n, y_n, a_n, \alpha)`; interaction matrix by the chain rule on the vertices
    (module docstring, exact for an image polygon); the error wraps :math:`\alpha - \alpha^*`
    modulo :math:`\pi`.

    Parameters
    ----------
    normalized : bool
        Use :math:`x_n = a_n x_g`, :math:`y_n = a_n y_g`, :math:`a_n = Z^*\sqrt{a^*/a}`.
    depth : float or None
        :math:`Z^*` of the normalized features; None takes the mean of the goal depths.
    selection, weight
        As for every :class:`~mpcvs.features.base.FeatureSet`.
    """

    name = "moments"
    needs = frozenset({"depth"})

    def __init__(self, *, normalized: bool = False, depth: float | None = None,
                 selection: tuple[int, ...] | None = None, weight: float = 1.0):
        super().__init__(selection=selection, weight=weight)
        if not isinstance(normalized, bool):
            raise ConfigurationError(f"normalized = {normalized!r}: must be True or False")
        if depth is not None and (isinstance(depth, bool) or not isinstance(depth, (int, float))
                                  or not 0 < depth < float("inf")):
            raise ConfigurationError(f"depth = {depth!r}: must be a finite number > 0 or None")
        self.normalized = normalized
        self.depth = None if depth is None else float(depth)

    def dimension(self, n_points: int) -> int:
        _check(n_points)
        return 4

    def _goal_constants(self, goal: View) -> tuple[Any, Any]:
        """:math:`Z^*` and :math:`a^*` of the normalized features."""
        n = goal.n_points
        z_star = self.depth if self.depth is not None else sum(goal.z[i] for i in range(n)) / n
        return z_star, moment_features(goal.x, goal.y)[2]

    def _normalize_factor(self, area: Any, goal: View) -> Any:
        ops = ops_for(area, goal.x, goal.z)
        z_star, a_star = self._goal_constants(goal)
        return z_star * ops.sqrt(ops.fmax(a_star, AREA_FLOOR) / ops.fmax(area, AREA_FLOOR))

    def value(self, view: View, goal: View) -> Any:
        ops = ops_for(view.x, view.y, goal.x, goal.z)
        self.dimension(view.n_points)
        xg, yg, area, alpha = moment_features(view.x, view.y)
        if not self.normalized:
            return ops.vector([xg, yg, area, alpha])
        an = self._normalize_factor(area, goal)
        return ops.vector([an * xg, an * yg, an, alpha])

    def interaction(self, view: View, goal: View) -> Any:
        ops = ops_for(view.x, view.y, view.z, goal.x, goal.z)
        self.dimension(view.n_points)
        (xg, yg, area, _), rows = moment_feature_jacobian(view.x, view.y)
        if self.normalized:
            an = self._normalize_factor(area, goal)
            d_an = [-an / (2.0 * ops.fmax(area, AREA_FLOOR)) * da for da in rows[2]]
            rows = [[an * dx + xg * dn for dx, dn in zip(rows[0], d_an)],
                    [an * dy + yg * dn for dy, dn in zip(rows[1], d_an)],
                    d_an, rows[3]]
        return ops.matrix(rows) @ point_interaction_matrix(view.x, view.y, view.z)

    def error(self, s: Any, s_star: Any) -> Any:
        r""":math:`e = s - s^*` with :math:`\alpha - \alpha^*` wrapped into :math:`(-\pi/2, \pi/2]`
        (:math:`\tfrac12\,\mathrm{wrap}(2(\alpha - \alpha^*))`: an axis is defined modulo :math:`\pi`).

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
        ops = ops_for(s, s_star)
        d = s - s_star
        if not ops.symbolic:
            d = d.astype(float).copy()
            d.reshape(-1)[3] = 0.5 * wrap_angle(2.0 * d.reshape(-1)[3])
            return d
        return ops.vcat([d[0], d[1], d[2], 0.5 * wrap_angle(2.0 * d[3])])

    def settings(self) -> dict[str, Any]:
        return {**super().settings(), "normalized": self.normalized, "depth": self.depth}

    def __repr__(self) -> str:
        return (f"PolygonMoments(normalized={self.normalized!r}, depth={self.depth!r}, "
                f"selection={self.selection!r}, weight={self.weight!r})")


register_feature("moments", PolygonMoments, "image moments of the target polygon (area, centroid, orientation)")
