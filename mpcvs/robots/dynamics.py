r"""Rigid-body dynamics of a planar two-link arm in a vertical plane, and its torque-driven plant.

.. math::
    H(q)\ddot q + C(q, \dot q)\dot q + g(q) = \tau

(seed 003, eq. 78 writes the same equation as :math:`H\ddot q + (\tfrac12\dot H + C')\dot q + g`
with :math:`C' = C - \tfrac12\dot H` skew-symmetric). With the angles measured from the downward
vertical, link lengths :math:`l_i`, centres of mass at :math:`l_{ci}`, masses :math:`m_i`,
inertias :math:`I_i` about the centres of mass (Kelly, Santibanez and Loria, *Control of Robot
Manipulators in Joint Space*, Springer 2005, ch. 5):

.. math::
    H = \begin{pmatrix}
        m_1 l_{c1}^2 + m_2(l_1^2 + l_{c2}^2 + 2l_1l_{c2}c_2) + I_1 + I_2 & m_2(l_{c2}^2 + l_1l_{c2}c_2) + I_2\\
        m_2(l_{c2}^2 + l_1l_{c2}c_2) + I_2 & m_2l_{c2}^2 + I_2\end{pmatrix},\quad
    C = -m_2l_1l_{c2}s_2\begin{pmatrix}\dot q_2 & \dot q_1 + \dot q_2\\ -\dot q_1 & 0\end{pmatrix},

:math:`g = \big((m_1l_{c1} + m_2l_1) g_0 s_1 + m_2l_{c2}g_0 s_{12},\; m_2l_{c2}g_0s_{12}\big)`, and the
tip at :math:`(l_1s_1 + l_2s_{12},\, -l_1c_1 - l_2c_{12},\, 0)` in the base frame.
:data:`PELICAN` holds the published parameters of the Pelican prototype arm (same book, Table 5.1).

:class:`TorqueArm` integrates the state :math:`(q, \dot q)` over each control period with the
torque held, by CasADi's Runge-Kutta integrator (``integrator("rk")``, fixed sub-steps), expanded
and compiled to C once (:mod:`mpcvs.compiled`), so a period costs a few microseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..compiled import compiled
from ..validation import check_integer, check_number

__all__ = ["TwoLinkParameters", "PELICAN", "two_link_terms", "TorqueArm", "arm_step_function", "arm_terms_function"]


@dataclass(frozen=True)
class TwoLinkParameters:
    """Inertial parameters of a planar two-link arm (SI units).

    Parameters
    ----------
    l1, l2 : float
        Link lengths (m).
    lc1, lc2 : float
        Distances of the centres of mass from the joints (m).
    m1, m2 : float
        Masses (kg).
    i1, i2 : float
        Inertias about the centres of mass (kg m^2).
    gravity : float, optional
        Gravity (m/s^2).
    source : str, optional
        Where the numbers come from.
    """

    l1: float
    l2: float
    lc1: float
    lc2: float
    m1: float
    m2: float
    i1: float
    i2: float
    gravity: float = 9.81
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("l1", "l2", "lc1", "lc2", "m1", "m2", "i1", "i2"):
            check_number(name, getattr(self, name), positive=True)
        check_number("gravity", self.gravity, minimum=0.0)


#: The Pelican arm: Kelly, Santibanez and Loria (2005), Table 5.1.
PELICAN = TwoLinkParameters(l1=0.26, l2=0.26, lc1=0.0983, lc2=0.0229, m1=6.5225, m2=2.0458,
                            i1=0.1213, i2=0.0116, gravity=9.81,
                            source="Pelican arm, Kelly, Santibanez and Loria, Control of Robot Manipulators "
                                   "in Joint Space, Springer 2005, Table 5.1")


def two_link_terms(p: TwoLinkParameters, q: ca.SX, dq: ca.SX) -> dict[str, ca.SX]:
    """``H``, ``C``, ``g`` (module docstring), the tip position ``x`` (homogeneous, 4) and its
    Jacobian ``J`` (4 x 2), as CasADi expressions of ``q`` and ``dq``.

    Parameters
    ----------
    p : TwoLinkParameters
        Inertial parameters.
    q, dq : casadi.SX, shape (2,)
        Joint positions and speeds.

    Returns
    -------
    dict of str to casadi.SX
        ``H``, ``C``, ``g``, ``x`` and ``J``.
    """
    c2, s2 = ca.cos(q[1]), ca.sin(q[1])
    s1, c1 = ca.sin(q[0]), ca.cos(q[0])
    s12, c12 = ca.sin(q[0] + q[1]), ca.cos(q[0] + q[1])
    h11 = p.m1 * p.lc1 ** 2 + p.m2 * (p.l1 ** 2 + p.lc2 ** 2 + 2 * p.l1 * p.lc2 * c2) + p.i1 + p.i2
    h12 = p.m2 * (p.lc2 ** 2 + p.l1 * p.lc2 * c2) + p.i2
    h22 = p.m2 * p.lc2 ** 2 + p.i2
    h = -p.m2 * p.l1 * p.lc2 * s2
    inertia = ca.vertcat(ca.horzcat(h11, h12), ca.horzcat(h12, h22))
    coriolis = h * ca.vertcat(ca.horzcat(dq[1], dq[0] + dq[1]), ca.horzcat(-dq[0], 0))
    gravity = p.gravity * ca.vertcat((p.m1 * p.lc1 + p.m2 * p.l1) * s1 + p.m2 * p.lc2 * s12, p.m2 * p.lc2 * s12)
    tip = ca.vertcat(p.l1 * s1 + p.l2 * s12, -p.l1 * c1 - p.l2 * c12, 0, 1)
    return {"H": inertia, "C": coriolis, "g": gravity, "x": tip, "J": ca.jacobian(tip, q)}


def arm_step_function(p: TwoLinkParameters, dt: float, substeps: int) -> ca.Function:
    """``state (4) = (q, dq)``, ``tau (2)`` -> the state after ``dt`` s (RK4, ``substeps`` sub-steps).

    Parameters
    ----------
    p : TwoLinkParameters
        Inertial parameters.
    dt : float
        Period (s).
    substeps : int
        RK4 sub-steps per period.

    Returns
    -------
    casadi.Function
        The step.
    """
    q, dq, tau = ca.SX.sym("q", 2), ca.SX.sym("dq", 2), ca.SX.sym("tau", 2)
    t = two_link_terms(p, q, dq)
    ddq = ca.solve(t["H"], tau - t["C"] @ dq - t["g"])
    ode = {"x": ca.vertcat(q, dq), "p": tau, "ode": ca.vertcat(dq, ddq)}
    integ = ca.integrator("arm", "rk", ode, 0.0, dt, {"number_of_finite_elements": substeps, "simplify": True})
    state, torque = ca.SX.sym("state", 4), ca.SX.sym("tau", 2)
    after = integ(x0=state, p=torque)["xf"]
    return ca.Function("arm_step", [state, torque], [after], ["state", "tau"], ["next"]).expand()


def arm_terms_function(p: TwoLinkParameters) -> ca.Function:
    """``q, dq`` -> ``g (2), x (4), J (4 x 2), H (2 x 2)`` of :func:`two_link_terms`.

    Parameters
    ----------
    p : TwoLinkParameters
        Inertial parameters.

    Returns
    -------
    casadi.Function
        The terms.
    """
    q, dq = ca.SX.sym("q", 2), ca.SX.sym("dq", 2)
    t = two_link_terms(p, q, dq)
    return ca.Function("arm_terms", [q, dq], [t["g"], t["x"], t["J"], t["H"]], ["q", "dq"], ["g", "x", "J", "H"])


class TorqueArm:
    """A planar two-link arm driven by joint torques (module docstring).

    Parameters
    ----------
    parameters : TwoLinkParameters
    q0, dq0 : (2,) arrays
        Initial joint angles (rad) and velocities (rad/s).
    dt : float
        Control period (s): the torque is held over it.
    substeps : int
        Runge-Kutta sub-steps per period.
    max_torque : float
        Each torque is clipped to this (N m).
    """

    def __init__(self, parameters: TwoLinkParameters = PELICAN, q0=(0.0, 0.0), dq0=(0.0, 0.0), *,
                 dt: float = 0.005, substeps: int = 4, max_torque: float = np.inf):
        self.parameters = parameters
        self.dt = check_number("dt", dt, positive=True)
        self.substeps = check_integer("substeps", substeps, minimum=1)
        self.max_torque = check_number("max_torque", max_torque, positive=True, allow_inf=True)
        self._step = f = compiled(arm_step_function, parameters, float(dt), int(substeps))
        self._state, self._tau, self._next = f.input("state"), f.input("tau"), f.output("next")
        self._terms = compiled(arm_terms_function, parameters)
        self.state = np.concatenate([np.asarray(q0, float), np.asarray(dq0, float)])

    @property
    def q(self) -> np.ndarray:
        """Joint positions now (rad, a copy).
        """
        return self.state[:2]

    @property
    def dq(self) -> np.ndarray:
        """Joint speeds now (rad/s, a copy).
        """
        return self.state[2:]

    def terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(g(q), x(q) homogeneous (4,), J(q) (4, 2), H(q) (2, 2))`` now (copies).

        Returns
        -------
        g : numpy.ndarray, shape (2,)
            Gravity torques.
        x : numpy.ndarray, shape (4,)
            Tip position, homogeneous.
        J : numpy.ndarray, shape (4, 2)
            Its Jacobian.
        H : numpy.ndarray, shape (2, 2)
            Inertia matrix.
        """
        f = self._terms
        f.input("q")[:] = self.state[:2]
        f.input("dq")[:] = self.state[2:]
        f.evaluate()
        return (f.output("g").copy(), f.output("x").copy(), f.output_matrix("J").copy(),
                f.output_matrix("H").copy())

    def energy(self) -> float:
        r"""Kinetic plus potential energy (J), for checks: :math:`\tfrac12\dot q^THq + U(q)`.

        Returns
        -------
        float
            The energy (J).
        """
        p = self.parameters
        q1, q12 = self.state[0], self.state[0] + self.state[1]
        potential = -p.gravity * ((p.m1 * p.lc1 + p.m2 * p.l1) * np.cos(q1) + p.m2 * p.lc2 * np.cos(q12))
        return float(0.5 * self.dq @ self.terms()[3] @ self.dq + potential)

    def advance(self, tau: np.ndarray) -> np.ndarray:
        """Hold ``tau`` (clipped to ``max_torque``) for one period; returns the applied torque.

        Parameters
        ----------
        tau : numpy.ndarray, shape (2,)
            Joint torques (N m).

        Returns
        -------
        numpy.ndarray, shape (2,)
            The torque applied.
        """
        applied = np.asarray(tau, float)
        if self.max_torque < np.inf:
            applied = np.clip(applied, -self.max_torque, self.max_torque)
        self._state[:] = self.state
        self._tau[:] = applied
        self._step.evaluate()
        if np.isfinite(self._next).all():
            self.state = self._next.copy()
        return applied
