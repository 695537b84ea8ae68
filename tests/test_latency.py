"""Latency compensation (mpcvs.mpc.latency): the prediction of the delayed plant against the
simulated plant, and the closed loop with three frames of latency at 30 Hz (problems/latency-3-frames)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mpcvs.controller import Observation
from mpcvs.errors import ConfigurationError
from mpcvs.geometry import se3_exp, transform_points
from mpcvs.analysis.images import oscillation
from mpcvs.mpc.latency import LatencyCompensated, LatencyCompensator, delay_steps
from mpcvs.mpc.models import GlobalModel
from mpcvs.registry import make_controller
from mpcvs.sim.harness import simulate
from mpcvs.sim.loader import load_scenario
from mpcvs.world.timing import CameraTiming

SCENARIO = Path(__file__).resolve().parents[1] / "problems" / "latency-3-frames.toml"


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SCENARIO)


def recording(controller, compensator_of):
    """The controller, its step recording the compensator's observation (pixels, depths) per step."""
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    step = controller.step

    def recorded(observation):
        command = step(observation)
        predicted = compensator_of(controller).predicted
        seen.append((predicted.pixels.copy(), predicted.depths.copy()))
        return command

    controller.step = recorded
    return controller, seen


def test_the_task_declares_the_sensor_latency(scenario):
    task = scenario.servo_task(scenario.camera)
    assert task.latency == pytest.approx(0.1)
    assert delay_steps(task) == 3
    with pytest.raises(ConfigurationError, match="task.latency"):
        replace(task, latency=-0.1)


@pytest.mark.parametrize("spec, compensator_of", [
    ("nmpc-rti:gain=8", lambda c: c.latency_compensator),
    ("ibvs-current:gain=8,latency_compensation=true", lambda c: c.compensator),
])
def test_the_prediction_of_the_delayed_plant_is_the_plant(scenario, spec, compensator_of):
    """Without noise, with the true depths: at every step after the first measurement arrived,
    the compensated observation (the measurement of 3 periods ago propagated over the 3 commands
    applied since) is what the camera sees now, to 1e-9 px (and 1e-12 m in depth)."""
    controller, seen = recording(make_controller(spec), compensator_of)
    run = simulate(scenario, controller, stall_detection=False)
    assert run.meta["outcome"] == "converged"
    d = 3
    assert len(seen) > 6 * d
    for k in range(d, len(seen)):
        pixels, depths = seen[k]
        np.testing.assert_allclose(pixels, run.pixels[k], rtol=0, atol=1e-9, err_msg=f"step {k}")
        np.testing.assert_allclose(depths, run.depths[k], rtol=0, atol=1e-12, err_msg=f"step {k}")
    # the measurement itself is 3 periods old: far from the truth while the camera moves
    assert np.abs(run.measured[d + 1] - run.pixels[d + 1]).max() > 5.0


def test_three_frames_of_latency_compensated_nmpc_converges_where_ibvs_oscillates(scenario):
    """problems/latency-3-frames: at the same rate (gain 8, 30 Hz), IBVS on the delayed features
    overshoots -- its error changes sign again and again and rebounds by more than a fifth of its
    start -- and so does the NMPC without compensation; the compensated NMPC (the default on this
    scenario) converges with its error never rising, and so does IBVS given the same forward
    prediction."""
    runs = {spec: simulate(scenario, make_controller(spec), stall_detection=False)
            for spec in ("ibvs-current:gain=8", "nmpc-rti:gain=8", "nmpc-rti:gain=8,latency_compensation=false",
                         "ibvs-current:gain=8,latency_compensation=true")}
    start = runs["ibvs-current:gain=8"].pixel_error[0]
    for spec in ("ibvs-current:gain=8", "nmpc-rti:gain=8,latency_compensation=false"):
        changes, rebound = oscillation(runs[spec])
        assert changes >= 3 and rebound > 0.2 * start, (spec, changes, rebound)
    for spec in ("nmpc-rti:gain=8", "ibvs-current:gain=8,latency_compensation=true"):
        run = runs[spec]
        assert run.meta["outcome"] == "converged", spec
        changes, rebound = oscillation(run)
        assert changes <= 1 and rebound < 0.05, (spec, changes, rebound)  # one crossing: the rotation's path
    assert runs["nmpc-rti:gain=8"].meta["settings"]["latency_compensation"] is None  # on by default
    assert len(runs["nmpc-rti:gain=8"]) < len(runs["ibvs-current:gain=8"])


