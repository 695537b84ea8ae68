r"""A serial arm: its joints, limits, name and the source of its parameters.

:class:`SerialArm` holds the data and delegates to the kernels of
:mod:`mpcvs.robots.kinematics`: numeric methods (NumPy in, NumPy out, no CasADi call on the path)
and :meth:`SerialArm.kinematics_function`, one ``casadi.Function`` built once per arm and reused,
for controllers that compile or differentiate the kinematics.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import casadi as ca
import numpy as np

from ..errors import ConfigurationError
from ..validation import numeric_array
from .joints import DHLink, DriveClips, Joint, drive_velocity
from .kinematics import Kinematics, forward_kinematics, kinematics

__all__ = ["JointLimits", "SerialArm"]


def _vector(name: str, values: Any, n: int) -> np.ndarray:
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size == 1 and n != 1:
        v = np.full(n, float(v[0]))
    if v.shape != (n,) or np.any(np.isnan(v)):
        raise ConfigurationError(f"limits.{name}: expected {n} numbers, got {values!r}")
    return v


@dataclass(frozen=True)
class JointLimits:
    """Joint limits, one entry per joint (rad, m; per second, per second squared; N m or N).

    ``inf`` marks a bound that the source does not give. Built through :meth:`create`, which
    broadcasts scalars and checks shapes and signs.

    Attributes
    ----------
    lower, upper : (n,) arrays
        Position bounds, ``lower <= upper``.
    velocity : (n,) array
        Speed bounds, ``|q_dot| <= velocity`` (> 0).
    acceleration : (n,) array
        ``|q_ddot| <= acceleration`` (> 0).
    effort : (n,) array or None
        Torque or force bounds, when published.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    effort: np.ndarray | None = None

    @classmethod
    def create(cls, n: int, lower: Any, upper: Any, velocity: Any, acceleration: Any = np.inf,
               effort: Any = None) -> "JointLimits":
        """Joint limits from scalars or per-joint values, broadcast and checked.

        Parameters
        ----------
        n : int
            Number of joints.
        lower, upper : float or array_like
            Position bounds.
        velocity : float or array_like
            Speed bounds (> 0).
        acceleration : float or array_like, optional
            Acceleration bounds (> 0).
        effort : float or array_like, optional
            Torque or force bounds.

        Returns
        -------
        JointLimits
            The limits.

        Raises
        ------
        ConfigurationError
            A shape, a sign or an order is wrong.
        """
        lo, up = _vector("lower", lower, n), _vector("upper", upper, n)
        vel, acc = _vector("velocity", velocity, n), _vector("acceleration", acceleration, n)
        eff = None if effort is None else _vector("effort", effort, n)
        if np.any(lo > up):
            raise ConfigurationError(f"limits.lower {lo} exceeds limits.upper {up}")
        for name, v in (("velocity", vel), ("acceleration", acc), ("effort", eff)):
            if v is not None and np.any(v <= 0):
                raise ConfigurationError(f"limits.{name} must be > 0, got {v}")
        return cls(lo, up, vel, acc, eff)

    def drive(self, q: np.ndarray, previous: np.ndarray, command: np.ndarray,
              dt: float) -> tuple[np.ndarray, DriveClips]:
        """The velocity a drive holds over the next period inside the speed, acceleration and
        position limits (braking before a position limit) and the clips that acted
        (:func:`~mpcvs.robots.joints.drive_velocity`).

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

        Returns
        -------
        velocity : numpy.ndarray, shape (n,)
            The velocity held over the next period.
        clips : DriveClips
            Which limits acted.
        """
        return drive_velocity(q, previous, command, dt, self.lower, self.upper, self.velocity, self.acceleration)


