"""Lookup by name: the scenario loader checks only the shape of ``controllers``, the registry
resolves the names when the controllers are built, naming the scenario field and the spec; one
mechanism (:mod:`mpcvs.names`) for controllers, feature sets, estimators and rigs, each kind with a
user's own ``module:Name`` (tests/user_objects.py) and the same error wording; ``mpcvs list``
prints all of them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import mpcvs
import user_objects
from mpcvs.cli import LOOKUPS, main
from mpcvs.errors import ConfigurationError, ScenarioError
from mpcvs.features import View, point_interaction_matrix, resolve_feature
from mpcvs.geometry import transform_points
from mpcvs.registry import make_comparison, make_controller
from mpcvs.rigs import rig_class
from mpcvs.sim.loader import scenario_from_dict

REPOSITORY = Path(__file__).resolve().parents[1]
SQUARE = REPOSITORY / "problems" / "square-general.toml"


def _data(controllers) -> dict:
    return {"camera": {"fx": 800.0, "fy": 800.0, "u0": 320.0, "v0": 240.0, "width": 640, "height": 480},
            "target": {"shape": "square", "side": 0.2}, "initial": {"translation": [0.03, -0.02, 0.8]},
            "desired": {"translation": [0.0, 0.0, 0.5]}, "controllers": controllers}


@pytest.mark.parametrize("controllers, words", [
    ([], ["non-empty list"]),
    ("ibvs-current", ["non-empty list"]),
    (["ibvs-current", ""], ["non-empty controller specs"]),
    (["ibvs-current", 3], ["non-empty controller specs"]),
    (["pbvs", "ibvs-current", "pbvs"], ["'pbvs' is given twice"]),
])
def test_the_loader_checks_the_shape_of_the_controllers_field(controllers, words):
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(_data(controllers), source="s.toml")
    assert info.value.field == "controllers" and info.value.value == controllers
    for word in words:
        assert word in str(info.value)


def test_an_unknown_controller_name_is_named_when_the_controllers_are_built():
    scenario = scenario_from_dict(_data(["ibvs-current", "ibvs-bogus:gain=2"]), source="s.toml")
    assert scenario.controllers == ("ibvs-current", "ibvs-bogus:gain=2")  # the loader does not resolve names
    with pytest.raises(ScenarioError) as info:
        make_comparison(scenario.controllers, field="controllers", source=scenario.source)
    assert info.value.field == "controllers" and info.value.value == "ibvs-bogus:gain=2"
    assert str(info.value).startswith("s.toml: field 'controllers' = 'ibvs-bogus:gain=2': unknown controller "
                                      "'ibvs-bogus'; available: ")
    with pytest.raises(ScenarioError, match=r"field 'controllers' = 'ibvs-mean:gian=2': .*gian"):
        make_comparison(["ibvs-mean:gian=2"], field="controllers")
    controllers, own_rate = make_comparison(["ibvs-current", "pbvs:gain=0.3"], field="controllers")
    assert [c.name for c in controllers] == ["ibvs-current", "pbvs:gain=0.3"] and own_rate == ["pbvs:gain=0.3"]


def test_the_command_line_names_the_scenario_field_of_a_bad_controller(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    text = SQUARE.read_text()
    assert 'controllers = ["ibvs-current"' in text
    bad.write_text(text.replace('controllers = ["ibvs-current"', 'controllers = ["ibvs-nope"'))
    assert isinstance(mpcvs.load_scenario(bad), mpcvs.Scenario)
    assert main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: field 'controllers' = 'ibvs-nope': unknown controller 'ibvs-nope'" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", [["compare", "--out", "{out}"], ["sweep", "--samples", "2", "--out", "{out}.csv"]])
def test_compare_and_sweep_name_the_scenario_field_of_a_bad_controller(tmp_path, capsys, command):
    bad = tmp_path / "bad.toml"
    bad.write_text(SQUARE.read_text().replace('controllers = ["ibvs-current"', 'controllers = ["ibvs-current:gian=2"'))
    out = tmp_path / "out"
    args = [command[0], str(bad), *(a.format(out=out) for a in command[1:])]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert f"{bad}: field 'controllers' = 'ibvs-current:gian=2': " in err and "gian" in err.split("gian=2': ")[1]
    assert not out.exists() and not Path(f"{out}.csv").exists()
    # a controller given on the command line is the command line's: no scenario field is named
    assert main([*args, "-c", "ibvs-nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown controller 'ibvs-nope'" in err and "field 'controllers'" not in err


# --------------------------------------------------------------------------- one mechanism, four kinds

@pytest.mark.parametrize("lookup, words", [
    (lambda: make_controller("nope"), "controller = 'nope': unknown controller 'nope'; available: "),
    (lambda: resolve_feature("nope"), "feature = 'nope': unknown feature set 'nope'; available: "),
    (lambda: mpcvs.Estimation(depth="nope"), "estimation.depth = 'nope': unknown depth estimator 'nope'; available: "),
    (lambda: mpcvs.Estimation(pose="nope"), "estimation.pose = 'nope': unknown pose estimator 'nope'; available: "),
    (lambda: rig_class("nope"), "rig.kind = 'nope': unknown rig 'nope'; available: "),
    (lambda: make_controller("no_such_module:Law"), "controller = 'no_such_module:Law': cannot import 'no_such_module'"),
    (lambda: resolve_feature("user_objects:Nothing"), "feature = 'user_objects:Nothing': module 'user_objects' has no"),
    (lambda: mpcvs.Estimation(depth="math:pi"), "estimation.depth = 'math:pi': 'math:pi' is not a class or a factory"),
    (lambda: resolve_feature("user_objects:GoalPose"), "feature = 'user_objects:GoalPose': GoalPose.__init__() missing"),
    (lambda: resolve_feature("user_objects:Forward"), "feature = 'user_objects:Forward': Forward is not a mpcvs FeatureSet"),
    (lambda: rig_class("user_objects:Centroid"), "rig.kind = 'user_objects:Centroid': not a mpcvs Rig subclass"),
])
def test_every_kind_is_looked_up_with_the_same_wording(lookup, words):
    with pytest.raises(ConfigurationError) as info:
        lookup()
    assert str(info.value).startswith(words), str(info.value)


def test_mpcvs_list_prints_every_registered_name_of_the_four_kinds(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    kinds = {title.split()[0] for title, _ in LOOKUPS}
    assert kinds == {"controllers", "feature", "depth", "pose", "rigs"}
    for title, registry in LOOKUPS:
        at = lines.index(f"{title} (or 'package.module:Name'):")
        for k, (name, entry) in enumerate(registry.items()):
            assert lines[at + 1 + k].split()[0] == name and lines[at + 1 + k].endswith(entry.description)
            assert entry.description and "\n" not in entry.description
    assert {"points", "true", "pnp", "mobile-base", "qp-mpc"} <= {line.split()[0] for line in lines if line.strip()}


def test_a_user_controller_by_module_name_with_keywords():
    controller = make_controller("user_objects:Forward:speed=0.02")
    assert isinstance(controller, user_objects.Forward) and controller.speed == 0.02
    assert controller.name == "user_objects:Forward:speed=0.02"
    scenario = scenario_from_dict(_data(["ibvs-current", "user_objects:Forward:speed=0.02"]))
    controllers, own_rate = make_comparison(scenario.controllers, field="controllers")
    assert own_rate == ["user_objects:Forward:speed=0.02"]  # no gain: its own rate
    run = mpcvs.simulate(scenario, controllers[1], duration=0.5)
    assert np.allclose(run.twist[:-1], [0, 0, 0.02, 0, 0, 0])


def test_a_user_feature_set_by_module_name_in_a_scenario_with_options():
    scenario = scenario_from_dict({**_data(["ibvs-current"]), "task": {
        "features": ["user_objects:Centroid", {"name": "user_objects:Centroid", "weight": 2.0}]}})
    first, second = scenario.features
    assert isinstance(first, user_objects.Centroid) and first.weight == 1.0 and second.weight == 2.0
    p = transform_points(scenario.initial_pose, scenario.target_points)
    view = View(p[:, 0] / p[:, 2], p[:, 1] / p[:, 2], p[:, 2], scenario.initial_pose)
    np.testing.assert_allclose(first.value(view, view), [view.x.mean(), view.y.mean()], rtol=0, atol=1e-15)
    rows = point_interaction_matrix(view.x, view.y, view.z)
    np.testing.assert_allclose(first.interaction(view, view), [rows[0::2].mean(0), rows[1::2].mean(0)], atol=1e-14)
    with pytest.raises(ScenarioError, match=r"task\.features.*colour"):
        scenario_from_dict({**_data(["ibvs-current"]), "task": {"features": [{"name": "user_objects:Centroid",
                                                                               "colour": 1}]}})


def test_user_depth_and_pose_estimators_by_module_name():
    base = scenario_from_dict({**_data(["pbvs"]), "estimation": {"depth": "user_objects:ScaledDesiredDepth",
                                                                "pose": "user_objects:GoalPose"}})
    recorder = user_objects.Forward()
    run = mpcvs.simulate(base, recorder, duration=0.3)
    desired = transform_points(base.desired_pose, base.target_points)[:, 2]
    for depths, cMo in recorder.seen:
        np.testing.assert_allclose(depths, 1.25 * desired, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(cMo, mpcvs.pose([0, 0, 0.5]))
    assert run.meta["estimation"]["depth"] == "user_objects:ScaledDesiredDepth"
    # PBVS fed the goal pose believes it has arrived; fed PnP it moves
    fooled = mpcvs.simulate(base, mpcvs.PBVS(), duration=0.3)
    honest = mpcvs.simulate(base.with_changes(estimation=mpcvs.Estimation()), mpcvs.PBVS(), duration=0.3)
    assert np.abs(fooled.twist[0]).max() < 1e-12 < 1e-3 < np.abs(honest.twist[0]).max()


def test_a_user_rig_by_module_name_in_a_scenario():
    data = {**_data(["ibvs-current"]), "rig": {"kind": "user_objects:Slider", "initial_state": [0.0],
                                               "desired_state": [0.3]}}
    del data["desired"]
    scenario = scenario_from_dict(data)
    assert isinstance(scenario.rig, user_objects.Slider)
    run = mpcvs.simulate(scenario, make_controller("ibvs-current"), duration=20.0)
    assert run.meta["outcome"] == "converged", run.meta["message"]
    np.testing.assert_allclose(run.joints[-1], [0.3], atol=1e-3)
