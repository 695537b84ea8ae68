"""The dots' ellipses measured in the loop (issue 18, item 2): the dot tracker's moments through
the image sensor, :class:`~mpcvs.measurement.Measurement`, :class:`~mpcvs.servo.Servo` and the
:class:`~mpcvs.controller.Observation` (need ``"moments"``) to :class:`EllipseFeatures` of a dot,
against the true ellipses, and the classical law servoed on them from rendered frames."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mpcvs
from mpcvs import PinholeCamera, pose
from mpcvs.errors import ConfigurationError
from mpcvs.features.ellipse import Circle, EllipseFeatures, conic_ellipse, ellipse_from_pixels
from mpcvs.measurement import Measurement
from mpcvs.registry import make_controller
from mpcvs.sim.harness import scenario_servo
from mpcvs.world.image_sensor import CapturedTruth, ImageSource, SensorSettings
from mpcvs.world.render import Imaging

CAMERA = PinholeCamera(800.0, 800.0, 320.0, 240.0, 640, 480)
POINTS = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
RADII = (0.06, 0.04, 0.04, 0.04)  # dot_radius 0.04, the first dot 1.5 times larger


def _dots(cMo: np.ndarray) -> list[np.ndarray]:
    return [Circle(tuple(p), (0.0, 0.0, 1.0), r).ellipse(cMo) for p, r in zip(POINTS, RADII)]


def test_ellipse_from_pixels_is_the_linear_image_of_the_moments() -> None:
    """With skew, against an independent route: the conic of the normalized ellipse mapped to
    pixels by K has the pixel ellipse's centre and moments (conic_ellipse of K^-T Q K^-1)."""
    camera = PinholeCamera(800.0, 760.0, 320.0, 240.0, 640, 480, skew=12.0)
    s = np.array([0.05, -0.03, 4e-4, 1e-4, 2.5e-4])  # x_g, y_g, n20, n11, n02
    n = np.array([[s[2], s[3]], [s[3], s[4]]])
    m = np.linalg.inv(n) / 4.0  # region (p - p_g)^T M (p - p_g) <= 1: second moments N = M^-1 / 4
    q = np.block([[m, -(m @ s[:2])[:, None]], [-(m @ s[:2])[None, :], np.array([[s[:2] @ m @ s[:2] - 1.0]])]])
    k_inv = np.linalg.inv(camera.matrix)
    pixel = np.array(conic_ellipse((k_inv.T @ q @ k_inv).tolist()))
    assert np.allclose(ellipse_from_pixels(pixel[None], camera)[0], s, rtol=1e-9, atol=1e-12)
    assert np.isnan(ellipse_from_pixels(np.full((1, 5), np.nan), camera)).all()


@pytest.mark.parametrize("blur", [0.0, 0.6])
def test_measured_dot_ellipses_are_the_true_ones_over_24_poses(blur: float) -> None:
    """The image sensor's dot ellipses (tracked moments, blur taken off) through
    ellipse_from_pixels: 24 random poses at 0.5-0.9 m, tilted up to 30 degrees, every dot
    within 0.02 px of the true centre and its n_ij within 1 % of the largest (measured: 0.0044 px,
    0.12 %; with a 0.6 px blur taken off, 0.0044 px, 0.33 %)."""
    settings = SensorSettings(kind="image", detector="dots", dot_radius=0.04, imaging=Imaging(blur_sigma=blur))
    source = ImageSource.from_settings(settings, CAMERA, POINTS, {})
    rng = np.random.default_rng(18)
    worst_centre, worst_moment, tried = 0.0, 0.0, 0
    while tried < 24:
        cMo = pose([rng.uniform(-0.04, 0.04), rng.uniform(-0.03, 0.03), rng.uniform(0.5, 0.9)],
                   rpy_deg=rng.uniform([-30, -30, -180], [30, 30, 180]))
        true = _dots(cMo)
        centres = CAMERA.to_pixels(np.array([t[:2] for t in true]))
        extent = np.array([2.0 * np.sqrt(max(t[2], t[4])) * CAMERA.fx for t in true])  # the larger semi-axis
        if (CAMERA.border_distance(centres) - extent).min() < 5:
            continue
        tried += 1
        source.detector.reset()
        source.measure(cMo)
        got = ellipse_from_pixels(source.moments, CAMERA)
        assert np.isfinite(got).all()
        for g, t in zip(got, true):
            worst_centre = max(worst_centre, float(np.abs(g[:2] - t[:2]).max() * CAMERA.fx))
            worst_moment = max(worst_moment, float(np.abs(g[2:] - t[2:]).max() / np.abs(t[2:]).max()))
    print(f"blur {blur}: centre {worst_centre:.4f} px, moments {worst_moment:.4f}")
    assert worst_centre < 0.02 and worst_moment < 0.01, (worst_centre, worst_moment)
    assert worst_centre > 1e-5  # measured, not the truth


