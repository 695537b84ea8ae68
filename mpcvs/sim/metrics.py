"""Numbers that summarize a run, and the comparison table of several runs.

All distances are in metres, speeds in m/s and rad/s, image quantities in pixels. The border
violation is how far a feature went outside the image (0 if it never did); the margin violation is
how far it went inside the scenario's margin band (``constraints.margin_px``); the twist excesses
are measured on what the plant applied (its drive saturates every command), the command excess on
what the controller asked for; ``stalled_since`` is the start of the window over which the error
stopped decreasing (:mod:`mpcvs.sim.progress`; None when it never did, or it resumed); the optical-axis
travel is measured along the optical axis of the camera at the start of the run, positive backwards
(a retreat away from the scene).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from ..errors import ConfigurationError
if TYPE_CHECKING:  # annotations only: the run record reads the metrics when it saves
    from .run import Run

__all__ = ["Metrics", "compute_metrics", "metrics_table", "TABLE_COLUMNS"]


@dataclass(frozen=True)
class Metrics:
    r"""Summary of a run (module docstring for the units).

    Attributes
    ----------
    controller : str
        The controller's name.
    scenario : str
        The scenario's name.
    outcome : str
        How the run ended (``converged``, ``left_image``, ``stalled`` ...).
    converged : bool
        Whether the outcome is ``converged``.
    time_to_converge : float or None
        The run's end time when it converged (s), else None.
    final_pixel_error : float
        The pixel error at the last step (px).
    border_violation_px : float
        The farthest a feature went outside the image (px, 0 if never).
    margin_violation_px : float
        The farthest a feature went inside the margin band ``constraints.margin_px`` (px).
    min_depth : float
        The smallest depth of a point over the run (m).
    path_length : float
        The camera's path length :math:`\sum_k \|p_{k+1} - p_k\|` (m).
    max_axial_travel : float
        The largest distance along the initial optical axis from the start (m).
    max_retreat : float
        The largest backward travel along the initial optical axis (m, >= 0).
    peak_linear_speed : float
        The largest applied linear speed :math:`\|v\|` (m/s).
    peak_angular_speed : float
        The largest applied angular speed :math:`\|\omega\|` (rad/s).
    twist_bound_excess : float
        The largest excess of an applied twist component over its bound (0 if none).
    twist_change_excess : float
        The largest excess of an applied twist change per step over its bound (0 if none).
    command_bound_excess : float
        The largest excess of a commanded control component over its bound (0 if none).
    workspace_excess : float
        The farthest the camera went outside the workspace box (m, 0 if never).
    compute_median_ms : float
        Median time of a control step (ms).
    compute_p95_ms : float
        95th percentile of the control step's time (ms).
    solve_median_ms : float
        Median time of the solver within a step (ms).
    steps : int
        The number of applied steps.
    non_ok_steps : int
        The steps whose status was not ``ok``.
    fallback_steps : int
        The steps that applied a fallback command.
    saturated_steps : int
        The steps whose command the drive saturated.
    stalled_since : float or None
        Start of the window over which the error stopped decreasing (s), None if it never did.
    joint_limit_margin : float or None
        The smallest distance of a joint to its limits (rad or m); None without joints.
    joint_path_length : float or None
        The joint path length :math:`\sum_k \|q_{k+1} - q_k\|`; None without joints.
    peak_joint_speed : float or None
        :math:`\max |\dot q_i| / \dot q_i^{max}`; None without joints.
    peak_joint_acceleration : float or None
        :math:`\max |\Delta \dot q_i| / (\ddot q_i^{max} \Delta t)`; None without joints.
    joint_limit_steps : int or None
        The steps with a joint stopped at a limit; None without joints.
    joint_clipped_steps : int or None
        The steps the drive clipped a joint command; None without joints.
    """

    controller: str
    scenario: str
    outcome: str
    converged: bool
    time_to_converge: float | None
    final_pixel_error: float
    border_violation_px: float
    margin_violation_px: float
    min_depth: float
    path_length: float
    max_axial_travel: float
    max_retreat: float
    peak_linear_speed: float
    peak_angular_speed: float
    twist_bound_excess: float
    twist_change_excess: float
    command_bound_excess: float
    workspace_excess: float
    compute_median_ms: float
    compute_p95_ms: float
    solve_median_ms: float
    steps: int
    non_ok_steps: int
    fallback_steps: int
    saturated_steps: int
    stalled_since: float | None = None
    joint_limit_margin: float | None = None
    joint_path_length: float | None = None
    peak_joint_speed: float | None = None
    peak_joint_acceleration: float | None = None
    joint_limit_steps: int | None = None
    joint_clipped_steps: int | None = None

    def as_dict(self) -> dict[str, Any]:
        """The fields by name.

        Returns
        -------
        dict
            Field name to value (all plain values: a shallow copy is the whole record).
        """
        return {name: getattr(self, name) for name in _METRIC_FIELDS}


_METRIC_FIELDS = tuple(f.name for f in fields(Metrics))


def _float(value: Any, default: float) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return default


def _percentile(ordered: np.ndarray, q: float) -> float:
    """The ``q``-th percentile of the sorted values ``ordered`` (0 for none), NumPy's default
    (``"linear"``, Hyndman & Fan's type 7): with :math:`h = (n - 1)\\,q/100`,
    :math:`x_{\\lfloor h\\rfloor} + (h - \\lfloor h\\rfloor)(x_{\\lfloor h\\rfloor + 1} - x_{\\lfloor h\\rfloor})`; the
    median is the middle value or the mean of the two middle values, as ``np.median`` gives it.
    One sort for the three step-time numbers instead of a quantile selection each."""
    n = len(ordered)
    if n == 0:
        return 0.0
    if math.isnan(ordered[-1]):  # sorted last: NaN, as NumPy's percentiles of data with a NaN
        return math.nan
    if q == 50.0:
        middle = n // 2
        return float(ordered[middle]) if n % 2 else (float(ordered[middle - 1]) + float(ordered[middle])) / 2.0
    h = (n - 1) * q / 100.0
    low = min(int(math.floor(h)), n - 1)
    high = min(low + 1, n - 1)
    a, b = float(ordered[low]), float(ordered[high])
    return a + (h - low) * (b - a)


def _row_norms(rows: np.ndarray) -> np.ndarray:
    """The Euclidean norm of each row of a float array: what ``np.linalg.norm(rows, axis=1)``
    computes for real values, :math:`\\sqrt{\\sum_j r_{ij}^2}` by the same operations, without its
    dispatch (a few times its cost on a run's arrays)."""
    return np.sqrt(np.add.reduce(rows * rows, axis=1))


def _border_distance(pixels: np.ndarray, width: float, height: float) -> np.ndarray:
    u, v = pixels[..., 0], pixels[..., 1]
    return np.minimum(np.minimum(u, width - u), np.minimum(v, height - v))


def joint_metrics(run: Run) -> dict[str, Any]:
    r"""The arm's numbers (empty for a run without joints): the smallest distance of a joint to its
    position limits over the run (rad or m; 0 when one reached a limit), the joint path length
    :math:`\sum_k \|q_{k+1} - q_k\|`, the peak joint speed and acceleration as fractions of their
    limits (:math:`\max |\dot q_i| / \dot q_i^{max}`, :math:`\max |\Delta \dot q_i| /
    (\ddot q_i^{max} \Delta t)`; above 1 only if the drive let a command through unclipped, which it
    never does), the steps with a joint stopped at a limit, and the steps the drive clipped."""
    robot = run.meta.get("robot")
    if robot is None or "joints" not in run.fields:
        return {}
    lower = np.array([_float(v, -math.inf) for v in robot["lower"]])
    upper = np.array([_float(v, math.inf) for v in robot["upper"]])
    speed = np.array([_float(v, math.inf) for v in robot["velocity"]])
    accel = np.array([_float(v, math.inf) for v in robot["acceleration"]])
    dt = _float(run.meta.get("dt"), 1.0)
    q = run.joints
    applied = run.joint_velocity[:-1] if len(run) > 1 else run.joint_velocity[:0]
    changes = np.diff(np.vstack([np.zeros((1, q.shape[1])), applied]), axis=0) / dt
    margin = np.minimum(q - lower, upper - q)
    return {
        "joint_limit_margin": float(max(0.0, margin.min())),
        "joint_path_length": float(_row_norms(np.diff(q, axis=0)).sum()),
        "peak_joint_speed": float(np.max(np.abs(applied) / speed, initial=0.0)),
        "peak_joint_acceleration": float(np.max(np.abs(changes) / accel, initial=0.0)),
        "joint_limit_steps": int(run.joint_limit_contact[: len(applied)].any(axis=1).sum()),
        "joint_clipped_steps": int((run.velocity_clipped[: len(applied)] | run.acceleration_clipped[: len(applied)]).sum()),
    }


def compute_metrics(run: Run) -> Metrics:
    """The :class:`Metrics` of a run, from its arrays and its metadata.

    Parameters
    ----------
    run : Run
        A recorded run (:func:`mpcvs.sim.harness.simulate`, or loaded from a file).

    Returns
    -------
    Metrics
        The run's summary numbers (module docstring for their definitions).
    """
    meta = run.meta
    camera = meta["camera"]
    constraints = meta.get("constraints", {})
    margin = _float(constraints.get("margin_px"), 0.0)
    border = _border_distance(run.pixels, camera["width"], camera["height"])
    positions = run.camera_positions
    axis0 = run.wMc[0, :3, 2]
    axial = -(positions - positions[0]) @ axis0  # > 0 when the camera moves backwards
    applied = run.twist[:-1] if len(run) > 1 else run.twist[:0]

    bound = np.array([_float(b, math.inf) for b in _six(constraints, "max_linear", "max_angular")])
    change_bound = np.array([_float(b, math.inf) for b in _six(constraints, "max_linear_change", "max_angular_change")])
    twist_excess = float(np.max(np.abs(applied) - bound, initial=0.0))
    changes = np.diff(np.vstack([np.zeros((1, 6)), applied]), axis=0)
    change_excess = float(np.max(np.abs(changes) - change_bound, initial=0.0))
    commanded = run.control[: len(applied)]
    control_bound = np.array([_float(b, math.inf) for b in meta.get("control", {}).get("bound", [])])
    command_excess = float(np.max(np.abs(commanded) - control_bound, initial=0.0)) \
        if control_bound.size == commanded.shape[1] else 0.0
    workspace_excess = 0.0
    if constraints.get("workspace_lower") is not None:
        lo = np.array([_float(v, -math.inf) for v in constraints["workspace_lower"]])
        hi = np.array([_float(v, math.inf) for v in constraints["workspace_upper"]])
        workspace_excess = float(np.max(np.maximum(lo - positions, positions - hi), initial=0.0))

    converged = run.outcome == "converged"
    compute = run.compute_time[: len(applied)] * 1e3
    solve = run.solve_time[: len(applied)] * 1e3
    compute_sorted = np.sort(compute)
    return Metrics(
        controller=run.name,
        scenario=str(meta.get("scenario", "")),
        outcome=run.outcome,
        converged=converged,
        time_to_converge=float(run.time[-1]) if converged else None,
        final_pixel_error=float(run.pixel_error[-1]),
        border_violation_px=float(max(0.0, -border.min())),
        margin_violation_px=float(max(0.0, margin - border.min())),
        min_depth=float(run.depths.min()),
        path_length=float(_row_norms(np.diff(positions, axis=0)).sum()),
        max_axial_travel=float(np.abs(axial).max()),
        max_retreat=float(max(0.0, axial.max())),
        peak_linear_speed=float(_row_norms(applied[:, :3]).max(initial=0.0)),
        peak_angular_speed=float(_row_norms(applied[:, 3:]).max(initial=0.0)),
        twist_bound_excess=twist_excess,
        twist_change_excess=change_excess,
        command_bound_excess=command_excess,
        workspace_excess=workspace_excess,
        compute_median_ms=_percentile(compute_sorted, 50.0),
        compute_p95_ms=_percentile(compute_sorted, 95.0),
        solve_median_ms=_percentile(np.sort(solve), 50.0),
        steps=len(applied),
        non_ok_steps=int(np.count_nonzero(run.status[: len(applied)] != "ok")),
        fallback_steps=int(np.count_nonzero(run.fallback[: len(applied)] != "")),
        saturated_steps=int(np.count_nonzero(run.saturated[: len(applied)])),
        stalled_since=None if meta.get("stalled_since") is None else float(meta["stalled_since"]),
        **joint_metrics(run),
    )


def _six(constraints: dict[str, Any], linear: str, angular: str) -> list[Any]:
    out: list[Any] = []
    for key in (linear, angular):
        value = constraints.get(key, math.inf)
        out.extend(value if isinstance(value, (list, tuple)) else [value] * 3)
    return out


#: (header, Metrics field, format) of the comparison table.
TABLE_COLUMNS: Sequence[tuple[str, str, str]] = (
    ("controller", "controller", "{}"),
    ("outcome", "outcome", "{}"),
    ("t_conv[s]", "time_to_converge", "{:.2f}"),
    ("err[px]", "final_pixel_error", "{:.2f}"),
    ("out[px]", "border_violation_px", "{:.1f}"),
    ("margin[px]", "margin_violation_px", "{:.1f}"),
    ("Zmin[m]", "min_depth", "{:.3f}"),
    ("path[m]", "path_length", "{:.3f}"),
    ("retreat[m]", "max_retreat", "{:.3f}"),
    ("axial[m]", "max_axial_travel", "{:.3f}"),
    ("|v|max", "peak_linear_speed", "{:.3f}"),
    ("|w|max", "peak_angular_speed", "{:.3f}"),
    ("step med[ms]", "compute_median_ms", "{:.3f}"),
    ("step p95[ms]", "compute_p95_ms", "{:.3f}"),
    ("fallbacks", "fallback_steps", "{}"),
    ("saturated", "saturated_steps", "{}"),
)


#: Columns added to the table when a run has joints (an arm).
JOINT_COLUMNS: Sequence[tuple[str, str, str]] = (
    ("q margin", "joint_limit_margin", "{:.3f}"),
    ("q path", "joint_path_length", "{:.3f}"),
    ("qd/max", "peak_joint_speed", "{:.2f}"),
    ("qdd/max", "peak_joint_acceleration", "{:.2f}"),
    ("at limit", "joint_limit_steps", "{}"),
    ("clipped", "joint_clipped_steps", "{}"),
)


def metrics_table(runs: Iterable[Run | Metrics], form: str = "text") -> Any:
    """A table comparing runs (one row each).

    Parameters
    ----------
    runs : iterable of Run or Metrics
        The runs, or their metrics, in row order.
    form : {"text", "frame"}
        ``"text"``: the plain-text table printed by ``mpcvs run`` (the :data:`TABLE_COLUMNS`, and
        the :data:`JOINT_COLUMNS` when a run has joints); ``"frame"``: a ``pandas.DataFrame`` with
        every :class:`Metrics` field as a column (numbers as numbers, ``None`` as NaN; needs pandas).

    Returns
    -------
    str or pandas.DataFrame
        The table in the requested form.
    """
    if form not in ("text", "frame"):
        raise ConfigurationError(f"form = {form!r}: must be 'text' or 'frame'")
    rows = [r if isinstance(r, Metrics) else compute_metrics(r) for r in runs]
    if form == "frame":
        import pandas as pd

        columns = [f.name for f in fields(Metrics)]
        return pd.DataFrame([m.as_dict() for m in rows], columns=columns).astype({"time_to_converge": float})
    columns = tuple(TABLE_COLUMNS) + (JOINT_COLUMNS if any(m.joint_limit_margin is not None for m in rows) else ())
    header = [h for h, _, _ in columns]
    body = []
    for m in rows:
        line = []
        for _, field_name, fmt in columns:
            value = getattr(m, field_name)
            line.append("-" if value is None else fmt.format(value))
        body.append(line)
    widths = [max(len(h), *(len(r[i]) for r in body)) if body else len(h) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths)),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in body]
    return "\n".join(lines)
