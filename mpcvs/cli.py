"""The ``mpcvs`` command: run a scenario, run the demo comparison, list what is available.

::

    mpcvs run SCENARIO [--controller SPEC ...] [--out DIR] [--duration S] [--gain RATE] [--no-figures]
    mpcvs demo [--out DIR] [--gain RATE]
    mpcvs list

``SCENARIO`` is a ``.toml`` file or the name of one in ``./problems/`` or in the repository's
``problems/`` folder. A controller ``SPEC`` is a registry spec (:mod:`mpcvs.registry`), e.g.
``ibvs-mean:gain=0.8``; by default the scenario's ``controllers`` are compared, every one at the
same rate ``--gain`` (0.5/s) unless its spec sets a gain or it has none (the output names those:
:func:`mpcvs.registry.make_comparison`). ``run`` prints the
metrics table and writes, under ``--out`` (default ``./runs/<scenario>/``), every run
(``<controller>.npz`` and ``.json``), ``metrics.json``, ``metrics.txt`` and the PNG figures of
:func:`mpcvs.analysis.comparison_figures`, each file atomically. ``list`` prints the scenarios and,
by name with a one-line description, what a scenario or a spec may name: the controllers, feature
sets, depth and pose estimators and rigs (:mod:`mpcvs.names`).

Bad input (an unknown scenario or controller, a scenario field at fault, a file that cannot be
read or written) is reported on stderr as one line ``mpcvs: error: ...`` with exit status 2; every
controller spec is built and the output folder checked before anything is simulated. Each run is
saved as soon as it finishes. A controller that fails during its run's set-up stops the comparison
with one error line saying how many runs were saved (status 2, or 1 for an unexpected exception);
Ctrl-C stops it with ``mpcvs: interrupted: 2 of 5 runs saved under DIR`` and status 130; a
second Ctrl-C while it stops ends the process at once, also with status 130 (every file is
written atomically: it is whole or absent). A run that does not converge is a result, not an
error: the status is 0.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import sys
import threading
from pathlib import Path
from typing import Iterable, Sequence

from tqdm import tqdm

from .errors import MpcvsError, ScenarioError
from .estimation.lookup import DEPTH_ESTIMATORS, POSE_ESTIMATORS
from .features.base import FEATURES
from .registry import COMPARISON_GAIN, CONTROLLERS, make_comparison
from .rigs import RIGS
from .sim import Run, Scenario, metrics_table, simulate
from .sim.metrics import compute_metrics
from .sim.run import jsonable, write_atomic
from .world.video import FrameVideo
from .cli_common import REPOSITORY_PROBLEMS, _check_output_folder, _load, _rate_line, find_scenario, scenario_folders

__all__ = ["main", "DEMO_SCENARIOS", "REPOSITORY_PROBLEMS", "find_scenario", "scenario_folders"]

#: The scenarios ``mpcvs demo`` compares, each with its default controllers.
DEMO_SCENARIOS: tuple[str, ...] = ("pbvs-large-motion", "tight-margin-large-motion", "conundrum-pi-retreat")

#: The ``problems/`` folder of the repository this package was installed from (editable install).

#: Default output folders of ``run`` (one subfolder per scenario) and ``demo``.
RUNS_FOLDER = Path("runs")
DEMO_FOLDER = Path("mpcvs-demo")






def _file_stem(name: str) -> str:
    """``name`` made safe as a file name (a controller spec holds ``:``, ``=`` and ``,``)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "run"


def _unique_stems(names: Iterable[str]) -> list[str]:
    """One file stem per name; repeated stems get ``-2``, ``-3`` ..."""
    stems: list[str] = []
    for name in names:
        stem, k = _file_stem(name), 2
        while stem in stems:
            stem, k = f"{_file_stem(name)}-{k}", k + 1
        stems.append(stem)
    return stems


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _first_sentence(text: str) -> str:
    flat = " ".join(text.split())
    match = re.match(r"(.+?[.!?])(?:\s|$)", flat)
    return match.group(1) if match else flat


