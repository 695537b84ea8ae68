"""Closed-loop properties of the predictive controllers (issue: predictive visual servoing).

Everything here runs the real solvers (OSQP, qpsolvers back ends, IPOPT, Fatrop) in
the shared harness and checks what the run records, step by step.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import mpcvs
from mpcvs.controller import Observation, Status
from mpcvs.geometry import pose_inverse, transform_points
from mpcvs.mpc import MpcWeights, Nmpc, QpMpc, qp_backends
from mpcvs.mpc.base import FallbackChain
from mpcvs.registry import make_controller

def axial(run: mpcvs.Run) -> np.ndarray:
    """Camera displacement along its initial optical axis (> 0 forwards)."""
    positions = run.camera_positions
    return (positions - positions[0]) @ run.wMc[0, :3, 2]


def rotation_scenario(camera, degrees: float = 90.0, **changes) -> mpcvs.Scenario:
    return mpcvs.Scenario(name=f"rotation-{degrees:g}", camera=camera, target_points=mpcvs.square_target(0.2),
                          initial_pose=mpcvs.pose([0, 0, 0.5], rpy_deg=[0, 0, degrees]),
                          desired_pose=mpcvs.pose([0, 0, 0.5]),
                          simulation=mpcvs.SimulationSettings(duration=20.0), **changes)


# --------------------------------------------------------------------------- Allibert et al., table

def test_classical_laws_on_a_rotation_about_the_optical_axis(seed002_camera):
    """IBVS retreats with the current L, advances with the desired L, rotates purely with the mean."""
    sc = rotation_scenario(seed002_camera)
    current, desired, mean = (mpcvs.simulate(sc, mpcvs.IBVS(interaction=i)) for i in ("current", "desired", "mean"))
    assert all(r.converged for r in (current, desired, mean))
    assert axial(current).min() < -0.15 and axial(current).max() < 1e-9
    assert axial(desired).max() > 0.1 and axial(desired).min() > -1e-9
    assert np.abs(axial(mean)).max() < 1e-9 and np.abs(mean.camera_positions - mean.camera_positions[0]).max() < 1e-9


def test_local_mpc_at_horizon_one_commands_the_ibvs_direction(seed002_camera):
    """N = 1, negligible input weights, no bounds: the first twist is -(1/dt) L^+ e, parallel to IBVS."""
    sc = rotation_scenario(seed002_camera)
    weights = MpcWeights(linear=1e-9, angular=1e-9, rate=0.0, terminal=1.0, motion=0.0, component=0.0,
                         reference=False)
    mpc = mpcvs.simulate(sc, QpMpc(horizon=1, weights=weights), duration=0.05)
    ibvs = mpcvs.simulate(sc, mpcvs.IBVS(), duration=0.05)
    a, b = mpc.twist[0], ibvs.twist[0]
    assert a @ b / (np.linalg.norm(a) * np.linalg.norm(b)) > 1 - 1e-6
    np.testing.assert_allclose(np.linalg.norm(a), np.linalg.norm(b) / (0.5 * sc.simulation.dt), rtol=1e-4)


def test_local_mpc_retreat_shrinks_as_the_horizon_grows(seed002_camera):
    """Allibert et al.: the local-model MPC behaves like IBVS (current L) at N = 1 and its translation
    along the optical axis shrinks for N = 10 and N = 20 (L re-evaluated along the prediction, one
    twist held over the horizon)."""
    sc = rotation_scenario(seed002_camera, constraints=mpcvs.Constraints(max_linear=0.25, max_angular=0.5))
    weights = MpcWeights(linear=1e-4, angular=1e-4, rate=0.0, terminal=1.0, motion=0.0, reference=False)
    retreat = {}
    for horizon in (1, 10, 20):
        controller = QpMpc(horizon=horizon, control_horizon=1, frozen=False, weights=weights, backend="casadi")
        run = mpcvs.simulate(sc, controller)
        assert run.converged, (horizon, run.meta["message"])
        assert (run.status[:-1] == Status.OK).all()
        retreat[horizon] = -axial(run).min()
    ibvs = -axial(mpcvs.simulate(sc, mpcvs.IBVS())).min()
    assert retreat[1] > ibvs > 0.1  # N = 1 retreats like IBVS (more: it is a dead-beat law)
    assert retreat[1] > 1.15 * retreat[10] > 1.15 ** 2 * retreat[20]  # and less with each horizon
    assert retreat[20] < ibvs


# --------------------------------------------------------------------------- the conundrum

@pytest.mark.parametrize("spec", ["nmpc-ipopt", "nmpc-fatrop"])
def test_global_nmpc_solves_the_pi_conundrum_with_bounded_retreat(problems_dir, spec):
    sc = mpcvs.load_scenario(problems_dir / "conundrum-pi-retreat.toml")
    run = mpcvs.simulate(sc, make_controller(spec))
    assert run.converged and run.pixel_error[-1] < 1.0
    z = run.camera_positions[:, 2]
    assert z.min() >= -0.6 - 1e-6  # the workspace box: at most 0.1 m of retreat, at every step
    assert -axial(run).max() < 1e-9 and axial(run).min() > -0.1 - 1e-6
    assert (run.fallback == "").all()


# --------------------------------------------------------------------------- limits

def closest_to_border(run: mpcvs.Run) -> float:
    u, v = run.pixels[..., 0], run.pixels[..., 1]
    return float(np.minimum(np.minimum(u, 1024 - u), np.minimum(v, 1024 - v)).min())


@pytest.mark.parametrize("spec", ["nmpc-ipopt:gain=3", "nmpc-fatrop:gain=3", "nmpc-sqp:gain=3"])
def test_the_margin_constraint_is_what_keeps_the_features_inside(problems_dir, spec):
    """On tight-margin-active, at a high gain, the margin binds: without it the NMPC would cross the
    band."""
    sc = mpcvs.load_scenario(problems_dir / "tight-margin-active.toml")
    free = sc.with_changes(constraints=mpcvs.Constraints(max_linear=0.5, max_angular=1.0))
    constrained, unconstrained = (mpcvs.simulate(s, make_controller(spec)) for s in (sc, free))
    assert constrained.converged and unconstrained.converged
    assert closest_to_border(unconstrained) < sc.constraints.margin_px - 20
    assert abs(closest_to_border(constrained) - sc.constraints.margin_px) < 0.05


@pytest.mark.parametrize("name,crossing", [("tight-margin-large-motion", ("pbvs", "ibvs-desired")),
                                           ("tight-margin-rotation", ("ibvs-desired",)),
                                           ("tight-margin-active", ("pbvs", "ibvs-mean"))])
def test_predictive_controllers_keep_the_tight_margin_where_classical_laws_cross_it(problems_dir, name, crossing):
    sc = mpcvs.load_scenario(problems_dir / f"{name}.toml")
    margin = sc.constraints.margin_px
    for spec in crossing:
        m = mpcvs.compute_metrics(mpcvs.simulate(sc, make_controller(spec)))
        assert m.margin_violation_px > 5.0, spec
    # the local model with the constant L at the goal keeps its *predicted* features inside the
    # margin, but on a large motion its prediction is too far from the real image to keep the real
    # ones there: it is not asked to
    predictive = [spec for spec in sc.controllers if spec.startswith(("qp-", "nmpc-")) and "desired" not in spec]
    assert len(predictive) >= 4
    for spec in predictive:
        run = mpcvs.simulate(sc, make_controller(spec))
        assert closest_to_border(run) >= margin - 0.01, (spec, closest_to_border(run))
        assert run.converged, (spec, run.meta["message"])


def test_twist_and_rate_bounds_hold_at_every_step(problems_dir):
    sc = mpcvs.load_scenario(problems_dir / "twist-limits.toml")
    bound = sc.constraints.twist_bound
    change = sc.constraints.twist_change_bound
    # the classical law ignores the limits: the plant's drive saturates what it commands
    classical = mpcvs.simulate(sc, make_controller("ibvs-current"))
    assert (np.abs(classical.control) > bound).any()
    assert classical.meta["metrics"]["saturated_steps"] > 0
    for spec in ("ibvs-current", "qp-mpc", "qp-mpc-daqp", "nmpc-ipopt", "nmpc-fatrop", "nmpc-rti"):
        run = classical if spec == "ibvs-current" else mpcvs.simulate(sc, make_controller(spec))
        applied = run.twist[:-1]
        steps = np.diff(np.vstack([np.zeros(6), applied]), axis=0)
        assert (np.abs(applied) <= bound + 1e-12).all(), spec
        assert (np.abs(steps) <= change + 1e-9).all(), spec
        assert run.converged, spec
        if spec != "ibvs-current":  # the predictive controllers keep the limits themselves
            assert not run.saturated.any(), spec


@pytest.mark.parametrize("spec", ["qp-mpc-daqp", "nmpc-ipopt"])  # OSQP stops at its iteration limit
def test_soft_margin_shows_no_violation_where_the_hard_problem_is_feasible(problems_dir, spec):
    hard = mpcvs.load_scenario(problems_dir / "tight-margin-large-motion.toml")
    soft = hard.with_changes(constraints=mpcvs.Constraints(
        margin_px=hard.constraints.margin_px, max_linear=0.5, max_angular=1.0, soft=("fov", "depth")))
    runs = [mpcvs.simulate(sc, make_controller(spec)) for sc in (hard, soft)]
    for run in runs:
        assert run.converged and (run.status[:-1] == Status.OK).all()
        assert mpcvs.compute_metrics(run).margin_violation_px < 0.01
    np.testing.assert_allclose(runs[0].pixels, runs[1].pixels, rtol=0, atol=0.5)


# --------------------------------------------------------------------------- failures

def test_solver_failures_fall_back_and_the_run_goes_on(seed002_camera):
    """OSQP limited to one iteration never finishes: every step falls back to the classical law."""
    sc = rotation_scenario(seed002_camera, degrees=30, constraints=mpcvs.Constraints(max_linear=0.3, max_angular=0.5))
    run = mpcvs.simulate(sc, QpMpc(max_iterations=1))
    steps = slice(0, len(run) - 1)
    assert (run.status[steps] == Status.TIMEOUT).all()
    assert (run.fallback[steps] == "classical").all()
    assert np.isfinite(run.twist).all() and run.converged
    assert (np.abs(run.twist) <= sc.constraints.twist_bound + 1e-12).all()


class _FailingSolver:
    """Wraps an nlpsol Function: raises on some calls, returns NaN on others."""

    def __init__(self, solver, raise_on, nan_on):
        self.solver, self.raise_on, self.nan_on, self.calls = solver, raise_on, nan_on, 0

    def __call__(self, **kwargs):
        call = self.calls
        self.calls += 1
        if call in self.raise_on:
            raise RuntimeError("injected failure")
        result = self.solver(**kwargs)
        if call in self.nan_on:
            result = dict(result)
            result["x"] = result["x"] * np.nan
        return result

    def stats(self):
        return self.solver.stats()


def test_injected_nmpc_failures_use_the_previous_plan(seed002_camera):
    sc = rotation_scenario(seed002_camera, degrees=60, constraints=mpcvs.Constraints(max_linear=0.3, max_angular=0.5))
    controller = Nmpc(solver="ipopt")
    original_reset = controller.reset

    def reset(task):
        original_reset(task)
        controller._nlp = controller._startup = _FailingSolver(controller._nlp, raise_on={5, 6}, nan_on={9})

    controller.reset = reset
    run = mpcvs.simulate(sc, controller)
    assert list(run.status[[5, 6, 9]]) == [Status.SOLVER_FAILED] * 3
    assert list(run.fallback[[5, 6, 9]]) == ["previous_plan"] * 3
    assert (run.fallback[:5] == "").all() and run.fallback[7] == ""
    assert "injected failure" in run.meta["step_messages"]["5"]
    assert np.isfinite(run.twist).all() and run.converged


@pytest.mark.parametrize("controller", [QpMpc(), Nmpc(solver="ipopt", max_iterations=50)], ids=["qp", "ipopt"])
def test_infeasible_hard_constraints_fall_back_with_finite_commands(seed002_camera, controller):
    """A hard margin that the initial image already violates: no feasible plan at first."""
    sc = mpcvs.Scenario(name="infeasible", camera=seed002_camera, target_points=mpcvs.square_target(0.2),
                        initial_pose=mpcvs.pose([0.12, 0.0, 0.6]), desired_pose=mpcvs.pose([0, 0, 0.5]),
                        constraints=mpcvs.Constraints(margin_px=320, max_linear=0.1, max_angular=0.2),
                        simulation=mpcvs.SimulationSettings(duration=3.0))
    run = mpcvs.simulate(sc, controller)
    assert run.status[0] in (Status.INFEASIBLE, Status.SOLVER_FAILED, Status.TIMEOUT)
    assert run.fallback[0] == "classical"
    assert np.isfinite(run.twist).all() and len(run) > 10
    assert (np.abs(run.twist) <= sc.constraints.twist_bound + 1e-12).all()


def test_fallback_chain_order(seed002_camera):
    sc = rotation_scenario(seed002_camera, constraints=mpcvs.Constraints(max_linear=0.1, max_angular=0.2))
    task = sc.servo_task(sc.camera)
    chain = FallbackChain(task)
    points = transform_points(sc.initial_pose, sc.target_points)
    obs = Observation(time=0.0, pixels=sc.camera.project(points), depths=points[:, 2], cMo=sc.initial_pose,
                      points=points, wMc=pose_inverse(sc.initial_pose), previous_control=np.zeros(6))
    plan = np.arange(14.0).reshape(2, 7)
    np.testing.assert_array_equal(chain.command(obs, plan)[0], plan[0, :6])
    assert chain.command(obs, plan)[1] == "previous_plan"
    twist, used = chain.command(obs, None)
    assert used == "classical" and np.abs(twist[:3]).max() <= 0.1 + 1e-12 and np.abs(twist[3:]).max() <= 0.2 + 1e-12
    obs.depths = -obs.depths
    np.testing.assert_array_equal(chain.command(obs, None)[0], np.zeros(6))
    assert chain.command(obs, None)[1] == "zero"


# --------------------------------------------------------------------------- back ends and options

def test_every_qp_back_end_solves_the_same_qp(problems_dir):
    sc = mpcvs.load_scenario(problems_dir / "twist-limits.toml")
    first = {}
    for solver in qp_backends():
        run = mpcvs.simulate(sc, QpMpc(solver=solver, tolerance=1e-5, polishing=True, max_iterations=20000), duration=0.1)
        assert run.status[0] == Status.OK, (solver, run.meta["step_messages"])
        first[solver] = run.twist[0]
    for solver, twist in first.items():
        np.testing.assert_allclose(twist, first["daqp"], rtol=0, atol=1e-5, err_msg=solver)  # OSQP's tolerance


def test_control_horizon_one_holds_one_twist(seed002_camera):
    sc = rotation_scenario(seed002_camera, degrees=30)
    controller = QpMpc(horizon=8, control_horizon=1)
    mpcvs.simulate(sc, controller, duration=0.2)
    assert controller._plan.shape[0] >= 7
    np.testing.assert_array_equal(controller._plan, np.repeat(controller._plan[:1], len(controller._plan), axis=0))


@pytest.mark.parametrize("kwargs", [{"solver": "gurobi"}, {"horizon": 0}, {"control_horizon": 20},
                                    {"tolerance": 0}, {"model": "orbital"}, {"transcription": "dense"},
                                    {"transcription": "sparse", "control_horizon": 3}])
def test_bad_qp_settings_are_rejected_with_the_field_named(kwargs):
    with pytest.raises(mpcvs.ConfigurationError, match=next(iter(kwargs))):
        QpMpc(**kwargs)


@pytest.mark.parametrize("kwargs,field", [({"solver": "snopt"}, "solver"), ({"model": "orbital"}, "model"),
                                          ({"solver": "rti"}, "solver"),
                                          ({"initial_guess": "random"}, "initial_guess")])
def test_bad_nmpc_settings_are_rejected_with_the_field_named(kwargs, field):
    with pytest.raises(mpcvs.ConfigurationError, match=field):
        Nmpc(**kwargs)


def test_negative_weight_is_rejected():
    with pytest.raises(mpcvs.ConfigurationError, match="weights.feature"):
        MpcWeights(feature=-1.0)


def test_predictive_controllers_are_reachable_from_the_command_line(problems_dir, tmp_path, capsys):
    from mpcvs.cli import main

    code = main(["run", str(problems_dir / "twist-limits.toml"), "--controller", "qp-mpc",
                 "--controller", "nmpc-ipopt:horizon=8", "--duration", "1", "--no-figures", "--out", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out
    assert "qp-mpc" in out and "nmpc-ipopt:horizon=8" in out
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    names = [m["controller"] for m in (metrics if isinstance(metrics, list) else metrics["runs"])]
    assert names == ["qp-mpc", "nmpc-ipopt:horizon=8"]
    loaded = mpcvs.Run.load(next(tmp_path.glob("qp-mpc*.npz")))
    assert loaded.meta["settings"]["controller"] == "QpMpc" and math.isfinite(loaded.solve_time.sum())


@pytest.mark.parametrize("soft", [(), ("terminal",)], ids=["hard", "soft"])
def test_terminal_constraint(seed002_camera, soft):
    """s_N = s*: reachable in one horizon without bounds (hard); with tight bounds it is not, and
    only the soft version keeps every step solvable."""
    bounds = {} if not soft else {"max_linear": 0.05, "max_angular": 0.1}
    sc = rotation_scenario(seed002_camera, degrees=40,
                           constraints=mpcvs.Constraints(terminal=True, soft=soft, **bounds))
    # With e_N = 0 imposed the goal is tracked (reference = false, the LQR weights): the exponential
    # reference would postpone the jump to e_N = 0 to the end of every plan. daqp: OSQP needs more
    # than its 4000 iterations on the soft, tightly bounded QP. Near the goal the 8 rows of e_N = 0
    # on a rank-6 map are dependent, and IPOPT fails some steps there (restoration): reported,
    # with a fallback
    weights = MpcWeights(reference=False, motion=1.0)
    for controller, share in ((QpMpc(horizon=6, solver="daqp", weights=weights), 0.0),
                              (Nmpc(solver="ipopt", horizon=6, weights=weights), 0.3)):
        run = mpcvs.simulate(sc, controller)
        assert run.converged, run.meta["message"]
        failed = run.status[:-1] != Status.OK
        assert failed.sum() <= share * len(run) and (run.fallback[:-1][failed] != "").all()
        assert (run.fallback[:-1][~failed] == "").all()
    if soft:
        hard = sc.with_changes(constraints=mpcvs.Constraints(terminal=True, **bounds))
        run = mpcvs.simulate(hard, QpMpc(horizon=6), duration=0.5)
        assert run.status[0] == Status.INFEASIBLE and run.fallback[0] == "classical"


@pytest.mark.parametrize("spec", ["nmpc-rti", "nmpc-ipopt", "qp-mpc"])
def test_runs_do_not_depend_on_what_ran_before(problems_dir, spec):
    """Each controller owns its solver: the same scenario gives the same run, however often."""
    sc = mpcvs.load_scenario(problems_dir / "tight-margin-active.toml").with_changes(
        constraints=mpcvs.Constraints(max_linear=0.5, max_angular=1.0))
    first, second = (mpcvs.simulate(sc, make_controller(spec), duration=1.5) for _ in range(2))
    np.testing.assert_array_equal(first.twist, second.twist)


@pytest.mark.parametrize("spec", ["nmpc-rti:gain=4", "nmpc-rti:reference=false,motion=0.01",
                                  "nmpc-sqp:gain=4"])
def test_real_time_iterations_keep_the_margin_with_aggressive_weights(problems_dir, spec):
    """The condensed real-time iteration used to leave the image at step 7 here: its QP bounded the
    plan's change from the reference instead of the plan, so the applied (clipped) twist was not the
    one whose prediction kept the features inside. With a high gain, or tracking the goal with a low
    price on the motion, it now keeps the margin at every step, and so does the SQP."""
    sc = mpcvs.load_scenario(problems_dir / "reference-150.toml")
    run = mpcvs.simulate(sc, make_controller(spec))
    assert run.converged and len(run) <= 90, (run.outcome, len(run))
    border = np.minimum(np.minimum(run.pixels[..., 0], 640 - run.pixels[..., 0]),
                        np.minimum(run.pixels[..., 1], 480 - run.pixels[..., 1]))
    assert border.min() >= sc.constraints.margin_px - 1e-6
    assert (np.abs(run.twist) <= sc.constraints.twist_bound + 1e-12).all()


def test_local_model_nmpc_and_generated_code_in_closed_loop(problems_dir):
    """The NMPC on the local model (L re-evaluated along the prediction) converges, and Fatrop with
    generated code converges on the same steps as without it."""
    sc = mpcvs.load_scenario(problems_dir / "square-general.toml")
    local = mpcvs.simulate(sc, Nmpc(solver="ipopt", model="local", horizon=8))
    assert local.converged and (local.status[:-1] == Status.OK).all(), local.meta["message"]
    assert local.meta["settings"]["model"] == "local"
    plain = mpcvs.simulate(sc, make_controller("nmpc-fatrop:horizon=6"), duration=1.0)
    generated = mpcvs.simulate(sc, make_controller("nmpc-fatrop:horizon=6,codegen=true"), duration=1.0)
    assert (generated.status[:-1] == Status.OK).all()
    np.testing.assert_allclose(generated.twist, plain.twist, rtol=0, atol=1e-6)
