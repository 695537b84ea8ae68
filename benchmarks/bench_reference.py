"""The reference problem of the predictive-quality issue, in do-mpc, in mpcvs and in MVTB.

Run from the repository root: ``python benchmarks/bench_reference.py [--quick] [--repeat R]
[--gain G] [--json PATH]`` (needs the ``bench`` extra: ``pip install -e ".[bench]"``). Prints markdown tables.

The reference problem: a 640 x 480 camera, fx = fy = 800 px, principal point (320, 240); a 0.4 m
square target (4 corners in the plane z = 0 of the object frame, in the order of
``mpcvs.square_target``); start cMo = (0.1, 0.05, 1.3) m turned 150 deg about the optical axis;
goal cMo = (0, 0, 1) m; N = 10, dt = 0.05 s; 10 px image margin, Z >= 0.1 m, |v_i| <= 0.5 m/s,
|w_i| <= 1 rad/s; a run stops when every point is within 0.5 px of its goal (the largest of the
four pixel distances), when a point leaves the image, or after 10 s.

1. **do-mpc**, written as a do-mpc user writes it: a discrete-time ``do_mpc.model.Model`` whose 12
   states are the camera-frame coordinates of the 4 points, input the camera twist (v, w), next
   state one RK4 step of P_dot = -v - w x P over dt, the pixels as model expressions; cost
   ``||s - s*||^2 / 1e4`` (pixels) as ``lterm`` and ``mterm`` plus ``0.01 u^T diag(1,1,1,.3,.3,.3) u``
   in ``lterm`` (do-mpc's ``set_rterm`` penalizes the *change* of the input, so it is set to zero
   here); twist bounds through ``mpc.bounds``; the image margin and the depth limit as **hard**
   ``set_nl_cons`` constraints (``expr <= 0``). do-mpc imposes ``set_nl_cons`` at the start of each
   interval, k = 0..N-1 (k = 0 is the measured state; the terminal state x_N is not constrained).
   IPOPT (do-mpc's solver) is silenced through ``nlpsol_opts``; do-mpc warm-starts every solve from
   the previous solution and multipliers (not shifted). The plant is exact: the twist, constant
   over dt, moves the camera by ``expm`` of the 4x4 twist matrix.
2. **mpcvs**: the same problem as an ``mpcvs.Scenario`` run by ``mpcvs.simulate`` (same exact
   motion, same stopping rules), for the predictive controllers with their default weights, in the
   same process, at a gain chosen so that ``nmpc-rti``'s steps to 0.5 px agree with do-mpc's
   within 15 % (the first of 4, 5, 6, 8 /s that does; ``--gain`` sets it); the table prints the
   solver's share of each step (solve median / step median) and the ratio to do-mpc's step
   median. At the default gain (lambda = 1/s) they track the exponential reference e_ref_k = exp(-lambda k dt) e_0 with a
   small price on the feature motion (``mpcvs.MpcWeights``), so they converge at the rate of a
   classical law of gain 1/s, not as fast as the twist bounds allow as do-mpc's cost (the pixel
   error to the goal) does: compare the steps per second of computation (the step medians), not
   the step counts. ``nmpc-rti`` is one condensed Gauss-Newton QP of the global model per period,
   ``nmpc-sqp`` the same iterated to convergence; Fatrop runs twice, its functions evaluated by
   CasADi and by generated C (``codegen=true``: compiled at the first run, cached on disk).
3. **MVTB** (machinevision-toolbox-python): its ``IBVS`` class, and its ``visjac_p`` with
   ``np.linalg.pinv`` in the exact plant above, beside ``ibvs-current`` (gain 0.5 /s).

Timings: the medians and 95th percentiles are over the steps of ``--repeat`` closed-loop runs,
without the first step of each run (cold start) and, for mpcvs, without the last row (no step).
"step" is the whole controller step (``mpc.make_step``; ``run.compute_time``), "solve" the
solver's own time (IPOPT's ``t_wall_total`` for do-mpc; ``run.solve_time``). The machine is shared,
so single numbers move by tens of percent between runs; compare medians.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import platform
import signal
import sys
import time
import traceback
import warnings
from importlib import metadata
from typing import Any, Callable

import numpy as np
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

# run from the repository root: use this checkout's mpcvs, not whatever is installed
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

# ----------------------------------------------------------------------------- the reference problem

WIDTH, HEIGHT = 640, 480
FX = FY = 800.0
U0, V0 = 320.0, 240.0
SIDE = 0.4
START_T, START_RPY_DEG = (0.1, 0.05, 1.3), (0.0, 0.0, 150.0)
GOAL_T = (0.0, 0.0, 1.0)
HORIZON, DT, DURATION = 10, 0.05, 10.0
MARGIN_PX, Z_MIN, MAX_V, MAX_W = 10.0, 0.1, 0.5, 1.0
TOL_PX = 0.5
FEATURE_SCALE = 1e4                 # cost ||s - s*||^2 / 1e4, pixels
INPUT_WEIGHTS = 0.01 * np.array([1, 1, 1, 0.3, 0.3, 0.3])
IBVS_GAIN = 0.5                     # 1/s, mpcvs's default
#: The classical laws get longer: at 0.5/s the error only decays as exp(-0.5 t) (about 2.9 px at 10 s)
IBVS_DURATION = 20.0

MPCVS_NAMES = ("nmpc-fatrop", "nmpc-ipopt", "nmpc-rti", "nmpc-sqp", "qp-mpc-daqp", "qp-mpc")
QUICK_NAMES = ("nmpc-fatrop", "nmpc-ipopt", "nmpc-rti", "nmpc-sqp", "qp-mpc-daqp")

#: What the issue reports for do-mpc (measured earlier on this kind of machine): steps, step median ms
ISSUE_DOMPC = (64, 12.5)


def square_points(side: float = SIDE) -> np.ndarray:
    """(4, 3) corners in the object frame: (-a,-a), (a,-a), (a,a), (-a,a), z = 0."""
    a = side / 2
    return np.array([[-a, -a, 0.0], [a, -a, 0.0], [a, a, 0.0], [-a, a, 0.0]])


def homogeneous(rotation: np.ndarray, translation: Any) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rotation, translation
    return m


def start_pose() -> np.ndarray:
    """cMo at the start: R = Rz(yaw) Ry(pitch) Rx(roll) (rpy = [0, 0, 150] deg)."""
    r = Rotation.from_euler("ZYX", START_RPY_DEG[::-1], degrees=True).as_matrix()
    return homogeneous(r, START_T)


def goal_pose() -> np.ndarray:
    return homogeneous(np.eye(3), GOAL_T)


def camera_points(cMo: np.ndarray, target: np.ndarray) -> np.ndarray:
    return target @ cMo[:3, :3].T + cMo[:3, 3]


def project(points: np.ndarray) -> np.ndarray:
    """(N, 3) camera-frame points -> (N, 2) pixels."""
    return np.column_stack([FX * points[:, 0] / points[:, 2] + U0, FY * points[:, 1] / points[:, 2] + V0])


def twist_matrix(xi: np.ndarray) -> np.ndarray:
    v, w = xi[:3], xi[3:]
    return np.array([[0, -w[2], w[1], v[0]], [w[2], 0, -w[0], v[1]], [-w[1], w[0], 0, v[2]], [0, 0, 0, 0]])


def plant_step(points: np.ndarray, xi: np.ndarray, dt: float) -> np.ndarray:
    """Exact motion: the camera moves by cMc' = expm([xi] dt); the points in the new frame are
    c'Mc P = expm(-[xi] dt) P (the solution of P_dot = -v - w x P with xi constant)."""
    m = expm(-twist_matrix(np.asarray(xi, float).ravel()) * dt)
    return points @ m[:3, :3].T + m[:3, 3]


