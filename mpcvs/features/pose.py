r"""Pose features for position-based visual servoing (PBVS), the two variants of seed 002.

Both use the rotation :math:`{}^{c^*}R_c` of the current camera frame in the desired one, through
:math:`\theta u`. The camera's angular velocity acts on the right,
:math:`{}^{c^*}R_c(t+h) = {}^{c^*}R_c \exp(h[\omega]_\times)`, which gives (the derivation, checked
by finite differences in the tests; ViSP's ``vpFeatureThetaU`` with ``cdRc`` has the same)

.. math::
    L_{\theta u} = I + \frac{\theta}{2}[u]_\times
    + \Big(1 - \frac{\operatorname{sinc}\theta}{\operatorname{sinc}^2(\theta/2)}\Big)[u]_\times^2,
    \qquad L_{\theta u}^{-1}\,\theta u = \theta u .

Seeds 002-004 print :math:`-\tfrac{\theta}{2}[u]_\times`: that is the matrix of
:math:`\theta u` of :math:`{}^{c}R_{c^*}` (the inverse rotation), i.e. the same formula at
:math:`-\theta u`. The laws are unaffected (both matrices map :math:`\theta u` to itself), the
interaction matrix itself (smooth start, conditioning) is not.

Variant ``"cdMc"``: :math:`s = ({}^{c^*}t_c, \theta u)`, :math:`s^* = 0`,

.. math:: L = \begin{pmatrix} {}^{c^*}R_c & 0 \\ 0 & L_{\theta u} \end{pmatrix},\qquad
          v = -\lambda\, {}^{c^*}R_c^T\, {}^{c^*}t_c,\quad \omega = -\lambda\,\theta u,

which moves the camera origin on a straight line. Variant ``"cMo"``:
:math:`s = ({}^{c}t_o, \theta u)`, :math:`s^* = ({}^{c^*}t_o, 0)`,

.. math:: L = \begin{pmatrix} -I & [{}^{c}t_o]_\times \\ 0 & L_{\theta u} \end{pmatrix},\qquad
          v = -\lambda\big(({}^{c^*}t_o - {}^{c}t_o) + [{}^{c}t_o]_\times\theta u\big),\quad
          \omega = -\lambda\,\theta u,

which moves the image of the object origin on a straight line. The names follow ViSP's
``vpFeatureTranslation::cdMc`` and ``cMo``.
"""

from __future__ import annotations

from typing import Any, Literal

from ..backend import ops_for
from ..errors import ConfigurationError
from .base import FeatureSet, View, register_feature
from ..geometry import pose_inverse, skew, so3_left_jacobian_inverse, thetau_from_rotation

__all__ = ["PBVS_VARIANTS", "PbvsVariant", "thetau_interaction", "pose_features", "pose_interaction", "PoseFeatures"]

PbvsVariant = Literal["cdMc", "cMo"]
PBVS_VARIANTS: tuple[str, ...] = ("cdMc", "cMo")


def thetau_interaction(thetau: Any) -> Any:
    r""":math:`L_{\theta u}` of :math:`{}^{c^*}R_c` (module docstring): the inverse right Jacobian
    of SO(3), :math:`J_r^{-1}(\theta u) = V^{-1}(-\theta u)`.

    Parameters
    ----------
    thetau : numpy.ndarray or casadi.SX, shape (3,)
        :math:`\theta u` of :math:`{}^{c^*}R_c`.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (3, 3)
        :math:`L_{\theta u}`.
    """
    return so3_left_jacobian_inverse(-thetau)


