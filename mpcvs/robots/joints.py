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

A joint's drive (:func:`drive_velocity`) holds a velocity over each period inside its speed,
acceleration and position limits, braking before a position limit (:func:`braking_speed`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import casadi as ca
import numpy as np

from ..backend import ops_for
from ..constraints import scale_into_box
from ..errors import ConfigurationError
from ..geometry import homogeneous, skew

__all__ = ["JointType", "Joint", "DHLink", "rot_x", "rot_z", "translation", "joint_motion",
           "dh_matrix", "constant", "braking_speed", "drive_velocity", "DriveClips"]

JointType = Literal["revolute", "prismatic"]
_JOINT_TYPES = ("revolute", "prismatic")
# Constant entries smaller than this are float noise (cos(pi/2) = 6e-17) and are set to 0, which
# keeps the CasADi expressions sparse.
_NOISE = 1e-15


def rot_x(angle: float) -> np.ndarray:
    r"""Pose :math:`R_x(\alpha)` (NumPy, constant parameters).

    Parameters
    ----------
    angle : float
        Angle (rad).

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        The pose.
    """
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_z(angle: float) -> np.ndarray:
    r"""Pose :math:`R_z(\theta)` (NumPy, constant parameters).

    Parameters
    ----------
    angle : float
        Angle (rad).

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        The pose.
    """
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])


