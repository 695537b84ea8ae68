"""2.5D visual servoing (seed 003 eq. 18-22) and the homography estimators: the interaction matrix
against finite differences and CasADi, the law against eq. 22 written out, the estimates against
the simulator's truth, and the closed loop on the scenarios where IBVS retreats and PBVS loses
features."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import mpcvs
from mpcvs.registry import make_controller
from mpcvs.controller import Observation, Status
from mpcvs.estimation import HomographyEstimator
from mpcvs.features import TwoHalfD, View
from mpcvs.features.points import point_interaction_rows
from mpcvs.geometry import pose_inverse, se3_exp, thetau_from_rotation, transform_points
from mpcvs.laws import ProportionalLaw, TwoHalfDLaw
from mpcvs.sim.scenario import Estimation

TARGET = mpcvs.square_target(0.2)
GOAL = mpcvs.pose([0.01, -0.02, 0.5], rpy_deg=[3, -2, 10])
POSES = [mpcvs.pose([0.05, -0.03, 0.7], rpy_deg=[10, -15, 60]),
         mpcvs.pose([-0.02, 0.04, 0.45], rpy_deg=[-20, 5, 150]),
         mpcvs.pose([0.0, 0.0, 0.9], rpy_deg=[0, 0, -100])]


def view_of(cMo: np.ndarray) -> View:
    p = transform_points(cMo, TARGET)
    return View(p[:, 0] / p[:, 2], p[:, 1] / p[:, 2], p[:, 2], cMo)


@pytest.mark.parametrize("cMo", POSES)
@pytest.mark.parametrize("reference", [0, 2])
def test_interaction_is_the_finite_difference_of_the_features(cMo, reference):
    feature, goal, h = TwoHalfD(reference), view_of(GOAL), 1e-6
    columns = []
    for j in range(6):
        twist = np.zeros(6)
        twist[j] = h
        plus, minus = (view_of(pose_inverse(se3_exp(s * twist)) @ cMo) for s in (1.0, -1.0))
        columns.append((feature.value(plus, goal) - feature.value(minus, goal)) / (2 * h))
    L = feature.interaction(view_of(cMo), goal)
    np.testing.assert_allclose(L, np.column_stack(columns), atol=1e-6)
    np.testing.assert_allclose(L[3:, :3], 0.0)  # block triangular: e_w does not see v


def test_casadi_path_equals_numpy_path():
    feature = TwoHalfD(1)
    x, y, z, cMo = ca.SX.sym("x", 4), ca.SX.sym("y", 4), ca.SX.sym("z", 4), ca.SX.sym("cMo", 4, 4)
    xd, yd, zd, cdMo = ca.SX.sym("xd", 4), ca.SX.sym("yd", 4), ca.SX.sym("zd", 4), ca.SX.sym("cdMo", 4, 4)
    view, goal = View(x, y, z, cMo), View(xd, yd, zd, cdMo)
    f = ca.Function("f", [x, y, z, cMo, xd, yd, zd, cdMo],
                    [feature.value(view, goal) - feature.desired(goal), feature.interaction(view, goal)])
    v, g = view_of(POSES[0]), view_of(GOAL)
    e, L = f(v.x, v.y, v.z, v.cMo, g.x, g.y, g.z, g.cMo)
    np.testing.assert_allclose(np.asarray(e).ravel(), feature.value(v, g) - feature.desired(g), atol=1e-12)
    np.testing.assert_allclose(np.asarray(L), feature.interaction(v, g), atol=1e-12)


def test_the_error_is_eq_18_and_the_law_is_eq_22(seed002_camera):
    """e_v = (x - x*, y - y*, ln z/z*), e_w = theta u; w = -k theta u, v = -L_v^-1 (k e_v + L_vw w)."""
    k, i = 0.7, 1
    cMo, camera = POSES[0], seed002_camera
    view, goal = view_of(cMo), view_of(GOAL)
    law = ProportionalLaw(features=TwoHalfD(i), gain=k)
    pixels, desired = camera.project(transform_points(cMo, TARGET)), camera.project(transform_points(GOAL, TARGET))
    law.reset(mpcvs.ServoTask(camera=camera, desired_pixels=desired, desired_depths=goal.z, cdMo=GOAL,
                              target_points=TARGET, dt=0.05))
    command = law.step(Observation(time=0.0, pixels=pixels, depths=view.z, cMo=cMo,
                                   points=np.full((4, 3), np.nan), wMc=np.eye(4), previous_control=np.zeros(6)))
    x, y, z = view.x[i], view.y[i], view.z[i]
    e_v = np.array([x - goal.x[i], y - goal.y[i], np.log(z / goal.z[i])])
    thetau = thetau_from_rotation((GOAL @ pose_inverse(cMo))[:3, :3])
    L_v = -np.array([[1, 0, -x], [0, 1, -y], [0, 0, 1]]) / z                  # eq. 21, alpha_i/z_i* = 1/z_i
    L_vw = np.array([[x * y, -(1 + x * x), y], [1 + y * y, -x * y, -x], [-y, x, 0]])
    omega = -k * thetau
    v = -np.linalg.solve(L_v, k * e_v + L_vw @ omega)
    assert command.status == Status.OK
    np.testing.assert_allclose(command.control, np.concatenate([v, omega]), atol=1e-10)
    np.testing.assert_allclose(L_vw[:2], np.array(point_interaction_rows(x, y, z))[:, 3:])


@pytest.mark.parametrize("distance", ["desired", 0.3, 1.2])
def test_homography_estimates_are_the_truth_up_to_the_guessed_distance(seed002_camera, distance):
    camera, cMo = seed002_camera, POSES[1]
    desired = camera.project(transform_points(GOAL, TARGET))
    est = HomographyEstimator(camera, desired, GOAL, TARGET, distance)
    est.update(camera.project(transform_points(cMo, TARGET)), np.ones(4, bool))
    d_true = float(GOAL[:3, 2] @ GOAL[:3, 3])  # the goal plane: normal = the target's z axis
    scale = 1.0 if distance == "desired" else distance / d_true
    z, z_star = transform_points(cMo, TARGET)[:, 2], transform_points(GOAL, TARGET)[:, 2]
    np.testing.assert_allclose(est.depths, scale * z, rtol=1e-6)
    np.testing.assert_allclose(est.desired_depths, scale * z_star, rtol=1e-6)
    np.testing.assert_allclose(np.log(est.depths / est.desired_depths), np.log(z / z_star), atol=1e-6)
    np.testing.assert_allclose(est.cMo[:3, :3], cMo[:3, :3], atol=1e-6)
    cMcd = cMo @ pose_inverse(GOAL)
    np.testing.assert_allclose((est.cMo @ pose_inverse(GOAL))[:3, 3], scale * cMcd[:3, 3], atol=1e-6)


def test_homography_estimator_reports_degenerate_input_as_nan(seed002_camera):
    camera = seed002_camera
    desired = camera.project(transform_points(GOAL, TARGET))
    est = HomographyEstimator(camera, desired, GOAL, TARGET)
    pixels = camera.project(transform_points(POSES[0], TARGET))
    est.update(pixels, np.array([True, True, False, True]))
    assert np.isnan(est.cMo).all() and np.isnan(est.depths).all() and est.failures == 1
    collinear = np.column_stack([np.linspace(100, 400, 4), np.linspace(200, 500, 4)])
    est.update(collinear, np.ones(4, bool))
    assert np.isnan(est.cMo).all() and est.failures == 2
    failures = 0
    for seed in range(20):  # 300 px noise: mostly no decomposition at all, never a partial or negative one
        estimator = HomographyEstimator(camera, desired, GOAL, TARGET)
        estimator.update(pixels + np.random.default_rng(seed).normal(0, 300, pixels.shape), np.ones(4, bool))
        failures += estimator.failures
        assert np.isnan(estimator.depths).all() and np.isnan(estimator.cMo).all() or \
            (np.all(estimator.depths > 0) and np.isfinite(estimator.cMo).all())
    assert failures >= 10
    with pytest.raises(mpcvs.ConfigurationError, match="estimation.distance"):
        HomographyEstimator(camera, desired, GOAL, TARGET, -1.0)


def test_the_law_reports_too_few_points_for_the_homography_with_a_zero_twist(seed002_camera):
    law = TwoHalfDLaw()
    desired = seed002_camera.project(transform_points(GOAL, TARGET))
    law.reset(mpcvs.ServoTask(camera=seed002_camera, desired_pixels=desired,
                              desired_depths=transform_points(GOAL, TARGET)[:, 2], cdMo=GOAL,
                              target_points=TARGET, dt=0.05))
    pixels = seed002_camera.project(transform_points(POSES[0], TARGET))
    pixels[3] = np.nan
    command = law.step(Observation(time=0.0, pixels=pixels, depths=np.full(4, np.nan), cMo=np.full((4, 4), np.nan),
                                   points=np.full((4, 3), np.nan), wMc=np.eye(4), previous_control=np.zeros(6)))
    assert command.status == Status.INSUFFICIENT_FEATURES and np.array_equal(command.control, np.zeros(6))


def rotation_angle(run: mpcvs.Run, scenario: mpcvs.Scenario) -> np.ndarray:
    """theta of c*Rc along the run (the camera frame in the desired one)."""
    wMcd = pose_inverse(scenario.desired_pose)  # the world is the target frame
    return np.array([np.linalg.norm(thetau_from_rotation((pose_inverse(wMcd) @ m)[:3, :3])) for m in run.wMc])


@pytest.mark.parametrize("problem, classical", [("conundrum-160", "ibvs-current"), ("pbvs-large-motion", "pbvs")])
def test_25d_converges_where_ibvs_retreats_and_pbvs_loses_features(problems_dir, problem, classical):
    scenario = mpcvs.load_scenario(problems_dir / f"{problem}.toml")
    baseline = mpcvs.simulate(scenario, make_controller(classical))
    if classical == "pbvs":
        assert baseline.meta["outcome"] == "left_image"
    else:  # IBVS converges only after retreating to about 5 times the goal distance
        assert baseline.depths.max() > 2.0
    k = 0.5
    run = mpcvs.simulate(scenario, make_controller(f"2.5d:gain={k}"))
    assert run.converged, run.meta["message"]
    assert set(run.status[:-1]) == {"ok"}
    theta = rotation_angle(run, scenario)
    assert np.all(np.diff(theta) < 0)                                 # the rotation decreases ...
    steps = np.arange(len(theta))  # ... exactly as (1 - k dt)^n: w = -k theta u turns about a fixed axis
    np.testing.assert_allclose(theta, theta[0] * (1 - k * scenario.simulation.dt) ** steps, rtol=1e-6, atol=1e-4)
    error = np.linalg.norm(run.error, axis=1)
    assert np.all(np.diff(error) < 0) and error[-1] < 1e-2 * error[0]  # the image error decreases too
    # the reference point's image error e_v decreases as exp(-k t) too: no retreat, no excursion
    depths = run.depths[:, 0]
    assert depths.max() <= max(depths[0], scenario.desired_pose[2, 3] + 0.2) + 1e-9
    x_err = run.error[:, :2]
    norms = np.linalg.norm(x_err, axis=1)
    assert np.all(np.diff(norms) <= 1e-9)


def test_25d_is_a_servoed_task_of_the_nmpc(seed002_camera):
    scenario = mpcvs.Scenario(name="roll-90", camera=seed002_camera, target_points=TARGET,
                              initial_pose=mpcvs.pose([0.03, -0.02, 0.6], rpy_deg=[5, -5, 90]),
                              desired_pose=mpcvs.pose([0, 0, 0.5]), estimation=Estimation(pose="oracle"),
                              simulation=mpcvs.SimulationSettings(duration=6.0))
    run = mpcvs.simulate(scenario, mpcvs.Nmpc(solver="ipopt", features=TwoHalfD(0), gain=2.0))
    assert run.converged, run.meta["message"]
    assert run.meta["features"][0]["feature"] == "2.5d"


def test_scenario_files_choose_the_homography_estimators_and_name_bad_fields(problems_dir):
    import tomllib

    from mpcvs.sim.loader import scenario_from_dict

    data = tomllib.loads((problems_dir / "square-general.toml").read_text())
    data["estimation"] = {"depth": "homography", "pose": "homography", "distance": 0.4}
    scenario = scenario_from_dict(data, name="h")
    assert scenario.estimation == Estimation(depth="homography", pose="homography", distance=0.4)
    run = mpcvs.simulate(scenario, ProportionalLaw(features="2.5d"))
    assert run.converged and run.meta["estimation"]["pose"] == "homography"
    assert run.meta["estimation"]["distance"] == 0.4
    for bad in ({"distance": -1.0}, {"distance": "far"}, {"pose": "homograph"}):
        data["estimation"] = bad
        with pytest.raises(mpcvs.ScenarioError, match=f"estimation.{next(iter(bad))}"):
            scenario_from_dict(data, name="h")


@pytest.mark.parametrize("target", [TARGET[:3], np.vstack([TARGET[:3], [0.0, 0.0, 0.05]]),
                                    np.column_stack([np.linspace(-0.1, 0.1, 4), np.zeros(4), np.zeros(4)])],
                         ids=["three points", "not coplanar", "collinear"])
def test_a_target_the_homography_cannot_use_is_a_clear_error(seed002_camera, target):
    with pytest.raises(mpcvs.ConfigurationError, match="target.points: the homography estimators need four"):
        HomographyEstimator(seed002_camera, seed002_camera.project(transform_points(GOAL, target)), GOAL, target)


def test_degenerate_pixels_during_a_run_give_invalid_input_never_nan(seed002_camera):
    scenario = mpcvs.Scenario(name="noisy", camera=seed002_camera, target_points=TARGET, initial_pose=POSES[0],
                              desired_pose=GOAL, noise=mpcvs.Noise(pixel_std=150.0, seed=1),
                              simulation=mpcvs.SimulationSettings(duration=0.5))
    run = mpcvs.simulate(scenario, TwoHalfDLaw())
    statuses = set(run.status[:-1])
    assert "invalid_input" in statuses and statuses <= {"ok", "invalid_input"}
    assert np.isfinite(run.twist[:-1]).all()
    assert not run.twist[:-1][run.status[:-1] == "invalid_input"].any()
    assert any("homography" in m for m in run.meta["step_messages"].values())


@pytest.mark.parametrize("guess", [0.3, 1.0])
def test_a_guessed_distance_scales_L_v_but_not_the_rotation_or_the_goal(problems_dir, guess):
    """d* = 0.5 m on conundrum-160; a wrong guess changes the translation gain, not theta(t)."""
    scenario = mpcvs.load_scenario(problems_dir / "conundrum-160.toml")
    run = mpcvs.simulate(scenario, TwoHalfDLaw(distance=guess))
    assert run.converged and run.meta["settings"]["distance"] == guess
    theta = rotation_angle(run, scenario)
    # near the goal (theta < 1e-3 rad) the decomposition of an almost-identity homography loses digits
    np.testing.assert_allclose(theta, theta[0] * (1 - 0.5 * scenario.simulation.dt) ** np.arange(len(theta)),
                               rtol=1e-6, atol=5e-4)
    assert run.depths.max() < 0.5 + 1e-3


def test_seed003_comparison_camera_paths_and_their_order_on_generated_starts(problems_dir):
    """README's seed003-comparison row: camera paths 1.60 (IBVS), 0.71 (PBVS), 0.86 m (2.5D); and the
    seed's order, PBVS shortest, then 2.5D, then IBVS, also from generated starts (fixed seed: 0.8-1.2 m
    away, up to 10 cm off the axis, tilted 10-35 degrees about x and y, turned 40-110 degrees)."""
    base = mpcvs.load_scenario(problems_dir / "seed003-comparison.toml")
    specs = ("ibvs-current", "pbvs", "2.5d")

    def paths(scenario):
        runs = {c: mpcvs.simulate(scenario, make_controller(c)) for c in specs}
        assert all(r.converged for r in runs.values()), {c: r.meta["message"] for c, r in runs.items()}
        return {c: r.meta["metrics"]["path_length"] for c, r in runs.items()}

    shipped = paths(base)
    assert shipped == pytest.approx({"ibvs-current": 1.60, "pbvs": 0.71, "2.5d": 0.86}, abs=0.006)
    rng = np.random.default_rng(3)
    for _ in range(6):
        rpy = [rng.choice([-1, 1]) * rng.uniform(*bounds) for bounds in ((10, 35), (10, 35), (40, 110))]
        start = mpcvs.pose([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.8, 1.2)], rpy_deg=rpy)
        p = paths(base.with_changes(initial_pose=start))
        assert p["pbvs"] < p["2.5d"] < p["ibvs-current"], (rpy, p)
