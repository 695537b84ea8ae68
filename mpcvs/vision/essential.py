r"""Essential matrix of a non-planar target between the current and the desired image (seed 004).

Same frames as :mod:`mpcvs.vision.homography` (seed 003, eq. 2): :math:`\bar m_j = R\,\bar m_j^* + x`
with :math:`R = {}^{c}R_{c^*}` and :math:`x = {}^{c}t_{c^*}` (seed 004 writes
:math:`z_j m_j = z_j^* R m_j^* + x`). Non-coplanar points satisfy the epipolar constraint
(seed 004, "Structure from Motion Review")

.. math:: m_j^T E\, m_j^* = 0, \qquad E = [x]_\times R,

from which :math:`R` and :math:`x / \|x\|` are recovered: the scale of :math:`x` is lost, and
the estimate breaks down as :math:`x \to 0` (seed 004), where a homography or a pure rotation
model must be used instead. In OpenCV's terms the desired image is ``points1`` and the current
one ``points2``: ``cv2.recoverPose`` returns the change of basis ``x2 = R x1 + t``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import PinholeCamera
from ..errors import GeometryError
from .homography import check_pairs, dlt, hartley_normalization, homogeneous_normalized

__all__ = ["EssentialEstimate", "essential_from_pixels"]


@dataclass(frozen=True)
class EssentialEstimate:
    r"""Relative pose of the desired camera in the current one, translation up to scale.

    Attributes
    ----------
    essential : (3, 3) array
        :math:`E = [x]_\times R` with singular values (1, 1, 0): :math:`m_j^T E m_j^* = 0`.
    rotation : (3, 3) array
        :math:`R = {}^{c}R_{c^*}`.
    translation : (3,) array
        :math:`x/\|x\|`, the unit direction of :math:`{}^{c}t_{c^*}`.
    in_front : (N,) bool array
        The points that pass the cheirality test (triangulated in front of both cameras).
    epipolar_rms_px : float
        RMS distance (pixels, through :math:`f_x`) of the current points to their epipolar lines.
    method : str
        The estimator used.
    """

    essential: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    in_front: np.ndarray
    epipolar_rms_px: float
    method: str


def _eight_point(m: np.ndarray, m_star: np.ndarray) -> np.ndarray:
    r"""Linear 8-point estimate (Hartley-normalized), projected onto the essential manifold."""
    t_cur, t_des = hartley_normalization(m), hartley_normalization(m_star)
    a, b = m @ t_cur.T, m_star @ t_des.T
    rows = np.einsum("ni,nj->nij", a, b).reshape(len(a), 9)
    e = dlt(rows, dof=8, what="essential matrix (points coplanar, or no translation?)").reshape(3, 3)
    e = t_cur.T @ e @ t_des
    u, _, vt = np.linalg.svd(e)
    return u @ np.diag([1.0, 1.0, 0.0]) @ vt


def _epipolar_distances(e: np.ndarray, m: np.ndarray, m_star: np.ndarray) -> np.ndarray:
    lines = m_star @ e.T
    return np.abs(np.einsum("ij,ij->i", m, lines)) / np.linalg.norm(lines[:, :2], axis=1)


def essential_from_pixels(current: np.ndarray, desired: np.ndarray, camera: PinholeCamera,
                          method: str = "auto", threshold_px: float = 1.0,
                          min_parallax_px: float = 1e-3) -> EssentialEstimate:
    r"""Essential matrix, rotation and translation direction from N >= 5 non-coplanar points.

    Parameters
    ----------
    current, desired : (N, 2) arrays
        Pixels :math:`p_j = A m_j` (current image) and :math:`p_j^* = A m_j^*` (desired image).
    camera : PinholeCamera
        Gives :math:`A`; the estimation runs on :math:`m = A^{-1} p` with an identity camera.
    method : {"auto", "8point", "lmeds"}
        ``"8point"``: linear least squares over all points (Hartley-normalized 8-point algorithm,
        deterministic, exact for exact data, N >= 8). ``"lmeds"``: ``cv2.findEssentialMat`` with
        Nister's 5-point solver in least median of squares (N >= 5; OpenCV's random generator is
        seeded with 0 first, so the answer is reproducible); among the 5-point roots the one with
        the smallest median epipolar distance is kept. ``"auto"``: 8point when N >= 8, else lmeds.
    threshold_px : float
        Inlier threshold of LMedS (pixels), converted to normalized units through :math:`f_x`.
    min_parallax_px : float
        When the best pure rotation explains every pair to within this many pixels, the
        translation is unobservable and GeometryError is raised.

    Returns
    -------
    EssentialEstimate
        ``R`` and ``x/|x|`` chosen by ``cv2.recoverPose``: of the four decompositions
        :math:`(R_{1,2}, \pm t)` of :math:`E`, the one that triangulates the most points in front of
        both cameras (cheirality).

    Raises
    ------
    GeometryError
        Too few or non-finite points, coincident or collinear points, coplanar points or no
        translation (rank-deficient 8-point system, or no parallax), or a cheirality test that
        fewer than half of the points pass.
    """
    import cv2

    if method not in ("auto", "8point", "lmeds"):
        raise GeometryError(f"method must be 'auto', '8point' or 'lmeds', got {method!r}")
    cur, des = check_pairs(current, desired, minimum=5, what="the essential matrix")
    n = len(cur)
    if method == "auto":
        method = "8point" if n >= 8 else "lmeds"
    if method == "8point" and n < 8:
        raise GeometryError(f"the 8-point algorithm needs at least 8 point pairs, got {n}")
    m = homogeneous_normalized(cur, camera)
    m_star = homogeneous_normalized(des, camera)
    _check_parallax(m, m_star, min_parallax_px / camera.fx)
    x1 = np.ascontiguousarray(m_star[:, :2])
    x2 = np.ascontiguousarray(m[:, :2])
    if method == "8point":
        e = _eight_point(m, m_star)
    else:
        cv2.setRNGSeed(0)
        stacked, _ = cv2.findEssentialMat(x1, x2, np.eye(3), method=cv2.LMEDS, prob=0.999,
                                          threshold=threshold_px / camera.fx)
        if stacked is None or stacked.size == 0:
            raise GeometryError("OpenCV found no essential matrix for these points")
        roots = stacked.reshape(-1, 3, 3)
        e = min(roots, key=lambda r: float(np.median(_epipolar_distances(r, m, m_star))))
    count, r, t, mask = cv2.recoverPose(e, x1, x2, np.eye(3))
    in_front = mask.ravel() > 0
    if count < (n + 1) // 2:
        raise GeometryError(f"cheirality test: only {count} of {n} points are in front of both "
                            "cameras for the best decomposition of E")
    rms = float(np.sqrt(np.mean(_epipolar_distances(e, m, m_star) ** 2))) * camera.fx
    return EssentialEstimate(essential=e, rotation=np.asarray(r, float),
                             translation=np.asarray(t, float).ravel(), in_front=in_front,
                             epipolar_rms_px=rms, method=method)


def _check_parallax(m: np.ndarray, m_star: np.ndarray, tol: float) -> None:
    r"""GeometryError when one rotation maps every bearing :math:`m_j^*` onto :math:`m_j`.

    Wahba's problem on the unit bearings (SVD of :math:`\sum b_j b_j^{*T}`); the residual angle
    is compared with ``tol`` (radians, about pixels / f).
    """
    b = m / np.linalg.norm(m, axis=1, keepdims=True)
    b_star = m_star / np.linalg.norm(m_star, axis=1, keepdims=True)
    u, _, vt = np.linalg.svd(b.T @ b_star)
    r = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    residual = float(np.max(np.linalg.norm(b - b_star @ r.T, axis=1)))
    if residual <= tol:
        raise GeometryError(
            f"no parallax: a pure rotation explains every pair to {residual:.2g} rad, so the "
            "translation direction is undefined (seed 004: the essential matrix breaks down as "
            "x -> 0); use the homography or a rotation-only model")
