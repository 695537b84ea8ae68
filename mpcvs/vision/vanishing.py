r"""Rotation and depth ratios from vanishing points with an unknown calibration (seed 003 VI-D.2).

A vanishing point is the image of a direction, a point of the plane at infinity
(:math:`d^* = \infty`), for which the homography of eq. 5 reduces to :math:`H = R` (eq. 86), so its
pixels obey :math:`p_i = \alpha_i \bar R p_i^*` with :math:`\bar R = ARA^{-1}` (eq. 87-88),
:math:`R = {}^cR_{c^*}`. Four vanishing points, no three images collinear, give twelve equations
for the eight entries of :math:`\bar R_n = \bar R/\bar R_{33}` and four scales
(:func:`collineation`, eq. 89), and :math:`\det\bar R = 1` fixes the scale:
:math:`\bar R = \bar R_n / \sqrt[3]{\det\bar R_n}` (eq. 90-92).

:func:`similar_quaternion` reads the measurable quaternion of eq. 96 from :math:`\bar R`:
:math:`\bar q_0 = \tfrac12\sqrt{1 + \operatorname{tr}\bar R} = q_0`,
:math:`\bar q_v = \tfrac12\sqrt{3 - \operatorname{tr}\bar R}\,\bar u = \gamma A q_v` (eq. 97), with
:math:`q` the quaternion of :math:`{}^{c^*}R_c = R^T` (the convention of :mod:`mpcvs.laws.adaptive`).
The eigenvector :math:`\bar u` of :math:`\bar R` (eigenvalue 1) is :math:`\pm Au`; its sign is the one
for which :math:`(w\times\bar Rw)^T\bar u > 0` for any :math:`w` off the axis, since
:math:`Aa\times Ab = \det(A)A^{-T}(a\times b)`.

:func:`projective_depth_ratios`: with :math:`\bar R` known, the projective homography of the
target's plane :math:`G = AHA^{-1} = \bar R + ab^T` (eq. 9) is fixed in scale by the double
eigenvalue 1 of :math:`\bar R^{-1}G`; then :math:`\alpha_i = 1/(Gp_i^*)_3`.
"""

from __future__ import annotations

import numpy as np

from ..errors import GeometryError
from .homography import check_pairs, collineation, hartley_normalization

__all__ = ["line_intersection", "rotation_from_vanishing_points", "similar_quaternion", "projective_depth_ratios"]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs ~10x more at this size)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def line_intersection(p1: np.ndarray, p2: np.ndarray, p3: np.ndarray, p4: np.ndarray) -> np.ndarray:
    """Unit homogeneous intersection (3,) of the image lines (p1, p2) and (p3, p4) (pixels): the
    vanishing point of two parallel 3D lines (third entry 0 when their images are parallel).

    Parameters
    ----------
    p1, p2 : numpy.ndarray, shape (2,)
        Two pixels of the first line.
    p3, p4 : numpy.ndarray, shape (2,)
        Two pixels of the second line.

    Returns
    -------
    numpy.ndarray, shape (3,)
        The unit homogeneous intersection.
    """
    h = [(float(p[0]), float(p[1]), 1.0) for p in (p1, p2, p3, p4)]
    point = _cross(_cross(h[0], h[1]), _cross(h[2], h[3]))
    norm = float(np.linalg.norm(point))
    scale = (1.0 + max(abs(c) for q in h for c in q[:2])) ** 4
    if not np.isfinite(norm) or norm <= 1e-12 * scale:
        raise GeometryError("the two image lines coincide or are degenerate: no vanishing point")
    return point / norm


