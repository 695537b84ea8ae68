r"""The multiple-shooting transcription of the declaration (:mod:`mpcvs.mpc.declaration`).

The variables in stage order :math:`(z_0, w_0, z_1, \dots, z_N)` (Fatrop's structure detection):
:math:`z_0` fixed by its variable bounds, the rows of stage k the dynamics
:math:`z_{k+1} - F(z_k, w_k) = 0` then the constraint rows of stage k in declaration order; the
cost the squared norm of the stacked residuals plus the linear costs.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ConfigurationError

__all__ = ["MultipleShooting"]


class MultipleShooting:
    """The multiple-shooting NLP and its bounds (module docstring); mixed into
    :class:`~mpcvs.mpc.declaration.OptimalControlProblem`, whose ``z``, ``w``, ``p``,
    ``horizon``, ``_build``, ``_stage``, ``row_bounds`` and ``control_bounds`` it uses."""

    horizon: int
    z: Any
    w: Any
    p: Any

    def nlp(self) -> dict[str, Any]:
        """The multiple-shooting NLP in stage order (built once, then cached).

        Returns
        -------
        dict
            ``x, p, f, g`` (for ``casadi.nlpsol``), the stacked ``residual`` and the sum of the
            ``linear`` costs (``f`` is the residual's squared norm plus the linear costs),
            ``equality`` (a flag per row of ``g``), ``z_index[k]`` and ``w_index[k]`` (positions
            of the variables; ``z_all``, ``w_all`` all of them), ``groups[k]`` (rows of stage k by
            name: ``"dynamics"`` and each constraint), and ``shift_x``, ``shift_g``: index maps
            shifting a primal or dual vector by one stage (the last one repeated), for warm starts.
        """
        cache = self._build()
        if "nlp" in cache:
            return cache["nlp"]
        n, nz, nw = self.horizon, self.z.numel(), self.w.numel()
        p = self.p
        zs = [ca.SX.sym(f"z{k}", nz) for k in range(n + 1)]
        ws = [ca.SX.sym(f"w{k}", nw) for k in range(n)]
        variables, rows, equality, residuals, z_index, w_index, groups = [], [], [], [], [], [], []
        cost = ca.SX(0)
        count = {"x": 0, "g": 0}

        def take(kind: str, size: int) -> np.ndarray:
            count[kind] += size
            return np.arange(count[kind] - size, count[kind])

        for k in range(n + 1):
            variables.append(zs[k])
            z_index.append(take("x", nz))
            group: dict[str, np.ndarray] = {}
            if k < n:
                variables.append(ws[k])
                w_index.append(take("x", nw))
                rows.append(zs[k + 1] - cache["dynamics"](zs[k], ws[k], p))
                group["dynamics"] = take("g", nz)
                equality += [True] * nz
            residual, linear, constraint_rows = self._stage(k, zs[k], ws[k] if k < n else None, p)
            residuals.append(residual)
            if k < n:
                cost += linear
            for name, expr in constraint_rows:
                rows.append(expr)
                group[name] = take("g", expr.numel())
                equality += [False] * expr.numel()
            groups.append(group)
        perm_x = np.concatenate([z_index[min(k + 1, n)] for k in range(n + 1)]
                                + [w_index[min(k + 1, n - 1)] for k in range(n)])
        shift_x = np.empty(count["x"], dtype=np.int64)
        shift_x[np.concatenate(z_index + w_index)] = perm_x
        shift_g = np.arange(count["g"])
        for k, group in enumerate(groups[:n]):  # stage k takes stage k+1's rows (N-1 and N stay)
            source = groups[min(k + 1, n - 1)]
            for name, idx in group.items():
                if name in source and source[name].size == idx.size:
                    shift_g[idx] = source[name]
        residual = ca.vertcat(*residuals)
        cache["nlp"] = {"x": ca.vertcat(*variables), "p": p, "f": cost + ca.sumsqr(residual),
                        "g": ca.vertcat(*rows), "residual": residual, "linear": cost, "equality": equality,
                        "z_index": z_index, "w_index": w_index, "groups": groups,
                        "z_all": np.concatenate(z_index), "w_all": np.concatenate(w_index),
                        "shift_x": lambda v: v[shift_x], "shift_g": lambda v: v[shift_g]}
        return cache["nlp"]

    def nlp_bounds(self, z0: Any) -> dict[str, np.ndarray]:
        """``lbx, ubx, lbg, ubg`` of :meth:`nlp` with the initial state fixed to ``z0``.

        Parameters
        ----------
        z0 : array_like
            The initial augmented state :math:`\\bar z_0`, of the size of :attr:`z`.

        Returns
        -------
        dict of str to numpy.ndarray
            ``lbx, ubx`` (variables) and ``lbg, ubg`` (rows of ``g``).
        """
        nz = self.z.numel()
        z0 = np.asarray(z0, dtype=float).ravel()
        if z0.size != nz:
            raise ConfigurationError(f"initial state: length {z0.size}, expected {nz}")
        w_lo, w_hi = self.control_bounds()
        free = np.full(nz, math.inf)
        lbx, ubx, lbg, ubg = [], [], [], []
        for k in range(self.horizon + 1):
            lbx.append(z0 if k == 0 else -free)
            ubx.append(z0 if k == 0 else free)
            if k < self.horizon:
                lbx.append(w_lo)
                ubx.append(w_hi)
                lbg.append(np.zeros(nz))
                ubg.append(np.zeros(nz))
            lo, hi = self.row_bounds(k)
            lbg.append(lo)
            ubg.append(hi)
        return {"lbx": np.concatenate(lbx), "ubx": np.concatenate(ubx),
                "lbg": np.concatenate(lbg), "ubg": np.concatenate(ubg)}
