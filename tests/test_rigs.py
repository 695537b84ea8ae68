"""Rig kinematics: J(x) against finite differences of wMc(x), NumPy against CasADi, the exact
step against a fine numerical integration, the mobile base against the unicycle's closed form."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mpcvs
import mpcvs.registry
from mpcvs.constraints import Constraints
from mpcvs.errors import ConfigurationError
from mpcvs.geometry import homogeneous, pose_inverse, rotation_from_rpy, se3_log
from mpcvs.rigs import EyeInHand, EyeToHand, FreeCamera, MobileBasePan, Rig, rig_class
from mpcvs.rigs.free import pose_state
from mpcvs.rigs.mobile import sinc
from mpcvs.robots import panda, planar_2r, ur5
from mpcvs.world.plant import Plant

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
CMO = homogeneous(rotation_from_rpy(0.1, -0.2, 0.3), np.array([0.05, -0.02, 1.0]))


def _rigs() -> dict[str, tuple[Rig, np.ndarray]]:
    """name -> (rig, a nominal state); the arms placed so that the camera sees the target at CMO."""
    q_ur5 = np.array([0.2, -1.2, 1.4, -1.7, -1.5, 0.3])
    q_panda = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    return {
        "free": (FreeCamera(), pose_state(pose_inverse(CMO))),
        "eye-in-hand": (EyeInHand.placed(panda(), "eye-in-hand", np.eye(4), q_panda, CMO), q_panda),
        "eye-to-hand": (EyeToHand.placed(ur5(), "eye-to-hand", homogeneous(np.eye(3), np.array([0.5, 0, 1.5])),
                                         q_ur5, CMO), q_ur5),
        "planar-2r": (EyeInHand.placed(planar_2r(), "eye-in-hand", np.eye(4), [0.3, 1.2], CMO), np.array([0.3, 1.2])),
        "mobile-base": (MobileBasePan.placed([0.3, -0.2, 0.4, 0.2], CMO), np.array([0.3, -0.2, 0.4, 0.2])),
    }


RIGS = _rigs()


def _random_state(rig: Rig, nominal: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    if isinstance(rig, FreeCamera):
        turn = homogeneous(rotation_from_rpy(*rng.uniform(-1, 1, 3)), rng.uniform(-1, 1, 3))
        return pose_state(turn)
    return nominal + rng.uniform(-0.3, 0.3, nominal.size)


def _relative_twist(rig: Rig, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
    """The camera twist (camera frame, relative to the target) by a central difference of the
    poses: log(cMo(x+) cMo(x-)^-1) read as the motion of a camera among static points."""
    after, before = rig.step(x, u, h), rig.step(x, -u, h)
    # the points move by cMo(x+) cMo(x-)^-1 = exp(-xi 2h) for a camera moving with xi
    motion = rig.camera_target(after) @ pose_inverse(rig.camera_target(before))
    return -se3_log(motion) / (2 * h)


@pytest.mark.parametrize("name", sorted(RIGS))
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1))
def test_camera_jacobian_is_the_derivative_of_the_poses(name: str, seed: int) -> None:
    rig, nominal = RIGS[name]
    rng = np.random.default_rng(seed)
    x = _random_state(rig, nominal, rng)
    nu = rig.control_space(Constraints(), 1.0).dimension
    u = rng.uniform(-1, 1, nu)
    xi = _relative_twist(rig, x, u, 1e-5)
    np.testing.assert_allclose(rig.camera_jacobian(x) @ u, xi, atol=1e-6)


@pytest.mark.parametrize("name", sorted(RIGS))
def test_numpy_and_casadi_evaluate_the_same_rig(name: str) -> None:
    rig, nominal = RIGS[name]
    rng = np.random.default_rng(3)
    nu = rig.control_space(Constraints(), 1.0).dimension
    xs, us = ca.SX.sym("x", rig.state_dimension), ca.SX.sym("u", nu)
    f = ca.Function("rig", [xs, us], [rig.step(xs, us, 0.1), rig.camera_pose(xs), rig.target_pose(xs),
                                      rig.camera_jacobian(xs), rig.point_motion(xs, ca.SX(nominal)),
                                      rig.workspace_point(xs)])
    for _ in range(5):
        x, u = _random_state(rig, nominal, rng), rng.uniform(-1, 1, nu)
        numeric = [rig.step(x, u, 0.1), rig.camera_pose(x), rig.target_pose(x), rig.camera_jacobian(x),
                   rig.point_motion(x, nominal), rig.workspace_point(x)]
        for got, want in zip(f(x, u), numeric):
            np.testing.assert_allclose(np.asarray(got).reshape(np.shape(want)), want, atol=1e-12)


@pytest.mark.parametrize("name", sorted(RIGS))
def test_the_step_is_the_exact_integral_of_the_held_control(name: str) -> None:
    """The step over 0.2 s against 2000 substeps of RK4 of the camera twist J(x)u on the pose."""
    rig, nominal = RIGS[name]
    rng = np.random.default_rng(11)
    x = _random_state(rig, nominal, rng)
    nu = rig.control_space(Constraints(), 1.0).dimension
    u = rng.uniform(-1, 1, nu)
    pose, y, n, dt = rig.camera_target(x), x.copy(), 2000, 0.2
    h = dt / n
    for _ in range(n):  # the state by RK4 of its rate, from the step's own derivative at 0
        def rate(state: np.ndarray) -> np.ndarray:
            return (rig.step(state, u, 1e-7) - rig.step(state, u, -1e-7)) / 2e-7
        k1 = rate(y)
        k2 = rate(y + h / 2 * k1)
        k3 = rate(y + h / 2 * k2)
        k4 = rate(y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    exact = rig.step(x, u, dt)
    np.testing.assert_allclose(rig.camera_target(exact), rig.camera_target(y), atol=2e-6)
    assert not np.allclose(rig.camera_target(exact), pose)  # it did move


def test_mobile_base_step_is_the_unicycle_closed_form() -> None:
    rig = MobileBasePan(np.eye(4))
    rng = np.random.default_rng(5)
    for omega in [0.8, -0.3, 1e-3, 1e-6, 0.0]:
        x = np.array([*rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi), 0.1])
        v, pan_rate, dt = 0.4, -0.2, 0.5
        moved = rig.step(x, np.array([v, omega, pan_rate]), dt)
        theta1 = x[2] + omega * dt
        if abs(omega) > 1e-9:
            expect_xy = x[:2] + v / omega * np.array([np.sin(theta1) - np.sin(x[2]), np.cos(x[2]) - np.cos(theta1)])
        else:
            expect_xy = x[:2] + v * dt * np.array([np.cos(x[2]), np.sin(x[2])])
        np.testing.assert_allclose(moved, [*expect_xy, theta1, 0.1 + pan_rate * dt], atol=1e-12)


def test_sinc_is_smooth_through_zero_in_both_back_ends() -> None:
    a = ca.SX.sym("a")
    f = ca.Function("f", [a], [sinc(a), ca.jacobian(sinc(a), a)])
    for value in [0.0, 1e-8, 9.9e-5, 1.01e-4, 0.3]:
        s, ds = (float(v) for v in f(value))
        expect = 1.0 if value == 0 else np.sin(value) / value
        assert s == pytest.approx(expect, rel=1e-15) and float(sinc(np.float64(value))) == pytest.approx(expect, rel=1e-15)
        # d/da sin(a)/a = -a/3 + a^3/30 - ... (the quotient rule cancels below 1e-3)
        expect_ds = -value / 3 + value ** 3 / 30 if value < 1e-3 else (value * np.cos(value) - np.sin(value)) / value ** 2
        assert ds == pytest.approx(expect_ds, rel=1e-6, abs=1e-12)  # the quotient rule loses ~1e-8 just above the switch
        assert np.isfinite(ds)


def test_the_mobile_base_cannot_slide_sideways() -> None:
    """The nonholonomic constraint: the base's velocity is along its heading, whatever u."""
    rig = MobileBasePan(np.eye(4))
    x = np.array([0.0, 0.0, 0.7, -0.4])
    for u in np.random.default_rng(2).uniform(-1, 1, (5, 3)):
        moved = rig.step(x, u, 1e-6)
        velocity = (moved[:2] - x[:2]) / 1e-6
        side = np.array([-np.sin(x[2]), np.cos(x[2])])
        assert abs(velocity @ side) < 1e-6


