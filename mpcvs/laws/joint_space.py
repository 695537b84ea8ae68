r"""The classical law in joint space (seed 002): :math:`\dot q = -\lambda\,\widehat J_s^{+} e + P\,g`.

On any rig (:mod:`mpcvs.rigs`) commanded by its own control :math:`u` (an arm's joint velocities
:math:`\dot q`, a mobile base's :math:`(v, \omega, \dot\varphi)`), the features move as
:math:`\dot s = J_s u` with :math:`J_s = L_s\,J(x)`, :math:`J(x)` the rig's camera Jacobian (for an
arm :math:`{}^cV_e\,{}^eJ_e(q)`); this is how every proportional law serves such a rig
(:meth:`mpcvs.laws.proportional.ProportionalLaw.reset`; the other classical laws map their twist by
:math:`u = J(x)^+\xi`, :mod:`mpcvs.laws.through_rig`). Seed 002 gives the law
:math:`\dot q = -\lambda \widehat J_s^{+} e` for any number n of joints, with :math:`\widehat J_s = \widehat L_s\,{}^cJ(q)` and :math:`\widehat L_s`
one of the three choices of :mod:`mpcvs.laws.proportional` (current, desired, mean). The
pseudo-inverse is computed by QR factorizations, by the rank of :math:`J_s` (k features):

* :math:`k \le \min(n, 6)`: full row rank, :math:`J^T = QR`, :math:`J^+ = Q R^{-T}`;
* :math:`n \le 6 < k` or :math:`n \le k`: full column rank (the planar 2R: 8 x 2),
  :math:`J = QR`, :math:`J^+ = R^{-1}Q^T`;
* :math:`n > 6` and :math:`k > 6` (the Panda: 8 x 7 of rank 6): :math:`J_s = L\,C` with
  :math:`L` (k x 6) of full column rank and :math:`C = {}^cJ` (6 x n) of full row rank, so
  :math:`J_s^+ = C^+ L^+` exactly (the full-rank factorization), each by its own QR.

Redundancy (:math:`n` above the rank of :math:`J_s`): a secondary task :math:`g` projected on the
null space of :math:`\widehat J_s` by :math:`P = I - \widehat J_s^+ \widehat J_s`, which leaves
:math:`\dot e` unchanged to first order (Liégeois 1977; ViSP's ``vpServo::secondaryTask``). Joint
limit avoidance as that task:

* ``"gradient"`` (gradient projection, Liégeois): :math:`g = -\kappa \nabla H`,
  :math:`H(q) = \frac{1}{2n}\sum_i \big((q_i - \bar q_i)/\Delta_i\big)^2`,
  :math:`\bar q_i` the middle of the range and :math:`\Delta_i` its width, so
  :math:`g_i = -\kappa (q_i - \bar q_i) / (n \Delta_i^2)`;
* ``"activated"`` (the idea of ViSP's ``secondaryTaskJointLimitAvoidance``, Marey and Chaumette,
  ICRA 2010: act only near the limits): in a band of relative width :math:`\rho` at each end of a
  joint's range, with activation :math:`a_i \in (0, 1]` rising linearly from the band's inner edge
  to the limit, and when the primary motion :math:`\dot q_{1,i}` points to that limit,
  :math:`g_i = -a_i (1 + \mu)\,\dot q_{1,i} / P_{ii}`. For one active joint :math:`(P g)_i =
  -a_i(1 + \mu)\dot q_{1,i}`: at the limit the joint moves away with :math:`-\mu\,\dot q_{1,i}`.

The result is saturated keeping its direction,
:math:`\dot q / \max(1, \max_i |\dot q_i| / \dot q_i^{max})`, at the plant's speed limits.

Seed 002's stability condition: with the true :math:`J_s` (here: at the current features and
estimated depths) the error decreases when :math:`J_s \widehat J_s^+ > 0` (:math:`k \le n`) or
:math:`\widehat J_s^+ J_s > 0` (:math:`k > n`). Each step reports :math:`\lambda_{min}` of the
symmetric part of that product restricted to the row space of :math:`J_s` (for :math:`k > n`; a
redundant arm's null-space directions neither help nor hurt), in ``Command.stability``.

The step is one compiled CasADi Function (:mod:`mpcvs.compiled`). A rank-deficient
:math:`\widehat J_s` (a singular arm, or a singular :math:`L_s`) is reported as
``singular_interaction`` and answered with the truncated-SVD least-squares command; the rank test
is on singular values, :math:`\sigma_r(\widehat J_s)/\sigma_1(\widehat J_s) \le` ``rcond``
(:math:`10^{-6}` by default; :mod:`mpcvs.laws.rank`); unusable
measurements as ``invalid_input`` with a zero command. With points not visible the law runs on the
rows of the visible ones (:mod:`mpcvs.laws.visible`) while they keep the structural rank
:math:`\min(k, n, 6)`, without the secondary task, and reports ``insufficient_features`` with a zero
command otherwise.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import casadi as ca
import numpy as np

from ..compiled import Backend, compiled
from ..constraints import Constraints
from ..controller import Command, Controller, Observation, ServoTask, Status, require
from ..features.points import INTERACTION_CHOICES, Interaction
from ..features.task import Task, as_task
from ..rigs.base import Rig
from .common import DEFAULT_LAW_GAIN, AdaptiveGain, gain_parameters, gain_value
from .measured import MeasuredTask, qr_pseudo_inverse
from .rank import frobenius_ratio, is_regular
from .visible import insufficient, loss_message, lost_points, row_dependencies, rows_solve

__all__ = ["JointSpaceLaw", "joint_law_function", "secondary_task", "limited_positions", "control_limits",
           "rig_readings", "pseudo_inverse_factors", "stability_matrix", "stability_measure",
           "structural_rank", "SECONDARY_TASKS"]

SECONDARY_TASKS = ("none", "gradient", "activated")
Secondary = Literal["none", "gradient", "activated"]


def _qr_pinv_rows(j: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``(J^+, Q)`` of a full-row-rank ``J`` (``J^T = QR``: Q spans its row space)."""
    q, r = ca.qr(j.T)
    return q @ ca.solve(r.T, ca.SX.eye(r.shape[0])), q


