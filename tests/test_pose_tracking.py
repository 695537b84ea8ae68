"""The pose held through a lost point: three-point pose nearest the last estimate (PnpPose).

References are the generating poses themselves (projected here with NumPy, not through mpcvs's
camera), on random poses of a square target with a fixed seed.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import mpcvs
from mpcvs.errors import GeometryError
from mpcvs.estimation import PnpPose
from mpcvs.geometry import rotation_from_thetau
from mpcvs.registry import make_controller
from mpcvs.vision import nearest_three_point_pose

CAMERA = mpcvs.PinholeCamera(fx=800.0, fy=800.0, u0=320.0, v0=240.0, width=640, height=480)
SQUARE = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
K = np.array([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])


def _project(cMo: np.ndarray, points: np.ndarray) -> np.ndarray:
    camera = points @ cMo[:3, :3].T + cMo[:3, 3]
    return (camera @ K.T)[:, :2] / camera[:, 2:]


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    cMo = np.eye(4)
    cMo[:3, :3] = rotation_from_thetau(rng.normal(0.0, 0.35, 3))
    cMo[:3, 3] = [rng.uniform(-0.1, 0.1), rng.uniform(-0.08, 0.08), rng.uniform(0.5, 1.5)]
    return cMo


def _nudged(cMo: np.ndarray, rng: np.random.Generator, angle: float, shift: float) -> np.ndarray:
    """cMo turned by ``angle`` rad about a random axis and moved by ``shift`` m: an earlier frame."""
    axis = rng.normal(size=3)
    out = cMo.copy()
    out[:3, :3] = rotation_from_thetau(angle * axis / np.linalg.norm(axis)) @ cMo[:3, :3]
    out[:3, 3] += shift * rng.normal(size=3) / np.sqrt(3)
    return out


def test_three_points_and_an_earlier_pose_give_the_true_pose_over_200_random_poses():
    """The earlier pose 0.5 degree and 3 mm off (one frame of a servo at 30 Hz): P3P's nearest
    solution is the true pose to 1e-8 on every draw, whichever point is lost. Three degrees and 1 cm
    off it is on 196 of 200: on the other four a second solution lies within 1-5 degrees of the truth
    (P3P's ambiguity, which no earlier pose that far off resolves), and the pick is that one."""
    rng = np.random.default_rng(11)
    wrong = []
    for k in range(400):
        cMo = _random_pose(rng)
        keep = np.delete(np.arange(4), k % 4)
        close = k < 200
        earlier = _nudged(cMo, rng, np.radians(0.5 if close else 3.0), 0.003 if close else 0.01)
        found = nearest_three_point_pose(SQUARE[keep], _project(cMo, SQUARE[keep]), CAMERA, earlier)
        error = np.abs(found - cMo).max()
        if close:
            assert error < 1e-8, (k, error)
        elif error > 1e-8:
            wrong.append(error)
    assert len(wrong) <= 4 and max(wrong) < 0.1, wrong


def test_pnp_pose_tracks_through_a_lost_point_and_forgets_on_reset():
    rng = np.random.default_rng(3)
    estimator = PnpPose(CAMERA, SQUARE)
    three = np.array([True, False, True, True])
    first = _random_pose(rng)
    assert np.isnan(estimator.estimate(np.where(three[:, None], _project(first, SQUARE), np.nan), three)).all()
    cMo = first
    np.testing.assert_allclose(estimator.estimate(_project(cMo, SQUARE), np.ones(4, bool)), cMo, atol=1e-8)
    for _ in range(30):  # the point stays lost while the camera moves 2 degrees and 5 mm per frame
        cMo = _nudged(cMo, rng, np.radians(2.0), 0.005)
        pixels = np.where(three[:, None], _project(cMo, SQUARE), np.nan)
        np.testing.assert_allclose(estimator.estimate(pixels, three), cMo, atol=1e-8)
    two = np.array([True, False, False, True])
    assert np.isnan(estimator.estimate(np.where(two[:, None], _project(cMo, SQUARE), np.nan), two)).all()
    estimator.reset()
    assert np.isnan(estimator.estimate(np.where(three[:, None], _project(cMo, SQUARE), np.nan), three)).all()


@pytest.mark.parametrize("points, pixels, message", [
    (SQUARE[:2], np.zeros((2, 2)), "needs 3 points"),
    (np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]]), np.zeros((3, 2)), "collinear"),
    (SQUARE[:3], np.full((3, 2), np.nan), "finite"),
])
def test_three_point_pose_refuses_degenerate_input(points, pixels, message):
    with pytest.raises(GeometryError, match=message):
        nearest_three_point_pose(points, pixels, CAMERA, mpcvs.pose([0, 0, 1]))


def test_pbvs_keeps_servoing_with_one_of_four_points_out_of_the_image(problems_dir):
    """pbvs-large-motion (four points; there a run stops when a point leaves the image) with
    stop_on_lost off: PBVS's straight line takes one corner out of the image for a while; with the
    pose tracked on the three others it never loses its pose, every step is ok and it converges."""
    scenario = mpcvs.load_scenario(problems_dir / "pbvs-large-motion.toml")
    scenario = scenario.with_changes(simulation=replace(scenario.simulation, stop_on_lost=False))
    run = mpcvs.simulate(scenario, make_controller("pbvs"))
    lost = ~run.visible.astype(bool)
    assert lost.any(axis=1).sum() >= 10 and (lost.sum(axis=1) <= 1).all()
    assert run.converged, run.meta["message"]
    assert all(status == "ok" for status in run.status[:-1]), set(run.status)
