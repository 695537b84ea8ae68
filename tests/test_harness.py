"""The simulation harness: exact plant integration, every outcome, reproducible noise with the
right statistics, calibration error, and the recorded condition number."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import mpcvs
from mpcvs import IBVS, Noise
from mpcvs.controller import Command, Controller
from mpcvs.geometry import pose_inverse, se3_exp, transform_points
from mpcvs.sim import OUTCOMES


class ConstantTwist(Controller):
    """Applies the same twist at every step and records what it was given."""

    name = "constant"

    def __init__(self, twist=(0, 0, 0, 0, 0, 0)):
        self.twist = np.asarray(twist, dtype=float)
        self.observations = []
        self.task = None

    def reset(self, task):
        self.task = task
        self.observations = []

    def step(self, observation):
        self.observations.append((observation.time, observation.pixels.copy(), observation.depths.copy(),
                                  observation.points.copy()))
        return Command(control=self.twist.copy())


class Raising(ConstantTwist):
    name = "raising"

    def step(self, observation):
        if observation.time > 0.12:
            raise ValueError("broken controller")
        return super().step(observation)


class RecordingIBVS(IBVS):
    """IBVS that keeps a copy of the interaction matrix of every step."""

    def reset(self, task):
        super().reset(task)
        self.matrices = []

    def step(self, observation):
        command = super().step(observation)
        self.matrices.append(np.array(command.interaction, copy=True))
        return command


def hat(twist):
    m = np.zeros((4, 4))
    v, w = twist[:3], twist[3:]
    m[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    m[:3, 3] = v
    return m


# --------------------------------------------------------------------------- plant

def test_plant_integrates_a_constant_twist_exactly(square_scenario):
    xi = np.array([0.01, -0.02, 0.005, 0.02, -0.01, 0.03])
    dt = 0.05
    scenario = square_scenario(initial=((0.02, -0.01, 0.6), (2, -1, 5)), dt=dt, duration=5.0, tolerance_px=1e-9)
    run = mpcvs.simulate(scenario, ConstantTwist(xi), stall_detection=False)
    assert run.outcome == "time_limit" and len(run) == 101
    wMc0 = pose_inverse(scenario.initial_pose)
    for k in range(len(run)):
        np.testing.assert_allclose(run.wMc[k], wMc0 @ se3_exp(xi * k * dt), atol=1e-12, rtol=0)
        np.testing.assert_allclose(run.wMc[k], wMc0 @ scipy.linalg.expm(hat(xi * k * dt)), atol=1e-12, rtol=0)
    np.testing.assert_allclose(run.twist[:-1], np.tile(xi, (100, 1)), rtol=0, atol=0)
    np.testing.assert_array_equal(run.twist[-1], np.zeros(6))
    np.testing.assert_allclose(run.time, np.arange(101) * dt, rtol=0, atol=1e-12)
    # the recorded image is the projection of the target from the recorded pose
    for k in (0, 50, 100):
        points = transform_points(pose_inverse(run.wMc[k]), scenario.target_points)
        np.testing.assert_allclose(run.pixels[k], scenario.camera.project(points), rtol=0, atol=1e-9)
        np.testing.assert_allclose(run.depths[k], points[:, 2], rtol=0, atol=1e-12)


def test_recorded_error_is_the_normalized_feature_error(square_scenario):
    scenario = square_scenario(duration=1.0, tolerance_px=1e-9)
    run = mpcvs.simulate(scenario, ConstantTwist([0.01, 0, 0, 0, 0, 0.02]))
    desired = scenario.camera.to_normalized(scenario.desired_pixels())
    for k in (0, len(run) - 1):
        np.testing.assert_allclose(run.error[k], (scenario.camera.to_normalized(run.pixels[k]) - desired).ravel(),
                                   rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- outcomes

def test_outcome_camera_plane(square_scenario):
    scenario = square_scenario(duration=5.0, camera_plane=0.3)
    run = mpcvs.simulate(scenario, ConstantTwist([0, 0, 0.2, 0, 0, 0]))
    assert run.outcome == "camera_plane"
    assert run.depths[-1].min() <= 0.3 < run.depths[-2].min()
    assert "camera plane" in run.meta["message"]


def test_outcome_non_finite(square_scenario):
    run = mpcvs.simulate(square_scenario(), ConstantTwist([0, 0, np.nan, 0, 0, 0]))
    assert run.outcome == "non_finite"
    assert len(run) == 1
    assert np.isfinite(run.twist).all()
    assert "non-finite" in run.meta["message"]


def test_outcome_controller_error_is_returned_not_raised(square_scenario):
    run = mpcvs.simulate(square_scenario(), Raising())
    assert run.outcome == "controller_error"
    assert run.meta["message"] == "ValueError: broken controller"
    assert "ValueError" in run.meta["traceback"]
    assert len(run) == 4  # observations at t = 0, 0.05, 0.1 stepped; t = 0.15 raised
    assert run.meta["metrics"]["outcome"] == "controller_error"


def test_outcome_time_limit(square_scenario):
    run = mpcvs.simulate(square_scenario(duration=1.0, dt=0.05), ConstantTwist(), stall_detection=False)
    assert run.outcome == "time_limit"
    assert len(run) == 21 and run.time[-1] == pytest.approx(1.0)
    shorter = mpcvs.simulate(square_scenario(duration=1.0, dt=0.05), ConstantTwist(), duration=0.5,
                             stall_detection=False)
    assert len(shorter) == 11 and shorter.outcome == "time_limit"


def test_outcome_left_image(square_scenario):
    run = mpcvs.simulate(square_scenario(duration=10.0, stop_on_lost=True), ConstantTwist([0.5, 0, 0, 0, 0, 0]))
    assert run.outcome == "left_image"
    border = mpcvs.PinholeCamera.from_physical(0.008, (102400, 102400), (512, 512), 1024, 1024).border_distance
    assert border(run.pixels[-1]).min() < 0 <= border(run.pixels[-2]).min()


def test_a_feature_leaving_the_image_does_not_end_the_run_by_default(square_scenario):
    """stop_on_lost defaults to false: the camera drifting sideways loses the points one after the
    other, the run goes on to its time limit, the points out of the image recorded not visible and
    their measured pixels NaN, the others still measured."""
    run = mpcvs.simulate(square_scenario(duration=3.0), ConstantTwist([0.5, 0, 0, 0, 0, 0]))
    assert run.outcome == "time_limit" and len(run) == 61
    border = mpcvs.PinholeCamera.from_physical(0.008, (102400, 102400), (512, 512), 1024, 1024).border_distance
    inside = np.array([border(p) >= 0 for p in run.pixels])
    assert (~inside).any() and inside[0].all()
    np.testing.assert_array_equal(run.visible.astype(bool), inside)
    assert np.isnan(run.measured[~inside]).all() and np.isfinite(run.measured[inside]).all()


def test_outcome_retreated(square_scenario):
    run = mpcvs.simulate(square_scenario(duration=10.0, max_depth=1.0), ConstantTwist([0, 0, -0.5, 0, 0, 0]))
    assert run.outcome == "retreated"
    assert run.depths[-1].max() > 1.0 >= run.depths[-2].max()


def test_outcome_converged_at_once_when_starting_at_the_goal(square_scenario):
    run = mpcvs.simulate(square_scenario(initial=((0, 0, 0.5), (0, 0, 0))), ConstantTwist([1, 0, 0, 0, 0, 0]))
    assert run.outcome == "converged" and len(run) == 1
    assert set(OUTCOMES) >= {"converged", "left_image", "camera_plane", "retreated", "non_finite",
                             "controller_error", "stalled", "unreachable", "time_limit"}


# --------------------------------------------------------------------------- noise and calibration error

def test_same_seed_gives_the_same_noisy_run_and_other_seeds_differ(square_scenario):
    def run(seed):
        noise = Noise(pixel_std=0.5, depth_error=0.05, seed=seed)
        return mpcvs.simulate(square_scenario(duration=3.0, noise=noise), IBVS())

    first, second, other = run(3), run(3), run(4)
    for name in ("wMc", "twist", "pixels", "error"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))
    assert np.abs(first.twist - other.twist).max() > 1e-4


def test_pixel_noise_has_the_scenario_standard_deviation(square_scenario):
    std = 0.7
    controller = ConstantTwist()
    run = mpcvs.simulate(square_scenario(duration=25.0, noise=Noise(pixel_std=std, seed=5)), controller,
                         stall_detection=False)
    measured = np.array([pixels for _, pixels, _, _ in controller.observations])
    residual = (measured - run.pixels[: len(measured)]).ravel()
    n = residual.size
    assert n == 4000
    # std of a 4000-sample estimate is ~std / sqrt(2n) = 1.1 %: allow 5 %
    assert residual.std() == pytest.approx(std, rel=0.05)
    assert abs(residual.mean()) < 4 * std / np.sqrt(n)
    # a fresh draw at every step: consecutive residuals are uncorrelated
    per_step = (measured - run.pixels[: len(measured)]).reshape(len(measured), -1)
    correlation = np.corrcoef(per_step[:-1].ravel(), per_step[1:].ravel())[0, 1]
    assert abs(correlation) < 0.1


def test_pixel_noise_is_the_pixel_streams_draws_one_per_step(square_scenario):
    std, seed = 0.4, 9
    controller = ConstantTwist([0.01, 0, 0, 0, 0, 0.01])
    run = mpcvs.simulate(square_scenario(duration=1.0, noise=Noise(pixel_std=std, seed=seed)), controller)
    measured = np.array([pixels for _, pixels, _, _ in controller.observations])
    stream = Noise(pixel_std=std, seed=seed).streams()["pixel"]  # an independent copy of the stream
    draws = np.array([std * stream.standard_normal((4, 2)) for _ in range(len(measured))])
    np.testing.assert_allclose(measured, run.pixels[: len(measured)] + draws, rtol=0, atol=1e-12)


def test_no_noise_means_exact_measurements(square_scenario):
    controller = ConstantTwist([0.01, 0, 0, 0, 0, 0])
    run = mpcvs.simulate(square_scenario(duration=0.5), controller)
    for k, (_, pixels, depths, _) in enumerate(controller.observations):
        np.testing.assert_array_equal(pixels, run.pixels[k])
        np.testing.assert_allclose(depths, run.depths[k], rtol=0, atol=1e-15)


def test_depth_error_multiplies_each_depth_by_a_factor_drawn_once(square_scenario):
    controller = ConstantTwist([0, 0, 0.01, 0, 0, 0])
    run = mpcvs.simulate(square_scenario(duration=1.0, noise=Noise(depth_error=0.2, seed=9)), controller)
    expected = np.maximum(1.0 + 0.2 * Noise(seed=9).streams()["depth"].standard_normal(4), 0.1)
    for k, (_, _, depths, _) in enumerate(controller.observations):
        np.testing.assert_allclose(depths / run.depths[k], expected, rtol=1e-12)
    # the desired depths the controller is given carry the same factors
    desired = transform_points(np.asarray(run.meta["desired_pose"]), np.asarray(run.meta["target_points"]))[:, 2]
    np.testing.assert_allclose(controller.task.desired_depths, desired * expected, rtol=1e-12)


def test_focal_error_changes_the_controller_camera_and_ibvs_still_converges(square_scenario):
    scenario = square_scenario(initial=((0.05, -0.04, 0.7), (5, -5, 30)), duration=30.0,
                               noise=Noise(focal_error=0.03, seed=2))
    run = mpcvs.simulate(scenario, IBVS())
    true = scenario.camera.intrinsics
    controller_camera = run.meta["controller_camera"]
    streams = Noise(seed=2).streams()
    expected = scenario.camera.perturbed(streams["focal"], streams["principal_point"], 0.03, 0.0)
    np.testing.assert_allclose(controller_camera, expected.intrinsics, rtol=1e-15)
    assert abs(controller_camera[0] - true[0]) > 1.0 and abs(controller_camera[1] - true[1]) > 1.0
    assert run.converged


def test_observation_points_are_back_projected_with_the_controller_camera(square_scenario):
    controller = ConstantTwist([0.01, 0, 0, 0, 0, 0.02])
    scenario = square_scenario(duration=0.5, noise=Noise(focal_error=0.05, principal_point_error=4.0,
                                                          pixel_std=0.3, depth_error=0.1, seed=12))
    mpcvs.simulate(scenario, controller)
    camera = controller.task.camera
    assert camera != scenario.camera
    for _, pixels, depths, points in controller.observations:
        np.testing.assert_allclose(points, camera.back_project(pixels, depths), rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- recorded condition number

def test_cond_column_is_the_condition_number_of_the_reported_interaction_matrix(square_scenario):
    law = RecordingIBVS(interaction="current")
    run = mpcvs.simulate(square_scenario(initial=((0.05, -0.04, 0.7), (5, -5, 30)), duration=20.0), law)
    assert run.converged
    assert len(law.matrices) == len(run) - 1
    expected = [np.linalg.cond(m) for m in law.matrices]
    np.testing.assert_allclose(run.cond[:-1], expected, rtol=1e-10)
    assert np.isnan(run.cond[-1])  # no command at the last observation
    assert len(set(np.round(expected, 6))) > 10  # it changes along the run


def test_conditioning_off_leaves_cond_nan_and_changes_nothing_else(square_scenario):
    scenario = square_scenario(initial=((0.05, -0.04, 0.7), (5, -5, 30)), duration=5.0, noise=Noise(pixel_std=0.2, seed=2))
    full, quick = mpcvs.simulate(scenario, IBVS()), mpcvs.simulate(scenario, IBVS(), conditioning=False)
    assert np.isfinite(full.cond[:-1]).all() and np.isnan(quick.cond).all()
    for name in ("wMc", "twist", "pixels", "error", "control", "status"):
        np.testing.assert_array_equal(getattr(full, name), getattr(quick, name))
    assert full.meta["metrics"] == {**quick.meta["metrics"], "compute_median_ms": full.meta["metrics"]["compute_median_ms"],
                                    "compute_p95_ms": full.meta["metrics"]["compute_p95_ms"]}


def test_cond_column_is_nan_for_a_controller_without_interaction_matrix(square_scenario):
    run = mpcvs.simulate(square_scenario(duration=0.5), ConstantTwist())
    assert np.isnan(run.cond).all()


def test_sensor_hides_points_whose_measured_pixel_is_outside_the_image(square_scenario):
    """Visibility from the noisy pixels: computed independently from the stream's draws."""
    from mpcvs.world.sensor import CameraSensor

    scenario = square_scenario()
    camera, std = scenario.camera, 30.0
    rng, reference = np.random.default_rng(4), np.random.default_rng(4)
    sensor = CameraSensor(camera, scenario.target_points, scenario.desired_pixels(), std, 1e-3, rng)
    wMo = np.eye(4)
    hidden = 0
    for k in range(200):  # poses that bring the square near the left border
        wMc = pose_inverse(scenario.initial_pose) @ se3_exp(np.array([0.004 * k, 0, 0, 0, 0, 0]))
        sensor.observe(wMc, wMo)
        true = camera.project(transform_points(pose_inverse(wMc) @ wMo, scenario.target_points))
        noisy = true + std * reference.standard_normal((4, 2))
        inside = ((noisy >= 0) & (noisy <= (camera.width, camera.height))).all(axis=1)
        inside &= ((true >= 0) & (true <= (camera.width, camera.height))).all(axis=1)
        np.testing.assert_array_equal(sensor.visible, inside)
        np.testing.assert_allclose(sensor.measured[inside], noisy[inside], rtol=0, atol=1e-9)
        assert np.isnan(sensor.measured[~inside]).all()
        hidden += int((~inside).sum())
    assert hidden > 20  # the case was exercised
