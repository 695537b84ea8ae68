r"""Pinhole camera: intrinsics, pixel <-> normalized coordinates, projection, image bounds.

Model (seed 004): a point :math:`P = (X, Y, Z)` in the camera frame has normalized coordinates
:math:`m = (x, y, 1) = P / Z` and pixel coordinates :math:`p = A m` with

.. math:: A = \begin{pmatrix} f_x & s & u_0 \\ 0 & f_y & v_0 \\ 0 & 0 & 1 \end{pmatrix}.

Seed 002 gives the intrinsics from physical values: :math:`f_x = f\,\alpha_x`,
:math:`f_y = f\,\alpha_y` with the focal length :math:`f` in metres and the pixel densities
:math:`\alpha` in pixels per metre. The kernels :func:`normalized_to_pixel`,
:func:`pixel_to_normalized` and :func:`project_normalized` are written once for NumPy arrays and
CasADi symbols; :class:`PinholeCamera` applies them to (N, 2) / (N, 3) arrays.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ConfigurationError

__all__ = [
    "PinholeCamera",
    "Intrinsics",
    "normalized_to_pixel",
    "pixel_to_normalized",
    "project_normalized",
]

#: ``(fx, fy, u0, v0, skew)``: numbers, or CasADi symbols when the intrinsics are parameters.
Intrinsics = tuple[Any, Any, Any, Any, Any]


def normalized_to_pixel(x: Any, y: Any, intrinsics: Intrinsics) -> tuple[Any, Any]:
    """:math:`u = f_x x + s y + u_0`, :math:`v = f_y y + v_0`.

    Parameters
    ----------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates.
    intrinsics : tuple
        ``(fx, fy, u0, v0, skew)``.

    Returns
    -------
    u, v : float, numpy.ndarray or casadi.SX
        Pixel coordinates.
    """
    fx, fy, u0, v0, skew = intrinsics
    return fx * x + skew * y + u0, fy * y + v0


def pixel_to_normalized(u: Any, v: Any, intrinsics: Intrinsics) -> tuple[Any, Any]:
    """:math:`m = A^{-1} p`: :math:`y = (v - v_0)/f_y`, :math:`x = (u - u_0 - s y)/f_x`.

    Parameters
    ----------
    u, v : float, numpy.ndarray or casadi.SX
        Pixel coordinates.
    intrinsics : tuple
        ``(fx, fy, u0, v0, skew)``.

    Returns
    -------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized coordinates.
    """
    fx, fy, u0, v0, skew = intrinsics
    y = (v - v0) / fy
    return (u - u0 - skew * y) / fx, y


def project_normalized(x_c: Any, y_c: Any, z_c: Any) -> tuple[Any, Any]:
    """Perspective projection :math:`x = X/Z`, :math:`y = Y/Z` (seeds 001, 004).

    Parameters
    ----------
    x_c, y_c, z_c : float, numpy.ndarray or casadi.SX
        Point coordinates in the camera frame.

    Returns
    -------
    x, y : float, numpy.ndarray or casadi.SX
        Normalized image coordinates.
    """
    return x_c / z_c, y_c / z_c


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera with its image rectangle ``[0, width] x [0, height]`` in pixels.

    Parameters
    ----------
    fx, fy : float
        Focal lengths in pixels (> 0).
    u0, v0 : float
        Principal point in pixels.
    width, height : int
        Image size in pixels (> 0).
    skew : float
        Skew coefficient ``s`` of the calibration matrix (usually 0).
    """

    fx: float
    fy: float
    u0: float
    v0: float
    width: int
    height: int
    skew: float = 0.0

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "u0", "v0", "skew"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
                raise ConfigurationError(f"camera {name} must be a finite number, got {value!r}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise ConfigurationError(f"camera {name} must be an integer number of pixels, got {value!r}")
        for name in ("fx", "fy", "width", "height"):
            if getattr(self, name) <= 0:
                raise ConfigurationError(f"camera {name} must be positive, got {getattr(self, name)!r}")

    @classmethod
    def from_physical(cls, focal_length: float, pixel_density: tuple[float, float],
                      principal_point: tuple[float, float], width: int, height: int,
                      skew: float = 0.0) -> "PinholeCamera":
        """Camera from the focal length (m), pixel densities (px/m) and principal point (px).

        Seed 002's camera is ``from_physical(0.008, (102400, 102400), (512, 512), 1024, 1024)``,
        i.e. ``fx = fy = 819.2`` pixels.

        Parameters
        ----------
        focal_length : float
            Focal length f (m).
        pixel_density : tuple of float
            Pixels per metre on the sensor along u and v; ``fx = f * density[0]``.
        principal_point : tuple of float
            (u0, v0) in pixels.
        width, height : int
            Image size in pixels.
        skew : float, optional
            Skew s of the intrinsic matrix (px).
        """
        if focal_length <= 0 or min(pixel_density) <= 0:
            raise ConfigurationError(
                f"focal_length and pixel_density must be positive, got {focal_length!r}, {pixel_density!r}")
        return cls(fx=focal_length * pixel_density[0], fy=focal_length * pixel_density[1],
                   u0=principal_point[0], v0=principal_point[1], width=width, height=height, skew=skew)

    @property
    def intrinsics(self) -> Intrinsics:
        """``(fx, fy, u0, v0, skew)``, the argument of the coordinate kernels."""
        return (self.fx, self.fy, self.u0, self.v0, self.skew)

    @property
    def matrix(self) -> np.ndarray:
        """The calibration matrix A (3x3)."""
        return np.array([[self.fx, self.skew, self.u0], [0.0, self.fy, self.v0], [0.0, 0.0, 1.0]])

    @property
    def pixel_jacobian(self) -> np.ndarray:
        """d(u, v)/d(x, y) = [[fx, s], [0, fy]]: turns a normalized interaction matrix into pixels."""
        return np.array([[self.fx, self.skew], [0.0, self.fy]])

    def to_pixels(self, normalized: np.ndarray) -> np.ndarray:
        """(N, 2) normalized coordinates -> (N, 2) pixels.

        Parameters
        ----------
        normalized : numpy.ndarray, shape (N, 2)
            Normalized coordinates (x, y).

        Returns
        -------
        numpy.ndarray, shape (N, 2)
            Pixels p = A m.
        """
        m = np.asarray(normalized, dtype=float)
        u, v = normalized_to_pixel(m[..., 0], m[..., 1], self.intrinsics)
        return np.stack([u, v], axis=-1)

    def to_normalized(self, pixels: np.ndarray) -> np.ndarray:
        """(N, 2) pixels -> (N, 2) normalized coordinates.

        Parameters
        ----------
        pixels : numpy.ndarray, shape (N, 2)
            Pixel coordinates (u, v).

        Returns
        -------
        numpy.ndarray, shape (N, 2)
            Normalized coordinates m = A^-1 p.
        """
        p = np.asarray(pixels, dtype=float)
        x, y = pixel_to_normalized(p[..., 0], p[..., 1], self.intrinsics)
        return np.stack([x, y], axis=-1)

    def project(self, points_camera: np.ndarray) -> np.ndarray:
        """(N, 3) points in the camera frame -> (N, 2) pixels. Points need ``Z > 0``.

        Parameters
        ----------
        points_camera : numpy.ndarray, shape (N, 3)
            Points in the camera frame, ``Z > 0``.

        Returns
        -------
        numpy.ndarray, shape (N, 2)
            Their pixels.
        """
        p = np.asarray(points_camera, dtype=float)
        x, y = project_normalized(p[..., 0], p[..., 1], p[..., 2])
        u, v = normalized_to_pixel(x, y, self.intrinsics)
        return np.stack([u, v], axis=-1)

    def back_project(self, pixels: np.ndarray, depths: np.ndarray) -> np.ndarray:
        """(N, 2) pixels and (N,) depths -> (N, 3) points in the camera frame: ``P = Z A^-1 p``.

        Parameters
        ----------
        pixels : numpy.ndarray, shape (N, 2)
            Pixel coordinates.
        depths : numpy.ndarray, shape (N,)
            Depths Z (m).

        Returns
        -------
        numpy.ndarray, shape (N, 3)
            The points in the camera frame.
        """
        m = self.to_normalized(pixels)
        z = np.asarray(depths, dtype=float)
        return np.column_stack([m[:, 0] * z, m[:, 1] * z, z])

    def border_distance(self, pixels: np.ndarray) -> np.ndarray:
        """Signed distance (px) of each pixel to the image border: > 0 inside, < 0 outside.

        Parameters
        ----------
        pixels : numpy.ndarray, shape (N, 2)
            Pixel coordinates.

        Returns
        -------
        numpy.ndarray, shape (N,)
            Signed distance to the nearest image border (px).
        """
        p = np.asarray(pixels, dtype=float)
        return np.minimum(np.minimum(p[..., 0], self.width - p[..., 0]),
                          np.minimum(p[..., 1], self.height - p[..., 1]))

    def in_image(self, pixels: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """True for each pixel inside the image rectangle shrunk by ``margin`` pixels.

        Parameters
        ----------
        pixels : numpy.ndarray, shape (N, 2)
            Pixel coordinates.
        margin : float, optional
            Margin (px) by which the image rectangle is shrunk.

        Returns
        -------
        numpy.ndarray of bool, shape (N,)
            Whether each pixel is inside.
        """
        return self.border_distance(pixels) >= margin

    def perturbed(self, focal_rng: np.random.Generator, principal_rng: np.random.Generator,
                  relative_focal: float, principal_px: float) -> "PinholeCamera":
        """A camera whose focal lengths and principal point are off by random amounts.

        The focal lengths are multiplied by ``1 + relative_focal * N(0, 1)`` (drawn from
        ``focal_rng``) and the principal point moves by ``principal_px * N(0, 1)`` pixels (drawn from
        ``principal_rng``); used to simulate a calibration error. Raises ConfigurationError when a
        drawn focal length is not positive.

        Parameters
        ----------
        focal_rng : numpy.random.Generator
            Stream of the focal-length errors.
        principal_rng : numpy.random.Generator
            Stream of the principal-point errors.
        relative_focal : float
            Standard deviation of the relative focal error.
        principal_px : float
            Standard deviation of the principal-point error (px).

        Returns
        -------
        PinholeCamera
            The perturbed camera (image size and skew unchanged).
        """
        df = 1.0 + relative_focal * focal_rng.standard_normal(2)
        dc = principal_px * principal_rng.standard_normal(2)
        if (df <= 0).any():
            raise ConfigurationError(f"relative focal error {relative_focal!r} drew focal factors {df.tolist()}, "
                                     "not all positive")
        return PinholeCamera(fx=self.fx * df[0], fy=self.fy * df[1], u0=self.u0 + dc[0],
                             v0=self.v0 + dc[1], width=self.width, height=self.height, skew=self.skew)
