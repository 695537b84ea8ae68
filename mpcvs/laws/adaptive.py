r"""Laws that adapt to the unknown depth or live with a wrong calibration (seed 003, V-A, V-B, VI-B).

All three read only the measured pixels of four or more coplanar points and the desired image;
the depth ratios :math:`\alpha_i = z_i^*/z_i` and the rotation :math:`R = {}^cR_{c^*}` come from the
Euclidean homography (:mod:`mpcvs.vision.homography`, eq. 5) computed with the controller's camera.
The rotation error is the unit quaternion :math:`q = (q_0, q_v)` of :math:`{}^{c^*}R_c = R^T`, so
that :math:`\dot q_v = \tfrac12(q_0 I + [q_v]_\times)\,\omega_c` (eq. 24, 61, 95; the text's eq. 93
writes :math:`R(q)` for :math:`R = {}^cR_{c^*}`, the transpose of the usual active form).
Parameter updates are integrated by explicit Euler over the control period.

* :class:`HomographyAdaptiveLaw` (V-A, eq. 23-28): :math:`e_v = (m_{xi} - m_{xi}^*, m_{yi} -
  m_{yi}^*, \ln(z_i/z_i^*))`, :math:`\omega_c = -K_\omega q_v`,
  :math:`v_c = \frac1{\alpha_i}\bar L_v^{-1}(K_v e_v + \hat z_i^* L_{v\omega}\omega_c)`,
  :math:`\dot{\hat z}_i^* = \gamma_i e_v^T L_{v\omega}\omega_c`; with
  :math:`V = \frac{z_i^*}2 e_v^Te_v + q_v^Tq_v + (1 - q_0)^2 + \frac1{2\gamma_i}\tilde z_i^2`,
  :math:`\dot V = -e_v^TK_ve_v - q_v^TK_\omega q_v`.
  The argument holds while the homography can be computed, i.e. while the points stay in the
  image; the law does not keep them there (it moves point i on a straight line and turns the
  camera about it). On random poses with turns of up to 150 degrees about the optical axis and
  guesses of 0.25-4 m it converges wherever its points stay visible, and otherwise a point leaves
  the image early in the run (the run ends ``left_image``), on one 141 degree turn where IBVS with
  the true depth converges (tests/test_adaptive.py): it does not converge wherever IBVS does.
  :math:`\bar L_v` and :math:`L_{v\omega}` are the translation and rotation blocks of the rows of
  the point (:func:`~mpcvs.features.points.point_interaction_rows`) and of :math:`\ln z`
  (:func:`~mpcvs.features.points.depth_interaction_rows` / z) at z = 1, eq. 21 and 25.
* :class:`ImageAdaptiveLaw` (V-B, eq. 38-47, extended to N points): :math:`e = m - m^*` of all N
  points, :math:`\widehat L_i = [\alpha_i\hat\varphi_i L_v(m_i)\;\; L_\omega(m_i)]` with
  :math:`\varphi_i = 1/z_i^*` (eq. 40, 42) and the seed's property (44)
  :math:`L - \widehat L = \Phi_M L_M`, :math:`\Phi_M = \mathrm{diag}(\tilde\varphi_i, \tilde\varphi_i)`,
  :math:`(L_M)_i = [\alpha_i L_v(m_i)\;\; 0]`. The text's transpose law :math:`\xi = -k\widehat L^Te`
  gives :math:`\dot V = -k\,|\widehat L^Te|^2`, hence only :math:`\widehat L^Te \to 0`: for
  :math:`2N > 6` rows (the four points the homography needs) :math:`\widehat L^T` has a null space,
  and e converges slowly or not at all (from guesses 0.3-2 m it is still at 1-4 px after 80 s).
  mpcvs therefore servoes the six-dimensional combination :math:`e_6 = Ce` with the constant
  :math:`C = L^{*+}_1`, the pseudo-inverse of the interaction matrix of the desired image at unit
  depth (known: the desired pixels and the camera), and

  .. math::

     \xi = -k\,(C\widehat L)^{-1}e_6,\qquad
     \dot{\hat\varphi}_i = \gamma\,\alpha_i\, r_i^T L_v(m_i)\,v_c,\quad r = C^Te_6,

  so that, with :math:`\dot e_6 = CL\xi = C\widehat L\xi + C\Phi_M L_M\xi` and the seed's property
  (45) :math:`r^T\Phi_M L_M\xi = \tilde\varphi^T r_M L_M\xi` (:math:`\tilde\varphi = \varphi - \hat\varphi`,
  constant :math:`\varphi`), the Lyapunov function :math:`V = \tfrac12 e_6^Te_6 +
  \tfrac1{2\gamma}\tilde\varphi^T\tilde\varphi` has

  .. math::

     \dot V = -k\,e_6^Te_6 + \tilde\varphi^T r_M L_M\xi - \tfrac1\gamma\tilde\varphi^T\dot{\hat\varphi}
            = -k\,e_6^Te_6 \le 0 .

  V bounds :math:`|\tilde\varphi| \le \sqrt{2\gamma V(0)}`; while :math:`C\widehat L` stays
  invertible with a bounded inverse (checked every step: a condition number above 100 is reported
  ``singular_interaction``), :math:`\dot e_6` is bounded
  and Barbalat's lemma gives :math:`e_6 \to 0`. Then :math:`e \to 0` near the goal: there
  :math:`e = L^*\delta + O(|\delta|^2)` for the pose error :math:`\delta`, so :math:`e_6 = CL^*\delta
  + O(|\delta|^2)` with :math:`CL^* = L^{*+}_1 L^*`, which is nonsingular (for equal desired depths
  z it is :math:`\mathrm{diag}(I/z, I)`), and :math:`e_6 = 0` only at :math:`\delta = 0` locally --
  the same local result as IBVS with :math:`L^{*+}`, now without knowing the depths. With three
  points (the seed's eq. 37, square :math:`\widehat L`) :math:`C` is invertible and :math:`e_6 = 0`
  is :math:`e = 0`. The condition is not automatic: a large :math:`\gamma` moves the estimates
  within the ball :math:`|\tilde\varphi|^2 \le \gamma|e_6(0)|^2 + |\tilde\varphi(0)|^2` fast enough
  to make :math:`C\widehat L` ill-conditioned in the first second (on ``adaptive-depth``:
  :math:`\gamma = 3` from 1 m, :math:`\gamma = 1` from 4 m), which the steps then report; the
  default :math:`\gamma = 0.3` converges from 0.25-4 m (tests/test_adaptive.py). The printed eq. 39 and 42 have sign slips (their entries disagree with eq. 11);
  the law uses eq. 11, which makes eq. 44 hold exactly.
* :class:`RobustQuaternionLaw` (VI-B, eq. 49-69): normalized coordinates from a constant best
  guess :math:`\hat A` (the controller's camera), :math:`\hat m_i = \hat A^{-1}p_i = \tilde A m_i`,
  :math:`\tilde A = \hat A^{-1}A`; the homography of the :math:`\hat m_i` gives
  :math:`z_i/z_i^*` and the rotation estimate, :math:`\omega_c = -k_\omega\hat q_v` (62),
  :math:`v_c = k_v\hat e`, :math:`\hat e = \frac{z_i}{z_i^*}\hat m_i - \hat m_i^*` (66-67). The text
  proves convergence for :math:`k_v` large enough when
  :math:`\lambda_{min}(\tfrac12(\tilde A + \tilde A^T)) \ge \lambda_0 > 0` (:func:`calibration_margin`).
  With the target's parallel edges (``lines``) the rotation is the text's
  :math:`\hat R = \tilde AR\tilde A^{-1}` from four vanishing points; without, it is read from the
  decomposition of :math:`\widehat H` as if it were Euclidean, which is only approximately
  :math:`\tilde A R\tilde A^{-1}`. The convergence region is measured in notebook 06.

The homography is that of the visible points (:mod:`mpcvs.laws.visible`): with fewer than 4 of them,
or the law's own point i (or, with lines, a point of the lines or of the plane) not visible, the
step is reported ``insufficient_features``, a failure of the homography (degenerate pixels)
``invalid_input``, both with a zero twist and the adaptive estimates held; the image-adaptive law
servoes :math:`e_6 = C_v e_v` with :math:`C_v` the pseudo-inverse of the visible rows of
:math:`L^*_1`, and updates the :math:`\hat\varphi_i` of the visible points only.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Sequence

import numpy as np

from ..camera import PinholeCamera
from ..controller import Command, Observation, ServoTask, Status, require
from ..errors import GeometryError
from ..features.points import depth_interaction_rows, point_interaction_matrix, point_interaction_rows
from ..geometry import unit_quaternion
from ..validation import check_integer, check_number
from ..vision.homography import (decompose_homography, depth_ratios, estimate_homography,
                                 homogeneous_normalized)
from ..vision.vanishing import (line_intersection, projective_depth_ratios, rotation_from_vanishing_points,
                                similar_quaternion)
from .common import DEFAULT_LAW_GAIN
from .through_rig import TwistLaw
from .visible import insufficient, loss_message, lost_points, point_rows

__all__ = ["HomographyAdaptiveLaw", "ImageAdaptiveLaw", "RobustQuaternionLaw", "calibration_margin",
           "translation_blocks"]


def translation_blocks(x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
    r""":math:`(\bar L_v, L_{v\omega})` of eq. 21/25 for the point ``(x, y)``: the rows of
    :math:`(x, y, \ln z)` at :math:`z = 1` are :math:`(-\bar L_v \;\; L_{v\omega})`."""
    rows = point_interaction_rows(x, y, 1.0) + [depth_interaction_rows(x, y, 1.0)]
    m = np.array(rows, dtype=float)
    return -m[:, :3], m[:, 3:]


def calibration_margin(camera: PinholeCamera, guess: PinholeCamera) -> float:
    r""":math:`\lambda_{min}\big(\tfrac12(\tilde A + \tilde A^T)\big)`, :math:`\tilde A = \hat A^{-1}A`
    (eq. 51, 69): the robust law's condition asks it positive."""
    a_tilde = np.linalg.solve(guess.matrix, camera.matrix)
    return float(np.linalg.eigvalsh(0.5 * (a_tilde + a_tilde.T)).min())


