r"""Ellipses: the image of a circle or of a sphere (ViSP ``vpFeatureEllipse``; Chaumette 2004).

**Geometry.** The target carries a :class:`Circle` (centre :math:`c`, unit normal :math:`n`, radius
:math:`R` in the object frame) or a :class:`Sphere` (centre :math:`c`, radius :math:`R`). With the
pose :math:`{}^cM_o = (R_{co}, t)` the centre in the camera frame is :math:`X_0 = R_{co} c + t`
(and the normal :math:`n_c = R_{co} n`). An image point :math:`m = (x, y, 1)` is on the image
contour when :math:`m^T Q m = 0`, with the conic (derived from :math:`P = Z m`)

.. math::
    Q_{circle} &= d^2 I - d\,(X_0 n_c^T + n_c X_0^T) + (\lVert X_0\rVert^2 - R^2)\, n_c n_c^T,
    \qquad d = n_c^T X_0 \\
    Q_{sphere} &= X_0 X_0^T - (\lVert X_0\rVert^2 - R^2)\, I

(the circle: the ray through :math:`m` meets the circle's plane at :math:`P = d\,m/(n_c^T m)`,
at distance :math:`R` from :math:`X_0`; the sphere: the cone of the rays tangent to it).

**Features** (Chaumette 2004, sec. IV; ViSP ``vpFeatureEllipse``): :math:`s = (x_g, y_g, n_{20},
n_{11}, n_{02})`, the centroid and the normalized centred moments :math:`n_{ij} = \mu_{ij}/a` of
the elliptic region. Writing :math:`Q = \begin{pmatrix} M & q \\ q^T & q_{22}\end{pmatrix}`, the
region is :math:`(p - p_g)^T M (p - p_g) \le k` with

.. math::
    p_g = -M^{-1} q, \qquad k = q^T M^{-1} q - q_{22}, \qquad
    \begin{pmatrix} n_{20} & n_{11} \\ n_{11} & n_{02}\end{pmatrix} = \tfrac14\, k\, M^{-1}

(the second moments of the region :math:`u^T S u \le 1` are :math:`a\,S^{-1}/4`; the semi-axes are
:math:`2\sqrt{\lambda_i}` of that matrix). :func:`conic_ellipse` computes them from :math:`Q`.

**Interaction matrix** (Chaumette 2004, the moment interaction of sec. III with the third-order
centred moments of an ellipse zero; the matrix of ViSP's ``vpFeatureEllipse::interaction``, whose
``mu_ij`` are the :math:`4 n_{ij}` here): with the depth information of the contour
:math:`1/Z = A x + B y + C` and :math:`1/Z_g = A x_g + B y_g + C`,

.. math::
    L_{x_g} &= (-1/Z_g,\ 0,\ x_g/Z_g + 4(A n_{20} + B n_{11}),\ x_g y_g + 4 n_{11},\
               -(1 + x_g^2 + 4 n_{20}),\ y_g) \\
    L_{y_g} &= (0,\ -1/Z_g,\ y_g/Z_g + 4(A n_{11} + B n_{02}),\ 1 + y_g^2 + 4 n_{02},\
               -x_g y_g - 4 n_{11},\ -x_g) \\
    L_{n_{20}} &= (-2(A n_{20} + B n_{11}),\ 0,\ 2((1/Z_g + A x_g) n_{20} + B x_g n_{11}),\
               2 (y_g n_{20} + x_g n_{11}),\ -4 x_g n_{20},\ 2 n_{11}) \\
    L_{n_{11}} &= (-(A n_{11} + B n_{02}),\ -(A n_{20} + B n_{11}),\
               A y_g n_{20} + (3/Z_g - C) n_{11} + B x_g n_{02},\ 3 y_g n_{11} + x_g n_{02},\
               -y_g n_{20} - 3 x_g n_{11},\ n_{02} - n_{20}) \\
    L_{n_{02}} &= (0,\ -2(A n_{11} + B n_{02}),\ 2((1/Z_g + B y_g) n_{02} + A y_g n_{11}),\
               4 y_g n_{02},\ -2 (y_g n_{11} + x_g n_{02}),\ -2 n_{11}).

For a circle the contour lies in its plane :math:`n_c^T P = d`: :math:`(A, B, C) = n_c/d`. For a
sphere it is the limb, the circle where the tangent rays touch, in the plane
:math:`X_0^T P = \lVert X_0\rVert^2 - R^2`: :math:`(A, B, C) = X_0/(\lVert X_0\rVert^2 - R^2)`
(ViSP's ``vpFeatureBuilder`` for a ``vpSphere``). The limb slides on the sphere as the camera moves,
but the image velocity of a contour normal to itself is that of the surface point, so the same
matrix holds; the tests check both against finite differences of the projected ellipse.

**Degenerate geometry.** A circle seen edge-on (its plane through the optical centre, :math:`d = 0`)
projects to a segment: :math:`M` is singular and :math:`1/d` unbounded. A circle crossing the camera
plane, or a camera inside the sphere, gives no ellipse (:math:`\det M \le 0`). The symbolic and
numeric kernels guard the divisions (:math:`|\det M| \ge 10^{-12}\,\lVert M\rVert_F^2`,
:math:`|d| \ge 10^{-9}\lVert X_0\rVert`; :data:`CONIC_FLOOR`, :data:`PLANE_FLOOR`), so nothing is
NaN, and :func:`ellipse_condition` measures how close the view is to degenerate (1 for a
fronto-parallel circle, 0 edge-on, < 0 for no ellipse). :meth:`Circle.ellipse` and
:meth:`Sphere.ellipse` on numbers raise :class:`~mpcvs.errors.GeometryError` naming the case, and
the proportional law reports the rank-deficient matrix of an edge-on circle as
``singular_interaction`` with a finite twist.

**Measured ellipses.** A dot tracker measures a dot's ellipse in pixels: the centroid
:math:`(u_g, v_g)` and the second centred moments :math:`S_p = \begin{pmatrix} m_{20} & m_{11} \\
m_{11} & m_{02}\end{pmatrix}` of its region (:math:`\mu_{ij}/a`, px², the optical blur taken off:
:mod:`mpcvs.world.detected_features`). Pixels are :math:`p = K_2\,m + p_0` with
:math:`K_2 = \begin{pmatrix} f_x & s \\ 0 & f_y\end{pmatrix}`, so the normalized features are
(:func:`ellipse_from_pixels`)

.. math::
    (x_g, y_g) = K_2^{-1}\,((u_g, v_g) - p_0), \qquad
    \begin{pmatrix} n_{20} & n_{11} \\ n_{11} & n_{02}\end{pmatrix} = K_2^{-1} S_p K_2^{-T}

(the moments of a linear image of a region transform as :math:`K_2^{-1} S K_2^{-T}`). An
:class:`EllipseFeatures` of a dot (``dot = i``, the dot centred on target point i) takes its value
from the measured ellipse of that dot when the view carries one (:attr:`View.moments
<mpcvs.features.base.View.moments>`, the servo's ``"moments"``), and the interaction matrix at that
value with the plane :math:`(A, B, C)` of the pose estimate; where the dot is not measured (an ideal
sensor, a lost dot, a prediction, the goal) both come from the pose, as above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..backend import ops_for
from ..errors import ConfigurationError, GeometryError
from .base import FeatureSet, View, register_feature

__all__ = ["CONIC_FLOOR", "PLANE_FLOOR", "Circle", "Sphere", "conic_ellipse", "ellipse_condition",
           "ellipse_interaction_rows", "ellipse_from_pixels", "EllipseFeatures", "circle_ellipse", "sphere_ellipse"]

#: Lower bound on :math:`|\det M| / \lVert M\rVert_F^2` in the divisions (module docstring).
CONIC_FLOOR = 1e-12
#: Lower bound on :math:`|d| / \lVert X_0\rVert` (circle) or :math:`(\lVert X_0\rVert^2 - R^2)/
#: \lVert X_0\rVert^2` (sphere) in the plane parameters (module docstring).
PLANE_FLOOR = 1e-9
#: :func:`ellipse_condition` below which :meth:`Circle.ellipse` refuses a view as edge-on.
EDGE_ON = 1e-6


def _vector3(name: str, value: Any) -> tuple[float, float, float]:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigurationError(f"{name} = {value!r}: must be 3 finite numbers") from None
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise ConfigurationError(f"{name} = {value!r}: must be 3 finite numbers")
    return float(arr[0]), float(arr[1]), float(arr[2])


def _radius(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < math.inf:
        raise ConfigurationError(f"radius = {value!r}: must be a finite number > 0 (m)")
    return float(value)


def _in_camera(cMo: Any, p: Sequence[float], translate: bool) -> list[Any]:
    """:math:`R_{co} p (+ t)` entry by entry (numbers or symbols)."""
    return [sum(cMo[i, j] * p[j] for j in range(3)) + (cMo[i, 3] if translate else 0.0) for i in range(3)]


def _signed_floor(ops: Any, value: Any, floor: Any) -> Any:
    """``value`` pushed away from zero to at least ``floor`` in magnitude, keeping its sign."""
    return ops.where(value >= 0, 1.0, -1.0) * ops.fmax(ops.fabs(value), floor)


@dataclass(frozen=True)
class Circle:
    """A circle of the target: centre and unit normal in the object frame, radius (m).

    Parameters
    ----------
    centre : tuple of float
        Centre in the object frame (m).
    normal : tuple of float
        Unit normal in the object frame.
    radius : float
        Radius (m).
    """

    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    radius: float = 0.1

    def __post_init__(self) -> None:
        centre, normal = _vector3("centre", self.centre), _vector3("normal", self.normal)
        length = math.sqrt(sum(v * v for v in normal))
        if length < 1e-9:
            raise ConfigurationError(f"normal = {self.normal!r}: must not be zero")
        object.__setattr__(self, "centre", centre)
        object.__setattr__(self, "normal", tuple(v / length for v in normal))
        object.__setattr__(self, "radius", _radius(self.radius))

    def conic(self, cMo: Any) -> list[list[Any]]:
        """:math:`Q_{circle}` (module docstring) seen from ``cMo``, a 3 x 3 nested list.

        Parameters
        ----------
        cMo : numpy.ndarray or casadi.SX, shape (4, 4)
            Pose of the object in the camera frame.

        Returns
        -------
        list of list
            The 3 x 3 conic of the circle's image.
        """
        x0, n = _in_camera(cMo, self.centre, True), _in_camera(cMo, self.normal, False)
        d = sum(a * b for a, b in zip(n, x0))
        h = sum(a * a for a in x0) - self.radius ** 2
        return [[(d * d if i == j else 0.0) - d * (x0[i] * n[j] + n[i] * x0[j]) + h * n[i] * n[j]
                 for j in range(3)] for i in range(3)]

    def plane(self, cMo: Any) -> tuple[Any, Any, Any]:
        """:math:`(A, B, C) = n_c/d` of the circle's plane, :math:`1/Z = Ax + By + C`.

        Parameters
        ----------
        cMo : numpy.ndarray or casadi.SX, shape (4, 4)
            Pose of the object in the camera frame.

        Returns
        -------
        A, B, C : float or casadi.SX
            The plane's coefficients.
        """
        ops = ops_for(cMo)
        x0, n = _in_camera(cMo, self.centre, True), _in_camera(cMo, self.normal, False)
        d = sum(a * b for a, b in zip(n, x0))
        d = _signed_floor(ops, d, PLANE_FLOOR * ops.sqrt(sum(a * a for a in x0)))
        return n[0] / d, n[1] / d, n[2] / d

    def ellipse(self, cMo: np.ndarray) -> np.ndarray:
        """The true ellipse :math:`(x_g, y_g, n_{20}, n_{11}, n_{02})` seen from the pose ``cMo``
        (NumPy); :class:`~mpcvs.errors.GeometryError` when the circle is seen edge-on or crosses
        the camera plane.

        Parameters
        ----------
        cMo : numpy.ndarray, shape (4, 4)
            Pose of the object in the camera frame.

        Returns
        -------
        numpy.ndarray, shape (5,)
            The ellipse features.
        """
        return _checked_ellipse(self.conic(np.asarray(cMo, float)), "circle")


@dataclass(frozen=True)
class Sphere:
    """A sphere of the target: centre in the object frame, radius (m).

    Parameters
    ----------
    centre : tuple of float
        Centre in the object frame (m).
    radius : float
        Radius (m).
    """

    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.1

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _vector3("centre", self.centre))
        object.__setattr__(self, "radius", _radius(self.radius))

    def conic(self, cMo: Any) -> list[list[Any]]:
        """:math:`Q_{sphere}` (module docstring) seen from ``cMo``, a 3 x 3 nested list.

        Parameters
        ----------
        cMo : numpy.ndarray or casadi.SX, shape (4, 4)
            Pose of the object in the camera frame.

        Returns
        -------
        list of list
            The 3 x 3 conic of the sphere's limb.
        """
        x0 = _in_camera(cMo, self.centre, True)
        h = sum(a * a for a in x0) - self.radius ** 2
        return [[x0[i] * x0[j] - (h if i == j else 0.0) for j in range(3)] for i in range(3)]

    def plane(self, cMo: Any) -> tuple[Any, Any, Any]:
        r""":math:`(A, B, C) = X_0/(\lVert X_0\rVert^2 - R^2)` of the limb's plane.

        Parameters
        ----------
        cMo : numpy.ndarray or casadi.SX, shape (4, 4)
            Pose of the object in the camera frame.

        Returns
        -------
        A, B, C : float or casadi.SX
            The plane's coefficients.
        """
        ops = ops_for(cMo)
        x0 = _in_camera(cMo, self.centre, True)
        norm2 = sum(a * a for a in x0)
        h = _signed_floor(ops, norm2 - self.radius ** 2, PLANE_FLOOR * norm2)
        return x0[0] / h, x0[1] / h, x0[2] / h

    def ellipse(self, cMo: np.ndarray) -> np.ndarray:
        """The true ellipse seen from ``cMo`` (NumPy); :class:`~mpcvs.errors.GeometryError` when
        the camera is inside the sphere or the sphere is not in front of it.

        Parameters
        ----------
        cMo : numpy.ndarray, shape (4, 4)
            Pose of the object in the camera frame.

        Returns
        -------
        numpy.ndarray, shape (5,)
            The ellipse features.
        """
        cMo = np.asarray(cMo, float)
        x0 = np.array(_in_camera(cMo, self.centre, True))
        if x0 @ x0 <= self.radius ** 2 or x0[2] <= self.radius:
            raise GeometryError(f"sphere: not entirely in front of the camera (centre at {x0.round(4).tolist()}, "
                                f"radius {self.radius}); its image is not an ellipse")
        return _checked_ellipse(self.conic(cMo), "sphere")


def ellipse_condition(q: Sequence[Sequence[Any]]) -> Any:
    r""":math:`\det M / \lVert M\rVert_F^2` of the conic ``q`` (scale-free, at most 1/2 for a circle
    image, 0 for a segment, < 0 for a hyperbola; numbers or symbols).

    Parameters
    ----------
    q : sequence of sequence, 3 x 3
        The conic matrix Q (numbers or symbols).

    Returns
    -------
    float or casadi.SX
        The scale-free condition.
    """
    a, b, c = q[0][0], q[0][1], q[1][1]
    return (a * c - b * b) / (a * a + 2.0 * b * b + c * c + 1e-300)


def conic_ellipse(q: Sequence[Sequence[Any]]) -> list[Any]:
    """:math:`(x_g, y_g, n_{20}, n_{11}, n_{02})` of the conic :math:`m^T Q m = 0` (module docstring),
    with the guarded determinant; numbers or symbols.

    Parameters
    ----------
    q : sequence of sequence, 3 x 3
        The conic matrix Q (numbers or symbols).

    Returns
    -------
    list
        The five ellipse features.
    """
    ops = ops_for(*[v for row in q for v in row])
    a, b, c = q[0][0], q[0][1], q[1][1]
    q0, q1, q22 = q[0][2], q[1][2], q[2][2]
    det = _signed_floor(ops, a * c - b * b, CONIC_FLOOR * (a * a + 2.0 * b * b + c * c) + 1e-300)
    xg, yg = -(c * q0 - b * q1) / det, -(a * q1 - b * q0) / det
    k = (c * q0 * q0 - 2.0 * b * q0 * q1 + a * q1 * q1) / det - q22
    scale = k / (4.0 * det)
    return [xg, yg, scale * c, -scale * b, scale * a]


def _checked_ellipse(q: list[list[float]], what: str) -> np.ndarray:
    condition = float(ellipse_condition(q))
    if condition < EDGE_ON:
        raise GeometryError(f"{what}: seen edge-on or crossing the camera plane (conic condition "
                            f"{condition:.3g} < {EDGE_ON:g}); its image is not an ellipse")
    return np.array(conic_ellipse(q), dtype=float)


def ellipse_interaction_rows(xg: Any, yg: Any, n20: Any, n11: Any, n02: Any,
                             a: Any, b: Any, c: Any) -> list[list[Any]]:
    """The five rows of :math:`L_s` of the ellipse :math:`(x_g, y_g, n_{20}, n_{11}, n_{02})` with the
    contour's plane :math:`1/Z = a x + b y + c` (module docstring), as lists.

    Parameters
    ----------
    xg, yg : float or casadi.SX
        Centre of the ellipse (normalized).
    n20, n11, n02 : float or casadi.SX
        Its normalized centred moments.
    a, b, c : float or casadi.SX
        The contour's plane, 1/Z = a x + b y + c.

    Returns
    -------
    list of list
        The five rows of :math:`L_s`.
    """
    iz = a * xg + b * yg + c
    zero = 0.0 * xg
    an_x, an_y = a * n20 + b * n11, a * n11 + b * n02
    return [
        [-iz, zero, xg * iz + 4.0 * an_x, xg * yg + 4.0 * n11, -(1.0 + xg * xg + 4.0 * n20), yg],
        [zero, -iz, yg * iz + 4.0 * an_y, 1.0 + yg * yg + 4.0 * n02, -xg * yg - 4.0 * n11, -xg],
        [-2.0 * an_x, zero, 2.0 * ((iz + a * xg) * n20 + b * xg * n11), 2.0 * (yg * n20 + xg * n11),
         -4.0 * xg * n20, 2.0 * n11],
        [-an_y, -an_x, a * yg * n20 + (3.0 * iz - c) * n11 + b * xg * n02, 3.0 * yg * n11 + xg * n02,
         -yg * n20 - 3.0 * xg * n11, n02 - n20],
        [zero, -2.0 * an_y, 2.0 * ((iz + b * yg) * n02 + a * yg * n11), 4.0 * yg * n02,
         -2.0 * (yg * n11 + xg * n02), -2.0 * n11],
    ]


def ellipse_from_pixels(moments: np.ndarray, camera: Any) -> np.ndarray:
    r"""The normalized ellipses ``(x_g, y_g, n20, n11, n02)`` (N, 5) of the ellipses measured in
    pixels ``(u_g, v_g, m20, m11, m02)`` (N, 5; px, px²) through ``camera``'s intrinsics (module
    docstring, *Measured ellipses*); NaN rows stay NaN.

    Parameters
    ----------
    moments : numpy.ndarray, shape (N, 5)
        Centroids (px) and second centred moments :math:`\mu_{ij}/a` (px², blur taken off).
    camera : PinholeCamera
        The camera model (fx, fy, u0, v0, skew).

    Returns
    -------
    numpy.ndarray, shape (N, 5)
        The ellipse features in normalized coordinates.
    """
    moments = np.asarray(moments, dtype=float).reshape(-1, 5)
    k_inv = np.linalg.inv(np.array([[camera.fx, camera.skew], [0.0, camera.fy]]))
    out = np.empty_like(moments)
    out[:, :2] = camera.to_normalized(moments[:, :2])
    s = np.stack([moments[:, [2, 3]], moments[:, [3, 4]]], axis=1)  # (N, 2, 2)
    n = k_inv @ s @ k_inv.T
    out[:, 2], out[:, 3], out[:, 4] = n[:, 0, 0], n[:, 0, 1], n[:, 1, 1]
    return out


class EllipseFeatures(FeatureSet):
    r"""The ellipse of a circle or sphere of the target, :math:`s = (x_g, y_g, n_{20}, n_{11}, n_{02})`,
    with the interaction matrix of the module docstring (ViSP ``vpFeatureEllipse``).

    The value and the depth information :math:`(A, B, C)` are computed from the target pose of the
    view (``needs = {"pose"}``: the pose estimator of the classical laws, the predicted pose of the
    global model of the predictive controllers), so the feature is the projection of the geometry,
    written once (:meth:`Circle.conic`, :meth:`Sphere.conic`). The field-of-view constraint of the
    predictive controllers keeps the corners of the ellipse's bounding box in the image
    (:meth:`visibility`: the whole contour, not the target's points); the target's points (the
    circle's contour, ``[target] shape = "circle"``, or markers on the sphere) give the pose
    estimate. :meth:`independent_rows` declares the rank 3 of a sphere's matrix.

    With ``dot = i`` the circle is the dot of target point i, and the value is the dot's measured
    ellipse where the view has it (module docstring, *Measured ellipses*; ``needs = {"pose",
    "moments"}``).

    Parameters
    ----------
    shape : Circle or Sphere
        The geometry in the object frame.
    dot : int or None
        The target point whose dot is this circle (its measured ellipse is the value); None: the
        value is always the projection at the pose.
    selection, weight
        As for every :class:`~mpcvs.features.base.FeatureSet`.
    """

    name = "ellipse"
    needs = frozenset({"pose"})

    def __init__(self, shape: Circle | Sphere, *, dot: int | None = None, selection: tuple[int, ...] | None = None,
                 weight: float = 1.0):
        super().__init__(selection=selection, weight=weight)
        if not isinstance(shape, (Circle, Sphere)):
            raise ConfigurationError(f"shape = {shape!r}: must be a Circle or a Sphere")
        if dot is not None and (isinstance(dot, bool) or not isinstance(dot, int) or dot < 0):
            raise ConfigurationError(f"dot = {dot!r}: must be None or the index (>= 0) of a target point")
        if dot is not None and not isinstance(shape, Circle):
            raise ConfigurationError(f"dot = {dot!r}: a dot is a circle (shape is {shape!r})")
        self.shape = shape
        self.dot = dot
        if dot is not None:
            self.needs = frozenset({"pose", "moments"})

    def dimension(self, n_points: int) -> int:
        if self.dot is not None and self.dot >= n_points:
            raise ConfigurationError(f"dot = {self.dot}: the target has {n_points} points")
        return 5

    def _ellipse(self, view: View) -> list[Any]:
        """The measured ellipse of the dot where the view has it, else the projection at the pose."""
        s = conic_ellipse(self.shape.conic(view.cMo))
        if self.dot is None or view.moments is None:
            return s
        ops = ops_for(view.cMo, view.moments)
        measured = [view.moments[5 * self.dot + j] for j in range(5)]
        finite = measured[0] * 0.0 + 1.0
        for m in measured:
            finite = finite * (ops.fabs(m) < math.inf)
        return [ops.where(finite > 0.5, m, p) for m, p in zip(measured, s)]

    def value(self, view: View, goal: View) -> Any:
        return ops_for(view.cMo).vector(self._ellipse(view))

    def interaction(self, view: View, goal: View) -> Any:
        ops = ops_for(view.cMo)
        return ops.matrix(ellipse_interaction_rows(*self._ellipse(view), *self.shape.plane(view.cMo)))

    def independent_rows(self, n_points: int) -> np.ndarray | None:
        """The ellipse of a sphere fixes only the direction and distance of its centre: :math:`L_s`
        has rank 3, spanned by the rows of :math:`(x_g, y_g, n_{20} + n_{02})` (ViSP servoes a sphere
        on 3 features too); a circle's five rows are independent (None).

        Parameters
        ----------
        n_points : int
            Number of target points (unused: the ellipse is one contour).

        Returns
        -------
        numpy.ndarray or None
            The 3 x 5 row combination for a sphere, None for a circle.
        """
        if isinstance(self.shape, Sphere):
            return np.array([[1.0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0], [0, 0, 1.0, 0, 1.0]])
        return None

    def visibility(self, view: View) -> tuple[Any, Any]:
        r"""The corners of the bounding box of the ellipse,
        :math:`(x_g \pm 2\sqrt{n_{20}},\ y_g \pm 2\sqrt{n_{02}})`: the region
        :math:`u^T S u \le 1` reaches :math:`\pm\sqrt{(S^{-1})_{11}}` along x, and
        :math:`S^{-1} = 4 N` (module docstring), so the box of the contour (the limb of a sphere, the
        circle) is exact.

        Parameters
        ----------
        view : View
            The current view.

        Returns
        -------
        x, y : numpy.ndarray or casadi.SX
            The four corners of the bounding box.
        """
        ops = ops_for(view.cMo)
        xg, yg, n20, _, n02 = conic_ellipse(self.shape.conic(view.cMo))
        dx, dy = 2.0 * ops.sqrt(ops.fmax(n20, CONIC_FLOOR)), 2.0 * ops.sqrt(ops.fmax(n02, CONIC_FLOOR))
        return (ops.vector([xg - dx, xg + dx, xg + dx, xg - dx]), ops.vector([yg - dy, yg - dy, yg + dy, yg + dy]))

    def settings(self) -> dict[str, Any]:
        kind = "circle" if isinstance(self.shape, Circle) else "sphere"
        return {**super().settings(), "shape": {"kind": kind, **{k: v for k, v in vars(self.shape).items()}},
                "dot": self.dot}

    def __repr__(self) -> str:
        return (f"EllipseFeatures({self.shape!r}, dot={self.dot!r}, selection={self.selection!r}, "
                f"weight={self.weight!r})")


def circle_ellipse(centre: Sequence[float] = (0.0, 0.0, 0.0), normal: Sequence[float] = (0.0, 0.0, 1.0),
                   radius: float = 0.1, **options: Any) -> EllipseFeatures:
    """The ellipse of a :class:`Circle` (registered as ``"ellipse-circle"``).

    Parameters
    ----------
    centre : sequence of float
        Centre of the circle in the object frame (m).
    normal : sequence of float
        Unit normal in the object frame.
    radius : float
        Radius (m).
    **options
        Keywords of :class:`EllipseFeatures` (selection, weight ...).

    Returns
    -------
    EllipseFeatures
        The feature set.
    """
    return EllipseFeatures(Circle(centre, normal, radius), **options)


def sphere_ellipse(centre: Sequence[float] = (0.0, 0.0, 0.0), radius: float = 0.1,
                   **options: Any) -> EllipseFeatures:
    """The ellipse of a :class:`Sphere` (registered as ``"ellipse-sphere"``).

    Parameters
    ----------
    centre : sequence of float
        Centre of the sphere in the object frame (m).
    radius : float
        Radius (m).
    **options
        Keywords of :class:`EllipseFeatures` (selection, weight ...).

    Returns
    -------
    EllipseFeatures
        The feature set.
    """
    return EllipseFeatures(Sphere(centre, radius), **options)


register_feature("ellipse-circle", circle_ellipse, "the moments of the ellipse a circle projects to")
register_feature("ellipse-sphere", sphere_ellipse, "the moments of the ellipse a sphere projects to")
