"""Time series of simulated runs: error norms, twists with their bounds, solve times."""

from __future__ import annotations

import math
from typing import Iterable, Literal, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D

from ..errors import ConfigurationError
from ..sim.run import Run
from .plots import (
    _BOUND_STYLE,
    _COMPONENT_NAMES,
    _COMPONENT_STYLES,
    TWIST_LABELS,
    _applied_twist,
    _as_runs,
    _colour,
    _distinct,
    _positive,
    _twist_bounds,
)

__all__ = ["plot_error_norm", "plot_twist", "plot_solve_times"]

ErrorQuantity = Literal["normalized", "pixels", "both"]


# --------------------------------------------------------------------------- time series

def plot_error_norm(runs: Run | Iterable[Run], ax: Axes, *, which: ErrorQuantity = "both") -> Axes:
    r"""Draw the feature error of each run against time, on a log scale.

    ``"normalized"`` is :math:`\|e\| = \|s - s^*\|` in normalized coordinates (``run.error``);
    ``"pixels"`` the largest distance of a feature from its goal (``run.pixel_error``), with the
    convergence tolerance (``meta["tolerance_px"]``) dotted; ``"both"`` draws the first solid
    and the second dashed on the same axis.

    Parameters
    ----------
    runs : Run or iterable of Run
        The runs to draw; the legend names them by ``run.name``.
    ax : matplotlib.axes.Axes
        Where to draw.
    which : {"normalized", "pixels", "both"}
        Which error to draw.

    Returns
    -------
    matplotlib.axes.Axes
        ``ax``.
    """
    runs = _as_runs(runs)
    if which not in ("normalized", "pixels", "both"):
        raise ConfigurationError(f"which = {which!r}: must be one of ('normalized', 'pixels', 'both')")
    for i, run in enumerate(runs):
        if which != "pixels":
            ax.plot(run.time, _positive(np.linalg.norm(run.error, axis=1)), color=_colour(i), label=run.name)
        if which != "normalized":
            ax.plot(run.time, _positive(run.pixel_error), color=_colour(i),
                    linestyle="--" if which == "both" else "-",
                    label=run.name if which == "pixels" else "_nolegend_")
    if which != "normalized":
        tolerances = _distinct(np.array([float(r.meta["tolerance_px"])]) for r in runs if "tolerance_px" in r.meta)
        for k, tolerance in enumerate(tolerances):
            ax.axhline(float(tolerance[0]), color="0.4", linestyle=":", linewidth=1.0,
                       label="tolerance" if k == 0 else "_nolegend_")
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel({"normalized": r"$\|e\|$ (normalized)", "pixels": "largest feature error [px]",
                   "both": r"$\|e\|$ normalized (solid), largest error px (dashed)"}[which])
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return ax


def plot_twist(runs: Run | Iterable[Run], axes: Sequence[Axes]) -> Sequence[Axes]:
    """Draw the six twist components of each run against time, with their bounds.

    The twist is held over each control period, so it is drawn as a staircase. With six Axes,
    component ``i`` (order ``vx, vy, vz, wx, wy, wz``) goes on ``axes[i]``; with two, the linear
    components go on ``axes[0]`` and the angular ones on ``axes[1]`` (x solid, y dash-dotted,
    z dotted). Every finite per-component bound of the runs (``meta["constraints"]["max_linear"]``
    and ``["max_angular"]``: a number, three numbers, or ``"inf"`` in a loaded run) is drawn as a
    pair of dashed lines at plus and minus its value on the Axes of its component.

    Parameters
    ----------
    runs : Run or iterable of Run
        The runs to draw; the legend names them by ``run.name``.
    axes : sequence of 6 or 2 matplotlib.axes.Axes
        Where to draw.

    Returns
    -------
    sequence of matplotlib.axes.Axes
        ``axes``.
    """
    runs = _as_runs(runs)
    axes = list(axes)
    if len(axes) == 6:
        groups = [(axes[c], (c,)) for c in range(6)]
    elif len(axes) == 2:
        groups = [(axes[0], (0, 1, 2)), (axes[1], (3, 4, 5))]
    else:
        raise ConfigurationError(f"axes: expected 6 or 2 Axes, got {len(axes)}")
    bounds = np.array([_twist_bounds(r) for r in runs])
    for i, run in enumerate(runs):
        twist = _applied_twist(run)
        for ax, components in groups:
            for c in components:
                style = _COMPONENT_STYLES[c % 3] if len(components) > 1 else "-"
                ax.plot(run.time, twist[:, c], color=_colour(i), linestyle=style, drawstyle="steps-post",
                        label=run.name if c == components[0] else "_nolegend_")
    for ax, components in groups:
        values = sorted({float(b) for b in bounds[:, list(components)].ravel() if math.isfinite(b)})
        for k, value in enumerate(values):
            ax.axhline(value, label="bound" if k == 0 else "_nolegend_", **_BOUND_STYLE)
            ax.axhline(-value, label="_nolegend_", **_BOUND_STYLE)
        if len(components) == 1:
            ax.set_ylabel(TWIST_LABELS[components[0]])
        else:
            ax.set_ylabel("$v$ [m/s]" if components[0] == 0 else r"$\omega$ [rad/s]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    _twist_legend(groups)
    return axes


def _twist_legend(groups: Sequence[tuple[Axes, tuple[int, ...]]]) -> None:
    """Legend of the first Axes: the runs, and with grouped components the line style of each."""
    ax, components = groups[0]
    handles, labels = ax.get_legend_handles_labels()
    if len(components) > 1:
        for style, name in zip(_COMPONENT_STYLES, _COMPONENT_NAMES):
            handles.append(Line2D([], [], color="k", linestyle=style))
            labels.append(name)
    ax.legend(handles, labels, loc="best", fontsize="small")


def plot_solve_times(runs: Run | Iterable[Run], ax: Axes, *, bins: int = 30) -> Axes:
    """Draw a histogram of the time each run spent per control step (``run.compute_time``, ms).

    The bins are spaced logarithmically over the range of all runs (the classical laws take
    microseconds, the predictive controllers milliseconds), and the x axis is logarithmic. The
    last row of a run, which records no step, is left out.

    Parameters
    ----------
    runs : Run or iterable of Run
        The runs to draw; the legend names them by ``run.name``.
    ax : matplotlib.axes.Axes
        Where to draw.
    bins : int
        Number of bins (> 0).

    Returns
    -------
    matplotlib.axes.Axes
        ``ax``.
    """
    runs = _as_runs(runs)
    if isinstance(bins, bool) or not isinstance(bins, int) or bins <= 0:
        raise ConfigurationError(f"bins = {bins!r}: must be a positive integer")
    data, colours, names = [], [], []
    for i, run in enumerate(runs):
        times = run.compute_time[:-1] * 1e3
        times = times[np.isfinite(times) & (times > 0)]
        if len(times):
            data.append(times)
            colours.append(_colour(i))
            names.append(run.name)
    if data:
        low = min(float(d.min()) for d in data)
        high = max(max(float(d.max()) for d in data), low * 1.01)
        ax.hist(data, bins=np.geomspace(low, high, bins + 1), color=colours, label=names)
        ax.set_xscale("log")
        ax.legend(loc="best", fontsize="small")
    ax.set_xlabel("time per step [ms]")
    ax.set_ylabel("steps")
    return ax


