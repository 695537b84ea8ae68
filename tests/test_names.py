"""Lookup by name: the scenario loader checks only the shape of ``controllers``, the registry
resolves the names when the controllers are built, naming the scenario field and the spec."""

from __future__ import annotations

from pathlib import Path

import pytest

import mpcvs
from mpcvs.cli import main
from mpcvs.errors import ScenarioError
from mpcvs.registry import make_comparison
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
