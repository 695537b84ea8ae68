r"""A nonholonomic mobile base with a pan camera (the reference case of ViSP's
``vpSimulatorPioneerPan``: a unicycle with a camera on a pan head).

State :math:`x = (x_b, y_b, \theta, \varphi)`: the base's position and heading in the world (floor)
frame, z up, and the pan angle. Control :math:`u = (v, \omega, \dot\varphi)`: the forward speed,
the turn rate and the pan rate. Frames:

.. math::
    {}^wM_c(x) = {}^wM_b(x_b, y_b, \theta)\; T(p)\; R_z(\varphi)\; {}^pM_c,

with :math:`{}^wM_b` the base pose (:math:`R_z(\theta)`, :math:`(x_b, y_b, 0)`), :math:`p` the
pan axis's foot in the base frame, and :math:`{}^pM_c` the camera on the pan head: at
``camera_offset``, looking along the head's x axis (camera z = head x, camera x = -head y,
camera y = -head z). The target is fixed at ``wMo``.

The base moves with the body twist :math:`\xi_b = (v, 0, 0, 0, 0, \omega)` (it cannot slide
sideways: the nonholonomic constraint), the pan head turns about its z axis, so the camera twist
(camera frame) is

.. math::
    \xi = J(x)\,u,\qquad J = \big[\,{}^cV_b\,e_1,\ {}^cV_b\,e_6,\ {}^cV_p\,e_6\,\big]

with :math:`{}^cV_b`, :math:`{}^cV_p` the twist transforms (:func:`~mpcvs.geometry.twist_transform`)
of :math:`{}^cM_b(\varphi)` and :math:`{}^cM_p`; :math:`J` depends on the pan angle only. With
:math:`u` held over :math:`\Delta t` the unicycle moves on an arc, integrated exactly:

.. math::
    \theta^+ = \theta + \omega\Delta t,\quad
    \begin{pmatrix} x_b^+ \\ y_b^+ \end{pmatrix} = \begin{pmatrix} x_b \\ y_b \end{pmatrix}
    + v\Delta t\,\operatorname{sinc}\!\big(\tfrac{\omega\Delta t}{2}\big)
      \begin{pmatrix} \cos(\theta + \omega\Delta t/2) \\ \sin(\theta + \omega\Delta t/2) \end{pmatrix},
    \quad \varphi^+ = \varphi + \dot\varphi\,\Delta t,

the chord of the arc (:math:`v(\sin\theta^+ - \sin\theta)/\omega`, ...), written with
:math:`\operatorname{sinc}(a) = \sin a / a` so that :math:`\omega \to 0` (the straight line) is
smooth: below :math:`|a| = 10^{-4}` the series :math:`1 - a^2/6 + a^4/120` is exact to double
precision, in NumPy and in CasADi alike.

Limits (the drive saturates, the predictive controllers impose them): :math:`|v| \le v^{max}`,
:math:`|\omega| \le \omega^{max}`, :math:`|\dot\varphi| \le \dot\varphi^{max}`, their changes per
period by the accelerations times :math:`\Delta t`, and the pan range
:math:`\varphi^{min} \le \varphi \le \varphi^{max}` (a joint stopped at its limit).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..backend import ops_for
from ..constraints import Constraints, ControlSpace
from ..errors import ConfigurationError
from ..geometry import homogeneous, pose_inverse, twist_transform
from .base import JointRange, Rig, checked_pose, constant

__all__ = ["MobileBasePan", "sinc", "CAMERA_ON_HEAD"]

#: The camera's axes in the pan head's frame: optical axis along the head's x, image x to the
#: head's -y, image y to the head's -z (down).
CAMERA_ON_HEAD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])

_SMALL = 1e-4


def sinc(a: Any) -> Any:
    r"""The cardinal sine :math:`\sin a / a`, smooth through 0.

    Below :math:`|a| = 10^{-4}` the series :math:`1 - a^2/6 + a^4/120`, exact to double precision
    (module docstring).

    Parameters
    ----------
    a : float or numpy.ndarray or casadi.SX or casadi.MX
        The argument.

    Returns
    -------
    float or numpy.ndarray or casadi.SX or casadi.MX
        :math:`\operatorname{sinc}(a)`, elementwise.
    """
    ops = ops_for(a)
    small = ops.fabs(a) < _SMALL
    safe = ops.where(small, 1.0, a)
    a2 = a * a
    return ops.where(small, 1.0 - a2 / 6.0 + a2 * a2 / 120.0, ops.sin(safe) / safe)


def _rot_z(angle: Any) -> Any:
    ops = ops_for(angle)
    c, s = ops.cos(angle), ops.sin(angle)
    return ops.matrix([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= math.inf \
            or math.isnan(value):
        raise ConfigurationError(f"rig.{name} = {value!r}: must be a number > 0 (inf for none)")
    return float(value)


def _vector3(name: str, value: Any) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise ConfigurationError(f"rig.{name} = {value!r}: must be 3 finite numbers (m)")
    return arr


class MobileBasePan(Rig):
    """A unicycle base with a camera on a pan head (module docstring).

    Parameters
    ----------
    wMo : (4, 4)
        The target in the world (floor) frame.
    pan_axis : 3 floats
        The pan axis's foot in the base frame (m).
    camera_offset : 3 floats
        The camera's optical centre in the pan head's frame (m).
    max_speed, max_turn_rate, max_pan_rate : float
        :math:`v^{max}` (m/s), :math:`\\omega^{max}`, :math:`\\dot\\varphi^{max}` (rad/s).
    max_acceleration, max_turn_acceleration, max_pan_acceleration : float
        Bounds on the changes of the three controls (m/s^2, rad/s^2); ``inf`` for none.
    pan_lower, pan_upper : float
        The pan range (rad).
    """

    kind = "mobile-base"
    placement_field = "wMo"

    def __init__(self, wMo: Any, *, pan_axis: Any = (0.1, 0.0, 0.3), camera_offset: Any = (0.05, 0.0, 0.0),
                 max_speed: float = 0.5, max_turn_rate: float = 1.0, max_pan_rate: float = 1.0,
                 max_acceleration: float = 1.0, max_turn_acceleration: float = 2.0,
                 max_pan_acceleration: float = 3.0, pan_lower: float = -math.pi / 2,
                 pan_upper: float = math.pi / 2):
        self.wMo = checked_pose("rig.wMo", wMo)
        self.pan_axis = _vector3("pan_axis", pan_axis)
        self.camera_offset = _vector3("camera_offset", camera_offset)
        self.bound = np.array([_positive("max_speed", max_speed), _positive("max_turn_rate", max_turn_rate),
                               _positive("max_pan_rate", max_pan_rate)])
        self.acceleration = np.array([_positive("max_acceleration", max_acceleration),
                                      _positive("max_turn_acceleration", max_turn_acceleration),
                                      _positive("max_pan_acceleration", max_pan_acceleration)])
        for name, value in (("pan_lower", pan_lower), ("pan_upper", pan_upper)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigurationError(f"rig.{name} = {value!r}: must be a finite angle (rad)")
        if not pan_lower < pan_upper:
            raise ConfigurationError(f"rig.pan_lower = {pan_lower!r}: must be below rig.pan_upper = {pan_upper!r}")
        self.pan_lower, self.pan_upper = float(pan_lower), float(pan_upper)
        self.pMc = homogeneous(CAMERA_ON_HEAD, self.camera_offset)

    @classmethod
    def placed(cls, x0: Any, cMo: Any, **parameters: Any) -> "MobileBasePan":
        """The rig whose target is where the camera sees it at ``cMo`` in the state ``x0``.

        :math:`{}^wM_o = {}^wM_c(x_0)\\,{}^cM_o`.

        Parameters
        ----------
        x0 : array_like
            The initial state :math:`(x_b, y_b, \\theta, \\varphi)`.
        cMo : array_like
            The target's pose in the camera frame in ``x0`` (4x4).
        **parameters
            The other constructor arguments (all but ``wMo``).

        Returns
        -------
        MobileBasePan
            The placed rig.

        Raises
        ------
        ConfigurationError
            When ``x0`` is not 4 finite numbers or ``cMo`` not a pose.
        """
        probe = cls(np.eye(4), **parameters)
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if not probe.is_state(x0):
            raise ConfigurationError(f"rig.initial_state = {x0.tolist()!r}: must be 4 finite numbers (x, y, theta, pan)")
        return cls(probe.camera_pose(x0) @ checked_pose("initial", cMo), **parameters)

    @property
    def state_dimension(self) -> int:
        return 4

    def control_space(self, constraints: Constraints, dt: float) -> ControlSpace:
        return ControlSpace("base speed, turn rate, pan rate", ("v", "omega", "pan_rate"), self.bound.copy(),
                            self.acceleration * dt)

    @property
    def joint_range(self) -> JointRange:
        return JointRange((3,), (2,), np.array([self.pan_lower]), np.array([self.pan_upper]))

    def step(self, x: Any, u: Any, dt: Any) -> Any:
        ops = ops_for(x, u, dt)
        turn = u[1] * dt
        heading = x[2] + 0.5 * turn
        chord = u[0] * dt * sinc(0.5 * turn)
        return ops.vector([x[0] + chord * ops.cos(heading), x[1] + chord * ops.sin(heading), x[2] + turn,
                           x[3] + u[2] * dt])

    def base_pose(self, x: Any) -> Any:
        """The base's pose in the world, :math:`{}^wM_b` (:math:`R_z(\\theta)`, :math:`(x_b, y_b, 0)`).

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The state.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The 4x4 pose.
        """
        ops = ops_for(x)
        return homogeneous(_rot_z(x[2]), ops.vector([x[0], x[1], 0.0]))

    def head_pose(self, pan: Any) -> Any:
        """The pan head's pose in the base frame, :math:`{}^bM_p(\\varphi) = T(p)\\,R_z(\\varphi)`.

        Parameters
        ----------
        pan : float or casadi.SX or casadi.MX
            The pan angle :math:`\\varphi` (rad).

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The 4x4 pose.
        """
        return homogeneous(_rot_z(pan), constant(self.pan_axis, pan))

    def camera_pose(self, x: Any) -> Any:
        return self.base_pose(x) @ self.head_pose(x[3]) @ constant(self.pMc, x)

    def target_pose(self, x: Any) -> Any:
        return constant(self.wMo, x)

    def camera_jacobian(self, x: Any) -> Any:
        ops = ops_for(x)
        cMp = constant(pose_inverse(self.pMc), x)
        c_b = twist_transform(cMp @ pose_inverse(self.head_pose(x[3])))
        c_p = twist_transform(cMp)
        return ops.hcat([c_b[:, 0:1], c_b[:, 5:6], c_p[:, 5:6]])

    def point_motion(self, x: Any, x0: Any) -> Any:
        """The camera's motion among static points, :math:`{}^{c(x)}M_{c(x_0)}`.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The state the points are moved to.
        x0 : array_like or casadi.SX or casadi.MX
            The state the points were measured in.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The 4x4 motion.
        """
        return pose_inverse(self.camera_pose(x)) @ self.camera_pose(x0)

    def control_groups(self) -> tuple[tuple[str, str, tuple[int, ...]], ...]:
        return (("base_speed", "linear", (0,)), ("turn_rates", "angular", (1, 2)))

    def settings(self) -> dict[str, Any]:
        return {"kind": self.kind, "wMo": self.wMo.tolist(), "pan_axis": self.pan_axis.tolist(),
                "camera_offset": self.camera_offset.tolist(), "control_bound": self.bound.tolist(),
                "control_acceleration": self.acceleration.tolist(), "pan_lower": self.pan_lower,
                "pan_upper": self.pan_upper, "joint_names": ["x", "y", "theta", "pan"]}
