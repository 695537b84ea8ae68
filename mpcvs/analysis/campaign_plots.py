"""Figures of campaigns and of stability analyses, drawn into axes the caller passes.

* :func:`plot_success_rates`: success rate per controller with its Wilson interval (a summary of
  :func:`~mpcvs.analysis.summary.summarize`);
* :func:`plot_distribution`: a box plot of one column of a sweep table per controller;
* :func:`plot_step_time_cdf`: the empirical CDF of a step-time column per controller;
* :func:`plot_stability_along_run`: the indicators of :func:`~mpcvs.analysis.along_run.stability_along_run`
  against time, local minima marked;
* :func:`plot_spectral_radius`: the largest pole modulus of the goal loop against the gain, with
  the unit circle and the largest stable gain;
* :func:`campaign_figures`: the three campaign figures of a sweep table, for
  :func:`~mpcvs.analysis.figures.save_figures`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..errors import ConfigurationError
from .along_run import RunStability
from .summary import summarize

__all__ = ["plot_success_rates", "plot_distribution", "plot_step_time_cdf", "plot_stability_along_run",
           "plot_spectral_radius", "campaign_figures", "CAMPAIGN_FIGURES"]

#: The figures of :func:`campaign_figures`, in order.
CAMPAIGN_FIGURES = ("success", "distributions", "step_time_cdf")


def _controllers(frame: Any) -> list[str]:
    return list(dict.fromkeys(frame["controller"]))


def plot_success_rates(summary: Any, ax: Axes) -> Axes:
    """Bars of ``success_rate`` per controller, error bars from ``success_low`` to ``success_high``.

    Parameters
    ----------
    summary : pandas.DataFrame
        A :func:`~mpcvs.analysis.summary.summarize` table.
    ax : matplotlib.axes.Axes
        Where to draw.

    Returns
    -------
    matplotlib.axes.Axes
        ``ax``.
    """
    rates = summary["success_rate"].to_numpy(float)
    low, high = summary["success_low"].to_numpy(float), summary["success_high"].to_numpy(float)
    x = np.arange(len(summary))
    ax.bar(x, rates, color="C0", alpha=0.8)
    ax.errorbar(x, rates, yerr=[rates - low, high - rates], fmt="none", ecolor="k", capsize=4)
    ax.set_xticks(x, summary["controller"].tolist(), rotation=20, ha="right")
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate (95 % Wilson interval)")
    return ax


def plot_distribution(frame: Any, column: str, ax: Axes, *, only_converged: bool = False) -> Axes:
    """Box plot of ``frame[column]`` per controller (converged runs only, if asked).

    Parameters
    ----------
    frame : pandas.DataFrame
        A sweep or comparison table.
    column : str
        The column drawn.
    ax : matplotlib.axes.Axes
        Where to draw.
    only_converged : bool, optional
        Keep the converged runs only.

    Returns
    -------
    matplotlib.axes.Axes
        ``ax``.
    """
    if column not in frame.columns:
        raise ConfigurationError(f"column = {column!r}: not in the table ({', '.join(frame.columns)})")
    names = _controllers(frame)
    data = []
    for name in names:
        rows = frame[frame["controller"] == name]
        if only_converged:
            rows = rows[rows["converged"].astype(bool)]
        values = rows[column].to_numpy(float)
        data.append(values[np.isfinite(values)])
    if data:
        ax.boxplot(data, tick_labels=names)
    ax.tick_params(axis="x", labelrotation=20)
    ax.set_ylabel(column)
    return ax


def plot_step_time_cdf(frame: Any, ax: Axes, column: str = "compute_median_ms") -> Axes:
    """Empirical CDF of a step-time column (ms) per controller, on a log time axis.

    Parameters
    ----------
    frame : pandas.DataFrame
        A sweep or comparison table.
    ax : matplotlib.axes.Axes
        Where to draw.
    column : str, optional
        The step-time column (ms).

    Returns
    -------
    matplotlib.axes.Axes
        ``ax``.
    """
    for i, name in enumerate(_controllers(frame)):
        values = np.sort(frame.loc[frame["controller"] == name, column].to_numpy(float))
        values = values[values > 0]
        if values.size:
            ax.step(values, np.arange(1, values.size + 1) / values.size, where="post", color=f"C{i}", label=name)
    ax.set_xscale("log")
    ax.set_xlabel(f"{column} [ms]")
    ax.set_ylabel("fraction of runs")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize="small")
    return ax


def plot_stability_along_run(result: RunStability, axes: tuple[Axes, Axes]) -> tuple[Axes, Axes]:
    """The smallest eigenvalue of the symmetric product (left axis) and ``cond(L_hat)`` (right
    axis, log) against time; local minima as red crosses.

    Parameters
    ----------
    result : RunStability
        The indicators of a run.
    axes : tuple of matplotlib.axes.Axes
        The left and right axes.

    Returns
    -------
    tuple of matplotlib.axes.Axes
        ``axes``.
    """
    eig_ax, cond_ax = axes
    eig_ax.plot(result.time, result.min_eigenvalue, color="C0")
    eig_ax.axhline(0.0, color="k", lw=0.8, ls=":")
    eig_ax.set_ylabel(f"min eig sym({result.product})")
    eig_ax.set_xlabel("t [s]")
    if result.local_minimum.any():
        eig_ax.plot(result.time[result.local_minimum], result.min_eigenvalue[result.local_minimum], "rx",
                    label="local minimum")
        eig_ax.legend(fontsize="small")
    cond_ax.semilogy(result.time, result.condition, color="C1")
    cond_ax.set_ylabel("cond(L_hat)")
    cond_ax.set_xlabel("t [s]")
    return eig_ax, cond_ax


def plot_spectral_radius(gains_dt: np.ndarray, radius: np.ndarray, ax: Axes, *, bound: float | None = None,
                         label: str | None = None) -> Axes:
    r"""Largest pole modulus against :math:`\lambda\Delta t`; the unit circle dotted, the largest
    stable :math:`\lambda\Delta t` (if given) dashed.

    Parameters
    ----------
    gains_dt : numpy.ndarray
        Values of :math:`\lambda\Delta t`.
    radius : numpy.ndarray
        The spectral radius at each.
    ax : matplotlib.axes.Axes
        Where to draw.
    bound : float, optional
        The largest stable :math:`\lambda\Delta t`.
    label : str, optional
        Legend label.

    Returns
    -------
    matplotlib.axes.Axes
        ``ax``.
    """
    ax.plot(gains_dt, radius, label=label)
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    if bound is not None and bound > 0:
        ax.axvline(bound, color="C3", ls="--", lw=1.0)
    ax.set_xlabel("lambda * dt")
    ax.set_ylabel("largest |pole|")
    if label:
        ax.legend(fontsize="small")
    return ax


def campaign_figures(frame: Any) -> dict[str, Figure]:
    """The figures of a sweep or comparison table: ``"success"`` (rates with Wilson intervals),
    ``"distributions"`` (convergence time of the converged runs, path length, worst border
    margin) and ``"step_time_cdf"``.

    Parameters
    ----------
    frame : pandas.DataFrame
        A sweep or comparison table.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        The figures by name.
    """
    success = Figure(figsize=(6.0, 4.5), layout="constrained")
    plot_success_rates(summarize(frame), success.add_subplot()).set_title("success rate")
    distributions = Figure(figsize=(13.0, 4.5), layout="constrained")
    axes = distributions.subplots(1, 3)
    plot_distribution(frame, "time_to_converge", axes[0], only_converged=True)
    plot_distribution(frame, "path_length", axes[1])
    plot_distribution(frame, "min_border_px", axes[2])
    cdf = Figure(figsize=(6.0, 4.5), layout="constrained")
    plot_step_time_cdf(frame, cdf.add_subplot()).set_title("median step time per run")
    return {"success": success, "distributions": distributions, "step_time_cdf": cdf}
