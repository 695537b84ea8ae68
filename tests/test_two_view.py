"""Two-view geometry (mpcvs.vision.homography, .essential) against a simulated camera.

A target (planar: a 0.2 m square plus up to 4 random points of its plane; or non-planar: 30
random points of a 0.6 m cube) is seen from two random poses (tilt up to 40 degrees, depth 0.5-2 m, every point in
front and inside a 640 x 480 image, f = 800 px). The references are computed here from the poses:
R = cRc* and x_f = c_t_c* from cMc* = cMo (c*Mo)^-1, n* = c*Ro e_z with d* = n*.c*to > 0, and
alpha_i = z*_i / z_i from the points in both camera frames (seed 003, eq. 2-5).
"""

from __future__ import annotations

import numpy as np
import pytest

from mpcvs.camera import PinholeCamera
from mpcvs.errors import GeometryError
from mpcvs.geometry import homogeneous, pose_inverse, rotation_from_thetau, transform_points
from mpcvs.vision import (
    decompose_homography,
    essential_from_pixels,
    estimate_homography,
    estimate_pose,
    homography_from_pixels,
)

CAMERA = PinholeCamera(fx=800.0, fy=800.0, u0=320.0, v0=240.0, width=640, height=480)
SQUARE = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
NOISE_PX = (0.1, 0.3, 1.0, 3.0)
NOISE_SEEDS = range(40)


def random_rotation(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    axis = rng.normal(size=3)
    return rotation_from_thetau(axis / np.linalg.norm(axis) * np.deg2rad(rng.uniform(0, max_deg)))


def random_view(rng: np.random.Generator, points: np.ndarray) -> np.ndarray:
    """cMo with a tilt up to 40 deg, depth 0.5-2 m, every point in front and in the image."""
    for _ in range(1000):
        depth = rng.uniform(0.5, 2.0)
        c_m_o = homogeneous(random_rotation(rng, 40.0),
                            np.array([*rng.uniform(-0.15, 0.15, 2) * depth, depth]))
        in_cam = transform_points(c_m_o, points)
        if np.all(in_cam[:, 2] > 0.1) and np.all(CAMERA.in_image(CAMERA.project(in_cam), 5.0)):
            return c_m_o
    raise RuntimeError("no view found")


def planar_target(rng: np.random.Generator) -> np.ndarray:
    extra = rng.integers(0, 5)
    return np.vstack([SQUARE, np.column_stack([rng.uniform(-0.1, 0.1, (extra, 2)), np.zeros(extra)])])


def scene(seed: int, planar: bool = True):
    """Target points, both poses, both images and the reference quantities of seed 003."""
    rng = np.random.default_rng(seed)
    obj = planar_target(rng) if planar else rng.uniform(-0.3, 0.3, (30, 3))
    c_m_o, cd_m_o = random_view(rng, obj), random_view(rng, obj)
    cur, des = transform_points(c_m_o, obj), transform_points(cd_m_o, obj)
    c_m_cd = c_m_o @ pose_inverse(cd_m_o)
    normal = cd_m_o[:3, 2]
    d_star = float(normal @ cd_m_o[:3, 3])
    if d_star < 0:
        normal, d_star = -normal, -d_star
    ref = dict(R=c_m_cd[:3, :3], x=c_m_cd[:3, 3], t_over_d=c_m_cd[:3, 3] / d_star, n=normal,
               alpha=des[:, 2] / cur[:, 2])
    return obj, CAMERA.project(cur), CAMERA.project(des), ref


def rotation_angle(r1: np.ndarray, r2: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(r1.T @ r2) - 1) / 2, -1, 1)))


# --------------------------------------------------------------------------- exact data

@pytest.mark.parametrize("seed", range(60))
def test_homography_recovers_the_simulated_motion(seed):
    _, cur, des, ref = scene(seed)
    fit = estimate_homography(cur, des, CAMERA)
    h_ref = ref["R"] + np.outer(ref["t_over_d"], ref["n"])
    assert np.allclose(fit.euclidean, h_ref, atol=1e-9)
    assert np.linalg.svd(fit.euclidean, compute_uv=False)[1] == pytest.approx(1.0)
    # Visibility leaves two solutions (one when the current-view test also bites); the truth is
    # among them whatever the prior.
    valid = [c for c in homography_from_pixels(cur, des, CAMERA).candidates if c.valid]
    assert len(valid) in (1, 2)
    assert min(np.abs(c.rotation - ref["R"]).max() + np.abs(c.normal - ref["n"]).max()
               for c in valid) < 1e-9
    # A previous estimate a few degrees off picks the truth.
    rng = np.random.default_rng(1000 + seed)
    previous = (random_rotation(rng, 3.0) @ ref["R"], random_rotation(rng, 3.0) @ ref["n"])
    dec = homography_from_pixels(cur, des, CAMERA, previous=previous)
    assert np.abs(dec.rotation - ref["R"]).max() < 1e-6
    assert np.abs(dec.translation - ref["t_over_d"]).max() < 1e-6
    assert np.abs(dec.normal - ref["n"]).max() < 1e-6
    assert np.abs(dec.depth_ratios - ref["alpha"]).max() < 1e-6
    assert ("previous estimate" in dec.reason or "unique" in dec.reason) and not dec.ambiguous