def structural_rank(k: int, n: int) -> int:
    """The rank :math:`r = \\min(k, n, 6)` of a regular :math:`J_s` (k features, n joints).

    Parameters
    ----------
    k : int
        The number of task rows.
    n : int
        The number of controls (joints).

    Returns
    -------
    int
        :math:`\\min(k, n, 6)`.
    """
    return min(k, n, 6)


def pseudo_inverse_factors(l_hat: ca.SX, camera_jacobian: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX | None]:
    r"""``(J_s^+, rank bound, row basis)`` of :math:`J_s = \widehat L\,{}^cJ` by the case of the module docstring.

    In the redundant case (:math:`n > 6`, :math:`k > 6`), :math:`J_s^+ = {}^cJ^{+}\,\widehat L^{+}`
    (the full-rank factorization; Ben-Israel & Greville, *Generalized Inverses*, ch. 1).

    Parameters
    ----------
    l_hat : casadi.SX
        (k, 6) :math:`\widehat L`.
    camera_jacobian : casadi.SX
        (6, n) :math:`{}^cJ`, the rig's camera Jacobian.

    Returns
    -------
    tuple
        :math:`J_s^+` (n x k); the bound :func:`~mpcvs.laws.rank.frobenius_ratio`, a lower bound
        of :math:`\sigma_r/\sigma_1` (:math:`r` = :func:`structural_rank`) that is 0 or NaN when a
        factor is rank-deficient; the row basis (n x r, orthonormal columns spanning the row space
        of :math:`J_s`, which is that of :math:`{}^cJ`) in the redundant case, None otherwise.
    """
    k, n = l_hat.shape[0], camera_jacobian.shape[1]
    j = l_hat @ camera_jacobian
    basis = None
    if k <= min(n, 6) or n <= 6:
        pinv = qr_pseudo_inverse(j)
    else:
        c_pinv, basis = _qr_pinv_rows(camera_jacobian)
        pinv = c_pinv @ qr_pseudo_inverse(l_hat)
    return pinv, frobenius_ratio(j, pinv), basis


