r"""Whether an arm can put its camera (or its target) where a goal asks: inverse kinematics in the limits.

The goal is the pose :math:`{}^{c^*}M_o` of the target in the camera; for either mounting the
rig gives :math:`{}^cM_o(q)` (:meth:`~mpcvs.rigs.base.Rig.camera_target`). The goal is
reachable when some :math:`q` inside the position limits makes the residual

.. math:: r(q) = \begin{pmatrix} t(q) - t^* \\ \theta u\big(R(q) R^{*T}\big) \end{pmatrix}

(metres and radians; :math:`t, R` the translation and rotation of :math:`{}^cM_o`) vanish. With
the camera twist :math:`(v, \omega) = {}^cJ(q)\,\dot q` (relative to the target) the target
moves in the camera as :math:`\dot t = -v + [t]_\times\omega`, :math:`\dot R = -[\omega]_\times R`,
so the residual's Jacobian is

.. math:: \frac{\partial r}{\partial q} = \begin{pmatrix} -I & [t]_\times \\ 0 & -V^{-1}(\theta u)
          \end{pmatrix} {}^cJ(q)

(:math:`V^{-1}` the inverse left Jacobian of SO(3), :func:`~mpcvs.geometry.so3_left_jacobian_inverse`).
It is
found by bounded nonlinear least squares (SciPy's trust-region reflective ``least_squares``,
the bounds being the joint limits, so every iterate respects them) from a few starts: the given
ones (the initial joints, the desired joints when a scenario names them) then random
configurations of a fixed seed. The goal counts as reachable when one start ends with
:math:`\lVert r\rVert \le` ``tolerance``; otherwise :func:`reach` reports the smallest residual
found, which is how far the arm stays from the goal (a local search: a residual above the
tolerance from every start is strong evidence, not a proof, that the goal is out of reach).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np
from scipy.optimize import least_squares

from ..geometry import skew, so3_left_jacobian_inverse, thetau_from_rotation

if TYPE_CHECKING:  # the arm rigs (mpcvs.rigs) sit above the arm models
    from ..rigs.arm import ArmRig

__all__ = ["Reach", "reach", "pose_residual", "pose_residual_jacobian"]

#: Residual norm (m, rad) below which a goal counts as reached.
REACH_TOLERANCE = 1e-6
#: Random starts tried after the given ones.
RANDOM_STARTS = 3
#: Residual and Jacobian evaluations per start.
MAX_EVALUATIONS = 60


@dataclass(frozen=True)
class Reach:
    """The answer of :func:`reach`: ``reachable``, the best joints found and their residual norm.

    Parameters
    ----------
    reachable : bool
        Whether joints inside the limits reach the goal.
    joints : numpy.ndarray, shape (n,)
        The best joints found.
    residual : float
        Their residual norm.
    """

    reachable: bool
    joints: np.ndarray
    residual: float


def pose_residual(q: np.ndarray, rig: ArmRig, goal: np.ndarray) -> np.ndarray:
    """:math:`r(q)` of the module docstring (6,).

    Parameters
    ----------
    q : numpy.ndarray, shape (n,)
        Joint positions.
    rig : ArmRig
        The arm rig.
    goal : numpy.ndarray, shape (4, 4)
        The desired pose :math:`{}^{c^*}M_o`.

    Returns
    -------
    numpy.ndarray, shape (6,)
        The residual.
    """
    cMo = np.asarray(rig.camera_target(q), dtype=float)
    rotation = cMo[:3, :3] @ goal[:3, :3].T
    return np.concatenate([cMo[:3, 3] - goal[:3, 3], np.asarray(thetau_from_rotation(rotation), float).reshape(3)])


def pose_residual_jacobian(q: np.ndarray, rig: ArmRig, goal: np.ndarray) -> np.ndarray:
    r""":math:`\partial r / \partial q` of the module docstring (6 x n).

    Parameters
    ----------
    q : numpy.ndarray, shape (n,)
        Joint positions.
    rig : ArmRig
        The arm rig.
    goal : numpy.ndarray, shape (4, 4)
        The desired pose :math:`{}^{c^*}M_o`.

    Returns
    -------
    numpy.ndarray, shape (6, n)
        Its Jacobian.
    """
    cMo = np.asarray(rig.camera_target(q), dtype=float)
    thetau = np.asarray(thetau_from_rotation(cMo[:3, :3] @ goal[:3, :3].T), float).reshape(3)
    motion = np.zeros((6, 6))
    motion[:3, :3], motion[:3, 3:] = -np.eye(3), skew(cMo[:3, 3])
    motion[3:, 3:] = -np.asarray(so3_left_jacobian_inverse(thetau), float)
    return motion @ np.asarray(rig.camera_jacobian(q), float)


def reach(rig: ArmRig, goal: np.ndarray, starts: Sequence[np.ndarray] = (), tolerance: float = REACH_TOLERANCE,
          seed: int = 0) -> Reach:
    """Search joints inside the limits that put ``goal`` (:math:`{}^{c^*}M_o`) in view (module docstring).

    Parameters
    ----------
    rig : ArmRig
        The arm rig.
    goal : numpy.ndarray, shape (4, 4)
        The desired pose :math:`{}^{c^*}M_o`.
    starts : sequence of numpy.ndarray, optional
        Joint configurations to start the search from (besides generated ones).
    tolerance : float, optional
        Residual norm taken as reached.
    seed : int, optional
        Seed of the generated starts.

    Returns
    -------
    Reach
        The answer.
    """
    limits = rig.arm.limits
    lower, upper = limits.lower, limits.upper
    inner_lo = np.where(np.isfinite(lower), lower + 1e-9 * (upper - lower), -np.inf)
    inner_hi = np.where(np.isfinite(upper), upper - 1e-9 * (upper - lower), np.inf)
    rng = np.random.default_rng(seed)
    candidates = [np.asarray(q, dtype=float) for q in starts]
    candidates += [rig.arm.random_configuration(rng) for _ in range(RANDOM_STARTS)]
    best = Reach(False, candidates[0] if candidates else np.zeros(rig.dof), np.inf)
    for start in candidates:  # a start that already is a solution (the desired joints) ends the search
        if np.all(start >= lower) and np.all(start <= upper):
            residual = float(np.linalg.norm(pose_residual(start, rig, goal)))
            if residual <= tolerance:
                return Reach(True, start, residual)
    for start in candidates:
        x0 = np.clip(start, inner_lo, inner_hi)
        result = least_squares(pose_residual, x0, jac=pose_residual_jacobian, bounds=(lower, upper),
                               args=(rig, goal),
                               xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=MAX_EVALUATIONS)
        residual = float(np.linalg.norm(pose_residual(result.x, rig, goal)))
        if residual < best.residual:
            best = Reach(residual <= tolerance, result.x, residual)
        if best.reachable:
            break
    return best
