"""Medians of a rig's compiled step and of a whole plant step, the mobile base beside the free camera.

Run: ``python benchmarks/bench_rigs.py [--repeat R]`` from the repository root. Target (issue 23):
the mobile base's compiled step (:func:`mpcvs.world.plant.rig_step_function`, the unicycle's arc and
the pan, one generated-C call through :class:`~mpcvs.compiled.CompiledFunction`) at most 10 us;
the free camera's compiled step (the SE(3) exponential) is the baseline. ``plant.apply`` is the
whole step of the simulated plant: the drive's saturation, the camera Jacobian at the state, the
compiled step and the joint-limit stop, away from the joint limits (forth and back) and with a
limited joint held at its limit (the braking speeds computed).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPOSITORY = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPOSITORY))  # this checkout's mpcvs, not another installed one


def _median_us(call, repeat: int) -> float:
    samples = np.empty(repeat)
    for i in range(repeat):
        start = time.perf_counter()
        call()
        samples[i] = time.perf_counter() - start
    return float(np.median(samples) * 1e6)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20000)
    args = parser.parse_args()
    from mpcvs.compiled import compiled
    from mpcvs.constraints import Constraints
    from mpcvs.rigs import FreeCamera, MobileBasePan
    from mpcvs.rigs.free import pose_state
    from mpcvs.world.plant import Plant, rig_step_function

    cases = {"free camera": (FreeCamera(), pose_state(np.eye(4)), np.array([0.1, 0.0, 0.05, 0.0, 0.1, 0.02])),
             "mobile base + pan": (MobileBasePan(np.eye(4)), np.array([0.1, 0.2, 0.3, 0.1]), np.array([0.2, 0.3, 0.1]))}
    print(f"{'rig':20s} {'compiled step (us)':>20s} {'plant.apply (us)':>18s} {'at a limit (us)':>18s}")
    for label, (rig, x, u) in cases.items():
        f = compiled(rig_step_function, rig)
        f.input("x")[:], f.input("u")[:], f.input("dt")[0] = x, u, 0.05
        step = _median_us(f.evaluate, args.repeat)
        plant = Plant(rig, x, rig.control_space(Constraints(), 0.05))
        back = -u
        # forth and back: the state stays near x, away from the joint limits (the usual case)
        apply = _median_us(lambda: (plant.apply(u, u, 0.05), plant.apply(back, back, 0.05)), args.repeat // 8) / 2
        at_limit = Plant(rig, x, rig.control_space(Constraints(), 0.05))
        for _ in range(2000):  # held on: a limited joint (the pan) ends at its limit
            at_limit.apply(u, u, 0.05)
        limit = _median_us(lambda: at_limit.apply(u, u, 0.05), args.repeat // 4) if rig.joint_range else float("nan")
        print(f"{label:20s} {step:20.2f} {apply:18.2f} {limit:18.2f}")
    print("target: the mobile base's compiled step <= 10 us")


if __name__ == "__main__":
    main()