class _HomographyLaw(TwistLaw):
    """What the three laws share: the desired image, the homography of each step, the statuses."""

    def __init__(self, name: str | None, default: str):
        self.name = name or default
        self._task: ServoTask | None = None

    def twist_needs(self, task: ServoTask) -> frozenset[str]:
        return frozenset()

    def reset_twist(self, task: ServoTask) -> None:
        require(task.n_points >= 4, "task", task.n_points, "the homography needs at least 4 coplanar points")
        guess = getattr(self, "guess", None)
        if guess is not None:
            task = replace(task, camera=guess)
        self._task = task
        self._desired = np.asarray(task.desired_pixels, float)
        self._m_star = homogeneous_normalized(self._desired, task.camera)
        self._previous: tuple[np.ndarray, np.ndarray] | None = None

    def _homography(self, observation: Observation, decompose: bool, required: Sequence[int] = ()
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray] | Command:
        """``(m (N, 3), alpha (N,), R or None, visible (N,))`` now, NaN in the rows of the points not
        visible (the homography of the visible ones, four at least, with the points ``required``);
        or the command of a step that cannot have it (estimates held)."""
        if self._task is None:
            raise RuntimeError(f"{self.name}: call reset(task) before step()")
        lost = lost_points(observation)
        if lost[list(required)].any():
            return insufficient(6, f"{loss_message(lost)}, among them the law's point(s) {list(required)}; "
                                   "estimates held")
        if (~lost).sum() < 4:
            return insufficient(6, f"{loss_message(lost)}: the homography needs 4 visible points; estimates held")
        visible, camera = ~lost, self._task.camera
        pixels = np.asarray(observation.pixels, float)[visible]
        m, alpha = np.full((lost.size, 3), np.nan), np.full(lost.size, np.nan)
        try:
            fit = estimate_homography(pixels, self._desired[visible], camera)
            m[visible] = homogeneous_normalized(pixels, camera)
            alpha[visible] = depth_ratios(fit.euclidean, m[visible], self._m_star[visible])
            rotation = None
            if decompose:
                dec = decompose_homography(fit.euclidean, m[visible], self._m_star[visible], previous=self._previous)
                self._previous = (dec.rotation, dec.normal)
                rotation = dec.rotation
        except GeometryError as exc:
            return self._invalid(str(exc))
        if not (np.all(np.isfinite(alpha[visible])) and np.all(alpha[visible] > 0)):
            return self._invalid("non-positive depth ratios")
        return m, alpha, rotation, visible

    @staticmethod
    def _invalid(reason: str) -> Command:
        return Command(control=np.zeros(6), status=Status.INVALID_INPUT,
                       message=f"{reason}: zero twist, estimates held")

    @staticmethod
    def _seen(visible: np.ndarray) -> str:
        """The step's message about lost points (empty when every point is visible)."""
        return "" if visible.all() else loss_message(~visible)


