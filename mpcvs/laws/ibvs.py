r"""Image-based visual servoing (seeds 000-004): the proportional law on the image points.

.. math:: \xi = -\lambda\, \widehat{L}^{+} (s - s^*)

with :math:`s` the normalized coordinates of the points, computed from the measured pixels with
the controller's camera, and :math:`\widehat L` one of the three choices of seed 002
(:mod:`mpcvs.laws.proportional`). A scenario that names other features (``[task] features``)
makes IBVS servo those instead: the law is the same.
"""

from __future__ import annotations

import math

from ..compiled import Backend
from ..features.points import INTERACTION_CHOICES, Interaction
from .common import DEFAULT_LAW_GAIN, AdaptiveGain
from .proportional import INVERSION_CHOICES, Inversion, ProportionalLaw

__all__ = ["IBVS", "INTERACTION_CHOICES", "INVERSION_CHOICES"]


class IBVS(ProportionalLaw):
    """Image-based visual servoing; parameters as :class:`~mpcvs.laws.proportional.ProportionalLaw`
    (default name ``"ibvs-<interaction>"``)."""

    def __init__(self, *, interaction: Interaction = "current", inversion: Inversion = "pinv",
                 depth: str = "estimated", gain: float | AdaptiveGain = DEFAULT_LAW_GAIN,
                 max_linear: float = math.inf, max_angular: float = math.inf,
                 smooth_start: float | None = None, rcond: float = 1e-6,
                 features=None, backend: Backend = "auto", name: str | None = None):
        super().__init__(features=features, interaction=interaction, inversion=inversion, depth=depth,
                         gain=gain, max_linear=max_linear, max_angular=max_angular,
                         smooth_start=smooth_start, rcond=rcond, backend=backend,
                         name=name or f"ibvs-{interaction}")
