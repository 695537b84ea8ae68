"""Arm kinematics, models, URDF loading, camera mountings and singularity measures (mpcvs.robots).

Independent references: roboticstoolbox-python (Corke) for FK and Jacobians, fourth-order
central differences, CasADi's algorithmic differentiation, and the closed forms of seed 002.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpcvs.errors import ConfigurationError, GeometryError
from mpcvs.geometry import pose_inverse, rotation_from_rpy, vee
from mpcvs.robots import (DHLink, Joint, JointLimits, SerialArm, condition_number,
                          dh_matrix, eye_in_hand_points, eye_to_hand_points, is_singular,
                          jacobian_rank, load_urdf, manipulability, panda, planar_2r, ur5)

DATA = Path(__file__).resolve().parent.parent / "mpcvs" / "robots" / "data"
MODELS = {"planar": planar_2r, "ur5": ur5, "panda": panda}
TOL = 1e-9
FAST = settings(max_examples=25, deadline=None)


def unit_configs(n: int) -> st.SearchStrategy[list[float]]:
    """n numbers in [0, 1], mapped into an arm's position limits by :func:`within`."""
    return st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n)


def within(arm: SerialArm, unit: list[float]) -> np.ndarray:
    lo = np.maximum(arm.limits.lower, -np.pi)
    up = np.minimum(arm.limits.upper, np.pi)
    return lo + np.asarray(unit) * (up - lo)


def derivative(f, q: np.ndarray, h: float = 1e-3) -> np.ndarray:
    """Fourth-order central difference of f (array-valued) at q, one column per joint, stacked last."""
    cols = []
    for e in np.eye(q.size):
        cols.append((-f(q + 2 * h * e) + 8 * f(q + h * e) - 8 * f(q - h * e) + f(q - 2 * h * e))
                    / (12 * h))
    return np.stack(cols, axis=-1)


