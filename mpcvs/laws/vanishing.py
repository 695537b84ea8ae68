r"""Adaptive homography-based control with vanishing points and an unknown camera (seed 003 VI-D).

Rotation: :math:`\bar R = ARA^{-1}` from four vanishing points (:mod:`mpcvs.vision.vanishing`),
its measurable quaternion :math:`\bar q_v = \gamma Aq_v` (eq. 96-97) and the high-gain controller
(eq. 106) :math:`\omega_{ci} = -k_{\omega i}\bar q_{vi}` with :math:`k_{\omega1} = k_{\omega11} + 2`,
:math:`k_{\omega2} = k_{\omega21} + k_{\omega22} + 1`, :math:`k_{\omega3} = k_{\omega31} + k_{\omega32} +
k_{\omega33}`, the damping gains chosen from the calibration bounds of eq. 82-83 by eq. 107
(:func:`rotation_gains`); then :math:`\dot V_1 < 0` for :math:`V_1 = q_v^Tq_v + (1 - q_0)^2` (eq. 111).

Translation: :math:`e = (u_i - u_i^*, v_i - v_i^*, -\ln\alpha_i)` (eq. 103-104, :math:`\alpha_i` from
:func:`~mpcvs.vision.vanishing.projective_depth_ratios`) obeys eq. 105,
:math:`z_i^*\dot e = -\alpha_iA_ev_c + z_i^*A_e[A^{-1}p_i]_\times\omega_c` with
:math:`A_e = A - p_i e_3^T` on its first two rows and :math:`e_3^T` on the third. Row j divided by
:math:`a_{jj}` is :math:`\frac{z_i^*}{a_{jj}}\dot e_j = -\alpha_iv_{cj} + Y_j\varphi_j` (eq. 112): the
chapter does not print :math:`Y_j`; expanding :math:`[m]_\times\omega = -[\omega]_\times A^{-1}p` gives
the regressor entries (:func:`translation_terms`)

* :math:`-\alpha_iv_{ck}` (k > j) with parameter :math:`a_{jk}/a_{jj}`, and for j < 3
  :math:`\alpha_ip_jv_{c3}` with :math:`1/a_{jj}`;
* :math:`-[\omega]_{\times,kl}\,p_r` with :math:`z_i^*a_{jk}n_{lr}/a_{jj}` (:math:`N = A^{-1}`,
  :math:`k \ge j`, :math:`r \ge l`), and for j < 3 :math:`p_j[\omega]_{\times,3l}p_r` with
  :math:`z_i^*n_{lr}/a_{jj}`

(an over-parameterization: products of constants are parameters of their own, which the Lyapunov
argument allows). The controller (eq. 113) :math:`v_{cj} = \frac1{\alpha_i}(k_{vj}e_j + Y_j\hat\varphi_j)`,
computed for j = 3, 2, 1 (:math:`Y_j` uses :math:`v_{ck}`, k > j), and the update laws
:math:`\dot{\hat\varphi}_j = \Gamma_jY_j^Te_j` (eq. 114) give
:math:`\dot V_2 = -\sum_j k_{vj}e_j^2` (eq. 117). Parameter updates use explicit Euler steps.

Lost points (:mod:`mpcvs.laws.visible`): the law needs every point of its lines (the vanishing
points) and its point i, and four visible points of the plane (the depth ratio); otherwise the step
is reported ``insufficient_features`` with a zero twist and the estimates held.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..controller import Command, Observation, ServoTask, Status, require
from ..errors import GeometryError
from ..geometry import skew
from ..validation import check_integer, check_number
from ..vision.vanishing import (line_intersection, projective_depth_ratios, rotation_from_vanishing_points,
                                similar_quaternion)
from .through_rig import TwistLaw
from .visible import insufficient, loss_message, lost_points

__all__ = ["AdaptiveVanishingLaw", "rotation_gains", "translation_terms", "translation_parameters",
           "translation_regressor"]

Term = tuple[str, int, int, int]


def rotation_gains(k11: float, k22: float, k33: float, bounds: Sequence[float], margin: float = 1.05
                   ) -> np.ndarray:
    r""":math:`(k_{\omega1}, k_{\omega2}, k_{\omega3})` of eq. 106 with the damping gains of eq. 107
    (``margin`` times their lower bounds). ``bounds = (a11_min, a22_min, |a12|_max, |a13|_max,
    |a23|_max)`` (eq. 82-83)."""
    a11, a22, a12, a13, a23 = (check_number(f"bounds[{i}]", b, minimum=0.0) for i, b in enumerate(bounds))
    require(a11 > 0 and a22 > 0, "bounds", bounds, "the lower bounds of a11 and a22 must be > 0")
    k1 = check_number("k11", k11, positive=True) + 2.0
    k21 = margin * 0.25 * k1 ** 2 * a12 ** 2 / (a11 * a22)
    k2 = k21 + check_number("k22", k22, positive=True) + 1.0
    k31 = margin * 0.25 * k1 ** 2 * (a12 * a23 / a22 + a13) ** 2 / a11
    k32 = margin * 0.25 * k2 ** 2 * a23 ** 2 / a22
    return np.array([k1, k2, k31 + k32 + check_number("k33", k33, positive=True)])


def translation_terms(j: int) -> list[Term]:
    """The regressor entries of row j (0, 1, 2) of eq. 112 (module docstring), as tagged indices."""
    terms: list[Term] = [("v", k, 0, 0) for k in range(j + 1, 3)]
    if j < 2:
        terms.append(("pv", 0, 0, 0))
    terms += [("w", k, l, r) for k in range(j, 3) for l in range(3) for r in range(l, 3) if l != k]
    if j < 2:
        terms += [("pw", 0, l, r) for l in range(2) for r in range(l, 3)]
    return terms


def translation_regressor(terms: list[Term], j: int, p: np.ndarray, alpha: float, v: np.ndarray,
                          omega: np.ndarray) -> np.ndarray:
    """:math:`Y_j` for homogeneous pixel ``p`` (3,), depth ratio, linear and angular velocity."""
    w = skew(omega)
    out = np.empty(len(terms))
    for n, (kind, k, l, r) in enumerate(terms):
        if kind == "v":
            out[n] = -alpha * v[k]
        elif kind == "pv":
            out[n] = alpha * p[j] * v[2]
        elif kind == "w":
            out[n] = -w[k, l] * p[r]
        else:
            out[n] = p[j] * w[2, l] * p[r]
    return out


def translation_parameters(terms: list[Term], j: int, a: np.ndarray, z_star: float) -> np.ndarray:
    r""":math:`\varphi_j` for the camera matrix ``a`` and depth :math:`z_i^*` (for tests and plots)."""
    n_inv = np.linalg.inv(a)
    out = np.empty(len(terms))
    for n, (kind, k, l, r) in enumerate(terms):
        out[n] = {"v": lambda: a[j, k], "pv": lambda: 1.0, "w": lambda: z_star * a[j, k] * n_inv[l, r],
                  "pw": lambda: z_star * n_inv[l, r]}[kind]() / a[j, j]
    return out


class AdaptiveVanishingLaw(TwistLaw):
    r"""The law of the module docstring.

    Parameters
    ----------
    lines : 4 pairs of segments ``((i1, i2), (i3, i4))``
        Indices of target points: segment i1-i2 parallel to segment i3-i4 in 3D, one vanishing
        point per pair; no three of the four directions coplanar.
    plane : sequence of int
        Indices of four or more coplanar target points (the homography); default the first four.
    point : int
        The point i of the translation error (one of ``plane``).
    k_omega : (3,) floats
        :math:`(k_{\omega11}, k_{\omega22}, k_{\omega33})`.
    bounds : (5,) floats
        Calibration bounds of eq. 82-83 (see :func:`rotation_gains`) in units of :math:`\hat f`:
        the law measures pixels in units of the focal length :math:`\hat f` of the controller's
        camera (a known scale, not a calibration), so the unknown matrix is :math:`A/\hat f` and its
        entries are of order 1.
    k_v : float
        :math:`k_{v1} = k_{v2} = k_{v3}` (> 0).
    adaptation : float
        :math:`\Gamma_j = \gamma I` (> 0).
    """

    def __init__(self, *, lines: Sequence[Sequence[Sequence[int]]], plane: Sequence[int] = (0, 1, 2, 3),
                 point: int = 0, k_omega: Sequence[float] = (0.5, 0.5, 0.5),
                 bounds: Sequence[float] = (0.5, 0.5, 0.01, 1.0, 1.0), k_v: float = 0.5,
                 adaptation: float = 1.0, name: str | None = None):
        self.lines = [tuple(tuple(int(i) for i in seg) for seg in pair) for pair in lines]
        require(len(self.lines) == 4 and all(len(p) == 2 and all(len(s) == 2 for s in p) for p in self.lines),
                "lines", lines, "must be 4 pairs of segments ((i1, i2), (i3, i4))")
        self.plane = [check_integer("plane", i, minimum=0) for i in plane]
        require(len(self.plane) >= 4, "plane", plane, "needs at least 4 coplanar points")
        self.point = check_integer("point", point, minimum=0)
        require(self.point in self.plane, "point", point, "must be one of the plane points")
        self.gains = rotation_gains(*k_omega, bounds)
        self.k_v = check_number("k_v", k_v, positive=True)
        self.adaptation = check_number("adaptation", adaptation, positive=True)
        self.name = name or "adaptive-vanishing"
        self._terms = [translation_terms(j) for j in range(3)]
        self.parameters = [np.zeros(len(t)) for t in self._terms]
        self.history: list[list[np.ndarray]] = []

    def twist_needs(self, task: ServoTask) -> frozenset[str]:
        return frozenset()

    def _vanishing(self, pixels: np.ndarray) -> np.ndarray:
        return np.array([line_intersection(pixels[a], pixels[b], pixels[c], pixels[d])
                         for (a, b), (c, d) in self.lines])

    def reset_twist(self, task: ServoTask) -> None:
        used = {i for pair in self.lines for seg in pair for i in seg} | set(self.plane)
        require(max(used) < task.n_points, "lines", self.lines, f"the task has {task.n_points} points")
        # pixels in units of the guessed focal length: the unknown A becomes A / f_hat, all O(1)
        self._unit = float(np.sqrt(task.camera.fx * task.camera.fy))
        self._desired = np.asarray(task.desired_pixels, float) / self._unit
        self._vp_star = self._vanishing(self._desired)
        self._required = sorted({i for pair in self.lines for seg in pair for i in seg} | {self.point})
        self._kv = np.full(3, self.k_v)
        self._dt = task.dt
        self.parameters = [np.zeros(len(t)) for t in self._terms]
        self.history = []

    def twist_step(self, observation: Observation) -> Command:
        pixels = np.asarray(observation.pixels, float) / self._unit
        lost = lost_points(observation)
        seen = loss_message(lost) if lost.any() else ""
        if lost[self._required].any():
            return insufficient(6, f"{seen}, among them points of the lines or the law's point; estimates held")
        plane = [j for j in self.plane if not lost[j]]  # the homography of the visible plane points
        if len(plane) < 4:
            return insufficient(6, f"{seen}: fewer than 4 plane points visible; estimates held")
        try:
            rbar = rotation_from_vanishing_points(self._vanishing(pixels), self._vp_star, scale=1.0)
            alpha = projective_depth_ratios(pixels[plane], self._desired[plane], rbar)
        except GeometryError as exc:
            return Command(control=np.zeros(6), status=Status.INVALID_INPUT, message=f"{exc}: zero twist")
        _, qv_bar = similar_quaternion(rbar)
        omega = -self.gains * qv_bar
        i, k = self.point, plane.index(self.point)
        a = float(alpha[k])
        p = np.array([pixels[i, 0], pixels[i, 1], 1.0])
        e = np.array([p[0] - self._desired[i, 0], p[1] - self._desired[i, 1], -np.log(a)])
        v = np.zeros(3)
        regressors = [np.zeros(0)] * 3
        for j in (2, 1, 0):
            y = translation_regressor(self._terms[j], j, p, a, v, omega)
            regressors[j] = y
            v[j] = (self._kv[j] * e[j] + y @ self.parameters[j]) / a
        self.history.append([phi.copy() for phi in self.parameters])
        for j in range(3):
            self.parameters[j] = self.parameters[j] + self._dt * self.adaptation * regressors[j] * e[j]
        return Command(control=np.concatenate([v, omega]), message=seen)

    def settings(self) -> dict[str, Any]:
        return {"law": type(self).__name__, "lines": self.lines, "plane": self.plane, "point": self.point,
                "rotation_gains": self.gains.tolist(), "k_v": self.k_v, "adaptation": self.adaptation}
