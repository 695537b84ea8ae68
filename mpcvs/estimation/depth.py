r"""Depth estimators: the depth :math:`\hat Z_i` of each point that the interaction matrix uses.

* :class:`TrueDepth` -- the simulator's depths (an oracle: a real camera does not measure them;
  simulation only, it reads them from the simulated world it is bound to,
  :class:`mpcvs.measurement.Truth`), times a per-point factor :math:`\max(1 + \sigma_Z\,\mathcal N(0, 1), 0.1)` drawn once per run from
  the depth stream, to simulate a depth error;
* :class:`DesiredDepth` -- the depths at the goal, :math:`\hat Z_i = Z_i^*` (seed 002's
  constant-L choice applied to the current L);
* :class:`ConstantDepth` -- one constant value for every point, as Corke's toolbox (``depth=``)
  and ViSP (``vpFeaturePoint::set_Z``) do when no depth is measured.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from ..controller import require
from ..errors import ConfigurationError
from ..measurement import Truth

__all__ = ["DepthEstimator", "TrueDepth", "DesiredDepth", "ConstantDepth"]


class DepthEstimator(ABC):
    """Depth estimates of the N points at each step (module docstring)."""

    #: True when the estimate uses the simulator's ground truth.
    oracle: bool = False

    def observe(self, pixels: np.ndarray, visible: np.ndarray, twist: np.ndarray, dt: float) -> None:
        """Take the measured ``pixels`` (N, 2) and the camera ``twist`` held over the last ``dt``
        seconds (called by :class:`mpcvs.Servo` before :meth:`measure`; estimators from motion use
        it). A point not ``visible`` keeps its estimate.

        Parameters
        ----------
        pixels : numpy.ndarray, shape (N, 2)
            Measured pixels.
        visible : numpy.ndarray of bool, shape (N,)
            Visibility flags.
        twist : numpy.ndarray, shape (6,)
            Camera twist held over the last period.
        dt : float
            The period (s).
        """

    @abstractmethod
    def estimate(self, true_depths: np.ndarray | None) -> np.ndarray:
        """Depth estimates (N,) the estimator gives when the true depths are ``true_depths`` (read by
        oracle estimators only: the analyses evaluate an estimator on chosen configurations).

        Parameters
        ----------
        true_depths : numpy.ndarray or None, shape (N,)
            The true depths (read by oracle estimators only).
        """

    def measure(self, measured: np.ndarray, visible: np.ndarray) -> np.ndarray:
        """Depth estimates (N,) of this step's measured pixels (what :class:`mpcvs.Servo` calls);
        estimators that read the image override it, the others ignore the pixels.

        Parameters
        ----------
        measured : numpy.ndarray, shape (N, 2)
            Measured pixels (NaN where not visible).
        visible : numpy.ndarray of bool, shape (N,)
            Visibility flags.

        Returns
        -------
        numpy.ndarray, shape (N,)
            Depth estimates (m).
        """
        return self.estimate(None)

    @abstractmethod
    def settings(self) -> dict[str, Any]:
        """Description for the run metadata."""


class TrueDepth(DepthEstimator):
    """The simulator's depths times fixed per-point factors (an oracle, simulation only).

    Parameters
    ----------
    factors : (N,) array
        The per-point depth-error factors.
    truth : Truth, optional
        The simulated world the depths are read from by :meth:`measure` (:meth:`bind`).
    """

    oracle = True

    def __init__(self, factors: np.ndarray, truth: Truth | None = None):
        self.factors = np.asarray(factors, dtype=float)
        self._out = np.zeros_like(self.factors)
        self.truth = truth

    @classmethod
    def with_error(cls, n_points: int, depth_error: float, rng: np.random.Generator,
                   truth: Truth | None = None) -> "TrueDepth":
        """Factors ``max(1 + depth_error * N(0, 1), 0.1)`` drawn from ``rng`` (ones without error).

        Parameters
        ----------
        n_points : int
            Number of points N.
        depth_error : float
            Relative standard deviation of the factors.
        rng : numpy.random.Generator
            Stream of the draws.
        truth : Truth, optional
            The truth to read the depths from (bound later otherwise).
        """
        draws = rng.standard_normal(n_points)
        return cls(np.maximum(1.0 + depth_error * draws, 0.1) if depth_error > 0 else np.ones(n_points), truth)

    def bind(self, truth: Truth) -> None:
        """Read the true depths from ``truth`` (the simulated world, or a recorded run).

        Parameters
        ----------
        truth : Truth
            The simulated world's truth, or a recorded run's.
        """
        self.truth = truth

    def estimate(self, true_depths: np.ndarray | None) -> np.ndarray:
        np.multiply(true_depths, self.factors, out=self._out)
        return self._out

    def measure(self, measured: np.ndarray, visible: np.ndarray) -> np.ndarray:
        if self.truth is None:
            raise ConfigurationError("estimation.depth = 'true': the oracle depth is simulation only; bind it to "
                                     "the simulated world (TrueDepth.bind) or choose a depth estimator")
        return self.estimate(self.truth.depths)

    def settings(self) -> dict[str, Any]:
        return {"depth": "true", "oracle": True, "factors": self.factors.tolist()}


class DesiredDepth(DepthEstimator):
    """The depths at the goal, held constant.

    Parameters
    ----------
    desired_depths : numpy.ndarray, shape (N,)
        The depths at the goal (m).
    """

    def __init__(self, desired_depths: np.ndarray):
        self.depths = np.asarray(desired_depths, dtype=float).copy()

    def estimate(self, true_depths: np.ndarray | None) -> np.ndarray:
        return self.depths

    def settings(self) -> dict[str, Any]:
        return {"depth": "desired", "oracle": False}


class ConstantDepth(DepthEstimator):
    """One constant depth (m) for every point.

    Parameters
    ----------
    value : float
        The depth (m).
    n_points : int
        Number of points N.
    """

    def __init__(self, value: float, n_points: int):
        require(isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                and value > 0, "estimation.depth", value, "a constant depth must be a finite number > 0 (m)")
        self.value = float(value)
        self.depths = np.full(n_points, self.value)

    def estimate(self, true_depths: np.ndarray | None) -> np.ndarray:
        return self.depths

    def settings(self) -> dict[str, Any]:
        return {"depth": self.value, "oracle": False}
