"""Lost features in the classical laws (issue 18 item 3): with a point not visible a law servoes on
the visible subset -- its command equals the same law's on the task of the visible points alone
(an independent computation: the law reset on the smaller task, through its full-visibility path)
-- while the subset has enough rows; with too few it reports insufficient_features with a finite
zero command; on a rig the joint-space law does the same on the rows of J_s; and a closed loop in
which a point leaves and comes back goes on with finite commands."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import mpcvs
from mpcvs import Measurement, Observation, Status
from mpcvs.geometry import transform_points
from mpcvs.registry import make_controller
from mpcvs.sim.harness import scenario_servo
from mpcvs.sim.scenario import pose
from mpcvs.world.sensor import CameraSensor

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
#: Eight coplanar points (a square's corners and the middles of its sides).
EIGHT = "pbvs-lost-and-regained"
LAWS = ("partitioned", "ibvs-potential", "ibvs-potential-desired", "jacobian-broyden", "jacobian-rls",
        "gauss-newton", "adaptive-homography", "adaptive-ibvs", "robust-quaternion", "2.5d", "switched",
        "ibvs-current", "pbvs")
HIDDEN = 5  # not the adaptive laws' point i = 0 nor the 2.5D reference point


def _scenario(name: str) -> mpcvs.Scenario:
    return mpcvs.load_scenario(PROBLEMS / f"{name}.toml")


def _view(scenario: mpcvs.Scenario, keep: np.ndarray, pose: np.ndarray | None = None) -> Observation:
    """The ideal observation at ``pose`` (default: half-way to the goal in translation, the initial
    rotation) of the points ``keep``; the others not visible (NaN)."""
    if pose is None:
        pose = scenario.initial_pose.copy()
        pose[:3, 3] = 0.5 * (scenario.initial_pose[:3, 3] + scenario.desired_pose[:3, 3])
    points = transform_points(pose, scenario.target_points)
    pixels, depths = scenario.camera.project(points), points[:, 2].copy()
    pixels[~keep], depths[~keep], points[~keep] = np.nan, np.nan, np.nan
    return Observation(time=0.5, pixels=pixels, depths=depths, cMo=pose, points=points, wMc=np.eye(4),
                       previous_control=np.zeros(6), visible=keep.copy())


def _reduced(scenario: mpcvs.Scenario, keep: np.ndarray) -> mpcvs.Scenario:
    return scenario.with_changes(target_points=scenario.target_points[keep])


def _restricted(observation: Observation, keep: np.ndarray) -> Observation:
    return replace(observation, pixels=observation.pixels[keep], depths=observation.depths[keep],
                   points=observation.points[keep], visible=np.ones(int(keep.sum()), bool))


@pytest.mark.parametrize("spec", LAWS)
def test_one_point_lost_the_law_is_the_law_on_the_visible_points(spec: str) -> None:
    scenario = _scenario(EIGHT)
    keep = np.ones(scenario.n_points, bool)
    keep[HIDDEN] = False
    law, alone = make_controller(spec), make_controller(spec)
    law.reset(scenario.servo_task(scenario.camera))
    small = _reduced(scenario, keep)
    alone.reset(small.servo_task(small.camera))
    observation = _view(scenario, keep)
    command, expected = law.step(observation), alone.step(_restricted(observation, keep))
    assert command.status == expected.status == Status.OK, command.message
    assert "1 of 8 points not visible" in command.message
    assert np.isfinite(command.control).all() and np.abs(command.control).max() > 1e-6
    np.testing.assert_allclose(command.control, expected.control, rtol=1e-7, atol=1e-10)


@pytest.mark.parametrize("spec", LAWS)
def test_too_few_points_give_a_status_and_a_finite_command(spec: str) -> None:
    """Two points visible (four rows: no law on the twist is determined, no homography): status
    insufficient_features; a zero command, except the proportional laws' documented minimum-norm
    twist (mpcvs/laws/proportional.py); none visible: zero for every law. The pose is NaN, as the
    PnP estimator gives it for fewer than four points."""
    scenario = _scenario(EIGHT)
    law = make_controller(spec)
    law.reset(scenario.servo_task(scenario.camera))
    for count in (2, 0):
        keep = np.zeros(scenario.n_points, bool)
        keep[:count] = True
        observation = replace(_view(scenario, keep), cMo=np.full((4, 4), np.nan))  # PnP's answer to < 4 points
        command = law.step(observation)
        assert command.status == Status.INSUFFICIENT_FEATURES, (count, command.status, command.message)
        assert command.control.shape == (6,) and np.isfinite(command.control).all()
        if count == 0 or spec not in ("ibvs-current", "pbvs", "switched", "2.5d"):
            assert not command.control.any(), command.message


def test_the_pbvs_of_switched_and_pbvs_see_no_lost_row() -> None:
    """PBVS reads the pose only (PnP of the visible points): a lost point leaves its six rows."""
    scenario = _scenario(EIGHT)
    keep = np.ones(8, bool)
    keep[HIDDEN] = False
    law = make_controller("pbvs")
    law.reset(scenario.servo_task(scenario.camera))
    assert "6 of 6 rows used" in law.step(_view(scenario, keep)).message


@pytest.mark.parametrize("spec", ["adaptive-vanishing", "robust-quaternion-vp"])
def test_the_vanishing_point_laws_need_every_point_of_their_lines(spec: str) -> None:
    scenario = _scenario("vanishing-box")
    law = make_controller(spec)
    law.reset(scenario.servo_task(scenario.camera))
    keep = np.ones(scenario.n_points, bool)
    full = law.step(_view(scenario, keep, scenario.initial_pose))
    assert full.status == Status.OK and full.control.any()
    keep[6] = False
    command = law.step(_view(scenario, keep, scenario.initial_pose))
    assert command.status == Status.INSUFFICIENT_FEATURES and not command.control.any()
    assert "estimates held" in command.message


def test_the_jacobian_estimate_is_held_while_a_point_is_lost() -> None:
    """Broyden's estimate moves only on the secant of two images with every point visible."""
    scenario = _scenario(EIGHT)
    law = make_controller("jacobian-broyden")
    law.reset(scenario.servo_task(scenario.camera))
    keep = np.ones(8, bool)
    law.step(_view(scenario, keep))
    before = law.interaction.copy()
    keep[HIDDEN] = False
    moved = _view(scenario, keep)
    moved = replace(moved, pixels=moved.pixels + 3.0, previous_control=np.full(6, 0.1))
    law.step(moved)
    np.testing.assert_array_equal(law.interaction, before)


