"""Feature families from detections (mpcvs.world.detected_features): the lines of a tag's edges
and the ellipse of a dot against the true ones, and lines servoed from rendered frames."""

from __future__ import annotations

import numpy as np
import pytest

import mpcvs
from mpcvs import PinholeCamera, pose
from mpcvs.errors import ConfigurationError
from mpcvs.features.ellipse import Circle
from mpcvs.geometry import transform_points
from mpcvs.registry import make_controller
from mpcvs.sim.loader import scenario_from_dict
from mpcvs.world.detected_features import detected_lines, dot_ellipse
from mpcvs.world.detectors import AprilTagDetector
from mpcvs.world.render import Imaging, Renderer, apriltag_texture, dots_texture
from mpcvs.world.trackers import DotTracker

CAMERA = PinholeCamera(800.0, 800.0, 320.0, 240.0, 640, 480)


def wrapped(e: np.ndarray) -> np.ndarray:
    e = e.copy()
    e[1::2] = (e[1::2] + np.pi) % (2 * np.pi) - np.pi
    return e


def test_tag_edge_lines_are_the_true_lines_over_50_poses() -> None:
    """No image noise, 50 random poses with every edge longer than 40 px: the Lines features of
    the detected corners within 0.15 px in rho and 6 mrad in theta of the true ones (measured:
    0.062 px and 2.9 mrad)."""
    tag = apriltag_texture(0.1, 0)
    renderer = Renderer(CAMERA, [tag])
    rng = np.random.default_rng(11)
    worst_rho, worst_theta, tried = 0.0, 0.0, 0
    while tried < 50:
        cMo = pose([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.3, 1.0)],
                   rpy_deg=rng.uniform([-40, -40, -180], [40, 40, 180]))
        true = CAMERA.project(transform_points(cMo, tag.points))
        if CAMERA.border_distance(true).min() < 10 or np.linalg.norm(true - np.roll(true, 1, 0), axis=1).min() < 40:
            continue
        tried += 1
        detector = AprilTagDetector(4, {0: (0, 1, 2, 3)})
        detector.detect(renderer.render(cMo))
        assert detector.visible.all()
        e = wrapped(detected_lines(detector.pixels, CAMERA) - detected_lines(true, CAMERA))
        worst_rho = max(worst_rho, float(np.abs(e[0::2]).max()) * CAMERA.fx)
        worst_theta = max(worst_theta, float(np.abs(e[1::2]).max()))
    assert worst_rho < 0.15 and worst_theta < 0.006, (worst_rho, worst_theta)
    assert worst_rho > 1e-4  # the detector is measured, not handed the truth


@pytest.mark.parametrize("blur, moment_tolerance", [(0.0, 0.01), (0.8, 0.025)])
def test_dot_ellipse_from_its_moments_is_the_circles_ellipse(blur: float, moment_tolerance: float) -> None:
    """One 20 mm dot at 0.3-0.8 m, tilted up to 40 degrees: (x_g, y_g) within 0.02 px of the true
    ellipse's centre, n20, n11, n02 within ``moment_tolerance`` of the largest (measured: 0.005 px,
    0.3 %; with a 0.8 px blur taken off, 0.003 px and 1.1 %)."""
    dots = dots_texture(np.zeros((1, 3)), 0.02, first_scale=1.0)
    renderer = Renderer(CAMERA, [dots], Imaging(blur_sigma=blur))
    rng = np.random.default_rng(12)
    for _ in range(20):
        cMo = pose([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.3, 0.8)],
                   rpy_deg=rng.uniform([-40, -40, -180], [40, 40, 180]))
        tracker = DotTracker(1)
        tracker.detect(renderer.render(cMo))
        assert tracker.visible.all()
        true = Circle((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), float(dots.radii[0])).ellipse(cMo)
        got = dot_ellipse(tracker.pixels[0], tracker.moments[0], CAMERA, blur)
        assert np.abs(got[:2] - true[:2]).max() * CAMERA.fx < 0.02
        assert np.abs(got[2:] - true[2:]).max() < moment_tolerance * np.abs(true[2:]).max()
    with pytest.raises(ConfigurationError, match="not detected"):
        dot_ellipse([np.nan, 1.0], [1.0, 0.0, 1.0], CAMERA)


def test_lines_servoed_from_rendered_tag_frames() -> None:
    """``features = ["lines"]`` with ``[sensor] kind = "image"``: IBVS on the lines of the detected
    tag edges converges (every corner within 0.5 px), and the lines it measured along the run are
    the true lines to 0.15 px."""
    scenario = scenario_from_dict({
        "name": "tag-lines", "camera": {"fx": 800.0, "fy": 800.0, "u0": 320.0, "v0": 240.0, "width": 640,
                                        "height": 480},
        "target": {"shape": "square", "side": 0.1},
        "initial": {"translation": [0.02, -0.015, 0.55], "rpy_deg": [4, -3, 12]},
        "desired": {"translation": [0, 0, 0.45]}, "simulation": {"dt": 0.05, "duration": 4.0, "tolerance_px": 0.5},
        "task": {"features": ["lines"]}, "sensor": {"kind": "image", "detector": "apriltag"}})
    run = mpcvs.simulate(scenario, make_controller("ibvs-current:gain=2"))
    assert run.meta["outcome"] == "converged", run.meta["message"]
    measured = np.asarray(run.meta["sensor"]["measured"])
    for k in range(0, len(measured), 5):
        e = wrapped(detected_lines(measured[k], CAMERA) - detected_lines(run.pixels[k], CAMERA))
        assert np.abs(e[0::2]).max() * CAMERA.fx < 0.15, k
