r"""What the classical proportional laws share: gain, adaptive gain, saturation, smooth start.

Every law computes a direction :math:`d = \widehat{L}^{+}\tilde e` and applies

.. math::
    \xi = -\lambda(\|e\|)\, d / \max\!\big(1, \max_i |\lambda d_i| / \bar\xi_i\big),\qquad
    \tilde e = e - e(0)\, e^{-\mu t},

with the adaptive gain (ViSP's ``vpAdaptiveGain``)
:math:`\lambda(x) = (\lambda_0 - \lambda_\infty)\exp\!\big(-\lambda_0' x/(\lambda_0-\lambda_\infty)\big)
+ \lambda_\infty`, :math:`x = \|e\|`, and the smooth start of Mansard and Chaumette (the twist
starts from zero instead of jumping). The saturation scales the whole twist so that every component
is within its bound :math:`\bar\xi_i`, keeping the direction of :math:`\xi`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..backend import ops_for
from ..controller import require
from ..validation import check_number

__all__ = ["DEFAULT_LAW_GAIN", "AdaptiveGain", "gain_parameters", "gain_value", "saturation_bound", "proportional_twist", "LawOptions"]


#: The classical laws' default gain :math:`\lambda` (1/s): the error decays as :math:`e^{-0.5 t}`
#: near the goal. A comparison runs every controller at this rate
#: (:data:`mpcvs.registry.COMPARISON_GAIN`); the predictive controllers' own default is
#: :data:`mpcvs.mpc.weights.DEFAULT_GAIN`.
DEFAULT_LAW_GAIN = 0.5


@dataclass(frozen=True)
class AdaptiveGain:
    """Gain that is ``at_zero`` for a zero error and tends to ``at_infinity`` for a large one.

    Parameters
    ----------
    at_zero : float
        :math:`\\lambda_0 = \\lambda(0)` (> 0).
    at_infinity : float
        :math:`\\lambda_\\infty` (> 0, at most ``at_zero``).
    slope_at_zero : float
        :math:`\\lambda_0' = -\\lambda'(0)` (> 0): how fast the gain falls from ``at_zero``.
    """

    at_zero: float
    at_infinity: float
    slope_at_zero: float

    def __post_init__(self) -> None:
        require(self.at_infinity > 0 and math.isfinite(self.at_infinity), "gain.at_infinity",
                self.at_infinity, "must be a finite number > 0")
        require(self.at_zero >= self.at_infinity and math.isfinite(self.at_zero), "gain.at_zero",
                self.at_zero, "must be finite and >= at_infinity")
        require(self.slope_at_zero > 0 and math.isfinite(self.slope_at_zero), "gain.slope_at_zero",
                self.slope_at_zero, "must be a finite number > 0")

    def __call__(self, error_norm: float) -> float:
        """The gain for an error of norm ``error_norm``."""
        return float(gain_value(gain_parameters(self), error_norm))


def gain_parameters(gain: float | AdaptiveGain) -> np.ndarray:
    """``(lambda_0, lambda_inf, slope)`` of a constant or adaptive gain, validated."""
    if isinstance(gain, AdaptiveGain):
        return np.array([gain.at_zero, gain.at_infinity, gain.slope_at_zero])
    require(isinstance(gain, numbers.Real) and not isinstance(gain, (bool, np.bool_)), "gain", gain,
            "must be a number or an AdaptiveGain")
    require(gain > 0 and math.isfinite(gain), "gain", gain, "must be a finite number > 0")
    return np.array([float(gain), float(gain), 0.0])


def saturation_bound(max_linear: float, max_angular: float) -> np.ndarray:
    """Per-component twist bound (6,) from the linear and angular limits, validated."""
    check_number("max_linear", max_linear, positive=True, allow_inf=True)
    check_number("max_angular", max_angular, positive=True, allow_inf=True)
    return np.array([max_linear] * 3 + [max_angular] * 3, dtype=float)


def gain_value(gain: Any, error_norm: Any) -> Any:
    r""":math:`\lambda(\|e\|)` from ``gain = (lambda_0, lambda_inf, slope)`` (numbers or symbols)."""
    ops = ops_for(gain, error_norm)
    span = gain[0] - gain[1]
    positive = span > 0
    safe_span = ops.where(positive, span, 1.0)
    return ops.where(positive, span * ops.exp(-gain[2] * error_norm / safe_span), 0.0) + gain[1]


def proportional_twist(direction: Any, error_norm: Any, gain: Any, bound: Any) -> Any:
    r""":math:`\xi` of the module docstring from the direction :math:`d` (numbers or symbols)."""
    ops = ops_for(direction, error_norm, gain, bound)
    twist = -gain_value(gain, error_norm) * direction
    return twist / ops.fmax(1.0, ops.mmax(ops.fabs(twist) / bound))


@dataclass(frozen=True)
class LawOptions:
    """Options common to the classical laws (validated on construction).

    Parameters
    ----------
    gain : float or AdaptiveGain
        The gain :math:`\\lambda` (> 0).
    max_linear, max_angular : float
        Saturation of each linear (m/s) and angular (rad/s) component; ``inf`` for none.
    smooth_start : float or None
        :math:`\\mu` (1/s) of the smooth start, or None for a plain start.
    """

    gain: float | AdaptiveGain = DEFAULT_LAW_GAIN
    max_linear: float = math.inf
    max_angular: float = math.inf
    smooth_start: float | None = None

    def __post_init__(self) -> None:
        gain_parameters(self.gain)
        saturation_bound(self.max_linear, self.max_angular)
        if self.smooth_start is not None:
            check_number("smooth_start", self.smooth_start, positive=True)

    @property
    def gain_vector(self) -> np.ndarray:
        return gain_parameters(self.gain)

    @property
    def bound(self) -> np.ndarray:
        return saturation_bound(self.max_linear, self.max_angular)

    def decay(self, time: float) -> float:
        """:math:`e^{-\\mu t}`, the weight of :math:`e(0)` in the smoothed error (0 without)."""
        return math.exp(-self.smooth_start * time) if self.smooth_start else 0.0

    def as_dict(self) -> dict[str, Any]:
        gain = self.gain if not isinstance(self.gain, AdaptiveGain) else {
            "at_zero": self.gain.at_zero, "at_infinity": self.gain.at_infinity,
            "slope_at_zero": self.gain.slope_at_zero}
        return {"gain": gain, "max_linear": self.max_linear, "max_angular": self.max_angular,
                "smooth_start": self.smooth_start}
