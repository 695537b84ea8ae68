"""The MuJoCo world: the shipped Panda against mpcvs's kinematics, the camera frame conversion, the
rendered pinhole, the physics plant against the kinematic plant, limits, torques and gravity.

Skipped only when ``import mujoco`` fails; rendering runs headless (EGL, no display)."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

from mpcvs.errors import ConfigurationError, ScenarioError
from mpcvs.world.mujoco_scene import import_mujoco

try:
    mujoco = import_mujoco()  # sets MUJOCO_GL=egl first when there is no display
except ConfigurationError:  # pragma: no cover - the mujoco extra is not installed
    pytest.skip("mujoco is not installed", allow_module_level=True)

import cv2  # noqa: E402

import mpcvs  # noqa: E402
from mpcvs.geometry import pose_inverse, transform_points  # noqa: E402
from mpcvs.registry import make_controller  # noqa: E402
from mpcvs.robots import panda  # noqa: E402
from mpcvs.robots.kinematics import joint_frames  # noqa: E402
from mpcvs.rigs import MountedArm  # noqa: E402
from mpcvs.sim.loader import scenario_from_dict  # noqa: E402
from mpcvs.world.detectors import from_opencv  # noqa: E402
from mpcvs.world.mujoco_plant import PANDA_KP, PANDA_KV, MujocoPlant, MujocoSettings  # noqa: E402
from mpcvs.world.mujoco_scene import (CAMERA_FLIP, PANDA_MJCF, MjcfArm, camera_pose_from_mujoco,  # noqa: E402
                                      mujoco_camera_rotation)

SCENARIO = "panda-mujoco-eye-in-hand.toml"
STIFF = MujocoSettings(kp=tuple(100 * np.array(PANDA_KP)), kv=tuple(10 * np.array(PANDA_KV)))
Q0 = np.array([0.0, 0.3, 0.0, -1.4, 0.0, 1.7, 0.785])


@pytest.fixture(scope="module")
def scenario(problems_dir):
    return mpcvs.load_scenario(problems_dir / SCENARIO)


def _pose(position, rotation) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = np.asarray(rotation).reshape(3, 3)
    m[:3, 3] = position
    return m


def _place(plant: MujocoPlant, q: np.ndarray) -> None:
    """Put the plant's arm at joints ``q`` (bodies and cameras)."""
    plant.data.qpos[plant.scene.qpos] = q
    mujoco.mj_kinematics(plant.model, plant.data)
    mujoco.mj_camlight(plant.model, plant.data)


def _near_q0(rng, arm, spread=0.15) -> np.ndarray:
    return np.clip(Q0 + spread * rng.uniform(-1, 1, 7), arm.limits.lower, arm.limits.upper)


# --------------------------------------------------------------------------- kinematics


def test_the_shipped_panda_has_mpcvs_kinematics_to_1e_9():
    """The flange site and every joint's axis (direction and line) equal mpcvs's Panda at 200 random
    joints."""
    model = mujoco.MjModel.from_xml_path(str(PANDA_MJCF))
    data = mujoco.MjData(model)
    arm = panda()
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "flange")
    rng = np.random.default_rng(20)
    worst = 0.0
    for _ in range(200):
        q = arm.random_configuration(rng)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        frames, bMe = joint_frames(arm.joints, q, tool=arm.tool)
        worst = max(worst, np.abs(_pose(data.site_xpos[site], data.site_xmat[site]) - bMe).max())
        for j, frame in enumerate(frames):  # the same axis line (mpcvs's frame is before d along it)
            gap = data.xanchor[j] - frame[:3, 3]
            off_axis = gap - (gap @ frame[:3, 2]) * frame[:3, 2]
            worst = max(worst, np.abs(off_axis).max(), np.abs(data.xaxis[j] - frame[:3, 2]).max())
    assert worst < 1e-9


def test_the_shipped_panda_has_the_published_limits_and_feasible_inertias():
    model = mujoco.MjModel.from_xml_path(str(PANDA_MJCF))
    limits = panda().limits
    assert model.jnt_limited.all()
    assert np.array_equal(model.jnt_range[:, 0], limits.lower) and np.array_equal(model.jnt_range[:, 1], limits.upper)
    assert np.array_equal(model.jnt_actfrcrange[:, 1], limits.effort)
    masses = model.body_mass[2:9]  # links 1-7 (Gaz et al. 2019, table VIII)
    assert masses == pytest.approx([4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522])
    inertia = model.body_inertia[2:9]  # principal moments, compiled: positive, triangle inequality
    assert (inertia > 0).all()
    assert (inertia.sum(axis=1)[:, None] >= 2 * inertia - 1e-12).all()


