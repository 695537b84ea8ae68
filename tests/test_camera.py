"""Pinhole camera: seed 002's intrinsics, pixel <-> normalized coordinates, projection against
OpenCV and the calibration matrix, image bounds and validation."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mpcvs
from mpcvs.camera import normalized_to_pixel, pixel_to_normalized

FEW = settings(max_examples=40, deadline=None)


def test_seed002_physical_intrinsics_give_819_2_pixels(seed002_camera):
    cam = seed002_camera
    assert cam.fx == pytest.approx(819.2, abs=1e-12)
    assert cam.fy == pytest.approx(819.2, abs=1e-12)
    assert (cam.u0, cam.v0, cam.width, cam.height, cam.skew) == (512, 512, 1024, 1024, 0.0)
    np.testing.assert_allclose(cam.matrix, [[819.2, 0, 512], [0, 819.2, 512], [0, 0, 1]], rtol=0, atol=1e-12)


def test_seed002_point_1_normalized_coordinates(seed002_camera):
    """Seed 002: x = (280 - 512) / 819.2 = -0.283, y = (469 - 512) / 819.2 = -0.052."""
    x, y = seed002_camera.to_normalized(np.array([[280.0, 469.0]]))[0]
    assert round(x, 3) == -0.283 and round(y, 3) == -0.052
    assert x == pytest.approx(-232 / 819.2, abs=1e-15)
    assert y == pytest.approx(-43 / 819.2, abs=1e-15)


skewed = mpcvs.PinholeCamera(fx=800.0, fy=760.0, u0=320.5, v0=241.25, width=640, height=480, skew=3.7)


@FEW
@given(x=st.floats(-1.0, 1.0), y=st.floats(-1.0, 1.0))
def test_pixel_normalized_round_trip_with_skew(x, y):
    pixel = skewed.to_pixels(np.array([[x, y]]))[0]
    expected = (skewed.matrix @ np.array([x, y, 1.0]))[:2]
    np.testing.assert_allclose(pixel, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(skewed.to_normalized(pixel[None])[0], [x, y], rtol=0, atol=1e-13)
    # the scalar kernels agree with the array methods
    np.testing.assert_allclose(normalized_to_pixel(x, y, skewed.intrinsics), pixel, rtol=0, atol=1e-12)
    np.testing.assert_allclose(pixel_to_normalized(*pixel, skewed.intrinsics), [x, y], rtol=0, atol=1e-13)


def test_to_normalized_is_the_inverse_calibration_matrix():
    rng = np.random.default_rng(0)
    pixels = rng.uniform(0, 640, size=(20, 2))
    homogeneous = np.c_[pixels, np.ones(20)]
    expected = (np.linalg.inv(skewed.matrix) @ homogeneous.T).T[:, :2]
    np.testing.assert_allclose(skewed.to_normalized(pixels), expected, rtol=0, atol=1e-13)


def test_project_matches_opencv(seed002_camera):
    rng = np.random.default_rng(1)
    points = np.c_[rng.uniform(-0.5, 0.5, (30, 2)), rng.uniform(0.3, 3.0, 30)]
    expected, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), seed002_camera.matrix, None)
    np.testing.assert_allclose(seed002_camera.project(points), expected.reshape(-1, 2), rtol=0, atol=1e-9)


def test_project_with_skew_is_A_P_over_Z_and_back_project_inverts_it():
    rng = np.random.default_rng(2)
    points = np.c_[rng.uniform(-0.5, 0.5, (30, 2)), rng.uniform(0.3, 3.0, 30)]
    homogeneous = (skewed.matrix @ points.T).T
    pixels = skewed.project(points)
    np.testing.assert_allclose(pixels, homogeneous[:, :2] / homogeneous[:, 2:], rtol=0, atol=1e-10)
    np.testing.assert_allclose(skewed.back_project(pixels, points[:, 2]), points, rtol=0, atol=1e-13)


def test_border_distance_and_in_image_with_margin(seed002_camera):
    cam = seed002_camera
    pixels = np.array([[512.0, 512.0],   # centre: 512 px from every border
                       [10.0, 500.0],    # 10 px from the left border
                       [500.0, 1020.0],  # 4 px from the bottom border
                       [-1.0, 500.0],    # 1 px outside on the left
                       [1024.0, 0.0],    # on the corner
                       [300.0, 1030.0]])  # 6 px outside at the bottom
    np.testing.assert_allclose(cam.border_distance(pixels), [512, 10, 4, -1, 0, -6], rtol=0, atol=0)
    np.testing.assert_array_equal(cam.in_image(pixels), [True, True, True, False, True, False])
    np.testing.assert_array_equal(cam.in_image(pixels, margin=10.0), [True, True, False, False, False, False])
    np.testing.assert_array_equal(cam.in_image(pixels, margin=10.5), [True, False, False, False, False, False])


def test_perturbed_camera_applies_the_drawn_errors(seed002_camera):
    df = 1.0 + 0.05 * np.random.default_rng(7).standard_normal(2)
    dc = 3.0 * np.random.default_rng(8).standard_normal(2)
    cam = seed002_camera.perturbed(np.random.default_rng(7), np.random.default_rng(8), 0.05, 3.0)
    np.testing.assert_allclose([cam.fx, cam.fy, cam.u0, cam.v0],
                               [819.2 * df[0], 819.2 * df[1], 512 + dc[0], 512 + dc[1]], rtol=0, atol=1e-12)
    assert (cam.width, cam.height, cam.skew) == (1024, 1024, 0.0)


@pytest.mark.parametrize("field, kwargs", [
    ("fx", dict(fx=0.0)),
    ("fy", dict(fy=-800.0)),
    ("width", dict(width=0)),
    ("height", dict(height=-480)),
    ("u0", dict(u0=math.nan)),
    ("skew", dict(skew=math.inf)),
    ("fx", dict(fx=math.inf)),
])
def test_invalid_camera_raises_configuration_error_naming_the_field(field, kwargs):
    params = dict(fx=800.0, fy=800.0, u0=320.0, v0=240.0, width=640, height=480)
    params.update(kwargs)
    with pytest.raises(mpcvs.ConfigurationError, match=field):
        mpcvs.PinholeCamera(**params)


@pytest.mark.parametrize("focal, density", [(0.0, (102400, 102400)), (-0.008, (102400, 102400)),
                                            (0.008, (102400, 0.0)), (0.008, (-1.0, 102400))])
def test_invalid_physical_camera_raises_configuration_error(focal, density):
    with pytest.raises(mpcvs.ConfigurationError):
        mpcvs.PinholeCamera.from_physical(focal, density, (512, 512), 1024, 1024)