def test_plant_saturates_and_stops_the_pan_at_its_limit() -> None:
    rig = MobileBasePan(np.eye(4), pan_upper=0.5)
    dt = 0.1
    plant = Plant(rig, [0, 0, 0, 0.49], rig.control_space(Constraints(), dt))
    previous = np.array([0.5, 0.0, 0.8])
    applied, twist, clipped = plant.apply(np.array([2.0, 0.0, 0.8]), previous, dt)
    assert clipped and plant._velocity_clipped  # v scaled into its 0.5 m/s box, the direction kept
    assert plant.x[3] == pytest.approx(0.5)  # the pan stopped at its limit
    assert applied[2] == pytest.approx(0.1)  # the rate it had: 0.01 rad in 0.1 s
    assert plant._contact.tolist() == [False, False, False, True]
    np.testing.assert_allclose(twist, rig.camera_jacobian(np.array([0, 0, 0, 0.49])) @ applied)


def test_rig_lookup_by_name_and_bad_names() -> None:
    assert rig_class("mobile-base") is MobileBasePan
    assert rig_class("mpcvs.rigs:FreeCamera") is FreeCamera
    with pytest.raises(ConfigurationError, match="rig.kind = 'tank'"):
        rig_class("tank")
    with pytest.raises(ConfigurationError, match="not a mpcvs Rig"):
        rig_class("numpy:ndarray")
    with pytest.raises(ConfigurationError, match="rig.max_speed"):
        MobileBasePan(np.eye(4), max_speed=-1.0)


