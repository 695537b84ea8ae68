r"""Local stability of a classical law at the goal, as an LTI system (python-control).

Near the goal the pose displacement :math:`x \in \mathbb R^6` of the camera (twist coordinates)
changes the features by :math:`L x` (the true interaction matrix at the goal), and a proportional
law commands :math:`\xi = -\lambda \widehat L^{+} L x`. Over one control period :math:`\Delta t`
the closed loop is therefore, to first order (seed 002, "stability analysis"),

.. math:: x_{k+1} = (I - \lambda\,\Delta t\,\widehat L^{+} L)\, x_k ,

locally asymptotically stable when every eigenvalue of :math:`\widehat L^{+} L` has a positive real
part (the continuous-time condition :math:`\widehat L^{+} L > 0` of the seeds) and
:math:`\lambda\Delta t` is small enough for the discrete poles to stay in the unit disc.
:math:`\widehat L` is what the controller believes (its camera model, its depth estimates),
:math:`L` the true variation of the features it measures (through its own camera model), so
calibration and depth errors show up here.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from ..features.points import interaction_estimate, point_interaction_matrix
from ..geometry import transform_points
from ..laws.common import DEFAULT_LAW_GAIN
from ..sim.scenario import Scenario
from ..sim.settings import noise_streams

__all__ = ["LocalStability", "closed_loop_at_goal", "local_stability", "largest_stable_step",
           "spectral_radius_against_gain", "goal_interactions"]


@dataclass(frozen=True)
class LocalStability:
    """The linearized closed loop of a proportional law at the goal.

    Attributes
    ----------
    system : control.StateSpace
        :math:`x_{k+1} = A x_k` (discrete time, period ``dt``), outputs the pose displacement.
    poles : ndarray
        Its poles (eigenvalues of :math:`A`).
    stable : bool
        Every pole strictly inside the unit circle.
    rate : float
        The slowest per-second decay rate, :math:`-\\ln(\\max|p|)/\\Delta t` (1/s).
    """

    system: control.StateSpace
    poles: np.ndarray
    stable: bool
    rate: float


def closed_loop_at_goal(true_interaction: np.ndarray, estimate: np.ndarray, gain: float,
                        dt: float) -> LocalStability:
    r""":math:`x_{k+1} = (I - \lambda\Delta t\,\widehat L^{+} L)x_k` from the true L and the estimate.

    Parameters
    ----------
    true_interaction : numpy.ndarray, shape (k, 6)
        The true L at the goal.
    estimate : numpy.ndarray, shape (k, 6)
        The controller's estimate.
    gain : float
        :math:`\lambda` (1/s).
    dt : float
        Period (s).

    Returns
    -------
    LocalStability
        The system, its poles and rate.
    """
    a = np.eye(6) - gain * dt * np.linalg.pinv(estimate) @ true_interaction
    system = control.ss(a, np.zeros((6, 1)), np.eye(6), np.zeros((6, 1)), dt)
    poles = np.asarray(control.poles(system))
    radius = float(np.abs(poles).max())
    rate = -np.log(radius) / dt if radius > 0 else np.inf
    return LocalStability(system=system, poles=poles, stable=bool(radius < 1.0), rate=float(rate))


def largest_stable_step(true_interaction: np.ndarray, estimate: np.ndarray) -> float:
    r"""The supremum of :math:`\lambda\Delta t` keeping :math:`I - \lambda\Delta t\,\widehat L^{+} L` stable.

    A pole :math:`1 - \lambda\Delta t\,\mu` (:math:`\mu` an eigenvalue of :math:`\widehat L^{+} L`)
    lies in the unit disc iff :math:`\operatorname{Re}\mu > 0` and
    :math:`\lambda\Delta t < 2 \operatorname{Re}\mu / |\mu|^2`; the bound is the smallest of these
    (0 when some :math:`\operatorname{Re}\mu \le 0`: no gain is stable). With :math:`\widehat L = L`
    of full rank every :math:`\mu = 1` and the bound is 2.

    Parameters
    ----------
    true_interaction : numpy.ndarray, shape (k, 6)
        The true L at the goal.
    estimate : numpy.ndarray, shape (k, 6)
        The controller's estimate.

    Returns
    -------
    float
        The supremum (inf when every gain is stable).
    """
    mu = np.linalg.eigvals(np.linalg.pinv(estimate) @ true_interaction)
    if (mu.real <= 0).any():
        return 0.0
    return float(np.min(2.0 * mu.real / np.abs(mu) ** 2))


def spectral_radius_against_gain(true_interaction: np.ndarray, estimate: np.ndarray, gains: np.ndarray,
                                 dt: float) -> np.ndarray:
    r"""The largest pole modulus of :func:`closed_loop_at_goal` for each gain (for plots against lambda).

    Parameters
    ----------
    true_interaction : numpy.ndarray, shape (k, 6)
        The true L at the goal.
    estimate : numpy.ndarray, shape (k, 6)
        The controller's estimate.
    gains : numpy.ndarray
        Gains :math:`\lambda` (1/s).
    dt : float
        Period (s).

    Returns
    -------
    numpy.ndarray
        The spectral radius for each gain.
    """
    return np.array([np.abs(closed_loop_at_goal(true_interaction, estimate, float(g), dt).poles).max()
                     for g in np.asarray(gains, dtype=float)])


def goal_interactions(scenario: Scenario, interaction: str = "current",
                      seed: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(L, L_hat)`` at the goal: the true interaction matrix in the controller's coordinates and
    the controller's estimate (see :func:`local_stability`).

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    interaction : {'current', 'desired', 'mean'}, optional
        The controller's choice of L.
    seed : int, optional
        Seed of the controller's errors.

    Returns
    -------
    L : numpy.ndarray, shape (k, 6)
        The true matrix.
    L_hat : numpy.ndarray, shape (k, 6)
        The estimate.
    """
    streams = noise_streams(scenario.noise.seed if seed is None else seed)
    camera, depth_estimator, _ = scenario.controller_view(streams)
    points = transform_points(scenario.desired_pose, scenario.target_points)
    true = point_interaction_matrix(points[:, 0] / points[:, 2], points[:, 1] / points[:, 2], points[:, 2])
    # the controller reads the features through its own camera: s_c = A_c^-1 A m
    to_controller = np.linalg.solve(camera.pixel_jacobian, scenario.camera.pixel_jacobian)
    true = np.kron(np.eye(scenario.n_points), to_controller) @ true
    seen = camera.to_normalized(scenario.desired_pixels())
    believed = point_interaction_matrix(seen[:, 0], seen[:, 1], depth_estimator.estimate(points[:, 2]))
    # at the goal the current and desired features coincide: all three choices give the same L_hat
    estimate = interaction_estimate(interaction, believed, believed)
    return true, estimate


def local_stability(scenario: Scenario, interaction: str = "current", gain: float = DEFAULT_LAW_GAIN,
                    seed: int | None = None) -> LocalStability:
    r"""Local stability at the goal of IBVS with ``interaction`` on ``scenario``.

    The controller's view (camera model and depth estimates at the goal) is drawn from the
    scenario's noise settings as :func:`mpcvs.simulate` draws it (same ``seed``, by default the
    scenario's).

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    interaction : {'current', 'desired', 'mean'}, optional
        The controller's choice of L.
    gain : float, optional
        :math:`\lambda` (1/s).
    seed : int, optional
        Seed of the calibration and depth errors (the scenario's by default).

    Returns
    -------
    LocalStability
        The linearized closed loop.
    """
    true, estimate = goal_interactions(scenario, interaction, seed)
    return closed_loop_at_goal(true, estimate, gain, scenario.simulation.dt)
