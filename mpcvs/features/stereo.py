r"""Image points seen by a stereo rig (seed 002, "IBVS with a stereo vision system").

A rig of two cameras rigidly linked to the sensor frame: here the sensor frame is the left camera
(the camera the plant moves and the sensor measures) and the right camera is at the constant pose
:math:`{}^{l}M_r` (a baseline :math:`b` along :math:`x` by default). A 3-D point is seen in both
images, :math:`s = (x_l, x_r)`, and each camera's point rows
(:func:`~mpcvs.features.points.point_interaction_matrix`) act on the twist expressed in its own
frame, so the spatial motion transforms :math:`{}^{l}V_s = I` and
:math:`{}^{r}V_l` (:func:`~mpcvs.geometry.twist_transform` of :math:`{}^{r}M_l`) bring them to the
sensor frame:

.. math:: \dot s = \begin{pmatrix} L_{x_l}\,{}^{l}V_s \\ L_{x_r}\,{}^{r}V_s\end{pmatrix} v_s,
          \qquad {}^{a}V_b = \begin{pmatrix} R & [t]_\times R \\ 0 & R\end{pmatrix}.

The 4 x 6 matrix of one point has rank 3 (the epipolar constraint links its two projections); two
points give rank 5 and three points rank 6 (seed 002). The right image is computed from the points
of the left camera at their estimated depths (a rig triangulates them; with ``depth = "true"`` they
are the simulator's points), so the pixel noise of the right camera is not simulated.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..backend import ops_for
from ..errors import ConfigurationError
from ..geometry import pose_inverse, twist_transform
from .base import FeatureSet, View, register_feature
from .points import point_interaction_matrix, stack_points

__all__ = ["StereoPoints", "stereo_views"]


def stereo_views(view: View, lMr: np.ndarray) -> tuple[View, View]:
    """The left view itself and the right camera's view of the same points (numbers or symbols).

    Parameters
    ----------
    view : View
        The left camera's view.
    lMr : numpy.ndarray, shape (4, 4)
        Pose of the right camera in the left camera's frame.

    Returns
    -------
    left, right : View
        The two views.
    """
    ops = ops_for(view.x, view.z)
    rMl = pose_inverse(lMr)
    X, Y, Z = view.x * view.z, view.y * view.z, view.z
    xr = rMl[0, 0] * X + rMl[0, 1] * Y + rMl[0, 2] * Z + rMl[0, 3]
    yr = rMl[1, 0] * X + rMl[1, 1] * Y + rMl[1, 2] * Z + rMl[1, 3]
    zr = rMl[2, 0] * X + rMl[2, 1] * Y + rMl[2, 2] * Z + rMl[2, 3]
    right_cMo = ops.matrix(rMl.tolist()) @ view.cMo if ops.symbolic else rMl @ view.cMo
    return view, View(xr / zr, yr / zr, zr, right_cMo)


class StereoPoints(FeatureSet):
    r""":math:`s = (x_{l,1}, y_{l,1}, \dots, x_{r,1}, y_{r,1}, \dots)` (4N) and the stacked matrix
    of the module docstring.

    Parameters
    ----------
    baseline : float
        Distance (m) of the right camera along the left camera's x axis (> 0), when ``right_pose``
        is not given.
    right_pose : (4, 4) array or None
        :math:`{}^{l}M_r`, the right camera in the left camera's frame.
    selection, weight
        As for :class:`~mpcvs.features.base.FeatureSet`.
    """

    name = "stereo-points"
    needs = frozenset({"depth"})

    def __init__(self, baseline: float = 0.1, right_pose: Any = None, *, selection: tuple[int, ...] | None = None,
                 weight: float = 1.0):
        super().__init__(selection=selection, weight=weight)
        if right_pose is None:
            if isinstance(baseline, bool) or not isinstance(baseline, (int, float)) or not np.isfinite(baseline) \
                    or not baseline > 0:
                raise ConfigurationError(f"baseline = {baseline!r}: must be a finite distance > 0 (m)")
            right_pose = np.eye(4)
            right_pose[0, 3] = float(baseline)
        pose = np.asarray(right_pose, dtype=float)
        if pose.shape != (4, 4) or not np.isfinite(pose).all() or not np.allclose(pose[3], [0, 0, 0, 1]) \
                or not np.allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-9) \
                or np.linalg.det(pose[:3, :3]) <= 0 or np.linalg.norm(pose[:3, 3]) == 0:
            raise ConfigurationError(f"right_pose = {right_pose!r}: must be a 4x4 rigid pose with a non-zero baseline")
        self.lMr = pose
        self._rVl = twist_transform(pose_inverse(pose))

    def dimension(self, n_points: int) -> int:
        return 4 * n_points

    def value(self, view: View, goal: View) -> Any:
        ops = ops_for(view.x, view.z)
        left, right = stereo_views(view, self.lMr)
        return ops.vcat([stack_points(left.x, left.y), stack_points(right.x, right.y)])

    def interaction(self, view: View, goal: View) -> Any:
        ops = ops_for(view.x, view.z)
        left, right = stereo_views(view, self.lMr)
        r_v_l = ops.matrix(self._rVl.tolist()) if ops.symbolic else self._rVl
        return ops.vcat([point_interaction_matrix(left.x, left.y, left.z),
                         point_interaction_matrix(right.x, right.y, right.z) @ r_v_l])

    def settings(self) -> dict[str, Any]:
        return {**super().settings(), "right_pose": self.lMr.tolist()}


register_feature("stereo-points", StereoPoints, "the points seen by both cameras of a stereo rig")
