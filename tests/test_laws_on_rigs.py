"""Every twist law on every rig (issue 23 item 2): on a rig commanded by its own control, a law's
camera twist xi becomes u = J(x)^+ xi (mpcvs/laws/through_rig.py), checked here against NumPy's
least squares of the rig's Jacobian on the same observation; the closed loop converges on the
mobile base and on a Panda eye-in-hand task, and no classical law refuses a rig."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import mpcvs
from mpcvs import Observation, Status
from mpcvs.geometry import transform_points
from mpcvs.laws.through_rig import TwistLaw
from mpcvs.registry import make_controller
from panda_tasks import panda_task

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
#: Every law that computes a camera twist and maps it through J(x)^+ (not the (L J)^+ path of the
#: proportional laws), with the scenario whose target it needs.
TWIST_LAWS = {"partitioned": "seed002-four-points", "switched": "seed002-four-points",
              "ibvs-potential": "seed002-four-points", "ibvs-potential-desired": "seed002-four-points",
              "jacobian-broyden": "seed002-four-points", "jacobian-rls": "seed002-four-points",
              "gauss-newton": "seed002-four-points", "adaptive-homography": "seed002-four-points",
              "adaptive-ibvs": "seed002-four-points", "robust-quaternion": "seed002-four-points",
              "ibvs-current:inversion=transpose": "seed002-four-points",
              "ibvs-current:smooth_start=2.0": "seed002-four-points",
              "adaptive-vanishing": "vanishing-box", "robust-quaternion-vp": "vanishing-box"}
RIGS = ("panda-eye-in-hand-joint-limit", "mobile-base-approach")


def _scenario(name: str) -> mpcvs.Scenario:
    return mpcvs.load_scenario(PROBLEMS / f"{name}.toml")


def _observation(scenario: mpcvs.Scenario, joints: np.ndarray | None, n_controls: int) -> Observation:
    """The ideal observation of ``scenario``'s initial view at t = 0.5 s (a smooth start has begun),
    with the rig's readings ``joints``."""
    points = transform_points(scenario.initial_pose, scenario.target_points)
    return Observation(time=0.5, pixels=scenario.camera.project(points), depths=points[:, 2].copy(),
                       cMo=scenario.initial_pose.copy(), points=points, wMc=np.eye(4),
                       previous_control=np.zeros(n_controls), visible=np.ones(len(points), bool), joints=joints)


def _rig_state(rig_scenario: mpcvs.Scenario, middle: bool) -> np.ndarray:
    rig = rig_scenario.rig
    x = np.array(rig_scenario.start_state(), float)
    limits = rig.joint_range
    if middle and limits is not None:
        x[list(limits.state)] = 0.5 * (limits.lower + limits.upper)
    return x


def _saturated(u: np.ndarray, bound: np.ndarray) -> np.ndarray:
    return u / max(1.0, float(np.max(np.abs(u) / bound)))


@pytest.mark.parametrize("rig_name", RIGS)
@pytest.mark.parametrize("spec", sorted(TWIST_LAWS))
def test_the_command_is_the_pseudo_inverse_of_the_rig_jacobian_on_the_law_twist(spec: str, rig_name: str) -> None:
    """(a) u = sat(J(x)^+ xi), xi the twist the same law computes on the free camera from the same
    observation, J(x) the rig's Jacobian in NumPy and its pseudo-inverse by np.linalg.lstsq (a
    Panda state in the middle of the joint ranges: the limit avoidance is inactive there)."""
    law_scenario, rig_scenario = _scenario(TWIST_LAWS[spec]), _scenario(rig_name)
    free_task = law_scenario.servo_task(law_scenario.camera)
    rig_task = rig_scenario.servo_task(rig_scenario.camera)
    task = replace(free_task, rig=rig_task.rig, control=rig_task.control)
    x = _rig_state(rig_scenario, middle=True)
    law, twin = make_controller(spec), make_controller(spec)
    assert law.serves(task.rig) == ""
    law.reset(task)
    twin.reset(TwistLaw.twist_task(task))
    expected_twist = twin.step(_observation(law_scenario, None, 6))
    command = law.step(_observation(law_scenario, x, task.control.dimension))
    xi = np.asarray(expected_twist.control, float)
    assert np.isfinite(xi).all() and np.abs(xi).max() > 1e-6, expected_twist.message  # a real twist
    jacobian = np.asarray(task.rig.camera_jacobian(x), float)
    u = _saturated(np.linalg.lstsq(jacobian, xi, rcond=None)[0], task.control.bound)
    assert command.control.shape == (task.control.dimension,)
    assert command.status == expected_twist.status == Status.OK, command.message
    np.testing.assert_allclose(command.control, u, rtol=1e-8, atol=1e-10)


