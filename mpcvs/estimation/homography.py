r"""Pose and depths from the homography between the current and the desired image (seed 003).

At each step the measured pixels :math:`p_i` and the desired ones :math:`p_i^*`, normalized with the
*controller's* intrinsics, give the Euclidean homography :math:`H = R + (x_f/d^*)\,n^{*T}` and its
decomposition (:func:`mpcvs.vision.homography_from_pixels`, eq. 5-9): :math:`R = {}^{c}R_{c^*}`,
:math:`x_f/d^*`, :math:`n^*` and the depth ratios :math:`\alpha_i = z_i^*/z_i`. With the distance
:math:`d^*` of the target plane from the desired camera -- *given* (read from the goal pose, as the
desired depths are) or *estimated* (a constant guess :math:`\hat d^*`, seed 003 Sec. IV-C) -- they give

.. math::
    {}^{c}M_{c^*} = \begin{pmatrix} R & \hat d^*\,(x_f/d^*) \\ 0 & 1\end{pmatrix},\qquad
    {}^{c}M_o = {}^{c}M_{c^*}\,{}^{c^*}M_o,\qquad
    \hat z_i^* = \frac{\hat d^*}{n^{*T} m_i^*},\qquad \hat z_i = \hat z_i^*/\alpha_i .

A wrong :math:`\hat d^*` scales the translation and the depths by :math:`\hat d^*/d^*` and leaves
:math:`R`, :math:`\alpha_i` -- hence the 2.5D error :math:`\ln(z_i/z_i^*) = -\ln\alpha_i` -- unchanged.
The sign ambiguity of the decomposition is resolved with the previous step's :math:`(R, n^*)` and,
at the first step, with the plane normal of the goal pose (:func:`~mpcvs.vision.decompose_homography`).
The homography is that of the visible points (the depths of the others are NaN). When it cannot
be estimated or decomposed (fewer than four visible points, collinear points, noise so large that no solution keeps the points in front of both cameras) the
pose and the depths are NaN, and the laws report ``invalid_input`` with a zero twist.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..camera import PinholeCamera
from ..controller import require
from ..errors import ConfigurationError, GeometryError
from ..geometry import homogeneous, transform_points
from .depth import DepthEstimator
from .pose import PoseEstimator

__all__ = ["HomographyEstimator", "HomographyPose", "HomographyDepth", "plane_of"]


def plane_of(cdMo: np.ndarray, target_points: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit normal :math:`n^*` (in the desired camera frame, pointing away from the camera) and
    distance :math:`d^* > 0` of the plane of a planar target at the goal; ConfigurationError for
    fewer than four, collinear or non-coplanar points.

    Parameters
    ----------
    cdMo : numpy.ndarray, shape (4, 4)
        Pose of the object in the desired camera frame.
    target_points : numpy.ndarray, shape (N, 3)
        The planar target's points in the object frame.

    Returns
    -------
    normal : numpy.ndarray, shape (3,)
        Unit normal :math:`n^*`.
    distance : float
        Distance :math:`d^*` (m).
    """
    points = transform_points(cdMo, np.asarray(target_points, float))
    centred = points - points.mean(axis=0)
    _, sv, vt = np.linalg.svd(centred)
    if len(points) < 4 or sv[1] <= 1e-9 * sv[0] or sv[2] > 1e-6 * sv[0]:
        raise ConfigurationError(f"target.points: the homography estimators need four or more coplanar, not "
                                 f"collinear points (got {len(points)}, singular values {np.round(sv, 6).tolist()})")
    normal = vt[-1]
    distance = float(normal @ points.mean(axis=0))
    if distance < 0:
        normal, distance = -normal, -distance
    if not distance > 0:
        raise GeometryError("the target plane passes through the desired camera centre (d* = 0)")
    return normal, distance


