"""The limits a servoing task must respect, shared by the scenarios, the MPC and the metrics.

Predictive controllers impose them at every predicted step; the classical laws ignore them (they
only saturate their own twist, if asked), and the run metrics measure how far every controller
went past them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigurationError

__all__ = ["Constraints", "ControlSpace", "SOFTENABLE", "scale_into_box"]

#: The state constraints that can be made soft (inputs and rates are always hard).
SOFTENABLE = ("fov", "depth", "workspace", "terminal")


def _vector3(name: str, value: object) -> np.ndarray:
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    except (TypeError, ValueError):
        raise ConfigurationError(f"{name} = {value!r}: must be one number or three") from None
    if np.isnan(arr).any():
        raise ConfigurationError(f"{name} = {value!r}: must be numbers")
    return arr


@dataclass(frozen=True)
class Constraints:
    """Image, depth, twist, rate and workspace limits.

    Attributes
    ----------
    margin_px : float
        Every feature must stay inside the image rectangle shrunk by this many pixels.
    z_min : float
        Every point must stay at depth ``Z >= z_min`` (m) in front of the camera.
    max_linear, max_angular : float or 3 floats
        Bounds on ``|v_i|`` (m/s) and ``|w_i|`` (rad/s), per component; ``inf`` for none.
    max_linear_change, max_angular_change : float or 3 floats
        Bounds on the change of each twist component between two control periods
        (``|u_k - u_{k-1}|``, in m/s and rad/s per period); ``inf`` for none.
    workspace_lower, workspace_upper : 3 floats or None
        Box on the camera position in the world (object) frame, in metres.
    terminal : bool
        Require the predicted features to reach the desired ones at the end of the horizon.
    joint_margin : float
        For an arm: the predictive controllers keep every joint this far (rad or m) inside its
        position limits.
    soft : tuple of str
        Which of ``"fov"``, ``"depth"``, ``"workspace"``, ``"terminal"`` are soft (an exact L1
        penalty on their violation keeps the problem feasible).
    """

    margin_px: float = 0.0
    z_min: float = 0.05
    max_linear: float | tuple[float, float, float] = math.inf
    max_angular: float | tuple[float, float, float] = math.inf
    max_linear_change: float | tuple[float, float, float] = math.inf
    max_angular_change: float | tuple[float, float, float] = math.inf
    workspace_lower: tuple[float, float, float] | None = None
    workspace_upper: tuple[float, float, float] | None = None
    terminal: bool = False
    soft: tuple[str, ...] = field(default_factory=tuple)
    joint_margin: float = 0.0

    def __post_init__(self) -> None:
        if not (self.margin_px >= 0 and math.isfinite(self.margin_px)):
            raise ConfigurationError(f"margin_px = {self.margin_px!r}: must be a finite number >= 0")
        if not (self.joint_margin >= 0 and math.isfinite(self.joint_margin)):
            raise ConfigurationError(f"joint_margin = {self.joint_margin!r}: must be a finite number >= 0")
        if not (self.z_min > 0 and math.isfinite(self.z_min)):
            raise ConfigurationError(f"z_min = {self.z_min!r}: must be a finite number > 0")
        for name in ("max_linear", "max_angular", "max_linear_change", "max_angular_change"):
            arr = _vector3(name, getattr(self, name))
            if (arr <= 0).any():
                raise ConfigurationError(f"{name} = {getattr(self, name)!r}: bounds must be > 0")
        if (self.workspace_lower is None) != (self.workspace_upper is None):
            raise ConfigurationError("workspace_lower and workspace_upper must be given together")
        if self.workspace_lower is not None:
            lo = _vector3("workspace_lower", self.workspace_lower)
            hi = _vector3("workspace_upper", self.workspace_upper)
            if (lo >= hi).any():
                raise ConfigurationError(
                    f"workspace_lower = {self.workspace_lower!r} must be below workspace_upper = "
                    f"{self.workspace_upper!r} on every axis")
        if isinstance(self.soft, str) or not isinstance(self.soft, (tuple, list)):
            raise ConfigurationError(f"soft = {self.soft!r}: must be a tuple of names from {SOFTENABLE}")
        object.__setattr__(self, "soft", tuple(self.soft))
        for name in self.soft:
            if name not in SOFTENABLE:
                raise ConfigurationError(f"soft = {self.soft!r}: {name!r} is not one of {SOFTENABLE}")

    @property
    def twist_bound(self) -> np.ndarray:
        """Per-component bound on the twist (6,), ``inf`` where unbounded."""
        return np.concatenate([_vector3("max_linear", self.max_linear),
                               _vector3("max_angular", self.max_angular)])

    @property
    def twist_change_bound(self) -> np.ndarray:
        """Per-component bound on the twist change between periods (6,)."""
        return np.concatenate([_vector3("max_linear_change", self.max_linear_change),
                               _vector3("max_angular_change", self.max_angular_change)])

    @property
    def has_workspace(self) -> bool:
        """Whether a workspace box on the camera position is set.
        """
        return self.workspace_lower is not None

    @property
    def workspace(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` of the camera position box; ``(-inf, inf)`` without a box."""
        if self.workspace_lower is None:
            return np.full(3, -math.inf), np.full(3, math.inf)
        return _vector3("workspace_lower", self.workspace_lower), _vector3("workspace_upper", self.workspace_upper)

    def is_soft(self, name: str) -> bool:
        """Whether the constraint ``name`` is soft.

        Parameters
        ----------
        name : str
            One of ``"fov"``, ``"depth"``, ``"workspace"``, ``"terminal"``.

        Returns
        -------
        bool
            True when it is listed in ``soft``.
        """
        return name in self.soft


