r"""Summaries of a sweep's table, one row per arm (controller).

The success rate :math:`\hat p = k/n` comes with the Wilson score interval (Wilson 1927), which
keeps its coverage near 0 and 1 where the normal approximation does not:

.. math:: \frac{\hat p + \frac{z^2}{2n}}{1 + \frac{z^2}{n}} \pm
   \frac{z}{1 + \frac{z^2}{n}} \sqrt{\frac{\hat p (1 - \hat p)}{n} + \frac{z^2}{4 n^2}} ,

with :math:`z` the standard normal quantile of the confidence level. Convergence times are those
of the converged runs; path lengths those of every run; the worst border margin is the smallest
distance (px) of any feature to the image border over all runs (negative: it left the image). The
step-time percentiles are over runs: the median of the per-run median step times, the 95th
percentile of the per-run 95th percentiles.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.stats import norm

from ..validation import check_integer, check_number

__all__ = ["wilson_interval", "summarize"]


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (module docstring).

    Parameters
    ----------
    successes : int
        Number of successes.
    trials : int
        Number of trials.
    confidence : float, optional
        Confidence level.

    Returns
    -------
    low, high : float
        The interval.
    """
    check_integer("trials", trials, minimum=1)
    check_integer("successes", successes, minimum=0, maximum=trials)
    check_number("confidence", confidence, minimum=0.0, maximum=1.0)
    z = float(norm.ppf(0.5 + confidence / 2))
    p, n = successes / trials, trials
    denominator = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def _quantile(values: np.ndarray, q: float) -> float:
    return float(np.quantile(values, q)) if values.size else math.nan


def summarize(frame: Any, confidence: float = 0.95) -> Any:
    """One row per controller of a sweep table (:func:`~mpcvs.analysis.sweep.run_sweep`) or a
    comparison (:func:`~mpcvs.analysis.campaign.compare`), in the order the controllers appear.

    Parameters
    ----------
    frame : pandas.DataFrame
        A sweep or comparison table.
    confidence : float, optional
        Confidence level of the Wilson intervals.

    Returns
    -------
    pandas.DataFrame
        ``controller, runs, successes, success_rate, success_low, success_high, converged_rate,
        t_conv_p10, t_conv_median, t_conv_p90, path_median, path_p90, worst_border_px,
        final_error_median, step_median_ms, step_p95_ms, step_worst_p95_ms`` (the largest per-run 95th percentile) and the count of each
        outcome (``outcome_<name>``).
    """
    import pandas as pd

    rows = []
    for controller, group in frame.groupby("controller", sort=False):
        n, k = len(group), int(group["success"].sum())
        low, high = wilson_interval(k, n, confidence)
        t_conv = group.loc[group["converged"].astype(bool), "time_to_converge"].to_numpy(float)
        path = group["path_length"].to_numpy(float)
        row = {"controller": controller, "runs": n, "successes": k, "success_rate": k / n,
               "success_low": low, "success_high": high, "converged_rate": float(group["converged"].mean()),
               "t_conv_p10": _quantile(t_conv, 0.1), "t_conv_median": _quantile(t_conv, 0.5),
               "t_conv_p90": _quantile(t_conv, 0.9), "path_median": _quantile(path, 0.5),
               "path_p90": _quantile(path, 0.9), "worst_border_px": float(group["min_border_px"].min()),
               "final_error_median": _quantile(group["final_pixel_error"].to_numpy(float), 0.5),
               "step_median_ms": _quantile(group["compute_median_ms"].to_numpy(float), 0.5),
               "step_p95_ms": _quantile(group["compute_p95_ms"].to_numpy(float), 0.95),
               "step_worst_p95_ms": float(group["compute_p95_ms"].max())}
        for outcome, count in group["outcome"].value_counts().sort_index().items():
            row[f"outcome_{outcome}"] = int(count)
        rows.append(row)
    out = pd.DataFrame(rows)
    outcome_columns = sorted(c for c in out.columns if c.startswith("outcome_"))
    out[outcome_columns] = out[outcome_columns].fillna(0).astype(int)
    return out