def test_the_servo_passes_the_moments_the_features_declare_and_the_law_servoes_on_them(problems_dir) -> None:
    """IBVS on circle-ellipse-images declares exactly pose and moments; its error is the measured
    ellipses minus the goal's (Observation.moments normalized with the task's camera), and without
    measured moments (the ideal sensor) the ellipses of the pose estimate; a law on points is not
    given the moments (NaN)."""
    scenario = mpcvs.load_scenario(problems_dir / "circle-ellipse-images.toml")
    servo = scenario_servo(scenario, make_controller("ibvs-current"))
    assert servo.needs == {"pose", "moments"}
    cMo = pose([0.03, -0.02, 0.8], rpy_deg=[8, -5, 20])
    pixels = CAMERA.project((cMo[:3, :3] @ POINTS.T).T + cMo[:3, 3])
    true = np.array(_dots(cMo))
    goal = np.concatenate(_dots(servo.task.cdMo))
    moments = np.column_stack([CAMERA.to_pixels(true[:, :2]),
                               true[:, 2] * 800.0 ** 2, true[:, 3] * 800.0 ** 2, true[:, 4] * 800.0 ** 2])
    moments[:, 2:] *= 1.01  # 1 % off the truth: the error must be the measured one, not the pose's
    out = servo.step(Measurement(0.0, pixels, moments=moments))
    measured = ellipse_from_pixels(moments, CAMERA)
    assert np.allclose(out.observation.moments, measured, rtol=1e-12, atol=0)
    law = servo.controller
    assert np.allclose(law.last_error, measured.reshape(-1) - goal, rtol=0, atol=1e-12)
    out = servo.step(Measurement(0.1, pixels))
    assert np.isnan(out.observation.moments).all()
    assert np.allclose(law.last_error, true.reshape(-1) - goal, rtol=0, atol=1e-8)  # PnP on exact pixels
    lost = servo.step(Measurement(0.2, np.where([[True], [False], [True], [True]], pixels, np.nan), moments=moments))
    assert np.isnan(lost.observation.moments[1]).all() and np.isfinite(lost.observation.moments[[0, 2, 3]]).all()
    # the pose tracked on the three dots left (P3P nearest the last PnP pose, exact here) gives the
    # plane of every row and the lost dot's ellipse; the others are the measured ones
    assert lost.status == "ok" and np.isfinite(lost.control).all()
    expected = measured.reshape(-1) - goal
    expected[5:10] = true[1] - goal[5:10]
    assert np.allclose(law.last_error, expected, rtol=0, atol=1e-8)
    servo.reset()  # no earlier pose: three dots give none, so no plane (A, B, C) for any row
    lost = servo.step(Measurement(0.3, np.where([[True], [False], [True], [True]], pixels, np.nan), moments=moments))
    assert lost.status == "insufficient_features" and np.isfinite(lost.control).all()

    on_points = scenario_servo(mpcvs.load_scenario(problems_dir / "seed002-four-points.toml"),
                               make_controller("ibvs-current"))
    assert "moments" not in on_points.needs


def test_a_dot_ellipse_names_its_dot() -> None:
    with pytest.raises(ConfigurationError, match="dot = -1"):
        EllipseFeatures(Circle(), dot=-1)
    with pytest.raises(ConfigurationError, match="dot = 4: the target has 4 points"):
        EllipseFeatures(Circle(), dot=4).dimension(4)