def fd_jacobians(arm: SerialArm, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """bJe and eJe from differences of bMe: v = dp/dq, [w]x = dR/dq R^T (base) or R^T dR/dq."""
    pose = arm.forward_kinematics(q)
    rot = pose[:3, :3]
    d = derivative(lambda x: arm.forward_kinematics(x), q)  # 4 x 4 x n
    lin = d[:3, 3, :]
    w_base = np.stack([vee(d[:3, :3, i] @ rot.T) for i in range(q.size)], axis=1)
    w_body = np.stack([vee(rot.T @ d[:3, :3, i]) for i in range(q.size)], axis=1)
    return np.vstack([lin, w_base]), np.vstack([rot.T @ lin, w_body])


# --- DH links ---------------------------------------------------------------------------------

dh_params = st.tuples(st.floats(-1, 1), st.floats(-np.pi, np.pi), st.floats(-1, 1),
                      st.floats(-np.pi, np.pi), st.sampled_from(["revolute", "prismatic"]),
                      st.sampled_from(["standard", "modified"]), st.floats(-2, 2))


@FAST
@given(dh_params)
def test_dh_link_joint_form_matches_closed_form(params):
    a, alpha, d, theta, kind, convention, q = params
    link = DHLink(a, alpha, d, theta, kind, convention)
    arm = SerialArm("one", [link], JointLimits.create(1, -3, 3, 1), source="test")
    np.testing.assert_allclose(arm.forward_kinematics([q]), dh_matrix(link, q), atol=1e-14)


def test_planar_jacobian_is_seed_002_closed_form():
    l1, l2 = 0.7, 0.4
    arm, q = planar_2r(l1, l2), np.array([0.3, -1.1])
    s1, c1, s12, c12 = np.sin(q[0]), np.cos(q[0]), np.sin(q.sum()), np.cos(q.sum())
    expected = np.array([[-(l1 * s1 + l2 * s12), -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12],
                         [0, 0], [0, 0], [0, 0], [1, 1]])
    np.testing.assert_allclose(arm.jacobian_base(q), expected, atol=1e-15)


@pytest.mark.parametrize("name", ["planar", "ur5", "panda"])
def test_symbolic_and_numeric_paths_agree(name):
    arm = MODELS[name]()
    f = arm.kinematics_function()
    assert arm.kinematics_function() is f and f.name_out() == ["bMe", "eJe", "bJe"]
    qs = ca.SX.sym("q", arm.dof)
    position_jac = ca.Function("pj", [qs], [ca.jacobian(arm.symbolic_kinematics(qs).bMe[:3, 3], qs)])
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = arm.random_configuration(rng)
        k = arm.kinematics(q)
        b_m_e, e_j_e, b_j_e = (np.array(v) for v in f(q))
        np.testing.assert_allclose(b_m_e, k.bMe, atol=1e-14)
        np.testing.assert_allclose(e_j_e, k.eJe, atol=1e-14)
        np.testing.assert_allclose(b_j_e, k.bJe, atol=1e-14)
        np.testing.assert_allclose(np.array(position_jac(q)), k.bJe[:3], atol=1e-14)


# --- published limits and validation ----------------------------------------------------------

def test_published_limits():
    p = panda().limits
    np.testing.assert_array_equal(p.upper, [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
    np.testing.assert_array_equal(p.lower, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
    np.testing.assert_array_equal(p.velocity, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_array_equal(p.acceleration, [15, 7.5, 10, 12.5, 15, 20, 20])
    np.testing.assert_array_equal(p.effort, [87] * 4 + [12] * 3)
    u = ur5().limits
    np.testing.assert_array_equal(u.upper, [2 * np.pi] * 6)
    np.testing.assert_array_equal(u.velocity, [np.pi] * 6)
    assert np.all(np.isinf(u.acceleration)) and np.all(ur5(acceleration=3.0).limits.acceleration == 3.0)
    for factory in MODELS.values():
        assert factory().source and "Source" in factory.__doc__


def test_invalid_input_raises_configuration_error():
    with pytest.raises(ConfigurationError, match="lower"):
        JointLimits.create(2, [0, 1], [0, 0], 1)
    with pytest.raises(ConfigurationError, match="velocity"):
        JointLimits.create(2, -1, 1, 0.0)
    with pytest.raises(ConfigurationError, match="q has 3"):
        ur5().forward_kinematics(np.zeros(3))
    with pytest.raises(ConfigurationError, match="kind"):
        DHLink(kind="spherical")
    with pytest.raises(ConfigurationError, match="axis"):
        Joint("revolute", axis=np.zeros(3))
    with pytest.raises(ConfigurationError, match="limits for"):
        SerialArm("x", [DHLink()], JointLimits.create(2, -1, 1, 1), source="test")
    assert ur5().within_limits(np.zeros(6)) and not panda().within_limits(np.zeros(7))


# --- URDF ------------------------------------------------------------------------------------

def test_panda_urdf_matches_dh_model_and_limits():
    arm, ref = load_urdf(DATA / "panda.urdf", acceleration=panda().limits.acceleration), panda()
    assert arm.dof == 7 and arm.joint_names[0] == "panda_joint1"
    for name in ("lower", "upper", "velocity", "acceleration", "effort"):
        np.testing.assert_array_equal(getattr(arm.limits, name), getattr(ref.limits, name))
    rng = np.random.default_rng(6)
    for _ in range(10):
        q = ref.random_configuration(rng)
        a, b = arm.kinematics(q), ref.kinematics(q)
        np.testing.assert_allclose(a.bMe, b.bMe, atol=1e-12)
        np.testing.assert_allclose(a.eJe, b.eJe, atol=1e-12)
    q = ca.SX.sym("q", 7)
    f = ca.Function("f", [q], [arm.symbolic_kinematics(q).eJe])
    np.testing.assert_allclose(np.array(f(np.full(7, 0.2))), ref.jacobian_end_effector(np.full(7, 0.2)),
                               atol=1e-12)


SYNTHETIC = """<robot name="synthetic">
  <link name="world"/><link name="l0"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tip"/>
  <joint name="mount" type="fixed"><parent link="world"/><child link="l0"/>
    <origin xyz="0.1 0 0.2" rpy="0 0 0.5"/></joint>
  <joint name="slide" type="prismatic"><parent link="l0"/><child link="l1"/>
    <origin xyz="0 0.3 0" rpy="0.2 -0.4 0.1"/><axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="0.4" velocity="0.5" effort="100"/></joint>
  <joint name="spin" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.25"/><axis xyz="0 1 1"/><limit velocity="3" effort="5"/></joint>
  <joint name="tilt" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.2 0 0" rpy="1.0 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="-1" upper="1" velocity="2" effort="5"/></joint>
  <joint name="flange" type="fixed"><parent link="l3"/><child link="tip"/>
    <origin xyz="0 0 0.1" rpy="0 1.5707963267948966 0"/></joint>
</robot>"""


def _pose(xyz, rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rotation_from_rpy(*rpy), xyz
    return m


def _axis_pose(axis, q, prismatic=False) -> np.ndarray:
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    if prismatic:
        return _pose(q * u)
    ux = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    m = np.eye(4)
    m[:3, :3] = np.eye(3) + np.sin(q) * ux + (1 - np.cos(q)) * ux @ ux
    return m


def test_synthetic_urdf_prismatic_continuous_fixed_and_axes():
    arm = load_urdf(SYNTHETIC)
    assert arm.joint_names == ("slide", "spin", "tilt") and arm.name == "synthetic"
    np.testing.assert_array_equal(arm.limits.lower, [-0.1, -np.inf, -1])
    np.testing.assert_array_equal(arm.limits.velocity, [0.5, 3, 2])
    q = np.array([0.15, 2.0, -0.6])
    expected = (_pose((0.1, 0, 0.2), (0, 0, 0.5)) @ _pose((0, 0.3, 0), (0.2, -0.4, 0.1))
                @ _axis_pose((1, 0, 0), q[0], True) @ _pose((0, 0, 0.25)) @ _axis_pose((0, 1, 1), q[1])
                @ _pose((0.2, 0, 0), (1.0, 0, 0)) @ _axis_pose((0, 0, -1), q[2])
                @ _pose((0, 0, 0.1), (0, np.pi / 2, 0)))
    np.testing.assert_allclose(arm.forward_kinematics(q), expected, atol=1e-14)
    b_fd, e_fd = fd_jacobians(arm, q)
    np.testing.assert_allclose(arm.jacobian_base(q), b_fd, atol=TOL)
    np.testing.assert_allclose(arm.jacobian_end_effector(q), e_fd, atol=TOL)
    partial = load_urdf(SYNTHETIC, tip="l2", base="l0")
    assert partial.joint_names == ("slide", "spin")


@pytest.mark.parametrize("text, match", [
    (SYNTHETIC.replace('type="continuous"', 'type="floating"'), "not supported"),
    (SYNTHETIC.replace('xyz="0 0.3 0"', 'xyz="0 zero 0"'), "cannot read"),
    ("<robot", "cannot read URDF"),
])
def test_bad_urdf_raises(text, match):
    with pytest.raises(ConfigurationError, match=match):
        load_urdf(text)


def test_urdf_unknown_base_raises():
    with pytest.raises(ConfigurationError, match="ancestor"):
        load_urdf(SYNTHETIC, tip="l2", base="l3")


# --- camera mountings ------------------------------------------------------------------------

def pinhole(points_camera: np.ndarray) -> np.ndarray:
    """Test-side projection x = X/Z, y = Y/Z of (N, 3) points, stacked (x1, y1, x2, ...)."""
    return (points_camera[:, :2] / points_camera[:, 2:3]).ravel()


def apply(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ pose[:3, :3].T + pose[:3, 3]


def look_at_flange(arm: SerialArm, q: np.ndarray, distance: float = 1.2) -> np.ndarray:
    """A camera pose bMc on the flange's z axis, ``distance`` away, looking back at it."""
    b_m_e = arm.forward_kinematics(q)
    b_m_c = b_m_e @ _pose((0.05, -0.03, distance), (np.pi, 0.1, 0.2))
    return b_m_c


EE_POINTS = np.array([[0.05, 0.0, 0.0], [0.0, 0.05, 0.0], [-0.04, -0.02, 0.03], [0.02, 0.03, -0.02]])
EYE_IN_HAND_EMC = _pose((0.03, -0.05, 0.08), (0.1, -0.2, 0.3))


@pytest.mark.parametrize("name", ["ur5", "panda"])
@FAST
@given(unit=unit_configs(7), perturb=st.lists(st.floats(-0.3, 0.3), min_size=7, max_size=7))
def test_eye_to_hand_jacobian_matches_finite_differences(name, unit, perturb):
    arm = MODELS[name]()
    q0 = within(arm, unit[:arm.dof])
    b_m_c = look_at_flange(arm, q0)  # fixed camera chosen so the points are seen at q0
    q = q0 + np.asarray(perturb[:arm.dof])

    def simulate(x):
        return pinhole(apply(pose_inverse(b_m_c) @ arm.forward_kinematics(x), EE_POINTS))

    k = arm.kinematics(q)
    s, jac = eye_to_hand_points(b_m_c, k.bMe, k.eJe, EE_POINTS)
    np.testing.assert_allclose(s, simulate(q), atol=1e-12)
    np.testing.assert_allclose(jac, derivative(simulate, q), atol=TOL, rtol=1e-9)


@pytest.mark.parametrize("name", ["planar", "ur5", "panda"])
@FAST
@given(unit=unit_configs(7))
def test_eye_in_hand_jacobian_matches_finite_differences(name, unit):
    arm = MODELS[name]()
    q = within(arm, unit[:arm.dof])
    b_m_c = arm.forward_kinematics(q) @ EYE_IN_HAND_EMC
    # static points about 1 m in front of the camera, expressed in the base frame
    points_base = apply(b_m_c, np.array([[0.1, 0.05, 1.0], [-0.1, 0.08, 1.05], [0.0, -0.1, 0.95]]))

    def simulate(x):
        return pinhole(apply(pose_inverse(arm.forward_kinematics(x) @ EYE_IN_HAND_EMC), points_base))

    k = arm.kinematics(q)
    s, jac = eye_in_hand_points(k.bMe, k.eJe, EYE_IN_HAND_EMC, points_base)
    np.testing.assert_allclose(s, simulate(q), atol=1e-12)
    np.testing.assert_allclose(jac, derivative(simulate, q), atol=TOL, rtol=1e-9)


def test_mounting_jacobians_are_the_derivatives_of_the_symbolic_features():
    arm = panda()
    q_sym = ca.SX.sym("q", 7)
    k = arm.symbolic_kinematics(q_sym)
    q = arm.random_configuration(np.random.default_rng(7))
    b_m_c = look_at_flange(arm, q)
    for s, jac in (eye_to_hand_points(b_m_c, k.bMe, k.eJe, EE_POINTS),
                   eye_in_hand_points(k.bMe, k.eJe, EYE_IN_HAND_EMC,
                                      apply(arm.forward_kinematics(q) @ EYE_IN_HAND_EMC,
                                            np.array([[0.1, 0.0, 1.0], [0.0, 0.1, 0.9]])))):
        f = ca.Function("f", [q_sym], [jac, ca.jacobian(s, q_sym)])
        analytic, automatic = (np.array(v) for v in f(q))
        np.testing.assert_allclose(analytic, automatic, atol=1e-12)


def test_points_behind_the_camera_raise():
    arm = ur5()
    k = arm.kinematics(np.zeros(6))
    with pytest.raises(GeometryError, match="behind"):
        eye_in_hand_points(k.bMe, k.eJe, np.eye(4), apply(k.bMe, np.array([[0.0, 0.0, -1.0]])))


# --- singularities ---------------------------------------------------------------------------

def test_ur5_wrist_singularity_detected_without_nan():
    arm = ur5()
    q = np.array([0.3, -1.2, 1.4, -0.5, 0.0, 0.7])  # q5 = 0: axes of joints 4 and 6 parallel
    jac = arm.jacobian_end_effector(q)
    assert jacobian_rank(jac) == 5 and is_singular(jac)
    w = manipulability(jac)
    assert np.isfinite(w) and w < 1e-12
    assert condition_number(jac) == np.inf
    q[4] = 0.4
    jac = arm.jacobian_end_effector(q)
    assert jacobian_rank(jac) == 6 and not is_singular(jac) and manipulability(jac) > 1e-3
    assert np.isfinite(condition_number(jac))


@given(st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi))
@FAST
def test_planar_manipulability_closed_form_and_stretched(q1, q2):
    l1, l2 = 0.5, 0.4
    arm = planar_2r(l1, l2)
    jac = arm.jacobian_base([q1, q2])
    assert manipulability(jac, rows=(0, 1)) == pytest.approx(l1 * l2 * abs(np.sin(q2)), abs=1e-14)
    stretched = arm.jacobian_base([q1, 0.0])
    assert is_singular(stretched, rows=(0, 1)) and not is_singular(stretched)
    assert manipulability(stretched, rows=(0, 1)) == pytest.approx(0.0, abs=1e-15)
    assert condition_number(stretched, rows=(0, 1)) == np.inf


def test_symbolic_manipulability_is_finite_at_singularities():
    arm = ur5()
    q_sym = ca.SX.sym("q", 6)
    w = ca.Function("w", [q_sym], [manipulability(arm.symbolic_kinematics(q_sym).eJe)])
    q = np.array([0.3, -1.2, 1.4, -0.5, 0.4, 0.7])
    assert float(w(q)) == pytest.approx(manipulability(arm.jacobian_end_effector(q)), rel=1e-9)
    q[4] = 0.0
    assert np.isfinite(float(w(q))) and float(w(q)) < 1e-6
    with pytest.raises(GeometryError):
        manipulability(np.full((6, 6), np.nan))