def pose_features(variant: PbvsVariant, cMo: Any, cdMo: Any) -> tuple[Any, Any]:
    """Current and desired feature vectors ``(s, s*)`` (6 each) of a PBVS variant.

    Parameters
    ----------
    variant : {'cdMc', 'cMo'}
        The PBVS variant.
    cMo : numpy.ndarray or casadi.SX, shape (4, 4)
        Current pose of the object in the camera frame.
    cdMo : numpy.ndarray or casadi.SX, shape (4, 4)
        The same at the goal.

    Returns
    -------
    s, s_star : numpy.ndarray or casadi.SX, shape (6,)
        Current and desired features.
    """
    ops = ops_for(cMo, cdMo)
    cdMc = cdMo @ pose_inverse(cMo)
    thetau = thetau_from_rotation(cdMc[:3, :3])
    zero3 = ops.vector([0.0, 0.0, 0.0]) if ops.symbolic else ops.zeros(3)
    if variant == "cdMc":
        t = ops.vector([cdMc[0, 3], cdMc[1, 3], cdMc[2, 3]])
        return ops.vcat([t, thetau]), ops.vcat([zero3, zero3])
    if variant == "cMo":
        t = ops.vector([cMo[0, 3], cMo[1, 3], cMo[2, 3]])
        t_star = ops.vector([cdMo[0, 3], cdMo[1, 3], cdMo[2, 3]])
        return ops.vcat([t, thetau]), ops.vcat([t_star, zero3])
    raise ValueError(f"PBVS variant must be one of {PBVS_VARIANTS}, got {variant!r}")


def pose_interaction(variant: PbvsVariant, cMo: Any, cdMo: Any) -> Any:
    """Interaction matrix (6x6) of the PBVS features at the current pose (module docstring).

    Parameters
    ----------
    variant : {'cdMc', 'cMo'}
        The PBVS variant.
    cMo : numpy.ndarray or casadi.SX, shape (4, 4)
        Current pose of the object in the camera frame.
    cdMo : numpy.ndarray or casadi.SX, shape (4, 4)
        The same at the goal.

    Returns
    -------
    numpy.ndarray or casadi.SX, shape (6, 6)
        The interaction matrix.
    """
    ops = ops_for(cMo, cdMo)
    cdMc = cdMo @ pose_inverse(cMo)
    l_thetau = thetau_interaction(thetau_from_rotation(cdMc[:3, :3]))
    zero = ops.zeros(3, 3)
    if variant == "cdMc":
        return ops.block([[cdMc[:3, :3], zero], [zero, l_thetau]])
    if variant == "cMo":
        t = ops.vector([cMo[0, 3], cMo[1, 3], cMo[2, 3]])
        return ops.block([[-ops.eye(3), skew(t)], [zero, l_thetau]])
    raise ValueError(f"PBVS variant must be one of {PBVS_VARIANTS}, got {variant!r}")


class PoseFeatures(FeatureSet):
    r"""The PBVS features of one variant (module docstring) as a feature set: 6 components,
    :math:`(t, \theta u)`, from the estimated pose :math:`{}^cM_o` and the goal's :math:`{}^{c^*}M_o`.

    Parameters
    ----------
    variant : {"cdMc", "cMo"}
    selection, weight
        As for :class:`~mpcvs.features.base.FeatureSet`.
    """

    name = "pose"
    needs = frozenset({"pose"})

    def __init__(self, variant: PbvsVariant = "cdMc", *, selection: tuple[int, ...] | None = None,
                 weight: float = 1.0):
        if variant not in PBVS_VARIANTS:
            raise ConfigurationError(f"variant = {variant!r}: must be one of {PBVS_VARIANTS}")
        super().__init__(selection=selection, weight=weight)
        self.variant = variant

    def dimension(self, n_points: int) -> int:
        return 6

    def value(self, view: View, goal: View) -> Any:
        return pose_features(self.variant, view.cMo, goal.cMo)[0]

    def desired(self, goal: View) -> Any:
        return pose_features(self.variant, goal.cMo, goal.cMo)[1]

    def interaction(self, view: View, goal: View) -> Any:
        return pose_interaction(self.variant, view.cMo, goal.cMo)

    def settings(self) -> dict[str, Any]:
        return {**super().settings(), "variant": self.variant}


register_feature("pose-cdMc", lambda: PoseFeatures("cdMc"), "PBVS features (c*t_c, theta u)")
register_feature("pose-cMo", lambda: PoseFeatures("cMo"), "PBVS features (c t_o, theta u)")
