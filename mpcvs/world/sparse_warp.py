r"""The bilinear warp of a mostly white texture, computed only where it is not white.

``cv2.warpPerspective`` interpolates every destination pixel that lands inside its source, so a
texture of a few dark dots on a white card costs as much as a photograph. :func:`warp_sparse`
returns the same image, ``warpPerspective(image, H, size, INTER_LINEAR, BORDER_CONSTANT,
border)``, from pieces of the texture: the *content* crops (the bounding boxes of the pixels that
are not white, grown by one pixel) and four *strips* along the texture's edges (one pixel row or
column of the texture and ``pad`` pixels of the border value outside it), composited by the minimum
over a background that is white inside a quadrilateral :math:`Q^+` around the texture's image and
``border`` outside.

**Why the minimum is exact.** A piece is warped with the white border 255. A bilinear value is a
convex combination of the four source pixels around the sampled point, so replacing any of them by
255 (the largest grey level) can only raise it: each piece's image is an upper bound of the exact
warp at every pixel, and it is exact at the pixels whose four source pixels all lie in the piece
(the strips hold the border's own pixels for the ones outside the texture). The background is an
upper bound too: white inside :math:`Q^+`, ``border`` outside it, where :math:`Q^+` contains every
pixel whose sample lies within one pixel of the texture (the only ones whose exact value can
differ from ``border``), grown by :data:`FILL_MARGIN` destination pixels against the rasterisation
of ``cv2.fillConvexPoly`` (its overshoot of up to one more pixel is in the strips' padding). So
the minimum equals the exact warp wherever some piece is exact, and elsewhere the exact value is
white (inside, away from any content) or ``border`` (outside :math:`Q^+`): the strips' padding
reaches over the whole margin :math:`Q^+` adds. (OpenCV's bilinear weights are non-negative
integers on a 1/32-pixel grid, so the bound holds after its rounding too.) The pieces'
homographies are the full one composed with integer shifts, so their samples can differ from the
full warp's in the last bit and round to the other neighbouring 1/32 pixel (a grey level at a
rare pixel: about one in 10^5 in the tests).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

__all__ = ["SparseTexture", "sparse_texture", "warp_sparse"]

#: White: the border of every piece and the level of the texture outside its content crops.
WHITE = 255
#: The content crops may cover at most this fraction of the texture (else one full warp is cheaper).
MAX_CONTENT = 0.4
#: At most this many content crops (each one warp call).
MAX_PIECES = 16
#: :math:`Q^+` is grown by this many destination pixels beyond the texture's one-pixel halo.
FILL_MARGIN = 2.0
#: The strips' padding is at most this many pixels (a view so oblique needs the full warp).
MAX_PAD = 64


@dataclass(frozen=True)
class SparseTexture:
    """A grey image's content crops (module docstring), for :func:`warp_sparse`.

    Attributes
    ----------
    image : (H, W) uint8 array
        The grey levels.
    crops : tuple of (c0, r0, c1, r1)
        Half-open pixel boxes covering every pixel that is not white, each grown by one pixel.
    """

    image: np.ndarray
    crops: tuple[tuple[int, int, int, int], ...]
    _pieces: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def pieces(self, pad: int, border: int) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
        """The pieces: the four edge strips padded by ``pad`` pixels of ``border``, then the content
        crops (built once per padding and border).

        Parameters
        ----------
        pad : int
            The strips' padding (px).
        border : int
            The padding's grey level.

        Returns
        -------
        images : list of numpy.ndarray
            The pieces' pixels: top, bottom, left and right strips, then the crops.
        offsets : (n, 2) array
            The source pixel (column, row) of each piece's top-left pixel.
        footprints : (n, 4, 3) array
            The homogeneous source points of the corners of each piece grown by one pixel (outside
            them a piece's warp is its border alone).
        """
        cached = self._pieces.get((pad, border))
        if cached is None:
            im, (h, w) = self.image, self.image.shape
            b = cv2.BORDER_CONSTANT
            images = [cv2.copyMakeBorder(im[:1], pad, 0, pad, pad, b, value=border),
                      cv2.copyMakeBorder(im[h - 1:], 0, pad, pad, pad, b, value=border),
                      cv2.copyMakeBorder(im[:, :1], pad, pad, pad, 0, b, value=border),
                      cv2.copyMakeBorder(im[:, w - 1:], pad, pad, 0, pad, b, value=border)]
            offsets = [(-pad, -pad), (-pad, h - 1), (-pad, -pad), (w - 1, -pad)]
            for c0, r0, c1, r1 in self.crops:
                images.append(im[r0:r1, c0:c1])
                offsets.append((c0, r0))
            footprints = []
            for image, (c0, r0) in zip(images, offsets):
                ph, pw = image.shape
                footprints.append([[c0 - 1.0, r0 - 1.0, 1.0], [c0 + pw, r0 - 1.0, 1.0], [c0 + pw, r0 + ph, 1.0],
                                   [c0 - 1.0, r0 + ph, 1.0]])
            cached = (images, np.array(offsets, float), np.array(footprints))
            self._pieces[(pad, border)] = cached
        return cached


def sparse_texture(image: np.ndarray) -> SparseTexture | None:
    """The content crops of a grey image, or None when a sparse warp would not pay.

    Parameters
    ----------
    image : (H, W) uint8 array
        The grey levels.

    Returns
    -------
    SparseTexture or None
        None when the crops cover more than :data:`MAX_CONTENT` of the image or number more than
        :data:`MAX_PIECES`.
    """
    h, w = image.shape
    dark = (image != WHITE).view(np.uint8)
    count, _, stats, _ = cv2.connectedComponentsWithStats(cv2.dilate(dark, np.ones((3, 3), np.uint8)), connectivity=8)
    crops = []
    for x, y, bw, bh, _ in stats[1:].tolist():  # the dilated components: the crops, grown by one pixel
        crops.append((x, y, x + bw, y + bh))
    area = sum((c1 - c0) * (r1 - r0) for c0, r0, c1, r1 in crops)
    if len(crops) > MAX_PIECES or area > MAX_CONTENT * h * w:
        return None
    return SparseTexture(image, tuple(crops))


def _grown_quad(quad: list[list[float]], margin: float) -> list[list[float]] | None:
    """The convex quadrilateral ``quad`` (4 points) with each side moved outwards by ``margin``
    (None for a degenerate one)."""
    signed = sum(quad[i][0] * quad[i - 3][1] - quad[i - 3][0] * quad[i][1] for i in range(4))  # twice the area
    turn = 1.0 if signed > 0 else -1.0  # the outward normal of side (dx, dy) is turn * (dy, -dx)
    sides = []
    for i in range(4):  # side i from vertex i to vertex i + 1: n . x = offset
        (x, y), (x1, y1) = quad[i], quad[i - 3]
        length = math.hypot(x1 - x, y1 - y)
        if not length > 0:
            return None
        nx, ny = turn * (y1 - y) / length, turn * (x - x1) / length
        sides.append((nx, ny, nx * x + ny * y + margin))
    grown = []
    for i in range(4):  # vertex i on sides i - 1 and i (Cramer's rule)
        (a1, b1, c1), (a2, b2, c2) = sides[i - 1], sides[i]
        det = a1 * b2 - a2 * b1
        if not abs(det) > 1e-12:
            return None  # two sides parallel: not a proper quadrilateral
        grown.append([(c1 * b2 - c2 * b1) / det, (a1 * c2 - a2 * c1) / det])
    return grown


def warp_sparse(texture: SparseTexture, warp: np.ndarray, size: tuple[int, int], border: int) -> np.ndarray | None:
    """``cv2.warpPerspective(texture.image, warp, size)`` (bilinear, constant ``border``) from its pieces.

    Parameters
    ----------
    texture : SparseTexture
        The image and its content crops.
    warp : (3, 3) array
        The homography from source pixels to destination pixels (OpenCV's pixel centres).
    size : (width, height)
        The destination's size.
    border : int
        The grey level outside the texture.

    Returns
    -------
    numpy.ndarray or None
        The (height, width) uint8 image (module docstring), or None where the pieces cannot be used
        (a piece or :math:`Q^+` reaching behind the camera, or a view so oblique that the strips'
        padding would exceed :data:`MAX_PAD`): then warp the whole image.
    """
    h, w = texture.image.shape
    width, height = size
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = warp.tolist()
    quad = []
    for x, y in ((-1.0, -1.0), (w, -1.0), (w, h), (-1.0, h)):  # samples beyond it: the border alone
        z = c0 * x + c1 * y + c2
        if not z > 0:
            return None
        quad.append([(a0 * x + a1 * y + a2) / z, (b0 * x + b1 * y + b2) / z])
    grown, overshoot = _grown_quad(quad, FILL_MARGIN), _grown_quad(quad, FILL_MARGIN + 1.0)
    if grown is None or overshoot is None:
        return None
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = cv2.invert(warp)[1].tolist()
    reach = 0.0  # how far Q+ and the fill's overshoot reach beyond the halo (source px)
    for x, y in overshoot:
        z = c0 * x + c1 * y + c2
        if not z > 0:
            return None
        u, v = (a0 * x + a1 * y + a2) / z, (b0 * x + b1 * y + b2) / z
        reach = max(reach, -1.0 - u, u - w, -1.0 - v, v - h)
    pad = math.ceil(reach) + 2
    if pad > MAX_PAD:
        return None
    images, offsets, footprints = texture.pieces(pad, border)
    corners = footprints @ warp.T  # every piece's footprint through the homography
    if not (corners[..., 2] > 0).all():
        return None
    corners = corners[..., :2] / corners[..., 2:]
    low = np.maximum(np.floor(corners.min(axis=1)), 0.0)
    high = np.minimum(np.ceil(corners.max(axis=1)) + 1.0, [width, height])
    # piece i: the homography T(-low_i) H T(offset_i), from its own pixels to its box of the destination
    shifted = np.repeat(warp[None], len(images), axis=0)
    shifted[:, :, 2] += offsets[:, :1] * warp[:, 0] + offsets[:, 1:] * warp[:, 1]
    shifted[:, 0] -= low[:, :1] * shifted[:, 2]
    shifted[:, 1] -= low[:, 1:] * shifted[:, 2]
    low, high = low.astype(int).tolist(), high.astype(int).tolist()
    out = np.full((height, width), border, np.uint8)
    cv2.fillConvexPoly(out, np.round(np.array(grown) * 16).astype(np.int32), WHITE, cv2.LINE_8, 4)
    for image, matrix, (x0, y0), (x1, y1) in zip(images, shifted, low, high):
        if x1 <= x0 or y1 <= y0:
            continue  # the piece is outside the destination
        piece = cv2.warpPerspective(image, matrix, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR,
                                    borderMode=cv2.BORDER_CONSTANT, borderValue=WHITE)
        view = out[y0:y1, x0:x1]
        cv2.min(view, piece, dst=view)
    return out
