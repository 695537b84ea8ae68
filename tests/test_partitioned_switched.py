"""Partitioned IBVS (Corke & Hutchinson 2001) and switched IBVS/PBVS control: the step against an
independent NumPy computation, the z features' rates against finite differences, the conundrum
solved without the retreat, the switching rule and its hysteresis, and the switched law keeping
every feature in view where PBVS alone loses them."""

from __future__ import annotations

import numpy as np
import pytest

import mpcvs
from mpcvs.controller import Observation, Status
from mpcvs.features.points import point_interaction_matrix
from mpcvs.geometry import pose_inverse, se3_exp, transform_points
from mpcvs.laws import PartitionedIBVS, PotentialFieldIBVS, SwitchedLaw
from mpcvs.laws.partitioned import partition_features
from mpcvs.registry import make_controller

TARGET = mpcvs.square_target(0.2)
GOAL = mpcvs.pose([0.0, 0.0, 0.5])


def task_for(camera: mpcvs.PinholeCamera, target: np.ndarray = TARGET, goal: np.ndarray = GOAL) -> mpcvs.ServoTask:
    return mpcvs.ServoTask(camera=camera, desired_pixels=camera.project(transform_points(goal, target)),
                           desired_depths=transform_points(goal, target)[:, 2], cdMo=goal,
                           target_points=target, dt=0.05)


def observe(camera: mpcvs.PinholeCamera, cMo: np.ndarray, target: np.ndarray = TARGET, t: float = 0.0) -> Observation:
    p = transform_points(cMo, target)
    return Observation(time=t, pixels=camera.project(p), depths=p[:, 2], cMo=cMo, points=p, wMc=pose_inverse(cMo),
                       previous_control=np.zeros(6))


# --------------------------------------------------------------------------- partitioned

def test_the_z_features_move_as_the_law_assumes():
    """theta_z turns by -w_z; sigma = sqrt(area) grows as sigma v_z / Z for a fronto-parallel target."""
    cMo, h = mpcvs.pose([0.02, -0.01, 0.6], rpy_deg=[0, 0, 30]), 1e-6

    def features(twist: np.ndarray) -> np.ndarray:
        p = transform_points(pose_inverse(se3_exp(twist)) @ cMo, TARGET)
        return np.array(partition_features(p[:, 0] / p[:, 2], p[:, 1] / p[:, 2], (0, 2)))

    for j, expected in ((5, [-1.0, 0.0]), (2, [0.0, features(np.zeros(6))[1] / 0.6])):
        twist = np.zeros(6)
        twist[j] = h
        np.testing.assert_allclose((features(twist) - features(-twist)) / (2 * h), expected, atol=1e-6)


def test_the_step_is_the_partitioned_law_computed_independently(seed002_camera):
    camera, lam, gv, gw = seed002_camera, 0.6, 0.4, 0.9
    law = PartitionedIBVS(gain=lam, gain_vz=gv, gain_wz=gw)
    law.reset(task_for(camera))
    cMo = mpcvs.pose([0.03, -0.02, 0.7], rpy_deg=[5, -8, 120])
    command = law.step(observe(camera, cMo))
    p, pd = transform_points(cMo, TARGET), transform_points(GOAL, TARGET)
    x, y, xd, yd = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2], pd[:, 0] / pd[:, 2], pd[:, 1] / pd[:, 2]
    i, j = law.pair
    theta, theta_d = np.arctan2(y[j] - y[i], x[j] - x[i]), np.arctan2(yd[j] - yd[i], xd[j] - xd[i])
    area = lambda u, v: 0.5 * abs(np.dot(u, np.roll(v, -1)) - np.dot(np.roll(u, -1), v))  # shoelace
    w_z = gw * np.angle(np.exp(1j * (theta - theta_d)))
    v_z = gv * np.log(np.sqrt(area(xd, yd)) / np.sqrt(area(x, y)))
    L = point_interaction_matrix(x, y, p[:, 2])
    e = np.column_stack([x - xd, y - yd]).ravel()
    xy = -np.linalg.pinv(L[:, [0, 1, 3, 4]]) @ (lam * e + L[:, [2, 5]] @ [v_z, w_z])
    assert command.status == Status.OK
    np.testing.assert_allclose(command.control, [xy[0], xy[1], v_z, xy[2], xy[3], w_z], atol=1e-10)