class SerialArm:
    """A serial manipulator :math:`{}^bM_e(q) = B \\prod_i P_i J_i(q_i) Q_i\\, T` (see
    :mod:`mpcvs.robots.kinematics`).

    Parameters
    ----------
    name : str
    joints : sequence of :class:`Joint` or :class:`DHLink`
        DH links are kept in :attr:`links` and converted to joints.
    limits : JointLimits
    source : str
        Where the parameters and limits come from (document, table, URDF file).
    base, tool : (4, 4) arrays, optional
        Pose of the first joint's frame in the robot base, and of the tool (flange) in the last
        link frame.
    joint_names : sequence of str, optional
    """

    def __init__(self, name: str, joints: Sequence[Joint | DHLink], limits: JointLimits,
                 source: str, base: np.ndarray | None = None, tool: np.ndarray | None = None,
                 joint_names: Sequence[str] | None = None):
        self.name = str(name)
        self.links: tuple[DHLink, ...] = tuple(j for j in joints if isinstance(j, DHLink))
        self.joints: tuple[Joint, ...] = tuple(
            j.to_joint() if isinstance(j, DHLink) else j for j in joints)
        if not all(isinstance(j, Joint) for j in self.joints):
            raise ConfigurationError(f"{name}: joints must be Joint or DHLink instances")
        self.dof = len(self.joints)
        if self.dof == 0:
            raise ConfigurationError(f"{name}: an arm needs at least one joint")
        if limits.lower.shape != (self.dof,):
            raise ConfigurationError(f"{name}: limits for {limits.lower.size} joints, arm has {self.dof}")
        self.limits = limits
        self.source = source
        self.base = self._pose("base", base)
        self.tool = self._pose("tool", tool)
        names = joint_names or [j.name or f"joint{i + 1}" for i, j in enumerate(self.joints)]
        if len(names) != self.dof:
            raise ConfigurationError(f"{name}: {len(names)} joint names for {self.dof} joints")
        self.joint_names = tuple(names)
        self._function: ca.Function | None = None

    def _pose(self, what: str, pose: np.ndarray | None) -> np.ndarray:
        if pose is None:
            return np.eye(4)
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ConfigurationError(f"{self.name}: {what} must be a finite 4x4 pose")
        return pose

    def __repr__(self) -> str:
        return f"SerialArm({self.name!r}, dof={self.dof})"

    def _q(self, q: Any) -> np.ndarray:
        try:
            q = numeric_array(q).reshape(-1)
        except TypeError:
            raise ConfigurationError(f"{self.name}: q = {q!r}: joint values must be numbers (not strings or "
                                     "booleans)") from None
        if q.shape != (self.dof,):
            raise ConfigurationError(f"{self.name}: q has {q.size} entries, the arm {self.dof} joints")
        return q

    # numeric path -------------------------------------------------------------------------
    def forward_kinematics(self, q: Any) -> np.ndarray:
        """:math:`{}^bM_e(q)`, 4 x 4.

        Parameters
        ----------
        q : array_like or casadi.SX, shape (n,)
            Joint positions (rad or m).

        Returns
        -------
        numpy.ndarray, shape (4, 4)
            The pose bMe.
        """
        return forward_kinematics(self.joints, self._q(q), self.base, self.tool)

    def kinematics(self, q: Any) -> Kinematics:
        """``(bMe, bJe, eJe)`` at ``q`` from one pass over the chain.

        Parameters
        ----------
        q : array_like or casadi.SX, shape (n,)
            Joint positions (rad or m).

        Returns
        -------
        Kinematics
            bMe, bJe and eJe.
        """
        return kinematics(self.joints, self._q(q), self.base, self.tool)

    def jacobian_base(self, q: Any) -> np.ndarray:
        """:math:`{}^bJ_e(q)`, 6 x n.

        Parameters
        ----------
        q : array_like or casadi.SX, shape (n,)
            Joint positions (rad or m).

        Returns
        -------
        numpy.ndarray, shape (6, n)
            The Jacobian bJe.
        """
        return self.kinematics(q).bJe

    def jacobian_end_effector(self, q: Any) -> np.ndarray:
        """:math:`{}^eJ_e(q)`, 6 x n.

        Parameters
        ----------
        q : array_like or casadi.SX, shape (n,)
            Joint positions (rad or m).

        Returns
        -------
        numpy.ndarray, shape (6, n)
            The Jacobian eJe.
        """
        return self.kinematics(q).eJe

    # symbolic path ------------------------------------------------------------------------
    def symbolic_kinematics(self, q: Any) -> Kinematics:
        """The same expressions for a CasADi column ``q`` (SX or MX, n x 1).

        Parameters
        ----------
        q : casadi.SX or casadi.MX, shape (n, 1)
            Symbolic joint positions.

        Returns
        -------
        Kinematics
            The symbolic expressions.
        """
        return kinematics(self.joints, q, self.base, self.tool)

    def kinematics_function(self) -> ca.Function:
        """``casadi.Function`` ``q -> (bMe, eJe, bJe)``, built on first use and cached.

        Returns
        -------
        casadi.Function
            The kinematics.
        """
        if self._function is None:
            q = ca.SX.sym("q", self.dof)
            k = self.symbolic_kinematics(q)
            outs = [ca.densify(ca.SX(v)) for v in (k.bMe, k.eJe, k.bJe)]
            name = "".join(ch if ch.isalnum() else "_" for ch in self.name) + "_kinematics"
            self._function = ca.Function(name, [q], outs, ["q"], ["bMe", "eJe", "bJe"])
        return self._function

    # limits -------------------------------------------------------------------------------
    def within_limits(self, q: Any, tol: float = 0.0) -> bool:
        """True when every joint is within its position bounds (widened by ``tol``).

        Parameters
        ----------
        q : array_like or casadi.SX, shape (n,)
            Joint positions (rad or m).
        tol : float, optional
            Widening of the bounds.

        Returns
        -------
        bool
            Whether every joint is inside.
        """
        q = self._q(q)
        return bool(np.all(q >= self.limits.lower - tol) and np.all(q <= self.limits.upper + tol))

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration drawn uniformly within the position limits (infinite ones as +-pi).

        Parameters
        ----------
        rng : numpy.random.Generator
            Stream of the draw.

        Returns
        -------
        numpy.ndarray, shape (n,)
            The configuration.
        """
        lo = np.where(np.isfinite(self.limits.lower), self.limits.lower, -np.pi)
        up = np.where(np.isfinite(self.limits.upper), self.limits.upper, np.pi)
        return rng.uniform(lo, up)
