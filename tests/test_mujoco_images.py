"""MuJoCo's rendered frames read by mpcvs's detectors in the loop (``[sensor] renderer = "mujoco"``):
the detected corners and dots against the true projection, closed loops of the Panda from MuJoCo
frames, and the settings MuJoCo's frames cannot honour refused by name.

Skipped only when ``import mujoco`` fails; rendering runs headless (EGL, no display)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mpcvs.errors import ConfigurationError, ScenarioError
from mpcvs.world.mujoco_scene import import_mujoco

try:
    import_mujoco()  # sets MUJOCO_GL=egl first when there is no display
except ConfigurationError:  # pragma: no cover - the mujoco extra is not installed
    pytest.skip("mujoco is not installed", allow_module_level=True)

import mpcvs  # noqa: E402
from mpcvs.geometry import pose_inverse, transform_points  # noqa: E402
from mpcvs.registry import make_controller  # noqa: E402
from mpcvs.constraints import Constraints  # noqa: E402
from mpcvs.rigs import MountedArm  # noqa: E402
from mpcvs.robots import panda, ur5  # noqa: E402
from mpcvs.world.plant import Plant  # noqa: E402
from mpcvs.sim.loader import scenario_from_dict  # noqa: E402
from mpcvs.world.image_sensor import ImageSource, SensorSettings  # noqa: E402
from mpcvs.world.mujoco_plant import MujocoPlant  # noqa: E402
from mpcvs.world.mujoco_sensor import MujocoFrames, mujoco_image_source  # noqa: E402
from mpcvs.world.render import Imaging  # noqa: E402
from mpcvs.world.timing import CameraTiming  # noqa: E402

SCENARIO = "panda-mujoco-eye-in-hand.toml"
MUJOCO_FRAMES = SensorSettings(kind="image", renderer="mujoco", timing=CameraTiming(frame_rate=20.0))


@pytest.fixture(scope="module")
def scenario(problems_dir):
    return mpcvs.load_scenario(problems_dir / SCENARIO)


def _corner_errors(scenario, plant, source, rng, spread=0.1, frames=12) -> np.ndarray:
    """(frames, N, 2) detected minus projected pixels at random joints near the start, the plant
    placed there (every point in the image with a margin), each frame a first detection (a tracker
    is not asked to follow the jumps between them)."""
    q0, errors = scenario.initial_state, []
    while len(errors) < frames:
        q = np.clip(q0 + spread * rng.uniform(-1, 1, 7), panda().limits.lower, panda().limits.upper)
        plant.place(q) if isinstance(plant, MujocoPlant) else plant._moved_to(q)
        cMo = pose_inverse(plant.camera_pose()) @ plant.target_pose()
        expected = scenario.camera.project(transform_points(cMo, scenario.target_points))
        if scenario.camera.border_distance(expected).min() < 30:
            continue
        source.detector.reset()
        pixels, visible, _ = source.measure(cMo)
        assert visible.all()
        errors.append(pixels - expected)
    return np.array(errors)


@pytest.mark.parametrize("physics", [False, True])
def test_detected_tag_corners_are_the_projected_corners(physics, scenario):
    """mpcvs's AprilTag detector on MuJoCo's frames, of the physics plant's own scene or of the
    scene following the kinematic plant: 0.06 px RMS and 0.19 px at most (measured, 320 x 240,
    the tag about 130 px wide), no bias; a half-pixel convention error would show as 0.5 px."""
    plant = scenario.plant() if physics else scenario.with_changes(physics=None).plant()
    source = mujoco_image_source(MUJOCO_FRAMES, plant, scenario.camera, scenario.target_points, scenario.physics)
    errors = _corner_errors(scenario, plant, source, np.random.default_rng(3))
    assert np.sqrt((errors ** 2).sum(axis=-1).mean()) < 0.1
    assert np.linalg.norm(errors, axis=-1).max() < 0.3
    assert np.abs(errors.reshape(-1, 2).mean(axis=0)).max() < 0.05


def test_mujoco_and_planar_frames_give_the_same_corners(scenario):
    """The same views drawn by MuJoCo and by the planar renderer (an independent implementation of
    the pinhole and of the pixel convention, :mod:`mpcvs.world.render`) read by the same detector:
    the corners agree within 0.3 px (measured 0.11), with no offset between them (measured 0.001
    px; a half-pixel convention error would show as 0.5 px on both axes)."""
    plant = scenario.with_changes(physics=None).plant()
    mujoco_frames = mujoco_image_source(MUJOCO_FRAMES, plant, scenario.camera, scenario.target_points)
    planar = ImageSource.from_settings(SensorSettings(kind="image"), scenario.camera, scenario.target_points, {})
    rng, gaps = np.random.default_rng(6), []
    while len(gaps) < 6:
        q = np.clip(scenario.initial_state + 0.1 * rng.uniform(-1, 1, 7), panda().limits.lower, panda().limits.upper)
        plant._moved_to(q)
        cMo = pose_inverse(plant.camera_pose()) @ plant.target_pose()
        expected = scenario.camera.project(transform_points(cMo, scenario.target_points))
        if scenario.camera.border_distance(expected).min() < 30:
            continue
        for source in (mujoco_frames, planar):
            source.detector.reset()
        a, seen_a, _ = mujoco_frames.measure(cMo)
        b, seen_b, _ = planar.measure(cMo)
        assert seen_a.all() and seen_b.all()
        gaps.append(a - b)
    gaps = np.array(gaps)
    assert np.linalg.norm(gaps, axis=-1).max() < 0.3
    assert np.abs(gaps.reshape(-1, 2).mean(axis=0)).max() < 0.05


def test_tracked_dots_are_the_projected_points(scenario):
    """The dot tracker on MuJoCo's dot texture (the scene that follows a kinematic plant draws the
    texture the detector reads): within 0.3 px of the projected points (measured 0.1)."""
    points = np.array([[-0.08, -0.06, 0.0], [0.07, -0.05, 0.0], [0.05, 0.08, 0.0], [-0.06, 0.04, 0.0]])
    kinematic = scenario.with_changes(physics=None, target_points=points)
    plant = kinematic.plant()
    settings = dataclasses.replace(MUJOCO_FRAMES, detector="dots")
    source = mujoco_image_source(settings, plant, scenario.camera, points)
    assert source.renderer.world.scene.texture == "dots"
    errors = _corner_errors(kinematic, plant, source, np.random.default_rng(4), spread=0.05, frames=6)
    assert np.linalg.norm(errors, axis=-1).max() < 0.3


@pytest.mark.parametrize("controller", ["joint-current", "qp-mpc-joint"])
def test_the_panda_converges_from_mujoco_frames(controller, problems_dir):
    """The physics plant (libfranka's gains, gravity compensated) servoed from its own rendered
    frames at 20 Hz read by the AprilTag detector: a classical law and a predictive controller
    converge to the scenario's 0.5 px, the measurement within 0.3 px of the truth at every step,
    every joint inside its range at every physics step."""
    scenario = mpcvs.load_scenario(problems_dir / "panda-mujoco-images.toml")
    assert scenario.sensor == MUJOCO_FRAMES
    run = mpcvs.simulate(scenario, make_controller(controller))
    assert run.meta["outcome"] == "converged"
    assert run.meta["sensor"]["renderer"] == "mujoco" and run.meta["plant"]["plant"] == "mujoco"
    assert run.visible.all()
    assert np.abs(run.measured - run.pixels).max() < 0.3
    assert (run.joint_margin_min[:-1] > 0).all()


def test_klt_on_mujoco_frames_of_the_kinematic_plant(problems_dir):
    """KLT-tracked tag corners (re-initialised by the detector) on the frames of the MuJoCo scene
    that follows the kinematic plant: the QP-MPC converges, the tracks within 0.5 px of the truth
    (measured 0.31)."""
    scenario = mpcvs.load_scenario(problems_dir / "panda-mujoco-images.toml")
    klt = scenario.with_changes(physics=None, sensor=dataclasses.replace(scenario.sensor, detector="klt"))
    run = mpcvs.simulate(klt, make_controller("qp-mpc-joint"))
    assert run.meta["outcome"] == "converged" and "plant" not in run.meta
    assert np.abs(run.measured - run.pixels).max() < 0.5


def test_the_loader_reads_the_renderer(scenario):
    data = {"camera": {"fx": 320.0, "fy": 320.0, "u0": 159.5, "v0": 119.5, "width": 320, "height": 240},
            "target": {"shape": "square", "side": 0.2}, "initial": {"translation": [0.0, 0.0, 0.5]},
            "desired": {"translation": [0.0, 0.0, 0.45]}, "sensor": {"kind": "image", "renderer": "mujoco"}}
    with pytest.raises(ScenarioError, match="sensor.renderer"):  # a free camera has no MuJoCo scene
        scenario_from_dict(data)
    data["robot"] = {"model": "panda", "mounting": "eye-in-hand", "initial_joints": scenario.initial_state.tolist(),
                     "camera": {"translation": [0.05, 0.0, 0.0]}}
    assert scenario_from_dict(data).sensor.renderer == "mujoco"
    data["sensor"]["renderer"] = "raytracer"
    with pytest.raises(ScenarioError, match="sensor.renderer"):
        scenario_from_dict(data)
    assert scenario_from_dict({**data, "sensor": {"kind": "image"}}).sensor.renderer == "planar"


@pytest.mark.parametrize("change, field", [
    ({"imaging": Imaging(supersample=3)}, "sensor.supersample"),
    ({"imaging": Imaging(background=0.2)}, "sensor.background"),
    ({"imaging": Imaging(read_noise=5.0)}, "streams"),  # noise needs its generators
    ({"tag_id": 3}, "sensor.tag_id"),
    ({"detector": "dots"}, "robot.mujoco.texture"),  # the physics plant's square target wears a tag
])
def test_what_mujoco_frames_cannot_honour_is_refused_by_name(change, field, scenario):
    settings = dataclasses.replace(MUJOCO_FRAMES, **change)
    with pytest.raises(ConfigurationError, match=field.replace(".", r"\.")):
        mujoco_image_source(settings, scenario.plant(), scenario.camera, scenario.target_points)


def test_mujoco_frames_take_the_planar_photometry(scenario):
    """Blur, exposure and read noise on MuJoCo's frames are :func:`mpcvs.world.photometry.expose` of
    the luma: the noise-free blurred frame is the Gaussian blur of gain * exposure * Y / 255 (to a
    grey level), two noisy frames of one state differ by sqrt(2) gain * read_noise (plus the
    rounding), and the tag is still found to 0.3 px through them."""
    import cv2

    plant = scenario.plant()
    plain = mujoco_image_source(dataclasses.replace(MUJOCO_FRAMES, imaging=Imaging(gain=255 / 1000)), plant,
                                scenario.camera, scenario.target_points)
    luma = plain.renderer.render(np.eye(4)).astype(np.float32)  # gain * exposure = 255: MuJoCo's luma
    blurred = MujocoFrames(plant, scenario.camera, scenario.target_points, None,
                           Imaging(exposure=500.0, gain=0.3, blur_sigma=1.2)).render(np.eye(4))
    expected = cv2.GaussianBlur(luma * np.float32(150 / 255), (0, 0), 1.2, borderType=cv2.BORDER_REPLICATE)
    assert np.abs(blurred - expected).max() <= 1.0
    streams = {"shot": np.random.default_rng(0), "read": np.random.default_rng(1)}
    noisy = mujoco_image_source(dataclasses.replace(MUJOCO_FRAMES, imaging=Imaging(read_noise=20.0)), plant,
                                scenario.camera, scenario.target_points, streams=streams)
    lit = (luma > 20) & (luma < 235)  # away from the clipping at 0 and 255 (about 1100 pixels)
    # six pairs of frames: the spread's standard error 1 / sqrt(2 n) is then 0.8 % (one pair: 2 %)
    pairs = [[noisy.renderer.render(np.eye(4)).astype(float) for _ in range(2)] for _ in range(6)]
    spread = np.std(np.concatenate([(a - b)[lit] for a, b in pairs]))
    assert abs(spread - np.sqrt(2 * (0.2 * 20.0) ** 2 + 2 / 12)) < 0.15, spread
    errors = _corner_errors(scenario, plant, noisy, np.random.default_rng(2), frames=4)
    assert np.linalg.norm(errors, axis=-1).max() < 0.3


def test_a_kinematic_plant_of_another_arm_is_refused():
    """The scene that follows a kinematic plant is the shipped Panda unless the scenario names an
    MJCF: the UR5's plant is refused by name, not rendered as a Panda."""
    q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
    rig = MountedArm.placed(ur5(), "eye-in-hand", np.eye(4), q0, mpcvs.pose([0.0, 0.0, 0.5]))
    camera = mpcvs.PinholeCamera(fx=320.0, fy=320.0, u0=160.0, v0=120.0, width=320, height=240)
    with pytest.raises(ConfigurationError, match="robot.mujoco.joints"):
        MujocoFrames(Plant(rig, q0, rig.control_space(Constraints(), 0.05)), camera, mpcvs.square_target(0.2))
