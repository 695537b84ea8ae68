r"""Image moments that decouple the degrees of freedom (Tahri & Chaumette 2005), with the moment
interaction matrices of Chaumette 2004.

**Moments of the polygon.** The N image points, in order, are the vertices of a planar polygon
(:mod:`mpcvs.features.moments`). Its moments of any order follow from Green's theorem edge by edge
(Steger 1996), with :math:`c_i = x_i y_{i+1} - x_{i+1} y_i`:

.. math::
    m_{pq} = \frac{1}{(p+q+2)(p+q+1)\binom{p+q}{p}} \sum_i c_i \sum_{k=0}^{p}\sum_{l=0}^{q}
    \binom{k+l}{l}\binom{p+q-k-l}{q-l}\, x_i^k x_{i+1}^{p-k} y_i^l y_{i+1}^{q-l}

(the moments of order up to 2 of :func:`mpcvs.features.moments.polygon_moments`). They are
oriented by :math:`\sigma = \operatorname{sign}(m_{00})` so that the region's area is > 0.

**Interaction of a moment** (Chaumette 2004, eq. 11-12; planar object with
:math:`1/Z = Ax + By + C`): :math:`\dot m_{ij} = L_{m_{ij}} \xi` with

.. math::
    m_{v_x} &= -i(A m_{ij} + B m_{i-1,j+1} + C m_{i-1,j}) - A m_{ij}, \qquad
    m_{v_y} = -j(A m_{i+1,j-1} + B m_{ij} + C m_{i,j-1}) - B m_{ij}, \\
    m_{v_z} &= (i+j+3)(A m_{i+1,j} + B m_{i,j+1} + C m_{ij}) - C m_{ij}, \\
    m_{\omega_x} &= (i+j+3) m_{i,j+1} + j m_{i,j-1}, \qquad
    m_{\omega_y} = -(i+j+3) m_{i+1,j} - i m_{i-1,j}, \qquad
    m_{\omega_z} = i m_{i-1,j+1} - j m_{i+1,j-1}.

The plane is fitted to the vertices from their depth estimates, least squares on
:math:`A x_i + B y_i + C = 1/Z_i` (exact for a planar target with true depths; :math:`A = B = 0`,
:math:`C = 1/Z` with a constant depth estimate).

**Features** (Tahri & Chaumette 2005, "Point-based and region-based image moments for visual
servoing of planar objects", IEEE T-RO 21(6), non-symmetric objects):
:math:`s = (x_n, y_n, a_n, P_x, P_y, \alpha)` with the centred moments :math:`\mu_{pq}`,
:math:`a = m_{00}`, :math:`a_n = Z^*\sqrt{a^*/a}`, :math:`x_n = a_n x_g`, :math:`y_n = a_n y_g`,
:math:`\alpha` a full-turn orientation (``orientation``):

* ``"complex"``: the argument of the centred complex moment
  :math:`c_{21} = \iint (z - z_g)^2\,\overline{(z - z_g)}\,dA = (\mu_{30} + \mu_{12}) +
  i(\mu_{21} + \mu_{03})` (:math:`z = x + iy`; complex moments: Y. S. Abu-Mostafa and D. Psaltis,
  "Recognitive aspects of moment invariants", IEEE T-PAMI 6(6), 1984; J. Flusser, "On the
  independence of rotation moment invariants", Pattern Recognition 33, 2000),
  :math:`\alpha = \operatorname{atan2}(\mu_{21} + \mu_{03},\ \mu_{30} + \mu_{12})`: an image
  turned by :math:`\gamma` multiplies :math:`c_{21}` by :math:`e^{i\gamma}`, so :math:`\alpha`
  turns exactly with the image (the same sign as the principal axis; a constant, object-dependent
  offset from it), and it is smooth wherever :math:`c_{21} \ne 0` (a non-symmetric object). The
  ``atan2`` runs on :math:`c_{21}/(\mu_{20} + \mu_{02})^{3/2}` (the same argument, scale-free for
  the guard of its derivative); its jump of :math:`2\pi` is removed by the wrapped error. It is
  the orientation for the predictive controllers. It depends more on a tilt than the axis does,
  which moves the classical law's false equilibria (the invariants take their goal values at
  other tilts too): from the general motion of notebook 07 at a gain of 2/s the classical law
  stops at another pose with it (camera 0.19 m off), and converges with ``"axis"`` (measured);
* ``"axis"`` (the default): Tahri & Chaumette's orientation of the principal axis
  :math:`\tfrac12\operatorname{atan2}(2\mu_{11}, \mu_{20} - \mu_{02})` turned by :math:`\pi` when the
  third-order moment along that axis, :math:`\mu'_{30} = \sum_k \binom 3k \cos^{3-k}\alpha\,
  \sin^k\alpha\; \mu_{3-k,k}`, is negative (Chaumette 2004, sec. V: the axis alone is defined
  modulo :math:`\pi`). It jumps by :math:`\pi` where :math:`\mu'_{30}` changes sign, which the
  classical law never meets near its path but a prediction does: the NMPC's problem is then
  discontinuous and its solves fail;

and the two
invariants to translation, rotation about the optical axis and scale

.. math::
    P_x = \frac{(\mu_{20} - \mu_{02})^2 + 4\mu_{11}^2}{(\mu_{20} + \mu_{02})^2}, \qquad
    P_y = a\,\frac{(\mu_{03} - 3\mu_{21})^2 + (\mu_{30} - 3\mu_{12})^2}{(\mu_{20} + \mu_{02})^3}

(ViSP's ``vpMomentCInvariant`` :math:`P_x, P_y`). When the object plane is parallel to the image
plane, :math:`L_s` is block triangular: the translational block of :math:`(x_n, y_n, a_n)` is
:math:`-I_3`, :math:`P_x, P_y` depend on :math:`(\omega_x, \omega_y)` only and :math:`\alpha` on
:math:`(\omega_x, \omega_y, \omega_z)`: a rotation about the optical axis is commanded as a pure
:math:`\omega_z`.

**Interaction matrix.** :math:`s = f(m)` is a composition of rational functions, square roots and
an ``atan2`` of the moments of order :math:`\le 3`; :math:`L_s = \partial f/\partial m\; L_m` is
evaluated exactly by carrying, through that composition, each moment with its six twist
derivatives (the columns of :math:`L_{m_{ij}}`, which use the moments of order :math:`\le 4`):
forward differentiation along the six twist components (:class:`TwistJet`), the same code on
NumPy numbers and CasADi symbols.

**Degenerate input.** Fewer than three points: :class:`~mpcvs.errors.ConfigurationError`. A
zero-area polygon uses the guarded :math:`\max(a, 10^{-12})` (nothing is NaN, the rows are
meaningless) and an isotropic one (:math:`\mu_{20} = \mu_{02}`, :math:`\mu_{11} = 0`, e.g. a square)
leaves the ``"axis"`` :math:`\alpha` undefined, and :math:`c_{21} = 0` (e.g. every view of a
centrally symmetric object) the ``"complex"`` one: servo a non-symmetric object.
"""