def test_normal_prior_rule_does_what_it_says():
    """The default prior e_z (target facing the camera at the goal) picks the valid solution whose
    normal is closest to e_z; that is the truth in most random scenes but not all of them."""
    right = 0
    for seed in range(200):
        _, cur, des, ref = scene(seed)
        dec = homography_from_pixels(cur, des, CAMERA)
        valid = [c for c in dec.candidates if c.valid]
        assert dec.normal[2] == pytest.approx(max(c.normal[2] for c in valid))
        right += np.abs(dec.rotation - ref["R"]).max() < 1e-6
        exact = homography_from_pixels(cur, des, CAMERA, normal_prior=2.0 * ref["n"])
        assert np.abs(exact.rotation - ref["R"]).max() < 1e-6
    assert right >= 180, right


def test_pure_rotation_gives_zero_translation_and_the_prior_normal():
    rng = np.random.default_rng(3)
    obj = planar_target(rng)
    c_m_o = random_view(rng, obj)
    c_m_cd = homogeneous(random_rotation(rng, 5.0), np.zeros(3))
    cur = CAMERA.project(transform_points(c_m_cd @ c_m_o, obj))
    des = CAMERA.project(transform_points(c_m_o, obj))
    prior = np.array([0.0, 0.1, 1.0])
    dec = homography_from_pixels(cur, des, CAMERA, normal_prior=prior)
    assert np.abs(dec.rotation - c_m_cd[:3, :3]).max() < 1e-9
    assert np.abs(dec.translation).max() < 1e-9
    assert np.allclose(dec.normal, prior / np.linalg.norm(prior)) and dec.ambiguous
    z_cur = transform_points(c_m_cd @ c_m_o, obj)[:, 2]
    assert np.allclose(dec.depth_ratios, transform_points(c_m_o, obj)[:, 2] / z_cur, atol=1e-9)


@pytest.mark.parametrize("method", ["8point", "lmeds"])
@pytest.mark.parametrize("seed", range(30))
def test_essential_recovers_rotation_and_translation_direction(seed, method):
    _, cur, des, ref = scene(seed, planar=False)
    est = essential_from_pixels(cur, des, CAMERA, method=method)
    assert np.abs(est.rotation - ref["R"]).max() < 1e-6
    assert np.abs(est.translation - ref["x"] / np.linalg.norm(ref["x"])).max() < 1e-6
    assert est.in_front.all() and est.epipolar_rms_px < 1e-6
    m, m_star = (np.column_stack([CAMERA.to_normalized(p), np.ones(len(p))]) for p in (cur, des))
    assert np.abs(np.einsum("ij,jk,ik->i", m, est.essential, m_star)).max() < 1e-9


def test_pnp_is_exported():
    obj, cur, _, _ = scene(0)
    c_m_o, worst = estimate_pose(obj, cur, CAMERA)
    assert worst < 1e-6


# --------------------------------------------------------------------------- noise

def noisy_errors(sigma: float, planar: bool) -> np.ndarray:
    """(seeds, 3) errors: rotation angle (rad), translation, normal angle (rad) or NaN."""
    out = []
    for seed in NOISE_SEEDS:
        _, cur, des, ref = scene(seed, planar)
        rng = np.random.default_rng([seed, int(sigma * 1000)])
        cur_n = cur + sigma * rng.standard_normal(cur.shape)
        des_n = des + sigma * rng.standard_normal(des.shape)
        if planar:
            dec = homography_from_pixels(cur_n, des_n, CAMERA, previous=(ref["R"], ref["n"]),
                                         max_transfer_px=10.0)
            out.append([rotation_angle(dec.rotation, ref["R"]),
                        np.linalg.norm(dec.translation - ref["t_over_d"]),
                        np.arccos(np.clip(dec.normal @ ref["n"], -1, 1))])
        else:
            est = essential_from_pixels(cur_n, des_n, CAMERA)
            out.append([rotation_angle(est.rotation, ref["R"]),
                        np.linalg.norm(est.translation - ref["x"] / np.linalg.norm(ref["x"])), 0.0])
    return np.array(out)


@pytest.mark.parametrize("planar", [True, False], ids=["homography", "essential"])
def test_error_grows_smoothly_with_pixel_noise(planar):
    medians = np.array([np.median(noisy_errors(s, planar), axis=0) for s in NOISE_PX])
    columns = 3 if planar else 2
    for k in range(columns):
        assert np.all(np.diff(medians[:, k]) > 0), medians
        per_px = medians[:, k] / np.array(NOISE_PX)
        assert per_px.max() / per_px.min() < 3.0, medians    # roughly proportional


