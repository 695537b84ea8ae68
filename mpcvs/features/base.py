r"""Feature sets: the ViSP ``vpBasicFeature`` idea, written once for NumPy and CasADi.

A feature set turns what the camera sees into a feature vector :math:`s \in \mathbb R^k` and gives
its interaction matrix :math:`L_s` (:math:`\dot s = L_s \xi`, :math:`\xi` the camera twist in the
camera frame) and the error :math:`e = s \ominus s^*` to its desired value (a plain difference,
or a wrapped one for angles). It is computed from a :class:`View`: the normalized coordinates and
depths of the N target points and the pose of the target in the camera frame, either measured and
estimated (the classical laws) or predicted (the predictive controllers' models), always together
with the :class:`View` at the goal. Every method works on NumPy numbers and on CasADi symbols
(:mod:`mpcvs.backend`), so the interaction matrix of a feature exists once and both the laws and the
MPC use it.

A user defines a feature set by subclassing :class:`FeatureSet` in their own module; a scenario file
or the command line names it ``"package.module:ClassName"`` (:func:`resolve_feature`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import numpy as np

from ..backend import ops_for
from ..errors import ConfigurationError
from ..names import Registry

__all__ = ["View", "FeatureSet", "resolve_feature", "FEATURES", "register_feature", "wrap_angle", "pair_angle_error"]


@dataclass(frozen=True)
class View:
    """What a feature set is computed from (NumPy arrays or CasADi symbols).

    Attributes
    ----------
    x, y : (N,)
        Normalized image coordinates of the points, ``x = X/Z``, ``y = Y/Z``.
    z : (N,)
        Depths of the points (estimated, predicted or desired).
    cMo : (4, 4)
        Pose of the target in the camera frame (estimated, predicted or desired).
    moments : (5N,) or None
        The measured ellipse of each point's dot, ``(x_g, y_g, n20, n11, n02)`` point after point
        (normalized; :class:`~mpcvs.features.ellipse.EllipseFeatures`), NaN where not measured;
        None when the view has none (a prediction, the goal).
    """

    x: Any
    y: Any
    z: Any
    cMo: Any
    moments: Any = None

    @property
    def n_points(self) -> int:
        """Number of points in the view.
        """
        shape = getattr(self.x, "shape", None)
        return int(shape[0]) if shape else int(self.x.numel())

    def with_depths(self, z: Any) -> "View":
        """The same view with other depths (e.g. the desired ones, as a constant estimate).

        Parameters
        ----------
        z : array_like or casadi.SX, shape (N,)
            The depths to use.

        Returns
        -------
        View
            A copy with depths ``z``.
        """
        return View(self.x, self.y, z, self.cMo, self.moments)


class FeatureSet(ABC):
    r"""A set of visual features with its interaction matrix (module docstring).

    Subclasses implement :meth:`dimension`, :meth:`value` and :meth:`interaction`; override
    :meth:`error` when a component needs wrapping (angles) and :meth:`desired` when :math:`s^*`
    is not simply the value at the goal. ``needs`` says which estimates the value and the
    interaction matrix use (``"depth"``, ``"pose"``), so the harness only computes those.

    Parameters
    ----------
    selection : sequence of int or None
        Indices of the components to servo (ViSP's ``select``); None servoes them all.
    weight : float
        Weight of this set's rows in a stacked task (> 0).
    """

    #: Short name for tables, metadata and the registry.
    name: ClassVar[str] = "features"
    #: Estimates used by value/interaction: a subset of {"depth", "pose"}.
    needs: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, *, selection: tuple[int, ...] | None = None, weight: float = 1.0):
        if selection is not None:
            if isinstance(selection, (str, bytes)) or not all(isinstance(i, int) and not isinstance(i, bool)
                                                             and i >= 0 for i in selection):
                raise ConfigurationError(f"selection = {selection!r}: must be a sequence of indices >= 0")
            if len(set(selection)) != len(selection) or not selection:
                raise ConfigurationError(f"selection = {selection!r}: must be distinct indices, at least one")
            selection = tuple(selection)
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not weight > 0 or weight == float("inf"):
            raise ConfigurationError(f"weight = {weight!r}: must be a finite number > 0")
        self.selection = selection
        self.weight = float(weight)

    @abstractmethod
    def dimension(self, n_points: int) -> int:
        """Number of components of :math:`s` (before the selection) for N points.

        Parameters
        ----------
        n_points : int
            Number of target points N.
        """

    @abstractmethod
    def value(self, view: View, goal: View) -> Any:
        """The feature vector :math:`s` (k,) seen in ``view``; ``goal`` is the view at the goal.

        Parameters
        ----------
        view : View
            The current view of the target (NumPy values or CasADi symbols).
        goal : View
            The view at the goal.
        """

    @abstractmethod
    def interaction(self, view: View, goal: View) -> Any:
        """The interaction matrix :math:`L_s` (k x 6) at ``view``.

        Parameters
        ----------
        view : View
            The current view of the target (NumPy values or CasADi symbols).
        goal : View
            The view at the goal.
        """

    def error(self, s: Any, s_star: Any) -> Any:
        """:math:`e = s - s^*` (override to wrap angles).

        Parameters
        ----------
        s : array_like or casadi.SX
            Current value.
        s_star : array_like or casadi.SX
            Desired value.

        Returns
        -------
        array_like or casadi.SX
            The error, of the type of ``s``.
        """
        return s - s_star

    def desired(self, goal: View) -> Any:
        """:math:`s^*`: the value at the goal.

        Parameters
        ----------
        goal : View
            The view at the goal.

        Returns
        -------
        array_like or casadi.SX
            The desired value, ``value(goal, goal)``.
        """
        return self.value(goal, goal)

    def independent_rows(self, n_points: int) -> np.ndarray | None:
        r"""When the structural rank :math:`r` of :math:`L_s` is below :math:`\min(k, 6)` (the
        ellipse of a sphere: :math:`r = 3` of 5 rows), a matrix :math:`C` (r x k) combining the
        components into :math:`r` whose rows of :math:`C L_s` are linearly independent and span the
        row space of :math:`L_s` at every regular view; None (the default) when the rows of
        :math:`L_s` are independent. The proportional law uses it to invert :math:`L_s` at its known
        rank in its compiled step (:mod:`mpcvs.laws.proportional`).

        Parameters
        ----------
        n_points : int
            Number of target points N.
        """
        return None

    def visibility(self, view: View) -> tuple[Any, Any] | None:
        """Normalized image coordinates ``(x, y)`` of the points the predictive controllers keep
        inside the image (their field-of-view constraint); None (the default): the target's points
        of ``view``. Numbers or symbols.

        Parameters
        ----------
        view : View
            The current view.
        """
        return None

    def rows(self, n_points: int) -> tuple[int, ...]:
        """The selected components, checked against the dimension.

        Parameters
        ----------
        n_points : int
            Number of target points N.

        Returns
        -------
        tuple of int
            Indices of the selected components.
        """
        k = self.dimension(n_points)
        if self.selection is None:
            return tuple(range(k))
        if max(self.selection) >= k:
            raise ConfigurationError(f"{self.name}: selection = {self.selection!r} is out of range for "
                                     f"{k} components")
        return self.selection

    def settings(self) -> dict[str, Any]:
        """Description of the feature set for the run metadata.

        Returns
        -------
        dict
            Name, selection, weight and the set's own options, as JSON values.
        """
        return {"feature": self.name, "class": f"{type(self).__module__}:{type(self).__qualname__}",
                "selection": None if self.selection is None else list(self.selection), "weight": self.weight}

    def __repr__(self) -> str:
        return f"{type(self).__name__}(selection={self.selection!r}, weight={self.weight!r})"


def wrap_angle(angle: Any) -> Any:
    """``angle`` wrapped into (-pi, pi] (numbers or symbols): ``atan2(sin a, cos a)``.

    Parameters
    ----------
    angle : float, numpy.ndarray or casadi.SX
        Angle (rad).

    Returns
    -------
    float, numpy.ndarray or casadi.SX
        The wrapped angle.
    """
    ops = ops_for(angle)
    return ops.atan2(ops.sin(angle), ops.cos(angle))


def pair_angle_error(s: Any, s_star: Any) -> Any:
    r""":math:`e = s - s^*` of features stacked as (magnitude, angle) pairs -- polar points
    :math:`(\rho_i, \theta_i)`, lines :math:`(\rho_i, \theta_i)` -- with every angle difference
    (the odd components) wrapped into :math:`(-\pi, \pi]` (numbers or symbols).

    Parameters
    ----------
    s : array_like or casadi.SX
        Current (magnitude, angle) pairs, stacked.
    s_star : array_like or casadi.SX
        Desired pairs.

    Returns
    -------
    array_like or casadi.SX
        The error, angles wrapped.
    """
    ops = ops_for(s, s_star)
    d = s - s_star
    if not ops.symbolic:
        d = np.array(d, dtype=float)
        flat = d.reshape(-1)
        flat[1::2] = wrap_angle(flat[1::2])
        return d
    return ops.vcat([wrap_angle(d[i]) if i % 2 else d[i] for i in range(d.numel())])


#: Feature sets by name, for scenario files and controller specs (:class:`~mpcvs.names.Registry`).
FEATURES: Registry = Registry("feature set", FeatureSet)


def register_feature(name: str, factory: Callable[..., FeatureSet], description: str) -> None:
    """Make ``factory(**options)`` available as the feature set ``name``.

    Parameters
    ----------
    name : str
        Registry name.
    factory : callable
        Called with the feature set's options (none for most), returns a FeatureSet.
    description : str
        One line for ``mpcvs list``.
    """
    FEATURES.register(name, factory, description)


def resolve_feature(spec: str | FeatureSet) -> FeatureSet:
    """A feature set from a registered name (``"points"``, ``"pose-cdMc"``) or from
    ``"package.module:ClassName"`` (a class or a factory in the user's own module).

    Parameters
    ----------
    spec : str or FeatureSet
        A registered name, ``"module:Name"`` or an instance (returned as is).

    Returns
    -------
    FeatureSet
        The feature set.
    """
    if isinstance(spec, FeatureSet):
        return spec
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigurationError(f"feature = {spec!r}: must be a feature name or 'package.module:Name'")
    return FEATURES.build(spec, "feature")
