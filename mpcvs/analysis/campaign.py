"""Comparison campaigns: what counts as a success, one result row per run, and ``compare``.

A run is a **success** when it converged (every feature within the scenario's tolerance), no
feature left the image (``border_violation_px == 0``), no point came behind the camera (smallest
true depth > 0) and no limit was violated by what the plant applied (twist bounds, twist-rate
bounds, workspace box), each within :data:`LIMIT_TOLERANCE`. The same definition is used by
:func:`compare`, by the sweeps (:mod:`mpcvs.analysis.sweep`) and by their summaries.

:func:`compare` runs a set of controllers over a set of scenarios and returns one table (a pandas
DataFrame, one row per (scenario, controller)); :func:`write_comparison` writes it as markdown
and CSV, as ``mpcvs compare`` does.
"""

from __future__ import annotations

import sys
from dataclasses import fields
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from tqdm import tqdm

from ..registry import COMPARISON_GAIN, make_comparison
from ..sim.harness import simulate
from ..sim.metrics import Metrics, compute_metrics
from ..sim.run import Run, write_atomic
from ..sim.scenario import Scenario

__all__ = ["LIMIT_TOLERANCE", "RESULT_COLUMNS", "TIMING_COLUMNS", "is_success", "run_row", "compare",
           "markdown_table", "write_comparison"]

#: Excesses below this (m, m/s, rad/s) are rounding, not violations.
LIMIT_TOLERANCE = 1e-9

#: The per-run columns of a campaign table, in order: the metrics, the success flag and the
#: smallest distance (px) of a feature from the image border over the run.
RESULT_COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(Metrics)) + ("success", "min_border_px")

#: Columns that measure the machine (wall-clock times), not the controller: they differ between
#: two executions of the same run and are left out of reproducibility checks.
TIMING_COLUMNS: tuple[str, ...] = ("compute_median_ms", "compute_p95_ms", "solve_median_ms")


def is_success(metrics: Metrics | dict[str, Any]) -> bool:
    """Converged, no image-border violation, no point behind the camera, no limit violated.

    Parameters
    ----------
    metrics : Metrics or dict
        A run's metrics.

    Returns
    -------
    bool
        Whether the run is a success.
    """
    m = metrics.as_dict() if isinstance(metrics, Metrics) else metrics
    return bool(m["converged"] and m["border_violation_px"] <= 0.0 and m["min_depth"] > 0.0
                and max(m["twist_bound_excess"], m["twist_change_excess"], m["workspace_excess"]) <= LIMIT_TOLERANCE)


def run_row(run: Run) -> dict[str, Any]:
    """The campaign row of a run: its metrics (those the harness stored, else computed),
    ``success`` and ``min_border_px``.

    Parameters
    ----------
    run : Run
        A simulated run.

    Returns
    -------
    dict
        The row.
    """
    metrics = run.meta.get("metrics") or compute_metrics(run).as_dict()
    camera = run.meta["camera"]
    u, v = run.pixels[..., 0], run.pixels[..., 1]
    border = np.minimum(np.minimum(u, camera["width"] - u), np.minimum(v, camera["height"] - v))
    return {**metrics, "success": is_success(metrics), "min_border_px": float(border.min())}


def compare(scenarios: Sequence[Scenario], specs: Sequence[str], *, duration: float | None = None,
            progress: bool | None = None, gain: float = COMPARISON_GAIN) -> Any:
    """Run every controller spec on every scenario; one row per (scenario, controller).

    Every controller runs at the rate ``gain`` unless its spec sets one or it has no gain
    (:func:`mpcvs.registry.make_comparison`); the frame's ``attrs["own_rate"]`` lists those specs.

    Every controller is built before anything is simulated, so a bad spec fails first. Each
    controller is built once and reused across the scenarios (its solver is set up again only
    when the problem's structure changes).

    Parameters
    ----------
    scenarios : sequence of Scenario
        The scenarios.
    specs : sequence of str
        Controller specs.
    duration : float, optional
        Simulated time per run (s; the scenarios' by default).
    progress : bool, optional
        Show a progress bar (None: when on a terminal).
    gain : float, optional
        The common rate (1/s).

    Returns
    -------
    pandas.DataFrame
        Columns :data:`RESULT_COLUMNS` (``scenario`` and ``controller`` first).
    """
    import pandas as pd

    controllers, own_rate = make_comparison(specs, gain)
    jobs = [(s, c) for s in scenarios for c in controllers]
    show = sys.stderr.isatty() if progress is None else progress
    rows = []
    for scenario, controller in tqdm(jobs, desc="compare", unit="run", file=sys.stderr, disable=not show,
                                     leave=False):
        rows.append(run_row(simulate(scenario, controller, duration=duration)))
    frame = pd.DataFrame(rows, columns=list(RESULT_COLUMNS))
    first = ["scenario", "controller", "success"]
    frame = frame[first + [c for c in frame.columns if c not in first]]
    frame.attrs.update(gain=gain, own_rate=own_rate)
    return frame


def _cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (float, np.floating)):
        return f"{value:.4g}"
    return str(value)


def markdown_table(frame: Any, columns: Iterable[str] | None = None) -> str:
    """A GitHub-flavoured markdown table of ``frame`` (all columns, or ``columns``).

    Parameters
    ----------
    frame : pandas.DataFrame
        The table.
    columns : iterable of str, optional
        The columns shown.

    Returns
    -------
    str
        The markdown.
    """
    cols = list(frame.columns if columns is None else columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, row in frame[cols].iterrows():
        lines.append("| " + " | ".join(_cell(row[c]).replace("|", "\\|") for c in cols) + " |")
    return "\n".join(lines)


#: The columns of the markdown comparison (the CSV holds them all).
MARKDOWN_COLUMNS = ("scenario", "controller", "success", "outcome", "time_to_converge", "final_pixel_error",
                    "border_violation_px", "min_border_px", "min_depth", "path_length", "max_retreat",
                    "compute_median_ms", "fallback_steps")


def write_comparison(frame: Any, out: str | Path, stem: str = "compare") -> tuple[Path, Path]:
    """Write ``<out>/<stem>.md`` (the main columns) and ``<out>/<stem>.csv`` (all), atomically.

    Parameters
    ----------
    frame : pandas.DataFrame
        The comparison.
    out : str or pathlib.Path
        Output folder.
    stem : str, optional
        Base name of the files.

    Returns
    -------
    markdown, csv : pathlib.Path
        The files written.
    """
    out = Path(out)
    md, csv = out / f"{stem}.md", out / f"{stem}.csv"
    text = markdown_table(frame, [c for c in MARKDOWN_COLUMNS if c in frame.columns])
    write_atomic(md, lambda f: f.write(text + "\n"), mode="w")
    write_atomic(csv, lambda f: frame.to_csv(f, index=False), mode="w")
    return md, csv
