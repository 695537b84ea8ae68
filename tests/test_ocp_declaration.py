"""The declarative OCP (mpcvs.mpc.declaration) and user extensions of the visual servoing OCP.

A double integrator declared with the API is transcribed both ways; the multiple-shooting NLP
(IPOPT) and the condensed QP (OSQP) must agree with each other, with the closed-form least-squares
solution when no constraint is active, and with an NLP written by hand (casadi.Opti) when some are.
Extensions of PredictiveProblem are checked on the NLP solved by IPOPT.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import osqp
import pytest
from scipy import sparse

import mpcvs
from mpcvs.compiled import fingerprint
from mpcvs.controller import Observation
from mpcvs.errors import ConfigurationError
from mpcvs.geometry import pose_inverse, transform_points
from mpcvs.mpc.declaration import SLACK_QUADRATIC, OptimalControlProblem
from mpcvs.mpc.models import GlobalModel
from mpcvs.mpc.symbols import observation_vector, task_vector
from mpcvs.mpc.ocp import PredictiveProblem, ProblemStructure
from mpcvs.mpc.weights import MpcWeights

DT, N, X0 = 0.2, 12, np.array([0.0, 0.0, 0.0])  # position, velocity, previous acceleration
Q, R, QN = 1.0, 0.3, 10.0


def double_integrator(*, vmax: float = np.inf, amax: float = np.inf, jerk: float = np.inf,
                      ceiling: float | None = None, soft: bool = False, rho: float = 1.0):
    """Drive the position to the target parameter; optional speed, acceleration, jerk limits and
    a (soft) ceiling on the position."""
    ocp = OptimalControlProblem(horizon=N)
    pos, vel = ocp.state("position", 1), ocp.state("velocity", 1)
    acc = ocp.control("acceleration", 1, lower=-amax, upper=amax)
    previous = ocp.previous("acceleration")
    target = ocp.parameter("target", 1)
    ocp.set_next("position", pos + DT * vel + 0.5 * DT**2 * acc)
    ocp.set_next("velocity", vel + DT * acc)
    ocp.output("error", pos - target)
    ocp.add_residual("tracking", lambda k: (np.sqrt(QN) if k == N else np.sqrt(Q)) * ocp["error"], stages="states")
    ocp.add_residual("effort", np.sqrt(R) * acc)  # stages deduced: "controls"
    if np.isfinite(vmax):
        ocp.add_constraint("speed", vel, stages="states", lower=-vmax, upper=vmax)
    if np.isfinite(jerk):
        ocp.add_constraint("jerk", acc - previous, stages="controls", lower=-jerk, upper=jerk)
    if ceiling is not None:
        ocp.add_constraint("ceiling", pos, stages="states", upper=ceiling, soft=soft, penalty=rho)
    return ocp


def solve_nlp(ocp: OptimalControlProblem, z0: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, dict]:
    """IPOPT on the multiple-shooting NLP; the plan (N, nw) and the solution."""
    layout = ocp.nlp()
    b = ocp.nlp_bounds(z0)
    solver = ca.nlpsol("s", "ipopt", {k: layout[k] for k in ("x", "p", "f", "g")},
                       {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10}})
    sol = solver(x0=np.zeros(layout["x"].numel()), p=p, **b)
    assert solver.stats()["success"], solver.stats()["return_status"]
    x = np.asarray(sol["x"]).ravel()
    return x[layout["w_all"]].reshape(N, -1), sol


def solve_qp(ocp: OptimalControlProblem, z0: np.ndarray, p: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """OSQP on the condensed QP linearized at ``reference`` (N, nw)."""
    out = ocp.condensed_qp()(z0, reference.ravel(), p)
    p_upper, q, a, offset = (out[0], np.asarray(out[1]).ravel(), out[2], np.asarray(out[3]).ravel())
    lo, hi = ocp.qp_row_bounds()
    solver = osqp.OSQP()
    solver.setup(P=sparse.csc_matrix(np.asarray(ca.DM(p_upper))), q=q, A=sparse.csc_matrix(np.asarray(ca.DM(a))),
                 l=lo - offset, u=hi - offset, verbose=False, eps_abs=1e-10, eps_rel=1e-10, polishing=True,
                 max_iter=100000)
    result = solver.solve(raise_error=False)
    assert result.info.status_val == osqp.SolverStatus.OSQP_SOLVED, result.info.status
    return result.x.reshape(N, -1)


def hand_written(target: float, vmax: float, amax: float, jerk: float) -> np.ndarray:
    """The same double integrator written directly with casadi.Opti (no declaration)."""
    opti = ca.Opti()
    x, u = opti.variable(2, N + 1), opti.variable(1, N)
    opti.subject_to(x[:, 0] == X0[:2])
    cost = 0
    for k in range(N):
        opti.subject_to(x[0, k + 1] == x[0, k] + DT * x[1, k] + 0.5 * DT**2 * u[k])
        opti.subject_to(x[1, k + 1] == x[1, k] + DT * u[k])
        opti.subject_to(opti.bounded(-vmax, x[1, k + 1], vmax))
        opti.subject_to(opti.bounded(-amax, u[k], amax))
        opti.subject_to(opti.bounded(-jerk, u[k] - (u[k - 1] if k else X0[2]), jerk))
        cost += R * u[k] ** 2 + (Q if k + 1 < N else QN) * (x[0, k + 1] - target) ** 2
    opti.minimize(cost)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-10})
    return np.asarray(opti.solve().value(u)).ravel()


# --------------------------------------------------------------------------- generic OCP

def test_unconstrained_double_integrator_matches_the_closed_form():
    ocp = double_integrator()
    p = np.array([1.0])
    plan_nlp, _ = solve_nlp(ocp, X0, p)
    plan_qp = solve_qp(ocp, X0, p, np.zeros((N, 1)))
    # closed form: positions are linear in the accelerations, pos = G a; least squares
    g = np.array([[((k - j) - 0.5) * DT**2 if j < k else 0.0 for j in range(N)] for k in range(1, N + 1)])
    weights = np.sqrt(np.r_[np.full(N - 1, Q), QN])
    stacked = np.vstack([weights[:, None] * g, np.sqrt(R) * np.eye(N)])
    closed, *_ = np.linalg.lstsq(stacked, np.r_[weights * p[0], np.zeros(N)], rcond=None)
    np.testing.assert_allclose(plan_nlp[:, 0], closed, atol=1e-7)
    np.testing.assert_allclose(plan_qp[:, 0], closed, atol=1e-7)


def test_constrained_double_integrator_nlp_qp_and_hand_written_agree():
    vmax, amax, jerk = 0.35, 0.8, 0.3
    ocp = double_integrator(vmax=vmax, amax=amax, jerk=jerk)
    p = np.array([1.0])
    plan_nlp, _ = solve_nlp(ocp, X0, p)
    plan_qp = solve_qp(ocp, X0, p, np.zeros((N, 1)))
    reference = hand_written(1.0, vmax, amax, jerk)
    np.testing.assert_allclose(plan_nlp[:, 0], reference, atol=1e-6)
    np.testing.assert_allclose(plan_qp[:, 0], reference, atol=1e-6)
    # the limits are active: the jerk at the start, the speed later
    assert np.isclose(np.abs(np.diff(np.r_[0.0, reference])).max(), jerk, atol=1e-6)
    states = np.asarray(ocp.rollout_function()(X0, plan_nlp.ravel(), p))
    assert np.isclose(states[1].max(), vmax, atol=1e-6)
    layout = ocp.nlp()
    assert sum(layout["equality"]) == 3 * N  # the dynamics rows only
    assert set(layout["groups"][0]) == {"dynamics", "jerk"}
    assert list(layout["groups"][N]) == ["speed"]
    np.testing.assert_array_equal(layout["groups"][0]["dynamics"], np.arange(3))


def test_soft_constraint_is_an_exact_penalty():
    ceiling = 0.6
    hard_plan, hard = solve_nlp(double_integrator(ceiling=ceiling), X0, np.array([1.0]))
    multipliers = np.asarray(hard["lam_g"]).ravel()
    layout = double_integrator(ceiling=ceiling).nlp()
    lam = max(abs(multipliers[g["ceiling"]]).max() for g in layout["groups"][1:])
    assert lam > 0.1  # the ceiling is active
    # rho above the largest multiplier: the soft problem has the hard solution
    z0 = np.r_[X0, 0.0]  # the slack state starts at zero
    strong = double_integrator(ceiling=ceiling, soft=True, rho=2 * lam)
    plan, _ = solve_nlp(strong, z0, np.array([1.0]))
    np.testing.assert_allclose(plan[:, 0], hard_plan[:, 0], atol=1e-4)  # (up to the small quadratic term)
    assert np.abs(plan[:, 1]).max() < 1e-6
    np.testing.assert_allclose(solve_qp(strong, z0, np.array([1.0]), np.zeros((N, 2))), plan, atol=1e-6)
    # rho below it: the ceiling is crossed, by exactly the slack of each step
    weak = double_integrator(ceiling=ceiling, soft=True, rho=0.2 * lam)
    plan, _ = solve_nlp(weak, z0, np.array([1.0]))
    states = np.asarray(weak.rollout_function()(z0, plan.ravel(), [1.0]))
    violation = np.maximum(states[0, 1:] - ceiling, 0)
    assert violation.max() > 0.05
    np.testing.assert_allclose(plan[:, 1], violation, atol=1e-6)
    np.testing.assert_allclose(solve_qp(weak, z0, np.array([1.0]), np.zeros((N, 2))), plan, atol=1e-6)
    # the layout: one slack state and control, bounded below by zero, penalized in f
    assert weak.soft == ("ceiling",) and weak.z.numel() == 4 and weak.w.numel() == 2
    lo, _ = weak.control_bounds()
    np.testing.assert_array_equal(lo[1:], [0.0])
    nlp = weak.nlp()
    f = ca.Function("f", [nlp["x"], nlp["p"]], [nlp["f"]])
    x = np.zeros(nlp["x"].numel())
    x[nlp["w_index"][3][1]] = 0.5
    assert float(f(x, [0.0])) == pytest.approx(0.2 * lam * 0.5 + SLACK_QUADRATIC * 0.25, rel=1e-12)


def test_bounds_change_between_solves_without_rebuilding():
    ocp = double_integrator(vmax=0.35)
    layout = ocp.nlp()
    first = ocp.nlp_bounds(X0)
    ocp.set_bounds("speed", -0.2, 0.2)
    assert ocp.nlp() is layout
    second = ocp.nlp_bounds(X0)
    assert second["ubg"].max() == 0.2 and first["ubg"].max() == 0.35
    plan, _ = solve_nlp(ocp, X0, np.array([1.0]))
    assert np.asarray(ocp.rollout_function()(X0, plan.ravel(), [1.0]))[1].max() == pytest.approx(0.2, abs=1e-6)


def test_control_horizon_holds_the_last_control():
    ocp = double_integrator(amax=0.8)
    qp = ocp.condensed_qp(control_horizon=3)
    assert qp.size1_in(1) == 3 and qp.size1_out(2) == ocp.qp_row_bounds(3)[0].size == 3
    with pytest.raises(ConfigurationError, match="control_horizon"):
        ocp.condensed_qp(control_horizon=N + 1)


def test_condensed_qp_of_a_linear_problem_does_not_depend_on_the_reference():
    """Linear dynamics, quadratic cost: the QP is the problem at any reference plan, so the
    control bounds (the identity rows, zero offset) hold whatever the reference."""
    ocp = double_integrator(vmax=0.35, amax=0.8, jerk=0.3)
    p = np.array([1.0])
    at_zero = solve_qp(ocp, X0, p, np.zeros((N, 1)))
    at_bound = solve_qp(ocp, X0, p, np.full((N, 1), 0.8))
    np.testing.assert_allclose(at_bound, at_zero, atol=1e-7)
    out = ocp.condensed_qp()(X0, np.full(N, 0.8), p)
    np.testing.assert_array_equal(np.asarray(out[3]).ravel()[-N:], np.zeros(N))
    assert np.abs(at_bound).max() <= 0.8 + 1e-9


# --------------------------------------------------------------------------- bad declarations

def declared() -> tuple[OptimalControlProblem, ca.SX, ca.SX]:
    ocp = OptimalControlProblem(horizon=4)
    x = ocp.state("x", 2)
    u = ocp.control("u", 1)
    ocp.set_next("x", x + ca.vertcat(0, u))
    return ocp, x, u


@pytest.mark.parametrize("declare, match", [
    (lambda o, x, u: o.set_next("y", x), "unknown state 'y'"),
    (lambda o, x, u: o.set_next("x", u), "state 'x': next value has size 1"),
    (lambda o, x, u: o.state("x", 3), "state 'x': the name is already declared"),
    (lambda o, x, u: o.state("z", 0), "'z': size = 0"),
    (lambda o, x, u: o.add_residual("cost", x, stages=[0, 5]), "residual 'cost': stages .* out of range 0..4"),
    (lambda o, x, u: o.add_residual("cost", x, stages="middle"), "residual 'cost': stages = 'middle'"),
    (lambda o, x, u: o.add_constraint("c", x, upper=[1.0, 2.0, 3.0]), "bounds of 'c': 1 lower and 3 upper values, expected 2"),
    (lambda o, x, u: o.add_constraint("c", x, lower=1.0, upper=0.0), "bounds of 'c': need lower <= upper"),
    (lambda o, x, u: o.set_bounds("speed", 0, 1), "'speed' is not a declared control or constraint"),
    (lambda o, x, u: o.add_constraint("c", u, soft=True), "constraint 'c': only state constraints"),
    (lambda o, x, u: o["velocity"], "unknown .* 'velocity'"),
    (lambda o, x, u: o.add_residual("m", ca.SX.sym("m", 2, 2)), "residual 'm': must be a column"),
    (lambda o, x, u: o.add_linear_cost("l", x, stages="controls") or o.nlp(), "linear cost 'l': must be a scalar"),
    (lambda o, x, u: o.add_residual("r", u, stages="all") or o.nlp(), "residual 'r': involves a control at stage N"),
    (lambda o, x, u: o.add_residual("r", ca.SX.sym("stray")) or o.nlp(), "stage 1: a term among \\['r'\\]"),
    (lambda o, x, u: o.add_constraint("c", x) or o.nlp_bounds(np.zeros(2)), "constraint 'c': bounds not set"),
    (lambda o, x, u: o.nlp_bounds(np.zeros(3)), "initial state: length 3, expected 2"),
    (lambda o, x, u: (o.state("v", 1), o.nlp()), "state 'v': no next value"),
    (lambda o, x, u: (o.nlp(), o.add_residual("late", x)), "residual 'late': the problem is already transcribed"),
    (lambda o, x, u: o.add_constraint("c", lambda k: x if k < 4 else x[0], stages="states", upper=1.0) or o.nlp(),
     "constraint 'c': 1 rows at stage 4, 2 at stage 1"),
])
def test_bad_declarations_name_the_term(declare, match):
    ocp, x, u = declared()
    with pytest.raises(ConfigurationError, match=match):
        declare(ocp, x, u)


# --------------------------------------------------------------------------- visual servoing

CONSTRAINTS = mpcvs.Constraints(margin_px=20, z_min=0.1, max_linear=0.5, max_angular=0.8)
HEIGHT = -0.72  # the camera (world = object frame) must stay below this z: at least 0.72 m away


def keep_away(ocp: OptimalControlProblem) -> None:
    """A user's extension: a bound on the predicted camera z and a penalty on vz squared."""
    ocp.add_constraint("keep_away", ocp["position"][2], stages="states", upper=HEIGHT)
    ocp.add_residual("vz", 0.5 * ocp["twist"][2], stages="controls")


