"""Depth from motion and numerical interaction matrices (issue 11, items 1-2): convergence to the
truth under exciting motion, the analytic L recovered by least squares, holding without excitation,
never NaN, and closed-loop runs through the harness and the registry."""

from __future__ import annotations

import numpy as np
import pytest

import mpcvs
from mpcvs.errors import ConfigurationError, GeometryError
from mpcvs.estimation import MotionDepth
from mpcvs.estimation.interaction import (BroydenEstimator, RlsEstimator, least_squares_interaction,
                                          least_squares_inverse)
from mpcvs.features.points import pixel_interaction_matrix, point_interaction_matrix
from mpcvs.geometry import pose_inverse, se3_exp, transform_points
from mpcvs.registry import make_controller
from mpcvs.sim.scenario import Estimation


@pytest.fixture(scope="module")
def scenario(problems_dir):
    return mpcvs.load_scenario(problems_dir / "square-general.toml")


def exciting_twist(k: int) -> np.ndarray:
    return np.array([0.05 * np.sin(0.3 * k), 0.04 * np.cos(0.2 * k), 0.02 * np.sin(0.1 * k),
                     0.1 * np.sin(0.25 * k), -0.1 * np.cos(0.15 * k), 0.2])


def drive(scenario, estimator, twists, dt=0.04, noise_std=0.0, seed=0):
    """Move the camera with ``twists`` (held over each period), feed the estimator; (estimates, truth)."""
    rng = np.random.default_rng(seed)
    cMo, previous = scenario.initial_pose.copy(), np.zeros(6)
    estimates, truth = [], []
    for twist in twists:
        points = transform_points(cMo, scenario.target_points)
        pixels = scenario.camera.project(points) + noise_std * rng.standard_normal((len(points), 2))
        estimator.observe(pixels, np.ones(len(points), bool), previous, dt)
        estimates.append(estimator.estimate(points[:, 2]).copy())
        truth.append(points[:, 2])
        cMo = pose_inverse(se3_exp(twist * dt)) @ cMo
        previous = twist
    return np.array(estimates), np.array(truth)


# ---- depth from motion ----------------------------------------------------------------------------

def test_depth_filter_converges_to_the_true_depth_from_a_wrong_guess(scenario):
    f = MotionDepth(scenario.camera, np.full(4, 2.0))  # truth is about 0.8 m
    est, truth = drive(scenario, f, [exciting_twist(k) for k in range(100)])
    rel = np.abs(est / truth - 1)
    assert rel[0].max() > 1.0                     # starts 150 % off
    assert rel[10].max() < 1e-3                   # 0.4 s later: within 0.1 %
    assert rel[50:].max() < 1e-4                  # and stays on the truth (0.01 %) while the depth changes
    assert np.all(np.isfinite(est)) and np.all(f.variances < 1e-4)   # sigma(1/Z) < 0.01 /m


def test_depth_filter_with_pixel_noise_stays_within_a_few_percent(scenario):
    f = MotionDepth(scenario.camera, np.full(4, 2.0), pixel_std=0.2)
    est, truth = drive(scenario, f, [exciting_twist(k) for k in range(200)], noise_std=0.2, seed=4)
    assert np.abs(est[100:] / truth[100:] - 1).max() < 0.05


