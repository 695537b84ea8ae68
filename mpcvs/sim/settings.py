"""Settings of a simulated run: noise sources with their own random streams, and the loop's limits.

Every noise source draws from its own generator, spawned from the scenario's seed with a fixed
``spawn_key`` per source (NumPy's ``SeedSequence``): two controllers run on one scenario and seed see
the same pixel noise whatever they do, and switching a source on or off does not change the draws of
the others (common random numbers for comparisons and sweeps). Both settings objects validate every
field on construction, with an error naming the field and the value.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controller import require
from ..validation import check_period

__all__ = ["Noise", "SimulationSettings", "NOISE_STREAMS", "NoiseStreams", "noise_streams", "MAX_STEPS"]

#: The noise sources, each with its own random stream (append new sources at the end: the index
#: is the stream's spawn key, so the existing sources keep their draws).
NOISE_STREAMS = ("pixel", "depth", "focal", "principal_point", "shot", "read", "timing")
#: A run may not ask for more control periods than this.
MAX_STEPS = 10_000_000


def _check_number(name: str, value: Any, *, minimum: float | None = None, positive: bool = False) -> None:
    require(isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)), name, value, "must be a number")
    require(math.isfinite(value), name, value, "must be a finite number")
    if positive:
        require(value > 0, name, value, "must be > 0")
    if minimum is not None:
        require(value >= minimum, name, value, f"must be >= {minimum}")


class NoiseStreams(Mapping[str, np.random.Generator]):
    """One independent generator per noise source (module docstring), by name, each seeded on
    first use: seeding a generator costs about 50 us and a run reads a few of the sources, while a
    sweep builds the streams of every sample. The generator of source ``i`` is
    ``default_rng(SeedSequence(seed, spawn_key=(i,)))`` (the child ``spawn`` gives), whenever it
    is made.

    Parameters
    ----------
    seed : int
        The scenario's seed.
    """

    def __init__(self, seed: int):
        self.seed = seed
        self._made: dict[str, np.random.Generator] = {}

    def __getitem__(self, name: str) -> np.random.Generator:
        made = self._made.get(name)
        if made is None:
            if name not in _STREAM_INDEX:
                raise KeyError(name)
            sequence = np.random.SeedSequence(self.seed, spawn_key=(_STREAM_INDEX[name],))
            made = self._made[name] = np.random.Generator(np.random.PCG64(sequence))
        return made

    def __iter__(self) -> Iterator[str]:
        return iter(NOISE_STREAMS)

    def __len__(self) -> int:
        return len(NOISE_STREAMS)

    def __contains__(self, name: object) -> bool:
        return name in _STREAM_INDEX


_STREAM_INDEX = {name: index for index, name in enumerate(NOISE_STREAMS)}


def noise_streams(seed: int) -> NoiseStreams:
    """One independent generator per noise source (:class:`NoiseStreams`).

    Parameters
    ----------
    seed : int
        The scenario's seed.

    Returns
    -------
    NoiseStreams
        The generators by source name, each seeded on first use.
    """
    return NoiseStreams(seed)


@dataclass(frozen=True)
class Noise:
    """Measurement and calibration errors, each drawn from its own seeded stream.

    Attributes
    ----------
    pixel_std : float
        Standard deviation (px) of white Gaussian noise added to every measured pixel (>= 0).
    depth_error : float
        With the ``"true"`` depth estimator, each point's depth estimate is its true depth times
        ``max(1 + depth_error * N(0, 1), 0.1)``, drawn once per run (>= 0).
    focal_error : float
        The controller's focal lengths are the true ones times ``1 + focal_error * N(0, 1)`` (>= 0).
    principal_point_error : float
        The controller's principal point is off by ``principal_point_error * N(0, 1)`` px (>= 0).
    seed : int
        Seed of the streams (>= 0).
    """

    pixel_std: float = 0.0
    depth_error: float = 0.0
    focal_error: float = 0.0
    principal_point_error: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("pixel_std", "depth_error", "focal_error", "principal_point_error"):
            _check_number(f"noise.{name}", getattr(self, name), minimum=0.0)
        require(isinstance(self.seed, numbers.Integral) and not isinstance(self.seed, (bool, np.bool_)),
                "noise.seed", self.seed, "must be an integer")
        require(self.seed >= 0, "noise.seed", self.seed, "must be >= 0")

    def streams(self) -> NoiseStreams:
        """The generators of the noise sources, seeded from ``seed``.

        Returns
        -------
        NoiseStreams
            One generator per noise source (:func:`noise_streams` of ``seed``).
        """
        return noise_streams(int(self.seed))


@dataclass(frozen=True)
class SimulationSettings:
    """Control period, stopping rules and limits of a run.

    Attributes
    ----------
    dt : float
        Control period (s, in ``(0, MAX_PERIOD]``, :data:`~mpcvs.validation.MAX_PERIOD` = 10 s);
        the plant is integrated exactly over it.
    duration : float
        Time limit (s, >= dt, at most :data:`MAX_STEPS` periods).
    tolerance_px : float
        The run has converged when every feature is within this distance (px, > 0) of its goal.
    max_depth : float or None
        The run stops as ``retreated`` when a point is farther than this (m); None means five times
        the largest depth at the initial or desired pose.
    camera_plane : float
        The run stops as ``camera_plane`` when a point comes closer than this depth (m, > 0).
    stop_on_lost : bool
        False (the default): a feature leaving the image does not end the run; it is reported not
        visible, the classical laws servo on the visible ones (``insufficient_features`` when they
        do not fix the control) and the predictive controllers predict the lost ones, until they
        come back. True: the run stops as ``left_image`` the moment a feature leaves the image, as
        the published comparisons count a lost feature as a failure (the scenarios of problems/
        that reproduce them say so).
    """

    dt: float = 0.05
    duration: float = 20.0
    tolerance_px: float = 0.5
    max_depth: float | None = None
    camera_plane: float = 1e-3
    stop_on_lost: bool = False

    def __post_init__(self) -> None:
        require(isinstance(self.stop_on_lost, (bool, np.bool_)), "simulation.stop_on_lost", self.stop_on_lost,
                "must be true or false")
        for name in ("dt", "duration", "tolerance_px", "camera_plane"):
            _check_number(f"simulation.{name}", getattr(self, name), positive=True)
        check_period("simulation.dt", self.dt)
        if self.max_depth is not None:
            _check_number("simulation.max_depth", self.max_depth, positive=True)
            require(self.max_depth > self.camera_plane, "simulation.max_depth", self.max_depth,
                    f"must exceed simulation.camera_plane = {self.camera_plane}")
        require(self.dt <= self.duration, "simulation.dt", self.dt,
                f"must not exceed simulation.duration = {self.duration}")
        require(self.duration / self.dt <= MAX_STEPS, "simulation.duration", self.duration,
                f"asks for {self.duration / self.dt:.3g} periods of {self.dt} s (at most {MAX_STEPS})")

    @property
    def steps(self) -> int:
        """Number of control periods in the time limit."""
        return int(round(self.duration / self.dt))