def rotation_from_vanishing_points(current: np.ndarray, desired: np.ndarray, scale: float = 1000.0) -> np.ndarray:
    r""":math:`\bar R = ARA^{-1}` (eq. 87-92) from four (or more) vanishing points, homogeneous (N, 3)
    pixels in the current and the desired image; ``scale`` (px) conditions the system. GeometryError
    when three of them are collinear or :math:`\det\bar R_n` vanishes.

    Parameters
    ----------
    current : numpy.ndarray, shape (N, 3)
        Homogeneous vanishing points now (pixels).
    desired : numpy.ndarray, shape (N, 3)
        The same at the goal.
    scale : float, optional
        Conditioning scale (px).

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        :math:`\bar R`.
    """
    cur, des = np.asarray(current, float), np.asarray(desired, float)
    if cur.shape != des.shape or cur.ndim != 2 or cur.shape[1] != 3 or len(cur) < 4 \
            or not (np.isfinite(cur).all() and np.isfinite(des).all()):
        raise GeometryError(f"need two finite (N >= 4, 3) arrays of homogeneous vanishing points, "
                            f"got {cur.shape} and {des.shape}")
    t = np.diag([1.0 / scale, 1.0 / scale, 1.0])
    r_n = collineation(cur, des, t, t, "rotation from vanishing points (three of them collinear?)")
    det = float(np.linalg.det(r_n))
    if abs(det) < 1e-12 * float(np.abs(r_n).max()) ** 3:
        raise GeometryError("singular collineation of the vanishing points")
    return r_n / np.cbrt(det)


def similar_quaternion(rbar: np.ndarray) -> tuple[float, np.ndarray]:
    r"""``(q0_bar, qv_bar)`` of eq. 96 from :math:`\bar R` (module docstring for the sign).

    Parameters
    ----------
    rbar : numpy.ndarray, shape (3, 3)
        :math:`\bar R`.

    Returns
    -------
    q0_bar : float
        Scalar part.
    qv_bar : numpy.ndarray, shape (3,)
        Vector part.
    """
    rbar = np.asarray(rbar, float)
    trace = float(np.trace(rbar))
    q0 = 0.5 * np.sqrt(max(1.0 + trace, 0.0))
    size = 0.5 * np.sqrt(max(3.0 - trace, 0.0))
    if size < 1e-12:
        return q0, np.zeros(3)
    values, vectors = np.linalg.eig(rbar)
    axis = np.real(vectors[:, int(np.argmin(np.abs(values - 1.0)))])
    axis /= np.linalg.norm(axis)
    probe = np.eye(3)[int(np.argmin(np.abs(axis)))]
    if _cross(probe, rbar @ probe) @ axis < 0:
        axis = -axis
    # q is the quaternion of R^T: its vector part points against R's axis
    return q0, -size * axis


def projective_depth_ratios(current: np.ndarray, desired: np.ndarray, rbar: np.ndarray) -> np.ndarray:
    r""":math:`\alpha_i = z_i^*/z_i` of the coplanar points (pixels (N, 2), N >= 4) from the
    projective homography scaled by :math:`\bar R` (module docstring). GeometryError when the
    points are degenerate or :math:`\alpha_i` are not all positive.

    Parameters
    ----------
    current : numpy.ndarray, shape (N, 2)
        Pixels now.
    desired : numpy.ndarray, shape (N, 2)
        Pixels at the goal.
    rbar : numpy.ndarray, shape (3, 3)
        :math:`\bar R`.

    Returns
    -------
    numpy.ndarray, shape (N,)
        :math:`\alpha_i`.
    """
    cur, des = check_pairs(current, desired, minimum=4, what="the projective homography")
    ch, dh = (np.column_stack([p, np.ones(len(p))]) for p in (cur, des))
    g = collineation(ch, dh, hartley_normalization(ch), hartley_normalization(dh),
                     "projective homography (three of the points collinear?)")
    values = np.sort_complex(np.linalg.eigvals(np.linalg.solve(rbar, g)))
    gaps = np.abs(np.diff(values))
    k = int(np.argmin(gaps))
    double = float(np.real(values[k] + values[k + 1]) / 2.0)
    if not np.isfinite(double) or abs(double) < 1e-12:
        raise GeometryError("no double eigenvalue in R_bar^-1 G: the rotation and the plane disagree")
    g = g / double
    alpha = 1.0 / (dh @ g.T)[:, 2]
    if not (np.isfinite(alpha).all() and np.all(alpha > 0)):
        raise GeometryError(f"depth ratios {alpha} are not all positive")
    return alpha
