"""mpcvs.Servo: replaying a recorded run to the same commands bit for bit, the deadline reported
and never silent, ServoTask.from_goal without a scenario, and needs() exact for every registered
controller (an observation whose undeclared fields are NaN gives the same command)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mpcvs
from mpcvs import Measurement, ServoTask, Status
from mpcvs.errors import ConfigurationError
from mpcvs.geometry import transform_points
from mpcvs.registry import CONTROLLERS, make_controller
from mpcvs.sim.harness import scenario_servo
from mpcvs.sim.replay import RecordedTruth, replay
from mpcvs.world.sensor import CameraSensor


@pytest.fixture(scope="module")
def noisy(problems_dir):
    sc = mpcvs.load_scenario(problems_dir / "seed002-four-points.toml")
    return sc.with_changes(noise=mpcvs.Noise(pixel_std=0.3, seed=11),
                           simulation=mpcvs.SimulationSettings(dt=sc.simulation.dt, duration=1.5))


@pytest.mark.parametrize("spec", ["ibvs-current", "qp-mpc", "nmpc-rti"])
def test_replay_reproduces_the_recorded_commands_bit_for_bit(noisy, spec):
    run = mpcvs.simulate(noisy, make_controller(spec))
    steps = len(run) - 1
    assert steps > 10 and np.isnan(run.measured).any() == (~run.visible).any()
    truth = RecordedTruth(run)
    commands = replay(run, scenario_servo(noisy, make_controller(spec), truth=truth), truth)
    assert len(commands) == steps
    replayed = np.array([c.control for c in commands])
    assert np.array_equal(replayed, run.control[:steps])  # bit for bit, not within a tolerance
    assert [c.status for c in commands] == list(run.status[:steps])
    assert [c.fallback for c in commands] == list(run.fallback[:steps])


@pytest.mark.parametrize("spec", ["ibvs-current", "qp-mpc"])
def test_a_step_past_its_deadline_applies_the_fallback_and_says_so(noisy, spec):
    run = mpcvs.simulate(noisy, make_controller(spec), duration=0.5, deadline=1e-9)
    steps = len(run) - 1
    assert set(run.status[:steps]) == {Status.DEADLINE}
    assert all(run.meta["step_messages"][str(k)].startswith("the step took") for k in range(min(steps, 10)))
    assert np.isfinite(run.control[:steps]).all()
    if spec == "ibvs-current":  # no fallback of its own: stop
        assert set(run.fallback[:steps]) == {"zero"} and not run.control[:steps].any()
    else:  # no plan was ever on time: the classical law, saturated
        assert set(run.fallback[:steps]) == {"classical"} and run.control[:steps].any()
    relaxed = mpcvs.simulate(noisy, make_controller(spec), duration=0.5, deadline=10.0)
    assert Status.DEADLINE not in set(relaxed.status)


def test_the_deadline_falls_back_on_the_previous_plan(noisy):
    sensor, plant = _world(noisy)
    servo = scenario_servo(noisy, make_controller("qp-mpc"), truth=sensor)
    first = servo.step(_measure(sensor, plant, 0.0))
    assert first.status == Status.OK
    servo.deadline = 1e-9
    late = servo.step(_measure(sensor, plant, noisy.simulation.dt, first.control))
    assert late.status == Status.DEADLINE and late.command.fallback == "previous_plan"
    assert "over the deadline" in late.command.message and np.isfinite(late.control).all()


def _world(scenario):
    sensor = CameraSensor(scenario.camera, scenario.target_points, scenario.desired_pixels(), 0.0,
                          scenario.simulation.camera_plane, np.random.default_rng(0))
    return sensor, scenario.plant()


def _measure(sensor, plant, t, applied=None):
    wMc = plant.camera_pose()
    sensor.observe(wMc, plant.target_pose())
    return Measurement(t, sensor.measured, sensor.visible, wMc=wMc, joints=plant.joints(),
                       applied_control=applied)


def test_from_goal_by_pose_or_by_image_gives_one_task(seed002_camera):
    target = mpcvs.square_target(0.2)
    cdMo = mpcvs.pose([0.01, -0.02, 0.6], rpy_deg=[5, -3, 10])
    by_pose = ServoTask.from_goal(seed002_camera, target, desired_pose=cdMo, dt=0.05)
    seen = transform_points(cdMo, target)
    by_image = ServoTask.from_goal(seed002_camera, target, desired_pixels=seed002_camera.project(seen),
                                   desired_depths=seen[:, 2], dt=0.05)
    assert np.allclose(by_image.cdMo, cdMo, atol=1e-12)
    assert np.allclose(by_image.desired_pixels, by_pose.desired_pixels, atol=1e-9)
    assert np.allclose(by_pose.desired_depths, seen[:, 2])
    with pytest.raises(ConfigurationError, match="desired_pose"):
        ServoTask.from_goal(seed002_camera, target, dt=0.05)
    with pytest.raises(ConfigurationError, match="not a rigid view"):
        ServoTask.from_goal(seed002_camera, target, desired_pixels=seed002_camera.project(seen),
                            desired_depths=seen[:, 2] * [1, 1, 1, 1.3], dt=0.05)
    with pytest.raises(ConfigurationError, match="dt"):
        ServoTask.from_goal(seed002_camera, target, desired_pose=cdMo, dt=0.0)


def test_a_measurement_names_its_bad_field():
    with pytest.raises(ConfigurationError, match="measurement.time"):
        Measurement(float("nan"), np.zeros((4, 2)))
    with pytest.raises(ConfigurationError, match="measurement.visible"):
        Measurement(0.0, np.full((4, 2), np.nan), visible=np.ones(4, bool))
    with pytest.raises(ConfigurationError, match="measurement.wMc"):
        Measurement(0.0, np.zeros((4, 2)), wMc=np.eye(3))
    m = Measurement(0.0, [[1.0, 2.0], [np.nan, 3.0], [4.0, 5.0]])
    assert m.visible.tolist() == [True, False, True] and m.confidence.tolist() == [1.0, 0.0, 1.0]
    assert np.isnan(m.pixels[1]).all()


# -- needs() is exact --------------------------------------------------------------------------
SCENARIOS = ("seed002-four-points", "panda-eye-in-hand-joint-limit", "stereo-square", "vanishing-box")


def _scenario_for(spec, problems_dir):
    """The first scenario of SCENARIOS the controller accepts."""
    for name in SCENARIOS:
        sc = mpcvs.load_scenario(problems_dir / f"{name}.toml")
        sc = sc.with_changes(noise=mpcvs.Noise(pixel_std=0.2, seed=5))
        try:
            servo = scenario_servo(sc, make_controller(spec))
        except ConfigurationError:
            continue
        return sc, servo
    raise AssertionError(f"no scenario of {SCENARIOS} accepts {spec}")


@pytest.mark.parametrize("spec", sorted(CONTROLLERS))
def test_what_a_controller_reads_is_exactly_what_it_declares(spec, problems_dir):
    """The servo gives the controller only what it declares (the rest NaN); a twin controller given
    every field at its true value must command the same, bit for bit, step after step."""
    scenario, servo = _scenario_for(spec, problems_dir)
    twin = make_controller(spec)
    twin.reset(servo.task)
    sensor, plant = _world(scenario)
    servo.depth.bind(sensor) if hasattr(servo.depth, "bind") else None
    servo.pose.bind(sensor) if hasattr(servo.pose, "bind") else None
    applied, dt = np.zeros(servo.task.control.dimension), scenario.simulation.dt
    for k in range(4):
        m = _measure(sensor, plant, k * dt, applied)
        out = servo.step(m)
        seen = out.observation
        full = dataclasses.replace(
            seen, depths=sensor.depths.copy() if "depth" not in servo.needs else seen.depths,
            cMo=sensor.cMo.copy() if "pose" not in servo.needs else seen.cMo,
            points=sensor.points.copy() if "points" not in servo.needs else seen.points,
            wMc=m.wMc.copy(), previous_control=applied.copy(), joints=m.joints)
        for name, need in (("depths", "depth"), ("cMo", "pose"), ("points", "points"), ("wMc", "wMc"),
                           ("previous_control", "previous_control")):
            if need not in servo.needs:
                assert np.isnan(getattr(seen, name)).all(), name
        expected = twin.step(full)
        assert np.array_equal(out.control, expected.control), (k, out.command.message)
        assert out.status == expected.status
        applied, _, _ = plant.apply(out.control, applied, dt)