def test_ibvs_converges_from_measured_dot_ellipses_in_rendered_frames(problems_dir) -> None:
    """circle-ellipse-images (four dots' ellipses measured in noisy, blurred frames): IBVS converges
    (every point within 1 px), with every step's status ok."""
    scenario = mpcvs.load_scenario(problems_dir / "circle-ellipse-images.toml")
    run = mpcvs.simulate(scenario, make_controller("ibvs-current:gain=1"))
    assert run.meta["outcome"] == "converged", run.meta["message"]
    status = np.asarray(run.status)
    assert set(status[status != ""]) == {"ok"}  # the step that converged records no command


@pytest.mark.parametrize("spec", ["ibvs-current", "nmpc-ipopt"])
def test_on_measured_ellipses_a_controller_reads_exactly_what_it_declares(spec, problems_dir) -> None:
    """Frames rendered along a run of circle-ellipse-images: the observation carries only what the
    controller declares (the rest NaN), and a twin given every field at its true value (the true
    depths, points and pose, the measured moments) commands the same, bit for bit. The predictive
    controller's global model predicts the pose: the ellipses it servoes are those of the predicted
    pose, so its problem does not read the moments (its classical fallback declares them)."""
    scenario = mpcvs.load_scenario(problems_dir / "circle-ellipse-images.toml")
    servo = scenario_servo(scenario, make_controller(spec))
    twin = make_controller(spec)
    twin.reset(servo.task)
    source = ImageSource.from_settings(scenario.sensor, scenario.camera, scenario.target_points,
                                       {"shot": np.random.default_rng(1), "read": np.random.default_rng(2)})
    plant, truth = scenario.plant(), CapturedTruth(np.zeros(4), np.eye(4))
    for estimator in (servo.depth, servo.pose):
        estimator.bind(truth) if hasattr(estimator, "bind") else None
    applied, dt = np.zeros(6), scenario.simulation.dt
    for k in range(3):
        wMc = plant.camera_pose()
        cMo = np.linalg.inv(wMc) @ plant.target_pose()
        truth.cMo, truth.depths = cMo, ((cMo[:3, :3] @ scenario.target_points.T).T + cMo[:3, 3])[:, 2]
        pixels, visible, _ = source.measure(cMo)
        m = Measurement(k * dt, pixels, visible, wMc=wMc, applied_control=applied, moments=source.moments)
        out = servo.step(m)
        seen = out.observation
        points = (cMo[:3, :3] @ scenario.target_points.T).T + cMo[:3, 3]
        full = dataclasses.replace(
            seen, depths=points[:, 2] if "depth" not in servo.needs else seen.depths,
            cMo=cMo if "pose" not in servo.needs else seen.cMo,
            points=points if "points" not in servo.needs else seen.points, wMc=wMc.copy(),
            previous_control=applied.copy(), moments=ellipse_from_pixels(source.moments, servo.task.camera))
        for name, need in (("depths", "depth"), ("cMo", "pose"), ("points", "points"), ("moments", "moments")):
            if need not in servo.needs:
                assert np.isnan(getattr(seen, name)).all(), name
        expected = twin.step(full)
        assert np.array_equal(out.control, expected.control), (k, out.command.message)
        applied, _, _ = plant.apply(out.control, applied, dt)
    assert {"pose", "moments"} <= servo.needs


@pytest.mark.slow
def test_nmpc_converges_on_circle_ellipse_images(problems_dir) -> None:
    """The predictive controller on the same frames (PnP on the tracked centroids; the ellipses of
    the predicted pose): converges, every point within 1 px (measured: at 5.1 s; 18-35 s wall)."""
    scenario = mpcvs.load_scenario(problems_dir / "circle-ellipse-images.toml")
    run = mpcvs.simulate(scenario, make_controller("nmpc-ipopt"))
    assert run.meta["outcome"] == "converged", run.meta["message"]


def test_measured_moments_are_checked_and_cleared_where_not_visible() -> None:
    """Measurement.moments: an error naming the field for a wrong shape; NaN for a point not visible."""
    pixels = np.array([[10.0, 20.0], [30.0, 40.0], [np.nan, np.nan]])
    with pytest.raises(ConfigurationError, match=r"(?s)measurement.moments = .*must have shape \(3, 5\)"):
        Measurement(0.0, pixels, moments=np.zeros((3, 3)))
    m = Measurement(0.0, pixels, moments=np.ones((3, 5)))
    assert np.isfinite(m.moments[:2]).all() and np.isnan(m.moments[2]).all()
