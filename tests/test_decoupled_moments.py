"""The six decoupling moment features of Tahri & Chaumette 2005: polygon moments of any order
against the order-2 closed forms, interaction matrix against finite differences at random poses
(NumPy and CasADi paths), the block-triangular structure for a parallel plane, and in closed loop
the decoupled motion on a rotation about the optical axis."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mpcvs
from mpcvs.errors import ConfigurationError
from mpcvs.features import View, resolve_feature
from mpcvs.features.base import wrap_angle
from mpcvs.features.decoupled import DecoupledMoments, object_plane, raw_moments
from mpcvs.features.moments import PolygonMoments, polygon_moments
from mpcvs.geometry import transform_points

from test_moments import finite_difference_interaction  # the same central differences, on this target

_PENTAGON = np.array([[-0.10, -0.08, 0], [0.12, -0.05, 0], [0.07, 0.09, 0], [-0.06, 0.06, 0], [-0.11, 0.0, 0]])


def centred(points: np.ndarray) -> np.ndarray:
    """The polygon shifted so that its area centroid is the object origin."""
    m00, m10, m01, *_ = polygon_moments(points[:, 0], points[:, 1])
    return points - np.array([m10 / m00, m01 / m00, 0.0])


TARGET = centred(_PENTAGON)  # non-symmetric
GOAL = mpcvs.pose([0, 0, 0.6])


def view_of(cMo: np.ndarray, target: np.ndarray = TARGET) -> View:
    p = transform_points(cMo, target)
    return View(p[:, 0] / p[:, 2], p[:, 1] / p[:, 2], p[:, 2], cMo)


def test_moments_of_any_order_extend_the_order_two_closed_forms():
    rng = np.random.default_rng(4)
    x, y = rng.normal(size=7), rng.normal(size=7)
    m = raw_moments(x, y, 3)
    np.testing.assert_allclose([m[k] for k in ((0, 0), (1, 0), (0, 1), (2, 0), (0, 2), (1, 1))],
                               polygon_moments(x, y), rtol=1e-12)
    # the unit square [0, 1]^2: m_pq = 1 / ((p + 1)(q + 1))
    m = raw_moments(np.array([0.0, 1, 1, 0]), np.array([0.0, 0, 1, 1]), 4)
    for (p, q), value in m.items():
        assert value == pytest.approx(1.0 / ((p + 1) * (q + 1)), rel=1e-12)


poses = st.tuples(
    st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(0.45, 1.2),
    st.floats(-30, 30), st.floats(-30, 30), st.floats(-180, 180),
).map(lambda v: mpcvs.pose(v[:3], rpy_deg=v[3:]))


@pytest.mark.parametrize("orientation", ["complex", "axis"])
@settings(max_examples=25, deadline=None)
@given(cMo=poses)
def test_interaction_matrix_is_the_finite_difference_of_the_simulated_features(orientation, cMo):
    feature, goal = DecoupledMoments(orientation=orientation), view_of(GOAL)
    view = view_of(cMo)
    L = feature.interaction(view, goal)
    assert L.shape == (6, 6)
    np.testing.assert_allclose(L, finite_difference_interaction(feature, cMo, goal, target=TARGET), rtol=1e-6, atol=1e-6)


def complex_argument(cMo: np.ndarray) -> float:
    r""":math:`\arg c` of :math:`c = \iint (z - z_g)^2 \overline{(z - z_g)}\,dA` computed independently:
    the polygon fanned into triangles from its centroid, each integrated by a 7-point Gauss rule
    (exact for cubics; Dunavant 1985)."""
    v = view_of(cMo)
    z = v.x + 1j * v.y
    m00, m10, m01, *_ = polygon_moments(v.x, v.y)
    zg = (m10 + 1j * m01) / m00
    a, b = 0.0597158717, 0.4701420641
    c, d = 0.7974269853, 0.1012865073
    bary = [(1 / 3, 1 / 3, 1 / 3, 0.225)] + \
        [(*np.roll([a, b, b], k), 0.1323941527) for k in range(3)] + \
        [(*np.roll([c, d, d], k), 0.1259391805) for k in range(3)]
    total = 0j
    for i in range(len(z)):
        p0, p1, p2 = zg, z[i], z[(i + 1) % len(z)]
        area = ((p1 - p0).real * (p2 - p0).imag - (p1 - p0).imag * (p2 - p0).real) / 2
        for l0, l1, l2, w in bary:
            u = l0 * p0 + l1 * p1 + l2 * p2 - zg
            total += area * w * u * u * np.conj(u)
    return float(np.angle(total))


def test_the_complex_orientation_is_the_argument_of_the_centred_complex_moment_and_turns_with_the_image():
    feature, goal = DecoupledMoments(orientation="complex"), view_of(GOAL)
    rng = np.random.default_rng(7)
    for _ in range(5):
        cMo = mpcvs.pose(rng.uniform([-0.1, -0.1, 0.5], [0.1, 0.1, 1.0]), rpy_deg=rng.uniform(-30, 30, 3))
        assert feature.value(view_of(cMo), goal)[5] == pytest.approx(complex_argument(cMo), abs=1e-7)
    # the target turned by gamma about the optical axis (cMo = Rz(gamma)) turns the image by gamma:
    # alpha - gamma is constant for both orientations (same sign; an object-dependent offset between them)
    for orientation in ("complex", "axis"):
        feature = DecoupledMoments(orientation=orientation)
        alphas = [feature.value(view_of(mpcvs.pose([0, 0, 0.6], rpy_deg=[0, 0, g])), goal)[5]
                  for g in (0, 50, 100, 170)]
        turned = np.array([wrap_angle(a - np.radians(g) - alphas[0]) for a, g in zip(alphas, (0, 50, 100, 170))])
        np.testing.assert_allclose(turned, 0.0, atol=1e-12)
    with pytest.raises(ConfigurationError, match="orientation"):
        DecoupledMoments(orientation="half-turn")


def test_the_plane_is_fitted_from_the_depths():
    cMo = mpcvs.pose([0.03, -0.02, 0.7], rpy_deg=[20, -15, 10])
    n = cMo[:3, :3] @ [0, 0, 1.0]
    np.testing.assert_allclose(object_plane(view_of(cMo)), n / (n @ cMo[:3, 3]), rtol=1e-10)
    view = view_of(cMo).with_depths(np.full(5, 0.8))
    np.testing.assert_allclose(object_plane(view), [0, 0, 1 / 0.8], atol=1e-12)


@pytest.mark.parametrize("orientation", ["axis", "complex"])
def test_the_casadi_path_equals_the_numpy_path(orientation):
    feature = DecoupledMoments(orientation=orientation)
    x, y, z = (ca.SX.sym(name, 5) for name in "xyz")
    xd, yd, zd = (ca.SX.sym(name + "d", 5) for name in "xyz")
    view, goal = View(x, y, z, ca.SX.sym("c", 4, 4)), View(xd, yd, zd, ca.SX.sym("cd", 4, 4))
    function = ca.Function("f", [x, y, z, xd, yd, zd], [feature.value(view, goal), feature.interaction(view, goal)])
    rng = np.random.default_rng(5)
    g = view_of(GOAL)
    for _ in range(5):
        v = view_of(mpcvs.pose(rng.uniform([-0.1, -0.1, 0.5], [0.1, 0.1, 1.0]), rpy_deg=rng.uniform(-40, 40, 3)))
        s, L = function(v.x, v.y, v.z, g.x, g.y, g.z)
        np.testing.assert_allclose(np.asarray(s).ravel(), feature.value(v, g), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(L), feature.interaction(v, g), rtol=0, atol=1e-11)


@pytest.mark.parametrize("orientation", ["axis", "complex"])
def test_a_parallel_plane_gives_the_block_triangular_matrix_of_tahri_and_chaumette(orientation):
    L = DecoupledMoments(orientation=orientation).interaction(view_of(mpcvs.pose([0.02, -0.01, 0.6], rpy_deg=[0, 0, 70])), view_of(GOAL))
    np.testing.assert_allclose(L[:3, :3], -np.eye(3), atol=1e-12)   # translations: -I
    np.testing.assert_allclose(L[3:, :3], 0.0, atol=1e-12)          # invariants and alpha: no v
    np.testing.assert_allclose(L[3:5, 5], 0.0, atol=1e-12)          # P_x, P_y: no w_z
    assert L[5, 5] == pytest.approx(-1.0)
    assert abs(np.linalg.det(L[3:5, 3:5])) > 1e-4                   # w_x, w_y observable (non-symmetric)


def test_fewer_than_three_points_and_bad_settings_are_refused_by_name():
    with pytest.raises(ConfigurationError, match="polygon"):
        DecoupledMoments().dimension(2)
    with pytest.raises(ConfigurationError, match="depth"):
        DecoupledMoments(depth=-1.0)
    assert isinstance(resolve_feature("moments-decoupled"), DecoupledMoments)
    s = DecoupledMoments().error(np.array([0, 0, 0, 0, 0, np.pi - 0.1]), np.array([0, 0, 0, 0, 0, -np.pi + 0.1]))
    assert s[5] == pytest.approx(-0.2)
    # a degenerate (zero-area) polygon stays finite
    flat = View(np.array([0.0, 0.1, 0.2]), np.array([0.0, 0.1, 0.2]), np.ones(3), np.eye(4))
    assert np.isfinite(DecoupledMoments().interaction(flat, flat)).all()


# --------------------------------------------------------------------------- closed loop

def scenario(camera: mpcvs.PinholeCamera, initial: np.ndarray, duration: float = 10.0) -> mpcvs.Scenario:
    return mpcvs.Scenario(name="pentagon", camera=camera, target_points=TARGET, initial_pose=initial,
                          desired_pose=GOAL, simulation=mpcvs.SimulationSettings(duration=duration))


def coupling(run: mpcvs.Run, depth: float = 0.6) -> tuple[float, float]:
    r"""The decoupling measure on a rotation about the optical axis: over the run's steps,
    :math:`\max_k \lVert v_k\rVert / (Z^* |\omega_{z,k}|)` and
    :math:`\max_k \lVert(\omega_{x,k}, \omega_{y,k})\rVert / |\omega_{z,k}|` (steps with
    :math:`|\omega_z| > 10^{-3}` rad/s)."""
    twist = run.control[:-1]
    moving = np.abs(twist[:, 5]) > 1e-3
    wz = np.abs(twist[moving, 5])
    return (float(np.max(np.linalg.norm(twist[moving, :3], axis=1) / (depth * wz))),
            float(np.max(np.linalg.norm(twist[moving, 3:5], axis=1) / wz)))


@pytest.mark.parametrize("orientation", ["axis", "complex"])
def test_moment_ibvs_decouples_a_160_degree_rotation_about_the_optical_axis(seed002_camera, orientation):
    roll = scenario(seed002_camera, mpcvs.pose([0, 0, 0.6], rpy_deg=[0, 0, 160]))
    decoupled = mpcvs.simulate(roll, mpcvs.IBVS(features=DecoupledMoments(orientation=orientation), gain=1.0))
    assert decoupled.converged
    v_ratio, w_ratio = coupling(decoupled)
    assert v_ratio < 1e-6 and w_ratio < 1e-6
    assert np.abs(decoupled.camera_positions - decoupled.camera_positions[0]).max() < 1e-6
    # the 4-feature set (x_g, y_g, a, alpha) servoes the same error with a coupled twist, and
    # point IBVS retreats along the optical axis
    four = mpcvs.simulate(roll, mpcvs.IBVS(features=PolygonMoments(), gain=1.0))
    assert max(coupling(four)) > 1e-2
    points = mpcvs.simulate(roll, mpcvs.IBVS(gain=1.0))
    assert coupling(points)[0] > 0.1


def test_moment_ibvs_converges_on_a_general_motion(seed002_camera):
    """A translation, a 60 degree turn and a tilt of about 10 degrees. (From a tilt of (15, -12)
    degrees the run stops in a local minimum, 27 px from the goal: the two invariants take their
    goal values at another tilt too.)"""
    general = scenario(seed002_camera, mpcvs.pose([0.03, -0.02, 0.75], rpy_deg=[8, -6, 60]))
    run = mpcvs.simulate(general, mpcvs.IBVS(features=DecoupledMoments(), gain=1.0))
    assert run.converged
    assert run.meta["features"][0]["feature"] == "moments-decoupled"
