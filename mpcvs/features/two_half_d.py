r"""2.5D (homography-based) visual servoing features, seed 003 Sec. IV-D (eq. 18-22), after Malis,
Chaumette and Boudet.

A reference point :math:`O_i` of the target gives the translation error (eq. 18) and the rotation of
the current camera frame in the desired one gives the rotation error:

.. math::
    e_v = \Big(x_i - x_i^*,\; y_i - y_i^*,\; \ln\frac{z_i}{z_i^*}\Big)^T, \qquad
    e_\omega = \theta u \;\text{ of }\; {}^{c^*}R_c ,

with :math:`z_i/z_i^* = 1/\alpha_i` measurable from the homography (:mod:`mpcvs.vision.homography`)
without knowing :math:`z_i^*`. Their interaction (eq. 19-21) is

.. math::
    \dot e_v = L_v v + L_{v\omega}\,\omega,\qquad \dot e_\omega = L_{\theta u}\,\omega,\qquad
    L_v = -\frac{1}{z_i}\begin{pmatrix}1 & 0 & -x_i\\ 0 & 1 & -y_i\\ 0 & 0 & 1\end{pmatrix},\quad
    L_{v\omega} = \begin{pmatrix} x_i y_i & -(1+x_i^2) & y_i\\ 1+y_i^2 & -x_i y_i & -x_i\\
    -y_i & x_i & 0\end{pmatrix},

(seed 003 writes :math:`-\alpha_i/z_i^*` for :math:`-1/z_i`): the first two rows are the point's
rows of :func:`~mpcvs.features.points.point_interaction_rows`, the third is its depth row
(:func:`~mpcvs.features.points.depth_interaction_rows`) divided by :math:`z_i`. :math:`L_{\theta u}`
is :func:`~mpcvs.features.pose.thetau_interaction` (the PBVS rotation). The 6 x 6 matrix
:math:`\begin{pmatrix} L_v & L_{v\omega}\\ 0 & L_{\theta u}\end{pmatrix}` is block triangular, so the
proportional law :math:`\xi = -k L^{-1} e` *is* the 2.5D law (eq. 22)

.. math:: \omega = -k\,L_{\theta u}^{-1}\theta u = -k\,\theta u,\qquad
          v = -L_v^{-1}\big(k\,e_v + L_{v\omega}\,\omega\big) = -L_v^{-1}\big(k\,e_v - k\,L_{v\omega}\,\theta u\big),

which is seed 003's eq. 22 (the brief of issue 10 prints :math:`- L_{v\omega}\omega`; that sign
would not cancel the coupling term of eq. 19). :math:`L_v` is singular only at :math:`z_i = 0`.
"""

from __future__ import annotations

from typing import Any

from ..backend import ops_for
from ..errors import ConfigurationError
from ..geometry import pose_inverse, thetau_from_rotation
from .base import FeatureSet, View, register_feature
from .points import depth_interaction_rows, point_interaction_rows
from .pose import thetau_interaction

__all__ = ["TwoHalfD", "two_half_d_interaction"]


def two_half_d_interaction(x: Any, y: Any, z: Any, thetau: Any) -> Any:
    r"""The 6 x 6 interaction matrix :math:`\begin{pmatrix} L_v & L_{v\omega}\\ 0 & L_{\theta u}
    \end{pmatrix}` (module docstring) of a reference point at :math:`(x, y, z)` and the rotation
    :math:`\theta u` of :math:`{}^{c^*}R_c` (numbers or symbols).

    Parameters
    ----------
    x, y : float or casadi.SX
        Normalized coordinates of the reference point.
    z : float or casadi.SX
        Its depth (m).
    thetau : numpy.ndarray or casadi.SX, shape (3,)
        :math:`\theta u` of :math:`{}^{c^*}R_c`.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (6, 6)
        The interaction matrix.
    """
    ops = ops_for(x, y, z, thetau)
    row_x, row_y = point_interaction_rows(x, y, z)
    row_z = [c / z for c in depth_interaction_rows(x, y, z)]
    top = ops.matrix([row_x, row_y, row_z])
    return ops.vcat([top, ops.hcat([ops.zeros(3, 3), thetau_interaction(thetau)])])


class TwoHalfD(FeatureSet):
    r"""The 2.5D features :math:`s = (x_i, y_i, \ln z_i, \theta u)` of a reference point ``i``
    (module docstring), :math:`s^* = (x_i^*, y_i^*, \ln z_i^*, 0)`, so that
    :math:`e = s - s^* = (e_v, e_\omega)`.

    The point's coordinates are the measured ones, its depth the depth estimate (with
    ``[estimation] depth = "homography"``, :math:`z_i = z_i^*/\alpha_i` from the homography) and the
    rotation that of the pose estimate (``pose = "homography"``: :math:`{}^{c}R_{c^*}` from the
    homography decomposition). With predicted views (the NMPC's global model) the same expressions
    are the cost residuals.

    Parameters
    ----------
    reference : int
        Index of the reference point among the target points (>= 0).
    selection, weight
        As for :class:`~mpcvs.features.base.FeatureSet`.
    """

    name = "2.5d"
    needs = frozenset({"depth", "pose"})

    def __init__(self, reference: int = 0, *, selection: tuple[int, ...] | None = None, weight: float = 1.0):
        if isinstance(reference, bool) or not isinstance(reference, int) or reference < 0:
            raise ConfigurationError(f"reference = {reference!r}: must be a point index >= 0")
        super().__init__(selection=selection, weight=weight)
        self.reference = reference

    def dimension(self, n_points: int) -> int:
        if self.reference >= n_points:
            raise ConfigurationError(f"reference = {self.reference}: the target has {n_points} points")
        return 6

    def _thetau(self, view: View, goal: View) -> Any:
        cdMc = goal.cMo @ pose_inverse(view.cMo)
        return thetau_from_rotation(cdMc[:3, :3])

    def value(self, view: View, goal: View) -> Any:
        ops = ops_for(view.x, view.z, view.cMo)
        i = self.reference
        return ops.vcat([ops.vector([view.x[i], view.y[i], ops.log(view.z[i])]), self._thetau(view, goal)])

    def desired(self, goal: View) -> Any:
        ops = ops_for(goal.x, goal.z, goal.cMo)
        i = self.reference
        return ops.vector([goal.x[i], goal.y[i], ops.log(goal.z[i]), 0.0, 0.0, 0.0])

    def interaction(self, view: View, goal: View) -> Any:
        i = self.reference
        return two_half_d_interaction(view.x[i], view.y[i], view.z[i], self._thetau(view, goal))

    def settings(self) -> dict[str, Any]:
        return {**super().settings(), "reference": self.reference}


register_feature("2.5d", TwoHalfD, "2.5D features (x, y, ln z/z*, theta u) of Malis et al.")
