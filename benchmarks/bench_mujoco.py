"""Speed of the MuJoCo plant relative to real time, without and with a rendered camera.

Run: ``python benchmarks/bench_mujoco.py [--repeat R]`` from the repository root. Targets (issue
20, on this kind of machine): the physics plant at least 5x faster than real time without
rendering, at least real time with a 320 x 240 rendered camera at 20 Hz.

Setting: ``problems/panda-mujoco-eye-in-hand.toml`` (the Panda, gravity on and compensated,
libfranka's gains, 1 ms physics step, control period dt = 0.05 s, i.e. 50 physics steps and, with
rendering, one 320 x 240 frame per period: 20 Hz). The joint-velocity commands of one closed-loop
run of the classical joint-space law on the kinematic plant are replayed through each plant's
``apply`` (the drive's saturation, the motion, the records), so the times are the plant's alone,
not the controller's. Each configuration replays the run ``--repeat`` times; the medians are of the
time per control period, and the real-time factor is dt over it. The baseline is the kinematic
plant (:class:`~mpcvs.world.plant.Plant` of the arm rig) on the same commands.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPOSITORY = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPOSITORY))  # this checkout's mpcvs, not another installed one
PROBLEM = REPOSITORY / "problems" / "panda-mujoco-eye-in-hand.toml"


def replay(make_plant, commands: np.ndarray, dt: float, render: bool) -> list[float]:
    """Seconds per control period of ``apply`` (and ``frame`` when ``render``) over ``commands``."""
    plant = make_plant()
    if render:
        plant.frame()  # the renderer's context is made once, before timing
    previous = np.zeros(commands.shape[1])
    times = []
    for command in commands:
        start = time.perf_counter()
        previous, _, _ = plant.apply(command, previous, dt)
        if render:
            plant.frame()
        times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    import mpcvs
    from mpcvs.registry import make_controller

    scenario = mpcvs.load_scenario(PROBLEM)
    dt = scenario.simulation.dt
    run = mpcvs.simulate(scenario.with_changes(physics=None), make_controller("joint-current"))
    commands = run.control[:-1]
    configurations = (
        ("kinematic plant (baseline)", scenario.with_changes(physics=None).plant, False, None),
        ("MuJoCo plant, no rendering", scenario.plant, False, 5.0),
        (f"MuJoCo plant + {scenario.camera.width} x {scenario.camera.height} frame at {1 / dt:g} Hz",
         scenario.plant, True, 1.0),
    )
    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}; "
          f"{len(commands)} control periods of {dt} s ({run.meta['outcome']} run of joint-current), "
          f"{args.repeat} replays")
    print(f"{'configuration':<48} {'median / period':>16} {'x real time':>12} {'target':>8}")
    for label, make, render, target in configurations:
        times = [t for _ in range(args.repeat) for t in replay(make, commands, dt, render)]
        median = statistics.median(times)
        factor = dt / median
        verdict = "" if target is None else f">= {target:g}x " + ("ok" if factor >= target else "MISSED")
        print(f"{label:<48} {median * 1e3:>13.3f} ms {factor:>11.1f}x {verdict:>8}")


if __name__ == "__main__":
    main()
