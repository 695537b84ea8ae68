r"""A twist law on any rig: its camera twist :math:`\xi` mapped to the rig's control through
:math:`J(x)^+`.

A rig (:mod:`mpcvs.rigs`) moves the camera by :math:`\xi = J(x)\,u` (:meth:`Rig.camera_jacobian`,
6 x n). A law that computes a camera twist :math:`\xi` (partitioned, potential, estimated
Jacobian, adaptive, switched ...) commands the rig with

.. math:: u = J^{+}\xi + P\,g,\qquad P = I - J^{+}J,

saturated keeping its direction, :math:`u / \max(1, \max_i |u_i| / \bar u_i)` at the rig's control
bound :math:`\bar u`: the twist that comes closest to :math:`\xi` in the least-squares sense (a
mobile base: 3 controls for 6 twist components) or exactly :math:`\xi` with the least control
(a redundant arm: :math:`J J^+ = I`). On a redundant rig (n > 6) :math:`g` is seed 002's joint
limit avoidance (:func:`~mpcvs.laws.joint_space.secondary_task`, ``"activated"`` by default: zero
away from the limits), in the null space of :math:`J`, so it does not change the camera twist.
:math:`J^+` is built by QR (:func:`~mpcvs.laws.measured.qr_pseudo_inverse`) in one compiled CasADi
Function per rig, built at reset; a :math:`J` below its structural rank :math:`\min(6, n)` (a
singular arm) is found by the rank test of :mod:`mpcvs.laws.rank`, reported
``singular_interaction`` and answered with the truncated-SVD least-squares control. A law's zero
twist on a failure (``invalid_input``, ``insufficient_features`` ...) is a zero control.

The law's own step sees the free camera (:meth:`TwistLaw.twist_task`): the twist's control space,
and the twist of the previous period, :math:`J(x_{k-1})\,u_{k-1}`, as ``previous_control``.
The proportional laws have their own form, :math:`u = -\lambda(\widehat L J)^+ e`
(:mod:`mpcvs.laws.joint_space`).
"""

from __future__ import annotations

import copy
import math
from abc import abstractmethod
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from ..compiled import Backend, compiled
from ..constraints import ControlSpace
from ..controller import Command, Controller, Observation, ServoTask, Status
from ..rigs.base import Rig
from .joint_space import Secondary, control_limits, limited_positions, rig_readings, secondary_task
from .measured import qr_pseudo_inverse
from .rank import frobenius_ratio, is_regular

__all__ = ["TwistLaw", "RigMapping", "twist_map_function"]


def twist_map_function(rig: Rig, dof: int, secondary: Secondary) -> ca.Function:
    r"""The map of the module docstring as a CasADi Function. Inputs ``x`` (the rig's state),
    ``twist (6), bound (n), lower (n), upper (n), secondary (3) = (kappa, rho, mu)``; outputs
    ``control`` (n), ``jacobian`` (:math:`J(x)`, 6 x n) and ``check = (rank bound, finite)``, the
    bound :func:`~mpcvs.laws.rank.frobenius_ratio` of :math:`\sigma_r/\sigma_1`."""
    x, twist = ca.SX.sym("x", rig.state_dimension), ca.SX.sym("twist", 6)
    bound, lower, upper = ca.SX.sym("bound", dof), ca.SX.sym("lower", dof), ca.SX.sym("upper", dof)
    params = ca.SX.sym("secondary", 3)
    jacobian = ca.SX(rig.camera_jacobian(x))
    pinv = qr_pseudo_inverse(jacobian)
    control = pinv @ twist
    if secondary != "none" and dof > 6:
        projector = ca.SX.eye(dof) - pinv @ jacobian
        control = control + projector @ secondary_task(secondary, limited_positions(rig, x, dof), control,
                                                       projector, lower, upper, params)
    control = control / ca.fmax(1.0, ca.mmax(ca.fabs(control) / bound))
    check = ca.vertcat(frobenius_ratio(jacobian, pinv), ca.sum1(control))
    return ca.Function(f"twist_map_{secondary}_{dof}", [x, twist, bound, lower, upper, params],
                       [control, jacobian, check], ["x", "twist", "bound", "lower", "upper", "secondary"],
                       ["control", "jacobian", "check"])


