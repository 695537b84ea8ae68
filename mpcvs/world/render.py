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
image); parts outside the image are cut off by the warp.

**Photometry.** A scene point of reflectance :math:`\rho \in [0, 1]` (texture grey level / 255,
or ``background``) collects :math:`\bar e = \text{exposure}\cdot\rho` electrons; the optics blur the
electron image with a Gaussian of ``blur_sigma`` pixels; the sensor counts :math:`e \sim
\text{Poisson}(\bar e)` (shot noise, when ``shot_noise``; drawn exactly below
:data:`SHOT_GAUSSIAN_FROM` electrons and as its normal approximation :math:`\mathcal N(\bar e,
\bar e)` above, where the Poisson law's skewness :math:`\bar e^{-1/2}` is below 0.14: the same mean
and variance at a third of the cost of a frame of Poisson draws) plus :math:`\mathcal N(0,
\text{read\_noise}^2)` (read noise, electrons); the output is
:math:`\mathrm{DN} = \mathrm{clip}(\mathrm{round}(\text{gain}\cdot e), 0, 255)` as ``uint8``. Each
noise source draws from its own generator (:data:`RENDER_STREAMS`).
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
from ..validation import check_bool, check_integer, check_number

__all__ = ["Texture", "Imaging", "Renderer", "apriltag_texture", "dots_texture", "checkerboard_texture",
           "image_texture", "texture_homography", "expose", "check_streams", "RENDER_STREAMS"]

#: The renderer's noise sources, each with its own generator.
RENDER_STREAMS = ("shot", "read")
#: Shot noise is drawn from the Poisson law below this many electrons, from its normal
#: approximation above (module docstring).
SHOT_GAUSSIAN_FROM = 50.0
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
        """The grey levels (uint8, warped as such: 8-bit warps are about twice as fast as float
        ones) and their pyramid (``cv2.pyrDown``: Gaussian 5-tap prefilter, half the resolution
        each level, pixel i of a level at 2i of the one below), down to 16 pixels; computed once."""
        cached = self.__dict__.get("_levels")
        if cached is None:
            cached = [self.image]
            while min(cached[-1].shape) >= 32 and len(cached) < 6:
                cached.append(cv2.pyrDown(cached[-1]))
            object.__setattr__(self, "_levels", cached)
        return cached

    @property
    def scale(self) -> np.ndarray:
        """S (3x3): texture pixel (c, r, 1), centres at integers -> metric (x, y, 1) in its plane."""
        h, w = self.image.shape
        sx, sy = self.size[0] / w, self.size[1] / h
        return np.array([[sx, 0.0, -self.size[0] / 2 + sx / 2], [0.0, sy, -self.size[1] / 2 + sy / 2],
                         [0.0, 0.0, 1.0]])

    def outline(self) -> np.ndarray:
        """(4, 3) the corners of the texture's outer edge, in the texture's frame."""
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
    """An AprilTag of family 36h11 (``cv2.aruco.generateImageMarker``) whose black square has the
    given ``side`` (m), on a white quiet zone of ``margin_cells`` cells.

    Its points are the four outer corners of the black square in the order of
    :func:`mpcvs.square_target` (``(-a, -a), (a, -a), (a, a), (-a, a)``), which is also the
    detector's corner order (top-left, top-right, bottom-right, bottom-left of the marker image).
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
    """Black discs of ``radius`` (m) centred on the target points ``centres`` (M, 3; plane z = 0 of
    the texture frame) on white; the first is ``first_scale`` times larger, so that a tracker can
    tell which dot is which without the simulator's truth (:mod:`mpcvs.world.trackers`)."""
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
    # each pixel darkened by the part of it a disc covers: clip(r - d + 1/2, 0, 1) for the distance d
    # of its centre to the disc's centre (exact radius, anti-aliased edge)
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
    """A checkerboard of ``rows`` x ``cols`` squares of side ``square`` (m), with a one-square white
    border; its points are the (rows - 1) x (cols - 1) inner corners, row by row."""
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
    """A user's image file (read as grey levels) ``width`` metres wide, its height by the aspect."""
    check_number("texture.width", width, positive=True)
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise ConfigurationError(f"texture.path = {str(path)!r}: cannot be read as an image")
    return Texture(image, (width, width * image.shape[0] / image.shape[1]), _placement(oMt, None), kind="image")