def servo_setup(camera: mpcvs.PinholeCamera, extensions=()):
    sc = mpcvs.Scenario(name="approach", camera=camera, target_points=mpcvs.square_target(0.2),
                        initial_pose=mpcvs.pose([0.06, -0.05, 0.8], rpy_deg=[8, -6, 40]),
                        desired_pose=mpcvs.pose([0, 0, 0.5]), constraints=CONSTRAINTS)
    task = sc.servo_task(sc.camera)
    cMo = sc.initial_pose
    points = transform_points(cMo, sc.target_points)
    obs = Observation(time=0.0, pixels=sc.camera.project(points), depths=points[:, 2].copy(), cMo=cMo,
                      points=points, wMc=pose_inverse(cMo), previous_control=np.zeros(6))
    problem = PredictiveProblem(ProblemStructure.of(GlobalModel(), 4, 10, CONSTRAINTS, extensions=extensions))
    z0, theta = (np.asarray(v).ravel() for v in problem.initial_function()(observation_vector(obs), task_vector(task)))
    weights = MpcWeights(feature=100.0, reference=False, motion=0.01).vector(task.dt, 1.0)  # the goal, quickly
    return problem, task, obs, z0, np.concatenate([task_vector(task), theta, weights]), weights


def solve_servo(problem: PredictiveProblem, task, z0: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    layout = problem.nlp_layout()
    b = problem.nlp_bounds(task, z0)
    solver = ca.nlpsol("s", "ipopt", {k: layout[k] for k in ("x", "p", "f", "g")},
                       {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-9}})
    guess = np.zeros(layout["x"].numel())
    guess[layout["z_all"]] = np.asarray(problem.rollout_function()(z0, np.zeros(problem.horizon * problem.nw),
                                                                    params)).ravel(order="F")
    sol = solver(x0=guess, p=params, **b)
    assert solver.stats()["success"], solver.stats()["return_status"]
    x = np.asarray(sol["x"]).ravel()
    plan = x[layout["w_all"]].reshape(problem.horizon, problem.nw)
    position = ca.Function("position", [problem.z, problem.p], [problem.ocp["position"]])
    heights = [float(position(x[idx], params)[2]) for idx in layout["z_index"][1:]]
    return plan, np.array(heights)


