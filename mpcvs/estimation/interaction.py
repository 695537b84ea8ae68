r"""Numerical interaction matrices: estimated from measured feature changes and known camera motions.

Seed 001 ("Direct estimation of the interaction matrix"): a camera motion :math:`\Delta\xi`
(a twist times the period) changes the features by :math:`\Delta s \approx \widehat L\,\Delta\xi`.

* :func:`least_squares_interaction`: with N > 6 independent motions as the columns of
  :math:`A \in \mathbb R^{6\times N}` and the feature changes as those of
  :math:`B \in \mathbb R^{k\times N}`, :math:`\widehat L = B A^+` (solves :math:`\widehat L A = B`);
* :func:`least_squares_inverse`: the pseudo-inverse directly, :math:`\widehat{L^+} = A B^+` from
  :math:`L^+\Delta s = \Delta\xi` (seed 001 asks N > k); B has rank at most 6, so :math:`B^+` is
  truncated at ``rcond``;
* :class:`BroydenEstimator`: the rank-one update (seed 001; seed 003 VI-A, [37])
  :math:`\widehat L \leftarrow \widehat L + \frac{\alpha}{\Delta\xi^T\Delta\xi}
  (\Delta s - \widehat L\Delta\xi)\Delta\xi^T`;
* :class:`RlsEstimator`: exponentially weighted recursive least squares (seed 003 VI-A, [36], [40])
  with forgetting factor :math:`\lambda`, regressor :math:`\varphi = \Delta\xi` (or
  :math:`(\Delta\xi, \Delta t)` with ``time_varying``, which also estimates :math:`\partial s/\partial t`,
  the features' own motion -- Piepmeier's dynamic estimate used by the Gauss-Newton law), each
  sample normalized by :math:`\|\varphi\|` so that P does not depend on the size of the motions:

  .. math::
      K = \frac{P\varphi}{\lambda + \varphi^T P\varphi},\quad
      \widehat J \leftarrow \widehat J + (\Delta s - \widehat J\varphi) K^T,\quad
      P \leftarrow \frac{1}{\lambda}\big(P - K\varphi^T P\big).

The recursive estimators hold their value (and report it: :meth:`update` returns False) when the
motion is below ``min_motion`` (no excitation: the secant says nothing) or not finite; a
non-finite result is refused the same way, so an estimate is never NaN. Each update is one
compiled CasADi Function (:mod:`mpcvs.compiled`) writing into preallocated buffers.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..compiled import compiled
from ..errors import ConfigurationError, GeometryError
from ..validation import check_number

__all__ = ["least_squares_interaction", "least_squares_inverse", "BroydenEstimator", "RlsEstimator",
           "broyden_function", "rls_function"]


def _motions_and_changes(motions: np.ndarray, changes: np.ndarray, minimum: int, what: str
                         ) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.asarray(motions, dtype=float), np.asarray(changes, dtype=float)
    if a.ndim != 2 or a.shape[0] != 6:
        raise ConfigurationError(f"motions: must be a (6, N) array of camera motions, got shape {a.shape}")
    if b.ndim != 2 or b.shape[1] != a.shape[1]:
        raise ConfigurationError(f"changes: must be a (k, N) array with N = {a.shape[1]} columns, got {b.shape}")
    if a.shape[1] < minimum:
        raise GeometryError(f"{what} needs at least {minimum} motions, got {a.shape[1]}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise GeometryError(f"{what}: non-finite motions or feature changes")
    return a, b


def least_squares_interaction(motions: np.ndarray, changes: np.ndarray, rcond: float = 1e-10) -> np.ndarray:
    r""":math:`\widehat L = B A^+` (k x 6) from N >= 6 motions ``motions`` (6, N) and ``changes`` (k, N).

    GeometryError when the motions do not span the six directions (rank of A below 6).

    Parameters
    ----------
    motions : numpy.ndarray, shape (6, N)
        Camera motions :math:`\Delta\xi`, one per column.
    changes : numpy.ndarray, shape (k, N)
        The feature changes :math:`\Delta s` they caused.
    rcond : float, optional
        Relative cut-off of the pseudo-inverse.

    Returns
    -------
    numpy.ndarray, shape (k, 6)
        The estimate.
    """
    a, b = _motions_and_changes(motions, changes, 6, "the least-squares interaction matrix")
    sv = np.linalg.svd(a, compute_uv=False)
    if sv[-1] <= rcond * sv[0]:
        raise GeometryError(f"the camera motions are not independent (singular values of A {sv})")
    return np.linalg.lstsq(a.T, b.T, rcond=None)[0].T


def least_squares_inverse(motions: np.ndarray, changes: np.ndarray, rcond: float = 1e-5) -> np.ndarray:
    r""":math:`\widehat{L^+} = A B^+` (6 x k) from N > k motions (seed 001).

    :math:`B^+` is the pseudo-inverse truncated at ``rcond`` times the largest singular value
    (B = L A has rank at most 6, its other singular values come from the second-order terms and
    the noise). GeometryError when N <= k or B has rank below 6.

    Parameters
    ----------
    motions : numpy.ndarray, shape (6, N)
        Camera motions :math:`\Delta\xi`, one per column.
    changes : numpy.ndarray, shape (k, N)
        The feature changes :math:`\Delta s` they caused.
    rcond : float, optional
        Relative cut-off of the pseudo-inverse.

    Returns
    -------
    numpy.ndarray, shape (6, k)
        The estimate of :math:`L^+`.
    """
    a, b = _motions_and_changes(motions, changes, 1, "the least-squares pseudo-inverse")
    if a.shape[1] <= b.shape[0]:
        raise GeometryError(f"the pseudo-inverse estimate needs N > k = {b.shape[0]} motions, got {a.shape[1]}")
    u, sv, vt = np.linalg.svd(b, full_matrices=False)
    keep = sv > rcond * sv[0]
    if keep.sum() < min(6, b.shape[0]):
        raise GeometryError(f"the feature changes span only {keep.sum()} directions (singular values {sv})")
    return a @ (vt[keep].T / sv[keep]) @ u[:, keep].T


def broyden_function(k: int, n: int = 6) -> ca.Function:
    """Broyden's update for a k x n estimate: ``estimate, motion (n), change (k), settings = (alpha,
    min_motion^2)`` -> ``updated, flag`` (1 updated, 0 held: no excitation or a non-finite result).

    Parameters
    ----------
    k : int
        Rows of the estimate.
    n : int, optional
        Columns of the estimate.

    Returns
    -------
    casadi.Function
        The update.
    """
    est, motion, change = ca.SX.sym("estimate", k, n), ca.SX.sym("motion", n), ca.SX.sym("change", k)
    par = ca.SX.sym("settings", 2)
    norm = ca.dot(motion, motion)
    new = est + ca.mtimes(change - est @ motion, motion.T) * (par[0] / ca.fmax(norm, 1e-300))
    ok = ca.logic_and(norm > par[1], ca.fabs(ca.sum1(ca.sum2(new))) < ca.inf)
    return ca.Function(f"broyden_{k}_{n}", [est, motion, change, par], [ca.if_else(ok, new, est), ok],
                       ["estimate", "motion", "change", "settings"], ["updated", "flag"])


def rls_function(k: int, n: int, n_motion: int = 6) -> ca.Function:
    """Weighted RLS for a k x n estimate: ``estimate, covariance (n x n), regressor (n), change (k),
    settings = (forgetting, min_motion^2, max_covariance)`` -> ``updated, covariance_out, flag``;
    the excitation is measured on the first ``n_motion`` entries of the regressor (the motion).

    Parameters
    ----------
    k : int
        Rows of the estimate.
    n : int
        Columns of the estimate.
    n_motion : int, optional
        Length of the motion.

    Returns
    -------
    casadi.Function
        The update.
    """
    est, cov = ca.SX.sym("estimate", k, n), ca.SX.sym("covariance", n, n)
    phi, change, par = ca.SX.sym("regressor", n), ca.SX.sym("change", k), ca.SX.sym("settings", 3)
    excitation = ca.dot(phi[:n_motion], phi[:n_motion])
    scale = 1.0 / ca.sqrt(ca.fmax(ca.dot(phi, phi), 1e-300))
    phi_n, change_n = phi * scale, change * scale
    p_phi = cov @ phi_n
    gain = p_phi / (par[0] + ca.dot(phi_n, p_phi))
    new = est + ca.mtimes(change_n - est @ phi_n, gain.T)
    new_cov = (cov - ca.mtimes(gain, p_phi.T)) / par[0]
    top = ca.mmax(ca.diag(new_cov))
    new_cov = new_cov * ca.fmin(1.0, par[2] / ca.fmax(top, 1e-300))
    finite = ca.fabs(ca.sum1(ca.sum2(new)) + ca.sum1(ca.sum2(new_cov))) < ca.inf
    ok = ca.logic_and(excitation > par[1], finite)
    return ca.Function(f"rls_{k}_{n}", [est, cov, phi, change, par],
                       [ca.if_else(ok, new, est), ca.if_else(ok, new_cov, cov), ok],
                       ["estimate", "covariance", "regressor", "change", "settings"],
                       ["updated", "covariance_out", "flag"])


class _Recursive:
    """What the recursive estimators share: the estimate, its checks, the compiled update."""

    def __init__(self, initial: np.ndarray, min_motion: float):
        est = np.array(initial, dtype=float)
        if est.ndim != 2 or est.size == 0 or not np.isfinite(est).all():
            raise ConfigurationError(f"initial: must be a finite (k, n) Jacobian (k x 6 for a camera twist), "
                                     f"got shape {est.shape}")
        self.min_motion = check_number("min_motion", min_motion, minimum=0.0)
        self.initial = est.copy()
        self.updates = 0
        self.held = 0

    @property
    def estimate(self) -> np.ndarray:
        """The current estimate (a view, k x 6, or k x 7 with the time column)."""
        return self._estimate

    def _count(self) -> bool:
        ok = bool(self._flag[0])
        if ok:
            self.updates += 1
        else:
            self.held += 1
        return ok


class BroydenEstimator(_Recursive):
    r"""Broyden's rank-one update of :math:`\widehat L` (module docstring).

    Parameters
    ----------
    initial : (k, 6) array
        :math:`\widehat L(0)` (e.g. the analytic L at the goal with a depth guess).
    alpha : float
        Update speed :math:`\alpha \in (0, 1]`.
    min_motion : float
        Below this :math:`\|\Delta\xi\|` the estimate is held.
    """

    def __init__(self, initial: np.ndarray, alpha: float = 1.0, min_motion: float = 1e-9):
        super().__init__(initial, min_motion)
        self.alpha = check_number("alpha", alpha, positive=True, maximum=1.0)
        k, n = self.initial.shape
        self._f = f = compiled(broyden_function, k, n)
        f.input("settings")[:] = [self.alpha, self.min_motion ** 2]
        self._in, self._motion, self._change = f.input("estimate"), f.input("motion"), f.input("change")
        self._out, self._flag = f.output("updated"), f.output("flag")
        self.reset()

    def reset(self) -> None:
        """Back to the initial estimate."""
        self._in[:] = self.initial.ravel(order="F")
        self._estimate = self._in.reshape(self.initial.shape, order="F")
        self.updates = self.held = 0

    def update(self, motion: np.ndarray, change: np.ndarray) -> bool:
        r"""One update with :math:`\Delta\xi` (6,) and :math:`\Delta s` (k,); False when held.

        Parameters
        ----------
        motion : numpy.ndarray, shape (6,)
            Camera motion :math:`\Delta\xi`.
        change : numpy.ndarray, shape (k,)
            Feature change :math:`\Delta s`.

        Returns
        -------
        bool
            Whether the estimate was updated.
        """
        self._motion[:] = motion
        self._change[:] = change
        self._f.evaluate()
        self._in[:] = self._out
        return self._count()


class RlsEstimator(_Recursive):
    r"""Exponentially weighted recursive least squares on :math:`\widehat L` (module docstring).

    Parameters
    ----------
    initial : (k, 6) array
        :math:`\widehat L(0)`; with ``time_varying`` a seventh column :math:`\partial s/\partial t`
        (zero) is appended.
    forgetting : float
        :math:`\lambda \in (0, 1]` (1: ordinary recursive least squares).
    covariance : float
        :math:`P(0) = p_0 I` (> 0): confidence in the initial estimate, small means confident.
    time_varying : bool
        Also estimate :math:`\partial s/\partial t` (regressor :math:`(\Delta\xi, \Delta t)`).
    max_covariance : float
        :math:`P` is rescaled so that its largest diagonal entry stays below this (> 0): the
        forgetting factor would otherwise blow it up along directions never excited.
    min_motion : float
        Below this :math:`\|\Delta\xi\|` the estimate is held.
    """

    def __init__(self, initial: np.ndarray, forgetting: float = 0.95, covariance: float = 1.0,
                 time_varying: bool = False, max_covariance: float = 1e6, min_motion: float = 1e-9):
        est = np.asarray(initial, dtype=float)
        self.n_motion = est.shape[1] if est.ndim == 2 else 0
        if time_varying and est.ndim == 2:
            est = np.hstack([est, np.zeros((est.shape[0], 1))])
        super().__init__(est, min_motion)
        self.forgetting = check_number("forgetting", forgetting, positive=True, maximum=1.0)
        self.p0 = check_number("covariance", covariance, positive=True)
        self.max_covariance = check_number("max_covariance", max_covariance, minimum=self.p0)
        self.time_varying = bool(time_varying)
        k, n = self.initial.shape
        self._f = f = compiled(rls_function, k, n, self.n_motion)
        f.input("settings")[:] = [self.forgetting, self.min_motion ** 2, self.max_covariance]
        self._in, self._cov_in = f.input("estimate"), f.input("covariance")
        self._phi, self._change = f.input("regressor"), f.input("change")
        self._out, self._cov_out, self._flag = f.output("updated"), f.output("covariance_out"), f.output("flag")
        self.reset()

    def reset(self) -> None:
        """Back to the initial estimate and covariance."""
        n = self.initial.shape[1]
        self._in[:] = self.initial.ravel(order="F")
        self._cov_in[:] = (self.p0 * np.eye(n)).ravel(order="F")
        self._estimate = self._in.reshape(self.initial.shape, order="F")
        self.updates = self.held = 0

    @property
    def covariance(self) -> np.ndarray:
        """:math:`P` now (a view)."""
        n = self.initial.shape[1]
        return self._cov_in.reshape(n, n, order="F")

    @property
    def interaction(self) -> np.ndarray:
        r""":math:`\widehat L` (k x n), without the time column (a view)."""
        return self._estimate[:, :self.n_motion]

    @property
    def feature_rate(self) -> np.ndarray:
        r""":math:`\widehat{\partial s/\partial t}` (k,), zero unless ``time_varying``."""
        return self._estimate[:, -1] if self.time_varying else np.zeros(self.initial.shape[0])

    def update(self, motion: np.ndarray, change: np.ndarray, dt: float = 0.0) -> bool:
        r"""One update with :math:`\Delta\xi` (6,), :math:`\Delta s` (k,) over ``dt`` s; False when held.

        Parameters
        ----------
        motion : numpy.ndarray, shape (6,)
            Camera motion :math:`\Delta\xi`.
        change : numpy.ndarray, shape (k,)
            Feature change :math:`\Delta s`.
        dt : float, optional
            Time over which the motion happened (s).

        Returns
        -------
        bool
            Whether the estimate was updated.
        """
        self._phi[:self.n_motion] = motion
        if self.time_varying:
            self._phi[-1] = dt
        self._change[:] = change
        self._f.evaluate()
        self._in[:] = self._out
        self._cov_in[:] = self._cov_out
        return self._count()
