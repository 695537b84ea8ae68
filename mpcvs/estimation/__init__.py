"""Estimators: turn what the sensor measures into what a law needs (depths, camera pose)."""

from .depth import ConstantDepth, DepthEstimator, DesiredDepth, TrueDepth
from .homography import HomographyDepth, HomographyEstimator, HomographyPose
from .motion import MotionDepth
from .lookup import DEPTH_ESTIMATORS, POSE_ESTIMATORS, EstimatorSetup
from .pose import OraclePose, PnpPose, PoseEstimator

__all__ = ["DEPTH_ESTIMATORS", "DepthEstimator", "TrueDepth", "DesiredDepth", "ConstantDepth", "MotionDepth",
           "POSE_ESTIMATORS", "EstimatorSetup", "PoseEstimator", "PnpPose", "OraclePose",
           "HomographyEstimator", "HomographyPose", "HomographyDepth"]