def pixel_error(pixels: np.ndarray, desired: np.ndarray) -> float:
    """The largest distance (px) of a point to its goal (mpcvs's ``pixel_error``)."""
    return float(np.sqrt(((pixels - desired) ** 2).sum(axis=1)).max())


def border_distance(pixels: np.ndarray) -> float:
    """Smallest distance (px) of a point to the image border; < 0 outside."""
    return float(min(pixels[:, 0].min(), (WIDTH - pixels[:, 0]).min(), pixels[:, 1].min(),
                     (HEIGHT - pixels[:, 1]).min()))


TARGET = square_points()
P_START = camera_points(start_pose(), TARGET)
S_STAR = project(camera_points(goal_pose(), TARGET))       # (4, 2) desired pixels


def summarize(times_s: list[np.ndarray]) -> tuple[float, float]:
    """(median, p95) in ms over the concatenated per-step times."""
    t = np.concatenate([np.asarray(x, float) for x in times_s]) * 1e3 if times_s else np.zeros(0)
    if t.size == 0:
        return math.nan, math.nan
    return float(np.median(t)), float(np.percentile(t, 95))


def closed_loop(step: Callable[[np.ndarray, np.ndarray], np.ndarray], duration: float = DURATION
                ) -> dict[str, Any]:
    """Run ``step(points, pixels) -> twist`` on the exact plant with the stopping rules above;
    times every ``step`` call."""
    points = P_START.copy()
    n_steps = int(round(duration / DT))
    times, borders, twists = [], [], []
    outcome = "time_limit"
    for k in range(n_steps + 1):
        pixels = project(points)
        borders.append(border_distance(pixels))
        err = pixel_error(pixels, S_STAR)
        if points[:, 2].min() <= 1e-3:
            outcome = "camera_plane"
            break
        if borders[-1] < 0:
            outcome = f"left_image at step {k}"
            break
        if err <= TOL_PX:
            outcome = "converged"
            break
        if k == n_steps:
            break
        start = time.perf_counter()
        xi = np.asarray(step(points, pixels), float).ravel()
        times.append(time.perf_counter() - start)
        if not np.isfinite(xi).all():
            outcome = "non_finite twist"
            break
        twists.append(xi)
        points = plant_step(points, xi, DT)
    return {"outcome": outcome, "steps": len(times), "final_error_px": err, "min_border_px": min(borders),
            "times": np.array(times), "twists": np.array(twists)}


