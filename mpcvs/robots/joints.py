r"""Joints of a serial arm: Denavit-Hartenberg links and the one joint form the kinematics uses.

Every joint, whatever its description, is reduced to a :class:`Joint`:

.. math:: {}^{i-1}M_i(q_i) = P_i \; J_i(q_i + o_i) \; Q_i

with :math:`P_i, Q_i` constant poses (``pre``, ``post``), :math:`o_i` an ``offset`` and
:math:`J_i` a rotation about (revolute) or a translation along (prismatic) the unit ``axis``
expressed in the frame :math:`P_i`. The joint acts about the axis through the origin of
:math:`{}^{0}M_{i-1} P_i`; that is all the geometric Jacobian needs
(:mod:`mpcvs.robots.kinematics`).

Denavit-Hartenberg links (:class:`DHLink`) in both conventions map onto it:

- standard (Denavit-Hartenberg 1955; Spong, Hutchinson and Vidyasagar, *Robot Modeling and
  Control*, sec. 3.2): :math:`A_i = R_z(\theta_i)\,T_z(d_i)\,T_x(a_i)\,R_x(\alpha_i)`;
- modified (Craig, *Introduction to Robotics*, sec. 3.4):
  :math:`A_i = R_x(\alpha_{i-1})\,T_x(a_{i-1})\,R_z(\theta_i)\,T_z(d_i)`,

where :math:`\theta_i = q_i + \theta^0_i` for a revolute joint and :math:`d_i = q_i + d^0_i` for a
prismatic one. :math:`R_z` commutes with :math:`T_z`, which gives the (pre, axis, post) split.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import casadi as ca
import numpy as np

from ..backend import ops_for
from ..errors import ConfigurationError
from ..geometry import homogeneous, skew

__all__ = ["JointType", "Joint", "DHLink", "rot_x", "rot_z", "translation", "joint_motion",
           "dh_matrix", "constant"]

JointType = Literal["revolute", "prismatic"]
_JOINT_TYPES = ("revolute", "prismatic")
# Constant entries smaller than this are float noise (cos(pi/2) = 6e-17) and are set to 0, which
# keeps the CasADi expressions sparse.
_NOISE = 1e-15


def rot_x(angle: float) -> np.ndarray:
    """Pose :math:`R_x(\\alpha)` (NumPy, constant parameters)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_z(angle: float) -> np.ndarray:
    """Pose :math:`R_z(\\theta)` (NumPy, constant parameters)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])


def translation(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    """Pure translation pose :math:`T(x, y, z)`."""
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def _clean(m: np.ndarray) -> np.ndarray:
    m = np.array(m, dtype=float)
    m[np.abs(m) < _NOISE] = 0.0
    return m


def constant(m: np.ndarray, symbolic: bool) -> Any:
    """A constant matrix for the back end: itself (NumPy) or a sparse constant ``SX`` (CasADi)."""
    return ca.SX(ca.sparsify(ca.DM(m))) if symbolic else m


@dataclass(frozen=True)
class Joint:
    """One actuated joint in the form :math:`P\\,J(q + o)\\,Q` (module docstring).

    Parameters
    ----------
    kind : {"revolute", "prismatic"}
    axis : (3,) array
        Unit axis of the motion in the frame ``pre``.
    pre, post : (4, 4) arrays
        Constant poses before and after the motion.
    offset : float
        Added to ``q`` (rad or m): the joint value at which the motion is the identity is ``-offset``.
    name : str
    """

    kind: JointType
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    pre: np.ndarray = field(default_factory=lambda: np.eye(4))
    post: np.ndarray = field(default_factory=lambda: np.eye(4))
    offset: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind not in _JOINT_TYPES:
            raise ConfigurationError(f"joint {self.name!r}: kind {self.kind!r} not in {_JOINT_TYPES}")
        axis = np.asarray(self.axis, dtype=float).reshape(3)
        norm = float(np.linalg.norm(axis))
        if not np.isfinite(norm) or norm < 1e-12:
            raise ConfigurationError(f"joint {self.name!r}: axis {axis} has no direction")
        object.__setattr__(self, "axis", _clean(axis / norm))
        for name in ("pre", "post"):
            pose = np.asarray(getattr(self, name), dtype=float)
            if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
                raise ConfigurationError(f"joint {self.name!r}: {name} is not a finite 4x4 pose")
            object.__setattr__(self, name, _clean(pose))
        object.__setattr__(self, "offset", float(self.offset))

    @property
    def revolute(self) -> bool:
        return self.kind == "revolute"


def joint_motion(joint: Joint, q: Any) -> Any:
    r"""The motion :math:`J(q + o)` of a joint: rotation by Rodrigues' formula
    :math:`R = I + \sin\theta\,[u]_\times + (1-\cos\theta)[u]_\times^2` or translation
    :math:`(q + o)\,u`. ``q`` is a float or a CasADi scalar."""
    ops = ops_for(q)
    value = q + joint.offset
    u = joint.axis
    if joint.kind == "prismatic":
        return homogeneous(ops.eye(3), ops.vector([value * u[0], value * u[1], value * u[2]]))
    c, s = ops.cos(value), ops.sin(value)
    if u[0] == 0.0 and u[1] == 0.0:  # about +-z: the familiar closed form, no zero products
        s = s * u[2]
        rotation = ops.matrix([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    else:
        ux = skew(u)
        rotation = (constant(np.eye(3), ops.symbolic) + s * constant(ux, ops.symbolic)
                    + (1.0 - c) * constant(ux @ ux, ops.symbolic))
    return homogeneous(rotation, ops.zeros(3))


@dataclass(frozen=True)
class DHLink:
    r"""A Denavit-Hartenberg link (module docstring for both conventions).

    Parameters
    ----------
    a, alpha, d, theta : float
        Link length (m), twist (rad), offset (m) and angle (rad). ``theta`` is the joint offset
        of a revolute joint and ``d`` that of a prismatic one. In the modified convention ``a`` and
        ``alpha`` are :math:`a_{i-1}, \alpha_{i-1}` (Craig), as in the tables of Franka's documents.
    kind : {"revolute", "prismatic"}
    convention : {"standard", "modified"}
    name : str
    """

    a: float = 0.0
    alpha: float = 0.0
    d: float = 0.0
    theta: float = 0.0
    kind: JointType = "revolute"
    convention: Literal["standard", "modified"] = "standard"
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind not in _JOINT_TYPES:
            raise ConfigurationError(f"DH link {self.name!r}: kind {self.kind!r} not in {_JOINT_TYPES}")
        if self.convention not in ("standard", "modified"):
            raise ConfigurationError(f"DH link {self.name!r}: convention {self.convention!r} "
                                     "is neither 'standard' nor 'modified'")
        values = (self.a, self.alpha, self.d, self.theta)
        if not all(np.isfinite(float(v)) for v in values):
            raise ConfigurationError(f"DH link {self.name!r}: non-finite parameter in {values}")

    def to_joint(self) -> Joint:
        """The :class:`Joint` with the same transform."""
        a, alpha, d, theta = self.a, self.alpha, self.d, self.theta
        rev = self.kind == "revolute"
        offset = theta if rev else d
        if self.convention == "standard":
            pre = np.eye(4) if rev else rot_z(theta)
            post = (translation(z=d) if rev else np.eye(4)) @ translation(x=a) @ rot_x(alpha)
        else:
            pre = rot_x(alpha) @ translation(x=a) @ (np.eye(4) if rev else rot_z(theta))
            post = translation(z=d) if rev else np.eye(4)
        return Joint(self.kind, np.array([0.0, 0.0, 1.0]), pre, post, offset, self.name)


def dh_matrix(link: DHLink, q: Any) -> Any:
    r"""Closed-form link transform of a DH link (used to check :meth:`DHLink.to_joint`).

    Standard, with :math:`c = \cos\theta, s = \sin\theta, c_\alpha, s_\alpha`:

    .. math:: \begin{pmatrix} c & -s c_\alpha & s s_\alpha & a c\\ s & c c_\alpha & -c s_\alpha & a s\\
              0 & s_\alpha & c_\alpha & d\\ 0&0&0&1\end{pmatrix}

    modified: :math:`\begin{pmatrix} c & -s & 0 & a\\ s c_\alpha & c c_\alpha & -s_\alpha & -d s_\alpha\\
    s s_\alpha & c s_\alpha & c_\alpha & d c_\alpha\\ 0&0&0&1\end{pmatrix}`.
    """
    ops = ops_for(q)
    rev = link.kind == "revolute"
    theta = q + link.theta if rev else link.theta + 0.0 * q
    d = link.d + 0.0 * q if rev else q + link.d
    c, s = ops.cos(theta), ops.sin(theta)
    ca_, sa = float(np.cos(link.alpha)), float(np.sin(link.alpha))
    a = link.a
    if link.convention == "standard":
        rows = [[c, -s * ca_, s * sa, a * c], [s, c * ca_, -c * sa, a * s], [0.0, sa, ca_, d]]
    else:
        rows = [[c, -s, 0.0, a], [s * ca_, c * ca_, -sa, -d * sa], [s * sa, c * sa, ca_, d * ca_]]
    return ops.matrix(rows + [[0.0, 0.0, 0.0, 1.0]])