from __future__ import annotations

import math
from math import comb
from typing import Any, Callable, Sequence

from ..backend import ops_for
from ..errors import ConfigurationError
from .base import FeatureSet, View, register_feature, wrap_angle
from .moments import AREA_FLOOR, INERTIA_FLOOR

#: The choices of the orientation feature :math:`\alpha` (module docstring).
ORIENTATIONS = ("axis", "complex")

__all__ = ["ORIENTATIONS", "TwistJet", "raw_moments", "moment_interaction", "object_plane", "decoupled_features",
           "DecoupledMoments"]


class TwistJet:
    """A value with its derivatives along the six twist components (numbers or symbols)."""

    __slots__ = ("v", "d")

    def __init__(self, v: Any, d: Sequence[Any]):
        self.v, self.d = v, list(d)

    @staticmethod
    def _lift(other: Any) -> "TwistJet":
        return other if isinstance(other, TwistJet) else TwistJet(other, [0.0] * 6)

    def __add__(self, other: Any) -> "TwistJet":
        o = self._lift(other)
        return TwistJet(self.v + o.v, [a + b for a, b in zip(self.d, o.d)])

    __radd__ = __add__

    def __neg__(self) -> "TwistJet":
        return TwistJet(-self.v, [-a for a in self.d])

    def __sub__(self, other: Any) -> "TwistJet":
        return self + (-self._lift(other))

    def __rsub__(self, other: Any) -> "TwistJet":
        return self._lift(other) - self

    def __mul__(self, other: Any) -> "TwistJet":
        o = self._lift(other)
        return TwistJet(self.v * o.v, [a * o.v + self.v * b for a, b in zip(self.d, o.d)])

    __rmul__ = __mul__

    def __rtruediv__(self, other: Any) -> "TwistJet":
        return self._lift(other) / self

    def __truediv__(self, other: Any) -> "TwistJet":
        o = self._lift(other)
        q = self.v / o.v
        return TwistJet(q, [(a - q * b) / o.v for a, b in zip(self.d, o.d)])

    def map(self, value: Any, slope: Any) -> "TwistJet":
        """:math:`g(self)` given :math:`g` and :math:`g'` at :attr:`v`.

        Parameters
        ----------
        value : float or casadi.SX
            :math:`g(v)`.
        slope : float or casadi.SX
            :math:`g'(v)`.

        Returns
        -------
        TwistJet
            :math:`g` of this jet, by the chain rule.
        """
        return TwistJet(value, [slope * a for a in self.d])