class HomographyEstimator:
    """The homography decomposition of each step, shared by :class:`HomographyPose` and
    :class:`HomographyDepth` (module docstring).

    Parameters
    ----------
    camera : PinholeCamera
        The controller's camera model.
    desired_pixels : (N, 2)
        The goal image.
    cdMo : (4, 4)
        The goal pose of the target (its plane gives the normal prior and the given :math:`d^*`).
    target_points : (N, 3)
        The target model (its plane at the goal only).
    distance : "desired" or float
        :math:`\\hat d^*`: ``"desired"`` reads it from the goal pose, a number is a guess (m, > 0).
    """

    def __init__(self, camera: PinholeCamera, desired_pixels: np.ndarray, cdMo: np.ndarray,
                 target_points: np.ndarray, distance: str | float = "desired"):
        self.camera = camera
        self.desired_pixels = np.asarray(desired_pixels, float)
        self.cdMo = np.asarray(cdMo, float)
        self.normal_prior, true_distance = plane_of(self.cdMo, target_points)
        if distance == "desired":
            self.distance = true_distance
        else:
            require(isinstance(distance, (int, float)) and not isinstance(distance, bool)
                    and np.isfinite(distance) and distance > 0, "estimation.distance", distance,
                    "must be 'desired' or a plane distance d* > 0 (m)")
            self.distance = float(distance)
        self.distance_given = distance == "desired"
        m_star = camera.to_normalized(self.desired_pixels)
        self.desired_depths = self.distance / (np.column_stack([m_star, np.ones(len(m_star))]) @ self.normal_prior)
        n = len(self.desired_pixels)
        self.cMo, self.depths = np.full((4, 4), np.nan), np.full(n, np.nan)
        self._pixels = np.full((n, 2), np.nan)
        self._previous: tuple[np.ndarray, np.ndarray] | None = None
        self.failures = 0

    def update(self, measured: np.ndarray, visible: np.ndarray) -> None:
        """Decompose the homography of ``measured`` (once per new measurement).

        Parameters
        ----------
        measured : numpy.ndarray, shape (N, 2)
            Measured pixels (NaN where not visible).
        visible : numpy.ndarray of bool, shape (N,)
            Visibility flags.
        """
        if np.array_equal(measured, self._pixels):
            return
        self._pixels = np.array(measured, float)
        self.cMo, self.depths = np.full((4, 4), np.nan), np.full(len(self.depths), np.nan)
        seen = np.asarray(visible, bool) & np.isfinite(self._pixels).all(axis=1)
        if seen.sum() < 4:
            self.failures += 1
            return
        from ..vision import homography_from_pixels

        try:  # the homography of the visible points; the depths of the others stay NaN
            dec = homography_from_pixels(self._pixels[seen], self.desired_pixels[seen], self.camera,
                                         normal_prior=self.normal_prior, previous=self._previous)
        except GeometryError:
            self.failures += 1
            return
        if not (np.all(dec.depth_ratios > 0) and np.isfinite(dec.rotation).all()):
            self.failures += 1
            return
        self._previous = (dec.rotation, dec.normal)
        self.cMo = homogeneous(dec.rotation, self.distance * dec.translation) @ self.cdMo
        self.depths[seen] = self.desired_depths[seen] / dec.depth_ratios

    def settings(self) -> dict[str, Any]:
        """Description of the estimator for the run metadata.

        Returns
        -------
        dict
            Its settings as JSON values.
        """
        return {"distance": "desired" if self.distance_given else self.distance}


class HomographyPose(PoseEstimator):
    """``cMo`` from the homography (module docstring).

    Parameters
    ----------
    estimator : HomographyEstimator
        The shared homography estimator.
    """

    def __init__(self, estimator: HomographyEstimator):
        self.homography = estimator

    def estimate(self, measured: np.ndarray, visible: np.ndarray) -> np.ndarray:
        self.homography.update(measured, visible)
        return self.homography.cMo

    def settings(self) -> dict[str, Any]:
        """Description of the estimator for the run metadata.

        Returns
        -------
        dict
            Its settings as JSON values.
        """
        return {"pose": "homography", "oracle": False, **self.homography.settings()}


class HomographyDepth(DepthEstimator):
    r"""Depths :math:`\hat z_i = \hat z_i^*/\alpha_i` from the homography (module docstring).

    Parameters
    ----------
    estimator : HomographyEstimator
        The shared homography estimator.
    true_desired_depths : numpy.ndarray, shape (N,)
        The depths at the goal :math:`z_i^*` (m).
    """

    def __init__(self, estimator: HomographyEstimator, true_desired_depths: np.ndarray):
        self.homography = estimator
        #: :math:`\hat z_i^*/z_i^*`: the goal's depths as this estimator sees them (1 with d* given).
        self.factors = estimator.desired_depths / np.asarray(true_desired_depths, float)

    def measure(self, measured: np.ndarray, visible: np.ndarray) -> np.ndarray:
        self.homography.update(measured, visible)
        return self.homography.depths

    def estimate(self, true_depths: np.ndarray | None) -> np.ndarray:
        """The depths of the last measurement (:meth:`measure`).

        Parameters
        ----------
        true_depths : numpy.ndarray or None, shape (N,)
            The true depths (read by oracle estimators only).

        Returns
        -------
        numpy.ndarray, shape (N,)
            The estimated depths (m).
        """
        return self.homography.depths

    def settings(self) -> dict[str, Any]:
        return {"depth": "homography", "oracle": False, **self.homography.settings()}