def translation(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    """Pure translation pose :math:`T(x, y, z)`.

    Parameters
    ----------
    x, y, z : float, optional
        Translation (m).

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        The pose.
    """
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def _clean(m: np.ndarray) -> np.ndarray:
    m = np.array(m, dtype=float)
    m[np.abs(m) < _NOISE] = 0.0
    return m


def constant(m: np.ndarray, symbolic: bool) -> Any:
    """A constant matrix for the back end: itself (NumPy) or a sparse constant ``SX`` (CasADi).

    Parameters
    ----------
    m : numpy.ndarray
        The matrix.
    symbolic : bool
        Whether the CasADi back end is used.

    Returns
    -------
    numpy.ndarray or casadi.SX
        The constant.
    """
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
        """Whether the joint turns (else it slides).
        """
        return self.kind == "revolute"


def joint_motion(joint: Joint, q: Any) -> Any:
    r"""The motion :math:`J(q + o)` of a joint: rotation by Rodrigues' formula
    :math:`R = I + \sin\theta\,[u]_\times + (1-\cos\theta)[u]_\times^2` or translation
    :math:`(q + o)\,u`. ``q`` is a float or a CasADi scalar.

    Parameters
    ----------
    joint : Joint
        The joint (axis, kind, offset o).
    q : float or casadi.SX
        Its position.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (4, 4)
        The joint's motion.
    """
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
        """The :class:`Joint` with the same transform.

        Returns
        -------
        Joint
            The equivalent joint.
        """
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

    Parameters
    ----------
    link : DHLink
        The link's DH parameters.
    q : float or casadi.SX
        Joint position.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (4, 4)
        The link transform.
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


def braking_speed(distance: np.ndarray, acceleration: np.ndarray, dt: float) -> np.ndarray:
    r"""The largest speed toward a position limit ``distance`` away from which a drive holding
    each velocity for a period :math:`\Delta t` and changing it by at most :math:`s = a\Delta t`
    per period still stops at the limit without crossing it.

    Braking as hard as allowed from :math:`v` holds :math:`v, v - s, \dots, v - ps` (:math:`p` the
    last with a positive speed) and covers :math:`D(v) = \Delta t\,\big((p+1)v - s\,p(p+1)/2\big)`,
    continuous and increasing, :math:`D(ms) = \Delta t\, s\, m(m+1)/2`. Its inverse is the bound

    .. math:: V(d) = \frac{d}{(m+1)\Delta t} + \frac{m s}{2}, \qquad
              m = \Big\lfloor \sqrt{\tfrac14 + \tfrac{2d}{a\Delta t^2}} - \tfrac12 \Big\rfloor,

    (:math:`m` the largest whole number with :math:`\Delta t\, s\, m(m+1)/2 \le d`). Since
    :math:`D(v) = \Delta t\, v + D(v - s)`, :math:`V(d - \Delta t\,V(d)) = V(d) - s`: from any
    :math:`v \le V(d)` the next period's bound is within one acceleration step of :math:`v`
    (:math:`V` increases), so braking at the bound never needs more than the acceleration limit and
    ends at the limit (:math:`m = 0`: :math:`V = d/\Delta t`, the last period). As
    :math:`\Delta t \to 0`, :math:`V \to \sqrt{2ad}`: the braking distance :math:`v^2/(2a)`.
    ``distance`` below 0 counts as 0; an infinite one (no limit) gives ``inf``; an infinite
    acceleration :math:`d/\Delta t` (the limit reached in one period).

    Parameters
    ----------
    distance : numpy.ndarray, shape (n,)
        Distance to the position limit (>= 0).
    acceleration : numpy.ndarray, shape (n,)
        Acceleration bound.
    dt : float
        The period (s).

    Returns
    -------
    numpy.ndarray, shape (n,)
        The largest speed toward the limit.
    """
    d = np.maximum(np.asarray(distance, dtype=float), 0.0)
    step = np.asarray(acceleration, dtype=float) * dt
    with np.errstate(invalid="ignore", divide="ignore"):
        m = np.floor(np.sqrt(0.25 + 2.0 * d / (step * dt)) - 0.5)
        m = np.where(np.isfinite(m), np.maximum(m, 0.0), 0.0)
        speed = d / ((m + 1.0) * dt) + np.where(m > 0, 0.5 * m * step, 0.0)
    return np.where(np.isinf(d), np.inf, speed)


@dataclass(frozen=True)
class DriveClips:
    """Which limit changed a command in :func:`drive_velocity`.

    Attributes
    ----------
    velocity : bool
        The command was scaled into the speed box.
    acceleration : bool
        Its change was scaled into the acceleration box.
    position : (n,) bool array
        The joints whose position limit lowered their speed (braking, or stopped at the limit).
    """

    velocity: bool
    acceleration: bool
    position: np.ndarray

    @property
    def any(self) -> bool:
        """Whether any limit acted.
        """
        return bool(self.velocity or self.acceleration or self.position.any())


def drive_velocity(q: np.ndarray, previous: np.ndarray, command: np.ndarray, dt: float, lower: np.ndarray,
                   upper: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> tuple[np.ndarray, DriveClips]:
    r"""The joint velocity a drive holds over the next period, inside every limit, and its clips.

    1. the command scaled into the speed box keeping its direction,
       :math:`\bar u = u / \max(1, \max_i |u_i|/\dot q_i^{max})`;
    2. its change from ``previous`` scaled into the acceleration box keeping its direction,
       :math:`v = \dot q_{k-1} + \Delta/\max(1, \max_i |\Delta_i|/(\ddot q_i^{max}\Delta t))`;
    3. per joint, the speed toward a position limit lowered to :func:`braking_speed` of the
       distance to it: :math:`-V(q_i - q_i^{min}) \le v_i \le V(q_i^{max} - q_i)`.

    Step 3 only lowers :math:`|v_i|`, so the speed bound holds; and when ``previous`` itself
    respected the braking bound (as every velocity this function returned does, from rest inside the
    limits) :math:`V \ge \dot q_{k-1,i} - \ddot q_i^{max}\Delta t`, so the acceleration bound holds
    too and :math:`q + \Delta t\, v` stays within the limits. Pure: NumPy in, NumPy out.

    Parameters
    ----------
    q : numpy.ndarray, shape (n,)
        Joint positions now.
    previous : numpy.ndarray, shape (n,)
        Velocity held over the last period.
    command : numpy.ndarray, shape (n,)
        Commanded velocity.
    dt : float
        The period (s).
    lower, upper : numpy.ndarray, shape (n,)
        Position limits.
    velocity : numpy.ndarray, shape (n,)
        Speed limits.
    acceleration : numpy.ndarray, shape (n,)
        Acceleration limits.

    Returns
    -------
    velocity : numpy.ndarray, shape (n,)
        The velocity held over the next period.
    clips : DriveClips
        Which limits acted.
    """
    bounded, velocity_clipped = scale_into_box(command, velocity)
    change, acceleration_clipped = scale_into_box(bounded - previous, acceleration * dt)
    v = previous + change if acceleration_clipped else bounded
    up, down = braking_speed(upper - q, acceleration, dt), braking_speed(q - lower, acceleration, dt)
    braked = np.clip(v, -down, up)
    return braked, DriveClips(velocity_clipped, acceleration_clipped, braked != v)