def _sqrt(j: TwistJet) -> TwistJet:
    r = ops_for(j.v).sqrt(j.v)
    return j.map(r, 0.5 / r)


def _atan2(y: TwistJet, x: TwistJet) -> TwistJet:
    ops = ops_for(y.v, x.v)
    den = ops.fmax(x.v * x.v + y.v * y.v, INERTIA_FLOOR)
    return TwistJet(ops.atan2(y.v, x.v), [(x.v * dy - y.v * dx) / den for dx, dy in zip(x.d, y.d)])


def _check(n: int) -> None:
    if n < 3:
        raise ConfigurationError(f"moments: {n} points do not make a polygon (at least 3 are needed)")


def raw_moments(x: Any, y: Any, order: int) -> dict[tuple[int, int], Any]:
    r"""The signed moments :math:`m_{pq}`, :math:`p + q \le` ``order``, of the polygon with vertices
    ``(x[i], y[i])`` in order (module docstring; numbers or symbols).

    Parameters
    ----------
    x, y : numpy.ndarray or casadi.SX, shape (N,)
        Normalized coordinates of the polygon's vertices, in order.
    order : int
        Largest order p + q.

    Returns
    -------
    dict
        ``{(p, q): m_pq}``.
    """
    n = int(x.shape[0])
    _check(n)
    out: dict[tuple[int, int], Any] = {}
    for p in range(order + 1):
        for q in range(order + 1 - p):
            scale = 1.0 / ((p + q + 2) * (p + q + 1) * comb(p + q, p))
            total: Any = 0.0
            for i in range(n):
                a, b, c, d = x[i], y[i], x[(i + 1) % n], y[(i + 1) % n]
                inner = sum(comb(k + l, l) * comb(p + q - k - l, q - l) * a ** k * c ** (p - k) * b ** l * d ** (q - l)
                            for k in range(p + 1) for l in range(q + 1))
                total = total + (a * d - c * b) * inner
            out[p, q] = scale * total
    return out


def moment_interaction(m: Callable[[int, int], Any], i: int, j: int, A: Any, B: Any, C: Any) -> list[Any]:
    """:math:`L_{m_{ij}}` of Chaumette 2004 (module docstring); ``m(p, q)`` gives the moments (0 for
    a negative index).

    Parameters
    ----------
    m : callable
        ``m(p, q)`` -> the moment :math:`m_{pq}`.
    i, j : int
        The moment's orders.
    A, B, C : float or casadi.SX
        The target plane, 1/Z = A x + B y + C.

    Returns
    -------
    list
        The six entries of :math:`L_{m_{ij}}`.
    """
    k = i + j + 3
    return [-i * (A * m(i, j) + B * m(i - 1, j + 1) + C * m(i - 1, j)) - A * m(i, j),
            -j * (A * m(i + 1, j - 1) + B * m(i, j) + C * m(i, j - 1)) - B * m(i, j),
            k * (A * m(i + 1, j) + B * m(i, j + 1) + C * m(i, j)) - C * m(i, j),
            k * m(i, j + 1) + j * m(i, j - 1),
            -k * m(i + 1, j) - i * m(i - 1, j),
            i * m(i - 1, j + 1) - j * m(i + 1, j - 1)]


