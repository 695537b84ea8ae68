r"""Position-based visual servoing, both variants of seed 002 (see :mod:`mpcvs.features.pose`).

.. math:: \xi = -\lambda\, L^{-1} (s - s^*)

``variant="cdMc"`` (:math:`s = ({}^{c^*}t_c, \theta u)`) moves the camera on a straight line;
``variant="cMo"`` (:math:`s = ({}^{c}t_o, \theta u)`) moves the image of the object origin on a
straight line. The pose comes from the scenario's pose estimator: PnP on the measured pixels with
the controller's intrinsics by default, so pixel noise and calibration errors reach the law.
"""

from __future__ import annotations

import math

from ..compiled import Backend
from ..features.pose import PBVS_VARIANTS, PbvsVariant, PoseFeatures
from ..controller import require
from .common import DEFAULT_LAW_GAIN, AdaptiveGain
from .proportional import ProportionalLaw

__all__ = ["PBVS"]


class PBVS(ProportionalLaw):
    """Position-based visual servoing: the proportional law on :class:`PoseFeatures`.

    Parameters
    ----------
    variant : {"cdMc", "cMo"}
        Which translation feature to use (module docstring).
    gain, max_linear, max_angular, smooth_start, backend
        As for :class:`~mpcvs.laws.proportional.ProportionalLaw`.
    name : str or None
        Name in tables and figures (default ``"pbvs"`` for ``cdMc``, ``"pbvs-cMo"`` otherwise).
    """

    def __init__(self, *, variant: PbvsVariant = "cdMc", gain: float | AdaptiveGain = DEFAULT_LAW_GAIN,
                 max_linear: float = math.inf, max_angular: float = math.inf,
                 smooth_start: float | None = None, backend: Backend = "auto", name: str | None = None):
        require(variant in PBVS_VARIANTS, "variant", variant, f"must be one of {PBVS_VARIANTS}")
        super().__init__(features=PoseFeatures(variant), gain=gain, max_linear=max_linear,
                         max_angular=max_angular, smooth_start=smooth_start, backend=backend,
                         name=name or ("pbvs" if variant == "cdMc" else f"pbvs-{variant}"))
        self.variant = variant

    def settings(self) -> dict:
        return {**super().settings(), "variant": self.variant}