def test_the_joint_space_law_on_the_visible_rows_of_the_panda() -> None:
    """ibvs-current on the Panda eye-in-hand is seed 002's joint-space law: one point hidden, the
    command is -lambda (L_v J)^+ e_v (NumPy, the rows of the three visible points, J the rig's
    Jacobian) saturated; two hidden: insufficient_features and a zero command."""
    scenario = _scenario("panda-eye-in-hand-joint-limit")
    task = scenario.servo_task(scenario.camera)
    law = make_controller("ibvs-current")
    law.reset(task)
    x = np.asarray(scenario.start_state(), float)
    keep = np.array([True, True, False, True])
    observation = replace(_view(scenario, keep, scenario.initial_pose), joints=x, previous_control=np.zeros(7))
    command = law.step(observation)
    cam = task.camera
    m, md = cam.to_normalized(observation.pixels[keep]), cam.to_normalized(task.desired_pixels[keep])
    from mpcvs.features.points import point_interaction_matrix

    j_s = point_interaction_matrix(m[:, 0], m[:, 1], observation.depths[keep]) @ task.rig.camera_jacobian(x)
    error = (m - md).reshape(-1)
    qdot = -0.5 * np.linalg.pinv(j_s) @ error
    qdot = qdot / max(1.0, float(np.max(np.abs(qdot) / task.control.bound)))
    assert command.status == Status.OK and "6 of 8 rows used" in command.message
    np.testing.assert_allclose(command.control, qdot, rtol=1e-8, atol=1e-12)
    keep[0] = False
    command = law.step(replace(observation, visible=keep.copy(),
                               pixels=np.where(keep[:, None], observation.pixels, np.nan)))
    assert command.status == Status.INSUFFICIENT_FEATURES and not command.control.any()
    assert command.control.shape == (7,)


def _loop(scenario: mpcvs.Scenario, spec: str, hide: tuple[int, int], steps: int) -> tuple[list, np.ndarray]:
    """``steps`` periods of ``scenario`` with ``spec``, point HIDDEN reported not visible over the
    steps ``hide``: the servo's outputs and the true image error (px, largest) of every step."""
    sensor = CameraSensor(scenario.camera, scenario.target_points, scenario.desired_pixels(), 0.0,
                          scenario.simulation.camera_plane, np.random.default_rng(0))
    plant = scenario.plant()
    servo = scenario_servo(scenario, make_controller(spec), truth=sensor)
    applied, dt, outputs, errors = np.zeros(servo.task.control.dimension), scenario.simulation.dt, [], []
    for k in range(steps):
        wMc = plant.camera_pose()
        sensor.observe(wMc, plant.target_pose())
        errors.append(float(np.abs(sensor.pixels - scenario.desired_pixels()).max()))
        visible = sensor.visible.copy()
        if hide[0] <= k < hide[1]:
            visible[HIDDEN] = False
        pixels = np.where(visible[:, None], sensor.measured, np.nan)
        out = servo.step(Measurement(k * dt, pixels, visible, wMc=wMc, joints=plant.joints(),
                                     applied_control=applied))
        outputs.append(out)
        applied, _, _ = plant.apply(out.control, applied, dt)
    return outputs, np.array(errors)


@pytest.mark.parametrize("spec", ("partitioned", "ibvs-potential", "jacobian-broyden", "adaptive-ibvs",
                                  "robust-quaternion", "2.5d", "switched"))
def test_a_point_lost_for_a_while_the_loop_goes_on(spec: str) -> None:
    """The eight-point target of pbvs-lost-and-regained from an easy start near the goal, point 5
    reported lost for 40 periods from the 10th: every command is finite, the steps without it servo
    (status ok), and the image error falls below a tenth of its start by the end."""
    scenario = _scenario(EIGHT)
    start = scenario.desired_pose @ pose([0.05, -0.03, 0.1], rpy_deg=[5, -5, 25])
    outputs, errors = _loop(scenario.with_changes(initial_pose=start), spec, (10, 50), 400)
    assert all(np.isfinite(out.control).all() for out in outputs)
    lost = {(out.status, out.command.message.split(";")[0]) for out in outputs[10:50]}
    assert {status for status, _ in lost} == {Status.OK}, lost
    assert errors[60] < errors[10] and errors[-1] < 0.1 * errors[0], errors[[0, 10, 50, -1]]


@pytest.mark.parametrize("spec", ("partitioned", "switched", "ibvs-potential"))
def test_pbvs_lost_and_regained_does_not_end_early(spec: str) -> None:
    """problems/pbvs-lost-and-regained.toml (stop_on_lost = false) with laws that used to stop on a
    lost point: the run is not cut short by a loss and no command is non-finite."""
    run = mpcvs.simulate(_scenario(EIGHT), make_controller(spec))
    assert run.meta["outcome"] != "left_image" and np.isfinite(run.control).all(), run.meta["message"]