def stability_matrix(true_jacobian: ca.SX, pinv: ca.SX, basis: ca.SX | None) -> ca.SX:
    r"""The symmetric matrix whose smallest eigenvalue is seed 002's stability measure (module docstring).

    .. math:: S = \tfrac12 (M + M^T),\qquad M = J_s\widehat J_s^+ \ (k \le n)
              \text{ or } B^T \widehat J_s^+ J_s B \ (k > n)

    Parameters
    ----------
    true_jacobian : casadi.SX
        (k, n) :math:`J_s`, at the current features and estimated depths.
    pinv : casadi.SX
        (n, k) :math:`\widehat J_s^+`, the law's.
    basis : casadi.SX or None
        (n, r) :math:`B`, orthonormal columns spanning the row space of :math:`J_s`, or None for
        none (no restriction).

    Returns
    -------
    casadi.SX
        The symmetric matrix :math:`S`.
    """
    k, n = true_jacobian.shape
    m = true_jacobian @ pinv if k <= n else pinv @ true_jacobian
    if basis is not None:
        m = basis.T @ m @ basis
    return 0.5 * (m + m.T)


def secondary_task(kind: str, q: ca.SX, primary: ca.SX, projector: ca.SX, lower: ca.SX, upper: ca.SX,
                   params: ca.SX) -> ca.SX:
    """The secondary task :math:`g` (module docstring).

    ``"gradient"``: :math:`g_i = -\\kappa (q_i - \\bar q_i) / (n \\Delta_i^2)`; ``"activated"``:
    :math:`g_i = -a_i (1 + \\mu)\\,\\dot q_{1,i} / P_{ii}` where the primary motion points to a limit
    in the band of activation :math:`a_i` (Marey and Chaumette, ICRA 2010).

    Parameters
    ----------
    kind : {"gradient", "activated"}
        The joint-limit avoidance.
    q : casadi.SX
        (n,) the limited joint positions (:func:`limited_positions`).
    primary : casadi.SX
        (n,) :math:`\\dot q_1`, the primary task's command.
    projector : casadi.SX
        (n, n) :math:`P = I - \\widehat J_s^+ \\widehat J_s`.
    lower : casadi.SX
        (n,) the lower joint limits.
    upper : casadi.SX
        (n,) the upper joint limits.
    params : casadi.SX
        (3,) :math:`(\\kappa, \\rho, \\mu)`.

    Returns
    -------
    casadi.SX
        (n,) :math:`g`, to be projected by :math:`P`.
    """
    n = q.shape[0]
    width = upper - lower
    if kind == "gradient":
        middle = 0.5 * (lower + upper)
        return -params[0] * (q - middle) / (n * width ** 2)
    rho, mu = params[1], params[2]
    rows = []
    for i in range(n):
        upper_edge, lower_edge = upper[i] - rho * width[i], lower[i] + rho * width[i]
        band = rho * width[i]
        a_up = ca.fmin(1.0, ca.fmax(0.0, (q[i] - upper_edge) / band))
        a_lo = ca.fmin(1.0, ca.fmax(0.0, (lower_edge - q[i]) / band))
        toward = a_up * (primary[i] > 0) + a_lo * (primary[i] < 0)
        p_ii = projector[i, i]
        rows.append(ca.if_else(p_ii > 1e-6, -toward * (1 + mu) * primary[i] / p_ii, 0.0))
    return ca.vertcat(*rows)


def limited_positions(rig: Rig, q: ca.SX, dof: int) -> ca.SX:
    """The limited joint position (a component of the state ``q``) each control component drives.

    Parameters
    ----------
    rig : Rig
        The rig (:attr:`Rig.joint_range`).
    q : casadi.SX
        The rig's state.
    dof : int
        The size of its control.

    Returns
    -------
    casadi.SX
        (dof,) the positions; 0 for a component that drives none (its limits are then +-1e6).
    """
    limits = rig.joint_range
    joint_of = {} if limits is None else dict(zip(limits.control, limits.state))
    return ca.vertcat(*[q[joint_of[i]] if i in joint_of else ca.SX(0.0) for i in range(dof)])