@pytest.mark.parametrize("problem", ["conundrum-pi", "conundrum-160"])
def test_partitioned_solves_the_conundrum_without_the_retreat(problems_dir, problem):
    scenario = mpcvs.load_scenario(problems_dir / f"{problem}.toml")
    run = mpcvs.simulate(scenario, make_controller("partitioned"))
    ibvs = mpcvs.simulate(scenario, make_controller("ibvs-current"))
    assert run.converged, run.meta["message"]
    assert run.depths.max() < 0.5 + 1e-3                      # never farther than the start (0.5 m)
    assert np.abs(run.camera_positions - run.camera_positions[0]).max() < 0.02
    assert ibvs.depths.max() > 2.0                           # point IBVS retreats by metres
    assert set(run.status[:-1]) == {"ok"}


def test_partitioned_reports_degenerate_input(seed002_camera):
    camera = seed002_camera
    law = PartitionedIBVS()
    law.reset(task_for(camera))
    obs = observe(camera, mpcvs.pose([0.01, 0.0, 0.6], rpy_deg=[0, 0, 40]))
    obs.pixels[1:3] = np.nan  # two of four points: no area, too few rows (tests/test_laws_lost_features.py)
    obs.visible = np.isfinite(obs.pixels).all(axis=1)
    command = law.step(obs)
    assert command.status == Status.INSUFFICIENT_FEATURES and np.array_equal(command.control, np.zeros(6))
    obs = observe(camera, mpcvs.pose([0.01, 0.0, 0.6]))
    obs.depths[2] = -0.1
    assert law.step(obs).status == Status.INVALID_INPUT
    obs = observe(camera, mpcvs.pose([0.01, 0.0, 0.6]))
    obs.pixels[:] = np.column_stack([np.linspace(300, 700, 4), np.linspace(300, 700, 4)])  # collinear: no area
    command = law.step(obs)
    assert command.status == Status.SINGULAR and np.isfinite(command.control).all()
    with pytest.raises(mpcvs.ConfigurationError, match="gain_wz"):
        PartitionedIBVS(gain_wz=0.0)
    with pytest.raises(mpcvs.ConfigurationError, match="at least 3 points"):
        law.reset(task_for(camera, TARGET[:2]))


# --------------------------------------------------------------------------- switched

def test_the_switching_rule_hysteresis_and_dwell(seed002_camera):
    """PBVS -> IBVS when V_s grows past gamma V_s(ref); back when V_p grows past gamma V_p(ref)."""
    camera = seed002_camera
    law = SwitchedLaw(image_factor=1.5, pose_factor=1.5, dwell=2)
    law.reset(task_for(camera))
    offsets = [0.05, 0.055, 0.08, 0.11, 0.2]
    actives, messages = [], []
    for k, dx in enumerate(offsets):
        command = law.step(observe(camera, mpcvs.pose([dx, 0.0, 0.5]), t=0.05 * k))
        actives.append(law.active)
        messages.append(command.message)
    # 0.055: V_s grows by 1.21 < 1.5, no switch; 0.08: by 2.56 -> IBVS; 0.11: V_p grows by 1.89 but
    # the dwell (2 steps) holds; 0.2: V_p grows by 6.25 -> PBVS
    assert actives == ["pbvs", "pbvs", "ibvs", "ibvs", "pbvs"]
    assert [s[:4] for s in law.switches] == [(2, 0.1, "pbvs", "ibvs"), (4, 0.2, "ibvs", "pbvs")]
    assert messages[2].startswith("switch pbvs -> ibvs") and messages[4].startswith("switch ibvs -> pbvs")
    assert messages[0] == messages[1] == messages[3] == ""
    with pytest.raises(mpcvs.ConfigurationError, match="image_factor"):
        SwitchedLaw(image_factor=1.0)


