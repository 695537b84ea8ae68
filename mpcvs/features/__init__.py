"""Visual features as feature sets (value, interaction matrix, error): image points, in polar
coordinates and on the unit sphere, lines through point pairs, ellipses of circles and spheres, polygon moments, PBVS poses; and the task that
stacks them."""

from .base import FEATURES, FeatureSet, View, register_feature, resolve_feature, wrap_angle
from .points import (
    INTERACTION_CHOICES,
    ImagePoints,
    depth_interaction_matrix,
    interaction_estimate,
    pixel_interaction_matrix,
    point_interaction_matrix,
    stack_points,
)
from .lines import Lines
from .ellipse import Circle, EllipseFeatures, Sphere
from .moments import PolygonMoments
from .decoupled import DecoupledMoments
from .polar import PolarPoints
from .pose import PBVS_VARIANTS, PoseFeatures, pose_features, pose_interaction, thetau_interaction
from .sphere import SpherePoints
from .stereo import StereoPoints
from .task import Task, as_task
from .two_half_d import TwoHalfD, two_half_d_interaction

__all__ = [
    "FEATURES",
    "FeatureSet",
    "View",
    "register_feature",
    "resolve_feature",
    "wrap_angle",
    "Task",
    "as_task",
    "ImagePoints",
    "PoseFeatures",
    "PolarPoints",
    "SpherePoints",
    "Lines",
    "PolygonMoments",
    "DecoupledMoments",
    "EllipseFeatures",
    "Circle",
    "Sphere",
    "INTERACTION_CHOICES",
    "depth_interaction_matrix",
    "interaction_estimate",
    "pixel_interaction_matrix",
    "point_interaction_matrix",
    "stack_points",
    "PBVS_VARIANTS",
    "pose_features",
    "pose_interaction",
    "thetau_interaction",
    "TwoHalfD",
    "StereoPoints",
    "two_half_d_interaction",
]
