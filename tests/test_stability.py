"""Local stability at the goal (python-control) against closed forms and simulated runs."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import mpcvs
from mpcvs.analysis import closed_loop_at_goal, local_stability
from mpcvs.features import point_interaction_matrix
from mpcvs.geometry import pose_inverse, se3_exp


def goal_interaction(scenario):
    points = mpcvs.geometry.transform_points(scenario.desired_pose, scenario.target_points)
    return point_interaction_matrix(points[:, 0] / points[:, 2], points[:, 1] / points[:, 2], points[:, 2])


def near_goal(camera, **noise):
    goal = mpcvs.pose([0, 0, 0.5])
    start = pose_inverse(se3_exp(np.array([0.01, -0.008, 0.015, 0.02, -0.015, 0.03]))) @ goal
    return mpcvs.Scenario(name="near-goal", camera=camera, target_points=mpcvs.square_target(0.2),
                          initial_pose=start, desired_pose=goal, noise=mpcvs.Noise(**noise),
                          simulation=mpcvs.SimulationSettings(dt=0.05, duration=12.0, tolerance_px=1e-6))


def test_exact_interaction_matrix_gives_poles_at_one_minus_gain_dt(seed002_camera):
    l = goal_interaction(near_goal(seed002_camera))
    report = closed_loop_at_goal(l, l, gain=0.5, dt=0.05)
    np.testing.assert_allclose(report.poles, np.full(6, 1 - 0.025), rtol=0, atol=1e-12)
    assert report.stable and np.isclose(report.rate, -np.log(0.975) / 0.05)
    twice = closed_loop_at_goal(l, 2 * l, gain=0.5, dt=0.05)  # L_hat = 2 L halves the gain
    np.testing.assert_allclose(twice.poles, np.full(6, 1 - 0.0125), rtol=0, atol=1e-12)
    unstable = closed_loop_at_goal(l, l, gain=50.0, dt=0.05)
    assert not unstable.stable and np.isclose(np.abs(unstable.poles).max(), 1.5)


def test_predicted_decay_rate_matches_the_simulation_with_calibration_errors(seed002_camera):
    """The simulated error decays at a rate within the band of the predicted poles' rates (which
    mode dominates over 12 s depends on the initial error), and the slowest predicted rate is what
    a calibration error changes."""
    for seed in range(3):
        sc = near_goal(seed002_camera, focal_error=0.1, principal_point_error=10.0, seed=seed)
        report = local_stability(sc)
        assert report.stable
        rates = -np.log(np.abs(report.poles)) / sc.simulation.dt
        assert report.rate == pytest.approx(rates.min(), rel=1e-12)
        run = mpcvs.simulate(sc, mpcvs.IBVS())
        norms = np.linalg.norm(run.error, axis=1)
        late = slice(len(run) // 2, len(run) - 1)
        measured = -np.polyfit(run.time[late], np.log(norms[late]), 1)[0]
        assert 0.95 * rates.min() < measured < 1.05 * rates.max(), (seed, measured, rates)
    assert local_stability(near_goal(seed002_camera)).rate == pytest.approx(-np.log(1 - 0.5 * 0.05) / 0.05, rel=1e-9)


def test_coarse_depth_estimates_are_predicted_to_destabilize_the_goal(seed002_camera):
    """30 % random depth errors: a pole leaves the unit circle and the run stalls away from the goal
    (the error first falls, then grows back to a plateau where L_hat^+ e = 0 with e != 0)."""
    sc = near_goal(seed002_camera, depth_error=0.3, seed=3)
    report = local_stability(sc)
    assert not report.stable and report.rate < 0
    run = mpcvs.simulate(sc, mpcvs.IBVS(), duration=40.0, stall_detection=False)
    norms = np.linalg.norm(run.error, axis=1)
    assert not run.converged and norms[-1] > 2 * norms.min()
    # With the default stall detection the same run ends early, reported as a stall, not as ok.
    assert mpcvs.simulate(sc, mpcvs.IBVS(), duration=40.0).meta["outcome"] == "stalled"
    assert local_stability(near_goal(seed002_camera, depth_error=0.05, seed=3)).stable


def test_too_large_a_gain_is_predicted_unstable_and_diverges(seed002_camera):
    sc = near_goal(seed002_camera)
    assert not local_stability(sc, gain=45.0).stable and local_stability(sc, gain=35.0).stable
    run = mpcvs.simulate(sc.with_changes(simulation=replace(sc.simulation, stop_on_lost=True)), mpcvs.IBVS(gain=45.0),
                         duration=2.0)
    assert run.outcome == "left_image" and run.pixel_error.max() > 5 * run.pixel_error[0]
