"""Rendered frames and the detectors and trackers that read them (mpcvs.world)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpcvs import PinholeCamera, pose
from mpcvs.errors import ConfigurationError
from mpcvs.features.ellipse import Circle
from mpcvs.geometry import transform_points
from mpcvs.world.detectors import AprilTagDetector
from mpcvs.world.render import (Imaging, Renderer, apriltag_texture, checkerboard_texture, dots_texture, image_texture,
                                texture_homography)
from mpcvs.world.trackers import DotTracker, KltTracker

CAMERA = PinholeCamera(800.0, 800.0, 320.0, 240.0, 640, 480)
TAG = apriltag_texture(0.1)


def random_tag_poses(count: int, seed: int, texture=TAG, min_span: float = 40.0):
    """Random poses with the whole texture in the image and its points spanning > min_span px."""
    rng = np.random.default_rng(seed)
    poses = []
    while len(poses) < count:
        z = rng.uniform(0.3, 1.6)
        cMo = pose([rng.uniform(-0.25, 0.25) * z, rng.uniform(-0.2, 0.2) * z, z],
                   rpy_deg=rng.uniform([-50, -50, -180], [50, 50, 180]))
        outline = CAMERA.project(transform_points(cMo @ texture.oMt, texture.outline()))
        true = CAMERA.project(transform_points(cMo, texture.points))
        if CAMERA.border_distance(outline).min() > 2 and np.ptp(true, axis=0).max() > min_span:
            poses.append(cMo)
    return poses


def corner_errors(renderer: Renderer, poses) -> np.ndarray:
    detector = AprilTagDetector(4, {0: (0, 1, 2, 3)})
    errors = []
    for cMo in poses:
        detector.reset()
        detector.detect(renderer.render(cMo))
        assert detector.visible.all()
        errors.append(detector.pixels - CAMERA.project(transform_points(cMo, TAG.points)))
    return np.array(errors)


def test_homography_maps_the_texture_corners_onto_their_projection() -> None:
    cMo = pose([0.02, -0.01, 0.6], rpy_deg=[25, -10, 40])
    h = texture_homography(CAMERA, cMo @ TAG.oMt, TAG, supersample=1)
    rows, cols = TAG.image.shape
    # the outer edge of the texture: OpenCV pixel (-0.5, -0.5) is the corner of its first pixel
    edge = np.array([[-0.5, -0.5, 1], [cols - 0.5, -0.5, 1], [cols - 0.5, rows - 0.5, 1], [-0.5, rows - 0.5, 1]])
    mapped = (h @ edge.T).T
    mapped = mapped[:, :2] / mapped[:, 2:] + 0.5
    np.testing.assert_allclose(mapped, CAMERA.project(transform_points(cMo, TAG.outline())), atol=1e-9)


def test_apriltag_corners_within_0_3_px_rms_over_50_random_poses() -> None:
    errors = corner_errors(Renderer(CAMERA, [TAG]), random_tag_poses(50, seed=7))
    rms = np.sqrt((errors ** 2).sum(axis=2).mean())
    assert rms <= 0.3, rms
    assert np.sqrt((errors ** 2).sum(axis=2).mean(axis=1)).max() < 0.5


def test_tag_edge_lines_pass_through_the_true_corners() -> None:
    detector = AprilTagDetector(4, {0: (0, 1, 2, 3)})
    for cMo in random_tag_poses(10, seed=4):
        detector.reset()
        detector.detect(Renderer(CAMERA, [TAG]).render(cMo))
        lines = detector.edge_lines()[0]
        true = np.column_stack([CAMERA.project(transform_points(cMo, TAG.points)), np.ones(4)])
        # edge i holds corners i and i + 1: their distances to it (px)
        assert np.abs(np.einsum("ij,ij->i", lines, true)).max() < 0.3
        assert np.abs(np.einsum("ij,ij->i", lines, np.roll(true, -1, axis=0))).max() < 0.3


def test_corner_error_grows_smoothly_with_the_image_noise() -> None:
    poses = random_tag_poses(12, seed=3)
    levels = [0.0, 2.0, 5.0, 10.0]
    rms = []
    for read_noise in levels:
        streams = {"shot": np.random.default_rng(1), "read": np.random.default_rng(2)}
        renderer = Renderer(CAMERA, [TAG], Imaging(read_noise=read_noise * 5.0), streams)  # grey levels * 1/gain
        rms.append(np.sqrt((corner_errors(renderer, poses) ** 2).sum(axis=2).mean()))
    assert all(b > 0.9 * a for a, b in zip(rms, rms[1:])), rms  # monotone up to a 10 % tolerance
    assert rms[-1] > 1.5 * rms[0], rms
    assert rms[-1] < 1.0, rms  # smooth: no jump to a failed detection


def test_several_targets_parts_outside_and_behind() -> None:
    left = apriltag_texture(0.08, 1, offset=(-0.1, 0.0))
    right = apriltag_texture(0.08, 2, offset=(0.1, 0.0))
    renderer = Renderer(CAMERA, [left, right])
    detector = AprilTagDetector(8, {1: (0, 1, 2, 3), 2: (4, 5, 6, 7)})
    points = np.vstack([left.points, right.points])
    cMo = pose([0.0, 0.0, 0.6], rpy_deg=[10, 15, 5])
    detector.detect(renderer.render(cMo))
    assert detector.visible.all()
    np.testing.assert_allclose(detector.pixels, CAMERA.project(transform_points(cMo, points)), atol=0.5)
    # one tag out of the image: that one is not visible, the other is
    detector.reset()
    shifted = pose([0.2, 0.0, 0.6])
    frame = renderer.render(shifted)
    detector.detect(frame)
    assert detector.visible[:4].all() and not detector.visible[4:].any()
    assert np.isnan(detector.pixels[4:]).all()
    # the target behind the camera: nothing drawn
    behind = pose([0.0, 0.0, -0.6])
    assert (renderer.render(behind) == renderer.render(behind)[0, 0]).all()
    # half behind: drawn without folding, no exception
    crossing = pose([0.0, 0.0, 0.02], rpy_deg=[0, 80, 0])
    assert renderer.render(crossing).shape == (480, 640)


def test_occluded_tag_is_not_visible() -> None:
    renderer = Renderer(CAMERA, [TAG])
    detector = AprilTagDetector(4, {0: (0, 1, 2, 3)})
    frame = renderer.render(pose([0.0, 0.0, 0.5]))
    frame[200:280, 280:360] = 128  # a patch over the tag's centre
    detector.detect(frame)
    assert not detector.visible.any() and (detector.confidence == 0).all()


def test_dot_centroids_are_the_ellipse_centres() -> None:
    centres = np.array([[-0.06, -0.06, 0], [0.06, -0.06, 0], [0.06, 0.06, 0], [-0.06, 0.06, 0]])
    dots = dots_texture(centres, 0.015)
    renderer = Renderer(CAMERA, [dots])
    rng = np.random.default_rng(5)
    worst_centre, worst_bias, tried = 0.0, 0.0, 0
    while tried < 20:
        cMo = pose([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.4, 0.8)],
                   rpy_deg=rng.uniform([-35, -35, -60], [35, 35, 60]))
        if CAMERA.border_distance(CAMERA.project(transform_points(cMo, centres))).min() < 50:
            continue  # a dot (partly) out of the image
        tried += 1
        tracker = DotTracker(4)
        tracker.detect(renderer.render(cMo))
        assert tracker.visible.all()
        for i, (c, r) in enumerate(zip(centres, dots.radii)):
            xg, yg, n20, n11, n02 = Circle(tuple(c), (0, 0, 1), r).ellipse(cMo)
            image_centre = CAMERA.to_pixels(np.array([[xg, yg]]))[0]
            worst_centre = max(worst_centre, np.linalg.norm(tracker.pixels[i] - image_centre))
            np.testing.assert_allclose(tracker.moments[i], [n20 * 800 ** 2, n11 * 800 ** 2, n02 * 800 ** 2],
                                       rtol=0.06, atol=0.3)
            projected = CAMERA.project(transform_points(cMo, c[None]))[0]
            worst_bias = max(worst_bias, np.linalg.norm(image_centre - projected))
    assert worst_centre < 0.05, worst_centre  # the detected centroid is the ellipse's centre
    # which is not the projected centre: 0.9 px apart at worst here (a 22 mm dot at 0.4 m, tilted 35 deg)
    assert 0.1 < worst_bias < 1.5, worst_bias


def test_dot_tracker_follows_loses_and_finds_again() -> None:
    centres = np.array([[-0.06, -0.06, 0], [0.06, -0.06, 0], [0.06, 0.06, 0], [-0.06, 0.06, 0]])
    renderer = Renderer(CAMERA, [dots_texture(centres, 0.012)])
    tracker = DotTracker(4)
    for k in range(30):
        cMo = pose([0.004 * k, -0.002 * k, 0.6 + 0.005 * k], rpy_deg=[0, 0, 3 * k])
        frame = renderer.render(cMo)
        true = CAMERA.project(transform_points(cMo, centres))
        if 10 <= k < 13:  # dot 1 hidden for three frames
            u, v = np.round(true[1]).astype(int)
            frame[v - 20:v + 20, u - 20:u + 20] = frame.max()  # covered by something white
        tracker.detect(frame)
        expected = np.ones(4, bool)
        if 10 <= k < 13:
            expected[1] = False
        np.testing.assert_array_equal(tracker.visible, expected)
        seen = tracker.visible
        assert np.abs(tracker.pixels[seen] - true[seen]).max() < 0.3  # the order (identity) is kept


def test_dot_tracker_windows_follow_a_fast_motion() -> None:
    """Dots accelerating across the image to 70 px per frame (twice the windows' reach around the
    last position) stay tracked with their identities: each window is centred on the
    constant-velocity prediction, 8 px off at this acceleration (a window around the last position
    loses them all and the tracker starts again at every frame, with zero velocity)."""
    centres = np.array([[-0.04, -0.04, 0], [0.04, -0.04, 0], [0.04, 0.04, 0], [-0.04, 0.04, 0]])
    renderer = Renderer(CAMERA, [dots_texture(centres, 0.008)])
    tracker = DotTracker(4)
    for k in range(10):
        cMo = pose([-0.15 + 0.003 * k ** 2, 0.0, 0.6], rpy_deg=[0, 0, 10])  # 8 px / frame^2 in the image
        tracker.detect(renderer.render(cMo))
        assert tracker.visible.all(), k
        assert np.abs(tracker.pixels - CAMERA.project(transform_points(cMo, centres))).max() < 0.3
    assert np.linalg.norm(tracker._velocity, axis=1).min() > 60  # tracked, not found again


def test_klt_follows_a_moving_tag() -> None:
    renderer = Renderer(CAMERA, [TAG])
    detector = AprilTagDetector(4, {0: (0, 1, 2, 3)})
    tracker = KltTracker(detector)
    worst = 0.0
    for k in range(35):  # the tag leaves the image after that
        cMo = pose([0.003 * k, 0.002 * k, 0.55 - 0.002 * k], rpy_deg=[0.5 * k, -0.3 * k, 1.0 * k])
        tracker.detect(renderer.render(cMo))
        assert tracker.visible.all()
        worst = max(worst, np.abs(tracker.pixels - CAMERA.project(transform_points(cMo, TAG.points))).max())
    assert worst < 1.0, worst


def test_checkerboard_and_bad_input() -> None:
    board = checkerboard_texture(4, 5, 0.03)
    assert board.points.shape == (12, 3)
    frame = Renderer(CAMERA, [board]).render(pose([0, 0, 0.6]))
    assert frame.min() < 30 and frame.max() > 170
    with pytest.raises(ConfigurationError, match="sensor.blur_sigma"):
        Imaging(blur_sigma=-1.0)
    with pytest.raises(ConfigurationError, match="streams"):
        Renderer(CAMERA, [TAG], Imaging(read_noise=1.0))
    with pytest.raises(ConfigurationError, match="layout"):
        AprilTagDetector(4, {0: (0, 1, 2, 4)})


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(0.3, 2.0), st.floats(-60, 60), st.floats(-60, 60),
       st.floats(-180, 180))
def test_texture_homography_is_the_projection_of_the_plane(x, y, z, roll, pitch, yaw) -> None:
    cMo = pose([x, y, z], rpy_deg=[roll, pitch, yaw])
    texture = apriltag_texture(0.1, offset=(0.02, -0.01))
    for k in (1, 3):
        h = texture_homography(CAMERA, cMo @ texture.oMt, texture, supersample=k)
        rows, cols = texture.image.shape
        pixels = np.array([[0.0, 0.0], [cols - 1.0, 0.0], [17.3, 55.1], [cols - 1.0, rows - 1.0]])
        mapped = np.column_stack([pixels, np.ones(4)]) @ h.T
        metric = np.column_stack([pixels, np.ones(4)]) @ texture.scale.T  # texture plane (x, y, 1)
        points = np.column_stack([metric[:, :2], np.zeros(4)]) @ texture.oMt[:3, :3].T + texture.oMt[:3, 3]
        expected = CAMERA.project(transform_points(cMo, points)) * k - 0.5  # OpenCV pixels of the k x frame
        np.testing.assert_allclose(mapped[:, :2] / mapped[:, 2:], expected, rtol=1e-9, atol=1e-7)


def test_image_file_texture(tmp_path) -> None:
    import cv2

    picture = np.zeros((60, 90), np.uint8)
    picture[:, 45:] = 255  # left half black, right half white
    cv2.imwrite(str(tmp_path / "picture.png"), picture)
    texture = image_texture(tmp_path / "picture.png", 0.3)
    assert texture.size == pytest.approx((0.3, 0.2))
    frame = Renderer(CAMERA, [texture]).render(pose([0, 0, 1.0]))
    # the black/white edge is the texture's vertical centre line: at u = u0 in a fronto-parallel view
    row = frame[240].astype(float)
    edge = np.flatnonzero(np.diff(row > (row.min() + row.max()) / 2))
    assert abs(edge[0] + 1.0 - 320.0) <= 1.0
    with pytest.raises(ConfigurationError, match="texture.path"):
        image_texture(tmp_path / "missing.png", 0.3)


@pytest.mark.parametrize("background", [0.02, 0.5])
def test_shot_noise_has_the_poisson_mean_and_variance(background: float) -> None:
    """A frame of the background alone (the tag behind the camera), 1000 electrons from white:
    19.6 electrons (drawn from the Poisson law) and 502 (its normal approximation) give grey levels of
    mean gain * e and variance gain^2 * e plus the rounding's 1/12, within 2 %."""
    imaging = Imaging(background=background, shot_noise=True)
    renderer = Renderer(CAMERA, [apriltag_texture(0.1)], imaging, {"shot": np.random.default_rng(4),
                                                                   "read": np.random.default_rng(5)})
    frame = renderer.render(pose([0.0, 0.0, -0.5])).astype(float)
    mean_electrons = imaging.exposure * round(255 * background) / 255  # the background is an 8-bit level
    assert frame.mean() == pytest.approx(imaging.gain * mean_electrons, rel=0.02)
    assert frame.var() == pytest.approx(imaging.gain ** 2 * mean_electrons + 1 / 12, rel=0.02)
