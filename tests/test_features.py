"""Point and pose features: seed 002's worked example, finite differences of the projection under a
camera twist, seed 000's null space of the point interaction matrix, and the CasADi forms."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from scipy.spatial.transform import Rotation

import mpcvs
from mpcvs.features import (
    ImagePoints,
    View,
    depth_interaction_matrix,
    interaction_estimate,
    pixel_interaction_matrix,
    point_interaction_matrix,
    pose_features,
    pose_interaction,
    stack_points,
)
from mpcvs.geometry import pose_inverse, se3_exp, transform_points

SEED002_PIXELS = np.array([[280.0, 469.0], [318.0, 524.0], [373.0, 486.0], [335.0, 431.0]])
SEED002_DEPTHS = np.array([1.0, 1.05, 1.0, 0.95])


def reference_rows(x: float, y: float, z: float) -> np.ndarray:
    """The two rows of DESIGN.md, written out independently of mpcvs."""
    return np.array([[-1 / z, 0.0, x / z, x * y, -(1 + x * x), y],
                     [0.0, -1 / z, y / z, 1 + y * y, -x * y, -x]])


def moved(points: np.ndarray, twist: np.ndarray, h: float) -> np.ndarray:
    """Static points re-expressed in the camera frame after the camera moved by exp(twist h)."""
    return transform_points(pose_inverse(se3_exp(twist * h)), points)


def random_points(rng: np.random.Generator, n: int) -> np.ndarray:
    z = rng.uniform(0.5, 2.0, n)
    return np.c_[rng.uniform(-0.4, 0.4, (n, 2)) * z[:, None], z]


# --------------------------------------------------------------------------- seed 002

def test_seed002_point_1_interaction_rows(seed002_camera):
    x, y = seed002_camera.to_normalized(SEED002_PIXELS[:1])[0]
    assert (round(x, 3), round(y, 3)) == (-0.283, -0.052)
    x, y = round(x, 3), round(y, 3)  # the seed rounds before computing the matrix
    rows = point_interaction_matrix(np.array([x]), np.array([y]), np.array([1.0]))
    np.testing.assert_almost_equal(rows, [[-1, 0, -0.283, 0.0147, -1.080, -0.052],
                                          [0, -1, -0.052, 1.0027, -0.0147, 0.283]], decimal=4)


def test_seed002_stacked_interaction_matrix_of_the_four_points(seed002_camera):
    m = seed002_camera.to_normalized(SEED002_PIXELS)
    stacked = point_interaction_matrix(m[:, 0], m[:, 1], SEED002_DEPTHS)
    assert stacked.shape == (8, 6)
    expected = np.vstack([reference_rows(x, y, z) for (x, y), z in zip(m, SEED002_DEPTHS)])
    np.testing.assert_allclose(stacked, expected, rtol=0, atol=1e-15)
    # the translation columns scale with 1/Z: point 2 is at 1.05 m, point 4 at 0.95 m
    np.testing.assert_allclose(stacked[2:4, :2], -np.eye(2) / 1.05, rtol=0, atol=1e-15)
    np.testing.assert_allclose(stacked[6:8, :2], -np.eye(2) / 0.95, rtol=0, atol=1e-15)
    assert np.linalg.matrix_rank(stacked) == 6


def test_point_interaction_matrix_of_scalars_equals_the_one_point_array():
    one = point_interaction_matrix(np.array([-0.283]), np.array([-0.052]), np.array([1.0]))
    np.testing.assert_allclose(point_interaction_matrix(-0.283, -0.052, 1.0), one, rtol=0, atol=1e-15)


# --------------------------------------------------------------------------- finite differences

def test_point_interaction_matches_finite_differences_of_the_projection():
    rng = np.random.default_rng(0)
    h = 1e-6
    for _ in range(10):
        points, twist = random_points(rng, 5), rng.normal(size=6)

        def features(p):
            return (p[:, :2] / p[:, 2:]).ravel()

        fd = (features(moved(points, twist, h)) - features(moved(points, twist, -h))) / (2 * h)
        L = point_interaction_matrix(points[:, 0] / points[:, 2], points[:, 1] / points[:, 2], points[:, 2])
        np.testing.assert_allclose(L @ twist, fd, rtol=0, atol=1e-8)


def test_pixel_interaction_with_skew_matches_finite_differences_of_the_pixels():
    cam = mpcvs.PinholeCamera(fx=800.0, fy=760.0, u0=320.5, v0=241.25, width=640, height=480, skew=3.7)
    rng = np.random.default_rng(1)
    h = 1e-6
    for _ in range(10):
        points, twist = random_points(rng, 5), rng.normal(size=6)
        fd = (cam.project(moved(points, twist, h)) - cam.project(moved(points, twist, -h))).ravel() / (2 * h)
        x, y = points[:, 0] / points[:, 2], points[:, 1] / points[:, 2]
        lp = pixel_interaction_matrix(x, y, points[:, 2], cam.intrinsics)
        np.testing.assert_allclose(lp @ twist, fd, rtol=0, atol=1e-5)  # pixels: ~1e3 times the normalized scale
        # and it is the normalized matrix premultiplied by d(u, v)/d(x, y) for each point
        lx = point_interaction_matrix(x, y, points[:, 2])
        np.testing.assert_allclose(lp, np.kron(np.eye(5), cam.pixel_jacobian) @ lx, rtol=0, atol=1e-10)


def test_depth_interaction_matches_finite_differences_of_the_depth():
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(10):
        points, twist = random_points(rng, 5), rng.normal(size=6)
        fd = (moved(points, twist, h)[:, 2] - moved(points, twist, -h)[:, 2]) / (2 * h)
        x, y = points[:, 0] / points[:, 2], points[:, 1] / points[:, 2]
        np.testing.assert_allclose(depth_interaction_matrix(x, y, points[:, 2]) @ twist, fd, rtol=0, atol=1e-8)


def test_seed000_focal_length_form_is_the_pixel_form_with_principal_point_zero():
    """Seed 000 writes L in (u, v) = lambda (x, y): rows [-l/z, 0, u/z, uv/l, -(l^2+u^2)/l, v] and
    [0, -l/z, v/z, (l^2+v^2)/l, -uv/l, -u]."""
    lam, u, v, z = 700.0, 123.0, -45.0, 1.3
    seed000 = np.array([[-lam / z, 0, u / z, u * v / lam, -(lam ** 2 + u ** 2) / lam, v],
                        [0, -lam / z, v / z, (lam ** 2 + v ** 2) / lam, -u * v / lam, -u]])
    ours = pixel_interaction_matrix(np.array([u / lam]), np.array([v / lam]), np.array([z]), (lam, lam, 0, 0, 0))
    np.testing.assert_allclose(ours, seed000, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- seed 000 null space

def null_space_vectors(x, y, z):
    """Seed 000's four null-space vectors with lambda = 1, the fourth one corrected, and the fourth
    one as printed.

    The printed fourth vector is [(x^2+y^2+1)Z, 0, -x(x^2+y^2+1)Z, xy, -(x^2+1)Z, x]. Deriving
    L n = 0 from the first row (-1/Z, 0, x/Z, xy, -(1+x^2), y) with n = (qZ, 0, -xqZ, xy, a, b),
    q = x^2+y^2+1: -q - x^2 q + x^2 y^2 - (1+x^2) a + y b = 0 holds with a = -(1+x^2), b = y,
    and the second row (0, -1/Z, y/Z, 1+y^2, -xy, -x) then gives -xyq + xy(1+y^2) + xy(1+x^2) - xy
    = 0. So the fifth entry has no factor Z and the last entry is y: the slide misprints both.
    """
    q = x * x + y * y + 1
    n1 = [x, y, 1, 0, 0, 0]
    n2 = [0, 0, 0, x, y, 1]
    n3 = [x * y * z, -(x * x + 1) * z, y * z, -1, 0, x]
    n4 = [q * z, 0, -x * q * z, x * y, -(x * x + 1), y]
    printed = [q * z, 0, -x * q * z, x * y, -(x * x + 1) * z, x]
    return [n1, n2, n3, n4], printed


def test_seed000_null_space_vectors_annihilate_L_and_the_printed_fourth_does_not():
    rng = np.random.default_rng(3)
    for _ in range(10):
        x, y = rng.uniform(-0.5, 0.5, 2)
        z = rng.uniform(0.5, 3.0)
        if abs(z - 1) < 0.1 or abs(x - y) < 0.1:  # where the misprint happens to vanish
            continue
        big_l = point_interaction_matrix(np.array([x]), np.array([y]), np.array([z]))
        vectors, printed = null_space_vectors(x, y, z)
        for n in vectors:
            np.testing.assert_allclose(big_l @ np.array(n), 0.0, rtol=0, atol=1e-14)
        assert np.linalg.matrix_rank(np.array(vectors), tol=1e-9) == 4  # they span the null space
        assert np.abs(big_l @ np.array(printed)).max() > 1e-3


def test_seed000_null_space_symbolically():
    x, y, z = sp.symbols("x y z", positive=True)
    big_l = sp.Matrix([[-1 / z, 0, x / z, x * y, -(1 + x ** 2), y],
                       [0, -1 / z, y / z, 1 + y ** 2, -x * y, -x]])
    vectors, printed = null_space_vectors(x, y, z)
    for n in vectors:
        assert sp.simplify(big_l * sp.Matrix(n)) == sp.zeros(2, 1)
    assert sp.simplify(big_l * sp.Matrix(printed)) != sp.zeros(2, 1)
    # mpcvs' formula is the same matrix, entry by entry
    for (xv, yv, zv) in [(0.1, -0.3, 0.7), (-0.4, 0.2, 2.0)]:
        numeric = np.array(big_l.subs({x: xv, y: yv, z: zv}), dtype=float)
        np.testing.assert_allclose(point_interaction_matrix(np.array([xv]), np.array([yv]), np.array([zv])),
                                   numeric, rtol=0, atol=1e-15)


# --------------------------------------------------------------------------- CasADi forms

def test_symbolic_and_numeric_point_interaction_matrices_agree():
    n = 4
    x, y, z = ca.SX.sym("x", n), ca.SX.sym("y", n), ca.SX.sym("z", n)
    k = ca.SX.sym("k", 5)
    f = ca.Function("L", [x, y, z, k], [point_interaction_matrix(x, y, z),
                                        pixel_interaction_matrix(x, y, z, tuple(k[i] for i in range(5))),
                                        depth_interaction_matrix(x, y, z), stack_points(x, y)])
    rng = np.random.default_rng(4)
    intrinsics = (800.0, 760.0, 320.5, 241.25, 3.7)
    for _ in range(5):
        xv, yv, zv = rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n), rng.uniform(0.5, 2, n)
        lx, lp, lz, s = (np.array(o) for o in f(xv, yv, zv, intrinsics))
        np.testing.assert_allclose(lx, point_interaction_matrix(xv, yv, zv), rtol=0, atol=1e-15)
        np.testing.assert_allclose(lp, pixel_interaction_matrix(xv, yv, zv, intrinsics), rtol=0, atol=1e-12)
        np.testing.assert_allclose(lz, depth_interaction_matrix(xv, yv, zv), rtol=0, atol=1e-15)
        np.testing.assert_allclose(s.ravel(), stack_points(xv, yv), rtol=0, atol=0)


# --------------------------------------------------------------------------- ImagePoints

def test_image_points_value_error_and_interaction():
    rng = np.random.default_rng(5)
    current, desired = random_points(rng, 4), random_points(rng, 4)

    def view(p):
        return View(p[:, 0] / p[:, 2], p[:, 1] / p[:, 2], p[:, 2], np.eye(4))

    f, goal = ImagePoints(), view(desired)
    s = (current[:, :2] / current[:, 2:]).ravel()
    s_star = (desired[:, :2] / desired[:, 2:]).ravel()
    np.testing.assert_allclose(f.value(view(current), goal), s, rtol=0, atol=0)
    np.testing.assert_allclose(f.error(f.value(view(current), goal), f.desired(goal)), s - s_star, rtol=0, atol=0)
    expected = np.vstack([reference_rows(p[0] / p[2], p[1] / p[2], p[2]) for p in current])
    lc, ld = f.interaction(view(current), goal), f.interaction(goal, goal)
    np.testing.assert_allclose(lc, expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(interaction_estimate("mean", lc, ld), (expected + ld) / 2, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(interaction_estimate("desired", lc, ld), ld)


# --------------------------------------------------------------------------- PBVS pose features

CMO = np.eye(4)
CMO[:3, :3] = Rotation.from_rotvec([0.3, -0.5, 0.8]).as_matrix()
CMO[:3, 3] = [0.1, -0.05, 0.8]
CDMO = mpcvs.pose([0.02, 0.01, 0.5], rpy_deg=[5, -3, 10])


def _pose_feature_derivative(variant: str, twist: np.ndarray, h: float = 1e-6) -> np.ndarray:
    plus = pose_features(variant, pose_inverse(se3_exp(twist * h)) @ CMO, CDMO)[0]
    minus = pose_features(variant, pose_inverse(se3_exp(-twist * h)) @ CMO, CDMO)[0]
    return (plus - minus) / (2 * h)


def test_pose_features_values_against_scipy():
    cdMc = CDMO @ np.linalg.inv(CMO)
    thetau = Rotation.from_matrix(cdMc[:3, :3]).as_rotvec()
    s, s_star = pose_features("cdMc", CMO, CDMO)
    np.testing.assert_allclose(s, np.r_[cdMc[:3, 3], thetau], rtol=0, atol=1e-13)
    np.testing.assert_array_equal(s_star, np.zeros(6))
    s, s_star = pose_features("cMo", CMO, CDMO)
    np.testing.assert_allclose(s, np.r_[CMO[:3, 3], thetau], rtol=0, atol=1e-13)
    np.testing.assert_allclose(s_star, np.r_[CDMO[:3, 3], 0, 0, 0], rtol=0, atol=0)
    with pytest.raises(ValueError, match="variant"):
        pose_features("bogus", CMO, CDMO)


@pytest.mark.parametrize("variant", ["cdMc", "cMo"])
def test_pose_interaction_translation_rows_match_finite_differences(variant):
    rng = np.random.default_rng(6)
    for _ in range(5):
        twist = rng.normal(size=6)
        fd = _pose_feature_derivative(variant, twist)
        np.testing.assert_allclose(pose_interaction(variant, CMO, CDMO)[:3] @ twist, fd[:3], rtol=0, atol=1e-8)


@pytest.mark.parametrize("variant", ["cdMc", "cMo"])
def test_pose_interaction_rotation_rows_match_finite_differences(variant):
    rng = np.random.default_rng(7)
    for _ in range(5):
        twist = rng.normal(size=6)
        fd = _pose_feature_derivative(variant, twist)
        np.testing.assert_allclose(pose_interaction(variant, CMO, CDMO)[3:] @ twist, fd[3:], rtol=0, atol=1e-8)


def test_rotation_derivative_of_thetau_is_the_right_jacobian_inverse():
    """What the rotation rows should be: d(theta u)/dt = (I + theta/2 [u]x + (1 - sinc/sinc^2) [u]x^2) w
    for theta u of c*Rc and w in the current camera frame (ViSP's cdRc form)."""
    cdMc = CDMO @ np.linalg.inv(CMO)
    thetau = Rotation.from_matrix(cdMc[:3, :3]).as_rotvec()
    theta = np.linalg.norm(thetau)
    ux = mpcvs.geometry.skew(thetau / theta)
    sinc = lambda a: np.sinc(a / np.pi)  # noqa: E731
    right = np.eye(3) + theta / 2 * ux + (1 - sinc(theta) / sinc(theta / 2) ** 2) * ux @ ux
    rng = np.random.default_rng(8)
    for _ in range(5):
        twist = rng.normal(size=6)
        np.testing.assert_allclose(right @ twist[3:], _pose_feature_derivative("cdMc", twist)[3:], rtol=0, atol=1e-8)


def test_pose_interaction_symbolic_equals_numeric():
    cmo, cdmo = ca.SX.sym("cMo", 4, 4), ca.SX.sym("cdMo", 4, 4)
    for variant in ("cdMc", "cMo"):
        f = ca.Function("L", [cmo, cdmo], [pose_interaction(variant, cmo, cdmo), *pose_features(variant, cmo, cdmo)])
        big_l, s, s_star = (np.array(o) for o in f(CMO, CDMO))
        np.testing.assert_allclose(big_l, pose_interaction(variant, CMO, CDMO), rtol=0, atol=1e-13)
        np.testing.assert_allclose(s.ravel(), pose_features(variant, CMO, CDMO)[0], rtol=0, atol=1e-13)
        np.testing.assert_allclose(s_star.ravel(), pose_features(variant, CMO, CDMO)[1], rtol=0, atol=1e-13)
