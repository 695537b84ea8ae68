"""Arms in closed loop: the arm plant, the joint-space law of seed 002, the [robot] scenarios."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import mpcvs

from mpcvs.controller import Observation, Status
from mpcvs.errors import ScenarioError
from mpcvs.geometry import transform_points
from mpcvs.laws.joint_space import JointSpaceLaw, pseudo_inverse_factors, stability_matrix, stability_measure
from mpcvs.robots import panda, planar_2r
from mpcvs.rigs import MountedArm
from mpcvs.world.plant import Plant
from mpcvs.sim.harness import simulate
from mpcvs.sim.loader import load_scenario, scenario_from_dict

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
PLANAR = PROBLEMS / "planar-2r-seed002.toml"
PANDA = PROBLEMS / "panda-eye-in-hand-joint-limit.toml"
UR5 = PROBLEMS / "ur5-eye-to-hand.toml"


def _rig_2r() -> MountedArm:
    return MountedArm.placed(planar_2r(), "eye-in-hand", np.eye(4), [0.3, 1.2],
                             np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1.0], [0, 0, 0, 1]]))


# -- the plant ---------------------------------------------------------------------------------
def test_plant_saturates_speed_keeping_direction_then_acceleration() -> None:
    rig = _rig_2r()
    plant = Plant(rig, [0.3, 1.2], rig.control_space(mpcvs.Constraints(), 0.05))  # speed 1 rad/s, acceleration 5 rad/s^2
    applied, twist, clipped = plant.apply(np.array([4.0, -2.0]), np.array([0.0, 0.0]), 0.05)
    # speed box: (1, -0.5); its change from rest scaled into the 0.25 rad/s-per-period box
    np.testing.assert_allclose(applied, [0.25, -0.125])
    assert clipped and plant._velocity_clipped and plant._acceleration_clipped
    np.testing.assert_allclose(plant.x, [0.3 + 0.25 * 0.05, 1.2 - 0.125 * 0.05])
    np.testing.assert_allclose(twist, _rig_2r().camera_jacobian(np.array([0.3, 1.2])) @ applied)
    applied, _, clipped = plant.apply(np.array([0.3, -0.1]), applied, 0.05)
    np.testing.assert_allclose(applied, [0.3, -0.1])
    assert not clipped


def test_plant_stops_a_joint_at_its_limit_and_records_it() -> None:
    rig = _rig_2r()
    plant = Plant(rig, [np.pi - 0.01, 0.0], rig.control_space(mpcvs.Constraints(), 0.1))
    applied, _, _ = plant.apply(np.array([0.5, 0.2]), np.array([0.5, 0.2]), 0.1)
    assert plant.x[0] == pytest.approx(np.pi)  # stopped at the upper limit
    assert applied[0] == pytest.approx(0.1)  # the velocity it had: 0.01 rad in 0.1 s
    assert applied[1] == pytest.approx(0.2)
    arrays = {"joint_velocity": np.zeros((1, 2)), "joint_limit_contact": np.zeros((1, 2), bool),
              "velocity_clipped": np.zeros(1, bool), "acceleration_clipped": np.zeros(1, bool)}
    plant.record(arrays, 0)
    assert arrays["joint_limit_contact"][0].tolist() == [True, False]
    plant.apply(np.array([-0.5, 0.0]), np.array([-0.5, 0.0]), 0.1)  # moving away: no contact
    assert not plant._contact.any()


# -- the law in closed loop --------------------------------------------------------------------
def _small_displacement(path: Path, delta: np.ndarray) -> object:
    data = __import__("tomllib").loads(path.read_text())
    q0 = np.array(data["robot"]["initial_joints"])
    data["robot"]["desired_joints"] = (q0 + delta).tolist()
    data["simulation"]["duration"] = 3.0
    return scenario_from_dict(data, source=str(path))


@pytest.mark.parametrize("path, delta", [
    (PLANAR, np.array([0.02, -0.03])),
    (PANDA, np.array([0.02, -0.02, 0.03, 0.02, -0.02, 0.03, 0.05])),
    (UR5, np.array([0.02, -0.02, 0.02, 0.03, -0.02, 0.03])),
], ids=["planar-2r", "panda-eye-in-hand", "ur5-eye-to-hand"])
def test_the_error_decreases_exponentially_from_a_small_displacement(path: Path, delta: np.ndarray) -> None:
    scenario = _small_displacement(path, delta)
    gain = 1.0
    run = simulate(scenario, JointSpaceLaw(gain=gain), duration=3.0)
    norms = np.linalg.norm(run.error, axis=1)
    # discrete-time law held over dt: ||e_k|| ~ (1 - lambda dt)^k ||e_0|| to first order
    k = np.arange(len(norms))[: 40]
    predicted = norms[0] * (1 - gain * scenario.simulation.dt) ** k
    np.testing.assert_allclose(norms[k], predicted, rtol=0.05)
    assert (run.status[:-1] == Status.OK).all()


def test_planar_example_converges_and_reports_stability() -> None:
    scenario = load_scenario(PLANAR)
    runs = {i: simulate(scenario, JointSpaceLaw(interaction=i)) for i in ("current", "desired", "mean")}
    for interaction, run in runs.items():
        assert run.converged, interaction
        np.testing.assert_allclose(run.joints[-1], scenario.notes["desired_joints"], atol=5e-3)
        stability = run.stability[:-1]
        assert np.isfinite(stability).all() and (stability > 0).all(), interaction
    # current L: J_s^+ J_s = I for the 8 x 2 J_s of full column rank
    np.testing.assert_allclose(runs["current"].stability[:-1], 1.0, atol=1e-9)
    assert runs["desired"].stability[0] < 0.99


@pytest.mark.parametrize("k, n", [(8, 2), (8, 6), (8, 7), (4, 7), (12, 9)])
def test_pseudo_inverse_and_stability_matrix_against_numpy(k: int, n: int) -> None:
    """J_s^+ by the QR cases (the factorization L C for n > 6 < k) is numpy's pinv; the stability
    measure is 1 for L_hat = L, 1/2 for L_hat = 2 L and -1 for L_hat = -L."""
    rng = np.random.default_rng(k * 10 + n)
    l_sym, c_sym = ca.SX.sym("L", k, 6), ca.SX.sym("C", 6, n)
    pinv, ratio, basis = pseudo_inverse_factors(l_sym, c_sym)
    f = ca.Function("f", [l_sym, c_sym], [pinv, ratio])
    scale = ca.SX.sym("scale")
    hat_pinv, _, hat_basis = pseudo_inverse_factors(scale * l_sym, c_sym)
    g = ca.Function("g", [l_sym, c_sym, scale], [stability_matrix(l_sym @ c_sym, hat_pinv, hat_basis)])
    big_l, big_c = rng.normal(size=(k, 6)), rng.normal(size=(6, n))
    got, got_ratio = (np.asarray(v) for v in f(big_l, big_c))
    np.testing.assert_allclose(got, np.linalg.pinv(big_l @ big_c), atol=1e-9)
    assert got_ratio.item() > 1e-3
    for factor, expected in ((1.0, 1.0), (2.0, 0.5), (-1.0, -1.0)):
        assert stability_measure(np.asarray(g(big_l, big_c, factor))) == pytest.approx(expected, abs=1e-9)


def test_panda_classical_law_drives_the_elbow_into_its_limit() -> None:
    scenario = load_scenario(PANDA)
    run = simulate(scenario, JointSpaceLaw(), duration=8.0)
    contact = run.joint_limit_contact[:-1]
    assert contact[:, 3].any()  # joint 4 (the elbow) at its upper limit
    assert run.joints[:, 3].max() == pytest.approx(scenario.rig.arm.limits.upper[3])
    assert not run.converged
    metrics = run.meta["metrics"]
    assert metrics["joint_limit_margin"] == 0.0 and metrics["joint_limit_steps"] > 0
    assert np.isfinite(run.control).all()


def test_eye_to_hand_reaches_the_desired_joints() -> None:
    scenario = load_scenario(UR5)
    run = simulate(scenario, JointSpaceLaw())
    assert run.converged
    np.testing.assert_allclose(run.joints[-1], scenario.notes["desired_joints"], atol=5e-3)


# -- redundancy: the secondary task in the null space ------------------------------------------
def _observation(rig: MountedArm, q: np.ndarray, target: np.ndarray, camera: object) -> Observation:
    points = transform_points(rig.camera_target(q), target)
    return Observation(time=0.0, pixels=camera.project(points), depths=points[:, 2], cMo=np.full((4, 4), np.nan),
                       points=np.full(points.shape, np.nan), wMc=np.eye(4), previous_control=np.zeros(rig.dof),
                       joints=q.copy())


def _panda_task(q_offset: np.ndarray) -> tuple[object, object, np.ndarray]:
    scenario = load_scenario(PANDA)
    task = scenario.servo_task(scenario.camera)
    return scenario, task, scenario.initial_state + q_offset


def _goal_moving(scenario: object, task: object, q: np.ndarray, shift: np.ndarray) -> object:
    """``task`` with the goal: the view at ``q`` with the target shifted by ``shift`` (camera frame)."""
    cdMo = np.eye(4)
    cdMo[:3, 3] = shift
    cdMo = cdMo @ task.rig.camera_target(q)
    points = transform_points(cdMo, scenario.target_points)
    return replace(task, desired_pixels=scenario.camera.project(points), desired_depths=points[:, 2], cdMo=cdMo)


@pytest.mark.parametrize("secondary", ["gradient", "activated"])
def test_secondary_task_stays_in_the_null_space_of_js(secondary: str) -> None:
    # joint 3 near its upper limit (the elbow, joint 4, sets the shoulder-wrist distance of this
    # arm and takes no part in its self-motion: no null-space task can move it)
    scenario, task, q = _panda_task(np.array([0.0, 0.0, 2.75, 0.0, 0.0, 0.0, 0.0]))
    rig = task.rig
    task = replace(task, rig=MountedArm.placed(rig.arm, rig.mounting, rig.camera_mount, q, scenario.initial_pose))
    obs = _observation(task.rig, q, scenario.target_points, scenario.camera)
    plain = JointSpaceLaw(saturate=False)
    # a goal that the primary task reaches by pushing joint 3 toward its upper limit
    for shift in np.vstack([np.eye(3), -np.eye(3)]) * 0.05:
        goal = _goal_moving(scenario, task, q, shift)
        plain.reset(goal)
        q1 = plain.step(obs).control
        if q1[2] > 0:
            break
    assert q1[2] > 0
    avoid = JointSpaceLaw(secondary=secondary, secondary_gain=20.0, saturate=False)
    avoid.reset(goal)
    q2 = avoid.step(obs).control
    jacobian = plain._function.output_matrix("jacobian")
    assert np.linalg.norm(q2 - q1) > 1e-3  # the secondary task acts ...
    assert q2[2] < q1[2]  # ... slows joint 3 down ...
    np.testing.assert_allclose(jacobian @ q2, jacobian @ q1, atol=1e-9)  # ... without changing s_dot


def test_activated_avoidance_turns_a_joint_back_at_its_limit() -> None:
    rig = MountedArm.placed(panda(), "eye-in-hand", np.eye(4), np.zeros(7) + [0, 0, 0, -1.5, 0, 1.5, 0],
                            np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.5], [0, 0, 0, 1]]))
    from mpcvs.laws.joint_space import joint_law_function
    from mpcvs.features.task import Task
    import casadi as ca

    law = joint_law_function(Task(["points"]), 4, rig, "current", "estimated", "activated")
    q = np.array([2.8973, 0, 0, -1.5, 0, 1.5, 0.0])  # joint 1 at its upper limit
    limits = rig.arm.limits
    pixels = np.array([400.0, 400, 600, 400, 600, 600, 400, 600])
    desired = np.array([300.0, 400, 500, 400, 500, 600, 300, 600])  # move the image left
    args = dict(gain=[1, 1, 0], bound=np.full(7, np.inf), pixels=pixels, depths=np.full(4, 0.5), cMo=ca.DM.nan(4, 4),
                desired_pixels=desired, desired_depths=np.full(4, 0.5), cdMo=ca.DM.nan(4, 4),
                intrinsics=[800.0, 800, 512, 512, 0], q=q, lower=limits.lower, upper=limits.upper,
                camera_mount=rig.mount())
    primary = joint_law_function(Task(["points"]), 4, rig, "current", "estimated", "none")
    q1 = np.asarray(primary(**args, secondary=[0, 0.1, 0.5])["qdot"]).ravel()
    q2 = np.asarray(law(**args, secondary=[0, 0.1, 0.5])["qdot"]).ravel()
    if q1[0] <= 0:  # make the primary push toward the upper limit
        args["desired_pixels"] = 2 * pixels - desired
        q1 = np.asarray(primary(**args, secondary=[0, 0.1, 0.5])["qdot"]).ravel()
        q2 = np.asarray(law(**args, secondary=[0, 0.1, 0.5])["qdot"]).ravel()
    assert q1[0] > 0
    assert q2[0] == pytest.approx(-0.5 * q1[0], rel=1e-6)  # one active joint: -mu times the primary


# -- singular and degenerate configurations ----------------------------------------------------
def test_singular_arm_gives_a_status_and_a_finite_command() -> None:
    scenario, task, _ = _panda_task(np.zeros(7))
    law = JointSpaceLaw()
    law.reset(task)
    q = np.array([0.0, 0.0, 0.0, -0.0698, 0.0, 0.0, 0.0])  # joints 1, 3, 5, 7 nearly aligned
    q[3] = 0.0  # outside the range, but a law must still answer: a stretched, wrist-aligned arm
    rig = task.rig
    obs = _observation(rig, np.array([0.0, 0.5, 0.0, -1.0, 0.0, 1.5, 0.0]), scenario.target_points, scenario.camera)
    obs.joints = q
    command = law.step(obs)
    assert command.status == Status.SINGULAR
    assert np.isfinite(command.control).all() and command.control.shape == (7,)


def test_degenerate_image_gives_a_status_and_a_finite_command() -> None:
    scenario, task, q = _panda_task(np.zeros(7))
    law = JointSpaceLaw()
    law.reset(task)
    obs = _observation(task.rig, q, scenario.target_points, scenario.camera)
    obs.pixels[:] = obs.pixels[0]  # four points seen at one pixel: L_s of rank 2
    command = law.step(obs)
    assert command.status == Status.SINGULAR and np.isfinite(command.control).all()
    obs.joints = None
    assert law.step(obs).status == Status.INVALID_INPUT


def test_unreachable_goal_runs_with_finite_commands_and_ends_unreachable() -> None:
    data = __import__("tomllib").loads(PLANAR.read_text())
    del data["robot"]["desired_joints"]
    data["desired"] = {"translation": [0.0, 0.0, 0.8], "rpy_deg": [10.0, 0.0, 0.0]}  # not in the arm's plane
    data["simulation"]["duration"] = 4.0
    run = simulate(scenario_from_dict(data), JointSpaceLaw())
    assert run.outcome == "unreachable" and "out of the arm's reach" in run.meta["message"]
    assert np.isfinite(run.control).all() and np.isfinite(run.joints).all()


# -- scenario files ----------------------------------------------------------------------------
@pytest.mark.parametrize("change, field", [
    (lambda d: d["robot"].update(initial_joints=[4.0, 0.0]), "robot.initial_joints"),
    (lambda d: d["robot"].update(initial_joints=[0.0]), "robot.initial_joints"),
    (lambda d: d["robot"].update(model="puma"), "robot.model"),
    (lambda d: d["robot"].update(mounting="on-the-shoulder"), "robot.mounting"),
    (lambda d: d["robot"].update(desired_joints=[0.5, 9.0]), "robot.desired_joints"),
    (lambda d: d["robot"]["camera"].update(rpy_deg=[1, 2, 3], thetau_deg=[1, 2, 3]), "robot.camera.thetau_deg"),
    (lambda d: d.update(desired={"translation": [0, 0, 1]}), "desired"),
    (lambda d: d["constraints"].update(joint_margin=-1.0), "constraints.joint_margin"),
])
def test_bad_robot_tables_name_the_field(change: object, field: str) -> None:
    data = __import__("tomllib").loads(PLANAR.read_text())
    data.setdefault("constraints", {})
    change(data)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, source="x.toml")
    assert field in str(info.value)


def test_run_with_joints_saves_and_loads(tmp_path: Path) -> None:
    from mpcvs.sim.run import Run

    run = simulate(load_scenario(PLANAR), JointSpaceLaw(), duration=1.0)
    run.save(tmp_path / "arm")
    loaded = Run.load(tmp_path / "arm")
    np.testing.assert_array_equal(loaded.joints, run.joints)
    np.testing.assert_array_equal(loaded.joint_limit_contact, run.joint_limit_contact)
    assert loaded.meta["robot"]["arm"] == "planar-2r"


def test_robot_from_a_urdf_file() -> None:
    """``robot.urdf`` (relative to the scenario file) loads the arm; a missing file is named."""
    data = __import__("tomllib").loads(PANDA.read_text())
    del data["robot"]["model"]
    data["robot"]["urdf"] = "../mpcvs/robots/data/panda.urdf"
    scenario = scenario_from_dict(data, source=str(PANDA))
    assert scenario.rig.arm.joint_names[0] == "panda_joint1"
    run = simulate(scenario, JointSpaceLaw(), duration=1.0)
    assert run.pixel_error[-1] < run.pixel_error[0] and np.isfinite(run.control).all()
    data["robot"]["urdf"] = "no-such-robot.urdf"
    with pytest.raises(ScenarioError, match="robot.urdf"):
        scenario_from_dict(data, source=str(PANDA))


def test_joint_figure_draws_the_trajectories_limits_and_contacts() -> None:
    from matplotlib.figure import Figure

    from mpcvs.analysis import comparison_figures, plot_joint_trajectories
    from mpcvs.errors import ConfigurationError

    run = simulate(load_scenario(PANDA), JointSpaceLaw(), duration=5.0)
    axes = Figure().subplots(7, 1)
    plot_joint_trajectories([run], list(axes))
    elbow = axes[3]
    trajectory, contacts = elbow.lines[0], elbow.lines[1]
    np.testing.assert_array_equal(trajectory.get_ydata(), run.joints[:, 3])
    np.testing.assert_array_equal(contacts.get_xdata(), run.time[run.joint_limit_contact[:, 3]])
    limits = sorted(line.get_ydata()[0] for line in elbow.lines[2:])
    assert limits == pytest.approx([-3.0718, -0.0698])
    assert "joints" in comparison_figures([run])
    with pytest.raises(ConfigurationError, match="7 joints"):
        plot_joint_trajectories([run], list(axes[:3]))
