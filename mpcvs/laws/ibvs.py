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
    r"""Image-based visual servoing, :math:`\xi = -\lambda\, \widehat{L}^{+} (s - s^*)` (module docstring).

    Parameters
    ----------
    interaction : {"current", "desired", "mean"}
        Which interaction matrix :math:`\widehat L` to use.
    inversion : {"pinv", "inverse", "transpose"}
        How to invert it; ``"inverse"`` needs a square :math:`\widehat L`.
    depth : {"estimated", "desired"}
        Depths in the current interaction matrix.
    gain : float or AdaptiveGain
        :math:`\lambda` (> 0).
    max_linear, max_angular : float
        Per-component saturation of the twist (m/s, rad/s), keeping its direction.
    smooth_start : float or None
        :math:`\mu` (1/s) of the smooth start, or None.
    rcond : float
        The rank threshold of :math:`\widehat L` (:mod:`mpcvs.laws.rank`).
    features : Task, FeatureSet, str, list of them, or None
        What to servo; None servoes the scenario's task (image points unless it names others).
    backend : {"auto", "c", "casadi"}
        Evaluation of the step Function (:class:`~mpcvs.compiled.CompiledFunction`).
    name : str or None
        Name in tables and figures (default ``"ibvs-<interaction>"``).

    See Also
    --------
    mpcvs.laws.proportional.ProportionalLaw : the same law, with every parameter described.
    """

    def __init__(self, *, interaction: Interaction = "current", inversion: Inversion = "pinv",
                 depth: str = "estimated", gain: float | AdaptiveGain = DEFAULT_LAW_GAIN,
                 max_linear: float = math.inf, max_angular: float = math.inf,
                 smooth_start: float | None = None, rcond: float = 1e-6,
                 features=None, backend: Backend = "auto", name: str | None = None):
        super().__init__(features=features, interaction=interaction, inversion=inversion, depth=depth,
                         gain=gain, max_linear=max_linear, max_angular=max_angular,
                         smooth_start=smooth_start, rcond=rcond, backend=backend,
                         name=name or f"ibvs-{interaction}")
