"""Estimators by name: the depth and pose estimators that a scenario's ``[estimation]`` table names.

Each builder takes the :class:`EstimatorSetup` of a run -- what the scenario and the simulated
world give an estimator when it is made -- and returns the estimator. A user's own estimator is
named ``"package.module:Name"``: a class or a factory taking the setup, returning a
:class:`~mpcvs.estimation.depth.DepthEstimator` or a :class:`~mpcvs.estimation.pose.PoseEstimator`
(the one lookup mechanism of :mod:`mpcvs.names`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import PinholeCamera
from ..errors import ConfigurationError
from ..measurement import Truth
from ..names import Registry
from .depth import DepthEstimator, DesiredDepth, TrueDepth
from .homography import HomographyDepth, HomographyEstimator, HomographyPose
from .motion import MotionDepth
from .pose import OraclePose, PnpPose, PoseEstimator

__all__ = ["EstimatorSetup", "DEPTH_ESTIMATORS", "POSE_ESTIMATORS"]


@dataclass(frozen=True)
class EstimatorSetup:
    """What an estimator of a run may be built from.

    Attributes
    ----------
    camera : PinholeCamera
        The controller's camera model (with the scenario's calibration error).
    target_points : (N, 3)
        The target model, in the target frame.
    desired_depths : (N,)
        The depths of the points at the goal.
    depth_error : float
        Relative standard deviation of the oracle depth's per-point factors.
    rng : numpy Generator or None
        The depth-error stream.
    pixel_std : float
        The pixel noise (px) the measurements carry.
    depth_guess : "desired" or float
        Initial depths of an estimator that starts from a guess.
    homography : HomographyEstimator or None
        The homography to the goal image, when an estimator of the scenario reads it.
    truth : Truth or None
        The simulated world, for the oracles.
    """

    camera: PinholeCamera
    target_points: np.ndarray
    desired_depths: np.ndarray
    depth_error: float = 0.0
    rng: np.random.Generator | None = None
    pixel_std: float = 0.0
    depth_guess: str | float = "desired"
    homography: HomographyEstimator | None = None
    truth: Truth | None = None

    def needs_homography(self) -> HomographyEstimator:
        """The homography estimator, or an error saying that the estimator needs one.

        Returns
        -------
        HomographyEstimator
            The set-up's homography estimator.

        Raises
        ------
        ConfigurationError
            When there is none.
        """
        if self.homography is None:
            raise ConfigurationError("needs the homography estimator")
        return self.homography


def _motion_depth(setup: EstimatorSetup) -> MotionDepth:
    n = len(setup.desired_depths)
    guess = setup.desired_depths if setup.depth_guess == "desired" else np.full(n, float(setup.depth_guess))
    return MotionDepth(setup.camera, guess, pixel_std=setup.pixel_std)


def _true_depth(setup: EstimatorSetup) -> TrueDepth:
    n = len(setup.desired_depths)
    if setup.rng is None:
        if setup.depth_error > 0:
            raise ConfigurationError("a depth error needs the depth-error stream (EstimatorSetup.rng)")
        return TrueDepth(np.ones(n), setup.truth)
    return TrueDepth.with_error(n, setup.depth_error, setup.rng, setup.truth)


#: Depth estimators by name; ``[estimation] depth`` also takes a constant depth (m).
DEPTH_ESTIMATORS: Registry = Registry("depth estimator", DepthEstimator,
                                      "a constant depth in metres, or 'package.module:Name'")
DEPTH_ESTIMATORS.register("true", _true_depth,
                          "the simulator's depths (an oracle) times the scenario's per-point depth error")
DEPTH_ESTIMATORS.register("desired", lambda setup: DesiredDepth(setup.desired_depths), "the depths at the goal")
DEPTH_ESTIMATORS.register("homography",
                          lambda setup: HomographyDepth(setup.needs_homography(), setup.desired_depths),
                          "z_i = z*_i / alpha_i from the homography to the goal image")
DEPTH_ESTIMATORS.register("filter", _motion_depth,
                          "estimated from the image motion and the known twist, from the depth guess")

#: Pose estimators by name.
POSE_ESTIMATORS: Registry = Registry("pose estimator", PoseEstimator)
POSE_ESTIMATORS.register("pnp", lambda setup: PnpPose(setup.camera, setup.target_points),
                         "perspective-n-point on the measured pixels with the controller's intrinsics")
POSE_ESTIMATORS.register("oracle", lambda setup: OraclePose(setup.truth), "the simulator's ground truth")
POSE_ESTIMATORS.register("homography", lambda setup: HomographyPose(setup.needs_homography()),
                         "cMo = cMc* c*Mo from the decomposition of the homography to the goal image")
