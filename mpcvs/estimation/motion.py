r"""Depth from motion: a per-point Kalman filter on the inverse depth :math:`\rho_i = 1/Z_i`.

The motion of a point in the image is affine in its inverse depth (seeds 001 and 003: the point
interaction matrix, :mod:`mpcvs.features.points`):

.. math::
    \dot m_i = \rho_i\, L_v(m_i)\, v + L_\omega(m_i)\,\omega,\qquad
    L_v = \begin{pmatrix} -1 & 0 & x_i\\ 0 & -1 & y_i \end{pmatrix},

(:math:`L_v` and :math:`L_\omega` are the two blocks of :math:`L(x, y, Z = 1)`), and the inverse
depth itself moves as :math:`\dot\rho_i = -\rho_i^2 \dot Z_i` with
:math:`\dot Z_i = L_Z(x_i, y_i, Z_i)\,\xi` (the depth row of the same module):
:math:`\dot\rho_i = \rho_i^2 v_z + \rho_i (y_i\omega_x - x_i\omega_y)`.

Each period, with the twist :math:`\xi` held over :math:`[t_{k-1}, t_k]` (known: the command the
plant applied) and the measured :math:`m_i(t_{k-1})`, :math:`m_i(t_k)`:

* **predict** :math:`\rho^- = \rho + \Delta t\, f(\rho + \tfrac{\Delta t}2 f(\rho, m_{k-1}), \bar m)`
  (midpoint rule, :math:`\bar m = (m_{k-1} + m_k)/2`), :math:`P^- = F^2 P + q\,\Delta t`;
* **update** with the displacement :math:`\Delta m = m_k - m_{k-1} \approx \Delta t\,
  (\bar\rho\, L_v(\bar m) v + L_\omega(\bar m)\omega)`, :math:`\bar\rho = \rho^- - \tfrac{\Delta t}2
  f(\rho^-, \bar m)`, linearized about :math:`\rho^-` (row :math:`H`, 2 x 1), in information
  form: :math:`P^+ = (1/P^- + H^TH/r)^{-1}`, :math:`\rho^+ = \rho^- + P^+ H^T(\Delta m - h(\rho^-))/r`.

Without translation (:math:`v = 0`) :math:`H = 0` and the estimate keeps its value (the
covariance grows at most back to its initial value); a point not visible in either image, or a
non-finite measurement, keeps its previous estimate. :math:`\rho` is kept in
:math:`[1/Z_{max}, 1/Z_{min}]`, so the depths returned are always finite and positive. The whole
update is one compiled CasADi Function (:mod:`mpcvs.compiled`).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..camera import PinholeCamera, pixel_to_normalized
from ..compiled import compiled
from ..errors import ConfigurationError
from ..features.points import depth_interaction_rows, point_interaction_rows
from ..validation import check_number
from .depth import DepthEstimator

__all__ = ["MotionDepth", "motion_depth_function"]


def _depth_rate_terms(x: Any, y: Any, twist: Any) -> tuple[Any, Any]:
    r""":math:`(L_{Z,v}v,\; L_{Z,\omega}\omega)`: the two parts of :math:`\dot Z` with the depth row at Z = 1."""
    row = depth_interaction_rows(x, y, 1.0)
    return (row[0] * twist[0] + row[1] * twist[1] + row[2] * twist[2],
            row[3] * twist[3] + row[4] * twist[4] + row[5] * twist[5])


def _inverse_depth_rate(rho: Any, x: Any, y: Any, twist: Any) -> Any:
    r""":math:`\dot\rho = -\rho^2 \dot Z = -\rho^2 L_{Z,v}\,v - \rho\, L_{Z,\omega}\,\omega`."""
    linear, angular = _depth_rate_terms(x, y, twist)
    return -rho * rho * linear - rho * angular


def _inverse_depth_rate_slope(rho: Any, x: Any, y: Any, twist: Any) -> Any:
    r""":math:`\partial\dot\rho/\partial\rho = -2\rho L_{Z,v}\,v - L_{Z,\omega}\,\omega`."""
    linear, angular = _depth_rate_terms(x, y, twist)
    return -2.0 * rho * linear - angular


def _image_motion(x: Any, y: Any, twist: Any) -> tuple[Any, Any, Any, Any]:
    """``(a_x, a_y, b_x, b_y)``: :math:`\\dot m = \\rho a + b`, from the rows of L at Z = 1."""
    rx, ry = point_interaction_rows(x, y, 1.0)
    a = [sum(r[j] * twist[j] for j in range(3)) for r in (rx, ry)]
    b = [sum(r[j] * twist[j] for j in range(3, 6)) for r in (rx, ry)]
    return a[0], a[1], b[0], b[1]


def motion_depth_function(n: int) -> ca.Function:
    """One step of the filter (module docstring) for N points, as a CasADi Function.

    Inputs ``rho, P (N), previous, pixels (2N, u1 v1 u2 v2 ...), twist (6), dt, intrinsics (5),
    settings = (q, r, rho_min, rho_max, P_max)``; outputs ``rho, P, depths (N)``.

    Parameters
    ----------
    n : int
        Number of points N.

    Returns
    -------
    casadi.Function
        One filter step.
    """
    rho, cov = ca.SX.sym("rho", n), ca.SX.sym("P", n)
    prev, pix = ca.SX.sym("previous", 2 * n), ca.SX.sym("pixels", 2 * n)
    twist, dt, intr, par = ca.SX.sym("twist", 6), ca.SX.sym("dt"), ca.SX.sym("intrinsics", 5), ca.SX.sym("settings", 5)
    q, r, rho_min, rho_max, p_max = (par[i] for i in range(5))
    intrinsics = tuple(intr[i] for i in range(5))
    x0, y0 = pixel_to_normalized(prev[0::2], prev[1::2], intrinsics)
    x1, y1 = pixel_to_normalized(pix[0::2], pix[1::2], intrinsics)
    out_rho, out_cov = [], []
    for i in range(n):
        xm, ym = 0.5 * (x0[i] + x1[i]), 0.5 * (y0[i] + y1[i])
        half = rho[i] + 0.5 * dt * _inverse_depth_rate(rho[i], x0[i], y0[i], twist)
        predicted = rho[i] + dt * _inverse_depth_rate(half, xm, ym, twist)
        slope = _inverse_depth_rate_slope(predicted, xm, ym, twist)
        gain_f = 1.0 + dt * slope
        cov_pred = ca.fmin(gain_f * gain_f * cov[i] + q * dt, p_max)
        ax, ay, bx, by = _image_motion(xm, ym, twist)
        mid = predicted - 0.5 * dt * _inverse_depth_rate(predicted, xm, ym, twist)
        scale = dt * (1.0 - 0.5 * dt * slope)
        hx, hy = scale * ax, scale * ay
        res_x = (x1[i] - x0[i]) - dt * (mid * ax + bx)
        res_y = (y1[i] - y0[i]) - dt * (mid * ay + by)
        information = 1.0 / cov_pred + (hx * hx + hy * hy) / r
        cov_post = 1.0 / information
        updated = ca.fmin(ca.fmax(predicted + cov_post * (hx * res_x + hy * res_y) / r, rho_min), rho_max)
        finite = ca.logic_and(ca.fabs(res_x + res_y + updated + cov_post) < ca.inf,
                              ca.fabs(x0[i] + y0[i] + x1[i] + y1[i]) < ca.inf)
        out_rho.append(ca.if_else(finite, updated, rho[i]))
        out_cov.append(ca.if_else(finite, cov_post, cov[i]))
    new_rho, new_cov = ca.vertcat(*out_rho), ca.vertcat(*out_cov)
    return ca.Function(f"motion_depth_{n}", [rho, cov, prev, pix, twist, dt, intr, par],
                       [new_rho, new_cov, 1.0 / new_rho],
                       ["rho", "P", "previous", "pixels", "twist", "dt", "intrinsics", "settings"],
                       ["rho_out", "P_out", "depths"])


class MotionDepth(DepthEstimator):
    r"""Depth of each point from its image motion and the known camera twist (module docstring).

    Parameters
    ----------
    camera : PinholeCamera
        The controller's camera model (pixels -> normalized coordinates).
    initial_depths : (N,) array
        The initial guess :math:`\hat Z_i(0)` (m, > 0).
    initial_std : float
        Relative standard deviation of the initial guess of :math:`\rho`: :math:`P(0) =
        (\sigma_0\rho(0))^2`; also the cap of :math:`P` (> 0).
    pixel_std : float
        Pixel noise (px) assumed by the filter (>= 0); with ``model_std`` it sets
        :math:`r = 2(\sigma_{px}/f)^2 + \sigma_m^2`.
    model_std : float
        Floor of the measurement noise in normalized units (> 0), the discretization error.
    process_std : float
        :math:`\sqrt q` (1/m per sqrt(s), >= 0): how fast the inverse depth may drift unmodelled.
    depth_range : (float, float)
        :math:`(Z_{min}, Z_{max})`, the estimates are kept inside (m).
    """

    def __init__(self, camera: PinholeCamera, initial_depths: np.ndarray, *, initial_std: float = 1.0,
                 pixel_std: float = 0.0, model_std: float = 1e-5, process_std: float = 0.1,
                 depth_range: tuple[float, float] = (0.01, 100.0)):
        z0 = np.asarray(initial_depths, dtype=float).reshape(-1)
        if z0.size == 0 or not np.all(np.isfinite(z0)) or not np.all(z0 > 0):
            raise ConfigurationError(f"initial_depths = {initial_depths!r}: must be finite depths > 0 (m)")
        check_number("initial_std", initial_std, positive=True)
        check_number("pixel_std", pixel_std, minimum=0.0)
        check_number("model_std", model_std, positive=True)
        check_number("process_std", process_std, minimum=0.0)
        z_min, z_max = depth_range
        check_number("depth_range[0]", z_min, positive=True)
        check_number("depth_range[1]", z_max, minimum=z_min)
        self.camera, self.initial_depths = camera, z0.copy()
        self.initial_std, self.pixel_std, self.model_std, self.process_std = (
            float(initial_std), float(pixel_std), float(model_std), float(process_std))
        self.depth_range = (float(z_min), float(z_max))
        n = z0.size
        self._f = f = compiled(motion_depth_function, n)
        f.input("intrinsics")[:] = camera.intrinsics
        focal = min(camera.fx, camera.fy)
        r = 2.0 * (self.pixel_std / focal) ** 2 + self.model_std ** 2
        p_max = float(np.max((self.initial_std / z0) ** 2))
        f.input("settings")[:] = [self.process_std ** 2, r, 1.0 / z_max, 1.0 / z_min, p_max]
        self._rho_in, self._cov_in, self._prev = f.input("rho"), f.input("P"), f.input("previous")
        self._pix, self._twist, self._dt = f.input("pixels"), f.input("twist"), f.input("dt")
        self._rho_out, self._cov_out, self._depths = f.output("rho_out"), f.output("P_out"), f.output("depths")
        self.reset()

    def reset(self) -> None:
        """Back to the initial guess, with no previous image."""
        self._rho_in[:] = 1.0 / self.initial_depths
        self._cov_in[:] = (self.initial_std / self.initial_depths) ** 2
        self._depths[:] = self.initial_depths
        self._has_previous = False

    @property
    def variances(self) -> np.ndarray:
        """:math:`P_i` now (a view)."""
        return self._cov_in

    def observe(self, pixels: np.ndarray, visible: np.ndarray, twist: np.ndarray, dt: float) -> None:
        """One filter step: ``pixels`` (N, 2) measured now, ``twist`` held since the previous image.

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
        if self._has_previous:
            self._pix[:] = pixels.reshape(-1)
            self._twist[:] = twist
            self._dt[0] = dt
            self._f.evaluate()
            self._rho_in[:] = self._rho_out
            self._cov_in[:] = self._cov_out
            self._prev[:] = self._pix
        else:
            self._prev[:] = pixels.reshape(-1)
            self._has_previous = True

    def estimate(self, true_depths: np.ndarray | None) -> np.ndarray:
        np.divide(1.0, self._rho_in, out=self._depths)
        return self._depths

    def settings(self) -> dict[str, Any]:
        return {"depth": "filter", "oracle": False, "initial_depths": self.initial_depths.tolist(),
                "initial_std": self.initial_std, "pixel_std": self.pixel_std, "model_std": self.model_std,
                "process_std": self.process_std, "depth_range": list(self.depth_range)}
