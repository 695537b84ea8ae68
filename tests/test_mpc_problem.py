"""The predictive problem itself: models against the plant, the QP against the NLP's linearization.

The QP of QP-MPC is built by one CasADi Function from the single-shooting problem; here it is
compared, to 1e-9, with an independent linearization of the multiple-shooting NLP (CasADi
derivatives of the NLP at the same point, states eliminated numerically through the dynamics).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import mpcvs
from mpcvs.compiled import CompiledFunction
from mpcvs.controller import Observation
from mpcvs.features import point_interaction_matrix
from mpcvs.geometry import pose_inverse, se3_exp, transform_points
from mpcvs.mpc.base import problem_for
from mpcvs.mpc.models import GlobalModel, LocalModel
from mpcvs.mpc.symbols import observation_vector, task_vector
from mpcvs.mpc.ocp import ProblemStructure
from mpcvs.mpc.weights import MpcWeights

CONSTRAINTS = mpcvs.Constraints(margin_px=20, z_min=0.1, max_linear=0.5, max_angular=0.8,
                                max_linear_change=0.1, max_angular_change=0.2,
                                workspace_lower=(-1, -1, -1), workspace_upper=(1, 1, 0.2), soft=("workspace",))


def scenario(camera: mpcvs.PinholeCamera) -> mpcvs.Scenario:
    return mpcvs.Scenario(name="mpc", camera=camera, target_points=mpcvs.square_target(0.2),
                          initial_pose=mpcvs.pose([0.06, -0.05, 0.8], rpy_deg=[8, -6, 40]),
                          desired_pose=mpcvs.pose([0, 0, 0.5]), constraints=CONSTRAINTS)


def observation_at(sc: mpcvs.Scenario, cMo: np.ndarray, previous: np.ndarray) -> Observation:
    points = transform_points(cMo, sc.target_points)
    return Observation(time=0.0, pixels=sc.camera.project(points), depths=points[:, 2].copy(), cMo=cMo,
                       points=points, wMc=pose_inverse(cMo), previous_control=previous)


def condensed_linearization(problem, z0: np.ndarray, plan: np.ndarray, params: np.ndarray):
    """P, q, A rows and offsets from the multiple-shooting NLP, eliminating the states."""
    layout = problem.nlp_layout()
    x = layout["x"]
    funcs = ca.Function("lin", [x, layout["p"]],
                        [layout["g"], ca.jacobian(layout["g"], x), layout["residual"],
                         ca.jacobian(layout["residual"], x), ca.gradient(layout["f"] - ca.sumsqr(layout["residual"]), x),
                         ca.hessian(layout["f"], x)[0]])
    n_stage = problem.horizon
    rollout = CompiledFunction(problem.rollout_function(), backend="casadi")
    states = rollout(z0, plan.ravel(), params)[0].reshape((problem.nz, n_stage + 1), order="F")
    point = np.zeros(x.numel())
    for k, idx in enumerate(layout["z_index"]):
        point[idx] = states[:, k]
    for k, idx in enumerate(layout["w_index"]):
        point[idx] = plan[k]
    g, jg, r, jr, grad_linear, hess = (np.asarray(v) for v in funcs(point, params))
    g, r, grad_linear = g.ravel(), r.ravel(), grad_linear.ravel()
    z_idx = np.concatenate(layout["z_index"][1:])
    w_idx = np.concatenate(layout["w_index"])
    dyn = np.concatenate([grp["dynamics"] for grp in layout["groups"] if "dynamics" in grp])
    ineq = np.setdiff1d(np.arange(g.size), dyn)
    # dynamics c(Z, W) = 0: dZ/dW = -(dc/dZ)^-1 dc/dW
    dz_dw = -np.linalg.solve(jg[np.ix_(dyn, z_idx)], jg[np.ix_(dyn, w_idx)])
    sens = np.zeros((x.numel(), w_idx.size))
    sens[z_idx] = dz_dw
    sens[w_idx] = np.eye(w_idx.size)
    a_rows = jg[ineq] @ sens
    j_r = jr @ sens
    w_ref = point[w_idx]
    p_full = 2 * j_r.T @ j_r
    q = 2 * j_r.T @ (r - j_r @ w_ref) + sens.T @ grad_linear
    offset = g[ineq] - a_rows @ w_ref
    return p_full, q, a_rows, offset, sens.T @ hess @ sens


@pytest.mark.parametrize("model", [LocalModel(), LocalModel(interaction="mean", frozen=False), GlobalModel()],
                         ids=["local-frozen", "local-predicted-mean", "global"])
def test_condensed_qp_equals_the_linearized_nlp(seed002_camera, model):
    sc = scenario(seed002_camera)
    problem = problem_for(ProblemStructure.of(model, 4, 5, sc.constraints))
    task = sc.servo_task(sc.camera)
    rng = np.random.default_rng(3)
    obs = observation_at(sc, sc.initial_pose, previous=rng.normal(scale=0.05, size=6))
    weights = MpcWeights(rate=0.3, reference_gain=0.8).vector(task.dt, 1.0)
    qp = CompiledFunction(problem.condensed_qp(), backend="casadi", sparse_outputs=True)
    plan = rng.normal(scale=0.1, size=(problem.horizon, problem.nw))
    plan[:, 6:] = np.abs(plan[:, 6:])
    out = qp(observation_vector(obs), plan.ravel(), task_vector(task), weights)
    z0, theta = out[4], out[5]
    params = np.concatenate([task_vector(task), theta, weights])
    p_full, q, a_rows, offset, exact_hessian = condensed_linearization(problem, z0, plan, params)

    shape, colind, row = qp.output_sparsity(0)
    p_upper = np.zeros(shape)
    for j in range(shape[1]):
        p_upper[row[colind[j]:colind[j + 1]], j] = out[0][colind[j]:colind[j + 1]]
    shape_a, colind_a, row_a = qp.output_sparsity(2)
    a_full = np.zeros(shape_a)
    for j in range(shape_a[1]):
        a_full[row_a[colind_a[j]:colind_a[j + 1]], j] = out[2][colind_a[j]:colind_a[j + 1]]
    n_rows = a_rows.shape[0]
    scale = max(1.0, np.abs(p_full).max())
    np.testing.assert_allclose(p_upper, np.triu(p_full), rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(out[1], q, rtol=0, atol=1e-9 * max(1.0, np.abs(q).max()))
    np.testing.assert_allclose(a_full[:n_rows], a_rows, rtol=0, atol=1e-9 * max(1.0, np.abs(a_rows).max()))
    np.testing.assert_allclose(a_full[n_rows:], np.eye(plan.size), rtol=0, atol=0)
    np.testing.assert_allclose(out[3][:n_rows], offset, rtol=0, atol=1e-9 * max(1.0, np.abs(offset).max()))
    if isinstance(model, LocalModel) and model.frozen:
        # the frozen local model is linear: the QP is the problem, its Hessian the exact one
        np.testing.assert_allclose(p_full, exact_hessian, rtol=0, atol=1e-9 * scale)


def test_global_model_predicts_the_plant_exactly(seed002_camera):
    """Under a constant twist the global model's predicted features equal the simulator's."""
    sc = scenario(seed002_camera)
    problem = problem_for(ProblemStructure.of(GlobalModel(points="true"), 4, 6, sc.constraints))
    task = sc.servo_task(sc.camera)
    twist = np.array([0.05, -0.02, 0.1, 0.2, -0.1, 0.3])
    obs = observation_at(sc, sc.initial_pose, previous=np.zeros(6))
    initial = CompiledFunction(problem.initial_function(), backend="casadi")
    z0, theta = initial(observation_vector(obs), task_vector(task))
    params = np.concatenate([task_vector(task), theta, MpcWeights().vector(task.dt, 1.0)])
    plan = np.zeros((problem.horizon, problem.nw))
    plan[:, :6] = twist
    rollout = CompiledFunction(problem.rollout_function(), backend="casadi")
    states = rollout(z0, plan.ravel(), params)[0].reshape((problem.nz, problem.horizon + 1), order="F")
    predicted = problem.model.view(problem.z[: problem.nx], problem.model_theta, problem.sym)
    view = ca.Function("view", [problem.z, problem.p], [problem.ocp["features"], problem.ocp["depths"], predicted.cMo])
    wMc = pose_inverse(sc.initial_pose)
    for k in range(problem.horizon + 1):
        s, z, cMo = (np.asarray(v) for v in view(states[:, k], params))
        cMo_true = pose_inverse(wMc @ se3_exp(twist * task.dt * k))
        points = transform_points(cMo_true, sc.target_points)
        np.testing.assert_allclose(s.reshape(-1, 2), points[:, :2] / points[:, 2:], rtol=0, atol=1e-12)
        np.testing.assert_allclose(z.ravel(), points[:, 2], rtol=0, atol=1e-12)
        np.testing.assert_allclose(cMo, cMo_true, rtol=0, atol=1e-12)  # the pose PBVS features use


def test_frozen_local_model_is_first_order_accurate(seed002_camera):
    """One period of the local model errs by O(dt^2): halving dt divides the error by about 4."""
    sc = scenario(seed002_camera)
    twist = np.array([0.05, -0.02, 0.1, 0.2, -0.1, 0.3])
    errors = []
    for dt in (0.02, 0.01):
        points = transform_points(sc.initial_pose, sc.target_points)
        x, y, z = points[:, 0] / points[:, 2], points[:, 1] / points[:, 2], points[:, 2]
        predicted = np.column_stack([x, y]).ravel() + dt * point_interaction_matrix(x, y, z) @ twist
        moved = transform_points(pose_inverse(se3_exp(twist * dt)) @ sc.initial_pose, sc.target_points)
        errors.append(np.abs(predicted - (moved[:, :2] / moved[:, 2:]).ravel()).max())
    assert 3.5 < errors[0] / errors[1] < 4.5


def test_warm_start_shift_moves_every_stage_block_by_one(seed002_camera):
    sc = scenario(seed002_camera)
    problem = problem_for(ProblemStructure.of(GlobalModel(), 4, 4, sc.constraints))
    layout = problem.nlp_layout()
    n = layout["x"].numel()
    shifted = layout["shift_x"](np.arange(n, dtype=float))
    for k in range(problem.horizon):
        np.testing.assert_array_equal(shifted[layout["z_index"][k]], layout["z_index"][k + 1])
        source = layout["w_index"][min(k + 1, problem.horizon - 1)]
        np.testing.assert_array_equal(shifted[layout["w_index"][k]], source)
    rows = layout["shift_g"](np.arange(layout["g"].numel(), dtype=float))
    groups = layout["groups"]
    np.testing.assert_array_equal(rows[groups[0]["dynamics"]], groups[1]["dynamics"])
    np.testing.assert_array_equal(rows[groups[1]["path"]], groups[2]["path"])
    assert all(layout["equality"][i] for i in groups[0]["dynamics"])
    assert not any(layout["equality"][i] for i in groups[1]["path"])


def test_bounds_follow_the_task(seed002_camera):
    sc = scenario(seed002_camera)
    problem = problem_for(ProblemStructure.of(LocalModel(), 4, 3, sc.constraints))
    b = problem.bounds(sc.servo_task(sc.camera))
    np.testing.assert_array_equal(b["path_lo"][:8], [20.0] * 8)
    np.testing.assert_array_equal(b["path_hi"][:8], [1004.0] * 8)
    np.testing.assert_array_equal(b["w_hi"][:6], [0.5] * 3 + [0.8] * 3)
    np.testing.assert_array_equal(b["rate_hi"], [0.1] * 3 + [0.2] * 3)
    # the soft workspace has a slack: a low and a high row per axis
    assert problem.soft == ("workspace",) and problem.nw == 7


def test_a_margin_that_leaves_no_image_is_rejected(seed002_camera):
    with pytest.raises(mpcvs.ScenarioError, match="margin_px"):
        scenario(seed002_camera).with_changes(constraints=mpcvs.Constraints(margin_px=600))


def _solve_form(problem, task, obs, weights, plan, form: str, solver: str) -> np.ndarray:
    """The plan of the ``form`` ("condensed" or "sparse") QP linearized at ``plan``, solved by
    ``solver`` (a back end of :mod:`mpcvs.mpc.qp_solvers`; Clarabel to 1e-11)."""
    from mpcvs.mpc.qp_solvers import QpLayout, make_backend

    qp = CompiledFunction(getattr(problem, f"{form}_qp")(), backend="casadi", sparse_outputs=True)
    qp(observation_vector(obs), plan.ravel(), task_vector(task), weights)
    if form == "sparse":
        lower, upper = problem.sparse_qp_row_bounds(task)
        index, point = problem.sparse_qp_plan_index(), qp.output("point")
    else:
        lower, upper = problem.qp_row_bounds(task)
        index, point = np.arange(plan.size), plan.ravel()
    layout = QpLayout(qp.output_sparsity("P"), qp.output_sparsity("A"), lower, upper, index)
    backend = make_backend(solver, layout, tolerance=1e-9, max_iterations=20000, polishing=True, time_limit=None)
    if solver == "qpsolvers:clarabel":
        backend.options.update(tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11, tol_ktratio=1e-9)
    offset = qp.output("offset")
    outcome = backend.solve(qp.output("P"), qp.output("q"), qp.output("A"), lower - offset, upper - offset, point)
    assert outcome.status == mpcvs.Status.OK, (form, solver, outcome.message)
    return outcome.x[index].reshape(plan.shape)


@pytest.mark.parametrize("model", [LocalModel(), GlobalModel()], ids=["local-frozen", "global"])
@pytest.mark.parametrize("solver", ["daqp", "qpsolvers:clarabel"])
def test_sparse_qp_has_the_condensed_qps_solution(seed002_camera, model, solver):
    """The multiple-shooting QP (states kept, copy states -- the previous twist of the rate limits,
    the workspace's slacks -- replaced by the controls) has the condensed QP's solution, solved by
    DAQP's workspace and by Clarabel through qpsolvers, at a point where rate limits are active."""
    sc = scenario(seed002_camera)
    problem = problem_for(ProblemStructure.of(model, 4, 6, sc.constraints))
    task = sc.servo_task(sc.camera)
    rng = np.random.default_rng(5)
    obs = observation_at(sc, sc.initial_pose, previous=rng.normal(scale=0.05, size=6))
    weights = MpcWeights(rate=0.3).vector(task.dt, 1.0)
    plan = rng.normal(scale=0.1, size=(problem.horizon, problem.nw))
    plan[:, 6:] = np.abs(plan[:, 6:])
    condensed, sparse_plan = (_solve_form(problem, task, obs, weights, plan, form, solver)
                              for form in ("condensed", "sparse"))
    change = np.diff(np.vstack([obs.previous_control, condensed[:, :6]]), axis=0)
    assert problem.nsig == 1 and np.isclose(np.abs(change), task.control.rate, rtol=0, atol=1e-6).any()
    # daqp (active set) solves both exactly: measured 6e-8 apart; the interior point of Clarabel
    # ends within a few 1e-6 of the optimum on these QPs
    np.testing.assert_allclose(sparse_plan, condensed, rtol=0, atol=1e-6 if solver == "daqp" else 2e-5)


def test_sparse_qp_has_the_condensed_qps_solution_on_the_panda():
    """The same on the Panda task's joint-space problem (the first step: from rest, acceleration
    limits active), with a joint-speed regularization of 0.1 that determines the arm's self-motion
    well (at the default 1e-6 it is a near-flat direction of the cost, along which the solvers'
    answers differ by 1e-2): the condensed QP by DAQP and by Clarabel, the sparse one by Clarabel
    (1e-9 apart; 6e-6 with a regularization of 1e-2). DAQP is not used on the sparse one: its
    Hessian is singular along the predicted joints' self-motion, which DAQP meets by proximal
    iterations, to 1e-6 here."""
    from mpcvs.mpc.models import JointSpaceModel

    sc = mpcvs.load_scenario(Path(__file__).resolve().parents[1] / "problems" / "panda-eye-in-hand-joint-limit.toml")
    task = sc.servo_task(sc.camera)
    problem = problem_for(ProblemStructure.of(JointSpaceModel().for_task(task), 4, 10, task.constraints,
                                              control=task.control))
    weights = MpcWeights(linear=0.1).vector(task.dt, 1.0)
    q0 = sc.initial_state
    cMo = sc.rig.camera_target(q0)
    points = transform_points(cMo, sc.target_points)
    obs = Observation(time=0.0, pixels=sc.camera.project(points), depths=points[:, 2].copy(), cMo=cMo,
                      points=points, wMc=np.eye(4), previous_control=np.zeros(7), joints=q0)
    plan = np.zeros((problem.horizon, problem.nw))
    exact = _solve_form(problem, task, obs, weights, plan, "condensed", "daqp")
    assert np.isclose(np.abs(exact[0]), task.control.rate, rtol=0, atol=1e-6).any()  # an acceleration limit
    for form in ("condensed", "sparse"):
        np.testing.assert_allclose(_solve_form(problem, task, obs, weights, plan, form, "qpsolvers:clarabel"),
                                   exact, rtol=0, atol=1e-6, err_msg=form)