def closed_loop_ibvs(step: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> dict[str, Any]:
    return closed_loop(step, IBVS_DURATION)


# ----------------------------------------------------------------------------- 1. do-mpc

def build_dompc() -> Any:
    """The reference problem as a do-mpc MPC (module docstring)."""
    import casadi as ca
    import do_mpc

    model = do_mpc.model.Model("discrete", "SX")
    pts = [model.set_variable(var_type="_x", var_name=f"P{i}", shape=(3, 1)) for i in range(4)]
    v = model.set_variable(var_type="_u", var_name="v", shape=(3, 1))
    w = model.set_variable(var_type="_u", var_name="w", shape=(3, 1))

    def kinematics(p: Any) -> Any:
        return -v - ca.cross(w, p)

    for i, p in enumerate(pts):                       # one RK4 step over dt, twist constant
        k1 = kinematics(p)
        k2 = kinematics(p + DT / 2 * k1)
        k3 = kinematics(p + DT / 2 * k2)
        k4 = kinematics(p + DT * k3)
        model.set_rhs(f"P{i}", p + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4))

    u_px = [FX * p[0] / p[2] + U0 for p in pts]
    v_px = [FY * p[1] / p[2] + V0 for p in pts]
    s = model.set_expression("s", ca.vertcat(*[ca.vertcat(a, b) for a, b in zip(u_px, v_px)]))
    s_star = ca.DM(S_STAR.reshape(-1))
    model.set_expression("feature_cost", ca.sumsqr(s - s_star) / FEATURE_SCALE)
    model.setup()

    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = HORIZON
    mpc.settings.t_step = DT
    mpc.settings.store_full_solution = False
    # silent IPOPT; record_time keeps IPOPT's own t_wall_total in mpc.solver_stats
    mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0, "record_time": True}

    u = ca.vertcat(model.u["v"], model.u["w"])
    input_cost = u.T @ ca.diag(ca.DM(INPUT_WEIGHTS)) @ u
    # lterm is summed over k = 0..N-1 (k = 0: a constant), mterm on x_N
    mpc.set_objective(lterm=model.aux["feature_cost"] + input_cost, mterm=model.aux["feature_cost"])
    # set_rterm is do-mpc's penalty on the input *change* u_k - u_{k-1}; the reference cost has none
    mpc.set_rterm(v=0.0, w=0.0)

    mpc.bounds["lower", "_u", "v"] = -MAX_V * np.ones((3, 1))
    mpc.bounds["upper", "_u", "v"] = MAX_V * np.ones((3, 1))
    mpc.bounds["lower", "_u", "w"] = -MAX_W * np.ones((3, 1))
    mpc.bounds["upper", "_u", "w"] = MAX_W * np.ones((3, 1))

    # hard nonlinear constraints, expr <= ub, written on the set-up model's variables (model.x,
    # model.aux): image margin (16 rows) and depth (4 rows)
    s = model.aux["s"]
    us, vs = s[0::2], s[1::2]
    margin = ca.vertcat(MARGIN_PX - us, us - (WIDTH - MARGIN_PX), MARGIN_PX - vs, vs - (HEIGHT - MARGIN_PX))
    mpc.set_nl_cons("margin", margin, ub=0.0, soft_constraint=False)
    depth = ca.vertcat(*[model.x[f"P{i}"][2] for i in range(4)])
    mpc.set_nl_cons("depth", Z_MIN - depth, ub=0.0, soft_constraint=False)
    mpc.setup()

    mpc.x0 = P_START.reshape(-1)                      # states P0, P1, P2, P3 in declaration order
    mpc.set_initial_guess()
    return mpc


