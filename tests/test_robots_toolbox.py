"""Kinematics of mpcvs.robots against roboticstoolbox-python (Corke), an independent implementation.

Skipped when the toolbox is not installed (it is in the ``test`` extra).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mpcvs.robots import PANDA_HAND_TCP, DHLink, JointLimits, SerialArm, panda, planar_2r, ur5
from test_robots import FAST, MODELS, TOL, dh_params, fd_jacobians, unit_configs, within

rtb = pytest.importorskip("roboticstoolbox")
SE3 = pytest.importorskip("spatialmath").SE3


def rtb_chain(links: list[DHLink]):
    """The same DH chain built with roboticstoolbox-python."""
    made = []
    for ln in links:
        if ln.convention == "standard":
            cls = rtb.RevoluteDH if ln.kind == "revolute" else rtb.PrismaticDH
        else:
            cls = rtb.RevoluteMDH if ln.kind == "revolute" else rtb.PrismaticMDH
        if ln.kind == "revolute":
            made.append(cls(d=ln.d, a=ln.a, alpha=ln.alpha, offset=ln.theta))
        else:
            made.append(cls(theta=ln.theta, a=ln.a, alpha=ln.alpha, offset=ln.d))
    return rtb.DHRobot(made)


@FAST
@given(st.lists(dh_params, min_size=1, max_size=6), st.sampled_from(["standard", "modified"]))
def test_random_dh_chains_match_the_robotics_toolbox(params, convention):
    links = [DHLink(a, al, d, th, kind, convention) for a, al, d, th, kind, _, _ in params]
    q = np.array([p[6] for p in params])
    arm = SerialArm("random", links, JointLimits.create(len(links), -3, 3, 1), source="test")
    ref = rtb_chain(links)
    k = arm.kinematics(q)
    np.testing.assert_allclose(k.bMe, ref.fkine(q).A, atol=TOL)
    np.testing.assert_allclose(k.bJe, ref.jacob0(q), atol=TOL)
    np.testing.assert_allclose(k.eJe, ref.jacobe(q), atol=TOL)


# --- models against the toolbox, differences and the symbolic path ----------------------------

def reference_model(name: str):
    if name == "planar":
        return rtb.models.DH.Planar2()  # a1 = a2 = 1
    if name == "ur5":  # UR's published numbers (the toolbox's UR5 has d1 = 0.089459)
        return rtb_chain(list(ur5().links))
    ref = rtb.models.DH.Panda()  # flange folded into d7; its tool is the hand TCP
    ref.tool = SE3()  # identity: end at the flange
    return ref


@pytest.mark.parametrize("name", ["planar", "ur5", "panda"])
@FAST
@given(unit=unit_configs(7))
def test_models_match_toolbox_and_finite_differences(name, unit):
    arm = planar_2r(1.0, 1.0) if name == "planar" else MODELS[name]()
    q = within(arm, unit[:arm.dof])
    ref = reference_model(name)
    k = arm.kinematics(q)
    np.testing.assert_allclose(k.bMe, ref.fkine(q).A, atol=TOL)
    np.testing.assert_allclose(k.bJe, ref.jacob0(q), atol=TOL)
    np.testing.assert_allclose(k.eJe, ref.jacobe(q), atol=TOL)
    b_fd, e_fd = fd_jacobians(arm, q)
    np.testing.assert_allclose(k.bJe, b_fd, atol=TOL)
    np.testing.assert_allclose(k.eJe, e_fd, atol=TOL)


def test_toolbox_ur5_differs_only_by_its_d1():
    """roboticstoolbox's UR5 uses d1 = 0.089459; UR publishes 0.089159: FK differs by T_z(0.0003)."""
    arm, ref = ur5(), rtb.models.DH.UR5()
    q = arm.random_configuration(np.random.default_rng(3))
    shift = np.eye(4)
    shift[2, 3] = 0.089459 - 0.089159
    np.testing.assert_allclose(ref.fkine(q).A, shift @ arm.forward_kinematics(q), atol=1e-12)


def test_panda_hand_tcp_and_the_toolbox_tool():
    """Franka gives the hand TCP at 0.1034 m; roboticstoolbox's Panda tool uses 0.103 m."""
    toolbox_tool = rtb.models.DH.Panda().tool.A
    np.testing.assert_allclose(toolbox_tool[:3, :3], PANDA_HAND_TCP[:3, :3], atol=1e-15)
    np.testing.assert_allclose(PANDA_HAND_TCP[:3, 3] - toolbox_tool[:3, 3], [0, 0, 0.0004], atol=1e-15)
    arm, ref = panda(tool=PANDA_HAND_TCP), rtb.models.DH.Panda()
    ref.tool = SE3(PANDA_HAND_TCP)
    q = arm.random_configuration(np.random.default_rng(4))
    np.testing.assert_allclose(arm.forward_kinematics(q), ref.fkine(q).A, atol=TOL)
    np.testing.assert_allclose(arm.jacobian_end_effector(q), ref.jacobe(q), atol=TOL)


def test_panda_position_limits_match_the_toolbox():
    ref = rtb.models.DH.Panda()
    np.testing.assert_array_equal(ref.qlim[0], panda().limits.lower)
    np.testing.assert_array_equal(ref.qlim[1], panda().limits.upper)
