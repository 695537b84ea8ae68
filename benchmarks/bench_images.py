"""Medians of servoing from rendered frames (issue 18).

Run: ``python benchmarks/bench_images.py`` (targets on a 2-core machine: render + detect one
640 x 480 frame with one AprilTag <= 3 ms; with the dot tracker <= 1 ms; a 300-step run from
images adds <= 1.5 s to the same run from ideal points). A plain full-frame ``cv2.warpPerspective``
of a 640 x 480 uint8 image is printed beside them as the machine's baseline (the load of a shared
machine moves every figure).
"""

from __future__ import annotations

import statistics
import time

import cv2
import numpy as np

import mpcvs
from mpcvs.registry import make_controller
from mpcvs.world import AprilTagDetector, DotTracker, Imaging, Renderer, apriltag_texture, dots_texture
from mpcvs.world.image_sensor import SensorSettings

CAMERA = mpcvs.PinholeCamera(800.0, 800.0, 320.0, 240.0, 640, 480)


def moving_poses(count: int) -> list[np.ndarray]:
    """A slow approach of the target, as frames of a servo see it (the trackers' windows follow)."""
    return [mpcvs.pose([0.03 - 0.0002 * k, -0.02 + 0.0001 * k, 0.6 - 0.0005 * k], rpy_deg=[8, -6, 20 - 0.05 * k])
            for k in range(count)]


FRAME = np.zeros((480, 640), np.uint8)


def baseline_ms(count: int = 20) -> float:
    """One full-frame 640 x 480 uint8 ``cv2.warpPerspective`` (ms, mean of ``count``)."""
    start = time.perf_counter()
    for _ in range(count):
        cv2.warpPerspective(FRAME, np.eye(3), (640, 480))
    return (time.perf_counter() - start) / count * 1e3


def frame_ms(renderer: Renderer, detector, poses: list[np.ndarray], repeats: int = 9) -> tuple[float, float, float]:
    """Medians (ms) of render + detect, of render alone and of the baseline warp measured between
    them (interleaved, so a change of the machine's load moves all three)."""
    both, alone, base = [], [], []
    for _ in range(repeats):
        base.append(baseline_ms())
        detector.reset()
        start = time.perf_counter()
        for cMo in poses:
            detector.detect(renderer.render(cMo))
        both.append((time.perf_counter() - start) / len(poses) * 1e3)
        start = time.perf_counter()
        for cMo in poses:
            renderer.render(cMo)
        alone.append((time.perf_counter() - start) / len(poses) * 1e3)
    return statistics.median(both), statistics.median(alone), statistics.median(base)


def renders_ms(first: Renderer, second: Renderer, poses: list[np.ndarray], repeats: int = 7
               ) -> tuple[float, float, float]:
    """Medians (ms) of one frame of each renderer and of the baseline warp, interleaved."""
    samples: list[list[float]] = [[], [], []]
    for _ in range(repeats):
        samples[2].append(baseline_ms())
        for renderer, times in zip((first, second), samples):
            start = time.perf_counter()
            for cMo in poses:
                renderer.render(cMo)
            times.append((time.perf_counter() - start) / len(poses) * 1e3)
    return statistics.median(samples[0]), statistics.median(samples[1]), statistics.median(samples[2])


def run_seconds(sensor: SensorSettings, repeats: int = 3) -> float:
    scenario = mpcvs.Scenario(
        name="tag", camera=CAMERA, target_points=mpcvs.square_target(0.1),
        initial_pose=mpcvs.pose([0.05, -0.03, 0.7], rpy_deg=[10, -8, 30]), desired_pose=mpcvs.pose([0, 0, 0.45]),
        simulation=mpcvs.SimulationSettings(dt=1 / 30, duration=10.0, tolerance_px=1e-6), sensor=sensor)
    samples = []
    for _ in range(repeats):
        controller = make_controller("ibvs-current")
        start = time.perf_counter()
        run = mpcvs.simulate(scenario, controller, conditioning=False)
        samples.append(time.perf_counter() - start)
        assert len(run) == 301, (len(run), run.meta["outcome"])
    return statistics.median(samples)


def main() -> None:
    poses = moving_poses(60)
    tag = apriltag_texture(0.1)
    print("each line: the median, and beside it the median of a full-frame 640 x 480 uint8 warpPerspective "
          "measured between its repeats (the machine's baseline)")
    for supersample in (1, 2):
        renderer = Renderer(CAMERA, [tag], Imaging(supersample=supersample))
        both, alone, base = frame_ms(renderer, AprilTagDetector(4, {0: (0, 1, 2, 3)}), poses)
        print(f"AprilTag render + detect (supersample {supersample})   median {both:7.3f} ms "
              f"(render {alone:.3f} ms; baseline {base:.3f} ms; target <= 3 ms)")
    renderer = Renderer(CAMERA, [dots_texture(mpcvs.square_target(0.1), 0.012)])
    both, alone, base = frame_ms(renderer, DotTracker(4), poses)
    print(f"dots render + track (supersample 2)         median {both:7.3f} ms "
          f"(render {alone:.3f} ms, tracking {both - alone:.3f} ms; baseline {base:.3f} ms; target <= 1 ms)")
    noisy = Renderer(CAMERA, [tag], Imaging(read_noise=5.0, shot_noise=True),
                     {"shot": np.random.default_rng(0), "read": np.random.default_rng(1)})
    alone, clean, base = renders_ms(noisy, Renderer(CAMERA, [tag]), poses[:20])
    print(f"AprilTag render with shot + read noise      median {alone:7.3f} ms ({alone / clean:.1f} x the "
          f"noise-free {clean:.3f} ms; baseline {base:.3f} ms)")
    for detector in ("apriltag", "klt", "dots"):
        ideal, images = [], []
        for _ in range(3):  # interleaved: the ideal run beside each run from images
            ideal.append(run_seconds(SensorSettings(), 1))
            images.append(run_seconds(SensorSettings(kind="image", detector=detector), 1))
        ideal_s, images_s = statistics.median(ideal), statistics.median(images)
        print(f"300-step IBVS run from images ({detector:8s})  median {images_s:7.3f} s, ideal points "
              f"{ideal_s:.3f} s: adds {images_s - ideal_s:.3f} s (target <= 1.5 s)")


if __name__ == "__main__":
    main()
