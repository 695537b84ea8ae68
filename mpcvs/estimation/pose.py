"""Pose estimators: the target pose ``cMo`` that position-based laws need.

* :class:`PnpPose` -- perspective-n-point from the measured pixels, the target model and the
  *controller's* intrinsics (:func:`mpcvs.vision.estimate_pose`, OpenCV): the default, so pixel
  noise and calibration errors reach PBVS as they would on a real camera (seed 002);
* :class:`OraclePose` -- the simulator's ground truth, labelled as an oracle in the run metadata
  (simulation only: it reads the pose from the simulated world it is bound to,
  :class:`mpcvs.measurement.Truth`).

PnP uses the visible points while there are at least four of them. With three, the pose is
tracked: of the up to four solutions of the three-point problem (``cv2.solveP3P``; Gao et al.,
"Complete solution classification for the perspective-three-point problem", 2003) the one nearest
the last estimate is kept (rotation angle plus translation relative to the depth), as ViSP's trackers
hold a pose through a partial occlusion; with no earlier estimate, three points give no pose. A pose
that cannot be estimated (fewer than three visible points, three without an earlier pose, degenerate
pixels) is returned as NaN; the laws report ``invalid_input`` with a zero command.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from ..camera import PinholeCamera
from ..errors import ConfigurationError, GeometryError
from ..measurement import Truth

__all__ = ["PoseEstimator", "PnpPose", "OraclePose"]


class PoseEstimator(ABC):
    """The target pose in the camera frame at each step (module docstring)."""

    oracle: bool = False

    @abstractmethod
    def estimate(self, measured: np.ndarray, visible: np.ndarray) -> np.ndarray:
        """``cMo`` (4x4, NaN when it cannot be estimated) from the measured pixels (N, 2).

        Parameters
        ----------
        measured : numpy.ndarray, shape (N, 2)
            Measured pixels (NaN where not visible).
        visible : numpy.ndarray of bool, shape (N,)
            Visibility flags.
        """

    def settings(self) -> dict[str, Any]:
        """Description of the estimator for the run metadata.

        Returns
        -------
        dict
            Its settings as JSON values.
        """
        return {"pose": "oracle" if self.oracle else "pnp", "oracle": self.oracle}


class PnpPose(PoseEstimator):
    """PnP from the measured pixels with the controller's camera model.

    Parameters
    ----------
    camera : PinholeCamera
        The controller's camera model.
    target_points : numpy.ndarray, shape (N, 3)
        The target's points in the object frame.
    """

    def __init__(self, camera: PinholeCamera, target_points: np.ndarray):
        from ..vision.pose import is_planar

        self.camera = camera
        self.target = np.asarray(target_points, dtype=float)
        self._planar = is_planar(self.target)
        self._failed = np.full((4, 4), np.nan)
        self._last: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the last estimate (the three-point tracking starts again from four points)."""
        self._last = None

    def estimate(self, measured: np.ndarray, visible: np.ndarray) -> np.ndarray:
        from ..vision import estimate_pose, nearest_three_point_pose

        target = self.target
        if not visible.all():
            target, measured = target[visible], measured[visible]
        if len(target) < 3 or not np.isfinite(measured).all():
            return self._failed
        try:
            if len(target) == 3:
                if self._last is None:
                    return self._failed
                cMo = nearest_three_point_pose(target, measured, self.camera, self._last)
            else:
                cMo, _ = estimate_pose(target, measured, self.camera, planar=self._planar)
        except GeometryError:
            return self._failed
        if not np.isfinite(cMo).all():
            return self._failed
        self._last = cMo
        return cMo


class OraclePose(PoseEstimator):
    """The simulator's ground truth (simulation only), read from ``truth`` (:meth:`bind`).

    Parameters
    ----------
    truth : Truth, optional
        The truth to read (bound later otherwise).
    """

    oracle = True

    def __init__(self, truth: Truth | None = None):
        self.truth = truth

    def bind(self, truth: Truth) -> None:
        """Read the true pose from ``truth`` (the simulated world, or a recorded run).

        Parameters
        ----------
        truth : Truth
            The simulated world's truth, or a recorded run's.
        """
        self.truth = truth

    def estimate(self, measured: np.ndarray, visible: np.ndarray) -> np.ndarray:
        if self.truth is None:
            raise ConfigurationError("estimation.pose = 'oracle': the oracle pose is simulation only; bind it to "
                                     "the simulated world (OraclePose.bind) or choose a pose estimator")
        return self.truth.cMo
