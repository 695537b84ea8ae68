"""The ``mpcvs compare`` and ``mpcvs sweep`` commands (registered by :mod:`mpcvs.cli`).

``mpcvs compare SCENARIO... [-c SPEC]... [--gain RATE]`` runs every controller (at one rate, as ``run``) on every scenario and writes
``compare.md`` and ``compare.csv`` (one row per pair, with ``success``: converged, no
image-border violation, no point behind the camera, no limit violated).

``mpcvs sweep SCENARIO [-c SPEC]... --samples N`` draws N initial poses and noise seeds from a
declared distribution (``--distribution FILE.toml`` with a ``[distribution]`` table, fields
overridden by ``--translation``, ``--rotation-deg``, ``--pixel-std`` ...), runs every controller on
each over the machine's cores (or a Dask cluster with ``--scheduler``), appends the rows to
``--out`` (CSV) as they finish and resumes it when run again, then writes the per-controller
summary beside it (``<out>-summary.md`` and ``.csv``) and the campaign figures
(``<out>-figures/*.png``). Every check (the options, the distribution, each controller run on the
scenario, an existing results file) comes before the results file is made, and one sweep at a
time may use a results file (:mod:`mpcvs.analysis.sweep`); a refused sweep is one
``mpcvs: error: ...`` line with status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from .errors import ConfigurationError
from .registry import COMPARISON_GAIN, make_comparison

__all__ = ["add_campaign_commands"]


def _three(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not three comma-separated numbers") from None
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} is not three comma-separated numbers")
    return values  # type: ignore[return-value]


def _check_scenario_controllers(scenarios: Any, gain: float) -> None:
    """Build the controllers each scenario file lists, so that a bad one is an error naming the
    file's ``controllers`` field and the spec, as ``mpcvs run`` reports it
    (:func:`mpcvs.registry.make_comparison`), before anything is run or written."""
    for scenario in scenarios:
        make_comparison(scenario.controllers, gain, field="controllers", source=scenario.source)


def _compare_command(args: argparse.Namespace) -> int:
    from .analysis.campaign import MARKDOWN_COLUMNS, compare, markdown_table, write_comparison
    from .cli_common import _check_output_folder, _load, _rate_line, find_scenario

    scenarios = [_load(find_scenario(spec)) for spec in args.scenario]
    if not args.controller:
        _check_scenario_controllers(scenarios, args.gain)
    specs = args.controller or list(dict.fromkeys(c for s in scenarios for c in s.controllers))
    out = Path(args.out)
    _check_output_folder(out)
    frame = compare(scenarios, specs, duration=args.duration, gain=args.gain)
    md, csv = write_comparison(frame, out)
    print(_rate_line(args.gain, frame.attrs["own_rate"]))
    print(markdown_table(frame, [c for c in MARKDOWN_COLUMNS if c in frame.columns]))
    print(f"{int(frame['success'].sum())} of {len(frame)} runs succeeded; wrote {md} and {csv}")
    return 0


def _distribution(args: argparse.Namespace) -> Any:
    from .analysis.distribution import SweepDistribution, load_distribution

    base = load_distribution(args.distribution) if args.distribution else SweepDistribution()
    changes = {name: getattr(args, name) for name in ("translation", "rotation_deg", "law", "pixel_std",
                                                     "depth_error", "focal_error", "principal_point_error",
                                                     "visible_margin_px") if getattr(args, name) is not None}
    return dataclasses.replace(base, **changes)


def _sweep_command(args: argparse.Namespace) -> int:
    from .analysis.campaign import markdown_table, write_comparison
    from .analysis.summary import summarize
    from .analysis.sweep import Sweep, run_sweep
    from .cli_common import _load, find_scenario

    scenario = _load(find_scenario(args.scenario))
    if not args.controller:
        _check_scenario_controllers([scenario], COMPARISON_GAIN)
    sweep = Sweep(scenario, tuple(args.controller or scenario.controllers), _distribution(args),
                  samples=args.samples, seed=args.seed, duration=args.duration)
    out = Path(args.out) if args.out else Path("sweeps") / f"{scenario.name}.csv"
    if out.suffix != ".csv":
        raise ConfigurationError(f"--out {str(out)!r}: the results file must end in .csv")
    frame = run_sweep(sweep, out, workers=args.workers, scheduler=args.scheduler, chunk_size=args.chunk_size,
                      resume=not args.no_resume)
    summary = summarize(frame)
    md, csv = write_comparison(summary, out.parent, stem=f"{out.stem}-summary")
    print(markdown_table(summary))
    print(f"{len(frame)} runs in {out}; summary in {md} and {csv}")
    if not args.no_figures:
        from .analysis.campaign_plots import campaign_figures
        from .analysis.figures import save_figures

        pngs = save_figures(campaign_figures(frame), out.parent / f"{out.stem}-figures")
        print("figures: " + ", ".join(str(p) for p in pngs.values()))
    return 0


def add_campaign_commands(commands: Any, positive_seconds: Any, positive_rate: Any) -> None:
    """Add ``compare`` and ``sweep`` to the ``mpcvs`` sub-command parser.

    Parameters
    ----------
    commands : argparse._SubParsersAction
        The sub-command parser of ``mpcvs``.
    positive_seconds : callable
        The argument type of a duration (s, > 0).
    positive_rate : callable
        The argument type of a rate (1/s, > 0).
    """
    cmp = commands.add_parser("compare", help="run controllers x scenarios and write one metrics table (md, csv)")
    cmp.add_argument("scenario", metavar="SCENARIO", nargs="+", help="scenario files or names")
    cmp.add_argument("--controller", "-c", metavar="SPEC", action="append",
                     help="controller spec (repeat; default: every controller the scenarios list)")
    cmp.add_argument("--out", "-o", metavar="DIR", default="compare", help="output folder (default: ./compare/)")
    cmp.add_argument("--duration", metavar="S", type=positive_seconds, help="time limit (s) of every run")
    cmp.add_argument("--gain", metavar="RATE", type=positive_rate, default=COMPARISON_GAIN,
                     help=f"the rate (1/s) of every controller whose spec sets no gain (default {COMPARISON_GAIN:g})")
    cmp.set_defaults(handler=_compare_command)

    sw = commands.add_parser("sweep", help="Monte Carlo sweep of controllers over random initial poses and noise")
    sw.add_argument("scenario", metavar="SCENARIO", help="a .toml file or a scenario name")
    sw.add_argument("--controller", "-c", metavar="SPEC", action="append",
                    help="controller spec (repeat; default: the scenario's controllers)")
    sw.add_argument("--samples", "-n", type=int, default=100, help="number of samples (default 100)")
    sw.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    sw.add_argument("--distribution", "-d", metavar="FILE", help="TOML file with a [distribution] table")
    sw.add_argument("--translation", type=_three, metavar="DX,DY,DZ", help="initial translation spread (m)")
    sw.add_argument("--rotation-deg", dest="rotation_deg", type=_three, metavar="RX,RY,RZ",
                    help="initial roll, pitch, yaw spread (degrees)")
    sw.add_argument("--law", choices=("uniform", "normal"), help="spread as half-widths or standard deviations")
    for flag, what in (("pixel-std", "pixel noise (px)"), ("depth-error", "relative depth error"),
                       ("focal-error", "relative focal-length error"),
                       ("principal-point-error", "principal-point error (px)"),
                       ("visible-margin-px", "initial features at least this far inside the image (px)")):
        sw.add_argument(f"--{flag}", dest=flag.replace("-", "_"), type=float, metavar="X", help=what)
    sw.add_argument("--out", "-o", metavar="FILE.csv", help="results file (default: ./sweeps/<scenario>.csv)")
    sw.add_argument("--workers", "-j", type=int, help="local processes (default: one per core)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address, e.g. tcp://host:8786")
    sw.add_argument("--chunk-size", dest="chunk_size", type=int, help="samples per task")
    sw.add_argument("--duration", metavar="S", type=positive_seconds, help="time limit (s) of every run")
    sw.add_argument("--no-resume", action="store_true", help="refuse an existing results file instead of resuming")
    sw.add_argument("--no-figures", action="store_true", help="do not write the campaign figures (PNG)")
    sw.set_defaults(handler=_sweep_command)