def run_dompc(repeat: int) -> dict[str, Any]:
    results, step_times, solve_times, setups, failures = [], [], [], [], 0
    for _ in range(repeat):
        start = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            mpc = build_dompc()
        setups.append(time.perf_counter() - start)
        solves: list[float] = []

        def step(points: np.ndarray, pixels: np.ndarray) -> np.ndarray:
            nonlocal failures
            u0 = mpc.make_step(points.reshape(-1))
            stats = mpc.solver_stats
            solves.append(stats.get("t_wall_total", math.nan))
            failures += 0 if stats.get("success", False) else 1
            return u0

        r = closed_loop(step)
        results.append(r)
        step_times.append(r["times"][1:])
        solve_times.append(np.array(solves[1:]))
    first = results[0]
    med, p95 = summarize(step_times)
    return {"controller": "do-mpc (IPOPT, hard set_nl_cons)", "outcome": first["outcome"], "steps": first["steps"],
            "final_error_px": first["final_error_px"], "step_med_ms": med, "step_p95_ms": p95,
            "solve_med_ms": summarize(solve_times)[0], "min_border_px": first["min_border_px"],
            "setup_s": float(np.median(setups)),
            "notes": f"{failures} IPOPT non-success over {repeat} run(s)" if failures else "",
            "first_twist": first["twists"][0].tolist() if len(first["twists"]) else None}


# ----------------------------------------------------------------------------- 2. mpcvs

def mpcvs_scenario() -> Any:
    import mpcvs

    camera = mpcvs.PinholeCamera(fx=FX, fy=FY, u0=U0, v0=V0, width=WIDTH, height=HEIGHT)
    return mpcvs.Scenario(
        name="reference", camera=camera, target_points=mpcvs.square_target(SIDE),
        initial_pose=mpcvs.pose(list(START_T), rpy_deg=list(START_RPY_DEG)),
        desired_pose=mpcvs.pose(list(GOAL_T)),
        simulation=mpcvs.SimulationSettings(dt=DT, duration=DURATION, tolerance_px=TOL_PX),
        constraints=mpcvs.Constraints(margin_px=MARGIN_PX, z_min=Z_MIN, max_linear=MAX_V, max_angular=MAX_W))


def check_same_problem(scenario: Any) -> None:
    """The mpcvs scenario and the hand-written problem must agree (poses, points, pixels)."""
    if not (np.allclose(scenario.initial_pose, start_pose(), atol=1e-12)
            and np.allclose(scenario.desired_pose, goal_pose(), atol=1e-12)
            and np.allclose(scenario.target_points, TARGET)):
        raise SystemExit("mpcvs.pose / square_target disagree with the reference problem written here")
    if not np.allclose(scenario.camera.project(P_START), project(P_START)):
        raise SystemExit("mpcvs.PinholeCamera.project disagrees with the projection written here")


#: The steps to 0.5 px of mpcvs and do-mpc agree within this fraction at the chosen gain.
GAIN_MATCH = 0.15
GAIN_CANDIDATES = (4.0, 5.0, 6.0, 8.0)