def test_an_extension_adds_an_active_constraint_and_a_cost_term(seed002_camera):
    plain, task, obs, z0, params, weights = servo_setup(seed002_camera)
    extended, *_ = servo_setup(seed002_camera, extensions=[keep_away])
    _, plain_heights = solve_servo(plain, task, z0, params)
    assert plain_heights.max() > HEIGHT + 0.02  # without the extension the camera comes closer
    plan, heights = solve_servo(extended, task, z0, params)
    assert heights.max() <= HEIGHT + 1e-7
    assert heights.max() == pytest.approx(HEIGHT, abs=1e-6)  # active
    # the rows and the cost term are in both transcriptions
    layout, by_name = extended.nlp_layout(), extended.ocp.nlp()
    assert all("keep_away" in by_name["groups"][k] for k in range(1, 11))
    assert layout["g"].numel() == plain.nlp_layout()["g"].numel() + 10
    f_plain = ca.Function("f", [plain.nlp_layout()["x"], plain.p], [plain.nlp_layout()["f"]])
    f_ext = ca.Function("f", [layout["x"], extended.p], [layout["f"]])
    x = np.zeros(layout["x"].numel())  # consistent states (a zero-twist rollout), random controls
    x[layout["z_all"]] = np.asarray(extended.rollout_function()(z0, np.zeros(10 * extended.nw), params)).ravel(order="F")
    x[layout["w_all"]] = np.random.default_rng(1).normal(scale=0.1, size=layout["w_all"].size)
    vz = x[layout["w_all"]].reshape(10, -1)[:, 2]
    assert float(f_ext(x, params) - f_plain(x, params)) == pytest.approx(0.25 * (vz**2).sum(), rel=1e-8)
    lo, hi = extended.qp_row_bounds(task)
    assert (hi == HEIGHT).sum() == 10
    # PredictiveProblem's QP is the declaration's, from the observation (zero offsets on the
    # identity rows: the bounds limit the plan, not its change from the reference)
    from_observation = extended.condensed_qp()(observation_vector(obs), plan.ravel(), task_vector(task), weights)
    generic = extended.ocp.condensed_qp()(z0, plan.ravel(), params)
    for i in range(4):
        np.testing.assert_allclose(np.asarray(ca.DM(from_observation[i])), np.asarray(ca.DM(generic[i])),
                                   rtol=1e-12, atol=1e-12)
    assert np.abs(np.asarray(generic[3]).ravel()[-plan.size:]).max() == 0.0
    # the condensed QP linearized at the NLP solution gives it back (a Gauss-Newton SQP fixed point)
    out = extended.ocp.condensed_qp()(z0, plan.ravel(), params)
    solver = osqp.OSQP()
    solver.setup(P=sparse.csc_matrix(np.asarray(ca.DM(out[0]))), q=np.asarray(out[1]).ravel(),
                 A=sparse.csc_matrix(np.asarray(ca.DM(out[2]))), l=lo - np.asarray(out[3]).ravel(),
                 u=hi - np.asarray(out[3]).ravel(), verbose=False, eps_abs=1e-9, eps_rel=1e-9, polishing=True,
                 max_iter=200000)
    result = solver.solve(raise_error=False)
    assert result.info.status_val == osqp.SolverStatus.OSQP_SOLVED
    np.testing.assert_allclose(result.x.reshape(plan.shape), plan, atol=1e-5)


def test_extensions_are_part_of_the_problem_structure(seed002_camera):
    """Problems are cached by the fingerprint of their structure: different extensions (other
    code, other captured values, another order) are other problems; the same code and captured
    values are the same problem."""
    def limit(height):
        def extension(ocp):
            ocp.add_constraint("limit", ocp["position"][2], upper=height)
        return extension

    def key(*extensions):
        return fingerprint(ProblemStructure.of(GlobalModel(), 4, 10, CONSTRAINTS, extensions=extensions))

    keys = {key(*ext) for ext in ([keep_away], [limit(-0.7)], [limit(-0.6)], [keep_away, limit(-0.7)],
                                  [limit(-0.7), keep_away])}
    assert len(keys) == 5 and key() not in keys
    assert key(limit(-0.7)) == key(limit(-0.7))  # same code and closure
    array = np.array([0.1])
    assert key(lambda ocp: ocp.add_residual("r", array[0] * ocp["twist"])) != \
        key(lambda ocp: ocp.add_residual("r", 2 * array[0] * ocp["twist"]))  # other code
    with pytest.raises(ConfigurationError, match="extensions"):
        ProblemStructure.of(GlobalModel(), 4, 10, CONSTRAINTS, extensions=[42])