def control_limits(rig: Rig, n_controls: int) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` of the joint each control component drives.

    Parameters
    ----------
    rig : Rig
        The rig (:attr:`Rig.joint_range`).
    n_controls : int
        The size of its control.

    Returns
    -------
    tuple of numpy.ndarray
        (n_controls,) lower and upper limits, -1e6 and 1e6 where none is finite or a component
        drives no joint (the secondary tasks then leave that component alone).
    """
    lower, upper = np.full(n_controls, -1e6), np.full(n_controls, 1e6)
    limits = rig.joint_range
    if limits is not None:
        control = list(limits.control)
        lower[control] = np.where(np.isfinite(limits.lower), limits.lower, -1e6)
        upper[control] = np.where(np.isfinite(limits.upper), limits.upper, 1e6)
    return lower, upper


def joint_law_function(features: Task, n_points: int, rig: Rig, interaction: Interaction,
                       depth: str, secondary: Secondary) -> ca.Function:
    r"""The step of the joint-space law (module docstring) as one CasADi Function.

    .. math:: \dot q = -\lambda(\|e\|)\,\widehat J_s^{+} e + P\,g, \text{ saturated}

    Parameters
    ----------
    features : Task
        The task servoed.
    n_points : int
        The number of image points N.
    rig : Rig
        The rig; n is the size of its control (the joint velocities of an arm). Its camera
        mounting is the input ``camera_mount`` (:meth:`~mpcvs.rigs.base.Rig.with_mount`).
    interaction : {"current", "desired", "mean"}
        The choice of :math:`\widehat L_s`.
    depth : {"estimated", "desired"}
        The depths of the current matrix.
    secondary : {"none", "gradient", "activated"}
        The secondary task :math:`g` (:func:`secondary_task`), on the joint positions the controls
        drive (:attr:`Rig.joint_range`).

    Returns
    -------
    casadi.Function
        Inputs ``gain (3), bound (n), pixels (2N), depths (N), cMo (4x4), desired_pixels (2N),
        desired_depths (N), cdMo (4x4), intrinsics (5), q (the rig's state), lower (n), upper (n),
        secondary (3), camera_mount (4x4)``; outputs ``qdot`` (n), ``error`` (k), ``jacobian`` (the law's
        :math:`\widehat J_s`, k x n), ``stability`` (:func:`stability_matrix`, with :math:`J_s` at
        the current features and estimated depths) and ``check = (min depth, rank bound,
        finite)``, the rank bound of :func:`~mpcvs.laws.rank.frobenius_ratio`.
    """
    dof = rig.control_space(Constraints(), 1.0).dimension
    n, k = n_points, features.dimension(n_points)
    gain, bound = ca.SX.sym("gain", 3), ca.SX.sym("bound", dof)
    q, lower, upper = ca.SX.sym("q", rig.state_dimension), ca.SX.sym("lower", dof), ca.SX.sym("upper", dof)
    positions = limited_positions(rig, q, dof)
    params, mount = ca.SX.sym("secondary", 3), ca.SX.sym("camera_mount", 4, 4)
    measured = MeasuredTask.of(features, n, interaction, depth)
    error, l_hat = measured.error, measured.l_hat
    c_j = rig.with_mount(mount).camera_jacobian(q)
    j_hat = l_hat @ c_j
    pinv, ratio, basis = pseudo_inverse_factors(l_hat, c_j)
    primary = -gain_value(gain, ca.norm_2(error)) * (pinv @ error)
    qdot = primary
    if secondary != "none":
        projector = ca.SX.eye(dof) - pinv @ j_hat
        qdot = primary + projector @ secondary_task(secondary, positions, primary, projector, lower, upper, params)
    qdot = qdot / ca.fmax(1.0, ca.mmax(ca.fabs(qdot) / bound))
    check = ca.vertcat(measured.min_depth, ratio, ca.sum1(error) + ca.sum1(qdot))
    stability = stability_matrix(features.interaction(measured.view, measured.goal) @ c_j, pinv, basis)
    return ca.Function(
        f"joint_law_{interaction}_{depth}_{secondary}_{n}_{k}_{dof}",
        [gain, bound, *measured.inputs, q, lower, upper, params, mount], [qdot, error, j_hat, stability, check],
        ["gain", "bound", *MeasuredTask.NAMES, "q", "lower", "upper", "secondary", "camera_mount"],
        ["qdot", "error", "jacobian", "stability", "check"])


def rig_readings(rig: Rig) -> frozenset[str]:
    """What a law through :math:`J(x)` reads of the rig's state (:data:`~mpcvs.controller.NEEDS`).

    Parameters
    ----------
    rig : Rig
        The rig.

    Returns
    -------
    frozenset of str
        ``{"joints"}``, or the odometry ``{"wMc"}`` of a rig without joints.
    """
    return frozenset({"joints"} if rig.n_joints else {"wMc"})


def stability_measure(matrix: np.ndarray) -> float:
    """The smallest eigenvalue of the :func:`stability_matrix`.

    Parameters
    ----------
    matrix : numpy.ndarray
        The symmetric matrix.

    Returns
    -------
    float
        Its smallest eigenvalue (> 0: the error decreases); NaN when it is empty or not finite.
    """
    if matrix.size == 0 or not np.isfinite(matrix).all():
        return math.nan
    return float(np.linalg.eigvalsh(matrix)[0])


class JointSpaceLaw(Controller):
    """The joint-space law of seed 002 for an arm (module docstring).

    Parameters
    ----------
    features : Task, FeatureSet, str, list of them, or None
        What to servo; None servoes the scenario's task.
    interaction : {"current", "desired", "mean"}
        :math:`\\widehat L_s`.
    depth : {"estimated", "desired"}
        Depths in the current interaction matrix.
    gain : float or AdaptiveGain
        :math:`\\lambda` (> 0).
    secondary : {"none", "gradient", "activated"}
        Joint-limit avoidance in the null space of :math:`\\widehat J_s`.
    secondary_gain : float
        :math:`\\kappa` of the gradient projection (rad^2/s).
    band : float
        :math:`\\rho`, relative width of the activation band of ``"activated"`` (0 < rho < 0.5).
    overshoot : float
        :math:`\\mu` of ``"activated"`` (>= 0).
    saturate : bool
        Saturate the command at the plant's joint speed limits, keeping its direction.
    report_stability : bool
        Report seed 002's stability measure at every step (a symmetric eigenvalue problem of at
        most 6 x 6 in NumPy, about 15 us).
    rcond : float
        :math:`\\widehat J_s` counts as rank-deficient when :math:`\\sigma_r/\\sigma_1 \\le` ``rcond``,
        :math:`r` = :func:`structural_rank` (:mod:`mpcvs.laws.rank`).
    backend : {"auto", "c", "casadi"}
        Evaluation of the step Function (:class:`~mpcvs.compiled.CompiledFunction`).
    name : str or None
        Name in tables and figures (default ``"joint-<interaction>[-<secondary>]"``).
    """

    def __init__(self, *, features: Any = None, interaction: Interaction = "current", depth: str = "estimated",
                 gain: float | AdaptiveGain = DEFAULT_LAW_GAIN, secondary: Secondary = "none", secondary_gain: float = 1.0,
                 band: float = 0.1, overshoot: float = 0.5, saturate: bool = True,
                 report_stability: bool = True, rcond: float = 1e-6, backend: Backend = "auto",
                 name: str | None = None):
        require(interaction in INTERACTION_CHOICES, "interaction", interaction, f"must be one of {INTERACTION_CHOICES}")
        require(depth in ("estimated", "desired"), "depth", depth, "must be 'estimated' or 'desired'")
        require(secondary in SECONDARY_TASKS, "secondary", secondary, f"must be one of {SECONDARY_TASKS}")
        for label, value, low in (("secondary_gain", secondary_gain, 0.0), ("overshoot", overshoot, 0.0)):
            require(isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                    and value >= low, label, value, "must be a finite number >= 0")
        require(isinstance(band, (int, float)) and 0 < band < 0.5, "band", band, "must be in (0, 0.5)")
        require(isinstance(saturate, bool), "saturate", saturate, "must be true or false")
        require(isinstance(report_stability, bool), "report_stability", report_stability, "must be true or false")
        require(isinstance(rcond, float) and 0 < rcond < 1, "rcond", rcond, "must be a number in (0, 1)")
        require(backend in ("auto", "c", "casadi"), "backend", backend, "must be 'auto', 'c' or 'casadi'")
        self.gain_vector = gain_parameters(gain)
        self.gain = gain
        self.features = as_task(features)
        self.interaction, self.depth, self.secondary = interaction, depth, secondary
        self.secondary_params = np.array([float(secondary_gain), float(band), float(overshoot)])
        self.saturate, self.report_stability = saturate, report_stability
        self.rcond, self.backend = rcond, backend
        self.name = name or f"joint-{interaction}" + ("" if secondary == "none" else f"-{secondary}")
        self._function = None

    def needs(self, task: ServoTask) -> frozenset[str]:
        return self.task_features(task).needs | rig_readings(task.rig)

    def reset(self, task: ServoTask) -> None:
        rig: Rig = task.rig
        self._rig = rig
        features = self.task_features(task)
        # keyed by the rig's structure at the identity mounting: a new target placement or camera
        # mounting builds nothing (Rig.structure, Rig.with_mount)
        f = self._function = compiled(joint_law_function, features, task.n_points,
                                      rig.structure()[0].with_mount(np.eye(4)), self.interaction,
                                      self.depth, self.secondary, backend=self.backend)
        f.input("gain")[:] = self.gain_vector
        f.input("bound")[:] = task.control.bound if self.saturate else np.inf
        f.set("desired_pixels", np.asarray(task.desired_pixels, float).reshape(-1))
        f.input("desired_depths")[:] = task.desired_depths
        f.set("cdMo", task.cdMo)
        f.input("intrinsics")[:] = task.camera.intrinsics
        f.input("lower")[:], f.input("upper")[:] = control_limits(rig, task.control.dimension)
        f.input("secondary")[:] = self.secondary_params
        f.set("camera_mount", rig.mount())
        self._pixels, self._depths, self._cMo, self._q = (f.input(k) for k in ("pixels", "depths", "cMo", "q"))
        self._moments, self._reads_moments = f.input("moments"), "moments" in self.task_features(task).needs
        self._moments[:] = np.nan  # not measured: the features fall back to the pose estimate
        self._qdot, self._error, self._check = f.output("qdot"), f.output("error"), f.output("check")
        self._jacobian = f.output_matrix("jacobian")
        self._rank = structural_rank(features.dimension(task.n_points), task.control.dimension)
        self._check_depth = "depth" in features.needs and self.interaction != "desired"
        self._check_pose = "pose" in features.needs
        self._bound = task.control.bound if self.saturate else np.full(task.control.dimension, np.inf)
        self._desired_pixels = np.asarray(task.desired_pixels, float).reshape(-1, 2)
        self._desired_depths = np.asarray(task.desired_depths, float)
        self._cMo[:] = task.cdMo.ravel(order="F")
        self._q[:] = 0.0  # the rows' dependencies on the points do not depend on the state

        def evaluate(pixels: np.ndarray, depths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            self._pixels[:], self._depths[:] = pixels.reshape(-1), depths
            f.evaluate()
            return self._error, f.output_matrix("jacobian")

        self._rows_of_point = row_dependencies(evaluate, self._desired_pixels, self._desired_depths)

    def step(self, observation: Observation) -> Command:
        f = self._function
        if f is None:
            raise RuntimeError(f"{self.name}: call reset(task) before step()")
        dof = self._bound.size
        rig = self._rig
        if rig.n_joints and (observation.joints is None or not np.isfinite(observation.joints).all()):
            return Command(control=np.zeros(dof), status=Status.INVALID_INPUT, message="no joint measurement; zero command")
        lost = lost_points(observation)
        pixels, depths = np.asarray(observation.pixels, float), np.asarray(observation.depths, float)
        if lost.any():  # the goal's pixels and depths in the lost points' rows, which are left out
            pixels, depths = pixels.copy(), depths.copy()
            pixels[lost], depths[lost] = self._desired_pixels[lost], self._desired_depths[lost]
        self._pixels[:] = pixels.reshape(-1)
        self._depths[:] = depths
        self._q[:] = rig.measured_state(observation.wMc, observation.joints)
        if self._check_pose:
            self._cMo[:] = observation.cMo.ravel(order="F")
        if self._reads_moments and observation.moments is not None:
            self._moments[:] = observation.moments.reshape(-1)
        f.evaluate()
        if lost.any():
            return self._visible_rows_command(lost, depths)
        min_depth, ratio, finite = self._check.tolist()
        if self._check_depth and not min_depth > 0.0:
            return Command(control=np.zeros(dof), status=Status.INVALID_INPUT,
                           message=f"a point is estimated at depth {min_depth:.3g}; zero command")
        if not np.isfinite(self._error).all():
            return Command(control=np.zeros(dof), status=Status.INVALID_INPUT,
                           message="non-finite features (a point not visible, or an unusable pose); zero command")
        if not (math.isfinite(finite) and is_regular(ratio, self._jacobian, self._rank, self.rcond)):
            return self._least_squares_command()
        stability = stability_measure(f.output_matrix("stability")) if self.report_stability else math.nan
        return Command(control=self._qdot.copy(), stability=stability)

    def _visible_rows_command(self, lost: np.ndarray, depths: np.ndarray) -> Command:
        r"""The law on the rows of the visible points (:mod:`mpcvs.laws.visible`):
        :math:`u = -\lambda\,(\widehat J_s)_v^{+} e_v` by the truncated SVD, saturated, while the
        rows have the structural rank :math:`\min(k, n, 6)` of the whole task (without the
        secondary task); ``insufficient_features`` with a zero command otherwise."""
        dof = self._bound.size
        jacobian, error = self._function.output_matrix("jacobian"), self._error
        rows = ~self._rows_of_point[lost].any(axis=0) & np.isfinite(error) & np.isfinite(jacobian).all(axis=1)
        seen = loss_message(lost, int(rows.sum()), rows.size)
        if self._check_depth and not (np.isfinite(depths[~lost]).all() and (depths[~lost] > 0).all()):
            return Command(control=np.zeros(dof), status=Status.INVALID_INPUT,
                           message=f"{seen}; a visible point has no finite depth > 0: zero command")
        direction, rank = rows_solve(jacobian[rows], error[rows], self.rcond)
        if rank < self._rank:
            return insufficient(dof, f"{seen}: rank {rank} < {self._rank}")
        qdot = -float(gain_value(self.gain_vector, float(np.linalg.norm(error[rows])))) * direction
        qdot = qdot / max(1.0, float(np.max(np.abs(qdot) / self._bound)))
        return Command(control=qdot, message=seen)

    @property
    def last_error(self) -> np.ndarray:
        """The task error :math:`e` of the last step (a copy)."""
        return np.array(self._error, dtype=float)

    def _least_squares_command(self) -> Command:
        """Truncated-SVD least-squares command for a rank-deficient :math:`\\widehat J_s`."""
        jacobian = self._function.output_matrix("jacobian").copy()
        dof = jacobian.shape[1]
        if not np.isfinite(jacobian).all():
            return Command(control=np.zeros(dof), status=Status.INVALID_INPUT,
                           message="rank-deficient feature Jacobian with non-finite entries; zero command")
        error = self._error
        qdot = -float(gain_value(self.gain_vector, float(np.linalg.norm(error)))) * \
            (np.linalg.pinv(jacobian, rcond=self.rcond) @ error)
        qdot = qdot / max(1.0, float(np.max(np.abs(qdot) / self._bound)))
        return Command(control=qdot, status=Status.SINGULAR,
                       message="rank-deficient feature Jacobian J_s (a singular arm or interaction matrix); "
                               "truncated-SVD least-squares command")

    def settings(self) -> dict[str, Any]:
        gain = self.gain if not isinstance(self.gain, AdaptiveGain) else vars(self.gain)
        return {"law": "JointSpaceLaw", "gain": gain, "interaction": self.interaction, "depth": self.depth,
                "secondary": self.secondary, "secondary_gain": self.secondary_params[0],
                "band": self.secondary_params[1], "overshoot": self.secondary_params[2],
                "saturate": self.saturate, "rcond": self.rcond, "backend": self.backend,
                "features": None if self.features is None else self.features.settings()}