def test_camera_frames_are_a_half_turn_about_x_apart():
    """A point ahead of mpcvs's camera (z > 0, y down) is ahead of MuJoCo's (z < 0, y up)."""
    rng = np.random.default_rng(3)
    rotation = cv2.Rodrigues(rng.normal(size=3))[0]
    wMc = _pose(rng.normal(size=3), rotation)
    mj = _pose(wMc[:3, 3], mujoco_camera_rotation(rotation))
    point_c = np.array([0.1, 0.2, 1.5])  # right, below, ahead in mpcvs's camera
    world = transform_points(wMc, point_c[None])
    point_mj = transform_points(pose_inverse(mj), world)[0]
    assert point_mj == pytest.approx([0.1, -0.2, -1.5])
    assert np.allclose(camera_pose_from_mujoco(mj[:3, 3], mj[:3, :3].ravel()), wMc, atol=1e-15)
    assert np.array_equal(CAMERA_FLIP @ CAMERA_FLIP, np.eye(3))


@pytest.mark.parametrize("mounting", ["eye-in-hand", "eye-to-hand"])
def test_the_mujoco_camera_and_target_are_the_rigs(mounting, scenario):
    """MuJoCo's camera (converted) and target poses equal the rig's at random joints."""
    arm = panda()
    camera_mount = mpcvs.pose([0.05, 0.0, 0.0], rpy_deg=[0, 0, 10]) if mounting == "eye-in-hand" else \
        mpcvs.pose([0.6, 0.0, 1.2], rpy_deg=[180, 0, 90])
    cMo = mpcvs.pose([0.0, 0.0, 0.5]) if mounting == "eye-in-hand" else None
    if cMo is None:  # the target on the flange seen by the fixed camera at joints Q0
        bMe = arm.forward_kinematics(Q0)
        cMo = pose_inverse(camera_mount) @ bMe @ mpcvs.pose([0, 0, 0.05])
    rig = MountedArm.placed(arm, mounting, camera_mount, Q0, cMo)
    plant = MujocoPlant(rig, Q0, 0.05, scenario.camera, scenario.target_points, MujocoSettings())
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = arm.random_configuration(rng)
        _place(plant, q)
        bMc, bMo = rig.poses(q)
        assert np.abs(plant.camera_pose() - bMc).max() < 1e-9
        assert np.abs(plant.target_pose() - bMo).max() < 1e-9
        assert np.array_equal(plant.joints(), q)


# --------------------------------------------------------------------------- rendered frames


def _detect_corners(frame: np.ndarray) -> np.ndarray:
    parameters = cv2.aruco.DetectorParameters()
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), parameters)
    corners, ids, _ = detector.detectMarkers(cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY))
    assert ids is not None and ids.ravel().tolist() == [0]
    return from_opencv(corners[0].reshape(4, 2))  # mpcvs's pixels: pixel i spans [i, i + 1]


@pytest.mark.parametrize("camera", [mpcvs.PinholeCamera(fx=320.0, fy=320.0, u0=159.5, v0=119.5, width=320, height=240),
                                    mpcvs.PinholeCamera(fx=300.0, fy=340.0, u0=150.0, v0=130.0, width=320, height=240)])
def test_a_rendered_tag_is_the_pinhole_projection_of_the_target(camera, scenario):
    """The detected AprilTag corners (OpenCV's sub-pixel corners, in mpcvs's pixels) are the pinhole
    projections of the target's corners within 0.4 px, with fx != fy and an off-centre principal
    point too, at random joints."""
    plant = MujocoPlant(scenario.rig, scenario.initial_state, 0.05, camera, scenario.target_points)
    rng = np.random.default_rng(11)
    errors = []
    while len(errors) < 4:
        _place(plant, _near_q0(rng, panda(), 0.08))
        cMo = pose_inverse(plant.camera_pose()) @ plant.target_pose()
        expected = camera.project(transform_points(cMo, scenario.target_points))
        if camera.border_distance(expected).min() < 30:  # the tag and its white margin in the image
            continue
        frame = plant.frame()
        assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
        errors.append(np.linalg.norm(_detect_corners(frame) - expected, axis=1).max())
    assert max(errors) < 0.4  # measured 0.22-0.23; half a pixel's convention error on both axes is 0.7


