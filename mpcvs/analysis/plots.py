"""Figures of simulated runs in space: image trajectories and camera paths (and the helpers the
time-series plots of :mod:`mpcvs.analysis.series` share).

Every function draws into matplotlib Axes that the caller passes and reads nothing but the
:class:`~mpcvs.sim.run.Run` records (their arrays and their metadata), so the command line, the
notebooks and the tests share the same figures (do-mpc's rule: plotting depends only on the data
and on the axes the user passes). Run ``i`` of a sequence is drawn in the colour ``"C<i>"`` of
matplotlib's colour cycle by every function, so the figures of one comparison agree.

The metadata read are the ones :func:`mpcvs.simulate` writes: ``camera`` (``width``, ``height``),
``desired_pixels``, ``desired_pose`` (``cMo`` at the goal), ``target_points``, ``tolerance_px``
and ``constraints`` (``margin_px``, ``max_linear``, ``max_angular``). In a run loaded from disk an
infinite bound is the string ``"inf"``; ``float()`` reads it back.

:mod:`mpcvs.analysis.figures` assembles the figures of a comparison and writes them.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Rectangle

from ..errors import ConfigurationError
from ..geometry import pose_inverse
from ..sim.run import Run

if TYPE_CHECKING:
    from mpl_toolkits.mplot3d.axes3d import Axes3D

__all__ = ["plot_image_trajectories", "plot_camera_path", "plot_joint_trajectories", "plot_detections",
           "detection_errors", "TWIST_LABELS"]

#: Axis labels of the six twist components, in the order of ``Run.twist``.
TWIST_LABELS = ("$v_x$ [m/s]", "$v_y$ [m/s]", "$v_z$ [m/s]",
                r"$\omega_x$ [rad/s]", r"$\omega_y$ [rad/s]", r"$\omega_z$ [rad/s]")

_COMPONENT_STYLES = ("-", "-.", ":")
_COMPONENT_NAMES = ("x", "y", "z")
_BOUND_STYLE = {"color": "0.25", "linestyle": "--", "linewidth": 1.0}
_TRIAD_COLOURS = ("tab:red", "tab:green", "tab:blue")


# --------------------------------------------------------------------------- helpers

def _as_runs(runs: Run | Iterable[Run]) -> list[Run]:
    """A list of runs from one run or an iterable of them; at least one is required."""
    listed = [runs] if isinstance(runs, Run) else list(runs)
    if not listed:
        raise ConfigurationError("runs = []: give at least one run to plot")
    return listed


def _colour(index: int) -> str:
    return f"C{index % 10}"


def _distinct(arrays: Iterable[np.ndarray]) -> list[np.ndarray]:
    """The arrays with duplicates (same shape, equal values) removed, in order."""
    kept: list[np.ndarray] = []
    for array in arrays:
        if not any(k.shape == array.shape and np.allclose(k, array) for k in kept):
            kept.append(array)
    return kept


def _bound3(value: Any) -> np.ndarray:
    """A per-component bound as 3 floats: from one number, 3 numbers, ``"inf"`` or None."""
    if value is None:
        return np.full(3, math.inf)
    if isinstance(value, (list, tuple, np.ndarray)):
        return np.array([float(v) for v in value])
    return np.full(3, float(value))


def _twist_bounds(run: Run) -> np.ndarray:
    """The six per-component twist bounds of a run (``inf`` where unbounded)."""
    constraints = run.meta.get("constraints", {})
    return np.concatenate([_bound3(constraints.get("max_linear")), _bound3(constraints.get("max_angular"))])


def _image_size(run: Run) -> tuple[float, float]:
    camera = run.meta["camera"]
    return float(camera["width"]), float(camera["height"])


def _default_margin(run: Run) -> float:
    return float(run.meta.get("constraints", {}).get("margin_px", 0.0))


def _applied_twist(run: Run) -> np.ndarray:
    """The twist rows as drawn with ``steps-post``: the last row repeats the last applied twist.

    The last row of a run records no command (its twist is zero); holding the previous one up to
    the end time keeps the staircase from dropping to zero at the very end.
    """
    if len(run) < 2:
        return run.twist
    return np.vstack([run.twist[:-1], run.twist[-2:-1]])


def _positive(values: np.ndarray) -> np.ndarray:
    """``values`` with the entries a log axis cannot show (<= 0) replaced by NaN."""
    return np.where(values > 0, values, np.nan)


def _inside_box(points: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """``points`` (K, 3) with the rows outside the box (or not finite) replaced by NaN."""
    keep = np.isfinite(points).all(axis=1)
    keep[keep] = ((points[keep] >= lower) & (points[keep] <= upper)).all(axis=1)
    return np.where(keep[:, None], points, np.nan)


def _legend_runs_first(ax: Axes, names: Sequence[str], loc: str = "best") -> None:
    """A legend listing the runs first, then the markers (start, goal ...) in drawing order."""
    handles, labels = ax.get_legend_handles_labels()
    order = sorted(range(len(labels)), key=lambda k: (labels[k] not in names, k))
    ax.legend([handles[k] for k in order], [labels[k] for k in order], loc=loc, fontsize="small")


# --------------------------------------------------------------------------- image plane

def _image_view(runs: Sequence[Run], sizes: Sequence[tuple[float, float]],
                view_pad: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners (u, v) of the image-plane view."""
    size = np.max(np.array(sizes), axis=0)
    points = np.concatenate([r.pixels.reshape(-1, 2) for r in runs])
    points = points[np.isfinite(points).all(axis=1)]
    lower, upper = -0.02 * size, 1.02 * size
    if len(points):
        lower, upper = np.minimum(lower, points.min(axis=0)), np.maximum(upper, points.max(axis=0))
    if view_pad is not None:
        lower, upper = np.maximum(lower, -view_pad * size), np.minimum(upper, (1.0 + view_pad) * size)
    return lower, upper


