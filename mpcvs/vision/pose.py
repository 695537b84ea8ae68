"""Pose of a known target from its image points (perspective-n-point, OpenCV).

``cv2.solvePnP`` with the IPPE solver for planar targets (the iterative solver otherwise), refined
by Levenberg-Marquardt on the reprojection error. OpenCV's IPPE returns NaN for some exact
configurations (a square turned by almost pi about the optical axis); SQPnP and the iterative
solver are then tried, and the finite solution with the smallest reprojection error is kept.

With three points the problem has up to four solutions (``cv2.solveP3P``, Gao et al. 2003);
:func:`nearest_three_point_pose` keeps the one nearest a known earlier pose (tracking through an
occlusion).
"""

from __future__ import annotations

import numpy as np

from ..camera import PinholeCamera
from ..errors import GeometryError
from ..geometry import rotation_angle_between

__all__ = ["estimate_pose", "is_planar", "nearest_three_point_pose"]


def is_planar(points: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether the (N, 3) points lie in one plane (smallest singular value of the centred points
    below ``tol`` times the largest).

    Parameters
    ----------
    points : numpy.ndarray, shape (N, 3)
        The points.
    tol : float, optional
        Relative tolerance on the smallest singular value.

    Returns
    -------
    bool
        Whether they are coplanar.
    """
    centred = points - points.mean(axis=0)
    singular = np.linalg.svd(centred, compute_uv=False)
    return singular[-1] <= tol * max(singular[0], 1e-300)


def estimate_pose(target_points: np.ndarray, pixels: np.ndarray, camera: PinholeCamera,
                  planar: bool | None = None) -> tuple[np.ndarray, float]:
    """Pose ``cMo`` of the target seen at ``pixels``, and the largest reprojection error (px).

    Parameters
    ----------
    target_points : (N, 3) array
        The target model in its own frame (N >= 4).
    pixels : (N, 2) array
        Where the points are seen.
    camera : PinholeCamera
        The camera that sees them.
    planar : bool or None
        Whether the target is planar (IPPE first); None tests it (pass it when calling often).

    Returns
    -------
    cMo : numpy.ndarray, shape (4, 4)
        The pose.
    error_px : float
        The largest reprojection error (px).
    """
    import cv2

    obj = np.ascontiguousarray(target_points, dtype=np.float64).reshape(-1, 3)
    img = np.ascontiguousarray(pixels, dtype=np.float64).reshape(-1, 2)
    if obj.shape[0] < 4 or obj.shape[0] != img.shape[0]:
        raise GeometryError(f"pose estimation needs N >= 4 matching points, got {obj.shape[0]} and {img.shape[0]}")
    if not (np.isfinite(obj).all() and np.isfinite(img).all()):
        raise GeometryError("pose estimation needs finite target points and pixels")
    spread = np.linalg.svd(obj - obj.mean(axis=0), compute_uv=False)
    if spread[1] <= 1e-9 * max(spread[0], 1e-300):
        kind = "coincident" if spread[0] <= 1e-12 else "collinear"
        raise GeometryError(f"the {obj.shape[0]} target points are {kind}: no pose can be recovered from them")
    first = cv2.SOLVEPNP_IPPE if (is_planar(obj) if planar is None else planar) else cv2.SOLVEPNP_ITERATIVE
    matrix = camera.matrix
    best: tuple[float, np.ndarray] | None = None
    for flag in (first, cv2.SOLVEPNP_SQPNP, cv2.SOLVEPNP_ITERATIVE):
        try:
            ok, rvec, tvec = cv2.solvePnP(obj, img, matrix, None, flags=flag)
            if ok and np.isfinite(rvec).all() and np.isfinite(tvec).all():
                rvec, tvec = cv2.solvePnPRefineLM(obj, img, matrix, None, rvec, tvec)
        except cv2.error:
            continue
        if not (ok and np.isfinite(rvec).all() and np.isfinite(tvec).all()):
            continue
        rotation = cv2.Rodrigues(rvec)[0]  # the theta-u vector's rotation, as rotation_from_thetau
        points = obj @ rotation.T + tvec.reshape(1, 3)
        if (points[:, 2] <= 0).any():
            continue
        projected = points[:, :2] / points[:, 2:]
        projected = projected @ matrix[:2, :2].T + matrix[:2, 2]
        residual = float(np.sqrt(np.max(np.sum((projected - img) ** 2, axis=1))))
        cMo = np.eye(4)
        cMo[:3, :3], cMo[:3, 3] = rotation, tvec.ravel()
        if best is None or residual < best[0]:
            best = (residual, cMo)
        if residual < 1e-6:
            break
    if best is None:
        raise GeometryError(f"OpenCV found no pose for these {obj.shape[0]} points (degenerate target or pixels?)")
    return best[1], best[0]


def nearest_three_point_pose(target_points: np.ndarray, pixels: np.ndarray, camera: PinholeCamera,
                             previous: np.ndarray) -> np.ndarray:
    r"""The solution of the three-point pose problem nearest an earlier pose.

    ``cv2.solveP3P`` gives up to four poses that put the three points at their pixels; the one with
    the smallest :math:`\theta(R_{prev}^T R) + \|t - t_{prev}\| / \|t_{prev}\|` (rotation angle, rad,
    plus the translation change relative to the distance) in front of the camera is returned.

    Parameters
    ----------
    target_points : (3, 3) array
        Three target points in the object frame (not collinear).
    pixels : (3, 2) array
        Where they are seen.
    camera : PinholeCamera
        The camera that sees them.
    previous : (4, 4) array
        The earlier pose ``cMo`` that picks the solution.

    Returns
    -------
    numpy.ndarray
        (4, 4) the pose ``cMo``.

    Raises
    ------
    GeometryError
        For collinear points, non-finite input or no solution in front of the camera.
    """
    import cv2

    obj = np.ascontiguousarray(target_points, dtype=np.float64).reshape(-1, 3)
    img = np.ascontiguousarray(pixels, dtype=np.float64).reshape(-1, 2)
    if obj.shape[0] != 3 or img.shape[0] != 3:
        raise GeometryError(f"the three-point pose needs 3 points, got {obj.shape[0]} and {img.shape[0]}")
    if not (np.isfinite(obj).all() and np.isfinite(img).all() and np.isfinite(previous).all()):
        raise GeometryError("the three-point pose needs finite points, pixels and earlier pose")
    if np.linalg.norm(np.cross(obj[1] - obj[0], obj[2] - obj[0])) <= 1e-12 * max(np.ptp(obj), 1e-300) ** 2:
        raise GeometryError("the 3 target points are collinear: no pose can be recovered from them")
    try:
        count, rvecs, tvecs = cv2.solveP3P(obj, img, camera.matrix, None, flags=cv2.SOLVEPNP_P3P)
    except cv2.error as exc:
        raise GeometryError(f"OpenCV's three-point solver failed: {exc}") from exc
    scale = max(float(np.linalg.norm(previous[:3, 3])), 1e-9)
    best: tuple[float, np.ndarray] | None = None
    for rvec, tvec in zip(rvecs[:count], tvecs[:count]):
        rotation, translation = cv2.Rodrigues(rvec)[0], tvec.ravel()
        if not (np.isfinite(rotation).all() and np.isfinite(translation).all()):
            continue
        if ((obj @ rotation.T + translation)[:, 2] <= 0).any():
            continue
        distance = rotation_angle_between(previous[:3, :3], rotation) + \
            float(np.linalg.norm(translation - previous[:3, 3])) / scale
        if best is None or distance < best[0]:
            cMo = np.eye(4)
            cMo[:3, :3], cMo[:3, 3] = rotation, translation
            best = (distance, cMo)
    if best is None:
        raise GeometryError("the three-point problem has no solution in front of the camera for these pixels")
    return best[1]
