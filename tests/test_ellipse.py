"""Ellipses of circles and spheres: interaction matrices against finite differences of the projected
ellipse at random poses (NumPy and CasADi paths), against machinevision-toolbox-python's
``visjac_e`` (and its ``visjac_l`` / ``visjac_p`` for lines and points), degenerate views, and
IBVS / NMPC on the ellipse of a circle in closed loop."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mpcvs
from mpcvs.errors import ConfigurationError, GeometryError
from mpcvs.features import View, resolve_feature
from mpcvs.features.ellipse import (Circle, EllipseFeatures, Sphere, conic_ellipse, ellipse_condition,
                                    ellipse_interaction_rows)
from mpcvs.features.lines import line_interaction_rows, line_parameters
from mpcvs.features.points import pixel_interaction_matrix
from mpcvs.geometry import pose_inverse, se3_exp, transform_points


def pose_view(cMo: np.ndarray) -> View:
    """A view that carries only the pose (what an ellipse feature reads)."""
    return View(np.zeros(1), np.zeros(1), np.ones(1), cMo)


def finite_difference(feature: EllipseFeatures, cMo: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of the projected ellipse when the camera moves by each twist component."""
    columns = []
    for j in range(6):
        twist = np.zeros(6)
        twist[j] = h
        plus, minus = (pose_inverse(se3_exp(sign * twist)) @ cMo for sign in (1.0, -1.0))
        columns.append((feature.shape.ellipse(plus) - feature.shape.ellipse(minus)) / (2 * h))
    return np.column_stack(columns)


poses = st.tuples(
    st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(0.5, 1.2),
    st.floats(-35, 35), st.floats(-35, 35), st.floats(-180, 180),
).map(lambda v: mpcvs.pose(v[:3], rpy_deg=v[3:]))
circles = st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(-0.3, 0.3), st.floats(-0.3, 0.3),
                    st.floats(0.03, 0.15)).map(lambda v: Circle((v[0], v[1], 0.0), (v[2], v[3], 1.0), v[4]))
spheres = st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05),
                    st.floats(0.02, 0.2)).map(lambda v: Sphere(v[:3], v[3]))


@settings(max_examples=40, deadline=None)
@given(cMo=poses, shape=st.one_of(circles, spheres))
def test_interaction_matrix_is_the_finite_difference_of_the_projected_ellipse(cMo, shape):
    feature = EllipseFeatures(shape)
    view = pose_view(cMo)
    L = feature.interaction(view, view)
    assert L.shape == (5, 6)
    np.testing.assert_allclose(feature.value(view, view), shape.ellipse(cMo), rtol=0, atol=1e-15)
    np.testing.assert_allclose(L, finite_difference(feature, cMo), rtol=1e-6, atol=1e-6)


def test_the_ellipse_of_a_fronto_parallel_circle_is_its_closed_form():
    # a circle of radius R at depth Z, centre (X, Y): image circle of radius R/Z at (X/Z, Y/Z);
    # n20 = n02 = r^2/4 (second moment of a disc over its area), n11 = 0
    R, X, Y, Z = 0.1, 0.05, -0.02, 0.8
    s = Circle(radius=R).ellipse(mpcvs.pose([X, Y, Z]))
    r = R / Z
    np.testing.assert_allclose(s, [X / Z, Y / Z, r * r / 4, 0.0, r * r / 4], rtol=1e-12, atol=1e-15)
    # the sphere of radius R at (0, 0, Z): an image circle of radius R / sqrt(Z^2 - R^2)
    s = Sphere(radius=R).ellipse(mpcvs.pose([0, 0, Z]))
    r = R / np.sqrt(Z * Z - R * R)
    np.testing.assert_allclose(s, [0, 0, r * r / 4, 0, r * r / 4], rtol=1e-12, atol=1e-15)


