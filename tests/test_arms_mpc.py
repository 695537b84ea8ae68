"""Predictive control in joint space: the Panda task where the classical law meets a joint limit."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from mpcvs.controller import Observation, Status
from mpcvs.geometry import transform_points
from mpcvs.mpc.models import JointSpaceModel
from mpcvs.mpc.symbols import ModelSymbols
from mpcvs.registry import make_controller
from mpcvs.robots import JointLimits, SerialArm
from mpcvs.rigs import MountedArm
from mpcvs.sim.harness import simulate
from mpcvs.sim.loader import load_scenario

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
PANDA = PROBLEMS / "panda-eye-in-hand-joint-limit.toml"
UR5 = PROBLEMS / "ur5-eye-to-hand.toml"
#: How far (rad) a solver may leave a constraint (OSQP's tolerances are 1e-6, absolute and relative).
SOLVER_TOLERANCE = 1e-3


def _assert_every_limit_kept(run: object, scenario: object) -> None:
    """Every joint inside its limits by the scenario's margin, no speed or acceleration clip by the
    drive at any step, and the applied motion within the bounds."""
    limits = scenario.rig.arm.limits
    margin = scenario.constraints.joint_margin
    assert (run.joints >= limits.lower + margin - SOLVER_TOLERANCE).all()
    assert (run.joints <= limits.upper - margin + SOLVER_TOLERANCE).all()
    steps = len(run) - 1
    assert not run.joint_limit_contact[:steps].any()
    assert not run.velocity_clipped[:steps].any() and not run.acceleration_clipped[:steps].any()
    applied = run.joint_velocity[:steps]
    assert (np.abs(applied) <= limits.velocity * (1 + 1e-9)).all()
    change = np.diff(np.vstack([np.zeros(applied.shape[1]), applied]), axis=0)
    assert (np.abs(change) <= limits.acceleration * scenario.simulation.dt * (1 + 1e-9)).all()


@pytest.mark.parametrize("spec", ["qp-mpc-joint", "nmpc-joint-rti", "nmpc-joint-ipopt"])
def test_panda_predictive_converges_inside_every_limit(spec: str) -> None:
    scenario = load_scenario(PANDA)
    run = simulate(scenario, make_controller(spec))
    assert run.converged, run.meta["message"]
    _assert_every_limit_kept(run, scenario)
    assert run.meta["metrics"]["fallback_steps"] == 0
    # the classical law on the same task stops at the elbow's limit (tests/test_arms.py); the
    # predictive controllers keep the margin (the joint constraint may be active: to 1e-4 rad)
    assert run.meta["metrics"]["joint_limit_margin"] > scenario.constraints.joint_margin - 1e-4


def test_joint_position_constraint_reshapes_the_path() -> None:
    """With joint 5's range cut short of where the free path takes it, the QP-MPC still converges,
    its constraint on joint 5 active (to OSQP's tolerance)."""
    scenario = load_scenario(PANDA)
    arm, lim = scenario.rig.arm, scenario.rig.arm.limits
    margin = scenario.constraints.joint_margin
    free = simulate(scenario, make_controller("qp-mpc-joint"))
    assert free.converged
    q5 = free.joints[:, 4]
    lower, upper = lim.lower.copy(), lim.upper.copy()
    if abs(q5.min()) > abs(q5.max()):  # cut the side the free path uses, to 85 % of its excursion
        lower[4] = 0.85 * q5.min() - margin
        bound, reached = lower[4] + margin, lambda run: run.joints[:, 4].min()
    else:
        upper[4] = 0.85 * q5.max() + margin
        bound, reached = upper[4] - margin, lambda run: run.joints[:, 4].max()
    assert abs(bound) > 0.05  # a real excursion to cut (0.1 rad: the self-motion is priced, mpcvs.mpc.ocp)
    tight = SerialArm("panda-tight-joint-5", arm.joints, JointLimits.create(7, lower, upper, lim.velocity,
                                                                              lim.acceleration),
                      source="test", base=arm.base, tool=arm.tool)
    rig = scenario.rig
    tight_scenario = dataclasses.replace(scenario, rig=MountedArm(tight, rig.mounting, rig.camera_mount,
                                                                    rig.target_mount))
    run = simulate(tight_scenario, make_controller("qp-mpc-joint"))
    assert run.converged
    assert abs(reached(run) - bound) <= SOLVER_TOLERANCE + 1e-3  # active
    _assert_every_limit_kept(run, tight_scenario)


def test_eye_to_hand_predictive_converges() -> None:
    scenario = load_scenario(UR5)
    run = simulate(scenario, make_controller("qp-mpc-joint:backend=casadi"))  # no C compilation for one test
    assert run.converged
    _assert_every_limit_kept(run, scenario)
    # within 0.5 px of the goal: the wrist joints, which move the image least, within 0.02 rad
    np.testing.assert_allclose(run.joints[-1], scenario.notes["desired_joints"], atol=0.02)


def test_joint_model_predicts_what_the_plant_does() -> None:
    """The model's predicted pixels after holding u for k periods are the plant's (the kinematics
    and the camera are the same functions)."""
    scenario = load_scenario(PANDA)
    rig = scenario.rig
    model = JointSpaceModel().for_task(scenario.servo_task(scenario.camera))
    sym = ModelSymbols.create(4, 7, 7)
    x0, theta = model.initial(sym)
    u = ca.SX.sym("u", 7)
    x = x0
    for _ in range(5):
        x = model.step(x, u, theta, sym)
    view = model.view(x, theta, sym)
    f = ca.Function("f", [sym.joints, sym.points, sym.cMo, sym.dt, u, sym.camera_mount],
                    [ca.vertcat(view.x, view.y, view.z)])
    q0 = scenario.initial_state
    qdot = np.array([0.1, -0.2, 0.15, 0.3, -0.1, 0.2, 0.4])
    points0 = transform_points(rig.camera_target(q0), scenario.target_points)
    assert not np.allclose(rig.mount(), np.eye(4))  # the mounting is a parameter, and it acts
    predicted = np.asarray(f(q0, points0.T, rig.camera_target(q0), 0.05, qdot, rig.mount())).ravel()
    moved = transform_points(rig.camera_target(q0 + 5 * 0.05 * qdot), scenario.target_points)
    expected = np.concatenate([moved[:, 0] / moved[:, 2], moved[:, 1] / moved[:, 2], moved[:, 2]])
    np.testing.assert_allclose(predicted, expected, atol=1e-12)


def test_predictive_without_joints_reports_and_stays_finite() -> None:
    scenario = load_scenario(PANDA)
    task = scenario.servo_task(scenario.camera)
    controller = make_controller("qp-mpc-joint")
    controller.reset(task)
    points = transform_points(scenario.initial_pose, scenario.target_points)
    obs = Observation(time=0.0, pixels=scenario.camera.project(points), depths=points[:, 2],
                      cMo=scenario.initial_pose, points=points, wMc=np.eye(4), previous_control=np.zeros(7),
                      joints=None)
    command = controller.step(obs)
    assert command.status == Status.INVALID_INPUT
    assert command.control.shape == (7,) and np.isfinite(command.control).all()