class HomographyAdaptiveLaw(_HomographyLaw):
    """Homography-based law with the adaptive estimate of :math:`z_i^*` (seed 003 V-A, module docstring).

    Parameters
    ----------
    point : int
        Index i of the point whose coordinates and depth ratio make :math:`e_v`.
    k_v, k_omega : float
        Diagonal gains :math:`K_v = k_v I`, :math:`K_\\omega = k_\\omega I` (1/s, > 0).
    adaptation : float
        :math:`\\gamma_i` (> 0).
    initial_depth : float
        :math:`\\hat z_i^*(0)` (m).
    """

    def __init__(self, *, point: int = 0, k_v: float = 0.5, k_omega: float = 0.5, adaptation: float = 1.0,
                 initial_depth: float = 1.0, name: str | None = None):
        super().__init__(name, "adaptive-homography")
        self.point = check_integer("point", point, minimum=0)
        self.k_v = check_number("k_v", k_v, positive=True)
        self.k_omega = check_number("k_omega", k_omega, positive=True)
        self.adaptation = check_number("adaptation", adaptation, positive=True)
        self.initial_depth = check_number("initial_depth", initial_depth, minimum=0.0)
        self.depth_estimate = float(initial_depth)
        self.history: list[float] = []

    def reset_twist(self, task: ServoTask) -> None:
        super().reset_twist(task)
        require(self.point < task.n_points, "point", self.point, f"the task has {task.n_points} points")
        self.depth_estimate = float(self.initial_depth)
        self.history = []

    def error(self, m: np.ndarray, alpha: np.ndarray) -> np.ndarray:
        """:math:`e_v` (eq. 18)."""
        i = self.point
        return np.array([m[i, 0] - self._m_star[i, 0], m[i, 1] - self._m_star[i, 1], -math.log(alpha[i])])

    def twist_step(self, observation: Observation) -> Command:
        view = self._homography(observation, decompose=True, required=(self.point,))
        if isinstance(view, Command):
            return view
        m, alpha, rotation, visible = view
        i = self.point
        e_v = self.error(m, alpha)
        _, q_v = unit_quaternion(rotation.T)
        omega = -self.k_omega * q_v
        l_v, l_vw = translation_blocks(m[i, 0], m[i, 1])
        coupling = l_vw @ omega
        v = np.linalg.solve(l_v, self.k_v * e_v + self.depth_estimate * coupling) / alpha[i]
        self.history.append(self.depth_estimate)
        self.depth_estimate += self._task.dt * self.adaptation * float(e_v @ coupling)
        return Command(control=np.concatenate([v, omega]), message=self._seen(visible))

    def settings(self) -> dict[str, Any]:
        return {"law": type(self).__name__, "point": self.point, "k_v": self.k_v, "k_omega": self.k_omega,
                "adaptation": self.adaptation, "initial_depth": self.initial_depth}