def test_the_ellipse_passes_through_the_projected_circle():
    circle = Circle((0.01, 0.02, 0.0), (0.2, -0.1, 1.0), 0.08)
    cMo = mpcvs.pose([0.04, -0.03, 0.7], rpy_deg=[20, -10, 35])
    xg, yg, n20, n11, n02 = circle.ellipse(cMo)
    # points of the 3D circle, projected, satisfy (p - pg)^T N^-1 (p - pg) = 4
    n = np.array(circle.normal)
    u = np.cross(n, [1.0, 0, 0])
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    t = np.linspace(0, 2 * np.pi, 13)
    points = np.array(circle.centre) + circle.radius * (np.outer(np.cos(t), u) + np.outer(np.sin(t), w))
    p = transform_points(cMo, points)
    d = np.column_stack([p[:, 0] / p[:, 2] - xg, p[:, 1] / p[:, 2] - yg])
    inverse = np.linalg.inv([[n20, n11], [n11, n02]])
    np.testing.assert_allclose(np.einsum("ij,jk,ik->i", d, inverse, d), 4.0, rtol=1e-9)


def symbolic_function(feature: EllipseFeatures) -> ca.Function:
    cMo = ca.SX.sym("cMo", 4, 4)
    view = View(ca.SX.sym("x", 1), ca.SX.sym("y", 1), ca.SX.sym("z", 1), cMo)
    return ca.Function("f", [cMo], [feature.value(view, view), feature.interaction(view, view)])


@pytest.mark.parametrize("shape", [Circle((0.01, 0, 0), (0.1, 0.2, 1), 0.1), Sphere((0, 0.02, 0.01), 0.07)],
                         ids=["circle", "sphere"])
