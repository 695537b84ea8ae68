r"""A rig: the one model of what carries the camera, written once for NumPy and CasADi.

A :class:`Rig` has a state :math:`x` (:attr:`Rig.state_dimension` numbers: the camera's pose for
the free camera, the joints of an arm, the base pose and the pan angle of a mobile base), a control
:math:`u` (:meth:`Rig.control_space`: its components, bounds and rate limits), and says

* how the state moves over a control period with the control held, :math:`x^+ = f(x, u, \Delta t)`
  (:meth:`Rig.step`, integrated exactly, or by the rig's declared :attr:`Rig.integrator`);
* where the camera and the target are, :math:`{}^wM_c(x)` and :math:`{}^wM_o(x)`
  (:meth:`Rig.camera_pose`, :meth:`Rig.target_pose`);
* how the control moves the camera, the camera twist (camera frame) :math:`\xi = J(x)\,u`
  (:meth:`Rig.camera_jacobian`); for a rig whose target moves with the state (eye-to-hand), it is
  the twist of the camera relative to the target, the one the interaction matrices are written for.

Every method takes NumPy arrays or CasADi symbols (:mod:`mpcvs.backend`): the simulated plant
(:mod:`mpcvs.world.plant`) evaluates them with numbers, the predictive model
(:mod:`mpcvs.mpc.models`) with symbols, the classical laws through :math:`J(x)^+`
(:mod:`mpcvs.laws.joint_space`). A user's rig subclasses :class:`Rig` in its own module and is
named ``"package.module:Name"`` in a scenario's ``[rig]`` table (:func:`mpcvs.rigs.rig_class`).
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..constraints import Constraints, ControlSpace
from ..errors import ConfigurationError
from ..geometry import pose_inverse

__all__ = ["Rig", "JointRange", "constant", "checked_pose"]


def constant(value: Any, like: Any) -> Any:
    """A NumPy constant in the symbolic type of ``like`` (``numpy @ SX`` is not defined).

    Parameters
    ----------
    value : array_like
        The constant.
    like : numpy.ndarray or casadi.SX or casadi.MX
        An operand it will be combined with.

    Returns
    -------
    numpy.ndarray or casadi.SX or casadi.MX
        ``value`` as an ``SX``/``MX`` when ``like`` is symbolic, else ``value`` itself.
    """
    if isinstance(like, ca.SX):
        return ca.SX(value)
    if isinstance(like, ca.MX):
        return ca.MX(value)
    return value


def checked_pose(name: str, value: Any) -> np.ndarray:
    """Check that a value is a finite 4x4 rigid pose.

    Parameters
    ----------
    name : str
        The field's name, for the error message.
    value : array_like
        The candidate pose.

    Returns
    -------
    numpy.ndarray
        ``value`` as a (4, 4) float array.

    Raises
    ------
    ConfigurationError
        Naming ``name`` when ``value`` is not 4x4 and finite, its last row not ``[0, 0, 0, 1]`` or
        its rotation part not a rotation matrix.
    """
    m = np.asarray(value, dtype=float)
    if m.shape != (4, 4) or not np.isfinite(m).all() or not np.allclose(m[3], [0, 0, 0, 1]):
        raise ConfigurationError(f"{name} = {value!r}: must be a finite 4x4 pose")
    r = m[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) <= 0:
        raise ConfigurationError(f"{name}: the rotation part is not a rotation matrix")
    return m


@dataclass(frozen=True)
class JointRange:
    """Position limits on some state components driven by some control components: the joints of
    an arm, the pan of a mobile base. A drive stops such a joint at its limit
    (:mod:`mpcvs.world.plant`); the predictive controllers keep it ``joint_margin`` inside.

    Attributes
    ----------
    state : tuple of int
        Which state components are limited positions.
    control : tuple of int
        The control component that drives each of them (its rate: :math:`\\dot x_i = u_j`).
    lower, upper : (m,) arrays
    """

    state: tuple[int, ...]
    control: tuple[int, ...]
    lower: np.ndarray
    upper: np.ndarray


class Rig(ABC):
    """What carries the camera (module docstring)."""

    #: The rig's kind, as a scenario's ``[rig]`` table names it.
    kind: str = "rig"
    #: True when the control is the camera twist itself (:math:`J = I`).
    twist_control: bool = False
    #: The attribute holding the target's placement :math:`P` (a 4x4 pose) when the target pose is
    #: :math:`{}^wM_o(x) = T(x)\,P` with :math:`T` free of it and nothing else reading it
    #: (:meth:`structure`); None: the rig's numbers are all structure. A subclass whose methods
    #: read the placement elsewhere sets it back to None.
    placement_field: str | None = None
    #: The attribute holding the camera's mounting on the rig (a 4x4 pose: an arm's ``eMc`` or
    #: ``bMc``), which the predictive problem takes as a parameter (:meth:`with_mount`); None: the
    #: rig has none (:meth:`mount` is the identity).
    mount_field: str | None = None
    #: Why the control does not move the camera by a twist :math:`\xi = J(x)u` (``""`` when it
    #: does); a rig that says so is served by no controller commanding the camera twist
    #: (:meth:`mpcvs.controller.Controller.serves`), e.g. a torque-driven arm (:mod:`mpcvs.rigs.torque_arm`).
    no_camera_jacobian: str = ""
    #: How :meth:`step` integrates the motion over a period: ``"exact"``, or the scheme of a rig
    #: whose motion has no closed form (the torque-driven arm's ``"rk4"``).
    integrator: str = "exact"

    @property
    @abstractmethod
    def state_dimension(self) -> int:
        """Size of the state :math:`x`."""

    @property
    def n_joints(self) -> int:
        """How many state components the robot measures itself and reports in
        ``Observation.joints`` (joint encoders, base odometry): the whole state, except for the
        free camera, whose pose is the odometry's ``wMc``."""
        return self.state_dimension

    @abstractmethod
    def control_space(self, constraints: Constraints, dt: float) -> ControlSpace:
        """The control: its components, bounds and rate limits.

        Parameters
        ----------
        constraints : Constraints
            The scenario's bounds.
        dt : float
            The control period (s); rate limits are per period.

        Returns
        -------
        ControlSpace
            The control's components, bounds and rate limits.
        """

    @abstractmethod
    def step(self, x: Any, u: Any, dt: Any) -> Any:
        r"""The state after ``dt`` seconds with the control ``u`` held, :math:`x^+ = f(x, u, \Delta t)`.

        Exact, or by the rig's :attr:`integrator`.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The state.
        u : array_like or casadi.SX or casadi.MX
            The control, held over the period.
        dt : float or casadi.SX or casadi.MX
            The period (s).

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The next state.
        """

    @abstractmethod
    def camera_pose(self, x: Any) -> Any:
        """The camera's pose in the world, :math:`{}^wM_c(x)`.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The state.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The 4x4 pose.
        """

    @abstractmethod
    def target_pose(self, x: Any) -> Any:
        """The target's pose in the world, :math:`{}^wM_o(x)`.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The state.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The 4x4 pose.
        """

    @abstractmethod
    def camera_jacobian(self, x: Any) -> Any:
        r"""The camera twist per unit of control, :math:`J(x)` with :math:`\xi = J(x)u`.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The state.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The (6, n) Jacobian (camera frame; relative to the target when the target moves).
        """

    def jacobian_input(self, x: Any, u: Any) -> Any:
        """What :meth:`camera_jacobian` multiplies to give the camera twist.

        The control ``u``; a rig without a camera Jacobian of the control
        (:attr:`no_camera_jacobian`) returns the rates of its state it does multiply.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The state.
        u : array_like or casadi.SX or casadi.MX
            The control.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The vector the camera Jacobian multiplies.
        """
        return u

    def camera_target(self, x: Any) -> Any:
        """The target's pose in the camera frame, :math:`{}^cM_o(x) = {}^wM_c(x)^{-1}\\,{}^wM_o(x)`.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The state.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The 4x4 pose.
        """
        return pose_inverse(self.camera_pose(x)) @ self.target_pose(x)

    def point_motion(self, x: Any, x0: Any) -> Any:
        r"""The motion of the target's points from the camera frame at ``x0`` to that at ``x``.

        :math:`{}^cM_o(x)\,{}^cM_o(x_0)^{-1}`; a controller predicts the points it measures with
        it. Rigs override it with the form in which the target's placement cancels.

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
        return self.camera_target(x) @ pose_inverse(self.camera_target(x0))

    def structure(self) -> tuple["Rig", np.ndarray]:
        r"""``(rig, P)``: this rig with its target placement at the identity, and the placement,
        :math:`{}^wM_o(x) = T(x)\,P` with :math:`T` the structural rig's :meth:`target_pose`.

        The two rigs agree on every method a compiled function reads (:meth:`step`,
        :meth:`camera_pose`, :meth:`camera_jacobian`, the prediction's :meth:`model_points` and
        :meth:`model_position`, in which the placement cancels), so the compiled functions of the
        predictive model and of the plant are built from the structural rig: a new placement of
        the target is a new number, not a new build (their cache key is the structure). Computed
        once per rig.

        Returns
        -------
        rig : Rig
            The structural rig (this rig itself when :attr:`placement_field` is None).
        placement : (4, 4) array
            :math:`P` (the identity when the rig has no placement of its own).
        """
        if self.placement_field is None:
            return self, np.eye(4)
        known = self.__dict__.get("_structure")
        if known is None:
            rig = copy.copy(self)
            rig.__dict__.pop("_structure", None)
            object.__setattr__(rig, self.placement_field, np.eye(4))
            known = (rig, np.array(getattr(self, self.placement_field), dtype=float))
            object.__setattr__(self, "_structure", known)
        return known

    def mount(self) -> np.ndarray:
        """The camera's mounting, the pose named by :attr:`mount_field` (the identity without one).

        Returns
        -------
        (4, 4) numpy.ndarray
            A copy.
        """
        if self.mount_field is None:
            return np.eye(4)
        return np.array(getattr(self, self.mount_field), dtype=float)

    def with_mount(self, mount: Any) -> "Rig":
        """This rig with its camera mounting replaced by ``mount``, unchecked (no copy without
        :attr:`mount_field`).

        The predictive model (:class:`~mpcvs.mpc.models.GlobalModel`) keeps the rig at the identity
        mounting -- the structure every mounting shares, its cache key -- and builds its functions
        from ``with_mount(symbol)``, the mounting a task parameter: a new mounting is a new number,
        not a new build. Every method reads the mounting only through :attr:`mount_field`, so the
        rig of ``with_mount(M)`` with ``M`` a number equals the rig built with ``M``.

        Parameters
        ----------
        mount : (4, 4) array_like or casadi.SX
            The mounting, a pose or a CasADi symbol.

        Returns
        -------
        Rig
            The copy (this rig itself when it has no mounting).
        """
        if self.mount_field is None:
            return self
        rig = copy.copy(self)
        rig.__dict__.pop("_structure", None)
        object.__setattr__(rig, self.mount_field, mount)
        return rig

    # -- the frame a prediction works in ------------------------------------------------------
    def model_start(self, wMc: Any, joints: Any) -> tuple[Any, Any]:
        """The state a prediction starts from and the reference it is measured against.

        By default the measured state, twice. The free camera predicts in the current camera frame
        instead (:class:`~mpcvs.rigs.free.FreeCamera`).

        Parameters
        ----------
        wMc : numpy.ndarray
            The camera pose the robot reports (4x4).
        joints : numpy.ndarray
            The joint readings the robot reports.

        Returns
        -------
        tuple
            ``(x0, reference)``.
        """
        x = self.measured_state(wMc, joints)
        return x, x

    def model_motion(self, x: Any, reference: Any) -> Any:
        """The motion of the target's points from the camera frame of ``reference`` to that of ``x``.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The predicted state.
        reference : array_like or casadi.SX or casadi.MX
            The reference of :meth:`model_start`.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The 4x4 motion (:meth:`point_motion`).
        """
        return self.point_motion(x, reference)

    def model_points(self, x: Any, reference: Any, points: Any) -> Any:
        """Points measured in the camera frame of ``reference``, in the camera frame of ``x``.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The predicted state.
        reference : array_like or casadi.SX or casadi.MX
            The reference of :meth:`model_start`.
        points : numpy.ndarray or casadi.SX or casadi.MX
            The points (3 x N), camera frame of ``reference``.

        Returns
        -------
        casadi.SX or casadi.MX or casadi.DM
            The points (3 x N), camera frame of ``x``.
        """
        motion = self.model_motion(x, reference)
        return motion[:3, :3] @ points + ca.repmat(motion[:3, 3], 1, points.shape[1])

    def model_position(self, x: Any, reference: Any) -> Any:
        """The predicted :meth:`workspace_point`.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The predicted state.
        reference : array_like or casadi.SX or casadi.MX
            The reference of :meth:`model_start`.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The point (3,).
        """
        return self.workspace_point(x)

    def workspace_point(self, x: Any) -> Any:
        """The point the workspace box bounds: the camera's position in the world.

        Parameters
        ----------
        x : array_like or casadi.SX or casadi.MX
            The state.

        Returns
        -------
        numpy.ndarray or casadi.SX or casadi.MX
            The point (3,).
        """
        return self.camera_pose(x)[:3, 3]

    def state_for(self, cMo: np.ndarray) -> np.ndarray | None:
        """The state in which the camera sees the target at ``cMo``, when the pose alone fixes it.

        Parameters
        ----------
        cMo : numpy.ndarray
            The target's pose in the camera frame (4x4).

        Returns
        -------
        numpy.ndarray or None
            The state (the free camera); None when the state must be given (joints, a base).
        """
        return None

    @classmethod
    def placed(cls, x0: Any, cMo: Any, **parameters: Any) -> "Rig":
        r"""The rig whose fixed target is where the camera sees it at ``cMo`` in the state ``x0``.

        :math:`{}^wM_o = {}^wM_c(x_0)\,{}^cM_o`, the rig ``cls(wMo, **parameters)`` (the convention
        of rigs with a fixed target: ``wMo`` is their first parameter).

        Parameters
        ----------
        x0 : array_like
            The initial state.
        cMo : array_like
            The target's pose in the camera frame in ``x0`` (4x4).
        **parameters
            The rig's other constructor arguments.

        Returns
        -------
        Rig
            The placed rig.

        Raises
        ------
        ConfigurationError
            When ``x0`` is not a state of the rig or ``cMo`` not a pose.
        """
        probe = cls(np.eye(4), **parameters)  # type: ignore[call-arg]
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if not probe.is_state(x0):
            raise ConfigurationError(f"rig.initial_state = {x0.tolist()!r}: must be {probe.state_dimension} "
                                     f"finite numbers for {cls.__name__}")
        return cls(probe.camera_pose(x0) @ checked_pose("initial", cMo), **parameters)  # type: ignore[call-arg]

    def measured_state(self, wMc: Any, joints: Any) -> Any:
        """The state from what the robot reports.

        Parameters
        ----------
        wMc : numpy.ndarray
            The camera pose the robot reports (4x4).
        joints : numpy.ndarray
            The joint readings the robot reports.

        Returns
        -------
        numpy.ndarray
            The state: the joint readings (the free camera: its pose).
        """
        return joints

    @property
    def joint_range(self) -> JointRange | None:
        """The limited positions of the state (None: none)."""
        return None

    def control_groups(self) -> tuple[tuple[str, str, tuple[int, ...]], ...]:
        """How the predictive controllers price the control.

        Returns
        -------
        tuple of tuple
            ``(residual name, weight name, control components)`` per group; the weight names are
            :class:`~mpcvs.mpc.weights.MpcWeights` ``linear`` / ``angular``.
        """
        n = self.control_space(Constraints(), 1.0).dimension
        return (("joint_speed", "linear", tuple(range(n))),)

    def limits_metadata(self, control: ControlSpace, dt: float) -> dict[str, list[float]]:
        """Per state component: its position limits and the bounds of the control that drives it.

        For the joint metrics of a run.

        Parameters
        ----------
        control : ControlSpace
            The rig's control space.
        dt : float
            The control period (s): the acceleration bound is the rate limit over ``dt``.

        Returns
        -------
        dict of str to list of float
            ``lower``, ``upper``, ``velocity`` and ``acceleration``, one number per state component
            (``inf`` where none).
        """
        n = self.state_dimension
        out = {key: [-math.inf if key == "lower" else math.inf] * n
               for key in ("lower", "upper", "velocity", "acceleration")}
        limits = self.joint_range
        if limits is not None:
            for k, (i, j) in enumerate(zip(limits.state, limits.control)):
                out["lower"][i], out["upper"][i] = float(limits.lower[k]), float(limits.upper[k])
                out["velocity"][i], out["acceleration"][i] = float(control.bound[j]), float(control.rate[j] / dt)
        return out

    def is_state(self, x: Any) -> bool:
        """Whether ``x`` is a finite state of this rig.

        Parameters
        ----------
        x : array_like
            The candidate state (NumPy).

        Returns
        -------
        bool
            True when it has :attr:`state_dimension` finite numbers.
        """
        arr = np.asarray(x, dtype=float).reshape(-1)
        return arr.shape == (self.state_dimension,) and bool(np.isfinite(arr).all())

    def settings(self) -> dict[str, Any]:
        """The rig's description for the run metadata.

        Returns
        -------
        dict
            JSON types; ``kind`` at least.
        """
        return {"kind": self.kind}

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.settings()})"

