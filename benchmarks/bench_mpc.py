"""Medians of the predictive controllers' step in closed loop: solver time and whole step.

Run: ``python benchmarks/bench_mpc.py`` (every section) or ``python benchmarks/bench_mpc.py --quick``
(only the first table). Targets on a 2-core machine: QP-MPC <= 0.3 ms per step with the fastest back
end and <= 0.6 ms with the persistent OSQP workspace; NMPC real-time iteration <= 0.7 ms; NMPC to
convergence <= 2.5 ms with Fatrop and <= 6 ms with IPOPT (warm-started).

Setting: a 0.2 m square target (or 8 or 16 points on its circumscribed circle) seen from a general
pose (translated on the three axes, turned 10, -10 and 50 degrees), to be brought centred and
fronto-parallel 0.5 m away; dt = 0.05 s; every constraint: image margin 20 px, depth, twist bounds
(0.5 m/s, 0.5 rad/s), rate bounds (0.1 m/s, 0.2 rad/s per period) and a workspace box of +-1 m.
Each configuration is one closed-loop run of :func:`mpcvs.simulate` (until every feature is within
0.5 px of its goal, at most 15 s), repeated ``--repeat`` times; the medians are over the steps of
the runs, without the first step of each (set-up and warm-up) and its last row (no step):
``run.solve_time`` is the solver's own time, ``run.compute_time`` the whole ``controller.step``.

Sections: ``main`` (N = 10, 4 points: every QP back end, the desired-L QP-MPC, NMPC with IPOPT
and Fatrop, with generated code, and the real-time iteration ``nmpc-rti``: one condensed
Gauss-Newton QP of the global model per step, ``QpMpc(model="global")``, by daqp and by OSQP;
``nmpc-sqp``: the same QP iterated to convergence, at most 10 per step), ``horizon`` (N = 5, 10,
20, 40) and ``points`` (4, 8, 16, 32 points) for QP-MPC (OSQP, daqp), NMPC (Fatrop, IPOPT), the
real-time iteration and the SQP, each on the condensed and on the stage-structured QP
(``transcription="structured"``, :mod:`mpcvs.mpc.structured_qp`), with the solver's share of the
step. Each
configuration runs in its own process with a time limit on its set-up and on its run: the first
set-up of a problem structure generates and compiles C code into the cache folder
(:func:`mpcvs.compiled.cache_dir`; later set-ups reuse it), which takes minutes for the largest
structures (and the symbolic set-up of a large condensed QP still takes about 30 s at N = 40 with
the cache); a configuration over a limit is reported and skipped.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from typing import Any

import numpy as np

DT = 0.05
DURATION = 15.0
HORIZONS = (5, 10, 20, 40)
POINT_COUNTS = (4, 8, 16, 32)

#: Targets of the whole step (ms), by configuration family.
TARGETS = {"qp-fastest": 0.3, "qp-osqp": 0.6, "rti": 0.7, "fatrop": 2.5, "ipopt": 6.0}


# ----------------------------------------------------------------------------- the problem

def circle_target(n: int) -> np.ndarray:
    """``n`` points on the circle circumscribing the 0.2 m square, the first at its corner
    (-0.1, -0.1): for n = 4 this is :func:`mpcvs.square_target` (0.2), in its order."""
    angles = np.radians(225.0) + 2 * np.pi * np.arange(n) / n
    radius = 0.1 * np.sqrt(2.0)
    return np.column_stack([radius * np.cos(angles), radius * np.sin(angles), np.zeros(n)])


def scenario(n_points: int, duration: float = DURATION):
    import mpcvs

    camera = mpcvs.PinholeCamera.from_physical(0.008, (102400, 102400), (512, 512), 1024, 1024)
    constraints = mpcvs.Constraints(margin_px=20, max_linear=0.5, max_angular=0.5, max_linear_change=0.1,
                                    max_angular_change=0.2, workspace_lower=(-1, -1, -1),
                                    workspace_upper=(1, 1, 1))
    return mpcvs.Scenario(
        name=f"bench-mpc-{n_points}", camera=camera, target_points=circle_target(n_points),
        initial_pose=mpcvs.pose([0.08, -0.06, 0.8], rpy_deg=[10, -10, 50]),
        desired_pose=mpcvs.pose([0.0, 0.0, 0.5]),
        simulation=mpcvs.SimulationSettings(dt=DT, duration=duration), constraints=constraints)


def config(label: str, family: str, cls: str, horizon: int = 10, points: int = 4, **kwargs: Any) -> dict[str, Any]:
    return {"label": label, "family": family, "class": cls, "horizon": horizon, "points": points, "kwargs": kwargs}


def main_configs(codegen: bool) -> list[dict[str, Any]]:
    from mpcvs.mpc import qp_backends

    tag = " (codegen)" if codegen else ""
    rows = [config("qp-mpc osqp (persistent)", "qp-osqp", "QpMpc", solver="osqp")]
    rows += [config(f"qp-mpc {name}", "qp-solvers", "QpMpc", solver=name) for name in qp_backends() if name != "osqp"]
    rows.append(config("qp-mpc-desired osqp", "qp-desired", "QpMpc", interaction="desired"))
    for solver in ("ipopt", "fatrop"):
        rows.append(config(f"nmpc-{solver}{tag}", solver, "Nmpc", solver=solver, codegen=codegen))
    # the real-time iteration: one condensed Gauss-Newton QP of the global model per step (the
    # registry's nmpc-rti is the daqp one), and the same iterated to convergence (nmpc-sqp)
    rows.append(config("nmpc-rti (condensed, daqp)", "rti", "QpMpc", model="global", solver="daqp"))
    rows.append(config("nmpc-rti (condensed, osqp)", "rti", "QpMpc", model="global"))
    rows.append(config("nmpc-sqp (condensed, daqp)", "sqp", "QpMpc", model="global", solver="daqp", iterations=10))
    return rows


def scaling_configs(codegen: bool, horizon: int = 10, points: int = 4) -> list[dict[str, Any]]:
    tag = " (codegen)" if codegen else ""
    return [config("qp-mpc osqp (persistent)", "qp-osqp", "QpMpc", horizon, points, solver="osqp"),
            config("qp-mpc daqp", "qp-solvers", "QpMpc", horizon, points, solver="daqp"),
            config(f"nmpc-fatrop{tag}", "fatrop", "Nmpc", horizon, points, solver="fatrop", codegen=codegen),
            config(f"nmpc-ipopt{tag}", "ipopt", "Nmpc", horizon, points, solver="ipopt", codegen=codegen),
            config("nmpc-rti (condensed, daqp)", "rti", "QpMpc", horizon, points, model="global", solver="daqp"),
            config("nmpc-rti (structured, daqp)", "rti", "QpMpc", horizon, points, model="global", solver="daqp",
                   transcription="structured"),
            config("nmpc-sqp (condensed, daqp)", "sqp", "QpMpc", horizon, points, model="global", solver="daqp",
                   iterations=10),
            config("nmpc-sqp (structured, daqp)", "sqp", "QpMpc", horizon, points, model="global", solver="daqp",
                   iterations=10, transcription="structured")]


# ----------------------------------------------------------------------------- one configuration

def worker(cfg: dict[str, Any], repeat: int, duration: float) -> None:
    """Set up and run one configuration; report on stdout (``READY <s>``, then ``RESULT <json>``)."""
    import mpcvs

    cls = {"QpMpc": mpcvs.QpMpc, "Nmpc": mpcvs.Nmpc}[cfg["class"]]
    sc = scenario(cfg["points"], duration)
    persistent_osqp = cfg["class"] == "QpMpc" and cfg["kwargs"].get("solver", "osqp") == "osqp"
    updates = _time_osqp_updates() if persistent_osqp else None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        start = time.perf_counter()
        controller = cls(horizon=cfg["horizon"], **cfg["kwargs"])
        mpcvs.simulate(sc, controller, duration=2 * DT)  # builds, compiles (or loads) and takes two steps
        setup = time.perf_counter() - start
        print(f"READY {setup:.3f}", flush=True)
        solve, step, runs = [], [], []
        if updates is not None:
            updates.clear()
        for _ in range(repeat):
            run = mpcvs.simulate(sc, controller)
            solve.append(run.solve_time[1:-1])
            step.append(run.compute_time[1:-1])
            runs.append(run)
    solve_ms, step_ms = np.concatenate(solve) * 1e3, np.concatenate(step) * 1e3
    metrics = mpcvs.compute_metrics(runs[0])
    notes = sorted({str(w.message).split(": ", 1)[-1][:120] for w in caught if issubclass(w.category, RuntimeWarning)})
    result = {"setup_s": setup, "solve_ms": float(np.median(solve_ms)), "step_ms": float(np.median(step_ms)),
              "step_p95_ms": float(np.percentile(step_ms, 95)), "steps": len(runs[0]) - 1,
              "outcome": runs[0].outcome, "non_ok": metrics.non_ok_steps, "fallbacks": metrics.fallback_steps,
              "iterations": float(np.median(runs[0].iterations[1:-1])), "notes": notes,
              "osqp_update_ms": float(np.median(updates) * 1e3) if updates else None}
    print("RESULT " + json.dumps(result), flush=True)


def _time_osqp_updates() -> list[float]:
    """Time ``OSQP.update`` (new matrices: KKT refactorization) alone; the solver time the run
    records includes it."""
    import osqp

    times: list[float] = []
    update = osqp.OSQP.update

    def timed(self: Any, *args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return update(self, *args, **kwargs)
        finally:
            times.append(time.perf_counter() - start)

    osqp.OSQP.update = timed
    return times


def _stop(proc: subprocess.Popen) -> None:
    """End the worker and whatever it started (a compiler), by its process group."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def measure(cfg: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    """Run one configuration in a subprocess, with limits on its set-up and on its run."""
    command = [sys.executable, os.path.abspath(__file__), "--worker", json.dumps(cfg),
               "--repeat", str(args.repeat), "--duration", str(args.duration)]
    with tempfile.TemporaryFile(mode="w+") as errors:
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=errors, text=True, start_new_session=True)
        lines: queue.Queue[str | None] = queue.Queue()

        def read() -> None:
            for line in proc.stdout:
                lines.put(line)
            lines.put(None)

        threading.Thread(target=read, daemon=True).start()
        phase, limit = "set-up", args.setup_timeout
        deadline = time.monotonic() + limit
        try:
            while True:
                try:
                    line = lines.get(timeout=max(deadline - time.monotonic(), 0.0))
                except queue.Empty:
                    _stop(proc)
                    return {"skipped": f"{phase} > {limit:.0f} s"}
                if line is None:
                    proc.wait()
                    errors.seek(0)
                    tail = [t for t in errors.read().strip().splitlines() if t.strip()][-1:] or ["no output"]
                    return {"skipped": f"failed ({proc.returncode}): {tail[0][:100]}"}
                if line.startswith("READY"):
                    phase, limit = "run", args.run_timeout
                    deadline = time.monotonic() + limit
                    progress(f"set up in {float(line.split()[1]):.1f} s, running ...", end=" ")
                elif line.startswith("RESULT"):
                    proc.wait()
                    return json.loads(line[len("RESULT"):])
        finally:
            if proc.poll() is None:
                _stop(proc)


# ----------------------------------------------------------------------------- tables

def progress(text: str, end: str = "\n") -> None:
    print(text, end=end, file=sys.stderr, flush=True)


class Measurements:
    """Results by (label, horizon, points), each configuration measured once."""

    def __init__(self, args: argparse.Namespace):
        self.args = args
        self.results: dict[tuple[str, int, int], dict[str, Any]] = {}

    def get(self, cfg: dict[str, Any]) -> dict[str, Any]:
        key = (cfg["label"], cfg["horizon"], cfg["points"])
        if key not in self.results:
            progress(f"  {cfg['label']}, N = {cfg['horizon']}, {cfg['points']} points: ", end="")
            start = time.monotonic()
            result = measure(cfg, self.args)
            if "skipped" in result:
                progress(f"skipped: {result['skipped']}")
            else:
                progress(f"done in {time.monotonic() - start:.1f} s")
            self.results[key] = result
        return self.results[key]


def print_table(header: list[str], rows: list[list[str]], right: set[int] | None = None) -> None:
    right = right if right is not None else set(range(1, len(header)))
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]

    def line(cells: list[str]) -> str:
        return "  ".join(c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(cells, widths)))

    print(line(header))
    print("  ".join("-" * w for w in widths))
    for row in rows:
        print(line(row))
    print(flush=True)


def _target_of(family: str) -> float | None:
    return {"qp-osqp": TARGETS["qp-osqp"], "qp-desired": TARGETS["qp-osqp"], "qp-solvers": TARGETS["qp-fastest"],
            "rti": TARGETS["rti"], "fatrop": TARGETS["fatrop"],
            "ipopt": TARGETS["ipopt"]}.get(family)


def _verdict(value: float, target: float | None) -> str:
    return "-" if target is None else ("yes" if value <= target else "no")


def main_section(m: Measurements, codegen: bool) -> None:
    print("N = 10, 4 points, every constraint (margin, depth, twist, rate, workspace); times in ms\n")
    rows, qp_steps, updates = [], [], []
    for cfg in main_configs(codegen):
        r = m.get(cfg)
        target = _target_of(cfg["family"])
        fastest = " (fastest)" if cfg["family"] == "qp-solvers" else ""
        target_text = "-" if target is None else f"<= {target:g}{fastest}"
        if "skipped" in r:
            rows.append([cfg["label"], "-", "-", "-", "-", "-", "-", r["skipped"], target_text, "-", "-"])
            continue
        if cfg["family"] in ("qp-osqp", "qp-solvers"):
            qp_steps.append((r["step_ms"], r["solve_ms"], cfg["label"]))
        if r.get("osqp_update_ms") is not None:
            updates.append(f"{cfg['label']} {r['osqp_update_ms']:.3f} ms")
        status = r["outcome"] + (f", {r['non_ok']} non-ok" if r["non_ok"] else "") + \
            (f", {r['fallbacks']} fallbacks" if r["fallbacks"] else "") + \
            ("; " + "; ".join(r["notes"]) if r["notes"] else "")
        rows.append([cfg["label"], f"{r['solve_ms']:.3f}", f"{r['step_ms']:.3f}", f"{r['step_p95_ms']:.3f}",
                     f"{r['iterations']:.0f}", str(r["steps"]), f"{r['setup_s']:.1f}", status, target_text,
                     _verdict(r["solve_ms"], target), _verdict(r["step_ms"], target)])
    print_table(["controller", "solve med", "step med", "step p95", "iter med", "steps", "set-up [s]", "outcome",
                 "target", "solve ok", "step ok"], rows, right={1, 2, 3, 4, 5, 6})
    if updates:
        print("solve med of the persistent OSQP rows includes OSQP.update() (new P and A: KKT\n"
              "refactorization), of which the update alone takes, median " + ", ".join(updates) + ".")
    if qp_steps:
        step, solve, label = min(qp_steps)
        target = TARGETS["qp-fastest"]
        print(f"fastest QP-MPC back end: {label}, step median {step:.3f} ms (solver {solve:.3f} ms): "
              f"target <= {target:g} ms {'met' if step <= target else 'not met'}"
              f"{'' if step <= target else (' (the solver alone meets it)' if solve <= target else '')}\n", flush=True)


def scaling_section(m: Measurements, codegen: bool, axis: str, values: tuple[int, ...]) -> None:
    title = {"horizon": "horizon N (4 points)", "points": "number of points (N = 10)"}[axis]
    print(f"Scaling with the {title}: median solver time / median whole step, in ms (the solver's share)\n")
    labels = [c["label"] for c in scaling_configs(codegen)]
    cells = {label: [] for label in labels}
    setups = {label: [] for label in labels}
    for value in values:
        kwargs = {"horizon": value} if axis == "horizon" else {"points": value}
        for cfg in scaling_configs(codegen, **kwargs):
            r = m.get(cfg)
            if "skipped" in r:
                cells[cfg["label"]].append(r["skipped"])
                setups[cfg["label"]].append("-")
            else:
                clean = r["outcome"] == "converged" and not r["non_ok"]
                flag = "" if clean else f" ({r['outcome']}, {r['non_ok']} non-ok)"
                share = r["solve_ms"] / r["step_ms"] if r["step_ms"] > 0 else float("nan")
                cells[cfg["label"]].append(f"{r['solve_ms']:.3f} / {r['step_ms']:.3f} ({share:.0%}){flag}")
                setups[cfg["label"]].append(f"{r['setup_s']:.1f}")
    families = {c["label"]: c["family"] for c in scaling_configs(codegen)}
    name = "N" if axis == "horizon" else "points"
    header = ["controller", *(f"{name} = {v}" for v in values), "target at N=10, 4 pts (step)"]
    rows = []
    for label in labels:
        target = TARGETS["qp-fastest"] if families[label] == "qp-solvers" else _target_of(families[label])
        rows.append([label, *cells[label], "-" if target is None else f"<= {target:g}"])
    print_table(header, rows)
    print("set-up time of each configuration [s] (compilation included when the structure was not cached)\n")
    print_table(["controller", *(f"{name} = {v}" for v in values)], [[label, *setups[label]] for label in labels])


def header(codegen: bool, args: argparse.Namespace) -> None:
    import casadi
    import osqp

    import mpcvs
    from mpcvs.compiled import cache_dir

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as handle:
            cpu = next(line.split(":", 1)[1].strip() for line in handle if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    print(f"mpcvs {mpcvs.__version__}, Python {platform.python_version()}, NumPy {np.__version__}, "
          f"CasADi {casadi.__version__}, OSQP {getattr(osqp, '__version__', '?')}")
    source = os.path.dirname(os.path.dirname(os.path.abspath(mpcvs.__file__)))
    try:
        commit = subprocess.run(["git", "-C", source, "describe", "--always", "--dirty"], check=False,
                                capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    print(f"mpcvs from {source}" + (f" (git {commit})" if commit else ""))
    print(f"{cpu}, {os.cpu_count()} CPUs; compiled code cache {cache_dir()}")
    print(f"dt = {DT} s, runs until 0.5 px (at most {args.duration:g} s), {args.repeat} run(s) per configuration; "
          f"NMPC {'with' if codegen else 'without'} generated code\n", flush=True)


def main() -> None:
    summary, details = __doc__.split("\n\n", 1)
    parser = argparse.ArgumentParser(description=summary, epilog=details,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="only the N = 10, 4-point table")
    parser.add_argument("--section", action="append", choices=("main", "horizon", "points"),
                        help="sections to run (repeatable; default: all)")
    parser.add_argument("--no-codegen", action="store_true", help="NMPC without generated code")
    parser.add_argument("--repeat", type=int, default=3, help="closed-loop runs per configuration (default 3)")
    parser.add_argument("--duration", type=float, default=DURATION, help="time limit of a run, s (default 15)")
    parser.add_argument("--setup-timeout", type=float, default=240.0,
                        help="skip a configuration whose set-up takes longer, s (default 240)")
    parser.add_argument("--run-timeout", type=float, default=240.0,
                        help="skip a configuration whose runs take longer, s (default 240)")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    if args.worker:
        worker(json.loads(args.worker), args.repeat, args.duration)
        return
    sections = ["main"] if args.quick else (args.section or ["main", "horizon", "points"])
    codegen = not args.no_codegen
    header(codegen, args)
    m = Measurements(args)
    for section in ("main", "horizon", "points"):
        if section not in sections:
            continue
        progress(f"section {section}:")
        if section == "main":
            main_section(m, codegen)
        elif section == "horizon":
            scaling_section(m, codegen, "horizon", HORIZONS)
        else:
            scaling_section(m, codegen, "points", POINT_COUNTS)


if __name__ == "__main__":
    main()