def texture_homography(camera: PinholeCamera, cMt: np.ndarray, texture: Texture, supersample: int = 1) -> np.ndarray:
    """:math:`H = T A [r_1\\ r_2\\ t] S` (module docstring): texture pixels -> OpenCV pixels of a
    frame ``supersample`` times the camera's resolution."""
    k = float(supersample)
    to_cv = np.array([[k, 0.0, -0.5], [0.0, k, -0.5], [0.0, 0.0, 1.0]])
    plane = np.column_stack([cMt[:3, 0], cMt[:3, 1], cMt[:3, 3]])
    return to_cv @ camera.matrix @ plane @ texture.scale


@dataclass(frozen=True)
class Imaging:
    """Optics and sensor of the rendered camera (module docstring).

    Attributes
    ----------
    exposure : float
        Electrons collected from a white surface (> 0).
    gain : float
        Grey levels per electron (> 0); white gives ``gain * exposure`` before clipping at 255.
    background : float
        Reflectance of the scene behind the targets, in [0, 1].
    blur_sigma : float
        Standard deviation (px) of the Gaussian optical blur (0: none).
    read_noise : float
        Standard deviation of the read noise (electrons, >= 0).
    shot_noise : bool
        Draw the electron counts from a Poisson law (photon shot noise).
    supersample : int
        Rendering resolution factor (1 to 8) before the box filter.
    near : float
        Texture parts closer than this depth (m) are clipped away.
    """

    exposure: float = 1000.0
    gain: float = 0.2
    background: float = 0.5
    blur_sigma: float = 0.0
    read_noise: float = 0.0
    shot_noise: bool = False
    supersample: int = 2
    near: float = 1e-3

    def __post_init__(self) -> None:
        check_number("sensor.exposure", self.exposure, positive=True)
        check_number("sensor.gain", self.gain, positive=True)
        check_number("sensor.background", self.background, minimum=0.0, maximum=1.0)
        check_number("sensor.blur_sigma", self.blur_sigma, minimum=0.0, maximum=50.0)
        check_number("sensor.read_noise", self.read_noise, minimum=0.0)
        check_bool("sensor.shot_noise", self.shot_noise)
        check_integer("sensor.supersample", self.supersample, minimum=1, maximum=8)
        check_number("sensor.near", self.near, positive=True)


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
    texture along any direction more than the frame's pixels do)."""
    h, w = texture.image.shape
    c = np.array([[w / 2, h / 2, 1.0], [w / 2 + 1, h / 2, 1.0], [w / 2, h / 2 + 1, 1.0]]) @ warp.T
    p = c[:, :2] / c[:, 2:]
    stretch = np.linalg.norm(np.column_stack([p[1] - p[0], p[2] - p[0]]), 2)  # frame px per texture px
    if not stretch > 0:
        return 0
    return int(np.clip(np.floor(-np.log2(stretch)), 0, len(texture.levels) - 1))