class _Stopped(Exception):
    """The runs of a comparison stopped early; ``status`` is the exit status, ``message`` the line."""

    def __init__(self, status: int, kind: str, message: str):
        super().__init__(message)
        self.status, self.kind, self.message = status, kind, message




def _write_summary(scenario: Scenario, runs: Sequence[Run], stems: Sequence[str], out: Path) -> str:
    """Write ``metrics.json`` and ``metrics.txt`` for the runs so far; returns the table."""
    table = metrics_table(runs)
    document = {"scenario": scenario.name, "source": scenario.source,
                "runs": [{"file": stem, **compute_metrics(run).as_dict()} for run, stem in zip(runs, stems)]}
    text = json.dumps(jsonable(document), indent=2, allow_nan=False)
    write_atomic(out / "metrics.json", lambda f: f.write(text + "\n"), mode="w")
    write_atomic(out / "metrics.txt", lambda f: f.write(table + "\n"), mode="w")
    return table


def _write_figures(runs: Sequence[Run], out: Path) -> list[Path]:
    from .analysis import comparison_figures, save_figures

    return list(save_figures(comparison_figures(runs), out).values())


def _compare(scenario: Scenario, specs: Sequence[str], out: Path, *, duration: float | None = None,
             figures: bool = True, gain: float = COMPARISON_GAIN, video: bool = False,
             field: str | None = None) -> None:
    """Simulate the controllers on the scenario, saving each run as soon as it finishes.

    Every controller is built first and the output folder checked, so a bad spec or an
    unwritable folder fails before anything is simulated. Each finished run is saved at once
    (``<stem>.npz``/``.json``, with ``metrics.json`` and ``metrics.txt`` updated); the figures are
    drawn from the finished runs when the loop ends, also when it stops early. A controller that
    fails (at set-up, say) or Ctrl-C stops the loop with :class:`_Stopped`, the finished runs saved.
    With ``video``, each run's camera frames are written to ``<stem>.avi`` (atomically). Specs
    read from the scenario give ``field="controllers"``: a bad one is an error naming that field.
    """
    if video and scenario.sensor.kind != "image":
        raise ScenarioError("sensor.kind", scenario.sensor.kind, "--video needs rendered frames (kind = 'image')",
                            scenario.source)
    # errors name the spec (and the scenario field it came from); one rate for all
    controllers, own_rate = make_comparison(specs, gain, field=field, source=scenario.source)
    _check_output_folder(out)
    stems = _unique_stems(c.name for c in controllers)
    runs: list[Run] = []
    table = ""
    stopped: _Stopped | None = None
    progress = tqdm(list(zip(controllers, stems)), desc=scenario.name, unit="run", file=sys.stderr,
                    leave=False, disable=not sys.stderr.isatty())
    try:
        for controller, stem in progress:
            progress.set_postfix_str(controller.name)
            try:
                if video:
                    fps = scenario.sensor.timing.frame_rate or 1.0 / scenario.simulation.dt
                    size = (scenario.camera.width, scenario.camera.height)
                    with FrameVideo(out / f"{stem}.avi", fps, size) as frames:
                        run = simulate(scenario, controller, duration=duration, video=frames)
                else:
                    run = simulate(scenario, controller, duration=duration)
            except MpcvsError as exc:
                stopped = _Stopped(2, "error", f"controller {controller.name!r}: {exc}")
                break
            except Exception as exc:  # a controller bug: report it, keep what finished
                stopped = _Stopped(1, "error", f"controller {controller.name!r} failed: {type(exc).__name__}: {exc}")
                break
            run.save(out / stem)
            runs.append(run)
            table = _write_summary(scenario, runs, stems, out)
    except KeyboardInterrupt:
        stopped = _Stopped(130, "interrupted", "")
    finally:
        progress.close()
    pngs: list[Path] = []
    if figures and runs:
        try:
            pngs = _write_figures(runs, out)
        except KeyboardInterrupt:  # a second Ctrl-C: no figures (each file is whole or absent)
            stopped = stopped or _Stopped(130, "interrupted", "")
    if stopped is not None:
        saved = f"{len(runs)} of {_count(len(controllers), 'run')} saved under {out}"
        stopped.message = f"{stopped.message} ({saved})" if stopped.message else saved
        raise stopped
    print(f"{scenario.name}: {_count(len(runs), 'controller')}, {_rate_line(gain, own_rate)}")
    print(table)
    print(f"wrote {_count(len(runs), 'run')}, metrics.json and metrics.txt to {out}")
    if pngs:
        print("figures: " + ", ".join(str(p) for p in pngs))