def object_plane(view: View) -> tuple[Any, Any, Any]:
    """:math:`(A, B, C)` of :math:`1/Z = Ax + By + C` fitted to the points of ``view`` by least
    squares (normal equations solved by Cramer's rule; numbers or symbols).

    Parameters
    ----------
    view : View
        The current view of the target's points.

    Returns
    -------
    A, B, C : float or casadi.SX
        The plane's coefficients.
    """
    n = view.n_points
    rows = [(view.x[i], view.y[i], 1.0) for i in range(n)]
    g = [[sum(r[a] * r[b] for r in rows) for b in range(3)] for a in range(3)]
    h = [sum(rows[i][a] / view.z[i] for i in range(n)) for a in range(3)]

    def det(m: list[list[Any]]) -> Any:
        return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))

    ops = ops_for(view.x, view.z)
    full = det(g)
    full = ops.where(full >= 0, 1.0, -1.0) * ops.fmax(ops.fabs(full), 1e-300)
    return tuple(det([[h[r] if c == col else g[r][c] for c in range(3)] for r in range(3)]) / full
                 for col in range(3))


def _centred(m: dict[tuple[int, int], TwistJet], xg: TwistJet, yg: TwistJet, p: int, q: int) -> TwistJet:
    r""":math:`\mu_{pq} = \sum_{r,s} \binom pr \binom qs (-x_g)^{p-r} (-y_g)^{q-s} m_{rs}`."""
    total: Any = 0.0
    for r in range(p + 1):
        for s in range(q + 1):
            term = m[r, s] * float(comb(p, r) * comb(q, s))
            for _ in range(p - r):
                term = term * (-xg)
            for _ in range(q - s):
                term = term * (-yg)
            total = term + total
    return total


def decoupled_features(view: View, z_star: Any, a_star: Any, jacobian: bool = True,
                       orientation: str = "axis") -> list[TwistJet]:
    r""":math:`(x_n, y_n, a_n, P_x, P_y, \alpha)` of ``view`` with their twist derivatives (the rows of
    :math:`L_s`; zero when ``jacobian`` is False), for the goal's :math:`Z^*` and area :math:`a^*`;
    ``orientation`` chooses :math:`\alpha` (``"complex"`` or ``"axis"``, module docstring).

    Parameters
    ----------
    view : View
        The current view.
    z_star : float or casadi.SX
        Desired depth :math:`Z^*` (m).
    a_star : float or casadi.SX
        Desired area :math:`a^*`.
    jacobian : bool, optional
        Whether to carry the twist derivatives.
    orientation : {'axis', 'complex'}, optional
        Which definition of :math:`\alpha`.

    Returns
    -------
    list of TwistJet
        The six features with their derivatives.
    """
    ops = ops_for(view.x, view.y, view.z)
    raw = raw_moments(view.x, view.y, 4 if jacobian else 3)
    sigma = ops.where(raw[0, 0] >= 0, 1.0, -1.0)
    oriented = {key: sigma * value for key, value in raw.items()}

    def m(p: int, q: int) -> Any:
        return oriented[p, q] if p >= 0 and q >= 0 else 0.0

    plane = object_plane(view) if jacobian else (0.0, 0.0, 0.0)
    jets = {(p, q): TwistJet(m(p, q), moment_interaction(m, p, q, *plane) if jacobian else [0.0] * 6)
            for p in range(4) for q in range(4 - p)}
    area = jets[0, 0].map(ops.fmax(jets[0, 0].v, AREA_FLOOR), 1.0)
    xg, yg = jets[1, 0] / area, jets[0, 1] / area
    mu = {(p, q): _centred(jets, xg, yg, p, q) for p, q in ((2, 0), (1, 1), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3))}
    spread = mu[2, 0] + mu[0, 2]
    spread = spread.map(ops.fmax(spread.v, AREA_FLOOR * AREA_FLOOR), 1.0)
    c1, s1 = mu[2, 0] - mu[0, 2], 2.0 * mu[1, 1]
    c2, s2 = mu[0, 3] - 3.0 * mu[2, 1], mu[3, 0] - 3.0 * mu[1, 2]
    px = (c1 * c1 + s1 * s1) / (spread * spread)
    py = area * (c2 * c2 + s2 * s2) / (spread * spread * spread)
    an = z_star * _sqrt(a_star / area)
    if orientation == "complex":
        # c / (mu20 + mu02)^(3/2): the argument of c, on a scale-free value (the floor of _atan2)
        scale = spread * _sqrt(spread)
        alpha = _atan2((mu[2, 1] + mu[0, 3]) / scale, (mu[3, 0] + mu[1, 2]) / scale)
    else:
        axis = 0.5 * _atan2(s1, c1)
        c, s = ops.cos(axis.v), ops.sin(axis.v)
        skew = (c * c * c * mu[3, 0].v + 3.0 * c * c * s * mu[2, 1].v + 3.0 * c * s * s * mu[1, 2].v
                + s * s * s * mu[0, 3].v)
        alpha = axis.map(wrap_angle(ops.where(skew >= 0, axis.v, axis.v + math.pi)), 1.0)
    return [an * xg, an * yg, an, px, py, alpha]


