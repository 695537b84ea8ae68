r"""The photometry of a rendered camera: exposure, optical blur, shot and read noise, gain.

A scene point of reflectance :math:`\rho \in [0, 1]` (texture grey level / 255, or ``background``)
collects :math:`\bar e = \text{exposure}\cdot\rho` electrons; the optics blur the electron image
with a Gaussian of ``blur_sigma`` pixels; the sensor counts :math:`e \sim \text{Poisson}(\bar e)`
(shot noise, when ``shot_noise``; drawn exactly below :data:`SHOT_GAUSSIAN_FROM` electrons and as
its normal approximation :math:`\mathcal N(\bar e, \bar e)` above, where the Poisson law's skewness
:math:`\bar e^{-1/2}` is below 0.14: the same mean and variance at a fraction of the cost of a frame
of Poisson draws) plus :math:`\mathcal N(0, \text{read\_noise}^2)` (read noise, electrons); the
output is :math:`\mathrm{DN} = \mathrm{clip}(\mathrm{round}(\text{gain}\cdot e), 0, 255)` as
``uint8``. The planar renderer (:mod:`mpcvs.world.render`) and the MuJoCo frames
(:mod:`mpcvs.world.mujoco_sensor`) both go through :func:`expose`.

**Random draws.** Each noise source draws from its own generator (:data:`RENDER_STREAMS`). A frame
of normal draws is OpenCV's generator (``cv2.randn``: a multiply-with-carry generator and a
ziggurat) seeded by the source's next integer (:func:`normal_draws`), about 4 times faster here
than numpy's normal draws, so that a noisy frame costs a small multiple of a noise-free one; the
Poisson draws of dim pixels come from the source's numpy generator itself. Frames are therefore
reproducible from the generators' seeds, and one source's draws do not depend on whether the other
is on.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import ConfigurationError
from ..validation import check_bool, check_integer, check_number

__all__ = ["Imaging", "RENDER_STREAMS", "SHOT_GAUSSIAN_FROM", "check_streams", "expose", "normal_draws",
           "shot_noise"]

#: The renderer's noise sources, each with its own generator.
RENDER_STREAMS = ("shot", "read")
#: Shot noise is drawn from the Poisson law below this many electrons, from its normal
#: approximation above (module docstring).
SHOT_GAUSSIAN_FROM = 50.0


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

    @property
    def noisy(self) -> bool:
        """Whether the sensor draws noise (shot noise, or read noise above zero)."""
        return bool(self.shot_noise or self.read_noise > 0)


def check_streams(imaging: Imaging, streams: dict[str, np.random.Generator] | None) -> dict[str, np.random.Generator]:
    """Check that the noise the imaging draws has its generators.

    Parameters
    ----------
    imaging : Imaging
        Optics and sensor (noisy with ``shot_noise`` or ``read_noise > 0``).
    streams : dict of str to numpy.random.Generator or None
        The generators by name.

    Returns
    -------
    dict of str to numpy.random.Generator
        ``streams``, or ``{}`` for None.

    Raises
    ------
    ConfigurationError
        Naming ``streams`` when ``imaging`` has noise and a :data:`RENDER_STREAMS` generator is missing.
    """
    if imaging.noisy and (streams is None or any(name not in streams for name in RENDER_STREAMS)):
        raise ConfigurationError(f"streams = {streams!r}: noise needs one generator for each of {RENDER_STREAMS}")
    return streams or {}


def normal_draws(rng: np.random.Generator, shape: tuple[int, ...], std: float = 1.0) -> np.ndarray:
    r"""A frame of independent :math:`\mathcal N(0, \text{std}^2)` draws, seeded by ``rng``.

    OpenCV's generator of the calling thread (``cv2.randn``) is seeded by ``rng``'s next integer in
    :math:`[1, 2^{31})` (``cv2.setRNGSeed``), so the draws are a function of ``rng``'s state: the
    same seed gives the same frame. Code that draws from OpenCV's generator sets its own seed
    (:func:`mpcvs.vision.essential` does).

    Parameters
    ----------
    rng : numpy.random.Generator
        The noise source's generator (advanced by one integer draw).
    shape : tuple of int
        The frame's shape.
    std : float, optional
        The standard deviation.

    Returns
    -------
    numpy.ndarray
        A new float32 array of ``shape``.
    """
    out = np.empty(shape, np.float32)
    cv2.setRNGSeed(int(rng.integers(1, 2 ** 31)))
    cv2.randn(out, 0.0, float(std))
    return out


def shot_noise(electrons: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    r"""Electron counts :math:`e \sim \text{Poisson}(\bar e)` for the mean counts ``electrons``.

    Exact (numpy's Poisson draws) below :data:`SHOT_GAUSSIAN_FROM` (0 where :math:`\bar e = 0`),
    :math:`\bar e + \sqrt{\bar e}\,\mathcal N(0, 1)` above (:func:`normal_draws`; module docstring).

    Parameters
    ----------
    electrons : numpy.ndarray
        The mean counts :math:`\bar e` (float32, >= 0; not modified).
    rng : numpy.random.Generator
        The shot noise's generator.

    Returns
    -------
    numpy.ndarray
        A new float32 array of the counts.
    """
    out = normal_draws(rng, electrons.shape)
    cv2.multiply(out, cv2.sqrt(electrons), dst=out)
    cv2.add(out, electrons, dst=out)  # exact where the mean is 0: a count of mean 0 is 0
    dim = electrons < SHOT_GAUSSIAN_FROM
    dim &= electrons > 0
    if dim.any():
        out[dim] = rng.poisson(electrons[dim])
    return out


def expose(radiance: np.ndarray, imaging: Imaging, streams: dict[str, np.random.Generator]) -> np.ndarray:
    r"""The frame of a reflectance image: electrons, optical blur, shot and read noise, gain.

    :math:`\mathrm{DN} = \mathrm{clip}(\mathrm{round}(\text{gain}\cdot e), 0, 255)`, :math:`e` the blurred
    electrons :math:`\text{exposure}\cdot\rho` plus noise (module docstring).

    Parameters
    ----------
    radiance : (H, W) float32 array
        The reflectance :math:`\rho` in [0, 1] (not modified).
    imaging : Imaging
        Exposure, gain, blur and noise.
    streams : dict of str to numpy.random.Generator
        The generators of :data:`RENDER_STREAMS` (read only with noise; :func:`check_streams`).

    Returns
    -------
    numpy.ndarray
        The (H, W) uint8 frame.
    """
    im = imaging
    if not (im.blur_sigma > 0 or im.noisy):  # one pass: DN = gain * exposure * rho
        return cv2.convertScaleAbs(radiance, alpha=im.gain * im.exposure)
    electrons = radiance * np.float32(im.exposure)
    if im.blur_sigma > 0:
        electrons = cv2.GaussianBlur(electrons, (0, 0), im.blur_sigma, borderType=cv2.BORDER_REPLICATE)
    if im.shot_noise:
        electrons = shot_noise(electrons, streams["shot"])
    if im.read_noise > 0:
        cv2.add(electrons, normal_draws(streams["read"], electrons.shape, im.read_noise), dst=electrons)
        # negatives to zero: the saturating round to uint8 below takes the absolute value
        cv2.threshold(electrons, 0.0, 0.0, cv2.THRESH_TOZERO, dst=electrons)
    return cv2.convertScaleAbs(electrons, alpha=im.gain)