def _run_command(args: argparse.Namespace) -> int:
    scenario = _load(find_scenario(args.scenario))
    out = Path(args.out) if args.out is not None else RUNS_FOLDER / _file_stem(scenario.name)
    _compare(scenario, args.controller or scenario.controllers, out, duration=args.duration,
             figures=not args.no_figures, gain=args.gain, video=args.video,
             field=None if args.controller else "controllers")
    return 0


def _demo_command(args: argparse.Namespace) -> int:
    out = Path(args.out) if args.out is not None else DEMO_FOLDER
    folders = [REPOSITORY_PROBLEMS, *(f for f in scenario_folders() if f.resolve() != REPOSITORY_PROBLEMS)]
    for k, name in enumerate(DEMO_SCENARIOS):
        if k:
            print()
        scenario = _load(find_scenario(name, folders))
        _compare(scenario, scenario.controllers, out / _file_stem(scenario.name), gain=args.gain,
                 field="controllers")
    print(f"\ndemo results and figures under {out}")
    return 0


def _scenario_files() -> list[Path]:
    """Every ``*.toml`` of the scenario folders; a name found twice is the one ``run`` picks."""
    files: dict[str, Path] = {}
    for folder in scenario_folders():
        for path in sorted(folder.glob("*.toml")):
            files.setdefault(path.stem, path)
    return [files[name] for name in sorted(files)]


#: What ``mpcvs list`` prints after the scenarios: the registries of :mod:`mpcvs.names`.
LOOKUPS = (("controllers", CONTROLLERS), ("feature sets ([task] features)", FEATURES),
           ("depth estimators ([estimation] depth)", DEPTH_ESTIMATORS),
           ("pose estimators ([estimation] pose)", POSE_ESTIMATORS), ("rigs ([rig] kind)", RIGS))


def _list_command(args: argparse.Namespace) -> int:
    if args.cache:
        from .compiled import cache_report

        print("\n".join(cache_report()))
        return 0
    files = _scenario_files()
    width = max([len(p.stem) for p in files] + [len(n) for _, r in LOOKUPS for n in r] + [10])
    print("scenarios (" + ", ".join(str(f) for f in scenario_folders()) + "):")
    for path in files:
        try:
            summary = _first_sentence(_load(path).description)
        except MpcvsError as exc:
            summary = f"(invalid: {' '.join(str(exc).split())})"
        except Exception as exc:  # a file the loader trips on must not hide the others
            summary = f"(invalid: {type(exc).__name__}: {' '.join(str(exc).split())})"
        print(f"  {path.stem:<{width}}  {summary}")
    for title, registry in LOOKUPS:
        print(f"{title} (or 'package.module:Name'):")
        for name, entry in registry.items():
            print(f"  {name:<{width}}  {entry.description}")
    return 0


