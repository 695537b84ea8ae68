r"""The proportional law on any feature task: :math:`\xi = -\lambda\,\widehat L^{+} e` (seeds 000-004).

For a task (:class:`~mpcvs.features.task.Task`) with error :math:`e = s \ominus s^*` and
interaction matrix :math:`L_s`, :math:`\widehat L` is one of the three choices of seed 002:

* ``"current"``: :math:`L_s` at the current view (measured pixels, estimated depths and pose; with
  ``depth="desired"`` the desired depths stand in for the current ones);
* ``"desired"``: :math:`L_s` at the goal, constant;
* ``"mean"``: :math:`\tfrac12 (L_s + L_{s^*})` (Malis),

inverted by the Moore-Penrose pseudo-inverse (``"pinv"``, through a QR factorization of
:math:`\widehat L` when it has 6 rows or more, of :math:`\widehat L^T` -- the minimum-norm twist --
when it has fewer), the exact
inverse when :math:`\widehat L` is square (``"inverse"``) or the transpose (``"transpose"``). The
step is one CasADi Function built from the task's expressions and compiled to C once per structure
(:mod:`mpcvs.compiled`); its inputs are written by name into preallocated buffers, so a step makes
no Python-to-CasADi call. A rank-deficient :math:`\widehat L` is reported as
``singular_interaction`` and answered with the minimum-norm least-squares twist of a truncated SVD;
a structural rank below :math:`\min(k, 6)` that the task declares (the ellipse of a sphere,
:meth:`~mpcvs.features.base.FeatureSet.independent_rows`) is not a singularity: the compiled step
inverts :math:`\widehat L` at that rank (:func:`known_rank_solve`) and reports ``ok``;
a point estimated at :math:`\hat Z \le 0` or an unusable pose estimate is reported as
``invalid_input`` with a zero twist. With points not visible the law servoes on the rows that do
not read them (:mod:`mpcvs.laws.visible`), reported ``insufficient_features`` with the minimum-norm
twist when those rows have rank below 6 (a zero twist when none is left).

On a rig commanded by its own control the pseudo-inverse law without smooth start is seed 002's
joint-space law, :math:`u = -\lambda(\widehat L J(x))^+ e` (:mod:`mpcvs.laws.joint_space`); its
other forms map their twist by :math:`u = J(x)^+\xi` (:mod:`mpcvs.laws.through_rig`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Literal

import casadi as ca
import numpy as np

from ..compiled import Backend, compiled
from ..controller import Command, Observation, ServoTask, Status, require
from ..features.base import FeatureSet
from ..features.points import INTERACTION_CHOICES, Interaction
from ..features.task import Task, as_task
from .common import DEFAULT_LAW_GAIN, AdaptiveGain, LawOptions, proportional_twist
from .measured import MeasuredTask, qr_pseudo_inverse
from .rank import frobenius_ratio, is_regular
from .through_rig import TwistLaw
from .visible import insufficient, loss_message, lost_points, row_dependencies, rows_solve

__all__ = ["ProportionalLaw", "law_step_function", "known_rank_solve", "declared_rank", "INVERSION_CHOICES",
           "DEPTH_CHOICES"]

Inversion = Literal["pinv", "inverse", "transpose"]
INVERSION_CHOICES = ("pinv", "inverse", "transpose")
DEPTH_CHOICES = ("estimated", "desired")


def law_step_function(features: Task, n_points: int, interaction: Interaction, inversion: Inversion,
                      depth: str) -> ca.Function:
    r"""The step of the law (module docstring) for this task, as a CasADi Function.

    .. math:: \xi = -\lambda(\|e\|)\, \widehat L^{+}\big(e - e(0)\,e^{-\mu t}\big), \text{ saturated}

    (:func:`~mpcvs.laws.common.proportional_twist`).

    Parameters
    ----------
    features : Task
        The task servoed.
    n_points : int
        The number of image points N.
    interaction : {"current", "desired", "mean"}
        The choice of :math:`\widehat L`.
    inversion : {"pinv", "inverse", "transpose"}
        How :math:`\widehat L` is inverted.
    depth : {"estimated", "desired"}
        The depths of the current matrix.

    Returns
    -------
    casadi.Function
        Inputs ``gain (3), bound (6), e0 (k), decay, pixels (2N), depths (N), cMo (4x4),
        desired_pixels (2N), desired_depths (N), cdMo (4x4), intrinsics (5)``; outputs ``twist,
        error, interaction`` and ``check = (min depth, rank bound, finite)``: the smallest depth
        in the current :math:`\widehat L`, the lower bound
        :func:`~mpcvs.laws.rank.frobenius_ratio` of :math:`\sigma_r/\sigma_1` (0 or NaN for a
        rank-deficient :math:`\widehat L`), and a sum of the error and the twist (NaN or infinite
        when either is), so a step tests three numbers.
    """
    n, k = n_points, features.dimension(n_points)
    gain, bound = ca.SX.sym("gain", 3), ca.SX.sym("bound", 6)
    e0, decay = ca.SX.sym("e0", k), ca.SX.sym("decay")
    measured = MeasuredTask.of(features, n, interaction, depth)
    error, l_hat = measured.error, measured.l_hat
    smoothed = error - e0 * decay
    combine = features.independent_rows(n) if interaction != "mean" else None
    if inversion == "transpose":
        direction = l_hat.T @ smoothed
        ratio = ca.SX(1.0)
    elif combine is not None and combine.shape[0] < min(k, 6):
        direction, ratio = known_rank_solve(l_hat, combine, smoothed)
    else:
        pinv = qr_pseudo_inverse(l_hat)
        direction = (pinv @ smoothed) if inversion == "pinv" else ca.solve(l_hat, smoothed)
        ratio = frobenius_ratio(l_hat, pinv)
    twist = proportional_twist(direction, ca.norm_2(error), gain, bound)
    check = ca.vertcat(measured.min_depth, ratio, ca.sum1(error) + ca.sum1(twist))
    return ca.Function(
        f"law_{interaction}_{inversion}_{depth}_{n}_{k}", [gain, bound, e0, decay, *measured.inputs],
        [twist, error, l_hat, check], ["gain", "bound", "e0", "decay", *MeasuredTask.NAMES],
        ["twist", "error", "interaction", "check"])


def declared_rank(features: Task, n_points: int, interaction: str) -> int:
    r"""The rank of a regular :math:`\widehat L` of this task.

    Parameters
    ----------
    features : Task
        The task.
    n_points : int
        The number of image points.
    interaction : {"current", "desired", "mean"}
        The choice of :math:`\widehat L` (the mean of two matrices has no declared rank).

    Returns
    -------
    int
        The number of its independent rows
        (:meth:`~mpcvs.features.base.FeatureSet.independent_rows`) when fewer than
        :math:`\min(k, 6)`, else :math:`\min(k, 6)`.
    """
    k = features.dimension(n_points)
    combine = features.independent_rows(n_points) if interaction != "mean" else None
    if combine is not None and combine.shape[0] < min(k, 6):
        return int(combine.shape[0])
    return min(k, 6)


def known_rank_solve(l_hat: ca.SX, combine: np.ndarray, e: ca.SX) -> tuple[ca.SX, ca.SX]:
    r""":math:`\widehat L^{+} e` of a matrix of known rank :math:`r` (module docstring), and the
    rank ratio of the step's ``check``.

    With :math:`G = C \widehat L` (r x 6, full row rank: ``combine`` is :math:`C`, from
    :meth:`~mpcvs.features.base.FeatureSet.independent_rows`) and :math:`F = \widehat L G^{+}`
    (k x r, full column rank), :math:`\widehat L = F G` is a full-rank factorization, so
    :math:`\widehat L^{+} = G^{+} F^{+}` (Ben-Israel & Greville, *Generalized Inverses*, ch. 1).
    Through :math:`G^T = Q_G R_G` and :math:`F = Q_F R_F`:
    :math:`\widehat L^{+} e = Q_G R_G^{-T} R_F^{-1} Q_F^T e`. The ratio is the bound
    :func:`~mpcvs.laws.rank.frobenius_ratio` of :math:`\sigma_r/\sigma_1` (small at a further rank
    loss), and 0 when
    :math:`\lVert \widehat L - F G\rVert_F > 10^{-6} \lVert \widehat L\rVert_F` (the rank is not
    the declared one): then the law falls back to the truncated SVD and reports it.

    Parameters
    ----------
    l_hat : casadi.SX
        (k, 6) :math:`\widehat L`.
    combine : numpy.ndarray
        (r, k) :math:`C`, the combination of independent rows.
    e : casadi.SX
        (k,) the error :math:`e`.

    Returns
    -------
    tuple of casadi.SX
        :math:`\widehat L^{+} e` (6,) and the rank ratio (0 when the rank is not :math:`r`).
    """
    qg, rg = ca.qr((ca.DM(combine) @ l_hat).T)
    f = ca.solve(rg, (l_hat @ qg).T).T
    qf, rf = ca.qr(f)
    pinv = qg @ ca.solve(rg.T, ca.solve(rf, qf.T))
    direction = pinv @ e
    ratio = frobenius_ratio(l_hat, pinv)
    mismatch = ca.norm_fro(l_hat - f @ rg.T @ qg.T) > 1e-6 * ca.norm_fro(l_hat)
    return direction, ca.if_else(mismatch, 0.0, ratio)


def _same_structure(built: tuple[Any, ...], wanted: tuple[Any, ...]) -> bool:
    """Whether a step built for ``built`` = (task, n, interaction, inversion, depth, backend)
    serves ``wanted``: the same task object and equal settings."""
    return len(built) == len(wanted) and built[0] is wanted[0] and built[1:] == wanted[1:]


class ProportionalLaw(TwistLaw):
    """The proportional law on a feature task (module docstring).

    Parameters
    ----------
    features : Task, FeatureSet, str, list of them, or None
        What to servo; None servoes the scenario's task (image points unless it names others).
    interaction : {"current", "desired", "mean"}
        Which interaction matrix to use.
    inversion : {"pinv", "inverse", "transpose"}
        How to invert it; ``"inverse"`` needs a square :math:`\\widehat L`.
    depth : {"estimated", "desired"}
        Depths in the current interaction matrix: the observation's estimates, or the desired
        depths used as a constant approximation.
    gain : float or AdaptiveGain
        :math:`\\lambda` (> 0).
    max_linear, max_angular : float
        Per-component saturation of the twist (m/s, rad/s), keeping its direction.
    smooth_start : float or None
        :math:`\\mu` (1/s): use :math:`e - e(0)e^{-\\mu t}` so the twist starts from zero.
    rcond : float
        :math:`\\widehat L` is treated as rank-deficient when :math:`\\sigma_r/\\sigma_1 \\le`
        ``rcond``, :math:`r` its :func:`declared_rank` (:mod:`mpcvs.laws.rank`).
    backend : {"auto", "c", "casadi"}
        Evaluation of the step Function (:class:`~mpcvs.compiled.CompiledFunction`).
    name : str or None
        Name in tables and figures.
    """

    def __init__(self, *, features: Task | FeatureSet | str | list | None = None,
                 interaction: Interaction = "current", inversion: Inversion = "pinv",
                 depth: str = "estimated", gain: float | AdaptiveGain = DEFAULT_LAW_GAIN,
                 max_linear: float = math.inf, max_angular: float = math.inf,
                 smooth_start: float | None = None, rcond: float = 1e-6,
                 backend: Backend = "auto", name: str | None = None):
        require(interaction in INTERACTION_CHOICES, "interaction", interaction, f"must be one of {INTERACTION_CHOICES}")
        require(inversion in INVERSION_CHOICES, "inversion", inversion, f"must be one of {INVERSION_CHOICES}")
        require(depth in DEPTH_CHOICES, "depth", depth, f"must be one of {DEPTH_CHOICES}")
        require(isinstance(rcond, float) and 0 < rcond < 1, "rcond", rcond, "must be a number in (0, 1)")
        require(backend in ("auto", "c", "casadi"), "backend", backend, "must be 'auto', 'c' or 'casadi'")
        self.features = as_task(features)
        self.options = LawOptions(gain=gain, max_linear=max_linear, max_angular=max_angular,
                                  smooth_start=smooth_start)
        self.interaction = interaction
        self.inversion = inversion
        self.depth = depth
        self.rcond = rcond
        self.backend = backend
        self.name = name or f"law-{interaction}"
        self._function = None
        self._structure: tuple[Any, ...] = ()
        self._through: Controller | None = None
        self._needs_e0 = False

    def _joint_space(self, rig: Any) -> bool:
        r"""True when the law serves ``rig`` as seed 002's joint-space law, :math:`u = -\lambda
        (\widehat L\,J(x))^+ e` (:class:`~mpcvs.laws.joint_space.JointSpaceLaw`): a rig with its own
        control, the pseudo-inverse law without smooth start. Other forms map their twist through
        :math:`J(x)^+` (:class:`~mpcvs.laws.through_rig.TwistLaw`)."""
        return not rig.twist_control and self.inversion == "pinv" and self.options.smooth_start is None

    def twist_needs(self, task: ServoTask) -> frozenset[str]:
        return self.task_features(task).needs

    def needs(self, task: ServoTask) -> frozenset[str]:
        if not self._joint_space(task.rig):
            return super().needs(task)
        from .joint_space import JointSpaceLaw  # the joint-space law reads the rig's state

        return JointSpaceLaw(features=self.features).needs(task)

    def reset(self, task: ServoTask) -> None:
        self.check_rig(task)
        self._through = None
        self.control_size = task.control.dimension
        if not self._joint_space(task.rig):
            super().reset(task)
            return
        from .joint_space import JointSpaceLaw

        self._mapping = None
        self._through = JointSpaceLaw(features=self.task_features(task), interaction=self.interaction,
                                      depth=self.depth, gain=self.options.gain, rcond=self.rcond,
                                      backend=self.backend, report_stability=False, name=self.name)
        self._through.reset(task)

    def step(self, observation: Observation) -> Command:
        if self._through is not None:
            return self._through.step(observation)
        return super().step(observation)

    def reset_twist(self, task: ServoTask) -> None:
        features = self.task_features(task)
        k = features.dimension(task.n_points)
        require(self.inversion != "inverse" or k == 6, "inversion", self.inversion,
                f"'inverse' needs a square L (6 rows), the task has {k}")
        structure = (features, task.n_points, self.interaction, self.inversion, self.depth, self.backend)
        if self._function is None or not _same_structure(self._structure, structure):
            # the step of this structure; a reset on the same task object (the samples of a sweep
            # share theirs) keeps its function and rewrites every input below
            self._function = compiled(law_step_function, *structure[:5], backend=self.backend)
            self._structure = structure
        f = self._function
        f.input("gain")[:] = self.options.gain_vector
        f.input("bound")[:] = self.options.bound
        f.input("e0")[:] = 0.0
        f.set("desired_pixels", np.asarray(task.desired_pixels, float).reshape(-1))
        f.input("desired_depths")[:] = task.desired_depths
        f.set("cdMo", task.cdMo)
        f.input("intrinsics")[:] = task.camera.intrinsics
        self._pixels, self._depths, self._cMo = f.input("pixels"), f.input("depths"), f.input_matrix("cMo")
        self._pixel_rows = self._pixels.reshape(-1, 2)  # (N, 2) view: the pixels' row-major layout
        self._decay, self._e0 = f.input("decay"), f.input("e0")
        self._twist, self._error, self._check = f.output("twist"), f.output("error"), f.output("check")
        self._interaction = f.output_matrix("interaction")
        self._rank = 0 if self.inversion == "transpose" else declared_rank(features, task.n_points, self.interaction)
        self._check_depth = "depth" in features.needs and self.interaction != "desired"
        self._check_pose = "pose" in features.needs
        self._moments, self._reads_moments = f.input("moments"), "moments" in features.needs
        self._moments[:] = np.nan  # not measured: the features fall back to the pose estimate
        self._needs_e0 = self.options.smooth_start is not None
        self._desired_pixels = np.asarray(task.desired_pixels, float).reshape(-1, 2)
        self._desired_depths = np.asarray(task.desired_depths, float)
        self._rows_of_point = self._row_dependencies(task)

    def _row_dependencies(self, task: ServoTask) -> np.ndarray:
        """(N, k) bool: the task rows that read point i (:func:`~mpcvs.laws.visible.row_dependencies`)."""
        f = self._function
        self._cMo[:] = task.cdMo

        def evaluate(pixels: np.ndarray, depths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            self._pixels[:], self._depths[:] = pixels.reshape(-1), depths
            self._decay[0] = 0.0
            f.evaluate()
            return self._error, self._interaction

        return row_dependencies(evaluate, self._desired_pixels, self._desired_depths)

    def _evaluate(self, observation: Observation) -> None:
        f = self._function
        if f is None:
            raise RuntimeError(f"{self.name}: call reset(task) before step()")
        self._pixel_rows[:] = observation.pixels
        self._depths[:] = observation.depths
        if self._check_pose:
            self._cMo[:] = observation.cMo
        if self._reads_moments and observation.moments is not None:
            self._moments[:] = observation.moments.reshape(-1)
        if self._needs_e0:
            self._decay[0] = 0.0
            f.evaluate()
            self._e0[:] = self._error
            self._needs_e0 = False
        self._decay[0] = self.options.decay(observation.time)
        f.evaluate()

    def twist_step(self, observation: Observation) -> Command:
        if not all(np.asarray(observation.visible, bool).tolist()):  # a lost point (lost_points), without a reduction
            return self._visible_rows_command(observation)
        self._evaluate(observation)
        min_depth, ratio, finite = self._check.tolist()
        if self._check_depth and not min_depth > 0.0:
            return Command(control=np.zeros(6), status=Status.INVALID_INPUT,
                           message=f"a point is estimated at depth {min_depth:.3g} (not a finite depth > 0); "
                                   "zero twist")
        if not math.isfinite(finite) and not np.isfinite(self._error).all():
            return Command(control=np.zeros(6), status=Status.INVALID_INPUT,
                           message="non-finite features (a point not visible, or an unusable pose estimate); "
                                   "zero twist")
        if not (math.isfinite(finite) and is_regular(ratio, self._interaction, self._rank, self.rcond)):
            return self._least_squares_command(Status.SINGULAR, "rank-deficient interaction matrix")
        return Command(control=self._twist.copy(), interaction=self._interaction.copy())

    def _visible_rows_command(self, observation: Observation) -> Command:
        r"""The law on the rows of the visible points (a point not visible: its rows, and those of
        features computed from it, are left out; :meth:`_row_dependencies`): the pseudo-inverse
        (or transpose) of the visible rows' :math:`\widehat L`, reported ``insufficient_features``
        when they do not determine the twist (rank < 6: the minimum-norm twist)."""
        lost = lost_points(observation)
        pixels, depths = observation.pixels.copy(), np.array(observation.depths, dtype=float)
        pixels[lost], depths[lost] = self._desired_pixels[lost], self._desired_depths[lost]
        self._evaluate(replace(observation, pixels=pixels, depths=depths))
        interaction, error = self._interaction.copy(), self._error - self._e0 * self._decay[0]
        rows = ~self._rows_of_point[lost].any(axis=0) & np.isfinite(error) & np.isfinite(interaction).all(axis=1)
        seen = loss_message(lost, int(rows.sum()), rows.size)
        if self._check_depth and not (np.isfinite(depths[~lost]).all() and (depths[~lost] > 0).all()):
            return Command(control=np.zeros(6), status=Status.INVALID_INPUT,
                           message=f"{seen}; a visible point has no finite depth > 0: zero twist")
        if not rows.any():
            return insufficient(6, seen)
        l_rows, e_rows = interaction[rows], error[rows]
        if self.inversion == "transpose":
            direction, rank = l_rows.T @ e_rows, int(np.linalg.matrix_rank(l_rows, tol=None))
        else:
            direction, rank = rows_solve(l_rows, e_rows, self.rcond)
        twist = proportional_twist(direction, float(np.linalg.norm(e_rows)), self.options.gain_vector,
                                   self.options.bound)
        enough = rank >= 6
        return Command(control=np.asarray(twist, dtype=float), interaction=l_rows,
                       status=Status.OK if enough else Status.INSUFFICIENT_FEATURES,
                       message=seen if enough else f"{seen}: rank {rank} < 6, minimum-norm twist")

    @property
    def step_function(self) -> Any:
        """The compiled step in use: the law's own, or the joint-space law's on a rig with its own
        control (both take the task's inputs by the names of :class:`MeasuredTask`)."""
        return self._function if self._through is None else self._through._function

    @property
    def last_error(self) -> np.ndarray:
        """The task error :math:`e` of the last step (a copy; the step's buffer is reused)."""
        source = self._error if self._through is None else self._through.last_error
        return np.array(source, dtype=float)

    def _least_squares_command(self, status: str, message: str) -> Command:
        """Minimum-norm twist by a truncated SVD pseudo-inverse, for a rank-deficient L_hat."""
        interaction = self._interaction.copy()
        error = self._error - self._e0 * self._decay[0]
        if not (np.isfinite(interaction).all() and np.isfinite(error).all()):
            return Command(control=np.zeros(6), status=Status.INVALID_INPUT,
                           message=f"{message}; non-finite interaction matrix, zero twist")
        direction = np.linalg.pinv(interaction, rcond=self.rcond) @ error
        twist = proportional_twist(direction, float(np.linalg.norm(self._error)),
                                   self.options.gain_vector, self.options.bound)
        return Command(control=np.asarray(twist, dtype=float), status=status,
                       interaction=interaction, message=message)

    def settings(self) -> dict[str, Any]:
        return {"law": type(self).__name__, **self.options.as_dict(), "backend": self.backend,
                "interaction": self.interaction, "inversion": self.inversion, "depth": self.depth,
                "rcond": self.rcond, "features": None if self.features is None else self.features.settings()}