def test_rendered_dots_are_centred_on_the_projected_points(scenario):
    """The dot texture: each dark blob's centroid is the projection of its target point within 0.4 px."""
    points = np.array([[-0.08, -0.06, 0.0], [0.07, -0.05, 0.0], [0.05, 0.08, 0.0], [-0.06, 0.04, 0.0]])
    rig = MountedArm.placed(panda(), "eye-in-hand", scenario.rig.camera_mount, Q0, mpcvs.pose([0.01, -0.02, 0.45]))
    settings = MujocoSettings(arm=MjcfArm(texture="dots"))
    plant = MujocoPlant(rig, Q0, 0.05, scenario.camera, points, settings)
    frame = plant.frame()
    dark = (cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY) < 128).astype(np.uint8)
    _, _, stats, centroids = cv2.connectedComponentsWithStats(dark)
    cMo = pose_inverse(plant.camera_pose()) @ plant.target_pose()
    expected = scenario.camera.project(transform_points(cMo, points))
    area = stats[1:, cv2.CC_STAT_AREA]
    blobs = from_opencv(centroids[1:][(area > 5) & (area < 5000)])  # the dots, not the background around the plane
    assert len(blobs) == 4
    gaps = np.linalg.norm(blobs[:, None] - expected[None], axis=2).min(axis=0)
    assert gaps.max() < 0.4  # measured 0.26


# --------------------------------------------------------------------------- the physics plant


def test_stiff_tracking_follows_the_kinematic_plant(scenario):
    """Gravity compensated, stiff servos: within 1 px and 1 mm of the kinematic run, same outcome."""
    controller = "joint-current"
    kinematic = mpcvs.simulate(scenario.with_changes(physics=None), make_controller(controller))
    physics = mpcvs.simulate(scenario.with_changes(physics=STIFF), make_controller(controller))
    assert kinematic.meta["outcome"] == physics.meta["outcome"] == "converged"
    n = min(len(kinematic), len(physics))
    assert abs(len(kinematic) - len(physics)) <= 1
    assert np.abs(physics.pixels[:n] - kinematic.pixels[:n]).max() < 1.0
    assert np.abs(physics.wMc[:n, :3, 3] - kinematic.wMc[:n, :3, 3]).max() < 1e-3
    assert physics.meta["plant"]["plant"] == "mujoco" and "plant" not in kinematic.meta


def test_stiff_tracking_follows_the_kinematic_plant_eye_to_hand():
    """The Panda carries the tag (a body on the flange) before a fixed camera 0.5 m below it: the
    stiff physics run follows the kinematic run within 1 px, its joints within 1 mrad."""
    flange = panda().forward_kinematics(Q0)[:3, 3]
    data = {"camera": {"fx": 320.0, "fy": 320.0, "u0": 159.5, "v0": 119.5, "width": 320, "height": 240},
            "target": {"shape": "square", "side": 0.2}, "initial": {"translation": [0.0, 0.0, 0.45]},
            "robot": {"model": "panda", "mounting": "eye-to-hand", "initial_joints": Q0.tolist(),
                      "desired_joints": (Q0 + [0.05, 0.02, 0, 0.03, 0, -0.03, 0.3]).tolist(),
                      "camera": {"translation": (flange - [0, 0, 0.5]).tolist()}, "plant": "mujoco"},
            "simulation": {"dt": 0.05, "duration": 10.0}}
    scenario = scenario_from_dict(data)
    kinematic = mpcvs.simulate(scenario.with_changes(physics=None), make_controller("joint-current"))
    physics = mpcvs.simulate(scenario.with_changes(physics=STIFF), make_controller("joint-current"))
    assert kinematic.meta["outcome"] == physics.meta["outcome"] == "converged"
    n = min(len(kinematic), len(physics))
    assert np.abs(physics.pixels[:n] - kinematic.pixels[:n]).max() < 1.0
    assert np.abs(physics.joints[:n] - kinematic.joints[:n]).max() < 1e-3


