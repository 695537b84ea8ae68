"""Rigs: what carries the camera (:mod:`mpcvs.rigs.base`), and their lookup by name.

A scenario's ``[rig]`` table names its kind: one of :data:`RIGS` or ``"package.module:Name"``, a
:class:`Rig` subclass of the user's own (:func:`rig_class`), the same mechanism as controllers and
feature sets.
"""

from __future__ import annotations

from ..names import Registry
from .arm import MOUNTINGS, ArmRig, EyeInHand, EyeToHand, MountedArm
from .base import JointRange, Rig
from .free import FreeCamera
from .mobile import MobileBasePan
from .torque_arm import TorqueArmRig

__all__ = ["Rig", "JointRange", "FreeCamera", "ArmRig", "EyeInHand", "EyeToHand", "MountedArm", "MOUNTINGS",
           "MobileBasePan", "TorqueArmRig", "RIGS", "rig_class"]

#: The rigs of mpcvs by the kind a scenario names (:class:`~mpcvs.names.Registry`).
RIGS: Registry = Registry("rig", Rig)
RIGS.register("free", FreeCamera, "the camera moved directly by its twist (no state)")
RIGS.register("eye-in-hand", EyeInHand, "an arm carrying the camera on its flange (state: joints)")
RIGS.register("eye-to-hand", EyeToHand, "a fixed camera watching the target an arm carries (state: joints)")
RIGS.register("mobile-base", MobileBasePan, "a unicycle base with a pan camera (state: x, y, heading, pan)")
RIGS.register("torque-arm", TorqueArmRig, "a fixed camera watching a torque-driven two-link arm (state: q, dq)")


def rig_class(kind: str) -> type[Rig]:
    """The rig class named ``kind``.

    Parameters
    ----------
    kind : str
        One of :data:`RIGS` or ``"package.module:Name"``, a :class:`Rig` subclass.

    Returns
    -------
    type
        The :class:`Rig` subclass.

    Raises
    ------
    ConfigurationError
        Naming ``rig.kind`` when the name is unknown or not a :class:`Rig`.
    """
    return RIGS.resolve_class(kind, "rig.kind")
