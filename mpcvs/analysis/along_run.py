r"""Stability indicators of a proportional law along a recorded run (seeds 001 and 002).

With :math:`e = s - s^*` and :math:`\xi = -\lambda \widehat L^{+} e`, the error obeys
:math:`\dot e = -\lambda L \widehat L^{+} e`. With :math:`k = 6` features, :math:`L\widehat L^{+}`
is square and the Lyapunov function :math:`\tfrac12\|e\|^2` decreases when the symmetric part of
:math:`L \widehat L^{+}` is positive definite; with :math:`k > 6` the same holds for
:math:`\widehat L^{+} L` (6 x 6) on the task :math:`e' = \widehat L^{+} e`, and the law can stop in a
**local minimum**: :math:`e \ne 0` with :math:`\widehat L^{+} e = 0` (:math:`e` orthogonal to the
range of :math:`\widehat L`). Along a run this module evaluates, at each recorded step,

* ``min_eigenvalue``: the smallest eigenvalue of :math:`\tfrac12 (M + M^T)`, :math:`M = L\widehat L^{+}`
  (k = 6) or :math:`\widehat L^{+} L` (k > 6); positive: locally decreasing;
* ``condition``: the condition number of :math:`\widehat L` (SVD);
* ``range_fraction``: :math:`\|\widehat L \widehat L^{+} e\| / \|e\|`, the share of the error the law
  can act on; ``local_minimum`` flags :math:`e \ne 0` (pixel error above the run's tolerance) with
  ``range_fraction`` below ``tolerance``.

:math:`L` is the true interaction matrix at the recorded true points (seen through the
controller's camera model, as in :mod:`mpcvs.analysis.stability`); :math:`\widehat L` is the one the
controller builds: from the features (the recorded true pixels through its camera model: pixel
noise is not recorded and is left out), its depth estimates (the scenario's depth estimator applied
to the recorded depths) and its choice current / desired / mean. Both are rebuilt from the run and
the scenario it was simulated on; the harness records nothing extra.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigurationError
from ..features.points import interaction_estimate, point_interaction_matrix
from ..geometry import transform_points
from ..sim.run import Run
from ..sim.scenario import Scenario
from ..sim.settings import noise_streams
from ..validation import check_choice, check_number

__all__ = ["RunStability", "stability_along_run", "stability_indicators"]


@dataclass(frozen=True)
class RunStability:
    """Stability indicators at each step of a run (module docstring).

    Parameters
    ----------
    time : numpy.ndarray, shape (K,)
        Times (s).
    min_eigenvalue : numpy.ndarray, shape (K,)
        Smallest eigenvalue of the symmetric part of the product.
    condition : numpy.ndarray, shape (K,)
        Condition number of the estimate.
    range_fraction : numpy.ndarray, shape (K,)
        Fraction of the error in the range of the estimate.
    local_minimum : numpy.ndarray of bool, shape (K,)
        Steps at a local minimum.
    product : str
        Which product (``'L L_hat^+'`` or ``'L_hat^+ L'``).
    """

    time: np.ndarray
    min_eigenvalue: np.ndarray
    condition: np.ndarray
    range_fraction: np.ndarray
    local_minimum: np.ndarray
    product: str

    def to_pandas(self) -> Any:
        """The indicators as a pandas DataFrame, one row per step.

        Returns
        -------
        pandas.DataFrame
            Columns ``time``, ``min_eigenvalue``, ``condition``, ``range_fraction``, ``local_minimum``.
        """
        import pandas as pd

        return pd.DataFrame({"time": self.time, "min_eigenvalue": self.min_eigenvalue, "condition": self.condition,
                             "range_fraction": self.range_fraction, "local_minimum": self.local_minimum})


def stability_indicators(true: np.ndarray, estimate: np.ndarray, error: np.ndarray) -> tuple[float, float, float]:
    r"""``(min_eigenvalue, condition, range_fraction)`` of one step (module docstring).

    ``true`` and ``estimate`` are the k x 6 matrices :math:`L` and :math:`\widehat L`, ``error`` e.

    Parameters
    ----------
    true : numpy.ndarray, shape (k, 6)
        :math:`L`.
    estimate : numpy.ndarray, shape (k, 6)
        :math:`\widehat L`.
    error : numpy.ndarray, shape (k,)
        The error e.

    Returns
    -------
    min_eigenvalue, condition, range_fraction : float
        The three indicators.
    """
    pinv = np.linalg.pinv(estimate)
    product = true @ pinv if true.shape[0] == 6 else pinv @ true
    symmetric = 0.5 * (product + product.T)
    singular = np.linalg.svd(estimate, compute_uv=False)
    condition = singular[0] / singular[-1] if singular[-1] > 0 else np.inf
    norm = np.linalg.norm(error)
    fraction = np.linalg.norm(estimate @ (pinv @ error)) / norm if norm > 0 else 1.0
    return float(np.linalg.eigvalsh(symmetric)[0]), float(condition), float(fraction)


def stability_along_run(run: Run, scenario: Scenario, interaction: str | None = None,
                        tolerance: float = 1e-3) -> RunStability:
    r"""The indicators of a point-feature proportional law along ``run`` (module docstring).

    Parameters
    ----------
    run : Run
        A run of ``scenario`` (its controller camera must be the one the scenario draws).
    scenario : Scenario
        The scenario the run was simulated on (for a sweep: the sample's scenario).
    interaction : {"current", "desired", "mean"}, optional
        :math:`\widehat L`; by default the run controller's setting, else ``"current"`` (for a
        controller without one, e.g. the NMPC: the indicators of that law along its trajectory).
    tolerance : float
        ``range_fraction`` below this, with the pixel error above the run's tolerance, is a local
        minimum.

    Returns
    -------
    RunStability
        The indicators at each step.
    """
    settings = run.meta.get("settings", {}) or {}
    choice = interaction or settings.get("interaction", "current")
    check_choice("interaction", choice, ("current", "desired", "mean"))
    check_number("tolerance", tolerance, minimum=0.0)
    servoed = [f.get("feature") for f in run.meta.get("features", [{"feature": "points"}])]
    if servoed != ["points"]:
        raise ConfigurationError(f"run {run.name!r} servoes {servoed}: the along-run analysis covers image-point "
                                 "tasks only")
    seed = int(run.meta.get("noise", {}).get("seed", scenario.noise.seed))
    camera, depth_estimator, _ = scenario.controller_view(noise_streams(seed))
    recorded = run.meta.get("controller_camera")
    if recorded is not None and not np.allclose(recorded, camera.intrinsics, rtol=1e-12, atol=1e-9):
        raise ConfigurationError(f"run {run.name!r} was not simulated on scenario {scenario.name!r} with noise seed "
                                 f"{seed}: its controller camera {recorded} differs from {list(camera.intrinsics)}")
    n = scenario.n_points
    to_controller = np.kron(np.eye(n), np.linalg.solve(camera.pixel_jacobian, scenario.camera.pixel_jacobian))
    desired_points = transform_points(scenario.desired_pose, scenario.target_points)
    desired_depths = depth_estimator.estimate(desired_points[:, 2]).copy() \
        if hasattr(depth_estimator, "factors") else desired_points[:, 2]
    seen_goal = camera.to_normalized(scenario.desired_pixels())
    desired = point_interaction_matrix(seen_goal[:, 0], seen_goal[:, 1], desired_depths)
    use_desired_depth = settings.get("depth") == "desired"
    truth = scenario.camera.to_normalized(run.pixels)
    seen = camera.to_normalized(run.pixels)
    tol_px = float(run.meta.get("tolerance_px", scenario.simulation.tolerance_px))
    out = np.zeros((len(run), 3))
    for k in range(len(run)):
        z = run.depths[k]
        true = to_controller @ point_interaction_matrix(truth[k, :, 0], truth[k, :, 1], z)
        depths = desired_depths if use_desired_depth else depth_estimator.estimate(z)
        current = point_interaction_matrix(seen[k, :, 0], seen[k, :, 1], depths)
        estimate = interaction_estimate(choice, current, desired)
        out[k] = stability_indicators(true, estimate, to_controller @ run.error[k])
    local = (run.pixel_error > tol_px) & (out[:, 2] < tolerance)
    return RunStability(time=run.time.copy(), min_eigenvalue=out[:, 0], condition=out[:, 1],
                        range_fraction=out[:, 2], local_minimum=local,
                        product="L L_hat^+" if 2 * n == 6 else "L_hat^+ L")