def shot_noise(electrons: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    r"""Electron counts :math:`e \sim \text{Poisson}(\bar e)` for the mean counts ``electrons``
    (float32): exact below :data:`SHOT_GAUSSIAN_FROM`, :math:`\bar e + \sqrt{\bar e}\,\mathcal N(0,
    1)` above (module docstring). A new float32 array."""
    out = rng.standard_normal(electrons.shape, dtype=np.float32)
    out *= np.sqrt(electrons)
    out += electrons
    dim = electrons < SHOT_GAUSSIAN_FROM
    if dim.any():
        out[dim] = rng.poisson(electrons[dim])
    return out


def _overlap(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


class Renderer:
    """Renders the targets' textures seen by ``camera`` from ``cMo`` (module docstring).

    Parameters
    ----------
    camera : PinholeCamera
    textures : sequence of Texture
        Drawn in order (a later one covers an earlier one).
    imaging : Imaging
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
        self._drawn: list[tuple[int, int, int, int]] = []  # the boxes the last frame drew into

    def radiance(self, cMo: np.ndarray) -> np.ndarray:
        """The noise-free, unblurred reflectance image (H, W) float32 in [0, 1] (the renderer's own
        buffer, reused: the next call resets only where this one drew, so do not write into it)."""
        cam, k = self.camera, self.imaging.supersample
        frame = self._radiance
        for x0, y0, x1, y1 in self._drawn:  # back to the background where the last frame drew
            frame[y0:y1, x0:x1] = self._background_level / 255.0
        drawn_boxes: list[tuple[int, int, int, int]] = []
        self._drawn = drawn_boxes
        for texture in self.textures:
            cMt = cMo @ texture.oMt
            outline = texture.outline() @ cMt[:3, :3].T + cMt[:3, 3]
            if outline[:, 2].max() < self.imaging.near:
                continue  # behind the camera
            clipped = outline if outline[:, 2].min() >= self.imaging.near else _clip_near(outline, self.imaging.near)
            corners = cam.project(clipped)
            lo, hi = np.floor(corners.min(axis=0)), np.ceil(corners.max(axis=0))
            x0, y0 = int(max(lo[0], 0)), int(max(lo[1], 0))
            x1, y1 = int(min(hi[0], cam.width)), int(min(hi[1], cam.height))
            if x1 <= x0 or y1 <= y0:
                continue  # outside the image
            shift = np.array([[1.0, 0.0, -k * x0], [0.0, 1.0, -k * y0], [0.0, 0.0, 1.0]])
            warp = shift @ texture_homography(cam, cMt, texture, k)
            level = _pyramid_level(warp, texture)
            source = texture.levels[level]
            warp = warp @ np.diag([2.0 ** level, 2.0 ** level, 1.0])
            roi = frame[y0:y1, x0:x1]
            size = (k * (x1 - x0), k * (y1 - y0))
            box = (x0, y0, x1, y1)
            alone = not any(_overlap(box, other) for other in drawn_boxes)  # only background there
            # alone: the texture over the background level, in 8 bits; else the texture and its
            # coverage, composited over what is there
            drawn = cv2.warpPerspective(source, warp, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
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
            if coverage is None:
                np.multiply(drawn, np.float32(1.0 / 255.0), out=roi, casting="unsafe")
            else:
                roi *= 1.0 - coverage * np.float32(1.0 / 255.0)
                roi += drawn * np.float32(1.0 / 255.0)
            drawn_boxes.append(box)
        return frame

    def render(self, cMo: np.ndarray) -> np.ndarray:
        """The camera frame (H, W) uint8 at the pose ``cMo``: :func:`expose` of :meth:`radiance`."""
        return expose(self.radiance(cMo), self.imaging, self.streams)


def check_streams(imaging: Imaging, streams: dict[str, np.random.Generator] | None) -> dict[str, np.random.Generator]:
    """``streams`` (or ``{}``), a ConfigurationError when ``imaging`` has noise and a generator of
    :data:`RENDER_STREAMS` is missing."""
    noisy = imaging.shot_noise or imaging.read_noise > 0
    if noisy and (streams is None or any(name not in streams for name in RENDER_STREAMS)):
        raise ConfigurationError(f"streams = {streams!r}: noise needs one generator for each of {RENDER_STREAMS}")
    return streams or {}


def expose(radiance: np.ndarray, imaging: Imaging, streams: dict[str, np.random.Generator]) -> np.ndarray:
    """The frame (H, W) uint8 of the reflectance image ``radiance`` (float32 in [0, 1]; not
    modified): electrons, optical blur, shot and read noise, gain (the photometry of the module
    docstring), the one photometry of the planar and the MuJoCo frames."""
    im = imaging
    if not (im.blur_sigma > 0 or im.shot_noise or im.read_noise > 0):  # one pass: DN = gain * exposure * rho
        return cv2.convertScaleAbs(radiance, alpha=im.gain * im.exposure)
    electrons = radiance * np.float32(im.exposure)
    if im.blur_sigma > 0:
        electrons = cv2.GaussianBlur(electrons, (0, 0), im.blur_sigma, borderType=cv2.BORDER_REPLICATE)
    if im.shot_noise:
        electrons = shot_noise(electrons, streams["shot"])
    if im.read_noise > 0:
        noise = streams["read"].standard_normal(electrons.shape, dtype=np.float32)
        electrons = electrons + noise * np.float32(im.read_noise)
    # saturating round to uint8 (absolute value: zero after clipping read-noise negatives)
    if im.read_noise > 0:
        np.maximum(electrons, 0.0, out=electrons)
    return cv2.convertScaleAbs(electrons, alpha=im.gain)
