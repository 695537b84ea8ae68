"""The plant's per-step fast paths give what the rig's own methods give: the compiled view
(camera pose, Jacobian, target) and the braking shortcut far from a limit."""

from __future__ import annotations

import numpy as np
import pytest

from mpcvs.constraints import Constraints
from mpcvs.robots import panda
from mpcvs.robots.joints import braking_speed
from mpcvs.world.plant import Plant
from test_rigs import RIGS, _random_state


@pytest.mark.parametrize("name", sorted(RIGS))
def test_the_compiled_view_is_the_rigs_own_evaluation(name: str) -> None:
    rig, nominal = RIGS[name]
    rng = np.random.default_rng(19)
    for _ in range(5):
        x = _random_state(rig, nominal, rng)
        plant = Plant(rig, x, rig.control_space(Constraints(), 0.05))
        np.testing.assert_allclose(plant.camera_pose(), rig.camera_pose(x), rtol=0, atol=1e-12)
        np.testing.assert_allclose(plant.target_pose(), rig.target_pose(x), rtol=0, atol=1e-12)
        np.testing.assert_allclose(plant.camera_jacobian(), rig.camera_jacobian(x), rtol=0, atol=1e-12)


def _direct_brake(plant: Plant, x: np.ndarray, rate: np.ndarray, dt: float) -> np.ndarray:
    """The braking clip written out (module docstring of mpcvs.world.plant, step 2), no shortcut."""
    joints = plant.rig.joint_range
    s, c = list(joints.state), list(joints.control)
    acceleration = plant.control.rate[c] / dt
    out = rate.copy()
    out[c] = np.clip(rate[c], -braking_speed(x[s] - joints.lower, acceleration, dt),
                     braking_speed(joints.upper - x[s], acceleration, dt))
    return out


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.2])
def test_braking_far_from_the_limits_is_the_full_formula(dt: float) -> None:
    rig, nominal = RIGS["eye-in-hand"]
    plant = Plant(rig, nominal, rig.control_space(Constraints(), dt))
    lower, upper = panda().limits.lower, panda().limits.upper
    rng = np.random.default_rng(23)
    skipped = slowed = 0
    for _ in range(400):
        # states from deep inside the range to the limits themselves, rates up to past the bound
        x = np.clip(rng.uniform(lower - 0.05, upper + 0.05), lower, upper)
        if rng.uniform() < 0.5:
            x = np.where(rng.uniform(size=x.size) < 0.5, lower, upper) + rng.uniform(-0.3, 0.3, x.size)
            x = np.clip(x, lower, upper)
        rate = rng.uniform(-1.2, 1.2, x.size) * plant.control.bound
        applied = rate.copy()
        flags = plant._brake(x, applied, dt)
        np.testing.assert_array_equal(applied, _direct_brake(plant, x, rate, dt))
        far = plant._braking_for(dt)[1]
        skipped += bool((np.minimum(upper - x, x - lower) >= far).all() and (np.abs(rate) <= plant.control.bound).all())
        slowed += bool(flags.any())
    assert skipped > 10 and slowed > 50  # both paths taken
