"""What makes a sweep's runs cheap gives what the slower path gives: the plant's one compiled move
per period (the rig's step and the view at the state reached), a scenario's memo shared by the
samples' copies, the proportional law's step kept across resets on one task, the servo's finite
test of a command."""

from __future__ import annotations

import copy
import pickle
from pathlib import Path

import numpy as np
import pytest

from mpcvs.compiled import compiled
from mpcvs.constraints import Constraints
from mpcvs.registry import make_controller
from mpcvs.servo import finite
from mpcvs.sim import load_scenario, simulate
from mpcvs.world.plant import Plant, rig_step_function, rig_view_function
from test_rigs import RIGS, _random_state

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"


@pytest.mark.parametrize("name", sorted(RIGS))
def test_one_move_is_the_step_then_the_view(name: str) -> None:
    """Plant.apply's fused call equals the rig's step Function, then its view Function at the state
    reached, evaluated separately (the view read from the move, not evaluated again)."""
    rig, nominal = RIGS[name]
    step, view = compiled(rig_step_function, rig), compiled(rig_view_function, rig)
    rng = np.random.default_rng(7)
    for _ in range(5):
        x = _random_state(rig, nominal, rng)
        plant = Plant(rig, x, rig.control_space(Constraints(), 0.05))
        u = rng.uniform(-0.2, 0.2, plant.control.dimension)
        moved = plant._advance(plant.x, u, 0.05)
        expected = step(plant.x, u, 0.05)[0].copy()
        np.testing.assert_array_equal(moved, expected)
        wMc, jacobian, _ = plant._view(moved)  # read from the move
        outputs = view(expected)
        np.testing.assert_array_equal(wMc, outputs[0].reshape(4, 4, order="F"))
        np.testing.assert_array_equal(jacobian, outputs[1].reshape(jacobian.shape, order="F"))
        other = _random_state(rig, nominal, rng)  # any other state evaluates the view
        np.testing.assert_allclose(plant._view(other)[0], rig.camera_pose(other), rtol=0, atol=1e-12)


def test_a_scenarios_memo_follows_its_fields() -> None:
    """Shallow copies (a sweep's samples) share the memo; a field replaced by another object, a
    with_changes copy or an unpickled scenario computes again; a returned array is the caller's."""
    base = load_scenario(PROBLEMS / "square-general.toml")
    first = base.desired_pixels()
    first[:] = -1.0  # the caller's copy
    assert (base.desired_pixels() >= 0).all()
    sample = copy.copy(base)
    assert sample._memo is base._memo and sample._control_space() is base._control_space()
    moved = base.desired_pose.copy()
    moved[2, 3] += 0.1
    object.__setattr__(sample, "desired_pose", moved)  # a field that is another object
    np.testing.assert_allclose(sample.desired_pixels(), sample.camera.project(
        (moved[:3, :3] @ sample.target_points.T).T + moved[:3, 3]), rtol=1e-12)
    assert not np.allclose(sample.desired_pixels(), base.desired_pixels())
    changed = base.with_changes(desired_pose=moved)
    assert changed._memo is not base._memo
    np.testing.assert_array_equal(changed.desired_pixels(), sample.desired_pixels())
    restored = pickle.loads(pickle.dumps(base))
    assert restored._memo == {} and restored.name == base.name
    np.testing.assert_array_equal(restored.desired_pixels(), base.desired_pixels())


def test_a_scenarios_arrays_are_read_only_copies() -> None:
    """What the memo reads cannot change in place (a silently stale desired image otherwise): the
    scenario's arrays are read-only copies, the caller's own arrays stay writable and unshared."""
    base = load_scenario(PROBLEMS / "square-general.toml")
    points, pose = base.target_points.copy(), base.initial_pose.copy()
    scenario = base.with_changes(target_points=points, initial_pose=pose)
    for name in ("target_points", "initial_pose", "desired_pose", "target_twist"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(scenario, name)[0] = 0.0
    assert scenario.target_points is not points and points.flags.writeable and pose.flags.writeable
    points[0, 0] += 1.0  # the caller's array is not the scenario's
    np.testing.assert_array_equal(scenario.target_points, base.target_points)


def test_a_law_reset_on_the_same_task_keeps_its_step() -> None:
    """Runs of one controller on copies of a scenario (one task object) reuse its compiled step and
    record what a fresh controller records; another task builds its own."""
    base = load_scenario(PROBLEMS / "square-general.toml")
    shared = make_controller("ibvs-current")
    first = simulate(base, shared, conditioning=False)
    function = shared.step_function
    other = copy.copy(base)
    object.__setattr__(other, "initial_pose", first.wMc[len(first) // 3])  # start part of the way
    again = simulate(other, shared, conditioning=False)
    assert shared.step_function is function
    fresh = simulate(other, make_controller("ibvs-current"), conditioning=False)
    assert len(again) == len(fresh) and again.meta["outcome"] == fresh.meta["outcome"]
    for name in ("control", "pixels", "wMc", "error"):
        np.testing.assert_array_equal(getattr(again, name), getattr(fresh, name))
    simulate(base.with_changes(features=("points",)), shared, duration=0.1, conditioning=False)
    assert shared.step_function is not function  # a task object of its own


def test_the_finite_test_of_a_command() -> None:
    """Finite entries, including sums that overflow, pass; a NaN or an infinity anywhere fails."""
    assert finite(np.array([0.1, -2.0, 3.0])) and finite(np.zeros(0))
    assert finite(np.array([1e308, 1e308, -1e308]))  # the sum overflows, every entry is finite
    for bad in (np.nan, np.inf, -np.inf):
        for at in range(3):
            values = np.array([1.0, 2.0, 3.0])
            values[at] = bad
            assert not finite(values)
    assert not finite(np.array([np.inf, -np.inf]))


def test_the_step_time_percentiles_are_numpys() -> None:
    """The metrics' one-sort percentiles: the median exactly np.median's, the 95th np.percentile's
    (to rounding), on samples of every small size."""
    from mpcvs.sim.metrics import _percentile

    rng = np.random.default_rng(5)
    assert _percentile(np.zeros(0), 50.0) == 0.0 and _percentile(np.zeros(0), 95.0) == 0.0
    assert np.isnan(_percentile(np.sort([1.0, np.nan, 2.0]), 50.0)) and np.isnan(_percentile(np.array([np.nan]), 95.0))
    for n in [*range(1, 30), 281]:
        values = rng.exponential(size=n) * rng.uniform(0.01, 10.0)
        ordered = np.sort(values)
        assert _percentile(ordered, 50.0) == float(np.median(values))
        np.testing.assert_allclose(_percentile(ordered, 95.0), np.percentile(values, 95), rtol=1e-13)
