"""The feature-family scenarios of problems/: each loads, selects its feature set through
``[task] features`` (names or tables with options), and its classical run has the property its
description states; malformed feature tables are refused by name."""

from __future__ import annotations

import numpy as np
import pytest

import mpcvs
from mpcvs.errors import ScenarioError
from mpcvs.features import DecoupledMoments, EllipseFeatures, Lines, PolarPoints
from mpcvs.geometry import pose_inverse
from mpcvs.sim.loader import scenario_from_dict


def ibvs_run(problems_dir, name: str) -> tuple[mpcvs.Scenario, mpcvs.Run]:
    scenario = mpcvs.load_scenario(problems_dir / f"{name}.toml")
    return scenario, mpcvs.simulate(scenario, mpcvs.IBVS(gain=1.0))


@pytest.mark.parametrize("name", ["circle-ellipse", "sphere-ellipse"])
def test_ellipse_scenarios_servo_the_true_ellipse_to_its_goal(problems_dir, name):
    scenario, run = ibvs_run(problems_dir, name)
    (feature,) = scenario.features
    assert isinstance(feature, EllipseFeatures)
    goal = feature.shape.ellipse(scenario.desired_pose)
    errors = [np.abs(feature.shape.ellipse(pose_inverse(wMc)) - goal).max() for wMc in run.wMc]
    assert errors[-1] < 1e-3 * errors[0] if name == "circle-ellipse" else errors[-1] < 3e-3 * errors[0]
    assert run.meta["outcome"] == "time_limit"  # the features leave degrees of freedom free
    # a sphere's image has 3 degrees of freedom: its 5 x 6 matrix has the rank 3 the feature declares,
    # which the compiled step inverts at that rank (ok, not a singularity)
    assert (run.status[:-1] == mpcvs.Status.OK).all()


def test_the_circle_scenario_samples_the_contour(problems_dir):
    scenario = mpcvs.load_scenario(problems_dir / "circle-ellipse.toml")
    assert scenario.n_points == 8
    np.testing.assert_allclose(np.linalg.norm(scenario.target_points, axis=1), 0.1)


@pytest.mark.parametrize("name, kind", [("moments-decoupled-160", DecoupledMoments), ("lines-general", Lines),
                                        ("polar-160", PolarPoints)])
def test_point_based_family_scenarios_converge(problems_dir, name, kind):
    scenario, run = ibvs_run(problems_dir, name)
    assert isinstance(scenario.features[0], kind)
    assert run.converged
    if name != "lines-general":  # a rotation about the optical axis: no retreat
        assert np.abs(run.camera_positions - run.camera_positions[0]).max() < 1e-3


def test_feature_tables_are_checked_by_name():
    base = {"camera": {"fx": 800.0, "fy": 800.0, "u0": 512.0, "v0": 512.0, "width": 1024, "height": 1024},
            "target": {"shape": "circle", "radius": 0.1},
            "initial": {"translation": [0, 0, 0.8]}, "desired": {"translation": [0, 0, 0.6]}}
    scenario = scenario_from_dict({**base, "task": {"features": [{"name": "ellipse-circle", "radius": 0.1}]}})
    assert scenario.features[0].shape.radius == 0.1
    for features, match in (([{"name": "ellipse-circle", "radius": -1.0}], "radius"),
                            ([{"name": "nothing"}], "unknown feature set 'nothing'"),
                            ([{"name": "ellipse-circle", "colour": 1}], "colour"),
                            ([{"radius": 0.1}], "features")):
        with pytest.raises(ScenarioError, match=match):
            scenario_from_dict({**base, "task": {"features": features}})
    with pytest.raises(ScenarioError, match="samples"):
        scenario_from_dict({**base, "target": {"shape": "circle", "radius": 0.1, "samples": 2}})


@pytest.mark.parametrize("name", ["moments-decoupled-160", "polar-160"])
def test_polar_points_and_decoupled_moments_turn_in_place_on_generated_rolls(problems_dir, name):
    """README: polar points and decoupled moments turn in place on the conundrum -- not only at the
    shipped 160 degrees: the scenario's target scaled by 0.7-1.3, at 0.4-1 m, turned by 30-175
    degrees either way about the optical axis (fixed seed); IBVS (gain 1) on the family converges
    and the camera does not translate."""
    base = mpcvs.load_scenario(problems_dir / f"{name}.toml")
    rng = np.random.default_rng(7)
    for _ in range(4):
        scale, z, turn = rng.uniform(0.7, 1.3), rng.uniform(0.4, 1.0), rng.choice([-1, 1]) * rng.uniform(30, 175)
        scenario = base.with_changes(target_points=base.target_points * scale,
                                     initial_pose=mpcvs.pose([0, 0, z], rpy_deg=[0, 0, turn]),
                                     desired_pose=mpcvs.pose([0, 0, z]))
        run = mpcvs.simulate(scenario, mpcvs.IBVS(gain=1.0))
        assert run.converged, (scale, z, turn, run.meta["message"])
        assert np.abs(run.camera_positions - run.camera_positions[0]).max() < 1e-3, (scale, z, turn)
