r"""The rank test of the classical laws: on singular values, relative, at the cost of a norm.

A law inverts a matrix :math:`J` (an interaction matrix :math:`\widehat L`, or the feature Jacobian
:math:`\widehat J_s = \widehat L\,{}^cJ` of an arm) that should have the rank :math:`r` of its
structure. It counts as rank-deficient when

.. math:: \rho(J) = \sigma_r(J) / \sigma_1(J) \le \text{rcond},

:math:`\sigma_1 \ge \dots \ge \sigma_r` its largest singular values (a relative threshold: the
test does not depend on the units of :math:`J`). The diagonal of an unpivoted QR factor is not such
a test: its smallest entry can stay far above :math:`\sigma_r` (Golub and Van Loan, *Matrix
Computations*, 4th ed., sec. 5.4.1), and at a configuration of an arm whose singular values are
:math:`1.6\cdot 10^{-7}` apart in ratio the diagonal ratio was above :math:`10^{-6}`.

A singular value decomposition per step would cost more than the rest of a compiled step, so the
step Function computes the bound

.. math:: \underline\rho = \frac{1}{\lVert J\rVert_F\,\lVert J^{+}\rVert_F}, \qquad
          \frac{\rho}{r} \le \underline\rho \le \rho,

from the pseudo-inverse it builds anyway (:math:`\lVert J\rVert_F^2 = \sum_i \sigma_i^2`,
:math:`\lVert J^+\rVert_F^2 = \sum_i \sigma_i^{-2}`, each within a factor :math:`r` of
:math:`\sigma_1^2` and :math:`\sigma_r^{-2}`). When :math:`\underline\rho > \text{rcond}` the
matrix is regular (:math:`\rho \ge \underline\rho`) and nothing more is computed; otherwise (a
factor :math:`r` above the threshold, or a non-finite pseudo-inverse) :func:`is_regular` decides on
the singular values themselves (NumPy's SVD), so the test is exactly :math:`\rho > \text{rcond}`.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = ["frobenius_ratio", "singular_ratio", "has_rank", "is_regular"]


def frobenius_ratio(j: ca.SX, pinv: ca.SX) -> ca.SX:
    r"""The lower bound :math:`\underline\rho` of :math:`\sigma_r/\sigma_1` (module docstring).

    .. math:: \underline\rho = 1/(\lVert J\rVert_F \lVert J^+\rVert_F)

    Parameters
    ----------
    j : casadi.SX
        The matrix :math:`J`.
    pinv : casadi.SX
        Its pseudo-inverse :math:`J^+`.

    Returns
    -------
    casadi.SX
        :math:`\underline\rho`; NaN or 0 when ``pinv`` is not finite.
    """
    return 1.0 / (ca.norm_fro(j) * ca.norm_fro(pinv))


def singular_ratio(j: np.ndarray, rank: int) -> float:
    r""":math:`\sigma_r / \sigma_1` of ``j`` (0 for a zero matrix, NaN for a non-finite one).

    Parameters
    ----------
    j : numpy.ndarray
        The matrix :math:`J`.
    rank : int
        :math:`r`, the index of the singular value compared with the largest.

    Returns
    -------
    float
        :math:`\sigma_r / \sigma_1`; 0 when :math:`J` has fewer than :math:`r` singular values or
        is zero, NaN when it is not finite.
    """
    if not np.isfinite(j).all():
        return math.nan
    sigma = np.linalg.svd(j, compute_uv=False)
    if rank < 1 or sigma.size < rank or sigma[0] == 0.0:
        return 0.0
    return float(sigma[rank - 1] / sigma[0])


def has_rank(j: np.ndarray, rank: int, rcond: float) -> bool:
    r"""Whether ``j`` has the numerical rank ``rank``.

    True when :math:`\sigma_r > \text{rcond}\,\sigma_1` and, when it has more singular values,
    :math:`\sigma_{r+1} \le \text{rcond}\,\sigma_1`.

    Parameters
    ----------
    j : numpy.ndarray
        The matrix :math:`J`.
    rank : int
        :math:`r`.
    rcond : float
        The relative threshold.

    Returns
    -------
    bool
        True when the numerical rank of ``j`` is exactly ``rank``.
    """
    if not singular_ratio(j, rank) > rcond:
        return False
    return rank >= min(j.shape) or not singular_ratio(j, rank + 1) > rcond


def is_regular(bound: float, j: np.ndarray, rank: int, rcond: float) -> bool:
    r"""Whether ``j`` has its structural rank :math:`r` (:func:`has_rank`).

    At once when the step's bound :math:`\underline\rho` exceeds ``rcond`` (the step sets it to 0
    when it finds the rank is not :math:`r`), else by the singular values (module docstring).

    Parameters
    ----------
    bound : float
        The step's :math:`\underline\rho` (:func:`frobenius_ratio`).
    j : numpy.ndarray
        The matrix :math:`J` the step inverted.
    rank : int
        Its structural rank :math:`r`.
    rcond : float
        The relative threshold.

    Returns
    -------
    bool
        True when :math:`\sigma_r/\sigma_1 > \text{rcond}` (and the rank is not larger).
    """
    return bound > rcond or has_rank(j, rank, rcond)