def test_depth_filter_holds_without_excitation_and_never_gives_nan(scenario):
    f = MotionDepth(scenario.camera, np.full(4, 1.3))
    est, _ = drive(scenario, f, [np.zeros(6)] * 20)
    assert np.array_equal(est, np.full((20, 4), 1.3))  # zero twist: the guess is kept exactly
    est, _ = drive(scenario, f, [np.array([0, 0, 0, 0, 0, 0.3])] * 20)  # rotation about the axis: no 1/Z
    assert np.allclose(est, 1.3, rtol=1e-12)
    f.reset()
    f.observe(scenario.initial_pixels(), np.ones(4, bool), np.zeros(6), 0.04)
    pixels = scenario.initial_pixels() + 3.0
    pixels[1] = np.nan                             # a point lost: it keeps its estimate
    f.observe(pixels, np.array([True, False, True, True]), np.array([0.1, 0, 0, 0, 0, 0]), 0.04)
    z = f.estimate(None)
    assert np.all(np.isfinite(z)) and z[1] == 1.3 and np.all(z > 0)
    huge = scenario.initial_pixels() + 1e9           # absurd measurement: clipped into the depth range
    f.observe(huge, np.ones(4, bool), np.array([0.1, 0, 0, 0, 0, 0]), 0.04)
    z = f.estimate(None)
    assert np.all(np.isfinite(z)) and np.all((z >= 0.01) & (z <= 100.0))


def test_filter_option_runs_every_law_and_predictive_controller(scenario):
    est = Estimation(depth="filter", depth_guess=2.0)
    s = scenario.with_changes(estimation=est)
    for spec in ("ibvs-current", "ibvs-mean", "qp-mpc"):
        run = mpcvs.simulate(s, make_controller(spec), duration=20.0)
        assert run.meta["outcome"] == "converged", (spec, run.meta["message"])
        assert run.meta["estimation"]["depth"] == "filter"
    run_const = mpcvs.simulate(scenario.with_changes(estimation=Estimation(depth=2.0)),
                               make_controller("ibvs-current"), duration=20.0)
    run_filter = mpcvs.simulate(s, make_controller("ibvs-current"), duration=20.0)
    run_true = mpcvs.simulate(scenario, make_controller("ibvs-current"), duration=20.0)
    # the filter recovers the true-depth twists (after its first periods), a 2 m constant guess does not
    n = min(len(run_const), len(run_filter), len(run_true)) - 1
    true_twist = run_true.arrays["control"][10:n]
    scale = np.abs(true_twist).max()
    assert np.abs(run_filter.arrays["control"][10:n] - true_twist).max() < 0.01 * scale
    assert np.abs(run_const.arrays["control"][10:n] - true_twist).max() > 0.2 * scale


def test_estimation_validates_the_filter_fields(scenario):
    with pytest.raises(ConfigurationError, match="estimation.depth_guess"):
        Estimation(depth="filter", depth_guess=-1.0)
    with pytest.raises(ConfigurationError, match="estimation.depth"):
        Estimation(depth="kalman")
    with pytest.raises(ConfigurationError, match="initial_depths"):
        MotionDepth(scenario.camera, np.array([1.0, np.nan, 1.0, 1.0]))


# ---- numerical interaction matrices -------------------------------------------------------------

def _features(cMo, target, camera=None):
    points = transform_points(cMo, target)
    if camera is None:
        return (points[:, :2] / points[:, 2:]).reshape(-1)
    return camera.project(points).reshape(-1)


def _random_motions(scenario, n, size, seed):
    rng = np.random.default_rng(seed)
    motions = size * rng.standard_normal((6, n))
    base = _features(scenario.initial_pose, scenario.target_points)
    changes = np.column_stack([
        _features(pose_inverse(se3_exp(motions[:, j])) @ scenario.initial_pose, scenario.target_points) - base
        for j in range(n)])
    return motions, changes


def test_least_squares_interaction_equals_the_analytic_one(scenario):
    points = transform_points(scenario.initial_pose, scenario.target_points)
    analytic = point_interaction_matrix(points[:, 0] / points[:, 2], points[:, 1] / points[:, 2], points[:, 2])
    motions, changes = _random_motions(scenario, 7, 1e-7, seed=1)
    assert np.abs(least_squares_interaction(motions, changes) - analytic).max() < 1e-6
    motions, changes = _random_motions(scenario, 12, 1e-7, seed=2)
    assert np.abs(least_squares_interaction(motions, changes) - analytic).max() < 1e-6
    # the pseudo-inverse estimated directly (N > k = 8)
    motions, changes = _random_motions(scenario, 9, 1e-8, seed=3)
    inverse = np.linalg.pinv(analytic)
    assert np.abs(least_squares_inverse(motions, changes) - inverse).max() < 1e-6 * np.abs(inverse).max()
    # larger motions: second-order error, still close
    motions, changes = _random_motions(scenario, 20, 1e-3, seed=4)
    assert np.abs(least_squares_interaction(motions, changes) - analytic).max() < 1e-2