# --------------------------------------------------------------------------- degenerate input

def square_views():
    _, cur, des, _ = scene(0)
    return cur[:4], des[:4]


@pytest.mark.parametrize("case, message", [
    ("three points", "at least 4"),
    ("collinear", "collinear"),
    ("three collinear", "rank < 8"),
    ("three collinear in one image", "singular homography"),
    ("coincident", "coincident"),
    ("nan", "non-finite"),
    ("inf", "non-finite"),
    ("shapes", "same shape"),
])
def test_degenerate_homography_input(case, message):
    cur, des = square_views()
    if case == "three points":
        cur, des = cur[:3], des[:3]
    elif case == "collinear":
        cur = np.column_stack([np.linspace(100, 400, 4), np.linspace(50, 300, 4)])
    elif case == "three collinear":               # in both images: the DLT loses rank
        cur, des = cur.copy(), des.copy()
        cur[3], des[3] = 2 * cur[2] - cur[1], 2 * des[2] - des[1]
    elif case == "three collinear in one image":  # only a singular H maps one onto the other
        cur = cur.copy()
        cur[3] = 2 * cur[2] - cur[1]
    elif case == "coincident":
        cur = cur.copy()
        cur[2] = cur[1]
    elif case == "nan":
        des = des.copy()
        des[1, 0] = np.nan
    elif case == "inf":
        cur = cur.copy()
        cur[0, 1] = np.inf
    elif case == "shapes":
        des = des[:, :1]
    with pytest.raises(GeometryError, match=message):
        homography_from_pixels(cur, des, CAMERA)


def test_non_coplanar_points_report_the_planarity_residual():
    _, cur, des, _ = scene(4, planar=False)
    with pytest.raises(GeometryError, match=r"not coplanar: planarity residual .* px"):
        estimate_homography(cur, des, CAMERA)


def test_gross_errors_leave_no_valid_homography():
    cur, des = square_views()
    swapped = cur[[0, 2, 1, 3]]                   # a crossed quadrilateral: inconsistent depths
    with pytest.raises(GeometryError, match="both signs"):
        homography_from_pixels(swapped, des, CAMERA)
    rng = np.random.default_rng(7)
    raised = 0
    for _ in range(50):                            # 150 px noise: error or a finite answer
        try:
            dec = homography_from_pixels(cur + 150 * rng.standard_normal(cur.shape), des, CAMERA)
            assert np.all(np.isfinite(dec.rotation)) and np.all(np.isfinite(dec.depth_ratios))
        except GeometryError:
            raised += 1
    assert raised > 0


def test_decomposition_without_a_visible_solution_raises():
    cur, des = square_views()
    fit = estimate_homography(cur, des, CAMERA)
    m, m_star = (np.column_stack([CAMERA.to_normalized(p), np.ones(len(p))]) for p in (cur, des))
    with pytest.raises(GeometryError, match="in front of both cameras"):
        decompose_homography(fit.euclidean, m, -m_star)     # every desired point "behind"
    with pytest.raises(GeometryError, match="normal_prior"):
        decompose_homography(fit.euclidean, m, m_star, normal_prior=np.zeros(3))


def test_degenerate_essential_input():
    _, cur, des, _ = scene(2, planar=False)
    with pytest.raises(GeometryError, match="at least 5"):
        essential_from_pixels(cur[:4], des[:4], CAMERA)
    with pytest.raises(GeometryError, match="at least 8"):
        essential_from_pixels(cur[:6], des[:6], CAMERA, method="8point")
    bad = cur.copy()
    bad[3] = np.nan
    with pytest.raises(GeometryError, match="non-finite"):
        essential_from_pixels(bad, des, CAMERA)
    with pytest.raises(GeometryError, match="method"):
        essential_from_pixels(cur, des, CAMERA, method="ransac")
    # Coplanar points: the 8-point system loses rank.
    rng = np.random.default_rng(5)
    obj = np.column_stack([rng.uniform(-0.1, 0.1, (10, 2)), np.zeros(10)])
    c_m_o, cd_m_o = random_view(rng, obj), random_view(rng, obj)
    with pytest.raises(GeometryError, match="rank < 8"):
        essential_from_pixels(CAMERA.project(transform_points(c_m_o, obj)),
                              CAMERA.project(transform_points(cd_m_o, obj)), CAMERA)
    # Pure rotation: no parallax, the translation direction does not exist.
    obj = rng.uniform(-0.15, 0.15, (10, 3))
    c_m_o = random_view(rng, obj)
    rot = homogeneous(random_rotation(rng, 5.0), np.zeros(3))
    with pytest.raises(GeometryError, match="no parallax"):
        essential_from_pixels(CAMERA.project(transform_points(rot @ c_m_o, obj)),
                              CAMERA.project(transform_points(c_m_o, obj)), CAMERA)
