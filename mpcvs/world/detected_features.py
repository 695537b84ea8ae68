r"""Feature families from detections: the lines of a tag's edges and the ellipse of a dot.

*Lines.* The tag detector's corners are the intersections of the four edge lines it fitted
(:func:`~mpcvs.world.detectors.refine_quad`), so the line through two consecutive detected corners
is the fitted edge; :func:`detected_lines` gives the :class:`~mpcvs.features.lines.Lines` features
:math:`(\rho_i, \theta_i)` of the detected corners through the feature's own definition
(:meth:`Lines.value` on the view of the normalized pixels): the scenario's ``features = ["lines"]``
with ``[sensor] kind = "image"`` servoes on exactly these.

*Ellipse.* A dot's tracker (:class:`~mpcvs.world.trackers.DotTracker`) measures the centroid and
the second centred moments :math:`\mu_{ij}/a` (px²) of the dot's coverage; the image of a circle
is an ellipse. :func:`dot_moments` takes the optical blur off, in pixels,

.. math::
    (m_{20}, m_{11}, m_{02}) = (\mu_{20}/a - \sigma^2,\ \mu_{11}/a,\ \mu_{02}/a - \sigma^2)

(a Gaussian blur of :math:`\sigma` px adds :math:`\sigma^2` to both second moments of the region's
coverage and nothing to the others): the ellipse ``(u_g, v_g, m20, m11, m02)`` the image sensor
delivers (:attr:`mpcvs.measurement.Measurement.moments`). Its normalized features of
:mod:`mpcvs.features.ellipse` (Chaumette 2004, :math:`s = (x_g, y_g, n_{20}, n_{11}, n_{02})`) are
:func:`~mpcvs.features.ellipse.ellipse_from_pixels` of it (for a camera without skew
:math:`n_{20} = m_{20}/f_x^2`, :math:`n_{11} = m_{11}/(f_x f_y)`, :math:`n_{02} = m_{02}/f_y^2`);
:func:`dot_ellipse` is both for one dot.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..camera import PinholeCamera
from ..errors import ConfigurationError
from ..features.base import View
from ..features.ellipse import ellipse_from_pixels
from ..features.lines import Lines

__all__ = ["detected_lines", "dot_ellipse", "dot_moments"]


def detected_lines(pixels: np.ndarray, camera: PinholeCamera,
                   pairs: Sequence[tuple[int, int]] | None = None) -> np.ndarray:
    """The :class:`~mpcvs.features.lines.Lines` features (2M,) of the detected points ``pixels``
    (N, 2) through the controller's ``camera`` (module docstring); ``pairs`` as for
    :class:`Lines` (default the polygon's edges: a tag's four edges)."""
    pixels = np.asarray(pixels, dtype=float)
    if pixels.ndim != 2 or pixels.shape[1] != 2 or not np.isfinite(pixels).all():
        raise ConfigurationError(f"pixels = {pixels.tolist()}: must be finite (N, 2) pixels (every point detected)")
    m = camera.to_normalized(pixels)
    view = View(m[:, 0], m[:, 1], np.ones(len(m)), np.full((4, 4), np.nan))
    return np.asarray(Lines(pairs).value(view, view), dtype=float)


def dot_moments(centres: np.ndarray, moments: np.ndarray, blur_sigma: float = 0.0) -> np.ndarray:
    """The dots' ellipses in pixels ``(u_g, v_g, m20, m11, m02)`` (N, 5) from the tracked centroids
    ``centres`` (N, 2; px) and moments ``(mu20, mu11, mu02) / a`` (N, 3; px²), the blur of
    ``blur_sigma`` px taken off (module docstring); NaN rows stay NaN."""
    centres, moments = np.asarray(centres, dtype=float).reshape(-1, 2), np.asarray(moments, dtype=float).reshape(-1, 3)
    s2 = float(blur_sigma) ** 2
    return np.column_stack([centres, moments[:, 0] - s2, moments[:, 1], moments[:, 2] - s2])


def dot_ellipse(centre: np.ndarray, moments: np.ndarray, camera: PinholeCamera, blur_sigma: float = 0.0) -> np.ndarray:
    """The ellipse features ``(x_g, y_g, n20, n11, n02)`` of a dot from its detected centroid
    ``centre`` (px) and moments ``(mu20, mu11, mu02) / a`` (px²) (module docstring)."""
    centre, moments = np.asarray(centre, dtype=float).reshape(2), np.asarray(moments, dtype=float).reshape(3)
    if not (np.isfinite(centre).all() and np.isfinite(moments).all()):
        raise ConfigurationError(f"centre = {centre.tolist()}, moments = {moments.tolist()}: the dot was not detected")
    return ellipse_from_pixels(dot_moments(centre, moments, blur_sigma), camera)[0]
