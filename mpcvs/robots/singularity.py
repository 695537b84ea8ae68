r"""Singularity measures of a Jacobian: singular values, rank, manipulability, condition number.

Yoshikawa's manipulability (Yoshikawa, "Manipulability of robotic mechanisms", IJRR 4(2), 1985):

.. math:: w(q) = \sqrt{\det(J J^T)} = \prod_{i=1}^{\min(m, n)} \sigma_i(J),

computed from the singular values (NumPy), so it is exactly 0, never NaN, at a singularity; the
CasADi form is :math:`\sqrt{\max(0, \det(J J^T))}` (or :math:`J^TJ` when :math:`n < m`).
``rows`` selects the task components (e.g. ``(0, 1)`` for the planar arm's :math:`v_x, v_y`:
its full 6 x 2 Jacobian keeps rank 2 when stretched, through the :math:`\omega_z` row).
"""

from __future__ import annotations

from typing import Any, Sequence

import casadi as ca
import numpy as np

from ..backend import is_symbolic
from ..errors import GeometryError

__all__ = ["singular_values", "jacobian_rank", "is_singular", "manipulability", "condition_number"]

#: Relative tolerance on sigma_i / sigma_max below which a direction counts as lost.
DEFAULT_RTOL = 1e-9


def _select(jacobian: Any, rows: Sequence[int] | None) -> np.ndarray:
    j = np.asarray(jacobian, dtype=float)
    if j.ndim != 2:
        raise GeometryError(f"a Jacobian is a 2-D array, got shape {j.shape}")
    if rows is not None:
        j = j[list(rows), :]
    if not np.all(np.isfinite(j)):
        raise GeometryError("the Jacobian has non-finite entries")
    return j


def singular_values(jacobian: Any, rows: Sequence[int] | None = None) -> np.ndarray:
    """Singular values, largest first (``min(m, n)`` of them).

    Parameters
    ----------
    jacobian : numpy.ndarray or casadi.SX, shape (m, n)
        The Jacobian.
    rows : sequence of int, optional
        Rows kept (all by default).

    Returns
    -------
    numpy.ndarray
        The singular values.
    """
    return np.linalg.svd(_select(jacobian, rows), compute_uv=False)


def jacobian_rank(jacobian: Any, rows: Sequence[int] | None = None, rtol: float = DEFAULT_RTOL) -> int:
    r"""Number of singular values above :math:`\text{rtol}\;\sigma_{max}`.

    Parameters
    ----------
    jacobian : numpy.ndarray or casadi.SX, shape (m, n)
        The Jacobian.
    rows : sequence of int, optional
        Rows kept (all by default).
    rtol : float, optional
        Relative tolerance on :math:`\sigma_{max}`.

    Returns
    -------
    int
        The numerical rank.
    """
    sigma = singular_values(jacobian, rows)
    if sigma.size == 0 or sigma[0] == 0.0:
        return 0
    return int(np.count_nonzero(sigma > rtol * sigma[0]))


def is_singular(jacobian: Any, rows: Sequence[int] | None = None, rtol: float = DEFAULT_RTOL) -> bool:
    r"""True when the (selected) Jacobian has lost rank: rank < min(m, n).

    Parameters
    ----------
    jacobian : numpy.ndarray or casadi.SX, shape (m, n)
        The Jacobian.
    rows : sequence of int, optional
        Rows kept (all by default).
    rtol : float, optional
        Relative tolerance on :math:`\sigma_{max}`.

    Returns
    -------
    bool
        Whether rank < min(m, n).
    """
    j = _select(jacobian, rows)
    return jacobian_rank(j, None, rtol) < min(j.shape)


def manipulability(jacobian: Any, rows: Sequence[int] | None = None) -> Any:
    r"""Yoshikawa's measure (module docstring); a CasADi expression for a symbolic Jacobian.

    Parameters
    ----------
    jacobian : numpy.ndarray or casadi.SX, shape (m, n)
        The Jacobian.
    rows : sequence of int, optional
        Rows kept (all by default).

    Returns
    -------
    float or casadi.SX
        :math:`\sqrt{\det(J J^T)}`.
    """
    if is_symbolic(jacobian):
        j = jacobian if rows is None else jacobian[list(rows), :]
        m, n = j.shape
        gram = j @ j.T if m <= n else j.T @ j
        return ca.sqrt(ca.fmax(0.0, ca.det(gram)))
    return float(np.prod(singular_values(jacobian, rows)))


def condition_number(jacobian: Any, rows: Sequence[int] | None = None) -> float:
    r""":math:`\sigma_{max}/\sigma_{min}`; ``inf`` (not NaN) at a singularity.

    Parameters
    ----------
    jacobian : numpy.ndarray or casadi.SX, shape (m, n)
        The Jacobian.
    rows : sequence of int, optional
        Rows kept (all by default).

    Returns
    -------
    float
        The condition number.
    """
    sigma = singular_values(jacobian, rows)
    if sigma.size == 0 or sigma[-1] <= DEFAULT_RTOL * max(sigma[0], np.finfo(float).tiny):
        return float("inf")
    return float(sigma[0] / sigma[-1])
