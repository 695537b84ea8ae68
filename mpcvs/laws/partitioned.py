r"""Partitioned IBVS (Corke and Hutchinson, 2001; summarized in seeds 001 and 003): the motion along
and about the optical axis is decoupled from the other four degrees of freedom.

Split the point interaction matrix by columns, :math:`\dot s = L_{xy}\,\xi_{xy} + L_z\,\xi_z` with
:math:`\xi_{xy} = (v_x, v_y, \omega_x, \omega_y)` and :math:`\xi_z = (v_z, \omega_z)`. The two z
components have their own image features and laws:

* :math:`\theta_z`, the angle of the image segment between the two points farthest apart in the
  desired image; a rotation about the optical axis turns every segment by
  :math:`\dot\theta_z = -\omega_z` (from the point rows), hence
  :math:`\omega_z = \gamma_{\omega}\,\operatorname{wrap}(\theta_z - \theta_z^*)`;
* :math:`\sigma = \sqrt{a}`, the square root of the area of the points' polygon
  (:func:`~mpcvs.features.moments.polygon_moments`), which scales as :math:`1/Z` for a fronto-parallel
  target, so :math:`\dot\sigma/\sigma = v_z/Z` and :math:`v_z = \gamma_v\,\ln(\sigma^*/\sigma)`;

and the four others servo the image points with the z motion compensated,

.. math:: \xi_{xy} = -\widehat L_{xy}^{+}\big(\lambda\, e + L_z\,\xi_z\big),\qquad e = s - s^* .

A rotation of :math:`\pi` about the optical axis (the Chaumette conundrum) is then a rotation of
:math:`\theta_z`: no retreat. The step is one CasADi Function compiled to C (:mod:`mpcvs.compiled`);
a rank-deficient :math:`\widehat L_{xy}` is reported as ``singular_interaction`` with a zero twist,
a point at a non-positive depth as ``invalid_input`` with a zero twist. With points not visible the
law servoes on the visible ones (their polygon, their farthest pair, their rows) while three or
more are left, and reports ``insufficient_features`` with a zero twist otherwise
(:mod:`mpcvs.laws.visible`).
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from ..backend import ops_for
from ..camera import pixel_to_normalized
from ..compiled import Backend, compiled
from ..controller import Command, Observation, ServoTask, Status, require
from ..features.base import wrap_angle
from ..features.moments import polygon_moments
from ..features.points import point_interaction_matrix, stack_points
from .common import DEFAULT_LAW_GAIN, AdaptiveGain, LawOptions, gain_value, proportional_twist
from .measured import qr_pseudo_inverse
from .rank import frobenius_ratio, has_rank, is_regular
from .through_rig import TwistLaw
from .visible import insufficient, loss_message, lost_points

__all__ = ["PartitionedIBVS", "partitioned_step_function", "partitioned_twist", "partition_features", "farthest_pair"]

XY, Z = [0, 1, 3, 4], [2, 5]


def partition_features(x: Any, y: Any, pair: tuple[int, int]) -> tuple[Any, Any]:
    r""":math:`(\theta_z, \sigma)` of the module docstring: the angle of the segment ``pair`` and the
    square root of the polygon's area (numbers or symbols)."""
    i, j = pair
    theta = ops_for(x, y).atan2(y[j] - y[i], x[j] - x[i])
    m00 = polygon_moments(x, y)[0]
    return theta, (m00 * m00) ** 0.25


def partitioned_twist(x: Any, y: Any, xd: Any, yd: Any, depths: Any, pair: tuple[int, int], gain: Any,
                      z_gains: Any, bound: Any, pseudo_inverse: Any) -> tuple[Any, Any, Any, Any]:
    r"""``(twist, error, L_xy, L_xy^+)`` of the module docstring for the points ``(x, y)`` (normalized,
    at ``depths``) and their goal ``(xd, yd)`` (numbers or symbols); ``pseudo_inverse`` inverts
    :math:`\widehat L_{xy}`. The whole twist is saturated as in
    :func:`~mpcvs.laws.common.proportional_twist`."""
    ops = ops_for(x, y, depths)
    error = stack_points(x, y) - stack_points(xd, yd)
    theta, sigma = partition_features(x, y, pair)
    theta_d, sigma_d = partition_features(xd, yd, pair)
    v_z = z_gains[0] * ops.log(sigma_d / sigma)
    w_z = z_gains[1] * wrap_angle(theta - theta_d)
    big_l = point_interaction_matrix(x, y, depths)
    l_xy, l_z = big_l[:, XY], big_l[:, Z]
    pinv = pseudo_inverse(l_xy)
    norm = ops.sqrt(ops.dot(error, error)) if not ops.symbolic else ca.norm_2(error)
    lam = gain_value(gain, norm)
    # xi = -lambda(|e|) d with d = (L_xy^+ (e + L_z xi_z / lambda), 0 in the z components) - xi_z / lambda
    d_xy = pinv @ (error + l_z @ ops.vector([v_z, w_z]) / lam)
    direction = ops.vector([d_xy[0], d_xy[1], -v_z / lam, d_xy[2], d_xy[3], -w_z / lam])
    return proportional_twist(direction, norm, gain, bound), error, l_xy, pinv


