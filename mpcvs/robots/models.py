r"""Arm models with published kinematic parameters and limits.

Each factory returns a new :class:`~mpcvs.robots.arm.SerialArm`; its ``source`` attribute and its
docstring name where every number comes from. A bound that the maker does not publish is ``inf``
unless the caller supplies one.
"""

from __future__ import annotations

import numpy as np

from .arm import JointLimits, SerialArm
from .joints import DHLink, rot_z, translation

__all__ = ["planar_2r", "ur5", "panda", "PANDA_HAND_TCP"]

_HALF_PI = np.pi / 2

#: Flange-to-TCP pose of the Franka Hand: 0.1034 m along the flange z axis, rotated -pi/4 about it
#: (Franka Control Interface documentation, "Robot and interface specifications", F_T_EE).
PANDA_HAND_TCP = translation(z=0.1034) @ rot_z(-np.pi / 4)


def planar_2r(l1: float = 0.5, l2: float = 0.5, velocity: float = 1.0,
              acceleration: float = 5.0) -> SerialArm:
    r"""The 2-joint planar arm of seed 002 (joint-space IBVS with :math:`J_s = L_s\,{}^cV_e J(q)`).

    Standard DH: two revolute joints about z with :math:`a_1 = l_1`, :math:`a_2 = l_2`,
    :math:`\alpha = d = 0`, so

    .. math:: x = l_1 c_1 + l_2 c_{12},\quad y = l_1 s_1 + l_2 s_{12},\qquad
              J = \begin{pmatrix} -(l_1 s_1 + l_2 s_{12}) & -l_2 s_{12} \\
              l_1 c_1 + l_2 c_{12} & l_2 c_{12} \\ 0&0\\0&0\\0&0\\ 1 & 1 \end{pmatrix}

    Source: seed 002 (the form of J as printed there). The seed gives no numbers: the lengths
    (0.5 m each), the joint range :math:`\pm\pi` and the speed and acceleration bounds are
    illustrative defaults, not a product's data.

    Parameters
    ----------
    l1, l2 : float, optional
        Link lengths (m).
    velocity : float, optional
        Joint speed bound (rad/s).
    acceleration : float, optional
        Joint acceleration bound (rad/s^2).

    Returns
    -------
    SerialArm
        The arm.
    """
    links = [DHLink(a=l1, name="joint1"), DHLink(a=l2, name="joint2")]
    limits = JointLimits.create(2, -np.pi, np.pi, velocity, acceleration)
    return SerialArm("planar-2r", links, limits,
                     source=f"seed 002 (2-DOF planar arm), l1 = {l1} m, l2 = {l2} m; limits illustrative")


def ur5(acceleration: float | np.ndarray = np.inf) -> SerialArm:
    r"""Universal Robots UR5 (CB-series), standard DH.

    =====  =========  =========  ===========
    joint  a (m)      d (m)      alpha (rad)
    =====  =========  =========  ===========
    1      0          0.089159   pi/2
    2      -0.425     0          0
    3      -0.39225   0          0
    4      0          0.10915    pi/2
    5      0          0.09465    -pi/2
    6      0          0.0823     0
    =====  =========  =========  ===========

    Sources: Universal Robots, "DH parameters for calculations of kinematics and dynamics"
    (support article, UR5 column); limits from the UR5 technical specifications: working range
    :math:`\pm 360°` on every joint, joint speed 180 °/s (:math:`\pi` rad/s) on every joint;
    joint torques 150 N m (base, shoulder, elbow) and 28 N m (wrists), as in ROS-Industrial's
    ``ur_description`` joint limits. UR publishes no joint acceleration bound: it is ``inf``
    unless given (``acceleration``). Note that Corke's toolbox models (MATLAB ``mdl_ur5``,
    ``roboticstoolbox.models.DH.UR5``) use d1 = 0.089459, not UR's 0.089159.

    Parameters
    ----------
    acceleration : float or numpy.ndarray, optional
        Joint acceleration bounds (rad/s^2).

    Returns
    -------
    SerialArm
        The arm.
    """
    a = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0]
    d = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823]
    alpha = [_HALF_PI, 0.0, 0.0, _HALF_PI, -_HALF_PI, 0.0]
    names = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"]
    links = [DHLink(a=a[i], alpha=alpha[i], d=d[i], name=names[i]) for i in range(6)]
    limits = JointLimits.create(6, -2 * np.pi, 2 * np.pi, np.pi, acceleration,
                                effort=[150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
    return SerialArm("ur5", links, limits, source=(
        "Universal Robots: DH parameters for calculations of kinematics and dynamics (UR5); "
        "UR5 technical specifications (+-360 deg, 180 deg/s)"))


def panda(tool: np.ndarray | None = None) -> SerialArm:
    """Franka Emika Panda, modified (Craig) DH, end effector at the flange.

    =======  ========  =========  ===========
    joint    a (m)     d (m)      alpha (rad)
    =======  ========  =========  ===========
    1        0         0.333      0
    2        0         0          -pi/2
    3        0         0.316      pi/2
    4        0.0825    0          pi/2
    5        -0.0825   0.384      -pi/2
    6        0         0          pi/2
    7        0.088     0          pi/2
    flange   0         0.107      0
    =======  ========  =========  ===========

    Limits, per joint 1-7 (same document):

    - q_max = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973) rad,
      q_min = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973) rad,
    - dq_max = (2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100) rad/s,
    - ddq_max = (15, 7.5, 10, 12.5, 15, 20, 20) rad/s^2,
    - tau_max = (87, 87, 87, 87, 12, 12, 12) N m.

    Source: Franka Control Interface documentation, "Robot and interface specifications"
    (kinematic parameters table, "Limits for Panda"). These are the Panda's (FER) values; the
    later FR3 has different limits. ``tool`` is a pose on the flange, appended to it: pass
    ``PANDA_HAND_TCP`` for the Franka Hand's TCP (the toolbox's ``models.DH.Panda`` default).

    Parameters
    ----------
    tool : numpy.ndarray, shape (4, 4), optional
        Pose of a tool on the flange (the flange itself by default).

    Returns
    -------
    SerialArm
        The arm.
    """
    a = [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]
    d = [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0]
    alpha = [0.0, -_HALF_PI, _HALF_PI, _HALF_PI, -_HALF_PI, _HALF_PI, _HALF_PI]
    links = [DHLink(a=a[i], alpha=alpha[i], d=d[i], convention="modified", name=f"panda_joint{i + 1}")
             for i in range(7)]
    limits = JointLimits.create(
        7,
        lower=[-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
        upper=[2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
        velocity=[2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100],
        acceleration=[15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],
        effort=[87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
    flange = translation(z=0.107)
    return SerialArm("panda", links, limits,
                     tool=flange if tool is None else flange @ np.asarray(tool, float),
                     source="Franka Control Interface documentation: Robot and interface specifications "
                            "(modified DH table, flange d = 0.107 m; limits for Panda)")