def test_switched_keeps_the_features_in_view_where_pbvs_loses_them(problems_dir):
    scenario = mpcvs.load_scenario(problems_dir / "pbvs-large-motion.toml")
    assert mpcvs.simulate(scenario, make_controller("pbvs")).meta["outcome"] == "left_image"
    law = make_controller("switched")
    run = mpcvs.simulate(scenario, law)
    assert run.converged, run.meta["message"]
    border = scenario.camera.border_distance(run.pixels.reshape(-1, 2))
    assert border.min() > 20.0                                       # px, at every recorded step
    assert len(law.switches) >= 1
    reported = {int(k): m for k, m in run.meta["step_messages"].items() if m.startswith("switch")}
    assert sorted(reported) == [s[0] for s in law.switches]


def test_predicted_border_distance_is_the_first_order_image_motion(seed002_camera):
    """p + T J_p L_s xi against the pixels of the camera actually moved by xi for a short T."""
    camera = seed002_camera
    law = SwitchedLaw(lookahead=1e-4)
    task = task_for(camera)
    law.reset(task)
    cMo = mpcvs.pose([0.05, -0.03, 0.6], rpy_deg=[5, -8, 20])
    obs = observe(camera, cMo)
    l_s = point_interaction_matrix(*(transform_points(cMo, TARGET)[:, :2] / transform_points(cMo, TARGET)[:, 2:]).T,
                                   transform_points(cMo, TARGET)[:, 2])
    xi = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])
    moved = pose_inverse(se3_exp(xi * 1e-4)) @ cMo                  # the camera moved by xi for T
    expected = camera.border_distance(camera.project(transform_points(moved, TARGET))).min()
    assert law.predicted_border_distance(obs, l_s, xi) == pytest.approx(expected, abs=1e-6)


def _switched_cases(count: int, seed: int, base: "mpcvs.Scenario") -> list:
    """Random initial poses around pbvs-large-motion's (fixed seed): rotations mirrored and moved by
    up to 20 degrees, translations by 8 cm; every start with all points 5 px inside the image."""
    rng, cases = np.random.default_rng(seed), []
    while len(cases) < count:
        translation = np.array([0.0, 0.27, 0.77]) + rng.uniform(-0.08, 0.08, 3)
        rpy = np.array([45.0, -19.0, 79.0]) * rng.choice([-1, 1], 3) + rng.uniform(-20, 20, 3)
        try:
            case = base.with_changes(initial_pose=mpcvs.pose(translation, rpy_deg=rpy))
        except mpcvs.ScenarioError:
            continue
        if case.camera.in_image(case.initial_pixels(), 5.0).all():
            cases.append(case)
    return cases


def test_switched_never_loses_a_feature_that_switching_keeps(problems_dir):
    """On generated cases: wherever IBVS alone keeps every feature in view (so switching to it can),
    the switched law keeps them too, at every recorded step; the Lyapunov rule alone (border=None)
    loses a feature on several of the same cases without ever switching."""
    base = mpcvs.load_scenario(problems_dir / "pbvs-large-motion.toml")
    lost_by_old_rule, served = 0, 0
    for case in _switched_cases(14, 7, base):
        if mpcvs.simulate(case, make_controller("ibvs-current")).meta["outcome"] == "left_image":
            continue
        served += 1
        law = SwitchedLaw()
        run = mpcvs.simulate(case, law)
        assert run.meta["outcome"] == "converged", run.meta["message"]
        assert case.camera.border_distance(run.pixels.reshape(-1, 2)).min() > 0.0
        old = SwitchedLaw(border=None)
        if mpcvs.simulate(case, old).meta["outcome"] == "left_image":
            lost_by_old_rule += 1
            assert not old.switches and law.switches         # the old rule never switched; the new one did
    assert served >= 12 and lost_by_old_rule >= 3


# --------------------------------------------------------------------------- potential field

def numpy_border_gradient(pixels: np.ndarray, camera: mpcvs.PinholeCamera, eta: float, rho0: float) -> np.ndarray:
    """dU/d(x, y) of U = sum 1/2 eta (1/rho - 1/rho0)^2 over the four borders, written out."""
    grad = np.zeros_like(pixels)
    for axis, size in ((0, camera.width), (1, camera.height)):
        for rho, sign in ((pixels[:, axis], 1.0), (size - pixels[:, axis], -1.0)):
            active = rho < rho0
            grad[active, axis] += sign * -eta * (1 / rho[active] - 1 / rho0) / rho[active] ** 2
    return (grad * [camera.fx, camera.fy]).ravel()