def test_least_squares_refuses_dependent_or_too_few_motions(scenario):
    motions, changes = _random_motions(scenario, 7, 1e-6, seed=1)
    with pytest.raises(GeometryError, match="at least 6"):
        least_squares_interaction(motions[:, :5], changes[:, :5])
    dependent = np.repeat(motions[:, :1], 7, axis=1)
    with pytest.raises(GeometryError, match="not independent"):
        least_squares_interaction(dependent, changes)
    with pytest.raises(GeometryError, match="N > k"):
        least_squares_inverse(motions, changes)
    with pytest.raises(ConfigurationError, match="motions"):
        least_squares_interaction(motions[:5], changes)


@pytest.mark.parametrize("kind", ["broyden", "rls"])
def test_recursive_estimates_converge_to_the_analytic_l_under_exciting_motion(scenario, kind):
    points = transform_points(scenario.initial_pose, scenario.target_points)
    x, y, z = points[:, 0] / points[:, 2], points[:, 1] / points[:, 2], points[:, 2]
    analytic = point_interaction_matrix(x, y, z)
    guess = point_interaction_matrix(x, y, np.full(4, 2.0))  # wrong depths
    est = BroydenEstimator(guess) if kind == "broyden" else RlsEstimator(guess, forgetting=0.9, covariance=10.0)
    rng = np.random.default_rng(0)
    base = _features(scenario.initial_pose, scenario.target_points)
    start = np.abs(guess - analytic).max()
    for _ in range(200):  # small random motions about the same pose
        motion = 1e-6 * rng.standard_normal(6)
        change = _features(pose_inverse(se3_exp(motion)) @ scenario.initial_pose, scenario.target_points) - base
        assert est.update(motion, change)
    final = est.estimate[:, :6] if kind == "rls" else est.estimate
    assert start > 0.5 and np.abs(final - analytic).max() < 1e-4


def test_recursive_estimates_hold_without_excitation():
    initial = np.arange(48.0).reshape(8, 6)
    for est in (BroydenEstimator(initial), RlsEstimator(initial, time_varying=True)):
        before = est.estimate.copy()
        assert not est.update(np.zeros(6), np.ones(8))
        assert not est.update(np.full(6, np.nan), np.ones(8))
        assert not est.update(np.ones(6), np.full(8, np.inf))
        assert np.array_equal(est.estimate, before) and est.held == 3 and est.updates == 0
    with pytest.raises(ConfigurationError, match="alpha"):
        BroydenEstimator(initial, alpha=1.5)
    with pytest.raises(ConfigurationError, match="forgetting"):
        RlsEstimator(initial, forgetting=0.0)


@pytest.mark.parametrize("spec", ["jacobian-broyden:depth=2.0", "jacobian-rls:depth=2.0",
                                  "gauss-newton:gain=0.05,depth=2.0"])
def test_jacobian_laws_converge_with_a_wrong_calibration(scenario, spec):
    noisy = scenario.with_changes(noise=mpcvs.Noise(focal_error=0.3, principal_point_error=40, seed=3))
    law = make_controller(spec)
    run = mpcvs.simulate(noisy, law, duration=30.0)
    assert run.meta["outcome"] == "converged", run.meta["message"]
    assert law.estimator.updates > 0.9 * len(run) - 2