def test_realistic_gains_and_gravity_converge_inside_the_limits_at_every_physics_step(scenario):
    """libfranka's gains, gravity on and not compensated: the predictive controller converges, every
    joint inside its range at every physics step (the recorded minimum over each period), the
    torques within the limits; the arm lags its reference (it is not the kinematic plant)."""
    settings = MujocoSettings(compensation=False)
    run = mpcvs.simulate(scenario.with_changes(physics=settings), make_controller("qp-mpc-joint"))
    assert run.meta["outcome"] == "converged"
    steps = slice(0, len(run) - 1)  # the last row is the final observation (no period after it)
    assert (run.joint_margin_min[steps] > 0).all()
    effort = panda().limits.effort
    assert (run.joint_torque_peak[steps] <= effort + 1e-9).all()
    assert np.abs(run.joint_torque[steps]).max() > 1.0  # gravity is held by the servos
    assert np.abs(run.position_error[steps]).max() > 1e-3


@pytest.mark.parametrize("controller", ["qp-mpc-joint", pytest.param("nmpc-joint-rti", marks=pytest.mark.slow)])
def test_predictive_controllers_solve_the_joint_limit_task_inside_every_range(controller, problems_dir):
    """Notebook 03's joint-limit task (a 90-degree turn about the optical axis) on the MuJoCo Panda
    with libfranka's gains, gravity on and held by the servos, the torque limits: the joint-space
    predictive controllers converge with every joint inside its range at every physics step and
    the torques within their limits. The NMPC case is slow (3-16 s with its set-up, by the load):
    the QP-MPC covers the same property by default."""
    scenario = mpcvs.load_scenario(problems_dir / "panda-mujoco-joint-limit.toml")
    assert scenario.physics == MujocoSettings(compensation=False)
    run = mpcvs.simulate(scenario, make_controller(controller))
    assert run.meta["outcome"] == "converged"
    steps = slice(0, len(run) - 1)
    assert (run.joint_margin_min[steps] > 0).all()
    assert (run.joint_torque_peak[steps] <= panda().limits.effort + 1e-9).all()
    assert run.meta["plant"]["substeps"] == 50


def test_the_joint_margin_is_the_smallest_over_the_physics_steps(scenario):
    """``joint_margin_min`` is measured at every physics step, not at the control steps: an
    independent replay of the period (the same state and servo commands, 50 mj_step calls) gives
    the same smallest distance to the ranges, and it is below both ends' (gravity not compensated:
    the arm sags and is pulled back inside the period)."""
    plant = MujocoPlant(scenario.rig, Q0, 0.05, scenario.camera, scenario.target_points,
                        MujocoSettings(compensation=False))
    replay = mujoco.MjData(plant.model)
    mujoco.mj_copyData(replay, plant.model, plant.data)
    low, high = plant.scene.ranges.T
    margin = lambda q: np.minimum(q - low, high - q)  # noqa: E731
    start = margin(plant.joints())
    command = np.array([0.0, 0.1, 0.0, 0.1, 0.0, 0.0, 0.0])
    plant.apply(command, command, 0.05)
    replay.ctrl[:] = plant.data.ctrl
    steps = []
    for _ in range(plant.substeps):
        mujoco.mj_step(plant.model, replay)
        steps.append(margin(replay.qpos[plant.scene.qpos]))
    smallest = np.min(steps, axis=0)
    assert plant._period["joint_margin_min"] == pytest.approx(smallest, abs=1e-12)
    assert (smallest < np.minimum(start, margin(plant.joints())) - 1e-6).any()


def test_the_servos_hold_gravity_with_the_closed_form_offset(scenario):
    """Without compensation, at rest under a zero command the servo holds gravity, tau = g(q), with
    the position error q_ref - q = g(q) / kp; with compensation the joints do not move."""
    for compensation in (False, True):
        plant = MujocoPlant(scenario.rig, Q0, 0.05, scenario.camera, scenario.target_points,
                            MujocoSettings(compensation=compensation))
        for _ in range(60):  # 3 s
            plant.apply(np.zeros(7), np.zeros(7), 0.05)
        data = plant.data
        gravity = data.qfrc_bias[plant.scene.dof]  # at rest, the bias force is gravity alone
        torque = plant._period["joint_torque"]
        assert np.abs(data.qvel[plant.scene.dof]).max() < 1e-6
        assert torque == pytest.approx(gravity, abs=1e-6)
        if compensation:
            assert np.abs(plant.joints() - Q0).max() < 1e-9
        else:
            assert plant._period["position_error"] == pytest.approx(gravity / np.array(PANDA_KP), rel=1e-4, abs=1e-9)