class DecoupledMoments(FeatureSet):
    r"""The six decoupling moment features of Tahri & Chaumette 2005,
    :math:`s = (x_n, y_n, a_n, P_x, P_y, \alpha)` of the polygon of the N target points (in order),
    with the interaction matrix from Chaumette 2004's :math:`L_{m_{ij}}` (module docstring); the
    error wraps :math:`\alpha - \alpha^*` into :math:`(-\pi, \pi]`.

    Parameters
    ----------
    depth : float or None
        :math:`Z^*` of :math:`a_n`; None takes the mean of the goal depths.
    orientation : {"axis", "complex"}
        :math:`\alpha`: Tahri & Chaumette's principal axis turned by the sign of :math:`\mu'_{30}`
        (the default; a jump of :math:`\pi` where that moment changes sign, which breaks the
        predictive controllers' problem) or the argument of the centred complex moment
        :math:`c_{21}` (smooth: for the predictive controllers; module docstring).
    selection, weight
        As for every :class:`~mpcvs.features.base.FeatureSet`.
    """

    name = "moments-decoupled"
    needs = frozenset({"depth"})

    def __init__(self, *, depth: float | None = None, orientation: str = "axis",
                 selection: tuple[int, ...] | None = None, weight: float = 1.0):
        super().__init__(selection=selection, weight=weight)
        if orientation not in ORIENTATIONS:
            raise ConfigurationError(f"orientation = {orientation!r}: must be one of {ORIENTATIONS}")
        self.orientation = orientation
        if depth is not None and (isinstance(depth, bool) or not isinstance(depth, (int, float))
                                  or not 0 < depth < float("inf")):
            raise ConfigurationError(f"depth = {depth!r}: must be a finite number > 0 or None")
        self.depth = None if depth is None else float(depth)

    def dimension(self, n_points: int) -> int:
        _check(n_points)
        return 6

    def _goal(self, goal: View) -> tuple[Any, Any]:
        """:math:`Z^*` and :math:`a^*`."""
        ops = ops_for(goal.x, goal.z)
        n = goal.n_points
        z_star = self.depth if self.depth is not None else sum(goal.z[i] for i in range(n)) / n
        return z_star, ops.fmax(ops.fabs(raw_moments(goal.x, goal.y, 0)[0, 0]), AREA_FLOOR)

    def value(self, view: View, goal: View) -> Any:
        ops = ops_for(view.x, view.y, goal.x, goal.z)
        self.dimension(view.n_points)
        return ops.vector([j.v for j in decoupled_features(view, *self._goal(goal), jacobian=False,
                                                          orientation=self.orientation)])

    def interaction(self, view: View, goal: View) -> Any:
        ops = ops_for(view.x, view.y, view.z, goal.x, goal.z)
        self.dimension(view.n_points)
        return ops.matrix([j.d for j in decoupled_features(view, *self._goal(goal),
                                                               orientation=self.orientation)])

    def error(self, s: Any, s_star: Any) -> Any:
        r""":math:`e = s - s^*` with :math:`\alpha - \alpha^*` wrapped into :math:`(-\pi, \pi]`.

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
            d.reshape(-1)[5] = wrap_angle(d.reshape(-1)[5])
            return d
        return ops.vcat([d[i] for i in range(5)] + [wrap_angle(d[5])])

    def settings(self) -> dict[str, Any]:
        return {**super().settings(), "depth": self.depth, "orientation": self.orientation}

    def __repr__(self) -> str:
        return (f"DecoupledMoments(depth={self.depth!r}, orientation={self.orientation!r}, "
                f"selection={self.selection!r}, weight={self.weight!r})")


register_feature("moments-decoupled", DecoupledMoments, "moment invariants decoupling the six axes (Tahri-Chaumette)")