def matched_gain(scenario: Any, target_steps: int | None) -> tuple[float, dict[float, int]]:
    """The first gain of :data:`GAIN_CANDIDATES` at which nmpc-rti converges in a number of steps
    within :data:`GAIN_MATCH` of do-mpc's (else the closest), and the steps by gain tried."""
    import mpcvs
    from mpcvs.registry import make_controller

    if not target_steps:
        return GAIN_CANDIDATES[0], {}
    tried: dict[float, int] = {}
    for gain in GAIN_CANDIDATES:
        run = mpcvs.simulate(scenario, make_controller(f"nmpc-rti:horizon={HORIZON},gain={gain:g}"))
        tried[gain] = int(run.meta["metrics"]["steps"]) if run.converged else 10 ** 6
        if abs(tried[gain] - target_steps) <= GAIN_MATCH * target_steps:
            return gain, tried
    return min(tried, key=lambda g: abs(tried[g] - target_steps)), tried


def run_mpcvs(spec: str, scenario: Any, repeat: int, duration: float | None = None) -> dict[str, Any]:
    import mpcvs
    from mpcvs.registry import make_controller

    start = time.perf_counter()
    controller = make_controller(spec)
    mpcvs.simulate(scenario, controller, duration=2 * DT)   # builds / loads the solver, two steps
    setup = time.perf_counter() - start
    runs = [mpcvs.simulate(scenario, controller, duration=duration) for _ in range(repeat)]
    run = runs[0]
    metrics = run.meta["metrics"]
    pixels = run.pixels
    border = np.minimum(np.minimum(pixels[..., 0], WIDTH - pixels[..., 0]),
                        np.minimum(pixels[..., 1], HEIGHT - pixels[..., 1])).min()
    step_med, step_p95 = summarize([r.compute_time[1:-1] for r in runs])
    solve_med = summarize([r.solve_time[1:-1] for r in runs])[0]
    outcome = run.outcome
    if outcome == "left_image":
        outcome = f"left_image at step {len(run) - 1}"
    notes = []
    if metrics["non_ok_steps"]:
        notes.append(f"{metrics['non_ok_steps']} non-ok steps")
    if metrics["fallback_steps"]:
        notes.append(f"{metrics['fallback_steps']} fallbacks")
    if outcome == "controller_error":
        notes.append(run.meta.get("message", "")[:120])
    return {"controller": spec, "outcome": outcome, "steps": int(metrics["steps"]),
            "final_error_px": float(metrics["final_pixel_error"]), "step_med_ms": step_med, "step_p95_ms": step_p95,
            "solve_med_ms": solve_med, "min_border_px": float(border), "setup_s": setup, "notes": "; ".join(notes),
            "first_twist": run.twist[0].tolist() if len(run) > 1 else None}


# ----------------------------------------------------------------------------- 3. MVTB beside ibvs-current

def mvtb_camera() -> Any:
    from machinevisiontoolbox import CentralCamera

    # f / rho = 800 px
    return CentralCamera(f=0.008, rho=1e-5, pp=(U0, V0), imagesize=(WIDTH, HEIGHT), name="reference")


def mvtb_law(camera: Any) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """IBVS from MVTB's ``visjac_p`` and ``np.linalg.pinv``, in mpcvs's sign convention:
    e = s - s*, xi = -lambda J^+ e (Corke's books write e = s* - s and xi = +lambda J^+ e, the same twist)."""
    p_star = S_STAR.T                                           # (2, N), MVTB's layout

    def step(points: np.ndarray, pixels: np.ndarray) -> np.ndarray:
        uv = pixels.T
        J = camera.visjac_p(uv, points[:, 2])                   # (2N, 6), pixel units
        e = (uv - p_star).flatten(order="F")                    # (u1, v1, u2, v2, ...)
        return -IBVS_GAIN * np.linalg.pinv(J) @ e

    return step