def test_joints_stop_against_their_ranges(scenario):
    """A constant command into joint 4's upper limit: the reference stops at it, the kinematic
    plant's contact is reported, the applied velocity is the reference's, and the physical joint
    stays within a few milliradians of the range at every physics step."""
    plant = MujocoPlant(scenario.rig, Q0, 0.05, scenario.camera, scenario.target_points, STIFF)
    command = np.zeros(7)
    command[3] = 1.0
    previous = np.zeros(7)
    arrays = {name: np.zeros((1, 7)) for name in plant.recorded_fields()}
    arrays.update(joint_velocity=np.zeros((1, 7)), joint_limit_contact=np.zeros((1, 7), bool),
                  velocity_clipped=np.zeros(1, bool), acceleration_clipped=np.zeros(1, bool))
    worst = np.inf
    contact = False
    for _ in range(60):
        previous, _, _ = plant.apply(command, previous, 0.05)
        plant.record(arrays, 0)
        worst = min(worst, arrays["joint_margin_min"][0, 3])
        contact |= bool(arrays["joint_limit_contact"][0, 3])
    upper = panda().limits.upper[3]
    assert plant.x[3] == upper and contact and previous[3] == 0.0
    assert abs(plant.joints()[3] - upper) < 1e-3
    assert -5e-3 < worst <= 0.0


def test_a_user_mjcf_names_its_joints_camera_and_target(tmp_path, scenario):
    """A copy of the Panda with its own camera and target body: the plant uses them as they are, and
    refuses them when they are not where the scenario's rig has them."""
    rig, q0 = scenario.rig, scenario.initial_state
    camera_rotation = mujoco_camera_rotation(rig.camera_mount[:3, :3])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, camera_rotation.ravel())
    bMo = rig.target_mount
    target_quat = np.zeros(4)
    mujoco.mju_mat2Quat(target_quat, bMo[:3, :3].ravel())
    text = PANDA_MJCF.read_text()
    for i in range(1, 8):
        text = text.replace(f'"panda_joint{i}"', f'"j{i}"')

    def numbers(values) -> str:
        return " ".join(f"{float(v):.17g}" for v in np.atleast_1d(values))

    def write(camera_x: float) -> MjcfArm:
        t = text.replace('<site name="flange" size="0.005"/>',
                         f'<camera name="eye" pos="{numbers(camera_x)} 0 0" quat="{numbers(quat)}" '
                         'fovy="45"/>')
        t = t.replace('</worldbody>', f'<body name="tag" pos="{numbers(bMo[:3, 3])}" '
                                      f'quat="{numbers(target_quat)}"><geom type="box" size="0.1 0.1 0.001"/>'
                                      '</body></worldbody>')
        path = tmp_path / f"arm_{camera_x}.xml"
        path.write_text(t)
        return MjcfArm(path=path, joints=tuple(f"j{i}" for i in range(1, 8)), flange="panda_link8",
                       camera="eye", target="tag")

    arm = write(rig.camera_mount[0, 3])
    plant = MujocoPlant(rig, q0, 0.05, scenario.camera, scenario.target_points, MujocoSettings(arm=arm))
    assert np.abs(plant.camera_pose() - rig.poses(q0)[0]).max() < 1e-9
    with pytest.raises(ConfigurationError, match="robot.mujoco.camera"):
        MujocoPlant(rig, q0, 0.05, scenario.camera, scenario.target_points,
                    MujocoSettings(arm=write(rig.camera_mount[0, 3] + 0.01)))
    with pytest.raises(ConfigurationError, match="robot.mujoco.joints"):
        MujocoPlant(rig, q0, 0.05, scenario.camera, scenario.target_points,
                    MujocoSettings(arm=dataclasses.replace(arm, joints=("j1", "j2", "j3", "j4", "j5", "j6", "nope"))))