def _positive_number(text: str, unit: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number of {unit} > 0")
    return value


def _positive_seconds(text: str) -> float:
    return _positive_number(text, "seconds")


def _positive_rate(text: str) -> float:
    return _positive_number(text, "1/s")


GAIN_HELP = (f"the rate (1/s) of every controller whose spec sets no gain (default {COMPARISON_GAIN:g}, "
             "the classical laws' default); controllers without a gain keep their own rate, and the "
             "output says which")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mpcvs", description="Constrained visual servo control: "
                                     "simulate and compare controllers on scenario files.")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    run = commands.add_parser("run", help="simulate controllers on a scenario and save the results")
    run.add_argument("scenario", metavar="SCENARIO", help="a .toml file or a scenario name (see `mpcvs list`)")
    run.add_argument("--controller", "-c", metavar="SPEC", action="append",
                     help="controller spec, e.g. ibvs-mean:gain=0.8 (repeat to compare several; "
                          "default: the scenario's controllers)")
    run.add_argument("--out", "-o", metavar="DIR", help="output folder (default: ./runs/<scenario>/)")
    run.add_argument("--duration", metavar="S", type=_positive_seconds, help="time limit (s) of every run")
    run.add_argument("--gain", metavar="RATE", type=_positive_rate, default=COMPARISON_GAIN, help=GAIN_HELP)
    run.add_argument("--no-figures", action="store_true", help="do not write the PNG figures")
    run.add_argument("--video", action="store_true",
                     help="write each run's camera frames as <controller>.avi "
                          "(a scenario with [sensor] kind = 'image')")
    run.set_defaults(handler=_run_command)

    demo = commands.add_parser("demo", help="run the default comparison: " + ", ".join(DEMO_SCENARIOS))
    demo.add_argument("--out", "-o", metavar="DIR", help=f"output folder (default: ./{DEMO_FOLDER}/)")
    demo.add_argument("--gain", metavar="RATE", type=_positive_rate, default=COMPARISON_GAIN, help=GAIN_HELP)
    demo.set_defaults(handler=_demo_command)

    listing = commands.add_parser("list", help="list the scenarios, controllers, feature sets, estimators and rigs")
    listing.add_argument("--cache", action="store_true",
                         help="print the compiled-function cache: its folder, its key and its entries")
    listing.set_defaults(handler=_list_command)

    from .cli_campaigns import add_campaign_commands

    add_campaign_commands(commands, _positive_seconds, _positive_rate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``mpcvs`` command with ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after the program name.

    Returns
    -------
    int
        0 on success, 2 on bad input (reported on stderr as ``mpcvs: error: ...``), 1 when a
        controller failed unexpectedly, 130 when interrupted (Ctrl-C).
    """
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0), or a usage error argparse has already reported (2)
        return int(exc.code or 0)
    with _second_interrupt_exits(parser.prog):
        return _handle(parser, args)


class _second_interrupt_exits:
    """While the command runs, the first Ctrl-C raises KeyboardInterrupt (the command stops and
    reports); a second one, while it stops, exits at once with status 130 (module docstring)."""

    def __init__(self, prog: str):
        self.prog = prog
        self.previous: object = None
        self.interrupted = False

    def _handler(self, signum: int, frame: object) -> None:
        if self.interrupted:
            os.write(2, f"{self.prog}: interrupted\n".encode())
            os._exit(130)
        self.interrupted = True
        raise KeyboardInterrupt

    def __enter__(self) -> "_second_interrupt_exits":
        if threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            self.previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.previous is None:
            return
        # after a real Ctrl-C the process is on its way out with status 130: a second one while
        # Python shuts down (which puts Python's own handlers back to the default, death by
        # SIGINT) must not change that, so SIGINT is ignored from here on
        signal.signal(signal.SIGINT, signal.SIG_IGN if self.interrupted else self.previous)


def _handle(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """Run the sub-command of ``args``: its status, or the error line and status of what stopped it."""
    try:
        return int(args.handler(args))
    except _Stopped as stop:
        print(f"{parser.prog}: {stop.kind}: {' '.join(stop.message.split())}", file=sys.stderr)
        return stop.status
    except (MpcvsError, OSError) as exc:
        message = " ".join(str(exc).split())
        print(f"{parser.prog}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        return 130
