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
from .validation import check_array, check_bool, check_number, fail

__all__ = ["Constraints", "ControlSpace", "SOFTENABLE", "scale_into_box"]

#: The state constraints that can be made soft (inputs and rates are always hard).
SOFTENABLE = ("fov", "depth", "workspace", "terminal")


def _vector3(value: object) -> np.ndarray:
    """A checked bound or position, one number or three, as three floats."""
    return np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()


def _bound(name: str, value: object) -> float | tuple[float, ...]:
    """A per-component bound: one number > 0 or three (``inf`` for none), never a bool or a string."""
    if isinstance(value, (list, tuple, np.ndarray)):
        arr = check_array(name, value, (3,), finite=False)
        if np.isnan(arr).any() or (arr <= 0).any():
            fail(name, value, "bounds must be > 0 (one number or three; inf for none)")
        return tuple(float(v) for v in arr)
    return float(check_number(name, value, positive=True, allow_inf=True))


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
        """The one check of every field (a scenario file's ``[constraints]`` table too: the loader
        reads the values and lets this name the field)."""
        for name, positive in (("margin_px", False), ("joint_margin", False), ("z_min", True)):
            value = check_number(name, getattr(self, name), minimum=None if positive else 0.0, positive=positive)
            object.__setattr__(self, name, float(value))
        check_bool("terminal", self.terminal)
        for name in ("max_linear", "max_angular", "max_linear_change", "max_angular_change"):
            object.__setattr__(self, name, _bound(name, getattr(self, name)))
        if (self.workspace_lower is None) != (self.workspace_upper is None):
            given, missing = ("workspace_lower", "workspace_upper") if self.workspace_upper is None else \
                ("workspace_upper", "workspace_lower")
            fail(missing, None, f"{given} and {missing} go together")
        if self.workspace_lower is not None:
            lo = check_array("workspace_lower", self.workspace_lower, (3,), finite=False)
            hi = check_array("workspace_upper", self.workspace_upper, (3,), finite=False)
            if np.isnan(lo).any() or np.isnan(hi).any() or (lo >= hi).any():
                fail("workspace_lower", self.workspace_lower,
                     f"must be below workspace_upper = {hi.tolist()} on every axis")
            object.__setattr__(self, "workspace_lower", tuple(lo.tolist()))
            object.__setattr__(self, "workspace_upper", tuple(hi.tolist()))
        if isinstance(self.soft, str) or not isinstance(self.soft, (tuple, list)):
            fail("soft", self.soft, f"must be a list of names from {SOFTENABLE}")
        object.__setattr__(self, "soft", tuple(self.soft))
        for name in self.soft:
            if name not in SOFTENABLE:
                fail("soft", self.soft, f"{name!r} is not one of {SOFTENABLE}")

    @property
    def twist_bound(self) -> np.ndarray:
        """Per-component bound on the twist (6,), ``inf`` where unbounded."""
        return np.concatenate([_vector3(self.max_linear),
                               _vector3(self.max_angular)])

    @property
    def twist_change_bound(self) -> np.ndarray:
        """Per-component bound on the twist change between periods (6,)."""
        return np.concatenate([_vector3(self.max_linear_change),
                               _vector3(self.max_angular_change)])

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
        return _vector3(self.workspace_lower), _vector3(self.workspace_upper)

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
