"""Scenario files: every problem loads, seed 002's pixels are reproduced, and every kind of bad
field is reported with its dotted name and its value."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

import mpcvs
import mpcvs.registry
from mpcvs import ScenarioError
from mpcvs.geometry import transform_points
from mpcvs.sim.loader import scenario_from_dict

PROBLEMS = sorted((Path(__file__).resolve().parent.parent / "problems").glob("*.toml"))

BASE = """
name = "base"
controllers = ["ibvs-current", "pbvs"]

[camera]
focal_length = 0.008
pixel_density = [102400, 102400]
principal_point = [512, 512]
width = 1024
height = 1024

[target]
shape = "square"
side = 0.2

[initial]
translation = [0.08, -0.06, 0.8]
rpy_deg = [0, 0, 50]

[desired]
translation = [0, 0, 0.5]

[simulation]
dt = 0.05
duration = 10.0
"""


def base() -> dict:
    return tomllib.loads(BASE)


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def error_of(data: dict) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, source="case.toml")
    return info.value


def assert_names(err: ScenarioError, field: str, value) -> None:
    assert err.field == field, str(err)
    assert err.value == value if not isinstance(value, np.ndarray) else np.array_equal(err.value, value)
    message = str(err)
    assert field in message and repr(err.value) in message, message


# --------------------------------------------------------------------------- shipped problems

@pytest.mark.parametrize("path", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_every_problem_file_loads(path):
    scenario = mpcvs.load_scenario(path)
    assert scenario.name == path.stem
    assert scenario.source == str(path)
    assert scenario.n_points >= 3
    for cMo in (scenario.initial_pose, scenario.desired_pose):
        assert transform_points(cMo, scenario.target_points)[:, 2].min() > 0
    assert scenario.camera.in_image(scenario.initial_pixels()).all()
    assert scenario.camera.in_image(scenario.desired_pixels()).all()
    registered = set(mpcvs.registry.CONTROLLERS)
    assert {mpcvs.registry.parse_spec(spec)[0] for spec in scenario.controllers} <= registered
    for spec in scenario.controllers:
        mpcvs.registry.make_controller(spec)  # every spec builds


def test_there_are_problem_files():
    assert {"seed002-four-points", "conundrum-pi", "conundrum-160", "pbvs-large-motion"} <= {p.stem for p in PROBLEMS}


def test_seed002_scenario_reproduces_the_seed_pixels_exactly(problems_dir):
    scenario = mpcvs.load_scenario(problems_dir / "seed002-four-points.toml")
    np.testing.assert_allclose(scenario.initial_pixels(), [[280, 469], [318, 524], [373, 486], [335, 431]],
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(scenario.desired_pixels(), [[412, 412], [412, 612], [612, 612], [612, 412]],
                               rtol=0, atol=1e-9)
    assert scenario.notes["initial_reprojection_px"] < 1e-9
    assert scenario.camera.fx == pytest.approx(819.2)
    # the goal is the square centred, fronto-parallel, 1 m away (seed 002: t = (0, 0, 1))
    np.testing.assert_allclose(scenario.desired_pose, mpcvs.pose([0, 0, 1.0]), rtol=0, atol=1e-9)


def test_square_general_matches_its_table(problems_dir):
    scenario = mpcvs.load_scenario(problems_dir / "square-general.toml")
    np.testing.assert_allclose(scenario.target_points, mpcvs.square_target(0.2), rtol=0, atol=0)
    np.testing.assert_allclose(scenario.initial_pose, mpcvs.pose([0.08, -0.06, 0.8], rpy_deg=[0, 0, 50]), rtol=0, atol=0)


def test_base_text_is_valid():
    scenario = scenario_from_dict(base())
    assert scenario.simulation.dt == 0.05 and scenario.controllers == ("ibvs-current", "pbvs")


# --------------------------------------------------------------------------- bad fields

def _pop(table, key):
    return lambda d: d[table].pop(key)


def _set(table, key, value):
    def mutate(d):
        d.setdefault(table, {})[key] = value
    return mutate


@pytest.mark.parametrize("mutate, field, value", [
    (_pop("camera", "width"), "camera.width", None),
    (_set("camera", "width", "1024"), "camera.width", "1024"),
    (_set("camera", "width", True), "camera.width", True),
    (_set("camera", "focal_length", "0.008"), "camera.focal_length", "0.008"),
    (_set("simulation", "dt", True), "simulation.dt", True),
    (_set("simulation", "dt", -0.01), "simulation.dt", -0.01),
    (_set("simulation", "duration", 0.0), "simulation.duration", 0.0),
    (_set("camera", "focal_length", 0.0), "camera.focal_length", 0.0),
    (_set("camera", "pixel_density", [102400, -1]), "camera.pixel_density", [102400, -1]),
    (_set("camera", "widht", 1024), "camera.widht", 1024),
    (_set("noise", "pixel_sdt", 0.5), "noise.pixel_sdt", 0.5),
    (_set("noise", "pixel_std", -0.5), "noise.pixel_std", -0.5),
    (_set("noise", "seed", 1.5), "noise.seed", 1.5),
    (_set("target", "side", -0.2), "target.side", -0.2),
    (_set("initial", "rpy_deg", [0, 0]), "initial.rpy_deg", [0, 0]),
    (_set("initial", "rpy_deg", [0, 0, True]), "initial.rpy_deg", [0, 0, True]),
    (_set("constraints", "soft", ["fvo"]), "constraints.soft", ["fvo"]),
    (_set("constraints", "margin_px", -1.0), "constraints.margin_px", -1.0),
    (_set("constraints", "max_linear", 0.0), "constraints.max_linear", 0.0),
    (lambda d: d.__setitem__("nosie", {}), "nosie", {}),
    (lambda d: d.__setitem__("controllers", []), "controllers", []),
])
def test_bad_field_is_reported_with_its_name_and_value(mutate, field, value):
    data = base()
    mutate(data)
    assert_names(error_of(data), field, value)


def test_point_behind_the_camera_at_the_initial_pose_is_reported():
    data = base()
    data["initial"]["translation"] = [0.0, 0.0, -0.5]
    err = error_of(data)
    assert err.field == "initial"
    assert "behind the camera" in str(err)
    assert repr(err.value) in str(err)
    assert np.asarray(err.value)[2, 3] == -0.5


def test_pixels_that_no_pose_reproduces_are_reported():
    data = base()
    data["initial"] = {"pixels": [[100, 100], [900, 120], [500, 500], [520, 530]]}
    err = error_of(data)
    assert_names(err, "initial.pixels", [[100, 100], [900, 120], [500, 500], [520, 530]])
    assert "no pose" in str(err)


def test_pixels_that_a_pose_reproduces_give_that_pose():
    data = base()
    truth = mpcvs.pose([0.03, -0.02, 0.7], rpy_deg=[10, -5, 30])
    camera = mpcvs.PinholeCamera.from_physical(0.008, (102400, 102400), (512, 512), 1024, 1024)
    data["initial"] = {"pixels": camera.project(transform_points(truth, mpcvs.square_target(0.2))).tolist()}
    scenario = scenario_from_dict(data)
    np.testing.assert_allclose(scenario.initial_pose, truth, rtol=0, atol=1e-9)


def test_workspace_lower_not_below_upper_is_reported():
    data = base()
    data["constraints"] = {"workspace_lower": [0, 0, 0], "workspace_upper": [1, -1, 1]}
    err = error_of(data)
    assert err.field == "constraints.workspace_lower"
    assert err.value == [0, 0, 0]
    message = str(err)
    assert "workspace_upper" in message and "[1.0, -1.0, 1.0]" in message


def test_workspace_lower_without_upper_is_reported():
    data = base()
    data["constraints"] = {"workspace_lower": [0, 0, 0]}
    err = error_of(data)
    assert err.field == "constraints.workspace_upper"


def test_malformed_toml_is_reported_with_the_file(tmp_path):
    path = write(tmp_path, BASE.replace("width = 1024", "width = = 1024"))
    with pytest.raises(ScenarioError) as info:
        mpcvs.load_scenario(path)
    err = info.value
    assert err.field == "<file>" and err.value == str(path)
    assert "not valid TOML" in str(err) and str(path) in str(err)


def test_missing_file_is_reported(tmp_path):
    with pytest.raises(ScenarioError, match="cannot be read"):
        mpcvs.load_scenario(tmp_path / "nothing.toml")


def test_loaded_file_errors_name_the_source(tmp_path):
    path = write(tmp_path, BASE.replace("width = 1024", "widht = 1024"))
    with pytest.raises(ScenarioError) as info:
        mpcvs.load_scenario(path)
    # the typo makes width missing, which is read (and reported) before unknown fields are checked
    assert info.value.field == "camera.width" and info.value.value is None
    assert info.value.source == str(path) and str(path) in str(info.value)


def test_scenario_built_in_python_validates_the_same_way(seed002_camera):
    square = mpcvs.square_target(0.2)
    with pytest.raises(ScenarioError) as info:
        mpcvs.Scenario(name="behind", camera=seed002_camera, target_points=square,
                       initial_pose=mpcvs.pose([0, 0, -0.5]), desired_pose=mpcvs.pose([0, 0, 0.5]))
    assert info.value.field == "initial" and "behind the camera" in str(info.value)
    with pytest.raises(ScenarioError) as info:
        mpcvs.Scenario(name="behind", camera=seed002_camera, target_points=square,
                       initial_pose=mpcvs.pose([0, 0, 0.5]), desired_pose=mpcvs.pose([0, 0, -0.5]))
    assert info.value.field == "desired"
    with pytest.raises(ScenarioError, match="target.points"):
        mpcvs.Scenario(name="two", camera=seed002_camera, target_points=square[:2],
                       initial_pose=mpcvs.pose([0, 0, 0.5]), desired_pose=mpcvs.pose([0, 0, 0.5]))
    not_rotation = mpcvs.pose([0, 0, 0.5])
    not_rotation[0, 0] = 2.0
    with pytest.raises(ScenarioError, match="not a rotation"):
        mpcvs.Scenario(name="bad", camera=seed002_camera, target_points=square,
                       initial_pose=not_rotation, desired_pose=mpcvs.pose([0, 0, 0.5]))


def test_python_constraints_validate_like_the_file():
    with pytest.raises(mpcvs.ConfigurationError, match="workspace_lower"):
        mpcvs.Constraints(workspace_lower=(0, 0, 0), workspace_upper=(1, -1, 1))
    with pytest.raises(mpcvs.ConfigurationError, match="fvo"):
        mpcvs.Constraints(soft=("fvo",))
    with pytest.raises(mpcvs.ConfigurationError, match="z_min"):
        mpcvs.Constraints(z_min=0.0)


def test_scenario_errors_are_value_errors_of_the_package_family():
    err = error_of({k: v for k, v in base().items() if k != "camera"})
    assert err.field == "camera" and err.value is None
    assert isinstance(err, mpcvs.MpcvsError) and isinstance(err, ValueError)


def test_scenario_copy_with_changes_keeps_the_rest():
    scenario = scenario_from_dict(copy.deepcopy(base()))
    faster = scenario.with_changes(simulation=mpcvs.SimulationSettings(dt=0.01))
    assert faster.simulation.dt == 0.01
    np.testing.assert_array_equal(faster.initial_pose, scenario.initial_pose)
