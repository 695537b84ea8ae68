r"""The symbolic measurement of a classical step, shared by the proportional law
(:mod:`mpcvs.laws.proportional`) and the joint-space law (:mod:`mpcvs.laws.joint_space`): the
measured pixels, depths and pose as CasADi symbols, the task's error and its estimate
:math:`\widehat L` from them, and the QR pseudo-inverse of a full-rank :math:`\widehat L`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca

from ..camera import pixel_to_normalized
from ..features.base import View
from ..features.points import Interaction, interaction_estimate
from ..features.task import Task

__all__ = ["MeasuredTask", "qr_pseudo_inverse"]


@dataclass(frozen=True)
class MeasuredTask:
    r"""The symbolic measurement of a classical step and the task's error and estimate from it.

    Built by :meth:`of`.

    Attributes
    ----------
    inputs : tuple of casadi.SX
        The symbols named :attr:`NAMES`: the measured ``pixels`` (2N) and ``depths`` (N), the pose
        estimate ``cMo``, the measured dot ellipses ``moments`` (5N, NaN where not measured:
        :attr:`~mpcvs.features.base.View.moments`), the goal's ``desired_pixels``,
        ``desired_depths`` and ``cdMo``, and the controller camera's ``intrinsics`` (5).
    view : View
        The current view, from the measured symbols.
    goal : View
        The goal's view, from the desired symbols.
    error : casadi.SX
        :math:`e = s - s^*`.
    l_hat : casadi.SX
        The task's :math:`\widehat L` (:func:`~mpcvs.features.points.interaction_estimate`:
        current, desired or mean).
    current_depths : casadi.SX
        The depths in the current matrix (measured, or desired for ``depth="desired"``).
    """

    NAMES: ClassVar[tuple[str, ...]] = ("pixels", "depths", "cMo", "desired_pixels", "desired_depths", "cdMo",
                                        "intrinsics", "moments")
    inputs: tuple[ca.SX, ...]
    view: View
    goal: View
    error: ca.SX
    l_hat: ca.SX
    current_depths: ca.SX

    @classmethod
    def of(cls, features: Task, n: int, interaction: Interaction, depth: str) -> "MeasuredTask":
        r"""The measurement symbols of ``n`` points and the task's error and estimate on them.

        Parameters
        ----------
        features : Task
            The task whose error and interaction matrix are built.
        n : int
            The number of image points.
        interaction : {"current", "desired", "mean"}
            The choice of :math:`\widehat L`.
        depth : {"estimated", "desired"}
            The depths of the current matrix: the measured ones or the goal's.

        Returns
        -------
        MeasuredTask
            The symbols and the expressions on them.
        """
        pixels, depths, cMo = ca.SX.sym("pixels", 2 * n), ca.SX.sym("depths", n), ca.SX.sym("cMo", 4, 4)
        desired_pixels, desired_depths = ca.SX.sym("desired_pixels", 2 * n), ca.SX.sym("desired_depths", n)
        cdMo, intr, moments = ca.SX.sym("cdMo", 4, 4), ca.SX.sym("intrinsics", 5), ca.SX.sym("moments", 5 * n)
        intrinsics = tuple(intr[i] for i in range(5))
        x, y = pixel_to_normalized(pixels[0::2], pixels[1::2], intrinsics)
        xd, yd = pixel_to_normalized(desired_pixels[0::2], desired_pixels[1::2], intrinsics)
        view, goal = View(x, y, depths, cMo, moments), View(xd, yd, desired_depths, cdMo)
        current_depths = depths if depth == "estimated" else desired_depths
        l_hat = interaction_estimate(interaction, features.interaction(view.with_depths(current_depths), goal),
                                     features.interaction(goal, goal))
        return cls((pixels, depths, cMo, desired_pixels, desired_depths, cdMo, intr, moments), view, goal,
                   features.error(view, goal), l_hat, current_depths)

    @property
    def min_depth(self) -> ca.SX:
        """The smallest of ``current_depths``, NaN when any is NaN or infinite (an unusable estimate)."""
        finite = ca.mmin(ca.fabs(self.current_depths) < ca.inf)
        return ca.if_else(finite, ca.mmin(self.current_depths), math.nan)


def qr_pseudo_inverse(l_hat: ca.SX) -> ca.SX:
    r""":math:`\widehat L^{+}` of a matrix of full rank by a QR factorization.

    :math:`\widehat L = QR`, :math:`\widehat L^{+} = R^{-1}Q^T` (as many rows as columns or more,
    least squares), or :math:`\widehat L^T = QR`, :math:`\widehat L^{+} = Q R^{-T}` (fewer,
    minimum norm); Golub and Van Loan, *Matrix Computations*, 4th ed., sec. 5.3 and 5.6.

    Parameters
    ----------
    l_hat : casadi.SX
        (k, m) :math:`\widehat L`, of full rank.

    Returns
    -------
    casadi.SX
        (m, k) :math:`\widehat L^{+}`.
    """
    if l_hat.shape[0] >= l_hat.shape[1]:
        q, r = ca.qr(l_hat)
        return ca.solve(r, q.T)
    q, r = ca.qr(l_hat.T)
    return q @ ca.solve(r.T, ca.SX.eye(r.shape[0]))