def test_the_casadi_path_equals_the_numpy_path(shape):
    feature = EllipseFeatures(shape)
    function = symbolic_function(feature)
    rng = np.random.default_rng(3)
    for _ in range(10):
        cMo = mpcvs.pose(rng.uniform([-0.1, -0.1, 0.5], [0.1, 0.1, 1.2]), rpy_deg=rng.uniform(-40, 40, 3))
        s, L = function(cMo)
        view = pose_view(cMo)
        np.testing.assert_allclose(np.asarray(s).ravel(), feature.value(view, view), rtol=0, atol=1e-13)
        np.testing.assert_allclose(np.asarray(L), feature.interaction(view, view), rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- machinevision-toolbox

def mvtb_camera():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from machinevisiontoolbox import CentralCamera
    return CentralCamera


def toolbox_parameters() -> ca.Function:
    r"""MVTB's ellipse :math:`u^2 + E_0 v^2 + 2E_1 uv + 2E_2 u + 2E_3 v + E_4 = 0` (normalized
    coordinates) as a function of :math:`s = (x_g, y_g, n_{20}, n_{11}, n_{02})`: the conic
    :math:`(p - p_g)^T N^{-1} (p - p_g) = 4` scaled so that the :math:`u^2` coefficient is 1."""
    s = ca.SX.sym("s", 5)
    xg, yg, n20, n11, n02 = (s[i] for i in range(5))
    # N^-1 = adj(N)/det: scale the conic by det/n02 so the u^2 coefficient (n02/det) becomes 1
    a, b, c = 1.0, -n11 / n02, n20 / n02
    k = 4.0 * (n20 * n02 - n11 * n11) / n02
    e = ca.vertcat(c, b, -(a * xg + b * yg), -(b * xg + c * yg), a * xg * xg + 2 * b * xg * yg + c * yg * yg - k)
    return ca.Function("E", [s], [e, ca.jacobian(e, s)])


@pytest.mark.parametrize("seed", range(5))
def test_the_ellipse_matrix_equals_the_toolbox_visjac_e_up_to_its_two_slips(seed):
    """Convention: MVTB's E, twist (v, w) in the camera frame, plane (a, b, c, d) with
    a X + b Y + c Z + d = 0 = our (A, B, C) = -(a, b, c)/d. MVTB's docstring writes -2 E_1 uv but
    its matrix is that of +2 E_1 uv. Two slips in MVTB (shown by finite differences, which our
    matrix meets): its translational columns are halved (``L @ diag(0.5, 0.5, 0.5, 1, 1, 1)``,
    "not sure why") and the (w_x, w_y) entries of its E_1 row have the wrong sign."""
    rng = np.random.default_rng(seed)
    circle = Circle((0, 0, 0), (0, 0, 1), 0.1)
    cMo = mpcvs.pose(rng.uniform([-0.1, -0.1, 0.6], [0.1, 0.1, 1.0]), rpy_deg=rng.uniform(-30, 30, 3))
    feature = EllipseFeatures(circle)
    view = pose_view(cMo)
    s, L = feature.value(view, view), feature.interaction(view, view)
    E, dE = (np.asarray(v) for v in toolbox_parameters()(s))
    ours = dE @ L
    n = cMo[:3, :3] @ np.array(circle.normal)
    plane = np.r_[n, -n @ cMo[:3, 3]]
    theirs = mvtb_camera()().visjac_e(E.ravel(), plane)
    corrected = theirs @ np.diag([2.0, 2, 2, 1, 1, 1])
    corrected[1, 3:5] *= -1.0
    np.testing.assert_allclose(ours, corrected, rtol=1e-9, atol=1e-9)
    assert np.abs(theirs - ours).max() > 1e-2  # the slips are real: MVTB as is differs


def test_line_rows_equal_the_toolbox_visjac_l():
    """Convention: MVTB's line is (theta, rho) with x cos(theta) + y sin(theta) = rho, rows in that
    order; ours is (rho, theta). The plane is any plane through the 3D line."""
    P = transform_points(mpcvs.pose([0.05, -0.03, 0.7], rpy_deg=[10, -8, 25]), mpcvs.square_target(0.2))
    camera = mvtb_camera()()
    for a, b in ((0, 1), (1, 2), (2, 3), (3, 0)):
        P1, P2 = P[a], P[b]
        normal = np.cross(P2 - P1, [0.3, -0.2, 1.0])
        plane = np.r_[normal, -normal @ P1]
        x1, y1, x2, y2 = P1[0] / P1[2], P1[1] / P1[2], P2[0] / P2[2], P2[1] / P2[2]
        rho, theta = line_parameters(x1, y1, x2, y2)
        theirs = camera.visjac_l(np.array([theta, rho]), plane)
        ours = np.asarray(line_interaction_rows(x1, y1, P1[2], x2, y2, P2[2]))
        np.testing.assert_allclose(ours[::-1], theirs, rtol=1e-10, atol=1e-12)


def test_pixel_point_rows_equal_the_toolbox_visjac_p():
    """Convention: the same matrix (pixels, twist (v, w) in the camera frame); the toolbox's law
    uses e = s* - s with a positive gain, which does not change the Jacobian."""
    camera = mvtb_camera()(f=0.008, rho=1 / 102400, pp=(512, 512), imagesize=1024)
    P = transform_points(mpcvs.pose([0.05, -0.03, 0.7], rpy_deg=[10, -8, 25]), mpcvs.square_target(0.2))
    ours = pixel_interaction_matrix(P[:, 0] / P[:, 2], P[:, 1] / P[:, 2], P[:, 2], (819.2, 819.2, 512, 512, 0.0))
    uv = camera.project_point(P.T)
    np.testing.assert_allclose(ours, camera.visjac_p(uv, P[:, 2]), rtol=1e-10, atol=1e-9)


# --------------------------------------------------------------------------- degenerate views

def test_a_circle_seen_edge_on_is_refused_by_name_and_stays_finite_on_both_paths():
    circle = Circle(radius=0.1)
    edge_on = mpcvs.pose([0.0, 0.0, 0.8], rpy_deg=[90, 0, 0])  # the plane z_o = 0 contains the optical axis
    with pytest.raises(GeometryError, match="edge-on"):
        circle.ellipse(edge_on)
    assert abs(ellipse_condition(circle.conic(edge_on))) < 1e-12
    feature = EllipseFeatures(circle)
    view = pose_view(edge_on)
    assert np.isfinite(feature.value(view, view)).all() and np.isfinite(feature.interaction(view, view)).all()
    s, L = symbolic_function(feature)(edge_on)
    assert np.isfinite(np.asarray(s)).all() and np.isfinite(np.asarray(L)).all()
    with pytest.raises(GeometryError, match="in front"):
        Sphere(radius=0.3).ellipse(mpcvs.pose([0, 0, 0.2]))


def test_the_law_reports_an_edge_on_circle_with_a_finite_twist(seed002_camera):
    target = mpcvs.circle_target(0.1, 8)
    task = mpcvs.Scenario(name="c", camera=seed002_camera, target_points=target,
                          initial_pose=mpcvs.pose([0, 0, 0.8], rpy_deg=[20, 0, 0]),
                          desired_pose=mpcvs.pose([0, 0, 0.6]), estimation=mpcvs.Estimation(pose="oracle"),
                          features=(EllipseFeatures(Circle(radius=0.1)),)).servo_task(seed002_camera)
    law = mpcvs.IBVS(features=EllipseFeatures(Circle(radius=0.1)))
    law.reset(task)
    edge_on = mpcvs.pose([0.0, 0.0, 0.8], rpy_deg=[90, 0, 0])
    p = transform_points(edge_on, target)
    observation = mpcvs.Observation(time=0.0, pixels=seed002_camera.project(p), depths=p[:, 2], cMo=edge_on,
                                    points=p, wMc=pose_inverse(edge_on), previous_control=np.zeros(6),
                                    visible=np.ones(8, bool))
    command = law.step(observation)
    assert np.isfinite(command.control).all()
    assert command.status != mpcvs.Status.OK


def test_geometry_and_registered_names_are_checked():
    with pytest.raises(ConfigurationError, match="radius"):
        Circle(radius=0.0)
    with pytest.raises(ConfigurationError, match="normal"):
        Circle(normal=(0, 0, 0))
    with pytest.raises(ConfigurationError, match="centre"):
        Sphere(centre=(0, 0))
    with pytest.raises(ConfigurationError, match="shape"):
        EllipseFeatures("circle")
    circle = resolve_feature("ellipse-circle")
    sphere = resolve_feature("ellipse-sphere")
    assert isinstance(circle.shape, Circle) and isinstance(sphere.shape, Sphere)
    assert circle.needs == frozenset({"pose"}) and circle.dimension(8) == 5
    assert circle.settings()["shape"]["kind"] == "circle"
    assert np.allclose(Circle(normal=(0, 0, 2)).normal, (0, 0, 1))


def test_interaction_rows_reduce_to_the_point_rows_for_a_vanishing_ellipse():
    x, y, Z = 0.1, -0.2, 0.7
    rows = ellipse_interaction_rows(x, y, 0.0, 0.0, 0.0, 0.0, 0.0, 1 / Z)
    np.testing.assert_allclose(rows[:2], mpcvs.features.point_interaction_matrix(np.array([x]), np.array([y]),
                                                                                  np.array([Z])), atol=1e-15)
    assert conic_ellipse([[1.0, 0, 0], [0, 1.0, 0], [0, 0, -0.01]]) == pytest.approx([0, 0, 0.0025, 0, 0.0025])


# --------------------------------------------------------------------------- closed loop

def circle_scenario(camera: mpcvs.PinholeCamera, initial: np.ndarray, duration: float = 8.0) -> mpcvs.Scenario:
    return mpcvs.Scenario(name="circle", camera=camera, target_points=mpcvs.circle_target(0.1, 8),
                          initial_pose=initial, desired_pose=mpcvs.pose([0, 0, 0.6]),
                          simulation=mpcvs.SimulationSettings(duration=duration),
                          estimation=mpcvs.Estimation(pose="oracle"))


def test_ibvs_on_the_ellipse_of_a_circle_servoes_the_ellipse(seed002_camera):
    """Five features cannot fix the rotation about the circle's axis: the run ends on the time
    limit with the ellipse (computed from the recorded true poses) at its goal."""
    scenario = circle_scenario(seed002_camera, mpcvs.pose([0.08, -0.05, 0.9], rpy_deg=[15, -10, 30]))
    feature = EllipseFeatures(Circle(radius=0.1))
    run = mpcvs.simulate(scenario, mpcvs.IBVS(features=feature, gain=1.0))
    goal = feature.shape.ellipse(scenario.desired_pose)
    errors = [np.abs(feature.shape.ellipse(pose_inverse(wMc)) - goal).max() for wMc in run.wMc]
    assert errors[0] > 0.05
    assert errors[-1] < 1e-3 * errors[0]
    assert run.meta["outcome"] == "time_limit"
    assert np.isfinite(run.twist).all() and (run.status[:-1] == mpcvs.Status.OK).all()
    assert run.meta["features"][0]["shape"]["kind"] == "circle"


def test_the_law_inverts_the_rank_three_matrix_of_a_sphere_in_its_compiled_step(seed002_camera):
    """The ellipse of a sphere declares its structural rank (3 of 5 rows): the compiled step's
    full-rank factorization gives numpy's pseudo-inverse twist (to 1e-9) and reports ok; a matrix
    with a further rank loss, or of another rank than declared, is reported (ratio 0)."""
    from mpcvs.controller import Observation
    from mpcvs.laws.proportional import known_rank_solve

    target = mpcvs.circle_target(0.05, 4)
    feature = EllipseFeatures(Sphere(radius=0.05))
    scenario = mpcvs.Scenario(name="sphere", camera=seed002_camera, target_points=target,
                              initial_pose=mpcvs.pose([0.05, -0.04, 0.9]), desired_pose=mpcvs.pose([0, 0, 0.6]))
    law = mpcvs.IBVS(features=feature, gain=0.7)
    law.reset(scenario.servo_task(seed002_camera))
    rng = np.random.default_rng(11)
    for _ in range(20):
        cMo = mpcvs.pose(rng.uniform([-0.1, -0.1, 0.4], [0.1, 0.1, 1.2]), rpy_deg=rng.uniform(-30, 30, 3))
        points = transform_points(cMo, target)
        command = law.step(Observation(time=0.0, pixels=seed002_camera.project(points), depths=points[:, 2],
                                       cMo=cMo, points=points, wMc=pose_inverse(cMo), previous_control=np.zeros(6)))
        assert command.status == mpcvs.Status.OK
        L = feature.interaction(pose_view(cMo), None)
        expected = -0.7 * np.linalg.pinv(L, rcond=1e-9) @ law.last_error
        np.testing.assert_allclose(command.control, expected, rtol=0, atol=1e-9 * np.abs(expected).max())
    l_hat, e = ca.SX.sym("L", 5, 6), ca.SX.sym("e", 5)
    solve = ca.Function("solve", [l_hat, e], list(known_rank_solve(l_hat, feature.independent_rows(4), e)))
    L = feature.interaction(pose_view(mpcvs.pose([0.02, 0.01, 0.7])), None)
    direction, ratio = solve(L, np.arange(5.0))
    assert float(ratio) > 1e-3
    rank_two = L.copy()
    rank_two[2] = rank_two[4] = rank_two[0] + rank_two[1]   # the rows of (x_g, y_g, n20 + n02) dependent
    assert float(solve(rank_two, np.arange(5.0))[1]) < 1e-6
    assert float(solve(rng.normal(size=(5, 6)), np.arange(5.0))[1]) == 0.0   # rank 5, not the declared 3
