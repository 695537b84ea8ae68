"""Medians of the estimator updates of issue 11 (4 points) and of the torque-driven arm.

Run: ``python benchmarks/bench_estimation.py`` (targets on a 2-core machine: each estimator update
<= 20 us for 4 points; the dynamic-arm simulation >= 100 x faster than real time).
"""

from __future__ import annotations

import numpy as np

import mpcvs
from mpcvs.estimation import MotionDepth
from mpcvs.estimation.interaction import BroydenEstimator, RlsEstimator, least_squares_interaction
from mpcvs.features.points import point_interaction_matrix
from mpcvs.geometry import transform_points
from mpcvs.constraints import Constraints
from mpcvs.rigs import TorqueArmRig
from mpcvs.world.plant import Plant
from timing import median_us  # noqa: E402  (benchmarks/timing.py)




def main() -> None:
    camera = mpcvs.PinholeCamera.from_physical(0.008, (102400, 102400), (512, 512), 1024, 1024)
    target = mpcvs.square_target(0.2)
    points = transform_points(mpcvs.pose([0.05, -0.04, 0.8], rpy_deg=[5, -5, 40]), target)
    pixels, visible = camera.project(points), np.ones(4, bool)
    twist = np.array([0.02, -0.01, 0.03, 0.05, -0.02, 0.1])

    depth = MotionDepth(camera, np.full(4, 1.0))
    depth.observe(pixels, visible, twist, 0.05)
    us = median_us(lambda: depth.observe(pixels, visible, twist, 0.05), repeats=15, inner=2000)
    print(f"depth filter (MotionDepth.observe, 4 points)   median {us:8.2f} us")

    l0 = point_interaction_matrix(points[:, 0] / points[:, 2], points[:, 1] / points[:, 2], points[:, 2])
    motion, change = twist * 0.05, l0 @ (twist * 0.05)
    broyden = BroydenEstimator(l0)
    us = median_us(lambda: broyden.update(motion, change), repeats=15, inner=2000)
    print(f"Broyden update (8 x 6)                         median {us:8.2f} us")
    rls = RlsEstimator(l0)
    us = median_us(lambda: rls.update(motion, change), repeats=15, inner=2000)
    print(f"RLS update (8 x 6)                             median {us:8.2f} us")
    rls_t = RlsEstimator(l0, time_varying=True)
    us = median_us(lambda: rls_t.update(motion, change, 0.05), repeats=15, inner=2000)
    print(f"RLS update with de/dt (8 x 7)                  median {us:8.2f} us")
    rng = np.random.default_rng(0)
    motions = 1e-6 * rng.standard_normal((6, 7))
    changes = l0 @ motions
    us = median_us(lambda: least_squares_interaction(motions, changes), repeats=15, inner=500)
    print(f"least-squares L from 7 motions (batch)         median {us:8.2f} us")

    rig = TorqueArmRig(np.eye(4))
    arm = Plant(rig, [0.8, -0.5, 0.0, 0.0], rig.control_space(Constraints(), 0.005))
    zero = np.zeros(2)
    us = median_us(lambda: arm.apply(zero, zero, 0.005), repeats=15, inner=2000)
    print(f"torque arm period (dt = 5 ms, RK4 x 4)         median {us:8.2f} us  "
          f"= {0.005 / (us * 1e-6):6.0f} x real time")


if __name__ == "__main__":
    main()