class ImageAdaptiveLaw(_HomographyLaw):
    """IBVS with the adaptive parameter vector :math:`\\varphi = (1/z_i^*)`, N points (seed 003 V-B
    extended, module docstring: :math:`\\dot V = -k\\,e_6^Te_6`).

    Parameters
    ----------
    gain : float
        :math:`k` (1/s, > 0): near the goal with the true parameters, :math:`e_6` decays as
        :math:`e^{-kt}`, like IBVS with the same gain.
    adaptation : float
        :math:`\\gamma` (> 0).
    initial_depth : float
        :math:`1/\\hat\\varphi_i(0)` for every point (m, inside ``depth_range``).
    depth_range : (float, float)
        Known bounds :math:`0 < z_{min} < z_{max}` (m) on the desired depths: the estimates are
        projected onto :math:`[1/z_{max}, 1/z_{min}]` after each update, which keeps
        :math:`\\hat\\varphi_i > 0` and does not increase :math:`|\\tilde\\varphi|` when the
        true :math:`\\varphi` lies in the box (the standard projection argument), so :math:`\\dot V \\le
        -k\\,e_6^Te_6` still holds.
    """

    #: above this condition number of :math:`C\\widehat L` the step is reported ``singular_interaction``
    CONDITION_LIMIT = 100.0

    def __init__(self, *, gain: float = DEFAULT_LAW_GAIN, adaptation: float = 0.3, initial_depth: float = 1.0,
                 depth_range: Sequence[float] = (0.05, 20.0), name: str | None = None):
        super().__init__(name, "adaptive-ibvs")
        self.gain = check_number("gain", gain, positive=True)
        self.adaptation = check_number("adaptation", adaptation, positive=True)
        self.initial_depth = check_number("initial_depth", initial_depth, positive=True)
        require(isinstance(depth_range, (tuple, list)) and len(depth_range) == 2, "depth_range", depth_range,
                "must be (nearest, farthest) in m")
        near = check_number("depth_range[0]", depth_range[0], positive=True)
        far = check_number("depth_range[1]", depth_range[1], positive=True)
        require(near < far, "depth_range", depth_range, "the nearest depth must be below the farthest")
        require(near <= self.initial_depth <= far, "initial_depth", initial_depth,
                f"must lie in depth_range {tuple(depth_range)}")
        self.depth_range = (near, far)
        self.parameters = np.zeros(0)
        self.history: list[np.ndarray] = []
        self.reduced_history: list[np.ndarray] = []

    def reset_twist(self, task: ServoTask) -> None:
        super().reset_twist(task)
        self.parameters = np.full(task.n_points, 1.0 / self.initial_depth)
        self.history = []
        self.reduced_history = []
        self._unit_goal = point_interaction_matrix(self._m_star[:, 0], self._m_star[:, 1], np.ones(len(self._m_star)))
        self.combination = np.linalg.pinv(self._unit_goal)   # C = L*_1^+ (6 x 2N)

    def twist_step(self, observation: Observation) -> Command:
        view = self._homography(observation, decompose=False)
        if isinstance(view, Command):
            return view
        m, alpha, _, visible = view
        m, alpha, rows = m[visible], alpha[visible], point_rows(visible)
        error = (m[:, :2] - self._m_star[visible, :2]).reshape(-1)
        unit = point_interaction_matrix(m[:, 0], m[:, 1], np.ones(len(m)))
        l_hat = unit.copy()
        l_hat[:, :3] *= np.repeat(alpha * self.parameters[visible], 2)[:, None]
        # C of the visible rows: C = (L*_1 rows)^+ (the rows of four points or more have rank 6)
        combination = self.combination if visible.all() else np.linalg.pinv(self._unit_goal[rows])
        e_6 = combination @ error
        reduced = combination @ l_hat
        singular_values = np.linalg.svd(reduced, compute_uv=False)
        twist = -self.gain * np.linalg.lstsq(reduced, e_6, rcond=None)[0]
        status, message = Status.OK, self._seen(visible)
        if singular_values[-1] < singular_values[0] / self.CONDITION_LIMIT:
            status = Status.SINGULAR
            message = "; ".join(t for t in (message, (
                f"cond(C L_hat) = {singular_values[0] / max(singular_values[-1], 1e-300):.3g} > "
                f"{self.CONDITION_LIMIT:g}: the convergence condition fails (lower the adaptation)")) if t)
        # phi_hat_i' = gamma alpha_i r_i^T L_v(m_i) v with r = C^T e_6 (the lost points' phi_i held)
        per_row = (unit[:, :3] @ twist[:3]) * (combination.T @ e_6)
        rate = np.zeros(visible.size)
        rate[visible] = self.adaptation * alpha * (per_row[0::2] + per_row[1::2])
        self.history.append(self.parameters)
        self.reduced_history.append(e_6)
        self.parameters = np.clip(self.parameters + self._task.dt * rate, 1.0 / self.depth_range[1],
                                  1.0 / self.depth_range[0])
        return Command(control=twist, interaction=l_hat, status=status, message=message)

    def settings(self) -> dict[str, Any]:
        return {"law": type(self).__name__, "gain": self.gain, "adaptation": self.adaptation,
                "initial_depth": self.initial_depth, "depth_range": list(self.depth_range)}


