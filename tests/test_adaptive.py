"""Adaptive depth compensation and the best-guess robust law (seed 003 V-A, V-B, VI-B): the error
goes to zero, the Lyapunov function of the text does not increase, the parameter estimates stay
inside the bound it gives, and the robust law converges inside the stated calibration region."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import mpcvs
from mpcvs.camera import PinholeCamera
from mpcvs.controller import Observation
from mpcvs.errors import ConfigurationError
from mpcvs.geometry import pose_inverse, rotation_from_thetau, transform_points, unit_quaternion
from mpcvs.laws.adaptive import (HomographyAdaptiveLaw, ImageAdaptiveLaw, RobustQuaternionLaw,
                                 calibration_margin, translation_blocks)
from mpcvs.features.points import point_interaction_matrix
from mpcvs.registry import make_controller
from mpcvs.sim.scenario import Estimation


@pytest.fixture(scope="module")
def scenario(problems_dir):
    """adaptive-depth.toml, a feature leaving the image ending the run (the seeds' proofs assume the
    points stay visible: the tests count a loss as the law's failure)."""
    loaded = mpcvs.load_scenario(problems_dir / "adaptive-depth.toml")
    return loaded.with_changes(simulation=replace(loaded.simulation, stop_on_lost=True))


def _truth(scenario, run):
    """Per step: cMo, the points in the camera, the normalized error e and the desired depths."""
    wMc = run.arrays["wMc"][: len(run)]
    cMo = [pose_inverse(m) for m in wMc]
    desired = transform_points(scenario.desired_pose, scenario.target_points)
    return cMo, desired


def test_unit_quaternion_matches_its_rotation():
    rng = np.random.default_rng(0)
    for _ in range(5):
        thetau = rng.uniform(-2, 2, 3)
        r = rotation_from_thetau(thetau)
        q0, qv = unit_quaternion(r)
        sk = np.array([[0, -qv[2], qv[1]], [qv[2], 0, -qv[0]], [-qv[1], qv[0], 0]])
        rebuilt = (q0 ** 2 - qv @ qv) * np.eye(3) + 2 * np.outer(qv, qv) + 2 * q0 * sk
        assert np.allclose(rebuilt, r, atol=1e-12) and q0 >= 0
        # eq. 93 of seed 003 is the transpose: R(q) with -2 q0 [qv]x is the rotation of q^-1
        assert np.allclose((q0 ** 2 - qv @ qv) * np.eye(3) + 2 * np.outer(qv, qv) - 2 * q0 * sk, r.T, atol=1e-12)


def test_translation_blocks_are_eq_21_and_25():
    l_v, l_vw = translation_blocks(0.2, -0.1)
    assert np.allclose(l_v, [[1, 0, -0.2], [0, 1, 0.1], [0, 0, 1]])
    assert np.allclose(l_vw, [[0.2 * -0.1, -(1 + 0.04), -0.1], [1 + 0.01, 0.02, -0.2], [0.1, 0.2, 0]])


def _lyapunov_vb(law, phi):
    """V = 1/2 e_6^T e_6 + 1/(2 gamma) |phi~|^2 per step (mpcvs.laws.adaptive, V-B for N points)."""
    e_6, estimates = np.array(law.reduced_history), np.array(law.history)
    return 0.5 * np.sum(e_6 ** 2, axis=1) + 0.5 / law.adaptation * np.sum((phi - estimates) ** 2, axis=1)


_RNG = np.random.default_rng(22)
#: the guesses the issue names, then random ones (fixed seed) over a decade and a half
VB_GUESSES = [0.3, 1.0, 2.0] + [float(g) for g in np.round(np.exp(_RNG.uniform(np.log(0.25), np.log(4.0), 3)), 3)]


@pytest.mark.parametrize("initial_depth", VB_GUESSES)
def test_image_adaptive_law_error_to_zero_with_bounded_estimates(scenario, initial_depth):
    """From every guess the whole 8-row error goes to zero (not only L_hat^T e), every step ok, V of
    the N-point law does not increase and bounds the estimates."""
    law = ImageAdaptiveLaw(initial_depth=initial_depth)
    run = mpcvs.simulate(scenario, law)
    assert run.meta["outcome"] == "converged", run.meta["message"]
    assert run.meta["metrics"]["non_ok_steps"] == 0
    pixel_error = np.abs(run.arrays["pixels"][len(run) - 1] - scenario.desired_pixels()).max()
    assert pixel_error < scenario.simulation.tolerance_px
    phi = 1.0 / transform_points(scenario.desired_pose, scenario.target_points)[:, 2]
    v = _lyapunov_vb(law, phi)
    assert np.all(np.diff(v) <= 1e-3 * v[0])           # dV/dt = -k e_6^T e_6, up to the Euler steps
    e_6 = np.linalg.norm(law.reduced_history, axis=1)
    assert e_6[-1] < 0.01 * e_6[0]                     # e_6 = C e -> 0
    estimates = np.array(law.history)
    assert np.abs(estimates - phi).max() <= np.sqrt(2 * v[0] * law.adaptation)  # |phi~| <= sqrt(2 gamma V(0))


def _moved(pose, rng):
    """``pose`` moved by a random rotation of up to 15 degrees and a translation of up to 5 cm."""
    delta = np.eye(4)
    delta[:3, :3] = rotation_from_thetau(rng.uniform(-1, 1, 3) * np.radians(15) / np.sqrt(3))
    delta[:3, 3] = rng.uniform(-0.05, 0.05, 3)
    return delta @ pose


def test_image_adaptive_law_converges_from_random_poses_and_guesses(scenario):
    """Random initial poses around the shipped one and random guesses (fixed seed): wherever IBVS with
    the true depth and IBVS with the same constant guess converge (the features stay in the image:
    an overestimated depth makes the first translations large), the adaptive law converges too."""
    rng = np.random.default_rng(2203)
    served = 0
    for _ in range(8):
        case = scenario.with_changes(initial_pose=_moved(scenario.initial_pose, rng))
        guess = float(np.exp(rng.uniform(np.log(0.25), np.log(2.0))))   # from 3.5 m one case leaves the image
        references = (case, case.with_changes(estimation=Estimation(depth=guess)))
        if any(mpcvs.simulate(c, make_controller("ibvs-current")).meta["outcome"] != "converged"
               for c in references):
            continue
        served += 1
        run = mpcvs.simulate(case, ImageAdaptiveLaw(initial_depth=guess))
        assert run.meta["outcome"] == "converged", (guess, run.meta["message"])
    assert served >= 4


def test_image_adaptive_law_reports_when_its_condition_fails(scenario):
    """A large adaptation gain breaks the condition of the proof (C L_hat well conditioned): the run
    does not converge and its steps say so (singular_interaction), never silently ok."""
    law = ImageAdaptiveLaw(adaptation=10.0, initial_depth=0.3)
    run = mpcvs.simulate(scenario, law)
    assert run.meta["outcome"] != "converged"
    assert "singular_interaction" in set(run.arrays["status"][: len(run)])
    with pytest.raises(ConfigurationError, match="initial_depth"):
        ImageAdaptiveLaw(initial_depth=30.0)
    with pytest.raises(ConfigurationError, match="depth_range"):
        ImageAdaptiveLaw(depth_range=(2.0, 1.0))


def test_image_adaptive_interaction_is_eq_11_with_the_true_parameters(scenario):
    """With phi_hat = phi the estimated L of eq. 42 is the point interaction matrix (eq. 11)."""
    law = ImageAdaptiveLaw(initial_depth=0.5)
    task = scenario.servo_task(scenario.camera)
    law.reset(task)
    pixels = scenario.initial_pixels()
    obs = Observation(time=0.0, pixels=pixels, depths=np.full(4, np.nan), cMo=np.full((4, 4), np.nan),
                      points=np.full((4, 3), np.nan), wMc=np.eye(4), previous_control=np.zeros(6))
    command = law.step(obs)
    points = transform_points(scenario.initial_pose, scenario.target_points)
    analytic = point_interaction_matrix(points[:, 0] / points[:, 2], points[:, 1] / points[:, 2], points[:, 2])
    assert np.allclose(command.interaction, analytic, atol=1e-9)
    error = (points[:, :2] / points[:, 2:]).reshape(-1) - scenario.camera.to_normalized(task.desired_pixels).reshape(-1)
    desired = scenario.camera.to_normalized(task.desired_pixels)
    c = np.linalg.pinv(point_interaction_matrix(desired[:, 0], desired[:, 1], np.ones(4)))
    assert np.allclose(command.control, -law.gain * np.linalg.solve(c @ analytic, c @ error), atol=1e-9)


def _lyapunov_va(scenario, run, law):
    """V = z*/2 e_v^T e_v + q_v^T q_v + (1 - q_0)^2 + z~^2 / (2 gamma) per step (seed 003 eq. 28), from
    the true poses of ``run``; and the true z_i*."""
    cMo, desired = _truth(scenario, run)
    z_star = desired[law.point, 2]
    estimates = np.array(law.history)
    v = []
    for k in range(len(estimates)):
        pts = transform_points(cMo[k], scenario.target_points)
        m, ms = pts[law.point] / pts[law.point, 2], desired[law.point] / z_star
        e_v = np.array([m[0] - ms[0], m[1] - ms[1], np.log(pts[law.point, 2] / z_star)])
        q0, qv = unit_quaternion(scenario.desired_pose[:3, :3] @ cMo[k][:3, :3].T)  # c*Rc
        v.append(0.5 * z_star * e_v @ e_v + qv @ qv + (1 - q0) ** 2
                 + (z_star - estimates[k]) ** 2 / (2 * law.adaptation))
    return np.array(v), z_star


def _assert_va_proof_holds(scenario, run, law):
    """What the seed proves on a run whose points stay in the image: every step ok, V does not
    increase (eq. 36, up to the Euler steps), |z~| <= sqrt(2 gamma V(0))."""
    assert run.meta["metrics"]["non_ok_steps"] == 0
    v, z_star = _lyapunov_va(scenario, run, law)
    assert np.all(np.diff(v) <= 1e-3 * v[0])
    assert np.abs(np.array(law.history) - z_star).max() <= np.sqrt(2 * law.adaptation * v[0])
    return v


@pytest.mark.parametrize("initial_depth", [0.2, 1.0])
def test_homography_adaptive_law_error_to_zero_with_bounded_estimate(scenario, initial_depth):
    law = HomographyAdaptiveLaw(k_v=0.5, k_omega=0.5, adaptation=1.0, initial_depth=initial_depth)
    run = mpcvs.simulate(scenario, law)
    assert run.meta["outcome"] == "converged", run.meta["message"]
    v = _assert_va_proof_holds(scenario, run, law)
    assert v[-1] < 0.5 * v[0] or initial_depth != 0.2


def _turned(pose, rng):
    """``pose`` tilted by up to 15 degrees, turned about the optical axis by up to 150 degrees and
    shifted by up to 10 cm (random, ``rng``)."""
    delta = np.eye(4)
    delta[:3, :3] = rotation_from_thetau(np.r_[rng.uniform(-1, 1, 2) * np.radians(15),
                                               rng.uniform(-1, 1) * np.radians(150)])
    delta[:3, 3] = rng.uniform(-0.1, 0.1, 3)
    return delta @ pose


def test_homography_adaptive_law_converges_where_its_points_stay_visible(scenario):
    """Random initial poses (large turns about the optical axis) and random guesses of z* over
    0.25-4 m (fixed seed): V-A either converges, with the seed's proof holding along the run (every
    step ok, V non-increasing, the estimate bounded), or a feature leaves the image -- the proof
    assumes the points stay visible, and the law does not keep them in -- which the run reports
    (``left_image``), never a silent time limit. Here it converges wherever IBVS with the true depth
    does; test_homography_adaptive_law_can_lose_the_points_where_ibvs_converges shows it need not."""
    rng = np.random.default_rng(2)
    outcomes = []
    while len(outcomes) < 6:
        try:
            case = scenario.with_changes(initial_pose=_turned(scenario.initial_pose, rng))
        except mpcvs.errors.ScenarioError:   # a draw with the target outside the first image
            continue
        law = HomographyAdaptiveLaw(initial_depth=float(np.exp(rng.uniform(np.log(0.25), np.log(4.0)))))
        run = mpcvs.simulate(case, law)
        reference = mpcvs.simulate(case, make_controller("ibvs-current")).meta["outcome"]
        outcomes.append((reference, run.meta["outcome"]))
        assert run.meta["outcome"] in ("converged", "left_image"), run.meta["message"]
        if run.meta["outcome"] == "converged":
            _assert_va_proof_holds(case, run, law)
        else:
            assert reference != "converged", outcomes
    assert sum(va == "converged" for _, va in outcomes) >= 4, outcomes
    assert ("converged", "converged") in outcomes and any(va == "left_image" for _, va in outcomes), outcomes


def test_homography_adaptive_law_can_lose_the_points_where_ibvs_converges(scenario):
    """A 141 degree turn about the optical axis (tilted 19 degrees, 15 cm off): IBVS with the true
    depth converges; V-A, which moves point i on a straight line and turns the camera about it,
    carries another point out of the image within a second when it servoes point 0 (the run says
    ``left_image``), and converges when it servoes point 2."""
    initial = mpcvs.pose([-0.151, 0.083, 0.702], rpy_deg=(0, 0, 0))
    initial[:3, :3] = rotation_from_thetau(np.radians([-16.3, -9.4, 141.2]))
    case = scenario.with_changes(initial_pose=initial)
    assert mpcvs.simulate(case, make_controller("ibvs-current")).meta["outcome"] == "converged"
    lost = mpcvs.simulate(case, HomographyAdaptiveLaw(point=0, initial_depth=1.22))
    assert lost.meta["outcome"] == "left_image" and lost.time[-1] < 1.0, lost.meta["message"]
    law = HomographyAdaptiveLaw(point=2, initial_depth=1.22)
    run = mpcvs.simulate(case, law)
    assert run.meta["outcome"] == "converged", run.meta["message"]
    _assert_va_proof_holds(case, run, law)


def test_robust_law_converges_inside_the_stated_region(scenario):
    cam = scenario.camera
    for focal, du, dv in [(0.7, 0, 0), (1.4, 0, 0), (0.8, 80, -60), (1.3, -100, 50)]:
        guess = PinholeCamera(fx=cam.fx * focal, fy=cam.fy * focal * 1.05, u0=cam.u0 + du, v0=cam.v0 + dv,
                              width=cam.width, height=cam.height)
        assert calibration_margin(cam, guess) > 0.3      # lambda_min(A~ + A~^T)/2 >= lambda_0
        run = mpcvs.simulate(scenario, RobustQuaternionLaw(k_v=1.0, k_omega=1.0, guess=guess))
        assert run.meta["outcome"] == "converged", (focal, du, dv, run.meta["message"])


def test_robust_law_fails_far_outside_the_region(scenario):
    cam = scenario.camera
    guess = PinholeCamera(fx=cam.fx, fy=cam.fy * 0.2, u0=cam.u0 + 5000, v0=cam.v0 - 2500,
                          width=cam.width, height=cam.height)
    assert calibration_margin(cam, guess) < -1
    run = mpcvs.simulate(scenario, RobustQuaternionLaw(k_v=1.0, k_omega=1.0, guess=guess))
    assert run.meta["outcome"] != "converged"


def test_calibration_margin_closed_form():
    cam = PinholeCamera(fx=800.0, fy=800.0, u0=512.0, v0=512.0, width=1024, height=1024)
    guess = PinholeCamera(fx=400.0, fy=400.0, u0=512.0, v0=512.0, width=1024, height=1024)
    assert calibration_margin(cam, guess) == pytest.approx(1.0)   # A~ = diag(2, 2, 1)
    assert calibration_margin(cam, cam) == pytest.approx(1.0)


def test_adaptive_laws_registered_and_report_bad_input(scenario):
    for spec in ("adaptive-homography", "adaptive-ibvs", "robust-quaternion"):
        law = make_controller(spec)
        law.reset(scenario.servo_task(scenario.camera))
        pixels = scenario.initial_pixels()
        pixels[2] = np.nan
        obs = Observation(time=0.0, pixels=pixels, depths=np.full(4, np.nan), cMo=np.full((4, 4), np.nan),
                          points=np.full((4, 3), np.nan), wMc=np.eye(4), previous_control=np.zeros(6))
        command = law.step(obs)  # three visible points: no homography
        assert command.status == "insufficient_features" and np.array_equal(command.control, np.zeros(6))
        obs.pixels = np.tile(scenario.initial_pixels()[:1], (4, 1))   # degenerate: all in one place
        obs.visible = np.ones(4, bool)
        command = law.step(obs)
        assert command.status == "invalid_input" and np.all(np.isfinite(command.control))
    with pytest.raises(ConfigurationError, match="adaptation"):
        make_controller("adaptive-ibvs:adaptation=-1")
    with pytest.raises(ConfigurationError, match="k_v"):
        make_controller("robust-quaternion:k_v=0")


LINES = (((0, 1), (3, 2)), ((0, 3), (1, 2)), ((0, 4), (1, 5)), ((0, 6), (4, 7)))


def test_robust_law_with_vanishing_points_uses_the_texts_rotation_estimate(problems_dir):
    """q_hat_v = mu A~ q_v (eq. 59) and e_hat = A~ e (eq. 67) at one step, then convergence inside
    the region and failure far outside (vanishing-box)."""
    box = mpcvs.load_scenario(problems_dir / "vanishing-box.toml")
    cam = box.camera
    guess = PinholeCamera(fx=cam.fx * 1.3, fy=cam.fy * 0.8, u0=cam.u0 + 60, v0=cam.v0 - 40,
                          width=cam.width, height=cam.height)
    law = RobustQuaternionLaw(k_v=1.0, k_omega=1.0, guess=guess, lines=LINES)
    law.reset(box.servo_task(cam))
    obs = Observation(time=0.0, pixels=box.initial_pixels(), depths=np.full(8, np.nan),
                      cMo=np.full((4, 4), np.nan), points=np.full((8, 3), np.nan), wMc=np.eye(4),
                      previous_control=np.zeros(6))
    command = law.step(obs)
    a_tilde = np.linalg.solve(guess.matrix, cam.matrix)
    _, qv = unit_quaternion(box.desired_pose[:3, :3] @ box.initial_pose[:3, :3].T)   # c*Rc
    expected = np.linalg.norm(qv) / np.linalg.norm(a_tilde @ qv) * a_tilde @ qv
    assert np.allclose(command.control[3:], -law.k_omega * expected, atol=1e-9)
    pts, pts_star = (transform_points(p, box.target_points)[0] for p in (box.initial_pose, box.desired_pose))
    e = pts / pts_star[2] - pts_star / pts_star[2]                                 # eq. 66
    assert np.allclose(command.control[:3], law.k_v * a_tilde @ e, atol=1e-9)
    for g, converges in ((guess, True),
                         (PinholeCamera(fx=cam.fx, fy=cam.fy * 0.2, u0=cam.u0 + 500, v0=cam.v0 - 250,
                                        width=cam.width, height=cam.height), True),
                         (PinholeCamera(fx=cam.fx, fy=cam.fy, u0=cam.u0 + 4000, v0=cam.v0 - 2000,
                                        width=cam.width, height=cam.height), False)):
        assert (calibration_margin(cam, g) > 0) == converges
        run = mpcvs.simulate(box, RobustQuaternionLaw(k_v=1.0, k_omega=1.0, guess=g, lines=LINES), duration=25.0)
        assert (run.meta["outcome"] == "converged") == converges, run.meta["message"]
