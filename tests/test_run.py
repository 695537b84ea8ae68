"""Run records (save/load, atomic writes) and run metrics recomputed independently from the arrays."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import mpcvs
from mpcvs import IBVS, PBVS, Constraints, MpcvsError, Run
from mpcvs.controller import Command, Controller
from mpcvs.sim.metrics import compute_metrics, metrics_table
from mpcvs.sim.run import jsonable, write_atomic


class ConstantTwist(Controller):
    name = "constant"

    def __init__(self, twist):
        self.twist = np.asarray(twist, dtype=float)

    def reset(self, task):
        pass

    def step(self, observation):
        return Command(control=self.twist.copy())


def leftovers(folder, keep):
    return sorted(p.name for p in folder.iterdir() if p.name not in keep)


@pytest.fixture
def ibvs_run(square_scenario):
    return mpcvs.simulate(square_scenario(initial=((0.08, -0.06, 0.8), (5, -5, 50)), desired=((0, 0, 0.5), (0, 0, 0)),
                                          duration=20.0), IBVS())


# --------------------------------------------------------------------------- save / load

def test_save_load_round_trip(tmp_path, ibvs_run):
    npz, js = ibvs_run.save(tmp_path / "run")
    assert npz.name == "run.npz" and js.name == "run.json"
    loaded = Run.load(tmp_path / "run")
    assert loaded.fields == ibvs_run.fields
    for name in ibvs_run.fields:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(ibvs_run, name), err_msg=name)
        assert getattr(loaded, name).dtype == getattr(ibvs_run, name).dtype
    assert loaded.meta == json.loads(json.dumps(jsonable(ibvs_run.meta)))
    assert loaded.outcome == ibvs_run.outcome == "converged"
    document = json.loads(js.read_text())
    assert document["metrics"] == jsonable(compute_metrics(ibvs_run).as_dict())
    assert document["fields"] == list(ibvs_run.fields)
    assert compute_metrics(loaded) == compute_metrics(ibvs_run)
    # either file names the run
    assert len(Run.load(npz)) == len(Run.load(js)) == len(ibvs_run)


def test_infinite_limits_survive_the_json(tmp_path, ibvs_run):
    assert float(ibvs_run.meta["constraints"]["max_linear"]) == math.inf
    ibvs_run.save(tmp_path / "run")
    loaded = Run.load(tmp_path / "run")
    assert float(loaded.meta["constraints"]["max_linear"]) == math.inf
    assert loaded.meta == ibvs_run.meta  # the metadata reads the same before and after


def test_load_of_a_missing_run_raises_mpcvs_error(tmp_path):
    with pytest.raises(MpcvsError, match="cannot load run"):
        Run.load(tmp_path / "nothing")


def test_save_failing_midway_leaves_the_previous_files_and_no_temporary(tmp_path, ibvs_run, monkeypatch):
    npz, js = ibvs_run.save(tmp_path / "run")
    before = npz.read_bytes(), js.read_bytes()

    def broken(handle, **arrays):
        handle.write(b"PK\x03\x04 half an archive")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", broken)
    ibvs_run.meta["scenario"] = "changed"
    with pytest.raises(OSError, match="disk full"):
        ibvs_run.save(tmp_path / "run")
    assert (npz.read_bytes(), js.read_bytes()) == before
    assert leftovers(tmp_path, {"run.npz", "run.json"}) == []
    monkeypatch.undo()
    assert Run.load(tmp_path / "run").meta["scenario"] == "square"


@pytest.mark.parametrize("exception", [RuntimeError("boom"), KeyboardInterrupt()])
def test_write_atomic_failing_callback_keeps_the_previous_file(tmp_path, exception):
    target = tmp_path / "data.txt"
    write_atomic(target, lambda f: f.write("first version"), mode="w")

    def half(handle):
        handle.write("second ver")
        raise exception

    with pytest.raises(type(exception)):
        write_atomic(target, half, mode="w")
    assert target.read_text() == "first version"
    assert leftovers(tmp_path, {"data.txt"}) == []
    write_atomic(target, lambda f: f.write("third version"), mode="w")
    assert target.read_text() == "third version"
    assert leftovers(tmp_path, {"data.txt"}) == []


def test_jsonable_converts_numpy_and_non_finite_numbers():
    value = {"a": np.arange(3), "b": (np.float64(1.5), np.int64(2)), "c": [math.inf, -math.inf, math.nan],
             "d": np.bool_(True), 3: None}
    assert jsonable(value) == {"a": [0, 1, 2], "b": [1.5, 2], "c": ["inf", "-inf", "nan"], "d": True, "3": None}
    with pytest.raises(TypeError):
        jsonable({"x": object()})


# --------------------------------------------------------------------------- metrics

def test_metrics_of_a_converged_run_against_the_arrays(ibvs_run, square_scenario):
    run, m = ibvs_run, compute_metrics(ibvs_run)
    positions = run.wMc[:, :3, 3]
    assert m.path_length == pytest.approx(sum(np.linalg.norm(positions[k + 1] - positions[k])
                                              for k in range(len(run) - 1)), rel=1e-12)
    applied = run.twist[:-1]
    assert m.peak_linear_speed == pytest.approx(max(np.linalg.norm(t[:3]) for t in applied), rel=1e-12)
    assert m.peak_angular_speed == pytest.approx(max(np.linalg.norm(t[3:]) for t in applied), rel=1e-12)
    assert m.steps == len(run) - 1
    assert m.converged and m.time_to_converge == pytest.approx(run.time[-1])
    desired = np.asarray(run.meta["desired_pixels"])
    assert m.final_pixel_error == pytest.approx(np.linalg.norm(run.pixels[-1] - desired, axis=1).max(), rel=1e-9)
    assert m.final_pixel_error <= 0.5
    assert m.min_depth == pytest.approx(run.depths.min())
    assert m.border_violation_px == 0.0 and m.margin_violation_px == 0.0
    assert m.non_ok_steps == 0 and m.fallback_steps == 0
    assert m.twist_bound_excess == 0.0 and m.workspace_excess == 0.0
    # the twist change excess with no bound is 0, and the first change counts from rest
    assert m.twist_change_excess == 0.0


def test_pixel_error_column_is_the_largest_feature_distance(ibvs_run):
    desired = np.asarray(ibvs_run.meta["desired_pixels"])
    expected = np.linalg.norm(ibvs_run.pixels - desired[None], axis=2).max(axis=1)
    np.testing.assert_allclose(ibvs_run.pixel_error, expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize("vz, retreat, axial", [(-0.1, 0.2, 0.2), (0.1, 0.0, 0.2)])
def test_max_retreat_is_positive_backwards_along_the_initial_optical_axis(square_scenario, vz, retreat, axial):
    # a tilted camera, so that its optical axis is not the world z axis
    scenario = square_scenario(initial=((0.02, -0.01, 0.8), (20, -10, 30)), duration=2.0, tolerance_px=1e-9)
    run = mpcvs.simulate(scenario, ConstantTwist([0, 0, vz, 0, 0, 0.05]))
    assert run.outcome == "time_limit"
    m = compute_metrics(run)
    assert m.max_retreat == pytest.approx(retreat, abs=1e-12)
    assert m.max_axial_travel == pytest.approx(axial, rel=1e-12)
    assert m.path_length == pytest.approx(axial, rel=1e-12)
    assert m.peak_linear_speed == pytest.approx(abs(vz), rel=1e-15)
    assert m.peak_angular_speed == pytest.approx(0.05, rel=1e-15)


def test_border_and_margin_violation_of_a_run_that_leaves_the_image(problems_dir):
    scenario = mpcvs.load_scenario(problems_dir / "pbvs-large-motion.toml")
    scenario = scenario.with_changes(constraints=Constraints(margin_px=20.0))
    run = mpcvs.simulate(scenario, PBVS())
    assert run.outcome == "left_image"
    u, v = run.pixels[..., 0], run.pixels[..., 1]
    border = np.minimum(np.minimum(u, 1024 - u), np.minimum(v, 1024 - v)).min()
    assert border < 0
    m = compute_metrics(run)
    assert m.border_violation_px == pytest.approx(-border, rel=1e-12)
    assert m.margin_violation_px == pytest.approx(20.0 - border, rel=1e-12)


def test_margin_violation_of_a_run_that_stays_in_the_image(square_scenario):
    scenario = square_scenario(constraints=Constraints(margin_px=400.0))
    run = mpcvs.simulate(scenario, IBVS())
    u, v = run.pixels[..., 0], run.pixels[..., 1]
    border = np.minimum(np.minimum(u, 1024 - u), np.minimum(v, 1024 - v)).min()
    assert 0 < border < 400
    m = compute_metrics(run)
    assert m.border_violation_px == 0.0
    assert m.margin_violation_px == pytest.approx(400.0 - border, rel=1e-12)


def test_twist_bound_and_change_excess(square_scenario):
    """The law ignores the limits; the plant's drive saturates its commands (keeping their
    direction), so the applied twist keeps them and every saturated step is counted."""
    scenario = square_scenario(initial=((0.08, -0.06, 0.8), (5, -5, 50)),
                               constraints=Constraints(max_linear=0.01, max_angular_change=0.05))
    run = mpcvs.simulate(scenario, IBVS())
    commanded, applied = run.control[:-1], run.twist[:-1]
    m = compute_metrics(run)
    assert np.abs(commanded[:, :3]).max() > 0.05  # what the law asked for
    assert m.twist_bound_excess == pytest.approx(max(0.0, np.abs(applied[:, :3]).max() - 0.01), abs=1e-15)
    changes = np.diff(np.vstack([np.zeros(6), applied]), axis=0)
    assert m.twist_change_excess == pytest.approx(max(0.0, np.abs(changes[:, 3:]).max() - 0.05), abs=1e-15)
    assert m.twist_bound_excess < 1e-15 and m.twist_change_excess < 1e-15
    assert m.saturated_steps == int(run.saturated[:-1].sum()) > 0
    # each saturated command is the commanded one scaled (direction kept) ...
    k = int(np.argmax(run.saturated[:-1] & (np.abs(applied[:, :3]).max(axis=1) > 0.0099)))
    ratio = applied[k] / commanded[k]
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-9)


def test_workspace_excess(square_scenario):
    scenario = square_scenario(duration=2.0, tolerance_px=1e-9,
                               constraints=Constraints(workspace_lower=(-1, -1, -0.6), workspace_upper=(1, 1, 1)))
    run = mpcvs.simulate(scenario, ConstantTwist([0, 0, -0.1, 0, 0, 0]))
    m = compute_metrics(run)
    z = run.wMc[:, 2, 3]
    assert m.workspace_excess == pytest.approx(max(0.0, -0.6 - z.min()), rel=1e-9)
    assert m.workspace_excess > 0.05


def test_non_ok_steps_counts_the_singular_steps(problems_dir):
    run = mpcvs.simulate(mpcvs.load_scenario(problems_dir / "conundrum-pi.toml"), IBVS(interaction="mean"))
    m = compute_metrics(run)
    assert m.non_ok_steps == int(np.sum(run.status[:-1] != "ok"))
    assert m.non_ok_steps > 0


def test_metrics_table_has_one_row_per_run(square_scenario):
    scenario = square_scenario()
    runs = [mpcvs.simulate(scenario, law) for law in (IBVS(), IBVS(interaction="desired"), PBVS())]
    table = metrics_table(runs)
    lines = table.splitlines()
    assert len(lines) == 2 + len(runs)
    assert lines[0].split()[:2] == ["controller", "outcome"]
    for line, run in zip(lines[2:], runs):
        assert line.split()[0] == run.name
        assert line.split()[1] == run.outcome
    # Metrics objects are accepted too, and give the same table
    assert metrics_table([compute_metrics(r) for r in runs]) == table
    assert len(metrics_table([]).splitlines()) == 2
