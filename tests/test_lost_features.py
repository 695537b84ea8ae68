"""Lost and regained features (issue 18 item 3): the classical laws servo on the visible rows, the
predictive controllers predict the lost points, no controller returns a non-finite command while
features are missing, and a point that leaves the image and comes back does not end the run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mpcvs
from mpcvs import Measurement, Observation, Status
from mpcvs.errors import ConfigurationError
from mpcvs.features.points import point_interaction_matrix
from mpcvs.registry import CONTROLLERS, make_controller
from mpcvs.sim.harness import scenario_servo
from mpcvs.world.sensor import CameraSensor

SCENARIOS = ("seed002-four-points", "panda-eye-in-hand-joint-limit", "stereo-square", "vanishing-box")


def _world(scenario):
    sensor = CameraSensor(scenario.camera, scenario.target_points, scenario.desired_pixels(), 0.0,
                          scenario.simulation.camera_plane, np.random.default_rng(0))
    return sensor, scenario.plant()


def _servo_for(spec, problems_dir):
    for name in SCENARIOS:
        sc = mpcvs.load_scenario(problems_dir / f"{name}.toml")
        sensor, plant = _world(sc)
        try:
            return sc, sensor, plant, scenario_servo(sc, make_controller(spec), truth=sensor)
        except ConfigurationError:
            continue
    raise AssertionError(f"no scenario of {SCENARIOS} accepts {spec}")


@pytest.mark.parametrize("spec", sorted(CONTROLLERS))
def test_no_controller_commands_non_finite_with_features_missing(spec, problems_dir):
    """Random visibility masks (fixed seed), from all visible to none, on every registered
    controller: the command is finite and of the control's size, its status one of Status.ALL."""
    scenario, sensor, plant, servo = _servo_for(spec, problems_dir)
    rng = np.random.default_rng(2024)
    applied, dt = np.zeros(servo.task.control.dimension), scenario.simulation.dt
    for k in range(8):
        wMc = plant.camera_pose()
        sensor.observe(wMc, plant.target_pose())
        visible = rng.random(scenario.n_points) < (1.0 if k < 2 else 0.6)  # first a plan, then losses
        if k == 6:
            visible[:] = False
        pixels = sensor.measured.copy()
        pixels[~visible] = np.nan
        out = servo.step(Measurement(k * dt, pixels, visible, wMc=wMc, joints=plant.joints(), applied_control=applied))
        assert out.control.shape == applied.shape and np.isfinite(out.control).all(), (k, out.command.message)
        assert out.status in Status.ALL and out.status != Status.NON_FINITE
        applied, _, _ = plant.apply(out.control, applied, dt)


def test_ibvs_servoes_on_the_visible_rows(problems_dir):
    """One point hidden: the twist is -lambda (L_v)^+ e_v on the six rows of the three visible
    points, computed here from the closed-form point interaction matrix."""
    sc = mpcvs.load_scenario(problems_dir / "seed002-four-points.toml")
    sensor, plant = _world(sc)
    servo = scenario_servo(sc, make_controller("ibvs-current"), truth=sensor)
    sensor.observe(plant.camera_pose(), plant.target_pose())
    visible = np.array([True, False, True, True])
    pixels = np.where(visible[:, None], sensor.measured, np.nan)
    out = servo.step(Measurement(0.0, pixels, visible))
    cam = servo.task.camera
    m, md = cam.to_normalized(pixels[visible]), cam.to_normalized(servo.task.desired_pixels[visible])
    L = point_interaction_matrix(m[:, 0], m[:, 1], sensor.depths[visible])
    expected = -0.5 * np.linalg.pinv(L) @ (m - md).reshape(-1)
    assert out.status == Status.OK and "1 of 4 points not visible, 6 of 8 rows used" in out.command.message
    assert np.allclose(out.control, expected, rtol=1e-9, atol=1e-12)
    visible[2] = False  # two points: four rows, the twist is not determined
    out = servo.step(Measurement(0.05, np.where(visible[:, None], sensor.measured, np.nan), visible))
    assert out.status == Status.INSUFFICIENT_FEATURES and np.isfinite(out.control).all() and out.control.any()
    out = servo.step(Measurement(0.1, np.full((4, 2), np.nan), np.zeros(4, bool)))
    assert out.status == Status.INSUFFICIENT_FEATURES and not out.control.any()


def test_nmpc_predicts_a_lost_point_where_it_is(problems_dir):
    """The global model's prediction of a hidden point, from the last observation and the control
    applied since, is the true projection (exact kinematics, no noise) to 1e-6 px, frame after
    frame; the plan goes on (no fallback)."""
    sc = mpcvs.load_scenario(problems_dir / "seed002-four-points.toml")
    sensor, plant = _world(sc)
    servo = scenario_servo(sc, make_controller("nmpc-rti"), truth=sensor)
    controller, applied, dt, cam = servo.controller, np.zeros(6), sc.simulation.dt, servo.task.camera
    for k in range(7):
        wMc = plant.camera_pose()
        sensor.observe(wMc, plant.target_pose())
        visible = np.array([True, k < 3, True, True])
        pixels = np.where(visible[:, None], sensor.measured, np.nan)
        if k >= 3:
            depths = sensor.depths.copy()
            probe = Observation(time=k * dt, pixels=pixels, depths=depths, cMo=np.full((4, 4), np.nan),
                                points=cam.back_project(pixels, depths), wMc=wMc, previous_control=applied,
                                visible=visible)
            filled, note = controller.predict_lost(probe)
            assert note == "1 point(s) not visible, predicted from the previous plan"
            assert np.abs(filled.pixels[1] - sensor.pixels[1]).max() < 1e-6
            assert abs(filled.depths[1] - sensor.depths[1]) < 1e-9
        out = servo.step(Measurement(k * dt, pixels, visible, wMc=wMc, applied_control=applied))
        assert out.status == Status.OK and out.command.fallback == "", out.command.message
        applied, _, _ = plant.apply(out.control, applied, dt)


@pytest.mark.parametrize("spec", ["pbvs", "ibvs-current"])
def test_a_point_that_leaves_and_comes_back_does_not_end_the_run(spec, problems_dir):
    """pbvs-lost-and-regained: PBVS lets a point leave the image for a while; with stop_on_lost =
    false the run goes on, on the pose from the visible points, and converges; with true it ends
    as left_image (today's behaviour). IBVS keeps every point in view on the same problem."""
    sc = mpcvs.load_scenario(problems_dir / "pbvs-lost-and-regained.toml")
    assert sc.simulation.stop_on_lost is False
    run = mpcvs.simulate(sc, make_controller(spec))
    assert run.meta["outcome"] == "converged"
    lost = (~run.visible).any(axis=1)
    if spec == "pbvs":
        assert 5 <= lost.sum() and lost[-1] == False and lost.argmax() > 0  # lost, then regained
        assert set(run.status[lost]) == {Status.OK}
        assert all("not visible" in run.meta["step_messages"][str(k)] for k in np.flatnonzero(lost)[:5])
        stop = sc.with_changes(simulation=dataclasses.replace(sc.simulation, stop_on_lost=True))
        assert mpcvs.simulate(stop, make_controller(spec)).meta["outcome"] == "left_image"
    else:
        assert not lost.any()
