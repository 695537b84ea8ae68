r"""The timing of a real camera: a frame rate of its own, an image-to-command latency, jitter, drops.

The control loop ticks every :math:`\Delta t`; the camera captures a frame every
:math:`T = 1/f` (``frame_rate``; by default one per control period). A frame is taken at the first
control tick at or after each frame time :math:`jT` (sample and hold: exact when :math:`\Delta t`
divides :math:`T`), and its measurement reaches the controller :math:`d\,T` later (``latency_frames
= d``, the exposure, transfer and detection time of a real camera), plus a non-negative jitter
:math:`|\mathcal N(0, \sigma_j^2)|` (``jitter`` = :math:`\sigma_j`, s); it is delivered at the first
tick at or after that time. A frame is dropped (never delivered) with probability ``drop_rate``.
At every tick the controller gets the latest measurement delivered so far, with its capture time
(``timestamp``); before the first one arrives it gets nothing (every feature not visible).
Jitter and drops draw from the ``timing`` random stream.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..validation import check_integer, check_number

__all__ = ["CameraTiming", "FrameClock"]

#: Times within this many seconds are the same instant (ticks are k * dt in floating point).
TIME_EPS = 1e-9


@dataclass(frozen=True)
class CameraTiming:
    """Frame rate, latency, jitter and dropped frames (module docstring).

    Attributes
    ----------
    frame_rate : float or None
        Frames per second (> 0); None: one frame per control period.
    latency_frames : int
        Image-to-command latency, in frame periods (>= 0).
    jitter : float
        Standard deviation (s, >= 0) of the extra, non-negative delay of each frame.
    drop_rate : float
        Probability that a frame is lost, in [0, 1).
    """

    frame_rate: float | None = None
    latency_frames: int = 0
    jitter: float = 0.0
    drop_rate: float = 0.0

    def __post_init__(self) -> None:
        if self.frame_rate is not None:
            check_number("sensor.frame_rate", self.frame_rate, positive=True)
        check_integer("sensor.latency_frames", self.latency_frames, minimum=0, maximum=1000)
        check_number("sensor.jitter", self.jitter, minimum=0.0)
        check_number("sensor.drop_rate", self.drop_rate, minimum=0.0)
        if self.drop_rate >= 1.0:
            check_number("sensor.drop_rate", self.drop_rate, maximum=0.999999)

    @property
    def ideal(self) -> bool:
        """True when every control period gets the frame it captured (today's ideal sensor)."""
        return self.frame_rate is None and self.latency_frames == 0 and self.jitter == 0 and self.drop_rate == 0

    def period(self, dt: float) -> float:
        """The frame period :math:`T = 1/f`.

        Parameters
        ----------
        dt : float
            The control period (s), the frame period when ``frame_rate`` is None.

        Returns
        -------
        float
            T (s).
        """
        return dt if self.frame_rate is None else 1.0 / self.frame_rate

    def settings(self) -> dict[str, Any]:
        """The timing's description for the run metadata.

        Returns
        -------
        dict
            The four fields (JSON types).
        """
        return {"frame_rate": self.frame_rate, "latency_frames": self.latency_frames, "jitter": self.jitter,
                "drop_rate": self.drop_rate}


class FrameClock:
    """When frames are captured and when their measurements arrive (module docstring).

    Parameters
    ----------
    timing : CameraTiming
        The camera's timing.
    dt : float
        The control period (s).
    rng : numpy Generator
        The ``timing`` stream (jitter and drops).
    """

    def __init__(self, timing: CameraTiming, dt: float, rng: np.random.Generator):
        self.timing = timing
        self.period = timing.period(dt)
        self.rng = rng
        self._next_frame = 0.0
        self._queue: list[tuple[float, float, int, Any]] = []  # (arrival, capture, frame, payload)
        self._latest: tuple[float, Any] | None = None
        self.frames = 0
        self.dropped = 0

    def due(self, t: float) -> bool:
        """Whether the camera captures a frame at tick ``t`` (then call :meth:`push`).

        Parameters
        ----------
        t : float
            The tick's time (s).

        Returns
        -------
        bool
            True at the first tick at or after the next frame time.
        """
        if t + TIME_EPS < self._next_frame:
            return False
        self._next_frame += self.period * max(1, math.floor((t + TIME_EPS - self._next_frame) / self.period) + 1)
        return True

    def push(self, t: float, payload: Any) -> None:
        """The measurement of the frame captured at ``t``: scheduled, or dropped.

        It arrives :math:`d\\,T` plus the jitter later (module docstring).

        Parameters
        ----------
        t : float
            The capture time (s).
        payload : object
            The measurement.
        """
        self.frames += 1
        timing = self.timing
        if timing.drop_rate > 0 and self.rng.random() < timing.drop_rate:
            self.dropped += 1
            return
        delay = timing.latency_frames * self.period
        if timing.jitter > 0:
            delay += abs(timing.jitter * self.rng.standard_normal())
        heapq.heappush(self._queue, (t + delay, t, self.frames, payload))

    def deliver(self, t: float) -> tuple[float, Any] | None:
        """The latest measurement arrived by tick ``t``.

        Parameters
        ----------
        t : float
            The tick's time (s).

        Returns
        -------
        tuple or None
            ``(capture time, payload)``, or None before the first arrives.
        """
        while self._queue and self._queue[0][0] <= t + TIME_EPS:
            _, capture, _, payload = heapq.heappop(self._queue)
            if self._latest is None or capture > self._latest[0]:  # jitter may reorder arrivals
                self._latest = (capture, payload)
        return self._latest
