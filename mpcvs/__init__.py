"""mpcvs: constrained visual servo control.

Classical laws (IBVS, PBVS) and predictive controllers built on one symbolic CasADi model of the
camera, its motion and the visual features, run by one simulation harness.

Conventions: twists are ``[vx, vy, vz, wx, wy, wz]`` in the camera frame; the error is
``e = s - s*`` and the proportional law ``xi = -lambda L^+ e``; ``cMo`` is the pose of the object
frame in the camera frame. Data flow: plant -> sensor -> Measurement -> Servo (estimators ->
controller on a feature task) -> command in the plant's control space -> plant (saturating like a
real drive) -> run; a user's camera loop drives the same Servo.
"""

from ._version import __version__

from .camera import PinholeCamera
from .constraints import Constraints, ControlSpace
from .controller import Command, Controller, Observation, ServoTask, Status
from .errors import (
    CompilationError,
    ConfigurationError,
    GeometryError,
    MpcvsError,
    ScenarioError,
)
from .features import (Circle, DecoupledMoments, EllipseFeatures, FeatureSet, ImagePoints, Lines, PolarPoints,
                       PolygonMoments, PoseFeatures, Sphere, SpherePoints, StereoPoints, Task, TwoHalfD, View)
from .laws import (IBVS, PBVS, AdaptiveGain, JointSpaceLaw, PartitionedIBVS, PotentialFieldIBVS, ProportionalLaw,
                   SwitchedLaw, TwoHalfDLaw)
from .mpc import JointSpaceModel, MpcWeights, Nmpc, QpMpc
from .sim import (
    Estimation,
    Metrics,
    Noise,
    Run,
    Scenario,
    SimulationSettings,
    compute_metrics,
    load_scenario,
    metrics_table,
    pose,
    simulate,
    square_target,
    circle_target,
)
from .world.plant import Plant
from .rigs import ArmRig, EyeInHand, EyeToHand, FreeCamera, MobileBasePan, MountedArm, Rig
from .measurement import Measurement
from .servo import Servo, ServoStep


__all__ = [
    "__version__",
    "PinholeCamera",
    "Constraints",
    "ControlSpace",
    "FeatureSet",
    "ImagePoints",
    "PoseFeatures",
    "PolarPoints",
    "SpherePoints",
    "Lines",
    "PolygonMoments",
    "Task",
    "View",
    "ProportionalLaw",
    "Estimation",
    "FreeCamera",
    "Plant",
    "Command",
    "Controller",
    "Observation",
    "ServoTask",
    "Status",
    "CompilationError",
    "ConfigurationError",
    "GeometryError",
    "MpcvsError",
    "ScenarioError",
    "IBVS",
    "PBVS",
    "AdaptiveGain",
    "MpcWeights",
    "Nmpc",
    "QpMpc",
    "Metrics",
    "Noise",
    "Run",
    "Scenario",
    "SimulationSettings",
    "compute_metrics",
    "load_scenario",
    "metrics_table",
    "pose",
    "simulate",
    "square_target",
    "TwoHalfD",
    "StereoPoints",
    "TwoHalfDLaw",
    "PartitionedIBVS",
    "SwitchedLaw",
    "PotentialFieldIBVS",
    "circle_target",
    "EllipseFeatures",
    "DecoupledMoments",
    "Circle",
    "Sphere",
    "JointSpaceLaw",
    "JointSpaceModel",
    "MountedArm",
    "Measurement",
    "Servo",
    "ServoStep",
    "Rig",
    "ArmRig",
    "EyeInHand",
    "EyeToHand",
    "MobileBasePan",
]
