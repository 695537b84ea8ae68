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
    r"""The :class:`~mpcvs.features.lines.Lines` features of detected points (module docstring).

    The line through detected points :math:`i, j` in normalized coordinates :math:`m = A^{-1}
    (u, v, 1)` (:meth:`~mpcvs.camera.PinholeCamera.to_normalized`), as :math:`(\rho, \theta)` by
    the feature's own :meth:`~mpcvs.features.lines.Lines.value`.

    Parameters
    ----------
    pixels : (N, 2) array
        The detected points (mpcvs pixels), every one detected (finite).
    camera : PinholeCamera
        The controller's camera model (its intrinsics map the pixels to normalized coordinates).
    pairs : sequence of (int, int), optional
        The point pairs of the lines, as for :class:`~mpcvs.features.lines.Lines` (default the
        polygon's edges: a tag's four edges).

    Returns
    -------
    numpy.ndarray
        The (2M,) features :math:`(\rho_1, \theta_1, \ldots, \rho_M, \theta_M)`.

    Raises
    ------
    ConfigurationError
        When ``pixels`` is not a finite (N, 2) array (a point was not detected).
    """
    pixels = np.asarray(pixels, dtype=float)
    if pixels.ndim != 2 or pixels.shape[1] != 2 or not np.isfinite(pixels).all():
        raise ConfigurationError(f"pixels = {pixels.tolist()}: must be finite (N, 2) pixels (every point detected)")
    m = camera.to_normalized(pixels)
    view = View(m[:, 0], m[:, 1], np.ones(len(m)), np.full((4, 4), np.nan))
    return np.asarray(Lines(pairs).value(view, view), dtype=float)


def dot_moments(centres: np.ndarray, moments: np.ndarray, blur_sigma: float = 0.0) -> np.ndarray:
    r"""The dots' ellipses in pixels from their tracked centroids and moments, the blur taken off.

    :math:`(m_{20}, m_{11}, m_{02}) = (\mu_{20}/a - \sigma^2,\ \mu_{11}/a,\ \mu_{02}/a - \sigma^2)`
    (module docstring); NaN rows stay NaN.

    Parameters
    ----------
    centres : (N, 2) array
        The dots' centroids :math:`(u_g, v_g)` (mpcvs pixels).
    moments : (N, 3) array
        Their second centred moments over the area, :math:`(\mu_{20}, \mu_{11}, \mu_{02})/a` (px²),
        as :class:`~mpcvs.world.trackers.DotTracker` keeps them in ``moments``.
    blur_sigma : float, optional
        The optical blur's standard deviation :math:`\sigma` (px) (default 0: no blur).

    Returns
    -------
    numpy.ndarray
        The (N, 5) ellipses :math:`(u_g, v_g, m_{20}, m_{11}, m_{02})` (px, px²).
    """
    centres, moments = np.asarray(centres, dtype=float).reshape(-1, 2), np.asarray(moments, dtype=float).reshape(-1, 3)
    s2 = float(blur_sigma) ** 2
    return np.column_stack([centres, moments[:, 0] - s2, moments[:, 1], moments[:, 2] - s2])


def dot_ellipse(centre: np.ndarray, moments: np.ndarray, camera: PinholeCamera, blur_sigma: float = 0.0) -> np.ndarray:
    r"""The ellipse features of a dot from its detected centroid and moments (module docstring).

    :func:`~mpcvs.features.ellipse.ellipse_from_pixels` of :func:`dot_moments` (Chaumette 2004, the
    features of :mod:`mpcvs.features.ellipse`); for a camera without skew :math:`(x_g, y_g) =
    A^{-1}(u_g, v_g, 1)`, :math:`n_{20} = (\mu_{20}/a - \sigma^2)/f_x^2`, :math:`n_{11} =
    (\mu_{11}/a)/(f_x f_y)`, :math:`n_{02} = (\mu_{02}/a - \sigma^2)/f_y^2`.

    Parameters
    ----------
    centre : (2,) array
        The dot's centroid :math:`(u_g, v_g)` (mpcvs pixels).
    moments : (3,) array
        Its second centred moments over the area, :math:`(\mu_{20}, \mu_{11}, \mu_{02})/a` (px²),
        as :class:`~mpcvs.world.trackers.DotTracker` keeps them in ``moments``.
    camera : PinholeCamera
        The controller's camera model (its intrinsics, skew included).
    blur_sigma : float, optional
        The optical blur's standard deviation :math:`\sigma` (px) removed from the second
        moments (default 0: no blur).

    Returns
    -------
    numpy.ndarray
        The (5,) features :math:`(x_g, y_g, n_{20}, n_{11}, n_{02})`.

    Raises
    ------
    ConfigurationError
        When the dot was not detected (non-finite ``centre`` or ``moments``).
    """
    centre, moments = np.asarray(centre, dtype=float).reshape(2), np.asarray(moments, dtype=float).reshape(3)
    if not (np.isfinite(centre).all() and np.isfinite(moments).all()):
        raise ConfigurationError(f"centre = {centre.tolist()}, moments = {moments.tolist()}: the dot was not detected")
    return ellipse_from_pixels(dot_moments(centre, moments, blur_sigma), camera)[0]
