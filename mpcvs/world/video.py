"""Camera frames written as a video (OpenCV's ``cv2.VideoWriter``), atomically: the frames go to a
temporary file beside the target, renamed over it when the video is closed whole (a crash leaves
no half-written file)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from ..errors import ConfigurationError
from ..validation import check_number

__all__ = ["FrameVideo", "FOURCC"]

#: The codec for each container (both in every OpenCV build, headless included).
FOURCC = {".avi": "MJPG", ".mp4": "mp4v"}


class FrameVideo:
    """A video file of grey-level frames; ``with FrameVideo(path, fps, (w, h)) as v: v.write(frame)``.

    Parameters
    ----------
    path : str or Path
        The video file; its suffix (one of :data:`FOURCC`) chooses the codec.
    fps : float
        Frames per second (> 0).
    size : tuple of int
        ``(width, height)`` of the frames (px).

    Raises
    ------
    ConfigurationError
        When the suffix is not one of :data:`FOURCC`, ``fps`` is not positive or OpenCV cannot write
        the file.
    """

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int]):
        self.path = Path(path)
        if self.path.suffix not in FOURCC:
            raise ConfigurationError(f"video = {str(path)!r}: must end in one of {tuple(FOURCC)}")
        self.fps = check_number("video fps", fps, positive=True)
        self.size = (int(size[0]), int(size[1]))
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.", suffix=self.path.suffix)
        os.close(fd)
        self._tmp = tmp
        self._writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*FOURCC[self.path.suffix]), self.fps,
                                       self.size, isColor=False)
        if not self._writer.isOpened():
            os.unlink(tmp)
            raise ConfigurationError(f"video = {str(path)!r}: OpenCV cannot write this container here")
        self.frames = 0

    def write(self, frame: np.ndarray) -> None:
        """Append one frame.

        Parameters
        ----------
        frame : numpy.ndarray
            An (H, W) uint8 image of the video's size.

        Raises
        ------
        ConfigurationError
            When its shape or dtype differs.
        """
        if frame.shape[::-1] != self.size or frame.dtype != np.uint8:
            raise ConfigurationError(f"frame of shape {frame.shape} and dtype {frame.dtype}: the video is "
                                     f"{self.size[0]} x {self.size[1]} uint8")
        self._writer.write(frame)
        self.frames += 1

    def close(self, keep: bool = True) -> None:
        """Finish the file and rename it over ``path`` (or remove it).

        Parameters
        ----------
        keep : bool, optional
            False: remove the temporary file instead (a failed recording).
        """
        if self._writer is None:
            return
        self._writer.release()
        self._writer = None
        if keep:
            os.replace(self._tmp, self.path)
        else:
            os.unlink(self._tmp)

    def __enter__(self) -> "FrameVideo":
        return self

    def __exit__(self, kind: object, value: object, trace: object) -> None:
        self.close(keep=kind is None)
