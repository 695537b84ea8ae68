r"""Rendered camera frames of planar textured targets, through the exact plane-induced homography.

**Geometry.** A :class:`Texture` is a grey-level image lying in the plane :math:`z = 0` of its own
frame, placed in the target frame by ``oMt``. Its pixel :math:`(c, r)` (OpenCV convention: integer
coordinates at pixel centres) is the metric point :math:`X = S\,(c, r, 1)^T` of that plane, with
:math:`S = \begin{pmatrix} w/W & 0 & x_0 \\ 0 & h/H & y_0 \\ 0 & 0 & 1\end{pmatrix}`,
:math:`x_0 = -w/2 + w/(2W)` (the texture centred on the frame's origin, each pixel a square of
:math:`w/W` metres). With :math:`{}^cM_t = {}^cM_o\,{}^oM_t = (R, t)` a point of the plane projects
to :math:`p \sim A [r_1\ r_2\ t]\,X` (Hartley and Zisserman, *Multiple View Geometry*, 2nd ed.,
sec. 8.1.1, the homography of a world plane), so the texture's image is the warp by

.. math:: H = T\,A\,[r_1\ r_2\ t]\,S,

where :math:`T` converts mpcvs's continuous pixel coordinates (the image is :math:`[0, W] \times
[0, H]`, pixel :math:`i` covers :math:`[i, i+1]`) into OpenCV's (pixel centre at :math:`i`): at a
supersampling factor :math:`k`, :math:`u_{cv} = k u - 1/2`. Frames are drawn at :math:`k` times
the resolution and averaged back by ``cv2.resize(INTER_AREA)`` (a box prefilter: anti-aliasing),
only inside the bounding box of each target (the rest of the frame is the background level). The
texture is warped with a coverage channel, so edges against the background are anti-aliased too
and several targets composite in order. Parts of a texture behind the plane :math:`Z =`
``near`` are clipped away in 3-D before projection (the homography would fold them back into the
image); parts outside the image are cut off by the warp. A mostly white texture (the dots) alone in
its box and wholly in front of ``near`` is warped from its pieces (:mod:`mpcvs.world.sparse_warp`:
the same image within one grey level at a rare pixel, at the cost of its dark parts and edges).

**Photometry.** The reflectance image (texture grey level / 255, or ``background``) becomes the
frame through :func:`mpcvs.world.photometry.expose` (exposure, optical blur, shot and read noise,
gain); :class:`~mpcvs.world.photometry.Imaging` and the noise functions are re-exported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from ..camera import PinholeCamera
from ..errors import ConfigurationError
from ..validation import check_integer, check_number
from .photometry import RENDER_STREAMS, Imaging, check_streams, expose
from .sparse_warp import SparseTexture, sparse_texture, warp_sparse

__all__ = ["Texture", "Imaging", "Renderer", "apriltag_texture", "dots_texture", "checkerboard_texture",
           "image_texture", "texture_homography", "expose", "check_streams", "RENDER_STREAMS"]

#: The 36h11 family's marker is 8 x 8 cells (6 x 6 data bits and a one-cell black border).
APRILTAG_CELLS = 8


@dataclass(frozen=True)
class Texture:
    """A planar texture in the target frame.

    Attributes
    ----------
    image : (H, W) uint8
        Grey levels (reflectance times 255).
    size : (width, height)
        Metric size (m) of the whole image, centred on the origin of its plane.
    oMt : (4, 4)
        Pose of the texture's frame in the target frame (its plane is z = 0 of that frame).
    points : (M, 3)
        The target points the texture defines (in the target frame): tag corners, dot centres ...
    kind : str
        ``"apriltag"``, ``"dots"``, ``"checkerboard"`` or ``"image"``.
    ids : tuple of int
        The tag id (AprilTag); empty otherwise.
    radii : tuple of float
        The dots' radii (m), in the order of ``points``; empty otherwise.
    """

    image: np.ndarray
    size: tuple[float, float]
    oMt: np.ndarray = field(default_factory=lambda: np.eye(4))
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    kind: str = "image"
    ids: tuple[int, ...] = ()
    radii: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        image = np.asarray(self.image)
        if image.ndim != 2 or image.dtype != np.uint8 or min(image.shape) < 2:
            raise ConfigurationError(f"texture.image = array of shape {image.shape} and dtype {image.dtype}: "
                                     "must be a 2-D uint8 image of at least 2 x 2 pixels")
        for i, s in enumerate(self.size):
            check_number(f"texture.size[{i}]", s, positive=True)
        pose = np.asarray(self.oMt, dtype=float)
        if pose.shape != (4, 4) or not np.isfinite(pose).all():
            raise ConfigurationError(f"texture.oMt = {self.oMt!r}: must be a finite 4x4 pose")
        object.__setattr__(self, "oMt", pose)
        object.__setattr__(self, "points", np.asarray(self.points, dtype=float).reshape(-1, 3))

    @property
    def levels(self) -> list[np.ndarray]:
        """The grey levels and their pyramid, down to 16 pixels; computed once.

        uint8, warped as such (8-bit warps are about twice as fast as float ones); the pyramid by ``cv2.pyrDown``
        (Gaussian 5-tap prefilter, half the resolution each level, pixel i of a level at 2i of the one below)."""
        cached = self.__dict__.get("_levels")
        if cached is None:
            cached = [self.image]
            while min(cached[-1].shape) >= 32 and len(cached) < 6:
                cached.append(cv2.pyrDown(cached[-1]))
            object.__setattr__(self, "_levels", cached)
        return cached

    @property
    def sparse_levels(self) -> list[SparseTexture | None]:
        """The content crops of each pyramid level (:func:`~mpcvs.world.sparse_warp.sparse_texture`:
        None where the level is not mostly white); computed once."""
        cached = self.__dict__.get("_sparse")
        if cached is None:
            cached = [sparse_texture(level) for level in self.levels]
            object.__setattr__(self, "_sparse", cached)
        return cached

    @property
    def scale(self) -> np.ndarray:
        """S (3x3): texture pixel (c, r, 1), centres at integers -> metric (x, y, 1) in its plane."""
        h, w = self.image.shape
        sx, sy = self.size[0] / w, self.size[1] / h
        return np.array([[sx, 0.0, -self.size[0] / 2 + sx / 2], [0.0, sy, -self.size[1] / 2 + sy / 2],
                         [0.0, 0.0, 1.0]])

    def outline(self) -> np.ndarray:
        r"""The corners of the texture's outer edge, :math:`(\pm w/2, \pm h/2, 0)`.

        Returns
        -------
        numpy.ndarray
            The (4, 3) corners in the texture's frame, in the order (-, -), (+, -), (+, +), (-, +).
        """
        a, b = self.size[0] / 2, self.size[1] / 2
        return np.array([[-a, -b, 0.0], [a, -b, 0.0], [a, b, 0.0], [-a, b, 0.0]])


def _placement(oMt: np.ndarray | None, offset: Sequence[float] | None) -> np.ndarray:
    if oMt is not None:
        return np.asarray(oMt, dtype=float)
    m = np.eye(4)
    if offset is not None:
        m[:2, 3] = offset
    return m


def apriltag_texture(side: float, tag_id: int = 0, *, cell_pixels: int = 12, margin_cells: float = 1.0,
                     oMt: np.ndarray | None = None, offset: Sequence[float] | None = None) -> Texture:
    """An AprilTag of family 36h11 (``cv2.aruco.generateImageMarker``) on a white quiet zone.

    Its points are the four outer corners of the black square in the order of
    :func:`mpcvs.square_target` (``(-a, -a), (a, -a), (a, a), (-a, a)``), which is also the
    detector's corner order (top-left, top-right, bottom-right, bottom-left of the marker image).

    Parameters
    ----------
    side : float
        Side (m) of the black square (the 8 x 8 cells of the marker).
    tag_id : int, optional
        The tag's id, 0 to 586.
    cell_pixels : int, optional
        Texture pixels per cell (2 to 64).
    margin_cells : float, optional
        Width of the white quiet zone, in cells (0.5 to 10).
    oMt : (4, 4) array or None, optional
        Pose of the texture's frame in the target frame (None: ``offset``).
    offset : (2,) sequence or None, optional
        Without ``oMt``: the texture's centre in the target's plane z = 0 (None: the origin).

    Returns
    -------
    Texture
        Kind ``"apriltag"``, ``ids = (tag_id,)``.
    """
    check_number("texture.side", side, positive=True)
    check_integer("texture.tag_id", tag_id, minimum=0, maximum=586)
    check_integer("texture.cell_pixels", cell_pixels, minimum=2, maximum=64)
    check_number("texture.margin_cells", margin_cells, minimum=0.5, maximum=10.0)
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    marker = cv2.aruco.generateImageMarker(dictionary, tag_id, APRILTAG_CELLS * cell_pixels, borderBits=1)
    pad = int(round(margin_cells * cell_pixels))
    image = cv2.copyMakeBorder(marker, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    full = side * image.shape[0] / marker.shape[0]
    placement = _placement(oMt, offset)
    a = side / 2
    corners = np.array([[-a, -a, 0.0], [a, -a, 0.0], [a, a, 0.0], [-a, a, 0.0]])
    points = corners @ placement[:3, :3].T + placement[:3, 3]
    return Texture(image, (full, full), placement, points, "apriltag", (int(tag_id),))


def dots_texture(centres: np.ndarray, radius: float, *, first_scale: float = 1.5, pixels_per_metre: float = 2000.0,
                 margin: float | None = None, oMt: np.ndarray | None = None) -> Texture:
    r"""Black discs centred on the target points, on white; the first one larger.

    The larger first disc tells a tracker which dot is which (:mod:`mpcvs.world.trackers`). A pixel is darkened
    by the part a disc covers, :math:`\mathrm{clip}(r - d + 1/2, 0, 1)` (radius r, centre distance d, in px).

    Parameters
    ----------
    centres : (M, 3) array
        The dots' centres, in the plane z = 0 of the texture frame.
    radius : float
        The discs' radius (m).
    first_scale : float, optional
        The first disc's radius is this times ``radius`` (1 to 3).
    pixels_per_metre : float, optional
        The texture's resolution (at most 4096 x 4096 pixels in all).
    margin : float or None, optional
        White border (m) beyond the outermost discs (None: twice the largest radius).
    oMt : (4, 4) array or None, optional
        Pose of the texture's frame in the target frame (None: the identity).

    Returns
    -------
    Texture
        Kind ``"dots"``, its ``radii`` in the order of the points.
    """
    centres = np.asarray(centres, dtype=float).reshape(-1, 3)
    check_number("texture.radius", radius, positive=True)
    check_number("texture.first_scale", first_scale, minimum=1.0, maximum=3.0)
    check_number("texture.pixels_per_metre", pixels_per_metre, positive=True)
    if centres.shape[0] < 1 or not np.isfinite(centres).all() or np.abs(centres[:, 2]).max() > 1e-12:
        raise ConfigurationError(f"texture.centres = {centres.tolist()}: must be finite points of the plane z = 0")
    radii = np.full(len(centres), float(radius))
    radii[0] *= first_scale
    margin = 2.0 * radii.max() if margin is None else margin
    half = np.abs(centres[:, :2]).max(axis=0) + radii.max() + margin
    w, h = (int(math.ceil(2 * half[i] * pixels_per_metre)) for i in range(2))
    if w * h > 4096 * 4096:
        raise ConfigurationError(f"texture.pixels_per_metre = {pixels_per_metre}: makes a {w} x {h} texture")
    size = (w / pixels_per_metre, h / pixels_per_metre)
    cols = (np.arange(w) + 0.5) / pixels_per_metre - size[0] / 2
    rows = (np.arange(h) + 0.5) / pixels_per_metre - size[1] / 2
    covered = np.zeros((h, w))
    for (x, y, _), r in zip(centres, radii):
        d = np.hypot(cols[None, :] - x, rows[:, None] - y) * pixels_per_metre
        covered = np.maximum(covered, np.clip(r * pixels_per_metre - d + 0.5, 0.0, 1.0))
    image = np.rint(255.0 * (1.0 - covered)).astype(np.uint8)
    placement = _placement(oMt, None)
    points = centres @ placement[:3, :3].T + placement[:3, 3]
    return Texture(image, size, placement, points, "dots", radii=tuple(radii.tolist()))


def checkerboard_texture(rows: int, cols: int, square: float, *, square_pixels: int = 16,
                         oMt: np.ndarray | None = None) -> Texture:
    """A checkerboard with a one-square white border; its points are the inner corners, row by row.

    Parameters
    ----------
    rows : int
        Number of rows of squares (2 to 64).
    cols : int
        Number of columns of squares (2 to 64).
    square : float
        Side (m) of a square.
    square_pixels : int, optional
        Texture pixels per square side (2 to 128).
    oMt : (4, 4) array or None, optional
        Pose of the texture's frame in the target frame (None: the identity).

    Returns
    -------
    Texture
        Kind ``"checkerboard"``, with the (rows - 1) x (cols - 1) inner corners as points.
    """
    check_integer("texture.rows", rows, minimum=2, maximum=64)
    check_integer("texture.cols", cols, minimum=2, maximum=64)
    check_number("texture.square", square, positive=True)
    check_integer("texture.square_pixels", square_pixels, minimum=2, maximum=128)
    cells = (np.add.outer(np.arange(rows), np.arange(cols)) % 2 == 0).astype(np.uint8) * 255
    cells = cv2.copyMakeBorder(cells, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=255)
    image = np.kron(cells, np.ones((square_pixels, square_pixels), np.uint8))
    size = ((cols + 2) * square, (rows + 2) * square)
    gx, gy = np.meshgrid((np.arange(1, cols) - cols / 2) * square, (np.arange(1, rows) - rows / 2) * square)
    placement = _placement(oMt, None)
    corners = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    return Texture(image, size, placement, corners @ placement[:3, :3].T + placement[:3, 3], "checkerboard")


def image_texture(path: str | Path, width: float, *, oMt: np.ndarray | None = None) -> Texture:
    """A user's image file, read as grey levels, its height by the image's aspect ratio.

    Parameters
    ----------
    path : str or Path
        The image file (any format ``cv2.imread`` reads).
    width : float
        The texture's width (m).
    oMt : (4, 4) array or None, optional
        Pose of the texture's frame in the target frame (None: the identity).

    Returns
    -------
    Texture
        Kind ``"image"``, without points.

    Raises
    ------
    ConfigurationError
        Naming ``texture.path`` when the file cannot be read as an image.
    """
    check_number("texture.width", width, positive=True)
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise ConfigurationError(f"texture.path = {str(path)!r}: cannot be read as an image")
    return Texture(image, (width, width * image.shape[0] / image.shape[1]), _placement(oMt, None), kind="image")


def texture_homography(camera: PinholeCamera, cMt: np.ndarray, texture: Texture, supersample: int = 1) -> np.ndarray:
    """The homography :math:`H = T A [r_1\\ r_2\\ t] S` from texture pixels to a frame's OpenCV pixels.

    Hartley and Zisserman, sec. 8.1.1 (module docstring); :math:`T` maps mpcvs pixels to the OpenCV
    pixels of a frame ``supersample`` times finer, :math:`u_{cv} = k u - 1/2`.

    Parameters
    ----------
    camera : PinholeCamera
        The camera (its matrix :math:`A`).
    cMt : (4, 4) array
        The texture frame's pose in the camera frame, :math:`(R, t)`, :math:`R = [r_1\\ r_2\\ r_3]`.
    texture : Texture
        The texture (its :attr:`Texture.scale` :math:`S`).
    supersample : int, optional
        The supersampling factor :math:`k`.

    Returns
    -------
    numpy.ndarray
        The (3, 3) homography :math:`H`.
    """
    k = float(supersample)
    to_cv = np.array([[k, 0.0, -0.5], [0.0, k, -0.5], [0.0, 0.0, 1.0]])
    plane = np.column_stack([cMt[:3, 0], cMt[:3, 1], cMt[:3, 3]])
    return to_cv @ camera.matrix @ plane @ texture.scale


def _clip_near(points: np.ndarray, near: float) -> np.ndarray:
    """The polygon ``points`` (M, 3, camera frame) clipped to Z >= near (Sutherland-Hodgman)."""
    out = []
    for i in range(len(points)):
        p, q = points[i], points[(i + 1) % len(points)]
        p_in, q_in = p[2] >= near, q[2] >= near
        if p_in:
            out.append(p)
        if p_in != q_in:
            s = (near - p[2]) / (q[2] - p[2])
            out.append(p + s * (q - p))
    return np.array(out).reshape(-1, 3)


def _pyramid_level(warp: np.ndarray, texture: Texture) -> int:
    r"""The pyramid level whose pixels are no smaller than a frame pixel along the least minified
    direction where the texture's centre lands: :math:`\lfloor \log_2 (1/\sigma_{max}(J)) \rfloor`
    for the Jacobian J of the warp there (a prefilter against aliasing that does not blur the
    texture along any direction more than the frame's pixels do); for :math:`J = (a\ b; c\ d)`,
    :math:`\sigma_{max}^2 = (s + \sqrt{s^2 - 4\det(J)^2})/2`, :math:`s = a^2 + b^2 + c^2 + d^2`."""
    h, w = texture.image.shape
    (u0, u1, u2), (v0, v1, v2), (w0, w1, w2) = (warp @ np.array(
        [[w / 2, w / 2 + 1, w / 2], [h / 2, h / 2, h / 2 + 1], [1.0, 1.0, 1.0]])).tolist()
    if not (w0 and w1 and w2):
        return 0  # the centre on the camera's plane: no finite stretch
    a, b = u1 / w1 - u0 / w0, u2 / w2 - u0 / w0  # frame px per texture px
    c, d = v1 / w1 - v0 / w0, v2 / w2 - v0 / w0
    s = a * a + b * b + c * c + d * d
    stretch_squared = (s + math.sqrt(max(s * s - 4.0 * (a * d - b * c) ** 2, 0.0))) / 2
    if not stretch_squared > 0:
        return 0
    return min(max(math.floor(-0.5 * math.log2(stretch_squared)), 0), len(texture.levels) - 1)


def _overlap(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


class Renderer:
    """Renders the targets' textures seen by ``camera`` from ``cMo`` (module docstring).

    Parameters
    ----------
    camera : PinholeCamera
        The true camera (intrinsics and frame size).
    textures : sequence of Texture
        Drawn in order (a later one covers an earlier one).
    imaging : Imaging
        Optics and sensor (default :class:`Imaging`).
    streams : dict of numpy Generator
        One generator per name of :data:`RENDER_STREAMS` (needed only with noise).
    """

    def __init__(self, camera: PinholeCamera, textures: Sequence[Texture], imaging: Imaging | None = None,
                 streams: dict[str, np.random.Generator] | None = None):
        self.camera = camera
        self.textures = tuple(textures)
        if not self.textures or not all(isinstance(t, Texture) for t in self.textures):
            raise ConfigurationError(f"textures = {textures!r}: must be a non-empty sequence of Texture")
        self.imaging = imaging or Imaging()
        self.streams = check_streams(self.imaging, streams)
        #: the background in grey levels (the 8-bit warps' border) and as the reflectance it stands for
        self._background_level = int(round(255 * self.imaging.background))
        self._radiance = np.full((camera.height, camera.width), self._background_level / 255.0, np.float32)
        self._drawn: list[tuple[int, int, int, int]] = []  # the boxes the last radiance drew into
        # without blur and noise a frame is DN = round(gain * exposure * level / 255) of each 8-bit level:
        # the table of radiance then expose (float32), applied as one scaling when that gives the same table
        self._direct = not (self.imaging.blur_sigma > 0 or self.imaging.noisy)
        if self._direct:
            levels = np.arange(256, dtype=np.float32) * np.float32(1.0 / 255.0)
            self._dn_table = expose(levels.reshape(1, 256), self.imaging, self.streams)
            self._dn_scale = self.imaging.gain * self.imaging.exposure / 255.0
            scaled = cv2.convertScaleAbs(np.arange(256, dtype=np.uint8).reshape(1, 256), alpha=self._dn_scale)
            if not np.array_equal(scaled, self._dn_table):
                self._dn_scale = None
            self._background_dn = int(expose(self._radiance[:1, :1], self.imaging, self.streams)[0, 0])

    def _layers(self, cMo: np.ndarray) -> list[tuple[tuple[int, int, int, int], np.ndarray, np.ndarray | None]]:
        """Each texture's box (x0, y0, x1, y1) in the frame, its 8-bit image there and, where it
        overlaps an earlier one, its coverage (None alone: its image is over the background level)."""
        cam, k = self.camera, self.imaging.supersample
        layers: list[tuple[tuple[int, int, int, int], np.ndarray, np.ndarray | None]] = []
        for texture in self.textures:
            cMt = cMo @ texture.oMt
            outline = texture.outline() @ cMt[:3, :3].T + cMt[:3, 3]
            if outline[:, 2].max() < self.imaging.near:
                continue  # behind the camera
            clipped = outline if outline[:, 2].min() >= self.imaging.near else _clip_near(outline, self.imaging.near)
            corners = cam.project(clipped)
            lo, hi = np.floor(corners.min(axis=0)).tolist(), np.ceil(corners.max(axis=0)).tolist()
            x0, y0 = int(max(lo[0], 0)), int(max(lo[1], 0))
            x1, y1 = int(min(hi[0], cam.width)), int(min(hi[1], cam.height))
            if x1 <= x0 or y1 <= y0:
                continue  # outside the image
            shift = np.array([[1.0, 0.0, -k * x0], [0.0, 1.0, -k * y0], [0.0, 0.0, 1.0]])
            warp = shift @ texture_homography(cam, cMt, texture, k)
            level = _pyramid_level(warp, texture)
            source = texture.levels[level]
            if level:
                warp[:, :2] *= 2.0 ** level
            size = (k * (x1 - x0), k * (y1 - y0))
            box = (x0, y0, x1, y1)
            alone = not any(_overlap(box, other[0]) for other in layers)  # only background there
            # alone: the texture over the background level, in 8 bits (from its pieces when it is mostly
            # white and wholly in front of the near plane); else the texture and its coverage,
            # composited over what is there
            sparse = texture.sparse_levels[level] if alone and clipped is outline else None
            drawn = None if sparse is None else warp_sparse(sparse, warp, size, self._background_level)
            if drawn is None:
                drawn = cv2.warpPerspective(source, warp, size, flags=cv2.INTER_LINEAR,
                                            borderMode=cv2.BORDER_CONSTANT,
                                            borderValue=self._background_level if alone else 0)
            coverage = None if alone else cv2.warpPerspective(
                np.full_like(source, 255), warp, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                borderValue=0)
            if clipped is not outline:  # keep only the part in front of the near plane
                mask = np.zeros(drawn.shape, np.uint8)
                polygon = (k * (corners - [x0, y0]) - 0.5) * 16
                cv2.fillPoly(mask, [np.round(polygon).astype(np.int32)], 1, cv2.LINE_8, 4)
                if coverage is None:
                    drawn[mask == 0] = self._background_level
                else:
                    drawn *= mask
                    coverage *= mask
            if k > 1:
                drawn = cv2.resize(drawn, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
                if coverage is not None:
                    coverage = cv2.resize(coverage, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
            layers.append((box, drawn, coverage))
        return layers

    def _composite(self, layers: list[tuple[tuple[int, int, int, int], np.ndarray, np.ndarray | None]]) -> np.ndarray:
        """The reflectance buffer with ``layers`` drawn in order over the background."""
        frame = self._radiance
        for x0, y0, x1, y1 in self._drawn:  # back to the background where the last frame drew
            frame[y0:y1, x0:x1] = self._background_level / 255.0
        for (x0, y0, x1, y1), drawn, coverage in layers:
            roi = frame[y0:y1, x0:x1]
            if coverage is None:
                np.multiply(drawn, np.float32(1.0 / 255.0), out=roi, casting="unsafe")
            else:
                roi *= 1.0 - coverage * np.float32(1.0 / 255.0)
                roi += drawn * np.float32(1.0 / 255.0)
        self._drawn = [layer[0] for layer in layers]
        return frame

    def radiance(self, cMo: np.ndarray) -> np.ndarray:
        """The noise-free, unblurred reflectance image of the targets at a pose (module docstring).

        Parameters
        ----------
        cMo : (4, 4) array
            The target's pose in the camera frame.

        Returns
        -------
        numpy.ndarray
            The (H, W) float32 reflectance in [0, 1]: the renderer's own buffer, reused (the next
            call resets only where this one drew: do not write into it).
        """
        return self._composite(self._layers(cMo))

    def render(self, cMo: np.ndarray) -> np.ndarray:
        """The camera frame at a pose: :func:`expose` of :meth:`radiance`.

        Without blur and noise, and with no two targets' boxes overlapping, the same frame is made
        in 8 bits: each texture's levels through the table of :func:`expose` (no float image).

        Parameters
        ----------
        cMo : (4, 4) array
            The target's pose in the camera frame.

        Returns
        -------
        numpy.ndarray
            The (H, W) uint8 grey frame.
        """
        layers = self._layers(cMo)
        if not self._direct or any(coverage is not None for _, _, coverage in layers):
            return expose(self._composite(layers), self.imaging, self.streams)
        frame = np.full(self._radiance.shape, self._background_dn, np.uint8)
        for (x0, y0, x1, y1), drawn, _ in layers:
            if self._dn_scale is None:
                cv2.LUT(drawn, self._dn_table, dst=frame[y0:y1, x0:x1])
            else:
                cv2.convertScaleAbs(drawn, dst=frame[y0:y1, x0:x1], alpha=self._dn_scale)
        return frame