def scale_into_box(vector: np.ndarray, bound: np.ndarray) -> tuple[np.ndarray, bool]:
    r"""Scale ``vector`` so that every :math:`|v_i| \le \bar v_i`, keeping its direction:
    :math:`v / \max(1, \max_i |v_i| / \bar v_i)`; also returns whether it was scaled.

    Parameters
    ----------
    vector : numpy.ndarray, shape (n,)
        The vector to scale.
    bound : numpy.ndarray, shape (n,)
        Positive per-component bounds (``inf`` for none).

    Returns
    -------
    scaled : numpy.ndarray, shape (n,)
        The scaled vector.
    was_scaled : bool
        Whether it was scaled.
    """
    worst = float((np.abs(vector) / bound).max()) if vector.size else 0.0  # bounds are > 0
    if not worst > 1.0 + 1e-9:
        return vector, False
    return vector / worst, True


@dataclass(frozen=True)
class ControlSpace:
    """What a plant is commanded with: its name, components, bounds and rate limits.

    A real drive saturates a command beyond its limits keeping its direction
    (:meth:`saturate`): first the command is scaled into the bound box, then its change from the
    previous period is scaled into the rate box (the result stays in the bound box, which is convex).

    Attributes
    ----------
    name : str
        What the control is (``"camera twist"``, ``"joint velocities"``).
    labels : tuple of str
        One name per component (``"vx"`` ...).
    bound : (n,) array
        Per-component bound on ``|u_i|`` (``inf`` for none).
    rate : (n,) array
        Per-component bound on ``|u_i(k) - u_i(k-1)|`` per control period (``inf`` for none).
    """

    name: str
    labels: tuple[str, ...]
    bound: np.ndarray
    rate: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.labels)
        for field_name in ("bound", "rate"):
            arr = np.asarray(getattr(self, field_name), dtype=float).reshape(-1)
            if arr.shape != (n,) or np.isnan(arr).any() or (arr <= 0).any():
                raise ConfigurationError(f"control.{field_name} = {getattr(self, field_name)!r}: must be {n} "
                                         "numbers > 0 (inf for none)")
            object.__setattr__(self, field_name, arr)
        object.__setattr__(self, "_bounded", bool(np.isfinite(self.bound).any()))
        object.__setattr__(self, "_rate_limited", bool(np.isfinite(self.rate).any()))

    @classmethod
    def camera_twist(cls, constraints: "Constraints") -> "ControlSpace":
        """The free camera's control: the twist ``[vx, vy, vz, wx, wy, wz]`` with the bounds and
        rate limits of ``constraints``.

        Parameters
        ----------
        constraints : Constraints
            Twist bounds and rate limits.

        Returns
        -------
        ControlSpace
            The six-component twist control.
        """
        return cls("camera twist", ("vx", "vy", "vz", "wx", "wy", "wz"), constraints.twist_bound,
                   constraints.twist_change_bound)

    @property
    def dimension(self) -> int:
        """Number of control components.
        """
        return len(self.labels)

    @property
    def has_rate(self) -> bool:
        """Whether any component has a finite rate limit.
        """
        return self._rate_limited

    @property
    def has_bound(self) -> bool:
        """Whether any component has a finite bound.
        """
        return self._bounded

    def saturate(self, command: np.ndarray, previous: np.ndarray) -> tuple[np.ndarray, bool]:
        """``(applied, saturated)``: ``command`` as a drive with these limits applies it.

        Parameters
        ----------
        command : numpy.ndarray, shape (n,)
            The commanded control.
        previous : numpy.ndarray, shape (n,)
            The control applied in the previous period (for the rate limit).

        Returns
        -------
        applied : numpy.ndarray, shape (n,)
            The control the drive applies.
        saturated : bool
            Whether it differs from ``command``.
        """
        applied, clipped = command, False
        if self._bounded:
            applied, clipped = scale_into_box(command, self.bound)
        if self._rate_limited:
            change, rate_clipped = scale_into_box(applied - previous, self.rate)
            applied, clipped = previous + change, clipped or rate_clipped
        return applied, clipped

    def settings(self) -> dict[str, object]:
        """The control space as plain JSON values (for a run's metadata).

        Returns
        -------
        dict
            ``name``, ``labels``, ``bound`` and ``rate``.
        """
        return {"name": self.name, "labels": list(self.labels), "bound": self.bound.tolist(),
                "rate": self.rate.tolist()}