def test_potential_step_is_ibvs_plus_the_border_gradient(seed002_camera):
    camera, lam, eta, rho0 = seed002_camera, 0.5, 5.0, 150.0
    law = PotentialFieldIBVS(gain=lam, eta=eta, rho0=rho0)
    law.reset(task_for(camera))
    for cMo, near in ((mpcvs.pose([0.13, 0.02, 0.55], rpy_deg=[0, 0, 20]), True),
                      (mpcvs.pose([0.01, 0.0, 0.6], rpy_deg=[0, 0, 20]), False)):
        obs = observe(camera, cMo)
        p, pd = transform_points(cMo, TARGET), transform_points(GOAL, TARGET)
        grad = numpy_border_gradient(obs.pixels, camera, eta, rho0)
        assert (np.abs(grad).max() > 0) == near
        e = (p[:, :2] / p[:, 2:] - pd[:, :2] / pd[:, 2:]).ravel()
        L = point_interaction_matrix(p[:, 0] / p[:, 2], p[:, 1] / p[:, 2], p[:, 2])
        expected = -np.linalg.pinv(L) @ (lam * e + grad)
        command = law.step(obs)
        np.testing.assert_allclose(command.control, expected, rtol=1e-9, atol=1e-12)
        if not near:  # far from the border it is IBVS
            ibvs = mpcvs.IBVS(gain=lam)
            ibvs.reset(task_for(camera))
            np.testing.assert_allclose(command.control, ibvs.step(obs).control, atol=1e-12)


def test_potential_keeps_the_features_in_view_on_most_generated_turns(seed002_camera):
    """The border potential beyond border-potential: squares of 0.36-0.45 m at 0.45-0.55 m turned by
    60-110 degrees about the optical axis (fixed seed). IBVS with the desired L loses the features on
    every one; the potential keeps them in view and converges on 21 of 24. It is a repulsion, not a
    guarantee: the three it loses, reported left_image, start with a turn above 100 degrees and a
    corner within 90 px of the border (README's border-potential row says so)."""
    rng = np.random.default_rng(5)
    for _ in range(5):   # five pairs drawn and dropped: the counts below were measured on the draws after them
        rng.uniform(0.1, 0.4), rng.uniform(0.3, 1.5)
    kept, lost = 0, []
    for _ in range(24):
        side, z, turn = rng.uniform(0.36, 0.45), rng.uniform(0.45, 0.55), rng.uniform(60, 110)
        scenario = mpcvs.Scenario(name="turn", camera=seed002_camera, target_points=mpcvs.square_target(side),
                                  initial_pose=mpcvs.pose([0, 0, z], rpy_deg=[0, 0, turn]),
                                  desired_pose=mpcvs.pose([0, 0, z]),
                                  constraints=mpcvs.Constraints(max_linear=0.5, max_angular=1.0),
                                  simulation=mpcvs.SimulationSettings(stop_on_lost=True))
        assert mpcvs.simulate(scenario, make_controller("ibvs-desired")).meta["outcome"] == "left_image"
        run = mpcvs.simulate(scenario, make_controller("ibvs-potential-desired"))
        if run.converged:
            kept += 1
            assert seed002_camera.border_distance(run.pixels.reshape(-1, 2)).min() > 0
        else:
            assert run.meta["outcome"] == "left_image", run.meta["message"]
            lost.append((turn, seed002_camera.border_distance(scenario.initial_pixels()).min()))
    assert kept == 21, lost
    assert all(t > 100 and start < 90 for t, start in lost), lost


def test_potential_keeps_the_features_in_view_where_desired_matrix_ibvs_loses_them(problems_dir):
    scenario = mpcvs.load_scenario(problems_dir / "border-potential.toml")
    assert mpcvs.simulate(scenario, make_controller("ibvs-desired")).meta["outcome"] == "left_image"
    run = mpcvs.simulate(scenario, make_controller("ibvs-potential-desired"))
    assert run.converged, run.meta["message"]
    assert scenario.camera.border_distance(run.pixels.reshape(-1, 2)).min() > 5.0
    with pytest.raises(mpcvs.ConfigurationError, match="rho0"):
        law = PotentialFieldIBVS(rho0=600.0)
        law.reset(task_for(scenario.camera))