class _TwistOnly(mpcvs.Controller):
    """A user's controller that commands the camera twist and maps nothing through J(x)^+."""

    name = "twist-only"

    def reset(self, task):
        self.check_rig(task)

    def step(self, observation):
        return mpcvs.Command(control=np.zeros(6))


def test_a_twist_only_controller_says_once_why_it_cannot_serve_a_rig() -> None:
    """Every classical law maps its twist through J(x)^+ (tests/test_laws_on_rigs.py); a controller
    that does not is refused by Controller.check_rig, naming itself and the rig."""
    scenario = mpcvs.load_scenario(PROBLEMS / "planar-2r-seed002.toml")
    task = scenario.servo_task(scenario.camera)
    assert mpcvs.registry.make_controller("partitioned").serves(task.rig) == ""
    assert "commanded by its own control" in _TwistOnly().serves(task.rig)
    with pytest.raises(ConfigurationError, match="controller 'twist-only' cannot serve the eye-in-hand rig"):
        _TwistOnly().reset(task)



@pytest.mark.parametrize("spec", ["pbvs", "switched", "2.5d"])
def test_the_other_proportional_laws_servo_an_arm_through_its_jacobian(spec: str) -> None:
    """PBVS, the switched IBVS/PBVS law and 2.5D on seed 002's planar arm: through J(x)^+ the
    8 x 2 (or 6 x 2) feature Jacobian is inverted in joint space, and the reachable goal is reached
    (the pose features' error vanishes with the image error)."""
    scenario = mpcvs.load_scenario(PROBLEMS / "planar-2r-seed002.toml")
    run = mpcvs.simulate(scenario, mpcvs.registry.make_controller(spec))
    assert run.meta["outcome"] == "converged", run.meta["message"]
    np.testing.assert_allclose(run.joints[-1], [0.5, 0.9], atol=2e-3)