class RobustQuaternionLaw(_HomographyLaw):
    r"""Quaternion-based law on a best-guess calibration (seed 003 VI-B, module docstring).

    Parameters
    ----------
    point : int
        Index i of the point of :math:`\\hat e`.
    k_v, k_omega : float
        Gains (> 0); the text asks :math:`k_v` large enough.
    guess : PinholeCamera or None
        The best-guess :math:`\hat A`; None uses the controller's camera of the scenario (the true
        one with the scenario's calibration error).
    lines : 4 pairs of segments or None
        With the target's parallel edges (as :class:`~mpcvs.laws.vanishing.AdaptiveVanishingLaw`
        takes them), the rotation is the text's :math:`\hat R = \hat A^{-1}\bar R\hat A = \tilde AR\tilde A^{-1}`
        from four vanishing points and :math:`\alpha_i` the projective depth ratios
        (:mod:`mpcvs.vision.vanishing`), with :math:`\hat q = (q_0, \mu\tilde Aq_v)` (eq. 59); the
        first four points are then the plane. Without, both come from decomposing :math:`\widehat H`.
    """

    def __init__(self, *, point: int = 0, k_v: float = 0.5, k_omega: float = 0.5,
                 guess: PinholeCamera | None = None, lines: Sequence[Sequence[Sequence[int]]] | None = None,
                 name: str | None = None):
        super().__init__(name, "robust-quaternion")
        require(guess is None or isinstance(guess, PinholeCamera), "guess", guess, "must be a PinholeCamera or None")
        self.guess = guess
        self.lines = None if lines is None else [tuple(tuple(int(i) for i in seg) for seg in pair) for pair in lines]
        require(self.lines is None or len(self.lines) == 4, "lines", lines, "must be 4 pairs of segments")
        self.point = check_integer("point", point, minimum=0)
        self.k_v = check_number("k_v", k_v, positive=True)
        self.k_omega = check_number("k_omega", k_omega, positive=True)

    def reset_twist(self, task: ServoTask) -> None:
        super().reset_twist(task)
        require(self.point < task.n_points, "point", self.point, f"the task has {task.n_points} points")
        if self.lines is not None:
            require(self.point < 4, "point", self.point, "with lines, the point must be one of the first four")
            largest = max(i for pair in self.lines for seg in pair for i in seg)
            require(largest < task.n_points, "lines", self.lines, f"name point {largest}; the task has "
                    f"{task.n_points} points")
            self._vp_star = np.array([line_intersection(*(self._desired[j] for j in (a, b, c, d)))
                                      for (a, b), (c, d) in self.lines])
            self._required = sorted({i for pair in self.lines for seg in pair for i in seg} | {0, 1, 2, 3})

    def _vanishing_view(self, observation: Observation) -> tuple[np.ndarray, np.ndarray, np.ndarray] | Command:
        """``(m_hat, alpha, q_hat_v)`` from the vanishing points and the projective homography."""
        pixels = np.asarray(observation.pixels, float)
        lost = lost_points(observation)
        if lost[self._required].any():
            return insufficient(6, f"{loss_message(lost)}, among them points of the lines or of the plane; "
                                   "estimates held")
        try:
            current = [line_intersection(pixels[a], pixels[b], pixels[c], pixels[d]) for (a, b), (c, d) in self.lines]
            rbar = rotation_from_vanishing_points(np.array(current), self._vp_star)
            alpha = projective_depth_ratios(pixels[:4], self._desired[:4], rbar)
        except GeometryError as exc:
            return self._invalid(str(exc))
        a_hat = self._task.camera.matrix
        _, q_v = similar_quaternion(np.linalg.solve(a_hat, rbar) @ a_hat)
        return homogeneous_normalized(pixels[:4], self._task.camera), alpha, q_v

    def twist_step(self, observation: Observation) -> Command:
        if self.lines is not None:
            view = self._vanishing_view(observation)
            if isinstance(view, Command):
                return view
            m_hat, alpha, q_v = view
            message = ""
        else:
            view = self._homography(observation, decompose=True, required=(self.point,))
            if isinstance(view, Command):
                return view
            m_hat, alpha, rotation, visible = view
            _, q_v = unit_quaternion(rotation.T)
            message = self._seen(visible)
        i = self.point
        e_hat = m_hat[i] / alpha[i] - self._m_star[i]
        return Command(control=np.concatenate([self.k_v * e_hat, -self.k_omega * q_v]), message=message)

    def settings(self) -> dict[str, Any]:
        return {"law": type(self).__name__, "point": self.point, "k_v": self.k_v, "k_omega": self.k_omega,
                "guess": None if self.guess is None else list(self.guess.intrinsics), "lines": self.lines}
