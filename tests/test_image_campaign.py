"""Must-hold: on random initial poses of a tag target, the predictive controllers succeed from
rendered images as often as from ideal points, a detector that fails is reported as such (never a
success), and the classical laws' rates stand beside (mpcvs.analysis.images)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import mpcvs
from mpcvs.analysis.images import delayed_loop_bounds, image_outcome, random_tag_poses, success_campaign
from mpcvs.registry import make_controller
from mpcvs.world.image_sensor import SensorSettings
from mpcvs.world.render import Imaging

CAMERA = mpcvs.PinholeCamera(800.0, 800.0, 320.0, 240.0, 640, 480)
SCENARIO = mpcvs.Scenario(name="tag", camera=CAMERA, target_points=mpcvs.square_target(0.1),
                          initial_pose=mpcvs.pose([0, 0, 0.6]), desired_pose=mpcvs.pose([0, 0, 0.45]),
                          simulation=mpcvs.SimulationSettings(dt=1 / 30, duration=5.0, tolerance_px=1.0))
SENSORS = {"ideal": SensorSettings(),
           "image": SensorSettings(kind="image", imaging=Imaging(read_noise=3.0, blur_sigma=0.5))}
PREDICTIVE = ("nmpc-rti:gain=2", "qp-mpc:gain=2")
CLASSICAL = ("ibvs-current:gain=2", "ibvs-mean:gain=2")


def check_campaign(table, predictive) -> None:
    for spec in predictive:
        ideal = table[(table.controller == spec) & (table.sensor == "ideal")].set_index("pose").outcome
        image = table[(table.controller == spec) & (table.sensor == "image")].set_index("pose").outcome
        counted = image != "detector_failed"  # runs whose detector failed are not the controller's
        assert (image[counted] == "success").sum() == (ideal[counted] == "success").sum(), spec
        assert (ideal == "success").mean() >= 0.8, spec


def test_predictive_controllers_succeed_from_images_as_from_ideal_points() -> None:
    poses = random_tag_poses(CAMERA, 0.1, 2, seed=7)
    table = success_campaign(SCENARIO, poses, PREDICTIVE[:1] + CLASSICAL[:1], SENSORS)
    assert len(table) == 2 * 2 * 2
    check_campaign(table, PREDICTIVE[:1])
    assert set(table.outcome) <= {"success", "detector_failed", "time_limit", "left_image", "stalled"}


def test_a_detector_that_fails_is_reported_as_such() -> None:
    """A blur of 8 px hides the tag's code from 0.67 m: no detection, never a success; the same
    run from ideal points succeeds."""
    poses = random_tag_poses(CAMERA, 0.1, 1, seed=7)
    blind = SensorSettings(kind="image", imaging=Imaging(blur_sigma=8.0))
    case = replace(SCENARIO, initial_pose=poses[0], sensor=blind,
                   simulation=mpcvs.SimulationSettings(dt=1 / 30, duration=1.0, tolerance_px=1.0))
    run = mpcvs.simulate(case, make_controller("nmpc-rti:gain=2"), conditioning=False)
    assert not np.asarray(run.visible).any()  # the detector never found the tag
    assert image_outcome(run) == "detector_failed"
    assert run.meta["outcome"] != "converged"


@pytest.mark.slow
def test_success_rates_over_20_random_poses() -> None:
    poses = random_tag_poses(CAMERA, 0.1, 20, seed=8)
    table = success_campaign(SCENARIO, poses, PREDICTIVE + CLASSICAL, SENSORS)
    check_campaign(table, PREDICTIVE)
    rates = table.groupby(["controller", "sensor"]).outcome.apply(lambda o: (o == "success").mean())
    for spec in CLASSICAL:  # given beside: as often from images as from points too, here
        assert rates[(spec, "image")] >= rates[(spec, "ideal")] - 0.1, spec


def test_delayed_loop_bounds() -> None:
    """The closed forms against the roots of z^{d+1} - z^d + a."""
    for d in range(1, 6):
        overshoot, stable = delayed_loop_bounds(d)
        for a, complex_dominant, inside in ((0.98 * overshoot, False, True), (1.02 * overshoot, True, True),
                                            (0.99 * stable, True, True), (1.01 * stable, True, False)):
            roots = np.roots([1.0, -1.0] + [0.0] * (d - 1) + [a])
            dominant = roots[np.argmax(np.abs(roots))]
            assert (abs(dominant.imag) > 1e-6) == complex_dominant, (d, a)
            assert (np.abs(roots).max() < 1) == inside, (d, a)
