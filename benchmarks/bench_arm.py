"""Medians of the joint-space controllers' step on the Panda eye-in-hand task (4 points, N = 10).

Run: ``python benchmarks/bench_arm.py [--repeat R] [--quick] [--mountings]`` from the repository
root. Targets (issue 19, on the target machine): joint-space QP-MPC <= 0.25 ms per step, NMPC
real-time iteration <= 0.4 ms, NMPC to convergence <= 1.5 ms (issue 8's were 0.5 / 1 / 5 ms),
with the classical joint-space step (<= 20 us) beside them to show the machine's period.

Setting: ``problems/panda-eye-in-hand-joint-limit.toml`` (the camera turns by about 90 degrees
about its optical axis; joint position limits with a 0.05 rad margin, the Panda's speed and
acceleration limits, the field-of-view and depth constraints; dt = 0.05 s). Each configuration is
one closed-loop run of :func:`mpcvs.simulate` (until every feature is within 0.5 px of its goal, at
most 20 s; the classical laws stop at the elbow's limit and run to the time limit), repeated
``--repeat`` times; the medians are over the steps of the runs without the first one (set-up and
warm-up) and the last row (no step): ``solve`` is the solver's own time (``run.solve_time``),
``step`` the whole ``controller.step`` (``run.compute_time``). The first run of a structure builds
and compiles its Functions (cached on disk, :func:`mpcvs.compiled.cache_dir`); that time is not in
the medians. ``qp-mpc-joint`` is the QP linearized at the shifted plan (a Gauss-Newton real-time
iteration), its form and back end chosen by the problem's size (``solver="auto"``,
:func:`mpcvs.mpc.qp.auto_solver`: here DAQP on the condensed QP, OSQP the spare for the steps DAQP
fails); ``qp-mpc-joint:solver=osqp`` is the sparse form, the predicted joints kept as variables,
solved by the persistent OSQP workspace; ``nmpc-joint-rti`` the condensed QP solved by the
persistent DAQP workspace (no spare); ``nmpc-joint-sqp`` iterates it to convergence.

``--mountings``: the set-up of a new camera mounting (issue 19 item 3, target under 50 ms): the
``reset`` of one controller instance on the task of a mounting never seen (the hand-eye pose
moved by a few millimetres and a few milliradians), after its reset on the shipped mounting, which
builds or loads its functions; the problem takes the mounting as a parameter
(:meth:`mpcvs.rigs.base.Rig.with_mount`).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPOSITORY = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPOSITORY))  # this checkout's mpcvs, not another installed one
PROBLEM = REPOSITORY / "problems" / "panda-eye-in-hand-joint-limit.toml"

#: (label, controller spec, target family); the targets are in ms.
CONFIGURATIONS = (
    ("classical joint-space law", "joint-current:report_stability=false", "classical"),
    ("classical, stability reported", "joint-current", "classical"),
    ("classical, limit avoidance", "joint-current-avoid:report_stability=false", "classical"),
    ("QP-MPC joint, auto (DAQP condensed, OSQP spare)", "qp-mpc-joint", "qp"),
    ("QP-MPC joint, OSQP sparse (persistent)", "qp-mpc-joint:solver=osqp", "qp"),
    ("NMPC joint RTI (condensed Gauss-Newton QP, daqp)", "nmpc-joint-rti", "rti"),
    ("NMPC joint SQP to convergence (condensed, daqp)", "nmpc-joint-sqp", "converged"),
    ("NMPC joint Fatrop, generated code", "nmpc-joint-fatrop:codegen=true", "converged"),
    ("NMPC joint IPOPT, generated code", "nmpc-joint-ipopt:codegen=true", "converged"),
    ("NMPC joint Fatrop", "nmpc-joint-fatrop", "converged"),
    ("NMPC joint IPOPT", "nmpc-joint-ipopt", "converged"),
)
TARGETS = {"classical": 0.020, "qp": 0.25, "rti": 0.4, "converged": 1.5}
QUICK = ("joint-current:report_stability=false", "qp-mpc-joint", "qp-mpc-joint:solver=osqp", "nmpc-joint-rti",
         "nmpc-joint-sqp", "nmpc-joint-fatrop:codegen=true")
MOUNTING_SPECS = ("joint-current", "qp-mpc-joint", "nmpc-joint-rti")


def measure(spec: str, repeat: int) -> dict[str, object]:
    import mpcvs
    from mpcvs.registry import make_controller

    scenario = mpcvs.load_scenario(PROBLEM)
    start = time.perf_counter()
    mpcvs.simulate(scenario, make_controller(spec), duration=0.2)  # build and compile once, not timed
    setup = time.perf_counter() - start
    steps, solves, outcomes = [], [], []
    for _ in range(repeat):
        run = mpcvs.simulate(scenario, make_controller(spec))
        steps.append(run.compute_time[1:-1])
        solves.append(run.solve_time[1:-1])
        outcomes.append(run.outcome)
    return {"step": 1e3 * float(np.median(np.concatenate(steps))),
            "solve": 1e3 * float(np.median(np.concatenate(solves))),
            "outcome": "/".join(sorted(set(outcomes))), "setup": setup}


def mountings(repeat: int) -> None:
    """Print the reset on new mountings beside the first reset (module docstring)."""
    import mpcvs
    from mpcvs.geometry import homogeneous, rotation_from_rpy
    from mpcvs.registry import make_controller

    base = mpcvs.load_scenario(PROBLEM)
    rig = base.rig
    rng = np.random.default_rng(5)

    def task_of_new_mounting() -> object:
        nudge = homogeneous(rotation_from_rpy(*rng.uniform(-0.01, 0.01, 3)), rng.uniform(-0.005, 0.005, 3))
        moved = type(rig)(rig.arm, rig.camera_mount @ nudge, rig.target_mount)
        sc = base.with_changes(rig=moved, initial_pose=np.asarray(moved.camera_target(base.initial_state), float))
        return sc.servo_task(sc.camera)

    print(f"{'controller':20s} {'first reset [ms]':>17s} {'new mounting [ms]':>18s}")
    for spec in MOUNTING_SPECS:
        controller = make_controller(spec)
        start = time.perf_counter()
        controller.reset(base.servo_task(base.camera))
        first = time.perf_counter() - start
        times = []
        for _ in range(repeat):
            task = task_of_new_mounting()
            start = time.perf_counter()
            controller.reset(task)
            times.append(time.perf_counter() - start)
        print(f"{spec:20s} {1e3 * first:17.1f} {1e3 * float(np.median(times)):18.1f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="closed-loop runs per configuration")
    parser.add_argument("--quick", action="store_true", help="only the headline configurations")
    parser.add_argument("--mountings", action="store_true", help="only the set-up of new camera mountings")
    args = parser.parse_args()
    if args.mountings:
        mountings(max(args.repeat, 5))
        return
    print(f"Panda eye-in-hand, 4 points, N = 10, dt = 0.05 s; {platform.processor() or platform.machine()}, "
          f"python {platform.python_version()}; medians over the steps of {args.repeat} run(s)")
    header = f"{'configuration':50s} {'outcome':12s} {'step [ms]':>10s} {'solve [ms]':>11s} {'target':>8s} {'set-up [s]':>11s}"
    print(header)
    print("-" * len(header))
    for label, spec, family in CONFIGURATIONS:
        if args.quick and spec not in QUICK:
            continue
        result = measure(spec, args.repeat)
        target = TARGETS[family]
        print(f"{label:50s} {result['outcome']:12s} {result['step']:10.3f} {result['solve']:11.3f} "
              f"{target:8.3f} {result['setup']:11.1f}", flush=True)


if __name__ == "__main__":
    main()
