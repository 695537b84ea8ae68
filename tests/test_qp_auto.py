"""``solver="auto"`` of QpMpc (``qp-mpc-joint``, issue 19 item 1): the back end and the QP's form
chosen by the problem's size with the reason in the settings, an explicit choice honoured, and a
step the chosen back end fails solved by the spare on the same QP and reported."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import mpcvs
from mpcvs.controller import Observation, Status
from mpcvs.geometry import transform_points
from mpcvs.mpc.qp import AUTO_DENSE_VARIABLES, auto_solver
from mpcvs.registry import make_controller

PANDA = Path(__file__).resolve().parent.parent / "problems" / "panda-eye-in-hand-joint-limit.toml"


def test_the_rule_follows_the_size_and_the_form_asked_for() -> None:
    """DAQP condensed up to the threshold, OSQP sparse beyond (condensed with a short control
    horizon); a sparse or structured form asked for keeps OSQP; each choice says why."""
    assert auto_solver(10, 10, 7, "auto")[:2] == ("daqp", "condensed")
    assert auto_solver(14, 14, 7, "auto")[:2] == ("daqp", "condensed")  # 98 variables
    assert auto_solver(15, 15, 7, "auto")[:2] == ("osqp", "sparse")  # 105
    assert auto_solver(40, 10, 7, "auto")[:2] == ("daqp", "condensed")  # 70 free controls
    assert auto_solver(40, 20, 7, "auto")[:2] == ("osqp", "condensed")  # no sparse QP with m < N
    assert auto_solver(10, 10, 7, "sparse")[:2] == ("osqp", "sparse")
    assert auto_solver(10, 10, 7, "structured")[:2] == ("osqp", "structured")
    assert auto_solver(20, 20, 7, "condensed")[:2] == ("osqp", "condensed")
    for args in ((10, 10, 7, "auto"), (20, 20, 7, "auto"), (10, 10, 7, "sparse")):
        reason = auto_solver(*args)[2]
        assert reason.startswith("auto:") and (str(AUTO_DENSE_VARIABLES) in reason or "sparse solver" in reason)


def _task(scenario: mpcvs.Scenario) -> object:
    return scenario.servo_task(scenario.camera)


def test_the_choice_is_in_the_settings_and_an_explicit_one_is_honoured() -> None:
    """qp-mpc-joint on the Panda task (N = 10, 70 variables): DAQP condensed, OSQP as the spare,
    in the settings and the run's meta; ``solver=osqp`` keeps OSQP on the sparse QP and no spare."""
    scenario = mpcvs.load_scenario(PANDA)
    auto = make_controller("qp-mpc-joint")
    assert auto.settings()["solver_choice"] == "auto"
    run = mpcvs.simulate(scenario, auto, duration=0.2)
    for s in (auto.settings(), run.meta["settings"]):
        assert (s["solver"], s["transcription"], s["spare_solver"]) == ("daqp", "condensed", "osqp")
        assert "70 condensed variables" in s["solver_reason"]
    given = make_controller("qp-mpc-joint:solver=osqp")
    given.reset(_task(scenario))
    s = given.settings()
    assert (s["solver"], s["solver_choice"], s["transcription"], s["spare_solver"]) == ("osqp", "osqp", "sparse", None)
    assert s["solver_reason"] == "given"


def test_a_step_the_chosen_solver_fails_is_solved_by_the_spare() -> None:
    """DAQP held to one iteration (the first Panda QP takes four) fails the first step: OSQP, the
    spare, solves the same QP; the command says so (status ok, fallback ``solver:osqp``, DAQP's
    exit flag in the message) and equals the command of OSQP on the condensed QP alone (same
    matrices, same fresh workspace: 1e-12) and the exact (DAQP) command to 1e-4; with the spare's
    iterations limited too, the step reports the failure and applies a finite, bounded command."""
    scenario = mpcvs.load_scenario(PANDA)
    task = _task(scenario)
    q = scenario.initial_state
    points = transform_points(task.rig.camera_target(q), scenario.target_points)
    observation = Observation(time=0.0, pixels=scenario.camera.project(points), depths=points[:, 2],
                              cMo=task.rig.camera_target(q), points=points, wMc=task.rig.camera_pose(q),
                              previous_control=np.zeros(q.size), joints=q.copy())
    commands = {}
    for spec in ("qp-mpc-joint", "qp-mpc-joint:solver=osqp,transcription=condensed", "qp-mpc-joint:solver=daqp"):
        controller = make_controller(spec)
        controller.reset(task)
        if spec == "qp-mpc-joint":
            controller._backend._settings["iter_limit"] = 1
        commands[spec] = controller.step(observation)
    degraded, osqp, exact = commands.values()
    assert degraded.status == Status.OK and degraded.fallback == "solver:osqp"
    assert "daqp: exit flag" in degraded.message and "osqp: solved" in degraded.message
    np.testing.assert_allclose(degraded.control, osqp.control, rtol=0, atol=1e-12)
    np.testing.assert_allclose(degraded.control, exact.control, rtol=0, atol=1e-4)
    assert exact.fallback == "" and osqp.fallback == ""

    both = make_controller("qp-mpc-joint:max_iterations=1")
    both.reset(task)
    command = both.step(observation)
    assert command.status in (Status.TIMEOUT, Status.SOLVER_FAILED)
    assert "daqp" in command.message and "osqp" in command.message
    assert np.isfinite(command.control).all() and (np.abs(command.control) <= task.control.bound + 1e-12).all()


@pytest.mark.parametrize("spec", ["qp-mpc-joint", "qp-mpc-joint:solver=osqp"])
def test_auto_and_osqp_converge_alike_on_the_panda_task(spec: str) -> None:
    """The shipped Panda task: both converge in 141 steps (within 2 %) inside every joint limit."""
    scenario = mpcvs.load_scenario(PANDA)
    run = mpcvs.simulate(scenario, make_controller(spec))
    limits = scenario.rig.arm.limits
    assert run.converged and abs(len(run) - 141) <= 3
    assert (run.joints >= limits.lower).all() and (run.joints <= limits.upper).all()