def _robot_table(**mujoco_table):
    data = {"camera": {"fx": 320.0, "fy": 320.0, "u0": 159.5, "v0": 119.5, "width": 320, "height": 240},
            "target": {"shape": "square", "side": 0.2}, "initial": {"translation": [0.0, 0.0, 0.5]},
            "robot": {"model": "panda", "mounting": "eye-in-hand", "initial_joints": Q0.tolist(),
                      "desired_joints": (Q0 + [0.05, 0.03, 0, 0.05, 0, 0.02, 0.3]).tolist(),
                      "camera": {"translation": [0.05, 0.0, 0.0]}, "plant": "mujoco", "mujoco": mujoco_table},
            "controllers": ["joint-current"]}
    return data


def test_the_loader_selects_and_checks_the_mujoco_plant():
    scenario = scenario_from_dict(_robot_table(timestep=0.002, kp=list(PANDA_KP), gravity=False))
    assert scenario.physics == MujocoSettings(timestep=0.002, kp=PANDA_KP, gravity=False)
    plant = scenario.plant()
    assert isinstance(plant, MujocoPlant) and plant.substeps == 25
    assert plant.model.opt.gravity.tolist() == [0.0, 0.0, 0.0]
    for table, field in (({"timestep": -1.0}, "robot.mujoco.timestep"), ({"kp": [1.0, 2.0]}, None),
                         ({"mjcf": "/nonexistent.xml", "joints": ["a"]}, "robot.mujoco.mjcf"),
                         ({"texture": "stripes"}, "robot.mujoco.texture"), ({"speed": 2}, "robot.mujoco")):
        if field is None:  # the gains' length is checked against the arm when the plant is built
            with pytest.raises(ConfigurationError, match="robot.mujoco.kp"):
                scenario_from_dict(_robot_table(**table)).plant()
            continue
        with pytest.raises(ScenarioError, match=field):
            scenario_from_dict(_robot_table(**table))
    data = _robot_table(timestep=0.003)
    with pytest.raises(ConfigurationError, match="must divide"):
        scenario_from_dict(data).plant()
    data["robot"]["plant"] = "kinematic"
    with pytest.raises(ScenarioError, match="robot.mujoco"):
        scenario_from_dict(data)


def test_mpcvs_chooses_egl_without_a_display(monkeypatch):
    for name in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)
    import_mujoco()
    assert os.environ["MUJOCO_GL"] == "egl"
    monkeypatch.setenv("MUJOCO_GL", "osmesa")  # a user's choice is kept
    import_mujoco()
    assert os.environ["MUJOCO_GL"] == "osmesa"


@pytest.mark.parametrize("make, field", [
    (lambda: MjcfArm(joints=()), "robot.mujoco.joints"),
    (lambda: MjcfArm(flange=""), "robot.mujoco.flange"),
    (lambda: MjcfArm(camera=3), "robot.mujoco.camera"),
    (lambda: MjcfArm(texture="stripes"), "robot.mujoco.texture"),
    (lambda: MujocoSettings(timestep=0.0), "robot.mujoco.timestep"),
    (lambda: MujocoSettings(kp=(1.0, float("nan"))), "robot.mujoco.kp"),
    (lambda: MujocoSettings(kv=(-1.0,) * 7), "robot.mujoco.kv"),
    (lambda: MujocoSettings(gravity="yes"), "robot.mujoco.gravity"),
    (lambda: MujocoSettings(arm="panda.xml"), "robot.mujoco.arm"),
])
def test_bad_mujoco_settings_name_their_field(make, field):
    with pytest.raises(ConfigurationError, match=field.replace(".", r"\.")):
        make()


def test_a_skewed_camera_or_a_non_square_tag_is_refused(scenario):
    skewed = dataclasses.replace(scenario.camera, skew=1.0)
    with pytest.raises(ConfigurationError, match="skew"):
        MujocoPlant(scenario.rig, Q0, 0.05, skewed, scenario.target_points)
    triangle = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])
    with pytest.raises(ConfigurationError, match="apriltag"):
        MujocoPlant(scenario.rig, Q0, 0.05, scenario.camera, triangle,
                    MujocoSettings(arm=MjcfArm(texture="apriltag")))
    plant = MujocoPlant(scenario.rig, Q0, 0.05, scenario.camera, triangle)  # dots by default
    assert plant.settings()["texture"] is None and plant.frame().shape == (240, 320, 3)
