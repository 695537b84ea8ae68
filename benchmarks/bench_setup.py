"""Set-up cost of a new run whose problem structure has not changed (issue: one model for any
feature set, plant and estimator).

Run: ``python benchmarks/bench_setup.py``. For each controller, the first ``reset`` builds (and
compiles) its problem; the median over ``--repeat`` later resets, each of a *new* controller
instance of the same spec on the same task, is what a sweep pays per run (target: under 5 ms for
the NMPC), beside the median of later resets of one instance (same-instance column). ``nmpc-rti``
and ``nmpc-sqp`` are the condensed Gauss-Newton QP of the global model (``QpMpc(model="global")``,
one QP per period, and iterated to convergence). Also printed: the median of a whole 1-period
:func:`mpcvs.simulate` call, which adds the harness's own set-up (plant, sensor, estimators, run
record) and one step.

Then, for the arm (``problems/panda-eye-in-hand-joint-limit.toml``), the set-up of a *new target
placement* (issue 19 item 3, target under 50 ms): a 1-period run of a placement never seen,
through the same controller instance, after the first run of another placement (which builds the
problem and the plant's functions, or loads them from the disk store), beside that first run. The
compiled functions are keyed by the rig's structure (:meth:`mpcvs.rigs.base.Rig.structure`), not
by where the target is.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

import mpcvs
from mpcvs.registry import make_controller
from mpcvs.rigs import EyeInHand
from mpcvs.sim.harness import scenario_servo

ARM_SCENARIO = Path(__file__).resolve().parents[1] / "problems" / "panda-eye-in-hand-joint-limit.toml"
ARM_SPECS = ("joint-current", "qp-mpc-joint", "nmpc-joint-rti")

SPECS = ("ibvs-current", "pbvs", "qp-mpc", "qp-mpc-daqp", "nmpc-ipopt", "nmpc-fatrop", "nmpc-rti",
         "nmpc-sqp")


def scenario() -> mpcvs.Scenario:
    camera = mpcvs.PinholeCamera(fx=800.0, fy=800.0, u0=320.0, v0=240.0, width=640, height=480)
    return mpcvs.Scenario(
        name="setup", camera=camera, target_points=mpcvs.square_target(0.4),
        initial_pose=mpcvs.pose([0.1, 0.05, 1.3], rpy_deg=[0, 0, 150]), desired_pose=mpcvs.pose([0, 0, 1.0]),
        constraints=mpcvs.Constraints(margin_px=10, z_min=0.1, max_linear=0.5, max_angular=1.0),
        simulation=mpcvs.SimulationSettings(dt=0.05, duration=0.05, tolerance_px=0.5))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=25)
    parser.add_argument("--placements-only", action="store_true", help="only the arm's new placements")
    args = parser.parse_args()
    if args.placements_only:
        placements(args.repeat)
        return
    sc = scenario()
    camera, _, _ = sc.controller_view()
    task = sc.servo_task(camera)
    print(f"{'controller':22s} {'first reset':>12s} {'new instance':>14s} {'same instance':>14s} "
          f"{'1-period run':>13s}   (medians of later resets and runs)")
    for spec in SPECS:
        start = time.perf_counter()
        make_controller(spec).reset(task)
        first = time.perf_counter() - start
        resets, again, runs = [], [], []
        same = make_controller(spec)
        same.reset(task)
        for _ in range(args.repeat):
            start = time.perf_counter()
            same.reset(task)
            again.append(time.perf_counter() - start)
            controller = make_controller(spec)
            start = time.perf_counter()
            controller.reset(task)
            resets.append(time.perf_counter() - start)
            controller = make_controller(spec)
            start = time.perf_counter()
            mpcvs.simulate(sc, controller)
            runs.append(time.perf_counter() - start)
        print(f"{spec:22s} {first * 1e3:9.1f} ms {statistics.median(resets) * 1e3:11.3f} ms "
              f"{statistics.median(again) * 1e3:11.3f} ms {statistics.median(runs) * 1e3:10.3f} ms")
    placements(args.repeat)


def placed(sc: mpcvs.Scenario, shift: np.ndarray) -> mpcvs.Scenario:
    """``sc`` with its target moved by ``shift`` (m, base frame), seen from the same joints."""
    rig = sc.rig
    bMo = rig.target_mount.copy()
    bMo[:3, 3] += shift
    moved = EyeInHand(rig.arm, rig.camera_mount, bMo)
    return sc.with_changes(rig=moved, initial_pose=np.asarray(moved.camera_target(sc.initial_state), dtype=float))


def placements(repeat: int) -> None:
    """Print the set-up of new target placements of the arm (module docstring)."""
    sc = mpcvs.load_scenario(ARM_SCENARIO)
    dt = sc.simulation.dt
    rng = np.random.default_rng(0)
    print(f"\n{'arm controller':22s} {'first set-up':>13s} {'new placement':>14s} {'its 1-period run':>17s}   "
          f"(medians of {repeat} new placements)")
    for spec in ARM_SPECS:
        controller = make_controller(spec)
        start = time.perf_counter()
        setup(placed(sc, np.zeros(3)), controller)
        first = time.perf_counter() - start
        setups, runs = [], []
        for _ in range(repeat):
            scenario = placed(sc, rng.uniform(-0.02, 0.02, 3))
            start = time.perf_counter()
            setup(scenario, controller)
            setups.append(time.perf_counter() - start)
            scenario = placed(sc, rng.uniform(-0.02, 0.02, 3))
            start = time.perf_counter()
            mpcvs.simulate(scenario, controller, duration=dt)
            runs.append(time.perf_counter() - start)
        print(f"{spec:22s} {first * 1e3:10.1f} ms {statistics.median(setups) * 1e3:11.2f} ms "
              f"{statistics.median(runs) * 1e3:14.2f} ms")


def setup(sc: mpcvs.Scenario, controller: mpcvs.Controller) -> None:
    """What a run sets up before its first step: the plant and the servo (the controller's reset)."""
    sc.plant()
    scenario_servo(sc, controller)


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    main()