def test_broyden_estimate_converges_along_a_run(scenario):
    """Along a run the secant residual of the estimate falls and the estimate settles."""
    law = make_controller("jacobian-broyden:depth=2.0")
    task = scenario.servo_task(scenario.camera)
    law.reset(task)
    cMo, previous = scenario.initial_pose.copy(), np.zeros(6)
    residuals, estimates = [], []
    last = None
    for k in range(200):
        pixels = scenario.camera.project(transform_points(cMo, scenario.target_points))
        obs = mpcvs.controller.Observation(time=k * task.dt, pixels=pixels, depths=np.full(4, np.nan),
                                           cMo=np.full((4, 4), np.nan), points=np.full((4, 3), np.nan),
                                           wMc=np.eye(4), previous_control=previous)
        if last is not None:
            change = pixels.reshape(-1) - last
            residuals.append(np.linalg.norm(law.interaction @ (previous * task.dt) - change) / np.linalg.norm(change))
        command = law.step(obs)
        estimates.append(law.interaction.copy())
        last = pixels.reshape(-1)
        previous = command.control
        cMo = pose_inverse(se3_exp(previous * task.dt)) @ cMo
    residuals = np.array(residuals)
    # relative secant error of the estimate: over 30 % off at the start, below 1 % over the last 20 periods
    assert residuals[0] > 0.3 and residuals[-20:].max() < 1e-2
    change = [np.abs(estimates[k + 1] - estimates[k]).max() for k in range(len(estimates) - 1)]
    assert max(change[-50:]) < 0.1 * max(change[:5])


def test_least_squares_estimate_of_pixel_l_matches_the_analytic_pixel_l(scenario):
    cam = scenario.camera
    rng = np.random.default_rng(5)
    motions = 1e-7 * rng.standard_normal((6, 8))
    base = _features(scenario.initial_pose, scenario.target_points, cam)
    changes = np.column_stack([
        _features(pose_inverse(se3_exp(motions[:, j])) @ scenario.initial_pose, scenario.target_points, cam) - base
        for j in range(8)])
    points = transform_points(scenario.initial_pose, scenario.target_points)
    analytic = pixel_interaction_matrix(points[:, 0] / points[:, 2], points[:, 1] / points[:, 2], points[:, 2],
                                        cam.intrinsics)
    assert np.abs(least_squares_interaction(motions, changes) / analytic.max() - analytic / analytic.max()).max() < 1e-6


