"""Speed of the MuJoCo plant relative to real time, without and with a rendered camera.

Run: ``python benchmarks/bench_mujoco.py [--repeat R]`` from the repository root. Targets (issue
20, on this kind of machine): the physics plant at least 5x faster than real time without
rendering, at least real time with a 320 x 240 rendered camera at 20 Hz.

Setting: ``problems/panda-mujoco-eye-in-hand.toml`` (the Panda, gravity on and compensated,
libfranka's gains, 1 ms physics step, control period dt = 0.05 s, i.e. 50 physics steps and, with
rendering, one 320 x 240 frame per period: 20 Hz). The joint-velocity commands of one closed-loop
run of the classical joint-space law on the kinematic plant are replayed through each plant's
``apply`` (the drive's saturation, the motion, the records), so the times are the plant's alone,
not the controller's. The last configuration adds what the image sensor does with each frame
(``[sensor] renderer = "mujoco"``, :mod:`mpcvs.world.mujoco_sensor`): the frame converted to grey
levels and read by the AprilTag detector. Each configuration replays the run ``--repeat`` times;
the medians are of the time per control period, and the real-time factor is dt over it. The
baseline is the kinematic plant (:class:`~mpcvs.world.plant.Plant` of the arm rig) on the same
commands. Last, whole closed-loop runs (``mpcvs.simulate``, the controller and the harness
included) of ``problems/panda-mujoco-images.toml`` (the physics plant servoed from its MuJoCo frames
read by the detector) beside the same task on the kinematic plant with the ideal sensor: the
simulated time over the wall-clock time, median of ``--repeat`` runs.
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
IMAGES = REPOSITORY / "problems" / "panda-mujoco-images.toml"


def replay(make_plant, commands: np.ndarray, dt: float, sense) -> list[float]:
    """Seconds per control period of ``apply`` and, when ``sense`` is given, of the per-period
    work ``sense(plant)`` returns (a frame, or a frame read by the detector) over ``commands``."""
    plant = make_plant()
    after = None if sense is None else sense(plant)
    if after is not None:
        after()  # the renderer's context is made once, before timing
    previous = np.zeros(commands.shape[1])
    times = []
    for command in commands:
        start = time.perf_counter()
        previous, _, _ = plant.apply(command, previous, dt)
        if after is not None:
            after()
        times.append(time.perf_counter() - start)
    return times


def render(plant):
    return plant.frame


def render_and_detect(scenario):
    """The image sensor's work per frame: MuJoCo's frame, grey, read by the AprilTag detector."""
    from mpcvs.geometry import pose_inverse
    from mpcvs.world.image_sensor import SensorSettings
    from mpcvs.world.mujoco_sensor import mujoco_image_source

    def sense(plant):
        source = mujoco_image_source(SensorSettings(kind="image", renderer="mujoco"), plant, scenario.camera,
                                     scenario.target_points)

        def measure() -> None:
            _, visible, _ = source.measure(pose_inverse(plant.camera_pose()) @ plant.target_pose())
            if not visible.all():
                raise RuntimeError("the tag was not detected in a replayed frame")
        return measure
    return sense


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
    size = f"{scenario.camera.width} x {scenario.camera.height}"
    configurations = (
        ("kinematic plant (baseline)", scenario.with_changes(physics=None).plant, None, None),
        ("MuJoCo plant, no rendering", scenario.plant, None, 5.0),
        (f"MuJoCo plant + {size} frame at {1 / dt:g} Hz", scenario.plant, render, 1.0),
        (f"MuJoCo plant + {size} frame + AprilTag detection", scenario.plant, render_and_detect(scenario), 1.0),
    )
    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}; "
          f"{len(commands)} control periods of {dt} s ({run.meta['outcome']} run of joint-current), "
          f"{args.repeat} replays")
    print(f"{'configuration':<52} {'median / period':>16} {'x real time':>12} {'target':>8}")
    for label, make, sense, target in configurations:
        times = [t for _ in range(args.repeat) for t in replay(make, commands, dt, sense)]
        median = statistics.median(times)
        factor = dt / median
        verdict = "" if target is None else f">= {target:g}x " + ("ok" if factor >= target else "MISSED")
        print(f"{label:<52} {median * 1e3:>13.3f} ms {factor:>11.1f}x {verdict:>8}")
    from mpcvs.world.image_sensor import SensorSettings

    images = mpcvs.load_scenario(IMAGES)
    print(f"\nwhole closed loops of joint-current ({IMAGES.name}), simulated time / wall-clock time:")
    for label, case in (("kinematic plant, ideal sensor (baseline)", images.with_changes(physics=None,
                                                                                       sensor=SensorSettings())),
                        ("MuJoCo plant, from its MuJoCo frames + detector", images)):
        factors = []
        for _ in range(args.repeat):
            start = time.perf_counter()
            loop = mpcvs.simulate(case, make_controller("joint-current"))
            factors.append(loop.time[-1] / (time.perf_counter() - start))
        print(f"{label:<52} {loop.meta['outcome']:>16} {statistics.median(factors):>11.1f}x")


if __name__ == "__main__":
    main()
