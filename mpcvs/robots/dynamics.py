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

:class:`~mpcvs.rigs.torque_arm.TorqueArmRig` is the arm driven by its joint torques, watched by a
fixed camera, and :class:`~mpcvs.laws.depth_independent.DepthIndependentAdaptiveLaw` its
controller: both read these terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..validation import check_number

__all__ = ["TwoLinkParameters", "PELICAN", "two_link_terms", "arm_terms_function"]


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
