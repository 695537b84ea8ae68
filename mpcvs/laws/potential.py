r"""IBVS with a repulsive potential at the image border (seed 004's potential-field remedy, after
Khatib's artificial potentials and Mezouar and Chaumette's image-space version): the classical way
to keep the features in view without prediction.

Each image coordinate closer than :math:`\rho_0` pixels to a border of the :math:`W \times H`
image is pushed back by

.. math:: U = \sum_i \sum_{b} \tfrac12\,\eta\,\Big(\frac{1}{\rho_{ib}} - \frac{1}{\rho_0}\Big)^2
          \ [\rho_{ib} < \rho_0],\qquad \rho_{ib} \in \{u_i,\ W - u_i,\ v_i,\ H - v_i\},

and the law descends :math:`U` through the same interaction matrix as the image error,

.. math:: \xi = -\widehat L^{+}\big(\lambda\, e + \nabla_s U\big),

with :math:`\nabla_s U` the gradient with respect to the normalized coordinates (the chain rule
through the intrinsics, taken by CasADi on the one expression of :math:`U`). Far from the border
(:math:`\rho > \rho_0` everywhere) it is IBVS. A local minimum where the attraction and the
repulsion cancel is possible (the known limit of potential fields). The step is one compiled
CasADi Function; degenerate input is reported as by :class:`~mpcvs.laws.proportional.ProportionalLaw`.
With points not visible, the law servoes on the rows of the visible ones while they have rank 6
(:mod:`mpcvs.laws.visible`), else reports ``insufficient_features`` with a zero twist.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from ..camera import normalized_to_pixel, pixel_to_normalized
from ..compiled import Backend, compiled
from ..controller import Command, Observation, ServoTask, Status, require
from ..features.points import (INTERACTION_CHOICES, Interaction, interaction_estimate, point_interaction_matrix,
                              stack_points)
from .common import DEFAULT_LAW_GAIN, AdaptiveGain, LawOptions, gain_value, proportional_twist
from .measured import qr_pseudo_inverse
from .rank import frobenius_ratio, is_regular
from .through_rig import TwistLaw
from .visible import insufficient, loss_message, lost_points, point_rows, rows_solve

__all__ = ["PotentialFieldIBVS", "border_potential", "potential_step_function"]

#: Distances to the border are clipped here (px) so that U stays finite for a point on the border.
MIN_DISTANCE_PX = 0.5


def border_potential(u: Any, v: Any, size: Any, eta: Any, rho0: Any) -> Any:
    """:math:`U` of the module docstring for pixel coordinates ``u``, ``v`` (CasADi)."""
    total = 0.0
    for rho in (u, size[0] - u, v, size[1] - v):
        inverse = 1.0 / ca.fmax(rho, MIN_DISTANCE_PX)
        total = total + ca.sum1(0.5 * eta * ca.fmax(inverse - 1.0 / rho0, 0.0) ** 2)
    return total


def potential_step_function(n_points: int, interaction: Interaction = "current") -> ca.Function:
    """The step as a CasADi Function. Inputs ``gain (3), bound (6), repulsion = (eta, rho0),
    image_size (2), pixels (2N), depths (N), desired_pixels (2N), desired_depths (N), intrinsics (5)``; outputs ``twist,
    error, interaction, potential`` (U), ``gradient`` (:math:`\nabla_s U`) and ``check = (min depth, rank bound, finite)`` (:func:`~mpcvs.laws.rank.frobenius_ratio`)."""
    n = n_points
    gain, bound, params = ca.SX.sym("gain", 3), ca.SX.sym("bound", 6), ca.SX.sym("repulsion", 2)
    size, pixels, depths = ca.SX.sym("image_size", 2), ca.SX.sym("pixels", 2 * n), ca.SX.sym("depths", n)
    desired_pixels, intr = ca.SX.sym("desired_pixels", 2 * n), ca.SX.sym("intrinsics", 5)
    desired_depths = ca.SX.sym("desired_depths", n)
    intrinsics = tuple(intr[i] for i in range(5))
    x, y = pixel_to_normalized(pixels[0::2], pixels[1::2], intrinsics)
    xd, yd = pixel_to_normalized(desired_pixels[0::2], desired_pixels[1::2], intrinsics)
    s = ca.SX.sym("s", 2 * n)  # the potential as a function of the normalized features
    u, v = normalized_to_pixel(s[0::2], s[1::2], intrinsics)
    potential = border_potential(u, v, size, params[0], params[1])
    gradient_of = ca.Function("grad", [s, params, size, intr], [potential, ca.gradient(potential, s)])
    s_now = stack_points(x, y)
    u_value, grad = gradient_of(s_now, params, size, intr)
    error = s_now - stack_points(xd, yd)
    l_hat = interaction_estimate(interaction, point_interaction_matrix(x, y, depths),
                                 point_interaction_matrix(xd, yd, desired_depths))
    norm = ca.norm_2(error)
    pinv = qr_pseudo_inverse(l_hat)
    direction = pinv @ (error + grad / gain_value(gain, norm))
    twist = proportional_twist(direction, norm, gain, bound)
    check = ca.vertcat(ca.mmin(depths), frobenius_ratio(l_hat, pinv), ca.sum1(error) + ca.sum1(twist))
    return ca.Function(f"potential_ibvs_{interaction}_{n}",
                       [gain, bound, params, size, pixels, depths, desired_pixels, desired_depths, intr],
                       [twist, error, l_hat, u_value, grad, check],
                       ["gain", "bound", "repulsion", "image_size", "pixels", "depths", "desired_pixels",
                        "desired_depths", "intrinsics"],
                       ["twist", "error", "interaction", "potential", "gradient", "check"])


class PotentialFieldIBVS(TwistLaw):
    """IBVS plus the border potential (module docstring).

    Parameters
    ----------
    interaction : {"current", "desired", "mean"}
        :math:`\\widehat L`, as for :class:`~mpcvs.laws.ibvs.IBVS`.
    gain : float or AdaptiveGain
        :math:`\\lambda`.
    eta : float
        :math:`\\eta`, the strength of the repulsion (> 0; px^2 times normalized units).
    rho0 : float
        :math:`\\rho_0`, the distance (px) from the border where the repulsion starts (> 0).
    max_linear, max_angular, rcond, backend, name
        As for :class:`~mpcvs.laws.proportional.ProportionalLaw`.
    """

    def __init__(self, *, interaction: Interaction = "current", gain: float | AdaptiveGain = DEFAULT_LAW_GAIN, eta: float = 5.0, rho0: float = 100.0,
                 max_linear: float = math.inf, max_angular: float = math.inf, rcond: float = 1e-6,
                 backend: Backend = "auto", name: str | None = None):
        require(interaction in INTERACTION_CHOICES, "interaction", interaction, f"must be one of {INTERACTION_CHOICES}")
        self.interaction = interaction
        for field, value in (("eta", eta), ("rho0", rho0)):
            require(isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                    and value > 0, field, value, "must be a finite number > 0")
        require(isinstance(rcond, float) and 0 < rcond < 1, "rcond", rcond, "must be a number in (0, 1)")
        require(backend in ("auto", "c", "casadi"), "backend", backend, "must be 'auto', 'c' or 'casadi'")
        self.options = LawOptions(gain=gain, max_linear=max_linear, max_angular=max_angular)
        self.eta, self.rho0, self.rcond, self.backend = float(eta), float(rho0), rcond, backend
        self.name = name or ("ibvs-potential" if interaction == "current" else f"ibvs-potential-{interaction}")
        self._function = None
        #: :math:`U` at the last step.
        self.potential = 0.0

    def twist_needs(self, task: ServoTask) -> frozenset[str]:
        return frozenset({"depth"})

    def reset_twist(self, task: ServoTask) -> None:
        require(2 * self.rho0 < min(task.camera.width, task.camera.height), "rho0", self.rho0,
                f"leaves no image free of repulsion in a {task.camera.width} x {task.camera.height} image")
        f = self._function = compiled(potential_step_function, task.n_points, self.interaction, backend=self.backend)
        f.input("gain")[:] = self.options.gain_vector
        f.input("bound")[:] = self.options.bound
        f.input("repulsion")[:] = (self.eta, self.rho0)
        f.input("image_size")[:] = (task.camera.width, task.camera.height)
        f.set("desired_pixels", np.asarray(task.desired_pixels, float).reshape(-1))
        f.input("desired_depths")[:] = task.desired_depths
        f.input("intrinsics")[:] = task.camera.intrinsics
        self._pixels, self._depths = f.input("pixels"), f.input("depths")
        self._twist, self._check, self._potential = f.output("twist"), f.output("check"), f.output("potential")
        self._error, self._gradient = f.output("error"), f.output("gradient")
        self._centre = np.array([0.5 * task.camera.width, 0.5 * task.camera.height])
        self._desired_depths = np.asarray(task.desired_depths, float)

    def twist_step(self, observation: Observation) -> Command:
        f = self._function
        if f is None:
            raise RuntimeError(f"{self.name}: call reset(task) before step()")
        lost = lost_points(observation)
        pixels, depths = np.asarray(observation.pixels, float), np.asarray(observation.depths, float)
        if lost.any():  # the image centre, where U is zero (2 rho0 < the image), and the goal depths
            pixels, depths = pixels.copy(), depths.copy()
            pixels[lost], depths[lost] = self._centre, self._desired_depths[lost]
        self._pixels[:] = pixels.reshape(-1)
        self._depths[:] = depths
        f.evaluate()
        self.potential = float(self._potential[0])
        if lost.any():
            return self._visible_command(lost)
        min_depth, ratio, finite = self._check.tolist()
        if not (min_depth > 0.0 and math.isfinite(min_depth)):
            return Command(control=np.zeros(6), status=Status.INVALID_INPUT,
                           message=f"a point is estimated at depth {min_depth:.3g}; zero twist")
        interaction = f.output_matrix("interaction").copy()
        if math.isfinite(finite) and is_regular(ratio, interaction, min(interaction.shape[0], 6), self.rcond):
            return Command(control=self._twist.copy(), interaction=interaction)
        return Command(control=np.zeros(6), status=Status.SINGULAR, message="rank-deficient L; zero twist",
                       interaction=interaction if np.isfinite(interaction).all() else None)

    def _visible_command(self, lost: np.ndarray) -> Command:
        r"""The law on the rows of the visible points (:mod:`mpcvs.laws.visible`), the lost ones
        evaluated at the image centre and left out: :math:`\xi = -\widehat L_v^+(\lambda e_v +
        \nabla_{s_v} U)`, while :math:`\widehat L_v` has rank 6."""
        f, rows = self._function, point_rows(~lost)
        seen = loss_message(lost, int(rows.sum()), rows.size)
        min_depth = float(self._check[0])
        if not (min_depth > 0.0 and math.isfinite(min_depth)):
            return Command(control=np.zeros(6), status=Status.INVALID_INPUT,
                           message=f"{seen}; a visible point has no finite depth > 0: zero twist")
        interaction, error = f.output_matrix("interaction")[rows].copy(), self._error[rows]
        norm = float(np.linalg.norm(error))
        rhs = error + self._gradient[rows] / float(gain_value(self.options.gain_vector, norm))
        direction, rank = rows_solve(interaction, rhs, self.rcond)
        if rank < 6 or not np.isfinite(direction).all():
            return insufficient(6, f"{seen}: rank {rank} < 6")
        twist = proportional_twist(direction, norm, self.options.gain_vector, self.options.bound)
        return Command(control=np.asarray(twist, float), interaction=interaction, message=seen)

    def settings(self) -> dict[str, Any]:
        return {"law": type(self).__name__, "interaction": self.interaction, **self.options.as_dict(), "eta": self.eta, "rho0": self.rho0,
                "rcond": self.rcond, "backend": self.backend}