def partitioned_step_function(n_points: int, pair: tuple[int, int]) -> ca.Function:
    r"""The step (module docstring) as a CasADi Function. Inputs ``gain (3), z_gains (2), bound (6),
    pixels (2N), depths (N), desired_pixels (2N), intrinsics (5)``; outputs ``twist, error,
    interaction`` (:math:`\widehat L_{xy}`, 2N x 4) and ``check = (min depth, rank bound, finite)`` (:func:`~mpcvs.laws.rank.frobenius_ratio`).
    The z laws use ``z_gains`` :math:`(\gamma_v, \gamma_\omega)` (:func:`partitioned_twist`)."""
    n = n_points
    gain, z_gains, bound = ca.SX.sym("gain", 3), ca.SX.sym("z_gains", 2), ca.SX.sym("bound", 6)
    pixels, depths = ca.SX.sym("pixels", 2 * n), ca.SX.sym("depths", n)
    desired_pixels, intr = ca.SX.sym("desired_pixels", 2 * n), ca.SX.sym("intrinsics", 5)
    intrinsics = tuple(intr[i] for i in range(5))
    x, y = pixel_to_normalized(pixels[0::2], pixels[1::2], intrinsics)
    xd, yd = pixel_to_normalized(desired_pixels[0::2], desired_pixels[1::2], intrinsics)
    # least squares: L_xy = QR, L_xy^+ = R^-1 Q^T
    twist, error, l_xy, pinv = partitioned_twist(x, y, xd, yd, depths, pair, gain, z_gains, bound, qr_pseudo_inverse)
    check = ca.vertcat(ca.mmin(depths), frobenius_ratio(l_xy, pinv), ca.sum1(error) + ca.sum1(twist))
    return ca.Function(f"partitioned_{n}_{pair[0]}_{pair[1]}",
                       [gain, z_gains, bound, pixels, depths, desired_pixels, intr],
                       [twist, error, l_xy, check],
                       ["gain", "z_gains", "bound", "pixels", "depths", "desired_pixels", "intrinsics"],
                       ["twist", "error", "interaction", "check"])


def farthest_pair(desired: np.ndarray) -> tuple[int, int]:
    """The two points farthest apart in the desired image (the segment of :math:`\theta_z`)."""
    i, j = np.triu_indices(len(desired), 1)
    k = int(np.argmax(np.linalg.norm(desired[i] - desired[j], axis=1)))
    return int(i[k]), int(j[k])