def test_on_an_arm_the_image_is_delayed_not_the_encoders():
    """The planar 2R arm of seed 002 with 2 frames of latency: the rollout starts from the joints
    read at the capture and the controller gets the current ones; its pixels are the plant's to
    1e-9 px."""
    scenario = load_scenario(SCENARIO.parent / "planar-2r-seed002.toml")
    timing = CameraTiming(frame_rate=1 / scenario.simulation.dt, latency_frames=2)
    scenario = replace(scenario, sensor=replace(scenario.sensor, timing=timing), simulation=replace(
        scenario.simulation, duration=2.0))
    controller = make_controller("nmpc-rti")
    joints: list[np.ndarray] = []
    step = controller.step

    def recorded(observation):
        command = step(observation)
        joints.append(np.array(observation.joints))
        return command

    controller.step = recorded
    controller, seen = recording(controller, lambda c: c.latency_compensator)
    run = simulate(scenario, controller, stall_detection=False)
    assert len(seen) > 20
    for k in range(2, len(seen)):
        np.testing.assert_allclose(seen[k][0], run.pixels[k], rtol=0, atol=1e-9, err_msg=f"step {k}")
        np.testing.assert_array_equal(joints[k], run.joints[k])


def test_rollout_against_the_se3_exponential(scenario):
    """The compensator's rollout of the global model: the points moved by the inverse of the
    camera motion exp(u_1 dt) ... exp(u_d dt) (numpy), projected with the intrinsics."""
    task = replace(scenario.servo_task(scenario.camera), latency=2 / 30)
    comp = LatencyCompensator(GlobalModel(rig=task.rig), task, delay_steps(task), backend="casadi")
    rng = np.random.default_rng(3)
    points = transform_points(scenario.initial_pose, scenario.target_points)
    pixels = task.camera.project(points)
    controls = [rng.normal(scale=0.2, size=6) for _ in range(2)]
    nan = np.full((4, 4), np.nan)
    wMc = np.eye(4)
    for u in controls:
        observation = Observation(time=0.0, pixels=pixels, depths=points[:, 2], cMo=nan, points=points, wMc=wMc,
                                  previous_control=u)
        out = comp.advance(observation)
    motion = se3_exp(controls[0] * task.dt) @ se3_exp(controls[1] * task.dt)  # c0 M c2
    moved = transform_points(np.linalg.inv(motion), points)
    np.testing.assert_allclose(out.points, moved, atol=1e-12)
    np.testing.assert_allclose(out.pixels, task.camera.project(moved), atol=1e-9)
    np.testing.assert_array_equal(out.wMc, wMc)  # the odometry is not delayed: the current reading
    np.testing.assert_allclose(out.previous_control, controls[1])
    assert out.visible.all()


def test_options_and_bad_values(scenario):
    assert make_controller("nmpc-rti:latency_compensation=false").latency_compensation is False
    wrapped = make_controller("ibvs-current:latency_compensation=true")
    assert isinstance(wrapped, LatencyCompensated) and wrapped.name == "ibvs-current:latency_compensation=true"
    assert not isinstance(make_controller("ibvs-current:latency_compensation=false"), LatencyCompensated)
    with pytest.raises(ConfigurationError, match="latency_compensation"):
        make_controller("ibvs-current:latency_compensation=2")
    off = make_controller("nmpc-rti:latency_compensation=false")
    off.reset(scenario.servo_task(scenario.camera))
    assert off.latency_compensator is None
    on = make_controller("nmpc-rti")
    on.reset(scenario.servo_task(scenario.camera))
    assert on.latency_compensator is not None and on.latency_compensator.delay == 3
    on.reset(replace(scenario.servo_task(scenario.camera), latency=0.0))
    assert on.latency_compensator is None  # nothing to compensate
