r"""Adaptive IBVS of a torque-driven arm seen by a fixed, uncalibrated camera (seed 003 VI-C, after [49]).

A feature point on the end effector at :math:`\bar x = (x, y, z, 1)` (robot base frame) projects
to :math:`p = \frac1{{}^cz}M\bar x` with the unknown projection matrix :math:`M \in \mathbb R^{3\times4}`
(eq. 73), :math:`{}^cz = m_3^T\bar x` (eq. 74), and with :math:`e = p - p_d` (eq. 72),
:math:`\dot{\bar x} = J(q)\dot q` (eq. 76):
:math:`{}^cz\,\dot e = (M - p\,m_3^T)J(q)\dot q` (eq. 75, 77) -- the **depth-independent
interaction matrix** :math:`M - p\,m_3^T`, linear in M. M is known up to scale, so :math:`m_{34}`
is fixed (1 here: ``M`` is normalized by it) and the other 11 entries form :math:`\varphi`.

Control (eq. 80), with :math:`g(q)` and :math:`J(q)` known:

.. math::
    \tau = g(q) - K_1\dot q - J^T(q)\Big(\widehat M^T - \hat m_3 p^T + \tfrac12\hat m_3 e^T\Big)Be.

Adaptation: at five recorded positions :math:`(\bar x(t_j), p(t_j))` the estimated projection
error :math:`e_j = p(t_j)\hat m_3^T\bar x(t_j) - \widehat M\bar x(t_j) = W_j\tilde\varphi` (eq. 79,
:math:`\tilde\varphi = \varphi - \hat\varphi`), and

.. math::
    \dot{\hat\varphi} = \Gamma^{-1}\Big(Y^T\dot q + \sum_j W_j^TK_3e_j\Big),\qquad
    Y\tilde\varphi = J^T\Big(\widetilde M^T - \tilde m_3p^T + \tfrac12\tilde m_3e^T\Big)Be,

so that :math:`V = \tfrac12\dot q^TH\dot q + \tfrac12{}^cz\,e^TBe + \tfrac12\tilde\varphi^T\Gamma\tilde\varphi`
has :math:`\dot V = -\dot q^TK_1\dot q - \sum_j e_j^TK_3e_j \le 0`. The text prints eq. 81 with a
leading minus sign; with its own definitions of eq. 79 (:math:`e_j = W_j\tilde\varphi`, whose
gradient in :math:`\hat\varphi` is :math:`-W_j`) the derivation above gives the plus sign, which
is used (the minus sign makes :math:`\dot V` positive-definite in :math:`\tilde\varphi`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..compiled import compiled
from ..controller import Command, Controller, Observation, ServoTask, Status
from ..errors import ConfigurationError
from ..rigs.torque_arm import TorqueArmRig
from ..robots.dynamics import arm_terms_function
from ..validation import check_number

__all__ = ["DepthIndependentAdaptiveLaw", "projection_of", "project_with", "projection_parameters",
           "projection_matrix", "projection_regressor"]


def projection_of(camera: Any, cMb: np.ndarray) -> np.ndarray:
    r""":math:`M = A\,[{}^cR_b \mid {}^ct_b]` (3 x 4), the projection of base-frame points by a
    pinhole ``camera`` (its matrix :math:`A`) at ``cMb`` (eq. 73)."""
    return camera.matrix @ np.asarray(cMb, float)[:3, :]


def project_with(m: np.ndarray, x: np.ndarray) -> np.ndarray:
    r"""Pixel :math:`(u, v)` of the homogeneous point ``x`` (4,): :math:`M\bar x / m_3^T\bar x` (eq. 73)."""
    h = m @ x
    return h[:2] / h[2]


def projection_parameters(m: np.ndarray) -> np.ndarray:
    r""":math:`\varphi` (11,) of a 3x4 projection matrix, after normalizing :math:`m_{34} = 1`."""
    m = np.asarray(m, float)
    if m.shape != (3, 4) or not np.isfinite(m).all() or abs(m[2, 3]) < 1e-12:
        raise ConfigurationError(f"projection matrix: must be a finite 3x4 array with m34 != 0, got {m!r}")
    return (m / m[2, 3]).reshape(-1)[:11].copy()


def projection_matrix(phi: np.ndarray) -> np.ndarray:
    r"""The 3x4 :math:`M` with :math:`m_{34} = 1` from :math:`\varphi` (11,)."""
    return np.append(np.asarray(phi, float), 1.0).reshape(3, 4)


def projection_regressor(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    r""":math:`W(\bar x, p)` (3 x 11) of eq. 79, :math:`e_j = p\hat m_3^T\bar x - \widehat M\bar x = W\tilde\varphi`:
    since :math:`p\,m_3^T\bar x = M\bar x`, :math:`e_j = \widetilde M\bar x - p\,\tilde m_3^T\bar x`
    (:math:`\tilde m_{34} = 0`), rows :math:`(\bar x^T, 0, -u\bar x_{1:3}^T)`, :math:`(0, \bar x^T,
    -v\bar x_{1:3}^T)` and zero."""
    w = np.zeros((3, 11))
    w[0, 0:4], w[1, 4:8] = x, x
    w[0, 8:11], w[1, 8:11] = -p[0] * x[:3], -p[1] * x[:3]
    return w


class DepthIndependentAdaptiveLaw(Controller):
    r"""The law and adaptation of the module docstring, for one feature point (the target's first
    point, on the tip) of the torque-driven arm (:class:`~mpcvs.rigs.torque_arm.TorqueArmRig`,
    whose :math:`g(q)` and :math:`J(q)` the law knows). It reads the pixel, and :math:`q, \dot q`
    from the rig's readings (``observation.joints``), and returns the torques; its estimate
    :math:`\hat\varphi` (:attr:`phi`) is its state, advanced by one Euler step of the period per
    step and set back to :math:`\varphi(0)` by :meth:`reset`.

    Parameters
    ----------
    initial : (3, 4) array
        :math:`\widehat M(0)` (normalized to :math:`\hat m_{34} = 1`).
    samples : ((5, 4) array, (5, 2) array)
        The recorded positions :math:`\bar x(t_j)` (homogeneous) and their pixels :math:`p(t_j)`;
        [49] asks that no three of the projections be collinear.
    k1, b, k3 : float
        :math:`K_1 = k_1 I`, :math:`B = b I` (on the two pixel rows), :math:`K_3 = k_3 I` (> 0).
    adaptation : float or (11,) array
        :math:`\Gamma^{-1}` (diagonal, > 0).
    """

    name = "depth-independent-adaptive"
    commands_twist = False

    def __init__(self, initial: np.ndarray, samples: tuple[np.ndarray, np.ndarray], *, k1: float = 1.0,
                 b: float = 1.0, k3: float = 1.0, adaptation: float | np.ndarray = 1.0):
        self.initial = projection_parameters(initial)
        points, pixels = (np.asarray(a, float) for a in samples)
        if points.ndim != 2 or points.shape[1] != 4 or pixels.shape != (points.shape[0], 2) or len(points) < 5:
            raise ConfigurationError("samples: need (>= 5, 4) homogeneous positions and (>= 5, 2) pixels")
        self.samples = (points, pixels)
        self.k1 = check_number("k1", k1, positive=True)
        self.b = check_number("b", b, positive=True)
        self.k3 = check_number("k3", k3, positive=True)
        gain = np.broadcast_to(np.asarray(adaptation, float), (11,)).copy()
        if not (np.isfinite(gain).all() and np.all(gain > 0)):
            raise ConfigurationError(f"adaptation = {adaptation!r}: must be > 0 (one value or 11)")
        self.adaptation = gain
        # e_j = c_j - W_j phi_hat (affine in phi_hat, c_j = (u_j, v_j, 0)), so
        # sum_j W_j^T K3 e_j = k3 (W^T c - W^T W phi_hat) with the stacked W (3*5 x 11)
        stacked = np.vstack([projection_regressor(x, p) for x, p in zip(points, pixels)])
        offsets = np.column_stack([pixels, np.zeros(len(pixels))]).reshape(-1)
        self._wc, self._ww = stacked.T @ offsets, stacked.T @ stacked
        self.phi = self.initial.copy()
        self._terms: Any = None

    def serves_rig(self, rig: Any) -> str:
        return "" if isinstance(rig, TorqueArmRig) else "it commands the joint torques of a torque-arm rig"

    def needs(self, task: ServoTask) -> frozenset[str]:
        return frozenset({"joints"})

    def reset(self, task: ServoTask) -> None:
        self.check_rig(task)
        self.phi = self.initial.copy()
        self.dt = task.dt
        self.desired = np.asarray(task.desired_pixels, float)[0].copy()
        self._terms = compiled(arm_terms_function, task.rig.parameters)

    def step(self, observation: Observation) -> Command:
        r"""The torque now (eq. 80), then :math:`\hat\varphi` advanced by one Euler step of the
        period; a tip not visible gets the gravity compensation with damping,
        :math:`g(q) - K_1\dot q`, with status ``invalid_input`` (the estimate is held)."""
        f = self._terms
        joints = observation.joints
        dq = joints[2:4]
        f.input("q")[:] = joints[:2]
        f.input("dq")[:] = dq
        f.evaluate()
        gravity, jacobian = f.output("g").copy(), f.output_matrix("J")
        pixel, desired = observation.pixels[0], self.desired
        hold = gravity - self.k1 * dq
        if not (observation.visible[0] and np.isfinite(pixel).all()):
            return Command(control=hold, status=Status.INVALID_INPUT, message="the tip is not visible")
        m = projection_matrix(self.phi)
        p = np.array([pixel[0], pixel[1], 1.0])
        e = np.array([pixel[0] - desired[0], pixel[1] - desired[1], 0.0])
        be = self.b * e
        middle = m.T - np.outer(m[2], p) + 0.5 * np.outer(m[2], e)
        tau = gravity - self.k1 * dq - jacobian.T @ (middle @ be)
        # Y (n x 11): J^T (M~^T B e - m~3 p^T B e + 1/2 m~3 e^T B e), column by parameter
        c3 = be[2] - p @ be + 0.5 * e @ be
        y = np.zeros((jacobian.shape[1], 11))
        y[:, 0:4] = be[0] * jacobian.T
        y[:, 4:8] = be[1] * jacobian.T
        y[:, 8:11] = c3 * jacobian.T[:, :3]
        rate = y.T @ dq + self.k3 * (self._wc - self._ww @ self.phi)
        new = self.phi + self.dt * self.adaptation * rate
        if np.isfinite(new).all():
            self.phi = new
        if not np.isfinite(tau).all():
            return Command(control=hold, status=Status.INVALID_INPUT, message="non-finite torque")
        return Command(control=tau)

    def settings(self) -> dict[str, Any]:
        return {"law": type(self).__name__, "k1": self.k1, "b": self.b, "k3": self.k3,
                "adaptation": self.adaptation.tolist()}
