r"""A task stacks feature sets (the ViSP ``vpServo`` idea): one error, one interaction matrix.

For feature sets :math:`s_1, \dots, s_m` with selections :math:`S_j` (rows) and weights
:math:`w_j`,

.. math::
    e = \begin{pmatrix} w_1 S_1 (s_1 \ominus s_1^*) \\ \vdots \\ w_m S_m (s_m \ominus s_m^*) \end{pmatrix},
    \qquad
    L = \begin{pmatrix} w_1 S_1 L_{s_1} \\ \vdots \\ w_m S_m L_{s_m} \end{pmatrix},

so :math:`\dot e = L \xi` and the classical law is :math:`\xi = -\lambda \widehat L^{+} e`. The
same expressions, on CasADi symbols, are the predictive controllers' cost residuals.
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np

from ..backend import ops_for
from ..errors import ConfigurationError
from .base import FeatureSet, View, resolve_feature

__all__ = ["Task", "as_task"]


class Task:
    """Feature sets stacked into one error and one interaction matrix (module docstring).

    Parameters
    ----------
    features : FeatureSet or registered names / ``"module:Name"`` specs
    """

    def __init__(self, features: Iterable[FeatureSet | str]):
        self.features: tuple[FeatureSet, ...] = tuple(resolve_feature(f) for f in features)
        if not self.features:
            raise ConfigurationError("features = []: a task needs at least one feature set")

    @property
    def needs(self) -> frozenset[str]:
        """Estimates the task uses (union over its feature sets)."""
        return frozenset().union(*(f.needs for f in self.features))

    @property
    def is_points(self) -> bool:
        """True for the plain image-point task (every point, unweighted)."""
        from .points import ImagePoints

        return len(self.features) == 1 and type(self.features[0]) is ImagePoints and \
            self.features[0].selection is None

    def dimension(self, n_points: int) -> int:
        """Rows of the stacked error (after the selections).

        Parameters
        ----------
        n_points : int
            Number of target points N.

        Returns
        -------
        int
            The number of rows k.
        """
        return sum(len(f.rows(n_points)) for f in self.features)

    def _stack(self, blocks: Sequence[Any], view: View) -> Any:
        ops = ops_for(view.x, view.z, view.cMo)
        n = view.n_points
        parts = []
        for feature, block in zip(self.features, blocks):
            rows = feature.rows(n)
            if len(rows) != feature.dimension(n):
                block = block[list(rows)] if not ops.symbolic else ops.vcat([block[i, :] for i in rows])
            parts.append(feature.weight * block if feature.weight != 1.0 else block)
        return ops.vcat(parts) if len(parts) > 1 else parts[0]

    def error(self, view: View, goal: View) -> Any:
        """The stacked, selected and weighted error :math:`e` (module docstring).

        Parameters
        ----------
        view : View
            The current view.
        goal : View
            The view at the goal.

        Returns
        -------
        numpy.ndarray or casadi.SX, shape (k,)
            The error.
        """
        n = view.n_points
        blocks = [_column(f.error(_sized(f, f.value(view, goal), n, "value"), _sized(f, f.desired(goal), n, "desired value")))
                  for f in self.features]
        return _flatten(self._stack(blocks, view))

    def interaction(self, view: View, goal: View) -> Any:
        """The stacked, selected and weighted interaction matrix :math:`L` (k x 6).

        Parameters
        ----------
        view : View
            The current view.
        goal : View
            The view at the goal.

        Returns
        -------
        numpy.ndarray or casadi.SX, shape (k, 6)
            The interaction matrix.
        """
        n = view.n_points
        return self._stack([_sized(f, f.interaction(view, goal), n, "interaction matrix", columns=6)
                            for f in self.features], view)

    def independent_rows(self, n_points: int) -> np.ndarray | None:
        """:meth:`FeatureSet.independent_rows` of the stacked task: the sets' matrices block by
        block (the identity for a set that declares none or has a selection), None when no set
        declares one.

        Parameters
        ----------
        n_points : int
            Number of target points N.

        Returns
        -------
        numpy.ndarray or None
            The block-diagonal row combination, or None.
        """
        blocks = [f.independent_rows(n_points) if f.selection is None else None for f in self.features]
        if all(b is None for b in blocks):
            return None
        out = [np.eye(len(f.rows(n_points))) if b is None else np.asarray(b, dtype=float)
               for f, b in zip(self.features, blocks)]
        combined = np.zeros((sum(b.shape[0] for b in out), sum(b.shape[1] for b in out)))
        r = c = 0
        for b in out:
            combined[r:r + b.shape[0], c:c + b.shape[1]] = b
            r, c = r + b.shape[0], c + b.shape[1]
        return combined

    def visibility(self, view: View) -> tuple[Any, Any]:
        """Normalized coordinates of the points the task keeps in view: those the feature sets
        name (:meth:`FeatureSet.visibility`), and the target's points of ``view`` when a set names
        none.

        Parameters
        ----------
        view : View
            The current view.

        Returns
        -------
        x, y : numpy.ndarray or casadi.SX
            Normalized coordinates of the points kept in view.
        """
        ops = ops_for(view.x, view.z, view.cMo)
        named = [f.visibility(view) for f in self.features]
        xs = [v[0] for v in named if v is not None]
        ys = [v[1] for v in named if v is not None]
        if any(v is None for v in named):
            xs, ys = [view.x] + xs, [view.y] + ys
        return (xs[0], ys[0]) if len(xs) == 1 else (ops.vcat(xs), ops.vcat(ys))

    def settings(self) -> list[dict[str, Any]]:
        """The feature sets' settings, one dict each (for the run metadata).

        Returns
        -------
        list of dict
            One entry per feature set.
        """
        return [f.settings() for f in self.features]

    def __repr__(self) -> str:
        return f"Task({list(self.features)!r})"


def _sized(feature: FeatureSet, block: Any, n_points: int, what: str, columns: int | None = None) -> Any:
    """``block`` (a feature set's value or interaction matrix, numbers or symbols), checked against
    the dimension the set declares; the error names the set and both sizes."""
    shape = tuple(block.shape) if hasattr(block, "shape") else np.shape(block)  # np.shape warns on casadi values
    rows = int(shape[0]) if shape else 1
    if columns is None:  # a vector: a column, a row or a flat array of k entries
        rows = int(np.prod(shape)) if shape else 1
        wrong = len(shape) > 1 and min(shape) > 1
    else:
        wrong = len(shape) != 2 or shape[1] != columns
    expected = feature.dimension(n_points)
    if rows != expected or wrong:
        size = " x ".join(str(int(d)) for d in shape) or "a scalar"
        want = f"{expected}" + (f" x {columns}" if columns else "")
        raise ConfigurationError(f"feature set {feature.name!r} ({type(feature).__name__}): its {what} has "
                                 f"shape {size}, but it declares dimension({n_points}) = {expected} ({want})")
    return block


def _column(v: Any) -> Any:
    """A vector as a column (so that row selection works on both back ends)."""
    return v.reshape(-1, 1) if isinstance(v, np.ndarray) else v


def _flatten(v: Any) -> Any:
    return v.reshape(-1) if isinstance(v, np.ndarray) else v


def as_task(features: "Task | FeatureSet | str | Iterable[FeatureSet | str] | None") -> Task | None:
    """A :class:`Task` from a task, one feature set, a spec, a list of them, or None.

    Parameters
    ----------
    features : Task, FeatureSet, str, iterable of them, or None
        What to make a task of.

    Returns
    -------
    Task or None
        The task (None for None).
    """
    if features is None or isinstance(features, Task):
        return features
    if isinstance(features, str):
        return Task(features.split("+"))
    if isinstance(features, FeatureSet):
        return Task([features])
    return Task(features)