class PartitionedIBVS(TwistLaw):
    """Partitioned IBVS (module docstring).

    Parameters
    ----------
    gain : float or AdaptiveGain
        :math:`\\lambda` of the four-DOF image law.
    gain_vz, gain_wz : float
        :math:`\\gamma_v`, :math:`\\gamma_\\omega` of the optical-axis laws (> 0).
    max_linear, max_angular : float
        Saturation of the twist, keeping its direction.
    rcond : float
        :math:`\\widehat L_{xy}` is rank-deficient when :math:`\\sigma_4/\\sigma_1 \\le` ``rcond``
        (:mod:`mpcvs.laws.rank`).
    backend : {"auto", "c", "casadi"}
    name : str or None
    """

    def __init__(self, *, gain: float | AdaptiveGain = DEFAULT_LAW_GAIN, gain_vz: float = 0.5, gain_wz: float = 0.5,
                 max_linear: float = math.inf, max_angular: float = math.inf, rcond: float = 1e-6,
                 backend: Backend = "auto", name: str | None = None):
        for field, value in (("gain_vz", gain_vz), ("gain_wz", gain_wz)):
            require(isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                    and value > 0, field, value, "must be a finite number > 0")
        require(isinstance(rcond, float) and 0 < rcond < 1, "rcond", rcond, "must be a number in (0, 1)")
        require(backend in ("auto", "c", "casadi"), "backend", backend, "must be 'auto', 'c' or 'casadi'")
        self.options = LawOptions(gain=gain, max_linear=max_linear, max_angular=max_angular)
        self.z_gains = (float(gain_vz), float(gain_wz))
        self.rcond, self.backend = rcond, backend
        self.name = name or "partitioned"
        self._function = None
        self.pair: tuple[int, int] | None = None

    def twist_needs(self, task: ServoTask) -> frozenset[str]:
        return frozenset({"depth"})

    def reset_twist(self, task: ServoTask) -> None:
        require(task.n_points >= 3, "target.points", task.n_points, "the partitioned law needs at least 3 points")
        desired = np.asarray(task.desired_pixels, float)
        self.pair = farthest_pair(desired)
        self._camera, self._desired = task.camera, desired
        f = self._function = compiled(partitioned_step_function, task.n_points, self.pair, backend=self.backend)
        f.input("gain")[:] = self.options.gain_vector
        f.input("z_gains")[:] = self.z_gains
        f.input("bound")[:] = self.options.bound
        f.set("desired_pixels", desired.reshape(-1))
        f.input("intrinsics")[:] = task.camera.intrinsics
        self._pixels, self._depths = f.input("pixels"), f.input("depths")
        self._twist, self._error, self._check = f.output("twist"), f.output("error"), f.output("check")

    def twist_step(self, observation: Observation) -> Command:
        f = self._function
        if f is None:
            raise RuntimeError(f"{self.name}: call reset(task) before step()")
        lost = lost_points(observation)
        if lost.any():
            return self._visible_command(observation, lost)
        self._pixels[:] = observation.pixels.reshape(-1)
        self._depths[:] = observation.depths
        f.evaluate()
        min_depth, ratio, finite = self._check.tolist()
        if not (min_depth > 0.0 and math.isfinite(min_depth)):
            return Command(control=np.zeros(6), status=Status.INVALID_INPUT,
                           message=f"a point is estimated at depth {min_depth:.3g}; zero twist")
        interaction = f.output_matrix("interaction").copy()
        if math.isfinite(finite) and is_regular(ratio, interaction, min(interaction.shape), self.rcond):
            return Command(control=self._twist.copy(), interaction=interaction)
        return Command(control=np.zeros(6), status=Status.SINGULAR,
                       message="rank-deficient L_xy (or a degenerate polygon: zero area); zero twist",
                       interaction=interaction if np.isfinite(interaction).all() else None)

    def _visible_command(self, observation: Observation, lost: np.ndarray) -> Command:
        r"""The law on the visible points (:mod:`mpcvs.laws.visible`): their polygon, the segment of
        the two farthest apart in the desired image, :math:`\widehat L_{xy}` of their rows (NumPy,
        :func:`partitioned_twist`); three points at least (an area, and rank 4)."""
        seen, visible = loss_message(lost), ~lost
        if visible.sum() < 3:
            return insufficient(6, f"{seen}; the partitioned law needs 3 visible points")
        depths = np.asarray(observation.depths, float)[visible]
        if not (np.isfinite(depths).all() and (depths > 0).all()):
            return Command(control=np.zeros(6), status=Status.INVALID_INPUT,
                           message=f"{seen}; a visible point has no finite depth > 0: zero twist")
        m = self._camera.to_normalized(np.asarray(observation.pixels, float)[visible])
        md = self._camera.to_normalized(self._desired[visible])
        twist, _, l_xy, _ = partitioned_twist(
            m[:, 0], m[:, 1], md[:, 0], md[:, 1], depths, farthest_pair(self._desired[visible]),
            self.options.gain_vector, self.z_gains, self.options.bound,
            lambda matrix: np.linalg.pinv(matrix, rcond=self.rcond))
        if not (has_rank(l_xy, 4, self.rcond) and np.isfinite(twist).all()):
            return Command(control=np.zeros(6), status=Status.SINGULAR,
                           message=f"{seen}; rank-deficient L_xy of the visible points (or a zero area): zero twist")
        return Command(control=np.asarray(twist, float), interaction=l_xy, message=seen)

    def settings(self) -> dict[str, Any]:
        return {"law": type(self).__name__, **self.options.as_dict(), "gain_vz": self.z_gains[0],
                "gain_wz": self.z_gains[1], "rcond": self.rcond, "pair": None if self.pair is None else list(self.pair),
                "backend": self.backend}