def test_joint_space_dynamic_gauss_newton_removes_the_tracking_lag():
    """Seed 003 eq. 48 on the planar 2R arm seen by a fixed camera (an eye-to-hand rig of the
    ordinary loop, without speed limits), tracking a circle in the image: the static step lags by
    the target's image motion over one period (|dy*/dt| h_t), the dynamic term (de/dt from the
    target's image) removes the lag; the Jacobian starts 30 % wrong. The numbers are those of the
    hand-written loop this run replaced (sim/eye_to_hand.py, before issue 23): the same joints to
    1e-12 over the first 100 periods; later the loop amplifies rounding (the sensor's projection and
    the joint step as a velocity differ from the old loop's by 1e-16, doubling every few periods),
    so the lags agree to 0.1 % and the final joints to 1e-5 rad."""
    from mpcvs.camera import PinholeCamera
    from mpcvs.geometry import homogeneous, rotation_from_rpy
    from mpcvs.laws.depth_independent import project_with, projection_of
    from mpcvs.laws.jacobian import JointGaussNewton
    from mpcvs.rigs import EyeToHand
    from mpcvs.robots.models import planar_2r

    arm = planar_2r(velocity=np.inf, acceleration=np.inf)
    cam = PinholeCamera(fx=800, fy=800, u0=320, v0=240, width=640, height=480)
    bMc = homogeneous(np.diag([1.0, -1.0, -1.0]) @ rotation_from_rpy(*np.radians([5, -4, 2])),
                      np.array([0.4, 0.4, 2.5]))
    m = projection_of(cam, pose_inverse(bMc))

    def target(t):
        return project_with(m, np.array([0.5 + 0.2 * np.cos(0.5 * t), 0.5 + 0.2 * np.sin(0.5 * t), 0.0, 1.0]))

    q0, dt = np.array([0.3, 1.2]), 0.05
    y0 = project_with(m, arm.forward_kinematics(q0)[:, 3])
    probe = np.column_stack([(project_with(m, arm.forward_kinematics(q0 + 1e-3 * e)[:, 3]) - y0) / 1e-3
                             for e in np.eye(2)])
    wrong = probe @ np.array([[1.3, 0.2], [-0.3, 0.8]])
    rig = EyeToHand(arm, bMc, np.eye(4))       # the target on the flange: the tip and two points 1 mm off
    scenario = mpcvs.Scenario(name="tracking", camera=cam, target_points=[[0, 0, 0], [1e-3, 0, 0], [0, 1e-3, 0]],
                              initial_pose=rig.camera_target(q0), desired_pose=rig.camera_target(np.array([0.5, 1.0])),
                              simulation=mpcvs.SimulationSettings(dt=dt, duration=20.0, tolerance_px=1e-9),
                              rig=rig, initial_state=q0)
    lag, expected = {}, {True: (0.06086061973182018, [0.283560717293364, 1.5718195708978677],
                                [-0.16476321714130382, 2.0641317910363712]),
                         False: (1.6077053161842974, [0.28927963128296336, 1.5578888024848923],
                                 [-0.1537171938883787, 2.0603320534110345])}
    for dynamic in (True, False):
        run = mpcvs.simulate(scenario, JointGaussNewton(wrong, dynamic=dynamic, goal=target), stall_detection=False)
        assert run.meta["outcome"] == "time_limit" and len(run) == 401
        error = np.linalg.norm(run.pixels[:, 0] - np.array([target(t) for t in run.time]), axis=1)
        assert error[0] == pytest.approx(77.06553258542402, rel=1e-12) and error[0] > 50
        lag[dynamic] = error[-100:].mean()
        assert lag[dynamic] == pytest.approx(expected[dynamic][0], rel=1e-3)
        assert np.allclose(run.joints[100], expected[dynamic][1], atol=1e-12)
        assert np.allclose(run.joints[-1], expected[dynamic][2], atol=1e-5)
    speed = np.mean([np.linalg.norm(target(t + 1e-4) - target(t)) / 1e-4 for t in np.linspace(15, 20, 50)])
    assert lag[False] == pytest.approx(speed * dt, rel=0.1)
    assert lag[True] < 0.1 * lag[False]
    with pytest.raises(mpcvs.errors.ConfigurationError, match="cannot serve the free rig: it commands the joint"):
        JointGaussNewton(wrong).reset(mpcvs.ServoTask.from_goal(cam, mpcvs.square_target(0.2), dt=dt,
                                                                desired_pose=mpcvs.pose([0, 0, 1.0])))


def test_depth_filter_scenario_file_and_its_errors(problems_dir, tmp_path):
    scenario = mpcvs.load_scenario(problems_dir / "depth-filter.toml")
    assert scenario.estimation == Estimation(depth="filter", depth_guess=2.0)
    run = mpcvs.simulate(scenario, make_controller("ibvs-current"))
    assert run.meta["outcome"] == "converged" and run.meta["estimation"]["initial_depths"] == [2.0] * 4
    text = (problems_dir / "depth-filter.toml").read_text()
    for bad in ("depth_guess = -2.0", 'depth_guess = "far"', "depth_guess = true"):
        path = tmp_path / "bad.toml"
        path.write_text(text.replace("depth_guess = 2.0", bad))
        with pytest.raises(mpcvs.errors.ScenarioError, match="depth_guess"):
            mpcvs.load_scenario(path)
