r"""Detectors: find the target's features in a camera frame, with correspondences from the image.

Every detector has the same small interface: ``reset()``, then ``detect(image)`` once per frame,
which fills ``pixels`` (N, 2; NaN where a feature is not found), ``visible`` (N,) and
``confidence`` (N,, in [0, 1], 0 where not found) for the N target points, in mpcvs's pixel
convention (the image is :math:`[0, W] \times [0, H]`; OpenCV's pixel centre :math:`i` is
:math:`i + 1/2` here). Which detected feature is which target point comes from the image only
(a tag's id and corner index, the tracked identity of a dot), never from the simulator's truth.

:class:`AprilTagDetector` finds AprilTags of family 36h11 with OpenCV's ``cv2.aruco.ArucoDetector``
(a quad detector with bit decoding, Garrido-Jurado et al. 2014; the family of Olson 2011) and
refines the corners to sub-pixel accuracy by fitting the tag's four outer edges
(:func:`refine_quad`; measured on rendered tags at 640 x 480: about 0.04 px RMS against about 0.15
px with OpenCV's ``CORNER_REFINE_SUBPIX``, whose window sees the tag's inner bits). Each corner of
tag ``id`` maps to a target point through a ``layout`` (``{id: (i0, i1, i2, i3)}``, corners
top-left, top-right, bottom-right, bottom-left of the marker image). Like a tracker, it searches
first a window around where the tags were in the previous frame (grown by ``search_margin``) and the
whole frame only when a tag is missing there; each search is a fast pass (one threshold window) and,
if a tag is still missing, OpenCV's thorough default. A corner's confidence is ``min(1, s /
confident_side)`` for the shortest side ``s`` (px) of its tag: the refinement rests on the edge
pixels around the corner.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import cv2
import numpy as np

from ..errors import ConfigurationError
from ..validation import check_integer, check_number

__all__ = ["FeatureDetector", "AprilTagDetector", "refine_quad", "to_opencv", "from_opencv"]

#: mpcvs pixel = OpenCV pixel + this (pixel i covers [i, i + 1] in mpcvs, is centred at i in OpenCV).
HALF_PIXEL = 0.5


def to_opencv(pixels: np.ndarray) -> np.ndarray:
    """Convert mpcvs pixels to OpenCV pixel coordinates, :math:`p_{cv} = p - 1/2`.

    Parameters
    ----------
    pixels : array_like
        Points in mpcvs pixels (pixel :math:`i` covers :math:`[i, i + 1]`), any shape ending in 2.

    Returns
    -------
    numpy.ndarray
        The same points in OpenCV's convention (pixel :math:`i` centred at :math:`i`), float32 for
        OpenCV's trackers.
    """
    return (np.asarray(pixels, dtype=float) - HALF_PIXEL).astype(np.float32)


def from_opencv(points: np.ndarray) -> np.ndarray:
    """Convert OpenCV pixel coordinates to mpcvs pixels, :math:`p = p_{cv} + 1/2`.

    Parameters
    ----------
    points : array_like
        Points in OpenCV's convention (pixel :math:`i` centred at :math:`i`).

    Returns
    -------
    numpy.ndarray
        The same points in mpcvs pixels (float).
    """
    return np.asarray(points, dtype=float) + HALF_PIXEL


class FeatureDetector:
    """The interface of the detectors and trackers (module docstring).

    Parameters
    ----------
    n_points : int
        Number N of target points (at least 1).

    Attributes
    ----------
    n : int
        Number of target points.
    pixels : (N, 2) array
        After :meth:`detect`: each target point's feature (mpcvs pixels), NaN where not found.
    visible : (N,) bool array
        After :meth:`detect`: which target points were found.
    confidence : (N,) array
        After :meth:`detect`: each feature's confidence in [0, 1] (0 where not found).
    """

    name = "detector"

    def __init__(self, n_points: int):
        self.n = check_integer("n_points", n_points, minimum=1)
        self.pixels = np.full((self.n, 2), np.nan)
        self.visible = np.zeros(self.n, dtype=bool)
        self.confidence = np.zeros(self.n)

    def reset(self) -> None:
        """Forget every previous frame."""
        self._clear()

    def _clear(self) -> None:
        self.pixels.fill(np.nan)
        self.visible.fill(False)
        self.confidence.fill(0.0)

    def detect(self, image: np.ndarray) -> None:  # pragma: no cover - interface
        """Find the features in one frame and fill ``pixels``, ``visible`` and ``confidence``.

        Parameters
        ----------
        image : (H, W) uint8 array
            The grey camera frame.
        """
        raise NotImplementedError

    def settings(self) -> dict[str, object]:
        """The detector's settings, for a run's metadata.

        Returns
        -------
        dict
            ``{"detector": name}`` and the detector's own options.
        """
        return {"detector": self.name}


def _check_layout(layout: Mapping[int, Sequence[int]], n_points: int) -> dict[int, np.ndarray]:
    out: dict[int, np.ndarray] = {}
    seen: set[int] = set()
    for tag, corners in layout.items():
        check_integer("detector.layout tag id", tag, minimum=0)
        idx = np.asarray(corners)
        if idx.shape != (4,) or not np.issubdtype(idx.dtype, np.integer) or idx.min() < 0 or idx.max() >= n_points \
                or seen & set(idx.tolist()):
            raise ConfigurationError(f"detector.layout[{tag}] = {list(corners)!r}: must be 4 distinct target point "
                                     f"indices in [0, {n_points}) not used by another tag")
        seen |= set(idx.tolist())
        out[int(tag)] = idx
    if not out:
        raise ConfigurationError(f"detector.layout = {dict(layout)!r}: needs at least one tag")
    return out


NEXT, PREVIOUS = np.array([1, 2, 3, 0]), np.array([3, 0, 1, 2])
EDGE_SAMPLES = np.linspace(0.15, 0.85, 16)


def refine_quad(image: np.ndarray, quad: np.ndarray, *, samples: int = 16, reach: float | None = None) -> np.ndarray:
    r"""Refine the corners of a dark convex quadrilateral on a bright surround by fitting its edges.

    The corners are the intersections of the four edges fitted to sub-pixel edge points (OpenCV
    pixel coordinates in and out).

    Along each side, ``samples`` normals (away from the corners) are sampled by bilinear
    interpolation (``cv2.remap``) over :math:`\pm` ``reach`` px (by default 0.7 of a cell of an
    8-cell tag on the shortest side, at most 6 px, so that a profile sees the outer edge only); each
    normal's edge point is where the profile crosses the middle of its dark and bright levels (the
    midpoint of a symmetric blur of a step); a line is fitted to the points of each side (total
    least squares) and adjacent lines are intersected (homogeneous cross products). Projective
    images of straight edges are straight, so this is exact for a pinhole camera up to the noise and
    the sampling; it is the edge-fit refinement of the AprilTag detectors (Olson 2011, sec. 2.2).

    Parameters
    ----------
    image : (H, W) array
        The grey frame.
    quad : (4, 2) array
        The corners to refine (OpenCV pixel coordinates), in order around the quadrilateral.
    samples : int, optional
        Number of normals sampled along each side (default 16).
    reach : float or None, optional
        Half length (px) of each normal's profile (default None: 0.7 of a cell of an 8-cell tag
        on the shortest side, at most 6 px).

    Returns
    -------
    numpy.ndarray
        The (4, 2) refined corners (OpenCV pixel coordinates); ``quad`` unchanged when a side is
        shorter than 4 px, a side has fewer than 4 edge points, two adjacent edges are parallel or
        a corner would move by more than ``reach``.
    """
    quad = np.asarray(quad, dtype=float).reshape(4, 2)
    sides = quad[NEXT] - quad
    lengths = np.sqrt((sides * sides).sum(axis=1))
    shortest = lengths.min()
    if shortest < 4.0:
        return quad
    reach = min(6.0, 0.7 * shortest / 8.0) if reach is None else reach
    normal = np.column_stack([sides[:, 1], -sides[:, 0]]) / lengths[:, None]
    outward = ((normal * (quad - quad.mean(axis=0))).sum(axis=1) < 0)
    normal[outward] *= -1.0
    s = np.linspace(0.15, 0.85, samples) if samples != EDGE_SAMPLES.size else EDGE_SAMPLES
    offsets = np.arange(-reach, reach + 1e-9, 0.5)
    base = quad[:, None, :] + s[None, :, None] * sides[:, None, :]  # (4, M, 2)
    grid = base[:, :, None, :] + offsets[None, None, :, None] * normal[:, None, None, :]  # (4, M, S, 2)
    h, w = image.shape[:2]
    x0 = min(max(int(quad[:, 0].min() - reach) - 2, 0), w - 1)
    y0 = min(max(int(quad[:, 1].min() - reach) - 2, 0), h - 1)
    x1 = max(min(int(quad[:, 0].max() + reach) + 3, w), x0 + 1)
    y1 = max(min(int(quad[:, 1].max() + reach) + 3, h), y0 + 1)
    patch = image[y0:y1, x0:x1].astype(np.float32)
    flat = grid.reshape(-1, 1, 2).astype(np.float32)
    flat -= np.float32([x0, y0])
    values = cv2.remap(patch, flat[..., 0], flat[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    n_off = len(offsets)
    values = values.reshape(-1, n_off)  # one row per normal
    dark, bright = values.min(axis=1), values.max(axis=1)
    mid = (dark + bright) * 0.5
    first = np.argmax(values >= mid[:, None], axis=1)  # the first sample (from inside) at or above the middle
    ok = (first > 0) & (bright - dark > 10.0)
    j = np.maximum(first, 1)
    rows = np.arange(len(j)) * n_off + j
    v1 = values.ravel()[rows]
    v0 = values.ravel()[rows - 1]
    step = np.where(ok, v1 - v0, 1.0)
    d = offsets[j - 1] + 0.5 * np.where(ok, (mid - v0) / step, 0.5)
    points = base + d.reshape(4, -1, 1) * normal[:, None, :]
    weight = ok.reshape(4, -1).astype(float)
    count = weight.sum(axis=1)
    if count.min() < 4:
        return quad
    mean = (weight[..., None] * points).sum(axis=1) / count[:, None]
    q = (points - mean[:, None, :]) * np.sqrt(weight)[..., None]
    qx, qy = q[..., 0], q[..., 1]
    angle = 0.5 * np.arctan2(2.0 * (qx * qy).sum(axis=1), (qx * qx).sum(axis=1) - (qy * qy).sum(axis=1))
    a, b = -np.sin(angle), np.cos(angle)
    c = -(a * mean[:, 0] + b * mean[:, 1])
    # corner i is on sides i - 1 and i: the cross product of the two lines
    ap, bp, cp = a[PREVIOUS], b[PREVIOUS], c[PREVIOUS]
    cz = ap * b - bp * a
    if np.abs(cz).min() < 1e-12:
        return quad
    corners = np.column_stack([(bp * c - cp * b) / cz, (cp * a - ap * c) / cz])
    if np.abs(corners - quad).max() > reach:  # the fit went astray
        return quad
    return corners


#: The fast pass thresholds with one adaptive window (px); the thorough pass with OpenCV's default
#: windows (3, 13, 23): about 1 ms against about 3 ms for a 640 x 480 frame.
FAST_THRESHOLD_WINDOW = 13


def _aruco_detector(threshold_window: int | None) -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE  # refine_quad refines
    params.minDistanceToBorder = 0  # (default 3) a tag whose quiet zone reaches the border is still a tag
    if threshold_window is not None:
        params.adaptiveThreshWinSizeMin = params.adaptiveThreshWinSizeMax = threshold_window
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), params)


class AprilTagDetector(FeatureDetector):
    """AprilTag 36h11 corners with sub-pixel refinement (module docstring).

    Parameters
    ----------
    n_points : int
        Number of target points.
    layout : mapping tag id -> 4 target point indices
        The target points of each tag's corners, top-left, top-right, bottom-right, bottom-left of
        the marker image; distinct indices in ``[0, n_points)``, at least one tag.
    search_margin : float
        The search window is the previous frame's bounding box of the tags grown by this fraction of
        its size on every side (plus 8 px); 0 turns the window off (whole frame every time).
    confident_side : float
        Side (px) from which a corner's confidence is 1.
    """

    name = "apriltag"

    def __init__(self, n_points: int, layout: Mapping[int, Sequence[int]], *, search_margin: float = 0.5,
                 confident_side: float = 20.0):
        super().__init__(n_points)
        self.layout = _check_layout(layout, self.n)
        self.search_margin = check_number("detector.search_margin", search_margin, minimum=0.0, maximum=10.0)
        self.confident_side = check_number("detector.confident_side", confident_side, positive=True)
        self._fast = _aruco_detector(FAST_THRESHOLD_WINDOW)
        self._thorough = _aruco_detector(None)
        self._window: tuple[int, int, int, int] | None = None

    def reset(self) -> None:
        super().reset()
        self._window = None

    def edge_lines(self) -> dict[int, np.ndarray]:
        r"""The four edge lines of every tag found in the last frame.

        ``{id: (4, 3)}`` homogeneous lines :math:`l_i = p_i \times p_{i+1}` through consecutive
        corners (mpcvs pixels, normalized so that :math:`l \cdot (u, v, 1)` is the signed distance
        in pixels): the lines that :func:`refine_quad` fitted, whose intersections are the corners.

        Returns
        -------
        dict of int to numpy.ndarray
            For each tag whose four corners are visible, its (4, 3) lines; edge :math:`i` joins
            corners :math:`i` and :math:`i + 1` (mod 4).
        """
        lines = {}
        for tag, idx in self.layout.items():
            if self.visible[idx].all():
                p = np.column_stack([self.pixels[idx], np.ones(4)])
                l = np.cross(p, p[NEXT])
                lines[tag] = l / np.linalg.norm(l[:, :2], axis=1, keepdims=True)
        return lines

    def settings(self) -> dict[str, object]:
        """The detector's settings, for a run's metadata.

        Returns
        -------
        dict
            ``detector`` (``"apriltag"``), ``tags`` (the sorted ids), ``search_margin`` and
            ``confident_side``.
        """
        return {"detector": self.name, "tags": sorted(self.layout), "search_margin": self.search_margin,
                "confident_side": self.confident_side}

    def _search(self, image: np.ndarray, window: tuple[int, int, int, int] | None,
                detector: cv2.aruco.ArucoDetector) -> dict[int, np.ndarray]:
        x0, y0, x1, y1 = window or (0, 0, image.shape[1], image.shape[0])
        corners, ids, _ = detector.detectMarkers(np.ascontiguousarray(image[y0:y1, x0:x1]))
        found: dict[int, np.ndarray] = {}
        if ids is not None:
            for c, tag in zip(corners, ids.ravel().tolist()):
                if tag in self.layout and tag not in found:  # a duplicate id is not trusted twice
                    found[tag] = refine_quad(image, c.reshape(4, 2).astype(float) + (x0, y0))
        return found

    def detect(self, image: np.ndarray) -> None:
        """Find the tags in a frame and fill ``pixels``, ``visible``, ``confidence``.

        The window around the previous frame's tags first (a fast pass), then the whole frame (a
        fast pass, then OpenCV's thorough default) while a tag of the layout is missing; the
        result with the most tags is kept (module docstring).

        Parameters
        ----------
        image : (H, W) uint8 array
            The grey camera frame.
        """
        passes = [(self._window, self._fast)] if self._window is not None else []
        found: dict[int, np.ndarray] = {}
        for window, detector in passes + [(None, self._fast), (None, self._thorough)]:
            more = self._search(image, window, detector)
            found = more if len(more) > len(found) else found
            if len(found) == len(self.layout):
                break
        self._clear()
        if not found:
            self._window = None
            return
        for tag, quad in found.items():
            idx = self.layout[tag]
            self.pixels[idx] = from_opencv(quad)
            self.visible[idx] = True
            side = np.linalg.norm(quad - np.roll(quad, -1, axis=0), axis=1).min()
            self.confidence[idx] = min(1.0, side / self.confident_side)
        if self.search_margin > 0:
            quads = np.concatenate(list(found.values()))
            lo, hi = quads.min(axis=0), quads.max(axis=0)
            grow = self.search_margin * (hi - lo) + 8.0
            h, w = image.shape[:2]
            self._window = (int(max(lo[0] - grow[0], 0)), int(max(lo[1] - grow[1], 0)),
                            int(min(hi[0] + grow[0] + 1, w)), int(min(hi[1] + grow[1] + 1, h)))
