r"""The weights of the predictive controllers' cost (:class:`MpcWeights`), resolved for a period and
a convergence rate into the ``weights`` parameters of the problem (:mod:`mpcvs.mpc.ocp`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..controller import require

__all__ = ["MpcWeights", "DEFAULT_GAIN", "WEIGHT_ORDER"]

#: The predictive controllers' default convergence rate :math:`\lambda` (1/s).
DEFAULT_GAIN = 1.0
#: The order of the problem's ``weights`` parameters.
WEIGHT_ORDER = ("feature", "terminal", "motion", "component", "linear", "angular", "rate", "slack", "decay")
#: The weights passed as square roots (residual scales).
LEAST_SQUARES_WEIGHTS = WEIGHT_ORDER[:7]


@dataclass(frozen=True)
class MpcWeights:
    r"""Cost weights (module docstring); features are in normalized coordinates.

    The defaults make the cost independent of the units and of the number of features and give
    the controller the convergence rate of its ``gain`` :math:`\lambda` (the classical laws'
    gain): the prediction tracks the exponential decay :math:`e^{ref}_k = a^k e_0`,
    :math:`a = e^{-\lambda\Delta t}`, of the measured error, with a small price on the feature
    motion, so that without active constraints the error decays as :math:`e^{-\lambda t}` and goes
    to zero.

    Parameters
    ----------
    feature : float
        :math:`q`, on :math:`\tfrac{1}{k\Delta t^2}\|e_k - e^{ref}_k\|^2` at the predicted steps 1..N-1.
    terminal : float or None
        :math:`q_N`, on the last predicted step. None: :math:`q/(1-a)`, the cost-to-go of the
        scalar LQR of rate :math:`\lambda` (module docstring), which stands for the steps after N.
    motion : float
        Dimensionless price of the feature motion: :math:`r_m = \text{motion}\cdot q\,a\Delta t^2/(1-a)^2`
        (:math:`\approx \text{motion}\cdot q/\lambda^2`) on :math:`\tfrac{1}{k\Delta t^2}\|L^*u_k\|^2`.
        With ``motion = 1`` and no reference the problem is the LQR whose closed loop has the
        rate :math:`\lambda` (module docstring); the default 1e-3 lets the reference set the rate.
    component : float
        Dimensionless price of each twist component by the feature motion it causes alone:
        :math:`r_c = \text{component}\cdot q\,a\Delta t^2/(1-a)^2` on
        :math:`\tfrac{1}{k\Delta t^2}\sum_j \|L^*_j\|^2 u_j^2`. Without it, the near-null directions of
        :math:`L^*` (:math:`v_x \approx -Z\omega_y`, :math:`v_y \approx Z\omega_x` for features near
        the optical axis) cost only the regularization below, and their second-order effect -- a
        coning motion of the optical axis turns the camera about it -- is a cheaper way than
        :math:`\omega_z` to follow a rotation: on polar points the solver answered the 160 degree
        conundrum with a coning of 12 rad/s that changed direction every period (measured; the
        threshold lies between 1e-6 and 1e-5). The default 1e-5 keeps the rest of the behaviour close
        (near the goal it turns the first twist of points by about 4 degrees from IBVS's); 3e-5
        already changes the terminal-constraint and QP back-end results of the test suite. On the
        pentagon of notebook 07 a slower coning remains at 1e-5; 1e-4 removes it, at the price of a
        slower convergence of the near-null directions on a general motion (7.7 s against 3.2 s).
        For an arm the control is the joint speed and the price is on each joint, by the column
        norms of :math:`L^*\,{}^cJ(q_0)` (the feature motion each joint causes alone). Priced on the
        twist :math:`{}^cJ(q_0)\,u` instead, a joint motion that moves the camera little -- near a
        singularity of :math:`{}^cJ`, where a small twist needs a large joint speed -- cost only the
        1e-6 regularization: on a UR5 task (tests/ur5_tasks.py, seed 107) with the base 0.09 rad from
        its limit, the RTI, SQP and IPOPT controllers turned the base by 1.8 rad and wrist 1 by
        2.3 rad through the elbow singularity and stalled 1.5 to 3 px from the goal, where the
        classical law converged moving no joint by more than 0.86 rad (measured; with the joint
        price all converge, the largest excursion 0.85 rad). Other rigs keep the price on the
        twist their control gives: priced per control, the mobile base's (v, omega, pan rate) on
        problems/mobile-base-sideways.toml plateaued at 4 px and took 24.8 s instead of 3.95 s
        (nmpc-rti, measured).
    linear, angular : float
        :math:`r_v`, :math:`r_\omega` on the squared twist components (a small regularization:
        they keep the problem strictly convex when :math:`L^*` is rank deficient).
    rate : float
        :math:`r_\Delta` on the squared change of the twist between periods.
    slack : float
        :math:`\rho`, the exact-penalty weight of the soft constraints' slacks.
    reference : bool
        Track the exponential reference (True) or the goal at every step (False, then set
        ``motion = 1`` for the rate :math:`\lambda`).
    reference_gain : float or None
        Decay rate of the reference (1/s); None: the controller's gain.
    """

    feature: float = 1.0
    terminal: float | None = None
    motion: float = 1e-3
    component: float = 1e-5
    linear: float = 1e-6
    angular: float = 1e-6
    rate: float = 0.0
    slack: float = 1e5
    reference: bool = True
    reference_gain: float | None = None

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if name == "reference":
                require(isinstance(value, (bool, np.bool_)), "weights.reference", value, "must be true or false")
                continue
            if name in ("terminal", "reference_gain") and value is None:
                continue
            require(isinstance(value, (int, float)) and not isinstance(value, bool) and value >= 0
                    and math.isfinite(value), f"weights.{name}", value, "must be a finite number >= 0")
        require(self.linear > 0 and self.angular > 0, "weights.linear/angular", (self.linear, self.angular),
                "must be > 0 (they keep the problem strictly convex)")
        require(self.reference_gain is None or self.reference_gain > 0, "weights.reference_gain",
                self.reference_gain, "must be > 0 (or reference = false to track the goal)")

    def resolved(self, dt: float, gain: float) -> dict[str, float]:
        r"""Every weight as a number for the period ``dt`` and the convergence rate ``gain``.

        With :math:`a = e^{-\lambda\Delta t}`: :math:`q_N = q/(1-a)` by default,
        :math:`r_m = \text{motion}\cdot q\,a\Delta t^2/(1-a)^2`,
        :math:`r_c = \text{component}\cdot q\,a\Delta t^2/(1-a)^2`, and the reference's decay per
        step :math:`e^{-\lambda_{ref}\Delta t}` (0: track the goal).

        Parameters
        ----------
        dt : float
            The control period :math:`\Delta t` (s).
        gain : float
            The convergence rate :math:`\lambda` (1/s, > 0).

        Returns
        -------
        dict of str to float
            One number per name of :data:`WEIGHT_ORDER`.

        Raises
        ------
        ConfigurationError
            Naming ``gain`` when it is not a finite number > 0.
        """
        require(isinstance(gain, (int, float)) and not isinstance(gain, bool) and gain > 0 and math.isfinite(gain),
                "gain", gain, "must be a finite number > 0 (1/s)")
        a = math.exp(-gain * dt)
        q = self.feature
        decay = 0.0 if not self.reference else math.exp(-(self.reference_gain or gain) * dt)
        return {"feature": q, "terminal": q / (1.0 - a) if self.terminal is None else self.terminal,
                "motion": self.motion * q * a * dt ** 2 / (1.0 - a) ** 2,
                "component": self.component * q * a * dt ** 2 / (1.0 - a) ** 2,
                "linear": self.linear, "angular": self.angular, "rate": self.rate, "slack": self.slack,
                "decay": decay}

    def vector(self, dt: float, gain: float) -> np.ndarray:
        """The ``weights`` parameters of the problem, in the order of :data:`WEIGHT_ORDER`.

        Parameters
        ----------
        dt : float
            The control period :math:`\\Delta t` (s).
        gain : float
            The convergence rate :math:`\\lambda` (1/s, > 0).

        Returns
        -------
        numpy.ndarray
            (9,) the square roots of the least-squares weights (they scale the residuals; a square
            root taken in the problem would have no derivative at a zero weight), then the slack
            penalty and the reference decay (:meth:`resolved`).
        """
        values = self.resolved(dt, gain)
        return np.array([math.sqrt(values[name]) if name in LEAST_SQUARES_WEIGHTS else values[name]
                         for name in WEIGHT_ORDER])
