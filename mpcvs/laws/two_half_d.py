r"""2.5D (homography-based) visual servoing, seed 003 eq. 22 (Malis, Chaumette and Boudet):

.. math:: \omega = -k\,\theta u,\qquad v = -L_v^{-1}\big(k\,e_v + L_{v\omega}\,\omega\big),

the proportional law on :class:`~mpcvs.features.two_half_d.TwoHalfD` (its block-triangular
interaction matrix makes :math:`-k L^{-1} e` exactly this law). By default the law is fed by the
homography between the measured and the desired image (:mod:`mpcvs.estimation.homography`): the
rotation :math:`{}^{c}R_{c^*}`, the depth ratio :math:`\alpha_i` (so
:math:`\ln(z_i/z_i^*) = -\ln\alpha_i`) and :math:`z_i = \hat z_i^*/\alpha_i` for :math:`L_v`, with
:math:`d^*` given (``distance="desired"``) or guessed (a number); ``estimator="scenario"`` uses the
scenario's depth and pose estimators instead (e.g. the oracle). With points not visible, the
homography is that of the visible ones (four at least, else ``insufficient_features`` with a zero
command) and the law servoes on the rows that do not read a lost point
(:meth:`~mpcvs.laws.proportional.ProportionalLaw.twist_step`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from ..compiled import Backend
from ..controller import Command, Observation, ServoTask, Status, require
from ..estimation.homography import HomographyEstimator
from ..features.two_half_d import TwoHalfD
from .common import DEFAULT_LAW_GAIN, AdaptiveGain
from .proportional import ProportionalLaw
from .visible import insufficient, loss_message, lost_points

__all__ = ["TwoHalfDLaw"]


class TwoHalfDLaw(ProportionalLaw):
    """The 2.5D law (module docstring).

    Parameters
    ----------
    reference : int
        Index of the reference point.
    estimator : {"homography", "scenario"}
        Where the rotation and the depths come from.
    distance : "desired" or float
        :math:`\\hat d^*` of the homography estimator.
    gain, max_linear, max_angular, smooth_start, backend, name
        As for :class:`~mpcvs.laws.proportional.ProportionalLaw`.
    """

    def __init__(self, *, reference: int = 0, estimator: str = "homography", distance: str | float = "desired",
                 gain: float | AdaptiveGain = DEFAULT_LAW_GAIN, max_linear: float = math.inf, max_angular: float = math.inf,
                 smooth_start: float | None = None, backend: Backend = "auto", name: str | None = None):
        require(estimator in ("homography", "scenario"), "estimator", estimator, "must be 'homography' or 'scenario'")
        require(distance == "desired" or (isinstance(distance, (int, float)) and not isinstance(distance, bool)
                                          and math.isfinite(distance) and distance > 0),
                "distance", distance, "must be 'desired' or a plane distance d* > 0 (m)")
        super().__init__(features=TwoHalfD(reference), gain=gain, max_linear=max_linear, max_angular=max_angular,
                         smooth_start=smooth_start, backend=backend, name=name or "2.5d")
        self.estimator, self.distance = estimator, distance
        self._homography: HomographyEstimator | None = None

    def needs(self, task: ServoTask) -> frozenset[str]:
        needs = super().needs(task)  # the features' estimates and, on a rig, its state
        return needs - {"depth", "pose", "points"} if self.estimator == "homography" else needs

    def reset(self, task: ServoTask) -> None:
        super().reset(task)
        self._homography = HomographyEstimator(task.camera, task.desired_pixels, task.cdMo, task.target_points,
                                               self.distance) if self.estimator == "homography" else None
        if self._homography is not None:  # the goal's depths as the estimator sees them: z*_i = d*/(n*^T m*_i)
            self.step_function.input("desired_depths")[:] = self._homography.desired_depths

    def step(self, observation: Observation) -> Command:
        h = self._homography
        if h is not None:
            h.update(observation.pixels, observation.visible)
            lost = lost_points(observation)
            if (~lost).sum() < 4:
                return insufficient(self.control_size, f"{loss_message(lost)}: the homography needs 4 visible points")
            if not math.isfinite(h.cMo[0, 0]):
                return Command(control=np.zeros(self.control_size), status=Status.INVALID_INPUT,
                               message="the homography cannot be estimated or decomposed (degenerate or too "
                                       "noisy pixels); zero twist")
            observation = replace(observation, depths=h.depths, cMo=h.cMo)
        return super().step(observation)

    def settings(self) -> dict[str, Any]:
        return {**super().settings(), "estimator": self.estimator, "distance": self.distance}