def run_mvtb_class(repeat: int) -> dict[str, Any]:
    """MVTB's own ``IBVS`` simulation: gain per iteration lmbda = 0.5/s * dt, exact depths,
    its pose update ``SE3.Delta`` (first order) and its stopping rule ||e|| < eterm = 0.5 px
    (the norm of the whole 8-vector, stricter than the largest point distance)."""
    from machinevisiontoolbox import IBVS
    from spatialmath import SE3

    camera = mvtb_camera()
    wMc0 = SE3(np.linalg.inv(start_pose()), check=False)
    wMcd = SE3(np.linalg.inv(goal_pose()), check=False)
    ibvs = IBVS(camera, P=TARGET.T, pose_0=wMc0, pose_d=wMcd, lmbda=IBVS_GAIN * DT, eterm=TOL_PX,
                depth=None, graphics=False, niter=int(round(IBVS_DURATION / DT)))
    times, steps, status, first = [], 0, 0, None
    for r in range(repeat):
        ibvs.init()
        t_run = []
        status = 0
        for k in range(ibvs.niter):
            start = time.perf_counter()
            status = ibvs.step(k)
            t_run.append(time.perf_counter() - start)
            if status != 0:
                break
        if r == 0:
            steps = len(ibvs.history) - (1 if status > 0 else 0)   # the last call only found ||e|| < eterm
            first = (ibvs.history[0].vel / DT).tolist()
            final = float(np.sqrt(((ibvs.history[-1].p.T - S_STAR) ** 2).sum(axis=1)).max())
        times.append(np.array(t_run[1:]))
    med, p95 = summarize(times)
    return {"controller": "MVTB IBVS class (own loop)", "outcome": "converged" if status > 0 else "time_limit",
            "steps": steps, "final_error_px": final, "step_med_ms": med, "step_p95_ms": p95,
            "first_twist": first, "notes": "SE3.Delta pose update; stop on ||e||_2 < 0.5 px"}


def run_mvtb_law(repeat: int) -> dict[str, Any]:
    step = mvtb_law(mvtb_camera())
    runs = [closed_loop_ibvs(step) for _ in range(repeat)]
    med, p95 = summarize([r["times"][1:] for r in runs])
    r = runs[0]
    return {"controller": "MVTB visjac_p + pinv (exact plant)", "outcome": r["outcome"], "steps": r["steps"],
            "final_error_px": r["final_error_px"], "step_med_ms": med, "step_p95_ms": p95,
            "min_border_px": r["min_border_px"], "first_twist": r["twists"][0].tolist(),
            "notes": "expm plant; stop on max point error <= 0.5 px"}


# ----------------------------------------------------------------------------- harness

class Timeout(Exception):
    pass


@contextlib.contextmanager
def time_limit(seconds: float):
    """Raise :class:`Timeout` in the main thread after ``seconds`` (checked between Python bytecodes)."""
    def handler(signum: int, frame: Any) -> None:
        raise Timeout(f"over {seconds:.0f} s")

    if seconds <= 0 or not hasattr(signal, "SIGALRM"):
        yield
        return
    previous = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def guarded(label: str, fn: Callable[[], dict[str, Any]], limit: float) -> dict[str, Any]:
    """Run one configuration; a failure becomes a row with its error instead of ending the benchmark."""
    progress(f"  {label} ...", end=" ")
    start = time.monotonic()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with time_limit(limit):
                result = fn()
        progress(f"{result['outcome']}, {result['steps']} steps ({time.monotonic() - start:.1f} s)")
        return result
    except Exception as exc:  # noqa: BLE001 - every failure is reported in the table
        message = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:160]
        progress(f"FAILED: {message}")
        if os.environ.get("BENCH_TRACEBACK"):
            traceback.print_exc()
        return {"controller": label, "error": message}


def progress(text: str, end: str = "\n") -> None:
    print(text, end=end, file=sys.stderr, flush=True)