class RigMapping:
    """The map :math:`\\xi \\mapsto u` of the module docstring for one task, built at reset.

    Parameters
    ----------
    task : ServoTask
        The task on a rig commanded by its own control.
    secondary : {"none", "gradient", "activated"}
        The null-space term on a redundant rig (:mod:`mpcvs.laws.joint_space`).
    secondary_params : (kappa, rho, mu)
    rcond : float
        Rank threshold of :math:`J(x)` (:mod:`mpcvs.laws.rank`).
    """

    def __init__(self, task: ServoTask, secondary: Secondary = "activated",
                 secondary_params: tuple[float, float, float] = (1.0, 0.1, 0.5), rcond: float = 1e-6,
                 backend: Backend = "auto"):
        self.rig: Rig = task.rig
        dof = task.control.dimension
        f = self._function = compiled(twist_map_function, self.rig, dof, secondary, backend=backend)
        f.input("bound")[:] = task.control.bound
        f.input("lower")[:], f.input("upper")[:] = control_limits(self.rig, dof)
        f.input("secondary")[:] = secondary_params
        self._x, self._twist = f.input("x"), f.input("twist")
        self._control, self._check = f.output("control"), f.output("check")
        self._jacobian = f.output_matrix("jacobian")  # a view: J at the state of the last evaluation
        self._bound = np.asarray(task.control.bound, float)
        self._rank, self.rcond = min(6, dof), rcond
        self._evaluated = False

    @property
    def size(self) -> int:
        """The size n of the rig's control."""
        return int(self._bound.size)

    def read_state(self, observation: Observation) -> str:
        """Write the rig's state from ``observation``; the reason it cannot (``""`` when it can)."""
        if self.rig.n_joints and observation.joints is None:
            return "no joint measurement"
        self._x[:] = self.rig.measured_state(observation.wMc, observation.joints)
        return "" if np.isfinite(self._x).all() else "no finite joint or odometry measurement"

    def previous_twist(self, previous_control: np.ndarray) -> np.ndarray:
        """The camera twist of the last period's control, :math:`J(x_{k-1})\\,u_{k-1}` (zero at the
        start)."""
        if not self._evaluated:
            return np.zeros(6)
        return self._jacobian @ np.asarray(previous_control, float)

    def control(self, twist: np.ndarray) -> tuple[np.ndarray, bool]:
        """``(u, regular)`` for ``twist`` at the state last read (:meth:`read_state`)."""
        f = self._function
        self._twist[:] = twist
        f.evaluate()
        self._evaluated = True
        ratio, finite = self._check.tolist()
        if math.isfinite(finite) and is_regular(ratio, self._jacobian, self._rank, self.rcond):
            return self._control.copy(), True
        if not np.isfinite(self._jacobian).all():
            return np.zeros(self._bound.size), False
        u = np.linalg.pinv(self._jacobian, rcond=self.rcond) @ twist
        return u / max(1.0, float(np.max(np.abs(u) / self._bound))), False


class TwistLaw(Controller):
    """A law that computes a camera twist, served on every rig through :class:`RigMapping`.

    A subclass writes :meth:`reset_twist`, :meth:`twist_step` and :meth:`twist_needs` for the free
    camera; :meth:`reset`, :meth:`step` and :meth:`needs` add the map on a rig with its own control.
    """

    through_rig = True
    #: The null-space term of the map on a redundant rig (:class:`RigMapping`).
    secondary: Secondary = "activated"
    #: How the map's Function is evaluated (a law's own ``backend`` when it has one).
    backend: Backend = "auto"
    _mapping: RigMapping | None = None
    _reads_previous = False

    def twist_needs(self, task: ServoTask) -> frozenset[str]:
        """What the twist law reads (:meth:`Controller.needs`)."""
        return super().needs(task)

    @abstractmethod
    def reset_twist(self, task: ServoTask) -> None:
        """Prepare the twist law for ``task`` (on the free camera)."""

    @abstractmethod
    def twist_step(self, observation: Observation) -> Command:
        """The twist law's step: a fresh :class:`Command` whose control is the camera twist."""

    @staticmethod
    def twist_task(task: ServoTask) -> ServoTask:
        """``task`` as the twist law sees it: on the free camera, with the twist's control space."""
        if task.rig.twist_control:
            return task
        from ..rigs import FreeCamera

        return replace(task, rig=FreeCamera(), control=ControlSpace.camera_twist(task.constraints))

    def needs(self, task: ServoTask) -> frozenset[str]:
        needs = self.twist_needs(self.twist_task(task))
        return needs if task.rig.twist_control else needs | rig_readings(task.rig)

    def reset(self, task: ServoTask) -> None:
        self.check_rig(task)
        self._mapping = None if task.rig.twist_control else RigMapping(
            task, self.secondary, backend=self.backend)
        twist_task = self.twist_task(task)
        self._reads_previous = "previous_control" in self.twist_needs(twist_task)
        self.reset_twist(twist_task)

    def step(self, observation: Observation) -> Command:
        mapping = self._mapping
        if mapping is None:
            return self.twist_step(observation)
        size = mapping.size
        reason = mapping.read_state(observation)
        if reason:
            return Command(control=np.zeros(size), status=Status.INVALID_INPUT, message=f"{reason}; zero command")
        if self._reads_previous:  # the twist of the last period, not the rig's control
            observation = copy.copy(observation)
            observation.previous_control = mapping.previous_twist(observation.previous_control)
        command = self.twist_step(observation)  # a fresh Command: its control is replaced in place
        twist = np.asarray(command.control, float)
        control, regular = mapping.control(twist)  # also J(x) of this period, for the next one
        if not twist.any():
            command.control = np.zeros(size)
            return command
        command.control = control
        if not regular:
            note = "rank-deficient camera Jacobian J(x) (a singular rig): truncated-SVD least-squares control"
            command.status = Status.SINGULAR if command.status == Status.OK else command.status
            command.message = f"{command.message}; {note}" if command.message else note
        return command
