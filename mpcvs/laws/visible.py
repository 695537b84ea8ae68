r"""What the classical laws share when features are lost: the visible subset and its rows.

A point reported not visible (``Observation.visible``) takes its rows out of a law's task: the law
servoes on the rows of the visible points while they determine the control, i.e. while their
matrix :math:`M_v` (k_v x 6) has the rank the control needs (six for the camera twist; four for
the partitioned law's :math:`L_{xy}`), and inverts it there by the truncated SVD,
:math:`M_v^+ r = V_r \Sigma_r^{-1} U_r^T r` (singular values above ``rcond`` times the largest:
NumPy's :func:`numpy.linalg.pinv` cut-off). With fewer, the step is reported
``insufficient_features`` (:attr:`~mpcvs.controller.Status.INSUFFICIENT_FEATURES`); the laws on an
estimated interaction matrix or adaptive parameters hold their estimates across the loss.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..controller import Command, Observation, Status

__all__ = ["lost_points", "point_rows", "row_dependencies", "rows_solve", "loss_message", "insufficient"]


def lost_points(observation: Observation) -> np.ndarray:
    """(N,) bool: the points reported not visible (``Observation.visible``; by default those whose
    measured pixels are not finite)."""
    return ~np.asarray(observation.visible, bool)


def point_rows(visible: np.ndarray, per_point: int = 2) -> np.ndarray:
    """(per_point N,) bool: the rows of the visible points in a task stacked point by point."""
    return np.repeat(np.asarray(visible, bool), per_point)


def row_dependencies(evaluate: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
                     desired_pixels: np.ndarray, desired_depths: np.ndarray) -> np.ndarray:
    """(N, k) bool: the task rows that read point i's pixels or depth, found by evaluating the
    step at the goal with that point alone made NaN (NaN propagates exactly through the compiled
    expressions). ``evaluate(pixels (N, 2), depths (N,))`` returns the step's ``(error (k,),
    matrix (k, m))``."""
    desired_pixels = np.asarray(desired_pixels, float).reshape(-1, 2)
    rows = []
    for i in range(len(desired_pixels)):
        pixels, depths = desired_pixels.copy(), np.array(desired_depths, dtype=float)
        pixels[i], depths[i] = np.nan, np.nan
        error, matrix = evaluate(pixels, depths)
        rows.append(~(np.isfinite(error) & np.isfinite(matrix).all(axis=1)))
    return np.array(rows, dtype=bool).reshape(len(desired_pixels), -1)


def rows_solve(matrix: np.ndarray, rhs: np.ndarray, rcond: float) -> tuple[np.ndarray, int]:
    r"""``(M^+ r, numerical rank)`` by the truncated SVD of the module docstring (a zero direction
    and rank 0 for a zero or empty matrix)."""
    matrix = np.asarray(matrix, float)
    if matrix.size == 0:
        return np.zeros(matrix.shape[1]), 0
    u, sigma, vt = np.linalg.svd(matrix, full_matrices=False)
    keep = sigma > rcond * sigma[0] if sigma[0] > 0 else np.zeros(sigma.size, bool)
    return vt[keep].T @ ((u[:, keep].T @ rhs) / sigma[keep]), int(keep.sum())


def loss_message(lost: np.ndarray, rows: int | None = None, of: int | None = None) -> str:
    """``"l of N points not visible[, r of k rows used]"``."""
    text = f"{int(np.sum(lost))} of {np.size(lost)} points not visible"
    return text if rows is None else f"{text}, {rows} of {of} rows used"


def insufficient(size: int, message: str) -> Command:
    """The finite zero command of a step whose visible features do not determine the control."""
    return Command(control=np.zeros(size), status=Status.INSUFFICIENT_FEATURES, message=f"{message}: zero command")