def _outside_image(pixels: np.ndarray, width: float, height: float) -> np.ndarray:
    """Mask of the (N, 2) pixels that are outside the image rectangle (or not finite)."""
    u, v = pixels[:, 0], pixels[:, 1]
    with np.errstate(invalid="ignore"):
        inside = (u >= 0) & (u <= width) & (v >= 0) & (v <= height)
    return ~inside


def plot_image_trajectories(runs: Run | Iterable[Run], ax: Axes, *, margin_px: float | None = None,
                            view_pad: float | None = 0.25) -> Axes:
    """Draw the path of every feature in the image plane, one colour per run.

    For each run: one line per feature (``run.pixels[:, j]``), its start as circles, and, when
    the run ended with features outside the image, a filled ``X`` where each of them ended. Then
    the goal features (``meta["desired_pixels"]``) as black crosses (once per distinct goal), the
    image border ``[0, width] x [0, height]`` and, dashed, the margin rectangle shrunk by
    ``margin_px`` pixels. The v axis points down (as in an image) and the aspect is equal.

    Parameters
    ----------
    runs : Run or iterable of Run
        The runs to draw; the legend names them by ``run.name``.
    ax : matplotlib.axes.Axes
        Where to draw.
    margin_px : float, optional
        Margin to draw (px); by default each run's ``meta["constraints"]["margin_px"]``, drawn
        when it is > 0.
    view_pad : float or None
        The view covers the image and the paths, but extends at most this fraction of the image
        size beyond the border (features that ran far away would otherwise shrink the image to a
        dot); the end markers of features beyond the view are drawn on its edge. None: no limit.

    Returns
    -------
    matplotlib.axes.Axes
        ``ax``.
    """
    runs = _as_runs(runs)
    if view_pad is not None and not view_pad >= 0:
        raise ConfigurationError(f"view_pad = {view_pad!r}: must be >= 0 or None")
    sizes = [_image_size(r) for r in runs]
    lower, upper = _image_view(runs, sizes, view_pad)
    left_label = "left the image"
    for i, run in enumerate(runs):
        colour = _colour(i)
        pixels = run.pixels
        for j in range(pixels.shape[1]):
            ax.plot(pixels[:, j, 0], pixels[:, j, 1], color=colour, linewidth=1.2,
                    label=run.name if j == 0 else "_nolegend_")
        ax.plot(pixels[0, :, 0], pixels[0, :, 1], linestyle="none", marker="o", markersize=7,
                markerfacecolor="none", color=colour, label="start" if i == 0 else "_nolegend_")
        outside = _outside_image(pixels[-1], *sizes[i])
        if outside.any():
            ends = np.clip(np.nan_to_num(pixels[-1][outside]), lower, upper)
            ax.plot(ends[:, 0], ends[:, 1], linestyle="none", marker="X", markersize=10, color=colour,
                    markeredgecolor="k", label=left_label)
            left_label = "_nolegend_"
    for k, goal in enumerate(_distinct(np.asarray(r.meta["desired_pixels"], dtype=float) for r in runs)):
        ax.plot(goal[:, 0], goal[:, 1], linestyle="none", marker="x", markersize=9, markeredgewidth=2,
                color="k", label="goal" if k == 0 else "_nolegend_")
    margins = [margin_px if margin_px is not None else _default_margin(r) for r in runs]
    for width, height, margin in _distinct(np.array([*s, m]) for s, m in zip(sizes, margins)):
        ax.add_patch(Rectangle((0.0, 0.0), width, height, fill=False, edgecolor="k", linewidth=1.5))
        if margin > 0:
            ax.add_patch(Rectangle((margin, margin), width - 2 * margin, height - 2 * margin, fill=False,
                                   edgecolor="0.4", linestyle="--", linewidth=1.0))
    ax.set_xlim(lower[0], upper[0])
    ax.set_ylim(upper[1], lower[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    _legend_runs_first(ax, [r.name for r in runs])
    return ax


# --------------------------------------------------------------------------- camera path

def _goal_position(run: Run) -> np.ndarray:
    """Camera position at the goal in the world (object) frame: the translation of cdMo^-1."""
    return pose_inverse(np.asarray(run.meta["desired_pose"], dtype=float))[:3, 3]


def _draw_triad(ax3d: Axes3D, wMc: np.ndarray, length: float) -> None:
    """The camera axes x, y, z (red, green, blue) at the pose ``wMc``."""
    origin = wMc[:3, 3]
    for axis, colour in zip(wMc[:3, :3].T, _TRIAD_COLOURS):
        tip = origin + length * axis
        ax3d.plot([origin[0], tip[0]], [origin[1], tip[1]], [origin[2], tip[2]], color=colour,
                  linewidth=1.5, label="_nolegend_")


def _cube_limits(ax3d: Axes3D, points: np.ndarray) -> None:
    """Limits making a cube around the finite ``points`` (equal scales on the three axes)."""
    points = points[np.isfinite(points).all(axis=1)]
    low, high = points.min(axis=0), points.max(axis=0)
    centre, half = (low + high) / 2, max(float(np.max(high - low)) / 2 * 1.05, 1e-3)
    ax3d.set_xlim(centre[0] - half, centre[0] + half)
    ax3d.set_ylim(centre[1] - half, centre[1] + half)
    ax3d.set_zlim(centre[2] - half, centre[2] + half)
    ax3d.set_box_aspect((1.0, 1.0, 1.0))


def plot_camera_path(runs: Run | Iterable[Run], ax3d: Axes3D, *, triads: bool = True,
                     view_limit: float | None = 10.0) -> Axes3D:
    """Draw the camera path of each run in the world (object) frame, in 3D.

    For each run: its path (``run.camera_positions``) and its start as a circle; then the target
    points (``meta["target_points"]``, black squares) and the camera position at the goal (black
    cross, the translation of the inverse of ``meta["desired_pose"]``, which is cMo at the goal),
    each once per distinct value. With ``triads``, the camera axes x, y, z (red, green, blue) at
    the start and at the end of each run.

    Parameters
    ----------
    runs : Run or iterable of Run
        The runs to draw; the legend names them by ``run.name``.
    ax3d : mpl_toolkits.mplot3d.axes3d.Axes3D
        A 3D Axes (``fig.add_subplot(projection="3d")``).
    triads : bool
        Draw the camera axes at the start and the end of each run (a tenth of the scene's size).
    view_limit : float or None
        The view covers the target, the start and goal positions and the paths, but extends at
        most ``view_limit`` times the size of the first three beyond them; the parts of a path
        farther away (a camera that ran away) are left out. None: no limit.

    Returns
    -------
    Axes3D
        ``ax3d``.
    """
    runs = _as_runs(runs)
    if view_limit is not None and not view_limit >= 0:
        raise ConfigurationError(f"view_limit = {view_limit!r}: must be >= 0 or None")
    targets = _distinct(np.asarray(r.meta["target_points"], dtype=float) for r in runs)
    goals = _distinct(_goal_position(r) for r in runs)
    starts = np.array([r.camera_positions[0] for r in runs])
    scene = np.vstack([*targets, *goals, starts])
    low, high = scene.min(axis=0), scene.max(axis=0)
    size = max(float(np.max(high - low)), 1e-3)
    reach = math.inf if view_limit is None else view_limit * size
    lower, upper = low - reach, high + reach
    shown = [scene]
    for i, run in enumerate(runs):
        path = _inside_box(run.camera_positions, lower, upper)
        shown.append(path)
        ax3d.plot(path[:, 0], path[:, 1], path[:, 2], color=_colour(i), linewidth=1.5, label=run.name)
        ax3d.plot(*starts[i][:, None], linestyle="none", marker="o", markersize=6, color=_colour(i),
                  label="start" if i == 0 else "_nolegend_")
        if triads:
            for wMc in (run.wMc[0], run.wMc[-1]):
                if np.isfinite(_inside_box(wMc[None, :3, 3], lower, upper)).all():
                    _draw_triad(ax3d, wMc, 0.1 * size)
    for k, target in enumerate(targets):
        ax3d.plot(target[:, 0], target[:, 1], target[:, 2], linestyle="none", marker="s", markersize=4,
                  color="k", label="target" if k == 0 else "_nolegend_")
    for k, goal in enumerate(goals):
        ax3d.plot(*goal[:, None], linestyle="none", marker="x", markersize=9, markeredgewidth=2,
                  color="k", label="goal" if k == 0 else "_nolegend_")
    _cube_limits(ax3d, np.vstack(shown))
    ax3d.set_xlabel("x [m]")
    ax3d.set_ylabel("y [m]")
    ax3d.set_zlabel("z [m]")
    _legend_runs_first(ax3d, [r.name for r in runs], loc="upper left")
    return ax3d


def plot_joint_trajectories(runs: Run | Iterable[Run], axes: Sequence[Axes]) -> Sequence[Axes]:
    """Joint positions over time with their limits, one axis per joint (arm runs).

    Each run is one colour; the position limits of the run's arm (``run.meta["robot"]``) are
    dashed lines, and the instants a joint was stopped at a limit (``run.joint_limit_contact``)
    are marked with crosses.

    Parameters
    ----------
    runs : Run or iterable of Run
        Runs of the same arm.
    axes : sequence of Axes
        At least as many as the arm has joints.

    Returns
    -------
    sequence of matplotlib.axes.Axes
        ``axes``.
    """
    runs = _as_runs(runs)
    for run in runs:
        if "joints" not in run.fields or run.meta.get("robot") is None:
            raise ConfigurationError(f"run {run.name!r} has no joints: plot_joint_trajectories needs arm runs")
    robot = runs[0].meta["robot"]
    n = runs[0].joints.shape[1]
    if len(axes) < n:
        raise ConfigurationError(f"axes: {len(axes)} given, the arm has {n} joints")
    names = robot.get("joint_names") or [f"q{i + 1}" for i in range(n)]
    for i in range(n):
        ax = axes[i]
        for j, run in enumerate(runs):
            ax.plot(run.time, run.joints[:, i], color=_colour(j), label=run.name)
            hits = run.joint_limit_contact[:, i]
            if hits.any():
                ax.plot(run.time[hits], run.joints[hits, i], "x", color=_colour(j))
        for key in ("lower", "upper"):
            value = float(robot[key][i]) if not isinstance(robot[key][i], str) else math.nan
            if math.isfinite(value):
                ax.axhline(value, **_BOUND_STYLE)
        ax.set_ylabel(f"{names[i]} [rad]")
    axes[0].legend(loc="best")
    axes[n - 1].set_xlabel("t [s]")
    return axes


def detection_errors(run: Run) -> tuple[np.ndarray, np.ndarray]:
    """``(measured, error)`` of a run with a camera sensor (``run.meta["sensor"]``): the pixels the
    controller got at each step (K, N, 2; NaN where missing) and their distance (K, N; px) to the
    true projection of the same step (a delayed measurement is compared with the truth of its
    step, so latency shows as error).

    Parameters
    ----------
    run : Run
        A run with a camera sensor.

    Returns
    -------
    measured : numpy.ndarray, shape (K, N, 2)
        The pixels the controller got.
    error : numpy.ndarray, shape (K, N)
        Their distance to the true projections (px).
    """
    sensor = run.meta.get("sensor")
    if not isinstance(sensor, dict) or "measured" not in sensor:
        raise ConfigurationError(f"run {run.meta.get('controller')!r}: has no measured pixels "
                                 "(not a camera-sensor run)")
    measured = np.array(sensor["measured"], dtype=float).reshape(-1, run.pixels.shape[1], 2)
    error = np.linalg.norm(measured - run.pixels[:len(measured)], axis=2)
    return measured, error


def plot_detections(run: Run, ax: Axes) -> Axes:
    """The true image trajectories of the features (lines) and what the sensor measured (dots),
    in the image rectangle; the title gives the RMS and largest distance between them.

    Parameters
    ----------
    run : Run
        A run with a camera sensor.
    ax : matplotlib.axes.Axes
        Where to draw.

    Returns
    -------
    matplotlib.axes.Axes
        ``ax``.
    """
    measured, error = detection_errors(run)
    width, height = _image_size(run)
    ax.add_patch(Rectangle((0, 0), width, height, fill=False, color="0.4"))
    for i in range(run.pixels.shape[1]):
        ax.plot(run.pixels[:, i, 0], run.pixels[:, i, 1], "-", color=_colour(i), linewidth=1.0,
                label="true" if i == 0 else None)
        ax.plot(measured[:, i, 0], measured[:, i, 1], ".", color=_colour(i), markersize=2.5,
                label="measured" if i == 0 else None)
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.set_aspect("equal")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    seen = np.isfinite(error)
    if seen.any():
        ax.set_title(f"measured vs true: RMS {np.sqrt(np.mean(error[seen] ** 2)):.3g} px, "
                     f"max {error[seen].max():.3g} px, {int((~seen).sum())} missing")
    ax.legend(loc="best")
    return ax
