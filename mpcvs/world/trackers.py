r"""Trackers: features followed from frame to frame (the interface of :mod:`mpcvs.world.detectors`).

:class:`DotTracker` follows dark dots on a bright surface, ViSP's ``vpDot2`` idea: each dot is
searched in its own window around where it is predicted (its last position plus its last image
motion), with no pass over the whole frame: the window is thresholded at the level midway between
the dot and its surround in the previous frame, its blobs are the outer boundaries of
``cv2.findContours`` (two levels, so that a dot inside a hole of a dark region counts), and the dot
takes the nearest blob of a consistent area that neither the window nor the image cuts and no other
dot took this frame. The window grows (doubling, up to the whole image) while the dot is lost, and
the whole image is searched again (Otsu's threshold and ``cv2.connectedComponentsWithStats``) when
every dot is lost. The centre is the centroid of the dot's *coverage* :math:`w = \mathrm{clip}((b -
I)/(b - d), 0, 1)` (``b``, ``d`` the bright and dark levels around and inside the dot) over the
dilated blob, the first moments of the grey levels: with a box-filtered (anti-aliased) image and a
symmetric blur it is the centroid of the dot's image region, to a small fraction of a pixel, where a
binary centroid is quantized. The second centred moments of the same weights divided by the area,
:math:`n_{ij} = \mu_{ij}/a` in pixels², are kept in ``moments`` (the ellipse features of
:mod:`mpcvs.features.ellipse` in normalized coordinates are :math:`n_{20}/f_x^2`, :math:`n_{11}/(f_x
f_y)`, :math:`n_{02}/f_y^2` for a camera without skew, less :math:`\sigma^2` of a blur). Which dot
is which is told at the first detection, without the simulator's truth: the dots are ordered by
their angle around their mean (increasing, the order of the target points of
:func:`mpcvs.square_target` and :func:`mpcvs.circle_target` seen from the front), starting at the
one largest against its two neighbours (the texture of :func:`mpcvs.world.render.dots_texture` draws
the first dot larger). Note that the centroid of the image of a circle is the centre of the image
ellipse, which is not the image of the circle's centre (the difference grows with the tilt and the
size of the dot; the tests bound it).

:class:`KltTracker` follows corners with pyramidal Lucas-Kanade (``cv2.calcOpticalFlowPyrLK``;
Bouguet 2000), initialised by a detector and re-initialised by it for every feature it loses; a
forward-backward check (track back to the previous frame, Kalal et al. 2010) rejects bad tracks,
a feature's confidence is :math:`\exp(-e_{fb} / \text{fb\_threshold})`, and ``cv2.cornerSubPix``
puts each track back on its corner (the flow of a window follows the window's texture, which
drifts from the corner as the view turns and scales).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..validation import check_integer, check_number
from .detectors import HALF_PIXEL, FeatureDetector, from_opencv, to_opencv

__all__ = ["DotTracker", "KltTracker"]

#: The 256 grey levels: the coverage table's argument.
_GREY_LEVELS = np.arange(256, dtype=float)
_SQUARES: dict[int, np.ndarray] = {}


def _square(half: int) -> np.ndarray:
    """The (2 half + 1)-square structuring element of ``cv2.dilate``, built once per size."""
    kernel = _SQUARES.get(half)
    if kernel is None:
        kernel = _SQUARES[half] = np.ones((2 * half + 1, 2 * half + 1), np.uint8)
    return kernel


class DotTracker(FeatureDetector):
    r"""Dark dots tracked in windows (module docstring).

    Parameters
    ----------
    n_points : int
        Number of dots (target points).
    window_scale : float
        The search window's half size is this times the dot's last bounding-box size (plus 4 px).
    min_area : int
        Blobs smaller than this (pixels) are not dots.
    area_change : float
        A blob is the same dot when its area is within this factor of the last one.
    min_contrast : float
        Grey levels between the dot and its surround from which the confidence is 1.

    Attributes
    ----------
    moments : (N, 3) array
        After :meth:`detect`: each dot's second centred moments over its area,
        :math:`(\mu_{20}, \mu_{11}, \mu_{02})/a` (px²), NaN before the first detection.
    """

    name = "dots"

    def __init__(self, n_points: int, *, window_scale: float = 1.0, min_area: int = 6, area_change: float = 2.5,
                 min_contrast: float = 40.0):
        super().__init__(n_points)
        self.window_scale = check_number("detector.window_scale", window_scale, positive=True, maximum=20.0)
        self.min_area = check_integer("detector.min_area", min_area, minimum=1)
        self.area_change = check_number("detector.area_change", area_change, minimum=1.0)
        self.min_contrast = check_number("detector.min_contrast", min_contrast, positive=True)
        self.moments = np.full((self.n, 3), np.nan)
        self._area = np.zeros(self.n)
        self._extent = np.zeros(self.n)
        self._grow = np.ones(self.n)
        self._last = np.full((self.n, 2), np.nan)  # where each dot was last seen
        self._velocity = np.zeros((self.n, 2))  # its image motion over the last frame (px)
        self._level = np.zeros(self.n)  # its threshold (grey level)
        self._started = False

    def reset(self) -> None:
        super().reset()
        self.moments.fill(np.nan)
        self._started = False

    def settings(self) -> dict[str, object]:
        """The tracker's settings, for a run's metadata.

        Returns
        -------
        dict
            ``detector`` (``"dots"``), ``window_scale``, ``min_area`` and ``area_change``.
        """
        return {"detector": self.name, "window_scale": self.window_scale, "min_area": self.min_area,
                "area_change": self.area_change}

    @staticmethod
    def _blobs(patch: np.ndarray) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, float]:
        level, binary = cv2.threshold(patch, 0, 255, cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU)
        count, labels, stats, centroids = cv2.connectedComponentsWithStats(binary, connectivity=8)
        return count, labels, stats, centroids, level

    @staticmethod
    def _coverage(grey: np.ndarray, blob: np.ndarray, free: np.ndarray | None, pad: int,
                  origin: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, float, float, float] | None:
        """Coverage centroid (mpcvs pixels), moments, area, contrast and dark level of the dot
        ``blob`` (uint8 0/1 mask of the region ``grey`` whose top-left pixel is ``origin``; ``free``
        marks the bright surround, not another dot, None: every pixel off the blob), over the blob
        dilated by ``pad``.

        The coverage of each grey level is read from a 256-entry table (one ``cv2.LUT``), the
        pixels outside the dilated blob or on another dot given the level 255 (coverage 0)."""
        grown = cv2.dilate(blob, _square(pad))
        near = cv2.dilate(blob, _square(1))
        if free is None:  # grown & ~blob & ~near and grown & (~blob | blob)
            ring, keep = cv2.subtract(grown, near), grown
        else:
            ring, keep = cv2.subtract(grown & free, near), grown & (free | blob)
        # the surround (ring), off the dot's edge: an empty one has mean 0, no contrast
        dark, bright = cv2.mean(grey, blob)[0], cv2.mean(grey, ring)[0]
        contrast = bright - dark
        if contrast <= 0:
            return None
        table = np.interp(_GREY_LEVELS, (dark, bright), (1.0, 0.0)).astype(np.float32)  # clip((b - I)/(b - d), 0, 1)
        keep -= 1  # 0 where kept, 255 elsewhere: the level of coverage 0
        m = cv2.moments(cv2.LUT(grey | keep, table))
        area = m["m00"]
        if area <= 0:
            return None
        centre = np.array([m["m10"] / area + origin[0] + HALF_PIXEL, m["m01"] / area + origin[1] + HALF_PIXEL])
        moments = np.array([m["mu20"] / area, m["mu11"] / area, m["mu02"] / area])
        return centre, moments, area, contrast, dark

    def _measure(self, image: np.ndarray, labels: np.ndarray, label: int,
                 stats: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float, float] | None:
        """:meth:`_coverage` of the connected component ``label`` of the whole frame."""
        x, y, w, h, _ = stats[label]
        pad = 2 + max(w, h) // 8
        lh, lw = labels.shape
        x0, y0, x1, y1 = max(x - pad, 0), max(y - pad, 0), min(x + w + pad, lw), min(y + h + pad, lh)
        near = labels[y0:y1, x0:x1]
        return self._coverage(image[y0:y1, x0:x1], (near == label).view(np.uint8), (near == 0).view(np.uint8),
                              pad, (x0, y0))

    def _accept(self, i: int, result: tuple[np.ndarray, np.ndarray, float, float, float]) -> None:
        centre, moments, area, contrast, dark = result
        previous = float(self._area[i])
        if self._grow[i] == 1.0 and previous > 0:
            np.subtract(centre, self._last[i], out=self._velocity[i])
        else:
            self._velocity[i] = 0.0
        self.pixels[i] = centre
        self.moments[i] = moments
        self.visible[i] = True
        change = abs(math.log(area / previous)) if previous > 0 else 0.0
        self.confidence[i] = min(1.0, contrast / self.min_contrast) * math.exp(-change)
        self._area[i] = area
        n20, _, n02 = moments.tolist()
        self._extent[i] = 2.0 * math.sqrt(max(n20, n02) * 4.0)  # the ellipse's larger axis
        self._level[i] = dark + contrast / 2  # the next frame's threshold: midway between dot and surround
        self._grow[i] = 1.0
        self._last[i] = centre

    def _initialise(self, image: np.ndarray) -> None:
        count, labels, stats, _, _ = self._blobs(image)
        h, w = image.shape
        found = []
        for label in range(1, count):
            x, y, bw, bh, area = stats[label]
            if area >= self.min_area and x > 0 and y > 0 and x + bw < w and y + bh < h:
                result = self._measure(image, labels, label, stats)
                if result is not None:
                    found.append(result)
        if len(found) < self.n:
            return
        found = sorted(found, key=lambda r: -r[2])[:self.n]  # the n largest blobs
        centres = np.array([r[0] for r in found])
        mean = centres.mean(axis=0)
        angle = np.arctan2(centres[:, 1] - mean[1], centres[:, 0] - mean[0])
        order = np.argsort(angle)
        area = np.array([found[j][2] for j in order])
        # the first dot is the one largest against its two neighbours (their geometric mean cancels
        # a linear change of the image scale across the target: perspective)
        relative = area / np.sqrt(np.roll(area, 1) * np.roll(area, -1)) if self.n >= 3 else area
        order = np.roll(order, -int(np.argmax(relative)))
        self._area.fill(0.0)
        self._grow.fill(1.0)
        for i, j in enumerate(order):
            self._accept(i, found[j])
        self._started = True

    def _find(self, image: np.ndarray, i: int, taken: list[tuple[float, float]]
              ) -> tuple[np.ndarray, np.ndarray, float, float, float] | None:
        """Dot ``i`` in its window around its predicted position: the blobs below its threshold
        (``cv2.findContours`` of the window's binary image), the nearest of a consistent area that
        neither the window nor the image cuts and no dot of this frame took (``taken``: their
        centres in OpenCV pixels), then its coverage."""
        h, w = image.shape
        px, py = (self._last[i] + self._velocity[i]).tolist()
        cx, cy = px - HALF_PIXEL, py - HALF_PIXEL  # the prediction, in OpenCV pixels
        extent = float(self._extent[i])
        half = float(self._grow[i]) * (self.window_scale * extent + 4.0) + extent / 2
        x0, y0 = max(math.floor(cx - half), 0), max(math.floor(cy - half), 0)
        x1, y1 = min(math.ceil(cx + half) + 1, w), min(math.ceil(cy + half) + 1, h)
        if x1 - x0 < 3 or y1 - y0 < 3:
            return None
        level = float(self._level[i])
        _, binary = cv2.threshold(image[y0:y1, x0:x1], level, 1, cv2.THRESH_BINARY_INV)
        # two levels: a dot inside a hole of a dark region (the background around a texture) is an
        # outer boundary too
        contours, hierarchy = cv2.findContours(binary, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
        if hierarchy is None:
            return None
        smallest, largest = self._area[i] / self.area_change, self._area[i] * self.area_change
        best, best_distance, rects = None, math.inf, []
        for contour, links in zip(contours, hierarchy[0].tolist()):
            if links[3] >= 0:
                continue  # a hole's boundary
            bx, by, bw, bh = cv2.boundingRect(contour)
            rects.append((bx, by, bx + bw, by + bh))
            if (bx == 0 and x0 > 0) or (by == 0 and y0 > 0) or (bx + bw == x1 - x0 and x1 < w) or \
                    (by + bh == y1 - y0 and y1 < h):
                continue  # cut by the window
            gx, gy = bx + x0, by + y0
            if gx == 0 or gy == 0 or gx + bw == w or gy + bh == h:
                continue  # cut by the image
            m = cv2.moments(contour)
            area = m["m00"] + cv2.arcLength(contour, True) / 2 + 1  # the pixels inside the boundary pixels' polygon
            if area < self.min_area or not smallest <= area <= largest:
                continue
            ux, uy = (m["m10"] / m["m00"] + x0, m["m01"] / m["m00"] + y0) if m["m00"] > 0 else \
                (gx + (bw - 1) / 2, gy + (bh - 1) / 2)
            if any(math.hypot(ux - tx, uy - ty) < max(bw, bh) / 2 for tx, ty in taken):
                continue  # a blob goes to one dot only
            distance = math.hypot(ux - cx, uy - cy)
            if distance < best_distance:
                best, best_distance = (bx, by, bw, bh, contour), distance
        if best is None:
            return None
        bx, by, bw, bh, contour = best
        pad = 2 + max(bw, bh) // 8
        # the region around the blob, in window coordinates
        rx0, ry0 = max(bx - pad, -x0), max(by - pad, -y0)
        rx1, ry1 = min(bx + bw + pad, w - x0), min(by + bh + pad, h - y0)
        grey = image[y0 + ry0:y0 + ry1, x0 + rx0:x0 + rx1]
        inside = rx0 >= 0 and ry0 >= 0 and rx1 <= x1 - x0 and ry1 <= y1 - y0
        if inside:
            dark = binary[ry0:ry1, rx0:rx1]  # every dot of the region
        else:
            _, dark = cv2.threshold(grey, level, 1, cv2.THRESH_BINARY_INV)
        crowded = not inside or sum(r[0] < rx1 and rx0 < r[2] and r[1] < ry1 and ry0 < r[3] for r in rects) > 1
        if not crowded:  # the region's dark pixels are the dot's
            return self._coverage(grey, dark, None, pad, (x0 + rx0, y0 + ry0))
        blob = np.zeros_like(dark)  # another blob in the region: the dot's own pixels from its contour
        cv2.drawContours(blob, [contour], -1, 1, thickness=cv2.FILLED, offset=(-rx0, -ry0))
        return self._coverage(grey, blob, 1 - dark, pad, (x0 + rx0, y0 + ry0))

    def _track(self, image: np.ndarray) -> None:
        """Every dot searched in its own window (:meth:`_find`); the dots seen last frame first."""
        taken: list[tuple[float, float]] = []
        for i in np.argsort(self._grow, kind="stable").tolist():
            result = self._find(image, i, taken) if self._area[i] > 0 else None
            if result is None:
                self._grow[i] = min(2.0 * self._grow[i], 1e4)  # lost: search wider next frame
                self._velocity[i] = 0.0
                continue
            self._accept(i, result)
            taken.append((result[0][0] - HALF_PIXEL, result[0][1] - HALF_PIXEL))

    def detect(self, image: np.ndarray) -> None:
        """Track (or first find) the dots in a frame and fill ``pixels``, ``visible``, ``confidence``, ``moments``.

        Each dot in its window around its predicted position; the whole frame again, with the
        dots' order told anew, when every dot is lost (module docstring).

        Parameters
        ----------
        image : (H, W) uint8 array
            The grey camera frame.
        """
        if self._started:
            self._clear()
            self._track(image)
            if self.visible.any():
                return
            self.reset()
        self._clear()
        self._initialise(image)


class KltTracker(FeatureDetector):
    """Corners followed by pyramidal Lucas-Kanade, (re)initialised by a detector (module docstring).

    Parameters
    ----------
    detector : FeatureDetector
        Finds the features at the start and whenever one is lost (e.g. :class:`AprilTagDetector`).
    window : int
        Side (px, odd) of the Lucas-Kanade window.
    levels : int
        Pyramid levels above the image.
    fb_threshold : float
        A track whose forward-backward error exceeds this (px) is lost.
    corner_window : int
        Half size (px) of the ``cv2.cornerSubPix`` window that puts each track back on its corner
        after the flow (0: none; the flow of a window around a corner drifts as the view turns).
    """

    name = "klt"

    def __init__(self, detector: FeatureDetector, *, window: int = 21, levels: int = 3, fb_threshold: float = 0.5,
                 corner_window: int = 3):
        super().__init__(detector.n)
        self.detector = detector
        window = check_integer("detector.window", window, minimum=5, maximum=101)
        self.levels = check_integer("detector.levels", levels, minimum=0, maximum=8)
        self.fb_threshold = check_number("detector.fb_threshold", fb_threshold, positive=True)
        self.window = window | 1
        self.corner_window = check_integer("detector.corner_window", corner_window, minimum=0, maximum=20)
        self._criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
        self._previous: np.ndarray | None = None

    def reset(self) -> None:
        super().reset()
        self.detector.reset()
        self._previous = None

    def settings(self) -> dict[str, object]:
        """The tracker's settings, for a run's metadata.

        Returns
        -------
        dict
            ``detector`` (``"klt"``), ``initialised_by`` (the detector's settings), ``window``,
            ``levels`` and ``fb_threshold``.
        """
        return {"detector": self.name, "initialised_by": self.detector.settings(), "window": self.window,
                "levels": self.levels, "fb_threshold": self.fb_threshold}

    def _flow(self, a: np.ndarray, b: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        moved, status, _ = cv2.calcOpticalFlowPyrLK(a, b, points, None, winSize=(self.window, self.window),
                                                    maxLevel=self.levels, criteria=self._criteria)
        return moved, status.ravel().astype(bool)

    def detect(self, image: np.ndarray) -> None:
        r"""Track the features from the previous frame into a frame; re-detect the lost ones.

        A track is kept when the forward and backward flows succeed, its forward-backward error
        :math:`e_{fb}` is below ``fb_threshold`` and it stays in the image; its confidence is
        :math:`\exp(-e_{fb}/\text{fb\_threshold})` (module docstring).

        Parameters
        ----------
        image : (H, W) uint8 array
            The grey camera frame.
        """
        tracked = np.flatnonzero(self.visible) if self._previous is not None else np.zeros(0, int)
        if tracked.size:
            start = to_opencv(self.pixels[tracked]).reshape(-1, 1, 2)
            forward, ok = self._flow(self._previous, image, start)
            back, ok_back = self._flow(image, self._previous, forward)
            error = np.linalg.norm((back - start).reshape(-1, 2), axis=1)
            h, w = image.shape[:2]
            new = from_opencv(forward.reshape(-1, 2))
            inside = (new[:, 0] > 0) & (new[:, 0] < w) & (new[:, 1] > 0) & (new[:, 1] < h)
            good = ok & ok_back & (error < self.fb_threshold) & inside
            if good.any() and self.corner_window:  # hold the tracks on the corners: no drift
                refined = forward.reshape(-1, 2)[good].reshape(-1, 1, 2).copy()
                cv2.cornerSubPix(image, refined, (self.corner_window, self.corner_window), (-1, -1), self._criteria)
                new[good] = from_opencv(refined.reshape(-1, 2))
            self._clear()
            keep = tracked[good]
            self.pixels[keep] = new[good]
            self.visible[keep] = True
            self.confidence[keep] = np.exp(-error[good] / self.fb_threshold)
        else:
            self._clear()
        if not self.visible.all():  # the detector (re)initialises what the flow lost or never had
            self.detector.detect(image)
            found = self.detector.visible & ~self.visible
            self.pixels[found] = self.detector.pixels[found]
            self.visible[found] = True
            self.confidence[found] = self.detector.confidence[found]
        self._previous = image.copy()
