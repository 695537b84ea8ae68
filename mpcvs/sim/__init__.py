"""Scenarios, the simulation loop (the simulated world, :mod:`mpcvs.world`, driving a :class:`~mpcvs.servo.Servo`), run records and metrics."""

from .harness import OUTCOMES, simulate
from .metrics import Metrics, compute_metrics, metrics_table
from .run import Run
from .loader import load_scenario, scenario_from_dict
from .scenario import Estimation, Scenario, circle_target, pose, square_target
from .settings import Noise, SimulationSettings

__all__ = [
    "OUTCOMES",
    "simulate",
    "Metrics",
    "compute_metrics",
    "metrics_table",
    "Run",
    "Noise",
    "Estimation",
    "Scenario",
    "SimulationSettings",
    "load_scenario",
    "pose",
    "scenario_from_dict",
    "square_target",
    "circle_target",
]