def fmt(value: Any, spec: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return format(value, spec)


def markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def mpc_table(rows: list[dict[str, Any]], reference_ms: float | None) -> str:
    header = ["controller", "outcome", "steps", "final err [px]", "step med [ms]", "step p95 [ms]",
              "solve med [ms]", "solve share", "min border [px]", "margin held", "speed-up vs do-mpc", "set-up [s]",
              "notes"]
    body = []
    for r in rows:
        if "error" in r:
            body.append([r["controller"], "**failed**", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", r["error"]])
            continue
        share = r["solve_med_ms"] / r["step_med_ms"] if r["step_med_ms"] > 0 else None
        held = "yes" if r["min_border_px"] >= MARGIN_PX - 1e-3 else "no"
        speed = reference_ms / r["step_med_ms"] if reference_ms and r["step_med_ms"] > 0 else None
        body.append([r["controller"], r["outcome"], str(r["steps"]), fmt(r["final_error_px"], ".3f"),
                     fmt(r["step_med_ms"], ".3f"), fmt(r["step_p95_ms"], ".3f"), fmt(r["solve_med_ms"], ".3f"),
                     "-" if share is None else f"{share:.0%}", fmt(r["min_border_px"], ".2f"), held,
                     "-" if speed is None else f"{speed:.1f}x",
                     fmt(r.get("setup_s"), ".2f"), r.get("notes", "")])
    return markdown(header, body)


def ibvs_table(rows: list[dict[str, Any]]) -> str:
    header = ["implementation", "outcome", "steps", "final err [px]", "step med [us]", "step p95 [us]",
              "first twist (v [m/s], w [rad/s])", "notes"]
    body = []
    for r in rows:
        if "error" in r:
            body.append([r["controller"], "**failed**", "-", "-", "-", "-", "-", r["error"]])
            continue
        twist = "-" if r.get("first_twist") is None else "[" + ", ".join(f"{x:+.4f}" for x in r["first_twist"]) + "]"
        body.append([r["controller"], r["outcome"], str(r["steps"]), fmt(r["final_error_px"], ".3f"),
                     fmt(r["step_med_ms"] * 1e3, ".1f"), fmt(r["step_p95_ms"] * 1e3, ".1f"), twist, r.get("notes", "")])
    return markdown(header, body)


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for dist in ("mpcvs", "do-mpc", "machinevision-toolbox-python", "casadi", "numpy", "scipy", "spatialmath-python"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def reproduction(do: dict[str, Any]) -> str:
    """What the issue says of do-mpc and what this run measured."""
    steps, ms = ISSUE_DOMPC
    if "error" in do:
        return f"do-mpc: issue {steps} steps at {ms} ms/step; here failed ({do['error']})"
    return (f"do-mpc: issue {steps} steps at {ms} ms/step; here {do['outcome']}, {do['steps']} steps "
            f"at {do['step_med_ms']:.2f} ms/step (median)")


def main() -> None:
    summary, details = __doc__.split("\n\n", 1)
    parser = argparse.ArgumentParser(description=summary, epilog=details,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true",
                        help=f"only {', '.join(QUICK_NAMES)}, one run each")
    parser.add_argument("--repeat", type=int, default=None, help="closed-loop runs per configuration (default 3, --quick 1)")
    parser.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    parser.add_argument("--gain", type=float, default=None,
                        help="mpcvs's gain (1/s); default: the first of 4, 5, 6, 8 whose nmpc-rti steps match do-mpc's")
    parser.add_argument("--timeout", type=float, default=600.0, help="limit per configuration, s (default 600)")
    args = parser.parse_args()
    repeat = args.repeat if args.repeat is not None else (1 if args.quick else 3)
    if repeat < 1:
        parser.error("--repeat must be >= 1")

    import mpcvs

    info = versions()
    print(f"# Reference problem: do-mpc vs mpcvs vs MVTB\n\nmpcvs from {os.path.dirname(mpcvs.__file__)}; "
          + ", ".join(f"{k} {v}" for k, v in info.items()))
    print(f"\n{os.cpu_count()} CPUs, shared: medians over the steps of {repeat} run(s) per configuration "
          "(first step of each run left out); expect tens of percent of noise.\n")
    scenario = mpcvs_scenario()
    check_same_problem(scenario)

    progress("do-mpc:")
    do = guarded("do-mpc", lambda: run_dompc(repeat), args.timeout)
    ref_ms = do.get("step_med_ms")

    progress("mpcvs:")
    gain, gain_steps = args.gain, {}
    if gain is None:
        gain, gain_steps = matched_gain(scenario, do.get("steps"))
    names = QUICK_NAMES if args.quick else MPCVS_NAMES
    specs = [f"{n}:horizon=10,gain={gain:g}" for n in names]
    specs.insert(1, f"nmpc-fatrop:horizon=10,gain={gain:g},codegen=true")  # generated code: compiled once, cached
    rows = [guarded(s, lambda s=s: run_mpcvs(s, scenario, repeat), args.timeout) for s in specs]
    # do-mpc again after the mpcvs rows: the machine's load moves while they run; the speed-ups are
    # against the mean of the two step medians, and both are printed
    progress("do-mpc again:")
    after = guarded("do-mpc", lambda: run_dompc(repeat), args.timeout)
    if ref_ms is not None and after.get("step_med_ms") is not None:
        do_medians = (ref_ms, after["step_med_ms"])
        ref_ms = float(np.mean(do_medians))
    else:
        do_medians = ()

    print(f"## Predictive controllers (N = {HORIZON}, dt = {DT} s, margin {MARGIN_PX:g} px, Z >= {Z_MIN} m, "
          f"|v| <= {MAX_V}, |w| <= {MAX_W})\n")
    if gain_steps:
        print(f"gain {gain:g}/s chosen so that nmpc-rti's steps to {TOL_PX} px match do-mpc's "
              f"({do.get('steps')}) within {GAIN_MATCH:.0%}: steps by gain {gain_steps}\n")
    print(mpc_table([do, *rows], ref_ms))
    print("\nmin border: smallest distance of a point to the image border over the run (the margin holds when "
          f">= {MARGIN_PX:g} px). speed-up: do-mpc's step median / the row's" + (
              f"; do-mpc's step median before the mpcvs rows {do_medians[0]:.2f} ms, after them "
              f"{do_medians[1]:.2f} ms, their mean {ref_ms:.2f} ms the reference" if do_medians else "") + ".\n")
    print(reproduction(do) + "\n")

    progress("IBVS:")
    # the comparison is of the unconstrained law: without twist bounds, so that mpcvs's plant does
    # not saturate the twist (MVTB's loops have no drive)
    unconstrained = scenario.with_changes(constraints=mpcvs.Constraints(margin_px=MARGIN_PX, z_min=Z_MIN))
    ibvs_rows = [guarded("ibvs-current", lambda: run_mpcvs("ibvs-current", unconstrained, repeat, IBVS_DURATION),
                         args.timeout),
                 guarded("MVTB visjac_p + pinv", lambda: run_mvtb_law(repeat), args.timeout),
                 guarded("MVTB IBVS class", lambda: run_mvtb_class(repeat), args.timeout)]
    if "error" not in ibvs_rows[0]:
        ibvs_rows[0]["controller"] = "mpcvs ibvs-current (gain 0.5)"
        ibvs_rows[0]["notes"] = "mpcvs.simulate without twist bounds; stop on max point error <= 0.5 px"
    print(f"## Classical IBVS (current L, true depths, gain {IBVS_GAIN}/s; MVTB lmbda = {IBVS_GAIN * DT:g} per "
          f"iteration in its class; at most {IBVS_DURATION:g} s, unconstrained)\n")
    print(ibvs_table(ibvs_rows))
    twists = [(r["controller"], np.array(r["first_twist"])) for r in ibvs_rows if r.get("first_twist") is not None]
    if len(twists) >= 2 and twists[0][0].startswith("mpcvs"):
        diff = ", ".join(f"{label} {float(np.abs(t - twists[0][1]).max()):.1e}" for label, t in twists[1:])
        print(f"\nfirst twist, largest component difference from mpcvs's: {diff}. (The IBVS class's twist is read "
              "back from its pose increment SE3.Delta(v).delta() / dt, so it is only first-order equal.) "
              "Sign conventions (mpcvs: e = s - s*, xi = -lambda L^+ e; "
              "Corke's books: e = s* - s, xi = +lambda J^+ e -- the same twist. MVTB 2.4.1's IBVS.step computes "
              "e = uv - p* and v = -lmbda pinv(J) e, although its docstring states the desired-minus-actual form.)")
    print()

    if args.json:
        def clean(r: dict[str, Any]) -> dict[str, Any]:
            return {k: v for k, v in r.items() if k not in ("times", "twists")}

        payload = {"versions": info, "repeat": repeat, "problem": {
            "camera": [WIDTH, HEIGHT, FX, FY, U0, V0], "side": SIDE, "start": [START_T, START_RPY_DEG],
            "goal": GOAL_T, "horizon": HORIZON, "dt": DT, "margin_px": MARGIN_PX, "z_min": Z_MIN,
            "max_linear": MAX_V, "max_angular": MAX_W, "tolerance_px": TOL_PX, "duration": DURATION},
            "do_mpc": clean(do), "mpcvs": [clean(r) for r in rows], "ibvs": [clean(r) for r in ibvs_rows],
            "issue_do_mpc": list(ISSUE_DOMPC)}
        with open(args.json, "w") as handle:
            json.dump(payload, handle, indent=2, default=float)
        progress(f"wrote {args.json}")


if __name__ == "__main__":
    main()