def test_near_a_joint_limit_the_avoidance_stays_in_the_null_space_of_the_panda() -> None:
    """At a generated Panda start with joints 0.06-0.1 rad inside a limit (tests/panda_tasks.py,
    inside the activation band) the command differs from J^+ xi by a null-space motion only: the
    camera twist J u is xi (times the saturation's scale), and the limit avoidance acts."""
    law_scenario, rig_scenario = _scenario("seed002-four-points"), panda_task(0)
    rig_task = rig_scenario.servo_task(rig_scenario.camera)
    task = replace(law_scenario.servo_task(law_scenario.camera), rig=rig_task.rig, control=rig_task.control)
    x = _rig_state(rig_scenario, middle=False)
    limits = task.rig.joint_range
    law, twin = make_controller("partitioned"), make_controller("partitioned")
    law.reset(task)
    twin.reset(TwistLaw.twist_task(task))
    xi = twin.step(_observation(law_scenario, None, 6)).control
    u = law.step(_observation(law_scenario, x, 7)).control
    jacobian = np.asarray(task.rig.camera_jacobian(x), float)
    scale = np.linalg.norm(xi) / np.linalg.norm(jacobian @ u)
    assert scale >= 1 - 1e-9
    np.testing.assert_allclose(jacobian @ u * scale, xi, rtol=1e-7, atol=1e-9)
    band = 0.1 * (limits.upper - limits.lower)
    near = (x[list(limits.state)] > limits.upper - band) | (x[list(limits.state)] < limits.lower + band)
    assert near.any()
    assert np.abs(u * scale - np.linalg.pinv(jacobian) @ xi).max() > 1e-6  # the avoidance term


def test_a_singular_rig_is_reported_with_a_finite_least_squares_command() -> None:
    """The Panda at q = 0 (arm stretched: J(x) of rank 5): status singular_interaction, the
    truncated-SVD control, finite."""
    law_scenario, rig_scenario = _scenario("seed002-four-points"), _scenario("panda-eye-in-hand-joint-limit")
    rig_task = rig_scenario.servo_task(rig_scenario.camera)
    task = replace(law_scenario.servo_task(law_scenario.camera), rig=rig_task.rig, control=rig_task.control)
    x = np.zeros(7)
    jacobian = np.asarray(task.rig.camera_jacobian(x), float)
    sigma = np.linalg.svd(jacobian, compute_uv=False)
    assert sigma[5] <= 1e-6 * sigma[0]  # the case is singular
    law = make_controller("ibvs-potential")
    law.reset(task)
    command = law.step(_observation(law_scenario, x, 7))
    assert command.status == Status.SINGULAR and "camera Jacobian" in command.message
    assert np.isfinite(command.control).all() and command.control.any()
    assert np.all(np.abs(command.control) <= task.control.bound * (1 + 1e-12))


def test_a_missing_joint_reading_gives_a_zero_command_and_a_status() -> None:
    law_scenario, rig_scenario = _scenario("seed002-four-points"), _scenario("mobile-base-approach")
    rig_task = rig_scenario.servo_task(rig_scenario.camera)
    task = replace(law_scenario.servo_task(law_scenario.camera), rig=rig_task.rig, control=rig_task.control)
    law = make_controller("partitioned")
    assert law.needs(task) == {"depth", "joints"}
    law.reset(task)
    command = law.step(_observation(law_scenario, None, 3))
    assert command.status == Status.INVALID_INPUT and not command.control.any() and command.control.shape == (3,)


def test_every_classical_law_serves_the_rigs() -> None:
    """No per-law refusal is left (a user's controller without the map: tests/test_rigs.py)."""
    for name in RIGS:
        rig = _scenario(name).rig
        for spec in (*TWIST_LAWS, "ibvs-current", "pbvs", "2.5d"):
            assert make_controller(spec).serves(rig) == "", (spec, name)


#: The laws whose closed loop through J(x)^+ does not converge in the scenario's time, and why.
SLOW = {"ibvs-current:inversion=transpose": "the transpose law's rate is set by the singular values of L J",
        "adaptive-homography": "seed 003's V-A law with k_v = 0.5 moves point i on a straight line, slowly"}


def _closed_loop(scenario: mpcvs.Scenario, spec: str) -> None:
    """Converged, or (a law of SLOW) the time limit reached with the error reduced (by a fifth at
    least); finite commands throughout."""
    run = mpcvs.simulate(scenario, make_controller(spec))
    assert np.isfinite(run.control).all()
    if spec not in SLOW:
        assert run.meta["outcome"] == "converged", run.meta["message"]
        return
    assert run.meta["outcome"] in ("converged", "time_limit", "stalled"), run.meta["message"]
    assert run.pixel_error[-1] < 0.8 * run.pixel_error[0]


@pytest.mark.parametrize("spec", [s for s in sorted(TWIST_LAWS) if TWIST_LAWS[s] != "vanishing-box"])
def test_every_twist_law_converges_on_the_mobile_base(spec: str) -> None:
    """(b) problems/mobile-base-approach.toml through J(x)^+ (3 controls for a 6-twist)."""
    _closed_loop(_scenario("mobile-base-approach"), spec)


@pytest.mark.parametrize("spec", [s for s in sorted(TWIST_LAWS) if TWIST_LAWS[s] != "vanishing-box"])
def test_every_twist_law_converges_on_a_panda_task(spec: str) -> None:
    """(b) a generated Panda eye-in-hand task (tests/panda_tasks.py, seed 1) through J(x)^+ with
    the limit avoidance in the null space."""
    _closed_loop(panda_task(1), spec)
