r"""A torque-driven planar two-link arm carrying the target, watched by a fixed camera (seed 003 VI-C).

The state is :math:`x = (q, \dot q)` (4), the control the joint torque :math:`\tau` (2), held over
each period; the motion is the arm's rigid-body dynamics (:mod:`mpcvs.robots.dynamics`),

.. math:: \dot q = \dot q,\qquad \ddot q = H(q)^{-1}\big(\tau - C(q, \dot q)\dot q - g(q)\big),

integrated by the rig's declared integrator: the classical Runge-Kutta scheme (RK4) with
``substeps`` fixed sub-steps per period (the step is not exact; four sub-steps of a 5 ms period
keep the state within :math:`10^{-6}` of an adaptive integration over seconds, tests/test_dynamic_arm.py).

The camera is fixed at ``bMc`` in the base frame (world frame = base frame); the target is carried
by the tip, translated with it and never rotated: :math:`{}^bM_o(x) = (I, p_{tip}(q))`. The
camera twist relative to the target (the one the interaction matrices are written for) is
:math:`\xi = -({}^cR_b J_{tip}(q)\dot q,\ 0)`: it is a function of the state's joint speeds, not of
the control, so the rig has no camera Jacobian of the form :math:`\xi = J(x)u`
(:attr:`TorqueArmRig.no_camera_jacobian`) and no controller commanding the camera twist serves it
(:meth:`mpcvs.controller.Controller.serves`); the torque law of
:mod:`mpcvs.laws.depth_independent` does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..constraints import Constraints, ControlSpace
from ..errors import ConfigurationError
from ..geometry import pose_inverse
from ..robots.dynamics import PELICAN, TwoLinkParameters, two_link_terms
from ..validation import check_integer, check_number
from .base import Rig, checked_pose, constant

__all__ = ["TorqueArmRig"]


def _symbolic(x: Any) -> bool:
    return isinstance(x, (ca.SX, ca.MX))


def _evaluated(method: Any, *args: Any) -> np.ndarray:
    """``method(*args)`` for NumPy arguments: the terms need symbols (their Jacobian), so the
    method is evaluated on symbols of the arguments' shapes (set-up and checks only; the plant
    compiles the symbolic step and view once)."""
    symbols = [ca.SX.sym(f"a{i}", np.size(a)) for i, a in enumerate(args)]
    f = ca.Function("evaluated", symbols, [ca.SX(method(*symbols))])
    out = np.asarray(f(*[np.asarray(a, dtype=float).reshape(-1) for a in args]), dtype=float)
    return out.reshape(-1) if out.shape[1] == 1 else out


@dataclass(frozen=True, eq=False)
class TorqueArmRig(Rig):
    """The torque-driven two-link arm and its fixed camera (module docstring).

    Attributes
    ----------
    bMc : (4, 4)
        The camera's pose in the base frame.
    parameters : TwoLinkParameters
        The arm's inertial parameters (:data:`~mpcvs.robots.dynamics.PELICAN` by default).
    substeps : int
        RK4 sub-steps per control period.
    max_torque : float
        The drive's bound on each torque (N m).
    """

    bMc: np.ndarray
    parameters: TwoLinkParameters = PELICAN
    substeps: int = 4
    max_torque: float = np.inf

    kind = "torque-arm"
    integrator = "rk4"
    no_camera_jacobian = ("its control is the joint torque; the camera twist follows the joint speeds of the "
                          "state, not the control (no xi = J(x) u)")

    def __post_init__(self) -> None:
        object.__setattr__(self, "bMc", checked_pose("rig.bMc", self.bMc))
        if not isinstance(self.parameters, TwoLinkParameters):
            raise ConfigurationError(f"rig.parameters = {self.parameters!r}: must be a TwoLinkParameters")
        object.__setattr__(self, "substeps", check_integer("rig.substeps", self.substeps, minimum=1))
        object.__setattr__(self, "max_torque", check_number("rig.max_torque", self.max_torque, positive=True,
                                                            allow_inf=True))

    @property
    def state_dimension(self) -> int:
        return 4

    def control_space(self, constraints: Constraints, dt: float) -> ControlSpace:
        """The two torques, each bounded by ``max_torque``, with no rate limit.

        Parameters
        ----------
        constraints : Constraints
            The scenario's limits (not used: the torque bound is the rig's).
        dt : float
            The control period (s).

        Returns
        -------
        ControlSpace
            The joint-torque control space.
        """
        return ControlSpace("joint torques", ("tau1", "tau2"), np.full(2, float(self.max_torque)),
                            np.full(2, np.inf))

    def dynamics(self) -> ca.Function:
        r"""``(x, u) -> dx``: :math:`(\dot q,\ H^{-1}(\tau - C\dot q - g))` (module docstring).

        Returns
        -------
        casadi.Function
            The state derivative of the state and the torque.
        """
        x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
        t = two_link_terms(self.parameters, x[:2], x[2:4])
        return ca.Function("arm_dynamics", [x, u], [ca.vertcat(x[2:4], ca.solve(t["H"], u - t["C"] @ x[2:4] - t["g"]))])

    def step(self, x: Any, u: Any, dt: Any) -> Any:
        """RK4 with :attr:`substeps` sub-steps of ``dt / substeps`` (module docstring).

        Parameters
        ----------
        x : array_like or casadi.SX
            The state :math:`(q, \dot q)` (4,).
        u : array_like or casadi.SX
            The joint torques (2,), held over the period.
        dt : float
            The period (s).

        Returns
        -------
        numpy.ndarray or casadi.SX
            The state after ``dt``.
        """
        if not _symbolic(x):
            return _evaluated(self.step, x, u, dt)
        f = self.dynamics()
        h = dt / self.substeps
        for _ in range(self.substeps):
            k1 = f(x, u)
            k2 = f(x + 0.5 * h * k1, u)
            k3 = f(x + 0.5 * h * k2, u)
            k4 = f(x + h * k3, u)
            x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

    def tip(self, x: Any) -> Any:
        """The tip's position in the base frame.

        Parameters
        ----------
        x : array_like or casadi.SX
            The state :math:`(q, \dot q)` (4,).

        Returns
        -------
        numpy.ndarray or casadi.SX
            The position (3,).
        """
        if not _symbolic(x):
            return _evaluated(self.tip, x)
        return two_link_terms(self.parameters, x[:2], x[2:4])["x"][:3]

    def camera_pose(self, x: Any) -> Any:
        return constant(self.bMc, x)

    def target_pose(self, x: Any) -> Any:
        if not _symbolic(x):
            return _evaluated(self.target_pose, x)
        return ca.vertcat(ca.horzcat(type(x).eye(3), self.tip(x)), ca.horzcat(0, 0, 0, 1))

    def camera_jacobian(self, x: Any) -> Any:
        r"""The camera twist per unit of joint speed, :math:`-({}^cR_bJ_{tip}(q);\ 0)`.

        What :meth:`jacobian_input` (the joint speeds) multiplies, not the control.

        Parameters
        ----------
        x : array_like or casadi.SX
            The state :math:`(q, \dot q)` (4,).

        Returns
        -------
        numpy.ndarray or casadi.SX
            The 6 x 2 Jacobian.
        """
        if not _symbolic(x):
            return _evaluated(self.camera_jacobian, x)
        jac = two_link_terms(self.parameters, x[:2], x[2:4])["J"][:3, :]
        return ca.vertcat(-constant(self.bMc[:3, :3].T, x) @ jac, type(x).zeros(3, 2))

    def jacobian_input(self, x: Any, u: Any) -> Any:
        """The joint speeds of the state (module docstring).

        Parameters
        ----------
        x : array_like or casadi.SX
            The state :math:`(q, \dot q)` (4,).
        u : array_like or casadi.SX
            The torques (not used).

        Returns
        -------
        numpy.ndarray or casadi.SX
            :math:`\dot q` (2,).
        """
        return x[2:4]

    def workspace_point(self, x: Any) -> Any:
        """The tip's position (the camera does not move).

        Parameters
        ----------
        x : array_like or casadi.SX
            The state :math:`(q, \dot q)` (4,).

        Returns
        -------
        numpy.ndarray or casadi.SX
            The position (3,).
        """
        return self.tip(x)

    @classmethod
    def placed(cls, x0: Any, cMo: Any, **parameters: Any) -> "TorqueArmRig":
        r"""The rig whose camera sees the target at ``cMo`` in the state ``x0``.

        The camera is placed, :math:`{}^bM_c = {}^bM_o(x_0)\,{}^cM_o^{-1}` (the target is the
        tip's); what a scenario's ``[rig]`` table with ``kind = "torque-arm"`` builds.

        Parameters
        ----------
        x0 : array_like
            The initial state :math:`(q, \dot q)` (4,).
        cMo : array_like
            The target's initial pose in the camera frame (4 x 4).
        **parameters
            The rig's other fields (link lengths, masses, ``max_torque``, ``substeps`` ...).

        Returns
        -------
        TorqueArmRig
            The placed rig.
        """
        probe = cls(np.eye(4), **parameters)
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if not probe.is_state(x0):
            raise ConfigurationError(f"rig.initial_state = {x0.tolist()!r}: must be 4 finite numbers (q, dq) "
                                     f"for {cls.__name__}")
        return cls(probe.target_pose(x0) @ pose_inverse(checked_pose("initial", cMo)), **parameters)

    def settings(self) -> dict[str, Any]:
        p = self.parameters
        return {"kind": self.kind, "bMc": self.bMc.tolist(), "integrator": self.integrator, "substeps": self.substeps,
                "max_torque": float(self.max_torque),
                "parameters": {name: getattr(p, name) for name in ("l1", "l2", "lc1", "lc2", "m1", "m2", "i1",
                                                                    "i2", "gravity", "source")}}
